"""``wv.inverse.tf_rmse``, ``fit_transfer_function(fit_positions=True)`` and the CT-head TF-recovery
experiment (``warpvol.studies.tf_recovery``) at a small size.

``tf_rmse`` against its closed form; the ordered position parameterisation against its exact
(linear) chain rule; the fits against the hidden TF that rendered the targets (a global minimiser
with loss 0), judged by the image RMSE and the weighted TF RMSE they reach from a flat start.
"""

import numpy as np
import pytest

import warpvol as wv
import warpvol.rendering
from warpvol.inverse import transfer_function as tfmod
from warpvol.studies import tf_recovery


def test_tf_rmse_closed_form():
    data = np.array([0.0] * 6 + [1.0] * 2 + [0.5, np.nan], dtype=np.float64).reshape(2, 5, 1).repeat(2, axis=2)
    ref = wv.TransferFunction([(0, 0.0, 0.2, 0.2, 0.2), (1, 0.0, 0.2, 0.2, 0.6)])
    fit = wv.TransferFunction([(0, 0.0, 0.2, 0.2, 0.2), (1, 0.5, 0.2, 0.2, 0.6)])
    vol = wv.Volume(data)
    # red differs by 0.5 s: 0 at s=0 (12 voxels, a=0.2), 0.25 at s=0.5 (2, a=0.4), 0.5 at s=1 (4, a=0.6);
    # NaN left out
    num = 2 * 0.4 * 0.25 ** 2 + 4 * 0.6 * 0.5 ** 2
    den = 4 * (12 * 0.2 + 2 * 0.4 + 4 * 0.6)
    assert wv.inverse.tf_rmse(vol, fit, ref) == pytest.approx(np.sqrt(num / den), rel=1e-12)
    assert wv.inverse.tf_rmse(vol, ref, ref) == 0.0
    # colour where the reference is transparent weighs nothing
    clear = wv.TransferFunction([(0, 0, 0, 0, 0), (1, 0, 0, 0, 0)])
    assert np.isnan(wv.inverse.tf_rmse(vol, fit, clear))
    # another unit_distance with the same extinction at the points is the same TF there: 1 - (1 - a)^(u_ref / u)
    same = wv.TransferFunction(np.column_stack([ref.points[:, :4], 1 - (1 - ref.points[:, 4]) ** 2]), unit_distance=2.0)
    assert wv.inverse.tf_rmse(wv.Volume(np.array([0.0, 1.0] * 4).reshape(2, 2, 2)), same, ref) < 1e-15
    with pytest.raises(TypeError, match="reference must be a warpvol.TransferFunction"):
        wv.inverse.tf_rmse(vol, fit, None)


def test_position_parameterisation_is_ordered_and_chains_exactly():
    vol = wv.Volume(np.linspace(-1.0, 3.0, 8).reshape(2, 2, 2))
    positions = np.array([0.0, 0.5, 0.7, 2.0])
    pos = tfmod._Positions(vol, positions)
    assert pos.lo == -1.0 and pos.span == 4.0  # the TF's scalars and the volume's range together
    assert np.allclose(pos.scalars(pos.start), positions, atol=1e-15)
    assert pos.bounds == [(0.0, 1.0)] + [(tfmod.MIN_GAP, 1.0)] * 3
    low = pos.scalars(np.array([b[0] for b in pos.bounds]))
    assert np.all(np.diff(low) >= tfmod.MIN_GAP * pos.span * (1 - 1e-12))  # ordered at the bounds
    w = np.array([0.3, -1.2, 2.0, 0.7])  # L = w . s is linear in p: the chain rule is exact
    fd = [(w @ pos.scalars(pos.start + e) - w @ pos.scalars(pos.start - e)) / 2e-3 for e in 1e-3 * np.eye(4)]
    assert np.allclose(pos.chain(w), fd, rtol=1e-9)
    with pytest.raises(ValueError, match="at least 0.001 of the span"):
        tfmod._Positions(vol, np.array([0.0, 1e-4, 1.0]))


def _blob():
    n = 8
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    return wv.Volume(np.exp(-((x - 3.5) ** 2 + (y - 3.2) ** 2 + (z - 4.0) ** 2) / 8.0).astype(np.float32))


def test_fit_positions_recovers_the_views():
    vol = _blob()
    hidden = wv.TransferFunction([(0, 0.1, 0.1, 0.8, 0.0), (0.5, 0.9, 0.4, 0.1, 0.3), (1.0, 1.0, 1.0, 0.6, 0.8)])
    cams = [wv.Camera.orbit(vol, azimuth=a, elevation=20, width=8, height=8) for a in (0, 90)]
    targets = [wv.render(vol, hidden, c, requires_grad=True, early_termination=None) for c in cams]
    start = wv.TransferFunction([(0, 0.5, 0.5, 0.5, 0.2), (0.3, 0.5, 0.5, 0.5, 0.2), (1.0, 0.5, 0.5, 0.5, 0.2)])
    res = wv.inverse.fit_transfer_function(vol, targets, cams, start, fit_positions=True, max_iterations=25,
                                           progress=False)
    s = res.tf.points[:, 0]
    assert np.all(np.diff(s) > 0)
    # The start is 0.12 RMSE off with its middle point at 0.3 instead of 0.5; after 25 iterations
    # measured 5.8e-3 RMSE with the middle point at 0.43 (1e-3 and 0.501 after 60)
    assert np.sqrt(res.loss_history[0]) > 0.1 and np.sqrt(res.loss) < 1.2e-2, (res.loss_history[0], res.loss)
    assert abs(s[1] - 0.5) < 0.1, s


def test_ctrl_c_in_the_preconditioning_keeps_the_start(monkeypatch):
    vol = _blob()
    tf = wv.TransferFunction([(0, 0.5, 0.5, 0.5, 0.2), (1.0, 0.5, 0.5, 0.5, 0.2)])
    cam = wv.Camera.orbit(vol, width=6, height=6)
    target = wv.render(vol, tf, cam, requires_grad=True)

    def render(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(warpvol.rendering, "render", render)
    res = wv.inverse.fit_transfer_function(vol, [target], [cam], tf, progress=False)
    assert res.interrupted and res.iterations == 0 and np.array_equal(res.tf.points, tf.points)


def test_ct_head_recovery_small():
    # The CT head at every 2nd voxel (32 x 32 x 47), 2 views of 16^2, 25 L-BFGS-B iterations: the
    # full-size run (README) reaches image RMSE < 2e-3 and TF RMSE < 0.03; here the flat start's
    # 0.27 image RMSE and 0.33 TF RMSE must fall 20 and 4 times (measured 9.4e-3 and 0.060: 28 and 5.5 times)
    rec = tf_recovery.ct_head_tf_recovery(views=2, size=16, stride=2, max_iterations=25)
    assert rec.vol.shape == (47, 32, 32) and len(rec.cams) == 2
    assert rec.start_image_rmse > 0.2 and rec.start_tf_rmse > 0.3, (rec.start_image_rmse, rec.start_tf_rmse)
    assert rec.image_rmse < rec.start_image_rmse / 20, rec.summary()
    assert rec.tf_rmse < rec.start_tf_rmse / 4, rec.summary()
    assert rec.iterations <= 25 and rec.seconds > 0
    assert np.array_equal(rec.result.tf.points[:, 0], rec.hidden.points[:, 0])  # positions kept
