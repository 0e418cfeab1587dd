"""Shear-warp set-up kernels: the per-(volume, TF, principal axis) slice stacks and their visible runs.

Lacroute & Levoy (SIGGRAPH 1994) classify the volume once and keep it in the order of the principal
axis with its transparent runs marked. These kernels build that state straight from the volume in
its own ``(z, y, x)`` order, one thread per voxel row ``(k', j')`` of the permuted stack, so that no
permuted copy is made in numpy and only the stack the view needs is built:

- ``span_rows_kernel``: per voxel row the first and last column whose voxel is valid and inside
  the TF's zero bounds, the compact stack's spans (``shearwarp_stack.row_spans``);
- ``classify_rows_kernel`` (``classify_blocks_kernel`` for principal axis y, whose rows run along z:
  blocks of 64 rows that are neighbours in x, so that each step reads 4 whole cache lines (256
  bytes) that serve 64 rows; for principal axis x, where a row's voxels lie only ``nx`` apart, blocks were
  slower than rows): the pre-classified stack ``(kappa c, kappa)[k', j', i']`` and per voxel
  row the first and last column with ``kappa > 0`` (a bilinear or nearest sample of a cell whose four
  voxels all have ``kappa = 0`` is exactly 0 and composites to nothing, so cell runs built from these
  columns skip only samples that change nothing);
- ``classify_runs_kernel``: ``classify_rows_kernel``'s table path for principal axes x and z, four
  columns of a row per SIMD step (``classify_run``);
- ``permute_rows_kernel``: the scalar field (and its 0/1 validity) in ``[k', j', i']`` order, for
  post-classification and the projections;
- ``scalar_runs_kernel``: per 2x2 cell row the first and last cell whose scalar range meets the set
  where the piecewise-linear TF opacity is positive (given as sorted disjoint intervals, compared in
  float64: exact), or that holds a valid voxel.

Every thread writes only its own row, so the stacks are bit-identical for any tiling. With a
classification table (``ExtinctionTable``, ``tf_table_tolerance``) a voxel's value is
``table_extinction``'s interpolation, within the table's stated bound, or, in a cell marked exact,
the exact classification (``classify_scalar_voxel``).

Cost (session 10, 256^3, one thread, thread CPU time on the shared machine): a voxel takes 58-74 ns
into a fresh stack and 40-56 ns rewriting one in place; the same loop storing the raw scalar takes
27 ns in place, so the exact classification (bucket search, interpolation, logarithm) is about
20-25 ns and the fresh pages 10-20 ns. The value itself cannot come exactly from a table with
interpolation (``kappa = -ln(1 - a(s)) / u`` is not piecewise linear in ``s``); flat indexing,
per-branch stores and dropping the positive-set test gave no gain (``docs/conventions.md``).
Session 11 (thread CPU time, fresh stacks, the same process alternating; load 3-10): the bounded
classification table (``extinction_table.py``) and the stack in huge pages (``shearwarp._stack``)
took a voxel at 256^3 on one thread from 69 ns (59-76) to 44 ns (35-50); blocks of 64 rows instead
of 16 took 512^3 on two threads from 48-57 to 35-45 ns (``docs/conventions.md``).
Session 12: chunks of 16 voxels along ``i'`` per row in the blocks kernel, the zero bounds, the
stored table differences and the unstored 0 voxels (``reuse``, into a zeroed or an earlier stack)
took a TF change at 256^3 on two threads from 0.28-0.40 s of set-up to 0.20-0.27 s.
Session 13: ``classify_blocks_kernel`` on flat arrays with running offsets took the in-place
classification at 512^3 on one thread to 0.71-0.93 of its CPU time (6 alternating runs).
Session 14: indices clamped at 0 (``wp.max(n, 0)``: no negative-index wrap) took it to 0.95
(0.90-1.03, 9 alternating runs); what a first frame's classification costs is in ``docs/conventions.md``.
Session 15: the stack is compact (``shearwarp_stack.py``): ``span_rows_kernel`` first finds each row's
columns that may be visible (a vectorised native loop, ``span_plane_row``), and the classification
kernels visit and store each row's span only (``span_lo``, ``span_hi``, ``base``).
Session 15: on the table path ``classify_blocks_kernel`` classifies four rows a step in SIMD lanes
(``classify_four``, bit for bit; exact cells handed back): the axis-y classification at 512^3 on one
thread 0.88 of its CPU time (``docs/conventions.md``).
Session 16: ``classify_four``'s lanes without branches (the table's guard cells) and the span pass
without AVX masked stores: the axis-y classification at 512^3 on one thread about 0.76 of its CPU
time, the span pass about 0.5 (``docs/conventions.md``).
Session 16: ``classify_runs_kernel`` (axes x and z on the table path) classifies four neighbouring
columns of a row a SIMD step (``classify_run``): their classification about 0.6 of its CPU time.
"""

