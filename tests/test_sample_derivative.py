"""``sample_derivative.sample_solid_derivative``: a trilinear sample and its derivative from one load
of the eight corners (the adjoint's sample with the camera's gradient).

- The value is ``sampling.sample_solid`` bit for bit (tolerance 0: the same blends of the same loads;
  the adjoint re-marches the forward pass's rays with it).
- On a trilinear polynomial ``f = sum c_abc i^a j^b k^c`` (``a, b, c`` in {0, 1}), which the trilinear
  interpolant reproduces exactly, ``ds/dp`` is the closed-form derivative: float32 blends of
  differences of values up to ``F = max |f|`` err by a few ulps of ``F``; bound 1e-5 F (about 80 ulps).
- On a random field, against the float64 derivative of the interpolant (numpy, per cell), the same bound.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels import sample_derivative, sampling
from warpvol.renderers import scene_params

wp.set_module_options({"enable_backward": False})


@wp.kernel
def probe_derivative_kernel(vol: sampling.VolumeParams, ps: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec4),
                            plain: wp.array(dtype=float)):
    n = wp.tid()
    out[n] = sample_derivative.sample_solid_derivative(vol, vol.field_flat, ps[n])
    plain[n] = sampling.sample_solid(vol, vol.field_flat, ps[n])


@wp.kernel
def prefetch_scatter_kernel(g: wp.array(dtype=float), field: wp.array(dtype=float), cells: wp.array(dtype=int),
                            guesses: wp.array(dtype=int), fs: wp.array(dtype=wp.vec3), g_s: wp.array(dtype=float),
                            dj: int, dk: int, prefetch: int):
    # one thread scatters every sample in order (so the sums have one order), prefetching a guessed cell first
    for n in range(cells.shape[0]):
        if prefetch != 0:
            sample_derivative.corners_prefetch(field, guesses[n], dj, dk)
            sample_derivative.corners_prefetch(g, guesses[n], dj, dk)
        f = fs[n]
        sample_derivative.corners_scatter(g, cells[n], 1, dj, dk, f[0], f[1], f[2], g_s[n])


def probe(data, ps):
    """``(value, derivative)`` float64 and ``sample_solid`` at the continuous indices ``ps`` (n, 3)."""
    vol = wv.Volume(np.asarray(data, np.float32))
    vp = scene_params.volume_params(wp, vol, "cpu")
    p = wp.array(np.asarray(ps, np.float32), dtype=wp.vec3, device="cpu")
    out = wp.empty(len(ps), dtype=wp.vec4, device="cpu")
    plain = wp.empty(len(ps), dtype=float, device="cpu")
    wp.launch(probe_derivative_kernel, dim=len(ps), device="cpu", inputs=[vp, p, out, plain])
    o = out.numpy()
    return o[:, 0], o[:, 1:].astype(np.float64), plain.numpy()


def points(shape, n, seed):
    """``n`` random continuous indices inside the grid ``(nz, ny, nx)``, with the last face included."""
    hi = np.array(shape[::-1], np.float64) - 1.0
    p = np.random.default_rng(seed).random((n, 3)) * hi
    p[:8] = np.array([[0, 0, 0], hi, [hi[0], 0, 0], [0, hi[1], hi[2]], [0.5, 0.5, 0.5], [hi[0], 1.5, 2.25],
                      [1.0, 2.0, 3.0], [2.5, hi[1], 0.0]])
    return p.astype(np.float32).astype(np.float64)


def test_trilinear_polynomial_closed_form():
    nz, ny, nx = 6, 5, 7
    k, j, i = np.mgrid[0:nz, 0:ny, 0:nx].astype(np.float64)
    c = dict(c0=0.3, ci=0.7, cj=-0.4, ck=0.25, cij=0.05, cik=-0.03, cjk=0.08, cijk=0.011)
    data = (c["c0"] + c["ci"] * i + c["cj"] * j + c["ck"] * k + c["cij"] * i * j + c["cik"] * i * k
            + c["cjk"] * j * k + c["cijk"] * i * j * k)
    ps = points(data.shape, 200, 3)
    s, ds, plain = probe(data, ps)
    pi, pj, pk = ps[:, 0], ps[:, 1], ps[:, 2]
    exact = np.stack([c["ci"] + c["cij"] * pj + c["cik"] * pk + c["cijk"] * pj * pk,
                      c["cj"] + c["cij"] * pi + c["cjk"] * pk + c["cijk"] * pi * pk,
                      c["ck"] + c["cik"] * pi + c["cjk"] * pj + c["cijk"] * pi * pj], axis=1)
    scale = np.abs(data).max()
    assert np.array_equal(s, plain)  # tolerance 0: sample_solid's blends
    err = np.abs(ds - exact).max() / scale
    assert err < 1e-5, err  # measured 5.0e-8


@pytest.mark.parametrize("seed", [0, 1])
def test_random_field_against_float64_interpolant(seed):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((5, 6, 4)).astype(np.float32)
    ps = points(data.shape, 300, 10 + seed)
    s, ds, plain = probe(data, ps)
    f = data.astype(np.float64)
    hi = np.array(data.shape[::-1]) - 2
    i0 = np.minimum(ps.astype(int), hi)  # the last cell for p = n - 1, as sampling.lower_corner
    fr = ps - i0
    ref = np.zeros_like(ds)
    for a in range(2):
        for b in range(2):
            for cc in range(2):
                v = f[i0[:, 2] + cc, i0[:, 1] + b, i0[:, 0] + a]
                wx = fr[:, 0] if a else 1.0 - fr[:, 0]
                wy = fr[:, 1] if b else 1.0 - fr[:, 1]
                wz = fr[:, 2] if cc else 1.0 - fr[:, 2]
                ref[:, 0] += v * (1.0 if a else -1.0) * wy * wz
                ref[:, 1] += v * wx * (1.0 if b else -1.0) * wz
                ref[:, 2] += v * wx * wy * (1.0 if cc else -1.0)
    assert np.array_equal(s, plain)  # tolerance 0
    err = np.abs(ds - ref).max() / np.abs(f).max()
    assert err < 1e-5, err  # measured 1.3e-7 and 1.2e-7 (seeds 0, 1)


def test_corners_prefetch_changes_nothing():
    """``corners_prefetch`` is a cache hint: with it before every ``corners_scatter`` the scattered sums
    equal those without it at tolerance 0, also where the guessed cell lies far off the array
    (negative, past the end by 2^30 voxels, the int extremes: no fault, nothing written)."""
    nz, ny, nx = 5, 6, 7
    dj, dk = nx, nx * ny
    rng = np.random.default_rng(4)
    n = 400
    i, j, k = rng.integers(0, nx - 1, n), rng.integers(0, ny - 1, n), rng.integers(0, nz - 1, n)
    cells = (k * dk + j * dj + i).astype(np.int32)
    guesses = cells + rng.integers(-3 * dk, 3 * dk, n).astype(np.int32)
    guesses[:6] = [-1, -dk - dj - 1, nx * ny * nz, nx * ny * nz + 2**30, -2**31 + 1, 2**31 - 1 - dk - dj]
    fs = rng.random((n, 3)).astype(np.float32)
    g_s = rng.standard_normal(n).astype(np.float32)
    field = wp.array(rng.random(nx * ny * nz).astype(np.float32), dtype=float, device="cpu")
    out = []
    for prefetch in (0, 1):
        g = wp.zeros(nx * ny * nz, dtype=float, device="cpu")
        wp.launch(prefetch_scatter_kernel, dim=1, device="cpu",
                  inputs=[g, field, wp.array(cells, dtype=int, device="cpu"), wp.array(guesses, dtype=int, device="cpu"),
                          wp.array(fs, dtype=wp.vec3, device="cpu"), wp.array(g_s, dtype=float, device="cpu"), dj, dk,
                          prefetch])
        out.append(g.numpy())
    assert np.abs(out[0]).max() > 0
    assert np.array_equal(out[0], out[1])
