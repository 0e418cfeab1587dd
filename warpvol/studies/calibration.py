"""The timing pass behind ``warpvol bench --calibrate``: points that pin down the cost of a sample.

``method="auto"`` (:mod:`warpvol.analysis.auto`) predicts a render's time as
``overhead + seconds_per_sample * samples`` per method. A sweep's own points cannot fit that: at the
``--quick`` size (48² images, 3 to 90 thousand samples, 5 to 40 ms) the per-frame overhead and the
machine's noise are larger than the sample term, so the least-squares slope came out anywhere from 0.1 to
10 times the real one (session 8: 11.6 -> 83.6 ns per sample for ray casting, with no slower kernels).
:func:`calibration_points` therefore times every cost key of the table on the sweep's scenes at image
sizes a factor 16 apart in pixels (``IMAGE_SIZES``), so the sample count, not the overhead, decides
the slope (methods that sample per voxel, shear-warp and splatting, take theirs from the scenes' sizes,
32³ and 64³); each point is the fastest of ``repeats`` warm renders (the machine's cost without other
load) after one warm-up. :func:`warpvol.analysis.auto.fit_calibration` fits the points with
non-negative least squares.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .. import _validate
from ..rendering import render
from ..scene.camera import Camera

__all__ = ["IMAGE_SIZES", "COST_SETTINGS", "calibration_points"]

#: Image widths and heights of the timing points (16x apart in pixels).
IMAGE_SIZES = (48, 96, 192)
#: ``(method, options)`` of every cost key of ``auto_calibration.json`` (ray casting per classification).
COST_SETTINGS = (
    ("raycast", {"classification": "post"}),
    ("raycast", {"classification": "preintegrated"}),
    ("slicing2d", {}),
    ("slicing3d", {}),
    ("shearwarp", {}),
    ("splatting", {}),
)


def calibration_points(scenes, *, methods=None, repeats=3, threads=None, image_sizes=IMAGE_SIZES, progress=True):
    """Time every cost key on every scene at every image size: rows for ``fit_calibration``.

    Parameters
    ----------
    scenes : dict
        name -> dict with ``volume`` and ``tf`` (:func:`warpvol.studies.sweep.sweep_scenes`).
    methods : collection of str, optional
        Keep only these methods (default all of :data:`COST_SETTINGS`).
    repeats : int
        Timed warm renders per point (>= 1); the point's ``seconds`` is their minimum.
    threads : int, optional
        CPU threads of every render (default all cores).
    image_sizes : sequence of int
        Image widths and heights.
    progress : bool
        Show a tqdm progress bar on stderr.

    Returns
    -------
    list of dict
        One row per point: ``scene``, ``method``, ``classification``, ``image``, ``samples``
        (``img.info["samples"]``), ``seconds`` (minimum), ``seconds_median``.
    """
    from tqdm.auto import tqdm

    repeats = _validate.integer("repeats", repeats, low=1)
    sizes = [_validate.integer("image_sizes[i]", s, low=8, high=4096) for s in image_sizes]
    settings = [(m, o) for m, o in COST_SETTINGS if methods is None or m in methods]
    extra = {} if threads is None else {"threads": _validate.integer("threads", threads, low=1)}
    rows = []
    bar = tqdm(total=len(scenes) * len(settings) * len(sizes), desc="warpvol calibration", unit="point",
               disable=not progress, leave=False, file=sys.stderr)
    try:
        for sname, entry in scenes.items():
            vol, tf = entry["volume"], entry["tf"]
            for method, options in settings:
                for size in sizes:
                    cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=size, height=size)
                    img = render(vol, tf, cam, method=method, **options, **extra)  # warm-up
                    seconds = []
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        img = render(vol, tf, cam, method=method, **options, **extra)
                        seconds.append(time.perf_counter() - t0)
                    rows.append({"scene": sname, "method": method, "classification": options.get("classification"),
                                 "image": size, "samples": int(img.info.get("samples", 0) or 0),
                                 "seconds": float(min(seconds)), "seconds_median": float(np.median(seconds))})
                    bar.update(1)
    finally:
        bar.close()
    return rows
