"""Blinn-Phong shading of a volume sample (Phong 1975; Blinn 1977), normal = normalised gradient.

The highlight ``y^p`` (``y = |n.h|``, ``p`` the shininess) is :func:`highlight`: for an integer
``1 <= p <= SQUARING_MAX`` (``ShadingParams.power``, set by :func:`highlight_power`) exponentiation by
squaring in float64, rounded once to float32; any other ``p`` calls ``powf``. Bound (Higham, *Accuracy
and Stability of Numerical Algorithms*, 2002, sec. 3.1: a product of ``p`` factors formed by any
chain of ``p - 1`` multiplications carries a relative error of at most ``gamma_{p-1}``): with
``u_d = 2^-53`` the float64 chain is within ``(p - 1) u_d / (1 - (p - 1) u_d) < 2^-36`` of ``y^p``
relative for ``p <= 2^16``, under ``2^-12`` of a float32 ulp (an ulp is more than ``2^-24 y^p``), so the
one rounding to float32 lands on one of the two floats around ``y^p``: within 1 ulp, the accuracy
class of glibc's ``powf`` (0.82 ulp, its stated bound); results below float64's normal range are far
below float32's smallest subnormal and round to 0 either way. So ``P_squaring - P_powf`` is at most
2 float32 ulps of ``y^p`` (``<= 4 u y^p``, ``u = 2^-24``; ``+ 2^-148`` for a subnormal ``y^p``).

Per sample, through ``s = fl(k_s P)`` and ``fl(v_i + s)`` (each rounding that sees a changed input
may round to the other neighbour: at most one ulp of its result, ``<= 2 u |result|``)::

    |lit_squaring - lit_powf| <= u (6 k_s + 2 L),   L = (k_a + k_d) c_max + k_s (the largest lit channel)

and per pixel of emission-absorption (front or back to front, any classification) and of the
isosurface, where the compositing weights sum to at most 1, with ``n`` samples on the ray (each
compositing step that sees a changed input rounds its ``<= 3`` products and its sum)::

    |pixel_squaring - pixel_powf| <= u (7 (k_s + L) + 2 (L + 1) (n + 1))

(:func:`highlight_bound`; ``raycast`` records ``info["highlight"]`` = ``"squaring"`` or ``"pow"`` and
this bound with ``n`` the most samples of any ray as ``info["highlight_bound"]``; ``None`` for the
emission and scattering models, whose weights are not bounded by 1: there it scales with their
emission weights). ``HIGHLIGHT = "pow"`` (module switch, read when the parameters are built) forces
``powf`` everywhere, the images before session 11.
"""

import math

import warp as wp

#: ``"squaring"`` (default): an integer shininess up to ``SQUARING_MAX`` by :func:`highlight`'s squaring;
#: ``"pow"``: always ``powf`` (for tests and comparisons; read by :func:`highlight_power`)
HIGHLIGHT = "squaring"
#: The largest shininess raised by squaring (2^16: at most 16 squarings and 16 products; the bound holds)
SQUARING_MAX = 65536
#: float32's unit roundoff ``u`` (half an ulp of 1)
UNIT_ROUNDOFF = 2.0 ** -24


def highlight_power(shininess):
    """``ShadingParams.power``: the integer shininess raised by squaring, or 0 for ``powf``.

    Parameters
    ----------
    shininess : float
        The Phong exponent ``p`` (``Phong.shininess``, at least 1).

    Returns
    -------
    int
        ``p`` where ``HIGHLIGHT == "squaring"`` and ``p`` is an integer in ``[1, SQUARING_MAX]``; else 0.
    """
    if HIGHLIGHT not in ("squaring", "pow"):
        raise ValueError(f"shading.HIGHLIGHT must be 'squaring' or 'pow', got {HIGHLIGHT!r}")
    p = float(shininess)
    if HIGHLIGHT == "squaring" and math.isfinite(p) and p == math.floor(p) and 1.0 <= p <= SQUARING_MAX:
        return int(p)
    return 0


def highlight_bound(ambient, diffuse, specular, color_max, samples):
    """The per-pixel bound of the module docstring between the squared and the ``powf`` highlight.

    Parameters
    ----------
    ambient, diffuse, specular : float
        ``k_a``, ``k_d``, ``k_s``.
    color_max : float
        The largest TF colour channel ``c_max``.
    samples : int or numpy.ndarray
        The samples ``n`` of a ray (the most of any ray, or one per pixel).

    Returns
    -------
    float or numpy.ndarray
        ``u (7 (k_s + L) + 2 (L + 1) (n + 1))`` with ``L = (k_a + k_d) c_max + k_s``, ``u = 2^-24``.
    """
    lit = (abs(ambient) + abs(diffuse)) * abs(color_max) + abs(specular)
    return UNIT_ROUNDOFF * (7.0 * (abs(specular) + lit) + 2.0 * (lit + 1.0) * (samples + 1))


def highlight_info(phong, model, samples):
    """``info["highlight"]`` and ``info["highlight_bound"]`` of a shaded ray-cast image.

    Parameters
    ----------
    phong : Phong
        The ``shading`` option.
    model : str
        The optical model.
    samples : int
        The most samples of any ray.

    Returns
    -------
    dict
        ``"highlight"``: ``"squaring"`` or ``"pow"``; ``"highlight_bound"``: the largest pixel difference
        from the ``powf`` image (:func:`highlight_bound`, TF colours in [0, 1]); 0 where ``powf`` runs or
        the model is absorption (black), ``None`` for emission and scattering.
    """
    squaring = highlight_power(phong.shininess) > 0
    bound = None
    if not squaring or model == "absorption":
        bound = 0.0
    elif model in ("emission_absorption", "isosurface"):
        bound = highlight_bound(phong.ambient, phong.diffuse, phong.specular, 1.0, samples)
    return {"highlight": "squaring" if squaring else "pow", "highlight_bound": bound}


@wp.struct
class ShadingParams:
    enabled: int
    ambient: float
    diffuse: float
    specular: float
    shininess: float
    light: wp.vec3  # unit vector toward the light (a headlight is -view direction, see Phong.light_vector)
    flat_threshold: float  # |g| at or below this is "flat": no normal
    power: int  # highlight_power(shininess): > 0 raises |n.h| by squaring, 0 calls powf


@wp.func
def highlight(y: float, shininess: float, power: int) -> float:
    """``y^p``: by squaring in float64 for ``power = p > 0`` (rounded once to float32: within 1 ulp,
    module docstring), else ``powf(y, shininess)``.

    Parameters
    ----------
    y : float
        The base ``|n.h|`` (``>= 0``).
    shininess : float
        ``p`` as a float (the ``powf`` route).
    power : int
        ``ShadingParams.power``: ``p`` as an integer, or 0.
    """
    if power > 0:
        b = wp.float64(y)
        r = wp.float64(1.0)
        e = power
        while e > 1:
            if (e & 1) != 0:
                r = r * b
            b = b * b
            e = e >> 1
        return wp.float32(r * b)
    return wp.pow(y, shininess)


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
        spec = sh.specular * highlight(wp.abs(wp.dot(n, h / hlen)), sh.shininess, sh.power)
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
            spec = sh.specular * highlight(y, sh.shininess, sh.power)
            return v + wp.vec3(spec, spec, spec)
    return v
