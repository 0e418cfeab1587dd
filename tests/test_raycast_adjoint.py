"""``requires_grad=True`` and ``img.backward``: the ray caster's gradients.

Closed form first (a homogeneous slab seen along an axis), then every gradient against central
finite differences of the float64 ``wv.reference`` (which integrates the same segments in float64).
The tolerances are the issue's (relative L2 error < 1e-2 for the TF, its positions and the camera,
< 3e-2 for voxels); what is left is float32 rounding of the forward pass, measured at about 1e-5 or
less here (at most 2e-5, the camera through shading). The finite-difference step 1e-5 leaves
O(1e-10) truncation on these smooth scenes; the TF positions are kept more than 1e-3 from every voxel
value, so no sample with a single valid voxel sits within a step of a TF kink.
"""

import numpy as np
import pytest

import warpvol as wv

EPS = 1e-5  # central differences: O(EPS^2) truncation, float64 rounding ~1e-16 / EPS; a kink of the TF
# (piecewise linear) inside +-EPS of some sample scalar biases one term, so EPS is kept small
TOL_PARAM = 1e-2  # relative L2, TF colours / opacities, TF positions, camera (issue 17)
TOL_VOXEL = 3e-2  # relative L2, voxel values (issue 17)
VOXEL_SUBSET = 10  # voxels checked by finite differences per case (two reference renders each)


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b))


def _scene(nan=False):
    rng = np.random.default_rng(7)
    nz, ny, nx = 8, 7, 9
    z, y, x = np.mgrid[0:nz, 0:ny, 0:nx].astype(np.float64)
    data = np.exp(-((x - 4.2) ** 2 + (y - 3.1) ** 2 + (z - 3.6) ** 2) / 8.0) + 0.1 * rng.random((nz, ny, nx))
    if nan:
        data[:2, :3, :4] = np.nan  # no material: zero gradient there, renormalised neighbours
    points = np.array([(0.0, 0.1, 0.2, 0.9, 0.05), (0.33, 0.9, 0.3, 0.1, 0.3),
                       (0.70, 0.2, 0.8, 0.3, 0.6), (1.15, 0.95, 0.9, 0.85, 0.9)])
    values = data[np.isfinite(data)].astype(np.float32)
    assert np.min(np.abs(values[:, None] - points[None, 1:3, 0])) > 1e-3  # no kink within a step
    return data, points, (1.0, 0.9, 1.1), (2.0, -1.0, 0.5)


def _render_loss(data, points, spacing, origin, cam, weights, options):
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    rgba = wv.reference.render_arrays(vol, wv.TransferFunction(points), cam, **options).rgba
    return float(np.sum(weights * rgba))


def _central(f, x0, eps=EPS):
    def at(delta):
        return f(x0 + delta)
    out = np.zeros(x0.shape)
    for idx in np.ndindex(x0.shape):
        e = np.zeros(x0.shape)
        e[idx] = eps
        out[idx] = (at(e) - at(-e)) / (2 * eps)
    return out


CASES = [
    ("emission_absorption, perspective", {"model": "emission_absorption", "early_termination": None}, False, False),
    ("emission_absorption, orthographic, NaN voxels", {"model": "emission_absorption", "early_termination": None},
     True, True),
    ("absorption, perspective, early termination 0.99", {"model": "absorption", "early_termination": 0.99},
     False, False),
    ("emission, shaded (forward differences, fixed light), orthographic",
     {"model": "emission", "shading": wv.Phong(light_direction=(1.0, 0.5, 0.2), shininess=8.0),
      "gradient": "forward"}, True, False),
    ("emission_absorption, nearest, orthographic", {"interpolation": "nearest", "early_termination": None},
     True, False),
    ("emission_absorption, shaded (headlight), back to front, perspective",
     {"compositing": "back_to_front", "early_termination": None, "shading": wv.Phong()}, False, False),
]