import warp as wp

from ..kernels.classification import TFParams, classify_extinction_voxel
from .shearwarp_setup_lanes import (  # noqa: F401 - native lane loops
    classify_four, classify_run, lowest_bit, span_plane_row)

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def source_index(c: int, k: int, j: int, i: int) -> wp.vec3i:
    """Volume index ``(z, y, x)`` of permuted voxel ``[k', j', i']`` for principal axis ``c``.

    ``k'`` runs along world axis ``c``, ``i'`` along ``c + 1`` and ``j'`` along ``c + 2`` (mod 3);
    the volume's array axes are world ``(z, y, x)``.

    Parameters
    ----------
    c : int
        The principal axis, 0, 1 or 2 for world x, y, z.
    k, j, i : int
        The permuted index ``[k', j', i']``.
    """
    if c == 0:
        return wp.vec3i(j, i, k)  # x = k', y = i', z = j'
    if c == 1:
        return wp.vec3i(i, k, j)  # y = k', z = i', x = j'
    return wp.vec3i(k, j, i)  # z = k', x = i', y = j'


@wp.func
def source_row(c: int, k: int, j: int, shape: wp.vec3i) -> wp.vec2i:
    """Flat offset of permuted voxel ``[k', j', 0]`` in the C-ordered volume of ``shape`` ``(z, y, x)``
    and the flat stride of ``i'`` (``source_index`` for a whole row).

    Parameters
    ----------
    c : int
        The principal axis.
    k, j : int
        The permuted row ``(k', j')``.
    shape : wp.vec3i
        The volume's ``(nz, ny, nx)``.
    """
    s = source_index(c, k, j, 0)
    d = source_index(c, 0, 0, 1)
    ny_nx = shape[1] * shape[2]
    return wp.vec2i(s[0] * ny_nx + s[1] * shape[2] + s[2], d[0] * ny_nx + d[1] * shape[2] + d[2])


@wp.func
def row_of(c: int, r: int, nk: int, nj: int) -> wp.vec2i:
    """Permuted row ``(k', j')`` of launch index ``r``: ``k'`` fastest for ``c = 0`` (there ``k'`` is the
    volume's contiguous x axis, so neighbouring threads read neighbouring voxels), else ``j'``.

    Parameters
    ----------
    c : int
        The principal axis.
    r : int
        The launch index, ``0 <= r < nk nj``.
    nk, nj : int
        Slices and rows per slice.
    """
    if c == 0:
        j = r // nk
        return wp.vec2i(r - j * nk, j)
    k = r // nj
    return wp.vec2i(k, r - k * nj)


@wp.func
def tf_positive_on(ends: wp.array(dtype=wp.float64), closed: wp.array(dtype=int), count: int, lo: float,
                   hi: float) -> int:
    """1 when ``[lo, hi]`` meets the set where the TF opacity is positive, else 0 (exact, in float64).

    Parameters
    ----------
    ends : wp.array(dtype=wp.float64)
        ``2 count`` ends ``(l_m, r_m)`` of the sorted disjoint intervals of that set (``+-inf`` allowed).
    closed : wp.array(dtype=int)
        Per interval: bit 0 set when ``l_m`` belongs to it, bit 1 when ``r_m`` does.
    count : int
        The number of intervals.
    lo, hi : float
        The scalar range, ``lo <= hi``.
    """
    a = wp.float64(lo)
    b = wp.float64(hi)
    for m in range(count):
        left = ends[2 * m]
        right = ends[2 * m + 1]
        if left > b:
            return 0  # sorted: every later interval lies above hi
        meets_left = b > left or (b == left and (closed[m] & 1) != 0)
        meets_right = a < right or (a == right and (closed[m] & 2) != 0)
        if meets_left and meets_right:
            return 1
    return 0


