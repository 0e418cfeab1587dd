# %% [markdown]
# # 06 · Lighting: none, diffuse, specular; forward against central differences
#
# **What this teaches.** A volume has no surfaces, but its scalar field has a **gradient**, and the
# gradient is normal to the iso-surfaces (lecture 11.2, "Beleuchtung"). With `n = ∇f / |∇f|` every
# sample can be lit by the Blinn–Phong model (`wv.Phong`),
#
# $$L = c\,(k_a + k_d\,|n\cdot l|) + k_s\,|n\cdot h|^p,\qquad h = \frac{l + v}{|l + v|},$$
#
# which turns the lecture's figure (A) *ohne Beleuchtung* into (B) *diffuses Licht* and
# (C) *spekulares Licht*. On voxel data the derivative is a finite difference, per axis
#
# * **forward**: `∂f/∂x ≈ (f(x + d) − f(x)) / d` — error `O(d)`, and biased half a voxel forward;
# * **central**: `∂f/∂x ≈ (f(x + d) − f(x − d)) / 2d` — error `O(d²)`, one more sample per axis.
#
# We light the CT head three ways, then measure both differences on a sphere, whose exact normals
# give an exact image (`warpvol.analysis.scenes.sphere(...).exact(cam, model="isosurface")`).
#
# Run: `python tutorials/06_lighting.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets
from warpvol.analysis import scenes

run = setup("06", "Lighting and gradients", default_size=256, small_size=40)
N = run.size

vol = assets.load_asset("ct_head_headsq")
tf = wv.TransferFunction.preset("ct_bone", range=vol.scalar_range)
cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=N, height=N, view_up=(0, 0, -1))

# %% [markdown]
# ## (A) no lighting, (B) diffuse, (C) specular
#
# The light is a headlight (`light_direction=None`: toward the eye). (B) has `k_a = 0.3, k_d = 0.7`,
# (C) adds a white highlight `k_s = 0.6, p = 32`.

# %%
lights = {
    "(A) no lighting": None,
    "(B) diffuse": wv.Phong(ambient=0.3, diffuse=0.7, specular=0.0),
    "(C) diffuse + specular": wv.Phong(ambient=0.3, diffuse=0.7, specular=0.6, shininess=32),
}
lit = {name: min((wv.render(vol, tf, cam, shading=ph) for _ in range(2)), key=lambda i: i.info["seconds"])
       for name, ph in lights.items()}  # the faster of two runs, for a fair timing
t_unlit = lit["(A) no lighting"].info["seconds"]
for name, img in lit.items():
    print(f"{name:24s} {img.info['seconds']:.3f} s ({img.info['seconds'] / t_unlit:.1f}x unlit), "
          f"mean luminance {img.over((0, 0, 0)).mean():.3f}")

fig, axs = plt.subplots(1, 3, figsize=(11, 3.9))
for ax, (name, img) in zip(axs, lit.items()):
    show(ax, img, name, background=(0, 0, 0))
    note(ax, f"{img.info['seconds'] * 1e3:.0f} ms ({img.info['seconds'] / t_unlit:.1f}x)")
fig.suptitle("The lecture's figures A, B, C: gradient normals make the bone's shape readable", fontsize=10)
run.save(fig, "lighting_abc")

# %% [markdown]
# Lighting costs the gradient: 6 more field samples per lit sample (central), only where the sample
# is visible (warpvol skips it for transparent samples).
#
# ## Forward against central differences, measured
#
# An iso-surface of a sphere's distance field, lit by a purely diffuse headlight
# (`k_a = k_s = 0, k_d = 1`, white), has pixel value `|n · l|`, so `arccos(pixel)` is the angle between
# the computed normal and the light. Against the exact sphere that gives an **angle error in
# degrees** per pixel. Refining the grid by 2 should divide the error by 2 (forward, first order) or
# by 4 (central, second order).

