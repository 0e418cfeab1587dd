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
LLVM version and the target triple). Anything else (an edited kernel, another Warp, another OS or
architecture) finds no file and compiles as usual. The objects are those Warp's own cache would
hold, so images are the compiled ones bit for bit.

Portable CPU target. Warp's default CPU flags compile for ``-march=native``, which puts the host's
CPU features into the object's name and code. On an x86-64 host whose CPU has every feature of
:data:`PORTABLE_CPU` (``x86-64-v3``: AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE, XSAVE on top of
SSE4.2 and POPCNT; Intel Haswell, AMD Excavator / Zen and later), :func:`prepare` has warpvol's
modules compile for that target instead (the module option ``cpu_compiler_flags``: Warp's flags
with ``-march=native`` replaced by ``-target-cpu x86-64-v3``, and :data:`FAST_COMPILE_FLAGS`,
which change the compile's speed, not its code), so one object serves every such host, and
shipped objects built on one serve all. The host's features come from LLVM (Warp's own
detection, which also checks that the OS enables AVX state); a host without them, another
architecture, flags without ``-march=native`` (the user's choice) or ``WARPVOL_CPU_TARGET=native``
keep Warp's flags. Images are unchanged by the target: the objects hold no fused multiply-adds
under either target here (LLVM contracts none of Warp's separate float operations), and the
168-image hash check gives 0 differences. The objects are build outputs, never committed
(``.gitignore``). ``WARPVOL_KERNELS`` names another directory (``off``: none).

``python -m warpvol.kernel_store cuda-check`` compiles every module for CUDA instead (NVRTC, to PTX,
no GPU needed: :func:`cuda_compile`), a check that the GPU code compiles; nothing is kept.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

#: The package-data directory of shipped objects (``DIR`` of the build step).
DEFAULT_DIR = Path(__file__).resolve().parent / "data" / "kernels"

#: The portable x86-64 CPU target warpvol's modules compile for where the host has its features.
PORTABLE_CPU = "x86-64-v3"
#: Appended to the portable flags, for compile speed only: clang parses a template's body only
#: where it is instantiated (most templates in Warp's headers never are: tiles, meshes, volumes,
#: ...), keeps no names of IR values and skips the IR verifier (the last two as clang's own driver
#: does in a release build). About 0.25 s of CPU less per module, byte for byte the same object
#: code (docs/conventions.md, "Start-up").
FAST_COMPILE_FLAGS = ("-fdelayed-template-parsing", "-discard-value-names", "-disable-llvm-verifier")
#: LLVM's names of the features :data:`PORTABLE_CPU` requires (the x86-64 baseline, v2: CX16,
#: LAHF/SAHF, POPCNT, SSE3, SSSE3, SSE4.1, SSE4.2; v3: AVX, AVX2, BMI1, BMI2, F16C, FMA, LZCNT,
#: MOVBE, XSAVE).
PORTABLE_FEATURES = frozenset({
    "64bit", "cmov", "cx8", "fxsr", "mmx", "sse", "sse2",
    "cx16", "sahf", "popcnt", "sse3", "ssse3", "sse4.1", "sse4.2",
    "avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt", "movbe", "xsave"})


def portable_flags(flags, features, machine=None):
    """Warp CPU compiler ``flags`` retargeted to :data:`PORTABLE_CPU`, or ``None`` to keep them.

    ``None`` unless ``machine`` is x86-64, the flags hold ``-march=native`` (Warp's default) and
    ``features`` hold every one of :data:`PORTABLE_FEATURES`; otherwise ``-march=native`` is
    replaced by ``-target-cpu x86-64-v3`` (Warp's CPU compiler is clang's ``cc1``), every other
    flag kept in order, and :data:`FAST_COMPILE_FLAGS` appended (those not already present).

    Parameters
    ----------
    flags : str or None
        The resolved CPU compiler flags (``None``: Warp's fallback, ``-march=native``).
    features : iterable of str
        The host CPU's enabled features, LLVM's names (``"avx2"``, ``"fma"``, ...).
    machine : str, optional
        ``platform.machine()`` (default this host's).
    """
    machine = (platform.machine() if machine is None else machine).lower()
    words = ("-march=native" if flags is None else flags).split()
    if machine not in ("x86_64", "amd64") or "-march=native" not in words:
        return None
    if not PORTABLE_FEATURES <= frozenset(features):
        return None
    out = []
    for w in words:
        out += ["-target-cpu", PORTABLE_CPU] if w == "-march=native" else [w]
    out += [f for f in FAST_COMPILE_FLAGS if f not in out]
    return " ".join(out)


def host_features(wp):
    """The host CPU's enabled features as LLVM reports them to Warp (empty where unavailable).

    Parameters
    ----------
    wp : module
        The initialised ``warp`` module.
    """
    try:
        from warp._src.context import _get_cpu_feature_set  # Warp 1.20; no public getter

        return frozenset(_get_cpu_feature_set())
    except Exception:  # noqa: BLE001 - another Warp: no portable target, Warp's flags stay
        return frozenset()


def prepare(wp, module):
    """Have a warpvol kernel module compile for :data:`PORTABLE_CPU` where this host allows it.

    Sets the module's ``cpu_compiler_flags`` option to :func:`portable_flags` of its resolved flags
    before the module is first loaded (the option enters its hash); a module already loaded on some
    device, ``WARPVOL_CPU_TARGET=native`` or a host without the features leave it as it is.
    Idempotent: retargeted flags hold no ``-march=native``.

    Parameters
    ----------
    wp : module
        The initialised ``warp`` module.
    module : warp Module
        A kernel's ``.module``.

    Returns
    -------
    bool
        Whether the module compiles for :data:`PORTABLE_CPU`.
    """
    opts = module.options
    current = opts.get("cpu_compiler_flags")
    if current is not None and f"-target-cpu {PORTABLE_CPU}" in current:
        return True
    if os.environ.get("WARPVOL_CPU_TARGET") == "native" or getattr(module, "execs", None):
        return False
    flags = portable_flags(current if current is not None else wp.config.cpu_compiler_flags, host_features(wp))
    if flags is None:
        return False
    wp.set_module_options({"cpu_compiler_flags": flags}, module)  # clears the module's hash
    return True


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
    prepare(wp, module)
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


def build(dest=None, modules=None, precompiled_headers=(True, False), fresh=False):
    """Compile warpvol's kernel modules into ``dest`` (the release build step): for
    :data:`PORTABLE_CPU` where this host has its features (then the objects serve every such
    host), else for this host's CPU.

    Each setting of ``use_precompiled_headers`` is loaded in its own subprocess, which compiles what
    its kernel cache lacks (the inherited ``WARP_CACHE_PATH`` or Warp's default; an empty one with
    ``fresh``) and lists each module's object and ``.meta``; they are copied to
    ``dest/<Warp version>/<module identifier>/``. Objects already in the cache are reused: Warp
    names them by the same content hash and target, as it does when it loads them.

    Parameters
    ----------
    dest : str or Path, optional
        The target directory (default :data:`DEFAULT_DIR`).
    modules : sequence of str, optional
        Python module names (default :func:`kernel_modules`).
    precompiled_headers : sequence of bool
        The ``wp.config.use_precompiled_headers`` settings to build for.
    fresh : bool
        Compile every module in an empty kernel cache.

    Returns
    -------
    list of Path
        The files written.
    """
    import shutil
    import subprocess
    import tempfile

    dest = Path(dest) if dest is not None else DEFAULT_DIR
    modules = list(modules) if modules is not None else kernel_modules()
    written = []
    for pch in precompiled_headers:
        with tempfile.TemporaryDirectory(prefix="warpvol-kernels-") as tmp:
            env = dict(os.environ, WARPVOL_KERNELS="off")  # compiled (or cached), never loaded from dest
            # the subprocess imports this very warpvol (these sources' module hashes)
            env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                                 *filter(None, [os.environ.get("PYTHONPATH")])])
            if fresh:
                env["WARP_CACHE_PATH"] = tmp
            listing = Path(tmp) / "objects.txt"
            cmd = [sys.executable, "-m", "warpvol.kernel_store", "_compile", "--pch", str(int(pch)),
                   "--list", str(listing), *modules]
            subprocess.run(cmd, env=env, check=True)
            for line in listing.read_text(encoding="utf-8").splitlines():
                version, ident, *files = line.split("\t")
                target = dest / version / ident
                target.mkdir(parents=True, exist_ok=True)
                for f in map(Path, files):
                    shutil.copy2(f, target / f.name)
                    written.append(target / f.name)
    return written


