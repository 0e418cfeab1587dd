"""The shaded kernel for the default render, a Warp module of its own: ``raycast_shaded_packed_kernel``.

Shaded emission-absorption whose every sample reads its value and gradient from the gradient
volume's ``(f, D)`` (``gradient_volume.sample_packed``): the default ``gradient="central"`` where
``renderers.gradient_cache`` evaluates it through the gradient volume, and ``gradient="cached"``,
trilinear, on a volume without invalid voxels. Every such scene runs this kernel
(renderers/raycast_route.py, ``packed``); ``raycast_shaded_kernel`` renders the other shaded scenes (gradients evaluated directly)
and no longer has a packed case (removed in session 10: it duplicated this module). The image is
the general ``raycast_kernel``'s bit for bit, the sample counts too up to midpoints on a cell face
(session 17, below; tested against it). Kept out of
this module: the direct and interpolated differences at the sample (``sampling.shading_gradient``),
the scalar sample and the optical models' switch (``composite_model`` is ``composite_front_to_back``
for emission-absorption, front to back). Full segments in cells that are not empty run in a hot
loop for a step table, ported from ``raycast_composite_kernel``: four segments whose cells are not
empty are sampled (``sample_packed``) and looked up (``step_table_lookup_in``, the table's nodes as
the array argument ``cells``) before the first is composited; each CPU thread casts ``rays``
(``RAYS_PER_THREAD``, 8) consecutive rays. Tried in the hot loop and dropped
(single-thread CPU, 128^3 -> 256^2 bench, ratio to the kept loop; measured in session 10 on the
then-packed case of ``raycast_shaded_kernel``, the same loop): the value first from lane 0 and the
gradient lanes only for visible samples (18 % of the samples have opacity 0) 1.07-1.09; the blends
in scalar form instead of ``vec4`` lanes 1.07 (the same bits either way).
Before the four samples the hot loop prefetches the gradient volume's corner rows of the four
samples :data:`PACKED_PREFETCH` samples on (session 14, ``gradient_volume.prefetch_packed_four``, a
cache hint: the same bits): single thread, 256^3 -> 512^2, per-round B/A medians 0.925 (bench) and
0.90 (zero_min), 8 rounds (docs/conventions.md, "Shaded emission-absorption": the distances tried).

Session 17 (shade17): each segment looks its midpoint's macro cell up (``cell_walk.cell_containing``,
a multiply per axis; ``point_cell_flag``) instead of walking the cells along the ray (Amanatides &
Woo, ``cell_walk_step``), as ``raycast_composite_kernel`` does since session 17: no per-ray walk
set-up and no data-dependent face-crossing loop per segment. The image is the same bit for bit
(the cells' one-voxel apron holds every voxel a midpoint within rounding of a face reads, whichever
cell it finds); ``info["samples"]`` may differ by such midpoints, each adding exactly nothing (11 of
1.35e7 on the 256^3 -> 512^2 bench frame, 0 on zero_min, 1 of 2.2e6 on the CT head). A segment in an
empty cell crosses the run of empty cells ahead face by face (``cell_walk.empty_run_exit``, shared
with ``raycast_shaded_kernel``: up to the first cell that is not empty or past the last segment's
midpoint) and skips to the first segment past the run. Single thread, alternating process pairs against the walk:
256^3 -> 512^2 bench 0.86, zero_min 0.86, the CT head at 256^2 (``warpvol render``) 0.94 the CPU time
(docs/conventions.md, "Shaded emission-absorption").

Why a module of its own: Warp compiles a module's kernels together, on the first launch of any of
them where neither the kernel cache nor a shipped object (``kernel_store``) has it, and the compile
grows with the module's generated C++. The default ``warpvol render`` (the CT head, shaded,
``"central"`` cached) launches this kernel and the gradient volume's builder,
``voxel_central_gradient_kernel``, which lives here for that reason: one module, 235 KB of C++
against 326 KB for ``raycast_shaded_kernel``'s before session 10, 6.5-7.9 s of compile CPU against
10.5-13.0 s on the shared 2-core machine (``gradient_volume.sample_packed_split`` keeps the general
``sampling.gradient_interpolated`` and ``sample_scalar`` out of it; docs/conventions.md,
"Start-up"). The frame is no slower: 128^3 -> 512^2, one thread, against ``raycast_shaded_kernel``
in one process, per-round ratio 0.88 (0.78-1.02, 7 alternating rounds).
"""

