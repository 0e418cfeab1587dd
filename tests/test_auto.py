"""``wv.render(..., method="auto", tolerance=...)`` (warpvol.analysis.auto): validation, report, achieved error.

The achieved-error test uses scenes that are *not* in the calibration (auto_calibration.json lists
the sweep scenes it was fitted on): the bench volume (blobs and a thin shell) and the bundled MRI
head. Reference: ``warpvol.reference.converged`` (float64, step halved until successive images agree
to 2e-5) at the full image size.
"""

import json
import math

import numpy as np
import pytest

import warpvol as wv
from warpvol import assets, reference
from warpvol.studies import bench
from warpvol.analysis import auto, metrics

IMAGE = 40


@pytest.fixture(scope="module")
def scenes_not_calibrated():
    mri = assets.load_asset("mri_head_small_vtk")
    out = {"bench_blobs_shell": (bench.bench_volume(32), bench.bench_transfer_function()),
           "mri_head_small": (mri, wv.TransferFunction.preset("mri", range=mri.scalar_range))}
    cams = {k: wv.Camera.orbit(v[0], azimuth=35.0, elevation=25.0, width=IMAGE, height=IMAGE) for k, v in out.items()}
    refs = {k: reference.converged(*out[k], cams[k], tolerance=2e-5, max_levels=8) for k in out}
    return out, cams, refs


def test_calibration_file_is_shipped_and_names_its_scenes():
    data = json.loads(auto.CALIBRATION_FILE.read_text())
    assert data["calibrated_on"] and "raycast/post" in data["costs"]
    for entry in data["costs"].values():
        assert entry["seconds_per_sample"] > 0 and entry["overhead_seconds"] >= 0


@pytest.mark.parametrize("tol", [1e-2, 1e-3])
def test_achieved_error_within_tolerance(scenes_not_calibrated, tol):
    """RMSE(auto image, converged reference) <= tolerance on every uncalibrated scene (measured: 0.1 to
    0.5 x the tolerance); the estimate is within a factor 2 of the achieved error (measured 0.95 to 1.1)."""
    calibrated = set(json.loads(auto.CALIBRATION_FILE.read_text())["calibrated_on"])
    scenes, cams, refs = scenes_not_calibrated
    for name, (vol, tf) in scenes.items():
        assert name not in calibrated and vol.name not in calibrated
        ref = refs[name]
        assert ref.info["error_estimate"] < 0.1 * tol  # the reference is good enough to judge
        img = wv.render(vol, tf, cams[name], method="auto", tolerance=tol)
        rep = img.info["auto"]
        achieved = metrics.rmse(img.rgba, ref.rgba)
        assert achieved <= tol, (name, tol, rep["choice"], achieved)
        assert rep["expected_within_tolerance"]
        assert 0.5 * achieved <= rep["estimated_error"] <= 2.0 * achieved + 1e-6, (name, rep["estimated_error"], achieved)


def test_report_lists_choice_and_candidates(scenes_not_calibrated):
    scenes, cams, _ = scenes_not_calibrated
    vol, tf = scenes["bench_blobs_shell"]
    img = wv.render(vol, tf, cams["bench_blobs_shell"], method="auto")  # default tolerance
    rep = img.info["auto"]
    assert rep["tolerance"] == auto.DEFAULT_TOLERANCE
    assert img.info["method"] == rep["choice"]["method"] and img.info["requested_method"] == "auto"
    methods = {c["method"] for c in rep["candidates"]}
    assert {"raycast", "slicing2d", "slicing3d", "shearwarp"} <= methods
    ok = [c for c in rep["candidates"] if c["feasible"]]
    assert ok and all(auto.SAFETY * c["estimated_error"] <= rep["tolerance"] for c in ok)
    # the choice is the cheapest qualifying candidate
    assert rep["estimated_seconds"] == min(c["estimated_seconds"] for c in ok)
    assert 0.5 <= rep["order"] <= 3.0 and rep["probe"][0] <= auto.PROBE_SIZE
    assert math.isfinite(rep["estimated_error"]) and rep["seconds"] > 0
    # a tighter tolerance never picks a cheaper (estimated) render
    tight = wv.render(vol, tf, cams["bench_blobs_shell"], method="auto", tolerance=1e-3).info["auto"]
    assert tight["estimated_seconds"] >= rep["estimated_seconds"]
    assert tight["estimated_error"] <= 1e-3 / auto.SAFETY


def test_methods_restricts_candidates(scenes_not_calibrated):
    scenes, cams, _ = scenes_not_calibrated
    vol, tf = scenes["bench_blobs_shell"]
    cam = cams["bench_blobs_shell"].replace(width=24, height=24)
    img = wv.render(vol, tf, cam, method="auto", tolerance=0.05, methods=["slicing2d", "shearwarp"])
    assert {c["method"] for c in img.info["auto"]["candidates"]} <= {"slicing2d", "shearwarp"}
    assert img.info["method"] in ("slicing2d", "shearwarp")


@pytest.mark.parametrize("bad, exc", [(0.0, ValueError), (-0.01, ValueError), (float("nan"), ValueError),
                                      (float("inf"), ValueError), (1e-7, ValueError), ("0.01", TypeError),
                                      (True, TypeError), ([0.01], TypeError)])
def test_bad_tolerance(bad, exc):
    vol = wv.Volume(np.ones((4, 4, 4), np.float32))
    tf = wv.TransferFunction([(0, 1, 1, 1, 0.1), (2, 1, 1, 1, 0.1)])
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=8, height=8)
    with pytest.raises(exc, match="tolerance"):
        wv.render(vol, tf, cam, method="auto", tolerance=bad)


