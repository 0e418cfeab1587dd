"""``wv.inverse.reconstruct_volume``: absorption-only reconstruction of a volume from projections (X-ray CT).

The model. With ``model="absorption"`` a ray's opacity is ``A = 1 - exp(-sum_j tau_j)``, ``tau_j = m_j
kappa(s_j) l_j`` (the forward pass's midpoint segments, ``docs/integrator.md``), so its optical depth

.. math:: \\tau = -\\ln(1 - A) = \\sum_j \\kappa(s(x_j))\\, l_j \\approx \\int \\kappa\\, dl

is the forward pass's line integral of the extinction: exactly (to float32 rounding) what an X-ray
projection ``-ln(I / I_0)`` measures. The loss compares optical depths, not opacities,

.. math:: L = \\frac{1}{R} \\sum_{\\text{rays } r} (\\tau_r - p_r)^2 ,

and its gradient comes from ``img.backward`` with weights ``dL/dA = 2 (tau - p) / (R (1 - A))`` on
the alpha channel (the adjoint's ``dL/d tau_j`` is then ``2 (tau - p) / R`` for every segment of the
ray). With a TF whose extinction is linear in the scalar (:func:`extinction_tf`) and trilinear
interpolation, ``tau`` is linear in the voxel values: ``L`` is a convex quadratic, and L-BFGS-B with
the bounds ``[lo, hi]`` of the TF's scalar range (non-negative extinction) converges to its
constrained minimiser. Any other TF is allowed (the problem is then only as well posed as ``kappa(s)``
is monotone and smooth).

Measured projections are never exactly a voxel grid's: the minimiser fits their misfit too, and the
error against the true extinction is smallest after a few iterations (semi-convergence, as SART's
after one or two passes): on the 64^3 Shepp-Logan phantom's exact projections (32 or 64 views,
``warpvol.studies.reconstruction``) after about 10 L-BFGS-B iterations, 0.19 / 0.18 relative L2,
rising to 0.28 / 0.35 after 20 / 30. ``max_iterations`` is then the regulariser. An explicit one
(``regularization``, :mod:`warpvol.inverse.regularize`) makes the minimiser itself the answer. On 64
views of the 64^3 phantom, smoothed total variation at weight 0.01 (``tv_epsilon`` 0.01) converges
to 0.157 (L-BFGS-B stops by itself after 69 iterations; the error is 0.157 from iteration 41 on),
against SART's best 0.199; first-order Tikhonov at 0.03 converges to 0.188, and at 0.1 the smoothing
dominates (0.318). On 32^3 / 32 views Tikhonov 0.03 gives 0.250 against the unregularised minimum
of 0.275 (iteration 6), and TV with ``tv_epsilon`` 1e-3 only 0.285.
"""

from __future__ import annotations

import numpy as np

from .. import _validate
from . import regularize
from ..scene.camera import Camera
from ..scene.image import Image
from ..scene.transfer import TransferFunction
from ..scene.volume import Volume
from .optimize import InverseResult, minimize

#: Opacity of :func:`extinction_tf` at the top of its range: small enough that ``kappa = -ln(1 - a) / u``
#: is linear in ``a`` to ``a / 2 = 5e-7`` relative (below float32 rounding of a sum of samples).
LINEAR_OPACITY = 1.0e-6
#: The smallest transmittance ``1 - A`` a float32 alpha below 1 holds (2^-24): optical depths saturate
#: at ``-ln(2^-24) = 16.6`` (and an opaque pixel's weight stays finite).
MIN_TRANSMITTANCE = 2.0 ** -24


def extinction_tf(kappa_max, range=None):
    """A transfer function whose extinction is linear in the scalar: ``kappa(s) = kappa_max (s - lo) / (hi - lo)``.

    Two control points, opacity 0 at ``lo`` and ``a = LINEAR_OPACITY`` at ``hi``, with
    ``unit_distance = -ln(1 - a) / kappa_max``: the opacity is linear in ``s`` and
    ``kappa = -ln(1 - a(s)) / u`` is linear to ``a / 2 = 5e-7`` relative. Colour white (unused by the
    absorption model).

    Parameters
    ----------
    kappa_max : float
        The extinction (1 / world unit) at the top of the range, > 0.
    range : (float, float), optional
        The scalar range ``(lo, hi)``; default ``(0, kappa_max)``, so the scalars are the extinction.

    Returns
    -------
    TransferFunction
    """
    kappa_max = _validate.real_number("kappa_max", kappa_max, low=0.0, low_open=True)
    lo, hi = (0.0, kappa_max) if range is None else (float(range[0]), float(range[1]))
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise ValueError(f"range must be finite (lo, hi) with hi > lo, got {range!r}")
    a = LINEAR_OPACITY
    return TransferFunction([(lo, 1.0, 1.0, 1.0, 0.0), (hi, 1.0, 1.0, 1.0, a)],
                            unit_distance=float(-np.log1p(-a) / kappa_max))


