"""``wv.render`` and ``wv.methods``: one entry point over every registered method."""

from __future__ import annotations

import numpy as np

from . import _deprecate
from . import _memory
from . import renderers as _methods
from .camera import Camera
from .color import DEFAULT_COLOR_SPACE, check_color_space, linear_transfer_function
from .transfer import TransferFunction
from .volume import Volume

__all__ = ["render", "methods"]


def methods():
    """Names of the registered rendering methods."""
    return _methods.names()


@_deprecate.keyword_only(positional=("method",))
def render(vol, tf, cam, *, method="raycast", color_space=DEFAULT_COLOR_SPACE, **options):
    """Render ``vol`` through ``tf`` seen by ``cam`` with a direct volume rendering method.

    Parameters
    ----------
    vol : Volume
    tf : TransferFunction
    cam : Camera
    method : str
        One of ``wv.methods()``, or ``"auto"``: the cheapest method and parameters expected to stay
        within ``tolerance`` (RMSE against the converged reference; default 0.01), chosen by
        :mod:`warpvol.auto` and reported in ``img.info["auto"]``.
    color_space : {"display", "linear"}
        ``"display"`` (default) composites the TF colours as given, as VTK and matplotlib do;
        ``"linear"`` decodes them from sRGB and composites in linear light, and ``Image.to_uint8``
        encodes back (:mod:`warpvol.color`). Applied here for every method, an outside one too: the
        method receives the decoded TF and never sees this option. Recorded in
        ``img.info["color_space"]``.
    **options
        Method options (``model``, ``step``, ``interpolation``, ``classification``, ``compositing``,
        ``early_termination``, ``shading``, ``gradient``, ``threads``, ...). Each method documents
        what it supports and rejects the rest with a ``TypeError`` listing the valid names.

    Returns
    -------
    Image
    """
    check_scene(vol, tf, cam)
    check_geometry(vol, cam)
    space = check_color_space(color_space)
    if space == "linear":  # the method composites decoded colours and never sees the option
        tf = linear_transfer_function(tf)
    if method == "auto":  # chooses a method, then comes back here with it
        from . import auto

        img = auto.render_auto(vol, tf, cam, **options)
    else:
        fn = _methods.get(method)
        _memory.require(_memory.estimate_render_bytes(method, vol, cam, options),
                        f"render(method={method!r}) of a {cam.width}x{cam.height} image of a {vol.shape} volume")
        img = fn(vol, tf, cam, **options)
    img.info["color_space"] = space
    return img


def check_scene(vol, tf, cam):
    """``TypeError`` unless the three scene arguments are a Volume, a TransferFunction and a Camera."""
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tf must be a warpvol.TransferFunction, got {type(tf).__name__}")
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")


#: Farthest box corner from the eye, in voxels of the finest spacing, that float32 kernels resolve to
#: about 1/100 voxel (24-bit mantissa: 2^17 * 2^-24 = 1/128)
MAX_EYE_DISTANCE_IN_VOXELS = 2**17


def check_geometry(vol, cam):
    """``ValueError`` when the camera is so far from the volume that float32 positions along its rays
    could no longer resolve a voxel (the image would be silently wrong)."""
    lo, hi = vol.bounds
    corners = np.array([[hi[a] if c & (1 << a) else lo[a] for a in range(3)] for c in range(8)])
    far = float(np.max(np.linalg.norm(corners - cam.position, axis=1)))
    limit = MAX_EYE_DISTANCE_IN_VOXELS * float(np.min(vol.spacing))
    if far > limit:
        raise ValueError(f"camera position is {far:g} world units from the far corner of the volume, more than "
                         f"{MAX_EYE_DISTANCE_IN_VOXELS} voxels ({limit:g}); float32 ray positions would be "
                         f"coarser than 1/100 voxel. Move the camera closer (an orthographic image does "
                         f"not depend on the distance)")
