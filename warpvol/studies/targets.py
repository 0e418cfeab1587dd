"""Perf targets: warpvol's ray caster on 1 and all threads against VTK's mappers, on one fixed scene.

``warpvol bench --targets`` (:func:`run_bench`) renders the :func:`bench_volume` scene with
``method="raycast"`` and with each requested VTK mapper (:func:`warpvol.indirect.peers.render_vtk`) on the
same volume, transfer function, camera and sample distance, and prints:

- the first call of the ray caster (``first_seconds``: in a fresh process it includes Warp's kernel
  compilation, or loading from Warp's kernel cache; ``kernel_cache`` says which),
- the median of ``repeats`` warm renders on 1 thread and on all threads, with samples/s
  (``info["samples"] / median seconds``; ``kernel_`` numbers use the kernel time alone),
- each VTK mapper's median warm render time and the RMSE of its image against warpvol's,
- the ratios ``raycast_all_threads / vtk_fixed_point`` (time; < 1 means warpvol is faster) and
  ``speedup_all_threads`` (1-thread time / all-thread time).

The command then measures every issue-16 target row with its target and pass / fail, and the Pareto
headline (:mod:`warpvol.studies.target_rows`; ``--no-rows`` leaves them out).

The scene
---------
:func:`bench_volume` is a deterministic float32 field on ``size^3`` voxels spanning the unit cube
(``spacing = 1 / (size - 1)``, origin 0): four Gaussian blobs of different widths (sigma 0.07 to 0.16)
and heights (0.7 to 1.0) plus a thin spherical shell (radius 0.45, Gaussian profile of width 0.025,
height 0.35) around the centre. It is smooth (well sampled from 64^3 up), has empty corners
(space skipping matters), thin semi-transparent structure (the shell) and dense cores. The transfer
function is matplotlib's viridis over [0, 1] with opacity 0 up to scalar 0.05, then ramping through
0.08 (at 0.2) and 0.25 (at 0.5) to 0.6 at 1, per ``unit_distance`` 0.05 (one twentieth of the box):
the median covered pixel reaches alpha 0.8 and under 1 % of them reach early termination. The
camera is ``Camera.orbit(vol, azimuth=30, elevation=20, width=image, height=image)`` (perspective,
30 degrees). The sample distance is ``step_voxels`` voxel spacings for both renderers, and warpvol's
early termination is set to VTK's fixed-point threshold (``peers.FIXED_POINT_TERMINATION``) so both
stop rays at the same opacity.
"""

from __future__ import annotations

import math
import statistics
import sys
import time

import numpy as np

from .. import _device, _parallel, _validate
from ..analysis import metrics
from ..indirect import peers as _peers
from ..rendering import methods, render
from ..scene.camera import Camera
from ..scene.transfer import TransferFunction
from ..scene.volume import Volume
from .records import environment, kernel_cache_entries, loadavg, write_json

__all__ = ["run_bench", "bench_volume", "bench_transfer_function", "plateau_scene", "format_table", "DEFAULT_SIZE",
           "DEFAULT_IMAGE", "QUICK_SIZE", "QUICK_IMAGE"]

DEFAULT_SIZE, DEFAULT_IMAGE = 256, 512
QUICK_SIZE, QUICK_IMAGE = 64, 128

# (centre x, y, z, sigma, height) in unit-cube coordinates
_BLOBS = ((0.35, 0.40, 0.42, 0.16, 0.90),
          (0.68, 0.58, 0.38, 0.12, 0.80),
          (0.52, 0.68, 0.68, 0.10, 1.00),
          (0.40, 0.28, 0.72, 0.07, 0.70))
_SHELL = (0.45, 0.025, 0.35)  # radius, width, height
_OPACITY = ((0.0, 0.0), (0.05, 0.0), (0.2, 0.08), (0.5, 0.25), (1.0, 0.6))
_UNIT_DISTANCE = 0.05


