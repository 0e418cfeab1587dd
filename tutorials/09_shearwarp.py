# %% [markdown]
# # 09 · Shear-warp, step by step
#
# **What this teaches.** Shear-warp (Lacroute & Levoy 1994; lecture 11.4) factors the viewing
# transformation into a **shear** of the volume's slices and a 2-D **warp**:
#
# 1. pick the **principal axis** `k'`, the grid axis most parallel to the view (`max |d_a / spacing_a|`);
# 2. **shear**: translate slice `k'` by `(s_i k', s_j k')` with `s = −(d_i'/d_k', d_j'/d_k')` — now every
#    viewing ray is *perpendicular* to the slices, so each slice is resampled with one bilinear weight
#    pair for all its voxels;
# 3. **composite** the slices front to back into the *intermediate image* on the base plane (a
#    slice-parallel plane, distorted: "Projiziertes Bild auf die Basisebene ist verzerrt"). As in
#    Lacroute & Levoy the voxels are classified once, so each slice sample resamples extinction and
#    extinction-weighted colour `(κc, κ)` (`classification="pre"`, the default; `"post"` resamples
#    the scalar and classifies every sample, exact but about twice the time);
# 4. **warp** the intermediate image onto the final image with a 2-D affine map (a homography under
#    perspective, where slice `k'` is also scaled by `(k' − e_k)/(k_base − e_k)` about the eye).
#
# `img.info` exposes each stage: `principal_axis`, `shear`, `intermediate` (the base-plane RGBA, row
# `v` along `j'`, column `u` along `i'`), `warp_matrix` (final pixel `(col + ½, row + ½, 1)` → base-plane
# `(u, v, w)`), `slice_length` and `voxels`.
#
# Run: `python tutorials/09_shearwarp.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets

run = setup("09", "Shear-warp step by step", default_size=192, small_size=32)
N = run.size

vol = assets.load_asset("ct_head_headsq")
tf = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)
cam = wv.Camera.orbit(vol, azimuth=25, elevation=15, width=N, height=N, view_up=(0, 0, -1),
                      parallel_projection=True)
wv.render(vol, tf, cam.replace(width=8, height=8), method="shearwarp")  # warm-up: load the kernels first
img = wv.render(vol, tf, cam, method="shearwarp")
ray = wv.render(vol, tf, cam, method="raycast")
info = img.info
k = info["principal_axis"]
i_ax, j_ax = (k + 1) % 3, (k + 2) % 3
s_i, s_j = info["shear"]
n = vol.dimensions
inter = info["intermediate"]
print(f"principal axis k' = {'xyz'[k]} ({n[k]} slices); i' = {'xyz'[i_ax]}, j' = {'xyz'[j_ax]}; "
      f"shear s = ({s_i:+.3f}, {s_j:+.3f}) base-plane pixels per slice")
print(f"intermediate image {inter.shape[1]} x {inter.shape[0]} (= {n[i_ax]} + |s_i| ({n[k]} - 1) by "
      f"{n[j_ax]} + |s_j| ({n[k]} - 1)); slice path length {info['slice_length']:.3f} mm")
print(f"composite {info['composite_seconds'] * 1e3:.1f} ms, warp {info['warp_seconds'] * 1e3:.1f} ms, "
      f"{info['voxels']:,d} voxel samples (ray casting: {ray.info['samples']:,d} samples); "
      f"RMSE against ray casting {wv.metrics.rmse(img, ray):.4f}")

# %% [markdown]
# ## 1–2. Shear: from oblique rays to perpendicular rays
#
# A cut through the volume along `(i', k')`: every 6th slice as a line. Left, object space: the rays
# (arrows) cross the slices obliquely. Right, sheared object space: slice `k'` moved by `s_i k'`, the
# same rays now run straight down — the composite is a plain per-pixel loop over the slices.

