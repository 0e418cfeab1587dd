"""Isosurfaces (pyvista flying edges, scikit-image marching cubes), their area and distance, and the
off-screen mesh render against the ray-cast isosurface (model="isosurface")."""

import numpy as np
import pytest
import pyvista as pv
from scipy import integrate, special

import warpvol as wv
from warpvol.analysis import scenes

BACKENDS = ("pyvista", "skimage")


# --- scenes -------------------------------------------------------------------------------------
def _grid_points(shape, spacing, origin):
    """World x, y, z of every voxel of a (nz, ny, nx) grid, each (nz, ny, nx)."""
    k, j, i = np.meshgrid(*(np.arange(n) for n in shape), indexing="ij")
    return origin[0] + i * spacing[0], origin[1] + j * spacing[1], origin[2] + k * spacing[2]


def _torus(shape=(28, 36, 40), origin=(-7.0, 2.5, 11.0), R=11.0, r=4.0, tilt=25.0):
    """Distance field ``r - dist(x, circle of radius R)`` of a torus tilted about x (unit voxels)."""
    vol0 = wv.Volume(np.zeros(shape), origin=origin)
    x, y, z = (a - c for a, c in zip(_grid_points(shape, (1.0, 1.0, 1.0), origin), vol0.center))
    t = np.radians(tilt)
    y, z = np.cos(t) * y - np.sin(t) * z, np.sin(t) * y + np.cos(t) * z
    f = r - np.sqrt((np.sqrt(x * x + y * y) - R) ** 2 + z * z)
    tf = wv.TransferFunction([(-30, 0.9, 0.6, 0.4, 0), (0, 0.9, 0.6, 0.4, 0), (0, 0.9, 0.6, 0.4, 0.5),
                              (5, 0.9, 0.6, 0.4, 0.5)])
    return wv.Volume(f, origin=origin, name="torus"), tf


@pytest.fixture(scope="module")
def torus():
    vol, tf = _torus()
    return vol, tf, wv.isosurface(vol, 0.0)


def _ellipsoid_area(a, b, c):
    """Legendre's closed form with incomplete elliptic integrals F, E (exact; a >= b >= c)."""
    a, b, c = sorted((a, b, c), reverse=True)
    phi = np.arccos(c / a)
    m = a * a * (b * b - c * c) / (b * b * (a * a - c * c))
    s = np.sin(phi)
    return 2 * np.pi * c * c + 2 * np.pi * a * b / s * (special.ellipeinc(phi, m) * s * s
                                                          + special.ellipkinc(phi, m) * np.cos(phi) ** 2)


def _ellipsoid_area_quadrature(a, b, c):
    """``int |r_u x r_v| du dv`` of ``r = (a sin u cos v, b sin u sin v, c cos u)`` by scipy dblquad."""
    def integrand(v, u):
        su, cu, sv, cv = np.sin(u), np.cos(u), np.sin(v), np.cos(v)
        return su * np.sqrt((b * c * su * cv) ** 2 + (a * c * su * sv) ** 2 + (a * b * cu) ** 2)
    return integrate.dblquad(integrand, 0, np.pi, 0, 2 * np.pi, epsabs=1e-10, epsrel=1e-12)[0]


