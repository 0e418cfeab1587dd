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
``img.info["memory_bytes"]`` reports their size (and that of the gradient stack below).

Gradient terms
--------------
A TF with ``gradient_opacity`` or a ``TransferFunction2D`` reads a second texture, as GPU slicers
do: the per-voxel ``|grad f|`` (central differences at the voxel centres,
``scene_params.voxel_gradient``) as one float32 stack in the layout of the drawn one, built only for
such a TF and only for the drawn axis (cached per axis). Each slice sample filters it with the
scalar's bilinear weights (invalid voxels dropped alike) and is classified by ``(s, |grad f|)``
(``tf_eval_gradient``). Integrating models only (``mip`` / ``minip`` reject it); there is no
``gradient`` option. A TF without gradient terms renders exactly as before.

Options
-------
model : {"emission_absorption", "absorption", "mip", "minip"}
    MIP / MinIP take the max / min of the slice samples, then the TF colour (docs/conventions.md).
    A TF with gradient terms needs an integrating model (see above).
interpolation : {"trilinear", "nearest"}
    ``trilinear`` means bilinear inside the slice (the slice lies on a voxel plane). Default
    ``"nearest"`` for a labels volume (``kind="labels"``), which rejects ``"trilinear"``.
opacity_correction : bool
    See above (default True).
compositing : {"back_to_front", "front_to_back"}
    Blending order of the slices (default back to front, as the lecture draws them).
early_termination : float or None
    Front to back only: stop a pixel once its opacity reaches this (default None: off).
clip_planes : sequence of (point, normal) or None
    Keep ``(x - point) . normal >= 0`` (world; at most 8 planes). Applied at the sample positions: a
    slice sample outside contributes nothing, so a cut is resolved to one slice spacing (ray casting
    cuts exactly; ``tests/test_clip.py`` compares the two).
crop : (lo, hi) or None
    Keep the world box ``lo <= x <= hi``, at the sample positions as ``clip_planes``.
trace : bool
    Put the world corners of every drawn slice polygon in ``img.info["polygons"]`` (drawing order).
    Also the samples each pixel took, int32 ``(H, W)``, in ``img.info["samples_per_pixel"]``.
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
from ..scene.image import Image
from ..kernels import constants
from .. import models as _models
from . import gradient_tf, launch, scene_params
from .registry import MethodSpec, Option, register_method
from . import options as _options
from . import slicing2d_kernel as _kernel_module

MODELS = ("emission_absorption", "absorption", "mip", "minip")
_AXIS_NAMES = "xyz"
# Stack axis -> (u, v) in-plane axes and the transpose of data (nz, ny, nx) giving (n_a, n_v, n_u)
_IN_PLANE = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
_TRANSPOSE = {0: (2, 0, 1), 1: (1, 0, 2), 2: (0, 1, 2)}

OPTIONS = _options.table(
    "interpolation", "early_termination", "clip_planes", "crop", "threads", "device",
    compositing={"default": "back_to_front", "doc": "blending order of the slices (back to front, as the lecture "
                                                    "draws them)"},
    opacity_correction=Option(True, check=lambda v, ctx: _validate.boolean("opacity_correction", v),
                              doc="per-pixel path length through each slab; False: the classic too-bright "
                                  "off-axis artefact"),
    trace=Option(False, check=lambda v, ctx: _validate.boolean("trace", v),
                 doc="the drawn slice polygons in img.info['polygons']"))


# --- the three stacks ---------------------------------------------------------------------------------
def slice_stacks(wp, vol, device):
    """The three slice-contiguous float32 stacks (and validity stacks) of ``vol`` on ``device`` (cached).

    Returns ``{axis: (tex, valid)}`` and the bytes they occupy.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume (the stacks are cached on it).
    device : str
        The Warp device.

    Returns
    -------
    stacks : dict
        Stack axis (0, 1, 2 for x, y, z) -> ``(tex, valid)``: the float32 stack ``(n_axis, n_v, n_u)``
        and its 0/1 validity (a 1x1x1 dummy without invalid voxels).
    nbytes : int
        Their size in bytes (dummies not counted).
    """
    key = ("slicing2d_stacks", device)
    with scene_params._lock:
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


def gradient_stack(wp, vol, axis, device, threads):
    """The per-voxel ``|grad f|`` (central differences, ``scene_params.voxel_gradient``) as a float32
    stack in the layout of stack ``axis`` (cached on the volume per axis; built only for a TF with
    gradient terms, only for the drawn stack).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume.
    axis : int
        The stack axis, 0, 1 or 2 for x, y, z.
    device : str
        The Warp device.
    threads : int
        CPU threads computing the gradient.

    Returns
    -------
    grad : warp.array
        ``(n_axis, n_v, n_u)`` float32 magnitudes in scalar units per world unit.
    nbytes : int
        Its size in bytes.
    """
    key = ("slicing2d_gradient", axis, device)
    with scene_params._lock:
        if key not in vol._derived:
            gmag = scene_params.voxel_gradient(wp, vol, "central", device, threads).numpy()
            stack = np.ascontiguousarray(gmag.transpose(_TRANSPOSE[axis]))
            vol._derived[key] = (wp.array(stack, dtype=float, device=device), stack.nbytes)
        return vol._derived[key]


