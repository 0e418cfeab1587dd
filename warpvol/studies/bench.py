"""``warpvol bench``: speed against accuracy of every method, or the perf targets against VTK.

The benchmark's parts live in their modules; this one is the command and keeps every name the
former single module had, so ``wv.bench.run_sweep`` and ``from warpvol.studies.bench import ...``
work as before:

- :mod:`~warpvol.studies.sweep`: ``warpvol bench`` (:func:`run_sweep`), every registered method over
  its quality knobs on analytic and real scenes, scored against exact or converged references, with
  VTK's mappers as points and each method's Pareto front (:func:`pareto_front`);
- :mod:`~warpvol.studies.targets`: ``warpvol bench --targets`` (:func:`run_bench`), the ray caster on
  1 and all threads against VTK's fixed-point mapper on one fixed scene (:func:`bench_volume`), then
  :mod:`~warpvol.studies.target_rows` (:func:`~warpvol.studies.target_rows.run_targets`), every row of the
  issue-16 targets table with its target and pass / fail (``--no-rows`` leaves them out);
- :mod:`~warpvol.studies.charts`: ``sweep.png`` (:func:`plot_sweep`);
- :mod:`~warpvol.studies.records`: the environment of a run, ``sweep.csv`` (:func:`write_csv`) and the
  JSON files.

``python -m warpvol.studies.bench`` is the same command as ``warpvol bench``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from .charts import plot_sweep
from .records import csv_columns, knob_columns, write_csv, write_json
from .sweep import (MEMORY_NOTE, SWEEP_SCENES, VTK_PARAMETER_MAPPING, format_sweep, pareto_front, peak_memory,
                    run_sweep, sweep_knobs, sweep_points, sweep_scenes)
from .targets import (DEFAULT_IMAGE, DEFAULT_SIZE, QUICK_IMAGE, QUICK_SIZE, bench_transfer_function, bench_volume,
                      format_table, run_bench)

# (format_table, format_sweep, MEMORY_NOTE and DEFAULT_SIZE / DEFAULT_IMAGE are importable from here too,
# as from the former single module; __all__ is its list)
__all__ = ["run_bench", "bench_volume", "bench_transfer_function", "main", "add_arguments", "run_from_args",
           "QUICK_SIZE", "QUICK_IMAGE", "run_sweep", "sweep_points", "sweep_scenes", "pareto_front",
           "write_csv", "plot_sweep", "peak_memory", "sweep_knobs", "knob_columns", "csv_columns", "SWEEP_SCENES",
           "VTK_PARAMETER_MAPPING"]


def add_arguments(parser):
    """Add the bench options to an ``argparse`` parser (used by ``warpvol bench``).

    Without ``--targets`` the command runs the speed-against-accuracy sweep (:func:`run_sweep`);
    with it, the perf-target table (:func:`run_bench`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        Gets the options; returned.
    """
    # No argparse defaults where the default depends on the mode, --quick or the machine (SUPPRESS
    # keeps "(default: None)" out of help texts formatted with ArgumentDefaultsHelpFormatter)
    parser.add_argument("--targets", action="store_true",
                        help="the perf-target table instead of the sweep: raycast on 1 and all threads, cold and "
                             "warm start, time ratio to VTK's fixed_point mapper, then every target row (target, "
                             "pass / fail, median, min and spread of interleaved repeats) and the Pareto headline")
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
                        help="sweep: also time every method on the sweep's scenes at 48^2, 96^2 and 192^2 and "
                             "write the fitted cost table of method='auto' to PATH (the shipped one is "
                             "warpvol/analysis/auto_calibration.json; run it on a quiet machine)")
    parser.add_argument("--quick", action="store_true",
                        help=f"small and fast: targets {QUICK_SIZE}^3 voxels, {QUICK_IMAGE}^2 pixels; sweep the "
                             "--quick knob values on 3 scenes at 48^2 (under 2 minutes on 2 cores)")
    parser.add_argument("--first-size", type=int, default=argparse.SUPPRESS,
                        help="targets: voxels per axis of the first-frame rows' new volume (default 512; 128 with "
                             "--quick)")
    parser.add_argument("--cli-repeats", type=int, default=argparse.SUPPRESS,
                        help="targets: cold and warm `warpvol render` subprocess runs each (default 5; 1 with "
                             "--quick; 0 skips the two rows)")
    parser.add_argument("--no-rows", action="store_true",
                        help="targets: only the thread / VTK table, not the issue-16 target rows")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-o", "--out", default=argparse.SUPPRESS,
                        help="targets: write the result as JSON to this file; sweep: output directory for "
                             "sweep.csv, sweep.json, sweep.png (default warpvol-bench)")
    return parser


DEFAULT_FIRST_SIZE, QUICK_FIRST_SIZE = 512, 128  # the target rows' first-frame volume


def targets_json_path(out):
    """Where ``--targets -o OUT`` writes its JSON: ``OUT`` itself, or ``OUT/targets.json`` when ``OUT`` is an
    existing directory (as the sweep's ``-o`` is), so a directory given by habit does not lose the run.

    Parameters
    ----------
    out : str or Path or None
        The ``-o`` value (None: write nothing).
    """
    if out is None:
        return None
    out = Path(out)
    return out / "targets.json" if out.is_dir() else out


def _split(text):
    return tuple(p.strip() for p in text.split(",") if p.strip())


def run_from_args(args):
    """Run the benchmark from parsed :func:`add_arguments` options; returns the exit status 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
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
    out = targets_json_path(getattr(args, "out", None))  # before the run, so a bad path fails at once
    if size is None:
        size = QUICK_SIZE if quick else DEFAULT_SIZE
    if image is None:
        image = QUICK_IMAGE if quick else DEFAULT_IMAGE
    res = run_bench(size=size, image=image, step_voxels=args.step_voxels, repeats=args.repeats,
                    threads=getattr(args, "threads", None), peers=peers, progress=progress)
    if not getattr(args, "no_rows", False):
        from .target_rows import format_targets, run_targets

        first = getattr(args, "first_size", QUICK_FIRST_SIZE if quick else DEFAULT_FIRST_SIZE)
        cli_repeats = getattr(args, "cli_repeats", 1 if quick else 5)
        res["targets"] = run_targets(size=size, image=image, first_size=first, repeats=args.repeats,
                                     cli_repeats=cli_repeats, threads=getattr(args, "threads", None),
                                     step_voxels=args.step_voxels, progress=progress)
        print(format_targets(res["targets"]))
    if out is not None:
        print(f"wrote {write_json(res, out)}")
    return 0


def main(argv=None):
    """``python -m warpvol.studies.bench [--quick] [-o DIR]`` (sweep) or ``... --targets [-o out.json]`` (perf targets).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).
    """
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
