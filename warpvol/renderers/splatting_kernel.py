"""Splatting kernels (Westover 1990; EWA footprints after Zwicker, Pfister, van Baar & Gross 2001).

Object order: every non-transparent voxel is *thrown* onto the image as the footprint of its 3-D
reconstruction kernel, the line integral of the kernel along each pixel ray: by default read from a
radial table over the squared distance ``u`` of the ray from the voxel (``splatting_footprint``; ``u``
from ``footprint_vectors``), or the closed form, or the 2-D table below (``SplatParams.footprint``).

Index space and footprints
--------------------------
The kernel is an isotropic truncated Gaussian ``h`` in continuous voxel-index space ``p`` (so in the
world it is an ellipsoid with semi-axes ``R * spacing``: anisotropic spacing is the ellipsoid of EWA).
A pixel ray ``x(t) = o + t d`` runs through index space as ``p(t) = o/spacing + t q`` with
``q = d / spacing``; its line integral of the kernel centred on voxel ``v`` is

    ``F_v = (1 / |q|) T(a, b)``,  ``(a, b) = ((p_v - o) . e1, (p_v - o) . e2)``,

with ``e1, e2`` an orthonormal basis perpendicular to ``q / |q|`` (per pixel, ``pixel_rays_kernel``)
and ``T`` the footprint table ``T(a, b) = int h(sqrt(a^2 + b^2 + z^2)) dz`` (``footprint_table_kernel``).
For an orthographic camera ``(a, b)`` is a fixed linear map of the pixel offset: its level sets are
the EWA screen-space ellipses. For perspective every pixel uses its own ray, so the footprint is the
exact line integral rather than EWA's local affine approximation; the ellipse only bounds the pixel loop.

Compositing
-----------
Voxels are visited sheet by sheet (slices perpendicular to the principal axis), back to front (or
front to back with early termination). With sheet buffers (Westover 1991) a sheet's footprints are
*summed* into optical depth ``tau = sum w_v kappa_v F_v`` and colour ``sum w_v kappa_v F_v c_v`` before
the sheet is composited (``alpha = 1 - exp(-tau)``, colour = the kappa-weighted mean); per splat, each
footprint is composited by itself as ``alpha_v = 1 - exp(-w_v kappa_v F_v)``. ``w_v`` is the trapezoid
weight (1/2 per box face the voxel lies on), so the reconstructed material ends at the box of voxel
centres (docs/conventions.md). MIP / MinIP fold the sheet's normalised reconstruction
``sum w F s / sum w F`` where its in-plane coverage ``|q_c| sum w F >= 1/2``.

Clipping planes and the crop box act at the splat centres: a voxel whose centre lies outside the
kept region throws no footprint (the footprints of kept voxels still reach ``R`` voxels past a cut).

Parallel and deterministic: one thread owns a band of image rows and splats every voxel whose
footprint meets the band, so no two threads write one pixel and the voxel order per pixel is fixed.

Footprint spans
---------------
Inside its bounding box a footprint row is evaluated only on the span of a conic
(``span_conic``): the pixels whose index-space ray passes within a widened radius ``R'`` of the
voxel, ``|w x q|^2 < R'^2 |q|^2`` (perspective) or ``|(p - o) x q|^2 < R'^2`` (orthographic), a
quadratic in the pixel offset from the projected centre. ``R'`` exceeds ``R`` by far more than the
float32 rounding of ``a`` and ``b``, so every pixel that passes ``a^2 + b^2 < R^2`` lies in a span and
the image is the same as with the whole box (``SplatParams.spans = 0``). The classified voxels
come packed per sheet row (``runs_kernel``, ``pack_kernel``).
"""

import warp as wp

