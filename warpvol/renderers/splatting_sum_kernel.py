"""Splatting's default loop in a kernel of its own: the plain sheet sum with the radial footprint table.

The default render (an integrating model, ``splat_mode="sheet_buffer"``, no early termination,
``footprint="table"``) needs none of the general ``splatting_kernel.splat_kernel``'s per-pixel mode
switches, pixel frames or projection buffers. In that kernel the compiler kept the loop's invariants
on the stack (register pressure of the whole kernel); here the same arithmetic, in the same order,
runs with fewer live values:

- the same per-voxel set-up (projection, footprint bounds, the vectors ``m0, ap, bp`` of
  ``splatting_footprint.footprint_vectors``, the row spans of wide footprints);
- per pixel ``u = |m0 + ap dx + bp dy|^2 / |n|^2``, and where ``u < R^2`` the radial table's linear
  lookup ``g = g_i (1 - f) + g_{i+1} f`` (Warp's ``lerp``, term by term) read as one pair
  ``(g_i, g_{i+1})`` (:func:`radial_pairs`: one load instead of two), added to the sheet as
  ``sheet += (g / |q|) (w kappa c, w kappa)``;
- ``while`` loops over the footprint's rows and columns (Warp's ``range`` also tests the step's sign
  on every iteration);
- pixel and table indices taken as ``max(i, 0)`` (they are never negative): Warp's ``a[i]`` wraps a
  negative ``i`` (``i += shape``, four instructions a load); with the ``max`` the compiler drops the
  wrap and walks a footprint row by pointer increments instead of an index multiply;
- narrow footprints (the forward-difference rows below) in a loop of their own: every row spans the
  box's columns, and the next row's start values ``(|v_0|^2, d_0)`` are computed before this row's
  pixels (the same arithmetic, so the same bits), off the path that a mispredicted exit of the pixel
  loop throws away;
- the sheet composited over the box (first and last row and column) that the band's footprints
  reached in this sheet, not over per-row ranges updated on every footprint row (a pixel no footprint
  reached holds 0 and composites nothing).

Where the time goes (single thread, 128^3 bench scene at 256^2: 25.2 M footprint evaluations, 70 %
inside the kernel; 1.22 M footprint pieces of 4.3 rows of 4.8 pixels; 1.39 M voxel visits, 4 %
transparent, 8 % culled by the band), measured before the three changes above by removing parts:
about half the pixel loop (18 cycles an evaluation), a quarter the rows' set-up (44 cycles a row), a
fifth the voxel traversal, projection and box, under 5 % the compositing. Single-thread CPU time
new / old, interleaved in one process at load 7-9 on 2 cores: 0.88 at 128^3 -> 256^2 (median of 13,
minima 0.86), 0.79 at 256^3 -> 512^2 (median of 5, minima 0.88); at 2 threads, wall, 0.79 at 256^3 ->
512^2 (median of 7, per round 0.71-0.83; ``splatting`` module docstring). Tried without a measurable gain:
four pixels per step in ``vec4`` lanes (LLVM scalarised them again), a branch-free loop (the outside
pixels then pay the lookup; with the changes above 1.15 x slower), exact row spans for narrow
footprints (``splatting.SPAN_MIN_WIDTH``), the next voxel's projection and box computed before the
current footprint, 64-row bands (``splatting.BAND_ROWS``: 1.06 pieces a voxel instead of 1.12;
adopted in session 17, below).

Forward differences (``splatting.FORWARD_DIFFERENCES``, on by default). Along a footprint row the
vector ``v_k = v_0 + k a`` (``a = ap``, one pixel) is affine in the column, so ``D_k = |v_k|^2`` is a
quadratic: ``D_{k+1} = D_k + d_k``, ``d_{k+1} = d_k + 2 |a|^2``, ``d_0 = 2 v_0 . a + |a|^2``: two
additions per pixel instead of three multiply-adds and a dot product (``u = D_k / |n_k|^2`` keeps its
per-pixel ``1 / |n|^2``). Rows of footprints narrower than ``splatting.SPAN_MIN_WIDTH`` take it (the
wide ones, on their spans, keep the per-pixel ``u``). Error, with ``eps = 2^-24``, ``n`` the row's
pixels, ``M = max_{k <= n} D_k = max(D_0, D_n)`` (``D`` is convex in ``k``) and so ``|v_0|^2 <= M``,
``n |a| <= 2 sqrt(M)``, ``|a|^2 <= 4 M / n^2``, ``|d_k| <= 12 M / n``: the dot products err by
``gamma_3`` of ``|v_0| |a|``, ``|a|^2``, ``|v_0|^2`` (Cauchy-Schwarz), so ``d_0`` by ``36 eps M / n``,
every step of ``d`` adds ``36 eps M / n`` (``2 gamma_3 |a|^2`` and one rounding), and every step of
``D`` ``|d_k - d_k*| + eps M``; summed, ``|D_k - D_k*| <= eps M (3 + k + 18 k (k + 1) / n) <= (19 n
+ 21) eps M`` for ``k <= n``, and the product with ``1 / |n_k|^2`` one rounding more:
``|u_k - u_k*| <= (19 n + 22) eps M max_k 1 / |n_k|^2`` (:func:`difference_error_bound`; ``eps``
widened by ``2^-10`` for the second-order terms). The kernel takes the largest over its rows, with
the image's largest ``1 / |n|^2`` (``img.info["u_difference_bound"]``, index units^2), and since
``|g'| <= |g'(0)|`` the footprint moves by at most ``|g'(0)| / g(0)`` times that relative to its
peak (``img.info["footprint_difference_bound"]``, next to the table's ``footprint_error_bound``;
1.4e-4 on the 128^3 bench scene at 256^2, where the image moved by at most 3e-7).
``tests/test_splatting.py`` checks the recurrence against ``u*`` in float64 and the image against the
per-pixel ``u`` within that bound.

Down the rows and the line lookup (session 11, within the bound below). A narrow footprint's box
starts every row at its first column ``ca``, so the row starts ``v_j = v_0 + j b`` (``b = bp``, one
row) are affine in the row too: ``D_j = |v_j|^2`` by ``D_{j+1} = D_j + E_j``, ``E_{j+1} = E_j + 2 |b|^2``,
``E_0 = 2 v_0 . b + |b|^2``, and the column slope ``d_{j+1} = d_j + 2 a . b`` (three additions a row
instead of a vector multiply-add and two dot products). The error analysis above, run down the
first column with ``M`` now the largest ``|v|^2`` over the footprint's box (``|v|^2`` is convex, so
``m |b| <= 2 sqrt(M)`` for ``m`` rows), gives ``|D_j - D_j*| <= eps M (3 + j + 18 j (j + 1) / (m - 1))``
and ``|d_j - d_j*| <= (60 + 12 j) eps M / n`` (``2 a . b`` errs by ``24 eps M / (n (m - 1))``, each step's
rounding by ``12 eps M / n``), and along the row ``|D_jk - D_jk*| <= |D_j - D_j*| + k |d_j - d_j*| + eps M
(k + 18 k (k - 1) / n)``; summed over ``j < m``, ``k <= n``: ``(19 n + 31 m + 32) eps M``, and ``u`` one
rounding more, ``(19 n + 31 m + 33) eps M max 1 / |n|^2`` (``(19 n + 22)`` for a footprint of one row;
:func:`difference_error_bound`, ``u*`` now from the footprint's float32 ``v_0``, ``a``, ``b``). The
recurrence starts at the footprint's first image row, not its band's (rows above the band are
stepped without pixels), so any band height gives the same bits, and the kernel takes ``M`` as the
largest of the box's four corners (the first row's end from ``n d_0 + n (n - 1) |a|^2``; the float32
values are within ``eps`` times the bound's ``c`` of the real ones, far inside the widening). The
pixels of those rows read the table as lines (:func:`radial_lines`): ``g = a_i + b_i x`` with
``x = u (n - 1) / R^2``, one load, a multiply and an add instead of the lerp's ``f = x - i``, ``1 - f``
and two products; within :func:`lookup_error_bound` (1.3e-7 of the peak) of the real linear
interpolant of the nodes, added to ``img.info["footprint_difference_bound"]`` (3.4e-4 on the 128^3
bench scene at 256^2; the image moves by at most 3.6e-7 against the per-pixel ``u``). Tested: both
recurrences against float64 (``tests/test_splatting.py``: the largest error 0.060 of the bound on
8000 footprints), the line lookup against float64 (0.52 of its bound), the image against the
per-pixel ``u`` within the recorded bound. Single-thread CPU time new / old, the bench scene, the
old and new ``splatting`` modules alternating in one process at load 5-11 on 2 cores: 0.88 at 96^3 ->
192^2 (median of 15 rounds, per round 0.79-0.97), 0.84 at 256^3 -> 512^2 (of 5, 0.63-1.07; the
``splatting`` module docstring has the two-thread numbers). Tried without a measurable gain: the row spans of
the bounding conic for narrow footprints too (30 % fewer evaluations, but the outside pixels cost
little and the per-row span more: 1.37-1.55 x slower), a branch-free pixel loop over a padded
table, row offsets by increments, two rows per pixel loop (the same bits; 0.94 per round, minima 1.01;
out of line, session 17 below, it pays).

Compile-time strides (session 11, bit for bit). A ``wp.array`` kernel argument is read with its runtime
stride (a multiply per load); the kernel reads ``packed``, ``run_start``, ``pairs``, ``lines``, ``runs``,
``ray_scales`` and ``sheet`` through local arrays built from their addresses (``wp.array(ptr=..., shape=...,
dtype=...)``, the launcher passes ``a.ptr`` and checks ``a.is_contiguous``), whose element stride the compiler
knows: ``imul`` in the module's object code 31 -> 20. Single-thread CPU time new / old, the whole render, the
two ``splatting`` modules alternating in one process at load 2-6 on 2 cores: 0.90 at 128^3 -> 256^2 (median
of 11 rounds, per round 0.71-0.94, every round faster; of 15 more, 0.89, 0.56-1.13), 0.91 at 256^3 -> 512^2
(of 11, 0.69-1.20; an earlier 5 rounds gave 1.02, 0.87-1.18).

Voxel indices by additions (session 12, bit for bit). ``voxel_index`` writes ``s, r, q`` into a
``vec3i`` at run-time axes: three 4-byte stack stores read back as one 8-byte load, a failed store
forward for every voxel and every sheet row. The kernel now forms a row's base as ``s e_sheet + r e_row``
and a voxel as ``base + q e_col`` (unit vectors built once; integers times 0 or 1 plus integers, the
same floats), and reads ``packed`` at ``max(i, 0)`` like the other indices. Single-thread kernel CPU
new / old, the bench scene at 64^3 -> 128^2, the two versions alternating in separate processes at
load 5-10 on 2 cores, each process's minimum of 30 renders: 0.955 for the voxel (median of 8 processes
each), 0.94 more for the row (of 6-7; every new minimum below every old one). The pixel loop is
unchanged (objdump: 35 instructions a pixel inside the footprint, 12 outside, five of them reloads
of spilled loop invariants from the stack).

Out of line, two rows side by side (session 17, bit for bit). A profile (``perf record -e cpu-clock``, one
thread, the module built with line tables in a scratch ``WARP_CACHE_PATH``, JIT addresses mapped onto its
object: 256^3 -> 512^2 bench scene) put 70 % of the kernel in the narrow footprints' pixel loop, whose
invariants (the ``ray_scales``, ``lines`` and ``sheet`` bases, ``u_max``, ``radial_scale``) were reloaded from
the stack at every pixel (the whole kernel's register pressure) and whose vec4 sheet add was two 8-byte
loads and stores. Those rows now run in :func:`stepped_rows`, a ``wp.func_native`` whose CPU body is a
``noinline`` static member of a local struct (its own registers; one call a footprint), the sheet's vec4
one 16-byte load, lane-wise multiply and add, and store (the same float32 operations: lanes are
independent), and two rows of the footprint side by side in one column loop, each with its own
recurrence (rows ``j`` and ``j + 1`` write different pixels, so the order of their sheet adds changes
nothing; one row waits on its own additions only). Compiled for CUDA the body is the single-row loop in
scalar code. One float32 operation a statement: nothing is contracted into a multiply-add. And the
voxel's projection and box extents (:func:`project_voxel`) are computed one voxel ahead, so their
divisions' latency overlaps the current footprint. After them the rows take about half of the kernel,
the projection (four divisions a voxel) about a sixth, the rest of a footprint's set-up a tenth, the
sheet compositing 6 %. Tried and dropped (the same bits): a branch-free pixel (every pixel's lookup and
add, masked: 1.72 s against 0.98 s a frame), the pixels with ``u < u_max`` listed first and then added in a
second loop (1.16 s), four rows side by side (0.985 s against 0.98 s), a ``switch`` over the row's length
instead of the column loop (1.03 s against 0.94 s).

With ``FORWARD_DIFFERENCES = False`` (every ``u`` per pixel, the pairs' lerp) the image is bit-identical
to ``splat_kernel``'s (``tests/test_splatting.py`` renders both, ``splatting.LEAN_SUM``); either way it
is bit-identical for any thread count. The per-voxel set-up is repeated from there (a shared
``@wp.func`` would put the general kernel's switches back into this loop).
"""

