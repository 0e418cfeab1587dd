"""wv.compare (figure + numbers) and the `warpvol compare` command, at tiny sizes."""

import json

import matplotlib.image
import numpy as np
import pytest

import warpvol as wv
from warpvol import cli
from warpvol.analysis import scenes
from warpvol.analysis.comparison import default_iso_level

METHOD_KEYS = {"ok", "seconds", "rmse", "psnr", "max_abs", "error"}
ISO_KEYS = {"level", "backend", "n_points", "n_faces", "area", "extract_seconds", "render_seconds",
            "draw_seconds", "raycast_seconds", "rmse", "silhouette_iou", "depth_median", "depth_p95",
            "depth_max", "voxel", "error"}


@pytest.fixture(scope="module")
def scene():
    sc = scenes.sphere(shape=(20, 20, 20), origin=(1.0, -3.0, 2.0), density=0.3)
    cam = wv.Camera.orbit(sc.volume, azimuth=30, elevation=20, width=32, height=32, zoom=1.4)
    return sc, cam


def test_compare_numbers_and_figure(scene, tmp_path):
    sc, cam = scene
    fig, numbers = wv.compare(sc.volume, sc.tf, cam, methods=["raycast", "shearwarp"], level=0.0, progress=False)
    assert set(numbers) == {"scene", "reference", "methods", "isosurface"}
    assert numbers["reference"]["kind"] == "raycast"
    assert numbers["reference"]["step"] == pytest.approx(0.125)  # a quarter of half a voxel
    assert list(numbers["methods"]) == ["raycast", "shearwarp"]
    for n in numbers["methods"].values():
        assert METHOD_KEYS <= set(n) and n["ok"] and n["seconds"] > 0 and n["error"] is None
    # the default ray cast against 4x finer steps, no early termination: early termination (0.99)
    # and the step bound it; measured 0.0043 here
    assert numbers["methods"]["raycast"]["rmse"] < 0.01
    # shear-warp: voxel-plane slices and a 2-D warp through the sphere's hard edge, measured 0.047
    # (an empty image would score 0.34)
    assert numbers["methods"]["shearwarp"]["rmse"] < 0.1
    iso = numbers["isosurface"]
    assert ISO_KEYS <= set(iso) and iso["level"] == 0.0 and iso["backend"] == "pyvista" and iso["error"] is None
    assert iso["silhouette_iou"] > 0.97  # mesh vs ray-cast isosurface (measured 1.0)
    assert iso["depth_median"] < 0.1 * iso["voxel"]
    assert iso["area"] == pytest.approx(4 * np.pi * sc.params["radius"] ** 2, rel=0.03)  # R 6.65 voxels: -0.7 %
    json.dumps(numbers, allow_nan=False)  # JSON-ready

    # reference, 2 methods, 2 isosurface columns; two rows (+ colour bars)
    assert len(fig.axes) >= 2 * 5
    titles = " ".join(ax.get_title() for ax in fig.axes)
    assert "RMSE" in titles and " s" in titles and "IoU" in titles
    out = tmp_path / "fig.png"
    fig.savefig(out, dpi=50)
    assert matplotlib.image.imread(out).shape[1] > 200


def test_method_that_cannot_render_is_reported(scene):
    sc, cam = scene
    fig, numbers = wv.compare(sc.volume, sc.tf, cam, methods=["raycast", "slicing2d"], level=False,
                              options={"shading": wv.Phong()}, progress=False)
    assert numbers["methods"]["raycast"]["ok"]
    bad = numbers["methods"]["slicing2d"]
    assert not bad["ok"] and bad["rmse"] is None and "shading" in bad["error"]
    assert numbers["isosurface"] is None
    assert any("shading" in t.get_text() for ax in fig.axes for t in ax.texts)


