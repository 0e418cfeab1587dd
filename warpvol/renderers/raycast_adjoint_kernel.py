"""The adjoint of the ray caster: one backward kernel, written by hand (``raycast_adjoint`` launches it;
unshaded trilinear solid volumes take ``raycast_adjoint_solid_kernel``, this kernel without those branches).

A ray of the forward pass composites its segments ``j`` front to back,

.. math:: C = \\sum_j T_j \\alpha_j c_j, \\quad A = \\sum_j T_j \\alpha_j, \\quad
          T_j = e^{-\\sum_{i<j} \\tau_i}, \\quad \\alpha_j = 1 - e^{-\\tau_j}, \\quad \\tau_j = m_j \\kappa(a_j) l_j .

With ``L = w . (C, A)`` for the pixel's weights ``w`` and ``B_j`` the premultiplied colour and
opacity of what lies behind segment ``j`` (composited as if it were seen through nothing),

.. math:: \\partial L / \\partial c_j = T_j \\alpha_j w_{rgb}, \\qquad
          \\partial L / \\partial \\tau_j = T_{j+1} \\left( w_{rgb} \\cdot c_j + w_a - w \\cdot B_j \\right),

and the emission model (``C = sum c_j tau_j``) has ``dL/dc_j = tau_j w_rgb``, ``dL/dtau_j = w_rgb . c_j``.
Nothing is stored per sample (Weiss & Westermann, "Differentiable direct volume rendering", IEEE
TVCG 2021 (VIS), reconstruct the state from the final pixel instead of taping it): the kernel marches
the ray once, front to back as the forward kernel did (the same sampling, classification, shading and
compositing ``@wp.func``s in the same order, so it stops at the same segment under early termination),
with ``T_{j+1} B_j = (C, A) - acc_{j+1}``, the forward image less what lies in front, and
``T_{j+1} = T_j (1 - alpha_j)``, a float32 product of the forward pass's own ``alpha`` (no ``exp``,
no division by ``1 - alpha``, which an opaque segment would make 0/0; float32 against the float64
``exp(-sum tau)`` of before moved the TF and voxel gradients by at most 1.8e-6 relative L2 on nine
scenes, the camera's by 9e-6 with its corner derivative, against the tests' bounds of 1e-2 and
3e-2). Memory is O(pixels + parameters).

A transparent sample (TF opacity 0 and, inside the TF's range, a flat opacity, so ``tau = 0`` and
``dL/ds = dL/dm = 0``) passes only ``dL/d opacity`` to its two control points; the rest of its
adjoint (compositing, the ``alpha`` and colour terms, the scatters to the voxels and the sample
point) would add only zeros and is skipped: the same gradients, cheaper in empty space (the TF's
own gradient still visits every sample: raising a transparent piece's opacity changes the image).
The scatters of zero gradients are skipped likewise. The TF scatter keeps the sums of the pair of
control points it last added to in registers (written back when a sample needs another pair:
the same additions in the same order), and the next segment's sample is read before this one's
adjoint is worked on (software pipelining, so its loads overlap): both change no bit.

With ``shading`` the composited colour is ``shade(c, grad f, -d)`` (Blinn-Phong): its adjoint
(``shade_adjoint``) chains to the TF colour, to the light vector and the view direction, and to the
finite-difference gradient, whose six (central) or four (forward) samples chain to their voxels and
move with the sample point (``gradient_scatter``).

``tau = m kappa(a) l`` chains to the TF's opacity (``dkappa/da``), the material fraction and the
segment length; the piecewise-linear TF chains ``(r, g, b, a)`` to its two control points and their
scalar positions (``tf_scatter``), and to the sample's scalar, which chains to the voxels through the
trilinear (or nearest) weights (``voxel_adjoint``) and, for trilinear, to the sample position
(``ds/dp`` the interpolant's own derivative on its eight corners),
whose dependence on the ray origin and direction (midpoint ``t`` and length of the partial first and
last segments included, through the box entry and exit) gives per-pixel ``dL/do`` and ``dL/dd``; ``raycast_adjoint`` chains those to the camera position.

Sums over pixels go into one of a fixed number of partial buffers per tile of pixels (assigned by
tile index, not by thread), each buffer filled by one thread in a fixed order: bit-identical for any
thread count.

The field comes as a kernel argument of its own (``field``, ``vol.field_flat``): Warp gives a
contiguous array argument a compile-time element stride, where an array in a struct keeps its stride
in memory (a multiply per load: eight per sample and eight per corner derivative). A solid volume's
scatter takes ``g_s / m = g_s`` (``m`` is exactly 1), and ``voxel_adjoint`` returns the sample's
``dL/dp`` as one vector from one return point. A solid trilinear volume with the camera's gradient
reads each sample with ``sample_derivative.sample_solid_derivative``: the value and ``ds/dp`` from
one load of the eight corners, read a segment ahead (``voxel_adjoint`` then only scatters), where
the derivative used to load the eight corners a second time, after the scatter's stores. None of it
changes a bit.
"""

