"""Run a Warp CPU kernel on every core by launching disjoint pixel tiles from a thread pool.

A Warp CPU launch runs on one thread and releases the GIL, so tiles launched from a pool run
concurrently. Every pixel is computed by exactly one thread with the same arithmetic whatever the
tiling, so the image is bit-identical for any thread count.

A caller may make its renders abandon their remaining tiles (:func:`abort_when`): the explorer's
background reference gives way at once when the page asks for a frame.

Per frame the pool's threads are kept, not started and joined again (:func:`_take_pool`), a thread's
later tiles replay its first tile's recorded launch (:data:`REPLAY_LAUNCHES`), and a caller may launch
the last round of tiles in pieces (``launch_tiles(..., tail=)``): session 16, ``docs/conventions.md``
("Session 16 (ray16)").
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import threading
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

#: seconds between looks at a deferred Ctrl-C while the main thread waits for tiles
_SIGNAL_POLL = 0.05


_local = threading.local()

# The pool a frame's tiles run on, kept between calls: starting and joining two worker threads per
# launch cost about 0.5 ms of wall and 0.7 ms of CPU a call (16 tiles of 1 ms on 2 threads, medians
# of 200 calls). One caller at a time uses it (the lock); a nested or concurrent call takes a pool of its
# own, as every call did before. A forked child starts without it (its threads are not copied).
_shared = {"pool": None, "workers": 0}
_shared_lock = threading.Lock()


def _forget_shared_pool():
    """In a forked child: the parent's worker threads do not exist here."""
    global _shared_lock
    _shared.update(pool=None, workers=0)
    _shared_lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_shared_pool)


def _take_pool(workers):
    """``(pool, shared)``: the kept pool of exactly ``workers`` threads where no other call holds it
    (then the caller holds ``_shared_lock`` until :func:`_give_pool`), else a new one of its own."""
    if not _shared_lock.acquire(blocking=False):
        return ThreadPoolExecutor(max_workers=workers), False
    try:
        if _shared["pool"] is None or _shared["workers"] != workers:
            if _shared["pool"] is not None:
                _shared["pool"].shutdown(wait=True)  # idle: its threads end
            _shared.update(pool=None, workers=0)
            _shared.update(pool=ThreadPoolExecutor(max_workers=workers, thread_name_prefix="warpvol-tiles"),
                           workers=workers)
    except BaseException:
        _shared_lock.release()
        raise
    return _shared["pool"], True


def _give_pool(pool, shared, futures):
    """End a call's use of ``pool``: its tiles not started are cancelled, the running ones finish."""
    if not shared:
        pool.shutdown(wait=True, cancel_futures=True)
        return
    try:
        for future in futures:
            future.cancel()
        wait(futures)  # what the call's own pool's shutdown(wait=True) waited for
    finally:
        _shared_lock.release()


class Superseded(Exception):
    """A launch abandoned between tiles because its :func:`abort_when` check said so."""


@contextlib.contextmanager
def abort_when(check):
    """Within the block, every :func:`launch_tiles` of this thread calls ``check()`` before each tile
    and, once it returns True, launches no more tiles and raises :class:`Superseded`.

    Tiles already running finish. Like Ctrl-C, an abandoned render leaves no half-built state: its
    outputs are fresh arrays and caches are filled only after their launches return.

    Parameters
    ----------
    check : callable
        ``check() -> bool``, called from the pool's threads too (keep it cheap and thread-safe).
    """
    previous = getattr(_local, "check", None)
    _local.check = check
    try:
        yield
    finally:
        _local.check = previous


def default_threads():
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


#: Where a thread runs several tiles of one :func:`launch_tiles`, its later tiles replay its first
#: tile's recorded launch (``wp.launch(..., record_cmd=True)``, then ``Launch.launch``) with only the
#: inputs that are not the same objects (the offset) packed again: the composite kernel's 21 inputs
#: took 59-77 us of Python a tile, a replay 16 us (200 launches of one thread each, idle machine).
#: The same kernel and arguments, so the same pixels.
REPLAY_LAUNCHES = True


