"""Gradient-magnitude opacity, 2-D transfer functions and the scalar x |grad f| histogram.

Order of evidence: a homogeneous ball seen through its centre against the closed form of the
gradient-gated opacity, then ``method="raycast"`` against the float64 reference
(``warpvol.reference``) on shaded and scattering scenes, then a 2-D TF that is constant in ``g``
against the 1-D TF it repeats, then the histogram of a linear ramp against its closed form.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol import reference
from warpvol.analysis.histogram import voxel_gradient_magnitude
from warpvol.scene.color import linear_transfer_function, srgb_to_linear

# float32 kernels against the float64 reference on the same discretisation: the earlier kernel
# tests bound this by 1e-5 per channel; the gradient adds six float32 reconstructions and a
# division per sample (relative 1e-6 of |grad f|), still far below 1e-4
KERNEL_TOL = 1e-4

POINTS = [(0.0, 1.0, 1.0, 1.0, 0.0), (1.0, 1.0, 1.0, 1.0, 0.2)]


def ball(n=23, radius=8.0):
    """A homogeneous ball: 1 on the voxels within ``radius`` of the centre voxel, 0 elsewhere."""
    c = (n - 1) / 2.0
    z, y, x = np.mgrid[0:n, 0:n, 0:n]
    return wv.Volume((((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) <= radius ** 2).astype(np.float32)), c


def blob(n=20):
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    c = np.array([0.42, 0.5, 0.57]) * (n - 1)
    data = np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) / (2.0 * (n / 6.0) ** 2))
    return wv.Volume(data.astype(np.float32), spacing=(1.0, 0.8, 1.2))


def blob_tf(**kw):
    return wv.TransferFunction([(0.0, 0.0, 0.0, 0.0, 0.0), (0.2, 0.2, 0.4, 1.0, 0.1), (1.0, 1.0, 0.8, 0.2, 0.4)], **kw)


# --- the homogeneous ball: the interior vanishes, the boundary remains --------------------------
def test_gradient_opacity_keeps_only_the_boundary_of_a_homogeneous_ball():
    vol, c = ball()
    gated = wv.TransferFunction(POINTS, gradient_opacity=[(0.0, 0.0), (0.1, 1.0)])
    plain = wv.TransferFunction(POINTS)
    # Orthographic down z: the middle pixel's ray runs along the voxel row through the centre
    cam = wv.Camera((c, c, -40.0), (c, c, c), view_up=(0, 1, 0), parallel_projection=True, parallel_scale=11.5,
                    width=5, height=5)
    kw = dict(step=0.05, early_termination=None)
    a_gated = float(wv.render(vol, gated, cam, **kw).alpha[2, 2])
    a_plain = float(wv.render(vol, plain, cam, **kw).alpha[2, 2])
    # Closed form along that row, u voxels inward from the last voxel outside the ball: f = u on the
    # ramp u in [0, 1], 1 deeper in. The lateral central differences cancel by symmetry, so
    # |grad f| = (f(u + 1) - f(u - 1)) / 2: 0.5 on the ramp, then (2 - u) / 2, 0 from u = 2 on.
    # With G = min(|g| / 0.1, 1) and a = 0.2 f per unit length, one side of the ball gives
    #   ramp (f = u, G = 1):                 int_0^1 -ln(1 - 0.2 u) du = (0.8 ln 0.8 + 0.2) / 0.2
    #   u in [1, 1.8] (f = 1, G = 1):        0.8 (-ln 0.8)
    #   u in [1.8, 2] (a = 0.2 G = 2 - u):  int_0^0.2 -ln(1 - v) dv = 0.8 ln 0.8 + 0.2
    ramp, deep, tail = (0.8 * np.log(0.8) + 0.2) / 0.2, 0.8 * -np.log(0.8), 0.8 * np.log(0.8) + 0.2
    shells = 1.0 - np.exp(-2.0 * (ramp + deep + tail))  # 0.4593
    whole = 1.0 - np.exp(-(2.0 * ramp + 16.0 * -np.log(0.8)))  # 0.9773: the ungated ball
    # Midpoint rule across the kinks of kappa(t) (u = 0, 1, 1.8 and 2, on both sides):
    # |d tau| <= sum |jump of kappa'| h^2 / 8 = 5.4 * 0.05^2 / 8 = 1.7e-3, times e^-tau = 0.54 in alpha
    midpoint = 5.4 * 0.05 ** 2 / 8.0 * 0.55
    assert abs(a_gated - shells) < midpoint, (a_gated, shells)
    assert abs(a_plain - whole) < midpoint, (a_plain, whole)
    assert a_gated < 0.5 * a_plain  # far below the ungated ball's
    # The reference integrates the same ray to float64
    o, d = cam.rays()
    ref, _ = reference.integrate_ray(vol, gated, o[2, 2], d[2, 2], **kw)
    assert abs(a_gated - ref[3]) < KERNEL_TOL
    # Empty-space skipping stays exact (G <= 1 only removes opacity), any thread count gives the same image
    img = wv.render(vol, gated, cam, **kw, threads=1)
    np.testing.assert_array_equal(img.rgba, wv.render(vol, gated, cam, **kw, threads=2).rgba)
    np.testing.assert_array_equal(img.rgba, wv.render(vol, gated, cam, **kw, threads=1,
                                                      empty_space_skipping=False).rgba)


# --- raycast against the reference -----------------------------------------------------------------
@pytest.mark.parametrize("case", ["gradient_opacity", "forward", "shaded", "scattering", "absorption", "back"])
def test_raycast_gradient_terms_match_the_reference(case):
    vol = blob()
    tf = blob_tf(gradient_opacity=[(0.0, 0.1), (0.05, 1.0), (0.1, 0.3)])
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=14, height=12)
    opts = {"gradient_opacity": {}, "forward": {"gradient": "forward"}, "shaded": {"shading": wv.Phong()},
            "scattering": {"model": "scattering", "ambient": 0.2, "shadow_step": 1.0},
            "absorption": {"model": "absorption"},
            "back": {"compositing": "back_to_front", "early_termination": None}}[case]
    opts.setdefault("early_termination", None)
    img = wv.render(vol, tf, cam, step=0.5, **opts)
    ref = reference.render(vol, tf, cam, step=0.5, **opts)
    np.testing.assert_allclose(img.rgba, ref.rgba, atol=KERNEL_TOL)
    opts.pop("gradient", None)  # an unshaded scalar-only TF has no use for it
    plain = wv.render(vol, blob_tf(), cam, step=0.5, **opts)
    assert np.abs(plain.alpha - img.alpha).max() > 0.05  # the gradient term changes the image


def test_tf2d_constant_in_g_equals_the_1d_tf():
    vol = blob()
    tf = blob_tf()
    # Nodes at 0, 0.2, ..., 1: the 1-D TF's control points (0, 0.2, 1) are among them, so its
    # piecewise-linear curve is exactly the bilinear table along s for any g
    s = np.linspace(0.0, 1.0, 6)
    table = np.repeat(tf(s)[:, None, :], 3, axis=1)
    tf2 = wv.TransferFunction2D(table, (0.0, 1.0), (0.0, 0.3))
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=12, height=12)
    a = wv.render(vol, tf2, cam, step=0.5)
    b = wv.render(vol, tf, cam, step=0.5)
    # The 1-D render reads a step table (error <= tf_table_tolerance 1e-5); the 2-D one is exact
    # float32: 1e-5 plus float32 rounding
    np.testing.assert_allclose(a.rgba, b.rgba, atol=2e-5)
    # The reference classifies both in float64: bilinear rows equal to linear interpolation to rounding
    np.testing.assert_allclose(reference.render(vol, tf2, cam, step=0.5).rgba,
                               reference.render(vol, tf, cam, step=0.5).rgba, atol=1e-12)


def test_tf2d_that_varies_in_g_matches_the_reference_and_is_bilinear():
    vol = blob()
    table = np.zeros((4, 3, 4))
    table[..., 0] = np.linspace(0, 1, 4)[:, None]
    table[..., 1] = np.linspace(0, 1, 3)[None, :]
    table[..., 2] = 0.5
    table[..., 3] = np.array([[0.0, 0.0, 0.0], [0.0, 0.2, 0.4], [0.1, 0.3, 0.0], [0.2, 0.6, 0.1]])
    tf2 = wv.TransferFunction2D(table, (0.1, 0.9), (0.0, 0.12))
    # Bilinear at node corners, clamped outside: exact values
    assert tf2.evaluate(0.1 + 0.8 / 3.0, 0.06)[3] == pytest.approx(0.2)
    assert tf2.evaluate(0.5, 0.03)[3] == pytest.approx(0.25 * (0.0 + 0.2 + 0.1 + 0.3))  # cell centre
    assert tf2.evaluate(5.0, 9.0)[3] == pytest.approx(0.1) and tf2.evaluate(-1.0, -1.0)[3] == 0.0
    assert tf2.evaluate(np.nan, 0.0)[3] == 0.0
    cam = wv.Camera.orbit(vol, azimuth=60.0, elevation=-20.0, width=12, height=12)
    img = wv.render(vol, tf2, cam, step=0.5, early_termination=None, threads=1)
    np.testing.assert_allclose(img.rgba, reference.render(vol, tf2, cam, step=0.5).rgba, atol=KERNEL_TOL)
    np.testing.assert_array_equal(img.rgba, wv.render(vol, tf2, cam, step=0.5, early_termination=None,
                                                      threads=2).rgba)
    assert img.alpha.max() > 0.2


def test_color_space_linear_carries_the_gradient_terms():
    vol = blob()
    tf = blob_tf(gradient_opacity=[(0.0, 0.0), (0.08, 1.0)])
    lin = linear_transfer_function(tf)
    np.testing.assert_array_equal(lin.gradient_opacity, tf.gradient_opacity)
    np.testing.assert_allclose(lin.points[:, 1:4], srgb_to_linear(tf.points[:, 1:4]), atol=0)
    cam = wv.Camera.orbit(vol, width=10, height=10)
    np.testing.assert_array_equal(wv.render(vol, tf, cam, color_space="linear").rgba,
                                  wv.render(vol, lin, cam).rgba)
    tf2 = wv.TransferFunction2D(np.full((2, 2, 4), 0.5), (0, 1), (0, 1), unit_distance=2.0)
    lin2 = linear_transfer_function(tf2)
    np.testing.assert_allclose(lin2.table[..., :3], srgb_to_linear(0.5), atol=0)
    assert lin2.table[0, 0, 3] == 0.5 and lin2.gradient_range == (0.0, 1.0) and lin2.unit_distance == 2.0
    assert lin.key != tf.key and wv.TransferFunction(tf.points).key != tf.key  # caches see the gradient terms


# --- what cannot classify by the gradient rejects it ---------------------------------------------------
def test_methods_models_and_classifications_without_gradient_terms_reject_them():
    vol = blob(12)
    cam = wv.Camera.orbit(vol, width=8, height=8)
    tf = blob_tf(gradient_opacity=[(0.0, 0.0), (0.1, 1.0)])
    tf2 = wv.TransferFunction2D(np.full((2, 2, 4), 0.3), (0, 1), (0, 1))
    for method in ("slicing2d", "slicing3d"):  # they classify slice samples: integrating models only
        with pytest.raises(ValueError, match="applies to models emission_absorption, absorption, emission"):
            wv.render(vol, tf2, cam, method=method, model="mip")
        with pytest.raises(ValueError, match="gradient"):  # no gradient option: central differences
            wv.render(vol, tf, cam, method=method, gradient="forward")
    with pytest.raises(ValueError, match="applies to models emission_absorption, absorption, emission, scattering"):
        wv.render(vol, tf, cam, model="mip")
    with pytest.raises(ValueError, match="applies to models"):
        wv.render(vol, tf2, cam, method="splatting", model="minip")
    with pytest.raises(ValueError, match="needs classification='post' or 'pre'"):
        wv.render(vol, tf2, cam, classification="preintegrated")
    with pytest.raises(ValueError, match="needs classification='pre' with method 'shearwarp'"):
        wv.render(vol, tf, cam, method="shearwarp", classification="post")
    with pytest.raises(ValueError, match="needs classification='post' or 'pre'"):
        reference.render(vol, tf, cam, classification="preintegrated")
    with pytest.raises(ValueError, match="gradient"):
        wv.render(vol, tf, cam, gradient="sobel")
    with pytest.raises(ValueError, match="gradient"):  # splatting has no gradient option: central differences
        wv.render(vol, tf, cam, method="splatting", gradient="forward")


def test_auto_renders_gradient_terms_within_its_tolerance():
    # method="auto" tries every method's settings; with gradient terms the pre-integrated ones are
    # skipped (they tabulate by the scalar alone) and the rest compete. The choice must meet the
    # tolerance against a converged ray cast (step h_v/20, no termination): measured 1.0e-3 at 0.01.
    vol = blob(16)
    tf = blob_tf(gradient_opacity=[(0.0, 0.0), (0.1, 1.0)])
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=16, height=16)
    img = wv.render(vol, tf, cam, method="auto", tolerance=0.01)
    skipped = [c for c in img.info["auto"]["candidates"] if "skipped" in c]
    assert skipped and all(c["spec"].get("classification") == "preintegrated" for c in skipped)
    converged = wv.render(vol, tf, cam, step=0.04, early_termination=None)
    assert wv.metrics.rmse(img.rgba, converged.rgba) <= 0.01


# --- pre-classification: each voxel by |grad f| at its centre -------------------------------------
@pytest.mark.parametrize("scheme", ["central", "forward"])
def test_preclassified_gradient_terms_match_the_reference(scheme):
    vol = blob()
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=14, height=12)
    table = np.random.default_rng(1).uniform(0.0, 0.5, (5, 4, 4))
    for tf in (blob_tf(gradient_opacity=[(0.0, 0.1), (0.05, 1.0), (0.1, 0.3)]),
               wv.TransferFunction2D(table, (0.0, 1.0), (0.0, 0.12))):
        kw = dict(step=0.5, classification="pre", gradient=scheme)
        img = wv.render(vol, tf, cam, **kw, early_termination=None, threads=1)
        np.testing.assert_allclose(img.rgba, reference.render(vol, tf, cam, **kw).rgba, atol=KERNEL_TOL)
        np.testing.assert_array_equal(img.rgba, wv.render(vol, tf, cam, **kw, early_termination=None,
                                                          threads=2).rgba)


# shearwarp and splatting interpolate extinction-weighted voxels, raycast's pre-classification
# opacity-weighted ones: measured on this blob at 16 x 16, the images differ by RMSE 0.0028 / 0.0033
# without a gradient term and 0.0026 / 0.0024 with this one (which changes the image by RMSE 0.08).
# The bound 0.005 is 1.5x the larger baseline: the gradient term adds no disagreement of its own
OBJECT_ORDER_RMSE_TOL = 0.005


@pytest.mark.parametrize("method", ["shearwarp", "splatting"])
def test_object_order_methods_classify_voxels_by_their_gradient(method):
    vol = blob()
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=16, height=16)
    tf = blob_tf(gradient_opacity=[(0.0, 0.1), (0.05, 1.0), (0.1, 0.3)])
    img = wv.render(vol, tf, cam, method=method, early_termination=None, threads=1)
    pre = wv.render(vol, tf, cam, classification="pre", early_termination=None)
    plain = wv.render(vol, blob_tf(), cam, method=method, early_termination=None)
    assert float(np.sqrt(np.mean((img.rgba - pre.rgba) ** 2))) < OBJECT_ORDER_RMSE_TOL
    assert float(np.sqrt(np.mean((img.rgba - plain.rgba) ** 2))) > 10 * OBJECT_ORDER_RMSE_TOL
    np.testing.assert_array_equal(img.rgba, wv.render(vol, tf, cam, method=method, early_termination=None,
                                                      threads=2).rgba)
    # A 2-D TF constant in g is the 1-D TF, to float32 rounding of the bilinear lookup (1 ulp of 1);
    # both classified exactly (shear-warp's classification table is for 1-D TFs only)
    s = np.linspace(0.0, 1.0, 6)
    tf2 = wv.TransferFunction2D(np.repeat(blob_tf()(s)[:, None, :], 3, axis=1), (0.0, 1.0), (0.0, 0.3))
    exact = {"tf_table_tolerance": None} if method == "shearwarp" else {}
    np.testing.assert_allclose(wv.render(vol, tf2, cam, method=method).rgba,
                               wv.render(vol, blob_tf(), cam, method=method, **exact).rgba, atol=1e-6)


def rmse(a, b):
    return float(np.sqrt(np.mean((a.rgba - b.rgba) ** 2)))


def graded_tf2d():
    """The 1-D blob TF's colours tinted along g, its opacity times 0.2, 1, 0.4 at g = 0, 0.06, 0.12
    (transparent at s = 0, so the box itself stays invisible)."""
    table = np.repeat(blob_tf()(np.linspace(0.0, 1.0, 6))[:, None, :], 3, axis=1)
    table[..., 3] *= np.array([0.2, 1.0, 0.4])
    table[..., 0] = np.linspace(0.2, 1.0, 6)[:, None] * np.array([1.0, 0.5, 0.2])
    return wv.TransferFunction2D(table, (0.0, 1.0), (0.0, 0.12))


# slicing2d / slicing3d classify each slice sample by (s, g): the scalar and the per-voxel |grad f|
# filtered with the same bilinear / trilinear weights. The bound against raycast's pre-classification
# (each voxel classified by its own (s, |grad f|), then interpolated) comes from the method's own
# error on the same scene with the 1-D TF, measured in the test (``base``):
# - nearest: every method classifies the nearest voxel's (s, |grad f|) exactly as the 1-D TF
#   classifies its s, so the images differ only in where the samples fall, which ``base`` measures
#   (the gradient terms here only scale opacity down, by factors <= 1): bound 1 x base (measured
#   0.56 / 0.65 x base for slicing2d, 0.60 / 0.68 x for slicing3d, gradient_opacity / TF2D; base
#   0.0046 / 0.0044);
# - trilinear: ``base`` holds the sample positions and the scalar's classification order
#   (interpolate then classify against classify then interpolate); the gradient term adds that
#   order once more for g: bound 2 x base (measured 1.04 / 0.89 x for slicing2d, 1.55 / 1.14 x for
#   slicing3d; base 0.0022 / 0.0024). Either term changes the image by RMSE 0.07 to 0.08 (> 10 x bound).
SLICING_BOUND = {"nearest": 1.0, "trilinear": 2.0}


@pytest.mark.parametrize("method", ["slicing2d", "slicing3d"])
def test_slicing_classifies_samples_by_the_filtered_gradient(method):
    vol = blob()
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=16, height=16)
    plain_tf = blob_tf()
    for interp, factor in SLICING_BOUND.items():
        plain = wv.render(vol, plain_tf, cam, method=method, interpolation=interp)
        base = rmse(plain, wv.render(vol, plain_tf, cam, classification="pre", interpolation=interp,
                                     early_termination=None))
        tol = factor * base
        for tf in (blob_tf(gradient_opacity=[(0.0, 0.1), (0.05, 1.0), (0.1, 0.3)]), graded_tf2d()):
            img = wv.render(vol, tf, cam, method=method, interpolation=interp, threads=1)
            pre = wv.render(vol, tf, cam, classification="pre", interpolation=interp, early_termination=None)
            assert rmse(img, pre) < tol, (interp, tf, rmse(img, pre), base)
            assert rmse(img, plain) > 10 * tol  # the gradient term changes the image
            np.testing.assert_array_equal(img.rgba, wv.render(vol, tf, cam, method=method, interpolation=interp,
                                                              threads=2).rgba)
    # NaN voxels are no material in the gradient texture too (its weights drop them as the scalar's)
    data = vol.data.copy()
    data[8:11, 8:11, 8:11] = np.nan
    holed = wv.Volume(data, spacing=vol.spacing)
    go = blob_tf(gradient_opacity=[(0.0, 0.1), (0.05, 1.0), (0.1, 0.3)])
    img = wv.render(holed, go, cam, method=method, threads=1)
    assert np.isfinite(img.rgba).all()
    np.testing.assert_array_equal(img.rgba, wv.render(holed, go, cam, method=method, threads=2).rgba)
    # A 2-D TF constant in g is the 1-D TF, to float32 rounding of the bilinear lookup (1 ulp of 1);
    # the 1-D TF classified exactly (slicing3d's step table would add its own 1e-5 bound)
    s = np.linspace(0.0, 1.0, 6)
    tf2 = wv.TransferFunction2D(np.repeat(plain_tf(s)[:, None, :], 3, axis=1), (0.0, 1.0), (0.0, 0.3))
    exact = {"tf_table_tolerance": None} if method == "slicing3d" else {}
    np.testing.assert_allclose(wv.render(vol, tf2, cam, method=method).rgba,
                               wv.render(vol, plain_tf, cam, method=method, **exact).rgba, atol=1e-6)


@pytest.mark.parametrize("go, match", [([(0.0, 0.5), (0.0, 1.0)], "strictly increasing"),
                                       ([(0.2, 0.5), (0.1, 1.0)], "strictly increasing"),
                                       ([(-0.1, 0.5)], r"g must lie in \[0, 3.403e\+38\]"),
                                       ([(0.0, 0.5), (1e39, 1.0)], r"g must lie in \[0, 3.403e\+38\]"),
                                       ([(0.0, 1.5)], r"factor must lie in \[0, 1\]"),
                                       ([(0.0, -0.1)], r"factor must lie in \[0, 1\]"),
                                       ([0.1, 0.2], "shape"),
                                       ([(0.0, np.nan)], "finite")])
def test_bad_gradient_opacity_is_a_value_error_naming_it(go, match):
    with pytest.raises(ValueError, match="gradient_opacity") as err:
        wv.TransferFunction(POINTS, gradient_opacity=go)
    assert err.match(match)


@pytest.mark.parametrize("args, match", [((np.zeros((3, 4)), (0, 1), (0, 1)), "table must have shape"),
                                         ((np.zeros((1, 2, 4)), (0, 1), (0, 1)), "table must have shape"),
                                         ((np.zeros((2, 2, 3)), (0, 1), (0, 1)), "table must have shape"),
                                         ((np.full((2, 2, 4), 1.2), (0, 1), (0, 1)), "table"),
                                         ((np.zeros((2, 2, 4)), (1, 0), (0, 1)), "scalar_range"),
                                         ((np.zeros((2, 2, 4)), (0, 1), (-1, 1)), "gradient_range"),
                                         ((np.zeros((2, 2, 4)), (0, 1), (2, 2)), "gradient_range"),
                                         ((np.zeros((2, 2, 4)), (0, 1e39), (0, 1)), r"scalar_range must lie in"),
                                         ((np.zeros((2, 2, 4)), (0, 1), (0, 1e39)), r"gradient_range must lie in"),
                                         ((np.zeros((3, 2, 4)), (0, 1e-30), (0, 1)), r"scalar_range .* closer than"),
                                         ((np.zeros((2, 5, 4)), (0, 1), (0, 2e-30)), r"gradient_range .* closer than")])
def test_bad_tf2d_is_a_value_error_naming_the_argument(args, match):
    with pytest.raises(ValueError, match=match):
        wv.TransferFunction2D(*args)


# --- the histogram -----------------------------------------------------------------------------------
def test_histogram2d_of_a_linear_ramp():
    # f = 3 x_world with spacing 0.5 along x: |grad f| = 3 inside; the two border voxels of each row
    # have one neighbour clamped to themselves, so a central difference of half: 1.5
    nz, ny, nx = 4, 5, 9
    x = np.arange(nx) * 0.5
    data = np.broadcast_to(3.0 * x, (nz, ny, nx)).astype(np.float64).copy()
    data[0, 0, 4] = np.nan  # excluded, and read as 0 by its neighbours' differences
    vol = wv.Volume(data, spacing=(0.5, 1.0, 1.0))
    gm = voxel_gradient_magnitude(vol)
    assert gm[1, 2, 3] == pytest.approx(3.0) and gm[1, 2, 0] == pytest.approx(1.5)
    h = wv.histogram2d(vol, bins=(6, 4), gradient_range=(0.0, 4.0))
    assert h.counts.shape == (6, 4) and h.counts.dtype == np.int64
    np.testing.assert_allclose(h.gradient_edges, [0.0, 1.0, 2.0, 3.0, 4.0])
    counts_g = h.counts.sum(axis=0)
    interior = nz * ny * (nx - 2)
    # The NaN voxel (0, 0, 4) reads as 0 for its neighbours: (0, 0, 3) gets (0 - 3) / 1, |g| = 3, still
    # in the bin [3, 4]; (0, 0, 5) gets (9 - 0) / 1 = 9, and (0, 1, 4), (1, 0, 4) a lateral 6 / 2 on top
    # of 3 (|g| = 4.24): outside the range, not counted, like the NaN voxel itself
    assert counts_g[3] == interior - 4
    assert counts_g[1] == 2 * nz * ny  # 1.5: the border voxels
    assert h.counts.sum() == nz * ny * nx - 4
    # Scalar axis: 9 equal steps of 1.5 over [0, 12]
    assert h.scalar_edges[0] == 0.0 and h.scalar_edges[-1] == 12.0
    assert wv.histogram2d(vol, bins=5, gradient="forward").counts.shape == (5, 5)


def test_histogram2d_plot_and_bad_input():
    import matplotlib

    matplotlib.use("Agg")
    vol = blob(10)
    h = wv.histogram2d(vol, bins=8)
    ax = h.plot()
    assert ax.get_xlabel() == "scalar" and ax.collections  # the mesh is drawn
    assert h.counts.sum() == vol.data.size
    with pytest.raises(ValueError, match="bins"):
        wv.histogram2d(vol, bins=(4, 4, 4))
    with pytest.raises(ValueError, match="bins"):
        wv.histogram2d(vol, bins=0)
    with pytest.raises(ValueError, match="gradient"):
        wv.histogram2d(vol, gradient="sobel")
    with pytest.raises(ValueError, match="scalar_range"):
        wv.histogram2d(vol, scalar_range=(1.0, 0.0))


def test_presets_and_colormaps_carry_gradient_opacity(tmp_path, monkeypatch):
    import json

    from warpvol.scene import transfer

    (tmp_path / "edges.json").write_text(json.dumps({"points": [[0, 1, 1, 1, 0], [1, 1, 1, 1, 0.5]],
                                                     "gradient_opacity": [[0.0, 0.0], [0.1, 1.0]]}))
    monkeypatch.setattr(transfer, "_preset_dir", lambda: tmp_path)
    tf = wv.TransferFunction.preset("edges", range=(0.0, 200.0))
    # Stretching the scalar axis by 200 stretches |grad f| by 200 too: g = 0.1 -> 20 per world unit
    np.testing.assert_allclose(tf.gradient_opacity, [[0.0, 0.0], [20.0, 1.0]], rtol=0, atol=0)
    assert tf.gradient_factor(10.0) == pytest.approx(0.5) and tf.gradient_factor(99.0) == 1.0
    cm = wv.TransferFunction.from_colormap("gray", "linear", (0.0, 1.0), gradient_opacity=[(0.0, 0.5)])
    assert cm.needs_gradient and cm.evaluate(1.0, 3.0)[3] == pytest.approx(0.5)
    assert "gradient_opacity=1 points" in repr(cm)