import warp as wp

from ..kernels.classification import TFParams, extinction, opacity, tf_segment
from ..kernels.constants import (GRADIENT_CENTRAL, INTERP_NEAREST, INTERP_TRILINEAR, MODEL_ABSORPTION,
                                 MODEL_EMISSION)
from ..kernels.sample_derivative import corners_value_derivative, sample_solid_derivative
from ..kernels.geometry import CameraParams
from ..kernels.optical_models import composite_model
from ..kernels.sampling import (VolumeParams, gradient, index_on_ray, sample_corner, sample_scalar_in,
                                sample_world, world_to_index)
from ..kernels.shading import ShadingParams, shade
from .raycast_adjoint_ray import adjoint_ray, interval_adjoint
from .ray_interval import RayParams

# The adjoint is written by hand: Warp need not generate one
wp.set_module_options({"enable_backward": False})


@wp.func
def extinction_derivative(a: float, inv_unit_distance: float) -> float:
    """``d kappa / d a`` of ``classification.extinction`` (the same branches): ``1 / ((1 - a) u)``.

    Parameters
    ----------
    a : float
        The TF opacity per unit distance, in [0, 1]; ``a >= 1`` (clamped to opaque) gives 0.
    inv_unit_distance : float
        ``1 / u``.
    """
    if a >= 1.0:
        return 0.0
    if a < 0.01:
        return (1.0 + a * (1.0 + a * (1.0 + a))) * inv_unit_distance
    return inv_unit_distance / (1.0 - a)


@wp.func
def tf_value(tf: TFParams, rgba: wp.array(dtype=wp.vec4), slopes: wp.array(dtype=wp.vec4), xs: wp.array(dtype=float),
             s: float, i: int) -> wp.vec4:
    """``classification.tf_eval(tf, s)`` bit for bit, given ``i = classification.tf_segment(tf, s)`` where
    ``tf.lo <= s <= tf.hi`` (``i`` is unused outside).

    Parameters
    ----------
    tf : TFParams
        The transfer function (``lo``, ``hi``, ``count``).
    rgba, slopes, xs : wp.array
        ``tf.rgba``, ``tf.slopes``, ``tf.scalars``: the struct's, or the same arrays as kernel arguments
        of their own (``raycast_adjoint_solid_kernel``: a compile-time element stride).
    s : float
        The scalar (not NaN).
    i : int
        Its segment (>= 0).
    """
    if s <= tf.lo:
        return rgba[0]
    if s >= tf.hi:
        return rgba[wp.max(tf.count - 1, 0)]
    return rgba[i] + (s - xs[i]) * slopes[i]