def test_numpy_reference(scene):
    sc, cam = scene
    small = cam.replace(width=12, height=12)
    _, numbers = wv.compare(sc.volume, sc.tf, small, methods=["raycast"], level=False, reference="numpy",
                            options={"early_termination": None}, progress=False)
    assert numbers["reference"]["kind"] == "numpy"
    # same discretisation in float64: only float32 rounding is left (measured 4e-8)
    assert numbers["methods"]["raycast"]["rmse"] < 1e-5


def test_default_iso_level_is_the_first_boundary():
    vol = scenes.sphere(shape=(8, 8, 8)).volume
    lo, hi = vol.scalar_range
    # ct_skin: opacity rises 0 -> 0.35 over [0.08, 0.16] of the range, so half its first peak is at 0.12
    tf = wv.TransferFunction.preset("ct_skin", range=(lo, hi))
    assert default_iso_level(vol, tf) == pytest.approx(lo + 0.12 * (hi - lo), abs=(hi - lo) / 4096)
    # nothing visible inside the data range: the middle of the range
    clear = wv.TransferFunction([(lo, 1, 1, 1, 0), (hi, 1, 1, 1, 0)])
    assert default_iso_level(vol, clear) == pytest.approx(0.5 * (lo + hi))


def test_bad_arguments(scene):
    sc, cam = scene
    with pytest.raises(ValueError, match="unknown method.*valid: .*raycast"):
        wv.compare(sc.volume, sc.tf, cam, methods=["raycast", "nope"], progress=False)
    with pytest.raises(TypeError, match="methods must be a sequence"):
        wv.compare(sc.volume, sc.tf, cam, methods="raycast", progress=False)
    with pytest.raises(ValueError, match="unknown reference 'exact'; valid: numpy, raycast"):
        wv.compare(sc.volume, sc.tf, cam, reference="exact", progress=False)
    with pytest.raises(ValueError, match="reference image is 8x8"):
        ref = wv.render(sc.volume, sc.tf, cam.replace(width=8, height=8))
        wv.compare(sc.volume, sc.tf, cam, reference=ref, progress=False)
    with pytest.raises(ValueError, match="level must lie strictly inside the data range"):
        wv.compare(sc.volume, sc.tf, cam, level=1e6, progress=False)
    with pytest.raises(ValueError, match="unknown backend 'vtk'; valid: pyvista, skimage"):
        wv.compare(sc.volume, sc.tf, cam, backend="vtk", progress=False)
    with pytest.raises(TypeError, match="level must be a real number"):
        wv.compare(sc.volume, sc.tf, cam, level="skin", progress=False)
    with pytest.raises(TypeError, match="vol must be a warpvol.Volume"):
        wv.compare(np.zeros((4, 4, 4)), sc.tf, cam)


def test_cli_compare_writes_png_and_json(tmp_path, capsys):
    png, js = tmp_path / "compare.png", tmp_path / "numbers.json"
    assert cli.main(["compare", "--size", "24", "-o", str(png), "--json", str(js), "--quiet",
                     "--methods", "raycast", "slicing3d", "--dpi", "40"]) == 0
    assert matplotlib.image.imread(png).ndim == 3
    numbers = json.loads(js.read_text())
    assert set(numbers) == {"scene", "reference", "methods", "isosurface"}
    assert numbers["scene"]["volume"] == "ct_head_headsq" and numbers["scene"]["image_size"] == [24, 24]
    assert set(numbers["methods"]) == {"raycast", "slicing3d"}
    assert all(METHOD_KEYS <= set(n) and n["ok"] for n in numbers["methods"].values())
    assert ISO_KEYS <= set(numbers["isosurface"])
    assert numbers["isosurface"]["silhouette_iou"] > 0.97  # the skin at 24 x 24 pixels (measured 1.0)
    out = capsys.readouterr().out
    assert "raycast" in out and "mesh" in out and str(png) in out


