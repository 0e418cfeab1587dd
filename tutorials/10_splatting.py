# %% [markdown]
# # 10 · Splatting: footprint table, splats, kernel radius
#
# **What this teaches.** Splatting (Westover 1990; lecture 11.5) is object order at the level of the
# single voxel: every voxel is a 3-D **reconstruction kernel** `h` that is *thrown* onto the image.
# Integrated along the view, the kernel leaves a 2-D **footprint**
#
# $$T(a, b) = \int h\big(\sqrt{a^2 + b^2 + z^2}\big)\, dz,$$
#
# the same for every voxel (orthographic, isotropic kernel), so it is **pre-integrated once into a
# table** ("Vor-Integration des 3D Rekonstruktionsfilters in Bildebene → 2D Rekonstruktionsfilter"),
# then weighted with the voxel's TF colour and opacity and blended. warpvol's kernel is a Gaussian
# truncated at radius `R` voxels, `h(r) ∝ e^{−r²/2σ²} − e^{−R²/2σ²}` with `σ = R/3`, normalised to unit
# volume; seen through a camera and an anisotropic grid the footprint is an ellipse (EWA, Zwicker et
# al. 2001). Since `T` depends only on `u = a² + b²`, warpvol's default lookup (`footprint="table"`)
# is the *radial* table `g(u)` (1024 nodes over `[0, R²]`, `img.info["footprint_radial"]`, within
# `img.info["footprint_error_bound"]` of the closed form); the 2-D table `T(a, b)` studied below is
# Westover's form, the lookup of `footprint="bilinear"`, and is kept in `img.info["footprint_table"]`
# for this study. `img.info` also exposes `kernel_sigma`, `splats` (footprints thrown),
# `samples` (footprint evaluations), `principal_axis`, `sheets`, and with `trace=True` the projected
# voxel centres `splat_centers`.
#
# Run: `python tutorials/10_splatting.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets
from warpvol.analysis import scenes

run = setup("10", "Splatting", default_size=160, small_size=32)
N = run.size

# %% [markdown]
# ## The footprint table
#
# Render anything with `kernel_radius=R` and read back the 2-D table (`footprint="bilinear"`'s
# lookup; the default radial table holds the same integral along `u = a² + b²`):
# `footprint_table_size` nodes per axis over `[−R, R]²`. We check it against our own numerical line integral of the kernel, and check
# the property a reconstruction kernel needs: the footprints of a whole lattice of voxels must sum
# to 1 everywhere (**partition of unity**), or a homogeneous region shows a ripple.

# %%
slab = scenes.slab(shape=(12, 24, 24), density=0.2)
cam_slab = scenes.orthographic_axis_camera(slab.volume, "z").replace(width=N, height=N)


def integrate(y, x):
    """Trapezoidal rule along the last axis."""
    return np.sum((y[..., 1:] + y[..., :-1]) * np.diff(x), axis=-1) / 2


def kernel_footprint(R, a, b):
    """Our own T(a, b): the truncated Gaussian integrated along z, normalised to unit volume."""
    s = R / 3.0
    h = lambda r: np.where(r < R, np.exp(-r**2 / (2 * s * s)) - np.exp(-R**2 / (2 * s * s)), 0.0)
    r = np.linspace(0, R, 4001)
    volume = integrate(4 * np.pi * r**2 * h(r), r)
    z = np.linspace(-R, R, 4001)
    return integrate(h(np.sqrt(np.asarray(a)[:, None] ** 2 + b**2 + z**2)), z) / volume


def lattice_sum(table, R, m=48):
    """Sum of the footprints of all integer-offset voxels on an m x m grid over one voxel cell."""
    size = table.shape[0]  # nodes at linspace(-R, R, size)
    u = (np.arange(m) + 0.5) / m
    total = np.zeros((m, m))
    k = int(np.ceil(R))
    for i in range(-k, k + 2):
        for j in range(-k, k + 2):
            a, b = u[None, :] - i, u[:, None] - j
            inside = (np.abs(a) <= R) & (np.abs(b) <= R)
            fa = np.clip((a + R) / (2 * R) * (size - 1), 0, size - 1)
            fb = np.clip((b + R) / (2 * R) * (size - 1), 0, size - 1)
            a0, b0 = np.minimum(fa.astype(int), size - 2), np.minimum(fb.astype(int), size - 2)
            wa, wb = fa - a0, fb - b0
            val = ((1 - wa) * (1 - wb) * table[b0, a0] + wa * (1 - wb) * table[b0, a0 + 1]
                   + (1 - wa) * wb * table[b0 + 1, a0] + wa * wb * table[b0 + 1, a0 + 1])
            total += np.where(inside, val, 0.0)
    return total


radii = [0.75, 1.0, 1.5, 2.0] if run.small else [0.75, 1.0, 1.25, 1.5, 2.0, 3.0]
tables, ripple, slab_imgs = {}, {}, {}
for R in radii:
    img = wv.render(slab.volume, slab.tf, cam_slab, method="splatting", kernel_radius=R, early_termination=None)
    tables[R] = img.info["footprint_table"]
    lat = lattice_sum(tables[R], R)
    ripple[R] = (float(lat.min()), float(lat.max()))
    slab_imgs[R] = img
