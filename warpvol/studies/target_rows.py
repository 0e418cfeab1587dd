"""The issue-16 target rows of ``warpvol bench --targets``: every row timed in one process, against its target.

:func:`run_targets` measures each row of :data:`TARGETS` and returns them with the target beside the
measured value and ``passed``. How each kind of row is measured:

- **Ratios to VTK** (``vtk_fixed_point``, :func:`warpvol.indirect.peers.render_vtk`, same volume, TF,
  camera and sample distance; VTK's own gradient shading for the shaded rows, which are measured with
  ``gradient="central"`` (the default) and ``"cached"`` (VTK's route: a per-voxel gradient volume,
  16 B/voxel, built once per volume in the warm-up call)): the configurations of a
  scene are interleaved, ``repeats`` rounds of one render each (the order reversed every other round,
  each configuration rendered once before as a warm-up); a row's ``value`` is the ratio of the medians,
  ``ratio_of_mins`` that of the minima, ``spread`` the range of the per-round ratios. The step row also
  holds, as a diagnostic without a target, each step's ``samples`` (``info["samples"]``) and
  ``time_per_sample_ratio``, its value over their ratio: what one sample costs at step 4 against step 1.
- **Scenes**: ``bench`` is :func:`~warpvol.studies.targets.bench_volume` with its transfer function;
  ``zero_min`` the same field with the half ``x < 0.5`` set to the field's minimum and a TF whose opacity
  rises linearly from 0 at that minimum (to 0.6 at the maximum, viridis, per 0.05 world units), so
  half the cube is empty only because the TF is 0 there.
- **First frames** (``first_size^3``, default 512): a process whose kernels are loaded renders a
  volume it has not seen (a new :class:`~warpvol.Volume`, so no per-volume set-up is cached), then
  renders it once more warm; ``repeats`` such rounds, each with a new volume, and the ratio is the
  median first frame over the median warm frame.
- **TF change** (shear-warp): a frame with a transfer function not seen before (the bench TF with its
  opacity scaled by ``1 - 0.02 k``), over the median warm frame; ``repeats`` changes.
- **Peak memory**: :func:`warpvol.studies.sweep.peak_memory` (tracemalloc's peak plus Warp's native
  peak, :func:`warpvol._device.peak_tracker`) of one render of a new volume, over the volume's bytes.
- **Command line** (:func:`cli_rows`): wall time of ``python -m warpvol.cli render -o FILE`` (the
  bundled CT head, 256^2, shaded) in a subprocess, ``cli_repeats`` runs of each, interleaved: cold (a
  fresh, empty ``WARP_CACHE_PATH``) without shipped objects (``WARPVOL_KERNELS=off``: a source
  checkout), cold with the shipped CPU objects of the modules the render loads (built first into a
  temporary directory, ``kernel_store.build``: what a wheel user meets) and warm; seconds, median,
  min and max.
- **Pareto headline** (``result["pareto"]``): the time at equal error on the bench scene: each candidate
  (ray casting at 1 to 16 voxels, shear-warp, 2-D and 3-D slicing, splatting) is scored by its RMSE
  against a converged ray cast (1/8 of the step, exact TF at every sample, the same early
  termination), and the cheapest one whose RMSE is no worse than VTK ``fixed_point`` at one voxel is
  reported as a ratio of median times to VTK's (aim <= 0.25).
"""

from __future__ import annotations

import gc
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from .. import _parallel
from ..analysis import metrics
from ..indirect import peers as _peers
from ..rendering import render
from ..renderers import spare_buffer
from ..scene.camera import Camera
from ..scene.lighting import Phong
from ..scene.transfer import TransferFunction
from ..scene.volume import Volume
from .sweep import peak_memory
from .targets import _OPACITY, _UNIT_DISTANCE, bench_transfer_function, bench_volume

__all__ = ["TARGETS", "run_targets", "format_targets", "cli_render_seconds", "cli_rows", "zero_min_scene"]

