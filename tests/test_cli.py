"""The command line: help texts, a render of the bundled volume, and clear errors."""

import gc
import json
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

import warpvol as wv
from warpvol import cli


def test_help_explains_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for word in ("render", "bench", "presets", "methods"):
        assert word in out
    with pytest.raises(SystemExit):
        cli.main(["render", "--help"])
    out = capsys.readouterr().out
    for flag in ("--method", "--model", "--tf", "--azimuth", "--elevation", "--size", "--output"):
        assert flag in out


def test_render_bundled_volume(tmp_path, capsys):
    out = tmp_path / "head.png"
    assert cli.main(["render", "--size", "48", "-o", str(out)]) == 0
    img = matplotlib.image.imread(out)
    assert img.shape[:2] == (48, 48)
    # the head covers the middle of the picture: not all background (white) there
    assert np.mean(img[16:32, 16:32, :3]) < 0.97
    assert "ct_head_headsq" in capsys.readouterr().out


def test_default_size_is_two_pixels_per_voxel_of_the_longest_axis_clamped():
    """``render --size`` default: 2 * max(shape) clamped to [256, 512] (exact integers)."""
    assert cli.DEFAULT_SIZE_RANGE == (256, 512)
    head = wv.assets.load_asset(cli.DEFAULT_ASSET)
    assert head.shape == (93, 64, 64) and cli.default_size(head) == 256  # 2 * 93 = 186 -> 256
    for shape, size in (((8, 8, 8), 256), ((150, 20, 20), 300), ((20, 256, 20), 512), ((600, 4, 4), 512)):
        assert cli.default_size(wv.Volume(np.zeros(shape, np.float32))) == size, shape


