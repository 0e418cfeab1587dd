"""Shear-warp kernels (Lacroute & Levoy, SIGGRAPH 1994): slice compositing and the 2-D warp.

The volume is handed over *permuted* so that the principal axis is the slowest one: ``field[k', j', i']``
(one copy per principal axis, as in the paper). Slice ``k'`` is resampled bilinearly in its own plane
into the base-plane (intermediate) image; orthographic slices are only translated, so the two
bilinear weights ``(fx, fy)`` and the integer shift are the same for every voxel of a slice and are
precomputed per slice. Perspective slices are also scaled about the eye's projection, so the weights
are computed per pixel.

``composite_kernel``: one thread per base-plane row, looping over the slices front to back.
``composite_pre_kernel``: the same for pre-classified ``emission_absorption`` / ``absorption``
without clipping, bit for bit, one thread per band of interleaved rows (``v % bands``): the
per-slice shift, weights, scale and ray-length terms are hoisted out of the pixel loop, a
perspective slice's pixels whose cell column lies in the visible run are found by bisection
(``perspective_pixels``; the column is non-decreasing in ``u``) instead of tested one by one, and
the perspective ray length is computed only where ``kappa > 0``, the stack and base plane are
indexed flat and a sample reuses the previous sample's right texels as its left ones (two ``vec4``
loads instead of four for consecutive pixels; the same values). The per-sample work left: the
loads and three lerps, the ray length (a square root and a division), and either the exact
``kappa c / kappa`` and ``exp`` (``use_table = 0``, bit for bit the general kernel) or the
opacity-weight table (``kernels.compositing.composite_extinction_table``: ``opacity_tolerance``).
``warp_kernel``: one thread per final pixel, mapping it to the base plane with a 3x3 matrix (affine
for orthographic, a homography for perspective) and sampling the intermediate image bilinearly.
The shared ``@wp.func``s of ``warpvol.kernels`` do the classification and compositing. Clipping
planes and the crop box act at the slice sample positions (a sample outside contributes nothing).
"""

import warp as wp

from ..kernels.classification import TFParams, opacity, tf_eval
from ..kernels.slice_sampling import bilinear_vec4_texels, bilinear_weighted
from ..kernels.optical_models import composite_classified, composite_model, fold_extreme, projection_rgba
from ..kernels.compositing import composite_extinction_table
from ..kernels.constants import MODEL_ABSORPTION, MODEL_MINIP, MODEL_MIP
from ..kernels.geometry import ClipParams, clip_keeps

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.struct
class ShearWarpParams:
    """Per-render settings of the compositing pass (see ``shearwarp.py`` for the geometry)."""

    model: int
    ni: int  # voxels along i' (fastest in-slice axis)
    nj: int  # voxels along j'
    nk: int  # slices along the principal axis k'
    k_first: int  # front slice
    k_step: int  # +1 or -1: front to back
    width: int  # base-plane pixels along u (i')
    height: int  # base-plane pixels along v (j')
    has_invalid: int
    pre: int  # 1: resample pre-classified (kappa c, kappa) voxels (Lacroute & Levoy), 0: the scalar
    termination: float  # skip pixels whose alpha >= this; > 1 disables
    perspective: int
    # Orthographic: world path length between two slice planes (end slices get half)
    length: float
    # Perspective: eye in permuted voxel index space, base plane k' = k_base, spacing (i', j', k')
    eye: wp.vec3
    k_base: float
    base_u0: float  # base-plane coordinate (voxel index i' at k_base) of pixel u = 0
    base_v0: float
    spacing: wp.vec3
    clip: ClipParams  # in permuted voxel-index space (i', j', k'): a sample outside contributes nothing


