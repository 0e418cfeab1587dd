"""Benchmark: warpvol's ray caster on 1 and all threads against VTK's mappers, on one fixed scene.

``python -m warpvol.studies.bench`` (or ``warpvol bench``) renders the :func:`bench_volume` scene with
``method="raycast"`` and with each requested VTK mapper (:func:`warpvol.peers.render_vtk`) on the
same volume, transfer function, camera and sample distance, and prints:

- the first call of the ray caster (``first_seconds``: in a fresh process it includes Warp's kernel
  compilation, or loading from Warp's kernel cache; ``kernel_cache`` says which),
- the median of ``repeats`` warm renders on 1 thread and on all threads, with samples/s
  (``info["samples"] / median seconds``; ``kernel_`` numbers use the kernel time alone),
- each VTK mapper's median warm render time and the RMSE of its image against warpvol's,
- the ratios ``raycast_all_threads / vtk_fixed_point`` (time; < 1 means warpvol is faster) and
  ``speedup_all_threads`` (1-thread time / all-thread time).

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

Sweeps: speed against accuracy
------------------------------
``warpvol bench`` (or :func:`run_sweep`) renders every registered method over its quality knobs,
declared by each method's :class:`~warpvol.MethodSpec` (``sweep``: step or slice spacing, image size,
classification, interpolation, opacity correction, splat radius), on analytic scenes with exact answers
(:func:`warpvol.analysis.scenes.gaussian_blob`, :func:`warpvol.analysis.scenes.sphere`) and on real volumes from
:mod:`warpvol.assets` (neghip from the checkout's ``assets/``, the CT head from package data)
scored against the converged float64 reference (:func:`warpvol.reference.converged`).
Per point it records RMSE, max-abs and SSIM (:mod:`warpvol.analysis.metrics`), the median of ``repeats``
(>= 3) warm renders with the first call (compilation, kernel-cache load, per-volume set-up)
reported apart, peak memory and samples per second, and marks each method's Pareto front. VTK's
``fixed_point`` and ``gpu`` mappers join as points (same volume, TF, camera, sample distance).
Output: ``sweep.csv``, ``sweep.json`` and ``sweep.png`` (log-log time against RMSE). The
perf-target table above is ``warpvol bench --targets``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from ..renderers import registry as _registry

__all__ = ["run_bench", "bench_volume", "bench_transfer_function", "main", "add_arguments", "run_from_args",
           "QUICK_SIZE", "QUICK_IMAGE", "run_sweep", "sweep_points", "sweep_scenes", "pareto_front",
           "write_csv", "plot_sweep", "peak_memory", "sweep_knobs", "knob_columns", "csv_columns", "SWEEP_SCENES",
           "VTK_PARAMETER_MAPPING"]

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
    """
    import warpvol as wv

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
    return wv.Volume(data, spacing=(spacing,) * 3, name=f"bench_blobs_shell_{size}")


def bench_transfer_function():
    """viridis over [0, 1], opacity ramp 0 -> 0.3 per 0.05 world units (see the module docstring)."""
    import warpvol as wv

    return wv.TransferFunction.from_colormap("viridis", opacity=_OPACITY, range=(0.0, 1.0),
                                             unit_distance=_UNIT_DISTANCE)


def _rmse(a, b):
    try:
        from ..analysis.metrics import rmse
    except ImportError:  # metrics module not there: same definition locally
        rmse = None
    if rmse is not None:
        return float(rmse(a, b))
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _cache_entries(wp):
    try:
        return set(os.listdir(wp.config.kernel_cache_dir))
    except (OSError, TypeError, AttributeError):
        return None


def _loadavg():
    try:
        return float(os.getloadavg()[0])
    except (OSError, AttributeError):  # not available on this platform
        return None


