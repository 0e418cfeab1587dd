"""The highlight ``y^p`` by squaring (``shading.highlight``) and its bound against ``powf``.

Closed form first: ``highlight`` against numpy's float64 ``y**p`` (within 1 float32 ulp: the float64
chain's relative error is under ``2^-36``, ``shading`` module docstring). Then whole images: the
squared highlight against the ``powf`` one (``shading.HIGHLIGHT = "pow"``) per pixel within
``shading.highlight_bound`` for each kernel that shades, and the same image for any thread count.
(Against the float64 reference, shaded images are checked in ``test_raycast_vs_reference``.)
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels import shading
from warpvol.renderers import gradient_cache, raycast

from test_raycast_fast_path import blob_scene

wp.set_module_options({"enable_backward": False})


@wp.kernel
def probe_highlight_kernel(ys: wp.array(dtype=float), p: float, power: int, out: wp.array(dtype=float),
                           out_pow: wp.array(dtype=float)):
    q = wp.tid()
    out[q] = shading.highlight(ys[q], p, power)
    out_pow[q] = wp.pow(ys[q], p)


def _highlight(ys, p, power):
    out = wp.zeros(len(ys), dtype=float, device="cpu")
    out_pow = wp.zeros(len(ys), dtype=float, device="cpu")
    wp.launch(probe_highlight_kernel, len(ys), inputs=[wp.array(ys, dtype=float, device="cpu"), float(p), power,
                                                       out, out_pow], device="cpu")
    return out.numpy(), out_pow.numpy()


def test_highlight_by_squaring_is_within_one_ulp_of_float64():
    rng = np.random.default_rng(3)
    one_up = np.nextafter(np.float32(1.0), np.float32(2.0))  # |n.h| may round a little over 1
    ys = np.concatenate([rng.random(20000), 1.0 - 1e-3 * rng.random(5000), 1e-3 * rng.random(500),
                         [0.0, 1.0, one_up, 0.5, 2.0 ** -20]]).astype(np.float32)
    for p in (1, 2, 3, 8, 32, 33, 127, 1000, 65535, 65536):
        got, _ = _highlight(ys, p, shading.highlight_power(p))
        exact = ys.astype(np.float64) ** p
        ulp = np.spacing(exact.astype(np.float32)).astype(np.float64)  # float32 ulp at y^p (subnormal: 2^-149)
        # Bound: float64 chain within 2^-36 relative, one rounding to float32 -> within 1 ulp (measured 0.5:
        # correctly rounded on every input here)
        err = np.abs(got - exact) / ulp
        assert err.max() <= 1.0, (p, err.max())
        assert got[-5] == 0.0 and got[-4] == 1.0  # 0^p and 1^p exactly
    # power 0 is the powf route: wp.pow's bits (tolerance 0: the same call)
    for p in (2.5, 32.0):
        got, pw = _highlight(ys, p, 0)
        assert np.array_equal(got, pw), p


def test_highlight_power_picks_squaring_for_integer_shininess(monkeypatch):
    assert [shading.highlight_power(p) for p in (1.0, 3.0, 32.0, 65536.0)] == [1, 3, 32, 65536]
    assert [shading.highlight_power(p) for p in (2.5, 32.000001, 65537.0, float("inf"))] == [0, 0, 0, 0]
    monkeypatch.setattr(shading, "HIGHLIGHT", "pow")
    assert shading.highlight_power(32.0) == 0
    monkeypatch.setattr(shading, "HIGHLIGHT", "fast")
    with pytest.raises(ValueError, match="HIGHLIGHT must be 'squaring' or 'pow'"):
        shading.highlight_power(32.0)


def test_highlight_bound_closed_form():
    # u (7 (k_s + L) + 2 (L + 1) (n + 1)), L = (k_a + k_d) c_max + k_s: Phong() is 0.1, 0.7, 0.3 -> L = 1.1
    assert shading.highlight_bound(0.1, 0.7, 0.3, 1.0, 99) == pytest.approx(2.0 ** -24 * (7 * 1.4 + 2 * 2.1 * 100))


CAMERAS = (dict(azimuth=35, elevation=20, width=29, height=23),
           dict(azimuth=-70, elevation=50, width=24, height=24, parallel_projection=True))
SHINY = wv.Phong(specular=0.9, shininess=3.0)
GLOSS = wv.Phong(ambient=0.0, diffuse=0.0, specular=1.0, shininess=8.0)  # lit = k_s y^p: every highlight shows
KERNELS = [  # (options, the kernel that must run)
    ({}, "raycast_shaded_packed_kernel"),
    ({"shading": GLOSS}, "raycast_shaded_packed_kernel"),
    ({"shading": GLOSS, "compositing": "back_to_front", "early_termination": None}, "raycast_kernel"),
    ({"shading": SHINY, "tf_table_tolerance": None}, "raycast_shaded_packed_kernel"),
    ({"shading": wv.Phong(specular=0.9, shininess=100.0), "gradient": "forward"}, "raycast_shaded_kernel"),
    ({"compositing": "back_to_front", "early_termination": None}, "raycast_kernel"),
    ({"classification": "pre", "shading": SHINY}, "raycast_kernel"),
    ({"model": "isosurface", "level": 0.5, "shading": SHINY}, "raycast_kernel"),
]


def _render(vol, tf, cam, highlight, **kw):
    kw.setdefault("shading", wv.Phong())
    with pytest.MonkeyPatch.context() as m:
        m.setattr(shading, "HIGHLIGHT", highlight)
        return wv.render(vol, tf, cam, method="raycast", trace=True, **kw)


@pytest.mark.parametrize("kw, kernel", KERNELS, ids=[k for _, k in KERNELS])
def test_squared_highlight_within_its_bound_of_powf(kw, kernel):
    vol, tf = blob_scene()
    phong = kw.get("shading", wv.Phong())
    for c in CAMERAS:
        cam = wv.Camera.orbit(vol, **c)
        sq = _render(vol, tf, cam, "squaring", **kw)
        pw = _render(vol, tf, cam, "pow", **kw)
        assert sq.info["kernel"] == pw.info["kernel"] == kernel, kw
        assert (sq.info["highlight"], pw.info["highlight"], pw.info["highlight_bound"]) == ("squaring", "pow", 0.0)
        assert np.array_equal(sq.alpha, pw.alpha)  # opacity never reads the highlight: tolerance 0
        # Per pixel: u (7 (k_s + L) + 2 (L + 1) (n + 1)) with the pixel's n samples (shading module docstring);
        # measured 0 in 15 of 16 renders, 1.2e-7 in one pixel of GLOSS (0.004 of its bound); bounds 9e-7 to 4e-5
        n = sq.info["samples_per_pixel"]
        bound = shading.highlight_bound(phong.ambient, phong.diffuse, phong.specular, 1.0, n)
        diff = np.abs(sq.rgba.astype(np.float64) - pw.rgba).max(axis=-1)
        assert np.all(diff <= bound), (kw, diff.max())
        assert sq.info["highlight_bound"] == pytest.approx(bound.max()) and diff.max() <= sq.info["highlight_bound"]
        assert sq.alpha.max() > 0.3  # shaded material, not an empty image


@pytest.mark.parametrize("kw", [{}, {"gradient": "forward"}, {"compositing": "back_to_front"}])
def test_squared_highlight_same_image_for_any_thread_count(kw):
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, **CAMERAS[0])
    one = wv.render(vol, tf, cam, shading=SHINY, threads=1, **kw)
    two = wv.render(vol, tf, cam, shading=SHINY, threads=2, **kw)
    assert one.info["highlight"] == "squaring" and two.info["tiles"] > 1
    assert np.array_equal(one.rgba, two.rgba), kw  # tolerance 0: disjoint tiles, the same arithmetic per ray


def test_non_integer_shininess_keeps_powf_and_other_models_record_no_bound():
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, **CAMERAS[0])
    phong = wv.Phong(shininess=20.5)
    img = wv.render(vol, tf, cam, shading=phong)
    assert (img.info["highlight"], img.info["highlight_bound"]) == ("pow", 0.0)
    # the powf route is the forced-powf image bit for bit (tolerance 0: the same call)
    assert np.array_equal(img.rgba, _render(vol, tf, cam, "pow", shading=phong).rgba)
    emission = wv.render(vol, tf, cam, shading=wv.Phong(), model="emission")
    assert emission.info["highlight"] == "squaring" and emission.info["highlight_bound"] is None
    assert "highlight" not in wv.render(vol, tf, cam).info  # unshaded: no highlight
