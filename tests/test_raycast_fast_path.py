"""The ray caster's fast paths against the general kernel and against float64 numpy.

- ``raycast_composite_kernel`` (unshaded emission-absorption / absorption, post, front to back) must
  give the general ``raycast_kernel``'s image bit for bit: same ``@wp.func``s in the same order.
- The step table (``tf_table_tolerance``) must meet its stated error bound, checked against an
  independent float64 evaluation of the docs/conventions.md opacity correction, and carry it into the image
  (unshaded and shaded).
- Casting rays in pixel squares (``RAY_BLOCK``, the composite kernel's cached ``pixel_order``) only
  reorders work: bit-identical images.
- The macro-cell walk skips only samples that add exactly nothing: bit-identical images.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol.renderers import raycast, raycast_route, scene_params as _scene

from cell_face_scene import cell_face_scene
from test_empty_distance import WALK_SPLIT  # COARSE_STEP_CELLS where both marches run (1/8 of a cell)


def blob_scene(n=40):
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    c = (n - 1) / 2
    field = np.exp(-((x - c) ** 2 + (y - 0.8 * c) ** 2 + (z - 1.1 * c) ** 2) / (2 * (n / 6) ** 2))
    field += 0.6 * np.exp(-((x - 0.4 * c) ** 2 + (y - 1.3 * c) ** 2 + (z - 0.7 * c) ** 2) / (2 * (n / 10) ** 2))
    vol = wv.Volume(field.astype(np.float32), spacing=(1.0, 1.1, 0.9))
    # transparent below 0.2, so the macro cells skip a good part of every ray
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.2, 0.0), (0.6, 0.3), (1.6, 0.9)],
                                           range=(0.0, 1.6), unit_distance=4.0)
    return vol, tf


def render_both(vol, tf, cam, **kw):
    raycast_route.COMPOSITE_FAST_PATH = True
    try:
        fast = wv.render(vol, tf, cam, method="raycast", **kw)
        raycast_route.COMPOSITE_FAST_PATH = False
        general = wv.render(vol, tf, cam, method="raycast", **kw)
    finally:
        raycast_route.COMPOSITE_FAST_PATH = True
    # Each image names the kernel that ran, so the equality below cannot pass on a silent fallback
    assert fast.info["kernel"] == "raycast_composite_kernel", kw
    assert general.info["kernel"] == "raycast_kernel", kw
    return fast, general


@pytest.mark.parametrize("kw", [{}, {"model": "absorption"}, {"interpolation": "nearest"},
                                {"empty_space_skipping": False}, {"tf_table_tolerance": None},
                                {"early_termination": None}, {"macrocell_size": 5}, {"step": 0.37},
                                {"early_termination": 0.5}])
def test_composite_kernel_matches_general_kernel_bit_for_bit(kw):
    vol, tf = blob_scene()
    for cam in (wv.Camera.orbit(vol, azimuth=35, elevation=20, width=29, height=23),
                wv.Camera.orbit(vol, azimuth=0, elevation=0, width=24, height=24, parallel_projection=True)):
        fast, general = render_both(vol, tf, cam, **kw)
        assert np.array_equal(fast.rgba, general.rgba), kw  # tolerance 0: same arithmetic, same order
        assert fast.info["samples"] == general.info["samples"], kw  # the same segments are skipped


@pytest.mark.parametrize("tf_kind", ["jump", "ct_skin"])
def test_composite_kernel_matches_general_kernel_where_cells_are_classified_exactly(tf_kind):
    # Step-table cells that cannot meet the tolerance (a jump in the TF; the steep opacity correction of
    # ct_skin where a nears 1) take the exact path inside both kernels: still the same image bit for bit
    vol, _ = blob_scene()
    if tf_kind == "jump":
        tf = wv.TransferFunction([(0.0, 0.1, 0.2, 0.9, 0.0), (0.5, 0.1, 0.2, 0.9, 0.05), (0.5, 1.0, 0.5, 0.1, 0.6),
                                  (1.6, 1.0, 0.9, 0.1, 0.8)], unit_distance=2.0)
    else:
        tf = wv.TransferFunction.preset("ct_skin", range=(0.0, 1.6))
    cam = wv.Camera.orbit(vol, azimuth=25, elevation=30, width=27, height=25)
    fast, general = render_both(vol, tf, cam)
    table = fast.info["tf_table"]
    assert table["size"] > 0 and table["exact_cells"] > 0, table  # a table, with exactly classified cells
    assert np.array_equal(fast.rgba, general.rgba), tf_kind  # tolerance 0
    assert fast.info["samples"] == general.info["samples"]


def test_composite_kernel_matches_general_kernel_with_nan_voxels():
    vol, tf = blob_scene()
    data = vol.data.astype(np.float32).copy()
    data[10:18, 5:30, 12:20] = np.nan
    holed = wv.Volume(data, spacing=vol.spacing)
    fast, general = render_both(holed, tf, wv.Camera.orbit(holed, azimuth=50, elevation=-10, width=26, height=26))
    assert np.array_equal(fast.rgba, general.rgba)  # tolerance 0
    assert np.isfinite(fast.rgba).all()


def test_step_table_meets_its_bound_against_independent_float64():
    vol, tf = blob_scene()
    for tolerance in (1e-4, 1e-5, 1e-6):
        st, info = _scene.step_table_params(_device_warp(), tf, 0.5, tolerance, "cpu")
        assert 0 < info["size"] and info["max_error"] <= tolerance, info
        cells = st.cells.numpy().astype(np.float64).reshape(-1, 2, 4)  # per cell: node, step to the next
        lo, hi = tf.scalar_range
        # independent check: random scalars, the docs/conventions.md formula alpha = 1 - (1 - a)^(h / u)
        s = np.random.default_rng(1).uniform(lo, hi, 20000)
        rgba = tf(s)
        alpha = 1.0 - (1.0 - rgba[:, 3]) ** (0.5 / tf.unit_distance)
        exact = np.concatenate([rgba[:, :3] * alpha[:, None], alpha[:, None]], axis=1)
        x = (s - lo) * (info["size"] - 1) / (hi - lo)
        i = np.minimum(x.astype(int), info["size"] - 2)
        f = (x - i)[:, None]
        approx = cells[i, 0] + f * cells[i, 1]
        tabulated = cells[i, 0, 3] >= 0  # cells marked for exact classification are not interpolated
        assert tabulated.mean() > 0.98
        # the bound is measured on 7 points per table cell and every control point; random points
        # may land nearer a maximum: allow 10 % over it plus float32 rounding of the table (1e-7)
        assert np.abs(approx - exact)[tabulated].max() <= 1.1 * info["max_error"] + 1e-7


def _device_warp():
    from warpvol import _device

    return _device.warp()


@pytest.mark.parametrize("shading", [None, wv.Phong()])
def test_step_table_error_in_the_image_within_its_bound(shading):
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=32, height=32)
    kw = {"early_termination": None, "shading": shading}
    tabulated = wv.render(vol, tf, cam, tf_table_tolerance=1e-4, **kw)
    exact = wv.render(vol, tf, cam, tf_table_tolerance=None, **kw)
    bound = tabulated.info["tf_table"]["max_error"]
    assert tabulated.info["tf_table"]["size"] > 0 and exact.info["tf_table"]["size"] == 0
    # Each segment's premultiplied (colour, alpha) is off by <= bound; Phong is linear in the colour
    # plus k_s alpha, so a shaded segment is off by <= (k_a + k_d + k_s) bound. "Over" moves the
    # pixel by at most twice a segment's error (its own term and the transmittance it leaves).
    gain = 1.0 if shading is None else shading.ambient + shading.diffuse + shading.specular
    n_max = int(np.ceil(np.linalg.norm(vol.bounds[1] - vol.bounds[0]) / tabulated.info["options"]["step"])) + 2
    diff = np.abs(tabulated.rgba.astype(np.float64) - exact.rgba)
    assert diff.max() <= 2 * n_max * gain * bound
    assert diff.max() > 0  # the table really was used


JUMP_TF = [(0.0, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.0), (0.5, 1, 0.5, 0.2, 0.6), (1.6, 1, 0.5, 0.2, 0.6)]
OPAQUE_TF = [(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.9, 1, 0.6, 0.3, 1.0), (1.6, 1, 0.6, 0.3, 1.0)]


@pytest.mark.parametrize("points", [JUMP_TF, OPAQUE_TF], ids=["jump", "opacity_reaches_1"])
def test_step_table_classifies_unfit_cells_exactly(points):
    # A jump, or the infinite slope of 1 - (1 - a)^(h/u) where a reaches 1, cannot be followed by a
    # linear table within 1e-5: those few cells are marked and classified exactly, the rest tabulated
    vol, _ = blob_scene()
    tf = wv.TransferFunction(points, unit_distance=4.0)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=32, height=32)
    tabulated = wv.render(vol, tf, cam, early_termination=None)
    exact = wv.render(vol, tf, cam, early_termination=None, tf_table_tolerance=None)
    info = tabulated.info["tf_table"]
    assert info["size"] > 0 and 1 <= info["exact_cells"] <= info["size"] / 64, info
    assert info["max_error"] <= 1e-5
    n_max = int(np.ceil(np.linalg.norm(vol.bounds[1] - vol.bounds[0]) / tabulated.info["options"]["step"])) + 2
    # plus 1e-5 for float32 rounding of the two paths (the exact one computes each segment's length
    # as a difference of ray parameters ~100 steps long; observed up to 7e-7)
    diff = np.abs(tabulated.rgba.astype(np.float64) - exact.rgba).max()
    assert diff <= 2 * n_max * info["max_error"] + 1e-5


@pytest.mark.parametrize("end", ["first", "last"])
def test_step_table_jump_at_an_end_point_stays_exact(end):
    # A jump at the TF's first (last) point: scalars beyond it take the outer point's value (a = 0),
    # not the inner one. The table used to clamp its edge node (the inner value) outward and painted
    # every voxel below the first point opaque (error 0.99); now the jump's cell is marked exact and
    # the two paths agree to float32 rounding of the segment lengths (the test above: 1e-5).
    data = np.full((16, 16, 16), -0.5, np.float32)
    data[:, :, 8:] = 0.5
    if end == "first":
        points = [(0.0, 1, 0, 0, 0.0), (0.0, 1, 0, 0, 0.5), (1.0, 1, 0, 0, 0.5)]
    else:
        points, data = [(0.0, 1, 0, 0, 0.5), (1.0, 1, 0, 0, 0.5), (1.0, 1, 0, 0, 0.0)], data + 1.0
    vol, tf = wv.Volume(data), wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, azimuth=0, elevation=0, width=16, height=16, parallel_projection=True)
    for skipping in (True, False):
        tabulated = wv.render(vol, tf, cam, empty_space_skipping=skipping)
        exact = wv.render(vol, tf, cam, empty_space_skipping=skipping, tf_table_tolerance=None)
        assert tabulated.info["tf_table"]["size"] > 0
        assert np.abs(tabulated.rgba - exact.rgba).max() <= 1e-5
        shown = exact.alpha > 0.9  # the half of the cube inside the TF's range, opaque; the rest a = 0
        assert 0.1 < shown.mean() < 0.6 and (exact.alpha == 0).mean() > 0.3


def test_step_table_refused_when_too_many_cells_are_unfit():
    # 1500 jumps: over 1/64 of the cells need exact classification at every size, so no table
    vol, _ = blob_scene()
    stairs = [(x, 1, 1, 1, (k % 2) * 0.5) for k in range(1500) for x in (k / 1500 * 1.6, (k + 1) / 1500 * 1.6)]
    img = wv.render(vol, wv.TransferFunction(stairs),
                    wv.Camera.orbit(vol, azimuth=10, elevation=10, width=16, height=16))
    info = img.info["tf_table"]
    assert info["size"] == 0 and "exactly" in info["reason"], info
    assert info["exact_cells_at_largest_size"] > 65535 / 64


def test_step_table_not_used_where_it_does_not_apply():
    vol, tf = blob_scene()
    cam = wv.Camera.orbit(vol, azimuth=10, elevation=10, width=12, height=12)
    for kw in ({"model": "emission"}, {"classification": "pre"}, {"model": "mip"},
               {"model": "scattering"}, {"classification": "preintegrated"}):
        assert wv.render(vol, tf, cam, **kw).info["tf_table"]["size"] == 0, kw


@pytest.mark.parametrize("value, exc", [(0.0, ValueError), (-1e-3, ValueError), (2.0, ValueError),
                                        ("small", TypeError), (float("nan"), ValueError)])
def test_tf_table_tolerance_validated(value, exc):
    vol, tf = blob_scene(8)
    with pytest.raises(exc, match="tf_table_tolerance"):
        wv.render(vol, tf, wv.Camera.orbit(vol, azimuth=0, elevation=0, width=4, height=4), tf_table_tolerance=value)


@pytest.mark.parametrize("block", [1, 3, 16])
def test_ray_order_in_pixel_squares_changes_nothing(block, monkeypatch):
    vol, tf = blob_scene(24)
    # leaves partial squares at the right and bottom
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=30, width=37, height=23)
    for kw in ({}, {"model": "mip"}, {"shading": wv.Phong()}):
        reference = wv.render(vol, tf, cam, **kw)  # RAY_BLOCK = 8
        monkeypatch.setattr(raycast, "RAY_BLOCK", block)
        img = wv.render(vol, tf, cam, **kw)
        monkeypatch.setattr(raycast, "RAY_BLOCK", 8)
        # tolerance 0: each pixel is computed exactly once, with the same arithmetic
        assert np.array_equal(img.rgba, reference.rgba), kw
        assert np.isfinite(img.rgba).all(), kw


@pytest.mark.parametrize("width, height, block", [(37, 23, 8), (5, 3, 16), (9, 17, 3)])
def test_pixel_order_visits_each_pixel_once_in_squares(width, height, block, monkeypatch):
    # The composite kernel's cached visiting order (raycast.pixel_order, row * 65536 + col): a
    # bijection onto the pixels, square by square (closed form of geometry.pixel_in_blocks)
    monkeypatch.setattr(raycast, "RAY_BLOCK", block)
    from warpvol import _device
    packed = raycast.pixel_order(_device.warp(), width, (0, height), "cpu").numpy()
    rows, cols = packed >> 16, packed & 65535
    assert np.array_equal(np.sort(rows * width + cols), np.arange(width * height))  # each pixel once
    b = min(block, height)
    first = min(block, width)  # the first square: rows 0 .. b-1, columns 0 .. first-1, row by row
    assert np.array_equal(rows[:b * first], np.repeat(np.arange(b), first))
    assert np.array_equal(cols[:b * first], np.tile(np.arange(first), b))
    assert np.all(rows[:b * width] < b)  # the first band holds the first block rows


@pytest.mark.parametrize("width, height, tile_bands", [(37, 48, 2), (20, 45, 1), (16, 8, 1)])
def test_pixel_order_interleaves_bands_over_tiles(width, height, tile_bands):
    # With a tile (launch_tiles' rays per tile, whole bands of RAY_BLOCK rows) tile t of T casts bands
    # t, t + T, ... (closed form), each band's rays in the order of the band order; still a bijection
    from warpvol import _device
    wp, block = _device.warp(), raycast.RAY_BLOCK
    band = block * width
    plain = raycast.pixel_order(wp, width, (0, height), "cpu").numpy()
    packed = raycast.pixel_order(wp, width, (0, height), "cpu", tile_bands * band).numpy()
    assert np.array_equal(np.sort(packed), np.sort(plain))  # each pixel once
    bands = [plain[b * band:(b + 1) * band] for b in range(-(-height // block))]
    tiles = -(-len(bands) // tile_bands)
    expected = np.concatenate([bands[b] for t in range(tiles) for b in range(t, len(bands), tiles)])
    assert np.array_equal(packed, expected)
    sizes = [len(b) for b in bands]
    order = [b for t in range(tiles) for b in range(t, len(bands), tiles)]
    assert np.array_equal((packed >> 16) // block, np.repeat(order, [sizes[b] for b in order]))  # rows by band


@pytest.mark.parametrize("voxels", [0.5, 1.0, 4.0])
def test_band_order_on_one_thread_changes_nothing(voxels, monkeypatch):
    # One thread casts the bands in order, two or more interleave them over the tiles (264 rows: two
    # bands a tile at 2 threads, 17 tiles, tile t casting bands t and t + 17). Every ray is cast
    # alone, so the image and the samples are the same bit for bit (tolerance 0) for either order, any
    # thread count, and against the interleaved order forced onto one thread.
    from warpvol import _device
    vol, tf = blob_scene(32)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=24, height=264)
    kw = dict(step=voxels * min(vol.spacing), macrocell_size=4, early_termination=0.6)
    one = wv.render(vol, tf, cam, threads=1, **kw)
    assert one.info["kernel"] == "raycast_composite_kernel"
    assert one.alpha.max() > 0.3  # the blobs are seen
    wp, band = _device.warp(), raycast.RAY_BLOCK * cam.width
    assert raycast._tile_size(cam, 2) == 2 * band  # the 2-thread frame interleaves two bands a tile
    interleaved = raycast.pixel_order(wp, cam.width, (0, cam.height), "cpu", raycast._tile_size(cam, 2)).numpy()
    plain = raycast.pixel_order(wp, cam.width, (0, cam.height), "cpu").numpy()
    assert not np.array_equal(interleaved, plain)  # the two orders differ here
    for threads in (2, 3):
        img = wv.render(vol, tf, cam, threads=threads, **kw)
        assert np.array_equal(img.rgba, one.rgba), threads
        assert img.info["samples"] == one.info["samples"], threads
    original = raycast.pixel_order
    monkeypatch.setattr(raycast, "pixel_order", lambda wp, width, rows, device, tile=None: original(
        wp, width, rows, device, raycast._tile_size(cam, 2)))  # the interleaved order on one thread
    forced = wv.render(vol, tf, cam, threads=1, **kw)
    assert np.array_equal(forced.rgba, one.rgba)
    assert forced.info["samples"] == one.info["samples"]


@pytest.mark.parametrize("voxels", [0.5, 1.0, 2.0, 3.0, 6.0])
def test_runs_of_empty_cells_are_crossed_exactly(voxels, monkeypatch):
    # Small blobs far apart in 4-voxel cells: rays cross long runs of empty cells (crossed face by
    # face, cell_walk_step) between material, at steps that walk and that look cells up
    monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", WALK_SPLIT)
    n = 40
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    field = np.zeros((n, n, n))
    for c in (6.0, 20.0, 33.0):
        field += np.exp(-((x - c) ** 2 + (y - c) ** 2 + (z - 0.9 * c) ** 2) / (2 * 2.0 ** 2))
    vol = wv.Volume(field.astype(np.float32))
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.1, 0.0), (1.0, 0.7)],
                                           range=(0.0, 1.0), unit_distance=3.0)
    cam = wv.Camera.orbit(vol, azimuth=40, elevation=30, width=29, height=27)
    kw = dict(step=voxels, macrocell_size=4)
    fast, general = render_both(vol, tf, cam, **kw)
    march = "walk" if voxels <= 0.5 else "lookup"  # COARSE_STEP_CELLS 1/8 of a 4-voxel cell
    assert fast.info["cell_march"] == march and fast.info["empty_cell_fraction"] > 0.8, voxels
    assert np.array_equal(fast.rgba, general.rgba), voxels  # tolerance 0: skipped samples add nothing
    assert fast.alpha.max() > 0.3, voxels  # the blobs are seen
    if march == "walk":
        assert fast.info["samples"] == general.info["samples"], voxels  # the same segments are skipped
    else:  # a midpoint within rounding of a face may be sampled or skipped (exact by the apron)
        assert abs(fast.info["samples"] - general.info["samples"]) <= 4, voxels
    monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", 1e9 if march == "lookup" else 0.0)  # the other march
    other = wv.render(vol, tf, cam, threads=1, **kw)
    two = wv.render(vol, tf, cam, threads=2, **kw)
    assert other.info["cell_march"] != march, voxels
    assert np.array_equal(other.rgba, fast.rgba) and np.array_equal(two.rgba, fast.rgba), voxels


def test_cell_walk_is_exact_for_rays_along_cell_faces(monkeypatch):
    # Orthographic rays down z through pixel centres on voxel columns that are multiples of the
    # cell size: midpoints sit on cell faces, where a walk's rounding could pick either cell.
    monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", 1e9)  # the walk (the default looks cells up)
    vol, tf, cam = cell_face_scene()
    for kw in ({}, {"macrocell_size": 4}, {"interpolation": "nearest"}):
        on = wv.render(vol, tf, cam, **kw)
        off = wv.render(vol, tf, cam, empty_space_skipping=False, **kw)
        assert on.info["cell_march"] == "walk", kw
        assert np.array_equal(on.rgba, off.rgba), kw  # tolerance 0: skipped samples add exactly nothing
        assert on.info["samples"] < off.info["samples"], kw
        assert on.alpha.max() > 0.5, kw  # the sheets are seen


def test_macro_cells_see_one_voxel_beyond_each_face():
    # The walk's exactness rests on this: a cell's min / max cover voxels I B - 1 ... (I+1) B + 1
    field = np.zeros((20, 20, 40), np.float32)
    field[5, 5, 15] = 1.0  # last voxel before cell 2 (x in [16, 24]) along x
    field[5, 5, 33] = 2.0  # first voxel past cell 3 (x in [24, 32]) along x, its upper apron
    vol = wv.Volume(field)
    grid, mm = _scene.minmax_grid(_device_warp(), vol, 8, "cpu", 1)
    assert mm[0, 0, 1, 1] == 1.0 and mm[0, 0, 2, 1] == 1.0  # cells 1 and 2 both see x = 15
    assert mm[0, 0, 3, 1] == 2.0 and mm[0, 0, 4, 1] == 2.0  # cells 3 and 4 both see x = 33
    assert mm[0, 0, 0, 1] == 0.0 and mm[0, 0, 2, 0] == 0.0  # cell 0 sees neither; minima stay 0


# Coarse steps: the composite kernel looks each midpoint's macro cell up instead of walking
# (raycast.cell_lookup); the same segments and samples, so the same image bit for bit.
@pytest.mark.parametrize("kw", [{}, {"model": "absorption"}, {"interpolation": "nearest"},
                                {"empty_space_skipping": False}, {"tf_table_tolerance": None},
                                {"macrocell_size": 5}, {"early_termination": 0.5}])
def test_cell_lookup_matches_general_kernel_bit_for_bit(kw):
    vol, tf = blob_scene(32)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=23, height=21)
    for voxels in (1.5, 2.5, 4.0):
        fast, general = render_both(vol, tf, cam, step=voxels * min(vol.spacing), **kw)
        march = "none" if kw.get("empty_space_skipping") is False else "lookup"
        assert fast.info["cell_march"] == march and general.info["cell_march"] is None, kw
        assert np.array_equal(fast.rgba, general.rgba), (kw, voxels)  # tolerance 0: same arithmetic, order
        # A midpoint within rounding of a face may find the neighbouring cell (exact by the apron):
        # the sample counts may differ by such segments only, here none or a handful of 1e4
        assert abs(fast.info["samples"] - general.info["samples"]) <= 4, (kw, voxels)


@pytest.mark.parametrize("interior", [True, False])
@pytest.mark.parametrize("termination", [0.3, 0.8, None])
def test_lookup_run_ends_match_general_kernel_bit_for_bit(interior, termination, monkeypatch):
    # At coarse steps a run of solid segments that ends within four segments (the next midpoint's cell
    # empty, or the ray's exit) takes its last two or three segments together (solid_blocks.
    # solid_lookup_run: sampled in lanes, composited in order with each step's termination test).
    # Small macro cells and steps of 1.5 to 6 voxels make many such ends; early termination at 0.3 and
    # 0.8 stops rays inside them. Interior rays (lanes) and clamped ones (INTERIOR_PATH off)
    from warpvol.renderers import raycast_composite_kernel as composite
    monkeypatch.setattr(composite, "INTERIOR_PATH", interior)
    vol, tf = blob_scene(36)
    cam = wv.Camera.orbit(vol, azimuth=40, elevation=25, width=31, height=27)
    for voxels in (1.5, 2.0, 3.0, 4.0, 6.0):
        fast, general = render_both(vol, tf, cam, step=voxels * min(vol.spacing), macrocell_size=4,
                                    early_termination=termination)
        assert fast.info["cell_march"] == "lookup", voxels
        assert np.array_equal(fast.rgba, general.rgba), voxels  # tolerance 0: same segments, arithmetic, order
        assert abs(fast.info["samples"] - general.info["samples"]) <= 4, voxels  # midpoints on a face
        assert fast.alpha.max() > 0.25, voxels


def test_cell_lookup_and_walk_give_the_same_image(monkeypatch):
    vol, tf = blob_scene(32)
    data = vol.data.astype(np.float32).copy()
    data[8:14, 5:25, 10:16] = np.nan  # NaN voxels: material fraction below 1 near the hole
    holed = wv.Volume(data, spacing=vol.spacing)
    cam = wv.Camera.orbit(holed, azimuth=-40, elevation=25, width=22, height=20)
    for voxels in (0.5, 1.0, 3.0):
        kw = dict(step=voxels * min(vol.spacing))
        monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", 0.0)  # always look up
        looked = wv.render(holed, tf, cam, **kw)
        monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", 1e9)  # always walk
        walked = wv.render(holed, tf, cam, **kw)
        assert (looked.info["cell_march"], walked.info["cell_march"]) == ("lookup", "walk")
        assert np.array_equal(looked.rgba, walked.rgba), voxels  # tolerance 0
        assert np.isfinite(looked.rgba).all() and looked.alpha.max() > 0.3, voxels  # the blobs are seen
        threads = wv.render(holed, tf, cam, threads=1, **kw)  # COARSE_STEP_CELLS still 1e9: the walk
        monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", 0.0)
        one = wv.render(holed, tf, cam, threads=1, **kw)
        two = wv.render(holed, tf, cam, threads=2, **kw)
        assert np.array_equal(one.rgba, two.rgba) and np.array_equal(one.rgba, threads.rgba), voxels


def test_cell_lookup_is_exact_for_rays_along_cell_faces():
    # As test_cell_walk_is_exact_for_rays_along_cell_faces, at steps that take the lookup: midpoints on
    # the face x = 16 may find either cell; skipping must still drop only samples adding exactly nothing
    vol, tf, cam = cell_face_scene()
    for kw in ({"step": 1.25}, {"step": 2.0, "macrocell_size": 4}, {"step": 3.0, "interpolation": "nearest"}):
        on = wv.render(vol, tf, cam, **kw)
        off = wv.render(vol, tf, cam, empty_space_skipping=False, **kw)
        assert on.info["cell_march"] == "lookup", kw
        assert off.info["cell_march"] == "none", kw  # without skipping no cell is read
        assert np.array_equal(on.rgba, off.rgba), kw  # tolerance 0: skipped samples add exactly nothing
        assert on.info["samples"] < off.info["samples"], kw
        assert on.alpha.max() > 0.5, kw  # the sheets are seen


@pytest.mark.parametrize("voxels", [0.5, 1.0, 4.0])
def test_rays_per_thread_and_threads_change_nothing(voxels, monkeypatch):
    # Each composite-kernel thread casts RAYS_PER_THREAD rays (one copy of the kernel's arguments for
    # all of them); 29 x 23 = 667 rays is no multiple of 3, 8 or 32, so the last thread of a tile casts
    # fewer. Walking (0.5 voxels: the solid hot loop) and looking up (1, 4 voxels: its own hot loop):
    # every ray is cast once, alone, so the image is the same for any grouping and thread count.
    from warpvol.renderers import raycast_composite_kernel as composite
    vol, tf = blob_scene(32)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=29, height=23)
    kw = dict(step=voxels * min(vol.spacing), macrocell_size=4, early_termination=0.6)
    monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", WALK_SPLIT)
    monkeypatch.setattr(composite, "RAYS_PER_THREAD", 1)
    base = wv.render(vol, tf, cam, threads=1, **kw)
    assert base.info["kernel"] == "raycast_composite_kernel"
    assert base.info["cell_march"] == ("walk" if voxels <= 0.5 else "lookup")
    assert base.alpha.max() > 0.3  # the blobs are seen
    for per in (3, 8, 32):
        monkeypatch.setattr(composite, "RAYS_PER_THREAD", per)
        for threads in (1, 2):
            img = wv.render(vol, tf, cam, threads=threads, **kw)
            assert np.array_equal(img.rgba, base.rgba), (per, threads)  # tolerance 0: the same rays
            assert img.info["samples"] == base.info["samples"], (per, threads)
