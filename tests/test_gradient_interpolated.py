"""``gradient="interpolated"`` / ``"cached"``: per-voxel central differences, interpolated at the sample.

Order of evidence: the normals of an analytic sphere (a signed distance field) against the exact
radial normal, in degrees, for both and today's ``"central"``; the two routes (the cell's
neighbours, the gradient volume) against each other bit for bit, borders and nearest reconstruction
included; then shaded renders against ``"central"`` (float32 rounding), thread counts, the memory
fallback, a volume with invalid voxels and gradient opacity.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels import constants, gradient_volume, sampling
from warpvol.renderers import gradient_cache, scene_params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def probe_gradient_kernel(vol: sampling.VolumeParams, xs: wp.array(dtype=wp.vec3), interpolation: int, scheme: int,
                          out: wp.array(dtype=wp.vec3)):
    q = wp.tid()
    out[q] = sampling.gradient(vol, xs[q], interpolation, scheme)


@wp.kernel
def probe_packed_kernel(vol: sampling.VolumeParams, ps: wp.array(dtype=wp.vec3), qs: wp.array(dtype=wp.vec3),
                        out: wp.array(dtype=wp.vec4), out_apart: wp.array(dtype=wp.vec4)):
    n = wp.tid()
    out[n] = gradient_volume.sample_packed(vol, vol.gradients, ps[n], qs[n])
    g = sampling.gradient_interpolated(vol, qs[n], constants.INTERP_TRILINEAR)
    out_apart[n] = wp.vec4(sampling.sample_scalar(vol, ps[n], constants.INTERP_TRILINEAR)[0], g[0], g[1], g[2])


def probe(vol, xs, scheme, interpolation="trilinear"):
    """``sampling.gradient`` at the volume-local world points ``xs`` (n, 3)."""
    grads = gradient_cache.gradient_volume(wp, vol, "cpu", 2) if scheme == "cached" else None
    vp = scene_params.volume_params(wp, vol, "cpu", None, grads)
    x = wp.array(np.asarray(xs, np.float32), dtype=wp.vec3, device="cpu")
    out = wp.empty(len(xs), dtype=wp.vec3, device="cpu")
    wp.launch(probe_gradient_kernel, dim=len(xs), device="cpu",
              inputs=[vp, x, constants.INTERPOLATIONS[interpolation], constants.GRADIENTS[scheme], out])
    return out.numpy().astype(np.float64)


def sphere(n=33, radius=10.0, spacing=(1.0, 1.0, 1.0)):
    """``f = R - |x - c|`` sampled on an ``n^3`` grid: the gradient is the inward radial unit vector."""
    sp = np.asarray(spacing, float)
    z, y, x = np.meshgrid(*(np.arange(n) * sp[a] for a in (2, 1, 0)), indexing="ij")
    c = (n - 1) * sp / 2.0
    data = radius - np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2)
    return wv.Volume(data.astype(np.float32), spacing=tuple(sp)), c


def angles_deg(g, exact):
    """Angle in degrees between rows (atan2 form: accurate for small angles too)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(g, exact), axis=1), np.sum(g * exact, axis=1)))


def surface_points(c, radius, count=400, seed=3):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = radius + rng.uniform(-0.5, 0.5, size=(count, 1))
    return c + r * u, u


def test_sphere_normals_in_degrees_no_worse_than_central():
    vol, c = sphere()
    xs, u = surface_points(c, 10.0)
    err = {s: angles_deg(probe(vol, xs, s), -u) for s in ("central", "interpolated", "cached")}
    # Central differences of the trilinear reconstruction of |x - c| at R = 10 voxels: the
    # interpolant's curvature error is O(h^2 / R) per cell, a tangential slope error ~ h / (8 R)
    # = 0.7 degrees at worst; measured max 0.47, mean 0.19 degrees for both
    assert err["central"].max() < 0.7 and err["central"].mean() < 0.3, err["central"].max()
    # The same estimator in exact arithmetic: float32 rounding of |grad f| ~ 1 is ~1e-7 rad per
    # component, 1e-5 degrees; 1e-4 leaves rounding of the differences of values up to 17
    assert np.array_equal(err["interpolated"], err["cached"])
    assert np.abs(err["cached"] - err["central"]).max() < 1e-4
    assert err["cached"].max() <= err["central"].max() + 1e-4
    assert err["cached"].mean() <= err["central"].mean() + 1e-5


