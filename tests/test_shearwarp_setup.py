"""Shear-warp's per-(volume, TF, axis) set-up in Warp kernels against the numpy path it replaced.

References: the numpy float32 / float64 computations the kernels replace (exact: the stacks and runs
are copies, minima, maxima and comparisons, so equality is required), and fresh renders. Volumes
<= 14^3, images <= 20^2.
"""

import weakref

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.analysis import scenes
from warpvol.kernels import classification
from warpvol.renderers import scene_params
from warpvol.renderers import extinction_table
from warpvol.renderers import shearwarp as sw
from warpvol.renderers import shearwarp_stack
from warpvol.renderers import spare_buffer
from warpvol.renderers.empty_flags import tf_max_opacity_on

TF_STEP = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.4), (1.0, 1, 0, 0, 0.8)])


def nan_blob(shape=(14, 12, 10)):
    """A blob with a block of NaN voxels and anisotropic spacing."""
    vol = scenes.gaussian_blob(shape=shape, tf_points=257).volume
    data = vol.data.copy()
    data[3:5, 2:6, 1:4] = np.nan
    return wv.Volume(data, spacing=(0.7, 1.0, 1.3))


def numpy_runs(vol, tf, c, use_tf):
    """The numpy runs shear-warp used before the kernels (per cell row: first / last visible cell)."""
    _, _, order = sw._permutation(c)
    field = vol.as_float32().transpose(order)
    valid = vol.finite_mask.transpose(order)
    ni = field.shape[2]
    lo_v, hi_v = np.where(valid, field, np.inf), np.where(valid, field, -np.inf)
    lo = np.minimum(np.minimum(lo_v[:, :-1, :-1], lo_v[:, 1:, :-1]), np.minimum(lo_v[:, :-1, 1:], lo_v[:, 1:, 1:]))
    hi = np.maximum(np.maximum(hi_v[:, :-1, :-1], hi_v[:, 1:, :-1]), np.maximum(hi_v[:, :-1, 1:], hi_v[:, 1:, 1:]))
    has = lo <= hi
    visible = has & (tf_max_opacity_on(tf, np.where(has, lo, 0.0), np.where(has, hi, 0.0)) > 0) if use_tf else has
    any_ = visible.any(axis=2)
    first = np.where(any_, np.argmax(visible, axis=2), ni)
    last = np.where(any_, ni - 2 - np.argmax(visible[:, :, ::-1], axis=2), -1)
    return np.stack([first, last], axis=-1)


@pytest.mark.parametrize("points", [
    [(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.4), (1.0, 1, 0, 0, 0.8)],  # zero below 0.3
    [(0.0, 1, 1, 1, 0.2), (0.25, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.5), (0.75, 1, 1, 1, 0.0)],
    [(0.2, 1, 1, 1, 0.0), (0.4, 1, 1, 1, 0.3), (0.4, 1, 1, 1, 0.0), (0.6, 1, 1, 1, 0.0), (0.8, 1, 1, 1, 0.0)],
    [(0.5, 1, 1, 1, 0.3)],  # one point: opacity 0.3 everywhere
])
def test_positive_intervals_match_the_max_opacity_on_intervals(points):
    """Reference: ``tf_max_opacity_on > 0`` (np.interp plus the control points inside); exact equality on
    random intervals, degenerate ones and intervals ending on the control points (jumps included)."""
    tf = wv.TransferFunction(points)
    ends, closed = sw.tf_positive_intervals(tf)
    assert np.all(ends[:, 0] <= ends[:, 1]) and np.all(ends[1:, 0] >= ends[:-1, 1])
    rng = np.random.default_rng(3)
    xs = np.asarray(tf.points)[:, 0]
    cand = np.concatenate([xs, rng.uniform(-0.2, 1.2, 60)])
    lo = np.concatenate([rng.choice(cand, 400), cand])
    hi = np.concatenate([np.maximum(lo[:400], rng.choice(cand, 400)), cand])
    hi = np.maximum(lo, hi)

    def meets(a, b):
        left = (b > ends[:, 0]) | ((b == ends[:, 0]) & (closed & 1 != 0))
        right = (a < ends[:, 1]) | ((a == ends[:, 1]) & (closed & 2 != 0))
        return bool(np.any(left & right))

    got = np.array([meets(a, b) for a, b in zip(lo, hi)])
    np.testing.assert_array_equal(got, tf_max_opacity_on(tf, lo, hi) > 0)


