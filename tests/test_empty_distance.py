"""The distance map of the empty macro cells (``renderers.empty_distance``) and the composite kernel's
jumps across empty cubes of cells (``macrocells.cell_cube_last``).

- The map is the Chebyshev distance to the nearest cell that is not empty: checked against the
  definition evaluated by brute force (exact integers, tolerance 0; grids one cell thick along an
  axis too), clamped at ``DISTANCE_MAX``.
- A jump puts the walk where the face-by-face walk would be: the image and ``info["samples"]`` equal
  those of the walk without jumps (``JUMP_RADIUS`` out of reach), tolerance 0, for oblique rays, rays
  along cell faces and rays through cell corners (ties between axes), walking and looking up, and for
  any thread count.
"""

import numpy as np
import pytest

import warpvol as wv
from warpvol.renderers import empty_distance, raycast, raycast_route

#: The tests that run both marches set ``raycast.COARSE_STEP_CELLS`` to this, the split used until
#: session 16 (since then every step looks up): steps up to 1/8 of a cell edge walk, coarser ones look up.
WALK_SPLIT = 0.125


def brute_force_distance(empty):
    """``min`` over non-empty cells ``e`` of ``max_a |c_a - e_a|``, per cell (0 on non-empty ones)."""
    full = np.argwhere(~empty)
    out = np.zeros(empty.shape, dtype=np.int64)
    for c in np.argwhere(empty):
        out[tuple(c)] = np.abs(full - c).max(axis=1).min()
    return out


def test_distance_map_is_the_chebyshev_distance_to_material():
    rng = np.random.default_rng(3)
    for density in (0.02, 0.2):
        empty = rng.random((7, 9, 11)) > density
        d = empty_distance.chebyshev_distance(empty)
        assert d.dtype == np.uint8
        assert np.array_equal(d, brute_force_distance(empty)), density  # exact integers
    assert (empty_distance.chebyshev_distance(np.ones((3, 4, 5), bool)) == empty_distance.DISTANCE_MAX).all()
    assert (empty_distance.chebyshev_distance(np.zeros((3, 4, 5), bool)) == 0).all()
    # grids one cell thick along an axis, and distances past DISTANCE_MAX (clamped)
    for shape in ((1, 6, 7), (5, 1, 4), (3, 8, 1), (1, 1, 9)):
        empty = rng.random(shape) > 0.15
        empty.flat[0] = False
        assert np.array_equal(empty_distance.chebyshev_distance(empty), brute_force_distance(empty)), shape
    line = np.ones((300, 1, 2), bool)
    line[0] = False
    expected = np.minimum(np.arange(300), empty_distance.DISTANCE_MAX)[:, None, None] * np.ones((1, 1, 2), int)
    assert np.array_equal(empty_distance.chebyshev_distance(line), expected)


def half_empty_scene(n=40):
    # Half the cube below the TF's zero (0.05) plus a small blob in it: rays
    # cross long runs of empty cells, where cubes of up to 4 cells' radius are empty
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    field = 0.5 + 0.4 * np.sin(x / 5.0) * np.cos(y / 7.0) * np.sin(z / 4.0 + 1.0)
    field[:, :, : n // 2] = 0.0
    field += np.exp(-((x - 6) ** 2 + (y - 30) ** 2 + (z - 8) ** 2) / 8.0)
    vol = wv.Volume(field.astype(np.float32))
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (0.05, 0.0), (1.2, 0.5)], range=(0.0, 1.2),
                                           unit_distance=6.0)
    return vol, tf


def cameras(vol):
    c = float(vol.shape[0] - 1) / 2
    return [wv.Camera.orbit(vol, azimuth=-60, elevation=25, width=27, height=25),
            # down z through voxel columns on cell faces (x, y multiples of 4)
            wv.Camera([c, c, 90.0], [c, c, c], view_up=(0, 1, 0), parallel_projection=True, parallel_scale=c + 0.5,
                      width=40, height=40),
            # along the diagonal (1, 1, 1): rays through cell corners, where faces of two or three axes tie
            wv.Camera([c - 50.0, c - 50.0, c - 50.0], [c, c, c], view_up=(0, 0, 1), parallel_projection=True,
                      parallel_scale=c, width=31, height=31)]


