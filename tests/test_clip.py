"""Clipping planes, the crop box and jitter (issue 15) against closed forms and against ray casting.

Ray casting cuts each ray exactly at the planes and the crop box, so a homogeneous slab gives
``1 - exp(-kappa L)`` with ``L`` the clipped chord (numpy float64 below) for any step and any jitter.
The object-order methods clip at their sample positions; they are compared with clipped ray casting
at a tolerance set by their measured error on the same scene unclipped.
"""

import numpy as np
import pytest

import warpvol as wv

KAPPA_A = 0.3
COLOR = np.array([1.0, 0.5, 0.25])
PLANE = ((5.5, 6.0, 7.0), (1.0, 0.6, -0.45))  # oblique to every axis
CROP = ((1.5, -10.0, 2.0), (20.0, 11.3, 12.5))


def homogeneous(shape=(12, 14, 16)):
    return wv.Volume(np.ones(shape, np.float32), spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0))


def flat_tf(a=KAPPA_A):
    return wv.TransferFunction([(0.0, *COLOR, a), (2.0, *COLOR, a)])


def clipped_chords(vol, cam, planes=(), crop=None):
    """Exact length of every pixel ray inside box of voxel centres, crop box and half-spaces (float64)."""
    o, d = cam.rays()
    lo, hi = vol.bounds
    if crop is not None:
        lo, hi = np.maximum(lo, crop[0]), np.minimum(hi, crop[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    t_in = np.maximum(np.nanmax(np.minimum(t1, t2), axis=-1), 0.0)
    t_out = np.nanmin(np.maximum(t1, t2), axis=-1)
    for point, normal in planes:
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        dn = d @ n
        dist = (o - np.asarray(point, float)) @ n
        t = -dist / dn
        t_in = np.where(dn > 0, np.maximum(t_in, t), t_in)
        t_out = np.where(dn < 0, np.minimum(t_out, t), t_out)
    return np.clip(t_out - t_in, 0.0, None)


def oblique_camera(vol, parallel=True, size=24):
    return wv.Camera.orbit(vol, azimuth=31.0, elevation=17.0, width=size, height=size, parallel_projection=parallel)


@pytest.mark.parametrize("step", [0.37, 1.0, 2.3])
@pytest.mark.parametrize("parallel", [True, False])
def test_oblique_plane_and_crop_closed_form_any_step(step, parallel):
    vol, tf = homogeneous(), flat_tf()
    cam = oblique_camera(vol, parallel)
    img = wv.render(vol, tf, cam, step=step, early_termination=None, clip_planes=[PLANE], crop=CROP)
    L = clipped_chords(vol, cam, [PLANE], CROP)
    full = clipped_chords(vol, cam)
    alpha = 1 - (1 - KAPPA_A) ** L
    # float32 plane crossings ~40 units from the eye (t to ~1e-5, kappa = 0.36) and float32
    # accumulation over <= 60 segments: 1e-5 absolute
    np.testing.assert_allclose(img.alpha, alpha, atol=1e-5)
    np.testing.assert_allclose(img.color, COLOR * alpha[..., None], atol=1e-5)
    assert ((L > 0) & (L < full - 1.0)).sum() > 100  # the plane and the crop really cut many rays


@pytest.fixture
def general_kernel(monkeypatch):
    """Route every render to the general ``raycast_kernel``."""
    from warpvol.renderers import raycast_route
    monkeypatch.setattr(raycast_route, "COMPOSITE_FAST_PATH", False)


@pytest.mark.parametrize("seed", [None, 0, 12345])
def test_general_kernel_and_jitter_keep_the_closed_form(general_kernel, seed):
    vol, tf = homogeneous(), flat_tf()
    cam = oblique_camera(vol, parallel=False)
    img = wv.render(vol, tf, cam, step=1.7, early_termination=None, clip_planes=[PLANE], crop=CROP, jitter=seed)
    assert img.info["kernel"].startswith("raycast_kernel")
    alpha = 1 - (1 - KAPPA_A) ** clipped_chords(vol, cam, [PLANE], CROP)
    np.testing.assert_allclose(img.alpha, alpha, atol=1e-5)  # as in the fast kernel's test above


@pytest.mark.parametrize("seed", [0, 7, 2**31 - 1])
def test_jitter_keeps_the_closed_form_any_seed(seed):
    vol, tf = homogeneous(), flat_tf()
    cam = oblique_camera(vol, parallel=True)
    img = wv.render(vol, tf, cam, step=2.3, early_termination=None, jitter=seed)
    assert img.info["jitter_seed"] == seed and img.info["options"]["jitter"] == seed
    alpha = 1 - (1 - KAPPA_A) ** clipped_chords(vol, cam)
    # exact opacity correction on the shifted grid: float32 set-up and accumulation, 1e-5 absolute
    np.testing.assert_allclose(img.alpha, alpha, atol=1e-5)


def test_jitter_offsets_spread_over_unit_interval():
    from warpvol.renderers.raycast import jitter_offsets
    u = jitter_offsets(3, 48, 48).astype(np.float64)
    assert u.min() >= 0.0 and u.max() < 1.0
    # 2304 uniform fractions: the mean has standard deviation 1/sqrt(12 * 2304) = 0.006, so +- 0.05
    # is 8 sigma; each quarter of [0, 1) holds 576 +- 21 of them, so 576 +- 100 is 4.8 sigma
    assert abs(u.mean() - 0.5) < 0.05
    counts = np.histogram(u, bins=4, range=(0.0, 1.0))[0]
    assert np.all(np.abs(counts - 576) < 100)
    assert not np.array_equal(u, jitter_offsets(4, 48, 48))


def wood():
    """Concentric rings around the z axis: at a coarse step they alias into wood grain."""
    z, y, x = np.mgrid[0:32, 0:32, 0:32].astype(np.float32)
    r = np.hypot(x - 15.5, y - 15.5)
    return wv.Volume(0.5 + 0.5 * np.sin(r * 1.3 + 0.1 * z), spacing=(1.0, 1.0, 1.0))


def wood_tf():
    return wv.TransferFunction([(0.0, 0.2, 0.1, 0.0, 0.0), (0.6, 0.9, 0.6, 0.3, 0.05), (1.0, 1.0, 0.9, 0.7, 0.4)])


@pytest.mark.parametrize("model", ["emission_absorption", "scattering", "isosurface"])
def test_clip_and_jitter_bit_identical_for_any_thread_count(model):
    vol, tf = wood(), wood_tf()
    cam = wv.Camera.orbit(vol, azimuth=20.0, elevation=30.0, width=24, height=24)
    kw = dict(model=model, step=1.3, clip_planes=[((15.0, 15.0, 15.0), (0.3, -1.0, 0.2))], crop=((2, 2, 2), (29, 29, 25)),
              jitter=5, **({"level": 0.7} if model == "isosurface" else {}))
    one = wv.render(vol, tf, cam, threads=1, **kw)
    two = wv.render(vol, tf, cam, threads=2, **kw)
    np.testing.assert_array_equal(one.rgba, two.rgba)
    other = wv.render(vol, tf, cam, threads=2, **dict(kw, jitter=6))
    if model == "isosurface":
        # the bisection refines the hit to step / 2^12 = 3.2e-4 on either grid: depths agree to 2 brackets
        both = np.isfinite(one.depth) & np.isfinite(other.depth)
        assert both.sum() > 100
        assert 0.0 < np.abs(one.depth[both] - other.depth[both]).max() < 6.4e-4
    else:
        # different seeds move the samples of an inhomogeneous scene: far more than rounding apart
        assert np.abs(other.rgba - two.rgba).max() > 1e-3


# --- object-order methods: clipped at their sample positions ------------------------------------------
def blob_scene():
    z, y, x = np.mgrid[0:32, 0:32, 0:32].astype(np.float32)
    r = np.sqrt((x - 15.5) ** 2 + (y - 15.5) ** 2 + (z - 15.5) ** 2)
    vol = wv.Volume(np.clip(1.2 - r / 14, 0, 1).astype(np.float32), spacing=(1.0, 1.0, 1.0))
    tf = wv.TransferFunction([(0.0, 0.9, 0.5, 0.2, 0.0), (1.0, 0.3, 0.6, 1.0, 0.25)])
    cam = wv.Camera.orbit(vol, azimuth=25.0, elevation=15.0, width=32, height=32, parallel_projection=True)
    return vol, tf, cam


# A plane about face-on to the view (|d . n| >= 0.98) through the centre, and a crop along y (the axis
# closest to the view, |d_y| = 0.875): the cuts remove half of the blob
BLOB_PLANE = ((15.5, 15.5, 15.5), (0.51151059, -0.77672682, 0.36749471))
BLOB_CROP = ((-5.0, 5.5, -5.0), (40.0, 26.0, 40.0))


def blob_clip(delta=0.0):
    """The cuts moved outward by ``delta`` (world units): delta > 0 keeps more material."""
    point = tuple(np.array(BLOB_PLANE[0]) - delta * np.array(BLOB_PLANE[1]))
    return dict(clip_planes=[(point, BLOB_PLANE[1])],
                crop=(tuple(np.array(BLOB_CROP[0]) - delta), tuple(np.array(BLOB_CROP[1]) + delta)))


@pytest.fixture(scope="module")
def blob_references():
    vol, tf, cam = blob_scene()
    ref = lambda **kw: wv.render(vol, tf, cam, step=0.125, early_termination=None, **kw).alpha
    return {"full": ref(), **{w: (ref(**blob_clip(-w)), ref(**blob_clip(w))) for w in (1.0, 2.0)}}


# Cut resolution w of each method, in voxels: a slice / slice-plane sample stands for a slab one spacing
# (slicing3d: one step = 1 voxel here) thick; a shear-warp sample one slice, resolved further by the
# warp; a splat reaches its kernel radius R = 2 past its centre
CUT_RESOLUTION = {"slicing2d": 1.0, "slicing3d": 1.0, "shearwarp": 1.0, "splatting": 2.0}


@pytest.mark.parametrize("method", sorted(CUT_RESOLUTION))
def test_object_order_methods_clip_at_their_samples(method, blob_references):
    vol, tf, cam = blob_scene()
    w = CUT_RESOLUTION[method]
    # The method's own error on the unclipped scene, against converged ray casting (measured: slicing2d
    # 0.009, slicing3d 0.007, shearwarp 0.021, splatting 0.024)
    e0 = np.abs(wv.render(vol, tf, cam, method=method).alpha - blob_references["full"]).max()
    assert e0 < 0.03
    img = wv.render(vol, tf, cam, method=method, **blob_clip())
    # Cutting at the samples moves each cut by at most w: the pixel's opacity lies between exact ray
    # casts with the cuts moved in and out by w, widened by e0 (opacity grows with the kept material).
    # Measured margins: slicing2d 0.008, slicing3d 0.007, shearwarp 0.014, splatting 0.012
    inner, outer = blob_references[w]
    assert np.all(img.alpha >= inner - e0) and np.all(img.alpha <= outer + e0)
    # ...a bound the unclipped image breaks by far (measured: by 0.42, splatting's wider one by 0.32)
    assert (blob_references["full"] - outer).max() > 0.2
    np.testing.assert_array_equal(img.rgba, wv.render(vol, tf, cam, method=method, threads=1, **blob_clip()).rgba)


@pytest.mark.parametrize("how", ["crop", "plane"])
@pytest.mark.parametrize("model", ["scattering", "mip", "isosurface"])
def test_cut_on_voxel_planes_equals_the_sub_volume(model, how):
    # Cuts on voxel planes keep exactly the sub-volume data[2:, :, 8:]: the same rays, segment grid and
    # samples, and (scattering) shadow rays that end at the cut, so removed material casts no shadow
    vol, tf = wood(), wood_tf()
    sub = wv.Volume(vol.data[2:, :, 8:], spacing=vol.spacing, origin=(8.0, 0.0, 2.0))
    cam = wv.Camera.orbit(vol, azimuth=-40.0, elevation=25.0, width=24, height=24)
    if how == "crop":
        cut = dict(crop=((8.0, -1.0, 2.0), (40.0, 40.0, 40.0)))
    else:
        cut = dict(clip_planes=[((8.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((0.0, 0.0, 2.0), (0.0, 0.0, 2.0))])
    kw = dict(model=model, step=0.7, **({"level": 0.7} if model == "isosurface" else {}))
    got = wv.render(vol, tf, cam, **kw, **cut)
    want = wv.render(sub, tf, cam, **kw)
    if model == "isosurface":
        # the same hits; depths to two bisection brackets (2 * 0.7 / 2^12 = 3.4e-4). Shading differs
        # at the cut: the full volume's gradient still sees the voxels beyond it, the sub-volume's not
        np.testing.assert_array_equal(np.isfinite(got.depth), np.isfinite(want.depth))
        hit = np.isfinite(want.depth)
        assert hit.sum() > 50
        np.testing.assert_allclose(got.depth[hit], want.depth[hit], atol=3.4e-4)
    else:
        # the two kernel frames differ by the sub-volume's origin: float32 rounding of positions, 1e-5
        np.testing.assert_allclose(got.rgba, want.rgba, atol=1e-5)
    full = wv.render(vol, tf, cam, **kw)
    assert np.abs(full.rgba - want.rgba).max() > 0.05  # the cut matters in this view


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(clip_planes=[((0, 0, 0), (0, 0, 0))]), ValueError, r"clip_planes\[0\] normal must not be the zero vector"),
    (dict(clip_planes=[((0, 0, np.nan), (0, 0, 1))]), ValueError, r"clip_planes\[0\] point must be finite"),
    (dict(clip_planes=[((0, 0, 0),)]), ValueError, r"clip_planes\[0\] must be a \(point, normal\) pair"),
    (dict(clip_planes=[((0, 0, 0), (0, 0, 1))] * 9), ValueError, "at most 8 planes"),
    (dict(clip_planes=3), TypeError, "clip_planes must be None or a sequence"),
    (dict(crop=((0, 0, 0), (1, 0, 1))), ValueError, "crop must have lo < hi on every axis"),
    (dict(crop=(0, 1)), ValueError, "crop lo must have 3 components"),
    (dict(crop="box"), ValueError, r"crop must be None or a \(lo, hi\) pair"),
    (dict(jitter=-1), ValueError, "jitter must be >= 0"),
    (dict(jitter=0.5), TypeError, "jitter must be an integer"),
])
def test_bad_clip_options_raise_clear_errors(kwargs, exc, match):
    vol, tf = homogeneous((6, 6, 6)), flat_tf()
    cam = oblique_camera(vol, size=8)
    with pytest.raises(exc, match=match):
        wv.render(vol, tf, cam, **kwargs)


def test_crop_off_the_volume_keeps_nothing_and_others_reject_jitter():
    vol, tf = homogeneous((6, 6, 6)), flat_tf()
    cam = oblique_camera(vol, size=8)
    img = wv.render(vol, tf, cam, crop=((10, 10, 10), (12, 12, 12)))
    assert np.all(img.rgba == 0.0)  # nothing is kept: an empty image, exactly
    with pytest.raises(ValueError, match="'slicing3d' does not support option 'jitter'; methods that do: raycast"):
        wv.render(vol, tf, cam, method="slicing3d", jitter=1)


def test_splatting_trace_lists_only_the_kept_splats():
    # 3 x 4 x 5 voxels of material; x >= 1.5 keeps i = 2, 3, 4 and the crop z <= 1 keeps k = 0, 1:
    # 3 * 4 * 2 = 24 voxels throw a footprint, and the kernel counts the same ones
    vol = homogeneous((3, 4, 5))
    cam = wv.Camera((2.0, 1.5, 20.0), (2.0, 1.5, 1.0), view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=4.0, width=8, height=8)
    img = wv.render(vol, flat_tf(), cam, method="splatting", trace=True,
                    clip_planes=[((1.5, 0.0, 0.0), (2.0, 0.0, 0.0))], crop=((-1, -1, -1), (9, 9, 1.0)))
    assert img.info["splat_centers"].shape == (24, 2) and img.info["splats"] == 24
