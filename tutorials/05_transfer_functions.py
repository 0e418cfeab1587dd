# %% [markdown]
# # 05 · Transfer functions: pre-classification, post-classification, pre-integration
#
# **What this teaches.** The transfer function (TF) maps a scalar `s` to colour and opacity. *When*
# it is applied matters (lecture 11.2, "Prä-/Postklassifizierung"):
#
# * **pre-classification**: classify every voxel first, `(c a, a)(s_voxel)`, then interpolate those
#   colours along the ray — the TF is applied *before* interpolation;
# * **post-classification**: interpolate the scalar, `s(x)`, then classify it, `c(s(x))`, `κ(s(x))`;
# * **pre-integration** (Engel, Kraus & Ertl 2001): for a segment whose scalar runs linearly from
#   `s_f` to `s_b`, look up the *exact* segment integral `∫ c κ e^{−∫κ}` of the TF between them in a
#   2-D table, so no feature of the TF between two samples is skipped.
#
# A **sharp** TF — here a thin tent around one iso-value, the classic "iso-surface look" — is where
# they part: post-classified samples can step over the tent (holes and ring artefacts), pre-classified
# colours are blurred (the TF is no longer evaluated at the interpolated scalar), pre-integration
# roughly halves the post-classified error at every step. The volume is
# the Marschner–Lobb test signal (`warpvol.analysis.scenes.marschner_lobb`, 41³ samples), the reference a
# post-classified render at 1/32 voxel steps (post- and pre-integration converge to the same image;
# pre-classification converges to a different one).
#
# Run: `python tutorials/05_transfer_functions.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol.analysis import scenes

run = setup("05", "Pre-, post-classification and pre-integration", default_size=160, small_size=32)
N = run.size

ml = scenes.marschner_lobb(41, level=0.5, width=0.03, opacity=0.9)
vol, tf = ml.volume, ml.tf
h_v = float(vol.spacing[0])
cam = wv.Camera.orbit(vol, azimuth=30, elevation=40, width=N, height=N, zoom=1.3)
light = dict(shading=wv.Phong(), early_termination=None)
# tf_table_tolerance=None: the TF evaluated exactly at every sample (see the last section)
reference = wv.render(vol, tf, cam, step=h_v / 32, tf_table_tolerance=None, **light)
print(f"reference: post-classified, step h_v/32, {reference.info['samples']:,d} samples, "
      f"{reference.info['seconds']:.2f} s")

# How far can the scalar move in one step? Compare with the width of the tent.
grad = np.stack(np.gradient(vol.data, h_v), axis=-1)
ds_per_voxel = float(np.percentile(np.linalg.norm(grad, axis=-1), 99)) * h_v
print(f"TF tent: opacity 0.9 at s = 0.5, zero beyond s = 0.5 ± 0.03 (width 0.06); "
      f"the scalar changes by up to {ds_per_voxel:.3f} per voxel (99th percentile)")

# %% [markdown]
# ## Three classifications, three steps
#
# Rows: classification; columns: step `Δt = 2, 1, ½` voxels. Each panel gives its RMSE against the
# reference.

# %%
classifications = ["post", "pre", "preintegrated"]
step_factors = [2.0, 1.0, 0.5]
images, rmse, seconds = {}, {}, {}
for cls in classifications:
    for f in step_factors:
        img = wv.render(vol, tf, cam, step=f * h_v, classification=cls, **light)
        images[cls, f] = img
        rmse[cls, f] = wv.metrics.rmse(img, reference)
        seconds[cls, f] = img.info["seconds"]
        print(f"{cls:14s} step {f:3g} h_v: RMSE vs reference {rmse[cls, f]:.4f}   {img.info['seconds']:.3f} s")

fig = plt.figure(figsize=(12, 8.6), layout="constrained")
gs = fig.add_gridspec(3, 5, width_ratios=[1, 1, 1, 0.08, 1.25])
for r, cls in enumerate(classifications):
    for c, f in enumerate(step_factors):
        ax = fig.add_subplot(gs[r, c])
        show(ax, images[cls, f], f"{cls}, Δt = {f:g} voxel", background=(0, 0, 0))
        note(ax, f"RMSE {rmse[cls, f]:.4f}")
