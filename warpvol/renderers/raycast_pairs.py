"""Two rays a thread in lockstep: ``raycast_composite_kernel``'s march for solid material
(``cast_pair``), used where its ``pair_rays`` argument is set (:data:`raycast_composite_kernel.PAIR_RAYS`).

A sample's time is its dependent chain (point, corner loads, blends, table lookup, composite), not
its instruction count (session 11). Two neighbouring rays of a thread's 8 x 8 square march
together: while both are in their solid loops (``kernels.solid_blocks``), one iteration of the
first ray's loop (``walk_block_step`` or ``lookup_block_step``: four segments composited, the next
four sampled) is followed by one of the second's, so the out-of-order core overlaps the two rays'
chains. Each ray runs the statements it runs alone, in its own order: a ray's march is a sequence
of phases (the solid loop while it lasts, then one general iteration ``general_segment``, then the
loop again), and the pair only decides which ray's next phase runs when. So every pixel and
sample count are bit for bit those of one ray at a time. When a ray leaves its solid loop it runs
its general iterations alone up to its next solid loop, while the other waits in its loop (its
pipelined block kept); when a ray is finished the other goes on alone.
"""

from typing import Any

import warp as wp

from ..kernels.classification import StepTableParams, TFParams
from ..kernels.constants import INFINITE_DISTANCE, SKIP_EMPTY_FLAGS
from ..kernels.finite_math import max_finite, min_finite
from ..kernels.geometry import CameraParams, camera_ray
from ..kernels.macrocells import (MacroCellParams, cell_containing, cell_cube_last, cell_index, cell_of,
                                  cell_walk_direction, cell_walk_exits, cell_walk_step)
from ..kernels.optical_models import composite_post_sample_in
from ..kernels.sampling import VolumeParams, index_on_ray, sample_scalar_in
from ..kernels.sampling_interior import ray_interior
from ..kernels.solid_blocks import ClampedSampler, InteriorSampler, lookup_block_step, walk_block_step
from .raycast_kernel import RayParams, ray_interval

wp.set_module_options({"enable_backward": False})


