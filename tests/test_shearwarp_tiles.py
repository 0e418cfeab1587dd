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


@wp.kernel
def _four_pixels_both(inter_scalar: wp.array(dtype=wp.vec4), inter_lanes: wp.array(dtype=wp.vec4),
                      columns: wp.array(dtype=wp.vec4), classified: wp.array(dtype=wp.vec4),
                      ints: wp.array2d(dtype=int), floats: wp.array2d(dtype=float), pairs: wp.array(dtype=wp.vec2),
                      inv_h: float, last: float, absorption: int, term: float, done_scalar: wp.array(dtype=wp.vec2i),
                      done_lanes: wp.array(dtype=wp.vec2i)):
    g = wp.tid()
    row0 = ints[g, 0]
    drow = ints[g, 1]
    half = ints[g, 2] != 0
    djj = floats[g, 0]
    dkk = floats[g, 1]
    adk = floats[g, 2]
    s2 = floats[g, 3]
    gy = floats[g, 4]
    fy = floats[g, 5]
    # the scalar reference: tile_perspective's sample loop body (no texel reuse) for pixels 4g .. 4g + 3
    count = int(0)
    opaque = int(0)
    for l in range(4):
        p = 4 * g + l
        acc = inter_scalar[p]
        if acc[3] >= term:
            continue
        col = columns[p]
        seg = wp.sqrt(col[3] + djj + dkk) / adk * s2
        if half:
            seg = 0.5 * seg
        i0 = int(col[0])
        q = wp.max(row0 + i0, 0)
        q1 = q + drow
        count += 1
        a0 = classified[q]
        a1 = classified[q1]
        c0 = classified[q + 1]
        c1 = classified[q1 + 1]
        cls = (a0 * col[1] + c0 * col[2]) * gy + (a1 * col[1] + c1 * col[2]) * fy
        if cls[3] <= 0.0:
            continue
        acc = tiles.composite_table_pairs(acc, cls, seg, pairs, inv_h, last, absorption)
        inter_scalar[p] = acc
        if acc[3] >= term:
            opaque += 1
    done_scalar[g] = wp.vec2i(count, opaque)
    done_lanes[g] = tiles.composite_four(inter_lanes, 4 * g, columns, 4 * g, classified, row0, drow, djj, dkk, adk,
                                         s2, half, gy, fy, pairs, inv_h, last, absorption, term)


