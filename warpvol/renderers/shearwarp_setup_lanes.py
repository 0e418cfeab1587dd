"""Shear-warp set-up's native loops in SIMD lanes (``wp.func_native``), for ``shearwarp_setup_kernel``.

- :func:`classify_four`: ``classify_blocks_kernel``'s table classification of four permuted rows a
  step, one row per lane (principal axis y; bit for bit the scalar loop; no branch per lane, the
  end values and 0 read from the table's guard cells), with :func:`lowest_bit` walking the voxels
  it hands back (those in table cells marked exact);
- :func:`classify_run`: ``classify_runs_kernel``'s table classification of one permuted row (axes x
  and z), four neighbouring columns a step with :func:`classify_four`'s lanes;
- :func:`span_plane_row`: ``span_rows_kernel``'s test of one x row of the volume, a loop clang
  vectorises.

Each lane makes the scalar code's IEEE float32 operations in the same order, one a statement (the
module's object holds no fused multiply-add); compiled for CUDA (``__CUDA_ARCH__``) each body is
the scalar loop. Moved out of ``shearwarp_setup_kernel`` (which re-exports them) to keep one module
per concept within the layout's size limit; the kernels that call them compile them in their own
module as before.
"""

import warp as wp

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


#: The CUDA branches' scalar voxel (``classify_four``, ``classify_run``): column ``i`` of source voxel ``s``
#: classified as ``classify_source_voxel`` does from the table, stored and counted; a voxel of an exact
#: cell sets its bit in ``EXACT_BIT`` (the caller's mask word) instead.
_SCALAR_TABLE_VOXEL = r"""
    wp::vec4 value(0.0f);
    bool store = reuse == 0;
    if (has_invalid == 0 || mask.data[s] != 0) {
        const float x = field.data[s];
        if (x > zero_lo && x < zero_hi) {
            store = true;
            if (x <= tab_lo) {
                value = ends.data[0];
            } else if (x >= tab_hi) {
                value = ends.data[1];
            } else {
                float t = x - tab_lo;
                t = t * inv_h;
                int ci = static_cast<int>(t);
                ci = ci < tab_last ? ci : tab_last;
                ci = ci > 0 ? ci : 0;
                const wp::vec4 lower = cells.data[2 * ci];
                if (lower[3] < 0.0f) {
                    EXACT_BIT |= 1 << (i - i0);
                    continue;
                }
                const wp::vec4 diff = cells.data[2 * ci + 1];
                const float f = t - static_cast<float>(ci);
                for (int ch = 0; ch < 4; ++ch) {
                    const float m = f * diff[ch];
                    value[ch] = lower[ch] + m;
                }
            }
        } else if (x > skip_lo && x < skip_hi) {
            store = true;
        }
    }
    if (store)
        out.data[o + i] = value;
    if (value[3] > 0.0f) {
        lo = i < lo ? i : lo;
        hi = i > hi ? i : hi;
    }
"""

#: What :data:`_LANE_TABLE_VALUES` reads, declared once (CPU branches; the v4f / v4i typedefs before it).
_LANE_TABLE_CONSTANTS = r"""
const v4i keep = {-(reuse == 0), -(reuse == 0), -(reuse == 0), -(reuse == 0)};  // reuse = 0: every 0 stored
const v4f LO = {tab_lo, tab_lo, tab_lo, tab_lo};
const v4i LAST = {tab_last, tab_last, tab_last, tab_last};
const v4i ONE = {1, 1, 1, 1};
const v4i G_BELOW = LAST + 1;  // the guard cells after the last: ends[0], ends[1], 0
const v4i G_ABOVE = LAST + 2;
const v4i G_ZERO = LAST + 3;
const v4f NEG0 = {-0.0f, -0.0f, -0.0f, -0.0f};
const float* v = field.data;
const unsigned char* m = mask.data;
const wp::vec4* cl = cells.data;
"""

