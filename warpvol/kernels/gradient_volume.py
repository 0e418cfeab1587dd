"""The per-voxel gradient volume of ``gradient="cached"`` (the VTK route: gradients once per volume).

``D_a[v] = (f[v + e_a] - f[v - e_a]) / (2 d_a)`` at every voxel ``v`` (as ``(f+ - f-) (0.5 / d_a)``),
neighbours clamped to the grid, stored with the voxel's own value as one ``vec4`` ``(f, D_x, D_y, D_z)``
(16 bytes) per voxel in C order; ``sampling.gradient_interpolated`` interpolates ``D`` at the samples,
which equals the central differences of the trilinear reconstruction in exact arithmetic (its
docstring has the argument). The value beside it lets the shaded kernel reconstruct the sample and
its gradient from the same 8 loads, four lanes at once (:func:`sample_packed`). The kernel that
builds the volume, ``voxel_central_gradient_kernel``, is compiled with the kernel that reads it
in every sample (``renderers.raycast_shaded_packed_kernel``): the default shaded render, whose
``"central"`` reads the volume (``renderers.gradient_cache``), then loads one module (the command
line's shipped object).
"""

import warp as wp

from .constants import INTERP_TRILINEAR
from .sampling import VolumeParams, gradient_interpolated, lerp_lanes, lower_corner, sample_scalar

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def sample_packed(vol: VolumeParams, g: wp.array(dtype=wp.vec4), p: wp.vec3, q: wp.vec3) -> wp.vec4:
    """``(s, grad f)``: the trilinear sample at index ``p`` and the interpolated central differences at
    index ``q``, from one set of 8 loads of the gradient volume's ``(f, D)`` where both lie in one cell.

    ``p`` is the sample's index on the ray and ``q`` the index of its world point (they differ by
    rounding); lane 0 blends ``f`` with ``p``'s weights, lanes 1-3 blend ``D`` with ``q``'s, in the
    operations of ``sampling.sample_scalar`` and ``sampling.gradient_interpolated`` (``a + w (b - a)``, x, then y,
    then z): the same bits as those two, which run instead where the cells differ. ``g`` is
    ``vol.gradients`` passed as a kernel argument of its own, so its loads get Warp's compile-time
    element stride (a struct's array keeps its stride in memory, a multiply per load; as
    ``sampling.sample_scalar_in``).

    Parameters
    ----------
    vol : VolumeParams
        The field (no invalid voxels) with its gradient volume ``vol.gradients`` (not the dummy).
    g : wp.array(dtype=wp.vec4)
        ``vol.gradients`` (the same array).
    p, q : wp.vec3
        Continuous voxel indices, clamped to the grid: the sample's and the gradient's.

    Returns
    -------
    wp.vec4
        ``(s, g_x, g_y, g_z)``.
    """
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    if i0 != lower_corner(q[0], vol.max_index[0]) or j0 != lower_corner(q[1], vol.max_index[1]) \
            or k0 != lower_corner(q[2], vol.max_index[2]):
        d = gradient_interpolated(vol, q, INTERP_TRILINEAR)
        return wp.vec4(sample_scalar(vol, p, INTERP_TRILINEAR)[0], d[0], d[1], d[2])
    fi = float(i0)
    fj = float(j0)
    fk = float(k0)
    wx = wp.vec4(p[0] - fi, q[0] - fi, q[0] - fi, q[0] - fi)
    wy = wp.vec4(p[1] - fj, q[1] - fj, q[1] - fj, q[1] - fj)
    wz = wp.vec4(p[2] - fk, q[2] - fk, q[2] - fk, q[2] - fk)
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    b = wp.max(k0 * dk + j0 * dj + i0, 0)
    c00 = lerp_lanes(g[b], g[b + 1], wx)
    c10 = lerp_lanes(g[b + dj], g[b + dj + 1], wx)
    c01 = lerp_lanes(g[b + dk], g[b + dk + 1], wx)
    c11 = lerp_lanes(g[b + dk + dj], g[b + dk + dj + 1], wx)
    return lerp_lanes(lerp_lanes(c00, c10, wy), lerp_lanes(c01, c11, wy), wz)
