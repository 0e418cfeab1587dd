"""Benchmark of ``render_distributed``: worker scaling and out-of-core rendering.

Run ``python -m warpvol.studies.distributed_bench`` (``--help`` for the options). Two experiments on a
``distributed.LocalCluster`` of worker processes with one thread each:

1. **Scaling.** A synthetic volume held in the cluster's memory (``client.persist``), rendered
   sort-last with 1 and with 2 workers; the report gives the best of ``--repeat`` warm renders and
   the time ratio ``t(1 worker) / t(2 workers)`` (2 = perfect on two cores), next to the ratio that
   ``wv.render`` itself gets from 1 to 2 threads in one process at the same time (what the cores
   give right now: on a shared or memory-bound machine it is well below 2).
2. **Out of core.** A zarr volume written to disk (default 2 GiB of float32) rendered by workers
   whose ``memory_limit`` (default 1 GiB each) is smaller than the data: Dask streams the bricks
   through the workers (spilling to disk if it must). The report gives the peak worker memory (RSS
   sampled every 50 ms on each worker, and from the heartbeats), bytes spilled, whether a worker
   was restarted, and the time. The zarr store is deleted afterwards unless ``--keep``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ..distributed import render_distributed
from ..rendering import render
from ..scene.camera import Camera
from ..scene.transfer import TransferFunction
from ..scene.volume import Volume


def _synthetic_block(block, block_info=None, shape=None, seed=0):
    """Smooth blobs plus a little noise on the global grid (so every brick is different)."""
    loc = block_info[None]["array-location"]
    z, y, x = np.meshgrid(*(np.arange(a, b, dtype=np.float32) / n for (a, b), n in zip(loc, shape)), indexing="ij")
    f = (np.sin(7.0 * x) * np.cos(5.0 * y) + np.sin(6.0 * z + 3.0 * x)) * 0.5
    f += np.exp(-((x - 0.5) ** 2 + (y - 0.5) ** 2 + (z - 0.5) ** 2) * 12.0)
    rng = np.random.default_rng(seed + hash(tuple(loc)) % 2**31)
    f += 0.02 * rng.standard_normal(f.shape, dtype=np.float32)
    return f.astype(np.float32)


def synthetic(shape, chunks):
    """A lazy dask array (nz, ny, nx) of the synthetic field.

    Parameters
    ----------
    shape : tuple of int
        ``(nz, ny, nx)``.
    chunks : int or tuple
        Dask chunks (the bricks of ``render_distributed``).

    Returns
    -------
    dask.array.Array
        float32; every block is computed on the global grid, so bricks differ.
    """
    import dask.array as da

    return da.zeros(shape, chunks=chunks, dtype=np.float32).map_blocks(_synthetic_block, shape=shape,
                                                                       dtype=np.float32)


def _scene(shape, size):
    tf = TransferFunction.from_colormap("viridis", opacity=[(-0.2, 0.0), (0.4, 0.05), (1.2, 0.6)],
                                        range=(-1.0, 1.5))
    proxy = Volume(np.zeros((2, 2, 2), np.float32), spacing=np.asarray(shape[::-1], float) - 1.0)
    cam = Camera.orbit(proxy, azimuth=30, elevation=20, width=size, height=size)
    return tf, cam


class _MemoryWatch:
    """Peak per-worker memory and spilled bytes from the scheduler's heartbeat metrics."""

    def __init__(self, client, interval=0.2):
        self.client, self.interval = client, interval
        self.peak, self.spilled, self.addresses = 0, 0, set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _poll(self):
        for addr, w in self.client.scheduler_info().get("workers", {}).items():
            self.addresses.add(addr)
            metrics = w.get("metrics", {})
            self.peak = max(self.peak, int(metrics.get("memory", 0)))
            spilled = metrics.get("spilled_bytes", {})
            self.spilled = max(self.spilled, int(spilled.get("disk", 0)) if isinstance(spilled, dict) else 0)

    def _run(self):
        while not self._stop.wait(self.interval):
            self._poll()

    def __enter__(self):
        self._poll()
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self._poll()


_SAMPLER = {}


def _start_rss_sampler(interval=0.05):
    """On a worker (``client.run``): track the process's peak RSS every ``interval`` seconds."""
    import psutil

    proc = psutil.Process()
    stop = threading.Event()
    _SAMPLER.update(peak=proc.memory_info().rss, stop=stop)

    def loop():
        while not stop.wait(interval):
            _SAMPLER["peak"] = max(_SAMPLER["peak"], proc.memory_info().rss)

    threading.Thread(target=loop, daemon=True).start()


