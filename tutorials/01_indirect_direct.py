# %% [markdown]
# # 01 · Indirect against direct visualization of the same CT volume
#
# **What this teaches.** There are two ways to show a volume (lecture 11, "Indirekte ↔ Direkte
# Volumenvisualisierung"):
#
# * **indirect**: extract a surface first — the iso-surface `{x : f(x) = level}` as triangles by
#   marching cubes (`wv.isosurface(vol, level)`) — then draw the triangles (`wv.render_mesh(mesh, cam)`);
# * **direct**: give *every* voxel an optical meaning through a transfer function and integrate along
#   the viewing rays (`wv.render(vol, tf, cam)`), with no intermediate geometry.
#
# We render the bundled CT head both ways with the same camera, check that the mesh and the ray-cast
# iso-surface (`model="isosurface"`, the direct method's own surface) agree, and then measure when
# the indirect way wins and when it loses: **noisy** data, **fuzzy** structures without a surface,
# **surfaces hidden behind surfaces**, and the **cost of changing the level**.
#
# Run: `python tutorials/01_indirect_direct.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets
from warpvol.analysis import scenes

run = setup("01", "Indirect against direct visualization", default_size=256, small_size=40)
N = run.size

vol = assets.load_asset("ct_head_headsq")  # raw CT units: air ~100, soft tissue ~1000, bone > 1300
cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=N, height=N, view_up=(0, 0, -1))
BONE, SKIN = 1300.0, 500.0
tf_bone = wv.TransferFunction.preset("ct_bone", range=vol.scalar_range)
tf_skin = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)
bone_color = (0.9, 0.85, 0.75)

# %% [markdown]
# ## The same bone, three pictures
#
# Indirect: the mesh at `level = 1300` drawn by VTK. Direct, surface: the ray caster's first
# crossing of the same level, Phong-shaded. Direct, volume: emission–absorption through the `ct_bone`
# preset, shaded — it shows the soft tissue as a haze and the bone, without any level.

# %%
wv.render_mesh(wv.isosurface(vol, BONE), cam.replace(width=8, height=8))  # warm-up: load VTK first
mesh = wv.isosurface(vol, BONE, backend="pyvista")
t_extract = float(mesh.field_data["seconds"][0])
img_mesh = wv.render_mesh(mesh, cam, color=bone_color)
tf_iso = wv.TransferFunction([(vol.scalar_range[0], *bone_color, 1.0), (vol.scalar_range[1], *bone_color, 1.0)])
img_iso = wv.render(vol, tf_iso, cam, model="isosurface", level=BONE)
img_dvr = wv.render(vol, tf_bone, cam, shading=wv.Phong())
hit_m, hit_r = img_mesh.alpha > 0.5, img_iso.alpha > 0.5
iou = float((hit_m & hit_r).sum() / max(1, (hit_m | hit_r).sum()))
both = hit_m & hit_r & np.isfinite(img_mesh.depth) & np.isfinite(img_iso.depth)
depth_diff = np.abs(img_mesh.depth[both] - img_iso.depth[both])
area = wv.surface_area(mesh)
print(f"mesh at level {BONE:g}: {mesh.n_cells:,d} triangles, {mesh.n_points:,d} points, extracted in "
      f"{t_extract:.3f} s, drawn in {img_mesh.info['seconds']:.3f} s; bone surface area {area / 100:.0f} cm^2")
print(f"mesh vs ray-cast iso-surface: silhouette IoU {iou:.3f}, depth difference median "
      f"{np.median(depth_diff):.3f} mm (voxel 3.2 x 3.2 x 1.5 mm), 95th percentile {np.percentile(depth_diff, 95):.3f} mm")
print(f"ray-cast iso-surface {img_iso.info['seconds']:.3f} s, DVR {img_dvr.info['seconds']:.3f} s")

