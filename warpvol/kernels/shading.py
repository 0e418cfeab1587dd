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
    """``c (k_a + k_d |n.l|) + k_s |n.h|^p`` (two-sided); flat regions get ``c (k_a + k_d)``."""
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
