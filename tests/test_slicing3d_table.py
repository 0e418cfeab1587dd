"""The step table of ``method="slicing3d"`` (``tf_table_tolerance``), against exact classification.

- The table over lengths (perspective slabs ``step / cos phi``, ``scene_params.step_table_error`` with
  ``lengths >= 2``) meets its measured error at random scalars and lengths (bound: 1.1 x the measured
  maximum plus float32 rounding, as for raycast's table).
- The image is within ``2 N (1.1 e + 1e-6)`` of the exact render (``tf_table_tolerance=None``):
  ``N`` samples per pixel, each off by the table error ``e`` (derivation at the test).
- A table whose every cell is marked exact renders the exact image bit for bit (the per-cell
  fallback is exact classification), as does any model the table does not serve.
- Any thread count gives the same image (tolerance 0); bad values raise.
Volumes <= 24^3, images <= 24^2.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol.renderers import scene_params, slicing3d, stretched_table
from test_slicing3d_shortcuts import RAMP, blob

TF = wv.TransferFunction([(0.0, 0.1, 0.2, 0.9, 0.0), (0.25, 0.2, 0.4, 1.0, 0.05), (0.6, 1.0, 0.6, 0.1, 0.7),
                          (1.0, 1.0, 1.0, 0.8, 0.95)], unit_distance=1.5)


def scene(n=20):
    z, y, x = np.mgrid[0:n, 0:n + 2, 0:n + 4].astype(np.float64)
    f = np.exp(-((x - 0.55 * n) ** 2 + (y - 0.5 * n) ** 2 + (z - 0.45 * n) ** 2) / (0.12 * n * n))
    return wv.Volume(f.astype(np.float32), spacing=(1.0, 0.8, 1.2), origin=(0.5, -1.0, 2.0))


def cameras(vol):
    return {"persp": wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=24, height=22, view_angle=50.0),
            "ortho": wv.Camera.orbit(vol, azimuth=-60.0, elevation=-15.0, width=22, height=24,
                                     parallel_projection=True)}


def test_table_over_lengths_meets_its_measured_error():
    step, stretch, size = 0.9, 1.3, 1024
    lengths = stretched_table.stretch_lengths(TF, step, stretch, 1e-4)
    assert lengths >= 3  # opacity 0.95 per 1.5: the length needs interior nodes at 1e-4
    cells, cell_error = scene_params.step_table_error(TF, step, 0.0, 1.0, size, lengths, stretch)
    assert cells.shape == (size, lengths, 4)  # node values
    rng = np.random.default_rng(3)
    s, r = rng.uniform(0.0, 1.0, 20000), rng.uniform(1.0, stretch, 20000)
    exact = scene_params.step_table_values(TF, step * r, s)
    x, y = s * (size - 1), (r - 1.0) * (lengths - 1) / (stretch - 1.0)
    i, j = np.minimum(x.astype(int), size - 2), np.minimum(y.astype(int), lengths - 2)
    fx, fy = (x - i)[:, None], (y - j)[:, None]
    a = cells[i, j] + fx * (cells[i + 1, j] - cells[i, j])
    b = cells[i, j + 1] + fx * (cells[i + 1, j + 1] - cells[i, j + 1])
    err = np.abs(a + fy * (b - a) - exact).max(axis=1)
    # Measured at 7 points per scalar cell and 3 per length interval; random points may land nearer a
    # maximum: 10 % over the cell's measured error, plus the float32 rounding of the cells (1e-7)
    assert np.all(err <= 1.1 * cell_error[i] + 1e-7)
    assert np.mean(cell_error <= 1e-4) > 0.98 and err.max() > 0  # the kinks put the rest above


@pytest.mark.parametrize("view", ["persp", "ortho"])
@pytest.mark.parametrize("kw", [{}, {"model": "absorption"}, {"compositing": "front_to_back"}])
def test_image_within_the_bound_of_exact_classification(view, kw):
    vol = scene()
    cam = cameras(vol)[view]
    tabulated = wv.render(vol, TF, cam, method="slicing3d", tf_table_tolerance=1e-4, trace=True, **kw)
    exact = wv.render(vol, TF, cam, method="slicing3d", tf_table_tolerance=None, **kw)
    info = tabulated.info["tf_table"]
    assert info["size"] > 0 and exact.info["tf_table"]["size"] == 0
    assert ("lengths" in info) == (view == "persp")  # a parallel view has the one length step
    # Each tabulated sample's premultiplied (c alpha, alpha) is off by <= e = 1.1 x the measured
    # max_error (random points, see above) + 1e-6 (float32 table, length fraction from float32
    # 1 / cos phi); "over" moves the pixel by <= 2 e per sample (its own term and the transmittance
    # it leaves), so a pixel of N samples is off by <= 2 N e.
    n = tabulated.info["samples_per_pixel"].astype(np.float64)[..., None]
    diff = np.abs(tabulated.rgba.astype(np.float64) - exact.rgba)
    assert np.all(diff <= 2.0 * n * (1.1 * info["max_error"] + 1e-6))
    assert diff.max() > 0  # the table really was used


def test_jump_cells_are_classified_exactly_within_the_bound():
    vol = scene()
    cam = cameras(vol)["persp"]
    jump = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.0), (0.5, 1, 0.5, 0.2, 0.6),
                                (1.0, 1, 0.5, 0.2, 0.6)], unit_distance=1.5)
    tabulated = wv.render(vol, jump, cam, method="slicing3d", trace=True)
    exact = wv.render(vol, jump, cam, method="slicing3d", tf_table_tolerance=None)
    info = tabulated.info["tf_table"]
    assert info["size"] > 0 and info["exact_cells"] >= 1 and info["lengths"] >= 2  # the jump's cell
    # The bound of test_image_within_the_bound_of_exact_classification
    n = tabulated.info["samples_per_pixel"].astype(np.float64)[..., None]
    diff = np.abs(tabulated.rgba.astype(np.float64) - exact.rgba)
    assert np.all(diff <= 2.0 * n * (1.1 * info["max_error"] + 1e-6)) and diff.max() > 0


def test_exact_cells_and_untabulated_models_give_the_exact_image(monkeypatch):
    vol = scene(16)
    cam = cameras(vol)["persp"]
    exact = wv.render(vol, TF, cam, method="slicing3d", tf_table_tolerance=None)
    # Every cell misses a tolerance of 1e-12: with no limit on exact cells, the table marks them all
    monkeypatch.setattr(scene_params, "STEP_TABLE_MAX_EXACT_FRACTION", 1.0)
    monkeypatch.setattr(scene_params, "STEP_TABLE_SIZES", (1024,))
    marked = wv.render(vol, TF, cam, method="slicing3d", tf_table_tolerance=1e-12)
    assert marked.info["tf_table"]["exact_cells"] == marked.info["tf_table"]["size"] - 1
    assert np.array_equal(marked.rgba, exact.rgba)
    monkeypatch.undo()
    for kw in ({"model": "mip"}, {"model": "minip"}):
        img = wv.render(vol, TF, cam, method="slicing3d", **kw)
        assert img.info["tf_table"]["size"] == 0
        assert np.array_equal(img.scalar, wv.render(vol, TF, cam, method="slicing3d", tf_table_tolerance=None,
                                                    **kw).scalar, equal_nan=True)
    graded = wv.TransferFunction(TF.points, unit_distance=1.5, gradient_opacity=[(0.0, 0.2), (0.3, 1.0)])
    assert wv.render(vol, graded, cam, method="slicing3d").info["tf_table"]["size"] == 0


def test_table_with_skipping_nan_voxels_and_threads():
    vol = blob((18, 20, 22))
    cam = wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=24, height=22)
    one = wv.render(vol, RAMP, cam, method="slicing3d", threads=1)
    assert one.info["tf_table"]["size"] > 0 and one.info["empty_cell_fraction"] > 0
    assert np.array_equal(one.rgba, wv.render(vol, RAMP, cam, method="slicing3d", threads=2).rgba)
    # Skipping stays exact with the table (its cells are tested too)
    assert np.array_equal(one.rgba, wv.render(vol, RAMP, cam, method="slicing3d", threads=2,
                                              empty_space_skipping=False).rgba)
    assert np.all(np.isfinite(one.rgba))


def test_stretch_is_the_corner_ray():
    from warpvol import _device

    wp = _device.warp()
    vol = scene(8)
    cam = cameras(vol)["persp"]
    stretch = slicing3d.table_stretch(scene_params.camera_params(wp, cam, vol))
    # Closed form: the corner pixel centre at (u, v) = (1 - 1/W, 1 - 1/H) of the image plane at distance 1
    t = np.tan(np.radians(cam.view_angle) / 2.0)
    u, v = (1.0 - 1.0 / cam.width) * t * cam.aspect, (1.0 - 1.0 / cam.height) * t
    assert stretch == pytest.approx(np.sqrt(1.0 + u * u + v * v) * (1.0 + 1e-6), rel=1e-6)  # float32 w, h
    # ... and no pixel's 1 / cos phi exceeds it (the reference's float64 rays)
    assert stretch >= 1.0 / np.min(cam.rays()[1] @ cam.direction)
    assert slicing3d.table_stretch(scene_params.camera_params(wp, cameras(vol)["ortho"], vol)) == 1.0


@pytest.mark.parametrize("value, exc", [(0.0, ValueError), (-1e-3, ValueError), (2.0, ValueError),
                                        ("small", TypeError), (float("nan"), ValueError)])
def test_tf_table_tolerance_validated(value, exc):
    vol = scene(8)
    cam = wv.Camera.orbit(vol, azimuth=0, elevation=0, width=4, height=4)
    with pytest.raises(exc, match="tf_table_tolerance"):
        wv.render(vol, TF, cam, method="slicing3d", tf_table_tolerance=value)
