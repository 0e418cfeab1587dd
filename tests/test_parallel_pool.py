"""The kept worker pool of ``warpvol._parallel`` (session 16): reused between calls, never more
threads than asked, nested and concurrent calls served by pools of their own, and usable again after
a tile fails. Every check is exact (thread identities, counts, offsets): no timing."""

import threading

import numpy as np
import pytest

import warpvol as wv
from warpvol import _parallel


def _workers_of(workers, tiles=16):
    """The worker ``Thread`` objects (kept alive, so a new thread is never mistaken for an old one whose
    identity the system reused) that ran ``tiles`` tiles on ``workers`` threads (the first ``workers``
    tiles wait for each other, so every worker runs one)."""
    seen = set()
    lock = threading.Lock()
    barrier = threading.Barrier(workers, timeout=30)

    def tile(offset):
        with lock:
            seen.add(threading.current_thread())
        if offset < workers:
            barrier.wait()  # the first `workers` tiles run side by side: every worker starts

    _parallel._run_on_pool(tile, list(range(tiles)), workers)
    return seen


def test_pool_threads_are_kept_between_calls():
    first = _workers_of(2)
    second = _workers_of(2)
    assert len(first) == 2 and first == second  # the same two threads, not new ones
    assert threading.current_thread() not in first


@pytest.mark.parametrize("workers", [2, 3])
def test_a_call_never_runs_on_more_threads_than_asked(workers):
    _workers_of(3)  # a larger kept pool first
    assert len(_workers_of(workers)) == workers
    assert len(_workers_of(2)) == 2


def test_nested_call_inside_a_tile_finishes():
    # A tile that launches tiles itself: the kept pool is held by the outer call, so the inner one
    # takes a pool of its own instead of waiting for workers that wait for it.
    done = []
    lock = threading.Lock()

    def inner(offset):
        with lock:
            done.append(("inner", offset))

    def outer(offset):
        _parallel._run_on_pool(inner, list(range(4)), 2)
        with lock:
            done.append(("outer", offset))

    result = []
    caller = threading.Thread(target=lambda: result.append(_parallel._run_on_pool(outer, list(range(3)), 2)))
    caller.start()
    caller.join(timeout=60)
    assert not caller.is_alive(), "nested _run_on_pool hung"
    assert sorted(done) == sorted([("inner", k) for k in range(4)] * 3 + [("outer", k) for k in range(3)])


def test_concurrent_callers_each_run_every_tile():
    ran = {0: [], 1: []}
    lock = threading.Lock()
    start = threading.Barrier(2, timeout=30)

    def caller(c):
        start.wait()

        def tile(offset):
            with lock:
                ran[c].append(offset)

        _parallel._run_on_pool(tile, list(range(32)), 2)

    threads = [threading.Thread(target=caller, args=(c,)) for c in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not any(t.is_alive() for t in threads)
    assert sorted(ran[0]) == list(range(32)) and sorted(ran[1]) == list(range(32))


def test_pool_is_usable_after_a_failed_tile():
    started = []

    def tile(offset):
        started.append(offset)
        if offset == 1:
            raise RuntimeError("tile 1 failed")

    with pytest.raises(RuntimeError, match="tile 1 failed"):
        _parallel._run_on_pool(tile, list(range(64)), 2)
    assert _parallel._shared_lock.acquire(blocking=False)  # released by the failed call
    _parallel._shared_lock.release()
    again = []
    _parallel._run_on_pool(lambda off: again.append(off), list(range(64)), 2)
    assert sorted(again) == list(range(64))


def test_renders_on_the_kept_pool_equal_one_thread():
    # Tolerance 0: every pixel is one thread's arithmetic whatever pool runs its tile.
    vol = wv.Volume(np.random.default_rng(5).random((24, 20, 16)))
    tf = wv.TransferFunction.from_colormap("viridis", opacity=((0.0, 0.0), (1.0, 0.7)), range=(0.0, 1.0))
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=72, height=64)
    one = wv.render(vol, tf, cam, threads=1)
    for threads in (2, 3, 2):
        img = wv.render(vol, tf, cam, threads=threads)
        assert np.array_equal(img.rgba, one.rgba), threads
        assert img.info["samples"] == one.info["samples"], threads


import warp as wp  # noqa: E402


