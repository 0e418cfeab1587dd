"""Direct against indirect: every method's image, the isosurface mesh, error maps and timings in one figure.

:func:`compare` renders one scene with each direct volume rendering method and with the indirect
route (extract an isosurface, :func:`warpvol.isosurface`; draw the triangles,
:func:`warpvol.render_mesh`), scores each image against a reference and draws a matplotlib figure:

====================  =============================================  ==================================
column                top                                            bottom
====================  =============================================  ==================================
reference             the reference image                            the transfer function, iso level
each method           its image (time, RMSE)                         ``max_c |img - ref|`` per pixel
isosurface (ray)      ``model="isosurface"`` by ray casting          depth of the mesh minus the ray's
                                                                     first hit, in voxels
isosurface (mesh)     the mesh rendered by VTK                       ``max_c |mesh - ray|`` per pixel
====================  =============================================  ==================================

Errors are over premultiplied RGBA (``warpvol.analysis.metrics``), on one shared colour scale. The
mesh is scored against the ray-cast isosurface, its direct counterpart (a DVR image and a surface
image are different pictures): RMSE, silhouette IoU (pixels with alpha > 1/2) and the depth
difference where both hit.

Timings are warm: every method first renders the same scene once, which loads (or compiles) its
Warp kernels and builds the cached arrays of the volume, the TF and the camera (slicing3d's step
table depends on the camera's spread of ray angles, so a smaller warm-up image built another
table, and the timed render paid about 0.8 s for its own); then the timed render runs.
"""

from __future__ import annotations

import time

import numpy as np

from .. import _deprecate, _validate
from ..scene.image import Image
from ..scene.lighting import Phong
from ..renderers import registry as _registry
from ..rendering import check_scene, methods as _all_methods, render

__all__ = ["compare", "default_iso_level", "REFERENCES"]

#: Built-in references: a fine ray cast (1/4 of the default step, no early termination) or the
#: float64 numpy integrator ``warpvol.reference.render`` (slow: for small images).
REFERENCES = ("raycast", "numpy")


def default_iso_level(vol, tf):
    """The first material boundary the transfer function shows: where its opacity first rises to
    half of its first peak.

    Walking up the scalar axis from the bottom of the data range, ``a(s)`` is sampled densely; the
    first local maximum ``a_peak > 0`` is found and the level is the smallest ``s`` with
    ``a(s) >= a_peak / 2`` (for ``ct_skin`` on the bundled CT: the skin). Falls back to the middle
    of the data range when the TF shows nothing inside it.

    Parameters
    ----------
    vol : Volume
        The volume; a constant one is a ``ValueError``.
    tf : TransferFunction
        The transfer function.

    Returns
    -------
    float
        A level strictly inside ``vol.scalar_range``.
    """
    lo, hi = vol.scalar_range
    if not hi > lo:
        raise ValueError(f"vol has a constant value {lo:g}; there is no isosurface to compare")
    s = np.linspace(lo, hi, 4097)
    a = tf.opacity(s)
    pos = np.flatnonzero(a > 0)
    if pos.size:
        start = pos[0]
        fall = np.flatnonzero(np.diff(a[start:]) < 0)
        peak = a[start + fall[0]] if fall.size else a[start:].max()
        level = float(s[start + np.flatnonzero(a[start:] >= 0.5 * peak)[0]])
        if lo < level < hi:
            return level
    return 0.5 * (lo + hi)


#: Behind the image panels: black, VTK's default. Unshaded light TF colours (skin, bone) over white
#: differ from the page by a few percent and the anatomy fades; over black every panel keeps it.
DEFAULT_BACKGROUND = (0.0, 0.0, 0.0)


