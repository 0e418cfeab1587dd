"""One released host buffer, kept for the next allocation of about its size.

Shear-warp's pre-classified stack of a 512^3 volume is about 1.2 GB (``shearwarp_stack``), allocated
per volume. Fresh memory costs its first touch: the kernel faults in and zeroes every page (2 MiB
pages: about 0.1 s of system CPU time at 512^3 in a process that freed memory recently, 1-1.5 s
where the machine has to back the memory again, e.g. a process's first stack). A time series renders
one volume after another of one size, and each new stack would pay that again.

So a buffer from :func:`vec4_array` whose Warp array is garbage (nothing can read or write it any
more) becomes the **spare**, one at a time (a newer one replaces it): its whole 2 MiB pages (4 KiB
ones for a buffer under 4 MiB) are marked ``MADV_FREE``, so the kernel takes them back whenever it
needs memory (they count as available in ``MemAvailable``: other allocations, ours or the user's,
get them) and until then keeps them mapped. Linux keeps counting such pages in ``MemAvailable`` once
they are written again, until its reclaim next scans them, so ``_memory.available_bytes`` subtracts
the bytes of a live buffer built in the spare (``_memory.mark_reused_free_pages``). The next
:func:`vec4_array` of a size the spare holds (at least half of it) takes it, its contents arbitrary (a page the kernel took back reads 0): the
caller writes every item it reads. Any other request frees the spare first. Nothing else is held:
without ``madvise`` (not Linux, the call fails, or a buffer under one page) a released buffer is
freed as before.
"""

import ctypes
import sys
import weakref

import numpy as np

from .. import _memory

#: Keep a released buffer as the spare (False: every buffer is freed when released; for comparisons).
KEEP_SPARE = True
#: Extra capacity a fresh buffer gets (a fraction of the request), so that the next volume of a time
#: series, whose spans differ a little, still fits; its pages are only mapped when written.
SLACK = 1.0 / 32.0

_HUGE_PAGE = 2 << 20
_SMALL_PAGE = 4096
_MADV_FREE = 8  # Linux >= 4.5
#: The released numpy buffer (uint8), at most one: a list, whose ``append``, ``pop`` and ``clear``
#: are atomic under the GIL (a finaliser may run in any thread, inside the garbage collector, so no lock)
_spare = []
_madvise = None


def _madvise_free(buf):
    """``madvise(MADV_FREE)`` on the whole pages inside ``buf`` (2 MiB ones from 4 MiB on, as numpy
    asks for them: no huge page split); False where it cannot (then ``buf`` is not kept)."""
    global _madvise
    try:
        if not sys.platform.startswith("linux"):
            return False
        if _madvise is None:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
            libc.madvise.restype = ctypes.c_int
            _madvise = libc.madvise
        page = _HUGE_PAGE if buf.nbytes >= 2 * _HUGE_PAGE else _SMALL_PAGE
        start = buf.ctypes.data
        lo = -(-start // page) * page
        hi = (start + buf.nbytes) // page * page
        return hi > lo and _madvise(lo, hi - lo, _MADV_FREE) == 0
    except (OSError, AttributeError, ValueError):
        return False


def _released(buf):
    """The finaliser of a :func:`vec4_array`: ``buf`` leaves the memory guard's count
    (``_memory.unmark_reused_free_pages``) and becomes the spare, replacing the previous one."""
    _memory.unmark_reused_free_pages(buf.ctypes.data)
    if KEEP_SPARE and _madvise_free(buf):
        _spare.append(buf)
        del _spare[:-1]


def release():
    """Free the spare now (tests, and before a request it does not serve)."""
    _spare.clear()


def spare_bytes():
    """Bytes of the spare (0: none)."""
    return sum(int(buf.nbytes) for buf in list(_spare))


def vec4_array(wp, count):
    """A CPU ``wp.array`` of ``count`` ``vec4`` items in numpy memory, and whether it reads as 0.

    The spare when it holds ``count`` items and at most twice that (contents arbitrary), else a
    fresh zeroed buffer (``calloc``: untouched pages read as 0 and cost nothing until written;
    numpy ``madvise``s one of 4 MiB or more for transparent huge pages) with :data:`SLACK` capacity
    to spare (in whole 2 MiB pages from 4 MiB on).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    count : int
        Items (at least 1).

    Returns
    -------
    array : wp.array(dtype=wp.vec4)
        Shape ``(count,)``; when garbage, its buffer becomes the spare.
    zeroed : bool
        True for a fresh buffer (every item 0), False for the spare.
    """
    count = max(int(count), 1)
    need = 16 * count
    try:
        buf = _spare.pop()  # one thread gets it
    except IndexError:
        buf = None
    _spare.clear()
    # two references: ``buf`` and getrefcount's argument (a view of it would add one)
    zeroed = not (buf is not None and need <= buf.nbytes <= 2 * need and sys.getrefcount(buf) <= 2)
    if zeroed:
        del buf  # freed before the fresh one is allocated
        cap = need + 16 * int(count * SLACK)
        if cap >= 2 * _HUGE_PAGE:  # numpy's huge-page size: whole pages
            cap = -(-cap // _HUGE_PAGE) * _HUGE_PAGE
        buf = np.zeros(cap, np.uint8)
    arr = wp.array(ptr=buf.ctypes.data, dtype=wp.vec4, shape=(count,), device="cpu")
    arr._host_buffer = buf  # the array does not own its memory: keep the buffer alive with it
    if not zeroed:  # MemAvailable still counts the spare's pages once written again: the guard subtracts them
        _memory.mark_reused_free_pages(buf.ctypes.data, buf.nbytes)
    weakref.finalize(arr, _released, buf).atexit = False
    return arr, zeroed
