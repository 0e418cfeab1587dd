"""Shear-warp (Lacroute & Levoy 1994) against closed forms, the ray caster and itself.

Each test names its reference and tolerance. Sizes are tiny (volumes <= 24^3, images <= 24^2).
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol.analysis import metrics, scenes

COLOR = np.array([1.0, 0.5, 0.25])


def flat_tf(a=0.3, unit_distance=1.0):
    return wv.TransferFunction([(0.0, *COLOR, a), (2.0, *COLOR, a)], unit_distance=unit_distance)


def blob(shape=(16, 16, 16), **kw):
    sc = scenes.gaussian_blob(shape=shape, tf_points=257, **kw)
    return sc.volume, sc.tf


def test_registered():
    assert "shearwarp" in wv.methods()


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_homogeneous_slab_axis_aligned(axis):
    """Reference: A = 1 - exp(-kappa L), L = (n - 1) spacing along the view; tolerance 2 % relative
    (the end slices carry half a slice each, so a constant medium is in fact exact to float32)."""
    vol = wv.Volume(np.ones((10, 12, 14), np.float32), spacing=(1.0, 1.0, 1.0))
    tf = flat_tf(0.05)
    cam = scenes.orthographic_axis_camera(vol, axis)
    img = wv.render(vol, tf, cam, method="shearwarp", early_termination=None)
    ax = "xyz".index(axis)
    L = (vol.dimensions[ax] - 1) * vol.spacing[ax]
    expect = 1.0 - np.exp(np.log(1 - 0.05) * L)
    inner = img.alpha[1:-1, 1:-1]
    np.testing.assert_allclose(inner, expect, rtol=0.02)
    np.testing.assert_allclose(img.color[1:-1, 1:-1], np.broadcast_to(COLOR * expect, inner.shape + (3,)), rtol=0.02)
    assert img.info["principal_axis"] == ax


def test_homogeneous_slab_anisotropic_unit_distance():
    """Reference: closed form with spacing 2.0 along the view and unit_distance 2.5; 2 % relative."""
    vol = wv.Volume(np.ones((8, 6, 6), np.float32), spacing=(0.5, 0.5, 2.0))
    tf = flat_tf(0.6, unit_distance=2.5)
    img = wv.render(vol, tf, scenes.orthographic_axis_camera(vol, "z"), method="shearwarp", model="absorption",
                    early_termination=None)
    expect = 1.0 - np.exp(np.log(1 - 0.6) / 2.5 * 7 * 2.0)
    np.testing.assert_allclose(img.alpha[1:-1, 1:-1], expect, rtol=0.02)
    assert np.all(img.color == 0)


@pytest.mark.parametrize("az, el, tol", [(0.0, 0.0, 0.03), (30.0, 20.0, 0.05)])
def test_blob_vs_raycast(az, el, tol):
    """Reference: raycast step 0.1 voxel; RMSE of premultiplied RGBA < 0.03 on axis, < 0.05 at 30 deg."""
    vol, tf = blob()
    cam = wv.Camera.orbit(vol, azimuth=az, elevation=el, width=24, height=24, parallel_projection=True)
    sw = wv.render(vol, tf, cam, method="shearwarp")
    rc = wv.render(vol, tf, cam, method="raycast", step=0.1)
    assert metrics.rmse(sw.rgba, rc.rgba) < tol
    assert rc.alpha.max() > 0.5


def test_perspective_blob_vs_raycast():
    """Reference: raycast step 0.1 with the same perspective camera; RMSE < 0.05 (per-slice scaling
    and homography warp); the eye inside the box is rejected."""
    vol, tf = blob()
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=24, height=24, view_angle=40.0)
    sw = wv.render(vol, tf, cam, method="shearwarp")
    rc = wv.render(vol, tf, cam, method="raycast", step=0.1)
    assert metrics.rmse(sw.rgba, rc.rgba) < 0.05
    H = sw.info["warp_matrix"]
    assert H.shape == (3, 3) and abs(H[2, 0]) + abs(H[2, 1]) > 0  # projective, not affine
    inside = wv.Camera(vol.center, vol.center + np.array([0.0, 1.0, 0.0]), width=8, height=8)
    with pytest.raises(ValueError, match="eye"):
        wv.render(vol, tf, inside, method="shearwarp")


def layered_volume():
    """Scalar alternating 0, 1 along y only (layers perpendicular to the principal axis y), so the
    base-plane image is uniform (no warp error) and the error is the slice sampling along the ray."""
    nx, ny, nz = 24, 8, 6
    data = np.broadcast_to((np.arange(ny) % 2).astype(np.float32)[None, :, None], (nz, ny, nx))
    vol = wv.Volume(np.array(data))
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.002), (1.0, 1, 1, 1, 0.05)])
    return vol, tf


def test_known_failure_error_grows_toward_45_degrees():
    """The known shear-warp weakness: slices are sampled once each, so the sample distance along the
    ray is spacing / cos(theta) and the error against the ray caster (step 0.05, the reference)
    grows from 0 toward 45 degrees. Measured on the central pixels (rays through both y faces):
    err(40) > err(5) > 0 and err(40) > 1.15 err(5) (1/cos 40 / (1/cos 5) = 1.30)."""
    vol, tf = layered_volume()

    def err(az):
        cam = wv.Camera.orbit(vol, azimuth=az, elevation=0.0, width=24, height=24, parallel_projection=True, zoom=1.5)
        sw = wv.render(vol, tf, cam, method="shearwarp", early_termination=None)
        rc = wv.render(vol, tf, cam, method="raycast", step=0.05, early_termination=None)
        assert sw.info["principal_axis"] == 1
        c = slice(9, 15)
        return metrics.rmse(sw.rgba[c, c], rc.rgba[c, c])

    e5, e40 = err(5.0), err(40.0)
    assert 0 < e5 < e40
    assert e40 > 1.15 * e5


def test_principal_axis_switches_at_45_degrees():
    """Reference: argmax |d / spacing|; a cube seen at azimuth 44 deg is sheared along y, at 46 deg along x."""
    vol, tf = blob((12, 12, 12))
    cam44 = wv.Camera.orbit(vol, azimuth=44.0, elevation=0.0, width=16, height=16, parallel_projection=True)
    cam46 = wv.Camera.orbit(vol, azimuth=46.0, elevation=0.0, width=16, height=16, parallel_projection=True)
    a = wv.render(vol, tf, cam44, method="shearwarp")
    b = wv.render(vol, tf, cam46, method="shearwarp")
    assert a.info["principal_axis"] == 1 and b.info["principal_axis"] == 0
    # Near the switch both factorizations render nearly the same picture (RMSE < 0.02)
    assert metrics.rmse(a.rgba, b.rgba) < 0.02
    # Anisotropic spacing moves the switch: voxel-index direction decides
    vol2 = wv.Volume(vol.data, spacing=(1.0, 2.0, 1.0))
    cam = wv.Camera.orbit(vol2, azimuth=40.0, elevation=0.0, width=16, height=16, parallel_projection=True)
    assert wv.render(vol2, tf, cam, method="shearwarp").info["principal_axis"] == 0


@pytest.mark.parametrize("model, reduce", [("mip", np.max), ("minip", np.min)])
def test_mip_axis_equals_data_max(model, reduce):
    """Reference: data.max / data.min along z; pixel centres lie on voxel columns, so within 1e-6."""
    rng = np.random.default_rng(3)
    data = rng.random((9, 8, 8)).astype(np.float32)
    vol = wv.Volume(data)
    tf = wv.TransferFunction([(0.0, 0, 0, 1, 0.1), (1.0, 1, 0, 0, 0.9)])
    cam = scenes.orthographic_axis_camera(vol, "z")
    img = wv.render(vol, tf, cam, method="shearwarp", model=model)
    expect = reduce(data, axis=0)[::-1, :]  # row 0 is the top (+y)
    np.testing.assert_allclose(img.scalar, expect, atol=1e-6)
    a = np.interp(expect, [0, 1], [0.1, 0.9])
    np.testing.assert_allclose(img.alpha, a, atol=1e-5)


def test_early_termination_bound():
    """Reference: the same render without termination; |alpha difference| <= 1 - threshold and colour
    difference <= (1 - threshold) max c."""
    vol, tf = blob(k=2.0)
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=20, height=20, parallel_projection=True)
    full = wv.render(vol, tf, cam, method="shearwarp", early_termination=None)
    assert full.alpha.max() > 0.95
    for thr in (0.9, 0.99):
        cut = wv.render(vol, tf, cam, method="shearwarp", early_termination=thr)
        assert np.abs(cut.alpha - full.alpha).max() <= (1 - thr) + 1e-6
        assert np.abs(cut.color - full.color).max() <= (1 - thr) * 0.9 + 1e-6
        assert cut.info["samples"] < full.info["samples"]
        assert cut.info["early_termination_alpha_bound"] == pytest.approx(1 - thr)


@pytest.mark.parametrize("parallel", [True, False])
@pytest.mark.parametrize("model", ["emission_absorption", "mip"])
def test_thread_count_bit_identical(parallel, model):
    """Reference: threads=1; every other count gives the identical image and intermediate image."""
    vol, tf = blob((12, 14, 10))
    cam = wv.Camera.orbit(vol, azimuth=33.0, elevation=25.0, width=20, height=18, parallel_projection=parallel)
    ref = wv.render(vol, tf, cam, method="shearwarp", model=model, threads=1)
    for t in (2, 3):
        img = wv.render(vol, tf, cam, method="shearwarp", model=model, threads=t)
        assert np.array_equal(img.rgba, ref.rgba)
        assert np.array_equal(img.info["intermediate"], ref.info["intermediate"])


@pytest.mark.parametrize("model", ["emission_absorption", "absorption", "mip", "minip"])
def test_nan_voxels_give_finite_output(model):
    """Reference: docs/conventions.md (NaN = no material); every output value is finite, and a fully NaN
    volume is blank."""
    vol, tf = blob((10, 10, 10))
    data = np.array(vol.data)
    data[3:6, 2:7, 4:9] = np.nan
    vnan = wv.Volume(data)
    cam = wv.Camera.orbit(vnan, azimuth=25.0, elevation=15.0, width=16, height=16, parallel_projection=True)
    img = wv.render(vnan, tf, cam, method="shearwarp", model=model)
    assert np.all(np.isfinite(img.rgba))
    assert np.all(np.isfinite(img.info["intermediate"]))
    if img.scalar is not None:
        assert np.isfinite(img.scalar).sum() > 50
    blank = wv.render(wv.Volume(np.full((4, 4, 4), np.nan)), tf, cam, method="shearwarp", model=model)
    assert np.all(blank.rgba == 0)


def test_info_and_nearest():
    """``info`` exposes the intermediate image, the warp matrix and the principal axis; nearest
    interpolation runs and stays close to bilinear on a smooth blob (RMSE < 0.05)."""
    vol, tf = blob((12, 12, 12))
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=16, height=16, parallel_projection=True)
    img = wv.render(vol, tf, cam, method="shearwarp")
    inter = img.info["intermediate"]
    assert inter.ndim == 3 and inter.shape[2] == 4 and inter.dtype == np.float32
    assert inter[..., 3].max() > 0.5
    M = img.info["warp_matrix"]
    assert M.shape == (3, 3) and np.allclose(M[2], [0, 0, 1])
    assert img.info["principal_axis"] == 1 and img.info["method"] == "shearwarp"
    near = wv.render(vol, tf, cam, method="shearwarp", interpolation="nearest")
    assert metrics.rmse(near.rgba, img.rgba) < 0.05


@pytest.mark.parametrize("interpolation", ["trilinear", "nearest"])
def test_transparent_run_skipping_is_exact(monkeypatch, interpolation):
    """Reference: the same render with every (slice, row) run visited; bit-identical, with fewer samples
    (pre-classified runs: cells with a voxel of kappa > 0; post: cells whose range has TF opacity).
    Visiting every run reads every column, so the reference's stack is the dense one
    (``shearwarp_stack.COMPACT = False``, a fresh volume)."""
    from warpvol.renderers import shearwarp as sw
    from warpvol.renderers import shearwarp_stack

    vol, _ = blob((14, 12, 10))
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.4), (1.0, 1, 0, 0, 0.8)])
    cam = wv.Camera.orbit(vol, azimuth=28.0, elevation=17.0, width=20, height=20, parallel_projection=True)
    real_runs, real_classified = sw.transparent_runs, sw._permuted_classified

    def widen(runs):
        runs = runs.copy()
        runs[..., 0], runs[..., 1] = 0, 10**6  # clipped to the slice by urange
        return runs

    def every_run(*args):
        return widen(real_runs(*args))

    def every_run_pre(*args):
        stack, runs = real_classified(*args)
        return stack, widen(runs)

    for classification in ("pre", "post"):
        fast = wv.render(vol, tf, cam, method="shearwarp", interpolation=interpolation, classification=classification)
        with monkeypatch.context() as m:
            m.setattr(sw, "transparent_runs", every_run)
            m.setattr(sw, "_permuted_classified", every_run_pre)
            m.setattr(shearwarp_stack, "COMPACT", False)
            full = wv.render(blob((14, 12, 10))[0], tf, cam, method="shearwarp", interpolation=interpolation,
                             classification=classification)
        assert np.array_equal(fast.rgba, full.rgba)
        assert fast.info["samples"] < 0.8 * full.info["samples"]


def test_bad_options():
    vol, tf = blob((6, 6, 6))
    cam = wv.Camera.orbit(vol, azimuth=10.0, elevation=10.0, width=8, height=8, parallel_projection=True)
    with pytest.raises(ValueError, match="'shearwarp' does not support option 'step'; methods that do: raycast"):
        wv.render(vol, tf, cam, method="shearwarp", step=0.5)
    with pytest.raises(TypeError, match="valid:.*early_termination"):
        wv.render(vol, tf, cam, method="shearwarp", radius=0.5)
    with pytest.raises(ValueError, match="valid:.*emission_absorption"):
        wv.render(vol, tf, cam, method="shearwarp", model="emission")
    with pytest.raises(ValueError, match="valid"):
        wv.render(vol, tf, cam, method="shearwarp", interpolation="cubic")
    with pytest.raises(ValueError, match="early_termination"):
        wv.render(vol, tf, cam, method="shearwarp", model="mip", early_termination=0.9)
    with pytest.raises((TypeError, ValueError)):
        wv.render(vol, tf, cam, method="shearwarp", early_termination=1.5)
    with pytest.raises((TypeError, ValueError)):
        wv.render(vol, tf, cam, method="shearwarp", threads=0)


def test_pre_classification_default_and_post():
    """Pre-classified shear-warp (the default, resampling (kappa c, kappa)) and post-classified both
    track the ray caster on the smooth blob (reference: raycast step 0.1; RMSE < 0.03) and differ from
    each other by less than that; a homogeneous slab stays exact for both (2 %)."""
    vol, tf = blob()
    cam = wv.Camera.orbit(vol, azimuth=25.0, elevation=15.0, width=24, height=24, parallel_projection=True)
    rc = wv.render(vol, tf, cam, method="raycast", step=0.1)
    pre = wv.render(vol, tf, cam, method="shearwarp")
    post = wv.render(vol, tf, cam, method="shearwarp", classification="post")
    assert pre.info["options"]["classification"] == "pre"
    assert metrics.rmse(pre.rgba, rc.rgba) < 0.03 and metrics.rmse(post.rgba, rc.rgba) < 0.03
    assert 0 < metrics.rmse(pre.rgba, post.rgba) < 0.03
    slab = wv.Volume(np.ones((8, 8, 8), np.float32))
    img = wv.render(slab, flat_tf(0.2), scenes.orthographic_axis_camera(slab, "z"), method="shearwarp",
                    early_termination=None)
    np.testing.assert_allclose(img.alpha[2:-2, 2:-2], 1 - 0.8 ** 7, rtol=0.02)
    with pytest.raises(ValueError, match="valid: post, pre"):
        wv.render(vol, tf, cam, method="shearwarp", classification="preintegrated")
    with pytest.raises(ValueError, match="classification"):
        wv.render(vol, tf, cam, method="shearwarp", model="mip", classification="pre")
    assert wv.render(vol, tf, cam, method="shearwarp", model="mip").info["options"]["classification"] == "post"


@pytest.mark.parametrize("parallel", [True, False])
def test_pre_kernel_matches_general_kernel_bit_for_bit(monkeypatch, parallel):
    """Reference: the general ``composite_kernel`` (the dispatch ``_pre_composite`` patched off). The
    pre-classified ``composite_pre_kernel`` gives the identical image, intermediate image and sample
    count (tolerance 0: the same float32 operations on the same pixels) for both integrating models,
    both interpolations, NaN voxels, early termination off, and 1 or 3 threads (interleaved row
    bands); clipping, post-classification and the projections keep the general kernel."""
    from warpvol.renderers import shearwarp as sw

    vol, tf = blob((14, 12, 10))
    data = np.array(vol.data)
    data[3:6, 2:7, 4:9] = np.nan
    vol = wv.Volume(data)
    cam = wv.Camera.orbit(vol, azimuth=33.0, elevation=-25.0, width=20, height=18, parallel_projection=parallel)
    cases = [dict(model="emission_absorption", threads=1), dict(model="absorption", threads=3),
             dict(interpolation="nearest", threads=3), dict(early_termination=None, threads=1)]
    for kw in cases:
        kw = dict(kw, opacity_tolerance=None)  # the exact exp (the table: test_opacity_table_*)
        fast = wv.render(vol, tf, cam, method="shearwarp", **kw)
        with monkeypatch.context() as m:
            m.setattr(sw, "_pre_composite", lambda *args: False)
            general = wv.render(vol, tf, cam, method="shearwarp", **kw)
        # perspective frames on the CPU composite in tiles of rows (tests/test_shearwarp_tiles.py)
        assert fast.info["kernel"] == ("composite_pre_kernel" if parallel else "composite_tiles_kernel")
        assert general.info["kernel"] == "composite_kernel"
        assert np.array_equal(fast.rgba, general.rgba), kw
        assert np.array_equal(fast.info["intermediate"], general.info["intermediate"]), kw
        assert fast.info["samples"] == general.info["samples"] > 0, kw
    for kw in (dict(classification="post"), dict(model="mip"), dict(clip_planes=[((0.0, 0.0, 4.0), (0.0, 0.0, 1.0))])):
        assert wv.render(vol, tf, cam, method="shearwarp", **kw).info["kernel"] == "composite_kernel", kw


def test_opacity_table_interpolation_bound():
    """Closed form: the table's linear interpolation error of ``alpha = tau G(tau)``,
    ``G = (1 - exp(-tau)) / tau``, is at most ``h^2 / 8 max tau |G''| = 0.170 h^2 / 8``; measured here
    at 1001 points per interval with ``1 - exp`` in float64 (independent of ``weight``), it stays within
    the recorded bound, and the bound within the tolerance."""
    from warpvol.renderers import opacity_table as ot

    for tol in (1e-6, 1e-4, 1e-2):
        t = ot.build(tol)
        assert t["bound"] <= tol and t["tau_max"] <= np.log(1 / (2 * tol)) + 1e-6
        nodes = t["nodes"].astype(np.float64)
        f = np.linspace(0.0, 1.0, 1001)[None, :]
        tau = (np.arange(len(nodes) - 1)[:, None] + f) * t["h"]
        approx = tau * (nodes[:-1, None] + f * (nodes[1:, None] - nodes[:-1, None]))
        err = np.abs(approx - (1.0 - np.exp(-tau))).max()
        # float32 nodes add <= 2^-24 relative to the float64 interpolation error
        assert err <= t["interpolation_error"] + 2.0 ** -24, tol
        assert err <= 0.170 * t["h"] ** 2 / 8 * 1.01 + 2.0 ** -24, tol


@pytest.mark.parametrize("parallel", [True, False])
def test_opacity_table_within_bound_of_exact(parallel):
    """Reference: the exact kernel (``opacity_tolerance=None``). Each sample's opacity and colour
    weight differ by <= ``opacity_error_bound`` (the table plus float32 rounding), and compositing
    ``N`` samples moves a pixel by <= ``N`` times that to first order (each ``d pixel / d alpha_i``
    lies in [-1, 1] for colours <= 1); tolerance ``2 N bound`` (N = slices, the warp's bilinear
    weights sum to <= 1). Both integrating models and a TF whose optical depth passes the table's end
    (the exact tail); without early termination, and with it ``+ (1 - 0.99)`` (either image stops
    within that of the full one)."""
    vol, tf = blob((14, 12, 10), k=3.0)
    dense = wv.TransferFunction([(0.0, 0.2, 0.6, 1.0, 0.0), (0.5, 1.0, 0.5, 0.2, 0.9999), (1.0, 1.0, 1.0, 1.0, 0.9999)],
                                unit_distance=0.05)
    cam = wv.Camera.orbit(vol, azimuth=33.0, elevation=-25.0, width=20, height=18, parallel_projection=parallel)
    n = max(vol.dimensions)
    for t in (tf, dense):
        for kw in (dict(model="emission_absorption", early_termination=None), dict(model="absorption"),
                   dict(model="emission_absorption")):
            exact = wv.render(vol, t, cam, method="shearwarp", opacity_tolerance=None, **kw)
            fast = wv.render(vol, t, cam, method="shearwarp", **kw)
            bound = fast.info["opacity_error_bound"]
            assert fast.info["opacity_table"]["bound"] == bound <= 1e-6 and exact.info["opacity_table"] is None
            tol = 2 * n * bound + (0.0 if kw.get("early_termination", 0.99) is None else 1 - 0.99)
            d = np.abs(fast.rgba.astype(np.float64) - exact.rgba).max()
            assert d <= tol, (kw, d, tol)
            assert not np.array_equal(fast.rgba, exact.rgba) or t is dense
    assert wv.render(vol, dense, cam, method="shearwarp").alpha.max() > 0.99  # the tail is exercised


def test_opacity_tolerance_checks():
    vol, tf = blob((6, 6, 6))
    cam = wv.Camera.orbit(vol, azimuth=10.0, elevation=10.0, width=8, height=8, parallel_projection=True)
    with pytest.raises(ValueError, match="opacity_tolerance must be >= 1e-06"):
        wv.render(vol, tf, cam, method="shearwarp", opacity_tolerance=1e-9)
    with pytest.raises(ValueError, match="opacity_tolerance must be <= 0.01"):
        wv.render(vol, tf, cam, method="shearwarp", opacity_tolerance=0.5)
    with pytest.raises(TypeError, match="opacity_tolerance must be a real number"):
        wv.render(vol, tf, cam, method="shearwarp", opacity_tolerance="1e-6")
    with pytest.raises(ValueError, match="'opacity_tolerance' applies to models emission_absorption, absorption"):
        wv.render(vol, tf, cam, method="shearwarp", model="mip", opacity_tolerance=1e-5)
    post = wv.render(vol, tf, cam, method="shearwarp", classification="post")
    assert post.info["opacity_table"] is None and "opacity_error_bound" not in post.info  # exact there
    coarse = wv.render(vol, tf, cam, method="shearwarp", opacity_tolerance=1e-3)
    assert coarse.info["opacity_table"]["size"] < 100 and coarse.info["opacity_error_bound"] <= 1e-3
