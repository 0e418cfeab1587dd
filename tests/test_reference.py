"""The float64 reference integrator against closed forms (warpvol.analysis.scenes) and its own invariants.

Every assertion states its tolerance and why in a comment beside it. Sizes are small (16-32^3
volumes, 16-32^2 images) so the whole file runs in a few seconds.
"""

import math

import numpy as np
import pytest

import warpvol as wv
from warpvol import reference
from warpvol.analysis import metrics, scenes

EA = "emission_absorption"


def _rng(seed=0):
    return np.random.default_rng(seed)


# --- homogeneous slab: exact for every step and view ----------------------------------------------
@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("step", [0.5, 0.37, 1.3, 7.0, 25.0])
def test_slab_axis_views_exact(axis, step):
    sc = scenes.slab(shape=(16, 16, 16), axis=axis, thickness=10.0, density=0.15)
    cam = scenes.orthographic_axis_camera(sc.volume, axis)
    res = reference.render_arrays(sc.volume, sc.tf, cam, step=step)
    kappa, c = sc.params["kappa"], np.array(sc.params["color"])
    A = 1.0 - math.exp(-kappa * 10.0)
    # Every pixel's ray crosses the full thickness L = 10; the segments partition it exactly, so
    # only float64 rounding remains: 1e-9 is ~1e6 ulp of slack.
    assert np.abs(res.rgba[..., 3] - A).max() < 1e-9
    assert np.abs(res.rgba[..., :3] - c * A).max() < 1e-9  # C = c A, same argument


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("step", [0.5, 0.29, 1.7])
def test_slab_oblique_anisotropic_exact(parallel, step):
    sc = scenes.slab(shape=(12, 16, 20), spacing=(0.7, 1.1, 0.9), origin=(-3.0, 2.0, 1.0), density=0.2)
    cam = wv.Camera.orbit(sc.volume, azimuth=37.0, elevation=23.0, width=24, height=20,
                          parallel_projection=parallel)
    for model in (EA, "absorption", "emission"):
        res = reference.render_arrays(sc.volume, sc.tf, cam, model=model, step=step)
        exact = sc.exact(cam, model)
        assert (exact[..., 3] > 0).any() or model == "emission"
        # Oblique chords through an anisotropic box, perspective or not: still exact, so 1e-9
        # (the emission colour c kappa L ~ 3 carries a few ulp more).
        assert np.abs(res.rgba - exact).max() < 1e-9


def test_slab_camera_inside_box():
    sc = scenes.slab(shape=(16, 16, 16), density=0.1)
    cam = wv.Camera((7.3, 6.1, 8.2), (20.0, 9.0, 3.0), view_angle=60.0, width=16, height=16)
    res = reference.render_arrays(sc.volume, sc.tf, cam, step=0.61)
    # An eye inside the box has t_in = 0: the chord is the distance to the exit; exact to 1e-9.
    assert np.abs(res.rgba - sc.exact(cam)).max() < 1e-9


def test_emission_model_is_c_kappa_L():
    sc = scenes.slab(shape=(16, 16, 16), axis="z", thickness=12.0, density=0.3)
    cam = scenes.orthographic_axis_camera(sc.volume, "z")
    res = reference.render_arrays(sc.volume, sc.tf, cam, model="emission", step=0.7)
    c = np.array(sc.params["color"])
    # C = c kappa L with kappa = 0.3, L = 12 (no attenuation), A = 0: exact, 1e-9.
    assert np.abs(res.rgba[..., :3] - c * sc.params["kappa"] * 12.0).max() < 1e-9
    assert np.all(res.rgba[..., 3] == 0.0)  # the emission model has no opacity: exactly 0


def test_slab_projections_constant():
    sc = scenes.slab(shape=(16, 16, 16), value=2.5)
    cam = wv.Camera.orbit(sc.volume, azimuth=20.0, elevation=10.0, width=16, height=16)
    for model in ("mip", "minip", "average"):
        res = reference.render_arrays(sc.volume, sc.tf, cam, model=model)
        hit = np.isfinite(res.scalar)
        assert hit.any()
        # The field is the constant 2.5 everywhere: the projected scalar is it to rounding (1e-12).
        assert np.abs(res.scalar[hit] - 2.5).max() < 1e-12
        assert np.abs(res.rgba - sc.exact(cam, model)).max() < 1e-12  # (c a, a) of that scalar


