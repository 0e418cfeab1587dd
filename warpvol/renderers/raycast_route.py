"""Which ray-casting kernel renders a scene, and which Warp modules a render loads.

Four kernels render ray casts; the scene's options pick one (:func:`kernel_route`), and every pick
renders the same image as the general kernel:

- ``raycast_composite_kernel``: unshaded emission-absorption or absorption, post-classified, front to
  back, a whole image without geometry (:func:`composite_only`);
- ``raycast_shaded_packed_kernel``: Phong-shaded emission-absorption whose every sample reads the
  gradient volume (:func:`shaded_only` and :func:`packed`);
- ``raycast_shaded_kernel``: the other shaded emission-absorption scenes;
- ``raycast_kernel``: everything else (other models, pre-classification, pre-integration, labels,
  bricks, geometry, TFs with gradient terms).

:func:`kernel_modules` lists the modules a CPU render of a scene launches, from the same route, so
``warpvol render`` can load them all at once before it renders (docs/conventions.md, "Start-up").
Tests switch :data:`COMPOSITE_FAST_PATH` and :data:`SHADED_FAST_PATH` off to compare the kernels.
"""

from __future__ import annotations

from .. import _device
from ..kernels import constants
from . import cell_grid, gradient_tf
from . import options as _options

_kernel_module = _device.lazy_module(__package__ + ".raycast_kernel")
_composite_module = _device.lazy_module(__package__ + ".raycast_composite_kernel")
_shaded_kernel_module = _device.lazy_module(__package__ + ".raycast_shaded_kernel")
_packed_kernel_module = _device.lazy_module(__package__ + ".raycast_shaded_packed_kernel")

#: Use ``raycast_composite_kernel`` (and ``raycast_shaded_kernel``) where it applies (tests switch it
#: off to compare them with the general kernel).
COMPOSITE_FAST_PATH = True
#: Use ``raycast_shaded_kernel`` for shaded emission-absorption (with ``COMPOSITE_FAST_PATH``).
SHADED_FAST_PATH = True

#: ``raycast_composite_kernel`` packs a pixel as ``row * 65536 + col``: wider or taller images take
#: the general kernel (the same image).
PIXEL_ORDER_MAX = 65535


def interpolation_code(vol, interpolation):
    """The kernels' code of ``interpolation`` for ``vol``: ``INTERP_LABELS`` for trilinear on labels.

    Parameters
    ----------
    vol : Volume
        The volume (its ``kind``).
    interpolation : str
        ``"trilinear"`` or ``"nearest"``.
    """
    if interpolation == "trilinear" and _options.is_labels(vol):
        return constants.INTERP_LABELS
    return constants.INTERPOLATIONS[interpolation]


def composite_only(opt, brick, vol=None, cam=None):
    """Whether ``raycast_composite_kernel`` renders this scene (the same image as the general one):
    unshaded emission-absorption or absorption, post-classified, front to back, a whole image
    without geometry, no labels, at most :data:`PIXEL_ORDER_MAX` pixels a side.

    Parameters
    ----------
    opt : dict
        The resolved options (``raycast.resolve_options``).
    brick : object or None
        The brick of a distributed render (``None``: the whole image).
    vol : Volume, optional
        The volume (labels take the general kernel).
    cam : Camera, optional
        The camera (its image size).
    """
    if vol is not None and interpolation_code(vol, opt["interpolation"]) == constants.INTERP_LABELS:
        return False  # the label-indicator sample is the general kernel's
    if cam is not None and max(cam.width, cam.height) > PIXEL_ORDER_MAX:
        return False  # beyond the packed visiting order (pixel_order)
    return (COMPOSITE_FAST_PATH and brick is None and opt["model"] in ("emission_absorption", "absorption")
            and opt["classification"] == "post" and opt["compositing"] == "front_to_back"
            and opt["shading"] is None and opt.get("geometry") is None)


def shaded_only(opt, brick, vol):
    """Whether a shaded kernel (``raycast_shaded_kernel`` or ``raycast_shaded_packed_kernel``) renders
    this scene (the same image as the general kernel): Phong-shaded emission-absorption,
    post-classified, front to back, a whole image without geometry, no labels, no ``requires_grad``.

    Parameters
    ----------
    opt : dict
        The resolved options (``raycast.resolve_options``).
    brick : object or None
        The brick of a distributed render (``None``: the whole image).
    vol : Volume
        The volume.
    """
    if interpolation_code(vol, opt["interpolation"]) == constants.INTERP_LABELS:
        return False
    return (COMPOSITE_FAST_PATH and SHADED_FAST_PATH and brick is None and opt["model"] == "emission_absorption"
            and opt["classification"] == "post" and opt["compositing"] == "front_to_back"
            and opt["shading"] is not None and opt.get("geometry") is None and not opt.get("requires_grad"))


