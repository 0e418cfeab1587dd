"""Property-based tests (hypothesis) over random small volumes, transfer functions and cameras.

For every method and every model it supports, orthographic and perspective:
- the output is finite and ``0 <= alpha <= 1`` (``img.scalar`` NaN only where nothing was hit);
- emission-absorption with colours <= 1 has premultiplied colour <= alpha (the "over" operator
  never adds more colour than coverage);
- MIP >= MinIP wherever both see material;
- no exception other than the documented ``ValueError`` for a perspective eye the method cannot
  handle (shear-warp and splatting need the eye outside the volume);
- one thread and 2 to 4 give the same image bit for bit, and the same ``samples``;
- ``img.backward``'s gradients are finite and exactly linear in the weights.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import warpvol as wv

METHODS = ("raycast", "slicing2d", "slicing3d", "shearwarp", "splatting")
RAYCAST_MODELS = ("emission_absorption", "absorption", "emission", "scattering", "mip", "minip", "average",
                  "isosurface")
OTHER_MODELS = ("emission_absorption", "absorption", "mip", "minip")
# Messages of the documented refusals for random cameras
DOCUMENTED = ("eye", "kernel radii", "base plane")
SETTINGS = settings(max_examples=30, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def scenes(draw):
    shape = tuple(draw(st.integers(2, 7)) for _ in range(3))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    data = rng.uniform(-1.0, 2.0, shape).astype(np.float32)
    invalid = draw(st.sampled_from(["none", "nan", "inf"]))
    if invalid != "none":
        mask = rng.random(shape) < 0.2
        data[mask] = np.nan if invalid == "nan" else np.inf
    spacing = tuple(draw(st.floats(0.3, 3.0)) for _ in range(3))
    origin = tuple(draw(st.floats(-50.0, 50.0)) for _ in range(3))
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    n = draw(st.integers(1, 5))
    xs = np.sort(rng.uniform(-1.5, 2.5, n))
    rgba = rng.uniform(0.0, 1.0, (n, 4))
    if draw(st.booleans()):
        rgba[rng.random(n) < 0.3, 3] = 1.0  # opaque points
    tf = wv.TransferFunction(np.column_stack([xs, rgba]), unit_distance=draw(st.floats(0.05, 20.0)))
    cam = wv.Camera.orbit(vol, azimuth=draw(st.floats(0.0, 360.0)), elevation=draw(st.floats(-85.0, 85.0)),
                          width=draw(st.integers(3, 10)), height=draw(st.integers(3, 10)),
                          parallel_projection=draw(st.booleans()), zoom=draw(st.floats(0.5, 4.0)),
                          view_angle=draw(st.floats(10.0, 90.0)))
    return vol, tf, cam, float(rng.uniform(-1.0, 2.0))


def render_or_documented(vol, tf, cam, method, **options):
    """The image, or None for a documented refusal of this camera."""
    try:
        return wv.render(vol, tf, cam, method=method, **options)
    except ValueError as exc:
        if any(word in str(exc) for word in DOCUMENTED):
            return None
        raise


def check_image(img, model):
    assert np.all(np.isfinite(img.rgba))
    assert img.alpha.min() >= 0.0 and img.alpha.max() <= 1.0 + 1e-6
    if model in ("mip", "minip", "average"):
        hit = np.isfinite(img.scalar)
        assert np.all(img.rgba[~hit] == 0)
    if model == "emission_absorption":
        assert np.all(img.color <= img.alpha[..., None] + 1e-5)


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(scene=scenes(), model_index=st.integers(0, 7))
def test_random_scenes_give_valid_images(method, scene, model_index):
    vol, tf, cam, level = scene
    models = RAYCAST_MODELS if method == "raycast" else OTHER_MODELS
    model = models[model_index % len(models)]
    options = {"model": model}
    if model == "isosurface":
        options["level"] = level
    img = render_or_documented(vol, tf, cam, method, **options)
    if img is None:
        return
    check_image(img, model)
    if model == "isosurface":
        hit = np.isfinite(img.depth)
        assert np.all(img.alpha[hit] == 1.0) and np.all(img.alpha[~hit] == 0.0)
        assert np.all(img.depth[hit] >= 0.0)


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(scene=scenes())
def test_mip_is_never_below_minip(method, scene):
    vol, tf, cam, _ = scene
    hi = render_or_documented(vol, tf, cam, method, model="mip")
    lo = render_or_documented(vol, tf, cam, method, model="minip")
    if hi is None or lo is None:
        return
    both = np.isfinite(hi.scalar) & np.isfinite(lo.scalar)
    assert np.all(hi.scalar[both] >= lo.scalar[both] - 1e-6)
    # both see material on the same pixels (same rays, same samples)
    assert np.array_equal(np.isfinite(hi.scalar), np.isfinite(lo.scalar))


GRAD_MODELS = ("emission_absorption", "absorption", "emission")


@SETTINGS
@given(scene=scenes(), model_index=st.integers(0, 2), shaded=st.booleans(), nearest=st.booleans(),
       weight_seed=st.integers(0, 2**31 - 1))
def test_random_scenes_give_finite_gradients_linear_in_the_weights(scene, model_index, shaded, nearest,
                                                                   weight_seed):
    """``img.backward`` on random scenes: every gradient finite, and exactly linear in the weights.

    ``L = sum(w * rgba)`` is linear in ``w`` and the adjoint carries ``w`` through products and sums
    only, so doubling ``w`` doubles every intermediate exactly (a power of two): the gradients of
    ``2 w`` must equal twice those of ``w`` bit for bit (tolerance 0), and ``w = 0`` gives exactly 0.
    """
    vol, tf, cam, _ = scene
    model = GRAD_MODELS[model_index]
    options = dict(model=model, requires_grad=True, interpolation="nearest" if nearest else "trilinear")
    if shaded and model == "emission_absorption":
        options["shading"] = wv.Phong()
    weights = np.random.default_rng(weight_seed).uniform(-1.0, 1.0, (cam.height, cam.width, 4)).astype(np.float32)
    grads = []
    for scale in (1.0, 2.0, 0.0):
        img = wv.render(vol, tf, cam, method="raycast", **options)
        grads.append(img.backward(np.float32(scale) * weights))
    one, two, zero = grads
    for name in ("tf", "tf_positions", "volume", "camera"):
        a, b, z = getattr(one, name), getattr(two, name), getattr(zero, name)
        if a is None:
            assert b is None and z is None and name == "camera" and nearest  # dL/d eye needs trilinear
            continue
        assert np.all(np.isfinite(a)), name
        np.testing.assert_array_equal(b, 2 * a, err_msg=name)  # tolerance 0
        assert not np.any(z), name  # exactly 0


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(scene=scenes(), model_index=st.integers(0, 7), threads=st.integers(2, 4),
       termination=st.sampled_from([None, 0.5, 0.95]), width=st.integers(24, 80))
def test_random_scenes_are_bit_identical_for_any_thread_count(method, scene, model_index, threads, termination,
                                                              width):
    """One thread against 2 to 4 on random scenes, models and early termination: the same image bit
    for bit (``rgba``, ``scalar``, ``depth``; tolerance 0) and the same ``samples``. Images of 24 to 80
    pixels a side give every method several tiles (bands, slabs or rows) to split."""
    vol, tf, cam, level = scene
    cam = cam.replace(width=width, height=width + 7)
    models = RAYCAST_MODELS if method == "raycast" else OTHER_MODELS
    model = models[model_index % len(models)]
    options = {"model": model}
    if model == "isosurface":
        options["level"] = level
    if termination is not None and model in ("emission_absorption", "absorption", "scattering"):
        options["early_termination"] = termination
        if method in ("slicing2d", "slicing3d", "splatting"):  # their default blends back to front
            options["compositing"] = "front_to_back"
    one = render_or_documented(vol, tf, cam, method, threads=1, **options)
    if one is None:
        return
    many = wv.render(vol, tf, cam, method=method, threads=threads, **options)
    for name in ("rgba", "scalar", "depth"):
        a, b = getattr(one, name, None), getattr(many, name, None)
        if a is not None:
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert one.info.get("samples") == many.info.get("samples")
