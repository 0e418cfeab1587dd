"""Indirect visualization: isosurface extraction, surface area and surface distance.

``wv.isosurface``, ``wv.surface_area`` and ``wv.surface_distance`` live here and are re-exported by
:mod:`warpvol.indirect` (the module is not called ``isosurface`` so that it never shadows the
function as an attribute of that package).

An isosurface ``{x : f(x) = level}`` of the trilinearly reconstructed field is approximated by a
triangle mesh with *marching cubes* (Lorensen & Cline 1987): every cell of 2 x 2 x 2 voxels is
classified by which of its 8 corners lie at or above the level (256 cases), the surface crosses each
cell edge whose ends lie on different sides at the linearly interpolated point
``p = p_0 + (level - f_0) / (f_1 - f_0) (p_1 - p_0)``, and a case table joins those edge points into
triangles. Two backends compute the same construction:

``"pyvista"``
    VTK's *flying edges* (Schroeder, Maynard & Geveci 2015, "Flying edges: a high-performance
    scalable isocontouring algorithm", IEEE LDAV), ``pyvista.ImageData.contour(method="flying_edges")``:
    marching cubes reorganised into passes along grid edges (x rows first), so that every edge is
    visited once and the output is allocated exactly; multithreaded.
``"skimage"``
    ``skimage.measure.marching_cubes`` (Lewiner et al. 2003, the topologically consistent variant of
    the case table). It takes the array in warpvol's ``(nz, ny, nx)`` order with
    ``spacing=(dz, dy, dx)`` and returns ``(z, y, x)`` vertices: they are reversed to ``(x, y, z)``
    and shifted by the origin.

Both cut every edge at the same linear-interpolation point, so their vertices coincide (up to
float32 rounding) wherever their case tables agree; they differ only in how ambiguous faces are
triangulated.

Conventions of the returned mesh
--------------------------------
- Points are world ``(x, y, z)``: ``origin + (i dx, j dy, k dz)`` at voxel ``(i, j, k)``, as in
  :class:`~warpvol.Volume` (``docs/conventions.md``), float64.
- Point array ``"Normals"`` (the active normals): the unit vector ``-grad f / |grad f|``, pointing
  toward *decreasing* scalar (out of the region above the level, e.g. out of bone in CT). The
  gradient is the same as the ray caster's ``gradient="central"``: central differences of the
  trilinear field, one voxel spacing per axis, offsets clamped to the box. Where it vanishes the
  area-weighted mean of the adjacent face normals is used instead.
- Triangles are wound counter-clockwise seen from the side the normals point to.
- ``field_data``: ``"level"``, ``"backend"``, ``"invalid"``.

Invalid voxels (NaN / Inf: "no material")
-----------------------------------------
``invalid="open"`` (default) drops every triangle of a cell with an invalid corner: the surface
has a hole there, exactly as a ray of ``model="isosurface"`` finds no crossing where its sample
chain passes through invalid voxels. ``invalid="below"`` / ``"above"`` instead treat invalid voxels
as the data minimum / maximum, which closes the surface with a cap along the invalid region (use
``"below"`` when the material of interest lies above the level, e.g. bone in a CT masked with NaN).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .. import _deprecate, _validate
from ..scene.volume import Volume

__all__ = ["isosurface", "surface_area", "surface_distance", "SurfaceDistance", "BACKENDS", "INVALID_MODES"]

#: Backends accepted by :func:`isosurface`.
BACKENDS = ("pyvista", "skimage")

#: Ways :func:`isosurface` treats invalid (NaN / Inf) voxels.
INVALID_MODES = ("open", "below", "above")


class SurfaceDistance(NamedTuple):
    """Symmetric distances between two surfaces (world units); see :func:`surface_distance`."""

    hausdorff: float
    mean: float
    a_to_b_max: float
    b_to_a_max: float
    a_to_b_mean: float
    b_to_a_mean: float


@_deprecate.keyword_only(positional=("backend",))
def isosurface(vol, level, *, backend="pyvista", invalid="open"):
    """Extract the isosurface ``f = level`` of ``vol`` as a triangle mesh in world coordinates.

    Parameters
    ----------
    vol : Volume
        The field; its spacing and origin place the mesh in the world.
    level : float
        The iso value, strictly inside the range of the finite voxels.
    backend : {"pyvista", "skimage"}
        VTK flying edges or scikit-image marching cubes (module docstring).
    invalid : {"open", "below", "above"}
        How NaN / Inf voxels ("no material") are treated: leave a hole (default, as the ray caster),
        or count them as the data minimum / maximum, which closes the surface.

    Returns
    -------
    pyvista.PolyData
        Triangles; point array ``"Normals"`` (unit, toward decreasing scalar); ``field_data``
        ``level``, ``backend``, ``invalid``, ``seconds`` (extraction time). Empty (0 points) when
        no cell without invalid corners straddles the level.

    Raises
    ------
    TypeError
        ``vol`` is not a Volume, ``level`` not a real number, ``backend`` / ``invalid`` not strings.
    ValueError
        Unknown ``backend`` / ``invalid`` (the message lists the valid ones), ``level`` outside the
        open data range, or a volume without finite voxels.

    Notes
    -----
    Marching cubes: W. E. Lorensen, H. E. Cline, "Marching cubes: a high resolution 3D surface
    construction algorithm", SIGGRAPH 1987. The mesh converges to the isosurface of the trilinear
    field at second order in the voxel size; for a signed distance field sampled at spacing ``h``
    its vertices lie within ``O(h^2 / R)`` of the surface of curvature radius ``R``.
    """
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    level = _validate.real_number("level", level)
    _validate.choice("backend", backend, BACKENDS)
    _validate.choice("invalid", invalid, INVALID_MODES)
    if not vol.finite_mask.any():
        raise ValueError("vol has no finite voxels; there is no surface to extract")
    lo, hi = vol.scalar_range
    if not lo < level < hi:
        raise ValueError(f"level must lie strictly inside the data range ({lo:g}, {hi:g}) of vol, got {level:g}")

    t0 = time.perf_counter()
    field = _filled_field(vol, invalid, lo, hi)
    if backend == "pyvista":
        points, faces = _extract_pyvista(vol, field, level)
    else:
        points, faces = _extract_skimage(vol, field, level)
    if invalid == "open" and vol.has_invalid and len(faces):
        faces = faces[~_touches_invalid(vol, points, faces)]
    points, faces = _compact(points, faces)
    normals = _gradient_normals(vol, field, points, faces)
    faces = _orient(points, faces, normals)
    mesh = _polydata(points, faces)
    if len(points):
        mesh.point_data["Normals"] = normals
        mesh.point_data.active_normals_name = "Normals"
    mesh.field_data["level"] = np.array([level])
    mesh.field_data["backend"] = np.array([backend])
    mesh.field_data["invalid"] = np.array([invalid])
    mesh.field_data["seconds"] = np.array([time.perf_counter() - t0])
    return mesh


def surface_area(mesh):
    """Total area of a surface mesh: ``sum_t |(p_1 - p_0) x (p_2 - p_0)| / 2`` over its triangles.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Any polygons (triangulated first); lines and vertices contribute nothing.

    Returns
    -------
    float
        World units squared.
    """
    p, tri = _triangles(mesh, "mesh")
    if len(tri) == 0:
        return 0.0
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def surface_distance(a, b):
    """Symmetric Hausdorff and mean distance between two surface meshes.

    Each vertex of one mesh is measured to the nearest point on the *triangles* of the other
    (exact point-triangle distance, ``vtkImplicitPolyDataDistance`` over a cell locator), so two
    meshes of the same surface with different vertices still come out close. With ``d(p, S)`` that
    distance and ``V_A``, ``V_B`` the vertex sets:

    .. math::

        H = \\max\\big(\\max_{p \\in V_A} d(p, B),\\ \\max_{q \\in V_B} d(q, A)\\big), \\qquad
        \\bar d = \\frac{\\sum_{p \\in V_A} d(p, B) + \\sum_{q \\in V_B} d(q, A)}{|V_A| + |V_B|}

    (the mean is the "average symmetric surface distance" over vertices).

    Parameters
    ----------
    a, b : pyvista.PolyData
        Non-empty meshes with polygons, in the same (world) units.

    Returns
    -------
    SurfaceDistance
        ``(hausdorff, mean, a_to_b_max, b_to_a_max, a_to_b_mean, b_to_a_mean)``, world units.
    """
    _triangles(a, "a", nonempty=True)
    _triangles(b, "b", nonempty=True)
    dab = _point_to_surface(np.asarray(a.points), b)
    dba = _point_to_surface(np.asarray(b.points), a)
    return SurfaceDistance(
        hausdorff=float(max(dab.max(), dba.max())),
        mean=float((dab.sum() + dba.sum()) / (dab.size + dba.size)),
        a_to_b_max=float(dab.max()), b_to_a_max=float(dba.max()),
        a_to_b_mean=float(dab.mean()), b_to_a_mean=float(dba.mean()))


# --- extraction -------------------------------------------------------------------------------
def _filled_field(vol, invalid, lo, hi):
    """float32 samples with invalid voxels set by ``invalid`` (``open``: any finite value; cells
    touching them are dropped later)."""
    field = vol.as_float32()
    if not vol.has_invalid:
        return field
    field = field.copy()
    field[~vol.finite_mask] = np.float32(hi if invalid == "above" else lo)
    return field


def _extract_pyvista(vol, field, level):
    import pyvista as pv

    grid = pv.ImageData(dimensions=vol.dimensions, spacing=tuple(vol.spacing), origin=tuple(vol.origin))
    grid.point_data["f"] = field.ravel(order="C")  # x fastest: the (nz, ny, nx) C order
    out = grid.contour([level], scalars="f", method="flying_edges", compute_normals=False,
                       compute_scalars=False)
    if out.n_points == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    points, tri = _triangles(out, "contour")
    return points, tri


def _extract_skimage(vol, field, level):
    from skimage.measure import marching_cubes

    # scikit-image needs a writeable buffer (the volume's arrays are read-only)
    verts, faces, _, _ = marching_cubes(np.array(field), level, spacing=tuple(float(s) for s in vol.spacing[::-1]),
                                        allow_degenerate=False)
    points = verts[:, ::-1].astype(np.float64) + vol.origin  # (z, y, x) -> world (x, y, z)
    return points, np.asarray(faces, dtype=np.int64)


def _touches_invalid(vol, points, faces):
    """True for triangles in a cell with an invalid corner (the cell holding the centroid)."""
    bad = ~vol.finite_mask
    nz, ny, nx = bad.shape
    # a cell (k, j, i) is bad when any of its 8 corners is
    cell = np.zeros((nz - 1, ny - 1, nx - 1), bool)
    for dk in (0, 1):
        for dj in (0, 1):
            for di in (0, 1):
                cell |= bad[dk:nz - 1 + dk, dj:ny - 1 + dj, di:nx - 1 + di]
    centroid = points[faces].mean(axis=1)
    ijk = np.floor(vol.world_to_index(centroid)).astype(np.int64)
    ijk = np.clip(ijk, 0, np.array([nx - 2, ny - 2, nz - 2]))
    return cell[ijk[:, 2], ijk[:, 1], ijk[:, 0]]


def _compact(points, faces):
    """Drop points no triangle uses and renumber."""
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    used, inverse = np.unique(faces.ravel(), return_inverse=True)
    return points[used], inverse.reshape(-1, 3).astype(np.int64)


def _gradient_normals(vol, field, points, faces):
    """``-grad f / |grad f|`` at the points: central differences of the trilinear field (one spacing
    per axis, clamped to the box), as the ray caster's ``gradient="central"``."""
    from scipy.ndimage import map_coordinates

    if len(points) == 0:
        return np.zeros((0, 3))
    idx = vol.world_to_index(points)  # (i, j, k)
    upper = np.array(vol.dimensions, dtype=np.float64) - 1.0
    g = np.empty_like(points)
    for a in range(3):
        e = np.zeros(3)
        e[a] = 1.0
        plus = np.clip(idx + e, 0.0, upper)[:, ::-1].T  # map_coordinates wants (k, j, i) rows
        minus = np.clip(idx - e, 0.0, upper)[:, ::-1].T
        fp = map_coordinates(field, plus, order=1, mode="nearest")
        fm = map_coordinates(field, minus, order=1, mode="nearest")
        g[:, a] = (fp.astype(np.float64) - fm) / (2.0 * vol.spacing[a])
    n = -g
    length = np.linalg.norm(n, axis=1)
    flat = length <= 1e-12 * max(float(np.max(length, initial=0.0)), 1e-300)
    if np.any(flat):
        n[flat] = _face_normals_at_points(points, faces)[flat]
        length = np.linalg.norm(n, axis=1)
    return n / np.where(length > 0, length, 1.0)[:, None]


