"""The regularisers of ``reconstruct_volume`` (``warpvol.inverse.regularize``): closed forms on
ramps, gradients against central finite differences, and the argument checks."""

import numpy as np
import pytest

import warpvol as wv
from warpvol.inverse import regularize


def _ramp(shape, slope):
    return slope * np.arange(shape[0], dtype=np.float64)[:, None, None] * np.ones(shape)


@pytest.mark.parametrize("kind", regularize.REGULARIZERS)
def test_constant_volume_costs_nothing(kind):
    value, grad = regularize.penalty(np.full((4, 5, 6), 0.3), kind)
    assert value == 0.0 and not np.any(grad)  # every forward difference is exactly 0


def test_ramp_closed_forms():
    """A ramp ``u = a z`` has ``|D u| = a`` on all but the last z slice: ``R_TV = (nz - 1)/nz (sqrt(a^2 + e^2) - e)``
    and ``R_T = (nz - 1)/nz a^2`` (float64 sums of equal terms: 1e-15 relative)."""
    shape, a, eps = (6, 4, 5), 0.05, 1e-3
    u = _ramp(shape, a)
    tv, _ = regularize.penalty(u, "tv", eps)
    tk, _ = regularize.penalty(u, "tikhonov")
    frac = (shape[0] - 1) / shape[0]
    assert tv == pytest.approx(frac * (np.sqrt(a * a + eps * eps) - eps), rel=1e-12)
    assert tk == pytest.approx(frac * a * a, rel=1e-12)


@pytest.mark.parametrize("kind", regularize.REGULARIZERS)
def test_gradient_matches_finite_differences(kind):
    """Central differences of step 1e-6 on a random volume: O(h^2 R''') ~ 1e-10 truncation and
    1e-16 / 1e-6 rounding, so 1e-6 relative is a safe bound (measured ~1e-9)."""
    rng = np.random.default_rng(3)
    u = rng.random((5, 4, 6))
    _, grad = regularize.penalty(u, kind, 0.05)
    h = 1e-6
    fd = np.zeros_like(u)
    for idx in np.ndindex(u.shape):
        e = np.zeros_like(u)
        e[idx] = h
        fd[idx] = (regularize.penalty(u + e, kind, 0.05)[0] - regularize.penalty(u - e, kind, 0.05)[0]) / (2 * h)
    assert np.linalg.norm(grad - fd) <= 1e-6 * np.linalg.norm(fd)


def test_unknown_regularizer_lists_valid():
    with pytest.raises(ValueError, match="tikhonov"):
        regularize.penalty(np.zeros((2, 2, 2)), "l1")


def test_reconstruct_volume_checks_regularization():
    tf = wv.inverse.extinction_tf(1.0)
    cam = wv.Camera.orbit(wv.Volume(np.zeros((4, 4, 4), np.float32)), width=4, height=4,
                          parallel_projection=True)
    target = np.zeros((4, 4))
    with pytest.raises(ValueError, match="regularization"):
        wv.inverse.reconstruct_volume([target], [cam], (4, 4, 4), (1, 1, 1), tf, regularization=-1.0)
    with pytest.raises(ValueError, match="regularizer"):
        wv.inverse.reconstruct_volume([target], [cam], (4, 4, 4), (1, 1, 1), tf, regularization=0.1,
                                      regularizer="l2")
    with pytest.raises(ValueError, match="tv_epsilon"):
        wv.inverse.reconstruct_volume([target], [cam], (4, 4, 4), (1, 1, 1), tf, tv_epsilon=0.0)


def test_regularized_loss_gradient():
    """The regularised loss's gradient (the adjoint's plus the penalty's) against float64 central
    differences of the loss itself along random directions, on a 6^3 volume seen from 3 views. The
    render is float32 (optical depths good to ~1e-7 relative), so a step of 1e-3 of the range and 2e-2
    relative (measured ~1e-4); the penalty's weight makes it about half of the gradient."""
    from warpvol.inverse import reconstruct as rc

    shape = (6, 6, 6)
    rng = np.random.default_rng(1)
    tf = rc.extinction_tf(2.0)
    template = wv.Volume(np.zeros(shape, np.float32))
    cams = [wv.Camera.orbit(template, azimuth=a, elevation=10.0, width=8, height=8, parallel_projection=True)
            for a in (0.0, 60.0, 120.0)]
    truth = wv.Volume(rng.uniform(0.2, 1.8, shape).astype(np.float32))
    depths = [rc.optical_depth(wv.render(truth, tf, c, model="absorption", early_termination=None)) for c in cams]
    for kind in regularize.REGULARIZERS:
        fun, _ = rc._objective(depths, cams, template, tf, 0.5, kind, 0.05, {"early_termination": None})
        x = rng.uniform(0.3, 1.7, shape).ravel()
        _, grad = fun(x)
        g_pen = regularize.penalty(x.reshape(shape) / 2.0, kind, 0.05)[1].ravel() * 0.5 / 2.0
        assert 0.1 < np.linalg.norm(g_pen) / np.linalg.norm(grad) < 10.0  # both terms matter here
        h = 2e-3
        for _ in range(3):
            v = rng.normal(size=x.size)
            fd = (fun(x + h * v)[0] - fun(x - h * v)[0]) / (2 * h)
            assert abs(fd - grad @ v) <= 2e-2 * abs(fd)
