# %% [markdown]
# # 07 · 2-D texture slicing: three stacks, the jump at the switch, the over-bright rim
#
# **What this teaches.** 2-D texture slicing (lecture 11.3) is an *object-order* method built for GPUs
# that can only interpolate bilinearly: the volume is kept as **three stacks** of 2-D slices, one per
# grid axis ("Dreifache Datenmenge"), and the stack whose axis is closest to the view direction
# (largest `|d_a|`) is drawn slice by slice, back to front, each slice a textured rectangle blended
# with the over operator. Three consequences, each measured here against ray casting:
#
# 1. the sample positions are fixed to voxel planes, so when the view crosses `|d_a| = |d_b|` the stack
#    switches and the image **jumps** (the error against ray casting changes abruptly);
# 2. a slice stands for a slab of thickness `w`, but a ray at angle `θ` to the stack axis crosses
#    `w / cos θ` of it. The classic blending uses `α = 1 − e^{−κ w}` for every pixel, so the optical depth
#    comes out `cos θ` times too small: under perspective the **off-axis region is too transparent**
#    — over a light background too bright ("Volumen wird in diesen Bereichen zu hell dargestellt");
# 3. `opacity_correction=True` (warpvol's default) uses `α = 1 − e^{−κ w / cos θ}` per pixel and
#    removes the second artefact, not the first.
#
# Run: `python tutorials/07_slicing2d.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets
from warpvol.analysis import scenes

run = setup("07", "2-D texture slicing", default_size=192, small_size=32)
N = run.size

vol = assets.load_asset("ct_head_headsq")  # 64 x 64 x 93 voxels, spacing 3.2, 3.2, 1.5 mm
tf = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)

# %% [markdown]
# ## The three stacks
#
# `trace=True` returns the world corners of every slice rectangle drawn (`img.info["polygons"]`, in
# drawing order). Three views, three stacks; the memory of all three is in `img.info["memory_bytes"]`.

# %%
views = {"x": (90, 10), "y": (10, 10), "z": (20, 70)}  # (azimuth, elevation) that select each stack
lo, hi = vol.bounds
fig = plt.figure(figsize=(12, 7), layout="constrained")
for i, (axis, (az, el)) in enumerate(views.items()):
    cam = wv.Camera.orbit(vol, azimuth=az, elevation=el, width=N, height=N, view_up=(0, 0, -1))
    img = wv.render(vol, tf, cam, method="slicing2d", trace=True)
    assert img.info["stack"] == axis
    ax3 = fig.add_subplot(2, 3, i + 1, projection="3d")
    polys = img.info["polygons"][::8]
    ax3.add_collection3d(Poly3DCollection(polys, facecolor=f"C{i}", edgecolor="k", linewidths=0.4, alpha=0.2))
    eye, centre = cam.position, vol.center
    tip = centre - 0.45 * vol.diagonal * cam.direction
    ax3.quiver(*tip, *(0.35 * vol.diagonal * cam.direction), color="k", lw=1.5, arrow_length_ratio=0.25)
    ax3.set_xlim(lo[0], hi[0]), ax3.set_ylim(lo[1], hi[1]), ax3.set_zlim(lo[2], hi[2])
    ax3.set_box_aspect(hi - lo)
    ax3.view_init(elev=25, azim=-55)  # one fixed vantage point for all three
    ax3.set_xlabel("x"), ax3.set_ylabel("y"), ax3.set_zlabel("z")
    ax3.set_title(f"stack {axis}: {img.info['slices']} slices (every 8th drawn); arrow = view", fontsize=9)
    ax3.tick_params(labelsize=6)
    ax = fig.add_subplot(2, 3, i + 4)
    show(ax, img, f"azimuth {az}°, elevation {el}°: stack '{img.info['stack']}'", background=(0, 0, 0))
    note(ax, f"{img.info['samples']:,d} samples\n{img.info['seconds'] * 1e3:.0f} ms")
mem = img.info["memory_bytes"]
print(f"three stacks in memory: {mem / 2**20:.1f} MiB = {mem / (vol.data.size * 4):.1f} x one float32 volume")
fig.suptitle(f"2-D texture slicing keeps three stacks ({mem / 2**20:.1f} MiB, "
             f"{mem / (vol.data.size * 4):.0f}x the float32 volume) and draws the one facing the viewer",
             fontsize=10)
