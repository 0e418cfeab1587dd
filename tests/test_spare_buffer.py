"""The spare host buffer (``renderers/spare_buffer.py``) and shear-warp stacks built in it.

References: the buffer's own bookkeeping (which request gets the spare, exact byte counts), and for
stacks and images the same volume classified into a fresh zeroed buffer (``KEEP_SPARE = False``),
tolerance 0 (bit for bit). Volumes <= 23^3, images <= 20^2.
"""

import gc
import sys

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device
from warpvol.renderers import shearwarp as sw
from warpvol.renderers import spare_buffer

TF = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (0.6, 1, 0.5, 0, 0.5), (1.0, 0.2, 0, 1, 0.98)])

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="MADV_FREE: Linux only")


@pytest.fixture
def keep(monkeypatch):
    """A spare kept, none before or after the test."""
    monkeypatch.setattr(spare_buffer, "KEEP_SPARE", True)
    spare_buffer.release()
    yield
    spare_buffer.release()


@linux
def test_memory_guard_subtracts_a_buffer_built_in_the_spare(keep, monkeypatch):
    """MemAvailable keeps counting MADV_FREE'd pages written again, so while a buffer built in the
    spare lives, ``_memory.available_bytes`` is MemAvailable less exactly its bytes (MemAvailable
    itself pinned here), and the count is back to 0 once it is released; a fresh buffer adds nothing."""
    from warpvol import _memory

    wp = _device.warp()
    pinned = 1 << 40
    monkeypatch.setattr(_memory, "_read_int", lambda path: None)  # no cgroup cap
    real_open = open

    def meminfo(path, *args, **kwargs):
        if path == "/proc/meminfo":
            import io
            return io.StringIO(f"MemTotal: {2 * pinned // 1024} kB\nMemAvailable: {pinned // 1024} kB\n")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr("builtins.open", meminfo)
    before = _memory.reused_free_page_bytes()
    a, zeroed = spare_buffer.vec4_array(wp, 300_000)
    assert zeroed and _memory.reused_free_page_bytes() == before and _memory.available_bytes() == pinned - before
    nbytes = a._host_buffer.nbytes
    del a
    gc.collect()
    b, zeroed = spare_buffer.vec4_array(wp, 299_000)
    assert not zeroed and _memory.reused_free_page_bytes() == before + nbytes
    assert _memory.available_bytes() == pinned - before - nbytes
    del b
    gc.collect()
    assert _memory.reused_free_page_bytes() == before and _memory.available_bytes() == pinned - before


@linux
def test_a_released_buffer_serves_the_next_request_of_its_size(keep):
    """A fresh buffer reads as 0 (True) and has SLACK to spare (whole 2 MiB pages); released, it is
    the spare (its bytes exactly), and a request it holds at most twice gets it (False, the same
    address); a larger or a much smaller request frees it and gets a fresh zeroed one."""
    wp = _device.warp()
    count = 300_000
    a, zeroed = spare_buffer.vec4_array(wp, count)
    assert zeroed and a.shape == (count,) and not a.numpy().any()
    nbytes, ptr = a._host_buffer.nbytes, a.ptr
    assert nbytes % (2 << 20) == 0 and 16 * count * (1 + spare_buffer.SLACK) <= nbytes < 16 * count * 1.04 + (2 << 20)
    a.numpy()[:] = 7.0
    assert spare_buffer.spare_bytes() == 0
    del a
    gc.collect()
    assert spare_buffer.spare_bytes() == nbytes
    b, zeroed = spare_buffer.vec4_array(wp, count - 1000)  # a smaller volume of a time series
    assert not zeroed and b.ptr == ptr and spare_buffer.spare_bytes() == 0
    del b
    gc.collect()
    c, zeroed = spare_buffer.vec4_array(wp, nbytes // 16 + 1)  # too large for it: freed, a fresh one
    assert zeroed and not c.numpy()[-10:].any() and spare_buffer.spare_bytes() == 0
    del c
    gc.collect()
    d, zeroed = spare_buffer.vec4_array(wp, 1000)  # under half of it: freed, a fresh one
    assert zeroed and spare_buffer.spare_bytes() == 0
    del d


@linux
def test_a_viewed_or_unkept_buffer_is_not_reused(keep, monkeypatch):
    """A numpy view of the array keeps it (and so its buffer) alive; KEEP_SPARE = False frees a
    released buffer (no spare)."""
    wp = _device.warp()
    a, _ = spare_buffer.vec4_array(wp, 50_000)
    view = a.numpy()
    ptr = a.ptr
    del a
    gc.collect()
    assert spare_buffer.spare_bytes() == 0
    b, zeroed = spare_buffer.vec4_array(wp, 50_000)
    assert zeroed and b.ptr != ptr
    view[:] = 1.0  # still its own memory
    del view, b
    gc.collect()
    assert spare_buffer.spare_bytes() > 0
    spare_buffer.release()
    monkeypatch.setattr(spare_buffer, "KEEP_SPARE", False)
    c, _ = spare_buffer.vec4_array(wp, 50_000)
    del c
    gc.collect()
    assert spare_buffer.spare_bytes() == 0


def series(step):
    """A time series: a blob moving and shrinking over the steps, NaN and Inf voxels (another
    volume's values and spans, fewer stored voxels each step)."""
    shape = (21, 19, 23)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n) for n in shape), indexing="ij")
    r = 0.55 - 0.03 * step
    data = (0.9 * np.exp(-((x - 0.1 * step) ** 2 + (y + 0.05 * step) ** 2 + z ** 2) / r ** 2)).astype(np.float32)
    data[2:4, 3:6, 4 + step:9 + step] = 1.0
    data[9:11, 8:10, 10:13] = np.nan
    data[5, 12, 2:7] = -np.inf
    return wv.Volume(data, spacing=(0.9, 1.0, 1.2))


