"""``method="slicing2d"``: 2-D texture slicing, object order (lecture 11.3).

The volume is cut along its three grid axes into stacks of 2-D slices (the voxel planes
``k = const``, ``j = const``, ``i = const``), each stack held as its own slice-contiguous texture.
For a view the stack whose axis is closest to the view direction is drawn (the dominant component
of the view direction; perspective: of the direction from the eye to the box centre): every slice
is a textured rectangle on its voxel plane, sampled *bilinearly* in its two in-plane axes,
classified by the transfer function and blended into the framebuffer back to front. The stack
switches abruptly where two components of the view direction are equal (45 degrees), one of the
method's known artefacts.

Opacity
-------
Slice ``s`` stands for the slab of thickness ``w_s = d`` around it (``d`` the voxel spacing along
the stack axis; ``d / 2`` for the two end slices, so the slabs tile the box exactly). A ray crossing
that slab at angle ``theta`` to the stack axis travels ``d / |cos theta|`` through it:

- ``opacity_correction=True`` (default): ``alpha_s = 1 - exp(-kappa w_s / |cos theta|)`` per pixel,
  the exact correction for the tilted path (docs/conventions.md, "Transfer function and units");
- ``opacity_correction=False``: ``alpha_s = 1 - exp(-kappa w_s)``, the classic fixed-distance
  blending. The optical depth then comes out ``cos theta`` times too small, so oblique views and
  the off-axis parts of a perspective view look too thin / too bright (the lecture's "Volumen wird
  in diesen Bereichen zu hell dargestellt"); ``tests/test_slicing.py`` measures it.

Memory
------
The method keeps three copies of the volume, one per stack axis, as float32 textures whose slices
are contiguous (``(nz, ny, nx)``, ``(ny, nz, nx)``, ``(nx, nz, ny)``), plus three validity stacks when
the volume holds NaN voxels: three times the memory of one float32 volume (the lecture's
"Dreifache Datenmenge"). They are built once per volume and device and cached on the volume;
``img.info["memory_bytes"]`` reports their size.

Options
-------
model : {"emission_absorption", "absorption", "mip", "minip"}
    MIP / MinIP take the max / min of the slice samples, then the TF colour (docs/conventions.md).
interpolation : {"trilinear", "nearest"}
    ``trilinear`` means bilinear inside the slice (the slice lies on a voxel plane).
opacity_correction : bool
    See above (default True).
compositing : {"back_to_front", "front_to_back"}
    Blending order of the slices (default back to front, as the lecture draws them).
early_termination : float or None
    Front to back only: stop a pixel once its opacity reaches this (default None: off).
trace : bool
    Put the world corners of every drawn slice polygon in ``img.info["polygons"]`` (drawing order).
threads : int
    CPU threads (default all cores); the image is bit-identical for any count.
device : str
    ``"cpu"`` (default) or a CUDA device.

``img.info`` reports ``stack`` (``"x"``, ``"y"`` or ``"z"``, the stack axis), ``slices``,
``memory_bytes``, ``samples`` and the timings.
"""

from __future__ import annotations

import time

import numpy as np

from .. import _device, _parallel, _validate
from ..image import Image
from ..kernels import constants
from . import _options, _scene, register
from . import slicing2d_kernel as _kernel_module

MODELS = ("emission_absorption", "absorption", "mip", "minip")
_PROJECTIONS = ("mip", "minip")
_COMPOSITINGS = ("back_to_front", "front_to_back")
_AXIS_NAMES = "xyz"
# Stack axis -> (u, v) in-plane axes and the transpose of data (nz, ny, nx) giving (n_a, n_v, n_u)
_IN_PLANE = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
_TRANSPOSE = {0: (2, 0, 1), 1: (1, 0, 2), 2: (0, 1, 2)}

OPTIONS = ("model", "interpolation", "compositing", "early_termination", "threads", "device")
EXTRA = {"opacity_correction": (True, lambda v: _validate.boolean("opacity_correction", v)),
         "trace": (False, lambda v: _validate.boolean("trace", v))}