# --- Gaussian blob: erf closed form ----------------------------------------------------------------
def _blob():
    return scenes.gaussian_blob(shape=(24, 24, 24), sigma=4.5)


def test_gaussian_absorption_matches_erf_and_improves_with_step():
    sc = _blob()
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=20, height=20)
    exact = sc.exact(cam, "absorption")
    assert exact[..., 3].max() > 0.7  # a thick blob, so the test is not trivial
    worst, errors = [], []
    for step in (4.0, 2.0, 1.0, 0.5):
        res = reference.render_arrays(sc.volume, sc.tf, cam, model="absorption", step=step)
        worst.append(metrics.max_abs(res.rgba, exact))
        errors.append(metrics.rmse(res.rgba, exact))
    # Tolerance 5e-3: the rendered field is the Gaussian *sampled* on the unit grid and trilinearly
    # interpolated, which differs from the analytic density by ~h_v^2 / (8 sigma^2) ~ 6e-3 relative
    # (measured floor 2.3e-3 max, 3.5e-4 rmse, in alpha); the TF's kappa error (< 4e-10) is negligible.
    assert max(worst) < 5e-3
    # The step error shrinks toward that floor: each halving of the step lowers the rmse
    # (measured 5.8e-4, 4.0e-4, 3.6e-4, 3.55e-4).
    assert all(b < a for a, b in zip(errors, errors[1:]))


def test_gaussian_emission_matches_erf():
    sc = _blob()
    cam = wv.Camera.orbit(sc.volume, azimuth=-50.0, elevation=35.0, width=16, height=16,
                          parallel_projection=True)
    res = reference.render_arrays(sc.volume, sc.tf, cam, model="emission", step=0.5)
    exact = sc.exact(cam, "emission")
    # C = c tau (unsaturated, so the interpolation error shows in full): trilinear error per axis
    # <= h_v^2 |rho_aa| / 8, i.e. <= 3 / (8 sigma^2) = 1.85% of the peak density; along a chord it
    # averages down (measured 0.76% of max C). Tolerance 1.5% of max C.
    assert metrics.max_abs(res.rgba, exact) < 1.5e-2 * exact.max()
    assert np.all(res.rgba[..., 3] == 0.0)  # exactly 0 opacity for emission


def test_convergence_order_gaussian_ea():
    sc = _blob()
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=16, height=16)
    fine = reference.render_arrays(sc.volume, sc.tf, cam, step=0.0625)
    steps = [2.0, 1.0, 0.5, 0.25]
    errors = [metrics.max_abs(reference.render_arrays(sc.volume, sc.tf, cam, step=h).rgba, fine.rgba)
              for h in steps]
    # Midpoint sampling with exact opacity is a second-order rule on smooth pieces; the trilinear
    # field has kinks at cell faces, so require the observed order >= 1 (measured ~1.6).
    assert metrics.convergence_order(steps, errors) >= 1.0


# --- compositing order and early termination ------------------------------------------------------
@pytest.mark.parametrize("classification", ["post", "pre", "preintegrated"])
def test_front_to_back_equals_back_to_front(classification):
    sc = scenes.gaussian_blob(shape=(16, 16, 16), sigma=3.0, color=(0.2, 0.9, 0.5))
    cam = wv.Camera.orbit(sc.volume, azimuth=40.0, elevation=15.0, width=16, height=16)
    kw = dict(step=0.8, classification=classification, preintegration_table_size=32)
    f2b = reference.render_arrays(sc.volume, sc.tf, cam, compositing="front_to_back", **kw)
    b2f = reference.render_arrays(sc.volume, sc.tf, cam, compositing="back_to_front", **kw)
    assert f2b.rgba[..., 3].max() > 0.5
    # The over operator is associative: both orders give the same sum up to rounding, 1e-12.
    assert np.abs(f2b.rgba - b2f.rgba).max() < 1e-12


