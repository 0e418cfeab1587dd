"""The 3-D texture-slicing kernel (lecture 11.3; Cabral, Cam & Foran 1994; Wilson et al. 1994).

The volume is one 3-D texture (``VolumeParams``). Proxy polygons, the intersections of view-aligned
planes with the box, are cut in the launcher (numpy) and handed over in plane coordinates; every
pixel a polygon covers receives the trilinearly filtered, classified texture value where its ray
crosses the plane, blended back to front. Each thread owns a tile of pixels and loops over the
polygons in blending order: per pixel this is what rasterising each polygon into the framebuffer
does, so the result is bit-identical for any thread count.

Plane ``k`` lies at depth ``z_k`` along the camera's forward axis (measured from the camera position)
in the middle of its slab ``[a_k, e_k]`` of thickness ``l_k``; a pixel ray at angle ``phi`` to the
forward axis crosses that slab over ``l_k / cos phi`` (exact for orthographic views, where
``phi = 0``), which gives the slice opacity ``1 - exp(-kappa l_k / cos phi)``. Clipping planes and
the crop box act at the sample positions: a sample outside the kept region contributes nothing.

A TF with gradient terms samples a second 3-D texture, the per-voxel ``|grad f|`` (``grad``, the
gradient-magnitude texture of GPU slicers), with the sample's trilinear weights, and classifies
``(s, |grad f|)`` by ``tf_eval_gradient``.

Two shortcuts leave every pixel bit for bit as the plain loop computes it:

- *Coverage.* A sample inside the box shrunk by the coverage margin (``vs.inner_lo ... vs.inner_hi``)
  on a polygon flagged ``vs.robust`` is covered without the edge tests (``polygon_covers`` would accept it: see
  ``slicing3d.coverage_margin``); the other samples take the edge tests.
- *Empty space.* A covered sample whose macro cell (``mc``) is flagged empty is not reconstructed:
  the flags promise that ``visit_sample`` / ``visit_graded_sample`` would return the pixel unchanged
  (opacity 0 or no material). It still counts in ``out_samples``; ``out_skipped`` counts it again.
  The planes are parallel, so a pixel's samples lie on its ray in order: the cell comes from a walk
  along the ray (``walk_to``: ``macrocells.cell_walk_step``, Amanatides & Woo 1987, a comparison per
  sample and a face time per crossing) instead of a lookup per sample. Back to front it walks the
  reversed ray. A sample within a rounding error of a face may get either neighbour; the cell's
  one-voxel apron holds the voxels it reads either way, so the test is exact.

Two more changes of order leave the pixels alone: pixels are visited in 8 x 8 squares
(``geometry.pixel_in_blocks``, ``Slice3DParams.block``), so neighbouring rays find their voxels in
cache, and two consecutive live slices (TF without gradient terms) are sampled before either is
classified and blended, in the same order (``classify_composite``), so the two chains of loads overlap.

*Solid loop* (``march_solid``, in ``renderers.slicing3d_solid_kernel``, a kernel of its own since
session 11: ``slicing3d_solid_kernel``, launched instead of this one): the common scene, a volume
without invalid voxels sampled trilinearly, a TF without gradient terms and an integrating model with
a step table, runs a loop of its own: the field and the table nodes are read through arrays built in
the kernel on their addresses (the element size as stride, known to the compiler), the corners through
``sampling.sample_solid`` (no branches on the interpolation and validity), the table through
``composite_solid`` (no tests of ``m`` and ``st.size``), and up to four live samples are found and
reconstructed before the first is composited. The same values in the same order: the image and the
sample counts are those of the general loop bit for bit (``tests/test_slicing3d_shortcuts.py``).
Two shortcuts of its own, also bit for bit: a sample whose float32 ``t`` lies in the ray's interval
through the *sure box* (``sure_span``: the inner box shrunk by the coverage margin once more, so the
float32 position is inside the inner box, a few ulps of ``D`` being far below the margin) on a robust
polygon is covered without ``slice_point``'s tests, its position and index computed only when needed
and without ``world_to_index``'s clamp (the identity inside the box); and a sample in a step-table
cell whose nodes are all 0 (``sp.zero_lo``, ``sp.zero_hi``) is not looked up or composited
(``composite_solid``). The plane depths and polygon flags come as kernel arguments (``depth``,
``robust``).

*Step table* (``st.size > 0``: emission-absorption or absorption, a TF without gradient terms): a
sample of solid material (``m == 1``) on a full slab takes its premultiplied colour and opacity from
the table (``scene_params.step_table_params``) for its length ``step / cos phi``, unless its cell is
marked for exact classification; a perspective view's table spans the lengths of all its pixels
(``st.lengths`` nodes, ``step_table_lookup_stretched``), a parallel one has the one length ``step``.
"""

