"""The ``warpvol`` command line: render a volume file, benchmark, list presets and methods.

Examples
--------
``warpvol render``                       the bundled CT head, ray cast, to warpvol.png
``warpvol render head.nrrd --model mip --tf grayscale -o mip.png``
``warpvol render --model isosurface --level 1200 --azimuth 90``
``warpvol bench --quick``                 speed against accuracy sweep (``--targets``: raycast vs VTK)
``warpvol stability --quick``             error against view angle, zoom, step, classification
``warpvol compare -o compare.png --json numbers.json``   every method against a fine ray cast, plus the isosurface mesh
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import json
import sys

from . import _deprecate, _device, _validate, assets
from .scene.transfer import TransferFunction

# Start-up: building the parser imports neither Warp nor matplotlib. The render path imports the
# renderer it uses (and with it Warp) when it runs, the study commands their modules only when named
# (_LazyParser), option choices that live next to the kernels resolve when checked or shown
# (_LazyChoices), and Image.save writes PNGs with zlib. A default-like render's kernel module loads
# on a thread while the renderers import (_load_default_module), and every module a CPU ray cast
# launches is loaded at once, one thread each, before it renders (render_modules, _device.preload:
# distinct modules compile side by side). `render` runs with Python's cyclic garbage
# collector paused (_collector_paused): Warp's import and the kernels' decorators build ~10^5 objects;
# run as a script (console) it ends with os._exit, skipping the interpreter's teardown of them.
# Defaults the command adds (shading, step, threads, device) go only to methods that have the option.

DEFAULT_ASSET = "ct_head_headsq.nrrd"
DEFAULT_PRESET = "ct_skin"
DEFAULT_ASSET_VIEW_UP = (0.0, 0.0, -1.0)  # headsq slices run from the crown down (as in VTK's Medical examples)
DEFAULT_SIZE_RANGE = (256, 512)  # `render --size` default: 2 pixels per voxel of the longest axis, clamped


class _LazyChoices:
    """An argparse ``choices`` list read from a module on first use: argparse reads it only to check a
    given value or to print help or an error, so a default value costs no import (here: Warp's)."""

    def __init__(self, module, name):
        self._where, self._values = (module, name), None

    def _get(self):
        if self._values is None:
            import importlib

            module, name = self._where
            self._values = tuple(sorted(getattr(importlib.import_module(module, __package__), name)))
        return self._values

    def __contains__(self, value):
        return value in self._get()

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


class _LazyParser(argparse.ArgumentParser):
    """A sub-command parser whose arguments are added on first use (``fill(parser)``), so that the
    modules a command needs for its options are imported only when that command is run or asked for help."""

    def __init__(self, *args, fill=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._fill = fill

    def _ensure(self):
        fill, self._fill = self._fill, None
        if fill is not None:
            fill(self)

    def parse_known_args(self, args=None, namespace=None):
        self._ensure()
        return super().parse_known_args(args, namespace)

    def format_help(self):
        self._ensure()
        return super().format_help()

    def format_usage(self):
        self._ensure()
        return super().format_usage()


def _add_render(sub):
    from . import models

    p = sub.add_parser(
        "render", help="render a volume file to a PNG",
        description="Render a volume with a direct volume rendering method and save a PNG. With no FILE "
                    f"the bundled CT head ({DEFAULT_ASSET}) is used.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("file", nargs="?", help="volume file: .npy .nrrd .nhdr .nii .nii.gz .vti .vtk .mha .mhd .tif")
    p.add_argument("-o", "--output", default="warpvol.png", help="output PNG path")
    p.add_argument("--method", default="raycast", help="rendering method (see `warpvol methods`)")
    p.add_argument("--model", default="emission_absorption", choices=models.names(), help="optical model")
    p.add_argument("--tf", default=None,
                   help=f"transfer-function preset stretched over the data range (see `warpvol presets`); "
                        f"default {DEFAULT_PRESET} for the bundled CT, grayscale otherwise")
    p.add_argument("--unit-distance", type=float, default=None,
                   help="world distance over which the TF opacities accumulate (default: the preset's)")
    p.add_argument("--azimuth", type=float, default=30.0, help="degrees around world z; 0 looks along +y")
    p.add_argument("--elevation", type=float, default=20.0, help="degrees above the xy plane")
    p.add_argument("--zoom", type=float, default=1.0, help="> 1 moves the camera closer")
    p.add_argument("--size", type=int, default=None,
                   help="image width and height in pixels (default: two pixels per voxel along the volume's "
                        f"longest axis, {DEFAULT_SIZE_RANGE[0]} to {DEFAULT_SIZE_RANGE[1]}; the bundled CT head: "
                        f"{DEFAULT_SIZE_RANGE[0]})")
    p.add_argument("--parallel", action="store_true", help="orthographic instead of perspective projection")
    p.add_argument("--view-angle", type=float, default=30.0, help="vertical field of view in degrees")
    p.add_argument("--step", type=float, default=None, help="sample distance in world units (default: half a voxel)")
    for flag, default, names in (("--interpolation", "trilinear", "INTERPOLATIONS"),
                                 ("--classification", "post", "CLASSIFICATIONS"),
                                 ("--compositing", "front_to_back", "COMPOSITINGS")):
        # choices set after add_argument, whose metavar check would iterate them (importing Warp)
        p.add_argument(flag, default=default).choices = _LazyChoices(".kernels.constants", names)
    p.add_argument("--shading", action=argparse.BooleanOptionalAction, default=None,
                   help="Blinn-Phong shading with gradient normals (default on for emission_absorption)")
    p.add_argument("--view-up", default=None,
                   help="camera up vector x,y,z (default: world +z; -z for the bundled CT, stored head-down)")
    p.add_argument("--level", type=float, default=None,
                   help="iso level for --model isosurface (default: the middle of the data range)")
    p.add_argument("--iso", type=float, default=None, help="deprecated alias of --level")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:N")
    p.add_argument("--background", default=None,
                   help="background colour r,g,b in [0, 1] (default black for mip/minip/average/emission, else white)")
    p.add_argument("--json", action="store_true", help="print img.info as JSON")
    p.set_defaults(func=_run_render)


@contextlib.contextmanager
def _collector_paused():
    """Pause Python's cyclic garbage collector for a one-off command, restoring its state after.

    ``import warp`` registers ~3500 builtins (~1.2e5 objects that live as long as the process) and
    the kernel modules' decorators parse their functions' sources; the collector ran ~180 times in
    ``import warp`` alone, traversing what was built so far: 0.1-0.4 s of a warm render's CPU time
    (docs/conventions.md, "Start-up"). Reference counting still frees every acyclic object (the
    arrays); peak memory is unchanged, and the few cycles one render makes are collected once the
    collector is back on.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _run_render(args):
    with _collector_paused():
        return _render_command(args)


def _render_command(args):
    import numpy as np

    vol, tf, view_up = _volume_and_tf(args)
    # A one-off process compiles one kernel module (the default render) or a few: Warp's precompiled
    # header, built once per process, costs more than it saves (docs/conventions.md, "CLI start-up")
    _device.warp().config.use_precompiled_headers = False
    _load_default_module(args, vol)  # on a thread, while the renderers import and the scene is set up
    from .rendering import render

    cam, options = _camera_and_options(args, vol, view_up)
    if args.device == "cpu":
        _device.preload(render_modules(vol, tf, cam, args.method, options))  # at once, not one after another
    img = render(vol, tf, cam, method=args.method, **options)
    dark = args.model in ("mip", "minip", "average", "emission")
    background = _triple("--background", args.background) if args.background else ((0.0,) * 3 if dark else (1.0,) * 3)
    img.save(args.output, background=background)
    msg = (f"{args.output}: {vol.name or 'volume'} {vol.shape[::-1]} voxels, {args.method}/{args.model}, "
           f"{img.info.get('seconds', float('nan')):.3f} s, {img.info.get('samples', 0):,} samples")
    print(msg)
    if args.json:
        print(json.dumps(img.info, indent=2, default=_validate.jsonable))
    return 0 if np.all(np.isfinite(img.rgba)) else 1


def _volume_and_tf(args):
    """``(volume, transfer function, view-up or None)`` of a parsed ``render`` or ``compare``
    command line (``compare`` has no ``--unit-distance``: the preset's own unit distance)."""
    from .io import load

    view_up = _triple("--view-up", args.view_up) if args.view_up else None
    if args.file is None:
        vol = assets.load_asset(DEFAULT_ASSET)
        preset = args.tf or DEFAULT_PRESET
        view_up = view_up if view_up is not None else DEFAULT_ASSET_VIEW_UP
    else:
        vol = load(args.file)
        preset = args.tf or "grayscale"
    unit_distance = getattr(args, "unit_distance", None)
    tf = TransferFunction.preset(preset, range=_data_range(vol), unit_distance=unit_distance)
    return vol, tf, view_up


def _camera_and_options(args, vol, view_up):
    """``(camera, render options)`` of a parsed ``render`` command line: the defaults the command
    adds (shading, step, threads, device) only for a method that has the option."""
    from .scene.camera import Camera
    from .scene.lighting import Phong

    camera_kw = {"parallel_projection": args.parallel, "view_angle": args.view_angle}
    if view_up is not None:
        camera_kw["view_up"] = view_up
    size = default_size(vol) if args.size is None else args.size
    cam = Camera.orbit(vol, azimuth=args.azimuth, elevation=args.elevation, width=size, height=size,
                       zoom=args.zoom, **camera_kw)
    options = {"model": args.model, "step": args.step, "threads": args.threads, "device": args.device}
    if args.interpolation != "trilinear":
        options["interpolation"] = args.interpolation
    if args.classification != "post":
        options["classification"] = args.classification
    if args.compositing != "front_to_back":
        options["compositing"] = args.compositing
    from .renderers import registry

    accepted = registry.get(args.method).options
    for name, default in (("step", None), ("threads", None), ("device", "cpu")):
        if name not in accepted and options[name] == default:
            del options[name]  # a method without the option renders without it; a given value is its error
    shading = args.shading if args.shading is not None else (args.model == "emission_absorption"
                                                             and "shading" in accepted)
    if shading:
        options["shading"] = Phong()
    level = _level(args)
    if args.model == "isosurface":
        lo, hi = vol.scalar_range
        options["level"] = level if level is not None else 0.5 * (lo + hi)
    elif level is not None:
        raise SystemExit("--level only applies to --model isosurface")
    return cam, options


def command_modules(argv=()):
    """The names of the Warp kernel modules ``warpvol render ARGV`` loads on the CPU (what it
    preloads: :func:`render_modules` of its scene), e.g. to build just their shipped objects
    (``kernel_store.build(modules=...)``; a Warp module is named after its Python module).

    Parameters
    ----------
    argv : sequence of str
        The arguments after ``warpvol render`` (``()``: the default render, the bundled CT head).

    Returns
    -------
    list of str
    """
    args = build_parser().parse_args(["render", *argv])
    vol, tf, view_up = _volume_and_tf(args)
    cam, options = _camera_and_options(args, vol, view_up)
    if args.device != "cpu":
        return []
    return [m.name for m in render_modules(vol, tf, cam, args.method, options)]


def _load_default_module(args, vol):
    """Start loading the kernel module of a default-like render on a thread; returns it, or ``None``.

    Where the render will run ``raycast_shaded_packed_kernel`` (shaded emission-absorption, post,
    front to back, trilinear, on the CPU, a scalar volume without invalid voxels whose gradient
    volume fits ``gradient_cache.CENTRAL_CACHE_BYTES``: the default ``"central"`` then reads it),
    its module is compiled (or read from the kernel cache, or loaded from a shipped object) by
    ``_device.load_module`` on a daemon thread while the main thread imports the other renderers and
    builds the scene; the render's own ``load_module`` waits for it under the same lock. Warp's CPU
    compile runs in ``warp-clang`` through ``ctypes``, which releases the GIL, so the two overlap on
    two cores; the module, its options and the image are those of the render alone. A scene that
    turns out otherwise only loads a module it does not use.
    """
    shading = args.shading if args.shading is not None else args.model == "emission_absorption"
    if not (args.method == "raycast" and args.model == "emission_absorption" and shading
            and args.interpolation == "trilinear" and args.classification == "post"
            and args.compositing == "front_to_back" and args.device == "cpu"
            and getattr(vol, "kind", "scalar") != "labels" and not vol.has_invalid):
        return None
    from .renderers import gradient_cache, raycast_shaded_packed_kernel

    if gradient_cache.GRADIENT_VOLUME_BYTES_PER_VOXEL * int(vol.data.size) > gradient_cache.CENTRAL_CACHE_BYTES:
        return None
    import threading

    module = raycast_shaded_packed_kernel.raycast_shaded_packed_kernel.module

    def load():
        try:
            _device.load_module(module, "cpu")
        except Exception:  # noqa: BLE001 - the render's own load_module raises it again, on the main thread
            pass

    thread = threading.Thread(target=load, name="warpvol-kernel-load", daemon=True)
    thread.start()
    return thread


def render_modules(vol, tf, cam, method, options):
    """The Warp kernel modules a CPU ray cast of this scene launches, in launch order; ``[]`` for
    another method (or a scene the options reject: the render raises it).

    ``warpvol render`` loads them all at once (:func:`warpvol._device.preload`) before it renders,
    so a cold render that needs several (an isosurface: the gradient volume's module and the general
    kernel's; pre-classification: the classification module's too) compiles them side by side, not
    one after another. The list is ``renderers.raycast_route.kernel_modules``, which takes the render's
    own choice of kernel (``raycast_route.kernel_route``) and of the gradient volume
    (``gradient_cache.builds_gradient_volume``), and imports only the kernel modules listed
    (tests/test_cli.py checks the list against the modules a render loads).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    cam : Camera
        The camera.
    method : str
        The rendering method.
    options : dict
        The render options (``model``, ``shading``, ...), as passed to ``render``.

    Returns
    -------
    list of warp Module
    """
    if method != "raycast":
        return []
    from .renderers import raycast_route

    try:
        return raycast_route.kernel_modules(vol, tf, cam, options)
    except (ValueError, TypeError):
        return []  # the render raises it


def default_size(vol):
    """The ``warpvol render`` image size when ``--size`` is not given: two pixels per voxel along the
    volume's longest axis, clamped to :data:`DEFAULT_SIZE_RANGE` (256 for the bundled 64 x 64 x 93 CT
    head, whose 512^2 image spent 8.8 M samples on about six pixels per voxel; 512 from 256 voxels on).

    Parameters
    ----------
    vol : Volume
        The volume to render.

    Returns
    -------
    int
        Image width and height in pixels.
    """
    lo, hi = DEFAULT_SIZE_RANGE
    return int(min(hi, max(lo, 2 * max(vol.shape))))


def _level(args):
    """``--level``, or its deprecated alias ``--iso`` (with a ``DeprecationWarning`` and a note)."""
    if args.iso is None:
        return args.level
    if args.level is not None:
        raise ValueError("--level and its deprecated alias --iso exclude each other; pass --level")
    print(f"warpvol {args.command}: --iso is deprecated, use --level", file=sys.stderr)
    _deprecate.warn("the --iso option of the warpvol command is deprecated, use --level")
    return args.iso


def _triple(flag, text):
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise ValueError(f"{flag} needs three comma-separated numbers, got {text!r}")
    return values


def _data_range(vol):
    lo, hi = vol.scalar_range
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def _add_study(sub, name, help, description):
    """A sub-command run by ``warpvol.studies.<name>``: its ``add_arguments(parser)`` fills the parser on
    first use (:class:`_LazyParser`) and its ``run_from_args(args)`` runs it, so neither is imported before."""

    def fill(p):
        importlib.import_module(f".studies.{name}", __package__).add_arguments(p)

    def run(args):
        return importlib.import_module(f".studies.{name}", __package__).run_from_args(args)

    p = sub.add_parser(name, help=help, description=description,
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter, fill=fill)
    p.set_defaults(func=run)


def _add_bench(sub):
    _add_study(
        sub, "bench", help="speed against accuracy of every method (or --targets: raycast against VTK)",
        description="Sweep every method's quality knobs on analytic and real scenes, scored against exact or "
                    "converged references, with VTK's mappers as points: sweep.csv, sweep.json and a log-log "
                    "chart of time against error with each method's Pareto front. With --targets: time the ray "
                    "caster on 1 and all threads against pyvista/VTK's fixed_point mapper on the same scene, "
                    "transfer function, camera and sample distance (median of warm runs; compile time separate).")


def _add_stability(sub):
    _add_study(
        sub, "stability", help="error of every method against view angle, zoom, step and classification",
        description="Measure how each method's error against the float64 reference changes with the view angle "
                    "(0-90 degrees), across the principal-axis switch, with zoom, with the step (observed "
                    "convergence order) and with the classification, and check flat-region shading, early "
                    "termination against its bound and front-to-back against back-to-front. Writes "
                    "stability.json and PNG charts.")


def _add_compare(sub):
    p = sub.add_parser(
        "compare", help="every method and the isosurface mesh side by side, with error maps and times",
        description="Render one scene with every direct volume rendering method and with an extracted "
                    "isosurface mesh (drawn by pyvista/VTK), score each against a reference, and save a "
                    "figure of images, error maps, times and RMSE, plus the numbers as JSON. With no FILE "
                    f"the bundled CT head ({DEFAULT_ASSET}, preset {DEFAULT_PRESET}) is used.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("file", nargs="?", help="volume file: .npy .nrrd .nhdr .nii .nii.gz .vti .vtk .mha .mhd .tif")
    p.add_argument("-o", "--output", default="compare.png", help="output figure (PNG)")
    p.add_argument("--json", default=None, metavar="PATH",
                   help="where the numbers go as JSON (default: next to the figure, OUTPUT with .json)")
    p.add_argument("--size", type=int, default=256, help="image width and height in pixels")
    p.add_argument("--methods", nargs="+", default=None, metavar="METHOD",
                   help="methods to compare (None: all of `warpvol methods`)")
    p.add_argument("--level", type=float, default=None,
                   help="iso level of the mesh (None: where the TF opacity first rises to half its first peak)")
    p.add_argument("--iso", type=float, default=None, help="deprecated alias of --level")
    p.add_argument("--no-iso", action="store_true", help="leave the isosurface columns out")
    p.add_argument("--backend", default="pyvista", choices=["pyvista", "skimage"],
                   help="isosurface extraction backend")
    p.add_argument("--reference", default="raycast", choices=["raycast", "numpy"],
                   help="raycast: a quarter of the step, no early termination; numpy: the float64 integrator (slow)")
    p.add_argument("--tf", default=None,
                   help=f"transfer-function preset over the data range; default {DEFAULT_PRESET} for the bundled "
                        "CT, grayscale otherwise")
    p.add_argument("--azimuth", type=float, default=30.0, help="degrees around world z; 0 looks along +y")
    p.add_argument("--elevation", type=float, default=20.0, help="degrees above the xy plane")
    p.add_argument("--view-up", default=None,
                   help="camera up vector x,y,z (default: world +z; -z for the bundled CT, stored head-down)")
    p.add_argument("--background", default=None,
                   help="background colour r,g,b in [0, 1] behind the image panels (default black)")
    p.add_argument("--dpi", type=int, default=100, help="figure resolution")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_compare)


def _run_compare(args):
    from .analysis.comparison import compare
    from .scene.camera import Camera

    level = _level(args)
    if level is not None and args.no_iso:
        raise ValueError("--level and --no-iso exclude each other")
    if args.dpi < 10:
        raise ValueError(f"--dpi must be >= 10, got {args.dpi}")
    vol, tf, view_up = _volume_and_tf(args)
    camera_kw = {} if view_up is None else {"view_up": view_up}
    cam = Camera.orbit(vol, azimuth=args.azimuth, elevation=args.elevation, width=args.size, height=args.size,
                          **camera_kw)
    extra = {"background": _triple("--background", args.background)} if args.background else {}
    fig, numbers = compare(vol, tf, cam, methods=args.methods, level=False if args.no_iso else level,
                              reference=args.reference, backend=args.backend, progress=not args.quiet, **extra)
    from pathlib import Path

    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=args.dpi)
    jpath = Path(args.json) if args.json else out.with_suffix(".json")
    jpath.parent.mkdir(parents=True, exist_ok=True)
    jpath.write_text(json.dumps(numbers, indent=2) + "\n")
    for name, n in numbers["methods"].items():
        print(f"{name:>12}: " + (f"{n['seconds']:.3f} s, RMSE {n['rmse']:.4f}" if n["ok"] else f"failed: {n['error']}"))
    iso_n = numbers["isosurface"]
    if iso_n is not None:
        iou = "n/a" if iso_n["silhouette_iou"] is None else f"{iso_n['silhouette_iou']:.4f}"
        rmse = "n/a" if iso_n["rmse"] is None else f"{iso_n['rmse']:.4f}"
        print(f"{'mesh':>12}: level {iso_n['level']:.4g}, {iso_n['n_faces']:,} triangles, "
              f"{iso_n['extract_seconds']:.3f} + {iso_n['render_seconds']:.3f} s, RMSE {rmse} and "
              f"silhouette IoU {iou} against the ray-cast isosurface")
    print(f"{out}, {jpath}")
    return 0  # a method that cannot render the scene is reported above, not an error of the command


def _add_explore(sub):
    p = sub.add_parser(
        "explore", help="the live teaching page: every method, its time and error on every frame",
        description="Serve an interactive page on 127.0.0.1 (a free port unless --port): orbit, method, model and "
                    "the method's options, a transfer-function editor, and on every frame its seconds, samples "
                    "and RMSE against a converged reference. With no FILE the bundled CT head "
                    f"({DEFAULT_ASSET}, preset {DEFAULT_PRESET}) is shown.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("file", nargs="?", help="volume file: .npy .nrrd .nhdr .nii .nii.gz .vti .vtk .mha .mhd .tif")
    p.add_argument("--port", type=int, default=None, help="TCP port (default: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="interface to bind; anything else exposes the page")
    p.add_argument("--no-browser", action="store_true", help="only print the URL")
    p.add_argument("--tf", default=None, help=f"starting preset (default {DEFAULT_PRESET} for the CT, else grayscale)")
    p.add_argument("--size", type=int, default=256, help="image width and height in pixels (drags: half)")
    p.set_defaults(func=_run_explore)


def _run_explore(args):
    from .explorer.server import serve  # panel is imported only by this command
    from .io import load

    view_up = None
    if args.file is None:
        vol = assets.load_asset(DEFAULT_ASSET)
        preset, view_up = args.tf or DEFAULT_PRESET, DEFAULT_ASSET_VIEW_UP
    else:
        vol = load(args.file)
        preset = args.tf or "grayscale"
    _validate.choice("--tf", preset, TransferFunction.presets())
    _validate.integer("--size", args.size, low=16)
    serve(vol, port=args.port, host=args.host, show=not args.no_browser, view_up=view_up, preset=preset,
          size=args.size)
    return 0


def _add_lists(sub):
    p = sub.add_parser("presets", help="list the bundled transfer-function presets")
    p.set_defaults(func=_run_presets)
    p = sub.add_parser("methods", help="list the rendering methods, their models and (with --options) options",
                       description="List every registered rendering method (built-in or registered from outside) "
                                   "with the optical models it renders; --options adds each option with its "
                                   "default, allowed values and meaning, as help(wv.render) shows them.")
    p.add_argument("--options", action="store_true", help="also list each method's options")
    p.set_defaults(func=_run_methods)


def _run_presets(args):
    for name in TransferFunction.presets():
        print(name)
    return 0


def _run_methods(args):
    from .renderers import registry

    for spec in registry.specs():
        if args.options:
            print("\n".join(spec.describe()))
        else:
            print(f"{spec.name:<10} {spec.doc} (models: {', '.join(spec.models)})")
    return 0


def build_parser():
    """The argument parser of the ``warpvol`` command."""
    parser = argparse.ArgumentParser(
        prog="warpvol",
        description="Direct volume visualization with NVIDIA Warp kernels: ray casting with every optical "
                    "model of the volume rendering integral, scored against exact references.",
        epilog="Run `warpvol COMMAND --help` for the options of each command.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"warpvol {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_LazyParser)
    _add_render(sub)
    _add_bench(sub)
    _add_stability(sub)
    _add_compare(sub)
    _add_explore(sub)
    _add_lists(sub)
    return parser


def main(argv=None):
    """Entry point of the ``warpvol`` console script.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (default ``None``: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 on success, 2 for a ``ValueError`` / ``TypeError`` / ``FileNotFoundError``
        (printed as one error line), else the command's own status.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"warpvol {args.command}: error: {exc}", file=sys.stderr)
        return 2


def console(argv=None):
    """The ``warpvol`` console script and ``python -m warpvol.cli``: :func:`main`, then exit.

    After ``render`` the process ends with ``os._exit`` once stdout and stderr are flushed (the PNG
    is written and closed by then): Python's normal shutdown frees every object Warp's import and
    the kernel modules built and runs the interpreter's teardown, 0.3-0.5 s of a warm render
    (docs/conventions.md, "Start-up"). Other commands exit normally.

    Parameters
    ----------
    argv : list of str, optional
        As for :func:`main`.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    rc = main(argv)
    if argv[:1] == ["render"]:
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc if isinstance(rc, int) else 1)
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console())