@wp.func
def tf_scatter(tf: TFParams, xs: wp.array(dtype=float), slopes: wp.array(dtype=wp.vec4), s: float, i: int,
               g: wp.vec4, k: int, lo: wp.vec4, hi: wp.vec4, p_lo: float, p_hi: float, g_tf: wp.array(dtype=wp.vec4),
               g_pos: wp.array(dtype=float)):
    """Add ``g = dL/d(r, g, b, a)`` at scalar ``s`` to the control points; return ``dL/ds`` and the
    updated cache.

    Inside ``[s_i, s_{i+1})`` (``i = tf_segment(tf, s)``) the value is ``(1 - f) P_i + f P_{i+1}``
    with ``f = (s - s_i) / (s_{i+1} - s_i)``: ``dP_i = 1 - f``, ``dP_{i+1} = f``, ``d/ds = slope``,
    ``d/ds_i = slope (f - 1)``, ``d/ds_{i+1} = -slope f``. Outside the TF's range the end point's value
    is taken whole; at the range's ends ``s = s_0`` and ``s = s_{n-1}`` the inward one-sided
    derivative (so a scalar held at a bound of ``reconstruct_volume``'s box can move inward).

    The sums of the two control points ``k, k + 1`` last added to are held in registers (``lo``,
    ``hi``, ``p_lo``, ``p_hi``; consecutive samples mostly share a segment) and written back when a
    sample needs another pair (``tf_flush`` at the ray's end): the same additions in the same
    order as adding to ``g_tf`` and ``g_pos`` directly, so the same bits.

    Parameters
    ----------
    tf : TFParams
        The transfer function (``lo``, ``hi``, ``count``).
    xs, slopes : wp.array
        ``tf.scalars``, ``tf.slopes`` (as for :func:`tf_value`).
    s : float
        The sample's scalar.
    i : int
        Its segment where ``tf.lo <= s <= tf.hi`` (>= 0; read, unused, outside).
    g : wp.vec4
        ``dL/d(r, g, b, a)`` of the sample.
    k : int
        The cached pair's first point (-1: none).
    lo, hi : wp.vec4
        The cached ``g_tf[k]``, ``g_tf[k + 1]``.
    p_lo, p_hi : float
        The cached ``g_pos[k]``, ``g_pos[k + 1]``.
    g_tf : wp.array(dtype=wp.vec4)
        Per control point ``dL/d(r, g, b, a)`` (added to).
    g_pos : wp.array(dtype=float)
        Per control point ``dL/d position`` (added to).

    Returns
    -------
    tuple
        ``(dL/ds, k, lo, hi, p_lo, p_hi)``.
    """
    x_lo = xs[i]  # read before the pair's write-back, which the compiler must assume could change them
    width = xs[i + 1] - x_lo
    k, lo, hi, p_lo, p_hi = tf_pair_at(tf, s, i, k, lo, hi, p_lo, p_hi, g_tf, g_pos)
    gs = float(0.0)
    if s < tf.lo:
        lo = lo + g
    elif s > tf.hi:
        hi = hi + g
    else:
        f = float(0.0)
        if width > 0.0:
            f = (s - x_lo) / width
        lo = lo + (1.0 - f) * g
        hi = hi + f * g
        gs = wp.dot(g, slopes[i])
        p_lo = p_lo + gs * (f - 1.0)
        p_hi = p_hi - gs * f
    return gs, k, lo, hi, p_lo, p_hi


@wp.func
def tf_pair_at(tf: TFParams, s: float, i: int, k: int, lo: wp.vec4, hi: wp.vec4, p_lo: float, p_hi: float,
               g_tf: wp.array(dtype=wp.vec4), g_pos: wp.array(dtype=float)):
    """The cached pair of ``tf_scatter`` for a sample at ``s`` in segment ``i``: the pair ``(0, 1)``
    below the TF's range, the last pair above it, else ``(i, i + 1)``; a new pair's sums are read
    after the old one's are written back (:func:`tf_flush`). Its caller reads the segment's scalars
    first (the write-back could change them, as far as the compiler knows).

    Parameters
    ----------
    tf : TFParams
        The transfer function (its range and point count).
    s : float
        The sample's scalar.
    i : int
        Its segment where ``tf.lo <= s <= tf.hi``.
    k, lo, hi, p_lo, p_hi : int, wp.vec4, wp.vec4, float, float
        The cached pair: its first point (-1: none yet) and the sums ``g_tf[k]``, ``g_tf[k + 1]``,
        ``g_pos[k]``, ``g_pos[k + 1]``.
    g_tf, g_pos : wp.array
        The launch's TF partial gradients (a pair is written back to and read from them).

    Returns
    -------
    tuple
        ``(k, lo, hi, p_lo, p_hi)``: the pair and its sums.
    """
    pair = i
    if s < tf.lo:
        pair = 0
    if s > tf.hi:
        pair = wp.max(tf.count - 2, 0)
    if pair != k:
        tf_flush(k, lo, hi, p_lo, p_hi, g_tf, g_pos)
        k = pair
        lo = g_tf[k]
        hi = g_tf[k + 1]
        p_lo = g_pos[k]
        p_hi = g_pos[k + 1]
    return k, lo, hi, p_lo, p_hi


@wp.func
def tf_flush(k: int, lo: wp.vec4, hi: wp.vec4, p_lo: float, p_hi: float, g_tf: wp.array(dtype=wp.vec4),
             g_pos: wp.array(dtype=float)):
    """Write ``tf_scatter``'s cached pair back (nothing for ``k < 0``).

    Parameters
    ----------
    k : int
        The pair's first point, or -1.
    lo, hi : wp.vec4
        ``g_tf[k]``, ``g_tf[k + 1]``.
    p_lo, p_hi : float
        ``g_pos[k]``, ``g_pos[k + 1]``.
    g_tf : wp.array(dtype=wp.vec4)
        Per control point ``dL/d(r, g, b, a)``.
    g_pos : wp.array(dtype=float)
        Per control point ``dL/d position``.
    """
    if k >= 0:
        g_tf[k] = lo
        g_tf[k + 1] = hi
        g_pos[k] = p_lo
        g_pos[k + 1] = p_hi


