"""The 3-D texture-slicing kernel of the common scene (``slicing3d_solid_kernel``, ``info["loop"] == "solid"``).

A volume without invalid voxels sampled trilinearly, a TF without gradient terms and an integrating
model with a step table: ``slicing3d_kernel`` (``renderers.slicing3d_kernel``, the general loop) gives
the same image and sample counts bit for bit (``tests/test_slicing3d_shortcuts.py``). The loop
(``march_solid``) is described in that module's docstring ("Solid loop"). Session 11 made it a kernel
of its own and added three changes, all bit for bit:

- *A kernel of its own* (a Warp module of its own too: a render compiles only the kernel it
  launches). Inside the general kernel the solid loop shared one function with the general loop
  (19.7 k instructions against 9.8 k now).
- *Known strides.* ``field`` and ``cells`` are read through arrays built in ``march_solid`` on their
  addresses (``field_ptr``, ``cells_ptr``; the launcher checks that both are contiguous). Their stride
  is the element size, known to the compiler. A kernel's array argument has a run-time stride: a
  multiply per load, 8 a trilinear sample in objdump (251 ``imul`` in the module before, 131 after).
- *Runs of four.* Before a batch, four consecutive planes ``k ... k + 3 inc`` are taken at once when
  the first and the fourth lie in the ray's sure interval (``t`` is monotone in ``k``, so the two
  between do too), all four polygons are robust, and the walk on to the fourth sample's cell meets no
  empty cell (the cells of the second and third lie on that walk). Then all four are covered and live,
  which the batch would find one by one, and the walk ends in the same state. Without skipping
  (``sp.skip == 0``) there is no walk. There is no slot bookkeeping, coverage or walk test per sample.
  The positions are the batch's (``cw_mul((o + t d) - origin, inv_spacing)``, the sure samples'
  formula). On the bench scene at 128^3 -> 256^2, 378 k runs take 1.51 M of the 1.92 M live samples.
- *Inline stretched table* (``composite_stretched``, through ``composite_run``): an emission-absorption
  sample on a full slab with a table over lengths and no exact cells (``st.has_exact == 0``) is blended
  with ``step_table_lookup_stretched``'s arithmetic inline, without its tests and without computing the
  cell twice. Other samples take ``composite_solid``.

Measured on one thread, in one process, against the session-10 loop (its source loaded beside this
one, alternating rounds, thread CPU time, the same images and samples, load 5-10):

- 256^3 -> 512^2: 78.4 -> 68.8 ns a sample (124 -> 108 ns a live one), minima over 7 rounds; ratio of
  minima 0.878, median per-round ratio 0.943 (0.84-1.02);
- 128^3 -> 256^2: ratio of minima 0.891 over 21 rounds.

With VTK ``fixed_point`` at 256^3 -> 512^2, 2 threads, old loop, new loop and VTK interleaved in one
process (7 rounds each, load 4-7), the medians gave slicing3d / VTK 1.656 -> 1.367 in one run
(new / old per round 0.85, 0.82-1.04) and 1.414 -> 1.361 in another (0.97, 0.88-1.17). Alternating
processes of the two commits (``target_rows``' way, 8 pairs, load 4-11) gave medians of 1.56 before
and 1.48 after, with single rows from 1.11 to 1.69. At this load the row is not reliably <= 1.5.

Parts left out in turn (128^3 -> 256^2): the table is now about 18 % and the trilinear
reconstruction 15-22 %. The walk is about 11 % (with ``empty_space_skipping=False`` and neither part).
The rest is the geometry, the blending, the loop and the per-pixel set-up.
"""

import warp as wp

