"""The benchmark runs end to end at a tiny size and reports complete, positive, finite numbers."""

import json
import math

import numpy as np
import pytest

from warpvol import bench, peers


def _positive_finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_run_bench_tiny(capsys):
    res = bench.run_bench(size=32, image=32, repeats=1, peers=(), progress=False)
    for key in ("scene", "environment", "raycast", "peers", "ratios", "summary"):
        assert key in res
    rc = res["raycast"]
    assert _positive_finite(rc["first_seconds"])
    assert rc["kernel_cache"] in ("cold", "warm", "in_process", "unknown")
    for cfg, threads in (("threads_1", 1), ("threads_all", res["environment"]["threads_all"])):
        r = rc[cfg]
        assert r["threads"] == threads
        for key in ("seconds", "kernel_seconds", "samples", "samples_per_second", "kernel_samples_per_second"):
            assert _positive_finite(r[key]), (cfg, key, r[key])
    # Same scene, same work whatever the thread count
    assert rc["threads_1"]["samples"] == rc["threads_all"]["samples"]
    assert _positive_finite(res["ratios"]["speedup_all_threads"])
    assert res["peers"] == {}
    assert all(_positive_finite(v) for v in res["summary"].values())
    assert res["scene"]["shape"] == [32, 32, 32] and res["scene"]["image"] == [32, 32]
    assert "samples/s" in capsys.readouterr().out  # the table was printed


def test_bench_volume_is_deterministic_and_smooth():
    a, b = bench.bench_volume(64), bench.bench_volume(64)
    assert a.data.dtype == np.float32 and a.shape == (64, 64, 64)
    np.testing.assert_array_equal(a.data, b.data)
    np.testing.assert_allclose(a.bounds, [[0, 0, 0], [1, 1, 1]])
    lo, hi = a.scalar_range
    assert lo >= 0.0 and 0.8 < hi < 1.5
    # Smooth from 64^3 up (the shell's Gaussian profile is 1.6 voxels wide there): neighbouring
    # voxels differ by a fraction of the range
    assert np.abs(np.diff(a.data, axis=2)).max() < 0.2 * hi


def test_main_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--size", "24", "--image", "24", "--repeats", "1", "--no-peers", "--no-progress",
                       "-o", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["scene"]["shape"] == [24, 24, 24]
    assert data["summary"]["samples"] > 0
    assert "raycast, 1 thread" in capsys.readouterr().out


def test_peer_fixed_point_tiny():
    ok, why = peers.offscreen_available("fixed_point")
    if not ok:
        pytest.skip(f"off-screen VTK volume rendering is unavailable here: {why}")
    res = bench.run_bench(size=24, image=24, repeats=1, peers=("fixed_point",), progress=False,
                          print_table=False)
    entry = res["peers"]["vtk_fixed_point"]
    for key in ("seconds", "first_seconds", "rmse", "alpha_rmse"):
        assert _positive_finite(entry[key]), (key, entry[key])
    assert entry["rmse"] < 0.05
    assert _positive_finite(res["ratios"]["raycast_all_threads / vtk_fixed_point"])


def test_bad_peer():
    with pytest.raises(ValueError, match="fixed_point"):
        bench.run_bench(size=8, image=8, repeats=1, peers=("optix",), progress=False)
