"""Min / max macro-cell grid for empty-space skipping (Levoy 1990, "Efficient ray tracing of
volume data"; the min-max octree leaf level).

Cell ``(I, J, K)`` covers continuous voxel indices ``[I B, (I+1) B]`` along each axis; its min / max
are taken over voxels ``I B - 1 ... (I+1) B + 1`` (one voxel of apron on each side), so every
trilinear or nearest sample within one voxel of the cell reads only voxels the cell has seen: a
sample assigned to the cell by a ray walk (``cell_walk_*``), whose rounding is far below a voxel,
is covered exactly. Invalid voxels are left out; an all-invalid cell is ``(1e38, -1e38)`` and always
empty.

The walk visits the cells a ray crosses in order (Amanatides & Woo, "A fast voxel traversal
algorithm for ray tracing", Eurographics 1987): per axis the ``t`` of the next face, and crossing a
cell costs a comparison, an increment and one face time. ``MacroCellParams``, the walk's
functions and the cell lookup ``cell_containing`` live in ``kernels.cell_walk`` (exported here too);
this module keeps the grid's reduction kernel and the bounds used by the other kernels.
"""

import warp as wp

from .constants import INFINITE_DISTANCE
from .finite_math import max_finite, min_finite
from .volume_index import VolumeParams
# re-exported: their home before session 14 (cell_containing before session 17)
from .cell_walk import (MacroCellParams, cell_containing, cell_coordinate, cell_face_t, cell_index,  # noqa: F401
                        cell_of, cell_walk_direction, cell_walk_exits, cell_walk_step, inverse_direction)  # noqa: F401

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.kernel
def minmax_kernel(field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                  size: int, k_offset: int, out: wp.array3d(dtype=wp.vec2)):
    """One thread per macro cell: min and max over its voxels and apron.

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The scalar field, ``(nz, ny, nx)``.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity, same shape (read only when ``has_invalid``).
    has_invalid : int
        Nonzero when the field has invalid voxels; they are left out.
    size : int
        The cell size ``B`` in voxels per axis.
    k_offset : int
        The first cell layer ``K`` of this launch (one thread per cell from there on).
    out : wp.array3d(dtype=wp.vec2)
        ``(min, max)`` per cell, indexed ``[K, J, I]``; ``(1e38, -1e38)`` for a cell with no valid voxel.
    """
    K, J, I = wp.tid()
    K = K + k_offset
    nz = field.shape[0]
    ny = field.shape[1]
    nx = field.shape[2]
    lo = float(1.0e38)
    hi = float(-1.0e38)
    for k in range(wp.max(K * size - 1, 0), wp.min((K + 1) * size + 2, nz)):
        for j in range(wp.max(J * size - 1, 0), wp.min((J + 1) * size + 2, ny)):
            for i in range(wp.max(I * size - 1, 0), wp.min((I + 1) * size + 2, nx)):
                ok = True
                if has_invalid != 0:
                    ok = valid[k, j, i] > 0.0
                if ok:
                    v = field[k, j, i]
                    lo = wp.min(lo, v)
                    hi = wp.max(hi, v)
    out[K, J, I] = wp.vec2(lo, hi)


@wp.func
def cell_bound(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, origin: wp.vec3, inv_direction: wp.vec3,
               forward: int) -> float:
    """Forward: the ``t`` at which the ray leaves cell ``c``, the nearest of its three exit faces;
    backward: the ``t`` at which it enters it, the farthest of its entry faces. No division.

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
    forward : int
        Nonzero: the exit ``t``; 0: the entry ``t``.
    """
    if forward != 0:
        e = cell_walk_exits(mc, vol, c, origin, inv_direction)
        return min_finite(e[0], min_finite(e[1], e[2]))
    t = float(-INFINITE_DISTANCE)
    for a in range(3):
        t = max_finite(t, cell_face_t(mc, c[a], vol.max_index[a], origin[a], inv_direction[a], 0))
    return t


