"""Which renders can classify by the gradient magnitude: ``TransferFunction(gradient_opacity=...)``
and ``TransferFunction2D``.

Post-classification takes the gradient of shading (``warpvol.kernels.sampling.gradient``, option
``gradient``: ``"central"``, ``"forward"``, or raycast's ``"interpolated"`` / ``"cached"``, which
classify voxels as ``"central"``) at every sample of an integrating model. Pre-classification
classifies each voxel by the same differences taken at the voxel centres
(``classification.voxel_gradient_kernel``; VTK's mappers do this too) and interpolates the classified
voxels. The slicing methods (slicing2d, slicing3d) hold the per-voxel ``|grad f|`` as a second
texture (as GPU slicers do), filter it with the scalar's bilinear / trilinear weights at every slice
sample and classify ``(s, |grad f|)`` there ("post" in :data:`METHODS`). Each is computed only
when the TF has gradient terms. Pre-integration tabulates by the scalar alone and the projections
and isosurfaces classify a scalar without a sample position: those are rejected with a
``ValueError`` naming what can.
"""

from __future__ import annotations

from .. import _validate

__all__ = ["METHODS", "MODELS", "needs_gradient", "describe", "check_method", "check_options"]

#: Methods that classify by ``|grad f|`` -> their classifications that can (``warpvol.reference``:
#: post and pre, as raycast). splatting and shearwarp classify voxels (``"pre"``); slicing2d and
#: slicing3d classify each slice sample by its scalar and filtered per-voxel ``|grad f|`` (``"post"``).
METHODS = {"raycast": ("post", "pre"), "shearwarp": ("pre",), "splatting": ("pre",), "slicing2d": ("post",),
           "slicing3d": ("post",), "auto": ("post",)}  # auto: its candidates are the methods above
#: Optical models whose samples are classified at a position (the integrating ones).
MODELS = ("emission_absorption", "absorption", "emission", "scattering")
GRADIENTS = ("central", "forward", "interpolated", "cached")  # raycast: the last two are "central" per voxel


def _methods_text():
    return ", ".join(f"{m} ({'/'.join(c)})" for m, c in METHODS.items())


def needs_gradient(tf):
    """Whether ``tf`` classifies by the gradient magnitude (a ``gradient_opacity`` or a 2-D TF).

    Parameters
    ----------
    tf : TransferFunction or TransferFunction2D
        The transfer function.
    """
    return bool(getattr(tf, "needs_gradient", False))


def describe(tf):
    """``"a TransferFunction2D"`` or ``"gradient_opacity"``, for messages.

    Parameters
    ----------
    tf : TransferFunction or TransferFunction2D
        A transfer function with gradient terms.
    """
    return "a TransferFunction2D" if getattr(tf, "gradient_range", None) is not None else "gradient_opacity"


def check_method(method, tf):
    """``ValueError`` unless ``method`` can render ``tf``'s gradient terms (no-op without them).

    Parameters
    ----------
    method : str
        The ``method=`` name.
    tf : TransferFunction or TransferFunction2D
        The transfer function.
    """
    if needs_gradient(tf) and method not in METHODS:
        raise ValueError(f"{describe(tf)} (classification by |grad f|) is not available for method {method!r}; "
                         f"methods that render it: {_methods_text()} (and warpvol.reference)")


def check_options(tf, model, classification, gradient, method="raycast"):
    """``ValueError`` for a model or classification that cannot classify by the gradient; the
    checked ``gradient`` scheme (no-op checks without gradient terms).

    Parameters
    ----------
    tf : TransferFunction or TransferFunction2D
        The transfer function.
    model : str
        The optical model.
    classification : str or None
        ``"post"``, ``"pre"`` or ``"preintegrated"``; ``None``: the method's own (splatting).
    gradient : str
        The finite differences, ``"central"`` or ``"forward"``.
    method : str, optional
        A key of :data:`METHODS` (default ``"raycast"``; the reference allows what raycast does).

    Returns
    -------
    str
        ``gradient``, validated.
    """
    gradient = _validate.choice("gradient", gradient, GRADIENTS)
    if not needs_gradient(tf):
        return gradient
    if model not in MODELS:
        raise ValueError(f"{describe(tf)} applies to models {', '.join(MODELS)}, not to model {model!r} "
                         "(it classifies samples by the gradient where they lie)")
    allowed = METHODS[method]
    if classification is not None and classification not in allowed:
        raise ValueError(f"{describe(tf)} needs classification={' or '.join(map(repr, allowed))} with method "
                         f"{method!r} (classification={classification!r} classifies by the scalar alone)")
    return gradient
