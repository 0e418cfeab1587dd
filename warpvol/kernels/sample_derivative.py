"""A trilinear sample and its spatial derivative from one load of the cell's eight corners.

With the corner values ``f_abc`` (``a, b, c`` the +1 steps in ``i, j, k``) and the fractions
``(fx, fy, fz)`` of the sample in its cell, the trilinear interpolant is

.. math:: s = \\mathrm{blend}(\\mathrm{blend}(c_{00}, c_{10}, f_y), \\mathrm{blend}(c_{01}, c_{11}, f_y), f_z),
          \\quad c_{bc} = \\mathrm{blend}(f_{0bc}, f_{1bc}, f_x),

and its derivative along ``i`` is the same blend in ``y`` and ``z`` of the four edge differences
``f_{1bc} - f_{0bc}`` (likewise for ``j`` and ``k``). The adjoint of the ray caster needs both at
every sample (the value to re-march the ray, the derivative to move the sample with the camera):
reading the eight corners once for both saves the second load of eight, and lets the derivative
be worked out while the sample is read ahead of its adjoint. The value is ``sampling.sample_solid``
bit for bit; ``raycast_adjoint_kernel.voxel_adjoint`` takes its edge blends from
:func:`corners_value_derivative` too. :func:`corners_scatter` is the transpose of the value: it
adds ``dL/ds`` times the eight trilinear weights to the corners (the solid adjoint kernel's voxel
scatter, on the cell its read-ahead found). :func:`corners_prefetch` asks the cache for a cell's
corners (of the field or of a gradient buffer) a few samples early (a hint: no value changes).
"""

import warp as wp

from .sampling import VolumeParams, blend, lower_corner


@wp.func
def sample_solid_derivative(vol: VolumeParams, f: wp.array(dtype=float), p: wp.vec3) -> wp.vec4:
    """``(s, ds/di, ds/dj, ds/dk)`` of the trilinear sample at index ``p`` of a volume without invalid
    voxels (``vol.has_invalid == 0``): ``s`` is ``sampling.sample_solid(vol, f, p)`` bit for bit.

    Parameters
    ----------
    vol : VolumeParams
        The field and its placement; ``has_invalid == 0``.
    f : wp.array(dtype=float)
        ``vol.field_flat`` (a kernel argument of its own).
    p : wp.vec3
        Continuous voxel index ``(i, j, k)``, clamped to the grid.

    Returns
    -------
    wp.vec4
        The value and its derivative per voxel index (scalar units per voxel).
    """
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    dj = wp.max(vol.row_stride, 1)  # the max()es are no-ops that drop Warp's negative-index wrap
    dk = wp.max(vol.slice_stride, 1)
    b = wp.max(k0 * dk + j0 * dj + i0, 0)
    return corners_value_derivative(f, b, dj, dk, p[0] - float(i0), p[1] - float(j0), p[2] - float(k0))


