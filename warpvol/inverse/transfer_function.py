"""``wv.inverse.fit_transfer_function``: the transfer function that made a set of rendered views.

Options
-------
fit_positions : bool
    Default ``False``: the control points' scalars are kept and their ``(r, g, b, a)`` fitted.
    ``True`` fits the scalars too, kept ordered by construction (see :func:`fit_transfer_function`).
precondition : bool
    Default ``True``: every parameter is rescaled by ``1 / sqrt(diag(J^T J))`` of the start, estimated
    from random probes of the adjoint (see :func:`fit_transfer_function`).
"""

from __future__ import annotations

import numpy as np

from .. import _validate
from ..scene.camera import Camera
from ..scene.image import Image
from ..scene.transfer import TransferFunction
from .optimize import InverseResult, minimize

#: ``fit_positions=True``: the smallest gap between neighbouring control points, as a fraction of
#: the position span (the TF's points and the volume's scalar range together).
MIN_GAP = 1e-3
#: ``precondition=True``: Rademacher probes per view for the ``diag(J^T J)`` estimate ...
PROBES = 2
#: ... and its floor, relative to the largest entry (so no parameter is stretched more than
#: ``1 / sqrt(PRECONDITION_FLOOR)`` ~ 32 times the best determined one).
PRECONDITION_FLOOR = 1e-3


def fit_transfer_function(vol, targets, cams, init_tf, *, fit_positions=False, precondition=True,
                          max_iterations=200, tolerance=1e-12, progress=True, **render_options):
    """Fit a TF's control points to target views (Weiss & Westermann, "Differentiable direct volume
    rendering", IEEE TVCG 2021: TF reconstruction).

    Minimises the mean squared error over the views' premultiplied RGBA,
    ``L = mean_v mean_pixels |render(vol, tf, cams[v]) - targets[v]|^2`` (mean over the four channels
    too), with the exact gradients of ``wv.render(..., requires_grad=True)`` and scipy's L-BFGS-B.

    Parameters are the points' ``(r, g, b, a)``, bounded to ``[0, 1]``, and with
    ``fit_positions=True`` their scalars ``s_0 <= ... <= s_{n-1}``, kept strictly ordered by the
    parameterisation ``s_0 = lo + D p_0``, ``s_i = s_{i-1} + D p_i`` (``i >= 1``) with bounds
    ``p_0 in [0, 1]`` and gaps ``p_i in [MIN_GAP, 1]``: ``lo, hi`` span the start's scalars and
    the volume's finite scalar range together, ``D = hi - lo``. The gradient is chained exactly:
    ``dL/dp_j = D sum_{i >= j} dL/ds_i`` (``g.tf_positions``). A point may leave ``[lo, hi]`` to the
    right (the TF is constant beyond its last point, so nothing changes there).

    ``precondition=True`` rescales every parameter ``x_k = c_k y_k`` (L-BFGS-B works on ``y``) with
    ``c_k = 1 / sqrt(max(d_k, PRECONDITION_FLOOR max d))``, normalised to ``min c = 1``, where
    ``d = diag(J^T J)`` of the image residuals at the start, the Hutchinson estimate
    ``d_k ~ mean_z (J^T z)_k^2`` over ``PROBES`` Rademacher images ``z`` per view (one adjoint pass
    each, a fixed seed): a point that few pixels see takes steps as long as one that many see. The
    positions keep ``c = 1`` (at a flat start ``dL/ds = 0``: their column of ``J`` says nothing). On
    the CT-head experiment (:func:`warpvol.studies.tf_recovery.ct_head_tf_recovery`, 4 views of
    24^2) it brought the image RMSE after 120 iterations from 3.7e-3 to 1.0e-3.

    Parameters
    ----------
    vol : Volume
        The volume.
    targets : sequence of Image or array_like (H, W, 4)
        One target image per camera (premultiplied RGBA, of that camera's size).
    cams : sequence of Camera
        The views.
    init_tf : TransferFunction
        The start: its ``unit_distance`` is kept, and its control-point scalars unless
        ``fit_positions``.
    fit_positions : bool
        Fit the control points' scalars too (default False).
    precondition : bool
        Rescale the parameters by the start's ``diag(J^T J)`` (default True).
    max_iterations : int
        At most this many L-BFGS-B iterations (default 200).
    tolerance : float
        scipy's ``ftol``: stop when an iteration lowers the loss by less than this relatively.
    progress : bool
        Show a tqdm progress bar with the loss (default True).
    **render_options
        Options of ``wv.render(method="raycast", requires_grad=True, ...)`` (``model``, ``step``,
        ``early_termination``, ``threads``, ...); the default ``early_termination`` is None.

    Returns
    -------
    InverseResult
        ``.tf`` (the best TF found), ``.loss``, ``.loss_history``, ``.seconds``, ``.iterations`` and
        ``.interrupted`` (Ctrl-C keeps the best evaluation so far).
    """
    from ..rendering import render

    if not isinstance(init_tf, TransferFunction) or type(init_tf) is not TransferFunction:
        raise TypeError(f"init_tf must be a warpvol.TransferFunction, got {type(init_tf).__name__}")
    cams = list(cams)
    targets = list(targets)
    if not cams or len(cams) != len(targets):
        raise ValueError(f"targets and cams must be non-empty and of the same length, got {len(targets)} targets "
                         f"and {len(cams)} cams")
    arrays = []
    for i, (target, cam) in enumerate(zip(targets, cams)):
        if not isinstance(cam, Camera):
            raise TypeError(f"cams[{i}] must be a warpvol.Camera, got {type(cam).__name__}")
        t = target.rgba if isinstance(target, Image) else np.asarray(target, dtype=np.float64)
        if t.shape != (cam.height, cam.width, 4):
            raise ValueError(f"targets[{i}] has shape {t.shape}, its camera makes {(cam.height, cam.width, 4)}")
        if not np.all(np.isfinite(t)):
            raise ValueError(f"targets[{i}] must be finite")
        arrays.append(np.asarray(t, dtype=np.float64))
    fit_positions = _validate.boolean("fit_positions", fit_positions)
    precondition = _validate.boolean("precondition", precondition)
    max_iterations = _validate.integer("max_iterations", max_iterations, low=1)
    tolerance = _validate.real_number("tolerance", tolerance, low=0.0)
    for name in ("requires_grad", "method"):
        if name in render_options:
            raise TypeError(f"fit_transfer_function sets {name!r} itself")
    render_options.setdefault("early_termination", None)
    n = len(init_tf.points)
    positions = np.asarray(init_tf.points[:, 0], dtype=np.float64)
    unit = init_tf.unit_distance
    count = sum(t.size for t in arrays)
    pos = _Positions(vol, positions) if fit_positions else None

    def make_tf(x):
        rgba = np.clip(x[:4 * n].reshape(n, 4), 0.0, 1.0)
        s = pos.scalars(x[4 * n:]) if fit_positions else positions
        return TransferFunction(np.column_stack([s, rgba]), unit)

    def gradient(x, weights_of):
        """Render every view at ``x``; ``weights_of(v, rgba)`` gives view v's ``dL/d rgba``; returns
        the summed ``dL/dx``."""
        tf = make_tf(x)
        grad = np.zeros(x.size)
        for v, cam in enumerate(cams):
            img = render(vol, tf, cam, method="raycast", requires_grad=True, **render_options)
            g = img.backward(weights_of(v, img.rgba.astype(np.float64)), camera=False, volume=False)
            grad[:4 * n] += g.tf.ravel()
            if fit_positions:
                grad[4 * n:] += pos.chain(g.tf_positions)
        return grad

    def fun(x):
        loss = [0.0]

        def weights(v, rgba):
            diff = rgba - arrays[v]
            loss[0] += float(np.sum(diff * diff)) / count
            return 2.0 * diff / count
        grad = gradient(x, weights)
        return loss[0], grad

    x0 = np.asarray(init_tf.points[:, 1:], dtype=np.float64).ravel()
    bounds = [(0.0, 1.0)] * x0.size
    if fit_positions:
        x0 = np.concatenate([x0, pos.start])
        bounds += pos.bounds
    scale = np.ones(x0.size)
    if precondition:  # the colours and opacities
        try:
            scale[:4 * n] = _diag_scale(gradient, x0, [a.shape for a in arrays], 4 * n)
        except KeyboardInterrupt:  # Ctrl-C before the first evaluation: the start, unevaluated
            return InverseResult(tf=make_tf(x0), interrupted=True)
    y, loss, history, iterations, interrupted, seconds = minimize(
        lambda y: _scaled(fun, y, scale), x0 / scale, [(lo / c, hi / c) for (lo, hi), c in zip(bounds, scale)],
        max_iterations=max_iterations, tolerance=tolerance, progress=progress, desc="fit_transfer_function")
    return InverseResult(tf=make_tf(y * scale), loss_history=history, seconds=seconds, iterations=iterations,
                         interrupted=interrupted, loss=loss)


