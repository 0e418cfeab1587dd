"""Shear-warp's tiled perspective composite (``shearwarp_tiles_kernel.py``) against the row kernels.

Reference: ``composite_pre_kernel`` (``TILE_ROWS = 0``: the base-plane rows one by one) and the general
``composite_kernel``. The tiled kernel composites the same samples of every pixel in the same order
with the same float32 operations, so the tolerance is 0 (image, intermediate image, sample count),
for any tile height and thread count. Sizes are tiny (volumes <= 14^3, images 20x18).
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol.analysis import scenes
from warpvol.renderers import shearwarp as sw
from warpvol.renderers import shearwarp_tiles_kernel as tiles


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
    cases = [dict(model="emission_absorption"), dict(model="absorption", opacity_tolerance=None),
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
