# %% [markdown]
# # 14 · Inverse rendering: which TF made this picture?
#
# **What this teaches.** A renderer maps parameters (the transfer function, the voxels, the camera)
# to an image. Run backwards, the question becomes: *which parameters made this picture?* With a
# **differentiable** renderer it is an optimisation: render, compare with the target, and follow
# the gradient of the difference back to the parameters (Weiss & Westermann, "Differentiable direct
# volume rendering", IEEE TVCG 2021, whose TF-reconstruction experiment this repeats).
#
# `wv.render(..., requires_grad=True)` keeps what the adjoint pass needs, and
# `img.backward(dL/d rgba)` returns `dL/d` every TF control point's `(r, g, b, a)` (and its scalar
# position, every voxel, the camera position). The adjoint re-marches each ray and undoes the
# compositing step by step, so memory does not grow with the number of samples.
#
# Here: the CT head rendered from several orbit views with a *hidden* 6-point TF; starting from a
# flat TF, `wv.inverse.fit_transfer_function` minimises the mean squared RGBA difference with
# L-BFGS-B. Two numbers judge the result: the **image RMSE** (the loss) and the **weighted TF
# RMSE** `wv.inverse.tf_rmse`, the TF difference weighted by the volume's histogram times the
# hidden opacity: colour where the head has no voxels, or where the TF is transparent, never reaches
# a pixel and cannot be recovered. Last, a **gradient check**: the adjoint against central finite
# differences of the float64 reference renderer.
#
# Run: `python tutorials/14_inverse_rendering.py [--output DIR] [--size N] [--small]`.

# %%
import numpy as np

from _tutorial import note, plt, setup, show
import warpvol as wv
from warpvol.studies import tf_recovery

run = setup("14", "Inverse rendering: which TF made this picture?", default_size=32, small_size=12)
N = run.size
# The head at every 2nd voxel; --small: 2 views, 12 iterations; default: 4 views, 60 iterations
# (the full-size run, every voxel and 200 iterations, is in the README)
VIEWS, STRIDE, ITERATIONS = (2, 2, 12) if run.small else (4, 2, 60)

# %% [markdown]
# ## The fit
#
# `tf_recovery.ct_head_tf_recovery` renders the targets with `tf_recovery.hidden_tf()` (air
# transparent, a skin peak at the air/tissue partial-volume values, faint soft tissue, bone), starts
# from `flat_tf()` (grey, opacity 0.1 at the same scalars) and fits the 24 colours and opacities.

# %%
rec = tf_recovery.ct_head_tf_recovery(views=VIEWS, size=N, stride=STRIDE, max_iterations=ITERATIONS)
print(f"head {rec.vol.shape} voxels, {VIEWS} views of {N}^2")
print(rec.summary())
print("hidden TF (s, r, g, b, a):\n", np.round(rec.hidden.points, 3))
print("recovered TF:\n", np.round(rec.result.tf.points, 3))

# %%
opts = dict(early_termination=None, tf_table_tolerance=None)  # the fit's exact classification
fig, axes = plt.subplots(3, VIEWS, figsize=(2.2 * VIEWS, 6.6), squeeze=False)
for v, cam in enumerate(rec.cams):
    start = wv.render(rec.vol, rec.start, cam, **opts)
    fit = wv.render(rec.vol, rec.result.tf, cam, **opts)
    show(axes[0, v], rec.targets[v], "target (hidden TF)" if v == 0 else None)
    show(axes[1, v], start, "flat start" if v == 0 else None)
    show(axes[2, v], fit, "recovered" if v == 0 else None)
    rmse = float(np.sqrt(np.mean((fit.rgba - rec.targets[v].rgba) ** 2)))
    note(axes[2, v], f"RMSE {rmse:.1e}")
run.save(fig, "views")

# %% [markdown]
# ## The loss curve
#
# One point per evaluation (render + adjoint of every view); L-BFGS-B's line search takes a few more
# evaluations than iterations. The bar, image RMSE `< 2e-3`, is drawn dashed.

# %%
history = np.sqrt(np.asarray(rec.result.loss_history))
fig, ax = plt.subplots(figsize=(5.5, 3.2))
ax.semilogy(history, lw=1.2)
ax.axhline(2e-3, color="0.5", ls="--", lw=0.8)
ax.set_xlabel("evaluation")
ax.set_ylabel("image RMSE")
ax.set_title(f"{rec.iterations} L-BFGS-B iterations, {rec.seconds:.1f} s", fontsize=9)
run.save(fig, "loss_curve")