@wp.func
def run_bounds(runs: wp.array3d(dtype=int), k: int, j0: int, fy: float, nj: int) -> wp.vec2i:
    """Columns ``[first, last]`` of the 2x2 voxel cells that may be non-transparent for this sample row.

    ``runs[k, q]`` holds the run of cell row ``q`` (voxel rows ``q, q+1``). A sample row with
    ``fy = 0`` reads voxel row ``j0`` only, which belongs to cell rows ``j0 - 1`` and ``j0``.

    Parameters
    ----------
    runs : wp.array3d(dtype=int)
        ``(nk, nj - 1, 2)``: per slice and cell row the first and last cell column that may be
        visible (``shearwarp.transparent_runs``; ``first > last`` when none).
    k : int
        The slice.
    j0 : int
        The lower voxel row the sample row reads.
    fy : float
        Its bilinear weight of row ``j0 + 1``.
    nj : int
        Voxel rows per slice.

    Returns
    -------
    wp.vec2i
        ``(first, last)``; empty when ``first > last``.
    """
    q0 = wp.min(j0, nj - 2)
    q1 = q0
    if fy == 0.0:
        q0 = wp.max(j0 - 1, 0)
    first = wp.min(runs[k, q0, 0], runs[k, q1, 0])
    last = wp.max(runs[k, q0, 1], runs[k, q1, 1])
    return wp.vec2i(first, last)


@wp.func
def accumulate(sp: ShearWarpParams, tf: TFParams, acc: wp.vec4, s: float, m: float, length: float) -> wp.vec4:
    """Front-to-back ``over`` of one post-classified slice sample of path length ``length``.

    Parameters
    ----------
    sp : ShearWarpParams
        The per-render settings (``sp.model`` is read).
    tf : TFParams
        The transfer function.
    acc : wp.vec4
        The base-plane pixel's premultiplied colour and opacity so far.
    s : float
        The resampled scalar.
    m : float
        Its material fraction, in [0, 1].
    length : float
        The world path length the sample stands for.
    """
    rgba = tf_eval(tf, s)
    if rgba[3] <= 0.0:
        return acc
    return composite_classified(acc, rgba, m, length, tf.inv_unit_distance, sp.model, 1)


@wp.func
def accumulate_pre(sp: ShearWarpParams, acc: wp.vec4, cls: wp.vec4, length: float) -> wp.vec4:
    """Front-to-back ``over`` of a pre-classified sample ``(kappa c, kappa)`` of path ``length``.

    Parameters
    ----------
    sp : ShearWarpParams
        The per-render settings (``sp.model`` is read).
    acc : wp.vec4
        The base-plane pixel's premultiplied colour and opacity so far.
    cls : wp.vec4
        The resampled ``(kappa r, kappa g, kappa b, kappa)``, extinction per world unit.
    length : float
        The world path length the sample stands for.
    """
    if cls[3] <= 0.0:
        return acc
    color = wp.vec3(cls[0], cls[1], cls[2]) / cls[3]
    return composite_model(acc, color, opacity(cls[3] * length), sp.model, 1)


@wp.func
def stack_bilinear(classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), k: int, nj: int, i0: int,
                   j0: int, i1: int, j1: int, fx: float, fy: float) -> wp.vec4:
    """``bilinear_vec4`` of slice ``k`` of the compact stack (``shearwarp_stack``): the same texels and
    lerps (bit for bit), each read at ``row_base[k nj + j] + i``.

    Parameters
    ----------
    classified, row_base
        As for ``composite_kernel``.
    k, nj : int
        The slice and the voxel rows per slice.
    i0, j0, i1, j1, fx, fy
        As for ``bilinear_vec4``.
    """
    b0 = row_base[k * nj + j0]
    b1 = row_base[k * nj + j1]
    return bilinear_vec4_texels(classified[b0 + i0], classified[b0 + i1], classified[b1 + i0], classified[b1 + i1],
                                fx, fy)


