"""Render a surface mesh off screen with pyvista / VTK, pixel-aligned with warpvol's own images.

:func:`render_mesh` draws a ``pyvista.PolyData`` (e.g. from :func:`warpvol.isosurface`) seen by a
:class:`~warpvol.Camera` and returns a :class:`~warpvol.Image` of the same size and layout as
``wv.render``: row 0 at the top, premultiplied display colour, alpha, and ``depth`` as the distance
from the ray origin of each pixel (the eye, or the eye plane for orthographic cameras) to the
surface, ``inf`` where nothing is hit.

Camera
------
``cam.to_pyvista()`` is the renderer's active camera (position, focal point, orthogonalised view
up, vertical ``view_angle``, ``parallel_scale``: VTK's meanings, ``docs/conventions.md``) and the window is
``(cam.width, cam.height)``. OpenGL rasterises at pixel centres, the points warpvol's rays pass
through, so a pixel is covered exactly when its centre ray hits a triangle (no anti-aliasing).

Colour and alpha
----------------
The mesh is opaque, so alpha is the coverage read from the z-buffer (1 where a fragment was
written, 0 elsewhere) and the premultiplied colour is the framebuffer colour there (0 elsewhere):
``C = F - (1 - A) b`` for the clear colour ``b``. sRGB conversion is off in the window, so colours
reach the framebuffer as given (display values, as in :mod:`warpvol.indirect.peers`); they are read back as 8-bit.

Shading
-------
``shading=wv.Phong(ka, kd, ks, p)`` with the default headlight is VTK's single-headlight path,
``c (k_a + k_d n.v) + k_s (n.v)^p`` with two-sided lighting and per-fragment interpolated point
normals: for a headlight this is warpvol's Blinn-Phong (``l = v``, so ``h = v``), and a ray-cast
``model="isosurface"`` shades the same way with the same ``-grad f`` normals. With
``light_direction`` set, VTK's directional-light path uses the Phong reflection vector for the
highlight (``(r.v)^p`` instead of Blinn's ``(n.h)^p``) and ``max(n.l, 0)`` after flipping back
faces, not warpvol's ``|n.l|``; the diffuse term agrees on front faces. VTK clamps colour to 1.
``shading=None`` draws the flat colour.

Depth
-----
The z-buffer value ``z`` in [0, 1] is mapped back to eye-space depth with the clipping range
``(n, f)``: perspective ``z_e = 2 n f / ((f + n) - (2 z - 1)(f - n))``, orthographic
``z_e = n + z (f - n)``; the distance along the pixel's ray is ``z_e / (d . f_view)`` for the unit
ray direction ``d`` (``z_e`` itself for orthographic). The clipping range is fitted to the mesh,
so the 24-bit buffer resolves about ``(f - n) 2^-24`` near the far plane (perspective: finer near).
"""

from __future__ import annotations

import time

import numpy as np

from .. import _deprecate
from ..scene.camera import Camera
from ..scene.image import Image
from ..scene.lighting import Phong
from .offscreen import offscreen_plotter, read_rgba, unit_rgb

__all__ = ["render_mesh"]

_DEFAULT = object()