def _raycast_loaded():
    """Whether this process has already loaded the ray-cast kernel module (then no compile or cache load)."""
    from .. import _device
    from ..renderers import raycast_kernel

    return _device.module_loaded(raycast_kernel.raycast_kernel)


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
        VTK mappers from ``warpvol.peers.MAPPERS`` (``"fixed_point"``, ``"gpu"``, ``"smart"``);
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
    import warpvol as wv

    from .. import _device, _parallel
    from ..indirect import peers as _peers
    from .. import _validate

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

    others = [m for m in wv.methods() if m != "raycast"]
    steps = (["volume", "raycast first call", f"raycast 1 thread x{repeats}", f"raycast {n_all} threads x{repeats}"]
             + [f"{m} 1 and {n_all} threads x{repeats}" for m in others] + [f"vtk_{p} x{repeats}" for p in peers])
    bar = tqdm(total=len(steps), desc="warpvol bench", unit="step", disable=not progress, leave=False,
               file=sys.stderr)

    def advance(i):
        bar.set_postfix_str(steps[i] if i < len(steps) else "done")

    load_before = _loadavg()
    try:
        # Scene
        advance(0)
        t0 = time.perf_counter()
        vol = bench_volume(size)
        tf = bench_transfer_function()
        cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=image, height=image)
        step = step_voxels * float(np.min(vol.spacing))
        volume_seconds = time.perf_counter() - t0
        options = dict(step=step, early_termination=_peers.FIXED_POINT_TERMINATION)
        bar.update()

        # First call: compilation (or kernel-cache load) plus the per-volume set-up
        advance(1)
        wp = _device.warp()
        in_process = _raycast_loaded()
        before = _cache_entries(wp)
        first = wv.render(vol, tf, cam, method="raycast", threads=n_all, **options)
        after = _cache_entries(wp)
        if in_process:
            cache = "in_process"  # already loaded by this process: no compile, no cache load
        elif before is None or after is None:
            cache = "unknown"
        else:
            cache = "cold" if after - before else "warm"
        bar.update()

        # Warm renders on 1 thread and on all threads
        advance(2)
        one, _ = _median_runs(lambda: wv.render(vol, tf, cam, method="raycast", threads=1, **options), repeats)
        bar.update()
        advance(3)
        allt, img = _median_runs(lambda: wv.render(vol, tf, cam, method="raycast", threads=n_all, **options),
                                 repeats)
        bar.update()

        # The other methods at their defaults (slicing3d at the same plane spacing), 1 and all threads
        method_results = {}
        for i, m in enumerate(others):
            advance(4 + i)
            mopts = {"step": step} if m == "slicing3d" else {}
            wv.render(vol, tf, cam, method=m, threads=n_all, **mopts)  # compile and set up
            m1, _ = _median_runs(lambda: wv.render(vol, tf, cam, method=m, threads=1, **mopts), repeats)
            mall, _ = _median_runs(lambda: wv.render(vol, tf, cam, method=m, threads=n_all, **mopts), repeats)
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
                entry.update(rmse=_rmse(vimg.rgba, img.rgba),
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

    try:
        import pyvista
        from vtkmodules.vtkCommonCore import vtkVersion

        vtk_version, pyvista_version = vtkVersion.GetVTKVersion(), pyvista.__version__
    except ImportError:  # pragma: no cover
        vtk_version = pyvista_version = None

    result = {
        "scene": {
            "volume": vol.name, "shape": list(vol.shape), "voxels": int(np.prod(vol.shape)),
            "spacing": float(vol.spacing[0]), "image": [image, image], "camera": repr(cam),
            "step": step, "step_voxels": step_voxels, "unit_distance": tf.unit_distance,
            "transfer_function": f"viridis, opacity {list(_OPACITY)} per {_UNIT_DISTANCE}",
            "early_termination": _peers.FIXED_POINT_TERMINATION, "repeats": repeats,
            "volume_seconds": volume_seconds,
        },
        "environment": {
            "threads_all": n_all, "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "machine": platform.machine(), "processor": platform.processor(),
            "warp": getattr(wp, "__version__", None), "vtk": vtk_version, "pyvista": pyvista_version,
            "warpvol": wv.__version__,
            # 1-minute load average before and after: other processes on the cores skew the timings
            "loadavg_1min_before": load_before, "loadavg_1min_after": _loadavg(),
        },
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
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2, default=_validate.jsonable) + "\n")
    return result


def format_table(result):
    """The readable summary of a :func:`run_bench` result."""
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


# --- sweeps: speed against accuracy ------------------------------------------------------------------
def sweep_knobs(method, quick=False):
    """The quality knobs of ``method`` from its :class:`~warpvol.MethodSpec`: knob -> values.

    ``MethodSpec.sweep`` (the full run) or ``sweep_quick`` (``--quick``). The knob ``step_voxels``
    sets ``step`` in units of the smallest voxel spacing, ``image_scale`` renders at that fraction of
    the base image size (then resized up for scoring); every other knob is the option of that name.
    """
    spec = _registry.get(method)
    return dict(spec.sweep_quick if quick else spec.sweep)


#: Knob columns every CSV starts with; the knobs of other methods follow in the order they appear.
_BASE_KNOB_COLUMNS = ("step_voxels", "image_scale", "classification", "interpolation", "early_termination",
                      "opacity_correction", "kernel_radius")


def knob_columns(methods=None):
    """The knobs as CSV columns: the built-ins' first, then any other method's (empty where a method
    has no such knob)."""
    cols = list(_BASE_KNOB_COLUMNS)
    for spec in (_registry.specs() if methods is None else [_registry.get(m) for m in methods]):
        cols += [k for k in list(spec.sweep) + list(spec.sweep_quick) if k not in cols]
    return tuple(cols)


#: name -> (kind, what, quick). Analytic scenes are scored against their closed form, assets
#: against :func:`warpvol.reference.converged`.
SWEEP_SCENES = {
    "gaussian_blob": ("analytic", "Gaussian density, kappa = k rho: erf optical depth (scenes.gaussian_blob)", True),
    "sphere": ("analytic", "sphere distance field with a TF step: exact chords (scenes.sphere)", True),
    "neghip": ("asset", "sim_neghip_64x64x64_uint8, TF preset 'grayscale'", True),
    "ct_head": ("asset", "ct_head_headsq (64 x 64 x 93), TF preset 'ct_skin'", False),
}

