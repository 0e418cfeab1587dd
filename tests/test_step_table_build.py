"""Building the step table (``scene_params.step_table_params``): the same table and per-cell decisions as
the straightforward build it replaced, which evaluated every cell of every size (kept here as the reference)."""

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import scene_params as _scene


def _error_before(tf, step, lo, hi, size):
    """``step_table_error`` as it was before the cells could be computed alone (verbatim)."""
    delta = (hi - lo) / (size - 1)
    nodes = lo + delta * np.arange(size)
    values = _scene.step_table_values(tf, step, nodes)
    cells = np.stack([values[:-1], values[1:] - values[:-1]], axis=1).astype(np.float32)
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    probes = np.concatenate([(nodes[:-1, None] + delta * np.arange(1, 8) / 8.0).ravel(), xs[(xs > lo) & (xs < hi)]])
    x = (probes - lo) / delta
    i = np.minimum(x.astype(np.int64), size - 2)
    approx = cells[i, 0].astype(np.float64) + (x - i)[:, None] * cells[i, 1]
    err = np.max(np.abs(approx - _scene.step_table_values(tf, step, probes)), axis=1)
    cell_error = np.zeros(size - 1)
    np.maximum.at(cell_error, i, err)
    return cells, cell_error


def _table_before(tf, step, tolerance):
    """The table and info of the old build loop: every size evaluated in full."""
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    lo, hi = float(xs[0]), float(xs[-1])
    if len(xs) > 2 and hi > lo and (xs[0] == xs[1] or xs[-1] == xs[-2]):
        margin = (hi - lo) / (_scene.STEP_TABLE_SIZES[0] - 1)
        lo, hi = lo - margin, hi + margin
    chosen = None
    for size in _scene.STEP_TABLE_SIZES:
        cells, cell_error = _error_before(tf, step, lo, hi, size)
        exact = cell_error > tolerance
        if exact.mean() <= _scene.STEP_TABLE_MAX_EXACT_FRACTION and chosen is None:
            chosen = (size, cells, cell_error, exact)
        if not exact.any():
            chosen = (size, cells, cell_error, exact)
            break
    if chosen is None:
        return None, {"size": 0, "tolerance": float(tolerance), "exact_cells_at_largest_size": int(exact.sum()),
                      "reason": "no table size meets the tolerance; the TF is evaluated exactly"}
    size, cells, cell_error, exact = chosen
    cells = cells.copy()
    cells[exact, 0, 3] = -1.0
    return cells, {"size": size, "max_error": float(cell_error[~exact].max(initial=0.0)),
                   "exact_cells": int(exact.sum()), "tolerance": float(tolerance)}


SMOOTH = [(0.0, 0.9, 0.5, 0.2, 0.0), (1.0, 0.3, 0.6, 1.0, 0.25)]
JUMP = [(0.0, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.0), (0.5, 1, 0.5, 0.2, 0.6), (1.6, 1, 0.5, 0.2, 0.6)]
OPAQUE = [(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.9, 1, 0.6, 0.3, 1.0), (1.6, 1, 0.6, 0.3, 1.0)]
EDGE_JUMP = [(0.0, 1, 0, 0, 0.0), (0.0, 1, 0, 0, 0.5), (1.0, 1, 0, 0, 0.5)]
STAIRS = [(x, 1, 1, 1, (k % 2) * 0.5) for k in range(1500) for x in (k / 1500 * 1.6, (k + 1) / 1500 * 1.6)]
CASES = [("smooth", SMOOTH, 1.0, 0.5, 1e-5), ("jump", JUMP, 4.0, 0.5, 1e-5), ("opaque", OPAQUE, 4.0, 0.5, 1e-5),
         ("edge_jump", EDGE_JUMP, 1.0, 0.25, 1e-5), ("stairs", STAIRS, 1.0, 0.5, 1e-5),
         ("jump_loose", JUMP, 4.0, 0.5, 1e-3), ("opaque_tight", OPAQUE, 4.0, 0.5, 1e-7)]


def _ct_skin():
    # the `warpvol render` default: the ct_skin preset over the CT head's range (kinks, opacity near 1)
    return wv.TransferFunction.preset("ct_skin", range=(0.0, 3926.0), unit_distance=3.0)


@pytest.mark.parametrize("name, points, unit, step, tolerance", CASES + [("ct_skin", None, None, 0.75, 1e-5)],
                         ids=[c[0] for c in CASES] + ["ct_skin"])
def test_step_table_equals_the_full_build(name, points, unit, step, tolerance):
    tf = _ct_skin() if points is None else wv.TransferFunction(points, unit_distance=unit)
    want_cells, want_info = _table_before(tf, step, tolerance)
    st, info = _scene.step_table_params(_device.warp(), tf, step, tolerance, "cpu")
    assert info == want_info  # sizes, counts and the float64 max_error: equal, tolerance 0
    if want_cells is None:
        assert info["size"] == 0 and st.size == 0
    else:
        got = st.cells.numpy().reshape(-1, 2, 4)
        assert got.tobytes() == want_cells.tobytes()  # bit for bit, exact-cell marks included


@pytest.mark.parametrize("size", [1024, 16384])
def test_cells_alone_equal_the_full_table(size):
    # step_table_error(only=...) gives some cells' entries and errors bit for bit as the whole table
    tf = _ct_skin()
    cells, err = _error_before(tf, 0.75, 0.0, 3926.0, size)
    full_cells, full_err = _scene.step_table_error(tf, 0.75, 0.0, 3926.0, size)
    assert full_cells.tobytes() == cells.tobytes() and full_err.tobytes() == err.tobytes()
    only = np.unique(np.random.default_rng(3).integers(0, size - 1, 40))
    part_cells, part_err = _scene.step_table_error(tf, 0.75, 0.0, 3926.0, size, only=only)
    assert part_cells.tobytes() == cells[only].tobytes() and part_err.tobytes() == err[only].tobytes()