@wp.kernel
def composite_kernel(field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float),
                     classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), tf: TFParams,
                     sp: ShearWarpParams, shift: wp.array2d(dtype=int), frac: wp.array2d(dtype=float),
                     urange: wp.array2d(dtype=int), vrange: wp.array2d(dtype=int),
                     runs: wp.array3d(dtype=int), row_offset: int,
                     inter: wp.array2d(dtype=wp.vec4), inter_s: wp.array2d(dtype=float),
                     inter_m: wp.array2d(dtype=float), samples: wp.array(dtype=int)):
    """One thread per base-plane row ``v``: composite every slice front to back into it.

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The scalar field permuted to ``[k', j', i']``.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity, same order (a dummy without invalid voxels).
    classified : wp.array(dtype=wp.vec4)
        The compact permuted ``(kappa c, kappa)`` voxels when ``sp.pre``, else a dummy
        (``shearwarp_stack``: voxel ``(k', j', i')`` at ``row_base[k' nj' + j'] + i'``).
    row_base : wp.array(dtype=int)
        Per voxel row the flat index of its column 0 in ``classified`` (a dummy unless ``sp.pre``).
    tf : TFParams
        The transfer function.
    sp : ShearWarpParams
        The per-render settings and geometry.
    shift : wp.array2d(dtype=int)
        ``(nk, 2)`` orthographic per-slice shift from base-plane pixel to voxel index, ``(i', j')``.
    frac : wp.array2d(dtype=float)
        ``(nk, 2)`` orthographic per-slice bilinear weights ``(fx, fy)``.
    urange, vrange : wp.array2d(dtype=int)
        ``(nk, 2)`` per slice the inclusive base-plane column and row range it covers.
    runs : wp.array3d(dtype=int)
        The visible runs (``run_bounds``).
    row_offset : int
        The tile's first base-plane row.
    inter : wp.array2d(dtype=wp.vec4)
        ``(Hb, Wb)`` base-plane premultiplied pixels (written; projections: the classified extreme).
    inter_s : wp.array2d(dtype=float)
        ``(Hb, Wb)`` running extreme scalar of the projections.
    inter_m : wp.array2d(dtype=float)
        ``(Hb, Wb)`` 1 where a projection found material, else 0.
    samples : wp.array(dtype=int)
        ``(Hb,)`` slice samples taken per row.
    """
    v = wp.tid() + row_offset
    for u in range(sp.width):
        inter[v, u] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        inter_s[v, u] = 0.0
        inter_m[v, u] = 0.0
    projection = sp.model == MODEL_MIP or sp.model == MODEL_MINIP
    clipping = sp.clip.count > 0 or sp.clip.cropped != 0
    count = int(0)
    opaque = int(0)  # pixels of this row that reached the termination threshold
    for n in range(sp.nk):
        if opaque >= sp.width:
            break  # the whole row is opaque: nothing behind it can show
        k = sp.k_first + n * sp.k_step
        if v < vrange[k, 0] or v > vrange[k, 1]:
            continue
        length = sp.length
        if k == 0 or k == sp.nk - 1:
            length = 0.5 * sp.length  # the box ends at the end slices
        if sp.perspective == 0:
            # Orthographic: one shift and one pair of weights for the whole slice
            j0 = v + shift[k, 1]
            fy = frac[k, 1]
            j1 = wp.min(j0 + 1, sp.nj - 1)
            run = run_bounds(runs, k, j0, fy, sp.nj)
            if run[0] > run[1]:
                continue  # transparent (or empty) voxel rows: skip the run
            fx = frac[k, 0]
            u_lo = wp.max(urange[k, 0], run[0] - shift[k, 0])
            u_hi = wp.min(urange[k, 1], run[1] + 1 - shift[k, 0])
            for u in range(u_lo, u_hi + 1):
                acc = inter[v, u]
                if acc[3] >= sp.termination:
                    continue
                i0 = u + shift[k, 0]
                i1 = wp.min(i0 + 1, sp.ni - 1)
                if clipping and not clip_keeps(sp.clip, wp.vec3(float(i0) + fx, float(j0) + fy, float(k))):
                    continue
                count += 1
                if sp.pre != 0:
                    cls = stack_bilinear(classified, row_base, k, sp.nj, i0, j0, i1, j1, fx, fy)
                    acc = accumulate_pre(sp, acc, cls, length)
                    inter[v, u] = acc
                    if acc[3] >= sp.termination:
                        opaque += 1
                    continue
                sm = bilinear_weighted(field, valid, sp.has_invalid, k, i0, j0, i1, j1, fx, fy)
                if sm[1] <= 0.0:
                    continue
                if projection:
                    best, found = fold_extreme(inter_s[v, u], int(inter_m[v, u]), sm[0], sp.model)
                    inter_s[v, u] = best
                    inter_m[v, u] = float(found)
                else:
                    acc = accumulate(sp, tf, acc, sm[0], sm[1], length)
                    inter[v, u] = acc
                    if acc[3] >= sp.termination:
                        opaque += 1
        else:
            # Perspective: slice k is scaled by lam about the eye's projection onto the base plane
            lam = (float(k) - sp.eye[2]) / (sp.k_base - sp.eye[2])
            pj = lam * (float(v) + sp.base_v0) + (1.0 - lam) * sp.eye[1]
            j0 = wp.clamp(int(wp.floor(pj)), 0, sp.nj - 2)
            fy = wp.clamp(pj - float(j0), 0.0, 1.0)
            j1 = j0 + 1
            run = run_bounds(runs, k, j0, 1.0, sp.nj)
            if run[0] > run[1]:
                continue
            dk = (float(k) - sp.eye[2]) * sp.spacing[2]
            dj = (pj - sp.eye[1]) * sp.spacing[1]
            for u in range(urange[k, 0], urange[k, 1] + 1):
                acc = inter[v, u]
                if acc[3] >= sp.termination:
                    continue
                pi = lam * (float(u) + sp.base_u0) + (1.0 - lam) * sp.eye[0]
                i0 = wp.clamp(int(wp.floor(pi)), 0, sp.ni - 2)
                if i0 < run[0] or i0 > run[1]:
                    continue
                fx = wp.clamp(pi - float(i0), 0.0, 1.0)
                if clipping and not clip_keeps(sp.clip, wp.vec3(float(i0) + fx, float(j0) + fy, float(k))):
                    continue
                count += 1
                sm = wp.vec2(0.0, 1.0)
                if sp.pre == 0:
                    sm = bilinear_weighted(field, valid, sp.has_invalid, k, i0, j0, i0 + 1, j1, fx, fy)
                    if sm[1] <= 0.0:
                        continue
                if projection:
                    best, found = fold_extreme(inter_s[v, u], int(inter_m[v, u]), sm[0], sp.model)
                    inter_s[v, u] = best
                    inter_m[v, u] = float(found)
                else:
                    # World length of this ray between two slice planes: spacing_k / |cos|
                    di = (pi - sp.eye[0]) * sp.spacing[0]
                    seg = wp.sqrt(di * di + dj * dj + dk * dk) / wp.abs(dk) * sp.spacing[2]
                    if k == 0 or k == sp.nk - 1:
                        seg = 0.5 * seg
                    if sp.pre != 0:
                        acc = accumulate_pre(sp, acc, stack_bilinear(classified, row_base, k, sp.nj, i0, j0, i0 + 1, j1,
                                                                     fx, fy), seg)
                    else:
                        acc = accumulate(sp, tf, acc, sm[0], sm[1], seg)
                    inter[v, u] = acc
                    if acc[3] >= sp.termination:
                        opaque += 1
    if projection:
        for u in range(sp.width):
            if inter_m[v, u] > 0.0:
                inter[v, u] = projection_rgba(tf, inter_s[v, u])
    samples[v] = count


