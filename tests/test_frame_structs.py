"""Scene structs shared between ray-cast frames (session 20, ``docs/conventions.md``, "Session 20 (frame20)").

``scene_params.tf_params`` keeps its ``TFParams`` with the TF's cached arrays (keyed by the TF's content
and the device), ``render_brick`` keeps the ``VolumeParams`` (no brick, no crop, no per-TF arrays) and the
shading-off ``ShadingParams`` with the volume (``scene_params.shared_params``) and one plane-less
``ClipParams`` per device. None may go stale or be changed by a frame that needs other values:

- a TF of other content (points, unit distance) gets its own struct, with its values;
- a volume gets its own, with its own spacing and flatness threshold;
- a crop box, clipping planes or a brick render build their own structs: the shared ones keep their
  fields, and the plain frame after them equals the one before (and a fresh volume's) bit for bit,
  tolerance 0, samples too; threads 1, 2 and 3 agree.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import raycast, registry, scene_params


def scene(n=36, spacing=(1.0, 1.1, 0.9)):
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    c = (n - 1) / 2
    field = np.exp(-((x - 0.8 * c) ** 2 + (y - 1.1 * c) ** 2 + (z - c) ** 2) / (2 * (n / 6) ** 2))
    vol = wv.Volume(field.astype(np.float32), spacing=spacing, origin=(1.0, -2.0, 0.5))
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.2, 0.0), (0.7, 0.4), (1.0, 0.9)],
                                           range=(0.0, 1.0), unit_distance=3.0)
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=25, width=40, height=36)
    return vol, tf, cam


def bits(img):
    return img.rgba.view(np.uint32).copy(), img.info["samples_per_pixel"].copy()


def same(a, b):
    return np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def render(vol, tf, cam, **kw):
    return wv.render(vol, tf, cam, method="raycast", step=1.5, trace=True, **kw)


def test_tf_params_shared_per_content():
    wp = _device.warp()
    _, tf, _ = scene()
    a = scene_params.tf_params(wp, tf, "cpu")
    assert scene_params.tf_params(wp, tf, "cpu") is a
    twin = wv.TransferFunction(tf.points.copy(), unit_distance=tf.unit_distance)
    assert scene_params.tf_params(wp, twin, "cpu") is a  # the same content: the same struct
    farther = wv.TransferFunction(tf.points.copy(), unit_distance=6.0)
    b = scene_params.tf_params(wp, farther, "cpu")
    assert b is not a and b.inv_unit_distance == pytest.approx(1.0 / 6.0, rel=1e-7)  # float32 of 1/6
    assert a.inv_unit_distance == pytest.approx(1.0 / 3.0, rel=1e-7)
    points = tf.points.copy()
    points[-1, 4] = 0.5
    c = scene_params.tf_params(wp, wv.TransferFunction(points, unit_distance=3.0), "cpu")
    assert c is not a and float(c.rgba.numpy()[-1, 3]) == 0.5 and float(a.rgba.numpy()[-1, 3]) == pytest.approx(0.9)


def test_volume_structs_per_volume():
    vol, tf, cam = scene()
    other, _, _ = scene(spacing=(0.5, 0.6, 0.7))
    render(vol, tf, cam)
    render(other, tf, cam)
    vp = vol._derived[("shared_params", "volume_params", "cpu")]
    vq = other._derived[("shared_params", "volume_params", "cpu")]
    assert vp is not vq
    assert np.allclose(list(vp.spacing), vol.spacing) and np.allclose(list(vq.spacing), other.spacing)
    assert np.allclose(list(vq.box_hi), other.bounds[1] - other.bounds[0])
    sp = vol._derived[("shared_params", "shading_off")]
    sq = other._derived[("shared_params", "shading_off")]
    for s, v in ((sp, vol), (sq, other)):  # shading_params(None)'s flatness threshold of each volume
        assert s.flat_threshold == scene_params.shading_params(_device.warp(), None, cam, v).flat_threshold
    assert sp.flat_threshold != sq.flat_threshold


def test_options_with_own_structs_leave_the_shared_ones():
    vol, tf, cam = scene()
    first = bits(render(vol, tf, cam))
    vp = vol._derived[("shared_params", "volume_params", "cpu")]
    box = (list(vp.box_lo), list(vp.box_hi), list(vp.origin))
    lo, hi = vol.bounds
    cropped = bits(render(vol, tf, cam, crop=(lo + 0.2 * (hi - lo), hi - 0.1 * (hi - lo))))
    assert not same(cropped, first)  # the crop changed the image
    fresh, _, _ = scene()
    assert same(cropped, bits(render(fresh, tf, cam, crop=(lo + 0.2 * (hi - lo), hi - 0.1 * (hi - lo)))))
    clipped = bits(render(vol, tf, cam, clip_planes=[(0.5 * (lo + hi), (1.0, 0.2, -0.3))]))
    assert not same(clipped, first)
    # A brick of the whole frame, every segment: it moves the kernel frame (its own VolumeParams)
    opt = registry.get("raycast").resolve_options(vol, cam, {"step": 1.5, "early_termination": None})
    brick = raycast.Brick(np.asarray(vol.origin, dtype=np.float64) - 1.0, vol.bounds[1] - vol.bounds[0] + 1.0,
                          np.tile(np.array([0, 1 << 30], dtype=np.int32), (cam.width * cam.height, 1)),
                          (0, cam.height))
    raycast.render_brick(vol, tf, cam, opt, brick)
    assert vol._derived[("shared_params", "volume_params", "cpu")] is vp
    assert (list(vp.box_lo), list(vp.box_hi), list(vp.origin)) == box
    assert raycast._no_clip(_device.warp(), "cpu").count == 0
    for threads in (1, 2, 3):  # tolerance 0
        assert same(bits(render(vol, tf, cam, threads=threads)), first), threads
    assert same(bits(render(fresh, tf, cam)), first)
