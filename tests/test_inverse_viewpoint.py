"""``wv.inverse.best_viewpoint`` and ``image_entropy``: closed forms of the entropy, its pixel gradient
against central differences, the chain to ``Camera.orbit``'s angles against central differences of
the float64 ``wv.reference`` image's entropy, and the optimum against the start."""

import numpy as np
import pytest

import warpvol as wv
from warpvol.inverse import viewpoint as vp


def _scene():
    n = 10
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    data = (np.exp(-((x - 3) ** 2 / 6 + (y - 5) ** 2 / 2 + (z - 4.5) ** 2 / 12))
            + 0.5 * np.exp(-((x - 7) ** 2 + (y - 3) ** 2 + (z - 6) ** 2) / 3))  # elongated, off-centre: H varies
    vol = wv.Volume(data, spacing=(1.0, 1.2, 0.9))
    tf = wv.TransferFunction([(0, 0.1, 0.2, 0.9, 0.0), (0.3, 0.9, 0.5, 0.1, 0.2), (1.0, 1.0, 1.0, 0.8, 0.7)])
    return vol, tf, {"width": 12, "height": 10}


def test_entropy_closed_forms():
    n = 6 * 5
    assert vp.image_entropy(np.full((5, 6, 4), 0.3)) == pytest.approx(1.0, abs=1e-12)  # p = 1/N everywhere
    img = np.zeros((5, 6, 4))
    img[2, 3] = 1.0  # one pixel holds every channel
    eps = vp.EPS
    s = 1.0 + n * eps
    hot, cold = (1.0 + eps) / s, eps / s
    h = -(hot * np.log(hot) + (n - 1) * cold * np.log(cold)) / np.log(n)
    assert vp.image_entropy(img) == pytest.approx(h, rel=1e-12)  # float64 of the same sum
    assert vp.image_entropy(img, "opacity_entropy") == pytest.approx(h, rel=1e-12)


def test_entropy_gradient_matches_finite_differences():
    rgba = np.random.default_rng(2).random((4, 5, 4)) * 0.5
    for objective in ("entropy", "opacity_entropy"):
        _, g = vp.image_entropy(rgba, objective, gradient=True)
        fd = np.zeros(rgba.shape)
        for idx in np.ndindex(rgba.shape):
            e = np.zeros(rgba.shape)
            e[idx] = 1e-6
            fd[idx] = (vp.image_entropy(rgba + e, objective) - vp.image_entropy(rgba - e, objective)) / 2e-6
        # central differences: O(1e-12) truncation, float64 rounding ~1e-16 / 1e-6 on H ~ 1
        assert np.abs(g - fd).max() < 1e-7 * np.abs(fd).max(), objective
        if objective == "opacity_entropy":
            assert not np.any(g[..., :3])


@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "orthographic"])
def test_angle_gradient_matches_finite_differences_of_the_reference(parallel):
    vol, tf, orbit = _scene()
    orbit = dict(orbit, parallel_projection=parallel)
    az, el = 35.0, 20.0
    h, g = vp.viewpoint_entropy(vol, tf, az, el, orbit=orbit, early_termination=None)

    def entropy(a, e):
        cam = wv.Camera.orbit(vol, azimuth=a, elevation=e, view_up=(0, 0, 1), **orbit)
        return vp.image_entropy(wv.reference.render_arrays(vol, tf, cam).rgba)

    d = 1e-4  # degrees: O(d^2) truncation, float64 rounding 1e-16 / d, far below the float32 kernel's ~1e-5
    fd = np.array([(entropy(az + d, el) - entropy(az - d, el)) / (2 * d),
                   (entropy(az, el + d) - entropy(az, el - d)) / (2 * d)])
    assert h == pytest.approx(entropy(az, el), abs=1e-6)  # float32 image ~1e-7 per pixel; measured 9e-9
    # issue 17's camera tolerance (relative L2 1e-2); measured 5e-6 / 1e-6 (float32 forward pass)
    assert np.linalg.norm(g - fd) < 1e-2 * np.linalg.norm(fd), (g, fd)


def test_orbit_jacobian_is_the_derivative_of_the_orbit_position():
    vol, _, orbit = _scene()
    jac = vp.orbit_jacobian(vol, 35.0, 20.0, **orbit)
    d = 1e-5
    pos = lambda a, e: wv.Camera.orbit(vol, azimuth=a, elevation=e, **orbit).position  # noqa: E731
    fd = np.column_stack([(pos(35 + d, 20) - pos(35 - d, 20)) / (2 * d), (pos(35, 20 + d) - pos(35, 20 - d)) / (2 * d)])
    assert np.abs(jac - fd).max() < 1e-7 * np.abs(fd).max()  # a closed form against O(d^2) differences


def test_best_viewpoint_beats_the_start():
    vol, tf, orbit = _scene()
    res = wv.inverse.best_viewpoint(vol, tf, azimuth=30.0, elevation=20.0, orbit=orbit, progress=False,
                                    max_iterations=5, early_termination=None)
    start = vp.viewpoint_entropy(vol, tf, 30.0, 20.0, orbit=orbit, early_termination=None)[0]
    assert res.loss_history[0] == pytest.approx(-start, abs=1e-12)
    assert res.entropy == -res.loss == max(-x for x in res.loss_history)
    # measured 0.613 -> 0.656 (the elongated blob seen broadside); a gain of 0.02 is far above float noise
    assert res.entropy > start + 0.02, (start, res.entropy)
    assert -85.0 <= res.elevation <= 85.0 and 1 <= res.iterations <= 5 and not res.interrupted
    cam = wv.Camera.orbit(vol, azimuth=res.azimuth, elevation=res.elevation, view_up=(0, 0, 1), **orbit)
    assert np.allclose(res.camera.position, cam.position) and res.camera.width == 12


def test_best_viewpoint_rejects_bad_input():
    vol, tf, orbit = _scene()
    with pytest.raises(ValueError, match="objective.*entropy.*opacity_entropy"):
        wv.inverse.best_viewpoint(vol, tf, "luminance", orbit=orbit, progress=False)
    with pytest.raises(ValueError, match="interpolation='trilinear'"):
        wv.inverse.best_viewpoint(vol, tf, orbit=orbit, progress=False, interpolation="nearest")
    with pytest.raises(TypeError, match="orbit must not contain 'azimuth'"):
        wv.inverse.best_viewpoint(vol, tf, orbit={"azimuth": 3}, progress=False)
    with pytest.raises(ValueError, match="elevation"):
        wv.inverse.best_viewpoint(vol, tf, elevation=89.0, orbit=orbit, progress=False)
    with pytest.raises(ValueError, match="rgba must be finite and >= 0"):
        wv.inverse.image_entropy(-np.ones((2, 2, 4)))