#: The CSV columns after the knobs (:func:`csv_columns`).
_RESULT_COLUMNS = (
    "step", "image", "rmse", "max_abs", "ssim", "seconds", "seconds_min", "seconds_max", "kernel_seconds",
    "first_seconds", "repeats", "peak_bytes", "peak_python_bytes", "peak_warp_bytes", "samples",
    "samples_per_second", "pareto", "error")


def csv_columns(methods=None):
    """The columns of ``sweep.csv``: scene, reference, method, label, the knobs, the results."""
    return ("scene", "reference", "method", "label") + knob_columns(methods) + _RESULT_COLUMNS

#: How the VTK points are made comparable (``sweep.json["peers"]["parameter_mapping"]``).
VTK_PARAMETER_MAPPING = {
    "volume": "vol.to_pyvista(): same dimensions, spacing, origin and point scalars",
    "transfer_function": "same control points: vtkColorTransferFunction (RGB, linear) and vtkPiecewiseFunction; "
                         "ScalarOpacityUnitDistance = tf.unit_distance",
    "camera": "cam.to_pyvista(): position, focal point, view up, view angle; window = the base image size",
    "step": "SetSampleDistance(step) in world units with the raycast step values (step_voxels x min spacing); "
            "auto-adjust off, image sample distance 1",
    "interpolation": "trilinear -> SetInterpolationTypeToLinear",
    "classification": "post (VTK's mappers classify interpolated scalars)",
    "shading": "off on both sides",
    "early_termination": "fixed_point stops at opacity 1 - 255/32767 (not configurable); gpu: the mapper's own",
    "threads": "fixed_point: SetNumberOfThreads(all); gpu: the OpenGL driver (llvmpipe on a machine without a GPU)",
    "memory": "not measured for VTK (its buffers live in C++ / the GL driver)",
}

MEMORY_NOTE = ("peak_bytes = peak_python_bytes + peak_warp_bytes of one extra render on a fresh copy of the "
               "volume (so the per-volume set-up is included: float32 copy, textures, slice stacks, macro "
               "cells, pre-integration tables), measured after the timed runs. peak_python_bytes: "
               "tracemalloc's peak of Python and numpy allocations during that render; peak_warp_bytes: "
               "the peak of Warp's native allocation tracker (wp.ScopedMemoryTracker) during it. The input "
               "volume itself (scenes[...]['volume_bytes']) is not counted.")


def pareto_front(times, errors):
    """Indices of the Pareto-optimal points of ``(time, error)``, both to be minimised, by time.

    Point ``i`` dominates ``j`` when ``t_i <= t_j`` and ``e_i <= e_j`` with at least one strict; the
    front is the set of points no other point dominates,

    .. math:: F = \\{\\, i : \\nexists\\, j \\;\\; t_j \\le t_i,\\; e_j \\le e_i,\\; (t_j, e_j) \\ne (t_i, e_i) \\,\\}.

    Sorted by time (then error), a point is on the front exactly when its error is below every
    error seen before it, so one pass finds it. Of identical points only the first is kept; points
    with a NaN or infinite time or error are never on the front.

    Parameters
    ----------
    times, errors : sequence of float
        Same length.

    Returns
    -------
    list of int
        Indices into the inputs, in increasing time (decreasing error).
    """
    t = np.asarray(times, dtype=np.float64).ravel()
    e = np.asarray(errors, dtype=np.float64).ravel()
    if t.shape != e.shape:
        raise ValueError(f"times and errors must have the same length, got {t.size} and {e.size}")
    ok = np.flatnonzero(np.isfinite(t) & np.isfinite(e))
    order = ok[np.lexsort((e[ok], t[ok]))]
    front, best = [], math.inf
    for i in order:
        if e[i] < best:
            front.append(int(i))
            best = e[i]
    return front


def peak_memory(fn):
    """Run ``fn()`` and measure its peak allocations: ``(result, python_bytes, warp_bytes)``.

    ``python_bytes`` is tracemalloc's peak (Python objects and numpy buffers) during the call,
    ``warp_bytes`` the peak of Warp's native allocation tracker (``None`` where it is unavailable).
    """
    from .. import _device

    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    stop = _device.peak_tracker("warpvol.studies.bench")
    try:
        result = fn()
    finally:
        warp_bytes = stop() if stop is not None else None
        py_peak = tracemalloc.get_traced_memory()[1] - base
        if not was_tracing:
            tracemalloc.stop()
    return result, int(max(py_peak, 0)), warp_bytes


def sweep_points(method, quick=False):
    """The knob settings swept for ``method``: ``(points, dropped)``.

    ``points`` is the Cartesian product of the values of :func:`sweep_knobs`, as dicts; ``dropped``
    the knobs the method does not accept (none for a spec: ``MethodSpec`` checks its knobs).
    """
    spec = _registry.get(method)
    use, dropped = {}, []
    for knob, values in sweep_knobs(method, quick).items():
        option = "step" if knob == "step_voxels" else knob
        if knob != "image_scale" and option not in spec.options:
            dropped.append(knob)
            continue
        use[knob] = values
    names = list(use)
    return [dict(zip(names, combo)) for combo in itertools.product(*(use[n] for n in names))], dropped


