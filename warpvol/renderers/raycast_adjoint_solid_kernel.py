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
  (``sample_derivative.sample_solid_derivative`` on the corners read a segment before, in cache),
  not at every sample as the general kernel's read-ahead does;
- ``dL/d opacity`` of a transparent sample (TF opacity 0 and, inside the TF's range, a flat
  opacity) is ``(T (w_rgb . c + w_a) - w . (C_final - acc)) l dkappa/da(0)``; in a run of such
  samples ``T`` and ``acc`` do not change, so ``w . (C_final - acc)`` (the same expression, the same
  bits) is kept from the last sample that changed ``acc``, and ``dkappa/da(0)`` once per ray.

Options
-------
Those of ``raycast_adjoint`` (``shading=None``, ``interpolation="trilinear"``, a volume without NaN
voxels); the general kernel does everything else.
"""

import warp as wp

from ..kernels.classification import TFParams, extinction, opacity, tf_segment
from ..kernels.constants import MODEL_ABSORPTION, MODEL_EMISSION, INTERP_TRILINEAR
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.optical_models import composite_model
from ..kernels.sample_derivative import sample_solid_derivative
from ..kernels.sampling import VolumeParams, index_on_ray, sample_solid
from .raycast_adjoint_kernel import box_face_axes, extinction_derivative, tf_flush, tf_scatter, tf_value, voxel_adjoint
from .raycast_kernel import RayParams, ray_interval

# The adjoint is written by hand: Warp need not generate one
wp.set_module_options({"enable_backward": False})


@wp.kernel
def raycast_adjoint_solid_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, rp: RayParams, band_first: int,
                                 band_stride: int, row_count: int, block: int, field: wp.array(dtype=float),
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
        ``vol.field_flat`` (a compile-time stride).
    image, weights : wp.array(dtype=wp.vec4)
        The forward pass's pixels and ``dL/d rgba``.
    camera_grad, volume_grad : int
        Nonzero: write ``g_origin`` and ``g_dir``; add to ``g_vol``.
    g_tf, g_pos, g_vol : wp.array
        The launch's partial gradients (added to).
    g_origin, g_dir, g_light : wp.array(dtype=wp.vec3)
        Per pixel, as for ``raycast_adjoint_kernel`` (``g_light`` is written 0: nothing is shaded).
    """
    band_rays = block * cam.width
    k = wp.tid() // band_rays
    pixel = pixel_in_blocks((band_first + band_stride * k) * band_rays + wp.tid() - k * band_rays, 0, row_count,
                            cam.width, block)
    row = pixel[0]
    col = pixel[1]
    tid = row * cam.width + col
    o0, d = camera_ray(cam, row, col)
    o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
    g_origin[tid] = wp.vec3(0.0, 0.0, 0.0)
    g_dir[tid] = wp.vec3(0.0, 0.0, 0.0)
    g_light[tid] = wp.vec3(0.0, 0.0, 0.0)
    if t_out <= t_in:
        return
    w = weights[tid]
    if w[0] == 0.0 and w[1] == 0.0 and w[2] == 0.0 and w[3] == 0.0:
        return  # the pixel is not in the loss
    w_rgb = wp.vec3(w[0], w[1], w[2])
    h = rp.step
    j_first = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    model = rp.model
    inv_u = tf.inv_unit_distance
    clear_slope = extinction_derivative(0.0, inv_u)  # dkappa/da at a = 0

    final = image[tid]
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
    tm_next = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
    p_next = index_on_ray(vol, p0, dp, tm_next)
    s_next = sample_solid(vol, field, p_next)
    while j <= j_last:
        a = wp.max(float(j) * h, t_in)
        e = wp.min(float(j + 1) * h, t_out)
        length = e - a
        s = s_next
        tm = tm_next
        p = p_next
        if j < j_last:
            tm_next = 0.5 * (wp.max(float(j + 1) * h, t_in) + wp.min(float(j + 2) * h, t_out))
            p_next = index_on_ray(vol, p0, dp, tm_next)
            s_next = sample_solid(vol, field, p_next)
        if length > 0.0:
            seg = int(0)
            if s >= tf.lo and s <= tf.hi:
                seg = tf_segment(tf, s)
            rgba = tf_value(tf, s, seg)
            color = wp.vec3(rgba[0], rgba[1], rgba[2])
            if model == MODEL_ABSORPTION:
                color = wp.vec3(0.0, 0.0, 0.0)
            if rgba[3] == 0.0 and (s < tf.lo or s > tf.hi or tf.slopes[seg][3] == 0.0):
                g_clear = wp.dot(w_rgb, color)
                if model != MODEL_EMISSION:
                    g_clear = t_front * (g_clear + w[3]) - behind
                g_clear = g_clear * length * clear_slope
                g_clear, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(
                    tf, s, seg, wp.vec4(0.0, 0.0, 0.0, g_clear), c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)
                j += 1
                continue
            kappa = extinction(rgba[3], inv_u)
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
            g_a = g_tau * length * extinction_derivative(rgba[3], inv_u)
            g_s, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(
                tf, s, seg, wp.vec4(g_c[0], g_c[1], g_c[2], g_a), c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)
            ds = wp.vec3(0.0, 0.0, 0.0)
            if camera_grad != 0:  # ds/dp where it is used (the eight corners again, loaded a segment ago)
                sd = sample_solid_derivative(vol, field, p)
                ds = wp.vec3(sd[1], sd[2], sd[3])
            if volume_grad != 0 and g_s != 0.0:
                voxel_adjoint(vol, field, p, INTERP_TRILINEAR, g_s, 0.0, s, 1.0, 0, 1, g_vol)
            if camera_grad != 0:
                g_p = ds * g_s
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

    if camera_grad != 0:
        axes = box_face_axes(o, d, vol.box_lo, vol.box_hi)
        if axes[0] >= 0 and t_in > 0.0:
            k = axes[0]
            g_o[k] = g_o[k] - g_tin / d[k]
            g_d[k] = g_d[k] - g_tin * t_in / d[k]
        if axes[1] >= 0:
            k = axes[1]
            g_o[k] = g_o[k] - g_tout / d[k]
            g_d[k] = g_d[k] - g_tout * t_out / d[k]
        if cam.parallel == 0:
            u = 2.0 * (float(col) + 0.5) / float(cam.width) - 1.0
            v = 1.0 - 2.0 * (float(row) + 0.5) / float(cam.height)
            big_d = cam.forward + (u * cam.half_width) * cam.right + (v * cam.half_height) * cam.up
            g_d = (g_d - d * wp.dot(d, g_d)) / wp.length(big_d)
        g_origin[tid] = g_o
        g_dir[tid] = g_d


