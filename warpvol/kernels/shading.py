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


@wp.func
def half_vector(sh: ShadingParams, to_eye: wp.vec3) -> wp.vec4:
    """``(h / |h|, |h|)`` with ``h = l + to_eye``: the unit half vector of :func:`shade`, once per ray
    (``to_eye`` is the same along a ray); ``|h| <= 1e-12`` (light straight behind) means no highlight.

    Parameters
    ----------
    sh : ShadingParams
        The unit vector ``l`` toward the light.
    to_eye : wp.vec3
        Unit vector toward the eye.
    """
    h = sh.light + to_eye
    hlen = wp.length(h)
    hn = wp.vec3(0.0, 0.0, 0.0)
    if hlen > 1.0e-12:
        hn = h / hlen
    return wp.vec4(hn[0], hn[1], hn[2], hlen)


@wp.func
def shade_half(sh: ShadingParams, color: wp.vec3, g: wp.vec3, half: wp.vec4) -> wp.vec3:
    """:func:`shade` with the half vector given (``half_vector``): the same operations, so the same bits.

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
    spec = float(0.0)
    if half[3] > 1.0e-12 and sh.specular > 0.0:
        spec = sh.specular * wp.pow(wp.abs(wp.dot(n, wp.vec3(half[0], half[1], half[2]))), sh.shininess)
    return color * (sh.ambient + sh.diffuse * ndl) + wp.vec3(spec, spec, spec)
