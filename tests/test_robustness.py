"""Bad geometry, extreme numerics, memory refusal, Ctrl-C and concurrency, for every method.

Each test names its reference and tolerance. Sizes are tiny except the interrupted render, which
runs in a subprocess and is cut short by SIGINT.
"""

import os
import signal
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import warpvol as wv
from warpvol import _memory
from warpvol.analysis import scenes
from warpvol.scene.volume import MAX_SPACING, MIN_SPACING

METHODS = ("raycast", "slicing2d", "slicing3d", "shearwarp", "splatting")
MODELS = ("emission_absorption", "absorption", "mip", "minip")
COLOR = np.array([1.0, 0.5, 0.25])


def flat_tf(a=0.3, unit_distance=1.0):
    return wv.TransferFunction([(0.0, *COLOR, a), (2.0, *COLOR, a)], unit_distance=unit_distance)


def blob(shape=(10, 10, 10)):
    sc = scenes.gaussian_blob(shape=shape, tf_points=65)
    return sc.volume, sc.tf


def central_alpha(img, half=2):
    h, w = img.alpha.shape
    return img.alpha[h // 2 - half:h // 2 + half, w // 2 - half:w // 2 + half]


# --- geometry the float32 kernels cannot resolve is refused ----------------------------------------

def test_spacing_range_and_anisotropy_are_validated():
    data = np.ones((4, 4, 4), np.float32)
    for bad in [(MIN_SPACING / 10, 1, 1), (1, MAX_SPACING * 10, 1)]:
        with pytest.raises(ValueError, match=r"spacing must lie in"):
            wv.Volume(data, spacing=bad)
    with pytest.raises(ValueError, match="differ by a factor"):
        wv.Volume(data, spacing=(1e-4, 1.0, 1e3))
    with pytest.raises(ValueError, match="origin"):
        wv.Volume(data, origin=(1e13, 0, 0))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("scale", [1e-9, 1e9])
def test_tiny_and_huge_spacing_match_closed_form(method, scale):
    """Reference: the slab's 1 - exp(-kappa L) with kappa L = 7 ln(1/0.7) (unit_distance = spacing, so
    the image is scale-free); 2 % relative on the central pixels of an axis view, every method."""
    vol = wv.Volume(np.ones((8, 8, 8), np.float32), spacing=(scale,) * 3)
    tf = flat_tf(0.3, unit_distance=scale)
    cam = scenes.orthographic_axis_camera(vol, "z", width=16, height=16)
    img = wv.render(vol, tf, cam, method=method)
    expect = 1 - 0.7 ** 7
    np.testing.assert_allclose(central_alpha(img), expect, rtol=0.02)
    assert np.all(np.isfinite(img.rgba))


def test_far_camera_is_refused_near_camera_is_not():
    """Reference: the limit of 2^17 voxels from the eye to the far box corner; beyond it rays would
    be resolved more coarsely than 1/100 voxel, so render refuses instead of returning a wrong image."""
    vol, tf = blob()
    far = wv.Camera(vol.center + np.array([0.0, 0.0, 2.0**18]), vol.center, view_up=(0, 1, 0),
                    parallel_projection=True, parallel_scale=6.0, width=8, height=8)
    for method in METHODS:
        with pytest.raises(ValueError, match="voxels"):
            wv.render(vol, tf, far, method=method)
    near = far.replace(position=vol.center + np.array([0.0, 0.0, 2.0**15]))
    img = wv.render(vol, tf, near, method="raycast")
    ref = wv.render(vol, tf, far.replace(position=vol.center + np.array([0.0, 0.0, 30.0])), method="raycast")
    # orthographic: the distance changes only the phase of the step grid (RMSE < 0.01)
    assert np.sqrt(np.mean((img.rgba - ref.rgba) ** 2)) < 0.01


# --- extreme opacity and invalid voxels --------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("model", ["emission_absorption", "absorption"])
def test_opaque_material_is_finite_and_opaque(method, model):
    """a = 1 with a tiny unit distance (kappa = 1e6 / 1e-30): every ray through the slab is opaque.
    Reference: alpha = 1 and colour = c for EA (float32, 1e-5); output finite everywhere."""
    vol = wv.Volume(np.ones((6, 6, 6), np.float32))
    tf = flat_tf(1.0, unit_distance=1e-30)
    cam = scenes.orthographic_axis_camera(vol, "x", width=12, height=12)
    img = wv.render(vol, tf, cam, method=method, model=model)
    assert np.all(np.isfinite(img.rgba)) and img.alpha.max() <= 1.0
    np.testing.assert_allclose(central_alpha(img), 1.0, atol=1e-5)
    if model == "emission_absorption":
        np.testing.assert_allclose(img.color[6, 6], COLOR, atol=1e-5)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("model", MODELS)
def test_inf_voxels_are_no_material_like_nan(method, model):
    """Reference: the same volume with NaN in place of the +-Inf voxels (both mean "no material"):
    bit-identical; output finite with alpha in [0, 1]."""
    vol, tf = blob()
    data = vol.data.astype(np.float32)
    inf_data, nan_data = data.copy(), data.copy()
    inf_data[:3] = np.inf
    inf_data[:, :2] = -np.inf
    nan_data[:3] = np.nan
    nan_data[:, :2] = np.nan
    cam = wv.Camera.orbit(vol, azimuth=25.0, elevation=15.0, width=12, height=12, parallel_projection=True)
    a = wv.render(wv.Volume(inf_data, spacing=vol.spacing), tf, cam, method=method, model=model)
    b = wv.render(wv.Volume(nan_data, spacing=vol.spacing), tf, cam, method=method, model=model)
    assert np.array_equal(a.rgba, b.rgba)
    assert np.all(np.isfinite(a.rgba)) and 0.0 <= a.alpha.min() and a.alpha.max() <= 1.0


# --- memory ------------------------------------------------------------------------------------------

def test_available_memory_is_plausible():
    avail = _memory.available_bytes()
    assert avail is not None and 0 < avail <= os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def test_requests_beyond_memory_are_refused_before_allocation(monkeypatch):
    """With 1 MiB "available", a 64^3 volume copy and a 256^2 render are refused with an error that is
    both a MemoryError and a ValueError, names the request, and leaves nothing cached."""
    vol, tf = blob((12, 12, 12))
    monkeypatch.setattr(_memory, "available_bytes", lambda: 1 << 20)
    assert wv.InsufficientMemoryError is _memory.InsufficientMemoryError
    with pytest.raises(wv.InsufficientMemoryError, match="copying volume data"):
        wv.Volume(np.zeros((64, 64, 64)))
    cam = wv.Camera.orbit(vol, azimuth=0.0, elevation=0.0, width=256, height=256)
    for method in METHODS:
        with pytest.raises(MemoryError, match=r"render\(method=.*needs about .* only 1.0 MiB"):
            wv.render(vol, tf, cam, method=method)
        with pytest.raises(ValueError):
            wv.render(vol, tf, cam, method=method)
    assert not any(isinstance(k, tuple) for k in vol._derived)
    monkeypatch.undo()
    assert wv.render(vol, tf, cam.replace(width=8, height=8)).alpha.max() > 0


# --- Ctrl-C ------------------------------------------------------------------------------------------

_INTERRUPT_SCRIPT = textwrap.dedent("""
    import signal
    import sys
    import threading

    import numpy as np
    import warp

    import warpvol as wv
    from warpvol.analysis import scenes

    method, gated = sys.argv[1], set(sys.argv[2].split(","))
    sc = scenes.gaussian_blob(shape=(24, 24, 24), tf_points=65)
    vol, tf = sc.volume, sc.tf
    small = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=16, height=16)  # one tile: main thread
    ref = wv.render(vol, tf, small, method=method)  # compiles the kernels, however long that takes

    # Every worker-thread launch of the method's main kernel waits at this gate, which only SIGINT
    # opens: the render is provably running its tiles when interrupted and cannot finish first,
    # however fast or slow the machine.
    gate, lock, told = threading.Event(), threading.Lock(), []
    real_launch = warp.launch

    def gated_launch(kernel, *args, **kwargs):
        if threading.current_thread() is not threading.main_thread() and kernel.key in gated:
            with lock:
                if not told:
                    told.append(True)
                    print("started", flush=True)
            gate.wait(timeout=300)  # hang guard only: the parent signals as soon as it reads "started"
        return real_launch(kernel, *args, **kwargs)

    def on_sigint(signum, frame):
        gate.set()
        signal.default_int_handler(signum, frame)  # KeyboardInterrupt, as Ctrl-C raises it

    signal.signal(signal.SIGINT, on_sigint)
    big = wv.Camera.orbit(vol, azimuth=20.0, elevation=10.0, width=256, height=256)  # 8-16 tiles
    warp.launch = gated_launch
    try:
        wv.render(vol, tf, big, method=method, threads=2)
        print("finished", flush=True)
    except KeyboardInterrupt:
        warp.launch = real_launch
        again = wv.render(vol, tf, small, method=method)
        print("interrupted", bool(np.array_equal(again.rgba, ref.rgba)), flush=True)
""")


@pytest.mark.parametrize("method, kernels", [("raycast", "raycast_kernel,raycast_composite_kernel"),
                                             ("splatting", "splat_kernel,splat_sum_kernel")])
def test_ctrl_c_interrupts_a_long_render_and_leaves_no_broken_state(tmp_path, method, kernels):
    """SIGINT while the render's tiles run (the child reports "started" from a tile of the method's
    main kernel, which then waits for the signal, so no sleep and no race with the machine's speed):
    the render raises KeyboardInterrupt once the running tiles finish, and the next render of the
    same volume is bit-identical to the one before (reference: the first small render). The only
    timeout is a hang guard on the child's exit after the signal (it needs about a second)."""
    script = tmp_path / "interrupt.py"
    script.write_text(_INTERRUPT_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), method, kernels], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    out = err = ""
    try:
        first = proc.stdout.readline().strip()  # blocks until a tile waits at the gate (or the child ends)
        if first == "started":
            proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert first == "started", f"no tile of {kernels} ran in a worker thread; child said {first!r} {out!r}\n{err[-2000:]}"
    assert out.strip() == "interrupted True", err[-2000:]


