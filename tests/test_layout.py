"""The package layout (issue 14): moved modules, their old import paths, and rules over every module.

- Every old path in ``warpvol._compat.MOVED`` imports, in each way a caller may spell it, to the very
  module object of its new path, with a ``DeprecationWarning`` that names the new path and points at
  the importing line; the public names work through it. The short names of moved modules
  (``wv.scenes``, ``from warpvol import bench``: ``warpvol._MODULES``) stay public and quiet.
- The modules that became packages (``warpvol.reference``, ``warpvol.indirect``,
  ``warpvol.distributed``) keep every public name of the old module.
- warpvol itself never imports an old path.
- No module is over ``MAX_LINES`` lines, and none has a function-local ``import warpvol`` (the
  allow-lists below are empty).
"""

import ast
import importlib
import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import warpvol as wv
from warpvol import _compat

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "warpvol"
MAX_LINES = 800

# Known offenders (path -> why): empty since the layout of issue 14 is done, and they stay empty
# (test_allow_lists_are_empty); test_allow_lists_are_current names rows that are no longer needed.
# Modules over MAX_LINES lines
LONG_MODULES = {
}

# Modules with a function-local `import warpvol ...`
LOCAL_WARPVOL_IMPORTS = {
}

# Every public name of the former modules warpvol/reference.py and warpvol/indirect.py
REFERENCE_NAMES = ["render", "render_arrays", "integrate_ray", "converged", "preintegration_table",
                   "extinction_integral", "default_light_direction", "ray_box", "segments", "ReferenceResult",
                   "MODELS", "BISECTION_STEPS", "INTERPOLATIONS", "CLASSIFICATIONS", "COMPOSITINGS",
                   "GRADIENTS", "CHUNK", "SCATTERING_CHUNK", "SHADOW_BATCH", "MAX_SEGMENTS", "KINK_LIMIT",
                   "OPTIONS"]
INDIRECT_NAMES = ["isosurface", "surface_area", "surface_distance", "SurfaceDistance", "BACKENDS", "INVALID_MODES"]
# ... and of the former module warpvol/distributed.py
DISTRIBUTED_NAMES = ["render_distributed", "render_series", "supported_methods", "OPTIONS", "segment_ranges"]
# Public names of moved modules that callers use (other rows of MOVED: the new module's __all__,
# else the functions and classes it defines)
MOVED_NAMES = {"warpvol.peers": ["render_vtk", "offscreen_available", "offscreen_plotter", "MAPPERS",
                                 "FIXED_POINT_TERMINATION"],
               "warpvol.mesh_render": ["render_mesh"],
               # __all__ incomplete: the names outside scripts (and the tests) import besides it
               "warpvol.volume": ["Volume", "MIN_SPACING", "MAX_SPACING", "MAX_ANISOTROPY", "MAX_ORIGIN_IN_VOXELS"],
               "warpvol.transfer": ["TransferFunction", "OPAQUE_OPTICAL_DEPTH", "TABLE_SIZE", "extinction_from_opacity",
                                    "srgb_to_linear", "linear_to_srgb"],
               "warpvol.lighting": ["Phong", "default_light_direction"],
               "warpvol.comparison": ["compare", "default_iso_level", "REFERENCES", "DEFAULT_BACKGROUND"],
               "warpvol.distributed_kernel": ["over_kernel", "fold_kernel", "projection_kernel"],
               "warpvol.auto": [*importlib.import_module("warpvol.analysis.auto").__all__, "OPTIONS", "MODELS"],
               "warpvol.bench": [*importlib.import_module("warpvol.studies.bench").__all__, "format_table",
                                 "format_sweep", "MEMORY_NOTE", "DEFAULT_SIZE", "DEFAULT_IMAGE"],
               "warpvol.stability": [*importlib.import_module("warpvol.studies.stability").__all__,
                                     "format_summary"]}
# Old module paths whose short name stays public (wv.scenes, `from warpvol import scenes`): only the
# dotted import (import warpvol.scenes) is deprecated
PUBLIC_SHORT = sorted(o for o in _compat.MOVED if o.rpartition(".")[0] == "warpvol" and o.rpartition(".")[2] in wv._MODULES)


