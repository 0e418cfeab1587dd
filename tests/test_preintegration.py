"""Pre-integrated classification: exact segment opacity, the table's colour, and the accuracy aims.

The table over uniform scalar nodes had a floor under its error that did not shrink with the step
(issue 16): its bilinear lookup cut the corners of TF kinks and spikes inside table cells, an error
per segment proportional to the step. Now the opacity is integrated exactly per segment and only
the colour ``C / alpha`` comes from a table whose nodes hold the TF's control scalars, and each
segment is two such halves through its midpoint sample (``docs/integrator.md``). Scenes are 24^3
with 24^2 images; errors are RMSE against a converged post-classified render (1/32 voxel, early
termination off).
"""

import functools

import numpy as np
import pytest

import warpvol as wv
from warpvol import reference
from warpvol.reference import preintegration as rpre
from warpvol.analysis import metrics, scenes

N = 24
STEPS = (4.0, 1.0, 0.5, 0.25)


def _spikes(w=0.012, a=0.6):
    """Three narrow opacity tents (half-width ``w``) of different colours at 0.3, 0.5, 0.7."""
    pts = [(0.0, 0, 0, 0, 0.0)]
    for c, rgb in ((0.3, (1, 0.3, 0.2)), (0.5, (0.2, 1, 0.3)), (0.7, (0.3, 0.3, 1))):
        pts += [(c - w, *rgb, 0.0), (c, *rgb, a), (c + w, *rgb, 0.0)]
    pts.append((1.0, 0, 0, 0, 0.0))
    return wv.TransferFunction(pts, unit_distance=1.0)


def _smooth():
    return wv.TransferFunction([(0.0, 0.1, 0.2, 0.9, 0.0), (0.3, 0.2, 0.8, 0.3, 0.05), (0.5, 0.9, 0.9, 0.1, 0.02),
                                (0.7, 0.9, 0.3, 0.1, 0.08), (1.0, 1.0, 1.0, 1.0, 0.0)], unit_distance=1.0)


def _linear(n=N):
    g = np.arange(n) / (n - 1)
    z, y, _ = np.meshgrid(g, g, g, indexing="ij")
    return wv.Volume((0.6 * z + 0.4 * y).astype(np.float32))


def _blob(n=N):
    return scenes.gaussian_blob(shape=(n, n, n), sigma=0.3 * (n - 1), tf_points=2).volume


def _cam(vol, n=N):
    return wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=n, height=n, parallel_projection=True)


SCENES = {"linear_sharp": (_linear, _spikes), "blob_sharp": (_blob, _spikes), "blob_smooth": (_blob, _smooth)}


@functools.lru_cache(maxsize=None)
def _errors(name):
    """``{"post": [...], "preintegrated": [...]}`` RMSE per step in ``STEPS``, and the reference's own error."""
    vol, tf = SCENES[name][0](), SCENES[name][1]()
    cam = _cam(vol)
    ref = wv.render(vol, tf, cam, step=1 / 32, early_termination=None).rgba.astype(np.float64)
    half = wv.render(vol, tf, cam, step=1 / 16, early_termination=None).rgba
    out = {"ref": metrics.rmse(half, ref)}
    for cls in ("post", "preintegrated"):
        out[cls] = [metrics.rmse(wv.render(vol, tf, cam, step=h, classification=cls, early_termination=None).rgba,
                                 ref) for h in STEPS]
    return out


def test_absorption_exact_on_linear_field():
    """A scalar linear along the ray makes every segment's opacity exact, so pre-integrated
    absorption is the closed form ``T = exp(-(n - 1) (K(1) - K(0)))`` for every step."""
    n = 16
    z = np.broadcast_to((np.arange(n) / (n - 1))[:, None, None], (n, n, n))
    vol, tf = wv.Volume(z), _spikes()  # float64 voxels: the reference's field is exactly linear
    cam = scenes.orthographic_axis_camera(vol, "z")
    K = reference.extinction_integral(tf, np.array([0.0, 1.0]))
    exact = -np.expm1(-(n - 1) * (K[1] - K[0]))
    for step in (0.37, 1.0, 4.0):
        img = wv.render(vol, tf, cam, model="absorption", classification="preintegrated", step=step,
                        early_termination=None)
        # float32 sums of ~40 segment depths (each good to ~1e-7 relative): 2e-6; post at step 1
        # misses the spikes (alpha error ~0.1).
        assert np.abs(img.rgba[..., 3] - exact).max() < 2e-6
    ref = reference.render_arrays(vol, tf, cam, model="absorption", classification="preintegrated", step=1.3,
                                  preintegration_table_size=16)
    assert np.abs(ref.rgba[..., 3] - exact).max() < 1e-10  # float64 closed forms throughout (measured 1e-15)


def test_linear_field_has_no_floor():
    e = _errors("linear_sharp")
    assert e["ref"] < 2e-5  # the converged reference: 1/16 vs 1/32 voxel, measured 1.4e-5
    # Aim: <= 1.5e-4 at every step from 4 voxels down. Measured 8.1e-6 at every step (the
    # reference's own error: the segments' opacity and spike colours are exact); with the uniform
    # table it was a floor of 1.65e-3 to 2.3e-3 at every step.
    assert max(e["preintegrated"]) < 1.5e-4
    # post converges as h^2 from 1.9e-2 at 4 voxels; pre-integration beats it at every step
    assert all(p < q for p, q in zip(e["preintegrated"], e["post"]))