@pytest.mark.parametrize("raises", [True, False])
def test_sigint_during_pooled_tiles_runs_the_handler_once_on_the_main_thread(raises):
    """A tile raises SIGINT while the main thread may still be handing out tiles: the SIGINT handler
    in force runs once, on the main thread, at a safe point (not inside the pool's locking), and is
    in force again afterwards. A handler that raises stops the launch with its exception; one that
    does not lets every tile run."""
    from warpvol import _parallel

    seen, ran = [], []

    def handler(signum, frame):
        seen.append(threading.current_thread() is threading.main_thread())
        if raises:
            raise KeyboardInterrupt

    def tile(offset):
        if offset == 0:
            signal.raise_signal(signal.SIGINT)
        ran.append(offset)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        if raises:
            with pytest.raises(KeyboardInterrupt):
                _parallel._run_on_pool(tile, list(range(64)), 2)
        else:
            _parallel._run_on_pool(tile, list(range(64)), 2)
            assert sorted(ran) == list(range(64))
        assert signal.getsignal(signal.SIGINT) is handler
    finally:
        signal.signal(signal.SIGINT, previous)
    assert seen == [True]


# --- concurrency and determinism ----------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_two_threads_at_once_equal_one_after_the_other(method):
    """Reference: the same two renders run sequentially. Two Python threads share one volume (and its
    caches) with two different transfer functions and start together: bit-identical results."""
    vol, tf = blob((12, 12, 12))
    tf2 = wv.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (1.0, 0.4)], range=(0.0, 1.0))
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=16, height=16)
    options = [dict(method=method), dict(method=method, model="mip")]
    seq = [wv.render(vol, t, cam, **o) for t, o in zip((tf, tf2), options)]
    fresh = wv.Volume(vol.data, spacing=vol.spacing, origin=vol.origin)  # empty caches
    barrier = threading.Barrier(2)
    results = [None, None]

    def work(i, t, o):
        barrier.wait()
        results[i] = wv.render(fresh, t, cam, **o)

    threads = [threading.Thread(target=work, args=(i, t, o)) for i, (t, o) in enumerate(zip((tf, tf2), options))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for a, b in zip(seq, results):
        assert np.array_equal(a.rgba, b.rgba)
    assert np.array_equal(wv.render(fresh, tf, cam, **options[0]).rgba, seq[0].rgba)


@pytest.mark.parametrize("threads", [1, 2])
def test_abort_when_stops_between_tiles_and_leaves_no_broken_state(threads):
    # check() is asked before every tile; once True, no tile starts and Superseded is raised. A later
    # render equals one that was never interrupted, bit for bit (0 tolerance: the same arithmetic).
    from warpvol import _parallel

    data = np.random.default_rng(3).random((16, 16, 16))
    vol = wv.Volume(data)
    tf = wv.TransferFunction.from_colormap("viridis", opacity=((0.0, 0.0), (1.0, 0.8)), range=(0.0, 1.0))
    cam = wv.Camera.orbit(vol, width=48, height=48)
    expect = wv.render(vol, tf, cam, threads=threads).rgba
    asked = []

    def check():
        asked.append(1)
        return len(asked) > 1  # the first tile runs, the next ones do not

    with _parallel.abort_when(check), pytest.raises(_parallel.Superseded):
        wv.render(wv.Volume(data), tf, cam, threads=threads)
    assert len(asked) >= 2
    with _parallel.abort_when(lambda: False):
        np.testing.assert_array_equal(wv.render(vol, tf, cam, threads=threads).rgba, expect)
    np.testing.assert_array_equal(wv.render(vol, tf, cam, threads=threads).rgba, expect)


@pytest.mark.parametrize("n, parts", [(0, 2), (1, 4), (7, 1), (7, 3), (64, 2), (5, 9)])
def test_run_ranges_covers_every_index_once(n, parts):
    """``_parallel.run_ranges`` splits ``range(n)`` into at most ``min(parts, n)`` contiguous runs
    that cover every index exactly once (counted, tolerance 0): the numpy set-up passes built on it
    (the macro-cell grid, the empty flags) then write every cell once, whatever the thread count."""
    import threading

    from warpvol import _parallel

    seen = np.zeros(n, dtype=int)
    runs = []
    lock = threading.Lock()

    def run(lo, hi):
        with lock:
            runs.append((lo, hi))
            seen[lo:hi] += 1

    _parallel.run_ranges(run, n, parts)
    assert np.all(seen == 1)
    assert len(runs) == (0 if n == 0 else max(1, min(parts, n)))
    assert all(lo < hi for lo, hi in runs)
