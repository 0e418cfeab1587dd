"""The "over" operator in both visiting orders (Porter & Duff 1984; Levoy 1988).

Front to back (lecture 11.2): ``C' = C + (1 - A) c alpha``, ``A' = A + (1 - A) alpha``.
Back to front: ``C' = c alpha + (1 - alpha) C``, ``A' = alpha + (1 - alpha) A``.
Colours ``c`` are straight (not premultiplied); ``alpha`` is the opacity of the step.
"""

import warp as wp


@wp.func
def composite_front_to_back(acc: wp.vec4, color: wp.vec3, alpha: float) -> wp.vec4:
    """Add a sample behind the accumulated premultiplied ``acc``.

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity accumulated so far (in front of the sample).
    color : wp.vec3
        The sample's straight colour ``c``.
    alpha : float
        The sample's opacity for this step, in [0, 1].

    Returns
    -------
    wp.vec4
        The new premultiplied accumulation.
    """
    w = (1.0 - acc[3]) * alpha
    return wp.vec4(acc[0] + w * color[0], acc[1] + w * color[1], acc[2] + w * color[2], acc[3] + w)


@wp.func
def composite_back_to_front(acc: wp.vec4, color: wp.vec3, alpha: float) -> wp.vec4:
    """Put a sample in front of the accumulated premultiplied ``acc``.

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied colour and opacity accumulated so far (behind the sample).
    color : wp.vec3
        The sample's straight colour ``c``.
    alpha : float
        The sample's opacity for this step, in [0, 1].

    Returns
    -------
    wp.vec4
        The new premultiplied accumulation.
    """
    keep = 1.0 - alpha
    return wp.vec4(color[0] * alpha + keep * acc[0], color[1] * alpha + keep * acc[1],
                   color[2] * alpha + keep * acc[2], alpha + keep * acc[3])


@wp.func
def composite_premultiplied_front_to_back(acc: wp.vec4, sample: wp.vec4) -> wp.vec4:
    """Front-to-back with a premultiplied sample ``(C, alpha)`` (pre-integrated segments).

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied accumulation so far (in front of the sample).
    sample : wp.vec4
        The sample's premultiplied colour and opacity ``(C, alpha)``.

    Returns
    -------
    wp.vec4
        The new premultiplied accumulation.
    """
    w = 1.0 - acc[3]
    return wp.vec4(acc[0] + w * sample[0], acc[1] + w * sample[1], acc[2] + w * sample[2], acc[3] + w * sample[3])


@wp.func
def composite_premultiplied_back_to_front(acc: wp.vec4, sample: wp.vec4) -> wp.vec4:
    """Back-to-front with a premultiplied sample ``(C, alpha)``.

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied accumulation so far (behind the sample).
    sample : wp.vec4
        The sample's premultiplied colour and opacity ``(C, alpha)``.

    Returns
    -------
    wp.vec4
        The new premultiplied accumulation.
    """
    keep = 1.0 - sample[3]
    return wp.vec4(sample[0] + keep * acc[0], sample[1] + keep * acc[1], sample[2] + keep * acc[2],
                   sample[3] + keep * acc[3])


@wp.func
def composite_premultiplied(acc: wp.vec4, sample: wp.vec4, front_to_back: int) -> wp.vec4:
    """A premultiplied sample ``(C, alpha)`` behind (``front_to_back``) or in front of ``acc``.

    Parameters
    ----------
    acc : wp.vec4
        The premultiplied accumulation so far.
    sample : wp.vec4
        The sample's premultiplied colour and opacity ``(C, alpha)``.
    front_to_back : int
        Nonzero: the sample lies behind ``acc``; 0: in front of it.

    Returns
    -------
    wp.vec4
        The new premultiplied accumulation.
    """
    if front_to_back != 0:
        return composite_premultiplied_front_to_back(acc, sample)
    return composite_premultiplied_back_to_front(acc, sample)


@wp.func
def composite_extinction_table(acc: wp.vec4, cls: wp.vec4, length: float, table: wp.array(dtype=float),
                               inv_h: float, last: float, absorption: int) -> wp.vec4:
    """Front-to-back ``over`` of a pre-classified sample ``(kappa c, kappa)`` of path ``length`` by the
    opacity-weight table (``renderers/opacity_table.py``): ``g = length G(tau)``, ``tau = kappa length``,
    ``G(tau) = (1 - exp(-tau)) / tau`` interpolated linearly at nodes ``i / inv_h``; then
    ``alpha c = g (kappa c)`` and ``alpha = g kappa``, without the ``exp`` and the divisions by ``kappa``.
    Beyond the table (``tau inv_h >= last``) ``g = (1 - exp(-tau)) / kappa``.

    Parameters
    ----------
    acc : wp.vec4
        The pixel's premultiplied colour and opacity so far.
    cls : wp.vec4
        The resampled ``(kappa r, kappa g, kappa b, kappa)``, ``kappa > 0``.
    length : float
        The world path length the sample stands for.
    table : wp.array(dtype=float)
        ``G`` at the nodes.
    inv_h : float
        One over the node spacing in ``tau``.
    last : float
        The last node's index, ``len(table) - 1``.
    absorption : int
        Nonzero: composite black (``MODEL_ABSORPTION``).
    """
    tau = cls[3] * length
    x = tau * inv_h
    g = float(0.0)
    if x < last:
        i = int(x)
        f = x - float(i)
        a = table[i]
        g = (a + f * (table[i + 1] - a)) * length
    else:
        g = (1.0 - wp.exp(-tau)) / cls[3]
    w = (1.0 - acc[3]) * g
    if absorption != 0:
        return wp.vec4(acc[0], acc[1], acc[2], acc[3] + w * cls[3])
    return wp.vec4(acc[0] + w * cls[0], acc[1] + w * cls[1], acc[2] + w * cls[2], acc[3] + w * cls[3])