#: row key -> (description, comparison, target). Ratios are warpvol / VTK fixed_point unless said.
TARGETS = {
    "raycast / vtk, bench": ("unshaded raycast / VTK fixed_point, bench scene", "<=", 0.6),
    "raycast / vtk, zero_min": ("unshaded raycast / VTK, TF from 0 at the minimum, half the cube there",
                                "<=", 0.7),
    "shaded raycast / vtk shaded, bench": ("shaded raycast (Phong, central) / VTK fixed_point shaded, bench", "<=", 1.0),
    "shaded raycast / vtk shaded, zero_min": ("shaded raycast / VTK fixed_point shaded, zero_min", "<=", 1.0),
    "shaded raycast (cached) / vtk shaded, bench": ("the same with gradient='cached' (the central differences "
                                                    "per voxel, 16 B/voxel, built once) / VTK shaded, bench",
                                                    "<=", 1.0),
    "shaded raycast (cached) / vtk shaded, zero_min": ("the same with gradient='cached', zero_min", "<=", 1.0),
    "raycast step 4 / step 1": ("raycast time at step 4 voxels / at step 1 (bench)", "<=", 0.35),
    "shearwarp / vtk, bench": ("shear-warp / VTK, bench scene", "<=", 0.3),
    "shearwarp / vtk, zero_min": ("shear-warp / VTK, zero_min scene", "<=", 0.3),
    "shearwarp tf change / warm": ("shear-warp frame after a TF change / its warm frame", "<=", 3.0),
    "shearwarp first frame / warm": ("shear-warp first frame at first_size^3 / warm, kernels loaded, new volume",
                                     "<=", 3.0),
    "shearwarp peak memory / volume bytes": ("shear-warp peak memory / volume bytes", "<=", 6.0),
    "splatting / vtk": ("splatting / VTK, bench scene", "<=", 3.0),
    "splatting peak memory / volume bytes": ("splatting peak memory / volume bytes", "<=", 4.0),
    "slicing3d / vtk": ("slicing3d / VTK, bench scene", "<=", 1.5),
    "raycast first frame / warm": ("raycast first frame at first_size^3 / warm, kernels loaded, new volume",
                                   "<=", 1.5),
    "raycast fwd+bwd / fwd": ("requires_grad raycast: forward + img.backward / forward, bench at (size/2)^3 -> "
                              "(image/2)^2", "<=", 3.0),
    "raycast fwd+bwd / fwd, tf only": ("the same with img.backward(w, camera=False, volume=False), the gradients a "
                                       "TF fit uses", "<=", 3.0),
    "raycast backward peak (MiB)": ("extra peak memory of img.backward, bench at size^3 -> image^2, MiB", "<=", 300.0),
    "warpvol render cold (s)": ("`warpvol render` with an empty kernel cache, no shipped objects (a source "
                                "checkout), seconds", "<", 5.0),
    "warpvol render cold, shipped objects (s)": ("`warpvol render` with an empty kernel cache and the shipped "
                                                 "CPU objects of its modules (what a wheel user meets), seconds",
                                                 "<", 5.0),
    "warpvol render warm (s)": ("`warpvol render` warm, seconds", "<", 1.0),
}
PARETO_AIM = 0.25
#: Ray-casting sample distances (voxels) of the Pareto candidates: the cheapest setting within VTK's
#: error is searched up to 16 voxels, where the bench scene's RMSE (1.8e-3 at 256^3 -> 256^2) nears
#: VTK fixed_point's at one voxel (3e-3 to 5e-3)
PARETO_STEPS = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0)


