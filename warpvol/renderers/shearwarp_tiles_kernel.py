"""Shear-warp's perspective pre-classified composite in tiles of base-plane rows, slice by slice.

``composite_pre_kernel`` (``shearwarp_kernel.py``) composites one base-plane row over every slice
before the next row: each row reads two voxel rows (one 4 KiB page each at 256 voxels) of each of
the ``nk`` slices, and the next row of its band the next two, so every voxel row is fetched from
memory again for each row that reads it, one page at a time. Lacroute & Levoy traverse the volume
in storage order instead, slice by slice. ``composite_tiles_kernel`` does that per tile of
:data:`TILE_ROWS` consecutive base-plane rows (one kernel thread per tile, one tile per launch from
the thread pool): for each slice front to back the tile's rows in order, so a slice's voxel rows
are read as one stream, each once per tile, while the tile's part of the base plane stays in the
core's cache. Per slice, the terms that depend on the column alone (``i0``, ``1 - fx``, ``fx`` and
``di^2`` of the ray length) are computed once per tile (``fill_columns``) instead of once per row.
The ray length of a sample is computed before its texels arrive (it does not depend on them), the
indices are clamped at 0 so that the compiler drops Warp's negative-index wrap, and the
opacity-weight table is read as ``(G_i, G_{i+1} - G_i)`` pairs (``composite_table_pairs``, which also
writes the colour update as one ``vec4`` multiply-add: packed instructions, the same bits). On the
table path a row's pixels go four at a time through ``composite_four`` (a native snippet: one pixel
per SIMD lane, the scalar operations in the same order, the skips as lane masks; the same bits), the
remainder of fewer than four through the scalar loop.

Every pixel still composites the same slices in the same front-to-back order with the same float32
operations as ``composite_kernel`` (the expressions of ``pre_row_perspective``; ``wp.lerp(a, b, t)``
is ``a (1 - t) + b t``, written out with the stored weights), so images, intermediate images and
``samples`` are bit-identical (``tests/test_shearwarp_tiles.py``), for any tile height and thread
count. The row loop's per-row state (the samples taken; the pixels at the termination threshold,
which stop a row once all of them are) is kept per row in two small arrays.
"""

import numpy as np
import warp as wp

from ..kernels.optical_models import composite_model
from ..kernels.classification import opacity
from ..kernels.constants import MODEL_ABSORPTION
from .shearwarp_kernel import ShearWarpParams, perspective_pixels, run_bounds

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def composite_table_pairs(acc: wp.vec4, cls: wp.vec4, length: float, pairs: wp.array(dtype=wp.vec2),
                          inv_h: float, last: float, absorption: int) -> wp.vec4:
    """``kernels.compositing.composite_extinction_table`` with the table read as one pair per node,
    ``(G_i, G_{i+1} - G_i)`` (the difference rounded to float32 as that function computes it): one
    load instead of two, and the colour update written as one ``vec4`` expression; the same bits.

    Parameters
    ----------
    acc, cls, length, inv_h, last, absorption
        As for ``composite_extinction_table``.
    pairs : wp.array(dtype=wp.vec2)
        ``(G_i, G_{i+1} - G_i)`` at the nodes (:func:`table_pairs`).
    """
    tau = cls[3] * length
    x = tau * inv_h
    g = float(0.0)
    if x < last:
        i = wp.max(int(x), 0)  # x >= 0: max(., 0) lets the compiler drop Warp's negative-index wrap
        f = x - float(i)
        pair = pairs[i]
        g = (pair[0] + f * pair[1]) * length
    else:
        g = (1.0 - wp.exp(-tau)) / cls[3]
    w = (1.0 - acc[3]) * g
    if absorption != 0:
        return wp.vec4(acc[0], acc[1], acc[2], acc[3] + w * cls[3])
    # one vec4 multiply-add: per channel acc_c + cls_c w, the same float32 products (w cls_c = cls_c w) and
    # sums as the component-wise form, which the compiler left as scalar operations (about 12 % slower)
    return acc + cls * w


