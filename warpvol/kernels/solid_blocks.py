"""Blocks of four full segments of solid material along a ray: the composite kernel's hot loops
(``renderers.raycast_composite_kernel``) sample, look up and composite four segments at a time.

One sampler for both kinds of ray, chosen at compile time by the sampler argument's type
(``InteriorSampler`` or ``ClampedSampler``: the loops are generic functions, specialised once per
type, so neither copy tests the kind per sample): an interior ray
(``sampling_interior.ray_interior``) takes the unclamped point ``sampling_interior.ray_point`` and
the clamp-free ``sampling_interior.sample_interior``, any other ray ``sampling.index_on_ray`` and
``sampling.sample_solid``; where ``ray_interior`` holds the two give the same floats bit for bit
(``sampling_interior``'s docstring), so a loop written once over these functions gives the same
image either way. A first version chose the sampler with a per-ray ``bool`` tested at each point
and sample: 8-20 % slower than two copies (single thread, 128^3 -> 256^2, 7 rounds).
``solid_sample_four`` samples a block's four segments together: for an interior ray in SIMD lanes
(``sampling_interior.sample_interior_four``), for any other four scalar samples; looking up,
``solid_flags_four`` tests the next block's four cells together (``interior_four_flags`` in lanes
for an interior ray). Each lane is the scalar function's float bit for bit.
``solid_prefetch_four`` asks the caches for an interior ray's block two blocks ahead of the one
composited (``sampling_interior.prefetch_interior_four``; no value changes).
``composite_four`` composites a block in order and stops at the first segment that reaches the
termination opacity, as four single steps would; ``composite_prefix`` the same for the first two or
three segments of a block (a run's end at coarse steps). The samplers read the C-order field: a bricked
copy (8^3 cells, one-voxel apron, the same bits) was measured in session 13 and dropped (no gain at
step 1, 0.95-0.99 at step 4 at 256^3, 1.02-1.05 with the field in cache; ``docs/conventions.md``,
"Empty space").
"""

from typing import Any

import warp as wp

from .classification import StepTableParams, TFParams
from .lane_snippets import LANE_RAY_POINT, LANE_RAY_POINTS
from .cell_walk import point_cell_flag  # its home since session 17 (still exported here)
from .macrocells import MacroCellParams, cell_walk_step, cell_walk_until
from .optical_models import composite_table_sample
from .sampling import VolumeParams, index_on_ray, sample_solid
from .sampling_interior import prefetch_interior_four, ray_point, sample_interior, sample_interior_four

wp.set_module_options({"enable_backward": False})


@wp.struct
class InteriorSampler:
    """The sampler of an interior ray (``ray_point``, ``sample_interior``): its flat-index strides."""

    dj: int
    dk: int


@wp.struct
class ClampedSampler:
    """The sampler of any other ray (``index_on_ray``, ``sample_solid``); no state."""

    unused: int


@wp.func
def solid_point(vol: VolumeParams, index_origin: wp.vec3, index_direction: wp.vec3, t: float,
                sampler: InteriorSampler) -> wp.vec3:
    """The sample point at ``t`` of an interior ray: ``ray_point`` (unclamped).

    Parameters
    ----------
    vol : VolumeParams
        The volume.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : float
        The ray parameter.
    sampler : InteriorSampler
        Selects this overload.
    """
    return ray_point(index_origin, index_direction, t)


@wp.func
def solid_point(vol: VolumeParams, index_origin: wp.vec3, index_direction: wp.vec3, t: float,  # noqa: F811
                sampler: ClampedSampler) -> wp.vec3:
    """The sample point at ``t`` of any ray: ``index_on_ray`` (clamped to the grid).

    Parameters
    ----------
    vol : VolumeParams
        The volume (its grid, for the clamp).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : float
        The ray parameter.
    sampler : ClampedSampler
        Selects this overload.
    """
    return index_on_ray(vol, index_origin, index_direction, t)


@wp.func
def solid_sample(vol: VolumeParams, field: wp.array(dtype=float), p: wp.vec3, sampler: InteriorSampler) -> float:
    """``sample_interior`` at ``p`` (``solid_point`` of an interior ray).

    Parameters
    ----------
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    p : wp.vec3
        The point.
    sampler : InteriorSampler
        The strides ``max(vol.row_stride, 1)``, ``max(vol.slice_stride, 1)``.
    """
    return sample_interior(field, p, sampler.dj, sampler.dk)