def packed(scheme, interpolation, n_gradients, vol):
    """Whether every shaded sample reads the gradient volume (``gradient="cached"`` or a cached
    ``"central"``: the kernels' ``scheme`` is ``GRADIENT_CACHED`` and the gradient volume holds
    ``n_gradients`` > 1 voxels; trilinear, no invalid voxels): then ``raycast_shaded_packed_kernel``
    renders the scene (with ``SHADED_FAST_PATH``), else ``raycast_shaded_kernel``.

    Parameters
    ----------
    scheme : int
        The kernels' gradient code (``constants.GRADIENTS`` or ``GRADIENT_CACHED``).
    interpolation : int
        The kernels' interpolation code (:func:`interpolation_code`).
    n_gradients : int
        Voxels of the gradient volume (0 or 1: none built).
    vol : Volume
        The volume (its invalid voxels).
    """
    return (n_gradients > 1 and scheme == constants.GRADIENT_CACHED
            and interpolation == constants.INTERP_TRILINEAR and not vol.has_invalid)


def kernel_route(opt, brick, vol, cam, graded, reads_gradient_volume):
    """The kernel that renders the scene, written once for ``raycast.render_brick`` and
    :func:`kernel_modules`: ``"composite"`` (``raycast_composite_kernel``), ``"packed"``
    (``raycast_shaded_packed_kernel``), ``"shaded"`` (``raycast_shaded_kernel``) or ``"general"``
    (``raycast_kernel``).

    Parameters
    ----------
    opt : dict
        The resolved options (``raycast.resolve_options``).
    brick : object or None
        The brick of a distributed render (``None``: the whole image).
    vol : Volume
        The volume.
    cam : Camera
        The camera.
    graded : bool
        The TF has gradient terms (``gradient_tf.needs_gradient``): the general kernel.
    reads_gradient_volume : bool
        :func:`packed` of the scene.
    """
    if composite_only(opt, brick, vol, cam) and not graded:
        return "composite"
    if shaded_only(opt, brick, vol) and not graded:
        return "packed" if reads_gradient_volume else "shaded"
    return "general"


def kernel_modules(vol, tf, cam, options):
    """The Warp kernel modules a CPU ray cast of this scene launches, in launch order; ``[]`` for
    another device, ``requires_grad`` or ``geometry`` (never preloaded).

    The kernel is :func:`kernel_route`'s, the render's own choice; the gradient volume
    (``gradient_cache.builds_gradient_volume``) is built by ``raycast_shaded_packed_kernel``'s
    module; a volume with invalid voxels first builds its macro-cell grid
    (``macrocells.minmax_kernel``), a large one without (``cell_grid.streamed_shape``, its grid not
    yet built) with ``cell_grid_kernel.block_minmax_kernel``; pre-classification and TFs with
    gradient terms classify the voxels (``classification.classify_kernel``), pre-integration builds
    its table. Only the modules listed are imported (``warpvol render`` loads them all at once,
    :func:`warpvol._device.preload`; tests/test_cli.py checks the list against the modules a render
    loads).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    cam : Camera
        The camera.
    options : dict
        The render options as passed to ``render(..., method="raycast")`` (``None`` values are left
        to their defaults).

    Returns
    -------
    list of warp Module

    Raises
    ------
    ValueError, TypeError
        Options ``raycast.resolve_options`` rejects (the render raises the same).
    """
    from . import gradient_cache, scene_params
    from .raycast import resolve_options

    opt = resolve_options(vol, cam, {k: v for k, v in options.items() if v is not None})
    if opt["device"] != "cpu" or opt.get("requires_grad") or opt.get("geometry") is not None:
        return []
    interpolation = interpolation_code(vol, opt["interpolation"])
    graded = gradient_tf.needs_gradient(tf)
    cached = gradient_cache.builds_gradient_volume(vol, tf, opt, interpolation)
    scheme = constants.GRADIENT_CACHED if cached else constants.GRADIENTS[opt["gradient"]]
    route = kernel_route(opt, None, vol, cam, graded,
                         packed(scheme, interpolation, int(vol.data.size) if cached else 0, vol))
    mods = []
    classification = _device.lazy_module(__package__.rpartition(".")[0] + ".kernels.classification")
    if vol.has_invalid:
        from ..kernels import macrocells

        mods.append(macrocells.minmax_kernel.module)  # the macro-cell grid of a volume with invalid voxels
    elif (not scene_params.minmax_grid_built(vol, opt["macrocell_size"], opt["device"])
          and cell_grid.streamed_shape(vol.shape, opt["macrocell_size"])):
        from . import cell_grid_kernel

        mods.append(cell_grid_kernel.block_minmax_kernel.module)  # a large volume's grid (as_float32 samples)
    if opt["classification"] == "pre" or graded:
        mods.append(classification.classify_kernel.module)  # classified voxels / |grad f| per voxel
    if opt["classification"] == "preintegrated":
        mods.append(classification.preintegration_kernel.module)
    if cached:
        mods.append(_packed_kernel_module.voxel_central_gradient_kernel.module)  # the gradient volume
    kernel = {"composite": lambda: _composite_module.raycast_composite_kernel,
              "packed": lambda: _packed_kernel_module.raycast_shaded_packed_kernel,
              "shaded": lambda: _shaded_kernel_module.raycast_shaded_kernel,
              "general": lambda: _kernel_module.raycast_kernel}[route]()
    mods.append(kernel.module)
    out, seen = [], set()
    for m in mods:
        if m.name not in seen:
            seen.add(m.name)
            out.append(m)
    return out
