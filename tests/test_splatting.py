"""Splatting (Westover 1990, EWA footprints) against closed forms, numpy quadrature and the ray caster.

Each test names its reference and tolerance. Sizes are tiny (volumes <= 16^3, images <= 36^2).
"""

import math

import numpy as np
import pytest
import warp as wp
from scipy import integrate

import warpvol as wv
from warpvol.analysis import metrics, scenes
from warpvol.renderers import splatting
from warpvol.renderers import splatting_footprint as fp
from warpvol.renderers import splatting_sum_kernel as sum_kernel

COLOR = np.array([1.0, 0.5, 0.25])


def flat_tf(a=0.3, unit_distance=1.0):
    return wv.TransferFunction([(0.0, *COLOR, a), (2.0, *COLOR, a)], unit_distance=unit_distance)


def blob(shape=(16, 16, 16), **kw):
    sc = scenes.gaussian_blob(shape=shape, tf_points=257, **kw)
    return sc.volume, sc.tf


def chords(vol, cam):
    _, _, t_in, t_out, hit = scenes.clip_rays(vol, cam)
    return np.where(hit, t_out - t_in, 0.0)


def interior(vol, cam, radius=2.0):
    """Pixels whose ray stays farther than the kernel radius (``radius`` voxels along each axis)
    from the box's side faces."""
    margin = radius * vol.spacing
    o, d = cam.rays()
    lo, hi = vol.bounds
    fwd = np.abs(cam.direction)
    side = fwd < 0.5  # axes across the view
    inside = np.ones(o.shape[:2], bool)
    for a in np.nonzero(side)[0]:
        inside &= (o[..., a] > lo[a] + margin[a]) & (o[..., a] < hi[a] - margin[a])
    return inside


def test_registered():
    assert "splatting" in wv.methods()


# --- the footprint table --------------------------------------------------------------------------

@pytest.mark.parametrize("radius", [1.0, 2.0, 3.0])
def test_kernel_normalisation_and_footprint_table(radius):
    """References: scipy quadrature of the truncated Gaussian (unit volume, rel 1e-9) and of its line
    integral at three offsets (abs 2e-4 of the peak: 256-node midpoint rule in float32); the table
    integrates to 1 over the kernel plane (bilinear cells, within 1 %)."""
    sigma = radius / 3.0
    norm = splatting.kernel_normalisation(radius, sigma)
    floor_value = math.exp(-radius ** 2 / (2 * sigma ** 2))

    def h(r):
        return norm * (math.exp(-r * r / (2 * sigma ** 2)) - floor_value) if r < radius else 0.0

    volume, _ = integrate.quad(lambda r: 4 * math.pi * r * r * h(r), 0.0, radius, epsabs=1e-13)
    assert abs(volume - 1.0) < 1e-9

    size = 65
    img = wv.render(wv.Volume(np.ones((4, 4, 4), np.float32)), flat_tf(),
                    wv.Camera((1.5, 1.5, 20.0), (1.5, 1.5, 1.5), view_up=(0, 1, 0), parallel_projection=True,
                              width=4, height=4), method="splatting", kernel_radius=radius,
                    footprint_table_size=size)
    table = img.info["footprint_table"]
    assert table.shape == (size, size)
    step = 2 * radius / (size - 1)
    peak = table[size // 2, size // 2]
    for i, j in [(32, 32), (32, 40), (20, 50)]:
        a, b = -radius + j * step, -radius + i * step
        rho = math.hypot(a, b)
        half = math.sqrt(max(radius ** 2 - rho ** 2, 0.0))
        exact, _ = integrate.quad(lambda z: h(math.sqrt(rho * rho + z * z)), -half, half, epsabs=1e-12)
        assert abs(table[i, j] - exact) < 2e-4 * peak
    assert abs(table.sum() * step * step - 1.0) < 0.01


wp.set_module_options({"enable_backward": False})


@wp.kernel
def _footprint_probe(radial: wp.array(dtype=float), scale: float, r2: float, k: float, norm: float,
                     floor_value: float, u: wp.array(dtype=float), table: wp.array(dtype=float),
                     exact: wp.array(dtype=float)):
    i = wp.tid()
    table[i] = fp.footprint_radial(radial, scale, radial.shape[0] - 2, u[i])
    exact[i] = fp.footprint_exact(r2, k, norm, floor_value, u[i])


@pytest.mark.parametrize("radius", [1.0, 2.0, 3.5])
def test_radial_footprint_closed_form_table_and_bound(radius):
    """References: scipy quadrature of h along the chord (the closed form g(u), abs 1e-10 of the
    peak); the radial table's nodes are g in float32 (rel 1.2e-7 of the peak: one rounding); the
    derived interpolation bound holds and is tight on 2e5 points (measured <= bound <= 1.05 x
    measured) at 64 and 1024 nodes; it does not depend on R (sigma = R / 3; rel 1e-9); the kernel's
    float32 lookup is within img.info["footprint_error_bound"] of g (float64, at the same u) and its
    float32 closed form within ROUNDING_ALLOWANCE; the footprint integrates to 1 over the kernel
    plane (pi int g du, trapezoid on 4001 nodes, 1e-5)."""
    sigma = radius / 3.0
    norm = fp.kernel_normalisation(radius, sigma)
    floor_value = math.exp(-radius ** 2 / (2 * sigma ** 2))
    peak = float(fp.line_integral(0.0, radius))
    for u in (0.0, 0.3 * radius ** 2, 0.9 * radius ** 2, 0.999 * radius ** 2):
        half = math.sqrt(radius ** 2 - u)
        exact, _ = integrate.quad(lambda z: norm * (math.exp(-(u + z * z) / (2 * sigma ** 2)) - floor_value),
                                  -half, half, epsabs=1e-14, epsrel=1e-13)
        assert abs(float(fp.line_integral(u, radius)) - exact) < 1e-10 * peak
    assert fp.line_integral(radius ** 2, radius) == 0.0

    img = wv.render(wv.Volume(np.ones((4, 4, 4), np.float32)), flat_tf(),
                    wv.Camera((1.5, 1.5, 20.0), (1.5, 1.5, 1.5), view_up=(0, 1, 0), parallel_projection=True,
                              width=4, height=4), method="splatting", kernel_radius=radius)
    n = fp.RADIAL_TABLE_SIZE
    nodes = fp.line_integral(np.arange(n) * radius ** 2 / (n - 1), radius)
    assert img.info["footprint"] == "table" and img.info["footprint_radial"].shape == (n,)
    assert np.abs(img.info["footprint_radial"] - nodes).max() < 1.2e-7 * peak
    bound = fp.table_error_bound(radius, n)
    assert img.info["footprint_error_bound"] == pytest.approx(bound + fp.ROUNDING_ALLOWANCE, rel=1e-12)
    assert img.info["footprint_error_bound"] < 1e-5
    u = np.random.default_rng(1).uniform(0.0, radius ** 2, 200000)
    u[:200] = np.linspace(0.0, radius ** 2 / (n - 1), 200)  # the first cell, where the bound is set
    for size in (64, n):
        h = radius ** 2 / (size - 1)
        table = fp.line_integral(np.arange(size) * h, radius)
        x = u / h
        i = np.minimum(x.astype(int), size - 2)
        lin = table[i] + (x - i) * (table[i + 1] - table[i])
        measured = np.abs(lin - fp.line_integral(u, radius)).max() / peak
        b = fp.table_error_bound(radius, size)
        assert measured <= b <= 1.05 * measured
        assert b == pytest.approx(fp.table_error_bound(2.0, size), rel=1e-9)
    # The Warp functions at float32 u: the table within its bound, the closed form within the rounding allowance
    u32 = np.concatenate([u, np.linspace(0.0, radius ** 2, 20001)[:-1]]).astype(np.float32)
    out = [wp.empty(len(u32), dtype=float, device="cpu") for _ in range(2)]
    k, norm_k, floor_k = fp.constants(radius)
    wp.launch(_footprint_probe, dim=len(u32), device="cpu",
              inputs=[wp.array(img.info["footprint_radial"], dtype=float, device="cpu"),
                      float((n - 1) / radius ** 2), float(radius ** 2), k, norm_k, floor_k,
                      wp.array(u32, dtype=float, device="cpu"), out[0], out[1]])
    ref = fp.line_integral(u32.astype(np.float64), radius)
    assert np.abs(out[0].numpy() - ref).max() <= img.info["footprint_error_bound"] * peak
    assert np.abs(out[1].numpy() - ref).max() <= fp.ROUNDING_ALLOWANCE * peak
    uu = np.linspace(0.0, radius ** 2, 4001)
    g = fp.line_integral(uu, radius)
    assert abs(math.pi * np.sum((g[1:] + g[:-1]) / 2) * (uu[1] - uu[0]) - 1.0) < 1e-5


def _ray_coverage(vol, cam, radius):
    """Per pixel ``sum_v w_v / |q|`` over the voxels within ``R (1 + 1e-3)`` (index space) of the pixel
    ray (a superset of those whose footprint the pixel takes), ``w_v`` the face weights, ``q`` the
    index-space direction of the unit world ray, and NaN voxels left out (float64)."""
    o, d = cam.rays()
    o, q = o / vol.spacing, d / vol.spacing
    qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
    ok = np.isfinite(vol.data)
    k, j, i = np.nonzero(ok)
    p = np.stack([i, j, k], axis=1).astype(np.float64) + vol.origin / vol.spacing
    w = np.ones(len(i))
    for idx, n in zip((i, j, k), vol.dimensions):
        w *= np.where((idx == 0) | (idx == n - 1), 0.5, 1.0)
    out = np.zeros(o.shape[:2])
    for r in range(o.shape[0]):
        rel = p[None, :, :] - o[r][:, None, :]
        dist2 = np.sum(np.cross(rel, qn[r][:, None, :]) ** 2, axis=-1)
        out[r] = (dist2 < (radius * (1 + 1e-3)) ** 2) @ w / np.linalg.norm(q[r], axis=-1)
    return out


@pytest.mark.parametrize("parallel, mode", [(True, "sheet_buffer"), (False, "sheet_buffer"), (False, "per_splat")])
def test_table_footprint_within_its_bound_of_the_exact_one(parallel, mode):
    """Reference: footprint="exact" (the closed form per pixel) of the same scene. Every footprint
    differs by at most delta g(0) (delta = img.info["footprint_error_bound"] at the same float32 u,
    plus "footprint_difference_bound" for the forward-difference u of the sheet-sum kernel),
    so with one extinction kappa and one colour the optical depth of a pixel, and so its alpha and
    premultiplied colour (1 - exp is 1-Lipschitz; colour = c alpha), differ by at most
    delta g(0) kappa sum_v w_v / |q| over the voxels near the ray (_ray_coverage), plus 2e-6 of
    float32 rounding in the two renders. NaN voxels and anisotropic spacing make the coverage vary."""
    data = np.random.default_rng(3).uniform(0.0, 2.0, (10, 12, 11)).astype(np.float32)
    data[:, :4, :3] = np.nan
    vol = wv.Volume(data, spacing=(1.0, 1.3, 0.8), origin=(0.5, -2.0, 1.0))
    tf = flat_tf(0.3)
    kappa = -math.log(0.7)  # flat_tf: opacity 0.3 per unit distance 1
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=20, height=18, parallel_projection=parallel)
    table = wv.render(vol, tf, cam, method="splatting", splat_mode=mode, threads=2)
    exact = wv.render(vol, tf, cam, method="splatting", splat_mode=mode, footprint="exact", threads=2)
    assert exact.info["footprint"] == "exact" and exact.alpha.max() > 0.5
    delta = table.info["footprint_error_bound"] + (table.info["footprint_difference_bound"] or 0.0)  # None: per pixel
    bound = delta * float(fp.line_integral(0.0, 2.0)) * kappa * _ray_coverage(vol, cam, 2.0) + 2e-6
    diff = np.abs(table.rgba.astype(np.float64) - exact.rgba)
    assert np.all(diff <= bound[..., None])
    assert diff.max() > 0  # the two evaluations are different code paths


