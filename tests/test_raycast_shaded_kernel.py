"""``raycast_shaded_kernel`` (Phong-shaded emission-absorption, post, front to back) and its ``@wp.func``s.

Every check is bit for bit (tolerance 0): the kernel claims the general ``raycast_kernel``'s image,
``sampling.gradient_central`` the bits of ``gradient(..., GRADIENT_CENTRAL)``, and ``shading.shade_half``
(the half vector once per ray, the highlight's ``pow`` skipped where it rounds away) the bits of
``shading.shade``, on inputs chosen at the edges of the skip test.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels import constants, sampling, shading
from warpvol.renderers import gradient_cache, raycast_route, scene_params

from cell_face_scene import cell_face_scene
from test_raycast_fast_path import blob_scene

wp.set_module_options({"enable_backward": False})


@wp.kernel
def probe_central_kernel(vol: sampling.VolumeParams, xs: wp.array(dtype=wp.vec3), interpolation: int,
                         out: wp.array(dtype=wp.vec3), out_fast: wp.array(dtype=wp.vec3)):
    q = wp.tid()
    out[q] = sampling.gradient(vol, xs[q], interpolation, constants.GRADIENT_CENTRAL)
    out_fast[q] = sampling.shading_gradient(vol, xs[q], interpolation, constants.GRADIENT_CENTRAL)


@wp.kernel
def probe_shade_kernel(sh: shading.ShadingParams, colors: wp.array(dtype=wp.vec3), grads: wp.array(dtype=wp.vec3),
                       to_eye: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3),
                       out_half: wp.array(dtype=wp.vec3)):
    q = wp.tid()
    out[q] = shading.shade(sh, colors[q], grads[q], to_eye[q])
    out_half[q] = shading.shade_half(sh, colors[q], grads[q], shading.half_vector(sh, to_eye[q]))


SHADED, PACKED = "raycast_shaded_kernel", "raycast_shaded_packed_kernel"


def render_both(vol, tf, cam, kernel=SHADED, **kw):
    """The fast path's image and the general kernel's. ``"central"`` is evaluated directly
    (``CENTRAL_CACHE_BYTES`` 0), so it runs this kernel; ``"cached"`` is ``kernel=PACKED``'s."""
    kw.setdefault("shading", wv.Phong())
    with pytest.MonkeyPatch.context() as m:
        m.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)
        fast = wv.render(vol, tf, cam, method="raycast", **kw)
        m.setattr(raycast_route, "SHADED_FAST_PATH", False)
        general = wv.render(vol, tf, cam, method="raycast", **kw)
    # Each image names the kernel that ran, so the equality below cannot pass on a silent fallback
    assert fast.info["kernel"] == kernel, kw
    assert general.info["kernel"] == "raycast_kernel", kw
    return fast, general


CAMERAS = (dict(azimuth=35, elevation=20, width=29, height=23),
           dict(azimuth=0, elevation=0, width=24, height=24, parallel_projection=True))


@pytest.mark.parametrize("kw", [{}, {"gradient": "cached"}, {"gradient": "interpolated"}, {"gradient": "forward"},
                                {"interpolation": "nearest"}, {"empty_space_skipping": False},
                                {"tf_table_tolerance": None}, {"early_termination": 0.5}, {"step": 0.37},
                                {"shading": wv.Phong(light_direction=(1, 2, 3), specular=0.0)},
                                {"step": 3.1}, {"shading": wv.Phong(specular=0.9, shininess=3.0)}])
def test_shaded_kernel_matches_general_kernel_bit_for_bit(kw):
    vol, tf = blob_scene()
    kernel = PACKED if kw.get("gradient") == "cached" else SHADED  # "cached": every sample reads (f, D)
    for c in CAMERAS:
        fast, general = render_both(vol, tf, wv.Camera.orbit(vol, **c), kernel, **kw)
        assert np.array_equal(fast.rgba, general.rgba), kw  # tolerance 0: same arithmetic, same order
        assert fast.info["samples"] == general.info["samples"], kw  # the same segments are skipped
        assert fast.alpha.max() > 0.3  # the scene is really shaded material, not an empty image