def _label(method, knobs):
    short = {"step_voxels": "step", "image_scale": "scale", "classification": "cls", "interpolation": "interp",
             "early_termination": "et", "opacity_correction": "corr", "kernel_radius": "radius"}
    return method + "".join(f" {short.get(k, k)}={v}" for k, v in knobs.items())


def sweep_scenes(names=None, quick=False, size=None):
    """Build the sweep scenes: name -> dict(volume, tf, kind, exact (callable or None), description).

    Parameters
    ----------
    names : sequence of str, optional
        Keys of :data:`SWEEP_SCENES`; default those marked for ``quick`` (all for the full run).
    size : int, optional
        Voxels per axis of the analytic scenes (default 32 quick, 64 full).
    """
    import warpvol as wv

    from .. import assets
    from ..analysis import scenes

    if names is None:
        names = [k for k, v in SWEEP_SCENES.items() if v[2] or not quick]
    n = (32 if quick else 64) if size is None else _validate_int("size", size, 8)
    out = {}
    for name in names:
        if name not in SWEEP_SCENES:
            raise ValueError(f"unknown scene {name!r}; valid: {', '.join(SWEEP_SCENES)}")
        kind, what, _ = SWEEP_SCENES[name]
        if name in ("gaussian_blob", "sphere"):
            sc = getattr(scenes, name)(shape=(n, n, n))
            vol, tf, exact = sc.volume, sc.tf, sc.exact
        elif name == "neghip":
            vol = assets.load_asset("sim_neghip_64x64x64_uint8")
            tf, exact = wv.TransferFunction.preset("grayscale", range=vol.scalar_range), None
        else:
            vol = assets.load_asset("ct_head_headsq")
            tf, exact = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range), None
        out[name] = dict(volume=vol, tf=tf, kind=kind, exact=exact, description=what)
    return out


def _validate_int(name, value, low):
    from .. import _validate

    return _validate.integer(name, value, low=low)


def _resize(rgba, shape):
    """Bilinear resize of an (h, w, 4) image to ``shape`` (skimage, pixel areas aligned)."""
    if rgba.shape[:2] == tuple(shape):
        return rgba
    from skimage.transform import resize

    return resize(rgba, tuple(shape) + (rgba.shape[2],), order=1, mode="edge", anti_aliasing=False,
                  preserve_range=True)


def _scores(rgba, ref):
    from ..analysis import metrics

    rgba = _resize(np.asarray(rgba, dtype=np.float64), ref.shape[:2])
    return {"rmse": metrics.rmse(rgba, ref), "max_abs": metrics.max_abs(rgba, ref),
            "ssim": metrics.ssim(rgba, ref, data_range=1.0)}


def _time_renders(render, repeats):
    """First call, then ``repeats`` warm calls: (first seconds, warm seconds list, kernel list, image)."""
    t0 = time.perf_counter()
    img = render()
    first = time.perf_counter() - t0
    secs, ksecs = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        img = render()
        secs.append(time.perf_counter() - t0)
        ksecs.append(float(img.info.get("kernel_seconds", math.nan)))
    return first, secs, ksecs, img


def _measure(vol, tf, cam, method, knobs, repeats, ref, fixed):
    """One sweep point: time, memory, error. Returns the CSV row as a dict."""
    import warpvol as wv

    options = dict(fixed)
    for k, v in knobs.items():
        if k == "step_voxels":
            options["step"] = float(v) * float(np.min(vol.spacing))
        elif k != "image_scale":
            options[k] = v
    scale = float(knobs.get("image_scale", 1.0))
    size = max(8, int(round(cam.width * scale)))
    rcam = cam if size == cam.width else cam.replace(width=size, height=max(8, int(round(cam.height * scale))))
    row = {"method": method, "label": _label(method, knobs), "image": rcam.width, "step": options.get("step"),
           "repeats": repeats, **knobs}
    try:
        first, secs, ksecs, img = _time_renders(lambda: wv.render(vol, tf, rcam, method=method, **options),
                                                repeats)
        fresh = wv.Volume(vol.data, spacing=vol.spacing, origin=vol.origin, name=vol.name)
        _, py_bytes, warp_bytes = peak_memory(lambda: wv.render(fresh, tf, rcam, method=method, **options))
    except (TypeError, ValueError, RuntimeError) as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    med = statistics.median(secs)
    samples = int(img.info.get("samples", img.info.get("voxels", 0)) or 0)
    if row["step"] is None:
        step = img.info.get("step", (img.info.get("options") or {}).get("step"))
        row["step"] = float(step) if isinstance(step, (int, float)) else None
    row.update(_scores(img.rgba, ref))
    row.update(seconds=med, seconds_min=min(secs), seconds_max=max(secs),
               kernel_seconds=statistics.median(ksecs), first_seconds=first,
               peak_python_bytes=py_bytes, peak_warp_bytes=warp_bytes,
               peak_bytes=py_bytes + (warp_bytes or 0), samples=samples,
               samples_per_second=samples / med if med > 0 else math.nan)
    return row


