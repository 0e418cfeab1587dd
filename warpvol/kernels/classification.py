"""Transfer-function classification, written once for every method.

The TF is evaluated *exactly* as the piecewise-linear curve of its control points (no resampling
error at kinks): a uniform bucket table gives the first candidate segment, and a short forward scan
finds the segment holding the scalar. Opacity becomes extinction
``kappa = -ln(1 - a) / unit_distance`` (``a >= 1``: ``OPAQUE_OPTICAL_DEPTH / unit_distance``) and a
step of length ``l`` has opacity ``1 - exp(-kappa l)`` (docs/conventions.md, "Transfer function and units").

The ray caster may instead look up full-length segments in a *step table*: premultiplied colour
and opacity ``1 - exp(-kappa(s) h)`` computed in float64 from the exact TF at uniform scalar nodes
and interpolated linearly, used only where its measured error (``scene_params.step_table_error``) is
within ``tf_table_tolerance``; the few cells that miss it are classified exactly (VTK's mappers
always resample their TFs into tables, with no stated error). 3-D slicing's perspective slabs have
per-pixel lengths ``step / cos phi``: their table is also linear in the length between a few length
nodes (``step_table_lookup_stretched``).

Pre-integration follows Engel, Kraus & Ertl, "High-quality pre-integrated volume rendering using
hardware-accelerated pixel shading", Graphics Hardware 2001: the colour of a ray segment of length
``h`` whose scalar varies linearly from ``s_f`` to ``s_b`` is tabulated once per TF and step (nodes at
the TF's control scalars); its opacity is integrated exactly per segment (``mean_extinction``).

The TF's evaluation at a sample, extinction and opacity, and the step table's lookups live in
``kernels.tf_lookup`` (exported here too); this module keeps the per-voxel classification kernels,
the gradient-dependent TF terms, the stretched table and pre-integration.
"""

import warp as wp

from .compositing import composite_front_to_back
from .constants import GRADIENT_CENTRAL, OPAQUE_OPTICAL_DEPTH
from .finite_math import clamp_finite
# re-exported: their home before session 14
from .tf_lookup import (TF_GRADIENT_NONE, TF_GRADIENT_OPACITY, TF_GRADIENT_TABLE, StepTableParams,  # noqa: F401
                        TFParams, extinction, opacity, step_table_lookup, step_table_lookup_in, table_segment,  # noqa: F401
                        tf_eval, tf_segment)  # noqa: F401

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def tf_eval_gradient(tf: TFParams, s: float, gmag: float) -> wp.vec4:
    """RGB and opacity ``a`` at scalar ``s`` and gradient magnitude ``gmag`` (``tf.gradient_mode != 0``).

    ``gradient_opacity``: ``tf_eval`` with ``a`` times the piecewise-linear factor ``G(gmag)``,
    clamped outside its nodes (VTK's GradientOpacity). ``TransferFunction2D``: bilinear between the
    table's node corners, clamped outside its ranges (``warpvol/scene/transfer2d.py``).

    Parameters
    ----------
    tf : TFParams
        The transfer function with its gradient terms.
    s : float
        The scalar (not NaN).
    gmag : float
        ``|grad f|`` in scalar units per world unit.

    Returns
    -------
    wp.vec4
        ``(r, g, b, a)``, straight colour and opacity per unit distance.
    """
    if tf.gradient_mode == TF_GRADIENT_TABLE:
        n_s = tf.table2d.shape[0]
        n_g = tf.table2d.shape[1]
        x = clamp_finite((s - tf.t2_s_lo) * tf.t2_s_scale, 0.0, float(n_s - 1))
        y = clamp_finite((gmag - tf.t2_g_lo) * tf.t2_g_scale, 0.0, float(n_g - 1))
        i = wp.max(wp.min(int(x), n_s - 2), 0)
        j = wp.max(wp.min(int(y), n_g - 2), 0)
        fx = x - float(i)
        fy = y - float(j)
        t = tf.table2d
        return wp.lerp(wp.lerp(t[i, j], t[i + 1, j], fx), wp.lerp(t[i, j + 1], t[i + 1, j + 1], fx), fy)
    c = tf_eval(tf, s)
    if tf.gradient_mode == TF_GRADIENT_OPACITY:
        n = tf.go_count
        factor = tf.go_factor[0]
        if gmag >= tf.go_g[n - 1]:
            factor = tf.go_factor[n - 1]
        elif gmag > tf.go_g[0]:
            k = int(0)
            while k < n - 2 and gmag >= tf.go_g[k + 1]:
                k += 1
            w = (gmag - tf.go_g[k]) / (tf.go_g[k + 1] - tf.go_g[k])
            factor = tf.go_factor[k] + w * (tf.go_factor[k + 1] - tf.go_factor[k])
        c = wp.vec4(c[0], c[1], c[2], c[3] * factor)
    return c


