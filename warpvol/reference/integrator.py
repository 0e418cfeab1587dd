"""The reference integrator: rays clipped to the box, segments on the global step grid, the
per-ray integrator of every optical model, and the entry points :func:`render`,
:func:`render_arrays`, :func:`integrate_ray` and :func:`converged`. The discretisation and the
choices made where ``docs/integrator.md`` is silent are described in :mod:`warpvol.reference`."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .. import _deprecate, _validate
from ..scene.camera import Camera
from ..scene.color import DEFAULT_COLOR_SPACE, check_color_space, linear_transfer_function
from ..scene.image import Image
from ..scene.transfer import extinction_from_opacity
from ..scene.volume import Volume
from ..renderers import gradient_tf
from .field import Field, phong
from . import accumulations
from .options import PROJECTIONS, plain_options, reject_unknown, resolve
from .preintegration import cached_table, preintegrated_lookup, preintegration_domain

__all__ = ["render", "render_arrays", "integrate_ray", "converged", "default_light_direction", "ray_box",
           "segments", "ReferenceResult", "BISECTION_STEPS", "CHUNK", "SCATTERING_CHUNK", "SHADOW_BATCH"]

#: Bisection steps refining an isosurface crossing (docs/integrator.md).
BISECTION_STEPS = 12
#: Rays per vectorised chunk (bounds the memory to a few arrays of this length).
CHUNK = 16384
#: Rays per chunk for scattering, and shadow rays traced together.
SCATTERING_CHUNK = 1024
SHADOW_BATCH = 65536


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
        The camera whose basis orients the light.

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

# --- the integrator -------------------------------------------------------------------------------
class _Integrator:
    """One render's prepared state: field, TF, table, lights; traces chunks of rays."""

    def __init__(self, vol, tf, opt, cam):
        self.vol, self.tf, self.opt = vol, tf, opt
        self.model = opt["model"]
        self.h = opt["step"]
        self.lo, self.hi = vol.bounds
        self.u = tf.unit_distance
        self.graded = gradient_tf.needs_gradient(tf)  # classify by |grad f| (gradient_opacity, 2-D TF)
        cls = opt["classification"]
        self.field = Field(vol, opt["interpolation"], tf, pre=(cls == "pre"), gradient=opt["gradient"])
        self.samples = 0
        # Pre-integration table
        self.table = None
        if cls == "preintegrated":
            self.domain = preintegration_domain(vol, tf)
            self.nodes, self.table = cached_table(tf, 0.5 * self.h, self.domain,  # half segments
                                                 opt["preintegration_table_size"])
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
        return phong(color, g, light, -d, self.shading, self.flat_threshold)

    def _classify(self, x):
        """Colour (N, 3) and extinction (N,) at midpoints ``x`` (post- or pre-classification)."""
        if self.field.premult is not None:
            q = self.field.sample_premultiplied(x)
            a = q[:, 3]
            with np.errstate(invalid="ignore", divide="ignore"):
                c = np.where((a > 0.0)[:, None], q[:, :3] / np.where(a > 0.0, a, 1.0)[:, None], 0.0)
            return c, self._extinction(a)
        s, m = self.field.sample(x)
        rgba = self._tf_at(s, x)
        return rgba[:, :3], m * self._extinction(rgba[:, 3])

    def _tf_at(self, s, x):
        """RGBA (N, 4) of scalars ``s`` at points ``x``: by ``|grad f|`` there for a TF with gradient terms."""
        if not self.graded:
            return self.tf(s)
        return self.tf.evaluate(s, np.linalg.norm(self.field.gradient(x, self.opt["gradient"]), axis=1))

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
            tau[idx] += m * self._extinction(self._tf_at(s, xm)[:, 3]) * (e - a)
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
        """Two pre-integrated halves ``[a, m]``, ``[m, e]`` through the midpoint sample, front to back
        (the table is for half segments, ``h / 2``; ``docs/integrator.md``)."""
        l = 0.5 * (e - a)
        mid = 0.5 * (a + e)
        s_f, m_f = self.field.sample(o + a[:, None] * d)
        s_m, m_m = self.field.sample(o + mid[:, None] * d)
        s_b, m_b = self.field.sample(o + e[:, None] * d)
        self.samples += 3 * len(a)
        C = np.zeros((len(a), 3))
        alpha2 = np.zeros(len(a))
        for (s0, m0), (s1, m1) in (((s_f, m_f), (s_m, m_m)), ((s_m, m_m), (s_b, m_b))):
            # An end without material takes the other end's scalar
            s0, s1 = np.where(m0 > 0, s0, s1), np.where(m1 > 0, s1, s0)
            material = 0.5 * (m0 + m1)
            has = material > 0.0
            # Exact opacity over the length and material fraction: alpha = 1 - exp(-m l mean kappa)
            v = preintegrated_lookup(self.tf, self.nodes, self.table, np.where(has, s0, self.domain[0]),
                                     np.where(has, s1, self.domain[0]), np.where(has, material * l, 0.0))
            C += (1.0 - alpha2)[:, None] * np.where(has[:, None], v[:, :3], 0.0)
            alpha2 += (1.0 - alpha2) * np.where(has, v[:, 3], 0.0)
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
        if self.model in accumulations.MODELS:
            return accumulations.trace(self, o, d, t_in, t_out, hit, j0, count)
        if self.model in PROJECTIONS:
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
    scalar = np.full(n, np.nan) if integ.model in PROJECTIONS + ("additive",) else None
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
def render_arrays(vol, tf, cam, *, model="emission_absorption", step=None, interpolation=None,
                  classification="post", compositing="front_to_back", early_termination=None, shading=None,
                  gradient="central", level=None, light_direction=None, ambient=0.0, shadow_step=None,
                  preintegration_table_size=256, color_space=DEFAULT_COLOR_SPACE, attenuation=None, gamma=None,
                  **unknown):
    """:func:`render` without the float32 rounding: a :class:`ReferenceResult` of float64 arrays.

    Parameters
    ----------
    vol, tf, cam : Volume, TransferFunction, Camera
        As for :func:`render`.
    model, step, interpolation, classification, compositing, early_termination
        As for :func:`render`.
    shading, gradient, level, light_direction, ambient, shadow_step
        As for :func:`render`.
    preintegration_table_size, color_space, attenuation, gamma, **unknown
        As for :func:`render`.

    Returns
    -------
    ReferenceResult
    """
    t0 = time.perf_counter()
    reject_unknown(unknown)
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
    space = check_color_space(color_space)
    if space == "linear":  # composite in linear light, as wv.render(color_space="linear") does
        tf = linear_transfer_function(tf)
    opt = resolve(vol, tf, model, step, interpolation, classification, compositing, early_termination,
                  shading, gradient, level, light_direction, ambient, shadow_step,
                  preintegration_table_size, attenuation, gamma)
    integ = _Integrator(vol, tf, opt, cam)
    origins, directions = cam.rays()
    H, W = cam.height, cam.width
    rgba, scalar, depth = _trace_all(integ, origins.reshape(-1, 3), directions.reshape(-1, 3))
    info = {"method": "reference", "model": opt["model"], "options": plain_options(opt),
            "seconds": time.perf_counter() - t0, "samples": int(integ.samples), "rays": H * W,
            "dtype": "float64", "color_space": space}
    return ReferenceResult(rgba.reshape(H, W, 4),
                           None if scalar is None else scalar.reshape(H, W),
                           None if depth is None else depth.reshape(H, W), info)