@wp.struct
class ExtinctionTable:
    """The classification table of ``extinction_table.build`` (``use = 0``: classify exactly)."""

    use: int
    cells: wp.array(dtype=wp.vec4)  # per cell i: node v_i and the float32 v_{i+1} - v_i; v_i's kappa -1: exact
    # (difference 0), then 3 guard cells (extinction_table.params)
    ends: wp.array(dtype=wp.vec4)  # v at and beyond the TF's first / last control point
    lo: float
    hi: float
    inv_h: float
    last: int  # the last cell, size - 2


@wp.func
def table_extinction(tab: ExtinctionTable, x: float) -> wp.vec4:
    """``(kappa c, kappa)`` of scalar ``x`` from the table (``extinction_table``): the constant end
    values at or beyond the end points (the exact ``tf_eval``'s clamp), else ``v_i + f (v_{i+1} - v_i)``
    (the difference stored, rounded to float32 as the kernel computed it until session 12: the same
    bits, one subtraction fewer a voxel), or the marker ``v_i`` (``kappa = -1``) of an exact cell.

    Parameters
    ----------
    tab : ExtinctionTable
        The table.
    x : float
        The voxel's scalar (valid).
    """
    if x <= tab.lo:
        return tab.ends[0]
    if x >= tab.hi:
        return tab.ends[1]
    t = (x - tab.lo) * tab.inv_h
    i = wp.max(wp.min(int(t), tab.last), 0)  # >= 0 anyway (x > lo); lets the compiler drop the index wrap
    lower = tab.cells[2 * i]
    if lower[3] < 0.0:
        return lower
    f = t - float(i)
    return lower + f * tab.cells[2 * i + 1]


@wp.func
def classify_scalar_voxel(tf: TFParams, tab: ExtinctionTable, ends: wp.array(dtype=wp.float64),
                          closed: wp.array(dtype=int), count: int, gmag: wp.array3d(dtype=float), x: float) -> wp.vec4:
    """A valid voxel of a TF without gradient terms: from the table where it has one and the cell is
    not exact, else exactly (0 outside the positive-opacity set without evaluating the TF).

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    tab : ExtinctionTable
        Its table (``use = 0``: none).
    ends, closed, count : see ``tf_positive_on``
        The positive-opacity set.
    gmag : wp.array3d(dtype=float)
        A dummy (no gradient terms).
    x : float
        The voxel's scalar.
    """
    if tab.use != 0:
        value = table_extinction(tab, x)
        if value[3] >= 0.0:
            return value
    if tf_positive_on(ends, closed, count, x, x) != 0:
        return classify_extinction_voxel(tf, x, gmag, 0, 0, 0)
    return wp.vec4(0.0, 0.0, 0.0, 0.0)


@wp.func
def classify_source_voxel(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), has_invalid: int, n: int,
                          tf: TFParams, tab: ExtinctionTable, ends: wp.array(dtype=wp.float64),
                          closed: wp.array(dtype=int), count: int, gmag: wp.array3d(dtype=float), zero_lo: float,
                          zero_hi: float, skip_lo: float, skip_hi: float, reuse: int, c: int, k: int, j: int, i: int):
    """Source voxel ``n`` (permuted ``(k', j', i')``) of the classification kernels: its ``(kappa c,
    kappa)`` and whether it must be stored, as ``classify_rows_kernel``'s parameters describe: an
    invalid voxel and a scalar outside ``(zero_lo, zero_hi)`` are exactly 0 without the TF, and a 0
    is stored unless ``reuse`` and it lies outside ``(skip_lo, skip_hi)`` (the buffer holds 0 there).

    Parameters
    ----------
    field, mask, has_invalid, tf, tab, ends, closed, count, gmag, zero_lo, zero_hi, skip_lo, skip_hi, reuse, c
        As for ``classify_rows_kernel``.
    n : int
        The flat source index.
    k, j, i : int
        The permuted index (for the gradient magnitudes, indexed ``(z, y, x)``).
    """
    value = wp.vec4(0.0, 0.0, 0.0, 0.0)
    store = reuse == 0
    if has_invalid == 0 or mask[wp.max(n, 0)] != wp.uint8(0):
        x = field[wp.max(n, 0)]  # n >= 0: max lets the compiler drop Warp's negative-index wrap
        if count < 0:
            s = source_index(c, k, j, i)
            value = classify_extinction_voxel(tf, x, gmag, s[0], s[1], s[2])
            store = True
        elif x > zero_lo and x < zero_hi:  # else below / above the positive set: exactly 0
            value = classify_scalar_voxel(tf, tab, ends, closed, count, gmag, x)
            store = True
        elif x > skip_lo and x < skip_hi:  # 0, but the reused stack may hold another value
            store = True
    return value, store