def bench_volume(size=DEFAULT_SIZE):
    """The benchmark field: Gaussian blobs plus a spherical shell on ``size^3`` voxels (float32).

    The volume spans the unit cube: ``spacing = 1 / (size - 1)`` on every axis, origin 0. Blobs are
    separable products of 1-D Gaussians (cheap at 256^3); the shell needs the radius per voxel.

    Parameters
    ----------
    size : int
        Voxels per axis (>= 4).
    """
    size = int(size)
    if size < 4:
        raise ValueError(f"size must be >= 4, got {size}")
    x = np.linspace(0.0, 1.0, size, dtype=np.float64)
    data = np.zeros((size, size, size), np.float32)
    for cx, cy, cz, sigma, height in _BLOBS:
        gx, gy, gz = (np.exp(-((x - c) ** 2) / (2.0 * sigma * sigma)).astype(np.float32) for c in (cx, cy, cz))
        data += np.float32(height) * (gz[:, None, None] * gy[None, :, None] * gx[None, None, :])
    radius, width, height = _SHELL
    d = (x - 0.5).astype(np.float32) ** 2
    r = np.sqrt(d[:, None, None] + d[None, :, None] + d[None, None, :])
    r -= np.float32(radius)
    r *= r
    r *= np.float32(-1.0 / (2.0 * width * width))
    np.exp(r, out=r)
    data += np.float32(height) * r
    spacing = 1.0 / (size - 1)
    return Volume(data, spacing=(spacing,) * 3, name=f"bench_blobs_shell_{size}")


def bench_transfer_function():
    """viridis over [0, 1], opacity ramp 0 -> 0.3 per 0.05 world units (see the module docstring)."""
    return TransferFunction.from_colormap("viridis", opacity=_OPACITY, range=(0.0, 1.0),
                                          unit_distance=_UNIT_DISTANCE)


