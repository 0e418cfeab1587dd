"""Old import paths of moved modules, kept working for one release.

``MOVED`` maps each old dotted module name to its new one; later moves add rows. A package whose
name did not change (``warpvol.indirect``, ``warpvol.reference``, ``warpvol.distributed``: the old
modules became packages that re-export their public names) needs no row. The short names
``wv.scenes``, ``wv.bench``, ... of moved modules stay public (``warpvol._MODULES``): only the old
dotted paths (``import warpvol.scenes``) warn.

:func:`install` (called by ``warpvol/__init__``; it imports nothing and does nothing else) puts a
finder first on ``sys.meta_path`` that answers only for the names in ``MOVED`` (first, so that the
path finder cannot load a second copy of a moved submodule under its old name). Importing an old path then issues a ``DeprecationWarning`` naming the new path
(attributed to the importing line), imports the new module, and binds that very module object under
the old name in ``sys.modules`` and as an attribute of the parent package, so ``import
warpvol.peers``, ``from warpvol.peers import render_vtk``, ``from warpvol import peers`` and
``wv.peers`` (``warpvol.__getattr__`` calls :func:`load`) all give ``warpvol.indirect.peers``
itself. The warning comes with the first use of an old path in a process; later imports find the
module in ``sys.modules``. ``python -m warpvol.bench`` (an old path run as a command) warns and runs
the new module as ``__main__``.

warpvol itself never imports an old path (``tests/test_layout.py`` checks).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

from ._deprecate import warn

#: Old dotted module name -> new dotted module name.
MOVED = {
    "warpvol.mesh_render": "warpvol.indirect.mesh_render",
    "warpvol.peers": "warpvol.indirect.peers",
    # the methods' shared option table and scene set-up became public modules of warpvol.renderers
    "warpvol.renderers._options": "warpvol.renderers.options",
    "warpvol.renderers._scene": "warpvol.renderers.scene_params",
    # the scene objects: warpvol.scene
    "warpvol.volume": "warpvol.scene.volume",
    "warpvol.camera": "warpvol.scene.camera",
    "warpvol.transfer": "warpvol.scene.transfer",
    "warpvol.image": "warpvol.scene.image",
    "warpvol.lighting": "warpvol.scene.lighting",
    "warpvol.color": "warpvol.scene.color",
    # scoring renders: warpvol.analysis
    "warpvol.scenes": "warpvol.analysis.scenes",
    "warpvol.metrics": "warpvol.analysis.metrics",
    "warpvol.auto": "warpvol.analysis.auto",
    "warpvol.comparison": "warpvol.analysis.comparison",
    # warpvol.distributed became a package (its names stay); its kernels moved into it
    "warpvol.distributed_kernel": "warpvol.distributed.composite_kernel",
    # measurements over many renders: warpvol.studies
    "warpvol.bench": "warpvol.studies.bench",
    "warpvol.stability": "warpvol.studies.stability",
    "warpvol.distributed_bench": "warpvol.studies.distributed_bench",
}


def load(old):
    """Warn that ``old`` moved, import its new module and bind it under ``old``; return the module.

    Parameters
    ----------
    old : str
        An old dotted module name, a key of ``MOVED``.

    Returns
    -------
    module
        The new module, now also ``sys.modules[old]`` and an attribute of the old parent package.
    """
    new = MOVED[old]
    warn(f"{old} has moved to {new}; import {new} instead", old="import path")
    module = importlib.import_module(new)
    sys.modules[old] = module
    parent, _, child = old.rpartition(".")
    if parent in sys.modules:
        setattr(sys.modules[parent], child, module)
    return module


class _Loader(importlib.abc.Loader):
    def create_module(self, spec):
        return None  # a throw-away module: exec_module puts the moved module in its place

    def exec_module(self, module):
        # The import system returns whatever sys.modules holds under the name once this returns.
        load(module.__name__)

    def get_code(self, fullname):
        # `python -m warpvol.bench`: runpy runs this code as __main__. It warns (attributed to this
        # code, so shown by default) and runs the new module as __main__, with the same sys.argv.
        new = MOVED[fullname]
        source = (f"import runpy\nfrom warpvol._deprecate import warn\n"
                  f"warn('python -m {fullname} has moved: run python -m {new} instead', old='module path')\n"
                  f"runpy.run_module({new!r}, run_name='__main__', alter_sys=True)\n")
        return compile(source, f"<python -m {fullname}>", "exec")


class _Finder(importlib.abc.MetaPathFinder):
    """Finds the names in ``MOVED`` (and nothing else)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, _LOADER)


_LOADER = _Loader()


def install():
    """Put the finder of old paths first on ``sys.meta_path`` (once). It answers only for the names in
    ``MOVED``, so it must come before the path finder, which would otherwise load a second copy of a
    moved submodule under its old name."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
