# %% [markdown]
# # 08 · 3-D texture slicing: view-aligned proxy polygons
#
# **What this teaches.** With a 3-D texture the GPU interpolates *trilinearly* anywhere in the
# volume, so the slices no longer have to lie on voxel planes (lecture 11.3, "3D Texture Slicing"):
#
# 1. planes **perpendicular to the view direction** are placed `Δ` apart over the depth of the box
#    (by default "gängigerweise Voxelauflösung": one voxel of index space along the view,
#    `Δ = 1 / |d / spacing|`);
# 2. each plane is cut with the box into a **proxy polygon** of 3 to 6 vertices;
# 3. the polygons are drawn from the last to the first, every covered pixel sampling the texture
#    where its ray crosses the plane, blended with the over operator.
#
# The planes turn with the camera: no stack switch, no angle artefact ("keine Artefakte, unabhängig
# vom Blickwinkel"), at the price of new polygons for every view. Opacity is corrected per pixel,
# `α = 1 − e^{−κ Δ / cos φ}` (`φ` the ray's angle to the view axis).
#
# Run: `python tutorials/08_slicing3d.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np
from matplotlib.collections import PolyCollection
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets

run = setup("08", "3-D texture slicing", default_size=192, small_size=32)
N = run.size

vol = assets.load_asset("ct_head_headsq")
tf = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)
cam = wv.Camera.orbit(vol, azimuth=35, elevation=25, width=N, height=N, view_up=(0, 0, -1))

# %% [markdown]
# ## The proxy polygons
#
# `trace=True` returns every polygon's world vertices in drawing order (`img.info["polygons"]`) and
# their depths along the view axis (`img.info["slice_depths"]`).

# %%
img = wv.render(vol, tf, cam, method="slicing3d", trace=True)
polys = img.info["polygons"]
nverts = np.array([len(p) for p in polys])
counts = {k: int((nverts == k).sum()) for k in range(3, 7)}
print(f"{img.info['slices']} polygons, step {img.info['step']:.2f} mm; vertices per polygon: "
      + ", ".join(f"{k}: {v}" for k, v in counts.items()))
ray = wv.render(vol, tf, cam, method="raycast")
print(f"slicing3d: {img.info['samples']:,d} samples, {img.info['seconds']:.3f} s; "
      f"RMSE against ray casting {wv.metrics.rmse(img, ray):.4f}")