_COMPOSITE_FOUR = r"""
#if defined(__CUDA_ARCH__)
// A GPU thread: the scalar sample loop of tile_perspective per pixel, its operations one by one
int count = 0;
int opaque_new = 0;
for (int l = 0; l < 4; ++l) {
    wp::vec4 acc = inter.data[p + l];
    if (acc[3] >= term)
        continue;
    const wp::vec4 col = columns.data[c + l];
    float seg = col[3] + djj;
    seg = seg + dkk;
    seg = wp::sqrt(seg);
    seg = seg / adk;
    seg = seg * s2;
    if (half)
        seg = 0.5f * seg;
    const int i0 = static_cast<int>(col[0]);
    int q = row0 + i0;
    q = q > 0 ? q : 0;
    const int q1 = q + drow;
    count += 1;
    wp::vec4 cls;
    for (int ch = 0; ch < 4; ++ch) {
        float t0 = classified.data[q][ch] * col[1];
        float t1 = classified.data[q + 1][ch] * col[2];
        t0 = t0 + t1;
        t0 = t0 * gy;
        float t2 = classified.data[q1][ch] * col[1];
        float t3 = classified.data[q1 + 1][ch] * col[2];
        t2 = t2 + t3;
        t2 = t2 * fy;
        cls[ch] = t0 + t2;
    }
    if (cls[3] <= 0.0f)
        continue;
    const float tau = cls[3] * seg;
    const float x = tau * inv_h;
    float g;
    if (x < last) {
        int i = static_cast<int>(x);
        i = i > 0 ? i : 0;
        const float f = x - static_cast<float>(i);
        g = f * pairs.data[i][1];
        g = pairs.data[i][0] + g;
        g = g * seg;
    } else {
        g = wp::exp(-tau);
        g = 1.0f - g;
        g = g / cls[3];
    }
    float w = 1.0f - acc[3];
    w = w * g;
    if (absorption != 0) {
        const float m = w * cls[3];
        acc[3] = acc[3] + m;
    } else {
        for (int ch = 0; ch < 4; ++ch) {
            const float m = cls[ch] * w;
            acc[ch] = acc[ch] + m;
        }
    }
    inter.data[p + l] = acc;
    if (acc[3] >= term)
        opaque_new += 1;
}
return wp::vec2i(count, opaque_new);
#else
typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));
wp::vec4* px = inter.data + p;
const wp::vec4* cl = columns.data + c;
const wp::vec4* texels = classified.data;
// Pixel lanes: alpha, the column terms (i0, 1 - fx, fx, di^2)
const v4f A3 = {px[0][3], px[1][3], px[2][3], px[3][3]};
const v4i live = ~(A3 >= term);  // the acc[3] >= term skip as a mask (NaN alpha is live, as in the scalar test)
if (!(live[0] | live[1] | live[2] | live[3]))
    return wp::vec2i(0, 0);
const int count = -(live[0] + live[1] + live[2] + live[3]);
const v4f C0 = {cl[0][0], cl[1][0], cl[2][0], cl[3][0]};
const v4f C1 = {cl[0][1], cl[1][1], cl[2][1], cl[3][1]};
const v4f C2 = {cl[0][2], cl[1][2], cl[2][2], cl[3][2]};
const v4f C3 = {cl[0][3], cl[1][3], cl[2][3], cl[3][3]};
// The ray length sqrt(di^2 + dj^2 + dk^2) / |dk| * s2 (halved on the end slices), one operation a statement
v4f S = C3 + djj;
S = S + dkk;
S = __builtin_elementwise_sqrt(S);
S = S / adk;
S = S * s2;
if (half)
    S = 0.5f * S;
// The texel index: int() truncation, max(., 0)
v4i Q = __builtin_convertvector(C0, v4i);
Q = row0 + Q;
Q = Q & (Q > 0);
// Channel lanes per pixel: bilinear_vec4_texels with the weights 1 - fx, fx, 1 - gy, fy (as the scalar code)
v4f A[4];
v4f CLS[4];
for (int l = 0; l < 4; ++l) {
    const int q = Q[l];
    const int q1 = q + drow;
    v4f a0, c0, a1, c1;
    __builtin_memcpy(&A[l], px + l, 16);
    __builtin_memcpy(&a0, texels + q, 16);
    __builtin_memcpy(&c0, texels + q + 1, 16);
    __builtin_memcpy(&a1, texels + q1, 16);
    __builtin_memcpy(&c1, texels + q1 + 1, 16);
    v4f t0 = a0 * C1[l];
    const v4f t1 = c0 * C2[l];
    t0 = t0 + t1;
    t0 = t0 * gy;
    v4f t2 = a1 * C1[l];
    const v4f t3 = c1 * C2[l];
    t2 = t2 + t3;
    t2 = t2 * fy;
    CLS[l] = t0 + t2;
}
const v4f K = {CLS[0][3], CLS[1][3], CLS[2][3], CLS[3][3]};
const v4i on = live & ~(K <= 0.0f);  // the cls[3] <= 0 skip as a mask
if (!(on[0] | on[1] | on[2] | on[3]))
    return wp::vec2i(count, 0);
// composite_table_pairs per lane: tau, x = tau / h, the table pair at int(x), or the exact exp beyond it
const v4f tau = K * S;
const v4f x = tau * inv_h;
const v4i inside = x < last;
const v4f xs = (v4f)((v4i)x & inside);  // 0 where x is beyond the table: a valid index, no overflowing conversion
v4i I = __builtin_convertvector(xs, v4i);
I = I & (I > 0);
const v4f F = xs - __builtin_convertvector(I, v4f);
const wp::vec2* pr = pairs.data;
const v4f P0 = {pr[I[0]][0], pr[I[1]][0], pr[I[2]][0], pr[I[3]][0]};
const v4f P1 = {pr[I[0]][1], pr[I[1]][1], pr[I[2]][1], pr[I[3]][1]};
v4f G = F * P1;
G = P0 + G;
G = G * S;
const v4i exact = on & ~inside;
if (exact[0] | exact[1] | exact[2] | exact[3]) {
    for (int l = 0; l < 4; ++l) {
        if (exact[l]) {
            float e = wp::exp(-tau[l]);  // the function wp.exp calls
            e = 1.0f - e;
            G[l] = e / K[l];
        }
    }
}
v4f W = 1.0f - A3;
W = W * G;
int opaque_new = 0;
if (absorption != 0) {
    const v4f M = W * K;
    const v4f A3n = A3 + M;
    for (int l = 0; l < 4; ++l) {
        if (on[l]) {
            px[l][3] = A3n[l];
            opaque_new += A3n[l] >= term;
        }
    }
} else {
    for (int l = 0; l < 4; ++l) {
        if (on[l]) {
            const v4f M = CLS[l] * W[l];
            const v4f An = A[l] + M;
            __builtin_memcpy(px + l, &An, 16);
            opaque_new += An[3] >= term;
        }
    }
}
return wp::vec2i(count, opaque_new);
#endif
"""


