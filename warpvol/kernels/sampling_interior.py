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

``sample_interior_four`` takes four such samples at once, one per SIMD lane (the solid loops'
blocks of four segments): a native snippet in clang's vector extensions, because Warp's ``vec4``
arithmetic on lanes gathered from scalars is not vectorised by LLVM in the composite kernel (its SLP
cost model keeps it scalar). Each lane does ``ray_point``'s and ``sample_interior``'s IEEE
operations in the same order (``t dp``, ``+ p0``; ``int`` truncation; ``p - float(i)``; the seven
blends ``a + f (b - a)``, x, then y, then z), each product and sum a statement of its own so that
nothing is contracted into a fused multiply-add: every lane is the scalar sample bit for bit. Only
the eight loads are per lane. Compiled for a GPU (``__CUDA_ARCH__``) the snippet is the scalar
sample per lane, the same operations in the same order.
``prefetch_interior_four`` computes the same four corner indices and prefetches each corner cube's
four rows (a cache hint, no value; empty on a GPU): the coarse-step solid loop asks for a block two
blocks ahead of the one it composites.
"""

import warp as wp

from .lane_snippets import LANE_RAY_POINT, LANE_RAY_POINTS, prefetch_four_snippet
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


_SAMPLE_INTERIOR_FOUR = r"""
#if defined(__CUDA_ARCH__)
// A GPU thread: the scalar sample per lane, sample_interior's operations one by one
float r[4];
for (int l = 0; l < 4; ++l) {
""" + LANE_RAY_POINT + r"""    const int i0 = static_cast<int>(px);
    const int j0 = static_cast<int>(py);
    const int k0 = static_cast<int>(pz);
    const float fx = px - static_cast<float>(i0);
    const float fy = py - static_cast<float>(j0);
    const float fz = pz - static_cast<float>(k0);
    const float* q = field.data + (k0 * dk + j0 * dj + i0);
    float c00 = q[1] - q[0]; c00 = fx * c00; c00 = q[0] + c00;
    float c10 = q[dj + 1] - q[dj]; c10 = fx * c10; c10 = q[dj] + c10;
    float c01 = q[dk + 1] - q[dk]; c01 = fx * c01; c01 = q[dk] + c01;
    float c11 = q[dk + dj + 1] - q[dk + dj]; c11 = fx * c11; c11 = q[dk + dj] + c11;
    float c0 = c10 - c00; c0 = fy * c0; c0 = c00 + c0;
    float c1 = c11 - c01; c1 = fy * c1; c1 = c01 + c1;
    float v = c1 - c0; v = fz * v; r[l] = c0 + v;
}
return wp::vec4(r[0], r[1], r[2], r[3]);
#else
""" + LANE_RAY_POINTS + r"""// The corner (truncation, as int()) and the fractions p - float(i)
v4i I = __builtin_convertvector(X, v4i);
v4i J = __builtin_convertvector(Y, v4i);
v4i K = __builtin_convertvector(Z, v4i);
v4f FX = X - __builtin_convertvector(I, v4f);
v4f FY = Y - __builtin_convertvector(J, v4f);
v4f FZ = Z - __builtin_convertvector(K, v4f);
v4i B = K * dk + J * dj + I;
const float* f = field.data;
const float* q0 = f + B[0];
const float* q1 = f + B[1];
const float* q2 = f + B[2];
const float* q3 = f + B[3];
const int dkj = dk + dj;
v4f a000 = {q0[0], q1[0], q2[0], q3[0]};
v4f a100 = {q0[1], q1[1], q2[1], q3[1]};
v4f a010 = {q0[dj], q1[dj], q2[dj], q3[dj]};
v4f a110 = {q0[dj + 1], q1[dj + 1], q2[dj + 1], q3[dj + 1]};
v4f a001 = {q0[dk], q1[dk], q2[dk], q3[dk]};
v4f a101 = {q0[dk + 1], q1[dk + 1], q2[dk + 1], q3[dk + 1]};
v4f a011 = {q0[dkj], q1[dkj], q2[dkj], q3[dkj]};
v4f a111 = {q0[dkj + 1], q1[dkj + 1], q2[dkj + 1], q3[dkj + 1]};
// trilinear_at's blends a + f (b - a): x, then y, then z
v4f d;
v4f m;
d = a100 - a000; m = FX * d; v4f c00 = a000 + m;
d = a110 - a010; m = FX * d; v4f c10 = a010 + m;
d = a101 - a001; m = FX * d; v4f c01 = a001 + m;
d = a111 - a011; m = FX * d; v4f c11 = a011 + m;
d = c10 - c00; m = FY * d; v4f c0 = c00 + m;
d = c11 - c01; m = FY * d; v4f c1 = c01 + m;
d = c1 - c0; m = FZ * d; v4f r = c0 + m;
return wp::vec4(r[0], r[1], r[2], r[3]);
#endif
"""


@wp.func_native(_SAMPLE_INTERIOR_FOUR)
def sample_interior_four(field: wp.array(dtype=float), index_origin: wp.vec3, index_direction: wp.vec3, t: wp.vec4,
                         dj: int, dk: int) -> wp.vec4:
    """``sample_interior(field, ray_point(index_origin, index_direction, t_l), dj, dk)`` for the four
    parameters ``t_l`` of ``t``, one per lane, bit for bit (the module docstring), for points that
    ``point_interior`` accepts (``ray_interior`` holds over the four).

    Parameters
    ----------
    field : wp.array(dtype=float)
        ``vol.field_flat`` (contiguous, no invalid voxels).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters.
    dj, dk : int
        ``max(vol.row_stride, 1)`` and ``max(vol.slice_stride, 1)``.
    """
    ...


@wp.func_native(prefetch_four_snippet("field", 4))
def prefetch_interior_four(field: wp.array(dtype=float), index_origin: wp.vec3, index_direction: wp.vec3, t: wp.vec4,
                           dj: int, dk: int):
    """Ask the CPU's caches for the corner rows ``sample_interior_four`` will read at the four
    parameters of ``t``: ``prefetcht0`` of each point's four rows (``sample_derivative.corners_prefetch``
    per lane). A hint only: nothing is read into a value, an address off the array neither faults nor
    changes anything, so results are the same bits. Compiled for CUDA the body is empty.

    Parameters
    ----------
    field : wp.array(dtype=float)
        ``vol.field_flat`` (contiguous).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : wp.vec4
        The four ray parameters (any; the callers pass points near ones ``point_interior`` accepts).
    dj, dk : int
        ``max(vol.row_stride, 1)`` and ``max(vol.slice_stride, 1)``.
    """
    ...