import numpy as np
import warp as wp

from ..kernels.classification import opacity
from ..kernels.geometry import clip_keeps
from ..kernels.optical_models import composite_model
from .splatting_footprint import footprint_vectors
from .splatting_kernel import SplatParams, column_range, face_weight, project_voxel
from .splatting_spans import span_columns, span_conic, span_rows

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

#: the float32 unit roundoff 2^-24, widened by 2^-10 for the second-order terms of the bound
DIFFERENCE_EPS = wp.constant(2.0 ** -24 * (1.0 + 2.0 ** -10))


def difference_error_bound(n, dsq_first, dsq_end, rs_high, rows=1):
    """The bound the kernel records for one forward-difference row: ``|u - u*| <= c eps
    max(|v_0|^2, |v_n|^2) max_k 1 / |n_k|^2`` with ``c = 19 n + 22`` for a footprint of one row and
    ``c = 19 n + 31 m + 33`` for one of ``m >= 2`` rows (module docstring), ``u*`` the value of
    ``|v_0 + j b + k a|^2 / |n_k|^2`` in real arithmetic from the footprint's float32 ``v_0``, ``a``, ``b``.

    Parameters
    ----------
    n : int
        Pixels in the row.
    dsq_first, dsq_end : float
        ``|v_0|^2`` and the recurrence's ``|v_n|^2`` (one step past the last pixel); with ``m`` rows the
        largest of them over the footprint's rows.
    rs_high : float
        The row's largest ``1 / |n_k|^2`` (the kernel takes the image's).
    rows : int, optional
        ``m``, the footprint's rows (default 1).
    """
    eps = 2.0 ** -24 * (1.0 + 2.0 ** -10)
    c = 19.0 * n + 22.0 if rows <= 1 else 19.0 * n + 31.0 * rows + 33.0
    return c * eps * max(dsq_first, dsq_end) * rs_high