@wp.kernel
def warp_kernel(inter: wp.array2d(dtype=wp.vec4), inter_s: wp.array2d(dtype=float),
                inter_m: wp.array2d(dtype=float), tf: TFParams, warp: wp.mat33, projection: int,
                width: int, pixel_offset: int, out_rgba: wp.array(dtype=wp.vec4),
                out_scalar: wp.array(dtype=float)):
    """Final pixel -> base plane by the 3x3 warp matrix, bilinear in the intermediate image (0 outside).

    Parameters
    ----------
    inter : wp.array2d(dtype=wp.vec4)
        ``(Hb, Wb)`` base-plane premultiplied pixels.
    inter_s, inter_m : wp.array2d(dtype=float)
        The projections' base-plane scalar and its 0/1 weight (warped validity-weighted, then classified).
    tf : TFParams
        The transfer function.
    warp : wp.mat33
        Final pixel ``(col + 0.5, row + 0.5, 1)`` -> homogeneous base-plane pixel ``(u, v, w)``.
    projection : int
        Nonzero for ``mip`` / ``minip``.
    width : int
        Final image width in pixels.
    pixel_offset : int
        The tile's first pixel (flat index ``row * width + col``).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels.
    out_scalar : wp.array(dtype=float)
        ``H * W`` projected scalars, NaN where none (written for the projections only).
    """
    tid = wp.tid() + pixel_offset
    row = tid // width
    col = tid - row * width
    h = warp * wp.vec3(float(col) + 0.5, float(row) + 0.5, 1.0)
    out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    if projection != 0:
        out_scalar[tid] = wp.nan
    if h[2] <= 0.0:
        return
    u = h[0] / h[2]
    v = h[1] / h[2]
    hb = inter.shape[0]
    wb = inter.shape[1]
    if not (u > -1.0 and v > -1.0 and u < float(wb) and v < float(hb)):
        return
    u0 = int(wp.floor(u))
    v0 = int(wp.floor(v))
    fx = u - float(u0)
    fy = v - float(v0)
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    s_sum = float(0.0)
    m_sum = float(0.0)
    for dv in range(2):
        for du in range(2):
            uu = u0 + du
            vv = v0 + dv
            if uu >= 0 and vv >= 0 and uu < wb and vv < hb:
                w = wp.where(du == 1, fx, 1.0 - fx) * wp.where(dv == 1, fy, 1.0 - fy)
                if projection != 0:
                    wm = w * inter_m[vv, uu]
                    s_sum += wm * inter_s[vv, uu]
                    m_sum += wm
                else:
                    acc = acc + w * inter[vv, uu]
    if projection != 0:
        if m_sum > 0.0:
            s = s_sum / m_sum
            out_rgba[tid] = projection_rgba(tf, s)
            out_scalar[tid] = s
    else:
        out_rgba[tid] = acc