def _peer_points(vol, tf, cam, ref, steps, repeats, mappers, threads):
    """VTK rows for each available mapper and sample distance, and the availability notes."""
    from ..indirect import peers as _peers

    rows, available = [], {}
    for mapper in mappers:
        ok, why = _peers.offscreen_available(mapper)
        available[mapper] = {"available": bool(ok), "detail": why}
        if not ok:
            continue
        for sv in steps:
            step = float(sv) * float(np.min(vol.spacing))
            row = {"method": f"vtk_{mapper}", "label": f"vtk_{mapper} step={sv}", "step_voxels": sv, "step": step,
                   "image": cam.width, "interpolation": "trilinear", "classification": "post", "repeats": repeats}
            try:
                img = _peers.render_vtk(vol, tf, cam, mapper=mapper, sample_distance=step, n_repeats=repeats,
                                        threads=threads)
            except RuntimeError as exc:
                row["error"] = str(exc)
                available[mapper] = {"available": False, "detail": str(exc)}
                rows.append(row)
                break
            row.update(_scores(img.rgba, ref))
            row.update(seconds=img.info["seconds"], seconds_min=min(img.info["repeat_seconds"]),
                       seconds_max=max(img.info["repeat_seconds"]), first_seconds=img.info["first_seconds"])
            rows.append(row)
    return rows, available


def _reference(entry, cam, quick):
    """The scene's reference rgba (float64) and a description of it."""
    if entry["exact"] is not None:
        return np.asarray(entry["exact"](cam), dtype=np.float64), {"kind": "exact", "what": entry["description"]}
    from .. import reference

    t0 = time.perf_counter()
    img = reference.converged(entry["volume"], entry["tf"], cam, tolerance=3e-4 if quick else 1e-4, max_levels=7)
    info = {k: img.info[k] for k in ("steps", "changes", "order", "error_estimate", "converged")}
    info.update(kind="converged", what="warpvol.reference.converged (float64, post, trilinear, no early termination)",
                seconds=time.perf_counter() - t0)
    return img.rgba.astype(np.float64), info


