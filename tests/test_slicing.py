"""2-D and 3-D texture slicing (``slicing2d``, ``slicing3d``) against closed forms and the ray caster.

Every test names its reference and tolerance. References: the homogeneous slab's ``1 - exp(-kappa L)``
(exact chords from ``scenes.clip_rays``), ``data.max(axis)`` for MIP, and ``method="raycast"`` with a
fine step on a smooth Gaussian blob. Sizes are tiny (volumes <= 24^3, images <= 24^2).
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol.analysis import metrics, scenes

METHODS = ("slicing2d", "slicing3d")
COLOR = np.array([1.0, 0.5, 0.25])


def homogeneous(shape=(12, 14, 16), spacing=(1.0, 1.0, 1.0), value=1.0):
    return wv.Volume(np.full(shape, value, np.float32), spacing=spacing)


def flat_tf(a=0.3, unit_distance=1.0):
    return wv.TransferFunction([(0.0, *COLOR, a), (2.0, *COLOR, a)], unit_distance=unit_distance)


def chords(vol, cam):
    _, _, t_in, t_out, hit = scenes.clip_rays(vol, cam)
    return np.where(hit, t_out - t_in, 0.0)


def tilted_camera(vol, theta_deg, size=24, scale=None):
    """Orthographic camera looking down -z tilted by ``theta`` toward +x (stack axis z for theta < 45)."""
    th = np.radians(theta_deg)
    f = np.array([np.sin(th), 0.0, -np.cos(th)])
    c = vol.center
    return wv.Camera(c - 3.0 * vol.diagonal * f, c, view_up=(0.0, 1.0, 0.0), parallel_projection=True,
                     parallel_scale=scale or 0.6 * vol.diagonal, width=size, height=size)


# --- homogeneous slab ----------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_slab_axis_view_matches_closed_form(method, axis):
    """Reference 1 - exp(-kappa L); tolerance 2 % relative (observed: float32 rounding, ~1e-6)."""
    vol = homogeneous(spacing=(0.8, 0.8, 0.8))
    tf = flat_tf()
    cam = scenes.orthographic_axis_camera(vol, axis, width=20, height=20)
    img = wv.render(vol, tf, cam, method=method)
    L = chords(vol, cam)
    kappa = -np.log(1 - 0.3)
    alpha = 1 - np.exp(-kappa * L)
    hit = L > 0
    assert hit.sum() > 50
    np.testing.assert_allclose(img.alpha[hit], alpha[hit], rtol=0.02)
    np.testing.assert_allclose(img.color[hit], COLOR * alpha[hit][:, None], rtol=0.02)
    assert np.all(img.alpha[~hit] == 0)
    # Much tighter in fact: the slabs of the slices tile the box exactly
    np.testing.assert_allclose(img.alpha, alpha, atol=1e-5)


@pytest.mark.parametrize("method", METHODS)
def test_absorption_model_has_no_colour(method):
    """Reference 1 - exp(-kappa L), colour exactly 0; tolerance 2 %."""
    vol = homogeneous()
    cam = scenes.orthographic_axis_camera(vol, "z", width=16, height=16)
    img = wv.render(vol, flat_tf(), cam, method=method, model="absorption")
    L = chords(vol, cam)
    np.testing.assert_allclose(img.alpha, 1 - np.exp(np.log(0.7) * L), rtol=0.02, atol=1e-6)
    assert np.all(img.color == 0)


# --- the 2-D slicing angle artefact, measured ---------------------------------------------------------
@pytest.mark.parametrize("theta", [20.0, 35.0])
def test_slicing2d_uncorrected_optical_depth_scales_with_cos_theta(theta):
    """Reference: true optical depth kappa * chord; without correction the per-slice path is d instead
    of d / cos(theta), so -ln(1 - A) / (kappa chord) = cos(theta). Tolerance 2 % (both ratios)."""
    vol = homogeneous(shape=(9, 24, 24))  # thin slab in z: stack z for theta < 45
    a = 0.1
    tf = flat_tf(a=a)
    kappa = -np.log(1 - a)
    cam = tilted_camera(vol, theta)
    L = chords(vol, cam)
    full = np.isclose(L, 8.0 / np.cos(np.radians(theta)), rtol=1e-9)  # rays through top and bottom
    assert full.sum() > 20
    true_tau = kappa * L[full]
    off = wv.render(vol, tf, cam, method="slicing2d", opacity_correction=False)
    on = wv.render(vol, tf, cam, method="slicing2d")
    assert off.info["stack"] == on.info["stack"] == "z"
    ratio_off = -np.log1p(-off.alpha[full].astype(np.float64)) / true_tau
    ratio_on = -np.log1p(-on.alpha[full].astype(np.float64)) / true_tau
    np.testing.assert_allclose(ratio_off, np.cos(np.radians(theta)), rtol=0.02)
    np.testing.assert_allclose(ratio_on, 1.0, rtol=0.02)
    # 3-D slicing has no angle artefact (its planes are perpendicular to the view); a tilted slab
    # only quantises the chord to whole slabs of the planes: |error| <= step / chord per pixel
    step = 0.2
    img3 = wv.render(vol, tf, cam, method="slicing3d", step=step)
    ratio3 = -np.log1p(-img3.alpha[full].astype(np.float64)) / true_tau
    assert np.all(np.abs(ratio3 - 1.0) <= step / L[full] + 1e-4)
    assert abs(ratio3.mean() - 1.0) < 0.02


@pytest.mark.parametrize("parallel", [True, False])
def test_slicing2d_stack_switches_at_45_degrees(parallel):
    """Reference: the dominant component of the view direction (y below 45 deg azimuth, x above)."""
    vol = homogeneous(shape=(12, 12, 12))
    tf = flat_tf()
    stacks = []
    for az in (44.0, 46.0):
        cam = wv.Camera.orbit(vol, azimuth=az, elevation=0.0, width=8, height=8, parallel_projection=parallel)
        stacks.append(wv.render(vol, tf, cam, method="slicing2d").info["stack"])
    assert stacks == ["y", "x"]
    cam = wv.Camera.orbit(vol, azimuth=10.0, elevation=70.0, width=8, height=8, parallel_projection=parallel)
    assert wv.render(vol, tf, cam, method="slicing2d").info["stack"] == "z"


# --- smooth blob against the ray caster ---------------------------------------------------------------
@pytest.fixture(scope="module")
def blob():
    return scenes.gaussian_blob(shape=(20, 20, 20))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("view,parallel,tol", [((0.0, 0.0), True, 0.03), ((0.0, 90.0), True, 0.03),
                                               ((0.0, 0.0), False, 0.03), ((30.0, 0.0), True, 0.05),
                                               ((30.0, 0.0), False, 0.05), ((30.0, 25.0), False, 0.05)])
def test_blob_matches_raycast(blob, method, view, parallel, tol):
    """Reference raycast(step=0.1); tolerance RMSE < 0.03 along an axis, < 0.05 at 30 deg
    (observed below 1e-3)."""
    vol, tf = blob.volume, blob.tf
    cam = wv.Camera.orbit(vol, azimuth=view[0], elevation=view[1], width=20, height=20, parallel_projection=parallel)
    ref = wv.render(vol, tf, cam, step=0.1, early_termination=None)
    img = wv.render(vol, tf, cam, method=method)
    assert metrics.rmse(img.rgba, ref.rgba) < tol
    assert ref.alpha.max() > 0.5  # the blob is really there


@pytest.mark.parametrize("method", METHODS)
def test_front_to_back_equals_back_to_front(blob, method):
    """Reference: the same slices blended the other way; tolerance 1e-5 (float32 reassociation)."""
    vol, tf = blob.volume, blob.tf
    cam = wv.Camera.orbit(vol, azimuth=25.0, elevation=15.0, width=16, height=16)
    b2f = wv.render(vol, tf, cam, method=method)
    f2b = wv.render(vol, tf, cam, method=method, compositing="front_to_back")
    np.testing.assert_allclose(f2b.rgba, b2f.rgba, atol=1e-5)
    et = wv.render(vol, tf, cam, method=method, compositing="front_to_back", early_termination=0.5)
    assert np.all(np.abs(et.alpha - b2f.alpha) <= 0.5 + 1e-6)
    assert et.info["samples"] <= f2b.info["samples"]


# --- projections --------------------------------------------------------------------------------------
@pytest.mark.parametrize("axis,reduce_axis", [("x", 2), ("y", 1), ("z", 0)])
def test_slicing2d_mip_nearest_equals_data_max(axis, reduce_axis):
    """Reference data.max(axis) / data.min(axis), exact (nearest sampling on voxel columns)."""
    rng = np.random.default_rng(3)
    data = rng.random((10, 12, 14)).astype(np.float32)
    vol = wv.Volume(data)
    tf = wv.TransferFunction([(0.0, 0.0, 0.0, 1.0, 0.1), (1.0, 1.0, 0.0, 0.0, 0.9)])
    cam = scenes.orthographic_axis_camera(vol, axis)
    mip = wv.render(vol, tf, cam, method="slicing2d", model="mip", interpolation="nearest")
    minip = wv.render(vol, tf, cam, method="slicing2d", model="minip", interpolation="nearest")
    assert mip.info["stack"] == axis
    np.testing.assert_array_equal(mip.scalar, np.flipud(data.max(axis=reduce_axis)))
    np.testing.assert_array_equal(minip.scalar, np.flipud(data.min(axis=reduce_axis)))
    a = tf.opacity(mip.scalar)
    np.testing.assert_allclose(mip.alpha, a, atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_mip_matches_raycast_on_blob(blob, method):
    """Reference raycast MIP (step 0.1); tolerance 3 % of the peak: the slices sample each ray about
    once per voxel (slicing3d default step ~1.3 here), so the nearest sample can sit h/2 from the
    ray's maximum, 1 - exp(-(h/2)^2 / (2 sigma^2)) ~ 2.6 % below it."""
    vol, tf = blob.volume, blob.tf
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=16, height=16)
    ref = wv.render(vol, tf, cam, model="mip", step=0.1)
    img = wv.render(vol, tf, cam, method=method, model="mip")
    hit = np.isfinite(ref.scalar) & np.isfinite(img.scalar)
    # Coverage differs only on the box silhouette (a ray grazing an edge may cross no slice there)
    assert (np.isfinite(ref.scalar) != np.isfinite(img.scalar)).sum() <= 0.08 * hit.sum()
    assert np.abs(img.scalar[hit] - ref.scalar[hit]).max() < 0.03 * np.nanmax(ref.scalar)