import warp as wp

from ..kernels.compositing import composite_front_to_back, composite_premultiplied_front_to_back
from ..kernels.constants import SKIP_EMPTY_FLAGS
from ..kernels.finite_math import max_finite, min_finite
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.gradient_volume import prefetch_packed_four, sample_packed
from ..kernels.shading import ShadingParams, half_vector, shade_half
from ..kernels.cell_walk import (MacroCellParams, cell_containing, cell_index, cell_walk_direction, empty_run_exit,
                                 point_cell_flag)
from ..kernels.tf_lookup import (StepTableParams, TFParams, extinction, opacity, step_table_lookup_in, table_segment,
                                 tf_eval)
from ..kernels.volume_index import VolumeParams, index_on_ray, world_to_index
from .ray_interval import RayParams, ray_interval

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: Rays each CPU thread casts in turn (the ``rays`` argument; 1 on a GPU), as
#: ``raycast_shaded_kernel.RAYS_PER_THREAD``: its own constant, so the default render does not
#: import the general shaded module (``raycast_composite_kernel`` keeps its own likewise).
RAYS_PER_THREAD = 8

#: The hot loop prefetches the gradient volume's corner rows of the four samples this many samples
#: after the four it takes (``gradient_volume.prefetch_packed_four``).
PACKED_PREFETCH = wp.constant(4)


@wp.kernel
def voxel_central_gradient_kernel(field: wp.array3d(dtype=float), inv_spacing: wp.vec3, k_offset: int,
                                  out: wp.array(dtype=wp.vec4)):
    """``out[(k ny + j) nx + i] = (f, D)[k, j, i]``: the voxel's value and its central differences,
    clamped at the border (``kernels.gradient_volume``; built here, so a default shaded render
    loads one module).

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The scalar field, ``(nz, ny, nx)``, all voxels valid.
    inv_spacing : wp.vec3
        ``1 / d`` in world ``(x, y, z)`` order (float32, as ``VolumeParams.inv_spacing``).
    k_offset : int
        The first slice ``k`` of this launch (tiles of slices, ``_parallel.launch_tiles``).
    out : wp.array(dtype=wp.vec4)
        ``nz ny nx`` ``(f, D_x, D_y, D_z)``: the value, then the gradient in scalar units per world unit,
        world ``(x, y, z)`` order.
    """
    k, j, i = wp.tid()
    k = k + k_offset
    nz = field.shape[0]
    ny = field.shape[1]
    nx = field.shape[2]
    # (f+ - f-) (0.5 / d): the operations of sampling.cell_differences, so both routes give the same bits
    gx = (field[k, j, wp.min(i + 1, nx - 1)] - field[k, j, wp.max(i - 1, 0)]) * (0.5 * inv_spacing[0])
    gy = (field[k, wp.min(j + 1, ny - 1), i] - field[k, wp.max(j - 1, 0), i]) * (0.5 * inv_spacing[1])
    gz = (field[wp.min(k + 1, nz - 1), j, i] - field[wp.max(k - 1, 0), j, i]) * (0.5 * inv_spacing[2])
    out[(k * ny + j) * nx + i] = wp.vec4(field[k, j, i], gx, gy, gz)