run.save(fig, "three_stacks")

# %% [markdown]
# ## The jump at the stack switch
#
# An orthographic camera at azimuth 90° (looking along `−x`) climbs in elevation; at 45° the view's
# `z` component overtakes its `x` component and the `x` stack (64 slices, 3.2 mm apart) is replaced by
# the `z` stack (93 slices, 1.5 mm apart). Ray casting (with the same default step for all angles)
# changes smoothly.

# %%
elevations = [40, 44, 44.9, 45.1, 46, 50] if run.small else list(np.arange(30, 60.1, 1.0)) + [44.9, 45.1]
elevations = sorted(elevations)
err, stack = [], []
pair = {}
for el in elevations:
    cam = wv.Camera.orbit(vol, azimuth=90, elevation=el, width=N, height=N, parallel_projection=True,
                          view_up=(0, 0, -1))
    s2 = wv.render(vol, tf, cam, method="slicing2d")
    rc = wv.render(vol, tf, cam, method="raycast")
    err.append(wv.metrics.rmse(s2, rc))
    stack.append(s2.info["stack"])
    if el in (44.9, 45.1):
        pair[el] = (s2, rc)
jump_s = wv.metrics.rmse(pair[45.1][0], pair[44.9][0])
jump_r = wv.metrics.rmse(pair[45.1][1], pair[44.9][1])
i0, i1 = elevations.index(44.9), elevations.index(45.1)
print(f"elevation 44.9 -> 45.1: stack {stack[i0]} -> {stack[i1]}; RMSE vs ray casting "
      f"{err[i0]:.4f} -> {err[i1]:.4f}")
print(f"image change over those 0.2 degrees: slicing2d {jump_s:.4f}, ray casting {jump_r:.4f} "
      f"({jump_s / jump_r:.0f}x)")

# %%
fig = plt.figure(figsize=(13, 3.8), layout="constrained")
gs = fig.add_gridspec(1, 4, width_ratios=[1, 1, 1, 1.6])
show(fig.add_subplot(gs[0, 0]), pair[44.9][0], f"elevation 44.9°: stack {stack[i0]}", background=(0, 0, 0))
show(fig.add_subplot(gs[0, 1]), pair[45.1][0], f"elevation 45.1°: stack {stack[i1]}", background=(0, 0, 0))
ax = fig.add_subplot(gs[0, 2])
im = ax.imshow(wv.metrics.error_map(pair[45.1][0], pair[44.9][0]), cmap="magma", vmin=0, vmax=0.3)
ax.set_xticks([]), ax.set_yticks([])
ax.set_title("|45.1° − 44.9°|", fontsize=9)
note(ax, f"RMSE {jump_s:.4f}\n(ray casting {jump_r:.4f})")
ax = fig.add_subplot(gs[0, 3])
colors = {"x": "C0", "y": "C1", "z": "C2"}
for a in "xz":
    sel = [i for i, s in enumerate(stack) if s == a]
    ax.plot([elevations[i] for i in sel], [err[i] for i in sel], "o-", ms=3, color=colors[a], label=f"stack {a}")
ax.axvline(45, color="k", ls=":", lw=1)
ax.set_xlabel("elevation (degrees), azimuth 90°")
ax.set_ylabel("RMSE against ray casting")
ax.legend(fontsize=8)
fig.suptitle("The stack switch at 45°: a sudden change of image and error", fontsize=10)
run.save(fig, "stack_switch")

# %% [markdown]
# ## Perspective: the off-axis region is too bright
#
# A homogeneous slab (`scenes.slab`, thickness `T = 10`, `κ = 0.1`) filling a wide (100°) perspective
# view along its normal. The exact opacity of a ray at angle `θ` is `1 − e^{−κ T / cos θ}`, rising
# toward the image edges. Without correction every ray crosses the same slices with the same `α`, so
# the image is flat: `1 − e^{−κ T}` everywhere.

# %%
slab = scenes.slab(shape=(9, 96, 96), axis="z", thickness=10.0, density=0.1, spacing=(1.0, 1.0, 1.0))
c = slab.volume.center
cam_p = wv.Camera(c + np.array([0.0, 0.0, 30.0]), c, view_up=(0, 1, 0), view_angle=100, width=N, height=N)
exact = slab.exact(cam_p)
rows = {}
for corr in (True, False):
    img = wv.render(slab.volume, slab.tf, cam_p, method="slicing2d", opacity_correction=corr)
    rows[corr] = img