#: The lanes' shared step (``classify_four``, ``classify_run``): four voxels ``x`` of the mask ``span``
#: (``valid`` after the validity test) tested as ``classify_source_voxel`` does, then their table values
#: without a branch per lane (``value0`` .. ``value3``, the guard cells at ``f = -0`` where a lane is not
#: inside the table) and the masks ``put`` (stored if not exact), ``exact`` and ``seen`` (``kappa > 0``).
_LANE_TABLE_VALUES = r"""
    // classify_source_voxel's tests as lane masks (NaN fails every comparison, as there)
    const v4i inz = valid & (x > zero_lo) & (x < zero_hi);
    const v4i zero = span & ~inz & (keep | (valid & (x > skip_lo) & (x < skip_hi)));  // a 0 that is stored
    const v4i put = inz | zero;
    if (!(put[0] | put[1] | put[2] | put[3]))
        continue;
    // table_extinction's index and fraction: t = (x - lo) / h, i = max(min(int(t), last), 0), f = t - i
    const v4i below = x <= tab_lo;
    const v4i above = x >= tab_hi;
    const v4i mid = inz & ~below & ~above;
    const v4f xs = (v4f)(((v4i)x & mid) | ((v4i)LO & ~mid));  // lo where unused: a valid index, no overflow
    v4f t = xs - tab_lo;
    t = t * inv_h;
    v4i ci = __builtin_convertvector(t, v4i);
    const v4i under = ci < LAST;
    ci = (ci & under) | (LAST & ~under);
    ci = ci & (ci > 0);
    const v4f Fm = t - __builtin_convertvector(ci, v4f);
    // the other lanes read the table's guard cells (v, 0) at f = -0 (v + -0 * 0 is v, bit for bit):
    // the end values below / above, 0 outside the zero bounds or invalid; no branch per lane
    const v4i guard = (((G_BELOW & below) | (G_ABOVE & ~below)) & inz) | (G_ZERO & ~inz);
    ci = (ci & mid) | (guard & ~mid);
    const v4f F = (v4f)(((v4i)Fm & mid) | ((v4i)NEG0 & ~mid));
    v4f lower0, lower1, lower2, lower3, diff0, diff1, diff2, diff3;
    __builtin_memcpy(&lower0, cl + 2 * ci[0], 16);
    __builtin_memcpy(&lower1, cl + 2 * ci[1], 16);
    __builtin_memcpy(&lower2, cl + 2 * ci[2], 16);
    __builtin_memcpy(&lower3, cl + 2 * ci[3], 16);
    __builtin_memcpy(&diff0, cl + 2 * ci[0] + 1, 16);
    __builtin_memcpy(&diff1, cl + 2 * ci[1] + 1, 16);
    __builtin_memcpy(&diff2, cl + 2 * ci[2] + 1, 16);
    __builtin_memcpy(&diff3, cl + 2 * ci[3] + 1, 16);
    const v4f F0 = {F[0], F[0], F[0], F[0]};
    const v4f F1 = {F[1], F[1], F[1], F[1]};
    const v4f F2 = {F[2], F[2], F[2], F[2]};
    const v4f F3 = {F[3], F[3], F[3], F[3]};
    const v4f prod0 = F0 * diff0;  // channels in lanes: v_i + f (v_{i+1} - v_i)
    const v4f prod1 = F1 * diff1;
    const v4f prod2 = F2 * diff2;
    const v4f prod3 = F3 * diff3;
    const v4f value0 = lower0 + prod0;
    const v4f value1 = lower1 + prod1;
    const v4f value2 = lower2 + prod2;
    const v4f value3 = lower3 + prod3;
    // kappa of the four voxels, one a lane: < 0 only in an exact cell (its node's kappa -1, its
    // difference stored as 0): left to the caller, unstored
    const v4f k01 = __builtin_shufflevector(value0, value1, 3, 7, 3, 7);
    const v4f k23 = __builtin_shufflevector(value2, value3, 3, 7, 3, 7);
    const v4f kappa = __builtin_shufflevector(k01, k23, 0, 1, 4, 5);
    const v4i exact = mid & (kappa < 0.0f);
    const v4i seen = kappa > 0.0f;
"""

