"""Differentiable ray casting: ``wv.render(..., method="raycast", requires_grad=True)`` and ``img.backward``.

``g = img.backward(weights)`` with ``weights = dL/d img.rgba`` (``(H, W, 4)``) returns the exact
gradient of ``L = sum(weights * img.rgba)`` (the image the forward pass made) with respect to

- ``g.tf`` ``(n_points, 4)``: each TF control point's ``(r, g, b, a)``;
- ``g.tf_positions`` ``(n_points,)``: each control point's scalar position;
- ``g.volume`` ``(nz, ny, nx)``: each voxel value (0 at NaN voxels, which hold no material);
- ``g.camera`` ``(3,)``: the camera position (x, y, z), the focal point fixed; trilinear only
  (``None`` with ``nearest``, where the image jumps as samples cross voxel faces).

The adjoint kernel (``raycast_adjoint_kernel``, the formulas there; Weiss & Westermann,
"Differentiable direct volume rendering", IEEE TVCG 2021) re-marches every ray with the forward
kernel's segment grid, sampling and classification ``@wp.func``s, so memory is O(pixels + parameters).
Unshaded trilinear renders of volumes without NaN voxels take ``raycast_adjoint_solid_kernel`` (the
TF's gradients alone ``raycast_adjoint_tf_kernel``): the general kernel without those branches, the
same gradients bit for bit (:func:`adjoint_kernel`).
Pixels are cast in tiles of ``RAY_BLOCK`` rows; tile ``t`` adds into partial buffer ``t % P``
(``P`` from :func:`partial_count`: 4, down to 2 above 12.6 M voxels; 3 for 256^3),
whose tiles are cast in order (one launch a buffer on one thread; with ``threads > 1``
``PIECE_BANDS`` tiles a launch, a buffer's launches one after the other on whichever thread is free,
``_parallel.run_chains``, so 3 buffers spread over 2 threads), and the buffers are reduced in a
fixed order: the gradients are bit-identical for any ``threads`` (the volume buffers are calloc'd
numpy arrays the kernel adds to in place: no memset pass; buffers 2, 3, ... of a pass up to
``SPARE_PARTIAL_BYTES`` are zeroed by the reduction and kept for the next pass of the same size, so
their pages do not fault again inside the kernel: :func:`_take_partials`). The camera's share is per pixel ``dL/d``
ray origin and direction, chained to the eye by the Jacobian of :meth:`Camera.rays`: three sums over
the pixels and the view basis' derivatives (float64 central differences, error about 1e-10;
:func:`_camera_gradient`).

Options
-------
requires_grad : bool
    Default ``False`` (nothing is kept; the render is unchanged). ``True`` keeps what
    ``img.backward`` needs and classifies every sample exactly (``tf_table_tolerance=None``, the
    step table's interpolation has no useful derivative; the image differs from the default one
    by at most the table's 1e-5). Supported: :data:`MODELS`, ``classification="post"``,
    ``interpolation`` trilinear or nearest of a scalar volume, unshaded or ``shading=wv.Phong(...)``
    (``gradient`` central or forward), either compositing order,
    ``early_termination`` ``None`` or a threshold (the gradient is that of the terminated image,
    which differs from the untruncated image by terms carrying ``T <= 1 - threshold``), perspective
    and orthographic cameras, ``device="cpu"``. Everything else is a ``ValueError`` naming this.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import _device, _parallel
from ..kernels import constants
from ..scene.camera import view_basis
from ..scene.transfer import TransferFunction
from . import gradient_tf
from . import scene_params

#: Models ``requires_grad=True`` differentiates.
MODELS = ("emission_absorption", "absorption", "emission")
#: Partial gradient buffers: at most this many (a number fixed by the volume's size, never by the
#: thread count, so the sums do not depend on it) ...
PARTIALS = 4
#: ... and no more than fit this many bytes of float32 volume partials (at least 2).
PARTIAL_BYTES = 192 * 2**20
#: Voxels per band of the volume partials' reduction (bands run on the thread pool).
REDUCE_BAND = 2**20
#: Volume partials 2, 3, ... of a backward pass whose bytes are at most this many are zeroed in the
#: reduction and kept for the next backward pass of the same size (:func:`_take_partials`): fresh
#: buffers cost their first-touch page faults inside the kernel, about 2,000 of them and 4-16 ms of
#: system time a backward at 128^3 (24 MiB kept); 0 keeps none.
SPARE_PARTIAL_BYTES = 32 * 2**20
#: Bands of ``RAY_BLOCK`` rows a launch casts with ``threads > 1`` (a buffer's launches follow each
#: other; the threads take them by piece, not by buffer: three buffers spread over two threads).
PIECE_BANDS = 2
#: The specialised kernels (:func:`adjoint_kernel`) where they apply; False: the general one always.
SOLID_KERNELS = True
SUPPORTED = ("models " + ", ".join(MODELS) + "; classification='post'; interpolation 'trilinear' or 'nearest' "
             "of a scalar volume; shading None or wv.Phong (gradient 'central' or 'forward'); no clip_planes, "
             "crop, geometry or jitter; device='cpu'; a TransferFunction without gradient terms; "
             "color_space='display'")


class Gradients(NamedTuple):
    """``img.backward(weights)``: ``dL/d`` parameters for ``L = sum(weights * img.rgba)``.

    Attributes
    ----------
    tf : ndarray, shape (n_points, 4), float64
        ``dL/d (r, g, b, a)`` of every TF control point.
    tf_positions : ndarray, shape (n_points,), float64
        ``dL/d`` scalar position of every control point.
    volume : ndarray, shape (nz, ny, nx), float32, or None
        ``dL/d`` voxel value; ``None`` for ``img.backward(..., volume=False)``.
    camera : ndarray, shape (3,), float64, or None
        ``dL/d`` camera position (focal point fixed); ``None`` for ``interpolation="nearest"``.
    """

    tf: np.ndarray
    tf_positions: np.ndarray
    volume: np.ndarray | None
    camera: np.ndarray | None


def _reject(what):
    raise ValueError(f"requires_grad=True does not support {what}; supported: {SUPPORTED}")


def check_options(vol, tf, opt, explicit):
    """``ValueError`` unless the resolved raycast options ``opt`` can be differentiated; sets
    ``tf_table_tolerance`` to ``None`` (exact classification).

    Parameters
    ----------
    vol : Volume
        The volume.
    tf : TransferFunction or None
        The transfer function (``None``: not known yet; checked at render time).
    opt : dict
        The resolved options (modified).
    explicit : set
        The option names the caller gave.
    """
    if opt["model"] not in MODELS:
        _reject(f"model {opt['model']!r}")
    if opt["classification"] != "post":
        _reject(f"classification={opt['classification']!r}")
    if getattr(vol, "kind", "scalar") != "scalar":
        _reject(f"a volume of kind={vol.kind!r}")
    for name in ("clip_planes", "crop", "geometry", "jitter"):
        if opt.get(name) is not None:
            _reject(f"option {name!r}")
    if opt["device"] != "cpu":
        _reject(f"device={opt['device']!r}")
    if opt["shading"] is not None and opt["gradient"] not in ("central", "forward"):
        _reject(f"gradient={opt['gradient']!r}")  # the adjoint scatters central or forward differences
    if "tf_table_tolerance" in explicit and opt["tf_table_tolerance"] is not None:
        _reject("a step table (tf_table_tolerance); pass tf_table_tolerance=None or leave it out")
    opt["tf_table_tolerance"] = None
    if tf is not None:
        check_tf(tf)


def check_tf(tf):
    """``ValueError`` unless ``tf`` is a scalar :class:`TransferFunction` without gradient terms.

    Parameters
    ----------
    tf : object
        The transfer function of the render.
    """
    if not isinstance(tf, TransferFunction) or gradient_tf.needs_gradient(tf):
        _reject(f"a {type(tf).__name__}" + (" with gradient terms" if isinstance(tf, TransferFunction) else ""))


class Backward:
    """What ``img.backward`` needs: the scene, the resolved options and the kernel settings.

    Parameters
    ----------
    vol, tf, cam : Volume, TransferFunction, Camera
        The scene of the forward pass (kept by reference).
    opt : dict
        The resolved options.
    ray_params : RayParams
        The forward kernel's settings.
    block : int
        The forward pass's ray block.
    rgba : ndarray, shape (H, W, 4)
        The forward pass's image (a copy: the caller may change img.rgba).
    """

    def __init__(self, vol, tf, cam, opt, ray_params, block, rgba):
        self._scene = (vol, tf, cam, dict(opt), ray_params, block, rgba)

    def __call__(self, weights, camera=True, volume=True):
        """The gradients of ``sum(weights * img.rgba)`` (see :class:`Gradients`).

        Parameters
        ----------
        weights : array_like, shape (H, W, 4)
            ``dL/d img.rgba``, finite.
        camera : bool
            Also ``g.camera`` (default); ``False`` skips its per-sample work (``g.camera`` is ``None``,
            the other gradients are bit-identical).
        volume : bool
            Also ``g.volume`` (default); ``False`` skips the scatter to the voxels and its partial
            buffers (``g.volume`` is ``None``, the other gradients are bit-identical): a TF fit needs
            neither.
        """
        if self._scene is None:
            raise RuntimeError("img.backward may be called once per image (its state is freed); render again")
        vol, tf, cam, opt, rp, block, rgba = self._scene
        w = np.asarray(weights, dtype=np.float32)
        if w.shape != (cam.height, cam.width, 4):
            raise ValueError(f"weights must have the image's shape {(cam.height, cam.width, 4)} "
                             f"(dL/d img.rgba), got {np.shape(weights)}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights must be finite (dL/d img.rgba)")
        for name, flag in (("camera", camera), ("volume", volume)):
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"{name} must be True or False, got {flag!r}")
        self._scene = None
        return backward(vol, tf, cam, opt, rp, block, rgba, w, camera=bool(camera), volume=bool(volume))


def backward(vol, tf, cam, opt, rp, block, rgba, weights, camera=True, volume=True):
    """Launch the adjoint kernel and reduce its partials (``Backward.__call__`` checks the input).

    Parameters
    ----------
    vol, tf, cam : Volume, TransferFunction, Camera
        The scene.
    opt : dict
        The resolved options of the forward pass.
    rp : RayParams
        Its kernel settings.
    block : int
        Its ray block.
    rgba : ndarray, shape (H, W, 4)
        Its image.
    weights : ndarray, shape (H, W, 4), float32
        ``dL/d rgba``.
    camera : bool
        Compute ``dL/d`` camera position (trilinear only).
    volume : bool
        Compute ``dL/d`` voxel value (else ``Gradients.volume`` is None and no volume-sized partials).

    Returns
    -------
    Gradients
    """
    from . import raycast_adjoint_kernel as _k
    from . import raycast_adjoint_solid_kernel as _solid

    wp = _device.warp()
    device, threads = "cpu", opt["threads"]
    vp = scene_params.volume_params(wp, vol, device)
    tfp = scene_params.tf_params(wp, tf, device)
    cp = scene_params.camera_params(wp, cam, vol)
    sp = scene_params.shading_params(wp, opt["shading"], cam, vol)
    H, W = cam.height, cam.width
    n_tf = tfp.count
    camera_grad = int(camera and opt["interpolation"] == "trilinear")
    # Views of the (float32, contiguous) numpy arrays, not copies: the kernels only read them
    w = wp.array(np.ascontiguousarray(weights.reshape(-1, 4)), dtype=wp.vec4, device=device, copy=False)
    image = wp.array(np.ascontiguousarray(rgba.reshape(-1, 4), dtype=np.float32), dtype=wp.vec4, device=device,
                     copy=False)
    g_origin = wp.empty(H * W, dtype=wp.vec3, device=device)  # the kernel writes every pixel
    g_dir = wp.empty(H * W, dtype=wp.vec3, device=device)
    g_light = wp.empty(H * W, dtype=wp.vec3, device=device)
    tile = block * W
    offsets = list(range(0, H * W, tile))
    count = min(partial_count(vol.data.size), len(offsets))
    # The volume partials are numpy zeros (calloc: the OS maps zero pages, a page costs only when a
    # ray first adds to it) that the kernel writes in place, not Warp's allocate-and-memset; the
    # first becomes g.volume, the others may be the previous backward's, zeroed (_take_partials)
    voxels = vol.data.size if volume else 1
    keep = volume and 0 < (count - 1) * 4 * voxels <= SPARE_PARTIAL_BYTES
    if volume and not keep:
        release_partials()  # a set kept for another size would only add to this pass's peak
    vol_parts = [np.zeros(voxels, dtype=np.float32)] + (
        _take_partials(voxels, count - 1) if keep else [np.zeros(voxels, dtype=np.float32) for _ in range(count - 1)])
    parts = [(wp.zeros(n_tf, dtype=wp.vec4, device=device), wp.zeros(n_tf, dtype=float, device=device),
              wp.array(g, dtype=float, device=device, copy=False)) for g in vol_parts]
    kernel = adjoint_kernel(sp, rp, vp, camera_grad, volume)
    solid, tf_only = kernel is not _k.raycast_adjoint_kernel, kernel is _solid.raycast_adjoint_tf_kernel
    _device.load_module(kernel.module, device)

    # Buffer b's bands are b, b + count, ...: a launch casts PIECE_BANDS of them in turn (a CPU launch
    # runs its threads in order), the launches of one buffer follow each other (run_chains), so each
    # buffer sums its rays in one order whatever the thread count; one launch a buffer on one thread
    pieces = [[offsets[b::count][i:i + PIECE_BANDS] for i in range(0, len(offsets[b::count]), PIECE_BANDS)]
              if threads > 1 else [offsets[b::count]] for b in range(count)]
    commands = [None] * count

    def run(b, q):
        rays = sum(min(tile, H * W - off) for off in pieces[b][q])
        first = b + count * PIECE_BANDS * q if threads > 1 else b
        if commands[b] is None:  # recorded once a buffer, then only the first band and the size change
            g_tf, g_pos, g_vol = parts[b]
            head = [cp, vp, tfp, rp] if solid else [cp, vp, tfp, sp, rp]
            tail = [g_tf, g_pos] if tf_only else [camera_grad, int(volume), g_tf, g_pos, g_vol, g_origin, g_dir,
                                                  g_light]
            tf_arrays = [tfp.bucket_first, tfp.scalars, tfp.rgba, tfp.slopes] if solid else []
            commands[b] = wp.launch(kernel, dim=rays, inputs=head + [first, count, H, block, vp.field_flat] + tf_arrays
                                    + [image, w] + tail, device=device, record_cmd=True)
        else:
            commands[b].set_dim(rays)
            commands[b].set_param_by_name("band_first", first)
        commands[b].launch()

    _parallel.run_chains(run, [len(p) for p in pieces], threads)
    wp.synchronize_device(device)

    # Fixed-order reduction of the partials
    g_vol = vol_parts[0]
    g_tf = parts[0][0].numpy().astype(np.float64)
    g_pos = parts[0][1].numpy().astype(np.float64)
    for g_tf_b, g_pos_b, _ in parts[1:]:
        g_tf += g_tf_b.numpy()
        g_pos += g_pos_b.numpy()

    def add(lo):  # every voxel sums its partials in buffer order, whatever the band or thread
        band = slice(lo, min(lo + REDUCE_BAND, g_vol.size))
        for g_vol_b in vol_parts[1:]:
            np.add(g_vol[band], g_vol_b[band], out=g_vol[band])
            if keep:
                g_vol_b[band] = 0.0  # +0.0, as calloc's: in cache after the add

    camera = [None]

    def chain():  # the camera's sums and chain rule (numpy, float64), beside the reduction's bands
        light = opt["shading"] is not None  # unshaded, no light term (the kernels write g_light 0)
        camera[0] = _camera_gradient(cam, g_origin.numpy(), g_dir.numpy(),
                                     g_light.numpy().sum(axis=0, dtype=np.float64) if light else None, opt["shading"])

    jobs = ([chain] if camera_grad else []) + [
        (lambda lo=lo: add(lo)) for lo in (range(0, g_vol.size, REDUCE_BAND) if len(vol_parts) > 1 else ())]
    if threads <= 1 or len(jobs) <= 1:
        for job in jobs:
            job()
    else:
        _parallel._run_on_pool(lambda job: job(), jobs, min(threads, len(jobs)))
    parts.clear()  # only g_vol (the first partial) stays
    if keep:
        _keep_partials(voxels, vol_parts[1:])  # every band added and zeroed
    vol_parts.clear()
    n_points = len(tf.points)
    if n_points < n_tf:  # a single point was padded with a copy (scene_params.tf_points)
        g_tf, g_pos = g_tf[:1] + g_tf[1:].sum(axis=0), g_pos[:1] + g_pos[1:].sum()
    return Gradients(g_tf, g_pos, g_vol.reshape(vol.data.shape) if volume else None, camera[0])


def adjoint_kernel(sp, rp, vp, camera_grad, volume):
    """The adjoint kernel for a backward pass: ``raycast_adjoint_solid_kernel`` where nothing is shaded
    (or the model is absorption), the interpolation is trilinear and no voxel is invalid (the
    general kernel without those branches, the same bits; a transparent sample's scatter,
    ``clear_scatter``, leaves the colour and position sums alone, which holds bit for bit because
    ``0 * slope`` is ``+-0``: ``TransferFunction`` keeps every float32 slope finite, its distinct
    scalars ``MIN_SCALAR_GAP`` apart), ``raycast_adjoint_tf_kernel`` for its TF gradients alone,
    else ``raycast_adjoint_kernel`` (the general one; every kernel with ``SOLID_KERNELS`` False).

    Parameters
    ----------
    sp, rp, vp : ShadingParams, RayParams, VolumeParams
        The forward pass's shading, settings and volume.
    camera_grad : int
        Nonzero: the camera's gradient is wanted.
    volume : bool
        The voxels' gradient is wanted.
    """
    from . import raycast_adjoint_kernel as _k
    from . import raycast_adjoint_solid_kernel as _solid

    solid = (SOLID_KERNELS and (sp.enabled == 0 or rp.model == constants.MODEL_ABSORPTION)
             and rp.interpolation == constants.INTERP_TRILINEAR and vp.has_invalid == 0)
    if not solid:
        return _k.raycast_adjoint_kernel
    return _solid.raycast_adjoint_tf_kernel if not camera_grad and not volume else _solid.raycast_adjoint_solid_kernel


#: The kept volume partials, at most one set: ``[(voxels, [buffer, ...])]``; a list, whose ``pop``,
#: ``append`` and ``del`` are atomic under the GIL (two backward passes in two threads never share one)
_spare_partials = []


def _take_partials(voxels, count):
    """``count`` zeroed float32 buffers of ``voxels`` items: the kept set where it is of that size and
    count (taken out: no other call gets it), else fresh ``np.zeros`` (and the kept set freed).

    A kept buffer was zeroed band by band right after the reduction read it (``+0.0``, what calloc's
    pages read), so it holds the same bits as a fresh one; it costs no page faults in the kernel
    (at two threads the faults of both threads' buffers contend: about 7 % of the 2-thread backward
    at 128^3 -> 256^2).

    Parameters
    ----------
    voxels : int
        Items per buffer.
    count : int
        Buffers (0 or more).
    """
    try:
        kept_voxels, kept = _spare_partials.pop()
    except IndexError:
        kept_voxels, kept = 0, []
    if kept_voxels == voxels and len(kept) == count:
        return kept
    return [np.zeros(voxels, dtype=np.float32) for _ in range(count)]


def _keep_partials(voxels, buffers):
    """Keep ``buffers`` (zeroed, ``voxels`` items each) for the next :func:`_take_partials`; a set kept
    before is dropped (at most one set, at most :data:`SPARE_PARTIAL_BYTES`).

    Parameters
    ----------
    voxels : int
        Items per buffer.
    buffers : list of ndarray
        The zeroed buffers.
    """
    _spare_partials.append((voxels, list(buffers)))
    del _spare_partials[:-1]


def release_partials():
    """Free the kept volume partials now (tests; a process that wants the memory back)."""
    _spare_partials.clear()


def partial_count(voxels):
    """Partial buffers for a volume of ``voxels`` voxels: ``PARTIALS``, fewer (down to 2) where their
    float32 copies would pass ``PARTIAL_BYTES`` (a 256^3 volume takes 3, 192 MiB).

    Parameters
    ----------
    voxels : int
        The volume's voxel count.
    """
    return int(min(PARTIALS, max(2, PARTIAL_BYTES // (4 * max(1, voxels)))))


def _camera_gradient(cam, g_origin, g_dir, g_light, shading):
    """``dL/d`` eye position from per-pixel ``dL/d`` ray origin and direction (and ``dL/d`` light
    vector, which a headlight ties to the camera), through the Jacobian of :meth:`Camera.rays` (focal
    point fixed).

    A pixel's ray is built from the view basis ``(r, up, f)`` and its screen offsets ``(U, V)``
    (``U`` by column, ``V`` by row): perspective ``o = P``, ``d = D / |D|`` with ``D = f + U r + V up``;
    orthographic ``o = P + U r + V up``, ``d = f``. So ``dL/dP_k = sum g_o . do/dP_k + sum g_d . dd/dP_k``
    needs only the basis' derivatives ``dr/dP_k``, ``dup/dP_k``, ``df/dP_k`` (float64 central
    differences of :class:`Camera`'s basis, error about 1e-10) and per-image sums: in perspective,
    with ``G = (g_d - d (d . g_d)) / |D|`` (which the kernel writes in place of ``g_d``),
    ``sum G . dD/dP_k = S_0 . df_k + S_U . dr_k + S_V . dup_k`` (``S_0 = sum G``, ``S_U = sum U G``,
    ``S_V = sum V G``: column and row sums of the image of ``G``); orthographic the same sums of ``g_o``
    and ``sum g_d . df_k``. The light vector's Jacobian (:meth:`Phong.light_vector`) by central
    differences.

    Parameters
    ----------
    cam : Camera
        The camera.
    g_origin : ndarray, shape (H * W, 3), float32
        Per pixel ``dL/d`` ray origin.
    g_dir : ndarray, shape (H * W, 3), float32
        Per pixel ``G`` (perspective) or ``dL/d`` direction (orthographic).
    g_light : ndarray, shape (3,)
        ``dL/d`` the unit light vector, summed over the pixels (``None`` unshaded: unused).
    shading : Phong or None
        The forward pass's shading.
    """
    position = np.asarray(cam.position, dtype=np.float64)
    H, W = cam.height, cam.width
    h = 1e-6 * max(1.0, cam.distance)
    u = 2.0 * (np.arange(W) + 0.5) / W - 1.0
    v = 1.0 - 2.0 * (np.arange(H) + 0.5) / H
    scale = cam.parallel_scale if cam.parallel_projection else cam.tan_half_angle
    su, sv = u * (scale * cam.aspect), v * scale
    # sum (1, U, V) x over the pixels from the image's column and row sums (float64)
    weighted = g_origin if cam.parallel_projection else g_dir
    cols = weighted.reshape(H, W, 3).sum(axis=0, dtype=np.float64)
    rows = _row_sums(weighted, H, W)
    s_u, s_v = su @ cols, sv @ rows
    if cam.parallel_projection:
        s_o, s_f = cols.sum(axis=0), g_dir.sum(axis=0, dtype=np.float64)
    else:
        s_o, s_f = g_origin.sum(axis=0, dtype=np.float64), cols.sum(axis=0)
    out = np.zeros(3)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        plus, minus = position + e, position - e
        dr, dup, df = ((a - b) / (2.0 * h) for a, b in zip(view_basis(plus, cam.focal_point, cam.view_up),
                                                           view_basis(minus, cam.focal_point, cam.view_up)))
        out[k] = float(s_o[k] + np.dot(s_u, dr) + np.dot(s_v, dup) + np.dot(s_f, df))
        if shading is not None:
            cp, cm = cam.replace(position=plus), cam.replace(position=minus)
            dl = (shading.light_vector(cp) - shading.light_vector(cm)) / (2.0 * h)
            out[k] += float(np.dot(g_light, dl))
    return out


def _row_sums(x, H, W):
    """``x.reshape(H, W, 3).sum(axis=1, dtype=np.float64)``, the same bits, about twice as fast.

    numpy adds a row's ``W`` pixels one after the other in column order either way; over a
    ``(W, H, 3)`` copy its reduction loop runs along ``H * 3`` values at a time instead of 3
    (256^2: 1.4 -> 0.7 ms, the copy included).

    Parameters
    ----------
    x : ndarray, shape (H * W, 3), float32
        Per pixel vectors, row-major.
    H, W : int
        The image's rows and columns.

    Returns
    -------
    ndarray, shape (H, 3), float64
    """
    return np.ascontiguousarray(x.reshape(H, W, 3).transpose(1, 0, 2)).sum(axis=0, dtype=np.float64)
