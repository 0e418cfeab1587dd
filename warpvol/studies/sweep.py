"""Speed against accuracy: every method's quality knobs, timed and scored.

``warpvol bench`` (or :func:`run_sweep`) renders every registered method over its quality knobs,
declared by each method's :class:`~warpvol.MethodSpec` (``sweep``: step or slice spacing, image size,
classification, interpolation, opacity correction, splat radius), on analytic scenes with exact answers
(:func:`warpvol.analysis.scenes.gaussian_blob`, :func:`warpvol.analysis.scenes.sphere`) and on real volumes from
:mod:`warpvol.assets` (neghip and the CT head, both package data)
scored against the converged float64 reference (:func:`warpvol.reference.converged`).
Per point it records RMSE, max-abs and SSIM (:mod:`warpvol.analysis.metrics`), the median of ``repeats``
(>= 3) warm renders with the first call (compilation, kernel-cache load, per-volume set-up)
reported apart, peak memory and samples per second, and marks each method's Pareto front. VTK's
``fixed_point`` and ``gpu`` mappers join as points (same volume, TF, camera, sample distance).
Output: ``sweep.csv``, ``sweep.json`` and ``sweep.png`` (log-log time against RMSE). The
perf-target table is ``warpvol bench --targets`` (:mod:`warpvol.studies.targets`).
"""

from __future__ import annotations

import itertools
import math
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from .. import _device, _parallel, _validate, assets, reference
from ..analysis import metrics
from ..analysis import scenes as _scenes
from ..indirect import peers as _peers
from ..renderers import registry as _registry
from ..rendering import render
from ..scene.camera import Camera
from ..scene.transfer import TransferFunction
from ..scene.volume import Volume
from .charts import plot_sweep
from .records import environment, kernel_cache_entries, loadavg, write_csv, write_json

__all__ = ["run_sweep", "sweep_points", "sweep_scenes", "sweep_knobs", "pareto_front", "peak_memory",
           "format_sweep", "SWEEP_SCENES", "VTK_PARAMETER_MAPPING", "MEMORY_NOTE"]


# --- sweeps: speed against accuracy ------------------------------------------------------------------
def sweep_knobs(method, quick=False):
    """The quality knobs of ``method`` from its :class:`~warpvol.MethodSpec`: knob -> values.

    ``MethodSpec.sweep`` (the full run) or ``sweep_quick`` (``--quick``). The knob ``step_voxels``
    sets ``step`` in units of the smallest voxel spacing, ``image_scale`` renders at that fraction of
    the base image size (then resized up for scoring); every other knob is the option of that name.

    Parameters
    ----------
    method : str
        A registered method.
    quick : bool
        The ``--quick`` values.
    """
    spec = _registry.get(method)
    return dict(spec.sweep_quick if quick else spec.sweep)


