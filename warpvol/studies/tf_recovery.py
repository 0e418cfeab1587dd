"""The TF-recovery experiment on the bundled CT head (issue 17; Weiss & Westermann, "Differentiable
direct volume rendering", IEEE TVCG 2021, TF reconstruction).

:func:`ct_head_tf_recovery` renders ``views`` orbit views of the CT head (``ct_head_headsq``,
optionally every ``stride``-th voxel) with the hidden 6-point TF :func:`hidden_tf`, then fits a flat
TF to them with :func:`warpvol.inverse.fit_transfer_function` and scores the fit by the image RMSE
(over every view, pixel and channel: ``sqrt`` of the loss) and the weighted TF RMSE
:func:`warpvol.inverse.tf_rmse` (histogram times hidden opacity). Tutorial 14 and
``tests/test_inverse_tf.py`` run it; the README reports the full-size numbers.
"""

from __future__ import annotations

import numpy as np

from .. import _validate

__all__ = ["hidden_tf", "flat_tf", "ct_head_tf_recovery", "TFRecovery"]

#: The hidden TF's control points on the CT head's scalars (0 ... 3926): air and the noise floor
#: transparent, a skin peak at the air / tissue partial-volume values, faint soft tissue, bone.
HIDDEN_POINTS = ((0.0, 0.0, 0.0, 0.0, 0.0), (400.0, 0.9, 0.6, 0.5, 0.0), (700.0, 0.9, 0.6, 0.5, 0.15),
                 (1000.0, 0.8, 0.3, 0.3, 0.01), (1600.0, 1.0, 1.0, 0.9, 0.3), (3926.0, 1.0, 1.0, 1.0, 0.5))
UNIT_DISTANCE = 3.0  # world units (mm) over which the TF's opacity accumulates
FLAT = (0.5, 0.5, 0.5, 0.1)  # the start's (r, g, b, a) at every point


def hidden_tf():
    """The hidden 6-point TF (:data:`HIDDEN_POINTS`, ``unit_distance`` 3)."""
    from ..scene.transfer import TransferFunction
    return TransferFunction(HIDDEN_POINTS, unit_distance=UNIT_DISTANCE)


def flat_tf(positions=None):
    """The flat start: ``(r, g, b, a) = FLAT`` at the hidden TF's scalars, or at ``positions``.

    Parameters
    ----------
    positions : sequence of float, optional
        The control points' scalars (default: the hidden TF's).
    """
    from ..scene.transfer import TransferFunction
    s = np.array([p[0] for p in HIDDEN_POINTS] if positions is None else positions, dtype=np.float64)
    return TransferFunction(np.column_stack([s, np.tile(FLAT, (s.size, 1))]), unit_distance=UNIT_DISTANCE)


class TFRecovery:
    """What :func:`ct_head_tf_recovery` returns.

    Parameters
    ----------
    vol, hidden, start : Volume, TransferFunction, TransferFunction
        The volume, the hidden TF and the flat start.
    cams : list of Camera
        The views.
    targets : list of Image
        The views rendered with ``hidden``.
    result : InverseResult
        The fit (``result.tf``, ``.loss_history``, ``.iterations``, ``.seconds``, ...).
    """

    def __init__(self, vol, hidden, start, cams, targets, result):
        from ..inverse import tf_rmse
        self.vol, self.hidden, self.start, self.cams, self.targets, self.result = \
            vol, hidden, start, cams, targets, result
        #: sqrt of the best loss: RMSE over every view, pixel and RGBA channel.
        self.image_rmse = float(np.sqrt(result.loss))
        #: ``tf_rmse(vol, result.tf, hidden)`` and that of the start.
        self.tf_rmse = tf_rmse(vol, result.tf, hidden)
        self.start_tf_rmse = tf_rmse(vol, start, hidden)
        self.start_image_rmse = float(np.sqrt(result.loss_history[0])) if result.loss_history else float("nan")
        self.iterations, self.seconds = result.iterations, result.seconds

    def summary(self):
        """A one-line account: image RMSE, TF RMSE (start -> fit), iterations, seconds."""
        return (f"image RMSE {self.start_image_rmse:.2e} -> {self.image_rmse:.2e}, weighted TF RMSE "
                f"{self.start_tf_rmse:.3f} -> {self.tf_rmse:.4f}, {self.iterations} iterations "
                f"({len(self.result.loss_history)} evaluations), {self.seconds:.1f} s")


def ct_head_volume(stride=1):
    """The bundled CT head, every ``stride``-th voxel per axis (spacing times ``stride``).

    Parameters
    ----------
    stride : int
        1: the full 64 x 64 x 93 voxels; 2: 32 x 32 x 47.
    """
    from ..assets import load_asset
    from ..scene.volume import Volume
    stride = _validate.integer("stride", stride, low=1)
    vol = load_asset("ct_head_headsq")
    if stride == 1:
        return vol
    return Volume(np.ascontiguousarray(vol.data[::stride, ::stride, ::stride]),
                  spacing=tuple(np.asarray(vol.spacing) * stride), origin=tuple(vol.origin))


def ct_head_cameras(vol, views=4, size=32, elevation=15.0):
    """``views`` orbit cameras evenly around the head (azimuths ``360 k / views``), head up.

    Parameters
    ----------
    vol : Volume
        The head.
    views : int
        Number of views.
    size : int
        Image width and height.
    elevation : float
        Degrees above the axial plane.
    """
    from ..scene.camera import Camera
    views = _validate.integer("views", views, low=1)
    return [Camera.orbit(vol, azimuth=360.0 * k / views, elevation=elevation, width=size, height=size,
                         view_up=(0, 0, -1)) for k in range(views)]


def ct_head_tf_recovery(*, views=4, size=32, stride=1, max_iterations=200, fit_positions=False, precondition=True,
                        progress=False, **render_options):
    """Recover :func:`hidden_tf` from ``views`` renders of the CT head, starting from :func:`flat_tf`.

    With ``fit_positions=False`` the start has the hidden TF's scalars (only colours and opacities
    are unknown); with ``True`` its 6 scalars are spread evenly over the head's range and fitted too.

    Parameters
    ----------
    views : int
        Orbit views (default 4).
    size : int
        Image width and height in pixels (default 32).
    stride : int
        Every ``stride``-th voxel of the head (default 1: all).
    max_iterations : int
        L-BFGS-B iterations at most (default 200).
    fit_positions, precondition : bool
        Passed to :func:`warpvol.inverse.fit_transfer_function`.
    progress : bool
        The tqdm bar (default False).
    **render_options
        ``wv.render`` options for the targets and the fit (``threads``, ``step``, ...).

    Returns
    -------
    TFRecovery
        ``.image_rmse``, ``.tf_rmse``, ``.iterations``, ``.seconds``, ``.result``, the scene.
    """
    from ..inverse import fit_transfer_function
    from ..rendering import render

    vol = ct_head_volume(stride)
    hidden = hidden_tf()
    cams = ct_head_cameras(vol, views, size)
    render_options.setdefault("early_termination", None)
    targets = [render(vol, hidden, c, method="raycast", requires_grad=True, **render_options) for c in cams]
    lo, hi = vol.scalar_range
    start = flat_tf(np.linspace(lo, hi, len(HIDDEN_POINTS)) if fit_positions else None)
    result = fit_transfer_function(vol, targets, cams, start, fit_positions=fit_positions, precondition=precondition,
                                   max_iterations=max_iterations, progress=progress, **render_options)
    return TFRecovery(vol, hidden, start, cams, targets, result)
