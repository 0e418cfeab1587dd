"""The macro-cell grid's parameters and the ray's walk through its cells (Amanatides & Woo,
"A fast voxel traversal algorithm for ray tracing", Eurographics 1987).

``MacroCellParams``, a point's cell (``cell_of``, ``cell_index``) and the walk: per axis the ``t``
of the next face (``cell_walk_exits``), the step direction (``cell_walk_direction``) and one
crossing (``cell_walk_step``); the lookup of a point's cell by a multiply per axis
(``cell_containing``, ``point_cell_flag``: moved here from ``macrocells`` and ``solid_blocks`` in session
17, unchanged and still exported there); and the crossing of a run of empty cells from a looked-up
cell (``empty_run_exit``, the shaded kernels'). The walk moved here from ``kernels.macrocells`` in
session 14, unchanged (``macrocells`` still exports it), so a kernel that needs only these (the
default render's ``raycast_shaded_packed_kernel``) does not decorate the grid's reduction kernel and
the other bounds at import (Warp parses each function's source; docs/conventions.md, "Start-up"). The grid
itself is described in ``macrocells``.
"""

import warp as wp

from .constants import INFINITE_DISTANCE
from .finite_math import min_finite
from .volume_index import VolumeParams

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.struct
class MacroCellParams:
    """The grid and which skip test the kernel applies (``SKIP_*``)."""

    empty: wp.array3d(dtype=wp.uint8)  # 1 where the cell is transparent (or lacks the iso level)
    empty_flat: wp.array(dtype=wp.uint8)  # the same flags, one index per cell (``cell_index``)
    minmax: wp.array3d(dtype=wp.vec2)  # per cell (min, max) of valid voxels
    size: int
    inv_size: float  # 1 / size
    mode: int


@wp.func
def cell_coordinate(mc: MacroCellParams, p: float, cells: int) -> int:
    """``floor(p) // size`` clamped to ``cells - 1``, by a float multiply and an exact integer
    correction (an integer division by a run-time size costs tens of cycles).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    p : float
        A continuous voxel index along one axis, ``p >= 0``.
    cells : int
        The number of cells along that axis.
    """
    v = int(p)
    c = int(float(v) * mc.inv_size)
    if c * mc.size > v:
        c -= 1
    elif (c + 1) * mc.size <= v:
        c += 1
    return wp.min(c, cells - 1)


@wp.func
def cell_of(mc: MacroCellParams, p: wp.vec3) -> wp.vec3i:
    """Macro cell holding voxel index ``p`` (clamped to the grid, so ``p >= 0``).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``.

    Returns
    -------
    wp.vec3i
        The cell ``(I, J, K)``.
    """
    return wp.vec3i(cell_coordinate(mc, p[0], mc.empty.shape[2]),
                    cell_coordinate(mc, p[1], mc.empty.shape[1]),
                    cell_coordinate(mc, p[2], mc.empty.shape[0]))


@wp.func
def cell_index(mc: MacroCellParams, c: wp.vec3i) -> int:
    """Flat index of cell ``c`` into ``empty_flat`` (C order; max: no negative-index wrap).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    c : wp.vec3i
        The cell ``(I, J, K)``.
    """
    return wp.max((c[2] * mc.empty.shape[1] + c[1]) * mc.empty.shape[2] + c[0], 0)


@wp.func
def cell_containing(mc: MacroCellParams, p: wp.vec3) -> wp.vec3i:
    """Macro cell of voxel index ``p >= 0`` by one multiply per axis: ``int(p / size)``, clamped.

    Cheaper than ``cell_of`` (no integer correction), for a per-sample empty test. Within a
    rounding error of a face the product may land in the neighbouring cell; that cell's one-voxel
    apron still holds both voxels the sample reads along the axis (cell ``I`` covers voxels
    ``I B - 1 ... (I+1) B + 1``), so an empty flag tested there stays exact.

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.

    Returns
    -------
    wp.vec3i
        The cell ``(I, J, K)``.
    """
    return wp.vec3i(wp.min(int(p[0] * mc.inv_size), mc.empty.shape[2] - 1),
                    wp.min(int(p[1] * mc.inv_size), mc.empty.shape[1] - 1),
                    wp.min(int(p[2] * mc.inv_size), mc.empty.shape[0] - 1))