import warp as wp

from ..kernels.classification import (StepTableParams, TFParams, step_table_lookup_in,
                                      step_table_lookup_stretched)
from ..kernels.compositing import composite_premultiplied
from ..kernels.constants import COMPOSITE_FRONT_TO_BACK, MODEL_ABSORPTION
from ..kernels.optical_models import visit_graded_sample, visit_sample, write_pixel
from ..kernels.finite_math import min_finite
from ..kernels.geometry import CameraParams, ClipParams, camera_ray, clip_keeps, pixel_in_blocks, ray_box
from ..kernels.macrocells import (MacroCellParams, cell_index, cell_of, cell_walk_direction, cell_walk_exits,
                                  cell_walk_step, inverse_direction)
from ..kernels.sampling import VolumeParams, sample_scalar_in, sample_world, world_to_index

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

MAX_VERTS = wp.constant(6)  # a plane cuts a box in at most a hexagon


@wp.struct
class ViewSlices:
    """The proxy polygons, back plane last (index grows with depth)."""

    depth: wp.array(dtype=float)  # z_k: plane depth along forward from the camera position
    thickness: wp.array(dtype=float)  # l_k: slab thickness of plane k
    verts: wp.array2d(dtype=wp.vec2)  # (K, 6) polygon vertices (along right, along up), counter-clockwise
    nverts: wp.array(dtype=int)  # vertices per polygon (3 ... 6; 0 = degenerate, skipped)
    count: int
    first_depth: float  # a_0: front of the first slab
    step: float  # slab spacing h (a_k = first_depth + k h)
    edge_eps: float  # coverage tolerance of a polygon edge, world units
    robust: wp.array(dtype=int)  # 1: no edge shorter than slicing3d.SHORT_EDGE of the polygon's diameter
    inner_lo: wp.vec3  # the box shrunk by the coverage margin: a sample inside it on a robust polygon
    inner_hi: wp.vec3  # is covered (polygon_covers would accept it)
    sure_lo: wp.vec3  # the inner box shrunk by the margin once more: a sample whose t lies in the ray's
    sure_hi: wp.vec3  # interval in it is inside the inner box (sure_span)
    full_count: int  # planes 0 ... full_count - 1 stand for slabs of the full thickness ``step``


@wp.struct
class Slice3DParams:
    model: int
    interpolation: int
    compositing: int
    termination: float  # front to back: stop at alpha >= this; > 1 disables
    skip: int  # nonzero: samples in macro cells flagged empty are not reconstructed
    clip: ClipParams  # clipping planes and crop box: a slice sample outside them contributes nothing
    block: int  # pixels are visited in block x block squares (geometry.pixel_in_blocks)
    zero_lo: int  # step-table cells i < zero_lo and i >= zero_hi have every node exactly 0 (slicing3d.zero_cells):
    zero_hi: int  # march_solid's samples there composite nothing and are not looked up