ax = fig.add_subplot(gs[0, 4])
show(ax, reference, "reference (post, Δt = 1/32 voxel)", background=(0, 0, 0))
ax = fig.add_subplot(gs[1, 4])
tf.plot(ax=ax)
ax.set_xlim(0.35, 0.65)
ax.set_title("the sharp TF (zoomed)", fontsize=9)
note(ax, f"tent width 0.06\nscalar change per voxel\nup to {ds_per_voxel:.3f}", loc="upper left")
ax = fig.add_subplot(gs[2, 4])
for i, cls in enumerate(classifications):
    ax.plot(step_factors, [rmse[cls, f] for f in step_factors], "o-", color=f"C{i}", label=cls)
ax.set_xscale("log", base=2)
ax.set_yscale("log")
ax.set_xlabel("step (voxels)")
ax.set_ylabel("RMSE vs reference")
ax.legend(fontsize=8)
ax.grid(True, which="both", alpha=0.3)
fig.suptitle("A sharp transfer function: when the TF is applied decides what the step can resolve",
             fontsize=11)
run.save(fig, "classifications")

# %% [markdown]
# Reading the panels: at 2 voxels per step the post-classified ray often lands on either side of
# the tent and sees nothing — concentric rings and holes ("wood grain"). Pre-classification is
# smooth at every step but *wrong* at every step: interpolating classified colours is not
# classifying the interpolated scalar, and its error does not go away as `Δt → 0`. Pre-integration
# has no holes even at the coarse step, because each table entry integrates the TF over the whole
# scalar interval `[s_f, s_b]` a segment covers; at step `Δt` it is about as good as
# post-classification at `Δt / 2`.
#
# ## What each costs
#
# Pre-integration pays once per (TF, step) for its table (cached afterwards), and per sample a
# 2-D lookup with two field samples per segment; pre-classification pays once per (volume, TF) for a
# classified RGBA copy of the volume.

# %%
again = {cls: wv.render(vol, tf, cam, step=h_v, classification=cls, **light) for cls in classifications}
post_s = again["post"].info["seconds"]
for cls in classifications:
    first, warm = seconds[cls, 1.0], again[cls].info["seconds"]
    print(f"{cls:14s} step 1 h_v: first call {first:.3f} s, repeated {warm:.3f} s "
          f"({warm / post_s:.1f}x post)")
target = rmse["post", 0.5]
print(f"post-classification needs step h_v/2 for RMSE {target:.4f}; pre-integration reaches "
      f"{rmse['preintegrated', 1.0]:.4f} at step h_v and {rmse['preintegrated', 2.0]:.4f} at 2 h_v")

# %% [markdown]
# ## Post-classification from a table, with a stated error
#
# VTK's mappers resample every TF into a lookup table and say nothing of its error. warpvol does the
# same for post-classified emission-absorption, but only where it can state a bound: for each scalar
# node it computes the premultiplied colour and the exact opacity correction of one full step,
# `1 − exp(−κ(s) Δt)`, in float64, interpolates linearly between nodes, *measures* the largest
# deviation from the exact classification, and uses the table only where that stays within
# `tf_table_tolerance` (default `1e-5`). Cells it cannot fit — a jump in the TF, or the infinite
# slope of the opacity correction where the opacity reaches 1 — are classified exactly.
# `img.info["tf_table"]` says what was used.

# %%
for label, tolerance in (("tabulated", 1e-5), ("exact", None)):
    img = wv.render(vol, tf, cam, step=h_v, tf_table_tolerance=tolerance, **light)
    again = wv.render(vol, tf, cam, step=h_v, tf_table_tolerance=tolerance, **light)
    print(f"{label:9s} RMSE {np.sqrt(np.mean((img.rgba - reference.rgba) ** 2)):.6f}, "
          f"{again.info['seconds']:.3f} s, table {img.info['tf_table']}")
    if tolerance is not None:
        tabulated = img
diff = np.abs(tabulated.rgba - img.rgba).max()
bound = tabulated.info["tf_table"]["max_error"]
steps = int(np.ceil(np.linalg.norm(vol.bounds[1] - vol.bounds[0]) / h_v))
print(f"largest pixel difference between the two: {diff:.2e}; the table is off by at most {bound:.1e} per "
      f"step, which over a ray of {steps} steps adds up to at most 2 x {steps} x {bound:.1e} = "
      f"{2 * steps * bound:.1e} (plus float32 rounding)")

# %%
run.done()
