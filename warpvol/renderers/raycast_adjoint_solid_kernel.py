"""The adjoint of the ray caster on its common case: unshaded, trilinear, every voxel valid.

``raycast_adjoint_kernel`` is the general adjoint (shading, nearest reconstruction, invalid voxels
and every model behind runtime branches). ``raycast_adjoint.backward`` launches this kernel instead
where ``shading`` is None (or the model is absorption, which is never shaded), the interpolation is
trilinear and the volume has no invalid voxels (``vol.has_invalid == 0``): the loop the compiler
sees is the general kernel's with those branches gone, and its gradients are the same bit for bit
(the formulas and their order of operations are those of ``raycast_adjoint_kernel``'s docstring).

What the case allows, each exact:

- ``m = 1`` exactly, so every product with ``m`` is dropped (``x * 1 = x`` in IEEE arithmetic) and a
  sample is one read of its cell's eight corners (``sampling.sample_solid``), read a segment ahead
  as in the general kernel;
- ``ds/dp`` (the camera's gradient) only where it is used, at a sample that is not transparent
  (``sample_derivative.corners_value_derivative`` on the corners read a segment before, in cache),
  not at every sample as the general kernel's read-ahead does;
- ``dL/d opacity`` of a transparent sample (TF opacity 0 and, inside the TF's range, a flat
  opacity) is ``(T (w_rgb . c + w_a) - w . (C_final - acc)) l dkappa/da(0)``; in a run of such
  samples ``T`` and ``acc`` do not change, so ``w . (C_final - acc)`` (the same expression, the same
  bits) is kept from the last sample that changed ``acc``, and ``dkappa/da(0)`` once per ray;
- a transparent sample's TF scatter (:func:`clear_scatter`, session 20) adds to the opacity sums
  alone: the general kernel's ``tf_scatter`` adds ``+-0.0`` to the colour and position sums there,
  which changes no sum begun at ``+0.0`` (given finite slopes, which ``TransferFunction``'s
  validation ensures: distinct scalars ``MIN_SCALAR_GAP`` apart). Of the bench view's 2.69 M backward samples (128^3 ->
  256^2) 48 % are transparent, 35 % before a ray's first sample that is not.

How the loop is written (session 13, the same bits; objdump and perf of the module): the read-ahead
keeps the sample's cell (lower-corner index and fractions), so the voxel scatter
(``sample_derivative.corners_scatter``) and ``ds/dp`` take it instead of finding the corner twice
more; ``ds/dp`` is worked out inside the camera's branch (a vector defined in a branch and used
after it went through the stack: two 4-byte stores, an 8-byte load, a failed store forwarding a
sample); the scatter's step in ``i`` is 1 at run time, so the compiler does not merge two corners
into one 8-byte read-modify-write that the previous sample's 4-byte stores cannot forward to; the
TF's arrays (``bucket_first``, ``scalars``, ``rgba``, ``slopes``) are kernel arguments of their
own (``tf_lookup.tf_segment_in``, which ``classification.tf_segment`` calls with the struct's arrays, and
``raycast_adjoint_kernel.tf_value`` and ``tf_scatter``, which take the arrays), as the field is:
an array in a struct keeps its element stride in memory (a stack load and a multiply a load, about
ten TF loads a sample), and no-op ``max(., 0)``es on their indices drop Warp's negative-index wrap.
Session 17: the segment ``tf_segment_in`` returns gets one too (``seg >= 0`` always; its forward
scan hides that from the compiler), so the TF value's, the clear test's and the TF scatter's loads
by ``seg`` take no wrap (a sign test, a stack load of the array's length and an add each).

With the voxels' gradient the loop also prefetches (session 14, the same bits): after the read-ahead
it asks the cache for the four lines of the field's cell ``FIELD_PREFETCH`` samples on and, at a
sample that is not transparent (session 20: nothing is scattered in a transparent run), of the
partial buffer's cell ``SCATTER_PREFETCH`` samples on (``sample_derivative.corners_prefetch``, a
hint that reads and writes nothing; the cell guessed from the ray's last step in flat index). A ray
touches some 150 cells' lines in each array, more than the L1 holds, and the scatter's
read-modify-writes of a partial buffer (four of them take turns by tile) wait on lines that are not
there; the TF kernel, with no scatter, does not prefetch (there the hints cost more than they gain).

Both kernels march with one ``@wp.func``, ``solid_march`` (a sample by ``solid_sample_point``, its
classification and compositing adjoint by ``solid_sample_adjoint``); the TF kernel passes literal
zeros for the camera and voxel flags, so the compiler drops those terms from its copy (a runtime 0,
the solid kernel's, costs about 8 % of the TF-only backward). The ray's set-up and interval terms
are ``raycast_adjoint_ray``'s, shared with the general kernel.

Options
-------
Those of ``raycast_adjoint`` (``shading=None``, ``interpolation="trilinear"``, a volume without NaN
voxels); the general kernel does everything else.
"""