@pytest.mark.parametrize("threshold", [0.5, 0.9, 0.99])
def test_early_termination_error_bound(threshold):
    sc = scenes.gaussian_blob(shape=(16, 16, 16), sigma=3.0, k=1.5)
    cam = wv.Camera.orbit(sc.volume, azimuth=25.0, elevation=30.0, width=16, height=16)
    full = reference.render_arrays(sc.volume, sc.tf, cam, step=0.5)
    cut = reference.render_arrays(sc.volume, sc.tf, cam, step=0.5, early_termination=threshold)
    A_cut = cut.rgba[..., 3]
    stopped = A_cut >= threshold
    assert stopped.any() and (~stopped).any()
    err_a = full.rgba[..., 3] - A_cut
    err_c = np.abs(full.rgba[..., :3] - cut.rgba[..., :3]).max(axis=-1)
    # Spec bound: what is left out is at most 1 - A in alpha and (1 - A) max c in colour (1e-12 rounding).
    assert np.all(err_a >= -1e-12) and np.all(err_a <= 1.0 - A_cut + 1e-12)
    assert np.all(err_c <= (1.0 - A_cut) * max(sc.params["color"]) + 1e-12)
    assert err_a.max() <= 1.0 - threshold + 1e-12  # hence <= 1 - threshold
    # Rays that never reach the threshold are not changed at all (bitwise).
    assert np.array_equal(full.rgba[~stopped], cut.rgba[~stopped])


# --- projections -----------------------------------------------------------------------------------
def _axis_expected(data, axis, reduce):
    """Projection of data[k, j, i] as seen by the default orthographic_axis_camera (row 0 = top)."""
    proj = {"z": reduce(data, axis=0), "y": reduce(data, axis=1), "x": reduce(data, axis=2)}[axis]
    return proj[::-1, :]  # rows: up is the last in-plane axis, row 0 its largest index


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_mip_nearest_axis_camera_equals_data_max(axis):
    data = _rng(1).random((16, 8, 32))
    vol = wv.Volume(data, spacing=(0.5, 0.5, 0.5), origin=(1.0, -2.0, 0.5))
    tf = wv.TransferFunction([(0.0, 0, 0, 0, 0), (1.0, 1, 1, 1, 1)])
    cam = scenes.orthographic_axis_camera(vol, axis)
    mip = reference.render_arrays(vol, tf, cam, model="mip", interpolation="nearest")
    minip = reference.render_arrays(vol, tf, cam, model="minip", interpolation="nearest")
    # One pixel per voxel column and nearest sampling with step = half a voxel: every voxel of the
    # column is sampled, so MIP / MinIP are the data max / min exactly (==).
    assert np.array_equal(mip.scalar, _axis_expected(data, axis, np.max))
    assert np.array_equal(minip.scalar, _axis_expected(data, axis, np.min))


def test_average_of_linear_ramp():
    n = 16
    data = np.broadcast_to(np.arange(n, dtype=float)[:, None, None], (n, n, n))
    vol = wv.Volume(data)
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.1), (15.0, 1, 1, 1, 0.1)])
    cam = scenes.orthographic_axis_camera(vol, "z")
    res = reference.render_arrays(vol, tf, cam, model="average", step=0.7)
    # Length-weighted midpoint mean of a linear function over [0, 15] along z: exactly 7.5 (1e-12).
    assert np.abs(res.scalar - 7.5).max() < 1e-12


# --- NaN voxels ------------------------------------------------------------------------------------
_NAN_CASES = [
    dict(model=EA), dict(model=EA, interpolation="nearest"), dict(model=EA, classification="pre"),
    dict(model=EA, classification="preintegrated", preintegration_table_size=32),
    dict(model=EA, shading=wv.Phong()), dict(model="absorption"), dict(model="emission"),
    dict(model="mip"), dict(model="minip"), dict(model="average"),
    dict(model="isosurface", level=0.3), dict(model="scattering", ambient=0.2),
]