@pytest.mark.parametrize("footprint", ["exact", "bilinear"])
def test_thread_count_bit_identical_other_footprints(footprint):
    """Reference: the 1-thread image of footprint="exact" / "bilinear"; 2 threads bit-identical."""
    vol, tf = blob((12, 14, 10))
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=22, height=18)
    one = wv.render(vol, tf, cam, method="splatting", footprint=footprint, threads=1)
    assert np.array_equal(one.rgba, wv.render(vol, tf, cam, method="splatting", footprint=footprint, threads=2).rgba)


# --- homogeneous slab ---------------------------------------------------------------------------------

@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("model", ["emission_absorption", "absorption"])
def test_slab_axis_view_matches_closed_form(axis, model):
    """Reference 1 - exp(-kappa L) with L the chord through the box of voxel centres; tolerance 2 %
    relative on pixels farther than the kernel radius from the side faces (observed ~5e-4: the
    face voxels' half weights make the lattice of kernels end at the box)."""
    vol = wv.Volume(np.ones((12, 14, 16), np.float32), spacing=(0.8, 0.8, 0.8))
    cam = scenes.orthographic_axis_camera(vol, axis, width=20, height=20)
    img = wv.render(vol, flat_tf(), cam, method="splatting", model=model)
    alpha = 1 - np.exp(np.log(0.7) * chords(vol, cam))
    inner = interior(vol, cam)
    assert inner.sum() > 40
    np.testing.assert_allclose(img.alpha[inner], alpha[inner], rtol=0.02)
    expect_color = COLOR * alpha[inner][:, None] if model == "emission_absorption" else 0.0
    np.testing.assert_allclose(img.color[inner], np.broadcast_to(expect_color, img.color[inner].shape),
                               rtol=0.02, atol=1e-7)
    assert img.info["principal_axis"] == "xyz".index(axis)


def test_slab_anisotropic_spacing_and_unit_distance():
    """EWA ellipsoids: spacing (0.5, 0.5, 2.0) seen along z and along x, unit_distance 2.5; reference
    the closed form, 2 % relative on interior pixels."""
    vol = wv.Volume(np.ones((8, 10, 10), np.float32), spacing=(0.5, 0.5, 2.0))
    tf = flat_tf(0.6, unit_distance=2.5)
    for view, up in (((0.0, 0.0, 1.0), (0, 1, 0)), ((1.0, 0.0, 0.0), (0, 0, 1))):
        cam = wv.Camera(vol.center + 40.0 * np.array(view), vol.center, view_up=up, parallel_projection=True,
                        parallel_scale=0.6 * vol.diagonal, width=24, height=24)
        img = wv.render(vol, tf, cam, method="splatting", model="absorption")
        alpha = 1 - np.exp(np.log(1 - 0.6) / 2.5 * chords(vol, cam))
        inner = interior(vol, cam)
        assert inner.sum() > 10
        np.testing.assert_allclose(img.alpha[inner], alpha[inner], rtol=0.02)


