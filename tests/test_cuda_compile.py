"""The CUDA code compiles, without a GPU: Warp's NVRTC turns kernel modules into PTX on a CPU-only host.

CI has no GPU, so nothing here runs on one; what it proves is that Warp's CUDA code generation and
warpvol's native snippets (``wp.func_native``, written for the CPU's compiler) compile for CUDA too,
which a GPU user would otherwise find out at their first launch.

- A probe module whose kernel calls every warpvol native snippet compiles for ``sm_86`` (and so does
  the CPU: the probe's launch is also run on the CPU, where each snippet must act as documented).
- A few small warpvol modules compile through ``kernel_store.cuda_compile`` (the check the release
  runs over every module: ``python -m warpvol.kernel_store cuda-check``, 2-6 minutes of NVRTC on
  the 2-core machine, too long for the suite).
- A wrong ``arch`` is a ``ValueError`` naming the valid ones.

Skipped where Warp finds no NVRTC (``wp.get_cuda_supported_archs()`` empty).
"""

import sys

import numpy as np
import pytest
import warp as wp

from warpvol import kernel_store
from warpvol.kernels import flat_loads, gradient_volume, sample_derivative, sampling_interior, solid_blocks
from warpvol.renderers import opacity_table, shearwarp_setup_kernel, shearwarp_tiles_kernel

wp.set_module_options({"enable_backward": False})

ARCH = 86


def _archs():
    wp.config.quiet = True
    return wp.get_cuda_supported_archs()


needs_nvrtc = pytest.mark.skipif(not _archs() or ARCH not in _archs(), reason="Warp has no NVRTC for sm_86 here")


@wp.kernel
def native_snippets_kernel(field: wp.array(dtype=float), g: wp.array(dtype=float), cells: wp.array(dtype=int),
                           dj: int, dk: int, out: wp.array(dtype=float), flags: wp.array(dtype=wp.uint8),
                           p0: wp.vec3, dp: wp.vec3, four: wp.array(dtype=wp.vec4), any_empty: wp.array(dtype=int),
                           packed: wp.array(dtype=wp.vec4), span_first: wp.array(dtype=int),
                           span_last: wp.array(dtype=int), source: wp.array(dtype=wp.vec4),
                           loaded: wp.array(dtype=wp.vec4), sw_inter: wp.array(dtype=wp.vec4),
                           sw_columns: wp.array(dtype=wp.vec4), sw_texels: wp.array(dtype=wp.vec4),
                           sw_pairs: wp.array(dtype=wp.vec2), sw_done: wp.array(dtype=wp.vec2i),
                           cf_spans: wp.array(dtype=int), cf_base: wp.array(dtype=int), cf_out: wp.array(dtype=wp.vec4),
                           cf_first: wp.array(dtype=int), cf_last: wp.array(dtype=int), cf_cells: wp.array(dtype=wp.vec4),
                           cf_ends: wp.array(dtype=wp.vec4), cf_pend: wp.array(dtype=wp.vec4i),
                           cr_out: wp.array(dtype=wp.vec4), cr_res: wp.array(dtype=wp.vec3i)):
    n = wp.tid()
    # shear-warp's classification of rows 4n .. 4n + 3 (voxels 4n .. 4n + 3, columns 0 and 1) from a 2-cell
    # table whose second cell is exact (SIMD lanes on the CPU, the scalar loop on CUDA)
    cf_pend[n] = shearwarp_setup_kernel.classify_four(field, flags, 0, 4 * n, 0, 0, 2, 4 * n, 1, cf_spans, cf_spans,
                                                      cf_base, cf_out, cf_first, cf_last, cf_cells, cf_ends, 0.0, 1.0,
                                                      2.0, 1, 0.2, 0.9, -wp.inf, wp.inf, 0)
    # shear-warp's classification of row n (voxels 2n, 2n + 1: columns 0 and 1, stride 1), the same table
    # (four columns a SIMD step on the CPU, the scalar loop on CUDA)
    cr_res[n] = shearwarp_setup_kernel.classify_run(field, flags, 0, 2 * n, 1, 0, 2, 2 * n, cr_out, 2, -1, cf_cells,
                                                    cf_ends, 0.0, 1.0, 2.0, 1, 0.2, 0.9, -wp.inf, wp.inf, 0)
    # shear-warp's four base-plane pixels 4n .. 4n + 3 (SIMD lanes on the CPU, the scalar loop on CUDA)
    sw_done[n] = shearwarp_tiles_kernel.composite_four(sw_inter, 4 * n, sw_columns, 4 * n, sw_texels, 0, 2, 1.0, 1.0,
                                                       1.0, 0.05, n % 2 == 0, 0.5, 0.5, sw_pairs, 100.0,
                                                       float(sw_pairs.shape[0] - 1), 0, 0.99)
    loaded[n] = flat_loads.vec4_at(source, 49 - n)  # a load by element index, no stride
    # row n: the first and last of field[n : n + 7] inside (0.2, 0.8) (a vectorised loop on the CPU)
    shearwarp_setup_kernel.span_plane_row(field, flags, 0, n, 7, 0.2, 0.8, 0, 0, 7, span_first, span_last, n, 7)
    sample_derivative.corners_prefetch(field, cells[n], dj, dk)  # a CPU cache hint, empty on CUDA
    sample_derivative.corners_prefetch(g, cells[n] + 1000000, dj, dk)  # off the array: no fault
    out[n] = field[cells[n]]
    t = wp.vec4(float(n), float(n) + 0.25, float(n) + 0.5, float(n) + 0.75) * 0.05
    four[n] = sampling_interior.sample_interior_four(field, p0, dp, t, dj, dk)  # SIMD lanes on the CPU
    any_empty[n] = solid_blocks.interior_four_flags(flags, p0, dp, t, 0.5, 3, 3, 2)
    sampling_interior.prefetch_interior_four(field, p0, dp, t, dj, dk)  # a CPU cache hint, empty on CUDA
    sampling_interior.prefetch_interior_four(g, p0, dp, t * 50.0, dj, dk)  # off the array: no fault
    gradient_volume.prefetch_packed_four(packed, p0, dp, t, dj, dk)  # a CPU cache hint, empty on CUDA
    gradient_volume.prefetch_packed_four(packed, p0, dp, t * 50.0, dj, dk)  # off the array: no fault