@wp.func
def corners_value_derivative(f: wp.array(dtype=float), b: int, dj: int, dk: int, fx: float, fy: float,
                             fz: float) -> wp.vec4:
    """``(s, ds/di, ds/dj, ds/dk)`` of the cell with lower corner at flat index ``b`` of ``f``, at
    fractions ``(fx, fy, fz)``: one load of the eight corners, the value as ``sampling.trilinear_at``,
    the derivative as the edge blends of the module docstring.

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
    f000 = f[b]
    f100 = f[b + 1]
    f010 = f[b + dj]
    f110 = f[b + dj + 1]
    f001 = f[b + dk]
    f101 = f[b + dk + 1]
    f011 = f[b + dk + dj]
    f111 = f[b + dk + dj + 1]
    c00 = blend(f000, f100, fx)
    c10 = blend(f010, f110, fx)
    c01 = blend(f001, f101, fx)
    c11 = blend(f011, f111, fx)
    s = blend(blend(c00, c10, fy), blend(c01, c11, fy), fz)
    return wp.vec4(s,
                   blend(blend(f100 - f000, f110 - f010, fy), blend(f101 - f001, f111 - f011, fy), fz),
                   blend(blend(f010 - f000, f110 - f100, fx), blend(f011 - f001, f111 - f101, fx), fz),
                   blend(blend(f001 - f000, f101 - f100, fx), blend(f011 - f010, f111 - f110, fx), fy))


@wp.func
def corners_scatter(g: wp.array(dtype=float), b: int, di: int, dj: int, dk: int, fx: float, fy: float, fz: float,
                    g_s: float):
    """Add ``g_s`` times the trilinear weights of the cell with lower corner ``b`` at fractions
    ``(fx, fy, fz)`` to its eight corners in ``g`` (``raycast_adjoint_kernel.voxel_adjoint``'s scatter
    of a volume without invalid voxels, the same products and order).

    ``di`` is the flat step of +1 in ``i``, 1: passed at run time (``wp.min(vol.row_stride, 1)``)
    so that the compiler does not merge the two corners ``b`` and ``b + 1`` into one 8-byte
    load and store, which cannot take its data from the previous sample's 4-byte stores to the
    same voxels (a failed store forwarding whenever the ray moves to a neighbouring cell).

    Parameters
    ----------
    g : wp.array(dtype=float)
        The flat (C order) volume gradient (added to).
    b : int
        Flat index of the cell's lower corner (>= 0).
    di, dj, dk : int
        Flat-index steps of +1 in i (1), j and k.
    fx, fy, fz : float
        The sample's fractions in the cell, in [0, 1].
    g_s : float
        ``dL/ds`` of the sample.
    """
    gx = 1.0 - fx
    gy = 1.0 - fy
    gz = 1.0 - fz
    g[b] = g[b] + g_s * (gx * gy * gz)
    g[b + di] = g[b + di] + g_s * (fx * gy * gz)
    g[b + dj] = g[b + dj] + g_s * (gx * fy * gz)
    g[b + dj + di] = g[b + dj + di] + g_s * (fx * fy * gz)
    g[b + dk] = g[b + dk] + g_s * (gx * gy * fz)
    g[b + dk + di] = g[b + dk + di] + g_s * (fx * gy * fz)
    g[b + dk + dj] = g[b + dk + dj] + g_s * (gx * fy * fz)
    g[b + dk + dj + di] = g[b + dk + dj + di] + g_s * (fx * fy * fz)


@wp.func_native("""
#if !defined(__CUDA_ARCH__)  // a CPU cache hint; on CUDA the function does nothing
typedef unsigned long long address;  // integer arithmetic: a guessed b may point off the array
const address base = (address)a.data;
__builtin_prefetch((const void*)(base + sizeof(float) * (address)(long long)b));
__builtin_prefetch((const void*)(base + sizeof(float) * (address)(long long)(b + dj)));
__builtin_prefetch((const void*)(base + sizeof(float) * (address)(long long)(b + dk)));
__builtin_prefetch((const void*)(base + sizeof(float) * (address)(long long)(b + dj + dk)));
#endif
""")
def corners_prefetch(a: wp.array(dtype=float), b: int, dj: int, dk: int):
    """Prefetch the four cache lines of the cell with lower corner ``b`` of ``a`` (rows ``b``,
    ``b + dj``, ``b + dk``, ``b + dj + dk``; a ``+1`` corner shares its row's line but at a line's
    end): the field a sample will read, or a gradient buffer :func:`corners_scatter` will add to.

    A hint only (``prefetcht0`` on x86): nothing is read into a value or written, and an address off
    the array (a guessed ``b``) neither faults nor changes anything, so results are the same bits.
    Compiled for CUDA (``__CUDA_ARCH__``) the body is empty: GPU caches are not steered this way.

    Parameters
    ----------
    a : wp.array(dtype=float)
        A flat (C order) volume-sized array.
    b : int
        Flat index of the cell's lower corner (any value).
    dj, dk : int
        Flat-index steps of +1 in j and k.
    """
    ...