# --- report, trace, memory ----------------------------------------------------------------------------
def test_slicing2d_memory_and_trace():
    vol = homogeneous(shape=(6, 7, 8))
    cam = scenes.orthographic_axis_camera(vol, "z")
    img = wv.render(vol, flat_tf(), cam, method="slicing2d", trace=True)
    assert img.info["memory_bytes"] == 3 * 6 * 7 * 8 * 4  # three float32 copies
    assert img.info["slices"] == 6 and img.info["stack"] == "z"
    polys = img.info["polygons"]
    assert len(polys) == 6
    zs = [p[0, 2] for p in polys]
    assert zs == sorted(zs)  # eye on +z: back (z = 0) first
    for p in polys:
        assert p.shape == (4, 3) and np.ptp(p[:, 2]) == 0
    vol_nan = wv.Volume(np.where(np.arange(6 * 7 * 8).reshape(6, 7, 8) % 5 == 0, np.nan, 1.0))
    img = wv.render(vol_nan, flat_tf(), cam, method="slicing2d")
    assert img.info["memory_bytes"] == 2 * 3 * 6 * 7 * 8 * 4  # plus three validity stacks


@pytest.mark.parametrize("parallel", [True, False])
def test_slicing3d_polygons(parallel):
    """Every proxy polygon has 3-6 vertices on its plane, inside the box, in convex angular order."""
    vol = wv.Volume(np.ones((8, 10, 12)), spacing=(1.0, 0.7, 1.3), origin=(5.0, -2.0, 1.0))
    cam = wv.Camera.orbit(vol, azimuth=37.0, elevation=23.0, width=8, height=8, parallel_projection=parallel)
    img = wv.render(vol, flat_tf(), cam, method="slicing3d", trace=True)
    polys, depths = img.info["polygons"], img.info["slice_depths"]
    assert len(polys) == img.info["slices"] > 5
    assert depths == sorted(depths, reverse=True)  # back to front
    right, up, f = cam.basis
    lo, hi = vol.bounds
    counts = set()
    for p, z in zip(polys, depths):
        counts.add(len(p))
        assert 3 <= len(p) <= 6
        np.testing.assert_allclose((p - cam.position) @ f, z, atol=1e-9)
        assert np.all(p >= lo - 1e-9) and np.all(p <= hi + 1e-9)
        uv = np.stack([(p - cam.position) @ right, (p - cam.position) @ up], axis=-1)
        e = np.roll(uv, -1, axis=0) - uv
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        assert np.all(cross > 0)  # convex, counter-clockwise
    assert max(counts) >= 5  # an oblique view cuts pentagons / hexagons
    # Default step: one voxel-index unit along the view
    assert np.isclose(img.info["step"], 1.0 / np.linalg.norm(cam.direction / vol.spacing))