R0 = 2.0
T0 = tables[R0]
a_nodes = np.linspace(-R0, R0, T0.shape[0])
mid = T0.shape[0] // 2
ours = kernel_footprint(R0, a_nodes, a_nodes[mid])  # the table row mid lies at b = a_nodes[mid]
centre_row = T0[mid]
print(f"footprint table R = {R0}: {T0.shape[0]} x {T0.shape[1]} nodes, sum x node area = "
      f"{T0.sum() * (2 * R0 / (T0.shape[0] - 1)) ** 2:.4f} (unit volume: 1)")
print(f"  row b = {a_nodes[mid]:.4f}: max |table - our line integral| = {np.abs(centre_row - ours).max():.2e} "
      f"(peak {ours.max():.4f})")
for R, (lo, hi) in ripple.items():
    print(f"  R = {R:4g}: lattice sum of footprints {lo:.4f} ... {hi:.4f}")

# %%
fig, axs = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
im = axs[0].imshow(T0, extent=(-R0, R0, -R0, R0), origin="lower", cmap="viridis")
axs[0].set_xlabel("a (voxels)"), axs[0].set_ylabel("b (voxels)")
axs[0].set_title(f"footprint table T(a, b), R = {R0}, σ = {R0 / 3:.2f}", fontsize=9)
fig.colorbar(im, ax=axs[0], fraction=0.046)
axs[1].plot(a_nodes, centre_row, "C0-", lw=2, label=f"warpvol table, row b = {a_nodes[mid]:.3f}")
axs[1].plot(a_nodes, ours, "k--", lw=1, label="numerical ∫ h dz (numpy)")
axs[1].set_xlabel("a (voxels)")
axs[1].set_ylabel("T(a, b)")
note(axs[1], f"max difference {np.abs(centre_row - ours).max():.1e}", loc="upper left")
axs[1].legend(fontsize=8)
axs[1].set_title("pre-integrated once, looked up for every splat", fontsize=9)
x = np.array(radii)
axs[2].fill_between(x, [ripple[R][0] for R in radii], [ripple[R][1] for R in radii], color="C1", alpha=0.3,
                    label="min ... max over a voxel cell")
axs[2].plot(x, [np.mean(ripple[R]) for R in radii], "C1o-")
axs[2].axhline(1.0, color="k", lw=0.8, ls=":")
axs[2].set_xlabel("kernel radius R (voxels)")
axs[2].set_ylabel("Σ footprints of the lattice")
axs[2].set_title("partition of unity needs R ≳ 1.5", fontsize=9)
axs[2].legend(fontsize=8)
run.save(fig, "footprint_table")

# %% [markdown]
# ## The splats
#
# A few isolated voxels in empty space (spacing `(1, 1, 2.5)`, seen obliquely, orthographic): each
# leaves one footprint — an ellipse, because the kernel is a sphere in *index* space and so an
# ellipsoid in the world. Ray casting the same voxels shows the trilinear reconstruction instead
# (small tents). On a real volume (`neghip`) `trace=True` gives the projected centre of every voxel
# that throws a footprint.

# %%
sparse = np.zeros((7, 9, 9), np.float32)
for k, j, i in [(1, 2, 2), (3, 4, 4), (5, 6, 6), (3, 2, 6), (5, 6, 2)]:
    sparse[k, j, i] = 1.0
vol_s = wv.Volume(sparse, spacing=(1.0, 1.0, 2.5))
tf_s = wv.TransferFunction([(0.0, 1.0, 0.8, 0.3, 0.0), (1.0, 1.0, 0.8, 0.3, 0.9)])
cam_s = wv.Camera.orbit(vol_s, azimuth=35, elevation=35, width=N, height=N, parallel_projection=True, zoom=0.85)
spl = wv.render(vol_s, tf_s, cam_s, method="splatting", kernel_radius=2.0, trace=True)
ray_s = wv.render(vol_s, tf_s, cam_s, method="raycast", step=0.1)
print(f"sparse volume: {spl.info['splats']} splats thrown (counted per band of image rows), {spl.info['samples']:,d} footprint evaluations, "
      f"principal axis {spl.info['principal_axis_name']}, {spl.info['sheets']} sheets; footprint half extent "
      f"{spl.info['footprint_extent'][0]:.1f} x {spl.info['footprint_extent'][1]:.1f} px")

