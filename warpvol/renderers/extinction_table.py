"""The classification table of shear-warp's pre-classified stack (``tf_table_tolerance``).

Pre-classification writes per voxel ``v(s) = (kappa c, kappa)(s)``, ``kappa = -ln(1 - a(s)) / u``
(``u`` the TF's ``unit_distance``). The exact kernel finds the TF segment, interpolates and takes a
logarithm (about 20-25 ns a voxel at 512^3). ``kappa`` is not piecewise linear in ``s``, so no table
reproduces it exactly; but on a TF piece (``a``, ``c`` linear in ``s``) every channel is smooth, and
the linear interpolation of ``v`` between uniform nodes ``s_i = lo + i h`` has a closed-form bound.
With ``w = u v`` (dimensionless: the optical depth of one unit distance, and its colour-weighted
channels), ``a' `` and ``c'`` the piece's slopes and ``A`` the cell's largest opacity:

    ``(u kappa)'' = a'^2 / (1 - a)^2 <= a'^2 / (1 - A)^2``  (``-ln(1 - a)`` convex, increasing in ``a``),
    ``(c u kappa)'' = 2 c' a' / (1 - a) + c a'^2 / (1 - a)^2``, so ``|.| <= 2 |c'| |a'| / (1 - A) + C a'^2 / (1 - A)^2``

(``C`` the cell's largest ``|c|``), and linear interpolation errs by at most ``h^2 / 8`` times that
on the cell (and, since ``|(x - x0)(x - x1)| / 2 <= h^2 / 8`` there, also within ``h / 64`` beyond it).
Cells are marked **exact** (classified by the exact kernel instead) where a TF breakpoint (a scalar
control point, in float64 or rounded to float32) lies within ``h / 64`` of the cell, where ``A + |a'|
h / 64 >= 1``, or where the bound exceeds the tolerance. The bound recorded per cell adds the float32
arithmetic: :data:`ROUNDING` times the cell's largest ``|w|`` (the node values' rounding and the
final sum of ``n_i + f (n_{i+1} - n_i)``, one unit each, doubled for the float64 evaluation of the
nodes) and ``3 * 2^-24 * size`` times the cell's largest ``|w_{i+1} - w_i|``: the index ``t = (s -
lo) inv_h`` errs by at most ``2 * 2^-24 t`` cells (``<= 1 / 64`` for the sizes used; ``f = t - i`` is
exact), which also covers the rounding of the difference and the product (two units of the rise).

``info["max_error"]`` (``img.info["tf_table"]``) is the largest bound over the table's cells: per
voxel ``|u (v~ - v)| <=`` it for every channel, against the float64 ``v``; a sample of path length
``l`` then has its opacity (and premultiplied colour per unit colour) within ``l / u`` times it of
the exact stack's, plus the exact kernel's own float32 error. Scalars at or beyond the TF's end
points take the constant end values (as the exact kernel's clamp), rounded once.
"""

from __future__ import annotations

import threading

import numpy as np

#: Table sizes tried in order (nodes); the first with at most :data:`MAX_EXACT_FRACTION` exact cells is used.
SIZES = (1024, 4096, 16384, 65536)
MAX_EXACT_FRACTION = 0.05
#: float32 rounding of a node value and of the interpolation, relative to the cell's largest ``|w|``.
ROUNDING = 4.0 * 2.0 ** -24
#: Breakpoints within ``h / MARGIN`` of a cell make it exact (the float32 index error is far below).
MARGIN = 64.0


def _values(tf, s):
    """``w = (c u kappa, u kappa)`` at scalars ``s`` (float64, ``(n, 4)``) and the opacity ``a``."""
    rgba = tf(s)
    a = rgba[:, 3]
    with np.errstate(divide="ignore"):
        tau = np.where(a < 1.0, -np.log1p(-np.minimum(a, 1.0)), np.inf)
    return np.concatenate([rgba[:, :3] * tau[:, None], tau[:, None]], axis=1), rgba