# --- extraction ---------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_sphere_vertices_on_radius_with_origin(backend):
    sc = scenes.sphere(shape=(22, 24, 26), origin=(-4.5, 7.25, 12.0))
    c, R = sc.params["center"], sc.params["radius"]
    mesh = wv.isosurface(sc.volume, 0.0, backend=backend)
    assert isinstance(mesh, pv.PolyData) and mesh.is_all_triangles and mesh.n_cells > 500
    r = np.linalg.norm(mesh.points - c, axis=1)
    # sampled distance field, linear along edges: O(h^2 / R) off the sphere (measured 0.026 voxel)
    assert np.abs(r - R).max() < 0.25
    # unit normals toward decreasing f = R - |x - c|: outward (measured min cos 0.99993)
    n = mesh.point_data["Normals"]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.min(np.sum(n * (mesh.points - c), axis=1) / r) > 0.999
    # triangles wound counter-clockwise seen from the normal side: every face normal points out
    fn = mesh.compute_normals(cell_normals=True, point_normals=False, consistent_normals=False,
                              auto_orient_normals=False, split_vertices=False).cell_data["Normals"]
    assert np.all(np.sum(fn * (mesh.cell_centers().points - c), axis=1) > 0)
    assert mesh.n_open_edges == 0  # closed: the sphere lies inside the box
    assert mesh.field_data["backend"][0] == backend and mesh.field_data["level"][0] == 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_anisotropic_spacing_ellipsoid_area(backend):
    semi = np.array([10.0, 7.0, 5.0])
    spacing, origin = (0.5, 0.7, 0.4), (-12.0, 4.0, 30.0)
    shape = tuple(int(np.ceil(2 * s / d)) + 5 for s, d in zip(semi[::-1], spacing[::-1]))  # (nz, ny, nx)
    vol0 = wv.Volume(np.zeros(shape), spacing=spacing, origin=origin)
    x, y, z = (p - c for p, c in zip(_grid_points(shape, spacing, origin), vol0.center))
    f = 1.0 - np.sqrt((x / semi[0]) ** 2 + (y / semi[1]) ** 2 + (z / semi[2]) ** 2)
    mesh = wv.isosurface(wv.Volume(f, spacing=spacing, origin=origin), 0.0, backend=backend)

    exact = _ellipsoid_area(*semi)
    # the closed form agrees with direct quadrature of the area element (test of the reference)
    assert exact == pytest.approx(_ellipsoid_area_quadrature(*semi), rel=1e-9)
    # marching cubes' chords cut slightly inside: measured -0.19 %
    assert wv.surface_area(mesh) == pytest.approx(exact, rel=0.01)
    # extents 2a, 2b, 2c along x, y, z: the per-axis spacing went to the right axis (half a voxel)
    b = np.array(mesh.bounds).reshape(3, 2)
    np.testing.assert_allclose(b[:, 1] - b[:, 0], 2 * semi, atol=0.5 * max(spacing))
    np.testing.assert_allclose(b.mean(axis=1), vol0.center, atol=1e-5)


def test_backends_agree_on_a_torus(torus):
    vol, _, mesh_pv = torus
    mesh_sk = wv.isosurface(vol, 0.0, backend="skimage")
    d = wv.surface_distance(mesh_pv, mesh_sk)
    # same edge intersections; only float32 rounding separates them (measured 2e-6 voxel)
    assert d.hausdorff < 1e-3 and d.mean < 1e-4
    assert wv.surface_area(mesh_sk) == pytest.approx(wv.surface_area(mesh_pv), rel=1e-5)
    # the torus is closed (genus 1): no open edges
    assert mesh_pv.n_open_edges == 0 and mesh_sk.n_open_edges == 0


def test_backends_agree_on_marschner_lobb():
    # saddle-rich field: the case tables split ambiguous faces differently, vertices still coincide
    vol = scenes.marschner_lobb(n=25).volume
    a, b = wv.isosurface(vol, 0.5), wv.isosurface(vol, 0.5, backend="skimage")
    d = wv.surface_distance(a, b)
    h = vol.spacing[0]
    # both cross every cell that straddles the level, so they are at most a cell diagonal apart;
    # measured 0.52 h (Lewiner's extra vertex inside ambiguous cells) and a mean of 0.007 h
    assert d.hausdorff < h and d.mean < 0.02 * h


@pytest.mark.parametrize("backend", BACKENDS)
def test_nan_voxels(backend):
    sc = scenes.sphere(shape=(20, 24, 28), spacing=(1.0, 1.2, 0.8), origin=(3.0, -2.0, 5.0))
    c, R = sc.params["center"], sc.params["radius"]
    data = np.array(sc.volume.data)
    data[:, :, :14] = np.nan  # x < 17: no material, through the middle of the sphere
    vol = wv.Volume(data, spacing=sc.volume.spacing, origin=sc.volume.origin)

    open_ = wv.isosurface(vol, 0.0, backend=backend)
    assert np.all(np.isfinite(open_.points)) and np.all(np.isfinite(open_.point_data["Normals"]))
    # cells with a NaN corner are dropped: the first complete cell starts at voxel 14 (x = 17)
    assert open_.points[:, 0].min() == pytest.approx(17.0, abs=1e-5)
    assert np.abs(np.linalg.norm(open_.points - c, axis=1) - R).max() < 0.25
    assert open_.n_open_edges > 0  # a hole where the material stops

    closed = wv.isosurface(vol, 0.0, backend=backend, invalid="below")
    assert closed.n_open_edges == 0  # NaN counted as the data minimum: a cap closes the surface
    assert wv.surface_area(closed) > wv.surface_area(open_)
    assert closed.points[:, 0].min() > 16.0  # the cap lies between the last NaN and first valid voxel

    full = wv.isosurface(vol, 0.0, backend=backend, invalid="above")  # NaN as the maximum: all material
    assert full.bounds[2] == pytest.approx(vol.bounds[0, 1])  # reaches the box's y = origin face


