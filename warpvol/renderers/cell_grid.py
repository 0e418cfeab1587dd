"""The macro-cell min / max grid built on the host: a separable numpy block reduction.

Cell ``K`` along an axis covers voxels ``K B - 1 ... (K+1) B + 1`` (``macrocells.minmax_kernel``'s
apron). The reduction runs along z on slabs of cells on a thread pool (numpy releases the GIL), then
along y and x on the 1/B and 1/B^2 smaller results; min and max are exact in any order, so the grid
equals the kernel's bit for bit, several times faster (vectorised, no per-voxel index arithmetic).
``block_minmax`` (what the renderers use, and a new float32 volume's first-frame NaN scan) takes min
and max from one read of the samples, a cell layer at a time in L2-sized bands: a running min and max
over whole slices, then the y pass and an x pass by strided columns (``reduce_strided``), since numpy
reduces a short contiguous axis several times slower; ``block_reduce`` is the plain one-function form.
A volume of at least ``STREAMED_MIN_VOXELS`` voxels takes ``block_minmax_streamed`` instead (through
``minmax_cells``): the Warp kernel of ``cell_grid_kernel``, min and max from one load of each sample
in SIMD lanes, the same grid bit for bit (signed zeros included), about half the CPU time at 512^3.
"""

import numpy as np

from .. import _parallel