@wp.kernel
def raycast_adjoint_tf_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, rp: RayParams, band_first: int,
                              band_stride: int, row_count: int, block: int, field: wp.array(dtype=float),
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
    image, weights : wp.array(dtype=wp.vec4)
        The forward pass's pixels and ``dL/d rgba``.
    g_tf, g_pos : wp.array
        The launch's partial TF gradients (added to).
    """
    band_rays = block * cam.width
    k = wp.tid() // band_rays
    pixel = pixel_in_blocks((band_first + band_stride * k) * band_rays + wp.tid() - k * band_rays, 0, row_count,
                            cam.width, block)
    row = pixel[0]
    col = pixel[1]
    tid = row * cam.width + col
    o0, d = camera_ray(cam, row, col)
    o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
    if t_out <= t_in:
        return
    w = weights[tid]
    if w[0] == 0.0 and w[1] == 0.0 and w[2] == 0.0 and w[3] == 0.0:
        return
    w_rgb = wp.vec3(w[0], w[1], w[2])
    h = rp.step
    j_first = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    model = rp.model
    inv_u = tf.inv_unit_distance
    clear_slope = extinction_derivative(0.0, inv_u)

    final = image[tid]
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    behind = wp.dot(w, final - acc)
    t_front = float(1.0)
    c_k = int(-1)
    c_lo = wp.vec4(0.0, 0.0, 0.0, 0.0)
    c_hi = wp.vec4(0.0, 0.0, 0.0, 0.0)
    c_plo = float(0.0)
    c_phi = float(0.0)
    j = j_first
    tm_next = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
    s_next = sample_solid(vol, field, index_on_ray(vol, p0, dp, tm_next))
    while j <= j_last:
        a = wp.max(float(j) * h, t_in)
        e = wp.min(float(j + 1) * h, t_out)
        length = e - a
        s = s_next
        if j < j_last:
            tm_next = 0.5 * (wp.max(float(j + 1) * h, t_in) + wp.min(float(j + 2) * h, t_out))
            s_next = sample_solid(vol, field, index_on_ray(vol, p0, dp, tm_next))
        if length > 0.0:
            seg = int(0)
            if s >= tf.lo and s <= tf.hi:
                seg = tf_segment(tf, s)
            rgba = tf_value(tf, s, seg)
            color = wp.vec3(rgba[0], rgba[1], rgba[2])
            if model == MODEL_ABSORPTION:
                color = wp.vec3(0.0, 0.0, 0.0)
            if rgba[3] == 0.0 and (s < tf.lo or s > tf.hi or tf.slopes[seg][3] == 0.0):
                g_clear = wp.dot(w_rgb, color)
                if model != MODEL_EMISSION:
                    g_clear = t_front * (g_clear + w[3]) - behind
                g_clear = g_clear * length * clear_slope
                g_clear, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(
                    tf, s, seg, wp.vec4(0.0, 0.0, 0.0, g_clear), c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)
                j += 1
                continue
            kappa = extinction(rgba[3], inv_u)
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
            g_a = g_tau * length * extinction_derivative(rgba[3], inv_u)
            g_s, c_k, c_lo, c_hi, c_plo, c_phi = tf_scatter(
                tf, s, seg, wp.vec4(g_c[0], g_c[1], g_c[2], g_a), c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)
        if acc[3] >= rp.termination:
            break
        j += 1
    tf_flush(c_k, c_lo, c_hi, c_plo, c_phi, g_tf, g_pos)