@pytest.mark.parametrize("name, options, parallel, nan", CASES, ids=[c[0] for c in CASES])
def test_gradients_match_finite_differences(name, options, parallel, nan):
    data, points, spacing, origin = _scene(nan)
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    width, height = (6, 5) if options.get("shading") else (9, 8)  # shaded references cost 7 samples each
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=25, width=width, height=height, parallel_projection=parallel)
    rng = np.random.default_rng(3)
    weights = rng.standard_normal((height, width, 4))
    img = wv.render(vol, wv.TransferFunction(points), cam, requires_grad=True, **options)
    g = img.backward(weights)
    loss = lambda **kw: _render_loss(kw.get("data", data), kw.get("points", points), spacing, origin,  # noqa: E731
                                     kw.get("cam", cam), weights, options)

    fd_tf = _central(lambda c: loss(points=np.column_stack([points[:, :1], c])), points[:, 1:])
    assert g.tf.shape == (4, 4)
    assert _rel(g.tf, fd_tf) < TOL_PARAM, _rel(g.tf, fd_tf)  # measured <= 3e-6

    fd_pos = _central(lambda s: loss(points=np.column_stack([s, points[:, 1:]])), points[:, 0])
    assert _rel(g.tf_positions, fd_pos) < TOL_PARAM, _rel(g.tf_positions, fd_pos)  # measured <= 4e-6

    valid = np.flatnonzero(np.isfinite(data.ravel()))
    voxels = rng.choice(valid, VOXEL_SUBSET, replace=False)

    def vox(v):
        d = data.copy().ravel()
        d[voxels] = v
        return loss(data=d.reshape(data.shape))

    fd_vol = _central(vox, data.ravel()[voxels])
    assert g.volume.shape == data.shape
    err = _rel(g.volume.ravel()[voxels], fd_vol)
    assert err < TOL_VOXEL, err  # measured <= 6e-6
    if nan:
        assert np.all(g.volume[np.isnan(data)] == 0.0)  # NaN voxels hold no material

    if options.get("interpolation") == "nearest":
        assert g.camera is None  # the image jumps as samples cross voxel faces
    else:
        fd_cam = _central(lambda p: loss(cam=cam.replace(position=p)), np.asarray(cam.position, dtype=np.float64))
        assert _rel(g.camera, fd_cam) < TOL_PARAM, _rel(g.camera, fd_cam)  # measured <= 2e-5 (shaded), 6e-6 unshaded


def test_early_termination_gradient_is_that_of_the_terminated_image():
    data, points, spacing, origin = _scene()
    points = points.copy()
    points[:, 4] = np.minimum(3.0 * points[:, 4], 0.95)  # opaque enough to stop most rays
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=25, width=9, height=8)
    options = {"early_termination": 0.6}
    weights = np.random.default_rng(5).standard_normal((8, 9, 4))
    img = wv.render(vol, wv.TransferFunction(points), cam, requires_grad=True, **options)
    full = wv.render(vol, wv.TransferFunction(points), cam, early_termination=None, tf_table_tolerance=None)
    assert np.abs(img.alpha - full.alpha).max() > 0.05  # termination does cut rays here
    g = img.backward(weights)
    loss = lambda **kw: _render_loss(data, kw.get("points", points), spacing, origin,  # noqa: E731
                                     kw.get("cam", cam), weights, options)
    fd_tf = _central(lambda c: loss(points=np.column_stack([points[:, :1], c])), points[:, 1:])
    assert _rel(g.tf, fd_tf) < TOL_PARAM, _rel(g.tf, fd_tf)  # measured 4e-6
    fd_cam = _central(lambda p: loss(cam=cam.replace(position=p)), np.asarray(cam.position, dtype=np.float64))
    assert _rel(g.camera, fd_cam) < TOL_PARAM, _rel(g.camera, fd_cam)


