"""Sort-last compositing kernels for ``warpvol.distributed`` (Molnar, Cox, Ellsworth & Fuchs 1994).

Each brick of a bricked volume leaves a partial image over a rectangle of pixels; these kernels
fold one partial into the full-image accumulator:

- ``over_kernel``: premultiplied "over" (Porter & Duff 1984), the partial lying *behind* what is
  accumulated: ``C' = C + (1 - A) C_b``, ``A' = A + (1 - A) A_b``; applied only to the pixels of one
  visibility group (bricks are visited front to back in that group's order);
- ``fold_kernel``: running max (MIP) / min (MinIP) of the brick scalars, NaN = no material;
- ``projection_kernel``: classify the folded scalar afterwards, ``(c(s) a(s), a(s))``.
"""

import warp as wp

from ..kernels.classification import TFParams
from ..kernels.compositing import composite_premultiplied_front_to_back
from ..kernels.optical_models import fold_extreme, projection_rgba

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.kernel
def over_kernel(acc: wp.array2d(dtype=wp.vec4), part: wp.array2d(dtype=wp.vec4), group: wp.array2d(dtype=int),
                g: int, r0: int, c0: int):
    i, j = wp.tid()
    r = r0 + i
    c = c0 + j
    if group[r, c] == g:
        acc[r, c] = composite_premultiplied_front_to_back(acc[r, c], part[i, j])


@wp.kernel
def fold_kernel(best: wp.array2d(dtype=float), part: wp.array2d(dtype=float), model: int, r0: int, c0: int):
    i, j = wp.tid()
    s = part[i, j]
    if not wp.isnan(s):
        r = r0 + i
        c = c0 + j
        b = best[r, c]
        found = int(0)
        if not wp.isnan(b):
            found = 1
        b, found = fold_extreme(b, found, s, model)
        best[r, c] = b


@wp.kernel
def projection_kernel(tf: TFParams, best: wp.array2d(dtype=float), out: wp.array2d(dtype=wp.vec4)):
    r, c = wp.tid()
    s = best[r, c]
    out[r, c] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    if not wp.isnan(s):
        out[r, c] = projection_rgba(tf, s)
