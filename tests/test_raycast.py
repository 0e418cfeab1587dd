"""Ray caster against closed-form answers and against itself (orders, options, invariances).

References, in order of strength: exact answers (homogeneous slab, emission, scattering slab,
sphere hit distance, ``data.max``), then self-consistency (front/back order, threads, skipping,
convergence order).
"""

import numpy as np
import pytest

import warpvol as wv

KAPPA_A = 0.3  # opacity per unit distance of the homogeneous test material
COLOR = np.array([1.0, 0.5, 0.25])


def homogeneous(shape=(12, 14, 16), spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), value=1.0):
    return wv.Volume(np.full(shape, value, np.float32), spacing=spacing, origin=origin)


def flat_tf(a=KAPPA_A, unit_distance=1.0):
    return wv.TransferFunction([(0.0, *COLOR, a), (2.0, *COLOR, a)], unit_distance=unit_distance)


def chord_lengths(vol, cam):
    """Exact chord of every pixel ray through the box (numpy float64 slab test)."""
    o, d = cam.rays()
    lo, hi = vol.bounds
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    tmin = np.maximum(tmin, 0.0)
    return np.clip(tmax - tmin, 0.0, None)


def axis_camera(vol, axis, size=None, parallel=True):
    """Orthographic camera looking down -axis, pixel centres on voxel columns for axis z."""
    lo, hi = vol.bounds
    c = (lo + hi) / 2
    ax = "xyz".index(axis)
    pos = c.copy()
    pos[ax] = hi[ax] + 5.0
    up = np.array([0.0, 1.0, 0.0]) if axis != "y" else np.array([0.0, 0.0, 1.0])
    half = (hi - lo).max() * 0.6
    return wv.Camera(pos, c, view_up=up, parallel_projection=parallel, parallel_scale=half,
                     width=size or 20, height=size or 20)


@pytest.mark.parametrize("step", [0.37, 1.0, 2.3])
@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_slab_exact_any_step_axis(step, axis):
    vol = homogeneous(spacing=(0.7, 1.3, 2.1))
    tf = flat_tf()
    cam = axis_camera(vol, axis)
    img = wv.render(vol, tf, cam, step=step, early_termination=None)
    L = chord_lengths(vol, cam)
    kappa = -np.log(1 - KAPPA_A)
    alpha = 1 - np.exp(-kappa * L)
    # float32 accumulation over <= 60 segments: 2e-6 absolute
    np.testing.assert_allclose(img.alpha, alpha, atol=2e-6)
    np.testing.assert_allclose(img.color, COLOR * alpha[..., None], atol=2e-6)
    assert (L > 0).sum() > 50  # the view really crosses the slab


@pytest.mark.parametrize("parallel", [False, True])
def test_slab_exact_oblique_view_and_unit_distance(parallel):
    vol = homogeneous(shape=(10, 12, 9), spacing=(1.5, 0.8, 1.1), origin=(-3.0, 40.0, 7.0))
    tf = flat_tf(a=0.6, unit_distance=2.5)
    cam = wv.Camera.orbit(vol, azimuth=37.0, elevation=23.0, width=24, height=20, parallel_projection=parallel)
    img = wv.render(vol, tf, cam, step=0.29, early_termination=None)
    kappa = -np.log(1 - 0.6) / 2.5
    alpha = 1 - np.exp(-kappa * chord_lengths(vol, cam))
    # float32 ray set-up (positions ~40 units from the origin are made volume-local): 1e-5
    np.testing.assert_allclose(img.alpha, alpha, atol=1e-5)


def test_emission_and_absorption_models_closed_form():
    vol = homogeneous()
    tf = flat_tf()
    cam = axis_camera(vol, "z")
    L = chord_lengths(vol, cam)
    kappa = -np.log(1 - KAPPA_A)
    em = wv.render(vol, tf, cam, model="emission", step=0.4)
    # C = c kappa L exactly; float32: 1e-5 relative
    np.testing.assert_allclose(em.color, COLOR * (kappa * L)[..., None], rtol=1e-5, atol=1e-6)
    assert np.all(em.alpha == 0)
    ab = wv.render(vol, tf, cam, model="absorption", step=0.4, early_termination=None)
    np.testing.assert_allclose(ab.alpha, 1 - np.exp(-kappa * L), atol=2e-6)
    assert np.all(ab.color == 0)