def test_cli_compare_file_and_errors(tmp_path, capsys):
    src = tmp_path / "blob.npy"
    np.save(src, scenes.gaussian_blob(shape=(12, 12, 12)).volume.data)
    png, js = tmp_path / "c.png", tmp_path / "c.json"  # the JSON goes next to the figure by default
    assert cli.main(["compare", str(src), "--size", "16", "--no-iso", "--methods", "raycast", "--quiet",
                     "-o", str(png)]) == 0
    numbers = json.loads(js.read_text())
    assert numbers["isosurface"] is None and numbers["methods"]["raycast"]["ok"]
    assert cli.main(["compare", str(src), "--level", "0.5", "--no-iso", "-o", str(png)]) == 2
    assert "--no-iso" in capsys.readouterr().err
    assert cli.main(["compare", "--methods", "nope", "--size", "8", "-o", str(png), "--quiet"]) == 2
    assert "valid:" in capsys.readouterr().err


def luminance(rgb_uint8):
    """Rec. 709 luma of display values in [0, 1]."""
    return (np.asarray(rgb_uint8, np.float64)[..., :3] / 255.0) @ np.array([0.2126, 0.7152, 0.0722])


def test_default_compare_figure_shows_the_anatomy_in_every_direct_panel():
    # The figure `warpvol compare` draws by default (bundled CT, ct_skin, its camera), at 64 x 64.
    # Legible means: inside the head's footprint (reference alpha > 0.1) each panel differs from the
    # background by at least 0.3 in luma on average and varies by at least 0.1 (the skull and
    # features, not a flat blob). Measured over black: 0.75-0.77 and 0.26-0.30 for every method;
    # the same panels over white (the old default) give 0.06-0.08 and 0.03-0.05, and fail both.
    from warpvol import assets
    from warpvol.analysis import comparison

    vol = assets.load_asset(cli.DEFAULT_ASSET)
    tf = wv.TransferFunction.preset(cli.DEFAULT_PRESET, range=vol.scalar_range)
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=64, height=64, view_up=cli.DEFAULT_ASSET_VIEW_UP)
    fig, numbers = wv.compare(vol, tf, cam, level=False, progress=False)
    footprint = wv.render(vol, tf, cam).alpha > 0.1
    bg_luma = float(np.dot(comparison.DEFAULT_BACKGROUND, [0.2126, 0.7152, 0.0722]))
    panels = fig.axes[:1 + len(numbers["methods"])]  # the reference and every direct method, top row
    assert len(panels) == 1 + len([m for m in wv.methods() if m != "auto"])
    for ax in panels:
        luma = luminance(ax.images[0].get_array())[footprint]
        title = ax.get_title().splitlines()[0]
        assert np.abs(luma - bg_luma).mean() >= 0.3, title
        assert luma.std() >= 0.1, title


def test_warm_up_builds_the_timed_renders_step_table(scene, monkeypatch):
    # slicing3d's step table depends on the camera's ray spread: the warm-up must build the one the
    # timed render uses, or the "warm" time includes the table's build (about 0.8 s on the CT head)
    from warpvol.analysis import comparison
    from warpvol.renderers import scene_params

    sc, cam = scene
    calls = []
    original = scene_params.step_table_error

    def counted(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(scene_params, "step_table_error", counted)
    for n, warm_cam in enumerate((cam.replace(width=8, height=8), cam)):
        # a TF no other test has tabulated (a unique control point), so nothing is cached for it yet
        tf = wv.TransferFunction([(0.0, 0, 0, 0, 0), (0.3 + 0.01 * n + 1e-7, 1, 0.5, 0.2, 0.6),
                                  (1.0, 1, 1, 1, 0.9)])
        comparison._warm(sc.volume, tf, warm_cam, "slicing3d", {})
        calls.clear()
        wv.render(sc.volume, tf, cam, method="slicing3d")
        if n == 0:
            assert calls, "an 8 x 8 warm-up left the timed render's table to build (the test's premise)"
        else:
            assert not calls  # exact count: the timed render built no table
