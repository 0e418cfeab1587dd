"""Shear-warp's compact classified stack: each voxel row stored over the columns the composite reads.

Lacroute & Levoy keep the classified volume run-length encoded. Here the pre-classified stack
``(kappa c, kappa)[k', j', i']`` stores each voxel row ``r = k' nj' + j'`` only over one span of
columns ``[lo_r, hi_r]``, in row order in one flat ``vec4`` array: voxel ``(k', j', i')`` with ``lo_r <=
i' <= hi_r`` is ``values[base_r + i']``, ``base_r = offset_r - lo_r`` (``row_spans``: the spans back to
back, but for the gaps that keep ``base_{r+1} >= base_r`` between stored rows of a slice). Every
column outside its row's span holds exactly 0 in the dense stack, and no sample of the compositing
kernels reads it, so their loads stay unconditional and the images are those of the dense stack,
bit for bit.

The spans come before the classification (``shearwarp_setup_kernel.span_rows_kernel``): per row the
first and last column ``F_r, L_r`` whose voxel is valid and inside the TF's zero bounds (a superset
of the voxels with ``kappa > 0``). A cell row ``q`` (voxel rows ``q, q + 1``) has its visible run
inside ``[min(F_q, F_q+1) - 1, max(L_q, L_q+1)]``; the orthographic kernels read the cell columns
``run_0 .. run_1 + 1`` (two voxels each, so voxel columns up to ``run_1 + 2``) of the voxel rows ``j0``
and ``j0 + 1`` of the runs of cell rows ``j0 - 1`` and ``j0`` (``run_bounds`` with ``fy = 0``). So voxel
row ``j`` is read at most over ``[min F - 1, max L + 2]`` taken over the rows ``j - 2 .. j + 1`` of its
slice; the span is that over ``j - 2 .. j + 2``, clipped to ``[0, ni' - 1]``, and empty (``lo = 0, hi =
-1``) where none of those rows has such a voxel.
"""

from collections import namedtuple

import numpy as np

#: Store rows over their spans only; False: every row over all ``ni'`` columns (the dense stack of
#: sessions 8-14, the same kernels: for comparisons).
COMPACT = True
#: Rows each side of a row whose columns its span covers (see the module docstring).
ROW_REACH = 2


def row_spans(first, last, ni, compact=True):
    """The stored spans and the flat layout from the per-row columns ``F, L`` of ``span_rows_kernel``.

    Parameters
    ----------
    first, last : numpy.ndarray
        int ``(nk', nj')``: ``F_r``, ``L_r`` (``ni'`` and -1 for a row without such a voxel).
    ni : int
        Columns per row.
    compact : bool
        False: every row over all its columns (the dense layout).

    Returns
    -------
    lo, hi : numpy.ndarray
        int32 ``(nk', nj')``: the stored columns ``[lo, hi]`` (``0, -1``: none).
    base : numpy.ndarray
        int32 ``(nk', nj')``: ``offset - lo``, the flat index of the row's column 0.
    total : int
        The stored voxels (the spans and the few gaps between them).
    """
    nk, nj = first.shape
    if not compact:
        lo = np.zeros((nk, nj), np.int32)
        hi = np.full((nk, nj), ni - 1, np.int32)
        base = (np.arange(nk * nj, dtype=np.int64) * ni).reshape(nk, nj).astype(np.int32)
        return lo, hi, base, nk * nj * ni
    f = first.astype(np.int64)
    l_ = last.astype(np.int64)
    wf, wl = f.copy(), l_.copy()
    for d in range(1, ROW_REACH + 1):
        if d >= nj:
            break
        wf[:, d:] = np.minimum(wf[:, d:], f[:, :-d])
        wf[:, :-d] = np.minimum(wf[:, :-d], f[:, d:])
        wl[:, d:] = np.maximum(wl[:, d:], l_[:, :-d])
        wl[:, :-d] = np.maximum(wl[:, :-d], l_[:, d:])
    empty = wl < 0
    lo = np.where(empty, 0, np.maximum(wf - 1, 0))
    hi = np.where(empty, -1, np.minimum(wl + 2, ni - 1))
    length = hi - lo + 1
    # Row j + 1 of a slice starts no less far from row j's base than it lies to the right of row j's
    # first column, so that base_{j+1} - base_j >= 0 when both rows are stored (only then are they
    # read together): the tiled kernel takes row j + 1's texel as q + (base_{j+1} - base_j) with a
    # provably non-negative index (no wrap test). Gaps appear only where a row's span begins beyond
    # the previous row's end.
    step = length.copy()
    both = (length[:, :-1] > 0) & (length[:, 1:] > 0)
    step[:, :-1] = np.where(both, np.maximum(length[:, :-1], lo[:, 1:] - lo[:, :-1]), length[:, :-1])
    step = step.ravel()
    offset = np.zeros(nk * nj, np.int64)
    np.cumsum(step[:-1], out=offset[1:])
    total = int(step.sum())
    base = offset.reshape(nk, nj) - lo
    return lo.astype(np.int32), hi.astype(np.int32), base.astype(np.int32), total