@pytest.mark.parametrize("kw", _NAN_CASES, ids=lambda kw: "-".join(str(v) for v in kw.values()))
def test_nan_voxels_never_give_nan(kw):
    sc = scenes.gaussian_blob(shape=(12, 12, 12), sigma=2.5)
    data = np.array(sc.volume.data)
    rng = _rng(2)
    data[rng.random(data.shape) < 0.15] = np.nan
    data[rng.random(data.shape) < 0.03] = np.inf
    data[6:, 6:, 6:] = np.nan  # a whole NaN region
    vol = wv.Volume(data)
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=16, height=16)
    res = reference.render_arrays(vol, sc.tf, cam, step=0.7, **kw)
    assert np.all(np.isfinite(res.rgba))  # never NaN / inf in the colour
    if res.scalar is not None:
        # NaN only where no sample had material, never where the TF made colour
        assert not np.any(np.isnan(res.scalar) & (res.rgba[..., 3] > 0))
    if res.depth is not None:
        assert not np.any(np.isnan(res.depth))


def test_all_nan_volume_is_empty():
    vol = wv.Volume(np.full((8, 8, 8), np.nan))
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.5), (1.0, 1, 1, 1, 0.5)])
    cam = wv.Camera.orbit(vol, width=8, height=8)
    assert np.all(reference.render_arrays(vol, tf, cam).rgba == 0.0)  # no material: exactly 0
    assert np.all(np.isnan(reference.render_arrays(vol, tf, cam, model="mip").scalar))


# --- pre-integration -------------------------------------------------------------------------------
def test_preintegrated_exact_on_slab():
    sc = scenes.slab(shape=(16, 16, 16), spacing=(1.0, 0.8, 1.2), density=0.15)
    cam = wv.Camera.orbit(sc.volume, azimuth=37.0, elevation=23.0, width=16, height=16)
    for step in (0.5, 1.3):
        res = reference.render_arrays(sc.volume, sc.tf, cam, step=step, classification="preintegrated",
                                      preintegration_table_size=32)
        # A constant TF makes every table entry the exact homogeneous one, and the length
        # correction 1 - (1 - alpha)^(l/h) is exact for a homogeneous medium: 1e-9.
        assert np.abs(res.rgba - sc.exact(cam)).max() < 1e-9


def _sharp_scene():
    n = 16
    z = np.broadcast_to((np.arange(n, dtype=float) / (n - 1))[:, None, None], (n, n, n))
    vol = wv.Volume(z)
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.46, 1, 0.5, 0.2, 0.0), (0.5, 1, 0.5, 0.2, 0.9),
                              (0.54, 0.2, 0.5, 1, 0.0), (1.0, 1, 1, 1, 0.0)])
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=35.0, width=16, height=16)
    return vol, tf, cam


def test_preintegrated_beats_post_on_sharp_tf():
    vol, tf, cam = _sharp_scene()
    ref = reference.converged(vol, tf, cam, step=0.25, tolerance=1e-5, min_step=1 / 256)
    assert ref.info["error_estimate"] < 1e-4  # the reference itself is good to ~1e-4
    for step in (2.0, 1.0):
        post = reference.render(vol, tf, cam, step=step)
        pre = reference.render(vol, tf, cam, step=step, classification="preintegrated",
                               preintegration_table_size=64)
        e_post, e_pre = metrics.rmse(post, ref), metrics.rmse(pre, ref)
        # A TF spike thinner than a step is missed or hit by post-classification (measured rmse
        # 0.03-0.08) but integrated by the table (0.005): at least 3x better.
        assert e_pre < e_post / 3.0


def test_preintegration_table_entries():
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.48, 1, 0.5, 0.2, 0.0), (0.5, 1, 0.5, 0.2, 0.9),
                              (0.52, 0.2, 0.5, 1, 0.0), (1.0, 1, 1, 1, 0.0)], unit_distance=0.7)
    h = 0.5
    table = reference.preintegration_table(tf, h, (0.0, 1.0), 32)
    for i, k in [(5, 25), (25, 5), (15, 16), (0, 31), (12, 12)]:
        s_f, s_b = i / 31, k / 31
        # Brute force: 200k homogeneous midpoint sub-steps composited front to back
        n = 200_000
        t = (np.arange(n) + 0.5) / n
        s = s_f + (s_b - s_f) * t
        dtau = tf.extinction(s) * (h / n)
        before = np.concatenate([[0.0], np.cumsum(dtau)[:-1]])
        C = np.sum(tf.color(s) * (np.exp(-before) * -np.expm1(-dtau))[:, None], axis=0)
        alpha = -np.expm1(-dtau.sum())
        # Opacity is exact in the table and ~O(n^-2) = 1e-10 in the brute force; the colour rule
        # is 4th order between TF kinks (measured < 1e-6 here): 1e-5 each.
        assert abs(table[i, k, 3] - alpha) < 1e-5
        assert np.abs(table[i, k, :3] - C).max() < 1e-5