@wp.func
def optical_depth(alpha: float) -> float:
    """Inverse of ``opacity``: ``-ln(1 - alpha)``, finite for alpha = 1.

    Parameters
    ----------
    alpha : float
        An opacity in [0, 1]; ``alpha = 1`` gives ``-ln(1e-30)``, about 69.
    """
    if alpha < 0.01:
        return alpha * (1.0 + alpha * (0.5 + alpha * (1.0 / 3.0 + alpha * 0.25)))
    return -wp.log(wp.max(1.0 - alpha, 1.0e-30))


@wp.kernel
def voxel_gradient_kernel(field: wp.array3d(dtype=float), inv_spacing: wp.vec3, scheme: int, k_offset: int,
                          out: wp.array3d(dtype=float)):
    """``|grad f|`` at every voxel centre: the differences of ``sampling.gradient`` on the voxel grid.

    Central ``(f_{i+1} - f_{i-1}) / (2 d)`` or forward ``(f_{i+1} - f_i) / d`` per axis, neighbours
    clamped at the border, invalid voxels read as their stored 0 (``warpvol.analysis.histogram``
    computes the same in float64).

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The scalar field, ``(nz, ny, nx)``, invalid voxels stored as 0.
    inv_spacing : wp.vec3
        ``1 / spacing`` in world ``(x, y, z)`` order.
    scheme : int
        ``GRADIENT_CENTRAL`` or ``GRADIENT_FORWARD`` (``warpvol.kernels.constants``).
    k_offset : int
        The first slice ``k`` of this launch.
    out : wp.array3d(dtype=float)
        The magnitudes in scalar units per world unit, ``(nz, ny, nx)``.
    """
    k, j, i = wp.tid()
    k = k + k_offset
    nz = field.shape[0]
    ny = field.shape[1]
    nx = field.shape[2]
    f0 = field[k, j, i]
    xp = field[k, j, wp.min(i + 1, nx - 1)]
    yp = field[k, wp.min(j + 1, ny - 1), i]
    zp = field[wp.min(k + 1, nz - 1), j, i]
    g = wp.vec3(0.0, 0.0, 0.0)
    if scheme == GRADIENT_CENTRAL:
        g = 0.5 * wp.cw_mul(wp.vec3(xp - field[k, j, wp.max(i - 1, 0)], yp - field[k, wp.max(j - 1, 0), i],
                                    zp - field[wp.max(k - 1, 0), j, i]), inv_spacing)
    else:
        g = wp.cw_mul(wp.vec3(xp - f0, yp - f0, zp - f0), inv_spacing)
    out[k, j, i] = wp.length(g)


@wp.func
def classify_voxel(tf: TFParams, s: float, gmag: wp.array3d(dtype=float), k: int, j: int, i: int) -> wp.vec4:
    """``tf_eval`` of a voxel's scalar, by its ``|grad f|`` (``gmag``) when the TF has gradient terms.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    s : float
        The voxel's scalar.
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` (``voxel_gradient_kernel``); a dummy, read only when ``tf.gradient_mode != 0``.
    k, j, i : int
        The voxel.
    """
    if tf.gradient_mode != 0:
        return tf_eval_gradient(tf, s, gmag[k, j, i])
    return tf_eval(tf, s)


@wp.func
def classify_extinction_voxel(tf: TFParams, s: float, gmag: wp.array3d(dtype=float), k: int, j: int,
                              i: int) -> wp.vec4:
    """A valid voxel's extinction and extinction-weighted colour ``(kappa r, kappa g, kappa b, kappa)``,
    ``kappa = extinction(a)`` of ``classify_voxel``'s opacity (``classify_extinction_kernel``).

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    s : float
        The voxel's scalar.
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` (read only when ``tf.gradient_mode != 0``), indexed like the field.
    k, j, i : int
        The voxel's index into ``gmag``.
    """
    c = classify_voxel(tf, s, gmag, k, j, i)
    kappa = extinction(c[3], tf.inv_unit_distance)
    return wp.vec4(c[0] * kappa, c[1] * kappa, c[2] * kappa, kappa)


