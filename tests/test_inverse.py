"""``wv.inverse``: optimisers on the ray caster's gradients.

The targets are rendered by the same forward pass (``requires_grad=True`` classifies exactly), so the
hidden TF is a global minimiser with loss 0 and the fit is judged by the image RMSE it reaches.
"""

import numpy as np
import pytest

import warpvol as wv
import warpvol.rendering


def _scene():
    n = 8
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    vol = wv.Volume(np.exp(-((x - 3.5) ** 2 + (y - 3.2) ** 2 + (z - 4.0) ** 2) / 8.0).astype(np.float32))
    hidden = wv.TransferFunction([(0, 0.1, 0.1, 0.8, 0.0), (0.5, 0.9, 0.4, 0.1, 0.3), (1.0, 1.0, 1.0, 0.6, 0.8)])
    cams = [wv.Camera.orbit(vol, azimuth=a, elevation=20, width=8, height=8) for a in (0, 90)]
    targets = [wv.render(vol, hidden, c, requires_grad=True, early_termination=None) for c in cams]
    flat = wv.TransferFunction([(0, 0.5, 0.5, 0.5, 0.2), (0.5, 0.5, 0.5, 0.5, 0.2), (1.0, 0.5, 0.5, 0.5, 0.2)])
    return vol, hidden, cams, targets, flat


def test_fit_transfer_function_recovers_the_views():
    vol, hidden, cams, targets, flat = _scene()
    res = wv.inverse.fit_transfer_function(vol, targets, cams, flat, max_iterations=40, progress=False)
    assert not res.interrupted and 1 <= res.iterations <= 40 and res.seconds > 0
    assert len(res.loss_history) >= res.iterations
    assert res.loss == min(res.loss_history)
    rmse = [np.sqrt(np.mean((wv.render(vol, res.tf, c, early_termination=None, tf_table_tolerance=None).rgba
                             - t.rgba) ** 2)) for c, t in zip(cams, targets)]
    start = np.sqrt(res.loss_history[0])
    # The flat start is ~0.1 RMSE off; L-BFGS-B on the exact gradient gets within 2e-3 in 40 iterations
    # (measured 1.1e-5 after 40 with the default precondition=True, 7.7e-4 without)
    assert start > 0.05 and max(rmse) < 2e-3, (start, rmse)
    assert np.array_equal(res.tf.points[:, 0], flat.points[:, 0])  # positions kept


def test_ctrl_c_keeps_the_best(monkeypatch):
    vol, hidden, cams, targets, flat = _scene()
    real = warpvol.rendering.render
    calls = [0]

    def render(*args, **kw):
        calls[0] += 1
        if calls[0] > 12:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(warpvol.rendering, "render", render)
    res = wv.inverse.fit_transfer_function(vol, targets, cams, flat, max_iterations=40, progress=False,
                                           precondition=False)  # 12 renders = 6 evaluations of 2 views
    assert res.interrupted and res.loss == min(res.loss_history) and len(res.loss_history) == 6
    assert res.loss < res.loss_history[0]


def test_fit_transfer_function_rejects_bad_input():
    vol, hidden, cams, targets, flat = _scene()
    with pytest.raises(ValueError, match="same length"):
        wv.inverse.fit_transfer_function(vol, targets[:1], cams, flat)
    with pytest.raises(ValueError, match=r"targets\[0\] has shape \(4, 4, 4\)"):
        wv.inverse.fit_transfer_function(vol, [np.zeros((4, 4, 4))] * 2, cams, flat)
    with pytest.raises(TypeError, match="sets 'requires_grad' itself"):
        wv.inverse.fit_transfer_function(vol, targets, cams, flat, requires_grad=True)
