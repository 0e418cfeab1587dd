# %% [markdown]
# # 03 · The volume rendering integral and its Riemann sum
#
# **What this teaches.** Every direct method approximates the emission–absorption integral
# (lecture 11.1)
#
# $$C = \int_0^L c(t)\,\kappa(t)\, e^{-\int_0^t \kappa(\hat t)\,d\hat t}\, dt, \qquad A = 1 - e^{-\tau},\quad \tau = \int_0^L \kappa\,dt .$$
#
# Ray casting (lecture 11.2) cuts the ray into steps `Δt` and replaces the optical depth by a
# Riemann sum, `τ ≈ Σ κ(t_i) Δt`, so that the transmittance becomes a product of per-step
# transparencies, `e^{−Σ κ_i Δt} = Π (1 − A_i)` with `A_i = 1 − e^{−κ_i Δt}`. We measure the error
# of that sum against **closed forms**: first on one ray (left points as in the lecture against
# midpoints as in warpvol), then on whole images of a Gaussian blob whose exact image is an `erf`
# (`warpvol.analysis.scenes.gaussian_blob`). Two discretisations meet there: the **step** along the ray and
# the **voxel grid** the field is stored on.
#
# Run: `python tutorials/03_riemann_sum.py [--output DIR] [--size N] [--small]`.

# %%
import math

import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol.analysis import scenes

run = setup("03", "The volume rendering integral and its Riemann sum", default_size=96, small_size=24)
N = run.size

# %% [markdown]
# ## One ray, by hand
#
# Along a ray of length `D = 1` the extinction is a Gaussian bump, `κ(t) = κ₀ e^{−(t − t_c)²/2σ²}`,
# placed off-centre so that it does not vanish at the ray's ends. Its optical depth is exact:
# `τ = κ₀ σ √(π/2) [erf((D − t_c)/σ√2) + erf(t_c/σ√2)]`. The lecture's sum samples the left end of each
# step, `κ(i Δt)`; warpvol samples the middle, `κ((i + ½) Δt)` (docs/integrator.md). Both are Riemann
# sums; the left-point rule has error `O(Δt)`, the midpoint rule `O(Δt²)`.

# %%
D, t_c, sigma, kappa0 = 1.0, 0.3, 0.2, 3.0
kappa = lambda t: kappa0 * np.exp(-((t - t_c) ** 2) / (2 * sigma**2))
tau_exact = kappa0 * sigma * math.sqrt(math.pi / 2) * (math.erf((D - t_c) / (sigma * math.sqrt(2)))
                                                      + math.erf(t_c / (sigma * math.sqrt(2))))


def riemann(dt, where):
    """Optical depth by the Riemann sum with steps dt (the last one partial), sampled at `where`."""
    a = np.arange(0.0, D, dt)
    e = np.minimum(a + dt, D)
    t = a if where == "left" else 0.5 * (a + e)
    return float(np.sum(kappa(t) * (e - a)))


steps_1d = [0.2, 0.1, 0.05, 0.025, 0.0125, 0.00625, 0.003125]
err_left = [abs(riemann(h, "left") - tau_exact) for h in steps_1d]
err_mid = [abs(riemann(h, "mid") - tau_exact) for h in steps_1d]
p_left = wv.metrics.convergence_order(steps_1d, err_left)
p_mid = wv.metrics.convergence_order(steps_1d, err_mid)
print(f"one ray: tau exact = {tau_exact:.6f}, A = 1 - exp(-tau) = {1 - math.exp(-tau_exact):.6f}")
for h, el, em in zip(steps_1d, err_left, err_mid):
    print(f"  dt = {h:<9g} left-point |error| = {el:.2e}   midpoint |error| = {em:.2e}")
print(f"  observed order: left {p_left:.2f} (theory 1), midpoint {p_mid:.2f} (theory 2)")

# %%
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 3.6))
t = np.linspace(0, D, 400)
h = 0.1
a = np.arange(0.0, D, h)
ax0.bar(a, kappa(a), width=h, align="edge", color="C0", alpha=0.25, ec="C0", label="left points (lecture)")
ax0.bar(a, kappa(a + h / 2), width=h, align="edge", fill=False, ec="C3", lw=1.2, label="midpoints (warpvol)")
ax0.plot(t, kappa(t), "k", lw=1.5, label="κ(t)")
ax0.set_xlabel("t (distance along the ray)")
ax0.set_ylabel("extinction κ")
ax0.legend(fontsize=8)
note(ax0, f"Δt = {h}: τ exact {tau_exact:.4f}\nleft {riemann(h, 'left'):.4f}, "
          f"midpoint {riemann(h, 'mid'):.4f}", loc="upper right")
