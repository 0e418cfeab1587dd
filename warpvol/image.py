"""The rendered image: premultiplied RGBA plus the per-model extras (scalar, depth) and a report."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .transfer import linear_to_srgb

__all__ = ["Image"]


class Image:
    """Result of a render.

    Attributes
    ----------
    rgba : ndarray, shape (H, W, 4), float32
        Premultiplied linear colour and accumulated opacity; row 0 is the top.
    scalar : ndarray, shape (H, W), float32, or None
        The projected scalar for ``mip`` / ``minip`` / ``average`` (NaN where the ray misses).
    depth : ndarray, shape (H, W), float32, or None
        Distance from the ray origin to the first hit for ``model="isosurface"`` (inf = miss).
    info : dict
        Method, options actually used, seconds, samples taken, threads, ...
    """

    def __init__(self, rgba, scalar=None, depth=None, info=None):
        rgba = np.asarray(rgba, dtype=np.float32)
        if rgba.ndim != 3 or rgba.shape[2] != 4:
            raise ValueError(f"rgba must have shape (H, W, 4), got {rgba.shape}")
        self.rgba = rgba
        self.scalar = None if scalar is None else np.asarray(scalar, dtype=np.float32)
        self.depth = None if depth is None else np.asarray(depth, dtype=np.float32)
        self.info = dict(info or {})

    @property
    def shape(self):
        """``(height, width)``."""
        return self.rgba.shape[:2]

    @property
    def color(self):
        """Premultiplied RGB, (H, W, 3)."""
        return self.rgba[..., :3]

    @property
    def alpha(self):
        """Accumulated opacity, (H, W)."""
        return self.rgba[..., 3]

    def over(self, background=(1.0, 1.0, 1.0)):
        """Linear RGB composited over a constant background: ``C + (1 - A) * bg`` (float64)."""
        bg = np.asarray(background, dtype=np.float64).reshape(1, 1, 3)
        return self.rgba[..., :3].astype(np.float64) + (1.0 - self.rgba[..., 3:4].astype(np.float64)) * bg

    def to_uint8(self, background=(1.0, 1.0, 1.0), srgb=True):
        """8-bit image for display.

        Parameters
        ----------
        background : sequence of 3 float or None
            Linear RGB to composite over, giving (H, W, 3). ``None`` keeps alpha and returns
            straight (un-premultiplied) RGBA, (H, W, 4).
        srgb : bool
            Encode linear colour to sRGB (default), as displays expect.
        """
        if background is None:
            a = self.rgba[..., 3:4].astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                rgb = np.where(a > 0, self.rgba[..., :3] / np.maximum(a, 1e-12), 0.0)
            rgb = linear_to_srgb(rgb) if srgb else np.clip(rgb, 0, 1)
            out = np.concatenate([rgb, np.clip(a, 0, 1)], axis=-1)
        else:
            rgb = self.over(background)
            out = linear_to_srgb(rgb) if srgb else np.clip(rgb, 0, 1)
        return np.round(out * 255.0).astype(np.uint8)

    def save(self, path, background=(1.0, 1.0, 1.0), srgb=True):
        """Write a PNG (or any format matplotlib's ``imsave`` knows) of ``to_uint8``."""
        import matplotlib.image

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        matplotlib.image.imsave(path, self.to_uint8(background=background, srgb=srgb))
        return path

    def __repr__(self):
        h, w = self.shape
        extra = [n for n in ("scalar", "depth") if getattr(self, n) is not None]
        return (f"Image({w}x{h}, method={self.info.get('method')!r}, model={self.info.get('model')!r}"
                + (f", with {'+'.join(extra)}" if extra else "") + ")")
