"""Two-dimensional transfer functions: (scalar, gradient magnitude) -> colour and opacity.

Kniss, Kindlmann & Hansen, "Multidimensional transfer functions for interactive volume
rendering", IEEE TVCG 2002 (ParaView's 2-D transfer function): a boundary between two materials
is an arc in the scalar x ``|grad f|`` histogram (:func:`warpvol.histogram2d`), so a table over
both axes can pick boundaries that a 1-D TF cannot separate from the materials themselves.

The table holds RGBA at the *node corners* of a regular grid, node ``(i, j)`` at

.. math:: s_i = s_0 + i \\frac{s_1 - s_0}{n_s - 1}, \\qquad g_j = g_0 + j \\frac{g_1 - g_0}{n_g - 1},

(as ``np.linspace``; the first and last nodes lie on the range ends), interpolated bilinearly and
clamped outside the ranges. Colours are display RGB and ``a`` is the opacity per
``unit_distance`` as for :class:`~warpvol.TransferFunction`, so
:math:`\\kappa = -\\ln(1 - a(s, |\\nabla f|)) / u`. The gradient is the renderer's (option
``gradient``), in scalar units per world unit.
"""

from __future__ import annotations

import hashlib

import numpy as np

from .. import _validate
from .transfer import MAX_SCALAR, MIN_SCALAR_GAP

__all__ = ["TransferFunction2D"]


def _range(name, value):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a pair (lo, hi) of real numbers, got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        raise ValueError(f"{name} must be finite with {name}[0] < {name}[1], got {tuple(value)}")
    if max(abs(lo), abs(hi)) > MAX_SCALAR:
        raise ValueError(f"{name} must lie in [-{MAX_SCALAR:.4g}, {MAX_SCALAR:.4g}] (the kernels work in float32), "
                         f"got {tuple(value)}")
    return lo, hi


def _node_spacing(name, bounds, count):
    """``bounds`` whose ``count`` nodes lie at least ``MIN_SCALAR_GAP`` apart (as a 1-D TF's scalars)."""
    if (bounds[1] - bounds[0]) / (count - 1) < MIN_SCALAR_GAP:
        raise ValueError(f"{name} {bounds} over {count} nodes puts them closer than {MIN_SCALAR_GAP:g} apart "
                         f"(float32 slopes would overflow); widen it or rescale the scalars")


