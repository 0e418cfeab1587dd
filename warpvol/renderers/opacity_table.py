"""The opacity-weight table of shear-warp's pre-classified composite (``opacity_tolerance``).

A pre-classified sample ``(kappa c, kappa)`` of path length ``l`` has optical depth ``tau = kappa l``
and opacity ``alpha = 1 - exp(-tau)``; the exact kernel composites the straight colour
``(kappa c) / kappa`` with that ``alpha`` (one ``exp`` and three divisions per sample). Since
``alpha c = (kappa c) l G(tau)`` with

    ``G(tau) = (1 - exp(-tau)) / tau``  (``G(0) = 1``; smooth, convex, decreasing),

the table composite needs one weight ``g = l G(tau)`` per sample: ``C += (1 - A) g (kappa c)``,
``A += (1 - A) g kappa``. ``G`` is tabulated in float64 at uniform nodes ``tau_i = i h`` on
``[0, tau_max]`` and interpolated linearly (``kernels.compositing.composite_extinction_table``);
samples with ``tau >= tau_max`` take the exact ``opacity(tau) / kappa``.

The error bound (``info["opacity_error_bound"]``, per sample, on ``alpha`` and on ``alpha c`` per
unit colour, against the exact kernel): the linear interpolation error of ``alpha = tau G(tau)``,
``tau |G~ - G| <= h^2 / 8 max tau |G''|`` (``max tau |G''| = 0.170`` at ``tau = 1.45``), measured in
float64 at 64 points per table interval, plus :data:`ROUNDING` for the float32 arithmetic of both
kernels (12 roundings of quantities <= 1: the products ``kappa l``, ``tau / h``, the table entries,
the interpolation, ``g l`` and ``g kappa`` here; ``exp``, ``1 - e``, the division and the products
there). ``h`` is chosen so that the bound is within the tolerance. ``tau_max = min(16, ln(1 / (2
tol)))`` keeps every table opacity below 1: ``alpha <= 1 - 2 tol`` there, so ``alpha~ < 1``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .. import _validate

#: Default ``opacity_tolerance`` of shear-warp (``None``: the exact ``exp`` per sample).
DEFAULT_OPACITY_TOLERANCE = 1.0e-6
#: Smallest tolerance accepted: below it the float32 rounding (:data:`ROUNDING`) dominates.
MIN_TOLERANCE = 1.0e-6
MAX_TOLERANCE = 1.0e-2
#: The float32 rounding part of the bound: 12 unit roundings (2^-24 each) of quantities <= 1.
ROUNDING = 12.0 * 2.0 ** -24
#: ``max_tau tau |G''(tau)|`` (at ``tau = 1.45``)
_CURVATURE = 0.1700


def check_tolerance(value, ctx=None):
    """``opacity_tolerance``: ``None`` (exact) or a real in ``[1e-6, 1e-2]``.

    Parameters
    ----------
    value : object
        The option's value.
    ctx : dict, optional
        The option context (not read).
    """
    if value is None:
        return None
    return _validate.real_number("opacity_tolerance", value, low=MIN_TOLERANCE, high=MAX_TOLERANCE)


def weight(tau):
    """``G(tau) = (1 - exp(-tau)) / tau`` in float64 (``G(0) = 1``).

    Parameters
    ----------
    tau : numpy.ndarray
        Optical depths ``>= 0``.
    """
    tau = np.asarray(tau, dtype=np.float64)
    safe = np.where(tau > 0, tau, 1.0)
    return np.where(tau > 0, -np.expm1(-safe) / safe, 1.0)


def interpolation_error(nodes, h, points=64):
    """``max tau |G~(tau) - G(tau)|`` over the table (``G~`` the linear interpolation of ``nodes``).

    Parameters
    ----------
    nodes : numpy.ndarray
        The table values at ``tau_i = i h`` (float32 or float64).
    h : float
        The node spacing.
    points : int
        Evaluation points per interval (the error of a smooth function peaks near the middle).
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    f = (np.arange(points + 1, dtype=np.float64) / points)[None, :]
    tau = (np.arange(len(nodes) - 1, dtype=np.float64)[:, None] + f) * h
    approx = nodes[:-1, None] + f * (nodes[1:, None] - nodes[:-1, None])
    return float(np.max(tau * np.abs(approx - weight(tau))))


@functools.lru_cache(maxsize=8)
def build(tolerance):
    """The table for ``tolerance``: ``dict(nodes, h, inv_h, tau_max, bound, interpolation_error)``.

    Parameters
    ----------
    tolerance : float
        The largest error allowed per sample (see the module docstring), in ``[1e-6, 1e-2]``.

    Returns
    -------
    dict
        ``nodes`` float32 ``G(i h)`` for ``i = 0 .. n - 1`` (``tau_max = (n - 1) h``), ``h``,
        ``inv_h`` (float32-representable), ``tau_max``, ``bound`` (``<= tolerance``) and its
        ``interpolation_error``.
    """
    tolerance = float(tolerance)
    tau_max = min(16.0, math.log(1.0 / (2.0 * tolerance)))
    budget = tolerance - ROUNDING
    h = math.sqrt(8.0 * budget / _CURVATURE)
    while True:
        n = int(math.ceil(tau_max / h)) + 1
        h_used = tau_max / (n - 1)
        inv_h = float(np.float32(1.0 / h_used))
        h_used = 1.0 / inv_h  # the kernel computes tau * inv_h: nodes sit at i / inv_h
        nodes = weight(np.arange(n, dtype=np.float64) * h_used).astype(np.float32)
        err = interpolation_error(nodes, h_used) * (1.0 + 1e-3)
        if err + ROUNDING <= tolerance:
            break
        h *= 0.95
    return {"nodes": nodes, "h": h_used, "inv_h": inv_h, "tau_max": float(np.float32((n - 1) * h_used)),
            "bound": err + ROUNDING, "interpolation_error": err, "size": n}