import warp as wp

from ..kernels.classification import TFParams, extinction, opacity
from ..kernels.constants import MODEL_ABSORPTION, MODEL_EMISSION
from ..kernels.geometry import CameraParams
from ..kernels.optical_models import composite_model
from ..kernels.sample_derivative import corners_prefetch, corners_scatter, corners_value_derivative
from ..kernels.sampling import VolumeParams, index_on_ray, lower_corner, trilinear_at
from ..kernels.tf_lookup import tf_segment_in
from .raycast_adjoint_kernel import extinction_derivative, tf_flush, tf_pair_at, tf_scatter, tf_value
from .raycast_adjoint_ray import adjoint_ray, interval_adjoint
from .ray_interval import RayParams

# The adjoint is written by hand: Warp need not generate one
wp.set_module_options({"enable_backward": False})

#: With the voxels' gradient, the cells of the field and of the partial buffer prefetched this many
#: samples past the read-ahead (a guess from the ray's last step in flat index, ``b_next + d (b_next - b)``).
FIELD_PREFETCH = wp.constant(8)
SCATTER_PREFETCH = wp.constant(3)


@wp.func
def solid_sample_point(vol: VolumeParams, field: wp.array(dtype=float), p0: wp.vec3, dp: wp.vec3, h: float,
                       t_in: float, t_out: float, j: int):
    """Segment ``j``'s midpoint ``tm``, its trilinear cell and its sample (``sampling.sample_solid``).

    Parameters
    ----------
    vol : VolumeParams
        The volume (no invalid voxels).
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    p0, dp : wp.vec3
        The ray in index space (``ray_interval``).
    h, t_in, t_out : float
        The sample distance and the ray's interval.
    j : int
        The segment, ``[max(j h, t_in), min((j + 1) h, t_out)]``.

    Returns
    -------
    tuple
        ``tm, b, f, s``: the midpoint, the flat index of the sample's cell's lower corner, the
        sample's fractions in the cell and the sample (``sampling.sample_solid`` bit for bit).
    """
    tm = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
    p = index_on_ray(vol, p0, dp, tm)
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    b = wp.max(k0 * dk + j0 * dj + i0, 0)
    f = wp.vec3(p[0] - float(i0), p[1] - float(j0), p[2] - float(k0))
    return tm, b, f, trilinear_at(field, b, dj, dk, f[0], f[1], f[2])


