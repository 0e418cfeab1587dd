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
    """``acc = acc over part`` on the pixels of visibility group ``g`` (the partial lies behind).

    Parameters
    ----------
    acc : wp.array2d(dtype=wp.vec4)
        ``(H, W)`` premultiplied accumulator of the full image.
    part : wp.array2d(dtype=wp.vec4)
        One brick's premultiplied partial image over its pixel rectangle.
    group : wp.array2d(dtype=int)
        ``(H, W)`` visibility group of each pixel.
    g : int
        The group this launch composites; other pixels are left alone.
    r0, c0 : int
        The image row and column of the partial's top-left pixel (one thread per partial pixel).
    """
    i, j = wp.tid()
    r = r0 + i
    c = c0 + j
    if group[r, c] == g:
        acc[r, c] = composite_premultiplied_front_to_back(acc[r, c], part[i, j])


@wp.kernel
def fold_kernel(best: wp.array2d(dtype=float), part: wp.array2d(dtype=float), model: int, r0: int, c0: int):
    """Fold a brick's projected scalars into the running extreme (NaN: no material yet / here).

    Parameters
    ----------
    best : wp.array2d(dtype=float)
        ``(H, W)`` running max (``mip``) or min (``minip``) of the full image, NaN where none.
    part : wp.array2d(dtype=float)
        One brick's scalars over its pixel rectangle, NaN where it found no material.
    model : int
        ``MODEL_MIP`` for the maximum, else the minimum.
    r0, c0 : int
        The image row and column of the partial's top-left pixel (one thread per partial pixel).
    """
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
    """Classify the folded scalar of every pixel: ``(c(s) a(s), a(s))``, 0 where it is NaN.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    best : wp.array2d(dtype=float)
        ``(H, W)`` folded scalars.
    out : wp.array2d(dtype=wp.vec4)
        ``(H, W)`` premultiplied pixels, written.
    """
    r, c = wp.tid()
    s = best[r, c]
    out[r, c] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    if not wp.isnan(s):
        out[r, c] = projection_rgba(tf, s)