@pytest.mark.parametrize("kw", [{}, {"tf_table_tolerance": None}])
def test_shaded_kernel_matches_general_kernel_with_central_evaluated_directly(kw, monkeypatch):
    # Over gradient_cache.CENTRAL_CACHE_BYTES "central" takes its six samples (gradient_central)
    monkeypatch.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)
    vol, tf = blob_scene()
    fast, general = render_both(vol, tf, wv.Camera.orbit(vol, **CAMERAS[0]), **kw)
    assert fast.info["gradient_evaluation"] == general.info["gradient_evaluation"] == "direct"
    assert np.array_equal(fast.rgba, general.rgba)  # tolerance 0


def test_shaded_kernel_matches_general_kernel_with_nan_voxels_exact_cells_clip_crop_and_jitter():
    vol, _ = blob_scene()
    data = vol.data.astype(np.float32).copy()
    data[10:18, 5:30, 12:20] = np.nan
    holed = wv.Volume(data, spacing=vol.spacing)
    # a jump in the TF: step-table cells classified exactly inside both kernels
    tf = wv.TransferFunction([(0.0, 0.1, 0.2, 0.9, 0.0), (0.5, 0.1, 0.2, 0.9, 0.05), (0.5, 1.0, 0.5, 0.1, 0.6),
                              (1.6, 1.0, 0.9, 0.1, 0.8)], unit_distance=2.0)
    cam = wv.Camera.orbit(holed, azimuth=50, elevation=-10, width=26, height=26)
    fast, general = render_both(holed, tf, cam)
    assert fast.info["tf_table"]["exact_cells"] > 0
    assert np.array_equal(fast.rgba, general.rgba) and np.isfinite(fast.rgba).all()  # tolerance 0
    lo, hi = holed.bounds
    fast, general = render_both(holed, tf, cam, clip_planes=[((lo + hi) / 2, (1.0, 0.3, 0.0))],
                                crop=(lo + 3.0, hi - 2.0), jitter=5)
    assert np.array_equal(fast.rgba, general.rgba)  # tolerance 0
    # (sample counts: with jitter the walk may skip one segment the general kernel samples to no
    # effect, as raycast_composite_kernel does (7869 against 7870 there); the pixels are the same)


def test_shaded_kernel_same_image_for_any_thread_count(monkeypatch):
    monkeypatch.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)  # "central" direct: this kernel
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=40, height=40)  # 5 x 5 ray blocks of 8
    one = wv.render(vol, tf, cam, shading=wv.Phong(), threads=1)
    two = wv.render(vol, tf, cam, shading=wv.Phong(), threads=2)
    assert one.info["kernel"] == "raycast_shaded_kernel" and two.info["tiles"] > 1
    assert np.array_equal(one.rgba, two.rgba)  # tolerance 0


def test_other_shaded_scenes_stay_on_the_general_kernel():
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=12, height=12)
    for kw in ({"compositing": "back_to_front"}, {"classification": "pre"}, {"classification": "preintegrated"},
               {"model": "scattering"}, {"model": "emission"}):
        assert wv.render(vol, tf, cam, shading=wv.Phong(), **kw).info["kernel"] == "raycast_kernel", kw