class TransferFunction2D:
    """RGBA over (scalar, gradient magnitude), bilinear between node corners, clamped outside.

    Parameters
    ----------
    table : array_like, shape (n_s, n_g, 4)
        RGBA in [0, 1] at the nodes, ``n_s, n_g >= 2``: display colour and opacity ``a`` per
        ``unit_distance``. ``table[i, j]`` sits at scalar ``linspace(*scalar_range, n_s)[i]`` and
        gradient magnitude ``linspace(*gradient_range, n_g)[j]``.
    scalar_range : (float, float)
        Scalars of the first and last node rows, ``lo < hi``.
    gradient_range : (float, float)
        ``|grad f|`` (scalar units per world unit) of the first and last node columns, ``0 <= lo < hi``.
        Both ranges lie within float32's range, with their nodes at least ``1e-30`` apart: the
        float32 limits of ``TransferFunction``'s points (``transfer.MAX_SCALAR``, ``MIN_SCALAR_GAP``).
    unit_distance : float, optional
        World distance over which opacity ``a`` accumulates (default 1).

    Notes
    -----
    Rendered with the integrating models by raycast (post / pre), shearwarp (pre), splatting,
    slicing2d / slicing3d (each slice sample by its scalar and the per-voxel ``|grad f|`` filtered
    with the same weights) and ``warpvol.reference``; the projections reject it.
    """

    def __init__(self, table, scalar_range, gradient_range, unit_distance=1.0):
        try:
            t = np.array(table, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError("table must be an array of real numbers, shape (n_s, n_g, 4)") from None
        if t.ndim != 3 or t.shape[2] != 4 or t.shape[0] < 2 or t.shape[1] < 2:
            raise ValueError(f"table must have shape (n_s, n_g, 4) with n_s, n_g >= 2; got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("table must be finite (no NaN or Inf)")
        if np.any(t < 0) or np.any(t > 1):
            raise ValueError("table: r, g, b, a of every node must lie in [0, 1]")
        t.setflags(write=False)
        self.table = t
        self.scalar_range = _range("scalar_range", scalar_range)
        self.gradient_range = _range("gradient_range", gradient_range)
        if self.gradient_range[0] < 0:
            raise ValueError(f"gradient_range must have gradient_range[0] >= 0, got {tuple(gradient_range)}")
        _node_spacing("scalar_range", self.scalar_range, t.shape[0])
        _node_spacing("gradient_range", self.gradient_range, t.shape[1])
        self.unit_distance = _validate.real_number("unit_distance", unit_distance, low=0.0, low_open=True)
        # The 1-D envelope for what classifies by scalar alone (empty-space skipping): per scalar
        # node the largest opacity over g bounds the bilinear opacity between the nodes from above
        s = np.linspace(*self.scalar_range, t.shape[0])
        env = np.column_stack([s, t[:, 0, :3], t[:, :, 3].max(axis=1)])
        env.setflags(write=False)
        self.points = env

    #: Classification reads ``|grad f|``.
    needs_gradient = True
    gradient_opacity = None

    @property
    def shape(self):
        """``(n_s, n_g)``, the node counts."""
        return self.table.shape[:2]

    @property
    def max_opacity(self):
        return float(self.table[..., 3].max())

    @property
    def key(self):
        """A hash of the table, ranges and unit distance, for caching derived tables."""
        h = hashlib.sha1(b"TransferFunction2D")
        h.update(np.array(self.table.shape, dtype=np.int64).tobytes())
        h.update(self.table.tobytes())
        h.update(np.array([*self.scalar_range, *self.gradient_range, self.unit_distance]).tobytes())
        return h.hexdigest()

    def envelope(self):
        """The 1-D TF of the largest opacity over ``g`` at each scalar node (colours of ``g = g_0``): an
        upper bound of the opacity, what classifies by the scalar alone (empty-space skipping).

        Returns
        -------
        TransferFunction
        """
        from .transfer import TransferFunction

        return TransferFunction(self.points, unit_distance=self.unit_distance)

    def evaluate(self, s, g):
        """RGBA at scalars ``s`` and gradient magnitudes ``g`` (broadcast) -> (..., 4), float64.

        Parameters
        ----------
        s : float or array_like
            Scalars; NaN gives 0 (no material).
        g : float or array_like
            ``|grad f|`` in scalar units per world unit.
        """
        s, g = np.broadcast_arrays(np.asarray(s, dtype=np.float64), np.asarray(g, dtype=np.float64))
        n_s, n_g = self.shape
        bad = ~np.isfinite(s)
        x = np.clip((np.where(bad, 0.0, s) - self.scalar_range[0]) / (self.scalar_range[1] - self.scalar_range[0])
                    * (n_s - 1), 0.0, n_s - 1)
        y = np.clip((np.nan_to_num(g) - self.gradient_range[0]) / (self.gradient_range[1] - self.gradient_range[0])
                    * (n_g - 1), 0.0, n_g - 1)
        i = np.minimum(x.astype(np.int64), n_s - 2)
        j = np.minimum(y.astype(np.int64), n_g - 2)
        fx, fy = (x - i)[..., None], (y - j)[..., None]
        t = self.table
        out = ((1 - fx) * ((1 - fy) * t[i, j] + fy * t[i, j + 1])
               + fx * ((1 - fy) * t[i + 1, j] + fy * t[i + 1, j + 1]))
        out[bad] = 0.0
        return out

    def __repr__(self):
        (s0, s1), (g0, g1) = self.scalar_range, self.gradient_range
        return (f"TransferFunction2D({self.shape[0]}x{self.shape[1]} nodes over scalar [{s0:g}, {s1:g}] x "
                f"|grad| [{g0:g}, {g1:g}], unit_distance={self.unit_distance:g})")