@_deprecate.keyword_only(renamed={"iso_value": "level"})
def render(vol, tf, cam, *, model="emission_absorption", step=None, interpolation=None,
           classification="post", compositing="front_to_back", early_termination=None, shading=None,
           gradient="central", level=None, light_direction=None, ambient=0.0, shadow_step=None,
           preintegration_table_size=256, color_space=DEFAULT_COLOR_SPACE, attenuation=None, gamma=None,
           **unknown):
    """Render ``vol`` with the float64 reference integrator of ``docs/integrator.md``.

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction or TransferFunction2D
        The transfer function. Gradient terms (``gradient_opacity``, a 2-D TF) classify each
        post-classified sample by ``|grad f|`` there (the ``gradient`` finite differences).
    cam : Camera
        The camera; one ray through each pixel centre.
    model : str
        ``"emission_absorption"`` (default), ``"absorption"``, ``"emission"``, ``"mip"``, ``"minip"``,
        ``"average"``, ``"isosurface"``, ``"scattering"``, ``"additive"``, ``"attenuated_mip"``,
        ``"mida"`` (:mod:`warpvol.reference.accumulations`).
    step : float, optional
        Segment length ``h`` in world units; default ``0.5 * min(vol.spacing)``.
    interpolation : {"trilinear", "nearest"}, optional
        Default ``"trilinear"``; ``"nearest"`` for a ``kind="labels"`` volume (label IDs are never
        interpolated; the reference has no per-label indicator interpolation).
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
    attenuation : float, optional
        ``attenuated_mip`` only: default 1.0, >= 0 (``None``: the default).
    gamma : float, optional
        ``mida`` only: default 0.0, in [-1, 1] (``None``: the default).
    **unknown
        Any other keyword is a ``TypeError`` listing the valid options.

    Returns
    -------
    Image
        ``rgba`` (float32), ``scalar`` for mip / minip / average, ``depth`` for isosurface, and
        ``info`` with ``method="reference"``, the options used, seconds and samples. The float64
        arrays are available from :func:`render_arrays`.

    Notes
    -----
    See :mod:`warpvol.reference` for the discretisation and the choices made where the spec is silent.
    """
    reject_unknown(unknown)
    res = render_arrays(vol, tf, cam, model=model, step=step, interpolation=interpolation,
                        classification=classification, compositing=compositing,
                        early_termination=early_termination, shading=shading, gradient=gradient,
                        level=level, light_direction=light_direction, ambient=ambient,
                        shadow_step=shadow_step, preintegration_table_size=preintegration_table_size,
                        color_space=color_space, attenuation=attenuation, gamma=gamma)
    return Image(res.rgba, scalar=res.scalar, depth=res.depth, info=res.info)


def integrate_ray(vol, tf, origin, direction, *, cam=None, **options):
    """Integrate one ray ``origin + t direction`` with the reference rules.

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction or TransferFunction2D
        The transfer function. Gradient terms (``gradient_opacity``, a 2-D TF) classify each
        post-classified sample by ``|grad f|`` there (the ``gradient`` finite differences).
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
    defaults = dict(model="emission_absorption", step=None, interpolation=None, classification="post",
                    compositing="front_to_back", early_termination=None, shading=None, gradient="central",
                    level=None, light_direction=None, ambient=0.0, shadow_step=None,
                    preintegration_table_size=256, color_space=DEFAULT_COLOR_SPACE, attenuation=None, gamma=None)
    options = _deprecate.rename(options, {"iso_value": "level"}, "integrate_ray()")
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise TypeError(f"unknown option(s) {', '.join(map(repr, unknown))}; valid: {', '.join(sorted(defaults))}")
    defaults.update(options)
    if check_color_space(defaults.pop("color_space")) == "linear":
        tf = linear_transfer_function(tf)
    opt = resolve(vol, tf, **defaults)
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