def test_opaque_material_is_finite_and_opaque():
    vol = homogeneous()
    tf = flat_tf(a=1.0)
    img = wv.render(vol, tf, axis_camera(vol, "z"), step=0.5, early_termination=None)
    hit = chord_lengths(vol, axis_camera(vol, "z")) > 0
    assert np.all(np.isfinite(img.rgba))
    np.testing.assert_allclose(img.alpha[hit], 1.0, atol=1e-6)  # a = 1 is opaque after one step


def test_camera_inside_volume():
    vol = homogeneous(shape=(20, 20, 20))
    tf = flat_tf(a=0.1)
    cam = wv.Camera((4.0, 9.5, 9.5), (19.0, 9.5, 9.5), width=9, height=9, view_angle=20.0)
    img = wv.render(vol, tf, cam, step=0.5, early_termination=None)
    kappa = -np.log(0.9)
    # the centre ray travels from the eye (inside) to x = 19: 15 units
    assert img.alpha[4, 4] == pytest.approx(1 - np.exp(-kappa * 15.0), abs=2e-6)
    np.testing.assert_allclose(img.alpha, 1 - np.exp(-kappa * chord_lengths(vol, cam)), atol=2e-6)


def blob_volume(n=24, sigma=5.0, spacing=(1.0, 1.0, 1.0)):
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = (n - 1) / 2
    data = np.exp(-((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) / (2 * sigma**2))
    return wv.Volume(data.astype(np.float32), spacing=spacing)


def blob_tf(unit_distance=3.0):
    return wv.TransferFunction([(0.0, 0, 0, 0, 0.0), (0.25, 0.1, 0.3, 1.0, 0.05), (0.6, 1.0, 0.6, 0.1, 0.5),
                                (1.0, 1.0, 1.0, 0.9, 0.8)], unit_distance=unit_distance)


def test_orthographic_mip_equals_data_max():
    rng = np.random.default_rng(3)
    data = rng.random((9, 11, 13)).astype(np.float32)
    vol = wv.Volume(data, spacing=(1.0, 1.0, 0.5))
    nz, ny, nx = data.shape
    lo, hi = vol.bounds
    c = (lo + hi) / 2
    cam = wv.Camera((c[0], c[1], hi[2] + 3), c, view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=ny * 1.0 / 2, width=nx, height=ny)
    tf = wv.TransferFunction([(0, 0, 0, 0, 0), (1, 1, 1, 1, 1)])
    for model, reduce in (("mip", np.max), ("minip", np.min)):
        img = wv.render(vol, tf, cam, model=model, interpolation="nearest", step=0.25)
        expected = np.flipud(reduce(data, axis=0))  # row 0 is the top (largest y)
        np.testing.assert_array_equal(img.scalar, expected)  # exact: nearest samples hit every voxel
        np.testing.assert_allclose(img.alpha, expected, atol=1e-6)  # TF opacity a(s) = s


def test_front_to_back_equals_back_to_front():
    vol, tf = blob_volume(), blob_tf()
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=30, width=24, height=24)
    for kw in ({}, {"classification": "pre"}, {"classification": "preintegrated"},
               {"shading": wv.Phong()}, {"model": "absorption"}, {"model": "emission"}):
        f = wv.render(vol, tf, cam, early_termination=None, **kw)
        b = wv.render(vol, tf, cam, compositing="back_to_front", **kw)
        # the same sum in the opposite order: float32 reassociation only
        np.testing.assert_allclose(f.rgba, b.rgba, atol=2e-6, err_msg=str(kw))


def test_convergence_order_at_least_one():
    vol, tf = blob_volume(), blob_tf()
    cam = wv.Camera.orbit(vol, azimuth=25, elevation=15, width=24, height=24)
    fine = wv.render(vol, tf, cam, step=1 / 64, early_termination=None).rgba
    steps = np.array([1.0, 0.5, 0.25, 0.125])
    errors = np.array([np.abs(wv.render(vol, tf, cam, step=h, early_termination=None).rgba - fine).max()
                       for h in steps])
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert order >= 1.0, (order, errors)  # midpoint rule: ~2 on smooth data, >= 1 required


