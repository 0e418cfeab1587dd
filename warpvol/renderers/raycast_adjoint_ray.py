"""The adjoint kernels' per-ray parts: a launch thread's ray and its loss weights, and the camera's
gradient through the ray's interval.

``adjoint_ray`` is the set-up every adjoint kernel starts with (the forward pass's pixel, ray and
``[t_in, t_out]``); ``interval_adjoint`` ends the camera's gradient: ``t_in = max(entry, 0)`` and
``t_out`` are the box faces' ``t = (face - o_k) / d_k`` on axes ``k``, so ``dt/do_k = -1 / d_k``
and ``dt/dd_k = -t / d_k``; in perspective ``d = D / |D|`` (``D = f + U r + V up``) and the kernel
writes ``(g_d - d (d . g_d)) / |D|``, the per-pixel factor of ``raycast_adjoint._camera_gradient``'s
sums. The same arithmetic, in the same order, as the kernels had inline (the same bits).

Options
-------
None: the kernels' (``raycast_adjoint_kernel``, ``raycast_adjoint_solid_kernel``) settings pass through.
"""

import warp as wp

from ..kernels.constants import INFINITE_DISTANCE
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.sampling import VolumeParams
from .ray_interval import RayParams, ray_interval

# The adjoint is written by hand: Warp need not generate one
wp.set_module_options({"enable_backward": False})


@wp.func
def box_face_axes(o: wp.vec3, d: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> wp.vec2i:
    """The axes of the faces where the ray enters and leaves the box (``geometry.ray_box``'s slabs);
    -1 where no face bounds it.

    Parameters
    ----------
    o, d : wp.vec3
        The ray.
    lo, hi : wp.vec3
        The box.
    """
    t0 = float(-INFINITE_DISTANCE)
    t1 = float(INFINITE_DISTANCE)
    a0 = int(-1)
    a1 = int(-1)
    for a in range(3):
        if wp.abs(d[a]) >= 1.0e-30:
            inv = 1.0 / d[a]
            ta = (lo[a] - o[a]) * inv
            tb = (hi[a] - o[a]) * inv
            if wp.min(ta, tb) > t0:
                t0 = wp.min(ta, tb)
                a0 = a
            if wp.max(ta, tb) < t1:
                t1 = wp.max(ta, tb)
                a1 = a
    return wp.vec2i(a0, a1)


@wp.func
def adjoint_ray(thread: int, cam: CameraParams, vol: VolumeParams, rp: RayParams, band_first: int, band_stride: int,
                row_count: int, block: int, weights: wp.array(dtype=wp.vec4)):
    """The ray of launch thread ``thread`` (bands of ``block`` rows) and its loss weights.

    Parameters
    ----------
    thread : int
        The kernel's ``wp.tid()``.
    cam, vol, rp : CameraParams, VolumeParams, RayParams
        The forward pass's camera, volume and settings.
    band_first, band_stride, row_count, block : int
        The launch's bands: band ``band_first + band_stride k`` of ``block`` rows is the ``k``-th.
    weights : wp.array(dtype=wp.vec4)
        ``dL/d rgba`` per pixel (read only where the ray meets the volume).

    Returns
    -------
    tuple
        ``row, col, tid, o, d, p0, dp, t_in, t_out, w, live``: the pixel, its flat index, the ray
        (``ray_interval``'s origin, index-space start and step), its interval, its weights and 1 where
        the ray meets the volume and the pixel is in the loss (``w != 0``), else 0.
    """
    band_rays = block * cam.width
    k = thread // band_rays
    pixel = pixel_in_blocks((band_first + band_stride * k) * band_rays + thread - k * band_rays, 0, row_count,
                            cam.width, block)
    row = pixel[0]
    col = pixel[1]
    tid = row * cam.width + col
    o0, d = camera_ray(cam, row, col)
    o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
    w = wp.vec4(0.0, 0.0, 0.0, 0.0)
    live = int(0)
    if t_out > t_in:
        w = weights[tid]
        if w[0] != 0.0 or w[1] != 0.0 or w[2] != 0.0 or w[3] != 0.0:
            live = 1
    return row, col, tid, o, d, p0, dp, t_in, t_out, w, live


@wp.func
def interval_adjoint(cam: CameraParams, vol: VolumeParams, row: int, col: int, o: wp.vec3, d: wp.vec3,
                     t_in: float, t_out: float, g_tin: float, g_tout: float, g_o: wp.vec3, g_d: wp.vec3):
    """Add ``dL/dt_in`` and ``dL/dt_out`` to the ray's origin and direction gradients.

    Parameters
    ----------
    cam, vol : CameraParams, VolumeParams
        The forward pass's camera and volume.
    row, col : int
        The pixel.
    o, d : wp.vec3
        The ray (``ray_interval``'s origin, unit direction).
    t_in, t_out : float
        Its interval.
    g_tin, g_tout : float
        ``dL/dt_in``, ``dL/dt_out``.
    g_o, g_d : wp.vec3
        ``dL/do``, ``dL/dd`` of the samples.

    Returns
    -------
    tuple
        ``g_o, g_d``: what the kernel writes to ``g_origin`` and ``g_dir`` (in perspective
        ``(g_d - d (d . g_d)) / |D|``).
    """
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
    return g_o, g_d
