# %% [markdown]
# # 15 · Reconstruction from projections: warpvol against SART against filtered back projection
#
# **What this teaches.** Volume rendering runs *forward*: from the extinction `κ(x)` of every voxel to
# an image. X-ray computed tomography (CT) runs the other way. An X-ray image measures the
# transmittance `I / I₀ = exp(−∫ κ dl)` along every ray, so `p = −ln(I / I₀)` is the **line integral**
# of the extinction: exactly what the absorption-only optical model of tutorial 02 computes,
# `τ = −ln(1 − α)` of the rendered opacity. Reconstruction is finding the `κ` whose projections are the
# measured ones. Three ways:
#
# * **filtered back projection (FBP)**: the closed-form inverse of the Radon transform (ramp-filter each
#   projection, smear it back over the slice); exact for infinitely many noise-free views, one pass;
# * **SART** (Andersen & Kak 1984): the algebraic method, slice by slice. Each pass corrects the image
#   by the back-projected residual of one view at a time, `relaxation = 0.15`;
# * **warpvol** (`wv.inverse.reconstruct_volume`): minimise `L = mean (τ − p)²` over all voxels of the
#   3-D volume at once, with the exact gradient of the ray caster (`requires_grad=True`) and L-BFGS-B.
#   With a transfer function linear in `κ` (`wv.inverse.extinction_tf`) `τ` is linear in the voxels, so
#   `L` is a convex quadratic; the bounds `κ ≥ 0` come free from the TF's range.
#
# The phantom is the 3-D Shepp–Logan head; its projections are its **exact** line integrals (chord
# lengths through the ellipsoids), a forward model none of the three methods uses. Errors are the
# relative L2 error of the reconstructed extinction against the phantom averaged over each voxel.
#
# Run: `python tutorials/15_reconstruction.py [--output DIR] [--size N] [--small]` (`--size` is the
# volume's `N³`).

# %%
import numpy as np

from _tutorial import note, plt, setup
import warpvol as wv
from warpvol.studies import reconstruction as rs

run = setup("15", "Reconstruction from projections", default_size=24, small_size=12)
N = run.size
shape = (N, N, N)
VIEWS = (4, 8) if run.small else (6, 12, 24)
ITERATIONS = 4 if run.small else 6
reference = rs.phantom_volume(shape)  # extinction per voxel (cell average), 1 / voxel
print(f"phantom {shape}, kappa in [{reference.min():.3f}, {reference.max():.3f}] per voxel; views {VIEWS}")

# %% [markdown]
# ## Projections around one axis
#
# Orthographic cameras circle the z axis (`rs.axial_cameras`): image row `r` is slice `z = r`, column
# `i` is detector bin `i`, arranged exactly as scikit-image's `radon` arranges its sinogram (the tests
# check a render against `radon` of the same slice). One column of every view is one slice's sinogram.

# %%
angles = np.linspace(0.0, 180.0, VIEWS[-1], endpoint=False)
cams = rs.axial_cameras(shape, 1.0, angles)
projections = rs.phantom_projections(cams, shape)  # exact line integrals, one (N, W) image per view
sinogram = rs.sinogram(projections, N)  # (nz, N bins, views)
tf = wv.inverse.extinction_tf(1.5 * float(reference.max()))  # kappa(s) = s on [0, 1.5 max]
rendered = wv.inverse.optical_depth(wv.render(wv.Volume(reference.astype(np.float32)), tf, cams[0],
                                              model="absorption", early_termination=None))
print(f"the renderer's projection of the voxelised phantom against the exact line integrals: "
      f"max |difference| {np.abs(rendered - projections[0]).max():.3f} of a peak {projections[0].max():.3f} "
      f"(the voxel grid cannot hold the thin skull)")