# --- options ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("options,error", [
    ({"model": "emission"}, ValueError), ({"model": "isosurface"}, ValueError), ({"model": "xray"}, ValueError),
    ({"interpolation": "cubic"}, ValueError), ({"compositing": "sideways"}, ValueError),
    ({"early_termination": 0.9}, ValueError), ({"classification": "pre"}, ValueError),
    ({"shading": None}, ValueError), ({"trace": "yes"}, TypeError), ({"threads": 0}, ValueError),
    ({"model": "mip", "compositing": "front_to_back"}, ValueError),
])
def test_bad_options_raise(method, options, error):
    vol = homogeneous(shape=(4, 4, 4))
    cam = wv.Camera.orbit(vol, azimuth=10, elevation=10, width=4, height=4)
    with pytest.raises(error) as info:
        wv.render(vol, flat_tf(), cam, method=method, **options)
    if "model" in options and options["model"] != "mip":
        assert "emission_absorption" in str(info.value)  # lists the valid models
    if set(options) & {"classification", "shading"}:
        assert "methods that do: raycast" in str(info.value)  # contract options name who has them


def test_method_specific_options_raise():
    vol = homogeneous(shape=(4, 4, 4))
    cam = wv.Camera.orbit(vol, azimuth=10, elevation=10, width=4, height=4)
    with pytest.raises(ValueError, match="methods that do: raycast, slicing3d"):
        wv.render(vol, flat_tf(), cam, method="slicing2d", step=0.5)  # slices are the voxel planes
    with pytest.raises(TypeError, match="opacity_correction"):
        wv.render(vol, flat_tf(), cam, method="slicing2d", radius=0.5)
    with pytest.raises(TypeError, match="step"):
        wv.render(vol, flat_tf(), cam, method="slicing3d", opacity_correction=False)  # always exact
    with pytest.raises(ValueError):
        wv.render(vol, flat_tf(), cam, method="slicing3d", step=-1.0)
    assert {"slicing2d", "slicing3d"} <= set(wv.methods())


