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


def resolve(device):
    """Validate a device name ("cpu", "cuda", "cuda:N") and return Warp's canonical alias."""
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


def load_module(module, device):
    """Compile (or fetch from the kernel cache) a kernel module before tiles launch in parallel."""
    wp = warp()
    with _lock:
        wp.load_module(module, device=device)
