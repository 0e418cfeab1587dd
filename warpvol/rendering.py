"""``wv.render`` and ``wv.methods``: one entry point over every registered method."""

from __future__ import annotations

from . import renderers as _methods
from .camera import Camera
from .transfer import TransferFunction
from .volume import Volume

__all__ = ["render", "methods"]


def methods():
    """Names of the registered rendering methods."""
    return _methods.names()


def render(vol, tf, cam, method="raycast", **options):
    """Render ``vol`` through ``tf`` seen by ``cam`` with a direct volume rendering method.

    Parameters
    ----------
    vol : Volume
    tf : TransferFunction
    cam : Camera
    method : str
        One of ``wv.methods()``.
    **options
        Method options (``model``, ``step``, ``interpolation``, ``classification``, ``compositing``,
        ``early_termination``, ``shading``, ``gradient``, ``threads``, ...). Each method documents
        what it supports and rejects the rest with a ``TypeError`` listing the valid names.

    Returns
    -------
    Image
    """
    check_scene(vol, tf, cam)
    return _methods.get(method)(vol, tf, cam, **options)


def check_scene(vol, tf, cam):
    """``TypeError`` unless the three scene arguments are a Volume, a TransferFunction and a Camera."""
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tf must be a warpvol.TransferFunction, got {type(tf).__name__}")
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")