# %%
fig, axs = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained", sharey=True)
ks = np.arange(0, n[k], 6)
off = max(0.0, -s_i * (n[k] - 1))  # keep the base plane at u >= 0
for ax, sheared in zip(axs, (False, True)):
    for kk in ks:
        shift = off + s_i * kk if sheared else 0.0
        ax.plot([shift, shift + n[i_ax] - 1], [kk, kk], color="C0", lw=1.2)
    # rays that stay inside the volume, by their entry i'_0 on slice 0: i'(k') = i'_0 - s_i k'
    for i0 in np.linspace(max(0.0, s_i * (n[k] - 1)), min(n[i_ax] - 1.0, n[i_ax] - 1 + s_i * (n[k] - 1)), 5):
        i_end = i0 - s_i * (n[k] - 1)
        start, end = ((off + i0, 0), (off + i0, n[k] - 1)) if sheared else ((i0, 0), (i_end, n[k] - 1))
        ax.annotate("", end, start, arrowprops=dict(arrowstyle="->", color="C3"))
    ax.set_xlabel(f"i' = {'xyz'[i_ax]} (voxels){'  shifted by s_i k' if sheared else ''}")
    ax.set_title("sheared: rays perpendicular to the slices" if sheared else "object space: rays oblique",
                 fontsize=9)
axs[0].set_ylabel(f"slice k' = {'xyz'[k]}")
axs[0].invert_yaxis()
note(axs[1], f"s_i = {s_i:+.3f} per slice", loc="lower right")
run.save(fig, "shear")

# %% [markdown]
# ## 3–4. The intermediate image, then the warp
#
# The intermediate image is composited on the base plane at voxel resolution; the footprints of the
# first, middle and last slice (rectangles, translated by the shear) show how it is assembled. The
# warp matrix maps each final pixel into it; its inverse carries the base plane's outline into the
# final image (the yellow parallelogram).

# %%
M = info["warp_matrix"]
Minv = np.linalg.inv(M)
Hb, Wb = inter.shape[:2]
corners = np.array([[0, 0, 1], [Wb - 1, 0, 1], [Wb - 1, Hb - 1, 1], [0, Hb - 1, 1], [0, 0, 1]], float)
p = corners @ Minv.T
outline = p[:, :2] / p[:, 2:3] - 0.5  # continuous pixel position -> imshow coordinates
off_v = max(0.0, -s_j * (n[k] - 1))