from ..kernels.classification import TFParams, classify_extinction_voxel, opacity
from ..kernels.constants import MODEL_MINIP, MODEL_MIP
from ..kernels.geometry import CameraParams, ClipParams, camera_ray, clip_keeps
from ..kernels.optical_models import composite_model, fold_extreme, projection_rgba
from .splatting_footprint import footprint_exact, footprint_radial, footprint_vectors
from .splatting_spans import span_columns, span_conic, span_rows

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.struct
class SplatParams:
    """Per-render settings (see ``splatting.py`` for the geometry)."""

    model: int
    front_to_back: int
    sheet_buffer: int  # 1: sum each sheet before compositing; 0: composite every splat
    termination: float  # front to back: skip pixels whose alpha >= this; > 1 disables
    has_invalid: int
    # Index-space axes (0 = x, 1 = y, 2 = z) of sheets, rows within a sheet and columns within a row
    axis_sheet: int
    axis_row: int
    axis_col: int
    n_sheet: int
    n_row: int
    n_col: int
    sheet_first: int  # first sheet visited and the direction of the visit
    sheet_step: int
    row_first: int
    row_step: int
    col_step: int  # +1: columns ascending, -1: descending (per-splat visibility order in a sheet)
    dims: wp.vec3i  # (nx, ny, nz)
    # Homogeneous projection of index point p: (x_h, y_h, w) = rows . (p, 1); pixel = (x_h, y_h) / w
    proj_x: wp.vec4
    proj_y: wp.vec4
    proj_w: wp.vec4
    perspective: int
    extent: wp.vec2  # orthographic footprint half extents in pixels; perspective: the largest possible
    rho: float  # perspective: world radius bounding the kernel ellipsoid
    focal: float  # perspective: focal length in pixels
    center: wp.vec2  # principal point in pixels
    radius: float  # kernel radius in index units
    table_scale: float  # (table_n - 1) / (2 radius)
    table_n: int
    footprint: int  # 0: radial table, 1: closed form, 2: the 2-D table (splatting_footprint.FOOTPRINTS)
    radial_scale: float  # (n - 1) / radius^2 of the radial table
    kernel_k: float  # 1 / (2 sigma^2)
    kernel_norm: float  # unit-volume normalisation
    kernel_floor: float  # exp(-k radius^2)
    width: int
    height: int
    band: int  # image rows per thread
    clip: ClipParams  # in voxel-index space: a voxel whose centre is outside throws no splat
    # Pixel rays in index space, linear in the continuous pixel coordinates (x, y) = (col, row) + 1/2:
    # perspective from the eye ``ray_o`` along ``ray_a x + ray_b y + ray_c``; orthographic from
    # ``ray_o + ray_a x + ray_b y`` along the unit ``ray_c`` (``splatting_spans.span_conic``)
    ray_o: wp.vec3
    ray_a: wp.vec3
    ray_b: wp.vec3
    ray_c: wp.vec3
    span_r2: float  # squared radius of the widened kernel sphere bounding the row spans
    spans: int  # 1: evaluate each footprint row on its span only; 0: on the whole bounding box
    span_min_width: int  # footprints narrower than this (bounding box, pixels) take the whole box


@wp.kernel
def footprint_table_kernel(radius: float, sigma: float, norm: float, n: int, row_offset: int,
                           table: wp.array2d(dtype=float)):
    """``T[i, j] = int h(sqrt(a^2 + b^2 + z^2)) dz`` at ``(a, b)`` on the ``n x n`` grid over ``[-R, R]^2``.

    ``h(r) = norm (exp(-r^2 / 2 sigma^2) - exp(-R^2 / 2 sigma^2))`` for ``r < R`` (continuous at the
    truncation radius, unit integral); midpoint rule with 256 nodes on the chord ``|z| < sqrt(R^2 - rho^2)``.

    Parameters
    ----------
    radius : float
        ``R``, in voxels.
    sigma : float
        The Gaussian's sigma, in voxels.
    norm : float
        The normalisation (``splatting.kernel_normalisation``).
    n : int
        Nodes per axis; node ``j`` lies at ``-R + j 2R / (n - 1)``.
    row_offset : int
        The tile's first row ``i`` (``b``).
    table : wp.array2d(dtype=float)
        ``(n, n)``, written ``[i, j]`` for ``(a, b)`` = node ``(j, i)``.
    """
    i, j = wp.tid()
    i = i + row_offset
    step = 2.0 * radius / float(n - 1)
    a = -radius + float(j) * step
    b = -radius + float(i) * step
    rho2 = a * a + b * b
    r2 = radius * radius
    if rho2 >= r2:
        table[i, j] = 0.0
        return
    half = wp.sqrt(r2 - rho2)
    nodes = 256
    dz = 2.0 * half / float(nodes)
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    floor_value = wp.exp(-r2 * inv2s2)
    total = float(0.0)
    for m in range(nodes):
        z = -half + (float(m) + 0.5) * dz
        total += wp.exp(-(rho2 + z * z) * inv2s2) - floor_value
    table[i, j] = norm * total * dz


@wp.func
def voxel_index(sp: SplatParams, s: int, r: int, q: int) -> wp.vec3i:
    """(i, j, k) of the voxel at sheet ``s``, row ``r``, column ``q``.

    Parameters
    ----------
    sp : SplatParams
        The sheet, row and column axes.
    s, r, q : int
        Indices along the sheet, row and column axes.
    """
    idx = wp.vec3i(0, 0, 0)
    idx[sp.axis_sheet] = s
    idx[sp.axis_row] = r
    idx[sp.axis_col] = q
    return idx


