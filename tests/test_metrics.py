"""warpvol.analysis.metrics against hand-computed values (tolerances in the comments)."""

import math

import numpy as np
import pytest

import warpvol as wv
from warpvol.analysis import metrics


def test_rmse_max_abs_hand_values():
    a = np.array([0.0, 0.0, 1.0, 2.0])
    b = np.array([3.0, -4.0, 1.0, 2.0])
    # rmse = sqrt((9 + 16 + 0 + 0) / 4) = 2.5 exactly; max |a - b| = 4
    assert metrics.rmse(a, b) == 2.5
    assert metrics.max_abs(a, b) == 4.0
    assert metrics.rmse(a, a) == 0.0 and metrics.max_abs(a, a) == 0.0


def test_psnr_hand_values():
    a = np.zeros((2, 2, 4))
    b = np.full((2, 2, 4), 0.1)
    # MSE = 0.01: PSNR = 10 log10(1 / 0.01) = 20 dB; with range 2: 10 log10(4 / 0.01) = 26.0206 dB (1e-12)
    assert metrics.psnr(a, b) == pytest.approx(20.0, abs=1e-12)
    assert metrics.psnr(a, b, data_range=2.0) == pytest.approx(10 * math.log10(400.0), abs=1e-12)
    assert metrics.psnr(a, a) == math.inf  # identical images
    with pytest.raises(ValueError):
        metrics.psnr(a, b, data_range=0.0)


def test_error_map_is_channel_max():
    a = np.zeros((2, 3, 4))
    b = np.zeros((2, 3, 4))
    b[0, 1, 2] = -0.5
    b[0, 1, 0] = 0.25
    b[1, 2, 3] = 0.125
    emap = metrics.error_map(a, b)
    expect = np.zeros((2, 3))
    expect[0, 1] = 0.5
    expect[1, 2] = 0.125
    assert emap.shape == (2, 3) and np.array_equal(emap, expect)  # exact: max of |differences|
    assert np.array_equal(metrics.error_map(a[..., 0], b[..., 0]), np.abs(b[..., 0]))  # 2-D input


def test_nan_and_inf_handling():
    a = np.array([np.nan, 1.0, np.inf, 2.0])
    b = np.array([np.nan, 1.5, np.inf, 2.0])
    # Both NaN and equal infinities agree (0); the only difference is 0.5 -> rmse = 0.5 / 2 = 0.25
    assert metrics.max_abs(a, b) == 0.5
    assert metrics.rmse(a, b) == 0.25
    c = np.array([1.0, 1.0, np.inf, 2.0])
    # A NaN in one image only is an infinite error, never a silent NaN
    assert metrics.max_abs(a, c) == math.inf and metrics.rmse(a, c) == math.inf
    assert metrics.psnr(a, c) == -math.inf
    d = np.array([np.nan, 1.0, -np.inf, 2.0])
    assert metrics.max_abs(a, d) == math.inf  # +inf vs -inf


def test_ssim_hand_values():
    a = np.full((9, 9), 0.5)
    b = np.full((9, 9), 0.25)
    # Constant images: variances and covariance vanish, so
    # SSIM = (2 mu_a mu_b + C1) / (mu_a^2 + mu_b^2 + C1), C1 = (0.01 L)^2 = 1e-4 (1e-12)
    c1 = 1e-4
    expect = (2 * 0.5 * 0.25 + c1) / (0.25 + 0.0625 + c1)
    assert metrics.ssim(a, b) == pytest.approx(expect, abs=1e-12)
    rng = np.random.default_rng(0)
    img = rng.random((16, 16, 4))
    assert metrics.ssim(img, img) == pytest.approx(1.0, abs=1e-12)  # identical: exactly 1
    assert metrics.ssim(img, rng.random((16, 16, 4))) < 0.5  # unrelated noise is dissimilar
    assert metrics.ssim(img[:5, :5, :3], img[:5, :5, :3]) == pytest.approx(1.0, abs=1e-12)  # window shrinks to 5


def test_ssim_nan_rules():
    a = np.random.default_rng(1).random((8, 8))
    b = a.copy()
    a[2, 3] = b[2, 3] = np.nan
    assert metrics.ssim(a, b) == pytest.approx(1.0, abs=1e-12)  # shared NaN -> 0 in both: identical
    b[4, 4] = np.nan
    with pytest.raises(ValueError):
        metrics.ssim(a, b)
    with pytest.raises(ValueError):
        metrics.ssim(np.zeros((2, 2)), np.zeros((2, 2)))  # too small for any window


def test_accepts_images():
    rgba = np.zeros((4, 5, 4), dtype=np.float32)
    other = rgba.copy()
    other[1, 2] = (0.5, 0.0, 0.0, 0.5)
    ia, ib = wv.Image(rgba), wv.Image(other)
    assert metrics.max_abs(ia, ib) == 0.5
    assert metrics.rmse(ia, other) == pytest.approx(math.sqrt(0.5 / 80), abs=1e-15)  # 2 * 0.25 / 80
    assert metrics.error_map(ia, ib)[1, 2] == 0.5
    assert metrics.ssim(ia, ia) == pytest.approx(1.0, abs=1e-12)


def test_shape_and_type_errors():
    with pytest.raises(ValueError):
        metrics.rmse(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(TypeError):
        metrics.max_abs(object(), np.zeros(2))
    with pytest.raises(ValueError):
        metrics.error_map(np.zeros((2, 2, 2, 2)), np.zeros((2, 2, 2, 2)))


def test_convergence_order():
    steps = [1.0, 0.5, 0.25, 0.125]
    # error = 3 h^2 -> slope exactly 2; error = 0.1 h^1.5 -> 1.5 (least squares on exact powers, 1e-12)
    assert metrics.convergence_order(steps, [3 * h * h for h in steps]) == pytest.approx(2.0, abs=1e-12)
    assert metrics.convergence_order(steps, [0.1 * h ** 1.5 for h in steps]) == pytest.approx(1.5, abs=1e-12)
    # Hand least squares: x = log(1, 2, 4)/log 2... slope of (0, 1, 3) on (0, 1, 2) in log2 units = 1.5
    assert metrics.convergence_order([1, 2, 4], [1, 2, 8]) == pytest.approx(1.5, abs=1e-12)
    for bad in (([1.0], [1.0]), ([1, 2], [1, 0]), ([1, 1], [1, 2]), ([1, 2], [1, 2, 3])):
        with pytest.raises(ValueError):
            metrics.convergence_order(*bad)