def test_preintegration_beats_post_classification_on_sharp_tf():
    vol = blob_volume(sigma=6.0)
    # a thin shell: opacity only for 0.48 < s < 0.52
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.48, 1, 0.8, 0.2, 0.0), (0.5, 1, 0.8, 0.2, 0.9),
                              (0.52, 1, 0.8, 0.2, 0.0), (1.0, 1, 1, 1, 0.0)], unit_distance=1.0)
    cam = wv.Camera.orbit(vol, azimuth=10, elevation=10, width=24, height=24)
    ref = wv.render(vol, tf, cam, step=1 / 128, early_termination=None).rgba
    post = wv.render(vol, tf, cam, step=1.5, early_termination=None).rgba
    pre = wv.render(vol, tf, cam, step=1.5, early_termination=None, classification="preintegrated",
                    preintegration_table_size=512).rgba
    e_post, e_pre = np.sqrt(np.mean((post - ref) ** 2)), np.sqrt(np.mean((pre - ref) ** 2))
    assert e_pre < 0.5 * e_post, (e_pre, e_post)  # pre-integration at least halves the RMSE here
    assert e_pre < 0.02  # and is close to converged


def test_preintegration_exact_on_homogeneous_slab():
    vol = homogeneous()
    tf = flat_tf()
    cam = axis_camera(vol, "x")
    img = wv.render(vol, tf, cam, step=0.7, classification="preintegrated", early_termination=None)
    alpha = 1 - np.exp(-(-np.log(1 - KAPPA_A)) * chord_lengths(vol, cam))
    np.testing.assert_allclose(img.alpha, alpha, atol=1e-5)  # table entries are exact for s_f = s_b
    np.testing.assert_allclose(img.color, COLOR * alpha[..., None], atol=1e-5)


def test_pre_classification_exact_on_homogeneous_slab():
    vol = homogeneous()
    img = wv.render(vol, flat_tf(), axis_camera(vol, "y"), step=0.9, classification="pre", early_termination=None)
    alpha = 1 - np.exp(-(-np.log(1 - KAPPA_A)) * chord_lengths(vol, axis_camera(vol, "y")))
    np.testing.assert_allclose(img.alpha, alpha, atol=2e-6)


@pytest.mark.parametrize("threshold", [0.9, 0.99])
def test_early_termination_error_within_bound(threshold):
    vol, tf = blob_volume(), blob_tf(unit_distance=1.0)
    cam = wv.Camera.orbit(vol, azimuth=0, elevation=0, width=24, height=24)
    full = wv.render(vol, tf, cam, early_termination=None)
    term = wv.render(vol, tf, cam, early_termination=threshold)
    bound = 1 - threshold
    assert term.info["early_termination_alpha_bound"] == pytest.approx(bound)
    assert np.abs(full.alpha - term.alpha).max() <= bound + 1e-6  # remaining transmittance <= 1 - threshold
    assert np.abs(full.color - term.color).max() <= bound * 1.0 + 1e-6  # colours <= 1 in this TF
    assert term.info["samples"] < full.info["samples"]  # and it saved work
    assert (term.alpha >= threshold).any()


def test_thread_count_leaves_output_bit_identical():
    vol, tf = blob_volume(), blob_tf()
    cam = wv.Camera.orbit(vol, azimuth=40, elevation=10, width=31, height=17)
    for kw in ({}, {"model": "mip"}, {"model": "isosurface", "level": 0.5}, {"shading": wv.Phong()}):
        images = [wv.render(vol, tf, cam, threads=t, **kw).rgba for t in (1, 2, 3)]
        assert all(np.array_equal(images[0], im) for im in images[1:]), kw


def test_empty_space_skipping_changes_nothing_but_work():
    vol = blob_volume(n=40, sigma=4.0)
    tf = wv.TransferFunction([(0.0, 0, 0, 0, 0), (0.3, 0, 0, 0, 0), (1.0, 1, 0.5, 0.2, 0.8)])
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=24, height=24)
    for kw in ({}, {"classification": "pre"}, {"classification": "preintegrated"}, {"model": "mip"},
               {"model": "isosurface", "level": 0.6}, {"compositing": "back_to_front"}):
        on = wv.render(vol, tf, cam, **kw)
        off = wv.render(vol, tf, cam, empty_space_skipping=False, **kw)
        assert np.array_equal(on.rgba, off.rgba), kw  # bit-identical
        assert on.info["samples"] < off.info["samples"], kw  # skipped samples


def sphere_distance_volume(n=33, radius=9.0, spacing=1.0):
    g = np.arange(n) * spacing
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    c = (n - 1) * spacing / 2
    return wv.Volume((radius - np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)).astype(np.float32),
                     spacing=(spacing,) * 3), np.array([c, c, c]), radius


