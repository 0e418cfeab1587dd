"""Inverse problems solved with the ray caster's gradients (``requires_grad=True``) and scipy.optimize.

- :func:`fit_transfer_function`: the TF that made rendered views (Weiss & Westermann,
  "Differentiable direct volume rendering", IEEE TVCG 2021, TF reconstruction).
- :func:`reconstruct_volume`: an absorption-only volume from projections (X-ray CT), on the optical
  depth ``-ln(1 - alpha)``; :func:`extinction_tf` makes its extinction linear in the scalar.

Every optimiser shows a tqdm progress bar with the loss, stops on Ctrl-C keeping the best result, and
returns an :class:`InverseResult`.
"""

from .optimize import InverseResult
from .reconstruct import extinction_tf, optical_depth, reconstruct_volume
from .transfer_function import fit_transfer_function

__all__ = ["InverseResult", "fit_transfer_function", "reconstruct_volume", "extinction_tf", "optical_depth"]
