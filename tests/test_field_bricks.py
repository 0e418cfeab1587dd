"""The bricked field of the composite kernel's solid loops (``kernels.brick_fetch``,
``renderers.field_bricks``).

- The build kernel writes the layout of the module docstring: equal bit for bit (uint32 views,
  tolerance 0: a copy) to a numpy gather of the same voxels, on an odd-sized 13 x 17 x 11 field with
  NaN, -0.0 and infinite voxels, at threads 1 and 3 (tiles of brick slices).
- At every cell, the last one of each axis included, each of the eight corners read through
  ``brick_corner`` is the voxel the C-order field holds there, bit for bit (8 x 1920 loads);
  ``trilinear_bricked`` equals ``trilinear_at`` on the plain field and ``sample_solid_bricked``
  / ``sample_interior_bricked`` equal ``sample_solid`` / ``sample_interior`` at the cell corners,
  the far faces ``p = n - 1`` and random points (tolerance 0: the same floats in the same blends,
  NaN payloads included).
- Renders: the composite kernel's image and ``info["samples"]`` equal the general kernel's
  (tolerance 0) at threads 1 and 2, walking and looking up, and without bricks (no memory for them:
  the solid loops off) as well.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels.brick_fetch import (BrickParams, brick_corner, sample_interior_bricked, sample_solid_bricked,
                                         trilinear_bricked)
from warpvol.kernels.sampling import VolumeParams, sample_solid, trilinear_at
from warpvol.kernels.sampling_interior import point_interior, sample_interior
from warpvol.renderers import field_bricks, raycast, scene_params

wp.set_module_options({"enable_backward": False})

SHAPE = (11, 17, 13)  # (nz, ny, nx): 13 x 17 x 11, no axis a multiple of 8 cells


@wp.kernel
def _corners_kernel(f: wp.array(dtype=float), bricks: wp.array(dtype=float), bp: BrickParams, nx: int, ny: int,
                    plain: wp.array(dtype=float), bricked: wp.array(dtype=float)):
    k0, j0, i0 = wp.tid()
    cell = (k0 * (ny - 1) + j0) * (nx - 1) + i0
    b = brick_corner(bp, i0, j0, k0)
    a = (k0 * ny + j0) * nx + i0
    for c in range(8):
        di = c % 2
        dj = (c // 2) % 2
        dk = c // 4
        plain[cell * 8 + c] = f[a + dk * nx * ny + dj * nx + di]
        bricked[cell * 8 + c] = bricks[b + dk * 81 + dj * 9 + di]


@wp.kernel
def _blend_kernel(vol: VolumeParams, f: wp.array(dtype=float), bricks: wp.array(dtype=float), bp: BrickParams,
                  points: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    # Per point: trilinear_at / trilinear_bricked at its cell, sample_solid / _bricked, sample_interior / _bricked
    q = wp.tid()
    p = points[q]
    i0 = wp.min(int(p[0]), int(vol.max_index[0]) - 1)
    j0 = wp.min(int(p[1]), int(vol.max_index[1]) - 1)
    k0 = wp.min(int(p[2]), int(vol.max_index[2]) - 1)
    dj = vol.row_stride
    dk = vol.slice_stride
    fx = p[0] - float(i0)
    fy = p[1] - float(j0)
    fz = p[2] - float(k0)
    out[6 * q + 0] = trilinear_at(f, k0 * dk + j0 * dj + i0, dj, dk, fx, fy, fz)
    out[6 * q + 1] = trilinear_bricked(bricks, bp, i0, j0, k0, fx, fy, fz)
    out[6 * q + 2] = sample_solid(vol, f, p)
    out[6 * q + 3] = sample_solid_bricked(vol, bricks, bp, p)
    out[6 * q + 4] = 0.0
    out[6 * q + 5] = 0.0
    if point_interior(vol, p):
        out[6 * q + 4] = sample_interior(f, p, dj, dk)
        out[6 * q + 5] = sample_interior_bricked(bricks, bp, p)


def _raw_field():
    """A float32 field with NaN, -0.0 and infinite voxels (on the far faces too), as the kernels see it."""
    rng = np.random.default_rng(16)
    data = rng.normal(size=SHAPE).astype(np.float32)
    data[rng.random(SHAPE) < 0.05] = np.nan
    data[-1, -1, -1] = np.nan
    data[0, 0, 0] = -0.0
    data[-1, 3, -1] = np.inf
    data[2, -1, 5] = -np.inf
    return data


def _bricks_of(data, threads):
    """The build kernel run on ``data`` directly (``bricked_field`` takes a Volume, whose field has no NaN)."""
    vol = wv.Volume(np.nan_to_num(data))  # its field's shape; the raw data replaces the field below
    field = wp.array(data, dtype=float, device="cpu")
    vol._derived[("warp", "cpu")] = dict(scene_params._volume_arrays(wp, vol, "cpu"), field=field,
                                         field_flat=field.reshape((-1,)))
    bricks, bp = field_bricks.bricked_field(wp, vol, "cpu", threads)
    return vol, field, bricks, bp


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@pytest.mark.parametrize("threads", [1, 3])
def test_build_is_the_layout_bit_for_bit(threads):
    data = _raw_field()
    _, _, bricks, bp = _bricks_of(data, threads)
    ref = field_bricks.plain_bricks(data, SHAPE)
    # (nb_z, nb_y, nb_x) = (2, 2, 2) bricks of 9^3 voxels: 5832 floats, 1.42... times 8 * 729 / 2431
    assert ref.size == field_bricks.brick_bytes(SHAPE) // 4 == 8 * 729
    assert (bp.by, bp.bz) == (729 * 2, 729 * 4)
    assert np.array_equal(_bits(bricks.numpy()), _bits(ref))  # a copy: tolerance 0


def test_every_corner_and_blend_is_the_plain_fetch_bit_for_bit():
    data = _raw_field()
    vol, field, bricks, bp = _bricks_of(data, 2)
    nz, ny, nx = SHAPE
    cells = (nz - 1) * (ny - 1) * (nx - 1)
    plain = wp.empty(8 * cells, dtype=float, device="cpu")
    bricked = wp.empty(8 * cells, dtype=float, device="cpu")
    wp.launch(_corners_kernel, dim=(nz - 1, ny - 1, nx - 1),
              inputs=[field.reshape((-1,)), bricks, bp, nx, ny, plain, bricked], device="cpu")
    assert np.array_equal(_bits(plain.numpy()), _bits(bricked.numpy()))  # every corner of every cell
    assert np.array_equal(_bits(plain.numpy()), _bits(data[np.arange(nz - 1)[:, None, None, None]
                                                            + np.array([0, 0, 0, 0, 1, 1, 1, 1]),
                                                            np.arange(ny - 1)[None, :, None, None]
                                                            + np.array([0, 0, 1, 1, 0, 0, 1, 1]),
                                                            np.arange(nx - 1)[None, None, :, None]
                                                            + np.array([0, 1, 0, 1, 0, 1, 0, 1])].reshape(-1)))
    # Points: every voxel (the far faces p = n - 1, fraction 1), cell centres, random points
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(3)
    pts = np.concatenate([g, g[: len(g) // 2] + 0.5, rng.random((500, 3)) * (np.array([nx, ny, nz]) - 1)])
    pts = np.minimum(pts, np.array([nx, ny, nz]) - 1).astype(np.float32)
    vp = scene_params.volume_params(wp, vol, "cpu")
    out = wp.empty(6 * len(pts), dtype=float, device="cpu")
    wp.launch(_blend_kernel, dim=len(pts), inputs=[vp, field.reshape((-1,)), bricks, bp,
                                                   wp.array(pts, dtype=wp.vec3, device="cpu"), out], device="cpu")
    r = _bits(out.numpy()).reshape(-1, 3, 2)
    assert np.array_equal(r[..., 0], r[..., 1])  # tolerance 0: the same eight floats, the same blends
    assert np.isnan(out.numpy()).sum() > 100  # the NaN voxels reach the samples (so their bits were compared)


def _scene(n=24):
    x = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    z, y, xx = np.meshgrid(x, x, x, indexing="ij")
    data = np.exp(-3.0 * (xx ** 2 + y ** 2 + z ** 2)) + 0.1 * np.sin(5.0 * xx + 3.0 * y)
    data[:, :, : n // 3] = float(data.min())  # a run of empty cells
    vol = wv.Volume(data.astype(np.float32), spacing=(1.0, 0.9, 1.1))
    lo, hi = float(data.min()), float(data.max())
    tf = wv.TransferFunction.from_colormap("viridis", opacity=((lo, 0.0), (hi, 0.8)), range=(lo, hi))
    return vol, tf, wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=40, height=36)


@pytest.mark.parametrize("step_voxels", [0.7, 3.0])  # walking the cells; looking them up
def test_renders_equal_the_general_kernel(monkeypatch, step_voxels):
    vol, tf, cam = _scene()
    opt = dict(method="raycast", step=step_voxels * 0.9)
    one = wv.render(vol, tf, cam, threads=1, **opt)
    two = wv.render(vol, tf, cam, threads=2, **opt)
    assert one.info["kernel"].startswith("raycast_composite_kernel")
    assert one.info["cell_march"] == ("walk" if step_voxels < 1 else "lookup")
    monkeypatch.setattr(raycast, "COMPOSITE_FAST_PATH", False)
    general = wv.render(vol, tf, cam, threads=1, **opt)
    monkeypatch.setattr(raycast, "COMPOSITE_FAST_PATH", True)
    fresh = wv.Volume(vol.data, spacing=vol.spacing)  # no bricks: no memory for them
    monkeypatch.setattr(field_bricks, "_room", lambda: 1024)
    plain = wv.render(fresh, tf, cam, threads=2, **opt)
    assert ("field_bricks", "cpu") not in fresh._derived
    assert one.info["samples"] > 1000
    for img in (two, general, plain):
        assert np.array_equal(one.rgba, img.rgba)  # tolerance 0: the same samples in the same order
        assert img.info["samples"] == one.info["samples"]
