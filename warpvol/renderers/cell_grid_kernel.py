"""The macro-cell min / max grid in one streaming read of the samples: a Warp kernel, one thread per
tile of cell layers (``cell_grid.block_minmax_streamed`` launches it).

Cell ``(K, J, I)`` covers the voxels ``K B - 1 ... (K+1) B + 1`` along each axis (the apron of
``macrocells.minmax_kernel``). A thread takes its cell layers in order, each row by row: per voxel
row ``j`` the min and max over the layer's ``B + 3`` slices (fewer at the ends), eight columns at a
time in SIMD lanes held in registers (the z pass: min and max from one load); the row's result is
folded at once into the one or two cell rows ``J`` that hold ``j`` (the y pass, per column, on rows
kept in the L1 cache), and a cell row whose last voxel row this was gets its x pass. The three
slices ``(K+1) B - 1 ... (K+1) B + 1`` that layer ``K`` shares with layer ``K + 1`` are folded once:
their min and max per voxel are kept (``shared``, two slices' worth) and the next layer of the tile
starts from them, so each sample is read from memory once (plus three slices per tile). numpy's
``block_minmax`` needs a load for the min and one for the max per slice, writes each partial
result back to the cache and reads the shared slices twice.

The result equals ``cell_grid.block_minmax``'s bit for bit, signed zeros included. Both reductions
are numpy's ``np.minimum`` / ``np.maximum`` as this machine's numpy computes them: NaN where either
operand is NaN, else the smaller (larger) one, and on a tie (``-0.0`` against ``+0.0``) the second
operand. That rule is associative (the value is the last of the voxels that reach it, in the order
folded) and a slice folded twice in a row changes nothing, so a cell's value is the fold of its
voxels in one order, whatever the grouping or the tiles; the kernel keeps ``block_minmax``'s order
on every axis: along z the slices in increasing order; along y the core rows ``K B ... K B + B - 1``
(numpy's reduction over the core), then the row before (``K B - 1``), then the two after; along x
the columns ``I B ... I B + B + 1``, then ``I B - 1``. The y pass therefore keeps the row before a
cell apart until the cell's core is folded. NaN anywhere in a footprint makes its cell NaN (the
caller's scan for invalid voxels), and an infinity reaches the cell's min or max, exactly as in
numpy.

CPU only in lanes (clang vector extensions, unaligned loads); compiled for CUDA the body is the
scalar loop, the same values.
"""

import warp as wp

# Set-up needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