def test_isosurface_depth_on_sphere():
    vol, c, R = sphere_distance_volume()
    tf = wv.TransferFunction([(-20, 0.9, 0.8, 0.7, 1.0), (20, 0.9, 0.8, 0.7, 1.0)])
    cam = wv.Camera.orbit(vol, azimuth=15, elevation=25, width=32, height=32)
    img = wv.render(vol, tf, cam, model="isosurface", level=0.0, step=0.5)
    o, d = cam.rays()
    oc = o - c
    b = np.sum(oc * d, axis=-1)
    disc = b**2 - (np.sum(oc * oc, axis=-1) - R**2)
    hit = disc > 0
    t_exact = np.where(hit, -b - np.sqrt(np.where(hit, disc, 0)), np.inf)
    inner = disc > 1.0  # away from grazing rays
    # Trilinear interpolation of the convex |x - c| overestimates it (by <= 3 h^2 / (8 R) per cell
    # across the surface, more along oblique chords), so the level set shrinks: hits lie behind the
    # true sphere, by at most 0.15 voxel here, and never in front of it (bisection: 1e-3).
    err = img.depth[inner] - t_exact[inner]
    assert err.max() < 0.15 and err.min() > -1e-3, (err.min(), err.max())
    assert np.all(np.isinf(img.depth[disc < -1.0]))
    assert np.all(img.alpha[inner] == 1.0) and np.all(img.alpha[disc < -1.0] == 0.0)
    assert np.all(np.isfinite(img.rgba))


def test_shading_flat_region_is_finite_and_ambient_plus_diffuse():
    vol = homogeneous()
    tf = flat_tf()
    cam = axis_camera(vol, "z")
    ph = wv.Phong(ambient=0.3, diffuse=0.5, specular=0.4)
    img = wv.render(vol, tf, cam, shading=ph, early_termination=None)
    plain = wv.render(vol, tf, cam, early_termination=None)
    assert np.all(np.isfinite(img.rgba))
    # zero gradient everywhere: colour scaled by k_a + k_d, no highlight
    np.testing.assert_allclose(img.color, plain.color * 0.8, atol=2e-6)


def test_forward_and_central_gradients_agree_on_linear_field():
    z, y, x = np.mgrid[0:16, 0:16, 0:16].astype(np.float32)
    vol = wv.Volume((0.02 * x + 0.03 * y + 0.05 * z) / 1.5)
    tf = wv.TransferFunction([(0, 1, 1, 1, 0.2), (1, 1, 1, 1, 0.2)])
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=16, height=16)
    ph = wv.Phong(light_direction=(1, 0, 0))
    central = wv.render(vol, tf, cam, shading=ph, gradient="central")
    forward = wv.render(vol, tf, cam, shading=ph, gradient="forward")
    # both are exact for a linear field away from the border; at the border clamping differs
    err = np.abs(central.rgba - forward.rgba)
    assert np.median(err) < 1e-5 and err.max() < 0.05


def test_scattering_slab_with_light_toward_viewer():
    vol = homogeneous(shape=(6, 8, 8), spacing=(1.0, 1.0, 1.0))
    a = 0.3
    tf = flat_tf(a=a)
    cam = axis_camera(vol, "z", size=8)
    img = wv.render(vol, tf, cam, model="scattering", light_direction=-cam.direction, step=0.05,
                    early_termination=None)
    kappa, L = -np.log(1 - a), 5.0
    # single scattering, light entering where the eye ray enters: T_L(t) = exp(-kappa t), so
    # C = int_0^L c kappa e^{-2 kappa t} dt = c (1 - e^{-2 kappa L}) / 2
    expected = COLOR * (1 - np.exp(-2 * kappa * L)) / 2
    centre = img.color[4, 4]
    np.testing.assert_allclose(centre, expected, rtol=2e-3)  # midpoint shadow rays, step 0.05: 0.2 %
    assert img.alpha[4, 4] == pytest.approx(1 - np.exp(-kappa * L), abs=1e-5)


