"""The ray-casting kernel (Levoy 1988; Drebin, Carpenter & Hanrahan 1988; Max 1995).

One thread per pixel marches its ray through the box on the global segment grid of
``docs/integrator.md``: boundaries at ``j * step`` along the ray, partial first and last segments,
exact opacity ``1 - exp(-kappa l)`` per segment (``ray_interval``: the ray clipped to the box, cut
at the clipping planes, its grid shifted by the pixel's jitter). The optical model decides what is accumulated;
the shared ``@wp.func``s of ``warpvol.kernels`` do the sampling, classification, compositing and
shading.

With ``RayParams.segment_range`` set, a ray marches only the global segment indices
``[lo, hi)`` given per pixel in ``seg_range`` (one brick of a sort-last render,
``warpvol.distributed``); the ray is still clipped to the box ``vol.box_lo ... vol.box_hi`` of the
whole volume, so every brick cuts the same segments as a single render.

With ``RayParams.geometry`` set, each ray ends at ``min(t_out, t_stop[pixel])``, the depth of an
opaque mesh (``geometry=``); the partial last segment keeps its true length, and the launcher
composites the mesh behind what the ray gathered.
"""

import warp as wp

from ..kernels.classification import (PreintParams, StepTableParams, TFParams, extinction, opacity, preint_segment,
                                      step_table_lookup, tf_eval, tf_eval_gradient)
from ..kernels.compositing import composite_premultiplied
from ..kernels.constants import (CLASS_PRE, CLASS_PREINTEGRATED, COMPOSITE_BACK_TO_FRONT, MODEL_ABSORPTION,
                                 MODEL_AVERAGE, MODEL_EMISSION, MODEL_EMISSION_ABSORPTION, MODEL_ISOSURFACE,
                                 MODEL_MINIP, MODEL_MIP, MODEL_SCATTERING, MODEL_ADDITIVE, MODEL_ATTENUATED_MIP, MODEL_MIDA,
                                 SKIP_EMPTY_FLAGS, SKIP_MINIP, SKIP_MIP, SKIP_NONE, BISECTION_STEPS, SHADOW_DEPTH_CUTOFF, SKIP_MARGIN)
from ..kernels.geometry import CameraParams, camera_ray, clip_span, pixel_in_blocks, pixel_jitter, ray_box
from ..kernels.optical_models import (composite_mida, composite_model, composite_post_sample, fold_extreme,
                                     mida_beta, normalized_scalar, projection_rgba)
from ..kernels.macrocells import MacroCellParams, cell_bound, cell_of
from ..kernels.sampling import (VolumeParams, gradient, index_on_ray, sample_classified, sample_field, sample_scalar,
                                sample_world, shading_gradient)
from ..kernels.shading import ShadingParams, half_vector, shade_half
from .ray_interval import RayParams, ray_in_volume, ray_interval  # noqa: F401 (ray_in_volume: its old home)

# Rendering needs no adjoints: skip generating them (halves the compile time)
wp.set_module_options({"enable_backward": False})


@wp.func
def shadow_transmittance(vol: VolumeParams, tf: TFParams, rp: RayParams, x: wp.vec3) -> float:
    """``T_L = exp(-int kappa)`` from ``x`` toward the light to the box exit (midpoint rule).

    Parameters
    ----------
    vol : VolumeParams
        The volume in the kernel frame (``box_lo ... box_hi`` is the clip box).
    tf : TFParams
        The transfer function.
    rp : RayParams
        ``rp.light`` (unit, toward the light), ``rp.shadow_step`` (world units) and ``rp.interpolation``.
    x : wp.vec3
        The sample point in the kernel frame.

    Returns
    -------
    float
        The transmittance in [0, 1]; the march stops once the optical depth passes
        ``SHADOW_DEPTH_CUTOFF``.
    """
    span = ray_box(x, rp.light, vol.box_lo, vol.box_hi)
    t_end = span[1]
    if rp.clip.count > 0:
        t_end = clip_span(rp.clip, x, rp.light, span[0], span[1])[1]  # clipped material casts no shadow
    tau = float(0.0)
    i = int(0)
    while float(i) * rp.shadow_step < t_end and tau < SHADOW_DEPTH_CUTOFF:
        a = float(i) * rp.shadow_step
        e = wp.min(a + rp.shadow_step, t_end)
        xs = x + (0.5 * (a + e)) * rp.light
        sm = sample_world(vol, xs, rp.interpolation)
        if sm[1] > 0.0:
            a_unit = float(0.0)
            if tf.gradient_mode != 0:
                a_unit = tf_eval_gradient(tf, sm[0], wp.length(gradient(vol, xs, rp.interpolation, rp.gradient)))[3]
            else:
                a_unit = tf_eval(tf, sm[0])[3]
            tau += sm[1] * extinction(a_unit, tf.inv_unit_distance) * (e - a)
        i += 1
    return wp.exp(-tau)