#: The spans of one volume, principal axis and pair of zero bounds (shared by TFs with those bounds):
#: ``zero`` the bounds, ``lo``, ``hi`` int32 ``(nk', nj')`` numpy, ``total`` the stored voxels, and
#: ``w_lo``, ``w_hi``, ``w_base`` the flat ``(nk' nj',)`` Warp arrays of ``lo``, ``hi`` and ``base``.
StackLayout = namedtuple("StackLayout", "zero lo hi total w_lo w_hi w_base")


class ClassifiedStack:
    """The compact pre-classified stack of one volume, principal axis and TF.

    Parameters
    ----------
    values : wp.array(dtype=wp.vec4)
        The stored voxels.
    layout : StackLayout
        Their spans.
    shape : tuple of int
        The dense stack's ``(nk', nj', ni')``.

    Attributes
    ----------
    values : wp.array(dtype=wp.vec4)
        The stored voxels, flat (its capacity may exceed ``total``: a buffer reused for a TF change).
    layout : StackLayout
        The spans.
    base : wp.array(dtype=int)
        ``nk' nj'`` per row the flat index of its column 0 (``values[base[r] + i']``).
    lo, hi : numpy.ndarray
        int32 ``(nk', nj')``: the stored columns per row.
    total : int
        The stored voxels.
    shape : tuple
        The dense stack's ``(nk', nj', ni')``.
    """

    def __init__(self, values, layout, shape):
        self.values, self.layout = values, layout
        self.shape = tuple(shape)

    @property
    def base(self):
        """``layout.w_base``: per row the flat index of its column 0."""
        return self.layout.w_base

    @property
    def lo(self):
        """``layout.lo``: the first stored column per row."""
        return self.layout.lo

    @property
    def hi(self):
        """``layout.hi``: the last stored column per row."""
        return self.layout.hi

    @property
    def total(self):
        """``layout.total``: the stored voxels."""
        return self.layout.total

    @property
    def ptr(self):
        """The address of the stored voxels (the same for a stack rebuilt in place)."""
        return self.values.ptr

    @property
    def nbytes(self):
        """Bytes of the stored voxels (16 per voxel)."""
        return 16 * self.total

    def numpy(self):
        """The dense ``(nk', nj', ni', 4)`` float32 stack (0 outside the spans), for tests and inspection."""
        nk, nj, ni = self.shape
        out = np.zeros((nk * nj, ni, 4), np.float32)
        flat = self.values.numpy().reshape(-1, 4)
        lo, hi, base = self.lo.ravel(), self.hi.ravel(), self.base.numpy().ravel()
        for r in np.nonzero(hi >= lo)[0]:
            out[r, lo[r]:hi[r] + 1] = flat[base[r] + lo[r]:base[r] + hi[r] + 1]
        return out.reshape(nk, nj, ni, 4)
