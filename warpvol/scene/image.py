"""The rendered image: premultiplied RGBA plus the per-model extras (scalar, depth) and a report."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .. import _validate
from .color import DEFAULT_COLOR_SPACE, from_display, to_display

__all__ = ["Image"]


class Image:
    """Result of a render.

    Parameters
    ----------
    rgba : array_like, shape (H, W, 4)
        Premultiplied colour and opacity, row 0 at the top (stored as float32).
    scalar : array_like, shape (H, W), optional
        The projected scalar of a projection model (stored as float32); default ``None``.
    depth : array_like, shape (H, W), optional
        The hit distance of an isosurface or mesh render (stored as float32); default ``None``.
    info : dict, optional
        The render's report (copied); default empty.

    Attributes
    ----------
    rgba : ndarray, shape (H, W, 4), float32
        Premultiplied colour and accumulated opacity; row 0 is the top. The colour is in the image's
        :attr:`color_space`: display values by default, linear light with ``color_space="linear"``.
    scalar : ndarray, shape (H, W), float32, or None
        The projected scalar for ``mip`` / ``minip`` / ``average`` (NaN where the ray misses the
        volume or finds no material).
    depth : ndarray, shape (H, W), float32, or None
        Distance from the ray origin to the first hit for ``model="isosurface"`` (inf = miss).
    info : dict
        Method, options actually used, ``color_space``, seconds, samples taken, threads, ...
    """

    def __init__(self, rgba, scalar=None, depth=None, info=None):
        rgba = np.asarray(rgba, dtype=np.float32)
        if rgba.ndim != 3 or rgba.shape[2] != 4:
            raise ValueError(f"rgba must have shape (H, W, 4), got {rgba.shape}")
        self.rgba = rgba
        self.scalar = None if scalar is None else np.asarray(scalar, dtype=np.float32)
        self.depth = None if depth is None else np.asarray(depth, dtype=np.float32)
        self.info = dict(info or {})

    def backward(self, weights, *, camera=True, volume=True):
        """Gradients of ``L = sum(weights * self.rgba)`` for an image rendered with
        ``wv.render(..., method="raycast", requires_grad=True)``.

        Exact for the image the forward pass made (the same segments, samples and classification),
        by hand-written adjoint kernels that re-march every ray (memory O(pixels + parameters);
        Weiss & Westermann, "Differentiable direct volume rendering", IEEE TVCG 2021). Bit-identical
        for any ``threads``. ``warpvol.renderers.raycast_adjoint`` lists what is supported.

        Parameters
        ----------
        weights : array_like, shape (H, W, 4)
            ``dL / d rgba``, finite; another shape is a ``ValueError``.
        camera : bool, optional
            Also compute ``.camera`` (default ``True``); ``False`` skips its per-sample work
            (``.camera`` is then ``None``; the other gradients are bit-identical).
        volume : bool, optional
            Also compute ``.volume`` (default ``True``); ``False`` skips the scatter to the voxels and
            its volume-sized buffers (``.volume`` is then ``None``; the other gradients are
            bit-identical): a TF fit needs neither this nor ``camera``.

        Returns
        -------
        Gradients
            ``.tf`` ``(n_points, 4)``: ``dL/d (r, g, b, a)`` of every TF control point;
            ``.tf_positions`` ``(n_points,)``: ``dL/d`` scalar position of every control point;
            ``.volume`` ``(nz, ny, nx)``: ``dL/d`` voxel value; ``.camera`` ``(3,)``: ``dL/d`` camera
            position (x, y, z) with the focal point fixed (``None`` for ``interpolation="nearest"``).

        Raises
        ------
        ValueError
            Without ``requires_grad=True``, or for weights of the wrong shape.
        RuntimeError
            On a second call (the state is freed by the first).
        """
        fn = getattr(self, "_backward", None)
        if fn is None:
            raise ValueError("img.backward needs an image rendered with wv.render(..., method='raycast', "
                             "requires_grad=True)")
        return fn(weights, camera=camera, volume=volume)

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

    @property
    def color_space(self):
        """``"display"`` or ``"linear"``: the values ``rgba`` holds (``info["color_space"]``)."""
        return self.info.get("color_space", DEFAULT_COLOR_SPACE)

    def over(self, background=(1.0, 1.0, 1.0)):
        """The colour composited over a constant background, ``C + (1 - A) * bg`` (float64, H x W x 3).

        ``background`` is a display colour; for a ``linear`` image it is decoded first, so the result
        stays in the image's colour space (:attr:`color_space`).

        Parameters
        ----------
        background : sequence of 3 float, optional
            Display RGB in [0, 1] (default white).

        Returns
        -------
        ndarray, shape (H, W, 3), float64
        """
        return self._over(background, self.color_space)

    def _over(self, background, space):
        bg = from_display(np.asarray(background, dtype=np.float64).reshape(1, 1, 3), space)
        return self.rgba[..., :3].astype(np.float64) + (1.0 - self.rgba[..., 3:4].astype(np.float64)) * bg

    def to_uint8(self, background=(1.0, 1.0, 1.0), srgb=None):
        """8-bit image for display.

        A ``display`` image (the default, see ``docs/conventions.md``) is blended over the background
        and quantized; a ``linear`` one is blended in linear light and encoded to sRGB.

        Parameters
        ----------
        background : sequence of 3 float or None
            Display RGB to composite over, giving (H, W, 3). ``None`` keeps alpha and returns
            straight (un-premultiplied) RGBA, (H, W, 4).
        srgb : bool, optional
            Deprecated: the encoding follows ``info["color_space"]``. ``True`` / ``False`` still force
            the sRGB encoding on / off for this release, with a ``DeprecationWarning``.

        Returns
        -------
        ndarray of uint8, shape (H, W, 3) or (H, W, 4)
        """
        return self._to_uint8(background, self._output_space(srgb))

    def _to_uint8(self, background, space):
        if background is None:
            a = self.rgba[..., 3:4].astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                rgb = np.where(a > 0, self.rgba[..., :3] / np.maximum(a, 1e-12), 0.0)
            out = np.concatenate([to_display(rgb, space), np.clip(a, 0, 1)], axis=-1)
        else:
            out = to_display(self._over(background, space), space)
        return np.round(out * 255.0).astype(np.uint8)

    def save(self, path, background=(1.0, 1.0, 1.0), srgb=None):
        """Write a PNG (or any format matplotlib's ``imsave`` knows) of :meth:`to_uint8`.

        A ``.png`` is written with the standard library's ``zlib`` (no PIL or matplotlib import:
        ``warpvol render`` starts faster) as 8-bit RGBA, alpha 255 where a background was given: the
        pixels, mode and 100 dpi matplotlib's ``imsave`` wrote before; other extensions go through
        ``imsave``. ``srgb`` is
        deprecated as in :meth:`to_uint8`. Returns the ``Path`` written.

        Parameters
        ----------
        path : str or os.PathLike
            The file; its extension picks the format, and missing parent directories are created.
        background : sequence of 3 float or None, optional
            As for :meth:`to_uint8` (default white; ``None`` writes RGBA with straight alpha).
        srgb : bool, optional
            Deprecated, as for :meth:`to_uint8`.

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pixels = self._to_uint8(background, self._output_space(srgb))
        if path.suffix.lower() == ".png":
            _write_png(path, pixels)
        else:
            import matplotlib.image

            matplotlib.image.imsave(path, pixels)
        return path

    def _output_space(self, srgb):
        """The space ``to_uint8`` / ``save`` encode from: :attr:`color_space`, or the deprecated
        ``srgb`` flag's choice (warning at the caller of the public method)."""
        if srgb is None:
            return self.color_space
        warnings.warn("to_uint8(srgb=...) and save(srgb=...) are deprecated: the encoding follows "
                      "img.info['color_space'] (render with color_space='linear' to encode to sRGB)",
                      DeprecationWarning, stacklevel=3)
        return "linear" if _validate.boolean("srgb", srgb) else "display"

    def __repr__(self):
        h, w = self.shape
        extra = [n for n in ("scalar", "depth") if getattr(self, n) is not None]
        return (f"Image({w}x{h}, method={self.info.get('method')!r}, model={self.info.get('model')!r}"
                + (f", with {'+'.join(extra)}" if extra else "") + ")")


