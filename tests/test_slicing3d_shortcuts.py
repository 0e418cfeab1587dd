"""The exact shortcuts of ``method="slicing3d"``: every one leaves every pixel bit for bit as before.

- The planes are cut in one vectorised pass (``slicing3d._cut_planes``): the same vertices and plane
  coordinates as the one-plane reference ``plane_polygon``, bit for bit (tolerance 0: the same float64
  operations in the same order), also for planes through box corners, where points merge.
- The coverage shortcut (a sample inside the box shrunk by ``coverage_margin`` on a robust polygon skips
  the edge tests): the image equals the one with the edge tests at every sample (tolerance 0).
- Empty-space skipping (macro-cell flags): the image, the projected scalar and the sample count equal
  those with ``empty_space_skipping=False`` (tolerance 0), and samples are in fact skipped (counts
  derived from the scene).
- The macro-cell walk along each pixel's slices (``slicing3d_kernel.walk_to``), also with rays parallel to
  the cell faces and in both marching orders, and two slices sampled together: per pixel the image and
  the sample count equal those without skipping (tolerance 0).
- The new kernel path is the same for any thread count (tolerance 0), also with tiles that split the
  8 x 8 pixel squares.
- The solid loop (``slicing3d_solid_kernel.march_solid``: no invalid voxels, trilinear, step table, up
  to four live samples in flight, runs of four planes, the inline stretched-table composite): per pixel
  the image, the sample and skipped counts equal the general loop's (``slicing3d.SOLID_LOOP = False``),
  also where early termination stops a pixel inside a batch or a run (tolerance 0), and for any thread
  count.
Volumes <= 24^3, images <= 24^2.
"""

import itertools
import math

import numpy as np
import pytest

import warpvol as wv
from warpvol.renderers import slicing3d

RAMP = wv.TransferFunction([(0.0, 0.2, 0.4, 1.0, 0.0), (0.3, 0.2, 0.4, 1.0, 0.0), (0.6, 1.0, 0.6, 0.1, 0.5),
                            (1.2, 1.0, 1.0, 0.8, 0.9)], unit_distance=3.0)  # opacity 0 below 0.3
CAP = wv.TransferFunction([(0.0, 0.2, 0.4, 1.0, 0.0), (0.3, 0.2, 0.4, 1.0, 0.0), (0.55, 1.0, 0.6, 0.1, 0.7),
                           (0.8, 1.0, 1.0, 0.8, 0.0), (1.2, 1.0, 1.0, 0.8, 0.0)], unit_distance=3.0)  # and above 0.8


def blob(shape=(20, 22, 24), spacing=(1.0, 0.8, 1.2), nan=True):
    """A Gaussian blob in an exactly-zero half (x < 8), NaN voxels: empty cells of both kinds."""
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in shape), indexing="ij")
    f = np.exp(-((x - 15.0) ** 2 + (y - 11.0) ** 2 + (z - 9.5) ** 2) / 30.0)
    f[:, :, :8] = 0.0
    f = f.astype(np.float32)
    if nan:
        f[2, 3, 17] = np.nan
    return wv.Volume(f, spacing=spacing, origin=(0.5, -1.0, 2.0))


def cameras(vol):
    return [wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=24, height=22),
            wv.Camera.orbit(vol, azimuth=-60.0, elevation=-15.0, width=22, height=24, parallel_projection=True),
            wv.Camera.orbit(vol, azimuth=0.0, elevation=0.0, width=20, height=20),  # planes parallel to faces
            wv.Camera(vol.center + 40.0 * vol.diagonal * np.array([0.3, 0.5, 0.81]), vol.center,
                      parallel_projection=True, parallel_scale=0.6 * vol.diagonal, width=20, height=20)]  # far eye


