"""Reconstruction of the scalar field between voxels, with NaN voxels as "no material".

With validity ``v_i`` (1 for a finite voxel, 0 for NaN / Inf) and filter weights ``w_i``, a sample
carries the material fraction ``m = sum w_i v_i`` and the value ``s = sum w_i v_i s_i / m``
(``docs/integrator.md``). Extinction is later scaled by ``m``, so NaN regions fade out smoothly and
never produce a NaN pixel. Positions are continuous voxel indices ``p = (i, j, k)`` clamped to
``[0, n-1]``; arrays are indexed ``[k, j, i]`` (docs/conventions.md, "Axes"). ``VolumeParams`` and
the index arithmetic every sampler shares live in ``kernels.volume_index`` (exported here too).
"""

import warp as wp

from .constants import GRADIENT_CACHED, GRADIENT_CENTRAL, GRADIENT_FORWARD, GRADIENT_INTERPOLATED, INTERP_LABELS, INTERP_NEAREST, INTERP_TRILINEAR
# re-exported: their home before session 14
from .volume_index import (VolumeParams, blend, index_on_ray, lerp_lanes, lower_corner,  # noqa: F401
                           stored_gradient, trilinear_at, world_to_index)  # noqa: F401


@wp.func
def sample_corner(vol: VolumeParams, p: wp.vec3, interpolation: int) -> wp.vec3i:
    """The voxel a sample at index ``p`` is anchored to: the nearest voxel, or the lower corner of
    its trilinear cell (the sample reads that voxel and, for trilinear, the next one per axis).

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec3i
        The voxel ``(i, j, k)``.
    """
    if interpolation == INTERP_NEAREST:
        return wp.vec3i(wp.min(int(p[0] + 0.5), int(vol.max_index[0])),
                        wp.min(int(p[1] + 0.5), int(vol.max_index[1])),
                        wp.min(int(p[2] + 0.5), int(vol.max_index[2])))
    return wp.vec3i(lower_corner(p[0], vol.max_index[0]), lower_corner(p[1], vol.max_index[1]),
                    lower_corner(p[2], vol.max_index[2]))


@wp.func
def sample_scalar(vol: VolumeParams, p: wp.vec3, interpolation: int) -> wp.vec2:
    """``(s, m)``: reconstructed scalar and material fraction at voxel index ``p``.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid (``world_to_index``).
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec2
        ``(s, m)``; ``(0, 0)`` where every voxel of the cell is invalid.
    """
    return sample_scalar_in(vol, vol.field_flat, p, interpolation)


@wp.func
def sample_scalar_in(vol: VolumeParams, f: wp.array(dtype=float), p: wp.vec3, interpolation: int) -> wp.vec2:
    """``sample_scalar`` reading the trilinear corners from ``f``, the memory of ``vol.field_flat``
    (the same value bit for bit). A kernel that takes the field as an array argument of its own
    passes it here. Warp's CPU code multiplies each index by the array's stride, read at run time,
    for an argument as for a struct member (objdump, session 11); an array built in the kernel on the
    address (``slicing3d_solid_kernel``) has a stride the compiler knows.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    f : wp.array(dtype=float)
        ``vol.field_flat`` (the same array).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid (``world_to_index``).
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec2
        ``(s, m)``; ``(0, 0)`` where every voxel of the cell is invalid.
    """
    corner = sample_corner(vol, p, interpolation)
    i0 = corner[0]
    j0 = corner[1]
    k0 = corner[2]
    if interpolation == INTERP_NEAREST:
        m = float(1.0)
        if vol.has_invalid != 0:
            m = vol.valid[k0, j0, i0]
        return wp.vec2(vol.field[k0, j0, i0], m)

    fx = p[0] - float(i0)
    fy = p[1] - float(j0)
    fz = p[2] - float(k0)
    # One flat index for the cell's lower corner, the other seven at positive offsets. The max()es
    # are no-ops, but tell the compiler every index is >= 0, so it drops Warp's negative-index
    # wrap from each of the eight loads.
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    b = wp.max(k0 * dk + j0 * dj + i0, 0)
    if vol.has_invalid == 0:
        return wp.vec2(trilinear_at(f, b, dj, dk, fx, fy, fz), 1.0)
    # Drop invalid voxels and renormalise by the material fraction
    v = vol.valid_flat
    gx = 1.0 - fx
    gy = 1.0 - fy
    gz = 1.0 - fz
    w000 = gx * gy * gz * v[b]
    w100 = fx * gy * gz * v[b + 1]
    w010 = gx * fy * gz * v[b + dj]
    w110 = fx * fy * gz * v[b + dj + 1]
    w001 = gx * gy * fz * v[b + dk]
    w101 = fx * gy * fz * v[b + dk + 1]
    w011 = gx * fy * fz * v[b + dk + dj]
    w111 = fx * fy * fz * v[b + dk + dj + 1]
    s = (w000 * f[b] + w100 * f[b + 1] + w010 * f[b + dj] + w110 * f[b + dj + 1] + w001 * f[b + dk]
         + w101 * f[b + dk + 1] + w011 * f[b + dk + dj] + w111 * f[b + dk + dj + 1])
    m = w000 + w100 + w010 + w110 + w001 + w101 + w011 + w111
    if m > 0.0:
        return wp.vec2(s / m, m)
    return wp.vec2(0.0, 0.0)