def test_slab_closed_form():
    # A homogeneous slab of thickness L seen orthographically along z: A = 1 - exp(-kappa L),
    # C = c A, kappa = -ln(1 - a) / u; so dA/da = L exp(-kappa L) / ((1 - a) u) and dC_r/dc_r = A
    # for every pixel, split between the two (equal) TF points; the voxel and camera gradients vanish.
    n, a, u = 6, 0.3, 2.0
    vol = wv.Volume(np.full((n, n, n), 0.5, dtype=np.float32))
    tf = wv.TransferFunction([(0.0, 0.4, 0.6, 0.8, a), (1.0, 0.4, 0.6, 0.8, a)], unit_distance=u)
    cam = wv.Camera((2.5, 2.5, 20.0), (2.5, 2.5, 2.5), view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=1.5, width=6, height=6)
    img = wv.render(vol, tf, cam, requires_grad=True, early_termination=None)
    length = n - 1.0
    kappa = -np.log(1 - a) / u
    alpha = 1 - np.exp(-kappa * length)
    weights = np.zeros((6, 6, 4))
    weights[..., 3] = 1.0
    weights[..., 0] = 1.0
    g = img.backward(weights)
    pixels = 36
    # float32 kernel against the closed form: ~1e-6 relative per pixel
    # L = sum(C_r + A) = sum((c_r + 1) A)
    d_alpha = length * np.exp(-kappa * length) / ((1 - a) * u)
    assert abs(g.tf[:, 3].sum() - pixels * (0.4 + 1.0) * d_alpha) < 1e-4 * pixels
    assert abs(g.tf[:, 0].sum() - pixels * alpha) < 1e-4 * pixels
    assert np.allclose(g.tf[:, 1:3], 0.0)
    assert np.all(g.volume == 0.0)  # the TF is constant: dc/ds = da/ds = 0
    assert np.abs(g.camera).max() < 1e-4  # every ray stays inside the slab's footprint


def test_transparent_piece_gradients_match_finite_differences(monkeypatch):
    """A TF whose first piece is transparent (opacity 0 at both of its points, so flat): its samples
    take the adjoint's shortcut, passing only ``dL/d`` opacity to the two points (raising it there
    changes the image), and nothing to the voxels or the camera. Every gradient against central
    differences of the float64 reference with the issue's tolerances; then the volume partials
    reduced in bands of 97 voxels (``REDUCE_BAND``, 2^20 by default) on 1 and 2 threads: the same bits
    as one band (tolerance 0: every voxel sums its partials in buffer order)."""
    from warpvol.renderers import raycast_adjoint

    data, points, spacing, origin = _scene()
    points = points.copy()
    points[:2, 4] = 0.0  # the piece [0, 0.33] is transparent
    assert np.mean(data < points[1, 0]) > 0.3  # a third of the voxels lie in it
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=25, width=9, height=8)
    options = {"early_termination": None}
    weights = np.random.default_rng(11).standard_normal((8, 9, 4))
    g = wv.render(vol, wv.TransferFunction(points), cam, requires_grad=True, **options).backward(weights)
    loss = lambda **kw: _render_loss(kw.get("data", data), kw.get("points", points), spacing, origin,  # noqa: E731
                                     kw.get("cam", cam), weights, options)
    tf_loss = lambda c: loss(points=np.column_stack([points[:, :1], c]))  # noqa: E731
    c0 = points[:, 1:]
    fd_tf = np.zeros(c0.shape)
    for idx in np.ndindex(c0.shape):
        e = np.zeros(c0.shape)
        e[idx] = EPS
        if c0[idx] < EPS:  # an opacity held at 0: forward difference (O(EPS) truncation, ~1e-5 relative)
            fd_tf[idx] = (tf_loss(c0 + e) - tf_loss(c0)) / EPS
        else:
            fd_tf[idx] = (tf_loss(c0 + e) - tf_loss(c0 - e)) / (2 * EPS)
    assert np.abs(fd_tf[:2, 3]).min() > 1e-3  # the transparent points' opacity matters
    assert _rel(g.tf, fd_tf) < TOL_PARAM, _rel(g.tf, fd_tf)  # measured 1.5e-5 (the forward differences)
    fd_pos = _central(lambda s: loss(points=np.column_stack([s, points[:, 1:]])), points[:, 0])
    assert _rel(g.tf_positions, fd_pos) < TOL_PARAM, _rel(g.tf_positions, fd_pos)  # measured 1.1e-6
    voxels = np.random.default_rng(2).choice(data.size, VOXEL_SUBSET, replace=False)

    def vox(v):
        d = data.copy().ravel()
        d[voxels] = v
        return loss(data=d.reshape(data.shape))

    fd_vol = _central(vox, data.ravel()[voxels])
    assert _rel(g.volume.ravel()[voxels], fd_vol) < TOL_VOXEL, _rel(g.volume.ravel()[voxels], fd_vol)  # 2.4e-6
    fd_cam = _central(lambda p: loss(cam=cam.replace(position=p)), np.asarray(cam.position, dtype=np.float64))
    assert _rel(g.camera, fd_cam) < TOL_PARAM, _rel(g.camera, fd_cam)  # measured 5.3e-6

    tall = cam.replace(width=10, height=24)  # three tiles of 8 rows: three partials to reduce
    w_tall = np.random.default_rng(12).standard_normal((24, 10, 4))

    def grads(threads):
        return wv.render(vol, wv.TransferFunction(points), tall, requires_grad=True, threads=threads,
                         **options).backward(w_tall)

    one_band = grads(2)
    monkeypatch.setattr(raycast_adjoint, "REDUCE_BAND", 97)
    for threads in (1, 2):
        for a, b in zip(grads(threads), one_band):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("nan", [True, False])  # solid: the sample's derivative from its own eight corners
