"""Splatting's row bands scheduled heaviest first (longest processing time first, Graham 1969).

One thread owns a band of ``splatting.BAND_ROWS`` image rows for the whole frame (every sheet), so a
pixel's footprints are summed in the same order whatever thread runs its band and in whatever order
the bands run: the schedule changes no bits. The bands differ in cost by two orders of magnitude
(the bench scene at 512^2: the central bands take 0.6 s each, the edge ones 5 ms), and launched in
image order, two bands a tile, the last heavy tile ran alone on one thread. Here every band is one
tile, submitted in decreasing order of an estimate of its cost (:func:`band_costs`, from the visible
runs of every sheet row, a few milliseconds of numpy), so the pool's greedy assignment ends on the
cheap bands.
"""

import numpy as np


def band_costs(ends, axes, proj_y, proj_w, band_rows, height, extent_y):
    """Estimated cost of each band: the visible voxels whose footprints meet it.

    Every sheet row's run from column ``q0`` to ``q1`` projects to a segment of the image; its
    ``q1 - q0 + 1`` voxels are spread evenly over the segment's rows, widened by the footprint half
    extent ``extent_y``, and each band gets the share that falls in its rows.

    Parameters
    ----------
    ends : numpy.ndarray
        ``(n_sheet, n_row, 2)`` first and last visible column per sheet row (``runs_kernel``; empty
        where first > last).
    axes : tuple of int
        ``(axis_sheet, axis_row, axis_col)``: the index axes of sheets, rows and columns.
    proj_y, proj_w : numpy.ndarray
        Rows of the homogeneous projection (``splatting._projection``): pixel row ``y_h / w``.
    band_rows : int
        Image rows per band.
    height : int
        Image rows.
    extent_y : float
        Footprint half extent in pixels (rows).

    Returns
    -------
    numpy.ndarray
        float64, one estimate per band (``ceil(height / band_rows)``).
    """
    bands = -(-int(height) // int(band_rows))
    s, r = np.nonzero(ends[..., 0] <= ends[..., 1])
    if s.size == 0:
        return np.zeros(bands)
    q0 = ends[s, r, 0].astype(np.float64)
    q1 = ends[s, r, 1].astype(np.float64)
    base = np.zeros((s.size, 3))
    base[:, axes[0]] = s
    base[:, axes[1]] = r
    y_b, w_b = base @ proj_y[:3] + proj_y[3], base @ proj_w[:3] + proj_w[3]
    c = axes[2]
    y0, y1 = (y_b + q0 * proj_y[c]) / (w_b + q0 * proj_w[c]), (y_b + q1 * proj_y[c]) / (w_b + q1 * proj_w[c])
    lo = np.minimum(y0, y1) - extent_y
    hi = np.maximum(y0, y1) + extent_y
    count, span = q1 - q0 + 1.0, np.maximum(hi - lo, 1e-9)
    # the voxels above each band edge, one edge at a time (no segments x bands temporary)
    below = [float(count @ np.clip((min(b * band_rows, height) - lo) / span, 0.0, 1.0)) for b in range(bands + 1)]
    return np.diff(below)


def band_order(costs):
    """Band indices by decreasing cost (ties in image order).

    Parameters
    ----------
    costs : numpy.ndarray
        :func:`band_costs`.

    Returns
    -------
    numpy.ndarray
        int32 permutation of ``range(len(costs))``.
    """
    return np.argsort(-np.asarray(costs, dtype=np.float64), kind="stable").astype(np.int32)
