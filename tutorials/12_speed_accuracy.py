# %% [markdown]
# # 12 · Speed against accuracy: the Pareto chart, and what `method="auto"` picks
#
# **What this teaches.** Every method of the lecture trades accuracy for speed in its own way: ray
# casting through its step, 3-D slicing through its slice spacing, 2-D slicing and shear-warp through
# their fixed one-sample-per-slice, splatting through its kernel radius — and all of them through the
# image size. Measured on a scene with an exact answer, each setting is a point `(time, error)`; a
# point is **Pareto-optimal** when no other point is both faster and more accurate. The set of such
# points, the **Pareto front**, is the only part of the chart worth choosing from.
#
# `wv.bench.run_sweep` measures every method over its knobs (median of warm renders; RMSE of the
# premultiplied RGBA against the closed form of `scenes.gaussian_blob` / `scenes.sphere`) and marks
# the fronts. `wv.render(..., method="auto", tolerance=ε)` then picks, per call, the cheapest
# candidate whose error — estimated on a small probe image against a Richardson-extrapolated
# reference — stays below `ε / 2`, and reports why in `img.info["auto"]`.
#
# Run: `python tutorials/12_speed_accuracy.py [--output DIR] [--size N] [--small]`.

# %%
import tempfile

import numpy as np
from matplotlib.ticker import NullFormatter

from _tutorial import plt, setup
import warpvol as wv
from warpvol.studies import bench

run = setup("12", "Speed against accuracy", default_size=64, small_size=24)
N = run.size
scene_names = ["gaussian_blob"] if run.small else ["gaussian_blob", "sphere"]
grid = 16 if run.small else 32

# %% [markdown]
# ## The sweep
#
# Quick knob values (`quick=True`), no VTK peers, images of `N × N` pixels, analytic scenes on a
# `grid³` lattice; every time is the median of 3 warm renders on this machine (timings on a shared
# machine are noisy; the errors are not).

# %%
with tempfile.TemporaryDirectory() as tmp:
    sweep = bench.run_sweep(tmp, quick=True, scenes=scene_names, image=N, size=grid, peers=(), chart=False,
                            print_table=False, progress=False)
points = sweep["points"]
methods = sorted({p["method"] for p in points})
print(f"{len(points)} points, {len(methods)} methods ({', '.join(methods)}), {sweep['seconds']:.1f} s")
for sname, fronts in sweep["pareto"].items():
    print(f"Pareto fronts on {sname}:")
    for m, idx in fronts.items():
        print(f"  {m:10s} " + "; ".join(f"{points[i]['label'].split(' ', 1)[-1] if ' ' in points[i]['label'] else '-'}"
                                          f" {points[i]['seconds'] * 1e3:.1f} ms, RMSE {points[i]['rmse']:.1e}"
                                          for i in idx))
overall = {s: bench.pareto_front([points[i]["seconds"] for i in range(len(points)) if points[i]["scene"] == s],
                                 [points[i]["rmse"] for i in range(len(points)) if points[i]["scene"] == s])
           for s in scene_names}
for sname, idx in overall.items():
    rows = [p for p in points if p["scene"] == sname]
    print(f"front of all methods on {sname}: " + " -> ".join(
        f"{rows[i]['method']} {rows[i]['seconds'] * 1e3:.1f} ms / {rows[i]['rmse']:.1e}" for i in idx))

# %%
fig, axs = plt.subplots(1, len(scene_names), figsize=(6.5 * len(scene_names), 4.6), layout="constrained",
                        squeeze=False)
for ax, sname in zip(axs[0], scene_names):
    rows = [p for p in points if p["scene"] == sname]
    for i, m in enumerate(methods):
        pts = [p for p in rows if p["method"] == m]
        ax.loglog([p["seconds"] * 1e3 for p in pts], [p["rmse"] for p in pts], "o", color=f"C{i}", alpha=0.35, ms=4)
        front = [points[j] for j in sweep["pareto"][sname].get(m, [])]
        ax.loglog([p["seconds"] * 1e3 for p in front], [p["rmse"] for p in front], "o-", color=f"C{i}", ms=5,
                  label=f"{m} (front)")
    sel = [p for p in rows]
    front_all = [sel[j] for j in overall[sname]]
    ax.loglog([p["seconds"] * 1e3 for p in front_all], [p["rmse"] for p in front_all], "k--", lw=1.2,
              label="front of all methods")
    ax.set_xlabel("median warm render time (ms)")
    ax.set_ylabel("RMSE against the closed form")
    ax.set_title(f"{sname}, {grid}³ voxels, {N}² pixels", fontsize=9)
    ax.grid(True, which="both", alpha=0.25)
    ax.xaxis.set_minor_formatter(NullFormatter())
axs[0, 0].legend(fontsize=7, loc="lower left")
fig.suptitle("Speed against accuracy: every method's settings, and the Pareto fronts", fontsize=11)
run.save(fig, "pareto")

# %% [markdown]
# Reading the chart (the printed fronts give this run's numbers; the times move with the machine's
# load, the errors do not): on the smooth blob every method but shear-warp (1·10⁻³) reaches the same
# floor, about 4–5·10⁻⁴ — the error of the 32³ grid, not of any method (tutorial 03) — so the cheap
# methods, 2-D slicing and coarse ray casting, share the overall front. On the sphere, whose TF is a
# step, shear-warp and splatting stall at 2–3·10⁻², 2-D slicing (trilinear, corrected) at 5·10⁻³, and
# only ray casting (and 3-D slicing at fine spacing) get below that, to 2·10⁻³. Which method is
# "fastest" depends on the accuracy asked for and on the data — the question `method="auto"` answers
# per call.
#
# ## What `method="auto"` chooses
#
# On the CT head (`ct_skin`), for five tolerances. `tolerance` is an RMSE against the *converged*
# rendering of the voxel data, so we measure each choice against a ray cast at 1/32 of the smallest
# voxel spacing without early termination. For comparison, every method at its default settings and
# ray casting at five steps (without early termination, whose default bound `1 − 0.99` alone floors the
# error near 3·10⁻³ here) are timed on the same view. `auto` sets the termination threshold to
# `1 − ε/4` itself.

