"""The macro-cell min / max grid in one streaming read (``cell_grid.block_minmax_streamed``, the
Warp kernel ``cell_grid_kernel.block_minmax_kernel``) against numpy's ``cell_grid.block_minmax``.

Tolerance 0 everywhere, as bit patterns (``uint32``), so signed zeros count: random volumes, shapes
that are no multiple of the cell and 1-voxel-thick z and y axes, cell sizes 2 to 16, threads 1 to
3; volumes of ``-0.0`` and ``+0.0`` (the tie rule, numpy's here: the second operand; where a numpy
build picks the other zero, those are compared by value, ``_same``); NaN and ±Inf
planted on the cell borders (NaN in the same cells, every other bit equal, so the first frame's
scan for invalid voxels finds the same). For ``nx = 1`` (sent to numpy, ``cell_grid.streamed``)
the values equal numpy's up to the sign of a zero. Through ``scene_params.minmax_grid`` a new
volume gets the same grid, ``has_invalid`` and ``scalar_range`` as numpy's path, and
``raycast_route.kernel_modules`` lists the kernel's module exactly when a render loads it.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import cell_grid, cell_grid_kernel, raycast_route, scene_params as _scene


def _cells(shape, size):
    return tuple(max(1, -(-(n - 1) // size)) for n in shape)


def _bits(mm):
    """The grid's bit patterns, every NaN as one pattern (its payload is not part of the result)."""
    return np.where(np.isnan(mm), np.float32(np.nan), mm).view(np.uint32)


def _numpy_ties_take_second():
    """Whether this numpy's ``np.minimum`` / ``np.maximum`` return the second operand on a tie of
    signed zeros (the rule the kernel keeps), for vector bodies and scalar tails alike. Other builds
    (another SIMD path) may pick the other zero; the grid's consumers compare values, so there the
    signed-zero volumes are compared by value."""
    for n in (1, 7, 8, 16, 67):
        neg, pos = np.full(n, -0.0, np.float32), np.full(n, 0.0, np.float32)
        for fn in (np.minimum, np.maximum):
            if np.signbit(fn(neg, pos)).any() or not np.signbit(fn(pos, neg)).all():
                return False
    return True


def _same(mm, ref):
    """Tolerance 0: the same bit patterns (NaN payloads aside) where numpy keeps the kernel's tie rule,
    else the same values and NaN cells (``-0.0 == +0.0``)."""
    if _numpy_ties_take_second():
        return np.array_equal(_bits(mm), _bits(ref))
    return np.array_equal(np.isnan(mm), np.isnan(ref)) and np.array_equal(mm, ref, equal_nan=True)


def _signed_zeros(rng, shape, others=(), fraction=0.2):
    """``-0.0`` / ``+0.0`` at random, ``fraction`` of the voxels drawn from ``others``."""
    vals = np.where(rng.random(shape) < 0.5, np.float32(0.0), np.float32(-0.0)).astype(np.float32)
    if others:
        hit = rng.random(shape) < fraction
        vals[hit] = rng.choice(np.asarray(others, dtype=np.float32), int(hit.sum()))
    return vals


SHAPES = [(1, 1, 2), (1, 9, 2), (9, 1, 10), (2, 2, 2), (3, 5, 7), (8, 8, 8), (9, 9, 9), (10, 10, 10),
          (17, 9, 33), (16, 17, 18), (33, 40, 67), (25, 26, 27), (1, 30, 31), (31, 1, 30), (12, 70, 3),
          (70, 12, 9)]


@pytest.mark.parametrize("size", [2, 3, 4, 8, 16])
@pytest.mark.parametrize("layers", [1, 2, 16])
def test_streamed_grid_equals_numpy_bit_for_bit(monkeypatch, size, layers):
    """Random normal samples and signed-zero volumes (with ±1, ±Inf among them) on every shape of
    ``SHAPES``, threads 1, 2 and 3, tiles of 1, 2 and 16 cell layers (``STREAMED_TILE_LAYERS``: the
    slices shared between layers folded once or per layer): the same bits as ``block_minmax``
    (tolerance 0)."""
    monkeypatch.setattr(cell_grid, "STREAMED_TILE_LAYERS", layers)
    wp = _device.warp()
    rng = np.random.default_rng(size)
    for shape in SHAPES:
        cells = _cells(shape, size)
        for vals in (rng.standard_normal(shape).astype(np.float32), _signed_zeros(rng, shape),
                     _signed_zeros(rng, shape, (1.0, -1.0, np.inf, -np.inf))):
            ref = cell_grid.block_minmax(vals, size, cells, 1)
            for threads in (1, 2, 3):
                mm = cell_grid.block_minmax_streamed(wp, vals, size, cells, threads)
                assert mm.shape == cells + (2,) and mm.flags.c_contiguous
                assert _same(mm, ref), (shape, threads)