#: ``classify_four``'s body: four rows' voxels at one column per SIMD step (CPU), the scalar loop on CUDA.
_CLASSIFY_FOUR = r"""
#if defined(__CUDA_ARCH__)
// A GPU thread: the scalar loop of classify_blocks_kernel per row, its operations one by one
int pend[4] = {0, 0, 0, 0};
for (int l = 0; l < 4; ++l) {
    const int rr = r + l * step;
    const int a = i0 > span_lo.data[rr] ? i0 : span_lo.data[rr];
    const int b = span_hi.data[rr] + 1 < i1 ? span_hi.data[rr] + 1 : i1;
    const int o = base.data[rr];
    int lo = first.data[rr];
    int hi = last.data[rr];
    for (int i = a; i < b; ++i) {
        const int s = n + i * stride + l;
""" + _SCALAR_TABLE_VOXEL.replace("EXACT_BIT", "pend[l]") + r"""
    }
    first.data[rr] = lo;
    last.data[rr] = hi;
}
return wp::vec4i(pend[0], pend[1], pend[2], pend[3]);
#else
typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));
int a[4], b[4], o[4], lo[4], hi[4];
int ia = i1;
int ib = i0;
for (int l = 0; l < 4; ++l) {
    const int rr = r + l * step;
    a[l] = i0 > span_lo.data[rr] ? i0 : span_lo.data[rr];
    b[l] = span_hi.data[rr] + 1 < i1 ? span_hi.data[rr] + 1 : i1;
    o[l] = base.data[rr];
    lo[l] = first.data[rr];
    hi[l] = last.data[rr];
    if (a[l] < b[l]) {
        ia = a[l] < ia ? a[l] : ia;
        ib = b[l] > ib ? b[l] : ib;
    }
}
const v4i A = {a[0], a[1], a[2], a[3]};
const v4i B = {b[0], b[1], b[2], b[3]};
""" + _LANE_TABLE_CONSTANTS + r"""const v4i ZERO_I = {0, 0, 0, 0};
wp::vec4* dst0 = out.data + o[0];
wp::vec4* dst1 = out.data + o[1];
wp::vec4* dst2 = out.data + o[2];
wp::vec4* dst3 = out.data + o[3];
v4i LOW = {lo[0], lo[1], lo[2], lo[3]};
v4i HIGH = {hi[0], hi[1], hi[2], hi[3]};
v4i PEND = ZERO_I;
for (int i = ia; i < ib; ++i) {
    const int s = n + i * stride;
    v4f x;
    __builtin_memcpy(&x, v + s, 16);  // the four rows' voxels: neighbours in x
    const v4i span = (A <= i) & (B > i);
    v4i valid = span;
    if (has_invalid != 0) {
        const v4i mv = {m[s], m[s + 1], m[s + 2], m[s + 3]};
        valid = valid & (mv != 0);
    }
""" + _LANE_TABLE_VALUES + r"""
    const v4i I = {i, i, i, i};
    HIGH = (HIGH & ~seen) | (I & seen);  // the columns come in increasing order
    const v4i cand = (I & seen) | (LOW & ~seen);
    const v4i less = cand < LOW;
    LOW = (LOW & ~less) | (cand & less);
    const v4i store = put & ~exact;
    if (exact[0] | exact[1] | exact[2] | exact[3])
        PEND = PEND | ((exact & ONE) << (i - i0));
    if (store[0] & store[1] & store[2] & store[3]) {
        __builtin_memcpy(dst0 + i, &value0, 16);
        __builtin_memcpy(dst1 + i, &value1, 16);
        __builtin_memcpy(dst2 + i, &value2, 16);
        __builtin_memcpy(dst3 + i, &value3, 16);
        continue;
    }
    if (store[0])
        __builtin_memcpy(dst0 + i, &value0, 16);
    if (store[1])
        __builtin_memcpy(dst1 + i, &value1, 16);
    if (store[2])
        __builtin_memcpy(dst2 + i, &value2, 16);
    if (store[3])
        __builtin_memcpy(dst3 + i, &value3, 16);
}
for (int l = 0; l < 4; ++l) {
    first.data[r + l * step] = LOW[l];
    last.data[r + l * step] = HIGH[l];
}
return wp::vec4i(PEND[0], PEND[1], PEND[2], PEND[3]);
#endif
"""