def test_surface_area_and_distance_of_known_meshes():
    assert wv.surface_area(pv.Cube(x_length=2.0, y_length=3.0, z_length=4.0)) == pytest.approx(52.0, rel=1e-12)
    # concentric spheres: every point of one is 0.5 from the other (faceting: ~0.03 % at this resolution)
    a = pv.Sphere(radius=5.0, theta_resolution=120, phi_resolution=120)
    b = pv.Sphere(radius=5.5, theta_resolution=90, phi_resolution=90)
    d = wv.surface_distance(a, b)
    assert d.hausdorff == pytest.approx(0.5, rel=0.01) and d.mean == pytest.approx(0.5, rel=0.01)
    assert d.a_to_b_max == pytest.approx(0.5, rel=0.01) and d.b_to_a_max == pytest.approx(0.5, rel=0.01)
    assert wv.surface_distance(b, a).hausdorff == pytest.approx(d.hausdorff, rel=1e-9)  # symmetric
    # a translated copy: Hausdorff = the shift (at the poles along it), measured to the triangles
    shifted = a.translate((0.3, 0.0, 0.0), inplace=False)
    assert wv.surface_distance(a, shifted).hausdorff == pytest.approx(0.3, rel=0.02)


def test_bad_input_is_named():
    vol = scenes.sphere(shape=(8, 8, 8)).volume
    lo, hi = vol.scalar_range
    with pytest.raises(ValueError, match="backend.*valid: pyvista, skimage"):
        wv.isosurface(vol, 0.0, backend="vtk")
    with pytest.raises(TypeError, match="backend"):
        wv.isosurface(vol, 0.0, backend=1)
    with pytest.raises(ValueError, match="level must lie strictly inside the data range"):
        wv.isosurface(vol, hi + 1.0)
    with pytest.raises(ValueError, match="level"):
        wv.isosurface(vol, lo)
    with pytest.raises(ValueError, match="level must be finite"):
        wv.isosurface(vol, float("nan"))
    with pytest.raises(TypeError, match="level must be a real number"):
        wv.isosurface(vol, "0.5")
    with pytest.raises(TypeError, match="vol must be a warpvol.Volume"):
        wv.isosurface(np.zeros((4, 4, 4)), 0.0)
    with pytest.raises(ValueError, match="invalid.*valid: above, below, open"):
        wv.isosurface(vol, 0.0, invalid="drop")
    with pytest.raises(ValueError, match="no finite voxels"):
        wv.isosurface(wv.Volume(np.full((4, 4, 4), np.nan)), 0.0)
    with pytest.raises(TypeError, match="mesh must be a pyvista.PolyData"):
        wv.surface_area(vol)
    with pytest.raises(ValueError, match="a has no polygons"):
        wv.surface_distance(pv.PolyData(), pv.Sphere())
    with pytest.raises(TypeError, match="b must be a pyvista.PolyData"):
        wv.surface_distance(pv.Sphere(), np.zeros((3, 3)))