@wp.func
def perspective_column(lam: float, u: int, base_u0: float, offset: float, ni: int) -> int:
    """Cell column ``i0`` that base-plane pixel ``u`` reads in a perspective slice of scale ``lam``.

    ``p_i = lam (u + base_u0) + (1 - lam) e_i`` with ``offset = (1 - lam) e_i``, the arithmetic of
    ``composite_kernel``; every step rounds monotonically and ``lam > 0``, so ``i0`` is
    non-decreasing in ``u``.

    Parameters
    ----------
    lam : float
        The slice's scale about the eye's projection (``> 0``).
    u : int
        The base-plane column.
    base_u0 : float
        Base-plane coordinate of column 0.
    offset : float
        ``(1 - lam) e_i``.
    ni : int
        Voxels along ``i'``.
    """
    return wp.clamp(int(wp.floor(lam * (float(u) + base_u0) + offset)), 0, ni - 2)


@wp.func
def perspective_pixels(lam: float, base_u0: float, offset: float, ni: int, u_first: int, u_last: int,
                       run: wp.vec2i) -> wp.vec2i:
    """The base-plane columns ``[first, last]`` of ``[u_first, u_last]`` whose cell column lies in ``run``.

    Two bisections on the non-decreasing ``perspective_column`` (exactly the pixels that
    ``composite_kernel`` tests one by one).

    Parameters
    ----------
    lam, base_u0, offset, ni
        As for ``perspective_column``.
    u_first, u_last : int
        The slice's base-plane column range.
    run : wp.vec2i
        The visible cell columns ``[first, last]`` (``run_bounds``).
    """
    lo = u_first
    hi = u_last + 1
    while lo < hi:
        mid = (lo + hi) // 2
        if perspective_column(lam, mid, base_u0, offset, ni) < run[0]:
            lo = mid + 1
        else:
            hi = mid
    first = lo
    hi = u_last + 1
    while lo < hi:
        mid = (lo + hi) // 2
        if perspective_column(lam, mid, base_u0, offset, ni) <= run[1]:
            lo = mid + 1
        else:
            hi = mid
    return wp.vec2i(first, lo - 1)


