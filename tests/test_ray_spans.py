"""Tile spans of the composite ray caster (``ray_bounds.tile_spans``), looking up cells (the default)
and walking them (``raycast.COARSE_STEP_CELLS`` moved).

- Every point of a pixel's ray (float64 numpy, ``Camera.rays``) that lies in a non-empty macro cell
  lies within its 4 x 4 tile's ``(t_lo, t_hi)``; a tile with an empty range holds no such point.
- Rendering with the spans gives the image and the samples per pixel of the render without them and
  of the general ``raycast_kernel`` bit for bit, for cameras with the box partly outside the view, the
  eye inside the box, orthographic, jitter, crop and clipping planes; threads 1 and 2 agree.
"""

import contextlib

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import ray_bounds, raycast, raycast_route, scene_params as _scene


def blob_scene(n=40):
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    c = (n - 1) / 2
    field = np.exp(-((x - 0.7 * c) ** 2 + (y - 0.8 * c) ** 2 + (z - 1.1 * c) ** 2) / (2 * (n / 7) ** 2))
    field += 0.6 * np.exp(-((x - 1.5 * c) ** 2 + (y - 1.3 * c) ** 2 + (z - 0.5 * c) ** 2) / (2 * (n / 12) ** 2))
    vol = wv.Volume(field.astype(np.float32), spacing=(1.0, 1.1, 0.9), origin=(2.0, -3.0, 1.0))
    # transparent below 0.25: most macro cells are empty
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.25, 0.0), (0.6, 0.3), (1.6, 0.9)],
                                           range=(0.0, 1.6), unit_distance=4.0)
    return vol, tf


def cameras(vol):
    lo, hi = vol.bounds
    centre = 0.5 * (lo + hi)
    return {
        "orbit": wv.Camera.orbit(vol, azimuth=35, elevation=20, width=40, height=36),
        "partly outside": wv.Camera.orbit(vol, azimuth=-60, elevation=35, width=33, height=40, zoom=2.5),
        "corner": wv.Camera(centre + np.array([60.0, -50.0, 30.0]), lo + 0.1 * (hi - lo), width=40, height=40),
        "eye inside": wv.Camera(centre + np.array([3.0, -2.0, 1.0]), hi, view_angle=70.0, width=36, height=36),
        "orthographic": wv.Camera.orbit(vol, azimuth=20, elevation=-15, width=40, height=34,
                                        parallel_projection=True, zoom=1.6),
    }


STEP = 2.5  # world units: the cells are looked up (the default at every step since session 17)
WALK_STEP = 0.8  # the cells are walked (raycast.COARSE_STEP_CELLS moved: walk_at)


def spans_of(vol, tf, cam, jitter_step=0.0):
    """The spans the launcher builds for this scene (as ``render_brick`` does)."""
    wp = _device.warp()
    kernel = _device.lazy_module("warpvol.renderers.raycast_composite_kernel").ray_span_tiles_kernel
    vp = _scene.volume_params(wp, vol, "cpu", None, None)
    mc, _ = _scene.macrocell_params(wp, vol, tf, mode=1, size=8, device="cpu", threads=1)
    cp = _scene.camera_params(wp, cam, vol)
    spans, width = ray_bounds.tile_spans(wp, kernel, cp, vp, mc, jitter_step, True, "cpu")
    spans = spans.numpy().reshape(-1, width, 2) * np.array([1.0, -1.0])  # stored as (t_lo, -t_hi)
    return spans, mc.empty.numpy() != 0


