# measurement-only copy of raycast_composite_kernel (probe 1: set-up only; 2: march, no sampling)
import warp as wp

from warpvol.kernels.classification import StepTableParams, TFParams
from warpvol.kernels.constants import INFINITE_DISTANCE, INTERP_TRILINEAR, SKIP_EMPTY_FLAGS
from warpvol.kernels.finite_math import max_finite, min_finite
from warpvol.kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from warpvol.kernels.macrocells import (MacroCellParams, cell_containing, cell_cube_last, cell_index, cell_of,
                                  cell_walk_direction, cell_walk_exits, cell_walk_step)
from warpvol.kernels.optical_models import composite_post_sample_in
from warpvol.kernels.sampling import VolumeParams, index_on_ray, sample_scalar_in
from warpvol.kernels.sampling_interior import ray_interior
from warpvol.kernels.solid_blocks import ClampedSampler, InteriorSampler, solid_lookup_run, solid_walk_run
from warpvol.renderers.raycast_kernel import RayParams, ray_interval

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.kernel
def probe_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams,
                             mc: MacroCellParams, rp: RayParams, ray_offset: int, pixels: wp.array(dtype=int),
                             lookup: int, field: wp.array(dtype=float), cells: wp.array(dtype=wp.vec4),
                             distance: wp.array(dtype=wp.uint8), jump: int, rays: int, ray_count: int,
                             bounds: wp.vec4i, interior_path: int, probe: int, target: wp.array(dtype=int),
                             out_rgba: wp.array(dtype=wp.vec4), out_samples: wp.array(dtype=int)):
    """probe copy. ``raycast_kernel`` specialised to the most common scene: unshaded emission-absorption or
    absorption, post-classified, front to back, empty cells flagged (or no skipping).

    The same sampling, classification and compositing ``@wp.func``s in the same order, so the image
    is bit-identical to the general kernel's; without the other models' state and branches the loop
    is shorter and keeps its values in registers. Empty space is found by walking the macro cells
    the ray crosses (``macrocells.cell_walk_step``, Amanatides & Woo 1987) instead of locating each
    new cell from scratch: a crossing costs a few selects and one face time. A segment is skipped
    when its midpoint lies in an empty cell; the cells' two-sided apron makes that exact even for
    midpoints a rounding error past a face. Two full segments in non-empty cells are sampled and
    classified before either is composited, so the two dependent chains (eight loads, blends, table
    lookup) overlap in the CPU instead of running one after the other; the walk looks ahead to the
    second one's cell (at coarse steps it is often the next), as the next iteration would, and a
    crossing recomputes only the crossed axis' face. With ``lookup`` (the launcher sets it for steps
    over ``raycast.COARSE_STEP_CELLS`` of a cell edge, where most segments cross a face and
    the walk's data-dependent crossing loop costs more) each midpoint looks its cell up instead
    (``macrocells.cell_containing``, a multiply per axis): the same image bit for bit, the apron
    making a face's rounding exact either way (a midpoint within a rounding error of a face may be
    sampled or skipped differently: 3 of 3.4e6 samples of the 256^3 bench render at 4 voxels, each
    adding exactly nothing). In both modes a segment in an empty cell crosses the whole run of
    empty cells ahead face by face (``cell_walk_step``: one face time and one flag per cell, up to
    the last segment's midpoint) and skips to the first segment past the run, instead of one
    segment iteration (and, looking up, one lookup and three faces) per empty cell; the walk
    stays in the run's last empty cell, so walking skips the same segments as before. Rays take
    their pixel from a table built once per image size (``pixel_order_kernel``) instead of four
    integer divisions each (ray set-up, pixel to clipped ray, 111 -> 60 ns a ray on one thread).

    The hot loop (walking, session 8): full segments whose midpoints lie in cells that are not
    empty run in an inner loop of their own, which walks on across faces inline, samples four
    segments of one cell before compositing the first (more loads in flight) and leaves partial
    segments, empty cells and the runs beyond them to the general iteration; a segment is composited
    exactly when, and in the order, the general iteration composites it (the same walk state decides
    its cell), so the image and ``samples`` are unchanged. On the 128^3 -> 256^2 bench scene the
    general iteration took 36 % of the samples before (its pair straddling each face) and 3 % now.
    For solid material (no invalid voxels, so ``m`` is exactly 1), trilinear, with a step table, the
    loop calls ``sampling.sample_solid`` and ``optical_models.composite_table_sample``: the same
    arithmetic without the per-sample tests of the interpolation, the validity, ``m``, ``full`` and
    the table size. The field and the step table's nodes come as array arguments of their own
    (``field``, ``cells``): Warp specialises a launch with contiguous array arguments to a
    compile-time element stride, where an array in a struct keeps its stride in memory (a multiply
    per load, eight per trilinear sample).

    The two solid loops (walking and looking up) are ``kernels.solid_blocks.solid_walk_run`` and
    ``solid_lookup_run``, software-pipelined (the next block of four is walked to or looked up and
    sampled before the current one is composited, and used exactly when the loop would take that
    block whole) and generic over the sampler: a ray whose full segments' midpoints all lie inside
    the grid (``interior_path``, ``sampling_interior.ray_interior``) passes ``InteriorSampler``
    (no clamps, ``sampling_interior.sample_interior``), any other ``ClampedSampler``; each is
    compiled once per sampler type, so neither copy tests the kind per sample.

    Looking up (coarse steps), solid material with a step table has a hot loop too: full segments
    whose midpoints' cells are not empty, four looked up and sampled before the first is composited;
    the first segment in an empty cell or a partial one goes to the general iteration, which looks
    the same cell up. Each thread casts ``rays`` consecutive rays of ``pixels``, one after the other
    (one copy of the arguments for all of them): the same rays, so the same image.

    Parameters
    ----------
    cam : CameraParams
        The camera in the kernel frame (``scene_params.camera_params``).
    vol : VolumeParams
        The volume (``scene_params.volume_params``); rays are clipped to ``vol.box_lo ... vol.box_hi``.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table of post-classified emission-absorption and absorption (``size == 0``: none).
    mc : MacroCellParams
        The macro-cell grid (``SKIP_EMPTY_FLAGS``, or any other mode for no skipping).
    rp : RayParams
        The per-render settings (``model``, ``interpolation``, ``step``, ``termination``).
    ray_offset : int
        The tile's first thread: thread ``q`` casts rays ``(q + ray_offset) rays ...`` of the visiting
        order, ``rays`` of them (fewer at ``ray_count``).
    pixels : wp.array(dtype=int)
        The visiting order, ``row * 65536 + col`` per ray (``pixel_order_kernel``: squares of
        ``geometry.pixel_in_blocks``), built once per image size (computed per ray, its four
        integer divisions took half of the ray set-up).
    lookup : int
        Nonzero: each segment looks its macro cell up (``cell_containing``); 0: the walk.
    field : wp.array(dtype=float)
        ``vol.field_flat``, and ``cells`` ``st.cells``, as arguments of their own: Warp gives a
        launch whose array arguments are contiguous a compile-time element stride, where an array
        in a struct keeps its stride in memory (one multiply per load: eight per trilinear sample).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    distance : wp.array(dtype=wp.uint8)
        Per macro cell (``cell_index`` order) the Chebyshev distance in cells to the nearest cell that
        is not empty (``renderers.empty_distance``; a one-element dummy without skipping): a run of
        empty cells jumps across the empty cube around a cell (``macrocells.cell_cube_last``).
    jump : int
        The smallest cube half-width (cells) jumped (``empty_distance.JUMP_RADIUS``); smaller cubes
        are crossed face by face.
    rays : int
        Rays cast one after the other by each thread (``raycast.RAYS_PER_THREAD`` on the CPU, 1 on a
        GPU): Warp's CPU loop copies the kernel's arguments (about 1.7 KB of structs) for each thread,
        so a thread casting several rays copies them once for all.
    ray_count : int
        The rays in ``pixels``: a thread's last rays stop there.
    bounds : wp.vec4i
        ``(row_first, row_last, col_first, col_last)``: a pixel outside it is a miss, written without
        casting its ray (``renderers.ray_bounds.pixel_rectangle``, which bounds the box's image).
    interior_path : int
        Nonzero: a ray whose full segments' midpoints all lie inside the grid (``ray_interior``)
        samples without clamps in the solid loops (:data:`INTERIOR_PATH`; the same image).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels, indexed ``row * W + col``.
    out_samples : wp.array(dtype=int)
        Samples taken per pixel.
    """
    ray_first = (wp.tid() + ray_offset) * rays
    inside = InteriorSampler()  # interior rays' sampler: sampling.sample_solid's flat-index steps
    inside.dj = wp.max(vol.row_stride, 1)
    inside.dk = wp.max(vol.slice_stride, 1)
    clamped = ClampedSampler()
    for ray in range(ray_first, wp.min(ray_first + rays, ray_count)):
        packed = pixels[ray]
        row = packed >> 16
        col = packed & 65535
        tid = row * cam.width + col
        if row < bounds[0] or row > bounds[1] or col < bounds[2] or col > bounds[3]:
            out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)  # outside the box's image: the ray misses
            out_samples[tid] = 0
            continue
        if probe == 7:
            out_rgba[tid] = wp.vec4(float(row), 0.0, 0.0, 0.0)
            out_samples[tid] = 0
            continue
        o0, d = camera_ray(cam, row, col)
        o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
        if probe == 8:
            out_rgba[tid] = wp.vec4(t_in, t_out, p0[0] + dp[1], inv_dp[2])
            out_samples[tid] = 0
            continue
        if t_out <= t_in:
            out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
            out_samples[tid] = 0
            continue

        h = rp.step
        inv_h = 1.0 / h
        j = int(wp.floor(t_in / h))
        j_last = int(wp.ceil(t_out / h)) - 1
        model = rp.model
        skipping = mc.mode == SKIP_EMPTY_FLAGS
        acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
        samples = int(0)
        looking = skipping and lookup != 0  # coarse steps: each midpoint looks its cell up, no walk
        c = wp.vec3i(0, 0, 0)
        exits = wp.vec3(INFINITE_DISTANCE, INFINITE_DISTANCE, INFINITE_DISTANCE)
        t_exit = float(INFINITE_DISTANCE)
        cell_empty = False
        step_cell = cell_walk_direction(inv_dp)
        t_last = 0.5 * (wp.max(float(j_last) * h, t_in) + t_out)  # a run of empty cells past it skips nothing
        if skipping and not looking:
            # Walk the macro cells along the ray, starting in the cell of the first segment's midpoint
            t_first = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
            c = cell_of(mc, index_on_ray(vol, p0, dp, t_first))
            exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
            t_exit = wp.min(exits[0], wp.min(exits[1], exits[2]))
            cell_empty = mc.empty_flat[cell_index(mc, c)] != wp.uint8(0)
        done = bool(False)
        n_gen = float(0.0)
        n_face = float(0.0)
        n_cube = float(0.0)
        n_run = float(0.0)
        # Solid material, trilinear, a step table: the hot loop without the per-sample tests of m and the table
        solid = vol.has_invalid == 0 and rp.interpolation == INTERP_TRILINEAR and st.size > 0
        # Interior: every full segment's midpoint (j_a ... j_b) inside the grid, so the solid loops may
        # sample without clamps (sampling_interior.ray_interior; the same bits)
        j_a = j + int(float(j) * h < t_in)
        j_b = j_last - int(float(j_last + 1) * h > t_out)
        interior = solid and interior_path != 0 and j_a <= j_b
        if interior:
            interior = ray_interior(vol, p0, dp, 0.5 * (float(j_a) * h + float(j_a + 1) * h),
                                    0.5 * (float(j_b) * h + float(j_b + 1) * h))
        if probe == 1:
            out_rgba[tid] = wp.vec4(float(j_a), float(j_b), t_last, float(interior))
            out_samples[tid] = 0
            continue
        if probe >= 2 and probe <= 4:
            solid = False
        if probe == 4 and not looking:
            solid = False
        while j <= j_last and not done:
            if probe == 4 and looking:
                # the solid run's loop with its per-segment lookups but no sampling
                while True:
                    start = float(j) * h
                    end = float(j + 1) * h
                    if start < t_in or end > t_out:
                        break
                    pq = index_on_ray(vol, p0, dp, 0.5 * (start + end))
                    if mc.empty_flat[cell_index(mc, cell_containing(mc, pq))] != wp.uint8(0):
                        break
                    samples += 1
                    if samples >= target[tid]:
                        done = True
                        break
                    j += 1
                if done or j > j_last:
                    break
            if solid and looking:
                # Coarse steps: full segments of solid material in cells that are not empty, four at a time,
                # software-pipelined (solid_blocks.solid_lookup_run); the first segment in an empty cell (or a
                # partial one) goes to the general iteration below. Same segments, same order, same bits
                n_run += 1.0
                if interior:
                    acc, samples, j, done = solid_lookup_run(acc, samples, j, vol, field, mc, tf, st, cells, p0, dp,
                                                             t_in, t_out, h, model, rp.termination, inside)
                else:
                    acc, samples, j, done = solid_lookup_run(acc, samples, j, vol, field, mc, tf, st, cells, p0, dp,
                                                             t_in, t_out, h, model, rp.termination, clamped)
                if done or j > j_last:
                    break
            elif solid and not looking and not cell_empty:
                # Walking: the same for the walk's cells (solid_blocks.solid_walk_run), the walk state carried on
                if interior:
                    acc, samples, j, done, c, exits, t_exit, cell_empty = solid_walk_run(
                        acc, samples, j, c, exits, t_exit, cell_empty, vol, field, mc, tf, st, cells, p0, dp, inv_dp,
                        step_cell, t_in, t_out, h, model, rp.termination, inside)
                else:
                    acc, samples, j, done, c, exits, t_exit, cell_empty = solid_walk_run(
                        acc, samples, j, c, exits, t_exit, cell_empty, vol, field, mc, tf, st, cells, p0, dp, inv_dp,
                        step_cell, t_in, t_out, h, model, rp.termination, clamped)
                if done or j > j_last:
                    break
            elif not looking and not cell_empty and (probe < 2 or probe > 4):
                # The hot path: full segments in cells that are not empty, walking on across faces. A
                # segment is composited exactly when the general iteration below would composite it (its
                # midpoint's cell by the same walk, not empty) and in the same order, so the image is the
                # same; four in one cell are sampled before the first is composited (more loads in flight).
                # Partial segments, empty cells and the runs beyond them go to the general iteration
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
                        q1 = sample_scalar_in(vol, field, index_on_ray(vol, p0, dp, tm), rp.interpolation)
                        q2 = sample_scalar_in(vol, field, index_on_ray(vol, p0, dp, 0.5 * (end + end2)), rp.interpolation)
                        q3 = sample_scalar_in(vol, field, index_on_ray(vol, p0, dp, 0.5 * (end2 + end3)), rp.interpolation)
                        q4 = sample_scalar_in(vol, field, index_on_ray(vol, p0, dp, tm4), rp.interpolation)
                        samples += 1
                        acc = composite_post_sample_in(acc, tf, st, cells, q1[0], q1[1], end - start, 1, model, 1)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        samples += 1
                        acc = composite_post_sample_in(acc, tf, st, cells, q2[0], q2[1], end2 - end, 1, model, 1)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        samples += 1
                        acc = composite_post_sample_in(acc, tf, st, cells, q3[0], q3[1], end3 - end2, 1, model, 1)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        samples += 1
                        acc = composite_post_sample_in(acc, tf, st, cells, q4[0], q4[1], end4 - end3, 1, model, 1)
                        if acc[3] >= rp.termination:
                            done = True
                            break
                        j += 4
                        continue
                    q = sample_scalar_in(vol, field, index_on_ray(vol, p0, dp, tm), rp.interpolation)
                    samples += 1
                    acc = composite_post_sample_in(acc, tf, st, cells, q[0], q[1], end - start, 1, model, 1)
                    if acc[3] >= rp.termination:
                        done = True
                        break
                    j += 1
                if done or j > j_last:
                    break
            n_gen += 1.0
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
                if probe == 9 and looking:
                    # proximity clouds on the lookup: skip every segment whose midpoint lies in the empty
                    # cube around this cell (its far faces along the ray), then look the next one up
                    r9 = int(distance[cell_index(mc, c)]) - 1
                    q9 = wp.vec3i(wp.min(wp.max(c[0] + step_cell[0] * r9, 0), mc.empty.shape[2] - 1),
                                  wp.min(wp.max(c[1] + step_cell[1] * r9, 0), mc.empty.shape[1] - 1),
                                  wp.min(wp.max(c[2] + step_cell[2] * r9, 0), mc.empty.shape[0] - 1))
                    e9 = cell_walk_exits(mc, vol, q9, p0, inv_dp)
                    t9 = min_finite(e9[0], min_finite(e9[1], e9[2]))
                    n_face += 1.0
                    j = wp.max(j + 1, int(wp.floor(t9 * inv_h - 0.5)) + 1)
                    continue
                dup_skip = float(0.0)
                if probe == 6:
                    dup_c = c
                    dup_exits = exits
                    dup_skip = t_exit
                    if looking:
                        dup_exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
                        dup_skip = min_finite(dup_exits[0], min_finite(dup_exits[1], dup_exits[2]))  # cell_bound
                    while dup_skip < t_last:
                        # Inside an empty cube of cells (the distance map) jump to its last cell along the ray
                        radius = int(distance[cell_index(mc, dup_c)]) - 1
                        if radius >= jump:
                            n_cube += 0.0
                            dup_c, dup_exits, dup_skip = cell_cube_last(mc, vol, dup_c, radius, step_cell, p0, dp, inv_dp)
                            if dup_skip >= t_last:
                                break
                        n_face += 0.0
                        dnext_c, dnext_exits, dnext_t, dnext_empty = cell_walk_step(mc, vol, dup_c, dup_exits, step_cell, p0,
                                                                                inv_dp)
                        if not dnext_empty:
                            break
                        dup_c = dnext_c
                        dup_exits = dnext_exits
                        dup_skip = dnext_t
                run_c = c
                run_exits = exits
                t_skip = t_exit + 0.0 * dup_skip
                if looking:
                    run_exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
                    t_skip = min_finite(run_exits[0], min_finite(run_exits[1], run_exits[2])) + 0.0 * dup_skip
                while t_skip < t_last:
                    # Inside an empty cube of cells (the distance map) jump to its last cell along the ray
                    radius = int(distance[cell_index(mc, run_c)]) - 1
                    if radius >= jump:
                        n_cube += 1.0
                        run_c, run_exits, t_skip = cell_cube_last(mc, vol, run_c, radius, step_cell, p0, dp, inv_dp)
                        if t_skip >= t_last:
                            break
                    n_face += 1.0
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
                continue
            if probe == 3:
                # cross this non-empty cell whole, no sampling: the next segment past its exit
                ce = cell_walk_exits(mc, vol, c, p0, inv_dp)
                t_cell = min_finite(ce[0], min_finite(ce[1], ce[2]))
                j_next = wp.max(j + 1, int(wp.floor(t_cell * inv_h - 0.5)) + 1)
                samples += j_next - j
                if samples >= target[tid]:
                    break
                j = j_next
                continue
            if probe == 2:
                samples += 1
                if samples >= target[tid]:
                    break
                j += 1
                continue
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
                    sm1 = sample_scalar_in(vol, field, p, rp.interpolation)
                    sm2 = sample_scalar_in(vol, field, p2, rp.interpolation)
                    samples += 1
                    acc = composite_post_sample_in(acc, tf, st, cells, sm1[0], sm1[1], length, 1, model, 1)
                    if acc[3] >= rp.termination:
                        break
                    samples += 1
                    acc = composite_post_sample_in(acc, tf, st, cells, sm2[0], sm2[1], end2 - start2, 1, model, 1)
                    if acc[3] >= rp.termination:
                        break
                    j += 2
                    continue
            sm = sample_scalar_in(vol, field, p, rp.interpolation)
            samples += 1
            full = int(start >= t_in and end <= t_out)
            acc = composite_post_sample_in(acc, tf, st, cells, sm[0], sm[1], length, full, model, 1)
            if acc[3] >= rp.termination:
                break
            j += 1
        if probe == 5:
            acc = wp.vec4(n_gen, n_face, n_cube, n_run)
        out_rgba[tid] = acc
        out_samples[tid] = samples


