"""The ray caster's kernel for shaded emission-absorption (``shading=wv.Phong(...)``, post, front to back).

``raycast_shaded_kernel`` renders the general ``raycast_kernel``'s image bit for bit: the same
sampling, classification (step table or exact), gradient, Blinn-Phong and compositing arithmetic in
the same order; what changes is the work around it. Empty space is found by looking each segment's
macro cell up (``cell_walk.cell_containing``, a multiply per axis; its one-voxel apron makes a
midpoint on a face exact in either cell) and crossing a run of empty cells face by face
(``cell_walk_step``), as the unshaded ``raycast_composite_kernel`` and the packed kernel do (session
17; the walk before it: the same images, ``info["samples"]`` fewer by midpoints on a face);
the loop carries only this scene's state, so its values stay in registers; the half vector of the
highlight is normalised once per ray (``shading.half_vector``: ``to_eye`` is the same along a ray);
the gradient is taken only where the sample's opacity is above 0 (a sample of zero opacity adds
exactly nothing), and central differences convert each coordinate once per sign
(``sampling.gradient_central``: 12 index conversions instead of 18, no branches on the scheme).
Scenes whose every sample reads the gradient volume (``gradient="cached"``, trilinear, no invalid
voxels, and the default ``"central"`` where it is evaluated through the gradient volume:
``renderers.gradient_cache`` chooses) run ``raycast_shaded_packed_kernel`` instead, the default
render's kernel in a module of its own (each sample's value and gradient from one set of 8 loads of
``(f, D)``, and a hot loop for a step table); this kernel renders the rest: gradients evaluated
directly (``"central"`` over ``gradient_cache.CENTRAL_CACHE_BYTES``, ``"forward"``,
``"interpolated"``), nearest reconstruction and volumes with invalid voxels. Each CPU thread casts
``rays`` (``RAYS_PER_THREAD``, 8) consecutive rays (Warp's CPU loop copies the kernel's arguments
once per thread).

The highlight (``shading.highlight``) raises ``|n.h|`` to an integer ``shininess`` by squaring in
float64 (session 11): within 1 float32 ulp of ``y^p`` where ``powf`` took 10-13 % of the frame
(measured by dropping it); its bound against ``powf`` is in ``kernels.shading`` and
``img.info["highlight_bound"]``. A non-integer ``shininess`` keeps ``powf``. It saves about half
the ``powf`` (5 of 10.4 ns a call): frame ratios 0.95-0.98 (one thread, 128^3 -> 256^2, medians of 11
alternated frames; docs/conventions.md).
"""

import warp as wp

from ..kernels.classification import StepTableParams, TFParams, extinction, opacity, table_segment, tf_eval
from ..kernels.compositing import composite_premultiplied_front_to_back
from ..kernels.constants import MODEL_EMISSION_ABSORPTION, SKIP_EMPTY_FLAGS
from ..kernels.finite_math import max_finite, min_finite
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.cell_walk import (MacroCellParams, cell_containing, cell_index, cell_walk_direction, empty_run_exit,
                                 point_cell_flag)
from ..kernels.optical_models import composite_model
from ..kernels.sampling import VolumeParams, index_on_ray, sample_scalar, shading_gradient
from ..kernels.shading import ShadingParams, half_vector, shade_half
from .ray_interval import RayParams, ray_interval

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: Rays each CPU thread casts in turn (the ``rays`` argument; 1 on a GPU): Warp's CPU loop copies the
#: kernel's arguments for every thread (as ``raycast_composite_kernel.RAYS_PER_THREAD``; its own
#: constant, so a shaded render does not import the unshaded module).
RAYS_PER_THREAD = 8


@wp.func
def composite_shaded_sample(acc: wp.vec4, vol: VolumeParams, tf: TFParams, st: StepTableParams, sh: ShadingParams,
                            rp: RayParams, s: float, m: float, length: float, full: int, x: wp.vec3,
                            half: wp.vec4) -> wp.vec4:
    """Composite one shaded, post-classified emission-absorption sample behind ``acc``.

    As the general kernel: a full segment of solid material takes ``(c alpha, alpha)`` from the step
    table (unless its cell is marked exact) and is shaded as ``shade(c alpha / alpha) alpha`` (Phong
    is linear in the colour); every other sample is classified exactly. Only a sample of opacity
    above 0 takes the gradient (``shading_gradient`` at the world point ``x``).

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity in front of the sample.
    vol : VolumeParams
        The field (the gradient).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size == 0``: none).
    sh : ShadingParams
        Blinn-Phong.
    rp : RayParams
        ``rp.interpolation`` and ``rp.gradient``.
    s, m : float
        The reconstructed scalar and material fraction.
    length : float
        The segment's length.
    full : int
        Nonzero when ``length`` is exactly the step.
    x : wp.vec3
        The sample's world point (kernel frame).
    half : wp.vec4
        The ray's ``half_vector``.
    """
    seg = wp.vec4(0.0, 0.0, 0.0, -1.0)
    if full != 0:
        seg = table_segment(st, s, m)
    return composite_shaded_segment(acc, vol, tf, sh, rp, seg, s, m, length, x, half)