def radial_lines(wp_module, radial, device):
    """The radial table's cells as lines ``(a_i, b_i)``, ``g = a_i + b_i x`` on ``i <= x < i + 1``
    (``x = u (n - 1) / R^2``): ``b_i = g_{i+1} - g_i``, ``a_i = g_i - i b_i`` in float64 from the float32
    nodes, stored in float32 (:func:`lookup_error_bound`).

    Parameters
    ----------
    wp_module : module
        The ``warp`` module.
    radial : warp.array
        ``splatting_footprint.radial_table``, ``n`` nodes.
    device : str
        The Warp device.

    Returns
    -------
    warp.array
        ``vec2`` ``(n - 1,)``.
    """
    nodes = radial.numpy().astype(np.float64)
    slope = nodes[1:] - nodes[:-1]
    lines = np.stack([nodes[:-1] - np.arange(len(slope)) * slope, slope], axis=1)
    return wp_module.array(lines.astype(np.float32), dtype=wp_module.vec2, device=device)


def lookup_error_bound(nodes):
    """Largest distance of the float32 line lookup ``fl(a_i + fl(b_i x))`` (:func:`radial_lines`) from
    the real linear interpolant of the float32 nodes on ``[i, i + 1)``, relative to the peak ``g_0``:
    ``max_i eps (|a_i| + 2 (i + 1) |b_i| + max(g_i, g_{i+1})) / g_0`` (the stored ``a_i``, ``b_i`` and
    the product err by ``eps`` of ``|a_i|``, ``|b_i| x`` and ``|b_i| x``, the sum by ``eps`` of the
    value; ``eps = 2^-24`` widened by ``2^-10``): 1.3e-7 for the default table at any radius.

    Parameters
    ----------
    nodes : numpy.ndarray
        The radial table's ``n`` float32 nodes.
    """
    g = np.asarray(nodes, dtype=np.float64)
    slope = g[1:] - g[:-1]
    i = np.arange(len(slope))
    cells = np.abs(g[:-1] - i * slope) + 2.0 * (i + 1) * np.abs(slope) + np.maximum(g[:-1], g[1:])
    return float(2.0 ** -24 * (1.0 + 2.0 ** -10) * cells.max() / g[0])


