"""Exact empty-space tests (``renderers.empty_flags``) and the macro-cell grid's numpy reduction.

- A cell whose range is one value where the TF's opacity is 0 (a plateau at the scalar minimum of a
  ramp that rises from 0 there) is flagged empty; skipping it changes no bit of the image.
- ``tf_zero_at`` claims "adds nothing" only where a constant volume of that value renders exactly 0,
  and the step-table cell test replaces the old one-table-spacing margin without losing exactness.
- The separable numpy min/max reduction equals ``macrocells.minmax_kernel`` bit for bit, also in its
  one-read form (``cell_grid.block_minmax``, any band and thread count), and on a new float32
  volume it is the scan for invalid voxels: ``has_invalid`` and ``scalar_range`` as ``Volume``
  finds them, the masked kernel's grid with NaN / Inf voxels, the same images.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.kernels import macrocells
from warpvol.renderers import cell_grid, empty_flags, raycast_route, scene_params as _scene

RAMP = wv.TransferFunction.from_colormap("viridis", opacity=[(0.25, 0.0), (1.25, 0.8)], range=(0.25, 1.25),
                                         unit_distance=4.0)  # opacity 0 only at the minimum 0.25


def plateau_scene(n=33, invalid=False):
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    field = 0.45 + 0.7 * np.exp(-((x - 24) ** 2 + (y - 16) ** 2 + (z - 15) ** 2) / (2 * 6.0 ** 2))
    field[:, :, :16] = 0.25  # the plateau: x < 16 exactly at the minimum, where the opacity rises from 0
    field = field.astype(np.float32)
    if invalid:
        field[3, 4, 5] = np.nan
    return wv.Volume(field)


def test_plateau_cells_are_flagged_empty_and_skipping_them_is_exact():
    vol = plateau_scene()
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=31, height=29)
    for kw in ({}, {"step": 2.3}, {"interpolation": "nearest"}, {"tf_table_tolerance": None}, {"model": "absorption"}):
        on = wv.render(vol, RAMP, cam, **kw)
        off = wv.render(vol, RAMP, cam, empty_space_skipping=False, **kw)
        # Closed form: 4^3 cells of 8 voxels; cells x = 0, 1 see voxels x <= 17 with their apron, and x = 16,
        # 17 hold 0.45 + ...: only cell x = 0 (voxels 0 ... 9) is all plateau, so 16 of 64 cells are empty
        assert on.info["empty_cell_fraction"] == 16 / 64, kw
        assert np.array_equal(on.rgba, off.rgba), kw  # tolerance 0: a skipped sample adds exactly nothing
        assert on.info["samples"] < off.info["samples"], kw
        assert on.alpha.max() > 0.3, kw  # the blob is seen
    # Both kernels agree (also at coarse steps, where the fast kernel pairs segments across cells),
    # and any thread count gives the same image
    for step in (0.5, 3.1, 4.0):
        raycast_route.COMPOSITE_FAST_PATH = False
        try:
            general = wv.render(vol, RAMP, cam, step=step)
        finally:
            raycast_route.COMPOSITE_FAST_PATH = True
        fast1, fast2 = wv.render(vol, RAMP, cam, step=step, threads=1), wv.render(vol, RAMP, cam, step=step, threads=2)
        assert general.info["kernel"] == "raycast_kernel" and fast1.info["kernel"] == "raycast_composite_kernel"
        assert np.array_equal(general.rgba, fast1.rgba), step  # tolerance 0: same arithmetic, same order
        assert np.array_equal(fast1.rgba, fast2.rgba), step  # tolerance 0: tiles are disjoint
        assert general.info["samples"] == fast1.info["samples"], step  # the same segments are skipped


def test_single_value_rule_needs_valid_voxels_and_post_classification():
    # With a NaN voxel the renormalised blend s / m need not be the plateau value: no point rule
    vol = plateau_scene(invalid=True)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=20, width=24, height=24)
    on = wv.render(vol, RAMP, cam)
    off = wv.render(vol, RAMP, cam, empty_space_skipping=False)
    assert on.info["empty_cell_fraction"] == 0.0
    assert np.array_equal(on.rgba, off.rgba)  # tolerance 0
    # Pre-classification keeps the range test (no point rule; 1e-6 rounding margin): nothing is flagged
    assert wv.render(plateau_scene(), RAMP, cam, classification="pre").info["empty_cell_fraction"] == 0.0


@pytest.mark.parametrize("v, tolerance, zero", [(0.0, 1e-5, True), (-0.5, 1e-5, True), (1e-3, 1e-5, False),
                                                (0.45, 1e-5, True), (0.7, 1e-5, False), (0.3, None, True),
                                                (0.3, 1e-5, False)])
def test_tf_zero_at_matches_a_constant_volume_render(v, tolerance, zero):
    # Opacity 0 at and below 0 (the first point), rising, 0 again on [0.3, 0.5], then rising. At 0.3 the
    # exact TF is 0, but the step table's lookup blends in its node below 0.3 (0.3 (N - 1) is no integer
    # for N = 1024 ... 65536), which is not 0: only the table-free render leaves 0.3 transparent.
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.2, 1, 0.5, 0.2, 0.6), (0.3, 1, 1, 1, 0.0),
                              (0.5, 1, 1, 1, 0.0), (1.0, 0.2, 0.4, 1, 0.9)], unit_distance=2.0)
    vol = wv.Volume(np.full((9, 9, 9), np.float32(v), np.float32))
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=25, width=12, height=12)
    wp = _device.warp()
    st, _ = _scene.step_table_params(wp, tf, 0.5, tolerance, "cpu")
    claimed = bool(empty_flags.tf_zero_at(_scene.tf_params(wp, tf, "cpu"), st, np.array([v], np.float32))[0])
    assert claimed == zero
    kw = dict(step=0.5, tf_table_tolerance=tolerance)
    img = wv.render(vol, tf, cam, empty_space_skipping=False, **kw)
    if claimed:
        assert img.alpha.max() == 0.0  # closed form: every sample adds exactly nothing
    else:
        assert img.alpha.max() > 0.0
    on = wv.render(vol, tf, cam, **kw)
    assert on.info["empty_cell_fraction"] == (1.0 if zero else 0.0)
    assert np.array_equal(on.rgba, img.rgba)  # tolerance 0


def test_table_cells_replace_the_spacing_margin_exactly():
    # Opacity 0 up to 0.05. A cell whose range ends a tenth of a table spacing below the last zero node
    # was kept by the old margin (the range widened by one spacing reaches opacity > 0); the table's
    # own cells flag it empty now, and skipping it stays exact.
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.05, 0.0), (1.0, 0.6)],
                                           range=(0.0, 1.0), unit_distance=4.0)
    wp = _device.warp()
    st, _ = _scene.step_table_params(wp, tf, 0.5, 1e-5, "cpu")
    spacing = 1.0 / st.inv_delta
    zero, _ = empty_flags.table_zero_cells(st)
    last = int(np.argmin(zero))  # the first table cell that is not 0
    below = np.float32(st.lo + last * spacing - 0.1 * spacing)
    assert bool(empty_flags.table_zero_on(st, zero, np.zeros(1), np.array([below]))[0])
    assert not bool(empty_flags.table_zero_on(st, zero, np.zeros(1), np.array([below + spacing]))[0])
    g = np.arange(24)
    field = np.broadcast_to(np.where(g < 12, below, np.float32(0.8)).astype(np.float32)[None, None, :], (24, 24, 24))
    vol = wv.Volume(np.ascontiguousarray(field))
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=15, width=20, height=20)
    on = wv.render(vol, tf, cam, step=0.5)
    off = wv.render(vol, tf, cam, step=0.5, empty_space_skipping=False)
    assert on.info["empty_cell_fraction"] == 9 / 27  # closed form: cell x = 0 (voxels 0 ... 9) of 3 x 3 x 3
    assert np.array_equal(on.rgba, off.rgba)  # tolerance 0
    from warpvol.kernels import constants
    _, old = _scene.macrocell_params(wp, vol, tf, mode=constants.SKIP_EMPTY_FLAGS, size=8, device="cpu", threads=1,
                                     widen=spacing)
    assert old == 0.0  # the old one-spacing margin flagged nothing


@pytest.mark.parametrize("shape, size", [((17, 9, 33), 8), ((16, 24, 8), 3), ((41, 2, 3), 16), ((10, 11, 12), 4)])
def test_numpy_minmax_grid_equals_the_kernel(shape, size):
    wp = _device.warp()
    field = np.random.default_rng(7).standard_normal(shape).astype(np.float32)
    cells = tuple(max(1, -(-(n - 1) // size)) for n in shape)
    grid = wp.empty(cells, dtype=wp.vec2, device="cpu")
    wp.launch(macrocells.minmax_kernel, dim=cells, device="cpu",
              inputs=[wp.array(field, dtype=float, device="cpu"), wp.zeros((1, 1, 1), dtype=float, device="cpu"),
                      0, size, 0, grid])
    _, mm = _scene.minmax_grid(wp, wv.Volume(field), size, "cpu", 3)
    assert np.array_equal(mm, grid.numpy())  # tolerance 0: min and max are exact in any order


@pytest.mark.parametrize("shape, size", [((17, 9, 33), 8), ((16, 24, 8), 3), ((41, 2, 3), 16), ((10, 11, 12), 4)])
def test_one_read_minmax_equals_the_two_reductions(shape, size):
    """Reference: ``block_reduce`` with ``np.minimum`` and with ``np.maximum`` (the earlier path, equal to
    the kernel above); bands of one row, of two and of whole slices, on 1 to 3 threads: exact."""
    field = np.random.default_rng(3).standard_normal(shape).astype(np.float32)
    cells = tuple(max(1, -(-(n - 1) // size)) for n in shape)
    ref = np.stack([cell_grid.block_reduce(field, size, cells, fn, 1) for fn in (np.minimum, np.maximum)], axis=-1)
    row = field.itemsize * (size + 3) * shape[2]  # the bytes of one band row
    for band in (1, 2 * row, 1 << 20):
        for threads in (1, 2, 3):
            mm = cell_grid.block_minmax(field, size, cells, threads, band_bytes=band)
            assert mm.flags.c_contiguous and np.array_equal(mm, ref)  # tolerance 0: min / max are exact


@pytest.mark.parametrize("shape, size", [((19, 10, 27), 8), ((9, 20, 13), 4), ((1, 5, 30), 3)])
def test_minmax_grid_equals_np_min_max_per_cell(shape, size):
    """Reference: ``np.min`` / ``np.max`` over each cell's voxels ``K B - 1 ... (K+1) B + 1`` per axis
    (the kernel's apron), sizes that are no multiple of the cell, NaN voxels (a corner, the last voxel,
    inside) and infinities; bands of one row and of 1 MiB on 1 and 2 threads: exact, NaN in the
    same cells."""
    rng = np.random.default_rng(11)
    field = rng.standard_normal(shape).astype(np.float32)
    field[0, 0, 0] = field[-1, -1, -1] = field[shape[0] // 2, 3, 5] = np.nan
    field[-1, 1, 2], field[0, -1, 1] = np.inf, -np.inf
    cells = tuple(max(1, -(-(n - 1) // size)) for n in shape)
    ref = np.empty(cells + (2,), dtype=np.float32)
    for k in np.ndindex(cells):
        block = field[tuple(slice(max(0, c * size - 1), c * size + size + 2) for c in k)]
        ref[k] = np.min(block), np.max(block)
    assert np.isnan(ref).any() and np.isfinite(ref).any()
    for band in (1, 1 << 20):
        for threads in (1, 2):
            mm = cell_grid.block_minmax(field, size, cells, threads, band_bytes=band)
            assert np.array_equal(mm, ref, equal_nan=True)  # tolerance 0: min / max are exact, NaN propagates


def test_tf_zero_on_and_threaded_flags_equal_the_max_test():
    """Closed forms on a TF that is 0 on [0, 0.31] and [0.6, 0.8]: inside a zero run True, across a
    positive point False; reference ``tf_max_opacity_on(...) <= 0`` (the earlier flag test) on random
    intervals, ends on control points too: equal. ``empty_cells`` on 1 and 2 threads (a 64 x 33^2 grid,
    two runs of layers; with and without the single-value test): the same flags."""
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.3, 0.0), (0.31, 0.0), (0.5, 0.7),
                                                               (0.6, 0.0), (0.8, 0.0), (1.0, 0.6)],
                                           range=(0.0, 1.0), unit_distance=4.0)
    got = empty_flags.tf_zero_on(tf, [0.05, 0.6, 0.29, 0.61, -1.0], [0.31, 0.8, 0.32, 0.81, 0.0])
    assert got.tolist() == [True, True, False, False, True]  # closed form: [0.31, 0.32] and [0.8, 0.81] rise
    rng = np.random.default_rng(2)
    lo = rng.uniform(-0.2, 1.2, 20000)
    lo[::5] = rng.choice(np.asarray(tf.points)[:, 0], lo[::5].size)
    hi = lo + rng.exponential(0.05, lo.size) * rng.integers(0, 2, lo.size)
    assert np.array_equal(empty_flags.tf_zero_on(tf, lo, hi), empty_flags.tf_max_opacity_on(tf, lo, hi) <= 0.0)
    mm = np.sort(rng.uniform(-0.1, 1.1, (64, 33, 33, 2)).astype(np.float32), axis=-1)
    mm[::4, ..., 1] = mm[::4, ..., 0]  # single values
    mm[1, 2, 3] = (1.0, 0.0)  # no material
    mm[5, :, :, :] = 0.3  # single values on a zero control point
    tfp = _scene.tf_params(_device.warp(), tf, "cpu")
    for points in (None, tfp):
        one = empty_flags.empty_cells(mm, tf, skip=True, tfp=points, threads=1)
        two = empty_flags.empty_cells(mm, tf, skip=True, tfp=points, threads=2)
        assert 0.0 < one.mean() < 1.0 and np.array_equal(two, one)  # tolerance 0: elementwise per cell


def one_pass_flags(mm, tf, table=None, tfp=None, widen=0.0):
    """The empty flags as ``empty_cells`` computed them before session 17: every test on the whole grid
    at once (the TF test by ``tf_max_opacity_on <= 0``, the earlier form, above), nothing skipped."""
    lo, hi = mm[..., 0].astype(np.float64), mm[..., 1].astype(np.float64)
    no_material = lo > hi
    safe_lo, safe_hi = np.where(no_material, 0.0, lo), np.where(no_material, 0.0, hi)
    margin = 1.0e-6 * np.maximum(np.abs(safe_lo), np.abs(safe_hi)) + (float(widen) if table is None else 0.0)
    clear = empty_flags.tf_max_opacity_on(tf, safe_lo - margin, safe_hi + margin) <= 0.0
    if table is not None:
        zero = empty_flags.table_zero_cells(table)
        clear &= empty_flags.table_zero_on(table, zero[0], safe_lo - margin, safe_hi + margin)
    if tfp is not None:
        single = ~no_material & (mm[..., 0] == mm[..., 1])
        clear[single] |= empty_flags.tf_zero_at(tfp, table if table is not None else empty_flags.no_table(),
                                                mm[..., 0][single])
    return no_material | clear


@pytest.mark.parametrize("chunk", [1, 700, 10 ** 9])
def test_chunked_flags_equal_the_one_pass_flags(chunk, monkeypatch):
    """``empty_cells`` in chunks of cell layers (``FLAG_CHUNK_CELLS``: one layer, a few, the whole grid),
    each chunk's TF searches only where its table test (or its count of positive points) leaves a cell,
    on 1 to 3 threads: the flags of :func:`one_pass_flags`, tolerance 0 (every test is elementwise).
    A TF with zero runs and a jump, a step table, no-material cells, single values (on a zero
    control point too), with and without a ``widen`` margin."""
    wp = _device.warp()
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.3, 0.0), (0.31, 0.0), (0.5, 0.7),
                                                               (0.6, 0.0), (0.8, 0.0), (0.8, 0.4), (1.0, 0.6)],
                                           range=(0.0, 1.0), unit_distance=4.0)
    rng = np.random.default_rng(11)
    mm = np.sort(rng.uniform(-0.1, 1.1, (13, 17, 19, 2)).astype(np.float32), axis=-1)
    mm[..., 1] = np.minimum(mm[..., 1], mm[..., 0] + rng.exponential(0.03, mm.shape[:3]).astype(np.float32))
    mm[::3, ..., 1] = mm[::3, ..., 0]  # single values
    mm[4, :, :, :] = 0.3  # single values on a zero control point
    mm[7, 2:5, 3] = (1.0, 0.0)  # no material
    mm[9, 1] = (0.8, 0.8)  # single values on the jump
    tfp = _scene.tf_params(wp, tf, "cpu")
    st, _ = _scene.step_table_params(wp, tf, 0.5, 1e-5, "cpu")
    monkeypatch.setattr(empty_flags, "FLAG_CHUNK_CELLS", chunk)
    for table, widen in ((None, 0.0), (None, 0.01), (st, 0.0)):
        zero = empty_flags.table_zero_cells(table) if table is not None else None
        for points in (None, tfp):
            ref = one_pass_flags(mm, tf, table, points, widen)
            assert 0.05 < ref.mean() < 0.95
            for threads in (1, 2, 3):
                got = empty_flags.empty_cells(mm, tf, skip=True, widen=widen, table=table, table_zero=zero,
                                              tfp=points, threads=threads)
                assert np.array_equal(got, ref), (widen, table is None, points is None, threads)  # tolerance 0


def test_tf_zero_on_takes_scalars_and_broadcasts():
    """``tf_zero_on`` of scalar ends is a scalar, of a scalar against an array the broadcast: the values
    of ``tf_max_opacity_on <= 0``."""
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.3, 0.0), (0.5, 0.7), (1.0, 0.0)],
                                           range=(0.0, 1.0))
    assert empty_flags.tf_zero_on(tf, 0.1, 0.2) == True and np.ndim(empty_flags.tf_zero_on(tf, 0.1, 0.2)) == 0  # noqa: E712
    assert empty_flags.tf_zero_on(tf, 0.1, 0.4) == False  # noqa: E712
    hi = np.array([0.2, 0.3, 0.31, 0.9])
    ref = empty_flags.tf_max_opacity_on(tf, np.full(hi.shape, 0.05), hi) <= 0
    assert empty_flags.tf_zero_on(tf, 0.05, hi).tolist() == ref.tolist() == [True, True, False, False]


@pytest.mark.parametrize("where, value", [(None, 0.0), ((0, 0, 0), np.nan), ((16, 8, 32), np.nan),
                                          ((5, 3, 17), np.inf), ((9, 0, 8), -np.inf)])
def test_grid_of_a_new_volume_is_its_invalid_scan(where, value):
    """References: a second, untouched ``Volume`` of the same samples (``has_invalid`` by np.min / np.max,
    ``scalar_range`` over ``np.isfinite``) and ``minmax_kernel`` on the zero-filled field with its mask.
    Building the grid first (what a first ray-cast frame does) records the same ``has_invalid`` and
    range, and the grid is the masked kernel's; invalid voxels at a corner, the last voxel, inside."""
    wp = _device.warp()
    field = np.random.default_rng(5).standard_normal((17, 9, 33)).astype(np.float32)
    if where is not None:
        field[where] = value
    ref = wv.Volume(field)
    vol = wv.Volume(field)
    _, mm = _scene.minmax_grid(wp, vol, 8, "cpu", 2)
    assert vol._derived["has_invalid"] is (where is not None) and ref.has_invalid is (where is not None)
    assert vol.scalar_range == ref.scalar_range  # exact: the same float32 extremes
    cells = mm.shape[:3]
    grid = wp.empty(cells, dtype=wp.vec2, device="cpu")
    wp.launch(macrocells.minmax_kernel, dim=cells, device="cpu",
              inputs=[wp.array(ref.as_float32(), dtype=float, device="cpu"),
                      wp.array(ref.finite_mask.astype(np.float32), dtype=float, device="cpu"), int(ref.has_invalid),
                      8, 0, grid])
    assert np.array_equal(mm, grid.numpy())  # tolerance 0


