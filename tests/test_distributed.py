"""Sort-last distributed rendering on a local Dask cluster (2 worker processes, 1 thread each).

Every brick render must add up to the single-machine render of the same volume (float32 rounding:
max abs < 1e-4), also when a worker dies mid-render; time series match single renders frame by frame.
"""

import logging
import os
import subprocess
import sys

import numpy as np
import pytest

import warpvol as wv

dask = pytest.importorskip("dask")
da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")

TOL = 1e-4  # float32 rounding of sample positions and of the "over" regrouping
SPACING = (1.0, 1.2, 0.8)
ORIGIN = (5.0, -3.0, 2.0)
UNEVEN = ((10, 14), (13, 11), (7, 17))  # 2 x 2 x 2 bricks of unequal sizes


def _field(shape=(24, 24, 24), seed=0):
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[0:shape[0], 0:shape[1], 0:shape[2]].astype(np.float32)
    f = np.sin(x / 3.0) * np.cos(y / 4.0) + z / shape[0] + 0.1 * rng.standard_normal(shape)
    return f.astype(np.float32)


DATA = _field()
VOL = wv.Volume(DATA, spacing=SPACING, origin=ORIGIN)
TF = wv.TransferFunction([(-1.5, 0.1, 0.2, 0.9, 0.0), (0.0, 0.9, 0.5, 0.1, 0.3), (2.0, 1.0, 1.0, 0.2, 0.8)],
                         unit_distance=4.0)


def _camera(perspective):
    return wv.Camera.orbit(VOL, azimuth=35, elevation=25, width=48, height=48, parallel_projection=not perspective)


def _single(model, cam, **kw):
    """The single-machine render with the options the bricks use (no early termination)."""
    if model in ("emission_absorption", "absorption"):
        kw.setdefault("early_termination", None)
    return wv.render(VOL, TF, cam, model=model, **kw)


def _max_error(img, ref):
    err = float(np.abs(img.rgba - ref.rgba).max())
    if ref.scalar is not None:
        assert np.array_equal(np.isnan(img.scalar), np.isnan(ref.scalar))
        err = max(err, float(np.nanmax(np.abs(img.scalar - ref.scalar))))
    return err


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as c:
        yield c


@pytest.mark.parametrize("perspective", [False, True], ids=["ortho", "persp"])
@pytest.mark.parametrize("model", ["emission_absorption", "absorption", "mip", "minip"])
def test_bricks_equal_single_render(client, model, perspective):
    cam = _camera(perspective)
    ref = _single(model, cam)
    assert ref.alpha.max() > 0.5  # the scene is not empty
    for chunks in (UNEVEN, 12):  # uneven and even 2 x 2 x 2 bricks
        src = da.from_array(DATA, chunks=chunks)
        img = wv.render_distributed(src, TF, cam, spacing=SPACING, origin=ORIGIN, client=client, model=model)
        assert img.info["distributed"]["bricks"] == 8
        assert img.info["distributed"]["workers"] == 2
        assert _max_error(img, ref) < TOL  # max abs < 1e-4


def test_every_segment_once_with_options(client):
    # Without empty-space skipping the bricks take exactly the single render's samples
    cam = _camera(True)
    src = da.from_array(DATA, chunks=((1, 9, 14), (13, 1, 10), (23, 1)))  # one-voxel bricks too
    for kw in ({"compositing": "back_to_front"}, {"classification": "pre"}, {"step": 0.37}):
        ref = _single("emission_absorption", cam, empty_space_skipping=False, **kw)
        img = wv.render_distributed(src, TF, cam, spacing=SPACING, origin=ORIGIN, client=client,
                                    empty_space_skipping=False, **kw)
        assert img.info["samples"] == ref.info["samples"]  # exact: every segment in exactly one brick
        assert _max_error(img, ref) < TOL  # max abs < 1e-4


def test_zarr_store_with_attrs(client, tmp_path):
    zarr = pytest.importorskip("zarr")
    path = tmp_path / "vol.zarr"
    da.from_array(DATA, chunks=UNEVEN).rechunk(12).to_zarr(str(path))
    zarr.open(str(path), mode="r+").attrs.update({"spacing": list(SPACING), "origin": list(ORIGIN)})
    cam = _camera(True)
    img = wv.render_distributed(str(path), TF, cam, client=client)  # spacing / origin from attrs
    assert _max_error(img, _single("emission_absorption", cam)) < TOL  # max abs < 1e-4
    img = wv.render_distributed(zarr.open(str(path), mode="r"), TF, cam, client=client, model="mip")
    assert _max_error(img, _single("mip", cam)) < TOL  # max abs < 1e-4


def _install_killer(marker):
    """On every worker: the first brick task anywhere (marked by creating ``marker``) kills its process."""
    from warpvol.distributed import dask_render as dist

    real = getattr(dist, "_real_render_brick", dist._render_brick)

    def dying(*args, **kwargs):
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
        except FileExistsError:
            return real(*args, **kwargs)
        os._exit(1)

    dist._real_render_brick = real
    dist._render_brick = dying


def _remove_killer():
    from warpvol.distributed import dask_render as dist

    if hasattr(dist, "_real_render_brick"):
        dist._render_brick = dist._real_render_brick


