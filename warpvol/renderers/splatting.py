"""``method="splatting"``: object-order splatting of voxel footprints (Westover, "Footprint evaluation
for volume rendering", SIGGRAPH 1990; sheet buffers: Westover 1991; elliptical footprints:
Zwicker, Pfister, van Baar & Gross, "EWA volume splatting", IEEE Visualization 2001).

Instead of sampling along rays, every voxel is *thrown* onto the image (lecture, Kapitel 11.5): its
reconstruction kernel, integrated along the viewing direction, leaves a 2-D footprint that is
weighted with the voxel's transfer-function colour and opacity and composited.

1. **Kernel and footprint table.** An isotropic Gaussian in voxel-index space, truncated at
   ``kernel_radius`` ``R`` voxels with ``sigma = R / 3`` and shifted to reach 0 there,
   ``h(r) ~ exp(-r^2 / 2 sigma^2) - exp(-R^2 / 2 sigma^2)``, normalised to unit volume (so the kernels
   of a lattice sum to about 1). Its line integral depends only on the squared distance
   ``u = a^2 + b^2`` of the ray from the voxel and has a closed form ``g(u)`` (erf and exp,
   :mod:`.splatting_footprint`). By default (``footprint="table"``, Westover's footprint table) it is
   tabulated once per radius at 1024 nodes over ``u`` in ``[0, R^2]`` and interpolated linearly:
   at most ``h^2 / 8 max |g''|`` per cell (``g`` is convex, ``g''`` has an integrable ``1 / sqrt``
   singularity at ``u = R^2`` whose last cell errs by ``(16/81) k N E h^{3/2}``), 2.5e-6 of the peak
   ``g(0)`` for any ``R``; with float32 rounding ``img.info["footprint_error_bound"]`` = 6.5e-6 of the
   peak. A pixel's ``u`` comes from three cross products per voxel (affine in the pixel offset) and
   one per-pixel ``1 / |n|^2``.
2. **Elliptical footprints (EWA).** In the world the kernel is an ellipsoid with semi-axes
   ``R * spacing``; seen by the camera its footprint is an ellipse. A pixel's offset ``(a, b)`` in the
   kernel plane is the index-space offset of the voxel from the pixel ray, so anisotropic spacing and
   perspective (each pixel its own ray) are handled exactly; the line integral in world units is
   ``T(a, b) / |q|`` with ``q = d / spacing``.
3. **Classification per voxel** (splatting is pre-classifying by nature): colour ``c_v`` and
   extinction ``kappa_v`` from the TF at the voxel's value; NaN voxels throw nothing. Only the runs
   of each sheet row from its first to its last non-transparent voxel are kept, packed
   (:func:`classified_runs`, cached per volume, axes and TF): memory follows the visible material,
   not the volume (peak 2.8 x the float32 volume's bytes on the 128^3 bench scene, was 4.65 with a
   dense classified copy).
4. **Compositing** sheet by sheet along the principal axis (largest ``|d / spacing|``), back to front by
   default. ``splat_mode="sheet_buffer"`` sums a sheet's footprints into optical depth before the
   sheet is blended, ``1 - exp(-sum kappa F)``; ``"per_splat"`` blends every footprint by itself in
   back-to-front voxel order. Voxels on a box face carry weight 1/2 so the material ends at the box
   of voxel centres and a homogeneous slab integrates to ``1 - exp(-kappa L)``.

Speed without approximation: a footprint at least ``SPAN_MIN_WIDTH`` (16) pixels wide is evaluated
row by row only on the spans of a bounding conic (the pixels whose ray passes within a widened
radius ``R (1 + 2^-7) + 4e-6 L`` of the voxel, ``L`` the scene's extent in voxels;
``splatting_spans.span_conic``), a superset of the pixels that pass the kernel's own test, so images
are bit-identical to evaluating the whole bounding box (a fifth to a third fewer evaluations; narrower
footprints keep the box, where the span set-up would cost more than it saves); one thread owns a
band of 64 image rows (:func:`band_rows`: fewer where the image would have under 4 bands a thread;
32 before session 17, 16 before that: a voxel's set-up is repeated in every band its footprint meets,
1.24 times per voxel at 16 rows, 1.12 at 32, 1.06 at 64 on the bench scene), and any band height gives
the same image.

The default sheet sum (an integrating model, ``sheet_buffer``, no early termination,
``footprint="table"``) runs in a kernel of its own, :mod:`.splatting_sum_kernel`
(``img.info["kernel"]`` = ``"splat_sum_kernel"``; every other setting ``"splat_kernel"``): the same
arithmetic term by term without the general kernel's mode switches, so the image is bit-identical
(``tests/test_splatting.py``) with ``FORWARD_DIFFERENCES = False``; by default the rows of footprints
narrower than ``SPAN_MIN_WIDTH`` take ``|v|^2`` by forward differences, within the bound recorded in
``img.info["footprint_difference_bound"]`` (single-thread CPU time over the per-pixel ``u``, the bench
scene, alternating in one process at load 9-13 on 2 cores: 0.96 at 256^3 -> 512^2, median of 5, per
round 0.87-1.00; 0.82 at 128^3 -> 256^2, of 9, 0.72-1.19; 0.92 at 64^3 -> 128^2, of 25). Splatting / VTK
``fixed_point``, both on one thread, CPU seconds
interleaved in one process (median of 5, load 9-13 on 2 cores), this kernel and the 32-row bands
together: 256^3 -> 512^2 2.29 -> 1.83 (of the minima 2.35 -> 1.81; splatting 7.25 -> 5.85 s),
128^3 -> 256^2 2.04 / 1.88 -> 1.59 / 1.71 (two runs each).
Same bits, fewer instructions since (:mod:`.splatting_sum_kernel`: index clamps that drop Warp's
negative-index wrap, a row loop of its own for narrow footprints, the sheet composited over its
footprints' box): single-thread CPU new / old 0.79 at 256^3 -> 512^2 (median of 5, minima 0.88);
splatting / VTK ``fixed_point`` at 2 threads, wall seconds, old and new kernel and VTK interleaved in
one process (median of 7, load 8-15 on 2 cores) 4.38 -> 3.47 (of the minima 4.77 -> 3.84; new / old
0.79, per round 0.71-0.83).
Session 11 (:mod:`.splatting_sum_kernel`, within the recorded bound): the rows' start values of narrow
footprints by forward differences down the box, and the radial lookup as one line ``a_i + b_i x``
per cell. CPU time new / old, old and new modules alternating in one process at load 4-11 on 2 cores
(other jobs): one thread 0.88 at 96^3 -> 192^2 (median of 15 rounds, 0.79-0.97), 0.84 at 256^3 ->
512^2 (of 5, 0.63-1.07; of the minima 0.75); two threads 0.94 at 128^3 -> 256^2 (of 11, 0.85-1.13).
Wall seconds at two threads, 256^3 -> 512^2, interleaved with VTK ``fixed_point`` (two runs of 5
rounds): new / old 1.04 and 1.08 (per round 0.94-1.15, 0.85-1.37), splatting / VTK 3.00 -> 3.12 and
3.43 -> 3.71: at that load the gain is not resolved.
Session 12 (same bits). At ``threads`` > 1 every band is a tile of its own, submitted heaviest
first by an estimate from the visible runs (:mod:`.splatting_bands`); the sum kernel's voxel indices
come by additions (:mod:`.splatting_sum_kernel`): single-thread kernel CPU 0.92 at 128^3 -> 256^2.
Two threads take no more kernel CPU than one (0.95-1.005); the extra CPU seen at two threads on this
machine shows between two separate single-thread processes too (shared cache or memory, not the
tiling). ``docs/conventions.md`` ("Splatting's packed runs, ...") has the measurements.

Session 17 (same bits): the narrow footprints' rows out of line, two at a time
(:func:`.splatting_sum_kernel.stepped_rows`), each voxel's projection one voxel ahead, 64-row bands
(:func:`band_rows`), and for the sum kernel pixel rays without the general kernel's frames: single-thread
CPU 0.748 of session 16's at 256^3 -> 512^2 (median of six alternating process pairs, 0.737-0.752);
``docs/conventions.md`` ("Splatting's packed runs, ...") has the measurements.

Known weaknesses: a kernel that is too small (``kernel_radius`` < about 1.5) no longer sums to 1
between voxels, so a homogeneous slab shows a ripple; a large one blurs; kernels that straddle two
sheets are composited with the sheet they belong to (the sheet approximation), and ``per_splat``
blends overlapping footprints in voxel order, not in depth order along the ray.

Options
-------
A labels volume (``kind="labels"``) is rejected: footprints blend neighbouring voxels' colours
(``ValueError`` naming raycast, slicing2d, slicing3d).

model : {"emission_absorption", "absorption", "mip", "minip"}
    MIP / MinIP fold the sheet's normalised reconstruction ``sum w F s / sum w F`` where its coverage
    is at least 1/2.
kernel_radius : float
    Support radius in voxels (default 2.0, ``sigma = R / 3``), from 0.5 to 8.
footprint : {"table", "exact", "bilinear"}
    How a footprint is evaluated (default ``"table"``: 0.72 x the kernel time of ``"bilinear"`` on
    the 128^3 bench scene at 256^2, median of 7 interleaved, spread 0.62-0.84):
    the radial table, within ``img.info["footprint_error_bound"]`` x ``g(0)`` of the closed form at
    every pixel, so with one extinction ``kappa`` a pixel's alpha moves by at most that times
    ``kappa sum_v w_v / |q|`` over the voxels near its ray (``tests/test_splatting.py``; measured 9e-7,
    float32 rounding); ``"exact"``: the closed form per pixel (1.9 x ``"bilinear"``; bound: rounding only);
    ``"bilinear"``: the 2-D table of ``T(a, b)`` on ``footprint_table_size``^2 nodes over ``[-R, R]^2``
    looked up bilinearly, the evaluation before (the same images; error 2.3e-3 of the peak at 64 nodes,
    measured, no derived bound: ``footprint_error_bound`` None).
footprint_table_size : int
    Nodes per axis of the 2-D table (default 64), 8 to 1024: ``footprint="bilinear"`` and
    ``img.info["footprint_table"]`` (kept for display).
splat_mode : {"sheet_buffer", "per_splat"}
compositing : {"back_to_front", "front_to_back"}
    Default back to front.
early_termination : float or None
    Front to back only (default None: off). Pixels past the threshold take no more footprints and a
    band whose pixels are all opaque stops.
clip_planes : sequence of (point, normal) or None
    Keep ``(x - point) . normal >= 0`` (world; at most 8 planes), applied at the splat centres: a
    voxel outside throws no footprint, so a cut is resolved to one voxel and blurred by the kernel
    radius (ray casting cuts exactly; ``tests/test_clip.py`` compares the two).
crop : (lo, hi) or None
    Keep the world box ``lo <= x <= hi``, at the splat centres as ``clip_planes``.
trace : bool
    Put the projected centres of the splatted voxels in ``img.info["splat_centers"]`` (pixels).
(the TF)
    A TF with gradient terms (``gradient_opacity``, ``TransferFunction2D``) classifies each voxel by
    ``|grad f|`` at its centre (central differences), with the integrating models.
threads, device
    As for ``raycast``; one thread owns a band of image rows (at ``threads`` > 1 each band a tile,
    heaviest first), so the image is bit-identical for any thread count.

``img.info`` also reports ``principal_axis``, ``sheets``, ``kernel_sigma``, ``footprint``,
``footprint_error_bound`` (relative to ``g(0)``), ``u_difference_bound`` and ``footprint_difference_bound``
(the default sheet sum's forward differences for ``u`` along and down narrow footprints: a bound on
``|u - u*|`` in index units^2, and its footprint effect plus the line lookup's rounding relative to ``g(0)``,
:mod:`.splatting_sum_kernel`; None where every ``u`` is per pixel), ``footprint_radial`` (the radial
table), ``footprint_table``, ``kernel`` (``"splat_sum_kernel"`` or ``"splat_kernel"``),
``footprint_extent`` (half extent in pixels of the largest footprint's bounding box), ``splats``
(voxels thrown onto the image), ``footprints`` (footprint pieces, one per voxel and row band it
meets), ``samples`` (footprint evaluations at pixels: the pixels of the footprints' row spans) and
timings.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .. import _device, _parallel, _validate
from ..scene.image import Image
from .. import models as _models
from . import launch, scene_params
from .registry import MethodSpec, Option, register_method
from . import options as _options
from . import splatting_bands as _bands
from . import splatting_footprint as _footprint
from . import splatting_kernel as _kernel_module
from . import splatting_sum_kernel as _sum_kernel
from .splatting_footprint import kernel_normalisation  # noqa: F401  (splatting.kernel_normalisation, as before)

MODELS = ("emission_absorption", "absorption", "mip", "minip")
SPLAT_MODES = ("sheet_buffer", "per_splat")
FOOTPRINTS = tuple(_footprint.FOOTPRINTS)
OPTIONS = _options.table(
    "early_termination", "clip_planes", "crop", "threads", "device",
    compositing={"default": "back_to_front", "doc": "order of the sheets along the principal axis"},
    kernel_radius=Option(2.0, range=(0.5, 8.0), doc="radius R of the truncated Gaussian kernel, in voxels",
                         check=lambda v, ctx: _validate.real_number("kernel_radius", v, low=0.5, high=8.0)),
    footprint_table_size=Option(64, range=(8, 1024),
                                doc="nodes per axis of the 2-D footprint table (footprint='bilinear')",
                                check=lambda v, ctx: _validate.integer("footprint_table_size", v, low=8,
                                                                       high=1024)),
    footprint=Option("table", choices=FOOTPRINTS, doc="footprint evaluation: radial table (bound in img.info), "
                     "closed form, or the 2-D table",
                     check=lambda v, ctx: _validate.choice("footprint", v, FOOTPRINTS)),
    splat_mode=Option("sheet_buffer", choices=SPLAT_MODES, doc="sum a sheet's footprints, or composite each",
                      check=lambda v, ctx: _validate.choice("splat_mode", v, SPLAT_MODES)),
    trace=Option(False, check=lambda v, ctx: _validate.boolean("trace", v), doc="splat centres in img.info"))
BAND_ROWS = 64  # image rows a band, at most (any band height gives the same image: the voxel order per pixel is fixed)
MIN_BAND_ROWS = 16  # ... halved down to this while the image has fewer than BANDS_PER_THREAD bands a thread
BANDS_PER_THREAD = 4
EXACT_SPANS = True  # evaluate each footprint row on its span of the conic (False: its bounding box; tests)
SPAN_MIN_WIDTH = 16  # ... for footprints at least this wide (pixels): a narrower one costs more in spans than it saves
SPAN_WIDENING = 2.0 ** -7  # relative widening of the kernel sphere that bounds the spans
SPAN_ROUNDING = 4.0e-6  # and its absolute widening per index unit of the scene's extent (float32 rounding)
LEAN_SUM = True  # the default sheet sum runs splatting_sum_kernel (False: the general splat_kernel; tests)
FORWARD_DIFFERENCES = True  # ... where narrow footprint rows take |v|^2 by forward differences (False: per pixel)
SCHEDULE_BANDS = True  # ... at threads > 1 one band a tile, heaviest first (splatting_bands; False: image order)
_lock = threading.RLock()
_TABLES = {}
_BOUNDS = {}


# --- the footprint table ------------------------------------------------------------------------------

def footprint_table(wp, radius, size, device, threads=1):
    """The pre-integrated footprint ``T`` on a ``size`` x ``size`` grid over ``[-R, R]^2`` (cached).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    radius : float
        The kernel radius ``R`` in voxels (``sigma = R / 3``).
    size : int
        Nodes per axis.
    device : str
        The Warp device.
    threads : int, optional
        CPU threads building it (default 1).

    Returns
    -------
    warp.array
        float32 ``(size, size)``, indexed ``[b, a]``.
    """
    key = (float(radius), int(size), device)
    with _lock:
        if key not in _TABLES:
            sigma = radius / 3.0
            table = wp.empty((size, size), dtype=float, device=device)
            _parallel.launch_tiles(
                wp, _kernel_module.footprint_table_kernel, (size, size),
                lambda off: [float(radius), float(sigma), float(kernel_normalisation(radius, sigma)), size, off, table],
                device=device, threads=threads, tile=max(1, size // max(1, 2 * threads)))
            _TABLES[key] = table
            while len(_TABLES) > 8:
                _TABLES.pop(next(iter(_TABLES)))
        return _TABLES[key]


def _radial_pairs(wp, radius, radial_scale, radial, device):
    """:func:`.splatting_sum_kernel.radial_pairs` and :func:`~.splatting_sum_kernel.radial_lines` of the
    radial table, its :func:`~.splatting_sum_kernel.lookup_limit` and
    :func:`~.splatting_sum_kernel.lookup_error_bound` (cached with the table)."""
    key = ("pairs", float(radius), float(radial_scale), device)
    with _lock:
        if key not in _TABLES or _TABLES[key][0] is not radial:
            nodes = radial.numpy()
            _TABLES[key] = (radial, _sum_kernel.radial_pairs(wp, radial, device),
                            _sum_kernel.radial_lines(wp, radial, device),
                            _sum_kernel.lookup_limit(radius, radial_scale, nodes),
                            _sum_kernel.lookup_error_bound(nodes))
            while len(_TABLES) > 16:
                _TABLES.pop(next(iter(_TABLES)))
        return _TABLES[key][1:]


def footprint_error_bound(radius, footprint):
    """Largest error of one footprint evaluation relative to the footprint's peak ``T(0)``, against
    the exact line integral (``img.info["footprint_error_bound"]``).

    Parameters
    ----------
    radius : float
        The kernel radius ``R`` in voxels.
    footprint : str
        ``"table"``: the radial table's interpolation bound (:func:`.splatting_footprint.table_error_bound`)
        plus float32 rounding; ``"exact"``: float32 rounding only; ``"bilinear"``: None (not derived;
        about 2.3e-3 at 64 nodes, measured).
    """
    if footprint == "exact":
        return _footprint.ROUNDING_ALLOWANCE
    if footprint == "table":
        with _lock:
            if radius not in _BOUNDS:
                _BOUNDS[float(radius)] = _footprint.table_error_bound(radius, _footprint.RADIAL_TABLE_SIZE)
            return _BOUNDS[float(radius)] + _footprint.ROUNDING_ALLOWANCE
    return None


# --- geometry -----------------------------------------------------------------------------------------

def principal_axis(vol, cam):
    """Sheet axis: largest ``|d / spacing|`` (perspective: of the central direction, with the eye
    outside the slab of that axis so that every sheet lies on one side of it).

    Parameters
    ----------
    vol : Volume
        The volume.
    cam : Camera
        The camera; a perspective eye inside the box of voxel centres is a ``ValueError``.

    Returns
    -------
    int
        0, 1 or 2 for x, y, z.
    """
    dv = cam.direction / vol.spacing
    if cam.parallel_projection:
        return int(np.argmax(np.abs(dv)))
    eye = vol.world_to_index(cam.position)
    n = np.array(vol.dimensions, dtype=np.float64)
    for c in np.argsort(-np.abs(dv), kind="stable"):
        if eye[c] < 0.0 or eye[c] > n[c] - 1.0:
            return int(c)
    raise ValueError("perspective splatting needs the eye outside the volume's box of voxel centres; "
                     "move the camera back or use method='raycast'")


def _projection(vol, cam):
    """Rows of the homogeneous map index ``p`` -> ``(x_h, y_h, w)`` (pixels = ``x_h / w``)."""
    sp = vol.spacing
    right, up, fwd = cam.basis
    pos = cam.position - vol.origin
    W, H = cam.width, cam.height
    if cam.parallel_projection:
        pix = 2.0 * cam.parallel_scale / H
        px = np.append(right * sp / pix, W / 2.0 - right @ pos / pix)
        py = np.append(-up * sp / pix, H / 2.0 + up @ pos / pix)
        pw = np.array([0.0, 0.0, 0.0, 1.0])
        focal = float("nan")
    else:
        focal = (H / 2.0) / cam.tan_half_angle
        ax, ay = W / 2.0 * fwd + focal * right, H / 2.0 * fwd - focal * up
        px = np.append(ax * sp, -ax @ pos)
        py = np.append(ay * sp, -ay @ pos)
        pw = np.append(fwd * sp, -fwd @ pos)
    return px, py, pw, focal


def _frame(q):
    """Orthonormal ``e1, e2`` perpendicular to the unit index-space direction ``q`` and the helper
    axis used for them (the one least aligned with ``q``; the kernel builds the same per pixel)."""
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(q)))] = 1.0
    e1 = np.cross(q, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(q, e1), helper


def _orthographic_extent(vol, cam, radius):
    """Half extents (pixels) of the footprint ellipse ``|J x| <= R`` and ``J`` (pixel offset -> kernel plane)."""
    right, up, fwd = cam.basis
    q = fwd / vol.spacing
    q /= np.linalg.norm(q)
    e1, e2, _ = _frame(q)
    pix = 2.0 * cam.parallel_scale / cam.height
    U, V = right * pix / vol.spacing, -up * pix / vol.spacing
    J = np.array([[U @ e1, V @ e1], [U @ e2, V @ e2]])
    Jinv = np.linalg.inv(J)
    extent = radius * np.linalg.norm(Jinv, axis=1) * (1.0 + 1e-4) + 1e-4
    return extent, J


def _perspective_extent(vol, cam, radius):
    """World radius ``rho`` bounding the kernel ellipsoid and the largest footprint half extent (pixels).

    A sphere of radius ``rho`` at depth ``z`` whose centre projects ``x_c`` pixels from the principal
    point stays within ``rho (f + |x_c|) / (z - rho)`` pixels of its projected centre; a footprint that
    meets the image has ``|x_c| <= W/2 + extent``, which bounds it by ``rho (f + W/2) / (z_min - 2 rho)``.
    """
    rho = radius * float(np.max(vol.spacing))
    _, _, fwd = cam.basis
    extent_box = vol.bounds[1] - vol.bounds[0]
    corners = np.array([[extent_box[a] if c & (1 << a) else 0.0 for a in range(3)] for c in range(8)])
    z_min = float(np.min((corners - (cam.position - vol.origin)) @ fwd))
    if z_min <= 2.0 * rho:
        raise ValueError(f"perspective splatting needs the whole volume at least two kernel radii "
                         f"({2 * rho:g} world units) in front of the eye (nearest depth {z_min:g}); move the "
                         f"camera back, lower kernel_radius, or use method='raycast'")
    focal = (cam.height / 2.0) / cam.tan_half_angle
    half = max(cam.width, cam.height) / 2.0
    ext = rho * (focal + half) / (z_min - 2.0 * rho)
    return rho, np.array([ext, ext])


# --- derived arrays (cached on the volume) ----------------------------------------------------------

def classified_runs(wp, vol, tf, params, device, threads):
    """The visible runs of every sheet row and their classified voxels, packed (cached per volume).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume (a few run sets are cached on it).
    tf : TransferFunction
        The transfer function (the cache key for the integrating models).
    params : SplatParams
        The render's settings: model, sheet / row / column axes and their sizes.
    device : str
        The Warp device.
    threads : int
        CPU threads.

    Returns
    -------
    runs : warp.array
        ``(n_sheet, n_row)`` ``vec2i`` of ``runs_kernel``: first and last column that throws a footprint.
    run_start : warp.array
        ``(n_sheet, n_row)`` int offsets of the runs in ``packed`` (a dummy for projections).
    packed : warp.array
        ``vec4`` ``(kappa r, kappa g, kappa b, kappa)`` per world unit of each run's voxels, the
        transparent ones inside a run included (``pack_kernel``; a dummy for projections): the same
        values as ``classification.classify_extinction_kernel``, stored for the runs only.
    """
    projection = params.model in (_models.code("mip"), _models.code("minip"))
    graded = not projection and bool(getattr(tf, "needs_gradient", False))
    key = ("splat_runs", params.axis_sheet, params.axis_row, tf.key if not projection else None, device)
    with _lock:
        if key in vol._derived:
            return vol._derived[key]
    arrays = scene_params._volume_arrays(wp, vol, device)
    gmag = scene_params.voxel_gradient(wp, vol, "central", device, threads) if graded else arrays["valid"]
    tfp = scene_params.tf_params(wp, tf, device)
    shape = (params.n_sheet, params.n_row)
    tile = max(1, params.n_sheet // max(1, 2 * threads))
    runs = wp.empty(shape, dtype=wp.vec2i, device=device)
    _parallel.launch_tiles(
        wp, _kernel_module.runs_kernel, shape,
        lambda off: [params, tfp, arrays["field"], arrays["valid"], gmag, off, runs],
        device=device, threads=threads, tile=tile)
    if projection:
        run_start = wp.zeros((1, 1), dtype=int, device=device)
        packed = wp.zeros(1, dtype=wp.vec4, device=device)
    else:
        ends = runs.numpy()
        lengths = np.maximum(ends[..., 1] - ends[..., 0] + 1, 0).astype(np.int64).ravel()
        offsets = np.zeros(lengths.size, np.int64)
        np.cumsum(lengths[:-1], out=offsets[1:])
        total = int(offsets[-1] + lengths[-1]) if lengths.size else 0
        if total >= 2 ** 31:
            raise ValueError(f"splatting packs at most 2^31 - 1 visible voxels, this volume and TF give {total}")
        run_start = wp.array(offsets.astype(np.int32).reshape(shape), dtype=int, device=device)
        packed = wp.empty(max(total, 1), dtype=wp.vec4, device=device)
        _parallel.launch_tiles(
            wp, _kernel_module.pack_kernel, shape,
            lambda off: [params, tfp, arrays["field"], arrays["valid"], gmag, runs, run_start, off, packed],
            device=device, threads=threads, tile=tile)
    result = (runs, run_start, packed)
    with _lock:
        vol._derived[key] = result
        stale = [k for k in vol._derived if isinstance(k, tuple) and k and k[0] == "splat_runs"]
        for k in stale[:-2]:
            del vol._derived[k]
    return result


def band_rows(height, threads):
    """Image rows per band: ``BAND_ROWS``, halved (not below ``MIN_BAND_ROWS``) while an image of
    ``height`` rows would have fewer than ``BANDS_PER_THREAD`` bands a thread (the bands are the tiles the
    threads share). Any band height gives the same image (each pixel takes a sheet's footprints in the
    fixed voxel order); a taller band repeats fewer voxels' set-ups (a footprint is set up once in every
    band it meets: 1.06 times a voxel at 64 rows on the bench scene, 1.12 at 32).

    Parameters
    ----------
    height : int
        Image rows.
    threads : int
        CPU threads of the render.
    """
    rows = BAND_ROWS
    while rows > MIN_BAND_ROWS and -(-height // rows) < BANDS_PER_THREAD * threads:
        rows //= 2
    return rows


def _pixel_rays(vol, cam):
    """Index-space pixel rays, linear in the continuous pixel coordinates ``(x, y)`` (pixel centres
    at ``(col, row) + 1/2``, as ``geometry.camera_ray``): ``(o, a, b, c)`` with the direction
    ``a x + b y + c`` from the eye ``o`` (perspective), or the origin ``o + a x + b y`` and the unit
    direction ``c`` (orthographic)."""
    right, up, fwd = cam.basis
    sp = vol.spacing
    half_h = float(cam.parallel_scale) if cam.parallel_projection else float(cam.tan_half_angle)
    half_w = half_h * cam.aspect
    step_x = 2.0 * half_w / cam.width * right
    step_y = -2.0 * half_h / cam.height * up
    corner = -half_w * right + half_h * up
    pos = cam.position - vol.origin
    if cam.parallel_projection:
        q = fwd / sp
        return (pos + corner) / sp, step_x / sp, step_y / sp, q / np.linalg.norm(q)
    return pos / sp, step_x / sp, step_y / sp, (fwd + corner) / sp


def _traversal(n, toward_back, back_to_front):
    """First index and step visiting ``0 .. n-1`` back to front (or front to back); ``toward_back``
    says whether larger indices lie farther from the eye."""
    ascending = toward_back != back_to_front
    return (0, 1) if ascending else (n - 1, -1)


# --- the method ---------------------------------------------------------------------------------------

#: ``MethodSpec.resolve``: the object-order rules of :func:`.launch.resolve_object_order_options`
resolve_options = launch.object_order_resolver("splatting", OPTIONS, MODELS)

def render_splatting(vol, tf, cam, **opt):
    """Render ``vol`` by splatting voxel footprints (options resolved by :func:`resolve_options`).

    Parameters
    ----------
    vol : Volume
        The volume. With a perspective camera the eye must lie outside its box of voxel centres and
        the whole box at least two kernel radii in front of it (else ``ValueError``).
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
    model = opt["model"]
    projection = model in _models.projections()
    radius = opt["kernel_radius"]
    back_to_front = opt["compositing"] == "back_to_front"

    c = principal_axis(vol, cam)
    col_axis, row_axis = [a for a in range(3) if a != c]  # columns along the faster memory axis
    dims = vol.dimensions
    view = cam.direction if cam.parallel_projection else vol.center - cam.position
    view_index = view / vol.spacing
    px, py, pw, focal = _projection(vol, cam)

    sp = _kernel_module.SplatParams()
    sp.model = _models.code(model)
    sp.front_to_back = int(not back_to_front)
    sp.sheet_buffer = int(opt["splat_mode"] == "sheet_buffer")
    sp.termination = _options.kernel_termination(opt["early_termination"])
    sp.has_invalid = int(vol.has_invalid)
    sp.axis_sheet, sp.axis_row, sp.axis_col = c, row_axis, col_axis
    sp.n_sheet, sp.n_row, sp.n_col = dims[c], dims[row_axis], dims[col_axis]
    if cam.parallel_projection:
        sheet_toward_back = view_index[c] > 0
    else:
        sheet_toward_back = vol.world_to_index(cam.position)[c] < 0
    sp.sheet_first, sp.sheet_step = _traversal(dims[c], sheet_toward_back, back_to_front)
    sp.row_first, sp.row_step = _traversal(dims[row_axis], view_index[row_axis] > 0, back_to_front)
    sp.col_step = _traversal(dims[col_axis], view_index[col_axis] > 0, back_to_front)[1]
    sp.dims = wp.vec3i(*(int(n) for n in dims))
    sp.proj_x, sp.proj_y, sp.proj_w = (wp.vec4(*(float(v) for v in row)) for row in (px, py, pw))
    sp.perspective = int(not cam.parallel_projection)
    ellipse = None
    if cam.parallel_projection:
        extent, ellipse = _orthographic_extent(vol, cam, radius)
        sp.rho, sp.focal = 0.0, 1.0
    else:
        rho, extent = _perspective_extent(vol, cam, radius)
        sp.rho, sp.focal = float(rho), float(focal)
    sp.extent = wp.vec2(float(extent[0]), float(extent[1]))
    sp.center = wp.vec2(cam.width / 2.0, cam.height / 2.0)
    sp.radius = float(radius)
    size = opt["footprint_table_size"]
    sp.table_scale = float((size - 1) / (2.0 * radius))
    sp.table_n = size
    sp.footprint = _footprint.FOOTPRINTS[opt["footprint"]]
    sp.radial_scale = float((_footprint.RADIAL_TABLE_SIZE - 1) / (radius * radius))
    sp.kernel_k, sp.kernel_norm, sp.kernel_floor = (float(v) for v in _footprint.constants(radius))
    sp.width, sp.height = cam.width, cam.height
    rows_per_band = band_rows(cam.height, threads)
    sp.band = rows_per_band
    sp.clip = scene_params.clip_params(wp, opt["clip_planes"], opt["crop"], vol.origin, device, scale=vol.spacing)

    o, ray_a, ray_b, ray_c = _pixel_rays(vol, cam)
    sp.ray_o, sp.ray_a, sp.ray_b, sp.ray_c = (wp.vec3(*(float(v) for v in x)) for x in (o, ray_a, ray_b, ray_c))
    reach = float(np.linalg.norm(o) + np.linalg.norm(np.array(dims, dtype=np.float64)))
    sp.span_r2 = float((radius * (1.0 + SPAN_WIDENING) + SPAN_ROUNDING * reach) ** 2)
    sp.spans = int(EXACT_SPANS)
    sp.span_min_width = int(SPAN_MIN_WIDTH)

    table = footprint_table(wp, radius, size, device, threads)
    radial = _footprint.radial_table(wp, radius, device)
    arrays = scene_params._volume_arrays(wp, vol, device)
    runs, run_start, packed = classified_runs(wp, vol, tf, sp, device, threads)
    tfp = scene_params.tf_params(wp, tf, device)

    # Per-pixel footprint frames
    n = cam.width * cam.height
    cp = scene_params.camera_params(wp, cam, vol)
    q = cam.direction / vol.spacing
    _, _, helper = _frame(q / np.linalg.norm(q))
    lean = LEAN_SUM and not projection and sp.sheet_buffer != 0 and sp.termination > 1.0 and sp.footprint == 0
    if lean:
        pairs, lines, u_max, lookup_bound = _radial_pairs(wp, radius, sp.radial_scale, radial, device)
        lean = u_max is not None
    n_frames = 1 if lean else n  # the sum kernel reads ray_scales only: no frames written (or allocated)
    frame1 = wp.empty(n_frames, dtype=wp.vec4, device=device)
    frame2 = wp.empty(n_frames, dtype=wp.vec4, device=device)
    scales = wp.empty(n_frames, dtype=wp.vec2, device=device)
    ray_scales = wp.empty(n, dtype=wp.vec2, device=device)
    rows_per_tile = max(1, cam.height // max(1, 8 * threads))
    inv_spacing = wp.vec3(*(float(v) for v in 1.0 / vol.spacing))
    _parallel.launch_tiles(
        wp, _kernel_module.pixel_rays_kernel, n,
        lambda off: [cp, inv_spacing, wp.vec3(*(float(v) for v in helper)), c, cam.width, sp.perspective,
                     sp.ray_a, sp.ray_b, sp.ray_c, int(not lean), off, frame1, frame2, scales, ray_scales],
        device=device, threads=threads, tile=rows_per_tile * cam.width)

    bands = -(-cam.height // rows_per_band)
    sheet = wp.empty(n, dtype=wp.vec4, device=device)
    touched = wp.empty(cam.height, dtype=wp.vec2i, device=device)
    rgba = wp.empty(n, dtype=wp.vec4, device=device)
    scalar = wp.empty(n if projection else 1, dtype=float, device=device)
    best = wp.empty(n if projection else 1, dtype=float, device=device)
    splats = wp.empty(bands, dtype=int, device=device)
    footprints = wp.empty(bands, dtype=int, device=device)
    evaluations = wp.empty(bands, dtype=int, device=device)
    u_bounds = wp.empty(bands, dtype=float, device=device)
    t_kernel = time.perf_counter()
    if lean:
        rs_max = float(ray_scales.numpy()[:, 0].max())  # for the forward differences' bound
        local = (packed, run_start, pairs, lines, runs, ray_scales, sheet)  # read through their addresses
        if not all(a.is_contiguous for a in local):
            raise RuntimeError("splatting: the sum kernel reads its runs, tables and sheet as contiguous arrays")
        order, band_tile = np.arange(bands, dtype=np.int32), max(1, bands // max(1, 4 * threads))
        if device == "cpu" and threads > 1 and SCHEDULE_BANDS:  # one band a tile, heaviest first
            costs = _bands.band_costs(runs.numpy(), (c, row_axis, col_axis), py, pw, rows_per_band, cam.height,
                                      float(extent[1]))
            order, band_tile = _bands.band_order(costs), 1
        band_order = wp.array(order, dtype=int, device=device)
        tiles = _parallel.launch_tiles(
            wp, _sum_kernel.splat_sum_kernel, bands,
            lambda off: [sp, packed, run_start, pairs, lines, runs, ray_scales, u_max, int(FORWARD_DIFFERENCES), rs_max,
                         band_order, off, sheet, rgba, splats, footprints, evaluations, u_bounds,
                         *(a.ptr for a in local)],
            device=device, threads=threads, tile=band_tile)
    else:
        tiles = _parallel.launch_tiles(
            wp, _kernel_module.splat_kernel, bands,
            lambda off: [sp, tfp, packed, run_start, arrays["field"], arrays["valid"], table, radial, runs, frame1,
                         frame2, scales, ray_scales, off,
                         sheet, touched, rgba, scalar, best, splats, footprints, evaluations],
            device=device, threads=threads, tile=max(1, bands // max(1, 4 * threads)))
    wp.synchronize_device(device)
    t_end = time.perf_counter()

    samples = int(evaluations.numpy().astype(np.int64).sum())
    u_bound = float(u_bounds.numpy().max()) if lean and FORWARD_DIFFERENCES else None
    kernel_seconds = t_end - t_kernel
    info = {
        "method": "splatting",
        "model": model,
        "options": dict(opt),
        "seconds": t_end - t_start,
        "kernel_seconds": kernel_seconds,
        "samples": samples,
        "samples_per_second": samples / kernel_seconds if kernel_seconds > 0 else float("nan"),
        "splats": int(splats.numpy().astype(np.int64).sum()),
        "footprints": int(footprints.numpy().astype(np.int64).sum()),
        "threads": threads if device == "cpu" else 1,
        "tiles": tiles,
        "kernel": "splat_sum_kernel" if lean else "splat_kernel",
        "device": device,
        "principal_axis": c,
        "principal_axis_name": "xyz"[c],
        "sheets": int(dims[c]),
        "splat_mode": opt["splat_mode"],
        "kernel_radius": radius,
        "kernel_sigma": radius / 3.0,
        "footprint": opt["footprint"],
        "footprint_error_bound": footprint_error_bound(radius, opt["footprint"]),
        "u_difference_bound": u_bound,
        "footprint_difference_bound": (None if u_bound is None
                                       else u_bound * _footprint.slope_bound(radius) + lookup_bound),
        "footprint_table": table.numpy(),
        "footprint_radial": radial.numpy(),
        "footprint_extent": tuple(float(e) for e in extent),
    }
    if ellipse is not None:
        info["footprint_ellipse"] = ellipse  # (a, b) = -J (du, dv): pixel offset -> kernel plane
    if opt["early_termination"] is not None:
        info["early_termination_alpha_bound"] = 1.0 - float(opt["early_termination"])
    if opt["trace"]:
        info["splat_centers"] = splat_centers(vol, tf, cam, projection, opt["clip_planes"], opt["crop"])
    shape = (cam.height, cam.width)
    return Image(rgba.numpy().reshape(shape + (4,)),
                 scalar=scalar.numpy().reshape(shape) if projection else None, info=info)


def splat_centers(vol, tf, cam, projection, clip_planes=None, crop=None):
    """Projected centres ``(x, y)`` in pixels of the voxels that throw a footprint (for teaching).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function (voxels with TF opacity 0 throw nothing).
    cam : Camera
        The camera.
    projection : bool
        True for ``mip`` / ``minip``: every valid voxel throws a footprint.
    clip_planes, crop : optional
        The resolved options: voxels whose centre they remove throw nothing.

    Returns
    -------
    numpy.ndarray
        float32 ``(n, 2)``, pixel coordinates (column, row; pixel centres at ``+ 0.5``).
    """
    data = vol.as_float32()
    ok = vol.finite_mask
    if not projection:
        scalar_tf = tf.envelope() if hasattr(tf, "envelope") else tf  # a 2-D TF: its largest opacity over g
        ok = ok & (scalar_tf(data)[..., 3] > 0)
    k, j, i = np.nonzero(ok)
    x = vol.origin + np.stack([i, j, k], axis=1) * vol.spacing
    keep = np.ones(len(i), dtype=bool)
    for point, normal in clip_planes or ():
        keep &= (x - np.asarray(point)) @ np.asarray(normal) >= 0.0
    if crop is not None:
        keep &= np.all((x >= np.asarray(crop[0])) & (x <= np.asarray(crop[1])), axis=1)
    k, j, i = k[keep], j[keep], i[keep]
    p = np.stack([i, j, k, np.ones_like(i)], axis=1).astype(np.float64)
    px, py, pw, _ = _projection(vol, cam)
    w = p @ pw
    return np.stack([p @ px / w, p @ py / w], axis=1).astype(np.float32)


register_method(MethodSpec(
    "splatting", render_splatting, MODELS, OPTIONS, resolve=resolve_options,
    bytes_per_voxel=16,  # at most: the packed (kappa c, kappa) runs, the whole volume when nothing is transparent
    sweep={"kernel_radius": (1.0, 1.5, 2.0, 3.0), "image_scale": (1.0, 0.5, 0.25)},
    sweep_quick={"kernel_radius": (1.5, 2.0, 3.0), "image_scale": (1.0, 0.5)},
    cost=9.0, classifications=("pre",),  # each voxel is classified, then splatted
    preclassification="extinction-weighted colour (kappa c, kappa) per voxel, splatted",
    doc="Westover's splatting: pre-integrated Gaussian footprints, sheet by sheet"))
