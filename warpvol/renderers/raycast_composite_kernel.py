"""The ray caster's specialised kernel for the most common scene (``raycast_composite_kernel``).

Unshaded emission-absorption or absorption, post-classified, front to back: the general
``raycast_kernel`` (``renderers.raycast_kernel``) gives the same image bit for bit. The kernel is a
Warp module of its own so that a render compiles only the kernel it launches: Warp compiles a
module's kernels together on its first launch, and with an empty kernel cache the general kernel,
with every model, classification and shading branch, takes most of the ray caster's compile time.

Full segments in cells that are not empty run in a hot loop of their own (four samples in flight,
the walk inline; specialised for solid material with a step table), the field and the step table
come as array arguments, and the launcher's visiting order interleaves the
bands over the tiles (``raycast.pixel_order``): all of it the same image bit for bit (the kernel's
docstring). Measured in session 8 on the shared 2-core machine at load 4-14 (single-thread CPU time
of a 256^3 -> 512^2 render, new / old, min of interleaved processes): bench 0.73 and 0.92 in two
runs, zero_min 0.92 and 0.97; at 128^3 -> 256^2 0.98-1.0. The tiles' CPU times at 2 threads went
from 2-228 ms (band order) to 48-96 ms (interleaved).

Session 9, also bit for bit: at coarse steps (the cell lookup) full segments of solid material with
a step table get a hot loop of their own (four midpoints looked up, then sampled, then composited in
order); and each CPU thread casts ``rays`` (``RAYS_PER_THREAD``, 8; 32 since session 15) consecutive rays of the visiting
order, because Warp's CPU loop copies the kernel's arguments (about 1.7 KB of structs) for every
thread. Single-thread CPU time in one process, rays per thread 8 against 1, 128^3 -> 256^2, min of 8
alternating rounds: step 4 voxels 49.5 / 55.3 ms (median per-round ratio 0.89), step 1 111.6 / 114.7
ms (0.97); 64 rays per thread are no faster than 8. A ray that misses the volume costs about 90 ns
(115 before). Both changes against the session-8 kernel in one process (its source loaded beside
this one, 5 alternating rounds, 256^3 -> 512^2, thread CPU time, load 13, the same images and
samples): bench step 1 752 / 762 ms min (55.5 / 56.2 ns a sample; median per-round ratio 0.94),
step 4 273 / 294 ms (0.98), zero_min 664 / 672 ms (1.02); step 4 / step 1 0.364 against 0.385. What the timings on the shared machine are made of: VTK leaves no thread running after
a frame (``vtkFixedPointVolumeRayCastMapper`` spawns and joins its ``vtkMultiThreader`` threads per
frame, ``vtkSMPTools`` runs ``Sequential``; 0.1 ms of process CPU during 1 s idle after a VTK frame, 2
threads before and after), and the field is in transparent huge pages (62 of its 64 MiB at 256^3,
numpy's ``madvise``; in every process tried). The spread comes from the machine: one and the same
single-thread render takes 0.77-1.16 s of thread CPU time in different processes at load 9-11
(caches and memory shared with other processes), so only interleaved in-process ratios mean anything.

Session 10, bit for bit and the same samples. Three changes: (1) A run of empty cells jumps across
the empty cube around a cell. ``distance`` is the Chebyshev distance map of the flags
(``renderers.empty_distance``), and ``macrocells.cell_cube_last`` puts the walk in the last cube cell
on the ray, the state the face-by-face walk reaches. (2) The walking solid hot loop composites
four segments together also across cell faces, when no cell on the way to the fourth midpoint is
empty. Before, a block had to lie in one cell, and the single-segment iterations took 25 % of a
step-1 frame. (3) A pixel outside ``bounds``, the rectangle of the clip box's projected corners
(``renderers.ray_bounds``), is written as a miss without its ray.

Is the sample memory-bound? No. Single thread, 512^2, the bench scene at 64^3 (1 MiB, in L2),
128^3 and 256^3 (64 MiB, past the 35.8 MiB L3), at load 1: 61.8, 60.1 and 59.4 ns a sample at step 1.
The extra cost of a sample (step 1 to 0.5) is 47, 42 and 37 ns. The VM has no hardware cache
counters (``perf stat``: not supported). Rays already go in 8 x 8 squares, so no packet order or
bricked layout was built.

Against the session-9 kernel in one process (its source loaded beside this one, 5 alternating
rounds, 256^3 -> 512^2, thread CPU time, load 9-11, the same images and samples):

- bench step 1: 764 -> 692 ms min, 56.5 -> 51.2 ns a sample; median per-round ratio 0.91
  (0.85-1.20);
- step 4: 298 -> 271 ms, 0.87 (0.82-1.13);
- zero_min: 667 -> 616 ms, 0.92 (0.87-1.03).

Session 11, bit for bit and the same samples: interior rays. A ray whose first and last full
segments' midpoints lie inside the grid (``sampling_interior.ray_interior``, once per ray) has every
full segment's midpoint inside (the computed point is monotone in ``t``), so its two solid loops
(walking and looking up) sample with ``sampling_interior.sample_interior``: no clamps of the point,
the corner or the index. Alone that bought nothing measurable (single thread, 128^3 -> 256^2, 7
rounds: median per-round ratio 1.00 at step 1, 1.00 at step 4): a sample is bound by its dependent
chain (point, corner, eight loads, seven blends, the table index, the table load, the composite),
not by its instruction count. Removing the flat index's ``max(., 0)`` as well made it 5 % slower:
Warp wraps a negative array index (``if (i < 0) i += n``), and only that ``max`` lets the compiler
drop the wrap's compare and select from each of the eight loads. What helps is software
pipelining: in both interior loops a block of four full segments is looked up (or walked to) and
sampled one block ahead, before the block before it is composited, so its loads are in flight
while the compositing chain runs; the block is used exactly when the loop would take it whole (the
same tests on the same points, the walk's same states), else the loop goes on as before. How the
time splits (``perf record -e cpu-clock`` on the JIT code, the module's ``.o`` in the kernel cache
at the mapping's page base): the hottest instructions follow the step table's load and the field's
loads, each at the end of a dependent chain. Step 4 against step 1: a frame whose cells are all
empty (the bench field, a TF of opacity 0) costs 43 ms at 256^3 -> 512^2 (single thread, min of 5;
5 ms of it per frame, about 145 ns a pixel for the rays). Net of it a sample costs about 61 ns at
step 4 and 54 ns at step 1 (frames of 250 and 781 ms); so the ~80 ns a sample at step 4 is mostly
per-ray work (17 % of the frame, 6 % at step 1), not cache misses: at step 4 a sample cost 83 ns
at 64^3 (in L2) and 90 ns at 256^3, -> 512^2 (process CPU time, one run each, load 1).

Against the session-10 kernel in one process (its source loaded beside this one, alternating per
round, single thread, thread CPU time, load 5-6; the same images and samples):

- 256^3 -> 512^2, two runs: bench step 1 median per-round ratio 0.973 (0.76-1.10) and 0.886
  (0.72-1.13), min 748 -> 729 and 830 -> 765 ms (55.2 -> 53.8, 61.3 -> 56.5 ns a sample); step 4
  0.953 (0.925-0.961), 277 -> 264 ms (81.3 -> 77.5 ns); zero_min 1.011 (0.84-1.16) and 0.958
  (0.80-1.14), 681 -> 714 and 762 -> 702 ms;
- 128^3 -> 256^2 (9 rounds): step 1 0.917 (0.76-1.23), 118 -> 92 ms; step 4 0.950 (0.76-1.01),
  48.8 -> 44.7 ms; zero_min 0.913 (0.77-1.21), 93.9 -> 79.3 ms.

The issue's rows, VTK interleaved in one process (``target_rows``' ``_interleaved``, 2 threads, 5
rounds, 256^3 -> 512^2, both kernels in the process; load 8-10, where VTK took 4 s, not 0.5), two
runs, old -> new, median (per-round spread of new): bench 0.876 -> 0.856 (0.74-1.08) and 0.840 ->
0.742 (0.61-0.92); zero_min 0.808 -> 0.782 (0.71-0.80) and 0.774 -> 0.620 (0.59-1.19); step 4 /
step 1 0.407 -> 0.369 (0.35-0.40) and 0.389 -> 0.353 (0.27-0.40). New / old in the same rounds:
step 1 0.977 and 0.883, step 4 0.885 and 0.800, zero_min 0.968 and 0.801.

Session 11, second round, bit for bit: the interior loops had been copies of the solid loops (about
200 lines). Now each solid loop is written once, as a generic function of ``kernels.solid_blocks``
(``solid_walk_run``, ``solid_lookup_run``) whose sampler argument's type (``InteriorSampler``,
``ClampedSampler``) picks the point and the sample; the kernel calls it with either, so Warp
compiles two specialisations and neither tests the kind per sample (a per-ray ``bool`` tested at each
point was 8-20 % slower, 128^3 -> 256^2). Rays that are not interior are now software-pipelined
too. Single thread, 256^3 -> 512^2, the session-10 kernel, the first round's and this one in one
process, rotating order, 5 rounds, two runs (load 4-8), median per-round ratio (spread), this
round / session 10: step 1 0.834 (0.71-0.96) and 0.887 (0.77-0.94), step 4 1.026 (0.64-1.15) and
1.036 (0.91-1.13), zero_min 0.839 (0.67-1.03) and 0.918 (0.85-1.09); this round / the first:
0.943 and 0.936, 0.982 and 0.990, 0.971 and 0.960 (min 629 and 864 ms at step 1, 46.5 and 63.8 ns
a sample). Also tried: one loop for both marches (the walk's state in a struct, the cell test an
overload per march type): the same bits, but 1.022 / 1.017 / 1.079 the time of the two loops
(single thread, 256^3, 5 rounds, in one process); not kept. The issue's rows, VTK interleaved in
one process (2 threads, 5 rounds, 256^3 -> 512^2, load 4-8), two runs, session 10 / first round /
this round, median: bench 0.966 / 0.820 / 0.774 and 0.816 / 0.733 / 0.735; zero_min 1.023 / 0.747 /
0.863 and 0.850 / 0.763 / 0.735; step 4 / step 1 0.354 / 0.354 / 0.375 and 0.353 / 0.322 / 0.336
(per-round spreads of this round's rows 0.29-1.76 and 0.28-1.25: two threads on the shared machine).

Session 12 measured and dropped two rays a thread in lockstep (1.10 the time at step 1, 1.25 at step
4: one ray's pipelined block already fills the out-of-order window) and a tail block at coarse
steps (1.01). A step-4 frame (single thread, 256^3 -> 512^2) is about 11 % ray set-up, 11 % crossing
empty runs (the same 28 ms as at step 1) and samples at 55 ns against step 1's 45 ns (new cache
lines a sample, a lookup a segment): ``docs/conventions.md``, "Empty space", has
the breakdown.

Session 13, bit for bit and the same samples: tile spans. Per frame ``ray_span_tiles_kernel``
projects the non-empty cells (only those on the boundary of the non-empty set where every ray starts
outside it) and gives each 4 x 4 pixel tile the ``t`` range ``[t_lo, t_hi]`` its rays may meet them
in (``renderers.ray_bounds.tile_spans``; cells grown by half a voxel, rectangles by a pixel). Looking
up cells, a pixel of an empty tile is a miss before its camera ray, and a ray starts at the last
segment ending before ``t_lo`` and stops after ``t_hi``; walking, where no midpoint lies past the
walk's grid exit (``macrocells.cell_walk_grid_exit``), an empty tile's ray is a miss after its set-up
and a ray stops after ``t_hi`` (its start keeps the walk's state). 4 x 4 tiles cast 2.7 % fewer rays
than 8 x 8 on the bench; the step, its inverse and the flags are read once per launch, not per ray.
Timings: ``docs/conventions.md``.

Session 14, bit for bit and the same samples: an interior ray's block of four segments is sampled
in SIMD lanes (``sampling_interior.sample_interior_four``) and, looking up, the next block's four
cell flags are found in lanes (``solid_blocks.interior_four_flags``): native snippets doing the
scalar code's operations per lane. Single thread, 256^3 -> 512^2, six alternating process pairs
against session 13: step 1 0.91, step 4 0.90, zero_min 0.90 the CPU time (``docs/conventions.md``).
Then (step4, the same bits and samples) both solid loops prefetch an interior ray's corner rows two
blocks ahead (``solid_blocks.solid_prefetch_four``): single thread, both packages in one process,
step 4 0.96, step 1 0.97, zero_min 0.98-0.995 the CPU time (``docs/conventions.md``).

Session 15, bit for bit and the same samples: on one thread the launcher casts the bands in order
(interleaved over the tiles only for two threads or more), each thread casts 32 rays
(``RAYS_PER_THREAD``), and at coarse steps a solid run's last two or three segments are sampled
together (``solid_blocks.composite_prefix``). Single thread, 256^3 -> 512^2, against session 14 in 8
alternating process pairs: step 4 0.90, step 1 0.93, zero_min 0.94 the CPU time
(``docs/conventions.md``, "Empty space").

Session 18 measured where the step-4 frame's fixed work goes and kept nothing: the general
iteration's samples (all of them partial segments at a ray's ends, about 44,000 a frame) are 3 % of
the step-4 kernel (15 % at step 64); the step-4 excess over step 1 is the block sample's loads (63
against 27.5 ns a block of four), and with those loads confined to L1 (a diagnostic, not the image)
step 4 / step 1 would still be about 0.37. A solid partial-segment path, prefetches of the partial
segments and of the next band's ray, padded rows and larger squares measured 0.98-1.10
(``docs/conventions.md``, "Session 18 (ray18)").
"""