@wp.func
def solid_sample(vol: VolumeParams, field: wp.array(dtype=float), p: wp.vec3,  # noqa: F811
                 sampler: ClampedSampler) -> float:
    """``sample_solid`` at ``p`` (``solid_point`` of any ray).

    Parameters
    ----------
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    p : wp.vec3
        The point, clamped to the grid.
    sampler : ClampedSampler
        Selects this overload.
    """
    return sample_solid(vol, field, p)


@wp.func
def solid_sample_four(vol: VolumeParams, field: wp.array(dtype=float), index_origin: wp.vec3,
                      index_direction: wp.vec3, t: wp.vec4, sampler: InteriorSampler) -> wp.vec4:
    """The samples at four parameters of an interior ray, one per lane: ``sample_interior_four``
    (lane ``l`` is ``solid_sample`` at ``solid_point(t_l)`` bit for bit, in SIMD lanes).

    Parameters
    ----------
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters.
    sampler : InteriorSampler
        The strides ``max(vol.row_stride, 1)``, ``max(vol.slice_stride, 1)``.
    """
    return sample_interior_four(field, index_origin, index_direction, t, sampler.dj, sampler.dk)


@wp.func
def solid_sample_four(vol: VolumeParams, field: wp.array(dtype=float), index_origin: wp.vec3,  # noqa: F811
                      index_direction: wp.vec3, t: wp.vec4, sampler: ClampedSampler) -> wp.vec4:
    """The samples at four parameters of any ray: ``sample_solid`` at ``index_on_ray`` per lane.

    Parameters
    ----------
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters.
    sampler : ClampedSampler
        Selects this overload.
    """
    return wp.vec4(sample_solid(vol, field, index_on_ray(vol, index_origin, index_direction, t[0])),
                   sample_solid(vol, field, index_on_ray(vol, index_origin, index_direction, t[1])),
                   sample_solid(vol, field, index_on_ray(vol, index_origin, index_direction, t[2])),
                   sample_solid(vol, field, index_on_ray(vol, index_origin, index_direction, t[3])))


@wp.func
def solid_prefetch_four(field: wp.array(dtype=float), index_origin: wp.vec3, index_direction: wp.vec3, t: wp.vec4,
                        sampler: InteriorSampler):
    """Prefetch the corner rows of an interior ray's samples at ``t`` (``prefetch_interior_four``;
    a cache hint, no value changes).

    Parameters
    ----------
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters (points inside the grid).
    sampler : InteriorSampler
        The strides.
    """
    prefetch_interior_four(field, index_origin, index_direction, t, sampler.dj, sampler.dk)


@wp.func
def solid_prefetch_four(field: wp.array(dtype=float), index_origin: wp.vec3, index_direction: wp.vec3,  # noqa: F811
                        t: wp.vec4, sampler: ClampedSampler):
    """Any other ray: no prefetch (it keeps the scalar samplers).

    Parameters
    ----------
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters.
    sampler : ClampedSampler
        Selects this overload.
    """
    return


_INTERIOR_FOUR_FLAGS = r"""
#if defined(__CUDA_ARCH__)
// A GPU thread: point_cell_flag per lane, the same operations one by one
int any = 0;
for (int l = 0; l < 4; ++l) {
""" + LANE_RAY_POINT + r"""    px = px * inv_size;
    py = py * inv_size;
    pz = pz * inv_size;
    int cx = static_cast<int>(px);
    int cy = static_cast<int>(py);
    int cz = static_cast<int>(pz);
    cx = cx < nx - 1 ? cx : nx - 1;
    cy = cy < ny - 1 ? cy : ny - 1;
    cz = cz < nz - 1 ? cz : nz - 1;
    any = any | static_cast<int>(((const unsigned char*)flags.data)[(cz * ny + cy) * nx + cx]);
}
return any;
#else
""" + LANE_RAY_POINTS + r"""// macrocells.cell_containing: int(p / size) by the product with inv_size, min(., cells - 1)
X = X * inv_size;
Y = Y * inv_size;
Z = Z * inv_size;
v4i CX = __builtin_convertvector(X, v4i);
v4i CY = __builtin_convertvector(Y, v4i);
v4i CZ = __builtin_convertvector(Z, v4i);
const v4i LX = {nx - 1, nx - 1, nx - 1, nx - 1};
const v4i LY = {ny - 1, ny - 1, ny - 1, ny - 1};
const v4i LZ = {nz - 1, nz - 1, nz - 1, nz - 1};
v4i mx = CX < LX;
v4i my = CY < LY;
v4i mz = CZ < LZ;
CX = (CX & mx) | (LX & ~mx);
CY = (CY & my) | (LY & ~my);
CZ = (CZ & mz) | (LZ & ~mz);
// macrocells.cell_index (C order)
v4i Q = (CZ * ny + CY) * nx + CX;
const unsigned char* e = (const unsigned char*)flags.data;
const int any = e[Q[0]] | e[Q[1]] | e[Q[2]] | e[Q[3]];
return any;
#endif
"""


