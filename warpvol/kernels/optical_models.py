"""One accumulation rule per optical model, shared by every method (vispy's "snippet per mode").

Methods differ only in the order they visit samples; what a visited sample does to the pixel is
decided here:

- integrating models: ``alpha = 1 - exp(-m kappa(a) l)`` and the "over" operator in the method's
  visiting order; ``absorption`` carries no colour (docs/conventions.md, "Optical models");
- projections (MIP / MinIP / average): the pixel shows the TF colour of the projected scalar,
  premultiplied by its opacity ``a``.
"""

import warp as wp

from .classification import StepTableParams, TFParams, extinction, opacity, step_table_lookup, tf_eval
from .compositing import composite_back_to_front, composite_front_to_back, composite_premultiplied
from .constants import MODEL_ABSORPTION, MODEL_MINIP, MODEL_MIP


@wp.func
def composite_model(acc: wp.vec4, color: wp.vec3, alpha: float, model: int, front_to_back: int) -> wp.vec4:
    """Composite one sample of straight colour ``color`` and opacity ``alpha`` for ``model``."""
    c = color
    if model == MODEL_ABSORPTION:
        c = wp.vec3(0.0, 0.0, 0.0)
    if front_to_back != 0:
        return composite_front_to_back(acc, c, alpha)
    return composite_back_to_front(acc, c, alpha)


@wp.func
def composite_classified(acc: wp.vec4, rgba: wp.vec4, material: float, length: float, inv_unit_distance: float,
                         model: int, front_to_back: int) -> wp.vec4:
    """Composite a post-classified sample ``rgba`` (TF colour, opacity per unit distance) of path
    ``length`` and material fraction ``material``."""
    alpha = opacity(material * extinction(rgba[3], inv_unit_distance) * length)
    return composite_model(acc, wp.vec3(rgba[0], rgba[1], rgba[2]), alpha, model, front_to_back)


@wp.func
def composite_post_sample(acc: wp.vec4, tf: TFParams, st: StepTableParams, s: float, m: float, length: float,
                          full: int, model: int, front_to_back: int) -> wp.vec4:
    """Composite one post-classified, unshaded sample ``(s, m)`` of an emission-absorption or
    absorption ray, standing for a segment of ``length``.

    A full segment (``full``: length exactly the step) of solid material (``m == 1``) takes its
    premultiplied colour and opacity from the step table when there is one and its cell is not
    marked exact; every other sample classifies exactly (``composite_classified``)."""
    if m == 1.0 and st.size > 0 and full != 0:
        # No test for a transparent entry: compositing zeros leaves acc exactly as it is, and the
        # branch would be mispredicted at every material boundary
        seg = step_table_lookup(st, s)
        if seg[3] >= 0.0:  # else a cell marked for exact classification
            if model == MODEL_ABSORPTION:
                seg = wp.vec4(0.0, 0.0, 0.0, seg[3])
            return composite_premultiplied(acc, seg, front_to_back)
    if m <= 0.0:
        return acc
    rgba = tf_eval(tf, s)
    if rgba[3] <= 0.0:
        return acc
    return composite_classified(acc, rgba, m, length, tf.inv_unit_distance, model, front_to_back)


@wp.func
def projection_rgba(tf: TFParams, s: float) -> wp.vec4:
    """Pixel of a projection model: ``(c(s) a(s), a(s))``."""
    c = tf_eval(tf, s)
    return wp.vec4(c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3])


@wp.func
def fold_extreme(best: float, found: int, s: float, model: int):
    """Running max (``mip``) or min (``minip``) of the scalars seen so far: ``(best, found = 1)``."""
    if found == 0:
        return s, 1
    if model == MODEL_MIP:
        return wp.max(best, s), 1
    return wp.min(best, s), 1


@wp.func
def visit_sample(tf: TFParams, acc: wp.vec4, best: float, found: int, s: float, m: float, length: float,
                 model: int, front_to_back: int):
    """What one post-classified sample ``(s, m)`` standing for path ``length`` does to a pixel:
    projections fold ``s`` into the running extreme, integrating models classify and composite it.
    Returns ``(acc, best, found)``; samples without material change nothing."""
    if m <= 0.0:
        return acc, best, found
    if model == MODEL_MIP or model == MODEL_MINIP:
        b, f = fold_extreme(best, found, s, model)
        return acc, b, f
    rgba = tf_eval(tf, s)
    if rgba[3] <= 0.0:
        return acc, best, found
    return composite_classified(acc, rgba, m, length, tf.inv_unit_distance, model, front_to_back), best, found


@wp.func
def write_pixel(tf: TFParams, acc: wp.vec4, best: float, found: int, model: int, tid: int,
                out_rgba: wp.array(dtype=wp.vec4), out_scalar: wp.array(dtype=float)):
    """The pixel of ``model``: the composited ``acc``, or the projection's colour and scalar (left at
    0 / NaN when no sample had material)."""
    if model == MODEL_MIP or model == MODEL_MINIP:
        if found != 0:
            out_rgba[tid] = projection_rgba(tf, best)
            out_scalar[tid] = best
    else:
        out_rgba[tid] = acc
