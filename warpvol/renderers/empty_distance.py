"""Distance map of the empty macro cells: empty space crossed a cube of cells at a time.

For each macro cell flagged empty (``scene_params.macrocell_params``), :func:`chebyshev_distance`
holds ``d``, the Chebyshev distance in cells to the nearest cell that is not empty (0 for those),

.. math:: d(c) = \\min_{e \\text{ not empty}} \\max_a |c_a - e_a|,

so every cell within ``d - 1`` of ``c`` on every axis is empty (cells outside the grid count as empty:
a ray leaves the grid there). This is the chessboard distance transform of the flags
(as ``scipy.ndimage.distance_transform_cdt`` with the chessboard metric gives it), the "proximity clouds" of Cohen & Sheffer 1994 and
Sramek & Kaufman 2000 on the macro-cell grid. ``raycast_composite_kernel`` uses it where a ray
crosses a run of empty cells: from a cell with ``d - 1 >= JUMP_RADIUS`` it jumps to the last cell of
that cube the walk would visit (``macrocells.cell_cube_last``, the walk's own face times and
tie order), instead of crossing up to ``3 (d - 1)`` faces one at a time. The walk's state after the
jump is the one the face-by-face walk reaches, so the skipped segments, the image and
``info["samples"]`` are unchanged.

One byte per cell (32 KiB for 256^3 at the default 8-voxel cells), built once per flags array
(per volume, TF, skip rule and step table, as the flags are cached) and kept while the flags are.

Measured: 256^3 -> 512^2, single thread, jumps against none (``JUMP_RADIUS`` 1000) in one process, 5
alternating rounds, load about 10. zero_min (half the cube empty, cubes up to 16 cells wide) had a
median per-round ratio of 0.92 at ``JUMP_RADIUS`` 2 (0.96 at 1, 0.94 at 3). The bench scene at step
4 (37 % of the cells empty, cubes of radius at most 5) showed no gain (1.02-1.08, within the spread).
"""

import threading
import weakref

import numpy as np

from .unread_arrays import unread_array

#: Jump across the empty cube around a cell from this half-width (cells) on; below it the walk
#: crosses the faces one by one (a jump costs about as much as three face crossings).
JUMP_RADIUS = 2
#: Distances are stored in one byte (larger ones are clamped: a shorter jump, the same result).
DISTANCE_MAX = 255

_CACHE = weakref.WeakKeyDictionary()
_lock = threading.Lock()


def chebyshev_distance(empty):
    """Per cell the Chebyshev distance (in cells) to the nearest cell that is not empty; 0 there.

    Parameters
    ----------
    empty : array_like of bool, shape (K, J, I)
        The empty flags.

    Returns
    -------
    numpy.ndarray of uint8, shape (K, J, I)
        The distance, clamped to :data:`DISTANCE_MAX` (which is also given where no cell is non-empty).
    """
    empty = np.asarray(empty, dtype=bool)
    if not empty.any():
        return np.zeros(empty.shape, dtype=np.uint8)
    if empty.all():
        return np.full(empty.shape, DISTANCE_MAX, dtype=np.uint8)
    # Grow the non-empty set by one cell on every axis at a time (a 3^3 cube's dilation, separable
    # into three 1-D ones): a cell first reached in round k is at Chebyshev distance k, the number of
    # rounds after which it was not yet reached (round 0: the non-empty cells). numpy only, so an
    # unshaded render imports no scipy (ndimage.distance_transform_cdt gives the same map). The
    # rounds run in place on four buffers: no copies and no masked stores.
    d = np.zeros(empty.shape, dtype=np.uint8)
    reached, along, across = ~empty, np.empty_like(empty), np.empty_like(empty)
    unreached = empty.copy()
    for _ in range(1, DISTANCE_MAX):
        np.add(d, unreached.view(np.uint8), out=d)  # + 1 where not reached after the round before
        _dilate(reached, along, 0)
        _dilate(along, across, 1)
        _dilate(across, reached, 2)
        np.logical_not(reached, out=unreached)
        if not unreached.any():
            return d
    d[unreached] = DISTANCE_MAX
    return d


def _dilate(src, dst, axis):
    """``dst = src`` or'ed with ``src`` shifted by one cell either way along ``axis`` (``dst`` is not ``src``)."""
    def cut(start, stop):
        return (slice(None),) * axis + (slice(start, stop),)

    if src.shape[axis] < 2:
        dst[...] = src
        return
    np.logical_or(src[cut(1, None)], src[cut(None, -1)], out=dst[cut(1, None)])  # the cell before
    dst[cut(0, 1)] = src[cut(0, 1)]
    np.logical_or(dst[cut(None, -1)], src[cut(1, None)], out=dst[cut(None, -1)])  # the cell after


def distance_array(wp, mc, device):
    """The distance map of ``mc``'s flags as a flat Warp ``uint8`` array (``macrocells.cell_index``
    order), cached per flags array.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    mc : MacroCellParams
        The macro-cell grid (``scene_params.macrocell_params``).
    device : str
        The Warp device.
    """
    flags = mc.empty
    with _lock:
        out = _CACHE.get(flags)
    if out is None:
        d = chebyshev_distance(flags.numpy() != 0)
        out = wp.array(d.reshape(-1), dtype=wp.uint8, device=device)
        with _lock:
            _CACHE[flags] = out
    return out


def is_cached(mc):
    """Whether :func:`distance_array` of ``mc``'s flags is built already.

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    """
    with _lock:
        return mc.empty in _CACHE


def no_distance(wp, device):
    """A one-cell map of distance 0 (no jumps) for renders without empty flags (cached per device).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    device : str
        The Warp device.
    """
    return unread_array(wp, wp.uint8, device)