@pytest.mark.parametrize("c", [0, 1, 2])
def test_kernel_stacks_equal_the_numpy_ones(c):
    """References, all exact: the permuted field and validity (numpy transpose); the scalar runs
    (the numpy cell ranges and ``tf_max_opacity_on``) with and without the TF; the pre-classified stack
    (``classify_extinction_kernel`` on the unpermuted volume, transposed), also for a TF with
    gradient terms; its runs cover every cell with a voxel of ``kappa > 0`` and no cell without."""
    wp = _device.warp()
    vol = nan_blob()
    _, _, order = sw._permutation(c)
    field, valid = sw._permuted_arrays(wp, vol, c, "cpu", 2)
    np.testing.assert_array_equal(field.numpy(), vol.as_float32().transpose(order))
    np.testing.assert_array_equal(valid.numpy(), vol.finite_mask.transpose(order).astype(np.float32))
    for use_tf in (True, False):
        np.testing.assert_array_equal(sw.transparent_runs(wp, vol, TF_STEP, c, use_tf, "cpu", 2),
                                      numpy_runs(vol, TF_STEP, c, use_tf))
    graded = wv.TransferFunction([tuple(p) for p in TF_STEP.points], gradient_opacity=[(0.0, 0.0), (0.1, 1.0)])
    for tf in (TF_STEP, graded):
        stack, runs = sw._permuted_classified(wp, vol, tf, c, "cpu", 2)
        old = scene_params.classified_volume(wp, vol, tf, "cpu", 1, kernel=classification.classify_extinction_kernel,
                                             name="extinction_test")
        np.testing.assert_array_equal(stack.numpy(), old.numpy().transpose(order + (3,)))
        kappa = stack.numpy()[..., 3] > 0
        cell = kappa[:, :-1, :-1] | kappa[:, 1:, :-1] | kappa[:, :-1, 1:] | kappa[:, 1:, 1:]
        p = np.arange(cell.shape[2])
        inside = (p >= runs[..., :1]) & (p <= runs[..., 1:])
        assert not np.any(cell & ~inside)  # every visible cell is in its row's run
        has = cell.any(axis=2)
        rows = np.nonzero(has)
        assert np.all(cell[rows + (runs[has][:, 0],)]) and np.all(cell[rows + (runs[has][:, 1],)])
        assert np.all(runs[~has] == (cell.shape[2] + 1, -1))


@pytest.mark.parametrize("parallel", [True, False])
def test_setup_threads_and_tf_change_bit_identical(parallel):
    """Reference: a render on a fresh volume with threads=1. Fresh volumes on 2 and 3 threads (the
    set-up kernels run in 8 and 12 tiles) and a volume whose cached stacks were built for another
    TF and another principal axis give the identical image, pre- and post-classified and MIP."""
    cams = [wv.Camera.orbit(nan_blob(), azimuth=az, elevation=18.0, width=20, height=18,
                            parallel_projection=parallel) for az in (28.0, 115.0)]
    other = scenes.gaussian_blob(shape=(14, 12, 10), tf_points=257).tf
    reused = nan_blob()
    for opts in ({}, {"classification": "post"}, {"model": "mip"}):
        for cam in cams:
            ref = wv.render(nan_blob(), TF_STEP, cam, method="shearwarp", threads=1, **opts)
            assert ref.alpha.max() > 0.2
            for t in (2, 3):
                img = wv.render(nan_blob(), TF_STEP, cam, method="shearwarp", threads=t, **opts)
                assert np.array_equal(img.rgba, ref.rgba)
            wv.render(reused, other, cams[1] if cam is cams[0] else cams[0], method="shearwarp", **opts)
            wv.render(reused, other, cam, method="shearwarp", **opts)
            again = wv.render(reused, TF_STEP, cam, method="shearwarp", **opts)
            assert np.array_equal(again.rgba, ref.rgba)