@wp.kernel
def classify_kernel(field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                    gmag: wp.array3d(dtype=float), tf: TFParams, k_offset: int, out: wp.array3d(dtype=wp.vec4)):
    """Pre-classification: every voxel to premultiplied ``(r a, g a, b a, a)`` (0 where invalid).

    Interpolating opacity-weighted colour avoids colour bleeding (Wittenbrink, Malzbender &
    Goss, "Opacity-weighted color interpolation for volume sampling", VolVis 1998).

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The scalar field, ``(nz, ny, nx)``, invalid voxels stored as 0.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity, same shape (a dummy, read only when ``has_invalid``).
    has_invalid : int
        Nonzero when the field has invalid (NaN / Inf) voxels.
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` for a TF with gradient terms (else a dummy).
    tf : TFParams
        The transfer function's control points (``warpvol.renderers.scene_params.tf_params``).
    k_offset : int
        The first slice ``k`` of this launch (the launch covers slices ``k_offset`` onward, one
        thread per voxel).
    out : wp.array3d(dtype=wp.vec4)
        The classified voxels, ``(nz, ny, nx)``, written at the launched slices.
    """
    k, j, i = wp.tid()
    k = k + k_offset
    c = classify_voxel(tf, field[k, j, i], gmag, k, j, i)
    a = c[3]
    if has_invalid != 0:
        a = a * valid[k, j, i]
    out[k, j, i] = wp.vec4(c[0] * a, c[1] * a, c[2] * a, a)


@wp.kernel
def classify_extinction_kernel(field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                               gmag: wp.array3d(dtype=float), tf: TFParams, k_offset: int,
                               out: wp.array3d(dtype=wp.vec4)):
    """Voxel classification into extinction and extinction-weighted colour ``(kappa r, kappa g,
    kappa b, kappa)`` (0 where invalid). Extinction is additive in the density, so these four
    interpolate (or sum, for splat footprints) linearly; a sample's colour is their ratio.

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The scalar field, ``(nz, ny, nx)``, invalid voxels stored as 0.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity, same shape (a dummy, read only when ``has_invalid``).
    has_invalid : int
        Nonzero when the field has invalid (NaN / Inf) voxels.
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` for a TF with gradient terms (else a dummy).
    tf : TFParams
        The transfer function's control points (``warpvol.renderers.scene_params.tf_params``).
    k_offset : int
        The first slice ``k`` of this launch (the launch covers slices ``k_offset`` onward, one
        thread per voxel).
    out : wp.array3d(dtype=wp.vec4)
        The classified voxels, ``(nz, ny, nx)``, written at the launched slices.
        Extinction is per world unit.
    """
    k, j, i = wp.tid()
    k = k + k_offset
    if has_invalid != 0:
        if valid[k, j, i] <= 0.0:
            out[k, j, i] = wp.vec4(0.0, 0.0, 0.0, 0.0)
            return
    out[k, j, i] = classify_extinction_voxel(tf, field[k, j, i], gmag, k, j, i)


@wp.func
def step_table_lookup_stretched(st: StepTableParams, cells: wp.array(dtype=wp.vec4), s: float, j: int,
                                fr: float) -> wp.vec4:
    """``step_table_lookup`` of a table over lengths (``st.lengths >= 2``): the segment of length
    ``step (1 + (j + fr) / st.length_scale)``, linear in the scalar between scalar nodes and in the
    length between length nodes ``j`` and ``j + 1``. The table holds node values only
    (``stretched_table.pack``): row ``i`` (``lengths`` entries, one more with ``has_exact``, whose
    ``alpha < 0`` marks cell ``i`` for exact classification) for scalar node ``i``. The nodes are read
    from ``cells``, the array ``st.cells`` passed as a kernel argument of its own (a compile-time
    stride, as ``step_table_lookup_in``).

    Parameters
    ----------
    st : StepTableParams
        The step table (``size >= 2``, ``lengths >= 2``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s : float
        The scalar (not NaN).
    j : int
        The length node below the segment's length, ``0 <= j <= lengths - 2``.
    fr : float
        The fraction between length nodes ``j`` and ``j + 1``, in [0, 1].

    Returns
    -------
    wp.vec4
        ``(r alpha, g alpha, b alpha, alpha)``, or the marker with ``alpha = -1``.
    """
    x = clamp_finite((s - st.lo) * st.inv_delta, 0.0, float(st.size - 1))
    i = wp.max(wp.min(int(x), st.size - 2), 0)
    row = st.lengths + st.has_exact
    base = i * row
    if st.has_exact != 0:
        marker = cells[base + st.lengths]
        if marker[3] < 0.0:
            return marker
    f = x - float(i)
    n0 = cells[base + j]
    n1 = cells[base + j + 1]
    a = n0 + f * (cells[base + row + j] - n0)
    b = n1 + f * (cells[base + row + j + 1] - n1)
    return a + fr * (b - a)