@wp.kernel
def classify_rows_kernel(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), shape: wp.vec3i,
                         has_invalid: int, gmag: wp.array3d(dtype=float), tf: TFParams, tab: ExtinctionTable,
                         ends: wp.array(dtype=wp.float64), closed: wp.array(dtype=int), count: int, zero_lo: float,
                         zero_hi: float, skip_lo: float, skip_hi: float, reuse: int, c: int, row_offset: int,
                         dims: wp.vec3i, span_lo: wp.array(dtype=int), span_hi: wp.array(dtype=int),
                         base: wp.array(dtype=int), out: wp.array(dtype=wp.vec4), first: wp.array2d(dtype=int),
                         last: wp.array2d(dtype=int)):
    """One thread per permuted voxel row ``(k', j')``: classify it (``classify_extinction_voxel``).

    Parameters
    ----------
    field : wp.array(dtype=float)
        The scalar field, flat in the volume's C order ``(z, y, x)``, invalid voxels stored as 0.
    mask : wp.array(dtype=wp.uint8)
        1 where a voxel is valid (read only when ``has_invalid``), same order.
    shape : wp.vec3i
        The volume's ``(nz, ny, nx)``.
    has_invalid : int
        Nonzero when some voxel is invalid (those classify to 0).
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` in ``(z, y, x)`` order for a TF with gradient terms, else a dummy.
    tf : TFParams
        The transfer function.
    tab : ExtinctionTable
        Its classification table (``classify_scalar_voxel``; ``use = 0``: exact).
    ends, closed : see ``tf_positive_on``
        The set where the TF opacity is positive: a voxel outside it classifies to exactly 0
        without evaluating the TF (``tf_eval`` is 0 there, see ``shearwarp.tf_positive_intervals``).
    count : int
        The number of intervals, or -1 to evaluate every voxel (TFs with gradient terms).
    zero_lo, zero_hi : float
        A scalar ``x <= zero_lo`` or ``x >= zero_hi`` lies below or above every interval: it is
        written as 0 without the table or the interval search (``extinction_table.zero_bounds``; the
        same 0 that ``classify_scalar_voxel`` returns there, bit for bit).
    skip_lo, skip_hi, reuse : float, float, int
        ``reuse = 1``: ``out`` is a zeroed buffer or holds this volume's stack of an earlier TF (a TF
        change, rebuilt in place), which is 0 at invalid voxels and at ``x <= skip_lo`` or ``x >=
        skip_hi`` (the earlier TF's zero bounds met with these): those voxels would be rewritten with
        the same 0, so they are not stored (no cache line written, no page touched where all stay 0).
        ``reuse = 0``: every voxel is stored.
    c : int
        The principal axis (``source_index``).
    row_offset : int
        The tile's first launch index (``row_of``).
    dims : wp.vec3i
        The stack's ``(nk', nj', ni')``.
    span_lo, span_hi : wp.array(dtype=int)
        Per row ``r = k' nj' + j'`` the stored columns ``[span_lo, span_hi]`` (``shearwarp_stack``;
        every voxel with ``kappa > 0`` lies in them, so the columns outside are 0 and not visited).
    base : wp.array(dtype=int)
        Per row the flat index of its column 0 in ``out``: voxel ``(k', j', i')`` is ``out[base[r] + i']``.
    out : wp.array(dtype=wp.vec4)
        The compact classified stack, written at the tile's rows' spans.
    first, last : wp.array2d(dtype=int)
        ``(nk', nj')``: the row's first and last column with ``kappa > 0`` (``ni'`` and -1 when none).
    """
    kj = row_of(c, wp.tid() + row_offset, dims[0], dims[1])
    k = kj[0]
    j = kj[1]
    r = k * dims[1] + j
    row = source_row(c, k, j, shape)
    lo = dims[2]
    hi = int(-1)
    o = base[r]
    for i in range(span_lo[r], span_hi[r] + 1):
        value, store = classify_source_voxel(field, mask, has_invalid, row[0] + i * row[1], tf, tab, ends, closed,
                                             count, gmag, zero_lo, zero_hi, skip_lo, skip_hi, reuse, c, k, j, i)
        if store:
            out[wp.max(o + i, 0)] = value  # >= 0: the span's columns
        if value[3] > 0.0:
            lo = wp.min(lo, i)
            hi = i
    first[k, j] = lo
    last[k, j] = hi



