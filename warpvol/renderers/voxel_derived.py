"""Per-voxel arrays derived from a volume (and its transfer function), cached on the volume.

:func:`voxel_gradient` is ``|grad f|`` per voxel (central or forward differences), which a TF with
gradient terms classifies by; :func:`classified_volume` is the per-voxel classification
(premultiplied RGBA, or what another kernel writes) for the most recent TF, which pre-classified
rendering reads. Both live in the volume's derived data under ``scene_params``' lock, as its other
derived arrays do (``scene_params`` re-exports both, their old home).
"""

from __future__ import annotations

from .. import _device, _parallel
from ..kernels import constants

# The set-up kernels' module, imported where one runs (docs/conventions.md, "Start-up")
classification = _device.lazy_module(__package__.rpartition(".")[0] + ".kernels.classification")


def voxel_gradient(wp, vol, scheme, device, threads):
    """Per-voxel ``|grad f|`` (``classification.voxel_gradient_kernel``), cached per volume and scheme.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume.
    scheme : str
        ``"central"`` or ``"forward"``.
    device : str
        The Warp device.
    threads : int
        CPU threads launching the kernel.

    Returns
    -------
    warp.array
        ``(nz, ny, nx)`` float magnitudes in scalar units per world unit.
    """
    from . import scene_params

    key = ("voxel_gradient", scheme, device)
    with scene_params._lock:
        if key not in vol._derived:
            arrays = scene_params._volume_arrays(wp, vol, device)
            out = wp.empty(vol.shape, dtype=float, device=device)
            _parallel.launch_tiles(
                wp, classification.voxel_gradient_kernel, vol.shape,
                lambda off: [arrays["field"], scene_params._vec3(wp, 1.0 / vol.spacing), constants.GRADIENTS[scheme],
                             off, out],
                device=device, threads=threads, tile=max(1, vol.shape[0] // (2 * max(threads, 1))))
            vol._derived[key] = out
        return vol._derived[key]


def classified_volume(wp, vol, tf, device, threads, kernel=None, name="classified", gradient="central"):
    """Per-voxel ``vec4`` classification by ``kernel`` (default: premultiplied RGBA,
    ``classification.classify_kernel``), cached under ``name`` for the most recent TF per volume.

    ``kernel(field, valid, has_invalid, gmag, tf, k_offset, out)`` writes one voxel per thread; a TF
    with gradient terms classifies each voxel by its ``|grad f|`` (:func:`voxel_gradient`).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    threads : int
        CPU threads launching the building kernel.
    kernel : warp.Kernel, optional
        The classification kernel (default ``classification.classify_kernel``).
    name : str, optional
        The cache key in ``vol``'s derived data (default ``"classified"``); one TF per name is kept.
    gradient : str, optional
        The per-voxel differences for a TF with gradient terms, ``"central"`` (default) or ``"forward"``.

    Returns
    -------
    warp.array
        ``(nz, ny, nx)`` ``vec4`` voxels.
    """
    from . import scene_params

    kernel = classification.classify_kernel if kernel is None else kernel
    key = (name, device)
    with scene_params._lock:
        graded = bool(getattr(tf, "needs_gradient", False))
        tf_key = (tf.key, gradient) if graded else tf.key
        cached = vol._derived.get(key)
        if cached is not None and cached[0] == tf_key:
            return cached[1]
        arrays = scene_params._volume_arrays(wp, vol, device)
        gmag = (voxel_gradient(wp, vol, gradient, device, threads) if graded
                else scene_params._dummy3d(wp, float, device))
        out = wp.empty(vol.shape, dtype=wp.vec4, device=device)
        tfp = scene_params.tf_params(wp, tf, device)
        _parallel.launch_tiles(
            wp, kernel, vol.shape,
            lambda off: [arrays["field"], arrays["valid"], int(vol.has_invalid), gmag, tfp, off, out],
            device=device, threads=threads, tile=max(1, vol.shape[0] // (2 * max(threads, 1))))
        vol._derived[key] = (tf_key, out)
        return out
