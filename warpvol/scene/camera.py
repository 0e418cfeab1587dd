"""The camera: VTK / pyvista names and meanings, so conversion both ways is exact.

Conventions (``docs/conventions.md``)
-------------------------------------
- ``view_angle`` is the full *vertical* field of view in degrees (perspective).
- ``parallel_scale`` is *half* the image height in world units (orthographic).
- Pixel ``(row, col)`` is sampled by the ray through its centre; row 0 is the top.

Ray of pixel (row, col), with ``u = (2 (col + 1/2) / W - 1)`` and ``v = (1 - 2 (row + 1/2) / H)``:

- perspective: from the eye ``position`` along ``normalize(f + u tan(θ/2) (W/H) r + v tan(θ/2) up)``;
- orthographic: from ``position + u s (W/H) r + v s up`` along ``f``, with ``s = parallel_scale``;

where ``f`` is the unit view direction, ``up`` the view-up orthogonalised against it and
``r = f × up``. The ray parameter ``t`` is the world distance from the ray origin.
"""

from __future__ import annotations

import numpy as np

from .. import _deprecate, _validate

__all__ = ["Camera"]

_MAX_PIXELS = 1 << 26  # 64 Mpixel: 8192 x 8192


def view_basis(position, focal_point, view_up):
    """``(right, up, forward)`` unit vectors of a camera at ``position`` looking at ``focal_point``:
    ``forward`` normalised, ``up`` the view-up with its ``forward`` part removed (Gram-Schmidt),
    ``right = forward x up``. :class:`Camera` takes its basis from here, and the adjoint's camera
    chain its central differences (``raycast_adjoint._camera_gradient``) without building cameras.

    Parameters
    ----------
    position, focal_point, view_up : numpy.ndarray
        float64 ``(3,)``; a valid camera's (no checks here: :class:`Camera` makes them).
    """
    forward = focal_point - position
    forward = forward / np.linalg.norm(forward)
    up = view_up - forward * np.dot(view_up, forward)
    up = up / np.linalg.norm(up)
    return np.cross(forward, up), up, forward


