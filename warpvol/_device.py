"""Lazy Warp start-up and device choice (nothing happens at import time)."""

from __future__ import annotations

import os
import threading

_lock = threading.Lock()
_started = False


def warp():
    """Import and initialise Warp once; quiet unless ``WARPVOL_VERBOSE`` is set."""
    global _started
    import warp as wp

    if not _started:
        with _lock:
            if not _started:
                if not os.environ.get("WARPVOL_VERBOSE"):
                    wp.config.quiet = True
                    if hasattr(wp, "LOG_WARNING"):
                        wp.config.log_level = wp.LOG_WARNING
                wp.init()
                _started = True
    return wp


class lazy_module:
    """A stand-in for a kernel module, imported on its first attribute read.

    Decorating a module's Warp kernels and functions (Warp parses each one's source) takes tens of
    milliseconds; a renderer that reaches a kernel module only on some paths holds it this way, so
    a render that takes another kernel (the default shaded ``warpvol render``) never imports it.

    Parameters
    ----------
    name : str
        The module's absolute dotted name.
    """

    def __init__(self, name):
        self._name = name

    def __getattr__(self, attr):
        import importlib

        return getattr(importlib.import_module(self._name), attr)


def resolve(device):
    """Validate a device name ("cpu", "cuda", "cuda:N") and return Warp's canonical alias.

    Parameters
    ----------
    device : str
        ``"cpu"``, ``"cuda"`` (``"cuda:0"``) or ``"cuda:N"``; it must be available here.

    Returns
    -------
    str
    """
    wp = warp()
    if not isinstance(device, str):
        raise TypeError(f"device must be a string such as 'cpu' or 'cuda:0', got {type(device).__name__}")
    available = [d.alias for d in wp.get_devices()]
    name = device
    if device == "cuda":
        name = "cuda:0"
    if name not in available:
        raise ValueError(f"unknown or unavailable device {device!r}; available: {', '.join(available)}")
    return name


_module_locks = {}  # (Warp module name, device) -> lock held while that module loads


def _module_lock(module, device):
    with _lock:
        return _module_locks.setdefault((module.name, device), threading.Lock())


def load_module(module, device):
    """Compile (or fetch from the kernel cache, or load a shipped object: :mod:`warpvol.kernel_store`)
    a kernel module before tiles launch in parallel.

    One lock per module and device: a second caller of the same module waits for the first one's
    load (and then finds it loaded), while distinct modules load at once (:func:`preload`). Warp
    1.20 runs each module's Python code generation under its own ``_codegen_lock`` and the native
    compile (``warp-clang`` through ``ctypes``, which releases the GIL) outside it, as its own
    ``force_load(max_workers=...)`` does.

    Parameters
    ----------
    module : warp Module
        A kernel's ``.module``.
    device : str
        The Warp device to load it for.
    """
    wp = warp()
    with _module_lock(module, device):
        if device == "cpu":
            from . import kernel_store

            kernel_store.prepare(wp, module)  # x86-64-v3 where the host has it (one object for all such hosts)
            kernel_store.load_shipped(wp, module)  # a shipped object, where one matches (no compile)
        wp.load_module(module, device=device)


def preload(modules, device="cpu"):
    """Start loading kernel modules concurrently, one daemon thread each; returns the threads.

    A module already loaded on the CPU starts no thread. Each thread runs :func:`load_module`, so
    a module compiles once however many threads and
    launches ask for it, and a launch of a module still loading waits for it. A failure is left to
    the launch, whose own :func:`load_module` raises it on the caller's thread. The objects, their
    options and so the images are those of sequential loading (tests/test_cli.py).

    Parameters
    ----------
    modules : iterable of warp Module
        Kernels' ``.module`` (duplicates load once).
    device : str
        The Warp device.

    Returns
    -------
    list of threading.Thread
    """
    def load(module):
        try:
            load_module(module, device)
        except Exception:  # noqa: BLE001 - raised again by the launch's own load_module
            pass

    threads, seen = [], set()
    for module in modules:
        if module.name in seen or (device == "cpu" and any(ctx is None for ctx, _ in getattr(module, "execs", {}))):
            continue  # listed twice, or loaded on the CPU already
        seen.add(module.name)
        t = threading.Thread(target=load, args=(module,), name=f"warpvol-load-{module.name}", daemon=True)
        t.start()
        threads.append(t)
    return threads


def module_loaded(kernel):
    """Whether this process has already loaded the module of a Warp kernel on some device.

    Then a launch needs no compilation and no kernel-cache load (the benchmark's ``kernel_cache:
    in_process``). Reads Warp's per-module table of loaded binaries, which Warp 1.x has no public
    getter for; ``False`` where it is missing.

    Parameters
    ----------
    kernel : warp.Kernel
        A ``@wp.kernel`` function.
    """
    return bool(getattr(getattr(kernel, "module", None), "execs", None))


def peak_tracker(label="warpvol"):
    """Start Warp's native allocation tracker; returns ``stop() -> peak bytes since the start``, or None.

    ``stop`` ends the tracking. ``None`` where this Warp has no tracker (``wp.ScopedMemoryTracker``)
    or no readable peak counter (Warp 1.x has no public getter: the runtime's own is used).

    Parameters
    ----------
    label : str
        Name of the tracking scope (Warp's reports show it).
    """
    wp = warp()
    try:
        tracker = wp.ScopedMemoryTracker(label, print=False)
        tracker.__enter__()
        tracker.clear()
        from warp._src.context import runtime  # the tracker's peak counter (no public getter in 1.x)

        def stop():
            try:
                return int(runtime.core.wp_alloc_tracker_get_peak_bytes())
            finally:
                tracker.__exit__(None, None, None)
        return stop
    except Exception:  # noqa: BLE001 - an older Warp without the tracker: report None
        return None
