"""The pixels whose rays can meet the clip box: a rectangle, so a ray that misses costs two compares.

A ray that misses the box of voxel centres (``raycast_kernel.ray_in_volume``, narrowed by ``crop``)
still pays for its camera ray and its slab test (about 90 ns on one CPU thread, the bench camera:
about two thirds of its 512^2 rays miss). The box is convex, so its image is the convex hull of its
eight corners' images; :func:`pixel_rectangle` bounds those with a margin of :data:`MARGIN`
pixels (float32 rounding of the kernel's camera ray and slab test is below 1e-5 of a pixel), and
``raycast_composite_kernel`` writes the miss, ``(0, 0, 0, 0)`` and no samples, for a pixel outside
it without casting its ray: the same image and samples bit for bit. A corner on or behind the eye's
plane (the eye inside or beside the box) gives the whole image.

Projection (``geometry.camera_ray``): pixel ``(row, col)`` has ``u = 2 (col + 1/2) / W - 1``,
``v = 1 - 2 (row + 1/2) / H``; a point ``x`` with ``r = x - eye`` projects to ``u = (r . right) /
((r . forward) w)``, ``v = (r . up) / ((r . forward) h)`` (perspective; orthographic without the
division by ``r . forward``), ``w, h`` the half width and height of the image plane.

:func:`tile_spans` does the same per non-empty macro cell (session 13): per 4 x 4 pixel tile the
``t`` range in which its rays may meet material, so that ``raycast_composite_kernel`` casts no ray
in a tile that meets none and starts and ends the others' segments there (the same image and samples).
"""

import threading
import weakref

import numpy as np

from .unread_arrays import unread_array

#: Pixels added on every side of the corners' bounding rectangle.
MARGIN = 2


def pixel_rectangle(cp, box_lo, box_hi):
    """``(row_first, row_last, col_first, col_last)``, inclusive: the pixels whose rays may meet the box.

    Parameters
    ----------
    cp : CameraParams
        The camera in the kernel frame (``scene_params.camera_params``): ``position``, ``forward``,
        ``right``, ``up`` (orthonormal), ``half_width``, ``half_height``, ``parallel``, ``width``, ``height``.
    box_lo, box_hi : array_like, shape (3,)
        The clip box in the kernel frame (``VolumeParams.box_lo``, ``box_hi``).

    Returns
    -------
    tuple of int
        Rows and columns clamped to the image; the whole image where a corner is not in front of the eye.
    """
    width, height = int(cp.width), int(cp.height)
    whole = (0, height - 1, 0, width - 1)
    lo, hi = np.asarray(box_lo, dtype=np.float64), np.asarray(box_hi, dtype=np.float64)
    corners = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                        for k in (0, 1)])
    eye, fwd, right, up = (np.asarray(list(v), dtype=np.float64) for v in (cp.position, cp.forward, cp.right, cp.up))
    rel = corners - eye
    depth = rel @ fwd
    u, v = rel @ right, rel @ up
    if int(cp.parallel) == 0:
        if not np.all(depth > 1e-6 * np.linalg.norm(rel, axis=1)):
            return whole
        u, v = u / depth, v / depth
    u, v = u / float(cp.half_width), v / float(cp.half_height)
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        return whole
    cols = (u + 1.0) * (width / 2.0) - 0.5  # the inverse of u = 2 (col + 1/2) / W - 1
    rows = (1.0 - v) * (height / 2.0) - 0.5
    c0, c1 = int(np.floor(cols.min())) - MARGIN, int(np.ceil(cols.max())) + MARGIN
    r0, r1 = int(np.floor(rows.min())) - MARGIN, int(np.ceil(rows.max())) + MARGIN
    return (max(r0, 0), min(r1, height - 1), max(c0, 0), min(c1, width - 1))


#: World distance, in voxels, by which ``tile_spans`` grows each non-empty cell (the rays' rounding
#: in index space is about 1e-3 of a voxel).
SPAN_EXPAND_VOXELS = 0.5

_CELLS = weakref.WeakKeyDictionary()
_lock = threading.Lock()