def radial_pairs(wp_module, radial, device):
    """The radial table as ``(g_i, g_{i+1})`` pairs, one per cell (the same float32 values).

    Parameters
    ----------
    wp_module : module
        The ``warp`` module.
    radial : warp.array
        ``splatting_footprint.radial_table``, ``n`` nodes.
    device : str
        The Warp device.

    Returns
    -------
    warp.array
        ``vec2`` ``(n - 1,)``.
    """
    nodes = radial.numpy()
    return wp_module.array(np.stack([nodes[:-1], nodes[1:]], axis=1), dtype=wp_module.vec2, device=device)


def lookup_limit(radius, radial_scale, nodes):
    """The ``u_max`` of :func:`splat_sum_kernel`: ``min(R^2, t)`` in float32, ``t`` the least float32
    ``u`` whose cell coordinate ``x = fl(u * radial_scale)`` reaches the last node ``n - 1``; None
    when the last node is not 0 (then the clamps of ``footprint_radial`` matter).

    For ``u < u_max`` the cell index ``int(x)`` is at most ``n - 2`` and ``x - i < 1``, so the clamps
    ``min(int(x), n - 2)`` and ``min(x - i, 1)`` of ``splatting_footprint.footprint_radial`` change
    nothing; for ``t <= u < R^2`` that lookup gives ``g_{n-1} = g(R^2) = 0`` exactly, so skipping
    those pixels leaves every sheet sum unchanged (adding 0 is exact; the sums are never -0).

    Parameters
    ----------
    radius : float
        The kernel radius ``R`` (``SplatParams.radius``).
    radial_scale : float
        ``SplatParams.radial_scale``, ``(n - 1) / R^2``.
    nodes : numpy.ndarray
        The radial table's ``n`` float32 nodes.
    """
    r2 = np.float32(radius) * np.float32(radius)
    scale = np.float32(radial_scale)
    last = np.float32(len(nodes) - 1)
    t = np.float32(last / scale)
    while t > 0 and np.float32(t * scale) >= last:
        t = np.nextafter(t, np.float32(0.0))
    while np.float32(t * scale) < last:
        t = np.nextafter(t, np.float32(np.inf))
    if t < r2 and nodes[-1] != 0.0:
        return None
    return float(min(r2, t))


#: The rows' loop one row at a time, the kernel's former statements (one float32 operation a statement:
#: nothing is contracted into a multiply-add), for CUDA; ``ADD`` adds ``length * weighted`` to pixel ``pix``.
_ROWS_LOOP = r"""
    float dsq_next = dsq_start;
    float d1_next = d1_start;
    float e1_next = e1_start;
    float dsq = dsq_next;
    float dsq0 = dsq_next;
    for (int row = ra; row <= rb; ++row) {
        dsq = dsq_next;
        float d1 = d1_next;
        dsq0 = dsq;
        dsq_next = dsq + e1_next;
        e1_next = e1_next + bb2;
        d1_next = d1 + ab2;
        int pix = row * width + ca;
        const int pix_end = pix + n_px;
        for (; pix < pix_end; ++pix) {
            const float u = dsq * rsp[pix][0];
            if (u < u_max) {
                const float x = u * radial_scale;
                int i = (int)x;
                i = i > 0 ? i : 0;
                float length = lnp[i][1] * x;
                length = lnp[i][0] + length;
                length = length * rsp[pix][1];
                ADD
            }
            dsq = dsq + d1;
            d1 = d1 + aa2;
        }
    }
    return wp::vec2(dsq0, dsq);
"""

