# %% [markdown]
# # 04 · Compositing front to back, back to front, and early ray termination
#
# **What this teaches.** The discrete volume rendering integral `C̃ = Σ c_i A_i Π_{j<i} (1 − A_j)`
# (premultiplied colour `c_i A_i`, step opacity `A_i = 1 − e^{−κ_i Δt}`) can be evaluated as a
# recursion in either direction along the ray (lecture 11.2, "Alpha Blending"):
#
# * **back to front**, from the far end to the eye: `C'_i = c_i A_i + (1 − A_i) C'_{i+1}`, `C'_n = 0`;
# * **front to back**, from the eye: `C'_i = C'_{i−1} + (1 − A'_{i−1}) c_i A_i`,
#   `A'_i = A'_{i−1} + (1 − A'_{i−1}) A_i`, `C'_0 = A'_0 = 0`.
#
# Both give the same pixel. Front to back has to carry `A'` as well, but it *knows* how opaque the
# ray already is, so it can stop once `A' ≥ θ` (**early ray termination**): everything behind
# can change the pixel by at most `1 − A' ≤ 1 − θ`. Equal images, different work — counted here in
# samples (`img.info["samples"]`) and in a per-pixel work map computed with the same recursion in
# numpy.
#
# Run: `python tutorials/04_compositing.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets
from warpvol.analysis import scenes

run = setup("04", "Compositing and early ray termination", default_size=192, small_size=32)
N = run.size

vol = assets.load_asset("ct_head_headsq")
tf = wv.TransferFunction.preset("ct_bone", range=vol.scalar_range)  # bone nearly opaque
cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=N, height=N, view_up=(0, 0, -1))
step = 0.75  # world units (mm): half the smallest voxel spacing, the default
# empty-space skipping off, so that the sample counts are the pure compositing work
common = dict(step=step, empty_space_skipping=False)

# %% [markdown]
# ## Equal images
#
# Three renders: back to front (no early termination possible), front to back without and with
# early termination at `θ = 0.99` (warpvol's default).

# %%
btf = wv.render(vol, tf, cam, compositing="back_to_front", **common)
ftb = wv.render(vol, tf, cam, compositing="front_to_back", early_termination=None, **common)
ert = wv.render(vol, tf, cam, compositing="front_to_back", early_termination=0.99, **common)
d_order = wv.metrics.max_abs(ftb, btf)
d_ert = wv.metrics.max_abs(ert, ftb)
for name, img in [("back to front", btf), ("front to back", ftb), ("front to back, ERT 0.99", ert)]:
    print(f"{name:25s} samples {img.info['samples']:>10,d}   {img.info['seconds']:.3f} s")
print(f"max |front to back - back to front| = {d_order:.1e} (float32 rounding)")
print(f"max |ERT 0.99 - no ERT|             = {d_ert:.4f} <= bound 1 - 0.99 = 0.01: {d_ert <= 0.01 + 1e-6}")
print(f"work saved by ERT: {1 - ert.info['samples'] / ftb.info['samples']:.0%} of the samples")

# %% [markdown]
# ## The work, pixel by pixel
#
# `img.info` reports the total; to see *where* the work goes we run the front-to-back recursion
# ourselves in numpy, one vectorised step for all pixels at a time, on the same segments as
# warpvol (docs/integrator.md: a global grid `j Δt` along each ray, clipped to the box, sampled at
# the midpoints with trilinear interpolation). Its total sample count must equal warpvol's.


# %%
def trilinear(vol, x):
    """The field at world points x (..., 3): the 8 voxels around each point, weighted."""
    n = np.array(vol.dimensions)
    p = np.clip(vol.world_to_index(x), 0, n - 1)
    i0 = np.minimum(np.floor(p).astype(int), n - 2)
    f = p - i0
    data = vol.data.astype(np.float64)
    out = 0.0
    for di, dj, dk in np.ndindex(2, 2, 2):
        w = (f[..., 0] if di else 1 - f[..., 0]) * (f[..., 1] if dj else 1 - f[..., 1]) \
            * (f[..., 2] if dk else 1 - f[..., 2])
        out = out + w * data[i0[..., 2] + dk, i0[..., 1] + dj, i0[..., 0] + di]
    return out