#: Rows per block of ``classify_blocks_kernel``: 64 float32 voxels, 4 cache lines a step (16, one line,
#: measured 10-25 % more CPU time a voxel in session 11).
CLASSIFY_BLOCK = wp.constant(64)
#: Voxels along ``i'`` per row and step of ``classify_blocks_kernel``: 16 ``vec4``, 4 cache lines.
CLASSIFY_CHUNK = wp.constant(16)


@wp.kernel
def classify_blocks_kernel(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), shape: wp.vec3i,
                           has_invalid: int, gmag: wp.array3d(dtype=float), tf: TFParams, tab: ExtinctionTable,
                           ends: wp.array(dtype=wp.float64), closed: wp.array(dtype=int), count: int, zero_lo: float,
                           zero_hi: float, skip_lo: float, skip_hi: float, reuse: int, c: int, block_offset: int,
                           dims: wp.vec3i, span_lo: wp.array(dtype=int), span_hi: wp.array(dtype=int),
                           base: wp.array(dtype=int), out: wp.array(dtype=wp.vec4), first: wp.array(dtype=int),
                           last: wp.array(dtype=int)):
    """``classify_rows_kernel`` for principal axes ``c = 0, 1`` (where ``i'`` is not the volume's
    contiguous x axis), one thread per block of up to ``CLASSIFY_BLOCK`` rows that are neighbours in x:
    rows ``(k', j' .. j' + 63)`` for ``c = 1`` (``j' = x``), ``(k' .. k' + 63, j')`` for ``c = 0``
    (``k' = x``). The block walks ``i'`` in chunks of ``CLASSIFY_CHUNK`` voxels, row by row: a chunk
    reads 4 cache lines per step of ``i'`` (a row alone reads one voxel per line) and writes each row's
    chunk as 4 whole 64-byte lines (stepping ``i'`` across all 64 rows wrote 64 lines 4 KiB apart at
    256^3; chunks of 4 and 64 measured slower than 16). Each voxel is classified as there (bit for bit); ``first`` /
    ``last`` are kept in their arrays, updated once per row and chunk. The stack and the columns are
    flat arrays indexed by running offsets (session 13: 3-D indexing per voxel cost about 10 % of the
    in-place classification's CPU time at 512^3).

    Parameters
    ----------
    field, mask, shape, has_invalid, gmag, tf, tab, ends, closed, count, zero_lo, zero_hi, skip_lo, skip_hi
        As for ``classify_rows_kernel``.
    reuse
        As for ``classify_rows_kernel``.
    c : int
        The principal axis, 0 or 1.
    block_offset : int
        The tile's first block: ``b = q nk' + k'`` (``c = 1``: ``j' = 64 q``) or ``b = q nj' + j'``
        (``c = 0``: ``k' = 64 q``).
    dims : wp.vec3i
        The stack's ``(nk', nj', ni')``.
    span_lo, span_hi, base, out
        As for ``classify_rows_kernel`` (the block walks the union of its rows' spans).
    first, last : wp.array(dtype=int)
        The ``(nk', nj')`` columns of ``classify_rows_kernel``, flat.
    """
    b = wp.tid() + block_offset
    nk = dims[0]
    nj = dims[1]
    ni = dims[2]
    k = int(0)
    j = int(0)
    dk = int(0)
    dj = int(0)
    rows = int(0)
    if c == 1:
        q = b // nk
        k = b - q * nk
        j = q * CLASSIFY_BLOCK
        dj = 1
        rows = wp.min(CLASSIFY_BLOCK, nj - j)
    else:
        q = b // nj
        j = b - q * nj
        k = q * CLASSIFY_BLOCK
        dk = 1
        rows = wp.min(CLASSIFY_BLOCK, nk - k)
    row = source_row(c, k, j, shape)  # voxel (k', j', 0); the block's rows follow at +1 in x
    step = dk * nj + dj  # flat distance between the block's rows (k' nj' + j')
    r0 = k * nj + j
    i0 = ni  # the union of the block's spans: [i0, i_end)
    i_end = int(0)
    for g in range(rows):
        r = r0 + g * step
        first[r] = ni
        last[r] = -1
        if span_lo[r] <= span_hi[r]:
            i0 = wp.min(i0, span_lo[r])
            i_end = wp.max(i_end, span_hi[r] + 1)
    lanes = int(0)  # rows classified four at a time (classify_four): from the table, no gradient terms
    if tab.use != 0 and count >= 0:
        lanes = rows - rows % 4
    while i0 < i_end:
        i1 = wp.min(i0 + CLASSIFY_CHUNK, i_end)
        for g4 in range(lanes // 4):
            g = 4 * g4
            pend = classify_four(field, mask, has_invalid, row[0] + g, row[1], i0, i1, r0 + g * step, step, span_lo,
                                 span_hi, base, out, first, last, tab.cells, tab.ends, tab.lo, tab.hi, tab.inv_h,
                                 tab.last, zero_lo, zero_hi, skip_lo, skip_hi, reuse)
            for l in range(4):  # voxels of exact cells: the scalar classification
                word = pend[l]
                r = r0 + (g + l) * step
                while word != 0:
                    i = i0 + lowest_bit(word)
                    word = word & (word - 1)
                    value, store = classify_source_voxel(
                        field, mask, has_invalid, row[0] + i * row[1] + g + l, tf, tab, ends, closed, count, gmag,
                        zero_lo, zero_hi, skip_lo, skip_hi, reuse, c, k + (g + l) * dk, j + (g + l) * dj, i)
                    if store:
                        out[wp.max(base[r] + i, 0)] = value
                    if value[3] > 0.0:
                        first[r] = wp.min(first[r], i)
                        last[r] = wp.max(last[r], i)
        for g in range(lanes, rows):
            kk = k + g * dk
            jj = j + g * dj
            r = r0 + g * step
            lo = first[r]
            hi = last[r]
            o = base[r]  # voxel (kk, jj, 0) of the stack
            i = wp.max(i0, span_lo[r])
            i_hi = wp.min(i1, span_hi[r] + 1)
            n = row[0] + i * row[1] + g  # its source voxel at i'
            while i < i_hi:
                value, store = classify_source_voxel(field, mask, has_invalid, n, tf, tab, ends, closed, count, gmag,
                                                     zero_lo, zero_hi, skip_lo, skip_hi, reuse, c, kk, jj, i)
                if store:
                    out[wp.max(o + i, 0)] = value  # as field's index
                if value[3] > 0.0:
                    lo = wp.min(lo, i)
                    hi = i
                n += row[1]
                i += 1
            first[r] = lo
            last[r] = hi
        i0 += CLASSIFY_CHUNK


@wp.kernel
def classify_runs_kernel(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), shape: wp.vec3i,
                         has_invalid: int, gmag: wp.array3d(dtype=float), tf: TFParams, tab: ExtinctionTable,
                         ends: wp.array(dtype=wp.float64), closed: wp.array(dtype=int), count: int, zero_lo: float,
                         zero_hi: float, skip_lo: float, skip_hi: float, reuse: int, c: int, row_offset: int,
                         dims: wp.vec3i, span_lo: wp.array(dtype=int), span_hi: wp.array(dtype=int),
                         base: wp.array(dtype=int), out: wp.array(dtype=wp.vec4), first: wp.array2d(dtype=int),
                         last: wp.array2d(dtype=int)):
    """``classify_rows_kernel`` on the table path (``tab.use``, ``count >= 0``): one thread per permuted
    voxel row, its span in chunks of ``CLASSIFY_CHUNK`` columns classified four neighbouring columns a
    SIMD step (``classify_run``, bit for bit the scalar loop), the voxels of exact cells it hands back
    classified by ``classify_source_voxel`` (``lowest_bit``). For principal axes ``c = 2`` (a row's
    voxels are neighbours in x: one 16-byte load a step) and ``c = 0`` (``nx`` apart).

    Parameters
    ----------
    field, mask, shape, has_invalid, gmag, tf, tab, ends, closed, count, zero_lo, zero_hi, skip_lo, skip_hi
        As for ``classify_rows_kernel`` (``tab.use = 1``, ``count >= 0``).
    reuse, c, row_offset, dims, span_lo, span_hi, base, out, first, last
        As for ``classify_rows_kernel``.
    """
    kj = row_of(c, wp.tid() + row_offset, dims[0], dims[1])
    k = kj[0]
    j = kj[1]
    r = k * dims[1] + j
    row = source_row(c, k, j, shape)
    lo = dims[2]
    hi = int(-1)
    o = base[r]
    i0 = span_lo[r]
    i_end = span_hi[r] + 1
    while i0 < i_end:
        i1 = wp.min(i0 + CLASSIFY_CHUNK, i_end)
        res = classify_run(field, mask, has_invalid, row[0], row[1], i0, i1, o, out, lo, hi, tab.cells, tab.ends,
                           tab.lo, tab.hi, tab.inv_h, tab.last, zero_lo, zero_hi, skip_lo, skip_hi, reuse)
        word = res[0]
        lo = res[1]
        hi = res[2]
        while word != 0:  # voxels of exact cells: the scalar classification
            i = i0 + lowest_bit(word)
            word = word & (word - 1)
            value, store = classify_source_voxel(field, mask, has_invalid, row[0] + i * row[1], tf, tab, ends, closed,
                                                 count, gmag, zero_lo, zero_hi, skip_lo, skip_hi, reuse, c, k, j, i)
            if store:
                out[wp.max(o + i, 0)] = value
            if value[3] > 0.0:
                lo = wp.min(lo, i)
                hi = wp.max(hi, i)
        i0 += CLASSIFY_CHUNK
    first[k, j] = lo
    last[k, j] = hi