from ..kernels.classification import StepTableParams, TFParams, step_table_lookup_in, step_table_lookup_stretched
from ..kernels.compositing import composite_premultiplied
from ..kernels.constants import COMPOSITE_FRONT_TO_BACK, MODEL_ABSORPTION
from ..kernels.finite_math import clamp_finite
from ..kernels.geometry import CameraParams, camera_ray, pixel_in_blocks
from ..kernels.macrocells import MacroCellParams, cell_walk_direction, cell_walk_step, inverse_direction
from ..kernels.optical_models import visit_sample, write_pixel
from ..kernels.sampling import VolumeParams, sample_solid, world_to_index
from .slicing3d_kernel import Slice3DParams, ViewSlices, pixel_planes, slice_point, sure_span, walk_to

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def composite_solid(tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), vs: ViewSlices,
                    acc: wp.vec4, s: float, k: int, tj: int, tfr: float, inv_cos: float, model: int,
                    ftb: int, zero_lo: int, zero_hi: int) -> wp.vec4:
    """``classify_composite`` of a sample of solid material (``m == 1``) with a step table
    (``st.size > 0``), an integrating model and a TF without gradient terms: the same value bit for
    bit, without the tests ``march_solid`` makes once per pixel. A sample in a table cell whose
    nodes are all exactly 0 (``zero_lo``, ``zero_hi``) is not looked up: its ``seg`` would be 0,
    and compositing 0 leaves every channel of ``acc`` as it is (``0 + 1 * a`` behind, ``a + w * 0``
    in front; ``acc`` is never ``-0``).

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    vs : ViewSlices
        The slabs.
    acc : wp.vec4
        The pixel so far.
    s : float
        The sample's scalar.
    k : int
        The plane.
    tj : int
        The pixel's length node.
    tfr : float
        Its fraction to the next.
    inv_cos : float
        ``1 / cos phi`` of the ray.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    ftb : int
        Nonzero: front to back.
    zero_lo, zero_hi : int
        Table cells ``i < zero_lo`` and ``i >= zero_hi`` have every node 0 (``slicing3d.zero_cells``).
    """
    if k < vs.full_count:
        # The lookups' cell: one whose nodes are all 0 gives seg = 0, which leaves acc as it is
        i = wp.max(wp.min(int(clamp_finite((s - st.lo) * st.inv_delta, 0.0, float(st.size - 1))), st.size - 2), 0)
        if i < zero_lo or i >= zero_hi:
            return acc
        seg = wp.vec4(0.0, 0.0, 0.0, 0.0)
        if st.lengths > 1:
            seg = step_table_lookup_stretched(st, cells, s, tj, tfr)
        else:
            seg = step_table_lookup_in(st, cells, s)
        if seg[3] >= 0.0:  # else a cell marked for exact classification
            if model == MODEL_ABSORPTION:
                seg = wp.vec4(0.0, 0.0, 0.0, seg[3])
            return composite_premultiplied(acc, seg, ftb)
    acc, best, found = visit_sample(tf, acc, 0.0, 0, s, 1.0, vs.thickness[k] * inv_cos, model, ftb)
    return acc


@wp.func
def composite_stretched(st: StepTableParams, cells: wp.array(dtype=wp.vec4), acc: wp.vec4, s: float, tj: int,
                        tfr: float, ftb: int, zero_lo: int, zero_hi: int) -> wp.vec4:
    """``composite_solid`` of an emission-absorption sample on a full slab with a table over lengths
    (``st.lengths > 1``) and no cell marked for exact classification (``st.has_exact == 0``): the
    same value bit for bit, ``step_table_lookup_stretched``'s arithmetic inline, without its tests
    and the second computation of the cell. Its ``alpha`` is never negative there (a blend of
    non-negative nodes with weights in [0, 1] rounds to ``>= 0``), so ``composite_solid`` would take
    the table too.

    Parameters
    ----------
    st : StepTableParams
        The step table (``lengths > 1``, ``has_exact == 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    acc : wp.vec4
        The pixel so far.
    s : float
        The sample's scalar.
    tj : int
        The pixel's length node.
    tfr : float
        Its fraction to the next.
    ftb : int
        Nonzero: front to back.
    zero_lo, zero_hi : int
        Table cells ``i < zero_lo`` and ``i >= zero_hi`` have every node 0 (``slicing3d.zero_cells``).
    """
    x = clamp_finite((s - st.lo) * st.inv_delta, 0.0, float(st.size - 1))
    i = wp.max(wp.min(int(x), st.size - 2), 0)
    if i < zero_lo or i >= zero_hi:
        return acc
    f = x - float(i)
    row = st.lengths
    base = i * row + tj
    n0 = cells[base]
    n1 = cells[base + 1]
    a = n0 + f * (cells[base + row] - n0)
    b = n1 + f * (cells[base + row + 1] - n1)
    return composite_premultiplied(acc, a + tfr * (b - a), ftb)


@wp.func
def composite_run(tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), vs: ViewSlices, acc: wp.vec4,
                  s: float, k: int, tj: int, tfr: float, inv_cos: float, model: int, ftb: int, zero_lo: int,
                  zero_hi: int, plain: bool) -> wp.vec4:
    """``composite_stretched`` where ``plain`` (a run of full slabs, a table over lengths without
    exact cells, emission-absorption), else ``composite_solid``: the same value either way.

    Parameters
    ----------
    tf, st, cells, vs, acc, s, k, tj, tfr, inv_cos, model, ftb, zero_lo, zero_hi
        As for ``composite_solid``.
    plain : bool
        Whether ``composite_stretched`` applies.
    """
    if plain:
        return composite_stretched(st, cells, acc, s, tj, tfr, ftb, zero_lo, zero_hi)
    return composite_solid(tf, st, cells, vs, acc, s, k, tj, tfr, inv_cos, model, ftb, zero_lo, zero_hi)


