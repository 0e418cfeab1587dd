"""``raycast_shaded_packed_kernel``: the default shaded render's kernel, in a Warp module of its own.

Every shaded scene whose samples all read the gradient volume runs it. It claims the general
``raycast_kernel``'s image: every check is bit for bit (tolerance 0) and names the kernel that ran,
so an equality cannot pass on a silent fallback.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol import _device
from warpvol.kernels import constants, gradient_volume, sampling
from warpvol.renderers import gradient_cache, raycast_route, scene_params

from cell_face_scene import cell_face_scene
from test_raycast_fast_path import blob_scene

wp.set_module_options({"enable_backward": False})


@wp.kernel
def probe_split_kernel(vol: sampling.VolumeParams, g: wp.array(dtype=wp.vec4), ps: wp.array(dtype=wp.vec3),
                       qs: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec4), out_split: wp.array(dtype=wp.vec4)):
    n = wp.tid()
    d = sampling.gradient_interpolated(vol, qs[n], constants.INTERP_TRILINEAR)
    out[n] = wp.vec4(sampling.sample_scalar(vol, ps[n], constants.INTERP_TRILINEAR)[0], d[0], d[1], d[2])
    out_split[n] = gradient_volume.sample_packed_split(vol, g, ps[n], qs[n])


def test_sample_packed_split_gives_the_bits_of_sample_scalar_and_gradient_interpolated():
    # p and q anywhere in the grid (cells apart, on the last cell's far faces, at the clamp), a skewed
    # anisotropic field with its gradient volume: equal bit for bit (tolerance 0)
    wp_ = _device.warp()
    rng = np.random.default_rng(5)
    vol = wv.Volume(rng.uniform(-2.0, 3.0, size=(9, 11, 13)).astype(np.float32), spacing=(0.7, 1.3, 1.1))
    grads = gradient_cache.gradient_volume(wp_, vol, "cpu", 1)
    vp = scene_params.volume_params(wp_, vol, "cpu", None, grads)
    top = np.array(vol.dimensions, dtype=np.float64) - 1.0
    ps = np.concatenate([rng.uniform(0.0, 1.0, (4000, 3)) * top, [top, [0.0, 0.0, 0.0]]]).astype(np.float32)
    qs = np.concatenate([rng.uniform(0.0, 1.0, (4000, 3)) * top, [[0.0, 0.0, 0.0], top]]).astype(np.float32)
    arrays = [wp_.array(a, dtype=wp_.vec3, device="cpu") for a in (ps, qs)]
    out, split = (wp_.empty(len(ps), dtype=wp_.vec4, device="cpu") for _ in range(2))
    _device.load_module(probe_split_kernel.module, "cpu")
    wp_.launch(probe_split_kernel, dim=len(ps), inputs=[vp, grads, *arrays, out, split], device="cpu")
    assert np.array_equal(out.numpy(), split.numpy())  # tolerance 0: the same operations
    assert np.abs(out.numpy()[:, 1:]).max() > 0.1  # real gradients, not the dummy's zeros

PACKED, SHADED, GENERAL = "raycast_shaded_packed_kernel", "raycast_shaded_kernel", "raycast_kernel"


def render_two(vol, tf, cam, monkeypatch, **kw):
    kw.setdefault("shading", wv.Phong())
    packed = wv.render(vol, tf, cam, **kw)
    with monkeypatch.context() as m:
        m.setattr(raycast_route, "SHADED_FAST_PATH", False)
        general = wv.render(vol, tf, cam, **kw)
    assert (packed.info["kernel"], general.info["kernel"]) == (PACKED, GENERAL), kw
    return packed, general


CAMERAS = (dict(azimuth=35, elevation=20, width=29, height=23),
           dict(azimuth=0, elevation=0, width=24, height=24, parallel_projection=True))


@pytest.mark.parametrize("kw", [{}, {"gradient": "cached"}, {"empty_space_skipping": False},
                                {"tf_table_tolerance": None}, {"early_termination": 0.5}, {"step": 0.37},
                                {"step": 3.1}, {"shading": wv.Phong(light_direction=(1, 2, 3), specular=0.0)}])
def test_packed_kernel_matches_general_kernel_bit_for_bit(kw, monkeypatch):
    vol, tf = blob_scene()
    for c in CAMERAS:
        packed, general = render_two(vol, tf, wv.Camera.orbit(vol, **c), monkeypatch, **dict(kw))
        assert np.array_equal(packed.rgba, general.rgba), kw  # tolerance 0: the same arithmetic, same order
        assert packed.info["samples"] == general.info["samples"], kw  # the same segments are skipped
        assert packed.alpha.max() > 0.3  # really shaded material, not an empty image


def test_packed_kernel_with_exact_cells_clip_crop_and_jitter(monkeypatch):
    vol, _ = blob_scene()
    # a jump in the TF: step-table cells classified exactly (the tf_eval branch of the kernel)
    tf = wv.TransferFunction([(0.0, 0.1, 0.2, 0.9, 0.0), (0.5, 0.1, 0.2, 0.9, 0.05), (0.5, 1.0, 0.5, 0.1, 0.6),
                              (1.6, 1.0, 0.9, 0.1, 0.8)], unit_distance=2.0)
    cam = wv.Camera.orbit(vol, azimuth=50, elevation=-10, width=26, height=26)
    lo, hi = vol.bounds
    for kw in ({}, {"clip_planes": [((lo + hi) / 2, (1.0, 0.3, 0.0))], "crop": (lo + 3.0, hi - 2.0), "jitter": 5}):
        packed, general = render_two(vol, tf, cam, monkeypatch, **kw)
        assert packed.info["tf_table"]["exact_cells"] > 0
        assert np.array_equal(packed.rgba, general.rgba)  # tolerance 0


def test_packed_kernel_same_image_for_any_thread_count():
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=40, height=40)  # 5 x 5 ray blocks of 8
    one = wv.render(vol, tf, cam, shading=wv.Phong(), threads=1)
    two = wv.render(vol, tf, cam, shading=wv.Phong(), threads=2)
    assert one.info["kernel"] == two.info["kernel"] == PACKED and two.info["tiles"] > 1
    assert np.array_equal(one.rgba, two.rgba)  # tolerance 0


def test_scenes_without_the_gradient_volume_stay_on_the_shaded_kernel(monkeypatch):
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=12, height=12)
    for kw in ({"gradient": "interpolated"}, {"gradient": "forward"}, {"interpolation": "nearest"}):
        assert wv.render(vol, tf, cam, shading=wv.Phong(), **kw).info["kernel"] == SHADED, kw
    data = vol.data.copy()
    data[10:18, 5:30, 12:20] = np.nan  # invalid voxels: no gradient volume
    holed = wv.Volume(data, spacing=vol.spacing)
    assert wv.render(holed, tf, cam, shading=wv.Phong()).info["kernel"] == SHADED
    monkeypatch.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)  # "central" over the budget: direct
    direct = wv.render(vol, tf, cam, shading=wv.Phong())
    assert direct.info["gradient_evaluation"] == "direct" and direct.info["kernel"] == SHADED


# Session 17: the packed kernel looks each midpoint's macro cell up (cell_walk.cell_containing) where the
# general kernel walks; a midpoint within rounding of a face may find the neighbouring cell, exact by the
# cells' apron. So the images are equal bit for bit, the sample counts up to such segments.
@pytest.mark.parametrize("kw", [{"step": 1.0}, {"step": 1.25, "macrocell_size": 4}, {"step": 2.0, "macrocell_size": 4},
                                {"step": 0.5, "gradient": "cached"}])
def test_cell_lookup_is_exact_for_rays_along_cell_faces(kw, monkeypatch):
    # Orthographic rays along z, a sheet on the cell face x = 16 and one on y = 8 (faces of 8- and
    # 4-voxel cells), the rest transparent: every midpoint on a face may find either cell, and
    # skipping must drop only samples that add exactly nothing. Tolerance 0 against the render
    # without skipping and against the general kernel (which walks), for 1, 2 and 3 threads
    vol, tf, cam = cell_face_scene()
    packed, general = render_two(vol, tf, cam, monkeypatch, **kw)
    off = wv.render(vol, tf, cam, shading=wv.Phong(), empty_space_skipping=False, **kw)
    assert off.info["kernel"] == PACKED
    assert np.array_equal(packed.rgba, off.rgba), kw  # tolerance 0: skipped samples add exactly nothing
    assert np.array_equal(packed.rgba, general.rgba), kw  # tolerance 0 against the walk
    assert abs(packed.info["samples"] - general.info["samples"]) <= 4, kw  # midpoints on a face only
    assert packed.info["samples"] < off.info["samples"], kw  # cells were skipped
    assert packed.alpha.max() > 0.5, kw  # the sheets are seen, shaded
    for threads in (1, 2, 3):
        img = wv.render(vol, tf, cam, shading=wv.Phong(), threads=threads, **kw)
        assert np.array_equal(img.rgba, packed.rgba), (kw, threads)  # tolerance 0
        assert img.info["samples"] == packed.info["samples"], (kw, threads)


def test_cell_lookup_runs_of_empty_cells_and_thread_counts(monkeypatch):
    # Small cells (2 and 3 voxels) make long runs of empty cells between the blobs, crossed face by face
    # from a looked-up cell; early termination stops rays in the hot loop's blocks. Perspective and
    # orthographic cameras; tolerance 0 against the general kernel and across 1, 2 and 3 threads
    vol, tf = blob_scene()
    for c in CAMERAS:
        cam = wv.Camera.orbit(vol, **c)
        for kw in ({"macrocell_size": 2}, {"macrocell_size": 3, "early_termination": 0.6}, {"macrocell_size": 5}):
            packed, general = render_two(vol, tf, cam, monkeypatch, **kw)
            assert np.array_equal(packed.rgba, general.rgba), kw  # tolerance 0
            assert abs(packed.info["samples"] - general.info["samples"]) <= 4, kw  # midpoints on a face only
            assert packed.info["empty_cell_fraction"] > 0.3, kw  # long empty runs
            for threads in (1, 2, 3):
                img = wv.render(vol, tf, cam, shading=wv.Phong(), threads=threads, **kw)
                assert np.array_equal(img.rgba, packed.rgba), (kw, threads)  # tolerance 0