def span_cells(wp, mc, device):
    """``(non_empty, boundary)``: flat indices of the non-empty cells, and of those with an empty (or
    outside) cell among their 26 neighbours; cached per flags array.

    A ray that starts outside every non-empty cell meets a boundary cell first among them (it enters
    its first non-empty cell from an empty neighbour or from outside the grid) and last (it leaves its
    last one the same way), so the boundary cells alone bound its ``t`` range and its pixel.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    mc : MacroCellParams
        The empty flags.
    device : str
        The Warp device.
    """
    flags = mc.empty
    with _lock:
        out = _CELLS.get(flags)
    if out is None:
        solid = flags.numpy() == 0
        inner = np.pad(solid, 1, constant_values=False)
        for axis in range(3):  # a 3^3 erosion, separable
            a = np.moveaxis(inner, axis, 0)
            a = np.concatenate([a[:1], a[:-2] & a[1:-1] & a[2:], a[-1:]])
            inner = np.moveaxis(a, 0, axis)
        inner = inner[1:-1, 1:-1, 1:-1]
        out = tuple(wp.array(np.flatnonzero(m).astype(np.int32), dtype=int, device=device)
                    for m in (solid, solid & ~inner))
        with _lock:
            _CELLS[flags] = out
    return out


def tile_spans(wp, kernel, cp, vp, mc, jitter_step, whole_box, device):
    """Per 4 x 4 pixel tile the ``t`` range in which its rays may meet a non-empty macro cell.

    ``kernel`` is ``raycast_composite_kernel.ray_span_tiles_kernel`` (one launch, one thread per
    cell). A tile whose range is empty (``t_hi < t_lo``) meets no such cell, so every ray in it
    samples nothing; the composite kernel looking up cells writes those pixels as misses without
    their rays and starts and ends the others' segments at the tile's range (the same segments
    sampled, the same image and samples). Where every ray starts outside the non-empty cells (the
    clip box is the whole volume's, no clipping planes, the eye or the image plane outside the box)
    only the boundary cells of :func:`span_cells` are projected.

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    kernel : warp.Kernel
        ``ray_span_tiles_kernel``.
    cp : CameraParams
        The camera in the kernel frame.
    vp : VolumeParams
        The volume (``box_lo``, ``box_hi``, ``inv_spacing``).
    mc : MacroCellParams
        The empty flags (``SKIP_EMPTY_FLAGS``).
    jitter_step : float
        The jitter's largest shift of a ray's ``t`` (the step), or 0 without jitter.
    whole_box : bool
        The rays are clipped to the whole volume's box (no crop, no clipping planes).
    device : str
        The Warp device.

    Returns
    -------
    tuple
        ``(spans, span_width)``: a Warp ``vec2`` array, ``(t_lo, -t_hi)`` for ``span_width * span_height``
        tiles, row-major.
    """
    tile = 1 << int(SPAN_TILE)
    width, height = -(-int(cp.width) // tile), -(-int(cp.height) // tile)
    spacing = 1.0 / np.asarray(list(vp.inv_spacing), dtype=np.float64)
    expand = SPAN_EXPAND_VOXELS * spacing
    lo, hi = (np.asarray(list(b), dtype=np.float64) for b in (vp.box_lo, vp.box_hi))
    eye, fwd = (np.asarray(list(v), dtype=np.float64) for v in (cp.position, cp.forward))
    if int(cp.parallel) == 0:
        outside = bool(np.any(eye < lo - 2 * expand) or np.any(eye > hi + 2 * expand))
    else:
        corners = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                            for k in (0, 1)])
        outside = bool(np.min((corners - eye) @ fwd) > 2 * float(np.max(expand)))
    non_empty, boundary = span_cells(wp, mc, device)
    cells = boundary if whole_box and outside else non_empty
    init = np.empty((width * height, 2), dtype=np.float32)
    init[:] = 1e30  # (t_lo, -t_hi): nothing met
    spans = wp.array(init, dtype=wp.vec2, device=device)
    if cells.shape[0] > 0:
        wp.launch(kernel, dim=int(cells.shape[0]), device=device,
                  inputs=[cp, mc, cells, wp.vec3(*(float(v) for v in int(mc.size) * spacing)), vp.box_lo, vp.box_hi,
                          wp.vec3(*(float(v) for v in expand)), float(SPAN_MARGIN), float(jitter_step), width, height,
                          spans])
    return spans, width


#: Pixels added on every side of a cell's rectangle in ``tile_spans`` (its corners' float32
#: projection is within 1e-4 of a pixel of the rays').
SPAN_MARGIN = 1

#: Tiles of ``tile_spans`` are ``2^SPAN_TILE`` pixels square (``raycast_composite_kernel.SPAN_TILE_SHIFT`` is
#: defined from it).
SPAN_TILE = 2



def no_spans(wp, device):
    """A one-tile dummy for ``tile_spans``' array where the kernel does not read it (cached per device).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    device : str
        The Warp device.
    """
    return unread_array(wp, wp.vec2, device)