@wp.func_native(_CLASSIFY_FOUR)
def classify_four(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), has_invalid: int, n: int,
                  stride: int, i0: int, i1: int, r: int, step: int, span_lo: wp.array(dtype=int),
                  span_hi: wp.array(dtype=int), base: wp.array(dtype=int), out: wp.array(dtype=wp.vec4),
                  first: wp.array(dtype=int), last: wp.array(dtype=int), cells: wp.array(dtype=wp.vec4),
                  ends: wp.array(dtype=wp.vec4), tab_lo: float, tab_hi: float, inv_h: float, tab_last: int,
                  zero_lo: float, zero_hi: float, skip_lo: float, skip_hi: float, reuse: int) -> wp.vec4i:
    """Columns ``[i0, i1)`` (at most 16) of four permuted rows ``r + l step`` (``l = 0 .. 3``) whose
    source voxels at column ``i`` are ``n + i stride + l`` (neighbours in x), classified from the
    table as ``classify_blocks_kernel``'s scalar loop does, bit for bit, one row per SIMD lane on
    the CPU (a 16-byte load of the four voxels a column; compiled for CUDA the scalar loop).

    Per row only the span's columns ``[span_lo, span_hi]`` are visited. ``classify_source_voxel``'s
    tests are lane masks: an invalid voxel (``mask``, read when ``has_invalid``) or one outside
    ``zero_lo < x < zero_hi`` (NaN included) is 0, stored when ``reuse = 0`` or ``skip_lo < x <
    skip_hi``; a voxel inside is ``table_extinction``'s value: the end values at ``x <= tab_lo`` /
    ``x >= tab_hi``, else ``t = (x - lo) inv_h``, ``i = max(min(int(t), last), 0)``, ``f = t - i``
    and ``v_i + f dv_i`` (each lane the scalar code's float32 operations in the same order, one a
    statement: nothing contracted into a multiply-add), stored at ``out[base[r] + i]``, and
    ``first[r]`` / ``last[r]`` take the smallest / largest column with ``kappa > 0``. A voxel of an
    exact cell (``v_i``'s ``kappa < 0``) is neither stored nor counted: its bit ``i - i0`` is set in
    the result's component ``l`` for the caller's exact classification (``lowest_bit``).

    On the CPU the lanes have no branch each (session 16): every lane reads a table cell, its own
    (the clamped index) where the voxel is inside the table, else one of the three guard cells that
    ``extinction_table.params`` appends after cell ``last``, ``(ends[0], 0)``, ``(ends[1], 0)``,
    ``(0, 0)``, at ``f = -0``: ``(-0) 0 = -0`` and ``v + (-0)`` is ``v`` bit for bit (``v = -0`` too),
    so the end values and the 0 outside the zero bounds come out of the same two loads, one
    multiply and one add as an interpolated voxel. An exact cell's stored difference is 0, so its
    lane's ``kappa`` is its node's -1: the lanes hand back a voxel whose interpolated ``kappa < 0``
    (only those; ``classify_scalar_voxel`` classifies exactly whatever the table gives a negative
    ``kappa``), and one test stores all four voxels where all are stored.

    Parameters
    ----------
    field, mask, has_invalid
        As for ``classify_rows_kernel``.
    n : int
        The flat source index of row ``r``'s column 0.
    stride : int
        The flat source distance of one column ``i'``.
    i0, i1 : int
        The chunk's columns, ``i1 - i0 <= 16``.
    r, step : int
        The first row ``k' nj' + j'`` and the distance of the next.
    span_lo, span_hi, base, out, first, last
        As for ``classify_blocks_kernel`` (``first``, ``last`` updated).
    cells, ends, tab_lo, tab_hi, inv_h, tab_last
        The ``ExtinctionTable``'s fields (``use = 1``; ``cells`` with its guard cells, read on the CPU).
    zero_lo, zero_hi, skip_lo, skip_hi, reuse
        As for ``classify_rows_kernel``.
    """
    ...