def _table(tf, tolerance, size):
    """The cells, their exact flags and bounds for one ``size`` (see the module docstring)."""
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    lo32, hi32 = np.float32(xs[0]), np.float32(xs[-1])
    inv_h = np.float32((size - 1) / (float(hi32) - float(lo32)))
    while float(lo32) + (size - 1) / float(inv_h) < float(hi32):
        inv_h = np.nextafter(inv_h, np.float32(0))  # the last node must reach hi
    h = 1.0 / float(inv_h)  # the kernel computes (s - lo) * inv_h: nodes at lo + i / inv_h
    nodes = float(lo32) + h * np.arange(size)
    w, rgba = _values(tf, nodes)
    a0, a1 = rgba[:-1, 3], rgba[1:, 3]
    m = h / MARGIN
    da = np.abs(a1 - a0) / h  # |a'| of the cell's piece (valid where the cell holds no breakpoint)
    dc = np.abs(rgba[1:, :3] - rgba[:-1, :3]) / h
    top = np.maximum(a0, a1) + da * m  # the largest opacity on the cell and its margins
    cmax = np.maximum(np.abs(rgba[:-1, :3]), np.abs(rgba[1:, :3])) + dc * m
    exact = top >= 1.0
    breaks = np.unique(np.concatenate([xs, xs.astype(np.float32).astype(np.float64)]))
    first = np.floor((breaks - m - float(lo32)) / h).astype(np.int64)
    last = np.floor((breaks + m - float(lo32)) / h).astype(np.int64)
    for f, l_ in zip(first, last):
        exact[max(f, 0):min(l_, size - 2) + 1] = True
    one = np.where(exact, 0.5, 1.0 - top)  # 1 - A (a dummy where exact)
    curve_k = da * da / (one * one)
    curve_c = 2.0 * dc * da[:, None] / one[:, None] + cmax * curve_k[:, None]
    interp = h * h / 8.0 * np.maximum(curve_k, curve_c.max(axis=1))
    finite = np.isfinite(w[:, 3])  # a >= 1: kappa is the opaque constant, not a smooth value
    finite = finite[:-1] & finite[1:]
    wf = np.where(np.isfinite(w), w, 0.0)
    mag = np.maximum(np.abs(wf[:-1]), np.abs(wf[1:])).max(axis=1)
    rise = np.abs(wf[1:] - wf[:-1]).max(axis=1)
    bound = interp + ROUNDING * mag + 3.0 * 2.0 ** -24 * size * rise
    exact |= ~finite | (bound > tolerance)
    return nodes, w, exact, np.where(exact, 0.0, bound), inv_h, h


def _build(tf, tolerance):
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    if not np.float32(xs[-1]) > np.float32(xs[0]):
        return None, {"size": 0, "reason": "constant transfer function", "tolerance": tolerance}
    best = None
    for size in SIZES:
        nodes, w, exact, bound, inv_h, h = _table(tf, tolerance, size)
        frac = float(exact.mean())
        if best is None or frac < best[0]:
            best = (frac, size, w, exact, bound, inv_h)
        if frac <= MAX_EXACT_FRACTION:
            break
    frac, size, w, exact, bound, inv_h = best
    inv_u = 1.0 / float(tf.unit_distance)
    cells = np.empty((size - 1, 2, 4), np.float32)
    with np.errstate(invalid="ignore"):
        cells[:, 0] = np.where(np.isfinite(w[:-1]), w[:-1] * inv_u, 0.0)
        cells[:, 1] = np.where(np.isfinite(w[1:]), w[1:] * inv_u, 0.0)
    cells[exact, 0, 3] = -1.0  # the kernel classifies these cells exactly
    ends, _ = _values(tf, np.array([xs[0] - 1.0, xs[-1] + 1.0]))  # the constant values beyond the ends
    ends = np.where(np.isfinite(ends), ends * inv_u, 0.0).astype(np.float32)
    info = {"size": int(size), "max_error": float(bound.max(initial=0.0)), "exact_cells": int(exact.sum()),
            "exact_fraction": frac, "tolerance": tolerance, "h": 1.0 / float(inv_h)}
    table = {"cells": np.ascontiguousarray(cells.reshape(-1, 4)), "ends": ends, "lo": float(np.float32(xs[0])),
             "hi": float(np.float32(xs[-1])), "inv_h": float(inv_h), "size": int(size),
             "finite_ends": bool(np.isfinite(ends).all())}
    return table, info


def build(tf, tolerance):
    """The classification table of ``tf`` for ``tolerance`` (cached per TF key and tolerance).

    Parameters
    ----------
    tf : TransferFunction
        A scalar transfer function (no gradient terms).
    tolerance : float
        The largest per-voxel error allowed (``u |v~ - v|``, see the module docstring).

    Returns
    -------
    table : dict or None
        ``cells`` float32 ``((size - 1) * 2, 4)``: per cell its lower and upper node value ``v``
        (the lower one's ``kappa`` -1 for an exact cell); ``ends`` float32 ``(2, 4)``, ``v`` below
        and above the TF's range; ``lo``, ``hi`` (float32 end points), ``inv_h``, ``size``. None for
        a constant TF (the exact kernel's clamp is cheap there).
    info : dict
        For ``img.info["tf_table"]``: ``size``, ``max_error`` (the largest cell bound), ``exact_cells``,
        ``exact_fraction``, ``tolerance``, ``h``.
    """
    key = (tf.key, float(tolerance))
    with _lock:
        hit = _cache.get(key)
    if hit is None:
        hit = _build(tf, float(tolerance))
        with _lock:
            _cache[key] = hit
            for old in list(_cache)[:-16]:  # a few TFs
                del _cache[old]
    return hit[0], dict(hit[1])


