"""``method="shearwarp"``: the shear-warp factorization (Lacroute & Levoy, SIGGRAPH 1994).

The viewing transformation is factored into a *shear* of the volume slices, which makes every
viewing ray perpendicular to the slices, and a 2-D *warp* of the resulting intermediate image onto
the final image (lecture, Kapitel 11.4):

1. **Principal axis.** ``k'`` is the axis with the largest ``|d_a / spacing_a|`` (the view direction
   in voxel-index space); ``i' = k' + 1``, ``j' = k' + 2`` (mod 3). The volume is used in a
   permuted copy ``[k', j', i']`` (one per principal axis, cached on the volume, as in the paper).
2. **Shear (orthographic).** With ``s = -(d_i'/d_k', d_j'/d_k')`` slice ``k'`` is translated by
   ``(s_i k', s_j k')`` base-plane pixels; the base plane (intermediate image) has voxel resolution,
   ``ni' + |s_i| (nk' - 1)`` by ``nj' + |s_j| (nk' - 1)``. Each slice is resampled *bilinearly in its
   own plane* (or nearest), and because the translation is the same for all its voxels, so are the
   two weights: they are computed once per slice.
   **Perspective:** slice ``k'`` is scaled about the eye's projection by
   ``lambda = (k' - e_k) / (k_base - e_k)`` (the base plane is the front slice), so weights vary per
   pixel; each ray's slice-to-slice length is computed per pixel.
3. **Composite** front to back into the base plane (one thread per base-plane row, looping over the
   slices) with early termination (pixels with ``alpha >= early_termination`` are skipped, and a row
   whose pixels are all opaque stops) and **transparent-run skipping**: per (slice, cell row) the
   first and last 2x2 voxel cell whose scalar range can have non-zero TF opacity is computed once
   per (volume, TF, principal axis) by a Warp kernel (see *Set-up*), and only that column range is
   visited; rows without such a cell are skipped. MIP / MinIP use the same runs built from voxel
   validity only. The common frame (pre-classified, an integrating model, no clipping) runs a
   specialised kernel, ``composite_pre_kernel``: the same arithmetic on the same pixels (bit-identical,
   ``info["kernel"]`` names the kernel), with the per-slice terms hoisted, a perspective slice's
   visible pixels found by bisection, the texels of one sample reused by the next and one launch
   per band of interleaved rows (2 per thread); by default it takes the opacity from a table
   (``opacity_tolerance``, a stated bound), with ``opacity_tolerance=None`` bit for bit. Perspective
   frames on the CPU take ``composite_tiles_kernel`` instead (``shearwarp_tiles_kernel.py``): tiles
   of 16 rows composited slice by slice, as Lacroute & Levoy traverse the volume, the same pixels.
   Opacity is corrected to the sheared path: each slice stands for
   the world length between two slice planes, ``l = spacing_k' / |cos theta|`` (``theta`` the
   angle between the ray and the principal axis), half of it for the first and last slice, whose
   planes are the faces of the box of voxel centres; ``alpha = 1 - exp(-kappa m l)``.
4. **Warp.** Each final pixel is mapped to base-plane coordinates by a 3x3 matrix (affine for an
   orthographic camera, a homography for perspective) and the intermediate image is sampled
   bilinearly (zero outside). MIP / MinIP warp the projected scalar (validity-weighted) and classify
   it afterwards.

Set-up (per volume, TF and principal axis; ``shearwarp_setup_kernel``): Lacroute & Levoy classify
once and keep the classified stack in the principal axis's order. Here one kernel thread per
permuted voxel row reads the volume in its own ``(z, y, x)`` order (on the CPU without copying it)
and writes, for ``classification="pre"``, the classified stack ``(kappa c, kappa)`` (16 bytes per
stored voxel, the only per-voxel array kept; compact, as Lacroute & Levoy run-length encode it:
each voxel row over the span of columns the composite can read from it, found first by a pass
with the TF's zero bounds, ``shearwarp_stack.py``) and each row's first and last voxel with ``kappa > 0``; the
runs are the cells touching those (a cell whose four voxels all have ``kappa = 0`` resamples to
exactly 0, so skipping it changes nothing). A voxel outside the set where the TF opacity is positive
(``tf_positive_intervals``, compared in float64) is written as 0 without evaluating the TF. By
default the classified value comes from a classification table within a stated bound
(``tf_table_tolerance``, ``extinction_table.py``).
A float32 volume on the CPU (TF without gradient terms) is classified as stored, NaN and +-Inf
included: they fail the zero-bound test and get the invalid voxel's 0, so neither the validity mask
nor the volume's min/max scan is needed (``_classification_source``, bit for bit).
``"post"`` and the projections permute the scalar (and its validity, with invalid voxels) by a
kernel and build the runs from each 2x2 cell's scalar range (``scalar_runs_kernel``). The most
recent TF per axis is kept; a TF change rebuilds that axis's stack in place (a new one only while
a render still holds the old).
Images are bit-identical for any ``threads``, and with ``tf_table_tolerance=None`` to the earlier
numpy set-up.

The known weaknesses: resampling twice (2-D in each slice, then the warp) blurs at every angle,
and the slices are sampled once each, so the sample distance along a ray is ``spacing / cos theta``:
the part of the error that comes from sampling along the ray grows toward 45 degrees, where the
principal axis flips and the image jumps. Which part dominates depends on the data: on a layered
test volume the error grows toward 45 degrees (``tests/test_shearwarp.py``); on the CT head with a
sharp TF the warp's resampling dominates and the error is as large on axis as at 45 degrees
(``warpvol stability``, tutorial 09).

Options
-------
model : {"emission_absorption", "absorption", "mip", "minip"}
classification : {"pre", "post"}
    ``"pre"`` (default for the integrating models, as in Lacroute & Levoy): voxels are classified
    once into extinction and extinction-weighted colour ``(kappa c, kappa)`` (a permuted stack for
    the principal axis of the view, 16 bytes per voxel of the rows' visible spans), which are
    resampled bilinearly, so a sample costs no TF
    evaluation and no logarithm; ``"post"``: the scalar is resampled and classified per sample
    (exact TF, about twice the time). A TF with gradient terms (``gradient_opacity``,
    ``TransferFunction2D``) classifies each voxel by ``|grad f|`` at its centre (central
    differences) and needs ``"pre"``.
interpolation : {"trilinear", "nearest"}
    ``"trilinear"`` means bilinear in the slice plane (the slice lies on a voxel plane). A labels
    volume (``kind="labels"``) is rejected: the bilinear warp of the base-plane image mixes label
    colours (``ValueError`` naming raycast, slicing2d, slicing3d).
early_termination : float or None
    Default 0.99 for emission_absorption / absorption (alpha error bound ``1 - 0.99``); None = off.
opacity_tolerance : float or None
    Default ``1e-6`` (``1e-6`` to ``1e-2``): the pre-classified composite (``composite_pre_kernel``)
    takes each sample's opacity weight ``l G(tau)``, ``G(tau) = (1 - exp(-tau)) / tau``, from a
    linearly interpolated table (``opacity_table.py``) instead of an ``exp`` and three divisions by
    ``kappa``; per sample the opacity, and the premultiplied colour per unit colour, are within
    ``info["opacity_error_bound"]`` (<= the tolerance) of the exact kernel's, so a pixel of ``N``
    samples within about ``N`` times that. ``None``: the exact ``exp`` (bit-identical to the
    general kernel). Frames on the general kernel (``post``, clipping) are exact.
tf_table_tolerance : float or None
    Default ``1e-5`` (``classification="pre"`` only): the classified stack takes ``v = (kappa c,
    kappa)`` per voxel from a table of uniform scalar nodes, interpolated linearly, instead of the
    exact TF and logarithm (``extinction_table.py``: a closed-form bound per cell, ``h^2 / 8`` times
    the largest second derivative of ``u v`` on the cell's TF piece, plus float32 rounding; cells at
    TF breakpoints are classified exactly). Per voxel ``u |v~ - v| <= info["tf_table"]["max_error"]
    <= tf_table_tolerance`` (``u`` the TF's ``unit_distance``), so a sample of length ``l`` has its
    opacity within ``l / u`` times that (``info["tf_table"]["sample_error_bound"]``). ``None``: the
    exact TF per voxel. TFs with gradient terms are classified exactly.
clip_planes : sequence of (point, normal) or None
    Keep ``(x - point) . normal >= 0`` (world; at most 8 planes), applied at the slice sample
    positions: a resampled sample outside contributes nothing, so a cut is resolved to one slice
    (ray casting cuts exactly; ``tests/test_clip.py`` compares the two).
crop : (lo, hi) or None
    Keep the world box ``lo <= x <= hi``, at the sample positions as ``clip_planes``.
threads : int
    CPU threads (default: all cores); bit-identical for any count.
device : str
    ``"cpu"`` (default) or a CUDA device.

``img.info`` holds ``intermediate`` (the base-plane premultiplied RGBA, numpy (Hb, Wb, 4), row ``v``
along ``j'``, column ``u`` along ``i'``), ``warp_matrix`` (3x3, final pixel ``(col + 0.5, row + 0.5, 1)``
to homogeneous base-plane pixel ``(u, v, 1)``), ``principal_axis`` (0, 1, 2 for x, y, z), ``shear``,
``slice_length``, ``voxels`` (slice samples taken), ``kernel`` (the compositing kernel),
``tf_table`` (pre-classified: the classification table's ``size`` (0: none, with a ``reason``),
``max_error``, ``exact_cells``, ``exact_fraction``, ``tolerance``, ``h``, ``sample_error_bound``),
``opacity_table`` (``size``, ``h``, ``tau_max``, ``bound`` of the table used, else None) with
``opacity_error_bound`` (when a table was used) and the
timings (``setup_seconds``: from the call to the compositing launch, the per-TF set-up included when
it ran).
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np

from .. import _device, _parallel
from ..scene.image import Image
from .. import models as _models
from . import scene_params
from .registry import MethodSpec, register_method
from . import options as _options
from . import shearwarp_kernel as _kernel_module
from . import shearwarp_setup_kernel as _setup
from . import shearwarp_tiles_kernel as _tiles
from . import shearwarp_stack as _stack_module
from . import spare_buffer as _spare_buffer
from . import opacity_table as _opacity_table
from . import extinction_table as _extinction_table_module
from .shearwarp_geometry import (  # noqa: F401 - the view geometry, in its own module (its tests use these names)
    _max_length, _orthographic_setup, _permutation, _perspective_axis, _perspective_setup, principal_axis)

MODELS = ("emission_absorption", "absorption", "mip", "minip")
CLASSIFICATIONS = ("post", "pre")
OPTIONS = _options.table(
    "interpolation", "early_termination", "clip_planes", "crop", "threads", "device",
    opacity_tolerance=_options.Option(
        _opacity_table.DEFAULT_OPACITY_TOLERANCE, check=_opacity_table.check_tolerance,
        doc="pre-classified composite: largest per-sample opacity error of the opacity-weight table "
            "(1e-6 to 1e-2); None: the exact exp per sample"),
    tf_table_tolerance={"doc": "pre-classified stack: largest per-voxel error u |v~ - v| of the classification "
                               "table (extinction_table.py); None: the exact TF and logarithm per voxel"},
    classification={"default": _options.AUTO, "choices": CLASSIFICATIONS,
                    "doc": "'pre' (the default, as Lacroute & Levoy resample the classified volume) or 'post'; "
                           "projections classify their result"})
_PROJECTIONS = _models.projections(MODELS)
_lock = threading.RLock()


def resolve_options(vol, cam, options):
    """Validate and complete the shear-warp options.

    Parameters
    ----------
    vol : Volume
        The volume.
    cam : Camera
        The camera (not read; the ``MethodSpec.resolve`` signature).
    options : dict
        The options the caller passed, ``model`` included if given.

    Returns
    -------
    dict
        ``model`` and every option: ``classification`` ``"pre"`` for the integrating models unless
        given, ``"post"`` for the projections; ``early_termination`` 0.99 for the integrating models
        unless given, ``None`` for the projections.
    """
    given = dict(options)
    model = given.get("model", "emission_absorption")
    if given.get("classification", _options.AUTO) is _options.AUTO:
        # Lacroute & Levoy resample the classified volume; projections classify their result
        given["classification"] = "post" if model in _PROJECTIONS else "pre"
    opt, explicit = _options.resolve("shearwarp", OPTIONS, given, vol=vol, models=MODELS, cam=cam)
    explicit = set(options)
    model = opt["model"]
    if model in _PROJECTIONS:
        if "early_termination" in explicit and opt["early_termination"] is not None:
            raise ValueError(f"option 'early_termination' applies to models emission_absorption, absorption, "
                             f"not to model {model!r}")
        opt["early_termination"] = None
        if "opacity_tolerance" in explicit and opt["opacity_tolerance"] is not None:
            raise ValueError(f"option 'opacity_tolerance' applies to models emission_absorption, absorption, "
                             f"not to model {model!r}")
        opt["opacity_tolerance"] = None
    elif opt["early_termination"] is _options.AUTO:
        opt["early_termination"] = _options.DEFAULT_TERMINATION
    if opt["classification"] not in CLASSIFICATIONS:
        raise ValueError(f"classification {opt['classification']!r} is not available for method 'shearwarp'; "
                         f"valid: {', '.join(CLASSIFICATIONS)}")
    if opt["classification"] == "pre" and model in _PROJECTIONS:
        raise ValueError(f"option 'classification' applies to models emission_absorption, absorption, "
                         f"not to model {model!r}")
    if opt["classification"] == "post":
        if "tf_table_tolerance" in explicit and opt["tf_table_tolerance"] is not None:
            raise ValueError("option 'tf_table_tolerance' of method 'shearwarp' applies to classification='pre' "
                             "(the classified stack), not to classification='post' (the exact TF per sample)")
        opt["tf_table_tolerance"] = None
    return opt


# --- derived arrays (cached on the volume) --------------------------------------------------------

def _source_arrays(wp, vol, device):
    """The float32 field and its uint8 validity, flat in the volume's own order, and its shape (``vec3i``).

    On the CPU they wrap the volume's cached numpy arrays (``as_float32``, ``finite_mask``) without
    copying; elsewhere they are copied once per device.
    """
    key = ("shearwarp_source", device)
    _check_size(vol)
    with _lock:
        if key not in vol._derived:
            field = vol.as_float32()
            mask = vol.finite_mask.view(np.uint8) if vol.has_invalid else np.ones((1, 1, 1), np.uint8)
            copy = device != "cpu"
            vol._derived[key] = (wp.array(field.reshape(-1), dtype=float, device=device, copy=copy),
                                 wp.array(mask.reshape(-1), dtype=wp.uint8, device=device, copy=copy),
                                 wp.vec3i(*(int(n) for n in vol.shape)), field, mask)
        return vol._derived[key][:3]


#: Classify a float32 volume on the CPU as it is stored (``_classification_source``).
RAW_SOURCE = True


def _classification_source(wp, vol, device, graded):
    """The classification kernels' ``(field, mask, shape, has_invalid)``.

    A C-contiguous float32 volume on the CPU, classified by a TF without gradient terms, is read as
    it is stored, NaN and +-Inf included: no validity mask, no zeroed copy and no min/max scan of the
    volume (``Volume.has_invalid``, two passes; 0.12 s of a 512^3 first frame). Such a voxel fails
    the kernels' ``zero_lo < x < zero_hi`` (every comparison with NaN is false, and the bounds are
    float32, so no ``+-inf`` lies strictly between them) and ``skip_lo < x < skip_hi``, so it gets the
    0 (stored or not) of an invalid voxel, bit for bit, and never reaches the table or the TF.
    Otherwise :func:`_source_arrays` (invalid voxels 0 and the mask read where there are some).
    """
    data = vol.data
    if not (RAW_SOURCE and device == "cpu" and not graded and data.dtype == np.float32
            and data.flags.c_contiguous):
        field, mask, vshape = _source_arrays(wp, vol, device)
        return field, mask, vshape, int(vol.has_invalid)
    key = ("shearwarp_raw_source", device)
    with _lock:
        if key not in vol._derived:
            _check_size(vol)
            flat = data.reshape(-1)  # a view
            vol._derived[key] = (wp.array(flat, dtype=float, device=device, copy=False),
                                 wp.zeros(1, dtype=wp.uint8, device=device),
                                 wp.vec3i(*(int(n) for n in vol.shape)), flat)
        return (*vol._derived[key][:3], 0)


def _check_size(vol):
    if vol.data.size >= 2**31:
        raise ValueError(f"method 'shearwarp' indexes voxels with 32-bit integers: at most 2**31 - 1 voxels, "
                         f"got {vol.data.size}; use method='raycast' or a smaller volume")


def _row_tile(rows, threads):
    """Rows per set-up tile: a few tiles per thread (the rows cost about the same)."""
    return max(1, rows // max(1, 4 * threads))


def _permuted_arrays(wp, vol, c, device, threads):
    """The field and validity in ``[k', j', i']`` order on ``device`` (``permute_rows_kernel``, one
    copy per principal axis, built when a view first needs it)."""
    key = ("shearwarp_volume", c, device)
    with _lock:
        if key in vol._derived:
            return vol._derived[key]
        field, mask, vshape = _source_arrays(wp, vol, device)
        _, _, order = _permutation(c)
        shape = tuple(vol.shape[a] for a in order)
        out = wp.empty(shape, dtype=float, device=device)
        valid = wp.empty(shape if vol.has_invalid else (1, 1, 1), dtype=float, device=device)
        if not vol.has_invalid:
            valid.fill_(1.0)
        nj = shape[1]
        _parallel.launch_tiles(
            wp, _setup.permute_rows_kernel, shape[0] * nj,
            lambda off: [field, mask, vshape, int(vol.has_invalid), c, nj, off, out, valid],
            device=device, threads=threads, tile=_row_tile(shape[0] * nj, threads))
        vol._derived[key] = (out, valid)
        return vol._derived[key]


#: Allocate the classified stack in numpy memory on the CPU (transparent huge pages, see ``_stack``).
HUGE_PAGES = True


def _stack(wp, count, device):
    """``count`` ``vec4`` voxels, and whether they read as 0.

    On the CPU numpy memory (``spare_buffer.vec4_array``): numpy ``madvise``s it for transparent
    huge pages (Warp's allocator does not), so a fresh buffer's first touch faults in 2 MiB pages,
    not 4 KiB ones; a released stack's buffer of about that size is taken again (no faults, its
    contents arbitrary: False), else a fresh zeroed one (``calloc``: True). Elsewhere uninitialised.
    """
    count = max(int(count), 1)
    if device != "cpu" or not HUGE_PAGES:
        return wp.empty(count, dtype=wp.vec4, device=device), False
    return _spare_buffer.vec4_array(wp, count)


def _stack_layout(wp, vol, c, zero, field, mask, vshape, has_invalid, device, threads):
    """The compact stack's spans for zero bounds ``zero`` (``span_rows_kernel``, then
    ``shearwarp_stack.row_spans``): a ``shearwarp_stack.StackLayout``."""
    _, _, order = _permutation(c)
    nk, nj, ni = (vol.shape[a] for a in order)
    first = wp.empty(nk * nj, dtype=int, device=device)
    last = wp.empty(nk * nj, dtype=int, device=device)
    planes = vol.shape[1] if c == 1 else vol.shape[0]  # c = 2, 0: z planes; c = 1: y planes
    dims = wp.vec3i(nk, nj, ni)
    _parallel.launch_tiles(
        wp, _setup.span_rows_kernel, planes,
        lambda off: [field, mask, vshape, has_invalid, *zero, c, off, dims, first, last],
        device=device, threads=threads, tile=_row_tile(planes, threads))
    f, l_ = first.numpy(), last.numpy()
    if c == 0:  # written in (j', k') order
        f, l_ = f.reshape(nj, nk).T, l_.reshape(nj, nk).T
    lo, hi, base, total = _stack_module.row_spans(f.reshape(nk, nj), l_.reshape(nk, nj), ni, _stack_module.COMPACT)

    def flat(a):
        return wp.array(a.ravel(), dtype=int, device=device)

    return _stack_module.StackLayout(zero, lo, hi, total, flat(lo), flat(hi), flat(base))


def _permuted_classified(wp, vol, tf, c, device, threads, tolerance=None):
    """Pre-classified ``(kappa c, kappa)`` voxels in ``[k', j', i']`` order, compact, and their visible runs.

    Built by ``classify_rows_kernel`` (``classify_runs_kernel`` on the table path;
    ``classify_blocks_kernel`` for ``c = 1``) straight from the volume (no unpermuted or numpy
    copy), for the principal axis the view needs, each voxel row over its span only
    (``shearwarp_stack``: the spans from ``span_rows_kernel``, a pass over the volume with the TF's
    zero bounds, shared by TFs with the same bounds); the most recent TF per axis is kept. A TF
    change rebuilds the stack in place when no render holds it: over the same buffer positions when
    the spans are unchanged (0 voxels under both TFs unstored), else every stored voxel written into
    the old buffer if it is large enough, else into a new one: a released stack's buffer of about
    that size (``spare_buffer``: another volume's, e.g. the previous one of a time series; every
    stored voxel written) or a fresh zeroed one (0 voxels unstored). The runs ``(nk',
    nj' - 1, 2)`` are the first and last 2x2 cell of each cell row holding a voxel with ``kappa > 0``.
    ``tolerance`` is ``tf_table_tolerance`` (``extinction_table``; ``None``: every voxel exactly).

    Returns
    -------
    stack : shearwarp_stack.ClassifiedStack
        The stored voxels and their layout.
    runs : numpy.ndarray
        int32 ``(nk', nj' - 1, 2)``.
    """
    graded = bool(getattr(tf, "needs_gradient", False))
    key = ("shearwarp_classified", c, device)
    stamp = (tf.key, tolerance)
    with _lock:
        cached = vol._derived.get(key)
        if cached is not None and cached[0] == stamp:
            return cached[1], cached[2]
        old = vol._derived.pop(key, None)
    # A TF change overwrites the previous TF's stack when no render holds it any more (the
    # reference count: this name and getrefcount's argument): no new pages to fault in
    prev, old_zero = (None, None) if old is None else old[1:4:2]  # old[3]: where that stack is 0
    del old, cached
    field, mask, vshape, has_invalid = _classification_source(wp, vol, device, graded)
    if graded:
        gmag = scene_params.voxel_gradient(wp, vol, "central", device, threads)
    else:
        gmag = wp.zeros((1, 1, 1), dtype=float, device=device)
    _, _, order = _permutation(c)
    nk, nj, ni = (vol.shape[a] for a in order)
    zero = (-np.inf, np.inf) if graded else _extinction_table_module.zero_bounds(*tf_positive_intervals(tf))
    zero = tuple(float(z) for z in zero)
    if prev is not None and prev.layout.zero == zero and prev.layout.hi.shape == (nk, nj):
        layout = prev.layout  # the spans depend on the zero bounds alone
    else:
        layout = _stack_layout(wp, vol, c, zero, field, mask, vshape, has_invalid, device, threads)
    total = layout.total
    values = None
    if prev is not None and sys.getrefcount(prev) <= 2:
        if prev.layout is layout:
            values = prev.values  # the same positions: voxels 0 under both TFs unstored
        elif prev.values.shape[0] >= total:
            values, old_zero = prev.values, None  # another layout: every stored voxel written
    del prev
    if values is None:
        values, zeroed = _stack(wp, total, device)
        old_zero = (np.inf, -np.inf) if zeroed else None  # zeroed: 0 voxels unstored
    w_lo, w_hi, w_base = layout.w_lo, layout.w_hi, layout.w_base
    first = wp.empty((nk, nj), dtype=int, device=device)
    last = wp.empty((nk, nj), dtype=int, device=device)
    tfp = scene_params.tf_params(wp, tf, device)
    tab, _ = _extinction_table_module.params(wp, tf, tolerance, device)
    w_ends, w_closed, count = _positive_set(wp, tf, device)
    skip = (-np.inf, np.inf, 0) if old_zero is None else (min(zero[0], old_zero[0]), max(zero[1], old_zero[1]), 1)
    if graded:
        count = -1  # the gradient terms may be a table: classify every voxel
    dims = wp.vec3i(nk, nj, ni)
    if c != 1:  # c = 2: i' is the volume's x; c = 0: a row's voxels lie nx apart and the tile's rows follow in x
        rows_kernel = _setup.classify_runs_kernel if tab.use != 0 and count >= 0 else _setup.classify_rows_kernel
        _parallel.launch_tiles(
            wp, rows_kernel, nk * nj,
            lambda off: [field, mask, vshape, has_invalid, gmag, tfp, tab, w_ends, w_closed, count, *zero,
                         *skip, c, off, dims, w_lo, w_hi, w_base, values, first, last],
            device=device, threads=threads, tile=_row_tile(nk * nj, threads))
    else:  # c = 1: a row's voxels lie a z plane apart; blocks of rows that are neighbours in x
        blocks = -(-nj // _setup.CLASSIFY_BLOCK) * nk
        flat_first, flat_last = first.flatten(), last.flatten()  # views
        _parallel.launch_tiles(
            wp, _setup.classify_blocks_kernel, blocks,
            lambda off: [field, mask, vshape, has_invalid, gmag, tfp, tab, w_ends, w_closed, count,
                         *zero, *skip, c, off, dims, w_lo, w_hi, w_base, values, flat_first, flat_last],
            device=device, threads=threads, tile=_row_tile(blocks, threads))
    # cell p covers columns p, p + 1: the first visible cell holds column f - 1 or f, the last column l or l - 1
    f, l_ = first.numpy(), last.numpy()
    f = np.minimum(f[:, :-1], f[:, 1:])
    l_ = np.maximum(l_[:, :-1], l_[:, 1:])
    runs = np.empty((nk, max(nj - 1, 0), 2), np.int32)
    runs[..., 0] = np.where(f < ni, np.maximum(f - 1, 0), ni)
    runs[..., 1] = np.where(l_ >= 0, np.minimum(l_, ni - 2), -1)
    runs[runs[..., 0] > runs[..., 1]] = (ni, -1)
    stack = _stack_module.ClassifiedStack(values, layout, (nk, nj, ni))
    with _lock:
        vol._derived[key] = (stamp, stack, runs, zero)
    return stack, runs


def tf_positive_intervals(tf):
    """The set where the piecewise-linear TF opacity ``a(s)`` is positive, as sorted disjoint intervals.

    ``a`` is linear between control points and constant beyond the ends, so the set is the union
    of the control points with ``a > 0``, the open segments ``(s_i, s_{i+1})`` with ``a_i > 0`` or
    ``a_{i+1} > 0``, and ``(-inf, s_0)`` / ``(s_n, inf)`` when the end opacity is positive;
    ``[lo, hi]`` meets it exactly when ``empty_flags.tf_max_opacity_on(tf, lo, hi) > 0``.

    Parameters
    ----------
    tf : TransferFunction
        The transfer function.

    Returns
    -------
    ends : numpy.ndarray
        float64 ``(m, 2)``: ``(left, right)`` per interval, ``+-inf`` for the unbounded ones.
    closed : numpy.ndarray
        int32 ``(m,)``: bit 0 set when ``left`` belongs to the interval, bit 1 when ``right`` does.
    """
    xs, rgba = scene_params.tf_points(tf)
    a = rgba[:, 3]
    pieces = []  # (left, right, left closed, right closed), in increasing order along s
    if a[0] > 0:
        pieces.append((-np.inf, xs[0], False, False))
    for i in range(len(xs)):
        if a[i] > 0:
            pieces.append((xs[i], xs[i], True, True))
        if i + 1 < len(xs) and xs[i] < xs[i + 1] and (a[i] > 0 or a[i + 1] > 0):
            pieces.append((xs[i], xs[i + 1], False, False))
    if a[-1] > 0:
        pieces.append((xs[-1], np.inf, False, False))
    merged = []
    for lo, hi, lc, hc in pieces:
        if merged:
            plo, phi, plc, phc = merged[-1]
            if lo < phi or (lo == phi and (phc or lc)):
                if hi > phi:
                    merged[-1] = (plo, hi, plc, hc)
                elif hi == phi:
                    merged[-1] = (plo, phi, plc, phc or hc)
                continue
        merged.append((lo, hi, lc, hc))
    ends = np.array([(m[0], m[1]) for m in merged], dtype=np.float64).reshape(-1, 2)
    closed = np.array([int(m[2]) | 2 * int(m[3]) for m in merged], dtype=np.int32)
    return ends, closed


def _positive_set(wp, tf, device):
    """:func:`tf_positive_intervals` as the ``(ends, closed, count)`` kernel arguments of ``tf_positive_on``."""
    ends, closed = tf_positive_intervals(tf)
    return (wp.array(ends.ravel() if ends.size else np.zeros(2), dtype=wp.float64, device=device),
            wp.array(closed if closed.size else np.zeros(1, np.int32), dtype=int, device=device), len(closed))


def transparent_runs(wp, vol, tf, c, use_tf, device, threads):
    """``runs[k', q]``: first and last 2x2 cell column of cell row ``q`` of slice ``k'`` that may be
    visible (non-zero TF opacity on the cell's scalar range when ``use_tf``, else any valid voxel);
    ``(ni', -1)`` when none (``scalar_runs_kernel`` on the permuted field).

    Cell ``(q, p)`` covers voxels ``j' = q, q+1`` and ``i' = p, p+1``; every bilinear or nearest sample
    reads only the voxels of one cell, and its value lies in that cell's range. Used for
    post-classification and the projections (pre-classified runs come from the classified stack).

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    vol : Volume
        The volume (the runs are cached on it, a few TFs per volume).
    tf : TransferFunction
        The transfer function (read only when ``use_tf``).
    c : int
        The principal axis, 0, 1 or 2 for world x, y, z.
    use_tf : bool
        True: cells with non-zero TF opacity are visible; False: cells with a valid voxel.
    device : str
        The Warp device.
    threads : int
        CPU threads launching the kernel.

    Returns
    -------
    numpy.ndarray
        int32 ``(nk', nj' - 1, 2)``.
    """
    key = ("shearwarp_runs", c, tf.key if use_tf else None)
    with _lock:
        if key in vol._derived:
            return vol._derived[key]
    _, _, order = _permutation(c)
    nk, nj, ni = (vol.shape[a] for a in order)
    if not use_tf and not vol.has_invalid:
        runs = np.empty((nk, nj - 1, 2), np.int32)
        runs[..., 0], runs[..., 1] = 0, ni - 2
    else:
        field, valid = _permuted_arrays(wp, vol, c, device, threads)
        w_ends, w_closed, count = _positive_set(wp, tf, device)
        out = wp.empty((nk, max(nj - 1, 0), 2), dtype=int, device=device)
        rows = nk * max(nj - 1, 0)
        if rows:
            _parallel.launch_tiles(
                wp, _setup.scalar_runs_kernel, rows,
                lambda off: [field, valid, int(vol.has_invalid), int(use_tf), w_ends, w_closed, count, off, out],
                device=device, threads=threads, tile=_row_tile(rows, threads))
        runs = out.numpy().astype(np.int32, copy=False)
    with _lock:
        vol._derived[key] = runs
        # keep at most a few TFs per volume
        keys = [kk for kk in vol._derived if isinstance(kk, tuple) and kk and kk[0] == "shearwarp_runs"]
        for kk in keys[:-6]:
            del vol._derived[kk]
    return runs


# --- the method ------------------------------------------------------------------------------------

def _weight_table(wp, tolerance, device):
    """The opacity-weight table of ``tolerance`` on ``device`` (a 2-entry dummy for ``None``), cached."""
    key = (tolerance, device)
    with _lock:
        if key not in _tables:
            nodes = np.ones(2, np.float32) if tolerance is None else _opacity_table.build(tolerance)["nodes"]
            _tables[key] = wp.array(nodes, dtype=float, device=device)
        return _tables[key]


_tables = {}


def _pre_composite(sp, pre, projection):
    """Whether ``composite_pre_kernel`` composites this frame: pre-classified, an integrating model
    and no clipping (else the general ``composite_kernel``; both give the same pixels)."""
    return pre and not projection and sp.clip.count == 0 and sp.clip.cropped == 0


def render_shearwarp(vol, tf, cam, **opt):
    """Shear-warp rendering of ``vol`` (options resolved by :func:`resolve_options`).

    Parameters
    ----------
    vol : Volume
        The volume. A perspective camera's eye must lie outside its box of voxel centres along
        some axis (else ``ValueError``).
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
    projection = model in _PROJECTIONS

    if cam.parallel_projection:
        g = _orthographic_setup(vol, cam, principal_axis(vol, cam))
    else:
        g = _perspective_setup(vol, cam, _perspective_axis(vol, cam))
    c = g["c"]
    pre = opt["classification"] == "pre"
    if pre:
        # the pre-classified composite reads neither the field nor its validity
        stack, runs = _permuted_classified(wp, vol, tf, c, device, threads, opt["tf_table_tolerance"])
        classified, row_base = stack.values, stack.base  # the compact stack (shearwarp_stack)
        field = valid = wp.zeros((1, 1, 1), dtype=float, device=device)
    else:
        field, valid = _permuted_arrays(wp, vol, c, device, threads)
        runs = transparent_runs(wp, vol, tf, c, not projection, device, threads)
        classified = wp.zeros(1, dtype=wp.vec4, device=device)
        row_base = wp.zeros(1, dtype=int, device=device)
    tfp = scene_params.tf_params(wp, tf, device)

    sp = _kernel_module.ShearWarpParams()
    sp.model = _models.code(model)
    sp.ni, sp.nj, sp.nk = int(g["ni"]), int(g["nj"]), int(g["nk"])
    sp.k_first = int(g["k_first"])
    sp.k_step = 1 if g["k_first"] == 0 else -1
    sp.width, sp.height = int(g["width"]), int(g["height"])
    sp.has_invalid = 0 if pre else int(vol.has_invalid)  # read by the post-classified composite only
    sp.pre = int(pre)
    sp.termination = _options.kernel_termination(opt["early_termination"])
    sp.perspective = int(not cam.parallel_projection)
    sp.length = 0.0 if np.isnan(g["length"]) else g["length"]
    sp.eye = wp.vec3(*(float(v) for v in g["eye"]))
    sp.k_base = float(g["k_base"])
    sp.base_u0, sp.base_v0 = g["base0"]
    sp.spacing = wp.vec3(*(float(vol.spacing[a]) for a in ((c + 1) % 3, (c + 2) % 3, c)))
    sp.clip = scene_params.clip_params(wp, opt["clip_planes"], opt["crop"], vol.origin, device,
                                       axes=((c + 1) % 3, (c + 2) % 3, c), scale=vol.spacing)
    nearest = opt["interpolation"] == "nearest"
    shift = g["nearest_shift"] if nearest else g["shift"]
    frac = np.zeros_like(g["frac"]) if nearest else g["frac"]

    def arr(x, dtype):
        return wp.array(np.ascontiguousarray(x, dtype=np.int32 if dtype is int else np.float32),
                        dtype=dtype, device=device)

    w_shift, w_frac = arr(shift, int), arr(frac, float)
    w_urange, w_vrange = arr(g["urange"], int), arr(g["vrange"], int)
    w_runs = arr(runs, int)
    Hb, Wb = sp.height, sp.width
    inter = wp.empty((Hb, Wb), dtype=wp.vec4, device=device)
    fast = _pre_composite(sp, pre, projection)
    tol = opt["opacity_tolerance"] if fast else None
    otab = None if tol is None else _opacity_table.build(tol)
    w_table = _weight_table(wp, tol, device)
    flat = (1, 1) if fast else (Hb, Wb)  # the pre-classified kernel writes no scalar planes
    inter_s = wp.empty(flat, dtype=float, device=device)
    inter_m = wp.empty(flat, dtype=float, device=device)
    samples = wp.empty(Hb, dtype=int, device=device)

    t_kernel = time.perf_counter()
    if fast:
        # Bands of rows v = b, b + bands, ...: neighbouring rows cost about the same, so a few
        # interleaved bands balance the threads with a few launches (CUDA: one thread per row)
        bands = Hb if device != "cpu" else (1 if threads <= 1 else min(Hb, 2 * threads))
        kernel = _kernel_module.composite_pre_kernel
        flat_inter = inter.flatten()  # a view: one index per pixel
        if sp.perspective and device == "cpu" and _tiles.TILE_ROWS:  # tiles of rows, slice by slice
            kernel = _tiles.composite_tiles_kernel
            tiles = _tiles.composite_tiles(wp, _parallel, classified, row_base, sp, w_urange, w_vrange, w_runs, w_table,
                                           0.0 if otab is None else otab["inv_h"], int(otab is not None),
                                           flat_inter, samples, device, threads)
        else:
            tiles = _parallel.launch_tiles(
                wp, kernel, bands,
                lambda off: [classified, row_base, sp, w_shift, w_frac, w_urange, w_vrange, w_runs, w_table,
                             0.0 if otab is None else otab["inv_h"], int(otab is not None), bands, off, flat_inter,
                             samples],
                device=device, threads=threads, tile=1)
    else:
        kernel = _kernel_module.composite_kernel
        tiles = _parallel.launch_tiles(  # rows differ in cost: fine tiles balance
            wp, kernel, Hb,
            lambda off: [field, valid, classified, row_base, tfp, sp, w_shift, w_frac, w_urange, w_vrange, w_runs, off,
                         inter, inter_s, inter_m, samples],
            device=device, threads=threads, tile=max(1, Hb // max(1, 16 * threads)))
    wp.synchronize_device(device)
    t_warp = time.perf_counter()

    n = cam.width * cam.height
    rgba = wp.empty(n, dtype=wp.vec4, device=device)
    scalar = wp.empty(n if projection else 1, dtype=float, device=device)  # the warp writes it for projections only
    M = g["warp"]
    wm = wp.mat33(*(float(v) for v in M.ravel()))
    # pixels cost about the same: a few tiles per thread (each launch packs the arguments anew)
    rows = cam.height if threads <= 1 else -(-cam.height // (4 * threads))
    tiles += _parallel.launch_tiles(
        wp, _kernel_module.warp_kernel, n,
        lambda off: [inter, inter_s, inter_m, tfp, wm, int(projection), cam.width, off, rgba, scalar],
        device=device, threads=threads, tile=rows * cam.width)
    wp.synchronize_device(device)
    t_end = time.perf_counter()

    shape = (cam.height, cam.width)
    voxels = int(samples.numpy().astype(np.int64).sum())
    info = {
        "method": "shearwarp",
        "model": model,
        "options": dict(opt),
        "seconds": t_end - t_start,
        "setup_seconds": t_kernel - t_start,
        "kernel_seconds": t_end - t_kernel,
        "composite_seconds": t_warp - t_kernel,
        "warp_seconds": t_end - t_warp,
        "samples": voxels,
        "voxels": voxels,
        "threads": threads if device == "cpu" else 1,
        "tiles": tiles,
        "kernel": kernel.key,
        "device": device,
        "principal_axis": c,
        "principal_axis_name": "xyz"[c],
        "shear": g["shear"],
        "slice_length": g["length"],
        "intermediate": inter.numpy(),
        "warp_matrix": M.copy(),
        "visible_run_fraction": float((runs[..., 0] <= runs[..., 1]).mean()) if runs.size else 0.0,
    }
    if projection:
        info["intermediate_scalar"] = np.where(inter_m.numpy() > 0, inter_s.numpy(), np.nan).astype(np.float32)
    if opt["early_termination"] is not None:
        info["early_termination_alpha_bound"] = 1.0 - float(opt["early_termination"])
    if pre:
        info["tf_table"] = _extinction_table_module.params(wp, tf, opt["tf_table_tolerance"], device)[1]
        if info["tf_table"]["size"]:
            info["tf_table"]["sample_error_bound"] = info["tf_table"]["max_error"] * _max_length(g, vol) / tf.unit_distance
    info["opacity_table"] = None if otab is None else {k: otab[k] for k in ("size", "h", "tau_max", "bound")}
    if otab is not None:
        info["opacity_error_bound"] = otab["bound"]
    return Image(rgba.numpy().reshape(shape + (4,)),
                 scalar=scalar.numpy().reshape(shape) if projection else None, info=info)


register_method(MethodSpec(
    "shearwarp", render_shearwarp, MODELS, OPTIONS, resolve=resolve_options,
    bytes_per_voxel=16,  # at most: the axis's compact classified stack ("post": permuted field and validity, 8)
    sweep={"image_scale": (1.0, 0.5, 0.25), "classification": ("pre", "post"),
           "interpolation": ("trilinear", "nearest")},
    sweep_quick={"image_scale": (1.0, 0.5), "classification": ("pre", "post"),
                 "interpolation": ("trilinear", "nearest")},
    cost=17.0,
    # post-classified, so that the angle dependence is the factorisation's own; the default
    # (pre-classified, Lacroute & Levoy) adds the classification error of "shearwarp_pre"
    variants={"shearwarp": {"early_termination": None, "classification": "post"},
              "shearwarp_pre": {"early_termination": None}},
    preclassification="extinction-weighted colour (kappa c, kappa) per voxel, interpolated bilinearly in the slice",
    doc="Lacroute & Levoy's shear-warp: sheared slices composited in a base plane, then one 2-D warp"))
