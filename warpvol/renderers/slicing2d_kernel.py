"""The 2-D texture-slicing kernel (lecture 11.3; Cullip & Neumann 1993, Rezk-Salama et al. 2000).

The volume is held as three stacks of 2-D textures, one per grid axis (``SliceStack``). One stack is
drawn: every slice is a textured rectangle on a voxel plane, and every pixel it covers receives the
bilinearly filtered, classified slice value, blended into the framebuffer back to front. On the CPU
each thread owns a tile of pixels and loops over the slices in blending order, which is exactly
what rasterising each slice polygon into the framebuffer does per pixel (object order: the slices,
not the rays, define where the samples are). The pixel's ray is only used to find where the slice
polygon covers the pixel.

Clipping planes and the crop box act at the sample positions: a slice sample outside the kept region
contributes nothing (its whole slab is dropped), so a cut is resolved to one slice spacing.

Slice ``s`` stands for the slab ``[s - 1/2, s + 1/2] d`` around it, clipped to the box (half slabs
at the two end slices), so a homogeneous slab integrates to its exact thickness. Its opacity is
``1 - exp(-kappa l)`` with ``l = w_s / |cos theta|`` (``correction``; ``theta`` the angle between the
pixel ray and the stack axis) or the classic uncorrected ``l = w_s``.

A TF with gradient terms reads a second stack of the same layout, the per-voxel ``|grad f|``
(``SliceStack.grad``, the gradient-magnitude texture of GPU slicers), filtered with the sample's
bilinear weights, and classifies ``(s, |grad f|)`` by ``tf_eval_gradient``.
"""

import warp as wp

from ..kernels.classification import TFParams
from ..kernels.constants import COMPOSITE_FRONT_TO_BACK
from ..kernels.optical_models import visit_graded_sample, visit_sample, write_pixel
from ..kernels.geometry import CameraParams, ClipParams, camera_ray, clip_keeps, ray_box
from ..kernels.slice_sampling import sample_bilinear

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})

# Coverage tolerance of a slice rectangle, in voxel units (pixels on the box faces are covered)
COVER_EPS = wp.constant(1.0e-5)


@wp.struct
class SliceStack:
    """One of the three axis-aligned stacks: ``tex[s, v, u]`` with slice ``s`` on the plane ``x_axis = s d``."""

    tex: wp.array3d(dtype=float)  # (n_axis, n_v, n_u) float32, slice-contiguous copy of the field
    valid: wp.array3d(dtype=float)  # matching 0/1 stack, or a 1x1x1 dummy when all valid
    grad: wp.array3d(dtype=float)  # |grad f| per voxel, same layout (read only when tf.gradient_mode != 0)
    has_invalid: int
    axis: int  # stack axis a (0 = x, 1 = y, 2 = z)
    axis_u: int  # in-plane axes, u < v in x, y, z order
    axis_v: int
    count: int  # slices
    spacing: float  # d, voxel spacing along the stack axis
    inv_spacing_u: float
    inv_spacing_v: float
    max_u: float  # n_u - 1
    max_v: float
    box_lo: wp.vec3
    box_hi: wp.vec3


@wp.struct
class Slice2DParams:
    model: int
    interpolation: int
    compositing: int
    correction: int  # 1: l = w / |cos theta|, 0: l = w
    termination: float  # front to back: stop at alpha >= this; > 1 disables
    clip: ClipParams  # clipping planes and crop box: a slice sample outside them contributes nothing