def test_threads_give_bit_identical_gradients(nan):
    data, points, spacing, origin = _scene(nan=nan)
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    tf = wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=40, width=24, height=20)  # three tiles of 8 rows
    weights = np.random.default_rng(1).standard_normal((20, 24, 4))
    g1 = wv.render(vol, tf, cam, requires_grad=True, threads=1).backward(weights)
    g2 = wv.render(vol, tf, cam, requires_grad=True, threads=2).backward(weights)
    for a, b in zip(g1, g2):
        assert np.array_equal(a, b)


def test_pieces_on_any_thread_count_give_bit_identical_gradients(monkeypatch):
    # a buffer's bands cast one band a launch (PIECE_BANDS 1), its launches on whichever thread is
    # free (run_chains): each buffer still sums its rays in one order, so tolerance 0 for 1, 2, 3 threads
    from warpvol.renderers import raycast_adjoint
    monkeypatch.setattr(raycast_adjoint, "PIECE_BANDS", 1)
    data, points, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    tf = wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=40, width=20, height=48)  # six bands, four buffers
    weights = np.random.default_rng(2).standard_normal((48, 20, 4))
    g1 = wv.render(vol, tf, cam, requires_grad=True, threads=1).backward(weights)
    for threads in (2, 3):
        for a, b in zip(g1, wv.render(vol, tf, cam, requires_grad=True, threads=threads).backward(weights)):
            assert np.array_equal(a, b)


def _kept_set():
    from warpvol.renderers import raycast_adjoint
    return [(voxels, [id(b) for b in bufs]) for voxels, bufs in raycast_adjoint._spare_partials]


@pytest.mark.parametrize("threads", [1, 2])
def test_kept_partials_give_bit_identical_gradients(monkeypatch, threads):
    # volume partials 2.. are zeroed in the reduction and kept for the next backward pass of the same
    # size (SPARE_PARTIAL_BYTES): every gradient equal to fresh buffers' (0 kept), tolerance 0, over a
    # repeat, a larger volume (over the cap: the set is freed) and back
    from warpvol.renderers import raycast_adjoint
    data, points, spacing, origin = _scene()
    small = wv.Volume(data, spacing=spacing, origin=origin)  # 504 voxels: 3 kept partials, 6,048 bytes
    big = wv.Volume(np.tile(data, (2, 2, 1)), spacing=spacing, origin=origin)  # 24,192 bytes
    tf = wv.TransferFunction(points)
    rng = np.random.default_rng(3)
    runs = [(vol, wv.Camera.orbit(vol, azimuth=20, elevation=40, width=20, height=48),  # six bands, four buffers
             rng.standard_normal((48, 20, 4))) for vol in (small, small, big, small)]

    def grads(cap):
        monkeypatch.setattr(raycast_adjoint, "SPARE_PARTIAL_BYTES", cap)
        raycast_adjoint.release_partials()
        out, kept = [], []
        for vol, cam, w in runs:
            out.append(wv.render(vol, tf, cam, requires_grad=True, threads=threads).backward(w))
            kept.append(_kept_set())
        return out, kept

    fresh, none_kept = grads(0)
    assert none_kept == [[], [], [], []]
    reused, kept = grads(10_000)
    assert kept[0] and kept[1] == kept[0]  # the second pass took the first's set and kept it again
    assert kept[2] == [] and kept[3] and kept[3][0][0] == small.data.size
    for bufs in (b for _, b in raycast_adjoint._spare_partials):
        for buf in bufs:
            assert np.all(buf == 0.0) and not np.any(np.signbit(buf))  # +0.0, as fresh zeros
    for g_fresh, g_kept in zip(fresh, reused):
        for a, b in zip(g_fresh, g_kept):
            assert np.array_equal(a, b)
    raycast_adjoint.release_partials()
    assert raycast_adjoint._spare_partials == []


