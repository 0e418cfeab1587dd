"""One accumulation rule per optical model, shared by every method (vispy's "snippet per mode").

Methods differ only in the order they visit samples; what a visited sample does to the pixel is
decided here:

- integrating models: ``alpha = 1 - exp(-m kappa(a) l)`` and the "over" operator in the method's
  visiting order; ``absorption`` carries no colour (docs/conventions.md, "Optical models"); a TF with
  gradient terms classifies ``(s, |grad f|)`` (:func:`visit_graded_sample`);
- projections (MIP / MinIP / average / attenuated MIP): the pixel shows the TF colour of the
  projected scalar, premultiplied by its opacity ``a``;
- ``additive``: opacity-weighted colours summed; ``attenuated_mip`` and ``mida`` work on the scalar
  normalised to the TF's range (:func:`normalized_scalar`); MIDA's modulated "over"
  (:func:`mida_beta`, :func:`composite_mida`; Bruckner & Groeller, EuroVis 2009).
"""

import warp as wp

from .classification import (StepTableParams, TFParams, extinction, opacity, step_table_lookup, step_table_lookup_in,
                             tf_eval, tf_eval_gradient)
from .compositing import (composite_back_to_front, composite_front_to_back, composite_premultiplied,
                          composite_premultiplied_front_to_back)
from .constants import MODEL_ABSORPTION, MODEL_MINIP, MODEL_MIP


@wp.func
def composite_model(acc: wp.vec4, color: wp.vec3, alpha: float, model: int, front_to_back: int) -> wp.vec4:
    """Composite one sample of straight colour ``color`` and opacity ``alpha`` for ``model``.

    Parameters
    ----------
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    color : wp.vec3
        The sample's straight colour.
    alpha : float
        The sample's opacity for its step, in [0, 1].
    model : int
        A ``MODEL_*`` constant; ``MODEL_ABSORPTION`` composites black, every other model the colour.
    front_to_back : int
        Nonzero: samples arrive front to back (behind ``acc``); 0: back to front.
    """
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
    ``length`` and material fraction ``material``.

    Parameters
    ----------
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    rgba : wp.vec4
        ``tf_eval`` at the sample: straight colour and opacity per unit distance.
    material : float
        The sample's material fraction, in [0, 1]; it scales the extinction.
    length : float
        The path length the sample stands for, in world units.
    inv_unit_distance : float
        ``1 / unit_distance`` of the TF.
    model : int
        A ``MODEL_*`` constant (see ``composite_model``).
    front_to_back : int
        Nonzero: samples arrive front to back (behind ``acc``); 0: back to front.
    """
    alpha = opacity(material * extinction(rgba[3], inv_unit_distance) * length)
    return composite_model(acc, wp.vec3(rgba[0], rgba[1], rgba[2]), alpha, model, front_to_back)


@wp.func
def composite_post_sample(acc: wp.vec4, tf: TFParams, st: StepTableParams, s: float, m: float, length: float,
                          full: int, model: int, front_to_back: int) -> wp.vec4:
    """Composite one post-classified, unshaded sample ``(s, m)`` of an emission-absorption or
    absorption ray, standing for a segment of ``length``.

    A full segment (``full``: length exactly the step) of solid material (``m == 1``) takes its
    premultiplied colour and opacity from the step table when there is one and its cell is not
    marked exact; every other sample classifies exactly (``composite_classified``).

    Parameters
    ----------
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    tf : TFParams
        The transfer function (``warpvol.renderers.scene_params.tf_params``).
    st : StepTableParams
        The step table for the method's step (``size == 0``: none).
    s : float
        The reconstructed scalar.
    m : float
        The material fraction, in [0, 1]; ``m <= 0`` leaves ``acc`` unchanged.
    length : float
        The path length the sample stands for, in world units.
    full : int
        Nonzero when ``length`` is exactly the step the table was built for.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    front_to_back : int
        Nonzero: samples arrive front to back (behind ``acc``); 0: back to front.
    """
    return composite_post_sample_in(acc, tf, st, st.cells, s, m, length, full, model, front_to_back)


@wp.func
def composite_post_sample_in(acc: wp.vec4, tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), s: float,
                             m: float, length: float, full: int, model: int, front_to_back: int) -> wp.vec4:
    """``composite_post_sample`` with the step table's nodes read from ``cells`` (``st.cells``, a
    kernel argument: ``classification.step_table_lookup_in``); the same value bit for bit.

    A full segment (``full``: length exactly the step) of solid material (``m == 1``) takes its
    premultiplied colour and opacity from the step table when there is one and its cell is not
    marked exact; every other sample classifies exactly (``composite_classified``).

    Parameters
    ----------
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    tf : TFParams
        The transfer function (``warpvol.renderers.scene_params.tf_params``).
    st : StepTableParams
        The step table for the method's step (``size == 0``: none).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s : float
        The reconstructed scalar.
    m : float
        The material fraction, in [0, 1]; ``m <= 0`` leaves ``acc`` unchanged.
    length : float
        The path length the sample stands for, in world units.
    full : int
        Nonzero when ``length`` is exactly the step the table was built for.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    front_to_back : int
        Nonzero: samples arrive front to back (behind ``acc``); 0: back to front.
    """
    if m == 1.0 and st.size > 0 and full != 0:
        # No test for a transparent entry: compositing zeros leaves acc exactly as it is, and the
        # branch would be mispredicted at every material boundary
        seg = step_table_lookup_in(st, cells, s)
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
def composite_table_sample(acc: wp.vec4, tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4),
                           s: float, length: float, model: int) -> wp.vec4:
    """``composite_post_sample_in(acc, tf, st, cells, s, 1.0, length, 1, model, 1)`` bit for bit, for a
    full segment of solid material (``m == 1``) with a step table (``st.size > 0``), front to back:
    the table's colour and opacity, and the exact classification only where the lookup's ``alpha`` is
    negative (a cell marked exact, or a rounding below 0), without the per-sample tests of ``m``,
    ``full`` and ``st.size`` (a kernel tests them once per ray).

    Parameters
    ----------
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s : float
        The reconstructed scalar.
    length : float
        The segment's length (the step), for the exact classification.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    """
    seg = step_table_lookup_in(st, cells, s)
    if seg[3] >= 0.0:
        if model == MODEL_ABSORPTION:
            seg = wp.vec4(0.0, 0.0, 0.0, seg[3])
        return composite_premultiplied_front_to_back(acc, seg)
    return composite_post_sample_in(acc, tf, st, cells, s, 1.0, length, 1, model, 1)