def test_extinction_integral_matches_quadrature():
    from scipy.integrate import quad

    tf = wv.TransferFunction([(0.2, 1, 1, 1, 0.3), (0.4, 1, 0.5, 0.2, 1.0), (0.6, 1, 0.5, 0.2, 1.0),
                              (0.7, 0.2, 0.5, 1, 0.5), (0.7, 1, 1, 1, 0.1), (0.9, 1, 1, 1, 0.1)],
                             unit_distance=0.8)
    s = np.array([0.0, 0.25, 0.35, 0.39, 0.65, 0.7, 0.75, 1.1])
    K = reference.extinction_integral(tf, s)
    xs = tf.points[:, 0]
    for v, k in zip(s, K):
        lo, hi = min(0.2, v), max(0.2, v)
        pts = [p for p in xs if lo < p < hi] or None
        expect = math.copysign(quad(lambda x: float(tf.extinction(x)), lo, hi, points=pts, limit=200,
                                    epsabs=1e-12)[0], v - 0.2)
        # Closed form vs adaptive quadrature (which resolves the log singularity at a = 1 to
        # ~1e-9 relative of the opaque 1e6 pieces): 1e-6 relative.
        assert abs(k - expect) <= 1e-6 * max(1.0, abs(expect))


# --- isosurface ------------------------------------------------------------------------------------
def test_isosurface_depth_on_sphere():
    sc = scenes.sphere(shape=(24, 24, 24), radius=7.0)
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=24, height=24, zoom=1.5)
    res = reference.render_arrays(sc.volume, sc.tf, cam, model="isosurface", level=0.0)
    exact = sc.first_hit(cam)
    got, want = np.isfinite(res.depth), np.isfinite(exact)
    assert want.sum() > 50
    assert np.array_equal(got, want)  # same silhouette (no pixel grazes the surface here)
    # Within half a voxel of the ideal sphere: trilinear distance field (~h^2/(4R) = 0.04) plus
    # the 12-step bisection of a half-voxel bracket (1e-4); measured 0.15 at grazing pixels.
    assert np.abs(res.depth[got] - exact[got]).max() < 0.5
    assert np.all(res.rgba[got, 3] == 1.0) and np.all(res.rgba[~got] == 0.0)  # alpha 1 / 0 exactly
    # Shading with the interpolated-gradient normal vs the exact radial normal: 0.05.
    assert np.abs(res.rgba[got] - sc.exact(cam, "isosurface")[got]).max() < 0.05


def test_sphere_ea_converges_to_chord():
    sc = scenes.sphere(shape=(24, 24, 24), radius=7.0, density=0.3)
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=16, height=16, zoom=1.5)
    exact = sc.exact(cam)
    err = [metrics.rmse(reference.render_arrays(sc.volume, sc.tf, cam, step=h).rgba, exact)
           for h in (1.0, 0.25)]
    # The TF step is located to within one step per chord end (first order), so the error falls
    # with the step; the rest is the trilinear distance-field error (rmse < 0.01 at h = 0.25).
    assert err[1] < err[0] and err[1] < 0.01


