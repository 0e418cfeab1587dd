"""How the ray caster evaluates its gradients: the per-volume cache of ``(f, D)`` and its memory budget.

``gradient="interpolated"`` and ``"cached"`` interpolate the per-voxel central differences ``D``
(``sampling.gradient_interpolated``); ``"cached"`` reads them from the gradient volume built once
per volume (:func:`gradient_volume`, 16 bytes ``(f, D)`` per voxel, the VTK route).

The default ``gradient="central"`` names the estimator ``(f(x + d_a e_a) - f(x - d_a e_a)) / (2 d_a)``
of the trilinear reconstruction. In exact arithmetic it *is* the trilinear interpolation of ``D``
(``sampling.gradient_interpolated`` has the argument), so where the gradient volume fits
:data:`CENTRAL_CACHE_BYTES` (default 512 MiB: 256^3 takes 268 MB, 512^3 would take 2.1 GB) and half
the free memory, ``"central"`` is evaluated through it: ``img.info["gradient_evaluation"]`` is
``"cached"``, and the image is the one of ``gradient="cached"`` bit for bit. Otherwise, and for
``requires_grad=True`` (the adjoint differentiates the direct differences, so the forward image it
pairs with is the direct one), nearest reconstruction, labels and volumes with invalid voxels, it
is ``"direct"``: six trilinear samples (``sampling.gradient_central``), as before. Setting the
constant to 0 makes every render direct; ``gradient="cached"`` asks for the volume at any size
that fits half the free memory.

The two evaluations differ by float32 rounding only. Per axis ``a``, with ``n`` the largest voxel
count of an axis, ``R`` the field's range (max - min), ``M = max |f|`` and ``u = 2^-24``:

.. math:: |g_a^{cached} - g_a^{direct}| \\le 2^{-19} \\, ((n + 1) R + 2 M) / d_a

(:func:`rounding_bound`, recorded in ``img.info["gradient_cache"]["rounding_bound"]``; conservative:
``R`` stands in for the largest difference of neighbouring voxels). Derivation, to first order in
``u``: in the kernel frame (origin 0) a sample point's continuous index ``x / d`` is rounded by at
most ``4 u (n + 1)`` (the offset ``x +- d_a``, the float32 ``1 / d`` and the product), so each of
the three trilinear weights moves by that much and each blend by that times the field's variation
``<= R``: ``12 u (n + 1) R`` per sample, twice for the difference, over ``2 d_a``, and the same
again for ``D``'s blend (its variation in a cell is ``<= R / d_a``): ``24 u (n + 1) R / d_a``. The
arithmetic: a blend ``a + w (b - a)`` rounds by ``<= 5 u M``, three levels ``15 u M`` per trilinear
sample, so the difference of two with its own rounding and the division by ``2 d_a`` give
``<= 17 u M / d_a``; ``D`` carries three roundings (``3 u M / d_a``) and its blend ``15 u M / d_a``.
``32 u = 2^-19`` per term covers the sum, ``24 u (n + 1) R + 35 u M``, with room for second order.
"""

import numpy as np

from .. import _memory, _parallel
from ..kernels import constants
from . import gradient_tf, options as _options, scene_params
from . import raycast_shaded_packed_kernel as _packed_kernel_module

#: ``gradient="cached"``: one float32 vec4 ``(f, D)`` per voxel (``kernels.gradient_volume``)
GRADIENT_VOLUME_BYTES_PER_VOXEL = 16
#: ``gradient="central"`` goes through the gradient volume where it takes at most this many bytes
#: (``img.info["gradient_evaluation"] == "cached"``); 0: always the direct differences
CENTRAL_CACHE_BYTES = 512 * 2**20


def _gradient_volume_room():
    """Bytes free for a gradient volume (``_memory.available_bytes``; ``None``: cannot tell)."""
    return _memory.available_bytes()


