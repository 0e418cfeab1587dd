"""Refuse requests that cannot fit in memory, before anything is allocated.

A render needs its images (a few arrays per pixel) and, per method, derived copies of the volume
(float32 field, validity mask, classified or permuted copies). ``estimate_render_bytes`` adds them
up conservatively; ``require`` compares a byte count with what the machine (or its cgroup) still has
and raises ``InsufficientMemoryError`` naming the request, so a script gets a clear error instead
of an out-of-memory kill half-way through. ``host_array`` allocates a volume-sized Warp array in
numpy memory, so it gets transparent huge pages like the field.
"""

from __future__ import annotations

import os

__all__ = ["InsufficientMemoryError", "available_bytes", "require", "estimate_render_bytes"]

# Bytes per pixel that any method may hold at once (RGBA, scalar, counters, sheet / frame buffers)
_BYTES_PER_PIXEL = 96
_CLASSIFIED_BYTES_PER_VOXEL = 16  # pre-classified RGBA (raycast classification="pre")


class InsufficientMemoryError(MemoryError, ValueError):
    """A request needs more memory than is available (also a ``ValueError``: the input is too big)."""


def _read_int(path):
    try:
        with open(path) as f:
            text = f.read().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


#: Live buffers built in pages that were ``madvise(MADV_FREE)``d and written again
#: (``renderers.spare_buffer``), address -> bytes: Linux counts such pages in ``MemAvailable`` until its
#: reclaim next scans them, so :func:`available_bytes` subtracts them. A dict, whose item assignment
#: and ``pop`` are single operations under the GIL (a buffer's finaliser may run in any thread, inside
#: the garbage collector, so no lock and no read-modify-write).
_reused_free_pages = {}


def mark_reused_free_pages(address, nbytes):
    """Count a buffer whose pages ``MemAvailable`` still counts as free (:data:`_reused_free_pages`).

    Parameters
    ----------
    address : int
        The buffer's address (its key).
    nbytes : int
        Its bytes, built in ``MADV_FREE``d pages.
    """
    _reused_free_pages[int(address)] = int(nbytes)


def unmark_reused_free_pages(address):
    """Stop counting the buffer at ``address`` (released; nothing if it was not counted).

    Parameters
    ----------
    address : int
        The buffer's address.
    """
    _reused_free_pages.pop(int(address), None)


def reused_free_page_bytes():
    """Bytes of the live buffers :func:`available_bytes` subtracts (:data:`_reused_free_pages`)."""
    return sum(list(_reused_free_pages.values()))


def available_bytes():
    """Memory this process can still allocate: ``MemAvailable``, capped by a cgroup v2/v1 limit.

    Less the bytes of live buffers written into ``MADV_FREE``d pages, which ``MemAvailable`` still
    counts (:func:`mark_reused_free_pages`): an over-count in the safe direction where the kernel
    had already taken some of those pages back.
    """
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None
    for limit_path, usage_path in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        limit, usage = _read_int(limit_path), _read_int(usage_path)
        if limit is not None and usage is not None and limit < 1 << 60:
            avail = min(avail, max(0, limit - usage))
    return max(0, avail - reused_free_page_bytes())


def _fmt(n):
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024.0
    return f"{n:.1f} TiB"


def require(nbytes, what):
    """Raise ``InsufficientMemoryError`` if ``nbytes`` exceed the available memory.

    Parameters
    ----------
    nbytes : int
        Bytes the request needs.
    what : str
        The request, for the message.

    Notes
    -----
    Nothing is checked where :func:`available_bytes` cannot tell (``None``).
    """
    avail = available_bytes()
    if avail is not None and nbytes > avail:
        raise InsufficientMemoryError(f"{what} needs about {_fmt(nbytes)} but only {_fmt(avail)} of memory is "
                                      f"available; use a smaller image or volume (or fewer bricks per worker)")


def estimate_render_bytes(spec, vol, cam, options):
    """Conservative bytes a render will allocate that are not cached on ``vol`` yet.

    ``spec`` is the method's ``MethodSpec``: its ``bytes_per_voxel`` are the copies it derives from
    the volume on top of the float32 field; ``options`` are the options the caller passed.

    Parameters
    ----------
    spec : MethodSpec
        The method.
    vol : Volume
        The volume (its size, and whether its float32 field is cached already).
    cam : Camera
        The camera (image size).
    options : dict
        The options as passed (``classification="pre"`` adds a classified copy).

    Returns
    -------
    int
    """
    pixels = int(cam.width) * int(cam.height)
    total = pixels * _BYTES_PER_PIXEL
    voxels = int(vol.data.size)
    per_voxel = 0
    if not any(isinstance(k, tuple) and k and k[0] == "warp" for k in vol._derived):
        per_voxel += 4 + 4 + 1  # float32 field (numpy + device copy) and the finite mask
        if vol.data.dtype.kind == "f":
            per_voxel += 4  # a validity mask if some voxel is NaN / Inf (assumed, not scanned)
    per_voxel += spec.bytes_per_voxel
    if options.get("classification") == "pre":
        per_voxel += _CLASSIFIED_BYTES_PER_VOXEL
    return int(total + voxels * per_voxel)


def host_array(wp, count, dtype, item_bytes, device):
    """An uninitialised 1-D Warp array of ``count`` items; on the CPU it views a numpy buffer.

    numpy asks the kernel for transparent huge pages for large buffers (``madvise``), as it does for
    a volume's own field; Warp's allocator does not. A ray caster reading a volume-sized array of
    4 KiB pages misses the TLB often: the shaded ``gradient="cached"`` frame at 256^3 -> 512^2 took
    0.96x the CPU time with this (spread 0.93-0.98).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    count : int
        Items.
    dtype : type
        The Warp item type.
    item_bytes : int
        Its size in bytes.
    device : str
        The Warp device (other than the CPU: ``wp.empty``).
    """
    if device != "cpu":
        return wp.empty(count, dtype=dtype, device=device)
    import numpy as np

    buf = np.empty(count * item_bytes, dtype=np.uint8)
    arr = wp.array(ptr=buf.ctypes.data, dtype=dtype, shape=(count,), device="cpu")
    arr._host_buffer = buf  # the array does not own its memory: keep the buffer alive with it
    return arr