@wp.func
def pre_row_orthographic(classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), sp: ShearWarpParams,
                         shift: wp.array2d(dtype=int),
                         frac: wp.array2d(dtype=float), urange: wp.array2d(dtype=int),
                         vrange: wp.array2d(dtype=int), runs: wp.array3d(dtype=int), table: wp.array(dtype=float),
                         inv_h: float, use_table: int, v: int, inter: wp.array(dtype=wp.vec4)) -> int:
    """Base-plane row ``v`` of an orthographic pre-classified composite; returns the samples taken.

    The arithmetic and the visited pixels of ``composite_kernel`` (``sp.pre``, no clipping), with
    the per-slice shift, weights and path length hoisted out of the pixel loop; with ``use_table``
    the opacity-weight table (``composite_extinction_table``) replaces the ``exp`` and divisions.

    Parameters
    ----------
    classified, row_base : wp.array(dtype=wp.vec4), wp.array(dtype=int)
        The compact permuted ``(kappa c, kappa)`` voxels and their rows (as for ``composite_kernel``).
    sp, shift, frac, urange, vrange, runs
        As for ``composite_kernel``.
    table, inv_h, use_table
        As for ``composite_pre_kernel``.
    v : int
        The base-plane row.
    inter : wp.array(dtype=wp.vec4)
        The base-plane pixels, flat ``v Wb + u``.
    """
    term = sp.termination
    model = sp.model
    absorption = int(model == MODEL_ABSORPTION)
    last = float(table.shape[0] - 1)
    pix = v * sp.width
    ni1 = sp.ni - 1
    count = int(0)
    opaque = int(0)
    for n in range(sp.nk):
        if opaque >= sp.width:
            break  # the whole row is opaque
        k = sp.k_first + n * sp.k_step
        if v < vrange[k, 0] or v > vrange[k, 1]:
            continue
        length = sp.length
        if k == 0 or k == sp.nk - 1:
            length = 0.5 * sp.length
        j0 = v + shift[k, 1]
        fy = frac[k, 1]
        j1 = wp.min(j0 + 1, sp.nj - 1)
        run = run_bounds(runs, k, j0, fy, sp.nj)
        if run[0] > run[1]:
            continue
        fx = frac[k, 0]
        sh = shift[k, 0]
        row0 = row_base[k * sp.nj + j0]  # the compact stack's rows (shearwarp_stack)
        row1 = row_base[k * sp.nj + j1]
        # the texels of column `cached` (the previous sample's right column): reused when the next
        # sample's left column is that one (consecutive pixels), so most samples load two texels
        cached = int(-2)
        c0 = wp.vec4(0.0, 0.0, 0.0, 0.0)
        c1 = wp.vec4(0.0, 0.0, 0.0, 0.0)
        for u in range(wp.max(urange[k, 0], run[0] - sh), wp.min(urange[k, 1], run[1] + 1 - sh) + 1):
            acc = inter[pix + u]
            if acc[3] >= term:
                continue
            i0 = u + sh
            i1 = wp.min(i0 + 1, ni1)
            count += 1
            a0 = c0
            a1 = c1
            if i0 != cached:
                a0 = classified[row0 + i0]
                a1 = classified[row1 + i0]
            c0 = classified[row0 + i1]
            c1 = classified[row1 + i1]
            cached = i1
            cls = bilinear_vec4_texels(a0, c0, a1, c1, fx, fy)
            if cls[3] <= 0.0:
                continue
            if use_table != 0:
                acc = composite_extinction_table(acc, cls, length, table, inv_h, last, absorption)
            else:
                acc = composite_model(acc, wp.vec3(cls[0], cls[1], cls[2]) / cls[3], opacity(cls[3] * length),
                                      model, 1)
            inter[pix + u] = acc
            if acc[3] >= term:
                opaque += 1
    return count