@wp.kernel
def slicing2d_kernel(cam: CameraParams, st: SliceStack, tf: TFParams, sp: Slice2DParams, pixel_offset: int,
                     out_rgba: wp.array(dtype=wp.vec4), out_scalar: wp.array(dtype=float),
                     out_samples: wp.array(dtype=int)):
    """One thread per pixel: blend the slices of the drawn stack that cover it, in compositing order.

    Parameters
    ----------
    cam : CameraParams
        The camera in volume-local coordinates.
    st : SliceStack
        The drawn stack.
    tf : TFParams
        The transfer function.
    sp : Slice2DParams
        Model, interpolation, compositing order, opacity correction and termination threshold.
    pixel_offset : int
        The tile's first pixel (flat index ``row * W + col``; one thread per pixel).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels.
    out_scalar : wp.array(dtype=float)
        ``H * W`` projected scalars (``mip`` / ``minip``), NaN where none.
    out_samples : wp.array(dtype=int)
        ``H * W`` slice samples taken per pixel.
    """
    tid = wp.tid() + pixel_offset
    row = tid // cam.width
    col = tid - row * cam.width
    o, d = camera_ray(cam, row, col)
    out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    out_scalar[tid] = wp.nan
    out_samples[tid] = 0

    a = st.axis
    da = d[a]
    if wp.abs(da) < 1.0e-12:
        return  # the ray runs parallel to the slices: no polygon covers the pixel

    # Slices whose polygon can cover this pixel: those crossed inside the box (plus one either side,
    # the rectangle test below decides)
    span = ray_box(o, d, st.box_lo, st.box_hi)
    t_in = wp.max(span[0], 0.0)
    t_out = span[1]
    if t_out < t_in:
        return
    xa0 = (o[a] + t_in * da) / st.spacing
    xa1 = (o[a] + t_out * da) / st.spacing
    s_lo = wp.max(int(wp.floor(wp.min(xa0, xa1))) - 1, 0)
    s_hi = wp.min(int(wp.ceil(wp.max(xa0, xa1))) + 1, st.count - 1)
    if s_hi < s_lo:
        return

    front_to_back = sp.compositing == COMPOSITE_FRONT_TO_BACK
    # Along the ray, plane index grows with t when da > 0: back to front is then descending
    ascending = (da > 0.0) == front_to_back
    s = s_hi
    inc = int(-1)
    if ascending:
        s = s_lo
        inc = 1
    inv_cos = 1.0 / wp.abs(da)
    model = sp.model

    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)
    best = float(0.0)
    found = int(0)
    samples = int(0)
    while s >= s_lo and s <= s_hi:
        t = (float(s) * st.spacing - o[a]) / da
        if t >= 0.0:
            x = o + t * d
            pu = x[st.axis_u] * st.inv_spacing_u
            pv = x[st.axis_v] * st.inv_spacing_v
            covered = pu >= -COVER_EPS and pu <= st.max_u + COVER_EPS
            covered = covered and pv >= -COVER_EPS and pv <= st.max_v + COVER_EPS
            if covered and (sp.clip.count > 0 or sp.clip.cropped != 0):
                covered = clip_keeps(sp.clip, x)
            if covered:
                sm = sample_bilinear(st.tex, st.valid, st.has_invalid, s, pu, pv, st.max_u, st.max_v,
                                     sp.interpolation)
                samples += 1
                # Slab of the slice: a full spacing inside, half at the two end slices
                length = st.spacing
                if s == 0 or s == st.count - 1:
                    length = 0.5 * st.spacing
                if sp.correction != 0:
                    length = length * inv_cos
                if tf.gradient_mode != 0:
                    # The gradient-magnitude texture, filtered with the scalar's weights
                    gm = sample_bilinear(st.grad, st.valid, st.has_invalid, s, pu, pv, st.max_u, st.max_v,
                                         sp.interpolation)
                    acc = visit_graded_sample(tf, acc, sm[0], gm[0], sm[1], length, model, int(front_to_back))
                else:
                    acc, best, found = visit_sample(tf, acc, best, found, sm[0], sm[1], length, model,
                                                    int(front_to_back))
                if acc[3] >= sp.termination:
                    break
        s += inc

    write_pixel(tf, acc, best, found, model, tid, out_rgba, out_scalar)
    out_samples[tid] = samples
