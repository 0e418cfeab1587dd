"""TransferFunction: interpolation, extinction, colormaps, presets and argument checks."""

import json

import matplotlib
import numpy as np
import pytest

import warpvol as wv
from warpvol import assets
from warpvol.scene.transfer import (OPAQUE_OPTICAL_DEPTH, _preset_dir, extinction_from_opacity,
                              linear_to_srgb, srgb_to_linear)

PTS = [(0.0, 0.0, 0.0, 0.0, 0.0),
       (10.0, 1.0, 0.5, 0.0, 0.4),
       (20.0, 0.0, 1.0, 1.0, 0.8)]

REQUIRED_PRESETS = {"ct_bone", "ct_skin", "mri", "microscopy", "angio", "grayscale", "sigmoid"}


# --- evaluation --------------------------------------------------------------------------------

def test_interpolation_matches_hand_values():
    tf = wv.TransferFunction(PTS, unit_distance=2.0)
    # hand-computed: halfway between the control points, and a quarter of the way into the second segment
    expected = {0.0: (0, 0, 0, 0), 5.0: (0.5, 0.25, 0.0, 0.2), 10.0: (1, 0.5, 0, 0.4),
                12.5: (0.75, 0.625, 0.25, 0.5), 15.0: (0.5, 0.75, 0.5, 0.6), 20.0: (0, 1, 1, 0.8)}
    for s, rgba in expected.items():
        np.testing.assert_allclose(tf(s), rgba, rtol=0, atol=1e-15)  # float64 lerp: a few ulp
    s = np.array([[5.0, 15.0], [12.5, 0.0]])
    out = tf(s)
    assert out.shape == (2, 2, 4)
    np.testing.assert_allclose(out[1, 0], expected[12.5], atol=1e-15)  # same lerp, vectorised
    np.testing.assert_allclose(tf.color(15.0), expected[15.0][:3], atol=1e-15)
    assert tf.opacity(15.0) == pytest.approx(0.6, abs=1e-15)


def test_clamped_outside_control_points():
    tf = wv.TransferFunction(PTS)
    assert np.array_equal(tf(-100.0), tf(0.0))  # constant continuation: exact
    assert np.array_equal(tf(1e30), tf(20.0))
    assert np.array_equal(tf(20.0), np.array(PTS[-1][1:]))


def test_nan_and_inf_give_zero():
    tf = wv.TransferFunction([(0, 1, 1, 1, 0.5), (1, 1, 1, 1, 0.5)])  # non-zero everywhere
    out = tf(np.array([np.nan, np.inf, -np.inf, 0.5]))
    assert np.array_equal(out[:3], np.zeros((3, 4)))  # "no material": exact zeros
    np.testing.assert_allclose(out[3], (1, 1, 1, 0.5), atol=0)
    assert np.array_equal(tf.extinction(np.nan), 0.0)


def test_step_from_repeated_scalar():
    tf = wv.TransferFunction([(0, 0, 0, 0, 0), (5, 0, 0, 0, 0), (5, 1, 1, 1, 1), (10, 1, 1, 1, 1)])
    assert tf.opacity(4.999) == pytest.approx(0.0, abs=1e-12)  # left of the step: 0
    assert tf.opacity(5.001) == pytest.approx(1.0, abs=1e-12)  # right of the step: 1


def test_extinction_is_minus_log_transmittance_per_unit_distance():
    u = 2.5
    tf = wv.TransferFunction([(0, 0, 0, 0, 0.0), (1, 1, 1, 1, 0.9), (2, 1, 1, 1, 1.0)], unit_distance=u)
    s = np.array([0.0, 0.25, 0.5, 1.0])
    a = tf.opacity(s)
    np.testing.assert_allclose(tf.extinction(s), -np.log(1.0 - a) / u, rtol=1e-14, atol=0)  # log1p vs log
    assert tf.extinction(0.0) == 0.0  # exact
    # a = 1: the large finite value, never inf
    k1 = tf.extinction(2.0)
    assert np.isfinite(k1) and k1 == OPAQUE_OPTICAL_DEPTH / u == 1e6 / u  # exact
    # homogeneous slab: 1 - exp(-kappa * u) reproduces a over one unit distance
    np.testing.assert_allclose(1.0 - np.exp(-tf.extinction(0.5) * u), tf.opacity(0.5), rtol=1e-14)
    # independent of the curve: the helper itself
    assert extinction_from_opacity(0.5, 1.0) == pytest.approx(np.log(2.0), rel=1e-15)  # -ln(0.5)


