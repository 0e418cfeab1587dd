"""A sample's extinction and opacity in one out-of-line call (the solid adjoint kernel's loop).

``classification.extinction`` (``kappa = -ln(1 - a) / u``, a series below ``a = 0.01``) and
``classification.opacity`` (``alpha = 1 - exp(-kappa l)``, a series below ``0.01``) each call the C
library (``logf``, ``expf``), and every SSE/AVX register is caller-saved: a kernel loop that makes
both calls saves and reloads its live values twice a sample. :func:`extinction_opacity` makes one
call, to a small function the compiler keeps out of line (a ``noinline`` static member of a local
struct in a ``wp.func_native`` snippet), which computes both with the same float32 operations in
the same order (``#pragma clang fp contract(off)``: no fused multiply-adds, as Warp's own code)
and the same library calls: the same bits (tested at tolerance 0).

Measured (session 13, in-process interleaved A/B of kernel-module copies, one thread, 128³ → 256²):
the every-gradient backward 0.97, 0.95, 0.93 of the two-call loop's (paired medians of 6, 10, 12
rounds); the TF-only kernel keeps the two calls (1.03–1.05 with one). Inlining glibc's ``expf`` /
``logf`` instead (bit for bit, no call left) made the loop slower (1.08, 1.20).

Options
-------
None.
"""

import numpy as np
import warp as wp

from .constants import OPAQUE_OPTICAL_DEPTH

_SNIPPET = """
struct ExtinctionOpacity {
  static __attribute__((noinline)) void run(float a, float inv_u, float length, float* out) {
#pragma clang fp contract(off)
    float kappa;
    if (a >= 1.0f)
      kappa = OPAQUE * inv_u;
    else if (a < 0.01f)
      kappa = a * (1.0f + a * (0.5f + a * (1.0f / 3.0f + a * 0.25f))) * inv_u;
    else
      kappa = -wp::log(1.0f - a) * inv_u;
    float tau = kappa * length;
    float alpha;
    if (tau < 0.01f)
      alpha = tau * (1.0f - tau * (0.5f - tau * (1.0f / 6.0f - tau * (1.0f / 24.0f))));
    else
      alpha = 1.0f - wp::exp(-tau);
    out[0] = kappa;
    out[1] = alpha;
  }
};
float out[2];
ExtinctionOpacity::run(a, inv_unit_distance, length, out);
return wp::vec2(out[0], out[1]);
""".replace("OPAQUE", repr(float(np.float32(OPAQUE_OPTICAL_DEPTH))) + "f")


@wp.func_native(_SNIPPET)
def extinction_opacity(a: float, inv_unit_distance: float, length: float) -> wp.vec2:
    """``(kappa, alpha)``: ``classification.extinction(a, inv_unit_distance)`` and
    ``classification.opacity(kappa * length)`` bit for bit, from one out-of-line call.

    Parameters
    ----------
    a : float
        The TF opacity per unit distance, in [0, 1].
    inv_unit_distance : float
        ``1 / u``, with ``u`` the TF's ``unit_distance``.
    length : float
        The segment's length (world units, > 0).
    """
    ...
