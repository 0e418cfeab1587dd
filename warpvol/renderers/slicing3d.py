"""``method="slicing3d"``: 3-D texture slicing with view-aligned proxy polygons (lecture 11.3).

The volume is one 3-D texture, sampled *trilinearly*. Planes perpendicular to the view direction
(the camera's forward axis) are placed ``step`` apart over the depth range of the box; each plane is
cut with the box into its proxy polygon (3 to 6 vertices, computed here in numpy and sorted by
angle around their centroid), and the polygons are drawn from the last to the first, every covered
pixel sampling the texture where its ray crosses the plane, classifying it and blending it into the
framebuffer. The planes turn with the camera, so there is no stack switch and no angle artefact of
2-D slicing ("keine Artefakte, unabhängig vom Blickwinkel"), at the price of recomputing the
polygons for every view.

Slabs and opacity
-----------------
Plane ``k`` sits in the middle of the slab ``[a_k, e_k]`` of depths (``a_k = a_0 + k h``, the last one
cut at the back of the box) and stands for it, so a homogeneous slab seen along an axis integrates
exactly. Perspective planes are at depths ``z_k`` from the eye along the forward axis (clipped at the
eye); a pixel ray at angle ``phi`` to that axis crosses the slab over ``l_k / cos phi``, and the slice
opacity is ``1 - exp(-kappa l_k / cos phi)``: exact opacity correction in both projections.

Gradient terms
--------------
A TF with ``gradient_opacity`` or a ``TransferFunction2D`` samples a second 3-D texture, as GPU
slicers do: the per-voxel ``|grad f|`` (central differences at the voxel centres,
``scene_params.voxel_gradient``; computed only for such a TF and cached on the volume), filtered with
the scalar's trilinear weights at each plane sample (invalid voxels dropped alike), and classifies
``(s, |grad f|)`` there (``tf_eval_gradient``). Integrating models only; there is no ``gradient``
option. A TF without gradient terms renders exactly as before.

Options
-------
model : {"emission_absorption", "absorption", "mip", "minip"}
    A TF with gradient terms needs an integrating model (see above).
step : float
    Distance between the planes. Default: the voxel resolution along the view ("gängigerweise
    Voxelauflösung"), one voxel-index unit along the view direction, ``1 / |d / spacing|``.
interpolation : {"trilinear", "nearest"}
    Default ``"nearest"`` for a labels volume (``kind="labels"``), which rejects ``"trilinear"``.
compositing : {"back_to_front", "front_to_back"}
    Default back to front, as the lecture draws the polygons.
early_termination : float or None
    Front to back only (default None: off).
clip_planes : sequence of (point, normal) or None
    Keep ``(x - point) . normal >= 0`` (world; at most 8 planes), applied at the sample positions: a
    sample outside contributes nothing (its whole slab is dropped), so a cut is resolved to one
    ``step`` (ray casting cuts exactly; ``tests/test_clip.py`` compares the two).
crop : (lo, hi) or None
    Keep the world box ``lo <= x <= hi``, at the sample positions as ``clip_planes``.
empty_space_skipping : bool
    Default True: a slice sample in a macro cell flagged empty is not reconstructed (see "Speed");
    the image is the same either way.
macrocell_size : int
    Voxels per macro-cell edge (default 8), as for ``raycast``.
tf_table_tolerance : float or None
    As for ``raycast`` (default 1e-5): emission-absorption and absorption samples of solid material
    on a full slab (all but a last one cut at the back) take their premultiplied colour and opacity
    from a step table (the exact TF and opacity correction in float64 at 1024 to 65536 scalar nodes,
    interpolated linearly) wherever its measured error over all four channels is at most this; the
    cells that cannot meet it are classified exactly, no table if more than 1/64 would be. A
    perspective ray crosses its slabs over ``step / cos phi``, from ``step`` to ``step * stretch``
    over the image (:func:`table_stretch`), so its table also spans those lengths, linear between
    up to 16 length nodes (``stretched_table.stretch_lengths``), its error the one measured at the
    length nodes plus a bound on the length interpolation (``scene_params.step_table_error``).
    ``info["tf_table"]`` reports ``size``, ``max_error``, ``exact_cells``, ``tolerance`` (and
    ``lengths``, ``stretch``); ``None`` classifies every sample exactly, the image of the method
    before the table bit for bit. A pixel of ``N`` samples is within ``2 N max_error`` (plus float32
    rounding) of it. Not for ``mip`` / ``minip`` or a TF with gradient terms.
trace : bool
    Put the world vertices of every polygon in ``img.info["polygons"]`` (drawing order).
    Also the samples each pixel took, int32 ``(H, W)``, in ``img.info["samples_per_pixel"]``.
threads, device
    As for ``raycast``; the image is bit-identical for any thread count.

``img.info`` always reports ``slices`` (the number of planes), ``step``, ``samples`` (the slice samples
covering the pixels, skipped ones included), ``skipped_samples``, ``empty_cell_fraction``, ``tf_table``,
``loop`` (``"solid"`` or ``"general"``, see "Speed") and the timings.

Speed
-----
The step table (``tf_table_tolerance``, within its stated bound, ``tests/test_slicing3d_table.py``)
and three shortcuts, none of which changes a bit of the image (``tests/test_slicing3d_shortcuts.py``):
the planes are cut in one vectorised numpy pass (:func:`view_slices`, the same vertices as
:func:`plane_polygon` bit for bit); a sample inside the box shrunk by :func:`coverage_margin` on a
polygon without short edges (:func:`robust_polygons`) is covered without the edge tests, which would
accept it; and a sample in a macro cell whose flags (``scene_params.macrocell_params``, the exact tests
of ``empty_flags``: opacity 0 on the cell's range, or one value where it is 0) promise it adds nothing
is not reconstructed (:func:`empty_cells`, with the step table's own cells tested as for ``raycast``;
``mip`` / ``minip``: cells without a valid voxel), its cell found by walking the cells along the
pixel's ray, not looked up per sample. Every
pixel marches its own slices in one kernel thread and composites in registers, so there is no
per-slice launch or framebuffer pass; pixels go in :data:`PIXEL_BLOCK` squares, and two live slices
are sampled before either is blended (``slicing3d_kernel``'s docstring); the common scene (no invalid
voxels, trilinear, step table, a TF without gradient terms) takes the solid loop (:data:`SOLID_LOOP`,
``info["loop"]``: ``"solid"`` or ``"general"``; four live samples in flight, the field and table as
kernel arguments), the same image bit for bit. Bench scene, kernel CPU time
on one thread, 128^3 -> 256^2: 0.33-0.39 s before, 0.24-0.30 s with the walk and the squares (the
squares alone 0.93-0.98x), then 0.77-0.99x (median 0.85) with the pairs; at 256^3 -> 512^2 against
VTK ``fixed_point`` in one process (2 threads, loaded machine) 1.95-2.11 -> 1.45-1.52. Crossing a
run of empty cells in one step (its slices counted without their coverage test) gained nothing
measurable: a skipped slice costs a few ns. Back to front (the default) has no early termination: it is
front to back only, as documented above. The solid loop, 256^3 -> 512^2 against VTK in one process
(2 threads, load 9-15, five processes each, alternating): 1.51-1.70 (median 1.57) before, 1.40-1.66
(median 1.47) after. Where its time goes (one thread, 128^3 -> 256^2, parts left out in turn):
finding the samples (plane crossing, coverage, the walk) about 45 %, the step table about 30 %, the
corners and the blending the rest; a one-length lookup in place of the bilinear one measured no
cheaper, and a per-pixel table row interpolated once in length would cost one blend per scalar node
(4096 here) per pixel against ~200 samples, so the lookup stays bilinear. The live samples equal ray
casting's at the same distance (13.5 M at 256^3 -> 512^2); the empty ones (7.8 M more) only cost the
crossing and the walk. Session 10, also bit for bit (the solid loop against the general one): a sample
in the ray's interval through the box shrunk twice by the coverage margin on a robust polygon is
covered without the box test and indexed without the clamp, and one in a step-table cell whose nodes
are all 0 (:func:`zero_cells`; 29 % of the bench's live samples) is not looked up or blended. Single
thread, 256^3 -> 512^2, one process, 7 alternating rounds: 93.7 -> 79.3 ns per sample (148 -> 125 ns
per live one; median per-round ratio 0.835, 0.81-0.90); slicing3d / VTK in 8 alternating pairs of
processes (2 threads, load 2-16): 1.39-1.72 (median 1.65) before, 1.31-1.83 (median 1.43) after, at
load 2-4 (the last three pairs) 1.39-1.72 and 1.32-1.48. The time
left is the live samples' trilinear reconstruction and bilinear table lookup, about 30 % each (one
thread, 128^3 -> 256^2, parts left out in turn; a one-length lookup would be 20 % faster, but the
perspective table needs both lengths), and the geometry, walk and blending. Session 11, bit for bit
(``slicing3d_solid_kernel``'s docstring): the solid loop is a kernel of its own. It reads the field and
the table with strides the compiler knows, takes runs of four sure, robust, live planes without
per-sample tests, and blends full slabs through an inline stretched-table lookup. One thread, 256^3 ->
512^2, against the session-10 loop in one process: 78.4 -> 68.8 ns a sample (ratio of minima 0.878,
median per-round 0.943).

Session 12, two threads (256^3 -> 512^2). The 16 tiles of 32 rows are balanced: scheduled greedily on
two threads by their sample counts, as the pool takes them, they end within 0.1 % of half the total
(64, 8 or 2 tiles: 0.01-4.3 %). The second core's memory traffic costs little: one thread with a
streaming or a random-access process (24 or 512 MB) on the other core took 0.99-1.07x its CPU time.
Kernel thread CPU time summed over the tiles (``time.thread_time`` around each launch), two threads
against one, slicing3d and ``raycast`` alternating in one process at load 7-9, medians of two runs of
5 rounds: 1.17 and 0.97 (per round 0.87-1.29) for slicing3d, 1.19 and 0.95 (0.71-1.34) for ray
casting, 1.13 and 0.92 with two tiles of 256 rows; at load 4-6 per tile 0.86-0.91. Pixel squares of 4, 16 or 32 and tiles of 8 or 256 rows moved it within that noise. So
the extra CPU of two threads is the machine's and ray casting's too, not the tiling's; the tiling
stays. The plane cutting (:func:`view_slices`) merges each candidate vertex against every earlier
one in one numpy step (the same booleans): 16-31 -> 10-12 ms at 410 planes.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import _device, _validate
from ..kernels import constants
from .. import models as _models
from . import gradient_tf, launch, scene_params
from .registry import MethodSpec, Option, register_method
from . import options as _options
from . import slicing3d_kernel as _kernel_module
from . import slicing3d_solid_kernel as _solid_kernel_module

MODELS = ("emission_absorption", "absorption", "mip", "minip")
OPTIONS = _options.table(
    "interpolation", "early_termination", "clip_planes", "crop", "empty_space_skipping", "macrocell_size",
    "tf_table_tolerance", "threads", "device",
    step={"doc": "distance between the view-aligned planes; None: one voxel along the view, 1 / |d / spacing|"},
    compositing={"default": "back_to_front", "doc": "drawing order of the proxy polygons"},
    trace=Option(False, check=lambda v, ctx: _validate.boolean("trace", v),
                 doc="the proxy polygons and their depths in img.info"))
MAX_SLICES = 1 << 16
_MAX_VERTS = 6
#: The coverage shortcut (:func:`coverage_margin`): the box shrunk by this times ``D``, polygons with
#: no edge shorter than ``SHORT_EDGE`` of their diameter
COVERAGE_MARGIN = 3.0e-4
SHORT_EDGE = 0.02
#: Pixels are visited in squares of this many pixels a side (``geometry.pixel_in_blocks``)
PIXEL_BLOCK = 8
#: Whether a scene the solid loop covers takes it (``slicing3d_kernel.march_solid``; ``info["loop"]``);
#: False: the general loop, the same image bit for bit (the tests' reference)
SOLID_LOOP = True

# The 12 box edges as pairs of corner indices (corner bit a set = upper end along axis a)
_EDGES = [(c, c | (1 << a)) for a in range(3) for c in range(8) if not c & (1 << a)]


def default_step(vol, forward):
    """The voxel resolution along ``forward``: the world length of one voxel-index unit along the
    view, ``h = 1 / |forward / spacing|`` (``spacing`` for an axis view, continuous in the direction,
    so the slice count does not jump where the dominant axis of an anisotropic volume changes).

    Parameters
    ----------
    vol : Volume
        The volume (its spacing).
    forward : array_like
        The unit view direction, world ``(x, y, z)``.

    Returns
    -------
    float
        The step in world units.
    """
    return float(1.0 / np.linalg.norm(np.asarray(forward, dtype=np.float64) / vol.spacing))


def box_corners(vol):
    """The 8 box corners in volume-local coordinates, corner ``c`` having bit ``a`` for the upper end.

    Parameters
    ----------
    vol : Volume
        The volume; its box of voxel centres.

    Returns
    -------
    numpy.ndarray
        (8, 3), world ``(x, y, z)`` relative to ``vol.origin``.
    """
    extent = vol.bounds[1] - vol.bounds[0]
    return np.array([[extent[a] if c & (1 << a) else 0.0 for a in range(3)] for c in range(8)])


def plane_polygon(corners, eye, forward, right, up, z, tol):
    """Intersection of the plane ``forward . (x - eye) = z`` with the box: vertices (m, 3), counter-
    clockwise seen along ``forward`` in the ``(right, up)`` frame, and their plane coordinates (m, 2).

    One plane at a time: the reference of :func:`view_slices`, which cuts every plane at once with
    the same arithmetic (the same vertices, bit for bit).

    Parameters
    ----------
    corners : numpy.ndarray
        (8, 3) box corners (:func:`box_corners`).
    eye : numpy.ndarray
        (3,) the camera position, same frame.
    forward, right, up : numpy.ndarray
        (3,) the camera's unit basis.
    z : float
        The plane's depth along ``forward`` from ``eye``, world units.
    tol : float
        Vertices closer than this (max norm, world units) are merged.

    Returns
    -------
    verts : numpy.ndarray
        (m, 3), ``m`` 3 to 6; (0, 3) when the plane misses the box or touches it in fewer than 3 points.
    uv : numpy.ndarray
        (m, 2) coordinates along ``right`` and ``up`` relative to ``eye``.
    """
    depth = (corners - eye) @ forward - z
    pts = []
    for ca, cb in _EDGES:
        fa, fb = depth[ca], depth[cb]
        if fa == 0.0:
            pts.append(corners[ca])
        if fb == 0.0:
            pts.append(corners[cb])
        if fa * fb < 0.0:
            pts.append(corners[ca] + (corners[cb] - corners[ca]) * (fa / (fa - fb)))
    unique = []
    for p in pts:
        if all(np.max(np.abs(p - q)) > tol for q in unique):
            unique.append(p)
    if len(unique) < 3:
        return np.zeros((0, 3)), np.zeros((0, 2))
    return _angular_order(np.array(unique), eye, right, up)


def _angular_order(verts, eye, right, up):
    """``(verts, uv)`` of a convex polygon sorted by angle around the centroid of its plane coordinates."""
    uv = np.stack([(verts - eye) @ right, (verts - eye) @ up], axis=-1)
    centre = uv.mean(axis=0)
    order = np.argsort(np.arctan2(uv[:, 1] - centre[1], uv[:, 0] - centre[0]), kind="stable")
    return verts[order], uv[order]


def _cut_planes(corners, eye, forward, right, up, depth, tol):
    """:func:`plane_polygon` for every depth at once, vectorised over the planes with elementwise the
    same float64 operations in the same order (``tests/test_slicing.py`` checks the vertices bit for
    bit). Returns ``verts`` (K, 6, 3), ``uv`` (K, 6, 2), zero-padded, and the vertex counts (K,)
    (0 where the plane touches the box in fewer than 3 points)."""
    edges = np.array(_EDGES)
    ca, cb = edges[:, 0], edges[:, 1]
    f = ((corners - eye) @ forward)[None, :] - depth[:, None]  # (K, 8): plane_polygon's `depth`
    fa, fb = f[:, ca], f[:, cb]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = corners[ca][None] + (corners[cb] - corners[ca])[None] * (fa / (fa - fb))[..., None]
    k = len(depth)
    # Candidates in plane_polygon's order: per edge its lower corner, its upper corner, the crossing
    cand = np.stack([np.broadcast_to(corners[ca], (k, 12, 3)), np.broadcast_to(corners[cb], (k, 12, 3)), cross],
                    axis=2).reshape(k, 36, 3)
    valid = np.stack([fa == 0.0, fb == 0.0, fa * fb < 0.0], axis=2).reshape(k, 36)
    keep = np.zeros_like(valid)
    slots = np.flatnonzero(valid.any(axis=0))
    for n, i in enumerate(slots):
        ok = valid[:, i].copy()
        if n:  # a point within tol of an earlier kept one is merged into it (all earlier slots at once)
            far = np.max(np.abs(cand[:, i, None] - cand[:, slots[:n]]), axis=-1) > tol
            ok &= ~np.any(keep[:, slots[:n]] & ~far, axis=1)
        keep[:, i] = ok
    counts = keep.sum(axis=1)
    counts[counts < 3] = 0
    # The kept points to the front, in order; at most 6 (a plane cuts a box in at most a hexagon)
    first = np.argsort(~keep, axis=1, kind="stable")[:, :_MAX_VERTS]
    slot = np.arange(_MAX_VERTS)[None, :] < counts[:, None]
    verts = np.where(slot[..., None], np.take_along_axis(cand, first[..., None], axis=1), 0.0)
    rel = verts.reshape(-1, 3) - eye
    uv = np.stack([rel @ right, rel @ up], axis=-1).reshape(k, _MAX_VERTS, 2)  # the (m, 3) @ (3,) per row
    # uv.mean(axis=0) of each polygon: the rows summed in order, then divided by the count
    total = uv[:, 0].copy()
    for i in range(1, _MAX_VERTS):
        total = np.where(slot[:, i, None], total + uv[:, i], total)
    with np.errstate(divide="ignore", invalid="ignore"):
        centre = total / counts[:, None]
        angle = np.where(slot, np.arctan2(uv[..., 1] - centre[:, None, 1], uv[..., 0] - centre[:, None, 0]), np.inf)
    order = np.argsort(angle, axis=1, kind="stable")
    return (np.where(slot[..., None], np.take_along_axis(verts, order[..., None], axis=1), 0.0),
            np.where(slot[..., None], np.take_along_axis(uv, order[..., None], axis=1), 0.0), counts)


def robust_polygons(uv, counts):
    """Per polygon whether every edge is at least :data:`SHORT_EDGE` of its diameter (the polygons
    whose interior samples skip the edge tests, see :func:`coverage_margin`).

    Parameters
    ----------
    uv : numpy.ndarray
        (K, 6, 2) the polygons' plane coordinates in order, zero-padded.
    counts : numpy.ndarray
        (K,) vertices per polygon (0 for none).

    Returns
    -------
    numpy.ndarray
        ``int32`` per polygon, 1 for robust, 0 otherwise (also for fewer than 3 vertices).
    """
    idx = np.arange(uv.shape[1])[None, :]
    slot = idx < counts[:, None]
    nxt = np.where(idx + 1 < counts[:, None], idx + 1, 0)  # the next vertex, the first after the last
    edge = np.linalg.norm(np.take_along_axis(uv, nxt[..., None], axis=1) - uv, axis=-1)
    shortest = np.where(slot, edge, np.inf).min(axis=1)
    pair = slot[:, :, None] & slot[:, None, :]
    diameter = np.where(pair, np.linalg.norm(uv[:, :, None] - uv[:, None, :], axis=-1), 0.0).max(axis=(1, 2))
    return ((counts >= 3) & (shortest >= SHORT_EDGE * diameter)).astype(np.int32)


def coverage_margin(vol, cam):
    """The margin ``m`` by which the box is shrunk for the coverage shortcut: a sample inside the
    shrunk box on a :func:`robust_polygons` polygon is covered without the edge tests.

    ``m = COVERAGE_MARGIN * D``, with ``D`` the largest distance from the eye to a box corner plus
    the box diagonal, which bounds every coordinate the kernel rounds (sample, ray origin, plane
    coordinates, polygon vertices). A sample ``x`` inside the shrunk box lies, moved along the view
    onto its plane (its float32 depth is off by a few ulps of ``D``), inside the box by nearly
    ``m``, so the exact polygon contains the in-plane disc of radius ``~m`` around it and every
    edge's cross product is at least ``|e| m``. The float32 rounding of the plane coordinates, the
    vertices and the cross product moves that by at most a few ulps of ``D`` (say 8, ``8 * 2^-24 D
    = 4.8e-7 D``) times ``|e| + |r|``, with ``r`` the vector from the edge's first vertex, at most
    the diameter, so at most ``|e| / SHORT_EDGE``: below ``4.8e-7 D |e| (1 + 1 / SHORT_EDGE) =
    2.5e-5 D |e|``, a twelfth of ``m |e| = 3e-4 D |e|``. ``polygon_covers`` therefore accepts every
    such sample (its own tolerance ``edge_eps`` only widens the polygon), and the shortcut changes
    no pixel.

    Parameters
    ----------
    vol : Volume
        The volume.
    cam : Camera
        The camera.

    Returns
    -------
    float
        ``m`` in world units.
    """
    eye = cam.position - vol.origin
    far = float(np.max(np.linalg.norm(box_corners(vol) - eye, axis=1)))
    return COVERAGE_MARGIN * (far + float(vol.diagonal))


def view_slices(vol, cam, step):
    """Slab boundaries, plane depths and proxy polygons for ``cam`` (volume-local coordinates).

    Returns a dict with ``first`` (a_0), ``full`` (the slabs ``0 ... full - 1`` have the whole thickness
    ``step``: all but a last one cut at the back), ``depth`` (K,), ``thickness`` (K,), ``polygons`` (list of
    (m, 3)), ``uv`` (list of (m, 2)), and ``uv_padded`` (K, 6, 2) with ``counts`` (K,) the same
    plane coordinates as one zero-padded array.

    Parameters
    ----------
    vol : Volume
        The volume.
    cam : Camera
        The camera; perspective planes start just in front of the eye.
    step : float
        Slab spacing in world units; more than ``MAX_SLICES`` slabs is a ``ValueError``.

    Returns
    -------
    dict
        As above; the slabs ``[first + k step, min(first + (k + 1) step, z_max)]`` tile the box's depth
        range, and ``depth`` holds their midpoints.
    """
    right, up, forward = cam.basis
    eye = cam.position - vol.origin
    corners = box_corners(vol)
    z_corner = (corners - eye) @ forward
    z_min, z_max = float(z_corner.min()), float(z_corner.max())
    first = z_min
    if not cam.parallel_projection:
        first = max(z_min, 1e-6 * max(vol.diagonal, 1e-300))  # planes behind the eye are not drawn
    empty = dict(first=first, full=0, depth=np.zeros(0), thickness=np.zeros(0), polygons=[], uv=[],
                 uv_padded=np.zeros((0, _MAX_VERTS, 2)), counts=np.zeros(0, dtype=np.int64))
    if z_max <= first:
        return empty
    ratio = (z_max - first) / step
    count = max(1, int(math.ceil(ratio - 1e-9 * max(ratio, 1.0))))
    if count > MAX_SLICES:
        raise ValueError(f"step {step:g} gives {count} slices; at most {MAX_SLICES} are supported "
                         f"(use step >= {(z_max - first) / MAX_SLICES:g})")
    a = first + step * np.arange(count)
    e = np.minimum(a + step, z_max)
    depth = 0.5 * (a + e)
    tol = 1e-9 * max(vol.diagonal, 1e-300)
    verts, uv, counts = _cut_planes(corners, eye, forward, right, up, depth, tol)
    return dict(first=first, full=int(np.count_nonzero(a + step <= z_max)), depth=depth, thickness=e - a, polygons=[v[:n] for v, n in zip(verts, counts)],
                uv=[w[:n] for w, n in zip(uv, counts)], uv_padded=uv, counts=counts)


def gradient_texture(wp, vol, device, threads):
    """The per-voxel ``|grad f|`` (central differences, ``scene_params.voxel_gradient``) as a
    ``VolumeParams`` of the volume's grid and validity, sampled like the scalar (computed only for a
    TF with gradient terms; cached on the volume).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume.
    device : str
        The Warp device.
    threads : int
        CPU threads computing the gradient.

    Returns
    -------
    VolumeParams
        ``scene_params.volume_params`` with ``field`` (and ``field_flat``) the magnitudes.
    """
    gmag = scene_params.voxel_gradient(wp, vol, "central", device, threads)
    gp = scene_params.volume_params(wp, vol, device)
    gp.field = gmag
    gp.field_flat = gmag.reshape((-1,))
    return gp


def resolve_options(vol, cam, given):
    """Validate and complete the slicing3d options (the default step is one voxel along the view).

    Parameters
    ----------
    vol : Volume
        The volume.
    cam : Camera
        The camera (its view direction sets the default ``step``, :func:`default_step`).
    given : dict
        The options the caller passed, ``model`` included if given.

    Returns
    -------
    dict
        ``model`` and every option (:func:`.launch.resolve_object_order_options`), ``step`` filled in.
    """
    opt = launch.resolve_object_order_options("slicing3d", vol, cam, given, OPTIONS, MODELS)
    if given.get("step") is None:
        opt["step"] = default_step(vol, cam.direction)
    return opt


def table_stretch(cp):
    """The longest full-slab segment over ``step``: ``1 / cos phi`` of the pixel centre farthest from
    the view axis (a corner), ``sqrt(1 + (u w)^2 + (v h)^2)`` with ``u = 1 - 1 / W``, ``v = 1 - 1 / H``
    and ``w, h`` the half extents of the image plane at distance 1; widened by 1e-6 for the kernel's
    float32 ``1 / cos phi``. 1 for a parallel projection (every ray crosses a slab over ``step``).

    Parameters
    ----------
    cp : CameraParams
        The camera (``scene_params.camera_params``).

    Returns
    -------
    float
    """
    if cp.parallel != 0:
        return 1.0
    u = (1.0 - 1.0 / cp.width) * float(cp.half_width)
    v = (1.0 - 1.0 / cp.height) * float(cp.half_height)
    return math.sqrt(1.0 + u * u + v * v) * (1.0 + 1.0e-6)


def step_table(wp, tf, opt, cp, device):
    """The step table of the full slabs (``scene_params.step_table_params`` over the view's lengths
    ``[step, step * table_stretch(cp)]``) and its ``img.info["tf_table"]``; none (``size`` 0) for
    ``tf_table_tolerance=None``, the projection models and a TF with gradient terms.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    tf : TransferFunction
        The transfer function.
    opt : dict
        The resolved options (``model``, ``step``, ``tf_table_tolerance``).
    cp : CameraParams
        The camera.
    device : str
        The Warp device.

    Returns
    -------
    params : StepTableParams
    info : dict
    """
    tabulate = opt["model"] in ("emission_absorption", "absorption") and not gradient_tf.needs_gradient(tf)
    st, info = scene_params.step_table_params(wp, tf, float(opt["step"]), opt["tf_table_tolerance"] if tabulate
                                              else None, device, stretch=table_stretch(cp))
    if not tabulate:
        info = {"size": 0, "reason": "not used: tabulated only for emission_absorption and absorption by the "
                                     "scalar alone"}
    return st, info


def zero_cells(st):
    """The step table's leading and trailing runs of cells whose nodes are all exactly 0:
    ``(zero_lo, zero_hi)``, cells ``i < zero_lo`` and ``i >= zero_hi`` (the solid loop skips the
    lookup and the compositing of a sample there, ``slicing3d_kernel.composite_solid``: its value
    would be 0, which changes no pixel). A cell is zero when both its nodes (every length node, the
    node and slope of a one-length table) are 0 in all four channels and it is not marked for exact
    classification; ``(0, size - 1)`` (none) without a table.

    Parameters
    ----------
    st : StepTableParams
        The step table (:func:`step_table`).

    Returns
    -------
    tuple of int
    """
    size = int(st.size)
    if size < 2:
        return 0, max(size - 1, 0)
    cells = st.cells.numpy().reshape(-1, 4)
    lengths, exact = int(st.lengths), int(st.has_exact)
    if lengths > 1:
        rows = cells[: size * (lengths + exact)].reshape(size, lengths + exact, 4)
        node_zero = np.all(rows[:, :lengths] == 0.0, axis=(1, 2))
        zero = node_zero[:-1] & node_zero[1:]
        if exact:
            zero &= ~(rows[:-1, lengths, 3] < 0.0)
    else:
        pairs = cells[: 2 * (size - 1)].reshape(size - 1, 2, 4)
        zero = np.all(pairs == 0.0, axis=(1, 2))  # the node (no marker: alpha 0) and the slope
    lo = int(np.argmin(zero)) if not zero.all() else size - 1
    hi = size - 1 - (int(np.argmin(zero[::-1])) if not zero.all() else size - 1)
    return lo, max(hi, lo)


def empty_cells(wp, vol, tf, opt, device, threads, st=None):
    """The macro cells whose samples the kernel may leave out, and the fraction flagged.

    Emission-absorption and absorption: cells where the TF's opacity is exactly 0 on the cell's
    range (``scene_params.macrocell_params`` with ``SKIP_EMPTY_FLAGS``: the range test, and for a
    TF without gradient terms the single-value test of ``empty_flags.tf_zero_at``); a gradient
    factor is at most 1 and a 2-D TF is tested by its largest opacity over ``g``. ``mip`` /
    ``minip``: only cells without a valid voxel. Either way a sample in a flagged cell would leave
    the pixel exactly as it is. ``empty_space_skipping=False``: nothing (fraction 0).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    opt : dict
        The resolved options (``model``, ``empty_space_skipping``, ``macrocell_size``).
    device : str
        The Warp device.
    threads : int
        CPU threads building the min / max grid.
    st : StepTableParams, optional
        The step table (:func:`step_table`): a cell is empty only where its cells are 0 too.

    Returns
    -------
    params : MacroCellParams
    fraction : float
        The fraction of cells flagged empty; 0 turns the lookups off.
    """
    if not opt["empty_space_skipping"]:
        return _no_cells(wp, device), 0.0
    integrating = opt["model"] in ("emission_absorption", "absorption")
    mode = constants.SKIP_EMPTY_FLAGS if integrating else constants.SKIP_NONE
    return scene_params.macrocell_params(
        wp, vol, tf, mode=mode, size=opt["macrocell_size"], device=device, threads=threads, step_table=st,
        exact_points=integrating and not gradient_tf.needs_gradient(tf) and vol.kind != "labels")


def _no_cells(wp, device):
    """A one-cell ``MacroCellParams`` that flags nothing (the kernel does not read it then)."""
    from ..kernels import macrocells

    p = macrocells.MacroCellParams()
    p.empty = wp.zeros((1, 1, 1), dtype=wp.uint8, device=device)
    p.empty_flat = p.empty.reshape((-1,))
    p.minmax = wp.zeros((1, 1, 1), dtype=wp.vec2, device=device)
    p.size = 1
    p.inv_size = 1.0
    p.mode = int(constants.SKIP_NONE)
    return p


def render_slicing3d(vol, tf, cam, **opt):
    """Render ``vol`` by 3-D texture slicing (options resolved by :func:`resolve_options`).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    cam : Camera
        The camera, orthographic or perspective.
    **opt
        Every option, resolved (``model`` included).

    Returns
    -------
    Image
        ``rgba`` ``(H, W, 4)``, ``scalar`` for ``mip`` / ``minip``, and ``info`` with the entries the
        module docstring lists.
    """
    t_start = time.perf_counter()
    wp = _device.warp()
    device, threads = opt["device"], opt["threads"]

    sl = view_slices(vol, cam, opt["step"])
    count = len(sl["depth"])
    verts = np.zeros((max(count, 1), _MAX_VERTS, 2), dtype=np.float32)
    nverts = np.zeros(max(count, 1), dtype=np.int32)
    verts[:count] = sl["uv_padded"]
    nverts[:count] = sl["counts"]
    vs = _kernel_module.ViewSlices()
    vs.depth = wp.array(np.resize(sl["depth"], max(count, 1)).astype(np.float32), dtype=float, device=device)
    vs.thickness = wp.array(np.resize(sl["thickness"], max(count, 1)).astype(np.float32), dtype=float,
                            device=device)
    vs.verts = wp.array(verts, dtype=wp.vec2, device=device)
    vs.nverts = wp.array(nverts, dtype=int, device=device)
    vs.count = count
    vs.first_depth = float(sl["first"])
    vs.step = float(opt["step"])
    vs.edge_eps = float(1e-5 * vol.diagonal)
    robust = np.zeros(max(count, 1), dtype=np.int32)
    robust[:count] = robust_polygons(sl["uv_padded"], sl["counts"])
    vs.robust = wp.array(robust, dtype=int, device=device)
    margin = coverage_margin(vol, cam)
    extent = vol.bounds[1] - vol.bounds[0]
    vs.inner_lo = wp.vec3(*(float(margin) for _ in range(3)))
    vs.inner_hi = wp.vec3(*(float(v - margin) for v in extent))
    vs.sure_lo = wp.vec3(*(float(2.0 * margin) for _ in range(3)))
    vs.sure_hi = wp.vec3(*(float(v - 2.0 * margin) for v in extent))
    vs.full_count = sl["full"]

    sp = _kernel_module.Slice3DParams()
    sp.model = _models.code(opt["model"])
    sp.interpolation = constants.INTERPOLATIONS[opt["interpolation"]]
    sp.compositing = constants.COMPOSITINGS[opt["compositing"]]
    sp.termination = _options.kernel_termination(opt["early_termination"])
    sp.clip = scene_params.clip_params(wp, opt["clip_planes"], opt["crop"], vol.origin, device)
    sp.block = PIXEL_BLOCK
    cp = scene_params.camera_params(wp, cam, vol)
    vp = scene_params.volume_params(wp, vol, device)
    # The |grad f| texture only for a TF with gradient terms (the kernel reads it only then)
    gp = gradient_texture(wp, vol, device, threads) if gradient_tf.needs_gradient(tf) else vp
    tfp = scene_params.tf_params(wp, tf, device)
    st, table_info = step_table(wp, tf, opt, cp, device)
    mc, empty_fraction = empty_cells(wp, vol, tf, opt, device, threads, st)
    sp.skip = int(empty_fraction > 0.0)
    solid = bool(SOLID_LOOP and st.size > 0 and vp.has_invalid == 0 and opt["interpolation"] == "trilinear"
                 and not gradient_tf.needs_gradient(tf))
    sp.zero_lo, sp.zero_hi = zero_cells(st) if solid else (0, max(int(st.size) - 1, 0))
    skipped = wp.empty(cam.width * cam.height, dtype=int, device=device)

    if solid:
        kernel = _solid_kernel_module.slicing3d_solid_kernel
        if not (vp.field_flat.is_contiguous and st.cells.is_contiguous):
            raise RuntimeError("slicing3d: the solid loop reads the field and the step table as contiguous arrays")
        inputs = [cp, vp, tfp, st, vs, sp, mc, skipped, vp.field_flat, st.cells, vs.depth, vs.robust,
                  vp.field_flat.ptr, st.cells.ptr]
    else:
        kernel = _kernel_module.slicing3d_kernel
        inputs = [cp, vp, gp, tfp, st, vs, sp, mc, skipped, vp.field_flat, st.cells]
    rgba, scalar, samples, tiles, kernel_seconds = launch.launch_pixels(wp, kernel, cam, inputs, device=device,
                                                                        threads=threads)

    info = {
        "options": dict(opt),
        "slices": count,
        "step": float(opt["step"]),
        "threads": threads if device == "cpu" else 1,
        "tiles": tiles,
        "device": device,
        "kernel_seconds": kernel_seconds,
        "empty_cell_fraction": empty_fraction,
        "skipped_samples": int(skipped.numpy().astype(np.int64).sum()),
        "tf_table": table_info,
        "loop": "solid" if solid else "general",
    }
    if opt["trace"]:
        order = list(range(count - 1, -1, -1)) if opt["compositing"] == "back_to_front" else list(range(count))
        info["slice_order"] = order
        info["polygons"] = [sl["polygons"][k] + vol.origin for k in order]
        info["slice_depths"] = [float(sl["depth"][k]) for k in order]
    img = launch.output_image("slicing3d", opt, cam, rgba, scalar, samples, info)
    img.info["seconds"] = time.perf_counter() - t_start
    return img


register_method(MethodSpec(
    "slicing3d", render_slicing3d, MODELS, OPTIONS, resolve=resolve_options,
    bytes_per_voxel=0,  # samples the one float32 field
    sweep={"step_voxels": (2.0, 1.0, 0.5, 0.25), "image_scale": (1.0, 0.5, 0.25),
           "interpolation": ("trilinear", "nearest")},
    sweep_quick={"step_voxels": (2.0, 1.0, 0.5), "image_scale": (1.0, 0.5),
                 "interpolation": ("trilinear", "nearest")},
    cost=85.0,
    auto=[{"step_voxels": 1.0}, {"step_voxels": 0.5}],
    doc="3-D texture slicing: view-aligned proxy polygons through one 3-D texture"))
