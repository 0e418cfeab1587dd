"""Shear-warp's view geometry (Lacroute & Levoy, SIGGRAPH 1994): the principal axis, the shear
or perspective scaling of each slice into the base plane, and the 2-D warp of the base plane onto the
final image.

``_orthographic_setup`` and ``_perspective_setup`` return the per-slice terms the compositing kernels
read (the base-plane size, each slice's ``(u, v)`` pixel range, its integer shift and bilinear weights
for an orthographic view, the eye for a perspective one) and the 3x3 warp matrix; the method's module
docstring (``shearwarp.py``) gives the formulas.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9


def _permutation(c):
    """World axes ``(i', j', k')`` for principal axis ``c`` and the numpy transpose to ``[k', j', i']``."""
    ia, ja = (c + 1) % 3, (c + 2) % 3
    # data axes are (z, y, x) = world 2, 1, 0
    return ia, ja, (2 - c, 2 - ja, 2 - ia)


def principal_axis(vol, cam):
    """Principal axis: largest ``|d / spacing|`` of the view direction (ties: the lowest axis).

    Parameters
    ----------
    vol : Volume
        The volume (its spacing).
    cam : Camera
        The camera (its view direction ``d``).

    Returns
    -------
    int
        0, 1 or 2 for world x, y, z.
    """
    dv = cam.direction / vol.spacing
    return int(np.argmax(np.abs(dv)))


def _perspective_axis(vol, cam):
    """Principal axis for perspective: by the central direction, the eye must lie outside its slab."""
    dv = cam.direction / vol.spacing
    eye = vol.world_to_index(cam.position)
    n = np.array(vol.dimensions, dtype=np.float64)
    for c in np.argsort(-np.abs(dv), kind="stable"):
        if eye[c] < -_EPS or eye[c] > n[c] - 1 + _EPS:
            return int(c)
    raise ValueError("perspective shear-warp needs the eye outside the volume's box of voxel centres "
                     "(every slice must lie in front of it); move the camera back or use method='raycast'")


def _orthographic_setup(vol, cam, c):
    sp = vol.spacing
    d = cam.direction
    dv = d / sp
    ia, ja, _ = _permutation(c)
    dims = vol.dimensions
    ni, nj, nk = dims[ia], dims[ja], dims[c]
    s_i, s_j = -dv[ia] / dv[c], -dv[ja] / dv[c]
    off_u, off_v = max(0.0, -s_i * (nk - 1)), max(0.0, -s_j * (nk - 1))
    width = int(np.floor(ni - 1 + abs(s_i) * (nk - 1) + _EPS)) + 1
    height = int(np.floor(nj - 1 + abs(s_j) * (nk - 1) + _EPS)) + 1
    k = np.arange(nk, dtype=np.float64)
    # Slice k: voxel i' = u - A_u[k] (A = translation in base-plane pixels)
    trans = np.stack([off_u + s_i * k, off_v + s_j * k], axis=1)
    lengths = np.array([ni, nj], dtype=np.float64)
    lo = np.ceil(trans - _EPS)
    hi = np.floor(trans + lengths - 1 + _EPS)
    rng_u = np.stack([np.maximum(lo[:, 0], 0), np.minimum(hi[:, 0], width - 1)], axis=1)
    rng_v = np.stack([np.maximum(lo[:, 1], 0), np.minimum(hi[:, 1], height - 1)], axis=1)
    # Per-slice integer shift and bilinear weight: i0 = u + shift, fx (same for every voxel of the slice)
    fl = np.floor(trans)
    t = trans - fl
    on_grid_lo = t <= _EPS
    on_grid_hi = t >= 1.0 - _EPS
    shift = np.where(on_grid_lo, -fl, -fl - 1.0)
    frac = np.where(on_grid_lo | on_grid_hi, 0.0, 1.0 - t)
    nearest_shift = np.floor(0.5 - trans)
    # Warp: final pixel (x, y) -> ray origin -> base plane k' = 0 (affine)
    right, up, fwd = cam.basis
    hh = cam.parallel_scale
    hw = hh * cam.aspect
    W, H = cam.width, cam.height
    pos = cam.position - vol.origin
    G = np.column_stack([2.0 * hw / W * right, -2.0 * hh / H * up, pos - hw * right + hh * up]) / sp[:, None]
    M = np.array([G[ia] - dv[ia] / dv[c] * G[c] + np.array([0.0, 0.0, off_u]),
                  G[ja] - dv[ja] / dv[c] * G[c] + np.array([0.0, 0.0, off_v]),
                  [0.0, 0.0, 1.0]])
    length = float(sp[c] / abs(d[c]))
    return dict(c=c, ni=ni, nj=nj, nk=nk, width=width, height=height, shear=(float(s_i), float(s_j)),
                urange=rng_u, vrange=rng_v, shift=shift, frac=frac, nearest_shift=nearest_shift, warp=M,
                length=length, k_first=0 if dv[c] > 0 else nk - 1, eye=np.zeros(3), k_base=0.0,
                base0=(0.0, 0.0))


def _perspective_setup(vol, cam, c):
    sp = vol.spacing
    ia, ja, _ = _permutation(c)
    dims = vol.dimensions
    ni, nj, nk = dims[ia], dims[ja], dims[c]
    e_world = vol.world_to_index(cam.position)
    eye = np.array([e_world[ia], e_world[ja], e_world[c]])
    k_base = 0.0 if eye[2] < 0 else float(nk - 1)
    k = np.arange(nk, dtype=np.float64)
    lam = (k - eye[2]) / (k_base - eye[2])  # >= 1 behind the base plane
    # Slice k covers i' in [0, ni-1]: base coordinate U = (i' - (1 - lam) e_i) / lam
    ext = np.array([ni - 1.0, nj - 1.0])
    lo_b = (0.0 - (1.0 - lam)[:, None] * eye[None, :2]) / lam[:, None]
    hi_b = (ext[None, :] - (1.0 - lam)[:, None] * eye[None, :2]) / lam[:, None]
    base0 = np.floor(lo_b.min(axis=0) + _EPS)
    size = np.floor(hi_b.max(axis=0) - base0 + _EPS).astype(int) + 1
    width, height = int(size[0]), int(size[1])
    if width * height > 64 * ni * nj + 4096:
        raise ValueError("perspective shear-warp: the eye is so far off the principal axis that the base "
                         "plane would be huge; use method='raycast' for this view")
    lo = np.ceil(lo_b - base0 - _EPS)
    hi = np.floor(hi_b - base0 + _EPS)
    rng_u = np.stack([np.maximum(lo[:, 0], 0), np.minimum(hi[:, 0], width - 1)], axis=1)
    rng_v = np.stack([np.maximum(lo[:, 1], 0), np.minimum(hi[:, 1], height - 1)], axis=1)
    # Warp: ray from the eye through final pixel (x, y) meets the base plane: a homography
    right, up, fwd = cam.basis
    th = cam.tan_half_angle
    tw = th * cam.aspect
    W, H = cam.width, cam.height
    G = np.column_stack([2.0 * tw / W * right, -2.0 * th / H * up, fwd - tw * right + th * up]) / sp[:, None]
    Gi, Gj, Gk = G[ia], G[ja], G[c]
    dk = k_base - eye[2]
    M = np.array([Gi + (eye[0] - base0[0]) / dk * Gk, Gj + (eye[1] - base0[1]) / dk * Gk, Gk / dk])
    zeros = np.zeros((nk, 2))
    return dict(c=c, ni=ni, nj=nj, nk=nk, width=width, height=height, shear=(float("nan"), float("nan")),
                urange=rng_u, vrange=rng_v, shift=zeros, frac=zeros, nearest_shift=zeros, warp=M,
                length=float("nan"), k_first=0 if k_base == 0.0 else nk - 1, eye=eye, k_base=k_base,
                base0=(float(base0[0]), float(base0[1])))


def _max_length(g, vol):
    """The longest world path a slice sample stands for: ``slice_length`` (orthographic), else the
    largest ``spacing_k' |v| / |v_k'|`` over the rays from the eye to the corners of the box of voxel
    centres (``|v| / |v_k'|`` grows with the lateral offset and shrinks with the depth: a corner)."""
    c = g["c"]
    sp = np.array([vol.spacing[(c + 1) % 3], vol.spacing[(c + 2) % 3], vol.spacing[c]])
    if not np.isnan(g["length"]):
        return float(g["length"])
    corners = np.array([[i, j, k] for i in (0, g["ni"] - 1) for j in (0, g["nj"] - 1) for k in (0, g["nk"] - 1)],
                       dtype=np.float64)
    v = (corners - g["eye"][None, :]) * sp[None, :]
    return float(np.max(sp[2] * np.linalg.norm(v, axis=1) / np.abs(v[:, 2])))