@_deprecate.keyword_only(positional=("methods", "level", "reference"), renamed={"iso": "level"})
def compare(vol, tf, cam, *, methods=None, level=None, reference="raycast", options=None, backend="pyvista",
            background=DEFAULT_BACKGROUND, progress=True, panel_size=2.0):
    """Render a scene with every method and with an isosurface mesh; figure of images, errors, times.

    Parameters
    ----------
    vol : Volume
    tf : TransferFunction
    cam : Camera
    methods : sequence of str, optional
        Direct methods to run; default every registered method the studies compare (those whose
        ``MethodSpec.variants`` is not empty: all but ``auto``). A method that cannot render the
        scene (it rejects an option or model, or fails) is reported in the numbers and its panel,
        not raised.
    level : float, None or False
        Iso level of the mesh and the ray-cast isosurface, strictly inside the data range; ``None``
        picks :func:`default_iso_level`; ``False`` leaves the isosurface columns out. ``iso`` is its
        deprecated alias.
    reference : {"raycast", "numpy"} or Image
        ``"raycast"``: ``method="raycast"`` with a quarter of the step and no early termination;
        ``"numpy"``: :func:`warpvol.reference.render` (float64; slow beyond about 64 x 64); or an
        Image of the camera's size rendered by the caller.
    options : dict, optional
        Options passed to every method and the reference (``model``, ``interpolation``, ...).
    backend : {"pyvista", "skimage"}
        Isosurface extraction backend.
    background : sequence of 3 float
        Display RGB behind the image panels; default :data:`DEFAULT_BACKGROUND` (black).
    progress : bool
        A tqdm progress bar on stderr.
    panel_size : float
        Inches per panel.

    Returns
    -------
    fig : matplotlib.figure.Figure
        Drawn on the Agg canvas (no pyplot, no window); ``fig.savefig("compare.png")``.
    numbers : dict
        JSON-ready (non-finite values are ``None``): ``scene``, ``reference``, ``methods``
        (per name: ``ok``, ``seconds``, ``rmse``, ``psnr``, ``max_abs``, ``error``) and
        ``isosurface`` (``level``, ``backend``, ``n_points``, ``n_faces``, ``area``,
        ``extract_seconds``, ``render_seconds`` (``render_mesh`` wall time, window set-up included),
        ``draw_seconds`` (VTK's draw alone), ``raycast_seconds``, ``rmse``, ``silhouette_iou``,
        ``depth_median``, ``depth_p95``, ``depth_max`` (``|mesh - ray|`` depth where both hit, world
        units), ``voxel`` (the smallest spacing), ``error`` (why the mesh has no image, else
        ``None``)), or ``None``.

    Raises
    ------
    TypeError, ValueError
        Bad arguments, naming the argument and its valid values (unknown methods, reference or
        backend; ``level`` outside the open data range; a reference image of another size).
    """
    from tqdm.auto import tqdm

    from . import metrics

    check_scene(vol, tf, cam)
    valid = _all_methods()
    if methods is None:  # every method the studies compare (auto, which picks one of them, is not)
        methods = [spec.name for spec in _registry.specs() if spec.variants]
    elif isinstance(methods, str) or not all(isinstance(m, str) for m in methods):
        raise TypeError(f"methods must be a sequence of method names from {valid}")
    methods = list(methods)
    unknown = [m for m in methods if m not in valid]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown} in methods; valid: {', '.join(valid)}")
    if not methods and level is False:
        raise ValueError("methods is empty and level=False: nothing to compare")
    if options is not None and not isinstance(options, dict):
        raise TypeError(f"options must be a dict of method options, got {type(options).__name__}")
    options = {} if options is None else dict(options)
    from ..indirect import BACKENDS

    _validate.choice("backend", backend, BACKENDS)
    if not isinstance(reference, Image):
        _validate.choice("reference", reference, REFERENCES)
    elif reference.shape != (cam.height, cam.width):
        raise ValueError(f"reference image is {reference.shape[1]}x{reference.shape[0]}, "
                         f"the camera {cam.width}x{cam.height}")
    if level is None:
        level = default_iso_level(vol, tf)
    elif level is not False:
        level = _validate.real_number("level", level)
        lo, hi = vol.scalar_range
        if not lo < level < hi:
            raise ValueError(f"level must lie strictly inside the data range ({lo:g}, {hi:g}) of vol, "
                             f"got {level:g}")
    bg = _validate.vector3("background", background)
    panel_size = _validate.real_number("panel_size", panel_size, low=0.0, low_open=True)
    progress = _validate.boolean("progress", progress)

    bar = tqdm(total=1 + len(methods) + (2 if level is not False else 0), desc="compare", unit="image",
               disable=not progress, leave=False)
    try:
        # Reference
        bar.set_postfix_str("reference")
        ref, ref_info = _reference(vol, tf, cam, reference, options)
        bar.update()

        # Direct methods
        results = {}
        for name in methods:
            bar.set_postfix_str(name)
            results[name] = _run_method(vol, tf, cam, name, options, ref, metrics)
            bar.update()

        # Indirect: the mesh, and the ray-cast isosurface it is scored against
        iso_out = None
        if level is not False:
            bar.set_postfix_str("isosurface")
            iso_out = _run_isosurface(vol, tf, cam, level, backend, metrics, bar)
    finally:
        bar.close()

    fig = _figure(vol, tf, cam, ref, ref_info, methods, results, iso_out, bg, panel_size)
    numbers = {
        "scene": {"volume": vol.name, "shape": list(vol.shape), "spacing": vol.spacing.tolist(),
                  "origin": vol.origin.tolist(), "image_size": [cam.width, cam.height],
                  "options": _validate.plain(options)},
        "reference": ref_info,
        "methods": {name: r["numbers"] for name, r in results.items()},
        "isosurface": None if iso_out is None else iso_out["numbers"],
    }
    return fig, _json_safe(numbers)