def test_gradient_central_gives_the_bits_of_gradient():
    # Random points of a skewed field (borders and beyond, clamped), a volume with invalid voxels,
    # both reconstructions: equal bit for bit (tolerance 0), x +- 0.0 included (points at -0.0)
    rng = np.random.default_rng(4)
    n = (13, 11, 9)
    data = rng.uniform(-2.0, 3.0, size=n[::-1]).astype(np.float32)
    holed = data.copy()
    holed[2:5, 3:6, 1:4] = np.nan
    for field in (data, holed):
        vol = wv.Volume(field, spacing=(0.7, 1.3, 1.1), origin=(-2.0, 0.0, 1.5))
        lo, hi = vol.bounds
        # kernel frame: volume-local (origin at 0), as the renderers pass it; some coordinates -0.0
        xs = (rng.uniform(lo - 1.0, hi + 1.0, size=(3000, 3)) - lo).astype(np.float32)
        xs[:20, :2] = -0.0
        xs[20:40, 2] = -0.0
        vp = scene_params.volume_params(wp, vol, "cpu", None, None)
        x = wp.array(xs, dtype=wp.vec3, device="cpu")
        for interpolation in ("trilinear", "nearest"):
            out = wp.empty(len(xs), dtype=wp.vec3, device="cpu")
            fast = wp.empty(len(xs), dtype=wp.vec3, device="cpu")
            wp.launch(probe_central_kernel, dim=len(xs), device="cpu",
                      inputs=[vp, x, constants.INTERPOLATIONS[interpolation], out, fast])
            a, b = out.numpy(), fast.numpy()
            assert np.isfinite(a).all() and np.abs(a).max() > 0.5
            assert np.array_equal(a.view(np.uint32), b.view(np.uint32)), interpolation  # the same bits, signs of 0 too


@pytest.mark.parametrize("ks, p", [(0.3, 32.0), (1.0, 1.0), (0.05, 200.0), (2.0, 7.5), (0.3, 2.0e5)])
def test_shade_half_gives_the_bits_of_shade(ks, p):
    # Colours down to 0 and around the skip floor 2^-10, |n.h| around the cut y0, headlight and
    # side light, flat gradients: shade_half (pow skipped where k_s |n.h|^p is under half an ulp
    # of every channel) must return the bits of shade, tolerance 0
    rng = np.random.default_rng(int(ks * 100 + p))
    m = 20000
    colors = rng.uniform(0.0, 1.0, size=(m, 3))
    colors[: m // 4] = rng.uniform(0.0, 3.0 * 2.0 ** -10, size=(m // 4, 3))  # around the floor
    colors[:50, 1] = 0.0
    to_eye = rng.normal(size=(m, 3))
    to_eye /= np.linalg.norm(to_eye, axis=1, keepdims=True)
    y0 = (2.0 ** -37 / ks) ** (1.0 / p) if p <= 1e5 else 0.0
    for light in ((0.0, 0.0, 1.0), tuple(np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5]))):
        light = np.asarray(light)
        h = light + to_eye
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        # unit normals at a chosen angle to h: |n.h| = y spread around y0 (half of them), else random
        k = rng.normal(size=(m, 3))
        k -= np.sum(k * h, axis=1, keepdims=True) * h
        k /= np.linalg.norm(k, axis=1, keepdims=True)
        y = np.where(rng.uniform(size=m) < 0.5, np.clip(y0 * rng.uniform(0.98, 1.02, m), 0, 1), rng.uniform(0, 1, m))
        grads = (y[:, None] * h + np.sqrt(1 - y ** 2)[:, None] * k) * rng.uniform(0.5, 5.0, size=(m, 1))
        grads[:30] = 0.0  # flat
        to_eye[:10] = -light  # the light straight behind: h = 0
        sh = shading.ShadingParams()
        sh.enabled, sh.ambient, sh.diffuse, sh.specular, sh.shininess = 1, 0.2, 0.7, ks, p
        sh.light = wp.vec3(*light)
        sh.flat_threshold = 1e-6
        arrs = [wp.array(a.astype(np.float32), dtype=wp.vec3, device="cpu") for a in (colors, grads, to_eye)]
        out = wp.empty(m, dtype=wp.vec3, device="cpu")
        out_half = wp.empty(m, dtype=wp.vec3, device="cpu")
        wp.launch(probe_shade_kernel, dim=m, device="cpu", inputs=[sh, *arrs, out, out_half])
        a, b = out.numpy(), out_half.numpy()
        assert np.array_equal(a.view(np.uint32), b.view(np.uint32)), (ks, p, light)  # tolerance 0
        # not vacuous: a good part of the samples take the skip (|n.h| < y0, every channel >= 2^-10)
        # and a good part compute the highlight
        n = grads / np.maximum(np.linalg.norm(grads, axis=1, keepdims=True), 1e-30)
        v = colors * (0.2 + 0.7 * np.abs(n @ light))[:, None]
        skipped = (np.abs(np.sum(n * h, axis=1)) < y0) & (v.min(axis=1) >= 2.0 ** -10)
        assert (0.1 < skipped.mean() < 0.9) if y0 > 0 else not skipped.any(), skipped.mean()