# --- scattering ------------------------------------------------------------------------------------
def test_scattering_slab_light_along_view():
    """Single scattering in a homogeneous slab, light from behind the viewer (``-cam.direction``).

    Derivation. A sample at depth ``u = t - t_in`` behind the entry face receives the light through
    the same medium the eye ray crossed: its shadow ray (direction ``-d``) leaves the box at the entry
    face after exactly ``u``, so ``T_L = exp(-kappa u)``. Continuous:

        C = int_0^L c kappa e^{-kappa u} (a0 + e^{-kappa u}) du
          = c a0 (1 - e^{-kappa L}) + c (1 - e^{-2 kappa L}) / 2.

    Discrete (docs/integrator.md): segment j (start u_j, length l_j, midpoint m_j) contributes
    ``T_j alpha_j c (a0 + e^{-kappa m_j})`` with ``T_j = e^{-kappa u_j}``, ``alpha_j = 1 - e^{-kappa l_j}``;
    the shadow segments from the midpoint partition ``[0, m_j]`` exactly, so ``T_L(m_j)`` is exact.
    Per segment the discrete light term ``e^{-2 kappa u_j} e^{-kappa l/2} (1 - e^{-kappa l})`` differs
    from the exact ``e^{-2 kappa u_j} (1 - e^{-2 kappa l}) / 2`` by the factor ``1 / cosh(kappa l / 2)``,
    i.e. a relative error of at most ``(kappa h)^2 / 8``.
    """
    sc = scenes.slab(shape=(16, 16, 16), axis="z", thickness=9.0, density=0.25)
    cam = scenes.orthographic_axis_camera(sc.volume, "z")
    kappa, c, a0, h = sc.params["kappa"], np.array(sc.params["color"]), 0.3, 0.7
    res = reference.render_arrays(sc.volume, sc.tf, cam, model="scattering", step=h,
                                  light_direction=-cam.direction, ambient=a0, shadow_step=0.45)
    # Discrete closed form on this ray's segments
    o, d = cam.rays()
    t_in, t_out, _ = reference.ray_box(*sc.volume.bounds, o[0, 0], d[0, 0])
    a, e = reference.segments(t_in, t_out, h)
    u, m = a - t_in, 0.5 * (a + e) - t_in
    discrete = np.sum(np.exp(-kappa * u) * -np.expm1(-kappa * (e - a)) * (a0 + np.exp(-kappa * m)))
    assert np.abs(res.rgba[..., :3] - c * discrete).max() < 1e-12  # the same sum, rounding only
    exact = sc.exact(cam, "scattering", ambient=a0)
    rel = np.abs(res.rgba[..., :3] - exact[..., :3]).max() / np.abs(exact[..., :3]).max()
    assert rel <= (kappa * h) ** 2 / 8  # the 1/cosh(kappa l/2) bound derived above
    assert np.abs(res.rgba[..., 3] - exact[..., 3]).max() < 1e-9  # A = 1 - e^{-kappa L}, exact


def test_scattering_default_light_and_shadow():
    sc = scenes.gaussian_blob(shape=(16, 16, 16), sigma=3.0, k=1.0)
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=12, height=12)
    right, up, forward = cam.basis
    light = reference.default_light_direction(cam)
    assert np.allclose(light, (up - right - forward) / math.sqrt(3.0), atol=1e-15)  # unit, by definition
    lit = reference.render_arrays(sc.volume, sc.tf, cam, model="scattering", ambient=0.0)
    assert lit.info["options"]["light_direction"] == pytest.approx(tuple(light), abs=1e-15)
    ea = reference.render_arrays(sc.volume, sc.tf, cam)
    # T_L <= 1, so scattering with ambient 0 is never brighter than plain emission-absorption
    # (1e-15 rounding), and self-shadowing makes it strictly darker somewhere (> 1e-3).
    assert np.all(lit.rgba[..., :3] <= ea.rgba[..., :3] + 1e-15)
    assert (ea.rgba[..., :3] - lit.rgba[..., :3]).max() > 1e-3
    assert np.array_equal(lit.rgba[..., 3], ea.rgba[..., 3])  # same opacity, bitwise


# --- shading ---------------------------------------------------------------------------------------
def test_phong_flat_field_gets_ambient_plus_diffuse():
    sc = scenes.slab(shape=(12, 12, 12), density=0.2)
    cam = wv.Camera.orbit(sc.volume, azimuth=10.0, elevation=10.0, width=12, height=12)
    phong = wv.Phong(ambient=0.25, diffuse=0.5, specular=0.8)
    plain = reference.render_arrays(sc.volume, sc.tf, cam)
    lit = reference.render_arrays(sc.volume, sc.tf, cam, shading=phong)
    # A constant field has zero gradient: every sample gets c (k_a + k_d) and no highlight (1e-12).
    assert np.abs(lit.rgba[..., :3] - 0.75 * plain.rgba[..., :3]).max() < 1e-12