def test_vectorised_planes_equal_plane_polygon_bit_for_bit():
    """Reference ``plane_polygon`` one plane at a time; tolerance 0 (same float64 operations)."""
    checked = merged = 0
    for shape, spacing in [((8, 10, 12), (1.0, 0.7, 1.3)), ((6, 6, 6), (1.0, 1.0, 1.0))]:
        vol = wv.Volume(np.ones(shape, np.float32), spacing=spacing, origin=(5.0, -2.0, 1.0))
        corners = slicing3d.box_corners(vol)
        tol = 1e-9 * vol.diagonal
        for az, el, par in itertools.product((0.0, 37.0, 45.0), (0.0, 35.26), (False, True)):
            cam = wv.Camera.orbit(vol, azimuth=az, elevation=el, width=8, height=8, parallel_projection=par)
            right, up, forward = cam.basis
            eye = cam.position - vol.origin
            z_corner = (corners - eye) @ forward
            # The render's planes, and planes through every corner and halfway between two corners
            i, j = np.triu_indices(8, 1)
            depth = np.concatenate([slicing3d.view_slices(vol, cam, 1.5)["depth"], z_corner,
                                    (z_corner[i] + z_corner[j]) / 2])
            verts, uv, counts = slicing3d._cut_planes(corners, eye, forward, right, up, depth, tol)
            for k, z in enumerate(depth):
                v_ref, uv_ref = slicing3d.plane_polygon(corners, eye, forward, right, up, float(z), tol)
                assert counts[k] == len(v_ref)
                assert np.array_equal(verts[k, :counts[k]], v_ref) and np.array_equal(uv[k, :counts[k]], uv_ref)
                checked += 1
                merged += 0 < counts[k] < 3 or (counts[k] >= 3 and np.any(np.abs(z_corner - z) == 0))
    assert checked > 700 and merged > 50  # corner planes (merged duplicate points) were among them


@pytest.mark.parametrize("camera", range(4))
def test_coverage_shortcut_changes_no_pixel(monkeypatch, camera):
    """Reference: the edge tests at every sample (the box shrunk by ~1e9: no shortcut); tolerance 0."""
    vol = blob()
    cam = cameras(vol)[camera]
    sl = slicing3d.view_slices(vol, cam, slicing3d.default_step(vol, cam.direction))
    robust = slicing3d.robust_polygons(sl["uv_padded"], sl["counts"])
    assert robust.mean() > 0.5  # the shortcut applies to most polygons
    assert slicing3d.coverage_margin(vol, cam) < 0.05 * np.min(vol.bounds[1] - vol.bounds[0])  # inner box left
    for kw in ({}, {"compositing": "front_to_back", "early_termination": 0.9}, {"model": "mip"}):
        fast = wv.render(vol, RAMP, cam, method="slicing3d", **kw)
        monkeypatch.setattr(slicing3d, "COVERAGE_MARGIN", 1e9)
        slow = wv.render(vol, RAMP, cam, method="slicing3d", **kw)
        monkeypatch.undo()
        assert fast.info["samples"] == slow.info["samples"] > 0
        assert np.array_equal(fast.rgba, slow.rgba)
        if kw.get("model") == "mip":
            assert np.array_equal(fast.scalar, slow.scalar, equal_nan=True)