# --- option handling shared with slicing3d ----------------------------------------------------------
def resolve_slicing_options(method, vol, options, shared, extra):
    """Check ``options`` against the ``shared`` names of ``_options`` plus ``extra`` (name -> (default,
    check)); models are ``MODELS``, compositing defaults to back to front, early termination to off."""
    valid = set(shared) | set(extra)
    unknown = sorted(set(options) - valid)
    if unknown:
        raise TypeError(f"method {method!r} got unknown option(s) {', '.join(map(repr, unknown))}; "
                        f"valid: {', '.join(sorted(valid))}")
    given = {k: v for k, v in options.items() if k in shared}
    given.setdefault("compositing", "back_to_front")
    model = given.get("model", "emission_absorption")
    if isinstance(model, str) and model in constants.MODELS and model not in MODELS:
        raise ValueError(f"model {model!r} is not available for method {method!r}; valid: {', '.join(MODELS)}")
    opt, explicit = _options.resolve(method, shared, given, vol=vol, models=MODELS)
    explicit = set(options)
    for name, (default, check) in extra.items():
        opt[name] = check(options.get(name, default))
    if opt["compositing"] not in _COMPOSITINGS:
        raise ValueError(f"compositing {opt['compositing']!r}; valid: {', '.join(_COMPOSITINGS)}")
    if "compositing" in explicit and opt["model"] in _PROJECTIONS:
        raise ValueError(f"option 'compositing' applies to models emission_absorption, absorption, "
                         f"not to model {opt['model']!r}")
    et = opt["early_termination"]
    if et is _options.AUTO:
        et = None
    if et is not None:
        if opt["compositing"] != "front_to_back":
            raise ValueError("early_termination needs compositing='front_to_back' (slices blended back to "
                             "front cannot know what lies in front); pass early_termination=None")
        if opt["model"] in _PROJECTIONS:
            raise ValueError(f"early_termination applies to models emission_absorption, absorption, "
                             f"not to model {opt['model']!r}")
    opt["early_termination"] = et
    return opt, explicit


def output_image(method, opt, cam, rgba, scalar, samples, info):
    """Wrap the kernel outputs into an ``Image`` with the common report entries."""
    shape = (cam.height, cam.width)
    total = int(samples.numpy().astype(np.int64).sum())
    info = dict(info)
    info.update({"method": method, "model": opt["model"], "samples": total})
    k = info.get("kernel_seconds", 0.0)
    info["samples_per_second"] = total / k if k > 0 else float("nan")
    if opt["early_termination"] is not None:
        info["early_termination_alpha_bound"] = 1.0 - float(opt["early_termination"])
    return Image(rgba.numpy().reshape(shape + (4,)),
                 scalar=scalar.numpy().reshape(shape) if opt["model"] in _PROJECTIONS else None, info=info)


def launch_pixels(wp, kernel, cam, inputs, *, device, threads):
    """Allocate the per-pixel outputs and launch ``kernel(*inputs, pixel_offset, rgba, scalar,
    samples)`` over the image in row tiles on every core; returns the outputs, the tile count and
    the kernel seconds (shared by both slicing methods)."""
    n = cam.width * cam.height
    rgba = wp.empty(n, dtype=wp.vec4, device=device)
    scalar = wp.empty(n, dtype=float, device=device)
    samples = wp.empty(n, dtype=int, device=device)
    t_kernel = time.perf_counter()
    tiles = _parallel.launch_tiles(wp, kernel, n, lambda off: list(inputs) + [off, rgba, scalar, samples],
                                   device=device, threads=threads, tile=tile_size(cam, threads))
    wp.synchronize_device(device)
    return rgba, scalar, samples, tiles, time.perf_counter() - t_kernel


