"""``kernels.extinction_opacity``: one out-of-line call for a sample's ``(kappa, alpha)``.

The solid adjoint kernel re-marches the forward pass's state from these values, so they must be
``classification.extinction`` and ``classification.opacity`` bit for bit: tolerance 0, over TF
opacities across both series switches (``a = 0.01``, ``kappa l = 0.01``), ``a = 0`` and ``a >= 1``
(the opaque clamp), and segment lengths from a full step to a sliver.
"""

import numpy as np
import warp as wp

from warpvol.kernels.classification import extinction, opacity
from warpvol.kernels.extinction_opacity import extinction_opacity


@wp.kernel
def _pair(a: wp.array(dtype=float), inv_u: float, length: wp.array(dtype=float), lib: wp.array(dtype=wp.vec2),
          one: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    kappa = extinction(a[i], inv_u)
    lib[i] = wp.vec2(kappa, opacity(kappa * length[i]))
    one[i] = extinction_opacity(a[i], inv_u, length[i])


def test_extinction_opacity_is_the_two_calls_bit_for_bit():
    a = np.concatenate([np.linspace(0.0, 0.02, 2001), np.linspace(0.0, 1.0, 4001), np.geomspace(1e-9, 1.0, 2001),
                        [1.0, 1.5, 0.99999994]]).astype(np.float32)
    lengths = np.float32([1.0, 0.3, 1e-3, 1e-6])
    aa, ll = [np.ascontiguousarray(x.ravel()) for x in np.meshgrid(a, lengths)]
    for inv_u in (20.0, 1.0, 1e-3):
        arrays = [wp.array(aa, dtype=float, device="cpu"), inv_u, wp.array(ll, dtype=float, device="cpu"),
                  wp.zeros(len(aa), dtype=wp.vec2, device="cpu"), wp.zeros(len(aa), dtype=wp.vec2, device="cpu")]
        wp.launch(_pair, dim=len(aa), inputs=arrays, device="cpu")
        lib, one = arrays[3].numpy().view(np.uint32), arrays[4].numpy().view(np.uint32)
        assert np.array_equal(lib, one)  # tolerance 0: the adjoint rebuilds the forward's state from them
