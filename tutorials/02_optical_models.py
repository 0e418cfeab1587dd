# %% [markdown]
# # 02 · Optical models: absorption, emission, emission–absorption, scattering
#
# **What this teaches.** Direct volume rendering turns every scalar `s` into optical properties
# through the transfer function: a colour (emission) `c(s)` and an extinction `κ(s)`. *How* light
# interacts with that material is the **optical model** (lecture 11.1, Max 1995). The four models
# of the lecture, for a ray of length `L` with transmittance `T(t) = exp(−∫₀ᵗ κ)`:
#
# | model | pixel colour `C` | pixel opacity `A` |
# |---|---|---|
# | absorption only | 0 (over white: the X-ray image `T(L)`) | `1 − T(L)` |
# | emission only | `∫ c κ dt` (nothing is hidden, nothing saturates) | 0 |
# | emission–absorption | `∫ c κ T(t) dt` | `1 − T(L)` |
# | scattering + shadows | `∫ c κ T(t) (a₀ + T_L(t)) dt`, `T_L` toward the light | `1 − T(L)` |
#
# We render the same CT head with each model, then check every model against its **closed form**
# on a homogeneous slab (constant `κ`, `c`), where the integrals can be done by hand:
# `A = 1 − e^{−κL}`; emission `C = c κ L`; emission–absorption `C = c A`; scattering with the light
# along the view `C = c a₀ (1 − e^{−κL}) + c/2 (1 − e^{−2κL})`.
#
# Run: `python tutorials/02_optical_models.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol import assets
from warpvol.analysis import scenes

run = setup("02", "Optical models", default_size=256, small_size=40)
N = run.size

# %% [markdown]
# ## The same CT head, four optical models
#
# One transfer function for all four (the `ct_bone` preset, made ten times more transparent with
# `unit_distance=12` mm so the absorption image is not simply black). The camera is the one of the
# README. Emission can exceed 1 (it is a sum without occlusion), so it is shown with an exposure
# that maps its 99.5th percentile to white; the number is printed.

# %%
vol = assets.load_asset("ct_head_headsq")
tf = wv.TransferFunction.preset("ct_bone", range=vol.scalar_range, unit_distance=12.0)
cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=N, height=N, view_up=(0, 0, -1))

models = {
    "absorption": dict(),
    "emission": dict(),
    "emission_absorption": dict(),
    "scattering": dict(ambient=0.1, shadow_step=3.0),  # light from the upper left, behind the viewer
}
images = {m: wv.render(vol, tf, cam, model=m, **kw) for m, kw in models.items()}
for m, img in images.items():
    print(f"{m:20s} max C = {img.color.max():7.3f}  max A = {img.alpha.max():.3f}  "
          f"samples = {img.info['samples']:>9,d}  {img.info['seconds']:.2f} s")

# %%
fig, axs = plt.subplots(1, 4, figsize=(12, 3.4))
emission = images["emission"]
exposure = float(np.percentile(emission.color[emission.color > 0], 99.5))
show(axs[0], images["absorption"], "absorption: T over white (X-ray)")
show(axs[1], wv.Image(np.clip(emission.rgba / exposure, 0, 1)), "emission (no occlusion)", background=(0, 0, 0))
show(axs[2], images["emission_absorption"], "emission–absorption", background=(0, 0, 0))
show(axs[3], images["scattering"], "scattering + shadows", background=(0, 0, 0))
note(axs[0], f"max A = {images['absorption'].alpha.max():.3f}")
note(axs[1], f"max C = {emission.color.max():.1f}\nshown / {exposure:.2f}")
note(axs[2], f"max C = {images['emission_absorption'].color.max():.3f}")
sc_info = images["scattering"]
note(axs[3], f"ambient a0 = 0.1\n{sc_info.info['seconds']:.2f} s vs "
             f"{images['emission_absorption'].info['seconds']:.2f} s (shadow rays)")
fig.suptitle("One volume, one transfer function, four optical models", fontsize=11)
run.save(fig, "ct_head_models")

