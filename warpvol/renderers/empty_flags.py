"""Exact empty-cell tests for empty-space skipping (the flags of ``scene_params.macrocell_params``).

A macro cell may be skipped only when every sample it could hold adds exactly nothing. Three tests,
each exact (no margin beyond float32 rounding):

- :func:`tf_max_opacity_on`: the TF's largest opacity on the cell's scalar range (exact for the
  piecewise-linear curve), 0;
- :func:`table_zero_on`: every step-table cell a lookup in that range can read is 0 in all four
  channels (node and slope) or marked for exact classification, which replaces widening the range by
  the table spacing;
- :func:`tf_zero_at`: a cell whose range is one value ``v`` (a plateau) where ``tf_eval`` and
  ``step_table_lookup``, emulated in float32, are exactly 0: the TF's opacity may be 0 at that
  point only (a ramp that rises from 0 at the scalar minimum).

:func:`empty_cells` applies them to a min / max grid, elementwise per cell, on runs of cell layers
over threads, in chunks whose temporaries stay in the L2 cache, the TF's binary searches only where
the cheaper tests leave a cell (part of a first frame's set-up: at 512^3 about 0.009 s of CPU, 0.044 s
before session 17).
"""

import threading
from collections import OrderedDict

import numpy as np

from .. import _parallel
from ..kernels import tf_lookup

# table_zero_cells per step-table array: the tables are cached and never written after their build,
# and every render's empty-flag cache key needs the result (4 ms a frame at 64k nodes, recomputed)
_ZERO_CELLS: OrderedDict = OrderedDict()
_ZERO_CELLS_SIZE = 16
_lock = threading.Lock()

#: :func:`empty_cells` tests about this many cells at a time (whole cell layers), so that each
#: elementwise step's float64 temporaries stay in a core's L2 cache (the same flags for any chunking).
FLAG_CHUNK_CELLS = 32768


def tf_max_opacity_on(tf, lo, hi):
    """Max TF opacity over each scalar interval ``[lo, hi]`` (arrays), exact for the linear curve.

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    lo, hi : array_like
        The intervals' ends, broadcast together, ``lo <= hi``.

    Returns
    -------
    numpy.ndarray
        The largest opacity per unit distance ``a`` on each interval.
    """
    from .scene_params import tf_points  # scene_params imports this module

    xs, rgba = tf_points(tf)
    a = rgba[:, 3]
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    best = np.maximum(np.interp(lo, xs, a), np.interp(hi, xs, a))
    # Interior control points x_i in [lo, hi]: a range-max query on a sparse table (O(1) per cell)
    first = np.searchsorted(xs, lo, side="left")
    stop = np.searchsorted(xs, hi, side="right")
    count = stop - first
    levels = [a]
    while 2 ** len(levels) <= len(a):
        prev, w = levels[-1], 2 ** (len(levels) - 1)
        levels.append(np.maximum(prev[:-w], prev[w:]))
    has = count > 0
    k = np.zeros(count.shape, dtype=np.int64)
    k[has] = np.floor(np.log2(count[has])).astype(np.int64)
    inner = np.zeros(count.shape)
    for level in np.flatnonzero(np.bincount(k[has])):  # the levels present (np.unique imports numpy.ma)
        sel = has & (k == level)
        table = levels[level]
        inner[sel] = np.maximum(table[first[sel]], table[stop[sel] - 2 ** level])
    return np.maximum(best, inner)


