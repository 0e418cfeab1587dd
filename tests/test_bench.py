"""The benchmark runs end to end at a tiny size and reports complete, positive, finite numbers.

``run_bench`` / ``--targets`` is the perf-target table; ``run_sweep`` (the default of ``warpvol bench``)
the speed-against-accuracy sweep: its CSV / JSON columns, the Pareto fronts (checked against a
hand-made set and a brute-force dominance test) and the chart file are tested at a tiny size.
Speed itself is never asserted.
"""

import csv
import json
import math

import numpy as np
import pytest

import warpvol as wv
from warpvol.studies import bench
from warpvol.renderers import registry
from warpvol.indirect import peers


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
    assert bench.main(["--targets", "--size", "24", "--image", "24", "--repeats", "1", "--no-peers",
                       "--no-progress", "--no-rows", "-o", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["scene"]["shape"] == [24, 24, 24]
    assert data["summary"]["samples"] > 0
    assert "raycast, 1 thread" in capsys.readouterr().out


def test_targets_json_path_takes_a_directory(tmp_path):
    """``--targets -o DIR`` (the sweep's habit) writes ``DIR/targets.json``; a file path stays as given."""
    assert bench.targets_json_path(None) is None
    assert bench.targets_json_path(tmp_path) == tmp_path / "targets.json"
    assert bench.targets_json_path(tmp_path / "t.json") == tmp_path / "t.json"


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


def test_target_rows_tiny():
    """Every row of the issue-16 targets table is measured (at 16^3, 16^2, one round), beside its target,
    with finite positive numbers; the step row's per-sample diagnostic is its value over the sample-count
    ratio (exact arithmetic, 1e-12); the Pareto choice is the cheapest candidate within VTK's RMSE."""
    from warpvol.studies import target_rows

    ok, why = peers.offscreen_available("fixed_point")
    if not ok:
        pytest.skip(f"off-screen VTK volume rendering is unavailable here: {why}")
    res = target_rows.run_targets(size=16, image=16, first_size=16, repeats=1, cli_repeats=0, progress=False)
    assert [r["row"] for r in res["rows"]] == list(target_rows.TARGETS)
    for r in res["rows"]:
        assert r["target"].split()[0] in ("<=", "<")
        if r["row"].startswith("warpvol render"):  # subprocess rows, skipped with cli_repeats=0
            assert r["value"] is None and r["passed"] is None
            continue
        assert _positive_finite(r["value"]) and isinstance(r["passed"], bool), r
        if "spread" in r:
            assert r["spread"][0] <= r["value"] * (1 + 1e-12) and r["value"] <= r["spread"][1] * (1 + 1e-12), r
    step = next(r for r in res["rows"] if r["row"] == "raycast step 4 / step 1")
    n4, n1 = step["samples"]["numerator"], step["samples"]["denominator"]
    assert 0 < n4 < n1  # a step 4 voxels long takes fewer samples on the same rays
    assert math.isclose(step["time_per_sample_ratio"], step["value"] * n1 / n4, rel_tol=1e-12)
    assert "time per sample" in target_rows.format_targets(res)
    p = res["pareto"]
    qualifying = {k: c for k, c in p["candidates"].items() if c["rmse"] <= p["vtk_rmse"]}
    assert p["choice"] in qualifying  # a 1-voxel ray cast is far closer to the converged one than VTK
    assert p["candidates"][p["choice"]]["seconds"] == min(c["seconds"] for c in qualifying.values())
    assert math.isclose(p["ratio"], p["candidates"][p["choice"]]["seconds"] / p["vtk_seconds"])
    assert "Pareto" in target_rows.format_targets(res)


def test_zero_min_scene_is_empty_by_tf():
    """Half the cube (x < 0.5) holds exactly the field's minimum, where the TF opacity is exactly 0."""
    from warpvol.studies import target_rows

    vol = bench.bench_volume(12)
    zvol, tf = target_rows.zero_min_scene(vol)
    lo = float(vol.data.min())
    assert np.all(zvol.data[:, :, :6] == np.float32(lo)) and np.array_equal(zvol.data[:, :, 6:], vol.data[:, :, 6:])
    assert tf(lo)[3] == 0.0 and tf(lo + 0.01 * (float(vol.data.max()) - lo))[3] > 0.0  # rises from 0 there


def test_bad_peer():
    with pytest.raises(ValueError, match="fixed_point"):
        bench.run_bench(size=8, image=8, repeats=1, peers=("optix",), progress=False)


# --- sweeps ---------------------------------------------------------------------------------------------
def _dominated(i, t, e):
    return any(t[j] <= t[i] and e[j] <= e[i] and (t[j], e[j]) != (t[i], e[i]) for j in range(len(t)))


def test_pareto_front_hand_made():
    """Minimise (time, error): (0.5, 10), (1, 5), (2, 3), (4, 1) are optimal; (3, 4) and (5, 1) are
    dominated, the duplicate (2, 3) is kept once, NaN points never qualify."""
    t = [1.0, 2.0, 3.0, 4.0, 2.0, 5.0, 0.5, float("nan"), 6.0]
    e = [5.0, 3.0, 4.0, 1.0, 3.0, 1.0, 10.0, 0.0, float("nan")]
    assert bench.pareto_front(t, e) == [6, 0, 1, 3]
    assert bench.pareto_front([], []) == []
    with pytest.raises(ValueError, match="same length"):
        bench.pareto_front([1.0, 2.0], [1.0])


def test_pareto_front_matches_brute_force():
    rng = np.random.default_rng(5)
    t, e = rng.random(60).round(2), rng.random(60).round(2)  # rounding makes ties
    front = bench.pareto_front(t, e)
    assert list(np.argsort(t[front], kind="stable")) == list(range(len(front)))  # by time
    expect = {(t[i], e[i]) for i in range(60) if not _dominated(i, t, e)}
    assert {(t[i], e[i]) for i in front} == expect and len(front) == len(expect)


def test_peak_memory_counts_numpy_and_warp():
    from warpvol import _device

    wp = _device.warp()

    def work():
        a = np.ones(1_000_000)  # 8 MB numpy
        b = wp.zeros(1_000_000, dtype=wp.float32, device="cpu")  # 4 MB Warp
        return float(a[0]) + float(b.numpy()[0])

    value, py_bytes, warp_bytes = bench.peak_memory(work)
    assert value == 1.0
    assert py_bytes >= 8_000_000
    assert warp_bytes is None or warp_bytes >= 4_000_000


def test_sweep_points_are_the_product_of_the_specs_knobs():
    pts, dropped = bench.sweep_points("raycast", quick=True)
    q = registry.get("raycast").sweep_quick
    assert len(pts) == math.prod(len(v) for v in q.values()) and not dropped
    assert {tuple(sorted(p)) for p in pts} == {tuple(sorted(q))}
    full, _ = bench.sweep_points("raycast", quick=False)
    assert len(full) == math.prod(len(v) for v in registry.get("raycast").sweep.values())
    # A spec cannot declare a knob that is not an option (shear-warp has no step)
    with pytest.raises(ValueError, match="'step_voxels' needs method 'sw' to have a 'step' option"):
        wv.MethodSpec("sw", lambda *a, **k: None, sweep={"step_voxels": (1.0, 0.5)})


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """The sphere at 12^3, 16^2 images, quick knobs, every registered method, a fake 'gone' method and
    VTK mappers (gpu reported unavailable by a stubbed probe)."""
    out = tmp_path_factory.mktemp("sweep")
    mp = pytest.MonkeyPatch()
    real = peers.offscreen_available
    mp.setattr(peers, "offscreen_available",
               lambda mapper, **kw: (False, "stubbed: no GL here") if mapper == "gpu" else real(mapper, **kw))
    try:
        res = bench.run_sweep(out, quick=True, scenes=["sphere"], size=12, image=16, peers=("fixed_point", "gpu"),
                              progress=False, print_table=False)
    finally:
        mp.undo()
    return out, res


def test_sweep_outputs(tiny_sweep):
    out, res = tiny_sweep
    for key in ("config", "environment", "scenes", "compile", "skipped", "peers", "points", "pareto",
                "memory_note", "files"):
        assert key in res
    assert res["skipped"]["methods"] == {"auto": "no sweep knobs in its MethodSpec"}
    # CSV: the fixed columns, one row per point
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(bench.csv_columns(res["config"]["methods"]))
    assert len(rows) == len(res["points"])
    # JSON: the same points; every warpvol point complete and positive
    data = json.loads((out / "sweep.json").read_text())
    assert len(data["points"]) == len(res["points"])
    methods = {p["method"] for p in data["points"]}
    assert set(res["config"]["methods"]) <= methods
    for p in data["points"]:
        if p["method"].startswith("vtk_"):
            continue
        assert "error" not in p, p
        for key in ("rmse", "max_abs", "seconds", "kernel_seconds", "first_seconds", "peak_bytes",
                    "peak_python_bytes", "samples", "samples_per_second"):
            assert _positive_finite(p[key]), (p["label"], key, p[key])
        assert -1.0 <= p["ssim"] <= 1.0 and p["repeats"] >= 3 and p["reference"] == "exact"
        assert p["seconds_min"] <= p["seconds"] <= p["seconds_max"]
    # image_scale 0.5 renders a smaller image (scored after resizing to 16 x 16)
    assert {p["image"] for p in data["points"] if p.get("image_scale") == 0.5} == {8}
    # Pareto fronts agree with the definition
    for m, idx in res["pareto"]["sphere"].items():
        mine = [i for i, p in enumerate(res["points"]) if p["method"] == m and "rmse" in p]
        t = [res["points"][i]["seconds"] for i in mine]
        e = [res["points"][i]["rmse"] for i in mine]
        expect = {(t[k], e[k]) for k in range(len(mine)) if not _dominated(k, t, e)}
        assert {(res["points"][i]["seconds"], res["points"][i]["rmse"]) for i in idx} == expect
        assert all(res["points"][i]["pareto"] for i in idx)
    # chart written
    assert (out / "sweep.png").stat().st_size > 5000
    assert res["files"]["chart"].endswith("sweep.png")


def test_sweep_peers(tiny_sweep):
    _, res = tiny_sweep
    avail = res["peers"]["available"]["sphere"]
    assert avail["gpu"] == {"available": False, "detail": "stubbed: no GL here"}
    assert "step" in res["peers"]["parameter_mapping"]
    vtk = [p for p in res["points"] if p["method"] == "vtk_fixed_point"]
    if avail["fixed_point"]["available"]:
        steps = bench.sweep_knobs("raycast", quick=True)["step_voxels"]
        assert [p["step_voxels"] for p in vtk] == list(steps)
        assert all(_positive_finite(p["rmse"]) and _positive_finite(p["seconds"]) for p in vtk)
    assert "vtk_gpu: unavailable" in bench.format_sweep(res)


def test_sweep_cli_and_bad_arguments(tmp_path, capsys):
    out = tmp_path / "cli"
    assert bench.main(["--quick", "--scenes", "sphere", "--size", "10", "--image", "12", "--methods", "slicing2d",
                       "--no-peers", "--no-progress", "-o", str(out)]) == 0
    assert (out / "sweep.csv").exists() and (out / "sweep.json").exists() and (out / "sweep.png").exists()
    assert "slicing2d" in capsys.readouterr().out
    with pytest.raises(ValueError, match="repeats"):
        bench.run_sweep(tmp_path, repeats=2, progress=False)
    with pytest.raises(ValueError, match="scene"):
        bench.run_sweep(tmp_path, scenes=["moon"], methods=["slicing2d"], peers=(), progress=False)
    with pytest.raises(ValueError, match="method"):
        bench.run_sweep(tmp_path, methods=["raytrace"], progress=False)


def test_cli_rows_time_shipped_objects_that_compile_nothing():
    """The `warpvol render` rows (one round, the bundled CT head at 16^2): the shipped objects are built
    for exactly the modules the render loads, so the shipped cold run compiles no object into its
    empty kernel cache, while the run without them compiles at least one; every row has its runs
    (timings are not asserted)."""
    from warpvol import cli
    from warpvol.studies import target_rows

    rows = target_rows.cli_rows(1, args=["--size", "16"])
    keys = [k for k in target_rows.TARGETS if k.startswith("warpvol render")]
    assert sorted(rows) == sorted(keys) and len(keys) == 3
    for r in rows.values():
        assert len(r["runs"]) == 1 and _positive_finite(r["value"]) and r["spread"] == [r["value"], r["value"]]
    shipped = rows["warpvol render cold, shipped objects (s)"]
    assert shipped["modules"] == cli.command_modules(["--size", "16"]) and len(shipped["modules"]) >= 1
    assert shipped["cold_objects"] == [0]  # every module loaded from a shipped object
    assert rows["warpvol render cold (s)"]["cold_objects"][0] >= 1  # WARPVOL_KERNELS=off: compiled
    assert _positive_finite(shipped["warm"]["median"])


def test_command_modules_are_the_render_modules_of_the_command_line():
    """`cli.command_modules(argv)` names the modules `warpvol render ARGV` preloads: the packed shaded
    module alone for the default render (it also builds the gradient volume), the composite module
    unshaded, none for another method."""
    from warpvol import cli

    assert cli.command_modules() == ["warpvol.renderers.raycast_shaded_packed_kernel"]
    assert cli.command_modules(["--no-shading"]) == ["warpvol.renderers.raycast_composite_kernel"]
    assert cli.command_modules(["--method", "shearwarp"]) == []