#: The CPU's loop, the same statements: two rows side by side (rows ``j``, ``j + 1`` write different pixels,
#: so the order of their sheet adds changes nothing), each with its own recurrence, so neither waits on the
#: other's additions; the vec4 add in one 16-byte load, lane-wise multiply and add, and store.
_ROWS_PAIRS = r"""
  static __attribute__((always_inline)) inline void pixel(const wp::vec2* __restrict__ rsp,
      const wp::vec2* __restrict__ lnp, wp::vec4* __restrict__ shp, int pix, float dsq, float u_max,
      float radial_scale, v4f w) {
    const float u = dsq * rsp[pix][0];
    if (u < u_max) {
      const float x = u * radial_scale;
      int i = (int)x;
      i = i > 0 ? i : 0;
      float length = lnp[i][1] * x;
      length = lnp[i][0] + length;
      length = length * rsp[pix][1];
      v4f acc;
      __builtin_memcpy(&acc, shp + pix, 16);
      const v4f add = length * w;
      acc = acc + add;
      __builtin_memcpy(shp + pix, &acc, 16);
    }
  }
  static __attribute__((noinline)) wp::vec2 run(const wp::vec2* __restrict__ rsp, const wp::vec2* __restrict__ lnp,
      wp::vec4* __restrict__ shp, int width, int ra, int rb, int ca, int n_px, float dsq_start,
      float d1_start, float e1_start, float aa2, float bb2, float ab2, float u_max, float radial_scale,
      v4f w) {
    float dsq_next = dsq_start;
    float d1_next = d1_start;
    float e1_next = e1_start;
    float dsq = dsq_next;
    float dsq0 = dsq_next;
    int row = ra;
    for (; row < rb; row += 2) {
      float dsq_a = dsq_next;
      float d1_a = d1_next;
      dsq_next = dsq_a + e1_next;
      e1_next = e1_next + bb2;
      d1_next = d1_a + ab2;
      float dsq_b = dsq_next;
      float d1_b = d1_next;
      dsq0 = dsq_b;
      dsq_next = dsq_b + e1_next;
      e1_next = e1_next + bb2;
      d1_next = d1_b + ab2;
      const int pix_a = row * width + ca;
      const int pix_b = pix_a + width;
      for (int k = 0; k < n_px; ++k) {
        pixel(rsp, lnp, shp, pix_a + k, dsq_a, u_max, radial_scale, w);
        pixel(rsp, lnp, shp, pix_b + k, dsq_b, u_max, radial_scale, w);
        dsq_a = dsq_a + d1_a;
        d1_a = d1_a + aa2;
        dsq_b = dsq_b + d1_b;
        d1_b = d1_b + aa2;
      }
      dsq = dsq_b;
    }
    if (row == rb) {
      dsq = dsq_next;
      float d1 = d1_next;
      dsq0 = dsq;
      const int pix = row * width + ca;
      for (int k = 0; k < n_px; ++k) {
        pixel(rsp, lnp, shp, pix + k, dsq, u_max, radial_scale, w);
        dsq = dsq + d1;
        d1 = d1 + aa2;
      }
    }
    return wp::vec2(dsq0, dsq);
  }
"""

_STEPPED_ROWS = (
    "#if defined(__CUDA_ARCH__)\n"
    "const wp::vec2* rsp = ray_scales.data;\nconst wp::vec2* lnp = lines.data;\nwp::vec4* shp = sheet.data;\n"
    "{\n" + _ROWS_LOOP.replace("ADD", "shp[pix] = wp::add(shp[pix], wp::mul(length, weighted));") + "}\n"
    "#else\n"
    "// Out of line, with its own registers (inlined, the kernel's register pressure spilled the loop's\n"
    "// invariants); the sheet's vec4 as one 16-byte load, lane-wise multiply and add, and store.\n"
    "typedef float v4f __attribute__((vector_size(16)));\n"
    "struct rows {\n" + _ROWS_PAIRS + "};\n"
    "const v4f w = {weighted[0], weighted[1], weighted[2], weighted[3]};\n"
    "return rows::run(ray_scales.data, lines.data, sheet.data, width, ra, rb, ca, n_px, dsq_start, d1_start,\n"
    "                 e1_start, aa2, bb2, ab2, u_max, radial_scale, w);\n"
    "#endif\n")


