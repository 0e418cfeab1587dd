"""A plain (non-editable) install works the way a user meets it.

The checkout's package sources are built into a wheel (``pip wheel --no-deps --no-build-isolation``:
nothing is downloaded), installed into a fresh venv made with ``--system-site-packages`` (so the
dependencies come from this test environment) and used from a temporary directory, far from the
checkout: the presets, the default volume, ``warpvol render`` and ``warpvol compare`` must all work
from package data alone. Warm kernel cache: about 15 s; the subprocess timeouts only guard against a
hang (they are 10x a cold start on 2 cores, not a speed requirement).
"""

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import warpvol as wv

ROOT = Path(__file__).resolve().parents[1]
CLI_MODULE = "warpvol.renderers.raycast_shaded_packed_kernel"  # the only module the default `warpvol render` compiles
HANG_GUARD = 300  # seconds per command; a cold start of the slowest one takes about 20 s on 2 cores


def _run(cmd, cwd, env):
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=HANG_GUARD)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """``(venv python, venv bin dir, wheel path, env)`` with the wheel of the checkout installed."""
    tmp = tmp_path_factory.mktemp("install")
    # Build from a copy of the sources: an in-tree build would write build/ and *.egg-info into the
    # checkout (shared with other work) and could pick up stale files from an earlier build/.
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", *(p.name for p in ROOT.glob("LICENSE*"))):
        shutil.copy2(ROOT / name, src / name)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    shipped = ROOT / "warpvol" / "data"  # the checkout's own shipped objects (if built) stay out

    def ignore(folder, names):
        return set(skip(folder, names)) | ({"kernels"} if Path(folder) == shipped else set())

    shutil.copytree(ROOT / "warpvol", src / "warpvol", ignore=ignore)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "WARPVOL_ASSETS", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"  # WARP_CACHE_PATH, when set, is inherited: kernels compiled once serve both
    try:
        import wheel  # noqa: F401  (setuptools < 70.1 needs it for --no-build-isolation)
    except ImportError:
        pytest.fail("building a wheel without build isolation needs the `wheel` package: "
                    "install the test extras, python3 -m pip install -e \".[test]\"")
    # the release step, from the copied sources: the CLI's module (precompiled header off, as the CLI
    # renders; from this environment's kernel cache where it holds the object already)
    build = (f"from warpvol import kernel_store; kernel_store.build({str(src / 'warpvol' / 'data' / 'kernels')!r}, "
             f"[{CLI_MODULE!r}], precompiled_headers=(False,))")
    _run([sys.executable, "-c", build], tmp, dict(env, PYTHONPATH=str(src)))
    dist = tmp / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
          "-w", dist, src], tmp, env)
    (whl,) = dist.glob("warpvol-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", venv], tmp, env)
    py, bindir = venv / "bin" / "python", venv / "bin"
    if sys.prefix != sys.base_prefix:
        # tests running in a venv: --system-site-packages reaches the base interpreter, not this venv
        purelib = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp, env).strip())
        (purelib / "_outer_site.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    # pip (from the system site-packages) installs into the venv; the editable warpvol of this test
    # environment stays where it is, shadowed by the venv's own site-packages
    _run([py, "-m", "pip", "install", "--no-deps", "--force-reinstall", "--no-index", "-q", whl], tmp, env)
    return py, bindir, whl, env


def test_wheel_contains_the_run_time_data(installed):
    _, _, whl, _ = installed
    names = set(zipfile.ZipFile(whl).namelist())
    presets = {f"warpvol/scene/presets/{p.name}" for p in (ROOT / "warpvol" / "scene" / "presets").glob("*.json")}
    assert presets and presets <= names
    for need in ("warpvol/scene/presets/README.md", "warpvol/analysis/auto_calibration.json", f"warpvol/data/{wv.assets.DEFAULT}",
                 "warpvol/data/LICENSE", "warpvol/data/README.md",
                 "warpvol/data/sim_neghip_64x64x64_uint8.nhdr", "warpvol/data/sim_neghip_64x64x64_uint8.raw"):
        assert need in names, need
    assert not any(n.startswith(("assets/", "tests/", "tutorials/")) for n in names)


def test_installed_package_finds_presets_and_default_volume_anywhere(installed, tmp_path):
    py, _, _, env = installed
    code = """if True:
        import json, warpvol as wv
        tf = wv.TransferFunction.preset("ct_skin", range=(0.0, 3926.0))
        vol = wv.assets.load_asset()
        neghip = wv.assets.load_asset("sim_neghip_64x64x64_uint8")  # the benchmark's --quick scene
        try:
            wv.assets.path("mra_carotid")  # an example volume: only in a checkout's assets/
            missing = None
        except ValueError as e:
            missing = str(e)
        print(json.dumps({"file": wv.__file__, "presets": wv.TransferFunction.presets(),
                          "default": str(wv.assets.path()), "shape": list(vol.shape),
                          "calibration": str(wv.auto.CALIBRATION_FILE), "calibrated": bool(wv.auto.calibration()),
                          "tf_points": len(tf.points), "missing": missing, "neghip": list(neghip.shape),
                          "neghip_path": str(wv.assets.path("sim_neghip_64x64x64_uint8"))}))
    """
    out = json.loads(_run([py, "-c", code], tmp_path, env).strip().splitlines()[-1])
    venv = py.parent.parent
    file = Path(out["file"])
    assert file.is_relative_to(venv) and not file.is_relative_to(ROOT), file  # the wheel, not the checkout
    assert out["presets"] == wv.TransferFunction.presets() and out["presets"]  # the checkout's list
    assert out["tf_points"] > 0
    assert Path(out["default"]).is_relative_to(venv) and out["shape"] == [93, 64, 64]
    assert Path(out["calibration"]).is_relative_to(venv) and out["calibrated"]
    # the benchmark's neghip ships too (warpvol bench --quick after a plain install)
    assert Path(out["neghip_path"]).is_relative_to(venv) and out["neghip"] == [64, 64, 64]
    # the error names every directory it looked in
    assert "unknown asset 'mra_carotid'" in out["missing"] and "does not exist" in out["missing"]
    assert str(file.parent / "data") in out["missing"]


def test_installed_cli_render_and_compare_from_a_temporary_directory(installed, tmp_path):
    import matplotlib.image

    _, bindir, _, env = installed
    exe = bindir / "warpvol"
    assert exe.is_file()
    out = _run([exe, "render", "--size", "32", "-o", "x.png"], tmp_path, env)
    assert "ct_head_headsq" in out
    img = matplotlib.image.imread(tmp_path / "x.png")
    assert img.shape[:2] == (32, 32)
    assert np.mean(img[10:22, 10:22, :3]) < 0.97 and img[..., :3].std() > 0.02  # the head, not blank white

    _run([exe, "compare", "--size", "24", "--quiet", "-o", "c.png"], tmp_path, env)
    fig = matplotlib.image.imread(tmp_path / "c.png")
    assert fig.ndim == 3 and min(fig.shape[:2]) > 100 and fig[..., :3].std() > 0.05  # a real figure
    numbers = json.loads((tmp_path / "c.json").read_text())
    assert numbers["scene"]["volume"] == "ct_head_headsq" and numbers["scene"]["image_size"] == [24, 24]
    assert numbers["methods"] and all(n["ok"] for n in numbers["methods"].values()), numbers["methods"]


def test_installed_wheel_renders_cold_without_compiling(installed, tmp_path):
    """The wheel carries the CLI module's shipped object (x86-64-v3 on such a host: any such host finds
    it), and a default `warpvol render` with an empty kernel cache loads it: no object or source is
    compiled into the cache, and the image is the head."""
    import matplotlib.image

    _, bindir, whl, env = installed
    objects = [n for n in zipfile.ZipFile(whl).namelist() if n.startswith("warpvol/data/kernels/")]
    assert any(n.endswith(".o") and CLI_MODULE in n for n in objects), objects
    assert any(n.endswith(".meta") for n in objects)
    cache = tmp_path / "empty-cache"
    cache.mkdir()
    out = _run([bindir / "warpvol", "render", "--size", "32", "-o", "x.png"], tmp_path,
               dict(env, WARP_CACHE_PATH=str(cache)))
    assert "ct_head_headsq" in out
    compiled = [p.name for p in cache.rglob("*") if p.suffix in (".o", ".cpp")]
    assert compiled == [], compiled  # nothing compiled: the shipped object was loaded
    img = matplotlib.image.imread(tmp_path / "x.png")
    assert img.shape[:2] == (32, 32) and np.mean(img[10:22, 10:22, :3]) < 0.97  # the head, not blank white
