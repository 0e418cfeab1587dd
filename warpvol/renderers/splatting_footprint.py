"""Splatting footprints: the kernel's line integral in closed form, and its radial table.

The kernel is the truncated, shifted Gaussian ``h(r) = N (exp(-k r^2) - E)`` for ``r < R``
(``k = 1 / 2 sigma^2``, ``sigma = R / 3``, ``E = exp(-k R^2)``, ``N`` the unit-volume normalisation,
:func:`kernel_normalisation`). Its line integral along a ray passing at distance ``rho`` from the
centre depends only on ``u = rho^2 = a^2 + b^2`` (the squared elliptical radius of the footprint,
Westover 1990) and has a closed form, with the half chord ``c = sqrt(R^2 - u)``:

    ``g(u) = N (sqrt(pi / k) exp(-k u) erf(c sqrt(k)) - 2 c E)``  for ``0 <= u < R^2``, else 0.

``footprint="exact"`` evaluates it per pixel (:func:`footprint_exact`); ``"table"`` looks it up in
``n`` nodes ``u_i = i R^2 / (n - 1)`` with linear interpolation (:func:`footprint_radial`), one
index, two loads and a lerp.

Error bound of the table
------------------------
``g'(u) = -k N exp(-k u) sqrt(pi / k) erf(c sqrt(k))`` (the integrand vanishes at the chord's ends)
and ``g''(u) = k N (sqrt(pi k) exp(-k u) erf(c sqrt(k)) + E / c) > 0``: ``g`` is convex, with a
bounded part ``g_s'' = k N sqrt(pi k) exp(-k u) erf(c sqrt(k))`` (largest at the cell's left node)
and an edge part ``g_e'' = k N E / c`` that is singular at ``u = R^2`` but integrable
(``g_e = (4/3) k N E (R^2 - u)^{3/2}`` plus a linear term). On a cell of width ``h = R^2 / (n - 1)``
linear interpolation errs by at most ``h^2 / 8 max |g''|`` (cells away from the edge:
``h^2 / 8 (g_s''(u_i) + k N E / c(u_{i+1}))``); on the last cell the edge part errs by at most the
``(4/27) h^{3/2}`` of ``s^{3/2}`` on ``[0, h]``, so ``h^2 / 8 g_s''(u_{n-2}) + (16/81) k N E h^{3/2}``.
:func:`table_error_bound` takes the largest over the cells; relative to the peak ``g(0)`` it does not
depend on ``R`` (``sigma = R / 3``) and is set by the first cell, ``~ h^2 g''(0) / 8``: 6.6e-4 at
64 nodes, 2.5e-6 at :data:`RADIAL_TABLE_SIZE` = 1024 (measured on 2 x 10^6 points: the same to 3
digits). The nodes are the closed form in float64, stored in float32 (relative 6e-8).
:data:`ROUNDING_ALLOWANCE` (relative to the peak) covers float32 rounding of the lookup and of the
exact evaluation; ``img.info["footprint_error_bound"]`` is the sum, relative to the peak.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import warp as wp

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: nodes of the radial table over ``u = rho^2`` in ``[0, R^2]`` (interpolation bound 2.5e-6 of the peak)
RADIAL_TABLE_SIZE = 1024
#: float32 rounding of a lookup or closed-form evaluation, relative to the peak (both are ~1e-6 or less)
ROUNDING_ALLOWANCE = 4.0e-6
#: ``footprint=`` value -> code in ``SplatParams.footprint``
FOOTPRINTS = {"table": 0, "exact": 1, "bilinear": 2}
_lock = threading.RLock()
_RADIAL = {}


def kernel_normalisation(radius, sigma):
    """``1 / int h d^3p`` for ``h(r) = exp(-r^2/2s^2) - exp(-R^2/2s^2)`` on ``r < R`` (closed form).

    Parameters
    ----------
    radius : float
        The truncation radius ``R`` in voxels.
    sigma : float
        The Gaussian's ``s`` in voxels (``R / 3`` in this method).
    """
    g = math.exp(-radius * radius / (2.0 * sigma * sigma))
    radial = sigma ** 3 * (math.sqrt(math.pi / 2.0) * math.erf(radius / (sigma * math.sqrt(2.0)))
                           - radius / sigma * g)
    return 1.0 / (4.0 * math.pi * (radial - g * radius ** 3 / 3.0))


def constants(radius):
    """``(k, N, E)`` of the kernel of radius ``R`` (``sigma = R / 3``).

    Parameters
    ----------
    radius : float
        The kernel radius ``R`` in voxels.
    """
    sigma = radius / 3.0
    k = 1.0 / (2.0 * sigma * sigma)
    return k, kernel_normalisation(radius, sigma), math.exp(-k * radius * radius)


def line_integral(u, radius):
    """The footprint ``g(u)`` in float64 (closed form of the module docstring), 0 for ``u >= R^2``.

    Parameters
    ----------
    u : array_like
        Squared distances ``rho^2`` of the ray from the kernel's centre, in voxels^2.
    radius : float
        The kernel radius ``R`` in voxels.

    Returns
    -------
    numpy.ndarray
        float64, the shape of ``u``.
    """
    k, norm, floor_value = constants(radius)
    u = np.asarray(u, dtype=np.float64)
    c = np.sqrt(np.maximum(radius * radius - u, 0.0))
    erf = np.vectorize(math.erf, otypes=[np.float64])(c * math.sqrt(k))
    value = norm * (math.sqrt(math.pi / k) * np.exp(-k * u) * erf - 2.0 * c * floor_value)
    return np.where(u < radius * radius, np.maximum(value, 0.0), 0.0)


def table_error_bound(radius, size):
    """Largest error of the linearly interpolated radial table of ``size`` nodes, relative to ``g(0)``
    (the derivation of the module docstring).

    Parameters
    ----------
    radius : float
        The kernel radius ``R`` in voxels.
    size : int
        Nodes over ``u`` in ``[0, R^2]``.
    """
    k, norm, floor_value = constants(radius)
    h = radius * radius / (size - 1)
    u = np.arange(size) * h
    c = np.sqrt(np.maximum(radius * radius - u, 0.0))
    erf = np.vectorize(math.erf, otypes=[np.float64])(c * math.sqrt(k))
    smooth = k * norm * math.sqrt(math.pi * k) * np.exp(-k * u[:-1]) * erf[:-1]  # g_s'' at each cell's left node
    cells = h * h / 8.0 * smooth
    cells[:-1] += h * h / 8.0 * k * norm * floor_value / c[1:-1]
    cells[-1] += 16.0 / 81.0 * k * norm * floor_value * h ** 1.5
    return float(cells.max() / line_integral(0.0, radius))


def slope_bound(radius):
    """``|g'(0)| / g(0)`` per unit of ``u``: the largest slope of the footprint relative to its peak
    (``|g'(u)| = k N sqrt(pi / k) exp(-k u) erf(c sqrt(k))`` falls with ``u``), so a footprint at ``u``
    off by ``delta`` moves by at most this times ``delta`` of its peak.

    Parameters
    ----------
    radius : float
        The kernel radius ``R`` in voxels.
    """
    k, norm, _ = constants(radius)
    return float(k * norm * math.sqrt(math.pi / k) * math.erf(radius * math.sqrt(k)) / line_integral(0.0, radius))


def radial_table(wp_module, radius, device, size=RADIAL_TABLE_SIZE):
    """The radial footprint table ``g(u_i)``, ``u_i = i R^2 / (size - 1)``, as float32 (cached).

    Parameters
    ----------
    wp_module : module
        The ``warp`` module.
    radius : float
        The kernel radius ``R`` in voxels.
    device : str
        The Warp device.
    size : int, optional
        Nodes (default :data:`RADIAL_TABLE_SIZE`).

    Returns
    -------
    warp.array
        float32 ``(size,)``.
    """
    key = (float(radius), int(size), device)
    with _lock:
        if key not in _RADIAL:
            nodes = line_integral(np.arange(size) * (radius * radius / (size - 1)), radius)
            _RADIAL[key] = wp_module.array(nodes.astype(np.float32), dtype=float, device=device)
            while len(_RADIAL) > 8:
                _RADIAL.pop(next(iter(_RADIAL)))
        return _RADIAL[key]


@wp.func
def footprint_radial(radial: wp.array(dtype=float), scale: float, last: int, u: float) -> float:
    """Linear lookup of the radial table at ``u = a^2 + b^2 < R^2``.

    Parameters
    ----------
    radial : wp.array(dtype=float)
        :func:`radial_table`.
    scale : float
        ``(n - 1) / R^2``, cells per unit of ``u``.
    last : int
        ``n - 2``, the last cell.
    u : float
        The squared offset, ``0 <= u < R^2``.
    """
    x = u * scale
    i = wp.min(int(x), last)
    return wp.lerp(radial[i], radial[i + 1], wp.min(x - float(i), 1.0))


@wp.func
def footprint_exact(r2: float, k: float, norm: float, floor_value: float, u: float) -> float:
    """The closed-form line integral ``g(u)`` in float32, for ``u < R^2``.

    Parameters
    ----------
    r2 : float
        ``R^2``.
    k : float
        ``1 / 2 sigma^2``.
    norm : float
        The kernel's unit-volume normalisation ``N``.
    floor_value : float
        ``E = exp(-k R^2)``.
    u : float
        The squared offset.
    """
    c = wp.sqrt(wp.max(r2 - u, 0.0))
    sk = wp.sqrt(k)
    value = norm * (1.7724538509055159 / sk * wp.exp(-k * u) * wp.erf(c * sk) - 2.0 * c * floor_value)
    return wp.max(value, 0.0)


@wp.func
def footprint_vectors(perspective: int, ray_o: wp.vec3, ray_a: wp.vec3, ray_b: wp.vec3, ray_c: wp.vec3,
                      p: wp.vec3, px: float, py: float):
    """``m0, ap, bp`` with ``u = |m0 + ap dx + bp dy|^2 / |n|^2`` for the pixel ``(px + dx, py + dy)``.

    ``u`` is the squared distance (index space) of voxel ``p`` from the pixel's ray, ``|w x n|^2 / |n|^2``
    with ``w = p - eye`` and ``n = ray_a x + ray_b y + ray_c`` its direction (perspective), or
    ``|(p - o) x c|^2`` with ``o = ray_o + ray_a x + ray_b y`` (orthographic, ``|c| = 1``); the cross
    product is affine in the pixel offset from the projected centre ``(px, py)`` (the vectors of
    ``splatting_spans.span_conic``), so a row costs 3 multiply-adds per pixel and no loads.

    Parameters
    ----------
    perspective : int
        Nonzero for a perspective camera.
    ray_o, ray_a, ray_b, ray_c : wp.vec3
        The index-space pixel rays of ``SplatParams``.
    p : wp.vec3
        The voxel's index.
    px, py : float
        Its projected centre in pixels.
    """
    if perspective != 0:
        w = p - ray_o
        return wp.cross(w, ray_a * px + ray_b * py + ray_c), wp.cross(w, ray_a), wp.cross(w, ray_b)
    return (wp.cross(p - ray_o - ray_a * px - ray_b * py, ray_c), wp.cross(ray_c, ray_a),
            wp.cross(ray_c, ray_b))