fig = plt.figure(figsize=(13, 4.2), layout="constrained")
gs = fig.add_gridspec(1, 3, width_ratios=[Wb / Hb, 1, 1])
ax = fig.add_subplot(gs[0, 0])
ax.imshow(wv.Image(inter).to_uint8(background=(0, 0, 0)), origin="lower")
for kk, c in zip((0, n[k] // 2, n[k] - 1), ("C0", "C1", "C2")):
    u0, v0 = off + s_i * kk, off_v + s_j * kk
    ax.add_patch(plt.Rectangle((u0, v0), n[i_ax] - 1, n[j_ax] - 1, fill=False, ec=c, lw=1.2,
                               label=f"slice k' = {kk}"))
ax.legend(fontsize=7, loc="upper right")
ax.set_xlabel(f"u (along i' = {'xyz'[i_ax]})")
ax.set_ylabel(f"v (along j' = {'xyz'[j_ax]})")
ax.set_title(f"intermediate image {Wb} x {Hb} on the base plane", fontsize=9)
ax = fig.add_subplot(gs[0, 1])
show(ax, img, "warped: the shear-warp image", background=(0, 0, 0))
ax.plot(outline[:, 0], outline[:, 1], "y-", lw=1)
ax.set_xlim(-0.5, N - 0.5), ax.set_ylim(N - 0.5, -0.5)
note(ax, f"RMSE vs ray casting {wv.metrics.rmse(img, ray):.4f}\n"
         f"composite {info['composite_seconds'] * 1e3:.0f} ms + warp {info['warp_seconds'] * 1e3:.0f} ms")
show(fig.add_subplot(gs[0, 2]), ray, "ray casting, same camera", background=(0, 0, 0))
print("warp matrix (final pixel -> base plane):\n" + np.array2string(M, precision=4, suppress_small=True))
run.save(fig, "intermediate_and_warp")

# %% [markdown]
# ## Error against the angle
#
# Shear-warp resamples twice: bilinearly in each slice, then bilinearly in the warp — and the warp
# interpolates *composited* colours between base-plane pixels, which for a sharp TF acts like
# pre-classification (tutorial 05). At 45° the principal axis flips. Orthographic, azimuth swept at
# elevation 0, against ray casting, with 2-D slicing (one sample per slice as well, but a single
# resampling) for comparison:

# %%
azimuths = [0, 20, 40, 44, 46] if run.small else list(np.arange(0, 90.1, 3.0)) + [44.5, 45.5]
azimuths = sorted(azimuths)
sweep = []
for az in azimuths:
    c = wv.Camera.orbit(vol, azimuth=az, elevation=0, width=N, height=N, view_up=(0, 0, -1),
                        parallel_projection=True)
    sw = wv.render(vol, tf, c, method="shearwarp")
    rc = wv.render(vol, tf, c, method="raycast")
    sweep.append((wv.metrics.rmse(sw, rc), sw.info["principal_axis_name"], max(map(abs, sw.info["shear"])),
                  wv.metrics.rmse(wv.render(vol, tf, c, method="slicing2d"), rc)))
for az, (e, ax_name, sh, e2) in zip(azimuths, sweep):
    if az in (0, 20, 40, 44.5, 45.5, 90):
        print(f"azimuth {az:5.1f}: principal axis {ax_name}, max |shear| = {sh:.3f}, RMSE vs ray casting "
              f"{e:.4f} (slicing2d {e2:.4f})")

# %% [markdown]
# Measured on this head, the error is not smallest on the axis: there every ray runs exactly along a
# voxel column, the base plane holds one composite per column, and the warp's interpolation between
# columns of the sharp skin layer is the largest error; a slight shear already mixes neighbouring
# columns along each ray. Exactly at 45° the shear is one whole voxel per slice, the rays again run
# through voxel centres, and the same spike appears. (The growth of the *sampling distance*
# `spacing / cos θ` toward 45° is there too — it is common to all slice-based methods.)
#
# ## Perspective
#
# Under perspective each slice is scaled about the eye's projection as well as shifted, so the
# bilinear weights vary per pixel and the warp is a homography (the last row of the warp matrix is
# no longer `(0, 0, 1)`).

# %%
cam_p = cam.replace(parallel_projection=False, view_angle=40)
pimg = wv.render(vol, tf, cam_p, method="shearwarp")
pray = wv.render(vol, tf, cam_p, method="raycast")
Mp = pimg.info["warp_matrix"]
print(f"perspective: principal axis {pimg.info['principal_axis_name']}, intermediate "
      f"{pimg.info['intermediate'].shape[1]} x {pimg.info['intermediate'].shape[0]}, warp last row "
      f"{np.array2string(Mp[2], precision=5)}; RMSE vs ray casting {wv.metrics.rmse(pimg, pray):.4f}")

fig = plt.figure(figsize=(14, 3.8), layout="constrained")
gs = fig.add_gridspec(1, 4, width_ratios=[1.4, 1.2, 1, 1])
ax = fig.add_subplot(gs[0, 0])
for name in ("x", "y", "z"):
    sel = [i for i, s in enumerate(sweep) if s[1] == name]
    if sel:
        ax.plot([azimuths[i] for i in sel], [sweep[i][0] for i in sel], "o-", ms=3,
                label=f"shear-warp, principal axis {name}")
ax.plot(azimuths, [s[3] for s in sweep], "k--", lw=1, label="slicing2d")
ax.axvline(45, color="k", ls=":", lw=1)
ax.set_xlabel("azimuth (degrees), elevation 0")
ax.set_ylabel("RMSE against ray casting")
ax.legend(fontsize=7)
ax.set_title("orthographic views around the head", fontsize=9)
pi = pimg.info["intermediate"]
ax = fig.add_subplot(gs[0, 1])
ax.imshow(wv.Image(pi).to_uint8(background=(0, 0, 0)), origin="lower")
ax.set_title(f"perspective intermediate image {pi.shape[1]} x {pi.shape[0]}", fontsize=9)
show(fig.add_subplot(gs[0, 2]), pimg, "perspective shear-warp", background=(0, 0, 0))
note(fig.axes[-1], f"RMSE vs ray casting\n{wv.metrics.rmse(pimg, pray):.4f}")
show(fig.add_subplot(gs[0, 3]), pray, "perspective ray casting", background=(0, 0, 0))
run.save(fig, "error_and_perspective")

# %%
run.done()