@wp.func_native(_COMPOSITE_FOUR)
def composite_four(inter: wp.array(dtype=wp.vec4), p: int, columns: wp.array(dtype=wp.vec4), c: int,
                   classified: wp.array(dtype=wp.vec4), row0: int, drow: int, djj: float, dkk: float, adk: float,
                   s2: float, half: bool, gy: float, fy: float, pairs: wp.array(dtype=wp.vec2), inv_h: float,
                   last: float, absorption: int, term: float) -> wp.vec2i:
    """Four consecutive pixels ``p .. p + 3`` of a perspective row of ``tile_perspective`` on the
    table (``use_table``): the scalar loop's samples, one pixel per SIMD lane, bit for bit.

    Each lane does the scalar code's float32 operations in the same order, one a statement (nothing
    is contracted into a multiply-add): the ray length ``sqrt(di^2 + dj^2 + dk^2) / |dk| s2``
    (halved on the end slices), the texel index ``max(row0 + int(i0), 0)``, the bilinear blend
    ``(a0 (1 - fx) + c0 fx) (1 - fy) + (a1 (1 - fx) + c1 fx) fy`` (channels in lanes, per pixel),
    then ``composite_table_pairs``: ``tau = kappa l``, ``x = tau / h``, ``g = (G_i + f dG_i) l`` at
    ``i = max(int(x), 0)``, or ``(1 - exp(-tau)) / kappa`` (Warp's ``wp::exp``) where ``x >= last``;
    ``w = (1 - A) g`` and ``acc + cls w`` (``absorption``: alpha only). The skips are lane masks: a
    pixel at ``acc[3] >= term`` takes no sample and is not counted, one with ``kappa <= 0`` is counted
    and left as it is. Compiled for CUDA the body is the scalar loop per pixel.

    Parameters
    ----------
    inter : wp.array(dtype=wp.vec4)
        The flat base plane (pixels ``p .. p + 3`` read and written).
    p : int
        The first pixel's flat index.
    columns : wp.array(dtype=wp.vec4)
        The slice's column terms (``fill_columns``); ``c .. c + 3`` are the four pixels'.
    c : int
        The first pixel's entry in ``columns``.
    classified : wp.array(dtype=wp.vec4)
        The compact stack.
    row0, drow : int
        The voxel row ``j0``'s first index and the offset to row ``j0 + 1``.
    djj, dkk, adk, s2 : float
        ``dj^2``, ``dk^2``, ``|dk|`` and the spacing along ``k'``.
    half : bool
        An end slice (the length halved).
    gy, fy : float
        ``1 - fy`` and ``fy``.
    pairs, inv_h, last, absorption
        As for ``composite_table_pairs``.
    term : float
        The termination threshold.

    Returns
    -------
    wp.vec2i
        The samples taken and the pixels that reached ``term``.
    """
    ...


