"""Step tables over segment lengths: slicing3d's perspective slabs, crossed over ``step / cos phi``.

``scene_params.step_table_params`` with ``stretch > 1`` tabulates the premultiplied classification
``f(s, r) = (c alpha, alpha)``, ``alpha = 1 - exp(-kappa(s) step r)``, at uniform scalar nodes times
uniform length nodes ``r`` in ``[1, stretch]``; the kernels interpolate it bilinearly
(``classification.step_table_lookup_stretched``). This module chooses the length nodes and measures
the table's error per scalar cell.
"""

import math

import numpy as np

from .empty_flags import tf_max_opacity_on


def stretched_table_error(tf, step, lo, hi, size, lengths, stretch):
    """``scene_params.step_table_error`` over lengths ``step r``, ``r`` in ``[1, stretch]`` (``lengths >= 2``).

    The lookup ``B = L_r L_s f`` (linear in ``s`` between nodes ``i`` and ``i + 1``, then in ``r``) differs from ``f`` by
    ``L_r (L_s f - f) + (L_r f - f)``: at most the scalar interpolation's error measured at the
    length nodes (``L_r`` of a function never exceeds its node values) plus ``dr^2 / 8`` times
    ``max |d^2 f / d r^2| <= c x^2 e^-x`` (``x = kappa step r``, ``c`` the largest colour magnitude
    or 1), taken at the cell's largest opacity (``x^2 e^-x`` grows up to ``x = 2``, then stays below
    ``4 e^-2``).

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    step : float
        The shortest segment length in world units.
    lo, hi : float
        The scalar range of the table, ``lo < hi``.
    size : int
        The number of scalar nodes (>= 2).
    lengths : int
        The number of length nodes (>= 2).
    stretch : float
        The longest segment over ``step`` (> 1).

    Returns
    -------
    table : numpy.ndarray
        float32 ``(size, lengths, 4)``: the node values per scalar node and length node.
    cell_error : numpy.ndarray
        float64 ``(size - 1,)``.
    """
    from ..scene.transfer import extinction_from_opacity
    from .scene_params import step_table_values

    delta = (hi - lo) / (size - 1)
    nodes = lo + delta * np.arange(size)
    r_nodes = 1.0 + (stretch - 1.0) * np.arange(lengths) / (lengths - 1)
    table = step_table_values(tf, step * r_nodes[None, :], nodes[:, None]).astype(np.float32)  # (size, lengths, 4)
    lower = table[:-1].astype(np.float64)
    rise = table[1:].astype(np.float64) - lower  # the kernel's n[i + 1] - n[i] (float32 there)
    # The probes of step_table_error: 7 interior points of each cell (as one (size - 1, 7) block, no
    # gathers) and the TF's control points
    frac = np.arange(1, 8) / 8.0
    inner = tf(nodes[:-1, None] + delta * frac)  # (size - 1, 7, 4)
    kappa_inner = extinction_from_opacity(inner[..., 3], tf.unit_distance)
    xs = np.asarray(tf.points, dtype=np.float64)[:, 0]
    xs = xs[(xs > lo) & (xs < hi)]
    x = (xs - lo) / delta
    i = np.minimum(x.astype(np.int64), size - 2)
    at_points = tf(xs)
    kappa_points = extinction_from_opacity(at_points[..., 3], tf.unit_distance)
    cell_error = np.zeros(size - 1)
    for j, r in enumerate(r_nodes):
        alpha = -np.expm1(-kappa_inner * step * r)
        d = lower[:, j, None] + frac[None, :, None] * rise[:, j, None]
        d[..., :3] -= inner[..., :3] * alpha[..., None]
        d[..., 3] -= alpha
        np.maximum(cell_error, np.abs(d, out=d).reshape(size - 1, -1).max(axis=1), out=cell_error)
        alpha = -np.expm1(-kappa_points * step * r)
        d = lower[i, j] + (x - i)[:, None] * rise[i, j]
        d -= np.concatenate([at_points[:, :3] * alpha[:, None], alpha[:, None]], axis=-1)
        np.maximum.at(cell_error, i, np.max(np.abs(d), axis=1, initial=0.0))
    peak = extinction_from_opacity(tf_max_opacity_on(tf, nodes[:-1], nodes[1:]), tf.unit_distance) * step * stretch
    curve = np.where(peak < 2.0, peak * peak * np.exp(-np.minimum(peak, 2.0)), 4.0 * math.exp(-2.0))
    colour = max(1.0, float(np.max(np.abs(np.asarray(tf.points, dtype=np.float64)[:, 1:4]))))
    dr = (stretch - 1.0) / (lengths - 1)
    return table, cell_error + dr * dr / 8.0 * colour * curve


def pack(table, exact):
    """The ``StepTableParams.cells`` of a table over lengths: per scalar node ``i`` a row of its
    ``lengths`` node values (16 bytes each, half the node-and-slope cells of a one-length table: the
    lookup reads nodes ``i`` and ``i + 1``), and, where some cell is ``exact``, one more entry per row
    whose ``alpha`` is -1 for an exact cell ``i`` (else 0).

    Parameters
    ----------
    table : numpy.ndarray
        float32 ``(size, lengths, 4)`` node values (:func:`stretched_table_error`).
    exact : numpy.ndarray of bool
        ``(size - 1,)`` the cells classified exactly.

    Returns
    -------
    numpy.ndarray
        float32 ``(size * row, 4)``, ``row = lengths + (1 if exact.any() else 0)``.
    """
    if not exact.any():
        return np.ascontiguousarray(table.reshape(-1, 4))
    marker = np.zeros((table.shape[0], 1, 4), dtype=np.float32)
    marker[:-1][exact, 0, 3] = -1.0
    return np.ascontiguousarray(np.concatenate([table, marker], axis=1).reshape(-1, 4))


def stretch_lengths(tf, step, stretch, tolerance):
    """Length nodes for a step table over ``[step, stretch step]``: enough that linear interpolation
    in the length alone stays within half the ``tolerance`` (its error is at most ``dr^2 / 8`` times
    the largest ``|d^2 (c alpha) / d r^2| = c (kappa step)^2 exp(-kappa step r) <= c x^2 e^-x``,
    ``x = kappa step r``, at most ``4 e^-2`` at ``x = 2``), at most 16; 1 for ``stretch == 1``. A
    choice only: the table's measured error (:func:`stretched_table_error`) decides.

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.
    step : float
        The shortest segment, world units.
    stretch : float
        The longest segment over ``step`` (>= 1).
    tolerance : float
        The table's tolerance.

    Returns
    -------
    int
    """
    from ..scene.transfer import extinction_from_opacity

    if not stretch > 1.0:
        return 1
    rgba = np.asarray(tf.points, dtype=np.float64)[:, 1:]
    x = float(np.max(extinction_from_opacity(rgba[:, 3], tf.unit_distance))) * step * stretch
    curve = 4.0 * math.exp(-2.0) if x >= 2.0 else x * x * math.exp(-x)
    curve *= max(1.0, float(np.max(np.abs(rgba[:, :3]))))
    if curve <= 0.0:
        return 2
    dr = math.sqrt(8.0 * 0.5 * tolerance / curve)
    return int(min(max(math.ceil((stretch - 1.0) / dr), 1), 15)) + 1