@wp.func
def voxel_material(sp: SplatParams, field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float),
                   idx: wp.vec3i) -> wp.vec4:
    """Projections (MIP / MinIP): ``(s, 0, 0, 1)`` for a valid voxel, else all 0.

    Parameters
    ----------
    sp : SplatParams
        ``has_invalid``.
    field : wp.array3d(dtype=float)
        ``(nz, ny, nx)`` scalars.
    valid : wp.array3d(dtype=float)
        Their 0/1 validity (read only when ``sp.has_invalid``).
    idx : wp.vec3i
        The voxel ``(i, j, k)``.
    """
    if sp.has_invalid != 0:
        if valid[idx[2], idx[1], idx[0]] <= 0.0:
            return wp.vec4(0.0, 0.0, 0.0, 0.0)
    return wp.vec4(field[idx[2], idx[1], idx[0]], 0.0, 0.0, 1.0)


@wp.func
def voxel_classified(sp: SplatParams, tf: TFParams, field: wp.array3d(dtype=float),
                     valid: wp.array3d(dtype=float), gmag: wp.array3d(dtype=float), idx: wp.vec3i) -> wp.vec4:
    """What voxel ``idx`` throws: integrating models ``(kappa r, kappa g, kappa b, kappa)`` of
    ``classify_extinction_voxel`` (0 where invalid, as ``classify_extinction_kernel``); projections
    :func:`voxel_material`.

    Parameters
    ----------
    sp : SplatParams
        ``model`` and ``has_invalid``.
    tf : TFParams
        The transfer function.
    field : wp.array3d(dtype=float)
        ``(nz, ny, nx)`` scalars.
    valid : wp.array3d(dtype=float)
        Their 0/1 validity (read only when ``sp.has_invalid``).
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` (read only for a TF with gradient terms).
    idx : wp.vec3i
        The voxel ``(i, j, k)``.
    """
    if sp.model == MODEL_MIP or sp.model == MODEL_MINIP:
        return voxel_material(sp, field, valid, idx)
    if sp.has_invalid != 0:
        if valid[idx[2], idx[1], idx[0]] <= 0.0:
            return wp.vec4(0.0, 0.0, 0.0, 0.0)
    return classify_extinction_voxel(tf, field[idx[2], idx[1], idx[0]], gmag, idx[2], idx[1], idx[0])


@wp.kernel
def runs_kernel(sp: SplatParams, tf: TFParams, field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float),
                gmag: wp.array3d(dtype=float), s_offset: int, runs: wp.array2d(dtype=wp.vec2i)):
    """``runs[s, r]``: first and last column of row ``r`` of sheet ``s`` that can leave a footprint
    (``kappa > 0``, or a valid voxel for MIP / MinIP); ``(n_col, -1)`` when none: empty space skipped.

    Parameters
    ----------
    sp : SplatParams
        The model and the sheet / row / column axes.
    tf : TFParams
        The transfer function.
    field : wp.array3d(dtype=float)
        ``(nz, ny, nx)`` scalars.
    valid : wp.array3d(dtype=float)
        Their 0/1 validity (read only when ``sp.has_invalid``).
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` (read only for a TF with gradient terms).
    s_offset : int
        The tile's first sheet (one thread per sheet row).
    runs : wp.array2d(dtype=wp.vec2i)
        ``(n_sheet, n_row)``, written.
    """
    s, r = wp.tid()
    s = s + s_offset
    first = sp.n_col
    last = int(-1)
    for q in range(sp.n_col):
        if voxel_classified(sp, tf, field, valid, gmag, voxel_index(sp, s, r, q))[3] > 0.0:
            if first == sp.n_col:
                first = q
            last = q
    runs[s, r] = wp.vec2i(first, last)


@wp.kernel
def pack_kernel(sp: SplatParams, tf: TFParams, field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float),
                gmag: wp.array3d(dtype=float), runs: wp.array2d(dtype=wp.vec2i), run_start: wp.array2d(dtype=int),
                s_offset: int, packed: wp.array(dtype=wp.vec4)):
    """The classified voxels of every run, packed: ``packed[run_start[s, r] + q - first]`` is column ``q``
    of row ``r`` of sheet ``s`` for ``first <= q <= last`` (the transparent voxels inside a run too).

    Parameters
    ----------
    sp : SplatParams
        The model and the sheet / row / column axes.
    tf : TFParams
        The transfer function.
    field : wp.array3d(dtype=float)
        ``(nz, ny, nx)`` scalars.
    valid : wp.array3d(dtype=float)
        Their 0/1 validity (read only when ``sp.has_invalid``).
    gmag : wp.array3d(dtype=float)
        Per-voxel ``|grad f|`` (read only for a TF with gradient terms).
    runs : wp.array2d(dtype=wp.vec2i)
        ``runs_kernel``'s runs.
    run_start : wp.array2d(dtype=int)
        ``(n_sheet, n_row)`` offsets of the runs in ``packed`` (the exclusive prefix sum of their lengths).
    s_offset : int
        The tile's first sheet (one thread per sheet row).
    packed : wp.array(dtype=wp.vec4)
        The sum of the run lengths, written.
    """
    s, r = wp.tid()
    s = s + s_offset
    run = runs[s, r]
    start = run_start[s, r]
    for t in range(run[1] - run[0] + 1):
        packed[start + t] = voxel_classified(sp, tf, field, valid, gmag, voxel_index(sp, s, r, run[0] + t))