@pytest.mark.parametrize("voxels", [0.5, 2.0])
def test_jumps_across_empty_cubes_change_nothing(voxels, monkeypatch):
    vol, tf = half_empty_scene()
    kw = dict(step=voxels, macrocell_size=4)
    monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", WALK_SPLIT)  # 0.5 voxels walk, 2 look up
    for cam in cameras(vol):
        monkeypatch.setattr(empty_distance, "JUMP_RADIUS", 1000)  # never: face by face
        walk = wv.render(vol, tf, cam, threads=1, **kw)
        assert walk.info["kernel"] == "raycast_composite_kernel"
        assert walk.info["cell_march"] == ("walk" if voxels <= 0.5 else "lookup")
        assert walk.alpha.max() > 0.3  # material is seen
        for radius in (1, 2):
            monkeypatch.setattr(empty_distance, "JUMP_RADIUS", radius)
            for threads in (1, 2):
                img = wv.render(vol, tf, cam, threads=threads, **kw)
                assert np.array_equal(img.rgba, walk.rgba), (voxels, radius, threads)  # tolerance 0
                assert img.info["samples"] == walk.info["samples"], (voxels, radius, threads)  # same segments


def test_half_empty_scene_has_cubes_to_jump():
    # The test above exercises jumps only if the rays meet empty cubes of radius >= 1 and 2
    import warp as wp

    from warpvol.kernels import constants
    from warpvol.renderers import scene_params

    vol, tf = half_empty_scene()
    st, _ = scene_params.step_table_params(wp, tf, 0.5, 1e-5, "cpu")
    mc, fraction = scene_params.macrocell_params(wp, vol, tf, mode=constants.SKIP_EMPTY_FLAGS, size=4, device="cpu",
                                                 threads=1, step_table=st, exact_points=True)
    d = empty_distance.distance_array(wp, mc, "cpu").numpy()
    assert 0.3 < fraction < 0.6 and d.max() >= 4  # about half the cells (less the apron, the blob); cubes of radius 3
    assert empty_distance.distance_array(wp, mc, "cpu") is empty_distance.distance_array(wp, mc, "cpu")  # cached
    assert WALK_SPLIT * 4 < 2.0 and WALK_SPLIT * 4 >= 0.5  # 2 voxels look up, 0.5 walk (the parametrisation above)


def test_pixel_rectangle_holds_every_ray_that_meets_the_box():
    # Rays outside ray_bounds.pixel_rectangle are written as misses without being cast: every pixel
    # whose ray meets the box (a sample taken by the general kernel, no skipping, opaque everywhere)
    # must lie inside it, and the fast kernel's image and samples must be the general kernel's
    import warp as wp

    from warpvol.renderers import ray_bounds, scene_params

    vol, _ = half_empty_scene(24)
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.2), (2.0, 1, 1, 1, 0.2)])
    c = 11.5
    cams = [wv.Camera.orbit(vol, azimuth=30, elevation=20, width=32, height=30, zoom=0.6),
            wv.Camera.orbit(vol, azimuth=-75, elevation=-40, width=30, height=32, zoom=0.7, parallel_projection=True),
            wv.Camera([c + 3.0, c - 2.0, 40.0], [c + 9.0, c, c], view_up=(0, 1, 0), width=31, height=29),  # box cut
            wv.Camera([c, c, c], [c, c, 0.0], view_up=(0, 1, 0), width=16, height=16)]  # eye inside: whole image
    rects = []
    for cam in cams:
        raycast_route.COMPOSITE_FAST_PATH = False
        try:
            general = wv.render(vol, tf, cam, empty_space_skipping=False, step=1.0)
        finally:
            raycast_route.COMPOSITE_FAST_PATH = True
        fast = wv.render(vol, tf, cam, empty_space_skipping=False, step=1.0)
        assert fast.info["kernel"] == "raycast_composite_kernel"
        assert np.array_equal(fast.rgba, general.rgba) and fast.info["samples"] == general.info["samples"]
        cp = scene_params.camera_params(wp, cam, vol)
        vp = scene_params.volume_params(wp, vol, "cpu", None, None)
        r0, r1, c0, c1 = ray_bounds.pixel_rectangle(cp, vp.box_lo, vp.box_hi)
        rows, cols = np.nonzero(general.alpha > 0)
        assert rows.size > 0 and rows.min() >= r0 and rows.max() <= r1 and cols.min() >= c0 and cols.max() <= c1
        rects.append((r1 - r0 + 1) * (c1 - c0 + 1) / (cam.width * cam.height))
    assert max(rects[:2]) < 0.6 and rects[3] == 1.0, rects  # the rectangle leaves pixels out, but not with the eye inside
