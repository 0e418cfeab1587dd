"""Colour spaces (``docs/conventions.md``, "Colour"): a TF colour shows as typed, as in VTK and matplotlib.

Order of evidence: closed forms on a homogeneous slab for every method (an opaque slab shows the
typed colour; a translucent one the display blend ``c A + (1 - A) bg``), matplotlib's own colours for
``from_colormap``, the sRGB curve for ``color_space="linear"``, then the float64 reference, an outside
method and the deprecated ``srgb=`` flag. The VTK agreement of ``to_uint8`` images is in
``test_peers.py``.
"""

import matplotlib
import numpy as np
import pytest

import warpvol as wv
from warpvol.scene.color import COLOR_SPACES, linear_to_srgb, linear_transfer_function, srgb_to_linear

METHODS = ["raycast", "slicing2d", "slicing3d", "shearwarp", "splatting"]
N = 32                 # slab of N^3 voxels seen straight down z: every ray crosses L = N - 1
L = N - 1.0
ONE_LEVEL = 1          # 8-bit tolerance: one quantisation level (the closed form is rounded too)


def slab_scene(color, a, width=8):
    """A homogeneous slab (flat TF of colour ``color`` and opacity ``a``) and an orthographic camera
    looking down z at its interior."""
    vol = wv.Volume(np.linspace(0, 1, N ** 3, dtype=np.float32).reshape(N, N, N))
    tf = wv.TransferFunction([(0.0, *color, a), (1.0, *color, a)])
    c = (N - 1) / 2.0
    cam = wv.Camera((c, c, -50.0), (c, c, c), view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=8.0, width=width, height=width)
    return vol, tf, cam


def expected_uint8(rgb):
    return np.round(np.asarray(rgb, dtype=np.float64) * 255.0).astype(int)


def max_level_diff(img_u8, rgb):
    return int(np.abs(img_u8[..., :3].astype(int) - expected_uint8(rgb)).max())


@pytest.mark.parametrize("method", METHODS)
def test_opaque_slab_shows_the_typed_colour(method):
    # Opaque material: A = 1, so the pixel is the TF colour itself: (0.8, 0.4, 0.2) -> (204, 102, 51)
    color = (0.8, 0.4, 0.2)
    vol, tf, cam = slab_scene(color, 1.0)
    img = wv.render(vol, tf, cam, method=method)
    assert img.info["color_space"] == "display"
    np.testing.assert_allclose(img.rgba, np.broadcast_to([*color, 1.0], img.rgba.shape), atol=1e-6)
    assert max_level_diff(img.to_uint8(), color) <= ONE_LEVEL
    assert max_level_diff(img.to_uint8(background=(0.0, 0.0, 0.0)), color) <= ONE_LEVEL  # A = 1: any bg
    assert tuple(img.to_uint8()[0, 0]) == (204, 102, 51)


def test_opaque_slab_from_colormap_shows_matplotlibs_colour():
    # A constant scalar s on an opaque TF from viridis shows exactly viridis(s), as matplotlib draws it
    s = 0.37
    vol = wv.Volume(np.full((N, N, N), s, dtype=np.float32))
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 1.0), (1.0, 1.0)], range=(0.0, 1.0),
                                           samples=256)
    _, _, cam = slab_scene((0, 0, 0), 1.0)
    img = wv.render(vol, tf, cam, method="raycast")
    mpl = np.asarray(matplotlib.colormaps["viridis"](s))[:3]
    # The TF interpolates 256 colormap samples linearly: within 2e-3 of the colormap itself
    np.testing.assert_allclose(tf.color(s), mpl, atol=2e-3)
    assert max_level_diff(img.to_uint8(), mpl) <= ONE_LEVEL


def test_from_colormap_keeps_the_colormap_colours():
    cmap = matplotlib.colormaps["magma"]
    tf = wv.TransferFunction.from_colormap(cmap, range=(0.0, 1.0), samples=17)
    np.testing.assert_array_equal(tf.points[:, 1:4], np.asarray(cmap(np.linspace(0, 1, 17)))[:, :3])