@wp.kernel
def _tile_probe_kernel(offset: int, scale: float, out: wp.array(dtype=float), seen: wp.array(dtype=int)):
    i = wp.tid() + offset
    out[i] = float(i) * scale
    seen[i] = seen[i] + 1


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("replay", [True, False])
def test_replayed_tiles_take_each_tiles_inputs(threads, replay, monkeypatch):
    # Every tile's offset and its own scale (a new float per tile, so packed again on a replay)
    # reach the kernel: each index written once, with its tile's scale (tolerance 0).
    monkeypatch.setattr(_parallel, "REPLAY_LAUNCHES", replay)
    n, tile = 1000, 64  # 16 tiles, the last one short (set_dim)
    out = wp.zeros(n, dtype=float, device="cpu")
    seen = wp.zeros(n, dtype=int, device="cpu")
    tiles = _parallel.launch_tiles(wp, _tile_probe_kernel, n, lambda off: [off, float(1 + off // tile), out, seen],
                                   device="cpu", threads=threads, tile=tile)
    assert tiles == 16
    index = np.arange(n)
    assert np.array_equal(seen.numpy(), np.ones(n, dtype=np.int32))
    assert np.array_equal(out.numpy(), (index * (1 + index // tile)).astype(np.float32))


@pytest.mark.parametrize("threads", [2, 3])
@pytest.mark.parametrize("n, tile, tail", [(1000, 64, 4), (1000, 100, 3), (130, 64, 4), (64, 64, 4), (7, 2, 5)])
def test_tail_pieces_cover_every_index_once(threads, n, tile, tail):
    # The last round of tiles in pieces: every index written once with its own tile's inputs
    # (tolerance 0), and the launch count is the whole tiles plus the pieces.
    out = wp.zeros(n, dtype=float, device="cpu")
    seen = wp.zeros(n, dtype=int, device="cpu")
    launches = _parallel.launch_tiles(wp, _tile_probe_kernel, n, lambda off: [off, 2.0, out, seen],
                                      device="cpu", threads=threads, tile=tile, tail=tail)
    assert np.array_equal(seen.numpy(), np.ones(n, dtype=np.int32))
    assert np.array_equal(out.numpy(), (np.arange(n) * 2.0).astype(np.float32))
    whole = -(-n // tile)
    last = list(range(0, n, tile))[-min(threads, whole):] if whole > 1 else []
    pieces = sum(-(-min(tile, n - off) // -(-min(tile, n - off) // tail)) for off in last)
    assert launches == whole - len(last) + pieces


def _pool_in_child(queue):
    ran = []
    _parallel._run_on_pool(lambda off: ran.append(off), list(range(16)), 2)
    queue.put(sorted(ran))


@pytest.mark.skipif(not hasattr(__import__("os"), "register_at_fork"), reason="no os.register_at_fork")
def test_forked_child_gets_a_pool_of_its_own():
    # The parent's kept threads do not exist in a forked child: its calls must not wait for them.
    import multiprocessing

    _workers_of(2)  # the parent keeps a pool
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_pool_in_child, args=(queue,))
    child.start()
    child.join(timeout=60)
    if child.is_alive():
        child.kill()
        pytest.fail("a forked child's _run_on_pool hung on the parent's pool")
    assert child.exitcode == 0 and queue.get(timeout=5) == list(range(16))


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_run_together_returns_each_result_in_order(threads):
    """``run_together``: every task runs once and its result comes back in its place; on two threads or
    more the tasks run side by side (both wait at a barrier), a failure is raised to the caller."""
    calls = []
    barrier = threading.Barrier(2, timeout=30) if threads > 1 else None

    def task(value):
        def run():
            calls.append(value)
            if barrier is not None:
                barrier.wait()  # only returns if the other task runs at the same time
            return value * 10
        return run

    assert _parallel.run_together([task(1), task(2)], threads) == [10, 20]
    assert sorted(calls) == [1, 2]
    assert _parallel.run_together([lambda: 30], threads) == [30]  # one task: on this thread

    def fails():
        raise RuntimeError("task failed")

    with pytest.raises(RuntimeError, match="task failed"):
        _parallel.run_together([lambda: 0, fails], threads)
    if threads > 1:  # on the kept pool of `threads` workers, as the frame's launches: not started again
        before = _workers_of(threads)
        _parallel.run_together([lambda: 1, lambda: 2], threads)
        assert _workers_of(threads) == before