@wp.func_native(_STEPPED_ROWS)
def stepped_rows(sheet: wp.array(dtype=wp.vec4), ray_scales: wp.array(dtype=wp.vec2), lines: wp.array(dtype=wp.vec2),
                 width: int, ra: int, rb: int, ca: int, n_px: int, dsq_start: float, d1_start: float,
                 e1_start: float, aa2: float, bb2: float, ab2: float, u_max: float, radial_scale: float,
                 weighted: wp.vec4) -> wp.vec2:
    """The rows ``ra .. rb`` of a narrow footprint (columns ``ca .. ca + n_px - 1``) by forward differences:
    :func:`splat_sum_kernel`'s loop, the same float32 operations in the same order (the same bits).

    Row ``j`` starts at ``D = dsq_start + sum E``, ``E`` stepping by ``bb2`` from ``e1_start``, its column
    slope ``d`` by ``ab2`` from ``d1_start``; along a row ``D += d``, ``d += aa2``; a pixel with
    ``u = D / |n|^2 < u_max`` adds ``(a_i + b_i x) / |q| weighted`` (``x = u radial_scale``, the line
    ``lines[i]``, ``i = max(int(x), 0)``) to ``sheet``. On the CPU out of line (a ``noinline`` static member
    of a local struct, with registers of its own), two rows side by side, the sheet's vec4 added in one
    16-byte load and store (module docstring, session 17); compiled for CUDA the single-row loop.

    Parameters
    ----------
    sheet : wp.array(dtype=wp.vec4)
        The band's sheet buffer, ``H * W`` (contiguous; read and written).
    ray_scales : wp.array(dtype=wp.vec2)
        Per pixel ``(1 / |n|^2, 1 / |q|)`` (contiguous).
    lines : wp.array(dtype=wp.vec2)
        :func:`radial_lines` (contiguous).
    width : int
        Image columns ``W``.
    ra, rb : int
        The first and last image row (``ra <= rb``).
    ca, n_px : int
        The first column and the columns of every row.
    dsq_start, d1_start, e1_start : float
        Row ``ra``'s ``|v_0|^2``, column slope ``2 v_0 . a + |a|^2`` and row slope ``2 v_0 . b + |b|^2``.
    aa2, bb2, ab2 : float
        ``2 |a|^2``, ``2 |b|^2``, ``2 a . b``.
    u_max, radial_scale : float
        :func:`lookup_limit` and ``SplatParams.radial_scale``.
    weighted : wp.vec4
        ``(w kappa c, w kappa)`` of the voxel.

    Returns
    -------
    wp.vec2
        The last row's start ``D`` and the ``D`` one step past its last pixel (for the bound).
    """
    ...