@wp.kernel
def pixel_rays_kernel(cam: CameraParams, inv_spacing: wp.vec3, helper: wp.vec3, axis_sheet: int,
                      width: int, perspective: int, ray_a: wp.vec3, ray_b: wp.vec3, ray_c: wp.vec3,
                      frames: int, pixel_offset: int, frame1: wp.array(dtype=wp.vec4), frame2: wp.array(dtype=wp.vec4),
                      scales: wp.array(dtype=wp.vec2), ray_scales: wp.array(dtype=wp.vec2)):
    """Per pixel: the index-space footprint frame ``e1, e2`` perpendicular to the ray, as
    ``frame1 = (e1, o . e1)``, ``frame2 = (e2, o . e2)``, and ``scales = (1 / |q|, |q_c| / |q|)`` (``o``
    the index-space ray origin, ``q`` the index-space direction, ``q_c`` its sheet-axis component).

    Parameters
    ----------
    cam : CameraParams
        The camera in volume-local coordinates.
    inv_spacing : wp.vec3
        ``1 / spacing`` per axis.
    helper : wp.vec3
        The unit axis least aligned with the central direction (the same ``e1, e2`` construction for
        every pixel).
    axis_sheet : int
        The sheet axis, 0, 1 or 2.
    width : int
        Image width in pixels.
    perspective : int
        Nonzero for a perspective camera.
    ray_a, ray_b, ray_c : wp.vec3
        The index-space pixel rays of ``SplatParams``.
    frames : int
        Nonzero: write ``frame1``, ``frame2`` and ``scales`` (the general kernel's); 0: ``ray_scales`` only
        (the sum kernel's; the same values).
    pixel_offset : int
        The tile's first pixel (flat index ``row * width + col``).
    frame1, frame2 : wp.array(dtype=wp.vec4)
        ``H * W`` frames, written (``frames`` nonzero; else unread, any length).
    scales : wp.array(dtype=wp.vec2)
        ``H * W`` values of ``scales``, written (``frames`` nonzero; else unread, any length).
    ray_scales : wp.array(dtype=wp.vec2)
        ``H * W`` values of ``(1 / |n|^2, 1 / |q|)``, ``n`` the ray direction of ``footprint_vectors``,
        written (one load per pixel for the radial footprints).
    """
    tid = wp.tid() + pixel_offset
    row = tid // width
    col = tid - row * width
    o, d = camera_ray(cam, row, col)
    oi = wp.cw_mul(o, inv_spacing)
    q = wp.cw_mul(d, inv_spacing)
    speed = wp.length(q)
    if frames != 0:
        qh = q / speed
        e1 = wp.normalize(wp.cross(qh, helper))
        e2 = wp.cross(qh, e1)
        frame1[tid] = wp.vec4(e1[0], e1[1], e1[2], wp.dot(oi, e1))
        frame2[tid] = wp.vec4(e2[0], e2[1], e2[2], wp.dot(oi, e2))
        scales[tid] = wp.vec2(1.0 / speed, wp.abs(qh[axis_sheet]))
    n = ray_c
    if perspective != 0:
        n = ray_a * (float(col) + 0.5) + ray_b * (float(row) + 0.5) + ray_c
    ray_scales[tid] = wp.vec2(1.0 / wp.dot(n, n), 1.0 / speed)


@wp.func
def table_lookup(table: wp.array2d(dtype=float), radius: float, scale: float, last: int, a: float, b: float) -> float:
    """The bilinear lookup of the 2-D footprint table (``footprint="bilinear"``) for an offset inside the radius.

    Parameters
    ----------
    table : wp.array2d(dtype=float)
        The footprint table, indexed ``[b, a]``.
    radius : float
        The kernel radius.
    scale : float
        ``sp.table_scale``, table cells per index unit.
    last : int
        ``table_n - 2``, the last cell.
    a, b : float
        The offset in voxel-index units, ``a^2 + b^2 < radius^2``.
    """
    x = (a + radius) * scale
    y = (b + radius) * scale
    i0 = wp.clamp(int(x), 0, last)
    j0 = wp.clamp(int(y), 0, last)
    fx = wp.clamp(x - float(i0), 0.0, 1.0)
    fy = wp.clamp(y - float(j0), 0.0, 1.0)
    t0 = wp.lerp(table[j0, i0], table[j0, i0 + 1], fx)
    t1 = wp.lerp(table[j0 + 1, i0], table[j0 + 1, i0 + 1], fx)
    return wp.lerp(t0, t1, fy)