neghip = assets.load_asset("sim_neghip_64x64x64_uint8")
tf_n = wv.TransferFunction.preset("sigmoid", range=neghip.scalar_range)
cam_n = wv.Camera.orbit(neghip, azimuth=30, elevation=20, width=N, height=N)
wv.render(neghip, tf_n, cam_n.replace(width=8, height=8), method="splatting")  # warm-up (kernel load)
spl_n = wv.render(neghip, tf_n, cam_n, method="splatting", trace=True)
ray_n = wv.render(neghip, tf_n, cam_n, method="raycast")
centres = spl_n.info["splat_centers"]
print(f"neghip: {len(centres):,d} voxels with opacity > 0 of {neghip.data.size:,d}; {spl_n.info['splats']:,d} "
      f"splats, {spl_n.info['samples']:,d} evaluations, {spl_n.info['seconds']:.3f} s "
      f"(ray casting {ray_n.info['samples']:,d} samples, {ray_n.info['seconds']:.3f} s); "
      f"RMSE vs ray casting {wv.metrics.rmse(spl_n, ray_n):.4f}")

fig, axs = plt.subplots(1, 4, figsize=(14, 3.8), layout="constrained")
show(axs[0], spl, "splatting: 5 voxels, 5 elliptical footprints", background=(0, 0, 0))
c = spl.info["splat_centers"]
axs[0].plot(c[:, 0] - 0.5, c[:, 1] - 0.5, "c+", ms=8)
show(axs[1], ray_s, "ray casting the same 5 voxels", background=(0, 0, 0))
show(axs[2], spl_n, "neghip, splatted", background=(0, 0, 0))
sub = centres[:: max(1, len(centres) // 3000)]
axs[3].set_facecolor("k")
axs[3].imshow(spl_n.to_uint8(background=(0, 0, 0)), alpha=0.5)
axs[3].plot(sub[:, 0] - 0.5, sub[:, 1] - 0.5, ",", color="c")
axs[3].set_xticks([]), axs[3].set_yticks([])
axs[3].set_title(f"projected voxel centres ({len(sub):,d} of {len(centres):,d})", fontsize=9)
note(axs[2], f"{spl_n.info['splats']:,d} splats, {spl_n.info['seconds'] * 1e3:.0f} ms\n"
             f"RMSE vs ray casting {wv.metrics.rmse(spl_n, ray_n):.4f}")
run.save(fig, "splats")

# %% [markdown]
# ## The kernel radius
#
# Too small a kernel no longer covers the gaps between voxels: the homogeneous slab (exact opacity
# `1 − e^{−κL}`) shows a ripple with the voxel period. Too large a kernel blurs; it also costs more,
# since every footprint covers `∝ R²` pixels.

# %%
exact = slab.exact(cam_slab)
row = N // 2
inner = np.zeros((N, N), bool)
inner[N // 3: -N // 3, N // 3: -N // 3] = True  # 8 voxels away from the box faces: no edge effect
slab_err = {R: float(np.abs(slab_imgs[R].alpha - exact[..., 3])[inner].max()) for R in radii}
neg = {}
for R in radii:
    im = wv.render(neghip, tf_n, cam_n, method="splatting", kernel_radius=R)
    neg[R] = (im, wv.metrics.rmse(im, ray_n))
    print(f"R = {R:4g}: slab max |A - exact| {slab_err[R]:.4f}; neghip RMSE vs ray casting {neg[R][1]:.4f}, "
          f"{im.info['samples']:>9,d} evaluations, {im.info['seconds'] * 1e3:5.0f} ms")

fig = plt.figure(figsize=(14, 6.6), layout="constrained")
gs = fig.add_gridspec(2, 4)
ax = fig.add_subplot(gs[0, :2])
ax.plot(np.arange(N), exact[row, :, 3], "k-", lw=2, label="exact 1 − exp(−κL)")
for i, R in enumerate(radii):
    ax.plot(np.arange(N), slab_imgs[R].alpha[row], color=f"C{i}", lw=1, label=f"R = {R:g}")
ax.set_xlabel("pixel column (middle row)")
ax.set_ylabel("pixel opacity A")
ax.set_title("homogeneous slab: the ripple of too small a kernel", fontsize=9)
ax.legend(fontsize=7, ncol=2)
ax = fig.add_subplot(gs[0, 2:])
ax.semilogy(radii, [slab_err[R] for R in radii], "o-", color="C3", label="slab: max |A − exact|")
ax.semilogy(radii, [neg[R][1] for R in radii], "s-", color="C0", label="neghip: RMSE vs ray casting")
ax.set_xlabel("kernel radius R (voxels)")
ax.set_ylabel("error")
ax2 = ax.twinx()
ax2.plot(radii, [neg[R][0].info["samples"] / 1e6 for R in radii], "^--", color="0.4", label="evaluations")
ax2.set_ylabel("footprint evaluations (millions)", color="0.4")
ax.legend(fontsize=8, loc="upper center")
for i, R in enumerate([radii[0], 2.0, radii[-1]]):
    a = fig.add_subplot(gs[1, i])
    show(a, neg[R][0], f"neghip, R = {R:g}", background=(0, 0, 0))
    note(a, f"RMSE {neg[R][1]:.4f}\n{neg[R][0].info['seconds'] * 1e3:.0f} ms")
show(fig.add_subplot(gs[1, 3]), ray_n, "ray casting (reference)", background=(0, 0, 0))
run.save(fig, "kernel_radius")

# %%
run.done()
