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
"""

import numpy as np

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


def tile_spans(wp, kernel, cp, vp, mc, jitter_step, device):
    """Per 8 x 8 pixel tile the ``t`` range in which its rays may meet a non-empty macro cell.

    ``kernel`` is ``raycast_composite_kernel.ray_span_tiles_kernel`` (one launch, one thread per
    cell). A tile whose range is empty (``t_hi < t_lo``) meets no such cell, so every ray in it
    samples nothing; the composite kernel looking up cells writes those pixels as misses without
    their rays and starts and ends the others' segments at the tile's range (the same segments
    sampled, the same image and samples).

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
    device : str
        The Warp device.

    Returns
    -------
    tuple
        ``(spans, span_width)``: a Warp ``vec2`` array of ``span_width * span_height`` tiles, row-major.
    """
    tile = 1 << int(SPAN_TILE)
    width, height = -(-int(cp.width) // tile), -(-int(cp.height) // tile)
    spacing = 1.0 / np.asarray(list(vp.inv_spacing), dtype=np.float64)
    init = np.empty((width * height, 2), dtype=np.float32)
    init[:, 0], init[:, 1] = 1e30, -1e30
    spans = wp.array(init, dtype=wp.vec2, device=device)
    size = int(mc.size)
    wp.launch(kernel, dim=int(mc.empty_flat.shape[0]), device=device,
              inputs=[cp, mc, wp.vec3(*(float(v) for v in size * spacing)), vp.box_lo, vp.box_hi,
                      wp.vec3(*(float(v) for v in SPAN_EXPAND_VOXELS * spacing)), float(MARGIN),
                      float(jitter_step), width, height, spans])
    return spans, width


#: Tiles of ``tile_spans`` are ``2^SPAN_TILE`` pixels square (``raycast_composite_kernel.SPAN_TILE_SHIFT``).
SPAN_TILE = 3

_NO_SPANS = {}


def no_spans(wp, device):
    """A one-tile dummy for ``tile_spans``' array where the kernel does not read it (cached per device).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    device : str
        The Warp device.
    """
    if device not in _NO_SPANS:
        _NO_SPANS[device] = wp.zeros(1, dtype=wp.vec2, device=device)
    return _NO_SPANS[device]