def test_backward_without_volume_leaves_the_kept_partials():
    # camera only / TF only passes (volume=False) neither take nor free the kept set
    from warpvol.renderers import raycast_adjoint
    data, points, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    tf = wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=40, width=20, height=48)
    w = np.random.default_rng(4).standard_normal((48, 20, 4))
    raycast_adjoint.release_partials()
    g = wv.render(vol, tf, cam, requires_grad=True).backward(w)
    kept = _kept_set()
    assert kept
    for flags in (dict(volume=False), dict(camera=False, volume=False)):
        h = wv.render(vol, tf, cam, requires_grad=True).backward(w, **flags)
        assert _kept_set() == kept and h.volume is None and np.array_equal(h.tf, g.tf)
    raycast_adjoint.release_partials()


@pytest.mark.parametrize("shape", [(256, 256), (97, 131), (1, 5), (7, 1)])
def test_camera_row_sums_equal_numpys_axis_sum(shape):
    """The camera chain's row sums (``raycast_adjoint._row_sums``, a transposed copy's sum) against
    ``x.reshape(H, W, 3).sum(axis=1, dtype=float64)``: tolerance 0 (every float64 bit)."""
    from warpvol.renderers import raycast_adjoint

    H, W = shape
    rng = np.random.default_rng(H * 1000 + W)
    for _ in range(3):
        x = (rng.standard_normal((H * W, 3)) * 10.0 ** rng.uniform(-6, 6, (H * W, 1))).astype(np.float32)
        want = x.reshape(H, W, 3).sum(axis=1, dtype=np.float64)
        got = raycast_adjoint._row_sums(x, H, W)
        assert got.shape == (H, 3) and got.dtype == np.float64
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))


def test_run_chains_keeps_each_chains_order():
    # every piece once, each chain's pieces in order and never two of one chain at once, any workers
    import threading
    import time
    from warpvol import _parallel
    for workers in (1, 2, 3, 5):
        seen, running, lock = [], set(), threading.Lock()

        def run(c, q):
            with lock:
                assert c not in running
                running.add(c)
                seen.append((c, q))
            time.sleep(0.001 * ((c + q) % 3))
            with lock:
                running.discard(c)

        _parallel.run_chains(run, [3, 1, 4, 0], workers)
        assert sorted(seen) == [(0, 0), (0, 1), (0, 2), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3)]
        for c in range(3):
            assert [q for cc, q in seen if cc == c] == sorted(q for cc, q in seen if cc == c)


@pytest.mark.parametrize("options", [dict(), dict(shading=wv.Phong(), gradient="central"),
                                     dict(interpolation="nearest")])
