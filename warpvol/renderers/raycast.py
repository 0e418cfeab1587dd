"""``method="raycast"``: image-order ray casting of the volume rendering integral.

For every pixel a ray from the eye (perspective) or the image plane (orthographic) is clipped to
the box of voxel centres and marched on a global grid of segments of length ``step``; the partial
first and last segments keep their true length, so opacity correction is exact for any step
(``docs/integrator.md``). Each segment is reconstructed (trilinear / nearest), classified (post-,
pre- or pre-integrated), optionally shaded, and composited front to back (with early ray
termination) or back to front.

Notes
-----
The discrete sum is the Riemann sum of the lecture (Kapitel 11.2) with exact per-segment opacity,

.. math:: C \\approx \\sum_j c_j \\alpha_j \\prod_{i<j} (1 - \\alpha_i), \\qquad \\alpha_j = 1 - e^{-\\kappa_j l_j},

Levoy, "Display of surfaces from volume data", IEEE CG&A 1988; Max, "Optical models for direct
volume rendering", IEEE TVCG 1995; Engel, Kraus & Ertl, Graphics Hardware 2001 (pre-integration).

Work is limited to what the scene needs: the gradient is only evaluated when ``shading`` is set and
the sample is visible, absorption carries no colour, MIP / MinIP classify only the final scalar,
macro cells that cannot change the result are skipped, and front-to-back rays stop at
``early_termination``. The most common scene (unshaded emission-absorption or absorption,
post-classified, front to back) runs a specialised kernel, ``raycast_composite_kernel``, that finds
each segment's macro cell by looking it up (walking the cells along the ray, the other march, gives
the same image: ``cell_lookup``, ``info["cell_march"]``; either way a run of empty cells is crossed
face by face in one go, jumping across the empty cube around a cell where a distance map allows:
:mod:`warpvol.renderers.empty_distance`; pixels outside the clip box's image are misses without a ray,
:mod:`warpvol.renderers.ray_bounds`) and gives the general kernel's image bit for bit; rays are cast in 8 x 8 pixel squares, so
neighbouring rays find their voxels in cache (the order is a cached table, :func:`pixel_order`). The same scene shaded
(``shading=wv.Phong(...)``, emission-absorption) runs ``raycast_shaded_packed_kernel`` where every sample
reads the gradient volume (``gradient="cached"`` and the cached default ``"central"``: the default render; a
sample's value and gradient from one set of 8 loads of ``(f, D)``) and ``raycast_shaded_kernel`` where the
gradient is evaluated directly, both bit for bit (:mod:`warpvol.renderers.raycast_shaded_kernel`: gradients
only where the opacity is above 0, two segments' gradients side by side, the highlight's ``pow`` skipped where
it rounds away).

Options
-------
model : str
    ``emission_absorption`` (default), ``absorption``, ``emission``, ``scattering``, ``mip``,
    ``minip``, ``average``, ``isosurface``, ``additive``, ``attenuated_mip``, ``mida``
    (``docs/conventions.md``, "More projections"; unshaded, post-classified, no early termination;
    ``mida`` front to back only).
step : float
    World distance between samples; default half the smallest spacing.
interpolation : {"trilinear", "nearest"}
    Default ``"trilinear"``; ``"nearest"`` for a labels volume (``Volume(..., kind="labels")``), where
    ``"trilinear"`` means smooth boundaries by per-label indicator interpolation
    (``sampling.sample_label``: post-classified emission_absorption, absorption, emission, mip, minip,
    unshaded). Label IDs are never interpolated; ``preintegrated`` is rejected for labels.
classification : {"post", "pre", "preintegrated"}
    ``pre`` and ``preintegrated`` apply to emission-absorption and absorption (``pre`` also to
    emission); the projection models and isosurfaces classify only their result.
compositing : {"front_to_back", "back_to_front"}
    For the integrating models (emission_absorption, absorption, emission, scattering).
early_termination : float or None
    Stop a front-to-back ray once its opacity reaches this. Default 0.99 for front to back (error
    bound ``1 - 0.99`` in alpha, reported in ``info``), off for back to front.
shading : warpvol.Phong or None
    Blinn-Phong with gradient normals. The isosurface model is always shaded (default ``Phong()``).
gradient : {"central", "forward", "interpolated", "cached"}
    Finite differences for the normals (with ``shading`` or ``isosurface``) and for ``|grad f|`` of
    a TF with gradient terms. ``"interpolated"``: the central differences at the 8 voxels of the
    sample's cell, interpolated trilinearly (``sampling.gradient_interpolated``): in exact
    arithmetic the same gradient as ``"central"``, from the cell and its 24 neighbours (32 loads
    instead of 48, no memory); images differ from ``"central"`` by float32 rounding only.
    ``"cached"``: the same bits, the per-voxel differences read from a gradient volume built once
    per volume (a tiled Warp kernel, 16 bytes ``(f, D)`` per voxel kept with the volume; the VTK route; where
    it would take over half the free memory, the ``"interpolated"`` route). ``info["gradient_cache"]``
    reports the route and bytes. Volumes with invalid voxels and trilinear labels take ``"central"``.
    The default ``"central"`` (trilinear, ``requires_grad=False``) is evaluated through that gradient
    volume where it takes at most ``gradient_cache.CENTRAL_CACHE_BYTES`` (512 MiB: 256^3 fits, 512^3
    does not): the image of ``"cached"``, within a stated float32 rounding bound of the six direct
    samples (:mod:`warpvol.renderers.gradient_cache`); ``info["gradient_evaluation"]`` says
    ``"cached"`` or ``"direct"``.

Transfer functions with gradient terms (``TransferFunction(gradient_opacity=...)``,
``TransferFunction2D``), integrating models only: ``post`` classifies each sample by its scalar and
``|grad f|`` there (six more reconstructions per sample with central differences) in the general
kernel without the step table; ``pre`` classifies each voxel by ``|grad f|`` at its centre (the same
differences on the voxel grid); ``preintegrated`` rejects them. Empty-space skipping stays exact
(the gradient factor is at most 1; a 2-D TF skips by its largest opacity over ``g``).
level : float
    The iso level, required for ``isosurface`` (``iso_value`` is its deprecated alias).
attenuation : float
    ``attenuated_mip`` only (default 1.0, >= 0): each sample's normalised scalar is scaled by
    ``exp(-attenuation * integral of s_n in front / unit_distance)``; 0 is ``mip`` exactly.
gamma : float
    ``mida`` only, in [-1, 1] (default 0): -1 is emission-absorption (DVR), 1 is ``mip``.
geometry : pyvista.PolyData, Image or None
    An opaque mesh inside the volume (emission_absorption and absorption): drawn by
    ``wv.render_mesh(mesh, cam)`` (its default colour and headlight Phong), or given already
    rendered as that ``wv.Image`` (its ``depth`` of the camera's size; reuse it across renders,
    choose ``color`` / ``shading`` there). Each ray ends at the mesh depth (exact cut) and the mesh
    is composited behind: ``C = C_front + T_front C_mesh``, ``A = A_front + T_front A_mesh``.
    ``info["geometry"]`` reports the mesh render time and the pixels covered.
light_direction, ambient, shadow_step
    ``scattering`` only: world direction toward the light (default upper left behind the viewer),
    unshadowed fraction, step of the shadow rays (default ``step``).
preintegration_table_size : int
    Uniform nodes per axis of the pre-integration table (default 256); the TF's control scalars
    (and cuts of its narrow pieces, at most 256 nodes more) are added. The table gives only the
    segment's colour: its opacity is integrated exactly over the TF (``docs/integrator.md``). Each
    segment is two pre-integrated halves through its midpoint sample (the table is for ``step / 2``).
tf_table_tolerance : float or None
    Post-classified emission-absorption (shaded or not) and absorption: full-length segments of solid
    material take their premultiplied colour and opacity from a step table (the exact TF and the
    exact opacity correction for the step, in float64, interpolated linearly between 1024 to 65536
    scalar nodes) wherever the table's measured largest error over all four channels is at most
    this (default 1e-5). Table cells that cannot meet it (a jump in the TF, the steep opacity
    correction where the opacity nears 1) are classified exactly, and no table is used if more
    than 1/64 of them would be. ``info["tf_table"]`` reports the size, the error and the exact
    cells; ``None`` evaluates the TF at every sample.
empty_space_skipping : bool
    Skip macro cells that cannot contribute (default True; results are identical either way). A cell
    is empty where the TF and the step table's own cells are exactly 0 on its range, or its range is
    one value where they are exactly 0 (``renderers.empty_flags``: a plateau at a TF zero).
macrocell_size : int
    Voxels per macro cell edge (default 8).
clip_planes : sequence of (point, normal) or None
    Keep the half-space ``(x - point) . normal >= 0`` of every plane (world x, y, z; the normal is
    normalised; at most 8 planes). The kept region is convex, so each ray keeps one interval
    ``[t_in, t_out]``, cut exactly at the planes; the segment grid stays global and the partial
    segments at the cuts keep their true length, so a homogeneous slab gives ``1 - exp(-kappa L)``
    for the clipped length ``L`` at any step. Removed material casts no shadow (``scattering``:
    shadow rays end at the planes and the crop box); isosurfaces and projections see the shorter
    ray (the normals still see the field beyond a cut). Both kernels take it at per-ray cost.
crop : (lo, hi) or None
    Keep the world box ``lo <= x <= hi`` (``lo < hi`` per axis): the box the rays are clipped to
    becomes its intersection with the volume's box (exact, free).
jitter : int or None
    A seed ``>= 0``: ray ``(row, col)`` puts its segment boundaries at ``(j + u) step`` with
    ``u`` in ``[0, 1)`` a PCG hash of ``(seed, row, col)`` (:func:`jitter_offsets`), which turns
    the wood-grain rings of a coarse step into noise (``warpvol stability``, study ``jitter``).
    The opacity correction stays exact on the shifted grid; the image is bit-identical for a
    given seed and any thread count; ``info["jitter_seed"]`` records it. Per-ray cost only, so
    both kernels take it. ``None`` (default): the grid ``j step``.
requires_grad : bool
    Default ``False`` (changes nothing). ``True``: ``img.backward(weights)`` returns the gradients
    of ``sum(weights * img.rgba)`` with respect to the TF points, the voxels and the camera
    position (:mod:`warpvol.renderers.raycast_adjoint`: what is supported, and the adjoint kernel);
    the forward pass then classifies every sample exactly (``tf_table_tolerance=None``).
trace : bool
    Default ``False``. ``True``: ``info["samples_per_pixel"]`` holds the samples each ray took,
    int32 ``(H, W)`` (the kernels count them anyway for ``info["samples"]``, its sum): the work map
    of early termination and empty-space skipping. The image does not change.
threads : int
    CPU threads (default: all cores). The image is bit-identical for any count.
device : str
    ``"cpu"`` (default) or a CUDA device; the same kernel runs on both.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .. import _device, _parallel, _validate
from ..scene.image import Image
from ..kernels import constants
from ..kernels.shading import highlight_info as _highlight_info
from ..scene.lighting import Phong, default_light_direction
from .. import models as _models
from . import scene_params
from .registry import MethodSpec, register_method
from . import gradient_tf
from . import empty_distance as _empty_distance
from . import ray_bounds as _ray_bounds
from .gradient_cache import route as _gradient_route
from . import options as _options
from .ray_interval import RayParams
from . import raycast_route as _route
from .raycast_route import PIXEL_ORDER_MAX, interpolation_code, kernel_modules  # noqa: F401 - re-exported
# Each kernel module is imported on first use (its functions' decoration costs tens of ms): the
# default shaded render imports only the packed one (docs/conventions.md, "Start-up")
_kernel_module = _device.lazy_module(__package__ + ".raycast_kernel")
_composite_module = _device.lazy_module(__package__ + ".raycast_composite_kernel")
_shaded_kernel_module = _device.lazy_module(__package__ + ".raycast_shaded_kernel")
_packed_kernel_module = _device.lazy_module(__package__ + ".raycast_shaded_packed_kernel")
from . import raycast_adjoint as _adjoint

#: Every optical model of :mod:`warpvol.models`.
MODELS = _models.names()
OPTIONS = _options.table("step", "interpolation", "classification", "compositing", "early_termination",
                         "shading", "gradient", "level", "light_direction", "ambient", "shadow_step",
                         "preintegration_table_size", "tf_table_tolerance", "attenuation", "gamma",
                         "geometry", "empty_space_skipping", "macrocell_size", "clip_planes", "crop", "jitter",
                         "requires_grad", "threads", "device",
                         trace=_options.Option(False, check=lambda v, ctx: _validate.boolean("trace", v),
                                               doc="the per-pixel sample counts in img.info['samples_per_pixel']"))

#: Models that render a labels volume with interpolation="trilinear" (the label indicator sample)
LABEL_TRILINEAR_MODELS = ("emission_absorption", "absorption", "emission", "mip", "minip")
_INTEGRATING = _models.integrating()
_TERMINATING = _models.terminating()
_SKIP_MODE = {"mip": constants.SKIP_MIP, "minip": constants.SKIP_MINIP, "average": constants.SKIP_NONE,
              "attenuated_mip": constants.SKIP_NONE, "mida": constants.SKIP_NONE}
#: Gradients interpolated from per-voxel central differences (``sampling.gradient_interpolated``)
PER_VOXEL_GRADIENTS = ("interpolated", "cached")
#: Models a ``geometry=`` mesh can be composited behind (the pixel is front-to-back "over").
GEOMETRY_MODELS = ("emission_absorption", "absorption")


def resolve_options(vol, cam, options):
    """Validate and complete the raycast options (also used by ``info``).

    Parameters
    ----------
    vol : Volume
        The volume (default and smallest ``step``).
    cam : Camera
        The camera (not read; the ``MethodSpec.resolve`` signature).
    options : dict
        The options the caller passed, ``model`` included if given.

    Returns
    -------
    dict
        ``model`` and every option with its value: ``early_termination`` resolved from ``"auto"``,
        ``shading`` defaulting to ``Phong()`` for isosurfaces, ``shadow_step`` to ``step`` for
        scattering.
    """
    opt, explicit = _options.resolve("raycast", OPTIONS, options, vol=vol, models=MODELS, cam=cam)
    model = opt["model"]

    def only(name, allowed, what):
        if name in explicit and model not in allowed:
            raise ValueError(f"option {name!r} applies to {what}, not to model {model!r}")

    only("compositing", _INTEGRATING, "models " + ", ".join(_INTEGRATING))
    only("level", ("isosurface",), "model 'isosurface'")
    only("attenuation", ("attenuated_mip",), "model 'attenuated_mip'")
    only("gamma", ("mida",), "model 'mida'")
    if opt["geometry"] is not None and model not in GEOMETRY_MODELS:
        raise ValueError(f"option 'geometry' applies to models {', '.join(GEOMETRY_MODELS)}, not to model {model!r}")
    if model == "mida" and opt["compositing"] != "front_to_back":
        raise ValueError("model 'mida' composites front to back only (its weights follow the running "
                         "maximum); pass compositing='front_to_back'")
    for name in ("light_direction", "ambient", "shadow_step"):
        only(name, ("scattering",), "model 'scattering'")
    only("shading", _models.shaded(), "models " + ", ".join(_models.shaded()))
    if "early_termination" in explicit and opt["early_termination"] is not None:
        only("early_termination", _TERMINATING, "models " + ", ".join(_TERMINATING))
        if opt["compositing"] == "back_to_front":
            raise ValueError("early_termination needs compositing='front_to_back' (a back-to-front ray "
                             "cannot know what lies in front); pass early_termination=None")
    if opt["early_termination"] is _options.AUTO:
        terminate = opt["compositing"] == "front_to_back" and model in _TERMINATING
        opt["early_termination"] = _options.DEFAULT_TERMINATION if terminate else None

    cls = opt["classification"]
    allowed_cls = _models.classifications(model)
    if cls not in allowed_cls:
        raise ValueError(f"classification {cls!r} is not available for model {model!r}; "
                         f"valid: {', '.join(allowed_cls)}")
    if _options.is_labels(vol):
        if cls == "preintegrated":
            raise ValueError("classification='preintegrated' integrates the TF between a segment's two end "
                             "labels, through the labels between them; a labels volume takes 'post' or 'pre'")
        if opt["interpolation"] == "trilinear":
            if cls != "post" or model not in LABEL_TRILINEAR_MODELS or opt["shading"] is not None:
                raise ValueError(f"interpolation='trilinear' of a labels volume (per-label indicator "
                                 f"interpolation) needs classification='post', no shading and a model of "
                                 f"{', '.join(LABEL_TRILINEAR_MODELS)}; or use interpolation='nearest'")
    if "preintegration_table_size" in explicit and cls != "preintegrated":
        raise ValueError("option 'preintegration_table_size' applies to classification='preintegrated'")

    if model == "isosurface":
        if opt["level"] is None:
            raise ValueError("model 'isosurface' needs level=<scalar level>")
        if opt["shading"] is None:
            opt["shading"] = Phong()
    if "gradient" in explicit and opt["shading"] is None:
        raise ValueError("option 'gradient' only matters with shading=wv.Phong(...), model='isosurface' or a "
                         "transfer function with gradient terms (gradient_opacity, TransferFunction2D)")
    if model == "scattering":
        if opt["shadow_step"] is None:
            opt["shadow_step"] = opt["step"]
    if opt["requires_grad"]:
        _adjoint.check_options(vol, None, opt, explicit)
    return opt


class Brick(NamedTuple):
    """Internal (``warpvol.distributed``): render ``vol`` as one brick of a larger volume.

    Attributes
    ----------
    frame_origin : ndarray, shape (3,)
        World origin of the whole volume; kernel coordinates are relative to it, so ``t`` (the
        distance from the eye) is the same in every brick and in a single render.
    frame_extent : ndarray, shape (3,)
        ``(n - 1) * spacing`` of the whole volume: rays are clipped to this box, not the brick's.
    seg_range : ndarray, shape (height * width, 2), int32
        Per pixel the global segment indices ``[lo, hi)`` this brick owns.
    rows : tuple of int
        Pixel rows ``[r0, r1)`` to launch; the returned image holds only these rows.
    """

    frame_origin: np.ndarray
    frame_extent: np.ndarray
    seg_range: np.ndarray
    rows: tuple


#: Models whose pixel is a fold of independent per-segment terms, so bricks can be composited.
BRICK_MODELS = ("emission_absorption", "absorption", "mip", "minip")


def render_raycast(vol, tf, cam, **opt):
    """Ray-cast ``vol`` with options resolved by :func:`resolve_options` (the module docstring lists them).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction
        The transfer function.
    cam : Camera
        The camera.
    **opt
        Every option, resolved (``model`` included).

    Returns
    -------
    Image
        ``rgba`` ``(H, W, 4)``; ``scalar`` ``(H, W)`` for the projections, ``depth`` for isosurfaces;
        ``info`` with the options, timings, samples and ``tf_table``.
    """
    return render_brick(vol, tf, cam, opt, None)


def render_brick(vol, tf, cam, opt, brick):
    """:func:`render_raycast`; with a :class:`Brick` only its owned segments and rows (sort-last,
    ``warpvol.distributed``). ``opt`` are resolved options (:func:`resolve_options`).

    Parameters
    ----------
    vol : Volume
        The volume, or one brick of a larger one.
    tf : TransferFunction
        The transfer function.
    cam : Camera
        The camera.
    opt : dict
        Resolved options; a brick needs a model of :data:`BRICK_MODELS`, post or pre classification,
        no shading and no early termination (else ``ValueError``).
    brick : Brick or None
        The brick's frame, segments and rows; ``None`` renders the whole image.

    Returns
    -------
    Image
        As :func:`render_raycast`; for a brick only the rows ``brick.rows``.
    """
    t_start = time.perf_counter()
    opt = dict(opt)
    if brick is not None and (opt["model"] not in BRICK_MODELS or opt["classification"] == "preintegrated"
                              or opt["shading"] is not None or opt["early_termination"] is not None):
        raise ValueError(f"a brick renders models {', '.join(BRICK_MODELS)} with post/pre classification, "
                         "unshaded, without early termination")
    if opt.get("requires_grad"):
        if brick is not None:
            raise ValueError("a brick cannot be rendered with requires_grad=True; render the whole image")
        _adjoint.check_tf(tf)
    if brick is not None and opt.get("geometry") is not None:
        raise ValueError("a brick cannot render geometry=; render the whole image")
    if brick is not None and any(opt.get(k) is not None for k in ("clip_planes", "crop", "jitter")):
        raise ValueError("a brick renders without clip_planes, crop and jitter; render_distributed does not "
                         "support them (render with method='raycast' instead)")
    wp = _device.warp()
    device, threads = opt["device"], opt["threads"]
    model = opt["model"]

    # Scene structs (cached derived arrays). The macro-cell grid first: for a new float32 volume its
    # reduction is also the scan for invalid voxels (scene_params.minmax_grid), one read for both
    scene_params.minmax_grid(wp, vol, opt["macrocell_size"], device, threads)
    cls = opt["classification"]
    # At the voxel centres interpolated differences are the central ones (pre-classification by |grad f|)
    per_voxel = opt["gradient"] in PER_VOXEL_GRADIENTS
    classified = (scene_params.classified_volume(wp, vol, tf, device, threads,
                                                 gradient="central" if per_voxel else opt["gradient"])
                  if cls == "pre" else None)
    scheme, gradients, gradient_info = _gradient_route(wp, vol, tf, opt, interpolation_code(vol, opt["interpolation"]),
                                                       device, threads)  # gradient_cache: "central" cached
    crop = opt.get("crop")
    if brick is None and crop is None and classified is None and gradients is None:  # read only: shared
        vp = scene_params.shared_params(vol, ("volume_params", device),
                                        lambda: scene_params.volume_params(wp, vol, device))
    else:  # its own: a brick's frame or a crop box goes into its fields (or it holds per-TF arrays)
        vp = scene_params.volume_params(wp, vol, device, classified, gradients)
    tfp = scene_params.tf_params(wp, tf, device)
    if cls == "preintegrated":
        pre = scene_params.preint_params(wp, vol, tf, 0.5 * opt["step"], opt["preintegration_table_size"], device,
                                        threads)  # half segments (preint_segment)
    else:
        pre = None  # the general kernel's dummy, built only where that kernel runs
    # Full segments of emission-absorption (shaded or not) and absorption: classification from a step
    # table (by the scalar alone: not for a TF with gradient terms)
    graded = gradient_tf.needs_gradient(tf)
    if graded:
        gradient_tf.check_options(tf, model, cls, opt["gradient"])
        if brick is not None:
            raise ValueError(f"{gradient_tf.describe(tf)} cannot be rendered in bricks (its gradient needs the "
                             "neighbouring voxels across brick faces); render the whole volume")
    tabulate = cls == "post" and model in ("emission_absorption", "absorption") and not graded
    st, table_info = scene_params.step_table_params(wp, tf, opt["step"], opt["tf_table_tolerance"] if tabulate else None,
                                              device)
    if not tabulate:
        table_info = {"size": 0, "reason": "not used: tabulated only for post-classified "
                                           "emission_absorption and absorption by the scalar alone"}
    if opt["empty_space_skipping"]:
        mode = _SKIP_MODE.get(model, constants.SKIP_EMPTY_FLAGS)
    else:
        mode = constants.SKIP_NONE
    mc, empty_fraction = scene_params.macrocell_params(
        wp, vol, tf, mode=mode, size=opt["macrocell_size"], device=device, threads=threads,
        level=opt["level"] if model == "isosurface" else None, step_table=st,
        exact_points=(cls == "post" and model in ("emission_absorption", "absorption") and not graded
                      and interpolation_code(vol, opt["interpolation"]) != constants.INTERP_LABELS))
    cp = scene_params.camera_params(wp, cam, vol)
    if brick is not None:
        # Kernel frame of the whole volume: same rays, same clip box, same segment grid
        vp.origin = wp.vec3(*(float(v) for v in vol.origin - brick.frame_origin))
        vp.box_hi = wp.vec3(*(float(v) for v in brick.frame_extent))
        cp.position = wp.vec3(*(float(v) for v in cam.position - brick.frame_origin))
    if opt["shading"] is None:  # off: the volume's flatness threshold alone
        sp = scene_params.shared_params(vol, ("shading_off",), lambda: scene_params.shading_params(wp, None, cam, vol))
    else:
        sp = scene_params.shading_params(wp, opt["shading"], cam, vol)
    misses = False
    if crop is not None:
        # The crop box narrows the clip box: exact cuts in both kernels at no per-sample cost
        lo = np.maximum(np.asarray(crop[0]) - vol.origin, 0.0)
        hi = np.minimum(np.asarray(crop[1]) - vol.origin, vol.bounds[1] - vol.bounds[0])
        misses = not np.all(lo <= hi)
        if not misses:
            vp.box_lo, vp.box_hi = (wp.vec3(*(float(v) for v in b)) for b in (lo, hi))
    if misses:
        clip = _clip_nothing(wp, device)
    elif not opt.get("clip_planes"):
        clip = _no_clip(wp, device)
    else:
        clip = scene_params.clip_params(wp, opt.get("clip_planes"), None, vol.origin, device)

    rp = RayParams()
    rp.model = _models.code(model)
    rp.interpolation = interpolation_code(vol, opt["interpolation"])
    rp.classification = constants.CLASSIFICATIONS[cls]
    rp.compositing = constants.COMPOSITINGS[opt["compositing"]]
    rp.gradient = scheme
    rp.step = float(opt["step"])
    rp.termination = _options.kernel_termination(opt["early_termination"])
    rp.iso_value = 0.0 if opt["level"] is None else float(opt["level"])
    light = opt["light_direction"]
    if model == "scattering" and light is None:
        light = default_light_direction(cam)
        opt["light_direction"] = tuple(float(v) for v in light)
    rp.light = wp.vec3(*(float(v) for v in (light if light is not None else (0.0, 0.0, 1.0))))
    rp.ambient = float(opt["ambient"])
    rp.shadow_step = float(opt["shadow_step"] or opt["step"])
    rp.segment_range = int(brick is not None)
    rp.attenuation = float(opt["attenuation"])
    rp.gamma = float(opt["gamma"])
    if model == "attenuated_mip" and opt["attenuation"] == 0.0:
        rp.model = _models.code("mip")  # exactly MIP (and its skipping): v = s_n, mapped back is s
    mesh, geometry_info = _geometry(opt.get("geometry"), cam)
    rp.geometry = int(mesh is not None)
    if mesh is None:
        t_stop = _no_t_stop(wp, device)
    else:
        t_stop = wp.array(np.ascontiguousarray(mesh.depth.reshape(-1), dtype=np.float32), dtype=float, device=device)
    rp.clip = clip
    rp.jitter = int(opt.get("jitter") is not None)
    rp.seed = int(opt.get("jitter") or 0)
    if brick is None:
        seg_range = _no_segment_range(wp, device)
        rows = (0, cam.height)
    else:
        seg_range = wp.array(np.ascontiguousarray(brick.seg_range, dtype=np.int32), dtype=wp.vec2i, device=device)
        rows = (int(brick.rows[0]), int(brick.rows[1]))

    # Launch pixel tiles on every core
    n = cam.width * cam.height
    first, count = rows[0] * cam.width, (rows[1] - rows[0]) * cam.width
    rgba = wp.empty(n, dtype=wp.vec4, device=device)
    scalar = wp.empty(n, dtype=float, device=device)
    depth = wp.empty(n, dtype=float, device=device)
    samples = wp.empty(n, dtype=int, device=device)
    t_kernel = time.perf_counter()
    march, per = None, 1  # the composite kernel's way through the macro cells; rays per kernel thread
    n_gradients = 0 if gradients is None else int(gradients.shape[0])
    route = _route.kernel_route(opt, brick, vol, cam, graded,
                                _route.packed(rp.gradient, rp.interpolation, n_gradients, vol))
    if route == "composite":
        kernel = _composite_module.raycast_composite_kernel
        lookup = cell_lookup(vol, float(opt["step"]), int(opt["macrocell_size"]))
        march = ("lookup" if lookup else "walk") if mode == constants.SKIP_EMPTY_FLAGS else "none"
        # Bands interleaved over the tiles where several threads share them (balance); on one thread in
        # order (each band finds much of what it reads in the caches from the band before)
        pixels = pixel_order(wp, cam.width, rows, device,
                             _tile_size(cam, threads) if device == "cpu" and threads > 1 else None)
        per = _composite_module.rays_per_thread(device)  # one argument copy per thread, for `per` rays
        bounds = wp.vec4i(*_ray_bounds.pixel_rectangle(cp, vp.box_lo, vp.box_hi))  # rays beyond it miss

        def distance_map():  # empty cubes crossed in one jump
            return (_empty_distance.distance_array(wp, mc, device) if march != "none"
                    else _empty_distance.no_distance(wp, device))

        def span_ranges():  # per 4 x 4 tile the t range of the non-empty cells
            if march != "none" and TILE_SPANS:
                return _ray_bounds.tile_spans(wp, _composite_module.ray_span_tiles_kernel, cp, vp, mc,
                                              rp.step if rp.jitter else 0.0, crop is None and rp.clip.count == 0,
                                              device)
            return _ray_bounds.no_spans(wp, device), 0

        # A new flags array's distance map (serial numpy) is built beside the spans on a second thread
        side_by_side = device == "cpu" and march != "none" and not _empty_distance.is_cached(mc)
        dist, (spans, span_width) = _parallel.run_together((distance_map, span_ranges), threads if side_by_side else 1)
        inputs = lambda off: [cp, vp, tfp, st, mc, rp, off, pixels, lookup, vp.field_flat, st.cells, dist,
                              _empty_distance.JUMP_RADIUS, per, count, bounds, int(_composite_module.INTERIOR_PATH),
                              spans, span_width, rgba, samples]
    elif route in ("packed", "shaded"):
        module = _packed_kernel_module if route == "packed" else _shaded_kernel_module
        per = module.RAYS_PER_THREAD if device == "cpu" else 1  # one argument copy for `per` rays
        if route == "packed":  # every sample reads the gradient volume: the default render's module
            kernel = _packed_kernel_module.raycast_shaded_packed_kernel
            inputs = lambda off: [cp, vp, tfp, st, mc, sp, rp, off, rows[0], rows[1] - rows[0], RAY_BLOCK, per,
                                  count, vp.gradients, st.cells, rgba, samples]
        else:  # gradients evaluated directly
            kernel = _shaded_kernel_module.raycast_shaded_kernel
            inputs = lambda off: [cp, vp, tfp, st, mc, sp, rp, off, rows[0], rows[1] - rows[0], RAY_BLOCK, per,
                                  count, rgba, samples]
    else:
        kernel = _kernel_module.raycast_kernel
        pre = pre if pre is not None else scene_params.dummy_preint_params(wp, device)
        inputs = lambda off: [cp, vp, tfp, st, pre, mc, sp, rp, seg_range, t_stop, off, rows[0], rows[1] - rows[0],
                              RAY_BLOCK, rgba, scalar, depth, samples]
    grid = -(-count // per)
    grid = (grid, 1) if route == "packed" else grid  # raycast_shaded_packed_kernel's 2-D launch: one compiled copy
    tiles = _parallel.launch_tiles(wp, kernel, grid, inputs, device=device, threads=threads,
                                   tile=max(1, _tile_size(cam, threads) // per),  # tiles of whole bands
                                   tail=TAIL_PIECES)
    wp.synchronize_device(device)
    kernel_seconds = time.perf_counter() - t_kernel

    shape = (rows[1] - rows[0], cam.width)
    band = slice(first, first + count)
    out_rgba = rgba.numpy()[band].reshape(shape + (4,))
    if mesh is not None:
        # The mesh behind the volume in front of it: C = C_front + T_front C_mesh (premultiplied)
        front = out_rgba
        out_rgba = front + (1.0 - front[..., 3:4]) * np.asarray(mesh.rgba, dtype=np.float32)
    band_samples = samples.numpy()[band]  # one device-to-host copy (on CUDA) for every use below
    total_samples = int(band_samples.sum(dtype=np.int64))  # exact; no 2 MiB int64 copy to fault in
    info = {
        "method": "raycast",
        "model": model,
        "options": {k: _validate.plain(v) for k, v in opt.items() if k != "geometry"},
        "seconds": time.perf_counter() - t_start,
        "kernel_seconds": kernel_seconds,
        "samples": total_samples,
        "samples_per_second": total_samples / kernel_seconds if kernel_seconds > 0 else float("nan"),
        "threads": threads if device == "cpu" else 1,
        "tiles": tiles,
        "device": device,
        "kernel": kernel.key,
        "empty_cell_fraction": empty_fraction,
        "cell_march": march,
        "tf_table": table_info,
    }
    info["options"]["geometry"] = None if mesh is None else geometry_info["given"]
    if mesh is not None:
        info["geometry"] = geometry_info
    if opt.get("jitter") is not None:
        info["jitter_seed"] = int(opt["jitter"])
    if opt.get("trace"):
        info["samples_per_pixel"] = band_samples.reshape(shape).copy()
    if opt["early_termination"] is not None:
        info["early_termination_alpha_bound"] = 1.0 - float(opt["early_termination"])
    info.update(gradient_info)
    if opt["shading"] is not None:
        info.update(_highlight_info(opt["shading"], model, int(band_samples.max(initial=0))))
    img = Image(
        out_rgba,
        scalar=scalar.numpy()[band].reshape(shape) if model in _models.projections() + ("additive",) else None,
        depth=depth.numpy()[band].reshape(shape) if model == "isosurface" else None,
        info=info,
    )
    if opt.get("requires_grad"):
        img._backward = _adjoint.Backward(vol, tf, cam, opt, rp, RAY_BLOCK, img.rgba.copy())
    return img


def jitter_offsets(seed, height, width):
    """The per-pixel jitter fractions ``u`` of ``jitter=seed``: ray ``(row, col)`` puts its segment
    boundaries at ``(j + u[row, col]) step``.

    Parameters
    ----------
    seed : int
        The seed, ``>= 0``.
    height, width : int
        The image size.

    Returns
    -------
    ndarray, shape (height, width), float32
        Fractions in ``[0, 1)`` (a PCG hash of ``(seed, row, col)``, ``kernels.geometry.pixel_jitter``).
    """
    seed = _validate.integer("seed", seed, low=0, high=2**31 - 1)
    height = _validate.integer("height", height, low=1)
    width = _validate.integer("width", width, low=1)
    wp = _device.warp()
    out = wp.empty(height * width, dtype=float, device="cpu")
    _device.load_module(_kernel_module.jitter_offsets_kernel.module, "cpu")
    wp.launch(_kernel_module.jitter_offsets_kernel, dim=height * width, inputs=[seed, width, out], device="cpu")
    return out.numpy().reshape(height, width)


#: ``raycast_composite_kernel`` casts no ray in a 4 x 4 tile whose rays meet no non-empty cell (walking:
#: no crossing) and starts (looking up) and ends the other rays at their tile's ``t`` range
#: (``ray_bounds.tile_spans``; the same image and samples; tests switch it off to compare).
TILE_SPANS = True

#: ``raycast_composite_kernel`` looks each segment's macro cell up, instead of walking the cells,
#: for steps over this fraction of a cell edge (in the smallest spacing): 0 since session 17, every
#: step looks up (the walk was 1/8 of a cell and finer; tests move it to walk).
COARSE_STEP_CELLS = 0.0


def cell_lookup(vol, step, macrocell_size):
    """Whether the composite kernel looks the cells up (1) or walks them (0); the image is the same.

    Walking costs a comparison per segment and a data-dependent crossing loop per face; a lookup a
    multiply per axis. Measured on the bench scene (128^3 to 256^2, threads=1, thread CPU time, min
    of 10 to 15 interleaved, a loaded machine): the lookup is 6 % faster at 2 voxels and 7 to 14 %
    at 4; at 0.25 to 1 voxel it is no faster (0 to 5 % slower), so those steps walked. Session 17
    measured again, after the tile spans (which start only a looking-up ray at its tile's ``t_lo``),
    the lanes' four flags and the pipelined lookup loop: looking up is faster at every step
    (``COARSE_STEP_CELLS`` 0): single thread, in one process, lookup / walk per-round medians 0.88
    at 1 voxel and 0.90 at 0.5 (256^3 -> 512^2), 0.88 and 0.89 (128^3 -> 256^2), 0.99 at 0.25 voxel;
    ``docs/conventions.md``, "Session 17 (ray17)". The image is the same bit for bit either way
    (``info["samples"]`` may differ by midpoints within a rounding error of a face).

    Parameters
    ----------
    vol : Volume
        The volume (its smallest spacing).
    step : float
        The step, world units.
    macrocell_size : int
        Voxels per macro-cell edge.
    """
    return int(step > COARSE_STEP_CELLS * macrocell_size * float(np.min(vol.spacing)))


def _geometry(geometry, cam):
    """``(mesh Image or None, info)``: ``geometry`` drawn by ``render_mesh`` (or taken as rendered)."""
    if geometry is None:
        return None, None
    if isinstance(geometry, Image):
        mesh, given, seconds = geometry, "image", 0.0
    else:
        from ..indirect.mesh_render import render_mesh

        t0 = time.perf_counter()
        mesh = render_mesh(geometry, cam)
        given, seconds = f"PolyData({geometry.n_points} points, {geometry.n_cells} cells)", time.perf_counter() - t0
    covered = int(np.isfinite(mesh.depth).sum())
    return mesh, {"given": given, "mesh_seconds": seconds, "pixels_covered": covered}


_STAND_INS = {}


def _stand_in(name, device, build):
    """``build()`` once per ``name`` and device: a read-only stand-in for an input the frame lacks."""
    key = (name, device)
    if key not in _STAND_INS:
        _STAND_INS[key] = build()
    return _STAND_INS[key]


def _no_t_stop(wp, device):
    """The 1-element stand-in for ``t_stop`` when no geometry is given (cached per device)."""
    return _stand_in("t_stop", device, lambda: wp.full(1, float("inf"), dtype=float, device=device))


def _no_clip(wp, device):
    """``ClipParams`` without planes (cached per device: no plane and no crop box, so no frame; read only)."""
    return _stand_in("clip", device, lambda: scene_params.clip_params(wp, None, None, (0.0, 0.0, 0.0), device))


def _clip_nothing(wp, device):
    """``ClipParams`` with one plane that no point is on the kept side of (a crop box off the volume)."""
    clip = scene_params.clip_params(wp, None, None, (0.0, 0.0, 0.0), device)
    clip.count = 1
    clip.planes = wp.array(np.array([[1.0, 0.0, 0.0, -1.0e30]], dtype=np.float32), dtype=wp.vec4, device=device)
    return clip


def _no_segment_range(wp, device):
    """The 1-element stand-in for ``seg_range`` when no brick is rendered (cached per device)."""
    return _stand_in("segment_range", device, lambda: wp.zeros(1, dtype=wp.vec2i, device=device))


#: Rays are cast in squares of this many pixels a side (``geometry.pixel_in_blocks``).
RAY_BLOCK = 8


_PIXEL_ORDER = {}


def pixel_order(wp, width, rows, device, tile=None):
    """The visiting order of ``raycast_composite_kernel``, ``row * 65536 + col`` per ray (``pixel_in_blocks``
    squares of :data:`RAY_BLOCK`; per ray, its divisions took half the ray set-up), built once per width, rows,
    block, tiles and device (the last four kept). With ``tile`` (rays per tile, whole bands of ``RAY_BLOCK``
    rows) tile ``t`` of ``T`` casts bands ``t, t + T, ...``: tiles cost about the same, threads end together.
    The composite kernel passes ``tile`` only for two threads or more: on one thread the bands go in
    order, and a band reads much of its field from the caches where the band before it left it (the
    two threads of an interleaved frame cast neighbouring bands at the same time, so they share the
    lines the same way). Session 15, one thread, 256^3 -> 512^2: bands in order take 0.92-0.94 the CPU
    time at step 4 voxels, 0.955-0.97 at step 1 (``docs/conventions.md``, "Empty space").

    Parameters
    ----------
    wp : module
        The ``warp`` module.
    width : int
        The image width (at most :data:`PIXEL_ORDER_MAX`).
    rows : tuple of int
        The rows ``[r0, r1)`` cast.
    device : str
        The Warp device.
    tile : int, optional
        Rays per tile (a multiple of ``RAY_BLOCK * width``); default: bands in order.
    """
    band = int(RAY_BLOCK) * int(width)
    count = (int(rows[1]) - int(rows[0])) * int(width)
    tiles = 1 if tile is None or tile % band != 0 else -(-count // int(tile))
    key = (device, int(width), int(rows[0]), int(rows[1]), int(RAY_BLOCK), tiles)
    order = _PIXEL_ORDER.get(key)
    if order is None:
        order = wp.empty(count, dtype=int, device=device)
        _device.load_module(_composite_module.pixel_order_kernel.module, device)  # a shipped object, if one matches
        wp.launch(_composite_module.pixel_order_kernel, dim=count, inputs=[key[2], key[3] - key[2], key[1], key[4],
                                                                          order], device=device)
        if tiles > 1:
            bands = np.split(order.numpy(), np.arange(band, count, band))  # the last one may be shorter
            order = wp.array(np.concatenate([bands[b] for t in range(tiles) for b in range(t, len(bands), tiles)]),
                             dtype=int, device=device)
        while len(_PIXEL_ORDER) >= 4:
            _PIXEL_ORDER.pop(next(iter(_PIXEL_ORDER)))
        _PIXEL_ORDER[key] = order
    return order


#: With two threads or more the last round of tiles is launched in this many pieces each
#: (``_parallel.launch_tiles``' ``tail``; whole bands of ``RAY_BLOCK`` rows at 512^2), so the threads
#: end a frame closer together; the same rays, so the same image.
TAIL_PIECES = 4


def _tile_size(cam, threads):
    """Rays per tile: whole bands of ``RAY_BLOCK`` rows, about 8 tiles per thread for load balance."""
    bands = max(1, cam.height // max(1, 8 * threads * RAY_BLOCK))
    return bands * RAY_BLOCK * cam.width


register_method(MethodSpec(
    "raycast", render_raycast, MODELS, OPTIONS, resolve=resolve_options,
    bytes_per_voxel=1,  # the macro-cell grid
    sweep={"step_voxels": (2.0, 1.0, 0.5, 0.25, 0.125), "image_scale": (1.0, 0.5, 0.25),
           "classification": ("post", "pre", "preintegrated"), "interpolation": ("trilinear", "nearest"),
           "early_termination": (0.99, None), "jitter": (None, 0)},  # jitter: error (rings -> noise), per-ray cost
    sweep_quick={"step_voxels": (2.0, 1.0, 0.5), "image_scale": (1.0, 0.5),
                 "classification": ("post", "preintegrated"), "interpolation": ("trilinear", "nearest"),
                 "early_termination": (0.99,)},
    cost=12.0,  # ns per sample and thread, post-classified (auto_calibration.json refines it)
    auto=[{"step_voxels": h} for h in (2.0, 1.0, 0.5, 0.25, 0.125)]
         + [{"step_voxels": h, "classification": "preintegrated"} for h in (2.0, 1.0, 0.5)],
    variants={"raycast": {"early_termination": None}},
    render_brick=render_brick, brick_models=BRICK_MODELS,
    preclassification="premultiplied colour c*alpha and opacity, interpolated (classified voxels, then "
                      "trilinear)",
    doc="image-order ray casting of every optical model"))