# --- rendering against the ray-cast isosurface --------------------------------------------------
@pytest.mark.parametrize("parallel", [False, True])
def test_mesh_render_matches_raycast_isosurface(torus, parallel):
    vol, tf, mesh = torus
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=40, width=96, height=80, zoom=1.6,  # non-square
                          parallel_projection=parallel)
    img = wv.render_mesh(mesh, cam, color=tuple(tf.color(0.0)))
    ray = wv.render(vol, tf, cam, model="isosurface", level=0.0)
    assert img.rgba.shape == (80, 96, 4) and img.depth.shape == (80, 96)

    a, b = img.alpha > 0.5, ray.alpha > 0.5
    assert np.all(np.isin(img.alpha, (0.0, 1.0)))  # coverage: one sample per pixel
    iou = np.count_nonzero(a & b) / np.count_nonzero(a | b)
    assert iou > 0.97  # pixel-aligned silhouettes (measured 0.997 perspective, 1.0 orthographic)
    assert np.all(np.isinf(img.depth[~a])) and np.all(np.isfinite(img.depth[a]))

    # the ray-cast first hit lies within one voxel of the mesh (measured <= 0.04 voxel) ...
    o, d = cam.rays()
    hits = (o + ray.depth[..., None].astype(np.float64) * d)[b]
    dist = np.abs(pv.PolyData(hits).compute_implicit_distance(mesh)["implicit_distance"])
    assert dist.max() < 1.0
    # ... and the mesh's z-buffer depth along the same rays agrees (median measured 0.008 voxel),
    # except at occluding contours, where one ray grazes a front part the other misses (<= 0.16 %)
    both = a & b
    dd = np.abs(img.depth[both] - ray.depth[both])
    assert np.median(dd) < 0.05 and np.mean(dd > 1.0) < 0.005

    # Same headlight Blinn-Phong and the same -grad f normals: colours agree (measured RMSE 0.008
    # perspective, 0.010 orthographic; 8-bit read-back and per-fragment normal interpolation)
    diff = img.rgba[both] - ray.rgba[both]
    assert np.sqrt(np.mean(diff ** 2)) < 0.015
    assert np.all(img.rgba[~a] == 0.0)  # premultiplied: nothing outside the coverage


def test_mesh_depth_is_the_exact_ray_mesh_distance(torus):
    import vtk

    vol, _, mesh = torus
    cam = wv.Camera.orbit(vol, azimuth=-50, elevation=30, width=48, height=40, zoom=1.6)
    img = wv.render_mesh(mesh, cam, shading=None)
    obb = vtk.vtkOBBTree()
    obb.SetDataSet(mesh)
    obb.BuildLocator()
    pts, ids = vtk.vtkPoints(), vtk.vtkIdList()
    o, d = cam.rays()
    errors = []
    for r, c in zip(*np.nonzero(img.alpha > 0)):
        obb.IntersectWithLine(o[r, c], o[r, c] + 10 * vol.diagonal * d[r, c], pts, ids)
        assert pts.GetNumberOfPoints() > 0  # every covered pixel's centre ray hits the mesh
        errors.append(np.linalg.norm(np.array(pts.GetPoint(0)) - o[r, c]) - img.depth[r, c])
    errors = np.abs(errors)
    # 24-bit z-buffer: median 3e-6 voxel; a pixel on a triangle edge may take its neighbour's depth
    assert np.median(errors) < 1e-3 and np.percentile(errors, 99) < 0.2
    # shading=None draws the flat colour
    np.testing.assert_allclose(img.color[img.alpha > 0], 0.9, atol=1 / 255 + 1e-6)


def test_mesh_render_bad_input(torus):
    _, _, mesh = torus
    cam = wv.Camera((0, -50, 0), (0, 0, 0), width=8, height=8)
    with pytest.raises(TypeError, match="mesh must be a pyvista.PolyData"):
        wv.render_mesh(np.zeros((3, 3)), cam)
    with pytest.raises(TypeError, match="cam must be a warpvol.Camera"):
        wv.render_mesh(mesh, "camera")
    with pytest.raises(ValueError, match=r"color must be RGB in \[0, 1\]"):
        wv.render_mesh(mesh, cam, color=(2.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="background"):
        wv.render_mesh(mesh, cam, background=(0.0, -1.0, 0.0))
    with pytest.raises(TypeError, match="shading must be a warpvol.Phong or None"):
        wv.render_mesh(mesh, cam, shading="phong")
    with pytest.raises(ValueError, match="mesh is empty"):
        wv.render_mesh(pv.PolyData(), cam)


def test_lazy_exports_do_not_load_pyvista_or_warp():
    import subprocess
    import sys

    code = ("import sys, warpvol as wv; "
            "assert not {'pyvista', 'vtkmodules', 'warp'} & set(sys.modules), sorted(sys.modules); "
            "from warpvol.indirect import surface_area; "  # the module is not named like the function
            "assert callable(wv.isosurface) and callable(wv.compare) and callable(wv.render_mesh); "
            "assert {'isosurface', 'surface_area', 'surface_distance', 'render_mesh', 'compare'} <= set(wv.__all__)")
    from pathlib import Path

    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parent.parent)
    assert res.returncode == 0, res.stderr