@wp.func
def composite_shaded_segment(acc: wp.vec4, vol: VolumeParams, tf: TFParams, sh: ShadingParams, rp: RayParams,
                             seg: wp.vec4, s: float, m: float, length: float, x: wp.vec3, half: wp.vec4) -> wp.vec4:
    """:func:`composite_shaded_sample` once the table is read: ``seg`` the table's entry, or alpha
    ``-1`` to classify exactly.

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity in front of the sample.
    vol : VolumeParams
        The field (the gradient).
    tf : TFParams
        The transfer function.
    sh : ShadingParams
        Blinn-Phong.
    rp : RayParams
        ``rp.interpolation`` and ``rp.gradient``.
    seg : wp.vec4
        ``table_segment`` (or alpha ``-1``).
    s, m, length : float
        The scalar, the material fraction and the segment's length.
    x : wp.vec3
        The sample's world point (the gradient is taken there, only where the sample is visible).
    half : wp.vec4
        The ray's ``half_vector``.
    """
    if seg[3] > 0.0:
        lit = shade_half(sh, wp.vec3(seg[0], seg[1], seg[2]) / seg[3],
                         shading_gradient(vol, x, rp.interpolation, rp.gradient), half) * seg[3]
        return composite_premultiplied_front_to_back(acc, wp.vec4(lit[0], lit[1], lit[2], seg[3]))
    if seg[3] < 0.0 and m > 0.0:
        rgba = tf_eval(tf, s)
        if rgba[3] > 0.0:
            alpha = opacity(m * extinction(rgba[3], tf.inv_unit_distance) * length)
            color = shade_half(sh, wp.vec3(rgba[0], rgba[1], rgba[2]),
                               shading_gradient(vol, x, rp.interpolation, rp.gradient), half)
            return composite_model(acc, color, alpha, MODEL_EMISSION_ABSORPTION, 1)
    return acc