def tile_size(cam, threads):
    """Pixels per tile: whole rows, about 8 tiles per thread for load balance."""
    rows = max(1, cam.height // max(1, 8 * threads))
    return rows * cam.width


# --- the three stacks ---------------------------------------------------------------------------------
def slice_stacks(wp, vol, device):
    """The three slice-contiguous float32 stacks (and validity stacks) of ``vol`` on ``device`` (cached).

    Returns ``{axis: (tex, valid)}`` and the bytes they occupy.
    """
    key = ("slicing2d_stacks", device)
    with _scene._lock:
        if key not in vol._derived:
            field = vol.as_float32()
            mask = vol.finite_mask.astype(np.float32) if vol.has_invalid else None
            stacks, nbytes = {}, 0
            for axis, perm in _TRANSPOSE.items():
                tex = np.ascontiguousarray(field.transpose(perm))
                nbytes += tex.nbytes
                if mask is not None:
                    valid_np = np.ascontiguousarray(mask.transpose(perm))
                    nbytes += valid_np.nbytes
                    valid = wp.array(valid_np, dtype=float, device=device)
                else:
                    valid = wp.zeros((1, 1, 1), dtype=float, device=device)
                stacks[axis] = (wp.array(tex, dtype=float, device=device), valid)
            vol._derived[key] = (stacks, nbytes)
        return vol._derived[key]


def stack_axis(vol, cam):
    """Axis of the drawn stack and the view vector that chose it (orthographic: the view direction;
    perspective: eye to box centre)."""
    view = cam.direction
    if not cam.parallel_projection:
        to_center = vol.center - cam.position
        if np.linalg.norm(to_center) > 1e-12 * max(vol.diagonal, 1e-300):
            view = to_center / np.linalg.norm(to_center)
    return int(np.argmax(np.abs(view))), view


def slice_polygons(vol, axis, order):
    """World corners (4, 3) of the slice rectangles of stack ``axis``, in the order ``order``."""
    lo, hi = vol.bounds
    ua, va = _IN_PLANE[axis]
    polys = []
    for s in order:
        quad = np.empty((4, 3))
        quad[:, axis] = lo[axis] + s * vol.spacing[axis]
        quad[:, ua] = [lo[ua], hi[ua], hi[ua], lo[ua]]
        quad[:, va] = [lo[va], lo[va], hi[va], hi[va]]
        polys.append(quad)
    return polys


@register("slicing2d")
def render_slicing2d(vol, tf, cam, **options):
    """Render ``vol`` by 2-D texture slicing (see the module docstring for the options)."""
    t_start = time.perf_counter()
    opt, _ = resolve_slicing_options("slicing2d", vol, options, OPTIONS, EXTRA)
    wp = _device.warp()
    device, threads = opt["device"], opt["threads"]

    axis, view = stack_axis(vol, cam)
    stacks, nbytes = slice_stacks(wp, vol, device)
    tex, valid = stacks[axis]
    ua, va = _IN_PLANE[axis]
    dims = vol.dimensions
    st = _kernel_module.SliceStack()
    st.tex = tex
    st.valid = valid
    st.has_invalid = int(vol.has_invalid)
    st.axis, st.axis_u, st.axis_v = axis, ua, va
    st.count = dims[axis]
    st.spacing = float(vol.spacing[axis])
    st.inv_spacing_u = float(1.0 / vol.spacing[ua])
    st.inv_spacing_v = float(1.0 / vol.spacing[va])
    st.max_u = float(dims[ua] - 1)
    st.max_v = float(dims[va] - 1)
    extent = vol.bounds[1] - vol.bounds[0]
    st.box_lo = wp.vec3(0.0, 0.0, 0.0)
    st.box_hi = wp.vec3(*(float(e) for e in extent))

    sp = _kernel_module.Slice2DParams()
    sp.model = constants.MODELS[opt["model"]]
    sp.interpolation = constants.INTERPOLATIONS[opt["interpolation"]]
    sp.compositing = constants.COMPOSITINGS[opt["compositing"]]
    sp.correction = int(opt["opacity_correction"])
    sp.termination = 2.0 if opt["early_termination"] is None else float(opt["early_termination"])
    cp = _scene.camera_params(wp, cam, vol)
    tfp = _scene.tf_params(wp, tf, device)

    rgba, scalar, samples, tiles, kernel_seconds = launch_pixels(
        wp, _kernel_module.slicing2d_kernel, cam, [cp, st, tfp, sp], device=device, threads=threads)

    count = dims[axis]
    back_to_front = list(range(count - 1, -1, -1)) if view[axis] > 0 else list(range(count))
    info = {
        "options": dict(opt),
        "stack": _AXIS_NAMES[axis],
        "slices": count,
        "memory_bytes": nbytes,
        "memory_note": "three slice-contiguous float32 copies of the volume, one per stack axis",
        "opacity_correction": opt["opacity_correction"],
        "threads": threads if device == "cpu" else 1,
        "tiles": tiles,
        "device": device,
        "kernel_seconds": kernel_seconds,
    }
    if opt["trace"]:
        order = back_to_front if opt["compositing"] == "back_to_front" else back_to_front[::-1]
        info["slice_order"] = order
        info["polygons"] = slice_polygons(vol, axis, order)
    img = output_image("slicing2d", opt, cam, rgba, scalar, samples, info)
    img.info["seconds"] = time.perf_counter() - t_start
    return img
