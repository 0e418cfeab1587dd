"""Test scenes with closed-form images, and cameras aligned with the voxel grid.

Each scene function returns a :class:`Scene` with ``.volume`` (a :class:`~warpvol.Volume`), ``.tf`` (a
:class:`~warpvol.TransferFunction`) and ``.exact(cam, model=...)``, the analytic image (premultiplied
rgba, float64, (H, W, 4)) of the *continuous* optical model of ``docs/conventions.md`` on the scene's ideal
field, for the models listed in ``scene.models``:

=====================  ==================================================  ========================
scene                  field and TF                                         what is exact
=====================  ==================================================  ========================
:func:`slab`           constant over the whole box; constant TF             every step, every view
:func:`sphere`         distance field ``R - |x - c|``; TF step at 0          ideal sphere chords
:func:`gaussian_blob`  ``A exp(-|x-c|^2 / 2 sigma^2)``; ``kappa = k s``        erf optical depth
:func:`marschner_lobb` Marschner & Lobb (1994) test signal                   none (convergence only)
=====================  ==================================================  ========================

The analytic answers are computed here independently of :mod:`warpvol.reference` (their own
ray/box clipping), so the reference can be tested against them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _deprecate, _validate
from ..scene.camera import Camera
from ..scene.lighting import Phong
from ..scene.transfer import TransferFunction
from ..scene.volume import Volume

__all__ = ["Scene", "SlabScene", "SphereScene", "GaussianBlobScene", "MarschnerLobbScene",
           "slab", "sphere", "gaussian_blob", "marschner_lobb", "marschner_lobb_field",
           "orthographic_axis_camera", "clip_rays"]

_AXES = {"x": 0, "y": 1, "z": 2}


# --- geometry ---------------------------------------------------------------------------------------
def clip_rays(vol, cam):
    """Camera rays clipped to ``vol.bounds`` (same slab rule as ``docs/integrator.md``).

    Parameters
    ----------
    vol : Volume
        The volume; rays are clipped to its box of voxel centres.
    cam : Camera
        The camera; one ray per pixel centre.

    Returns
    -------
    origins, directions : ndarray, shape (H, W, 3)
    t_in, t_out : ndarray, shape (H, W)
        ``t_in = max(0, entry)``, ``t_out = exit``.
    hit : ndarray of bool, shape (H, W)
        ``t_out > t_in``.
    """
    o, d = cam.rays()
    lo, hi = vol.bounds
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    par = d == 0.0
    inside = (o >= lo) & (o <= hi)
    near = np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=-1)
    far = np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=-1)
    t_in = np.maximum(near, 0.0)
    return o, d, t_in, far, far > t_in


def _sphere_interval(o, d, center, radius):
    """Entry / exit ``t`` of rays with the sphere; ``(nan, nan)`` on a miss."""
    oc = o - center
    b = np.sum(oc * d, axis=-1)
    c = np.sum(oc * oc, axis=-1) - radius * radius
    disc = b * b - c
    root = np.sqrt(np.where(disc > 0.0, disc, np.nan))
    return -b - root, -b + root


def orthographic_axis_camera(vol, axis="z", width=None, height=None, *, sign=None):
    """An orthographic camera looking along a grid axis with pixel centres on the voxel columns.

    Parameters
    ----------
    vol : Volume
    axis : {"x", "y", "z"}
        The view axis.
    width, height : int, optional
        Pixels; default the number of voxels along the image's horizontal / vertical axis, which
        puts every pixel centre exactly on a voxel column (one pixel per column).
    sign : {-1, +1}, optional
        View direction ``sign * e_axis``. Defaults: x -> -1 (eye on +x, up +z, right +y),
        y -> +1 (eye on -y, up +z, right +x), z -> -1 (eye on +z, up +y, right +x), so the image's
        columns run along the next axis in positive order and row 0 is the top.

    Returns
    -------
    Camera
        ``parallel_scale = height * d_v / 2`` (``d_v`` the spacing of the vertical axis), focal point
        the box centre, eye one diagonal beyond it.

    Raises
    ------
    ValueError
        When the two in-plane spacings differ (pixels are square, so they cannot line up with
        anisotropic columns).

    Notes
    -----
    Pixel ``(row, col)`` sees the voxel column ``(h, v) = (col, n_v - 1 - row)`` along the in-plane
    axes (for the defaults). Pixel centres are computed by ``Camera.rays`` in floating point; they are
    exact (so the outermost columns lie exactly on the box faces) when ``width`` and ``height`` are
    powers of two and the spacing and origin are dyadic. Use ``cam.project`` to map voxels to
    pixels in general.
    """
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    a = _AXES[_validate.choice("axis", axis, _AXES)]
    if sign is None:
        sign = {0: -1, 1: 1, 2: -1}[a]
    if sign not in (-1, 1):
        raise ValueError(f"sign must be -1 or +1, got {sign!r}")
    h_ax, v_ax = {0: (1, 2), 1: (0, 2), 2: (0, 1)}[a]
    sp = vol.spacing
    if not math.isclose(sp[h_ax], sp[v_ax], rel_tol=1e-12):
        raise ValueError(f"in-plane spacings differ ({sp[h_ax]:g} vs {sp[v_ax]:g}); square pixels cannot "
                         "line up with the voxel columns")
    dims = vol.dimensions
    width = dims[h_ax] if width is None else _validate.integer("width", width, low=1, high=8192)
    height = dims[v_ax] if height is None else _validate.integer("height", height, low=1, high=8192)
    forward = np.zeros(3)
    forward[a] = float(sign)
    up = np.zeros(3)
    up[v_ax] = 1.0
    center = vol.center
    dist = vol.diagonal + float(sp.max())
    return Camera(center - dist * forward, center, view_up=up, parallel_projection=True,
                  parallel_scale=height * sp[v_ax] / 2.0, width=width, height=height)


def _rgba(color, alpha, rgb=None):
    """Stack premultiplied colour and alpha into (H, W, 4)."""
    out = np.zeros(alpha.shape + (4,))
    out[..., :3] = np.asarray(color, dtype=np.float64) * alpha[..., None] if rgb is None else rgb
    out[..., 3] = alpha
    return out


def _homogeneous(model, color, kappa, L, a_unit=None):
    """rgba of homogeneous chords ``L`` (0 = miss) with extinction ``kappa`` and colour ``c``.

    emission-absorption ``A = 1 - exp(-kappa L)``, ``C = c A``; absorption ``C = 0``; emission
    ``C = c kappa L``, ``A = 0``.
    """
    A = -np.expm1(-kappa * L)
    if model == "emission_absorption":
        return _rgba(color, A)
    if model == "absorption":
        return _rgba((0.0, 0.0, 0.0), A)
    if model == "emission":
        return _rgba(color, np.zeros_like(L), rgb=np.asarray(color) * (kappa * L)[..., None])
    raise ValueError(model)


# --- scenes -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scene:
    """A volume, a transfer function and (where it exists) the closed-form image.

    Parameters
    ----------
    name : str
        The scene's name (``"slab"``, ``"sphere"`` ...).
    volume : Volume
        The sampled field.
    tf : TransferFunction
        Its transfer function.
    params : dict
        The parameters the scene was built with (radius, kappa, sigma ...).
    models : tuple of str
        Models :meth:`exact` supports.

    Notes
    -----
    A frozen dataclass: the parameters are also its attributes.
    """

    name: str
    volume: Volume
    tf: TransferFunction
    params: dict = field(default_factory=dict)
    models: tuple = ()

    def exact(self, cam, model="emission_absorption", **kw):
        """Analytic premultiplied rgba (H, W, 4), float64, of ``model`` seen by ``cam``.

        Parameters
        ----------
        cam : Camera
            The view.
        model : str
            One of :attr:`models`.
        **kw
            Options of the subclass's closed form.

        Raises
        ------
        NotImplementedError
            For a scene without a closed-form image (this base class).
        """
        raise NotImplementedError(f"scene {self.name!r} has no closed-form image")

    def _check(self, cam, model):
        if not isinstance(cam, Camera):
            raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
        if model not in self.models:
            raise ValueError(f"scene {self.name!r} has an exact image for models {', '.join(self.models)}; "
                             f"got {model!r}")


@dataclass(frozen=True)
class SlabScene(Scene):
    """Homogeneous material filling the whole box (see :func:`slab`).

    Parameters
    ----------
    name, volume, tf, params, models
        As for :class:`Scene`; ``models`` defaults to the models :meth:`exact` has a closed form for.
    """

    models: tuple = ("emission_absorption", "absorption", "emission", "mip", "minip", "average", "scattering")

    def chord(self, cam):
        """Chord length ``L = t_out - t_in`` through the box per pixel (0 on a miss), (H, W).

        Parameters
        ----------
        cam : Camera
            The view.
        """
        _, _, t_in, t_out, hit = clip_rays(self.volume, cam)
        return np.where(hit, t_out - t_in, 0.0)

    def exact(self, cam, model="emission_absorption", *, light_direction=None, ambient=0.0):
        """Closed-form rgba for any view.

        Parameters
        ----------
        cam : Camera
            The view (orthographic for ``scattering``).
        model : str
            One of :attr:`models`.
        light_direction : sequence of 3 float, optional
            ``scattering`` only: must be ``-cam.direction`` (light along the view, from behind the
            viewer; the default) and ``cam`` orthographic.
        ambient : float
            ``scattering`` only: the unshadowed fraction of the light (default 0).

        Returns
        -------
        ndarray, shape (H, W, 4), float64

        Notes
        -----
        With chord ``L``, extinction ``kappa`` and colour ``c``: ``A = 1 - e^{-kappa L}``, ``C = c A``
        (emission-absorption); ``C = 0`` (absorption); ``C = c kappa L, A = 0`` (emission);
        ``(c a, a)`` for mip / minip / average (``a`` the TF opacity of the constant value).

        Scattering with the light along the view: a point at depth ``t`` behind the entry sees the
        light through the same medium it was reached through, ``T_L = e^{-kappa t}``, so

        .. math:: C = \\int_0^L c\\,\\kappa e^{-\\kappa t}(a_0 + e^{-\\kappa t})\\,dt
                    = c\\,a_0 (1 - e^{-\\kappa L}) + \\tfrac{c}{2}(1 - e^{-2 \\kappa L}).
        """
        self._check(cam, model)
        kappa, color = self.params["kappa"], np.asarray(self.params["color"])
        L = self.chord(cam)
        if model in ("emission_absorption", "absorption", "emission"):
            return _homogeneous(model, color, kappa, L)
        if model in ("mip", "minip", "average"):
            a = float(self.tf.opacity(self.params["value"]))
            return _rgba(color, np.where(L > 0, a, 0.0))
        # scattering
        if not cam.parallel_projection:
            raise ValueError("the scattering closed form needs an orthographic camera (light along every ray)")
        light = -cam.direction if light_direction is None else _validate.vector3("light_direction", light_direction)
        light = light / np.linalg.norm(light)
        if np.abs(light + cam.direction).max() > 1e-12:
            raise ValueError("the scattering closed form needs light_direction = -cam.direction")
        A = -np.expm1(-kappa * L)
        C = color * (ambient * A - 0.5 * np.expm1(-2.0 * kappa * L))[..., None]
        return _rgba(color, A, rgb=C)


@dataclass(frozen=True)
class SphereScene(Scene):
    """Distance field of a sphere with a TF step at 0 (see :func:`sphere`).

    Parameters
    ----------
    name, volume, tf, params, models
        As for :class:`Scene`; ``models`` defaults to the models :meth:`exact` has a closed form for.
    """

    models: tuple = ("emission_absorption", "absorption", "emission", "mip", "minip", "isosurface")

    def intervals(self, cam):
        """``(t0, t1)``: the ideal sphere's chord clipped to the box, (H, W) each; ``t1 <= t0`` = empty.

        Parameters
        ----------
        cam : Camera
            The view.
        """
        o, d, t_in, t_out, hit = clip_rays(self.volume, cam)
        s0, s1 = _sphere_interval(o, d, self.params["center"], self.params["radius"])
        t0 = np.where(hit & np.isfinite(s0), np.maximum(t_in, s0), 0.0)
        t1 = np.where(hit & np.isfinite(s1), np.minimum(t_out, s1), 0.0)
        return t0, t1

    def chord(self, cam):
        """Length of the ray inside the ideal sphere and the box, (H, W).

        Parameters
        ----------
        cam : Camera
            The view.
        """
        t0, t1 = self.intervals(cam)
        return np.maximum(t1 - t0, 0.0)

    def first_hit(self, cam):
        """Distance to the first crossing of the sphere surface inside the box (inf = none), (H, W).

        The entry ``t_s0`` when it lies in ``[t_in, t_out)``; the exit ``t_s1`` when the ray starts
        inside the sphere (``t_s0 < t_in < t_s1 < t_out``), as the integrator's first sign change.

        Parameters
        ----------
        cam : Camera
            The view.
        """
        o, d, t_in, t_out, hit = clip_rays(self.volume, cam)
        s0, s1 = _sphere_interval(o, d, self.params["center"], self.params["radius"])
        with np.errstate(invalid="ignore"):
            enter = hit & (s0 >= t_in) & (s0 < t_out)
            leave = hit & ~enter & (s0 < t_in) & (s1 > t_in) & (s1 < t_out)
        return np.where(enter, s0, np.where(leave, s1, np.inf))

    def exact(self, cam, model="emission_absorption", *, shading=None):
        """Closed-form rgba on the ideal sphere.

        emission-absorption / absorption / emission as the slab on the sphere chord; mip / minip the TF
        of ``R - (min / max distance of the clipped chord to the centre)``; isosurface
        ``Phong(tf_rgb(0))`` with the exact radial normal at :meth:`first_hit` (alpha 1), with
        ``shading`` (default ``Phong()``) and the headlight ``-cam.direction``.

        Parameters
        ----------
        cam : Camera
            The view.
        model : str
            One of :attr:`models`.
        shading : Phong, optional
            ``isosurface`` only; its ``light_vector(cam)`` is used (default ``Phong()``, a headlight).

        Returns
        -------
        ndarray, shape (H, W, 4), float64

        Notes
        -----
        The rendered volume holds the distance field *sampled* at the voxel centres; trilinear
        interpolation of ``R - |x - c|`` lies below it by at most about ``h_v^2 / (4 R)`` near the
        surface (``h_v`` the voxel size: the interpolation error of a function with curvature
        ``1/R``), so the rendered surface sits slightly inside the ideal one. With post
        classification the TF step is only seen at segment midpoints, so each chord end is located to
        within one step: expect chord errors of order ``step`` (first order in the step).
        """
        self._check(cam, model)
        kappa, color = self.params["kappa"], np.asarray(self.params["color"])
        c, R = self.params["center"], self.params["radius"]
        if model in ("emission_absorption", "absorption", "emission"):
            return _homogeneous(model, color, kappa, self.chord(cam))
        o, d, t_in, t_out, hit = clip_rays(self.volume, cam)
        if model in ("mip", "minip"):
            if model == "mip":
                t = np.clip(-np.sum((o - c) * d, axis=-1), t_in, t_out)
                dist = np.linalg.norm(o + t[..., None] * d - c, axis=-1)
            else:
                dist = np.maximum(np.linalg.norm(o + t_in[..., None] * d - c, axis=-1),
                                  np.linalg.norm(o + t_out[..., None] * d - c, axis=-1))
            s = np.where(hit, R - dist, np.nan)
            rgba = self.tf(s)
            rgba[..., :3] *= rgba[..., 3:4]
            return rgba
        # isosurface
        phong = Phong() if shading is None else shading
        t = self.first_hit(cam)
        ok = np.isfinite(t)
        x = o + np.where(ok, t, 0.0)[..., None] * d
        n = x - c
        n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
        light = phong.light_vector(cam)
        v = -d
        hv = light + v
        hn = np.linalg.norm(hv, axis=-1, keepdims=True)
        hdir = hv / np.where(hn > 0, hn, 1.0)
        ndl = np.abs(np.sum(n * light, axis=-1))
        spec = np.where(hn[..., 0] > 0, np.abs(np.sum(n * hdir, axis=-1)) ** phong.shininess, 0.0)
        base = self.tf.color(0.0)
        rgb = base * (phong.ambient + phong.diffuse * ndl)[..., None] + (phong.specular * spec)[..., None]
        out = np.zeros(t.shape + (4,))
        out[ok, :3] = rgb[ok]
        out[ok, 3] = 1.0
        return out


def _erf(x):
    try:
        from scipy.special import erf
    except ImportError:  # pragma: no cover - scipy is a test dependency
        erf = np.frompyfunc(math.erf, 1, 1)
        return erf(np.asarray(x, dtype=np.float64)).astype(np.float64)
    return erf(x)


@dataclass(frozen=True)
class GaussianBlobScene(Scene):
    """Gaussian density with a TF whose extinction is ``k s`` (see :func:`gaussian_blob`).

    Parameters
    ----------
    name, volume, tf, params, models
        As for :class:`Scene`; ``models`` defaults to the models :meth:`exact` has a closed form for.
    """

    models: tuple = ("emission_absorption", "absorption", "emission", "mip")

    def optical_depth(self, cam):
        """Exact optical depth ``tau`` per pixel along the box-clipped ray, (H, W).

        .. math:: \\tau = k A \\sigma \\sqrt{\\pi/2}\\; e^{-d_\\perp^2 / 2\\sigma^2}
                  \\Bigl[\\mathrm{erf}\\frac{t_{out} - t_c}{\\sigma\\sqrt 2}
                  - \\mathrm{erf}\\frac{t_{in} - t_c}{\\sigma\\sqrt 2}\\Bigr]

        with ``t_c = (c - o) . d`` the closest approach and ``d_perp`` the ray's distance to ``c``.

        Parameters
        ----------
        cam : Camera
            The view.
        """
        p = self.params
        o, d, t_in, t_out, hit = clip_rays(self.volume, cam)
        oc = p["center"] - o
        tc = np.sum(oc * d, axis=-1)
        dperp2 = np.maximum(np.sum(oc * oc, axis=-1) - tc * tc, 0.0)
        s = p["sigma"]
        r2 = s * math.sqrt(2.0)
        tau = (p["k"] * p["amplitude"] * s * math.sqrt(math.pi / 2.0) * np.exp(-dperp2 / (2 * s * s))
               * (_erf((t_out - tc) / r2) - _erf((t_in - tc) / r2)))
        return np.where(hit, tau, 0.0)

    def exact(self, cam, model="emission_absorption"):
        """Closed-form rgba: absorption ``A = 1 - e^{-tau}``; emission-absorption ``C = c A`` (constant
        colour); emission ``C = c tau``, ``A = 0``; mip the TF of the largest density on the clipped
        chord ``A exp(-d_min^2 / 2 sigma^2)``.

        Parameters
        ----------
        cam : Camera
            The view.
        model : str
            One of :attr:`models`.

        Returns
        -------
        ndarray, shape (H, W, 4), float64

        Notes
        -----
        The rendered field is the Gaussian sampled at the voxel centres and trilinearly
        interpolated, which differs from the analytic density by ``O(h_v^2 / sigma^2)`` relative;
        the TF's extinction differs from ``k s`` by at most ``k^2 u ds^2 / 8`` (see
        :func:`gaussian_blob`).
        """
        self._check(cam, model)
        color = np.asarray(self.params["color"])
        if model in ("emission_absorption", "absorption", "emission"):
            tau = self.optical_depth(cam)
            A = -np.expm1(-tau)
            if model == "emission_absorption":
                return _rgba(color, A)
            if model == "absorption":
                return _rgba((0.0, 0.0, 0.0), A)
            return _rgba(color, np.zeros_like(tau), rgb=color * tau[..., None])
        p = self.params
        o, d, t_in, t_out, hit = clip_rays(self.volume, cam)
        t = np.clip(np.sum((p["center"] - o) * d, axis=-1), t_in, t_out)
        dist2 = np.sum((o + t[..., None] * d - p["center"]) ** 2, axis=-1)
        s = np.where(hit, p["amplitude"] * np.exp(-dist2 / (2 * p["sigma"] ** 2)), np.nan)
        rgba = self.tf(s)
        rgba[..., :3] *= rgba[..., 3:4]
        return rgba


@dataclass(frozen=True)
class MarschnerLobbScene(Scene):
    """The Marschner-Lobb signal (no closed-form image; see :func:`marschner_lobb`).

    Parameters
    ----------
    name, volume, tf, params, models
        As for :class:`Scene`; ``models`` defaults to none.
    """

    models: tuple = ()


# --- constructors -----------------------------------------------------------------------------------
def _grid(shape, spacing, origin):
    shape = tuple(int(_validate.integer("shape[i]", n, low=2, high=4096)) for n in shape)
    if len(shape) != 3:
        raise ValueError(f"shape must be (nz, ny, nx), got {shape}")
    spacing = _validate.vector3("spacing", spacing, positive=True)
    origin = _validate.vector3("origin", origin)
    return shape, spacing, origin


def _points(shape, spacing, origin):
    """World coordinates of every voxel centre as (nz, ny, nx, 3)."""
    nz, ny, nx = shape
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    return origin + np.stack([i, j, k], axis=-1) * spacing


def _color(color):
    c = _validate.vector3("color", color)
    if np.any(c < 0) or np.any(c > 1):
        raise ValueError(f"color must lie in [0, 1], got {tuple(c)}")
    return c


def slab(shape=(32, 32, 32), spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), axis="z", thickness=None,
         density=0.1, color=(1.0, 0.5, 0.25), *, value=1.0, unit_distance=1.0):
    """A homogeneous slab: constant material filling the whole box.

    Parameters
    ----------
    shape : (nz, ny, nx)
    spacing, origin : sequence of 3 float
        World (x, y, z). The spacing along ``axis`` is replaced when ``thickness`` is given.
    axis : {"x", "y", "z"}
        The slab normal.
    thickness : float, optional
        Box extent along ``axis``; sets that spacing to ``thickness / (n - 1)``.
    density : float
        Extinction ``kappa`` (1 / world unit), > 0.
    color : sequence of 3 float
        RGB of the material (as displayed).
    value : float
        The constant scalar (TF range ``[value - 1, value + 1]``).
    unit_distance : float
        TF unit distance; the TF opacity is ``a = 1 - exp(-kappa u)``.

    Returns
    -------
    SlabScene
        ``params``: kappa, color, value, thickness, axis, density.

    Notes
    -----
    The field is exactly constant (every interpolation returns ``value``), so the discrete
    integrator of ``docs/integrator.md`` is exact for every step and view: ``A = 1 - exp(-kappa L)``,
    ``C = c A`` with ``L`` the chord through the box.
    """
    shape, spacing, origin = _grid(shape, spacing, origin)
    a_idx = _AXES[_validate.choice("axis", axis, _AXES)]
    n_axis = shape[2 - a_idx]
    if thickness is not None:
        thickness = _validate.real_number("thickness", thickness, low=0.0, low_open=True)
        spacing = spacing.copy()
        spacing[a_idx] = thickness / (n_axis - 1)
    else:
        thickness = float(spacing[a_idx] * (n_axis - 1))
    kappa = _validate.real_number("density", density, low=0.0, low_open=True)
    color = _color(color)
    value = _validate.real_number("value", value)
    unit_distance = _validate.real_number("unit_distance", unit_distance, low=0.0, low_open=True)
    a = float(-np.expm1(-kappa * unit_distance))
    tf = TransferFunction([(value - 1.0, *color, a), (value + 1.0, *color, a)], unit_distance=unit_distance)
    vol = Volume(np.full(shape, value, dtype=np.float64), spacing=spacing, origin=origin, name="slab")
    params = dict(kappa=float(tf.extinction(value)), color=tuple(color), value=value, thickness=thickness,
                  axis=axis, density=kappa)
    return SlabScene("slab", vol, tf, params)


def sphere(shape=(32, 32, 32), spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), radius=None, center=None,
           density=0.2, color=(0.9, 0.7, 0.4), *, unit_distance=1.0):
    """A sphere given by its distance field ``f(x) = R - |x - c|`` and a TF step at ``f = 0``.

    Parameters
    ----------
    shape, spacing, origin
        The grid.
    radius : float, optional
        ``R``; default 0.35 times the smallest box extent.
    center : sequence of 3 float, optional
        ``c``; default the box centre.
    density : float
        Extinction ``kappa`` inside (``f > 0``).
    color : sequence of 3 float
        The material colour (the TF colour everywhere).
    unit_distance : float
        TF unit distance; inside, ``a = 1 - exp(-kappa u)``.

    Returns
    -------
    SphereScene
        ``params``: radius, center, kappa, color. ``level=0`` gives the surface.

    Notes
    -----
    The TF is 0 below ``f = 0`` and ``a = 1 - exp(-kappa u)`` above (a step, repeated control
    scalar). The closed forms are for the *ideal* sphere; the sampled, interpolated distance field
    deviates by ``O(h_v^2 / R)`` and the step by ``O(step)`` (see :meth:`SphereScene.exact`).
    """
    shape, spacing, origin = _grid(shape, spacing, origin)
    vol0 = Volume(np.zeros(shape), spacing=spacing, origin=origin)
    lo, hi = vol0.bounds
    center = vol0.center if center is None else _validate.vector3("center", center)
    radius = (0.35 * float(np.min(hi - lo)) if radius is None
              else _validate.real_number("radius", radius, low=0.0, low_open=True))
    kappa = _validate.real_number("density", density, low=0.0, low_open=True)
    color = _color(color)
    f = radius - np.linalg.norm(_points(shape, spacing, origin) - center, axis=-1)
    a = float(-np.expm1(-kappa * unit_distance))
    fmin = min(float(f.min()), -1.0)
    fmax = max(float(f.max()), radius, 1.0)
    tf = TransferFunction([(fmin, *color, 0.0), (0.0, *color, 0.0), (0.0, *color, a), (fmax, *color, a)],
                          unit_distance=unit_distance)
    vol = Volume(f, spacing=spacing, origin=origin, name="sphere")
    params = dict(radius=radius, center=np.asarray(center, dtype=np.float64), kappa=float(tf.extinction(fmax)),
                  color=tuple(color))
    return SphereScene("sphere", vol, tf, params)


def gaussian_blob(shape=(32, 32, 32), spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), center=None,
                  sigma=None, amplitude=1.0, k=None, color=(0.9, 0.6, 0.3), *, unit_distance=1.0,
                  tf_points=4097):
    """A Gaussian density ``rho(x) = A exp(-|x - c|^2 / 2 sigma^2)`` with extinction ``kappa = k rho``.

    Parameters
    ----------
    shape, spacing, origin
        The grid.
    center : sequence of 3 float, optional
        Default the box centre.
    sigma : float, optional
        Default 0.15 times the smallest box extent.
    amplitude : float
        ``A`` > 0, the peak density.
    k : float, optional
        Extinction per unit density; default so that the optical depth through the centre (whole
        line) is 2: ``k = 2 / (A sigma sqrt(2 pi))``.
    color : sequence of 3 float
        Constant colour, so the emission-absorption colour is ``c (1 - e^{-tau})``.
    unit_distance : float
        TF unit distance ``u`` (default 1).
    tf_points : int
        Control points of the TF over ``[0, A]``.

    Returns
    -------
    GaussianBlobScene
        ``params``: center, sigma, amplitude, k, color, kappa_error_bound.

    Notes
    -----
    A TF interpolates *opacity* linearly, and ``a`` linear in ``s`` is not ``kappa`` linear in ``s``.
    The TF therefore places ``tf_points`` control points ``s_i`` uniformly on ``[0, A]`` with
    ``a_i = 1 - exp(-k u s_i)``, so ``kappa(s_i) = k s_i`` exactly. Between them the linear
    interpolant of the concave ``g(s) = 1 - e^{-k u s}`` lies below ``g`` by at most
    ``ds^2 (k u)^2 e^{-k u s_i} / 8``, hence

    .. math:: 0 \\le k s - \\kappa_{TF}(s) \\le \\frac{k^2 u\\, ds^2}{8} e^{k u\\, ds}
              \\quad (ds = A / (n - 1)),

    stored as ``params["kappa_error_bound"]`` (about 4e-10 k^2 u A^2 for 4097 points). The exact
    optical depth is in :meth:`GaussianBlobScene.optical_depth`.
    """
    shape, spacing, origin = _grid(shape, spacing, origin)
    vol0 = Volume(np.zeros(shape), spacing=spacing, origin=origin)
    lo, hi = vol0.bounds
    center = vol0.center if center is None else _validate.vector3("center", center)
    sigma = (0.15 * float(np.min(hi - lo)) if sigma is None
             else _validate.real_number("sigma", sigma, low=0.0, low_open=True))
    amplitude = _validate.real_number("amplitude", amplitude, low=0.0, low_open=True)
    k = (2.0 / (amplitude * sigma * math.sqrt(2.0 * math.pi)) if k is None
         else _validate.real_number("k", k, low=0.0, low_open=True))
    color = _color(color)
    tf_points = _validate.integer("tf_points", tf_points, low=2, high=1 << 20)
    r2 = np.sum((_points(shape, spacing, origin) - center) ** 2, axis=-1)
    rho = amplitude * np.exp(-r2 / (2.0 * sigma * sigma))
    s = np.linspace(0.0, amplitude, tf_points)
    a = -np.expm1(-k * unit_distance * s)
    pts = np.column_stack([s, np.tile(color, (tf_points, 1)), a])
    tf = TransferFunction(pts, unit_distance=unit_distance)
    ds = amplitude / (tf_points - 1)
    bound = k * k * unit_distance * ds * ds / 8.0 * math.exp(k * unit_distance * ds)
    vol = Volume(rho, spacing=spacing, origin=origin, name="gaussian_blob")
    params = dict(center=np.asarray(center, dtype=np.float64), sigma=sigma, amplitude=amplitude, k=k,
                  color=tuple(color), kappa_error_bound=bound)
    return GaussianBlobScene("gaussian_blob", vol, tf, params)


def marschner_lobb_field(x, y, z, f_m=6.0, alpha=0.25):
    """The Marschner-Lobb test signal on ``[-1, 1]^3``.

    .. math:: \\rho(x, y, z) = \\frac{1 - \\sin(\\pi z / 2) + \\alpha\\,(1 + \\rho_r(\\sqrt{x^2 + y^2}))}
              {2 (1 + \\alpha)}, \\qquad \\rho_r(r) = \\cos(2 \\pi f_M \\cos(\\pi r / 2))

    Values lie in [0, 1]. Marschner & Lobb, "An evaluation of reconstruction filters for volume
    rendering", IEEE Visualization 1994.

    Parameters
    ----------
    x, y, z : array_like
        Coordinates in ``[-1, 1]``, broadcast together.
    f_m : float
        The signal frequency ``f_M`` (default 6).
    alpha : float
        The modulation ``alpha`` (default 0.25).

    Returns
    -------
    ndarray
        float64, the broadcast shape.
    """
    x, y, z = (np.asarray(v, dtype=np.float64) for v in (x, y, z))
    r = np.sqrt(x * x + y * y)
    rho_r = np.cos(2.0 * np.pi * f_m * np.cos(np.pi * r / 2.0))
    return (1.0 - np.sin(np.pi * z / 2.0) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))


@_deprecate.keyword_only(renamed={"iso_value": "level"})
def marschner_lobb(n=41, *, f_m=6.0, alpha=0.25, level=0.5, width=0.05, opacity=0.9,
                   color=(0.9, 0.8, 0.6), unit_distance=None):
    """The Marschner-Lobb signal sampled at ``n^3`` points on ``[-1, 1]^3``.

    Parameters
    ----------
    n : int
        Samples per axis (41 in the original paper; spacing ``2 / (n - 1)``).
    f_m, alpha : float
        Signal frequency and modulation (6 and 0.25 in the paper).
    level, width, opacity : float
        The TF is a tent of opacity ``opacity`` at ``level`` of half-width ``width`` (the classic
        iso-surface look); use ``level`` with ``model="isosurface"``. ``iso_value`` is the deprecated
        alias of ``level``.
    color : sequence of 3 float
        The TF colour (constant).
    unit_distance : float, optional
        Default the grid spacing.

    Returns
    -------
    MarschnerLobbScene
        No closed-form image; ``params["field"]`` is :func:`marschner_lobb_field` for sampling the
        analytic signal (convergence and reconstruction-quality studies).
    """
    n = _validate.integer("n", n, low=2, high=1024)
    h = 2.0 / (n - 1)
    g = -1.0 + h * np.arange(n)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    data = marschner_lobb_field(x, y, z, f_m=f_m, alpha=alpha)
    color = _color(color)
    lo, hi = level - width, level + width
    tf = TransferFunction([(min(lo, 0.0) - 1e-9, *color, 0.0), (lo, *color, 0.0), (level, *color, opacity),
                           (hi, *color, 0.0), (max(hi, 1.0) + 1e-9, *color, 0.0)],
                          unit_distance=h if unit_distance is None else unit_distance)
    vol = Volume(data, spacing=(h, h, h), origin=(-1.0, -1.0, -1.0), name="marschner_lobb")
    params = dict(f_m=f_m, alpha=alpha, level=level,
                  field=lambda x, y, z: marschner_lobb_field(x, y, z, f_m=f_m, alpha=alpha))
    return MarschnerLobbScene("marschner_lobb", vol, tf, params)
