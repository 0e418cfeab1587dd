"""Pieces of ``wp.func_native`` bodies that work on four points of a ray in SIMD lanes, written once.

- :data:`LANE_RAY_POINTS`: the CPU's vector types and the four points ``index_origin + t_l
  index_direction`` (``sampling_interior.ray_point`` per lane, one operation a statement, so
  nothing is contracted into a multiply-add): the start of ``sampling_interior.sample_interior_four``,
  ``solid_blocks.interior_four_flags`` and every :func:`prefetch_four_snippet`.
- :data:`LANE_RAY_POINT`: the same point for lane ``l`` alone, in scalar code (``px``, ``py``, ``pz``):
  the start of the snippets' per-lane loops under ``__CUDA_ARCH__``.
- :func:`prefetch_four_snippet`: a software prefetch. A ray-casting loop whose samples wait on their
  corner loads asks the CPU's caches for the corner rows of samples a few steps ahead
  (``prefetcht0``): a hint only, which reads nothing into a value, so images are the same bits, and
  which cannot fault, even for an address off the array (the address is integer arithmetic).
  Compiled for CUDA (``__CUDA_ARCH__``) the body is empty.
"""

import string

#: CPU only (clang vector extensions): ``v4f``, ``v4i`` and the lanes ``X``, ``Y``, ``Z`` of the
#: four points of ``t`` (a ``wp.vec4``) on the ray ``index_origin``, ``index_direction``.
LANE_RAY_POINTS = r"""typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));
// ray_point per lane: t dp, then + p0 (one operation a statement: nothing is contracted)
v4f T = {t[0], t[1], t[2], t[3]};
v4f X = T * index_direction[0];
v4f Y = T * index_direction[1];
v4f Z = T * index_direction[2];
X = X + index_origin[0];
Y = Y + index_origin[1];
Z = Z + index_origin[2];
"""

#: Scalar (CUDA): the point of lane ``l`` of ``t`` on the ray, ``px``, ``py``, ``pz``, in the operations of
#: :data:`LANE_RAY_POINTS` (inside a loop over ``l``).
LANE_RAY_POINT = r"""    float px = t[l] * index_direction[0];
    float py = t[l] * index_direction[1];
    float pz = t[l] * index_direction[2];
    px = px + index_origin[0];
    py = py + index_origin[1];
    pz = pz + index_origin[2];
"""

_PREFETCH_FOUR = string.Template(r"""
#if !defined(__CUDA_ARCH__)  // a CPU cache hint; on CUDA the function does nothing
${lane_ray_points}typedef unsigned long long address;  // integer arithmetic: a hint may point off the array
// The samples' lower corners (truncation, the flat index)
v4i B = __builtin_convertvector(Z, v4i) * dk + __builtin_convertvector(Y, v4i) * dj + __builtin_convertvector(X, v4i);
const address base = (address)${array}.data;
for (int l = 0; l < 4; ++l) {
    // The four rows of the corner cube (a row's +1 voxel shares its line but at a line's end)
    const address r = base + ${element_bytes}ull * (address)(long long)B[l];
    __builtin_prefetch((const void*)r);
    __builtin_prefetch((const void*)(r + ${element_bytes}ull * (address)(long long)dj));
    __builtin_prefetch((const void*)(r + ${element_bytes}ull * (address)(long long)dk));
    __builtin_prefetch((const void*)(r + ${element_bytes}ull * (address)(long long)(dj + dk)));
}
#endif
""")


def prefetch_four_snippet(array, element_bytes):
    """The native body of a four-lane corner-row prefetch: for the ray points at the four parameters
    ``t`` of ``index_origin + t index_direction``, ``prefetcht0`` of the four rows of each point's
    corner cube in the flat array argument ``array`` of ``element_bytes``-byte elements (strides
    ``dj``, ``dk`` in elements); empty under ``__CUDA_ARCH__``. Written once for
    ``sampling_interior.prefetch_interior_four`` (the field, 4 bytes) and ``gradient_volume.prefetch_packed_four``
    (the gradient volume's ``vec4``, 16 bytes).

    Parameters
    ----------
    array : str
        The snippet's name of the array argument.
    element_bytes : int
        Bytes per element.
    """
    return _PREFETCH_FOUR.substitute(lane_ray_points=LANE_RAY_POINTS, array=array, element_bytes=int(element_bytes))