def test_render_file_mip_json(tmp_path, capsys):
    data = np.zeros((8, 8, 8), np.float32)
    data[3:5, 3:5, 3:5] = 1.0
    src = tmp_path / "cube.npy"
    np.save(src, data)
    out = tmp_path / "mip.png"
    assert cli.main(["render", str(src), "--model", "mip", "--size", "16", "--json", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    info = json.loads(text[text.index("{"):])
    assert info["model"] == "mip" and info["method"] == "raycast"
    img = matplotlib.image.imread(out)
    # centre ray: max = 1 (the cube), shown as TF colour * opacity at 1 over black (display values)
    c = wv.TransferFunction.preset("grayscale", range=(0.0, 1.0))(1.0)
    expected = c[:3] * c[3]
    np.testing.assert_allclose(img[8, 8, :3], expected, atol=1 / 255 + 1e-6)  # 8-bit rounding
    assert img[0, 0, :3].max() == 0.0  # missing rays show the black background


def test_bad_arguments_are_reported(tmp_path, capsys):
    assert cli.main(["render", str(tmp_path / "missing.nrrd"), "-o", str(tmp_path / "x.png")]) == 2
    assert "missing.nrrd" in capsys.readouterr().err
    assert cli.main(["render", "--tf", "nosuchpreset", "--size", "8", "-o", str(tmp_path / "x.png")]) == 2
    assert "valid:" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["render", "--model", "xray"])


def test_console_script_lists_presets():
    res = subprocess.run([sys.executable, "-m", "warpvol.cli", "presets"], capture_output=True, text=True)
    assert res.returncode == 0 and "ct_skin" in res.stdout.split()


def test_methods_lists_every_spec_with_models_and_options(capsys):
    from warpvol.renderers import registry

    assert cli.main(["methods"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == wv.methods()  # one line per registered method, in order
    assert "(models: emission_absorption, absorption, mip, minip)" in lines[wv.methods().index("splatting")]
    assert cli.main(["methods", "--options"]) == 0
    out = capsys.readouterr().out
    for spec in registry.specs():
        assert f"method={spec.name!r}" in out
        assert all(f"    {name}: default" in out for name in spec.options), spec.name


def test_render_import_path_skips_matplotlib_and_pyvista(tmp_path):
    """`warpvol render` builds its parser without Warp, and renders and writes its PNG without importing
    matplotlib, pyvista, scipy, scikit-image, numpy.ma or PIL (start-up time; a
    correctness check of the import path, not a timing), with Warp's per-process precompiled header off (it costs more than it saves in a
    process that compiles one module); the default shaded render does not import raycast_composite_kernel.
    The PNG holds the same 8-bit pixels matplotlib's imsave wrote: RGBA, alpha 255."""
    out = tmp_path / "small.png"
    code = ("import sys\n"
            "from warpvol import cli\n"
            "cli.build_parser()\n"
            "print('parser', 'warp' in sys.modules)\n"
            f"assert cli.main(['render', '--size', '16', '-o', {str(out)!r}]) == 0\n"
            "print('composite', 'warpvol.renderers.raycast_composite_kernel' in sys.modules)\n"
            f"assert cli.main(['render', '--size', '16', '--no-shading', '-o', {str(out)!r}]) == 0\n"
            "print('heavy', sorted(m for m in ('matplotlib', 'pyvista', 'vtk', 'scipy', 'skimage', 'numpy.ma',\n"
            "                                 'PIL')\n"
            "                      if m in sys.modules))\n"
            "print('warp', 'warp' in sys.modules)\n"
            "print('pch', sys.modules['warp'].config.use_precompiled_headers)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert "parser False" in lines  # the parser is built without Warp
    assert "composite False" in lines  # the default (shaded) render does not import the unshaded kernel
    assert "heavy []" in lines
    assert "warp True" in lines  # the render itself ran (Warp loaded for it)
    assert "pch False" in lines
    png = matplotlib.image.imread(out)
    assert png.shape == (16, 16, 4) and np.all(png[..., 3] == 1.0)  # RGBA, opaque over the background


def test_render_pauses_the_garbage_collector_for_the_command_only(tmp_path, monkeypatch):
    """`warpvol render` runs with Python's cyclic collector paused (start-up: Warp's import and the
    kernels' decorators build ~10^5 objects) and restores it after, also when the command fails.
    Counted: the one render sees the collector off (1 of 1 calls), the process has it on after each
    command; a caller that paused it keeps it paused."""
    from warpvol import rendering

    seen = []
    real = rendering.render

    def spy(*args, **kwargs):
        seen.append(gc.isenabled())
        return real(*args, **kwargs)

    monkeypatch.setattr(rendering, "render", spy)
    assert gc.isenabled()
    assert cli.main(["render", "--size", "16", "--no-shading", "-o", str(tmp_path / "a.png")]) == 0
    assert seen == [False] and gc.isenabled()
    assert cli.main(["render", str(tmp_path / "missing.nrrd"), "-o", str(tmp_path / "b.png")]) == 2
    assert gc.isenabled()
    gc.disable()
    try:
        assert cli.main(["render", "--size", "16", "--no-shading", "-o", str(tmp_path / "c.png")]) == 0
        assert seen == [False, False] and not gc.isenabled()
    finally:
        gc.enable()


def test_module_run_render_exits_fast_with_everything_written(tmp_path):
    """`python -m warpvol.cli render` ends with os._exit after flushing (no interpreter teardown):
    its exit status, the whole --json text on stdout, the PNG and an error's message on stderr must
    all arrive. Checked: status 0 and 2, the JSON whole to its closing brace, the PNG's 16 x 16 RGBA
    pixels, and the error line naming the missing file."""
    out = tmp_path / "fast.png"
    res = subprocess.run([sys.executable, "-m", "warpvol.cli", "render", "--size", "16", "--no-shading", "--json",
                          "-o", str(out)], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout[res.stdout.index("{"):])
    assert res.stdout.rstrip().endswith("}") and info["method"] == "raycast" and info["samples"] > 0
    assert matplotlib.image.imread(out).shape == (16, 16, 4)
    res = subprocess.run([sys.executable, "-m", "warpvol.cli", "render", str(tmp_path / "missing.nrrd"),
                          "-o", str(tmp_path / "x.png")], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and "missing.nrrd" in res.stderr


@pytest.mark.parametrize("background", [(1.0, 1.0, 1.0), None])
def test_save_png_matches_matplotlib_imsave(tmp_path, background):
    """Image.save writes PNGs with zlib; the decoded pixels equal matplotlib.image.imsave's of the same
    to_uint8 array exactly (both 8-bit RGBA: tolerance 0), with and without a background."""
    rng = np.random.default_rng(3)
    rgba = rng.uniform(0.0, 1.0, (9, 7, 4)).astype(np.float32)
    rgba[..., :3] *= rgba[..., 3:]  # premultiplied
    img = wv.Image(rgba)
    ours = matplotlib.image.imread(img.save(tmp_path / "ours.png", background=background))
    matplotlib.image.imsave(tmp_path / "mpl.png", img.to_uint8(background))
    np.testing.assert_array_equal(ours, matplotlib.image.imread(tmp_path / "mpl.png"))
    assert ours.shape == (9, 7, 4)


def test_rendered_png_is_the_api_image_bit_for_bit(tmp_path, capsys):
    """`warpvol render FILE` against the API render of the same scene (the CLI's defaults: grayscale
    over the data range, orbit 30 / 20 degrees, perspective 30 degrees, Phong, over white): the PNG
    decoded by PIL is to_uint8's array exactly (tolerance 0: the filter is undone exactly), alpha
    255, with the 100 dpi and Software chunks."""
    from PIL import Image as PILImage

    g = np.arange(20, dtype=np.float32)
    z, y, x = np.meshgrid(g, g * 1.2, g * 0.9, indexing="ij")
    data = np.exp(-((x - 9.0) ** 2 + (y - 11.0) ** 2 + (z - 8.0) ** 2) / 30.0).astype(np.float32)
    src = tmp_path / "blob.npy"
    np.save(src, data)
    out = tmp_path / "blob.png"
    assert cli.main(["render", str(src), "--size", "24", "-o", str(out)]) == 0
    vol = wv.load(src)
    tf = wv.TransferFunction.preset("grayscale", range=cli._data_range(vol))
    cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=24, height=24, view_angle=30.0)
    img = wv.render(vol, tf, cam, method="raycast", shading=wv.Phong())
    assert img.info["kernel"] == "raycast_shaded_packed_kernel"
    expected = img.to_uint8((1.0, 1.0, 1.0))
    with PILImage.open(out) as png:
        assert png.mode == "RGBA" and png.info["Software"] == "warpvol"
        assert [round(v) for v in png.info["dpi"]] == [100, 100]
        pixels = np.asarray(png)
    np.testing.assert_array_equal(pixels[..., :3], expected)  # tolerance 0
    assert (pixels[..., 3] == 255).all() and expected.std() > 1.0  # a real image, not a flat one
    np.testing.assert_array_equal(matplotlib.image.imread(out)[..., :3] * 255.0, expected)  # tolerance 0


def test_default_render_loads_its_kernel_module_on_a_thread(tmp_path):
    """The packed shaded module is loaded ahead on a thread exactly where the render will run it,
    and nowhere else (the scenes that take another kernel start no thread)."""
    from warpvol import _device
    from warpvol.renderers import raycast_shaded_packed_kernel as packed

    vol = wv.assets.load_asset(cli.DEFAULT_ASSET)
    args = cli.build_parser().parse_args(["render"])
    thread = cli._load_default_module(args, vol)
    assert thread is not None
    thread.join(timeout=600)
    assert not thread.is_alive() and _device.module_loaded(packed.raycast_shaded_packed_kernel)
    for extra in (["--model", "mip"], ["--no-shading"], ["--interpolation", "nearest"], ["--method", "shearwarp"],
                  ["--classification", "pre"], ["--compositing", "back_to_front"], ["--device", "cuda:0"]):
        assert cli._load_default_module(cli.build_parser().parse_args(["render", *extra]), vol) is None, extra
    holed = vol.data.astype(np.float32).copy()
    holed[0, 0, 0] = np.nan  # invalid voxels: no gradient volume, the general shaded kernel
    assert cli._load_default_module(args, wv.Volume(holed)) is None


_RENDER_CONFIGS = ([], ["--no-shading"], ["--model", "mip"], ["--model", "isosurface"], ["--classification", "pre"],
                   ["--model", "absorption"])


@pytest.mark.parametrize("extra", _RENDER_CONFIGS, ids=lambda e: " ".join(e) or "default")
def test_render_modules_are_the_modules_the_render_loads(tmp_path, monkeypatch, extra):
    """`warpvol render` preloads, all at once, exactly the Warp modules its render then loads (the
    set of module names compared, tolerance: equal sets): one for the default, unshaded and MIP
    renders, two for an isosurface (gradient volume + general kernel), three pre-classified."""
    from warpvol import _device

    predicted, loaded = [], set()
    real_load, real_preload = _device.load_module, _device.preload

    def load(module, device):
        loaded.add(module.name)
        return real_load(module, device)

    def preload(modules, device="cpu"):
        modules = list(modules)
        predicted.extend(m.name for m in modules)
        return real_preload(modules, device)

    monkeypatch.setattr(_device, "load_module", load)
    monkeypatch.setattr(_device, "preload", preload)
    assert cli.main(["render", "--size", "16", "-o", str(tmp_path / "a.png"), *extra]) == 0
    assert len(predicted) == len(set(predicted)) >= 1
    assert set(predicted) == loaded, (predicted, loaded)


def test_render_modules_of_other_methods_and_devices_are_empty():
    """Only CPU ray casts are preloaded: another method, or a device other than the CPU, gets []."""
    vol = wv.assets.load_asset(cli.DEFAULT_ASSET)
    tf = wv.TransferFunction.preset("ct_skin", range=cli._data_range(vol))
    cam = wv.Camera.orbit(vol, width=16, height=16)
    assert cli.render_modules(vol, tf, cam, "shearwarp", {"model": "emission_absorption"}) == []
    assert cli.render_modules(vol, tf, cam, "raycast", {"model": "emission_absorption", "device": "cuda:0"}) == []
    assert len(cli.render_modules(vol, tf, cam, "raycast", {"model": "emission_absorption"})) == 1


def test_render_options_of_methods_without_shading_or_step(tmp_path, monkeypatch):
    """The defaults `warpvol render` adds (shading for emission-absorption, step / threads / device left
    at their defaults) go only to a method that has the option: shear-warp gets neither shading nor
    step, and its options pass the registry's check; an explicit --step is still its error."""
    from warpvol import rendering
    from warpvol.renderers import registry

    seen = []
    monkeypatch.setattr(rendering, "render", lambda vol, tf, cam, method, **o: seen.append((method, o)) or 1 / 0)
    with pytest.raises(ZeroDivisionError):
        cli.main(["render", "--method", "shearwarp", "--size", "16", "-o", str(tmp_path / "a.png")])
    method, options = seen[0]
    assert method == "shearwarp" and "shading" not in options and "step" not in options
    assert registry.get("shearwarp").check_given(options) == "emission_absorption"
    monkeypatch.undo()  # the real render: an explicit step is shear-warp's ValueError (exit status 2)
    assert cli.main(["render", "--method", "shearwarp", "--step", "0.5", "-o", str(tmp_path / "b.png")]) == 2


def test_import_warpvol_loads_no_renderer_warp_or_matplotlib():
    """`import warpvol` imports neither Warp nor matplotlib nor any renderer or kernel module (asserted
    on sys.modules in a fresh interpreter)."""
    code = ("import sys, warpvol\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('warp', 'matplotlib', 'pyvista', 'PIL')\n"
            "             or m.startswith(('warpvol.kernels', 'warpvol.renderers.raycast', 'warpvol.renderers.shear',\n"
            "                              'warpvol.renderers.splat', 'warpvol.renderers.slicing'))))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


_PRELOAD_CODE = """
import json, sys, time
from warp._src import build
from warpvol import _device
from warpvol.kernels import classification, macrocells
wp = _device.warp()
wp.config.use_precompiled_headers = False
spans, real = {}, build.build_cpu
def timed(obj_path, *a, **k):
    t0 = time.perf_counter(); real(obj_path, *a, **k); spans[obj_path] = (t0, time.perf_counter())
build.build_cpu = timed
mods = [classification.classify_kernel.module, macrocells.minmax_kernel.module]
if sys.argv[1] == "concurrent":
    for t in _device.preload(mods):
        t.join()
else:
    for m in mods:
        _device.load_module(m, "cpu")
assert _device.module_loaded(classification.classify_kernel) and _device.module_loaded(macrocells.minmax_kernel)
print(json.dumps(sorted(spans.values())))
"""


def test_preload_compiles_modules_side_by_side_into_the_same_objects(tmp_path):
    """`_device.preload` compiles two modules at once (their native compiles overlap in time: an order
    check, not a timing) into the same object files, byte for byte, as loading them one after the
    other, each in an empty kernel cache: so the images are the sequential path's bit for bit."""
    import os
    from pathlib import Path

    objects = {}
    for mode in ("concurrent", "sequential"):
        cache = tmp_path / mode
        env = dict(os.environ, WARP_CACHE_PATH=str(cache), WARPVOL_KERNELS="off")
        res = subprocess.run([sys.executable, "-c", _PRELOAD_CODE, mode], capture_output=True, text=True, env=env)
        assert res.returncode == 0, res.stderr
        spans = json.loads(res.stdout.strip().splitlines()[-1])
        assert len(spans) == 2  # both modules compiled, nothing came from a cache
        if mode == "concurrent":
            assert spans[1][0] < spans[0][1]  # the second compile started before the first one ended
        else:
            assert spans[1][0] >= spans[0][1]
        objects[mode] = {str(p.relative_to(cache)): p.read_bytes() for p in Path(cache).rglob("*.o")}
    assert sorted(objects["concurrent"]) == sorted(objects["sequential"]) and len(objects["concurrent"]) == 2
    assert objects["concurrent"] == objects["sequential"]


@pytest.mark.parametrize("scene", ["forward", "holed", "nearest"])
def test_raycast_kernel_modules_are_the_modules_a_render_loads(monkeypatch, scene):
    """`raycast_route.kernel_modules` (the list `warpvol render` preloads, from the render's own routing,
    `raycast_route.kernel_route`) names exactly the Warp modules `wv.render` then loads, for scenes the
    command-line test does not reach: direct forward differences (the general shaded kernel), a
    volume with invalid voxels (its macro-cell grid first), nearest reconstruction unshaded
    (tolerance: equal sets of module names)."""
    from warpvol import _device
    from warpvol.renderers import raycast_route

    data = np.asarray(wv.assets.load_asset(cli.DEFAULT_ASSET).data, dtype=np.float32)[::4, ::4, ::4].copy()
    options = {"shading": wv.Phong(), "gradient": "forward"}
    if scene == "holed":
        data[0, 0, 0] = np.nan
        options = {"shading": wv.Phong()}
    elif scene == "nearest":
        options = {"interpolation": "nearest"}
    vol = wv.Volume(data)
    tf = wv.TransferFunction.preset("ct_skin", range=cli._data_range(vol))
    cam = wv.Camera.orbit(vol, width=8, height=8)
    predicted = {m.name for m in raycast_route.kernel_modules(vol, tf, cam, options)}
    loaded, real_load = set(), _device.load_module

    def load(module, device):
        loaded.add(module.name)
        return real_load(module, device)

    monkeypatch.setattr(_device, "load_module", load)
    wv.render(vol, tf, cam, **options)
    assert predicted == loaded and predicted, (predicted, loaded)


def test_default_render_kernel_compiles_as_one_copy():
    """Warp 1.20 compiles a 1-D CPU kernel whose arrays are all 1-D twice, the second copy with
    compile-time array strides (``wp_linear_contiguous``). The default render's kernel is launched
    2-D, ``(threads, 1)``, and loads through ``flat_loads.vec4_at``, so it compiles once: 0.70-0.76 of
    the two copies' compile CPU, the frame unchanged (docs/conventions.md, "Start-up"). Exact: the
    predicate Warp applies must say no copy (skipped on a Warp without that predicate)."""
    from warp._src import codegen

    from warpvol import _device
    from warpvol.renderers import raycast_shaded_packed_kernel as packed

    candidate = getattr(codegen, "cpu_linear_contiguous_specialization_candidate", None)
    if candidate is None:
        pytest.skip("this Warp makes no contiguous-stride copy of a kernel")
    kernel = packed.raycast_shaded_packed_kernel
    _device.load_module(kernel.module, "cpu")  # builds the kernel's adjoint record (its tid and arrays)
    assert kernel.adj.kernel_dim == 2 and not candidate(kernel.adj, 1)
