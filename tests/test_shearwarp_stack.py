"""Shear-warp's compact classified stack (``renderers/shearwarp_stack.py``) against the dense one.

Reference: the same kernels over the dense layout (``shearwarp_stack.COMPACT = False``: every voxel
row stored over all its columns, the stack of sessions 8-14), tolerance 0 (images, intermediate
images and ``samples`` bit for bit), and a numpy reference of the spans. Volumes <= 26^3, images <= 24^2.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import extinction_table
from warpvol.renderers import shearwarp as sw
from warpvol.renderers import shearwarp_stack
from warpvol.renderers import shearwarp_tiles_kernel

#: 0 below 0.3, opacity up to 0.98 at 1 (nearly opaque rows)
TF = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.5), (1.0, 0.2, 0, 1, 0.98)])


def volume(shape=(22, 19, 26)):
    """Empty rows and slices, a nearly opaque block, rows visible only at one end or at both ends
    (an interior gap), a blob and NaN voxels, in every axis's rows."""
    nz, ny, nx = shape
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n) for n in shape), indexing="ij")
    data = (0.8 * np.exp(-3.0 * ((x - 0.2) ** 2 + (y + 0.1) ** 2 + z ** 2))).astype(np.float32)
    data[:, :, :2] = 0.9  # visible at the low end of x rows only...
    data[:, 3:6, -2:] = 0.7  # ... and at both ends (a transparent interior) in some
    data[2:6, 12:16, 8:14] = 1.0  # nearly opaque
    data[:3] = 0.0  # empty slices / rows
    data[:, -3:] = 0.1
    data[9:12, 4:7, 10:15] = np.nan
    data[14, 2, 3:9] = np.inf
    return wv.Volume(data, spacing=(0.9, 1.0, 1.2))


def dense(monkeypatch):
    monkeypatch.setattr(shearwarp_stack, "COMPACT", False)
    return volume()


CAMERAS = [dict(azimuth=12.0, elevation=8.0), dict(azimuth=100.0, elevation=15.0), dict(azimuth=35.0, elevation=70.0)]


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("view", range(3))
def test_images_equal_the_dense_stack(parallel, view, monkeypatch):
    """Every pre-classified composite over the compact stack against the dense one, tolerance 0:
    ``composite_tiles_kernel`` (perspective), ``composite_pre_kernel`` (orthographic, and
    perspective with ``TILE_ROWS = 0``) and the general ``composite_kernel`` (a clip plane, a
    crop box), trilinear and nearest, the opacity table and the exact ``exp``, both integrating
    models, threads 1 and 2; principal axes x, y and z. Images, intermediate images and samples."""
    cam = wv.Camera.orbit(volume(), width=24, height=22, parallel_projection=parallel, **CAMERAS[view])
    center = np.asarray(volume().center, float)
    variants = [{}, {"interpolation": "nearest"}, {"opacity_tolerance": None}, {"model": "absorption"},
                {"clip_planes": [(center, (0.3, 1.0, 0.2))]}, {"crop": (center - 6.0, center + 8.0)},
                {"tile_rows": 0}]
    axes, kernels = set(), set()
    for opts in variants:
        opts = dict(opts)
        monkeypatch.setattr(shearwarp_tiles_kernel, "TILE_ROWS", opts.pop("tile_rows", 16))
        monkeypatch.setattr(shearwarp_stack, "COMPACT", True)
        compact = volume()
        imgs = [wv.render(compact, TF, cam, method="shearwarp", threads=t, **opts) for t in (1, 2)]
        monkeypatch.setattr(shearwarp_stack, "COMPACT", False)
        ref = wv.render(volume(), TF, cam, method="shearwarp", threads=1, **opts)
        assert ref.alpha.max() > 0.5
        for img in imgs:
            assert np.array_equal(img.rgba, ref.rgba)
            assert np.array_equal(img.info["intermediate"], ref.info["intermediate"])
            assert img.info["samples"] == ref.info["samples"] and img.info["kernel"] == ref.info["kernel"]
        c = ref.info["principal_axis"]
        stack = compact._derived[("shearwarp_classified", c, "cpu")][1]
        assert stack.total < 0.8 * np.prod(stack.shape)  # the compact stack leaves columns out
        axes.add(c)
        kernels.add(ref.info["kernel"])
    assert axes == {(1, 0, 2)[view]}  # the cameras cover the three axes (y, x, z)
    assert "composite_kernel" in kernels and len(kernels) == (3 if not parallel else 2)


def numpy_spans(vol, tf, c):
    """The spans from the volume in numpy: per row the first and last column that is valid and inside
    the zero bounds, over the rows ``j - 2 .. j + 2`` of the slice, widened by 1 below and 2 above."""
    _, _, order = sw._permutation(c)
    data = vol.data.transpose(order)
    lo_z, hi_z = extinction_table.zero_bounds(*sw.tf_positive_intervals(tf))
    with np.errstate(invalid="ignore"):
        inside = (data > np.float32(lo_z)) & (data < np.float32(hi_z))
    nk, nj, ni = inside.shape
    lo = np.zeros((nk, nj), int)
    hi = np.full((nk, nj), -1)
    for k in range(nk):
        for j in range(nj):
            cols = np.nonzero(inside[k, max(j - 2, 0):j + 3].any(axis=0))[0]
            if cols.size:
                lo[k, j], hi[k, j] = max(cols[0] - 1, 0), min(cols[-1] + 2, ni - 1)
    return lo, hi


