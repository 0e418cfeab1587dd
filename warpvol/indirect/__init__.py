"""Indirect visualization and the VTK renders warpvol is measured against.

Modules
-------
``surfaces``     isosurface extraction (marching cubes), surface area, surface distance:
                 ``wv.isosurface``, ``wv.surface_area``, ``wv.surface_distance``
``mesh_render``  off-screen rendering of a surface mesh, pixel-aligned with ``wv.render``:
                 ``wv.render_mesh``
``peers``        the same scene through pyvista / VTK's volume mappers (``peers.render_vtk``,
                 ``peers.offscreen_available``): the outside yardstick for speed and images
``offscreen``    what ``mesh_render`` and ``peers`` share: the off-screen plotter, the framebuffer
                 read-back

Importing this package loads neither pyvista nor VTK; they are imported on first use.
"""

from .mesh_render import render_mesh
from .surfaces import BACKENDS, INVALID_MODES, SurfaceDistance, isosurface, surface_area, surface_distance

__all__ = ["isosurface", "surface_area", "surface_distance", "SurfaceDistance", "BACKENDS", "INVALID_MODES",
           "render_mesh"]
