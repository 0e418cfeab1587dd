"""``wv.inverse.best_viewpoint``: the orbit view that shows most, by gradient ascent on the image entropy.

Options
-------
objective : {"entropy", "opacity_entropy"}
    ``"entropy"`` (default): the mean of the normalised entropies of the four premultiplied channels
    ``r, g, b, a``; ``"opacity_entropy"``: that of ``a`` alone (see :func:`image_entropy`).
"""

from __future__ import annotations

import numpy as np

from .. import _validate
from ..scene.camera import Camera
from ..scene.transfer import TransferFunction
from .optimize import InverseResult, minimize

#: ``objective=`` values: the channels of ``img.rgba`` whose entropies are averaged.
OBJECTIVES = {"entropy": (0, 1, 2, 3), "opacity_entropy": (3,)}
#: The per-pixel floor ``eps`` of :func:`image_entropy` (keeps ``ln p`` and its gradient finite).
EPS = 1e-6
#: Elevation bounds of the search in degrees (``Camera.orbit`` with a fixed ``view_up`` is singular at +-90).
ELEVATION_LIMIT = 85.0


def image_entropy(rgba, objective="entropy", *, gradient=False):
    """The differentiable image entropy that :func:`best_viewpoint` maximises.

    Per channel ``k`` of the premultiplied image ``I`` (``N`` pixels), the pixels' share of the
    channel's total, floored by ``eps = EPS`` so every share is positive,

    .. math:: p_{i,k} = \\frac{I_{i,k} + \\epsilon}{\\sum_j (I_{j,k} + \\epsilon)}, \\qquad
              H_k = -\\frac{1}{\\ln N} \\sum_i p_{i,k} \\ln p_{i,k} \\in [0, 1],

    and ``H`` the mean of ``H_k`` over the objective's channels (``r, g, b, a`` for ``"entropy"``,
    ``a`` for ``"opacity_entropy"``). ``H`` is 1 when the channel is spread evenly over all pixels and
    0 when one pixel holds it all. Unlike the Shannon entropy of a luminance histogram (piecewise
    constant in the image), it is smooth in every pixel:
    ``dH_k / dI_{m,k} = -(ln p_{m,k} + H_k ln N) / (S_k ln N)``, ``S_k = sum_j (I_{j,k} + eps)``. The
    per-pixel distribution entropy of Ji & Shen ("Dynamic view selection for time-varying volumes",
    IEEE TVCG 2006) as made differentiable by Weiss & Westermann ("Differentiable direct volume
    rendering", IEEE TVCG 2021, viewpoint selection, their Fig. 5).

    Parameters
    ----------
    rgba : array_like, shape (H, W, 4)
        A premultiplied image (``img.rgba``), finite and >= 0.
    objective : {"entropy", "opacity_entropy"}
        Which channels are averaged.
    gradient : bool
        Also return ``dH / d rgba`` (default False).

    Returns
    -------
    float or (float, ndarray (H, W, 4))
        ``H``, and with ``gradient=True`` its gradient (float64, 0 on the channels not used).
    """
    channels = OBJECTIVES[_validate.choice("objective", objective, tuple(OBJECTIVES))]
    img = np.asarray(rgba, dtype=np.float64)
    if img.ndim != 3 or img.shape[2] != 4:
        raise ValueError(f"rgba must have shape (H, W, 4), got {img.shape}")
    if not np.all(np.isfinite(img)) or img.min() < 0.0:
        raise ValueError("rgba must be finite and >= 0 (a premultiplied image)")
    n = img.shape[0] * img.shape[1]
    log_n = np.log(n) if n > 1 else 1.0
    total, grad = 0.0, np.zeros(img.shape)
    for k in channels:
        q = img[..., k] + EPS
        s = float(q.sum())
        p = q / s
        h = -float(np.sum(p * np.log(p)))
        total += h / log_n
        grad[..., k] = -(np.log(p) + h) / (s * log_n)
    total /= len(channels)
    grad /= len(channels)
    return (total, grad) if gradient else total


def orbit_jacobian(vol, azimuth, elevation, **orbit_kw):
    """``d position / d (azimuth, elevation)`` of ``Camera.orbit`` in world units per degree, (3, 2).

    ``position = c + d (sin az cos el, -cos az cos el, sin el)`` with the box centre ``c`` and the
    orbit distance ``d`` (independent of the angles), so
    ``d/d az = d (cos az cos el, sin az cos el, 0)``, ``d/d el = d (-sin az sin el, cos az sin el, cos el)``,
    times ``pi / 180``.

    Parameters
    ----------
    vol : Volume
        The orbited volume.
    azimuth, elevation : float
        Degrees (``Camera.orbit``'s).
    **orbit_kw
        The other ``Camera.orbit`` arguments (``width``, ``height``, ``zoom``, ``view_angle``, ...).
    """
    cam = Camera.orbit(vol, azimuth=azimuth, elevation=elevation, **orbit_kw)
    d = cam.distance
    az, el = np.radians(azimuth), np.radians(elevation)
    jac = np.array([[np.cos(az) * np.cos(el), -np.sin(az) * np.sin(el)],
                    [np.sin(az) * np.cos(el), np.cos(az) * np.sin(el)],
                    [0.0, np.cos(el)]])
    return d * np.radians(1.0) * jac