@wp.func_native(_INTERIOR_FOUR_FLAGS)
def interior_four_flags(flags: wp.array(dtype=wp.uint8), index_origin: wp.vec3, index_direction: wp.vec3, t: wp.vec4,
                        inv_size: float, nx: int, ny: int, nz: int) -> int:
    """The empty flags of the macro cells holding an interior ray's points at the four parameters of
    ``t``, or-ed: nonzero when any is empty. Per lane ``point_cell_flag(mc, ray_point(p0, dp, t_l))``
    (the same product, truncation and clamp, in SIMD lanes; a native snippet as
    ``sampling_interior.sample_interior_four``).

    Parameters
    ----------
    flags : wp.array(dtype=wp.uint8)
        ``mc.empty_flat`` (contiguous, ``macrocells.cell_index`` order).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters (their points inside the grid: ``sampling_interior.ray_interior``).
    inv_size : float
        ``mc.inv_size``.
    nx, ny, nz : int
        Cells per axis (``mc.empty.shape[2]``, ``[1]``, ``[0]``).
    """
    ...


@wp.func
def solid_flags_four(mc: MacroCellParams, vol: VolumeParams, index_origin: wp.vec3, index_direction: wp.vec3,
                     t: wp.vec4, sampler: InteriorSampler) -> int:
    """Nonzero when any of the four points of an interior ray at ``t`` lies in an empty cell
    (``interior_four_flags``).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol : VolumeParams
        The volume.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters.
    sampler : InteriorSampler
        Selects this overload.
    """
    return interior_four_flags(mc.empty_flat, index_origin, index_direction, t, mc.inv_size, mc.empty.shape[2],
                               mc.empty.shape[1], mc.empty.shape[0])


@wp.func
def solid_flags_four(mc: MacroCellParams, vol: VolumeParams, index_origin: wp.vec3,  # noqa: F811
                     index_direction: wp.vec3, t: wp.vec4, sampler: ClampedSampler) -> int:
    """Nonzero when any of the four points ``solid_point`` at ``t`` (clamped) lies in an empty cell.

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol : VolumeParams
        The volume (its grid, for the clamp).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters.
    sampler : ClampedSampler
        Selects this overload.
    """
    return int(point_cell_flag(mc, solid_point(vol, index_origin, index_direction, t[0], sampler))
               | point_cell_flag(mc, solid_point(vol, index_origin, index_direction, t[1], sampler))
               | point_cell_flag(mc, solid_point(vol, index_origin, index_direction, t[2], sampler))
               | point_cell_flag(mc, solid_point(vol, index_origin, index_direction, t[3], sampler)))



@wp.func
def composite_four(acc: wp.vec4, tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), s1: float,
                   s2: float, s3: float, s4: float, l1: float, l2: float, l3: float, l4: float, model: int,
                   termination: float):
    """``composite_table_sample`` of four samples in order, stopping after the first one that takes
    the opacity to ``termination``: ``(acc, segments composited)``, 1 to 4.

    Parameters
    ----------
    acc : wp.vec4
        The pixel so far (its opacity below ``termination``).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s1, s2, s3, s4 : float
        The samples, front to back.
    l1, l2, l3, l4 : float
        Their segments' lengths.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.

    Returns
    -------
    tuple
        The pixel (``wp.vec4``) and the segments composited (int).
    """
    a = composite_table_sample(acc, tf, st, cells, s1, l1, model)
    if a[3] >= termination:
        return a, 1
    a = composite_table_sample(a, tf, st, cells, s2, l2, model)
    if a[3] >= termination:
        return a, 2
    a = composite_table_sample(a, tf, st, cells, s3, l3, model)
    if a[3] >= termination:
        return a, 3
    return composite_table_sample(a, tf, st, cells, s4, l4, model), 4