@wp.func
def solid_sample_adjoint(tf: TFParams, tf_first: wp.array(dtype=int), tf_x: wp.array(dtype=float),
                         tf_rgba: wp.array(dtype=wp.vec4), tf_slope: wp.array(dtype=wp.vec4), model: int, s: float,
                         length: float, w: wp.vec4, final: wp.vec4, t_front: float, acc: wp.vec4, behind: float,
                         clear_slope: float):
    """One sample's classification and compositing adjoint (``raycast_adjoint_kernel``'s formulas, ``m = 1``).

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    tf_first, tf_x, tf_rgba, tf_slope : wp.array
        ``tf.bucket_first``, ``tf.scalars``, ``tf.rgba``, ``tf.slopes`` as kernel arguments (a
        compile-time element stride, where an array in a struct keeps its stride in memory).
    model : int
        The optical model (``constants.MODEL_*``).
    s, length : float
        The sample and its segment's length (> 0).
    w, final : wp.vec4
        The pixel's weights and forward colour.
    t_front : float
        The transmittance in front of the segment.
    acc : wp.vec4
        What is composited in front of it.
    behind : float
        ``w . (final - acc)`` (the same bits; it changes only where ``acc`` does).
    clear_slope : float
        ``dkappa/da`` at ``a = 0``.

    Returns
    -------
    tuple
        ``clear, seg, g, t_front, acc, behind, g_tau, kappa``: 1 for a transparent sample (TF opacity 0
        and, inside the TF's range, a flat opacity; only ``g[3]``, its ``dL/d opacity``, is nonzero and
        the state is unchanged), the TF segment of ``s``, ``dL/d rgba`` of the TF value, the state
        behind the segment, ``dL/dtau`` and the extinction.
    """
    w_rgb = wp.vec3(w[0], w[1], w[2])
    seg = int(0)
    if s >= tf.lo and s <= tf.hi:
        seg = wp.max(tf_segment_in(tf, tf_first, tf_x, s), 0)  # a no-op max (>= 0): no index wraps below
    rgba = tf_value(tf, tf_rgba, tf_slope, tf_x, s, seg)
    color = wp.vec3(rgba[0], rgba[1], rgba[2])
    if model == MODEL_ABSORPTION:
        color = wp.vec3(0.0, 0.0, 0.0)
    if rgba[3] == 0.0 and (s < tf.lo or s > tf.hi or tf_slope[seg][3] == 0.0):
        g_clear = wp.dot(w_rgb, color)
        if model != MODEL_EMISSION:
            g_clear = t_front * (g_clear + w[3]) - behind
        g_clear = g_clear * length * clear_slope
        return 1, seg, wp.vec4(0.0, 0.0, 0.0, g_clear), t_front, acc, behind, 0.0, 0.0
    kappa = extinction(rgba[3], tf.inv_unit_distance)
    tau = kappa * length
    g_c = wp.vec3(0.0, 0.0, 0.0)
    g_tau = float(0.0)
    alpha = opacity(tau)
    if model == MODEL_EMISSION:
        g_c = w_rgb * tau
        g_tau = wp.dot(w_rgb, color)
    else:
        t_before = t_front
        if tau != 0.0:
            t_front = t_front * (1.0 - alpha)
        t_after = t_front
        if rgba[3] > 0.0:
            acc = composite_model(acc, color, alpha, model, 1)
        if model != MODEL_ABSORPTION:
            g_c = w_rgb * (t_before * alpha)
        behind = wp.dot(w, final - acc)
        g_tau = t_after * (wp.dot(w_rgb, color) + w[3]) - behind
    g_a = g_tau * length * extinction_derivative(rgba[3], tf.inv_unit_distance)
    return 0, seg, wp.vec4(g_c[0], g_c[1], g_c[2], g_a), t_front, acc, behind, g_tau, kappa