def test_phong_gradient_schemes_on_linear_field():
    n = 12
    z = np.broadcast_to(np.arange(n, dtype=float)[:, None, None], (n, n, n))
    vol = wv.Volume(z, spacing=(1.0, 1.0, 0.5))
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.2), (11.0, 1, 1, 1, 0.2)])
    cam = scenes.orthographic_axis_camera(vol, "z", width=4, height=4)  # central pixels only
    phong = wv.Phong(ambient=0.1, diffuse=0.6, specular=0.3, shininess=8.0)
    for scheme in ("central", "forward"):
        rgba, _ = reference.integrate_ray(vol, tf, (5.5, 5.5, 20.0), (0.0, 0.0, -1.0), cam=cam,
                                          shading=phong, gradient=scheme, step=0.25)
        plain, _ = reference.integrate_ray(vol, tf, (5.5, 5.5, 20.0), (0.0, 0.0, -1.0), step=0.25)
        # Normal = +z, headlight and eye along it: n.l = n.h = 1 except in the outermost half
        # voxel where the clamped difference halves |g| (still along z): c (k_a + k_d) + k_s
        # premultiplied per segment -> C = 0.7 C_plain + 0.3 A (1e-12).
        assert np.abs(rgba[:3] - (0.7 * plain[:3] + 0.3 * plain[3])).max() < 1e-12


# --- helpers and API -------------------------------------------------------------------------------
def test_integrate_ray_matches_render_pixel():
    sc = _blob()
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=8, height=8)
    img = reference.render_arrays(sc.volume, sc.tf, cam, step=0.6)
    o, d = cam.rays()
    rgba, extra = reference.integrate_ray(sc.volume, sc.tf, o[3, 5], d[3, 5], step=0.6)
    assert np.array_equal(rgba, img.rgba[3, 5])  # the same code path: bitwise
    assert extra["hit"] and extra["segments"] > 0 and extra["t_out"] > extra["t_in"]


def test_render_returns_image():
    sc = _blob()
    cam = wv.Camera.orbit(sc.volume, width=8, height=6)
    img = reference.render(sc.volume, sc.tf, cam, model="mip")
    assert isinstance(img, wv.Image) and img.rgba.dtype == np.float32 and img.rgba.shape == (6, 8, 4)
    assert img.scalar.shape == (6, 8) and img.depth is None
    assert img.info["method"] == "reference" and img.info["options"]["step"] == 0.5
    iso = reference.render(sc.volume, sc.tf, cam, model="isosurface", level=0.5)
    assert iso.depth.shape == (6, 8) and iso.scalar is None


def test_converged_reports_error_estimate():
    sc = _blob()
    cam = wv.Camera.orbit(sc.volume, azimuth=30.0, elevation=20.0, width=8, height=8)
    img = reference.converged(sc.volume, sc.tf, cam, step=2.0, tolerance=1e-4)
    info = img.info
    assert info["converged"] and info["changes"][-1] < 1e-4
    assert info["steps"] == [2.0 / 2 ** k for k in range(len(info["steps"]))]
    finer = reference.render_arrays(sc.volume, sc.tf, cam, step=info["steps"][-1] / 8)
    # The Richardson estimate bounds the true remaining error within a factor 10 (float32 image: +1e-6).
    assert metrics.max_abs(img, finer.rgba) <= 10 * info["error_estimate"] + 1e-6


def test_segments_partition():
    a, e = reference.segments(0.3, 4.1, 1.0)
    assert np.allclose(a, [0.3, 1.0, 2.0, 3.0, 4.0]) and np.allclose(e, [1.0, 2.0, 3.0, 4.0, 4.1])
    assert np.all(a[1:] == e[:-1])  # contiguous, bitwise