@wp.func
def composite_prefix(acc: wp.vec4, tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), s1: float,
                     s2: float, s3: float, l1: float, l2: float, l3: float, count: int, model: int,
                     termination: float):
    """``composite_table_sample`` of the first ``count`` (2 or 3) of three samples in order, stopping
    after the first one that takes the opacity to ``termination``: ``(acc, segments composited)``,
    as ``count`` single steps would (``composite_four`` of a block's first segments).

    Parameters
    ----------
    acc : wp.vec4
        The pixel so far (its opacity below ``termination``).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s1, s2, s3 : float
        The samples, front to back (``s3`` unused for ``count`` 2).
    l1, l2, l3 : float
        Their segments' lengths.
    count : int
        The samples composited at most: 2 or 3.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.

    Returns
    -------
    tuple
        The pixel (``wp.vec4``) and the segments composited (int).
    """
    a = composite_table_sample(acc, tf, st, cells, s1, l1, model)
    if a[3] >= termination:
        return a, 1
    a = composite_table_sample(a, tf, st, cells, s2, l2, model)
    if a[3] >= termination or count == 2:
        return a, 2
    return composite_table_sample(a, tf, st, cells, s3, l3, model), 3


@wp.func
def solid_lookup_run(acc: wp.vec4, samples: int, j: int, vol: VolumeParams, field: wp.array(dtype=float),
                     mc: MacroCellParams, tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4),
                     p0: wp.vec3, dp: wp.vec3, t_in: float, t_out: float, h: float, model: int, termination: float,
                     sampler: Any):
    """Coarse steps (each midpoint looks its cell up): composite full segments ``j, j + 1, ...`` of
    solid material while their midpoints' cells are not empty, four at a time where the next four
    are full and none of their cells is empty, else one: ``(acc, samples, j, terminated?)``, ``j`` the
    first segment left (partial, or in an empty cell) for the kernel's general iteration.

    Software-pipelined: while block ``j`` is composited, block ``j + 4`` is already looked up and
    sampled (its loads in flight during the compositing chain); it is used exactly when the loop
    would take it whole (the same tests on the same points), so the segments, their order and the
    bits are those of one segment at a time. An interior ray also prefetches the corner rows of
    block ``j + 8`` (``solid_prefetch_four``, a cache hint: at coarse steps each sample reads new
    lines, and one block ahead does not hide their latency); the values are unchanged. Where the
    run ends within the next four segments (a midpoint's cell empty, or a segment not full), the two
    or three segments before the end, which the loop would take one at a time, are sampled together
    (``solid_sample_four``, the unused lanes at the first point) and composited in order
    (``composite_prefix``, each step's termination test kept): the same segments, order and bits
    (session 15: of a 256^3 -> 512^2 step-4 frame's 3.4e6 samples 163,000 were single steps, each
    waiting on its loads alone, 122,000 at a run's end and 41,500 at the ray's; a single segment
    before an empty cell stays a single step).

    Parameters
    ----------
    acc : wp.vec4
        The pixel so far.
    samples : int
        Samples taken so far.
    j : int
        The first segment.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid (``SKIP_EMPTY_FLAGS``).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    p0, dp : wp.vec3
        The ray in voxel-index space.
    t_in, t_out : float
        The ray's interval.
    h : float
        The step (segment ``j`` is ``[j h, (j + 1) h]``).
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    sampler : InteriorSampler or ClampedSampler
        The ray's sampler (``InteriorSampler`` only where ``ray_interior`` holds).
    """
    a = acc
    n = samples
    k = j
    done = bool(False)
    ready = bool(False)
    s = wp.vec4(0.0, 0.0, 0.0, 0.0)
    while True:
        start = float(k) * h
        end = float(k + 1) * h
        if start < t_in or end > t_out:
            break
        end2 = float(k + 2) * h
        end3 = float(k + 3) * h
        end4 = float(k + 4) * h
        if not ready:
            p1 = solid_point(vol, p0, dp, 0.5 * (start + end), sampler)
            if point_cell_flag(mc, p1) != wp.uint8(0):
                break
            # How many of segments k .. k + 3 the single steps would take: the full ones before the first
            # one in an empty cell (1 to 4; a segment that is not full has its flag read at the first
            # midpoint instead, which is not empty, and counts as a stop)
            tb = wp.vec4(0.5 * (start + end), 0.5 * (end + end2), 0.5 * (end2 + end3), 0.5 * (end3 + end4))
            full2 = end2 <= t_out
            full3 = end3 <= t_out
            full4 = end4 <= t_out
            f2 = point_cell_flag(mc, solid_point(vol, p0, dp, wp.where(full2, tb[1], tb[0]), sampler))
            f3 = point_cell_flag(mc, solid_point(vol, p0, dp, wp.where(full3, tb[2], tb[0]), sampler))
            f4 = point_cell_flag(mc, solid_point(vol, p0, dp, wp.where(full4, tb[3], tb[0]), sampler))
            ok2 = int(full2) * int(f2 == wp.uint8(0))
            ok3 = ok2 * int(full3) * int(f3 == wp.uint8(0))
            m = 1 + ok2 + ok3 + ok3 * int(full4) * int(f4 == wp.uint8(0))
            if m == 4:
                s = solid_sample_four(vol, field, p0, dp, tb, sampler)
                ready = True
            elif m > 1:
                # Two or three single steps (a run's end, or the ray's): their samples taken together (the
                # unused lanes repeat the first point) and composited in order, each step's termination
                # test kept
                s = solid_sample_four(vol, field, p0, dp, wp.vec4(tb[0], tb[1], wp.where(m == 3, tb[2], tb[0]), tb[0]),
                                      sampler)
                a, taken = composite_prefix(a, tf, st, cells, s[0], s[1], s[2], end - start, end2 - end,
                                            end3 - end2, m, model, termination)
                n += taken
                if a[3] >= termination:
                    done = True
                    k += taken - 1
                    break
                k += m
                continue
            if not ready:
                n += 1
                a = composite_table_sample(a, tf, st, cells, solid_sample(vol, field, p1, sampler), end - start, model)
                if a[3] >= termination:
                    done = True
                    break
                k += 1
                continue
        # Block k is sampled: the next block, where the loop would take it whole, ahead of compositing
        ready = False
        s_next = wp.vec4(0.0, 0.0, 0.0, 0.0)
        end8 = float(k + 8) * h
        if end8 <= t_out:
            end5 = float(k + 5) * h
            end6 = float(k + 6) * h
            end7 = float(k + 7) * h
            t_next = wp.vec4(0.5 * (end4 + end5), 0.5 * (end5 + end6), 0.5 * (end6 + end7), 0.5 * (end7 + end8))
            end12 = float(k + 12) * h
            if end12 <= t_out:
                # Two blocks ahead: ask the caches for the block after the next one's corner rows (a
                # hint; at coarse steps each sample reads new lines)
                solid_prefetch_four(field, p0, dp, wp.vec4(t_next[0] + 4.0 * h, t_next[1] + 4.0 * h,
                                                           t_next[2] + 4.0 * h, t_next[3] + 4.0 * h), sampler)
            if solid_flags_four(mc, vol, p0, dp, t_next, sampler) == 0:
                s_next = solid_sample_four(vol, field, p0, dp, t_next, sampler)
                ready = True
        a, taken = composite_four(a, tf, st, cells, s[0], s[1], s[2], s[3], end - start, end2 - end, end3 - end2,
                                  end4 - end3, model, termination)
        n += taken
        if a[3] >= termination:
            done = True
            break
        k += 4
        s = s_next
    return a, n, k, done