def _stop_rss_sampler():
    """On a worker: stop the sampler, return its peak RSS in bytes."""
    _SAMPLER["stop"].set()
    return int(_SAMPLER["peak"])


def _cluster(workers, memory_limit):
    from distributed import Client, LocalCluster
    import logging

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, memory_limit=memory_limit,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return cluster, Client(cluster)


def scaling(shape=(256, 256, 256), chunks=64, size=512, repeat=2, workers=(1, 2)):
    """Best warm render time for each worker count on a persisted synthetic volume.

    Parameters
    ----------
    shape : tuple of int
        ``(nz, ny, nx)`` of the synthetic volume.
    chunks : int
        Brick edge in voxels.
    size : int
        Image width and height in pixels.
    repeat : int
        Timed renders per worker count (after one warm-up); the best counts.
    workers : sequence of int
        Worker counts to try, one ``LocalCluster`` each.

    Returns
    -------
    dict
        ``workers`` (count -> seconds, samples, bricks), ``ratio_1_over_2`` when both ran, and the
        one-process baseline ``single_machine_threads`` / ``thread_ratio_1_over_2``.
    """
    tf, cam = _scene(shape, size)
    times = {}
    for n in workers:
        cluster, client = _cluster(n, "auto")
        try:
            src = client.persist(synthetic(shape, chunks))
            client.wait_for_workers(n)
            from distributed import wait

            wait(src)
            render_distributed(src, tf, cam, client=client)  # warm: Warp kernels loaded on every worker
            best = math.inf
            for _ in range(repeat):
                t = time.perf_counter()
                img = render_distributed(src, tf, cam, client=client)
                best = min(best, time.perf_counter() - t)
            times[n] = {"seconds": best, "samples": img.info["samples"], "bricks": img.info["distributed"]["bricks"]}
        finally:
            client.close()
            cluster.close()
    out = {"shape": list(shape), "chunks": chunks, "image": size, "workers": times}
    if 1 in times and 2 in times:
        out["ratio_1_over_2"] = times[1]["seconds"] / times[2]["seconds"]
    # Baseline on this machine now: one process, wv.render on 1 and 2 threads
    vol = Volume(synthetic(shape, chunks).compute(scheduler="threads"))
    render(vol, tf, cam.replace(width=32, height=32), early_termination=None)
    single = {}
    for threads in (1, 2):
        best = math.inf
        for _ in range(repeat):
            t = time.perf_counter()
            render(vol, tf, cam, early_termination=None, threads=threads)
            best = min(best, time.perf_counter() - t)
        single[threads] = best
    out["single_machine_threads"] = single
    out["thread_ratio_1_over_2"] = single[1] / single[2]
    return out


def out_of_core(gib=2.0, chunk=164, memory_limit="1GiB", size=256, workers=2, workdir=None, keep=False,
                image_path=None):
    """Write ``gib`` GiB of float32 to a zarr store and render it with ``memory_limit`` workers.

    Parameters
    ----------
    gib : float
        Data size in GiB, about: the cube's edge is rounded up to a multiple of ``chunk``.
    chunk : int
        Brick edge in voxels.
    memory_limit : str or int
        Dask ``memory_limit`` of each worker.
    size : int
        Image width and height in pixels.
    workers : int
        Worker processes.
    workdir : str, optional
        Folder for the zarr store (default the system temp folder).
    keep : bool
        Keep the store (default False: it is deleted).
    image_path : str, optional
        Save the render there as PNG.

    Returns
    -------
    dict
        Shape, sizes, timings, ``ok``, ``peak_worker_memory_gib``, ``peak_fraction_of_limit``,
        ``spilled_gib``, ``worker_restarts``, ``bricks`` and ``samples``.
    """
    n = int(round((gib * 2**30 / 4) ** (1.0 / 3.0)))
    n = max(chunk, int(math.ceil(n / chunk)) * chunk)
    shape = (n, n, n)
    root = Path(tempfile.mkdtemp(prefix="warpvol_ooc_", dir=workdir))
    path = root / "volume.zarr"
    tf, cam = _scene(shape, size)
    result = {"shape": list(shape), "chunks": chunk, "data_gib": n**3 * 4 / 2**30, "memory_limit": memory_limit,
              "workers": workers, "path": str(path)}
    cluster, client = _cluster(workers, memory_limit)
    try:
        t = time.perf_counter()
        synthetic(shape, chunk).to_zarr(str(path), compute=True)
        result["write_seconds"] = time.perf_counter() - t
        result["disk_gib"] = sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**30
        limit = next(iter(client.scheduler_info()["workers"].values()))["memory_limit"]
        result["memory_limit_bytes"] = int(limit)
        client.run(_start_rss_sampler)
        with _MemoryWatch(client) as watch:
            before = set(client.scheduler_info()["workers"])
            t = time.perf_counter()
            img = render_distributed(str(path), tf, cam, client=client)
            result["render_seconds"] = time.perf_counter() - t
            after = set(client.scheduler_info()["workers"])
        sampled = client.run(_stop_rss_sampler) if before == after else {}
        peak = max([watch.peak, *sampled.values()])
        result.update(
            ok=bool(np.isfinite(img.rgba).all()) and before == after == watch.addresses,
            worker_restarts=len(watch.addresses - before),
            peak_worker_memory_gib=peak / 2**30,
            peak_fraction_of_limit=peak / limit,
            spilled_gib=watch.spilled / 2**30,
            bricks=img.info["distributed"]["bricks"],
            samples=img.info["samples"],
            covered_pixels=float((img.alpha > 0).mean()),
        )
        if image_path:
            img.save(image_path)
            result["image_path"] = str(image_path)
    finally:
        client.close()
        cluster.close()
        if not keep:
            shutil.rmtree(root, ignore_errors=True)
            result["deleted"] = not root.exists()
    return result