@pytest.mark.parametrize("method", METHODS)
def test_translucent_slab_over_white_is_the_display_blend(method):
    # A = 1 - (1 - a)^L, C = c A composited as given: pixel = c A + (1 - A) bg, for any step
    color, a, bg = np.array([0.8, 0.4, 0.2]), 0.05, np.array([1.0, 1.0, 1.0])
    vol, tf, cam = slab_scene(color, a)
    img = wv.render(vol, tf, cam, method=method)
    A = 1.0 - (1.0 - a) ** L
    # splatting's footprint sum reproduces the slab to 4e-4 (its own tests); the others to float32
    tol = 5e-4 if method == "splatting" else 1e-6
    np.testing.assert_allclose(img.alpha, A, atol=tol)
    np.testing.assert_allclose(img.color, color * img.alpha[..., None], atol=1e-6)
    assert max_level_diff(img.to_uint8(background=bg), color * A + (1.0 - A) * bg) <= ONE_LEVEL
    np.testing.assert_allclose(img.over(bg), color * img.alpha[..., None] + (1.0 - img.alpha[..., None]) * bg,
                               atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_linear_round_trips_an_opaque_colour(method):
    color = (0.8, 0.4, 0.2)
    vol, tf, cam = slab_scene(color, 1.0)
    img = wv.render(vol, tf, cam, method=method, color_space="linear")
    assert img.info["color_space"] == "linear" and img.color_space == "linear"
    # The image holds linear light (sRGB-decoded TF colour) and to_uint8 encodes it back
    np.testing.assert_allclose(img.color, np.broadcast_to(srgb_to_linear(color), img.color.shape), atol=1e-6)
    assert max_level_diff(img.to_uint8(), color) <= ONE_LEVEL


def test_linear_translucent_slab_blends_in_linear_light():
    # Translucent blends differ between the spaces, as they physically should:
    # display: c A + (1 - A) bg;  linear: encode(decode(c) A + (1 - A) decode(bg))
    color, a, bg = np.array([0.8, 0.4, 0.2]), 0.05, np.array([0.2, 0.5, 0.9])
    vol, tf, cam = slab_scene(color, a)
    A = 1.0 - (1.0 - a) ** L
    lin = wv.render(vol, tf, cam, method="raycast", color_space="linear")
    disp = wv.render(vol, tf, cam, method="raycast")
    linear_blend = linear_to_srgb(srgb_to_linear(color) * A + (1.0 - A) * srgb_to_linear(bg))
    display_blend = color * A + (1.0 - A) * bg
    assert max_level_diff(lin.to_uint8(background=bg), linear_blend) <= ONE_LEVEL
    assert max_level_diff(disp.to_uint8(background=bg), display_blend) <= ONE_LEVEL
    assert np.abs(expected_uint8(linear_blend) - expected_uint8(display_blend)).max() >= 10  # a real difference
    # Straight (un-premultiplied) RGBA: the typed colour in both spaces, alpha A
    for img in (lin, disp):
        u8 = img.to_uint8(background=None)
        assert max_level_diff(u8, color) <= ONE_LEVEL
        assert abs(int(u8[0, 0, 3]) - int(round(A * 255))) <= ONE_LEVEL


def test_reference_accepts_color_space_and_agrees_with_raycast():
    color, a = (0.8, 0.4, 0.2), 0.05
    vol, tf, cam = slab_scene(color, a, width=4)
    for space in COLOR_SPACES:
        ref = wv.reference.render(vol, tf, cam, color_space=space)
        ray = wv.render(vol, tf, cam, method="raycast", color_space=space, early_termination=None)
        assert ref.info["color_space"] == space
        np.testing.assert_allclose(ray.rgba, ref.rgba, atol=1e-6)  # float32 against float64 on a slab
    rgba, _ = wv.reference.integrate_ray(vol, tf, cam.rays()[0][0, 0], cam.direction, color_space="linear")
    A = 1.0 - (1.0 - a) ** L
    np.testing.assert_allclose(rgba, [*(srgb_to_linear(color) * A), A], atol=1e-9)


def test_outside_method_gets_the_decoded_tf_and_never_the_option():
    seen = {}

    def toy(vol, tf, cam, **options):
        seen["options"], seen["colour"] = dict(options), tf.color(0.5)
        rgba = np.zeros((cam.height, cam.width, 4), np.float32)
        rgba[...] = [*tf.color(0.5), 1.0]
        return wv.Image(rgba, info={"method": "toy_colour", "seconds": 0.0})

    wv.register_method(wv.MethodSpec("toy_colour", toy, options={"step": 2.0}))
    try:
        vol, tf, cam = slab_scene((0.8, 0.4, 0.2), 1.0)
        img = wv.render(vol, tf, cam, method="toy_colour", color_space="linear", step=1.0)
        assert seen["options"] == {"model": "emission_absorption", "step": 1.0}
        np.testing.assert_allclose(seen["colour"], srgb_to_linear([0.8, 0.4, 0.2]), atol=1e-12)
        assert img.info["color_space"] == "linear"
        assert tuple(img.to_uint8()[0, 0]) == (204, 102, 51)
    finally:
        wv.unregister_method("toy_colour")


def test_linear_transfer_function_decodes_only_colours():
    tf = wv.TransferFunction([(0.0, 0.5, 0.04, 1.0, 0.3), (2.0, 0.0, 0.2, 0.7, 0.9)], unit_distance=2.5)
    lin = linear_transfer_function(tf)
    np.testing.assert_array_equal(lin.points[:, [0, 4]], tf.points[:, [0, 4]])
    np.testing.assert_allclose(lin.points[:, 1:4], srgb_to_linear(tf.points[:, 1:4]), rtol=1e-15)
    assert lin.points[0, 1] == pytest.approx(0.214041140, abs=1e-9)  # sRGB 0.5 -> 0.2140 (IEC 61966-2-1)
    assert lin.unit_distance == 2.5


def test_bad_color_space_is_rejected():
    vol, tf, cam = slab_scene((0.8, 0.4, 0.2), 1.0, width=2)
    with pytest.raises(ValueError, match="color_space.*display, linear"):
        wv.render(vol, tf, cam, color_space="srgb")
    with pytest.raises(TypeError, match="color_space"):
        wv.render(vol, tf, cam, color_space=1)
    with pytest.raises(ValueError, match="color_space"):
        wv.reference.render(vol, tf, cam, color_space="rec709")


def test_deprecated_srgb_flag_warns_and_still_forces_the_encoding():
    img = wv.Image(np.tile(np.float32([0.4, 0.2, 0.1, 0.5]), (2, 2, 1)))  # c = (0.8, 0.4, 0.2), A = 1/2
    assert img.color_space == "display"
    with pytest.warns(DeprecationWarning, match="srgb"):
        forced = img.to_uint8(srgb=True)
    # srgb=True treats the values as linear: encode(C + (1 - A) * 1)
    np.testing.assert_array_equal(forced[0, 0], expected_uint8(linear_to_srgb([0.9, 0.7, 0.6])))
    with pytest.warns(DeprecationWarning, match="srgb"):
        plain = img.to_uint8(srgb=False)
    np.testing.assert_array_equal(plain, img.to_uint8())
    np.testing.assert_array_equal(img.to_uint8()[0, 0], [230, 179, 153])  # (0.9, 0.7, 0.6) * 255


def test_save_writes_the_display_values(tmp_path):
    import matplotlib.image

    vol, tf, cam = slab_scene((0.8, 0.4, 0.2), 1.0, width=4)
    for space in COLOR_SPACES:
        img = wv.render(vol, tf, cam, method="raycast", color_space=space)
        png = matplotlib.image.imread(img.save(tmp_path / f"{space}.png"))
        assert max_level_diff(np.round(png[..., :3] * 255).astype(np.uint8), (0.8, 0.4, 0.2)) <= ONE_LEVEL


def test_auto_records_the_color_space():
    vol, tf, cam = slab_scene((0.8, 0.4, 0.2), 1.0, width=4)
    img = wv.render(vol, tf, cam, method="auto", color_space="linear")
    assert img.info["color_space"] == "linear"
    assert max_level_diff(img.to_uint8(), (0.8, 0.4, 0.2)) <= ONE_LEVEL
