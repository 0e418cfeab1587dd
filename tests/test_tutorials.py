"""The tutorials are tests: each runs as a script at its small size and must write its figures.

Every ``tutorials/NN_name.py`` is run as a subprocess with ``--small --output TMP`` (the convention
of ``tutorials/_tutorial.py``); it must exit 0 and write the PNG figures listed in ``FIGURES``, each
a real image (not blank). A second test checks that jupytext reads each file as a notebook whose
first cell is the markdown title, and a third executes that notebook cell by cell in an IPython
kernel (``nbclient``), as a student's Jupyter does. About 2-3 s per tutorial as a script and 4-6 s as
a notebook, on 2 cores with a warm Warp kernel cache.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
TUTORIALS = ROOT / "tutorials"

# Figures each tutorial writes (OUTPUT/NN_name.png); a tutorial on disk but not listed here fails.
FIGURES = {
    "01_indirect_direct": ["isosurface_vs_dvr", "where_indirect_loses", "level_cost"],
    "02_optical_models": ["ct_head_models", "slab_closed_forms"],
    "03_riemann_sum": ["one_ray", "blob_error_vs_step"],
    "04_compositing": ["equal_images_different_work", "one_ray_both_directions", "threshold_sweep"],
    "05_transfer_functions": ["classifications"],
    "06_lighting": ["lighting_abc", "gradient_error", "ct_forward_central"],
    "07_slicing2d": ["three_stacks", "stack_switch", "perspective_opacity"],
    "08_slicing3d": ["proxy_polygons", "angle_and_spacing"],
    "09_shearwarp": ["shear", "intermediate_and_warp", "error_and_perspective"],
    "10_splatting": ["footprint_table", "splats", "kernel_radius"],
    "11_mip": ["dvr_mip_minip", "front_back_mirror", "depth_cue", "rotation"],
    "12_speed_accuracy": ["pareto", "auto_choice"],
    "13_cutting": ["clip_and_crop", "exact_cut", "gradient_opacity", "labels", "mesh_inside"],
    "14_inverse_rendering": ["views", "loss_curve", "recovered_tf", "gradient_check"],
    "15_reconstruction": ["phantom_and_sinogram", "error_vs_views", "reconstructions"],
}

SCRIPTS = sorted(TUTORIALS.glob("[0-9][0-9]_*.py"))


def test_every_tutorial_is_listed():
    names = [p.stem for p in SCRIPTS]
    assert names, "no tutorials found"
    assert set(names) <= set(FIGURES), f"tutorials without expected figures: {set(names) - set(FIGURES)}"


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_tutorial_runs_and_writes_figures(script, tmp_path):
    proc = subprocess.run([sys.executable, str(script), "--small", "--output", str(tmp_path)],
                          cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    import matplotlib.image

    number = script.stem[:2]
    for name in FIGURES[script.stem]:
        path = tmp_path / f"{number}_{name}.png"
        assert path.is_file(), f"{script.name} did not write {path.name}; wrote {sorted(os.listdir(tmp_path))}"
        assert path.stat().st_size > 2000, f"{path.name} is suspiciously small"
        img = matplotlib.image.imread(path)
        assert img.ndim == 3 and min(img.shape[:2]) >= 100, f"{path.name} has shape {img.shape}"
        assert float(np.std(img[..., :3])) > 0.02, f"{path.name} is blank"
    assert "[done]" in proc.stdout


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_tutorial_is_a_notebook(script):
    jupytext = pytest.importorskip("jupytext")
    nb = jupytext.read(script, fmt="py:percent")
    kinds = [c.cell_type for c in nb.cells]
    assert kinds[0] == "markdown", f"{script.name} must open with a markdown title cell"
    title = nb.cells[0].source.lstrip()
    assert title.startswith(f"# {script.stem[:2]} "), f"{script.name}: title must start with '# {script.stem[:2]} '"
    assert kinds.count("code") >= 2 and kinds.count("markdown") >= 2


def _png_outputs(nb):
    """The ``image/png`` outputs of a notebook's executed cells, decoded."""
    import base64

    return [base64.b64decode(out["data"]["image/png"]) for cell in nb.cells if cell.cell_type == "code"
            for out in cell.get("outputs", []) if "image/png" in out.get("data", {})]


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_tutorial_runs_as_a_notebook_in_a_jupyter_kernel(script, tmp_path, monkeypatch):
    """What a student meets: the tutorial as a jupytext notebook, executed cell by cell in an IPython
    kernel (``nbclient``, the ``python3`` kernelspec of ``ipykernel``), small size through the
    environment (``WARPVOL_TUTORIAL_SMALL``, ``WARPVOL_TUTORIAL_OUTPUT``: a kernel has no command line).
    Every cell runs without error, each listed figure is shown inline (a PNG output, decoded to an
    image of at least 100 pixels a side that is not blank) and written."""
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    import io

    import matplotlib.image

    nb = jupytext.read(script, fmt="py:percent")
    for name, value in _env().items():
        monkeypatch.setenv(name, value)
    monkeypatch.delenv("MPLBACKEND")  # the kernel's own inline backend, as in Jupyter
    monkeypatch.setenv("WARPVOL_TUTORIAL_SMALL", "1")
    monkeypatch.setenv("WARPVOL_TUTORIAL_OUTPUT", str(tmp_path))
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(TUTORIALS)}})
    client.execute()  # raises CellExecutionError naming the failing cell
    number = script.stem[:2]
    for name in FIGURES[script.stem]:
        assert (tmp_path / f"{number}_{name}.png").is_file(), f"{script.name} did not write {number}_{name}.png"
    shown = _png_outputs(nb)
    assert len(shown) == len(FIGURES[script.stem]), f"{script.name} showed {len(shown)} figures inline"
    for png in shown:
        img = matplotlib.image.imread(io.BytesIO(png), format="png")
        assert img.ndim == 3 and min(img.shape[:2]) >= 100 and float(np.std(img[..., :3])) > 0.02
    text = "".join(out.get("text", "") for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", []))
    assert f"[done] tutorial {number}" in text