def reduce_axis0(a, size, k0, k1, fn, out=None):
    """``fn``-reduction of ``a`` along axis 0 over the voxels ``K B - 1 ... (K+1) B + 1`` of cells
    ``K = k0 ... k1 - 1`` (the apron of ``macrocells.minmax_kernel``).

    Parameters
    ----------
    a : numpy.ndarray
        The values, reduced along axis 0 (any trailing shape, any strides).
    size : int
        The cell size ``B``.
    k0, k1 : int
        The cells ``[k0, k1)`` to compute (every cell has at least one voxel of its own).
    fn : numpy.ufunc
        ``np.minimum`` or ``np.maximum``.
    out : numpy.ndarray, optional
        Where to write the ``(k1 - k0,) + a.shape[1:]`` result (default a new array).
    """
    n = a.shape[0]
    if out is None:
        out = np.empty((k1 - k0,) + a.shape[1:], dtype=a.dtype)
    full = max(k0, min(k1, n // size))  # cells before it have a complete core of B voxels
    if full > k0:
        fn.reduce(a[k0 * size:full * size].reshape((full - k0, size) + a.shape[1:]), axis=1, out=out[:full - k0])
    for k in range(full, k1):
        fn.reduce(a[k * size:(k + 1) * size], axis=0, out=out[k - k0])
    s0 = max(k0, 1)  # apron before: voxel K B - 1
    if s0 < k1:
        fn(out[s0 - k0:], a[s0 * size - 1:(k1 - 1) * size:size], out=out[s0 - k0:])
    for d in (0, 1):  # apron after: voxels (K+1) B and (K+1) B + 1
        nxt = a[(k0 + 1) * size + d::size][:k1 - k0]
        fn(out[:len(nxt)], nxt, out=out[:len(nxt)])
    return out


def block_reduce(vals, size, cells, fn, threads):
    """Per macro cell the ``fn`` (``np.minimum`` / ``np.maximum``) of its voxels and apron,
    separably along z (slabs of cells on a thread pool: numpy releases the GIL), y and x.

    Parameters
    ----------
    vals : numpy.ndarray
        ``(nz, ny, nx)`` float32 samples without invalid voxels.
    size : int
        The cell size ``B``.
    cells : tuple of int
        Cells per axis, ``ceil((n - 1) / B)`` (at least 1).
    fn : numpy.ufunc
        ``np.minimum`` or ``np.maximum``.
    threads : int
        Threads for the z pass.

    Returns
    -------
    numpy.ndarray
        ``cells``-shaped float32.
    """
    kc = cells[0]
    z = np.empty((kc,) + vals.shape[1:], dtype=vals.dtype)
    _parallel.run_ranges(lambda k0, k1: reduce_axis0(vals, size, k0, k1, fn, out=z[k0:k1]), kc, threads)
    y = np.moveaxis(reduce_axis0(np.moveaxis(z, 1, 0), size, 0, cells[1], fn), 0, 1)
    return np.moveaxis(reduce_axis0(np.moveaxis(y, 2, 0), size, 0, cells[2], fn), 0, 2)


def reduce_strided(a, size, cells, fn):
    """``reduce_axis0`` along the last axis by whole strided columns: ``fn`` of the views
    ``a[..., d::size]`` for the cell offsets ``d = -1 ... size + 1`` (elementwise on ``cells``-long
    rows, exact in any order), which numpy runs several times faster than a reduction along a
    contiguous axis of length ``size``.

    Parameters
    ----------
    a : numpy.ndarray
        The values, reduced along their last axis.
    size : int
        The cell size ``B``.
    cells : int
        The cells to compute (every cell has at least one voxel of its own).
    fn : numpy.ufunc
        ``np.minimum`` or ``np.maximum``.
    """
    out = np.array(a[..., 0:(cells - 1) * size + 1:size])  # d = 0: voxel K B (every cell has it)
    for d in range(1, size + 2):
        col = a[..., d::size][..., :cells]
        fn(out[..., :col.shape[-1]], col, out=out[..., :col.shape[-1]])
    if cells > 1:  # apron before: voxel K B - 1
        fn(out[..., 1:], a[..., size - 1:(cells - 1) * size:size], out=out[..., 1:])
    return out


def block_minmax(vals, size, cells, threads, band_bytes=1 << 20):
    """``(min, max)`` per macro cell (``block_reduce`` of both) reading the samples once from memory.

    The z pass takes one cell layer at a time on bands of about ``band_bytes / 4`` bytes of rows: the
    layer's ``size + 3`` slices stream once through a running min and max of the band (both kept in
    the L2 cache, ``np.minimum`` / ``np.maximum`` of whole slices); the layer's y pass
    (``reduce_axis0``) and x pass (``reduce_strided``: strided columns, not a short contiguous
    reduction) follow while its z result is in cache. Layers are split over ``threads`` threads, so
    every pass runs on all of them. Min and max are exact in any order, so the grid equals
    ``block_reduce``'s and ``macrocells.minmax_kernel``'s bit for bit. NaN propagates through
    ``np.minimum`` and ``np.maximum`` and an infinity reaches its cell's max or min, so the grid is
    all finite exactly when the samples are (every voxel lies in some cell): the caller's scan for
    invalid voxels (and its ``scalar_range``). At 512^3 on 2 cores this is 0.16-0.19 s against
    0.27-0.30 s for the previous per-band ``reduce_axis0`` z pass with a contiguous x reduction (the
    first frame's largest set-up stage).

    Parameters
    ----------
    vals : numpy.ndarray
        ``(nz, ny, nx)`` float32 samples.
    size : int
        The cell size ``B``.
    cells : tuple of int
        Cells per axis, ``ceil((n - 1) / B)`` (at least 1).
    threads : int
        Threads, each reducing a run of cell layers.
    band_bytes : int, optional
        About four bands' bytes (the slice, the running min and max; default 1 MiB, a core's L2 cache).

    Returns
    -------
    numpy.ndarray
        ``cells + (2,)`` float32, C-contiguous: ``[..., 0]`` the min, ``[..., 1]`` the max.
    """
    kc = cells[0]
    nz, ny, nx = vals.shape
    rows = max(1, int(band_bytes) // (4 * vals.itemsize * nx))
    out = np.empty(tuple(cells) + (2,), dtype=vals.dtype)

    def layers(k0, k1):
        lo = np.empty((ny, nx), dtype=vals.dtype)  # one cell layer's z pass, still in cache for y and x
        hi = np.empty((ny, nx), dtype=vals.dtype)
        for k in range(k0, k1):
            a, b = max(0, k * size - 1), min(nz, (k + 1) * size + 2)  # the layer's slices and apron
            for y0 in range(0, ny, rows):
                zl, zh = lo[y0:y0 + rows], hi[y0:y0 + rows]
                first = vals[a, y0:y0 + rows]
                if b - a > 1:
                    np.minimum(first, vals[a + 1, y0:y0 + rows], out=zl)
                    np.maximum(first, vals[a + 1, y0:y0 + rows], out=zh)
                else:
                    zl[...] = first
                    zh[...] = first
                for s in range(a + 2, b):
                    sl = vals[s, y0:y0 + rows]
                    np.minimum(zl, sl, out=zl)
                    np.maximum(zh, sl, out=zh)
            for f, (z, fn) in enumerate(((lo, np.minimum), (hi, np.maximum))):
                out[k, :, :, f] = reduce_strided(reduce_axis0(z, size, 0, cells[1], fn), size, cells[2], fn)

    _parallel.run_ranges(layers, kc, threads)
    return out


#: Volumes of at least this many voxels build the grid with the Warp kernel
#: (:func:`block_minmax_streamed`); below it numpy's :func:`block_minmax` (about 0.01 s of CPU at
#: most, less than a cold kernel cache would spend compiling the kernel's module: 1.7 s).
STREAMED_MIN_VOXELS = 1 << 24

#: Cell layers a thread of :func:`block_minmax_streamed` takes in a row (a tile): each layer after
#: the first reads the slices it shares with the one before from the first one's fold.
STREAMED_TILE_LAYERS = 16


def cell_counts(shape, size):
    """Macro cells per axis of a grid of cell size ``size`` over samples of ``shape``:
    ``ceil((n - 1) / size)``, at least 1 (cells span the voxel intervals; a 1-voxel axis has one).

    Parameters
    ----------
    shape : tuple of int
        ``(nz, ny, nx)``.
    size : int
        The cell size ``B``.
    """
    return tuple(max(1, -(-(int(n) - 1) // int(size))) for n in shape)


def streamed(vals, size):
    """Whether :func:`minmax_cells` builds the grid of ``vals`` with the Warp kernel: C-contiguous
    float32 samples of at least :data:`STREAMED_MIN_VOXELS` voxels, cells of at least 2 voxels, and
    at least 2 voxels along x (with one, numpy reduces each cell's core rows as one contiguous run in
    SIMD lanes, whose order can give a zero minimum or maximum the other sign).

    Parameters
    ----------
    vals : numpy.ndarray
        The samples.
    size : int
        The cell size ``B``.
    """
    return vals.dtype == np.float32 and vals.ndim == 3 and vals.flags.c_contiguous and streamed_shape(vals.shape, size)


def streamed_shape(shape, size):
    """:func:`streamed`'s test of the shape and cell size alone (for C-contiguous float32 samples).

    Parameters
    ----------
    shape : tuple of int
        ``(nz, ny, nx)``.
    size : int
        The cell size ``B``.
    """
    return len(shape) == 3 and int(size) >= 2 and shape[2] >= 2 and int(np.prod(shape)) >= STREAMED_MIN_VOXELS


def block_minmax_streamed(wp, vals, size, cells, threads):
    """:func:`block_minmax` in one streaming read: ``cell_grid_kernel.block_minmax_kernel``, one
    thread per tile of at most :data:`STREAMED_TILE_LAYERS` cell layers (at least one tile per CPU
    thread, launched over ``threads`` threads), the same grid bit for bit for any tiles
    (signed zeros, NaN and infinities included: the kernel module's docstring) where ``nx >= 2``;
    for ``nx = 1`` the same values, the sign of a zero excepted (:func:`streamed`).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vals : numpy.ndarray
        ``(nz, ny, nx)`` C-contiguous float32 samples.
    size : int
        The cell size ``B`` (at least 2).
    cells : tuple of int
        Cells per axis, ``ceil((n - 1) / B)`` (at least 1).
    threads : int
        CPU threads.

    Returns
    -------
    numpy.ndarray
        ``cells + (2,)`` float32, C-contiguous: ``[..., 0]`` the min, ``[..., 1]`` the max.

    Raises
    ------
    TypeError
        ``vals`` is not a C-contiguous 3-D float32 array.
    ValueError
        ``size`` is below 2 or ``cells`` is not ``ceil((n - 1) / size)`` (at least 1) per axis.
    """
    from . import cell_grid_kernel

    if not (isinstance(vals, np.ndarray) and vals.dtype == np.float32 and vals.ndim == 3 and vals.flags.c_contiguous):
        raise TypeError("vals must be a C-contiguous 3-D float32 numpy array")
    size = int(size)
    if size < 2:
        raise ValueError(f"size must be at least 2, got {size}")
    cells = tuple(int(c) for c in cells)
    if cells != cell_counts(vals.shape, size):
        raise ValueError(f"cells must be ceil((n - 1) / size) per axis for shape {vals.shape}, got {cells}")
    out = np.empty(cells + (2,), dtype=np.float32)
    layers = max(1, min(STREAMED_TILE_LAYERS, -(-cells[0] // max(1, int(threads)))))
    tiles = -(-cells[0] // layers)
    _, ny, nx = vals.shape
    scratch = np.empty((tiles, 8 * nx), dtype=np.float32)
    shared = np.empty((tiles, 2 * ny * nx) if layers > 1 else (tiles, 1), dtype=np.float32)
    inputs = [wp.array(vals, dtype=float, device="cpu", copy=False), size, 0, layers,
              wp.array(scratch, dtype=float, device="cpu", copy=False),
              wp.array(shared, dtype=float, device="cpu", copy=False),
              wp.array(out, dtype=float, device="cpu", copy=False)]
    _parallel.launch_tiles(wp, cell_grid_kernel.block_minmax_kernel, tiles,
                           lambda off: inputs[:2] + [off] + inputs[3:], device="cpu", threads=threads, tile=1)
    return out


def minmax_cells(wp, vals, size, cells, threads):
    """The ``(min, max)`` grid of ``vals``: :func:`block_minmax_streamed` where :func:`streamed`
    says so, else :func:`block_minmax` (the same grid bit for bit).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vals : numpy.ndarray
        ``(nz, ny, nx)`` float32 samples.
    size : int
        The cell size ``B``.
    cells : tuple of int
        Cells per axis, ``ceil((n - 1) / B)`` (at least 1).
    threads : int
        CPU threads.

    Returns
    -------
    numpy.ndarray
        ``cells + (2,)`` float32, C-contiguous.
    """
    if streamed(vals, size):
        return block_minmax_streamed(wp, vals, size, cells, threads)
    return block_minmax(vals, size, cells, threads)
