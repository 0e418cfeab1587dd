"""Turn the scene objects into the Warp structs every method reads, with caching.

Derived arrays are built once and reused: the float32 field and validity mask and macro-cell
min / max grids per volume and device; control-point tables per transfer function; pre-integration
tables per (TF, step, domain, size) (``preint_table``); the pre-classified volume per (volume, TF)
and the per-voxel ``|grad f|`` (``voxel_derived``).

All coordinates handed to kernels are *volume-local*: the volume origin is subtracted in float64
here, so float32 kernels keep their precision for volumes far from the world origin.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from .. import _device, _parallel
from ..kernels import cell_walk, constants, geometry, shading, tf_lookup, volume_index

# The kernel module of a per-volume set-up pass, imported where one runs (its decoration costs tens
# of ms; the default render does not need it: docs/conventions.md, "Start-up")
macrocells = _device.lazy_module(__package__.rpartition(".")[0] + ".kernels.macrocells")
from . import cell_grid, empty_flags
from .empty_flags import tf_max_opacity_on  # noqa: F401  (its old home)
from .preint_table import dummy_preint_params, preint_params  # noqa: F401 (re-exported)
from .voxel_derived import classified_volume, voxel_gradient  # noqa: F401 (re-exported: their old home)

_lock = threading.RLock()
_TF_CACHE: OrderedDict = OrderedDict()
_PREINT_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 16
_TF_BUCKETS = 1024


def _cache_get(cache, key, build):
    with _lock:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
        value = build()
        cache[key] = value
        while len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
        return value


def shared_params(vol, key, build):
    """``build()`` once per volume and ``key``, kept with the volume and shared by every later frame.

    For a scene struct that depends only on the (immutable) volume and the values in ``key``, and
    that its callers only read: a caller that changes a field (a brick's frame, a crop box, a
    multi-volume's shift) builds its own. Filling a Warp struct costs a few microseconds a field;
    session 20 measured 0.14 ms a frame for ``volume_params`` and 0.05 ms for ``shading_params``
    (``docs/conventions.md``, "Session 20 (frame20)").

    Parameters
    ----------
    vol : Volume
        The volume the struct belongs to (its ``_derived`` holds it).
    key : tuple
        Everything else the struct depends on (hashable values, never an array's identity).
    build : callable
        ``build() -> struct``.
    """
    key = ("shared_params",) + tuple(key)
    with _lock:
        value = vol._derived.get(key)
        if value is None:
            value = build()
            vol._derived[key] = value
        return value


def _vec3(wp, v):
    return wp.vec3(float(v[0]), float(v[1]), float(v[2]))


def _dummy3d(wp, dtype, device):
    return wp.zeros((1, 1, 1), dtype=dtype, device=device)


def _volume_arrays(wp, vol, device):
    """Field, validity mask and a classification dummy for ``vol`` on ``device`` (cached)."""
    key = ("warp", device)
    with _lock:
        if key not in vol._derived:
            # On the CPU the Warp array views the volume's read-only float32 samples (no copy)
            field = wp.array(vol.as_float32(), dtype=float, device=device, copy=(device != "cpu"))
            if vol.has_invalid:
                valid = wp.array(vol.finite_mask.astype(np.float32), dtype=float, device=device)
            else:
                valid = _dummy3d(wp, float, device)
            vol._derived[key] = {"field": field, "valid": valid,
                                 "field_flat": field.reshape((-1,)), "valid_flat": valid.reshape((-1,)),
                                 "classified_dummy": _dummy3d(wp, wp.vec4, device),
                                 "gradients_dummy": wp.zeros(1, dtype=wp.vec4, device=device)}
        return vol._derived[key]


def volume_params(wp, vol, device, classified=None, gradients=None):
    """``VolumeParams`` in volume-local coordinates (origin at 0).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    classified : warp.array, optional
        A pre-classified ``(nz, ny, nx)`` ``vec4`` volume (:func:`classified_volume`); default a
        1x1x1 dummy.
    gradients : warp.array, optional
        The per-voxel ``(f, D)`` of ``gradient="cached"`` (``gradient_cache.gradient_volume``); default a dummy.

    Returns
    -------
    VolumeParams
    """
    arrays = _volume_arrays(wp, vol, device)
    p = volume_index.VolumeParams()
    p.field = arrays["field"]
    p.valid = arrays["valid"]
    p.field_flat = arrays["field_flat"]
    p.valid_flat = arrays["valid_flat"]
    nz, ny, nx = arrays["field"].shape
    p.row_stride = int(nx)
    p.slice_stride = int(nx * ny)
    p.classified = classified if classified is not None else arrays["classified_dummy"]
    p.gradients = gradients if gradients is not None else arrays["gradients_dummy"]
    p.has_invalid = int(vol.has_invalid)
    extent = vol.bounds[1] - vol.bounds[0]
    p.origin = wp.vec3(0.0, 0.0, 0.0)
    p.spacing = _vec3(wp, vol.spacing)
    p.inv_spacing = _vec3(wp, 1.0 / vol.spacing)
    p.max_index = _vec3(wp, np.array(vol.dimensions, dtype=np.float64) - 1.0)
    p.box_lo = wp.vec3(0.0, 0.0, 0.0)
    p.box_hi = _vec3(wp, extent)
    return p


def tf_points(tf):
    """Control points as (scalars, rgba) float64, padded to at least two points.

    Parameters
    ----------
    tf : TransferFunction
        The transfer function. A single point is repeated at its scalar + 1.

    Returns
    -------
    scalars : numpy.ndarray
        ``(n,)`` control-point scalars, ``n >= 2``.
    rgba : numpy.ndarray
        ``(n, 4)`` colours and opacities per unit distance.
    """
    pts = np.asarray(tf.points, dtype=np.float64)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
        pts[1, 0] += 1.0
    return pts[:, 0], pts[:, 1:]


def tf_params(wp, tf, device):
    """``TFParams``: the exact control points plus a uniform bucket index into them (cached).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    tf : TransferFunction
        The transfer function.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.

    Returns
    -------
    TFParams
        Shared by every call with the same TF content and device (kept in the TF's cache entry
        beside its arrays): read only.
    """

    def build():
        xs, rgba = tf_points(tf)
        lo, hi = float(xs[0]), float(xs[-1])
        width = (hi - lo) / _TF_BUCKETS if hi > lo else 1.0
        starts = lo + width * np.arange(_TF_BUCKETS)
        first = np.clip(np.searchsorted(xs, starts, side="right") - 1, 0, len(xs) - 2).astype(np.int32)
        widths = np.diff(xs)
        slopes = np.zeros((len(xs), 4))
        wide = widths > 0
        slopes[:-1][wide] = np.diff(rgba, axis=0)[wide] / widths[wide, None]
        arrays = {"scalars": wp.array(xs.astype(np.float32), dtype=float, device=device),
                  "rgba": wp.array(rgba.astype(np.float32), dtype=wp.vec4, device=device),
                  "slopes": wp.array(slopes.astype(np.float32), dtype=wp.vec4, device=device),
                  "bucket_first": wp.array(first, dtype=int, device=device),
                  "count": len(xs), "lo": lo, "hi": hi, "inv_width": 1.0 / width}
        arrays.update(_gradient_terms(wp, tf, device))
        return arrays

    arrays = _cache_get(_TF_CACHE, (tf.key, device), build)  # the key holds unit_distance
    with _lock:
        p = arrays.get("params")
        if p is None:
            p = arrays["params"] = _tf_struct(arrays, tf)
    return p


def _tf_struct(arrays, tf):
    """The ``TFParams`` of one entry of ``_TF_CACHE`` (its arrays) and ``tf``'s unit distance."""
    p = tf_lookup.TFParams()
    p.scalars = arrays["scalars"]
    p.rgba = arrays["rgba"]
    p.slopes = arrays["slopes"]
    p.bucket_first = arrays["bucket_first"]
    p.count = arrays["count"]
    p.buckets = _TF_BUCKETS
    p.lo = arrays["lo"]
    p.hi = arrays["hi"]
    p.inv_bucket_width = arrays["inv_width"]
    p.inv_unit_distance = 1.0 / tf.unit_distance
    p.gradient_mode = arrays["gradient_mode"]
    p.go_g, p.go_factor, p.go_count = arrays["go_g"], arrays["go_factor"], arrays["go_count"]
    p.table2d = arrays["table2d"]
    p.t2_s_lo, p.t2_s_scale, p.t2_g_lo, p.t2_g_scale = arrays["t2"]
    return p


def _gradient_terms(wp, tf, device):
    """The ``TFParams`` arrays of a TF's gradient terms (1-element dummies where it has none)."""
    go = getattr(tf, "gradient_opacity", None)
    table = tf.table if getattr(tf, "gradient_range", None) is not None else None  # TF.table() is a method
    mode = tf_lookup.TF_GRADIENT_NONE
    g, factor, t2, t2_scales = np.zeros(1), np.ones(1), np.zeros((1, 1, 4)), (0.0, 1.0, 0.0, 1.0)
    if table is not None:  # TransferFunction2D
        mode = tf_lookup.TF_GRADIENT_TABLE
        t2 = table
        (s0, s1), (g0, g1) = tf.scalar_range, tf.gradient_range
        t2_scales = (s0, (table.shape[0] - 1) / (s1 - s0), g0, (table.shape[1] - 1) / (g1 - g0))
    elif go is not None:
        mode = tf_lookup.TF_GRADIENT_OPACITY
        g, factor = go[:, 0], go[:, 1]
    return {"gradient_mode": int(mode),
            "go_g": wp.array(g.astype(np.float32), dtype=float, device=device),
            "go_factor": wp.array(factor.astype(np.float32), dtype=float, device=device),
            "go_count": len(g),
            "table2d": wp.array(np.ascontiguousarray(t2, dtype=np.float32), dtype=wp.vec4, device=device),
            "t2": tuple(float(v) for v in t2_scales)}


#: Node counts tried for the step table, smallest first (32 B per cell: 32 KiB ... 2 MiB).
STEP_TABLE_SIZES = (1024, 4096, 16384, 65536)
_STEP_TABLE_CACHE: OrderedDict = OrderedDict()


def step_table_values(tf, step, scalars):
    """Exact float64 premultiplied ``(r alpha, g alpha, b alpha, alpha)`` of a segment of length
    ``step`` at ``scalars``: ``alpha = 1 - exp(-kappa(s) step)`` (docs/conventions.md opacity correction).

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    step : float
        The segment length in world units.
    scalars : numpy.ndarray
        The scalars, any shape.

    Returns
    -------
    numpy.ndarray
        ``scalars.shape + (4,)``.
    """
    from ..scene.transfer import extinction_from_opacity

    rgba = tf(scalars)
    alpha = -np.expm1(-extinction_from_opacity(rgba[..., 3], tf.unit_distance) * step)
    return np.concatenate([rgba[..., :3] * alpha[..., None], alpha[..., None]], axis=-1)


def step_table_error(tf, step, lo, hi, size, lengths=1, stretch=1.0, only=None):
    """The ``size``-node table on ``[lo, hi]`` as float32 cells (``(size - 1, 2, 4)``: node value
    and step to the next node, as ``StepTableParams`` stores them) and, per cell, the largest
    deviation of its interpolation from the exact segment classification over all four channels:
    checked at 7 interior points of every cell and at every TF control point (where the kinks of
    the piecewise-linear TF put the interpolation error's maxima).

    With ``lengths >= 2`` the table also spans segment lengths ``step r``, ``r`` in ``[1, stretch]``
    at ``lengths`` uniform nodes, linear in ``r`` between them (node values ``(size, lengths, 4)``);
    the error is the one measured at those scalar probes at every length node plus a bound on the
    interpolation in ``r`` (``stretched_table.stretched_table_error``).

    Every number is elementwise, so a cell's entries and error do not depend on which other cells
    are computed with it: ``only`` gives those of some cells alone, bit for bit the full table's
    (one length only).

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    step : float
        The segment length in world units.
    lo, hi : float
        The scalar range of the table, ``lo < hi``.
    size : int
        The number of nodes (>= 2).
    lengths : int, optional
        Length nodes (default 1: the one length ``step``).
    stretch : float, optional
        The longest segment over ``step`` (``lengths >= 2``; default 1).
    only : numpy.ndarray, optional
        Sorted, distinct cell indices in ``[0, size - 2]``: just these cells (default all; with
        ``lengths == 1`` only).

    Returns
    -------
    cells : numpy.ndarray
        float32 ``(size - 1, 2, 4)`` (with ``only``: ``(len(only), 2, 4)``), or the node values
        ``(size, lengths, 4)``.
    cell_error : numpy.ndarray
        float64 ``(size - 1,)`` (with ``only``: ``(len(only),)``).
    """
    if lengths > 1:
        from .stretched_table import stretched_table_error

        if only is not None:
            raise ValueError("step_table_error: only= needs lengths == 1")
        return stretched_table_error(tf, step, lo, hi, size, lengths, stretch)
    delta = (hi - lo) / (size - 1)
    idx = np.arange(size - 1) if only is None else np.asarray(only, dtype=np.int64)
    ends = step_table_values(tf, step, lo + delta * np.concatenate([idx, idx + 1]))
    v0, v1 = ends[: len(idx)], ends[len(idx):]
    cells = np.stack([v0, v1 - v0], axis=1).astype(np.float32)
    lower, slope = cells[:, 0].astype(np.float64), cells[:, 1].astype(np.float64)
    # 7 interior probes per cell, row by row; then the control points inside the range
    interior = ((lo + delta * idx)[:, None] + delta * np.arange(1, 8) / 8.0).ravel()
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    probes = np.concatenate([interior, xs[(xs > lo) & (xs < hi)]])
    x = (probes - lo) / delta
    i = np.minimum(x.astype(np.int64), size - 2)
    if only is not None and not np.array_equal(i[: interior.size], np.repeat(idx, 7)):
        # A probe rounded into a neighbouring cell (scalars far from 0 against the range): all cells
        cells, cell_error = step_table_error(tf, step, lo, hi, size)
        return cells[idx], cell_error[idx]
    row = np.minimum(np.searchsorted(idx, i), len(idx) - 1)  # the probe's cell among ``idx``
    kept = idx[row] == i
    row, x, i, probes = row[kept], x[kept], i[kept], probes[kept]
    d = np.abs(lower[row] + (x - i)[:, None] * slope[row] - step_table_values(tf, step, probes))
    cell_error = np.zeros(len(idx))
    np.maximum.at(cell_error, row, np.maximum(np.maximum(d[:, 0], d[:, 1]), np.maximum(d[:, 2], d[:, 3])))
    return cells, cell_error


def _unfit_somewhere(tf, step, lo, hi, size, tolerance, suspects):
    """Whether a cell of the ``size``-node table is over ``tolerance``, tried on the cells that hold
    the scalars ``suspects`` (the control points, the last size's unfit cells) before all of them;
    ``(found, unfit)``: the unfit cells' ``(start, end)`` scalars among those tried."""
    delta = (hi - lo) / (size - 1)
    c = np.clip(((np.asarray(suspects, dtype=np.float64) - lo) / delta).astype(np.int64), 0, size - 2)
    tried = np.sort(np.clip(np.concatenate([c - 1, c, c + 1]), 0, size - 2))
    tried = tried[np.concatenate([[True], tried[1:] != tried[:-1]])]  # distinct (np.unique imports numpy.ma)
    _, err = step_table_error(tf, step, lo, hi, size, only=tried)
    bad = tried[err > tolerance]
    return bad.size > 0, np.concatenate([lo + delta * bad, lo + delta * (bad + 1)])


#: A table is used when at most this fraction of its cells need exact classification.
STEP_TABLE_MAX_EXACT_FRACTION = 1.0 / 64.0


def step_table_params(wp, tf, step, tolerance, device, stretch=1.0):
    """``StepTableParams`` and a dict for ``info`` (cached): the smallest table in
    ``STEP_TABLE_SIZES`` whose interpolation error (:func:`step_table_error`) is at most
    ``tolerance`` in every cell; failing that, the smallest where it is so in all but at most
    ``STEP_TABLE_MAX_EXACT_FRACTION`` of the cells, which are marked for exact classification (a
    jump in the TF, the steep ``alpha`` where the opacity nears 1).

    No table (``size`` 0, exact TF evaluation at every sample) when ``tolerance`` is None, the TF is
    constant, or no size qualifies. ``stretch > 1`` spans the segment lengths ``[step, stretch step]``
    (slicing3d's perspective rays, ``step / cos phi``) with ``stretched_table.stretch_lengths`` length nodes,
    looked up by ``step_table_lookup_stretched``.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    tf : TransferFunction
        The transfer function.
    step : float
        The segment length in world units.
    tolerance : float or None
        The largest error allowed per cell (the ``tf_table_tolerance`` option); ``None``: no table.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    stretch : float, optional
        The longest segment over ``step`` (default 1: every segment has length ``step``).

    Returns
    -------
    params : StepTableParams
    info : dict
        ``size`` (0: no table) and, as they apply, ``max_error``, ``exact_cells``, ``tolerance``,
        ``reason`` and (``stretch > 1``) ``lengths`` and ``stretch``; a copy, for ``img.info``.
    """
    p = tf_lookup.StepTableParams()
    from .stretched_table import stretch_lengths

    stretch = float(stretch)
    lengths = stretch_lengths(tf, step, stretch, tolerance) if tolerance is not None else 1
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    lo, hi = float(xs[0]), float(xs[-1])
    if len(xs) > 2 and hi > lo and (xs[0] == xs[1] or xs[-1] == xs[-2]):
        # A jump at an end point lies on the table's edge, where the clamped lookup would carry the
        # inner value outward: one margin cell each side puts the jump inside a cell marked exact
        margin = (hi - lo) / (STEP_TABLE_SIZES[0] - 1)
        lo, hi = lo - margin, hi + margin

    def build():
        if tolerance is None or not hi > lo:
            return None, {"size": 0, "reason": "off" if tolerance is None else "constant transfer function"}
        chosen = None
        suspects = np.concatenate([[lo, hi], xs])
        for size in STEP_TABLE_SIZES:
            if chosen is not None and lengths == 1:
                # Only a size with no unfit cell can replace the chosen one: one unfit cell among the
                # likely ones (control points, last size's unfit scalars) rules it out unbuilt
                found, unfit = _unfit_somewhere(tf, step, lo, hi, size, tolerance, suspects)
                if found:
                    suspects = np.concatenate([xs, unfit])
                    continue
            cells, cell_error = step_table_error(tf, step, lo, hi, size, lengths, stretch)
            exact = cell_error > tolerance
            if exact.mean() <= STEP_TABLE_MAX_EXACT_FRACTION and chosen is None:
                chosen = (size, cells, cell_error, exact)
            if not exact.any():
                chosen = (size, cells, cell_error, exact)
                break  # the smallest table with no exact cells
            d = (hi - lo) / (size - 1)
            suspects = np.concatenate([xs, lo + d * np.nonzero(exact)[0], lo + d * (np.nonzero(exact)[0] + 1)])
        if chosen is None:
            return None, {"size": 0, "tolerance": float(tolerance),
                                "exact_cells_at_largest_size": int(exact.sum()),
                                "reason": "no table size meets the tolerance; the TF is evaluated exactly"}
        size, cells, cell_error, exact = chosen
        info = {"size": size, "max_error": float(cell_error[~exact].max(initial=0.0)),
                "exact_cells": int(exact.sum()), "tolerance": float(tolerance)}
        if lengths > 1:
            from .stretched_table import pack

            info.update(lengths=lengths, stretch=stretch)
            return wp.array(pack(cells, exact), dtype=wp.vec4, device=device), info
        cells = cells.copy()
        cells[exact, 0, 3] = -1.0  # classify these cells exactly
        return wp.array(cells.reshape(-1, 4), dtype=wp.vec4, device=device), info

    key = (tf.key, float(step), tolerance, device) + ((stretch,) if lengths > 1 else ())
    cells, info = _cache_get(_STEP_TABLE_CACHE, key, build)
    p.lengths, p.length_scale = 1, 0.0
    if cells is None:
        p.cells = wp.zeros(2, dtype=wp.vec4, device=device)
        p.lo, p.inv_delta, p.size, p.has_exact = 0.0, 1.0, 0, 0
    else:
        if lengths > 1:
            p.lengths, p.length_scale = lengths, (lengths - 1) / (stretch - 1.0)
        p.cells = cells
        p.has_exact = int(info["exact_cells"] > 0)
        p.lo = lo
        p.inv_delta = (info["size"] - 1) / (hi - lo)
        p.size = info["size"]
    return p, dict(info)


def _record_scan(vol, mm):
    """Record ``vol.has_invalid`` (and, when finite, ``vol.scalar_range``) from the min / max grid of
    its raw float32 samples: NaN propagates through the grid's min and max and an infinity reaches
    one of them, and every voxel lies in a cell, so the grid is finite exactly when the volume is and
    then its extreme cells give the range, exactly as ``Volume.has_invalid`` would find them."""
    finite = bool(np.isfinite(mm).all())
    vol._derived["has_invalid"] = not finite
    if finite:
        vol._derived.setdefault("scalar_range", (float(mm[..., 0].min()), float(mm[..., 1].max())))


def _minmax_key(size, device):
    """The key of :func:`minmax_grid`'s grid in a volume's derived data."""
    return ("minmax", size, device)


def minmax_grid_built(vol, size, device):
    """Whether ``vol`` holds :func:`minmax_grid`'s grid for ``size`` and ``device`` already.

    Parameters
    ----------
    vol : Volume
        The volume.
    size : int
        Voxels per macro-cell edge.
    device : str
        The Warp device.
    """
    return _minmax_key(size, device) in vol._derived


def minmax_grid(wp, vol, size, device, threads):
    """Per-macro-cell (min, max) as a Warp array and as numpy (cached per volume).

    Without invalid voxels a separable numpy block reduction (``cell_grid.block_minmax``: z layers on
    ``threads`` threads, both min and max from one read, then y and x) builds it, several times faster
    than ``macrocells.minmax_kernel`` at 512^3 and equal to it bit for bit (min and max are exact);
    from 2^24 voxels the streamed Warp kernel instead (``cell_grid.minmax_cells``: the same grid bit
    for bit, about half the CPU time; on the CPU the Warp grid views the read-only numpy one);
    with invalid voxels the kernel leaves them out. For float32 samples whose ``has_invalid`` is not
    yet known the reduction runs on the raw samples first and is that scan as well (``_record_scan``),
    so a new volume is read once for both; only a volume that turns out to hold invalid voxels pays
    the kernel after it.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume.
    size : int
        Voxels per macro-cell edge.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    threads : int
        CPU threads launching the building kernel.

    Returns
    -------
    grid : warp.array
        ``vec2`` per cell, shape ``ceil((n - 1) / size)`` per axis in ``(z, y, x)`` order.
    minmax : numpy.ndarray
        The same as float32 ``cells + (2,)``; ``min > max`` for a cell without valid voxels.
    """
    key = _minmax_key(size, device)
    with _lock:
        if key not in vol._derived:
            cells = cell_grid.cell_counts(vol.shape, size)
            # float32 samples not yet scanned for invalid voxels: the grid of the raw samples is that
            # scan (one read of the volume for both, see cell_grid.block_minmax)
            raw = vol.data.dtype == np.float32 and "has_invalid" not in vol._derived
            if raw or not vol.has_invalid:
                mm = cell_grid.minmax_cells(wp, vol.data if raw else vol.as_float32(), size, cells, threads)
                if raw:
                    _record_scan(vol, mm)
            if vol.has_invalid:
                arrays = _volume_arrays(wp, vol, device)
                grid = wp.empty(cells, dtype=wp.vec2, device=device)
                _parallel.launch_tiles(
                    wp, macrocells.minmax_kernel, cells,
                    lambda off: [arrays["field"], arrays["valid"], int(vol.has_invalid), size, off, grid],
                    device=device, threads=threads, tile=max(1, cells[0] // (2 * max(threads, 1))))
                mm = grid.numpy()
            else:
                # Separable block reduction (numpy or the streamed kernel): min and max are exact, so the
                # grid equals the kernel's. On the CPU the Warp array views the read-only grid (no copy)
                mm.setflags(write=False)
                grid = wp.array(mm, dtype=wp.vec2, device=device, copy=(device != "cpu"))
            vol._derived[key] = (grid, mm)
        return vol._derived[key]


def macrocell_params(wp, vol, tf, *, mode, size, device, threads, level=None, widen=0.0, step_table=None,
                     exact_points=False):
    """``MacroCellParams`` with the empty flags for this TF (or iso level) and skip ``mode``.

    A cell is transparent when the TF's opacity is 0 on its ``[min, max]`` widened by ``widen``
    plus float32 rounding of the trilinear blend (1e-6 relative), so every sample a skip drops
    would have added exactly nothing. With ``step_table`` the table's own cells are tested instead
    of a margin: the cell is transparent when, besides the TF, every table cell a lookup in the
    range can read is exactly 0 (or marked exact). With ``exact_points`` (post-classified
    emission-absorption / absorption, no invalid voxels, no label indicators) a cell whose range
    is a single value ``v`` is also transparent when ``empty_flags.tf_zero_at`` proves a sample of
    ``v`` adds nothing: every trilinear blend of equal values is ``v`` exactly (``a + t (b - a)``),
    so the skip stays exact where the opacity is 0 at that one point (a plateau at the TF's zero).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    mode : int
        A ``SKIP_*`` constant of ``warpvol.kernels.constants``. ``SKIP_EMPTY_FLAGS`` flags cells
        transparent under the TF (or, with ``level``, cells whose range misses it); any other mode
        flags only cells without valid voxels.
    size : int
        Voxels per macro-cell edge.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    threads : int
        CPU threads launching the building kernel.
    level : float, optional
        The iso level of ``model="isosurface"`` (default ``None``: use the TF).
    widen : float, optional
        Scalar margin added to each cell's range (default 0).
    step_table : StepTableParams, optional
        The step table the kernels look full segments up in (its cells are tested exactly).
    exact_points : bool, optional
        Apply the single-value test (only for the scenes named above; default False).

    Returns
    -------
    params : MacroCellParams
    fraction : float
        The fraction of cells flagged empty.
    """
    grid, mm = minmax_grid(wp, vol, size, device, threads)
    points = bool(exact_points) and not vol.has_invalid and level is None and mode == constants.SKIP_EMPTY_FLAGS
    table = step_table if step_table is not None and step_table.size > 0 and level is None else None
    table_zero = empty_flags.table_zero_cells(table) if table is not None else None

    def build():
        tfp = tf_params(wp, tf, device) if points else None
        empty = empty_flags.empty_cells(mm, tf, skip=mode == constants.SKIP_EMPTY_FLAGS, level=level, widen=widen,
                                        table=table, table_zero=table_zero, tfp=tfp, threads=threads)
        flags = wp.array(empty.astype(np.uint8), dtype=wp.uint8, device=device)
        return flags, flags.reshape((-1,)), float(empty.mean())

    # Flags per (TF, skip rule, step table), a few per volume
    with _lock:
        cache = vol._derived.setdefault(("empty_flags", device), OrderedDict())
    table_key = None
    if table is not None:
        table_key = (table.size, float(table.lo), float(table.inv_delta), hash(table_zero[0].tobytes()))
    key = (tf.key if mode == constants.SKIP_EMPTY_FLAGS and level is None else None, size, mode,
           None if level is None else float(level), float(widen), table_key, points)
    flags, flags_flat, fraction = _cache_get(cache, key, build)
    p = cell_walk.MacroCellParams()
    p.empty = flags
    p.empty_flat = flags_flat
    p.minmax = grid
    p.size = int(size)
    p.inv_size = 1.0 / float(size)
    p.mode = int(mode)
    return p, fraction


def camera_params(wp, cam, vol):
    """``CameraParams`` in volume-local coordinates.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    cam : Camera
        The camera.
    vol : Volume
        The volume whose origin is subtracted from the eye position.

    Returns
    -------
    CameraParams
    """
    right, up, forward = cam.basis
    p = geometry.CameraParams()
    p.position = _vec3(wp, cam.position - vol.origin)
    p.right = _vec3(wp, right)
    p.up = _vec3(wp, up)
    p.forward = _vec3(wp, forward)
    if cam.parallel_projection:
        p.half_height = float(cam.parallel_scale)
    else:
        p.half_height = cam.tan_half_angle
    p.half_width = p.half_height * cam.aspect
    p.parallel = int(cam.parallel_projection)
    p.width = cam.width
    p.height = cam.height
    return p


def shading_params(wp, phong, cam, vol):
    """``ShadingParams`` (disabled when ``phong`` is None).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    phong : Phong or None
        The ``shading`` option.
    cam : Camera
        The camera (a headlight follows its view direction).
    vol : Volume
        The volume (its scalar range and spacing set the flatness threshold of the gradient).

    Returns
    -------
    ShadingParams
    """
    p = shading.ShadingParams()
    p.enabled = int(phong is not None)
    if phong is None:
        p.ambient, p.diffuse, p.specular, p.shininess = 1.0, 0.0, 0.0, 1.0
        p.light = wp.vec3(0.0, 0.0, 1.0)
    else:
        p.ambient, p.diffuse, p.specular = phong.ambient, phong.diffuse, phong.specular
        p.shininess = phong.shininess
        p.light = _vec3(wp, phong.light_vector(cam))
    p.power = shading.highlight_power(p.shininess)  # the highlight by squaring (integer shininess) or powf
    # Below this |gradient| the field is flat up to float32 rounding of the reconstruction
    lo, hi = vol.scalar_range
    p.flat_threshold = float(1e-5 * max(abs(lo), abs(hi), hi - lo, 1e-30) / float(np.min(vol.spacing)))
    return p


def clip_params(wp, clip_planes, crop, frame_origin, device, axes=(0, 1, 2), scale=(1.0, 1.0, 1.0)):
    """``ClipParams`` of the resolved ``clip_planes`` and ``crop`` options in a kernel frame.

    Kernel coordinate ``q[b]`` lies along world axis ``axes[b]`` and ``x[axes[b]] = frame_origin[axes[b]] +
    q[b] scale[axes[b]]`` (the default: world units, axes in order; shear-warp passes its permuted
    voxel-index frame).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    clip_planes : tuple or None
        ``((point, unit normal), ...)`` in world coordinates (``options._clip_planes``).
    crop : tuple or None
        ``(lo, hi)`` in world coordinates.
    frame_origin : array_like, shape (3,)
        The world point that is the kernel frame's origin (``vol.origin`` for a local frame).
    device : str
        The Warp device.
    axes : tuple of int, optional
        World axis of each kernel axis (a permutation of 0, 1, 2).
    scale : array_like, shape (3,), optional
        World units per kernel unit along each world axis (> 0).

    Returns
    -------
    ClipParams
        Plane ``(n, w)``, kept where ``n . q + w >= 0`` (``n`` unit in the default frame); a 1-element
        dummy array when there are no planes; the crop box in kernel units.
    """
    origin = np.asarray(frame_origin, dtype=np.float64)
    axes = list(axes)
    scale = np.asarray(scale, dtype=np.float64)
    p = geometry.ClipParams()
    planes = np.zeros((max(1, len(clip_planes or ())), 4), dtype=np.float32)
    for i, (point, normal) in enumerate(clip_planes or ()):
        n = np.asarray(normal, dtype=np.float64)
        planes[i, :3] = (n * scale)[axes]
        planes[i, 3] = -float(np.dot(n, np.asarray(point, dtype=np.float64) - origin))
    p.count = len(clip_planes or ())
    p.planes = wp.array(planes, dtype=wp.vec4, device=device)
    p.cropped = int(crop is not None)
    lo, hi = (np.zeros(3), np.zeros(3)) if crop is None else \
        ((np.asarray(crop[0]) - origin) / scale, (np.asarray(crop[1]) - origin) / scale)
    p.lo = _vec3(wp, lo[axes])
    p.hi = _vec3(wp, hi[axes])
    return p