def test_backward_without_volume_or_camera_is_bit_identical(options):
    """``backward(volume=False)`` skips the voxel scatter (and ``camera=False`` the camera's work):
    ``g.tf`` / ``g.tf_positions`` (and the other kept gradient) equal the full backward bit for bit
    (tolerance 0: the TF sums never read the skipped buffers), threads 1 against 2; shaded covers the
    gradient's scatter, nearest the one-voxel one."""
    data, points, spacing, origin = _scene(nan=True)
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    tf = wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, azimuth=20, elevation=40, width=24, height=20)
    weights = np.random.default_rng(5).standard_normal((20, 24, 4))

    def grads(threads, **flags):
        return wv.render(vol, tf, cam, requires_grad=True, threads=threads, **options).backward(weights, **flags)

    full = grads(1)
    no_volume = grads(2, volume=False)
    neither = grads(2, volume=False, camera=False)
    assert no_volume.volume is None and neither.volume is None and neither.camera is None
    for g in (no_volume, neither):
        assert np.array_equal(g.tf, full.tf) and np.array_equal(g.tf_positions, full.tf_positions)
    if full.camera is not None:
        assert np.array_equal(no_volume.camera, full.camera)
    assert np.abs(full.volume).max() > 0  # the skipped gradient is not trivially zero
    with pytest.raises(TypeError, match="volume must be True or False"):
        wv.render(vol, tf, cam, requires_grad=True).backward(weights, volume="no")


@pytest.mark.parametrize("options, parallel", [(dict(), False), (dict(model="absorption", early_termination=0.9), True),
                                               (dict(model="emission", early_termination=None), False)])
def test_solid_kernels_equal_the_general_kernel(monkeypatch, options, parallel):
    """``raycast_adjoint_solid_kernel`` and ``raycast_adjoint_tf_kernel`` (unshaded, trilinear, no NaN)
    against the general ``raycast_adjoint_kernel`` at tolerance 0: the same formulas in the same
    order (products with ``m = 1`` dropped, which IEEE keeps exact), every flag pair, threads 1 and 2;
    an eye inside the volume covers a ray starting at ``t_in = 0``; the TF is transparent below 0.33
    (the transparent runs) and its unit distance is not 1 (``dkappa/da`` is not a no-op factor)."""
    from warpvol.renderers import raycast_adjoint, raycast_adjoint_kernel, raycast_adjoint_solid_kernel as solid
    from warpvol.renderers import scene_params

    data, points, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    points = points.copy()
    points[:2, 4] = 0.0  # opacity 0 on [0, 0.33]
    tf = wv.TransferFunction(points, unit_distance=0.7)
    weights = np.random.default_rng(3).standard_normal((20, 24, 4))
    for cam in (wv.Camera.orbit(vol, azimuth=20, elevation=40, width=24, height=20, parallel_projection=parallel),
                wv.Camera(position=(5.0, 2.0, 4.0), focal_point=(9.0, 6.0, 8.0), width=24, height=20)):
        def grads(threads, **flags):
            return wv.render(vol, tf, cam, requires_grad=True, threads=threads, **options).backward(weights, **flags)

        flag_sets = (dict(), dict(volume=False), dict(camera=False), dict(camera=False, volume=False))
        fast = [(grads(1, **f), grads(2, **f)) for f in flag_sets]
        monkeypatch.setattr(raycast_adjoint, "SOLID_KERNELS", False)
        general = [grads(2, **f) for f in flag_sets]
        monkeypatch.setattr(raycast_adjoint, "SOLID_KERNELS", True)
        for (one, two), ref in zip(fast, general):
            for a, b, c in zip(one, two, ref):
                assert (a is None and c is None) or (np.array_equal(a, c) and np.array_equal(b, c))
        assert np.abs(general[0].volume).max() > 0 and np.abs(general[0].camera).max() > 0
    import warp as wp
    from warpvol.kernels import constants

    sp = scene_params.shading_params(wp, None, cam, vol)
    vp = scene_params.volume_params(wp, vol, "cpu")
    rp = raycast_adjoint_kernel.RayParams()
    rp.interpolation, rp.model = constants.INTERP_TRILINEAR, constants.MODEL_EMISSION_ABSORPTION
    assert raycast_adjoint.adjoint_kernel(sp, rp, vp, 1, True) is solid.raycast_adjoint_solid_kernel
    assert raycast_adjoint.adjoint_kernel(sp, rp, vp, 0, False) is solid.raycast_adjoint_tf_kernel
    rp.interpolation = constants.INTERP_NEAREST
    assert raycast_adjoint.adjoint_kernel(sp, rp, vp, 0, False) is raycast_adjoint_kernel.raycast_adjoint_kernel