@wp.func
def mean_log_transmittance(a0: float, a1: float) -> float:
    """``-mean(ln w)`` for ``w = 1 - a`` linear between ``1 - a0`` and ``1 - a1`` (``a`` in [0, 1], not both 1).

    With ``m`` the mean of ``w`` and ``r = (w_1 - w_0) / (w_0 + w_1)``:
    ``mean(ln w) = ln m + ((1 + r) ln(1 + r) - (1 - r) ln(1 - r)) / (2 r) - 1``, and for ``r^2 < 1/16`` the
    series ``ln m - sum_k r^(2k) / (2k (2k + 1))`` (five terms, good to 4e-10); ``-ln m`` by
    ``optical_depth`` (a series for small opacities), so weak TFs keep float32 precision.

    Parameters
    ----------
    a0, a1 : float
        The TF opacities at the two ends.
    """
    depth = optical_depth(0.5 * (a0 + a1))
    r = (a0 - a1) / (2.0 - a0 - a1)
    r2 = r * r
    if r2 < 0.0625:
        return depth + r2 * (1.0 / 6.0 + r2 * (1.0 / 20.0 + r2 * (1.0 / 42.0 + r2 * (1.0 / 72.0 + r2 / 110.0))))
    ar = wp.min(wp.abs(r), 1.0)
    small = float(0.0)
    if ar < 1.0:
        small = (1.0 - ar) * wp.log(1.0 - ar)
    return depth - ((1.0 + ar) * wp.log(1.0 + ar) - small) / (2.0 * ar) + 1.0


@wp.func
def mean_extinction(tf: TFParams, s0: float, s1: float) -> float:
    """Exact mean extinction ``(1 / |s_1 - s_0|) int kappa(s) ds`` between two scalars (per world unit).

    The TF opacity is linear on each piece, so each piece the interval covers contributes its length
    times ``mean_log_transmittance`` of its end opacities (``OPAQUE_OPTICAL_DEPTH`` where both are 1);
    outside the control points ``kappa`` is constant. ``kappa(s_0)`` when ``s_0 = s_1``. This is the
    opacity of Engel, Kraus & Ertl's pre-integration, ``alpha = 1 - exp(-l mean kappa)``, without a table.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    s0, s1 : float
        The scalars at the two ends (not NaN), in either order.
    """
    lo = wp.min(s0, s1)
    hi = wp.max(s0, s1)
    if hi <= lo:
        return extinction(tf_eval(tf, lo)[3], tf.inv_unit_distance)
    total = float(0.0)
    a = lo
    b = hi
    if a < tf.lo:
        e = wp.min(b, tf.lo)
        total += (e - a) * extinction(tf.rgba[0][3], 1.0)
        a = e
    if b > tf.hi:
        e = wp.max(a, tf.hi)
        total += (b - e) * extinction(tf.rgba[tf.count - 1][3], 1.0)
        b = e
    if b > a:
        q = tf.bucket_first[wp.min(int((a - tf.lo) * tf.inv_bucket_width), tf.buckets - 1)]
        while q < tf.count - 2 and a >= tf.scalars[q + 1]:
            q += 1
        done = int(0)
        while done == 0:
            x0 = tf.scalars[q]
            x1 = tf.scalars[q + 1]
            pa = wp.max(a, x0)
            pb = wp.min(b, x1)
            if pb > pa:
                a0 = wp.clamp(tf.rgba[q][3] + (pa - x0) * tf.slopes[q][3], 0.0, 1.0)
                a1 = wp.clamp(tf.rgba[q][3] + (pb - x0) * tf.slopes[q][3], 0.0, 1.0)
                if a0 >= 1.0 and a1 >= 1.0:
                    total += (pb - pa) * OPAQUE_OPTICAL_DEPTH
                else:
                    total += (pb - pa) * mean_log_transmittance(a0, a1)
            if x1 >= b or q >= tf.count - 2:
                done = 1
            q += 1
    return total * tf.inv_unit_distance / (hi - lo)