def main(argv=None):
    """``python -m warpvol.studies.distributed_bench`` (``--help`` for the options).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    p = argparse.ArgumentParser(prog="python -m warpvol.studies.distributed_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--size", type=int, default=512, help="image width and height (default 512)")
    p.add_argument("--repeat", type=int, default=2, help="timed renders per worker count (default 2)")
    p.add_argument("--scaling-size", type=int, default=256, help="edge of the scaling volume (default 256)")
    p.add_argument("--scaling-chunk", type=int, default=64, help="brick edge of the scaling volume (default 64)")
    p.add_argument("--gib", type=float, default=2.0, help="out-of-core data size in GiB (default 2)")
    p.add_argument("--chunk", type=int, default=164, help="out-of-core brick edge (default 164)")
    p.add_argument("--memory-limit", default="1GiB", help="memory_limit of each worker (default 1GiB)")
    p.add_argument("--workdir", default=None, help="folder for the zarr store (default the system temp folder)")
    p.add_argument("--keep", action="store_true", help="keep the zarr store")
    p.add_argument("--image", default=None, help="save the out-of-core render to this PNG")
    p.add_argument("--skip-scaling", action="store_true")
    p.add_argument("--skip-out-of-core", action="store_true")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    args = p.parse_args(argv)
    results = {}
    if not args.skip_scaling:
        s = args.scaling_size
        results["scaling"] = r = scaling((s, s, s), args.scaling_chunk, args.size, args.repeat)
        if not args.json:
            for n, v in r["workers"].items():
                print(f"scaling  {n} worker(s): {v['seconds']:.3f} s  ({v['bricks']} bricks, "
                      f"{v['samples'] / v['seconds'] / 1e6:.1f} M samples/s)")
            if "ratio_1_over_2" in r:
                print(f"scaling  t(1 worker) / t(2 workers) = {r['ratio_1_over_2']:.2f}")
            st = r["single_machine_threads"]
            print(f"baseline wv.render in one process: {st[1]:.3f} s on 1 thread, {st[2]:.3f} s on 2 threads "
                  f"(ratio {r['thread_ratio_1_over_2']:.2f}: what the cores give right now)")
    if not args.skip_out_of_core:
        results["out_of_core"] = r = out_of_core(args.gib, args.chunk, args.memory_limit, args.size,
                                                 workdir=args.workdir, keep=args.keep, image_path=args.image)
        if not args.json:
            print(f"out-of-core {r['data_gib']:.2f} GiB float32 {tuple(r['shape'])} ({r['disk_gib']:.2f} GiB on "
                  f"disk, {r['bricks']} bricks) with {r['workers']} workers of {r['memory_limit']}: "
                  f"{'OK' if r['ok'] else 'FAILED'} in {r['render_seconds']:.1f} s (write {r['write_seconds']:.1f} s); "
                  f"peak worker memory {r['peak_worker_memory_gib']:.2f} GiB "
                  f"({100 * r['peak_fraction_of_limit']:.0f}% of the limit), spilled {r['spilled_gib']:.2f} GiB, "
                  f"{r['worker_restarts']} worker restart(s)")
    if args.json:
        print(json.dumps(results, indent=2, default=str))
    return 0


if __name__ == "__main__":
    # Run the importable module's main, so that workers unpickle its functions by reference
    from warpvol.studies import distributed_bench

    raise SystemExit(distributed_bench.main())