fig, axs = plt.subplots(1, 3, figsize=(10.5, 3.6), layout="constrained")
axs[0].imshow(reference[N // 2], cmap="gray")
axs[0].set_title(f"phantom, slice z = {N // 2} (κ per voxel)", fontsize=9)
axs[1].imshow(projections[0], cmap="magma")
axs[1].set_title("one view: −ln(I / I₀) = ∫ κ dl", fontsize=9)
axs[2].imshow(sinogram[N // 2], cmap="magma", aspect="auto", extent=(0, 180, N, 0))
axs[2].set_title("sinogram of that slice (bin × angle)", fontsize=9)
axs[2].set_xlabel("angle (degrees)")
for ax in axs[:2]:
    ax.set_xticks([])
    ax.set_yticks([])
run.save(fig, "phantom_and_sinogram")

# %% [markdown]
# ## Error and time against the number of views
#
# `rs.compare` runs all three on the same projections for every view count: FBP, SART for 1, 2 and 5
# passes (each started from the previous), and warpvol for a fixed number of L-BFGS-B iterations
# (one iteration renders and differentiates every view about once).
#
# Watch the error per iteration (right): it falls, then rises again. The projections are exact line
# integrals of ellipsoids, and the phantom's skull is thinner than a voxel at these sizes: no voxel
# grid has projections equal to them. Fitting them ever more closely pushes that misfit into the
# voxels as streaks (*semi-convergence*, the same reason SART's error grows after one or two passes).
# The iteration count is the regulariser of all these iterative methods.

# %%
rows = rs.compare(n=N, views=VIEWS, max_iterations=ITERATIONS, step=1.0, keep=True)
print(rs.format_table(rows))
best = {}
for r in rows:
    key = (r["method"], r["iterations"]) if r["method"] == "sart" else (r["method"], 0)
    best.setdefault(key, []).append(r)

fig, axs = plt.subplots(1, 3, figsize=(13.5, 3.8), layout="constrained")
for (method, it), rs_ in sorted(best.items()):
    label = {"fbp": "FBP (iradon)", "warpvol": f"warpvol, {ITERATIONS} L-BFGS-B iterations"}.get(
        method, f"SART, {it} pass{'es' if it > 1 else ''}")
    style = {"fbp": "k--", "warpvol": "C3o-"}.get(method, "C0s-")
    alpha = 1.0 if method != "sart" else 0.35 + 0.13 * it
    v = [r["views"] for r in rs_]
    axs[0].plot(v, [r["error"] for r in rs_], style, alpha=alpha, label=label)
    axs[1].plot(v, [r["seconds"] for r in rs_], style, alpha=alpha, label=label)
for r in rows:
    if r["method"] == "warpvol":
        axs[2].plot(np.arange(1, len(r["curve"]) + 1), r["curve"], "o-", ms=3, label=f"{r['views']} views")
axs[2].set_xlabel("L-BFGS-B iteration")
axs[2].set_ylabel("relative L2 error of κ")
axs[2].set_title("warpvol: error after every iteration", fontsize=9)
axs[2].legend(fontsize=7)
axs[0].set_ylabel("relative L2 error of κ")
axs[1].set_ylabel("seconds")
axs[1].set_yscale("log")
for ax in axs[:2]:
    ax.set_xlabel("views over 180°")
    ax.set_xscale("log", base=2)
    ax.set_xticks(VIEWS, [str(v) for v in VIEWS])
axs[0].legend(fontsize=7)
axs[0].set_title(f"error against views ({N}³ Shepp–Logan, exact projections)", fontsize=9)
axs[1].set_title("time against views", fontsize=9)
run.save(fig, "error_vs_views")

# %% [markdown]
# ## The reconstructions side by side
#
# The central slice from the most views. FBP streaks where views are missing and has negative
# lobes; SART is smoother after one pass and sharper, but noisier, after more; warpvol fits all views
# of the whole volume at once and never goes below `κ = 0`. Under each: the relative error and, for
# warpvol, the error after every iteration.

# %%
last = [r for r in rows if r["views"] == VIEWS[-1]]
cols = (len(last) + 2) // 2
fig, axs = plt.subplots(2, cols, figsize=(2.5 * cols, 5.4), layout="constrained")
axs = axs.ravel()
vmax = float(reference.max())
axs[0].imshow(reference[N // 2], cmap="gray", vmin=0, vmax=vmax)
axs[0].set_title("phantom", fontsize=8)
for ax, r in zip(axs[1:], last):
    ax.imshow(r["kappa"][N // 2], cmap="gray", vmin=0, vmax=vmax)
    name = r["method"] if r["method"] != "sart" else f"SART ×{r['iterations']}"
    ax.set_title(f"{name}, {r['views']} views", fontsize=8)
    note(ax, f"error {r['error']:.3f}\n{r['seconds']:.1f} s")
for ax in axs:
    ax.set_xticks([])
    ax.set_yticks([])
for ax in axs[len(last) + 1:]:
    ax.set_axis_off()
run.save(fig, "reconstructions")
warp = [r for r in rows if r["method"] == "warpvol"]
for r in warp:
    print(f"warpvol, {r['views']:3d} views: error per iteration " + " ".join(f"{e:.3f}" for e in r["curve"]))

run.done()