@pytest.mark.parametrize("name", ["orbit", "partly outside", "corner", "eye inside", "orthographic"])
def test_tile_spans_hold_every_point_in_a_non_empty_cell(name):
    vol, tf = blob_scene()
    cam = cameras(vol)[name]
    spans, empty = spans_of(vol, tf, cam)
    origins, dirs = cam.rays()
    o = origins - vol.origin  # the kernel frame
    box = vol.bounds[1] - vol.bounds[0]
    # float64 points every 0.05 voxel along each pixel's ray through the box of voxel centres
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (0.0 - o) / dirs, (box - o) / dirs
    t0 = np.maximum(np.nanmax(np.minimum(ta, tb), axis=-1), 0.0)
    t1 = np.nanmin(np.maximum(ta, tb), axis=-1)
    s = np.linspace(0.0, 1.0, 1200)
    t = t0[..., None] + s * np.maximum(t1 - t0, 0.0)[..., None]
    p = (o[..., None, :] + t[..., None] * dirs[..., None, :]) / vol.spacing
    cell = np.minimum((np.clip(p, 0.0, None) // 8).astype(int), np.array(empty.shape[::-1]) - 1)
    solid = ~empty[cell[..., 2], cell[..., 1], cell[..., 0]] & (t1 > t0)[..., None]
    rows, cols = np.indices(t0.shape)
    tile = 1 << ray_bounds.SPAN_TILE
    span = spans[rows // tile, cols // tile]
    lo, hi = span[..., :1], span[..., 1:]
    outside = solid & ((t < lo) | (t > hi))
    assert int(outside.sum()) == 0, name  # tolerance 0: the bound is conservative by half a voxel
    # Not vacuous: points in non-empty cells, and tiles that are empty (skipped without a ray)
    assert solid.sum() > 1000, name
    empty_tiles = spans[..., 1] < spans[..., 0]
    assert empty_tiles.any() or name in ("partly outside", "eye inside"), name  # the material fills their view
    assert not empty_tiles.all(), name


def test_span_tile_size_agrees():
    # The launcher sizes the spans array with ray_bounds.SPAN_TILE, the kernels index it with SPAN_TILE_SHIFT;
    # tolerance 0: a mismatch would read another tile's range (4 x 4 tiles since session 13's step4b)
    kernel = _device.lazy_module("warpvol.renderers.raycast_composite_kernel")
    assert int(kernel.SPAN_TILE_SHIFT) == ray_bounds.SPAN_TILE == 2


@contextlib.contextmanager
def walk_at(step):
    """``raycast.COARSE_STEP_CELLS`` moved so that ``WALK_STEP`` walks (every step looks up by default)."""
    saved = raycast.COARSE_STEP_CELLS
    raycast.COARSE_STEP_CELLS = 1e9 if step == WALK_STEP else 0.0
    try:
        yield
    finally:
        raycast.COARSE_STEP_CELLS = saved


def render_three(vol, tf, cam, step, **kw):
    kw = dict(dict(method="raycast", step=step, trace=True), **kw)
    try:
        with walk_at(step):
            fast = wv.render(vol, tf, cam, **kw)
            raycast.TILE_SPANS = False
            plain = wv.render(vol, tf, cam, **kw)
        raycast_route.COMPOSITE_FAST_PATH = False
        general = wv.render(vol, tf, cam, **kw)
    finally:
        raycast.TILE_SPANS = True
        raycast_route.COMPOSITE_FAST_PATH = True
    assert fast.info["kernel"] == plain.info["kernel"] == "raycast_composite_kernel"
    assert fast.info["cell_march"] == ("lookup" if step == STEP else "walk")
    assert general.info["kernel"] == "raycast_kernel"
    return fast, plain, general


@pytest.mark.parametrize("kw", [{}, {"jitter": 7}, {"model": "absorption", "early_termination": None},
                                {"crop": ((4.0, -1.0, 3.0), (30.0, 30.0, 28.0))},
                                {"clip_planes": [((20.0, 10.0, 15.0), (1.0, 0.3, -0.2))]}])
@pytest.mark.parametrize("step", [STEP, WALK_STEP])
def test_tile_spans_keep_images_and_samples(kw, step):
    vol, tf = blob_scene()
    for name, cam in cameras(vol).items():
        fast, plain, general = render_three(vol, tf, cam, step, **kw)
        for other in (plain, general):  # tolerance 0: the same segments sampled in the same order
            assert np.array_equal(fast.rgba.view(np.uint32), other.rgba.view(np.uint32)), (name, kw)
            assert np.array_equal(fast.info["samples_per_pixel"], other.info["samples_per_pixel"]), (name, kw)
        assert fast.info["samples"] > 0, (name, kw)


@pytest.mark.parametrize("step", [STEP, WALK_STEP])
def test_tile_spans_threads_agree(step):
    vol, tf = blob_scene()
    cam = cameras(vol)["partly outside"]
    with walk_at(step):
        one = wv.render(vol, tf, cam, method="raycast", step=step, threads=1, trace=True)
        two = wv.render(vol, tf, cam, method="raycast", step=step, threads=2, trace=True)
    assert one.info["cell_march"] == ("lookup" if step == STEP else "walk")
    assert np.array_equal(one.rgba.view(np.uint32), two.rgba.view(np.uint32))  # tolerance 0
    assert np.array_equal(one.info["samples_per_pixel"], two.info["samples_per_pixel"])


def test_first_frame_with_the_distance_map_beside_the_spans_equals_one_thread():
    """A new volume's first frame on 2 and 3 threads builds its distance map on a pool thread beside the
    tile spans (``_parallel.run_together``); image and samples per pixel equal the one-thread first
    frame's and the warm frame's, tolerance 0, and the map is ``chebyshev_distance`` of the flags."""
    from warpvol.renderers import empty_distance

    vol, tf = blob_scene()
    cam = cameras(vol)["orbit"]
    ref = wv.render(wv.Volume(vol.data, spacing=vol.spacing, origin=vol.origin), tf, cam, step=STEP, threads=1,
                    trace=True)
    assert ref.alpha.max() > 0.2
    for threads in (2, 3):
        fresh = wv.Volume(vol.data, spacing=vol.spacing, origin=vol.origin)  # nothing cached: the side-by-side path
        for frame in ("first", "warm"):
            img = wv.render(fresh, tf, cam, step=STEP, threads=threads, trace=True)
            assert img.info["kernel"] == "raycast_composite_kernel" and img.info["cell_march"] == "lookup"
            assert np.array_equal(img.rgba, ref.rgba), (threads, frame)  # tolerance 0
            assert np.array_equal(img.info["samples_per_pixel"], ref.info["samples_per_pixel"]), (threads, frame)
        wp = _device.warp()
        mc, _ = _scene.macrocell_params(wp, fresh, tf, mode=1, size=8, device="cpu", threads=1,
                                        step_table=_scene.step_table_params(wp, tf, STEP, 1e-5, "cpu")[0],
                                        exact_points=True)
        assert empty_distance.is_cached(mc)
        assert np.array_equal(empty_distance.distance_array(wp, mc, "cpu").numpy(),
                              empty_distance.chebyshev_distance(mc.empty.numpy() != 0).reshape(-1))