@wp.func
def polygon_covers(vs: ViewSlices, k: int, p: wp.vec2) -> bool:
    """Point ``p`` (plane coordinates) inside the convex counter-clockwise polygon ``k`` (edges included).

    Parameters
    ----------
    vs : ViewSlices
        The proxy polygons; an edge counts within ``vs.edge_eps`` world units.
    k : int
        The polygon.
    p : wp.vec2
        The point, along ``right`` and ``up``.
    """
    n = vs.nverts[k]
    if n < 3:
        return False
    inside = True
    for q in range(MAX_VERTS):
        if q < n and inside:
            a = vs.verts[k, q]
            b = vs.verts[k, 0]
            if q + 1 < n:
                b = vs.verts[k, q + 1]
            e = b - a
            r = p - a
            cross = e[0] * r[1] - e[1] * r[0]
            if cross < -vs.edge_eps * wp.length(e):
                inside = False
    return inside


@wp.func
def inside_inner_box(vs: ViewSlices, x: wp.vec3) -> bool:
    """Whether ``x`` lies in the box shrunk by the coverage margin (``vs.inner_lo ... vs.inner_hi``).

    Parameters
    ----------
    vs : ViewSlices
        The proxy polygons and the shrunk box.
    x : wp.vec3
        The sample, volume-local world coordinates.
    """
    return (x[0] >= vs.inner_lo[0] and x[0] <= vs.inner_hi[0] and x[1] >= vs.inner_lo[1] and x[1] <= vs.inner_hi[1]
            and x[2] >= vs.inner_lo[2] and x[2] <= vs.inner_hi[2])


@wp.func
def slice_point(cam: CameraParams, vs: ViewSlices, sp: Slice3DParams, o: wp.vec3, d: wp.vec3, z_origin: float,
                inv_cos: float, k: int):
    """Where the pixel ray ``o + t d`` crosses plane ``k``: ``(t, x, covered)``, covered when ``t >= 0``, the
    polygon covers ``x`` (the inner-box shortcut or the edge tests) and the clipping keeps it.

    Parameters
    ----------
    cam : CameraParams
        The camera.
    vs : ViewSlices
        The proxy polygons.
    sp : Slice3DParams
        The clipping planes and crop box.
    o, d : wp.vec3
        The pixel ray.
    z_origin : float
        The depth of ``o`` along the forward axis.
    inv_cos : float
        ``1 / cos phi`` of the ray.
    k : int
        The plane.
    """
    t = (vs.depth[k] - z_origin) * inv_cos
    x = o + t * d
    covered = False
    if t >= 0.0:
        covered = vs.robust[k] != 0 and inside_inner_box(vs, x)
        if not covered:
            q = x - cam.position
            covered = polygon_covers(vs, k, wp.vec2(wp.dot(q, cam.right), wp.dot(q, cam.up)))
        if covered and (sp.clip.count > 0 or sp.clip.cropped != 0):
            covered = clip_keeps(sp.clip, x)
    return t, x, covered


@wp.func
def sure_span(vs: ViewSlices, sp: Slice3DParams, o: wp.vec3, d: wp.vec3) -> wp.vec2:
    """``(t_lo, t_hi)``: the pixel ray's interval in the sure box (``vs.sure_lo ... vs.sure_hi``, the
    inner box shrunk by the coverage margin ``m`` once more), from ``t = 0`` on; empty (``t_lo >
    t_hi``) with clipping planes or a crop box, or where the box is too thin to shrink. The slab
    ``t`` values are off by a few ulps of ``t`` and the float32 ``o + t d`` by a few ulps of ``D``
    (``slicing3d.coverage_margin``), far below ``m``: a sample whose float32 ``t`` lies in the
    interval has its float32 position in the inner box, so on a robust polygon ``slice_point``
    would find it covered, and its voxel index inside the grid.

    Parameters
    ----------
    vs : ViewSlices
        The proxy polygons and the sure box.
    sp : Slice3DParams
        The clipping (any: no sure interval).
    o, d : wp.vec3
        The pixel ray.
    """
    lo = vs.sure_lo
    hi = vs.sure_hi
    if sp.clip.count > 0 or sp.clip.cropped != 0 or lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2]:
        return wp.vec2(1.0, 0.0)
    span = ray_box(o, d, lo, hi)
    return wp.vec2(wp.max(span[0], 0.0), span[1])