@wp.func
def fill_columns(columns: wp.array(dtype=wp.vec4), base: int, u_lo: int, u_hi: int, lam: float, bu0: float,
                 off: float, ni: int, e0: float, s0: float):
    """``columns[base + u]`` for ``u`` in ``[u_lo, u_hi]``: a perspective slice's per-column terms
    ``(i0, 1 - fx, fx, di^2)``, the expressions of ``pre_row_perspective`` (they depend on the slice
    and the column, not on the row).

    Parameters
    ----------
    columns : wp.array(dtype=wp.vec4)
        The band's scratch row (written).
    base : int
        Its first index.
    u_lo, u_hi : int
        The base-plane columns.
    lam, bu0, off, ni
        As for ``perspective_column``.
    e0, s0 : float
        The eye's ``i'`` and the spacing along ``i'``.
    """
    for u in range(u_lo, u_hi + 1):
        pi = lam * (float(u) + bu0) + off
        i0 = wp.clamp(int(wp.floor(pi)), 0, ni - 2)
        fx = wp.clamp(pi - float(i0), 0.0, 1.0)
        di = (pi - e0) * s0
        columns[base + u] = wp.vec4(float(i0), 1.0 - fx, fx, di * di)


@wp.func
def tile_perspective(classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), sp: ShearWarpParams,
                     urange: wp.array2d(dtype=int),
                     vrange: wp.array2d(dtype=int), runs: wp.array3d(dtype=int), table: wp.array(dtype=wp.vec2),
                     inv_h: float, use_table: int, v_lo: int, v_hi: int, inter: wp.array(dtype=wp.vec4),
                     samples: wp.array(dtype=int), opaque: wp.array(dtype=int), columns: wp.array(dtype=wp.vec4),
                     base: int):
    """Base-plane rows ``[v_lo, v_hi)`` of a perspective pre-classified composite, slice by slice.

    Per slice and row the arithmetic and the visited pixels of ``pre_row_perspective``; the
    samples taken are added to ``samples[v]`` and the opaque pixels to ``opaque[v]``.

    Parameters
    ----------
    classified : wp.array(dtype=wp.vec4)
        The compact permuted ``(kappa c, kappa)`` voxels (``shearwarp_stack``).
    row_base : wp.array(dtype=int)
        Per voxel row ``k' nj' + j'`` the flat index of its column 0 in ``classified``.
    sp, urange, vrange, runs
        As for ``composite_kernel``.
    table, inv_h, use_table
        As for ``composite_pre_kernel``.
    v_lo, v_hi : int
        The tile's rows.
    inter : wp.array(dtype=wp.vec4)
        The base-plane pixels, flat ``v Wb + u``.
    samples, opaque : wp.array(dtype=int)
        ``(Hb,)`` per row the samples taken and the pixels at the termination threshold (zeroed here).
    columns : wp.array(dtype=wp.vec4)
        Scratch, ``Wb`` entries from ``base`` (``fill_columns``).
    base : int
        The band's first entry in ``columns``.
    """
    term = sp.termination
    model = sp.model
    absorption = int(model == MODEL_ABSORPTION)
    last = float(table.shape[0] - 1)
    ni = wp.max(sp.ni, 0)  # >= 0 (as are the indices below): the compiler drops Warp's negative-index wrap
    e0 = sp.eye[0]
    e1 = sp.eye[1]
    e2 = sp.eye[2]
    s0 = sp.spacing[0]
    s2 = sp.spacing[2]
    bu0 = sp.base_u0
    for v in range(v_lo, v_hi):
        samples[v] = 0
        opaque[v] = 0
    for n in range(sp.nk):
        k = sp.k_first + n * sp.k_step
        lam = (float(k) - e2) / (sp.k_base - e2)
        dk = (float(k) - e2) * s2
        dkk = dk * dk
        adk = wp.abs(dk)
        half = k == 0 or k == sp.nk - 1
        off = (1.0 - lam) * e0
        filled_lo = int(0)  # the columns of `columns` filled for this slice: [filled_lo, filled_hi]
        filled_hi = int(-1)
        for v in range(wp.max(v_lo, vrange[k, 0]), wp.min(v_hi, vrange[k, 1] + 1)):
            row_opaque = opaque[v]
            if row_opaque >= sp.width:
                continue  # the whole row is opaque
            pj = lam * (float(v) + sp.base_v0) + (1.0 - lam) * e1
            j0 = wp.clamp(int(wp.floor(pj)), 0, sp.nj - 2)
            fy = wp.clamp(pj - float(j0), 0.0, 1.0)
            run = run_bounds(runs, k, j0, 1.0, sp.nj)
            if run[0] > run[1]:
                continue
            cols = perspective_pixels(lam, bu0, off, ni, urange[k, 0], urange[k, 1], run)
            if cols[0] > cols[1]:
                continue
            if filled_hi < filled_lo:
                fill_columns(columns, base, cols[0], cols[1], lam, bu0, off, ni, e0, s0)
                filled_lo = cols[0]
                filled_hi = cols[1]
            else:
                if cols[0] < filled_lo:
                    fill_columns(columns, base, cols[0], filled_lo - 1, lam, bu0, off, ni, e0, s0)
                    filled_lo = cols[0]
                if cols[1] > filled_hi:
                    fill_columns(columns, base, filled_hi + 1, cols[1], lam, bu0, off, ni, e0, s0)
                    filled_hi = cols[1]
            dj = (pj - e1) * sp.spacing[1]
            djj = dj * dj
            gy = 1.0 - fy
            pix = v * sp.width
            r = k * sp.nj + j0
            row0 = row_base[wp.max(r, 0)]  # the compact stack's voxel rows j0 and j0 + 1 (shearwarp_stack)
            # row j0 + 1's texel at column i0 is q + drow; drow >= 0 for two stored rows
            # (shearwarp_stack.row_spans), and the clamp, which changes nothing, tells the compiler
            drow = wp.max(row_base[wp.max(r + 1, 0)] - row0, 0)
            count = int(0)
            u_scalar = cols[0]
            if use_table != 0:
                # four pixels at a time in SIMD lanes (composite_four, the same bits); the rest scalar
                fours = (cols[1] - cols[0] + 1) // 4
                for b in range(fours):
                    u4 = cols[0] + 4 * b
                    done = composite_four(inter, wp.max(pix + u4, 0), columns, wp.max(base + u4, 0), classified,
                                          row0, drow, djj, dkk, adk, s2, half, gy, fy, table, inv_h, last,
                                          absorption, term)
                    count += done[0]
                    row_opaque += done[1]
                u_scalar = cols[0] + 4 * fours
            cached = int(-2)  # as in pre_row_perspective: the right texels of the previous sample
            c0 = wp.vec4(0.0, 0.0, 0.0, 0.0)
            c1 = wp.vec4(0.0, 0.0, 0.0, 0.0)
            for u in range(u_scalar, cols[1] + 1):
                p = wp.max(pix + u, 0)  # max(., 0): lets the compiler drop Warp's negative-index wrap
                acc = inter[p]
                if acc[3] >= term:
                    continue
                col = columns[wp.max(base + u, 0)]
                # World length of this ray between two slice planes: spacing_k / |cos| (before the
                # texels: it does not depend on them)
                seg = wp.sqrt(col[3] + djj + dkk) / adk * s2
                if half:
                    seg = 0.5 * seg
                if seg < 0.0:
                    continue  # never (seg >= 0): keeps the compiler from moving seg behind the texels
                i0 = int(col[0])
                q = wp.max(row0 + i0, 0)
                q1 = q + drow  # >= 0: the compiler drops the index wrap (a wp.max here cost 1-2 %)
                count += 1
                a0 = c0
                a1 = c1
                if i0 != cached:
                    a0 = classified[q]
                    a1 = classified[q1]
                c0 = classified[q + 1]
                c1 = classified[q1 + 1]
                cached = i0 + 1
                # bilinear_vec4_texels with the weights 1 - fx, fx, 1 - fy, fy (wp.lerp's products)
                cls = (a0 * col[1] + c0 * col[2]) * gy + (a1 * col[1] + c1 * col[2]) * fy
                if cls[3] <= 0.0:
                    continue
                if use_table != 0:
                    acc = composite_table_pairs(acc, cls, seg, table, inv_h, last, absorption)
                else:
                    acc = composite_model(acc, wp.vec3(cls[0], cls[1], cls[2]) / cls[3], opacity(cls[3] * seg),
                                          model, 1)
                inter[p] = acc
                if acc[3] >= term:
                    row_opaque += 1
            samples[v] = samples[v] + count
            opaque[v] = row_opaque