def test_sharp_tf_aims():
    e = _errors("blob_sharp")
    post, pre = dict(zip(STEPS, e["post"])), dict(zip(STEPS, e["preintegrated"]))
    # Aims: pre at 1 voxel at least 3x better than post at 1 voxel (measured 2.8e-3 against 0.111;
    # 9.9e-3 from the ends alone); pre at 4 voxels no worse than post at 1 voxel (measured 3.2e-2,
    # 4.1e-2 from the ends alone); the
    # reference itself is good to ~6e-4 here (1/16 vs 1/32 voxel).
    assert pre[1.0] < post[1.0] / 3.0
    assert pre[4.0] <= post[1.0]


def test_smooth_tf_within_factor_of_post():
    e = _errors("blob_smooth")
    # Aim: within 2.5x of post at the same step (the midpoint rule is ~2x the more accurate by
    # construction on a curved field, without the midpoint sample). Measured pre/post 0.45, 0.20,
    # 0.24, 0.33 at steps 4, 1, 0.5, 0.25 (1.73, 0.80, 0.97, 1.24 from the segment ends alone).
    for p, q in zip(e["preintegrated"], e["post"]):
        assert p < 2.5 * q


def test_colormap_tf_within_factor_of_post():
    """The benchmark's viridis TF (67 control points, opacity ramp) on its blobs-and-shell field.

    The chord between a segment's two end samples misses a curved field by ``s'' l^2 / 8``; with the
    ends alone this scene's pre-integration error was 4-5x post's at every step (the table's colour
    is not the cause: the exact per-segment colour integral gives the same RMSE). The midpoint sample
    (two pre-integrated halves) cuts the chord error by 4.
    """
    from warpvol.studies.targets import bench_transfer_function, bench_volume

    vol, tf = bench_volume(32), bench_transfer_function()
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=32, height=32)
    vox = vol.spacing[0]
    ref = wv.render(vol, tf, cam, step=vox / 8, early_termination=None, tf_table_tolerance=None).rgba
    ref = ref.astype(np.float64)
    for h in (1.0, 4.0):
        post = metrics.rmse(wv.render(vol, tf, cam, step=h * vox, early_termination=None,
                                      tf_table_tolerance=None).rgba, ref)
        pre = metrics.rmse(wv.render(vol, tf, cam, step=h * vox, early_termination=None,
                                     classification="preintegrated").rgba, ref)
        # Aim: within 2.5x of post at the same step (issue 16). Measured pre/post 0.71 and 0.52 at 1
        # and 4 voxels (2.78 and 1.46 from the segment ends alone). The reference (1/8 voxel) is
        # good to 7.8e-6 (against 1/16 voxel), far below both errors (>= 3e-4).
        assert pre < 2.5 * post, (h, pre, post)


def test_kernel_matches_reference():
    vol, tf = _blob(16), _spikes()
    cam = _cam(vol, 16)
    for step in (2.7,):  # partial first and last segments
        img = wv.render(vol, tf, cam, step=step, classification="preintegrated", early_termination=None,
                        preintegration_table_size=32)
        ref = reference.render(vol, tf, cam, step=step, classification="preintegrated", early_termination=None,
                               preintegration_table_size=32)
        # Two independent tables (Warp midpoint sub-steps in float32 vs float64 closed forms) and
        # two exact opacities (float32 vs float64): measured 2.0e-5 (1.3e-5 with one lookup per
        # segment; 9.6e-3 when the Warp table took uniform sub-steps across the spikes).
        assert np.abs(img.rgba.astype(np.float64) - ref.rgba).max() < 5e-5


def test_kernel_nodes_match_reference_nodes():
    from warpvol.renderers.preint_table import preint_nodes

    tf = _spikes()
    for size in (16, 256):
        ref = rpre.table_nodes(tf, (0.0, 1.0), size)
        got = preint_nodes(tf, 0.0, 1.0, size)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7)  # float32 rounding of the same rule
        assert set(np.unique(tf.points[1:-1, 0]).astype(np.float32)) <= set(got)  # every kink a node


def test_mean_extinction_matches_quadrature():
    from scipy.integrate import quad

    tf = wv.TransferFunction([(0.2, 1, 1, 1, 0.3), (0.4, 1, 0.5, 0.2, 0.97), (0.45, 1, 0.5, 0.2, 0.9),
                              (0.7, 0.2, 0.5, 1, 0.001), (0.9, 1, 1, 1, 0.0)], unit_distance=0.8)
    pairs = np.array([(0.0, 0.3), (0.35, 0.3), (0.41, 0.44), (0.5, 0.95), (0.6, 0.6), (0.71, 0.72)])
    got = rpre.mean_extinction(tf, pairs[:, 0], pairs[:, 1])
    for (a, b), g in zip(pairs, got):
        if a == b:
            want = tf.extinction(np.array([a]))[0]
        else:
            lo, hi = min(a, b), max(a, b)
            want = quad(lambda s: tf.extinction(np.array([s]))[0], lo, hi, points=list(tf.points[:, 0]),
                        limit=200)[0] / (hi - lo)
        assert g == pytest.approx(want, rel=1e-8)  # closed form vs adaptive quadrature (~1e-10)


def test_threads_bit_identical():
    vol, tf = _blob(16), _spikes()
    cam = _cam(vol, 16)
    kw = dict(step=0.7, classification="preintegrated", early_termination=None)
    np.testing.assert_array_equal(wv.render(vol, tf, cam, threads=1, **kw).rgba,
                                  wv.render(vol, tf, cam, threads=2, **kw).rgba)