@pytest.mark.parametrize("options", [dict(), dict(model="absorption", early_termination=0.9),
                                     dict(model="emission", early_termination=None)])
def test_solid_kernels_transparent_ends(monkeypatch, options):
    """Transparent samples below, inside and above the TF's range (``clear_scatter``, which adds only
    the opacity sums) against the general kernel's ``tf_scatter`` at tolerance 0: the TF is
    transparent on ``[0.25, 0.4]`` (a zero-width step at 0.3 inside it) and from 0.8 on, the data span
    about 0.1 to 1.1, so rays start, pause and end in transparent runs; threads 1 and 2, every flag
    pair. The scatter's exactness needs finite float32 slopes: a TF whose slope would overflow
    (points at 0 and 1e-40) is refused when it is made."""
    from warpvol.renderers import raycast_adjoint

    data, _, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    points = np.array([(0.25, 0.1, 0.2, 0.9, 0.0), (0.3, 0.9, 0.3, 0.1, 0.0), (0.3, 0.2, 0.8, 0.3, 0.0),
                       (0.4, 0.4, 0.4, 0.6, 0.0), (0.55, 0.3, 0.9, 0.2, 0.6), (0.8, 0.8, 0.1, 0.5, 0.0),
                       (0.9, 0.95, 0.9, 0.85, 0.0)])
    tf = wv.TransferFunction(points, unit_distance=0.7)
    values = data.astype(np.float32)
    assert values.min() < 0.25 and values.max() > 0.9  # both sides of the range are sampled
    weights = np.random.default_rng(11).standard_normal((20, 24, 4))
    cam = wv.Camera.orbit(vol, azimuth=-30, elevation=15, width=24, height=20)

    def grads(threads, **flags):
        return wv.render(vol, tf, cam, requires_grad=True, threads=threads, **options).backward(weights, **flags)

    flag_sets = (dict(), dict(volume=False), dict(camera=False), dict(camera=False, volume=False))
    fast = [(grads(1, **f), grads(2, **f)) for f in flag_sets]
    monkeypatch.setattr(raycast_adjoint, "SOLID_KERNELS", False)
    general = [grads(1, **f) for f in flag_sets]
    monkeypatch.setattr(raycast_adjoint, "SOLID_KERNELS", True)
    for (one, two), ref in zip(fast, general):
        for a, b, c in zip(one, two, ref):
            assert (a is None and c is None) or (np.array_equal(a, c) and np.array_equal(b, c))
    g = general[0]
    assert np.abs(g.tf[:4, 3]).min() > 0 and np.abs(g.tf[5:, 3]).min() > 0  # transparent samples scattered
    steep = points.copy()
    steep[:2, 0] = 0.0, 1e-40  # a float64 width of 1e-40: the float32 colour slope would overflow to inf
    with pytest.raises(ValueError, match="closer than 1e-30"):
        wv.TransferFunction(steep)