def test_perspective_slab():
    """Perspective: every pixel integrates along its own ray; reference 1 - exp(-kappa L) from the exact
    chords, 2 % relative on interior pixels."""
    vol = wv.Volume(np.ones((12, 12, 12), np.float32))
    cam = wv.Camera(vol.center + np.array([0.0, 0.0, 40.0]), vol.center, view_up=(0, 1, 0), view_angle=20.0,
                    width=24, height=24)
    img = wv.render(vol, flat_tf(0.1), cam, method="splatting")
    L = chords(vol, cam)
    alpha = 1 - np.exp(np.log(0.9) * L)
    o, d = cam.rays()
    # rays that enter and leave through the z faces, away from the side faces
    t_front = (vol.bounds[1][2] - o[..., 2]) / d[..., 2]
    t_back = (vol.bounds[0][2] - o[..., 2]) / d[..., 2]
    ok = np.ones(L.shape, bool)
    for t in (t_front, t_back):
        x = o + t[..., None] * d
        ok &= np.all((x[..., :2] > vol.bounds[0][:2] + 2.5) & (x[..., :2] < vol.bounds[1][:2] - 2.5), axis=-1)
    assert ok.sum() > 20
    np.testing.assert_allclose(img.alpha[ok], alpha[ok], rtol=0.02)
    too_close = wv.Camera(vol.center + np.array([0.0, 0.0, 7.0]), vol.center, view_up=(0, 1, 0), width=8, height=8)
    with pytest.raises(ValueError, match="kernel radii"):
        wv.render(vol, flat_tf(), too_close, method="splatting")


# --- against the ray caster ---------------------------------------------------------------------------

@pytest.mark.parametrize("az, el, parallel, tol", [(0.0, 0.0, True, 0.03), (30.0, 20.0, True, 0.05),
                                                   (30.0, 20.0, False, 0.05)])
@pytest.mark.parametrize("mode", splatting.SPLAT_MODES)
def test_blob_vs_raycast(az, el, parallel, tol, mode):
    """Reference: raycast step 0.1 voxel on a smooth Gaussian blob; RMSE of premultiplied RGBA < 0.03
    on axis and < 0.05 at 30 deg (observed ~0.002 for both splat modes)."""
    vol, tf = blob()
    cam = wv.Camera.orbit(vol, azimuth=az, elevation=el, width=24, height=24, parallel_projection=parallel,
                          view_angle=40.0)
    sp = wv.render(vol, tf, cam, method="splatting", splat_mode=mode)
    rc = wv.render(vol, tf, cam, method="raycast", step=0.1)
    assert rc.alpha.max() > 0.5
    assert metrics.rmse(sp.rgba, rc.rgba) < tol


@pytest.mark.parametrize("model", ["mip", "minip"])
def test_projections_vs_raycast(model):
    """Reference: raycast MIP / MinIP, step 0.1; RMSE of RGBA < 0.03 (the sheet's Gaussian
    reconstruction lowers the blob's peak by a few per cent); NaN scalar exactly where rays miss."""
    vol, tf = blob()
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=24, height=24, parallel_projection=True, zoom=0.7)
    sp = wv.render(vol, tf, cam, method="splatting", model=model)
    rc = wv.render(vol, tf, cam, method="raycast", model=model, step=0.1)
    assert metrics.rmse(sp.rgba, rc.rgba) < 0.03
    both = np.isfinite(sp.scalar) & np.isfinite(rc.scalar)
    assert np.nanmax(np.abs(sp.scalar[both] - rc.scalar[both])) < 0.1
    assert np.isnan(sp.scalar[0, 0]) and np.isnan(rc.scalar[0, 0])
    assert np.all(sp.alpha[np.isnan(sp.scalar)] == 0)


# --- the known failure: a kernel too small to sum to one --------------------------------------------

def lattice_sum(radius, offsets):
    """Numpy reference: sum over the integer lattice of the footprint (line integral of the truncated
    Gaussian) at the given in-plane offsets, by scipy quadrature."""
    sigma = radius / 3.0
    norm = splatting.kernel_normalisation(radius, sigma)
    floor_value = math.exp(-radius ** 2 / (2 * sigma ** 2))

    def foot(rho):
        if rho >= radius:
            return 0.0
        half = math.sqrt(radius ** 2 - rho ** 2)
        return 2 * integrate.quad(lambda z: norm * (math.exp(-(rho * rho + z * z) / (2 * sigma ** 2)) - floor_value),
                                  0.0, half)[0]

    n = int(math.ceil(radius)) + 1
    out = []
    for du, dv in offsets:
        out.append(sum(foot(math.hypot(du - i, dv - j)) for i in range(-n, n + 1) for j in range(-n, n + 1)))
    return np.array(out)


def test_known_failure_small_kernel_ripple():
    """A kernel of radius 1 voxel (sigma 1/3) no longer forms a partition of unity: a homogeneous slab
    seen along z shows optical depth rippling with the voxel lattice. Reference: the numpy lattice sum
    of the footprint at each pixel's offset from the voxel lattice, which predicts the ratio
    tau / (kappa L) per pixel; matched within 2 %. The default radius 2 stays within 0.5 % of 1."""
    vol = wv.Volume(np.ones((6, 12, 12), np.float32))
    cam = wv.Camera((5.5, 5.5, 30.0), (5.5, 5.5, 2.5), view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=1.5, width=9, height=9)  # 1/3-voxel pixels over the centre
    tau_exact = -np.log(1 - 0.1) * 5.0
    o, _ = cam.rays()
    offsets = [(x % 1.0, y % 1.0) for x, y in zip(o[..., 0].ravel(), o[..., 1].ravel())]
    for radius, spread_bound in [(1.0, None), (2.0, 0.005)]:
        img = wv.render(vol, flat_tf(0.1), cam, method="splatting", model="absorption", kernel_radius=radius,
                        footprint_table_size=129)
        ratio = -np.log(1 - img.alpha) / tau_exact
        predicted = lattice_sum(radius, offsets).reshape(ratio.shape)
        np.testing.assert_allclose(ratio, predicted, rtol=0.02)
        if spread_bound is None:
            assert ratio.max() - ratio.min() > 0.2  # the failure is large: > 20 % ripple
        else:
            assert np.abs(ratio - 1).max() < spread_bound


# --- compositing variants, bounds, threads, NaN -------------------------------------------------------

def test_per_splat_equals_sheet_buffer_for_absorption():
    """Derivation: absorption multiplies transmittances, prod exp(-tau_v) = exp(-sum tau_v), so
    compositing every splat equals summing the sheet (float32 rounding, 1e-5); with colour the two
    differ (colour is blended in voxel order) but both track the ray caster (previous test)."""
    vol, tf = blob((12, 12, 12))
    cam = wv.Camera.orbit(vol, azimuth=25.0, elevation=15.0, width=20, height=20, parallel_projection=True)
    a = wv.render(vol, tf, cam, method="splatting", model="absorption", splat_mode="sheet_buffer")
    b = wv.render(vol, tf, cam, method="splatting", model="absorption", splat_mode="per_splat")
    assert metrics.max_abs(a.rgba, b.rgba) < 1e-5
    assert a.alpha.max() > 0.3


def test_front_to_back_equals_back_to_front_and_termination_bound():
    """Reference: back to front. Front to back is the same "over" in the other order (1e-5); early
    termination at 0.9 leaves an alpha error of at most 1 - 0.9 and skips work."""
    vol, tf = blob((12, 12, 12), k=3.0)
    cam = wv.Camera.orbit(vol, azimuth=10.0, elevation=10.0, width=20, height=20, parallel_projection=True)
    b2f = wv.render(vol, tf, cam, method="splatting")
    f2b = wv.render(vol, tf, cam, method="splatting", compositing="front_to_back")
    assert metrics.max_abs(b2f.rgba, f2b.rgba) < 1e-5
    et = wv.render(vol, tf, cam, method="splatting", compositing="front_to_back", early_termination=0.9)
    assert b2f.alpha.max() > 0.95
    assert np.all(b2f.alpha - et.alpha <= 0.1 + 1e-6)
    assert et.info["samples"] < f2b.info["samples"]
    assert et.info["early_termination_alpha_bound"] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="front_to_back"):
        wv.render(vol, tf, cam, method="splatting", early_termination=0.9)