@wp.func
def pre_row_perspective(classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), sp: ShearWarpParams,
                        urange: wp.array2d(dtype=int),
                        vrange: wp.array2d(dtype=int), runs: wp.array3d(dtype=int), table: wp.array(dtype=float),
                        inv_h: float, use_table: int, v: int, inter: wp.array(dtype=wp.vec4)) -> int:
    """Base-plane row ``v`` of a perspective pre-classified composite; returns the samples taken.

    The arithmetic and the visited pixels of ``composite_kernel`` (``sp.pre``, no clipping): per
    slice the scale, the row's weight and its part of the ray length are computed once, the pixels
    whose cell column lies in the visible run are found by bisection (``perspective_pixels``), and
    the ray length is computed only for a sample with ``kappa > 0``; with ``use_table`` the
    opacity-weight table (``composite_extinction_table``) replaces the ``exp`` and divisions.

    Parameters
    ----------
    classified, row_base : wp.array(dtype=wp.vec4), wp.array(dtype=int)
        The compact permuted ``(kappa c, kappa)`` voxels and their rows (as for ``composite_kernel``).
    sp, urange, vrange, runs
        As for ``composite_kernel``.
    table, inv_h, use_table
        As for ``composite_pre_kernel``.
    v : int
        The base-plane row.
    inter : wp.array(dtype=wp.vec4)
        The base-plane pixels, flat ``v Wb + u``.
    """
    term = sp.termination
    model = sp.model
    absorption = int(model == MODEL_ABSORPTION)
    last = float(table.shape[0] - 1)
    pix = v * sp.width
    ni = sp.ni
    e0 = sp.eye[0]
    e1 = sp.eye[1]
    e2 = sp.eye[2]
    s0 = sp.spacing[0]
    s2 = sp.spacing[2]
    bu0 = sp.base_u0
    count = int(0)
    opaque = int(0)
    for n in range(sp.nk):
        if opaque >= sp.width:
            break
        k = sp.k_first + n * sp.k_step
        if v < vrange[k, 0] or v > vrange[k, 1]:
            continue
        lam = (float(k) - e2) / (sp.k_base - e2)
        pj = lam * (float(v) + sp.base_v0) + (1.0 - lam) * e1
        j0 = wp.clamp(int(wp.floor(pj)), 0, sp.nj - 2)
        fy = wp.clamp(pj - float(j0), 0.0, 1.0)
        run = run_bounds(runs, k, j0, 1.0, sp.nj)
        if run[0] > run[1]:
            continue
        dk = (float(k) - e2) * s2
        dj = (pj - e1) * sp.spacing[1]
        djj = dj * dj
        dkk = dk * dk
        adk = wp.abs(dk)
        half = k == 0 or k == sp.nk - 1
        off = (1.0 - lam) * e0
        cols = perspective_pixels(lam, bu0, off, ni, urange[k, 0], urange[k, 1], run)
        row0 = row_base[k * sp.nj + j0]  # the compact stack's rows (shearwarp_stack)
        row1 = row_base[k * sp.nj + j0 + 1]
        cached = int(-2)  # as in pre_row_orthographic: the right texels of the previous sample
        c0 = wp.vec4(0.0, 0.0, 0.0, 0.0)
        c1 = wp.vec4(0.0, 0.0, 0.0, 0.0)
        for u in range(cols[0], cols[1] + 1):
            acc = inter[pix + u]
            if acc[3] >= term:
                continue
            pi = lam * (float(u) + bu0) + off
            i0 = wp.clamp(int(wp.floor(pi)), 0, ni - 2)
            fx = wp.clamp(pi - float(i0), 0.0, 1.0)
            count += 1
            a0 = c0
            a1 = c1
            if i0 != cached:
                a0 = classified[row0 + i0]
                a1 = classified[row1 + i0]
            c0 = classified[row0 + i0 + 1]
            c1 = classified[row1 + i0 + 1]
            cached = i0 + 1
            cls = bilinear_vec4_texels(a0, c0, a1, c1, fx, fy)
            if cls[3] <= 0.0:
                continue
            # World length of this ray between two slice planes: spacing_k / |cos|
            di = (pi - e0) * s0
            seg = wp.sqrt(di * di + djj + dkk) / adk * s2
            if half:
                seg = 0.5 * seg
            if use_table != 0:
                acc = composite_extinction_table(acc, cls, seg, table, inv_h, last, absorption)
            else:
                acc = composite_model(acc, wp.vec3(cls[0], cls[1], cls[2]) / cls[3], opacity(cls[3] * seg), model, 1)
            inter[pix + u] = acc
            if acc[3] >= term:
                opaque += 1
    return count


