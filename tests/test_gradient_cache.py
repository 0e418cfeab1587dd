"""The default ``gradient="central"`` evaluated through the per-volume gradient cache (``renderers.gradient_cache``).

Order of evidence: the cached and the direct evaluation of the central differences against the
stated float32 rounding bound (``gradient_cache.rounding_bound``) at points all over small volumes;
then renders: the cached default is the ``gradient="cached"`` image bit for bit (any thread count),
within a few ulps of the direct one, and the memory budget, ``requires_grad``, nearest
reconstruction and invalid voxels take the direct differences.
"""

import numpy as np
import pytest
import warp as wp

import warpvol as wv
from warpvol.kernels import constants
from warpvol.renderers import gradient_cache, scene_params

from test_gradient_interpolated import probe_gradient_kernel, shaded_scene

wp.set_module_options({"enable_backward": False})


def probe_both(vol, xs):
    """``sampling.gradient`` at world points ``xs``: central directly and through the gradient volume."""
    grads = gradient_cache.gradient_volume(wp, vol, "cpu", 2)
    x = wp.array(np.asarray(xs, np.float32), dtype=wp.vec3, device="cpu")
    out = {}
    for name, g in (("direct", None), ("cached", grads)):
        vp = scene_params.volume_params(wp, vol, "cpu", None, g)
        res = wp.empty(len(xs), dtype=wp.vec3, device="cpu")
        scheme = constants.GRADIENT_CENTRAL if g is None else constants.GRADIENT_CACHED
        wp.launch(probe_gradient_kernel, dim=len(xs), device="cpu",
                  inputs=[vp, x, constants.INTERP_TRILINEAR, scheme, res])
        out[name] = res.numpy().astype(np.float64)
    return out["direct"], out["cached"]


@pytest.mark.parametrize("case", ["unit", "offset", "long"])
def test_cached_and_direct_central_differences_within_the_rounding_bound(case):
    rng = np.random.default_rng(11)
    if case == "unit":  # values in [0, 1], anisotropic
        data, spacing = rng.random((7, 9, 11)), (0.5, 1.0, 2.0)
    elif case == "offset":  # a large mean: the M term (rounding of values near 1000)
        data, spacing = 1000.0 + rng.random((9, 8, 10)), (1.0, 1.2, 0.9)
    else:  # 48 voxels along x: the (n + 1) R term (index rounding at large indices)
        data, spacing = rng.random((5, 6, 48)) * 3.0 - 1.0, (0.7, 1.0, 1.3)
    vol = wv.Volume(data.astype(np.float32), spacing=spacing)
    ext = (np.array(vol.dimensions) - 1) * np.array(vol.spacing)
    xs = np.concatenate([rng.uniform(0.0, 1.0, (3000, 3)) * ext, [[0.0, 0.0, 0.0], ext]])
    direct, cached = probe_both(vol, xs)
    bound = np.array(gradient_cache.rounding_bound(vol))
    diff = np.abs(cached - direct).max(axis=0)
    # The stated bound (module docstring): 2^-19 ((n + 1) R + 2 M) / d_a per axis. Measured / bound
    # (largest axis ratio): unit 4.0e-7 / 5.3e-5 (x), offset 6.5e-5 / 3.8e-3 (x), long 7.2e-6 / 4.1e-4 (x)
    assert np.all(diff <= bound), (diff, bound)
    assert np.any(diff > 0.0)  # the two really are different float32 evaluations


def test_default_central_is_the_cached_image_within_the_budget(monkeypatch):
    vol, tf, cam = shaded_scene()
    one = wv.render(vol, tf, cam, shading=wv.Phong(), threads=1)
    two = wv.render(vol, tf, cam, shading=wv.Phong(), threads=2)
    cached = wv.render(vol, tf, cam, shading=wv.Phong(), gradient="cached")
    assert one.info["gradient_evaluation"] == "cached" and one.info["kernel"] == "raycast_shaded_packed_kernel"
    assert one.info["gradient_cache"]["bytes"] == 16 * vol.data.size
    assert one.info["gradient_cache"]["rounding_bound"] == gradient_cache.rounding_bound(vol)
    assert np.array_equal(one.rgba, two.rgba) and np.array_equal(one.rgba, cached.rgba)  # tolerance 0
    # Over the budget: the six direct samples, as before the cache
    monkeypatch.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 16 * vol.data.size - 1)
    direct = wv.render(vol, tf, cam, shading=wv.Phong())
    assert direct.info["gradient_evaluation"] == "direct" and "gradient_cache" not in direct.info
    # Phong of normals that differ by the rounding bound (~1e-4 of |g| ~ 1 here, measured 1.2e-7 in
    # the pixels): colours <= 1 move by < 1e-5
    diff = np.abs(one.rgba - direct.rgba).max()
    assert 0.0 < diff < 1e-5, diff
    assert one.alpha.max() > 0.3


def test_requires_grad_nearest_and_invalid_voxels_take_the_direct_differences(monkeypatch):
    vol, tf, cam = shaded_scene()
    grad = wv.render(vol, tf, cam, shading=wv.Phong(), requires_grad=True)
    assert grad.info["gradient_evaluation"] == "direct"  # the adjoint differentiates these differences
    monkeypatch.setattr(gradient_cache, "CENTRAL_CACHE_BYTES", 0)
    plain = wv.render(vol, tf, cam, shading=wv.Phong(), tf_table_tolerance=None)
    assert np.array_equal(grad.rgba, plain.rgba)  # the forward image the gradients belong to
    monkeypatch.undo()
    near = wv.render(vol, tf, cam, shading=wv.Phong(), interpolation="nearest")
    assert near.info["gradient_evaluation"] == "direct"
    data = vol.data.copy()
    data[:, :, :4] = np.nan
    holed = wv.render(wv.Volume(data, spacing=vol.spacing), tf, cam, shading=wv.Phong())
    assert holed.info["gradient_evaluation"] == "direct"
    assert "gradient_evaluation" not in wv.render(vol, tf, cam).info  # no gradients taken
