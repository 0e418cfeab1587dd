"""Records of the benchmark runs: the machine they ran on, their JSON and CSV files.

:func:`environment` is what ``sweep.json`` and the ``--targets`` JSON say about the machine, the
library versions and the 1-minute load average before and after the run (other processes on the
cores skew the timings); :func:`write_json` writes a result; :func:`write_csv` writes the sweep's
rows with the columns of :func:`csv_columns`.
"""

from __future__ import annotations

import csv
import json
import os
import platform
from pathlib import Path

from .. import __version__, _validate
from ..renderers import registry as _registry

__all__ = ["environment", "loadavg", "kernel_cache_entries", "write_json", "write_csv", "knob_columns",
           "csv_columns"]


def loadavg():
    """The 1-minute load average, or None where this platform has none."""
    try:
        return float(os.getloadavg()[0])
    except (OSError, AttributeError):  # not available on this platform
        return None


def kernel_cache_entries(wp):
    """The names in Warp's kernel cache directory, or None where it cannot be listed.

    A name more after a render than before means a cold start (the kernel was compiled).

    Parameters
    ----------
    wp : module
        The initialised ``warp`` module (``warpvol._device.warp()``).
    """
    try:
        return set(os.listdir(wp.config.kernel_cache_dir))
    except (OSError, TypeError, AttributeError):
        return None


def environment(wp, load_before, **threads):
    """The machine, the library versions and the load average of a run.

    Parameters
    ----------
    wp : module
        The initialised ``warp`` module.
    load_before : float or None
        :func:`loadavg` before the run (the one after is taken now).
    **threads
        Thread counts recorded first, by key (the sweep's ``threads``, the targets' ``threads_all``).

    Returns
    -------
    dict
        ``**threads``, ``cpu_count``, ``python``, ``platform``, ``machine``, ``processor``, ``warp``,
        ``vtk``, ``pyvista``, ``warpvol``, ``loadavg_1min_before``, ``loadavg_1min_after``.
    """
    try:
        import pyvista
        from vtkmodules.vtkCommonCore import vtkVersion

        vtk_version, pyvista_version = vtkVersion.GetVTKVersion(), pyvista.__version__
    except ImportError:  # pragma: no cover
        vtk_version = pyvista_version = None
    return {**threads, "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "machine": platform.machine(), "processor": platform.processor(),
            "warp": getattr(wp, "__version__", None), "vtk": vtk_version, "pyvista": pyvista_version,
            "warpvol": __version__,
            # 1-minute load average before and after: other processes on the cores skew the timings
            "loadavg_1min_before": load_before, "loadavg_1min_after": loadavg()}


def write_json(result, path):
    """Write a result as indented JSON (numpy values as plain numbers); returns the path.

    Parameters
    ----------
    result : dict
        What :func:`~warpvol.studies.targets.run_bench` or :func:`~warpvol.studies.sweep.run_sweep` returns.
    path : str or Path
        The file; its directory is created.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2, default=_validate.jsonable) + "\n")
    return path


#: Knob columns every CSV starts with; the knobs of other methods follow in the order they appear.
_BASE_KNOB_COLUMNS = ("step_voxels", "image_scale", "classification", "interpolation", "early_termination",
                      "opacity_correction", "kernel_radius")


def knob_columns(methods=None):
    """The knobs as CSV columns: the built-ins' first, then any other method's (empty where a method
    has no such knob).

    Parameters
    ----------
    methods : sequence of str, optional
        Registered methods whose knobs are added (default every registered method).
    """
    cols = list(_BASE_KNOB_COLUMNS)
    for spec in (_registry.specs() if methods is None else [_registry.get(m) for m in methods]):
        cols += [k for k in list(spec.sweep) + list(spec.sweep_quick) if k not in cols]
    return tuple(cols)


#: The CSV columns after the knobs (:func:`csv_columns`).
_RESULT_COLUMNS = (
    "step", "image", "rmse", "max_abs", "ssim", "seconds", "seconds_min", "seconds_max", "kernel_seconds",
    "first_seconds", "repeats", "peak_bytes", "peak_python_bytes", "peak_warp_bytes", "samples",
    "samples_per_second", "pareto", "error")


def csv_columns(methods=None):
    """The columns of ``sweep.csv``: scene, reference, method, label, the knobs, the results.

    Parameters
    ----------
    methods : sequence of str, optional
        As for :func:`knob_columns`.
    """
    return ("scene", "reference", "method", "label") + knob_columns(methods) + _RESULT_COLUMNS


def write_csv(rows, path):
    """Write sweep rows with the columns of :func:`csv_columns` for the rows' methods (missing values as
    empty cells); returns the path.

    Parameters
    ----------
    rows : list of dict
        The sweep's ``points``.
    path : str or Path
        The file; its directory is created.
    """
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