@wp.func
def composite_packed_segment(acc: wp.vec4, tf: TFParams, sh: ShadingParams, seg: wp.vec4, s: float, m: float,
                             length: float, half: wp.vec4, g: wp.vec3) -> wp.vec4:
    """``raycast_shaded_kernel.composite_shaded_segment`` with the gradient ``g`` read with the sample
    (not computed where it is needed).

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity in front of the sample.
    tf : TFParams
        The transfer function.
    sh : ShadingParams
        Blinn-Phong.
    seg : wp.vec4
        ``table_segment`` (or alpha ``-1``: classify exactly).
    s, m, length : float
        The scalar, the material fraction (1) and the segment's length.
    half : wp.vec4
        The ray's ``half_vector``.
    g : wp.vec3
        The gradient at the sample.
    """
    if seg[3] > 0.0:
        lit = shade_half(sh, wp.vec3(seg[0], seg[1], seg[2]) / seg[3], g, half) * seg[3]
        return composite_premultiplied_front_to_back(acc, wp.vec4(lit[0], lit[1], lit[2], seg[3]))
    if seg[3] < 0.0 and m > 0.0:
        rgba = tf_eval(tf, s)
        if rgba[3] > 0.0:
            alpha = opacity(m * extinction(rgba[3], tf.inv_unit_distance) * length)
            color = shade_half(sh, wp.vec3(rgba[0], rgba[1], rgba[2]), g, half)
            return composite_front_to_back(acc, color, alpha)  # composite_model, emission-absorption
    return acc