@pytest.mark.parametrize("c", [0, 1, 2])
def test_stored_spans_and_bytes(c):
    """Reference: :func:`numpy_spans` (exact) and the dense stack. The stored spans are those, the
    stack holds their voxels (16 bytes each, in row order, none overlapping, gaps under 2 %, and
    ``base`` non-decreasing between two stored rows of a slice), every voxel with
    ``kappa > 0`` lies in its row's span, and every column a run's samples read (cell columns
    ``run_0 .. run_1 + 1`` of voxel rows ``q .. q + 2``, ``shearwarp_stack``) lies in that row's span."""
    wp = _device.warp()
    vol = volume()
    stack, runs = sw._permuted_classified(wp, vol, TF, c, "cpu", 2)
    lo, hi = numpy_spans(vol, TF, c)
    np.testing.assert_array_equal(stack.lo, lo)
    np.testing.assert_array_equal(stack.hi, hi)
    length = np.maximum(hi - lo + 1, 0)
    assert stack.nbytes == 16 * stack.total and length.sum() <= stack.total < 0.8 * np.prod(stack.shape)
    base = stack.base.numpy().reshape(lo.shape)
    start, stored = (base + lo).ravel(), length.ravel() > 0  # rows in order, none overlapping the next
    assert start[0] == 0 and np.all(start[1:] >= start[:-1] + length.ravel()[:-1])
    assert start[stored][-1] + length.ravel()[stored][-1] <= stack.total
    both = (length[:, :-1] > 0) & (length[:, 1:] > 0)  # the tiled kernel's q + (base_{j+1} - base_j)
    assert np.all(base[:, 1:][both] >= base[:, :-1][both])
    assert stack.total - length.sum() < 0.02 * stack.total  # few gaps
    values = stack.numpy()
    kappa = values[..., 3] > 0
    col = np.arange(stack.shape[2])
    inside = (col >= lo[..., None]) & (col <= hi[..., None])
    assert not np.any(kappa & ~inside) and kappa.any() and (length == 0).any()
    ni, nj = stack.shape[2], stack.shape[1]
    for k, q in zip(*np.nonzero(runs[..., 0] <= runs[..., 1])):
        first, last = runs[k, q, 0], min(runs[k, q, 1] + 2, ni - 1)
        for r in range(q, min(q + 3, nj)):
            assert lo[k, r] <= first and hi[k, r] >= last
    fresh = wv.Volume(vol.data, spacing=vol.spacing)
    np.testing.assert_array_equal(values, sw._permuted_classified(wp, fresh, TF, c, "cpu", 1)[0].numpy())


def test_tf_change_keeps_or_replaces_the_spans():
    """A TF of the same zero bounds reuses the spans and the buffer (rebuilt in place); one of other
    bounds gets its own spans (:func:`numpy_spans`); both give the stack of a fresh volume, tolerance 0."""
    wp = _device.warp()
    vol = volume()
    first, _ = sw._permuted_classified(wp, vol, TF, 1, "cpu", 2)
    layout, ptr = first.layout, first.ptr
    del first
    half = wv.TransferFunction([tuple(p[:4]) + (0.5 * p[4],) for p in TF.points])
    again, _ = sw._permuted_classified(wp, vol, half, 1, "cpu", 2)
    assert again.layout is layout and again.ptr == ptr
    np.testing.assert_array_equal(again.numpy(), sw._permuted_classified(wp, volume(), half, 1, "cpu", 2)[0].numpy())
    del again
    wide = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.05, 1, 1, 1, 0.2), (1.0, 1, 0, 0, 0.5)])
    other, _ = sw._permuted_classified(wp, vol, wide, 1, "cpu", 2)
    assert other.layout is not layout
    lo, hi = numpy_spans(vol, wide, 1)
    np.testing.assert_array_equal(other.lo, lo)
    np.testing.assert_array_equal(other.hi, hi)
    np.testing.assert_array_equal(other.numpy(), sw._permuted_classified(wp, volume(), wide, 1, "cpu", 2)[0].numpy())


@pytest.mark.parametrize("name", ["empty", "full", "tiny", "one_voxel"])
def test_edge_volumes_equal_the_dense_stack(name, monkeypatch):
    """Reference: the dense stack, tolerance 0. A volume with nothing visible (no voxel stored), one
    visible everywhere (every row whole), a 2^3 volume and a single visible voxel, for the three
    principal axes, orthographic and perspective, on 2 threads."""
    data = {"empty": np.zeros((9, 8, 7), np.float32), "full": np.full((9, 8, 7), 0.8, np.float32),
            "tiny": np.array([[[0.9, 0.1], [0.5, 0.7]], [[0.2, 0.95], [0.6, 0.4]]], np.float32),
            "one_voxel": np.pad(np.ones((1, 1, 1), np.float32), ((4, 4), (3, 3), (5, 5)))}[name]
    for parallel in (False, True):
        for view in CAMERAS:
            images = []
            for compact in (True, False):
                monkeypatch.setattr(shearwarp_stack, "COMPACT", compact)
                vol = wv.Volume(data)
                cam = wv.Camera.orbit(vol, width=12, height=11, parallel_projection=parallel, **view)
                images.append(wv.render(vol, TF, cam, method="shearwarp", threads=2).rgba)
            assert np.array_equal(images[0], images[1])
            assert (images[0][..., 3].max() > 0.3) == (name != "empty")