def stack_axis(vol, cam):
    """Axis of the drawn stack and the view vector that chose it (orthographic: the view direction;
    perspective: eye to box centre).

    Parameters
    ----------
    vol : Volume
        The volume (its centre, for perspective).
    cam : Camera
        The camera.

    Returns
    -------
    axis : int
        0, 1 or 2 for x, y, z: the largest component of ``view`` in magnitude.
    view : numpy.ndarray
        The unit view vector, shape (3,), world ``(x, y, z)``.
    """
    view = cam.direction
    if not cam.parallel_projection:
        to_center = vol.center - cam.position
        if np.linalg.norm(to_center) > 1e-12 * max(vol.diagonal, 1e-300):
            view = to_center / np.linalg.norm(to_center)
    return int(np.argmax(np.abs(view))), view


def slice_polygons(vol, axis, order):
    """World corners (4, 3) of the slice rectangles of stack ``axis``, in the order ``order``.

    Parameters
    ----------
    vol : Volume
        The volume.
    axis : int
        The stack axis, 0, 1 or 2 for x, y, z.
    order : iterable of int
        Slice indices along ``axis``.

    Returns
    -------
    list of numpy.ndarray
        One (4, 3) array of world ``(x, y, z)`` corners per slice.
    """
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


#: ``MethodSpec.resolve``: the object-order rules of :func:`.launch.resolve_object_order_options`
resolve_options = launch.object_order_resolver("slicing2d", OPTIONS, MODELS)


def render_slicing2d(vol, tf, cam, **opt):
    """Render ``vol`` by 2-D texture slicing (options resolved by :func:`resolve_options`).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    cam : Camera
        The camera, orthographic or perspective.
    **opt
        Every option, resolved (``model`` included).

    Returns
    -------
    Image
        ``rgba`` ``(H, W, 4)``, ``scalar`` for ``mip`` / ``minip``, and ``info`` with the entries the
        module docstring lists.
    """
    t_start = time.perf_counter()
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
    grad_bytes = 0
    if gradient_tf.needs_gradient(tf):
        st.grad, grad_bytes = gradient_stack(wp, vol, axis, device, threads)
    else:
        st.grad = tex  # never read: the kernel reads it only for a TF with gradient terms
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
    sp.model = _models.code(opt["model"])
    sp.interpolation = constants.INTERPOLATIONS[opt["interpolation"]]
    sp.compositing = constants.COMPOSITINGS[opt["compositing"]]
    sp.correction = int(opt["opacity_correction"])
    sp.termination = _options.kernel_termination(opt["early_termination"])
    sp.clip = scene_params.clip_params(wp, opt["clip_planes"], opt["crop"], vol.origin, device)
    cp = scene_params.camera_params(wp, cam, vol)
    tfp = scene_params.tf_params(wp, tf, device)

    rgba, scalar, samples, tiles, kernel_seconds = launch.launch_pixels(
        wp, _kernel_module.slicing2d_kernel, cam, [cp, st, tfp, sp], device=device, threads=threads)

    count = dims[axis]
    back_to_front = list(range(count - 1, -1, -1)) if view[axis] > 0 else list(range(count))
    info = {
        "options": dict(opt),
        "stack": _AXIS_NAMES[axis],
        "slices": count,
        "memory_bytes": nbytes + grad_bytes,
        "memory_note": "three slice-contiguous float32 copies of the volume, one per stack axis"
                       + (", and the |grad f| stack of the drawn axis" if grad_bytes else ""),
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
    img = launch.output_image("slicing2d", opt, cam, rgba, scalar, samples, info)
    img.info["seconds"] = time.perf_counter() - t_start
    return img


register_method(MethodSpec(
    "slicing2d", render_slicing2d, MODELS, OPTIONS, resolve=resolve_options,
    bytes_per_voxel=12,  # three slice-contiguous float32 stacks
    sweep={"image_scale": (1.0, 0.5, 0.25), "interpolation": ("trilinear", "nearest"),
           "opacity_correction": (True, False)},
    sweep_quick={"image_scale": (1.0, 0.5), "interpolation": ("trilinear", "nearest"),
                 "opacity_correction": (True, False)},
    cost=10.0,
    variants={"slicing2d": {}, "slicing2d_uncorrected": {"opacity_correction": False}},
    doc="2-D texture slicing: the axis-aligned stack closest to the view, blended slice by slice"))