@wp.func
def clear_scatter(tf: TFParams, xs: wp.array(dtype=float), s: float, i: int, g_a: float, k: int, lo: wp.vec4,
                  hi: wp.vec4, p_lo: float, p_hi: float, g_tf: wp.array(dtype=wp.vec4), g_pos: wp.array(dtype=float)):
    """``raycast_adjoint_kernel.tf_scatter`` of a transparent sample's ``g = (0, 0, 0, g_a)``: only the
    opacities' sums change.

    The other sums are left as they are, which is what ``tf_scatter``'s additions give them, bit for
    bit: a sum begun at ``+0.0`` is never ``-0.0`` (in round-to-nearest ``x + y`` is ``-0.0`` only when
    both are), and ``v + (+-0.0) = v`` for any other ``v``; the colour lanes add ``(1 - f) 0`` and
    ``f 0`` (``+-0.0``, ``f`` finite), the positions ``dL/ds (f - 1)`` and ``-dL/ds f`` with
    ``dL/ds = g . slope = +-0.0`` (the segment's opacity slope is 0 where a sample inside the TF's
    range is transparent, its colour slopes finite: ``TransferFunction`` keeps its distinct scalars
    ``MIN_SCALAR_GAP`` apart), and outside the range ``dL/ds`` stays 0.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    xs : wp.array(dtype=float)
        ``tf.scalars``.
    s : float
        The sample's scalar.
    i : int
        Its segment where ``tf.lo <= s <= tf.hi`` (>= 0).
    g_a : float
        Its ``dL/d opacity``.
    k, lo, hi, p_lo, p_hi : int, wp.vec4, wp.vec4, float, float
        ``tf_scatter``'s cached pair.
    g_tf, g_pos : wp.array
        The launch's TF partial gradients.

    Returns
    -------
    tuple
        ``k, lo, hi, p_lo, p_hi``: the cache.
    """
    x_lo = xs[i]  # read before the pair's write-back, as tf_scatter does
    width = xs[i + 1] - x_lo
    k, lo, hi, p_lo, p_hi = tf_pair_at(tf, s, i, k, lo, hi, p_lo, p_hi, g_tf, g_pos)
    if s < tf.lo:
        lo[3] = lo[3] + g_a
    elif s > tf.hi:
        hi[3] = hi[3] + g_a
    else:
        f = float(0.0)
        if width > 0.0:
            f = (s - x_lo) / width
        lo[3] = lo[3] + (1.0 - f) * g_a
        hi[3] = hi[3] + f * g_a
    return k, lo, hi, p_lo, p_hi


