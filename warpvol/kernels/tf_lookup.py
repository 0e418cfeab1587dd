"""The transfer function at a sample: its exact piecewise-linear evaluation and the step table.

``TFParams`` and ``tf_eval`` (a uniform bucket table gives the first candidate segment, a short
forward scan the segment holding the scalar), opacity to extinction and back (``extinction``,
``opacity``), and the step table of full segments (``StepTableParams``, ``step_table_lookup``,
``table_segment``): what every ray-casting kernel classifies a sample with. Moved here from
``kernels.classification`` in session 14, unchanged (``classification`` still exports them), so a
kernel that needs only these (the default render's ``raycast_shaded_packed_kernel``) does not
decorate the voxel classification and pre-integration kernels at import (Warp parses each
function's source; docs/conventions.md, "Start-up"). The mathematics is in ``classification``'s
docstring.
"""

import warp as wp

from .constants import OPAQUE_OPTICAL_DEPTH
from .finite_math import clamp_finite
from .flat_loads import vec4_at

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.struct
class TFParams:
    """Control points and their bucket index (see ``warpvol.renderers.scene_params.tf_params``)."""

    scalars: wp.array(dtype=float)  # sorted control-point scalars, at least 2
    rgba: wp.array(dtype=wp.vec4)  # r, g, b (as the method was given them) and opacity a per control point
    slopes: wp.array(dtype=wp.vec4)  # per segment (rgba[i+1] - rgba[i]) / (s[i+1] - s[i]); 0 if zero width
    bucket_first: wp.array(dtype=int)  # per bucket: index of the segment holding its start
    count: int
    buckets: int
    lo: float
    hi: float
    inv_bucket_width: float
    inv_unit_distance: float
    # Gradient terms (``TF_GRADIENT_*``); kernels compute |grad f| only when gradient_mode != 0
    gradient_mode: int
    go_g: wp.array(dtype=float)  # gradient_opacity: increasing |grad f| nodes (a 1-element dummy when unused)
    go_factor: wp.array(dtype=float)  # and the factors there
    go_count: int
    table2d: wp.array2d(dtype=wp.vec4)  # TransferFunction2D: RGBA at node corners [scalar, gradient]
    t2_s_lo: float
    t2_s_scale: float  # (n_s - 1) / (s_hi - s_lo)
    t2_g_lo: float
    t2_g_scale: float  # (n_g - 1) / (g_hi - g_lo)


#: ``TFParams.gradient_mode``: scalar only; ``gradient_opacity``; a ``TransferFunction2D`` table.
TF_GRADIENT_NONE = wp.constant(0)


TF_GRADIENT_OPACITY = wp.constant(1)


TF_GRADIENT_TABLE = wp.constant(2)


@wp.func
def tf_segment_in(tf: TFParams, first: wp.array(dtype=int), xs: wp.array(dtype=float), s: float) -> int:
    """The segment ``i`` with ``s_i <= s < s_{i+1}`` (the last one for ``s = s_{n-1}``), the TF's arrays
    ``tf.bucket_first`` and ``tf.scalars`` passed as ``first``, ``xs``: a uniform bucket gives the first
    candidate, a short forward scan the segment (``tf_eval``'s search; the adjoint searches once per
    sample for the value and the scatter). The adjoint's solid kernels pass the arrays as kernel
    arguments of their own (an array in a struct keeps its element stride in memory), every other
    caller :func:`tf_segment`.

    Parameters
    ----------
    tf : TFParams
        The transfer function (its scalars: ``lo``, ``inv_bucket_width``, ``buckets``, ``count``).
    first, xs : wp.array
        ``tf.bucket_first`` and ``tf.scalars``.
    s : float
        The scalar, in ``[tf.lo, tf.hi]``.
    """
    b = wp.max(wp.min(int((s - tf.lo) * tf.inv_bucket_width), tf.buckets - 1), 0)  # max: a no-op (s >= lo)
    i = wp.max(first[b], 0)  # a no-op that drops Warp's negative-index wrap from the loads below
    # Scan to the segment [s_i, s_{i+1}) that holds s
    while i < tf.count - 2 and s >= xs[i + 1]:
        i += 1
    return i


@wp.func
def tf_segment(tf: TFParams, s: float) -> int:
    """:func:`tf_segment_in` on the TF's own arrays.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    s : float
        The scalar, in ``[tf.lo, tf.hi]``.
    """
    return tf_segment_in(tf, tf.bucket_first, tf.scalars, s)


@wp.func
def tf_eval(tf: TFParams, s: float) -> wp.vec4:
    """RGB (as the TF gives it) and opacity ``a`` at scalar ``s``: linear between control points, clamped outside.

    Parameters
    ----------
    tf : TFParams
        The transfer function's control points (``warpvol.renderers.scene_params.tf_params``).
    s : float
        The scalar (not NaN).

    Returns
    -------
    wp.vec4
        ``(r, g, b, a)``, straight colour and opacity per unit distance.
    """
    if s <= tf.lo:
        return tf.rgba[0]
    if s >= tf.hi:
        return tf.rgba[tf.count - 1]
    i = tf_segment(tf, s)
    # s_i <= s < s_{i+1} here: the slope form needs no division
    return tf.rgba[i] + (s - tf.scalars[i]) * tf.slopes[i]


