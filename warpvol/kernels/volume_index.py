"""The volume on the device (``VolumeParams``) and the voxel-index arithmetic every sampler shares.

World to continuous voxel index, a point on a ray in index space, the lower corner of a sample's
cell, linear and trilinear blends, and the lanes of the gradient volume's ``(f, D)``. Moved here
from ``kernels.sampling`` in session 14, unchanged (``sampling`` still exports them), so that a
kernel that needs only these (the default render's ``raycast_shaded_packed_kernel``, the gradient
volume's) does not decorate every sampler of ``sampling`` at import (Warp parses each function's
source; docs/conventions.md, "Start-up"). Positions are continuous voxel indices ``p = (i, j, k)``;
arrays are indexed ``[k, j, i]`` (docs/conventions.md, "Axes").
"""

import warp as wp

from .finite_math import clamp_finite
from .flat_loads import vec4_at


@wp.struct
class VolumeParams:
    """The field on the device plus its placement in the world."""

    field: wp.array3d(dtype=float)  # (nz, ny, nx) float32, invalid voxels stored as 0
    valid: wp.array3d(dtype=float)  # (nz, ny, nx) 1/0 validity, or a 1x1x1 dummy when all valid
    field_flat: wp.array(dtype=float)  # the same memory as ``field``, C order (one index per voxel)
    valid_flat: wp.array(dtype=float)  # the same memory as ``valid``
    row_stride: int  # nx: flat-index step of +1 in j
    slice_stride: int  # nx * ny: flat-index step of +1 in k
    classified: wp.array3d(dtype=wp.vec4)  # pre-classified (r a, g a, b a, a), or a 1x1x1 dummy
    gradients: wp.array(dtype=wp.vec4)  # per-voxel (f, central differences), C order (gradient="cached"), or a dummy
    has_invalid: int
    origin: wp.vec3
    spacing: wp.vec3
    inv_spacing: wp.vec3
    max_index: wp.vec3  # (nx-1, ny-1, nz-1)
    box_lo: wp.vec3
    box_hi: wp.vec3


@wp.func
def world_to_index(vol: VolumeParams, x: wp.vec3) -> wp.vec3:
    """Continuous voxel index of world point ``x``, clamped to the grid.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    x : wp.vec3
        A world point.

    Returns
    -------
    wp.vec3
        ``(i, j, k)`` clamped to ``[0, n - 1]`` per axis.
    """
    p = wp.cw_mul(x - vol.origin, vol.inv_spacing)
    return wp.vec3(wp.clamp(p[0], 0.0, vol.max_index[0]),
                   wp.clamp(p[1], 0.0, vol.max_index[1]),
                   wp.clamp(p[2], 0.0, vol.max_index[2]))


@wp.func
def index_on_ray(vol: VolumeParams, index_origin: wp.vec3, index_direction: wp.vec3, t: float) -> wp.vec3:
    """Continuous voxel index of the ray point at ``t``, clamped to the grid: ``p0 + t dp`` with the
    ray's origin and direction already in index space (``world_to_index`` without the per-sample
    subtraction and scaling).

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    index_origin, index_direction : wp.vec3
        The ray's origin and direction in voxel-index space.
    t : float
        The ray parameter (world units along a unit world direction).

    Returns
    -------
    wp.vec3
        ``(i, j, k)`` clamped to ``[0, n - 1]`` per axis.
    """
    p = index_origin + t * index_direction
    return wp.vec3(clamp_finite(p[0], 0.0, vol.max_index[0]),
                   clamp_finite(p[1], 0.0, vol.max_index[1]),
                   clamp_finite(p[2], 0.0, vol.max_index[2]))


@wp.func
def blend(a: float, b: float, t: float) -> float:
    """``a + t (b - a)``: linear interpolation in two operations (``wp.lerp`` takes three).

    Parameters
    ----------
    a, b : float
        The values at ``t = 0`` and ``t = 1``.
    t : float
        The weight of ``b``.
    """
    return a + t * (b - a)


@wp.func
def lower_corner(p: float, max_index: float) -> int:
    """Index of the lower voxel of the trilinear cell holding ``p >= 0`` (last cell for p = n-1).

    ``int()`` truncates, which is ``floor`` for the clamped ``p >= 0`` every caller passes (and
    would round a stray negative toward voxel 0, never out of the grid).

    Parameters
    ----------
    p : float
        Continuous index along one axis, ``0 <= p <= max_index``.
    max_index : float
        ``n - 1`` along that axis (``n >= 2``).
    """
    return wp.min(int(p), int(max_index) - 1)


@wp.func
def trilinear_at(f: wp.array(dtype=float), b: int, dj: int, dk: int, fx: float, fy: float, fz: float) -> float:
    """Trilinear blend of the cell with lower corner at flat index ``b`` of ``f`` (``dj``, ``dk``: the
    flat steps of +1 in j and k), at fractions ``(fx, fy)``, ``fz``: x, then y, then z.

    Parameters
    ----------
    f : wp.array(dtype=float)
        The field, C order.
    b : int
        Flat index of the cell's lower corner (>= 0).
    dj, dk : int
        Flat-index steps of +1 in j and in k (>= 1).
    fx, fy, fz : float
        The sample's fractions in the cell, in [0, 1].
    """
    c00 = blend(f[b], f[b + 1], fx)
    c10 = blend(f[b + dj], f[b + dj + 1], fx)
    c01 = blend(f[b + dk], f[b + dk + 1], fx)
    c11 = blend(f[b + dk + dj], f[b + dk + dj + 1], fx)
    return blend(blend(c00, c10, fy), blend(c01, c11, fy), fz)


@wp.func
def stored_gradient(g: wp.array(dtype=wp.vec4), b: int) -> wp.vec3:
    """``D`` of voxel ``b`` of the gradient volume (the last three lanes of its ``(f, D)``).

    Parameters
    ----------
    g : wp.array(dtype=wp.vec4)
        The gradient volume (``kernels.gradient_volume``).
    b : int
        The voxel's flat index.
    """
    v = vec4_at(g, b)
    return wp.vec3(v[1], v[2], v[3])


@wp.func
def lerp_lanes(a: wp.vec4, b: wp.vec4, w: wp.vec4) -> wp.vec4:
    """``a + w (b - a)`` lane by lane: :func:`blend` on four lanes with their own weights.

    Parameters
    ----------
    a, b : wp.vec4
        The values at weight 0 and 1.
    w : wp.vec4
        The weight of ``b`` per lane.
    """
    return a + wp.cw_mul(w, b - a)