fig, axs = plt.subplots(1, 3, figsize=(12, 4.2), layout="constrained")
show(axs[0], img_mesh, f"indirect: marching cubes at {BONE:g}, VTK", background=(0, 0, 0))
show(axs[1], img_iso, f"direct: ray-cast iso-surface at {BONE:g}", background=(0, 0, 0))
show(axs[2], img_dvr, "direct: emission–absorption (ct_bone)", background=(0, 0, 0))
note(axs[0], f"{mesh.n_cells:,d} triangles\nextract {t_extract * 1e3:.0f} ms + draw "
             f"{img_mesh.info['seconds'] * 1e3:.0f} ms")
note(axs[1], f"IoU with the mesh {iou:.3f}\nmedian depth difference {np.median(depth_diff):.2f} mm\n"
             f"{img_iso.info['seconds'] * 1e3:.0f} ms")
note(axs[2], f"{img_dvr.info['samples']:,d} samples\n{img_dvr.info['seconds'] * 1e3:.0f} ms")
fig.suptitle("One CT volume: a surface extracted first, or every voxel integrated", fontsize=11)
run.save(fig, "isosurface_vs_dvr")

# %% [markdown]
# Where the data *has* a sharp surface at a known level, the indirect route is compact (a mesh of
# some 75 000 triangles here), measurable (the surface area above) and, once extracted, cheap to
# redraw on any graphics card. The two surface pictures agree to a fraction of a voxel: both find the
# same crossing of the trilinear field.
#
# ## Where the indirect way loses
#
# **Noise.** Add Gaussian noise to the CT (σ in raw units; bone is ~1300 above air). Every noise
# blob that crosses the level becomes a little closed surface and the true surface gets holes: the
# triangle count and the "surface area" grow with σ although the anatomy has not changed. DVR
# degrades gradually — the integral averages the noise along each ray.
#
# **Fuzzy structures.** A Gaussian density (`scenes.gaussian_blob`) has no surface: each level gives a
# sphere of a different radius, a yes/no answer; DVR shows the density as it falls off.
#
# **Surfaces behind surfaces.** The skin surface (`level 500`) hides the bone completely; DVR with
# the `ct_skin` preset makes the skin semi-transparent and shows both.

# %%
rng = np.random.default_rng(0)
sigmas = [0, 150] if run.small else [0, 50, 100, 150, 200]
data = vol.data.astype(np.float32)
noisy = {}
for s in sigmas:
    v = wv.Volume(data + rng.normal(0.0, s, data.shape).astype(np.float32) if s else data, spacing=vol.spacing)
    m = wv.isosurface(v, BONE)
    d = wv.render(v, tf_bone, cam, shading=wv.Phong())
    noisy[s] = (v, m, d)
dvr_clean = noisy[0][2]
for s, (v, m, d) in noisy.items():
    print(f"noise sigma {s:4d}: mesh {m.n_cells:>9,d} triangles ({m.n_cells / noisy[0][1].n_cells:5.1f}x), "
          f"area {wv.surface_area(m) / 100:7.0f} cm^2; DVR RMSE vs noise-free {wv.metrics.rmse(d, dvr_clean):.4f}")

blob = scenes.gaussian_blob(shape=(48, 48, 48), sigma=7.0)
cam_b = wv.Camera.orbit(blob.volume, azimuth=30, elevation=20, width=N, height=N)
blob_levels = [0.2, 0.5, 0.8]
blob_meshes = {lv: wv.isosurface(blob.volume, lv) for lv in blob_levels}
blob_dvr = wv.render(blob.volume, blob.tf, cam_b)
radii = {lv: float(np.sqrt(2 * np.log(1 / lv)) * 7.0) for lv in blob_levels}
for lv, m in blob_meshes.items():
    print(f"blob level {lv}: sphere of radius {radii[lv]:.1f} voxels (exact sqrt(2 ln(1/level)) sigma), "
          f"area {wv.surface_area(m):.0f} vs 4 pi r^2 = {4 * np.pi * radii[lv] ** 2:.0f}")