_, d = cam_p.rays()
cos_theta = np.abs(d[..., 2])
inside = exact[..., 3] > 0
r = N // 2
err_corr = float(np.abs(rows[True].alpha - exact[..., 3])[inside].max())
ratio = (-np.log1p(-rows[False].alpha[inside])) / (-np.log1p(-exact[..., 3][inside]))
print(f"slab, 100 degree perspective: max |A - exact| with correction {err_corr:.1e}; "
      f"without, optical depth / exact = {ratio.min():.3f} ... {ratio.max():.3f} "
      f"(cos theta = {cos_theta[inside].min():.3f} ... {cos_theta[inside].max():.3f})")

# %% [markdown]
# The same on the CT head (bone preset), seen from close by through a 90° lens, over white:
# uncorrected against corrected slicing, and the brightness difference against the angle `θ` between
# the pixel ray and the stack axis.

# %%
tf_bone = wv.TransferFunction.preset("ct_bone", range=vol.scalar_range)
cam_h = wv.Camera.orbit(vol, azimuth=90, elevation=10, width=N, height=N, view_angle=90, zoom=1.6,
                        view_up=(0, 0, -1))
corr = wv.render(vol, tf_bone, cam_h, method="slicing2d", opacity_correction=True)
unco = wv.render(vol, tf_bone, cam_h, method="slicing2d", opacity_correction=False)
brighter = unco.over().mean(axis=-1) - corr.over().mean(axis=-1)
axis_h = "xyz".index(corr.info["stack"])
theta = np.degrees(np.arccos(np.abs(cam_h.rays()[1][..., axis_h])))
covered = corr.alpha > 0.05
bins = np.arange(0, theta[covered].max() + 5, 5)
which = np.digitize(theta[covered], bins)
binned = [(bins[k - 1] + 2.5, float(brighter[covered][which == k].mean())) for k in np.unique(which)]
print(f"CT head, 90 degree lens, stack {corr.info['stack']}: uncorrected minus corrected brightness "
      + ", ".join(f"{t:.0f} deg: {v:+.3f}" for t, v in binned))

# %%
fig, axs = plt.subplots(1, 5, figsize=(15, 3.4), layout="constrained",
                        gridspec_kw=dict(width_ratios=[1.4, 1, 1, 1, 1.3]))
x = np.arange(N)
axs[0].plot(x, exact[r, :, 3], "k-", lw=2, label="exact 1 − exp(−κT / cos θ)")
axs[0].plot(x, rows[True].alpha[r], "C2--", label="opacity_correction=True")
axs[0].plot(x, rows[False].alpha[r], "C3-", label="opacity_correction=False")
axs[0].set_xlabel("pixel column (middle row)")
axs[0].set_ylabel("pixel opacity A")
axs[0].set_title("slab, 100° lens", fontsize=9)
axs[0].legend(fontsize=7, loc="upper center")
note(axs[0], f"corrected: max error {err_corr:.0e}\nuncorrected: τ × {ratio.min():.2f} at the edge",
     loc="lower left")
show(axs[1], corr, "CT, slicing2d, corrected")
show(axs[2], unco, "CT, slicing2d, uncorrected")
im = axs[3].imshow(brighter, cmap="RdBu_r", vmin=-0.15, vmax=0.15)
axs[3].set_xticks([]), axs[3].set_yticks([])
axs[3].set_title("uncorrected − corrected\n(brightness over white)", fontsize=9)
fig.colorbar(im, ax=axs[3], fraction=0.046)
axs[4].plot(*zip(*binned), "o-", color="C3")
axs[4].set_xlabel("angle θ of the ray to the stack axis (°)")
axs[4].set_ylabel("mean brightness excess")
axs[4].axhline(0, color="k", lw=0.5)
fig.suptitle("Fixed slice spacing under perspective: the optical depth shrinks by cos θ off axis", fontsize=10)
run.save(fig, "perspective_opacity")

# %% [markdown]
# The uncorrected image is brighter (red) toward the border, where the rays are most oblique to the
# slices, and the excess grows with `θ`; the correction costs one division per pixel and slice.

# %%
run.done()