def _modules():
    """``(relative path, dotted name)`` of every module of the package."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT)
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((rel.as_posix(), ".".join(parts)))
    return out


@pytest.fixture
def forget():
    """Forget the old paths (sys.modules and the parent's attribute) before and after a test, so that
    the first import of each happens inside the test."""
    def clear():
        for old in _compat.MOVED:
            sys.modules.pop(old, None)
            parent, _, child = old.rpartition(".")
            if child in vars(sys.modules.get(parent, object)):
                delattr(sys.modules[parent], child)
    clear()
    yield
    clear()


def _one_warning(record, new):
    dep = [w for w in record if issubclass(w.category, DeprecationWarning)]
    assert len(dep) == 1, [str(w.message) for w in record]
    message = str(dep[0].message)
    assert new in message and "removed in the next release" in message, message
    assert Path(dep[0].filename).resolve() == Path(__file__).resolve(), dep[0].filename  # the importing line
    return message


# --- old import paths -----------------------------------------------------------------------------
def test_moved_table_points_at_real_modules():
    assert _compat.MOVED
    for old, new in _compat.MOVED.items():
        assert old.startswith("warpvol.") and new.startswith("warpvol.") and old != new
        assert new not in _compat.MOVED  # no chains: a later move rewrites the row
        assert importlib.util.find_spec(new) is not None, new
        assert not (ROOT / (old.replace(".", "/") + ".py")).exists(), f"{old} was moved but its file is back"


@pytest.mark.parametrize("old", sorted(_compat.MOVED))
def test_old_path_import_module(forget, old):
    new = _compat.MOVED[old]
    with pytest.warns(DeprecationWarning) as record:
        mod = importlib.import_module(old)
    assert _one_warning(record, new).startswith(f"{old} has moved to {new}")
    assert mod is importlib.import_module(new)
    assert sys.modules[old] is sys.modules[new]
    assert mod.__name__ == new and mod.__spec__.name == new  # the moved module is untouched
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert importlib.import_module(old) is mod  # once imported, the old path is quiet


@pytest.mark.parametrize("old", sorted(_compat.MOVED))
def test_old_path_import_statement(forget, old):
    new = _compat.MOVED[old]
    ns = {}
    with pytest.warns(DeprecationWarning) as record:
        exec(compile(f"import {old} as mod", __file__, "exec"), ns)
    _one_warning(record, new)
    assert ns["mod"] is importlib.import_module(new)


@pytest.mark.parametrize("old", sorted(set(_compat.MOVED) - set(PUBLIC_SHORT)))
def test_old_path_from_package_import(forget, old):
    parent, _, child = old.rpartition(".")
    new = _compat.MOVED[old]
    ns = {}
    with pytest.warns(DeprecationWarning) as record:
        exec(compile(f"from {parent} import {child} as mod", __file__, "exec"), ns)
    _one_warning(record, new)
    assert ns["mod"] is importlib.import_module(new)


@pytest.mark.parametrize("old", sorted(o for o in _compat.MOVED if o.rpartition(".")[0] == "warpvol"
                                        and o not in PUBLIC_SHORT))
def test_old_path_attribute(forget, old):
    """``wv.peers``: warpvol.__getattr__ serves the old names of modules that were directly in warpvol/."""
    parent, _, child = old.rpartition(".")
    new = _compat.MOVED[old]
    with pytest.warns(DeprecationWarning) as record:
        mod = getattr(sys.modules[parent], child)  # wv.peers
    _one_warning(record, new)
    assert mod is importlib.import_module(new)
    assert getattr(sys.modules[parent], child) is mod


@pytest.mark.parametrize("name", sorted(wv._MODULES))
def test_public_short_names_are_quiet(forget, name):
    """``wv.scenes`` and ``from warpvol import scenes`` stay public names of the moved modules: no warning,
    the new module itself; ``import warpvol.scenes`` (the old dotted path) still warns."""
    new = importlib.import_module(f"warpvol.{wv._MODULES[name]}")
    ns = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert getattr(wv, name) is new
        exec(compile(f"from warpvol import {name} as mod", __file__, "exec"), ns)
    assert ns["mod"] is new
    old = f"warpvol.{name}"
    if old in _compat.MOVED:
        assert _compat.MOVED[old] == new.__name__
        with pytest.warns(DeprecationWarning) as record:
            exec(compile(f"import {old}", __file__, "exec"), ns)
        _one_warning(record, new.__name__)
        assert sys.modules[old] is new and getattr(wv, name) is new
    else:
        assert new.__name__ == old  # a module that did not move


@pytest.mark.parametrize("old", sorted(_compat.MOVED))
def test_old_path_from_module_import_names(forget, old):
    new = _compat.MOVED[old]
    mod = importlib.import_module(new)
    names = MOVED_NAMES.get(old) or list(getattr(mod, "__all__", ())) or sorted(
        n for n, v in vars(mod).items() if not n.startswith("_") and getattr(v, "__module__", None) == new)
    if not names:
        pytest.skip(f"{new} defines no public names; list the ones callers use in MOVED_NAMES")
    ns = {}
    with pytest.warns(DeprecationWarning) as record:
        exec(compile(f"from {old} import {', '.join(names)}", __file__, "exec"), ns)
    _one_warning(record, new)
    for name in names:
        assert ns[name] is getattr(mod, name), name


def test_old_path_with_warnings_as_errors_leaves_nothing_behind(forget):
    old = "warpvol.peers"
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        with pytest.raises(DeprecationWarning, match="warpvol.indirect.peers"):
            importlib.import_module(old)
    assert old not in sys.modules and "peers" not in vars(wv)


def test_peers_through_the_old_path_render(forget):
    """The old spelling of the VTK peer still works end to end (its public names, not only the import)."""
    with pytest.warns(DeprecationWarning):
        from warpvol import peers
    from warpvol.indirect import peers as new

    assert peers is new
    assert peers.FIXED_POINT_TERMINATION == pytest.approx(1.0 - 255.0 / 32767.0)
    assert peers.MAPPERS == ("fixed_point", "gpu", "smart")
    with pytest.raises(ValueError, match="fixed_point"):
        vol = wv.Volume(np.zeros((4, 4, 4), np.float32))
        tf = wv.TransferFunction([(0.0, 1.0, 1.0, 1.0, 0.0), (1.0, 1.0, 1.0, 1.0, 0.9)])
        peers.render_vtk(vol, tf, wv.Camera.orbit(vol, width=4, height=4), mapper="cuda")


@pytest.mark.parametrize("old", ["warpvol.bench", "warpvol.stability", "warpvol.distributed_bench"])
def test_old_path_runs_with_python_m(old, tmp_path):
    """``python -m warpvol.bench`` runs the moved command (its own ``sys.argv``), with a
    DeprecationWarning shown by default that names the new ``python -m`` line."""
    new = _compat.MOVED[old]
    res = subprocess.run([sys.executable, "-m", old, "--help"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"usage: python -m {new}" in res.stdout
    assert "DeprecationWarning" in res.stderr and f"run python -m {new} instead" in res.stderr
    res = subprocess.run([sys.executable, "-m", old, "--no-such-option"], capture_output=True, text=True,
                         cwd=tmp_path)
    assert res.returncode == 2 and "unrecognized arguments: --no-such-option" in res.stderr


def test_unknown_attribute_still_raises():
    with pytest.raises(AttributeError, match="no attribute 'not_a_module'"):
        wv.not_a_module  # noqa: B018
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("warpvol.not_a_module")


# --- packages that replaced modules --------------------------------------------------------------
def test_reference_package_keeps_every_public_name():
    from warpvol import reference
    from warpvol.reference import field, integrator, options, preintegration

    assert reference.__file__.endswith("__init__.py")
    for name in REFERENCE_NAMES:
        assert hasattr(reference, name), name
    assert set(reference.__all__) <= set(REFERENCE_NAMES)
    assert wv.reference is reference
    assert reference.render is integrator.render and reference.MODELS is options.MODELS
    assert reference.preintegration_table is preintegration.preintegration_table
    assert field.Field.__module__ == "warpvol.reference.field"
    assert "Choices where ``docs/integrator.md`` is silent" in reference.__doc__  # the notes stay with the package


def test_indirect_package_keeps_every_public_name():
    import warpvol.indirect as indirect
    from warpvol.indirect import mesh_render, surfaces

    for name in INDIRECT_NAMES:
        assert getattr(indirect, name) is getattr(surfaces, name), name
    for name in ("isosurface", "surface_area", "surface_distance"):
        assert getattr(wv, name) is getattr(surfaces, name)
        assert callable(getattr(indirect, name))  # the function, not a submodule of that name
    assert wv.render_mesh is mesh_render.render_mesh is indirect.render_mesh


def test_distributed_package_keeps_every_public_name():
    import warpvol.distributed as distributed
    from warpvol.distributed import composite_kernel, dask_render

    assert distributed.__file__.endswith("__init__.py")
    for name in DISTRIBUTED_NAMES:
        assert getattr(distributed, name) is getattr(dask_render, name), name
    assert set(distributed.__all__) <= set(DISTRIBUTED_NAMES)
    assert wv.render_distributed is dask_render.render_distributed and wv.render_series is dask_render.render_series
    assert wv.distributed is distributed
    assert composite_kernel.over_kernel.key  # a Warp kernel, found by its new module


def test_mesh_render_and_peers_share_one_offscreen_window():
    from warpvol.indirect import mesh_render, offscreen, peers

    assert peers.offscreen_plotter is offscreen.offscreen_plotter
    for mod in (mesh_render, peers):
        assert mod.read_rgba is offscreen.read_rgba and mod.unit_rgb is offscreen.unit_rgb
        assert not hasattr(mod, "_read_rgba") and not hasattr(mod, "_unit_rgb")


# --- warpvol never uses an old path --------------------------------------------------------------
def _imported_names(path, dotted):
    """Absolute dotted names a module imports (``from a import b`` gives ``a`` and ``a.b``)."""
    tree = ast.parse(path.read_text())
    package = dotted if path.name == "__init__.py" else dotted.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return out


def test_package_imports_no_old_path():
    bad = [f"{rel}:{line}: {name}" for rel, dotted in _modules()
           for line, name in _imported_names(ROOT / rel, dotted) if name in _compat.MOVED]
    assert not bad, "warpvol imports old paths (use the new ones):\n" + "\n".join(bad)


def test_importing_every_module_goes_nowhere_near_the_hook():
    code = ("import importlib, sys, warnings\n"
            "from warpvol import _compat\n"
            "with warnings.catch_warnings(record=True) as record:\n"
            "    warnings.simplefilter('always')\n"
            f"    for name in {[d for _, d in _modules()]!r}:\n"
            "        importlib.import_module(name)\n"
            "moved = [str(w.message) for w in record if 'has moved to' in str(w.message)]\n"
            "assert not moved, moved\n"
            "old = sorted(set(_compat.MOVED) & set(sys.modules))\n"
            "assert not old, old\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]


def test_import_warpvol_installs_the_hook_and_nothing_heavy():
    code = ("import sys, warpvol\n"
            "from warpvol import _compat\n"
            "assert sum(isinstance(f, _compat._Finder) for f in sys.meta_path) == 1\n"
            "_compat.install()\n"
            "assert sum(isinstance(f, _compat._Finder) for f in sys.meta_path) == 1\n"
            "loaded = {'pyvista', 'vtkmodules', 'warp', 'warpvol.indirect', 'warpvol.reference'} & set(sys.modules)\n"
            "assert not loaded, sorted(loaded)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]


# --- rules over every module ---------------------------------------------------------------------
def test_no_module_over_max_lines():
    lines = {rel: len((ROOT / rel).read_text().splitlines()) for rel, _ in _modules()}
    long = {rel: n for rel, n in lines.items() if n > MAX_LINES and rel not in LONG_MODULES}
    assert not long, f"modules over {MAX_LINES} lines (split them along their concepts): {long}"


def _local_warpvol_imports(path):
    tree = ast.parse(path.read_text())
    hits = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "warpvol" for a in node.names):
                    hits.add(f"{fn.name}:{node.lineno}")
    return sorted(hits)


def test_no_function_local_import_warpvol():
    found = {rel: _local_warpvol_imports(ROOT / rel) for rel, _ in _modules()}
    found = {rel: hits for rel, hits in found.items() if hits}
    new = {rel: hits for rel, hits in found.items() if rel not in LOCAL_WARPVOL_IMPORTS}
    assert not new, f"function-local `import warpvol` (use the package's relative imports): {new}"


def test_allow_lists_are_current():
    """Rows of the allow-lists that are no longer needed are reported (as a skip: a module fixed by
    work in progress must not fail this file), so that the lists only shrink."""
    stale = [f"LONG_MODULES[{rel!r}]" for rel in LONG_MODULES
             if not (ROOT / rel).exists() or len((ROOT / rel).read_text().splitlines()) <= MAX_LINES]
    stale += [f"LOCAL_WARPVOL_IMPORTS[{rel!r}]" for rel in LOCAL_WARPVOL_IMPORTS
              if not (ROOT / rel).exists() or not _local_warpvol_imports(ROOT / rel)]
    if stale:
        pytest.skip("allow-list rows no longer needed, remove them: " + ", ".join(stale))


def test_allow_lists_are_empty():
    """Issue 14 is done: every module is under MAX_LINES lines and none imports warpvol inside a function."""
    assert LONG_MODULES == {} and LOCAL_WARPVOL_IMPORTS == {}