def _write_png(path, pixels):
    """``pixels`` (H, W, 3 or 4) uint8 as an 8-bit RGBA PNG (RGB gets alpha 255), 100 dpi, with the
    standard library's ``zlib`` (no PIL or matplotlib import: ``warpvol render`` starts faster).

    The chunks are those PIL and ``matplotlib.image.imsave`` wrote: ``IHDR`` (colour type 6, no
    interlace), ``pHYs`` (3937 pixels per metre), ``tEXt`` ``Software``, one ``IDAT`` (zlib level 6) and
    ``IEND``. Every row carries PNG filter 2 ("Up": the byte minus the one above, modulo 256; the first
    row's "above" is zeros), which a decoder undoes exactly, so the pixels read back are ``pixels``.
    """
    import struct
    import zlib

    if pixels.shape[-1] == 3:
        pixels = np.concatenate([pixels, np.full(pixels.shape[:-1] + (1,), 255, np.uint8)], axis=-1)
    h, w = pixels.shape[:2]
    rows = np.ascontiguousarray(pixels, dtype=np.uint8).reshape(h, 4 * w)
    filtered = np.empty((h, 4 * w + 1), np.uint8)
    filtered[:, 0] = 2  # "Up"
    filtered[:, 1:] = rows
    filtered[1:, 1:] -= rows[:-1]  # uint8 arithmetic wraps modulo 256, as the filter is defined

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    png = b"".join([b"\x89PNG\r\n\x1a\n",
                    chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),
                    chunk(b"pHYs", struct.pack(">IIB", 3937, 3937, 1)),  # 100 dpi, as PIL writes it
                    chunk(b"tEXt", b"Software\x00warpvol"),
                    chunk(b"IDAT", zlib.compress(filtered.tobytes(), 6)),
                    chunk(b"IEND", b"")])
    Path(path).write_bytes(png)