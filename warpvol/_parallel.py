"""Run a Warp CPU kernel on every core by launching disjoint pixel tiles from a thread pool.

A Warp CPU launch runs on one thread and releases the GIL, so tiles launched from a pool run
concurrently. Every pixel is computed by exactly one thread with the same arithmetic whatever the
tiling, so the image is bit-identical for any thread count.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor


def default_threads():
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def launch_tiles(wp, kernel, shape, make_inputs, *, device, threads, tile=4096):
    """Launch ``kernel`` over a launch grid ``shape``, tiling its first axis in pieces of ``tile``.

    Parameters
    ----------
    shape : int or tuple of int
        Launch dimensions; only the first axis is split.
    make_inputs : callable
        ``make_inputs(offset) -> list`` of kernel inputs for the tile starting at index ``offset``
        of the first axis (the kernel adds it to ``wp.tid()``).
    threads : int
        Worker threads for CPU devices; CUDA devices take one launch.

    Returns
    -------
    int
        Number of tiles launched.
    """
    from ._device import load_module

    load_module(kernel.module, device)  # compile once, before tiles race to do it
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    count, rest = shape[0], shape[1:]
    if count <= 0 or 0 in rest:
        return 0
    if device != "cpu":
        wp.launch(kernel, dim=shape, inputs=make_inputs(0), device=device)
        return 1
    offsets = list(range(0, count, tile))

    def run(offset):
        dim = (min(tile, count - offset),) + rest
        wp.launch(kernel, dim=dim if rest else dim[0], inputs=make_inputs(offset), device=device)

    if threads <= 1 or len(offsets) == 1:
        for off in offsets:
            run(off)  # Ctrl-C is seen between tiles
        return len(offsets)
    pool = ThreadPoolExecutor(max_workers=min(threads, len(offsets)))
    futures = []
    try:
        futures = [pool.submit(run, off) for off in offsets]
        for future in futures:
            future.result()
    except BaseException:
        # Ctrl-C (or a failed tile): drop the tiles not started, let running ones finish, re-raise.
        # Outputs are fresh arrays and caches are filled only after their launches return, so an
        # interrupted render leaves no half-built state behind.
        for future in futures:
            future.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return len(offsets)