@pytest.mark.parametrize("interpolation", ["trilinear", "nearest"])
def test_both_routes_give_the_same_bits_and_central_up_to_rounding(interpolation):
    # Non-cubic, anisotropic, points over the whole box: every border cell and clamp is visited
    vol = wv.Volume(np.random.default_rng(5).random((7, 9, 11)).astype(np.float32), spacing=(0.5, 1.0, 2.0))
    ext = (np.array(vol.dimensions) - 1) * np.array(vol.spacing)
    rng = np.random.default_rng(8)
    xs = np.concatenate([rng.uniform(0.0, 1.0, (2000, 3)) * ext,  # interior and border cells
                         np.array([[0.0, 0.0, 0.0], ext, [ext[0], 0.0, ext[2]], [0.0, ext[1], 0.0]])])
    stored = probe(vol, xs, "cached", interpolation)
    cell = probe(vol, xs, "interpolated", interpolation)
    assert np.array_equal(stored, cell)  # the same float32 operations from the same voxels
    central = probe(vol, xs, "central", interpolation)
    # exact arithmetic: equal (border clamping included); float32: the differences of values in
    # [0, 1] over 2 d >= 1 are rounded ~6e-8, the trilinear blends add a few ulps of |D| <= 2
    np.testing.assert_allclose(cell, central, rtol=0, atol=2e-6)


TF_POINTS = [(-9, 0.9, 0.6, 0.3, 0.0), (-0.5, 0.9, 0.6, 0.3, 0.0), (0.5, 0.3, 0.7, 0.9, 0.6), (9, 0.3, 0.7, 0.9, 0.6)]


def shaded_scene():
    vol, c = sphere(n=24, radius=7.0, spacing=(1.0, 0.9, 1.1))
    tf = wv.TransferFunction(TF_POINTS)
    cam = wv.Camera.orbit(vol, azimuth=25, elevation=30, width=24, height=24)
    return vol, tf, cam


@pytest.mark.parametrize("kw", [dict(), dict(model="isosurface", level=0.0), dict(compositing="back_to_front"),
                                dict(classification="pre")])
def test_shaded_renders_match_central_and_thread_counts(kw, monkeypatch):
    vol, tf, cam = shaded_scene()
    extra = {} if kw.get("model") == "isosurface" else {"shading": wv.Phong()}
    monkeypatch.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)  # "central" evaluated directly
    central = wv.render(vol, tf, cam, gradient="central", **extra, **kw)
    assert central.info["gradient_evaluation"] == "direct"
    one = wv.render(vol, tf, cam, gradient="interpolated", threads=1, **extra, **kw)
    two = wv.render(vol, tf, cam, gradient="interpolated", threads=2, **extra, **kw)
    cached = wv.render(vol, tf, cam, gradient="cached", threads=2, **extra, **kw)
    assert np.array_equal(one.rgba, two.rgba) and np.array_equal(two.rgba, cached.rgba)
    # Phong of a normal that differs by ~1e-5 degrees, colours <= 1: the pixels by < 1e-5
    assert np.abs(two.rgba - central.rgba).max() < 1e-5
    assert two.info["gradient_cache"] == {"route": "cell_neighbours", "bytes": 0}
    assert cached.info["gradient_cache"] == {"route": "gradient_volume", "bytes": 16 * vol.data.size}


def test_cell_route_when_memory_is_short(monkeypatch):
    vol, tf, cam = shaded_scene()
    stored = wv.render(vol, tf, cam, shading=wv.Phong(), gradient="cached")
    fresh, _ = sphere(n=24, radius=7.0, spacing=(1.0, 0.9, 1.1))
    monkeypatch.setattr(gradient_cache, "_gradient_volume_room", lambda: 16 * fresh.data.size)  # half: too little
    cell = wv.render(fresh, tf, cam, shading=wv.Phong(), gradient="cached")
    assert cell.info["gradient_cache"] == {"route": "cell_neighbours", "bytes": 0}
    assert np.array_equal(stored.rgba, cell.rgba)


