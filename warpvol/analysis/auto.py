"""``wv.render(..., method="auto", tolerance=...)``: the cheapest method expected to meet an error tolerance.

The choice
----------
``tolerance`` is an RMSE of the premultiplied RGBA image against the converged float64 reference
(:func:`warpvol.reference.converged`: post-classified, trilinear, no early termination, step -> 0).
:func:`render_auto`

1. renders a low-resolution **probe** of the same view (the camera with the longer side
   ``PROBE_SIZE`` pixels, same framing);
2. builds a **step-doubling reference** on the probe: ray casting at ``h, h/2, h/4``
   (``h = LADDER_STEP`` voxels), the observed order ``p`` from two successive differences and the
   Richardson extrapolation

   .. math:: D_1 = \\lVert I_h - I_{h/2} \\rVert,\\quad D_2 = \\lVert I_{h/2} - I_{h/4} \\rVert,\\quad
             p = \\log_2 (D_1 / D_2),\\quad
             I^* = I_{h/4} + \\frac{I_{h/4} - I_{h/2}}{2^p - 1},

   (with ``E(h) ~ K h^p`` the leading error term cancels in ``I*``; ``p`` is clamped to [0.5, 3]);
   its own uncertainty is ``u = RMSE(I*, I_{h/4})``;
3. renders every **candidate** of :func:`candidate_settings` (each registered method with a ``cost``, in each
   of its ``MethodSpec.auto`` settings) on the probe and estimates
   its error as ``e = RMSE(I_candidate, I*) + u``;
4. estimates each candidate's **time** at the requested size from the calibrated cost table
   ``auto_calibration.json`` (``seconds = overhead + seconds_per_sample * samples``, the probe's
   sample count scaled by the pixel ratio);
5. picks the cheapest candidate with ``SAFETY * e <= tolerance``. When none qualifies, ray casting
   at the step the observed order predicts, ``h_c (tolerance / (SAFETY e_c))^{1/p}`` from the finest
   ray-cast candidate ``h_c`` (not below ``h/4``), is chosen.

Early termination of every candidate is set to ``1 - tolerance / 4`` (bound on the alpha error it
adds, ``docs/integrator.md``), clipped to [0.9, 1 - 1e-7].

Calibration
-----------
``auto_calibration.json`` (next to this module) holds per method (and ray-casting classification)
the non-negative least-squares fit of warm seconds against samples
(:func:`fit_calibration`) over the timing points of :func:`warpvol.studies.calibration.calibration_points`:
every cost key on the sweep's scenes (Gaussian blob, sphere, neghip; the CT head in the full run) at image
sizes 16x apart in pixels, each the fastest of repeated warm renders. (The sweep's own 48² points do not
pin the slope down: overhead and noise outweigh the sample term there.) Regenerate it on a quiet
target machine with::

    warpvol bench --quick --calibrate warpvol/analysis/auto_calibration.json

A method the file does not cover costs what its ``MethodSpec.cost`` says (nanoseconds per sample,
or its own callable). The tolerance check itself needs
no calibration: the error estimates are measured on the probe for every call.

``img.info["auto"]`` reports the tolerance, the choice, its estimated error and time, every
candidate considered (estimated error, estimated seconds, whether it qualified), the probe size,
the observed order, the reference uncertainty and the seconds the choice took.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from .. import _validate
from ..renderers import registry as _methods
from ..renderers.registry import MethodSpec, Option, register_method
from ..rendering import check_scene, render

__all__ = ["render_auto", "choose", "candidate_settings", "estimate_seconds", "DEFAULT_TOLERANCE", "MIN_TOLERANCE", "SAFETY",
           "PROBE_SIZE", "LADDER_STEP", "calibration", "fit_calibration", "write_calibration",
           "CALIBRATION_FILE"]

#: Tolerance used when ``tolerance`` is not given (RMSE of premultiplied RGBA).
DEFAULT_TOLERANCE = 0.01
#: Smallest accepted tolerance: below it float32 rounding of the renders dominates.
MIN_TOLERANCE = 1e-5
#: An estimated error must stay below ``tolerance / SAFETY``.
SAFETY = 2.0
#: Longer side of the probe image in pixels.
PROBE_SIZE = 48
#: Coarsest step of the step-doubling reference ladder, in voxel spacings.
LADDER_STEP = 0.25
#: Options ``method="auto"`` takes besides ``model``.
OPTIONS = ("tolerance", "methods", "threads", "device")
MODELS = ("emission_absorption", "absorption")
CALIBRATION_FILE = Path(__file__).with_name("auto_calibration.json")


def candidate_settings(methods=None):
    """``(method, setting)`` pairs ``method="auto"`` tries: every registered method with a ``cost``,
    each of its ``MethodSpec.auto`` settings (steps as ``step_voxels``), optionally only ``methods``.

    Parameters
    ----------
    methods : collection of str, optional
        Method names to keep (default ``None``: every method with a cost).

    Returns
    -------
    list of (str, dict)
    """
    out = []
    for spec in _methods.specs():
        if spec.cost is None or (methods is not None and spec.name not in methods):
            continue
        out += [(spec.name, dict(setting)) for setting in spec.auto]
    return out


def _tolerance(value):
    if value is None:
        return DEFAULT_TOLERANCE
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"tolerance must be a positive finite float (RMSE), got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"tolerance must be a positive finite float (RMSE of premultiplied RGBA), got {v!r}")
    if v < MIN_TOLERANCE:
        raise ValueError(f"tolerance {v:g} is below {MIN_TOLERANCE:g}, where float32 rounding of the renders "
                         "dominates; use tolerance >= 1e-5")
    return v


def _check_methods(value, context=None):
    known = [n for n, _ in candidate_settings()]
    known = list(dict.fromkeys(known))
    if value is None:
        return tuple(known)
    methods = (value,) if isinstance(value, str) else tuple(value)
    if not methods:
        raise ValueError(f"methods must name at least one of {', '.join(known)}")
    for m in methods:
        _validate.choice("methods[i]", m, known)
    return methods


# --- calibration ------------------------------------------------------------------------------------
_CAL_CACHE = {}


def calibration(path=None):
    """The cost table ``{key: {"overhead_seconds", "seconds_per_sample"}}`` (``{}`` if the file is missing).

    Parameters
    ----------
    path : str or os.PathLike, optional
        The JSON file (default ``CALIBRATION_FILE``); read once per path and cached (an unreadable
        or invalid file counts as missing).

    Returns
    -------
    dict
        Cost key (``"raycast/post"``, ``"shearwarp"`` ...) -> fit.
    """
    path = Path(CALIBRATION_FILE if path is None else path)
    key = str(path)
    if key not in _CAL_CACHE:
        try:
            data = json.loads(path.read_text())
            _CAL_CACHE[key] = data.get("costs", {})
        except (OSError, ValueError):
            _CAL_CACHE[key] = {}
    return _CAL_CACHE[key]


def _cost_key(method, options):
    cls = options.get("classification", "post")
    return f"{method}/{cls}" if method == "raycast" else method


def estimate_seconds(spec, vol, cam, options, samples, costs):
    """Seconds of a render with ``samples`` samples: the calibrated fit where the cost table has the
    method (``overhead + seconds_per_sample * samples``), else the spec's ``cost`` (ns per sample, or
    its callable).

    Parameters
    ----------
    spec : MethodSpec
        The method.
    vol : Volume
        The volume (passed to a callable ``cost``).
    cam : Camera
        The camera (likewise).
    options : dict
        The setting's options (``classification`` picks the raycast cost key).
    samples : int or float
        The samples the render is expected to take.
    costs : dict
        The cost table (:func:`calibration`).

    Returns
    -------
    float
    """
    fit = costs.get(_cost_key(spec.name, options))
    if fit is not None:
        return fit["overhead_seconds"] + fit["seconds_per_sample"] * samples
    if callable(spec.cost):
        return float(spec.cost(vol, cam, options))
    return spec.cost * 1e-9 * samples


def fit_calibration(points):
    """Fit ``seconds = overhead + seconds_per_sample * samples`` per cost key by non-negative least squares.

    ``scipy.optimize.nnls`` on the columns ``(1, samples)``: the least-squares line whose intercept
    and slope are both >= 0 (an unconstrained fit of noisy points can turn either negative). A key
    whose points leave the slope at 0 (all at one sample count, or times falling with samples) falls
    back to the median of ``seconds / samples`` with zero overhead.

    Parameters
    ----------
    points : sequence of dict
        Timing rows (``method``, ``classification``, ``seconds``, ``samples``): those of
        :func:`warpvol.studies.calibration.calibration_points`, or any benchmark rows.

    Returns
    -------
    dict
        key -> ``{"overhead_seconds", "seconds_per_sample", "points"}``.
    """
    from scipy.optimize import nnls

    groups = {}
    for r in points:
        if "seconds" not in r or not r.get("samples") or r["method"].startswith("vtk_"):
            continue
        cls = r.get("classification") or "post"
        key = f"raycast/{cls}" if r["method"] == "raycast" else r["method"]
        groups.setdefault(key, []).append((float(r["samples"]), float(r["seconds"])))
    out = {}
    for key, xy in groups.items():
        x, y = np.array(xy).T
        a, b = 0.0, 0.0
        if len(xy) >= 2 and np.ptp(x) > 0:
            scale = float(np.max(x))  # columns of like size keep nnls well conditioned
            (a, b), _ = nnls(np.column_stack([np.ones_like(x), x / scale]), y)
            b /= scale
        if not b > 0.0:
            a, b = 0.0, float(np.median(y / x))
        out[key] = {"overhead_seconds": float(a), "seconds_per_sample": float(b), "points": len(xy)}
    return out


def write_calibration(sweep, path=None, points=None):
    """Write the cost table fitted to a :func:`warpvol.studies.bench.run_sweep` result as JSON; returns the path.

    Parameters
    ----------
    sweep : dict
        The sweep result (``points``, ``scenes``, ``config``, ``environment``).
    path : str or os.PathLike, optional
        Where to write (default ``CALIBRATION_FILE``); parent directories are created.
    points : sequence of dict, optional
        The timing rows to fit (:func:`warpvol.studies.calibration.calibration_points`, and what
        ``--calibrate`` passes); default the sweep's own points.

    Returns
    -------
    pathlib.Path
    """
    path = Path(CALIBRATION_FILE if path is None else path)
    points = sweep.get("points", []) if points is None else list(points)
    images = sorted({int(r["image"]) for r in points if "image" in r})
    data = {
        "description": "Cost table of method='auto' (warpvol.analysis.auto): seconds = overhead_seconds + "
                       "seconds_per_sample * samples, fitted (non-negative least squares) to the fastest of "
                       "repeated warm renders at image sizes 16x apart in pixels. Regenerate with "
                       "`warpvol bench --quick --calibrate warpvol/analysis/auto_calibration.json`.",
        "calibrated_on": sorted(sweep.get("scenes", {})),
        "image": images or sweep.get("config", {}).get("image"),
        "threads": sweep.get("config", {}).get("threads"),
        "machine": {k: sweep.get("environment", {}).get(k) for k in ("platform", "machine", "cpu_count", "warp")},
        "costs": fit_calibration(points),
        "timings": [{k: r[k] for k in ("scene", "method", "classification", "image", "samples", "seconds")
                     if k in r} for r in points if r.get("samples")],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    _CAL_CACHE.pop(str(path), None)
    return path


# --- the choice -------------------------------------------------------------------------------------
def _probe_camera(cam):
    side = max(cam.width, cam.height)
    if side <= PROBE_SIZE:
        return cam
    f = PROBE_SIZE / side
    return cam.replace(width=max(8, int(round(cam.width * f))), height=max(8, int(round(cam.height * f))))


def _options_for(vol, method, spec, model, termination, extra):
    mspec = _methods.get(method)
    opts = {k: v for k, v in extra.items() if k in mspec.options}  # threads, device where it has them
    opts["model"] = model
    for k, v in spec.items():
        if k == "step_voxels":
            opts["step"] = float(v) * float(np.min(vol.spacing))
        else:
            opts[k] = v
    if mspec.terminates_early:
        opts.update(mspec.front_to_back_options())
        opts["early_termination"] = termination
    return opts


def _rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)))


def choose(vol, tf, cam, tolerance=DEFAULT_TOLERANCE, *, model="emission_absorption", methods=None, **extra):
    """Pick the cheapest candidate expected to meet ``tolerance`` (see the module docstring).

    Parameters
    ----------
    vol, tf, cam : Volume, TransferFunction, Camera
    tolerance : float
        RMSE of premultiplied RGBA against the converged reference, > 0.
    model : {"emission_absorption", "absorption"}
    methods : sequence of str, optional
        Restrict the candidates to these methods.
    **extra
        ``threads``, ``device``: passed to every render.

    Returns
    -------
    method : str
    options : dict
        Render options of the choice.
    report : dict
        What ``img.info["auto"]`` holds.
    """
    check_scene(vol, tf, cam)
    unknown = sorted(set(extra) - {"threads", "device"})
    if unknown:
        raise TypeError(f"choose() got unknown option(s) {', '.join(map(repr, unknown))}; valid: threads, device")
    tol = _tolerance(tolerance)
    model = _validate.choice("model", model, MODELS)
    methods = _check_methods(methods)
    t0 = time.perf_counter()
    probe = _probe_camera(cam)
    pixel_ratio = (cam.width * cam.height) / (probe.width * probe.height)
    h0 = float(np.min(vol.spacing))

    # Step-doubling reference on the probe (Richardson)
    ladder = [render(vol, tf, probe, method="raycast", model=model, step=LADDER_STEP * h0 / 2 ** k,
                        early_termination=None, **extra).rgba.astype(np.float64) for k in range(3)]
    d1, d2 = _rmse(ladder[0], ladder[1]), _rmse(ladder[1], ladder[2])
    p = float(np.clip(math.log2(d1 / d2), 0.5, 3.0)) if d1 > 0 and d2 > 0 else 2.0
    ref = ladder[2] + (ladder[2] - ladder[1]) / (2.0 ** p - 1.0)
    unc = _rmse(ref, ladder[2])

    termination = float(np.clip(1.0 - tol / 4.0, 0.9, 1.0 - 1e-7))
    costs = calibration()
    candidates = []
    for method, spec in candidate_settings(methods):
        o = _options_for(vol, method, spec, model, termination, extra)
        entry = {"method": method, "options": _validate.plain(o), "spec": dict(spec)}
        try:
            img = render(vol, tf, probe, method=method, **o)
        except (TypeError, ValueError) as exc:
            entry.update(skipped=f"{type(exc).__name__}: {exc}", feasible=False)
            candidates.append(entry)
            continue
        err = _rmse(img.rgba, ref) + unc
        samples = float(img.info.get("samples", 0) or 0) * pixel_ratio
        secs = estimate_seconds(_methods.get(method), vol, cam, o, samples, costs)
        entry.update(estimated_error=err, estimated_seconds=secs, estimated_samples=samples,
                     feasible=bool(SAFETY * err <= tol), _options=o)
        candidates.append(entry)

    feasible = [c for c in candidates if c.get("feasible")]
    if feasible:
        best = min(feasible, key=lambda c: (c["estimated_seconds"], c["estimated_error"]))
        within = True
    else:
        # Ray casting at the step the observed order predicts (not finer than the ladder's finest)
        rc = [c for c in candidates if c["method"] == "raycast" and "estimated_error" in c
              and c["spec"].get("classification", "post") == "post"]
        if rc:
            fin = min(rc, key=lambda c: c["spec"]["step_voxels"])
            h_c = fin["spec"]["step_voxels"]
            h_new = max(h_c * (tol / (SAFETY * fin["estimated_error"])) ** (1.0 / p), LADDER_STEP / 4.0)
            o = _options_for(vol, "raycast", {"step_voxels": h_new}, model, termination, extra)
            est = fin["estimated_error"] * (h_new / h_c) ** p + unc
            factor = h_c / h_new
            best = {"method": "raycast", "options": _validate.plain(o), "spec": {"step_voxels": h_new},
                    "estimated_error": est, "estimated_seconds": fin["estimated_seconds"] * factor,
                    "feasible": bool(SAFETY * est <= tol), "extrapolated": True, "_options": o}
            candidates.append(best)
            within = best["feasible"]
        else:
            best = min((c for c in candidates if "estimated_error" in c), key=lambda c: c["estimated_error"])
            within = False
    report = {
        "tolerance": tol,
        "choice": {"method": best["method"], "options": best["options"]},
        "estimated_error": best["estimated_error"],
        "estimated_seconds": best["estimated_seconds"],
        "expected_within_tolerance": within,
        "candidates": [{k: v for k, v in c.items() if not k.startswith("_")} for c in candidates],
        "probe": [probe.width, probe.height],
        "ladder_steps": [LADDER_STEP * h0 / 2 ** k for k in range(3)],
        "order": p,
        "reference_uncertainty": unc,
        "safety": SAFETY,
        "early_termination": termination,
        "calibration": str(CALIBRATION_FILE) if costs else "none (each method's MethodSpec.cost)",
        "seconds": time.perf_counter() - t0,
    }
    return best["method"], best["_options"], report


def render_auto(vol, tf, cam, *, model="emission_absorption", tolerance=None, methods=None, threads=None,
                device="cpu"):
    """``wv.render(vol, tf, cam, method="auto", tolerance=..., ...)``.

    Parameters
    ----------
    vol, tf, cam : Volume, TransferFunction, Camera
    model : {"emission_absorption", "absorption"}
    tolerance : float, optional
        RMSE of premultiplied RGBA against the converged float64 reference; positive, finite and at
        least ``MIN_TOLERANCE`` (1e-5). Default :data:`DEFAULT_TOLERANCE` (0.01).
    methods : sequence of str, optional
        Only consider these methods (default every registered method with a ``cost``).
    threads, device
        Passed to every render.

    Returns
    -------
    Image
        The chosen method's image; ``info["auto"]`` holds the report of :func:`choose` and
        ``info["seconds"]`` includes the time of the choice.
    """
    extra = {"device": device} if threads is None else {"threads": threads, "device": device}
    method, opts, report = choose(vol, tf, cam, tolerance, model=model, methods=methods, **extra)
    img = render(vol, tf, cam, method=method, **opts)
    img.info["auto"] = report
    img.info["requested_method"] = "auto"
    img.info["seconds"] = float(img.info.get("seconds", 0.0)) + report["seconds"]
    return img


register_method(MethodSpec(
    "auto", render_auto, MODELS,
    {"tolerance": Option(None, check=lambda v, ctx: _tolerance(v),
                         doc=f"RMSE against the converged reference to stay within; None: {DEFAULT_TOLERANCE}"),
     "methods": Option(None, check=lambda v, ctx: _check_methods(v),
                       doc="only consider these methods; None: every method with a cost"),
     "threads": Option(None, doc="CPU threads of every render"),
     "device": Option("cpu", doc="device of every render")},
    variants={}, doc="the cheapest method and settings expected to meet a tolerance"))