#: name -> (kind, what, quick). Analytic scenes are scored against their closed form, assets
#: against :func:`warpvol.reference.converged`.
SWEEP_SCENES = {
    "gaussian_blob": ("analytic", "Gaussian density, kappa = k rho: erf optical depth (scenes.gaussian_blob)", True),
    "sphere": ("analytic", "sphere distance field with a TF step: exact chords (scenes.sphere)", True),
    "neghip": ("asset", "sim_neghip_64x64x64_uint8, TF preset 'grayscale'", True),
    "ct_head": ("asset", "ct_head_headsq (64 x 64 x 93), TF preset 'ct_skin'", False),
    "neghip_gradient": ("asset", "sim_neghip_64x64x64_uint8, TF preset 'grayscale' with gradient_opacity "
                                 "[(0, 0), (0.05 range per voxel, 1)]: the cost and error of classifying by |grad f| "
                                 "(methods that cannot are error rows)", False),
}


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

    Parameters
    ----------
    fn : callable
        Called with no arguments.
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

    Parameters
    ----------
    method : str
        A registered method.
    quick : bool
        The ``--quick`` values.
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
    quick : bool
        The ``--quick`` defaults.
    size : int, optional
        Voxels per axis of the analytic scenes (default 32 quick, 64 full).
    """
    if names is None:
        names = [k for k, v in SWEEP_SCENES.items() if v[2] or not quick]
    n = (32 if quick else 64) if size is None else _validate.integer("size", size, low=8)
    out = {}
    for name in names:
        if name not in SWEEP_SCENES:
            raise ValueError(f"unknown scene {name!r}; valid: {', '.join(SWEEP_SCENES)}")
        kind, what, _ = SWEEP_SCENES[name]
        if name in ("gaussian_blob", "sphere"):
            sc = getattr(_scenes, name)(shape=(n, n, n))
            vol, tf, exact = sc.volume, sc.tf, sc.exact
        elif name in ("neghip", "neghip_gradient"):
            vol = assets.load_asset("sim_neghip_64x64x64_uint8")
            tf, exact = TransferFunction.preset("grayscale", range=vol.scalar_range), None
            if name == "neghip_gradient":
                lo, hi = vol.scalar_range
                g1 = 0.05 * (hi - lo) / float(np.min(vol.spacing))
                tf = TransferFunction(tf.points, unit_distance=tf.unit_distance, gradient_opacity=[(0.0, 0.0), (g1, 1.0)])
        else:
            vol = assets.load_asset("ct_head_headsq")
            tf, exact = TransferFunction.preset("ct_skin", range=vol.scalar_range), None
        out[name] = dict(volume=vol, tf=tf, kind=kind, exact=exact, description=what)
    return out


def _resize(rgba, shape):
    """Bilinear resize of an (h, w, 4) image to ``shape`` (skimage, pixel areas aligned)."""
    if rgba.shape[:2] == tuple(shape):
        return rgba
    from skimage.transform import resize

    return resize(rgba, tuple(shape) + (rgba.shape[2],), order=1, mode="edge", anti_aliasing=False,
                  preserve_range=True)


def _scores(rgba, ref):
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
        first, secs, ksecs, img = _time_renders(lambda: render(vol, tf, rcam, method=method, **options),
                                                repeats)
        fresh = Volume(vol.data, spacing=vol.spacing, origin=vol.origin, name=vol.name)
        _, py_bytes, warp_bytes = peak_memory(lambda: render(fresh, tf, rcam, method=method, **options))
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
    progress : bool
        Show a tqdm progress bar (on stderr) over the points.
    print_table : bool
        Print each method's Pareto front per scene (:func:`format_sweep`, stdout).
    chart : bool
        Write ``sweep.png``.
    calibrate : str or Path, optional
        Also time the cost points of :mod:`warpvol.studies.calibration` on the same scenes and write the
        fitted cost table of ``method="auto"`` there (see :mod:`warpvol.analysis.auto`).

    Returns
    -------
    dict
        The JSON content: ``config``, ``environment``, ``scenes``, ``compile``, ``skipped``, ``peers``,
        ``points`` (one dict per row of the CSV), ``pareto`` (scene -> method -> point indices),
        ``memory_note``, ``files``.
    """
    from tqdm.auto import tqdm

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
    cache_before = kernel_cache_entries(wp)
    load_before = loadavg()
    t_start = time.perf_counter()
    rows, scene_info, peer_info, first_of = [], {}, {}, {}
    bar = tqdm(total=total, desc="warpvol bench sweep", unit="point", disable=not progress, leave=False,
               file=sys.stderr)
    try:
        for sname, entry in built.items():
            vol, tf = entry["volume"], entry["tf"]
            cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=image, height=image)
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
    cache_after = kernel_cache_entries(wp)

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
        "environment": environment(wp, load_before, threads=threads),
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
        from .calibration import calibration_points

        points = calibration_points(built, methods=methods, repeats=repeats, threads=threads, progress=progress)
        auto.write_calibration(result, calibrate, points=points)
        files["calibration"] = str(calibrate)
    result["files"] = files
    write_json(result, out / "sweep.json")
    if print_table:
        print(format_sweep(result))
    return result


def format_sweep(result):
    """Readable summary of a :func:`run_sweep` result: each method's Pareto front per scene.

    Parameters
    ----------
    result : dict
        What :func:`run_sweep` returns.
    """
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