@wp.func
def skip_target(vol: VolumeParams, mc: MacroCellParams, c: wp.vec3i, p0: wp.vec3, inv_dp: wp.vec3,
                h: float, inv_h: float, forward: int) -> int:
    """Segment index bounding the run of segments inside cell ``c`` (ray ``p0 + t dp`` in index space).

    Forward: ``floor(t_exit / h)``, the first segment that may leave the cell. Backward:
    ``ceil(t_enter / h)``, the lowest segment whose start lies in the cell. A small margin keeps
    rounding on the safe (non-skipping) side.

    Parameters
    ----------
    vol : VolumeParams
        The volume (its last voxel index per axis).
    mc : MacroCellParams
        The macro-cell grid.
    c : wp.vec3i
        The cell.
    p0 : wp.vec3
        The ray origin in voxel-index space.
    inv_dp : wp.vec3
        ``1 / dp`` of the index-space direction (0 on parallel axes).
    h : float
        The segment length (``step``), world units.
    inv_h : float
        ``1 / h``.
    forward : int
        Nonzero for a front-to-back march, 0 for back to front.
    """
    t = cell_bound(mc, vol, c, p0, inv_dp, forward)
    if forward != 0:
        t_exit = t - SKIP_MARGIN * (wp.abs(t) + h)
        return int(wp.floor(t_exit * inv_h))
    t_enter = t + SKIP_MARGIN * (wp.abs(t) + h)
    return int(wp.ceil(t_enter * inv_h))