@wp.struct
class PreintParams:
    """A pre-integration table over the node scalars ``nodes`` for segments of length ``step``.

    The nodes are a uniform grid over ``[lo, hi]`` plus every TF control scalar inside it (narrow TF
    pieces also cut into equal parts), so no TF kink lies inside a table cell
    (``warpvol.renderers.preint_table.preint_nodes``); ``bucket_first`` maps a uniform bucket of
    ``[lo, hi]`` to the node interval holding its start. The lookup takes only the colour
    ``C / alpha`` from the table; the opacity is integrated exactly (``mean_extinction``).
    """

    table: wp.array2d(dtype=wp.vec4)  # [front, back] -> premultiplied (r, g, b, alpha)
    nodes: wp.array(dtype=float)  # increasing node scalars, ``size`` of them
    inv_width: wp.array(dtype=float)  # 1 / (nodes[q + 1] - nodes[q]) per interval
    bucket_first: wp.array(dtype=int)  # per bucket: the interval holding its start
    lo: float
    hi: float
    inv_bucket_width: float
    buckets: int
    size: int
    step: float


@wp.func
def preint_homogeneous(tf: TFParams, s: float, step: float) -> wp.vec4:
    """Premultiplied ``(c alpha, alpha)``, ``alpha = 1 - exp(-kappa(s) step)``: a homogeneous segment.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    s : float
        The scalar (not NaN).
    step : float
        The segment length in world units.
    """
    c = tf_eval(tf, s)
    alpha = opacity(extinction(c[3], tf.inv_unit_distance) * step)
    return wp.vec4(c[0] * alpha, c[1] * alpha, c[2] * alpha, alpha)


@wp.kernel
def preintegration_kernel(tf: TFParams, nodes: wp.array(dtype=float), step: float, row_offset: int,
                          table: wp.array2d(dtype=wp.vec4)):
    """Integrate one table entry: a segment of length ``step``, scalar linear from ``s_f`` to ``s_b``.

    The diagonal (``s_f = s_b``) is the exact homogeneous segment. Elsewhere each node interval the
    segment crosses (one TF piece where the TF's control scalars are nodes) is split into
    ``max(2, ceil(16 / |k - i|))`` equal sub-steps, composited front to back with the midpoint
    extinction and exact per-sub-step opacity; TF kinks fall on sub-step boundaries.

    Parameters
    ----------
    tf : TFParams
        The transfer function's control points (``warpvol.renderers.scene_params.tf_params``).
    nodes : wp.array(dtype=float)
        The table's increasing node scalars.
    step : float
        The segment length in world units.
    row_offset : int
        The first front index ``i`` of this launch (a launch of ``(rows, size)`` threads fills rows
        ``row_offset`` to ``row_offset + rows - 1``).
    table : wp.array2d(dtype=wp.vec4)
        ``(size, size)``: ``table[i, k]`` gets the premultiplied ``(r, g, b, alpha)`` of the segment
        from ``s_f = nodes[i]`` to ``s_b = nodes[k]``.
    """
    r, k = wp.tid()
    i = r + row_offset
    s_front = nodes[i]
    s_back = nodes[k]
    if i == k:
        table[i, k] = preint_homogeneous(tf, s_front, step)
        return
    n = wp.abs(k - i)
    per = wp.max(2, (16 + n - 1) / n)
    direction = int(1)
    if k < i:
        direction = -1
    length_per_scalar = step / (s_back - s_front)  # world length per unit scalar (signed)
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    q = i
    for _ in range(n):
        s0 = nodes[q]
        ds = nodes[q + direction] - s0
        dt = ds * length_per_scalar / float(per)
        for p in range(per):
            c = tf_eval(tf, s0 + ds * ((float(p) + 0.5) / float(per)))
            alpha = opacity(extinction(c[3], tf.inv_unit_distance) * dt)
            acc = composite_front_to_back(acc, wp.vec3(c[0], c[1], c[2]), alpha)
        q += direction
    table[i, k] = acc


@wp.func
def preint_cell(pre: PreintParams, s: float) -> int:
    """The node interval ``q`` (``nodes[q] <= s < nodes[q + 1]``, clamped) holding scalar ``s``.

    Parameters
    ----------
    pre : PreintParams
        The table and its node index.
    s : float
        The scalar (not NaN).
    """
    x = clamp_finite((s - pre.lo) * pre.inv_bucket_width, 0.0, float(pre.buckets - 1))
    q = pre.bucket_first[int(x)]
    while q < pre.size - 2 and s >= pre.nodes[q + 1]:
        q += 1
    return q