# Session 17 (shade2): this kernel looks each midpoint's macro cell up (cell_walk.cell_containing) where the
# general kernel walks; a midpoint within rounding of a face may find the neighbouring cell, exact by the
# cells' one-voxel apron. So the images are equal bit for bit, the sample counts up to such segments.
@pytest.mark.parametrize("kw", [{"step": 1.0}, {"step": 1.25, "macrocell_size": 4, "gradient": "forward"},
                                {"step": 2.0, "macrocell_size": 4, "interpolation": "nearest"},
                                {"step": 0.5, "gradient": "interpolated"}])
def test_cell_lookup_is_exact_for_rays_along_cell_faces(kw):
    # Orthographic rays along z, a sheet on the cell face x = 16 and one on y = 8 (faces of 8- and
    # 4-voxel cells), the rest transparent: every midpoint on a face may find either cell, and
    # skipping must drop only samples that add exactly nothing. Tolerance 0 against the render
    # without skipping and against the general kernel (which walks), for 1, 2 and 3 threads
    vol, tf, cam = cell_face_scene()
    fast, general = render_both(vol, tf, cam, **kw)
    off, _ = render_both(vol, tf, cam, empty_space_skipping=False, **kw)
    assert np.array_equal(fast.rgba, off.rgba), kw  # tolerance 0: skipped samples add exactly nothing
    assert np.array_equal(fast.rgba, general.rgba), kw  # tolerance 0 against the walk
    assert abs(fast.info["samples"] - general.info["samples"]) <= 4, kw  # midpoints on a face only
    assert fast.info["samples"] < off.info["samples"], kw  # cells were skipped
    assert fast.alpha.max() > 0.5, kw  # the sheets are seen, shaded
    with pytest.MonkeyPatch.context() as m:
        m.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)  # "central" direct: this kernel
        for threads in (1, 2, 3):
            img = wv.render(vol, tf, cam, shading=wv.Phong(), threads=threads, **kw)
            assert img.info["kernel"] == SHADED
            assert np.array_equal(img.rgba, fast.rgba), (kw, threads)  # tolerance 0
            assert img.info["samples"] == fast.info["samples"], (kw, threads)


def test_cell_lookup_runs_of_empty_cells_invalid_voxels_and_thread_counts():
    # Small cells (2 and 3 voxels) make long runs of empty cells between the blobs, crossed face by face
    # from a looked-up cell; invalid (NaN) voxels (their cells' material fractions) and early termination.
    # Perspective and orthographic cameras; tolerance 0 against the general kernel and across 1, 2 and 3 threads
    vol, tf = blob_scene()
    data = vol.data.astype(np.float32).copy()
    data[10:18, 5:30, 12:20] = np.nan
    holed = wv.Volume(data, spacing=vol.spacing)
    for v in (vol, holed):
        for c in CAMERAS:
            cam = wv.Camera.orbit(v, **c)
            for kw in ({"macrocell_size": 2}, {"macrocell_size": 3, "early_termination": 0.6},
                       {"macrocell_size": 5, "gradient": "forward"}):
                fast, general = render_both(v, tf, cam, **kw)
                assert np.array_equal(fast.rgba, general.rgba), kw  # tolerance 0
                assert abs(fast.info["samples"] - general.info["samples"]) <= 4, kw  # midpoints on a face only
                assert fast.info["empty_cell_fraction"] > 0.3, kw  # long empty runs
                with pytest.MonkeyPatch.context() as m:
                    m.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)
                    for threads in (1, 2, 3):
                        img = wv.render(v, tf, cam, shading=wv.Phong(), threads=threads, **kw)
                        assert np.array_equal(img.rgba, fast.rgba), (kw, threads)  # tolerance 0
