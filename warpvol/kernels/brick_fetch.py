"""The bricked copy of the field read by the composite kernel's solid loops: its layout, its build
kernel and its trilinear fetch (``renderers.field_bricks`` builds and caches it).

Layout: the cells ``[0, n_a - 2]`` of each axis go in bricks of ``8`` cells (``nb_a = ceil((n_a - 1) / 8)``
bricks per axis), and each brick stores the ``9^3`` voxels its cells need (a one-voxel apron on
the upper faces, shared with the next brick), x fastest, then y, then z; bricks follow each other
x fastest. The corner voxel ``(i, j, k)`` of cell ``(i, j, k)`` is at

.. math:: b = (k \\gg 3) B_z + (j \\gg 3) B_y + (i \\gg 3) \\cdot 729 + (k \\,\\&\\, 7) \\cdot 81 + (j \\,\\&\\, 7) \\cdot 9
          + (i \\,\\&\\, 7), \\qquad B_y = 729\\, nb_x, \\; B_z = 729\\, nb_x nb_y,

and its seven other corners at ``b + 1, b + 9, b + 10, b + 81, ...``: all eight in one brick, so
``sampling.trilinear_at(bricks, b, 9, 81, ...)`` reads the same eight floats as
``trilinear_at(field_flat, k nx ny + j nx + i, nx, nx ny, ...)`` and blends them in the same order:
the same sample bit for bit (voxels past the grid in the last bricks are never read; the build
writes the nearest voxel there). A cell's eight corners span 364 bytes (2-4 cache lines, against
4-8 rows of the C-order field), and a brick is 2916 bytes (46 lines).
"""

import warp as wp

from .sampling import VolumeParams, lower_corner, trilinear_at

wp.set_module_options({"enable_backward": False})

#: Cells per brick edge (``1 << 3``)
BRICK_CELLS = 8
#: Voxels per brick edge (the cells and a one-voxel apron)
BRICK_EDGE = 9
#: Floats per brick
BRICK_VOXELS = 729


@wp.struct
class BrickParams:
    """Where the bricks of the bricked field start (``renderers.field_bricks.brick_params``)."""

    by: int  # flat step of +1 brick in y: 729 nb_x
    bz: int  # flat step of +1 brick in z: 729 nb_x nb_y


@wp.func
def brick_corner(bp: BrickParams, i0: int, j0: int, k0: int) -> int:
    """Flat index in the bricked field of cell ``(i0, j0, k0)``'s lower corner (module docstring).

    Parameters
    ----------
    bp : BrickParams
        The bricks' strides.
    i0, j0, k0 : int
        The cell, ``0 <= i0 <= n_x - 2`` and so on.
    """
    return ((k0 >> 3) * bp.bz + (j0 >> 3) * bp.by + (i0 >> 3) * 729 + (k0 & 7) * 81 + (j0 & 7) * 9
            + (i0 & 7))


@wp.func
def trilinear_bricked(bricks: wp.array(dtype=float), bp: BrickParams, i0: int, j0: int, k0: int, fx: float,
                      fy: float, fz: float) -> float:
    """``sampling.trilinear_at`` of cell ``(i0, j0, k0)`` at fractions ``(fx, fy, fz)``, read from the
    bricked field: the same corner values in the same blends, so the same float bit for bit.

    Parameters
    ----------
    bricks : wp.array(dtype=float)
        The bricked field (``renderers.field_bricks.bricked_field``).
    bp : BrickParams
        Its strides.
    i0, j0, k0 : int
        The cell (its lower corner), inside the grid's cells.
    fx, fy, fz : float
        The fractions in the cell.
    """
    # max: no clamp (the index is >= 0), but it drops Warp's negative-index wrap from the eight loads
    return trilinear_at(bricks, wp.max(brick_corner(bp, i0, j0, k0), 0), 9, 81, fx, fy, fz)


@wp.func
def sample_interior_bricked(bricks: wp.array(dtype=float), bp: BrickParams, p: wp.vec3) -> float:
    """``sampling_interior.sample_interior`` at ``p`` read from the bricked field (the same bits).

    Parameters
    ----------
    bricks : wp.array(dtype=float)
        The bricked field.
    bp : BrickParams
        Its strides.
    p : wp.vec3
        Continuous voxel index that ``sampling_interior.point_interior`` accepts.
    """
    i0 = int(p[0])
    j0 = int(p[1])
    k0 = int(p[2])
    return trilinear_bricked(bricks, bp, i0, j0, k0, p[0] - float(i0), p[1] - float(j0), p[2] - float(k0))


@wp.func
def sample_solid_bricked(vol: VolumeParams, bricks: wp.array(dtype=float), bp: BrickParams, p: wp.vec3) -> float:
    """``sampling.sample_solid`` at ``p`` read from the bricked field (the same corner, fractions and
    blends: the same bits).

    Parameters
    ----------
    vol : VolumeParams
        The field's grid (no invalid voxels).
    bricks : wp.array(dtype=float)
        The bricked field.
    bp : BrickParams
        Its strides.
    p : wp.vec3
        Continuous voxel index, clamped to the grid.
    """
    i0 = lower_corner(p[0], vol.max_index[0])
    j0 = lower_corner(p[1], vol.max_index[1])
    k0 = lower_corner(p[2], vol.max_index[2])
    return trilinear_bricked(bricks, bp, i0, j0, k0, p[0] - float(i0), p[1] - float(j0), p[2] - float(k0))


@wp.kernel
def build_bricks_kernel(field: wp.array3d(dtype=float), bp: BrickParams, nbx: int, nby: int, offset: int,
                        out: wp.array(dtype=float)):
    """One brick of the bricked field per thread: its ``9^3`` voxels copied from ``field`` (the
    indices clamped to the grid, which only the last bricks' padding needs).

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The ``(nz, ny, nx)`` float32 field.
    bp : BrickParams
        The strides of ``out``.
    nbx, nby : int
        Bricks along x and y.
    offset : int
        The tile's first brick z (``_parallel.launch_tiles``).
    out : wp.array(dtype=float)
        ``729 nb_x nb_y nb_z`` floats.
    """
    bk, bj, bi = wp.tid()
    bk = bk + offset
    nz = field.shape[0]
    ny = field.shape[1]
    nx = field.shape[2]
    base = bk * bp.bz + bj * bp.by + bi * 729
    for lk in range(9):
        k = wp.min(bk * 8 + lk, nz - 1)
        for lj in range(9):
            j = wp.min(bj * 8 + lj, ny - 1)
            row = base + lk * 81 + lj * 9
            for li in range(9):
                out[row + li] = field[k, j, wp.min(bi * 8 + li, nx - 1)]
