"""The ray caster's kernel for shaded emission-absorption (``shading=wv.Phong(...)``, post, front to back).

``raycast_shaded_kernel`` renders the general ``raycast_kernel``'s image bit for bit: the same
sampling, classification (step table or exact), gradient, Blinn-Phong and compositing arithmetic in
the same order; what changes is the work around it. Empty space is found by walking the macro cells
along the ray (``macrocells.cell_walk_step``), as the unshaded ``raycast_composite_kernel`` does;
the loop carries only this scene's state, so its values stay in registers; the half vector of the
highlight is normalised once per ray (``shading.half_vector``: ``to_eye`` is the same along a ray);
the gradient is taken only where the sample's opacity is above 0 (a sample of zero opacity adds
exactly nothing), and central differences convert each coordinate once per sign
(``sampling.gradient_central``: 12 index conversions instead of 18, no branches on the scheme).
With ``gradient="cached"`` (trilinear) each sample reads its value and its gradient from the same 8
loads of the gradient volume's ``(f, D)`` (``gradient_volume.sample_packed``, the same bits as the
scalar sample and the interpolated differences taken apart); so does the default ``"central"``
where it is evaluated through the gradient volume (``renderers.gradient_cache``, which chooses).
That case, the default render's, runs ``raycast_shaded_packed_kernel`` instead, the same image from
a module of its own with the gradient volume's builder (``renderers.raycast_shaded_packed_kernel``).

Session 10, also bit for bit: where samples are packed and a step table is used
(``gradient="cached"`` and the default ``"central"`` where it is cached; the default render itself
runs the same loop in ``raycast_shaded_packed_kernel``), full segments in cells that are not empty
run in a hot loop of their own, ported from ``raycast_composite_kernel``: four segments of one cell
are sampled (``sample_packed``) and looked up (``step_table_lookup_in``, the table's nodes as the
array argument ``cells``) before the first is composited (:func:`composite_shaded_solid`, the
arithmetic of :func:`composite_shaded_segment` at ``m = 1``), the walk inline; and each CPU thread
casts ``rays`` (``RAYS_PER_THREAD``, 8) consecutive rays. Tried in the hot loop and dropped
(single-thread CPU, both kernels in one process, 128^3 -> 256^2 bench, ratio to the kept loop): the
value first from lane 0 and the gradient lanes only for visible samples (18 % of the samples have
opacity 0) 1.07-1.09; the blends in scalar form instead of ``vec4`` lanes 1.07 (the same bits either
way). The highlight's ``pow`` (a call into ``powf`` for every visible sample with ``|n.h| >= y_0``,
0.466 at the default ``k_s`` 0.3 and ``shininess`` 32) costs 10-13 % of the frame (measured by
dropping it); squaring for an integer ``shininess`` saved about as much (median per-round ratio
0.88, ratio of minima 0.98) but rounds differently from ``powf``, so it would need a stated,
recorded and tested bound: not done.
"""

import warp as wp

from ..kernels.classification import (StepTableParams, TFParams, extinction, opacity, step_table_lookup,
                                      step_table_lookup_in, tf_eval)
from ..kernels.compositing import composite_premultiplied_front_to_back
from ..kernels.constants import (GRADIENT_CACHED, INFINITE_DISTANCE, INTERP_TRILINEAR, MODEL_EMISSION_ABSORPTION,
                                 SKIP_EMPTY_FLAGS)
from ..kernels.finite_math import max_finite, min_finite
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.macrocells import (MacroCellParams, cell_index, cell_of, cell_walk_direction, cell_walk_exits,
                                  cell_walk_step)
from ..kernels.optical_models import composite_model
from ..kernels.gradient_volume import sample_packed
from ..kernels.sampling import VolumeParams, index_on_ray, sample_scalar, shading_gradient, world_to_index
from ..kernels.shading import ShadingParams, half_vector, shade_half
from .raycast_kernel import RayParams, ray_interval

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: Rays each CPU thread casts in turn (the ``rays`` argument; 1 on a GPU): Warp's CPU loop copies the
#: kernel's arguments for every thread (as ``raycast_composite_kernel.RAYS_PER_THREAD``; its own
#: constant, so a shaded render does not import the unshaded module).
RAYS_PER_THREAD = 8