def _scaled(fun, y, scale):
    loss, grad = fun(y * scale)
    return loss, grad * scale


def _diag_scale(gradient, x0, shapes, count):
    """``c_k = 1 / sqrt(max(d_k, PRECONDITION_FLOOR max d))``, ``min c = 1``, for the first ``count``
    parameters, from the Hutchinson estimate ``d ~ diag(J^T J)`` at ``x0`` (``PROBES`` Rademacher
    probes per view)."""
    rng = np.random.default_rng(0)
    d = np.zeros(count)
    for _ in range(PROBES):
        d += gradient(x0, lambda v, rgba: rng.choice((-1.0, 1.0), size=shapes[v]))[:count] ** 2 / PROBES
    if not np.all(np.isfinite(d)) or d.max() <= 0.0:
        return np.ones(count)
    c = 1.0 / np.sqrt(np.maximum(d, PRECONDITION_FLOOR * d.max()))
    return c / c.min()


class _Positions:
    """The ordered parameterisation of the control-point scalars (``fit_positions=True``)."""

    def __init__(self, vol, positions):
        finite = np.asarray(vol.data)[np.isfinite(vol.data)]
        lo, hi = float(positions.min()), float(positions.max())
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
        self.lo, self.span = lo, max(hi - lo, 1e-12)
        gaps = np.diff(positions) / self.span
        if positions.size > 1 and gaps.min() < MIN_GAP:
            raise ValueError(f"fit_positions=True needs init_tf's control points at least {MIN_GAP} of the span "
                             f"{self.span:g} apart (MIN_GAP), got a gap of {gaps.min() * self.span:g}")
        self.start = np.concatenate([[(positions[0] - lo) / self.span], gaps])
        self.bounds = [(0.0, 1.0)] + [(MIN_GAP, 1.0)] * (positions.size - 1)

    def scalars(self, p):
        return self.lo + self.span * np.cumsum(p)

    def chain(self, g_positions):
        """``dL/dp_j = span * sum_{i >= j} dL/ds_i``."""
        return self.span * np.cumsum(np.asarray(g_positions, dtype=np.float64)[::-1])[::-1]