def _face_normals_at_points(points, faces):
    """Area-weighted mean of the (unnormalised) face normals around each point."""
    p = points[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    acc = np.zeros_like(points)
    for c in range(3):
        np.add.at(acc, faces[:, c], fn)
    return acc


def _orient(points, faces, normals):
    """Flip the winding of all triangles when it disagrees with the point normals overall."""
    if len(faces) == 0:
        return faces
    p = points[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    agree = np.einsum("ij,ij->", fn, normals[faces].sum(axis=1))
    return faces if agree >= 0 else faces[:, ::-1].copy()


def _polydata(points, faces):
    import pyvista as pv

    if len(faces) == 0:
        return pv.PolyData()
    cells = np.hstack([np.full((len(faces), 1), 3, np.int64), faces]).ravel()
    return pv.PolyData(np.ascontiguousarray(points, dtype=np.float64), cells)


# --- mesh helpers -----------------------------------------------------------------------------
def _triangles(mesh, name, nonempty=False):
    """``(points, triangles)`` of ``mesh``: float64 (m, 3) and the (n, 3) indices (polygons triangulated)."""
    import pyvista as pv

    if not isinstance(mesh, pv.PolyData):
        raise TypeError(f"{name} must be a pyvista.PolyData, got {type(mesh).__name__}")
    n_polys = mesh.GetNumberOfPolys() + mesh.GetNumberOfStrips()
    if nonempty and (mesh.n_points == 0 or n_polys == 0):
        raise ValueError(f"{name} has no polygons; a surface mesh is needed")
    if n_polys == 0:
        return np.asarray(mesh.points, dtype=np.float64).reshape(-1, 3), np.zeros((0, 3), np.int64)
    if not mesh.is_all_triangles:
        mesh = mesh.triangulate()
    # regular_faces: (n, 3) for an all-triangle mesh (vertices and lines are not faces)
    return np.asarray(mesh.points, dtype=np.float64), np.asarray(mesh.regular_faces, dtype=np.int64)


def _point_to_surface(points, surface):
    """Unsigned distance from each point to the nearest point on ``surface``'s polygons."""
    import pyvista as pv

    surf = surface if surface.is_all_triangles else surface.triangulate()
    cloud = pv.PolyData(np.ascontiguousarray(points, dtype=np.float64))
    # vtkImplicitPolyDataDistance: signed (by the normals) distance to the closest triangle point
    d = cloud.compute_implicit_distance(surf).point_data["implicit_distance"]
    return np.abs(np.asarray(d, dtype=np.float64))