# %%
fig = plt.figure(figsize=(13, 4.4), layout="constrained")
ax3 = fig.add_subplot(1, 3, 1, projection="3d")
colors = {3: "C0", 4: "C1", 5: "C2", 6: "C3"}
every = max(1, len(polys) // 12)
for p in polys[::every]:
    ax3.add_collection3d(Poly3DCollection([p], facecolor=colors[len(p)], edgecolor="k", lw=0.4, alpha=0.3))
lo, hi = vol.bounds
ax3.set_xlim(lo[0], hi[0]), ax3.set_ylim(lo[1], hi[1]), ax3.set_zlim(lo[2], hi[2])
ax3.set_box_aspect(hi - lo)
ax3.view_init(elev=20, azim=-100)
ax3.quiver(*(vol.center - 0.5 * vol.diagonal * cam.direction), *(0.4 * vol.diagonal * cam.direction),
           color="k", lw=1.5, arrow_length_ratio=0.2)
ax3.set_title(f"every {every}th polygon, seen from aside (arrow = view)", fontsize=9)
for k, c in colors.items():
    ax3.plot([], [], "s", color=c, label=f"{k} vertices: {counts[k]}")
ax3.legend(fontsize=7, loc="upper left")
ax3.tick_params(labelsize=6)

ax = fig.add_subplot(1, 3, 2)
ax.imshow(img.to_uint8(background=(0, 0, 0)), alpha=0.45)
outlines = [cam.project(p)[0] for p in polys[::every]]
ax.add_collection(PolyCollection(outlines, facecolors="none",
                                 edgecolors=[colors[len(p)] for p in polys[::every]], lw=0.8))
ax.set_xlim(0, N), ax.set_ylim(N, 0), ax.set_aspect("equal")
ax.set_xticks([]), ax.set_yticks([])
ax.set_title("the same polygons seen by the camera, over the image", fontsize=9)
show(fig.add_subplot(1, 3, 3), img, "3-D texture slicing: the image", background=(0, 0, 0))
note(fig.axes[-1], f"{img.info['slices']} slices, {img.info['samples']:,d} samples\n"
                   f"RMSE vs ray casting {wv.metrics.rmse(img, ray):.4f}")
run.save(fig, "proxy_polygons")

# %% [markdown]
# Near the front and back corners of the box a plane cuts off a triangle; through the middle it
# cuts hexagons (for a general view) — the polygon is recomputed for every view.
#
# ## No stack switch
#
# The same elevation sweep as in tutorial 07, across the 45° where 2-D slicing changes stacks. Two
# settings of 3-D slicing: the default spacing, and a fixed spacing of 1.5 mm (the smallest voxel
# spacing).

# %%
elevations = [40, 44.9, 45.1, 50] if run.small else list(np.arange(30, 60.1, 1.5)) + [44.9, 45.1]
elevations = sorted(elevations)
runs = {"slicing2d": ("slicing2d", {}), "slicing3d, default Δ": ("slicing3d", {}),
        "slicing3d, Δ = 1.5 mm": ("slicing3d", dict(step=1.5))}
err = {k: [] for k in runs}
slices = {k: [] for k in runs}
for el in elevations:
    c = wv.Camera.orbit(vol, azimuth=90, elevation=el, width=N, height=N, parallel_projection=True,
                        view_up=(0, 0, -1))
    ref = wv.render(vol, tf, c, method="raycast")
    for k, (m, kw) in runs.items():
        im = wv.render(vol, tf, c, method=m, **kw)
        err[k].append(wv.metrics.rmse(im, ref))
        slices[k].append(im.info["slices"])
i0, i1 = elevations.index(44.9), elevations.index(45.1)
for k, e in err.items():
    print(f"{k:22s}: RMSE vs ray casting at 44.9 deg {e[i0]:.4f}, at 45.1 deg {e[i1]:.4f} "
          f"({slices[k][i0]} -> {slices[k][i1]} slices)")

# %% [markdown]
# The view-aligned geometry has no switch, and neither has the default spacing: it is one voxel of
# index space along the view, Δ = 1 / |d / spacing|, which changes smoothly with the view direction
# even though this CT's voxels are anisotropic. Both 3-D slicing settings are smooth across 45°,
# while 2-D slicing jumps when it changes stacks.
#
# ## Slice spacing
#
# More planes, smaller error: the default spacing is the voxel resolution along the view; halving it
# cuts the remaining error two- to threefold at twice the samples, until it nears the floor set by
# the ray-cast reference's own sampling (about 4·10⁻³ here).

# %%
factors = [2.0, 1.0, 0.5] if run.small else [4.0, 2.0, 1.0, 0.5, 0.25]
base = img.info["step"]
sweep = []
for f in factors:
    im = wv.render(vol, tf, cam, method="slicing3d", step=f * base)
    sweep.append((im.info["slices"], wv.metrics.rmse(im, ray), im.info["samples"], im.info["seconds"]))
    print(f"step {f:4g} x default: {im.info['slices']:4d} slices, RMSE {sweep[-1][1]:.4f}, "
          f"{im.info['samples']:>10,d} samples, {im.info['seconds']:.3f} s")

fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 3.4), layout="constrained")
for i, (m, e) in enumerate(err.items()):
    a0.plot(elevations, e, "o-", ms=3, color=f"C{i}", label=m)
a0.axvline(45, color="k", ls=":", lw=1)
a0.set_xlabel("elevation (degrees), azimuth 90°")
a0.set_ylabel("RMSE against ray casting")
a0.legend(fontsize=8)
a0.set_title("view-aligned planes: no jump at 45°", fontsize=9)
a1.loglog([s[0] for s in sweep], [s[1] for s in sweep], "o-", color="C1")
for f, s in zip(factors, sweep):
    a1.annotate(f"Δ = {f:g}×", (s[0], s[1]), fontsize=7, textcoords="offset points", xytext=(4, 4))
a1.minorticks_off()
a1.set_xticks([s[0] for s in sweep], [str(s[0]) for s in sweep])
a1.set_xlabel("number of view-aligned slices")
a1.set_ylabel("RMSE against ray casting")
a1.set_title("slice spacing Δ", fontsize=9)
a1.grid(True, which="both", alpha=0.3)
run.save(fig, "angle_and_spacing")

# %%
run.done()
