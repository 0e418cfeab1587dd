"""Shipped CPU kernel objects: built once for a release, loaded before a module's first launch.

Warp compiles a kernel module the first time a process launches it and its kernel cache lacks
it: seconds per module, most of a cold ``warpvol render`` (docs/conventions.md, "CLI start-up").
A release build step writes the CPU object of every warpvol kernel module into the package data::

    python -m warpvol.kernel_store build [DIR]     # default: warpvol/data/kernels

``DIR/<Warp version>/<module identifier>/`` then holds Warp's ``.o`` and ``.meta`` for the module,
for both settings of ``wp.config.use_precompiled_headers`` (the library's default and the CLI's;
the setting enters the module hash). At run time :func:`load_shipped` (called by
``_device.load_module`` before a module's first CPU launch) loads the shipped object when one has
exactly the name Warp would give the object it compiles here: the same Warp version, module
identifier (the content hash of its kernels, functions and options) and CPU suffix (a hash of the
LLVM version, the target triple and, under Warp's default ``-march=native``, the host CPU's
features). Anything else (an edited kernel, another Warp, another CPU) finds no file and compiles as
usual. The objects are those Warp's own cache would hold, so images are the compiled ones bit for
bit. Because of ``-march=native`` an object serves only hosts with the build host's CPU features:
build on the machine class you deploy to. The objects are build outputs, never committed
(``.gitignore``). ``WARPVOL_KERNELS`` names another directory (``off``: none).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: The package-data directory of shipped objects (``DIR`` of the build step).
DEFAULT_DIR = Path(__file__).resolve().parent / "data" / "kernels"


def shipped_dir():
    """The directory searched for shipped objects (``WARPVOL_KERNELS``, else :data:`DEFAULT_DIR`);
    ``None`` for ``WARPVOL_KERNELS=off``."""
    env = os.environ.get("WARPVOL_KERNELS")
    if env == "off":
        return None
    return Path(env) if env else DEFAULT_DIR


def _cpu_object_path(wp, module, root):
    """Where a shipped object of ``module`` for this host would lie, or ``None`` where this Warp does
    not name objects as 1.20 does (then nothing is shipped)."""
    if getattr(wp.config, "enable_cpu_blocks", False):
        return None  # CPU launches take another block_dim than the objects were built for
    name = getattr(module, "_get_compile_output_name", None)  # Warp's own cache file name
    if name is None:
        return None
    ident = module.get_module_identifier(1)  # CPU launches use block_dim 1
    return Path(root) / wp.config.version / ident / name(wp.get_device("cpu"), block_dim=1)


def shipped_object(wp, module, root=None):
    """The shipped CPU object of ``module`` that matches this Warp, module hash and host, or ``None``.

    Parameters
    ----------
    wp : module
        The initialised ``warp`` module.
    module : warp Module
        A kernel's ``.module``.
    root : str or Path, optional
        The directory searched (default :func:`shipped_dir`).
    """
    root = shipped_dir() if root is None else Path(root)
    path = None if root is None or not root.is_dir() else _cpu_object_path(wp, module, root)
    return path if path is not None and path.is_file() else None


def load_shipped(wp, module):
    """Load ``module``'s shipped CPU object (:func:`shipped_object`) unless it is loaded already.

    Parameters
    ----------
    wp : module
        The initialised ``warp`` module.
    module : warp Module
        A kernel's ``.module``.

    Returns
    -------
    bool
        ``True`` when the shipped object was loaded (no compilation); ``False``: the module
        compiles (or comes from Warp's kernel cache) as usual.
    """
    if any(ctx is None for ctx, _ in getattr(module, "execs", {})):
        return False  # already loaded on the CPU
    path = shipped_object(wp, module)
    if path is None:
        return False
    meta = path.parent / f"{path.parent.name}.meta"
    module.load(wp.get_device("cpu"), block_dim=1, binary_path=str(path), meta_path=str(meta))
    return True


def kernel_modules():
    """The names of warpvol's Python modules that define Warp kernels at module scope (read, not imported)."""
    import importlib.util
    import pkgutil
    import re

    names = []
    for info in pkgutil.walk_packages([str(Path(__file__).resolve().parent)], f"{__package__}."):
        if info.ispkg:
            continue
        spec = importlib.util.find_spec(info.name)
        if spec and spec.origin and spec.origin.endswith(".py"):
            if re.search(r"^@wp\.kernel", Path(spec.origin).read_text(encoding="utf-8"), re.M):  # module scope
                names.append(info.name)
    return names


def build(dest=None, modules=None, precompiled_headers=(True, False)):
    """Compile warpvol's kernel modules for this host's CPU into ``dest`` (the release build step).

    Each setting of ``use_precompiled_headers`` is built in its own subprocess with an empty
    kernel cache, whose objects are then moved to ``dest/<Warp version>/``.

    Parameters
    ----------
    dest : str or Path, optional
        The target directory (default :data:`DEFAULT_DIR`).
    modules : sequence of str, optional
        Python module names (default :func:`kernel_modules`).
    precompiled_headers : sequence of bool
        The ``wp.config.use_precompiled_headers`` settings to build for.

    Returns
    -------
    list of Path
        The objects written.
    """
    import shutil
    import subprocess
    import tempfile

    dest = Path(dest) if dest is not None else DEFAULT_DIR
    modules = list(modules) if modules is not None else kernel_modules()
    written = []
    for pch in precompiled_headers:
        with tempfile.TemporaryDirectory(prefix="warpvol-kernels-") as cache:
            env = dict(os.environ, WARP_CACHE_PATH=cache, WARPVOL_KERNELS="off")
            cmd = [sys.executable, "-m", "warpvol.kernel_store", "_compile", "--pch", str(int(pch)), *modules]
            subprocess.run(cmd, env=env, check=True)
            for version in Path(cache).iterdir():
                for mod_dir in version.glob("wp_warpvol.*"):
                    target = dest / version.name / mod_dir.name
                    target.mkdir(parents=True, exist_ok=True)
                    for f in list(mod_dir.glob("*.o")) + list(mod_dir.glob("*.meta")):
                        shutil.copy2(f, target / f.name)
                        written.append(target / f.name)
    return written


def _compile(modules, pch):
    """Load (compile) every kernel module of ``modules`` on the CPU in this process's kernel cache."""
    import importlib

    from . import _device

    wp = _device.warp()
    wp.config.use_precompiled_headers = bool(pch)
    for name in modules:
        mod = importlib.import_module(name)
        for m in {id(k.module): k.module for k in vars(mod).values() if isinstance(k, wp.Kernel)}.values():
            if m.name == name:  # kernels imported from elsewhere are built with their own module
                wp.load_module(m, device="cpu")


def main(argv=None):
    """``python -m warpvol.kernel_store build [DIR] [--module NAME ...]``.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).
    """
    import argparse

    p = argparse.ArgumentParser(prog="python -m warpvol.kernel_store", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="compile every warpvol kernel module for this CPU into DIR")
    b.add_argument("dir", nargs="?", default=None, help=f"target directory (default {DEFAULT_DIR})")
    b.add_argument("--module", action="append", default=None, help="only this Python module (repeatable)")
    c = sub.add_parser("_compile")
    c.add_argument("--pch", type=int, required=True)
    c.add_argument("modules", nargs="+")
    args = p.parse_args(argv)
    if args.command == "_compile":
        _compile(args.modules, args.pch)
        return 0
    written = build(args.dir, args.module)
    print(f"{len(written)} files in {Path(args.dir) if args.dir else DEFAULT_DIR}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
