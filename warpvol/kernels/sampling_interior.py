"""Clamp-free trilinear samples for rays whose samples all lie inside the grid (``sample_interior``).

``sampling.sample_solid`` at voxel index ``p = index_on_ray(vol, p0, dp, t)`` clamps four times:
``p`` to ``[0, n - 1]`` per axis (``index_on_ray``), the lower corner to ``n - 2``
(``lower_corner``) and the flat index to 0. For a sample with ``0 < p_a`` and
``int(p_a) <= n_a - 2`` on every axis each clamp returns its argument (strictly above 0: the clamp
turns ``-0.0`` into ``+0.0``, and a zero voxel could carry that into the sign of a zero), so
``sample_interior(f, ray_point(p0, dp, t), dj, dk)`` is the same float bit for bit. Ten of the
eleven clamps go; the flat index keeps its ``max(., 0)``: one instruction, and it tells the compiler
that the index is not negative, which drops Warp's negative-index wrap (``if (i < 0) i += n``: a
compare and a select) from each of the eight loads. Without it the sampler was 5 % slower.

Which samples qualify is decided once per ray (``ray_interior``): a component of the computed point
``fl(p0_a + fl(t dp_a))`` is monotone in ``t`` (a product with a fixed factor and a sum with a fixed
term, each rounded to nearest, never reverse an order), and so is ``int``. If the points at two
parameters ``t_a <= t_b`` both pass the test, every point computed between them does. The ray
caster passes its first and last full segments' midpoints; the midpoint
``0.5 (fl(j h) + fl((j + 1) h))`` is monotone in ``j`` for the same reason, so every full segment's
midpoint lies between them. A ray that grazes a face (a component within a rounding of ``0`` or
``n - 1``) fails the test and keeps the clamped sampler.
"""

import warp as wp

from .sampling import VolumeParams, trilinear_at

wp.set_module_options({"enable_backward": False})


@wp.func
def ray_point(index_origin: wp.vec3, index_direction: wp.vec3, t: float) -> wp.vec3:
    """``index_on_ray``'s point before its clamp: ``p0 + t dp`` (the same bits where it is inside).

    Parameters
    ----------
    index_origin, index_direction : wp.vec3
        The ray's origin and direction in voxel-index space.
    t : float
        The ray parameter.
    """
    return index_origin + t * index_direction


@wp.func
def point_interior(vol: VolumeParams, p: wp.vec3) -> bool:
    """Whether every clamp of ``sample_solid`` at ``p`` returns its argument: ``0 < p_a`` and
    ``int(p_a) <= int(n_a - 1) - 1`` on each axis (False for NaN).

    Parameters
    ----------
    vol : VolumeParams
        The field's grid (``max_index`` = ``n - 1`` per axis).
    p : wp.vec3
        Unclamped continuous voxel index (``ray_point``).
    """
    inside = True
    for a in range(3):
        if not (p[a] > 0.0):
            inside = False
        elif int(p[a]) > int(vol.max_index[a]) - 1:
            inside = False
    return inside


@wp.func
def ray_interior(vol: VolumeParams, index_origin: wp.vec3, index_direction: wp.vec3, t_a: float,
                 t_b: float) -> bool:
    """Whether ``sample_interior`` equals ``sample_solid`` for every ``t`` in ``[t_a, t_b]`` (module
    docstring: the test at both ends bounds the points between them).

    Parameters
    ----------
    vol : VolumeParams
        The field's grid.
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t_a, t_b : float
        The first and last sample parameters, ``t_a <= t_b``.
    """
    return point_interior(vol, ray_point(index_origin, index_direction, t_a)) and point_interior(
        vol, ray_point(index_origin, index_direction, t_b))


@wp.func
def sample_interior(f: wp.array(dtype=float), p: wp.vec3, dj: int, dk: int) -> float:
    """``sampling.sample_solid`` at a point that ``point_interior`` accepts, without its clamps: the
    same corner, fractions and blends, so the same float bit for bit.

    Parameters
    ----------
    f : wp.array(dtype=float)
        ``vol.field_flat`` (no invalid voxels).
    p : wp.vec3
        Continuous voxel index inside the grid (``ray_point``; ``ray_interior`` holds).
    dj, dk : int
        ``max(vol.row_stride, 1)`` and ``max(vol.slice_stride, 1)``.
    """
    i0 = int(p[0])
    j0 = int(p[1])
    k0 = int(p[2])
    # max: no clamp (the index is >= 0), but it tells the compiler so, which drops Warp's negative-index
    # wrap (a compare and a select) from each of the eight loads
    return trilinear_at(f, wp.max(k0 * dk + j0 * dj + i0, 0), dj, dk, p[0] - float(i0), p[1] - float(j0),
                        p[2] - float(k0))