# --- rendering ----------------------------------------------------------------------------------
def _warm(vol, tf, cam, method, options):
    """One render of the same scene: loads the kernels and builds the caches of the volume, the TF and
    the camera, so that the timed render is warm."""
    render(vol, tf, cam, method=method, **options)


def _reference(vol, tf, cam, reference, options):
    if isinstance(reference, Image):
        return reference, {"kind": "image", "seconds": reference.info.get("seconds"),
                           "method": reference.info.get("method")}
    if reference == "numpy":
        from .. import reference as numpy_reference

        opts = {k: v for k, v in options.items() if k not in ("threads", "device")}  # not its options
        t0 = time.perf_counter()
        img = numpy_reference.render(vol, tf, cam, **opts)
        return img, {"kind": "numpy", "method": "warpvol.reference.render", "seconds": time.perf_counter() - t0}
    step = options.get("step")
    step = (0.5 * float(np.min(vol.spacing)) if step is None else float(step)) / 4.0
    opts = dict(options, step=step, early_termination=None)
    _warm(vol, tf, cam, "raycast", opts)
    t0 = time.perf_counter()
    img = render(vol, tf, cam, method="raycast", **opts)
    return img, {"kind": "raycast", "method": "raycast", "step": step, "early_termination": None,
                 "seconds": time.perf_counter() - t0}


def _run_method(vol, tf, cam, name, options, ref, metrics):
    try:
        _warm(vol, tf, cam, name, options)
        t0 = time.perf_counter()
        img = render(vol, tf, cam, method=name, **options)
        seconds = time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001 - a method that cannot render is reported, not raised
        msg = f"{type(exc).__name__}: {exc}"
        return {"image": None, "error_map": None,
                "numbers": {"ok": False, "seconds": None, "rmse": None, "psnr": None, "max_abs": None,
                            "error": msg}}
    return {"image": img, "error_map": metrics.error_map(img, ref),
            "numbers": {"ok": True, "seconds": seconds, "kernel_seconds": img.info.get("seconds"),
                        "rmse": metrics.rmse(img, ref), "psnr": metrics.psnr(img, ref),
                        "max_abs": metrics.max_abs(img, ref), "error": None}}