@wp.func
def voxel_adjoint(vol: VolumeParams, field: wp.array(dtype=float), p: wp.vec3, interpolation: int, g_s: float,
                  g_m: float, s: float, m: float, derivative: int, scatter: int, g_vol: wp.array(dtype=float)):
    """Add ``dL/ds`` of a sample at index ``p`` to its voxels and, for trilinear with ``derivative``,
    return its ``dL/dp = (ds/dp) g_s + (dm/dp) g_m``.

    With the weights ``w_c`` and validities ``v_c`` of ``sampling.sample_scalar``, ``s = N / M``,
    ``m = M``, ``N = sum w_c v_c f_c``, ``M = sum w_c v_c``: ``dL/df_c += g_s w_c v_c / m`` and
    ``ds/dp = (dN/dp - s dM/dp) / M`` (one pass over the eight corners for both). One ``wp.vec3``
    and one return point: a tuple of two, returned from several branches, went through the stack
    (two 4-byte stores, an 8-byte load: a failed store forwarding per sample).

    Parameters
    ----------
    vol : VolumeParams
        The volume.
    field : wp.array(dtype=float)
        ``vol.field_flat`` (a kernel argument of its own, ``sampling.sample_scalar_in``).
    p : wp.vec3
        The clamped continuous index of the sample.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST``.
    g_s, g_m : float
        ``dL/ds`` and ``dL/dm`` of the sample.
    s, m : float
        The sample (``sample_scalar``), ``m > 0``.
    derivative : int
        Nonzero: compute ``dL/dp`` (else the zero vector).
    scatter : int
        Nonzero: add to ``g_vol`` (zero: ``img.backward(volume=False)``, ``g_vol`` unused).
    g_vol : wp.array(dtype=float)
        The flat (C order) volume gradient (added to).

    Returns
    -------
    wp.vec3
        ``dL/dp`` (zero for nearest or without ``derivative``).
    """
    dn = wp.vec3(0.0, 0.0, 0.0)
    dm = wp.vec3(0.0, 0.0, 0.0)
    if scatter != 0 or derivative != 0:
        corner = sample_corner(vol, p, interpolation)
        dj = wp.max(vol.row_stride, 1)  # the max()es are no-ops that drop Warp's negative-index wrap
        dk = wp.max(vol.slice_stride, 1)
        b = wp.max(corner[2] * dk + corner[1] * dj + corner[0], 0)
        fx = p[0] - float(corner[0])
        fy = p[1] - float(corner[1])
        fz = p[2] - float(corner[2])
        if interpolation == INTERP_NEAREST:
            if scatter != 0:
                g_vol[b] = g_vol[b] + g_s
        elif vol.has_invalid == 0:
            # Every voxel valid (m = 1 exactly, so g_s / m = g_s): the same scatter without the validity
            # loads, and ds/dp from the interpolant's own derivative on the eight corners (edge blends)
            gx = 1.0 - fx
            gy = 1.0 - fy
            gz = 1.0 - fz
            if scatter != 0:
                g_vol[b] = g_vol[b] + g_s * (gx * gy * gz)
                g_vol[b + 1] = g_vol[b + 1] + g_s * (fx * gy * gz)
                g_vol[b + dj] = g_vol[b + dj] + g_s * (gx * fy * gz)
                g_vol[b + dj + 1] = g_vol[b + dj + 1] + g_s * (fx * fy * gz)
                g_vol[b + dk] = g_vol[b + dk] + g_s * (gx * gy * fz)
                g_vol[b + dk + 1] = g_vol[b + dk + 1] + g_s * (fx * gy * fz)
                g_vol[b + dk + dj] = g_vol[b + dk + dj] + g_s * (gx * fy * fz)
                g_vol[b + dk + dj + 1] = g_vol[b + dk + dj + 1] + g_s * (fx * fy * fz)
            if derivative != 0:
                sd = corners_value_derivative(field, b, dj, dk, fx, fy, fz)  # the value is not used
                dn = wp.vec3(sd[1], sd[2], sd[3])
        else:
            scale = g_s / m
            for c in range(8):
                ci = c & 1
                cj = (c >> 1) & 1
                ck = (c >> 2) & 1
                wx = 1.0 - fx
                sx = -1.0
                if ci == 1:
                    wx = fx
                    sx = 1.0
                wy = 1.0 - fy
                sy = -1.0
                if cj == 1:
                    wy = fy
                    sy = 1.0
                wz = 1.0 - fz
                sz = -1.0
                if ck == 1:
                    wz = fz
                    sz = 1.0
                q = b + ck * dk + cj * dj + ci
                v = vol.valid_flat[q]
                if scatter != 0:
                    g_vol[q] = g_vol[q] + scale * (wx * wy * wz * v)
                if derivative != 0:
                    dw = wp.vec3(sx * wy * wz, wx * sy * wz, wx * wy * sz) * v
                    dn = dn + dw * field[q]
                    dm = dm + dw
            if derivative != 0:
                dn = (dn - s * dm) / m
    return dn * g_s + dm * g_m