class Camera:
    """A pinhole (perspective) or orthographic camera.

    Parameters
    ----------
    position : sequence of 3 float
        The eye, world (x, y, z).
    focal_point : sequence of 3 float
        The point looked at; must differ from ``position``.
    view_up : sequence of 3 float, optional
        Up direction; orthogonalised against the view direction, must not be parallel to it.
    view_angle : float, optional
        Full vertical field of view in degrees, in (0, 180). Default 30 (VTK's default).
    parallel_projection : bool, optional
        Orthographic when True.
    parallel_scale : float, optional
        Half the image height in world units (orthographic), > 0.
    width, height : int, optional
        Image size in pixels, 1 ... 8192 each.
    """

    def __init__(self, position, focal_point, view_up=(0.0, 0.0, 1.0), view_angle=30.0,
                 parallel_projection=False, parallel_scale=1.0, width=256, height=256):
        self.position = _validate.vector3("position", position)
        self.focal_point = _validate.vector3("focal_point", focal_point)
        view_up = _validate.vector3("view_up", view_up, nonzero=True)
        forward = self.focal_point - self.position
        dist = np.linalg.norm(forward)
        scale = max(np.abs(self.position).max(), np.abs(self.focal_point).max(), 1.0)
        if dist <= 1e-12 * scale:
            raise ValueError("position and focal_point coincide; the camera needs a view direction")
        forward = forward / dist
        up = view_up - forward * np.dot(view_up, forward)
        if np.linalg.norm(up) <= 1e-9 * np.linalg.norm(view_up):
            raise ValueError(f"view_up {tuple(view_up)} is parallel to the view direction {tuple(forward)}")
        self.view_up = view_up
        self.view_angle = _validate.real_number("view_angle", view_angle, low=0.0, high=180.0,
                                                low_open=True, high_open=True)
        self.parallel_projection = _validate.boolean("parallel_projection", parallel_projection)
        self.parallel_scale = _validate.real_number("parallel_scale", parallel_scale, low=0.0, low_open=True)
        self.width = _validate.integer("width", width, low=1, high=8192)
        self.height = _validate.integer("height", height, low=1, high=8192)
        if self.width * self.height > _MAX_PIXELS:
            raise ValueError(f"width * height must be <= {_MAX_PIXELS}, got {self.width * self.height}")
        self._right, self._up, self._forward = view_basis(self.position, self.focal_point, view_up)

    # --- frame ----------------------------------------------------------------------------
    @property
    def direction(self):
        """Unit view direction (position -> focal point)."""
        return self._forward.copy()

    @property
    def basis(self):
        """``(right, up, forward)`` unit vectors, right-handed with right = forward x up."""
        return self._right.copy(), self._up.copy(), self._forward.copy()

    @property
    def distance(self):
        """Distance from the eye to the focal point."""
        return float(np.linalg.norm(self.focal_point - self.position))

    @property
    def aspect(self):
        return self.width / self.height

    @property
    def tan_half_angle(self):
        return float(np.tan(np.radians(self.view_angle) / 2.0))

    def replace(self, **changes):
        """A copy with some constructor arguments changed (e.g. ``width=64, height=64``).

        Parameters
        ----------
        **changes
            Constructor argument -> new value (``position``, ``focal_point``, ``view_up``,
            ``view_angle``, ``parallel_projection``, ``parallel_scale``, ``width``, ``height``);
            another name is a ``TypeError``.

        Returns
        -------
        Camera
        """
        kw = dict(position=self.position, focal_point=self.focal_point, view_up=self.view_up,
                  view_angle=self.view_angle, parallel_projection=self.parallel_projection,
                  parallel_scale=self.parallel_scale, width=self.width, height=self.height)
        unknown = set(changes) - set(kw)
        if unknown:
            raise TypeError(f"unknown Camera argument(s) {sorted(unknown)}; valid: {sorted(kw)}")
        kw.update(changes)
        return Camera(**kw)

    def rays(self):
        """Ray origins and unit directions for every pixel centre (float64 numpy).

        Returns
        -------
        origins, directions : ndarray, shape (height, width, 3)
        """
        H, W = self.height, self.width
        u = (2.0 * (np.arange(W) + 0.5) / W - 1.0)[None, :, None]
        v = (1.0 - 2.0 * (np.arange(H) + 0.5) / H)[:, None, None]
        r, up, f = self._right, self._up, self._forward
        if self.parallel_projection:
            s = self.parallel_scale
            origins = self.position + u * (s * self.aspect) * r + v * s * up
            directions = np.broadcast_to(f, (H, W, 3)).copy()
        else:
            t = self.tan_half_angle
            d = f + u * (t * self.aspect) * r + v * t * up
            directions = d / np.linalg.norm(d, axis=-1, keepdims=True)
            origins = np.broadcast_to(self.position, (H, W, 3)).copy()
        return origins, directions

    def project(self, points):
        """Pixel coordinates ``(col, row)`` (continuous, pixel centres at +0.5) and depth along the
        view direction of world points, shape (..., 3) -> ((..., 2), (...)).

        Parameters
        ----------
        points : array_like, shape (..., 3)
            World ``(x, y, z)`` points.

        Returns
        -------
        pixels : ndarray, shape (..., 2)
            ``(col, row)``, row 0 at the top; points at or behind the eye of a perspective camera
            give inf / NaN or mirrored coordinates.
        depth : ndarray, shape (...)
            Distance from the camera position along the view direction, world units.
        """
        p = np.asarray(points, dtype=np.float64) - self.position
        x, y, z = p @ self._right, p @ self._up, p @ self._forward
        if self.parallel_projection:
            u = x / (self.parallel_scale * self.aspect)
            v = y / self.parallel_scale
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                u = x / (z * self.tan_half_angle * self.aspect)
                v = y / (z * self.tan_half_angle)
        col = (u + 1.0) * 0.5 * self.width
        row = (1.0 - v) * 0.5 * self.height
        return np.stack([col, row], axis=-1), z

    # --- construction ---------------------------------------------------------------------
    @classmethod
    @_deprecate.keyword_only(positional=("azimuth", "elevation", "width", "height"))
    def orbit(cls, vol, *, azimuth=30.0, elevation=20.0, width=256, height=256, zoom=1.0, **camera_kw):
        """A camera on a sphere around the volume, framing the whole box.

        Parameters
        ----------
        vol : Volume
            Its box centre is the focal point; its bounding sphere is framed.
        azimuth : float
            Degrees around the world z axis. 0 puts the eye on the -y side looking toward +y.
        elevation : float
            Degrees above the xy plane, in [-90, 90].
        width, height : int
            Image size in pixels.
        zoom : float
            > 1 moves closer (perspective) or narrows ``parallel_scale`` (orthographic).
        **camera_kw
            ``view_angle``, ``parallel_projection``, ``view_up`` (default: the orbit's own up, which
            is world +z tilted with the elevation).
        """
        unknown = set(camera_kw) - {"view_angle", "parallel_projection", "view_up"}
        if unknown:
            raise TypeError(f"unknown Camera.orbit argument(s) {sorted(unknown)}; "
                            "valid: view_angle, parallel_projection, view_up, zoom")
        if not hasattr(vol, "bounds"):
            raise TypeError(f"vol must be a Volume, got {type(vol).__name__}")
        az = np.radians(_validate.real_number("azimuth", azimuth))
        el = np.radians(_validate.real_number("elevation", elevation, low=-90.0, high=90.0))
        zoom = _validate.real_number("zoom", zoom, low=0.0, low_open=True)
        lo, hi = vol.bounds
        center = (lo + hi) / 2.0
        radius = max(np.linalg.norm(hi - lo) / 2.0, 1e-12)
        back = np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
        up = np.array([-np.sin(az) * np.sin(el), np.cos(az) * np.sin(el), np.cos(el)])
        view_angle = camera_kw.get("view_angle", 30.0)
        parallel = camera_kw.get("parallel_projection", False)
        view_up = camera_kw.get("view_up", up)
        width = _validate.integer("width", width, low=1, high=8192)
        height = _validate.integer("height", height, low=1, high=8192)
        aspect = width / height
        half_v = np.radians(_validate.real_number("view_angle", view_angle, low=0.0, high=180.0,
                                                  low_open=True, high_open=True)) / 2.0
        half_h = np.arctan(np.tan(half_v) * aspect)
        half = min(half_v, half_h)
        dist = radius / np.sin(half) / zoom
        dist = max(dist, radius * 1.0001 / zoom)
        scale = radius * max(1.0, 1.0 / aspect) / zoom
        return cls(center + dist * back, center, view_up=view_up, view_angle=view_angle,
                   parallel_projection=parallel, parallel_scale=scale, width=width, height=height)

    @classmethod
    def from_pyvista(cls, camera, width=256, height=256):
        """Convert a ``pyvista.Camera`` (or a plotter's ``.camera``); exact, same names.

        Parameters
        ----------
        camera : pyvista.Camera
            Its position, focal point, up, view angle, projection and parallel scale are taken.
        width, height : int, optional
            The image size in pixels (default 256 x 256; a pyvista camera has none).

        Returns
        -------
        Camera
        """
        return cls(camera.position, camera.focal_point, view_up=camera.up, view_angle=camera.view_angle,
                   parallel_projection=bool(camera.parallel_projection),
                   parallel_scale=camera.parallel_scale, width=width, height=height)

    def to_pyvista(self):
        """A ``pyvista.Camera`` with the same position, focal point, up, angle and scale."""
        import pyvista as pv

        cam = pv.Camera()
        cam.position = tuple(self.position)
        cam.focal_point = tuple(self.focal_point)
        cam.up = tuple(self._up)
        cam.view_angle = self.view_angle
        cam.parallel_projection = self.parallel_projection
        cam.parallel_scale = self.parallel_scale
        return cam

    def __repr__(self):
        kind = (f"parallel_scale={self.parallel_scale:g}" if self.parallel_projection
                else f"view_angle={self.view_angle:g}")
        return (f"Camera(position={tuple(np.round(self.position, 4).tolist())}, "
                f"focal_point={tuple(np.round(self.focal_point, 4).tolist())}, {kind}, {self.width}x{self.height})")
