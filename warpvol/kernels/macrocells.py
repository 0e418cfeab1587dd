"""Min / max macro-cell grid for empty-space skipping (Levoy 1990, "Efficient ray tracing of
volume data"; the min-max octree leaf level).

Cell ``(I, J, K)`` covers continuous voxel indices ``[I B, (I+1) B]`` along each axis; its min / max
are taken over voxels ``I B ... (I+1) B + 1`` (one voxel of apron, so every trilinear or nearest
sample inside the cell, rounding included, reads only voxels it has seen). Invalid voxels are left
out; an all-invalid cell is ``(+inf, -inf)`` and always empty.
"""

import warp as wp

from .geometry import ray_box
from .sampling import VolumeParams

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.struct
class MacroCellParams:
    """The grid and which skip test the kernel applies (``SKIP_*``)."""

    empty: wp.array3d(dtype=wp.uint8)  # 1 where the cell is transparent (or lacks the iso level)
    minmax: wp.array3d(dtype=wp.vec2)  # per cell (min, max) of valid voxels
    size: int
    mode: int


@wp.kernel
def minmax_kernel(field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                  size: int, k_offset: int, out: wp.array3d(dtype=wp.vec2)):
    """One thread per macro cell: min and max over its voxels and apron."""
    K, J, I = wp.tid()
    K = K + k_offset
    nz = field.shape[0]
    ny = field.shape[1]
    nx = field.shape[2]
    lo = float(1.0e38)
    hi = float(-1.0e38)
    for k in range(K * size, wp.min((K + 1) * size + 2, nz)):
        for j in range(J * size, wp.min((J + 1) * size + 2, ny)):
            for i in range(I * size, wp.min((I + 1) * size + 2, nx)):
                ok = True
                if has_invalid != 0:
                    ok = valid[k, j, i] > 0.0
                if ok:
                    v = field[k, j, i]
                    lo = wp.min(lo, v)
                    hi = wp.max(hi, v)
    out[K, J, I] = wp.vec2(lo, hi)


@wp.func
def cell_of(mc: MacroCellParams, p: wp.vec3) -> wp.vec3i:
    """Macro cell holding voxel index ``p``."""
    return wp.vec3i(wp.min(int(p[0]) // mc.size, mc.empty.shape[2] - 1),
                    wp.min(int(p[1]) // mc.size, mc.empty.shape[1] - 1),
                    wp.min(int(p[2]) // mc.size, mc.empty.shape[0] - 1))


@wp.func
def cell_span(vol: VolumeParams, mc: MacroCellParams, c: wp.vec3i, origin: wp.vec3, direction: wp.vec3) -> wp.vec2:
    """``(t_enter, t_exit)`` of the ray through the world box of cell ``c``."""
    s = float(mc.size)
    lo = vol.origin + wp.cw_mul(wp.vec3(float(c[0]) * s, float(c[1]) * s, float(c[2]) * s), vol.spacing)
    hi_index = wp.vec3(wp.min(float(c[0] + 1) * s, vol.max_index[0]),
                       wp.min(float(c[1] + 1) * s, vol.max_index[1]),
                       wp.min(float(c[2] + 1) * s, vol.max_index[2]))
    hi = vol.origin + wp.cw_mul(hi_index, vol.spacing)
    return ray_box(origin, direction, lo, hi)