@pytest.mark.parametrize("shape, size", [((19, 21, 27), 8), ((9, 20, 13), 4), ((7, 8, 9), 3), ((12, 10, 17), 2)])
def test_nan_and_inf_on_cell_borders_give_numpys_cells(shape, size):
    """NaN, +Inf and -Inf one at a time on the apron voxels of the cells (``K B - 1``, ``(K+1) B``,
    ``(K+1) B + 1`` along each axis, the corners, the last voxel) of a signed-zero volume: NaN in
    exactly numpy's cells, every other bit equal (tolerance 0), so the grid is finite exactly when
    numpy's is."""
    wp = _device.warp()
    rng = np.random.default_rng(5)
    cells = _cells(shape, size)
    border = sorted({b for c in range(1, 4) for b in (c * size - 1, c * size, c * size + 1)})
    spots = [(0, 0, 0), tuple(n - 1 for n in shape)]
    spots += [tuple(min(b, n - 1) for n in shape) for b in border]
    spots += [(min(b, shape[0] - 1), shape[1] // 2, min(size, shape[2] - 1)) for b in border]
    for spot in spots:
        for bad in (np.nan, np.inf, -np.inf):
            vals = _signed_zeros(rng, shape, (2.0, -3.0), 0.1)
            vals[spot] = bad
            ref = cell_grid.block_minmax(vals, size, cells, 2)
            for threads in (1, 2):
                mm = cell_grid.block_minmax_streamed(wp, vals, size, cells, threads)
                assert np.array_equal(np.isnan(mm), np.isnan(ref)) and _same(mm, ref)
                assert not np.isfinite(mm).all() and not np.isfinite(ref).all()  # the scan finds it


def test_one_voxel_along_x_equals_numpy_up_to_the_sign_of_zero():
    """``nx = 1``: numpy reduces a cell's core rows as one contiguous run in SIMD lanes, so only the
    values are compared (``==``: ``-0.0 == +0.0``, tolerance 0); :func:`cell_grid.streamed` sends such
    volumes to numpy."""
    wp = _device.warp()
    rng = np.random.default_rng(9)
    for shape in [(1, 9, 1), (17, 40, 1), (5, 1, 1)]:
        for size in (2, 8, 16):
            cells = _cells(shape, size)
            vals = _signed_zeros(rng, shape, (1.0, -1.0))
            mm = cell_grid.block_minmax_streamed(wp, vals, size, cells, 2)
            assert np.array_equal(mm, cell_grid.block_minmax(vals, size, cells, 1))
    assert not cell_grid.streamed_shape((600, 600, 1), 8) and cell_grid.streamed_shape((256, 256, 256), 8)
    assert not cell_grid.streamed(np.zeros((256, 256, 256), dtype=np.float64), 8)


def test_bad_input_is_refused():
    wp = _device.warp()
    vals = np.zeros((4, 5, 6), dtype=np.float32)
    with pytest.raises(TypeError, match="vals"):
        cell_grid.block_minmax_streamed(wp, vals.astype(np.float64), 2, _cells(vals.shape, 2), 1)
    with pytest.raises(TypeError, match="vals"):
        cell_grid.block_minmax_streamed(wp, vals[:, :, ::2], 2, _cells((4, 5, 3), 2), 1)
    with pytest.raises(ValueError, match="size"):
        cell_grid.block_minmax_streamed(wp, vals, 1, _cells(vals.shape, 1), 1)
    with pytest.raises(ValueError, match="cells"):
        cell_grid.block_minmax_streamed(wp, vals, 2, (1, 1, 1), 1)


@pytest.mark.parametrize("invalid", [False, True])
def test_minmax_grid_of_a_new_volume_takes_the_kernel_with_the_same_scan(monkeypatch, invalid):
    """``scene_params.minmax_grid`` on a new float32 volume with the kernel for every size
    (``STREAMED_MIN_VOXELS = 0``) against numpy's path: the same grid (tolerance 0, bits),
    ``has_invalid`` and ``scalar_range``; with a NaN voxel the masked kernel's grid as before."""
    wp = _device.warp()
    rng = np.random.default_rng(2)
    data = _signed_zeros(rng, (20, 23, 26), (0.5, -0.25, 3.0), 0.3)
    if invalid:
        data[7, 8, 9] = np.nan
    results = {}
    for threshold in (cell_grid.STREAMED_MIN_VOXELS, 0):
        monkeypatch.setattr(cell_grid, "STREAMED_MIN_VOXELS", threshold)
        vol = wv.Volume(data.copy())
        _, mm = _scene.minmax_grid(wp, vol, 8, "cpu", 2)
        results[threshold] = (mm.copy(), vol._derived["has_invalid"], vol._derived.get("scalar_range"))
    assert _same(results[0][0], results[cell_grid.STREAMED_MIN_VOXELS][0])
    assert results[0][1:] == results[cell_grid.STREAMED_MIN_VOXELS][1:]
    assert results[0][1] is invalid and (results[0][2] is None) is invalid


def test_kernel_modules_list_the_streamed_grid_exactly_when_a_render_loads_it(monkeypatch):
    """With the kernel for every size, ``raycast_route.kernel_modules`` of a new volume names the grid's
    module and a render loads exactly the modules named (equal sets); once the grid is built it is
    not named (the render does not launch it again)."""
    monkeypatch.setattr(cell_grid, "STREAMED_MIN_VOXELS", 0)
    data = np.asarray(wv.assets.load_asset("ct_head_headsq.nrrd").data, dtype=np.float32)[::4, ::4, ::4].copy()
    vol = wv.Volume(data)
    tf = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)
    cam = wv.Camera.orbit(vol, width=8, height=8)
    grid_module = cell_grid_kernel.block_minmax_kernel.module.name
    predicted = {m.name for m in raycast_route.kernel_modules(vol, tf, cam, {})}
    loaded, real_load = set(), _device.load_module

    def load(module, device):
        loaded.add(module.name)
        return real_load(module, device)

    monkeypatch.setattr(_device, "load_module", load)
    wv.render(vol, tf, cam)
    assert grid_module in predicted and predicted == loaded, (predicted, loaded)
    assert grid_module not in {m.name for m in raycast_route.kernel_modules(vol, tf, cam, {})}


def test_release_build_ships_the_grid_module():
    """The release build's module list (``kernel_store.kernel_modules``, modules with a module-scope
    ``@wp.kernel``) holds the grid kernel's module, so its CPU object is shipped with the others."""
    from warpvol import kernel_store

    assert "warpvol.renderers.cell_grid_kernel" in kernel_store.kernel_modules()
