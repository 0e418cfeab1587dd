"""One-element zero arrays for kernel arguments that a launch does not read (``unread_array``).

A kernel whose signature takes an array it does not use in a given mode (no tile spans, no distance
map without skipping) still needs an array of the right type: one zero element, made once per
``(dtype, device)`` and shared by every launch. Nothing writes to it.
"""

import threading

_ARRAYS = {}
_lock = threading.Lock()


def unread_array(wp, dtype, device):
    """A cached one-element zero ``wp.array`` of ``dtype`` on ``device``, for an argument not read.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    dtype : type
        The Warp element type (``wp.vec2``, ``wp.uint8``, ...).
    device : str
        The Warp device.
    """
    key = (dtype, str(device))
    with _lock:
        if key not in _ARRAYS:
            _ARRAYS[key] = wp.zeros(1, dtype=dtype, device=device)
        return _ARRAYS[key]