@pytest.mark.parametrize("parallel", [True, False])
@pytest.mark.parametrize("model", ["emission_absorption", "mip"])
def test_thread_count_bit_identical(parallel, model):
    """Reference: the 1-thread image; 2 and 3 threads must be bit-identical (bands own their rows)."""
    vol, tf = blob((12, 14, 10))
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=22, height=18, parallel_projection=parallel)
    one = wv.render(vol, tf, cam, method="splatting", model=model, threads=1)
    for t in (2, 3):
        other = wv.render(vol, tf, cam, method="splatting", model=model, threads=t)
        assert np.array_equal(one.rgba, other.rgba)


@pytest.mark.parametrize("model", ["emission_absorption", "mip", "minip"])
def test_nan_voxels_are_no_material(model):
    """NaN voxels throw nothing. Reference for emission-absorption: the same volume with those voxels
    replaced by a value of zero TF opacity (bit-identical: the same splats are thrown). All models:
    finite output, alpha in [0, 1]."""
    vol, tf = blob((10, 10, 10))
    data = vol.data.copy()
    data[:, :, :4] = np.nan
    nan_vol = wv.Volume(data, spacing=vol.spacing, origin=vol.origin)
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=16, height=16, parallel_projection=True)
    img = wv.render(nan_vol, tf, cam, method="splatting", model=model)
    assert np.all(np.isfinite(img.rgba)) and img.alpha.min() >= 0 and img.alpha.max() <= 1
    if model == "emission_absorption":
        lowest = tf.points[0, 0]
        assert tf(lowest)[3] == 0
        filled = wv.Volume(np.where(np.isnan(data), lowest, data), spacing=vol.spacing, origin=vol.origin)
        ref = wv.render(filled, tf, cam, method="splatting", model=model)
        assert np.array_equal(img.rgba, ref.rgba)


def test_trace_and_info():
    """Reference: an orthographic view along -z with pixel size 1 voxel: voxel (i, j) projects to
    pixel centre (i + 0.5, H - j - 0.5) offset by the framing; splat_centers lists one centre per voxel
    with material (exact, 1e-4)."""
    vol = wv.Volume(np.ones((3, 4, 5), np.float32))
    cam = wv.Camera((2.0, 1.5, 20.0), (2.0, 1.5, 1.0), view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=4.0, width=8, height=8)
    img = wv.render(vol, flat_tf(), cam, method="splatting", trace=True)
    centers = img.info["splat_centers"]
    assert centers.shape == (60, 2)
    # voxel (0, 0, 0) at world (0, 0): 2 voxels left of and 1.5 below the image centre (4, 4)
    np.testing.assert_allclose(centers[0], [2.0, 5.5], atol=1e-4)
    assert img.info["sheets"] == 3 and img.info["principal_axis_name"] == "z"
    # every voxel of the 5x4x3 block has material and projects inside the image: 60 splats
    assert img.info["splats"] == 60
    assert img.info["footprints"] >= 60 and img.info["samples"] > img.info["footprints"]
    assert img.info["footprint_ellipse"].shape == (2, 2)


def test_bad_options():
    vol, tf = blob((6, 6, 6))
    cam = wv.Camera.orbit(vol, azimuth=0.0, elevation=0.0, width=8, height=8)
    with pytest.raises(ValueError, match="'splatting' does not support option 'step'; methods that do"):
        wv.render(vol, tf, cam, method="splatting", step=0.5)
    with pytest.raises(TypeError, match="valid:.*kernel_radius"):
        wv.render(vol, tf, cam, method="splatting", radius=0.5)
    with pytest.raises(ValueError, match="kernel_radius"):
        wv.render(vol, tf, cam, method="splatting", kernel_radius=0.1)
    with pytest.raises(ValueError, match="per_splat"):
        wv.render(vol, tf, cam, method="splatting", splat_mode="sorted")
    with pytest.raises(ValueError, match="unknown footprint 'gauss'; valid: bilinear, exact, table"):
        wv.render(vol, tf, cam, method="splatting", footprint="gauss")
    with pytest.raises(TypeError, match="footprint must be a string"):
        wv.render(vol, tf, cam, method="splatting", footprint=1)
    with pytest.raises(TypeError, match="footprint_table_size"):
        wv.render(vol, tf, cam, method="splatting", footprint_table_size=32.5)
    with pytest.raises(ValueError, match="not available"):
        wv.render(vol, tf, cam, method="splatting", model="emission")


def _anisotropic_blob():
    vol, tf = blob((14, 12, 10))
    return wv.Volume(vol.data, spacing=(1.0, 1.3, 0.8), origin=(0.5, -2.0, 1.0)), tf


@pytest.mark.parametrize("parallel, view_angle, zoom, radius, opts", [
    (True, 30.0, 1.0, 2.0, {}),
    (False, 30.0, 1.0, 2.0, {}),
    (False, 70.0, 1.0, 1.5, {"splat_mode": "per_splat"}),  # wide angle: strongly perspective footprints
    (True, 30.0, 1.3, 3.0, {"model": "mip"}),
    (False, 30.0, 1.0, 2.0, {"compositing": "front_to_back", "early_termination": 0.5}),
])
def test_footprint_spans_bit_identical_to_bounding_boxes(monkeypatch, parallel, view_angle, zoom, radius, opts):
    """Reference: every footprint evaluated on its whole bounding box (``EXACT_SPANS = False``, the
    previous loop). The row spans of the widened bounding conic (here for every footprint,
    ``SPAN_MIN_WIDTH = 0``) hold every pixel that passes the kernel's own ``a^2 + b^2 < R^2`` test,
    so the image must be bit-identical (tolerance 0), and they must evaluate fewer pixels (the box
    of an ellipse holds 4/pi times its area)."""
    monkeypatch.setattr(splatting, "SPAN_MIN_WIDTH", 0)
    vol, tf = _anisotropic_blob()
    kw = {} if parallel else {"view_angle": view_angle}
    cam = wv.Camera.orbit(vol, azimuth=37.0, elevation=23.0, width=24, height=21, zoom=zoom,
                          parallel_projection=parallel, **kw)
    spans = wv.render(vol, tf, cam, method="splatting", kernel_radius=radius, **opts)
    monkeypatch.setattr(splatting, "EXACT_SPANS", False)
    boxes = wv.render(vol, tf, cam, method="splatting", kernel_radius=radius, **opts)
    assert boxes.alpha.max() > 0.2
    assert np.array_equal(spans.rgba, boxes.rgba)
    if spans.scalar is not None:
        assert np.array_equal(spans.scalar, boxes.scalar, equal_nan=True)
    assert spans.info["samples"] < boxes.info["samples"]


def test_wide_footprints_take_spans_by_default(monkeypatch):
    """Reference: the bounding boxes. Footprints at least ``SPAN_MIN_WIDTH`` pixels wide (a kernel
    radius of 6 voxels on a 12^3 blob seen by 36 pixels) use spans by default: bit-identical
    (tolerance 0) with fewer evaluations."""
    vol, tf = blob((12, 12, 12))
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=35.0, width=36, height=36)
    spans = wv.render(vol, tf, cam, method="splatting", kernel_radius=6.0)
    monkeypatch.setattr(splatting, "EXACT_SPANS", False)
    boxes = wv.render(vol, tf, cam, method="splatting", kernel_radius=6.0)
    assert np.array_equal(spans.rgba, boxes.rgba)
    assert spans.info["samples"] < 0.9 * boxes.info["samples"]