@wp.kernel
def raycast_shaded_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams,
                          mc: MacroCellParams, sh: ShadingParams, rp: RayParams, ray_offset: int, row_first: int,
                          row_count: int, block: int, rays: int, ray_count: int, out_rgba: wp.array(dtype=wp.vec4),
                          out_samples: wp.array(dtype=int)):
    """``raycast_kernel`` specialised to shaded emission-absorption: post-classified, front to back,
    empty cells flagged (or no skipping), a volume or a labels volume sampled nearest.

    The gradient is computed directly (``shading_gradient``) where a sample is visible; scenes whose
    samples all read the gradient volume run ``raycast_shaded_packed_kernel`` instead. Each thread
    casts ``rays`` consecutive rays (one copy of the kernel's arguments for all of them).

    Parameters
    ----------
    cam : CameraParams
        The camera in the kernel frame (``scene_params.camera_params``).
    vol : VolumeParams
        The volume (``scene_params.volume_params``); rays are clipped to ``vol.box_lo ... vol.box_hi``.
    tf : TFParams
        The transfer function (no gradient terms).
    st : StepTableParams
        The step table (``size == 0``: none).
    mc : MacroCellParams
        The macro-cell grid (``SKIP_EMPTY_FLAGS``, or any other mode for no skipping).
    sh : ShadingParams
        Blinn-Phong (``sh.enabled`` is not read: this kernel always shades).
    rp : RayParams
        The per-render settings (``interpolation``, ``gradient``, ``step``, ``termination``, clipping,
        jitter).
    ray_offset : int
        The tile's first thread: thread ``q`` casts rays ``(q + ray_offset) rays ...`` of the visiting
        order, ``rays`` of them (fewer at ``ray_count``).
    row_first, row_count : int
        The image rows cast.
    block : int
        Rays are cast in ``block`` x ``block`` squares of pixels (``geometry.pixel_in_blocks``).
    rays : int
        Rays cast one after the other by each thread (:data:`RAYS_PER_THREAD` on the CPU, 1 on a GPU).
    ray_count : int
        The rays cast (``row_count`` times the width): a thread's last rays stop there.
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels, indexed ``row * W + col``.
    out_samples : wp.array(dtype=int)
        Samples taken per pixel (gradient lookups not counted).
    """
    skipping = mc.mode == SKIP_EMPTY_FLAGS
    h = rp.step
    inv_h = 1.0 / h
    ray_first = (wp.tid() + ray_offset) * rays
    for ray in range(ray_first, wp.min(ray_first + rays, ray_count)):
        pixel = pixel_in_blocks(ray, row_first, row_count, cam.width, block)
        tid = pixel[0] * cam.width + pixel[1]
        o0, d = camera_ray(cam, pixel[0], pixel[1])
        o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, pixel[0], pixel[1])
        if t_out <= t_in:
            out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
            out_samples[tid] = 0
            continue

        j = int(wp.floor(t_in / h))
        j_last = int(wp.ceil(t_out / h)) - 1
        half = half_vector(sh, -d)
        acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
        samples = int(0)
        step_cell = cell_walk_direction(inv_dp)  # crossing a run of empty cells face by face
        t_last = 0.5 * (wp.max(float(j_last) * h, t_in) + t_out)  # a run of empty cells past it skips nothing
        while j <= j_last:
            start = float(j) * h
            end = float(j + 1) * h
            a = max_finite(start, t_in)
            e = min_finite(end, t_out)
            length = e - a
            if length <= 0.0:
                j += 1
                continue
            tm = 0.5 * (a + e)
            p = index_on_ray(vol, p0, dp, tm)
            if skipping:
                c = cell_containing(mc, p)  # the midpoint's cell looked up (its apron makes it exact)
                if mc.empty_flat[cell_index(mc, c)] != wp.uint8(0):
                    # Cross the run of empty cells ahead, then skip to the first segment whose midpoint
                    # may lie past it
                    t_skip = empty_run_exit(mc, vol, c, step_cell, p0, inv_dp, t_last)
                    j = wp.max(j + 1, int(wp.floor(t_skip * inv_h - 0.5)) + 1)
                    continue
            # Two full segments in non-empty cells, both visible: their gradients and shading are
            # computed side by side (two independent chains the CPU overlaps), then composited in order
            start2 = end
            end2 = float(j + 2) * h
            tm2 = 0.5 * (start2 + end2)
            if start >= t_in and end2 <= t_out:
                p2 = index_on_ray(vol, p0, dp, tm2)
                empty2 = False
                if skipping:
                    empty2 = point_cell_flag(mc, p2) != wp.uint8(0)
                if not empty2:
                    sm1 = sample_scalar(vol, p, rp.interpolation)
                    sm2 = sample_scalar(vol, p2, rp.interpolation)
                    seg1 = table_segment(st, sm1[0], sm1[1])
                    seg2 = table_segment(st, sm2[0], sm2[1])
                    samples += 1
                    if seg1[3] > 0.0 and seg2[3] > 0.0:
                        g1 = shading_gradient(vol, o + tm * d, rp.interpolation, rp.gradient)
                        g2 = shading_gradient(vol, o + tm2 * d, rp.interpolation, rp.gradient)
                        lit1 = shade_half(sh, wp.vec3(seg1[0], seg1[1], seg1[2]) / seg1[3], g1, half) * seg1[3]
                        lit2 = shade_half(sh, wp.vec3(seg2[0], seg2[1], seg2[2]) / seg2[3], g2, half) * seg2[3]
                        acc = composite_premultiplied_front_to_back(acc, wp.vec4(lit1[0], lit1[1], lit1[2], seg1[3]))
                        if acc[3] >= rp.termination:
                            break
                        samples += 1
                        acc = composite_premultiplied_front_to_back(acc, wp.vec4(lit2[0], lit2[1], lit2[2], seg2[3]))
                    else:
                        acc = composite_shaded_segment(acc, vol, tf, sh, rp, seg1, sm1[0], sm1[1], length,
                                                       o + tm * d, half)
                        if acc[3] >= rp.termination:
                            break
                        samples += 1
                        acc = composite_shaded_segment(acc, vol, tf, sh, rp, seg2, sm2[0], sm2[1], end2 - start2,
                                                       o + tm2 * d, half)
                    if acc[3] >= rp.termination:
                        break
                    j += 2
                    continue
            sm = sample_scalar(vol, p, rp.interpolation)
            samples += 1
            full = int(start >= t_in and end <= t_out)
            acc = composite_shaded_sample(acc, vol, tf, st, sh, rp, sm[0], sm[1], length, full, o + tm * d, half)
            if acc[3] >= rp.termination:
                break
            j += 1
        out_rgba[tid] = acc
        out_samples[tid] = samples
