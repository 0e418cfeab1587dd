"""``wv.inverse.tf_rmse``: how far a fitted transfer function is from the true one, where it shows."""

from __future__ import annotations

import numpy as np

from ..scene.transfer import TransferFunction
from ..scene.volume import Volume


def tf_rmse(vol, tf, reference):
    """The RMSE of ``tf`` against ``reference`` over ``(r, g, b, a)``, weighted by the volume's
    histogram times the reference opacity.

    .. math:: E = \\sqrt{\\frac{\\sum_v h(v)\\, a_{ref}(v) \\sum_{k \\in \\{r,g,b,a\\}}
              (T_k(v) - R_k(v))^2}{4 \\sum_v h(v)\\, a_{ref}(v)}}

    over the distinct finite voxel values ``v`` with their counts ``h(v)`` (the exact histogram, no
    bins; NaN voxels hold no material and are left out), ``T = tf(v)``, ``R = reference(v)`` the
    float64 piecewise-linear RGBA (colour as displayed, not premultiplied), ``a_ref`` the reference
    opacity. Colour where the volume has no voxels, or where the reference is transparent, never
    reaches an image, so it cannot be recovered and weighs nothing (the measure of Weiss &
    Westermann, "Differentiable direct volume rendering", IEEE TVCG 2021, TF reconstruction, with
    the visibility weight made explicit). Where ``tf.unit_distance`` differs from the reference's,
    ``tf``'s opacities are first converted to the reference's unit, ``1 - (1 - a)^(u_ref / u)``
    (the same extinction).

    Parameters
    ----------
    vol : Volume
        The volume whose histogram weighs the error.
    tf : TransferFunction
        The fitted transfer function.
    reference : TransferFunction
        The true one (its opacity is the weight).

    Returns
    -------
    float
        ``E`` in [0, 1]; ``nan`` when the reference is transparent at every voxel value.
    """
    if not isinstance(vol, Volume):
        raise TypeError(f"vol must be a warpvol.Volume, got {type(vol).__name__}")
    for name, t in (("tf", tf), ("reference", reference)):
        if not isinstance(t, TransferFunction):
            raise TypeError(f"{name} must be a warpvol.TransferFunction, got {type(t).__name__}")
    data = np.asarray(vol.data)
    values, counts = np.unique(data[np.isfinite(data)], return_counts=True)
    values = values.astype(np.float64)
    ref = reference(values)
    fit = tf(values)
    if tf.unit_distance != reference.unit_distance:
        fit[:, 3] = 1.0 - (1.0 - fit[:, 3]) ** (reference.unit_distance / tf.unit_distance)
    w = counts * ref[:, 3]
    total = float(np.sum(w))
    if total <= 0.0:
        return float("nan")
    return float(np.sqrt(np.sum(w[:, None] * (fit - ref) ** 2) / (4.0 * total)))
