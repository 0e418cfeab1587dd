r"""Beyond one machine: sort-last rendering of bricked volumes and time series on Dask.

``render_distributed`` renders a chunked volume (a dask array or a zarr array on disk, possibly far
larger than one worker's memory) brick by brick on a Dask cluster and composites the partial
images; ``render_series`` renders a 4-D time series frame-parallel and writes a PNG sequence or an
MP4.

Sort-last compositing (Molnar, Cox, Ellsworth & Fuchs 1994)
-----------------------------------------------------------
Every brick (one dask chunk plus a one-voxel ghost layer on its upper faces from
``dask.array.overlap``) is ray-cast on a worker into a partial premultiplied image ``(C_b, A_b)``
of *its own* ray segments. Segments are those of
the single-machine integrator (``docs/integrator.md``): boundaries ``b_j = j h`` along the ray from
the eye, clipped to the box ``[t_in, t_out]`` of the *whole* volume, midpoint samples. Segment ``j``
belongs to the brick whose owned (non-ghost) region holds its midpoint

.. math:: m_j = \tfrac12\,(\max(j h, t_{in}) + \min((j + 1) h, t_{out})),

decided per axis against the brick faces ``x_a = s_k\,\Delta_a`` (half-open, the same float64 face
value for both neighbours, the outer faces of the grid moved to infinity), so every segment belongs
to exactly one brick. A brick owns the voxel-index interval ``[s_k, s_{k+1})``; its trilinear cells
reach up to voxel ``s_{k+1}``, which the ghost layer supplies, and never below ``s_k`` (a float32
sample a rounding error below it is clamped onto the face), so interpolation is seamless. The
per-pixel index range ``[j_lo, j_hi)`` is computed here in float64 and handed to the ray-casting
kernel, which otherwise runs unchanged (``raycast.Brick``). Along a ray the bricks it meets are visited with every
chunk index monotone (``k_a`` grows where ``d_a > 0`` and falls where ``d_a < 0``), so sorting bricks
by ``sum_a sign(d_a) k_a`` is a valid front-to-back visibility order for all pixels whose direction
lies in one octant (one order for orthographic views, at most eight for perspective). The partials
are then folded with "over" (Porter & Duff 1984), exact by associativity,

.. math:: C = C_1 + (1 - A_1)\,(C_2 + (1 - A_2)\,(C_3 + \dots)), \qquad
          1 - A = \prod_b (1 - A_b),

and MIP / MinIP fold the brick scalars with max / min (empty bricks give NaN) and classify the
result afterwards. The composite equals a single-machine ``wv.render`` up to float32 rounding.

Early ray termination cannot act across bricks (a worker does not know what lies in front of its
brick), so bricks are rendered with ``early_termination=None``: compare with a single render with
the same option. Transparent macro cells are still skipped inside each brick.

Failures are Dask's business: a brick that raises is retried (``retries``), and a worker that dies
is replaced by its nanny while the scheduler reruns its tasks elsewhere.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from .. import _validate
from ..renderers import registry as _methods
from .. import models as _models
from ..scene.camera import Camera
from ..scene.color import DEFAULT_COLOR_SPACE, check_color_space, linear_transfer_function
from ..scene.image import Image
from ..scene.transfer import TransferFunction

__all__ = ["render_distributed", "render_series", "supported_methods"]


def supported_methods():
    """The registered methods ``render_distributed`` can split into bricks (their spec has ``render_brick``)."""
    return [spec.name for spec in _methods.specs() if spec.distributable]
#: Options ``render_distributed`` passes to every brick.
OPTIONS = ("model", "step", "interpolation", "classification", "compositing", "early_termination",
           "empty_space_skipping", "macrocell_size", "threads", "device")
_PARALLEL = 1.0e-30  # |d_a| below this: the ray is parallel to the faces of axis a (as ray_box)
_VIDEO_SUFFIXES = (".mp4", ".mov", ".mkv", ".avi", ".webm")


# --- input ---------------------------------------------------------------------------------------
def _as_dask(source):
    """``(dask array (nz, ny, nx), attrs)`` for a dask array, a zarr array or a zarr store path."""
    import dask.array as da

    attrs = {}
    if isinstance(source, (str, os.PathLike)):
        import zarr

        path = Path(source)
        if not path.exists():
            raise ValueError(f"source {str(source)!r}: no zarr store at this path")
        source = zarr.open(str(path), mode="r")
        if not isinstance(source, zarr.Array):
            names = sorted(getattr(source, "array_keys", lambda: [])())
            raise ValueError(f"source {str(path)!r} is a zarr group; pass the path of one of its arrays "
                             f"(arrays: {', '.join(names) or 'none'})")
    if _is_zarr_array(source):
        attrs = dict(source.attrs)
        source = da.from_zarr(source)
    if not isinstance(source, da.Array):
        kind = type(source).__module__.split(".")[0] + "." + type(source).__name__
        raise TypeError(f"source must be a chunked dask array (nz, ny, nx), a zarr array or a zarr store "
                        f"path, got {kind}; wrap an in-memory array with dask.array.from_array(data, "
                        f"chunks=...) to choose the bricks, or render it on one machine with wv.render")
    if source.ndim != 3:
        raise ValueError(f"source must be 3-D with shape (nz, ny, nx), got shape {source.shape}")
    if any(math.isnan(n) for n in source.shape):
        raise ValueError("source has unknown chunk sizes; call source.compute_chunk_sizes() first")
    if min(source.shape) < 2:
        raise ValueError(f"source needs at least 2 samples along every axis, got shape {source.shape}")
    dtype = np.dtype(source.dtype)
    if not (np.issubdtype(dtype, np.number) or dtype == np.bool_) or np.issubdtype(dtype, np.complexfloating):
        raise TypeError(f"source must be real-valued, got dtype {dtype}")
    return source, attrs


def _is_zarr_array(obj):
    try:
        import zarr
    except ImportError:  # pragma: no cover - zarr is a dependency
        return False
    return isinstance(obj, zarr.Array)


def _geometry(spacing, origin, attrs):
    spacing = attrs.get("spacing", (1.0, 1.0, 1.0)) if spacing is None else spacing
    origin = attrs.get("origin", (0.0, 0.0, 0.0)) if origin is None else origin
    return _validate.vector3("spacing", spacing, positive=True), _validate.vector3("origin", origin)


def _check_method(method):
    """The spec of ``method``; ``ValueError`` unless it can be bricked (``MethodSpec.render_brick``)."""
    spec = _methods.get(method)
    if not spec.distributable:
        raise ValueError(f"render_distributed supports method(s) {', '.join(supported_methods())}, got {method!r} "
                         "(the other methods composite whole slices, which bricks cannot split)")
    return spec


def _resolve_options(spec, options, spacing, diagonal):
    """Check the brick options on the client; every brick gets the same resolved values."""
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise TypeError(f"render_distributed got unknown option(s) {', '.join(map(repr, unknown))}; "
                        f"valid: {', '.join(sorted(OPTIONS))}")
    opt = dict(options)
    model = opt.get("model", "emission_absorption")
    if not isinstance(model, str):
        raise TypeError(f"model must be a string, one of {list(spec.brick_models)}, got {type(model).__name__}")
    if model not in spec.brick_models:
        raise ValueError(f"render_distributed composites models {', '.join(spec.brick_models)}, got model "
                         f"{model!r}")
    opt["model"] = model
    cls = _validate.choice("classification", opt.get("classification", "post"), ("post", "pre", "preintegrated"))
    if cls == "preintegrated":
        raise ValueError("classification 'preintegrated' is not available in render_distributed (a segment's "
                         "table domain would differ per brick); valid: post, pre")
    if cls != "post" and model in _models.projections():
        raise ValueError(f"classification {cls!r} is not available for model {model!r}; valid: post")
    opt["classification"] = cls
    opt["interpolation"] = _validate.choice("interpolation", opt.get("interpolation", "trilinear"),
                                            ("trilinear", "nearest"))
    if "compositing" in opt:
        if model in _models.projections():
            raise ValueError(f"option 'compositing' applies to models emission_absorption, absorption, "
                             f"not to model {model!r}")
        _validate.choice("compositing", opt["compositing"], ("front_to_back", "back_to_front"))
    if opt.get("early_termination") is not None:
        raise ValueError("early_termination must be None in render_distributed: a brick cannot know the "
                         "opacity in front of it, so rays are not terminated early (compare with "
                         "wv.render(..., early_termination=None))")
    opt["early_termination"] = None
    step = opt.get("step")
    if step is None:
        step = 0.5 * float(np.min(spacing))
    step = _validate.real_number("step", step, low=0.0, low_open=True)
    if step < diagonal / 2**22:
        raise ValueError(f"step {step:g} would take more than 2^22 samples across the volume; "
                         f"use step >= {diagonal / 2**22:g}")
    opt["step"] = step
    if "empty_space_skipping" in opt:
        _validate.boolean("empty_space_skipping", opt["empty_space_skipping"])
    if "macrocell_size" in opt:
        _validate.integer("macrocell_size", opt["macrocell_size"], low=2, high=128)
    # One thread per brick task: Dask's workers supply the parallelism
    opt["threads"] = _validate.integer("threads", opt.get("threads", 1), low=1, high=1024)
    device = opt.get("device", "cpu")
    if not isinstance(device, str):
        raise TypeError(f"device must be a string such as 'cpu' or 'cuda:0', got {type(device).__name__}")
    opt["device"] = device  # resolved on the worker, which owns the device
    return opt


def _check_scene(tf, cam):
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tf must be a warpvol.TransferFunction, got {type(tf).__name__}")
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a warpvol.Camera, got {type(cam).__name__}")


def _client(client):
    """The given client, else the one dask is configured to use, else None (dask's local scheduler)."""
    if client is not None:
        return client
    import dask.base

    owner = getattr(dask.base.get_scheduler(), "__self__", None)
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is a dependency
        return None
    return owner if isinstance(owner, Client) else None


# --- segment ownership (float64, host) ---------------------------------------------------------
def _slab(o, d, lo, hi):
    """``(t_enter, t_exit)`` of rays ``o + t d`` through the box ``[lo, hi]`` (as the kernel's ray_box)."""
    t0 = np.full(o.shape[0], -np.inf)
    t1 = np.full(o.shape[0], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for a in range(3):
            par = np.abs(d[:, a]) < _PARALLEL
            ta = (lo[a] - o[:, a]) / d[:, a]
            tb = (hi[a] - o[:, a]) / d[:, a]
            near, far = np.minimum(ta, tb), np.maximum(ta, tb)
            inside = (o[:, a] >= lo[a]) & (o[:, a] <= hi[a])
            t0 = np.where(par, np.where(inside, t0, np.inf), np.maximum(t0, near))
            t1 = np.where(par, np.where(inside, t1, -np.inf), np.minimum(t1, far))
    return t0, t1


def _midpoint(j, t_in, t_out, h):
    """``m_j = (max(j h, t_in) + min((j + 1) h, t_out)) / 2``, non-decreasing in ``j``."""
    jf = j.astype(np.float64)
    return 0.5 * (np.maximum(jf * h, t_in) + np.minimum((jf + 1.0) * h, t_out))


def _first_at_or_after(tc, t_in, t_out, h, lo, hi):
    """Smallest ``j`` in ``[lo, hi)`` with midpoint ``m_j >= tc`` (``hi`` when none).

    Since ``m_j`` is non-decreasing in ``j``, any thresholds give a partition of the indices. The
    guess ``ceil(tc / h - 1/2)`` (exact for full segments) is corrected by a few steps, and any
    ray it leaves wrong is settled by bisection.
    """
    with np.errstate(invalid="ignore"):
        guess = np.ceil(np.clip(tc / h - 0.5, lo - 1.0, hi + 1.0))
    j = np.clip(np.nan_to_num(guess, nan=hi).astype(np.int64), lo, hi)
    for _ in range(3):
        down = (j > lo) & (_midpoint(j - 1, t_in, t_out, h) >= tc)
        up = (j < hi) & (_midpoint(j, t_in, t_out, h) < tc)
        j = j - down + up
    wrong = ((j < hi) & (_midpoint(j, t_in, t_out, h) < tc)) | ((j > lo) & (_midpoint(j - 1, t_in, t_out, h) >= tc))
    if np.any(wrong):
        a, b = lo.copy(), hi.copy()
        while np.any(a < b):
            mid = (a + b) // 2
            ok = _midpoint(mid, t_in, t_out, h) >= tc
            b = np.where(ok, mid, b)
            a = np.where(ok, a, mid + 1)
        j = np.where(wrong, a, j)
    return j


def segment_ranges(origins, directions, extent, step, face_lo, face_hi, margin):
    """Per ray the global segment indices ``[j_lo, j_hi)`` whose midpoints the brick owns.

    Parameters
    ----------
    origins, directions : ndarray, shape (N, 3)
        Rays in the frame of the whole volume (its origin subtracted), float64.
    extent : ndarray, shape (3,)
        ``(n - 1) * spacing`` of the whole volume: rays are clipped to ``[0, extent]``.
    step : float
        Segment length ``h``.
    face_lo, face_hi : ndarray, shape (3,)
        The brick's owned slab per axis, ``-inf`` / ``+inf`` on the outer faces of the grid.
    margin : float
        Rays that miss the owned box grown by this are skipped (their range is empty anyway).

    Returns
    -------
    ndarray, shape (N, 2), int64
        ``[j_lo, j_hi)``; ``j_lo == j_hi`` where the brick owns no segment of the ray.
    """
    n = origins.shape[0]
    out = np.zeros((n, 2), dtype=np.int64)
    t_in, t_out = _slab(origins, directions, np.zeros(3), extent)
    t_in = np.maximum(t_in, 0.0)
    box_lo = np.maximum(face_lo, 0.0) - margin
    box_hi = np.minimum(face_hi, extent) + margin
    b_in, b_out = _slab(origins, directions, box_lo, box_hi)
    sel = np.nonzero((t_out > t_in) & (b_out >= np.maximum(b_in, 0.0)))[0]
    if sel.size == 0:
        return out
    o, d, t_in, t_out = origins[sel], directions[sel], t_in[sel], t_out[sel]
    h = float(step)
    lo = np.floor(t_in / h).astype(np.int64) - 2  # a window of indices around the kernel's own
    hi = np.ceil(t_out / h).astype(np.int64) + 2
    start, end = lo.copy(), hi.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        for a in range(3):
            pos = d[:, a] >= _PARALLEL
            neg = d[:, a] <= -_PARALLEL
            t_lo = (face_lo[a] - o[:, a]) / d[:, a]
            t_hi = (face_hi[a] - o[:, a]) / d[:, a]
            inside = (o[:, a] >= face_lo[a]) & (o[:, a] < face_hi[a])
            enter = np.where(pos, t_lo, np.where(neg, t_hi, np.where(inside, -np.inf, np.inf)))
            leave = np.where(pos, t_hi, np.where(neg, t_lo, np.inf))
            start = np.maximum(start, _first_at_or_after(enter, t_in, t_out, h, lo, hi))
            end = np.minimum(end, _first_at_or_after(leave, t_in, t_out, h, lo, hi))
    keep = end > start
    out[sel[keep], 0] = start[keep]
    out[sel[keep], 1] = end[keep]
    return out


_RAYS = {}


def _rays(cam):
    """``cam.rays()`` flattened to (H*W, 3) float64, cached per camera in this process.

    Every brick and the composite use these same numbers, so their face tests agree.
    """
    key = (tuple(cam.position), tuple(cam.focal_point), tuple(cam.view_up), cam.view_angle,
           cam.parallel_projection, cam.parallel_scale, cam.width, cam.height)
    if key not in _RAYS:
        if len(_RAYS) >= 4:
            _RAYS.pop(next(iter(_RAYS)))
        o, d = cam.rays()
        _RAYS[key] = (o.reshape(-1, 3), d.reshape(-1, 3))
    return _RAYS[key]


def _footprint(cam, lo, hi):
    """Pixel rectangle ``(r0, r1, c0, c1)`` holding the projection of the world box ``[lo, hi]``."""
    corners = np.array([[(lo, hi)[(i >> a) & 1][a] for a in range(3)] for i in range(8)])
    H, W = cam.height, cam.width
    (colrow, depth) = cam.project(corners)
    if not cam.parallel_projection and np.any(depth <= 1e-9 * max(cam.distance, 1.0)):
        return 0, H, 0, W  # the box reaches the eye plane: all pixels may see it
    c0, r0 = np.floor(colrow.min(axis=0)).astype(int) - 1
    c1, r1 = np.ceil(colrow.max(axis=0)).astype(int) + 1
    return max(r0, 0), min(r1, H), max(c0, 0), min(c1, W)


def _visibility_groups(directions):
    """Per ray the octant of its direction, ``bit a`` set where ``d_a < 0`` (parallel counts as +)."""
    neg = directions <= -_PARALLEL
    return (neg[..., 0] * 1 + neg[..., 1] * 2 + neg[..., 2] * 4).astype(np.int32)


# --- tasks (run on the workers) ----------------------------------------------------------------
def _brick_task(block, spec, tf, cam, options):
    """Render one brick; a partial image over the rectangle of pixels where it owns segments."""
    return _render_brick(block, spec, tf, cam, options)


def _render_brick(block, spec, tf, cam, options):
    from ..renderers import raycast
    from ..scene.volume import Volume

    method = _methods.get(spec["method"])
    t0 = time.perf_counter()
    block = np.asarray(block)
    if block.shape != spec["shape"]:
        raise ValueError(f"brick {spec['index']}: got a block of shape {block.shape}, expected {spec['shape']} "
                         "(chunk plus ghost layer)")
    part = {"index": spec["index"], "rgba": None, "scalar": None, "rows": (0, 0), "cols": (0, 0),
            "samples": 0, "seconds": 0.0}
    H, W = cam.height, cam.width
    margin = options["step"] + float(np.max(spec["spacing"]))
    # Only the pixels that can see the owned box (grown by the margin) are tested
    lo = np.maximum(spec["face_lo"], 0.0) - margin
    hi = np.minimum(spec["face_hi"], spec["extent"]) + margin
    r0, r1, c0, c1 = _footprint(cam, spec["frame_origin"] + lo, spec["frame_origin"] + hi)
    if r1 <= r0 or c1 <= c0:
        part["seconds"] = time.perf_counter() - t0
        return part
    pix = (np.arange(r0, r1)[:, None] * W + np.arange(c0, c1)[None, :]).ravel()
    o, d = _rays(cam)
    sub = segment_ranges(o[pix] - spec["frame_origin"], d[pix], spec["extent"], options["step"], spec["face_lo"],
                         spec["face_hi"], margin=margin)
    owned = (sub[:, 1] > sub[:, 0]).reshape(r1 - r0, c1 - c0)
    if not owned.any():
        part["seconds"] = time.perf_counter() - t0
        return part
    ranges = np.zeros((H * W, 2), dtype=np.int32)
    ranges[pix] = sub
    rows = np.nonzero(owned.any(axis=1))[0] + r0
    cols = np.nonzero(owned.any(axis=0))[0] + c0
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    vol = Volume(block, spacing=spec["spacing"], origin=spec["brick_origin"])
    brick = raycast.Brick(spec["frame_origin"], spec["extent"], ranges, (r0, r1))
    img = method.render_brick(vol, tf, cam, method.resolve_options(vol, cam, options), brick)
    part.update(rgba=np.ascontiguousarray(img.rgba[:, c0:c1]), rows=(r0, r1), cols=(c0, c1),
                samples=img.info["samples"], seconds=time.perf_counter() - t0)
    if img.scalar is not None:
        part["scalar"] = np.ascontiguousarray(img.scalar[:, c0:c1])
    return part


def _composite_task(parts, tf, cam, model, device):
    """Fold the partial images: "over" in visibility order, or max / min of the scalars."""
    from .. import _device
    from . import composite_kernel as k
    from ..renderers import scene_params

    wp = _device.warp()
    device = _device.resolve(device)
    _device.load_module(k.over_kernel.module, device)  # the portable target / a shipped object, as renders
    H, W = cam.height, cam.width
    parts = [p for p in parts if p["rgba"] is not None]
    scalar = None
    if model in _models.projections():
        best = wp.full((H, W), float("nan"), dtype=float, device=device)
        for p in parts:
            part = wp.array(p["scalar"], dtype=float, device=device)
            wp.launch(k.fold_kernel, dim=part.shape, inputs=[best, part, _models.code(model), p["rows"][0],
                                                             p["cols"][0]], device=device)
        rgba = wp.empty((H, W), dtype=wp.vec4, device=device)
        wp.launch(k.projection_kernel, dim=(H, W), inputs=[scene_params.tf_params(wp, tf, device), best, rgba],
                  device=device)
        scalar = best.numpy()
    else:
        groups = _visibility_groups(_rays(cam)[1]).reshape(H, W)
        group_arr = wp.array(groups, dtype=int, device=device)
        acc = wp.zeros((H, W), dtype=wp.vec4, device=device)
        for g in np.unique(groups):
            sign = np.array([-1 if g & (1 << a) else 1 for a in range(3)])
            # Front to back for this octant: chunk index (kz, ky, kx) against d's signs (x, y, z)
            order = sorted(parts, key=lambda p: int(np.dot(sign, p["index"][::-1])))
            for p in order:
                (r0, r1), (c0, c1) = p["rows"], p["cols"]
                if not np.any(groups[r0:r1, c0:c1] == g):
                    continue
                part = wp.array(p["rgba"], dtype=wp.vec4, device=device)
                wp.launch(k.over_kernel, dim=part.shape, inputs=[acc, part, group_arr, int(g), r0, c0], device=device)
        rgba = acc
    wp.synchronize_device(device)
    info = {"samples": int(sum(p["samples"] for p in parts)),
            "brick_seconds": float(sum(p["seconds"] for p in parts)),
            "bricks_drawn": len(parts)}
    return rgba.numpy(), scalar, info


# --- public API -------------------------------------------------------------------------------
def render_distributed(source, tf, cam, spacing=None, origin=None, client=None, method="raycast", *,
                       retries=2, color_space=DEFAULT_COLOR_SPACE, **options):
    r"""Render a bricked volume on a Dask cluster, sort-last (one partial image per brick).

    Parameters
    ----------
    source : dask.array.Array, zarr.Array, str or os.PathLike
        The field, shape ``(nz, ny, nx)``; its chunks are the bricks (a zarr array or store path is
        read with ``dask.array.from_zarr``, one brick per zarr chunk). In-memory numpy arrays are
        rejected: wrap them with ``dask.array.from_array(data, chunks=...)``.
    tf : TransferFunction
    cam : Camera
    spacing, origin : sequence of 3 float, optional
        World ``(dx, dy, dz)`` and ``(ox, oy, oz)``. Default: the zarr attributes ``"spacing"`` /
        ``"origin"`` when present, else ``(1, 1, 1)`` and ``(0, 0, 0)``.
    client : distributed.Client, optional
        Default: the client dask is configured to use (the last one created), else dask's local
        scheduler (threads).
    method : str
        ``"raycast"`` (the only method whose rays can be cut at brick faces).
    retries : int
        Automatic retries of a failing task (Dask's ``retries``); a dead worker's tasks are rerun
        by the scheduler anyway.
    color_space : {"display", "linear"}
        As for ``wv.render``: ``"linear"`` decodes the TF colours and composites in linear light.
    **options
        ``model`` (``emission_absorption``, ``absorption``, ``mip``, ``minip``), ``step``,
        ``interpolation``, ``classification`` (``post``, ``pre``), ``compositing``,
        ``early_termination`` (must be ``None``: see Notes), ``empty_space_skipping``,
        ``macrocell_size``, ``threads`` (per brick task, default 1), ``device`` (``"cpu"`` or a CUDA
        device of the workers).

    Returns
    -------
    Image
        As ``wv.render(Volume(source, spacing, origin), tf, cam, method="raycast",
        early_termination=None, **options)`` up to float32 rounding; ``info["distributed"]``
        reports the bricks, workers and times.

    Notes
    -----
    Segment ``j`` of a ray (``docs/integrator.md``) is integrated by the brick owning its midpoint;
    partials ``(C_b, A_b)`` are composited front to back with "over" (Porter & Duff 1984),
    ``C \leftarrow C + (1 - A) C_b``, ``A \leftarrow A + (1 - A) A_b``, in a visibility order of the
    brick grid valid for every pixel of a direction octant (sort-last, Molnar et al. 1994). MIP /
    MinIP fold the brick scalars and classify afterwards. Rays are not terminated early, since a
    brick does not know what lies in front of it. With ``interpolation="nearest"``, a sample lying
    exactly halfway between two voxels may round to the other one than in a single render.
    """
    import dask
    import dask.array as da

    t_start = time.perf_counter()
    _check_scene(tf, cam)
    method_spec = _check_method(method)
    retries = _validate.integer("retries", retries, low=0, high=100)
    space = check_color_space(color_space)
    if space == "linear":  # as wv.render: the bricks composite decoded colours
        tf = linear_transfer_function(tf)
    arr, attrs = _as_dask(source)
    spacing, origin = _geometry(spacing, origin, attrs)
    dims = np.array(arr.shape[::-1], dtype=np.float64)  # (nx, ny, nz)
    # The box of voxel centres exactly as Volume.bounds computes it, relative to the origin
    extent = (origin + (dims - 1.0) * spacing) - origin
    opt = _resolve_options(method_spec, options, spacing, float(np.linalg.norm(extent)))

    # A last chunk one voxel thick gets no ghost layer: merge it into its neighbour
    merged = tuple(c[:-2] + (c[-2] + 1,) if len(c) > 1 and c[-1] == 1 else c for c in arr.chunks)
    if merged != arr.chunks:
        arr = arr.rechunk(merged)
    # Bricks: the dask chunks, each with a one-voxel ghost layer on its upper faces inside the volume
    ghosted = da.overlap.overlap(arr, depth={0: (0, 1), 1: (0, 1), 2: (0, 1)},
                                 boundary={0: "none", 1: "none", 2: "none"})
    blocks = ghosted.to_delayed()
    starts = [np.concatenate([[0], np.cumsum(c)]) for c in arr.chunks]  # array axes (z, y, x)
    parts = []
    for index in np.ndindex(*arr.numblocks):
        face_lo, face_hi, lo_ix, shape = np.empty(3), np.empty(3), np.empty(3), []
        for ax in range(3):  # array axis: z, y, x
            a = 2 - ax  # world axis: x, y, z
            k, s = index[ax], starts[ax]
            last = k == len(s) - 2
            face_lo[a] = -np.inf if k == 0 else s[k] * spacing[a]
            face_hi[a] = np.inf if last else s[k + 1] * spacing[a]
            lo_ix[a] = s[k]
            shape.append(int(s[k + 1] - s[k]) + int(not last))
        spec = {"method": method, "index": tuple(int(i) for i in index), "shape": tuple(shape), "spacing": spacing,
                "brick_origin": origin + lo_ix * spacing, "frame_origin": origin, "extent": extent,
                "face_lo": face_lo, "face_hi": face_hi}
        parts.append(dask.delayed(_brick_task, pure=False)(blocks[index], spec, tf, cam, opt))
    final = dask.delayed(_composite_task, pure=False)(parts, tf, cam, opt["model"], opt["device"])

    client = _client(client)
    if client is not None:
        rgba, scalar, info = client.compute(final, retries=retries).result()
        workers = len(client.scheduler_info().get("workers", {}))
    else:
        rgba, scalar, info = dask.compute(final)[0]  # dask's configured local scheduler (threads by default)
        workers = 0
    seconds = time.perf_counter() - t_start
    info = {
        "method": method,
        "model": opt["model"],
        "options": dict(opt),
        "seconds": seconds,
        "samples": info["samples"],
        "device": opt["device"],
        "color_space": space,
        "distributed": {"bricks": len(parts), "bricks_drawn": info["bricks_drawn"],
                        "grid": tuple(int(n) for n in arr.numblocks), "chunks": arr.chunks,
                        "workers": workers, "brick_seconds": info["brick_seconds"], "retries": retries},
    }
    return Image(rgba, scalar=scalar, info=info)


def _render_frame(data, index, tf, cam, spacing, origin, method, options):
    from ..rendering import render
    from ..scene.volume import Volume

    img = render(Volume(np.asarray(data), spacing=spacing, origin=origin), tf, cam, method=method, **options)
    img.info["frame"] = index
    return img


def render_series(frames, tf, cam, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), client=None,
                  method="raycast", output=None, *, fps=10, background=(1.0, 1.0, 1.0), progress=True,
                  retries=2, **options):
    """Render a time series frame-parallel on a Dask cluster; optionally write PNGs or a video.

    Parameters
    ----------
    frames : ndarray or dask.array.Array, shape (t, nz, ny, nx)
        One volume per time step (a dask array is read frame by frame on the workers).
    tf, cam, spacing, origin, method, **options
        As for ``wv.render`` (any method and option), the same for every frame.
    client : distributed.Client, optional
        Default: the client dask is configured to use; without one the frames are rendered here in
        order.
    output : str or os.PathLike, optional
        ``"movie.mp4"`` (also ``.mov .mkv .avi .webm``): an H.264 video at ``fps`` through
        imageio-ffmpeg (an odd width or height is padded by one repeated pixel row / column);
        any other path: a folder receiving ``frame_00000.png ...``. ``None``: write nothing.
    fps : float
        Frames per second of the video.
    background : sequence of 3 float
        Display RGB the frames are composited over when written (``Image.to_uint8``).
    progress : bool
        Show a tqdm progress bar.
    retries : int
        Automatic retries of a failing frame task (Dask's ``retries``).

    Returns
    -------
    list of Image
        In frame order; ``img.info["frame"]`` is the time index.
    """
    from tqdm.auto import tqdm

    from ..rendering import methods

    _check_scene(tf, cam)
    if not isinstance(method, str) or method not in methods():
        raise ValueError(f"unknown method {method!r}; valid: {', '.join(methods())}")
    spacing = _validate.vector3("spacing", spacing, positive=True)
    origin = _validate.vector3("origin", origin)
    retries = _validate.integer("retries", retries, low=0, high=100)
    fps = _validate.real_number("fps", fps, low=0.0, low_open=True)
    shape = getattr(frames, "shape", None)
    if shape is None or not hasattr(frames, "ndim"):
        raise TypeError(f"frames must be a numpy or dask array of shape (t, nz, ny, nx), got {type(frames).__name__}")
    if frames.ndim != 4 or shape[0] < 1:
        raise ValueError(f"frames must have shape (t, nz, ny, nx) with t >= 1, got shape {tuple(shape)}")
    output = _output_kind(output)
    n = int(shape[0])
    client = _client(client)
    images = [None] * n
    with tqdm(total=n, desc="frames", unit="frame", disable=not progress) as bar:
        if client is None:
            for i in range(n):
                images[i] = _render_frame(frames[i], i, tf, cam, spacing, origin, method, options)
                bar.update(1)
        else:
            import dask
            from distributed import as_completed

            tasks = [dask.delayed(_render_frame, pure=False)(frames[i], i, tf, cam, spacing, origin, method, options)
                     for i in range(n)]
            futures = client.compute(tasks, retries=retries)
            for future in as_completed(futures):
                img = future.result()
                images[img.info["frame"]] = img
                bar.update(1)
    if output is not None:
        _write(images, output, fps, background)
    return images


def _output_kind(output):
    if output is None:
        return None
    if not isinstance(output, (str, os.PathLike)):
        raise TypeError(f"output must be None, a folder path or a video path such as 'movie.mp4', "
                        f"got {type(output).__name__}")
    path = Path(output)
    if path.suffix.lower() in _VIDEO_SUFFIXES:
        return ("video", path)
    if path.suffix and not path.is_dir():
        raise ValueError(f"output {str(output)!r}: use a folder for PNG frames or a video file ending in "
                         f"{', '.join(_VIDEO_SUFFIXES)}")
    return ("png", path)


def _write(images, output, fps, background):
    import imageio.v2 as imageio

    kind, path = output
    frames = [img.to_uint8(background=background) for img in images]
    if kind == "png":
        path.mkdir(parents=True, exist_ok=True)
        for i, frame in enumerate(frames):
            imageio.imwrite(path / f"frame_{i:05d}.png", frame)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=2, pixelformat="yuv420p") as writer:
        for frame in frames:
            # yuv420p needs even sizes: repeat the last row / column rather than resample
            writer.append_data(np.pad(frame, ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0)), mode="edge"))
