"""The clamp-free sampler of interior rays (``kernels.sampling_interior``) and the composite kernel's
interior path (clamp-free, software-pipelined solid loops).

- ``point_interior`` is its closed form, ``0 < p_a`` and ``floor(p_a) <= n_a - 2`` on every axis,
  at random points and at the edges (``0``, ``-0.0``, ``n - 1`` and the floats next to them, NaN);
  where it holds, ``sample_interior`` equals ``sample_solid`` of the clamped point bit for bit
  (tolerance 0: the same corner, fractions and blends).
- ``ray_interior`` at the first and last full segments' midpoints implies ``point_interior`` at every
  full segment's midpoint (the monotonicity argument of the module docstring), checked in the same
  compiled float32 arithmetic for random rays, grazing ones included: no exception (count 0).
- ``sample_interior_four`` (four samples in SIMD lanes, a native snippet) is ``sample_interior`` at
  ``ray_point`` lane by lane, and ``solid_blocks.interior_four_flags`` the or of the four
  ``point_cell_flag``s, at random interior points of fields with values of very different
  magnitudes and signed zeros: tolerance 0 (bit for bit), no point differs.
- The interior path changes nothing: images and ``info["samples"]`` equal those with it switched off
  (``INTERIOR_PATH``; both run the pipelined loops of ``kernels.solid_blocks``) and those of the
  general kernel (one segment at a time) for every scene and camera, tolerance 0, walking and
  looking up, for oblique rays, rays along cell faces and the diagonal, a solid scene and a
  half-empty one, threads 1 and 2.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels.sampling import VolumeParams, index_on_ray, sample_solid
from warpvol.kernels.macrocells import MacroCellParams
from warpvol.kernels.sampling_interior import (point_interior, ray_interior, ray_point, sample_interior,
                                               sample_interior_four)
from warpvol.kernels.solid_blocks import interior_four_flags, point_cell_flag
from warpvol.renderers import raycast, raycast_composite_kernel, raycast_route, scene_params

from test_empty_distance import WALK_SPLIT, cameras, half_empty_scene

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _points_kernel(vol: VolumeParams, field: wp.array(dtype=float), points: wp.array(dtype=wp.vec3),
                   inside: wp.array(dtype=int), fast: wp.array(dtype=float), clamped: wp.array(dtype=float)):
    i = wp.tid()
    p = points[i]
    ok = point_interior(vol, p)
    inside[i] = int(ok)
    clamped[i] = sample_solid(vol, field, index_on_ray(vol, p, wp.vec3(0.0, 0.0, 0.0), 0.0))
    fast[i] = 0.0
    if ok:
        fast[i] = sample_interior(field, ray_point(p, wp.vec3(0.0, 0.0, 0.0), 0.0), wp.max(vol.row_stride, 1),
                                  wp.max(vol.slice_stride, 1))


@wp.kernel
def _rays_kernel(vol: VolumeParams, origins: wp.array(dtype=wp.vec3), directions: wp.array(dtype=wp.vec3),
                 spans: wp.array(dtype=wp.vec3), accepted: wp.array(dtype=int), violations: wp.array(dtype=int)):
    # The composite kernel's first and last full segments (j_a, j_b) and its test; then every full midpoint
    r = wp.tid()
    p0 = origins[r]
    dp = directions[r]
    t_in = spans[r][0]
    t_out = spans[r][1]
    h = spans[r][2]
    j = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    j_a = j + int(float(j) * h < t_in)
    j_b = j_last - int(float(j_last + 1) * h > t_out)
    ok = j_a <= j_b
    if ok:
        ok = ray_interior(vol, p0, dp, 0.5 * (float(j_a) * h + float(j_a + 1) * h),
                          0.5 * (float(j_b) * h + float(j_b + 1) * h))
    accepted[r] = int(ok)
    bad = int(0)
    if ok:
        for jj in range(j, j_last + 1):
            start = float(jj) * h
            end = float(jj + 1) * h
            if start >= t_in and end <= t_out:  # full
                if not point_interior(vol, ray_point(p0, dp, 0.5 * (start + end))):
                    bad += 1
    violations[r] = bad


@wp.kernel
def _four_kernel(vol: VolumeParams, field: wp.array(dtype=float), mc: MacroCellParams, origins: wp.array(dtype=wp.vec3),
                 directions: wp.array(dtype=wp.vec3), ts: wp.array(dtype=wp.vec4), lanes: wp.array(dtype=float),
                 scalar: wp.array(dtype=float), flags: wp.array(dtype=int), flags_scalar: wp.array(dtype=int)):
    r = wp.tid()
    p0 = origins[r]
    dp = directions[r]
    t = ts[r]
    dj = wp.max(vol.row_stride, 1)
    dk = wp.max(vol.slice_stride, 1)
    four = sample_interior_four(field, p0, dp, t, dj, dk)
    any_empty = int(0)
    for lane in range(4):
        lanes[4 * r + lane] = four[lane]
        scalar[4 * r + lane] = sample_interior(field, ray_point(p0, dp, t[lane]), dj, dk)
        any_empty = any_empty | int(point_cell_flag(mc, ray_point(p0, dp, t[lane])))
    flags[r] = interior_four_flags(mc.empty_flat, p0, dp, t, mc.inv_size, mc.empty.shape[2], mc.empty.shape[1],
                                   mc.empty.shape[0])
    flags_scalar[r] = any_empty


def test_four_lanes_are_the_scalar_samples_and_flags():
    shape = (19, 23, 29)
    rng = np.random.default_rng(13)
    data = (rng.normal(size=shape) * rng.choice([1e-6, 1.0, 1e6], size=shape)).astype(np.float32)
    data[rng.random(shape) < 0.05] = -0.0
    data[rng.random(shape) < 0.05] = 0.0
    vol = wv.Volume(data)
    vp = scene_params.volume_params(wp, vol, "cpu", None, None)
    cells = (np.array(shape) + 3) // 4  # macro cells of 4 voxels, (K, J, I)
    empty = (rng.random(cells) < 0.4).astype(np.uint8)
    mc = MacroCellParams()
    mc.empty = wp.array(empty, dtype=wp.uint8, device="cpu")
    mc.empty_flat = mc.empty.reshape((-1,))
    mc.minmax = wp.zeros((1, 1, 1), dtype=wp.vec2, device="cpu")
    mc.size = 4
    mc.inv_size = 0.25
    mc.mode = 0
    top = np.array(shape[::-1], dtype=np.float32) - 1  # (nx, ny, nz) - 1
    m = 4000
    # Four points of a ray inside the grid: the ray through two interior points a, b at t = 0 and 1
    a = rng.uniform(1e-3, 1.0, size=(m, 3)).astype(np.float32) * (top - 1)
    b = rng.uniform(1e-3, 1.0, size=(m, 3)).astype(np.float32) * (top - 1)
    ts = rng.uniform(0.0, 1.0, size=(m, 4)).astype(np.float32)
    lanes = wp.zeros(4 * m, dtype=float, device="cpu")
    scalar = wp.zeros(4 * m, dtype=float, device="cpu")
    flags = wp.zeros(m, dtype=int, device="cpu")
    flags_scalar = wp.zeros(m, dtype=int, device="cpu")
    wp.launch(_four_kernel, dim=m, inputs=[vp, vp.field_flat, mc, wp.array(a, dtype=wp.vec3, device="cpu"),
                                           wp.array(b - a, dtype=wp.vec3, device="cpu"),
                                           wp.array(ts, dtype=wp.vec4, device="cpu"), lanes, scalar, flags,
                                           flags_scalar], device="cpu")
    got, want = lanes.numpy(), scalar.numpy()
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))  # tolerance 0, signs of zero included
    assert np.count_nonzero(want) > 0.9 * want.size
    f, g = flags.numpy(), flags_scalar.numpy()
    assert np.array_equal(f != 0, g != 0)
    assert 0.1 * m < np.count_nonzero(g) < 0.99 * m  # both outcomes occur


def _volume_params(shape=(9, 12, 17)):
    rng = np.random.default_rng(5)
    data = rng.normal(size=shape).astype(np.float32)
    data[0, 0, 0] = -0.0
    vol = wv.Volume(data)
    return vol, scene_params.volume_params(wp, vol, "cpu", None, None)


def test_point_interior_is_its_closed_form_and_sample_interior_is_sample_solid():
    vol, vp = _volume_params()
    n = np.array(vol.data.shape[::-1], dtype=np.float32)  # (nx, ny, nz): index order (i, j, k)
    rng = np.random.default_rng(7)
    pts = [rng.uniform(-0.5, 1.02, size=(400, 3)).astype(np.float32) * (n - 1)]
    edges = []
    for a in range(3):
        top = n[a] - 1
        for v in (0.0, -0.0, 1e-30, np.nextafter(np.float32(0), np.float32(1)), top, np.nextafter(top, np.float32(0)),
                  top - 1, np.float32(np.nan), np.nextafter(top, np.float32(2 * top))):
            q = np.float32(0.5) * (n - 1)
            q[a] = v
            edges.append(q)
    pts = np.concatenate(pts + [np.array(edges, dtype=np.float32)])
    m = len(pts)
    points = wp.array(pts, dtype=wp.vec3, device="cpu")
    inside = wp.zeros(m, dtype=int, device="cpu")
    fast = wp.zeros(m, dtype=float, device="cpu")
    clamped = wp.zeros(m, dtype=float, device="cpu")
    wp.launch(_points_kernel, dim=m, inputs=[vp, vp.field_flat, points, inside, fast, clamped], device="cpu")
    with np.errstate(invalid="ignore"):
        expect = ((pts > 0) & (np.floor(pts) <= n - 2)).all(axis=1)  # closed form (NaN: False)
    got = inside.numpy().astype(bool)
    assert np.array_equal(got, expect)
    assert 100 < got.sum() < m  # both outcomes occur, the edges included
    f, c = fast.numpy()[got], clamped.numpy()[got]
    assert np.array_equal(f.view(np.uint32), c.view(np.uint32))  # bit for bit, signs of zero included


def test_ray_interior_bounds_every_full_midpoint():
    vol, vp = _volume_params((20, 23, 26))
    top = np.array(vol.data.shape[::-1], dtype=np.float32) - 1
    rng = np.random.default_rng(11)
    m = 600
    origins = rng.uniform(-0.3, 1.3, size=(m, 3)).astype(np.float32) * top
    directions = rng.normal(size=(m, 3)).astype(np.float32)
    directions[np.arange(m // 3), rng.integers(0, 3, m // 3)] = 0.0  # parallel to a face
    origins[: m // 6, 0] = 0.0  # in the face x = 0 (grazing)
    origins[m // 6: m // 3, 1] = top[1]  # in the face y = n - 1
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    spans = np.zeros((m, 3), dtype=np.float32)
    for r in range(m):  # the clip of the ray against the box [0, n - 1] (float64 is enough: any t_in <= t_out)
        lo, hi = -1e9, 1e9
        for a in range(3):
            if directions[r, a] != 0:
                t0, t1 = sorted(((0 - origins[r, a]) / directions[r, a], (top[a] - origins[r, a]) / directions[r, a]))
                lo, hi = max(lo, t0), min(hi, t1)
        lo, hi = max(lo, 0.0), max(hi, lo)
        spans[r] = (lo, min(hi, 1e4), rng.choice([0.37, 1.0, 2.5]))
    accepted = wp.zeros(m, dtype=int, device="cpu")
    violations = wp.zeros(m, dtype=int, device="cpu")
    wp.launch(_rays_kernel, dim=m, inputs=[vp, wp.array(origins, dtype=wp.vec3, device="cpu"),
                                           wp.array(directions, dtype=wp.vec3, device="cpu"),
                                           wp.array(spans, dtype=wp.vec3, device="cpu"), accepted, violations],
              device="cpu")
    assert violations.numpy().sum() == 0  # the test at the ends holds at every full midpoint between
    acc = accepted.numpy()
    assert 0.2 * m < acc.sum() < 0.9 * m  # most crossing rays pass, grazing ones do not


def solid_scene(n=28):
    g = np.arange(n, dtype=np.float64)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    field = 0.55 + 0.4 * np.sin(x / 4.0 + 0.3) * np.cos(y / 5.0) * np.sin(z / 3.0 + 1.0)
    vol = wv.Volume(field.astype(np.float32))
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.02), (1.0, 0.4)], range=(0.0, 1.0),
                                           unit_distance=20.0)
    return vol, tf


@pytest.mark.parametrize("voxels", [0.5, 2.0])
def test_interior_path_changes_nothing(voxels, monkeypatch):
    kw = dict(step=voxels, macrocell_size=4)
    monkeypatch.setattr(raycast, "COARSE_STEP_CELLS", WALK_SPLIT)  # 0.5 voxels walk, 2 look up
    for scene in (half_empty_scene, solid_scene):
        vol, tf = scene()
        for cam in cameras(vol):
            monkeypatch.setattr(raycast_composite_kernel, "INTERIOR_PATH", False)
            off = wv.render(vol, tf, cam, threads=1, **kw)
            monkeypatch.setattr(raycast_composite_kernel, "INTERIOR_PATH", True)
            assert off.info["kernel"] == "raycast_composite_kernel"
            assert off.info["cell_march"] == ("walk" if voxels <= 0.5 else "lookup")
            assert off.alpha.max() > 0.3  # material is seen
            for threads in (1, 2):
                img = wv.render(vol, tf, cam, threads=threads, **kw)
                assert np.array_equal(img.rgba, off.rgba), (scene.__name__, voxels, threads)  # tolerance 0
                assert img.info["samples"] == off.info["samples"], (scene.__name__, voxels, threads)
            # Both samplers run the pipelined solid loops: the general kernel (one segment at a time) is
            # the reference, tolerance 0
            monkeypatch.setattr(raycast_route, "COMPOSITE_FAST_PATH", False)
            general = wv.render(vol, tf, cam, threads=1, **kw)
            monkeypatch.setattr(raycast_route, "COMPOSITE_FAST_PATH", True)
            assert general.info["kernel"] == "raycast_kernel"
            assert np.array_equal(general.rgba, img.rgba) and general.info["samples"] == img.info["samples"]


def test_early_termination_inside_a_pipelined_block_changes_nothing(monkeypatch):
    # Opaque material: rays end within a block whose successor was sampled ahead
    vol, _ = solid_scene(24)
    tf = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.3), (1.0, 0.9)], range=(0.0, 1.0),
                                           unit_distance=1.0)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=15, width=24, height=24)
    for voxels in (0.5, 2.0):
        monkeypatch.setattr(raycast_composite_kernel, "INTERIOR_PATH", False)
        off = wv.render(vol, tf, cam, threads=1, step=voxels, macrocell_size=4, early_termination=0.95)
        monkeypatch.setattr(raycast_composite_kernel, "INTERIOR_PATH", True)
        img = wv.render(vol, tf, cam, threads=1, step=voxels, macrocell_size=4, early_termination=0.95)
        monkeypatch.setattr(raycast_route, "COMPOSITE_FAST_PATH", False)
        general = wv.render(vol, tf, cam, threads=1, step=voxels, macrocell_size=4, early_termination=0.95)
        monkeypatch.setattr(raycast_route, "COMPOSITE_FAST_PATH", True)
        assert off.alpha.max() >= 0.95  # rays terminate
        assert np.array_equal(img.rgba, off.rgba) and img.info["samples"] == off.info["samples"], voxels
        assert np.array_equal(general.rgba, off.rgba) and general.info["samples"] == off.info["samples"], voxels