@wp.func
def march_solid(cam: CameraParams, vol: VolumeParams, field: wp.array(dtype=float), tf: TFParams,
                st: StepTableParams, cells: wp.array(dtype=wp.vec4), vs: ViewSlices, depth: wp.array(dtype=float),
                robust: wp.array(dtype=int), field_ptr: wp.uint64, cells_ptr: wp.uint64, sp: Slice3DParams,
                mc: MacroCellParams, o: wp.vec3, d: wp.vec3, z_origin: float, inv_cos: float, k: int, k_lo: int,
                k_hi: int, inc: int, sgn: float, tj: int, tfr: float, model: int, ftb: int):
    """The kernel's slice loop for the common scene, ``(acc, samples, skipped)`` bit for bit as the
    general loop gives them: a volume without invalid voxels sampled trilinearly (``sample_solid``),
    a TF without gradient terms, an integrating model with a step table (``composite_solid``). Up to
    four live samples are found (coverage, macro-cell walk) and reconstructed before any is
    composited, in the same order, so their loads overlap; a terminated pixel counts the samples up
    to the one that terminated it, as the general loop does.

    Parameters
    ----------
    cam : CameraParams
        The camera.
    vol : VolumeParams
        The volume (``has_invalid == 0``).
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    tf : TFParams
        The transfer function (``gradient_mode == 0``).
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    vs : ViewSlices
        The proxy polygons.
    depth, robust : wp.array
        ``vs.depth`` and ``vs.robust``.
    field_ptr, cells_ptr : wp.uint64
        The addresses of ``field`` and ``cells`` (both contiguous): the arrays built on them here have
        their element size as stride, known to the compiler (an array argument's stride is not).
    sp : Slice3DParams
        Clipping, termination and skipping.
    mc : MacroCellParams
        The macro cells (read when ``sp.skip``).
    o, d : wp.vec3
        The pixel ray.
    z_origin : float
        The depth of ``o`` along the forward axis.
    inv_cos : float
        ``1 / cos phi`` of the ray.
    k, k_lo, k_hi, inc : int
        The first plane, the planes' range and the marching direction (+1 front to back).
    sgn : float
        +1 front to back, -1 back to front (the walk parameter is ``sgn t``).
    tj : int
        The pixel's length node.
    tfr : float
        Its fraction to the next.
    model : int
        The optical model.
    ftb : int
        Nonzero: front to back.
    """
    stretched = st.lengths > 1 and st.has_exact == 0 and model != MODEL_ABSORPTION
    fc = wp.array(ptr=field_ptr, shape=(field.shape[0],), dtype=float)
    tc = wp.array(ptr=cells_ptr, shape=(cells.shape[0],), dtype=wp.vec4)
    p0 = wp.cw_mul(o - vol.origin, vol.inv_spacing)
    inv_w = inverse_direction(wp.cw_mul(d, vol.inv_spacing) * sgn)
    step_cell = cell_walk_direction(inv_w)
    walking = int(0)
    c = wp.vec3i(0, 0, 0)
    exits = wp.vec3(0.0, 0.0, 0.0)
    u_exit = float(0.0)
    cell_empty = bool(False)
    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    samples = int(0)
    skipped = int(0)
    zero = wp.vec3(0.0, 0.0, 0.0)
    zlo = sp.zero_lo
    zhi = sp.zero_hi
    sure = sure_span(vs, sp, o, d)
    t_sure_lo = sure[0]
    t_sure_hi = sure[1]
    while k >= k_lo and k <= k_hi:
        # A run of four: planes k ... k + 3 inc inside the sure interval (t is monotone in k, so the
        # first and the last decide), robust, and no empty cell on the walk to the fourth: all four
        # are covered and live, as the batch below would find them, with the same walk state after
        k4 = k + 3 * inc
        if (walking != 0 or sp.skip == 0) and k4 >= k_lo and k4 <= k_hi:
            t1 = (depth[k] - z_origin) * inv_cos
            t4 = (depth[k4] - z_origin) * inv_cos
            run = (t1 >= t_sure_lo and t1 <= t_sure_hi and t4 >= t_sure_lo and t4 <= t_sure_hi and robust[k] != 0
                   and robust[k + inc] != 0 and robust[k + 2 * inc] != 0 and robust[k4] != 0)
            if run and sp.skip != 0:
                u1 = t1 * sgn
                while u1 >= u_exit:
                    c, exits, u_exit, cell_empty = cell_walk_step(mc, vol, c, exits, step_cell, p0, inv_w)
                run = not cell_empty
                if run:
                    c4 = c
                    exits4 = exits
                    u_exit4 = u_exit
                    empty4 = bool(False)
                    u4 = t4 * sgn
                    while u4 >= u_exit4 and not empty4:
                        c4, exits4, u_exit4, empty4 = cell_walk_step(mc, vol, c4, exits4, step_cell, p0, inv_w)
                    run = not empty4
                    if run:
                        c = c4
                        exits = exits4
                        u_exit = u_exit4
            if run:
                t2 = (depth[k + inc] - z_origin) * inv_cos
                t3 = (depth[k + 2 * inc] - z_origin) * inv_cos
                s1 = sample_solid(vol, fc, wp.cw_mul((o + t1 * d) - vol.origin, vol.inv_spacing))
                s2 = sample_solid(vol, fc, wp.cw_mul((o + t2 * d) - vol.origin, vol.inv_spacing))
                s3 = sample_solid(vol, fc, wp.cw_mul((o + t3 * d) - vol.origin, vol.inv_spacing))
                s4 = sample_solid(vol, fc, wp.cw_mul((o + t4 * d) - vol.origin, vol.inv_spacing))
                plain = stretched and wp.max(k, k4) < vs.full_count
                samples += 1
                acc = composite_run(tf, st, tc, vs, acc, s1, k, tj, tfr, inv_cos, model, ftb, zlo, zhi, plain)
                if acc[3] >= sp.termination:
                    return acc, samples, skipped
                samples += 1
                acc = composite_run(tf, st, tc, vs, acc, s2, k + inc, tj, tfr, inv_cos, model, ftb, zlo, zhi, plain)
                if acc[3] >= sp.termination:
                    return acc, samples, skipped
                samples += 1
                acc = composite_run(tf, st, tc, vs, acc, s3, k + 2 * inc, tj, tfr, inv_cos, model, ftb, zlo, zhi, plain)
                if acc[3] >= sp.termination:
                    return acc, samples, skipped
                samples += 1
                acc = composite_run(tf, st, tc, vs, acc, s4, k4, tj, tfr, inv_cos, model, ftb, zlo, zhi, plain)
                if acc[3] >= sp.termination:
                    return acc, samples, skipped
                k = k4 + inc
                continue
        # Else up to four live samples: their planes, positions and the counts up to each
        n = int(0)
        pa = zero
        pb = zero
        pc = zero
        pd = zero
        ka = int(0)
        kb = int(0)
        kc = int(0)
        kd = int(0)
        na = int(0)
        nb = int(0)
        nc = int(0)
        ea = int(0)
        eb = int(0)
        ec = int(0)
        while n < 4 and k >= k_lo and k <= k_hi:
            # Inside the sure interval on a robust polygon: covered, no box or edge test (``sure_span``)
            t = (depth[k] - z_origin) * inv_cos
            x = zero
            have_x = False
            covered = True
            if not (t >= t_sure_lo and t <= t_sure_hi and robust[k] != 0):
                t, x, covered = slice_point(cam, vs, sp, o, d, z_origin, inv_cos, k)
                have_x = True
            if covered:
                samples += 1
                live = True
                if sp.skip != 0:
                    pw = zero  # walk_to reads the index only for the first sample
                    if walking == 0:
                        if not have_x:
                            x = o + t * d
                            have_x = True
                        pw = world_to_index(vol, x)
                    c, exits, u_exit, cell_empty, walking = walk_to(mc, vol, c, exits, u_exit, cell_empty, walking,
                                                                    step_cell, p0, inv_w, t * sgn, pw)
                    if cell_empty:
                        live = False
                        skipped += 1
                if live:
                    p = zero
                    if have_x:
                        p = world_to_index(vol, x)
                    else:
                        # In the grid: world_to_index's clamp is the identity there
                        x = o + t * d
                        p = wp.cw_mul(x - vol.origin, vol.inv_spacing)
                    if n == 0:
                        pa = p
                        ka = k
                        na = samples
                        ea = skipped
                    elif n == 1:
                        pb = p
                        kb = k
                        nb = samples
                        eb = skipped
                    elif n == 2:
                        pc = p
                        kc = k
                        nc = samples
                        ec = skipped
                    else:
                        pd = p
                        kd = k
                    n += 1
            k += inc
        if n == 0:
            break
        sa = sample_solid(vol, fc, pa)
        sb = float(0.0)
        sc = float(0.0)
        sd = float(0.0)
        if n > 1:
            sb = sample_solid(vol, fc, pb)
        if n > 2:
            sc = sample_solid(vol, fc, pc)
        if n > 3:
            sd = sample_solid(vol, fc, pd)
        acc = composite_run(tf, st, tc, vs, acc, sa, ka, tj, tfr, inv_cos, model, ftb, zlo, zhi,
                            stretched and ka < vs.full_count)
        if acc[3] >= sp.termination:
            return acc, na, ea
        if n > 1:
            acc = composite_run(tf, st, tc, vs, acc, sb, kb, tj, tfr, inv_cos, model, ftb, zlo, zhi,
                                stretched and kb < vs.full_count)
            if acc[3] >= sp.termination:
                return acc, nb, eb
        if n > 2:
            acc = composite_run(tf, st, tc, vs, acc, sc, kc, tj, tfr, inv_cos, model, ftb, zlo, zhi,
                                stretched and kc < vs.full_count)
            if acc[3] >= sp.termination:
                return acc, nc, ec
        if n > 3:
            acc = composite_run(tf, st, tc, vs, acc, sd, kd, tj, tfr, inv_cos, model, ftb, zlo, zhi,
                                stretched and kd < vs.full_count)
            if acc[3] >= sp.termination:
                return acc, samples, skipped
    return acc, samples, skipped