@_deprecate.keyword_only(positional=("color", "shading", "background"))
def render_mesh(mesh, cam, *, color=(0.9, 0.9, 0.9), shading=_DEFAULT, background=(0.0, 0.0, 0.0)):
    """Render ``mesh`` seen by ``cam`` off screen with pyvista; returns a pixel-aligned Image.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangles in world coordinates; point array ``"Normals"`` (or the active normals) is used
        for smooth shading when present, else VTK's flat face normals.
    cam : Camera
        The warpvol camera, converted exactly (``cam.to_pyvista()``); sets the image size.
    color : sequence of 3 float
        RGB of the surface material as displayed, in [0, 1].
    shading : Phong or None
        Lighting (module docstring); default ``wv.Phong()`` with a headlight, as ``model="isosurface"``.
    background : sequence of 3 float
        RGB the frame is cleared to before drawing. It is removed again from the returned
        premultiplied colour (``C = F - (1 - A) b``); choose the display background with
        ``img.save(background=...)`` / ``img.to_uint8(background=...)``.

    Returns
    -------
    Image
        ``rgba`` (H, W, 4) float32 premultiplied display colour and coverage alpha, row 0 at the top;
        ``depth`` (H, W) float32 distance from the ray origin to the surface (``inf`` = miss);
        ``info`` with ``method`` ("mesh"), ``seconds`` (the render), ``n_points``, ``n_faces``,
        ``clipping_range``, ``render_window``, ``vtk_version``.

    Raises
    ------
    TypeError
        ``mesh`` not a PolyData, ``cam`` not a Camera, ``shading`` neither Phong nor None.
    ValueError
        ``color`` / ``background`` outside [0, 1], or an empty mesh.
    RuntimeError
        Off-screen rendering is unavailable.
    """
    import pyvista as pv

    if not isinstance(mesh, pv.PolyData):
        raise TypeError(f"mesh must be a pyvista.PolyData, got {type(mesh).__name__}")
    if mesh.n_points == 0 or mesh.n_cells == 0:
        raise ValueError("mesh is empty; nothing to render")
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
    color = unit_rgb("color", color)
    bg = unit_rgb("background", background)
    if shading is _DEFAULT:
        shading = Phong()
    if shading is not None and not isinstance(shading, Phong):
        raise TypeError(f"shading must be a warpvol.Phong or None, got {type(shading).__name__}")

    from vtkmodules.vtkCommonCore import vtkFloatArray, vtkVersion
    from vtkmodules.vtkRenderingCore import vtkActor, vtkLight, vtkPolyDataMapper

    W, H = cam.width, cam.height
    plotter = offscreen_plotter(W, H, lighting="none")  # one sample per pixel, colours as given
    try:
        rw, ren = plotter.render_window, plotter.renderer
        ren.SetBackground(*bg)

        surf = mesh
        normals = mesh.point_data.active_normals_name or ("Normals" if "Normals" in mesh.point_data else None)
        if normals and normals != mesh.point_data.active_normals_name:
            surf = mesh.copy(deep=False)  # do not change the caller's mesh
            surf.point_data.active_normals_name = normals
        mapper = vtkPolyDataMapper()
        mapper.SetInputData(surf)
        mapper.ScalarVisibilityOff()
        actor = vtkActor()
        actor.SetMapper(mapper)
        prop = actor.GetProperty()
        prop.SetAmbientColor(*color)
        prop.SetDiffuseColor(*color)
        prop.SetSpecularColor(1.0, 1.0, 1.0)
        prop.SetOpacity(1.0)
        if shading is None:
            prop.LightingOff()
            prop.SetAmbient(0.0)
            prop.SetDiffuse(1.0)
            prop.SetSpecular(0.0)
        else:
            prop.LightingOn()
            if normals:
                prop.SetInterpolationToPhong()  # per-fragment interpolated point normals
            else:
                prop.SetInterpolationToFlat()
            prop.SetAmbient(shading.ambient)
            prop.SetDiffuse(shading.diffuse)
            prop.SetSpecular(shading.specular)
            prop.SetSpecularPower(shading.shininess)
            light = vtkLight()
            light.SetIntensity(1.0)
            light.SetColor(1.0, 1.0, 1.0)
            if shading.light_direction is None:
                light.SetLightTypeToHeadlight()
            else:
                # A directional scene light shining from focal + direction toward the focal point
                light.SetLightTypeToSceneLight()
                light.SetPositional(False)
                fp = np.asarray(cam.focal_point)
                light.SetFocalPoint(*fp)
                light.SetPosition(*(fp + np.asarray(shading.light_direction)))
            ren.AddLight(light)
        ren.TwoSidedLightingOn()
        ren.AddActor(actor)

        plotter.camera = cam.to_pyvista()
        ren.ResetCameraClippingRange()
        vcam = ren.GetActiveCamera()
        t0 = time.perf_counter()
        rw.Render()
        if hasattr(rw, "WaitForCompletion"):
            rw.WaitForCompletion()
        seconds = time.perf_counter() - t0
        size = tuple(rw.GetSize())
        if size != (W, H):
            raise RuntimeError(f"VTK opened a {size[0]}x{size[1]} window instead of {W}x{H}")

        frame = read_rgba(rw, W, H)
        zarr = vtkFloatArray()
        rw.GetZbufferData(0, 0, W - 1, H - 1, zarr)
        from vtkmodules.util.numpy_support import vtk_to_numpy

        z = vtk_to_numpy(zarr).reshape(H, W)[::-1].astype(np.float64)  # row 0 at the top
        near, far = vcam.GetClippingRange()
        info = {"method": "mesh", "seconds": float(seconds), "n_points": int(mesh.n_points),
                "n_faces": int(mesh.n_cells), "clipping_range": (float(near), float(far)),
                "color": tuple(float(c) for c in color), "shading": shading,
                "background": tuple(float(c) for c in bg), "image_size": (W, H),
                "render_window": rw.GetClassName(), "vtk_version": vtkVersion.GetVTKVersion()}
    finally:
        plotter.close()

    hit = z < 1.0
    alpha = hit.astype(np.float64)
    colour = np.clip(frame[..., :3] - (1.0 - alpha)[..., None] * bg, 0.0, 1.0) * alpha[..., None]
    rgba = np.concatenate([colour, alpha[..., None]], axis=-1).astype(np.float32)
    depth = np.full((H, W), np.inf)
    depth[hit] = _eye_distance(cam, z, near, far)[hit]
    return Image(rgba, depth=depth.astype(np.float32), info=info)


def _eye_distance(cam, z, near, far):
    """Distance along each pixel's ray from the z-buffer values ``z`` (module docstring)."""
    if cam.parallel_projection:
        return near + z * (far - near)
    z_ndc = 2.0 * z - 1.0
    z_eye = 2.0 * near * far / ((far + near) - z_ndc * (far - near))
    _, directions = cam.rays()
    cos = directions @ cam.direction  # d . f_view for the unit ray of each pixel centre
    return z_eye / cos

