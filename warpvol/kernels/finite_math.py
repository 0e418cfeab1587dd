"""``min`` / ``max`` / ``clamp`` for float operands that are never NaN.

Warp's float ``wp.min``, ``wp.max`` and ``wp.clamp`` follow C ``fmin`` / ``fmax``: a NaN operand is
"missing". On x86 that costs a compare and a blend on top of every ``minss`` / ``maxss``. In the
ray caster's per-sample arithmetic (ray parameters, clamped voxel indices, table coordinates) the
operands are finite by construction (NaN voxels are stored as 0 and carried by the material
fraction), so the plain comparison gives the same value in a third of the instructions.
"""

import warp as wp

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def min_finite(a: float, b: float) -> float:
    """``min(a, b)`` for operands that are not NaN (one ``minss``).

    Parameters
    ----------
    a, b : float
        The operands; neither may be NaN (with a NaN the result is ``b``, not the other operand).
    """
    return wp.where(a < b, a, b)


@wp.func
def max_finite(a: float, b: float) -> float:
    """``max(a, b)`` for operands that are not NaN (one ``maxss``).

    Parameters
    ----------
    a, b : float
        The operands; neither may be NaN (with a NaN the result is ``b``, not the other operand).
    """
    return wp.where(a > b, a, b)


@wp.func
def clamp_finite(x: float, lo: float, hi: float) -> float:
    """``x`` clamped to ``[lo, hi]`` for operands that are not NaN.

    Parameters
    ----------
    x : float
        The value to clamp.
    lo, hi : float
        The bounds, ``lo <= hi``.
    """
    return min_finite(max_finite(x, lo), hi)