def run_sweep(out_dir="warpvol-bench", *, quick=False, scenes=None, methods=None, image=None, size=None,
              repeats=3, threads=None, peers=("fixed_point", "gpu"), progress=True, print_table=True,
              chart=True, calibrate=None):
    """Speed-against-accuracy sweeps of every method's knobs; writes ``sweep.csv``, ``sweep.json``, ``sweep.png``.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    quick : bool
        The ``--quick`` knob values and scenes (blob, sphere, neghip), 48^2 images.
    scenes : sequence of str, optional
        Keys of :data:`SWEEP_SCENES`.
    methods : sequence of str, optional
        Methods to sweep (default every registered method whose spec declares a ``sweep``).
    image : int, optional
        Base image width and height (default 48 quick, 128 full); the reference is rendered at it.
    size : int, optional
        Voxels per axis of the analytic scenes.
    repeats : int
        Warm renders per point (>= 3); the median is the point's time.
    threads : int, optional
        CPU threads for every render (default all cores).
    peers : sequence of str
        VTK mappers drawn as points (``"fixed_point"``, ``"gpu"``); unavailable ones are reported.
    chart : bool
        Write ``sweep.png``.
    calibrate : str or Path, optional
        Also fit and write the cost table of ``method="auto"`` there (see :mod:`warpvol.analysis.auto`).

    Returns
    -------
    dict
        The JSON content: ``config``, ``environment``, ``scenes``, ``compile``, ``skipped``, ``peers``,
        ``points`` (one dict per row of the CSV), ``pareto`` (scene -> method -> point indices),
        ``memory_note``, ``files``.
    """
    import warpvol as wv
    from tqdm.auto import tqdm

    from .. import _device, _parallel, _validate
    from ..indirect import peers as _peers

    quick = _validate.boolean("quick", quick)
    repeats = _validate.integer("repeats", repeats, low=3)
    image = (48 if quick else 128) if image is None else _validate.integer("image", image, low=8, high=4096)
    threads = _parallel.default_threads() if threads is None else _validate.integer("threads", threads, low=1)
    peers = (peers,) if isinstance(peers, str) else tuple(peers)
    for p in peers:
        _validate.choice("peer", p, _peers.MAPPERS)
    registered = _registry.names()
    if methods is None:
        methods = [spec.name for spec in _registry.specs() if spec.sweep]
    else:
        methods = list(methods)
        for m in methods:
            _validate.choice("method", m, registered)
    skipped_methods = {spec.name: "no sweep knobs in its MethodSpec" for spec in _registry.specs()
                       if not spec.sweep and spec.name not in methods}
    plan, dropped = {}, {}
    for m in methods:
        plan[m], d = sweep_points(m, quick)
        if d:
            dropped[m] = d
    built = sweep_scenes(scenes, quick, size)
    raycast_steps = sweep_knobs("raycast", quick)["step_voxels"]
    n_vtk = len(peers) * len(raycast_steps)
    total = len(built) * (sum(len(v) for v in plan.values()) + n_vtk)

    wp = _device.warp()
    cache_before = _cache_entries(wp)
    load_before = _loadavg()
    t_start = time.perf_counter()
    rows, scene_info, peer_info, first_of = [], {}, {}, {}
    bar = tqdm(total=total, desc="warpvol bench sweep", unit="point", disable=not progress, leave=False,
               file=sys.stderr)
    try:
        for sname, entry in built.items():
            vol, tf = entry["volume"], entry["tf"]
            cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=image, height=image)
            bar.set_postfix_str(f"{sname}: reference")
            ref, rinfo = _reference(entry, cam, quick)
            scene_info[sname] = {"kind": entry["kind"], "description": entry["description"],
                                 "shape": list(vol.shape), "spacing": [float(s) for s in vol.spacing],
                                 "volume_bytes": int(vol.data.nbytes), "camera": repr(cam), "reference": rinfo}
            for m in methods:
                fixed = {"threads": threads} if "threads" in _registry.get(m).options else {}
                for knobs in plan[m]:
                    bar.set_postfix_str(f"{sname}: {_label(m, knobs)}")
                    row = _measure(vol, tf, cam, m, knobs, repeats, ref, fixed)
                    row.update(scene=sname, reference=rinfo["kind"])
                    if m not in first_of and "seconds" in row:
                        first_of[m] = row
                    rows.append(row)
                    bar.update()
            bar.set_postfix_str(f"{sname}: VTK")
            prow, avail = _peer_points(vol, tf, cam, ref, raycast_steps, repeats, peers, threads)
            for r in prow:
                r.update(scene=sname, reference=rinfo["kind"])
            rows.extend(prow)
            peer_info[sname] = avail
            bar.update(n_vtk)
    finally:
        bar.close()
    cache_after = _cache_entries(wp)

    # Pareto fronts per scene and method (warpvol methods; VTK rows are points only)
    pareto = {}
    for sname in built:
        pareto[sname] = {}
        for m in methods:
            idx = [i for i, r in enumerate(rows) if r["scene"] == sname and r["method"] == m and "rmse" in r]
            front = pareto_front([rows[i]["seconds"] for i in idx], [rows[i]["rmse"] for i in idx])
            pareto[sname][m] = [idx[j] for j in front]
            for j in front:
                rows[idx[j]]["pareto"] = True
    for r in rows:
        r.setdefault("pareto", False)

    if cache_before is None or cache_after is None:
        cache = "unknown"
    else:
        cache = "cold" if cache_after - cache_before else "warm"
    compile_info = {m: {"first_call_seconds": r["first_seconds"], "warm_seconds": r["seconds"],
                        "compile_and_setup_seconds": max(r["first_seconds"] - r["seconds"], 0.0),
                        "point": r["label"], "scene": r["scene"]} for m, r in first_of.items()}
    compile_info["kernel_cache"] = cache
    result = {
        "kind": "sweep",
        "config": {"quick": quick, "image": image, "repeats": repeats, "threads": threads, "peers": list(peers),
                   "methods": methods, "knobs": {m: {k: list(v) for k, v in sweep_knobs(m, quick).items()
                                                      if k not in dropped.get(m, ())} for m in methods},
                   "camera": "Camera.orbit(vol, azimuth=30, elevation=20, width=image, height=image), "
                             "perspective 30 deg",
                   "image_scale": "rendered at round(scale * image) and resized bilinearly to image x image"},
        "environment": _environment(wp, threads, load_before),
        "scenes": scene_info,
        "compile": compile_info,
        "skipped": {"methods": skipped_methods, "knobs": dropped},
        "peers": {"parameter_mapping": VTK_PARAMETER_MAPPING, "available": peer_info},
        "memory_note": MEMORY_NOTE,
        "points": rows,
        "pareto": pareto,
        "seconds": time.perf_counter() - t_start,
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"csv": str(out / "sweep.csv"), "json": str(out / "sweep.json")}
    write_csv(rows, out / "sweep.csv")
    if chart:
        plot_sweep(result, out / "sweep.png")
        files["chart"] = str(out / "sweep.png")
    if calibrate is not None:
        from ..analysis import auto

        auto.write_calibration(result, calibrate)
        files["calibration"] = str(calibrate)
    result["files"] = files
    (out / "sweep.json").write_text(json.dumps(result, indent=2, default=_validate.jsonable) + "\n")
    if print_table:
        print(format_sweep(result))
    return result


def _environment(wp, threads, load_before):
    try:
        import pyvista
        from vtkmodules.vtkCommonCore import vtkVersion

        vtk_version, pyvista_version = vtkVersion.GetVTKVersion(), pyvista.__version__
    except ImportError:  # pragma: no cover
        vtk_version = pyvista_version = None
    import warpvol as wv

    return {"threads": threads, "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "machine": platform.machine(),
            "warp": getattr(wp, "__version__", None), "vtk": vtk_version, "pyvista": pyvista_version,
            "warpvol": wv.__version__, "loadavg_1min_before": load_before, "loadavg_1min_after": _loadavg()}


