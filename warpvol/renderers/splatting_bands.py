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

_CHUNK = 8192  # sheet rows per numpy pass of band_costs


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
    edges = np.minimum(np.arange(bands + 1, dtype=np.float64) * band_rows, height)
    below = np.zeros(bands + 1)  # the voxels above each band edge
    c = axes[2]
    n_row = ends.shape[1]
    flat = ends.reshape(-1, 2)
    for first in range(0, flat.shape[0], _CHUNK):  # in chunks: a few temporaries of _CHUNK floats each
        part = flat[first:first + _CHUNK]
        k = np.nonzero(part[:, 0] <= part[:, 1])[0]
        if k.size == 0:
            continue
        q0, q1 = part[k, 0].astype(np.float64), part[k, 1].astype(np.float64)
        s, r = np.divmod(k + first, n_row)
        y_b = proj_y[axes[0]] * s + proj_y[axes[1]] * r + proj_y[3]
        w_b = proj_w[axes[0]] * s + proj_w[axes[1]] * r + proj_w[3]
        y0, y1 = (y_b + q0 * proj_y[c]) / (w_b + q0 * proj_w[c]), (y_b + q1 * proj_y[c]) / (w_b + q1 * proj_w[c])
        lo = np.minimum(y0, y1) - extent_y
        span = np.maximum(np.abs(y1 - y0) + 2.0 * extent_y, 1e-9)
        count = q1 - q0 + 1.0
        for b in range(bands + 1):
            below[b] += count @ np.clip((edges[b] - lo) / span, 0.0, 1.0)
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
