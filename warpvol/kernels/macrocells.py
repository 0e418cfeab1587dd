"""Min / max macro-cell grid for empty-space skipping (Levoy 1990, "Efficient ray tracing of
volume data"; the min-max octree leaf level).

Cell ``(I, J, K)`` covers continuous voxel indices ``[I B, (I+1) B]`` along each axis; its min / max
are taken over voxels ``I B ... (I+1) B + 1`` (one voxel of apron, so every trilinear or nearest
sample inside the cell, rounding included, reads only voxels it has seen). Invalid voxels are left
out; an all-invalid cell is ``(+inf, -inf)`` and always empty.
"""

import warp as wp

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
def inverse_direction(direction: wp.vec3) -> wp.vec3:
    """``1 / d`` per axis for the slab tests of ``cell_bound``, 0 on axes the ray runs parallel to."""
    inv = wp.vec3(0.0, 0.0, 0.0)
    for a in range(3):
        if wp.abs(direction[a]) >= 1.0e-30:
            inv[a] = 1.0 / direction[a]
    return inv


@wp.func
def cell_bound(vol: VolumeParams, mc: MacroCellParams, c: wp.vec3i, origin: wp.vec3, inv_direction: wp.vec3,
               forward: int) -> float:
    """Forward: the ``t`` at which the ray leaves the world box of cell ``c``; backward: the ``t`` at
    which it enters it. A slab test (Kay & Kajiya 1986) with the ray's precomputed inverse direction,
    so crossing a cell costs no division; axes the ray runs parallel to bound nothing."""
    s = float(mc.size)
    t = float(1.0e30)
    if forward == 0:
        t = float(-1.0e30)
    for a in range(3):
        ia = inv_direction[a]
        if ia != 0.0:
            lo = vol.origin[a] + float(c[a]) * s * vol.spacing[a]
            hi = vol.origin[a] + wp.min(float(c[a] + 1) * s, vol.max_index[a]) * vol.spacing[a]
            t0 = (lo - origin[a]) * ia
            t1 = (hi - origin[a]) * ia
            if forward != 0:
                t = wp.min(t, wp.max(t0, t1))
            else:
                t = wp.max(t, wp.min(t0, t1))
    return t