import warp as wp

from ..kernels.classification import StepTableParams, TFParams
from ..kernels.constants import INFINITE_DISTANCE, INTERP_TRILINEAR, SKIP_EMPTY_FLAGS
from ..kernels.finite_math import max_finite, min_finite
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.macrocells import (MacroCellParams, cell_containing, cell_cube_last, cell_index, cell_of,
                                  cell_walk_direction, cell_walk_exits, cell_walk_grid_exit, cell_walk_step)
from ..kernels.optical_models import composite_post_sample_in
from ..kernels.sampling import VolumeParams, index_on_ray, sample_scalar_in
from ..kernels.sampling_interior import ray_interior
from ..kernels.solid_blocks import ClampedSampler, InteriorSampler, solid_lookup_run, solid_walk_run
from .ray_bounds import SPAN_TILE
from .ray_interval import RayParams, ray_interval

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: ``spans`` holds one ``(t_lo, t_hi)`` per tile of ``2^SPAN_TILE_SHIFT`` pixels square (4 x 4).
SPAN_TILE_SHIFT = wp.constant(SPAN_TILE)  # the launcher's tile size (ray_bounds.tile_spans), one definition


@wp.kernel
def raycast_composite_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams,
                             mc: MacroCellParams, rp: RayParams, ray_offset: int, pixels: wp.array(dtype=int),
                             lookup: int, field: wp.array(dtype=float), cells: wp.array(dtype=wp.vec4),
                             distance: wp.array(dtype=wp.uint8), jump: int, rays: int, ray_count: int,
                             bounds: wp.vec4i, interior_path: int, spans: wp.array(dtype=wp.vec2), span_width: int,
                             out_rgba: wp.array(dtype=wp.vec4), out_samples: wp.array(dtype=int)):
    """``raycast_kernel`` specialised to the most common scene: unshaded emission-absorption or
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
    over ``raycast.COARSE_STEP_CELLS`` of a cell edge, where most segments cross a face and the
    walk's data-dependent crossing loop costs more; since session 17 at every step) each midpoint
    looks its cell up instead (``macrocells.cell_containing``, a multiply per axis): the same image
    bit for bit, the apron making a face's rounding exact either way (a midpoint within a rounding error of a face may be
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
    spans : wp.array(dtype=wp.vec2)
        Looking up cells: per 4 x 4 pixel tile the ``t`` range in which its rays may meet a non-empty
        cell, as ``(t_lo, -t_hi)`` (``ray_span_tiles_kernel``, ``renderers.ray_bounds.tile_spans``). A pixel of a tile with
        an empty range is a miss without its ray; the others start at the last segment ending before
        ``t_lo`` and stop at the first starting after ``t_hi`` (every segment outside holds an empty
        midpoint: the same segments sampled, the same image and samples).
    span_width : int
        Tiles per image row; 0: ``spans`` is a dummy, not read (walking, or no skipping).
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
    # Per launch, not per ray (the struct loads and the division sit beside the rays' stores)
    h = rp.step
    inv_h = 1.0 / h
    model = rp.model
    skipping = mc.mode == SKIP_EMPTY_FLAGS
    looking = skipping and lookup != 0  # coarse steps: each midpoint looks its cell up, no walk
    # Solid material, trilinear, a step table: the hot loop without the per-sample tests of m and the table
    solid = vol.has_invalid == 0 and rp.interpolation == INTERP_TRILINEAR and st.size > 0
    for ray in range(ray_first, wp.min(ray_first + rays, ray_count)):
        packed = pixels[ray]
        row = packed >> 16
        col = packed & 65535
        tid = row * cam.width + col
        if row < bounds[0] or row > bounds[1] or col < bounds[2] or col > bounds[3]:
            out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)  # outside the box's image: the ray misses
            out_samples[tid] = 0
            continue
        span = wp.vec2(0.0, float(INFINITE_DISTANCE))
        use_span = span_width > 0
        if use_span:
            # The t range of the non-empty cells this pixel's 4 x 4 tile may meet (ray_span_tiles_kernel)
            span = spans[(row >> SPAN_TILE_SHIFT) * span_width + (col >> SPAN_TILE_SHIFT)]
            span = wp.vec2(span[0], -span[1])  # stored as (t_lo, -t_hi)
            if lookup != 0 and span[1] < span[0]:
                out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)  # every midpoint in an empty cell: no sample
                out_samples[tid] = 0
                continue
        o0, d = camera_ray(cam, row, col)
        o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
        if t_out <= t_in:
            out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
            out_samples[tid] = 0
            continue

        j = int(wp.floor(t_in / h))
        j_last = int(wp.ceil(t_out / h)) - 1
        acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
        samples = int(0)
        c = wp.vec3i(0, 0, 0)
        exits = wp.vec3(INFINITE_DISTANCE, INFINITE_DISTANCE, INFINITE_DISTANCE)
        t_exit = float(INFINITE_DISTANCE)
        cell_empty = False
        step_cell = cell_walk_direction(inv_dp)
        t_last = 0.5 * (wp.max(float(j_last) * h, t_in) + t_out)  # a run of empty cells past it skips nothing
        if use_span and not looking:
            # Walking: only where no midpoint lies past the walk's grid exit (cell_walk_step samples there)
            use_span = t_last < cell_walk_grid_exit(mc, vol, p0, inv_dp, step_cell)
            if use_span and span[1] < span[0]:
                out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)  # every midpoint's walked cell empty: no sample
                out_samples[tid] = 0
                continue
        if skipping and not looking:
            # Walk the macro cells along the ray, starting in the cell of the first segment's midpoint
            t_first = 0.5 * (wp.max(float(j) * h, t_in) + wp.min(float(j + 1) * h, t_out))
            c = cell_of(mc, index_on_ray(vol, p0, dp, t_first))
            exits = cell_walk_exits(mc, vol, c, p0, inv_dp)
            t_exit = wp.min(exits[0], wp.min(exits[1], exits[2]))
            cell_empty = mc.empty_flat[cell_index(mc, c)] != wp.uint8(0)
        done = bool(False)
        # Interior: every full segment's midpoint (j_a ... j_b) inside the grid, so the solid loops may
        # sample without clamps (sampling_interior.ray_interior; the same bits)
        j_a = j + int(float(j) * h < t_in)
        j_b = j_last - int(float(j_last + 1) * h > t_out)
        interior = solid and interior_path != 0 and j_a <= j_b
        if interior:
            interior = ray_interior(vol, p0, dp, 0.5 * (float(j_a) * h + float(j_a + 1) * h),
                                    0.5 * (float(j_b) * h + float(j_b + 1) * h))
        if use_span:
            # Segments wholly before the tile's first non-empty cell or after its last hold only empty
            # midpoints (skipped, no sample): start (looking up) and stop there (the same segments sampled)
            if looking:
                j = wp.max(j, int(wp.floor(span[0] * inv_h)) - 1)
            j_last = wp.min(j_last, int(wp.floor(span[1] * inv_h)) + 1)
            t_last = wp.min(t_last, span[1])
        while j <= j_last and not done:
            if solid and looking:
                # Coarse steps: full segments of solid material in cells that are not empty, four at a time,
                # software-pipelined (solid_blocks.solid_lookup_run); the first segment in an empty cell (or a
                # partial one) goes to the general iteration below. Same segments, same order, same bits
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
            elif not looking and not cell_empty:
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
        out_rgba[tid] = acc
        out_samples[tid] = samples


#: Interior rays sample without clamps in the solid loops (the kernel's ``interior_path``; tests
#: switch it off to compare: the same images and samples).
INTERIOR_PATH = True

#: Rays each ``raycast_composite_kernel`` thread casts on the CPU. Warp's CPU loop copies the kernel's
#: arguments (about 1.7 KB of structs) once per thread: with 8 rays a thread the copy was 2.2 % of a
#: step-4 frame's profile (session 15); 32 rays take 0.98 its CPU time at step 4 and the same at step 1.
#: Any count gives the same image (each ray is cast alone); a tile of whole bands is whole threads
#: where ``RAY_BLOCK * width`` is a multiple of it, else a tile's last thread casts into the next band.
RAYS_PER_THREAD = 32


def rays_per_thread(device):
    """The kernel's ``rays`` argument on ``device``: :data:`RAYS_PER_THREAD` on the CPU, 1 on a GPU.

    Parameters
    ----------
    device : str
        The Warp device.
    """
    return RAYS_PER_THREAD if device == "cpu" else 1


@wp.kernel
def pixel_order_kernel(row_first: int, row_count: int, width: int, block: int, out: wp.array(dtype=int)):
    """The visiting order of ``raycast_composite_kernel``: ray ``q`` casts pixel
    ``geometry.pixel_in_blocks(q, ...)``, stored as ``row * 65536 + col`` (rows and columns below 65536).

    Parameters
    ----------
    row_first, row_count : int
        The image rows cast.
    width : int
        The image width in pixels.
    block : int
        Rays are cast in ``block`` x ``block`` squares of pixels.
    out : wp.array(dtype=int)
        ``row_count * width`` packed pixels.
    """
    q = wp.tid()
    pixel = pixel_in_blocks(q, row_first, row_count, width, block)
    out[q] = (pixel[0] << 16) | pixel[1]


@wp.kernel
def ray_span_tiles_kernel(cam: CameraParams, mc: MacroCellParams, cell_list: wp.array(dtype=int), cell_world: wp.vec3,
                          box_lo: wp.vec3, box_hi: wp.vec3, expand: wp.vec3, margin: float, slack: float,
                          span_width: int, span_height: int, out: wp.array(dtype=wp.vec2)):
    """Per 4 x 4 pixel tile the ``t`` range ``(t_lo, t_hi)`` in which its rays may meet a non-empty
    macro cell (``renderers.ray_bounds.tile_spans``); one thread per listed cell, run in one launch
    (``atomic_min`` of ``(t_lo, -t_hi)``, which starts at ``(1e30, 1e30)``).

    A listed cell's box (index ``[I B, (I+1) B]`` per axis in world units), grown by ``expand`` and
    cut to the clip box grown by ``expand``, is projected: its eight corners' pixel rectangle
    (``ray_bounds``' projection), widened by ``margin`` pixels, bounds the pixels whose rays meet it
    (the box is convex); a corner not in front of the eye gives every tile. Along such a ray a point
    of the box lies at ``t`` between the box's distance from the eye and its farthest corner's
    (perspective; orthographic: the corners' depths), less ``slack`` (the jitter's shift) at the near end.

    Parameters
    ----------
    cam : CameraParams
        The camera in the kernel frame.
    mc : MacroCellParams
        The grid (its shape).
    cell_list : wp.array(dtype=int)
        Flat indices (``macrocells.cell_index``) of the cells to project (``ray_bounds.span_cells``).
    cell_world : wp.vec3
        A cell's edge in world units per axis (``B * spacing``).
    box_lo, box_hi : wp.vec3
        The clip box.
    expand : wp.vec3
        World distance each box is grown by per axis (half a voxel: far above the rays' rounding).
    margin : float
        Pixels added on every side of a rectangle.
    slack : float
        Subtracted from ``t_lo`` (the jitter's largest shift, or 0).
    span_width, span_height : int
        Tiles per image row and column.
    out : wp.array(dtype=wp.vec2)
        ``(t_lo, -t_hi)`` per tile, ``span_width * span_height`` of them, row-major.
    """
    q = cell_list[wp.tid()]
    ni = mc.empty.shape[2]
    nj = mc.empty.shape[1]
    cell = wp.vec3(float(q % ni), float((q // ni) % nj), float(q // (ni * nj)))
    lo = wp.max(wp.cw_mul(cell, cell_world), box_lo) - expand
    hi = wp.min(wp.cw_mul(cell + wp.vec3(1.0, 1.0, 1.0), cell_world), box_hi) + expand
    if lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2]:
        return  # outside the clip box: no ray samples in it
    r_lo = lo - cam.position
    r_hi = hi - cam.position
    c0 = float(INFINITE_DISTANCE)
    c1 = float(-INFINITE_DISTANCE)
    r0 = float(INFINITE_DISTANCE)
    r1 = float(-INFINITE_DISTANCE)
    d0 = float(INFINITE_DISTANCE)
    d1 = float(-INFINITE_DISTANCE)
    whole = False
    for corner in range(8):
        r = wp.vec3(wp.where((corner & 1) != 0, r_hi[0], r_lo[0]), wp.where((corner & 2) != 0, r_hi[1], r_lo[1]),
                    wp.where((corner & 4) != 0, r_hi[2], r_lo[2]))
        depth = wp.dot(r, cam.forward)
        u = wp.dot(r, cam.right)
        v = wp.dot(r, cam.up)
        d0 = wp.min(d0, depth)
        d1 = wp.max(d1, depth)
        if cam.parallel == 0:
            if depth > 1.0e-6 * wp.length(r):
                inv = 1.0 / depth
                u = u * inv
                v = v * inv
            else:
                whole = True
        c0 = wp.min(c0, u)
        c1 = wp.max(c1, u)
        r0 = wp.min(r0, v)
        r1 = wp.max(r1, v)
    t_near = d0
    t_far = d1
    if cam.parallel == 0:
        t_near = wp.length(wp.max(wp.max(r_lo, -r_hi), wp.vec3(0.0, 0.0, 0.0)))
        t_far = wp.length(wp.max(wp.abs(r_lo), wp.abs(r_hi)))
    tile = float(1 << SPAN_TILE_SHIFT)
    a0 = 0
    a1 = span_width - 1
    b0 = 0
    b1 = span_height - 1
    if not whole:
        sx = 0.5 * float(cam.width) / cam.half_width  # col = (u / half_width + 1) W / 2 - 1/2, increasing in u
        sy = 0.5 * float(cam.height) / cam.half_height  # row = (1 - v / half_height) H / 2 - 1/2, decreasing in v
        a0 = int(wp.floor(wp.max(c0 * sx + (0.5 * float(cam.width) - 0.5) - margin, 0.0) / tile))
        a1 = int(wp.floor(wp.min(c1 * sx + (0.5 * float(cam.width) - 0.5) + margin, float(cam.width - 1)) / tile))
        b0 = int(wp.floor(wp.max((0.5 * float(cam.height) - 0.5) - r1 * sy - margin, 0.0) / tile))
        b1 = int(wp.floor(wp.min((0.5 * float(cam.height) - 0.5) - r0 * sy + margin, float(cam.height - 1)) / tile))
    for b in range(b0, b1 + 1):
        for a in range(a0, a1 + 1):
            wp.atomic_min(out, b * span_width + a, wp.vec2(t_near - slack, -t_far))