def _compile(modules, pch, listing):
    """Load (compile what the kernel cache lacks) every kernel module of ``modules`` on the CPU and
    write ``version, identifier, object, meta`` of each, tab-separated, to ``listing``."""
    import importlib

    from . import _device

    wp = _device.warp()
    wp.config.use_precompiled_headers = bool(pch)
    cpu = wp.get_device("cpu")
    lines = []
    for name in modules:
        mod = importlib.import_module(name)
        for m in {id(k.module): k.module for k in vars(mod).values() if isinstance(k, wp.Kernel)}.values():
            if m.name == name:  # kernels imported from elsewhere are built with their own module
                prepare(wp, m)  # the portable target, as at run time
                wp.load_module(m, device="cpu")
                ident = m.get_module_identifier(1)  # CPU launches use block_dim 1
                folder = Path(wp.config.kernel_cache_dir) / ident
                obj = folder / m._get_compile_output_name(cpu, block_dim=1)
                lines.append("\t".join([wp.config.version, ident, str(obj), str(folder / f"{ident}.meta")]))
    Path(listing).write_text("".join(f"{line}\n" for line in lines), encoding="utf-8")


def cuda_compile(modules=None, arch=86, dest=None, progress=True):
    """Compile warpvol's kernel modules for CUDA with NVRTC, to PTX, without a GPU: a check that
    the CUDA code generation and every native snippet compile (CI has no GPU; nothing is run).

    Warp ships NVRTC inside its library, so this works on a CPU-only host where
    ``wp.get_cuda_supported_archs()`` lists ``arch``. The PTX and its ``.meta`` land in ``dest``
    (a temporary directory by default, removed after), never in the kernel cache.

    Parameters
    ----------
    modules : sequence of str, optional
        Python module names (default :func:`kernel_modules`).
    arch : int
        The CUDA compute capability (86: ``sm_86``), one of ``wp.get_cuda_supported_archs()``.
    dest : str or Path, optional
        Where the PTX goes (kept).
    progress : bool
        A tqdm progress bar over the modules.

    Returns
    -------
    dict
        Python module name -> seconds its compile took.

    Raises
    ------
    ValueError
        If NVRTC cannot compile for ``arch`` here (the message lists the archs it can).
    RuntimeError
        If a module fails to compile (the message names it and holds Warp's error).
    """
    import importlib
    import tempfile
    import time

    from . import _device

    wp = _device.warp()
    archs = wp.get_cuda_supported_archs()
    if int(arch) not in archs:
        raise ValueError(f"arch must be one of the CUDA architectures NVRTC compiles for here, {archs}; got {arch!r}")
    names = list(modules) if modules is not None else kernel_modules()
    with tempfile.TemporaryDirectory(prefix="warpvol-cuda-") as tmp:
        out = Path(dest) if dest is not None else Path(tmp)
        seconds = {}
        bar = _progress(names, progress)
        for name in bar:
            mod = importlib.import_module(name)
            own = [k for k in vars(mod).values() if isinstance(k, wp.Kernel) and k.module.name == name]
            if not own:  # only kernels imported from elsewhere: they compile with their own module
                continue
            t0 = time.perf_counter()
            try:
                wp.compile_aot_module(name, arch=int(arch), module_dir=out, use_ptx=True)
            except Exception as exc:  # Warp raises its own error types; name the module
                raise RuntimeError(f"{name} does not compile for CUDA sm_{arch}: {exc}") from exc
            seconds[name] = time.perf_counter() - t0
    return seconds


