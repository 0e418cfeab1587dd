"""The ray caster's per-render settings (``RayParams``) and each ray's interval through the volume.

Shared by every ray-casting kernel (``raycast_kernel``, ``raycast_composite_kernel``,
``raycast_shaded_kernel``, ``raycast_shaded_packed_kernel``, the adjoint kernels): a module of its
own, holding no kernel, so that importing one kernel module decorates (Warp parses each function's
source) none of the others' functions: the default ``warpvol render`` imports only
``raycast_shaded_packed_kernel`` and what it calls (docs/conventions.md, "Start-up"). Moved here
from ``raycast_kernel`` in session 14, unchanged (``raycast_kernel`` still exports them).
"""

import warp as wp

from ..kernels.geometry import ClipParams, clip_span, pixel_jitter, ray_box
from ..kernels.cell_walk import inverse_direction
from ..kernels.volume_index import VolumeParams

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.struct
class RayParams:
    """Per-render settings of the ray caster (``*_`` mode ints from ``kernels.constants``)."""

    model: int
    interpolation: int
    classification: int
    compositing: int
    gradient: int
    step: float
    termination: float  # stop once alpha >= this; > 1 disables
    iso_value: float
    light: wp.vec3  # scattering: unit vector toward the light
    ambient: float  # scattering: light reaching every sample regardless of shadow
    shadow_step: float
    segment_range: int  # 1: march only the segment indices seg_range[pixel] (sort-last bricks)
    attenuation: float  # attenuated_mip: exp(-attenuation * int s_n dt / unit_distance)
    gamma: float  # mida: -1 (DVR) ... 1 (MIP)
    geometry: int  # 1: each ray ends at t_stop[pixel] (an opaque mesh)
    clip: ClipParams  # clipping planes (the crop box is folded into vol.box_lo ... box_hi)
    jitter: int  # 1: shift each ray's segment grid by pixel_jitter(seed, row, col) * step
    seed: int


@wp.func
def ray_in_volume(vol: VolumeParams, o: wp.vec3, d: wp.vec3):
    """The ray ``o + t d`` in voxel-index space, ``p0 + t dp`` (samples and macro-cell tests need
    no per-sample conversion), ``1 / dp`` for division-free slab tests, and its clip ``[t_in,
    t_out]`` to the box of voxel centres (empty when ``t_out <= t_in``).

    Parameters
    ----------
    vol : VolumeParams
        The volume in the kernel frame (``box_lo ... box_hi`` is the clip box).
    o : wp.vec3
        The ray origin in the kernel frame.
    d : wp.vec3
        The unit ray direction (so ``t`` is in world units).

    Returns
    -------
    tuple
        ``(p0, dp, inv_dp, t_in, t_out)``: three ``wp.vec3`` and two floats, ``t_in >= 0``.
    """
    p0 = wp.cw_mul(o - vol.origin, vol.inv_spacing)
    dp = wp.cw_mul(d, vol.inv_spacing)
    span = ray_box(o, d, vol.box_lo, vol.box_hi)
    return p0, dp, inverse_direction(dp), wp.max(span[0], 0.0), span[1]


@wp.func
def ray_interval(vol: VolumeParams, rp: RayParams, o: wp.vec3, d: wp.vec3, row: int, col: int):
    """:func:`ray_in_volume` narrowed to the clipping planes and shifted by the pixel's jitter.

    Clipping cuts ``[t_in, t_out]`` exactly at the planes; the segment grid stays global, so the
    partial segments at the cuts keep their true length. With jitter the origin moves forward by
    ``shift = u step`` (``u = pixel_jitter(seed, row, col)``) and ``t`` is counted from there, so
    the grid ``j step`` of the kernels is ``(j + u) step`` along the original ray. Without planes
    and jitter every value is that of :func:`ray_in_volume`.

    Parameters
    ----------
    vol : VolumeParams
        The volume in the kernel frame.
    rp : RayParams
        ``rp.clip``, ``rp.jitter``, ``rp.seed`` and ``rp.step``.
    o : wp.vec3
        The ray origin in the kernel frame.
    d : wp.vec3
        The unit ray direction.
    row, col : int
        The pixel (the jitter hash).

    Returns
    -------
    tuple
        ``(o, p0, dp, inv_dp, t_in, t_out, shift)``: the (shifted) origin, the ray in index space as
        :func:`ray_in_volume`, the interval in the shifted ``t`` and the shift (add it to a ``t`` for
        the distance from the original origin).
    """
    p0, dp, inv_dp, t_in, t_out = ray_in_volume(vol, o, d)
    if rp.clip.count > 0:
        span = clip_span(rp.clip, o, d, t_in, t_out)
        t_in = span[0]
        t_out = span[1]
    shift = float(0.0)
    o2 = o
    if rp.jitter != 0:
        shift = pixel_jitter(rp.seed, row, col) * rp.step
        o2 = o + shift * d
        p0 = wp.cw_mul(o2 - vol.origin, vol.inv_spacing)
        t_in = t_in - shift
        t_out = t_out - shift
    return o2, p0, dp, inv_dp, t_in, t_out, shift