# --- determinism and NaN ------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_thread_count_bit_identical(blob, method):
    vol, tf = blob.volume, blob.tf
    cam = wv.Camera.orbit(vol, azimuth=33.0, elevation=21.0, width=18, height=17)
    one = wv.render(vol, tf, cam, method=method, threads=1)
    many = wv.render(vol, tf, cam, method=method, threads=3)
    assert many.info["tiles"] > 1
    assert np.array_equal(one.rgba, many.rgba)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("model", ["emission_absorption", "absorption", "mip", "minip"])
def test_nan_voxels_give_finite_output(method, model):
    data = scenes.gaussian_blob(shape=(12, 12, 12)).volume.data.copy()
    data[3:7, 2:9, 4:10] = np.nan
    data[0] = np.nan
    vol = wv.Volume(data)
    tf = scenes.gaussian_blob(shape=(12, 12, 12)).tf
    for parallel in (True, False):
        cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=12, height=12, parallel_projection=parallel)
        img = wv.render(vol, tf, cam, method=method, model=model)
        assert np.all(np.isfinite(img.rgba))
        assert img.alpha.max() > 0
        if model in ("mip", "minip"):
            assert np.all(np.isfinite(img.scalar) | (img.alpha == 0))


def test_slicing3d_default_step_is_continuous_in_the_view_direction():
    """Reference: h = 1 / |d / spacing| (one voxel-index unit along the view). Axis views give the
    axis spacing exactly; on an anisotropic volume the slice spacing is continuous across the 45 deg
    where the dominant axis changes (relative change < 2e-3 for 0.1 deg; the rule "box depth / voxel
    count of the dominant axis" jumps by a factor 2 there)."""
    from warpvol.renderers.slicing3d import default_step

    vol = wv.Volume(np.ones((10, 12, 20), np.float32), spacing=(1.0, 1.0, 2.0))
    assert default_step(vol, (1.0, 0.0, 0.0)) == pytest.approx(1.0)
    assert default_step(vol, (0.0, 0.0, -1.0)) == pytest.approx(2.0)
    d = [np.array([np.cos(np.radians(a)), 0.0, np.sin(np.radians(a))]) for a in (44.95, 45.05)]
    a, b = (default_step(vol, v) for v in d)
    assert abs(a - b) / a < 2e-3
    cam = wv.Camera(vol.center + 30 * d[0], vol.center, view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=12.0, width=8, height=8)
    img = wv.render(vol, flat_tf(), cam, method="slicing3d")
    assert img.info["step"] == pytest.approx(default_step(vol, -d[0]))