@pytest.mark.parametrize("band", [1, 3, 40])
def test_band_height_does_not_change_the_image(monkeypatch, band):
    """Reference: the default 32-row bands. Each pixel takes the footprints of a sheet in the fixed
    voxel order whatever band holds it, so any band height is bit-identical (tolerance 0)."""
    vol, tf = _anisotropic_blob()
    cam = wv.Camera.orbit(vol, azimuth=-50.0, elevation=30.0, width=22, height=23)
    ref = wv.render(vol, tf, cam, method="splatting")
    monkeypatch.setattr(splatting, "BAND_ROWS", band)
    other = wv.render(vol, tf, cam, method="splatting")
    assert np.array_equal(ref.rgba, other.rgba)
    assert other.info["splats"] == ref.info["splats"]


def test_band_rows_keep_four_bands_a_thread():
    """Reference: ``band_rows``' rule, by hand: 64 rows, halved down to 16 while the image has fewer
    than 4 bands a thread (exact integers)."""
    assert splatting.band_rows(512, 1) == 64  # 8 bands
    assert splatting.band_rows(512, 2) == 64  # 8 bands, 4 a thread
    assert splatting.band_rows(512, 3) == 32  # 16 bands
    assert splatting.band_rows(256, 2) == 32  # 8 bands
    assert splatting.band_rows(36, 2) == 16  # 3 bands: never below MIN_BAND_ROWS
    assert splatting.band_rows(2000, 15) == 32  # 63 bands, 60 asked for
    assert splatting.band_rows(2000, 16) == 16  # 125 bands


@pytest.mark.parametrize("schedule", ["estimate", "reversed"])
def test_band_schedule_does_not_change_the_image(monkeypatch, schedule):
    """Reference: the 1-thread image (bands in image order, four a launch). At 2 threads every band is
    one tile, submitted heaviest first by ``splatting_bands.band_costs`` or, here, in any other order:
    a pixel's footprints are summed by its band's thread in the fixed voxel order, so the image is
    bit-identical (tolerance 0)."""
    from warpvol.renderers import splatting_bands
    vol, tf = _anisotropic_blob()
    cam = wv.Camera.orbit(vol, azimuth=-50.0, elevation=30.0, width=22, height=23)
    monkeypatch.setattr(splatting, "BAND_ROWS", 3)  # 8 bands
    one = wv.render(vol, tf, cam, method="splatting", threads=1)
    if schedule == "reversed":
        monkeypatch.setattr(splatting_bands, "band_order", lambda costs: np.arange(len(costs))[::-1].astype(np.int32))
    two = wv.render(vol, tf, cam, method="splatting", threads=2)
    assert two.info["tiles"] == 8
    assert np.array_equal(one.rgba, two.rgba)
    assert two.info["splats"] == one.info["splats"]


def test_band_cost_estimate_spreads_every_visible_voxel():
    """Reference: the visible voxels, counted in numpy. The estimate spreads each sheet row's run
    over the image rows its segment (widened by the footprint extent) covers, so with the whole
    volume inside the image the bands' estimates sum to the count (tolerance 1e-9 relative, float64
    sums); the order is a permutation with the heaviest band first."""
    from warpvol.renderers import splatting_bands
    vol, tf = _anisotropic_blob()
    cam = wv.Camera.orbit(vol, azimuth=-50.0, elevation=30.0, width=22, height=23, zoom=0.5)  # all inside
    img = wv.render(vol, tf, cam, method="splatting", threads=1)
    c = img.info["principal_axis"]
    col_axis, row_axis = [a for a in range(3) if a != c]
    runs = [v for k, v in vol._derived.items() if isinstance(k, tuple) and k[0] == "splat_runs"][-1][0].numpy()
    _, py, pw, _ = splatting._projection(vol, cam)
    ext = img.info["footprint_extent"][1]
    costs = splatting_bands.band_costs(runs, (c, row_axis, col_axis), py, pw, 3, cam.height, ext)
    visible = int(np.maximum(runs[..., 1] - runs[..., 0] + 1, 0).sum())
    assert visible == img.info["splats"] > 0
    assert costs.shape == (8,) and abs(costs.sum() - visible) <= 1e-9 * visible
    order = splatting_bands.band_order(costs)
    assert sorted(order) == list(range(8)) and costs[order[0]] == costs.max()


@pytest.mark.parametrize("gradient_tf", [False, True])
def test_packed_runs_equal_the_dense_classification(gradient_tf):
    """Reference: ``classification.classify_extinction_kernel`` over the whole volume (the dense
    16 B/voxel copy splatting used before). The packed runs must hold exactly its values (tolerance
    0) from each sheet row's first to last non-transparent voxel, every voxel outside the runs must
    be transparent there, and the packed store must be smaller than the dense one."""
    import warp as wp

    from warpvol import models
    from warpvol.kernels import classification
    from warpvol.renderers import scene_params

    vol, tf = blob((12, 11, 10))
    data = vol.data.copy()
    data[:, :2, :] = np.nan  # invalid voxels: no material
    vol = wv.Volume(data, spacing=vol.spacing)
    if gradient_tf:
        tf = wv.TransferFunction(tf.points, unit_distance=tf.unit_distance, gradient_opacity=[(0.0, 0.2), (0.05, 1.0)])
    cam = wv.Camera.orbit(vol, azimuth=70.0, elevation=10.0, width=12, height=12)
    img = wv.render(vol, tf, cam, method="splatting", threads=1)
    c = img.info["principal_axis"]
    col_axis, row_axis = [a for a in range(3) if a != c]
    sp = splatting._kernel_module.SplatParams()
    sp.model = models.code("emission_absorption")
    sp.axis_sheet, sp.axis_row, sp.axis_col = c, row_axis, col_axis
    sp.n_sheet, sp.n_row, sp.n_col = (vol.dimensions[a] for a in (c, row_axis, col_axis))
    runs, start, packed = splatting.classified_runs(wp, vol, tf, sp, "cpu", 1)  # the render's cached runs
    dense = scene_params.classified_volume(wp, vol, tf, "cpu", 1, kernel=classification.classify_extinction_kernel,
                                           name="test_dense").numpy()
    # dense[k, j, i] -> [sheet, row, col]
    order = [2 - c, 2 - row_axis, 2 - col_axis]
    dense = np.transpose(dense, order + [3])
    runs, start, packed = runs.numpy(), start.numpy(), packed.numpy()
    visible = 0
    for s in range(dense.shape[0]):
        for r in range(dense.shape[1]):
            first, last = runs[s, r]
            row = dense[s, r]
            if first > last:
                assert np.all(row[:, 3] <= 0)
                continue
            assert np.all(row[:first, 3] <= 0) and np.all(row[last + 1:, 3] <= 0)
            assert row[first, 3] > 0 and row[last, 3] > 0
            np.testing.assert_array_equal(packed[start[s, r]:start[s, r] + last - first + 1], row[first:last + 1])
            visible += last - first + 1
    assert visible == len(packed) < dense.shape[0] * dense.shape[1] * dense.shape[2]


# --- the default sheet sum's own kernel (splatting_sum_kernel) -------------------------------------

