# %% [markdown]
# # 11 · Maximum and minimum intensity projection against DVR
#
# **What this teaches.** Maximum intensity projection (lecture 11.6) does not solve the volume
# rendering integral: each pixel shows the **largest** scalar along its ray,
# `s* = max_t s(x(t))` (MinIP: the smallest). It needs no opacity design — noisy data and bright,
# contrast-filled vessels (angiography) come out well — but the maximum does not depend on the order of
# the samples, so the image carries **no depth cue**: which vessel is in front cannot be told, and the
# view from behind is the exact mirror of the view from the front. The 3-D impression comes from
# **rotation**. We compare MIP, MinIP and emission–absorption DVR on the bundled carotid MR
# angiography (`mra_carotid`, 76 × 49 × 45 voxels), then show the missing depth cue on two crossing
# tubes where we know the answer.
#
# Run: `python tutorials/11_mip.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets

run = setup("11", "MIP and MinIP against DVR", default_size=192, small_size=32)
N = run.size

vol = assets.load_asset("mra_carotid")
tf = wv.TransferFunction.preset("angio", range=vol.scalar_range)
print(vol, "scalar range", vol.scalar_range)


def camera(az, el=0.0):
    return wv.Camera.orbit(vol, azimuth=az, elevation=el, width=N, height=N, parallel_projection=True, zoom=1.1)


# %% [markdown]
# ## Three projections of the same angiogram
#
# DVR with the `angio` preset and Phong shading; MIP and MinIP shown as the projected scalar
# `img.scalar` in grey (NaN where the ray misses the volume).

# %%
cam = camera(0)
dvr = wv.render(vol, tf, cam, shading=wv.Phong())
mip = wv.render(vol, tf, cam, model="mip")
minip = wv.render(vol, tf, cam, model="minip")
for name, img in (("DVR (emission-absorption, shaded)", dvr), ("MIP", mip), ("MinIP", minip)):
    print(f"{name:34s} {img.info['seconds'] * 1e3:6.1f} ms, {img.info['samples']:>9,d} samples")
inside = np.isfinite(mip.scalar)
print(f"MIP scalar {np.nanmin(mip.scalar):.0f} ... {np.nanmax(mip.scalar):.0f}; "
      f"MinIP scalar {np.nanmin(minip.scalar):.0f} ... {np.nanmax(minip.scalar):.0f} "
      f"(vessels > 200, background ~120-140)")

fig, axs = plt.subplots(1, 3, figsize=(12, 4), layout="constrained")
show(axs[0], dvr, "DVR: emission–absorption, shaded", background=(0, 0, 0))
for ax, img, name in ((axs[1], mip, "MIP: max along the ray"), (axs[2], minip, "MinIP: min along the ray")):
    ax.set_facecolor("k")
    im = ax.imshow(img.scalar, cmap="gray", vmin=np.nanmin(img.scalar), vmax=np.nanmax(img.scalar))
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(name, fontsize=9)
    note(ax, f"{img.info['seconds'] * 1e3:.0f} ms")
    fig.colorbar(im, ax=ax, fraction=0.046, label="projected scalar")
note(axs[0], f"{dvr.info['seconds'] * 1e3:.0f} ms")
run.save(fig, "dvr_mip_minip")

# %% [markdown]
# MIP shows every vessel at once, with its brightest value; DVR shows the vessel *surfaces* and hides
# what lies behind. MinIP shows the darkest material on each ray — useful for air-filled structures
# (airways in CT); on an angiogram it shows the background and loses the vessels entirely.
#
# ## No depth cue: front and back views are mirror images
#
# Seen from azimuth 0° and from 180° (the opposite side), orthographic, every ray of one view runs
# along a ray of the other in the opposite direction. The maximum of a set does not depend on its
# order, so the MIP from behind, mirrored, equals the MIP from the front (up to the sample positions,
# which start from the other end of the ray); DVR's over operator does depend on the order.

# %%
back = camera(180)
mip_b = wv.render(vol, tf, back, model="mip")
dvr_b = wv.render(vol, tf, back, shading=wv.Phong())
mirror = lambda a: a[:, ::-1]
d_mip = float(np.nanmax(np.abs(mirror(mip_b.scalar) - mip.scalar)) / vol.scalar_range[1])
d_dvr = wv.metrics.rmse(mirror(dvr_b.rgba), dvr.rgba)
d_mip_rmse = wv.metrics.rmse(mirror(mip_b.rgba), mip.rgba)
max_mip, max_dvr = wv.metrics.max_abs(mirror(mip_b.rgba), mip.rgba), wv.metrics.max_abs(mirror(dvr_b.rgba), dvr.rgba)
print(f"front vs mirrored back: MIP RMSE {d_mip_rmse:.4f}, max {max_mip:.3f} (max scalar difference "
      f"{d_mip:.1%} of the range: sample positions only); DVR RMSE {d_dvr:.4f}, max {max_dvr:.3f}")

