"""Launch helpers shared by the object-order and slice-based methods (slicing2d, slicing3d, splatting).

Their options follow one rule set (:func:`resolve_object_order_options`): compositing back to front by
default, early termination off unless asked for (and then only front to back), no compositing order
for the projection models. :func:`launch_pixels` allocates the per-pixel outputs and launches a kernel
over row tiles on every core; :func:`output_image` wraps the outputs into an :class:`~warpvol.Image`.
"""

from __future__ import annotations

import time

import numpy as np

from .. import _parallel
from .. import models as _models
from ..scene.image import Image
from . import options as _options

__all__ = ["resolve_object_order_options", "object_order_resolver", "launch_pixels", "output_image", "tile_size"]


def resolve_object_order_options(method, vol, cam, given, table, models):
    """Resolve ``given`` against the option ``table`` of ``method`` (rendering ``models``).

    Returns the resolved options (``model`` included). Early termination left at ``"auto"`` is off;
    given, it needs front-to-back compositing and an integrating model.

    Parameters
    ----------
    method : str
        The method's name (for messages).
    vol : Volume
        The volume (the default ``step`` and its lower limit come from it).
    cam : Camera
        The camera of the render (in the options' check context).
    given : dict
        The options the caller passed.
    table : dict
        The method's option table, name -> :class:`~warpvol.Option` (:func:`.options.table`).
    models : sequence of str
        The models the method renders; the first is the default.

    Returns
    -------
    dict
        ``model`` and every option of ``table`` with its value; ``early_termination`` is ``None``
        (off) or a threshold in (0, 1].
    """
    opt, explicit = _options.resolve(method, table, given, vol=vol, models=models, cam=cam)
    projections = _models.projections(models)
    if "compositing" in explicit and opt["model"] in projections:
        raise ValueError(f"option 'compositing' applies to models {', '.join(_models.integrating(models))}, "
                         f"not to model {opt['model']!r}")
    et = opt["early_termination"]
    if et is _options.AUTO:
        et = None
    if et is not None:
        if opt["compositing"] != "front_to_back":
            raise ValueError("early_termination needs compositing='front_to_back' (slices blended back to "
                             "front cannot know what lies in front); pass early_termination=None")
        if opt["model"] in projections:
            raise ValueError(f"early_termination applies to models {', '.join(_models.terminating(models))}, "
                             f"not to model {opt['model']!r}")
    opt["early_termination"] = et
    return opt


def object_order_resolver(method, table, models):
    """The ``MethodSpec.resolve`` callable ``(vol, cam, given) -> options`` of an object-order method.

    Parameters
    ----------
    method : str
        The method's name.
    table : dict
        Its option table, name -> :class:`~warpvol.Option`.
    models : sequence of str
        The models it renders.

    Returns
    -------
    callable
        ``resolve(vol, cam, given)``: :func:`resolve_object_order_options` for this method.
    """
    def resolve(vol, cam, given):
        return resolve_object_order_options(method, vol, cam, given, table, models)

    resolve.__doc__ = f"Validate and complete the {method} options (:func:`resolve_object_order_options`)."
    return resolve


def output_image(method, opt, cam, rgba, scalar, samples, info):
    """Wrap the kernel outputs into an ``Image`` with the common report entries.

    Parameters
    ----------
    method : str
        The method's name (``info["method"]``).
    opt : dict
        The resolved options (``model`` and ``early_termination`` are read).
    cam : Camera
        The camera; its ``height`` and ``width`` shape the image.
    rgba : warp.array
        ``H * W`` premultiplied ``vec4`` pixels, row 0 first.
    scalar : warp.array
        ``H * W`` float32 projected scalars (kept for projection models only).
    samples : warp.array
        ``H * W`` int32 sample counts per pixel (summed into ``info["samples"]``).
    info : dict
        The method's own report entries (``kernel_seconds`` gives ``samples_per_second``).

    Returns
    -------
    Image
        ``rgba`` of shape ``(H, W, 4)``, ``scalar`` of shape ``(H, W)`` or ``None``, and ``info``.
    """
    shape = (cam.height, cam.width)
    total = int(samples.numpy().astype(np.int64).sum())
    info = dict(info)
    info.update({"method": method, "model": opt["model"], "samples": total})
    k = info.get("kernel_seconds", 0.0)
    info["samples_per_second"] = total / k if k > 0 else float("nan")
    if opt["early_termination"] is not None:
        info["early_termination_alpha_bound"] = 1.0 - float(opt["early_termination"])
    if opt.get("trace"):
        info["samples_per_pixel"] = samples.numpy().reshape(shape).copy()  # the work map
    projection = opt["model"] in _models.projections()
    return Image(rgba.numpy().reshape(shape + (4,)),
                 scalar=scalar.numpy().reshape(shape) if projection else None, info=info)


def launch_pixels(wp, kernel, cam, inputs, *, device, threads):
    """Allocate the per-pixel outputs and launch ``kernel(*inputs, pixel_offset, rgba, scalar,
    samples)`` over the image in row tiles on every core; returns the outputs, the tile count and
    the kernel seconds.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    kernel : warp.Kernel
        One thread per pixel; its last four inputs are the pixel offset of the tile and the outputs.
    cam : Camera
        The camera (image size and tiling).
    inputs : sequence
        The kernel's other inputs, in order.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    threads : int
        CPU threads launching tiles.

    Returns
    -------
    tuple
        ``(rgba, scalar, samples, tiles, kernel_seconds)``: the ``H * W`` output arrays, the number
        of tiles launched and the wall-clock seconds of the launches.
    """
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
    """Pixels per tile: whole rows, about 8 tiles per thread for load balance.

    Parameters
    ----------
    cam : Camera
        The camera (image ``width`` and ``height`` in pixels).
    threads : int
        The CPU threads sharing the tiles.

    Returns
    -------
    int
        A multiple of ``cam.width``, at least one row.
    """
    rows = max(1, cam.height // max(1, 8 * threads))
    return rows * cam.width