@pytest.mark.parametrize("invalid", [False, True])
def test_first_frame_scan_keeps_the_image(invalid):
    """Reference: a render of a volume whose ``has_invalid`` was found first (by ``Volume``, as before the
    grid scanned for it), threads=1. A new volume rendered first (its grid is the scan) on 1 and 2
    threads gives the identical image."""
    cam = wv.Camera.orbit(plateau_scene(), azimuth=25, elevation=15, width=20, height=20)
    known = plateau_scene(invalid=invalid)
    assert known.has_invalid is invalid
    ref = wv.render(known, RAMP, cam, step=0.5, threads=1)
    assert ref.alpha.max() > 0.1
    for threads in (1, 2):
        img = wv.render(plateau_scene(invalid=invalid), RAMP, cam, step=0.5, threads=threads)
        assert np.array_equal(img.rgba, ref.rgba)  # tolerance 0


def test_table_zero_cells_kept_per_table():
    # The zero cells are kept per step-table array (a render needs them for its flag cache key);
    # each table's kept answer must be its own: checked against the direct definition
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.3, 0.0), (1.0, 0.6)],
                                           range=(0.0, 1.0), unit_distance=4.0)
    wp = _device.warp()
    for step in (0.5, 0.7):
        st, _ = _scene.step_table_params(wp, tf, step, 1e-5, "cpu")
        first = empty_flags.table_zero_cells(st)
        again = empty_flags.table_zero_cells(st)
        assert again[0] is first[0] and not first[0].flags.writeable  # kept, read-only
        cells = st.cells.numpy().reshape(-1, 2, 4)
        direct = np.all(cells == 0.0, axis=(1, 2)) | (cells[:, 0, 3] < 0.0)  # node and slope 0, or exact
        assert np.array_equal(first[0], direct), step
        assert 0 < first[0].sum() < len(direct), step  # the zero run below 0.3 and the rest