def viewpoint_entropy(vol, tf, azimuth, elevation, *, objective="entropy", orbit=None, **render_options):
    """``H`` of the view ``Camera.orbit(vol, azimuth, elevation, **orbit)`` and ``dH/d(azimuth, elevation)``
    per degree: ``img.backward(dH/d rgba).camera`` (``dH/d position``, focal point and ``view_up`` fixed)
    times :func:`orbit_jacobian`.

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        Its transfer function.
    azimuth, elevation : float
        The view, degrees.
    objective : {"entropy", "opacity_entropy"}
        See :func:`image_entropy`.
    orbit : dict, optional
        ``Camera.orbit`` arguments; ``view_up`` defaults to world ``(0, 0, 1)`` (fixed, so the camera
        depends on the angles only through its position).
    **render_options
        ``wv.render(method="raycast", requires_grad=True, ...)`` options.

    Returns
    -------
    (float, ndarray (2,))
        ``H`` and ``(dH/d azimuth, dH/d elevation)``.
    """
    from ..rendering import render

    orbit = _orbit_kw(orbit)
    cam = Camera.orbit(vol, azimuth=azimuth, elevation=elevation, **orbit)
    img = render(vol, tf, cam, method="raycast", requires_grad=True, **render_options)
    h, dh = image_entropy(img.rgba, objective, gradient=True)
    g = img.backward(dh, volume=False).camera
    if g is None:
        raise ValueError("best_viewpoint needs camera gradients: interpolation='trilinear' (not 'nearest')")
    return h, g @ orbit_jacobian(vol, azimuth, elevation, **orbit)


def best_viewpoint(vol, tf, objective="entropy", *, azimuth=30.0, elevation=20.0, max_iterations=50,
                   tolerance=1e-9, progress=True, orbit=None, **render_options):
    """The ``Camera.orbit`` view whose image entropy is largest, by L-BFGS-B on ``(azimuth, elevation)``.

    Maximises :func:`image_entropy` of ``wv.render(vol, tf, Camera.orbit(vol, azimuth=az,
    elevation=el, **orbit), method="raycast")`` over ``az`` and ``el in [-ELEVATION_LIMIT,
    ELEVATION_LIMIT]`` from the given start: the camera gradient ``g.camera`` (``dH/d`` eye
    position, focal point fixed) is chained to the angles analytically through the orbit
    (:func:`orbit_jacobian`). Weiss & Westermann, "Differentiable direct volume rendering", IEEE TVCG
    2021, viewpoint selection (Fig. 5). The entropy is not concave in the angles: this finds a local
    maximum near the start (try several starts for a global one).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        Its transfer function.
    objective : {"entropy", "opacity_entropy"}
        See :func:`image_entropy` (default ``"entropy"``).
    azimuth, elevation : float
        The start, degrees (defaults 30, 20).
    max_iterations : int
        At most this many L-BFGS-B iterations (default 50).
    tolerance : float
        scipy's ``ftol`` (default 1e-9).
    progress : bool
        Show a tqdm progress bar with the loss ``-H`` (default True).
    orbit : dict, optional
        ``Camera.orbit`` arguments (``width``, ``height`` default 64, ``zoom``, ``view_angle``,
        ``parallel_projection``, ``view_up``; ``view_up`` default ``(0, 0, 1)``, fixed).
    **render_options
        ``wv.render(method="raycast", requires_grad=True, ...)`` options (trilinear only: the camera
        gradient needs it).

    Returns
    -------
    InverseResult
        ``.camera`` (the best view found), ``.loss`` (``-H`` there), ``.loss_history`` (``-H`` per
        evaluation), ``.seconds``, ``.iterations``, ``.interrupted``, and ``.azimuth``,
        ``.elevation`` (degrees), ``.entropy`` (``H``).
    """
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tf must be a warpvol.TransferFunction, got {type(tf).__name__}")
    _validate.choice("objective", objective, tuple(OBJECTIVES))
    azimuth = _validate.real_number("azimuth", azimuth)
    elevation = _validate.real_number("elevation", elevation, low=-ELEVATION_LIMIT, high=ELEVATION_LIMIT)
    max_iterations = _validate.integer("max_iterations", max_iterations, low=1)
    tolerance = _validate.real_number("tolerance", tolerance, low=0.0)
    for name in ("requires_grad", "method"):
        if name in render_options:
            raise TypeError(f"best_viewpoint sets {name!r} itself")
    orbit = _orbit_kw(orbit)

    def fun(x):
        h, g = viewpoint_entropy(vol, tf, x[0], x[1], objective=objective, orbit=orbit, **render_options)
        return -h, -g

    x, loss, history, iterations, interrupted, seconds = minimize(
        fun, np.array([azimuth, elevation]), [(None, None), (-ELEVATION_LIMIT, ELEVATION_LIMIT)],
        max_iterations=max_iterations, tolerance=tolerance, progress=progress, desc="best_viewpoint")
    res = InverseResult(camera=Camera.orbit(vol, azimuth=x[0], elevation=x[1], **orbit), loss_history=history,
                        seconds=seconds, iterations=iterations, interrupted=interrupted, loss=loss)
    res.azimuth, res.elevation, res.entropy = float(x[0]), float(x[1]), -float(loss)
    return res


def _orbit_kw(orbit):
    kw = {"width": 64, "height": 64, "view_up": (0.0, 0.0, 1.0)}
    if orbit is not None:
        if not isinstance(orbit, dict):
            raise TypeError(f"orbit must be a dict of Camera.orbit arguments, got {type(orbit).__name__}")
        for name in ("azimuth", "elevation"):
            if name in orbit:
                raise TypeError(f"orbit must not contain {name!r}: pass it to best_viewpoint itself")
        kw.update(orbit)
    return kw