skin_mesh = wv.isosurface(vol, SKIN)
img_skin_mesh = wv.render_mesh(skin_mesh, cam, color=(0.96, 0.8, 0.69))  # ct_skin's skin colour
img_skin_dvr = wv.render(vol, tf_skin, cam, shading=wv.Phong())
# the skin layer alone: the ct_skin TF with its bone part (above 30 % of the range) made transparent
cut = vol.scalar_range[0] + 0.3 * (vol.scalar_range[1] - vol.scalar_range[0])
pts = [p for p in tf_skin.points.tolist() if p[0] <= cut]
tf_skin_only = wv.TransferFunction(pts + [[cut, *pts[-1][1:4], 0.0], [vol.scalar_range[1], *pts[-1][1:4], 0.0]],
                                   unit_distance=tf_skin.unit_distance)
skin_alpha = wv.render(vol, tf_skin_only, cam).alpha
bone_px = hit_r  # where a ray reaches bone (ray-cast iso-surface above)
through_skin = float(np.mean(1.0 - skin_alpha[bone_px]))
print(f"skin mesh covers {np.mean(img_skin_mesh.alpha[bone_px] > 0.5):.0%} of the {bone_px.sum():,d} pixels "
      f"whose ray reaches bone: all hidden. DVR: the skin layer lets {through_skin:.0%} of the bone's light "
      f"through (mean transmittance 1 - A_skin)")

# %%
fig, axs = plt.subplots(3, 4, figsize=(13, 10), layout="constrained")
s_hi = sigmas[-1]
show(axs[0, 0], img_mesh, "mesh, no noise", background=(0, 0, 0))
show(axs[0, 1], wv.render_mesh(noisy[s_hi][1], cam, color=bone_color), f"mesh, noise σ = {s_hi}", background=(0, 0, 0))
show(axs[0, 2], noisy[s_hi][2], f"DVR, noise σ = {s_hi}", background=(0, 0, 0))
note(axs[0, 0], f"{noisy[0][1].n_cells:,d} triangles")
note(axs[0, 1], f"{noisy[s_hi][1].n_cells:,d} triangles")
note(axs[0, 2], f"RMSE vs noise-free {wv.metrics.rmse(noisy[s_hi][2], dvr_clean):.4f}")
axs[0, 3].plot(sigmas, [noisy[s][1].n_cells / 1e3 for s in sigmas], "o-", color="C3")
axs[0, 3].set_xlabel("noise σ (raw CT units)")
axs[0, 3].set_ylabel("mesh triangles (thousands)", color="C3")
ax2 = axs[0, 3].twinx()
ax2.plot(sigmas, [wv.metrics.rmse(noisy[s][2], dvr_clean) for s in sigmas], "s--", color="C0")
ax2.set_ylabel("DVR RMSE vs noise-free", color="C0")
axs[0, 3].set_title("noise: the mesh fragments, DVR degrades gently", fontsize=9)
for ax, lv in zip(axs[1, :3], blob_levels):
    show(ax, wv.render_mesh(blob_meshes[lv], cam_b, color=(0.9, 0.6, 0.3)), f"blob mesh at level {lv}",
         background=(0, 0, 0))
    note(ax, f"radius {radii[lv]:.1f} voxels")
show(axs[1, 3], blob_dvr, "blob, DVR (no level)", background=(0, 0, 0))
show(axs[2, 0], img_skin_mesh, f"skin mesh, level {SKIN:g}", background=(0, 0, 0))
show(axs[2, 1], img_skin_dvr, "DVR, ct_skin preset", background=(0, 0, 0))
show(axs[2, 2], img_mesh, f"bone mesh, level {BONE:g}", background=(0, 0, 0))
note(axs[2, 0], f"hides bone on {np.mean(img_skin_mesh.alpha[bone_px] > 0.5):.0%}\nof the bone pixels")
note(axs[2, 1], f"skin transmits {through_skin:.0%}\nof the bone's light")
axs[2, 3].axis("off")
axs[2, 3].text(0.0, 0.5, "Indirect: one level, one opaque surface.\nTo see the bone, extract it\n"
               "separately and draw the skin\ntransparent (depth sorting).\n\nDirect: both in one image,\n"
               "weighted by the transfer function.", fontsize=9, va="center")