def gradient_volume(wp, vol, device, threads):
    """The per-voxel central differences read by ``gradient="cached"``, built once per volume and device.

    A tiled Warp kernel (``raycast_shaded_packed_kernel.voxel_central_gradient_kernel``) writes one
    ``vec4`` float32 ``(f, D)`` per voxel: 16 bytes per voxel, four times the float32 field (268 MB at
    256^3), kept with the volume's other derived arrays until the volume is dropped.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume (all voxels valid).
    device : str
        The Warp device.
    threads : int
        CPU threads launching the kernel (the result is the same for any count).

    Returns
    -------
    warp.array or None
        ``nz ny nx`` ``vec4`` ``(f, D_x, D_y, D_z)`` in C order, world ``(x, y, z)`` components; ``None`` where
        they would take more than half the available memory (the kernel then computes the same
        differences from the sample's cell and its neighbours, bit for bit).
    """
    key = ("gradient_volume", device)
    with scene_params._lock:
        if key not in vol._derived:
            avail = _gradient_volume_room() if device == "cpu" else None
            if avail is not None and GRADIENT_VOLUME_BYTES_PER_VOXEL * vol.data.size > avail // 2:
                return None  # no room: the cell's 32 neighbours give the same bits
            vp = scene_params.volume_params(wp, vol, device)  # the kernels' field and float32 1 / d
            field, inv_spacing = vp.field, vp.inv_spacing
            out = _memory.host_array(wp, int(np.prod(vol.shape)), wp.vec4, 16, device)  # huge pages
            _parallel.launch_tiles(wp, _packed_kernel_module.voxel_central_gradient_kernel, vol.shape,
                                   lambda off: [field, inv_spacing, off, out],
                                   device=device, threads=threads,
                                   tile=max(1, vol.shape[0] // (2 * max(threads, 1))))
            vol._derived[key] = out
        return vol._derived[key]


def route(wp, vol, tf, opt, interpolation, device, threads):
    """How this render evaluates its gradients: ``(kernel scheme, gradient volume or None, info)``.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function (gradient terms take gradients at post-classified samples).
    opt : dict
        The resolved options (``gradient``, ``shading``, ``classification``, ``requires_grad``).
    interpolation : int
        The kernels' interpolation code (``raycast.interpolation_code``).
    device : str
        The Warp device.
    threads : int
        CPU threads for building the gradient volume.

    Returns
    -------
    tuple
        The ``GRADIENT_*`` code the kernels get (``GRADIENT_CACHED`` for a cached ``"central"``), the
        gradient volume (``None``: none read) and the ``img.info`` entries (``gradient_cache``, and
        ``gradient_evaluation`` for ``"central"`` where gradients are taken at the samples).
    """
    name = opt["gradient"]
    sampled, interpolates, cached = _choice(vol, tf, opt, interpolation)
    grads = gradient_volume(wp, vol, device, threads) if cached else None
    info = {}
    if name in ("interpolated", "cached") or grads is not None:
        # Where D_a came from (the same bits either way) and what it holds in memory
        where = "none" if not interpolates else "gradient_volume" if grads is not None else "cell_neighbours"
        info["gradient_cache"] = {"route": where, "bytes": 0 if grads is None else
                                  GRADIENT_VOLUME_BYTES_PER_VOXEL * int(vol.data.size)}
    scheme = constants.GRADIENTS[name]
    if name == "central" and sampled:
        info["gradient_evaluation"] = "cached" if grads is not None else "direct"
        if grads is not None:
            scheme = constants.GRADIENT_CACHED
            info["gradient_cache"]["rounding_bound"] = rounding_bound(vol)
    return scheme, grads, info


def builds_gradient_volume(vol, tf, opt, interpolation):
    """Whether :func:`route` builds (or takes from its cache) the gradient volume for this render:
    then the kernels read every sample's gradient from it (and the scheme is ``GRADIENT_CACHED``).

    Parameters
    ----------
    vol, tf, opt, interpolation
        As :func:`route`.
    """
    return _choice(vol, tf, opt, interpolation)[2]


def _choice(vol, tf, opt, interpolation):
    """``(sampled, interpolates, cached)``: gradients taken at the samples (shading, an isosurface,
    post-classified gradient terms); per-voxel differences serve them (a volume without invalid
    voxels that is not a trilinear labels volume); the gradient volume holds them."""
    name = opt["gradient"]
    sampled = opt["shading"] is not None or (gradient_tf.needs_gradient(tf) and opt["classification"] == "post")
    labels = _options.is_labels(vol) and opt["interpolation"] == "trilinear"
    interpolates = sampled and not vol.has_invalid and not labels
    cached = interpolates and (name == "cached" or (
        name == "central" and interpolation == constants.INTERP_TRILINEAR and not opt.get("requires_grad")
        and GRADIENT_VOLUME_BYTES_PER_VOXEL * int(vol.data.size) <= CENTRAL_CACHE_BYTES))
    return sampled, interpolates, cached


def rounding_bound(vol):
    """The per-axis bound on ``|g_cached - g_direct|`` of ``"central"`` (module docstring), world
    ``(x, y, z)`` order, scalar units per world unit.

    Parameters
    ----------
    vol : Volume
        The volume (its size, scalar range and spacing).
    """
    lo, hi = vol.scalar_range
    n = max(int(v) for v in vol.dimensions)
    scale = 2.0 ** -19 * ((n + 1) * (hi - lo) + 2.0 * max(abs(lo), abs(hi)))
    return [float(scale / d) for d in vol.spacing]