def test_robust_polygons_flags_short_edges():
    """Closed form: a unit square is robust; a pentagon with one edge 1 % of its diameter (< SHORT_EDGE) is not."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0, 0], [0, 0]])
    cut = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.99], [0.99, 1.0], [0.0, 1.0], [0, 0]])  # edge 0.014
    out = slicing3d.robust_polygons(np.stack([square, cut, square]), np.array([4, 5, 2]))
    assert out.tolist() == [1, 0, 0]  # fewer than 3 vertices: not robust either


@pytest.mark.parametrize("kw", [{}, {"model": "absorption"}, {"model": "mip"}, {"model": "minip"},
                                {"interpolation": "nearest"}, {"step": 0.6},
                                {"compositing": "front_to_back", "early_termination": 0.5},
                                {"crop": ((3.0, -1.0, 2.0), (20.0, 12.0, 30.0))}, {"macrocell_size": 2}])
def test_empty_space_skipping_changes_no_pixel(kw):
    """Reference ``empty_space_skipping=False``; tolerance 0 for the image, the scalar and the sample count."""
    vol = blob()
    for cam in cameras(vol)[:2]:
        on = wv.render(vol, RAMP, cam, method="slicing3d", **kw)
        off = wv.render(vol, RAMP, cam, method="slicing3d", empty_space_skipping=False, **kw)
        assert np.array_equal(on.rgba, off.rgba)
        if on.scalar is not None:
            assert np.array_equal(on.scalar, off.scalar, equal_nan=True)
        assert on.info["samples"] == off.info["samples"] > 0
        assert off.info["skipped_samples"] == 0 and off.info["empty_cell_fraction"] == 0.0
        if kw.get("model") in ("mip", "minip"):
            # Only cells without a valid voxel may be skipped: none here (one NaN voxel per 8^3 cell)
            assert on.info["skipped_samples"] == 0
        else:
            # The third x < 8 of the box is exactly 0 and the blob is below the TF's 0.3 up to x = 9: the cells
            # with x-index 0 (voxels 0 ... 9 with the apron) are empty, a tenth of the samples at least;
            # the blob's core (up to 1) is not
            assert 0.1 * on.info["samples"] < on.info["skipped_samples"] < 0.9 * on.info["samples"]


@pytest.mark.parametrize("order", [{}, {"compositing": "front_to_back", "early_termination": 0.6}])
def test_cell_walk_changes_no_pixel(order):
    """The walk crosses many cells (``macrocell_size=2``) in the four cameras and an axis-aligned
    orthographic one (two of the ray's index directions 0: those faces are never crossed).
    Reference ``empty_space_skipping=False``; tolerance 0 per pixel for the image and the samples."""
    vol = blob()
    axis = wv.Camera.orbit(vol, azimuth=0.0, elevation=0.0, width=20, height=18, parallel_projection=True)
    for cam in cameras(vol) + [axis]:
        on = wv.render(vol, RAMP, cam, method="slicing3d", macrocell_size=2, trace=True, **order)
        off = wv.render(vol, RAMP, cam, method="slicing3d", macrocell_size=2, trace=True, empty_space_skipping=False,
                        **order)
        assert np.array_equal(on.rgba, off.rgba)
        assert np.array_equal(on.info["samples_per_pixel"], off.info["samples_per_pixel"])
        assert on.info["skipped_samples"] > 0


def test_skipping_with_gradient_terms_and_invalid_cells():
    """Gradient-opacity TF (factor <= 1) and a NaN slab (cells without a valid voxel, skipped for MIP too):
    reference ``empty_space_skipping=False``, tolerance 0."""
    vol = blob(nan=False)
    data = np.array(vol.data)
    data[:, :10, :] = np.nan  # the cells with y-index 0 (voxels 0 ... 9 with the apron) have no valid voxel
    nan_vol = wv.Volume(data, spacing=vol.spacing, origin=vol.origin)
    graded = wv.TransferFunction(RAMP.points, unit_distance=3.0, gradient_opacity=[(0.0, 0.2), (0.2, 1.0)])
    cam = cameras(vol)[0]
    for v, tf, model in ((vol, graded, "emission_absorption"), (nan_vol, RAMP, "mip"), (nan_vol, RAMP, "minip")):
        on = wv.render(v, tf, cam, method="slicing3d", model=model)
        off = wv.render(v, tf, cam, method="slicing3d", model=model, empty_space_skipping=False)
        assert np.array_equal(on.rgba, off.rgba)
        if on.scalar is not None:
            assert np.array_equal(on.scalar, off.scalar, equal_nan=True)
        assert on.info["skipped_samples"] > 0


def test_threads_give_the_same_image():
    """threads=1 against threads=2 with skipping and the shortcut on; tolerance 0."""
    vol = blob()
    cam = cameras(vol)[0]
    one = wv.render(vol, RAMP, cam, method="slicing3d", threads=1)
    for threads in (2, 3):  # 22 rows: the tiles split the 8 x 8 squares
        two = wv.render(vol, RAMP, cam, method="slicing3d", threads=threads)
        assert np.array_equal(one.rgba, two.rgba)
        assert one.info["skipped_samples"] == two.info["skipped_samples"] > 0


@pytest.mark.parametrize("kw", [{}, {"compositing": "front_to_back", "early_termination": 0.6}, {"model": "absorption"},
                                {"crop": ((3.0, -1.0, 2.0), (20.0, 12.0, 30.0)), "macrocell_size": 2}])
def test_solid_loop_changes_no_pixel(monkeypatch, kw):
    """Reference: the general loop (``SOLID_LOOP = False``) of the same scene; tolerance 0 for the image and
    per pixel for the samples, and the skipped total (the same walk, the same order of compositing)."""
    vol = blob(nan=False)
    for cam in cameras(vol)[:3]:
        solid = wv.render(vol, RAMP, cam, method="slicing3d", trace=True, **kw)
        monkeypatch.setattr(slicing3d, "SOLID_LOOP", False)
        general = wv.render(vol, RAMP, cam, method="slicing3d", trace=True, **kw)
        monkeypatch.undo()
        assert solid.info["loop"] == "solid" and general.info["loop"] == "general"
        assert np.array_equal(solid.rgba, general.rgba)
        assert np.array_equal(solid.info["samples_per_pixel"], general.info["samples_per_pixel"])
        assert solid.info["skipped_samples"] == general.info["skipped_samples"] > 0
        if "early_termination" in kw:  # some pixels stop early: fewer samples than without termination
            full = wv.render(vol, RAMP, cam, method="slicing3d", compositing="front_to_back")
            assert solid.info["samples"] < full.info["samples"]
    threads = [wv.render(vol, RAMP, cameras(vol)[0], method="slicing3d", threads=n, **kw) for n in (1, 2, 3)]
    assert all(np.array_equal(threads[0].rgba, t.rgba) for t in threads[1:])
    # NaN voxels, nearest and a projection take the general loop
    for v, extra in ((blob(), {}), (vol, {"interpolation": "nearest"}), (vol, {"model": "mip"})):
        assert wv.render(v, RAMP, cameras(vol)[0], method="slicing3d", **extra).info["loop"] == "general"


def test_zero_cells_match_the_transfer_function():
    """``slicing3d.zero_cells``: the table cells whose nodes are all 0 are those wholly inside the
    TF's zero-opacity ranges. Closed form: ``RAMP`` has opacity 0 exactly on ``s <= 0.3``, so cell
    ``i`` (nodes ``lo + i delta``, ``lo + (i + 1) delta``) is zero iff ``lo + (i + 1) delta <= 0.3``:
    ``zero_lo = floor((0.3 - lo) / delta)``, within 1 (the float64 node at 0.3 may round either side);
    ``CAP`` has opacity 0 on ``s >= 0.8`` too, so ``zero_hi = ceil((0.8 - lo) / delta)`` within 1.
    Without a table (``tf_table_tolerance=None``) nothing: ``(0, 0)``."""
    vol = blob(nan=False)
    cam = cameras(vol)[0]
    wp = slicing3d._device.warp()
    cp = slicing3d.scene_params.camera_params(wp, cam, vol)
    for tf, top in ((RAMP, None), (CAP, 0.8)):
        opt = slicing3d.resolve_options(vol, cam, {})
        st, _ = slicing3d.step_table(wp, tf, opt, cp, "cpu")
        lo, hi = slicing3d.zero_cells(st)
        delta = 1.0 / st.inv_delta
        assert abs(lo - math.floor((0.3 - st.lo) / delta)) <= 1 and lo > 0
        if top is None:
            assert hi == st.size - 1
        else:
            assert abs(hi - math.ceil((top - st.lo) / delta)) <= 1 and hi < st.size - 1
    st, _ = slicing3d.step_table(wp, RAMP, dict(opt, tf_table_tolerance=None), cp, "cpu")
    assert slicing3d.zero_cells(st) == (0, 0)


def test_solid_loop_sure_interval_and_zero_cells_change_no_pixel(monkeypatch):
    """The solid loop's sure interval (no box test and no clamp inside the box shrunk twice by the
    coverage margin) and its zero cells (no lookup, no compositing): reference the general loop,
    tolerance 0 for the image, the samples per pixel and the skipped total, with the eye inside the
    volume (the interval starts at ``t = 0``), zero opacity at both ends of the TF, and a volume too
    thin for the sure box (every sample takes the tests)."""
    vol = blob(nan=False)
    thin = wv.Volume(np.asarray(vol.data)[8:10], spacing=(1.0, 0.8, 0.02))  # thinner than 4 coverage margins
    inside = wv.Camera(vol.center + np.array([0.5, 0.3, -2.0]), vol.center + np.array([3.0, 1.0, 8.0]),
                       width=20, height=18)
    for v, cam, tf in ((vol, inside, RAMP), (vol, cameras(vol)[0], CAP), (thin, cameras(thin)[1], RAMP)):
        solid = wv.render(v, tf, cam, method="slicing3d", trace=True)
        monkeypatch.setattr(slicing3d, "SOLID_LOOP", False)
        general = wv.render(v, tf, cam, method="slicing3d", trace=True)
        monkeypatch.undo()
        assert solid.info["loop"] == "solid" and general.info["loop"] == "general"
        assert np.array_equal(solid.rgba, general.rgba) and solid.rgba[..., 3].max() > 0.01  # something drawn
        assert np.array_equal(solid.info["samples_per_pixel"], general.info["samples_per_pixel"])
        assert solid.info["skipped_samples"] == general.info["skipped_samples"]


@pytest.mark.parametrize("kw", [{}, {"empty_space_skipping": False}, {"compositing": "front_to_back", "early_termination": 0.5},
                                {"model": "absorption"}])
def test_solid_runs_of_four_and_inline_table_change_no_pixel(monkeypatch, kw):
    """The solid kernel's runs of four planes (sure, robust, no empty cell on the walk; also without
    skipping, where there is no walk) and its inline stretched-table composite (a table over lengths
    without exact cells: ``tf_table_tolerance=1e-4`` gives 3 length nodes and no exact cell here, the
    default 1e-5 two exact cells, which take ``composite_solid``). Reference: the general loop;
    tolerance 0 for the image, the samples per pixel and the skipped total, for a perspective and a
    parallel view, and threads 1 and 2 alike."""
    vol = blob(nan=False)
    for cam in cameras(vol)[:2]:
        solid = wv.render(vol, CAP, cam, method="slicing3d", tf_table_tolerance=1e-4, trace=True, **kw)
        monkeypatch.setattr(slicing3d, "SOLID_LOOP", False)
        general = wv.render(vol, CAP, cam, method="slicing3d", tf_table_tolerance=1e-4, trace=True, **kw)
        monkeypatch.undo()
        table = solid.info["tf_table"]
        assert solid.info["loop"] == "solid" and general.info["loop"] == "general" and table["exact_cells"] == 0
        assert cam.parallel_projection or table["lengths"] == 3
        assert np.array_equal(solid.rgba, general.rgba) and solid.rgba[..., 3].max() > 0.01  # something drawn
        assert np.array_equal(solid.info["samples_per_pixel"], general.info["samples_per_pixel"])
        assert solid.info["skipped_samples"] == general.info["skipped_samples"]
        assert (solid.info["skipped_samples"] > 0) == kw.get("empty_space_skipping", True)
        two = wv.render(vol, CAP, cam, method="slicing3d", tf_table_tolerance=1e-4, threads=2, **kw)
        assert np.array_equal(solid.rgba, two.rgba)


def test_bad_skipping_options_raise():
    vol = blob()
    cam = cameras(vol)[0]
    with pytest.raises(TypeError, match="empty_space_skipping"):
        wv.render(vol, RAMP, cam, method="slicing3d", empty_space_skipping="yes")
    with pytest.raises(ValueError, match="macrocell_size"):
        wv.render(vol, RAMP, cam, method="slicing3d", macrocell_size=1)
