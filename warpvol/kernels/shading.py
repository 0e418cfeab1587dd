"""Blinn-Phong shading of a volume sample (Phong 1975; Blinn 1977), normal = normalised gradient."""

import warp as wp


@wp.struct
class ShadingParams:
    enabled: int
    ambient: float
    diffuse: float
    specular: float
    shininess: float
    light: wp.vec3  # unit vector toward the light (a headlight is -view direction, see Phong.light_vector)
    flat_threshold: float  # |g| at or below this is "flat": no normal


@wp.func
def shade(sh: ShadingParams, color: wp.vec3, g: wp.vec3, to_eye: wp.vec3) -> wp.vec3:
    """``c (k_a + k_d |n.l|) + k_s |n.h|^p`` (two-sided); flat regions get ``c (k_a + k_d)``.

    Parameters
    ----------
    sh : ShadingParams
        The Phong coefficients, the unit vector ``l`` toward the light and the flatness threshold
        (``sh.enabled`` is not read here: callers test it).
    color : wp.vec3
        The sample's TF colour ``c`` (straight, not premultiplied).
    g : wp.vec3
        The field's gradient at the sample; ``n = g / |g|``. ``|g| <= sh.flat_threshold`` is flat.
    to_eye : wp.vec3
        Unit vector from the sample toward the eye; the half vector is ``h = (l + to_eye) / |l + to_eye|``.

    Returns
    -------
    wp.vec3
        The shaded colour (straight; the specular term is white and not scaled by ``c``).
    """
    light = sh.light
    glen = wp.length(g)
    if glen <= sh.flat_threshold:
        return color * (sh.ambient + sh.diffuse)
    n = g / glen
    ndl = wp.abs(wp.dot(n, light))
    h = light + to_eye
    hlen = wp.length(h)
    spec = float(0.0)
    if hlen > 1.0e-12 and sh.specular > 0.0:
        spec = sh.specular * wp.pow(wp.abs(wp.dot(n, h / hlen)), sh.shininess)
    return color * (sh.ambient + sh.diffuse * ndl) + wp.vec3(spec, spec, spec)


#: ``shade_half`` skips the highlight where every colour channel is at least this (2^-10) ...
SPECULAR_FLOOR = wp.constant(0.0009765625)
#: ... and ``k_s |n.h|^p`` at most this (2^-37): then the sum rounds to the channel exactly (see there)
SPECULAR_NEGLIGIBLE = wp.constant(7.275957614183426e-12)


@wp.func
def half_vector(sh: ShadingParams, to_eye: wp.vec3) -> wp.vec4:
    """``(h / |h|, y_0)`` with ``h = l + to_eye``: the unit half vector of :func:`shade`, once per ray
    (``to_eye`` is the same along a ray; ``0`` where ``|h| <= 1e-12``, the light straight behind: no
    highlight), and ``y_0 = (2^-37 / k_s)^(1 / p)``, below which :func:`shade_half` skips the highlight
    (0: never; for ``p > 1e5`` the float32 ``y_0`` is not accurate enough for the bound).

    Parameters
    ----------
    sh : ShadingParams
        The unit vector ``l`` toward the light, ``k_s`` and ``p``.
    to_eye : wp.vec3
        Unit vector toward the eye.
    """
    h = sh.light + to_eye
    hlen = wp.length(h)
    hn = wp.vec3(0.0, 0.0, 0.0)
    if hlen > 1.0e-12:
        hn = h / hlen
    y0 = float(0.0)
    if sh.specular > 0.0 and sh.shininess <= 1.0e5:
        y0 = wp.pow(SPECULAR_NEGLIGIBLE / sh.specular, 1.0 / sh.shininess)
    return wp.vec4(hn[0], hn[1], hn[2], y0)


@wp.func
def shade_half(sh: ShadingParams, color: wp.vec3, g: wp.vec3, half: wp.vec4) -> wp.vec3:
    """:func:`shade` with the half vector given (``half_vector``): the same bits, with the highlight's
    ``pow`` skipped where it cannot change them.

    With ``v = c (k_a + k_d |n.l|)`` (float32) and ``s = k_s |n.h|^p``, :func:`shade` returns
    ``fl(v_i + s)``. Where every ``v_i >= 2^-10`` and ``|n.h| < y_0`` (so ``s <= 2^-37`` up to the
    rounding of ``y_0`` and ``pow``, a factor far below 2 for ``p <= 1e5``), ``s`` is under half a unit
    in the last place of every ``v_i`` (that is at least ``2^-25 v_i >= 2^-35``), so the sum rounds to
    ``v_i``: returning ``v`` is exact.

    Parameters
    ----------
    sh : ShadingParams
        The Phong coefficients, ``l`` and the flatness threshold.
    color : wp.vec3
        The sample's TF colour ``c`` (straight).
    g : wp.vec3
        The field's gradient at the sample.
    half : wp.vec4
        ``half_vector(sh, to_eye)``.
    """
    glen = wp.length(g)
    if glen <= sh.flat_threshold:
        return color * (sh.ambient + sh.diffuse)
    n = g / glen
    ndl = wp.abs(wp.dot(n, sh.light))
    v = color * (sh.ambient + sh.diffuse * ndl)
    if sh.specular > 0.0:
        y = wp.abs(wp.dot(n, wp.vec3(half[0], half[1], half[2])))
        if y >= half[3] or wp.min(v[0], wp.min(v[1], v[2])) < SPECULAR_FLOOR:
            spec = sh.specular * wp.pow(y, sh.shininess)
            return v + wp.vec3(spec, spec, spec)
    return v
