"""The Warp ray caster against the independent float64 numpy integrator (``warpvol.reference``).

Both follow ``docs/integrator.md`` literally, so they differ by float32 rounding only: the
tolerances below are what float32 ray set-up, interpolation weights and compositing leave over
a few dozen segments, except where a table is involved (pre-integration: each side builds its
own table by numerical integration, so they agree to the tables' own accuracy).
"""

import numpy as np
import pytest

import warpvol as wv

F32 = 2e-5  # float32 against float64 over ~50 segments (measured: <= 2e-6)


@pytest.fixture(scope="module")
def scene():
    n = 18
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    data = (np.exp(-((x - 8.3) ** 2 + (y - 9.1) ** 2 + (z - 7.7) ** 2) / (2 * 4.0**2))
            + 0.4 * np.exp(-((x - 12) ** 2 + (y - 5) ** 2 + (z - 11) ** 2) / (2 * 2.0**2)))
    data[2:5, 10:14, 3:6] = np.nan  # a block without material
    vol = wv.Volume(data.astype(np.float32), spacing=(1.0, 0.8, 1.25), origin=(5.0, -3.0, 2.0))
    tf = wv.TransferFunction([(0.0, 0, 0, 0, 0.0), (0.15, 0.2, 0.3, 1.0, 0.0), (0.45, 1.0, 0.6, 0.1, 0.35),
                              (0.7, 0.9, 0.2, 0.2, 0.1), (1.1, 1.0, 1.0, 1.0, 0.8)], unit_distance=2.0)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=25, width=16, height=14)
    return vol, tf, cam


CASES = [
    ({}, F32),
    ({"early_termination": None}, F32),
    ({"early_termination": 0.9}, F32),
    ({"compositing": "back_to_front"}, F32),
    ({"interpolation": "nearest"}, F32),
    ({"step": 1.3}, F32),
    ({"model": "absorption", "early_termination": None}, F32),
    ({"model": "emission"}, 2e-5),  # unbounded sum (up to ~3), measured 2.3e-6
    ({"classification": "pre", "early_termination": None}, F32),
    ({"classification": "preintegrated", "early_termination": None}, 5e-5),  # two independent tables: 1.8e-6
    ({"shading": wv.Phong(), "early_termination": None}, 5e-5),  # normals from float32 differences
    ({"shading": wv.Phong(light_direction=(1, 0.5, 0)), "gradient": "forward", "early_termination": None}, 5e-5),
    ({"model": "scattering", "early_termination": None}, 5e-5),
    ({"model": "mip"}, F32),
    ({"model": "minip"}, F32),
    ({"model": "average"}, F32),
]


@pytest.mark.parametrize("options, tol", CASES, ids=[str(c[0]) for c in CASES])
def test_kernel_matches_reference(scene, options, tol):
    vol, tf, cam = scene
    img = wv.render(vol, tf, cam, **options)
    ref = wv.reference.render(vol, tf, cam, **options)
    assert np.all(np.isfinite(img.rgba))
    err = np.abs(img.rgba.astype(np.float64) - ref.rgba).max()
    assert err < tol, err
    if options.get("model") in ("mip", "minip", "average"):
        hit = np.isfinite(ref.scalar)
        assert np.array_equal(hit, np.isfinite(img.scalar))
        np.testing.assert_allclose(img.scalar[hit], ref.scalar[hit], atol=F32)


def test_isosurface_matches_reference(scene):
    vol, tf, cam = scene
    img = wv.render(vol, tf, cam, model="isosurface", level=0.3)
    ref = wv.reference.render(vol, tf, cam, model="isosurface", level=0.3)
    hit = np.isfinite(ref.depth)
    # float32 sign tests may flip a grazing pixel; all others agree
    assert np.mean(hit == np.isfinite(img.depth)) >= 0.99
    both = hit & np.isfinite(img.depth)
    assert both.sum() > 20
    np.testing.assert_allclose(img.depth[both], ref.depth[both], atol=1e-3)  # 12 bisections of a 0.4 step: 1e-4
    np.testing.assert_allclose(img.rgba[both], ref.rgba[both], atol=5e-3)  # shading from float32 gradients