def test_only_the_principal_axis_stack_is_kept():
    """Reference: the view's principal axis. A pre-classified render builds its permuted classified
    stack only (no unpermuted classified volume, no permuted scalar copy); a TF change rebuilds it
    in its buffer (the new spans fit it), unless something still holds it (then it is left as it was)."""
    vol = nan_blob()
    cam = wv.Camera.orbit(vol, azimuth=10.0, elevation=5.0, width=16, height=16, parallel_projection=True)
    img = wv.render(vol, TF_STEP, cam, method="shearwarp")
    c = img.info["principal_axis"]
    stacks = [k for k in vol._derived if isinstance(k, tuple) and k[0].startswith(("shearwarp_", "extinction"))]
    assert sorted(stacks) == [("shearwarp_classified", c, "cpu"), ("shearwarp_source", "cpu")]
    order = sw._permutation(c)[2]
    assert vol._derived[("shearwarp_classified", c, "cpu")][1].shape == tuple(vol.shape[a] for a in order)
    key = ("shearwarp_classified", c, "cpu")
    held = vol._derived[key][1]
    before = held.numpy().copy()
    wv.render(vol, scenes.gaussian_blob(shape=(4, 4, 4)).tf, cam, method="shearwarp")
    assert vol._derived[key][1] is not held and np.array_equal(held.numpy(), before)  # held: not overwritten
    assert vol._derived[key][1].values.shape[0] >= held.total  # the new spans fit the buffer
    unheld = weakref.ref(vol._derived[key][1].values)
    del held
    wv.render(vol, TF_STEP, cam, method="shearwarp")
    assert vol._derived[key][1].values is unheld()  # no one holds it: rebuilt in place
    assert [k for k in vol._derived if isinstance(k, tuple) and k[0] == "shearwarp_classified"] == [
        ("shearwarp_classified", c, "cpu")]


#: Opacity 0 at and above 0.6 (and at 0): the zero shortcut's upper bound
TF_HILL = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 0.5, 0, 0.5), (0.6, 1, 0, 0, 0.0), (1.0, 1, 0, 0, 0.0)])


@pytest.mark.parametrize("points", [
    [(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.4), (1.0, 1, 0, 0, 0.8)],
    [(0.0, 1, 1, 1, 0.2), (0.25, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.0), (0.5, 1, 1, 1, 0.5), (0.75, 1, 1, 1, 0.0)],
    [(0.2, 1, 1, 1, 0.0), (0.4, 1, 1, 1, 0.3), (0.4, 1, 1, 1, 0.0), (0.6, 1, 1, 1, 0.0), (0.8, 1, 1, 1, 0.0)],
    [(0.1, 1, 1, 1, 0.0), (0.1, 1, 1, 1, 0.5), (0.7, 1, 1, 1, 0.5), (0.7, 1, 1, 1, 0.0)],  # closed ends
    [(0.5, 1, 1, 1, 0.3)], [(0.0, 1, 1, 1, 0.0), (1.0, 1, 1, 1, 0.0)],
])
def test_zero_bounds_lie_outside_the_positive_set(points):
    """Reference: the positive-opacity intervals (exact, float64). Every float32 ``x <= zero_lo`` or
    ``>= zero_hi`` among the control points, their float32 neighbours and random scalars lies in no
    interval, and one float32 step inward from each bound is not below / above the set's ends."""
    tf = wv.TransferFunction(points)
    ends, closed = sw.tf_positive_intervals(tf)
    lo, hi = extinction_table.zero_bounds(ends, closed)
    xs = np.asarray(tf.points)[:, 0].astype(np.float32)
    rng = np.random.default_rng(5)
    cand = np.concatenate([xs, np.nextafter(xs, np.float32(-9)), np.nextafter(xs, np.float32(9)),
                           rng.uniform(-0.5, 1.5, 200).astype(np.float32), np.float32([lo, hi])])
    cand = cand[np.isfinite(cand)].astype(np.float64)
    inside = ((cand[:, None] > ends[:, 0]) | ((cand[:, None] == ends[:, 0]) & (closed & 1 != 0))) & (
        (cand[:, None] < ends[:, 1]) | ((cand[:, None] == ends[:, 1]) & (closed & 2 != 0)))
    assert not np.any(inside.any(axis=1) & ((cand <= lo) | (cand >= hi)))
    if len(closed) == 0:
        assert lo == hi == np.inf  # every voxel 0
        return
    step_in = float(np.nextafter(np.float32(lo), np.float32(np.inf)))
    assert lo == -np.inf or step_in > ends[0, 0] or (step_in == ends[0, 0] and closed[0] & 1)
    step_in = float(np.nextafter(np.float32(hi), np.float32(-np.inf)))
    assert hi == np.inf or step_in < ends[-1, 1] or (step_in == ends[-1, 1] and closed[-1] & 2)