def optical_depth(img):
    """The optical depth ``-ln(1 - A)`` of an absorption image's alpha, float64 ``(H, W)`` (at most 16.6:
    ``1 - A >= 2^-24``).

    Parameters
    ----------
    img : Image
        An image of ``model="absorption"``.
    """
    alpha = np.asarray(img.rgba[..., 3], dtype=np.float64)
    return -np.log(np.maximum(1.0 - alpha, MIN_TRANSMITTANCE))


def _projection(target, cam, i):
    """Target ``i`` as a float64 ``(H, W)`` optical depth."""
    if isinstance(target, Image):
        depth = optical_depth(target)
    else:
        depth = np.asarray(target, dtype=np.float64)
    if depth.shape != (cam.height, cam.width):
        raise ValueError(f"targets[{i}] has shape {depth.shape}, its camera makes {(cam.height, cam.width)} "
                         f"(one optical depth -ln(I / I0) per pixel, or a wv.Image)")
    if not np.all(np.isfinite(depth)) or depth.min() < 0.0:
        raise ValueError(f"targets[{i}] must be finite optical depths >= 0")
    return depth


def reconstruct_volume(targets, cams, shape, spacing, tf, *, origin=(0.0, 0.0, 0.0), init=None,
                       max_iterations=10, tolerance=1e-12, regularization=0.0, regularizer="tv",
                       tv_epsilon=1e-2, progress=True, callback=None, **render_options):
    """Reconstruct an absorption-only volume from projections (X-ray CT) by L-BFGS-B on the ray caster's gradients.

    Minimises ``L = mean_rays (tau - p)^2`` over the voxel scalars, ``tau = -ln(1 - A)`` the optical
    depth of ``wv.render(vol, tf, cam, method="raycast", model="absorption", requires_grad=True)``
    (the forward pass's line integral of ``kappa = tf.extinction(s)``, exactly) and ``p`` the target's,
    within the TF's scalar range (``[lo, hi]`` per voxel: the extinction stays non-negative), plus
    ``regularization * R(u)`` with ``R`` a smoothed total variation or Tikhonov term of the scalars
    normalised to that range (:mod:`warpvol.inverse.regularize`). With
    :func:`extinction_tf` (extinction linear in the scalar) the loss is a convex quadratic of the voxels
    (module docstring); the reconstructed extinction is ``tf.extinction(result.volume.data)``.

    Parameters
    ----------
    targets : sequence of Image or array_like (H, W)
        One projection per camera: optical depths ``-ln(I / I0) >= 0`` per pixel (the line integral
        of ``kappa``), or a ``wv.Image`` of the absorption model (its ``-ln(1 - alpha)``).
    cams : sequence of Camera
        The views (orthographic for parallel-beam CT; perspective works too).
    shape : (nz, ny, nx)
        The volume's shape.
    spacing : (dx, dy, dz)
        World units between voxel centres.
    tf : TransferFunction
        Scalar -> extinction (its opacity; colours unused); :func:`extinction_tf` makes the problem
        convex. The scalars are bounded by its range ``tf.scalar_range``.
    origin : (ox, oy, oz), optional
        World position of voxel ``[0, 0, 0]``.
    init : array_like (nz, ny, nx), optional
        The start (clipped into the TF's range); default ``lo`` everywhere (no material).
    max_iterations : int
        At most this many L-BFGS-B iterations (default 10). Real projections are inconsistent with any
        voxel grid, so the error against the truth falls and then rises again (semi-convergence, as
        SART's passes): on the 64³ Shepp–Logan study it is lowest near 10 iterations (module
        docstring), which is why the default stops there; raise it for projections the grid can hold
        exactly (rendered ones).
    tolerance : float
        scipy's ``ftol``: stop when an iteration lowers the loss by less than this relatively (the
        projected-gradient test is off: a mean over rays makes every voxel's gradient small).
    regularization : float
        The weight of the regulariser (>= 0; default 0, none). With a weight the minimiser is the
        regularised solution, so iterating to convergence is well defined (module docstring).
    regularizer : {"tv", "tikhonov"}
        Smoothed total variation (edges kept) or first-order Tikhonov (everything smoothed).
    tv_epsilon : float
        The total variation's smoothing, in units of the TF's scalar range (> 0; default 0.01, the
        best of the studies below: 1e-3 converged to a worse result on 32^3).
    progress : bool
        Show a tqdm progress bar with the loss (default True).
    callback : callable, optional
        Called with the current ``wv.Volume`` after every iteration (e.g. to record an error curve).
    **render_options
        Options of ``wv.render(method="raycast", model="absorption", requires_grad=True)`` (``step``,
        ``interpolation``, ``threads``, ...); ``early_termination`` is None (the optical depth of a
        terminated ray would not be the line integral).

    Returns
    -------
    InverseResult
        ``.volume`` (a ``wv.Volume`` of the best scalars found, with ``spacing`` and ``origin``),
        ``.loss``, ``.loss_history``, ``.seconds``, ``.iterations``, ``.interrupted`` (Ctrl-C keeps
        the best evaluation so far).
    """
    if not isinstance(tf, TransferFunction) or type(tf) is not TransferFunction or tf.needs_gradient:
        raise TypeError(f"tf must be a warpvol.TransferFunction without gradient opacity, got {type(tf).__name__}")
    cams, targets = list(cams), list(targets)
    if not cams or len(cams) != len(targets):
        raise ValueError(f"targets and cams must be non-empty and of the same length, got {len(targets)} targets "
                         f"and {len(cams)} cams")
    for i, cam in enumerate(cams):
        if not isinstance(cam, Camera):
            raise TypeError(f"cams[{i}] must be a warpvol.Camera, got {type(cam).__name__}")
    depths = [_projection(t, c, i) for i, (t, c) in enumerate(zip(targets, cams))]
    shape = tuple(int(n) for n in np.atleast_1d(shape))
    if len(shape) != 3 or min(shape) < 2:
        raise ValueError(f"shape must be (nz, ny, nx) with at least 2 voxels per axis, got {shape}")
    max_iterations = _validate.integer("max_iterations", max_iterations, low=1)
    regularization = _validate.real_number("regularization", regularization, low=0.0)
    regularizer = _validate.choice("regularizer", regularizer, regularize.REGULARIZERS)
    tv_epsilon = _validate.real_number("tv_epsilon", tv_epsilon, low=0.0, low_open=True)
    tolerance = _validate.real_number("tolerance", tolerance, low=0.0)
    for name in ("requires_grad", "method", "model"):
        if name in render_options:
            raise TypeError(f"reconstruct_volume sets {name!r} itself")
    if render_options.setdefault("early_termination", None) is not None:
        raise ValueError("reconstruct_volume needs early_termination=None (a terminated ray's optical depth "
                         "is not its line integral)")
    lo, hi = (float(v) for v in tf.scalar_range)
    template = Volume(np.zeros(shape, np.float32), spacing=spacing, origin=origin)  # validates spacing, origin
    if init is None:
        x0 = np.full(int(np.prod(shape)), lo)
    else:
        x0 = np.asarray(init, dtype=np.float64)
        if x0.shape != shape or not np.all(np.isfinite(x0)):
            raise ValueError(f"init must be a finite array of shape {shape}, got shape {x0.shape}")
        x0 = np.clip(x0, lo, hi).ravel()

    fun, make_volume = _objective(depths, cams, template, tf, regularization, regularizer, tv_epsilon,
                                  render_options)
    step = None if callback is None else (lambda x: callback(make_volume(x)))
    x, loss, history, iterations, interrupted, seconds = minimize(
        fun, x0, [(lo, hi)] * x0.size, max_iterations=max_iterations, tolerance=tolerance, progress=progress,
        desc="reconstruct_volume", gtol=0.0, callback=step)
    return InverseResult(volume=make_volume(x), loss_history=history, seconds=seconds, iterations=iterations,
                         interrupted=interrupted, loss=loss)