CAMERAS = [dict(azimuth=12.0, elevation=8.0), dict(azimuth=100.0, elevation=15.0), dict(azimuth=35.0, elevation=70.0)]


@linux
@pytest.mark.parametrize("view", range(3))
def test_time_series_stacks_in_the_spare_equal_fresh_ones(view, keep, monkeypatch):
    """Reference: each volume rendered on a fresh zeroed stack (``KEEP_SPARE = False``), tolerance 0.
    Volumes of one size rendered one after another, each released before the next: from the second
    on its stack is the previous one's buffer (the same address, its old voxels still there), and
    the stack, the runs and the images (threads 1 and 2, perspective and orthographic) equal the
    reference bit for bit; principal axes y, x, z."""
    monkeypatch.setattr(spare_buffer, "KEEP_SPARE", False)
    refs = []
    for step in range(4):
        vol = series(step)
        cams = [wv.Camera.orbit(vol, width=20, height=18, parallel_projection=p, **CAMERAS[view]) for p in (False, True)]
        imgs = [wv.render(vol, TF, cam, method="shearwarp", threads=1) for cam in cams]
        c = imgs[0].info["principal_axis"]
        stack, runs = vol._derived[("shearwarp_classified", c, "cpu")][1:3]
        assert imgs[0].alpha.max() > 0.3
        refs.append((cams, imgs, stack.numpy(), runs))
        del vol, stack
    gc.collect()
    assert spare_buffer.spare_bytes() == 0
    monkeypatch.setattr(spare_buffer, "KEEP_SPARE", True)
    taken = []
    vec4_array = spare_buffer.vec4_array

    def recorded(wp, count):
        arr, zeroed = vec4_array(wp, count)
        taken.append(zeroed)
        return arr, zeroed

    monkeypatch.setattr(spare_buffer, "vec4_array", recorded)
    for step, (cams, ref_imgs, ref_values, ref_runs) in enumerate(refs):
        assert (spare_buffer.spare_bytes() > 0) == (step > 0)  # the previous step's stack, released
        vol = series(step)
        imgs = [wv.render(vol, TF, cam, method="shearwarp", threads=t) for cam in cams for t in (1, 2)]
        stack, runs = vol._derived[("shearwarp_classified", c, "cpu")][1:3]
        np.testing.assert_array_equal(stack.numpy(), ref_values)
        np.testing.assert_array_equal(runs, ref_runs)
        for img, ref in zip(imgs, [r for r in ref_imgs for _ in (1, 2)]):
            assert np.array_equal(img.rgba, ref.rgba) and img.info["samples"] == ref.info["samples"]
        del vol, stack, imgs
        gc.collect()
    assert c == (1, 0, 2)[view] and taken == [True, False, False, False]  # steps 1-3 in the spare