@wp.func
def shade_adjoint(sh: ShadingParams, color: wp.vec3, g: wp.vec3, to_eye: wp.vec3, g_lit: wp.vec3):
    """The adjoint of ``shading.shade``: ``lit = c (k_a + k_d |n.l|) + k_s |n.h|^p`` (white), ``n = g / |g|``,
    ``h = (l + e) / |l + e|``.

    Parameters
    ----------
    sh : ShadingParams
        The Phong coefficients and light.
    color, g, to_eye : wp.vec3
        ``shade``'s arguments.
    g_lit : wp.vec3
        ``dL/d lit``.

    Returns
    -------
    tuple
        ``dL/d`` color, gradient, to_eye and light (four ``wp.vec3``).
    """
    light = sh.light
    zero = wp.vec3(0.0, 0.0, 0.0)
    glen = wp.length(g)
    if glen <= sh.flat_threshold:
        return g_lit * (sh.ambient + sh.diffuse), zero, zero, zero
    n = g / glen
    nl = wp.dot(n, light)
    sgn_l = float(1.0)
    if nl < 0.0:
        sgn_l = -1.0
    g_color = g_lit * (sh.ambient + sh.diffuse * wp.abs(nl))
    diffuse = sh.diffuse * wp.dot(g_lit, color) * sgn_l  # dL/d(n.l)
    g_n = diffuse * light
    g_light = diffuse * n
    g_eye = zero
    h = light + to_eye
    hlen = wp.length(h)
    if hlen > 1.0e-12 and sh.specular > 0.0:
        hu = h / hlen
        nh = wp.dot(n, hu)
        anh = wp.abs(nh)
        if anh > 0.0:
            sgn_h = float(1.0)
            if nh < 0.0:
                sgn_h = -1.0
            white = g_lit[0] + g_lit[1] + g_lit[2]  # the specular term is added to every channel
            dspec = white * sh.specular * sh.shininess * wp.pow(anh, sh.shininess - 1.0) * sgn_h
            g_n = g_n + dspec * hu
            g_hu = dspec * n
            g_h = (g_hu - hu * wp.dot(hu, g_hu)) / hlen
            g_eye = g_h
            g_light = g_light + g_h
    g_g = (g_n - n * wp.dot(n, g_n)) / glen
    return g_color, g_g, g_eye, g_light


@wp.func
def offset_scatter(vol: VolumeParams, x: wp.vec3, interpolation: int, g_s: float, camera_grad: int,
                   volume_grad: int, g_vol: wp.array(dtype=float)) -> wp.vec3:
    """Add ``dL/ds`` of ``sample_world(vol, x)`` (one term of ``sampling.gradient``) to its voxels;
    return its ``dL/dx`` (zero for nearest, for a clamped coordinate, or without ``camera_grad``).

    Parameters
    ----------
    vol : VolumeParams
        The volume.
    x : wp.vec3
        The world point (kernel frame) of the sample.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST``.
    g_s : float
        ``dL/ds`` of the sample.
    camera_grad : int
        Nonzero: compute ``dL/dx``.
    volume_grad : int
        Nonzero: add to ``g_vol``.
    g_vol : wp.array(dtype=float)
        The flat volume gradient (added to).
    """
    p = world_to_index(vol, x)
    sm = sample_world(vol, x, interpolation)
    g_x = wp.vec3(0.0, 0.0, 0.0)
    if sm[1] <= 0.0:
        return g_x
    g_p = voxel_adjoint(vol, vol.field_flat, p, interpolation, g_s, 0.0, sm[0], sm[1], camera_grad, volume_grad,
                        g_vol)
    if camera_grad != 0:
        q = wp.cw_mul(x - vol.origin, vol.inv_spacing)
        for k in range(3):
            if q[k] < 0.0 or q[k] > vol.max_index[k]:
                g_p[k] = 0.0
        g_x = wp.cw_mul(g_p, vol.inv_spacing)
    return g_x


