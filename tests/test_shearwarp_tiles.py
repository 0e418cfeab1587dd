"""Shear-warp's tiled perspective composite (``shearwarp_tiles_kernel.py``) against the row kernels.

Reference: ``composite_pre_kernel`` (``TILE_ROWS = 0``: the base-plane rows one by one) and the general
``composite_kernel``. The tiled kernel composites the same samples of every pixel in the same order
with the same float32 operations, so the tolerance is 0 (image, intermediate image, sample count),
for any tile height and thread count. Sizes are tiny (volumes <= 14^3, images 20x18).
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.analysis import scenes
from warpvol.kernels.compositing import composite_extinction_table
from warpvol.renderers import opacity_table
from warpvol.renderers import shearwarp as sw
from warpvol.renderers import shearwarp_tiles_kernel as tiles


@wp.kernel
def _both_composites(acc: wp.array(dtype=wp.vec4), cls: wp.array(dtype=wp.vec4), length: wp.array(dtype=float),
                     table: wp.array(dtype=float), pairs: wp.array(dtype=wp.vec2), inv_h: float, absorption: int,
                     out_table: wp.array(dtype=wp.vec4), out_pairs: wp.array(dtype=wp.vec4)):
    t = wp.tid()
    last = float(table.shape[0] - 1)
    out_table[t] = composite_extinction_table(acc[t], cls[t], length[t], table, inv_h, last, absorption)
    out_pairs[t] = tiles.composite_table_pairs(acc[t], cls[t], length[t], pairs, inv_h, last, absorption)


def _volume():
    sc = scenes.gaussian_blob(shape=(14, 12, 10), tf_points=257)
    data = np.array(sc.volume.data)
    data[3:6, 2:7, 4:9] = np.nan  # NaN voxels: no material
    return wv.Volume(data), sc.tf


def _same(a, b, kw):
    assert np.array_equal(a.rgba, b.rgba), kw
    assert np.array_equal(a.info["intermediate"], b.info["intermediate"]), kw
    assert a.info["samples"] == b.info["samples"] > 0, kw


@pytest.mark.parametrize("azimuth", [33.0, 213.0])  # the eye on either side: the front slice first or last
def test_tiles_match_row_kernel_bit_for_bit(monkeypatch, azimuth):
    """Tolerance 0 against ``composite_pre_kernel``: both integrating models, the opacity table on and
    off, nearest, no early termination, tiles of 1, 3 and 16 rows, 1 to 3 threads."""
    vol, tf = _volume()
    cam = wv.Camera.orbit(vol, azimuth=azimuth, elevation=-25.0, width=20, height=18)
    cases = [dict(model="emission_absorption"), dict(model="absorption"), dict(model="absorption", opacity_tolerance=None),
             dict(interpolation="nearest"), dict(early_termination=None, opacity_tolerance=None)]
    for kw in cases:
        with monkeypatch.context() as m:
            m.setattr(tiles, "TILE_ROWS", 0)
            ref = wv.render(vol, tf, cam, method="shearwarp", threads=1, **kw)
        assert ref.info["kernel"] == "composite_pre_kernel"
        for rows, threads in ((1, 2), (3, 3), (16, 1), (16, 2)):
            with monkeypatch.context() as m:
                m.setattr(tiles, "TILE_ROWS", rows)
                img = wv.render(vol, tf, cam, method="shearwarp", threads=threads, **kw)
            assert img.info["kernel"] == "composite_tiles_kernel"
            _same(img, ref, dict(kw, rows=rows, threads=threads))


def test_tiles_opaque_rows_and_general_kernel(monkeypatch):
    """A dense TF makes whole base-plane rows opaque (the tiled kernel then skips the row for the
    remaining slices, as the row loop stops): tolerance 0 against ``composite_pre_kernel`` and, with
    the exact ``exp``, against the general ``composite_kernel``."""
    sc = scenes.gaussian_blob(shape=(14, 12, 10), tf_points=257)
    dense = wv.TransferFunction([(0.0, 0.2, 0.6, 1.0, 0.9), (1.0, 1.0, 1.0, 1.0, 0.9999)], unit_distance=0.05)
    cam = wv.Camera.orbit(sc.volume, azimuth=20.0, elevation=10.0, width=20, height=18)
    for kw in (dict(), dict(opacity_tolerance=None)):
        img = wv.render(sc.volume, dense, cam, method="shearwarp", threads=2, **kw)
        alpha = img.info["intermediate"][..., 3]
        assert (alpha >= 0.99).all(axis=1).any()  # some row is opaque from end to end
        with monkeypatch.context() as m:
            m.setattr(tiles, "TILE_ROWS", 0)
            _same(img, wv.render(sc.volume, dense, cam, method="shearwarp", threads=1, **kw), kw)
        if kw:
            with monkeypatch.context() as m:
                m.setattr(sw, "_pre_composite", lambda *args: False)
                general = wv.render(sc.volume, dense, cam, method="shearwarp", threads=1, **kw)
            assert general.info["kernel"] == "composite_kernel"
            _same(img, general, kw)


def test_table_pairs_composite_bit_for_bit():
    """``composite_table_pairs`` (one ``(G_i, G_{i+1} - G_i)`` load, the colour update as one vec4
    multiply-add) against ``kernels.compositing.composite_extinction_table``, tolerance 0: random
    pixels and samples with ``tau`` inside the table and beyond it (the exact ``exp``), both models."""
    rng = np.random.default_rng(14)
    n = 20000
    tab = opacity_table.build(opacity_table.DEFAULT_OPACITY_TOLERANCE)
    acc = rng.random((n, 4), dtype=np.float32) * np.float32(0.5)
    cls = (rng.random((n, 4), dtype=np.float32) * np.float32(40.0)).astype(np.float32)
    cls[::7, 3] *= np.float32(100.0)  # tau beyond the table's tau_max
    length = (rng.random(n, dtype=np.float32) * np.float32(0.05)).astype(np.float32)
    w_table = wp.array(tab["nodes"], dtype=float, device="cpu")
    pairs = tiles.table_pairs(wp, w_table, "cpu")
    x = cls[:, 3] * length * np.float32(tab["inv_h"])
    assert (x >= len(tab["nodes"]) - 1).sum() > 100 and (x < len(tab["nodes"]) - 1).sum() > 10000
    for absorption in (0, 1):
        outs = [wp.zeros(n, dtype=wp.vec4, device="cpu") for _ in range(2)]
        wp.launch(_both_composites, dim=n, device="cpu",
                  inputs=[wp.array(acc, dtype=wp.vec4, device="cpu"), wp.array(cls, dtype=wp.vec4, device="cpu"),
                          wp.array(length, dtype=float, device="cpu"), w_table, pairs, float(tab["inv_h"]),
                          absorption, *outs])
        a, b = (o.numpy() for o in outs)
        assert np.array_equal(a.view(np.uint32), b.view(np.uint32)), absorption