def test_table_bakes_the_curve():
    tf = wv.TransferFunction(PTS)
    table, lo, hi = tf.table(size=21)
    assert (lo, hi) == (0.0, 20.0) and table.shape == (21, 4) and table.dtype == np.float32
    np.testing.assert_allclose(table, tf(np.linspace(0, 20, 21)), atol=1e-7)  # float32 rounding


# --- colour helpers and colormaps --------------------------------------------------------------

def test_srgb_linear_conversions():
    # IEC 61966-2-1 reference values: 0.5 sRGB -> 0.21404114 linear; the linear segment below 0.04045
    assert srgb_to_linear(0.5) == pytest.approx(0.214041140, abs=1e-9)
    assert srgb_to_linear(0.04) == pytest.approx(0.04 / 12.92, rel=1e-15)
    assert srgb_to_linear(1.0) == pytest.approx(1.0, abs=1e-15)
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(x)), x, atol=1e-12)  # inverse pair


@pytest.mark.parametrize("cmap", ["viridis", "gray", "magma_r"])
def test_from_colormap_colours_are_the_cmap_colours(cmap):
    lo, hi, n = 10.0, 30.0, 9
    tf = wv.TransferFunction.from_colormap(cmap, opacity="linear", range=(lo, hi), samples=n)
    xs = np.linspace(lo, hi, n)
    np.testing.assert_allclose(tf.points[:, 0], xs, rtol=0, atol=1e-12)  # control points at the samples
    ref = np.asarray(matplotlib.colormaps[cmap](np.linspace(0, 1, n)))[:, :3]
    np.testing.assert_allclose(tf.color(xs), ref, rtol=0, atol=1e-12)  # unchanged: shown as matplotlib shows it
    np.testing.assert_allclose(tf.opacity(xs), (xs - lo) / (hi - lo), atol=1e-12)  # "linear" shape


def test_from_colormap_with_opacity_points():
    tf = wv.TransferFunction.from_colormap("gray", opacity=[(0.0, 0.0), (50.0, 0.2), (100.0, 1.0)],
                                           range=(0.0, 100.0), samples=5)
    assert tf.opacity(25.0) == pytest.approx(0.1, abs=1e-12)  # hand lerp 0 -> 0.2
    assert tf.opacity(75.0) == pytest.approx(0.6, abs=1e-12)  # hand lerp 0.2 -> 1
    assert 50.0 in tf.points[:, 0]  # opacity control points are kept exactly


def test_opacity_shapes():
    for shape, at_half in (("linear", 0.5), ("linear_r", 0.5), ("flat", 0.5), ("sigmoid", 0.5)):
        tf = wv.TransferFunction.from_colormap("gray", opacity=shape, range=(0, 1), samples=3)
        assert tf.opacity(0.5) == pytest.approx(at_half, abs=1e-12)  # every shape is 0.5 at the centre
    tf = wv.TransferFunction.from_colormap("gray", opacity="linear_r", range=(0, 1), samples=3)
    assert tf.opacity(0.0) == pytest.approx(1.0, abs=1e-12) and tf.opacity(1.0) == pytest.approx(0.0, abs=1e-12)


# --- presets -----------------------------------------------------------------------------------

def test_required_presets_exist():
    assert REQUIRED_PRESETS <= set(wv.TransferFunction.presets())


@pytest.mark.parametrize("name", sorted(REQUIRED_PRESETS))
def test_preset_file_is_well_formed(name):
    spec = json.loads((_preset_dir() / f"{name}.json").read_text())
    assert set(spec) >= {"description", "unit_distance", "points"}
    assert isinstance(spec["description"], str) and spec["description"]
    assert 1.0 <= spec["unit_distance"] <= 5.0  # sensible for 64-256 voxels at spacing 1-4
    pts = np.array(spec["points"], dtype=np.float64)
    assert pts.ndim == 2 and pts.shape[1] == 5
    assert pts[0, 0] == 0.0 and pts[-1, 0] == 1.0  # spans [0, 1] exactly
    assert np.all(np.diff(pts[:, 0]) >= 0)  # sorted
    assert np.all((pts[:, 1:] >= 0) & (pts[:, 1:] <= 1))
    assert pts[0, 4] == 0.0  # empty space transparent: exact