@pytest.mark.parametrize("tolerance", [None, 1e-5])
@pytest.mark.parametrize("tf", [TF_STEP, TF_HILL])
def test_classify_blocks_equal_rows(tolerance, tf):
    """Reference: ``classify_rows_kernel`` (one thread per row) with the zero shortcut off (``zero_lo =
    -inf``, ``zero_hi = inf``: every voxel through ``classify_scalar_voxel``). For principal axis y the
    stack is built by ``classify_blocks_kernel`` (blocks of 64 rows neighbouring in x, chunks of 16
    voxels along z); x = 133 gives two full blocks and a partial one, z = 37 two full chunks and a
    partial one. Stack, first and last columns are identical (tolerance 0: the same per-voxel
    classification, exact or from the classification table, and the shortcut's 0 below / above the
    positive set is the one it replaces), with NaN voxels, for 1 and 3 threads, into the dense layout
    (every row over all its columns) and into the compact stack's spans (``shearwarp_stack``)."""
    from warpvol.renderers import shearwarp_setup_kernel as setup

    wp = _device.warp()
    vol = nan_blob((37, 11, 133))
    field, mask, vshape = sw._source_arrays(wp, vol, "cpu")
    _, _, order = sw._permutation(1)
    nk, nj, ni = (vol.shape[a] for a in order)
    tfp = scene_params.tf_params(wp, tf, "cpu")
    ends, closed, count = sw._positive_set(wp, tf, "cpu")
    gm = wp.zeros((1, 1, 1), dtype=float)
    tab = extinction_table.params(wp, tf, tolerance, "cpu")[0]  # None: every voxel exactly
    dims = wp.vec3i(nk, nj, ni)
    dense = [wp.array(a.ravel(), dtype=int) for a in shearwarp_stack.row_spans(
        np.zeros((nk, nj), np.int32), np.zeros((nk, nj), np.int32), ni, compact=False)[:3]]
    ref = [wp.empty(nk * nj * ni, dtype=wp.vec4), wp.empty((nk, nj), dtype=int), wp.empty((nk, nj), dtype=int)]
    no_skip = [-np.inf, np.inf, -np.inf, np.inf, 0]  # zero shortcut off, every voxel stored
    inputs = [field, mask, vshape, 1, gm, tfp, tab, ends, closed, count, *no_skip, 1, 0, dims, *dense]
    wp.launch(setup.classify_rows_kernel, dim=nk * nj, inputs=inputs, outputs=ref, device="cpu")
    zero = extinction_table.zero_bounds(*sw.tf_positive_intervals(tf))
    assert np.isfinite(zero).any()  # the shortcut applies
    f, l_ = ref[1].numpy(), ref[2].numpy()
    assert (f > 0).any() and (l_ < ni - 1).any() and (l_ < 0).any()  # rows with transparent ends, empty rows
    blocks = -(-nj // setup.CLASSIFY_BLOCK) * nk
    stack, _ = sw._permuted_classified(wp, vol, tf, 1, "cpu", 3, tolerance)
    np.testing.assert_array_equal(stack.numpy(), ref[0].numpy().reshape(nk, nj, ni, 4))
    compact = [wp.array(a.ravel(), dtype=int) for a in (stack.lo, stack.hi)] + [stack.base]
    assert stack.total < 0.9 * nk * nj * ni  # the spans leave columns out
    for layout, size in ((dense, nk * nj * ni), (compact, stack.total)):
        for tile in (blocks, 2):
            got = [wp.zeros(size, dtype=wp.vec4), wp.empty(nk * nj, dtype=int), wp.empty(nk * nj, dtype=int)]
            for off in range(0, blocks, tile):
                wp.launch(setup.classify_blocks_kernel, dim=min(tile, blocks - off),
                          inputs=[field, mask, vshape, 1, gm, tfp, tab, ends, closed, count, *zero, -np.inf, np.inf,
                                  0, 1, off, dims, *layout], outputs=got, device="cpu")
            for a, b in zip(got[1:], ref[1:]):
                np.testing.assert_array_equal(a.numpy().reshape(nk, nj), b.numpy())
            values = got[0] if layout is dense else shearwarp_stack.ClassifiedStack(got[0], stack.layout, (nk, nj, ni))
            np.testing.assert_array_equal(values.numpy().reshape(nk, nj, ni, 4),
                                          ref[0].numpy().reshape(nk, nj, ni, 4))


@pytest.mark.parametrize("c", [0, 1, 2])
@pytest.mark.parametrize("tolerance", [None, 1e-5])
def test_tf_change_in_place_equals_a_fresh_stack(c, tolerance, monkeypatch):
    """Reference: the stack and runs built into a fresh uninitialised buffer (``HUGE_PAGES = False``:
    Warp's allocator, every voxel stored). A TF change
    rebuilds the stack in place and leaves voxels that are 0 under both TFs (invalid ones, scalars
    outside both TFs' zero bounds) unstored: TF_STEP (0 below 0.3), the same with 0.9 times its
    opacity, TF_HILL (0 at 0 and from 0.6), its 0.9 variant, a graded TF (every voxel classified),
    TF_STEP give, at every step, the fresh stack bit for bit (tolerance 0), in the same buffer
    whenever the new spans fit it (the compact stack, ``shearwarp_stack``: TFs of other zero bounds
    store other spans); with NaN voxels, on 2 threads. Some steps leave over 10 % of the voxels unstored.
    No spare buffer (``spare_buffer.KEEP_SPARE = False``): the zeroed stack is a fresh one
    (``tests/test_spare_buffer.py`` covers stacks in the spare)."""
    wp = _device.warp()
    monkeypatch.setattr(spare_buffer, "KEEP_SPARE", False)
    spare_buffer.release()

    def scaled(tf):
        return wv.TransferFunction([tuple(p[:4]) + (0.9 * p[4],) for p in tf.points])

    graded = wv.TransferFunction([tuple(p) for p in TF_HILL.points], gradient_opacity=[(0.0, 0.0), (0.1, 1.0)])
    vol = nan_blob((19, 17, 21))
    buffer, capacity, prev, both, in_place = None, 0, None, 0.0, 0
    for tf in (TF_STEP, scaled(TF_STEP), TF_HILL, scaled(TF_HILL), graded, TF_STEP):
        stack, runs = sw._permuted_classified(wp, vol, tf, c, "cpu", 2, tolerance)
        if buffer is not None and stack.total <= capacity:
            assert stack.ptr == buffer  # rebuilt in place
            in_place += 1
        buffer, capacity = stack.ptr, stack.values.shape[0]
        got = stack.numpy().copy()
        del stack
        monkeypatch.setattr(sw, "HUGE_PAGES", False)
        fresh, fresh_runs = sw._permuted_classified(wp, nan_blob((19, 17, 21)), tf, c, "cpu", 2, tolerance)
        monkeypatch.setattr(sw, "HUGE_PAGES", True)  # the zeroed numpy stack, zero voxels unstored
        np.testing.assert_array_equal(got, fresh.numpy())
        zeroed = sw._permuted_classified(wp, nan_blob((19, 17, 21)), tf, c, "cpu", 2, tolerance)[0]
        np.testing.assert_array_equal(zeroed.numpy(), fresh.numpy())
        np.testing.assert_array_equal(runs, fresh_runs)
        if prev is not None:
            both = max(both, float(((got[..., 3] == 0) & (prev[..., 3] == 0)).mean()))
        prev = got
    assert both > 0.1 and in_place >= 3


TF_ENDS = wv.TransferFunction([(0.0, 1, 1, 1, 0.2), (0.4, 1, 0.5, 0, 0.0), (0.7, 1, 0, 0, 0.0), (1.0, 0, 0, 1, 0.6)])


@pytest.mark.parametrize("c", [0, 1, 2])
def test_raw_float32_source_equals_the_masked_field(c, monkeypatch):
    """Reference: the stack and runs classified from the zeroed float32 copy and its validity mask
    (``RAW_SOURCE = False``). Classifying the stored float32 voxels as they are (NaN, +inf and -inf
    included, no mask) gives them bit for bit (tolerance 0), fresh and after a TF change in place, for
    TFs whose zero bounds are finite and infinite (``TF_ENDS``: positive opacity at both ends), with
    the table and exactly; a pre-classified render takes that path without the min/max scan
    (``has_invalid`` not computed) and gives the same image on 1 and 2 threads."""
    wp = _device.warp()

    def volume():
        vol = nan_blob((13, 11, 15))
        data = vol.data.astype(np.float32)  # the blob is float64
        data[7, 3:6, 2:9] = np.inf
        data[1:3, 8, 4:12] = -np.inf
        return wv.Volume(data, spacing=vol.spacing)

    for tolerance in (None, 1e-5):
        raw, masked = volume(), volume()
        for tf in (TF_STEP, TF_ENDS, TF_HILL):
            monkeypatch.setattr(sw, "RAW_SOURCE", True)
            got, got_runs = sw._permuted_classified(wp, raw, tf, c, "cpu", 2, tolerance)
            assert "has_invalid" not in raw._derived
            monkeypatch.setattr(sw, "RAW_SOURCE", False)
            ref, ref_runs = sw._permuted_classified(wp, masked, tf, c, "cpu", 2, tolerance)
            assert masked.has_invalid
            np.testing.assert_array_equal(got.numpy().view(np.uint32), ref.numpy().view(np.uint32))
            np.testing.assert_array_equal(got_runs, ref_runs)
            del got, ref
    monkeypatch.setattr(sw, "RAW_SOURCE", True)
    cam = wv.Camera.orbit(volume(), azimuth=(75.0, 30.0, 20.0)[c], elevation=(10.0, 10.0, 75.0)[c], width=24, height=22)
    one, fresh = wv.render(volume(), TF_ENDS, cam, method="shearwarp", threads=1), volume()
    two = wv.render(fresh, TF_ENDS, cam, method="shearwarp", threads=2)
    assert two.info["principal_axis"] == c and "has_invalid" not in fresh._derived
    assert one.alpha.max() > 0.2 and np.array_equal(one.rgba, two.rgba)
    monkeypatch.setattr(sw, "RAW_SOURCE", False)
    np.testing.assert_array_equal(wv.render(volume(), TF_ENDS, cam, method="shearwarp", threads=2).rgba, two.rgba)


def _adversarial_voxels(rng, tab_info, tab, zero, size):
    """Scalars that probe every branch of the classification: NaN, +-inf, the zero bounds and the
    table's ends and their float32 neighbours, every table node (cell edges: the index's rounding),
    nodes of exact cells, and uniform values over and beyond the TF's range."""
    f32 = np.float32
    edges = [f32(z) for z in zero if np.isfinite(z)] + [f32(tab.lo), f32(tab.hi)]
    near = [np.nextafter(e, d) for e in edges for d in (f32(-np.inf), f32(np.inf))]
    nodes = (f32(tab.lo) + np.arange(tab.last + 2, dtype=np.float64) / float(tab.inv_h)).astype(np.float32)
    cells = tab.cells.numpy()[0::2][: tab.last + 1]  # without the guard cells
    exact_nodes = nodes[:-1][cells[:, 3] < 0]
    assert tab_info["exact_cells"] > 0 and len(exact_nodes) > 0  # the lanes hand voxels back
    pool = np.concatenate([f32([np.nan, np.inf, -np.inf, 0.0, -0.0]), edges, near, nodes,
                           exact_nodes + f32(0.25) / f32(tab.inv_h)]).astype(np.float32)
    values = rng.uniform(-0.3, 1.3, size).astype(np.float32)
    pick = rng.random(size) < 0.5
    values[pick] = rng.choice(pool, int(pick.sum()))
    return values


@pytest.mark.parametrize("tf", [TF_STEP, TF_HILL, TF_ENDS])
def test_extinction_table_cells_hold_the_guard_cells(tf):
    """``extinction_table.params``' cells (what ``classify_four`` reads): per cell ``i <= last`` the
    node ``v_i`` and the float32 ``v_{i+1} - v_i`` of ``build``'s table (0 for an exact cell, whose
    difference no kernel reads), then the three guard cells ``(ends[0], 0)``, ``(ends[1], 0)`` and
    ``(0, 0)``: every value bit for bit (tolerance 0)."""
    wp = _device.warp()
    tab = extinction_table.params(wp, tf, 1e-5, "cpu")[0]
    table = extinction_table.build(tf, 1e-5)[0]
    pairs = table["cells"].reshape(-1, 2, 4)
    diff = pairs[:, 1] - pairs[:, 0]
    exact = pairs[:, 0, 3] < 0
    diff[exact] = 0.0
    want = np.concatenate([np.stack([pairs[:, 0], diff], axis=1),
                           [[table["ends"][0], np.zeros(4)], [table["ends"][1], np.zeros(4)], np.zeros((2, 4))]])
    got = tab.cells.numpy().reshape(-1, 2, 4)
    assert got.shape[0] == tab.last + 4 and exact.any()
    np.testing.assert_array_equal(got.view(np.uint32), want.astype(np.float32).view(np.uint32))


def _lanes_case(wp, rng, tf, shape, stack_dims):
    """The lanes tests' inputs: the TF's table and zero bounds, ``_adversarial_voxels`` of the volume
    ``shape``, the kernels' TF and positive-set arguments, random spans over the stack ``(nk', nj',
    ni')`` (the first 5 rows whole, some empty), a sentinel stack and a random validity mask (drawn
    from ``rng`` in that order)."""
    nk, nj, ni = stack_dims
    tab, tab_info = extinction_table.params(wp, tf, 1e-5, "cpu")
    zero = [float(z) for z in extinction_table.zero_bounds(*sw.tf_positive_intervals(tf))]
    data = _adversarial_voxels(rng, tab_info, tab, zero, int(np.prod(shape)))
    ends, closed, count = sw._positive_set(wp, tf, "cpu")
    lo = rng.integers(0, ni, nk * nj)
    hi = np.minimum(lo + rng.integers(-3, ni, nk * nj), ni - 1)  # lo > hi: an empty span
    lo[:5], hi[:5] = 0, ni - 1
    spans = [wp.array(lo.astype(np.int32), dtype=int), wp.array(hi.astype(np.int32), dtype=int),
             wp.array((np.arange(nk * nj) * ni).astype(np.int32), dtype=int)]
    sentinel = np.full((nk * nj * ni, 4), 7.0, np.float32)
    valid_mask = (rng.random(data.size) < 0.8).astype(np.uint8)
    return (tab, zero, data, wp.array(data, dtype=float), wp.vec3i(*shape), scene_params.tf_params(wp, tf, "cpu"),
            ends, closed, count, wp.zeros((1, 1, 1), dtype=float), wp.vec3i(nk, nj, ni), spans, sentinel, valid_mask)


@pytest.mark.parametrize("tf", [TF_STEP, TF_HILL, TF_ENDS])  # TF_ENDS: both end values (guard cells) reached
def test_classify_four_lanes_equal_the_scalar_rows(tf):
    """``classify_four`` (four rows of ``classify_blocks_kernel`` per SIMD step, from the table)
    against ``classify_rows_kernel``'s scalar loop (one thread per row, ``classify_source_voxel``)
    on 40 x 3 x 70 random voxels (principal axis y: 17 groups of four rows and 2 rows left over)
    drawn half from NaN, +-inf, +-0, the zero bounds, the table's ends, their float32 neighbours,
    every table node and points of exact cells: the stack (every ``vec4`` bit for bit, the unstored
    entries left as the sentinel), first and last columns equal (tolerance 0), with the raw NaN /
    inf scalars read (``has_invalid = 0``) and with a random validity mask, for ``reuse`` 0 and 1
    (the skip bounds), random spans (some empty), and 1 block per launch vs all blocks; ``TF_ENDS``
    reaches both end values inside the zero bounds (the lanes' guard cells)."""
    from warpvol.renderers import shearwarp_setup_kernel as setup

    wp = _device.warp()
    rng = np.random.default_rng(16)
    shape = (40, 3, 70)  # (nz, ny, nx); c = 1: k' = y, j' = x, i' = z
    nk, nj, ni = shape[1], shape[2], shape[0]
    tab, zero, data, field, vshape, tfp, ends, closed, count, gm, dims, spans, sentinel, valid_mask = _lanes_case(
        wp, rng, tf, shape, (nk, nj, ni))
    assert tab.use == 1
    inside = (data > np.float32(zero[0])) & (data < np.float32(zero[1]))
    if tf is TF_ENDS:  # the lanes' guard cells: both end values inside the zero bounds
        assert (inside & (data <= np.float32(tab.lo))).sum() > 10 and (inside & (data >= np.float32(tab.hi))).sum() > 10
    blocks = -(-nj // setup.CLASSIFY_BLOCK) * nk
    lanes_used = 0
    for has_invalid, mask in ((0, np.ones(1, np.uint8)), (1, valid_mask)):
        mask_wp = wp.array(mask, dtype=wp.uint8)
        for skip in ([-np.inf, np.inf, 0], [zero[0] - 0.1, zero[1] + 0.1 if np.isfinite(zero[1]) else np.inf, 1]):
            common = [field, mask_wp, vshape, has_invalid, gm, tfp, tab, ends, closed, count, *zero, *skip, 1]
            ref = [wp.array(sentinel, dtype=wp.vec4), wp.empty((nk, nj), dtype=int), wp.empty((nk, nj), dtype=int)]
            wp.launch(setup.classify_rows_kernel, dim=nk * nj, inputs=common + [0, dims, *spans], outputs=ref,
                      device="cpu")
            for tile in (blocks, 1):
                got = [wp.array(sentinel, dtype=wp.vec4), wp.empty(nk * nj, dtype=int), wp.empty(nk * nj, dtype=int)]
                for off in range(0, blocks, tile):
                    wp.launch(setup.classify_blocks_kernel, dim=min(tile, blocks - off),
                              inputs=common + [off, dims, *spans], outputs=got, device="cpu")
                np.testing.assert_array_equal(got[0].numpy().view(np.uint32), ref[0].numpy().view(np.uint32))
                np.testing.assert_array_equal(got[1].numpy().reshape(nk, nj), ref[1].numpy())
                np.testing.assert_array_equal(got[2].numpy().reshape(nk, nj), ref[2].numpy())
            values = ref[0].numpy()
            lanes_used += int((values[:, 3] > 0).sum())
            assert (values == 7.0).all(axis=1).any()  # some entries left unstored (outside the spans)
            if skip[2] == 0:
                assert ((values == 0.0).all(axis=1)).any()  # stored zeros
    assert lanes_used > 1000


@pytest.mark.parametrize("c", [0, 2])
@pytest.mark.parametrize("tf", [TF_STEP, TF_HILL, TF_ENDS])
def test_classify_runs_lanes_equal_the_scalar_rows(tf, c):
    """``classify_runs_kernel`` (the table path of principal axes x and z: four neighbouring columns
    of a row per SIMD step, ``classify_run``) against ``classify_rows_kernel``'s scalar loop on 37 x 6
    x 41 voxels drawn as for ``test_classify_four_lanes_equal_the_scalar_rows`` (NaN, +-inf, +-0, the
    zero bounds, the table's ends and nodes, exact cells): the stack (every ``vec4`` bit for bit, the
    unstored entries left as the sentinel), first and last columns equal (tolerance 0), with and
    without a validity mask, ``reuse`` 0 and 1, random spans (some empty, chunk tails of 1-3 columns),
    one row per launch vs all, and the same stack on one and two threads through ``launch_tiles``."""
    from warpvol import _parallel
    from warpvol.renderers import shearwarp_setup_kernel as setup
    from warpvol.renderers.shearwarp_geometry import _permutation

    wp = _device.warp()
    rng = np.random.default_rng(17 + c)
    shape = (37, 6, 41)  # (nz, ny, nx)
    nk, nj, ni = (shape[a] for a in _permutation(c)[2])  # the stack's (k', j', i')
    tab, zero, data, field, vshape, tfp, ends, closed, count, gm, dims, spans, sentinel, valid_mask = _lanes_case(
        wp, rng, tf, shape, (nk, nj, ni))
    rows = nk * nj
    seen = 0
    for has_invalid, mask in ((0, np.ones(1, np.uint8)), (1, valid_mask)):
        mask_wp = wp.array(mask, dtype=wp.uint8)
        for skip in ([-np.inf, np.inf, 0], [zero[0] - 0.1, zero[1] + 0.1 if np.isfinite(zero[1]) else np.inf, 1]):
            common = [field, mask_wp, vshape, has_invalid, gm, tfp, tab, ends, closed, count, *zero, *skip, c]

            def fresh():
                return [wp.array(sentinel, dtype=wp.vec4), wp.empty((nk, nj), dtype=int), wp.empty((nk, nj), dtype=int)]

            ref = fresh()
            wp.launch(setup.classify_rows_kernel, dim=rows, inputs=common + [0, dims, *spans], outputs=ref,
                      device="cpu")
            runs = []
            for tile in (rows, 1):
                got = fresh()
                for off in range(0, rows, tile):
                    wp.launch(setup.classify_runs_kernel, dim=min(tile, rows - off),
                              inputs=common + [off, dims, *spans], outputs=got, device="cpu")
                runs.append(got)
            got = fresh()
            _parallel.launch_tiles(wp, setup.classify_runs_kernel, rows,
                                   lambda off: common + [off, dims, *spans] + got, device="cpu", threads=2, tile=7)
            runs.append(got)
            for got in runs:
                np.testing.assert_array_equal(got[0].numpy().view(np.uint32), ref[0].numpy().view(np.uint32))
                np.testing.assert_array_equal(got[1].numpy(), ref[1].numpy())
                np.testing.assert_array_equal(got[2].numpy(), ref[2].numpy())
            values = ref[0].numpy()
            seen += int((values[:, 3] > 0).sum())
            assert (values == 7.0).all(axis=1).any()  # some entries left unstored (outside the spans)
    assert seen > 1000