def test_ray_box_parallel_rays_on_faces_hit():
    t_in, t_out, hit = reference.ray_box((0, 0, 0), (1, 1, 1), [[0.0, 1.0, 5.0], [1.0 + 1e-12, 0.5, 5.0]],
                                         [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    assert hit.tolist() == [True, False]  # inclusive faces for parallel rays
    assert (t_in[0], t_out[0]) == (4.0, 5.0)


@pytest.mark.parametrize("kw, exc", [
    (dict(model="xray"), ValueError), (dict(step=0.0), ValueError), (dict(step="1"), TypeError),
    (dict(interpolation="cubic"), ValueError), (dict(classification="preintegrated", model="mip"), ValueError),
    (dict(classification="pre", model="isosurface", level=0.1), ValueError),
    (dict(model="isosurface"), ValueError), (dict(level=0.3), ValueError),
    (dict(early_termination=0.0), ValueError), (dict(early_termination=1.5), ValueError),
    (dict(early_termination=0.9, compositing="back_to_front"), ValueError),
    (dict(early_termination=0.9, model="mip"), ValueError), (dict(shading="phong"), TypeError),
    (dict(shading=wv.Phong(), model="absorption"), ValueError), (dict(light_direction=(0, 0, 1)), ValueError),
    (dict(ambient=0.2), ValueError), (dict(model="scattering", light_direction=(0, 0, 0)), ValueError),
    (dict(model="scattering", shadow_step=-1.0), ValueError), (dict(preintegration_table_size=1), ValueError),
    (dict(classification="preintegrated", model="emission"), ValueError), (dict(gradient="sobel"), ValueError),
])
def test_bad_options_raise(kw, exc):
    sc = scenes.slab(shape=(4, 4, 4))
    cam = wv.Camera.orbit(sc.volume, width=4, height=4)
    with pytest.raises(exc):
        reference.render(sc.volume, sc.tf, cam, **kw)


def test_bad_arguments_raise():
    sc = scenes.slab(shape=(4, 4, 4))
    cam = wv.Camera.orbit(sc.volume, width=4, height=4)
    with pytest.raises(TypeError):
        reference.render(np.zeros((4, 4, 4)), sc.tf, cam)
    with pytest.raises(TypeError):
        reference.render(sc.volume, [(0, 1, 1, 1, 1)], cam)
    with pytest.raises(TypeError):
        reference.render(sc.volume, sc.tf, "camera")
    with pytest.raises(TypeError, match="valid: model, step"):  # unknown options list the valid ones
        reference.render(sc.volume, sc.tf, cam, steps=1.0)
    with pytest.raises(TypeError):
        reference.integrate_ray(sc.volume, sc.tf, (0, 0, 5), (0, 0, -1), steps=1.0)
    with pytest.raises(ValueError):
        reference.integrate_ray(sc.volume, sc.tf, (0, 0, 5), (0, 0, 0))
    with pytest.raises(ValueError):  # scattering without a camera needs a light
        reference.integrate_ray(sc.volume, sc.tf, (1, 1, 5), (0, 0, -1), model="scattering")
    with pytest.raises(ValueError):
        reference.preintegration_table(sc.tf, 1.0, (1.0, 1.0))
    with pytest.raises(ValueError):
        scenes.orthographic_axis_camera(wv.Volume(np.zeros((4, 4, 4)), spacing=(1, 2, 1)), "z")


# --- scenes ----------------------------------------------------------------------------------------
def test_gaussian_tf_is_linear_in_kappa():
    sc = scenes.gaussian_blob(shape=(8, 8, 8), sigma=2.0, k=0.7)
    s = np.linspace(0.0, 1.0, 10_001)
    err = sc.params["k"] * s - sc.tf.extinction(s)
    # Linear opacity interpolation of 1 - exp(-k u s) lies below it: 0 <= k s - kappa_TF <= bound.
    assert err.min() >= -1e-15 and err.max() <= sc.params["kappa_error_bound"]


def test_marschner_lobb_signal():
    sc = scenes.marschner_lobb(n=17)
    vol = sc.volume
    assert vol.shape == (17, 17, 17) and np.allclose(vol.bounds, [[-1, -1, -1], [1, 1, 1]])
    f = sc.params["field"]
    assert 0.0 <= vol.data.min() and vol.data.max() <= 1.0  # the signal lies in [0, 1]
    # data[k, j, i] is the sample at (x_i, y_j, z_k): spot-check (1e-15, same formula)
    x, y, z = vol.index_to_world((3, 5, 11))
    assert abs(vol.data[11, 5, 3] - f(x, y, z)) < 1e-15
    assert abs(f(0.0, 0.0, 0.0) - (1.0 + 0.25 * (1.0 + math.cos(12 * math.pi))) / 2.5) < 1e-15
    with pytest.raises(NotImplementedError):
        sc.exact(wv.Camera.orbit(vol, width=4, height=4))
