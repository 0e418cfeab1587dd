"""Row spans of splat footprints: the conic that bounds a voxel's footprint on the image.

A pixel's footprint value is non-zero only where its ray passes within the kernel radius ``R`` of
the voxel (in index space). That set is the inside of a conic in pixel coordinates; widened to a
radius ``R' = R (1 + 2^-7) + 4e-6 L`` (``L`` the scene's extent in voxels, ``splatting.SPAN_WIDENING``
and ``SPAN_ROUNDING``), it contains every pixel that passes the splat kernel's float32 test
``a^2 + b^2 < R^2`` (the rounding of ``a`` and ``b`` is below ``1e-6 L``), so evaluating only its spans
leaves the image bit-identical (``tests/test_splatting.py`` compares it with whole bounding boxes).

The conic is written about the voxel's projected centre, where every term is of the footprint's
size, so it is evaluated in float32 without cancellation; each row's span is the interval between
the roots of a quadratic, widened by ``SPAN_SLACK`` pixels.
"""

import warp as wp

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: pixels added on each side of a footprint row's span (beyond the widened radius)
SPAN_SLACK = wp.constant(1.0e-3)


@wp.func
def span_conic(perspective: int, ray_o: wp.vec3, ray_a: wp.vec3, ray_b: wp.vec3, ray_c: wp.vec3, r2: float,
               p: wp.vec3, px: float, py: float):
    """The conic bounding the footprint of voxel ``p`` about its projected centre ``(px, py)``.

    A pixel at ``(px + dx, py + dy)`` (continuous pixel coordinates) sees ``p`` within the widened
    radius ``R'`` (``R'^2 = r2``) iff ``|m0 + ap dx + bp dy|^2 < R'^2 |n0 + A dx + B dy|^2``:
    perspective, ``w x q`` with ``w = p - eye`` and ``q`` the pixel's index-space ray direction
    (``|w x q| / |q|`` is the distance of ``p`` from the ray), ``A = ray_a``, ``B = ray_b``;
    orthographic, ``(p - o) x q`` with ``o`` the pixel's ray origin, ``A = B = 0`` and ``n0 = q``.
    Centred, every term is of the footprint's size (no cancellation). Expanded, the pixel is inside
    iff ``alpha dx^2 + beta dx + gamma < 0`` with ``beta = b0 + b1 dy``, ``gamma = g0 + g1 dy + g2 dy^2``.

    Parameters
    ----------
    perspective : int
        Nonzero for a perspective camera.
    ray_o, ray_a, ray_b, ray_c : wp.vec3
        The index-space pixel rays (``SplatParams``): perspective from the eye ``ray_o`` along
        ``ray_a x + ray_b y + ray_c``, orthographic from ``ray_o + ray_a x + ray_b y`` along the unit ``ray_c``.
    r2 : float
        ``R'^2``.
    p : wp.vec3
        The voxel's index.
    px, py : float
        Its projected centre in pixels.

    Returns
    -------
    wp.vec3
        ``(alpha, b0, b1)``.
    wp.vec3
        ``(g0, g1, g2)``.
    """
    if perspective != 0:
        w = p - ray_o
        n0 = ray_a * px + ray_b * py + ray_c
        ap = wp.cross(w, ray_a)
        bp = wp.cross(w, ray_b)
        m0 = wp.cross(w, n0)
        A = ray_a
        B = ray_b
        return (wp.vec3(wp.dot(ap, ap) - r2 * wp.dot(A, A), 2.0 * (wp.dot(ap, m0) - r2 * wp.dot(A, n0)),
                        2.0 * (wp.dot(ap, bp) - r2 * wp.dot(A, B))),
                wp.vec3(wp.dot(m0, m0) - r2 * wp.dot(n0, n0), 2.0 * (wp.dot(bp, m0) - r2 * wp.dot(B, n0)),
                        wp.dot(bp, bp) - r2 * wp.dot(B, B)))
    ap = wp.cross(ray_c, ray_a)
    bp = wp.cross(ray_c, ray_b)
    m0 = wp.cross(p - ray_o - ray_a * px - ray_b * py, ray_c)
    return (wp.vec3(wp.dot(ap, ap), 2.0 * wp.dot(ap, m0), 2.0 * wp.dot(ap, bp)),
            wp.vec3(wp.dot(m0, m0) - r2, 2.0 * wp.dot(bp, m0), wp.dot(bp, bp)))


@wp.func
def span_rows(c1: wp.vec3, c2: wp.vec3, py: float, ra: int, rb: int) -> wp.vec2i:
    """Rows within ``[ra, rb]`` that can meet the conic of :func:`span_conic`: those where the
    discriminant ``beta^2 - 4 alpha gamma`` (quadratic in ``dy``) can be ``>= 0``; ``[ra, rb]``
    unchanged unless the conic is an ellipse, ``(1, 0)`` when none.

    Parameters
    ----------
    c1, c2 : wp.vec3
        :func:`span_conic`'s coefficients.
    py : float
        The projected centre's row coordinate.
    ra, rb : int
        The footprint's bounding box rows.
    """
    alpha = c1[0]
    d2 = c1[2] * c1[2] - 4.0 * alpha * c2[2]
    d1 = 2.0 * c1[1] * c1[2] - 4.0 * alpha * c2[1]
    d0 = c1[1] * c1[1] - 4.0 * alpha * c2[0]
    if not (alpha > 0.0 and d2 < 0.0):
        return wp.vec2i(ra, rb)
    disc = d1 * d1 - 4.0 * d2 * d0
    if disc < 0.0:
        return wp.vec2i(1, 0)
    root = wp.sqrt(disc)
    inv = 0.5 / d2  # < 0
    lo = py + (-d1 + root) * inv - 0.5 - SPAN_SLACK
    hi = py + (-d1 - root) * inv - 0.5 + SPAN_SLACK
    return wp.vec2i(wp.max(ra, int(wp.ceil(wp.max(lo, float(ra) - 1.0)))),
                    wp.min(rb, int(wp.floor(wp.min(hi, float(rb) + 1.0)))))


@wp.func
def span_columns(c1: wp.vec3, c2: wp.vec3, px: float, dy: float, ca: int, cb: int) -> wp.vec2i:
    """Columns within ``[ca, cb]`` whose pixel centres lie in the conic of :func:`span_conic` on the
    row ``dy`` below the projected centre (a superset of those that pass ``a^2 + b^2 < R^2``);
    ``[ca, cb]`` unchanged unless ``alpha > 0``, ``(1, 0)`` when none.

    Parameters
    ----------
    c1, c2 : wp.vec3
        :func:`span_conic`'s coefficients.
    px : float
        The projected centre's column coordinate.
    dy : float
        The row's pixel-centre coordinate minus the centre's.
    ca, cb : int
        The footprint's bounding box columns.
    """
    alpha = c1[0]
    if not (alpha > 0.0):
        return wp.vec2i(ca, cb)
    beta = c1[1] + c1[2] * dy
    disc = beta * beta - 4.0 * alpha * (c2[0] + dy * (c2[1] + c2[2] * dy))
    if disc < 0.0:
        return wp.vec2i(1, 0)
    inv = 0.5 / alpha
    mid = px - beta * inv - 0.5
    half = wp.sqrt(disc) * inv + SPAN_SLACK
    return wp.vec2i(wp.max(ca, int(wp.ceil(wp.max(mid - half, float(ca) - 1.0)))),
                    wp.min(cb, int(wp.floor(wp.min(mid + half, float(cb) + 1.0)))))