# %% [markdown]
# ## The recovered TF over the true one
#
# Solid: hidden; dashed: recovered. The grey area is the weight of `tf_rmse`: the histogram of the
# head's voxel values times the hidden opacity (log scale). Where it is zero (air, the scalars
# above the densest bone) the fit is free to differ: those colours are never seen.

# %%
s = np.linspace(*rec.vol.scalar_range, 600)
true, got = rec.hidden(s), rec.result.tf(s)
values, counts = np.unique(rec.vol.data, return_counts=True)
weight = counts * rec.hidden.opacity(values)
fig, ax = plt.subplots(figsize=(6.5, 3.4))
ax2 = ax.twinx()
ax2.fill_between(values, np.maximum(weight, 1e-3), 1e-3, step="mid", color="0.85", lw=0)
ax2.set_yscale("log")
ax2.set_ylabel("histogram x hidden opacity", fontsize=8)
ax.set_zorder(ax2.get_zorder() + 1)
ax.patch.set_visible(False)
for c, color in enumerate(["tab:red", "tab:green", "tab:blue", "k"]):
    ax.plot(s, true[:, c], color=color, lw=1.4, label="rgba"[c])
    ax.plot(s, got[:, c], color=color, lw=1.2, ls="--")
ax.set_xlabel("CT value")
ax.set_ylabel("r, g, b, a")
ax.legend(fontsize=7, ncol=4, loc="upper left")
ax.set_title(f"weighted TF RMSE {rec.start_tf_rmse:.3f} (flat) -> {rec.tf_rmse:.4f}", fontsize=9)
run.save(fig, "recovered_tf")

# %% [markdown]
# ## Gradient check
#
# The adjoint's `dL/d` parameter for `L = sum(w * img.rgba)` (random weights `w`) against central
# differences `(L(p + ε) - L(p - ε)) / 2ε` of the float64 `wv.reference` renderer, on the head at
# every 4th voxel and a 10^2 view: TF opacities and colours, two scalar positions, and the camera.

# %%
small = tf_recovery.ct_head_volume(4)
tf = rec.hidden
cam = wv.Camera.orbit(small, azimuth=30, elevation=15, width=10, height=10, view_up=(0, 0, -1))
w = np.random.default_rng(0).standard_normal((10, 10, 4))
g = wv.render(small, tf, cam, requires_grad=True, early_termination=None).backward(w)


def loss(points=tf.points, position=cam.position):
    c = cam.replace(position=position)
    return float(np.sum(w * wv.reference.render_arrays(small, wv.TransferFunction(points, tf.unit_distance), c).rgba))


def central(change, eps):
    return (loss(**change(eps)) - loss(**change(-eps))) / (2 * eps)


def tf_entry(i, c):
    def change(e):
        p = tf.points.copy()
        p[i, c] += e
        return {"points": p}
    return change


rows = []
for i, c, name in [(2, 4, "a, point 2 (skin)"), (3, 4, "a, point 3 (tissue)"), (4, 4, "a, point 4 (bone)"),
                   (2, 1, "r, point 2"), (4, 3, "b, point 4")]:
    rows.append((name, g.tf[i, c - 1], central(tf_entry(i, c), 1e-5)))
for i in (2, 4):
    rows.append((f"position, point {i}", g.tf_positions[i], central(tf_entry(i, 0), 1e-2)))
rows.append(("camera x", g.camera[0], central(lambda e: {"position": cam.position + [e, 0, 0]}, 1e-3)))
print(f"{'parameter':22s} {'adjoint':>12s} {'finite diff.':>12s} {'rel. error':>10s}")
cells = []
for name, a, f in rows:
    rel = abs(a - f) / max(abs(f), 1e-30)
    print(f"{name:22s} {a:12.5e} {f:12.5e} {rel:10.1e}")
    cells.append([name, f"{a:.5e}", f"{f:.5e}", f"{rel:.1e}"])
fig, ax = plt.subplots(figsize=(6.2, 0.32 * len(rows) + 0.6))
ax.axis("off")
table = ax.table(cellText=cells, colLabels=["parameter", "adjoint", "finite difference", "rel. error"],
                 loc="center", cellLoc="right")
table.scale(1, 1.3)
ax.set_title("dL/dp: adjoint (float32) vs central differences of the float64 reference", fontsize=9)
run.save(fig, "gradient_check")

# %% [markdown]
# The adjoint agrees with the finite differences to float32 rounding (relative errors around
# `1e-5`); a TF position's derivative is the largest source of disagreement where a sample scalar
# sits within `ε` of a control point (the TF has a kink there). The same gradients, chained to
# `Camera.orbit`'s azimuth and elevation, drive `wv.inverse.best_viewpoint`, which maximises a
# differentiable image entropy (the paper's viewpoint selection).

# %%
run.done()
