"""Inverse problems solved with the ray caster's gradients (``requires_grad=True``) and scipy.optimize.

- :func:`fit_transfer_function`: the TF that made rendered views (Weiss & Westermann,
  "Differentiable direct volume rendering", IEEE TVCG 2021, TF reconstruction); :func:`tf_rmse`,
  its error weighted by the volume's histogram times the true opacity;
- :func:`best_viewpoint`: the orbit view of largest :func:`image_entropy` (their viewpoint selection);
- :func:`reconstruct_volume`: an absorption-only volume from projections (X-ray CT), on the optical
  depth ``-ln(1 - alpha)``; :func:`extinction_tf` makes its extinction linear in the scalar.

Every optimiser shows a tqdm progress bar with the loss, stops on Ctrl-C keeping the best result, and
returns an :class:`InverseResult`.
"""

from .optimize import InverseResult
from .tf_error import tf_rmse
from .reconstruct import extinction_tf, optical_depth, reconstruct_volume
from .transfer_function import fit_transfer_function
from .viewpoint import best_viewpoint, image_entropy

__all__ = ["InverseResult", "fit_transfer_function", "tf_rmse", "best_viewpoint", "image_entropy",
           "reconstruct_volume", "extinction_tf", "optical_depth"]