@needs_nvrtc
def test_native_snippets_compile_for_cuda(tmp_path):
    paths = wp.compile_aot_module(sys.modules[__name__], arch=ARCH, module_dir=tmp_path, use_ptx=True)
    ptx = [p for p in map(str, paths) if p.endswith(".ptx")]
    assert len(ptx) == 1, paths
    text = open(ptx[0], encoding="utf-8").read()
    assert "native_snippets_kernel" in text and ".entry" in text  # the kernel's entry point is in the PTX


def test_native_snippets_run_on_the_cpu():
    """The same kernel on the CPU: the prefetches (``corners_prefetch``, ``prefetch_interior_four``,
    ``prefetch_packed_four``, also at addresses far off the array) read nothing into a value, so
    ``out`` is the field at the cells exactly and ``g`` and ``packed`` stay 0; ``vec4_at`` reads the
    element it names (reversed order, tolerance 0); ``span_plane_row``'s
    first and last columns are numpy's (exact); the four-lane sample and flags are those of the scalar functions
    (tests/test_sampling_interior.py holds the bit-for-bit comparison), here non-trivial: finite
    samples inside the field's range, and an empty flag found where one cell is empty (tolerance 0); shear-warp's
    ``composite_four`` composites four transparent pixels (counts exact; tests/test_shearwarp_tiles.py holds its
    bit-for-bit comparison); ``classify_four`` classifies from a 2-cell table as numpy's float32 does
    (tolerance 0; tests/test_shearwarp_setup.py holds the comparison with the scalar kernel)."""
    rng = np.random.default_rng(1)
    field_np = rng.random(5 * 6 * 7).astype(np.float32)
    cells_np = rng.integers(0, field_np.size - 1 - 7 - 42, 50).astype(np.int32)
    field = wp.array(field_np, dtype=float, device="cpu")
    g = wp.zeros(field_np.size, dtype=float, device="cpu")
    out = wp.zeros(50, dtype=float, device="cpu")
    flags_np = np.zeros(3 * 3 * 2, np.uint8)
    flags_np[0] = 1  # cell (0, 0, 0): the points near the ray's start
    four = wp.zeros(50, dtype=wp.vec4, device="cpu")
    packed = wp.zeros(field_np.size, dtype=wp.vec4, device="cpu")
    any_empty = wp.zeros(50, dtype=int, device="cpu")
    source_np = rng.standard_normal((50, 4)).astype(np.float32)
    loaded = wp.zeros(50, dtype=wp.vec4, device="cpu")
    span_first, span_last = wp.zeros(50, dtype=int, device="cpu"), wp.zeros(50, dtype=int, device="cpu")
    p0, dp = wp.vec3(0.5, 0.5, 0.5), wp.vec3(0.8, 0.7, 0.5)  # inside the 7 x 6 x 5 grid for t in [0, 2.5]
    sw_inter = wp.zeros(200, dtype=wp.vec4, device="cpu")
    sw_columns_np = np.tile(np.float32([3.0, 0.75, 0.25, 0.5]), (200, 1))
    sw_texels_np = (rng.random((8, 4)) * 20.0 + 1.0).astype(np.float32)
    nodes = wp.array(opacity_table.build(opacity_table.DEFAULT_OPACITY_TOLERANCE)["nodes"], dtype=float, device="cpu")
    sw_done = wp.zeros(50, dtype=wp.vec2i, device="cpu")
    cf_cells_np = np.float32([[0.5, 1.0, 1.5, 2.0], [0.25, 0.5, 0.75, 1.0], [0, 0, 0, -1], [0, 0, 0, 0]]
                             + [[0, 0, 0, 0]] * 6)  # the guard cells: ends (here 0) and 0
    cf_out = wp.array(np.full((400, 4), 7.0, np.float32), dtype=wp.vec4, device="cpu")
    cf_first, cf_last = wp.full(200, 2, dtype=int, device="cpu"), wp.full(200, -1, dtype=int, device="cpu")
    cf_pend = wp.zeros(50, dtype=wp.vec4i, device="cpu")
    cr_out = wp.array(np.full((100, 4), 7.0, np.float32), dtype=wp.vec4, device="cpu")
    cr_res = wp.zeros(50, dtype=wp.vec3i, device="cpu")
    wp.launch(native_snippets_kernel, dim=50, device="cpu",
              inputs=[field, g, wp.array(cells_np, dtype=int, device="cpu"), 7, 42, out,
                      wp.array(flags_np, dtype=wp.uint8, device="cpu"), p0, dp, four, any_empty, packed,
                      span_first, span_last, wp.array(source_np, dtype=wp.vec4, device="cpu"), loaded, sw_inter,
                      wp.array(sw_columns_np, dtype=wp.vec4, device="cpu"),
                      wp.array(sw_texels_np, dtype=wp.vec4, device="cpu"),
                      shearwarp_tiles_kernel.table_pairs(wp, nodes, "cpu"), sw_done,
                      wp.array(np.zeros(200, np.int32), dtype=int, device="cpu"),  # spans [0, 0]: column 0 of 2
                      wp.array(np.arange(200, dtype=np.int32) * 2, dtype=int, device="cpu"), cf_out, cf_first,
                      cf_last, wp.array(cf_cells_np, dtype=wp.vec4, device="cpu"),
                      wp.array(np.zeros((2, 4), np.float32), dtype=wp.vec4, device="cpu"), cf_pend, cr_out, cr_res])
    # classify_four: x in (0.2, 0.5) from cell 0 (v_0 + f dv_0, f = 2 x, float32), in [0.5, 0.9) handed back
    # (bit 0: column 0), else a stored 0; column 1 lies outside the span (unstored); exact
    x = field_np[:200]
    t = (x - np.float32(0.0)) * np.float32(2.0)
    table = (x > np.float32(0.2)) & (t < np.float32(1.0))
    pending = (x > np.float32(0.2)) & (x < np.float32(0.9)) & ~table
    want = np.where(table[:, None], cf_cells_np[0] + t[:, None] * cf_cells_np[1], np.float32(0.0))
    got = cf_out.numpy().reshape(200, 2, 4)
    np.testing.assert_array_equal(got[~pending, 0], want[~pending])
    assert (got[pending, 0] == 7.0).all() and (got[:, 1] == 7.0).all()
    np.testing.assert_array_equal(cf_pend.numpy().ravel(), pending.astype(np.int32))
    np.testing.assert_array_equal(cf_first.numpy(), np.where(table, 0, 2))
    np.testing.assert_array_equal(cf_last.numpy(), np.where(table, 0, -1))
    assert table.any() and pending.any() and (~table & ~pending).any()
    # classify_run: row n's columns 0, 1 are voxels 2n, 2n + 1, both in the span, classified as above
    got = cr_out.numpy()
    np.testing.assert_array_equal(got[~pending[:100]], want[:100][~pending[:100]])
    assert (got[pending[:100]] == 7.0).all()
    res = cr_res.numpy()
    tab2, pend2 = table[:100].reshape(50, 2), pending[:100].reshape(50, 2)
    np.testing.assert_array_equal(res[:, 0], pend2[:, 0] * 1 + pend2[:, 1] * 2)
    np.testing.assert_array_equal(res[:, 1], np.where(tab2[:, 0], 0, np.where(tab2[:, 1], 1, 2)))
    np.testing.assert_array_equal(res[:, 2], np.where(tab2[:, 1], 1, np.where(tab2[:, 0], 0, -1)))
    # composite_four: every pixel (alpha 0) takes its sample (kappa > 0) and is composited, none opaque
    np.testing.assert_array_equal(sw_done.numpy(), np.tile([4, 0], (50, 1)))
    composited = sw_inter.numpy()
    assert np.all(np.isfinite(composited)) and np.all(composited > 0) and np.all(composited[:, 3] < 0.99)
    np.testing.assert_array_equal(loaded.numpy(), source_np[::-1])
    np.testing.assert_array_equal(out.numpy(), field_np[cells_np])
    assert not g.numpy().any() and not packed.numpy().any()
    f4 = four.numpy()
    assert np.all(np.isfinite(f4)) and f4.min() >= field_np.min() and f4.max() <= field_np.max()
    assert any_empty.numpy()[0] != 0  # t = 0: the point (0.5, 0.5, 0.5) lies in the empty cell
    rows = np.lib.stride_tricks.sliding_window_view(field_np, 7)[:50]
    inside = (rows > np.float32(0.2)) & (rows < np.float32(0.8))
    assert inside.any(axis=1).all() and not inside.all()
    np.testing.assert_array_equal(span_first.numpy(), np.argmax(inside, axis=1))  # the shear-warp span pass
    np.testing.assert_array_equal(span_last.numpy(), 6 - np.argmax(inside[:, ::-1], axis=1))


@needs_nvrtc
def test_small_modules_compile_for_cuda(tmp_path):
    names = ["warpvol.kernels.macrocells", "warpvol.renderers.shearwarp_tiles_kernel",
             "warpvol.renderers.splatting_sum_kernel",
             "warpvol.renderers.cell_grid_kernel"]  # a native loop with a scalar CUDA branch
    seconds = kernel_store.cuda_compile(names, arch=ARCH, dest=tmp_path, progress=False)
    assert sorted(seconds) == sorted(names)
    assert len(list(tmp_path.rglob("*.ptx"))) == len(names)


@needs_nvrtc
def test_cuda_compile_rejects_an_unknown_arch():
    with pytest.raises(ValueError, match="arch must be one of"):
        kernel_store.cuda_compile(["warpvol.kernels.macrocells"], arch=1, progress=False)