def test_composite_four_lanes_bit_for_bit():
    """``composite_four`` (four pixels in SIMD lanes) against the scalar sample loop of
    ``tile_perspective`` (written out in the test kernel, ``composite_table_pairs`` per pixel),
    tolerance 0 on the pixels' bits and on the samples and opaque counts: 30000 random groups of four
    pixels, ``tau`` inside the table and beyond it (the exact ``exp``), ``kappa <= 0`` samples
    (``+0``, ``-0``, negative), pixels at and above the termination threshold, signed zeros in the
    pixels and texels, end slices (half length), negative ``row0 + i0`` (the ``max(., 0)``), both
    models, termination on and off."""
    rng = np.random.default_rng(15)
    groups, texels = 30000, 3000
    tab = opacity_table.build(opacity_table.DEFAULT_OPACITY_TOLERANCE)
    pairs = tiles.table_pairs(wp, wp.array(tab["nodes"], dtype=float, device="cpu"), "cpu")
    cls = (rng.random((texels, 4), dtype=np.float32) * np.float32(40.0)).astype(np.float32)
    cls[::9, 3] *= np.float32(200.0)  # tau beyond the table
    cls[1::11, 3] = np.float32(0.0)
    cls[2::11, 3] = np.float32(-0.0)
    cls[3::13, 3] = np.float32(-1.0)
    cls[4::17, :3] = np.float32(-0.0)
    # kappa <= 0 after the blend needs all four texels so: runs of zero texels
    cls[100:160, 3] = np.float32(0.0)
    cls[200:260, 3] = np.float32(-0.0)
    n = 4 * groups
    fx = rng.random(n, dtype=np.float32)
    fx[::23] = np.float32(0.0)
    fx[1::23] = np.float32(1.0)
    i0 = rng.integers(0, 1400, n)
    i0[:4000] = rng.integers(95, 165, 4000)  # columns in the zero runs
    i0[4000:8000] = rng.integers(195, 265, 4000)
    columns = np.stack([i0.astype(np.float32), np.float32(1.0) - fx, fx,
                        (rng.random(n, dtype=np.float32) * np.float32(50.0)).astype(np.float32)], axis=1)
    ints = np.stack([rng.integers(-30, 100, groups), rng.integers(0, 1400, groups), rng.integers(0, 2, groups)],
                    axis=1).astype(np.int32)
    ints[:2000, 1] = 0  # rows j0 and j0 + 1 the same (the zero runs stay zero)
    fy = rng.random(groups, dtype=np.float32)
    dkk = (rng.random(groups, dtype=np.float32) * np.float32(30.0) + np.float32(0.5)).astype(np.float32)
    floats = np.stack([(rng.random(groups, dtype=np.float32) * np.float32(30.0)).astype(np.float32), dkk,
                       np.sqrt(dkk), (rng.random(groups, dtype=np.float32) * np.float32(0.05)).astype(np.float32),
                       np.float32(1.0) - fy, fy], axis=1).astype(np.float32)
    acc = (rng.random((n, 4), dtype=np.float32) * np.float32(0.6)).astype(np.float32)
    acc[::5, 3] = (rng.random(acc[::5].shape[0], dtype=np.float32) * np.float32(0.2) + np.float32(0.9))
    acc[1::19, 3] = np.float32(0.99)  # exactly at the threshold
    acc[2::19, :] = np.float32(-0.0)
    acc[3::19, :] = np.float32(0.0)
    last = float(len(tab["nodes"]) - 1)
    # the cases the inputs reach, in numpy float32 (the same operations): kappa <= 0, tau beyond the table
    g_of = np.repeat(np.arange(groups), 4)
    q = np.maximum(ints[g_of, 0] + i0, 0)
    q1 = q + ints[g_of, 1]
    kappa = ((cls[q, 3] * columns[:, 1] + cls[q + 1, 3] * columns[:, 2]) * floats[g_of, 4]
             + (cls[q1, 3] * columns[:, 1] + cls[q1 + 1, 3] * columns[:, 2]) * floats[g_of, 5])
    seg = np.sqrt(columns[:, 3] + floats[g_of, 0] + floats[g_of, 1]) / floats[g_of, 2] * floats[g_of, 3]
    seg = np.where(ints[g_of, 2] != 0, np.float32(0.5) * seg, seg)
    beyond = (kappa > 0) & (kappa * seg * np.float32(tab["inv_h"]) >= np.float32(last))
    seen = {"exact": 0, "dead": 0, "zero": 0, "opaque": 0}
    for absorption in (0, 1):
        for term in (0.99, 2.0):
            a_in = [wp.array(acc, dtype=wp.vec4, device="cpu") for _ in range(2)]
            done = [wp.zeros(groups, dtype=wp.vec2i, device="cpu") for _ in range(2)]
            wp.launch(_four_pixels_both, dim=groups, device="cpu",
                      inputs=[*a_in, wp.array(columns, dtype=wp.vec4, device="cpu"),
                              wp.array(cls, dtype=wp.vec4, device="cpu"), wp.array(ints, dtype=int, device="cpu"),
                              wp.array(floats, dtype=float, device="cpu"), pairs, float(tab["inv_h"]), last,
                              absorption, term, *done])
            s, lanes = (a.numpy() for a in a_in)
            assert np.array_equal(s.view(np.uint32), lanes.view(np.uint32)), (absorption, term)
            ds, dl = (d.numpy() for d in done)
            np.testing.assert_array_equal(ds, dl)
            live = ~(acc[:, 3] >= np.float32(term))
            seen["dead"] += int((~live).sum())
            seen["zero"] += int((live & (kappa <= 0)).sum())
            seen["exact"] += int((live & beyond).sum())
            assert np.array_equal(s[live & (kappa <= 0)].view(np.uint32), acc[live & (kappa <= 0)].view(np.uint32))
            seen["opaque"] += int(ds[:, 1].sum())
            assert ds[:, 0].sum() == live.sum()
    assert all(v > 100 for v in seen.values()), seen


def test_tiles_threads_equal_on_a_larger_frame(monkeypatch):
    """A 96 x 80 frame (rows of many groups of four pixels plus a remainder): 1, 2 and 3 threads give
    the same bits (tolerance 0) as ``composite_pre_kernel``, both models."""
    vol, tf = _volume()
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=96, height=80)
    for kw in (dict(), dict(model="absorption")):
        with monkeypatch.context() as m:
            m.setattr(tiles, "TILE_ROWS", 0)
            ref = wv.render(vol, tf, cam, method="shearwarp", threads=1, **kw)
        for threads in (1, 2, 3):
            img = wv.render(vol, tf, cam, method="shearwarp", threads=threads, **kw)
            assert img.info["kernel"] == "composite_tiles_kernel"
            _same(img, ref, dict(kw, threads=threads))