def write_csv(rows, path):
    """Write sweep rows with the columns of :func:`csv_columns` for the rows' methods (missing values as
    empty cells)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    methods = [m for m in dict.fromkeys(r.get("method") for r in rows) if m in _registry.names()]
    columns = csv_columns(methods)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    return path


_ERROR_FLOOR = 1e-7  # RMSE drawn at least this on the log axis (an exact render would be at 0)


def plot_sweep(result, path):
    """Log-log chart of median warm time against RMSE, one panel per scene, Pareto fronts drawn.

    Every method's points are drawn faintly, its front as a line; VTK mappers are black / red
    markers; an unavailable mapper is named in the panel. RMSE below 1e-7 is drawn at 1e-7.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    rows = result["points"]
    scenes = list(result["scenes"])
    ncol = min(2, max(1, len(scenes)))
    nrow = math.ceil(len(scenes) / ncol) if scenes else 1
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 4.6 * nrow), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    vtk_style = {"vtk_fixed_point": dict(marker="X", color="k", s=60), "vtk_gpu": dict(marker="D", color="tab:red", s=40),
                 "vtk_smart": dict(marker="P", color="tab:gray", s=50)}
    for ax, sname in zip(axes.ravel(), scenes):
        for ci, m in enumerate(result["config"]["methods"]):
            pts = [r for r in rows if r["scene"] == sname and r["method"] == m and "rmse" in r]
            if not pts:
                continue
            col = colours[ci % len(colours)]
            ax.scatter([r["seconds"] for r in pts], [max(r["rmse"], _ERROR_FLOOR) for r in pts], s=12, alpha=0.35,
                       color=col)
            front = [rows[i] for i in result["pareto"][sname].get(m, [])]
            ax.plot([r["seconds"] for r in front], [max(r["rmse"], _ERROR_FLOOR) for r in front], "-o", ms=4,
                    color=col, label=f"{m} (Pareto front)")
        notes = []
        for mapper, av in result["peers"]["available"].get(sname, {}).items():
            key = f"vtk_{mapper}"
            pts = [r for r in rows if r["scene"] == sname and r["method"] == key and "rmse" in r]
            if pts:
                ax.scatter([r["seconds"] for r in pts], [max(r["rmse"], _ERROR_FLOOR) for r in pts],
                           label=key, zorder=5, **vtk_style.get(key, {}))
            elif not av["available"]:
                notes.append(f"{key}: unavailable")
        if notes:
            ax.text(0.02, 0.02, "\n".join(notes), transform=ax.transAxes, fontsize=7, va="bottom")
        sc = result["scenes"][sname]
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{sname} ({'x'.join(str(n) for n in sc['shape'][::-1])}), vs {sc['reference']['kind']}",
                     fontsize=10)
        ax.set_xlabel("median warm time per image [s]")
        ax.set_ylabel("RMSE (premultiplied RGBA)")
        ax.grid(True, which="both", alpha=0.2)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(scenes):]:
        ax.set_visible(False)
    fig.suptitle(f"warpvol: time against error, {result['config']['image']}^2 images, "
                 f"{result['config']['threads']} threads")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def format_sweep(result):
    """Readable summary of a :func:`run_sweep` result: each method's Pareto front per scene."""
    rows = result["points"]
    lines = [f"warpvol bench sweep: {len(rows)} points, {len(result['scenes'])} scenes, "
             f"{result['config']['image']}^2 images, {result['seconds']:.1f} s; kernel cache "
             f"{result['compile']['kernel_cache']}"]
    for sname, fronts in result["pareto"].items():
        lines.append(f"{sname} (vs {result['scenes'][sname]['reference']['kind']}):")
        for m, idx in fronts.items():
            front = " | ".join(f"{rows[i]['seconds'] * 1e3:.1f} ms, {rows[i]['rmse']:.1e}" for i in idx)
            lines.append(f"  {m:10} {front}")
        for r in rows:
            if r["scene"] == sname and r["method"].startswith("vtk_") and "rmse" in r:
                lines.append(f"  {r['label']:22} {r['seconds'] * 1e3:.1f} ms, {r['rmse']:.1e}")
        for mapper, av in result["peers"]["available"].get(sname, {}).items():
            if not av["available"]:
                lines.append(f"  vtk_{mapper}: unavailable ({av['detail']})")
    for m, reason in result["skipped"]["methods"].items():
        lines.append(f"skipped {m}: {reason}")
    for m, knobs in result["skipped"]["knobs"].items():
        lines.append(f"{m}: knobs not accepted, dropped: {', '.join(knobs)}")
    for m, c in result["compile"].items():
        if isinstance(c, dict):
            lines.append(f"first call {m}: {c['first_call_seconds']:.2f} s (compile + set-up "
                         f"{c['compile_and_setup_seconds']:.2f} s)")
    load, cores = result["environment"].get("loadavg_1min_before"), result["environment"].get("cpu_count") or 1
    if load is not None and load > 0.5 * cores:
        lines.append(f"note: 1-minute load average {load:.2f} on {cores} cores before the run: timings are noisy")
    return "\n".join(lines)