@wp.func
def projection_rgba(tf: TFParams, s: float) -> wp.vec4:
    """Pixel of a projection model: ``(c(s) a(s), a(s))``.

    Parameters
    ----------
    tf : TFParams
        The transfer function (``warpvol.renderers.scene_params.tf_params``).
    s : float
        The projected scalar.
    """
    c = tf_eval(tf, s)
    return wp.vec4(c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3])


@wp.func
def fold_extreme(best: float, found: int, s: float, model: int):
    """Running max (``mip``) or min (``minip``) of the scalars seen so far: ``(best, found = 1)``.

    Parameters
    ----------
    best : float
        The extreme so far (ignored while ``found`` is 0).
    found : int
        Nonzero once a sample has been folded in.
    s : float
        The new scalar.
    model : int
        ``MODEL_MIP`` for the maximum; any other value takes the minimum.
    """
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
    Returns ``(acc, best, found)``; samples without material change nothing.

    Parameters
    ----------
    tf : TFParams
        The transfer function (``warpvol.renderers.scene_params.tf_params``).
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    best : float
        The running extreme of a projection.
    found : int
        Nonzero once the projection has seen a sample with material.
    s : float
        The reconstructed scalar.
    m : float
        The material fraction, in [0, 1].
    length : float
        The path length the sample stands for, in world units.
    model : int
        ``MODEL_MIP`` or ``MODEL_MINIP`` (projections), or an integrating model (``composite_model``).
    front_to_back : int
        Nonzero: samples arrive front to back (behind ``acc``); 0: back to front.
    """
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
def visit_graded_sample(tf: TFParams, acc: wp.vec4, s: float, gmag: float, m: float, length: float, model: int,
                        front_to_back: int) -> wp.vec4:
    """``visit_sample`` of an integrating model for a TF with gradient terms: the sample ``(s, m)``
    with gradient magnitude ``gmag`` is classified by ``tf_eval_gradient`` and composited
    (``composite_classified``); samples without material or opacity change nothing.

    Parameters
    ----------
    tf : TFParams
        The transfer function, ``tf.gradient_mode != 0``.
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    s : float
        The reconstructed scalar.
    gmag : float
        ``|grad f|`` at the sample, scalar units per world unit.
    m : float
        The material fraction, in [0, 1].
    length : float
        The path length the sample stands for, in world units.
    model : int
        An integrating ``MODEL_*`` constant (see ``composite_model``).
    front_to_back : int
        Nonzero: samples arrive front to back (behind ``acc``); 0: back to front.
    """
    if m <= 0.0:
        return acc
    rgba = tf_eval_gradient(tf, s, gmag)
    if rgba[3] <= 0.0:
        return acc
    return composite_classified(acc, rgba, m, length, tf.inv_unit_distance, model, front_to_back)


@wp.func
def write_pixel(tf: TFParams, acc: wp.vec4, best: float, found: int, model: int, tid: int,
                out_rgba: wp.array(dtype=wp.vec4), out_scalar: wp.array(dtype=float)):
    """The pixel of ``model``: the composited ``acc``, or the projection's colour and scalar (left at
    0 / NaN when no sample had material).

    Parameters
    ----------
    tf : TFParams
        The transfer function (``warpvol.renderers.scene_params.tf_params``).
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    best : float
        The projection's extreme scalar.
    found : int
        Nonzero when the projection saw a sample with material.
    model : int
        A ``MODEL_*`` constant; ``MODEL_MIP`` and ``MODEL_MINIP`` write the projection.
    tid : int
        The pixel's flat index into the outputs.
    out_rgba : wp.array(dtype=wp.vec4)
        Premultiplied pixels, one per ray.
    out_scalar : wp.array(dtype=float)
        The projected scalar per ray (written for projections only; its initial value stays
        where nothing was found).
    """
    if model == MODEL_MIP or model == MODEL_MINIP:
        if found != 0:
            out_rgba[tid] = projection_rgba(tf, best)
            out_scalar[tid] = best
    else:
        out_rgba[tid] = acc


@wp.func
def normalized_scalar(tf: TFParams, s: float) -> float:
    """``s_n = clip((s - s_lo) / (s_hi - s_lo), 0, 1)`` over the TF's control-point range (vispy's and
    napari's contrast limits); a TF of zero width gives the step ``s >= s_lo``.

    Parameters
    ----------
    tf : TFParams
        The transfer function (``tf.lo``, ``tf.hi``: its first and last control point).
    s : float
        The scalar.
    """
    if tf.hi > tf.lo:
        return wp.clamp((s - tf.lo) / (tf.hi - tf.lo), 0.0, 1.0)
    if s >= tf.lo:
        return 1.0
    return 0.0


@wp.func
def mida_beta(delta: float, gamma: float) -> float:
    """MIDA's weight of what lies in front: ``beta = 1 - delta (1 + gamma)`` for ``gamma <= 0``,
    ``1 - delta`` for ``gamma > 0`` (Bruckner & Groeller 2009, eq. 4 and section 4).

    Parameters
    ----------
    delta : float
        ``s_n - m`` where the normalised scalar ``s_n`` exceeds the running maximum ``m``, else 0.
    gamma : float
        The DVR (-1) to MIP (+1) parameter.
    """
    if gamma <= 0.0:
        return 1.0 - delta * (1.0 + gamma)
    return 1.0 - delta


@wp.func
def composite_mida(acc: wp.vec4, color: wp.vec3, alpha: float, beta: float) -> wp.vec4:
    """One front-to-back MIDA step: ``C = beta C + (1 - beta A) alpha c``, ``A = beta A + (1 - beta A) alpha``.

    With ``beta = 1`` this is ``composite_front_to_back`` operation for operation (the same image).

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity in front.
    color : wp.vec3
        The sample's straight colour.
    alpha : float
        The sample's opacity for its segment.
    beta : float
        ``mida_beta`` of the sample, in [0, 1].
    """
    b = beta * acc[3]
    w = (1.0 - b) * alpha
    return wp.vec4(beta * acc[0] + w * color[0], beta * acc[1] + w * color[1], beta * acc[2] + w * color[2], b + w)
