"""The explorer's latency and drag frame rate, measured without a browser (``python -m warpvol.explorer.timing``).

Two measurements of the page's own path (:class:`~warpvol.explorer.controller.Controller` and the
page's image encoding, :func:`warpvol.explorer.app.data_url`), with the background reference
worker running as on the page:

- **latency**: from :meth:`Controller.submit` to the frame's image encoded as the ``data:`` URL
  the page sends, minus the frame's own ``img.info["seconds"]``: the overhead beyond the render on
  the server (thread hand-offs, RGBA to uint8, PNG, base64). The browser adds the websocket and
  the DOM update; ``tests/test_explore_browser.py`` prints the whole figure from the page.
- **drag frame rate**: draft requests (the drag-time size) submitted at ``rate`` per second, as a
  pointer drag sends them, for ``seconds``; the frames shown per second (each one encoded) and the
  median render seconds. The reference pauses during the drag (no draft frame starts a job).

These are reports, not tests: the figures depend on the machine and its load.
"""

from __future__ import annotations

import threading
import time

import numpy as np

__all__ = ["latency", "drag_fps", "main"]


def latency(vol, tf, *, method="raycast", size=256, repeats=8, view_up=None):
    """Submit-to-encoded-image time minus the render's seconds, per frame.

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    method : str, optional
        The method (default ``"raycast"``).
    size : int, optional
        Image width and height (default 256).
    repeats : int, optional
        Frames measured (default 8), each at another azimuth, one at a time.
    view_up : sequence of 3 float, optional
        The camera's up vector.

    Returns
    -------
    dict
        ``render_ms``, ``overhead_ms``, ``encode_ms`` (uint8 + PNG + base64): lists, one per frame.
    """
    from .app import data_url
    from .controller import Controller, Request

    done = threading.Event()
    out = {"render_ms": [], "overhead_ms": [], "encode_ms": []}
    t0 = [0.0]

    def on_frame(frame):
        t = time.perf_counter()
        data_url(frame.rgb())
        t1 = time.perf_counter()
        out["render_ms"].append(frame.seconds * 1e3)
        out["overhead_ms"].append((t1 - t0[0] - frame.seconds) * 1e3)
        out["encode_ms"].append((t1 - t) * 1e3)
        done.set()

    ctrl = Controller(vol, view_up=view_up, on_frame=on_frame)
    try:
        for i in range(int(repeats) + 1):
            done.clear()
            t0[0] = time.perf_counter()
            ctrl.submit(Request(method, tf, azimuth=30.0 + 7.0 * i, size=size))
            if not done.wait(600):
                raise RuntimeError("no frame within 600 s")
            time.sleep(0.05)  # the page's pace: a person changes a control, the reference starts
    finally:
        ctrl.close()
    return {k: v[1:] for k, v in out.items()}  # the first frame compiles and builds caches


def drag_fps(vol, tf, *, method="shearwarp", size=128, seconds=4.0, rate=60.0, view_up=None):
    """Frames shown per second while draft requests arrive at ``rate`` per second.

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    method : str, optional
        The method (default ``"shearwarp"``).
    size : int, optional
        The drag-time image size (default 128, the page's at its default 256).
    seconds : float, optional
        The drag's length (default 4).
    rate : float, optional
        Pointer events per second (default 60).
    view_up : sequence of 3 float, optional
        The camera's up vector.

    Returns
    -------
    dict
        ``fps`` (frames shown / seconds), ``frames``, ``requests``, ``render_ms`` (median),
        ``render_ms_all`` (every shown frame's render) and ``errors`` (the ``Frame.error`` of each
        frame that stopped with an error instead of an image).
    """
    from .app import data_url
    from .controller import Controller, Request

    shown, errors = [], []

    def show(f):
        if f.image is None:  # the render stopped with an error: counted, not shown
            errors.append(f.error)
        else:
            data_url(f.rgb())
            shown.append(f.seconds)

    ctrl = Controller(vol, view_up=view_up, on_frame=show)
    first = threading.Event()
    try:
        ctrl.on_frame = lambda f: first.set()
        ctrl.submit(Request(method, tf, size=size, draft=True))  # compile and build the set-up first
        first.wait(600)
        time.sleep(0.2)
        ctrl.on_frame = show
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            ctrl.submit(Request(method, tf, azimuth=30.0 + 0.5 * n, elevation=20.0, size=size, draft=True))
            n += 1
            time.sleep(max(0.0, t0 + n / rate - time.perf_counter()))
        elapsed = time.perf_counter() - t0
        frames = len(shown)
    finally:
        ctrl.close()
    ms = [s * 1e3 for s in shown[:frames]]
    return {"fps": frames / elapsed, "frames": frames, "requests": n,
            "render_ms": float(np.median(ms)) if ms else float("nan"), "render_ms_all": ms, "errors": errors}


def main(argv=None):
    """Print both measurements for the bundled CT head and the 128^3 benchmark volume.

    Parameters
    ----------
    argv : list of str, optional
        ``[--quick]``: fewer frames (default the command line).
    """
    import os
    import sys

    from .. import assets
    from ..scene.transfer import TransferFunction
    from ..studies.targets import bench_transfer_function, bench_volume

    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    ct = assets.load_asset("ct_head_headsq.nrrd")
    ct_tf = TransferFunction.preset("ct_skin", range=ct.scalar_range)
    for method in ("raycast", "slicing2d", "shearwarp"):
        for size in (48, 256):
            r = latency(ct, ct_tf, method=method, size=size, repeats=3 if quick else 8, view_up=(0, 0, -1))
            print(f"latency CT head {method:9s} {size:3d}px: render median {np.median(r['render_ms']):6.1f} ms, "
                  f"overhead median {np.median(r['overhead_ms']):5.1f} ms (max {max(r['overhead_ms']):5.1f}), "
                  f"encode median {np.median(r['encode_ms']):4.1f} ms")
    big, big_tf = bench_volume(128), bench_transfer_function()
    for size in (128, 64):
        r = drag_fps(big, big_tf, method="shearwarp", size=size, seconds=2.0 if quick else 5.0)
        print(f"drag shearwarp 128^3 at {size}px: {r['fps']:.1f} fps ({r['frames']} frames of {r['requests']} "
              f"requests), render median {r['render_ms']:.1f} ms")


if __name__ == "__main__":
    main()
