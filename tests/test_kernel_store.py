"""Shipped CPU kernel objects (``warpvol.kernel_store``): built into a directory, loaded by a process with
an empty kernel cache without compiling, the image bit for bit the compiled one's; a module whose hash
does not match the shipped object's compiles as usual."""

import os
import subprocess
import sys
from pathlib import Path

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
    assert "warpvol.renderers.raycast_shaded_packed_kernel" in names  # the default `warpvol render`'s module
    assert "warpvol.kernel_store" not in names and "warpvol.cli" not in names


WARP_FLAGS = ("-march=native -mllvm=-inline-threshold=9000 -mllvm=-inline-cold-callsite-threshold=3000"
              " -mllvm=-slp-recursion-max-depth=4 -mllvm=-undef-reg-clearance=4294967295")  # Warp 1.20's x86 default


def test_portable_flags_replace_only_march_native_on_a_v3_host():
    v3 = kernel_store.PORTABLE_FEATURES | {"avx512f", "aes"}  # extra features change nothing
    lazy = " -fdelayed-template-parsing -discard-value-names -disable-llvm-verifier"  # FAST_COMPILE_FLAGS, appended
    expected = WARP_FLAGS.replace("-march=native", "-target-cpu x86-64-v3") + lazy
    assert kernel_store.portable_flags(WARP_FLAGS, v3, "x86_64") == expected  # every other flag kept, in order
    assert kernel_store.portable_flags(None, v3, "AMD64") == "-target-cpu x86-64-v3" + lazy  # Warp's None: -march=native
    assert kernel_store.portable_flags(WARP_FLAGS + lazy, v3, "x86_64") == expected  # not appended twice
    assert kernel_store.portable_flags(WARP_FLAGS, v3 - {"avx2"}, "x86_64") is None  # a pre-Haswell CPU: native
    assert kernel_store.portable_flags(WARP_FLAGS, v3 - {"movbe"}, "x86_64") is None
    assert kernel_store.portable_flags(WARP_FLAGS, v3, "aarch64") is None  # another architecture
    assert kernel_store.portable_flags("", v3, "x86_64") is None  # the user's generic target stays
    assert kernel_store.portable_flags("-target-cpu znver4", v3, "x86_64") is None
    assert kernel_store.portable_flags(expected, v3, "x86_64") is None  # already portable: idempotent


def test_portable_object_name_does_not_depend_on_the_host_cpu(monkeypatch):
    """The portable object's file name (what :func:`kernel_store.shipped_object` looks for) is the same
    for any host features; the native one's changes with them. So objects built on one x86-64-v3 host
    are found on every other."""
    from warp._src import context

    _device.warp()
    portable = kernel_store.portable_flags(WARP_FLAGS, kernel_store.PORTABLE_FEATURES, "x86_64")
    names = []
    for features in (kernel_store.PORTABLE_FEATURES, kernel_store.PORTABLE_FEATURES | {"avx512f", "avx512bw"}):
        monkeypatch.setattr(context, "_cpu_feature_set_cache", frozenset(features))
        names.append((context._get_cpu_target_hash(portable), context._get_cpu_target_hash(WARP_FLAGS)))
    assert names[0][0] == names[1][0] and names[0][1] != names[1][1], names


def test_prepare_retargets_a_fresh_module_once(monkeypatch):
    from warp._src.context import Module

    wp = _device.warp()
    features = kernel_store.host_features(wp)
    m = Module("warpvol_test_prepare_module", None)
    assert m.options["cpu_compiler_flags"] is None
    monkeypatch.setenv("WARPVOL_CPU_TARGET", "native")
    assert kernel_store.prepare(wp, m) is False and m.options["cpu_compiler_flags"] is None
    monkeypatch.delenv("WARPVOL_CPU_TARGET")
    expected = kernel_store.portable_flags(wp.config.cpu_compiler_flags, features)
    assert kernel_store.prepare(wp, m) is (expected is not None)
    assert m.options["cpu_compiler_flags"] == expected  # None on a host without x86-64-v3: Warp's flags
    assert kernel_store.prepare(wp, m) is (expected is not None) and m.options["cpu_compiler_flags"] == expected


def test_render_modules_compile_for_the_portable_target_here():
    """A render's module is retargeted before its first launch where this host has x86-64-v3."""
    wp = _device.warp()
    vol, tf, cam = _scene()
    wv.render(vol, tf, cam)
    flags = raycast_composite_kernel.raycast_composite_kernel.module.options["cpu_compiler_flags"]
    if (os.environ.get("WARPVOL_CPU_TARGET") == "native"
            or kernel_store.portable_flags(wp.config.cpu_compiler_flags, kernel_store.host_features(wp)) is None):
        pytest.skip("this host has no x86-64-v3 (or WARPVOL_CPU_TARGET=native): Warp's own flags")
    assert flags is not None and "-target-cpu x86-64-v3" in flags and "-march=native" not in flags


def _elf_sections(path):
    """``{name: bytes}`` of an ELF64 little-endian object's sections that hold code or constants."""
    import struct

    data = Path(path).read_bytes()
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x3A)
    headers = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    names_off = headers[shstrndx][4]

    def name(h):
        start = names_off + h[0]
        return data[start:data.index(b"\0", start)].decode()

    return {name(h): data[h[4]:h[4] + h[5]] for h in headers
            if name(h).startswith((".text", ".ltext", ".rodata", ".lrodata", ".data", ".ldata"))}


def test_fast_compile_flags_compile_the_same_code(tmp_path):
    """``kernel_store.FAST_COMPILE_FLAGS`` change only how fast clang compiles: a module's generated
    C++ compiled with the portable flags and with them less those flags gives the same code and
    constants, byte for byte (tolerance 0; all 19 modules checked so in session 20)."""
    from warp._src import build

    from warpvol.kernels import macrocells

    wp = _device.warp()
    flags = kernel_store.portable_flags(wp.config.cpu_compiler_flags, kernel_store.host_features(wp))
    if flags is None or sys.byteorder != "little":
        pytest.skip("this host keeps Warp's own flags (no x86-64-v3)")
    m = macrocells.minmax_kernel.module
    _device.load_module(m, "cpu")
    ident = m.get_module_identifier(1)
    source = Path(wp.config.kernel_cache_dir) / ident / f"{ident}.cpp"
    if not source.is_file():
        pytest.skip("the module came from a shipped object: no generated source in the kernel cache")
    plain = " ".join(w for w in flags.split() if w not in kernel_store.FAST_COMPILE_FLAGS)
    assert plain != flags
    sections = []
    for i, f in enumerate((flags, plain)):
        obj = tmp_path / f"m{i}.o"
        build.build_cpu(str(obj), str(source), extra_flags=f, use_precompiled_headers=False)
        sections.append(_elf_sections(obj))
    assert any(k.endswith("text") and v for k, v in sections[0].items())
    assert sections[0] == sections[1]
