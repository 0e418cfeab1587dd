"""The bricked copy of the float32 field for ``raycast_composite_kernel``'s solid loops, built once
per volume and device and kept with the volume's other derived arrays (``kernels.brick_fetch``: the
layout and the fetch, the same samples bit for bit).

Memory: ``729 nb_x nb_y nb_z`` floats, ``nb_a = ceil((n_a - 1) / 8)``: about ``(9/8)^3 = 1.42``
times the field (91 MiB at 256^3, 728 MiB at 512^3) on top of it; the plain field stays (the other
kernels and the composite kernel's general iteration read it). Where it would take over half the
available memory no bricks are built and the composite kernel's general iteration samples every
segment from the plain field (the same image, slower).
"""

from __future__ import annotations

import numpy as np

from .. import _memory, _parallel
from . import scene_params

_NO_BRICKS = {}


def _room():
    """Bytes free for the bricks (``_memory.available_bytes``; ``None``: cannot tell)."""
    return _memory.available_bytes()


def _counts(shape):
    """Bricks per axis ``(nb_z, nb_y, nb_x)`` of a ``(nz, ny, nx)`` field."""
    return tuple(-(-(int(n) - 1) // 8) for n in shape)


def brick_bytes(shape):
    """Bytes of the bricked field of a ``(nz, ny, nx)`` float32 field.

    Parameters
    ----------
    shape : tuple of int
        The field's shape.
    """
    nbz, nby, nbx = _counts(shape)
    return 4 * 729 * nbx * nby * nbz


def _params(wp, shape):
    from ..kernels.brick_fetch import BrickParams

    _, nby, nbx = _counts(shape)
    bp = BrickParams()
    bp.by = 729 * nbx
    bp.bz = 729 * nbx * nby
    return bp


def bricked_field(wp, vol, device, threads):
    """``(bricks, BrickParams)`` of ``vol`` on ``device``, built once (a tiled Warp kernel over the
    bricks, ``kernels.brick_fetch.build_bricks_kernel``) and kept in ``vol``'s derived data.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume.
    device : str
        The Warp device.
    threads : int
        CPU threads building it (the bricks are the same for any count).

    Returns
    -------
    tuple
        The bricked field (``wp.array`` of float) and its ``BrickParams``; ``(dummy, params with
        by = 0)`` where it would take more than half the available memory.
    """
    key = ("field_bricks", device)
    with scene_params._lock:
        if key not in vol._derived:
            from ..kernels import brick_fetch

            shape = tuple(int(n) for n in vol.shape)
            avail = _room() if device == "cpu" else None
            if avail is not None and brick_bytes(shape) > avail // 2:
                return no_bricks(wp, device)
            vp = scene_params.volume_params(wp, vol, device)
            bp = _params(wp, shape)
            nbz, nby, nbx = _counts(shape)
            out = _memory.host_array(wp, brick_bytes(shape) // 4, float, 4, device)
            field = vp.field
            _parallel.launch_tiles(wp, brick_fetch.build_bricks_kernel, (nbz, nby, nbx),
                                   lambda off: [field, bp, nbx, nby, off, out], device=device, threads=threads,
                                   tile=max(1, -(-nbz // (4 * max(threads, 1)))))
            vol._derived[key] = (out, bp)
        return vol._derived[key]


def no_bricks(wp, device):
    """The stand-in ``(1-element array, BrickParams with by = 0)``: the kernel's solid loops are off.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    device : str
        The Warp device.
    """
    if device not in _NO_BRICKS:
        from ..kernels.brick_fetch import BrickParams

        bp = BrickParams()
        bp.by = 0
        bp.bz = 0
        _NO_BRICKS[device] = (wp.zeros(1, dtype=float, device=device), bp)
    return _NO_BRICKS[device]


def plain_bricks(field, shape):
    """The bricked layout of a numpy field in numpy (for tests: the reference of the build kernel).

    Parameters
    ----------
    field : ndarray, shape (nz, ny, nx)
        The field.
    shape : tuple of int
        Its shape.
    """
    nbz, nby, nbx = _counts(shape)
    nz, ny, nx = shape
    k = np.minimum(np.arange(nbz)[:, None] * 8 + np.arange(9)[None, :], nz - 1)
    j = np.minimum(np.arange(nby)[:, None] * 8 + np.arange(9)[None, :], ny - 1)
    i = np.minimum(np.arange(nbx)[:, None] * 8 + np.arange(9)[None, :], nx - 1)
    f = np.asarray(field)[k[:, None, None, :, None, None], j[None, :, None, None, :, None],
                          i[None, None, :, None, None, :]]
    return np.ascontiguousarray(f).reshape(-1)