@wp.func
def footprint_value(mode: int, table: wp.array2d(dtype=float), radial: wp.array(dtype=float), lookup: wp.vec4,
                    closed: wp.vec4, a: float, b: float, u: float) -> float:
    """The footprint ``T`` at kernel-plane offset ``(a, b)``, ``u = a^2 + b^2 < R^2``: the radial
    table (``mode`` 0), the closed form (1, ``splatting_footprint``) or the 2-D table (2).

    Parameters
    ----------
    mode : int
        ``SplatParams.footprint``.
    table : wp.array2d(dtype=float)
        The 2-D footprint table, indexed ``[b, a]``.
    radial : wp.array(dtype=float)
        The radial table over ``u``.
    lookup : wp.vec4
        ``(R, table_scale, radial_scale, 0)``.
    closed : wp.vec4
        ``(R^2, k, N, E)`` of the closed form.
    a, b : float
        The offset in voxel-index units.
    u : float
        ``a^2 + b^2``.
    """
    if mode == 0:
        return footprint_radial(radial, lookup[2], radial.shape[0] - 2, u)
    if mode == 1:
        return footprint_exact(closed[0], closed[1], closed[2], closed[3], u)
    return table_lookup(table, lookup[0], lookup[1], table.shape[0] - 2, a, b)


@wp.func
def face_weight(index: int, n: int) -> float:
    """Trapezoid weight: 1/2 on the first and last voxel plane of an axis.

    Parameters
    ----------
    index : int
        The voxel's index along the axis.
    n : int
        Voxels along the axis.
    """
    if index == 0 or index == n - 1:
        return 0.5
    return 1.0


@wp.func
def column_range(sp: SplatParams, base: wp.vec3, lo: float, hi: float) -> wp.vec2i:
    """Columns ``q`` of the voxel row ``p = base + q e_col`` whose projected row coordinate lies in
    ``[lo, hi]``: two linear inequalities in homogeneous coordinates (``w > 0``), widened by one voxel.

    Parameters
    ----------
    sp : SplatParams
        The projection rows ``proj_y``, ``proj_w`` and the column axis.
    base : wp.vec3
        The index of the row's column 0.
    lo, hi : float
        The range of projected row coordinates, in pixels.

    Returns
    -------
    wp.vec2i
        ``(first, last)`` clamped to ``[0, n_col - 1]``; ``(1, 0)`` when empty.
    """
    ay = sp.proj_y[0] * base[0] + sp.proj_y[1] * base[1] + sp.proj_y[2] * base[2] + sp.proj_y[3]
    aw = sp.proj_w[0] * base[0] + sp.proj_w[1] * base[1] + sp.proj_w[2] * base[2] + sp.proj_w[3]
    by = sp.proj_y[sp.axis_col]
    bw = sp.proj_w[sp.axis_col]
    q_lo = float(0.0)
    q_hi = float(sp.n_col - 1)
    # y_h - lo w >= 0  and  hi w - y_h >= 0, each c0 + q c1 >= 0
    for side in range(2):
        c0 = ay - lo * aw
        c1 = by - lo * bw
        if side == 1:
            c0 = hi * aw - ay
            c1 = hi * bw - by
        if wp.abs(c1) < 1.0e-12:
            if c0 < 0.0:
                return wp.vec2i(1, 0)
        elif c1 > 0.0:
            q_lo = wp.max(q_lo, -c0 / c1 - 1.0)
        else:
            q_hi = wp.min(q_hi, -c0 / c1 + 1.0)
    if q_hi < q_lo:
        return wp.vec2i(1, 0)
    return wp.vec2i(int(wp.ceil(q_lo)), int(wp.floor(q_hi)))


@wp.func
def project_voxel(sp: SplatParams, proj_x: wp.vec3, proj_y: wp.vec3, proj_w: wp.vec3, p: wp.vec3) -> wp.vec4:
    """The projected centre ``(px, py)`` of voxel ``p`` and its footprint's half extents ``(ex, ey)`` in
    pixels: the set-up of ``splat_kernel`` (``splatting_sum_kernel.splat_sum_kernel`` computes it one
    voxel ahead).

    Parameters
    ----------
    sp : SplatParams
        The projection rows' last entries, ``extent``, and the perspective terms ``rho``, ``focal``, ``center``.
    proj_x, proj_y, proj_w : wp.vec3
        The first three entries of ``sp.proj_x``, ``sp.proj_y``, ``sp.proj_w``.
    p : wp.vec3
        The voxel's index.

    Returns
    -------
    wp.vec4
        ``(px, py, ex, ey)``.
    """
    xh = wp.dot(proj_x, p) + sp.proj_x[3]
    yh = wp.dot(proj_y, p) + sp.proj_y[3]
    wh = wp.dot(proj_w, p) + sp.proj_w[3]
    px = xh / wh
    py = yh / wh
    ex = sp.extent[0]
    ey = sp.extent[1]
    if sp.perspective != 0:  # the bound of the projected kernel sphere (radius rho at depth wh)
        ex = sp.rho * (sp.focal + wp.abs(px - sp.center[0])) / (wh - sp.rho)
        ey = sp.rho * (sp.focal + wp.abs(py - sp.center[1])) / (wh - sp.rho)
    return wp.vec4(px, py, ex, ey)


