"""Image error metrics for scoring a render against a reference.

Every metric takes two images of the same shape: :class:`warpvol.Image` objects (their ``rgba``
is used) or arrays ((H, W), (H, W, 3), (H, W, 4), or any shape for the pointwise ones), compared in
float64.

NaN and infinity
----------------
``img.scalar`` is NaN where a ray misses and ``img.depth`` is ``inf`` there, so the pointwise
metrics (:func:`max_abs`, :func:`rmse`, :func:`psnr`, :func:`error_map`) treat a value equal to
itself as agreement: two NaNs, or two infinities of the same sign, have difference 0. A NaN or
infinity in only one image is an infinite difference (so ``rmse = max_abs = inf`` and
``psnr = -inf``), never a silent NaN. :func:`ssim` replaces positions that are non-finite in *both*
images by 0 in both and raises ``ValueError`` when only one is non-finite.
"""

from __future__ import annotations

import numpy as np

from .. import _validate
from ..scene.image import Image

__all__ = ["rmse", "psnr", "ssim", "max_abs", "error_map", "convergence_order", "difference"]


def _array(x, name):
    if isinstance(x, Image):
        return x.rgba.astype(np.float64)
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a warpvol.Image or a real array, got {type(x).__name__}") from None
    return arr


def _pair(a, b):
    a, b = _array(a, "a"), _array(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same shape, got {a.shape} and {b.shape}")
    if a.size == 0:
        raise ValueError("a and b are empty")
    return a, b


def difference(a, b):
    """Pointwise ``|a - b|`` with equal non-finite values counted as 0 and a lone NaN / inf as inf.

    Parameters
    ----------
    a, b : Image or array_like, same shape

    Returns
    -------
    ndarray
        Non-negative float64 of the common shape.
    """
    a, b = _pair(a, b)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.abs(a - b)
    d = np.where(same, 0.0, d)
    return np.where(np.isnan(d), np.inf, d)


def max_abs(a, b):
    """Largest absolute difference ``max |a - b|`` (float).

    Parameters
    ----------
    a, b : Image or array_like, same shape
        The two results (an ``Image`` counts by its ``rgba``); equal non-finite values agree.
    """
    return float(difference(a, b).max())


def rmse(a, b):
    """Root-mean-square error ``sqrt(mean((a - b)^2))`` over every element (float).

    Parameters
    ----------
    a, b : Image or array_like, same shape
        The two results (an ``Image`` counts by its ``rgba``); equal non-finite values agree.
    """
    d = difference(a, b)
    with np.errstate(over="ignore"):
        return float(np.sqrt(np.mean(d * d)))


def psnr(a, b, data_range=1.0):
    """Peak signal-to-noise ratio in dB, ``10 log10(data_range^2 / MSE)``.

    Parameters
    ----------
    a, b : Image or array_like
    data_range : float
        The peak value (1 for colours in [0, 1]).

    Returns
    -------
    float
        ``inf`` for identical images, ``-inf`` when some difference is infinite.
    """
    data_range = _validate.real_number("data_range", data_range, low=0.0, low_open=True)
    d = difference(a, b)
    with np.errstate(over="ignore"):
        mse = float(np.mean(d * d))
    if mse == 0.0:
        return float("inf")
    if not np.isfinite(mse):
        return float("-inf")
    return float(10.0 * np.log10(data_range * data_range / mse))


def ssim(a, b, data_range=1.0, **kwargs):
    """Structural similarity (Wang et al. 2004) via ``skimage.metrics.structural_similarity``.

    Parameters
    ----------
    a, b : Image or array_like, shape (H, W), (H, W, 3) or (H, W, 4)
        Colour images use ``channel_axis=-1`` (the mean SSIM over channels).
    data_range : float
        Passed to scikit-image.
    **kwargs
        More ``structural_similarity`` options (``gaussian_weights``, ``win_size`` ...). The default
        window is 7, shrunk to the largest odd size that fits images smaller than 7 pixels.

    Returns
    -------
    float
        Mean SSIM in [-1, 1].
    """
    from skimage.metrics import structural_similarity

    data_range = _validate.real_number("data_range", data_range, low=0.0, low_open=True)
    a, b = _pair(a, b)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (1, 3, 4)):
        raise ValueError(f"ssim needs (H, W) or (H, W, C) images with C in 1, 3, 4; got shape {a.shape}")
    fa, fb = np.isfinite(a), np.isfinite(b)
    if np.any(fa != fb):
        raise ValueError("a and b have non-finite values (NaN / inf) at different positions")
    a = np.where(fa, a, 0.0)
    b = np.where(fb, b, 0.0)
    if "win_size" not in kwargs:
        side = min(a.shape[0], a.shape[1])
        win = min(7, side if side % 2 == 1 else side - 1)
        if win < 3:
            raise ValueError(f"ssim needs images of at least 3 x 3 pixels, got {a.shape[:2]}")
        kwargs["win_size"] = win
    channel_axis = -1 if a.ndim == 3 else None
    return float(structural_similarity(a, b, data_range=data_range, channel_axis=channel_axis, **kwargs))


def error_map(a, b):
    """Per-pixel error: the max over channels of ``|a - b|``, shape (H, W).

    Parameters
    ----------
    a, b : Image or array_like, shape (H, W) or (H, W, C)

    Returns
    -------
    ndarray, shape (H, W), float64
    """
    d = difference(a, b)
    if d.ndim == 2:
        return d
    if d.ndim == 3:
        return d.max(axis=2)
    raise ValueError(f"error_map needs (H, W) or (H, W, C) images, got shape {d.shape}")


def convergence_order(steps, errors):
    """Observed order ``p`` of ``error ~ K step^p``: least-squares slope of ``log(error)`` on ``log(step)``.

    Parameters
    ----------
    steps, errors : sequence of float
        At least two pairs, all > 0 and finite, with at least two distinct steps.

    Returns
    -------
    float
        The slope ``p`` (2 for a second-order method).
    """
    s = np.asarray(steps, dtype=np.float64).ravel()
    e = np.asarray(errors, dtype=np.float64).ravel()
    if s.shape != e.shape or s.size < 2:
        raise ValueError("steps and errors need the same length, at least 2")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(e))) or np.any(s <= 0) or np.any(e <= 0):
        raise ValueError("steps and errors must be finite and > 0")
    x, y = np.log(s), np.log(e)
    if np.ptp(x) == 0:
        raise ValueError("steps must not all be equal")
    xm = x - x.mean()
    return float(np.sum(xm * (y - y.mean())) / np.sum(xm * xm))