@wp.func(inline=True)
def ray_start(ray: int, cam: CameraParams, vol: VolumeParams, rp: RayParams, mc: MacroCellParams,
              pixels: wp.array(dtype=int), lookup: int, bounds: wp.vec4i, interior_path: int,
              out_rgba: wp.array(dtype=wp.vec4), out_samples: wp.array(dtype=int)):
    """The composite kernel's ray set-up for ray ``ray`` of ``pixels`` (``ray < 0``: none):
    ``(hit, tid, p0, dp, inv_dp, t_in, t_out, j, j_last, t_last, c, exits, t_exit, cell_empty,
    step_cell, interior)``; a ray that misses is written as a miss here (``hit`` false).

    Parameters
    ----------
    ray : int
        The ray's index in ``pixels``, or negative for none.
    cam : CameraParams
        The camera.
    vol : VolumeParams
        The volume.
    rp : RayParams
        The per-render settings.
    mc : MacroCellParams
        The macro-cell grid.
    pixels : wp.array(dtype=int)
        The visiting order.
    lookup : int
        Nonzero: the cells are looked up, not walked.
    bounds : wp.vec4i
        The rectangle of pixels whose rays may hit.
    interior_path : int
        Nonzero: test the ray for ``ray_interior``.
    out_rgba : wp.array(dtype=wp.vec4)
        The pixels (a miss is written here).
    out_samples : wp.array(dtype=int)
        Samples per pixel.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    infinite = wp.vec3(INFINITE_DISTANCE, INFINITE_DISTANCE, INFINITE_DISTANCE)
    c = wp.vec3i(0, 0, 0)
    if ray < 0:
        return False, 0, zero, zero, zero, 0.0, 0.0, 0, -1, 0.0, c, infinite, float(INFINITE_DISTANCE), False, c, False
    packed = pixels[ray]
    row = packed >> 16
    col = packed & 65535
    tid = row * cam.width + col
    if row < bounds[0] or row > bounds[1] or col < bounds[2] or col > bounds[3]:
        out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)  # outside the box's image: the ray misses
        out_samples[tid] = 0
        return False, tid, zero, zero, zero, 0.0, 0.0, 0, -1, 0.0, c, infinite, float(INFINITE_DISTANCE), False, c, False
    o0, d = camera_ray(cam, row, col)
    o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
    if t_out <= t_in:
        out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        out_samples[tid] = 0
        return False, tid, zero, zero, zero, 0.0, 0.0, 0, -1, 0.0, c, infinite, float(INFINITE_DISTANCE), False, c, False
    h = rp.step
    j = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    exits = infinite
    t_exit = float(INFINITE_DISTANCE)
    cell_empty = False
    step_cell = cell_walk_direction(inv_dp)
    t_last = 0.5 * (wp.max(float(j_last) * h, t_in) + t_out)
    if mc.mode == SKIP_EMPTY_FLAGS and lookup == 0:
        t_first = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
        c = cell_of(mc, index_on_ray(vol, p0, dp, t_first))
        exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
        t_exit = wp.min(exits[0], wp.min(exits[1], exits[2]))
        cell_empty = mc.empty_flat[cell_index(mc, c)] != wp.uint8(0)
    j_a = j + int(float(j) * h < t_in)
    j_b = j_last - int(float(j_last + 1) * h > t_out)
    interior = interior_path != 0 and j_a <= j_b
    if interior:
        interior = ray_interior(vol, p0, dp, 0.5 * (float(j_a) * h + float(j_a + 1) * h),
                                0.5 * (float(j_b) * h + float(j_b + 1) * h))
    return (True, tid, p0, dp, inv_dp, t_in, t_out, j, j_last, t_last, c, exits, t_exit, cell_empty, step_cell,
            interior)


@wp.func(inline=True)
def general_segment(acc_in: wp.vec4, samples_in: int, j_in: int, c_in: wp.vec3i, exits_in: wp.vec3, t_exit_in: float,
                    cell_empty_in: bool,
                    vol: VolumeParams, field: wp.array(dtype=float), mc: MacroCellParams, tf: TFParams,
                    st: StepTableParams, cells: wp.array(dtype=wp.vec4), distance: wp.array(dtype=wp.uint8),
                    jump: int, p0: wp.vec3, dp: wp.vec3, inv_dp: wp.vec3, step_cell: wp.vec3i, t_in: float,
                    t_out: float, t_last: float, h: float, looking: bool, model: int, interpolation: int,
                    termination: float):
    """One iteration of ``raycast_composite_kernel``'s general loop (segment ``j``: partial, in an
    empty cell with the run of empty cells after it, or one or two full segments), the same
    statements: ``(acc, samples, j, c, exits, t_exit, cell_empty, terminated?)``.

    Parameters
    ----------
    acc_in : wp.vec4
        The pixel so far.
    samples_in : int
        Samples taken so far.
    j_in : int
        The segment.
    c_in : wp.vec3i
        The walk's cell.
    exits_in : wp.vec3
        Its per-axis exits.
    t_exit_in : float
        Its exit ``t``.
    cell_empty_in : bool
        Whether it is empty.
    vol : VolumeParams
        The volume.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table.
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    distance : wp.array(dtype=wp.uint8)
        The cells' Chebyshev distance map.
    jump : int
        The smallest empty cube jumped.
    p0, dp, inv_dp : wp.vec3
        The ray in voxel-index space and ``inverse_direction(dp)``.
    step_cell : wp.vec3i
        ``cell_walk_direction`` of the ray.
    t_in, t_out : float
        The ray's interval.
    t_last : float
        The last segment's midpoint.
    h : float
        The step.
    looking : bool
        Each midpoint looks its cell up (no walk).
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    interpolation : int
        ``rp.interpolation``.
    termination : float
        The early-termination opacity.
    """
    acc = acc_in
    samples = samples_in
    j = j_in
    c = c_in
    exits = exits_in
    t_exit = t_exit_in
    cell_empty = cell_empty_in
    inv_h = 1.0 / h
    start = float(j) * h
    end = float(j + 1) * h
    a = max_finite(start, t_in)
    e = min_finite(end, t_out)
    length = e - a
    if length <= 0.0:
        j += 1
        return acc, samples, j, c, exits, t_exit, cell_empty, False
    tm = 0.5 * (a + e)
    p = index_on_ray(vol, p0, dp, tm)
    # Walk on to the cell holding this midpoint (or look it up); an empty cell is jumped over whole
    while tm >= t_exit:
        c, exits, t_exit, cell_empty = cell_walk_step(mc, vol, c, exits, step_cell, p0, inv_dp)
    if looking:
        c = cell_containing(mc, p)
        cell_empty = mc.empty_flat[cell_index(mc, c)] != wp.uint8(0)
    if cell_empty:
        # Cross the run of empty cells ahead one face at a time (cell_walk_step) up to the first
        # cell that is not empty (or past the last segment's midpoint), then on to the first
        # segment whose midpoint may lie past the run. The walk stays in the run's last empty cell
        # (the next segment steps on from there as before)
        run_c = c
        run_exits = exits
        t_skip = t_exit
        if looking:
            run_exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
            t_skip = min_finite(run_exits[0], min_finite(run_exits[1], run_exits[2]))  # cell_bound
        while t_skip < t_last:
            # Inside an empty cube of cells (the distance map) jump to its last cell along the ray
            radius = int(distance[cell_index(mc, run_c)]) - 1
            if radius >= jump:
                run_c, run_exits, t_skip = cell_cube_last(mc, vol, run_c, radius, step_cell, p0, dp, inv_dp)
                if t_skip >= t_last:
                    break
            next_c, next_exits, next_t, next_empty = cell_walk_step(mc, vol, run_c, run_exits, step_cell, p0,
                                                                    inv_dp)
            if not next_empty:
                break
            run_c = next_c
            run_exits = next_exits
            t_skip = next_t
        if not looking:
            c = run_c
            exits = run_exits
            t_exit = t_skip
        j = wp.max(j + 1, int(wp.floor(t_skip * inv_h - 0.5)) + 1)
        return acc, samples, j, c, exits, t_exit, cell_empty, False
    # Two full segments in non-empty cells: sample both before compositing either, so their
    # independent sampling and classification chains overlap. The second one's midpoint may lie
    # in a later cell (coarse steps): walk on to it first, as the next iteration would.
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
        p2 = index_on_ray(vol, p0, dp, tm2)
        if looking:
            empty2 = mc.empty_flat[cell_index(mc, cell_containing(mc, p2))] != wp.uint8(0)
        if not empty2:
            c = c2
            exits = exits2
            t_exit = t_exit2
            cell_empty = empty2
            sm1 = sample_scalar_in(vol, field, p, interpolation)
            sm2 = sample_scalar_in(vol, field, p2, interpolation)
            samples += 1
            acc = composite_post_sample_in(acc, tf, st, cells, sm1[0], sm1[1], length, 1, model, 1)
            if acc[3] >= termination:
                return acc, samples, j, c, exits, t_exit, cell_empty, True
            samples += 1
            acc = composite_post_sample_in(acc, tf, st, cells, sm2[0], sm2[1], end2 - start2, 1, model, 1)
            if acc[3] >= termination:
                return acc, samples, j, c, exits, t_exit, cell_empty, True
            j += 2
            return acc, samples, j, c, exits, t_exit, cell_empty, False
    sm = sample_scalar_in(vol, field, p, interpolation)
    samples += 1
    full = int(start >= t_in and end <= t_out)
    acc = composite_post_sample_in(acc, tf, st, cells, sm[0], sm[1], length, full, model, 1)
    if acc[3] >= termination:
        return acc, samples, j, c, exits, t_exit, cell_empty, True
    j += 1
    return acc, samples, j, c, exits, t_exit, cell_empty, False


@wp.func(inline=True)
def walk_pair(a_in: wp.vec4, n_in: int, k_in: int, wc_in: wp.vec3i, we_in: wp.vec3, wt_in: float, em_in: bool,
              rd_in: bool, sb_in: wp.vec4, p0: wp.vec3, dp: wp.vec3, inv_dp: wp.vec3, step_cell: wp.vec3i,
              t_in: float, t_out: float, a2_in: wp.vec4, n2_in: int, k2_in: int, wc2_in: wp.vec3i, we2_in: wp.vec3,
              wt2_in: float, em2_in: bool, rd2_in: bool, sb2_in: wp.vec4, p02: wp.vec3, dp2: wp.vec3,
              inv_dp2: wp.vec3, step_cell2: wp.vec3i, t_in2: float, t_out2: float, vol: VolumeParams,
              field: wp.array(dtype=float), mc: MacroCellParams, tf: TFParams, st: StepTableParams,
              cells: wp.array(dtype=wp.vec4), h: float, model: int, termination: float, sampler: Any):
    """Two rays' walking solid loops in lockstep (``walk_block_step`` of the first, then of the
    second) until either leaves its loop: both rays' states, each ``(a, n, k, wc, we, wt, empty,
    ready, sb, go, done)`` (``walk_block_step``'s), the first ray's, then the second's.

    Parameters
    ----------
    a_in, n_in, k_in, wc_in, we_in, wt_in, em_in, rd_in, sb_in : various
        The first ray's loop state (``walk_block_step``'s ``a ... sb``).
    p0, dp, inv_dp : wp.vec3
        Its ray in voxel-index space.
    step_cell : wp.vec3i
        Its walk direction.
    t_in, t_out : float
        Its interval.
    a2_in, n2_in, k2_in, wc2_in, we2_in, wt2_in, em2_in, rd2_in, sb2_in : various
        The second ray's loop state.
    p02, dp2, inv_dp2 : wp.vec3
        Its ray.
    step_cell2 : wp.vec3i
        Its walk direction.
    t_in2, t_out2 : float
        Its interval.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    h : float
        The step.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    sampler : InteriorSampler or ClampedSampler
        Both rays' sampler (``InteriorSampler`` only where both are interior).
    """
    a = a_in
    n = n_in
    k = k_in
    wc = wc_in
    we = we_in
    wt = wt_in
    em = em_in
    rd = rd_in
    sb = sb_in
    a2 = a2_in
    n2 = n2_in
    k2 = k2_in
    wc2 = wc2_in
    we2 = we2_in
    wt2 = wt2_in
    em2 = em2_in
    rd2 = rd2_in
    sb2 = sb2_in
    go = bool(True)
    go2 = bool(True)
    dn = bool(False)
    dn2 = bool(False)
    while go and go2:
        a, n, k, wc, we, wt, em, rd, sb, go, dn = walk_block_step(a, n, k, wc, we, wt, em, rd, sb, vol, field, mc, tf,
                                                                  st, cells, p0, dp, inv_dp, step_cell, t_in, t_out,
                                                                  h, model, termination, sampler)
        a2, n2, k2, wc2, we2, wt2, em2, rd2, sb2, go2, dn2 = walk_block_step(
            a2, n2, k2, wc2, we2, wt2, em2, rd2, sb2, vol, field, mc, tf, st, cells, p02, dp2, inv_dp2, step_cell2,
            t_in2, t_out2, h, model, termination, sampler)
    return a, n, k, wc, we, wt, em, rd, sb, go, dn, a2, n2, k2, wc2, we2, wt2, em2, rd2, sb2, go2, dn2


@wp.func(inline=True)
def walk_alone(a_in: wp.vec4, n_in: int, k_in: int, wc_in: wp.vec3i, we_in: wp.vec3, wt_in: float, em_in: bool,
               rd_in: bool, sb_in: wp.vec4, p0: wp.vec3, dp: wp.vec3, inv_dp: wp.vec3, step_cell: wp.vec3i,
               t_in: float, t_out: float, vol: VolumeParams, field: wp.array(dtype=float), mc: MacroCellParams,
               tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), h: float, model: int,
               termination: float, sampler: Any):
    """One ray's walking solid loop on from its state until it leaves: ``(a, n, k, wc, we, wt, empty,
    done)``.

    Parameters
    ----------
    a_in, n_in, k_in, wc_in, we_in, wt_in, em_in, rd_in, sb_in : various
        The loop state (``walk_block_step``'s ``a ... sb``).
    p0, dp, inv_dp : wp.vec3
        The ray in voxel-index space.
    step_cell : wp.vec3i
        Its walk direction.
    t_in, t_out : float
        Its interval.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    h : float
        The step.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    sampler : InteriorSampler or ClampedSampler
        The ray's sampler.
    """
    a = a_in
    n = n_in
    k = k_in
    wc = wc_in
    we = we_in
    wt = wt_in
    em = em_in
    rd = rd_in
    sb = sb_in
    go = bool(True)
    dn = bool(False)
    while go:
        a, n, k, wc, we, wt, em, rd, sb, go, dn = walk_block_step(a, n, k, wc, we, wt, em, rd, sb, vol, field, mc, tf,
                                                                  st, cells, p0, dp, inv_dp, step_cell, t_in, t_out,
                                                                  h, model, termination, sampler)
    return a, n, k, wc, we, wt, em, dn


@wp.func(inline=True)
def lookup_pair(a_in: wp.vec4, n_in: int, k_in: int, rd_in: bool, sb_in: wp.vec4, p0: wp.vec3, dp: wp.vec3,
                t_in: float, t_out: float, a2_in: wp.vec4, n2_in: int, k2_in: int, rd2_in: bool, sb2_in: wp.vec4,
                p02: wp.vec3, dp2: wp.vec3, t_in2: float, t_out2: float, vol: VolumeParams,
                field: wp.array(dtype=float), mc: MacroCellParams, tf: TFParams, st: StepTableParams,
                cells: wp.array(dtype=wp.vec4), h: float, model: int, termination: float, sampler: Any):
    """``walk_pair`` for coarse steps (``lookup_block_step``): ``(a, n, k, ready, sb, go, done)`` of
    each ray.

    Parameters
    ----------
    a_in, n_in, k_in, rd_in, sb_in : various
        The first ray's loop state (``lookup_block_step``'s ``a ... sb``).
    p0, dp : wp.vec3
        Its ray in voxel-index space.
    t_in, t_out : float
        Its interval.
    a2_in, n2_in, k2_in, rd2_in, sb2_in : various
        The second ray's loop state.
    p02, dp2 : wp.vec3
        Its ray.
    t_in2, t_out2 : float
        Its interval.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    h : float
        The step.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    sampler : InteriorSampler or ClampedSampler
        Both rays' sampler.
    """
    a = a_in
    n = n_in
    k = k_in
    rd = rd_in
    sb = sb_in
    a2 = a2_in
    n2 = n2_in
    k2 = k2_in
    rd2 = rd2_in
    sb2 = sb2_in
    go = bool(True)
    go2 = bool(True)
    dn = bool(False)
    dn2 = bool(False)
    while go and go2:
        a, n, k, rd, sb, go, dn = lookup_block_step(a, n, k, rd, sb, vol, field, mc, tf, st, cells, p0, dp, t_in,
                                                    t_out, h, model, termination, sampler)
        a2, n2, k2, rd2, sb2, go2, dn2 = lookup_block_step(a2, n2, k2, rd2, sb2, vol, field, mc, tf, st, cells, p02,
                                                           dp2, t_in2, t_out2, h, model, termination, sampler)
    return a, n, k, rd, sb, go, dn, a2, n2, k2, rd2, sb2, go2, dn2


@wp.func(inline=True)
def lookup_alone(a_in: wp.vec4, n_in: int, k_in: int, rd_in: bool, sb_in: wp.vec4, p0: wp.vec3, dp: wp.vec3,
                 t_in: float, t_out: float, vol: VolumeParams, field: wp.array(dtype=float), mc: MacroCellParams,
                 tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), h: float, model: int,
                 termination: float, sampler: Any):
    """One ray's coarse-step solid loop on from its state until it leaves: ``(a, n, k, done)``.

    Parameters
    ----------
    a_in, n_in, k_in, rd_in, sb_in : various
        The loop state (``lookup_block_step``'s ``a ... sb``).
    p0, dp : wp.vec3
        The ray in voxel-index space.
    t_in, t_out : float
        Its interval.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    h : float
        The step.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    sampler : InteriorSampler or ClampedSampler
        The ray's sampler.
    """
    a = a_in
    n = n_in
    k = k_in
    rd = rd_in
    sb = sb_in
    go = bool(True)
    dn = bool(False)
    while go:
        a, n, k, rd, sb, go, dn = lookup_block_step(a, n, k, rd, sb, vol, field, mc, tf, st, cells, p0, dp, t_in,
                                                    t_out, h, model, termination, sampler)
    return a, n, k, dn


@wp.func(inline=True)
def solid_alone(looking: bool, sampler_interior: bool, inside: InteriorSampler, a: wp.vec4, n: int, k: int,
                wc: wp.vec3i, we: wp.vec3, wt: float, em: bool, rd: bool, sb: wp.vec4, p0: wp.vec3, dp: wp.vec3,
                inv_dp: wp.vec3, step_cell: wp.vec3i, t_in: float, t_out: float, vol: VolumeParams,
                field: wp.array(dtype=float), mc: MacroCellParams, tf: TFParams, st: StepTableParams,
                cells: wp.array(dtype=wp.vec4), h: float, model: int, termination: float):
    """One ray's solid loop (walking or looking up, with its own sampler) on from its state until it
    leaves: ``(a, n, k, wc, we, wt, empty, done)``.

    Parameters
    ----------
    looking : bool
        Coarse steps (``lookup_alone``), else ``walk_alone``.
    sampler_interior : bool
        The ray is interior (``InteriorSampler``), else ``ClampedSampler``.
    inside : InteriorSampler
        The interior sampler's strides.
    a, n, k, wc, we, wt, em, rd, sb : various
        The loop state (``walk_block_step``'s).
    p0, dp, inv_dp : wp.vec3
        The ray in voxel-index space.
    step_cell : wp.vec3i
        Its walk direction.
    t_in, t_out : float
        Its interval.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    h : float
        The step.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    """
    if looking:
        if sampler_interior:
            a1, n1, k1, d1 = lookup_alone(a, n, k, rd, sb, p0, dp, t_in, t_out, vol, field, mc, tf, st, cells, h,
                                          model, termination, inside)
            return a1, n1, k1, wc, we, wt, em, d1
        a2, n2, k2, d2 = lookup_alone(a, n, k, rd, sb, p0, dp, t_in, t_out, vol, field, mc, tf, st, cells, h, model,
                                      termination, ClampedSampler())
        return a2, n2, k2, wc, we, wt, em, d2
    if sampler_interior:
        return walk_alone(a, n, k, wc, we, wt, em, rd, sb, p0, dp, inv_dp, step_cell, t_in, t_out, vol, field, mc, tf,
                          st, cells, h, model, termination, inside)
    return walk_alone(a, n, k, wc, we, wt, em, rd, sb, p0, dp, inv_dp, step_cell, t_in, t_out, vol, field, mc, tf, st,
                      cells, h, model, termination, ClampedSampler())


@wp.func(inline=True)
def next_phase(j: int, j_last: int, done: bool, looking: bool, cell_empty: bool) -> int:
    """A ray's phase at the top of the composite kernel's loop: 0 finished, 2 its solid loop (looking
    up, or walking in a cell that is not empty), 3 a general iteration.

    Parameters
    ----------
    j, j_last : int
        The next and the last segment.
    done : bool
        Terminated.
    looking : bool
        Coarse steps.
    cell_empty : bool
        The walk's cell is empty.
    """
    if j > j_last or done:
        return 0
    if looking or not cell_empty:
        return 2
    return 3


@wp.func(inline=True)
def cast_pair(ray: int, ray2: int, cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams,
              mc: MacroCellParams, rp: RayParams, pixels: wp.array(dtype=int), lookup: int,
              field: wp.array(dtype=float), cells: wp.array(dtype=wp.vec4), distance: wp.array(dtype=wp.uint8),
              jump: int, bounds: wp.vec4i, interior_path: int, out_rgba: wp.array(dtype=wp.vec4),
              out_samples: wp.array(dtype=int)):
    """Cast rays ``ray`` and ``ray2`` of ``pixels`` (``ray2 < 0``: ``ray`` alone) in lockstep, for
    solid material, trilinear, with a step table (module docstring): the pixels and sample counts
    of ``raycast_composite_kernel``'s one-ray march, bit for bit.

    Each ray is in one phase (``next_phase``): 1 the loop's top, 2 its solid loop, 3 one general
    iteration (``general_segment``), 0 finished. While both are in their solid loops they step in
    lockstep (``walk_pair``, ``lookup_pair``; ``InteriorSampler`` where both are interior, else
    ``ClampedSampler``, the same bits); a ray whose partner is finished runs its loop alone
    (``solid_alone``); otherwise each ray not in its loop takes its next phase.

    Parameters
    ----------
    ray, ray2 : int
        The rays (indices into ``pixels``).
    cam : CameraParams
        The camera.
    vol : VolumeParams
        The volume, no invalid voxels.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    mc : MacroCellParams
        The macro-cell grid.
    rp : RayParams
        The per-render settings (trilinear).
    pixels : wp.array(dtype=int)
        The visiting order.
    lookup : int
        Nonzero: each segment looks its cell up.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    distance : wp.array(dtype=wp.uint8)
        The cells' Chebyshev distance map.
    jump : int
        The smallest empty cube jumped.
    bounds : wp.vec4i
        The rectangle of pixels whose rays may hit.
    interior_path : int
        Nonzero: interior rays sample without clamps.
    out_rgba : wp.array(dtype=wp.vec4)
        The pixels.
    out_samples : wp.array(dtype=int)
        Samples per pixel.
    """
    hit, tid, p0, dp, inv_dp, t_in, t_out, j, j_last, t_last, c, ex, te, em, sc, inside1 = ray_start(
        ray, cam, vol, rp, mc, pixels, lookup, bounds, interior_path, out_rgba, out_samples)
    hit2, tid2, p02, dp2, inv_dp2, t_in2, t_out2, j2, j_last2, t_last2, c2, ex2, te2, em2, sc2, inside2 = ray_start(
        ray2, cam, vol, rp, mc, pixels, lookup, bounds, interior_path, out_rgba, out_samples)
    looking = mc.mode == SKIP_EMPTY_FLAGS and lookup != 0
    h = rp.step
    model = rp.model
    term = rp.termination
    inside = InteriorSampler()
    inside.dj = wp.max(vol.row_stride, 1)
    inside.dk = wp.max(vol.slice_stride, 1)
    both = inside1 and inside2
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    acc2 = wp.vec4(0.0, 0.0, 0.0, 0.0)
    sb = wp.vec4(0.0, 0.0, 0.0, 0.0)
    sb2 = wp.vec4(0.0, 0.0, 0.0, 0.0)
    n = int(0)
    n2 = int(0)
    dn = bool(False)
    dn2 = bool(False)
    rd = bool(False)
    rd2 = bool(False)
    ph = int(0)
    ph2 = int(0)
    if hit:
        ph = 1
    if hit2:
        ph2 = 1
    while ph != 0 or ph2 != 0:
        if ph == 2 and ph2 == 2:
            go = bool(True)
            go2 = bool(True)
            if looking:
                if both:
                    acc, n, j, rd, sb, go, dn, acc2, n2, j2, rd2, sb2, go2, dn2 = lookup_pair(
                        acc, n, j, rd, sb, p0, dp, t_in, t_out, acc2, n2, j2, rd2, sb2, p02, dp2, t_in2, t_out2, vol,
                        field, mc, tf, st, cells, h, model, term, inside)
                else:
                    acc, n, j, rd, sb, go, dn, acc2, n2, j2, rd2, sb2, go2, dn2 = lookup_pair(
                        acc, n, j, rd, sb, p0, dp, t_in, t_out, acc2, n2, j2, rd2, sb2, p02, dp2, t_in2, t_out2, vol,
                        field, mc, tf, st, cells, h, model, term, ClampedSampler())
            elif both:
                (acc, n, j, c, ex, te, em, rd, sb, go, dn,
                 acc2, n2, j2, c2, ex2, te2, em2, rd2, sb2, go2, dn2) = walk_pair(
                    acc, n, j, c, ex, te, em, rd, sb, p0, dp, inv_dp, sc, t_in, t_out, acc2, n2, j2, c2, ex2, te2, em2,
                    rd2, sb2, p02, dp2, inv_dp2, sc2, t_in2, t_out2, vol, field, mc, tf, st, cells, h, model, term,
                    inside)
            else:
                (acc, n, j, c, ex, te, em, rd, sb, go, dn,
                 acc2, n2, j2, c2, ex2, te2, em2, rd2, sb2, go2, dn2) = walk_pair(
                    acc, n, j, c, ex, te, em, rd, sb, p0, dp, inv_dp, sc, t_in, t_out, acc2, n2, j2, c2, ex2, te2, em2,
                    rd2, sb2, p02, dp2, inv_dp2, sc2, t_in2, t_out2, vol, field, mc, tf, st, cells, h, model, term,
                    ClampedSampler())
            if not go:
                ph = 3
                if dn or j > j_last:
                    ph = 0
            if not go2:
                ph2 = 3
                if dn2 or j2 > j_last2:
                    ph2 = 0
        elif ph == 2 and ph2 == 0:
            acc, n, j, c, ex, te, em, dn = solid_alone(looking, inside1, inside, acc, n, j, c, ex, te, em, rd, sb, p0,
                                                       dp, inv_dp, sc, t_in, t_out, vol, field, mc, tf, st, cells, h,
                                                       model, term)
            rd = False
            ph = 3
            if dn or j > j_last:
                ph = 0
        elif ph2 == 2 and ph == 0:
            acc2, n2, j2, c2, ex2, te2, em2, dn2 = solid_alone(looking, inside2, inside, acc2, n2, j2, c2, ex2, te2,
                                                               em2, rd2, sb2, p02, dp2, inv_dp2, sc2, t_in2, t_out2,
                                                               vol, field, mc, tf, st, cells, h, model, term)
            rd2 = False
            ph2 = 3
            if dn2 or j2 > j_last2:
                ph2 = 0
        else:
            if ph == 1:
                ph = next_phase(j, j_last, dn, looking, em)
            elif ph == 3:
                acc, n, j, c, ex, te, em, dn = general_segment(acc, n, j, c, ex, te, em, vol, field, mc, tf, st, cells,
                                                               distance, jump, p0, dp, inv_dp, sc, t_in, t_out, t_last,
                                                               h, looking, model, rp.interpolation, term)
                ph = 1
                if dn:
                    ph = 0
            if ph2 == 1:
                ph2 = next_phase(j2, j_last2, dn2, looking, em2)
            elif ph2 == 3:
                acc2, n2, j2, c2, ex2, te2, em2, dn2 = general_segment(
                    acc2, n2, j2, c2, ex2, te2, em2, vol, field, mc, tf, st, cells, distance, jump, p02, dp2, inv_dp2,
                    sc2, t_in2, t_out2, t_last2, h, looking, model, rp.interpolation, term)
                ph2 = 1
                if dn2:
                    ph2 = 0
    if hit:
        out_rgba[tid] = acc
        out_samples[tid] = n
    if hit2:
        out_rgba[tid2] = acc2
        out_samples[tid2] = n2