@wp.func
def sample_solid(vol: VolumeParams, f: wp.array(dtype=float), p: wp.vec3) -> float:
    """``sample_scalar_in(vol, f, p, INTERP_TRILINEAR)[0]`` of a volume without invalid voxels
    (``vol.has_invalid == 0``, where ``m`` is exactly 1), bit for bit, without the branches on the
    interpolation and the validity (a kernel tests them once per ray).

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement; ``has_invalid == 0``.
    f : wp.array(dtype=float)
        ``vol.field_flat``.
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.
    """
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    return trilinear_at(f, wp.max(k0 * dk + j0 * dj + i0, 0), dj, dk, p[0] - float(i0), p[1] - float(j0),
                        p[2] - float(k0))


@wp.func
def sample_label(vol: VolumeParams, p: wp.vec3) -> wp.vec2:
    """``(label, 1)``: the label with the largest trilinear indicator weight at voxel index ``p``.

    Smooth label boundaries without interpolating IDs: with trilinear weights ``w_i`` of the 8 cell
    corners holding labels ``L_i``, label ``L`` has the indicator weight ``W(L) = sum_{L_i = L} w_i``
    (its indicator function ``[L_i = L]`` interpolated trilinearly) and the sample takes
    ``argmax_L W(L)``; a tie goes to the lower label. The winner is always a corner's own label.

    Parameters
    ----------
    vol : VolumeParams
        A labels volume (integer IDs, stored exactly as float32; no invalid voxels).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.

    Returns
    -------
    wp.vec2
        ``(label, 1)``.
    """
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    fx = p[0] - float(i0)
    fy = p[1] - float(j0)
    fz = p[2] - float(k0)
    best = float(0.0)
    best_w = float(-1.0)
    for a in range(8):
        di = a % 2
        dj = (a // 2) % 2
        dk = a // 4
        la = vol.field[k0 + dk, j0 + dj, i0 + di]
        # W(la): the weights of every corner holding la (corners before a with la were counted)
        w = float(0.0)
        for b in range(8):
            ei = b % 2
            ej = (b // 2) % 2
            ek = b // 4
            if vol.field[k0 + ek, j0 + ej, i0 + ei] == la:
                wx = 1.0 - fx
                if ei == 1:
                    wx = fx
                wy = 1.0 - fy
                if ej == 1:
                    wy = fy
                wz = 1.0 - fz
                if ek == 1:
                    wz = fz
                w += wx * wy * wz
        if w > best_w or (w == best_w and la < best):
            best = la
            best_w = w
    return wp.vec2(best, 1.0)


@wp.func
def sample_field(vol: VolumeParams, p: wp.vec3, interpolation: int) -> wp.vec2:
    """``sample_scalar``, or ``sample_label`` for ``INTERP_LABELS`` (a labels volume, trilinear).

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement.
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.
    interpolation : int
        ``INTERP_TRILINEAR``, ``INTERP_NEAREST`` or ``INTERP_LABELS``.

    Returns
    -------
    wp.vec2
        ``(s, m)``.
    """
    if interpolation == INTERP_LABELS:
        return sample_label(vol, p)
    return sample_scalar(vol, p, interpolation)


@wp.func
def sample_classified(vol: VolumeParams, p: wp.vec3, interpolation: int) -> wp.vec4:
    """Pre-classified premultiplied ``(r a, g a, b a, a)`` interpolated at voxel index ``p``.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
        ``vol.classified`` holds the classified voxels.
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).
    """
    c = vol.classified
    corner = sample_corner(vol, p, interpolation)
    i0 = corner[0]
    j0 = corner[1]
    k0 = corner[2]
    if interpolation == INTERP_NEAREST:
        return c[k0, j0, i0]
    fx = p[0] - float(i0)
    fy = p[1] - float(j0)
    fz = p[2] - float(k0)
    c00 = wp.lerp(c[k0, j0, i0], c[k0, j0, i0 + 1], fx)
    c10 = wp.lerp(c[k0, j0 + 1, i0], c[k0, j0 + 1, i0 + 1], fx)
    c01 = wp.lerp(c[k0 + 1, j0, i0], c[k0 + 1, j0, i0 + 1], fx)
    c11 = wp.lerp(c[k0 + 1, j0 + 1, i0], c[k0 + 1, j0 + 1, i0 + 1], fx)
    return wp.lerp(wp.lerp(c00, c10, fy), wp.lerp(c01, c11, fy), fz)


@wp.func
def sample_world(vol: VolumeParams, x: wp.vec3, interpolation: int) -> wp.vec2:
    """``sample_scalar`` at world point ``x``.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    x : wp.vec3
        A world point (clamped to the box).
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec2
        ``(s, m)`` as ``sample_scalar``.
    """
    return sample_scalar(vol, world_to_index(vol, x), interpolation)


@wp.func
def cell_differences(f: wp.array(dtype=float), b: int, step: int, down: int, up: int, inv_2d: float) -> wp.vec2:
    """``D`` along one axis at the two cell corners ``b`` and ``b + step``: ``(f[b + step] - f[b + down])``
    and ``(f[b + up] - f[b])``, each times ``1 / (2 d)`` (``down`` is ``-step`` or 0, ``up`` is ``2 step``
    or ``step`` at the grid's ends: the neighbours clamped). Four loads, two shared with the cell.

    Parameters
    ----------
    f : wp.array(dtype=float)
        The field, C order.
    b : int
        The lower corner's flat index.
    step : int
        The axis's flat-index step.
    down, up : int
        The clamped offsets of the neighbours below the lower and above the upper corner.
    inv_2d : float
        ``0.5 / d`` (``0.5 * vol.inv_spacing``: the gradient volume's factor, bit for bit).
    """
    lo = f[b]
    hi = f[b + step]
    return wp.vec2((hi - f[wp.max(b + down, 0)]) * inv_2d, (f[wp.max(b + up, 0)] - lo) * inv_2d)


@wp.func
def gradient_interpolated(vol: VolumeParams, p: wp.vec3, interpolation: int) -> wp.vec3:
    """Central differences of the reconstructed field, interpolated from per-voxel differences.

    With ``D_a[v] = (f[v + e_a] - f[v - e_a]) (0.5 / d_a)`` per voxel, neighbours clamped to the grid:
    for trilinear reconstruction the central difference of one voxel,
    ``(f(p + e_a) - f(p - e_a)) / (2 d_a)``, moves the sample's cell by one voxel at the same
    weights, so it *is* the trilinear interpolation of ``D_a`` over the sample's cell, border
    clamping included (a clamped ``f(p + e_a)`` reads ``f[n-1]`` at every weight, as ``D_a[n-1]``
    does). Nearest reconstruction reads ``D`` at the nearest voxel. ``D`` comes from the gradient
    volume ``vol.gradients`` (``kernels.gradient_volume``; 8 ``vec3`` loads, the VTK route) or, where
    that is the 1-element dummy, from the cell's corners and their 24 neighbours (32 loads instead of
    the 48 of six trilinear samples); both give the same bits. The result differs from
    ``gradient(..., GRADIENT_CENTRAL)`` by float32 rounding only.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (no invalid voxels); ``vol.gradients`` the gradient volume or a dummy.
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid (``world_to_index``).
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec3
        The gradient in scalar units per world unit, world ``(x, y, z)`` order.
    """
    corner = sample_corner(vol, p, interpolation)
    i0 = corner[0]
    j0 = corner[1]
    k0 = corner[2]
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    b = wp.max(k0 * dk + j0 * dj + i0, 0)
    g = vol.gradients
    stored = g.shape[0] > 1
    if interpolation != INTERP_TRILINEAR:
        if stored:
            return stored_gradient(g, b)
        f0 = vol.field_flat
        xn = (f0[wp.max(b + wp.min(int(vol.max_index[0]) - i0, 1), 0)] - f0[wp.max(b - wp.min(i0, 1), 0)])
        yn = (f0[wp.max(b + wp.min(int(vol.max_index[1]) - j0, 1) * dj, 0)] - f0[wp.max(b - wp.min(j0, 1) * dj, 0)])
        zn = (f0[wp.max(b + wp.min(int(vol.max_index[2]) - k0, 1) * dk, 0)] - f0[wp.max(b - wp.min(k0, 1) * dk, 0)])
        return wp.vec3(xn * (0.5 * vol.inv_spacing[0]), yn * (0.5 * vol.inv_spacing[1]),
                       zn * (0.5 * vol.inv_spacing[2]))
    g000 = wp.vec3()
    g100 = wp.vec3()
    g010 = wp.vec3()
    g110 = wp.vec3()
    g001 = wp.vec3()
    g101 = wp.vec3()
    g011 = wp.vec3()
    g111 = wp.vec3()
    if stored:
        g000 = stored_gradient(g, b)
        g100 = stored_gradient(g, b + 1)
        g010 = stored_gradient(g, b + dj)
        g110 = stored_gradient(g, b + dj + 1)
        g001 = stored_gradient(g, b + dk)
        g101 = stored_gradient(g, b + dk + 1)
        g011 = stored_gradient(g, b + dk + dj)
        g111 = stored_gradient(g, b + dk + dj + 1)
    else:
        # The cell's 8 corners plus their 24 outer neighbours, 2 per corner row along each axis
        f = vol.field_flat
        xd = -wp.min(i0, 1)
        yd = -wp.min(j0, 1) * dj
        zd = -wp.min(k0, 1) * dk
        xu = 1 + wp.min(int(vol.max_index[0]) - 1 - i0, 1)
        yu = (1 + wp.min(int(vol.max_index[1]) - 1 - j0, 1)) * dj
        zu = (1 + wp.min(int(vol.max_index[2]) - 1 - k0, 1)) * dk
        sx = 0.5 * vol.inv_spacing[0]
        sy = 0.5 * vol.inv_spacing[1]
        sz = 0.5 * vol.inv_spacing[2]
        x00 = cell_differences(f, b, 1, xd, xu, sx)
        x10 = cell_differences(f, b + dj, 1, xd, xu, sx)
        x01 = cell_differences(f, b + dk, 1, xd, xu, sx)
        x11 = cell_differences(f, b + dk + dj, 1, xd, xu, sx)
        y00 = cell_differences(f, b, dj, yd, yu, sy)
        y10 = cell_differences(f, b + 1, dj, yd, yu, sy)
        y01 = cell_differences(f, b + dk, dj, yd, yu, sy)
        y11 = cell_differences(f, b + dk + 1, dj, yd, yu, sy)
        z00 = cell_differences(f, b, dk, zd, zu, sz)
        z10 = cell_differences(f, b + 1, dk, zd, zu, sz)
        z01 = cell_differences(f, b + dj, dk, zd, zu, sz)
        z11 = cell_differences(f, b + dj + 1, dk, zd, zu, sz)
        g000 = wp.vec3(x00[0], y00[0], z00[0])
        g100 = wp.vec3(x00[1], y10[0], z10[0])
        g010 = wp.vec3(x10[0], y00[1], z01[0])
        g110 = wp.vec3(x10[1], y10[1], z11[0])
        g001 = wp.vec3(x01[0], y01[0], z00[1])
        g101 = wp.vec3(x01[1], y11[0], z10[1])
        g011 = wp.vec3(x11[0], y01[1], z01[1])
        g111 = wp.vec3(x11[1], y11[1], z11[1])
    fx = p[0] - float(i0)
    fy = p[1] - float(j0)
    fz = p[2] - float(k0)
    c00 = g000 + fx * (g100 - g000)
    c10 = g010 + fx * (g110 - g010)
    c01 = g001 + fx * (g101 - g001)
    c11 = g011 + fx * (g111 - g011)
    c0 = c00 + fy * (c10 - c00)
    c1 = c01 + fy * (c11 - c01)
    return c0 + fz * (c1 - c0)


@wp.func
def gradient(vol: VolumeParams, x: wp.vec3, interpolation: int, scheme: int) -> wp.vec3:
    """World-space gradient of the reconstructed field by finite differences of one voxel.

    central: ``(f(x + d e_a) - f(x - d e_a)) / (2 d)``; forward: ``(f(x + d e_a) - f(x)) / d``,
    with ``d`` the spacing along axis ``a``. Offsets are clamped to the box, as the lecture's
    voxel-difference formulas are at the border. interpolated and cached: the same central
    differences, evaluated as :func:`gradient_interpolated` (equal in exact arithmetic); a volume
    with invalid voxels or a labels volume takes the central differences here.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement (``warpvol.renderers.scene_params.volume_params``).
    x : wp.vec3
        The world point.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).
    scheme : int
        ``GRADIENT_CENTRAL``, ``GRADIENT_FORWARD``, ``GRADIENT_INTERPOLATED`` or ``GRADIENT_CACHED``
        (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec3
        The gradient in scalar units per world unit, world ``(x, y, z)`` order.
    """
    if (scheme == GRADIENT_CACHED or scheme == GRADIENT_INTERPOLATED) and vol.has_invalid == 0 \
            and interpolation != INTERP_LABELS:
        return gradient_interpolated(vol, world_to_index(vol, x), interpolation)
    g = wp.vec3(0.0, 0.0, 0.0)
    f0 = float(0.0)
    if scheme == GRADIENT_FORWARD:
        f0 = sample_world(vol, x, interpolation)[0]
    for a in range(3):
        e = wp.vec3(0.0, 0.0, 0.0)
        e[a] = vol.spacing[a]
        fp = sample_world(vol, x + e, interpolation)[0]
        if scheme != GRADIENT_FORWARD:
            fm = sample_world(vol, x - e, interpolation)[0]
            g[a] = (fp - fm) / (2.0 * vol.spacing[a])
        else:
            g[a] = (fp - f0) / vol.spacing[a]
    return g


@wp.func
def axis_index(vol: VolumeParams, v: float, axis: int) -> float:
    """One component of :func:`world_to_index`: ``clamp((v - origin[a]) / d_a, 0, n_a - 1)``.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement.
    v : float
        The world coordinate along ``axis``.
    axis : int
        0, 1 or 2 (world x, y, z).
    """
    return wp.clamp((v - vol.origin[axis]) * vol.inv_spacing[axis], 0.0, vol.max_index[axis])


@wp.func
def gradient_central(vol: VolumeParams, x: wp.vec3, interpolation: int) -> wp.vec3:
    """``gradient(vol, x, interpolation, GRADIENT_CENTRAL)`` bit for bit, with 12 index conversions
    instead of 18 and no branches on the scheme.

    The six samples ``x +- d_a e_a`` move one coordinate each; the other two are those of ``x``, as
    ``x[c] + 0.0`` for the ``+`` samples and ``x[c] - 0.0`` for the ``-`` ones (the operations of
    ``x +- e``, so even a ``-0.0`` maps as there), converted once per sign instead of once per sample.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement.
    x : wp.vec3
        The world point.
    interpolation : int
        ``INTERP_TRILINEAR``, ``INTERP_NEAREST`` (or ``INTERP_LABELS``, as ``gradient`` reads it).

    Returns
    -------
    wp.vec3
        The gradient in scalar units per world unit, world ``(x, y, z)`` order.
    """
    d = vol.spacing
    px = axis_index(vol, x[0] + 0.0, 0)
    py = axis_index(vol, x[1] + 0.0, 1)
    pz = axis_index(vol, x[2] + 0.0, 2)
    mx = axis_index(vol, x[0] - 0.0, 0)
    my = axis_index(vol, x[1] - 0.0, 1)
    mz = axis_index(vol, x[2] - 0.0, 2)
    fxp = sample_scalar(vol, wp.vec3(axis_index(vol, x[0] + d[0], 0), py, pz), interpolation)[0]
    fxm = sample_scalar(vol, wp.vec3(axis_index(vol, x[0] - d[0], 0), my, mz), interpolation)[0]
    fyp = sample_scalar(vol, wp.vec3(px, axis_index(vol, x[1] + d[1], 1), pz), interpolation)[0]
    fym = sample_scalar(vol, wp.vec3(mx, axis_index(vol, x[1] - d[1], 1), mz), interpolation)[0]
    fzp = sample_scalar(vol, wp.vec3(px, py, axis_index(vol, x[2] + d[2], 2)), interpolation)[0]
    fzm = sample_scalar(vol, wp.vec3(mx, my, axis_index(vol, x[2] - d[2], 2)), interpolation)[0]
    return wp.vec3((fxp - fxm) / (2.0 * d[0]), (fyp - fym) / (2.0 * d[1]), (fzp - fzm) / (2.0 * d[2]))


@wp.func
def shading_gradient(vol: VolumeParams, x: wp.vec3, interpolation: int, scheme: int) -> wp.vec3:
    """:func:`gradient`, with ``GRADIENT_CENTRAL`` through :func:`gradient_central` (the same bits).

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement.
    x : wp.vec3
        The world point.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST``.
    scheme : int
        A ``GRADIENT_*`` constant.
    """
    if scheme == GRADIENT_CENTRAL:
        return gradient_central(vol, x, interpolation)
    return gradient(vol, x, interpolation, scheme)
