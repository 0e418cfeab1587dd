"""Transfer functions: scalar -> colour and opacity (the "optical model" of a voxel).

A transfer function is a piecewise-linear RGBA curve over the scalar axis, given by control points
``(s, r, g, b, a)`` sorted by ``s``, clamped outside them. Colours are RGB in [0, 1] *as displayed*
(the convention of VTK and matplotlib); ``color_space="linear"`` decodes them for compositing in
linear light (:mod:`warpvol.scene.color`, ``docs/conventions.md``).

Opacity ``a`` is what ``unit_distance`` world units of homogeneous material of that scalar
accumulate (VTK's ScalarOpacityUnitDistance), so the extinction coefficient is

.. math:: \\kappa(s) = -\\ln(1 - a(s)) / u

and a step of length :math:`\\Delta t` has opacity :math:`1 - e^{-\\kappa \\Delta t}`.
``a = 1`` means opaque and maps to the large finite extinction ``OPAQUE_OPTICAL_DEPTH / u``.

Gradient-magnitude opacity (VTK's ``vtkVolumeProperty::SetGradientOpacity``; Levoy, "Display of
surfaces from volume data", IEEE CG&A 1988): ``gradient_opacity=[(g, factor), ...]`` multiplies the
opacity by a piecewise-linear function :math:`G(|\\nabla f|)`, clamped outside its points, so
:math:`\\kappa = -\\ln(1 - a(s)\\,G(|\\nabla f|)) / u`. Homogeneous regions (small gradient) fade
and boundaries remain. :class:`warpvol.TransferFunction2D` classifies by both at once.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from .. import _validate
from .color import linear_to_srgb, srgb_to_linear  # re-exported: warpvol.transfer kept them before

__all__ = ["TransferFunction", "OPAQUE_OPTICAL_DEPTH", "srgb_to_linear", "linear_to_srgb"]

#: Optical depth per unit distance used for ``a = 1`` (finite, so no inf/NaN ever reaches a kernel).
OPAQUE_OPTICAL_DEPTH = 1.0e6

#: Largest control-scalar (and gradient-magnitude) magnitude: float32's largest number, as the
#: kernels hold the scalars in float32.
MAX_SCALAR = float(np.finfo(np.float32).max)
#: Smallest gap between two control scalars that are not equal (equal ones make a step): every
#: float32 slope ``(rgba[i+1] - rgba[i]) / (s[i+1] - s[i])`` and the tables' ``1 / h`` stay finite.
MIN_SCALAR_GAP = 1.0e-30

#: Default number of entries of the baked lookup table read by the kernels.
TABLE_SIZE = 4096


def extinction_from_opacity(a, unit_distance):
    """Extinction ``kappa = -ln(1 - a) / unit_distance`` (float64), with ``a >= 1`` -> opaque.

    Parameters
    ----------
    a : float or array_like
        Opacity per ``unit_distance``, in [0, 1]; ``a >= 1`` gives ``OPAQUE_OPTICAL_DEPTH / unit_distance``.
    unit_distance : float
        The TF's unit distance in world units, > 0.

    Returns
    -------
    ndarray
        ``kappa`` in 1 / world units, the shape of ``a``.
    """
    a = np.asarray(a, dtype=np.float64)
    with np.errstate(divide="ignore"):
        kappa = np.where(a >= 1.0, OPAQUE_OPTICAL_DEPTH, -np.log1p(-np.minimum(a, 1.0)))
    return kappa / unit_distance


def _preset_dir():
    """The bundled presets: package data, so a wheel install finds them from any directory."""
    return Path(__file__).resolve().parent / "presets"


_OPACITY_SHAPES = {
    "linear": lambda x: x,
    "linear_r": lambda x: 1.0 - x,
    "sigmoid": lambda x: 1.0 / (1.0 + np.exp(-12.0 * (x - 0.5))),
    "flat": lambda x: np.full_like(x, 0.5),
}


class TransferFunction:
    """Piecewise-linear RGBA transfer function.

    Parameters
    ----------
    points : array_like, shape (n, 5)
        Control points ``(scalar, r, g, b, a)`` with non-decreasing scalars (a repeated scalar makes
        a step). ``r, g, b, a`` lie in [0, 1]; colours are RGB as displayed. The kernels work in
        float32: scalars lie within float32's range (``MAX_SCALAR``, 3.4e38), and two that are not
        equal are at least ``MIN_SCALAR_GAP`` (1e-30) apart (else ``ValueError``).
    unit_distance : float, optional
        World distance over which opacity ``a`` accumulates. Default 1.
    gradient_opacity : sequence of (g, factor), optional
        Gradient-magnitude opacity: ``|grad f|`` in scalar units per world unit (``0 <= g <= 1e38``,
        strictly increasing) and the factor in [0, 1] multiplying ``a`` there; linear between the points,
        clamped outside (VTK's GradientOpacity). Default None: no gradient term (the gradient is
        never computed). Rendered with the integrating models by raycast (post / pre), shearwarp
        (pre), splatting, slicing2d / slicing3d (per-voxel ``|grad f|`` filtered like the scalar)
        and ``warpvol.reference``; the others reject it.

    Examples
    --------
    >>> tf = TransferFunction([(0, 0, 0, 0, 0), (100, 1, 0.5, 0.2, 0.8)], unit_distance=2.0)
    >>> tf(50.0)[3]
    0.4
    """

    def __init__(self, points, unit_distance=1.0, *, gradient_opacity=None):
        try:
            pts = np.array(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError("points must be a sequence of (scalar, r, g, b, a) tuples of real numbers") from None
        if pts.ndim != 2 or pts.shape[1] != 5 or pts.shape[0] < 1:
            raise ValueError(f"points must have shape (n, 5) with n >= 1: (scalar, r, g, b, a); got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite (no NaN or Inf)")
        if np.any(np.diff(pts[:, 0]) < 0):
            raise ValueError("points must be sorted by scalar (non-decreasing first column)")
        if float(np.abs(pts[:, 0]).max()) > MAX_SCALAR:
            raise ValueError(f"points: every scalar must lie in [-{MAX_SCALAR:.4g}, {MAX_SCALAR:.4g}] (the kernels "
                             f"work in float32), got {float(np.abs(pts[:, 0]).max()):g}; rescale the scalars")
        gaps = np.diff(pts[:, 0])
        tight = (gaps > 0) & (gaps < MIN_SCALAR_GAP)
        if np.any(tight):
            i = int(np.argmax(tight))
            raise ValueError(f"points: scalars {pts[i, 0]:g} and {pts[i + 1, 0]:g} are closer than {MIN_SCALAR_GAP:g} "
                             f"(their float32 slope would overflow); make them equal (a step) or move them apart")
        rgba = pts[:, 1:]
        if np.any(rgba < 0) or np.any(rgba > 1):
            raise ValueError("r, g, b, a of every point must lie in [0, 1]")
        pts.setflags(write=False)
        self.points = pts
        self.unit_distance = _validate.real_number("unit_distance", unit_distance, low=0.0, low_open=True)
        self.gradient_opacity = _gradient_points(gradient_opacity)

    @property
    def needs_gradient(self):
        """Whether classification reads ``|grad f|`` (a ``gradient_opacity`` is set)."""
        return self.gradient_opacity is not None

    def gradient_factor(self, g):
        """The gradient-opacity factor ``G(|grad f|)`` (1 without ``gradient_opacity``).

        Parameters
        ----------
        g : float or array_like
            Gradient magnitudes in scalar units per world unit, any shape.
        """
        g = np.asarray(g, dtype=np.float64)
        if self.gradient_opacity is None:
            return np.ones(g.shape)
        return np.interp(g, self.gradient_opacity[:, 0], self.gradient_opacity[:, 1])

    def evaluate(self, s, g):
        """RGBA at scalars ``s`` and gradient magnitudes ``g`` (broadcast) -> (..., 4): ``a`` times
        ``G(g)``. The float64 classification of :mod:`warpvol.reference`.

        Parameters
        ----------
        s : float or array_like
            Scalars; NaN gives 0 (no material).
        g : float or array_like
            ``|grad f|`` in scalar units per world unit.
        """
        out = self(s)
        if self.gradient_opacity is not None:
            out[..., 3] *= self.gradient_factor(g)
        return out

    # --- evaluation (float64 numpy; the reference the kernels are tested against) ----------
    def __call__(self, s):
        """RGBA at scalars ``s`` (any shape) -> array (..., 4); NaN scalars give 0 (no material)."""
        s = np.asarray(s, dtype=np.float64)
        out = np.empty(s.shape + (4,), dtype=np.float64)
        xs = self.points[:, 0]
        safe = np.where(np.isfinite(s), s, xs[0])
        for c in range(4):
            out[..., c] = np.interp(safe, xs, self.points[:, 1 + c])
        out[~np.isfinite(s)] = 0.0
        return out

    def color(self, s):
        """RGB at ``s`` -> (..., 3), as displayed.

        Parameters
        ----------
        s : float or array_like
            Scalar(s), any shape; NaN / Inf scalars give 0.
        """
        return self(s)[..., :3]

    def opacity(self, s):
        """Opacity per ``unit_distance`` at ``s``.

        Parameters
        ----------
        s : float or array_like
            Scalar(s), any shape; NaN / Inf scalars give 0.
        """
        return self(s)[..., 3]

    def extinction(self, s):
        """Extinction coefficient ``kappa(s)`` in 1 / world units (float64).

        Parameters
        ----------
        s : float or array_like
            Scalar(s), any shape; NaN / Inf scalars give 0.
        """
        return extinction_from_opacity(self.opacity(s), self.unit_distance)

    @property
    def scalar_range(self):
        """``(first, last)`` control-point scalar."""
        return float(self.points[0, 0]), float(self.points[-1, 0])

    @property
    def max_opacity(self):
        return float(self.points[:, 4].max())

    @property
    def key(self):
        """A hash of the points and unit distance, for caching derived tables."""
        h = hashlib.sha1(self.points.tobytes())
        h.update(np.float64(self.unit_distance).tobytes())
        if self.gradient_opacity is not None:
            h.update(b"gradient_opacity")
            h.update(self.gradient_opacity.tobytes())
        return h.hexdigest()


    def table(self, domain=None, size=TABLE_SIZE):
        """Bake the RGBA curve into a uniform float32 table (warpvol's own kernels evaluate the control
        points exactly instead: ``warpvol.renderers.scene_params.tf_params``).

        Parameters
        ----------
        domain : (float, float), optional
            Scalar interval the table spans (default the control-point range, widened by one
            unit if it is a single point). Lookups clamp to it, which is exact outside the
            control points because the curve is constant there.
        size : int
            Number of entries (>= 2).

        Returns
        -------
        table : ndarray, shape (size, 4), float32
        lo, hi : float
            The domain.
        """
        lo, hi = self.scalar_range if domain is None else map(float, domain)
        if hi <= lo:
            hi = lo + 1.0
        s = np.linspace(lo, hi, size)
        return self(s).astype(np.float32), lo, hi

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def from_colormap(cls, cmap, opacity="linear", range=(0.0, 1.0), *, unit_distance=1.0, samples=64,
                      gradient_opacity=None):
        """Colours from a matplotlib colormap, opacity from points or a named shape.

        Parameters
        ----------
        cmap : str or matplotlib.colors.Colormap
            Any matplotlib colormap (``"viridis"``, ``"gray"``, ``"magma_r"`` ...). Its colours are
            used unchanged, so an opaque region shows the colour matplotlib shows.
        opacity : sequence of (scalar, a) or str
            Opacity control points in scalar units, or one of ``"linear"``, ``"linear_r"``,
            ``"sigmoid"``, ``"flat"`` spread over ``range``.
        range : (float, float)
            Scalar interval that the colormap spans.
        unit_distance : float, optional
            World distance over which opacity ``a`` accumulates (default 1).
        samples : int
            Number of colormap samples (control points) across ``range``, >= 2 (default 64).
        gradient_opacity : sequence of (g, factor), optional
            As for :class:`TransferFunction` (default None).

        Returns
        -------
        TransferFunction
        """
        import matplotlib

        lo, hi = (_validate.real_number("range[0]", range[0]), _validate.real_number("range[1]", range[1]))
        if hi <= lo:
            raise ValueError(f"range must have range[0] < range[1], got {tuple(range)}")
        samples = _validate.integer("samples", samples, low=2)
        if isinstance(cmap, str):
            try:
                cmap = matplotlib.colormaps[cmap]
            except KeyError:
                raise ValueError(f"unknown colormap {cmap!r}; see matplotlib.colormaps for valid names") from None
        xs = np.linspace(lo, hi, samples)
        if isinstance(opacity, str):
            shape = _validate.choice("opacity", opacity, _OPACITY_SHAPES)
            a = _OPACITY_SHAPES[shape]((xs - lo) / (hi - lo))
        else:
            op = np.asarray(opacity, dtype=np.float64)
            if op.ndim != 2 or op.shape[1] != 2 or len(op) < 1:
                raise ValueError("opacity must be a sequence of (scalar, a) pairs or a shape name")
            if np.any(np.diff(op[:, 0]) < 0):
                raise ValueError("opacity points must be sorted by scalar")
            xs = np.union1d(xs, op[:, 0])
            a = np.interp(xs, op[:, 0], op[:, 1])
        rgb = np.asarray(cmap(np.clip((xs - lo) / (hi - lo), 0.0, 1.0)), dtype=np.float64)[:, :3]
        pts = np.column_stack([xs, rgb, a])
        return cls(pts, unit_distance=unit_distance, gradient_opacity=gradient_opacity)

    @classmethod
    def presets(cls):
        """Names of the bundled presets (``warpvol/scene/presets/*.json``, package data)."""
        return sorted(p.stem for p in _preset_dir().glob("*.json"))

    @classmethod
    def preset(cls, name, range=(0.0, 1.0), *, unit_distance=None):
        """A bundled preset stretched over the scalar interval ``range``.

        Presets store their control points over [0, 1]; ``range`` maps that to scalar units
        (e.g. ``vol.scalar_range``). ``unit_distance`` (world units) defaults to the value stored
        in the preset file. A preset's optional ``"gradient_opacity"`` (g per world unit over the
        [0, 1] scalar axis) is stretched with it: g times ``range[1] - range[0]``. ``TransferFunction.presets()`` lists the names.

        Parameters
        ----------
        name : str
            A preset name, one of :meth:`presets`.
        range : (float, float), optional
            Finite scalar interval with ``range[0] < range[1]`` (default ``(0, 1)``).
        unit_distance : float, optional
            World units; default the preset's own (1 where the file has none).

        Returns
        -------
        TransferFunction
        """
        names = cls.presets()
        _validate.choice("preset", name, names)
        spec = json.loads((_preset_dir() / f"{name}.json").read_text())
        lo, hi = float(range[0]), float(range[1])
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
            raise ValueError(f"range must be finite with range[0] < range[1], got {tuple(range)}")
        pts = np.array(spec["points"], dtype=np.float64)
        pts[:, 0] = lo + pts[:, 0] * (hi - lo)
        ud = spec.get("unit_distance", 1.0) if unit_distance is None else unit_distance
        go = spec.get("gradient_opacity")
        if go is not None:
            go = np.array(go, dtype=np.float64) * np.array([hi - lo, 1.0])
        return cls(pts, unit_distance=ud, gradient_opacity=go)

    # --- display --------------------------------------------------------------------------
    def plot(self, ax=None, samples=512):
        """Draw opacity with the colour as a strip beneath it (matplotlib, imported lazily).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw (default a new 6 x 2.5 inch figure).
        samples : int, optional
            Scalars sampled across the control-point range (default 512).

        Returns
        -------
        matplotlib.axes.Axes
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 2.5))
        lo, hi = self.scalar_range
        if hi <= lo:
            hi = lo + 1.0
        s = np.linspace(lo, hi, samples)
        rgba = self(s)
        ax.plot(s, rgba[:, 3], color="k", lw=1.5, label="opacity a")
        ax.imshow(rgba[None, :, :3], extent=(lo, hi, -0.12, -0.02), aspect="auto")
        ax.set_ylim(-0.14, 1.05)
        ax.set_xlim(lo, hi)
        ax.set_xlabel("scalar")
        ax.set_ylabel(f"opacity per {self.unit_distance:g} units")
        return ax

    def __repr__(self):
        lo, hi = self.scalar_range
        go = "" if self.gradient_opacity is None else f", gradient_opacity={len(self.gradient_opacity)} points"
        return (f"TransferFunction({len(self.points)} points over [{lo:g}, {hi:g}], "
                f"unit_distance={self.unit_distance:g}{go})")


def _gradient_points(gradient_opacity):
    """``gradient_opacity`` checked: None, or a read-only float64 (n, 2) array of (g, factor)."""
    if gradient_opacity is None:
        return None
    try:
        go = np.array(gradient_opacity, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("gradient_opacity must be None or a sequence of (g, factor) pairs of real numbers") from None
    if go.ndim != 2 or go.shape[1] != 2 or go.shape[0] < 1:
        raise ValueError(f"gradient_opacity must have shape (n, 2) with n >= 1: (g, factor); got shape {go.shape}")
    if not np.all(np.isfinite(go)):
        raise ValueError("gradient_opacity must be finite (no NaN or Inf)")
    if np.any(go[:, 0] < 0) or np.any(go[:, 0] > MAX_SCALAR):
        raise ValueError(f"gradient_opacity: every gradient magnitude g must lie in [0, {MAX_SCALAR:.4g}] (float32)")
    if np.any(np.diff(go[:, 0]) <= 0):
        raise ValueError("gradient_opacity: the gradient magnitudes g must be strictly increasing")
    if np.any(go[:, 1] < 0) or np.any(go[:, 1] > 1):
        raise ValueError("gradient_opacity: every factor must lie in [0, 1]")
    go.setflags(write=False)
    return go