@wp.kernel
def splat_kernel(sp: SplatParams, tf: TFParams, packed: wp.array(dtype=wp.vec4),
                 run_start: wp.array2d(dtype=int), field: wp.array3d(dtype=float), valid: wp.array3d(dtype=float),
                 table: wp.array2d(dtype=float), radial: wp.array(dtype=float), runs: wp.array2d(dtype=wp.vec2i),
                 frame1: wp.array(dtype=wp.vec4), frame2: wp.array(dtype=wp.vec4), scales: wp.array(dtype=wp.vec2),
                 ray_scales: wp.array(dtype=wp.vec2), band_offset: int, sheet: wp.array(dtype=wp.vec4),
                 touched: wp.array(dtype=wp.vec2i),
                 out_rgba: wp.array(dtype=wp.vec4), out_scalar: wp.array(dtype=float), best: wp.array(dtype=float),
                 splats: wp.array(dtype=int), footprints: wp.array(dtype=int), evaluations: wp.array(dtype=int)):
    """One thread per band of image rows: every sheet's voxels are splatted onto the band's pixels.

    Parameters
    ----------
    sp : SplatParams
        The per-render settings and geometry.
    tf : TFParams
        The transfer function (classifies the projections' result).
    packed : wp.array(dtype=wp.vec4)
        The integrating models' classified runs (``pack_kernel``; a dummy for projections).
    run_start : wp.array2d(dtype=int)
        Their offsets per sheet row (a dummy for projections).
    field : wp.array3d(dtype=float)
        ``(nz, ny, nx)`` scalars (read by the projections).
    valid : wp.array3d(dtype=float)
        Their 0/1 validity (read only when ``sp.has_invalid``).
    table : wp.array2d(dtype=float)
        The 2-D footprint table (``footprint="bilinear"``).
    radial : wp.array(dtype=float)
        The radial footprint table (``footprint="table"``).
    runs : wp.array2d(dtype=wp.vec2i)
        Visible column runs per sheet row (``runs_kernel``).
    frame1, frame2 : wp.array(dtype=wp.vec4)
        Per pixel the footprint frame ``(e1, o . e1)``, ``(e2, o . e2)`` (``pixel_rays_kernel``).
    scales : wp.array(dtype=wp.vec2)
        Per pixel ``(1 / |q|, |q_c| / |q|)``.
    ray_scales : wp.array(dtype=wp.vec2)
        Per pixel ``(1 / |n|^2, 1 / |q|)`` (``footprint_vectors``; the radial footprints).
    band_offset : int
        The tile's first band (``sp.band`` rows each).
    sheet : wp.array(dtype=wp.vec4)
        ``H * W`` sheet-buffer scratch.
    touched : wp.array(dtype=wp.vec2i)
        ``H`` scratch: per image row the columns the current sheet's footprints reached.
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels.
    out_scalar : wp.array(dtype=float)
        ``H * W`` projected scalars, NaN where none (projections only; else a dummy).
    best : wp.array(dtype=float)
        ``H * W`` running extreme of the projections (scratch; else a dummy).
    splats, footprints, evaluations : wp.array(dtype=int)
        Per band: voxels thrown (each counted in the band of its centre row), footprint pieces, and
        footprint evaluations at pixels.
    """
    band = wp.tid() + band_offset
    r0 = band * sp.band
    r1 = wp.min(r0 + sp.band, sp.height) - 1
    projection = sp.model == MODEL_MIP or sp.model == MODEL_MINIP
    use_sheet = sp.sheet_buffer != 0 or projection
    terminating = sp.termination <= 1.0
    summing = use_sheet and not projection and not terminating  # the plain sheet sum: the lean loop
    W = sp.width
    for pix in range(r0 * W, (r1 + 1) * W):
        out_rgba[pix] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        sheet[pix] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        if projection:
            out_scalar[pix] = wp.nan
            best[pix] = 0.0
    for row in range(r0, r1 + 1):
        touched[row] = wp.vec2i(W, -1)
    band_pixels = (r1 - r0 + 1) * W
    opaque = int(0)
    count = int(0)  # footprints thrown onto this band
    thrown = int(0)  # voxels, each counted in one band only
    clipping = sp.clip.count > 0 or sp.clip.cropped != 0
    evals = int(0)
    radius = sp.radius
    r2 = radius * radius
    mode = sp.footprint
    radial_scale = sp.radial_scale
    radial_last = radial.shape[0] - 2
    radial_u = mode != 2  # u from footprint_vectors; the 2-D table needs a and b from the pixel frames
    lookup = wp.vec4(radius, sp.table_scale, sp.radial_scale, 0.0)
    closed = wp.vec4(r2, sp.kernel_k, sp.kernel_norm, sp.kernel_floor)
    termination = sp.termination
    proj_x = wp.vec3(sp.proj_x[0], sp.proj_x[1], sp.proj_x[2])
    proj_y = wp.vec3(sp.proj_y[0], sp.proj_y[1], sp.proj_y[2])
    proj_w = wp.vec3(sp.proj_w[0], sp.proj_w[1], sp.proj_w[2])
    for n in range(sp.n_sheet):
        if opaque >= band_pixels:
            break  # every pixel of the band is opaque: nothing behind can show
        s = sp.sheet_first + n * sp.sheet_step
        w_sheet = face_weight(s, sp.n_sheet)
        for rr in range(sp.n_row):
            r = sp.row_first + rr * sp.row_step
            run = runs[s, r]
            if run[0] > run[1]:
                continue  # transparent row: skipped
            base_i = voxel_index(sp, s, r, 0)
            base = wp.vec3(float(base_i[0]), float(base_i[1]), float(base_i[2]))
            cols = column_range(sp, base, float(r0) + 0.5 - sp.extent[1], float(r1) + 0.5 + sp.extent[1])
            q_lo = wp.max(cols[0], run[0])
            q_hi = wp.min(cols[1], run[1])
            if q_lo > q_hi:
                continue
            start = int(0)
            if not projection:
                start = run_start[s, r] - run[0]
            w_row = face_weight(r, sp.n_row)
            for t in range(q_hi - q_lo + 1):
                q = q_lo + t
                if sp.col_step < 0:
                    q = q_hi - t
                idx = voxel_index(sp, s, r, q)
                mat = wp.vec4(0.0, 0.0, 0.0, 0.0)
                if projection:
                    mat = voxel_material(sp, field, valid, idx)
                else:
                    mat = packed[start + q]
                if mat[3] <= 0.0:
                    continue
                p = wp.vec3(float(idx[0]), float(idx[1]), float(idx[2]))
                if clipping:
                    if not clip_keeps(sp.clip, p):
                        continue
                projected = project_voxel(sp, proj_x, proj_y, proj_w, p)
                px = projected[0]
                py = projected[1]
                ex = projected[2]
                ey = projected[3]
                ra = wp.max(r0, int(wp.ceil(py - ey - 0.5)))
                rb = wp.min(r1, int(wp.floor(py + ey - 0.5)))
                ca = wp.max(0, int(wp.ceil(px - ex - 0.5)))
                cb = wp.min(W - 1, int(wp.floor(px + ex - 0.5)))
                if ra > rb or ca > cb:
                    continue
                # Count each voxel once: in the band holding its (clamped) centre row
                centre_row = wp.clamp(int(wp.floor(py)), 0, sp.height - 1)
                if centre_row >= r0 and centre_row <= r1:
                    thrown += 1
                weight = w_sheet * w_row * face_weight(q, sp.n_col)
                if projection:
                    weight = w_row * face_weight(q, sp.n_col)  # in-plane coverage only
                count += 1
                c1 = wp.vec3(0.0, 0.0, 0.0)
                c2 = wp.vec3(0.0, 0.0, 0.0)
                spans = sp.spans != 0 and cb - ca + 1 >= sp.span_min_width
                if spans:
                    c1, c2 = span_conic(sp.perspective, sp.ray_o, sp.ray_a, sp.ray_b, sp.ray_c, sp.span_r2, p, px, py)
                    rows = span_rows(c1, c2, py, ra, rb)
                    ra = rows[0]
                    rb = rows[1]
                m0 = wp.vec3(0.0, 0.0, 0.0)
                ap = wp.vec3(0.0, 0.0, 0.0)
                bp = wp.vec3(0.0, 0.0, 0.0)
                if radial_u:
                    m0, ap, bp = footprint_vectors(sp.perspective, sp.ray_o, sp.ray_a, sp.ray_b, sp.ray_c, p, px, py)
                weighted = weight * mat  # (w kappa c, w kappa) of the fast sheet sum
                color = wp.vec3(0.0, 0.0, 0.0)
                if not use_sheet:
                    color = wp.vec3(mat[0], mat[1], mat[2]) / mat[3]  # per splat: the voxel's colour
                for row in range(ra, rb + 1):
                    c_lo = ca
                    c_hi = cb
                    if spans:
                        span = span_columns(c1, c2, px, float(row) + 0.5 - py, ca, cb)
                        c_lo = span[0]
                        c_hi = span[1]
                    if c_lo > c_hi:
                        continue
                    if use_sheet:
                        reach = touched[row]
                        touched[row] = wp.vec2i(wp.min(reach[0], c_lo), wp.max(reach[1], c_hi))
                    row_pix = row * W
                    v_row = m0 + bp * (float(row) + 0.5 - py)
                    x0 = 0.5 - px
                    if summing and mode == 0:  # the default: radial table, no pixel frames, no dispatch
                        evals += c_hi - c_lo + 1
                        for col in range(c_lo, c_hi + 1):
                            pix = row_pix + col
                            v = v_row + ap * (float(col) + x0)
                            rs = ray_scales[pix]
                            u = wp.dot(v, v) * rs[0]
                            if u < r2:
                                length = footprint_radial(radial, radial_scale, radial_last, u) * rs[1]
                                sheet[pix] = sheet[pix] + length * weighted
                        continue
                    if summing:
                        evals += c_hi - c_lo + 1
                        for col in range(c_lo, c_hi + 1):
                            pix = row_pix + col
                            a = float(0.0)
                            b = float(0.0)
                            u = float(0.0)
                            inv_speed = float(0.0)
                            if radial_u:
                                v = v_row + ap * (float(col) + x0)
                                rs = ray_scales[pix]
                                u = wp.dot(v, v) * rs[0]
                                inv_speed = rs[1]
                            else:
                                f1 = frame1[pix]
                                f2 = frame2[pix]
                                a = wp.dot(p, wp.vec3(f1[0], f1[1], f1[2])) - f1[3]
                                b = wp.dot(p, wp.vec3(f2[0], f2[1], f2[2])) - f2[3]
                                u = a * a + b * b
                                inv_speed = scales[pix][0]
                            if u < r2:
                                f = weight * footprint_value(mode, table, radial, lookup, closed, a, b, u)
                                length = f * inv_speed  # the footprint's line integral in world units
                                sheet[pix] = sheet[pix] + length * mat
                        continue
                    for col in range(c_lo, c_hi + 1):
                        pix = row_pix + col
                        acc = out_rgba[pix]
                        if acc[3] >= termination:
                            continue
                        evals += 1
                        a = float(0.0)
                        b = float(0.0)
                        u = float(0.0)
                        if radial_u:
                            v = v_row + ap * (float(col) + x0)
                            u = wp.dot(v, v) * ray_scales[pix][0]
                        else:
                            f1 = frame1[pix]
                            f2 = frame2[pix]
                            a = wp.dot(p, wp.vec3(f1[0], f1[1], f1[2])) - f1[3]
                            b = wp.dot(p, wp.vec3(f2[0], f2[1], f2[2])) - f2[3]
                            u = a * a + b * b
                        if u >= r2:
                            continue
                        f = weight * footprint_value(mode, table, radial, lookup, closed, a, b, u)
                        if projection:
                            sheet[pix] = sheet[pix] + wp.vec4(f * mat[0], f, 0.0, 0.0)
                        else:
                            length = f * scales[pix][0]  # the footprint's line integral in world units
                            if use_sheet:
                                sheet[pix] = sheet[pix] + length * mat
                            else:
                                acc = composite_model(acc, color, opacity(mat[3] * length), sp.model,
                                                      sp.front_to_back)
                                out_rgba[pix] = acc
                                if acc[3] >= termination:
                                    opaque += 1
        if not use_sheet:
            continue
        # Composite the sheet buffer of this band (projections: fold its normalised value)
        for row in range(r0, r1 + 1):
            reach = touched[row]
            if reach[0] > reach[1]:
                continue
            touched[row] = wp.vec2i(W, -1)
            for col in range(reach[0], reach[1] + 1):
                pix = row * W + col
                buf = sheet[pix]
                if projection:
                    if buf[1] * scales[pix][1] >= 0.5:
                        found = int(0)
                        if out_rgba[pix][3] > 0.0:
                            found = 1
                        value, found = fold_extreme(best[pix], found, buf[0] / buf[1], sp.model)
                        best[pix] = value
                        out_rgba[pix] = wp.vec4(0.0, 0.0, 0.0, 1.0)  # marks "found" until classified
                elif buf[3] > 0.0:
                    acc = out_rgba[pix]
                    color = wp.vec3(buf[0], buf[1], buf[2]) / buf[3]
                    acc = composite_model(acc, color, opacity(buf[3]), sp.model, sp.front_to_back)
                    if acc[3] >= termination and out_rgba[pix][3] < termination:
                        opaque += 1
                    out_rgba[pix] = acc
                sheet[pix] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    if projection:
        for pix in range(r0 * W, (r1 + 1) * W):
            if out_rgba[pix][3] > 0.0:
                out_rgba[pix] = projection_rgba(tf, best[pix])
                out_scalar[pix] = best[pix]
    splats[band] = thrown
    footprints[band] = count
    evaluations[band] = evals