def _run_isosurface(vol, tf, cam, level, backend, metrics, bar):
    from ..indirect import isosurface, render_mesh, surface_area

    colour = tuple(float(c) for c in np.clip(tf.color(level), 0.0, 1.0))
    shading = Phong()
    _warm(vol, tf, cam, "raycast", {"model": "isosurface", "level": level, "shading": shading})
    t0 = time.perf_counter()
    ray = render(vol, tf, cam, method="raycast", model="isosurface", level=level, shading=shading)
    ray_seconds = time.perf_counter() - t0
    bar.update()

    t0 = time.perf_counter()
    mesh = isosurface(vol, level, backend=backend)
    extract_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    img, error = None, None
    if mesh.n_points == 0:
        error = "the mesh is empty"
    else:
        try:
            img = render_mesh(mesh, cam, color=colour, shading=shading)
        except RuntimeError as exc:  # no off-screen OpenGL here: reported, not raised
            error = f"{type(exc).__name__}: {exc}"
    render_seconds = time.perf_counter() - t0
    bar.update()

    voxel = float(np.min(vol.spacing))
    numbers = {"level": level, "backend": backend, "n_points": int(mesh.n_points),
               "n_faces": int(mesh.n_cells), "area": surface_area(mesh) if mesh.n_points else 0.0,
               "extract_seconds": extract_seconds, "render_seconds": render_seconds,
               "draw_seconds": None if img is None else img.info["seconds"],
               "raycast_seconds": ray_seconds, "voxel": voxel, "error": error}
    depth_map = None
    if img is None:
        numbers.update(rmse=None, silhouette_iou=None, depth_median=None, depth_p95=None, depth_max=None)
        err = None
    else:
        a, b = img.alpha > 0.5, ray.alpha > 0.5
        union = np.count_nonzero(a | b)
        both = a & b & np.isfinite(img.depth) & np.isfinite(ray.depth)
        dd = img.depth[both].astype(np.float64) - ray.depth[both]
        numbers.update(rmse=metrics.rmse(img, ray),
                       silhouette_iou=float(np.count_nonzero(a & b) / union) if union else None,
                       depth_median=float(np.median(np.abs(dd))) if dd.size else None,
                       depth_p95=float(np.percentile(np.abs(dd), 95)) if dd.size else None,
                       depth_max=float(np.abs(dd).max()) if dd.size else None)
        err = metrics.error_map(img, ray)
        depth_map = np.full(a.shape, np.nan)
        depth_map[both] = dd / voxel
    return {"ray": ray, "mesh_image": img, "error_map": err, "depth_map": depth_map, "numbers": numbers}


