"""Blocks of four full segments of solid material along a ray: the composite kernel's hot loops
(``renderers.raycast_composite_kernel``) sample, look up and composite four segments at a time.

One sampler for both kinds of ray, chosen by ``interior`` (a per-ray constant, so the branch is
predicted): an interior ray (``sampling_interior.ray_interior``) takes the unclamped point
``sampling_interior.ray_point`` and the clamp-free ``sampling_interior.sample_interior``, any other
ray ``sampling.index_on_ray`` and ``sampling.sample_solid``; where ``ray_interior`` holds the two
give the same floats bit for bit (``sampling_interior``'s docstring), so a loop written once over
these functions gives the same image either way. ``composite_four`` composites a block in order and
stops at the first segment that reaches the termination opacity, as four single steps would.
"""

import warp as wp

from .classification import StepTableParams, TFParams
from .macrocells import MacroCellParams, cell_containing, cell_index
from .optical_models import composite_table_sample
from .sampling import VolumeParams, index_on_ray, sample_solid
from .sampling_interior import ray_point, sample_interior

wp.set_module_options({"enable_backward": False})


@wp.func
def solid_point(vol: VolumeParams, index_origin: wp.vec3, index_direction: wp.vec3, t: float,
                interior: bool) -> wp.vec3:
    """The sample point at ``t``: ``ray_point`` on an interior ray, else the clamped ``index_on_ray``.

    Parameters
    ----------
    vol : VolumeParams
        The volume (its grid, for the clamp).
    index_origin, index_direction : wp.vec3
        The ray in voxel-index space.
    t : float
        The ray parameter.
    interior : bool
        ``ray_interior`` holds for the ray's full segments.
    """
    if interior:
        return ray_point(index_origin, index_direction, t)
    return index_on_ray(vol, index_origin, index_direction, t)


@wp.func
def solid_sample(vol: VolumeParams, field: wp.array(dtype=float), p: wp.vec3, interior: bool, dj: int,
                 dk: int) -> float:
    """The trilinear sample at ``p`` (``solid_point``): ``sample_interior`` or ``sample_solid``.

    Parameters
    ----------
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    p : wp.vec3
        The point, from ``solid_point`` with the same ``interior``.
    interior : bool
        The ray is interior.
    dj, dk : int
        ``max(vol.row_stride, 1)`` and ``max(vol.slice_stride, 1)``.
    """
    if interior:
        return sample_interior(field, p, dj, dk)
    return sample_solid(vol, field, p)


@wp.func
def solid_samples4(vol: VolumeParams, field: wp.array(dtype=float), p1: wp.vec3, p2: wp.vec3, p3: wp.vec3,
                   p4: wp.vec3, interior: bool, dj: int, dk: int):
    """``solid_sample`` at four points, one branch for all four (their loads issued together).

    Parameters
    ----------
    vol : VolumeParams
        The volume, no invalid voxels.
    field : wp.array(dtype=float)
        ``vol.field_flat``.
    p1, p2, p3, p4 : wp.vec3
        The points (``solid_point``).
    interior : bool
        The ray is interior.
    dj, dk : int
        ``max(vol.row_stride, 1)`` and ``max(vol.slice_stride, 1)``.

    Returns
    -------
    tuple
        The four samples (float).
    """
    if interior:
        return (sample_interior(field, p1, dj, dk), sample_interior(field, p2, dj, dk),
                sample_interior(field, p3, dj, dk), sample_interior(field, p4, dj, dk))
    return sample_solid(vol, field, p1), sample_solid(vol, field, p2), sample_solid(vol, field, p3), sample_solid(
        vol, field, p4)


@wp.func
def point_cell_flag(mc: MacroCellParams, p: wp.vec3) -> wp.uint8:
    """The empty flag of the macro cell holding ``p`` (``cell_containing``; nonzero: empty).

    Parameters
    ----------
    mc : MacroCellParams
        The macro-cell grid.
    p : wp.vec3
        Continuous voxel index.
    """
    return mc.empty_flat[cell_index(mc, cell_containing(mc, p))]


@wp.func
def composite_four(acc: wp.vec4, tf: TFParams, st: StepTableParams, cells: wp.array(dtype=wp.vec4), s1: float,
                   s2: float, s3: float, s4: float, l1: float, l2: float, l3: float, l4: float, model: int,
                   termination: float):
    """``composite_table_sample`` of four samples in order, stopping after the first one that takes
    the opacity to ``termination``: ``(acc, segments composited)``, 1 to 4.

    Parameters
    ----------
    acc : wp.vec4
        The pixel so far (its opacity below ``termination``).
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table (``size > 0``).
    cells : wp.array(dtype=wp.vec4)
        ``st.cells``.
    s1, s2, s3, s4 : float
        The samples, front to back.
    l1, l2, l3, l4 : float
        Their segments' lengths.
    model : int
        ``MODEL_EMISSION_ABSORPTION`` or ``MODEL_ABSORPTION``.
    termination : float
        The early-termination opacity.

    Returns
    -------
    tuple
        The pixel (``wp.vec4``) and the segments composited (int).
    """
    a = composite_table_sample(acc, tf, st, cells, s1, l1, model)
    if a[3] >= termination:
        return a, 1
    a = composite_table_sample(a, tf, st, cells, s2, l2, model)
    if a[3] >= termination:
        return a, 2
    a = composite_table_sample(a, tf, st, cells, s3, l3, model)
    if a[3] >= termination:
        return a, 3
    return composite_table_sample(a, tf, st, cells, s4, l4, model), 4