@wp.kernel
def slicing3d_solid_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams, vs: ViewSlices,
                           sp: Slice3DParams, mc: MacroCellParams, out_skipped: wp.array(dtype=int),
                           field: wp.array(dtype=float), cells: wp.array(dtype=wp.vec4), depth: wp.array(dtype=float),
                           robust: wp.array(dtype=int), field_ptr: wp.uint64, cells_ptr: wp.uint64, pixel_offset: int,
                           out_rgba: wp.array(dtype=wp.vec4),
                           out_scalar: wp.array(dtype=float), out_samples: wp.array(dtype=int)):
    """One thread per pixel: ``slicing3d_kernel`` for the common scene (``march_solid``), bit for bit.

    Parameters
    ----------
    cam : CameraParams
        The camera in volume-local coordinates.
    vol : VolumeParams
        The volume (``has_invalid == 0``).
    tf : TFParams
        The transfer function (``gradient_mode == 0``).
    st : StepTableParams
        The step table of the full slabs (``size > 0``).
    vs : ViewSlices
        The proxy polygons.
    sp : Slice3DParams
        Model, compositing order, termination, skipping and the zero table cells.
    mc : MacroCellParams
        The macro cells and their empty flags (read only when ``sp.skip``).
    out_skipped : wp.array(dtype=int)
        ``H * W`` covered samples left out as empty.
    field : wp.array(dtype=float)
        ``vol.field_flat`` (its address is ``field_ptr``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``, likewise.
    depth, robust : wp.array
        ``vs.depth`` and ``vs.robust``, likewise.
    field_ptr, cells_ptr : wp.uint64
        ``field.ptr`` and ``cells.ptr`` (``march_solid``).
    pixel_offset : int
        The tile's first pixel in visiting order (``geometry.pixel_in_blocks``).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels.
    out_scalar : wp.array(dtype=float)
        ``H * W`` projected scalars (NaN: integrating models only).
    out_samples : wp.array(dtype=int)
        ``H * W`` slice samples taken per pixel.
    """
    pixel = pixel_in_blocks(wp.tid() + pixel_offset, 0, cam.height, cam.width, sp.block)
    row = pixel[0]
    col = pixel[1]
    tid = row * cam.width + col
    o, d = camera_ray(cam, row, col)
    out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    out_scalar[tid] = wp.nan
    out_samples[tid] = 0
    out_skipped[tid] = 0
    if vs.count <= 0:
        return
    k_lo, k_hi, z_origin, inv_cos, tj, tfr = pixel_planes(cam, vol, st, vs, o, d)
    if k_hi < k_lo:
        return
    front_to_back = sp.compositing == COMPOSITE_FRONT_TO_BACK
    k = k_hi
    inc = int(-1)
    sgn = float(-1.0)
    if front_to_back:
        k = k_lo
        inc = 1
        sgn = 1.0
    acc, samples, skipped = march_solid(cam, vol, field, tf, st, cells, vs, depth, robust, field_ptr, cells_ptr, sp, mc,
                                        o, d, z_origin,
                                        inv_cos, k, k_lo, k_hi, inc, sgn, tj, tfr, sp.model, int(front_to_back))
    write_pixel(tf, acc, 0.0, 0, sp.model, tid, out_rgba, out_scalar)
    out_samples[tid] = samples
    out_skipped[tid] = skipped