# --- figure -------------------------------------------------------------------------------------
def _figure(vol, tf, cam, ref, ref_info, methods, results, iso_out, bg, panel_size):
    import matplotlib as mpl
    from matplotlib.figure import Figure

    ncols = 1 + len(methods) + (2 if iso_out is not None else 0)
    aspect = cam.height / cam.width
    fig = Figure(figsize=(panel_size * ncols + 0.9, panel_size * (2 * aspect) + 0.9), layout="constrained")
    axes = fig.subplots(2, ncols, squeeze=False)
    for ax in axes.ravel()[1:]:
        if ax is not axes[1, 0]:  # the transfer-function plot keeps its axes
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0, 0].set_xticks([])
    axes[0, 0].set_yticks([])

    maps = [r["error_map"] for r in results.values() if r["error_map"] is not None]
    if iso_out is not None and iso_out["error_map"] is not None:
        maps.append(iso_out["error_map"])
    vmax = max([float(np.percentile(m, 99.5)) for m in maps] + [1e-3])
    err_norm = mpl.colors.Normalize(0.0, vmax)
    err_cmap = mpl.colormaps["inferno"]
    small = dict(fontsize=7)

    def show(ax, img, title):
        ax.imshow(img.to_uint8(background=bg), interpolation="nearest")
        ax.set_title(title, **small)

    def fail(ax, title, msg):
        ax.set_title(title, **small)
        ax.text(0.5, 0.5, _wrap(msg, 28), ha="center", va="center", transform=ax.transAxes, fontsize=6,
                color="firebrick")

    # Reference column: image and the transfer function with the iso level
    t = ref_info.get("seconds")
    label = {"raycast": "reference: raycast, step/4", "numpy": "reference: numpy float64"}.get(
        ref_info["kind"], "reference")
    show(axes[0, 0], ref, f"{label}\n{t:.3f} s" if t is not None else label)
    tf.plot(ax=axes[1, 0])
    axes[1, 0].tick_params(labelsize=5)
    axes[1, 0].set_xlabel("scalar", fontsize=6)
    axes[1, 0].set_ylabel("opacity", fontsize=6)
    if iso_out is not None:
        axes[1, 0].axvline(iso_out["numbers"]["level"], color="tab:blue", lw=1, ls="--")
    axes[1, 0].set_title("transfer function" + (f", iso {iso_out['numbers']['level']:.4g}" if iso_out else ""),
                         **small)

    im = None
    for c, name in enumerate(methods, start=1):
        r, n = results[name], results[name]["numbers"]
        if r["image"] is None:
            fail(axes[0, c], name, n["error"])
            axes[1, c].set_axis_off()
            continue
        show(axes[0, c], r["image"], f"{name}\n{n['seconds']:.3f} s, RMSE {n['rmse']:.4f}")
        im = axes[1, c].imshow(r["error_map"], cmap=err_cmap, norm=err_norm, interpolation="nearest")
        axes[1, c].set_title(f"|{name} - ref|, max {n['max_abs']:.3f}", **small)

    if iso_out is not None:
        c = ncols - 2
        n = iso_out["numbers"]
        show(axes[0, c], iso_out["ray"], f"isosurface, ray cast\n{n['raycast_seconds']:.3f} s")
        if iso_out["depth_map"] is not None:
            cmap = mpl.colormaps["coolwarm"].with_extremes(bad=(0.85, 0.85, 0.85))
            dm = axes[1, c].imshow(iso_out["depth_map"], cmap=cmap, vmin=-1.0, vmax=1.0, interpolation="nearest")
            axes[1, c].set_title(f"depth mesh - ray [voxels]\nmedian |d| {n['depth_median'] / n['voxel']:.3f}",
                                 **small)
            cax = axes[1, c].inset_axes([0.1, 0.06, 0.8, 0.05])  # inside the panel: columns keep their width
            fig.colorbar(dm, cax=cax, orientation="horizontal").ax.tick_params(labelsize=5)
        c = ncols - 1
        if iso_out["mesh_image"] is None:
            fail(axes[0, c], f"isosurface mesh ({n['backend']})", n["error"])
            axes[1, c].set_axis_off()
        else:
            show(axes[0, c], iso_out["mesh_image"],
                 f"mesh ({n['backend']}), {n['n_faces']:,} triangles\n"
                 f"{n['extract_seconds']:.3f} + {n['render_seconds']:.3f} s, RMSE {n['rmse']:.4f}")
            im = axes[1, c].imshow(iso_out["error_map"], cmap=err_cmap, norm=err_norm, interpolation="nearest")
            axes[1, c].set_title(f"|mesh - ray|, IoU {n['silhouette_iou']:.4f}", **small)
    if im is not None:
        cb = fig.colorbar(mpl.cm.ScalarMappable(norm=err_norm, cmap=err_cmap), ax=axes[1, :].tolist(),
                          fraction=0.02, pad=0.01)
        cb.ax.tick_params(labelsize=5)
        cb.set_label("max over RGBA of |error|", fontsize=6)
    nz, ny, nx = vol.shape
    fig.suptitle(f"{vol.name or 'volume'}: {nx} x {ny} x {nz} voxels, {cam.width} x {cam.height} pixels; "
                 "times warm, errors over premultiplied RGBA", fontsize=8)
    return fig


def _wrap(text, width):
    import textwrap

    return "\n".join(textwrap.wrap(str(text), width)[:8])


def _json_safe(value):
    """Floats that are NaN / inf become None; numpy scalars plain Python; tuples lists."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return repr(value)