@wp.func
def gradient_scatter(vol: VolumeParams, x: wp.vec3, interpolation: int, scheme: int, g_g: wp.vec3,
                     camera_grad: int, volume_grad: int, g_vol: wp.array(dtype=float)) -> wp.vec3:
    """The adjoint of ``sampling.gradient`` (central or forward differences of one spacing): add
    ``dL/d grad`` to the voxels of its samples; return ``dL/dx``.

    Parameters
    ----------
    vol : VolumeParams
        The volume.
    x : wp.vec3
        The world point (kernel frame).
    interpolation, scheme : int
        As for ``sampling.gradient``.
    g_g : wp.vec3
        ``dL/d`` gradient.
    camera_grad : int
        Nonzero: compute ``dL/dx``.
    volume_grad : int
        Nonzero: add to ``g_vol`` (with neither flag there is nothing to do).
    g_vol : wp.array(dtype=float)
        The flat volume gradient (added to).
    """
    g_x = wp.vec3(0.0, 0.0, 0.0)
    if camera_grad == 0 and volume_grad == 0:
        return g_x
    g_0 = float(0.0)
    for a in range(3):
        e = wp.vec3(0.0, 0.0, 0.0)
        e[a] = vol.spacing[a]
        if scheme == GRADIENT_CENTRAL:
            c = g_g[a] / (2.0 * vol.spacing[a])
            g_x = g_x + offset_scatter(vol, x + e, interpolation, c, camera_grad, volume_grad, g_vol)
            g_x = g_x + offset_scatter(vol, x - e, interpolation, -c, camera_grad, volume_grad, g_vol)
        else:
            c = g_g[a] / vol.spacing[a]
            g_x = g_x + offset_scatter(vol, x + e, interpolation, c, camera_grad, volume_grad, g_vol)
            g_0 -= c
    if scheme != GRADIENT_CENTRAL:
        g_x = g_x + offset_scatter(vol, x, interpolation, g_0, camera_grad, volume_grad, g_vol)
    return g_x


