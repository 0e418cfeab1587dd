"""Independent float64 numpy reference of the discrete volume-rendering integrator.

This module implements ``docs/integrator.md`` literally, in float64, vectorised over rays (a Python
loop over the segment index, numpy arrays over a chunk of rays). It is slow and exact to the spec:
every Warp method is tested against it, and it is tested against the closed forms of
``warpvol.scenes``.

The discretisation (summary of ``docs/integrator.md``)
------------------------------------------------------
A ray ``x(t) = o + t d`` (``d`` unit, ``t`` the distance from ``o``) is clipped to the box of voxel
centres ``vol.bounds``: ``t_in = max(0, entry)``, ``t_out = exit``, a miss when ``t_out <= t_in``.
With step ``h`` the ray is cut on the *global* grid ``b_j = j h`` into segments

.. math:: S_j = [a_j, e_j] = [\\max(j h, t_{in}), \\min((j+1) h, t_{out})],
          \\qquad j = \\lfloor t_{in}/h \\rfloor \\dots \\lceil t_{out}/h \\rceil - 1,

keeping those with ``l_j = e_j - a_j > 0``. They partition ``[t_in, t_out]`` exactly, so a
homogeneous medium is exact for every step. Each segment is classified at its midpoint (post / pre)
or from its two end scalars (pre-integration) and gives an opacity ``alpha_j = 1 - exp(-kappa_j l_j)``
and premultiplied colour ``c_j alpha_j``, composited with the over operator

.. math:: C \\mathrel{+}= (1 - A)\\, c_j \\alpha_j, \\qquad A \\mathrel{+}= (1 - A)\\, \\alpha_j

(front to back), which is the Riemann sum of the emission-absorption integral
:math:`C = \\int c\\,\\kappa\\, e^{-\\int_0^t \\kappa}\\, dt` (Max 1995). Extinction is
``kappa = -ln(1 - a) / unit_distance`` of the TF opacity ``a`` (``a >= 1``: ``1e6 / unit_distance``).

Choices where ``docs/integrator.md`` is silent
----------------------------------------------
1. **Rays parallel to a box face** (a direction component exactly 0): the ray is inside that slab
   when ``lo <= o <= hi`` (inclusive), else it misses. Rays along the boundary planes of the box
   (e.g. the outermost pixel columns of :func:`warpvol.scenes.orthographic_axis_camera`) hit.
2. **Pre-integration, end without material**: a segment end with material fraction 0 takes the
   scalar of the other end; when both ends have none the segment has no material
   (``alpha = C = 0``). The table lookup clamps ``s_f, s_b`` to the table domain ``D``; when
   ``D`` is a single point it is widened to ``[D_lo, D_lo + 1]``. ``C' = 0`` where the table
   ``alpha = 0`` (there ``C = 0`` as well, since ``C <= max(c) alpha``).
3. **Pre-integration table**: ``dD = (D_hi - D_lo) / (N - 1)`` (nodes at both ends of ``D``) and
   the lookup interpolates the four entries ``(C_r, C_g, C_b, alpha)`` bilinearly, index
   ``[front, back]``. ``alpha`` is exact (closed-form antiderivative of ``kappa`` over the
   piecewise-linear TF); the colour integral cuts each entry at ``substeps`` (default 32) uniform
   points and at the TF control scalars (each TF piece cut 8 more times), integrating each part
   with exact transmittance (see :func:`preintegration_table`; entries good to ~1e-6).
4. **Isosurface**: the bracket ``[t_lo, t_hi]`` found on the chain is bisected 12 times, keeping the
   half whose ends differ in ``(s >= iso)``; a bisection sample without material counts as
   "below" (``s >= iso`` is False). ``t* = (t_lo + t_hi) / 2`` of the final bracket.
5. **Gradient**: ``f`` is the reconstructed field with the material-fraction rule and ``f = 0`` where
   a sample has no material. Offsets are clamped to the box through the index clamp; the divisor
   stays ``2 d`` (central) or ``d`` (forward) at the border, literally as the spec writes it.
6. **Phong**: the light is ``shading.light_vector(cam)`` (``-cam.direction`` for the headlight, the
   same for every pixel); without a camera (:func:`integrate_ray`) the headlight is ``-d``. Where
   ``l + v = 0`` the half vector is undefined and the highlight is 0. Shading applies to
   emission-absorption, emission, scattering (``c`` is shaded, then multiplied by
   ``ambient + T_L``) and isosurfaces; with pre-integration the segment colour is shaded as
   ``Phong(C_j / alpha_j) alpha_j`` with the gradient at the segment midpoint.
7. **Scattering**: shadow rays start at the segment midpoint ``x_j``, are clipped to the box with the
   same slab test (``t_in = 0`` for a point inside) and use the shadow step ``h_s`` (default ``h``)
   and the render's interpolation; extinction is post-classified ``m kappa(a(s))`` whatever the
   primary classification. ``light_direction=None`` means :func:`default_light_direction`.
8. **Option checks**: options that have no effect for a model (``level``, ``light_direction``,
   ``ambient != 0``, ``shadow_step``, ``shading``, ``early_termination``) raise ``ValueError``;
   classification must be ``"post"`` for mip / minip / average / isosurface, and pre-integration
   is available for emission-absorption and absorption only; early termination needs front-to-back
   compositing. ``gradient`` and ``preintegration_table_size`` are accepted (and ignored) where they
   do not matter. ``compositing`` is accepted for every model (the projections do not depend on it).

References
----------
Levoy, "Display of surfaces from volume data", IEEE CG&A 8(3), 1988.
Max, "Optical models for direct volume rendering", IEEE TVCG 1(2), 1995.
Engel, Kraus & Ertl, "High-quality pre-integrated volume rendering using hardware-accelerated pixel
shading", Graphics Hardware 2001.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import NamedTuple

import numpy as np

from . import _deprecate, _validate
from .camera import Camera
from .color import DEFAULT_COLOR_SPACE, check_color_space, linear_transfer_function
from .image import Image
from .lighting import Phong
from .transfer import TransferFunction, extinction_from_opacity
from .volume import Volume

__all__ = ["render", "render_arrays", "integrate_ray", "converged", "preintegration_table",
           "extinction_integral",
           "default_light_direction", "ray_box", "segments", "ReferenceResult",
           "MODELS", "BISECTION_STEPS"]

MODELS = ("emission_absorption", "absorption", "emission", "mip", "minip", "average", "isosurface",
          "scattering")
INTERPOLATIONS = ("trilinear", "nearest")
CLASSIFICATIONS = ("post", "pre", "preintegrated")
COMPOSITINGS = ("front_to_back", "back_to_front")
GRADIENTS = ("central", "forward")

#: Bisection steps refining an isosurface crossing (docs/integrator.md).
BISECTION_STEPS = 12
#: Rays per vectorised chunk (bounds the memory to a few arrays of this length).
CHUNK = 16384
#: Rays per chunk for scattering, and shadow rays traced together.
SCATTERING_CHUNK = 1024
SHADOW_BATCH = 65536
#: Most segments one ray may be cut into (guards against a step that would never finish).
MAX_SEGMENTS = 1 << 24

_INTEGRATING = ("emission_absorption", "absorption", "emission", "scattering")
_PROJECTIONS = ("mip", "minip", "average")
_TERMINATING = ("emission_absorption", "absorption", "scattering")
_SHADED = ("emission_absorption", "emission", "scattering", "isosurface")
_CLASSIFICATIONS_FOR = {"emission_absorption": CLASSIFICATIONS, "absorption": CLASSIFICATIONS,
                        "emission": ("post", "pre"), "scattering": ("post", "pre")}


class ReferenceResult(NamedTuple):
    """Float64 output of :func:`render_arrays`.

    Attributes
    ----------
    rgba : ndarray, shape (H, W, 4), float64
        Premultiplied colour and opacity.
    scalar : ndarray, shape (H, W), float64, or None
        mip / minip / average: the projected scalar, NaN where no sample had material.
    depth : ndarray, shape (H, W), float64, or None
        isosurface: distance ``t*`` of the first crossing, ``inf`` on a miss.
    info : dict
        ``method="reference"``, the options used, seconds, samples, rays.
    """

    rgba: np.ndarray
    scalar: np.ndarray | None
    depth: np.ndarray | None
    info: dict


# --- geometry ---------------------------------------------------------------------------------
def default_light_direction(cam):
    """Default scattering light: ``normalize(up - right - forward)`` of ``cam.basis``.

    The light sits above, to the left of and behind the viewer (the vector points *toward* it).

    Parameters
    ----------
    cam : Camera

    Returns
    -------
    ndarray, shape (3,)
        Unit world vector toward the light.
    """
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
    right, up, forward = cam.basis
    v = up - right - forward
    return v / np.linalg.norm(v)


def ray_box(lo, hi, origins, directions):
    """Slab test of rays against the box ``[lo, hi]`` (Kay & Kajiya 1986).

    Parameters
    ----------
    lo, hi : array_like, shape (3,)
        Box corners.
    origins, directions : array_like, shape (..., 3)
        Ray origins and directions (broadcast against each other).

    Returns
    -------
    t_in, t_out : ndarray, shape (...)
        ``t_in = max(0, entry)`` and ``t_out = exit`` in units of ``|direction|``.
    hit : ndarray of bool, shape (...)
        ``t_out > t_in``.

    Notes
    -----
    A direction component exactly 0 makes the ray parallel to that pair of faces: it is inside the
    slab when ``lo <= o <= hi`` (inclusive) and misses otherwise.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    o, d = np.broadcast_arrays(np.asarray(origins, dtype=np.float64), np.asarray(directions, dtype=np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    parallel = d == 0.0
    inside = (o >= lo) & (o <= hi)
    near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_in = np.maximum(near.max(axis=-1), 0.0)
    t_out = far.min(axis=-1)
    return t_in, t_out, t_out > t_in


def segments(t_in, t_out, step):
    """The segments ``[a_j, e_j]`` of one ray on the global step grid (docs/integrator.md).

    Parameters
    ----------
    t_in, t_out : float
        The clipped ray interval.
    step : float
        The step ``h``.

    Returns
    -------
    a, e : ndarray, shape (n,)
        Segment starts and ends, only segments with ``e - a > 0``; they partition ``[t_in, t_out]``.
    """
    t_in, t_out, step = float(t_in), float(t_out), float(step)
    if not t_out > t_in:
        return np.zeros(0), np.zeros(0)
    j = np.arange(np.floor(t_in / step), np.ceil(t_out / step), dtype=np.float64)
    a = np.maximum(j * step, t_in)
    e = np.minimum((j + 1.0) * step, t_out)
    keep = e > a
    return a[keep], e[keep]


# --- the field ----------------------------------------------------------------------------------
_CORNERS = [(cx, cy, cz) for cz in (0, 1) for cy in (0, 1) for cx in (0, 1)]


class _Field:
    """Reconstruction of ``vol`` at world points with the material-fraction rule."""

    def __init__(self, vol, interpolation, tf=None, pre=False):
        nz, ny, nx = vol.shape
        self.n = np.array([nx, ny, nz], dtype=np.int64)
        self.max_index = (self.n - 1).astype(np.float64)
        self.origin = vol.origin
        self.spacing = vol.spacing
        self.stride = np.array([1, nx, nx * ny], dtype=np.int64)
        self.offsets = [int(np.dot(c, self.stride)) for c in _CORNERS]
        valid = vol.finite_mask.ravel()
        with np.errstate(invalid="ignore"):
            raw = np.asarray(vol.data, dtype=np.float64).ravel()
        self.valid = valid.astype(np.float64)
        self.values = np.where(valid, raw, 0.0)
        self.trilinear = interpolation == "trilinear"
        self.premult = None
        if pre:
            # Classify every voxel into premultiplied (r a, g a, b a, a), zero where invalid
            q = tf(np.where(valid, raw, np.nan))
            q[:, :3] *= q[:, 3:4]
            self.premult = q

    def weights(self, x):
        """Flat voxel indices and filter weights at world points ``x`` (N, 3)."""
        p = np.clip((x - self.origin) / self.spacing, 0.0, self.max_index)
        if not self.trilinear:
            i = np.minimum(np.floor(p + 0.5), self.max_index).astype(np.int64)
            return [(i @ self.stride, np.ones(len(x)))]
        i0 = np.minimum(np.floor(p), self.max_index - 1.0)
        f = p - i0
        g = 1.0 - f
        base = i0.astype(np.int64) @ self.stride
        out = []
        for (cx, cy, cz), off in zip(_CORNERS, self.offsets):
            w = (f[:, 0] if cx else g[:, 0]) * (f[:, 1] if cy else g[:, 1]) * (f[:, 2] if cz else g[:, 2])
            out.append((base + off, w))
        return out

    def sample(self, x):
        """``(s, m)``: scalar (NaN where ``m = 0``) and material fraction at world points ``x``."""
        num = np.zeros(len(x))
        m = np.zeros(len(x))
        for idx, w in self.weights(x):
            num += w * self.values[idx]
            m += w * self.valid[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(m > 0.0, num / np.where(m > 0.0, m, 1.0), np.nan)
        return s, m

    def value(self, x):
        """The reconstructed field for finite differences: ``s`` with 0 where there is no material."""
        s, m = self.sample(x)
        return np.where(m > 0.0, s, 0.0)

    def sample_premultiplied(self, x):
        """Pre-classified ``(r a, g a, b a, a)`` interpolated with the filter weights, (N, 4)."""
        out = np.zeros((len(x), 4))
        for idx, w in self.weights(x):
            out += w[:, None] * self.premult[idx]
        return out

    def gradient(self, x, scheme):
        """World-space finite-difference gradient of :meth:`value` at ``x`` (N, 3)."""
        g = np.empty((len(x), 3))
        f0 = self.value(x) if scheme == "forward" else None
        for a in range(3):
            e = np.zeros(3)
            e[a] = self.spacing[a]
            fp = self.value(x + e)
            if scheme == "central":
                g[:, a] = (fp - self.value(x - e)) / (2.0 * self.spacing[a])
            else:
                g[:, a] = (fp - f0) / self.spacing[a]
        return g


def _phong(color, g, light, to_eye, phong, flat_threshold):
    """Blinn-Phong ``c (k_a + k_d |n.l|) + k_s |n.h|^p``; ``c (k_a + k_d)`` where ``|g| <= threshold``.

    ``light`` is (3,) or (N, 3); ``to_eye`` is (N, 3).
    """
    light = np.broadcast_to(light, to_eye.shape)
    glen = np.linalg.norm(g, axis=1)
    flat = glen <= flat_threshold
    n = g / np.where(flat, 1.0, glen)[:, None]
    ndl = np.abs(np.sum(n * light, axis=1))
    hv = light + to_eye
    hlen = np.linalg.norm(hv, axis=1)
    hdir = hv / np.where(hlen > 0.0, hlen, 1.0)[:, None]
    spec = np.where(hlen > 0.0, np.abs(np.sum(n * hdir, axis=1)) ** phong.shininess, 0.0)
    lit = color * (phong.ambient + phong.diffuse * ndl)[:, None] + (phong.specular * spec)[:, None]
    flat_col = color * (phong.ambient + phong.diffuse)
    return np.where(flat[:, None], flat_col, lit)


# --- pre-integration ----------------------------------------------------------------------------
def _mean_log(a, b):
    """Mean of ``ln w`` over ``w`` linear between ``a`` and ``b`` (>= 0, not both 0), stably.

    ``(b ln b - a ln a) / (b - a) - 1`` written as ``ln h + r log1p(x) / x - 1`` with ``h`` the larger,
    ``r`` the ratio of the smaller to it and ``x = r - 1`` (limit ``ln a`` for ``a = b``).
    """
    hi = np.maximum(a, b)
    lo = np.minimum(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = lo / hi
        x = (lo - hi) / hi
        ratio = np.where(x == 0.0, 1.0, np.log1p(x) / np.where(x == 0.0, 1.0, x))
        out = np.log(hi) + r * ratio - 1.0
        out = np.where(x == 0.0, np.log(hi), out)
        return np.where(lo == 0.0, np.log(hi) - 1.0, out)


def extinction_integral(tf, s):
    """Exact antiderivative ``K(s) = int_{s_0}^{s} kappa(sigma) d sigma`` of the TF extinction.

    Parameters
    ----------
    tf : TransferFunction
    s : array_like
        Scalars (finite).

    Returns
    -------
    ndarray
        ``K(s)`` with ``s_0`` the first control scalar (negative below it).

    Notes
    -----
    On a TF piece ``[x_p, x_{p+1}]`` the opacity is linear, so ``w = 1 - a`` is linear and
    ``int -ln(w) / u`` has the closed form ``-(L / u) theta * mean(ln w)`` with
    ``mean(ln w) = (G(w_theta) - G(w_p)) / (w_theta - w_p)``, ``G(w) = w ln w - w``. A piece with
    ``a = 1`` at both ends is opaque (``kappa = 1e6 / u``); a single end at ``a = 1`` is an integrable
    logarithmic singularity. Outside the control points ``kappa`` is constant.
    """
    from .transfer import OPAQUE_OPTICAL_DEPTH

    s = np.asarray(s, dtype=np.float64)
    xs = tf.points[:, 0]
    w = np.clip(1.0 - tf.points[:, 4], 0.0, 1.0)
    u = tf.unit_distance
    k_end = extinction_from_opacity(tf.points[[0, -1], 4], u)
    if len(xs) == 1:
        return (s - xs[0]) * k_end[0]
    L = np.diff(xs)
    opaque = (w[:-1] == 0.0) & (w[1:] == 0.0)
    full = np.where(L > 0, L * np.where(opaque, OPAQUE_OPTICAL_DEPTH, -_mean_log(w[:-1], np.where(opaque, 1.0, w[1:]))), 0.0) / u
    K_cum = np.concatenate([[0.0], np.cumsum(full)])
    p = np.clip(np.searchsorted(xs, s, side="right") - 1, 0, len(xs) - 2)
    Lp = L[p]
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.where(Lp > 0, (s - xs[p]) / np.where(Lp > 0, Lp, 1.0), 0.0)
    theta = np.clip(theta, 0.0, 1.0)
    w_t = w[p] + theta * (w[p + 1] - w[p])
    op = opaque[p]
    with np.errstate(invalid="ignore"):
        inner = np.where(op, OPAQUE_OPTICAL_DEPTH, -_mean_log(w[p], np.where(op, 1.0, w_t)))
    inner = np.where(theta > 0.0, inner, 0.0)
    K = K_cum[p] + Lp * theta * inner / u
    K = np.where(s < xs[0], (s - xs[0]) * k_end[0], K)
    return np.where(s >= xs[-1], K_cum[-1] + (s - xs[-1]) * k_end[1], K)


#: Most TF breakpoints (control scalars and their subdivisions) inserted per table entry.
KINK_LIMIT = 128


def _breakpoints(xs, per_piece):
    """Scalars where pre-integration parts are cut besides the uniform grid.

    Every control scalar (the TF's kinks and steps), each piece also cut into ``per_piece`` equal
    parts when that keeps the total within ``KINK_LIMIT``; only the control scalars when there are
    at most ``KINK_LIMIT`` of them; none for denser TFs (whose pieces are short anyway).
    """
    xs = np.unique(xs)
    if len(xs) > KINK_LIMIT:
        return np.zeros(0)
    if len(xs) < 2 or (len(xs) - 1) * per_piece > KINK_LIMIT:
        return xs
    frac = np.arange(per_piece) / per_piece
    pts = xs[:-1, None] + frac[None, :] * np.diff(xs)[:, None]
    return np.unique(np.concatenate([pts.ravel(), xs[-1:]]))


def _transmittance_moments(tau):
    """``E0 = int_0^1 e^{-tau x} dx`` and ``psi = int_0^1 x (1 - x) e^{-tau x} dx``, stably (series for tau < 1)."""
    tau = np.asarray(tau, dtype=np.float64)
    E0 = np.empty_like(tau)
    psi = np.empty_like(tau)
    small = tau < 1.0
    t = tau[~small]
    em = np.exp(-t)
    E0[~small] = -np.expm1(-t) / t
    psi[~small] = (1.0 - em * (1.0 + t)) / (t * t) - (2.0 - em * (t * t + 2.0 * t + 2.0)) / (t * t * t)
    ts = tau[small]
    e0 = np.zeros_like(ts)
    ps = np.zeros_like(ts)
    term = np.ones_like(ts)  # (-tau)^n / n!
    for n in range(18):
        e0 += term / (n + 1)
        ps += term / ((n + 2) * (n + 3))
        term *= -ts / (n + 1)
    E0[small] = e0
    psi[small] = ps
    return E0, psi


def _color_in_piece(tf, piece, s):
    """TF colour at ``s`` along the linear piece ``piece`` (``s`` clamped to it), (..., 3)."""
    pts = tf.points
    if len(pts) == 1:
        return np.broadcast_to(pts[0, 1:4], s.shape + (3,))
    x0 = pts[:-1, 0]
    L = np.diff(pts[:, 0])
    slope = np.where(L[:, None] > 0, np.diff(pts[:, 1:4], axis=0) / np.where(L > 0, L, 1.0)[:, None], 0.0)
    ds = np.clip(s - x0[piece], 0.0, L[piece])
    return pts[:-1, 1:4][piece] + slope[piece] * ds[..., None]


def preintegration_table(tf, step, domain, size=256, *, substeps=32, piece_substeps=8):
    """Pre-integrated segment colour and opacity (Engel, Kraus & Ertl 2001), float64.

    Entry ``[i, k]`` is a segment of length ``h = step`` whose scalar runs linearly from the front
    value ``s_f = D_lo + i dD`` to the back value ``s_b = D_lo + k dD``, ``dD = (D_hi - D_lo)/(N-1)``:

    .. math:: \\alpha = 1 - \\exp\\Bigl(-h \\int_0^1 \\kappa(s_f + (s_b - s_f) x)\\, dx\\Bigr), \\qquad
              C = \\int_0^h c(s(t))\\, \\kappa(s(t))\\, e^{-\\int_0^t \\kappa}\\, dt.

    Parameters
    ----------
    tf : TransferFunction
    step : float
        Segment length ``h`` (world units), > 0.
    domain : (float, float)
        ``(D_lo, D_hi)`` with ``D_lo < D_hi``.
    size : int
        Nodes ``N`` per axis, >= 2.
    substeps : int
        Uniform sub-intervals per entry for the colour integral, >= 1.
    piece_substeps : int
        Extra uniform cuts inside every TF piece the segment crosses (for TFs with few control
        points), so narrow TF features are resolved whatever their share of the segment, >= 1.

    Returns
    -------
    table : ndarray, shape (size, size, 4), float64
        ``[..., :3]`` premultiplied colour ``C``, ``[..., 3]`` opacity ``alpha``; index ``[front, back]``.

    Notes
    -----
    *Opacity* is exact: ``tau = h (K(s_b) - K(s_f)) / (s_b - s_f)`` with the closed-form antiderivative
    :func:`extinction_integral` (``h kappa(s_f)`` on the diagonal, where the entry is the exact
    homogeneous ``alpha = 1 - e^{-h kappa}``, ``C = c alpha``).

    *Colour*: the segment is cut at ``M = substeps`` uniform points and at the TF control scalars it
    crosses (each TF piece also cut into ``piece_substeps`` equal parts while that keeps at most
    ``KINK_LIMIT`` extra cuts), so each part lies on one linear TF piece, where ``c`` is linear and
    ``kappa`` smooth; kinks, colour steps and ``a = 1`` onsets fall on part boundaries. On a part
    ``[A, B]``, integration by parts with ``kappa T = -dT/dt`` and ``c' = (c_B - c_A) / delta`` gives
    exactly

    .. math:: \\int_A^B c\\,\\kappa\\,T\\,dt = c_A T_A - c_B T_B + (c_B - c_A)\\,\\bar T,
              \\qquad \\bar T = \\frac{1}{\\delta}\\int_A^B T\\,dt,

    with ``T_A, T_B`` exact (from ``K``). ``T = T_A e^{-tau_p x} R(x)`` (``x`` in [0, 1], ``tau_p`` the
    part's exact optical depth) and ``R`` is modelled as the quadratic through ``R(0) = R(1) = 1`` and
    the exact ``R(1/2)`` (``K`` at the part midpoint):

    .. math:: \\bar T = T_A\\Bigl[\\int_0^1 e^{-\\tau_p x}dx
              + 4 (R_{1/2} - 1) \\int_0^1 x (1 - x) e^{-\\tau_p x} dx\\Bigr],

    exact for constant ``kappa`` and fourth order in the part length for smooth ``kappa``. Measured
    against brute-force integration the entries are good to ~1e-7 for smooth TFs, ~1e-6 for
    narrow spikes, and ~3e-5 next to an ``a = 1`` onset (the logarithmic singularity of ``kappa``).
        """
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tf must be a warpvol.TransferFunction, got {type(tf).__name__}")
    h = _validate.real_number("step", step, low=0.0, low_open=True)
    try:
        lo, hi = (float(v) for v in domain)
    except (TypeError, ValueError):
        raise TypeError(f"domain must be a pair of real numbers (lo, hi), got {domain!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        raise ValueError(f"domain must be finite with lo < hi, got {(lo, hi)}")
    size = _validate.integer("size", size, low=2, high=4096)
    M = _validate.integer("substeps", substeps, low=1, high=1 << 16)
    piece_substeps = _validate.integer("piece_substeps", piece_substeps, low=1, high=1 << 10)

    nodes = lo + (hi - lo) * (np.arange(size, dtype=np.float64) / (size - 1))
    table = np.zeros((size, size, 4))
    # Diagonal: a homogeneous segment, exact
    rgba = tf(nodes)
    a_diag = -np.expm1(-h * extinction_from_opacity(rgba[:, 3], tf.unit_distance))
    table[np.arange(size), np.arange(size), :3] = rgba[:, :3] * a_diag[:, None]
    table[np.arange(size), np.arange(size), 3] = a_diag

    i, k = np.nonzero(~np.eye(size, dtype=bool))
    K_nodes = extinction_integral(tf, nodes)
    xs = tf.points[:, 0]
    kinks = _breakpoints(xs, piece_substeps)
    uniform = np.arange(M + 1, dtype=np.float64) / M
    width = M + 1 + len(kinks)
    chunk = max(1, (1 << 20) // width)
    for c0 in range(0, len(i), chunk):
        ii, kk = i[c0:c0 + chunk], k[c0:c0 + chunk]
        s_f, s_b = nodes[ii], nodes[kk]
        delta = s_b - s_f
        scale = h / delta  # world length per unit scalar along the segment (signed)
        # Breakpoints in x in [0, 1]: uniform, plus the control scalars strictly inside
        x = np.broadcast_to(uniform, (len(ii), M + 1))
        if len(kinks):
            xk = (kinks[None, :] - s_f[:, None]) / delta[:, None]
            xk = np.where((xk > 0.0) & (xk < 1.0), xk, 1.0)
            x = np.sort(np.concatenate([x, xk], axis=1), axis=1)
        s = s_f[:, None] + x * delta[:, None]
        s[:, 0] = s_f
        s[:, -1] = s_b
        K = extinction_integral(tf, s)
        K[:, 0] = K_nodes[ii]
        K[:, -1] = K_nodes[kk]
        s_mid = 0.5 * (s[:, 1:] + s[:, :-1])
        K_mid = extinction_integral(tf, s_mid)
        T_A = np.exp(-scale[:, None] * (K[:, :-1] - K[:, :1]))
        tau = np.maximum(scale[:, None] * (K[:, 1:] - K[:, :-1]), 0.0)
        T_B = T_A * np.exp(-tau)
        # Deviation of T from the exponential through its ends, at the part midpoint
        R_mid = np.exp(-(scale[:, None] * (K_mid - K[:, :-1]) - 0.5 * tau))
        E0, psi = _transmittance_moments(tau)
        mean_T = T_A * (E0 + 4.0 * (R_mid - 1.0) * psi)  # (1/delta) int_part T dt
        piece = np.clip(np.searchsorted(xs, s_mid, side="right") - 1, 0, max(len(xs) - 2, 0))
        cA = _color_in_piece(tf, piece, s[:, :-1])
        cB = _color_in_piece(tf, piece, s[:, 1:])
        # int c kappa T dt = c_A T_A - c_B T_B + (c_B - c_A) mean_T  (parts by parts, c linear)
        C = (np.einsum("ep,epc->ec", T_A - mean_T, cA) + np.einsum("ep,epc->ec", mean_T - T_B, cB))
        table[ii, kk, :3] = C
        table[ii, kk, 3] = -np.expm1(-scale * (K_nodes[kk] - K_nodes[ii]))
    return table


_TABLE_CACHE: OrderedDict = OrderedDict()


def _cached_table(tf, step, domain, size):
    key = (tf.key, float(step), float(domain[0]), float(domain[1]), int(size))
    if key in _TABLE_CACHE:
        _TABLE_CACHE.move_to_end(key)
        return _TABLE_CACHE[key]
    table = preintegration_table(tf, step, domain, size)
    _TABLE_CACHE[key] = table
    while len(_TABLE_CACHE) > 8:
        _TABLE_CACHE.popitem(last=False)
    return table


def _preintegration_domain(vol, tf):
    """``D = [min(vol_min, tf_lo), max(vol_max, tf_hi)]``, widened to length 1 if degenerate."""
    vlo, vhi = vol.scalar_range
    tlo, thi = tf.scalar_range
    lo, hi = min(vlo, tlo), max(vhi, thi)
    if hi <= lo:
        hi = lo + 1.0
    return lo, hi


def _table_lookup(table, lo, hi, s_f, s_b):
    """Bilinear lookup of the table at ``(s_f, s_b)`` (clamped to the domain) -> (N, 4)."""
    n = table.shape[0]
    scale = (n - 1) / (hi - lo)
    x = np.clip((s_f - lo) * scale, 0.0, n - 1.0)
    y = np.clip((s_b - lo) * scale, 0.0, n - 1.0)
    i = np.minimum(np.floor(x), n - 2).astype(np.int64)
    k = np.minimum(np.floor(y), n - 2).astype(np.int64)
    fx = (x - i)[:, None]
    fy = (y - k)[:, None]
    return ((1 - fx) * (1 - fy) * table[i, k] + fx * (1 - fy) * table[i + 1, k]
            + (1 - fx) * fy * table[i, k + 1] + fx * fy * table[i + 1, k + 1])


# --- options --------------------------------------------------------------------------------------
def _resolve(vol, tf, model, step, interpolation, classification, compositing, early_termination,
             shading, gradient, level, light_direction, ambient, shadow_step,
             preintegration_table_size):
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tf must be a warpvol.TransferFunction, got {type(tf).__name__}")
    model = _validate.choice("model", model, MODELS)
    if step is None:
        step = 0.5 * float(np.min(vol.spacing))
    else:
        step = _validate.real_number("step", step, low=0.0, low_open=True)
    if vol.diagonal / step > MAX_SEGMENTS:
        raise ValueError(f"step {step:g} would cut a ray into more than {MAX_SEGMENTS} segments")
    interpolation = _validate.choice("interpolation", interpolation, INTERPOLATIONS)
    classification = _validate.choice("classification", classification, CLASSIFICATIONS)
    compositing = _validate.choice("compositing", compositing, COMPOSITINGS)
    gradient = _validate.choice("gradient", gradient, GRADIENTS)
    preintegration_table_size = _validate.integer("preintegration_table_size", preintegration_table_size,
                                                  low=2, high=4096)

    allowed = _CLASSIFICATIONS_FOR.get(model, ("post",))
    if classification not in allowed:
        raise ValueError(f"classification {classification!r} is not available for model {model!r}; "
                         f"valid: {', '.join(allowed)}")

    if early_termination is not None:
        early_termination = _validate.real_number("early_termination", early_termination,
                                                  low=0.0, high=1.0, low_open=True)
        if model not in _TERMINATING:
            raise ValueError(f"early_termination applies to models {', '.join(_TERMINATING)}, "
                             f"not to {model!r}; pass early_termination=None")
        if compositing != "front_to_back":
            raise ValueError("early_termination needs compositing='front_to_back'; pass early_termination=None")

    if shading is not None and not isinstance(shading, Phong):
        raise TypeError(f"shading must be None or a warpvol.Phong(...), got {type(shading).__name__}")
    if shading is not None and model not in _SHADED:
        raise ValueError(f"shading applies to models {', '.join(_SHADED)}, not to {model!r}")
    if model == "isosurface" and shading is None:
        shading = Phong()

    if model == "isosurface":
        if level is None:
            raise ValueError("model 'isosurface' needs level=<scalar level>")
        level = _validate.real_number("level", level)
    elif level is not None:
        raise ValueError(f"level applies to model 'isosurface', not to {model!r}")

    ambient = _validate.real_number("ambient", ambient, low=0.0)
    if model == "scattering":
        if light_direction is not None:
            d = _validate.vector3("light_direction", light_direction, nonzero=True)
            light_direction = d / np.linalg.norm(d)
        shadow_step = step if shadow_step is None else _validate.real_number(
            "shadow_step", shadow_step, low=0.0, low_open=True)
        if vol.diagonal / shadow_step > MAX_SEGMENTS:
            raise ValueError(f"shadow_step {shadow_step:g} would cut a ray into more than {MAX_SEGMENTS} segments")
    else:
        given = {"light_direction": light_direction is not None, "ambient": ambient != 0.0,
                 "shadow_step": shadow_step is not None}
        for name, is_set in given.items():
            if is_set:
                raise ValueError(f"{name} applies to model 'scattering', not to {model!r}")
    return dict(model=model, step=step, interpolation=interpolation, classification=classification,
                compositing=compositing, early_termination=early_termination, shading=shading,
                gradient=gradient, level=level, light_direction=light_direction, ambient=ambient,
                shadow_step=shadow_step, preintegration_table_size=preintegration_table_size)


OPTIONS = ("model", "step", "interpolation", "classification", "compositing", "early_termination", "shading",
           "gradient", "level", "light_direction", "ambient", "shadow_step", "preintegration_table_size")


def _reject_unknown(unknown):
    if unknown:
        raise TypeError(f"unknown option(s) {', '.join(map(repr, sorted(unknown)))}; valid: {', '.join(OPTIONS)}")


def _plain_options(opt):
    out = {}
    for k, v in opt.items():
        if isinstance(v, Phong):
            v = {f: getattr(v, f) for f in ("ambient", "diffuse", "specular", "shininess", "light_direction")}
        elif isinstance(v, np.ndarray):
            v = tuple(float(c) for c in v)
        out[k] = v
    return out


# --- the integrator -------------------------------------------------------------------------------
class _Integrator:
    """One render's prepared state: field, TF, table, lights; traces chunks of rays."""

    def __init__(self, vol, tf, opt, cam):
        self.vol, self.tf, self.opt = vol, tf, opt
        self.model = opt["model"]
        self.h = opt["step"]
        self.lo, self.hi = vol.bounds
        self.u = tf.unit_distance
        cls = opt["classification"]
        self.field = _Field(vol, opt["interpolation"], tf, pre=(cls == "pre"))
        self.samples = 0
        # Pre-integration table
        self.table = None
        if cls == "preintegrated":
            self.domain = _preintegration_domain(vol, tf)
            self.table = _cached_table(tf, self.h, self.domain, opt["preintegration_table_size"])
        # Shading: light vector and the flat-gradient threshold
        self.shading = opt["shading"]
        self.phong_light = None
        if self.shading is not None:
            if cam is not None:
                self.phong_light = self.shading.light_vector(cam)
            elif self.shading.light_direction is not None:
                self.phong_light = np.asarray(self.shading.light_direction, dtype=np.float64)
            vlo, vhi = vol.scalar_range
            self.flat_threshold = 1e-12 * ((vhi - vlo) / float(np.min(vol.spacing)))
        # Scattering light
        self.light = None
        if self.model == "scattering":
            light = opt["light_direction"]
            if light is None:
                if cam is None:
                    raise ValueError("model 'scattering' without a camera needs light_direction=(x, y, z)")
                light = default_light_direction(cam)
            self.light = np.asarray(light, dtype=np.float64)
            opt["light_direction"] = self.light

    # Per-sample helpers
    def _extinction(self, a):
        return extinction_from_opacity(a, self.u)

    def _shade(self, color, x, d):
        g = self.field.gradient(x, self.opt["gradient"])
        light = -d if self.phong_light is None else self.phong_light
        return _phong(color, g, light, -d, self.shading, self.flat_threshold)

    def _classify(self, x):
        """Colour (N, 3) and extinction (N,) at midpoints ``x`` (post- or pre-classification)."""
        if self.field.premult is not None:
            q = self.field.sample_premultiplied(x)
            a = q[:, 3]
            with np.errstate(invalid="ignore", divide="ignore"):
                c = np.where((a > 0.0)[:, None], q[:, :3] / np.where(a > 0.0, a, 1.0)[:, None], 0.0)
            return c, self._extinction(a)
        s, m = self.field.sample(x)
        rgba = self.tf(s)
        return rgba[:, :3], m * self._extinction(rgba[:, 3])

    def _shadow_transmittance(self, x):
        """``T_L = exp(-sum m kappa l)`` from ``x`` toward the light to the box exit."""
        L, hs = self.light, self.opt["shadow_step"]
        t_in, t_out, hit = ray_box(self.lo, self.hi, x, L)
        j0 = np.where(hit, np.floor(t_in / hs), 0.0)
        count = np.where(hit, np.ceil(t_out / hs) - j0, 0.0).astype(np.int64)
        tau = np.zeros(len(x))
        for q in range(int(count.max(initial=0))):
            idx = np.flatnonzero(count > q)
            j = j0[idx] + q
            a = np.maximum(j * hs, t_in[idx])
            e = np.minimum((j + 1.0) * hs, t_out[idx])
            keep = e > a
            idx, a, e = idx[keep], a[keep], e[keep]
            xm = x[idx] + (0.5 * (a + e))[:, None] * L
            s, m = self.field.sample(xm)
            tau[idx] += m * self._extinction(self.tf.opacity(s)) * (e - a)
            self.samples += len(idx)
        return np.exp(-tau)

    def _shadows(self, o, d, t_in, t_out, j0, count):
        """``T_L`` at every segment midpoint of the chunk, batched: per segment index ``q`` the
        (sorted) ray indices and their transmittances."""
        per_q, points = [], []
        for q in range(int(count.max(initial=0))):
            idx, a, e = self._segment_bounds(q, np.flatnonzero(count > q), j0, t_in, t_out)
            per_q.append(idx)
            points.append(o[idx] + (0.5 * (a + e))[:, None] * d[idx])
        if not per_q:
            return []
        x = np.concatenate(points)
        T = np.empty(len(x))
        for start in range(0, len(x), SHADOW_BATCH):
            T[start:start + SHADOW_BATCH] = self._shadow_transmittance(x[start:start + SHADOW_BATCH])
        bounds = np.cumsum([0] + [len(i) for i in per_q])
        return [(idx, T[b0:b1]) for idx, b0, b1 in zip(per_q, bounds[:-1], bounds[1:])]

    def _segment(self, o, d, a, e, shadow=None):
        """Premultiplied colour (N, 3) and opacity (N,) of segments ``[a, e]``.

        For ``model="emission"`` the colour is the emitted ``c kappa l`` and the opacity is None.
        ``shadow`` is the precomputed light transmittance ``T_L`` at the midpoints (scattering).
        """
        l = e - a
        model = self.model
        if self.table is not None:
            return self._segment_preintegrated(o, d, a, e)
        x = o + (0.5 * (a + e))[:, None] * d
        c, kappa = self._classify(x)
        self.samples += len(a)
        if model == "absorption":
            return None, -np.expm1(-kappa * l)
        if self.shading is not None:
            c = self._shade(c, x, d)
        if model == "emission":
            return c * (kappa * l)[:, None], None
        alpha = -np.expm1(-kappa * l)
        if model == "scattering":
            T_L = self._shadow_transmittance(x) if shadow is None else shadow
            c = c * (self.opt["ambient"] + T_L)[:, None]
        return c * alpha[:, None], alpha

    def _segment_preintegrated(self, o, d, a, e):
        l = e - a
        s_f, m_f = self.field.sample(o + a[:, None] * d)
        s_b, m_b = self.field.sample(o + e[:, None] * d)
        self.samples += 2 * len(a)
        # An end without material takes the other end's scalar
        s_f, s_b = np.where(m_f > 0, s_f, s_b), np.where(m_b > 0, s_b, s_f)
        material = 0.5 * (m_f + m_b)
        has = material > 0.0
        v = _table_lookup(self.table, *self.domain, np.where(has, s_f, self.domain[0]),
                          np.where(has, s_b, self.domain[0]))
        alpha = v[:, 3]
        # Length and material-fraction corrections: alpha'' = 1 - (1 - alpha)^(m l / h)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = -np.log1p(-np.minimum(alpha, 1.0))  # inf where alpha = 1
            expo = np.where(has, material * l / self.h, 0.0)
            alpha2 = np.where(has & (alpha > 0.0), -np.expm1(-np.where(expo > 0, depth * expo, 0.0)), 0.0)
            ratio = np.where(alpha > 0.0, alpha2 / np.where(alpha > 0.0, alpha, 1.0), 0.0)
        C = v[:, :3] * ratio[:, None]
        if self.model == "absorption":
            return None, alpha2
        if self.shading is not None:
            x = o + (0.5 * (a + e))[:, None] * d
            with np.errstate(invalid="ignore", divide="ignore"):
                straight = np.where((alpha2 > 0.0)[:, None], C / np.where(alpha2 > 0.0, alpha2, 1.0)[:, None], 0.0)
            C = self._shade(straight, x, d) * alpha2[:, None]
        return C, alpha2

    # Tracing
    def trace(self, o, d):
        """Trace rays ``o + t d`` (N, 3) -> rgba (N, 4), scalar (N,) or None, depth (N,) or None."""
        t_in, t_out, hit = ray_box(self.lo, self.hi, o, d)
        h = self.h
        j0 = np.where(hit, np.floor(np.where(hit, t_in, 0.0) / h), 0.0)
        count = np.where(hit, np.ceil(np.where(hit, t_out, 0.0) / h) - j0, 0.0).astype(np.int64)
        if self.model in _PROJECTIONS:
            return self._trace_projection(o, d, t_in, t_out, j0, count)
        if self.model == "isosurface":
            return self._trace_isosurface(o, d, t_in, t_out, hit, j0, count)
        return self._trace_optical(o, d, t_in, t_out, j0, count)

    def _segment_bounds(self, q, idx, j0, t_in, t_out):
        j = j0[idx] + q
        a = np.maximum(j * self.h, t_in[idx])
        e = np.minimum((j + 1.0) * self.h, t_out[idx])
        keep = e > a
        return idx[keep], a[keep], e[keep]

    def _trace_optical(self, o, d, t_in, t_out, j0, count):
        n = len(o)
        C = np.zeros((n, 3))
        A = np.zeros(n)
        done = np.zeros(n, dtype=bool)
        f2b = self.opt["compositing"] == "front_to_back"
        threshold = self.opt["early_termination"]
        emission = self.model == "emission"
        cmax = int(count.max(initial=0))
        shadows = self._shadows(o, d, t_in, t_out, j0, count) if self.model == "scattering" else None
        order = range(cmax) if f2b else range(cmax - 1, -1, -1)
        for q in order:
            idx = np.flatnonzero((count > q) & ~done)
            if idx.size == 0:
                if f2b:
                    break  # no ray has a segment q or later left
                continue
            idx, a, e = self._segment_bounds(q, idx, j0, t_in, t_out)
            if idx.size == 0:
                continue
            shadow = None
            if shadows:
                all_idx, all_T = shadows[q]
                shadow = all_T[np.searchsorted(all_idx, idx)]
            Cj, aj = self._segment(o[idx], d[idx], a, e, shadow)
            if emission:
                C[idx] += Cj
            elif f2b:
                T = 1.0 - A[idx]
                if Cj is not None:
                    C[idx] += T[:, None] * Cj
                A[idx] += T * aj
                if threshold is not None:
                    done[idx] |= A[idx] >= threshold
            else:
                if Cj is not None:
                    C[idx] = Cj + (1.0 - aj)[:, None] * C[idx]
                A[idx] = aj + (1.0 - aj) * A[idx]
        return np.concatenate([C, A[:, None]], axis=1), None, None

    def _trace_projection(self, o, d, t_in, t_out, j0, count):
        n = len(o)
        best = np.full(n, np.nan)
        num = np.zeros(n)
        den = np.zeros(n)
        for q in range(int(count.max(initial=0))):
            idx, a, e = self._segment_bounds(q, np.flatnonzero(count > q), j0, t_in, t_out)
            if idx.size == 0:
                continue
            s, m = self.field.sample(o[idx] + (0.5 * (a + e))[:, None] * d[idx])
            self.samples += len(idx)
            ok = m > 0.0
            if self.model == "mip":
                best[idx] = np.where(ok, np.fmax(best[idx], s), best[idx])
            elif self.model == "minip":
                best[idx] = np.where(ok, np.fmin(best[idx], s), best[idx])
            else:
                w = m * (e - a)
                num[idx] += np.where(ok, w * np.where(ok, s, 0.0), 0.0)
                den[idx] += w
        if self.model == "average":
            with np.errstate(invalid="ignore", divide="ignore"):
                best = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), np.nan)
        rgba = self.tf(best)
        rgba[:, :3] *= rgba[:, 3:4]
        return rgba, best, None

    def _trace_isosurface(self, o, d, t_in, t_out, hit, j0, count):
        n = len(o)
        iso = self.opt["level"]
        prev_s = np.full(n, np.nan)
        prev_t = np.zeros(n)
        found = np.zeros(n, dtype=bool)
        t_lo = np.zeros(n)
        t_hi = np.zeros(n)
        lo_above = np.zeros(n, dtype=bool)

        def visit(idx, t):
            s, _ = self.field.sample(o[idx] + t[:, None] * d[idx])
            self.samples += len(idx)
            ps = prev_s[idx]
            cross = np.isfinite(ps) & np.isfinite(s) & ((ps >= iso) != (s >= iso))
            ci = idx[cross]
            found[ci] = True
            t_lo[ci] = prev_t[idx][cross]
            t_hi[ci] = t[cross]
            lo_above[ci] = ps[cross] >= iso
            prev_s[idx] = s  # no material (NaN) breaks the chain
            prev_t[idx] = t

        # The chain: t_in, every segment midpoint, t_out
        idx = np.flatnonzero(hit)
        if idx.size:
            visit(idx, t_in[idx])
        for q in range(int(count.max(initial=0)) + 1):
            live = hit & ~found
            idx = np.flatnonzero(live & (count > q))
            if idx.size:
                idx, a, e = self._segment_bounds(q, idx, j0, t_in, t_out)
                if idx.size:
                    visit(idx, 0.5 * (a + e))
            idx = np.flatnonzero(hit & ~found & (count == q))
            if idx.size:
                visit(idx, t_out[idx])

        # Refine each crossing by bisection
        rgba = np.zeros((n, 4))
        depth = np.full(n, np.inf)
        idx = np.flatnonzero(found)
        if idx.size:
            lo_t, hi_t, above = t_lo[idx], t_hi[idx], lo_above[idx]
            oi, di = o[idx], d[idx]
            for _ in range(BISECTION_STEPS):
                mid = 0.5 * (lo_t + hi_t)
                s, _ = self.field.sample(oi + mid[:, None] * di)
                self.samples += len(idx)
                with np.errstate(invalid="ignore"):
                    same = (s >= iso) == above  # NaN (no material) counts as below
                lo_t = np.where(same, mid, lo_t)
                hi_t = np.where(same, hi_t, mid)
            t_star = 0.5 * (lo_t + hi_t)
            color = np.broadcast_to(self.tf.color(iso), (idx.size, 3))
            rgba[idx, :3] = self._shade(color, oi + t_star[:, None] * di, di)
            rgba[idx, 3] = 1.0
            depth[idx] = t_star
        return rgba, None, depth


def _trace_all(integ, origins, directions, chunk=CHUNK):
    n = len(origins)
    if integ.model == "scattering":
        chunk = min(chunk, SCATTERING_CHUNK)  # every midpoint of the chunk is held for its shadow ray
    rgba = np.zeros((n, 4))
    scalar = np.full(n, np.nan) if integ.model in _PROJECTIONS else None
    depth = np.full(n, np.inf) if integ.model == "isosurface" else None
    for start in range(0, n, chunk):
        sl = slice(start, min(n, start + chunk))
        r, s, z = integ.trace(origins[sl], directions[sl])
        rgba[sl] = r
        if scalar is not None:
            scalar[sl] = s
        if depth is not None:
            depth[sl] = z
    return rgba, scalar, depth


# --- public entry points --------------------------------------------------------------------------
@_deprecate.keyword_only(renamed={"iso_value": "level"})
def render_arrays(vol, tf, cam, *, model="emission_absorption", step=None, interpolation="trilinear",
                  classification="post", compositing="front_to_back", early_termination=None, shading=None,
                  gradient="central", level=None, light_direction=None, ambient=0.0, shadow_step=None,
                  preintegration_table_size=256, color_space=DEFAULT_COLOR_SPACE, **unknown):
    """:func:`render` without the float32 rounding: a :class:`ReferenceResult` of float64 arrays."""
    t0 = time.perf_counter()
    _reject_unknown(unknown)
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
    space = check_color_space(color_space)
    if space == "linear":  # composite in linear light, as wv.render(color_space="linear") does
        tf = linear_transfer_function(tf)
    opt = _resolve(vol, tf, model, step, interpolation, classification, compositing, early_termination,
                   shading, gradient, level, light_direction, ambient, shadow_step,
                   preintegration_table_size)
    integ = _Integrator(vol, tf, opt, cam)
    origins, directions = cam.rays()
    H, W = cam.height, cam.width
    rgba, scalar, depth = _trace_all(integ, origins.reshape(-1, 3), directions.reshape(-1, 3))
    info = {"method": "reference", "model": opt["model"], "options": _plain_options(opt),
            "seconds": time.perf_counter() - t0, "samples": int(integ.samples), "rays": H * W,
            "dtype": "float64", "color_space": space}
    return ReferenceResult(rgba.reshape(H, W, 4),
                           None if scalar is None else scalar.reshape(H, W),
                           None if depth is None else depth.reshape(H, W), info)


@_deprecate.keyword_only(renamed={"iso_value": "level"})
def render(vol, tf, cam, *, model="emission_absorption", step=None, interpolation="trilinear",
           classification="post", compositing="front_to_back", early_termination=None, shading=None,
           gradient="central", level=None, light_direction=None, ambient=0.0, shadow_step=None,
           preintegration_table_size=256, color_space=DEFAULT_COLOR_SPACE, **unknown):
    """Render ``vol`` with the float64 reference integrator of ``docs/integrator.md``.

    Parameters
    ----------
    vol : Volume
    tf : TransferFunction
    cam : Camera
    model : str
        ``"emission_absorption"`` (default), ``"absorption"``, ``"emission"``, ``"mip"``, ``"minip"``,
        ``"average"``, ``"isosurface"``, ``"scattering"``.
    step : float, optional
        Segment length ``h`` in world units; default ``0.5 * min(vol.spacing)``.
    interpolation : {"trilinear", "nearest"}
    classification : {"post", "pre", "preintegrated"}
        ``pre`` for the integrating models, ``preintegrated`` for emission-absorption and absorption.
    compositing : {"front_to_back", "back_to_front"}
    early_termination : float in (0, 1] or None
        Front to back only: stop after the segment that makes ``A >= threshold``. The error left is
        at most ``1 - A`` in alpha and ``(1 - A) max c`` in colour.
    shading : Phong or None
        Blinn-Phong of the sample colour (isosurfaces default to ``Phong()``).
    gradient : {"central", "forward"}
        Finite differences of the reconstructed field (one voxel spacing per axis).
    level : float
        The iso level, required for ``model="isosurface"`` (``iso_value`` is its deprecated alias).
    light_direction : sequence of 3 float, optional
        Scattering: world direction *toward* the light; default :func:`default_light_direction`.
    ambient : float
        Scattering: light reaching every sample besides the shadowed direct light.
    shadow_step : float, optional
        Scattering: step of the shadow rays, default ``step``.
    preintegration_table_size : int
        Nodes per axis of the pre-integration table.
    color_space : {"display", "linear"}
        ``"linear"`` decodes the TF colours from sRGB and composites in linear light, as
        ``wv.render(..., color_space="linear")``; recorded in ``info["color_space"]``.

    Returns
    -------
    Image
        ``rgba`` (float32), ``scalar`` for mip / minip / average, ``depth`` for isosurface, and
        ``info`` with ``method="reference"``, the options used, seconds and samples. The float64
        arrays are available from :func:`render_arrays`.

    Notes
    -----
    See the module docstring for the discretisation and the choices made where the spec is silent.
    """
    _reject_unknown(unknown)
    res = render_arrays(vol, tf, cam, model=model, step=step, interpolation=interpolation,
                        classification=classification, compositing=compositing,
                        early_termination=early_termination, shading=shading, gradient=gradient,
                        level=level, light_direction=light_direction, ambient=ambient,
                        shadow_step=shadow_step, preintegration_table_size=preintegration_table_size,
                        color_space=color_space)
    return Image(res.rgba, scalar=res.scalar, depth=res.depth, info=res.info)


def integrate_ray(vol, tf, origin, direction, *, cam=None, **options):
    """Integrate one ray ``origin + t direction`` with the reference rules.

    Parameters
    ----------
    vol : Volume
    tf : TransferFunction
    origin, direction : sequence of 3 float
        The ray; ``direction`` is normalised (unless it already is, to 1e-14, so a ray from
        ``Camera.rays`` is traced bit for bit as in :func:`render`), and ``t`` is a world distance.
    cam : Camera, optional
        Supplies the Phong headlight (``-cam.direction``) and the default scattering light; without
        it the headlight is ``-direction`` and scattering needs ``light_direction``.
    **options
        The keyword options of :func:`render`.

    Returns
    -------
    rgba : ndarray, shape (4,), float64
    extra : dict
        ``t_in``, ``t_out``, ``hit``, ``segments`` (count), ``samples``, and ``scalar`` (mip / minip /
        average) or ``depth`` (isosurface).
    """
    o = _validate.vector3("origin", origin)
    d = _validate.vector3("direction", direction, nonzero=True)
    norm = float(np.linalg.norm(d))
    if abs(norm - 1.0) > 1e-14:  # keep already-unit directions bit for bit (as from Camera.rays)
        d = d / norm
    if cam is not None and not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera or None, got {type(cam).__name__}")
    defaults = dict(model="emission_absorption", step=None, interpolation="trilinear", classification="post",
                    compositing="front_to_back", early_termination=None, shading=None, gradient="central",
                    level=None, light_direction=None, ambient=0.0, shadow_step=None,
                    preintegration_table_size=256, color_space=DEFAULT_COLOR_SPACE)
    options = _deprecate.rename(options, {"iso_value": "level"}, "integrate_ray()")
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise TypeError(f"unknown option(s) {', '.join(map(repr, unknown))}; valid: {', '.join(sorted(defaults))}")
    defaults.update(options)
    if check_color_space(defaults.pop("color_space")) == "linear":
        tf = linear_transfer_function(tf)
    opt = _resolve(vol, tf, **defaults)
    integ = _Integrator(vol, tf, opt, cam)
    rgba, scalar, depth = _trace_all(integ, o[None], d[None])
    t_in, t_out, hit = ray_box(vol.bounds[0], vol.bounds[1], o, d)
    extra = {"t_in": float(t_in), "t_out": float(t_out), "hit": bool(hit),
             "segments": int(len(segments(t_in, t_out, opt["step"])[0])), "samples": int(integ.samples)}
    if scalar is not None:
        extra["scalar"] = float(scalar[0])
    if depth is not None:
        extra["depth"] = float(depth[0])
    return rgba[0], extra


def _max_change(a, b):
    """Largest absolute difference of two float64 results (NaN / inf equal to themselves)."""
    def diff(x, y):
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        with np.errstate(invalid="ignore"):
            dd = np.abs(np.where(same, 0.0, x - y))
        return float(np.nan_to_num(dd, nan=np.inf).max(initial=0.0))
    out = diff(a.rgba, b.rgba)
    for name in ("scalar", "depth"):
        x, y = getattr(a, name), getattr(b, name)
        if x is not None:
            out = max(out, diff(x, y))
    return out


@_deprecate.keyword_only(renamed={"tol": "tolerance", "iso_value": "level"})
def converged(vol, tf, cam, model="emission_absorption", *, step=None, tolerance=1e-4, min_step=None,
              max_levels=8, **options):
    """Render with halving steps until successive images agree to ``tolerance``.

    Renders at ``h, h/2, h/4, ...`` (``h`` = ``step`` or the default ``0.5 min(spacing)``) and stops
    when the largest absolute change of ``rgba`` (and ``scalar`` / ``depth``) between successive
    levels is below ``tolerance``, or the next step would fall below ``min_step`` (default ``h / 64``), or
    after ``max_levels`` renders.

    Parameters
    ----------
    vol, tf, cam, model
        As for :func:`render`.
    step : float, optional
        The coarsest step.
    tolerance : float
        Stopping threshold on the max abs change (default 1e-4; ``tol`` is its deprecated alias).
    min_step : float, optional
        Smallest step to try.
    max_levels : int
        Most renders.
    **options
        Other :func:`render` options (``step`` excluded).

    Returns
    -------
    Image
        The finest image; ``info`` adds ``steps`` (all steps rendered), ``changes`` (max abs change
        between successive levels), ``order`` (observed convergence order ``p``, from the last three
        levels, clamped to [0.5, 4]; 1 when fewer than three levels), ``error_estimate`` (the
        Richardson estimate ``change_last / (2^p - 1)`` of the finest image's remaining error) and
        ``converged`` (``change_last < tolerance``).

    Notes
    -----
    With error ``E(h) ~ K h^p``, successive differences ``D_k = |I_{h/2^k} - I_{h/2^{k-1}}|``
    shrink by ``2^p`` and the finest image's error is ``D_last / (2^p - 1)`` (Richardson).
    """
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    h = 0.5 * float(np.min(vol.spacing)) if step is None else _validate.real_number(
        "step", step, low=0.0, low_open=True)
    tolerance = _validate.real_number("tolerance", tolerance, low=0.0, low_open=True)
    min_step = h / 64.0 if min_step is None else _validate.real_number("min_step", min_step, low=0.0,
                                                                        low_open=True)
    max_levels = _validate.integer("max_levels", max_levels, low=2, high=30)
    t0 = time.perf_counter()
    steps, changes = [h], []
    prev = render_arrays(vol, tf, cam, model=model, step=h, **options)
    while len(steps) < max_levels and h / 2.0 >= min_step:
        h = h / 2.0
        cur = render_arrays(vol, tf, cam, model=model, step=h, **options)
        steps.append(h)
        changes.append(_max_change(prev, cur))
        prev = cur
        if changes[-1] < tolerance:
            break
    order = 1.0
    if len(changes) >= 2 and changes[-1] > 0 and changes[-2] > 0:
        order = float(np.clip(np.log2(changes[-2] / changes[-1]), 0.5, 4.0))
    last = changes[-1] if changes else float("inf")
    info = dict(prev.info)
    info.update(steps=steps, changes=changes, order=order, error_estimate=last / (2.0 ** order - 1.0),
                converged=bool(last < tolerance), seconds=time.perf_counter() - t0)
    return Image(prev.rgba, scalar=prev.scalar, depth=prev.depth, info=info)