@wp.func
def composite_shaded_sample(acc: wp.vec4, vol: VolumeParams, tf: TFParams, st: StepTableParams, sh: ShadingParams,
                            rp: RayParams, s: float, m: float, length: float, full: int, x: wp.vec3,
                            half: wp.vec4, g: wp.vec3, packed: int) -> wp.vec4:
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
    g : wp.vec3
        The gradient at ``x`` where ``packed`` (read with the sample, ``sample_packed``).
    packed : int
        Nonzero: ``g`` is the gradient; 0: take it here where it is needed.
    """
    seg = wp.vec4(0.0, 0.0, 0.0, -1.0)
    if full != 0:
        seg = table_segment(st, s, m)
    return composite_shaded_segment(acc, vol, tf, sh, rp, seg, s, m, length, x, half, g, packed)


@wp.func
def table_segment(st: StepTableParams, s: float, m: float) -> wp.vec4:
    """A full segment's ``(c alpha, alpha)`` from the step table; alpha ``-1``: classify exactly
    (no table, a cell marked exact, or ``m < 1``).

    Parameters
    ----------
    st : StepTableParams
        The step table (``size == 0``: none).
    s, m : float
        The scalar and material fraction.
    """
    if m == 1.0 and st.size > 0:
        return step_table_lookup(st, s)
    return wp.vec4(0.0, 0.0, 0.0, -1.0)


@wp.func
def composite_shaded_segment(acc: wp.vec4, vol: VolumeParams, tf: TFParams, sh: ShadingParams, rp: RayParams,
                             seg: wp.vec4, s: float, m: float, length: float, x: wp.vec3, half: wp.vec4, g: wp.vec3,
                             packed: int) -> wp.vec4:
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
        The sample's world point.
    half : wp.vec4
        The ray's ``half_vector``.
    g : wp.vec3
        The gradient at ``x`` where ``packed``.
    packed : int
        Nonzero: ``g`` is the gradient; 0: take it here where it is needed.
    """
    if seg[3] > 0.0:
        lit = shade_half(sh, wp.vec3(seg[0], seg[1], seg[2]) / seg[3], sample_gradient(vol, rp, x, g, packed),
                         half) * seg[3]
        return composite_premultiplied_front_to_back(acc, wp.vec4(lit[0], lit[1], lit[2], seg[3]))
    if seg[3] < 0.0 and m > 0.0:
        rgba = tf_eval(tf, s)
        if rgba[3] > 0.0:
            alpha = opacity(m * extinction(rgba[3], tf.inv_unit_distance) * length)
            color = shade_half(sh, wp.vec3(rgba[0], rgba[1], rgba[2]), sample_gradient(vol, rp, x, g, packed), half)
            return composite_model(acc, color, alpha, MODEL_EMISSION_ABSORPTION, 1)
    return acc


@wp.func
def composite_shaded_solid(acc: wp.vec4, tf: TFParams, sh: ShadingParams, seg: wp.vec4, s: float, length: float,
                           g: wp.vec3, half: wp.vec4) -> wp.vec4:
    """:func:`composite_shaded_segment` of a full segment of solid material (``m == 1``) whose gradient
    ``g`` came with the sample (``packed``): the same arithmetic without the tests of ``m`` and
    ``packed`` (the hot loop tests them once per ray).

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity in front of the sample.
    tf : TFParams
        The transfer function.
    sh : ShadingParams
        Blinn-Phong.
    seg : wp.vec4
        The step table's ``(c alpha, alpha)`` (alpha ``-1``: classify exactly).
    s, length : float
        The scalar and the segment's length.
    g : wp.vec3
        The gradient at the sample.
    half : wp.vec4
        The ray's ``half_vector``.
    """
    if seg[3] > 0.0:
        lit = shade_half(sh, wp.vec3(seg[0], seg[1], seg[2]) / seg[3], g, half) * seg[3]
        return composite_premultiplied_front_to_back(acc, wp.vec4(lit[0], lit[1], lit[2], seg[3]))
    if seg[3] < 0.0:
        rgba = tf_eval(tf, s)
        if rgba[3] > 0.0:
            alpha = opacity(extinction(rgba[3], tf.inv_unit_distance) * length)  # m = 1: 1 * x is x
            color = shade_half(sh, wp.vec3(rgba[0], rgba[1], rgba[2]), g, half)
            return composite_model(acc, color, alpha, MODEL_EMISSION_ABSORPTION, 1)
    return acc