@wp.func
def point_cell_flag(mc: MacroCellParams, p: wp.vec3) -> wp.uint8:
    """The empty flag of the macro cell holding ``p`` (``cell_containing``; nonzero: empty).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    p : wp.vec3
        Continuous voxel index.
    """
    return mc.empty_flat[cell_index(mc, cell_containing(mc, p))]


@wp.func
def inverse_direction(direction: wp.vec3) -> wp.vec3:
    """``1 / d`` per axis for the slab tests of ``cell_face_t``, 0 on axes the ray runs parallel to.

    Parameters
    ----------
    direction : wp.vec3
        The ray direction ``d``; ``|d_a| < 1e-30`` counts as parallel to axis ``a``.
    """
    inv = wp.vec3(0.0, 0.0, 0.0)
    for a in range(3):
        if wp.abs(direction[a]) >= 1.0e-30:
            inv[a] = 1.0 / direction[a]
    return inv


@wp.func
def cell_face_t(mc: MacroCellParams, c: int, axis_max_index: float, origin: float, inv_direction: float,
                forward: int) -> float:
    """One axis of a slab test (Kay & Kajiya 1986) with the precomputed ``1 / d``: forward, the
    ``t`` at which the ray ``origin + t d`` (index space) leaves cell ``c`` (its upper face when
    ``d > 0``, the last cell's clamped to the grid; its lower face when ``d < 0``); backward, the
    ``t`` at which it enters it. An axis the ray runs parallel to bounds nothing (``+-1e30``).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    c : int
        The cell's coordinate along this axis.
    axis_max_index : float
        The last voxel index along this axis (``n - 1``).
    origin : float
        The ray origin's index along this axis.
    inv_direction : float
        ``1 / d`` along this axis, 0 when the ray runs parallel to it.
    forward : int
        Nonzero: the exit ``t``; 0: the entry ``t``.
    """
    if inv_direction == 0.0:
        if forward != 0:
            return INFINITE_DISTANCE
        return -INFINITE_DISTANCE
    face = float(c) * float(mc.size)
    if (inv_direction > 0.0) == (forward != 0):
        face = min_finite(float(c + 1) * float(mc.size), axis_max_index)
    return (face - origin) * inv_direction


@wp.func
def cell_walk_exits(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, origin: wp.vec3,
                    inv_direction: wp.vec3) -> wp.vec3:
    """Per axis the ``t`` of the face through which the ray leaves cell ``c`` (``cell_face_t``).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    vol : VolumeParams
        The volume (for ``vol.max_index``, the last voxel index per axis).
    c : wp.vec3i
        The cell ``(I, J, K)``.
    origin : wp.vec3
        The ray's origin in voxel-index space.
    inv_direction : wp.vec3
        ``inverse_direction`` of its index-space direction.
    """
    return wp.vec3(cell_face_t(mc, c[0], vol.max_index[0], origin[0], inv_direction[0], 1),
                   cell_face_t(mc, c[1], vol.max_index[1], origin[1], inv_direction[1], 1),
                   cell_face_t(mc, c[2], vol.max_index[2], origin[2], inv_direction[2], 1))


@wp.func
def cell_walk_direction(inv_direction: wp.vec3) -> wp.vec3i:
    """Per axis the cell step of a forward walk: +1, -1, or 0 where the ray runs parallel.

    Parameters
    ----------
    inv_direction : wp.vec3
        ``inverse_direction`` of the ray's direction (0 on parallel axes).
    """
    step = wp.vec3i(0, 0, 0)
    for axis in range(3):
        if inv_direction[axis] > 0.0:
            step[axis] = 1
        elif inv_direction[axis] < 0.0:
            step[axis] = -1
    return step


