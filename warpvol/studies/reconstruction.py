"""CT reconstruction study: ``wv.inverse.reconstruct_volume`` against scikit-image's SART and FBP.

The scene: a 3-D Shepp–Logan extinction phantom (the modified ellipsoids of Yu, Ye & Wang, only the
rotation about the z axis kept), parallel-beam projections around the z axis at ``n`` angles in
``[0, 180)`` degrees. The projections are the phantom's **exact line integrals** (chord lengths
through the ellipsoids, :func:`phantom_projections`): a forward model neither method uses, so no
method is fitted to its own discretisation (no "inverse crime"). The reference extinction per voxel
is the phantom's average over the voxel cell (``supersample^3`` points, :func:`phantom_volume`).

Conventions, matched exactly to ``skimage.transform.radon`` (``tests/test_reconstruction.py`` checks
it against our renderer): slice ``z`` of ``(nz, N, N)`` is skimage's image with rows ``y`` and
columns ``x``; skimage rotates about index ``N // 2`` and puts sinogram bin ``i`` at offset ``i - N // 2``
along ``(cos θ, -sin θ)`` in ``(x, y)``, integrating along ``(sin θ, cos θ)``. :func:`axial_cameras`
makes the orthographic cameras that see the same: focal point at index ``(N // 2, N // 2, (nz - 1) / 2)``,
view direction ``(-sin θ, -cos θ, 0)``, view-up ``-z`` (image row ``r`` is slice ``z = r``), square
pixels of the spacing, ``2 (N // 2) + 1`` columns (column ``i`` is bin ``i``; the last, for even
``N``, is dropped for skimage).

SART (``iradon_sart``, default relaxation 0.15) runs 1, 2 and 5 iterations, each started from the
previous; FBP is ``iradon`` (ramp filter). Both reconstruct ``κ h`` per pixel (skimage's unit pixel),
divided by ``h`` here. Errors are relative L2 of the extinction over the whole volume,
``|κ - κ_ref| / |κ_ref|``; times are wall seconds (SART cumulative over its iterations).
"""

from __future__ import annotations

import time

import numpy as np

from ..scene.camera import Camera

__all__ = ["ELLIPSOIDS", "axial_cameras", "phantom_volume", "phantom_projections", "radon_slices",
           "sart", "fbp", "compare", "format_table"]

#: Modified 3-D Shepp–Logan: (value, semi-axes a, b, c, centre x, y, z, rotation about z in degrees),
#: in the unit ball's coordinates.
ELLIPSOIDS = (
    (1.0, 0.6900, 0.920, 0.810, 0.0, 0.0, 0.0, 0.0),
    (-0.8, 0.6624, 0.874, 0.780, 0.0, -0.0184, 0.0, 0.0),
    (-0.2, 0.1100, 0.310, 0.220, 0.22, 0.0, 0.0, -18.0),
    (-0.2, 0.1600, 0.410, 0.280, -0.22, 0.0, 0.0, 18.0),
    (0.1, 0.2100, 0.250, 0.410, 0.0, 0.35, -0.15, 0.0),
    (0.1, 0.0460, 0.046, 0.050, 0.0, 0.1, 0.25, 0.0),
    (0.1, 0.0460, 0.046, 0.050, 0.0, -0.1, 0.25, 0.0),
    (0.1, 0.0460, 0.023, 0.050, -0.08, -0.605, 0.0, 0.0),
    (0.1, 0.0230, 0.023, 0.020, 0.0, -0.606, 0.0, 0.0),
    (0.1, 0.0230, 0.046, 0.020, 0.06, -0.605, 0.0, 0.0),
)
#: The phantom's unit ball is this fraction of the slice width ``N h`` in radius (inside skimage's
#: reconstruction circle, radius ``N // 2``, for N >= 12).
RADIUS = 0.45


