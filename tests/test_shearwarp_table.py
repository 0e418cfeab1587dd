"""Shear-warp's classification table (``tf_table_tolerance``, ``renderers/extinction_table.py``).

References: the closed form ``v(s) = (kappa c, kappa)(s)``, ``kappa = -ln(1 - a(s)) / u``, in float64
(``extinction_table.closed_form``) for the stack; the exact stack (``tf_table_tolerance=None``) for
exact cells (bit for bit) and for images (within the bound propagated through compositing). Volumes
<= 32^3, images <= 32^2.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import extinction_table as et
from warpvol.renderers import shearwarp as sw

TFS = {
    # zero below 0.3, a jump in colour at 0.6
    "step": wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.4),
                                 (0.6, 0.2, 0.5, 1, 0.5), (1.0, 1, 0, 0, 0.8)], unit_distance=0.5),
    # a colormap (many colour breakpoints) with a steep, nearly opaque end
    "colormap": wv.TransferFunction.from_colormap("viridis", opacity=((0.0, 0.0), (0.1, 0.0), (0.5, 0.3), (0.9, 0.97)),
                                                  range=(0.0, 1.0), unit_distance=0.05),
    # opaque at a control point: the cells next to it are exact
    "opaque": wv.TransferFunction([(0.2, 1, 0.5, 0.2, 0.0), (0.7, 0.5, 1, 0.5, 1.0), (0.9, 0, 0, 1, 0.1)]),
}


def scalar_volume(tf, shape=(32, 32, 32)):
    """Every scalar of a dense ramp over the TF's range and beyond it, the control points and their
    float32 neighbours, in a volume with a block of NaN voxels (shuffled, seed 0)."""
    xs = np.asarray(tf.points)[:, 0]
    n = int(np.prod(shape))
    x32 = xs.astype(np.float32)
    special = np.concatenate([x32, np.nextafter(x32, np.float32(-np.inf)), np.nextafter(x32, np.float32(np.inf))])
    ramp = np.linspace(xs[0] - 0.1, xs[-1] + 0.1, n - special.size, dtype=np.float64).astype(np.float32)
    data = np.random.default_rng(0).permutation(np.concatenate([ramp, special])).reshape(shape)
    data[:2, :3, :4] = np.nan
    return wv.Volume(data)


@pytest.mark.parametrize("name", sorted(TFS))
def test_table_stack_within_its_bound(name):
    """The table stack against the float64 closed form: every voxel in a table cell within
    ``info["max_error"]`` (per channel, ``u |v~ - v|``), which is <= the tolerance; voxels in exact
    cells, beyond the end points' clamp and NaN voxels equal the exact stack bit for bit (the table's
    end values are the clamp's, rounded once: within the bound too)."""
    wp = _device.warp()
    tf = TFS[name]
    vol = scalar_volume(tf)
    table, info = et.build(tf, 1e-5)
    assert 0 < info["max_error"] <= 1e-5 and info["size"] in et.SIZES
    assert 0 < info["exact_cells"] <= et.MAX_EXACT_FRACTION * (info["size"] - 1) or info["size"] == et.SIZES[-1]
    got = sw._permuted_classified(wp, vol, tf, 2, "cpu", 2, 1e-5)[0].numpy().reshape(-1, 4)
    exact = sw._permuted_classified(wp, wv.Volume(vol.data), tf, 2, "cpu", 2, None)[0].numpy().reshape(-1, 4)
    s = vol.data.reshape(-1)  # principal axis z: the stack is in the volume's own order
    valid = np.isfinite(s)
    lo, hi, inv_h = np.float32(table["lo"]), np.float32(table["hi"]), np.float32(table["inv_h"])
    with np.errstate(invalid="ignore"):
        t = (s - lo) * inv_h  # the kernel's float32 index
        inside = valid & (s > lo) & (s < hi)
    cell = np.minimum(np.where(inside, t, 0).astype(np.int64), table["size"] - 2)
    in_exact = inside & (table["cells"].reshape(-1, 2, 4)[cell, 0, 3] < 0)
    np.testing.assert_array_equal(got[in_exact | ~valid], exact[in_exact | ~valid])  # tolerance 0
    ref = et.closed_form(tf, np.where(valid, s, 0.0))
    err = tf.unit_distance * np.abs(got - ref)[valid & ~in_exact]
    assert err.max() <= info["max_error"]
    assert err.max() > 0  # a table, not the exact path
    assert (inside & ~in_exact).mean() > 0.5  # most voxels come from the table