def plateau_scene(size=DEFAULT_SIZE):
    """The "minimum-plateau" scene: :func:`bench_volume` with its half ``x < 0.5`` set to exactly
    the field's minimum 0, and a TF whose opacity rises linearly from 0 at that minimum (viridis
    over [0, 1], opacity ``(0, 0) -> (1, 0.6)`` per ``unit_distance`` 0.05).

    Half the macro cells hold only the minimum, where the opacity is 0 at one point: the exact
    empty test of ``scene_params.macrocell_params`` (``exact_points``) must find them.

    Parameters
    ----------
    size : int
        Voxels per axis (>= 4).

    Returns
    -------
    vol : Volume
    tf : TransferFunction
    """
    vol = bench_volume(size)
    data = np.array(vol.data, dtype=np.float32)
    data[:, :, : size // 2] = 0.0
    tf = TransferFunction.from_colormap("viridis", opacity=((0.0, 0.0), (1.0, 0.6)), range=(0.0, 1.0),
                                        unit_distance=_UNIT_DISTANCE)
    return Volume(data, spacing=vol.spacing, name=f"plateau_{size}"), tf


def _raycast_loaded():
    """Whether this process has already loaded the module of the kernel the bench's unshaded ray cast
    launches, ``raycast_composite_kernel`` (then no compile or cache load)."""
    from ..renderers import raycast_composite_kernel  # imports Warp

    return _device.module_loaded(raycast_composite_kernel.raycast_composite_kernel)


def _median_runs(render, repeats):
    """Median seconds / kernel seconds of ``repeats`` calls of ``render() -> Image``; the last image."""
    secs, ksecs, img = [], [], None
    for _ in range(repeats):
        img = render()
        secs.append(float(img.info["seconds"]))
        ksecs.append(float(img.info["kernel_seconds"]))
    samples = int(img.info["samples"])
    med, kmed = statistics.median(secs), statistics.median(ksecs)
    return {
        "threads": int(img.info["threads"]),
        "seconds": med,
        "kernel_seconds": kmed,
        "repeat_seconds": secs,
        "samples": samples,
        "samples_per_second": samples / med if med > 0 else math.nan,
        "kernel_samples_per_second": samples / kmed if kmed > 0 else math.nan,
    }, img


def run_bench(size=DEFAULT_SIZE, image=DEFAULT_IMAGE, step_voxels=1.0, repeats=3, threads=None,
              peers=("fixed_point",), out=None, *, quick=False, progress=True, print_table=True):
    """Time ``method="raycast"`` on 1 and all threads, every other method at its defaults on 1 and
    all threads, and VTK's mappers, on the benchmark scene.

    Parameters
    ----------
    size : int
        Voxels per axis of :func:`bench_volume` (256 -> 16.8 M voxels).
    image : int
        Image width and height in pixels.
    step_voxels : float
        Sample distance in voxel spacings, the same for warpvol (``step``) and VTK
        (``SetSampleDistance``).
    repeats : int
        Warm renders per configuration; the median is reported.
    threads : int, optional
        "All threads" count; default every core this process may use.
    peers : sequence of str
        VTK mappers from ``warpvol.indirect.peers.MAPPERS`` (``"fixed_point"``, ``"gpu"``, ``"smart"``);
        empty for warpvol alone.
    out : str or Path, optional
        Write the result as JSON there.
    quick : bool
        Use ``size=64, image=128`` (for tests and a fast look).
    progress : bool
        Show a tqdm progress bar (on stderr) over the measurement steps.
    print_table : bool
        Print the summary table (stdout).

    Returns
    -------
    dict
        ``scene``, ``environment``, ``raycast`` (``first_seconds``, ``kernel_cache``,
        ``threads_1``, ``threads_all``), ``peers`` (per ``vtk_<mapper>``: ``seconds``,
        ``first_seconds``, ``rmse``, ``alpha_rmse``, ``max_abs``, or ``error``), ``ratios`` and
        ``summary`` (the table's numbers, flat).
    """
    if quick:
        size, image = QUICK_SIZE, QUICK_IMAGE
    size = _validate.integer("size", size, low=4)
    image = _validate.integer("image", image, low=1, high=8192)
    step_voxels = _validate.real_number("step_voxels", step_voxels, low=0.0, low_open=True)
    repeats = _validate.integer("repeats", repeats, low=1)
    n_all = _parallel.default_threads() if threads is None else _validate.integer("threads", threads, low=1)
    if isinstance(peers, str):
        peers = (peers,)
    peers = tuple(peers)
    for p in peers:
        _validate.choice("peer", p, _peers.MAPPERS)

    from tqdm.auto import tqdm

    others = [m for m in methods() if m != "raycast"]
    steps = (["volume", "raycast first call", f"raycast 1 thread x{repeats}", f"raycast {n_all} threads x{repeats}"]
             + [f"{m} 1 and {n_all} threads x{repeats}" for m in others] + [f"vtk_{p} x{repeats}" for p in peers])
    bar = tqdm(total=len(steps), desc="warpvol bench", unit="step", disable=not progress, leave=False,
               file=sys.stderr)

    def advance(i):
        bar.set_postfix_str(steps[i] if i < len(steps) else "done")

    load_before = loadavg()
    try:
        # Scene
        advance(0)
        t0 = time.perf_counter()
        vol = bench_volume(size)
        tf = bench_transfer_function()
        cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=image, height=image)
        step = step_voxels * float(np.min(vol.spacing))
        volume_seconds = time.perf_counter() - t0
        options = dict(step=step, early_termination=_peers.FIXED_POINT_TERMINATION)
        bar.update()

        # First call: compilation (or kernel-cache load) plus the per-volume set-up
        advance(1)
        wp = _device.warp()
        in_process = _raycast_loaded()
        before = kernel_cache_entries(wp)
        first = render(vol, tf, cam, method="raycast", threads=n_all, **options)
        after = kernel_cache_entries(wp)
        if in_process:
            cache = "in_process"  # already loaded by this process: no compile, no cache load
        elif before is None or after is None:
            cache = "unknown"
        else:
            cache = "cold" if after - before else "warm"
        bar.update()

        # Warm renders on 1 thread and on all threads
        advance(2)
        one, _ = _median_runs(lambda: render(vol, tf, cam, method="raycast", threads=1, **options), repeats)
        bar.update()
        advance(3)
        allt, img = _median_runs(lambda: render(vol, tf, cam, method="raycast", threads=n_all, **options),
                                 repeats)
        bar.update()

        # The other methods at their defaults (slicing3d at the same plane spacing), 1 and all threads
        method_results = {}
        for i, m in enumerate(others):
            advance(4 + i)
            mopts = {"step": step} if m == "slicing3d" else {}
            render(vol, tf, cam, method=m, threads=n_all, **mopts)  # compile and set up
            m1, _ = _median_runs(lambda: render(vol, tf, cam, method=m, threads=1, **mopts), repeats)
            mall, _ = _median_runs(lambda: render(vol, tf, cam, method=m, threads=n_all, **mopts), repeats)
            method_results[m] = {"options": {k: v for k, v in mopts.items()}, "threads_1": m1, "threads_all": mall,
                                 "all_over_1_thread": mall["seconds"] / m1["seconds"] if m1["seconds"] > 0 else math.nan}
            bar.update()

        # VTK on the same scene
        peer_results = {}
        for i, p in enumerate(peers):
            advance(4 + len(others) + i)
            key = f"vtk_{p}"
            try:
                vimg = _peers.render_vtk(vol, tf, cam, mapper=p, sample_distance=step, threads=n_all,
                                         n_repeats=repeats)
            except RuntimeError as exc:
                peer_results[key] = {"error": str(exc)}
            else:
                d = np.abs(vimg.rgba.astype(np.float64) - img.rgba.astype(np.float64))
                entry = {k: vimg.info[k] for k in ("seconds", "first_seconds", "repeat_seconds", "threads",
                                                   "mapper", "alpha_method", "gl_renderer") if k in vimg.info}
                entry.update(rmse=float(metrics.rmse(vimg.rgba, img.rgba)),
                             alpha_rmse=float(np.sqrt(np.mean(d[..., 3] ** 2))),
                             max_abs=float(d.max()))
                if "smart_mode" in vimg.info:
                    entry["smart_mode"] = vimg.info["smart_mode"]
                peer_results[key] = entry
            bar.update()
        advance(len(steps))
    finally:
        bar.close()

    ratios = {"speedup_all_threads": one["seconds"] / allt["seconds"] if allt["seconds"] > 0 else math.nan}
    for key, entry in peer_results.items():
        if "seconds" in entry:
            ratios[f"raycast_all_threads / {key}"] = allt["seconds"] / entry["seconds"]
            for m, r in method_results.items():
                r[f"all_threads / {key}"] = r["threads_all"]["seconds"] / entry["seconds"]

    result = {
        "scene": {
            "volume": vol.name, "shape": list(vol.shape), "voxels": int(np.prod(vol.shape)),
            "spacing": float(vol.spacing[0]), "image": [image, image], "camera": repr(cam),
            "step": step, "step_voxels": step_voxels, "unit_distance": tf.unit_distance,
            "transfer_function": f"viridis, opacity {list(_OPACITY)} per {_UNIT_DISTANCE}",
            "early_termination": _peers.FIXED_POINT_TERMINATION, "repeats": repeats,
            "volume_seconds": volume_seconds,
        },
        "environment": environment(wp, load_before, threads_all=n_all),
        "raycast": {
            "first_seconds": float(first.info["seconds"]),
            "first_kernel_seconds": float(first.info["kernel_seconds"]),
            "kernel_cache": cache,
            "threads_1": one,
            "threads_all": allt,
            "empty_cell_fraction": first.info.get("empty_cell_fraction"),
        },
        "methods": method_results,
        "peers": peer_results,
        "ratios": ratios,
    }
    summary = {
        "raycast_first_seconds": result["raycast"]["first_seconds"],
        "raycast_1_thread_seconds": one["seconds"],
        "raycast_all_threads_seconds": allt["seconds"],
        "samples": allt["samples"],
        "samples_per_second_1_thread": one["samples_per_second"],
        "samples_per_second_all_threads": allt["samples_per_second"],
        "speedup_all_threads": ratios["speedup_all_threads"],
    }
    for key, entry in peer_results.items():
        if "seconds" in entry:
            summary[f"{key}_seconds"] = entry["seconds"]
            summary[f"{key}_rmse"] = entry["rmse"]
            summary[f"raycast_all_threads / {key}"] = ratios[f"raycast_all_threads / {key}"]
    result["summary"] = summary

    if print_table:
        print(format_table(result))
    if out is not None:
        write_json(result, out)
    return result