#: ``block_minmax_layers``' body. ``LO`` / ``HI`` are numpy's ``np.minimum`` / ``np.maximum`` of
#: ``(a, x)``: NaN wins, a tie takes ``x``. ``step`` runs one row's z pass and y folds for the
#: columns ``i ...`` of its type's width (``v8f``: 8 lanes; ``float``: one).
_BLOCK_MINMAX_LAYERS = r"""
#define LO(a, x) ((((x) <= (a)) | ((x) != (x))) ? (x) : (a))
#define HI(a, x) ((((x) >= (a)) | ((x) != (x))) ? (x) : (a))
#if defined(__CUDA_ARCH__)
#define COPY_VALUE(dst, src, bytes) (*(float*)(dst) = *(const float*)(src))  // one float a lane
#else
#define COPY_VALUE(dst, src, bytes) __builtin_memcpy(dst, src, bytes)  // unaligned vector loads / stores
#endif
const int nz = vals.shape[0], ny = vals.shape[1], nx = vals.shape[2];
const int cz = out.shape[0], cy = out.shape[1], cx = out.shape[2];
const int B = size;
const long long plane = (long long)ny * nx;
const int k0 = tile * layers;
const int k1 = k0 + layers < cz ? k0 + layers : cz;
float* rows = (float*)scratch.data + (long long)tile * scratch.shape[1];
float* cell_lo[2] = {rows, rows + 2 * nx};  // cell rows J and J + 1 (by parity): the y pass so far
float* cell_hi[2] = {rows + nx, rows + 3 * nx};
float* before_lo[2] = {rows + 4 * nx, rows + 6 * nx};  // their voxel row J B - 1, folded after the core
float* before_hi[2] = {rows + 5 * nx, rows + 7 * nx};
float* shared_lo = (float*)shared.data + (long long)tile * shared.shape[1];  // the slices shared with
float* shared_hi = shared_lo + plane;                                          // the next layer, per voxel
for (int k = k0; k < k1; ++k) {
    // slices [a, b) are shared with layer k - 1 (in shared_lo / hi after the tile's first layer),
    // [b, d) are the layer's own, [d, e) are shared with layer k + 1 (d < b where B = 2)
    const int a = k * B - 1 > 0 ? k * B - 1 : 0;
    const int b = k * B + 2 < nz ? k * B + 2 : nz;
    const int d = (k + 1) * B - 1 < nz ? (k + 1) * B - 1 : nz;
    const int e = (k + 1) * B + 2 < nz ? (k + 1) * B + 2 : nz;
    const bool from_shared = k > k0;
    const bool to_shared = k + 1 < k1;
    float* o = (float*)out.data + (long long)k * cy * cx * 2;
    for (int j = 0; j < ny; ++j) {
        const int c = j / B, m = j % B;
        const bool core = c < cy;  // j is a core row of cell row c
        const bool core_new = core && m == 0;
        const bool core_done = core && c >= 1 && (m == B - 1 || j == ny - 1);  // then its row before
        const bool after = c >= 1 && m <= 1;  // j is a row after cell row c - 1
        const bool before = c + 1 < cy && m == B - 1;  // j is the row before cell row c + 1
        float* cl = cell_lo[c & 1]; float* ch = cell_hi[c & 1];
        float* al = cell_lo[(c + 1) & 1]; float* ah = cell_hi[(c + 1) & 1];  // cell row c - 1
        const float* pl = before_lo[c & 1]; const float* ph = before_hi[c & 1];
        float* nl = before_lo[(c + 1) & 1]; float* nh = before_hi[(c + 1) & 1];
        const float* row = (const float*)vals.data + (long long)j * nx;
        float* sl = shared_lo + (long long)j * nx; float* sh = shared_hi + (long long)j * nx;
        auto step = [&](auto width, int i) {
            typedef decltype(width) T;
            auto load = [](const float* p) { T v; COPY_VALUE(&v, p, sizeof(T)); return v; };
            auto store = [](float* p, T v) { COPY_VALUE(p, &v, sizeof(T)); };
            // the z pass: the fold of slices a ... e - 1 in order (a repeated slice changes nothing)
            T lo, hi;
            if (from_shared) {
                lo = load(sl + i);
                hi = load(sh + i);
            } else {
                lo = hi = load(row + a * plane + i);
                for (int z = a + 1; z < b; ++z) {
                    const T x = load(row + z * plane + i);
                    lo = LO(lo, x);
                    hi = HI(hi, x);
                }
            }
            for (int z = b; z < d; ++z) {
                const T x = load(row + z * plane + i);
                lo = LO(lo, x);
                hi = HI(hi, x);
            }
            if (d < e) {
                T tl = load(row + d * plane + i), th = tl;
                for (int z = d + 1; z < e; ++z) {
                    const T x = load(row + z * plane + i);
                    tl = LO(tl, x);
                    th = HI(th, x);
                }
                if (to_shared) {
                    store(sl + i, tl);
                    store(sh + i, th);
                }
                lo = LO(lo, tl);
                hi = HI(hi, th);
            }
            if (core) {
                T l = lo, h = hi;
                if (!core_new) {
                    l = LO(load(cl + i), lo);
                    h = HI(load(ch + i), hi);
                }
                if (core_done) {
                    l = LO(l, load(pl + i));
                    h = HI(h, load(ph + i));
                }
                store(cl + i, l);
                store(ch + i, h);
            }
            if (after) {
                store(al + i, LO(load(al + i), lo));
                store(ah + i, HI(load(ah + i), hi));
            }
            if (before) {
                store(nl + i, lo);
                store(nh + i, hi);
            }
        };
        int i = 0;
#if !defined(__CUDA_ARCH__)
        typedef float v8f __attribute__((vector_size(32)));
        for (; i + 8 <= nx; i += 8)
            step(v8f{}, i);
#endif
        for (; i < nx; ++i)
            step(0.0f, i);
        for (int r = c - 1; r <= c; ++r) {  // cell rows whose last voxel row is j: the x pass
            if (r < 0 || r >= cy || j != ((r + 1) * B + 1 < ny - 1 ? (r + 1) * B + 1 : ny - 1))
                continue;
            const float* yl = cell_lo[r & 1]; const float* yh = cell_hi[r & 1];
            for (int I = 0; I < cx; ++I) {
                const int end = (I + 1) * B + 2 < nx ? (I + 1) * B + 2 : nx;
                float l = yl[I * B], h = yh[I * B];
                for (int q = I * B + 1; q < end; ++q) {
                    l = LO(l, yl[q]);
                    h = HI(h, yh[q]);
                }
                if (I >= 1) {
                    l = LO(l, yl[I * B - 1]);
                    h = HI(h, yh[I * B - 1]);
                }
                o[((long long)r * cx + I) * 2] = l;
                o[((long long)r * cx + I) * 2 + 1] = h;
            }
        }
    }
}
#undef LO
#undef HI
#undef COPY_VALUE
"""


