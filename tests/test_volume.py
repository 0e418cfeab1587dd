"""Volume: validation, geometry, dtypes, invalid voxels and immutability."""

import numpy as np
import pytest

import warpvol as wv


# --- validation --------------------------------------------------------------------------------

@pytest.mark.parametrize("data, exc, pattern", [
    (np.zeros((4, 5)), ValueError, r"3-D .*shape \(4, 5\)"),
    (np.zeros((2, 3, 4, 2)), ValueError, r"3-D .*shape \(2, 3, 4, 2\)"),
    (np.zeros((1, 3, 4)), ValueError, r"at least 2 samples along every axis, got shape \(1, 3, 4\)"),
    (np.zeros((3, 3, 1)), ValueError, r"at least 2 samples .*\(3, 3, 1\)"),
    (np.zeros((2, 2, 2), complex), TypeError, "real"),
    (np.full((2, 2, 2), None, dtype=object), TypeError, "real-valued array, got dtype object"),
    (np.full((2, 2, 2), "a"), TypeError, "real-valued array"),
])
def test_bad_data(data, exc, pattern):
    with pytest.raises(exc, match=pattern):
        wv.Volume(data)


@pytest.mark.parametrize("kw, exc, pattern", [
    (dict(spacing=(1, 0, 1)), ValueError, r"spacing must be > 0"),
    (dict(spacing=(1, -2, 1)), ValueError, r"spacing must be > 0"),
    (dict(spacing=(1, 1)), ValueError, r"spacing must have 3 components"),
    (dict(spacing=(1, np.inf, 1)), ValueError, r"spacing must be finite"),
    (dict(origin=(0, np.nan, 0)), ValueError, r"origin must be finite"),
    (dict(origin="abc"), TypeError, r"origin must be a sequence of 3 real numbers"),
    (dict(name=3), TypeError, r"name must be a string"),
])
def test_bad_geometry(kw, exc, pattern):
    with pytest.raises(exc, match=pattern):
        wv.Volume(np.zeros((2, 2, 2)), **kw)


def test_volume_of_volume_is_refused():
    vol = wv.Volume(np.zeros((2, 2, 2)))
    with pytest.raises(TypeError, match="already a Volume"):
        wv.Volume(vol)


# --- geometry ----------------------------------------------------------------------------------

def test_bounds_center_dimensions():
    vol = wv.Volume(np.zeros((4, 5, 6)), spacing=(0.5, 2.0, 3.0), origin=(1.0, -1.0, 2.0))
    assert vol.shape == (4, 5, 6) and vol.dimensions == (6, 5, 4)
    # hand-computed: hi = origin + (n - 1) * spacing with (nx, ny, nz) = (6, 5, 4); dyadic values: exact
    assert np.array_equal(vol.bounds, [[1.0, -1.0, 2.0], [3.5, 7.0, 11.0]])
    assert np.array_equal(vol.center, [2.25, 3.0, 6.5])
    assert vol.diagonal == pytest.approx(np.sqrt(2.5**2 + 8.0**2 + 9.0**2), rel=1e-15)


def test_index_world_are_inverse():
    vol = wv.Volume(np.zeros((4, 5, 6)), spacing=(0.1, 1 / 3, 2.9), origin=(-12.5, 1 / 7, 100.1))
    ijk = np.array([[0, 0, 0], [5, 4, 3], [2.5, 1.25, 0.75]])
    w = vol.index_to_world(ijk)
    np.testing.assert_allclose(w[1], vol.bounds[1], rtol=0, atol=1e-12)  # last voxel = upper corner
    np.testing.assert_allclose(w[0], vol.origin, atol=0)  # exact
    np.testing.assert_allclose(vol.world_to_index(w), ijk, rtol=0, atol=1e-12)  # float64 round trip


# --- dtypes ------------------------------------------------------------------------------------

@pytest.mark.parametrize("dtype", [np.bool_, np.uint8, np.int16, np.uint16, np.int32, np.float32, np.float64])
def test_real_dtypes_accepted(dtype):
    rng = np.random.default_rng(0)
    arr = (rng.random((3, 4, 5)) * 200).astype(dtype)
    vol = wv.Volume(arr)
    assert vol.data.dtype == np.dtype(dtype)  # kept as given
    assert np.array_equal(vol.data, arr)
    f = vol.as_float32()
    assert f.dtype == np.float32 and f.flags.c_contiguous
    assert np.array_equal(f, arr.astype(np.float32))  # these values fit float32 exactly (ints < 2^24)
    assert not vol.has_invalid
    lo, hi = vol.scalar_range
    assert (lo, hi) == (float(arr.min()), float(arr.max()))  # exact


def test_fortran_and_views_are_copied_to_c_order():
    arr = np.asfortranarray(np.arange(24, dtype=np.float64).reshape(2, 3, 4))
    vol = wv.Volume(arr[:, ::-1])
    assert vol.data.flags.c_contiguous
    assert np.array_equal(vol.data, arr[:, ::-1])  # same samples: exact


# --- invalid voxels ----------------------------------------------------------------------------

def test_nan_and_inf_are_no_material():
    arr = np.arange(2 * 3 * 4, dtype=np.float64).reshape(2, 3, 4)
    arr[0, 0, 0] = np.nan
    arr[1, 2, 3] = np.inf  # would otherwise be the maximum
    arr[1, 0, 0] = -np.inf
    vol = wv.Volume(arr)
    assert vol.has_invalid
    mask = vol.finite_mask
    assert mask.sum() == arr.size - 3
    assert not mask[0, 0, 0] and not mask[1, 2, 3] and not mask[1, 0, 0]
    f = vol.as_float32()
    assert f[0, 0, 0] == 0.0 and f[1, 2, 3] == 0.0 and f[1, 0, 0] == 0.0  # replaced by 0: exact
    assert np.all(np.isfinite(f))
    assert np.array_equal(f[mask], arr[mask].astype(np.float32))  # the rest untouched
    assert vol.scalar_range == (1.0, 22.0)  # min/max over finite voxels: exact
    assert np.isnan(vol.data[0, 0, 0])  # the original data keep the NaN


def test_all_invalid_volume():
    vol = wv.Volume(np.full((2, 2, 2), np.nan))
    assert vol.has_invalid and not vol.finite_mask.any()
    assert vol.scalar_range == (0.0, 0.0)  # documented fallback
    assert np.array_equal(vol.as_float32(), np.zeros((2, 2, 2), np.float32))


def test_float32_overflow_is_reported():
    vol = wv.Volume(np.full((2, 2, 2), 1e300))
    with pytest.raises(ValueError, match="float32"):
        vol.as_float32()


# --- immutability ------------------------------------------------------------------------------

def test_data_is_read_only_and_copied():
    arr = np.zeros((2, 3, 4))
    vol = wv.Volume(arr)
    with pytest.raises(ValueError, match="read-only"):
        vol.data[0, 0, 0] = 1.0
    arr[0, 0, 0] = 5.0
    assert vol.data[0, 0, 0] == 0.0  # the caller's array was copied
    for derived in (vol.as_float32(), vol.finite_mask):
        with pytest.raises(ValueError, match="read-only"):
            derived[0, 0, 0] = 0
    assert vol.as_float32() is vol.as_float32()  # cached


def test_repr_is_plain():
    vol = wv.Volume(np.zeros((2, 3, 4), np.uint8), spacing=(1, 2, 3), name="v")
    text = repr(vol)
    assert "nz=2, ny=3, nx=4" in text and "uint8" in text and "spacing=(1.0, 2.0, 3.0)" in text
    assert "'v'" in text