@wp.func
def cell_walk_step(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, exits: wp.vec3, step: wp.vec3i,
                   origin: wp.vec3, inv_direction: wp.vec3):
    """Cross the nearest face of cell ``c``: ``(next cell, its exits, its exit t, empty?)``.

    The axis is chosen with selects, not branches (it is unpredictable). Past the grid (rounding at
    the ray's exit) the walk ends: exit ``1e30``, not empty, so the rest of the ray is sampled.

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    vol : VolumeParams
        The volume (for ``vol.max_index``, the last voxel index per axis).
    c : wp.vec3i
        The current cell.
    exits : wp.vec3
        Its per-axis exit ``t`` (``cell_walk_exits``).
    step : wp.vec3i
        ``cell_walk_direction`` of the ray.
    origin : wp.vec3
        The ray's origin in voxel-index space.
    inv_direction : wp.vec3
        ``inverse_direction`` of its index-space direction.

    Returns
    -------
    tuple
        The next cell (``wp.vec3i``), its per-axis exits (``wp.vec3``; the old ones past the grid),
        its exit ``t`` (float) and whether it is flagged empty (bool).
    """
    x_first = exits[0] <= exits[1] and exits[0] <= exits[2]
    y_first = (not x_first) and exits[1] <= exits[2]
    z_first = (not x_first) and (not y_first)
    n = c + wp.vec3i(wp.where(x_first, step[0], 0), wp.where(y_first, step[1], 0), wp.where(z_first, step[2], 0))
    # Only the crossed axis changes: its bounds check and its one new face (the other two exits
    # are those cell_walk_exits would compute again, bit for bit)
    ca = wp.where(x_first, n[0], wp.where(y_first, n[1], n[2]))
    cells = wp.where(x_first, mc.empty.shape[2], wp.where(y_first, mc.empty.shape[1], mc.empty.shape[0]))
    if ca < 0 or ca >= cells:
        return n, exits, INFINITE_DISTANCE, False
    t = cell_face_t(mc, ca, wp.where(x_first, vol.max_index[0], wp.where(y_first, vol.max_index[1], vol.max_index[2])),
                    wp.where(x_first, origin[0], wp.where(y_first, origin[1], origin[2])),
                    wp.where(x_first, inv_direction[0], wp.where(y_first, inv_direction[1], inv_direction[2])), 1)
    e = wp.vec3(wp.where(x_first, t, exits[0]), wp.where(y_first, t, exits[1]), wp.where(z_first, t, exits[2]))
    return n, e, min_finite(e[0], min_finite(e[1], e[2])), mc.empty_flat[cell_index(mc, n)] != wp.uint8(0)


@wp.func
def empty_run_exit(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, step: wp.vec3i, origin: wp.vec3,
                   inv_direction: wp.vec3, t_last: float) -> float:
    """The exit ``t`` of the run of empty cells that begins at the looked-up empty cell ``c``.

    Crosses the run face by face (:func:`cell_walk_step`) up to the first cell that is not empty, or
    until the exit passes ``t_last`` (the ray's last segment midpoint: a run past it skips nothing
    more). A kernel that looks its cells up then skips to the first segment whose midpoint may lie
    past the returned ``t``; the shaded kernels share this (the composite kernel's crossing also
    jumps across empty cubes of the distance map).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol : VolumeParams
        The volume (for ``vol.max_index``).
    c : wp.vec3i
        The empty cell holding the segment's midpoint (``cell_containing``).
    step : wp.vec3i
        ``cell_walk_direction`` of the ray.
    origin : wp.vec3
        The ray's origin in voxel-index space.
    inv_direction : wp.vec3
        ``inverse_direction`` of its index-space direction.
    t_last : float
        Where the crossing may stop.

    Returns
    -------
    float
        The exit ``t`` of the run's last empty cell crossed.
    """
    run_c = c
    run_exits = cell_walk_exits(mc, vol, c, origin, inv_direction)
    t_skip = min_finite(run_exits[0], min_finite(run_exits[1], run_exits[2]))
    while t_skip < t_last:
        next_c, next_exits, next_t, next_empty = cell_walk_step(mc, vol, run_c, run_exits, step, origin,
                                                                inv_direction)
        if not next_empty:
            break
        run_c = next_c
        run_exits = next_exits
        t_skip = next_t
    return t_skip