def test_nan_voxels_mean_no_material():
    vol0 = homogeneous(shape=(10, 10, 10))
    data = np.array(vol0.data)
    data[:, :, 5:] = np.nan
    vol = wv.Volume(data)
    tf = flat_tf()
    cam = axis_camera(vol, "z", size=10)
    for kw in ({}, {"classification": "pre"}, {"classification": "preintegrated"}, {"model": "mip"},
               {"model": "average"}, {"shading": wv.Phong()}, {"interpolation": "nearest"}):
        img = wv.render(vol, tf, cam, early_termination=None, **kw)
        assert np.all(np.isfinite(img.rgba)), kw
        full = wv.render(vol0, tf, cam, early_termination=None, **kw)
        assert np.all(img.alpha <= full.alpha + 1e-6), kw  # NaN never adds material
    img = wv.render(vol, tf, cam, early_termination=None)
    cols = cam.project(np.array([[1.0, 4.5, 9.0], [4.0, 4.5, 9.0], [6.0, 4.5, 9.0]]))[0][:, 0].astype(int)
    kappa = -np.log(1 - KAPPA_A)
    assert img.alpha[4, cols[0]] == pytest.approx(1 - np.exp(-kappa * 9.0), abs=1e-5)  # all valid
    assert img.alpha[4, cols[2]] == 0.0  # all NaN: no material
    allnan = wv.Volume(np.full((4, 4, 4), np.nan, np.float32))
    mip = wv.render(allnan, tf, axis_camera(allnan, "z", size=4), model="mip")
    assert np.all(np.isnan(mip.scalar)) and np.all(mip.rgba == 0)


def test_info_reports_work():
    vol, tf = blob_volume(), blob_tf()
    img = wv.render(vol, tf, wv.Camera.orbit(vol, width=16, height=16), threads=2)
    assert img.info["method"] == "raycast" and img.info["threads"] == 2
    assert img.info["samples"] > 0 and img.info["seconds"] > 0
    assert img.info["options"]["step"] == 0.5 and img.info["options"]["early_termination"] == 0.99
    assert "raycast" in wv.methods()


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"method": "raytrace"}, ValueError, "valid: .*raycast"),
    ({"stepsize": 1.0}, TypeError, "valid: .*step"),
    ({"model": "xray"}, ValueError, "valid: .*absorption"),
    ({"step": 0.0}, ValueError, "step"),
    ({"step": -1.0}, ValueError, "step"),
    ({"step": "1"}, TypeError, "step"),
    ({"step": 1e-9}, ValueError, "step"),
    ({"interpolation": "cubic"}, ValueError, "valid: nearest, trilinear"),
    ({"classification": "postt"}, ValueError, "valid: post, pre, preintegrated"),
    ({"compositing": "sideways"}, ValueError, "back_to_front"),
    ({"early_termination": 1.5}, ValueError, "early_termination"),
    ({"early_termination": 0.9, "compositing": "back_to_front"}, ValueError, "front_to_back"),
    ({"model": "isosurface"}, ValueError, "level"),
    ({"level": 0.5}, ValueError, "isosurface"),
    ({"model": "mip", "shading": wv.Phong()}, ValueError, "shading"),
    ({"model": "mip", "classification": "pre"}, ValueError, "classification"),
    ({"model": "mip", "compositing": "back_to_front"}, ValueError, "compositing"),
    ({"shading": "phong"}, TypeError, "Phong"),
    ({"gradient": "forward"}, ValueError, "shading"),
    ({"threads": 0}, ValueError, "threads"),
    ({"light_direction": (0, 0, 1)}, ValueError, "scattering"),
    ({"model": "scattering", "light_direction": (0, 0, 0)}, ValueError, "light_direction"),
    ({"preintegration_table_size": 64}, ValueError, "preintegrated"),
    ({"device": "tpu"}, ValueError, "available: .*cpu"),
])
def test_bad_options_raise_clear_errors(kwargs, exc, match):
    vol, tf = blob_volume(n=8), blob_tf()
    cam = wv.Camera.orbit(vol, width=8, height=8)
    with pytest.raises(exc, match=match):
        wv.render(vol, tf, cam, **kwargs)


def test_bad_scene_arguments():
    vol, tf = blob_volume(n=8), blob_tf()
    cam = wv.Camera.orbit(vol, width=8, height=8)
    with pytest.raises(TypeError, match="vol must be a warpvol.Volume"):
        wv.render(np.zeros((4, 4, 4)), tf, cam)
    with pytest.raises(TypeError, match="tf must be"):
        wv.render(vol, [(0, 1, 1, 1, 1)], cam)
    with pytest.raises(TypeError, match="cam must be"):
        wv.render(vol, tf, None)