# %%
from warpvol import assets

vol = assets.load_asset("ct_head_headsq")
tf = wv.TransferFunction.preset("ct_skin", range=vol.scalar_range)
cam = wv.Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=N, height=N, view_up=(0, 0, -1))
h = float(np.min(vol.spacing))
converged = wv.render(vol, tf, cam, step=h / 32, early_termination=None)
best = lambda f: min((f() for _ in range(3)), key=lambda im: im.info["seconds"])  # fastest of 3 warm runs
baseline = []
for m in wv.methods():
    wv.render(vol, tf, cam.replace(width=8, height=8), method=m)  # warm-up
    im = best(lambda: wv.render(vol, tf, cam, method=m))
    baseline.append((m, "default", im.info["seconds"], wv.metrics.rmse(im, converged)))
for f in (2.0, 1.0, 0.5, 0.25, 0.125):  # without early termination: its bound 0.01 would floor the error
    im = best(lambda: wv.render(vol, tf, cam, step=f * h, early_termination=None))
    baseline.append(("raycast", f"step {f:g} h", im.info["seconds"], wv.metrics.rmse(im, converged)))
for m, what, secs, err in baseline:
    print(f"  {m:10s} {what:12s} {secs * 1e3:7.1f} ms  RMSE vs converged {err:.1e}")

tolerances = [0.03, 0.003] if run.small else [0.03, 0.01, 0.003, 0.001, 0.0003]
wv.render(vol, tf, cam, method="auto", tolerance=tolerances[0])  # warm-up: the first call builds tables
choices = []
for tol in tolerances:
    img = wv.render(vol, tf, cam, method="auto", tolerance=tol)
    rep = img.info["auto"]
    err = wv.metrics.rmse(img, converged)
    o = rep["choice"]["options"]
    what = rep["choice"]["method"] + (f", step {o['step'] / h:.3g} h" if o.get("step") else "")
    if o.get("classification") not in (None, "post"):
        what += f", {o['classification']}"
    render_s = img.info["seconds"] - rep["seconds"]
    choices.append((tol, what, rep["estimated_error"], err, render_s, rep["seconds"], rep["expected_within_tolerance"]))
    n_ok = sum(c.get("feasible", False) for c in rep["candidates"])
    print(f"tolerance {tol:<7g} -> {what:26s} estimated RMSE {rep['estimated_error']:.1e}, measured {err:.1e} "
          f"({'within' if err <= tol else 'ABOVE'} tolerance); render {render_s * 1e3:.0f} ms + choice "
          f"{rep['seconds'] * 1e3:.0f} ms; {n_ok} of {len(rep['candidates'])} candidates qualified")

# %%
fig, (a0, a1) = plt.subplots(1, 2, figsize=(13, 4.2), layout="constrained")
for i, m in enumerate(methods):
    pts = [b for b in baseline if b[0] == m]
    dflt = [b for b in pts if b[1] == "default"]
    a0.loglog([p[2] * 1e3 for p in dflt], [p[3] for p in dflt], "o", ms=7, color=f"C{i}", label=f"{m}, default")
    steps = [b for b in pts if b[1] != "default"]
    if steps:
        a0.loglog([p[2] * 1e3 for p in steps], [p[3] for p in steps], ".-", color=f"C{i}", lw=1,
                  label="raycast, step 2 ... 1/8 h, no early termination")
for tol, what, est, err, rs, cs, ok in choices:
    a0.loglog(rs * 1e3, err, "*", ms=14, mec="k", mfc="gold")
    a0.annotate(f"auto ε={tol:g}", (rs * 1e3, err), fontsize=7, xytext=(6, -3), textcoords="offset points")
a0.set_xlabel("render time (ms; auto: without the time to choose)")
a0.set_ylabel("RMSE against the converged image")
a0.set_title(f"CT head, {N}² pixels: methods at their defaults, ray casting over its step", fontsize=9)
a0.grid(True, which="both", alpha=0.25)
a0.xaxis.set_minor_formatter(NullFormatter())
a0.legend(fontsize=7)
x = np.arange(len(choices))
a1.semilogy(x, [c[0] for c in choices], "k_", ms=30, mew=2, label="tolerance ε")
a1.semilogy(x, [c[0] / 2 for c in choices], "k_", ms=20, mew=0.8, label="ε / 2: what the estimate must meet")
a1.semilogy(x, [c[2] for c in choices], "C1o", label="estimated RMSE (probe)")
a1.semilogy(x, [c[3] for c in choices], "C3s", label="measured RMSE")
a1.set_xticks(x, [f"ε = {c[0]:g}\n{c[1].replace(', ', chr(10))}" for c in choices], fontsize=7)
a1.set_ylabel("RMSE")
a1.legend(fontsize=7, loc="lower left")
a1.set_title("method='auto': choice, estimate and measurement per tolerance", fontsize=9)
run.save(fig, "auto_choice")

# %% [markdown]
# `auto` refines the ray-casting step as the tolerance shrinks, and its probe estimate tracks the
# measured error. The choice itself costs a fixed ladder of probe renders (`img.info["auto"]["seconds"]`),
# which dominates for small images like these and vanishes for large ones. When no candidate
# qualifies, `auto` extrapolates the step from the observed order and says so
# (`expected_within_tolerance`).

# %%
run.done()