def test_table_images_within_propagated_bound():
    """Reference: the exact stack's image (``tf_table_tolerance=None``), both with the exact ``exp``
    (``opacity_tolerance=None``) and without early termination (a cut-off may move by one sample).
    Per voxel ``u |v~ - v| <= e = max_error + e_x`` (``e_x`` the exact stack's own measured float32
    error against the closed form). A sample of length ``l`` has ``alpha = 1 - exp(-kappa l)``
    (``|d alpha / d kappa| <= l``) and premultiplied colour ``(kappa c) l G(kappa l)`` (``|G| <= 1``,
    ``|G'| <= 1/2``): ``|d alpha| <= d = l e / u`` and ``|d (c alpha)| <= d (1 + K l / 2)``, ``K`` the
    largest ``|kappa c|``. Front to back over ``N`` samples a pixel moves by at most ``N d (1 + K l /
    2 + C)`` (``C`` the largest ``|c|``; each alpha also scales what lies behind it); the warp is a
    convex combination. Plus 1e-6 for the two composites' float32 rounding. Also the threads=1 /
    threads=3 images are bit-identical, and ``info["tf_table"]`` records the bound."""
    tf = TFS["step"]
    vol = wv.Volume(np.random.default_rng(1).random((24, 20, 22)).astype(np.float32), spacing=(0.9, 1.0, 1.1))
    wp = _device.warp()
    for cam in (wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=32, height=30, parallel_projection=True),
                wv.Camera.orbit(vol, azimuth=120.0, elevation=-25.0, width=30, height=32)):
        kw = dict(method="shearwarp", early_termination=None, opacity_tolerance=None)
        img = wv.render(vol, tf, cam, threads=2, **kw)
        ref = wv.render(wv.Volume(vol.data, spacing=vol.spacing), tf, cam, tf_table_tolerance=None, threads=2, **kw)
        assert np.array_equal(img.rgba, wv.render(wv.Volume(vol.data, spacing=vol.spacing), tf, cam, threads=1,
                                                  **kw).rgba)
        assert np.array_equal(img.rgba, wv.render(wv.Volume(vol.data, spacing=vol.spacing), tf, cam, threads=3,
                                                  **kw).rgba)
        info = img.info["tf_table"]
        assert ref.info["tf_table"] == {"size": 0, "reason": "off"}
        c = img.info["principal_axis"]
        exact = sw._permuted_classified(wp, wv.Volume(vol.data, spacing=vol.spacing), tf, c, "cpu", 2)[0].numpy()
        order = sw._permutation(c)[2]
        truth = et.closed_form(tf, vol.data.transpose(order)).reshape(exact.shape)
        e_x = tf.unit_distance * float(np.abs(exact - truth).max())
        length = sw._max_length(_geometry(vol, cam), vol)
        assert info["sample_error_bound"] == pytest.approx(info["max_error"] * length / tf.unit_distance, rel=1e-12)
        d = length * (info["max_error"] + e_x) / tf.unit_distance
        big_k = float(np.abs(truth[..., :3]).max())
        colour = float(np.abs(np.asarray(tf.points)[:, 1:4]).max())
        bound = vol.dimensions[c] * d * (1 + big_k * length / 2 + colour) + 1e-6
        diff = float(np.abs(img.rgba - ref.rgba).max())
        assert 0 < diff <= bound, (diff, bound)


def _geometry(vol, cam):
    if cam.parallel_projection:
        return sw._orthographic_setup(vol, cam, sw.principal_axis(vol, cam))
    return sw._perspective_setup(vol, cam, sw._perspective_axis(vol, cam))


def test_table_option_checks_and_exact_cases():
    """``tf_table_tolerance``: a positive real <= 1 or None; it applies to ``classification="pre"``
    (ValueError naming it for "post" and the projections). A TF with gradient terms and a constant
    TF are classified exactly: the image equals ``tf_table_tolerance=None``'s bit for bit."""
    vol = wv.Volume(np.random.default_rng(2).random((10, 9, 8)).astype(np.float32))
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=12, height=12)
    tf = TFS["step"]
    for bad, err in ((0.0, ValueError), (2.0, ValueError), ("x", TypeError)):
        with pytest.raises(err, match="tf_table_tolerance"):
            wv.render(vol, tf, cam, method="shearwarp", tf_table_tolerance=bad)
    for opts in ({"classification": "post"}, {"model": "mip"}):
        with pytest.raises(ValueError, match="tf_table_tolerance"):
            wv.render(vol, tf, cam, method="shearwarp", tf_table_tolerance=1e-4, **opts)
        assert wv.render(vol, tf, cam, method="shearwarp", **opts).info["options"]["tf_table_tolerance"] is None
    graded = wv.TransferFunction([tuple(p) for p in tf.points], gradient_opacity=[(0.0, 0.2), (0.5, 1.0)])
    flat = wv.TransferFunction([(0.5, 1, 0.5, 0.2, 0.3)])
    for t in (graded, flat):
        img = wv.render(vol, t, cam, method="shearwarp")
        assert img.info["tf_table"]["size"] == 0
        assert np.array_equal(img.rgba, wv.render(wv.Volume(vol.data), t, cam, method="shearwarp",
                                                  tf_table_tolerance=None).rgba)