@wp.kernel
def composite_tiles_kernel(classified: wp.array(dtype=wp.vec4), row_base: wp.array(dtype=int), sp: ShearWarpParams,
                           urange: wp.array2d(dtype=int),
                           vrange: wp.array2d(dtype=int), runs: wp.array3d(dtype=int), table: wp.array(dtype=wp.vec2),
                           inv_h: float, use_table: int, rows: int, tile_offset: int, inter: wp.array(dtype=wp.vec4),
                           samples: wp.array(dtype=int), opaque: wp.array(dtype=int),
                           columns: wp.array(dtype=wp.vec4)):
    """The perspective pre-classified composite in tiles of ``rows`` base-plane rows: one thread per
    tile (rows ``[t rows, (t + 1) rows)``), composited slice by slice, bit for bit
    ``composite_kernel``'s pixels.

    Parameters
    ----------
    classified, row_base
        As for ``tile_perspective``.
    sp : ShearWarpParams
        The per-render settings and geometry (``sp.perspective`` set).
    urange, vrange, runs
        As for ``composite_kernel``.
    table, inv_h, use_table
        As for ``composite_pre_kernel``.
    rows : int
        Base-plane rows per tile.
    tile_offset : int
        The launch's first tile.
    inter : wp.array(dtype=wp.vec4)
        ``Hb Wb`` base-plane premultiplied pixels, flat ``v Wb + u`` (written).
    samples : wp.array(dtype=int)
        ``(Hb,)`` slice samples taken per row.
    opaque : wp.array(dtype=int)
        ``(Hb,)`` scratch: per row the pixels at the termination threshold.
    columns : wp.array(dtype=wp.vec4)
        ``tiles Wb`` scratch: per tile a slice's per-column terms (``fill_columns``).
    """
    t = wp.tid() + tile_offset
    v_lo = t * rows
    v_hi = wp.min(v_lo + rows, sp.height)
    for p in range(v_lo * sp.width, v_hi * sp.width):
        inter[p] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    tile_perspective(classified, row_base, sp, urange, vrange, runs, table, inv_h, use_table, v_lo, v_hi, inter,
                     samples, opaque, columns, t * sp.width)