def tf_zero_on(tf, lo, hi):
    """Whether the TF's opacity is 0 on each scalar interval ``[lo, hi]``: ``tf_max_opacity_on(tf, lo,
    hi) <= 0`` exactly, for the empty flags without the max itself (both ends' ``np.interp`` at most 0
    and no control point of positive opacity inside, counted by a prefix sum instead of the sparse
    range-max table; the ends' ``np.interp`` only where the count is 0: elementwise, the same result).

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    lo, hi : array_like
        The intervals' ends, broadcast together, ``lo <= hi``.

    Returns
    -------
    numpy.ndarray of bool
    """
    from .scene_params import tf_points  # scene_params imports this module

    xs, rgba = tf_points(tf)
    a = rgba[:, 3]
    lo, hi = np.broadcast_arrays(np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))
    positive = np.concatenate([[0], np.cumsum(a > 0.0)])
    zero = np.asarray(positive[np.searchsorted(xs, hi, side="right")] - positive[np.searchsorted(xs, lo, side="left")]
                      <= 0)
    # Both ends only where no positive point lies inside (each test is elementwise: the same result;
    # the binary searches of np.interp are most of the cost)
    inside = zero.copy()
    if inside.any():
        ends = np.interp(lo[inside], xs, a) <= 0.0
        ends &= np.interp(hi[inside], xs, a) <= 0.0
        zero[inside] = ends
    return zero if zero.ndim else zero[()]


def table_zero_cells(st):
    """Per step-table cell whether its lookup is exactly 0 in all four channels (node and slope 0)
    or marked for exact classification (the TF decides there).

    Parameters
    ----------
    st : StepTableParams
        The step table (``size >= 2``).

    Returns
    -------
    zero : numpy.ndarray of bool
        ``(size - 1,)``; kept per table array (the same arrays for the table's next render: do not
        write to them).
    cells : numpy.ndarray
        The table's ``(size - 1, 2, 4)`` float32 cells (node, slope); of a table over lengths the
        largest magnitudes over its length nodes (exact cells keep ``alpha = -1``).
    """
    key = (id(st.cells), int(st.has_exact))
    with _lock:
        hit = _ZERO_CELLS.get(key)
        if hit is not None and hit[0] is st.cells:  # the same array (the id of a dropped one may recur)
            _ZERO_CELLS.move_to_end(key)
            return hit[1]
    if st.lengths > 1:
        # A table over lengths (node rows, stretched_table.pack): per cell the largest magnitudes over
        # its length nodes stand for its node and slope, zero only where every lookup is 0
        rows = st.cells.numpy().reshape(int(st.size), int(st.lengths + st.has_exact), 4)
        nodes = np.abs(rows[:, :int(st.lengths)]).max(axis=1)
        cells = np.stack([nodes[:-1], np.abs(rows[1:, :int(st.lengths)] - rows[:-1, :int(st.lengths)]).max(axis=1)],
                         axis=1)
        if st.has_exact:
            cells[rows[:-1, -1, 3] < 0.0, 0, 3] = -1.0
    else:
        cells = st.cells.numpy().reshape(-1, 2, 4)
    zero = np.all(cells[:, 0] == 0.0, axis=1) & np.all(cells[:, 1] == 0.0, axis=1)
    if st.has_exact:
        zero |= cells[:, 0, 3] < 0.0
    cells = cells.view()
    zero.flags.writeable = cells.flags.writeable = False  # shared by later renders
    with _lock:
        _ZERO_CELLS[key] = (st.cells, (zero, cells))
        while len(_ZERO_CELLS) > _ZERO_CELLS_SIZE:
            _ZERO_CELLS.popitem(last=False)
    return zero, cells