def zero_min_scene(vol):
    """The ``zero_min`` scene from a bench volume: ``(volume, tf)`` (see the module docstring).

    Parameters
    ----------
    vol : Volume
        A :func:`~warpvol.studies.targets.bench_volume`.
    """
    data = np.array(vol.data, dtype=np.float32)
    lo, hi = float(data.min()), float(data.max())
    data[:, :, : data.shape[2] // 2] = lo
    zvol = Volume(data, spacing=vol.spacing, origin=vol.origin, name=f"{vol.name}_zero_min")
    tf = TransferFunction.from_colormap("viridis", opacity=((lo, 0.0), (hi, 0.6)), range=(lo, hi),
                                        unit_distance=_UNIT_DISTANCE)
    return zvol, tf


def _stats(values):
    return {"median": statistics.median(values), "min": min(values), "max": max(values),
            "runs": [float(v) for v in values]}


def _interleaved(configs, repeats):
    """``repeats`` rounds of one call of every ``configs[name]() -> seconds``, order reversed every other
    round, after one warm-up call each: ``{name: runs}``."""
    for fn in configs.values():
        fn()
    runs = {k: [] for k in configs}
    for r in range(repeats):
        for k in (list(configs) if r % 2 == 0 else list(configs)[::-1]):
            runs[k].append(float(configs[k]()))
    return runs


def _ratio_row(runs, num, den):
    a, b = runs[num], runs[den]
    per_round = [x / y for x, y in zip(a, b)]
    return {"value": statistics.median(a) / statistics.median(b), "ratio_of_mins": min(a) / min(b),
            "spread": [min(per_round), max(per_round)], "numerator": _stats(a), "denominator": _stats(b)}


def cli_render_seconds(repeats, *, args=(), env=None, variants=None):
    """Wall seconds of ``python -m warpvol.cli render`` in subprocesses: ``{"cold": runs, "warm": runs}``.

    Cold and warm runs alternate; a cold run gets a fresh, empty ``WARP_CACHE_PATH``, a warm one a
    cache filled by a run before the timed ones. Python's bytecode cache is warm for both, as after
    ``pip install`` (which compiles it): every run writes and reads it under one
    ``PYTHONPYCACHEPREFIX`` in the temporary directory (``PYTHONDONTWRITEBYTECODE`` is dropped), so
    a source checkout or an environment that disables bytecode files is timed as an installed package.

    Parameters
    ----------
    repeats : int
        Runs of each.
    args : sequence of str
        Extra ``warpvol render`` arguments (paths absolute: the runs start in a temporary directory,
        since ``python -m`` puts the current directory ahead of ``PYTHONPATH``).
    env : dict, optional
        The environment (default this process's; ``PYTHONPATH`` is passed on).
    variants : dict, optional
        ``{label: {"env": dict, "args": sequence}}`` (each key optional, defaulting to ``env`` and
        ``args``): time every variant, interleaved (each round runs every variant cold, then warm,
        in reversed order every other round), for a before / after comparison in one run (e.g. two
        ``PYTHONPATH`` checkouts). Then the result is ``{label: {"cold": runs, "warm": runs}}``.

    Each result also holds ``"cold_objects"``: per cold run, the CPU objects (``.o``) Warp compiled
    into its kernel cache (0: every module came from a shipped object).
    """
    env = dict(os.environ if env is None else env)
    single = variants is None
    variants = {"": {}} if single else dict(variants)
    out = {label: {"cold": [], "warm": [], "cold_objects": []} for label in variants}
    with tempfile.TemporaryDirectory(prefix="warpvol-cli-") as tmp:
        png = os.path.join(tmp, "render.png")

        def spec(k, label):
            v = variants[label]
            e = {k: x for k, x in v.get("env", env).items() if k != "PYTHONDONTWRITEBYTECODE"}
            e["PYTHONPYCACHEPREFIX"] = os.path.join(tmp, "pycache")
            cmd = [sys.executable, "-m", "warpvol.cli", "render", "-o", png, *v.get("args", args)]
            return cmd, dict(e, WARP_CACHE_PATH=os.path.join(tmp, f"{k}-cache"))

        def run(cmd, e):
            t0 = time.perf_counter()
            # in the temporary directory: `python -m` puts the current directory first on sys.path,
            # where a checkout would shadow the variant's PYTHONPATH
            res = subprocess.run(cmd, env=e, capture_output=True, text=True, cwd=tmp)
            dt = time.perf_counter() - t0
            if res.returncode != 0:
                raise RuntimeError(f"warpvol render failed ({res.returncode}): {res.stderr.strip()[-400:]}")
            return dt

        labels = list(variants)
        for n, label in enumerate(labels):
            run(*spec(f"warm-{n}", label))  # fills the warm cache
        for i in range(repeats):
            for label in (labels if i % 2 == 0 else labels[::-1]):
                n = labels.index(label)
                cmd, e = spec(f"cold-{n}-{i}", label)
                out[label]["cold"].append(run(cmd, e))
                out[label]["cold_objects"].append(_compiled_objects(e["WARP_CACHE_PATH"]))
                out[label]["warm"].append(run(*spec(f"warm-{n}", label)))
    return out[""] if single else out


def _compiled_objects(cache):
    """The number of compiled CPU objects (``.o`` files) in a Warp kernel cache directory."""
    return sum(name.endswith(".o") for _, _, names in os.walk(cache) for name in names)


def cli_rows(repeats, *, args=(), env=None):
    """The ``warpvol render`` rows of :data:`TARGETS`: cold without shipped objects, cold with them, warm.

    First builds, into a temporary directory, the shipped CPU objects (``kernel_store.build``, the
    CLI's precompiled-header setting, an empty kernel cache) of just the modules the render loads
    (:func:`warpvol.cli.command_modules`); then :func:`cli_render_seconds` times the variants
    ``"none"`` (``WARPVOL_KERNELS=off``) and ``"shipped"`` (``WARPVOL_KERNELS`` that directory),
    interleaved. The warm row is the ``"none"`` variant's warm runs (a filled kernel cache).

    Parameters
    ----------
    repeats : int
        Runs of each variant, cold and warm.
    args : sequence of str
        Extra ``warpvol render`` arguments (as :func:`cli_render_seconds`).
    env : dict, optional
        The environment (default this process's).

    Returns
    -------
    dict
        Row key -> row (``value`` the median seconds, ``spread`` min and max, the runs); the cold
        rows also give ``cold_objects`` per run, the shipped row ``modules`` (the Warp modules
        shipped) and ``warm`` (its warm runs: the shipped objects loaded again).
    """
    from .. import cli, kernel_store

    env = dict(os.environ if env is None else env)
    modules = cli.command_modules(args)
    with tempfile.TemporaryDirectory(prefix="warpvol-shipped-") as shipped:
        kernel_store.build(shipped, modules=modules, precompiled_headers=(False,), fresh=True)
        runs = cli_render_seconds(repeats, args=args, variants={
            "none": {"env": dict(env, WARPVOL_KERNELS="off")},
            "shipped": {"env": dict(env, WARPVOL_KERNELS=shipped)}})

    def row(values, **extra):
        s = _stats(values)
        return {"value": s["median"], "spread": [s["min"], s["max"]], **s, **extra}

    return {"warpvol render cold (s)": row(runs["none"]["cold"], cold_objects=runs["none"]["cold_objects"]),
            "warpvol render cold, shipped objects (s)": row(
                runs["shipped"]["cold"], cold_objects=runs["shipped"]["cold_objects"], modules=modules,
                warm=_stats(runs["shipped"]["warm"])),
            "warpvol render warm (s)": row(runs["none"]["warm"])}


def _first_frame(vol, tf, cam, method, repeats, options):
    """First-frame seconds of new volumes in a process whose kernels are loaded, over the warm median.

    ``repeats`` rounds, each with a :class:`~warpvol.Volume` the process has not seen (nothing cached
    for it): its first frame, then one warm frame of it. One first frame against a warm median moved
    the ratio by +-0.3 on the shared machine (warm 512^3 frames ranged 0.86-1.34 s in one process), so
    the row is the median first frame over the median warm frame; ``spread`` is the per-round range.
    """
    firsts, warm, per_round = [], [], []
    for _ in range(max(1, repeats)):
        fresh = Volume(vol.data, spacing=vol.spacing, origin=vol.origin, name=vol.name)  # nothing cached for it
        first = float(render(fresh, tf, cam, method=method, **options).info["seconds"])
        again = float(render(fresh, tf, cam, method=method, **options).info["seconds"])
        del fresh  # its per-volume set-up (grids, classified stacks) goes before the next round's
        gc.collect()
        firsts.append(first)
        warm.append(again)
        per_round.append(first / again)
    return {"value": statistics.median(firsts) / statistics.median(warm),
            "ratio_of_mins": min(firsts) / min(warm), "spread": [min(per_round), max(per_round)],
            "first_seconds": statistics.median(firsts), "first": _stats(firsts), "warm": _stats(warm)}


def _peak_ratio(vol, tf, cam, method, options):
    fresh = Volume(vol.data, spacing=vol.spacing, origin=vol.origin, name=vol.name)
    spare_buffer.release()  # the render allocates its stack (not an earlier volume's released buffer)
    _, py_bytes, warp_bytes = peak_memory(lambda: render(fresh, tf, cam, method=method, **options))
    total = py_bytes + (warp_bytes or 0)
    return {"value": total / vol.data.nbytes, "peak_python_bytes": py_bytes, "peak_warp_bytes": warp_bytes,
            "volume_bytes": int(vol.data.nbytes)}


def _backward_rows(size, image, repeats, ray):
    """The ``requires_grad`` rows: median (forward + backward) / median forward seconds at
    ``(size / 2)^3 -> (image / 2)^2``, every gradient and the TF's alone (interleaved); the peak
    allocations of one full ``img.backward`` at ``size^3 -> image^2``."""
    def scene(n, px):
        v = bench_volume(n)
        return v, Camera.orbit(v, azimuth=30.0, elevation=20.0, width=px, height=px)

    tf = bench_transfer_function()
    v, cam = scene(max(2, size // 2), max(1, image // 2))
    opt = dict(ray, step=ray["step"] * float(np.min(v.spacing)), requires_grad=True)
    w = np.ones((cam.height, cam.width, 4), np.float32)
    fwd, both = {"all": [], "tf": []}, {"all": [], "tf": []}
    for _ in range(repeats + 1):  # the first round warms up
        for key, flags in (("all", {}), ("tf", {"camera": False, "volume": False})):
            img = render(v, tf, cam, method="raycast", **opt)
            t0 = time.perf_counter()
            img.backward(w, **flags)
            both[key].append(float(img.info["seconds"]) + time.perf_counter() - t0)
            fwd[key].append(float(img.info["seconds"]))
    ratios = [_ratio_row({"both": both[key][1:], "forward": fwd[key][1:]}, "both", "forward") for key in ("all", "tf")]
    v, cam = scene(size, image)
    img = render(v, tf, cam, method="raycast", **dict(opt, step=ray["step"] * float(np.min(v.spacing))))
    w = np.ones((cam.height, cam.width, 4), np.float32)
    _, py_bytes, warp_bytes = peak_memory(lambda: img.backward(w))
    total = py_bytes + (warp_bytes or 0)
    return (*ratios, {"value": total / 2**20, "peak_python_bytes": py_bytes, "peak_warp_bytes": warp_bytes})


def _finish(key, row):
    desc, op, target = TARGETS[key]
    v = row.get("value")
    ok = None if v is None or not math.isfinite(v) else (v <= target if op == "<=" else v < target)
    return {"row": key, "description": desc, "target": f"{op} {target:g}", "passed": ok, **row}


def run_targets(size=256, image=512, first_size=512, repeats=5, cli_repeats=5, threads=None, step_voxels=1.0,
                progress=True):
    """Measure every row of :data:`TARGETS` in this process (see the module docstring).

    Parameters
    ----------
    size : int
        Voxels per axis of the bench and zero_min scenes.
    image : int
        Image width and height.
    first_size : int
        Voxels per axis of the first-frame rows' volume.
    repeats : int
        Interleaved rounds (>= 1); the first-frame and TF-change rows use as many warm frames.
    cli_repeats : int
        Runs of each ``warpvol render`` variant (:func:`cli_rows`), cold and warm; 0 leaves the three rows
        unmeasured (``passed`` None).
    threads : int, optional
        Threads of every render (default all cores).
    step_voxels : float
        Sample distance in voxel spacings (the VTK rows use the same).
    progress : bool
        Print a line per stage on stderr.

    Returns
    -------
    dict
        ``rows`` (one dict per :data:`TARGETS` key, in order: ``value``, ``target``, ``passed`` and the
        numbers behind it), ``pareto``, ``scene`` and ``seconds`` (the whole run).
    """
    t_start = time.perf_counter()
    n = _parallel.default_threads() if threads is None else int(threads)

    def say(text):
        if progress:
            print(f"warpvol bench --targets: {text} ({time.perf_counter() - t_start:.0f} s)", file=sys.stderr,
                  flush=True)

    vol = bench_volume(size)
    tf = bench_transfer_function()
    cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=image, height=image)
    step = step_voxels * float(np.min(vol.spacing))
    ray = dict(step=step, early_termination=_peers.FIXED_POINT_TERMINATION, threads=n)
    shaded = dict(ray, shading=Phong(), gradient="central")
    cached = dict(shaded, gradient="cached")  # VTK's route: gradients once per volume (its build: a warm-up)
    rows, images = {}, {}

    def wv(key, v, t, method, **opt):
        def call():
            images[key] = img = render(v, t, cam, method=method, **opt)
            return img.info["seconds"]
        return call

    def vtk(key, v, t, shade=False):
        def call():
            images[key] = img = _peers.render_vtk(v, t, cam, mapper="fixed_point", sample_distance=step, shade=shade,
                                                  threads=n, n_repeats=1, alpha="planes")
            return img.info["seconds"]
        return call

    # The bench scene: every method, raycast at the Pareto steps, VTK unshaded and shaded
    say(f"bench scene {size}^3, {image}^2, {repeats} interleaved rounds")
    configs = {f"raycast {s:g}": wv(f"raycast {s:g}", vol, tf, "raycast", **dict(ray, step=s * step))
               for s in PARETO_STEPS}
    configs["raycast shaded"] = wv("raycast shaded", vol, tf, "raycast", **shaded)
    configs["raycast cached"] = wv("raycast cached", vol, tf, "raycast", **cached)
    for m in ("shearwarp", "slicing2d", "splatting"):
        configs[m] = wv(m, vol, tf, m, threads=n)
    configs["slicing3d"] = wv("slicing3d", vol, tf, "slicing3d", step=step, threads=n)
    configs["vtk"], configs["vtk shaded"] = vtk("vtk", vol, tf), vtk("vtk shaded", vol, tf, True)
    bench_runs = _interleaved(configs, repeats)
    rows["raycast / vtk, bench"] = _ratio_row(bench_runs, "raycast 1", "vtk")
    rows["shaded raycast / vtk shaded, bench"] = _ratio_row(bench_runs, "raycast shaded", "vtk shaded")
    rows["shaded raycast (cached) / vtk shaded, bench"] = _ratio_row(bench_runs, "raycast cached", "vtk shaded")
    rows["raycast step 4 / step 1"] = step_row = _ratio_row(bench_runs, "raycast 4", "raycast 1")
    # Beside the row, what a sample costs at each step: the time ratio over the sample-count ratio
    n4, n1 = (int(images[k].info["samples"]) for k in ("raycast 4", "raycast 1"))
    step_row["samples"] = {"numerator": n4, "denominator": n1}
    step_row["time_per_sample_ratio"] = step_row["value"] * n1 / n4 if n4 else None
    rows["shearwarp / vtk, bench"] = _ratio_row(bench_runs, "shearwarp", "vtk")
    rows["splatting / vtk"] = _ratio_row(bench_runs, "splatting", "vtk")
    rows["slicing3d / vtk"] = _ratio_row(bench_runs, "slicing3d", "vtk")
    bench_images, images = images, {}

    # The zero_min scene
    say("zero_min scene")
    zvol, ztf = zero_min_scene(vol)
    zconfigs = {"raycast": wv("raycast", zvol, ztf, "raycast", **ray),
                "raycast shaded": wv("raycast shaded", zvol, ztf, "raycast", **shaded),
                "raycast cached": wv("raycast cached", zvol, ztf, "raycast", **cached),
                "shearwarp": wv("shearwarp", zvol, ztf, "shearwarp", threads=n),
                "vtk": vtk("vtk", zvol, ztf), "vtk shaded": vtk("vtk shaded", zvol, ztf, True)}
    zruns = _interleaved(zconfigs, repeats)
    rows["raycast / vtk, zero_min"] = _ratio_row(zruns, "raycast", "vtk")
    rows["shaded raycast / vtk shaded, zero_min"] = _ratio_row(zruns, "raycast shaded", "vtk shaded")
    rows["shaded raycast (cached) / vtk shaded, zero_min"] = _ratio_row(zruns, "raycast cached", "vtk shaded")
    rows["shearwarp / vtk, zero_min"] = _ratio_row(zruns, "shearwarp", "vtk")
    del zvol, zconfigs, images

    # Shear-warp after a TF change: a TF it has not seen, then the warm frame
    say("shear-warp TF change")
    changed, warm = [], []
    for k in range(1, repeats + 1):
        opac = [(x, a * (1.0 - 0.02 * k)) for x, a in _OPACITY]
        tfk = TransferFunction.from_colormap("viridis", opacity=opac, range=(0.0, 1.0), unit_distance=_UNIT_DISTANCE)
        changed.append(float(render(vol, tfk, cam, method="shearwarp", threads=n).info["seconds"]))
        warm.append(float(render(vol, tfk, cam, method="shearwarp", threads=n).info["seconds"]))
    rows["shearwarp tf change / warm"] = _ratio_row({"changed": changed, "warm": warm}, "changed", "warm")

    # Peak memory of one render of a new volume
    say("peak memory")
    rows["shearwarp peak memory / volume bytes"] = _peak_ratio(vol, tf, cam, "shearwarp", {"threads": n})
    rows["splatting peak memory / volume bytes"] = _peak_ratio(vol, tf, cam, "splatting", {"threads": n})

    # Pareto headline: time at equal error
    say("converged reference (1/8 of the step, exact TF)")
    ref = render(vol, tf, cam, method="raycast", **dict(ray, step=step / 8, tf_table_tolerance=None)).rgba
    vtk_rmse = float(metrics.rmse(bench_images["vtk"].rgba, ref))
    vtk_t = statistics.median(bench_runs["vtk"])
    cands = [f"raycast {s:g}" for s in PARETO_STEPS] + ["shearwarp", "slicing2d", "slicing3d", "splatting"]
    candidates = {name: {"rmse": float(metrics.rmse(bench_images[name].rgba, ref)),
                         "seconds": statistics.median(bench_runs[name])} for name in cands}
    ok = [name for name, c in candidates.items() if c["rmse"] <= vtk_rmse]
    best = min(ok, key=lambda name: candidates[name]["seconds"]) if ok else None
    pareto = {"vtk_rmse": vtk_rmse, "vtk_seconds": vtk_t, "candidates": candidates, "choice": best,
              "ratio": candidates[best]["seconds"] / vtk_t if best else math.nan, "aim": f"<= {PARETO_AIM:g}"}
    pareto["passed"] = bool(best) and pareto["ratio"] <= PARETO_AIM
    del ref, bench_images

    # First frames of a new volume at first_size^3, kernels loaded
    say(f"first frames at {first_size}^3")
    big = vol if first_size == size else bench_volume(first_size)
    bcam = Camera.orbit(big, azimuth=30.0, elevation=20.0, width=image, height=image)
    bstep = step_voxels * float(np.min(big.spacing))
    rows["raycast first frame / warm"] = _first_frame(
        big, tf, bcam, "raycast", repeats, dict(ray, step=bstep))
    rows["shearwarp first frame / warm"] = _first_frame(big, tf, bcam, "shearwarp", repeats, {"threads": n})
    del big

    say("requires_grad forward + backward")
    (rows["raycast fwd+bwd / fwd"], rows["raycast fwd+bwd / fwd, tf only"],
     rows["raycast backward peak (MiB)"]) = _backward_rows(
        size, image, repeats, dict(ray, step=step_voxels))

    # The command line in subprocesses
    if cli_repeats > 0:
        say(f"warpvol render x{cli_repeats}, cold (no shipped objects, shipped objects) and warm")
        rows.update(cli_rows(cli_repeats))
    else:
        for key in TARGETS:
            if key.startswith("warpvol render"):
                rows[key] = {"value": None, "note": "not measured (cli_repeats=0)"}

    result = {"rows": [_finish(k, rows[k]) for k in TARGETS], "pareto": pareto,
              "scene": {"size": size, "image": image, "first_size": first_size, "repeats": repeats,
                        "cli_repeats": cli_repeats, "threads": n, "step_voxels": step_voxels},
              "seconds": time.perf_counter() - t_start}
    return result


def format_targets(result):
    """The target rows as a text table (value, median-of-min ratio, spread, target, pass / fail).

    Parameters
    ----------
    result : dict
        What :func:`run_targets` returns.
    """
    sc = result["scene"]
    lines = [f"targets: {sc['size']}^3 (first frames {sc['first_size']}^3), {sc['image']}^2, {sc['repeats']} "
             f"interleaved rounds, {sc['threads']} threads, {result['seconds']:.0f} s",
             f"{'row':40}{'median':>9}{'of mins':>9}{'spread':>16}  {'target':9}result"]
    for r in result["rows"]:
        v = r.get("value")
        if v is None:
            lines.append(f"{r['row']:40}{'-':>9}{'':9}{'':16}  {r['target']:9}not measured")
            continue
        mins = f"{r['ratio_of_mins']:9.3f}" if "ratio_of_mins" in r else f"{'':9}"
        spread = f"{r['spread'][0]:7.3f}-{r['spread'][1]:<8.3f}" if "spread" in r else f"{'':16}"
        lines.append(f"{r['row']:40}{v:9.3f}{mins}{spread}  {r['target']:9}{'pass' if r['passed'] else 'FAIL'}")
        if r.get("time_per_sample_ratio") is not None:
            n = r["samples"]
            lines.append(f"  (samples {n['numerator']:,} / {n['denominator']:,} = {n['numerator'] / n['denominator']:.3f}; "
                         f"time per sample {r['time_per_sample_ratio']:.2f}x; a diagnostic, no target)")
    p = result["pareto"]
    if p["choice"] is None:
        lines.append(f"Pareto: no candidate reaches VTK fixed_point's RMSE {p['vtk_rmse']:.2e}")
    else:
        c = p["candidates"][p["choice"]]
        lines.append(f"Pareto (time at equal error): {p['choice']} (RMSE {c['rmse']:.2e} <= VTK's {p['vtk_rmse']:.2e}) "
                     f"takes {p['ratio']:.3f} x VTK's time (aim {p['aim']}: {'pass' if p['passed'] else 'FAIL'})")
    return "\n".join(lines)