def add_arguments(parser):
    """Add the bench options to an ``argparse`` parser (used by ``warpvol bench``).

    Without ``--targets`` the command runs the speed-against-accuracy sweep (:func:`run_sweep`);
    with it, the perf-target table (:func:`run_bench`).
    """
    # No argparse defaults where the default depends on the mode, --quick or the machine (SUPPRESS
    # keeps "(default: None)" out of help texts formatted with ArgumentDefaultsHelpFormatter)
    parser.add_argument("--targets", action="store_true",
                        help="the perf-target table instead of the sweep: raycast on 1 and all threads, cold and "
                             "warm start, time ratio to VTK's fixed_point mapper")
    parser.add_argument("--size", type=int, default=argparse.SUPPRESS,
                        help=f"voxels per axis: targets' bench volume (default {DEFAULT_SIZE}; {QUICK_SIZE} with "
                             "--quick); sweep: the analytic scenes (default 64; 32 with --quick)")
    parser.add_argument("--image", type=int, default=argparse.SUPPRESS,
                        help=f"image width and height (targets: default {DEFAULT_IMAGE}, {QUICK_IMAGE} with --quick; "
                             "sweep: 128, 48 with --quick)")
    parser.add_argument("--step-voxels", type=float, default=1.0,
                        help="targets: sample distance in voxel spacings")
    parser.add_argument("--repeats", type=int, default=3, help="warm renders per configuration (median; sweep: >= 3)")
    parser.add_argument("--threads", type=int, default=argparse.SUPPRESS,
                        help="threads for the renders ('all threads' of the targets; default: all cores)")
    parser.add_argument("--peers", default=argparse.SUPPRESS,
                        help="comma-separated VTK mappers: fixed_point, gpu, smart (default: fixed_point for "
                             "the targets, fixed_point,gpu for the sweep)")
    parser.add_argument("--no-peers", action="store_true", help="warpvol only (no VTK)")
    parser.add_argument("--scenes", default=argparse.SUPPRESS,
                        help=f"sweep: comma-separated scenes from {', '.join(SWEEP_SCENES)} (default: all; "
                             "gaussian_blob,sphere,neghip with --quick)")
    parser.add_argument("--methods", default=argparse.SUPPRESS,
                        help="sweep: comma-separated methods (default: every registered method with sweep knobs)")
    parser.add_argument("--calibrate", default=argparse.SUPPRESS, metavar="PATH",
                        help="sweep: also write the cost table of method='auto' to PATH "
                             "(the shipped one is warpvol/analysis/auto_calibration.json)")
    parser.add_argument("--quick", action="store_true",
                        help=f"small and fast: targets {QUICK_SIZE}^3 voxels, {QUICK_IMAGE}^2 pixels; sweep the "
                             "--quick knob values on 3 scenes at 48^2 (under 2 minutes on 2 cores)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-o", "--out", default=argparse.SUPPRESS,
                        help="targets: write the result as JSON to this file; sweep: output directory for "
                             "sweep.csv, sweep.json, sweep.png (default warpvol-bench)")
    return parser


def _split(text):
    return tuple(p.strip() for p in text.split(",") if p.strip())


def run_from_args(args):
    """Run the benchmark from parsed :func:`add_arguments` options; returns the exit status 0."""
    quick = getattr(args, "quick", False)
    targets = getattr(args, "targets", False)
    size, image = getattr(args, "size", None), getattr(args, "image", None)
    no_peers = getattr(args, "no_peers", False)
    default_peers = "fixed_point" if targets else "fixed_point,gpu"
    peers = () if no_peers else _split(getattr(args, "peers", default_peers))
    progress = not getattr(args, "no_progress", False)
    if not targets:
        scenes = getattr(args, "scenes", None)
        methods = getattr(args, "methods", None)
        run_sweep(getattr(args, "out", "warpvol-bench"), quick=quick, scenes=_split(scenes) if scenes else None,
                  methods=_split(methods) if methods else None, image=image, size=size, repeats=args.repeats,
                  threads=getattr(args, "threads", None), peers=peers, progress=progress,
                  calibrate=getattr(args, "calibrate", None))
        return 0
    if size is None:
        size = QUICK_SIZE if quick else DEFAULT_SIZE
    if image is None:
        image = QUICK_IMAGE if quick else DEFAULT_IMAGE
    run_bench(size=size, image=image, step_voxels=args.step_voxels, repeats=args.repeats,
              threads=getattr(args, "threads", None), peers=peers, out=getattr(args, "out", None),
              progress=progress)
    return 0


def main(argv=None):
    """``python -m warpvol.studies.bench [--quick] [-o DIR]`` (sweep) or ``... --targets [-o out.json]`` (perf targets)."""
    parser = argparse.ArgumentParser(
        prog="python -m warpvol.studies.bench",
        description="Speed against accuracy: every method's quality knobs on analytic and real scenes, "
                    "scored against exact or converged references, with VTK's mappers as points "
                    "(default), or with --targets the perf-target table: raycast on 1 and all threads "
                    "against VTK's fixed_point mapper on the same scene.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_from_args(args)
    except (ValueError, TypeError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