def format_table(result):
    """The readable summary of a :func:`run_bench` result.

    Parameters
    ----------
    result : dict
        What :func:`run_bench` returns.
    """
    sc, rc, env = result["scene"], result["raycast"], result["environment"]
    nz, ny, nx = sc["shape"]
    n_all = rc["threads_all"]["threads"]
    lines = [
        f"warpvol bench: {nx}x{ny}x{nz} float32 volume ({sc['volume']}), {sc['image'][0]}x{sc['image'][1]} "
        f"image, step {sc['step_voxels']:g} voxel = {sc['step']:.4g}, median of {sc['repeats']}, "
        f"{env['threads_all']} threads",
        f"{'configuration':28}{'median s':>10}{'samples/s':>12}{'kernel s':>10}{'first s':>10}  RMSE vs raycast",
    ]
    for label, key in (("raycast, 1 thread", "threads_1"), (f"raycast, {n_all} threads", "threads_all")):
        r = rc[key]
        first = f"{rc['first_seconds']:10.3f}" if key == "threads_all" else f"{'':10}"
        lines.append(f"{label:28}{r['seconds']:10.3f}{r['samples_per_second']:12.3e}{r['kernel_seconds']:10.3f}"
                     f"{first}")
    for key, entry in result["peers"].items():
        if "error" in entry:
            lines.append(f"{key:28}unavailable: {entry['error']}")
            continue
        label = f"{key} ({entry['threads']} threads)" if entry.get("threads") else key
        lines.append(f"{label:28}{entry['seconds']:10.3f}{'-':>12}{'-':>10}{entry['first_seconds']:10.3f}  "
                     f"{entry['rmse']:.4f} (alpha {entry['alpha_rmse']:.4f}, max {entry['max_abs']:.3f})")
    lines.append(f"samples per image {rc['threads_all']['samples']:,}; "
                 f"raycast first call {rc['first_seconds']:.3f} s (kernel cache: {rc['kernel_cache']})")
    lines.append(f"speed-up 1 -> {n_all} threads: {result['ratios']['speedup_all_threads']:.2f}x")
    for m, r in result.get("methods", {}).items():
        vtk = "".join(f", {r[k]:.3f} x {k[len('all_threads / '):]}" for k in r if k.startswith("all_threads / "))
        lines.append(f"{m:12} 1 thread {r['threads_1']['seconds']:.3f} s, {n_all} threads "
                     f"{r['threads_all']['seconds']:.3f} s (ratio {r['all_over_1_thread']:.2f}){vtk}")
    for key, entry in result["peers"].items():
        if "seconds" in entry:
            ratio = result["ratios"][f"raycast_all_threads / {key}"]
            lines.append(f"time ratio raycast_all_threads / {key}: {ratio:.3f} "
                         f"({'warpvol' if ratio < 1 else 'VTK'} faster by {max(ratio, 1 / ratio):.2f}x)")
    load, cores = env.get("loadavg_1min_before"), env.get("cpu_count") or 1
    if load is not None and load > 0.5 * cores:
        lines.append(f"note: the 1-minute load average was {load:.2f} on {cores} cores before the run; the "
                     "timings are pessimistic if other processes were using them")
    return "\n".join(lines)