@wp.kernel
def raycast_shaded_packed_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams,
                                 mc: MacroCellParams, sh: ShadingParams, rp: RayParams, ray_offset: int,
                                 row_first: int, row_count: int, block: int, rays: int, ray_count: int,
                                 gvol: wp.array(dtype=wp.vec4), cells: wp.array(dtype=wp.vec4),
                                 out_rgba: wp.array(dtype=wp.vec4), out_samples: wp.array(dtype=int)):
    """``raycast_shaded_kernel``'s loop where every sample is read from the gradient volume.

    With a hot loop (with a step table: full segments in cells that are not empty, four whose
    cells are not empty sampled and looked up before the first is composited, with
    :func:`composite_packed_segment` at ``m = 1``, ``1 * x`` being ``x``) and ``rays`` rays a thread;
    ``raycast_shaded_kernel``'s arguments and ``gvol``, ``cells``. Where ``raycast_shaded_kernel``
    walks the macro cells along the ray, each segment here looks its midpoint's cell up
    (``cell_containing``): a midpoint within rounding of a face may find the neighbouring cell, whose
    apron holds the voxels it reads, so a segment is skipped only where it adds exactly nothing (the
    same image bit for bit; the sample count may differ by such segments). A segment in an empty cell
    crosses the run of empty cells ahead face by face (``cell_walk_step``, up to the last segment's
    midpoint) and skips to the first segment whose midpoint may lie past it.

    Parameters
    ----------
    cam : CameraParams
        The camera in the kernel frame (``scene_params.camera_params``).
    vol : VolumeParams
        The volume, no invalid voxels, with its gradient volume; rays are clipped to ``vol.box_lo ... vol.box_hi``.
    tf : TFParams
        The transfer function (no gradient terms).
    st : StepTableParams
        The step table (``size == 0``: none).
    mc : MacroCellParams
        The macro-cell grid (``SKIP_EMPTY_FLAGS``, or any other mode for no skipping).
    sh : ShadingParams
        Blinn-Phong.
    rp : RayParams
        The per-render settings (``step``, ``termination``, clipping, jitter; trilinear and
        ``GRADIENT_CACHED`` implied).
    ray_offset : int
        The tile's first thread: thread ``q`` casts rays ``(q + ray_offset) rays ...`` of the visiting
        order, ``rays`` of them (fewer at ``ray_count``).
    row_first, row_count : int
        The image rows cast.
    block : int
        Rays are cast in ``block`` x ``block`` squares of pixels (``geometry.pixel_in_blocks``).
    rays : int
        Rays cast one after the other by each thread (:data:`RAYS_PER_THREAD` on the CPU).
    ray_count : int
        The rays cast (``row_count`` times the width): a thread's last rays stop there.
    gvol : wp.array(dtype=wp.vec4)
        ``vol.gradients`` (the gradient volume, not the dummy).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells`` (a kernel argument: a compile-time element stride for its loads).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels, indexed ``row * W + col``.
    out_samples : wp.array(dtype=int)
        Samples taken per pixel.
    """
    hot = st.size > 0  # the hot loop: packed samples and a step table
    skipping = mc.mode == SKIP_EMPTY_FLAGS
    h = rp.step
    inv_h = 1.0 / h
    # A 2-D launch (threads, 1): Warp then compiles one copy of the kernel, not also a second one with
    # compile-time array strides, which its loads (flat_loads.vec4_at) do not need
    thread, _column = wp.tid()
    ray_first = (thread + ray_offset) * rays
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
        done = bool(False)
        while j <= j_last and not done:
            if hot:
                # The hot loop: full segments whose midpoints' cells (looked up) are not empty
                while True:
                    start = float(j) * h
                    end = float(j + 1) * h
                    if start < t_in or end > t_out:
                        break
                    tm = 0.5 * (start + end)
                    p1 = index_on_ray(vol, p0, dp, tm)
                    if skipping:
                        if point_cell_flag(mc, p1) != wp.uint8(0):
                            break
                    end2 = float(j + 2) * h
                    end3 = float(j + 3) * h
                    end4 = float(j + 4) * h
                    if end4 <= t_out:
                        tm2 = 0.5 * (end + end2)
                        tm3 = 0.5 * (end2 + end3)
                        tm4 = 0.5 * (end3 + end4)
                        p2 = index_on_ray(vol, p0, dp, tm2)
                        p3 = index_on_ray(vol, p0, dp, tm3)
                        p4 = index_on_ray(vol, p0, dp, tm4)
                        whole = True
                        if skipping:
                            whole = (point_cell_flag(mc, p2) | point_cell_flag(mc, p3)
                                     | point_cell_flag(mc, p4)) == wp.uint8(0)
                        if whole:
                            ahead = float(PACKED_PREFETCH) * h
                            prefetch_packed_four(gvol, p0, dp,
                                                 wp.vec4(tm + ahead, tm2 + ahead, tm3 + ahead, tm4 + ahead),
                                                 wp.max(vol.row_stride, 1), wp.max(vol.slice_stride, 1))
                            q1 = sample_packed(vol, gvol, p1, world_to_index(vol, o + tm * d))
                            q2 = sample_packed(vol, gvol, p2, world_to_index(vol, o + tm2 * d))
                            q3 = sample_packed(vol, gvol, p3, world_to_index(vol, o + tm3 * d))
                            q4 = sample_packed(vol, gvol, p4, world_to_index(vol, o + tm4 * d))
                            seg1 = step_table_lookup_in(st, cells, q1[0])
                            seg2 = step_table_lookup_in(st, cells, q2[0])
                            seg3 = step_table_lookup_in(st, cells, q3[0])
                            seg4 = step_table_lookup_in(st, cells, q4[0])
                            samples += 1
                            acc = composite_packed_segment(acc, tf, sh, seg1, q1[0], 1.0, end - start, half,
                                                           wp.vec3(q1[1], q1[2], q1[3]))
                            if acc[3] >= rp.termination:
                                done = True
                                break
                            samples += 1
                            acc = composite_packed_segment(acc, tf, sh, seg2, q2[0], 1.0, end2 - end, half,
                                                           wp.vec3(q2[1], q2[2], q2[3]))
                            if acc[3] >= rp.termination:
                                done = True
                                break
                            samples += 1
                            acc = composite_packed_segment(acc, tf, sh, seg3, q3[0], 1.0, end3 - end2, half,
                                                           wp.vec3(q3[1], q3[2], q3[3]))
                            if acc[3] >= rp.termination:
                                done = True
                                break
                            samples += 1
                            acc = composite_packed_segment(acc, tf, sh, seg4, q4[0], 1.0, end4 - end3, half,
                                                           wp.vec3(q4[1], q4[2], q4[3]))
                            if acc[3] >= rp.termination:
                                done = True
                                break
                            j += 4
                            continue
                    q = sample_packed(vol, gvol, p1, world_to_index(vol, o + tm * d))
                    samples += 1
                    acc = composite_packed_segment(acc, tf, sh, step_table_lookup_in(st, cells, q[0]), q[0], 1.0,
                                                   end - start, half, wp.vec3(q[1], q[2], q[3]))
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
            p = index_on_ray(vol, p0, dp, tm)
            if skipping:
                c = cell_containing(mc, p)
                if mc.empty_flat[cell_index(mc, c)] != wp.uint8(0):
                    # Cross the run of empty cells ahead, then skip to the first segment whose midpoint
                    # may lie past it
                    t_skip = empty_run_exit(mc, vol, c, step_cell, p0, inv_dp, t_last)
                    j = wp.max(j + 1, int(wp.floor(t_skip * inv_h - 0.5)) + 1)
                    continue
            # Two full segments in non-empty cells, shaded side by side, composited in order
            start2 = end
            end2 = float(j + 2) * h
            tm2 = 0.5 * (start2 + end2)
            if start >= t_in and end2 <= t_out:
                p2 = index_on_ray(vol, p0, dp, tm2)
                empty2 = False
                if skipping:
                    empty2 = point_cell_flag(mc, p2) != wp.uint8(0)
                if not empty2:
                    sg1 = sample_packed(vol, gvol, p, world_to_index(vol, o + tm * d))
                    sg2 = sample_packed(vol, gvol, p2, world_to_index(vol, o + tm2 * d))
                    g1 = wp.vec3(sg1[1], sg1[2], sg1[3])
                    g2 = wp.vec3(sg2[1], sg2[2], sg2[3])
                    seg1 = table_segment(st, sg1[0], 1.0)
                    seg2 = table_segment(st, sg2[0], 1.0)
                    samples += 1
                    if seg1[3] > 0.0 and seg2[3] > 0.0:
                        lit1 = shade_half(sh, wp.vec3(seg1[0], seg1[1], seg1[2]) / seg1[3], g1, half) * seg1[3]
                        lit2 = shade_half(sh, wp.vec3(seg2[0], seg2[1], seg2[2]) / seg2[3], g2, half) * seg2[3]
                        acc = composite_premultiplied_front_to_back(acc, wp.vec4(lit1[0], lit1[1], lit1[2], seg1[3]))
                        if acc[3] >= rp.termination:
                            break
                        samples += 1
                        acc = composite_premultiplied_front_to_back(acc, wp.vec4(lit2[0], lit2[1], lit2[2], seg2[3]))
                    else:
                        acc = composite_packed_segment(acc, tf, sh, seg1, sg1[0], 1.0, length, half, g1)
                        if acc[3] >= rp.termination:
                            break
                        samples += 1
                        acc = composite_packed_segment(acc, tf, sh, seg2, sg2[0], 1.0, end2 - start2, half, g2)
                    if acc[3] >= rp.termination:
                        break
                    j += 2
                    continue
            sg = sample_packed(vol, gvol, p, world_to_index(vol, o + tm * d))
            samples += 1
            seg = wp.vec4(0.0, 0.0, 0.0, -1.0)  # raycast_shaded_kernel.composite_shaded_sample
            if start >= t_in and end <= t_out:
                seg = table_segment(st, sg[0], 1.0)
            acc = composite_packed_segment(acc, tf, sh, seg, sg[0], 1.0, length, half, wp.vec3(sg[1], sg[2], sg[3]))
            if acc[3] >= rp.termination:
                break
            j += 1
        out_rgba[tid] = acc
        out_samples[tid] = samples