def test_worker_death_is_survived(client, tmp_path):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    marker = str(tmp_path / "killed-once")
    before = set(client.scheduler_info()["workers"])
    client.run(_install_killer, marker)
    cam = _camera(True)
    try:
        img = wv.render_distributed(da.from_array(DATA, chunks=UNEVEN), TF, cam, spacing=SPACING, origin=ORIGIN,
                                    client=client)
    finally:
        client.wait_for_workers(2, timeout=60)
        client.run(_remove_killer)
    assert os.path.exists(marker)  # a brick task really killed its worker
    assert set(client.scheduler_info()["workers"]) != before  # ... and the nanny replaced it
    assert _max_error(img, _single("emission_absorption", cam)) < TOL  # complete and equal: max abs < 1e-4


def test_series_frame_parallel_and_written(client, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    frames = np.stack([_field((16, 16, 16), seed=i) for i in range(6)])
    cam = wv.Camera.orbit(wv.Volume(frames[0]), azimuth=30, elevation=20, width=48, height=48)
    refs = [wv.render(wv.Volume(f), TF, cam) for f in frames]
    images = wv.render_series(frames, TF, cam, client=client, output=tmp_path / "png", progress=False)
    assert len(images) == 6
    assert max(float(np.abs(a.rgba - r.rgba).max()) for a, r in zip(images, refs)) == 0.0  # same renderer: exact
    assert sorted(p.name for p in (tmp_path / "png").iterdir()) == [f"frame_{i:05d}.png" for i in range(6)]
    png = imageio.imread(tmp_path / "png" / "frame_00003.png")
    assert np.abs(png[..., :3].astype(int) - refs[3].to_uint8().astype(int)).max() == 0  # lossless PNG: exact

    movie = tmp_path / "movie.mp4"
    images = wv.render_series(da.from_array(frames, chunks=(1, 8, 16, 16)), TF, cam, client=client, output=movie,
                              method="raycast", model="mip")
    assert max(float(np.abs(a.rgba - wv.render(wv.Volume(f), TF, cam, model="mip").rgba).max())
               for a, f in zip(images, frames)) == 0.0  # exact
    with imageio.get_reader(movie) as reader:
        assert sum(1 for _ in reader) == 6  # six frames in the MP4


def test_bad_input_is_rejected():
    src = da.from_array(DATA, chunks=12)
    cam = _camera(False)
    with pytest.raises(ValueError, match="raycast"):
        wv.render_distributed(src, TF, cam, method="shearwarp")
    with pytest.raises(ValueError, match="raycast"):
        wv.render_distributed(src, TF, cam, method="no-such-method")
    for model in ("isosurface", "emission", "no-such-model"):
        with pytest.raises(ValueError, match="emission_absorption, absorption, mip, minip"):
            wv.render_distributed(src, TF, cam, model=model)
    with pytest.raises(ValueError, match="spacing must have 3 components"):
        wv.render_distributed(src, TF, cam, spacing=(1.0, 1.0))
    with pytest.raises(TypeError, match="chunked dask array"):
        wv.render_distributed(DATA, TF, cam)  # in-memory numpy: no bricks
    with pytest.raises(TypeError, match="valid: "):
        wv.render_distributed(src, TF, cam, shading=wv.Phong())
    with pytest.raises(ValueError, match="early_termination"):
        wv.render_distributed(src, TF, cam, early_termination=0.99)
    with pytest.raises(ValueError, match="3-D"):
        wv.render_distributed(da.zeros((4, 4), chunks=2), TF, cam)
    with pytest.raises(ValueError, match="unknown method"):
        wv.render_series(DATA[None], TF, cam, method="no-such-method")
    with pytest.raises(ValueError, match=r"\(t, nz, ny, nx\)"):
        wv.render_series(DATA, TF, cam)
    with pytest.raises(ValueError, match="folder"):
        wv.render_series(DATA[None], TF, cam, output="frames.txt")


def test_threaded_scheduler_without_client():
    cam = _camera(True)
    with dask.config.set(scheduler="threads"):  # not the module's cluster
        img = wv.render_distributed(da.from_array(DATA, chunks=UNEVEN), TF, cam, spacing=SPACING, origin=ORIGIN,
                                    model="minip")
    assert img.info["distributed"]["workers"] == 0
    assert _max_error(img, _single("minip", cam)) < TOL  # max abs < 1e-4


def test_import_stays_light():
    code = "import sys, warpvol; warpvol.render_distributed; print(sorted({'dask', 'warp', 'zarr'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _cuda_devices():
    from warpvol import _device

    return _device.warp().get_cuda_device_count()


@pytest.mark.skipif(_cuda_devices() == 0, reason="no CUDA device")
def test_cuda_bricks_equal_cpu_render():
    cam = _camera(True)
    for model in ("emission_absorption", "mip"):
        img = wv.render_distributed(da.from_array(DATA, chunks=UNEVEN), TF, cam, spacing=SPACING, origin=ORIGIN,
                                    model=model, device="cuda")
        assert img.info["device"] == "cuda"
        assert _max_error(img, _single(model, cam)) < TOL  # CUDA vs CPU: max abs < 1e-4