def _lean_cases():
    vol, tf = _anisotropic_blob()
    data = vol.data.copy()
    data[4, 5, 6] = np.nan  # no material
    holed = wv.Volume(data, spacing=vol.spacing, origin=vol.origin)
    small, small_tf = blob((12, 12, 12))
    graded = wv.TransferFunction(tf.points, unit_distance=tf.unit_distance, gradient_opacity=[(0.0, 0.2), (0.05, 1.0)])
    return {
        "perspective": (vol, tf, dict(azimuth=37.0, elevation=23.0, width=24, height=21), {}),
        "orthographic, NaN voxel, clip plane": (
            holed, tf, dict(azimuth=-60.0, elevation=-15.0, width=21, height=24, parallel_projection=True),
            {"clip_planes": [((7.0, 6.0, 5.0), (1.0, 0.3, 0.0))]}),
        "wide footprints (spans), front to back, absorption": (
            small, small_tf, dict(azimuth=20.0, elevation=35.0, width=36, height=36),
            {"kernel_radius": 6.0, "compositing": "front_to_back", "model": "absorption"}),
        "gradient TF, radius 1.3": (vol, graded, dict(azimuth=120.0, elevation=40.0, width=23, height=22),
                                    {"kernel_radius": 1.3}),
    }


@pytest.mark.parametrize("case", list(_lean_cases()))
def test_default_sheet_sum_kernel_bit_identical_to_the_general_kernel(monkeypatch, case):
    """Reference: the general ``splat_kernel`` (``LEAN_SUM = False``), whose default sheet-sum loop
    ``splat_sum_kernel`` with per-pixel ``u`` (``FORWARD_DIFFERENCES = False``) repeats term by term
    (per-voxel set-up, ``u``, the radial lookup without its clamps below ``lookup_limit``, the sheet
    sums). Image, ``samples``, ``footprints`` and ``splats`` must be equal (tolerance 0), also at 2
    threads."""
    vol, tf, view, opts = _lean_cases()[case]
    cam = wv.Camera.orbit(vol, **view)
    monkeypatch.setattr(splatting, "FORWARD_DIFFERENCES", False)  # per-pixel u, as splat_kernel
    lean = wv.render(vol, tf, cam, method="splatting", threads=1, **opts)
    lean2 = wv.render(vol, tf, cam, method="splatting", threads=2, **opts)
    assert lean.info["u_difference_bound"] is None
    monkeypatch.setattr(splatting, "LEAN_SUM", False)
    general = wv.render(vol, tf, cam, method="splatting", threads=1, **opts)
    assert lean.info["kernel"] == "splat_sum_kernel" and general.info["kernel"] == "splat_kernel"
    assert general.alpha.max() > 0.05  # a visible image
    assert np.array_equal(lean.rgba, general.rgba) and np.array_equal(lean2.rgba, general.rgba)
    for key in ("samples", "footprints", "splats"):
        assert lean.info[key] == general.info[key] > 0
    if case.startswith("wide"):
        assert max(lean.info["footprint_extent"]) >= splatting.SPAN_MIN_WIDTH / 2  # the spans path ran


def test_other_footprint_modes_keep_the_general_kernel():
    """The lean kernel serves only the default sheet sum: ``per_splat``, early termination,
    ``footprint="exact"`` / ``"bilinear"`` and the projections run ``splat_kernel``."""
    vol, tf = blob((8, 8, 8))
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=12, height=12)
    for opts in ({"splat_mode": "per_splat"}, {"compositing": "front_to_back", "early_termination": 0.9},
                 {"footprint": "exact"}, {"footprint": "bilinear"}, {"model": "mip"}):
        assert wv.render(vol, tf, cam, method="splatting", **opts).info["kernel"] == "splat_kernel"
    assert wv.render(vol, tf, cam, method="splatting").info["kernel"] == "splat_sum_kernel"


@pytest.mark.parametrize("radius", [0.5, 1.3, 2.0, 7.3])
def test_lookup_limit_makes_the_clamps_no_ops(radius):
    """Closed form of the float32 rounding: below ``u_max`` the cell coordinate ``fl(u * scale)`` stays
    under the last node ``n - 1`` (so ``int(x) <= n - 2`` and ``x - i < 1``: the clamps of
    ``footprint_radial`` change nothing), checked at ``u_max``'s float32 predecessor; ``u_max <= R^2``;
    a table whose scale reaches the last node before ``R^2`` gets the limit ``t`` where that happens
    when its last node is 0, and None (the general kernel) when it is not. The pairs are the nodes."""
    from warpvol.renderers import splatting_sum_kernel as sk

    n = fp.RADIAL_TABLE_SIZE
    nodes = fp.line_integral(np.arange(n) * (radius * radius / (n - 1)), radius).astype(np.float32)
    assert nodes[-1] == 0.0
    r2 = np.float32(radius) * np.float32(radius)
    scale = (n - 1) / (radius * radius)
    u_max = np.float32(sk.lookup_limit(radius, scale, nodes))
    assert u_max <= r2
    below = np.nextafter(u_max, np.float32(0.0))
    assert np.float32(below * np.float32(scale)) < np.float32(n - 1)
    steep = float(np.nextafter(np.nextafter(np.float32(scale), np.float32(np.inf)), np.float32(np.inf)))
    t = np.float32(sk.lookup_limit(radius, steep, nodes))
    assert t < r2 and np.float32(t * np.float32(steep)) >= n - 1
    assert np.float32(np.nextafter(t, np.float32(0.0)) * np.float32(steep)) < n - 1
    assert sk.lookup_limit(radius, steep, np.append(nodes[:-1], np.float32(1e-9))) is None
    pairs = sk.radial_pairs(wp, wp.array(nodes, dtype=float, device="cpu"), "cpu").numpy()
    assert np.array_equal(pairs[:, 0], nodes[:-1]) and np.array_equal(pairs[:, 1], nodes[1:])


# --- forward differences for u along a footprint row (splatting_sum_kernel) ---------------------------

def test_forward_difference_recurrence_within_its_bound():
    """Reference: ``u* = |v_0 + k a|^2 r_k`` in float64 from the float32 ``v_0``, ``a`` and ``r_k``.
    The kernel's float32 recurrence (emulated in numpy float32 in its order: ``D += d``, ``d += 2|a|^2``,
    ``u = D r``) stays within ``difference_error_bound`` (the module docstring's derivation) on 20000
    rows of 1 to 15 pixels, among them rows that pass near the centre (``|v_0 + k a|`` near 0,
    cancellation) and rows of nearly constant ``v``; the bound is not vacuous: the largest error
    reaches over 1 % of it (0.079 measured; the derivation's worst case adds every rounding with one
    sign)."""
    from warpvol.renderers import splatting_sum_kernel as sk

    f32 = np.float32
    rng = np.random.default_rng(11)
    rows = 20000
    n = rng.integers(1, 16, rows)
    a = rng.normal(size=(rows, 3)) * rng.choice([1e-3, 0.3, 1.0, 3.0], (rows, 1))
    centre = rng.normal(size=(rows, 3)) * rng.choice([1e-4, 0.5, 2.0], (rows, 1))
    v0 = (centre - a * rng.uniform(0, n)[:, None]).astype(f32)  # the row passes near `centre`
    a = a.astype(f32)
    r = (rng.uniform(0.5, 2.0, (rows, 1)) * (1.0 + 1e-3 * rng.normal(size=(rows, 16)))).astype(f32)

    def dot(x, y):
        return (x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1]) + x[:, 2] * y[:, 2]  # float32, left to right

    aa2 = f32(2.0) * dot(a, a)
    dsq = dot(v0, v0)
    dsq0 = dsq.copy()
    d1 = f32(2.0) * dot(v0, a) + dot(a, a)
    u = np.zeros((rows, 15))
    dsq_end = np.zeros(rows, f32)
    for k in range(16):
        dsq_end[n == k] = dsq[n == k]  # one step past the row's last pixel
        if k < 15:
            u[:, k] = dsq * r[:, k]
            dsq = dsq + d1
            d1 = d1 + aa2
    assert dsq.dtype == d1.dtype == np.float32
    k = np.arange(15)
    exact = np.sum((v0.astype(np.float64)[:, None, :] + k[None, :, None] * a.astype(np.float64)[:, None, :]) ** 2,
                   axis=2) * r[:, :15]
    inside = k[None, :] < n[:, None]
    r_high = np.where(inside, r[:, :15], 0).max(axis=1)
    bound = np.array([sk.difference_error_bound(int(m), float(b), float(e), float(h))
                      for m, b, e, h in zip(n, dsq0, dsq_end, r_high)])
    err = np.where(inside, np.abs(u - exact), 0.0).max(axis=1)
    assert np.all(err <= bound)
    worst = float((err / bound).max())
    largest = float(err.max())
    assert largest > 0 and worst > 0.01  # measured 0.079


