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
:func:`prefetch_packed_four` asks the CPU's caches for the corner rows of four samples a few samples
ahead (a hint: no value changes).
"""

import warp as wp

from .flat_loads import vec4_at
from .lane_snippets import prefetch_four_snippet
from .volume_index import VolumeParams, lerp_lanes, lower_corner, stored_gradient, trilinear_at

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def sample_packed(vol: VolumeParams, g: wp.array(dtype=wp.vec4), p: wp.vec3, q: wp.vec3) -> wp.vec4:
    """``(s, grad f)``: the trilinear sample at index ``p`` and the interpolated central differences at
    index ``q``, from one set of 8 loads of the gradient volume's ``(f, D)`` where both lie in one cell.

    ``p`` is the sample's index on the ray and ``q`` the index of its world point (they differ by
    rounding); lane 0 blends ``f`` with ``p``'s weights, lanes 1-3 blend ``D`` with ``q``'s, in the
    operations of ``sampling.sample_scalar`` and ``sampling.gradient_interpolated`` (``a + w (b - a)``, x, then y,
    then z): the same bits as those two, whose cases for this volume run instead where the cells
    differ (:func:`sample_packed_split`). ``g`` is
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
        return sample_packed_split(vol, g, p, q)
    fi = float(i0)
    fj = float(j0)
    fk = float(k0)
    wx = wp.vec4(p[0] - fi, q[0] - fi, q[0] - fi, q[0] - fi)
    wy = wp.vec4(p[1] - fj, q[1] - fj, q[1] - fj, q[1] - fj)
    wz = wp.vec4(p[2] - fk, q[2] - fk, q[2] - fk, q[2] - fk)
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    b = wp.max(k0 * dk + j0 * dj + i0, 0)
    c00 = lerp_lanes(vec4_at(g, b), vec4_at(g, b + 1), wx)
    c10 = lerp_lanes(vec4_at(g, b + dj), vec4_at(g, b + dj + 1), wx)
    c01 = lerp_lanes(vec4_at(g, b + dk), vec4_at(g, b + dk + 1), wx)
    c11 = lerp_lanes(vec4_at(g, b + dk + dj), vec4_at(g, b + dk + dj + 1), wx)
    return lerp_lanes(lerp_lanes(c00, c10, wy), lerp_lanes(c01, c11, wy), wz)


@wp.func
def sample_packed_split(vol: VolumeParams, g: wp.array(dtype=wp.vec4), p: wp.vec3, q: wp.vec3) -> wp.vec4:
    """:func:`sample_packed` where ``p`` and ``q`` lie in different cells: the trilinear sample at
    ``p`` (``sampling.sample_scalar``) and the interpolated stored ``D`` at ``q``
    (``sampling.gradient_interpolated``), as those two evaluate them on a volume without invalid
    voxels that has its gradient volume: the same operations in the same order, their other cases
    (nearest, invalid voxels, no gradient volume) left out, so a kernel module that samples only
    through the gradient volume compiles neither general function (``renderers.raycast_shaded_packed_kernel``).

    Parameters
    ----------
    vol : VolumeParams
        The field (no invalid voxels) with its gradient volume.
    g : wp.array(dtype=wp.vec4)
        ``vol.gradients`` (the same array).
    p, q : wp.vec3
        Continuous voxel indices, clamped to the grid: the sample's and the gradient's.

    Returns
    -------
    wp.vec4
        ``(s, g_x, g_y, g_z)``.
    """
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    s = trilinear_at(vol.field_flat, wp.max(k0 * dk + j0 * dj + i0, 0), dj, dk, p[0] - float(i0), p[1] - float(j0),
                     p[2] - float(k0))
    i1 = lower_corner(q[0], vol.max_index[0])
    j1 = lower_corner(q[1], vol.max_index[1])
    k1 = lower_corner(q[2], vol.max_index[2])
    b = wp.max(k1 * dk + j1 * dj + i1, 0)
    g000 = stored_gradient(g, b)
    g100 = stored_gradient(g, b + 1)
    g010 = stored_gradient(g, b + dj)
    g110 = stored_gradient(g, b + dj + 1)
    g001 = stored_gradient(g, b + dk)
    g101 = stored_gradient(g, b + dk + 1)
    g011 = stored_gradient(g, b + dk + dj)
    g111 = stored_gradient(g, b + dk + dj + 1)
    fx = q[0] - float(i1)
    fy = q[1] - float(j1)
    fz = q[2] - float(k1)
    c00 = g000 + fx * (g100 - g000)
    c10 = g010 + fx * (g110 - g010)
    c01 = g001 + fx * (g101 - g001)
    c11 = g011 + fx * (g111 - g011)
    c0 = c00 + fy * (c10 - c00)
    c1 = c01 + fy * (c11 - c01)
    d = c0 + fz * (c1 - c0)
    return wp.vec4(s, d[0], d[1], d[2])


@wp.func_native(prefetch_four_snippet("g", 16))  # (f, D): 16 bytes a voxel
def prefetch_packed_four(g: wp.array(dtype=wp.vec4), index_origin: wp.vec3, index_direction: wp.vec3, t: wp.vec4,
                         dj: int, dk: int):
    """Ask the CPU's caches for the corner rows :func:`sample_packed` will read at the four ray
    parameters of ``t``: ``prefetcht0`` of each point's four rows of ``(f, D)``
    (``sampling_interior.prefetch_interior_four`` for the gradient volume). A hint only: nothing is
    read into a value, an address off the array neither faults nor changes anything, so results are
    the same bits. Compiled for CUDA the body is empty.

    Parameters
    ----------
    g : wp.array(dtype=wp.vec4)
        ``vol.gradients`` (contiguous, C order).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters (any: a guess ahead of the samples taken).
    dj, dk : int
        ``max(vol.row_stride, 1)`` and ``max(vol.slice_stride, 1)``.
    """
    ...