@wp.func
def solid_march(vol: VolumeParams, tf: TFParams, rp: RayParams, field: wp.array(dtype=float),
                tf_first: wp.array(dtype=int), tf_x: wp.array(dtype=float), tf_rgba: wp.array(dtype=wp.vec4),
                tf_slope: wp.array(dtype=wp.vec4), p0: wp.vec3,
                dp: wp.vec3, d: wp.vec3, t_in: float, t_out: float, w: wp.vec4, final: wp.vec4, camera_grad: int,
                volume_grad: int, g_tf: wp.array(dtype=wp.vec4), g_pos: wp.array(dtype=float),
                g_vol: wp.array(dtype=float)):
    """The adjoint march of one ray front to back: the TF's gradients added to ``g_tf``, ``g_pos``, the
    voxels' to ``g_vol`` (``volume_grad``), the samples' ``dL/do``, ``dL/dd``, ``dL/dt_in``, ``dL/dt_out``
    returned (``camera_grad``; zeros else).

    Parameters
    ----------
    vol, tf, rp : VolumeParams, TFParams, RayParams
        The forward pass's volume, transfer function and settings.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    tf_first, tf_x, tf_rgba, tf_slope : wp.array
        ``tf.bucket_first``, ``tf.scalars``, ``tf.rgba``, ``tf.slopes``.
    p0, dp, d : wp.vec3
        The ray (``ray_interval``'s index-space start and step, the unit direction).
    t_in, t_out : float
        Its interval.
    w, final : wp.vec4
        The pixel's weights and forward colour.
    camera_grad, volume_grad : int
        Nonzero: the camera's terms; the voxels' scatter.
    g_tf, g_pos, g_vol : wp.array
        The launch's partial gradients (added to; ``g_vol`` unused without ``volume_grad``).

    Returns
    -------
    tuple
        ``g_o, g_d, g_tin, g_tout``.
    """
    h = rp.step
    j_first = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    model = rp.model
    clear_slope = extinction_derivative(0.0, tf.inv_unit_distance)  # dkappa/da at a = 0
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    behind = wp.dot(w, final - acc)  # w . (C_final - acc): changes only where acc does
    t_front = float(1.0)
    g_o = wp.vec3(0.0, 0.0, 0.0)
    g_d = wp.vec3(0.0, 0.0, 0.0)
    g_tin = float(0.0)
    g_tout = float(0.0)
    c_k = int(-1)
    c_lo = wp.vec4(0.0, 0.0, 0.0, 0.0)
    c_hi = wp.vec4(0.0, 0.0, 0.0, 0.0)
    c_plo = float(0.0)
    c_phi = float(0.0)
    j = j_first
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    tm_next, b_next, f_next, s_next = solid_sample_point(vol, field, p0, dp, h, t_in, t_out, j)
    while j <= j_last:
        length = wp.min(float(j + 1) * h, t_out) - wp.max(float(j) * h, t_in)
        s = s_next
        tm = tm_next
        b = b_next
        f = f_next
        if j < j_last:
            tm_next, b_next, f_next, s_next = solid_sample_point(vol, field, p0, dp, h, t_in, t_out, j + 1)
            if volume_grad != 0:  # the field's lines a few samples on (a hint)
                corners_prefetch(field, b_next + FIELD_PREFETCH * (b_next - b), dj, dk)
        if length > 0.0:
            clear, seg, g, t_front, acc, behind, g_tau, kappa = solid_sample_adjoint(
                tf, tf_first, tf_x, tf_rgba, tf_slope, model, s, length, w, final, t_front, acc, behind, clear_slope)
            if clear != 0:  # only dL/d opacity (a call of its own: the compiler drops the zeros)
                c_k, c_lo, c_hi, c_plo, c_phi = clear_scatter(tf, tf_x, s, seg, g[3], c_k, c_lo, c_hi, c_plo, c_phi,
                                                              g_tf, g_pos)  # the opacity sums alone
                j += 1
                continue
            if volume_grad != 0:  # the partial buffer's lines a few samples on (a hint; not in transparent runs)
                corners_prefetch(g_vol, b_next + SCATTER_PREFETCH * (b_next - b), dj, dk)
            g_s, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(tf, tf_x, tf_slope, s, seg, g, c_k, c_lo, c_hi, c_plo,
                                                            c_phi, g_tf, g_pos)
            if volume_grad != 0 and g_s != 0.0:
                corners_scatter(g_vol, b, wp.max(wp.min(vol.row_stride, 1), 0), dj, dk, f[0], f[1], f[2], g_s)
            if camera_grad != 0:  # ds/dp where it is used (the eight corners again, loaded a segment ago)
                sd = corners_value_derivative(field, b, dj, dk, f[0], f[1], f[2])
                g_p = wp.vec3(sd[1], sd[2], sd[3]) * g_s
                q = p0 + tm * dp
                for k in range(3):
                    if q[k] < 0.0 or q[k] > vol.max_index[k]:
                        g_p[k] = 0.0
                g_x = wp.cw_mul(g_p, vol.inv_spacing) + wp.vec3(0.0, 0.0, 0.0)
                g_o = g_o + g_x
                g_d = g_d + tm * g_x
                g_tm = wp.dot(g_x, d)
                g_l = g_tau * kappa
                if float(j) * h < t_in:
                    g_tin += 0.5 * g_tm - g_l
                if float(j + 1) * h > t_out:
                    g_tout += 0.5 * g_tm + g_l
        if acc[3] >= rp.termination:
            break
        j += 1
    tf_flush(c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)
    return g_o, g_d, g_tin, g_tout