# %%
grids = [16, 32] if run.small else [16, 32, 64, 128]
diffuse = wv.Phong(ambient=0.0, diffuse=1.0, specular=0.0)
angle_err = {"central": [], "forward": []}
maps = {}
M = max(N, 64)
for n in grids:
    sph = scenes.sphere(shape=(n, n, n), color=(1.0, 1.0, 1.0))
    cam_s = wv.Camera.orbit(sph.volume, azimuth=30, elevation=20, width=M, height=M, zoom=1.5,
                            parallel_projection=True)
    exact = sph.exact(cam_s, model="isosurface", shading=diffuse)
    for g in angle_err:
        img = wv.render(sph.volume, sph.tf, cam_s, model="isosurface", level=0.0, shading=diffuse, gradient=g)
        both = (img.alpha > 0) & (exact[..., 3] > 0)
        err = np.abs(np.degrees(np.arccos(np.clip(img.rgba[..., 0], 0, 1)))
                     - np.degrees(np.arccos(np.clip(exact[..., 0], 0, 1))))
        angle_err[g].append(float(err[both].mean()))
        if n == grids[1]:
            maps[g] = (img, np.where(both, err, np.nan))
    maps["exact"] = exact
print("mean angle error between computed and exact normal-to-light angle (degrees):")
for g, errs in angle_err.items():
    order = wv.metrics.convergence_order([1 / (n - 1) for n in grids], errs)
    print(f"  {g:8s} " + "  ".join(f"{n}^3: {e:.3f}" for n, e in zip(grids, errs)) + f"   observed order {order:.2f}")

# %%
fig = plt.figure(figsize=(13, 3.8), layout="constrained")
gs = fig.add_gridspec(1, 4, width_ratios=[1, 1, 1, 1.3])
n = grids[1]
for i, g in enumerate(("central", "forward")):
    ax = fig.add_subplot(gs[0, i])
    im = ax.imshow(maps[g][1], cmap="magma", vmin=0, vmax=np.nanpercentile(maps["forward"][1], 99))
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(f"{g} differences, {n}³: angle error (°)", fontsize=9)
    note(ax, f"mean {np.nanmean(maps[g][1]):.2f}°")
fig.colorbar(im, ax=ax, fraction=0.046)
ax = fig.add_subplot(gs[0, 2])
show(ax, maps["forward"][0], f"forward, {n}³ (lit)", background=(0, 0, 0))
ax = fig.add_subplot(gs[0, 3])
h = np.array([1 / (n - 1) for n in grids])
for i, (g, errs) in enumerate(angle_err.items()):
    p = wv.metrics.convergence_order(h, errs)
    ax.loglog(grids, errs, "o-", color=f"C{i}", label=f"{g}: order {p:.2f}")
ax.set_xlabel("grid n (voxels per axis)")
ax.set_ylabel("mean angle error (°)")
ax.minorticks_off()
ax.set_xticks(grids, [str(g) for g in grids])
ax.grid(True, which="both", alpha=0.3)
ax.legend(fontsize=8)
fig.suptitle("Normals of a sphere: forward differences are first order, central second", fontsize=10)
run.save(fig, "gradient_error")

# %% [markdown]
# The forward difference evaluates the slope half a voxel ahead, so its error has a direction and
# the map is lopsided; the central difference is symmetric, and its error shrinks fourfold per grid
# refinement against twofold for the forward one.
#
# ## The same choice on the CT head

# %%
spec = lights["(C) diffuse + specular"]
central = lit["(C) diffuse + specular"]
forward = wv.render(vol, tf, cam, shading=spec, gradient="forward")
diff = wv.metrics.error_map(central, forward)
print(f"CT head, forward vs central: max |difference| {diff.max():.3f}, mean {diff.mean():.4f}; "
      f"{forward.info['seconds']:.3f} s vs {central.info['seconds']:.3f} s")
fig, axs = plt.subplots(1, 3, figsize=(11, 3.9))
show(axs[0], central, "central differences", background=(0, 0, 0))
show(axs[1], forward, "forward differences", background=(0, 0, 0))
im = axs[2].imshow(diff, cmap="magma")
axs[2].set_xticks([]), axs[2].set_yticks([])
axs[2].set_title("|central − forward|", fontsize=9)
fig.colorbar(im, ax=axs[2], fraction=0.046)
note(axs[2], f"max {diff.max():.3f}\nmean {diff.mean():.4f}")
run.save(fig, "ct_forward_central")

# %%
run.done()