ax1.loglog(steps_1d, err_left, "o-", color="C0", label=f"left points, order {p_left:.2f}")
ax1.loglog(steps_1d, err_mid, "s-", color="C3", label=f"midpoints, order {p_mid:.2f}")
ax1.set_xlabel("step Δt")
ax1.set_ylabel("|τ_sum − τ_exact|")
ax1.legend(fontsize=8)
ax1.grid(True, which="both", alpha=0.3)
fig.suptitle("The Riemann sum of the optical depth on one ray", fontsize=10)
run.save(fig, "one_ray")

# %% [markdown]
# Because `Π (1 − A_i) = e^{−Σ κ_i Δt}` holds exactly, the compositing product adds no error of its own:
# the whole error of `A` is the quadrature error of `τ`. That is also why a homogeneous slab is
# exact for *every* step (tutorial 02): the midpoint of a constant is the constant.
#
# ## Whole images against the closed form
#
# The Gaussian blob `ρ = e^{−|x − c|²/2σ²}` in the unit cube with `κ = k ρ` (constant colour, so
# `C = c (1 − e^{−τ})`) has the exact image `τ(pixel)` = an `erf` along each ray
# (`scene.exact(cam)`, computed independently of the renderer). The renderer, however, sees the
# blob only through its samples on an `n³` grid and trilinear interpolation, which differs from
# the analytic field by `O(h_v²)` (`h_v` the voxel size). So the image error falls with the step
# and then stops at a **floor set by the grid**, which drops fourfold when the grid is refined
# twofold.

# %%
grids = [16, 32] if run.small else [32, 64, 128]
steps = [0.2, 0.1, 0.05, 0.025] if run.small else [0.2, 0.1, 0.05, 0.025, 0.0125, 0.00625, 0.003125]
errors, floors, examples = {}, {}, {}
for n in grids:
    blob = scenes.gaussian_blob(shape=(n, n, n), spacing=(1 / (n - 1),) * 3, sigma=0.08)
    cam = wv.Camera.orbit(blob.volume, azimuth=30, elevation=20, width=N, height=N, zoom=1.8)
    exact = blob.exact(cam)
    errors[n] = []
    for h in steps:
        img = wv.render(blob.volume, blob.tf, cam, step=h, early_termination=None)
        errors[n].append(wv.metrics.max_abs(img, exact))
        if n == grids[-1] and h in (steps[0], steps[-1]):
            examples[h] = img
    floors[n] = errors[n][-1]
    print(f"grid {n:3d}^3 (h_v = {1 / (n - 1):.4f}): max |render - closed form| per step "
          + " ".join(f"{e:.1e}" for e in errors[n]))
for n0, n1 in zip(grids, grids[1:]):
    print(f"  grid floor {n0}^3 -> {n1}^3: {floors[n0]:.2e} -> {floors[n1]:.2e} "
          f"(ratio {floors[n1] / floors[n0]:.2f}, O(h_v^2) predicts ~0.25)")

# %%
fig = plt.figure(figsize=(13, 3.6), layout="constrained")
gs = fig.add_gridspec(1, 4, width_ratios=[1, 1, 1, 1.5])
ax = [fig.add_subplot(gs[0, i]) for i in range(4)]
n = grids[-1]
show(ax[0], wv.Image(exact.astype(np.float32)), "closed form (erf)", background=(0, 0, 0))
show(ax[1], examples[steps[0]], f"warpvol, step {steps[0]}", background=(0, 0, 0))
emap = wv.metrics.error_map(examples[steps[0]], exact)
im = ax[2].imshow(emap, cmap="magma")
ax[2].set_xticks([]), ax[2].set_yticks([])
ax[2].set_title(f"|error|, step {steps[0]}", fontsize=9)
fig.colorbar(im, ax=ax[2], fraction=0.046)
note(ax[1], f"{n}³ grid")
for i, g in enumerate(grids):
    ax[3].loglog(steps, errors[g], "o-", color=f"C{i}", label=f"{g}³ grid, floor {floors[g]:.1e}")
    ax[3].axhline(floors[g], color=f"C{i}", lw=0.8, ls=":")
ax[3].set_xlabel("step Δt (world units; the box is the unit cube)")
ax[3].set_ylabel("max |C, A − closed form|")
ax[3].grid(True, which="both", alpha=0.3)
ax[3].legend(fontsize=8)
fig.suptitle("Image error = step error + grid error: it falls with the step down to the grid's floor",
             fontsize=10)
run.save(fig, "blob_error_vs_step")

# %% [markdown]
# Take-away: a smaller step only pays until the quadrature error is below the reconstruction error of
# the data; below that (here roughly `Δt ≲ h_v`) images get slower, not better. Where the transfer
# function is *sharp*, the integrand is no longer smooth and the step error decays much more slowly
# — that is what pre-integration fixes (tutorial 05).

# %%
run.done()