def test_footprint_recurrence_down_the_rows_within_its_bound():
    """Reference: ``u* = |v_0 + j b + k a|^2 r_jk`` in float64 from the float32 ``v_0``, ``a``, ``b``
    and ``r``. The kernel's float32 recurrences (emulated in numpy float32 in its order: each row's
    start ``D_j`` and column slope ``d_j`` down the box, ``D += E``, ``E += 2|b|^2``, ``d_j += 2 a.b``,
    then along the row as in the test above) stay within ``difference_error_bound(n, M, M, r, rows=m)``
    (``M`` the largest row start or end of the recurrence; the module docstring's derivation) on 8000
    footprints of 1 to 15 columns and 1 to 20 rows, among them footprints over the centre
    (cancellation) and of nearly constant ``v``; the bound is not vacuous (the largest error reaches
    over 1 % of it)."""
    from warpvol.renderers import splatting_sum_kernel as sk

    f32 = np.float32
    rng = np.random.default_rng(12)
    count = 8000
    n = rng.integers(1, 16, count)
    m = rng.integers(1, 21, count)
    a = rng.normal(size=(count, 3)) * rng.choice([1e-3, 0.3, 1.0, 3.0], (count, 1))
    b = rng.normal(size=(count, 3)) * rng.choice([1e-3, 0.3, 1.0, 3.0], (count, 1))
    centre = rng.normal(size=(count, 3)) * rng.choice([1e-4, 0.5, 2.0], (count, 1))
    v0 = (centre - a * rng.uniform(0, n)[:, None] - b * rng.uniform(0, m)[:, None]).astype(f32)
    a, b = a.astype(f32), b.astype(f32)
    r = (rng.uniform(0.5, 2.0, (count, 1, 1)) * (1.0 + 1e-3 * rng.normal(size=(count, 20, 15)))).astype(f32)

    def dot(x, y):
        return (x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1]) + x[:, 2] * y[:, 2]  # float32, left to right

    aa = dot(a, a)
    aa2, bb2, ab2 = f32(2.0) * aa, f32(2.0) * dot(b, b), f32(2.0) * dot(a, b)
    start = dot(v0, v0)
    slope = f32(2.0) * dot(v0, a) + aa
    step = f32(2.0) * dot(v0, b) + dot(b, b)
    u = np.zeros((count, 20, 15))
    big = np.zeros(count, f32)
    for j in range(20):
        live = j < m
        dsq, d1 = start.copy(), slope.copy()
        end = dsq.copy()
        for k in range(15):
            end[n == k] = dsq[n == k]  # one step past the row's last pixel
            u[:, j, k] = dsq * r[:, j, k]
            dsq = dsq + d1
            d1 = d1 + aa2
        end[n == 15] = dsq[n == 15]
        big = np.where(live, np.maximum(big, np.maximum(start, end)), big)
        start = start + step
        step = step + bb2
        slope = slope + ab2
    assert start.dtype == slope.dtype == np.float32
    j, k = np.arange(20)[:, None], np.arange(15)[None, :]
    v = (v0.astype(np.float64)[:, None, None, :] + j[None, :, :, None] * b.astype(np.float64)[:, None, None, :]
         + k[None, :, :, None] * a.astype(np.float64)[:, None, None, :])
    exact = np.sum(v * v, axis=3) * r
    inside = (j[None] < m[:, None, None]) & (k[None] < n[:, None, None])
    r_high = np.where(inside, r, 0).max(axis=(1, 2))
    bound = np.array([sk.difference_error_bound(int(c), float(x), float(x), float(h), rows=int(w))
                      for c, w, x, h in zip(n, m, big, r_high)])
    err = np.where(inside, np.abs(u - exact), 0.0).max(axis=(1, 2))
    assert np.all(err <= bound)
    assert float((err / bound).max()) > 0.01  # measured 0.060


@wp.kernel(enable_backward=False)
def stepped_rows_probe(sheet: wp.array(dtype=wp.vec4), ray_scales: wp.array(dtype=wp.vec2),
                       lines: wp.array(dtype=wp.vec2), width: int, ra: int, rb: int, ca: int, n_px: int,
                       dsq: float, d1: float, e1: float, aa2: float, bb2: float, ab2: float, u_max: float,
                       radial_scale: float, weighted: wp.vec4, ends: wp.array(dtype=wp.vec2)):
    ends[0] = sum_kernel.stepped_rows(sheet, ray_scales, lines, width, ra, rb, ca, n_px, dsq, d1, e1, aa2, bb2,
                                      ab2, u_max, radial_scale, weighted)