# %% [markdown]
# What to see: **absorption** is an X-ray: only the optical depth `τ = ∫κ` counts, so front and back
# are indistinguishable. **Emission** adds up every voxel's glow, so the skull's back wall shows
# through the front and bright regions burn out (`max C ≫ 1`). **Emission–absorption** hides what
# lies behind dense material: depth order appears. **Scattering** multiplies each sample's colour
# by the light that reaches it, `a₀ + T_L`, so bone casts shadows on bone — at the price of a
# shadow ray per sample (the timing).
#
# ## Every model against its closed form
#
# A slab of constant material (`warpvol.analysis.scenes.slab`) seen along its normal with an orthographic
# camera: every pixel ray has the same length `L`. We sweep `L` and compare the centre pixel with the
# formulas above (red channel, `c_r = 1`). For a homogeneous slab the discrete integrator is exact
# for any step, so the agreement is to float32 rounding — except scattering, whose shadow rays are a
# second Riemann sum (midpoint rule, error `O(h²)`). Early ray termination is switched off here: by
# default a ray stops once `A ≥ 0.99` (tutorial 04), which would cost up to 0.01 on the thickest slab.

# %%
kappa, color = 0.1, (1.0, 0.5, 0.25)
thicknesses = [1, 2, 4, 8, 16, 32] if run.small else [0.5, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48]
a0 = 0.2
L_fine = np.linspace(0, max(thicknesses), 200)
closed = {
    "absorption": (0 * L_fine, 1 - np.exp(-kappa * L_fine)),
    "emission": (kappa * L_fine, 0 * L_fine),
    "emission_absorption": (1 - np.exp(-kappa * L_fine), 1 - np.exp(-kappa * L_fine)),
    "scattering": (a0 * (1 - np.exp(-kappa * L_fine)) + 0.5 * (1 - np.exp(-2 * kappa * L_fine)),
                   1 - np.exp(-kappa * L_fine)),
}
measured = {m: [] for m in closed}
worst = {m: 0.0 for m in closed}
for L in thicknesses:
    slab = scenes.slab(shape=(9, 4, 4), axis="z", thickness=L, density=kappa, color=color)
    cam_s = scenes.orthographic_axis_camera(slab.volume, "z")
    for m in closed:
        kw = {} if m == "emission" else dict(early_termination=None)  # exact: no early stop at A = 0.99
        if m == "scattering":
            kw.update(ambient=a0, light_direction=tuple(-cam_s.direction))
        img = wv.render(slab.volume, slab.tf, cam_s, model=m, **kw)
        exact = slab.exact(cam_s, model=m, **({"ambient": a0} if m == "scattering" else {}))
        worst[m] = max(worst[m], wv.metrics.max_abs(img.rgba, exact))
        measured[m].append(img.rgba[1, 1, [0, 3]])

print(f"slab, kappa = {kappa}, L = {thicknesses[0]} ... {thicknesses[-1]}: max |render - closed form|")
for m in closed:
    print(f"  {m:20s} {worst[m]:.2e}")

fig, axs = plt.subplots(1, 4, figsize=(13, 3.2), sharex=True)
for ax, m in zip(axs, closed):
    C, A = closed[m]
    got = np.array(measured[m])
    ax.plot(L_fine, C, "C3-", lw=1.2, label="C closed form")
    ax.plot(L_fine, A, "k--", lw=1.2, label="A closed form")
    ax.plot(thicknesses, got[:, 0], "C3o", ms=4, label="C warpvol")
    ax.plot(thicknesses, got[:, 1], "ks", ms=3, mfc="none", label="A warpvol")
    ax.set_title(m, fontsize=9)
    ax.set_xlabel("slab thickness L")
    note(ax, f"max error {worst[m]:.1e}", loc="upper left")
axs[0].set_ylabel("red channel C, opacity A")
axs[0].legend(fontsize=7, loc="center right")
fig.suptitle(f"Homogeneous slab, κ = {kappa}: emission grows without bound, the others saturate",
             fontsize=10)
run.save(fig, "slab_closed_forms")

# %% [markdown]
# Reading the curves: emission grows linearly, `C = c κ L`, because nothing absorbs. Absorption has no
# colour; its opacity `1 − e^{−κL}` is the same in every model that absorbs. Emission–absorption
# saturates at the material colour (`C → c`, the slab becomes a surface). With scattering the deep
# part of the slab is in its own shadow, so `C` saturates lower, at `c (a₀ + ½)`.

# %%
run.done()