def test_bad_options():
    vol = wv.Volume(np.ones((4, 4, 4), np.float32))
    tf = wv.TransferFunction([(0, 1, 1, 1, 0.1), (2, 1, 1, 1, 0.1)])
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=8, height=8)
    # step is a contract option auto lacks (it chooses the step): ValueError naming who has it
    with pytest.raises(ValueError, match="'auto' does not support option 'step'; methods that do: raycast, slicing3d"):
        wv.render(vol, tf, cam, method="auto", step=0.5)
    with pytest.raises(TypeError, match="valid: model, device, methods, threads, tolerance"):
        wv.render(vol, tf, cam, method="auto", radius=0.5)
    with pytest.raises(ValueError, match="emission_absorption"):
        wv.render(vol, tf, cam, method="auto", model="mip")
    with pytest.raises(ValueError, match="raycast"):
        wv.render(vol, tf, cam, method="auto", methods=["raytrace"])
    with pytest.raises(TypeError, match="Volume"):
        wv.render(np.ones((4, 4, 4)), tf, cam, method="auto")


def test_fit_calibration_on_hand_made_points(tmp_path):
    """seconds = 0.002 + 1e-8 samples exactly -> the fit returns those; a VTK row is ignored."""
    pts = [{"method": "slicing2d", "samples": s, "seconds": 0.002 + 1e-8 * s} for s in (1e4, 1e5, 1e6)]
    pts += [{"method": "raycast", "classification": "preintegrated", "samples": s, "seconds": 3e-8 * s}
            for s in (2e4, 2e5, 2e6)]
    pts.append({"method": "vtk_gpu", "samples": 10, "seconds": 1.0})
    fit = auto.fit_calibration(pts)
    assert set(fit) == {"slicing2d", "raycast/preintegrated"}
    assert fit["slicing2d"]["overhead_seconds"] == pytest.approx(0.002, rel=1e-6)
    assert fit["slicing2d"]["seconds_per_sample"] == pytest.approx(1e-8, rel=1e-6)
    assert fit["raycast/preintegrated"]["seconds_per_sample"] == pytest.approx(3e-8, rel=1e-6)
    path = auto.write_calibration({"scenes": {"a": {}}, "points": pts}, tmp_path / "cal.json")
    data = json.loads(path.read_text())
    assert data["calibrated_on"] == ["a"] and "slicing2d" in data["costs"]
    assert auto.calibration(path)["slicing2d"]["points"] == 3


def test_fit_calibration_recovers_a_line_and_never_goes_negative():
    """``fit_calibration`` is non-negative least squares on ``(1, samples)``.

    Exact points on ``t = 2e-3 + 1e-8 n`` give back both numbers (to float64 rounding of the scaled
    fit, 1e-9 relative here). Points whose unconstrained line has a negative intercept
    (``t = 1e-8 n - 1e-3``) get overhead 0 and the least-squares slope through the origin,
    ``sum(n t) / sum(n^2)`` (the constrained optimum, closed form).
    """
    n = np.array([1e4, 4e4, 1.6e5, 6.4e5])
    rows = [{"method": "raycast", "classification": None, "samples": x, "seconds": 2e-3 + 1e-8 * x} for x in n]
    fit = auto.fit_calibration(rows)["raycast/post"]
    assert fit["points"] == 4
    assert abs(fit["overhead_seconds"] - 2e-3) <= 1e-9 * 2e-3 + 1e-15
    assert abs(fit["seconds_per_sample"] - 1e-8) <= 1e-9 * 1e-8
    t = 1e-8 * n - 1e-3
    t[0] = 1e-5  # keep every time positive; the line still wants a negative intercept
    rows = [{"method": "shearwarp", "samples": x, "seconds": y} for x, y in zip(n, t)]
    fit = auto.fit_calibration(rows)["shearwarp"]
    assert fit["overhead_seconds"] == 0.0
    assert abs(fit["seconds_per_sample"] - float(n @ t / (n @ n))) <= 1e-9 * fit["seconds_per_sample"]


def test_calibration_points_time_every_cost_key_at_three_sizes():
    """``calibration_points`` gives one row per (scene, cost key, image size), each with the render's
    sample count growing with the image where the method samples per pixel (ray casting: 4x the pixels,
    at least 2x the samples on this blob), the same where it samples per voxel (shear-warp), and the
    fastest time <= the median time."""
    from warpvol.studies.calibration import COST_SETTINGS, calibration_points

    vol, tf = bench.bench_volume(16), bench.bench_transfer_function()
    rows = calibration_points({"blob": {"volume": vol, "tf": tf}}, methods={"raycast", "shearwarp"}, repeats=1,
                              image_sizes=(16, 32), progress=False)
    keys = [(m, o.get("classification")) for m, o in COST_SETTINGS if m in ("raycast", "shearwarp")]
    assert [(r["method"], r["classification"]) for r in rows] == [k for k in keys for _ in (16, 32)]
    for small, large in zip(rows[::2], rows[1::2]):
        assert (small["image"], large["image"]) == (16, 32)
        factor = 2 if small["method"] == "raycast" else 1
        assert large["samples"] >= factor * small["samples"] > 0
    assert all(0 < r["seconds"] <= r["seconds_median"] for r in rows)
    fit = auto.fit_calibration(rows)
    assert set(fit) == {"raycast/post", "raycast/preintegrated", "shearwarp"}