def closed_form(tf, s):
    """``v(s) = (kappa c, kappa)`` in float64 (``a >= 1``: the exact kernel's opaque extinction).

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    s : numpy.ndarray
        Scalars.
    """
    from ..scene.transfer import extinction_from_opacity

    rgba = tf(np.asarray(s, dtype=np.float64).ravel())
    kappa = extinction_from_opacity(rgba[:, 3], tf.unit_distance)
    return np.concatenate([rgba[:, :3] * kappa[:, None], kappa[:, None]], axis=1)


_cache = {}
_device_tables = {}
_lock = threading.Lock()


def params(wp, tf, tolerance, device):
    """The ``shearwarp_setup_kernel.ExtinctionTable`` kernel argument of ``tf`` and its
    ``img.info["tf_table"]`` (``use = 0`` and ``size`` 0 without a table: ``tolerance`` None, a TF
    with gradient terms or a constant TF); the device arrays are cached for a few TFs.

    ``cells`` holds per cell ``i <= last`` the node ``v_i`` and the float32 ``v_{i+1} - v_i`` (0 for
    an exact cell: never read there, and it keeps the marker's ``kappa`` -1 under interpolation),
    then three guard cells, ``(ends[0], 0)``, ``(ends[1], 0)`` and ``(0, 0)``: cells ``last + 1 ..
    last + 3``, which ``shearwarp_setup_lanes.classify_four``'s lanes read at ``f = -0`` for the
    voxels at or beyond the ends and those outside the zero bounds.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    tf : TransferFunction
        The transfer function.
    tolerance : float or None
        ``tf_table_tolerance``.
    device : str
        The Warp device.
    """
    from .shearwarp_setup_kernel import ExtinctionTable

    tab = ExtinctionTable()
    table, info = None, {"size": 0, "reason": "off"}
    if tolerance is not None:
        if getattr(tf, "needs_gradient", False):
            info = {"size": 0, "reason": "gradient terms: classified exactly"}
        else:
            table, info = build(tf, tolerance)
    key = ("extinction", tf.key, tolerance, device)
    with _lock:
        arrays = _device_tables.get(key)
        if arrays is None:
            cells = table["cells"].reshape(-1, 2, 4).copy() if table else np.zeros((1, 2, 4), np.float32)
            cells[:, 1] -= cells[:, 0]  # (v_i, v_{i+1} - v_i) in float32: table_extinction's operands
            cells[cells[:, 0, 3] < 0, 1] = 0.0  # an exact cell's (never read): kappa -1 + f 0 stays -1
            ends = table["ends"] if table else np.zeros((2, 4), np.float32)
            # guard cells after the last, (ends[0], 0), (ends[1], 0), (0, 0): classify_four's lanes
            guard = np.zeros((3, 2, 4), np.float32)
            guard[:2, 0] = ends
            cells = np.concatenate([cells, guard]).reshape(-1, 4)
            arrays = (wp.array(cells, dtype=wp.vec4, device=device), wp.array(ends, dtype=wp.vec4, device=device))
            _device_tables[key] = arrays
            for old in list(_device_tables)[:-8]:  # a few TFs
                del _device_tables[old]
    tab.use = int(table is not None)
    tab.cells, tab.ends = arrays
    tab.lo, tab.hi, tab.inv_h = (table["lo"], table["hi"], table["inv_h"]) if table else (0.0, 0.0, 0.0)
    tab.last = table["size"] - 2 if table else 0
    return tab, info


def zero_bounds(ends, closed):
    """float32 scalars ``(zero_lo, zero_hi)``: a float32 ``x <= zero_lo`` lies below, ``x >= zero_hi``
    above every interval of the set where the TF opacity is positive, so it classifies to exactly 0
    (``classify_scalar_voxel`` returns 0 there: outside the set the exact path's ``tf_positive_on``
    is 0, and a table cell holding no breakpoint below or above the set has zero nodes).

    Parameters
    ----------
    ends : numpy.ndarray
        float64 ``(m, 2)`` interval ends, sorted (``shearwarp.tf_positive_intervals``).
    closed : numpy.ndarray
        int32 ``(m,)``: bit 0 for a closed left end, bit 1 for a closed right end.

    Returns
    -------
    tuple of float
        ``(+inf, +inf)`` for an empty set (every voxel 0); ``-inf`` / ``+inf`` for unbounded ends.
    """
    if len(closed) == 0:
        return np.inf, np.inf
    left, right = float(ends[0, 0]), float(ends[-1, 1])
    lo = np.float32(left)  # the largest float32 <= left (< left when left belongs to the set)
    if float(lo) > left or (float(lo) == left and closed[0] & 1):
        lo = np.nextafter(lo, np.float32(-np.inf))
    hi = np.float32(right)  # the smallest float32 >= right (> right when right belongs to the set)
    if float(hi) < right or (float(hi) == right and closed[-1] & 2):
        hi = np.nextafter(hi, np.float32(np.inf))
    return float(lo), float(hi)