def table_zero_on(st, zero, lo, hi):
    """Whether every table cell a lookup of a scalar in ``[lo, hi]`` may read is ``zero``.

    The kernel's index ``x = (s - st.lo) st.inv_delta`` is float32; the margin (1e-6 relative to
    every term, several times its rounding) keeps the range of cells on the safe side.

    Parameters
    ----------
    st : StepTableParams
        The step table.
    zero : numpy.ndarray of bool
        :func:`table_zero_cells` of it.
    lo, hi : numpy.ndarray
        The scalar ranges (float64, ``lo <= hi``).

    Returns
    -------
    numpy.ndarray of bool
    """
    n = len(zero)
    x_lo = (lo - st.lo) * st.inv_delta
    x_hi = (hi - st.lo) * st.inv_delta
    m = 1.0e-6 * (1.0 + np.maximum(np.abs(x_lo), np.abs(x_hi))
                  + (abs(st.lo) + np.maximum(np.abs(lo), np.abs(hi))) * st.inv_delta)
    i_lo = np.clip(np.floor(x_lo - m), 0, n - 1).astype(np.int64)
    i_hi = np.clip(np.floor(x_hi + m), 0, n - 1).astype(np.int64)
    bad = np.concatenate([[0], np.cumsum(~zero)])
    return bad[i_hi + 1] - bad[i_lo] == 0


def tf_zero_at(tfp, st, v, table_zero=None):
    """Whether a sample of exactly the float32 scalar ``v`` adds nothing to a post-classified
    emission-absorption or absorption ray: ``tf_eval`` and ``step_table_lookup`` emulated in
    float32 as the kernels compute them.

    The TF's opacity is exactly 0 at ``v`` when ``v`` lies on a control point of opacity 0
    (``v - s_i == 0``, so ``a_i + (v - s_i) slope_i = a_i``), on a segment with opacity and slope 0,
    or beyond an end of opacity 0; the table's lookup is exactly 0 when ``v`` falls on a zero node
    (fraction 0) or in a zero cell. Rounding cannot enter: every accepted case multiplies by 0.

    Parameters
    ----------
    tfp : TFParams
        The transfer function (:func:`tf_params`).
    st : StepTableParams
        The step table (``size == 0``: none).
    v : numpy.ndarray
        Float32 scalars.
    table_zero : tuple, optional
        ``table_zero_cells(st)`` if already computed.

    Returns
    -------
    numpy.ndarray of bool
    """
    f = np.float32
    v = np.asarray(v, dtype=np.float32)
    scalars, rgba, slopes = tfp.scalars.numpy(), tfp.rgba.numpy(), tfp.slopes.numpy()
    first = tfp.bucket_first.numpy()
    lo, hi, count = f(tfp.lo), f(tfp.hi), int(tfp.count)
    ok = np.zeros(v.shape, dtype=bool)
    below = v <= lo
    above = ~below & (v >= hi)
    ok[below] = rgba[0, 3] <= 0.0
    ok[above] = rgba[count - 1, 3] <= 0.0
    mid = ~below & ~above
    vm = v[mid]
    with np.errstate(over="ignore", invalid="ignore"):
        b = np.minimum(((vm - lo) * f(tfp.inv_bucket_width)).astype(np.int64), tfp.buckets - 1)
    i = first[np.clip(b, 0, tfp.buckets - 1)].astype(np.int64)
    for _ in range(count):
        more = (i < count - 2) & (vm >= scalars[np.minimum(i + 1, count - 1)])
        if not more.any():
            break
        i += more
    d = vm - scalars[i]
    a, sa = rgba[i, 3], slopes[i, 3]
    ok[mid] = ((d == 0.0) & (a <= 0.0)) | ((a == 0.0) & (sa == 0.0))
    if st.size > 0:
        zero, cells = table_zero if table_zero is not None else table_zero_cells(st)
        x = (v - f(st.lo)) * f(st.inv_delta)
        x = np.minimum(np.maximum(x, f(0.0)), f(st.size - 1))
        j = np.clip(x.astype(np.int64), 0, st.size - 2)
        node_zero = np.all(cells[j, 0] == 0.0, axis=-1)
        frac = x - j.astype(np.float32)
        ok &= zero[j] | ((frac == 0.0) & node_zero)
    return ok