@wp.func
def walk_to(mc: MacroCellParams, vol: VolumeParams, c: wp.vec3i, exits: wp.vec3, u_exit: float, cell_empty: bool,
            walking: int, step_cell: wp.vec3i, p0: wp.vec3, inv_w: wp.vec3, u: float, p: wp.vec3):
    """The macro-cell walk moved on to the sample at walk parameter ``u`` (index ``p``): ``(c, exits,
    u_exit, cell_empty, walking)``. The first sample (``walking == 0``) looks its cell up (``cell_of``),
    later ones cross faces (``cell_walk_step``) while ``u`` is past the cell's exit; a sample a rounding
    error past a face may get either cell, whose one-voxel apron holds the voxels it reads either way.

    Parameters
    ----------
    mc : MacroCellParams
        The macro cells.
    vol : VolumeParams
        The volume.
    c : wp.vec3i
        The walk's cell.
    exits : wp.vec3
        Its per-axis exits.
    u_exit : float
        Its exit.
    cell_empty : bool
        Its empty flag.
    walking : int
        0 before the first sample.
    step_cell : wp.vec3i
        ``cell_walk_direction`` of the walk.
    p0 : wp.vec3
        The walk's origin, index space.
    inv_w : wp.vec3
        ``inverse_direction`` of its direction.
    u : float
        The sample's walk parameter (never less than an earlier sample's).
    p : wp.vec3
        The sample's voxel index.
    """
    if walking == 0:
        c = cell_of(mc, p)
        exits = cell_walk_exits(mc, vol, c, p0, inv_w)
        u_exit = min_finite(exits[0], min_finite(exits[1], exits[2]))
        cell_empty = mc.empty_flat[cell_index(mc, c)] != wp.uint8(0)
    while u >= u_exit:
        c, exits, u_exit, cell_empty = cell_walk_step(mc, vol, c, exits, step_cell, p0, inv_w)
    return c, exits, u_exit, cell_empty, int(1)


@wp.func
def classify_composite(tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), vs: ViewSlices,
                       acc: wp.vec4, best: float, found: int, sm: wp.vec2, k: int, tj: int, tfr: float,
                       inv_cos: float, model: int, ftb: int):
    """Classify the sample ``sm = (s, m)`` of plane ``k`` (TF without gradient terms) and blend it:
    ``(acc, best, found)``. Solid material on a full slab takes the step table where it has the cell
    (``tj``, ``tfr``: the pixel's place between its length nodes), else ``visit_sample``.

    Parameters
    ----------
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size == 0``: none).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells`` (a kernel argument).
    vs : ViewSlices
        The slabs.
    acc : wp.vec4
        The pixel so far.
    best : float
        The projected scalar so far (``mip`` / ``minip``).
    found : int
        Whether ``best`` holds one.
    sm : wp.vec2
        The sample's scalar and material fraction.
    k : int
        The plane.
    tj : int
        The pixel's length node.
    tfr : float
        Its fraction to the next.
    inv_cos : float
        ``1 / cos phi`` of the ray.
    model : int
        The optical model.
    ftb : int
        Nonzero: front to back.
    """
    if st.size > 0 and sm[1] == 1.0 and k < vs.full_count:
        seg = wp.vec4(0.0, 0.0, 0.0, 0.0)
        if st.lengths > 1:
            seg = step_table_lookup_stretched(st, cells, sm[0], tj, tfr)
        else:
            seg = step_table_lookup_in(st, cells, sm[0])
        if seg[3] >= 0.0:  # else a cell marked for exact classification
            if model == MODEL_ABSORPTION:
                seg = wp.vec4(0.0, 0.0, 0.0, seg[3])
            return composite_premultiplied(acc, seg, ftb), best, found
    return visit_sample(tf, acc, best, found, sm[0], sm[1], vs.thickness[k] * inv_cos, model, ftb)