def front_to_back(vol, tf, cam, step, threshold=None):
    """C', A' and the samples each pixel takes, by the lecture's front-to-back recursion."""
    o, d, t_in, t_out, hit = scenes.clip_rays(vol, cam)  # rays clipped to the box, as warpvol does
    o, d, t_in, t_out, hit = o.reshape(-1, 3), d.reshape(-1, 3), t_in.ravel(), t_out.ravel(), hit.ravel()
    C, A = np.zeros((len(o), 3)), np.zeros(len(o))
    work, alive = np.zeros(len(o), dtype=int), hit.copy()
    j_first = int(np.floor(t_in[hit] / step).min())
    j_last = int(np.ceil(t_out[hit] / step).max())
    for j in range(j_first, j_last):
        a, e = np.maximum(j * step, t_in), np.minimum((j + 1) * step, t_out)
        m = alive & (e > a)
        if not m.any():
            continue
        s = trilinear(vol, o[m] + (0.5 * (a[m] + e[m]))[:, None] * d[m])
        c, alpha = tf.color(s), -np.expm1(-tf.extinction(s) * (e[m] - a[m]))
        C[m] += (1 - A[m])[:, None] * c * alpha[:, None]
        A[m] += (1 - A[m]) * alpha
        work[m] += 1
        if threshold is not None:
            alive &= A < threshold
    shape = (cam.height, cam.width)
    return C.reshape(shape + (3,)), A.reshape(shape), work.reshape(shape)


C_np, A_np, work_ert = front_to_back(vol, tf, cam, step, threshold=0.99)
_, _, t_in, t_out, hit = scenes.clip_rays(vol, cam)
work_all = np.where(hit, np.ceil(t_out / step) - np.floor(t_in / step), 0)  # every segment
print(f"numpy recursion: {work_ert.sum():,d} samples (warpvol {ert.info['samples']:,d}); "
      f"max |A_numpy - A_warpvol| = {np.abs(A_np - ert.alpha).max():.1e}")

# %%
fig, axs = plt.subplots(2, 3, figsize=(11, 7.4))
show(axs[0, 0], btf, "back to front", background=(0, 0, 0))
show(axs[0, 1], ftb, "front to back", background=(0, 0, 0))
im = axs[0, 2].imshow(wv.metrics.error_map(ftb, btf), cmap="magma")
axs[0, 2].set_title("|front to back − back to front|", fontsize=9)
fig.colorbar(im, ax=axs[0, 2], fraction=0.046)
show(axs[1, 0], ert, "front to back + early termination 0.99", background=(0, 0, 0))
vmax = work_all.max()
for ax, w, title, img in [(axs[1, 1], work_all, "samples per pixel, no termination", ftb),
                          (axs[1, 2], work_ert, "samples per pixel, terminated at A' ≥ 0.99", ert)]:
    im = ax.imshow(w, cmap="viridis", vmin=0, vmax=vmax)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046)
    note(ax, f"total {img.info['samples']:,d}\n{img.info['seconds'] * 1e3:.0f} ms", color="k")
for ax in (axs[0, 2], axs[1, 1], axs[1, 2]):
    ax.set_xticks([]), ax.set_yticks([])
note(axs[0, 0], f"samples {btf.info['samples']:,d}")
note(axs[0, 1], f"samples {ftb.info['samples']:,d}")
note(axs[0, 2], f"max {d_order:.1e}")
note(axs[1, 0], f"max change {d_ert:.4f}\nbound 0.01")
fig.suptitle("Equal images, different work", fontsize=11)
run.save(fig, "equal_images_different_work")

# %% [markdown]
# Where bone is hit, the front-to-back ray stops a few millimetres inside it; rays through soft
# tissue only, and the background, cost the same as before.
#
# ## One ray, both directions
#
# The centre pixel: front to back, `A'` climbs and `C'` fills in from the eye; back to front,
# `C'` builds up from the far end. Both reach the same pixel value; the front-to-back run could
# stop at the dashed line.