@wp.kernel
def raycast_kernel(cam: CameraParams, vol: VolumeParams, tf: TFParams, st: StepTableParams, pre: PreintParams,
                   mc: MacroCellParams, sh: ShadingParams, rp: RayParams, seg_range: wp.array(dtype=wp.vec2i),
                   t_stop: wp.array(dtype=float), ray_offset: int, row_first: int, row_count: int, block: int, out_rgba: wp.array(dtype=wp.vec4),
                   out_scalar: wp.array(dtype=float), out_depth: wp.array(dtype=float),
                   out_samples: wp.array(dtype=int)):
    """One ray per thread: every optical model, classification, compositing order and shading.

    Parameters
    ----------
    cam : CameraParams
        The camera in the kernel frame (``scene_params.camera_params``).
    vol : VolumeParams
        The volume (``scene_params.volume_params``); rays are clipped to ``vol.box_lo ... vol.box_hi``.
    tf : TFParams
        The transfer function.
    st : StepTableParams
        The step table of post-classified emission-absorption and absorption (``size == 0``: none).
    pre : PreintParams
        The pre-integration table (a dummy unless ``classification="preintegrated"``).
    mc : MacroCellParams
        The macro-cell grid and skip mode.
    sh : ShadingParams
        Blinn-Phong shading (``sh.enabled``; always set for the isosurface model).
    rp : RayParams
        The per-render settings.
    seg_range : wp.array(dtype=wp.vec2i)
        Per pixel the global segments ``[lo, hi)`` to march when ``rp.segment_range`` is set (a brick);
        else a 1-element dummy.
    t_stop : wp.array(dtype=float)
        Per pixel the distance at which the ray ends (an opaque mesh's depth, ``inf`` for none) when
        ``rp.geometry`` is set; else a 1-element dummy.
    ray_offset : int
        The tile's first ray: thread ``q`` casts ray ``q + ray_offset`` of the visiting order.
    row_first, row_count : int
        The image rows cast (all of them, or a brick's rows).
    block : int
        Rays are cast in ``block`` x ``block`` squares of pixels (``geometry.pixel_in_blocks``).
    out_rgba : wp.array(dtype=wp.vec4)
        ``H * W`` premultiplied pixels, indexed ``row * W + col``.
    out_scalar : wp.array(dtype=float)
        The projected scalar per pixel (``mip``, ``minip``, ``average``, ``attenuated_mip``; NaN
        where none), or ``additive``'s opacity-weighted scalar sum (NaN where the ray misses the box).
    out_depth : wp.array(dtype=float)
        The distance along the ray to the isosurface hit; ``inf`` for a miss.
    out_samples : wp.array(dtype=int)
        Samples counted per pixel: the view ray's reconstructions of the field (isosurface
        bisection included; the lookups of gradients and shadow rays are not counted).

    Notes
    -----
    Only the pixels of the launched rows are written.
    """
    # Rays in squares of pixels (cache reuse); every output is indexed by the pixel
    pixel = pixel_in_blocks(wp.tid() + ray_offset, row_first, row_count, cam.width, block)
    row = pixel[0]
    col = pixel[1]
    tid = row * cam.width + col
    o0, d = camera_ray(cam, row, col)
    half = half_vector(sh, -d)  # the highlight's half vector, once per ray
    o, p0, dp, inv_dp, t_in, t_out, shift = ray_interval(vol, rp, o0, d, row, col)
    if rp.geometry != 0:
        t_out = wp.min(t_out, t_stop[tid] - shift)  # an opaque mesh ends the ray (exact cut)
    out_rgba[tid] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    out_scalar[tid] = wp.nan
    out_depth[tid] = wp.inf
    out_samples[tid] = 0
    if t_out <= t_in:
        return

    h = rp.step
    inv_h = 1.0 / h
    j_first = int(wp.floor(t_in / h))
    j_last = int(wp.ceil(t_out / h)) - 1
    if rp.segment_range != 0:
        # One brick of a sort-last render: the global segments [lo, hi) whose midpoints it owns
        owned = seg_range[tid]
        j_first = wp.max(j_first, owned[0])
        j_last = wp.min(j_last, owned[1] - 1)
    model = rp.model
    forward = int(1)
    if rp.compositing == COMPOSITE_BACK_TO_FRONT:
        forward = 0
    preintegrated = rp.classification == CLASS_PREINTEGRATED

    acc = wp.vec4(0.0, 0.0, 0.0, 0.0)  # premultiplied colour and alpha
    emitted = wp.vec3(0.0, 0.0, 0.0)  # emission-only sum
    best = float(0.0)  # mip / minip running extreme
    found = int(0)
    avg_sum = float(0.0)
    avg_weight = float(0.0)
    depth_n = float(0.0)  # attenuated_mip: int s_n dt / unit_distance in front
    run_max = float(0.0)  # mida: running maximum of s_n
    samples = int(0)
    # Carried end-point sample for pre-integration (shared by neighbouring segments)
    carry_s = float(0.0)
    carry_m = float(0.0)
    carry_ok = int(0)
    # Isosurface chain: previous sample
    prev_t = t_in
    prev_s = float(0.0)
    prev_ok = int(0)
    hit = int(0)
    hit_t = float(0.0)

    if model == MODEL_ISOSURFACE:
        sm0 = sample_scalar(vol, index_on_ray(vol, p0, dp, t_in), rp.interpolation)
        samples += 1
        if sm0[1] > 0.0:
            prev_s = sm0[0]
            prev_ok = 1

    j = j_first
    known_until = j_first  # forward: segments < known_until lie in a cell known to be non-empty
    if forward == 0:
        j = j_last
        known_until = j_last + 1  # backward: segments >= known_until do
    while j >= j_first and j <= j_last:
        a = wp.max(float(j) * h, t_in)
        e = wp.min(float(j + 1) * h, t_out)
        length = e - a
        if length <= 0.0:
            if forward != 0:
                j += 1
            else:
                j -= 1
            continue
        tm = 0.5 * (a + e)

        # Empty-space skipping: jump over macro cells that cannot change the result. With fixed
        # empty flags a cell found non-empty is not looked up again until the ray leaves it.
        in_known_cell = (forward != 0 and j < known_until) or (forward == 0 and j >= known_until)
        if mc.mode != SKIP_NONE and model != MODEL_ISOSURFACE and not in_known_cell:
            t_test = tm
            if preintegrated:
                t_test = a
                if forward == 0:
                    t_test = e
            c = cell_of(mc, index_on_ray(vol, p0, dp, t_test))
            skip = False
            if mc.mode == SKIP_EMPTY_FLAGS:
                skip = mc.empty[c[2], c[1], c[0]] != wp.uint8(0)
            elif mc.mode == SKIP_MIP:
                skip = found != 0 and mc.minmax[c[2], c[1], c[0]][1] <= best
            elif mc.mode == SKIP_MINIP:
                skip = found != 0 and mc.minmax[c[2], c[1], c[0]][0] >= best
            if mc.mode == SKIP_EMPTY_FLAGS and not skip:
                known_until = skip_target(vol, mc, c, p0, inv_dp, h, inv_h, forward)
            if skip:
                target = skip_target(vol, mc, c, p0, inv_dp, h, inv_h, forward)
                if forward != 0:
                    if preintegrated:
                        if target > j:
                            j = target
                            carry_ok = 0
                            continue
                    else:
                        j = wp.max(j + 1, target)
                        continue
                else:
                    if preintegrated:
                        if target <= j:
                            j = target - 1
                            carry_ok = 0
                            continue
                    else:
                        j = wp.min(j - 1, target - 1)
                        continue

        if preintegrated:
            # Segment from its front scalar to its back scalar, looked up in the table
            t_near = a
            t_far = e
            if forward == 0:
                t_near = e
                t_far = a
            if carry_ok == 0:
                smn = sample_scalar(vol, index_on_ray(vol, p0, dp, t_near), rp.interpolation)
                samples += 1
                carry_s = smn[0]
                carry_m = smn[1]
            smf = sample_scalar(vol, index_on_ray(vol, p0, dp, t_far), rp.interpolation)
            samples += 1
            s_near = carry_s
            m_near = carry_m
            carry_s = smf[0]
            carry_m = smf[1]
            carry_ok = 1
            s_front = s_near
            s_back = smf[0]
            m_front = m_near
            m_back = smf[1]
            if forward == 0:
                s_front = smf[0]
                s_back = s_near
                m_front = smf[1]
                m_back = m_near
            smm = sample_scalar(vol, index_on_ray(vol, p0, dp, tm), rp.interpolation)
            samples += 1
            # Two pre-integrated halves through the midpoint sample (the chord's error, preint_segment)
            seg = preint_segment(pre, tf, s_front, m_front, smm[0], smm[1], s_back, m_back, length)
            if seg[3] > 0.0:
                if model == MODEL_ABSORPTION:
                    seg = wp.vec4(0.0, 0.0, 0.0, seg[3])
                elif sh.enabled != 0 and seg[3] > 0.0:
                    g = shading_gradient(vol, o + tm * d, rp.interpolation, rp.gradient)
                    lit = shade_half(sh, wp.vec3(seg[0], seg[1], seg[2]) / seg[3], g, half) * seg[3]
                    seg = wp.vec4(lit[0], lit[1], lit[2], seg[3])
                acc = composite_premultiplied(acc, seg, forward)
        else:
            x = o + tm * d  # world point: shading and shadow rays only
            p = index_on_ray(vol, p0, dp, tm)
            full = int(float(j) * h >= t_in and float(j + 1) * h <= t_out)  # length exactly the step
            if rp.classification == CLASS_PRE:
                cls = sample_classified(vol, p, rp.interpolation)
                samples += 1
                alpha_unit = cls[3]
                if alpha_unit > 0.0:
                    kappa = extinction(alpha_unit, tf.inv_unit_distance)
                    alpha = opacity(kappa * length)
                    color = wp.vec3(cls[0], cls[1], cls[2]) / alpha_unit
                    if sh.enabled != 0:
                        color = shade_half(sh, color, shading_gradient(vol, x, rp.interpolation, rp.gradient), half)
                    if model == MODEL_EMISSION:
                        emitted = emitted + color * (kappa * length)
                    else:
                        acc = composite_model(acc, color, alpha, model, forward)
            else:
                sm = sample_field(vol, p, rp.interpolation)  # INTERP_LABELS: label indicator
                samples += 1
                s = sm[0]
                m = sm[1]
                if model == MODEL_MIP or model == MODEL_MINIP:
                    if m > 0.0:
                        best, found = fold_extreme(best, found, s, model)
                elif model == MODEL_AVERAGE:
                    avg_sum += m * length * s
                    avg_weight += m * length
                elif model == MODEL_ADDITIVE:
                    if m > 0.0:
                        rgba = tf_eval(tf, s)
                        w = m * rgba[3] * length * tf.inv_unit_distance
                        emitted = emitted + wp.vec3(rgba[0], rgba[1], rgba[2]) * w
                        avg_sum += w * s
                elif model == MODEL_ATTENUATED_MIP:
                    if m > 0.0:
                        # v = s_n exp(-attenuation (depth in front + the half segment before the midpoint))
                        sn = normalized_scalar(tf, s)
                        w = m * sn * length * tf.inv_unit_distance
                        v = sn * wp.exp(-rp.attenuation * (depth_n + 0.5 * w))
                        depth_n += w
                        if found == 0 or v > best:
                            best = v
                            found = 1
                elif model == MODEL_MIDA:
                    if m > 0.0:
                        sn = normalized_scalar(tf, s)
                        beta = mida_beta(wp.max(sn - run_max, 0.0), rp.gamma)
                        run_max = wp.max(run_max, sn)
                        best, found = fold_extreme(best, found, s, MODEL_MIP)
                        rgba = tf_eval(tf, s)
                        alpha = opacity(m * extinction(rgba[3], tf.inv_unit_distance) * length)
                        acc = composite_mida(acc, wp.vec3(rgba[0], rgba[1], rgba[2]), alpha, beta)
                elif model == MODEL_ISOSURFACE:
                    if m > 0.0:
                        if prev_ok != 0 and (s >= rp.iso_value) != (prev_s >= rp.iso_value):
                            hit = 1
                            hit_t = tm
                        else:
                            prev_t = tm
                            prev_s = s
                            prev_ok = 1
                    else:
                        prev_ok = 0
                    if hit != 0:
                        break
                    # Skip cells that cannot hold the level; keep the chain exact
                    if mc.mode == SKIP_EMPTY_FLAGS:
                        c = cell_of(mc, p)
                        if mc.empty[c[2], c[1], c[0]] != wp.uint8(0):
                            target = skip_target(vol, mc, c, p0, inv_dp, h, inv_h, 1)
                            if target - 1 > j:
                                j_prev = target - 1
                                ap = wp.max(float(j_prev) * h, t_in)
                                ep = wp.min(float(j_prev + 1) * h, t_out)
                                if ep > ap:
                                    tp = 0.5 * (ap + ep)
                                    smp = sample_scalar(vol, index_on_ray(vol, p0, dp, tp), rp.interpolation)
                                    samples += 1
                                    prev_t = tp
                                    prev_s = smp[0]
                                    prev_ok = int(smp[1] > 0.0)
                                j = target
                                continue
                elif (model == MODEL_EMISSION_ABSORPTION or model == MODEL_ABSORPTION) and sh.enabled == 0 \
                        and tf.gradient_mode == 0:
                    acc = composite_post_sample(acc, tf, st, s, m, length, full, model, forward)
                else:
                    # A shaded full segment of emission-absorption comes from the step table (unless
                    # its cell is marked exact): Phong is linear in the colour, so shading
                    # c = (c alpha) / alpha and scaling back by alpha keeps the table's bound
                    seg = wp.vec4(0.0, 0.0, 0.0, -1.0)
                    if model == MODEL_EMISSION_ABSORPTION and m == 1.0 and st.size > 0 and full != 0:
                        seg = step_table_lookup(st, s)
                    if seg[3] > 0.0:
                        lit = shade_half(sh, wp.vec3(seg[0], seg[1], seg[2]) / seg[3],
                                         shading_gradient(vol, x, rp.interpolation, rp.gradient), half) * seg[3]
                        seg = wp.vec4(lit[0], lit[1], lit[2], seg[3])
                        acc = composite_premultiplied(acc, seg, forward)
                    elif seg[3] < 0.0 and m > 0.0:
                        rgba = wp.vec4(0.0, 0.0, 0.0, 0.0)
                        gx = wp.vec3(0.0, 0.0, 0.0)
                        if tf.gradient_mode != 0:
                            # Gradient terms: |grad f| at the sample, the finite differences of shading
                            gx = shading_gradient(vol, x, rp.interpolation, rp.gradient)
                            rgba = tf_eval_gradient(tf, s, wp.length(gx))
                        else:
                            rgba = tf_eval(tf, s)
                        if rgba[3] > 0.0:
                            kappa = m * extinction(rgba[3], tf.inv_unit_distance)
                            alpha = opacity(kappa * length)
                            color = wp.vec3(rgba[0], rgba[1], rgba[2])
                            if model != MODEL_ABSORPTION:
                                if sh.enabled != 0:
                                    if tf.gradient_mode == 0:
                                        gx = shading_gradient(vol, x, rp.interpolation, rp.gradient)
                                    color = shade_half(sh, color, gx, half)  # the gradient is computed once
                                if model == MODEL_SCATTERING:
                                    color = color * (rp.ambient + shadow_transmittance(vol, tf, rp, x))
                            if model == MODEL_EMISSION:
                                emitted = emitted + color * (kappa * length)
                            else:
                                acc = composite_model(acc, color, alpha, model, forward)

        # Early ray termination (front to back only)
        if acc[3] >= rp.termination:
            break
        if forward != 0:
            j += 1
        else:
            j -= 1

    # Isosurface: the chain ends at the exit point
    if model == MODEL_ISOSURFACE and hit == 0 and prev_ok != 0:
        sme = sample_scalar(vol, index_on_ray(vol, p0, dp, t_out), rp.interpolation)
        samples += 1
        if sme[1] > 0.0 and (sme[0] >= rp.iso_value) != (prev_s >= rp.iso_value):
            hit = 1
            hit_t = t_out

    # Write the pixel for the model
    if model == MODEL_EMISSION:
        out_rgba[tid] = wp.vec4(emitted[0], emitted[1], emitted[2], 0.0)
    elif model == MODEL_ADDITIVE:
        out_rgba[tid] = wp.vec4(emitted[0], emitted[1], emitted[2], 0.0)
        out_scalar[tid] = avg_sum
    elif model == MODEL_MIDA:
        if rp.gamma > 0.0:
            mip = wp.vec4(0.0, 0.0, 0.0, 0.0)
            if found != 0:
                mip = projection_rgba(tf, best)
            acc = (1.0 - rp.gamma) * acc + rp.gamma * mip
        out_rgba[tid] = acc
    elif model == MODEL_MIP or model == MODEL_MINIP or model == MODEL_AVERAGE or model == MODEL_ATTENUATED_MIP:
        if model == MODEL_AVERAGE and avg_weight > 0.0:
            best = avg_sum / avg_weight
            found = 1
        if model == MODEL_ATTENUATED_MIP and found != 0:
            best = tf.lo + best * (tf.hi - tf.lo)  # back to a scalar
        if found != 0:
            out_rgba[tid] = projection_rgba(tf, best)
            out_scalar[tid] = best
    elif model == MODEL_ISOSURFACE:
        if hit != 0:
            # Refine the crossing by bisection on [prev_t, hit_t]
            lo_t = prev_t
            hi_t = hit_t
            lo_above = prev_s >= rp.iso_value
            for _ in range(BISECTION_STEPS):
                mid = 0.5 * (lo_t + hi_t)
                smm = sample_scalar(vol, index_on_ray(vol, p0, dp, mid), rp.interpolation)
                samples += 1
                if (smm[0] >= rp.iso_value) == lo_above:
                    lo_t = mid
                else:
                    hi_t = mid
            t_hit = 0.5 * (lo_t + hi_t)
            xh = o + t_hit * d
            c4 = tf_eval(tf, rp.iso_value)
            lit = shade_half(sh, wp.vec3(c4[0], c4[1], c4[2]),
                             shading_gradient(vol, xh, rp.interpolation, rp.gradient), half)
            out_rgba[tid] = wp.vec4(lit[0], lit[1], lit[2], 1.0)
            out_depth[tid] = t_hit + shift
    else:
        out_rgba[tid] = acc
    out_samples[tid] = samples


@wp.kernel
def jitter_offsets_kernel(seed: int, width: int, out: wp.array(dtype=float)):
    """The jitter fraction ``u`` of every pixel (``raycast.jitter_offsets``; thread ``row * width + col``).

    Parameters
    ----------
    seed : int
        The ``jitter`` seed.
    width : int
        The image width.
    out : wp.array(dtype=float)
        ``H * W`` fractions in ``[0, 1)``.
    """
    tid = wp.tid()
    row = tid // width
    out[tid] = pixel_jitter(seed, row, tid - row * width)