@wp.func
def sample_gradient(vol: VolumeParams, rp: RayParams, x: wp.vec3, g: wp.vec3, packed: int) -> wp.vec3:
    """The shading gradient at the world point ``x``: ``g`` where it came with the sample (``packed``),
    else ``shading_gradient`` (computed only here, where the sample is visible).

    Parameters
    ----------
    vol : VolumeParams
        The field.
    rp : RayParams
        ``rp.interpolation`` and ``rp.gradient``.
    x : wp.vec3
        The sample's world point.
    g : wp.vec3
        The gradient read with the sample (``packed`` nonzero).
    packed : int
        Nonzero where ``g`` is the gradient.
    """
    if packed != 0:
        return g
    return shading_gradient(vol, x, rp.interpolation, rp.gradient)


@wp.func
def sample_with_gradient(vol: VolumeParams, gvol: wp.array(dtype=wp.vec4), p0: wp.vec3, dp: wp.vec3, o: wp.vec3,
                         d: wp.vec3, t: float, rp: RayParams, packed: int) -> wp.vec4:
    """``(s, m, ...)`` at ray parameter ``t``: ``packed``: ``(s, g_x, g_y, g_z)`` (``m = 1``) from the gradient
    volume's ``(f, D)`` (``gradient_volume.sample_packed``, the bits of ``sample_scalar`` and of
    ``gradient="cached"``); else ``(s, m, 0, 0)`` from ``sample_scalar``.

    Parameters
    ----------
    vol : VolumeParams
        The field.
    gvol : wp.array(dtype=wp.vec4)
        ``vol.gradients`` as a kernel argument (``gradient_volume.sample_packed``).
    p0, dp : wp.vec3
        The ray in index space.
    o, d : wp.vec3
        The ray in the kernel frame (the gradient's world point ``o + t d``).
    t : float
        The ray parameter.
    rp : RayParams
        ``rp.interpolation``.
    packed : int
        Nonzero: read the gradient volume.
    """
    p = index_on_ray(vol, p0, dp, t)
    if packed != 0:
        return sample_packed(vol, gvol, p, world_to_index(vol, o + t * d))
    sm = sample_scalar(vol, p, rp.interpolation)
    return wp.vec4(sm[0], sm[1], 0.0, 0.0)


@wp.func
def packed_s_m(sg: wp.vec4, packed: int) -> wp.vec2:
    """``(s, m)`` of :func:`sample_with_gradient`'s result.

    Parameters
    ----------
    sg : wp.vec4
        Its result.
    packed : int
        As passed to it.
    """
    if packed != 0:
        return wp.vec2(sg[0], 1.0)
    return wp.vec2(sg[0], sg[1])