#: Base-plane rows per tile of ``composite_tiles_kernel``: the tile's part of the base plane (about
#: 80 KiB at 16 rows of 300 pixels) stays in the core's cache while the slices stream past it; on
#: the bench scene (base plane 340 rows) 8 to 64 rows measured alike, 16 to 32 best. 0: perspective
#: frames take ``composite_pre_kernel`` (the row order; the same pixels).
TILE_ROWS = 16


_pairs = {}


def table_pairs(wp, table, device):
    """The opacity-weight table as ``(G_i, G_{i+1} - G_i)`` pairs (``composite_table_pairs``), cached
    per table (the tables themselves are cached for good by ``shearwarp._weight_table``).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    table : wp.array(dtype=float)
        The nodes ``G_i``.
    device : str
        The Warp device.
    """
    key = id(table)
    if key not in _pairs:
        nodes = table.numpy().astype(np.float32)
        diff = np.append(nodes[1:] - nodes[:-1], np.float32(0.0))  # float32, as the kernel subtracts
        _pairs[key] = (table, wp.array(np.stack([nodes, diff], axis=1), dtype=wp.vec2, device=device))
    return _pairs[key][1]


def composite_tiles(wp, parallel, classified, row_base, sp, urange, vrange, runs, table, inv_h, use_table, inter,
                    samples, device, threads):
    """Launch ``composite_tiles_kernel`` over the base plane: one tile per launch from the thread
    pool when ``threads > 1`` (the tiles differ in cost: the pool hands the next tile to the first
    free thread), one launch of every tile otherwise.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    parallel : module
        ``warpvol._parallel``.
    classified, row_base, sp, urange, vrange, runs, table, inv_h, use_table
        The kernel's inputs (the compact stack and its rows).
    inter : wp.array(dtype=wp.vec4)
        The flat base plane (written).
    samples : wp.array(dtype=int)
        Samples per row (written).
    device : str
        ``"cpu"``.
    threads : int
        CPU threads.

    Returns
    -------
    int
        The launches made.
    """
    tiles = -(-sp.height // TILE_ROWS)
    pairs = table_pairs(wp, table, device)
    opaque = wp.empty(sp.height, dtype=int, device=device)
    columns = wp.empty(tiles * sp.width, dtype=wp.vec4, device=device)
    return parallel.launch_tiles(
        wp, composite_tiles_kernel, tiles,
        lambda off: [classified, row_base, sp, urange, vrange, runs, pairs, inv_h, use_table, TILE_ROWS, off, inter,
                     samples, opaque, columns],
        device=device, threads=threads, tile=1 if threads > 1 else tiles)