@wp.kernel
def splat_sum_kernel(sp: SplatParams, packed: wp.array(dtype=wp.vec4), run_start: wp.array2d(dtype=int),
                     pairs: wp.array(dtype=wp.vec2), lines: wp.array(dtype=wp.vec2),
                     runs: wp.array2d(dtype=wp.vec2i),
                     ray_scales: wp.array(dtype=wp.vec2), u_max: float, differences: int, rs_max: float,
                     band_order: wp.array(dtype=int), band_offset: int,
                     sheet: wp.array(dtype=wp.vec4),
                     out_rgba: wp.array(dtype=wp.vec4),
                     splats: wp.array(dtype=int), footprints: wp.array(dtype=int), evaluations: wp.array(dtype=int),
                     u_bounds: wp.array(dtype=float),
                     packed_ptr: wp.uint64, run_start_ptr: wp.uint64, pairs_ptr: wp.uint64, lines_ptr: wp.uint64,
                     runs_ptr: wp.uint64, ray_scales_ptr: wp.uint64, sheet_ptr: wp.uint64):
    """One thread per band of image rows, as ``splat_kernel``, for the default sheet sum only.

    Parameters
    ----------
    sp : SplatParams
        The per-render settings and geometry (an integrating model, sheet buffers, no termination).
    packed : wp.array(dtype=wp.vec4)
        The classified runs (``pack_kernel``).
    run_start : wp.array2d(dtype=int)
        Their offsets per sheet row.
    pairs : wp.array(dtype=wp.vec2)
        :func:`radial_pairs` of the radial footprint table (the per-pixel ``u``).
    lines : wp.array(dtype=wp.vec2)
        :func:`radial_lines` of the same table (the forward-difference rows).
    runs : wp.array2d(dtype=wp.vec2i)
        Visible column runs per sheet row (``runs_kernel``).
    ray_scales : wp.array(dtype=wp.vec2)
        Per pixel ``(1 / |n|^2, 1 / |q|)`` (``pixel_rays_kernel``).
    u_max : float
        :func:`lookup_limit`: the pixels with ``u < u_max`` take a footprint, read without clamps.
    differences : int
        Nonzero: the rows of footprints narrower than ``sp.span_min_width`` take ``|v|^2`` by forward
        differences (:func:`difference_error_bound`); 0: every pixel its own ``|v|^2``.
    rs_max : float
        The largest ``1 / |n|^2`` of the image (``ray_scales``), for the bound.
    band_order : wp.array(dtype=int)
        The bands in launch order (``splatting_bands.band_order``); thread ``i`` renders band
        ``band_order[i]`` (any permutation gives the same image).
    band_offset : int
        The tile's first entry of ``band_order`` (bands of ``sp.band`` rows each).
    sheet : wp.array(dtype=wp.vec4)
        ``H * W`` sheet-buffer scratch.
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels.
    splats, footprints, evaluations : wp.array(dtype=int)
        Per band: voxels thrown (each counted in the band of its centre row), footprint pieces, and
        footprint evaluations at pixels.
    u_bounds : wp.array(dtype=float)
        Per band: the largest bound on ``|u - u*|`` over its forward-difference rows (0 when none).
    packed_ptr, run_start_ptr, pairs_ptr, lines_ptr, runs_ptr, ray_scales_ptr, sheet_ptr : wp.uint64
        The addresses of those arrays (all contiguous): the arrays built on them here have their element
        size as (last) stride, known to the compiler (an array argument's stride is not).
    """
    packed = wp.array(ptr=packed_ptr, shape=(packed.shape[0],), dtype=wp.vec4)
    run_start = wp.array(ptr=run_start_ptr, shape=(run_start.shape[0], run_start.shape[1]), dtype=int)
    pairs = wp.array(ptr=pairs_ptr, shape=(pairs.shape[0],), dtype=wp.vec2)
    lines = wp.array(ptr=lines_ptr, shape=(lines.shape[0],), dtype=wp.vec2)
    runs = wp.array(ptr=runs_ptr, shape=(runs.shape[0], runs.shape[1]), dtype=wp.vec2i)
    ray_scales = wp.array(ptr=ray_scales_ptr, shape=(ray_scales.shape[0],), dtype=wp.vec2)
    sheet = wp.array(ptr=sheet_ptr, shape=(sheet.shape[0],), dtype=wp.vec4)
    band = band_order[wp.tid() + band_offset]
    r0 = band * sp.band
    r1 = wp.min(r0 + sp.band, sp.height) - 1
    W = sp.width
    for pix in range(r0 * W, (r1 + 1) * W):
        out_rgba[pix] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        sheet[pix] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    box = wp.vec4i(sp.height, -1, W, -1)  # the current sheet's footprints: first, last row and column
    count = int(0)  # footprints thrown onto this band
    thrown = int(0)  # voxels, each counted in one band only
    clipping = sp.clip.count > 0 or sp.clip.cropped != 0
    evals = int(0)
    u_bound = float(0.0)
    radial_scale = sp.radial_scale
    proj_x = wp.vec3(sp.proj_x[0], sp.proj_x[1], sp.proj_x[2])
    proj_y = wp.vec3(sp.proj_y[0], sp.proj_y[1], sp.proj_y[2])
    proj_w = wp.vec3(sp.proj_w[0], sp.proj_w[1], sp.proj_w[2])
    e_col = wp.vec3(0.0, 0.0, 0.0)  # the column axis: p = base + q e_col, the voxel_index values exactly
    e_col[sp.axis_col] = 1.0
    e_sheet = wp.vec3(0.0, 0.0, 0.0)  # ... and base = s e_sheet + r e_row
    e_sheet[sp.axis_sheet] = 1.0
    e_row = wp.vec3(0.0, 0.0, 0.0)
    e_row[sp.axis_row] = 1.0
    for n in range(sp.n_sheet):
        s = sp.sheet_first + n * sp.sheet_step
        w_sheet = face_weight(s, sp.n_sheet)
        for rr in range(sp.n_row):
            r = sp.row_first + rr * sp.row_step
            run = runs[s, r]
            if run[0] > run[1]:
                continue  # transparent row: skipped
            base = e_sheet * float(s) + e_row * float(r)
            cols = column_range(sp, base, float(r0) + 0.5 - sp.extent[1], float(r1) + 0.5 + sp.extent[1])
            q_lo = wp.max(cols[0], run[0])
            q_hi = wp.min(cols[1], run[1])
            if q_lo > q_hi:
                continue
            start = run_start[s, r] - run[0]
            w_row = face_weight(r, sp.n_row)
            n_q = q_hi - q_lo + 1
            q_step = int(1)
            q_first = q_lo
            if sp.col_step < 0:
                q_step = -1
                q_first = q_hi
            # The projection one voxel ahead: its divisions' latency overlaps this voxel's footprint
            ahead = project_voxel(sp, proj_x, proj_y, proj_w, base + e_col * float(q_first))
            for t in range(n_q):
                q = q_first + t * q_step
                here = ahead
                if t + 1 < n_q:
                    ahead = project_voxel(sp, proj_x, proj_y, proj_w, base + e_col * float(q + q_step))
                mat = packed[wp.max(start + q, 0)]  # >= 0 anyway; lets the compiler drop the index wrap
                if mat[3] <= 0.0:
                    continue
                # integers times 0 or 1 plus integers: the same floats as voxel_index, without its
                # run-time-axis stores and reloads (a store-forwarding stall a voxel)
                p = base + e_col * float(q)
                if clipping:
                    if not clip_keeps(sp.clip, p):
                        continue
                px = here[0]
                py = here[1]
                ex = here[2]
                ey = here[3]
                ra = wp.max(r0, int(wp.ceil(py - ey - 0.5)))
                rb = wp.min(r1, int(wp.floor(py + ey - 0.5)))
                ca = wp.max(0, int(wp.ceil(px - ex - 0.5)))
                cb = wp.min(W - 1, int(wp.floor(px + ex - 0.5)))
                if ra > rb or ca > cb:
                    continue
                centre_row = wp.clamp(int(wp.floor(py)), 0, sp.height - 1)
                if centre_row >= r0 and centre_row <= r1:
                    thrown += 1
                weight = w_sheet * w_row * face_weight(q, sp.n_col)
                count += 1
                c1 = wp.vec3(0.0, 0.0, 0.0)
                c2 = wp.vec3(0.0, 0.0, 0.0)
                spans = sp.spans != 0 and cb - ca + 1 >= sp.span_min_width
                if spans:
                    c1, c2 = span_conic(sp.perspective, sp.ray_o, sp.ray_a, sp.ray_b, sp.ray_c, sp.span_r2, p, px, py)
                    rows = span_rows(c1, c2, py, ra, rb)
                    ra = rows[0]
                    rb = rows[1]
                m0, ap, bp = footprint_vectors(sp.perspective, sp.ray_o, sp.ray_a, sp.ray_b, sp.ray_c, p, px, py)
                weighted = weight * mat  # (w kappa c, w kappa)
                stepped = differences != 0 and cb - ca + 1 < sp.span_min_width
                aa = wp.dot(ap, ap)
                aa2 = 2.0 * aa
                x0 = 0.5 - px
                row = ra
                if stepped:
                    # A narrow footprint (no spans): every row spans [ca, cb], |v|^2 by forward differences
                    # along it (a quadratic in the column). The next row's start values are computed before
                    # this row's pixels: the same arithmetic, but not behind the pixel loop's exit branch.
                    n_px = cb - ca + 1
                    evals += n_px * (rb - ra + 1)
                    # The rows' start values by forward differences down the box's first column from the
                    # footprint's first image row (not the band's, so any band height gives the same bits):
                    # |v_0 + j b|^2 (a quadratic in j) and 2 (v_0 + j b) . a + |a|^2 (linear)
                    row0 = wp.max(0, int(wp.ceil(py - ey - 0.5)))
                    v0 = (m0 + bp * (float(row0) + 0.5 - py)) + ap * (float(ca) + x0)
                    dsq_next = wp.dot(v0, v0)
                    d1_next = 2.0 * wp.dot(v0, ap) + aa
                    bb = wp.dot(bp, bp)
                    e1_next = 2.0 * wp.dot(v0, bp) + bb
                    bb2 = 2.0 * bb
                    ab2 = 2.0 * wp.dot(ap, bp)
                    n_bound = 19.0 * float(n_px) + 22.0  # difference_error_bound's c
                    if rb > row0:
                        n_bound = 19.0 * float(n_px) + 31.0 * float(rb - row0 + 1) + 33.0
                    # |v|^2 is convex: its largest value over the box is at a corner (the first row's two,
                    # its end n d_0 + n (n - 1) |a|^2 past its start; the last row's after the loop)
                    corner = wp.max(dsq_next, dsq_next + float(n_px) * (d1_next + float(n_px - 1) * aa))
                    while row0 < ra:  # rows above the band
                        dsq_next = dsq_next + e1_next
                        e1_next = e1_next + bb2
                        d1_next = d1_next + ab2
                        row0 += 1
                    box = wp.vec4i(wp.min(box[0], ra), wp.max(box[1], rb), wp.min(box[2], ca), wp.max(box[3], cb))
                    ends = stepped_rows(sheet, ray_scales, lines, W, ra, rb, ca, n_px, dsq_next, d1_next, e1_next,
                                        aa2, bb2, ab2, u_max, radial_scale, weighted)
                    dsq0 = ends[0]
                    dsq = ends[1]
                    row = rb + 1
                    # difference_error_bound over eps max 1/|n|^2: c max |v|^2 (the box's four corners)
                    u_bound = wp.max(u_bound, n_bound * wp.max(corner, wp.max(dsq0, dsq)))
                while row <= rb:  # the per-pixel u (wide footprints on their spans, or differences off)
                    c_lo = ca
                    c_hi = cb
                    if spans:
                        span = span_columns(c1, c2, px, float(row) + 0.5 - py, ca, cb)
                        c_lo = span[0]
                        c_hi = span[1]
                    if c_lo <= c_hi:
                        box = wp.vec4i(wp.min(box[0], row), wp.max(box[1], row), wp.min(box[2], c_lo),
                                       wp.max(box[3], c_hi))
                        row_pix = row * W
                        v_row = m0 + bp * (float(row) + 0.5 - py)
                        evals += c_hi - c_lo + 1
                        pix = wp.max(row_pix + c_lo, 0)  # as above
                        pix_end = row_pix + c_hi
                        fcol = float(c_lo)  # float(col), exact
                        while pix <= pix_end:
                            v = v_row + ap * (fcol + x0)
                            rs = ray_scales[pix]
                            u = wp.dot(v, v) * rs[0]
                            if u < u_max:
                                x = u * radial_scale
                                i = wp.max(int(x), 0)
                                pair = pairs[i]
                                f = x - float(i)
                                length = (pair[0] * (1.0 - f) + pair[1] * f) * rs[1]
                                sheet[pix] = sheet[pix] + length * weighted
                            pix += 1
                            fcol += 1.0
                    row += 1
        # Composite the sheet buffer of this band over the box its footprints reached (rows, columns)
        for row in range(box[0], box[1] + 1):
            for col in range(box[2], box[3] + 1):
                pix = row * W + col
                buf = sheet[pix]
                if buf[3] > 0.0:
                    color = wp.vec3(buf[0], buf[1], buf[2]) / buf[3]
                    out_rgba[pix] = composite_model(out_rgba[pix], color, opacity(buf[3]), sp.model, sp.front_to_back)
                sheet[pix] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        box = wp.vec4i(sp.height, -1, W, -1)
    splats[band] = thrown
    footprints[band] = count
    evaluations[band] = evals
    u_bounds[band] = u_bound * DIFFERENCE_EPS * rs_max
