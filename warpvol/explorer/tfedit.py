"""The explorer's transfer-function editor model: opacity control points over a colour source.

The page edits opacity control points ``(s, a)`` in scalar units over the volume's histogram
(drag to move, click to add, select and delete to remove). The colour comes from a colour source:
a bundled preset's own colour curve, or a matplotlib colormap stretched over the data range.
:meth:`TFEditor.transfer_function` samples the colour source at 64 scalars across the range and
at every opacity point, and interpolates the opacity linearly between the points (clamped
outside them, as :class:`~warpvol.TransferFunction` does):

.. math:: a(s) = a_i + (a_{i+1} - a_i)\\,\\frac{s - s_i}{s_{i+1} - s_i}, \\quad s_i \\le s \\le s_{i+1}.

Nothing here imports panel; :mod:`warpvol.explorer.app` draws it with bokeh.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TFEditor", "COLORMAPS", "histogram"]

#: Colormaps offered on the page (any matplotlib name works through the API).
COLORMAPS = ("gray", "bone", "viridis", "magma", "inferno", "plasma", "cividis", "hot", "coolwarm", "turbo")

#: Colour samples across the range when the TF is built.
COLOR_SAMPLES = 64


def histogram(vol, bins=64):
    """Voxel counts of the finite scalars over ``bins`` equal bins of the data range.

    Parameters
    ----------
    vol : Volume
        The volume (NaN voxels, "no material", are left out).
    bins : int, optional
        Number of bins (default 64).

    Returns
    -------
    edges : ndarray, shape (bins + 1,)
        Bin edges in scalar units.
    counts : ndarray, shape (bins,)
        Voxels per bin.
    """
    s = np.asarray(vol.data, dtype=np.float64)
    s = s[np.isfinite(s)]
    lo, hi = _range(vol)
    counts, edges = np.histogram(s, bins=int(bins), range=(lo, hi))
    return edges, counts


def _range(vol):
    lo, hi = vol.scalar_range
    return (float(lo), float(hi)) if hi > lo else (float(lo), float(lo) + 1.0)


class TFEditor:
    """Opacity control points and a colour source, turned into a :class:`~warpvol.TransferFunction`.

    Parameters
    ----------
    vol : Volume
        The volume: its data range is the editor's scalar axis.
    preset : str, optional
        A bundled preset to start from (default ``"grayscale"``).

    Attributes
    ----------
    points : list of (float, float)
        Opacity control points ``(s, a)``, sorted by ``s``, ``a`` in [0, 1].
    source : str
        ``"preset:NAME"`` or ``"cmap:NAME"``.
    unit_distance : float
        The TF's unit distance (a preset's own).
    """

    def __init__(self, vol, preset="grayscale"):
        self.range = _range(vol)
        self.set_preset(preset)

    def set_preset(self, name):
        """Take a bundled preset's opacity points, colours and unit distance.

        Parameters
        ----------
        name : str
            One of ``TransferFunction.presets()`` (else a ``ValueError`` listing them).
        """
        from ..scene.transfer import TransferFunction

        tf = TransferFunction.preset(name, range=self.range)
        self._preset_tf = tf
        self.source = f"preset:{name}"
        self.unit_distance = tf.unit_distance
        self.points = [(float(p[0]), float(p[4])) for p in tf.points]
        self._dedupe()

    def set_colormap(self, name):
        """Colour from the matplotlib colormap ``name`` over the range; the opacity points stay.

        Parameters
        ----------
        name : str
            A matplotlib colormap name (else a ``ValueError``).
        """
        import matplotlib

        if name not in matplotlib.colormaps:
            raise ValueError(f"unknown colormap {name!r}; for example: {', '.join(COLORMAPS)}")
        self.source = f"cmap:{name}"

    def set_points(self, s, a):
        """Replace the opacity points (the page's point source after a drag, click or delete).

        Parameters
        ----------
        s, a : sequence of float
            Scalars and opacities of the points, any order; scalars are clamped to the range and
            opacities to [0, 1] (a dragged point may leave the plot).
        """
        s = np.asarray(s, dtype=np.float64).ravel()
        a = np.asarray(a, dtype=np.float64).ravel()
        if s.shape != a.shape:
            raise ValueError(f"s and a must have the same length, got {s.size} and {a.size}")
        keep = np.isfinite(s) & np.isfinite(a)
        if not np.any(keep):
            raise ValueError("the transfer function needs at least one control point")
        s = np.clip(s[keep], *self.range)
        a = np.clip(a[keep], 0.0, 1.0)
        order = np.argsort(s, kind="stable")
        self.points = [(float(x), float(y)) for x, y in zip(s[order], a[order])]
        self._dedupe()

    def _dedupe(self):
        """Equal scalars (a preset's step, two points dragged together) keep the last opacity."""
        out = {}
        for s, a in self.points:
            out[s] = a
        self.points = sorted(out.items())

    def colors(self, s):
        """RGB of the colour source at scalars ``s``, shape (n, 3).

        Parameters
        ----------
        s : array_like, shape (n,)
            Scalars (clamped to the range by a colormap, to the end points by a preset).
        """
        s = np.asarray(s, dtype=np.float64)
        kind, name = self.source.split(":", 1)
        if kind == "cmap":
            import matplotlib

            lo, hi = self.range
            return np.asarray(matplotlib.colormaps[name](np.clip((s - lo) / (hi - lo), 0, 1)))[:, :3]
        p = self._preset_tf.points
        return np.column_stack([np.interp(s, p[:, 0], p[:, c]) for c in (1, 2, 3)])

    def transfer_function(self):
        """The edited TF: colour samples and opacity points merged, opacity interpolated between points.

        Returns
        -------
        TransferFunction
            The same object while the points, colour source and unit distance stay (a drag's
            requests build no new one).
        """
        from ..scene.transfer import TransferFunction

        state = (tuple(self.points), self.source, self.unit_distance)
        cached = getattr(self, "_built", None)
        if cached is not None and cached[0] == state:
            return cached[1]
        ps = np.array([p[0] for p in self.points])
        pa = np.array([p[1] for p in self.points])
        xs = np.union1d(np.linspace(*self.range, COLOR_SAMPLES), ps)
        a = np.interp(xs, ps, pa)
        tf = TransferFunction(np.column_stack([xs, self.colors(xs), a]), unit_distance=self.unit_distance)
        self._built = (state, tf)
        return tf