@wp.func
def preint_lookup(pre: PreintParams, tf: TFParams, s_front: float, s_back: float, length: float,
                  material: float) -> wp.vec4:
    """Segment colour and opacity: exact opacity, colour from the table.

    ``alpha = 1 - exp(-l m mean_kappa)`` with the exact ``mean_extinction`` over ``[s_f, s_b]`` (the
    opacity integral in the exponent, Engel, Kraus & Ertl 2001), so it is exact for any segment
    length ``l`` and material fraction ``m``; the colour is the table's ``C / alpha`` (bilinear between
    its nodes, a non-uniform grid holding the TF's control scalars) times that ``alpha``, exact for
    homogeneous segments and wherever the TF colour is constant over the segment.

    Parameters
    ----------
    pre : PreintParams
        The table, for segments of length ``h = pre.step``.
    tf : TFParams
        The transfer function the table was built from.
    s_front, s_back : float
        The scalars at the segment's front and back (clamped to the table's range).
    length : float
        The segment's length ``l`` in world units.
    material : float
        Its material fraction ``m`` in [0, 1].

    Returns
    -------
    wp.vec4
        The premultiplied ``(r, g, b, alpha)``.
    """
    sf = clamp_finite(s_front, pre.lo, pre.hi)
    sb = clamp_finite(s_back, pre.lo, pre.hi)
    alpha = opacity(mean_extinction(tf, sf, sb) * length * material)
    i = preint_cell(pre, sf)
    k = preint_cell(pre, sb)
    fx = clamp_finite((sf - pre.nodes[i]) * pre.inv_width[i], 0.0, 1.0)
    fy = clamp_finite((sb - pre.nodes[k]) * pre.inv_width[k], 0.0, 1.0)
    t = pre.table
    v = wp.lerp(wp.lerp(t[i, k], t[i + 1, k], fx), wp.lerp(t[i, k + 1], t[i + 1, k + 1], fx), fy)
    color = wp.vec3(0.0, 0.0, 0.0)
    if v[3] > 0.0:
        color = wp.vec3(v[0], v[1], v[2]) / v[3]
    else:
        c = tf_eval(tf, 0.5 * (sf + sb))
        color = wp.vec3(c[0], c[1], c[2])
    return wp.vec4(color[0] * alpha, color[1] * alpha, color[2] * alpha, alpha)


@wp.func
def preint_segment(pre: PreintParams, tf: TFParams, s_front: float, m_front: float, s_mid: float, m_mid: float,
                   s_back: float, m_back: float, length: float) -> wp.vec4:
    """A segment as two pre-integrated halves through its midpoint sample, composited front to back.

    Pre-integration takes the scalar linear between the samples it is given. Along a ray through a
    curved field the chord between a segment's ends misses the field by ``s'' l^2 / 8`` at the
    middle, an optical-depth error ``kappa' s'' l^3 / 12`` per segment, twice the midpoint rule's
    ``kappa' s'' l^3 / 24`` and of the opposite sign; the midpoint sample cuts it by 4 (each half
    ``l / 2``), so pre-integration keeps its exactness for sharp TFs (no ``kappa''`` term) and is no
    worse than the midpoint rule on smooth ones. The table is built for half segments,
    ``pre.step = h / 2``. Each half is a segment of its own: material fraction the mean of its two
    samples', and an end without material takes the other end's scalar.

    Parameters
    ----------
    pre : PreintParams
        The table, for half segments.
    tf : TFParams
        The transfer function the table was built from.
    s_front, m_front : float
        Scalar and material fraction at the segment's front.
    s_mid, m_mid : float
        At its midpoint.
    s_back, m_back : float
        At its back.
    length : float
        The segment's length ``l`` in world units.

    Returns
    -------
    wp.vec4
        The premultiplied ``(r, g, b, alpha)`` of the whole segment.
    """
    half = 0.5 * length
    out = wp.vec4(0.0, 0.0, 0.0, 0.0)
    m1 = 0.5 * (m_front + m_mid)
    if m1 > 0.0:
        a = s_front
        b = s_mid
        if m_front <= 0.0:
            a = b
        if m_mid <= 0.0:
            b = a
        out = preint_lookup(pre, tf, a, b, half, m1)
    m2 = 0.5 * (m_mid + m_back)
    if m2 > 0.0:
        a = s_mid
        b = s_back
        if m_mid <= 0.0:
            a = b
        if m_back <= 0.0:
            b = a
        out = out + (1.0 - out[3]) * preint_lookup(pre, tf, a, b, half, m2)
    return out