@wp.kernel
def raycast_adjoint_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, sh: ShadingParams, rp: RayParams, band_first: int, band_stride: int, row_count: int, block: int,
                           field: wp.array(dtype=float), image: wp.array(dtype=wp.vec4),
                           weights: wp.array(dtype=wp.vec4), camera_grad: int,
                           volume_grad: int, g_tf: wp.array(dtype=wp.vec4), g_pos: wp.array(dtype=float),
                           g_vol: wp.array(dtype=float), g_origin: wp.array(dtype=wp.vec3),
                           g_dir: wp.array(dtype=wp.vec3), g_light: wp.array(dtype=wp.vec3)):
    """One ray per thread: re-march it and add its share of ``dL/d`` parameters.

    Parameters
    ----------
    cam : CameraParams
        The camera of the forward pass.
    vol : VolumeParams
        The volume of the forward pass.
    tf : TFParams
        The transfer function.
    sh : ShadingParams
        Blinn-Phong shading (``sh.enabled``), as in the forward pass.
    rp : RayParams
        The forward pass's settings (``model``, ``interpolation``, ``step``, ``termination``).
    band_first, band_stride : int
        The launch's bands of ``block`` rows: thread ``t`` casts ray ``t mod (block W)`` of band
        ``band_first + band_stride floor(t / (block W))`` in the visiting order
        (``geometry.pixel_in_blocks``): one launch casts a partial buffer's bands in turn.
    row_count : int
        The image height.
    block : int
        The forward pass's block size.
    field : wp.array(dtype=float)
        ``vol.field_flat`` as an argument of its own (as in ``raycast_composite_kernel``; the same
        values).
    image : wp.array(dtype=wp.vec4)
        The forward pass's pixels (``row * W + col``).
    weights : wp.array(dtype=wp.vec4)
        ``dL/d rgba`` per pixel.
    camera_grad : int
        Nonzero: write ``g_origin`` and ``g_dir`` (trilinear only).
    volume_grad : int
        Nonzero: add to ``g_vol`` (zero: ``img.backward(volume=False)``; ``g_vol`` is then a dummy).
    g_tf, g_pos : wp.array
        This tile's partial TF gradients (added to).
    g_vol : wp.array(dtype=float)
        This tile's partial volume gradient, flat (added to).
    g_origin, g_dir : wp.array(dtype=wp.vec3)
        Per pixel ``dL/d`` ray origin and unit direction ``g_d`` (written); in perspective ``g_dir`` holds
        ``(g_d - d (d . g_d)) / |D|`` instead (``D`` the unnormalised direction).
    g_light : wp.array(dtype=wp.vec3)
        Per pixel ``dL/d`` the unit vector toward the light (written; shaded, ``camera_grad`` only).
    """
    row, col, tid, o, d, p0, dp, t_in, t_out, w, live = adjoint_ray(wp.tid(), cam, vol, rp, band_first, band_stride,
                                                                    row_count, block, weights)
    g_origin[tid] = wp.vec3(0.0, 0.0, 0.0)
    g_dir[tid] = wp.vec3(0.0, 0.0, 0.0)
    g_light[tid] = wp.vec3(0.0, 0.0, 0.0)
    if live == 0:
        return  # no ray, or the pixel is not in the loss
    w_rgb = wp.vec3(w[0], w[1], w[2])
    h = rp.step
    j_first = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    model = rp.model
    inv_u = tf.inv_unit_distance

    # One march front to back, as the forward pass (it stops where the forward pass stopped):
    # what lies behind segment j is the forward image less what is in front, R = final - acc_{j+1}
    final = image[tid]
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    t_front = float(1.0)  # transmittance in front of the segment: T_{j+1} = T_j (1 - alpha_j)
    g_o = wp.vec3(0.0, 0.0, 0.0)
    g_d = wp.vec3(0.0, 0.0, 0.0)
    g_tin = float(0.0)
    g_tout = float(0.0)
    g_l_light = wp.vec3(0.0, 0.0, 0.0)
    shaded = sh.enabled != 0 and model != MODEL_ABSORPTION
    # tf_scatter's register cache of one pair of control points' sums
    c_k = int(-1)
    c_lo = wp.vec4(0.0, 0.0, 0.0, 0.0)
    c_hi = wp.vec4(0.0, 0.0, 0.0, 0.0)
    c_plo = float(0.0)
    c_phi = float(0.0)
    j = j_first
    # Software pipelining: the next segment's sample is read before this one is worked on, so its
    # loads overlap this segment's adjoint (a segment of length 0 is read and not used)
    tm_first = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
    # Solid trilinear with the camera's gradient: the sample's derivative from the eight corners the
    # sample reads (sample_derivative), not from a second load of them in voxel_adjoint
    solid_derivative = camera_grad != 0 and rp.interpolation == INTERP_TRILINEAR and vol.has_invalid == 0
    sm_next = wp.vec2(0.0, 0.0)
    ds_next = wp.vec3(0.0, 0.0, 0.0)
    tm_next = tm_first
    p_next = index_on_ray(vol, p0, dp, tm_first)  # kept with the sample for its scatter
    if solid_derivative:
        q_next = sample_solid_derivative(vol, field, p_next)
        sm_next = wp.vec2(q_next[0], 1.0)
        ds_next = wp.vec3(q_next[1], q_next[2], q_next[3])
    else:
        sm_next = sample_scalar_in(vol, field, p_next, rp.interpolation)
    while j <= j_last:
        a = wp.max(float(j) * h, t_in)
        e = wp.min(float(j + 1) * h, t_out)
        length = e - a
        sm = sm_next
        ds = ds_next
        tm = tm_next  # 0.5 (a + e), as the sample was read
        p = p_next
        if j < j_last:
            tm_next = 0.5 * (wp.max(float(j + 1) * h, t_in) + wp.min(float(j + 2) * h, t_out))
            p_next = index_on_ray(vol, p0, dp, tm_next)
            if solid_derivative:
                q_next = sample_solid_derivative(vol, field, p_next)
                sm_next = wp.vec2(q_next[0], 1.0)
                ds_next = wp.vec3(q_next[1], q_next[2], q_next[3])
            else:
                sm_next = sample_scalar_in(vol, field, p_next, rp.interpolation)
        if length > 0.0:
            s = sm[0]
            m = sm[1]
            if m > 0.0:
                seg = int(0)
                if s >= tf.lo and s <= tf.hi:
                    seg = tf_segment(tf, s)
                rgba = tf_value(tf, tf.rgba, tf.slopes, tf.scalars, s, seg)
                color = wp.vec3(rgba[0], rgba[1], rgba[2])
                if model == MODEL_ABSORPTION:
                    color = wp.vec3(0.0, 0.0, 0.0)
                x = o + tm * d
                gx = wp.vec3(0.0, 0.0, 0.0)
                tf_color = color
                if shaded:
                    gx = gradient(vol, x, rp.interpolation, rp.gradient)
                    color = shade(sh, tf_color, gx, -d)
                # A transparent sample (opacity 0 and, inside the TF's range, a flat opacity: dL/ds = 0)
                # passes only dL/d opacity to its control points; the rest of its adjoint is zeros
                if rgba[3] == 0.0 and (s < tf.lo or s > tf.hi or tf.slopes[seg][3] == 0.0):
                    g_clear = wp.dot(w_rgb, color)
                    if model != MODEL_EMISSION:
                        g_clear = t_front * (g_clear + w[3]) - wp.dot(w, final - acc)
                    g_clear = g_clear * m * length * extinction_derivative(0.0, inv_u)
                    g_clear, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(
                        tf, tf.scalars, tf.slopes, s, seg, wp.vec4(0.0, 0.0, 0.0, g_clear), c_k, c_lo, c_hi, c_plo,
                        c_phi, g_tf, g_pos)
                    j += 1
                    continue
                kappa = extinction(rgba[3], inv_u)
                tau = m * kappa * length
                g_c = wp.vec3(0.0, 0.0, 0.0)
                g_tau = float(0.0)
                alpha = opacity(tau)
                if model == MODEL_EMISSION:
                    g_c = w_rgb * tau
                    g_tau = wp.dot(w_rgb, color)
                else:
                    t_before = t_front
                    if tau != 0.0:  # else T is unchanged
                        t_front = t_front * (1.0 - alpha)
                    t_after = t_front
                    if rgba[3] > 0.0:
                        acc = composite_model(acc, color, alpha, model, 1)  # the forward pass's arithmetic
                    if model != MODEL_ABSORPTION:
                        g_c = w_rgb * (t_before * alpha)
                    # T_{j+1} (v_j - w . B_j) with T_{j+1} B_j = final - acc_{j+1}
                    g_tau = t_after * (wp.dot(w_rgb, color) + w[3]) - wp.dot(w, final - acc)
                g_a = g_tau * m * length * extinction_derivative(rgba[3], inv_u)
                g_shading_x = wp.vec3(0.0, 0.0, 0.0)
                if shaded:
                    adj = shade_adjoint(sh, tf_color, gx, -d, g_c)
                    g_c = adj[0]
                    g_g = adj[1]
                    # A zero dL/d gradient (a transparent sample: g_c = 0) scatters zeros: skipped
                    if g_g[0] != 0.0 or g_g[1] != 0.0 or g_g[2] != 0.0:
                        g_shading_x = gradient_scatter(vol, x, rp.interpolation, rp.gradient, g_g, camera_grad,
                                                       volume_grad, g_vol)
                    g_d = g_d - adj[2]  # to_eye = -d
                    g_l_light = g_l_light + adj[3]
                g_s, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(
                    tf, tf.scalars, tf.slopes, s, seg, wp.vec4(g_c[0], g_c[1], g_c[2], g_a), c_k, c_lo, c_hi, c_plo,
                    c_phi, g_tf, g_pos)
                # The voxels and the sample point get dL/ds = g_s and dL/dm = g_tau kappa length: where
                # both are 0 (a sample where the TF's opacity and its slope are 0) that adds only zeros
                g_m = g_tau * kappa * length
                g_p = wp.vec3(0.0, 0.0, 0.0)
                if solid_derivative:
                    # m = 1 exactly: dL/dp = (ds/dp) g_s, dm/dp = 0 (voxel_adjoint's solid branch)
                    voxel_adjoint(vol, field, p, rp.interpolation, g_s, g_m, s, m, 0, volume_grad * int(g_s != 0.0),
                                  g_vol)
                    g_p = ds * g_s
                else:
                    g_p = voxel_adjoint(vol, field, p, rp.interpolation, g_s, g_m, s, m,
                                        camera_grad * int(g_s != 0.0 or g_m != 0.0), volume_grad * int(g_s != 0.0),
                                        g_vol)
                if camera_grad != 0:
                    # A coordinate clamped to the grid does not move with the ray
                    q = p0 + tm * dp
                    for k in range(3):
                        if q[k] < 0.0 or q[k] > vol.max_index[k]:
                            g_p[k] = 0.0
                    g_x = wp.cw_mul(g_p, vol.inv_spacing) + g_shading_x  # dL/dx, x = o + tm d
                    g_o = g_o + g_x
                    g_d = g_d + tm * g_x
                    g_tm = wp.dot(g_x, d)
                    g_l = g_tau * m * kappa
                    if float(j) * h < t_in:  # a = t_in
                        g_tin += 0.5 * g_tm - g_l
                    if float(j + 1) * h > t_out:  # e = t_out
                        g_tout += 0.5 * g_tm + g_l
        # Early ray termination, as the forward pass
        if acc[3] >= rp.termination:
            break
        j += 1
    tf_flush(c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)

    if camera_grad != 0:
        g_o, g_d = interval_adjoint(cam, vol, row, col, o, d, t_in, t_out, g_tin, g_tout, g_o, g_d)
        g_origin[tid] = g_o
        g_dir[tid] = g_d
        g_light[tid] = g_l_light
