"""``wv.inverse.reconstruct_volume`` (absorption CT from projections) and the SART / FBP study's plumbing.

References: the optical depth of an absorption render against skimage's ``radon`` of the same slice
(the axis and angle conventions of ``warpvol.studies.reconstruction``); the reconstruction against
the phantom that made its projections; the study's table against its own definitions.
"""

import numpy as np
import pytest

import warpvol as wv
import warpvol.rendering
from warpvol.studies import reconstruction as rs


def _blob(n, nz=3):
    z, y, x = np.mgrid[0:nz, 0:n, 0:n].astype(np.float64)
    k = 0.2 * np.exp(-((x - 0.6 * n) ** 2 + (y - 0.35 * n) ** 2) / (2 * 1.5 ** 2)) * (1.0 + 0.3 * z)
    k[(x - n // 2) ** 2 + (y - n // 2) ** 2 > (n // 2 - 1) ** 2] = 0.0  # skimage: zero outside its circle
    return k


@pytest.mark.parametrize("n", [16, 15])
def test_projection_equals_skimage_radon(n):
    pytest.importorskip("skimage")
    k = _blob(n)
    angles = [0.0, 30.0, 77.0, 90.0, 135.0, 160.0]
    cams = rs.axial_cameras(k.shape, 1.0, angles)
    tf = wv.inverse.extinction_tf(1.0)  # kappa(s) = s
    vol = wv.Volume(k.astype(np.float32))
    ours = rs.sinogram([wv.inverse.optical_depth(wv.render(vol, tf, c, model="absorption", early_termination=None,
                                                             step=0.1, tf_table_tolerance=None, threads=1))
                        for c in cams], n)
    sk = rs.radon_slices(k, angles)
    peak = sk.max()
    err = np.abs(ours - sk).max(axis=(0, 1)) / peak
    # At 0 and 90 degrees both sum the same grid lines of the bilinear field (skimage's unit samples on
    # voxel centres, ours midpoints of 0.1 on a linear piece): equal to float32 rounding of the
    # extinction TF (kappa linear to 5e-7) and of 1 - A: measured 6.5e-7 at 0 degrees, at 90 degrees
    # 5.9e-7 (N = 15) and 5.9e-5 (N = 16, skimage's warp about its centre 8 with cos(90) = 6e-17)
    assert err[0] < 1e-5 and err[3] < 1e-4, err
    # Oblique: skimage's rotated unit-spaced samples are a step-1 Riemann sum of a field with kinks
    # at the grid lines (a sigma = 1.5 voxel blob); measured at most 8.7e-3 of the peak. A wrong angle
    # sign or a half-pixel shift moves the blob by ~1 voxel: errors ~0.5-1 of the peak.
    assert err.max() < 1.5e-2, err


def test_extinction_tf_is_linear():
    tf = wv.inverse.extinction_tf(0.3)
    s = np.linspace(0.0, 0.3, 7)
    # kappa = -ln(1 - a s / 0.3) / u with a = 1e-6: linear to a / 2 = 5e-7 relative
    assert np.allclose(tf.extinction(s), s, rtol=1e-6, atol=0.0)
    tf = wv.inverse.extinction_tf(2.0, range=(10.0, 20.0))
    assert np.isclose(tf.extinction(15.0), 1.0, rtol=1e-6) and tf.scalar_range == (10.0, 20.0)
    with pytest.raises(ValueError, match="kappa_max"):
        wv.inverse.extinction_tf(0.0)
    with pytest.raises(ValueError, match="range"):
        wv.inverse.extinction_tf(1.0, range=(1.0, 1.0))


def _scene(n=16, views=8):
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = n // 2
    kappa = (0.12 * np.exp(-((x - c - 2) ** 2 + (y - c + 1) ** 2 + (z - c) ** 2) / 12.0)
             + 0.06 * np.exp(-((x - c + 3) ** 2 + (y - c - 2) ** 2 + (z - c + 2) ** 2) / 6.0))
    tf = wv.inverse.extinction_tf(0.3)
    cams = rs.axial_cameras(kappa.shape, 1.0, np.linspace(0.0, 180.0, views, endpoint=False))
    vol = wv.Volume(kappa.astype(np.float32))
    targets = [wv.render(vol, tf, cam, model="absorption", early_termination=None, tf_table_tolerance=None,
                         threads=1) for cam in cams]
    return kappa, tf, cams, targets


def test_reconstruct_volume_recovers_the_phantom():
    kappa, tf, cams, targets = _scene()
    res = wv.inverse.reconstruct_volume(targets, cams, kappa.shape, (1.0, 1.0, 1.0), tf, max_iterations=15,
                                        progress=False, threads=1)
    assert not res.interrupted and 1 <= res.iterations <= 15 and res.seconds > 0
    assert res.loss == min(res.loss_history) and res.loss < 1e-3 * res.loss_history[0]
    assert isinstance(res.volume, wv.Volume) and res.volume.shape == kappa.shape
    lo, hi = tf.scalar_range
    assert res.volume.data.min() >= lo and res.volume.data.max() <= hi  # the L-BFGS-B box: kappa >= 0
    err = rs.relative_error(tf.extinction(res.volume.data), kappa)
    # The targets are this forward model's (the phantom is a minimiser with loss 0); 8 views of a
    # smooth 16^3 phantom leave the high frequencies between the views undetermined: measured 0.0162
    # after 15 iterations (0.0148 after 40; from 1.0 at the start, no material)
    assert err < 0.03, err


def test_reconstruct_volume_gradient_is_the_loss_derivative(monkeypatch):
    # The loss is L = mean (tau - p)^2; its gradient from img.backward against central differences
    kappa, tf, cams, targets = _scene(n=8, views=2)
    seen = {}
    real = warpvol.inverse.reconstruct.minimize

    def capture(fun, x0, bounds, **kw):
        seen["fun"], seen["x0"] = fun, x0
        return real(fun, x0, bounds, **{**kw, "max_iterations": 1})

    monkeypatch.setattr(warpvol.inverse.reconstruct, "minimize", capture)
    wv.inverse.reconstruct_volume(targets, cams, kappa.shape, (1.0, 1.0, 1.0), tf, progress=False, threads=1)
    x = np.full(kappa.size, 0.05)
    loss, grad = seen["fun"](x)
    rng = np.random.default_rng(1)
    d = rng.standard_normal(x.size)
    h = 1e-3
    fd = (seen["fun"](x + h * d)[0] - seen["fun"](x - h * d)[0]) / (2 * h)
    # The loss is quadratic in x (kappa linear in s): central differences are exact up to float32
    # rounding of the renders (~1e-7 of tau over h = 1e-3: ~1e-4 relative); measured 2.8e-6
    assert np.isclose(float(grad @ d), fd, rtol=1e-4), (float(grad @ d), fd)


def test_gradient_at_the_lower_bound_is_one_sided(monkeypatch):
    # At x = lo (no material) the TF's derivative is the inward one: dL/dx . d for d >= 0 equals the
    # one-sided difference (4 L(h d) - L(2 h d) - 3 L(0)) / (2 h), exact for a quadratic up to float32
    # rounding of the renders (~1e-7 of tau over h = 1e-3: ~1e-4 relative); a zero gradient (the
    # clamped end's derivative) would stick every voxel at the bound
    kappa, tf, cams, targets = _scene(n=8, views=2)
    seen = {}
    real = warpvol.inverse.reconstruct.minimize

    def capture(fun, x0, bounds, **kw):
        seen["fun"] = fun
        return real(fun, x0, bounds, **{**kw, "max_iterations": 1})

    monkeypatch.setattr(warpvol.inverse.reconstruct, "minimize", capture)
    wv.inverse.reconstruct_volume(targets, cams, kappa.shape, (1.0, 1.0, 1.0), tf, progress=False, threads=1)
    fun = seen["fun"]
    x = np.zeros(kappa.size)
    d = np.random.default_rng(2).uniform(0.0, 1.0, x.size)
    h = 1e-3
    _, grad = fun(x)
    fd = (4 * fun(x + h * d)[0] - fun(x + 2 * h * d)[0] - 3 * fun(x)[0]) / (2 * h)
    assert fd < 0 and np.isclose(float(grad @ d), fd, rtol=1e-4), (float(grad @ d), fd)  # measured 1.3e-8


def test_backward_without_camera_is_bit_identical():
    kappa, tf, cams, targets = _scene(n=8, views=1)
    vol = wv.Volume(kappa.astype(np.float32))
    w = np.random.default_rng(3).standard_normal((cams[0].height, cams[0].width, 4)).astype(np.float32)
    grads = [wv.render(vol, tf, cams[0], model="absorption", requires_grad=True, early_termination=None,
                       threads=t).backward(w, camera=c) for t, c in ((1, True), (2, False))]
    assert grads[1].camera is None and grads[0].camera.shape == (3,)
    assert np.array_equal(grads[0].volume, grads[1].volume) and np.array_equal(grads[0].tf, grads[1].tf)
    with pytest.raises(TypeError, match="camera must be True or False"):
        wv.render(vol, tf, cams[0], requires_grad=True).backward(w, camera=1)


def test_reconstruct_ctrl_c_keeps_the_best(monkeypatch):
    kappa, tf, cams, targets = _scene(n=8, views=2)
    real = warpvol.rendering.render
    calls = [0]

    def render(*args, **kw):
        calls[0] += 1
        if calls[0] > 10:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(warpvol.rendering, "render", render)
    res = wv.inverse.reconstruct_volume(targets, cams, kappa.shape, (1.0, 1.0, 1.0), tf, max_iterations=40,
                                        progress=False, threads=1)
    # 2 renders per evaluation: 5 evaluations, the 6th interrupted
    assert res.interrupted and len(res.loss_history) == 5 and res.loss == min(res.loss_history)
    assert res.loss < res.loss_history[0]


def test_reconstruct_volume_rejects_bad_input():
    kappa, tf, cams, targets = _scene(n=8, views=2)
    args = (kappa.shape, (1.0, 1.0, 1.0), tf)
    with pytest.raises(ValueError, match="same length"):
        wv.inverse.reconstruct_volume(targets[:1], cams, *args)
    with pytest.raises(ValueError, match=r"targets\[0\] has shape \(4, 4\)"):
        wv.inverse.reconstruct_volume([np.zeros((4, 4))] * 2, cams, *args)
    with pytest.raises(ValueError, match="optical depths >= 0"):
        wv.inverse.reconstruct_volume([-np.ones((8, 9))] * 2, cams, *args)
    with pytest.raises(TypeError, match="sets 'model' itself"):
        wv.inverse.reconstruct_volume(targets, cams, *args, model="emission")
    with pytest.raises(ValueError, match="early_termination=None"):
        wv.inverse.reconstruct_volume(targets, cams, *args, early_termination=0.99)
    with pytest.raises(ValueError, match="shape must be"):
        wv.inverse.reconstruct_volume(targets, cams, (8, 8), (1.0, 1.0, 1.0), tf)
    with pytest.raises(TypeError, match="tf must be"):
        wv.inverse.reconstruct_volume(targets, cams, kappa.shape, (1.0, 1.0, 1.0), None)
    with pytest.raises(ValueError, match="init must be"):
        wv.inverse.reconstruct_volume(targets, cams, *args, init=np.zeros((2, 2, 2)))


def test_compare_table_plumbing():
    pytest.importorskip("skimage")
    rows = rs.compare(n=12, views=(6,), sart_iterations=(1, 2), max_iterations=2, threads=1)
    assert [(r["method"], r["iterations"]) for r in rows][:3] == [("fbp", 0), ("sart", 1), ("sart", 2)]
    assert rows[3]["method"] == "warpvol" and 1 <= rows[3]["iterations"] <= 2
    reference = rs.phantom_volume((12, 12, 12))
    angles = np.linspace(0.0, 180.0, 6, endpoint=False)
    sino = rs.sinogram(rs.phantom_projections(rs.axial_cameras((12, 12, 12), 1.0, angles), (12, 12, 12)), 12)
    # The FBP row is the relative error of iradon on the same sinogram (deterministic: equal to 1e-12)
    assert np.isclose(rows[0]["error"], rs.relative_error(rs.fbp(sino, angles)[0], reference), rtol=1e-12)
    assert all(np.isfinite(r["error"]) and r["error"] > 0 and r["seconds"] >= 0 for r in rows)
    assert "| 6 | sart | 2 |" in rs.format_table(rows)
    w = rows[3]
    assert len(w["curve"]) == len(w["curve_seconds"]) == w["iterations"]  # one entry per iteration
    assert all(0 < e < 2 for e in w["curve"]) and np.all(np.diff(w["curve_seconds"]) > 0)


def test_phantom_projections_against_a_numerical_chord(monkeypatch):
    # One rotated ellipsoid: the closed-form chord of every pixel against the indicator integrated
    # along the ray at 2e-3 steps (error at most one step per crossing: 4e-3 voxel)
    monkeypatch.setattr(rs, "ELLIPSOIDS", ((1.0, 0.5, 0.7, 0.6, 0.1, -0.2, 0.05, 30.0),))
    shape = (12, 12, 12)
    cam = rs.axial_cameras(shape, 1.0, [40.0])[0]
    p = rs.phantom_projections([cam], shape, kappa=1.0)[0]
    o, d = cam.rays()
    r = rs.RADIUS * 12
    centre = np.array([6.0, 6.0, 5.5]) + r * np.array([0.1, -0.2, 0.05])
    phi = np.radians(30.0)
    t = np.arange(0.0, 60.0, 2e-3) + 1e-3
    worst = 0.0
    for row, col in [(5, 6), (3, 4), (8, 9), (6, 2), (0, 0)]:
        q = o[row, col] + t[:, None] * d[row, col] - centre
        u = np.cos(phi) * q[:, 0] + np.sin(phi) * q[:, 1]  # the point in the ellipsoid's frame
        v = -np.sin(phi) * q[:, 0] + np.cos(phi) * q[:, 1]
        inside = (u / (0.5 * r)) ** 2 + (v / (0.7 * r)) ** 2 + (q[:, 2] / (0.6 * r)) ** 2 <= 1.0
        worst = max(worst, abs(inside.sum() * 2e-3 - p[row, col]))
    assert p.max() > 3.0 and worst < 4e-3, (p.max(), worst)
    vol = rs.phantom_volume(shape, kappa=1.0, supersample=4)
    # The cell average is in [0, 1] and its integral is the ellipsoid's volume 4/3 pi a b c r^3 up to
    # the boundary cells' 4^3 sampling (measured 0.3 %)
    assert vol.min() >= 0.0 and vol.max() <= 1.0
    assert np.isclose(vol.sum(), 4.0 / 3.0 * np.pi * 0.5 * 0.7 * 0.6 * r ** 3, rtol=2e-2)