def test_stepped_rows_equal_their_float32_statements():
    """Reference: the sum kernel's forward-difference rows as they stood in the kernel before they moved
    into ``splatting_sum_kernel.stepped_rows`` (a ``wp.func_native``: out of line, two rows side by side on
    the CPU), emulated in numpy float32 in their order: each row's start ``D`` and slope ``d`` by ``E += 2|b|^2``,
    ``d += 2 a.b`` down the rows, ``D += d``, ``d += 2|a|^2`` along a row, ``u = D r``, and where
    ``u < u_max`` the line ``(a_i + b_i x) / |q|`` (``x = u radial_scale``) times the weights added to the
    sheet. Tolerance 0 for the sheet and the returned ends, on 60 footprints of 1 to 15 columns and 1 to 9
    rows (odd and even counts: the pair loop and its last single row), with pixels on both sides of
    ``u_max``, over a sheet that already holds sums."""
    sk = sum_kernel
    f32 = np.float32
    rng = np.random.default_rng(17)
    radius = 2.0
    radial = fp.radial_table(wp, radius, "cpu")
    nodes = radial.numpy()
    radial_scale = f32((fp.RADIAL_TABLE_SIZE - 1) / (radius * radius))
    u_max = f32(sk.lookup_limit(radius, float(radial_scale), nodes))
    lines = sk.radial_lines(wp, radial, "cpu")
    table = lines.numpy()
    width, height = 24, 12
    rs = np.stack([rng.uniform(0.8, 1.25, width * height), rng.uniform(0.5, 2.0, width * height)], 1).astype(f32)
    ray_scales = wp.array(rs, dtype=wp.vec2, device="cpu")
    taken = skipped = 0
    for case in range(60):
        n_px, rows = int(rng.integers(1, 16)), int(rng.integers(1, 10))
        ca, ra = int(rng.integers(0, width - n_px + 1)), int(rng.integers(0, height - rows + 1))
        rb = ra + rows - 1
        a = (rng.normal(size=3) * 0.5).astype(f32)
        b = (rng.normal(size=3) * 0.5).astype(f32)
        v0 = (rng.normal(size=3) * 1.5).astype(f32)
        dot = lambda x, y: (x[0] * y[0] + x[1] * y[1]) + x[2] * y[2]  # noqa: E731  (float32, left to right)
        aa, bb = dot(a, a), dot(b, b)
        dsq, d1, e1 = dot(v0, v0), f32(2.0) * dot(v0, a) + aa, f32(2.0) * dot(v0, b) + bb
        aa2, bb2, ab2 = f32(2.0) * aa, f32(2.0) * bb, f32(2.0) * dot(a, b)
        weighted = rng.uniform(0.0, 3.0, 4).astype(f32)
        start = rng.uniform(0.0, 1.0, (width * height, 4)).astype(f32)
        sheet = wp.array(start, dtype=wp.vec4, device="cpu")
        ends = wp.zeros(1, dtype=wp.vec2, device="cpu")
        wp.launch(stepped_rows_probe, dim=1, device="cpu",
                  inputs=[sheet, ray_scales, lines, width, ra, rb, ca, n_px, float(dsq), float(d1), float(e1),
                          float(aa2), float(bb2), float(ab2), float(u_max), float(radial_scale),
                          wp.vec4(*(float(w) for w in weighted)), ends])
        want = start.copy()
        dsq_next, d1_next, e1_next = dsq, d1, e1
        for row in range(ra, rb + 1):
            d, s = dsq_next, d1_next
            last_start = d
            dsq_next, e1_next, d1_next = d + e1_next, e1_next + bb2, s + ab2
            for pix in range(row * width + ca, row * width + ca + n_px):
                u = d * rs[pix, 0]
                if u < u_max:
                    x = u * radial_scale
                    i = max(int(x), 0)
                    length = (table[i, 0] + table[i, 1] * x) * rs[pix, 1]
                    want[pix] = want[pix] + length * weighted
                    taken += 1
                else:
                    skipped += 1
                d, s = d + s, s + aa2
        assert np.array_equal(sheet.numpy(), want), case
        assert np.array_equal(ends.numpy()[0], np.array([last_start, d], f32)), case
    assert 0 < taken < skipped  # pixels inside the footprints and more outside them (u >= u_max)


def test_line_lookup_within_its_bound():
    """Reference: the linear interpolant ``g_i + (g_{i+1} - g_i) (x - i)`` of the float32 radial nodes
    in float64. The kernel's float32 line lookup ``fl(a_i + fl(b_i x))`` (:func:`radial_lines`)
    stays within ``lookup_error_bound`` of the peak (the module docstring's derivation) at 200000
    points (uniform, at cell ends, in the last cells where ``a_i`` cancels), for radii 0.7, 2 and 5;
    the bound is small (< 1e-6, below the table's own interpolation bound 2.5e-6) and not vacuous
    (the largest error reaches over 1 % of it)."""
    from warpvol.renderers import splatting_sum_kernel as sk

    rng = np.random.default_rng(13)
    for radius in (0.7, 2.0, 5.0):
        radial = fp.radial_table(wp, radius, "cpu")
        nodes = radial.numpy()
        lines = sk.radial_lines(wp, radial, "cpu").numpy()
        assert lines.dtype == np.float32 and lines.shape == (len(nodes) - 1, 2)
        last = len(nodes) - 1
        x = np.concatenate([rng.uniform(0, last, 100000), rng.integers(0, last, 50000) + 0.999999,
                            rng.uniform(last - 8, last, 50000)]).astype(np.float32)
        x = np.minimum(x, np.nextafter(np.float32(last), np.float32(0)))
        i = x.astype(np.int64)
        value = lines[i, 0] + lines[i, 1] * x  # float32 in the kernel's order
        g = nodes.astype(np.float64)
        reference = g[i] + (g[i + 1] - g[i]) * (x.astype(np.float64) - i)
        err = float(np.abs(value - reference).max() / g[0])
        bound = sk.lookup_error_bound(nodes)
        assert err <= bound < 1e-6  # bound 1.3e-7 for every radius
        assert err > 0.01 * bound  # measured 0.52 of it at R = 2


@pytest.mark.parametrize("parallel", [True, False])
def test_forward_differences_within_their_bound_of_the_per_pixel_u(monkeypatch, parallel):
    """Reference: the same kernel with the per-pixel ``u`` (``FORWARD_DIFFERENCES = False``; bit for
    bit ``splat_kernel``'s). Each footprint moves by at most ``delta g(0)``, ``delta`` =
    ``img.info["footprint_difference_bound"]`` (``|g'| <= |g'(0)|`` times the recorded bound on ``u``,
    plus the line lookup's ``lookup_error_bound``),
    so with one extinction ``kappa`` a pixel's alpha and premultiplied colour move by at most
    ``delta g(0) kappa sum_v w_v / |q|`` (as in the table test) plus 2e-6 of float32 rounding (the two
    renders, the per-pixel path's own rounding of ``u``). The bound is recorded, finite and small, the
    images differ (the two paths round differently), and 1 and 2 threads are bit-identical."""
    data = np.random.default_rng(4).uniform(0.0, 2.0, (11, 10, 12)).astype(np.float32)
    data[:3, :, :4] = np.nan
    vol = wv.Volume(data, spacing=(1.1, 0.9, 1.25), origin=(-1.0, 0.5, 2.0))
    tf = flat_tf(0.3)
    kappa = -math.log(0.7)
    cam = wv.Camera.orbit(vol, azimuth=-28.0, elevation=31.0, width=24, height=22, parallel_projection=parallel)
    stepped = wv.render(vol, tf, cam, method="splatting", threads=1)
    assert np.array_equal(stepped.rgba, wv.render(vol, tf, cam, method="splatting", threads=2).rgba)
    monkeypatch.setattr(splatting, "FORWARD_DIFFERENCES", False)
    per_pixel = wv.render(vol, tf, cam, method="splatting", threads=1)
    assert stepped.info["kernel"] == per_pixel.info["kernel"] == "splat_sum_kernel"
    delta = stepped.info["footprint_difference_bound"]
    lookup = splatting._sum_kernel.lookup_error_bound(stepped.info["footprint_radial"])
    assert delta == pytest.approx(stepped.info["u_difference_bound"] * fp.slope_bound(2.0) + lookup, rel=1e-12)
    assert 0.0 < delta < 1e-3 and per_pixel.alpha.max() > 0.5
    bound = delta * float(fp.line_integral(0.0, 2.0)) * kappa * _ray_coverage(vol, cam, 2.0) + 2e-6
    diff = np.abs(stepped.rgba.astype(np.float64) - per_pixel.rgba)
    assert np.all(diff <= bound[..., None])
    assert diff.max() > 0


def test_footprint_slope_bound():
    """Reference: the largest ``|g'(u)| / g(0)`` by central differences of the float64 closed form on
    20001 points of ``[0, R^2)`` (rel 1e-4: the difference quotient's error); it is at ``u = 0``
    and scales as ``1 / R^2`` (rel 1e-12)."""
    for radius in (0.7, 2.0, 5.0):
        u = np.linspace(0.0, radius ** 2, 20001)[:-1]
        h = 1e-6 * radius ** 2
        slope = np.abs(fp.line_integral(u + h, radius) - fp.line_integral(np.maximum(u - h, 0.0), radius))
        slope /= (u + h) - np.maximum(u - h, 0.0)
        measured = slope.max() / float(fp.line_integral(0.0, radius))
        assert fp.slope_bound(radius) == pytest.approx(measured, rel=1e-4)
        assert fp.slope_bound(radius) * radius ** 2 == pytest.approx(fp.slope_bound(2.0) * 4.0, rel=1e-12)