@wp.kernel
def composite_pre_kernel(classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), sp: ShearWarpParams,
                         shift: wp.array2d(dtype=int),
                         frac: wp.array2d(dtype=float), urange: wp.array2d(dtype=int), vrange: wp.array2d(dtype=int),
                         runs: wp.array3d(dtype=int), table: wp.array(dtype=float), inv_h: float, use_table: int,
                         bands: int, band_offset: int, inter: wp.array(dtype=wp.vec4), samples: wp.array(dtype=int)):
    """The pre-classified composite (``emission_absorption`` / ``absorption``, no clipping): one
    thread per band of base-plane rows ``v = band, band + bands, ...``, each composited over every
    slice as ``composite_kernel`` does, bit for bit.

    Parameters
    ----------
    classified : wp.array(dtype=wp.vec4)
        The compact permuted ``(kappa c, kappa)`` voxels (as for ``composite_kernel``: one index per texel).
    row_base : wp.array(dtype=int)
        Per voxel row the flat index of its column 0 in ``classified``.
    sp : ShearWarpParams
        The per-render settings and geometry.
    shift, frac, urange, vrange, runs
        As for ``composite_kernel``.
    table : wp.array(dtype=float)
        The opacity-weight table ``G(i / inv_h)`` (``renderers/opacity_table.py``; a dummy unless ``use_table``).
    inv_h : float
        One over its node spacing in optical depth.
    use_table : int
        Nonzero: composite by the table (``opacity_tolerance``); 0: the exact ``exp`` per sample.
    bands : int
        The number of bands (rows ``v`` with ``v % bands == band`` form a band).
    band_offset : int
        The launch's first band.
    inter : wp.array(dtype=wp.vec4)
        ``Hb Wb`` base-plane premultiplied pixels, flat ``v Wb + u`` (written).
    samples : wp.array(dtype=int)
        ``(Hb,)`` slice samples taken per row.
    """
    band = wp.tid() + band_offset
    for v in range(band, sp.height, bands):
        for u in range(sp.width):
            inter[v * sp.width + u] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        if sp.perspective == 0:
            samples[v] = pre_row_orthographic(classified, row_base, sp, shift, frac, urange, vrange, runs, table, inv_h,
                                              use_table, v, inter)
        else:
            samples[v] = pre_row_perspective(classified, row_base, sp, urange, vrange, runs, table, inv_h, use_table, v,
                                             inter)
