"""Figures of the benchmark results (matplotlib, imported on the first figure, with the Agg backend).

:func:`plot_sweep` draws ``sweep.png``: median warm time against RMSE, log-log, one panel per scene,
each method's points and Pareto front, VTK's mappers as markers.
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["plot_sweep"]

_ERROR_FLOOR = 1e-7  # RMSE drawn at least this on the log axis (an exact render would be at 0)


def plot_sweep(result, path):
    """Log-log chart of median warm time against RMSE, one panel per scene, Pareto fronts drawn.

    Every method's points are drawn faintly, its front as a line; VTK mappers are black / red
    markers; an unavailable mapper is named in the panel. RMSE below 1e-7 is drawn at 1e-7.

    Parameters
    ----------
    result : dict
        What :func:`~warpvol.studies.sweep.run_sweep` returns.
    path : str or Path
        The PNG; its directory is created.

    Returns
    -------
    Path
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    rows = result["points"]
    scenes = list(result["scenes"])
    ncol = min(2, max(1, len(scenes)))
    nrow = math.ceil(len(scenes) / ncol) if scenes else 1
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 4.6 * nrow), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    vtk_style = {"vtk_fixed_point": dict(marker="X", color="k", s=60), "vtk_gpu": dict(marker="D", color="tab:red", s=40),
                 "vtk_smart": dict(marker="P", color="tab:gray", s=50)}
    for ax, sname in zip(axes.ravel(), scenes):
        for ci, m in enumerate(result["config"]["methods"]):
            pts = [r for r in rows if r["scene"] == sname and r["method"] == m and "rmse" in r]
            if not pts:
                continue
            col = colours[ci % len(colours)]
            ax.scatter([r["seconds"] for r in pts], [max(r["rmse"], _ERROR_FLOOR) for r in pts], s=12, alpha=0.35,
                       color=col)
            front = [rows[i] for i in result["pareto"][sname].get(m, [])]
            ax.plot([r["seconds"] for r in front], [max(r["rmse"], _ERROR_FLOOR) for r in front], "-o", ms=4,
                    color=col, label=f"{m} (Pareto front)")
        notes = []
        for mapper, av in result["peers"]["available"].get(sname, {}).items():
            key = f"vtk_{mapper}"
            pts = [r for r in rows if r["scene"] == sname and r["method"] == key and "rmse" in r]
            if pts:
                ax.scatter([r["seconds"] for r in pts], [max(r["rmse"], _ERROR_FLOOR) for r in pts],
                           label=key, zorder=5, **vtk_style.get(key, {}))
            elif not av["available"]:
                notes.append(f"{key}: unavailable")
        if notes:
            ax.text(0.02, 0.02, "\n".join(notes), transform=ax.transAxes, fontsize=7, va="bottom")
        sc = result["scenes"][sname]
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{sname} ({'x'.join(str(n) for n in sc['shape'][::-1])}), vs {sc['reference']['kind']}",
                     fontsize=10)
        ax.set_xlabel("median warm time per image [s]")
        ax.set_ylabel("RMSE (premultiplied RGBA)")
        ax.grid(True, which="both", alpha=0.2)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(scenes):]:
        ax.set_visible(False)
    fig.suptitle(f"warpvol: time against error, {result['config']['image']}^2 images, "
                 f"{result['config']['threads']} threads")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
