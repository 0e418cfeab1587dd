"""The native body of a software prefetch, for ``wp.func_native`` cache hints written once.

A ray-casting loop whose samples wait on their corner loads asks the CPU's caches for the corner
rows of samples a few steps ahead (``prefetcht0``): a hint only, which reads nothing into a value,
so images are the same bits, and which cannot fault, even for an address off the array (the address
is integer arithmetic). Compiled for CUDA (``__CUDA_ARCH__``) the body is empty.
"""

import string

_PREFETCH_FOUR = string.Template(r"""
#if !defined(__CUDA_ARCH__)  // a CPU cache hint; on CUDA the function does nothing
typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));
typedef unsigned long long address;  // integer arithmetic: a hint may point off the array
// The samples' lower corners (ray_point per lane, truncation, the flat index)
v4f T = {t[0], t[1], t[2], t[3]};
v4f X = T * index_direction[0];
v4f Y = T * index_direction[1];
v4f Z = T * index_direction[2];
X = X + index_origin[0];
Y = Y + index_origin[1];
Z = Z + index_origin[2];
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
    return _PREFETCH_FOUR.substitute(array=array, element_bytes=int(element_bytes))