fig.suptitle("Where the indirect route loses: noise, fuzzy density, surfaces behind surfaces", fontsize=11)
run.save(fig, "where_indirect_loses")

# %% [markdown]
# ## The cost of changing the level
#
# Exploring a data set means trying levels. Indirect: every new level is a new extraction over all
# voxels and a new mesh whose size depends on the level, then a draw. Direct: a new transfer function
# costs one render and no preprocessing. Once a level is settled, every *new view* of the mesh is only
# a draw — the indirect route's real advantage, and on a GPU a large one.

# %%
levels = [500, 1300, 2500] if run.small else [300, 500, 800, 1000, 1300, 1600, 2000, 2500, 3000]
rows = []
best = lambda f: min(f() for _ in range(2))  # the faster of two runs: the machine may be shared
for lv in levels:
    m = wv.isosurface(vol, lv)
    t_ex = best(lambda: float(wv.isosurface(vol, lv).field_data["seconds"][0]))
    draw = best(lambda: wv.render_mesh(m, cam, color=bone_color).info["seconds"])
    tf_lv = wv.TransferFunction([(lv - 100, *bone_color, 0.0), (lv, *bone_color, 0.9), (vol.scalar_range[1], *bone_color, 0.9)],
                                unit_distance=1.0)
    t_dvr = best(lambda: wv.render(vol, tf_lv, cam, shading=wv.Phong()).info["seconds"])
    rows.append((lv, m.n_cells, t_ex, draw, t_dvr))
    print(f"level {lv:5d}: {m.n_cells:>7,d} triangles, extract {t_ex * 1e3:6.1f} ms + draw {draw * 1e3:6.1f} ms; "
          f"DVR with a TF step at the level {t_dvr * 1e3:6.1f} ms")
views = [wv.Camera.orbit(vol, azimuth=a, elevation=20, width=N, height=N, view_up=(0, 0, -1)) for a in (0, 60, 120)]
t_mesh_views = np.mean([best(lambda: wv.render_mesh(mesh, c, color=bone_color).info["seconds"]) for c in views])
t_dvr_views = np.mean([best(lambda: wv.render(vol, tf_bone, c, shading=wv.Phong()).info["seconds"]) for c in views])
print(f"new views of a settled level: mesh draw {t_mesh_views * 1e3:.1f} ms, DVR {t_dvr_views * 1e3:.1f} ms per view; "
      f"memory: mesh {(mesh.n_points * 3 * 8 + mesh.n_cells * 4 * 8) / 2**20:.1f} MiB vs volume "
      f"{vol.data.nbytes / 2**20:.1f} MiB")

fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
lv = [r[0] for r in rows]
ax.bar(lv, [r[2] * 1e3 for r in rows], width=120, color="C3", label="indirect: extract")
ax.bar(lv, [r[3] * 1e3 for r in rows], bottom=[r[2] * 1e3 for r in rows], width=120, color="C1",
       label="indirect: draw")
ax.plot(lv, [r[4] * 1e3 for r in rows], "ko-", label="direct: render with a new TF")
ax.set_xlabel("iso level (raw CT units)")
ax.set_ylabel("ms per level change")
ax2 = ax.twinx()
ax2.plot(lv, [r[1] / 1e3 for r in rows], "s--", color="C0", label="triangles")
ax2.set_ylabel("mesh triangles (thousands)", color="C0")
ax.legend(fontsize=8, loc="upper right")
note(ax, f"per new view at a fixed level: mesh {t_mesh_views * 1e3:.0f} ms, DVR {t_dvr_views * 1e3:.0f} ms",
     loc="upper left")
run.save(fig, "level_cost")

# %% [markdown]
# On this small volume (64 × 64 × 93 voxels) a level change costs about the same either way; the
# extraction grows with the number of voxels and the mesh with the level's surface (here 1.5 k to
# 90 k triangles, and at its largest more memory than the int16 volume itself), while a DVR render
# grows with pixels × samples. New views of a fixed level clearly favour the mesh.

# %%
run.done()
