"""The per-voxel gradient volume of ``gradient="compact"``: 8 bytes per voxel, built once per volume.

Each voxel keeps its value (float32, exactly) and its central differences ``D`` rounded to three
signed 8-bit mantissas with a shared power-of-two exponent (``sampling.CompactVoxel``;
``kernels.gradient_volume.compact_gradient_kernel`` has the encoding and the bound): each voxel's
``D`` is off by at most ``sqrt(3) |D| / 127`` (1.37 %), its direction by at most
:data:`ANGLE_BOUND_DEGREES` (0.78 degrees), for ``|D|`` above ``B 2^-31`` (``B`` the per-volume bound
of :func:`gradient_bound`; below it the error is at most ``B 2^-31 / 127`` per component). The ray
caster interpolates the rounded ``D`` trilinearly (the ``"cached"`` estimator, rounded), and the shaded
kernel reads a sample's value and gradient from the same 8 loads of 8 bytes
(``gradient_volume.sample_compact``): half the memory of ``"cached"`` (16 bytes per voxel) and twice
the float32 field, at 256^3 134 MB.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _memory, _parallel
from ..kernels import gradient_volume as _gradient_kernels
from . import scene_params

#: Bytes per voxel of the compact volume (float32 value, 3 int8 mantissas, int8 exponent)
BYTES_PER_VOXEL = 8
#: Largest relative error ``|dD| / |D|`` of one voxel's rounded differences: ``sqrt(3) / 127``
RELATIVE_ERROR = math.sqrt(3.0) / 127.0
#: Largest angle between one voxel's rounded and exact ``D``, degrees: ``asin(sqrt(3) / 127)``
ANGLE_BOUND_DEGREES = math.degrees(math.asin(RELATIVE_ERROR))


def gradient_bound(vol):
    """``B >= max |D_a|``: the scalar range over twice the smallest spacing, with 2^-10 of margin for
    float32 rounding of the differences.

    Parameters
    ----------
    vol : Volume
        The volume (all voxels valid).
    """
    lo, hi = (float(v) for v in vol.scalar_range)
    return (hi - lo) * 0.5 / float(np.min(vol.spacing)) * (1.0 + 2.0**-10)


def compact_volume(wp, vol, device, threads):
    """``(voxels, unit)`` of ``gradient="compact"``, built once per volume and device (all threads).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume (all voxels valid).
    device : str
        The Warp device.
    threads : int
        CPU threads launching the kernel (the result is the same for any count).

    Returns
    -------
    tuple or None
        The ``nz ny nx`` ``CompactVoxel`` array in C order and the float32 ``unit`` ``u = B 2^-30 / 127``
        (``VolumeParams.compact_unit``); ``None`` where it would take more than half the available
        memory (the kernels then interpolate the exact differences from the cell's neighbours,
        ``gradient="interpolated"``).
    """
    key = ("compact_gradients", device)
    with scene_params._lock:
        if key not in vol._derived:
            avail = _memory.available_bytes() if device == "cpu" else None
            if avail is not None and BYTES_PER_VOXEL * vol.data.size > avail // 2:
                return None
            vp = scene_params.volume_params(wp, vol, device)
            bound = gradient_bound(vol)
            unit = float(np.float32(bound * 2.0**-30 / 127.0)) if bound > 0.0 else 1.0
            out = wp.empty(int(np.prod(vol.shape)), dtype=_gradient_kernels.CompactVoxel, device=device)
            field, inv_spacing = vp.field, vp.inv_spacing
            _parallel.launch_tiles(wp, _gradient_kernels.compact_gradient_kernel, vol.shape,
                                   lambda off: [field, inv_spacing, unit, off, out],
                                   device=device, threads=threads,
                                   tile=max(1, vol.shape[0] // (2 * max(threads, 1))))
            vol._derived[key] = (out, unit)
        return vol._derived[key]


def info(vol, route):
    """``img.info["gradient_cache"]`` of a ``gradient="compact"`` render.

    Parameters
    ----------
    vol : Volume
        The volume.
    route : str
        ``"compact_volume"``, ``"cell_neighbours"`` (no room: exact differences) or ``"none"``.
    """
    built = route == "compact_volume"
    out = {"route": route, "bytes": BYTES_PER_VOXEL * int(vol.data.size) if built else 0}
    if built:
        out.update(relative_error_bound=RELATIVE_ERROR, angle_bound_degrees=ANGLE_BOUND_DEGREES,
                   absolute_error_bound=gradient_bound(vol) * 2.0**-31 / 127.0)
    return out