@wp.func
def cell_inside(mc: MacroCellParams, c: wp.vec3i) -> bool:
    """Whether ``c`` is a cell of the grid (a walk past the last one has left the volume).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid (``warpvol.renderers.scene_params.macrocell_params``).
    c : wp.vec3i
        The cell ``(I, J, K)``, possibly outside the grid.
    """
    return (c[0] >= 0 and c[1] >= 0 and c[2] >= 0 and c[0] < mc.empty.shape[2] and c[1] < mc.empty.shape[1]
            and c[2] < mc.empty.shape[0])


@wp.func
def cell_walk_grid_exit(mc: MacroCellParams, vol: VolumeParams, origin: wp.vec3, inv_direction: wp.vec3,
                        step: wp.vec3i) -> float:
    """The earliest ``t`` at which a forward walk can step past the grid: per axis walked the exit
    face of its last cell (``cell_face_t``, the same bits as the walk's), the smallest of them.

    A walk whose midpoints all lie before it never leaves the grid (``cell_walk_step``'s "past the
    grid, not empty" is not reached).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol : VolumeParams
        The volume (``vol.max_index``).
    origin : wp.vec3
        The ray's origin in voxel-index space.
    inv_direction : wp.vec3
        ``inverse_direction`` of its index-space direction.
    step : wp.vec3i
        ``cell_walk_direction`` of the ray.
    """
    t = float(INFINITE_DISTANCE)
    if step[0] != 0:
        t = wp.min(t, cell_face_t(mc, wp.where(step[0] > 0, mc.empty.shape[2] - 1, 0), vol.max_index[0], origin[0],
                                  inv_direction[0], 1))
    if step[1] != 0:
        t = wp.min(t, cell_face_t(mc, wp.where(step[1] > 0, mc.empty.shape[1] - 1, 0), vol.max_index[1], origin[1],
                                  inv_direction[1], 1))
    if step[2] != 0:
        t = wp.min(t, cell_face_t(mc, wp.where(step[2] > 0, mc.empty.shape[0] - 1, 0), vol.max_index[2], origin[2],
                                  inv_direction[2], 1))
    return t


@wp.func
def cell_walk_until(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, exits: wp.vec3, t_exit: float,
                    step: wp.vec3i, origin: wp.vec3, inv_direction: wp.vec3, t: float):
    """Walk on from cell ``c`` (exit ``t_exit``) with ``cell_walk_step`` to the cell holding ``t``,
    stopping early in the first empty cell: ``(cell, its exits, its exit t, stopped in an empty cell?)``.

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol : VolumeParams
        The volume (for ``vol.max_index``).
    c : wp.vec3i
        The current cell (taken as not empty).
    exits : wp.vec3
        Its per-axis exit ``t``.
    t_exit : float
        Its exit ``t``.
    step : wp.vec3i
        ``cell_walk_direction`` of the ray.
    origin : wp.vec3
        The ray's origin in voxel-index space.
    inv_direction : wp.vec3
        ``inverse_direction`` of its index-space direction.
    t : float
        The ray parameter to walk to.

    Returns
    -------
    tuple
        The cell (``wp.vec3i``), its exits (``wp.vec3``), its exit ``t`` (float) and whether it is empty.
    """
    empty = bool(False)
    while t >= t_exit and not empty:
        c, exits, t_exit, empty = cell_walk_step(mc, vol, c, exits, step, origin, inv_direction)
    return c, exits, t_exit, empty