@wp.func
def pixel_planes(cam: CameraParams, vol: VolumeParams, st: StepTableParams, vs: ViewSlices, o: wp.vec3, d: wp.vec3):
    """The planes that can cover the pixel ray ``o + t d`` and its constants: ``(k_lo, k_hi, z_origin,
    inv_cos, tj, tfr)``, the planes crossed inside the box plus one either side (none: ``k_hi < k_lo``),
    the depth of ``o`` along the forward axis, ``1 / cos phi`` and the pixel's place between the step
    table's length nodes (one per pixel: every full slab is as long).

    Parameters
    ----------
    cam : CameraParams
        The camera.
    vol : VolumeParams
        The volume (its box).
    st : StepTableParams
        The step table (its length nodes).
    vs : ViewSlices
        The planes.
    o, d : wp.vec3
        The pixel ray.
    """
    cos_phi = wp.dot(d, cam.forward)  # > 0 for every pixel ray
    rel = o - cam.position
    z_origin = wp.dot(rel, cam.forward)  # 0 for both projections, kept for generality
    span = ray_box(o, d, vol.box_lo, vol.box_hi)
    t_in = wp.max(span[0], 0.0)
    t_out = span[1]
    k_lo = int(0)
    k_hi = int(-1)
    if not (t_out < t_in):
        z_in = z_origin + t_in * cos_phi
        z_out = z_origin + t_out * cos_phi
        k_lo = wp.max(int(wp.floor((z_in - vs.first_depth) / vs.step)) - 1, 0)
        k_hi = wp.min(int(wp.floor((z_out - vs.first_depth) / vs.step)) + 1, vs.count - 1)
    inv_cos = 1.0 / cos_phi
    tj = int(0)
    tfr = float(0.0)
    if st.lengths > 1:
        xr = wp.min(wp.max((inv_cos - 1.0) * st.length_scale, 0.0), float(st.lengths - 1))
        tj = wp.min(int(xr), st.lengths - 2)
        tfr = xr - float(tj)
    return k_lo, k_hi, z_origin, inv_cos, tj, tfr