@wp.kernel
def raycast_adjoint_solid_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, rp: RayParams, band_first: int,
                                 band_stride: int, row_count: int, block: int, field: wp.array(dtype=float),
                                 tf_first: wp.array(dtype=int), tf_x: wp.array(dtype=float),
                                 tf_rgba: wp.array(dtype=wp.vec4), tf_slope: wp.array(dtype=wp.vec4),
                                 image: wp.array(dtype=wp.vec4), weights: wp.array(dtype=wp.vec4), camera_grad: int,
                                 volume_grad: int, g_tf: wp.array(dtype=wp.vec4), g_pos: wp.array(dtype=float),
                                 g_vol: wp.array(dtype=float), g_origin: wp.array(dtype=wp.vec3),
                                 g_dir: wp.array(dtype=wp.vec3), g_light: wp.array(dtype=wp.vec3)):
    """One ray per thread: ``raycast_adjoint_kernel`` without shading, nearest and invalid voxels.

    Parameters
    ----------
    cam, vol, tf, rp : CameraParams, VolumeParams, TFParams, RayParams
        The forward pass's camera, volume (``has_invalid == 0``), transfer function and settings
        (trilinear).
    band_first, band_stride, row_count, block : int
        As for ``raycast_adjoint_kernel``: the launch's bands of ``block`` rows.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    tf_first, tf_x, tf_rgba, tf_slope : wp.array
        ``tf.bucket_first``, ``tf.scalars``, ``tf.rgba``, ``tf.slopes`` (``raycast_adjoint.backward`` passes them).
    image, weights : wp.array(dtype=wp.vec4)
        The forward pass's pixels and ``dL/d rgba``.
    camera_grad, volume_grad : int
        Nonzero: write ``g_origin`` and ``g_dir``; add to ``g_vol``.
    g_tf, g_pos, g_vol : wp.array
        The launch's partial gradients (added to).
    g_origin, g_dir, g_light : wp.array(dtype=wp.vec3)
        Per pixel, as for ``raycast_adjoint_kernel`` (``g_light`` is written 0: nothing is shaded).
    """
    row, col, tid, o, d, p0, dp, t_in, t_out, w, live = adjoint_ray(wp.tid(), cam, vol, rp, band_first, band_stride,
                                                                    row_count, block, weights)
    g_origin[tid] = wp.vec3(0.0, 0.0, 0.0)
    g_dir[tid] = wp.vec3(0.0, 0.0, 0.0)
    g_light[tid] = wp.vec3(0.0, 0.0, 0.0)
    if live == 0:
        return  # no ray, or the pixel is not in the loss
    final = image[tid]
    g_o, g_d, g_tin, g_tout = solid_march(vol, tf, rp, field, tf_first, tf_x, tf_rgba, tf_slope, p0, dp, d, t_in,
                                          t_out, w, final, camera_grad, volume_grad, g_tf, g_pos, g_vol)
    if camera_grad != 0:
        g_o, g_d = interval_adjoint(cam, vol, row, col, o, d, t_in, t_out, g_tin, g_tout, g_o, g_d)
        g_origin[tid] = g_o
        g_dir[tid] = g_d


@wp.kernel
def raycast_adjoint_tf_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, rp: RayParams, band_first: int,
                              band_stride: int, row_count: int, block: int, field: wp.array(dtype=float),
                              tf_first: wp.array(dtype=int), tf_x: wp.array(dtype=float),
                              tf_rgba: wp.array(dtype=wp.vec4), tf_slope: wp.array(dtype=wp.vec4),
                              image: wp.array(dtype=wp.vec4), weights: wp.array(dtype=wp.vec4),
                              g_tf: wp.array(dtype=wp.vec4), g_pos: wp.array(dtype=float)):
    """``raycast_adjoint_solid_kernel`` for the TF's gradients alone (``img.backward(w, camera=False,
    volume=False)``, what a TF fit needs): the same march and TF scatter, no voxel or camera terms.

    Parameters
    ----------
    cam, vol, tf, rp : CameraParams, VolumeParams, TFParams, RayParams
        As for ``raycast_adjoint_solid_kernel``.
    band_first, band_stride, row_count, block : int
        The launch's bands of ``block`` rows.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    tf_first, tf_x, tf_rgba, tf_slope : wp.array
        ``tf.bucket_first``, ``tf.scalars``, ``tf.rgba``, ``tf.slopes`` (``raycast_adjoint.backward`` passes them).
    image, weights : wp.array(dtype=wp.vec4)
        The forward pass's pixels and ``dL/d rgba``.
    g_tf, g_pos : wp.array
        The launch's partial TF gradients (added to).
    """
    row, col, tid, o, d, p0, dp, t_in, t_out, w, live = adjoint_ray(wp.tid(), cam, vol, rp, band_first, band_stride,
                                                                    row_count, block, weights)
    if live == 0:
        return
    g_o, g_d, g_tin, g_tout = solid_march(vol, tf, rp, field, tf_first, tf_x, tf_rgba, tf_slope, p0, dp, d, t_in,
                                          t_out, w, image[tid], 0, 0, g_tf, g_pos, g_pos)