#: ``classify_run``'s body: four neighbouring columns of one row per SIMD step (CPU), the scalar loop on CUDA.
_CLASSIFY_RUN = r"""
int pend = 0;
#if defined(__CUDA_ARCH__)
for (int i = i0; i < i1; ++i) {
    const int s = n + i * stride;
""" + _SCALAR_TABLE_VOXEL.replace("EXACT_BIT", "pend") + r"""
}
#else
typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));
""" + _LANE_TABLE_CONSTANTS + r"""const v4i LANE = {0, 1, 2, 3};
wp::vec4* dst = out.data + o;
v4i LOW = {lo, lo, lo, lo};
v4i HIGH = {hi, hi, hi, hi};
v4i PEND = ONE - ONE;
for (int i = i0; i < i1; i += 4) {
    const v4i col = i + LANE;
    const v4i span = col < i1;
    v4f x = {0.0f, 0.0f, 0.0f, 0.0f};
    v4i valid = span;
    const int s = n + i * stride;
    if (i + 4 <= i1) {
        if (stride == 1) {
            __builtin_memcpy(&x, v + s, 16);  // four neighbours of the row in x
        } else {
            const v4f g = {v[s], v[s + stride], v[s + 2 * stride], v[s + 3 * stride]};
            x = g;
        }
        if (has_invalid != 0) {
            const v4i mv = {m[s], m[s + stride], m[s + 2 * stride], m[s + 3 * stride]};
            valid = valid & (mv != 0);
        }
    } else {  // the chunk's last columns: lanes past i1 read nothing
        for (int l = 0; l < 4; ++l) {
            if (i + l < i1) {
                x[l] = v[s + l * stride];
                if (has_invalid != 0 && m[s + l * stride] == 0)
                    valid[l] = 0;
            }
        }
    }
""" + _LANE_TABLE_VALUES + r"""
    HIGH = (HIGH & ~seen) | (col & seen);  // the lanes' columns come in increasing order
    const v4i cand = (col & seen) | (LOW & ~seen);
    const v4i less = cand < LOW;
    LOW = (LOW & ~less) | (cand & less);
    const v4i store = put & ~exact;
    if (exact[0] | exact[1] | exact[2] | exact[3])
        PEND = PEND | ((exact & ONE) << (col - i0));
    if (store[0])
        __builtin_memcpy(dst + i, &value0, 16);
    if (store[1])
        __builtin_memcpy(dst + i + 1, &value1, 16);
    if (store[2])
        __builtin_memcpy(dst + i + 2, &value2, 16);
    if (store[3])
        __builtin_memcpy(dst + i + 3, &value3, 16);
}
for (int l = 0; l < 4; ++l) {
    lo = LOW[l] < lo ? LOW[l] : lo;
    hi = HIGH[l] > hi ? HIGH[l] : hi;
    pend |= PEND[l];
}
#endif
return wp::vec3i(pend, lo, hi);
"""


