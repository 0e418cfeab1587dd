"""Loads from a contiguous 1-D array by element index, with no stride in memory and no index wrap.

Warp indexes ``a[i]`` as ``a.data + i * a.strides[0]`` (a stride read from the argument struct and
a multiply) and maps a negative ``i`` to ``i + n`` (Python's wrap). A CPU kernel whose arrays are
all 1-D gets a second, compile-time-stride copy of itself from Warp 1.20 (``wp_linear_contiguous``),
which doubles its compile. :func:`vec4_at` reads ``a.data[i]`` instead: the same element for every
``0 <= i < n`` of a contiguous array (the gradient volume and the step table, which warpvol
allocates), so a kernel that loads through it runs as fast from one general copy
(``renderers.raycast_shaded_packed_kernel``: docs/conventions.md, "Start-up"). The same source
compiles for CUDA (a device pointer).
"""

import warp as wp


@wp.func_native("return a.data[i];")
def vec4_at(a: wp.array(dtype=wp.vec4), i: int) -> wp.vec4:
    """Element ``i`` of the contiguous 1-D array ``a`` (``a[i]`` for ``0 <= i < len(a)``, the same bits).

    Parameters
    ----------
    a : wp.array(dtype=wp.vec4)
        A contiguous array (``strides[0] == 16``).
    i : int
        The element index, ``0 <= i < len(a)`` (not checked, not wrapped).
    """
    ...