#: Planes ahead whose row ``span_rows_kernel`` prefetches for ``c = 1`` (its rows lie a z plane apart).
SPAN_AHEAD = wp.constant(2)


@wp.kernel
def span_rows_kernel(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), shape: wp.vec3i,
                     has_invalid: int, zero_lo: float, zero_hi: float, c: int, plane_offset: int, dims: wp.vec3i,
                     first: wp.array(dtype=int), last: wp.array(dtype=int)):
    """Per permuted voxel row the first and last column ``i'`` whose source voxel is valid and
    inside ``zero_lo < x < zero_hi`` (``ni'`` and -1 when none): a superset of the columns with
    ``kappa > 0`` (a voxel that fails it classifies to exactly 0, ``classify_source_voxel``), known
    before the classification (``shearwarp_stack.row_spans`` pads them into the stored spans).

    One thread per plane of the volume, read in its own C order (whole x rows, ``span_plane_row``),
    each thread writing only its own rows: ``c = 2`` one z plane (``k' = z``; rows ``(z, y)`` along
    x, written at ``k' nj' + j'``), ``c = 1`` one y plane (``k' = y``; ``i' = z``, ``j' = x``: row
    ``k' nj' + j'``), ``c = 0`` one z plane (``j' = z``; ``k' = x``, ``i' = y``), written transposed
    at ``j' nk' + k'``. Bit-identical for any tiling.

    Parameters
    ----------
    field, mask, shape, has_invalid
        As for ``classify_rows_kernel``.
    zero_lo, zero_hi : float
        The zero bounds (``extinction_table.zero_bounds``; ``-inf, inf`` for a TF with gradient terms).
    c : int
        The principal axis.
    plane_offset : int
        The tile's first plane.
    dims : wp.vec3i
        The stack's ``(nk', nj', ni')``.
    first, last : wp.array(dtype=int)
        ``nk' nj'`` columns (written; for ``c = 0`` in ``(j', k')`` order).
    """
    t = wp.tid() + plane_offset
    ny = shape[1]
    nx = shape[2]
    ni = dims[2]
    if c == 2:
        for y in range(ny):
            span_plane_row(field, mask, has_invalid, (t * ny + y) * nx, nx, zero_lo, zero_hi, 0, 0, ni, first, last,
                           t * dims[1] + y, 0)
    else:
        r0 = t * nx  # c = 1: rows (k' = t, j' = x); c = 0: (j' = t, k' = x), transposed
        for x in range(nx):
            first[r0 + x] = ni
            last[r0 + x] = -1
        planes = shape[0]  # the planes i' walks: c = 1 z, c = 0 y
        if c == 0:
            planes = ny
        for i in range(planes):
            n = (i * ny + t) * nx  # c = 1: voxel (z = i, y = t, 0)
            if c == 0:
                n = (t * ny + i) * nx  # voxel (z = t, y = i, 0)
            ahead = int(0)  # c = 1: the row SPAN_AHEAD z planes on, requested now (c = 0 reads its plane in order)
            if c == 1 and i + SPAN_AHEAD < planes:
                ahead = SPAN_AHEAD * ny * nx
            span_plane_row(field, mask, has_invalid, n, nx, zero_lo, zero_hi, 1, i, ni, first, last, r0, ahead)