@wp.func
def extinction(a: float, inv_unit_distance: float) -> float:
    """``kappa = -ln(1 - a) / u``; a short series keeps float32 precision for small ``a``.

    Parameters
    ----------
    a : float
        The TF opacity per unit distance, in [0, 1]; ``a >= 1`` gives ``OPAQUE_OPTICAL_DEPTH / u``.
    inv_unit_distance : float
        ``1 / u``, with ``u`` the TF's ``unit_distance`` in world units.

    Returns
    -------
    float
        The extinction coefficient per world unit.
    """
    if a >= 1.0:
        return OPAQUE_OPTICAL_DEPTH * inv_unit_distance
    if a < 0.01:
        return a * (1.0 + a * (0.5 + a * (1.0 / 3.0 + a * 0.25))) * inv_unit_distance
    return -wp.log(1.0 - a) * inv_unit_distance


@wp.func
def opacity(tau: float) -> float:
    """Opacity ``1 - exp(-tau)`` of optical depth ``tau >= 0`` (series for small tau).

    Parameters
    ----------
    tau : float
        The optical depth (dimensionless), ``>= 0``.
    """
    if tau < 0.01:
        return tau * (1.0 - tau * (0.5 - tau * (1.0 / 6.0 - tau * (1.0 / 24.0))))
    return 1.0 - wp.exp(-tau)


@wp.struct
class StepTableParams:
    """The classification of a full segment of length ``step``, tabulated over the scalar.

    Node ``i`` at ``s_i = lo + i / inv_delta`` holds the premultiplied ``(r alpha, g alpha,
    b alpha, alpha)`` with ``alpha = 1 - exp(-kappa(s_i) step)``, computed in float64 from the exact
    TF (``warpvol.renderers.scene_params.step_table_params``). Stored per cell ``[s_i, s_{i+1}]``:
    ``cells[2 i]`` is node ``i`` and ``cells[2 i + 1]`` the step to node ``i + 1``, so a lookup is
    one fused multiply-add. A cell whose interpolation would miss the tolerance (a jump in the TF,
    or the infinite slope of ``alpha`` where the opacity reaches 1) has ``alpha = -1`` at its node:
    samples there are classified exactly. ``size`` (nodes) ``== 0``: no table.
    """

    cells: wp.array(dtype=wp.vec4)
    lo: float
    inv_delta: float
    size: int
    has_exact: int  # 1 when some cell is marked for exact classification
    lengths: int  # length nodes per cell (step_table_lookup_stretched); 0 or 1: the one length ``step``
    length_scale: float  # (lengths - 1) / (stretch - 1): node index per unit of ``length / step - 1``


@wp.func
def step_table_lookup(st: StepTableParams, s: float) -> wp.vec4:
    """Premultiplied colour and opacity of a full segment at scalar ``s``: linear between table
    nodes, clamped outside (where the TF is constant); ``alpha < 0`` in a cell marked for exact
    classification.

    Parameters
    ----------
    st : StepTableParams
        The step table (``size >= 2``).
    s : float
        The scalar (not NaN).

    Returns
    -------
    wp.vec4
        ``(r alpha, g alpha, b alpha, alpha)`` of a full step, or the node with ``alpha = -1`` of a
        cell marked for exact classification.
    """
    return step_table_lookup_in(st, st.cells, s)


@wp.func
def step_table_lookup_in(st: StepTableParams, cells: wp.array(dtype=wp.vec4), s: float) -> wp.vec4:
    """``step_table_lookup`` reading the nodes from ``cells``, the array ``st.cells`` (the same value
    bit for bit; see ``sampling.sample_scalar_in`` on strides).

    Parameters
    ----------
    st : StepTableParams
        The step table (``size >= 2``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s : float
        The scalar (not NaN).
    """
    x = clamp_finite((s - st.lo) * st.inv_delta, 0.0, float(st.size - 1))
    i = wp.max(wp.min(int(x), st.size - 2), 0)  # max: no negative-index wrap on the loads
    node = vec4_at(cells, 2 * i)
    if st.has_exact != 0 and node[3] < 0.0:
        return node
    return node + (x - float(i)) * vec4_at(cells, 2 * i + 1)


@wp.func
def table_segment(st: StepTableParams, s: float, m: float) -> wp.vec4:
    """A full segment's ``(c alpha, alpha)`` from the step table; alpha ``-1``: classify exactly
    (no table, a cell marked exact, or ``m < 1``).

    Parameters
    ----------
    st : StepTableParams
        The step table (``size == 0``: none).
    s, m : float
        The scalar and material fraction.
    """
    if m == 1.0 and st.size > 0:
        return step_table_lookup(st, s)
    return wp.vec4(0.0, 0.0, 0.0, -1.0)