@wp.func
def cube_axis_cell(mc: MacroCellParams, vol_max_index: float, c: int, q: int, step: int, origin: float,
                   direction: float, inv_direction: float, t: float, crossed_ties: int) -> int:
    """Along one axis, the cell a forward walk from cell ``c`` is in when it crosses a face at ``t``
    of another axis: the first of ``c, c + step, ..., q`` whose exit (``cell_face_t``) is past ``t``
    (``>= t``; ``> t`` with ``crossed_ties``, an axis the walk crosses first on a tie). A guess from
    the ray point at ``t``, corrected by the exits themselves, so the cell is the walk's bit for bit.

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol_max_index : float
        The last voxel index along this axis.
    c, q : int
        The walk's cell along this axis and the last one it can reach (``step`` apart a whole number
        of times; the exit of ``q`` is not before ``t``).
    step : int
        The walk's step along this axis (+1 or -1; 0: parallel, ``c`` is returned).
    origin, direction, inv_direction : float
        The ray's origin, direction and ``inverse_direction`` along this axis, in voxel-index space.
    t : float
        The crossing.
    crossed_ties : int
        Nonzero: an exit equal to ``t`` counts as crossed.
    """
    if step == 0:
        return c
    lo = wp.min(c, q)
    hi = wp.max(c, q)
    x = wp.max(origin + t * direction, 0.0)
    g = wp.min(wp.max(int(float(int(x)) * mc.inv_size), lo), hi)  # a guess: the walk's cell is within one of it
    while g != q:
        e = cell_face_t(mc, g, vol_max_index, origin, inv_direction, 1)
        if e > t or (e == t and crossed_ties == 0):
            break
        g += step
    while g != c:
        e = cell_face_t(mc, g - step, vol_max_index, origin, inv_direction, 1)
        if e < t or (e == t and crossed_ties != 0):
            break
        g -= step
    return g


@wp.func
def cell_cube_last(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, radius: int, step: wp.vec3i,
                   origin: wp.vec3, direction: wp.vec3, inv_direction: wp.vec3):
    """Jump a forward walk across the cube of cells within ``radius`` of cell ``c`` (Chebyshev distance,
    clipped to the grid): ``(cell, its exits, its exit t)`` of the last cube cell the walk visits, the
    state ``cell_walk_step`` would reach there one face at a time (its next step leaves the cube).

    The cube's exit ``t`` is the nearest of its three far faces (``cell_face_t`` of the far cell per
    axis, the walk's own face times bit for bit); the axis that reaches it first (x before y before
    z on a tie, as ``cell_walk_step``) keeps its far cell, the other two take the cell the walk is in
    at that ``t`` (``cube_axis_cell``). A distance map (``renderers.empty_distance``) gives the largest
    ``radius`` whose cube is all empty (Cohen & Sheffer 1994, "Proximity clouds"; Sramek & Kaufman 2000).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    vol : VolumeParams
        The volume (its ``max_index``).
    c : wp.vec3i
        The walk's cell.
    radius : int
        The cube's half-width in cells (>= 0).
    step : wp.vec3i
        ``cell_walk_direction`` of the ray.
    origin, direction : wp.vec3
        The ray's origin and direction in voxel-index space.
    inv_direction : wp.vec3
        ``inverse_direction`` of ``direction``.
    """
    q = wp.vec3i(wp.min(wp.max(c[0] + step[0] * radius, 0), mc.empty.shape[2] - 1),
                 wp.min(wp.max(c[1] + step[1] * radius, 0), mc.empty.shape[1] - 1),
                 wp.min(wp.max(c[2] + step[2] * radius, 0), mc.empty.shape[0] - 1))
    f = cell_walk_exits(mc, vol, q, origin, inv_direction)
    x_first = f[0] <= f[1] and f[0] <= f[2]
    y_first = (not x_first) and f[1] <= f[2]
    t = min_finite(f[0], min_finite(f[1], f[2]))
    # Axes before the crossing one cross a face at t first (a tie), the ones after it do not
    cx = q[0]
    if not x_first:
        cx = cube_axis_cell(mc, vol.max_index[0], c[0], q[0], step[0], origin[0], direction[0], inv_direction[0],
                            t, 1)
    cy = q[1]
    if not y_first:
        cy = cube_axis_cell(mc, vol.max_index[1], c[1], q[1], step[1], origin[1], direction[1], inv_direction[1],
                            t, int(not x_first))
    cz = q[2]
    if x_first or y_first:
        cz = cube_axis_cell(mc, vol.max_index[2], c[2], q[2], step[2], origin[2], direction[2], inv_direction[2],
                            t, 0)
    n = wp.vec3i(cx, cy, cz)
    return n, cell_walk_exits(mc, vol, n, origin, inv_direction), t