def launch_tiles(wp, kernel, shape, make_inputs, *, device, threads, tile=4096, tail=1):
    """Launch ``kernel`` over a launch grid ``shape``, tiling its first axis in pieces of ``tile``.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    kernel : warp.Kernel
        The kernel; compiled once before the tiles launch.
    shape : int or tuple of int
        Launch dimensions; only the first axis is split.
    make_inputs : callable
        ``make_inputs(offset) -> list`` of kernel inputs for the tile starting at index ``offset``
        of the first axis (the kernel adds it to ``wp.tid()``). An input that is the same object as
        in the thread's tile before is not packed again (:data:`REPLAY_LAUNCHES`), so none may be
        changed in place between tiles (a new list, with new values where they differ).
    device : str
        The Warp device; anything but ``"cpu"`` takes one launch of the whole grid.
    threads : int
        Worker threads for CPU devices; CUDA devices take one launch.
    tile : int, optional
        Length of a tile along the first axis (default 4096).
    tail : int, optional
        With several threads, the last ``threads`` tiles (the last ones the pool hands out) are
        launched in ``tail`` pieces each, so the threads end closer together (default 1: whole).

    Returns
    -------
    int
        Number of launches (tiles and tail pieces).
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
    workers = min(int(threads), len(offsets))
    lengths = {off: min(tile, count - off) for off in offsets}
    if workers > 1 and int(tail) > 1:
        for off in offsets[-workers:]:  # the last round of tiles, in pieces
            piece = -(-lengths.pop(off) // int(tail))
            end = min(off + tile, count)
            lengths.update((p, min(piece, end - p)) for p in range(off, end, piece))
        offsets = sorted(lengths)
    check = getattr(_local, "check", None)
    recorded = threading.local()  # per thread of this call: its recorded launch (REPLAY_LAUNCHES)
    # Record only where some thread runs two tiles or more (recording costs about 10 us more)
    replay = REPLAY_LAUNCHES and len(offsets) > max(1, int(threads))

    def run(offset):
        if check is not None and check():
            raise Superseded(f"{kernel.key}: abandoned before the tile at {offset}")
        dim = (lengths[offset],) + rest
        dim = dim if rest else dim[0]
        inputs = make_inputs(offset)
        cmd = getattr(recorded, "cmd", None)
        if not replay:
            wp.launch(kernel, dim=dim, inputs=inputs, device=device)
        elif cmd is None:
            recorded.cmd = wp.launch(kernel, dim=dim, inputs=inputs, device=device, record_cmd=True)
            recorded.inputs, recorded.dim = list(inputs), dim
            recorded.cmd.launch()
        else:
            for index, (value, before) in enumerate(zip(inputs, recorded.inputs)):
                if value is not before:  # the tile's offset (and anything else not the same object)
                    cmd.set_param_at_index(index, value)
            if dim != recorded.dim:
                cmd.set_dim(dim)
            recorded.inputs, recorded.dim = list(inputs), dim
            cmd.launch()

    if threads <= 1 or len(offsets) == 1:
        for off in offsets:
            run(off)  # Ctrl-C is seen between tiles
        return len(offsets)
    _run_on_pool(run, offsets, workers)
    return len(offsets)


def run_ranges(run, n, parts):
    """``run(lo, hi)`` for ``parts`` contiguous runs ``[lo, hi)`` that cover ``range(n)``, on a thread pool.

    For numpy set-up work split along one axis (numpy releases the GIL in its loops), with Ctrl-C
    handled as for kernel tiles (:func:`_run_on_pool`). Each ``run`` writes its own disjoint part of
    the output, so the result is the same for any ``parts``.

    Parameters
    ----------
    run : callable
        ``run(lo, hi)``.
    n : int
        The length split (``n <= 0``: nothing runs).
    parts : int
        Runs (and worker threads), at most ``n``; at most 1 runs ``run(0, n)`` on this thread.
    """
    n = int(n)
    parts = max(1, min(int(parts), n))
    if n <= 0:
        return
    if parts == 1:
        run(0, n)
        return
    bounds = [c * n // parts for c in range(parts + 1)]
    _run_on_pool(lambda c: run(bounds[c], bounds[c + 1]), list(range(parts)), parts)


def run_together(tasks, threads):
    """Call each of ``tasks`` (independent work: numpy and Warp release the GIL) and return their results
    in order: side by side on the thread pool where ``threads > 1``, else one after another here.

    Failures and Ctrl-C as for :func:`launch_tiles` (:func:`_run_on_pool`).

    Parameters
    ----------
    tasks : sequence of callable
        Functions without arguments; none may depend on another's result.
    threads : int
        The pool's worker threads (the kept pool of the frame's launches: a pool of another size would
        be started and joined again); at most 1, or a single task, runs them in order on this thread.

    Returns
    -------
    list
        ``[task() for task in tasks]``.
    """
    results = [None] * len(tasks)

    def run(index):
        results[index] = tasks[index]()

    if int(threads) <= 1 or len(tasks) <= 1:
        for index in range(len(tasks)):
            run(index)
    else:
        _run_on_pool(run, list(range(len(tasks))), int(threads))
    return results


def _run_on_pool(run, offsets, workers):
    """``run(offset)`` for every offset on a thread pool; Ctrl-C drops the tiles not yet started.

    A ``KeyboardInterrupt`` raised inside the pool's own locking (``submit``, or a future's
    condition) can leave one of its locks held and hang every later tile. So on the main thread the
    SIGINT handler is swapped, for the length of the call, for one that only records the signal; the
    waiting loop below then runs the original handler at a safe point (the default raises
    ``KeyboardInterrupt``), drops the tiles not started, lets the running ones finish and re-raises.
    Outputs are fresh arrays and caches are filled only after their launches return, so an
    interrupted render leaves no half-built state behind.

    Each of at most ``workers`` pool threads takes the next offset from one shared queue until none
    is left (the offsets start in order, each on the first free thread, as one future per offset
    did): one ``submit`` per thread, so the waiting caller drops the GIL after two submits rather
    than 22 and wakes once per thread rather than once per tile. Session 20, a two-thread step-4
    frame: its first tile started 0.2 ms sooner (``docs/conventions.md``, "Session 20 (frame20)").
    """
    caught = []
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.getsignal(signal.SIGINT)
        if callable(previous):
            signal.signal(signal.SIGINT, lambda signum, frame: caught.append((signum, frame)))
        else:
            previous = None  # SIG_DFL / SIG_IGN / not set from Python: nothing to defer
    pool, shared = _take_pool(workers)
    futures = []
    queue = collections.deque(offsets)  # popleft is one operation under the GIL: each offset runs once
    stop = []  # a failed or interrupted call: no thread starts another offset

    def take_and_run():  # one per worker: the offsets in order, each to the first free thread
        while not stop:
            try:
                offset = queue.popleft()
            except IndexError:
                return
            try:
                run(offset)
            except BaseException:
                stop.append(True)
                raise

    try:
        for _ in range(min(int(workers), len(offsets))):
            futures.append(pool.submit(take_and_run))  # one by one: a failed submit leaves the rest known
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=_SIGNAL_POLL if previous else None,
                                 return_when=FIRST_EXCEPTION)
            for future in done:
                future.result()  # a failed tile raises here
            if caught:
                previous(*caught.pop(0))  # what Ctrl-C would have run: KeyboardInterrupt by default
    except BaseException:
        # Ctrl-C (or a failed tile): drop the tiles not started, let running ones finish, re-raise.
        stop.append(True)
        for future in futures:
            future.cancel()
        raise
    finally:
        _give_pool(pool, shared, futures)
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if caught:  # Ctrl-C after the last tile: still honoured
        previous(*caught.pop(0))


def run_chains(run, lengths, workers):
    """``run(c, q)`` for every piece ``q < lengths[c]`` of every chain ``c`` on a thread pool: each
    chain's pieces in order and one at a time, the chains side by side.

    For work whose pieces must follow each other (the adjoint's partial buffers: every piece of a
    chain adds to the same buffer, in a fixed order) but that should spread over the threads by
    piece rather than by chain (three chains on two threads would leave one thread idle a third of
    the time). A free thread takes the next piece of the free chain with the most pieces left
    (ties: the lowest chain), so the order within a chain, and with it the result, is the same for
    any ``workers``. Ctrl-C and failures as for :func:`launch_tiles` (:func:`_run_on_pool`).

    Parameters
    ----------
    run : callable
        ``run(c, q)``.
    lengths : sequence of int
        Pieces per chain.
    workers : int
        Worker threads (at most the chain count is useful); at most 1 runs every chain in turn on
        this thread.
    """
    lengths = [int(n) for n in lengths]
    if workers <= 1 or len(lengths) <= 1:
        for c, n in enumerate(lengths):
            for q in range(n):
                run(c, q)
        return
    cond = threading.Condition()
    taken = [0] * len(lengths)
    busy = [False] * len(lengths)

    def piece(_):
        with cond:
            while True:
                free = [c for c, n in enumerate(lengths) if not busy[c] and taken[c] < n]
                if free:
                    break
                cond.wait()  # every piece left belongs to a chain another thread is running
            c = max(free, key=lambda c: (lengths[c] - taken[c], -c))
            q = taken[c]
            taken[c] += 1
            busy[c] = True
        try:
            run(c, q)
        finally:
            with cond:
                busy[c] = False
                cond.notify_all()

    _run_on_pool(piece, list(range(sum(lengths))), min(int(workers), len(lengths)))