@wp.kernel
def slicing3d_kernel(cam: CameraParams, vol: VolumeParams, grad: VolumeParams, tf: TFParams, st: StepTableParams,
                     vs: ViewSlices, sp: Slice3DParams, mc: MacroCellParams, out_skipped: wp.array(dtype=int),
                     field: wp.array(dtype=float), cells: wp.array(dtype=wp.vec4), pixel_offset: int,
                     out_rgba: wp.array(dtype=wp.vec4),
                     out_scalar: wp.array(dtype=float), out_samples: wp.array(dtype=int)):
    """One thread per pixel: blend the proxy polygons that cover it, in compositing order.

    Parameters
    ----------
    cam : CameraParams
        The camera in volume-local coordinates.
    vol : VolumeParams
        The volume (one 3-D texture).
    grad : VolumeParams
        The per-voxel ``|grad f|`` as a texture of the same grid and validity (read only when
        ``tf.gradient_mode != 0``; else any ``VolumeParams``).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table of the full slabs (``size == 0``: none, every sample is classified exactly).
    vs : ViewSlices
        The proxy polygons.
    sp : Slice3DParams
        Model, interpolation, compositing order, termination threshold and whether to skip.
    mc : MacroCellParams
        The macro cells and their empty flags (read only when ``sp.skip``).
    out_skipped : wp.array(dtype=int)
        ``H * W`` covered samples left out as empty (``sp.skip``).
    field : wp.array(dtype=float)
        ``vol.field_flat`` (``sampling.sample_scalar_in``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``, likewise.
    pixel_offset : int
        The tile's first pixel in visiting order (``geometry.pixel_in_blocks``; one thread per pixel).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels.
    out_scalar : wp.array(dtype=float)
        ``H * W`` projected scalars (``mip`` / ``minip``), NaN where none.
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
    if front_to_back:
        k = k_lo
        inc = 1
    model = sp.model

    # The macro cells along the ray in marching order (macrocells.cell_walk_step): the walk runs on
    # p0 + u w in index space, u = t front to back and -t back to front (w = -dp), so it always walks forward
    sgn = float(-1.0)
    if front_to_back:
        sgn = 1.0
    p0 = wp.cw_mul(o - vol.origin, vol.inv_spacing)
    inv_w = inverse_direction(wp.cw_mul(d, vol.inv_spacing) * sgn)
    step_cell = cell_walk_direction(inv_w)
    walking = int(0)
    c = wp.vec3i(0, 0, 0)
    exits = wp.vec3(0.0, 0.0, 0.0)
    u_exit = float(0.0)
    cell_empty = bool(False)

    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    best = float(0.0)
    found = int(0)
    samples = int(0)
    skipped = int(0)
    ftb = int(front_to_back)
    while k >= k_lo and k <= k_hi:
        t, x, covered = slice_point(cam, vs, sp, o, d, z_origin, inv_cos, k)
        if covered:
            samples += 1
            p = world_to_index(vol, x)
            live = True
            if sp.skip != 0:
                c, exits, u_exit, cell_empty, walking = walk_to(mc, vol, c, exits, u_exit, cell_empty, walking,
                                                                step_cell, p0, inv_w, t * sgn, p)
                if cell_empty:
                    live = False
                    skipped += 1
            if live:
                if tf.gradient_mode != 0:
                    sm = sample_scalar_in(vol, field, p, sp.interpolation)  # sample_world(vol, x, ...)
                    gm = sample_world(grad, x, sp.interpolation)  # the scalar's trilinear weights
                    acc = visit_graded_sample(tf, acc, sm[0], gm[0], sm[1], vs.thickness[k] * inv_cos, model, ftb)
                else:
                    # The next slice too when it is live: both are sampled before either is composited
                    k2 = k + inc
                    if k2 >= k_lo and k2 <= k_hi:
                        t2, x2, covered2 = slice_point(cam, vs, sp, o, d, z_origin, inv_cos, k2)
                        if covered2:
                            p2 = world_to_index(vol, x2)
                            live2 = True
                            if sp.skip != 0:
                                # The walk only moves on: the next iteration would walk to k2 alike
                                c, exits, u_exit, cell_empty, walking = walk_to(
                                    mc, vol, c, exits, u_exit, cell_empty, walking, step_cell, p0, inv_w, t2 * sgn, p2)
                                live2 = not cell_empty
                            if live2:
                                sm1 = sample_scalar_in(vol, field, p, sp.interpolation)
                                sm2 = sample_scalar_in(vol, field, p2, sp.interpolation)
                                acc, best, found = classify_composite(tf, st, cells, vs, acc, best, found, sm1, k, tj, tfr,
                                                                      inv_cos, model, ftb)
                                if acc[3] >= sp.termination:
                                    break
                                samples += 1
                                acc, best, found = classify_composite(tf, st, cells, vs, acc, best, found, sm2, k2, tj, tfr,
                                                                      inv_cos, model, ftb)
                                if acc[3] >= sp.termination:
                                    break
                                k = k2 + inc
                                continue
                    sm = sample_scalar_in(vol, field, p, sp.interpolation)
                    acc, best, found = classify_composite(tf, st, cells, vs, acc, best, found, sm, k, tj, tfr, inv_cos,
                                                          model, ftb)
                if acc[3] >= sp.termination:
                    break
        k += inc

    write_pixel(tf, acc, best, found, model, tid, out_rgba, out_scalar)
    out_samples[tid] = samples
    out_skipped[tid] = skipped