fig, axs = plt.subplots(2, 3, figsize=(11, 7.4), layout="constrained")
for r, (a, b, name, diff, mx) in enumerate(((mip, mip_b, "MIP", d_mip_rmse, max_mip),
                                            (dvr, dvr_b, "DVR", d_dvr, max_dvr))):
    for ax, img, title in ((axs[r, 0], a, f"{name}, from the front"),
                           (axs[r, 1], wv.Image(mirror(b.rgba)), f"{name}, from behind, mirrored")):
        show(ax, img, title, background=(0, 0, 0))
    im = axs[r, 2].imshow(wv.metrics.error_map(a, mirror(b.rgba)), cmap="magma", vmin=0, vmax=0.8)
    axs[r, 2].set_xticks([]), axs[r, 2].set_yticks([])
    axs[r, 2].set_title(f"|front − mirrored back|, {name}", fontsize=9)
    note(axs[r, 2], f"RMSE {diff:.4f}, max {mx:.3f}", color="k")
fig.colorbar(im, ax=axs[:, 2], fraction=0.046)
fig.suptitle("MIP cannot tell front from back; DVR can", fontsize=11)
run.save(fig, "front_back_mirror")

# %% [markdown]
# ## Which tube is in front?
#
# Two Gaussian tubes cross: a dim one (peak 0.6) **near** the eye, a bright one (peak 1.0) **far**
# from it. DVR, with a TF that makes both opaque, draws the near tube over the far one. MIP draws the
# brighter tube on top wherever they overlap, whatever its depth — the picture is the same as if the
# depths were swapped.

# %%
n = 48
z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
tube = lambda a, b: np.exp(-(a ** 2 + b ** 2) / (2 * 2.5 ** 2))
near = 0.6 * tube(y - 16, z - n / 2)  # along x, at depth y = 16 (the eye is on the -y side)
far = 1.0 * tube(y - 32, x - n / 2)  # along z, at depth y = 32
tubes = {"dim near, bright far": wv.Volume(np.maximum(near, far)),
         "swapped depths": wv.Volume(np.maximum(0.6 * tube(y - 32, z - n / 2), 1.0 * tube(y - 16, x - n / 2)))}
tf_t = wv.TransferFunction([(0.0, 0.2, 0.4, 1.0, 0.0), (0.3, 0.2, 0.4, 1.0, 0.0), (0.45, 0.3, 0.6, 1.0, 0.9),
                            (0.7, 1.0, 0.5, 0.2, 0.95), (1.0, 1.0, 0.9, 0.3, 0.95)])
cam_t = wv.Camera.orbit(tubes["dim near, bright far"], azimuth=0, elevation=0, width=N, height=N,
                        parallel_projection=True)
res = {k: (wv.render(v, tf_t, cam_t, shading=wv.Phong()), wv.render(v, tf_t, cam_t, model="mip"))
       for k, v in tubes.items()}
c = N // 2
mip_same = wv.metrics.max_abs(res["dim near, bright far"][1], res["swapped depths"][1])
dvr_same = wv.metrics.max_abs(res["dim near, bright far"][0], res["swapped depths"][0])
print(f"crossing point: DVR colour {np.round(res['dim near, bright far'][0].color[c, c], 2)} "
      f"(the near, dim tube: blue), MIP scalar {res['dim near, bright far'][1].scalar[c, c]:.2f} "
      f"(the far, bright tube)")
print(f"swapping the depths changes the MIP by at most {mip_same:.4f} and the DVR by up to {dvr_same:.4f}")

fig, axs = plt.subplots(2, 2, figsize=(7.5, 7.4), layout="constrained")
for col, (k, (d_img, m_img)) in enumerate(res.items()):
    show(axs[0, col], d_img, f"DVR: {k}", background=(0, 0, 0))
    show(axs[1, col], m_img, f"MIP: {k}", background=(0, 0, 0))
note(axs[1, 1], f"max |difference| to the left: {mip_same:.4f}")
note(axs[0, 1], f"max |difference| to the left: {dvr_same:.4f}")
fig.suptitle("MIP: brighter wins, nearer does not", fontsize=11)
run.save(fig, "depth_cue")

# %% [markdown]
# ## Rotation gives the third dimension back
#
# A turntable of MIPs: in motion, the vessels that move left and those that move right separate into
# near and far (motion parallax) — the way MIP is read in practice.

# %%
azimuths = [0, 60, 120] if run.small else [0, 30, 60, 90, 120, 150]
fig, axs = plt.subplots(1, len(azimuths), figsize=(2.3 * len(azimuths), 2.6), layout="constrained")
for ax, az in zip(axs, azimuths):
    img = wv.render(vol, tf, camera(az, el=10), model="mip")
    ax.set_facecolor("k")
    ax.imshow(img.scalar, cmap="gray", vmin=0, vmax=vol.scalar_range[1])
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(f"azimuth {az}°", fontsize=9)
fig.suptitle("MIP turntable (elevation 10°)", fontsize=10)
run.save(fig, "rotation")

# %%
run.done()
