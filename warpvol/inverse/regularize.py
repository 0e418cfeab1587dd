"""Regularisers of ``wv.inverse.reconstruct_volume``: smoothed total variation and first-order Tikhonov.

Both act on the voxel scalars normalised to the TF's range, ``u = (x - lo) / (hi - lo)``, through the
forward differences ``D_k u`` along each axis (zero across the last face, so a constant volume costs
nothing):

.. math:: R_{TV}(u) = \\frac{1}{N} \\sum_i \\left( \\sqrt{|D u|_i^2 + \\varepsilon^2} - \\varepsilon \\right), \\qquad
          R_{T}(u) = \\frac{1}{N} \\sum_i |D u|_i^2 ,

with ``N`` the voxel count (so a weight means the same at any grid size). Total variation (Rudin,
Osher & Fatemi 1992) keeps edges and flattens noise; the ``epsilon`` (Charbonnier) smoothing makes it
differentiable for L-BFGS-B (Vogel & Oman 1996). Tikhonov smooths everything, edges included.
"""

from __future__ import annotations

import numpy as np

#: The valid ``regularizer`` values of :func:`penalty`.
REGULARIZERS = ("tv", "tikhonov")


def _forward_differences(u):
    """``(D_z u, D_y u, D_x u)``, each of ``u``'s shape, 0 on the last slice of its axis."""
    out = []
    for axis in range(3):
        d = np.zeros_like(u)
        lead = [slice(None)] * 3
        lead[axis] = slice(0, -1)
        d[tuple(lead)] = np.diff(u, axis=axis)
        out.append(d)
    return out


def _adjoint_differences(g):
    """``sum_k D_k^T g_k``: the gradient of ``sum_k <g_k, D_k u>`` with respect to ``u``."""
    out = np.zeros_like(g[0])
    for axis, gk in enumerate(g):
        head = [slice(None)] * 3
        head[axis] = slice(0, -1)
        tail = [slice(None)] * 3
        tail[axis] = slice(1, None)
        inner = gk[tuple(head)]
        out[tuple(tail)] += inner
        out[tuple(head)] -= inner
    return out


def penalty(u, regularizer="tv", epsilon=1e-2):
    """The regulariser's value and its gradient with respect to ``u`` (see the module docstring).

    Parameters
    ----------
    u : ndarray, shape (nz, ny, nx)
        Normalised voxel scalars (float64).
    regularizer : {"tv", "tikhonov"}
        Smoothed total variation or first-order Tikhonov.
    epsilon : float
        The total variation's smoothing, in units of ``u`` (> 0; unused by Tikhonov).

    Returns
    -------
    value : float
    gradient : ndarray, shape of ``u``
    """
    if regularizer not in REGULARIZERS:
        raise ValueError(f"regularizer must be one of {REGULARIZERS}, got {regularizer!r}")
    u = np.asarray(u, dtype=np.float64)
    n = u.size
    d = _forward_differences(u)
    squared = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    if regularizer == "tikhonov":
        return float(np.sum(squared)) / n, _adjoint_differences([2.0 * dk for dk in d]) / n
    magnitude = np.sqrt(squared + epsilon * epsilon)
    value = float(np.sum(magnitude - epsilon)) / n
    return value, _adjoint_differences([dk / magnitude for dk in d]) / n