def test_invalid_voxels_take_the_central_differences():
    vol, tf, cam = shaded_scene()
    data = vol.data.copy()
    data[:, :, :5] = np.nan
    holed = wv.Volume(data, spacing=vol.spacing)
    central = wv.render(holed, tf, cam, shading=wv.Phong(), gradient="central")
    cached = wv.render(holed, tf, cam, shading=wv.Phong(), gradient="cached")
    assert np.array_equal(central.rgba, cached.rgba)  # the very same kernel path
    assert cached.info["gradient_cache"] == {"route": "none", "bytes": 0}


@pytest.mark.parametrize("cls", ["post", "pre"])
def test_gradient_opacity_with_interpolated_matches_central(cls):
    vol, tf, cam = shaded_scene()
    graded = wv.TransferFunction(TF_POINTS, gradient_opacity=[(0.0, 0.0), (0.8, 1.0)])
    central = wv.render(vol, graded, cam, gradient="central", classification=cls)
    cached = wv.render(vol, graded, cam, gradient="interpolated", classification=cls)
    if cls == "pre":
        assert np.array_equal(central.rgba, cached.rgba)  # at voxel centres the differences are the same
    else:
        # |grad f| ~ 1 differs by ~1e-7, G(g) has slope 1.25: the opacities by < 1e-6, pixels < 1e-5
        assert np.abs(central.rgba - cached.rgba).max() < 1e-5


def test_unknown_gradient_lists_the_valid_ones():
    vol, tf, cam = shaded_scene()
    with pytest.raises(ValueError, match="valid: cached, central, forward, interpolated"):
        wv.render(vol, tf, cam, shading=wv.Phong(), gradient="sobel")


def test_packed_sample_is_the_sample_and_the_cached_gradient_bit_for_bit():
    # The shaded kernel's gradient="cached" route reads (f, D) once for the sample at p and the
    # gradient at q (the sample's world point: p up to rounding); it claims the bits of sample_scalar(p)
    # and gradient_interpolated(q). Pairs in one cell (the 4-lane blend), q across a cell face (the
    # two-function fallback) and border cells; tolerance 0
    vol = wv.Volume(np.random.default_rng(2).random((6, 8, 10)).astype(np.float32) * 7.0, spacing=(0.5, 1.0, 2.0))
    top = np.array(vol.dimensions, float) - 1.0
    rng = np.random.default_rng(4)
    p = rng.uniform(0.0, 1.0, (3000, 3)) * top
    q = np.clip(p + rng.normal(scale=1e-6, size=p.shape), 0.0, top)  # rounding-sized offsets
    faces = np.floor(p[:500]) + 1.0  # q just below a face, p on it: different cells
    p2 = np.clip(faces, 0.0, top)
    q2 = np.clip(faces - 1e-5, 0.0, top)
    border = np.array([[0, 0, 0], top, [top[0], 0, top[2]], [0, top[1], 0]], float)
    ps = np.concatenate([p, p2, border]).astype(np.float32)
    qs = np.concatenate([q, q2, border]).astype(np.float32)
    grads = gradient_cache.gradient_volume(wp, vol, "cpu", 2)
    vp = scene_params.volume_params(wp, vol, "cpu", None, grads)
    out, apart = (wp.empty(len(ps), dtype=wp.vec4, device="cpu") for _ in range(2))
    wp.launch(probe_packed_kernel, dim=len(ps), device="cpu",
              inputs=[vp, wp.array(ps, dtype=wp.vec3), wp.array(qs, dtype=wp.vec3), out, apart])
    assert np.array_equal(out.numpy(), apart.numpy())
    cells = lambda x: np.minimum(np.floor(x), top - 1.0)
    assert (cells(ps) != cells(qs)).any(axis=1).sum() > 100  # the fallback was exercised
    # and the stored value lane is the field: (f, D)[v] = (f[v], D[v]) at voxel centres
    stored = grads.numpy()
    assert np.array_equal(stored[:, 0], vol.data.astype(np.float32).reshape(-1))