def _centre_scale(shape, h):
    nz, n = shape[0], shape[2]
    centre = np.array([n // 2, n // 2, (nz - 1) / 2.0]) * h
    return centre, RADIUS * n * h


def _check_shape(shape):
    shape = tuple(int(v) for v in shape)
    if len(shape) != 3 or shape[1] != shape[2] or min(shape) < 2:
        raise ValueError(f"shape must be (nz, N, N) (square slices, as skimage's radon needs), got {shape}")
    return shape


def axial_cameras(shape, spacing, angles):
    """Orthographic cameras around the z axis that see skimage's ``radon`` of every slice (module docstring).

    Parameters
    ----------
    shape : (nz, N, N)
        The volume's shape (square slices).
    spacing : float
        The isotropic voxel spacing ``h`` (square pixels of the same size).
    angles : sequence of float
        Projection angles in degrees (skimage's ``theta``).

    Returns
    -------
    list of Camera
        One per angle, ``nz`` rows by ``2 (N // 2) + 1`` columns.
    """
    nz, _, n = _check_shape(shape)
    h = float(spacing)
    if not h > 0:
        raise ValueError(f"spacing must be > 0, got {spacing!r}")
    centre, _ = _centre_scale(shape, h)
    cams = []
    for theta in np.deg2rad(np.asarray(angles, dtype=np.float64)):
        f = np.array([-np.sin(theta), -np.cos(theta), 0.0])
        cams.append(Camera(centre - 2.0 * n * h * f, centre, view_up=(0.0, 0.0, -1.0), parallel_projection=True,
                           parallel_scale=nz * h / 2.0, width=2 * (n // 2) + 1, height=nz))
    return cams


def _ellipsoid_frames(shape, h, kappa):
    centre, r = _centre_scale(shape, h)
    for value, a, b, c, x0, y0, z0, phi in ELLIPSOIDS:
        p = np.radians(phi)
        rot = np.array([[np.cos(p), -np.sin(p), 0.0], [np.sin(p), np.cos(p), 0.0], [0.0, 0.0, 1.0]])
        yield value * kappa, centre + r * np.array([x0, y0, z0]), rot, r * np.array([a, b, c])


def phantom_volume(shape, spacing=1.0, kappa=None, supersample=3):
    """The phantom's extinction averaged over each voxel cell, float64 ``(nz, N, N)``.

    Parameters
    ----------
    shape : (nz, N, N)
        The volume's shape.
    spacing : float
        Isotropic spacing ``h``.
    kappa : float, optional
        The extinction of value 1 (the outer shell); default ``2 / (N h)`` (optical depths up to ~1.2).
    supersample : int
        Points per axis per voxel cell (default 3).
    """
    nz, _, n = shape = _check_shape(shape)
    h = float(spacing)
    kappa = 2.0 / (n * h) if kappa is None else float(kappa)
    k = int(supersample)
    offsets = ((np.arange(k) + 0.5) / k - 0.5) * h
    x = (np.arange(n) * h)[:, None] + offsets[None, :]
    z = (np.arange(nz) * h)[:, None] + offsets[None, :]
    out = np.zeros(shape)
    frames = list(_ellipsoid_frames(shape, h, kappa))
    X, Y = np.meshgrid(x.ravel(), x.ravel(), indexing="xy")  # (N k, N k): [y, x]
    for iz in range(nz):
        acc = np.zeros_like(X)
        for zz in z[iz]:
            for value, c, rot, axes in frames:
                d = np.stack([X - c[0], Y - c[1], np.full_like(X, zz - c[2])], axis=-1) @ rot
                acc += value * (np.sum((d / axes) ** 2, axis=-1) <= 1.0)
        out[iz] = acc.reshape(n, k, n, k).mean(axis=(1, 3)) / k
    np.maximum(out, 0.0, out=out)  # -1e-17 where the values cancel (1 - 0.8 - 0.2)
    return out


def phantom_projections(cams, shape, spacing=1.0, kappa=None):
    """The phantom's exact line integrals ``∫ κ dl`` for every pixel of every camera (chord lengths).

    Parameters
    ----------
    cams : sequence of Camera
        The views.
    shape, spacing, kappa
        As for :func:`phantom_volume`.

    Returns
    -------
    list of ndarray
        One float64 ``(H, W)`` optical depth per camera.
    """
    shape = _check_shape(shape)
    h = float(spacing)
    kappa = 2.0 / (shape[2] * h) if kappa is None else float(kappa)
    frames = list(_ellipsoid_frames(shape, h, kappa))
    out = []
    for cam in cams:
        o, d = cam.rays()
        p = np.zeros(o.shape[:2])
        for value, c, rot, axes in frames:
            q = ((o - c) @ rot) / axes
            e = (d @ rot) / axes
            A = np.sum(e * e, axis=-1)
            B = np.sum(q * e, axis=-1)
            C = np.sum(q * q, axis=-1) - 1.0
            disc = np.maximum(B * B - A * C, 0.0)
            p += value * 2.0 * np.sqrt(disc) / A  # chord length (d is a unit vector)
        out.append(p)
    return out


def sinogram(projections, n):
    """skimage's sinograms from camera projections: ``(nz, N, n_views)`` (column ``i`` = bin ``i``).

    Parameters
    ----------
    projections : sequence of ndarray (nz, W)
        One per view (:func:`axial_cameras`).
    n : int
        ``N``.
    """
    return np.stack([np.asarray(p)[:, :n] for p in projections], axis=-1)


def radon_slices(kappa, angles, spacing=1.0):
    """skimage ``radon`` of every slice of ``kappa`` (extinction), as optical depths ``(nz, N, n_views)``.

    Parameters
    ----------
    kappa : ndarray (nz, N, N)
        Extinction per voxel, zero outside skimage's reconstruction circle.
    angles : sequence of float
        Degrees.
    spacing : float
        ``h``: skimage sums unit pixels, so ``radon(kappa h)`` is the optical depth.
    """
    from skimage.transform import radon

    return np.stack([radon(s * float(spacing), theta=np.asarray(angles, float), circle=True) for s in kappa])


def sart(sino, angles, spacing=1.0, iterations=(1, 2, 5)):
    """``iradon_sart`` slice by slice (default relaxation), each pass started from the previous.

    Parameters
    ----------
    sino : ndarray (nz, N, n_views)
        Optical depths.
    angles : sequence of float
        Degrees.
    spacing : float
        ``h``.
    iterations : sequence of int
        Report after these many passes (increasing).

    Returns
    -------
    dict
        ``{iterations: (kappa (nz, N, N), cumulative seconds)}``.
    """
    from skimage.transform import iradon_sart

    theta = np.asarray(angles, float)
    current = [None] * sino.shape[0]
    out, seconds, done = {}, 0.0, 0
    for target in sorted(int(i) for i in iterations):
        t0 = time.perf_counter()
        for _ in range(target - done):
            current = [iradon_sart(s, theta=theta, image=c) for s, c in zip(sino, current)]
        seconds += time.perf_counter() - t0
        done = target
        out[target] = (np.stack(current) / float(spacing), seconds)
    return out


def fbp(sino, angles, spacing=1.0):
    """Filtered back projection (``iradon``, ramp filter) slice by slice: ``(kappa, seconds)``.

    Parameters
    ----------
    sino : ndarray (nz, N, n_views)
        Optical depths.
    angles : sequence of float
        Degrees.
    spacing : float
        ``h``.
    """
    from skimage.transform import iradon

    t0 = time.perf_counter()
    rec = np.stack([iradon(s, theta=np.asarray(angles, float), filter_name="ramp", circle=True) for s in sino])
    return rec / float(spacing), time.perf_counter() - t0


def relative_error(kappa, reference):
    """``|kappa - reference| / |reference|`` (L2 over all voxels).

    Parameters
    ----------
    kappa, reference : ndarray
        Extinction volumes of one shape.
    """
    return float(np.linalg.norm(np.ravel(kappa) - np.ravel(reference)) / np.linalg.norm(reference))


def compare(n=64, views=(32, 64, 128), sart_iterations=(1, 2, 5), max_iterations=30, step=None, progress=False,
            threads=None, log=None, keep=False):
    """The table: warpvol, SART (1, 2, 5 passes) and FBP on the phantom at ``n^3`` for each view count.

    Parameters
    ----------
    n : int
        Volume size ``n^3`` (spacing 1).
    views : sequence of int
        View counts (angles ``linspace(0, 180, v, endpoint=False)``).
    sart_iterations : sequence of int
        SART passes to report.
    max_iterations : int
        L-BFGS-B iterations of ``reconstruct_volume``.
    step : float, optional
        The ray caster's step (default: half a voxel).
    progress : bool
        tqdm bars.
    threads : int, optional
        Render threads.
    log : callable, optional
        Called with each row as it is measured.
    keep : bool
        Also keep each row's reconstructed extinction (``kappa``) and the reference (``reference``).

    Returns
    -------
    list of dict
        ``method``, ``views``, ``iterations``, ``error`` (relative L2 of κ), ``seconds``; the warpvol
        rows also ``curve`` and ``curve_seconds``, the error and the elapsed seconds after every
        L-BFGS-B iteration.
    """
    from ..inverse.reconstruct import extinction_tf, reconstruct_volume

    shape = (n, n, n)
    reference = phantom_volume(shape)
    tf = extinction_tf(1.5 * float(reference.max()))
    rows = []

    def add(kappa, **row):
        if keep:
            row.update(kappa=kappa, reference=reference)
        rows.append(row)
        if log is not None:
            log({k: v for k, v in row.items() if k not in ("kappa", "reference")})

    for v in views:
        angles = np.linspace(0.0, 180.0, int(v), endpoint=False)
        cams = axial_cameras(shape, 1.0, angles)
        proj = phantom_projections(cams, shape)
        sino = sinogram(proj, n)
        rec, seconds = fbp(sino, angles)
        add(rec, method="fbp", views=int(v), iterations=0, error=relative_error(rec, reference), seconds=seconds)
        for it, (rec, seconds) in sart(sino, angles, iterations=sart_iterations).items():
            add(rec, method="sart", views=int(v), iterations=it, error=relative_error(rec, reference), seconds=seconds)
        opts = {} if step is None else {"step": step}
        if threads is not None:
            opts["threads"] = threads
        curve, curve_seconds, t0 = [], [], time.perf_counter()

        def record(vol):
            curve_seconds.append(time.perf_counter() - t0)
            curve.append(relative_error(tf.extinction(vol.data), reference))

        res = reconstruct_volume(proj, cams, shape, (1.0, 1.0, 1.0), tf, max_iterations=max_iterations,
                                 progress=progress, callback=record, **opts)
        kappa = tf.extinction(res.volume.data)
        add(kappa, method="warpvol", views=int(v), iterations=res.iterations, error=relative_error(kappa, reference),
            seconds=res.seconds, curve=curve, curve_seconds=curve_seconds)
    return rows


def format_table(rows, checkpoints=()):
    """The rows of :func:`compare` as a markdown table.

    Parameters
    ----------
    rows : list of dict
        From :func:`compare`.
    checkpoints : sequence of int
        Also list each warpvol run after these iterations (from its ``curve``), as SART's passes.
    """
    lines = ["| views | method | iterations | relative L2 error of κ | seconds |", "|---|---|---|---|---|"]
    for r in rows:
        if r["method"] == "warpvol" and "curve_seconds" in r:
            for k in checkpoints:
                if k < len(r["curve"]):
                    lines.append(f"| {r['views']} | warpvol | {k} | {r['curve'][k - 1]:.4f} | "
                                 f"{r['curve_seconds'][k - 1]:.1f} |")
        lines.append(f"| {r['views']} | {r['method']} | {r['iterations']} | {r['error']:.4f} | {r['seconds']:.1f} |")
    return "\n".join(lines)