@pytest.mark.parametrize("name", sorted(REQUIRED_PRESETS))
@pytest.mark.parametrize("rng", [(0.0, 1.0), (-1000.0, 3000.0)])
def test_preset_loads_stretched(name, rng):
    tf = wv.TransferFunction.preset(name, range=rng)
    lo, hi = rng
    assert tf.scalar_range == pytest.approx(rng, abs=1e-9)  # stretched onto the range (float64)
    assert np.all(np.diff(tf.points[:, 0]) >= 0)
    assert tf.opacity(lo) == 0.0 and tf.opacity(lo - 1.0) == 0.0  # a(0) = 0, clamped below: exact
    assert tf.max_opacity > 0.0
    tf2 = wv.TransferFunction.preset(name, range=rng, unit_distance=7.0)
    assert tf2.unit_distance == 7.0 and np.array_equal(tf2.points, tf.points)


def test_ct_presets_separate_air_tissue_bone_on_bundled_head():
    vol = assets.load_asset("ct_head_headsq.nrrd")
    air, tissue, bone = 100.0, 1000.0, 2000.0  # from the histogram of the bundled CT head (MANIFEST: 0-3926)
    for name in ("ct_bone", "ct_skin"):
        tf = wv.TransferFunction.preset(name, range=vol.scalar_range)
        a_air, a_tissue, a_bone = tf.opacity([air, tissue, bone])
        assert a_air == 0.0  # air transparent: exact
        assert 0.0 < a_tissue < 0.05  # soft tissue faint
        assert a_bone > 0.7  # bone dense: > 0.7 per unit_distance (3 world units), > 0.9 over 6
        assert np.all(tf.color(bone) > 0.85)  # bone white-ish (linear RGB)
    skin = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)
    # the air/tissue transition (~600) is a semi-opaque layer, denser than the tissue inside it
    assert 0.1 < skin.opacity(600.0) < 0.6
    assert skin.opacity(600.0) > 5 * skin.opacity(tissue)


def test_angio_preset_on_carotid():
    vol = assets.load_asset("mra_carotid.vti")
    tf = wv.TransferFunction.preset("angio", range=vol.scalar_range)
    assert tf.opacity(130.0) == 0.0  # background (median ~117-137): transparent, exact
    r, g, b = tf.color(300.0)
    assert r > g > b and tf.opacity(300.0) > 0.2  # vessels red


# --- argument checks ---------------------------------------------------------------------------

@pytest.mark.parametrize("points, exc, pattern", [
    ([(0, 0, 0, 0)], ValueError, r"points must have shape \(n, 5\)"),
    ([(0, 0, 0, 0, 0, 0)], ValueError, r"points must have shape \(n, 5\)"),
    ([], ValueError, r"points must have shape"),
    ([(1, 0, 0, 0, 0), (0, 0, 0, 0, 0)], ValueError, r"points must be sorted"),
    ([(0, 0, 0, 0, 0), (1, 1.5, 0, 0, 0)], ValueError, r"r, g, b, a of every point must lie in \[0, 1\]"),
    ([(0, 0, 0, 0, -0.1)], ValueError, r"r, g, b, a of every point"),
    ([(0, 0, 0, 0, np.nan)], ValueError, r"points must be finite"),
    ([(np.inf, 0, 0, 0, 0)], ValueError, r"points must be finite"),
    ([("a", 0, 0, 0, 0)], TypeError, r"points must be a sequence"),
    ([(0, 0, 0, 0, 0), (1e39, 1, 1, 1, 1)], ValueError, r"every scalar must lie in \[-3.403e\+38, 3.403e\+38\]"),
    ([(-1e39, 0, 0, 0, 0)], ValueError, r"every scalar must lie in"),
    ([(0, 0, 0, 0, 0), (1e-40, 1, 1, 1, 1)], ValueError, r"scalars 0 and 1e-40 are closer than 1e-30"),
    ([(1e-20, 0, 0, 0, 0), (1e-20, 1, 1, 1, 1), (1e-20 + 1e-31, 0, 0, 0, 0)], ValueError, r"closer than 1e-30"),
])
def test_bad_points(points, exc, pattern):
    with pytest.raises(exc, match=pattern):
        wv.TransferFunction(points)


