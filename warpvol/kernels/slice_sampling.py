"""Bilinear sampling of 2-D slice stacks: the textures of 2-D slicing and shear-warp's sheared slices.

A stack is a ``(slices, v, u)`` array of one axis-aligned slice per voxel layer; a sample inside a
slice blends its four texels, with NaN texels as "no material" (validity weights, as
:mod:`warpvol.kernels.sampling` does in 3-D). Arrays are indexed ``[s, v, u]``.
"""

import warp as wp

from .constants import INTERP_NEAREST
from .sampling import lower_corner


@wp.func
def sample_bilinear(tex: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                    s: int, pu: float, pv: float, max_u: float, max_v: float, interpolation: int) -> wp.vec2:
    """``(s, m)`` on slice ``s`` of a 2-D texture stack ``tex[s, v, u]`` at in-slice index ``(pu, pv)``.

    Bilinear (``interpolation`` trilinear: only the two in-plane axes) or nearest, with the same
    material-fraction rule and clamping as ``sample_scalar``; on a voxel plane it returns exactly
    what ``sample_scalar`` returns there (the third weight is 1). ``valid`` is the matching 0/1
    stack (read only when ``has_invalid``). Used by 2-D texture slicing (lecture 11.3).

    Parameters
    ----------
    tex : wp.array3d(dtype=float)
        The slice stack, indexed ``[s, v, u]``.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity, same shape (a dummy when ``has_invalid`` is 0).
    has_invalid : int
        Nonzero when ``tex`` has invalid texels.
    s : int
        The slice.
    pu, pv : float
        Continuous in-slice index (clamped here to ``[0, max_u]`` x ``[0, max_v]``).
    max_u, max_v : float
        The last texel index along ``u`` and ``v``.
    interpolation : int
        ``INTERP_TRILINEAR`` or ``INTERP_NEAREST`` (``warpvol.kernels.constants``).

    Returns
    -------
    wp.vec2
        ``(s, m)``: the value and the material fraction.
    """
    u = wp.clamp(pu, 0.0, max_u)
    v = wp.clamp(pv, 0.0, max_v)
    if interpolation == INTERP_NEAREST:
        i = wp.min(int(wp.floor(u + 0.5)), int(max_u))
        j = wp.min(int(wp.floor(v + 0.5)), int(max_v))
        m = float(1.0)
        if has_invalid != 0:
            m = valid[s, j, i]
        return wp.vec2(tex[s, j, i], m)
    i0 = lower_corner(u, max_u)
    j0 = lower_corner(v, max_v)
    return bilinear_weighted(tex, valid, has_invalid, s, i0, j0, i0 + 1, j0 + 1, u - float(i0), v - float(j0))


@wp.func
def bilinear_weighted(tex: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                      s: int, i0: int, j0: int, i1: int, j1: int, fx: float, fy: float) -> wp.vec2:
    """``(s, m)``: bilinear blend of ``tex[s, j, i]`` over texels ``i0, i1`` x ``j0, j1`` with weights
    ``fx, fy``, dropping invalid texels and renormalising (``docs/integrator.md``). Shear-warp calls
    it with weights computed once per slice.

    Parameters
    ----------
    tex : wp.array3d(dtype=float)
        The slice stack, indexed ``[s, j, i]``.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity, same shape (read only when ``has_invalid``).
    has_invalid : int
        Nonzero when ``tex`` has invalid texels.
    s : int
        The slice.
    i0, j0, i1, j1 : int
        The texel columns and rows blended.
    fx, fy : float
        The weights of ``i1`` and ``j1``, in [0, 1].

    Returns
    -------
    wp.vec2
        ``(s, m)``: the value and the material fraction; ``(0, 0)`` where all four texels are invalid.
    """
    gx = 1.0 - fx
    gy = 1.0 - fy
    w00 = gx * gy
    w10 = fx * gy
    w01 = gx * fy
    w11 = fx * fy
    if has_invalid != 0:
        w00 = w00 * valid[s, j0, i0]
        w10 = w10 * valid[s, j0, i1]
        w01 = w01 * valid[s, j1, i0]
        w11 = w11 * valid[s, j1, i1]
    val = w00 * tex[s, j0, i0] + w10 * tex[s, j0, i1] + w01 * tex[s, j1, i0] + w11 * tex[s, j1, i1]
    if has_invalid != 0:
        m = w00 + w10 + w01 + w11
        if m > 0.0:
            return wp.vec2(val / m, m)
        return wp.vec2(0.0, 0.0)
    return wp.vec2(val, 1.0)


@wp.func
def bilinear_vec4(tex: wp.array3d(dtype=wp.vec4), s: int, i0: int, j0: int, i1: int, j1: int, fx: float,
                  fy: float) -> wp.vec4:
    """Bilinear blend of the pre-classified texels ``tex[s, j, i]`` (no renormalisation: invalid
    texels are 0 and mean "no material").

    Parameters
    ----------
    tex : wp.array3d(dtype=wp.vec4)
        The premultiplied ``(r a, g a, b a, a)`` slice stack, indexed ``[s, j, i]``.
    s : int
        The slice.
    i0, j0, i1, j1 : int
        The texel columns and rows blended.
    fx, fy : float
        The weights of ``i1`` and ``j1``, in [0, 1].
    """
    return bilinear_vec4_texels(tex[s, j0, i0], tex[s, j0, i1], tex[s, j1, i0], tex[s, j1, i1], fx, fy)


@wp.func
def bilinear_vec4_texels(a0: wp.vec4, b0: wp.vec4, a1: wp.vec4, b1: wp.vec4, fx: float, fy: float) -> wp.vec4:
    """``bilinear_vec4`` of four loaded texels (bit for bit: the same lerps), for kernels that reuse
    the texels of one sample in the next.

    Parameters
    ----------
    a0, b0 : wp.vec4
        Row ``j0``'s texels at columns ``i0`` and ``i1``.
    a1, b1 : wp.vec4
        Row ``j1``'s texels at columns ``i0`` and ``i1``.
    fx, fy : float
        The weights of ``i1`` and of row ``j1``, in [0, 1].
    """
    return wp.lerp(wp.lerp(a0, b0, fx), wp.lerp(a1, b1, fx), fy)