@wp.func_native(_BLOCK_MINMAX_LAYERS)
def block_minmax_layers(vals: wp.array3d(dtype=float), size: int, tile: int, layers: int,
                        scratch: wp.array2d(dtype=float), shared: wp.array2d(dtype=float),
                        out: wp.array4d(dtype=float)):
    """Cell layers ``tile * layers ...`` (``layers`` of them, fewer at the end) of the min / max grid
    (the module docstring's passes).

    Parameters
    ----------
    vals : wp.array3d(dtype=float)
        The ``(nz, ny, nx)`` samples, C-contiguous.
    size : int
        The cell size ``B`` (at least 2).
    tile : int
        The tile of layers.
    layers : int
        Cell layers per tile.
    scratch : wp.array2d(dtype=float)
        ``(tiles, 8 nx)``: row ``tile`` holds the layer's two cell rows and their rows before.
    shared : wp.array2d(dtype=float)
        ``(tiles, 2 ny nx)``: row ``tile`` holds the min and max of the slices a layer shares with
        the next one, per voxel of a slice.
    out : wp.array4d(dtype=float)
        ``cells + (2,)``: min and max per cell; the tile's layers are written.
    """
    ...


@wp.kernel
def block_minmax_kernel(vals: wp.array3d(dtype=float), size: int, tile_offset: int, layers: int,
                        scratch: wp.array2d(dtype=float), shared: wp.array2d(dtype=float),
                        out: wp.array4d(dtype=float)):
    """One thread per tile of ``layers`` cell layers, tile ``tile_offset + tid`` (``block_minmax_layers``).

    Parameters
    ----------
    vals : wp.array3d(dtype=float)
        The ``(nz, ny, nx)`` samples, C-contiguous.
    size : int
        The cell size ``B`` (at least 2).
    tile_offset : int
        The launch's first tile.
    layers : int
        Cell layers per tile.
    scratch : wp.array2d(dtype=float)
        ``(tiles, 8 nx)`` working rows.
    shared : wp.array2d(dtype=float)
        ``(tiles, 2 ny nx)``: the shared slices' min and max.
    out : wp.array4d(dtype=float)
        ``cells + (2,)``: min and max per cell.
    """
    t = wp.tid() + tile_offset
    block_minmax_layers(vals, size, t, layers, scratch, shared, out)