def _objective(depths, cams, template, tf, regularization, regularizer, tv_epsilon, render_options):
    """``reconstruct_volume``'s loss and gradient in the flat scalars ``x`` (``fun(x) -> (L, dL/dx)``),
    and ``make_volume(x)``, the ``wv.Volume`` of ``x`` clipped into the TF's range."""
    from ..rendering import render

    lo, hi = (float(v) for v in tf.scalar_range)
    shape = template.data.shape
    rays = sum(d.size for d in depths)

    def make_volume(x):
        return Volume(np.clip(x, lo, hi).astype(np.float32).reshape(shape), spacing=template.spacing,
                      origin=template.origin)

    def fun(x):
        vol = make_volume(x)
        loss, grad = 0.0, np.zeros(shape, np.float64)
        for cam, p in zip(cams, depths):
            img = render(vol, tf, cam, method="raycast", model="absorption", requires_grad=True, **render_options)
            transmittance = np.maximum(1.0 - img.rgba[..., 3].astype(np.float64), MIN_TRANSMITTANCE)
            r = -np.log(transmittance) - p
            loss += float(np.sum(r * r)) / rays
            weights = np.zeros(img.rgba.shape, np.float32)
            weights[..., 3] = 2.0 * r / (rays * transmittance)  # dL/dA, A = 1 - exp(-tau)
            grad += img.backward(weights, camera=False).volume
        if regularization > 0.0:
            value, g_u = regularize.penalty((np.clip(x, lo, hi).reshape(shape) - lo) / (hi - lo), regularizer,
                                            tv_epsilon)
            loss += regularization * value
            grad += (regularization / (hi - lo)) * g_u
        return loss, grad.ravel()

    return fun, make_volume