# %%
row, col = N // 2, N // 2
o, d = (a[row, col] for a in cam.rays())
ti, to = float(t_in[row, col]), float(t_out[row, col])
j = np.arange(int(np.floor(ti / step)), int(np.ceil(t_out[row, col] / step)))
a, e = np.maximum(j * step, ti), np.minimum((j + 1) * step, to)
keep = e > a
a, e = a[keep], e[keep]
tm = 0.5 * (a + e)
s = trilinear(vol, o + tm[:, None] * d)
c, alpha = tf.color(s)[:, 0], -np.expm1(-tf.extinction(s) * (e - a))  # red channel
C_f, A_f = np.zeros(len(tm)), np.zeros(len(tm))
Cc = Ac = 0.0
for i in range(len(tm)):  # front to back
    Cc, Ac = Cc + (1 - Ac) * c[i] * alpha[i], Ac + (1 - Ac) * alpha[i]
    C_f[i], A_f[i] = Cc, Ac
C_b = np.zeros(len(tm))
Cc = 0.0
for i in range(len(tm) - 1, -1, -1):  # back to front
    Cc = c[i] * alpha[i] + (1 - alpha[i]) * Cc
    C_b[i] = Cc
stop = int(np.argmax(A_f >= 0.99)) if (A_f >= 0.99).any() else None
print(f"centre ray: {len(tm)} segments; front to back C = {C_f[-1]:.6f}, back to front C = {C_b[0]:.6f}, "
      f"warpvol (no ERT) C = {ftb.rgba[row, col, 0]:.6f}"
      + (f"; A' reaches 0.99 after {stop + 1} segments" if stop is not None else ""))

fig, ax = plt.subplots(figsize=(8, 3.4))
ax.plot(tm, alpha, color="0.6", lw=1, label="step opacity A_i")
ax.plot(tm, A_f, "k-", label="front to back: A'_i")
ax.plot(tm, C_f, "C3-", label="front to back: C'_i (red)")
ax.plot(tm, C_b, "C0--", label="back to front: C'_i (red), read right to left")
if stop is not None:
    ax.axvline(tm[stop], color="k", ls=":", lw=1)
    ax.text(tm[stop], 0.62, f"  A' ≥ 0.99 after {stop + 1} of {len(tm)} samples", fontsize=8,
            bbox=dict(fc="white", ec="none", alpha=0.8))
ax.set_xlabel("distance from the eye t (mm)")
ax.set_ylim(-0.02, 1.05)
ax.legend(fontsize=7, loc="lower right")
note(ax, f"pixel C: front to back {C_f[-1]:.5f}, back to front {C_b[0]:.5f}", loc="upper left")
run.save(fig, "one_ray_both_directions")

# %% [markdown]
# ## Threshold against work and error
#
# Lowering `θ` saves more samples; the largest change of any pixel stays below the bound `1 − θ`
# (reported as `img.info["early_termination_alpha_bound"]`). Here the bound is attained: a ray that
# stops at `A' = θ` just in front of opaque bone misses exactly `1 − θ` of opacity.

# %%
thresholds = [0.5, 0.9, 0.99] if run.small else [0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999]
work, err = [], []
for th in thresholds:
    img = wv.render(vol, tf, cam, early_termination=th, **common)
    work.append(img.info["samples"] / ftb.info["samples"])
    err.append(wv.metrics.max_abs(img, ftb))
    print(f"theta = {th:<6g} samples {work[-1]:6.1%} of full   max change {err[-1]:.4f}   "
          f"bound {img.info['early_termination_alpha_bound']:.4f}")

fig, ax1 = plt.subplots(figsize=(7, 3.4))
x = 1 - np.array(thresholds)
ax1.loglog(x, err, "o-", color="C3", label="max pixel change (measured)")
ax1.loglog(x, x, "k:", label="bound 1 − θ")
ax1.set_xlabel("1 − θ (early termination threshold θ)")
ax1.set_ylabel("max |Δ rgba|")
ax2 = ax1.twinx()
ax2.semilogx(x, 100 * np.array(work), "s-", color="C0", label="samples (% of no termination)")
ax2.set_ylabel("samples (%)", color="C0")
ax2.set_ylim(0, 105)
ax1.legend(fontsize=8, loc="upper left")
ax2.legend(fontsize=8, loc="lower right")
run.save(fig, "threshold_sweep")

# %%
run.done()