@wp.kernel
def raycast_shaded_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams,
                          mc: MacroCellParams, sh: ShadingParams, rp: RayParams, ray_offset: int, row_first: int,
                          row_count: int, block: int, rays: int, ray_count: int, gvol: wp.array(dtype=wp.vec4),
                          cells: wp.array(dtype=wp.vec4), out_rgba: wp.array(dtype=wp.vec4),
                          out_samples: wp.array(dtype=int)):
    """``raycast_kernel`` specialised to shaded emission-absorption: post-classified, front to back,
    empty cells flagged (or no skipping), a volume or a labels volume sampled nearest.

    The hot loop (``gradient_volume.sample_packed`` with a step table): full segments whose
    midpoints lie in cells that are not empty run in an inner loop of their own, as in
    ``raycast_composite_kernel``: it walks on across faces inline, samples and looks up four
    segments of one cell before compositing the first (four chains of loads in flight) and leaves
    partial segments, empty cells and the runs beyond them to the general iteration. A segment is
    composited exactly when, and in the order, the general iteration composites it (the same walk
    state decides its cell), with the same ``@wp.func``s (:func:`composite_shaded_solid` is
    :func:`composite_shaded_segment` at ``m = 1``), so the image and ``samples`` are unchanged. Each
    thread casts ``rays`` consecutive rays (one copy of the kernel's arguments for all of them).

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
    gvol : wp.array(dtype=wp.vec4)
        ``vol.gradients`` (a kernel argument: a compile-time element stride for its loads).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells`` (a kernel argument, likewise).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels, indexed ``row * W + col``.
    out_samples : wp.array(dtype=int)
        Samples taken per pixel (gradient lookups not counted).
    """
    # gradient="cached" (trilinear): each sample's value and gradient from one set of 8 loads
    packed = int(rp.gradient == GRADIENT_CACHED and rp.interpolation == INTERP_TRILINEAR
                 and vol.gradients.shape[0] > 1 and vol.has_invalid == 0)
    hot = packed != 0 and st.size > 0  # the hot loop: solid material, packed samples, a step table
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
        # Walk the macro cells along the ray, starting in the cell of the first segment's midpoint
        t_first = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
        c = cell_of(mc, index_on_ray(vol, p0, dp, t_first))
        exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
        t_exit = wp.min(exits[0], wp.min(exits[1], exits[2]))
        cell_empty = mc.empty_flat[cell_index(mc, c)] != wp.uint8(0)
        step_cell = cell_walk_direction(inv_dp)
        if not skipping:
            t_exit = float(INFINITE_DISTANCE)
            cell_empty = False
        done = bool(False)
        while j <= j_last and not done:
            if hot and not cell_empty:
                # Full segments in cells that are not empty, four of one cell sampled and looked up
                # before the first is composited; the rest goes to the general iteration below
                while True:
                    start = float(j) * h
                    end = float(j + 1) * h
                    if start < t_in or end > t_out:
                        break
                    tm = 0.5 * (start + end)
                    while tm >= t_exit:
                        c, exits, t_exit, cell_empty = cell_walk_step(mc, vol, c, exits, step_cell, p0, inv_dp)
                    if cell_empty:
                        break
                    end2 = float(j + 2) * h
                    end3 = float(j + 3) * h
                    end4 = float(j + 4) * h
                    tm4 = 0.5 * (end3 + end4)
                    if end4 <= t_out and tm4 < t_exit:
                        tm2 = 0.5 * (end + end2)
                        tm3 = 0.5 * (end2 + end3)
                        q1 = sample_packed(vol, gvol, index_on_ray(vol, p0, dp, tm), world_to_index(vol, o + tm * d))
                        q2 = sample_packed(vol, gvol, index_on_ray(vol, p0, dp, tm2), world_to_index(vol, o + tm2 * d))
                        q3 = sample_packed(vol, gvol, index_on_ray(vol, p0, dp, tm3), world_to_index(vol, o + tm3 * d))
                        q4 = sample_packed(vol, gvol, index_on_ray(vol, p0, dp, tm4), world_to_index(vol, o + tm4 * d))
                        seg1 = step_table_lookup_in(st, cells, q1[0])
                        seg2 = step_table_lookup_in(st, cells, q2[0])
                        seg3 = step_table_lookup_in(st, cells, q3[0])
                        seg4 = step_table_lookup_in(st, cells, q4[0])
                        samples += 1
                        acc = composite_shaded_solid(acc, tf, sh, seg1, q1[0], end - start, wp.vec3(q1[1], q1[2], q1[3]),
                                                     half)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        samples += 1
                        acc = composite_shaded_solid(acc, tf, sh, seg2, q2[0], end2 - end, wp.vec3(q2[1], q2[2], q2[3]),
                                                     half)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        samples += 1
                        acc = composite_shaded_solid(acc, tf, sh, seg3, q3[0], end3 - end2,
                                                     wp.vec3(q3[1], q3[2], q3[3]), half)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        samples += 1
                        acc = composite_shaded_solid(acc, tf, sh, seg4, q4[0], end4 - end3,
                                                     wp.vec3(q4[1], q4[2], q4[3]), half)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        j += 4
                        continue
                    q = sample_packed(vol, gvol, index_on_ray(vol, p0, dp, tm), world_to_index(vol, o + tm * d))
                    samples += 1
                    acc = composite_shaded_solid(acc, tf, sh, step_table_lookup_in(st, cells, q[0]), q[0], end - start,
                                                 wp.vec3(q[1], q[2], q[3]), half)
                    if acc[3] >= rp.termination:
                        done = True
                        break
                    j += 1
                if done or j > j_last:
                    break
            start = float(j) * h
            end = float(j + 1) * h
            a = max_finite(start, t_in)
            e = min_finite(end, t_out)
            length = e - a
            if length <= 0.0:
                j += 1
                continue
            tm = 0.5 * (a + e)
            # Walk on to the cell holding this midpoint; an empty cell is jumped over whole
            while tm >= t_exit:
                c, exits, t_exit, cell_empty = cell_walk_step(mc, vol, c, exits, step_cell, p0, inv_dp)
            if cell_empty:
                j = wp.max(j + 1, int(wp.floor(t_exit * inv_h - 0.5)) + 1)
                continue
            # Two full segments in non-empty cells, both visible: their gradients and shading are
            # computed side by side (two independent chains the CPU overlaps), then composited in order
            start2 = end
            end2 = float(j + 2) * h
            tm2 = 0.5 * (start2 + end2)
            if start >= t_in and end2 <= t_out:
                c2 = c
                exits2 = exits
                t_exit2 = t_exit
                empty2 = cell_empty
                while tm2 >= t_exit2:
                    c2, exits2, t_exit2, empty2 = cell_walk_step(mc, vol, c2, exits2, step_cell, p0, inv_dp)
                if not empty2:
                    c = c2
                    exits = exits2
                    t_exit = t_exit2
                    cell_empty = empty2
                    sg1 = sample_with_gradient(vol, gvol, p0, dp, o, d, tm, rp, packed)
                    sg2 = sample_with_gradient(vol, gvol, p0, dp, o, d, tm2, rp, packed)
                    sm1 = packed_s_m(sg1, packed)
                    sm2 = packed_s_m(sg2, packed)
                    g1 = wp.vec3(sg1[1], sg1[2], sg1[3])
                    g2 = wp.vec3(sg2[1], sg2[2], sg2[3])
                    seg1 = table_segment(st, sm1[0], sm1[1])
                    seg2 = table_segment(st, sm2[0], sm2[1])
                    samples += 1
                    if seg1[3] > 0.0 and seg2[3] > 0.0:
                        if packed == 0:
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
                                                       o + tm * d, half, g1, packed)
                        if acc[3] >= rp.termination:
                            break
                        samples += 1
                        acc = composite_shaded_segment(acc, vol, tf, sh, rp, seg2, sm2[0], sm2[1], end2 - start2,
                                                       o + tm2 * d, half, g2, packed)
                    if acc[3] >= rp.termination:
                        break
                    j += 2
                    continue
            sg = sample_with_gradient(vol, gvol, p0, dp, o, d, tm, rp, packed)
            sm = packed_s_m(sg, packed)
            samples += 1
            full = int(start >= t_in and end <= t_out)
            acc = composite_shaded_sample(acc, vol, tf, st, sh, rp, sm[0], sm[1], length, full, o + tm * d, half,
                                          wp.vec3(sg[1], sg[2], sg[3]), packed)
            if acc[3] >= rp.termination:
                break
            j += 1
        out_rgba[tid] = acc
        out_samples[tid] = samples