def _progress(items, enabled):
    if not enabled:
        return items
    from tqdm.auto import tqdm

    return tqdm(items, desc="CUDA compile", unit="module")


def main(argv=None):
    """``python -m warpvol.kernel_store build [DIR] [--module NAME ...] [--fresh]`` or
    ``python -m warpvol.kernel_store cuda-check [--arch N] [--module NAME ...]``.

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
    b.add_argument("--fresh", action="store_true", help="compile everything in an empty kernel cache")
    k = sub.add_parser("cuda-check", help="compile every warpvol kernel module for CUDA with NVRTC (to PTX; "
                       "no GPU needed, nothing runs): proves the CUDA code compiles")
    k.add_argument("--arch", type=int, default=86, help="CUDA compute capability (default 86, sm_86)")
    k.add_argument("--module", action="append", default=None, help="only this Python module (repeatable)")
    c = sub.add_parser("_compile")
    c.add_argument("--pch", type=int, required=True)
    c.add_argument("--list", required=True)
    c.add_argument("modules", nargs="+")
    args = p.parse_args(argv)
    if args.command == "_compile":
        _compile(args.modules, args.pch, args.list)
        return 0
    if args.command == "cuda-check":
        seconds = cuda_compile(args.module, arch=args.arch)
        for name, t in seconds.items():
            print(f"{name}: compiled for sm_{args.arch} in {t:.1f} s")
        print(f"{len(seconds)} modules compile for CUDA sm_{args.arch}")
        return 0
    written = build(args.dir, args.module, fresh=args.fresh)
    print(f"{len(written)} files in {Path(args.dir) if args.dir else DEFAULT_DIR}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