@wp.kernel
def permute_rows_kernel(field: wp.array(dtype=float), mask: wp.array(dtype=wp.uint8), shape: wp.vec3i,
                        has_invalid: int, c: int, nj: int, row_offset: int, out: wp.array3d(dtype=float),
                        out_valid: wp.array3d(dtype=float)):
    """One thread per permuted voxel row ``(k', j')``: copy the scalar (and 0/1 validity) into ``[k', j', i']``.

    Parameters
    ----------
    field : wp.array(dtype=float)
        The scalar field, flat in ``(z, y, x)`` C order.
    mask : wp.array(dtype=wp.uint8)
        1 where a voxel is valid (read only when ``has_invalid``), same order.
    shape : wp.vec3i
        The volume's ``(nz, ny, nx)``.
    has_invalid : int
        Nonzero when some voxel is invalid; then ``out_valid`` is written.
    c : int
        The principal axis (``source_index``).
    nj : int
        Rows ``j'`` per slice.
    row_offset : int
        The tile's first launch index (``row_of``).
    out : wp.array3d(dtype=float)
        ``(nk', nj', ni')`` permuted field.
    out_valid : wp.array3d(dtype=float)
        Its validity as 0.0 / 1.0 (a dummy, untouched, without invalid voxels).
    """
    kj = row_of(c, wp.tid() + row_offset, out.shape[0], nj)
    k = kj[0]
    j = kj[1]
    row = source_row(c, k, j, shape)
    for i in range(out.shape[2]):
        n = row[0] + i * row[1]
        out[k, j, i] = field[n]
        if has_invalid != 0:
            out_valid[k, j, i] = wp.where(mask[n] != wp.uint8(0), 1.0, 0.0)