def empty_cells(mm, tf, *, skip, level=None, widen=0.0, table=None, table_zero=None, tfp=None, threads=1):
    """The empty flags of ``scene_params.macrocell_params`` per cell of the min / max grid ``mm``.

    A cell without material (``min > max``) is empty; with ``skip`` (``SKIP_EMPTY_FLAGS``) also one
    whose range misses ``level``, or without a level one where the TF's opacity is 0 on its range
    widened by ``widen`` plus 1e-6 relative (:func:`tf_zero_on`), with a step table where
    besides every table cell it may read is zero (:func:`table_zero_on`), and with ``tfp`` a cell of
    one value where :func:`tf_zero_at` holds. Every test is elementwise per cell, so runs of cell
    layers on ``threads`` threads (numpy releases the GIL) give the same flags as one pass: a first
    512^3 frame's 64^3 cells (with a step table) took 0.11-0.14 s, about 0.06 s on two threads after
    session 10. Since session 17 each thread tests chunks of about :data:`FLAG_CHUNK_CELLS` cells (whole
    layers), so every step's float64 temporaries stay in the L2 cache, and the TF test (two binary
    searches for its positive points, two ``np.interp``) runs only on the cells the step table's test
    leaves, its ``np.interp`` only where no positive point lies inside: 0.044 -> 0.009 s of CPU on
    one thread for the bench scene (bit for bit the same flags, ``tests/test_empty_space.py``).

    Parameters
    ----------
    mm : numpy.ndarray
        The float32 ``cells + (2,)`` min / max grid.
    tf : TransferFunction
        The transfer function.
    skip : bool
        Flag cells by the TF (or ``level``), not only cells without material.
    level : float, optional
        The iso level (default ``None``: the TF).
    widen : float, optional
        Scalar margin added to each range without a table (default 0).
    table : StepTableParams, optional
        The step table whose cells are tested (default none).
    table_zero : tuple, optional
        ``table_zero_cells(table)``.
    tfp : TFParams, optional
        The TF's parameters: apply the single-value test (default ``None``: not).
    threads : int, optional
        Threads over runs of cell layers (default 1).

    Returns
    -------
    numpy.ndarray of bool
        ``cells``-shaped.
    """
    def flags_of(m):
        lo, hi = m[..., 0].astype(np.float64), m[..., 1].astype(np.float64)
        no_material = lo > hi
        if skip and level is not None:
            return no_material | (hi < level) | (lo > level)
        if not skip:
            return no_material
        if no_material.any():  # ranges of 0 there (lo, hi are this call's own copies)
            lo[no_material] = 0.0
            hi[no_material] = 0.0
        margin = 1.0e-6 * np.maximum(np.abs(lo), np.abs(hi))
        if table is None:
            margin = margin + float(widen)
        lo -= margin
        hi += margin
        if table is None:
            clear = tf_zero_on(tf, lo, hi)
        else:  # the TF's searches only for the cells the table test leaves (elementwise: the same flags)
            clear = table_zero_on(table, table_zero[0], lo, hi)
            rest = clear.copy()
            clear[rest] = tf_zero_on(tf, lo[rest], hi[rest])
        if tfp is not None:
            single = m[..., 0] == m[..., 1]
            single &= ~no_material
            if single.any():
                clear[single] |= tf_zero_at(tfp, table if table is not None else no_table(), m[..., 0][single],
                                            table_zero)
        return no_material | clear

    empty = np.empty(mm.shape[:-1], dtype=bool)
    step = max(1, FLAG_CHUNK_CELLS // max(1, mm[0, ..., 0].size))  # cell layers a chunk

    def fill(k0, k1):
        for c in range(k0, k1, step):  # chunks whose float64 temporaries stay in the L2 cache
            empty[c:min(c + step, k1)] = flags_of(mm[c:min(c + step, k1)])

    _parallel.run_ranges(fill, mm.shape[0], min(int(threads), mm[..., 0].size // 32768))
    return empty


def no_table():
    """A stand-in ``StepTableParams`` with ``size`` 0 (no table) for :func:`tf_zero_at`."""
    p = tf_lookup.StepTableParams()
    p.size = 0
    return p


