"""What the VTK renders of :mod:`warpvol.indirect` share: the off-screen window, the framebuffer
read-back and the check of an RGB argument.

:func:`warpvol.indirect.peers.render_vtk` (volume mappers) and :func:`warpvol.render_mesh` (surface
meshes) both draw into :func:`offscreen_plotter` and read the frame back with :func:`read_rgba`;
pyvista / VTK are imported only when a plotter is opened.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from .. import _validate

__all__ = ["offscreen_plotter", "prefer_headless_window", "read_rgba", "unit_rgb"]


def offscreen_plotter(width, height, **plotter_kw):
    """An off-screen ``pyvista.Plotter`` with a plain framebuffer: one sample per pixel (no
    multisampling or FXAA), colours as given (no sRGB), a flat background of alpha 0. ``RuntimeError``
    when no off-screen window can be opened.

    Parameters
    ----------
    width, height : int
        The window size in pixels.
    **plotter_kw
        Passed on to ``pyvista.Plotter``.

    Returns
    -------
    pyvista.Plotter
    """
    import pyvista as pv

    prefer_headless_window()
    try:
        plotter = pv.Plotter(off_screen=True, window_size=(width, height), **plotter_kw)
    except Exception as exc:
        raise RuntimeError(f"cannot open an off-screen VTK render window: {exc}") from exc
    plotter.disable_anti_aliasing()
    plotter.render_window.SetMultiSamples(0)
    plotter.render_window.SetUseSRGBColorSpace(False)
    plotter.renderer.SetUseFXAA(False)
    plotter.renderer.GradientBackgroundOff()
    plotter.renderer.SetBackgroundAlpha(0.0)
    return plotter


def prefer_headless_window():
    """Without a display, ask VTK for its EGL window directly.

    VTK's Linux wheels try X first and print "bad X server connection" before falling back to
    EGL (then OSMesa); naming EGL skips the failed attempt and the message. Only set when Linux has
    no ``DISPLAY`` / ``WAYLAND_DISPLAY`` and ``VTK_DEFAULT_OPENGL_WINDOW`` is not set already.
    """
    if (sys.platform.startswith("linux") and not os.environ.get("DISPLAY")
            and not os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def read_rgba(render_window, width, height):
    """The 8-bit RGBA framebuffer of ``render_window`` as float64 (H, W, 4) in [0, 1], row 0 at the top.

    Parameters
    ----------
    render_window : vtkRenderWindow
        A window that has rendered its frame.
    width, height : int
        Its size in pixels.

    Returns
    -------
    numpy.ndarray
        (height, width, 4), as VTK stores it (not premultiplied by warpvol).
    """
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkFloatArray

    arr = vtkFloatArray()
    render_window.GetRGBAPixelData(0, 0, width - 1, height - 1, 0, arr, 0)
    out = vtk_to_numpy(arr).reshape(height, width, 4)
    return out[::-1].astype(np.float64)  # VTK's row 0 is the bottom


def unit_rgb(name, value):
    """``value`` as a float64 RGB triple in [0, 1]; ``TypeError`` / ``ValueError`` naming ``name``.

    Parameters
    ----------
    name : str
        Argument name for the error messages.
    value : sequence of 3 float
        The RGB colour, each component in [0, 1].

    Returns
    -------
    numpy.ndarray
        Shape (3,).
    """
    rgb = _validate.vector3(name, value)
    if np.any(rgb < 0) or np.any(rgb > 1):
        raise ValueError(f"{name} must be RGB in [0, 1], got {tuple(rgb)}")
    return rgb