@wp.func
def solid_walk_run(acc: wp.vec4, samples: int, j: int, c: wp.vec3i, exits: wp.vec3, t_exit: float, cell_empty: bool,
                   vol: VolumeParams, field: wp.array(dtype=float), mc: MacroCellParams, tf: TFParams,
                   st: StepTableParams, cells: wp.array(dtype=wp.vec4), p0: wp.vec3, dp: wp.vec3, inv_dp: wp.vec3,
                   step_cell: wp.vec3i, t_in: float, t_out: float, h: float, model: int, termination: float,
                   sampler: Any):
    """Walking the cells (``macrocells.cell_walk_step``): composite full segments ``j, j + 1, ...``
    of solid material while the walk finds their midpoints' cells not empty, four at a time where the
    walk on to the fourth midpoint passes no empty cell (then the second and third midpoints' cells,
    passed on the way, are not empty either), else one: ``(acc, samples, j, terminated?, c, exits,
    t_exit, cell_empty)``, the walk's state where it stopped.

    Software-pipelined as ``solid_lookup_run``: the walk goes on to the next block's fourth midpoint
    and, where it passes no empty cell (the loop would take that block whole, in the same walk
    state), samples that block before this one is composited. The same segments, walk states,
    order and bits as one segment at a time. An interior ray prefetches block ``j + 8``'s corner
    rows as the lookup does (a cache hint).

    Parameters
    ----------
    acc : wp.vec4
        The pixel so far.
    samples : int
        Samples taken so far.
    j : int
        The first segment.
    c : wp.vec3i
        The walk's cell.
    exits : wp.vec3
        Its per-axis exits.
    t_exit : float
        Its exit ``t``.
    cell_empty : bool
        Whether it is empty.
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    mc : MacroCellParams
        The macro-cell grid (``SKIP_EMPTY_FLAGS``).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    p0, dp, inv_dp : wp.vec3
        The ray in voxel-index space and ``inverse_direction(dp)``.
    step_cell : wp.vec3i
        ``cell_walk_direction`` of the ray.
    t_in, t_out : float
        The ray's interval.
    h : float
        The step.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.
    sampler : InteriorSampler or ClampedSampler
        The ray's sampler.
    """
    a = acc
    n = samples
    k = j
    wc = c
    we = exits
    wt = t_exit
    empty = cell_empty
    done = bool(False)
    ready = bool(False)
    s = wp.vec4(0.0, 0.0, 0.0, 0.0)
    while True:
        start = float(k) * h
        end = float(k + 1) * h
        if start < t_in or end > t_out:
            break
        end2 = float(k + 2) * h
        end3 = float(k + 3) * h
        end4 = float(k + 4) * h
        if not ready:
            tm = 0.5 * (start + end)
            while tm >= wt:
                wc, we, wt, empty = cell_walk_step(mc, vol, wc, we, step_cell, p0, inv_dp)
            if empty:
                break
            tm4 = 0.5 * (end3 + end4)
            c4, e4, t4, empty4 = cell_walk_until(mc, vol, wc, we, wt, step_cell, p0, inv_dp, tm4)
            if end4 <= t_out and not empty4:
                wc = c4
                we = e4
                wt = t4
                s = solid_sample_four(vol, field, p0, dp, wp.vec4(tm, 0.5 * (end + end2), 0.5 * (end2 + end3), tm4),
                                      sampler)
                ready = True
            if not ready:
                n += 1
                s1 = solid_sample(vol, field, solid_point(vol, p0, dp, tm, sampler), sampler)
                a = composite_table_sample(a, tf, st, cells, s1, end - start, model)
                if a[3] >= termination:
                    done = True
                    break
                k += 1
                continue
        # Block k is sampled: walk on to the next block's fourth midpoint, ahead of compositing
        ready = False
        s_next = wp.vec4(0.0, 0.0, 0.0, 0.0)
        end8 = float(k + 8) * h
        if end8 <= t_out:
            end5 = float(k + 5) * h
            end6 = float(k + 6) * h
            end7 = float(k + 7) * h
            tm8 = 0.5 * (end7 + end8)
            end12 = float(k + 12) * h
            if end12 <= t_out:
                # Two blocks ahead: the block after the next one's corner rows (a cache hint)
                h4 = 4.0 * h
                solid_prefetch_four(field, p0, dp, wp.vec4(0.5 * (end4 + end5) + h4, 0.5 * (end5 + end6) + h4,
                                                           0.5 * (end6 + end7) + h4, tm8 + h4), sampler)
            c8, e8, t8, empty8 = cell_walk_until(mc, vol, wc, we, wt, step_cell, p0, inv_dp, tm8)
            if not empty8:
                wc = c8
                we = e8
                wt = t8
                s_next = solid_sample_four(vol, field, p0, dp, wp.vec4(0.5 * (end4 + end5), 0.5 * (end5 + end6),
                                                                       0.5 * (end6 + end7), tm8), sampler)
                ready = True
        a, taken = composite_four(a, tf, st, cells, s[0], s[1], s[2], s[3], end - start, end2 - end, end3 - end2,
                                  end4 - end3, model, termination)
        n += taken
        if a[3] >= termination:
            done = True
            break
        k += 4
        s = s_next
    return a, n, k, done, wc, we, wt, empty