@wp.func_native(_CLASSIFY_RUN)
def classify_run(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), has_invalid: int, n: int,
                 stride: int, i0: int, i1: int, o: int, out: wp.array(dtype=wp.vec4), lo: int, hi: int,
                 cells: wp.array(dtype=wp.vec4), ends: wp.array(dtype=wp.vec4), tab_lo: float, tab_hi: float,
                 inv_h: float, tab_last: int, zero_lo: float, zero_hi: float, skip_lo: float, skip_hi: float,
                 reuse: int) -> wp.vec3i:
    """Columns ``[i0, i1)`` (at most 16) of one permuted row whose source voxel at column ``i`` is
    ``n + i stride``, classified from the table as ``classify_rows_kernel``'s scalar loop does, bit for
    bit, four neighbouring columns per SIMD step on the CPU (``classify_four``'s lanes, a 16-byte
    load where ``stride = 1``; compiled for CUDA the scalar loop).

    Each stored voxel goes to ``out[o + i]``; the result is ``(pend, lo', hi')``: bit ``i - i0`` of
    ``pend`` set for a voxel of an exact cell (neither stored nor counted, for the caller's exact
    classification), ``lo'`` / ``hi'`` the smallest / largest of ``lo`` / ``hi`` and the columns with
    ``kappa > 0``.

    Parameters
    ----------
    field, mask, has_invalid
        As for ``classify_rows_kernel``.
    n : int
        The flat source index of the row's column 0.
    stride : int
        The flat source distance of one column.
    i0, i1 : int
        The columns, ``i1 - i0 <= 16``.
    o : int
        The row's base in ``out`` (its column 0).
    out : wp.array(dtype=wp.vec4)
        The compact stack.
    lo, hi : int
        The row's first and last column with ``kappa > 0`` so far.
    cells, ends, tab_lo, tab_hi, inv_h, tab_last
        The ``ExtinctionTable``'s fields (``use = 1``; ``cells`` with its guard cells).
    zero_lo, zero_hi, skip_lo, skip_hi, reuse
        As for ``classify_rows_kernel``.
    """
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
return __ffs(word) - 1;
#else
return __builtin_ctz(static_cast<unsigned int>(word));
#endif
""")
def lowest_bit(word: int) -> int:
    """The index of the lowest set bit of ``word`` (nonzero).

    Parameters
    ----------
    word : int
        A nonzero bit mask.
    """
    ...


#: ``span_plane_row``'s body: one loop per case (validity read or not) that clang vectorizes (the
#: selects and min/max have no branches): 512^3 on one thread in 0.12-0.20 s (about the time to
#: stream the volume once) against 0.31 s for the same test in Warp's code (2.3 ns a voxel).
#: Session 16: the row case as min / max with ``i`` or its "none" value (the selects were
#: compiled to AVX masked loads and stores, slow on this CPU) and, for axis y, the row two z
#: planes on prefetched: 0.13-0.15 s -> 0.07 s (axis y, one thread, in place).
_SPAN_PLANE_ROW = r"""
const float* v = (const float*)field.data + n;
const unsigned char* m = (const unsigned char*)mask.data + n;
int* f = (int*)first.data + r;
int* l = (int*)last.data + r;
#if !defined(__CUDA_ARCH__)
if (ahead != 0) {  // the row read next, a plane on: its lines requested while this one is tested
    for (int x = 0; x < count; x += 16)
        __builtin_prefetch(v + ahead + x);
}
#endif
if (rows != 0) {  // voxel x is row r + x at column i: F = min(F, i), L = i where it may be visible
    if (has_invalid != 0) {
        for (int x = 0; x < count; ++x) {
            const int on = -static_cast<int>((m[x] != 0) & (v[x] > zero_lo) & (v[x] < zero_hi));
            const int fi = i | (~on & 0x7fffffff);  // i where it passes, else INT_MAX: min leaves F
            const int li = i | ~on;  // i, else -1: max leaves L (columns come in increasing order)
            f[x] = f[x] < fi ? f[x] : fi;
            l[x] = l[x] > li ? l[x] : li;
        }
    } else {
        for (int x = 0; x < count; ++x) {
            const int on = -static_cast<int>((v[x] > zero_lo) & (v[x] < zero_hi));
            const int fi = i | (~on & 0x7fffffff);  // i where it passes, else INT_MAX: min leaves F
            const int li = i | ~on;  // i, else -1: max leaves L (columns come in increasing order)
            f[x] = f[x] < fi ? f[x] : fi;
            l[x] = l[x] > li ? l[x] : li;
        }
    }
} else {  // the voxels are row r's columns 0 .. count - 1
    int lo = ni;
    int hi = -1;
    if (has_invalid != 0) {
        for (int x = 0; x < count; ++x) {
            const bool in = (m[x] != 0) & (v[x] > zero_lo) & (v[x] < zero_hi);
            lo = (in & (x < lo)) ? x : lo;
            hi = in ? x : hi;
        }
    } else {
        for (int x = 0; x < count; ++x) {
            const bool in = (v[x] > zero_lo) & (v[x] < zero_hi);
            lo = (in & (x < lo)) ? x : lo;
            hi = in ? x : hi;
        }
    }
    f[0] = lo;
    l[0] = hi;
}
"""


@wp.func_native(_SPAN_PLANE_ROW)
def span_plane_row(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), has_invalid: int, n: int,
                   count: int, zero_lo: float, zero_hi: float, rows: int, i: int, ni: int,
                   first: wp.array(dtype=int), last: wp.array(dtype=int), r: int, ahead: int):
    """The ``count`` source voxels from flat index ``n`` (one x row of the volume) tested as
    ``span_rows_kernel`` describes: valid (``mask``, read when ``has_invalid``) and ``zero_lo < x <
    zero_hi`` (NaN fails). ``rows = 1``: voxel ``x`` belongs to permuted row ``r + x`` at column
    ``i``: ``first[r + x] = min(first[r + x], i)`` and ``last[r + x] = i`` where it passes (columns
    visited in increasing order); ``rows = 0``: the voxels are row ``r``'s columns, whose first and
    last passing column (``ni`` and -1: none) are written to ``first[r]``, ``last[r]``.

    Parameters
    ----------
    field, mask : wp.array
        The flat source volume and its validity (``classify_rows_kernel``'s).
    has_invalid : int
        1: read ``mask``.
    n : int
        The flat index of the first voxel.
    count : int
        Voxels tested (an x row).
    zero_lo, zero_hi : float
        The TF's zero bounds: a voxel passes where ``zero_lo < x < zero_hi``.
    rows : int
        1: voxel ``x`` is a column of row ``r + x``; 0: the voxels are row ``r``'s columns.
    i : int
        The column (``rows = 1``).
    ni : int
        Columns per row (the "none" value of ``first``).
    first, last : wp.array(dtype=int)
        Per permuted row the first and last passing column (updated).
    r : int
        The first (or only) permuted row written.
    ahead : int
        Nonzero: the flat distance from ``n`` of a row read later, prefetched here (CPU).
    """
    ...