def test_solid_kernels_tf_search_edges(monkeypatch):
    """The solid kernels' TF search, value and scatter (``tf_segment_in``, ``tf_value``, ``tf_scatter``
    on the TF's arrays as kernel arguments) against the general kernel's (the struct's arrays) at
    tolerance 0 where they branch: scalars below and above the TF's range (the data span about
    0.1 to 1.1, the TF 0.25 to 0.9), three points in one of the 1024 buckets (6e-4 wide here; the
    scan takes more than one step) and a zero-width segment (a step at 0.7); threads 1 and 2, every
    flag pair."""
    from warpvol.renderers import raycast_adjoint

    data, _, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    points = np.array([(0.25, 0.1, 0.2, 0.9, 0.1), (0.5, 0.9, 0.3, 0.1, 0.3), (0.5002, 0.2, 0.8, 0.3, 0.5),
                       (0.5004, 0.4, 0.4, 0.6, 0.2), (0.7, 0.3, 0.9, 0.2, 0.4), (0.7, 0.8, 0.1, 0.5, 0.7),
                       (0.9, 0.95, 0.9, 0.85, 0.9)])
    tf = wv.TransferFunction(points, unit_distance=0.7)
    values = data.astype(np.float32)
    assert values.min() < 0.25 and values.max() > 0.9  # both sides of the range are sampled
    weights = np.random.default_rng(5).standard_normal((20, 24, 4))
    cam = wv.Camera.orbit(vol, azimuth=35, elevation=25, width=24, height=20)

    def grads(threads, **flags):
        return wv.render(vol, tf, cam, requires_grad=True, threads=threads).backward(weights, **flags)

    flag_sets = (dict(), dict(volume=False), dict(camera=False), dict(camera=False, volume=False))
    fast = [(grads(1, **f), grads(2, **f)) for f in flag_sets]
    monkeypatch.setattr(raycast_adjoint, "SOLID_KERNELS", False)
    general = [grads(1, **f) for f in flag_sets]
    for (one, two), ref in zip(fast, general):
        for a, b, c in zip(one, two, ref):
            assert (a is None and c is None) or (np.array_equal(a, c) and np.array_equal(b, c))
    g = general[0]
    assert np.abs(g.tf[1:4]).max() > 0 and np.abs(g.volume).max() > 0 and np.abs(g.camera).max() > 0

def test_requires_grad_changes_nothing_else():
    data, points, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    tf = wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, width=12, height=10)
    plain = wv.render(vol, tf, cam)
    off = wv.render(vol, tf, cam, requires_grad=False)
    assert np.array_equal(plain.rgba, off.rgba) and not hasattr(off, "_backward")
    with pytest.raises(ValueError, match="requires_grad=True"):
        off.backward(np.zeros((10, 12, 4)))
    on = wv.render(vol, tf, cam, requires_grad=True)
    # The forward pass classifies every sample exactly: the image of tf_table_tolerance=None, bit for bit
    assert np.array_equal(on.rgba, wv.render(vol, tf, cam, tf_table_tolerance=None).rgba)
    assert on.info["options"]["requires_grad"] is True and on.info["options"]["tf_table_tolerance"] is None


def test_bad_use_is_rejected():
    data, points, spacing, origin = _scene()
    vol = wv.Volume(data, spacing=spacing, origin=origin)
    tf = wv.TransferFunction(points)
    cam = wv.Camera.orbit(vol, width=6, height=5)
    img = wv.render(vol, tf, cam, requires_grad=True)
    with pytest.raises(ValueError, match=r"weights must have the image's shape \(5, 6, 4\)"):
        img.backward(np.zeros((6, 5, 4)))
    g = img.backward(np.zeros((5, 6, 4)))  # L = 0: every gradient is exactly 0
    assert not np.any(g.tf) and not np.any(g.tf_positions) and not np.any(g.volume) and not np.any(g.camera)
    with pytest.raises(RuntimeError, match="once per image"):
        img.backward(np.zeros((5, 6, 4)))
    for options, what in [({"model": "mip"}, "model 'mip'"),
                          ({"classification": "pre"}, "classification='pre'"),
                          ({"jitter": 1}, "option 'jitter'"),
                          ({"shading": wv.Phong(), "gradient": "cached"}, "gradient='cached'"),
                          ({"tf_table_tolerance": 1e-5}, "a step table")]:
        with pytest.raises(ValueError, match=f"does not support {what}.*supported: models emission_absorption"):
            wv.render(vol, tf, cam, requires_grad=True, **options)
    with pytest.raises(ValueError, match="gradient terms"):
        wv.render(vol, wv.TransferFunction(points, gradient_opacity=[(0, 0), (1, 1)]), cam, requires_grad=True)
    with pytest.raises(ValueError, match="color_space='display'"):
        wv.render(vol, tf, cam, requires_grad=True, color_space="linear")
    with pytest.raises(ValueError, match="methods that do: raycast"):
        wv.render(vol, tf, cam, method="shearwarp", requires_grad=True)
