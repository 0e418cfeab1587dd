"""Camera: ray generation (VTK meanings of view_angle / parallel_scale), projection, orbit framing,
pyvista conversion and argument checks."""

import itertools

import numpy as np
import pytest

import warpvol as wv


def _angle(a, b):
    """Angle in degrees between two vectors (atan2 form: accurate for small angles too)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def _cam(**kw):
    base = dict(position=(1.0, -2.0, 3.0), focal_point=(4.0, 1.5, -0.5), view_up=(0.1, 0.2, 1.0),
                view_angle=40.0, width=9, height=7)
    base.update(kw)
    return wv.Camera(**base)


# --- perspective rays --------------------------------------------------------------------------

def test_centre_ray_is_view_direction():
    cam = _cam()
    origins, dirs = cam.rays()
    assert origins.shape == dirs.shape == (7, 9, 3)
    np.testing.assert_allclose(dirs[3, 4], cam.direction, rtol=0, atol=1e-15)  # u = v = 0 exactly
    assert np.allclose(origins, cam.position, atol=0)  # every ray starts at the eye: exact
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-15)  # unit length
    np.testing.assert_allclose(cam.direction,
                               (cam.focal_point - cam.position) / np.linalg.norm(cam.focal_point - cam.position),
                               atol=1e-15)


@pytest.mark.parametrize("va, H, W", [(30.0, 7, 9), (60.0, 5, 11), (10.0, 9, 3), (120.0, 15, 15)])
def test_vertical_field_of_view_is_view_angle(va, H, W):
    cam = _cam(view_angle=va, width=W, height=H)
    _, dirs = cam.rays()
    c = W // 2  # centre column (W odd)
    # pixel-centre rays of the first and last row: 2 atan(tan(va/2) (H-1)/H) apart
    expected = 2.0 * np.degrees(np.arctan(np.tan(np.radians(va) / 2.0) * (H - 1) / H))
    assert _angle(dirs[0, c], dirs[-1, c]) == pytest.approx(expected, abs=1e-9)  # float64 trig
    # on the image plane at distance 1 (d / (d . f)) the rows are equally spaced; extrapolating half a
    # pixel beyond the first and last row centres gives the top and bottom edge (v = +-1): va apart
    f = cam.direction
    plane = dirs[:, c] / (dirs[:, c] @ f)[:, None]
    top = plane[0] + 0.5 * (plane[0] - plane[1])
    bottom = plane[-1] + 0.5 * (plane[-1] - plane[-2])
    assert _angle(top, bottom) == pytest.approx(va, abs=1e-9)
    # horizontally the half-angle is atan(tan(va/2) * W/H) at the left/right edges
    r = H // 2 if H % 2 else None
    if r is not None:
        row = dirs[r] / (dirs[r] @ f)[:, None]
        left = row[0] + 0.5 * (row[0] - row[1])
        right = row[-1] + 0.5 * (row[-1] - row[-2])
        expected_h = 2.0 * np.degrees(np.arctan(np.tan(np.radians(va) / 2.0) * W / H))
        assert _angle(left, right) == pytest.approx(expected_h, abs=1e-9)


def test_row_zero_is_top_and_col_zero_is_left():
    cam = _cam()
    right, up, _ = cam.basis
    _, dirs = cam.rays()
    assert np.all(dirs[0] @ up > 0) and np.all(dirs[-1] @ up < 0)  # top row looks up
    assert np.all(dirs[:, 0] @ right < 0) and np.all(dirs[:, -1] @ right > 0)  # left column looks left
    assert np.dot(up, cam.view_up) > 0  # "up" is the orthogonalised view_up, not its opposite
    np.testing.assert_allclose(np.cross(cam.direction, up), right, atol=1e-15)  # right = f x up


def test_basis_is_orthonormal():
    right, up, f = _cam().basis
    m = np.stack([right, up, f])
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-15)


# --- orthographic rays -------------------------------------------------------------------------

@pytest.mark.parametrize("H, W, s", [(7, 9, 2.5), (4, 6, 1.0), (1, 1, 3.0)])
def test_orthographic_rays_are_parallel_and_span_parallel_scale(H, W, s):
    cam = _cam(parallel_projection=True, parallel_scale=s, width=W, height=H)
    right, up, f = cam.basis
    origins, dirs = cam.rays()
    assert np.array_equal(dirs, np.broadcast_to(f, dirs.shape))  # parallel: identical directions
    rel = origins - cam.position
    np.testing.assert_allclose(rel @ f, 0.0, atol=1e-13)  # origins in the plane through the eye
    # first and last row centres: 2 s (H-1)/H apart along up; columns 2 s (W/H) (W-1)/W along right
    np.testing.assert_allclose((rel[0, 0] - rel[-1, 0]) @ up, 2 * s * (H - 1) / H, atol=1e-12)
    np.testing.assert_allclose((rel[0, -1] - rel[0, 0]) @ right, 2 * s * (W / H) * (W - 1) / W, atol=1e-12)
    if H > 1:
        assert np.all(rel[0] @ up > 0)  # row 0 is the top
    if H % 2 and W % 2:
        np.testing.assert_allclose(origins[H // 2, W // 2], cam.position, atol=1e-13)  # centre ray at the eye


# --- projection --------------------------------------------------------------------------------

@pytest.mark.parametrize("parallel", [False, True])
def test_project_inverts_rays(parallel):
    cam = _cam(parallel_projection=parallel, parallel_scale=3.0, width=12, height=8)
    origins, dirs = cam.rays()
    rng = np.random.default_rng(3)
    for _ in range(20):
        r, c = rng.integers(0, 8), rng.integers(0, 12)
        t = rng.uniform(0.5, 20.0)
        p = origins[r, c] + t * dirs[r, c]
        pix, depth = cam.project(p)
        np.testing.assert_allclose(pix, (c + 0.5, r + 0.5), rtol=0, atol=1e-9)  # pixel centre
        np.testing.assert_allclose(depth, t * (dirs[r, c] @ cam.direction), rtol=1e-12)
    pix, _ = cam.project(cam.focal_point)
    np.testing.assert_allclose(pix, (6.0, 4.0), atol=1e-9)  # the focal point is the image centre


# --- orbit -------------------------------------------------------------------------------------

def _corners(vol):
    lo, hi = vol.bounds
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("size", [(64, 64), (96, 48), (40, 80)])
def test_orbit_frames_the_volume(parallel, size):
    vol = wv.Volume(np.zeros((5, 6, 7)), spacing=(1.0, 2.0, 0.5), origin=(3.0, -2.0, 1.0))
    W, H = size
    for az, el in itertools.product([0.0, 30.0, 90.0, 145.0, -60.0], [-90.0, -45.0, 0.0, 20.0, 90.0]):
        cam = wv.Camera.orbit(vol, azimuth=az, elevation=el, width=W, height=H, parallel_projection=parallel)
        np.testing.assert_allclose(cam.focal_point, vol.center, atol=1e-12)
        pix, depth = cam.project(_corners(vol))
        assert np.all(depth > 0), (az, el)  # the box is in front of the eye
        # all 8 corners inside the image (1e-9 px slack for rounding at the tangent)
        assert np.all(pix[:, 0] >= -1e-9) and np.all(pix[:, 0] <= W + 1e-9), (az, el, pix)
        assert np.all(pix[:, 1] >= -1e-9) and np.all(pix[:, 1] <= H + 1e-9), (az, el, pix)


def test_orbit_azimuth_zero_looks_along_plus_y():
    vol = wv.Volume(np.zeros((3, 3, 3)))
    cam = wv.Camera.orbit(vol, azimuth=0.0, elevation=0.0)
    np.testing.assert_allclose(cam.direction, (0, 1, 0), atol=1e-15)  # documented: eye on -y side
    _, up, _ = cam.basis
    np.testing.assert_allclose(up, (0, 0, 1), atol=1e-15)
    top = wv.Camera.orbit(vol, azimuth=0.0, elevation=90.0)
    np.testing.assert_allclose(top.direction, (0, 0, -1), atol=1e-15)  # looking down


def test_orbit_zoom_and_bad_arguments():
    vol = wv.Volume(np.zeros((3, 3, 3)))
    near = wv.Camera.orbit(vol, zoom=2.0)
    far = wv.Camera.orbit(vol)
    assert near.distance < far.distance
    with pytest.raises(ValueError, match="elevation"):
        wv.Camera.orbit(vol, elevation=91.0)
    with pytest.raises(TypeError, match=r"unknown Camera\.orbit argument\(s\) \['fov'\]"):
        wv.Camera.orbit(vol, fov=20.0)
    with pytest.raises(TypeError, match="vol must be a Volume"):
        wv.Camera.orbit(np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="zoom"):
        wv.Camera.orbit(vol, zoom=0.0)


# --- pyvista conversion ------------------------------------------------------------------------

@pytest.mark.parametrize("parallel", [False, True])
def test_pyvista_round_trip_is_exact(parallel):
    pytest.importorskip("pyvista")
    cam = _cam(view_angle=37.5, parallel_projection=parallel, parallel_scale=2.7, width=33, height=21)
    back = wv.Camera.from_pyvista(cam.to_pyvista(), width=33, height=21)
    assert np.array_equal(back.position, cam.position)  # doubles copied: exact
    assert np.array_equal(back.focal_point, cam.focal_point)
    assert back.view_angle == cam.view_angle and back.parallel_scale == cam.parallel_scale
    assert back.parallel_projection is cam.parallel_projection
    for a, b in zip(back.basis, cam.basis):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)  # re-orthogonalising a unit up: ~1 ulp
    (o1, d1), (o2, d2) = cam.rays(), back.rays()
    np.testing.assert_allclose(o1, o2, atol=1e-14)
    np.testing.assert_allclose(d1, d2, atol=1e-14)


def test_replace():
    cam = _cam()
    small = cam.replace(width=3, height=5)
    assert (small.width, small.height) == (3, 5)
    assert np.array_equal(small.position, cam.position)
    with pytest.raises(TypeError, match="unknown Camera argument"):
        cam.replace(zoom=2)


# --- argument checks ---------------------------------------------------------------------------

@pytest.mark.parametrize("kw, exc, pattern", [
    (dict(position=(1, 1, 1), focal_point=(1, 1, 1)), ValueError, "position and focal_point coincide"),
    (dict(position=(0, 0, 0), focal_point=(0, 0, 5), view_up=(0, 0, 1)), ValueError, "view_up .* parallel"),
    (dict(view_up=(0, 0, 0)), ValueError, "view_up must not be the zero vector"),
    (dict(width=0), ValueError, "width must be >= 1"),
    (dict(width=10000), ValueError, "width must be <= 8192"),
    (dict(height=0), ValueError, "height must be >= 1"),
    (dict(width=2.5), TypeError, "width must be an integer"),
    (dict(view_angle=0.0), ValueError, "view_angle must be > 0"),
    (dict(view_angle=180.0), ValueError, "view_angle must be < 180"),
    (dict(view_angle=200.0), ValueError, "view_angle must be < 180"),
    (dict(view_angle=np.nan), ValueError, "view_angle must be finite"),
    (dict(position=(np.inf, 0, 0)), ValueError, "position must be finite"),
    (dict(position=(np.nan, 0, 0)), ValueError, "position must be finite"),
    (dict(focal_point=(0, 0)), ValueError, "focal_point must have 3 components"),
    (dict(parallel_scale=0.0), ValueError, "parallel_scale must be > 0"),
    (dict(parallel_projection=1), TypeError, "parallel_projection must be True or False"),
])
def test_bad_arguments(kw, exc, pattern):
    with pytest.raises(exc, match=pattern):
        _cam(**kw)