@pytest.mark.parametrize("scale, gap", [(1.5e38, 1e37), (1e-30, 1e-30), (1e-20, 1e-30)])
@pytest.mark.parametrize("method", ["raycast", "shearwarp", "slicing2d", "slicing3d", "splatting"])
def test_float32_limits_of_the_scalars_render_finite(scale, gap, method):
    """At the limits the constructor allows (scalars up to 3.2e38 of float32's 3.4e38, distinct
    scalars 1e-30 apart), an opacity step from 0 to 1 over the data renders a finite image in
    [0, 1] with no overflow warning, by every method: the float32 slopes, bucket and table scales stay finite (the limits
    are MAX_SCALAR and MIN_SCALAR_GAP; beyond them, e.g. a 1e-40 gap, slopes overflow to inf). The
    third case's step is distinct in float64 but one float32 value."""
    import warnings

    data = (np.random.default_rng(3).random((12, 12, 12)) * 2.0 * scale).astype(np.float32)
    pts = [(0.0, 0.1, 0.2, 0.3, 0.0), (scale, 0.1, 0.2, 0.3, 0.0), (scale + gap, 1.0, 0.8, 0.6, 1.0),
           (2.0 * scale + 2.0 * gap, 1.0, 0.8, 0.6, 1.0)]
    vol = wv.Volume(data)
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=16, height=16)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        img = wv.render(vol, wv.TransferFunction(pts), cam, method=method)
    assert np.isfinite(img.rgba).all() and 0.0 <= img.rgba.min() and img.rgba.max() <= 1.0 + 1e-6
    assert img.rgba[..., 3].max() > 0.5  # the opaque part is seen (tolerance: a step to a = 1)


@pytest.mark.parametrize("u, exc", [(0.0, ValueError), (-1.0, ValueError), (np.nan, ValueError),
                                    ("1", TypeError), (True, TypeError)])
def test_bad_unit_distance(u, exc):
    with pytest.raises(exc, match="unit_distance"):
        wv.TransferFunction(PTS, unit_distance=u)


def test_bad_preset_and_colormap_arguments():
    with pytest.raises(ValueError, match=r"unknown preset 'nope'; valid: .*ct_bone"):
        wv.TransferFunction.preset("nope")
    with pytest.raises(TypeError, match="preset"):
        wv.TransferFunction.preset(3)
    with pytest.raises(ValueError, match="range"):
        wv.TransferFunction.preset("grayscale", range=(5.0, 5.0))
    with pytest.raises(ValueError, match="range"):
        wv.TransferFunction.preset("grayscale", range=(0.0, np.nan))
    with pytest.raises(ValueError, match="unit_distance"):
        wv.TransferFunction.preset("grayscale", unit_distance=0.0)
    with pytest.raises(ValueError, match=r"unknown colormap 'not_a_cmap'"):
        wv.TransferFunction.from_colormap("not_a_cmap")
    with pytest.raises(ValueError, match=r"unknown opacity 'wobbly'; valid: flat, linear"):
        wv.TransferFunction.from_colormap("gray", opacity="wobbly")
    with pytest.raises(ValueError, match="opacity points must be sorted"):
        wv.TransferFunction.from_colormap("gray", opacity=[(1, 0), (0, 1)])
    with pytest.raises(ValueError, match="opacity must be a sequence of"):
        wv.TransferFunction.from_colormap("gray", opacity=[0.1, 0.2])
    with pytest.raises(ValueError, match=r"range must have range\[0\] < range\[1\]"):
        wv.TransferFunction.from_colormap("gray", range=(1.0, 0.0))
    with pytest.raises(ValueError, match="samples"):
        wv.TransferFunction.from_colormap("gray", samples=1)


def test_max_opacity_on_intervals_matches_brute_force():
    """Empty-space skipping asks for the TF's max opacity on each macro cell's [lo, hi]. Reference:
    the max over the interval ends and every control point inside, by brute force; exact."""
    from warpvol.renderers import scene_params as _scene

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 300):
        xs = np.sort(rng.uniform(0.0, 1.0, n))
        alpha = rng.random(n) * (rng.random(n) < 0.5)
        tf = wv.TransferFunction(np.column_stack([xs, rng.random((n, 3)), alpha]))
        lo = rng.uniform(-0.2, 1.2, 500)
        hi = lo + rng.uniform(0.0, 0.3, 500)
        x, rgba = _scene.tf_points(tf)
        a = rgba[:, 3]
        expect = np.maximum(np.interp(lo, x, a), np.interp(hi, x, a))
        for xi, ai in zip(x, a):
            expect = np.where((lo <= xi) & (xi <= hi), np.maximum(expect, ai), expect)
        assert np.array_equal(_scene.tf_max_opacity_on(tf, lo, hi), expect)
