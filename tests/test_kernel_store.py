"""Shipped CPU kernel objects (``warpvol.kernel_store``): built into a directory, loaded by a process with
an empty kernel cache without compiling, the image bit for bit the compiled one's; a module whose hash
does not match the shipped object's compiles as usual."""

import os
import subprocess
import sys

import numpy as np
import pytest

import warpvol as wv
from warpvol import _device, kernel_store
from warpvol.renderers import raycast_composite_kernel

MODULE = "warpvol.renderers.raycast_composite_kernel"  # the unshaded emission-absorption render's only module

RENDER = """
import sys
import numpy as np
import warpvol as wv
from warpvol import _device
_device.warp().config.use_precompiled_headers = False  # as `warpvol render` (the setting is in the module hash)
z, y, x = np.mgrid[0:24, 0:24, 0:24].astype(np.float32)
vol = wv.Volume(np.clip(1.2 - np.sqrt((x - 11.5) ** 2 + (y - 11.5) ** 2 + (z - 11.5) ** 2) / 10, 0, 1))
tf = wv.TransferFunction([(0.0, 0.9, 0.5, 0.2, 0.0), (1.0, 0.3, 0.6, 1.0, 0.25)])
img = wv.render(vol, tf, wv.Camera.orbit(vol, azimuth=25, elevation=15, width=24, height=24))
assert img.info["kernel"] == "raycast_composite_kernel", img.info["kernel"]
np.save(sys.argv[1], img.rgba)
from warpvol import kernel_store
from warpvol.renderers.raycast_composite_kernel import raycast_composite_kernel as k
print("found", kernel_store.shipped_object(_device.warp(), k.module) is not None)
print("stale", kernel_store.shipped_object(_device.warp(), k.module, sys.argv[2]) is not None)
"""


def _scene():
    z, y, x = np.mgrid[0:24, 0:24, 0:24].astype(np.float32)
    vol = wv.Volume(np.clip(1.2 - np.sqrt((x - 11.5) ** 2 + (y - 11.5) ** 2 + (z - 11.5) ** 2) / 10, 0, 1))
    tf = wv.TransferFunction([(0.0, 0.9, 0.5, 0.2, 0.0), (1.0, 0.3, 0.6, 1.0, 0.25)])
    return vol, tf, wv.Camera.orbit(vol, azimuth=25, elevation=15, width=24, height=24)


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    root = tmp_path_factory.mktemp("shipped")
    written = kernel_store.build(root, [MODULE], precompiled_headers=(False,))
    assert sorted(p.suffix for p in written) == [".meta", ".o"]  # one module, one setting
    return root


def _files(path):
    return sorted(os.path.join(d, f) for d, _, fs in os.walk(path) for f in fs)


def test_shipped_object_renders_without_compiling(shipped, tmp_path):
    # An object under another content hash (an edited module) is not this module's: not found, so the
    # module would compile (or come from Warp's cache) as before
    (version,) = list(shipped.iterdir())
    (folder,) = list(version.iterdir())
    stale = tmp_path / "stale" / version.name / (folder.name[:-7] + "0000000")
    stale.mkdir(parents=True)
    for f in folder.iterdir():
        (stale / f.name.replace(folder.name, stale.name)).write_bytes(f.read_bytes())
    cache = tmp_path / "empty-cache"
    cache.mkdir()
    env = dict(os.environ, WARP_CACHE_PATH=str(cache), WARPVOL_KERNELS=str(shipped))
    res = subprocess.run([sys.executable, "-c", RENDER, str(tmp_path / "rgba.npy"), str(tmp_path / "stale")],
                         env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    assert not [f for f in _files(cache) if f.endswith((".o", ".cpp"))]  # nothing compiled into the cache
    assert "found True" in res.stdout and "stale False" in res.stdout, res.stdout
    vol, tf, cam = _scene()
    compiled = wv.render(vol, tf, cam)  # this process: compiled (or Warp's cache), precompiled header on
    assert compiled.info["kernel"] == "raycast_composite_kernel"
    assert np.load(tmp_path / "rgba.npy").tobytes() == compiled.rgba.tobytes()  # bit for bit


def test_no_shipped_objects_when_off(monkeypatch):
    monkeypatch.setenv("WARPVOL_KERNELS", "off")
    module = raycast_composite_kernel.raycast_composite_kernel.module
    assert kernel_store.shipped_dir() is None and kernel_store.shipped_object(_device.warp(), module) is None


def test_kernel_modules_lists_the_render_modules():
    names = kernel_store.kernel_modules()
    assert MODULE in names and "warpvol.renderers.raycast_shaded_kernel" in names
    assert "warpvol.kernel_store" not in names and "warpvol.cli" not in names