@wp.kernel
def scalar_runs_kernel(field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float), has_invalid: int,
                       use_tf: int, ends: wp.array(dtype=wp.float64), closed: wp.array(dtype=int), count: int,
                       row_offset: int, runs: wp.array3d(dtype=int)):
    """One thread per cell row ``(k', q)`` of the permuted field: the first and last visible 2x2 cell.

    Cell ``(q, p)`` covers voxels ``j' = q, q + 1`` and ``i' = p, p + 1``; its range ``[lo, hi]`` is
    over its valid voxels. It is visible when it has one and, with ``use_tf``, ``tf_positive_on``.

    Parameters
    ----------
    field : wp.array3d(dtype=float)
        The permuted field ``[k', j', i']``.
    valid : wp.array3d(dtype=float)
        Its 0/1 validity (read only when ``has_invalid``).
    has_invalid : int
        Nonzero when some voxel is invalid.
    use_tf : int
        Nonzero: test the TF opacity; 0: any valid voxel makes a cell visible.
    ends, closed, count : see ``tf_positive_on``
        The positive-opacity set of the TF.
    row_offset : int
        The tile's first cell row ``k' (nj' - 1) + q``.
    runs : wp.array3d(dtype=int)
        ``(nk', nj' - 1, 2)``: ``(first, last)``, ``(ni', -1)`` when none.
    """
    r = wp.tid() + row_offset
    nq = runs.shape[1]
    k = r // nq
    q = r - k * nq
    ni = field.shape[2]
    lo_cell = ni
    hi_cell = int(-1)
    inf = float(wp.inf)
    # the current column pair's (min, max) over valid voxels, slid along i'
    prev_lo = inf
    prev_hi = -inf
    for i in range(ni):
        a = field[k, q, i]
        b = field[k, q + 1, i]
        col_lo = inf
        col_hi = -inf
        if has_invalid == 0 or valid[k, q, i] > 0.0:
            col_lo = wp.min(col_lo, a)
            col_hi = wp.max(col_hi, a)
        if has_invalid == 0 or valid[k, q + 1, i] > 0.0:
            col_lo = wp.min(col_lo, b)
            col_hi = wp.max(col_hi, b)
        if i > 0:
            lo = wp.min(prev_lo, col_lo)
            hi = wp.max(prev_hi, col_hi)
            if lo <= hi:
                if use_tf == 0 or tf_positive_on(ends, closed, count, lo, hi) != 0:
                    lo_cell = wp.min(lo_cell, i - 1)
                    hi_cell = i - 1
        prev_lo = col_lo
        prev_hi = col_hi
    runs[k, q, 0] = lo_cell
    runs[k, q, 1] = hi_cell
