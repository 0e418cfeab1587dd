"""The explorer's parts that need no browser: option controls from the specs, the render controller
(frames, readouts, the converged-reference RMSE, cancellation of stale requests, errors) and the TF
editor model. The page itself is driven in tests/test_explore_browser.py."""

import threading
import time

import numpy as np
import pytest

import warpvol as wv
from warpvol.analysis.metrics import rmse
from warpvol.explorer.controller import (HIDDEN_OPTIONS, Controller, Request, default_step, option_fields,
                                         overlay, parse_literal, reference_options, work_map)
from warpvol.explorer.tfedit import TFEditor, histogram
from warpvol.renderers import registry

N = 24  # voxels per axis and pixels per side: cheap
WAIT = 120.0  # generous: conditions are awaited, never raced against a sleep


@pytest.fixture(scope="module")
def vol():
    z, y, x = np.mgrid[0:N, 0:N, 0:N].astype(np.float64)
    r = np.sqrt((x - 11.5) ** 2 + (y - 11.5) ** 2 + (z - 11.5) ** 2)
    return wv.Volume(np.clip(1.0 - r / 11.0, 0.0, 1.0), name="ball")


@pytest.fixture(scope="module")
def tf():
    return wv.TransferFunction([(0, 0, 0, 0, 0), (1, 1, 0.8, 0.6, 0.6)], unit_distance=4.0)


@pytest.fixture
def ctrl(vol):
    c = Controller(vol, reference_size=N, threads=1)
    yield c
    c.close()


def test_option_fields_are_the_spec_options():
    # Exactly the spec's options (less the hidden machine settings), for every registered method
    for spec in registry.specs():
        names = [f.name for f in option_fields(spec.name)]
        assert names == [n for n in spec.options if n not in HIDDEN_OPTIONS], spec.name
    kinds = {f.name: f for f in option_fields("splatting")}
    assert kinds["kernel_radius"].kind == "number" and kinds["kernel_radius"].range == (0.5, 8.0)
    assert kinds["splat_mode"].choices == ("sheet_buffer", "per_splat")
    assert {f.name: f.kind for f in option_fields("slicing2d")}["opacity_correction"] == "bool"
    raycast = {f.name: f for f in option_fields("raycast")}
    assert raycast["shading"].kind == "shading" and "kernel_radius" not in raycast
    # shear-warp's default 'auto' is offered first, then its choices
    assert {f.name: f for f in option_fields("shearwarp")}["classification"].choices == ("auto", "post", "pre")
    with pytest.raises(ValueError, match="raycast"):
        option_fields("no_such_method")


def test_parse_literal():
    assert parse_literal("step", " None ") is None and parse_literal("step", "") is None
    assert parse_literal("step", "0.25") == 0.25
    assert parse_literal("early_termination", "auto") == "auto"
    assert parse_literal("crop", "((0, 0, 0), (5, 5, 5))") == ((0, 0, 0), (5, 5, 5))
    with pytest.raises(ValueError, match="crop"):
        parse_literal("crop", "((0, 0")


def test_render_request_matches_wv_render(ctrl, vol, tf):
    # The controller's frame is wv.render of the same camera and options: equal to the bit (tolerance 0)
    req = Request("shearwarp", tf, azimuth=40, elevation=25, size=N)
    frame = ctrl.render(req, ticket=7)
    assert frame.error is None and frame.ticket == 7
    img = wv.render(vol, tf, ctrl.camera(req), method="shearwarp", threads=1)
    np.testing.assert_array_equal(frame.image.rgba, img.rgba)
    ro = frame.readouts()
    assert ro["method"] == "shearwarp" and ro["model"] == "emission_absorption" and ro["rmse"] is None
    assert ro["samples"] == img.info["samples"] > 0 and ro["seconds"] > 0
    assert frame.rgb().shape == (N, N, 3) and frame.rgb().dtype == np.uint8


def test_rmse_against_converged_reference(ctrl, vol, tf):
    # The reference is raycast at step/4 without early termination: the same render scores 0 exactly
    ref_opts = {"step": default_step(vol) / 4.0, "early_termination": None}
    same = ctrl.render(Request("raycast", tf, options=ref_opts, size=N))
    assert ctrl.score(same) == 0.0
    # Another method's RMSE is metrics.rmse of the two renders at reference_size (tolerance 0: same calls)
    frame = ctrl.render(Request("slicing2d", tf, size=N))
    cam = ctrl.camera(frame.request, N)
    ref = wv.render(vol, tf, cam, method="raycast", threads=1, **reference_options(vol, "emission_absorption", {}))
    expect = rmse(wv.render(vol, tf, cam, method="slicing2d", threads=1), ref)
    assert ctrl.score(frame) == expect and 0.0 < expect < 0.2  # 0.2: a visible but bounded slicing error


def test_submit_drops_stale_frames_and_scores_the_latest(vol, tf):
    # Request 1 is held inside its render while 2 and 3 arrive: 2 is replaced before it starts, 1's
    # frame is stale when it finishes, so only 3 reaches the page; then its RMSE arrives.
    started, release, got, scored = threading.Event(), threading.Event(), [], threading.Event()
    ctrl = Controller(vol, reference_size=N, threads=1, on_frame=got.append, on_rmse=lambda f: scored.set())
    rendered = []
    plain = ctrl.render

    def held(request, ticket=0):
        rendered.append(ticket)
        if ticket == 1:
            started.set()
            assert release.wait(WAIT)
        return plain(request, ticket)

    ctrl.render = held
    try:
        ctrl.submit(Request("raycast", tf, size=N))
        assert started.wait(WAIT)
        ctrl.submit(Request("slicing2d", tf, size=N))
        t3 = ctrl.submit(Request("shearwarp", tf, size=N))
        release.set()
        assert scored.wait(WAIT)
        assert rendered == [1, 3] and [f.ticket for f in got] == [t3] == [3]
        assert got[0].request.method == "shearwarp" and got[0].rmse is not None
        assert ctrl.history == [("shearwarp", got[0].seconds, got[0].rmse)]
    finally:
        release.set()
        ctrl.close()


def test_errors_are_reported_on_the_frame(ctrl, tf):
    # A method without a shared option names the methods that have it (registry.check_given)
    bad = ctrl.render(Request("slicing2d", tf, options={"shading": wv.Phong()}, size=N))
    assert bad.image is None and bad.error.startswith("ValueError") and "shading" in bad.error
    assert "raycast" in bad.error
    # another method's own option: the TypeError lists the valid ones
    bad = ctrl.render(Request("slicing2d", tf, options={"kernel_radius": 2.0}, size=N))
    assert bad.error.startswith("TypeError") and "kernel_radius" in bad.error and "opacity_correction" in bad.error
    bad = ctrl.render(Request("shearwarp", tf, model="isosurface", size=N))
    assert bad.image is None and "isosurface" in bad.error and "raycast" in bad.error
    assert bad.readouts()["seconds"] is None


def test_overlays_from_img_info(ctrl, tf):
    # slicing2d names its stack; shear-warp's picture is its intermediate image, pixel for pixel
    text, picture = overlay(ctrl.render(Request("slicing2d", tf, azimuth=30, size=N)).image.info)
    assert "slice stack in use: y" in text and picture is None  # azimuth 30 looks mostly along +y
    info = ctrl.render(Request("shearwarp", tf, size=N)).image.info
    text, picture = overlay(info)
    inter = info["intermediate"]
    assert "principal axis" in text and picture.shape == inter.shape[:2] + (3,)
    np.testing.assert_array_equal(picture, (np.clip(inter[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))
    assert overlay({}) == ("", None)


def test_isosurface_gets_the_mid_range_level(ctrl, vol, tf):
    opts = ctrl.options(Request("raycast", tf, model="isosurface"))
    lo, hi = vol.scalar_range
    assert opts["level"] == 0.5 * (lo + hi)


def test_tf_editor(vol):
    ed = TFEditor(vol, "grayscale")
    hi = vol.scalar_range[1]
    ed.set_points([0.75, 0.25, 2.0], [0.8, 0.2, 0.5])  # unsorted; 2.0 clamps to the range end hi
    assert ed.points == [(0.25, 0.2), (0.75, 0.8), (hi, 0.5)]
    tf = ed.transfer_function()
    # opacity: the points themselves, linear between them (0.5 at 0.5 by the closed form), clamped below
    np.testing.assert_allclose(tf.opacity(np.array([0.25, 0.5, 0.75, hi, 0.0])), [0.2, 0.5, 0.8, 0.5, 0.2],
                               atol=1e-12)  # float64 interpolation of exact points
    ed.set_colormap("viridis")
    import matplotlib

    end = ed.transfer_function().color(np.array([0.0, hi]))
    np.testing.assert_allclose(end, np.asarray(matplotlib.colormaps["viridis"]([0.0, 1.0]))[:, :3], atol=1e-12)
    with pytest.raises(ValueError, match="colormap"):
        ed.set_colormap("no_such_map")
    with pytest.raises(ValueError, match="control point"):
        ed.set_points([], [])
    edges, counts = histogram(vol, bins=8)
    assert counts.sum() == N ** 3 and edges[0] == 0.0 and edges[-1] == hi  # every finite voxel once


def test_explore_command_line(tmp_path, capsys):
    import subprocess
    import sys

    from warpvol import cli

    # the command is lazy: importing the CLI loads no panel (checked in a fresh interpreter)
    code = "import sys, warpvol, warpvol.cli; assert 'panel' not in sys.modules; print(warpvol.explore.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "explore"  # wv.explore is the function, not the warpvol.explorer package
    with pytest.raises(SystemExit):
        cli.main(["explore", "--help"])
    text = capsys.readouterr().out
    assert all(flag in text for flag in ("--port", "--no-browser", "--host", "--size"))
    # a file that does not load: exit status 2 and the loader's message, no server started
    bad = tmp_path / "broken.npy"
    bad.write_bytes(b"not numpy")
    assert cli.main(["explore", str(bad), "--no-browser"]) == 2
    assert "broken.npy" in capsys.readouterr().err
    assert cli.main(["explore", "--no-browser", "--tf", "no_such_preset"]) == 2
    assert "grayscale" in capsys.readouterr().err  # the valid presets are listed


def test_trace_gives_the_work_map(vol, tf):
    # raycast trace=True: the per-pixel sample counts the kernel keeps anyway; they sum to info["samples"]
    # (an identity, tolerance 0), the image is the same to the bit, and any thread count gives the same map
    cam = wv.Camera.orbit(vol, azimuth=30, elevation=20, width=N, height=N)
    opaque = wv.TransferFunction([(0, 1, 1, 1, 0), (0.05, 1, 1, 1, 1), (1, 1, 1, 1, 1)], unit_distance=0.5)
    for t in (tf, opaque):
        plain = wv.render(vol, t, cam, method="raycast", threads=1)
        traced = wv.render(vol, t, cam, method="raycast", threads=1, trace=True)
        m = traced.info["samples_per_pixel"]
        assert "samples_per_pixel" not in plain.info and m.shape == (N, N) and m.dtype == np.int32
        np.testing.assert_array_equal(traced.rgba, plain.rgba)
        assert int(m.sum()) == plain.info["samples"] > 0
        np.testing.assert_array_equal(wv.render(vol, t, cam, method="raycast", threads=2, trace=True)
                                      .info["samples_per_pixel"], m)
    # early termination only shortens rays: pixel for pixel no more samples than without it, and on the
    # opaque TF far fewer (the rays stop a few samples into the ball)
    full = wv.render(vol, opaque, cam, method="raycast", threads=1, trace=True, early_termination=None)
    assert np.all(m <= full.info["samples_per_pixel"]) and m.sum() < 0.5 * full.info["samples_per_pixel"].sum()
    # slicing2d and slicing3d keep theirs through the shared launcher
    for method in ("slicing2d", "slicing3d"):
        img = wv.render(vol, tf, cam, method=method, threads=1, trace=True)
        assert int(img.info["samples_per_pixel"].sum()) == img.info["samples"] > 0
    with pytest.raises(TypeError, match="trace must be True or False"):  # as the other methods' trace
        wv.render(vol, tf, cam, method="raycast", trace="yes")


def test_work_map_overlay():
    import matplotlib

    counts = np.arange(24, dtype=np.int32).reshape(4, 6) * 7
    # the table lookup is matplotlib's inferno of counts / max, exactly (the same bins, tolerance 0)
    expect = (np.asarray(matplotlib.colormaps["inferno"](counts / counts.max()))[..., :3] * 255 + 0.5).astype(np.uint8)
    np.testing.assert_array_equal(work_map(counts), expect)
    assert np.all(work_map(np.zeros((2, 3), np.int32)) == expect[0, 0])  # nothing sampled: the colormap's 0
    text, picture = overlay({"samples_per_pixel": counts, "early_termination_alpha_bound": 0.01})
    assert "work map" in text and "161" in text and "0.99" in text
    np.testing.assert_array_equal(picture, expect)


def test_draft_frames_keep_a_drag_moving(vol, tf):
    # A drag sends draft requests faster than they render: a draft superseded only by drafts is still
    # shown (1 while 2 and 3 wait; 2 was replaced before it started), never one older than the frame on
    # the page; a draft superseded by a full-size request is dropped (4 under 5). Drafts start no
    # reference job: only 5 is scored.
    gate = {1: threading.Event(), 4: threading.Event()}
    started = {1: threading.Event(), 4: threading.Event()}
    got, asked, scored = [], [], threading.Event()

    def on_frame(f):
        asked.append(ctrl.showable(f))  # the page asks again before it shows the frame: still yes
        got.append(f)

    ctrl = Controller(vol, reference_size=N, threads=1, on_frame=on_frame, on_rmse=lambda f: scored.set())
    plain = ctrl.render

    def held(request, ticket=0):
        if ticket in gate:
            started[ticket].set()
            assert gate[ticket].wait(WAIT)
        return plain(request, ticket)

    ctrl.render = held
    try:
        ctrl.submit(Request("shearwarp", tf, azimuth=30, size=N, draft=True))
        assert started[1].wait(WAIT)
        ctrl.submit(Request("shearwarp", tf, azimuth=31, size=N, draft=True))
        ctrl.submit(Request("shearwarp", tf, azimuth=32, size=N, draft=True))
        gate[1].set()
        t0 = time.monotonic()
        while len(got) < 2 and time.monotonic() - t0 < WAIT:
            time.sleep(0.01)
        assert [f.ticket for f in got] == [1, 3] and [f.request.azimuth for f in got] == [30.0, 32.0]
        ctrl.submit(Request("shearwarp", tf, azimuth=33, size=N, draft=True))
        assert started[4].wait(WAIT)
        t5 = ctrl.submit(Request("shearwarp", tf, azimuth=33, size=N))
        gate[4].set()
        assert scored.wait(WAIT)
        assert [f.ticket for f in got] == [1, 3, t5] == [1, 3, 5] and not got[-1].request.draft
        assert asked == [True, True, True]
        assert ctrl.history == [("shearwarp", got[-1].seconds, got[-1].rmse)]
    finally:
        for g in gate.values():
            g.set()
        ctrl.close()


def test_reference_job_gives_up_between_its_renders(ctrl, tf):
    # give_up is asked after the reference render: True leaves the RMSE pending and keeps the reference
    frame = ctrl.render(Request("slicing2d", tf, size=N))
    assert ctrl.score(frame, give_up=lambda: True) is None and frame.rmse is None
    assert len(ctrl._ref_cache) == 1
    assert ctrl.score(frame, give_up=lambda: False) == frame.rmse > 0.0


def test_page_upload_and_image(vol):
    # The page without a server (as in a notebook): the upload's volume replaces the shown one, a bad upload
    # puts the loader's message (with the upload's name, not the temporary path) on the page
    pytest.importorskip("panel")
    import io

    from PIL import Image as PILImage

    from warpvol.explorer.app import build, data_url

    rgb = (np.arange(5 * 7 * 3) % 256).astype(np.uint8).reshape(5, 7, 3)
    url = data_url(rgb)
    assert url.startswith("data:image/png;base64,")
    import base64

    back = np.asarray(PILImage.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))
    np.testing.assert_array_equal(back, rgb)  # lossless: the PNG's pixels are the frame's
    assert data_url(rgb, draft=True).startswith("data:image/jpeg;base64,")
    page = build(vol, size=N)
    try:
        w = page.widgets
        buf = io.BytesIO()
        np.save(buf, np.ones((5, 6, 7)))
        w["upload"].param.update(filename="box.npy", value=buf.getvalue())
        assert "loaded the upload box.npy" in w["message"].object
        assert all(c.vol.shape == (5, 6, 7) for c in page.controllers)
        w["upload"].param.update(filename="broken.npy", value=b"not numpy")
        msg = w["message"].object
        assert "could not load the upload broken.npy" in msg and "not a readable .npy" in msg
        assert "warpvol-upload-" not in msg
        assert page.controllers[0].vol.shape == (5, 6, 7)  # the shown volume stays
    finally:
        for c in page.controllers:
            c.close()


def test_tf_editor_reuses_its_tf(vol):
    ed = TFEditor(vol, "grayscale")
    tf = ed.transfer_function()
    assert ed.transfer_function() is tf  # a drag's requests share one TF (and its caches)
    ed.set_points([0.2, 0.9], [0.1, 0.7])
    assert ed.transfer_function() is not tf


def test_background_score_gives_way_to_a_requested_frame(ctrl, tf):
    # a frame request (``_busy``) stops the reference between tiles: no RMSE, no reference kept
    frame = ctrl.render(Request("slicing2d", tf, size=N))
    ctrl._busy = True
    assert ctrl.score_in_background(frame) is None and frame.rmse is None
    assert ctrl._ref_cache == {}
    ctrl._busy = False
    expect = ctrl.score(ctrl.render(Request("slicing2d", tf, size=N)))
    assert ctrl.score_in_background(frame) == expect > 0.0  # the same job, undisturbed: the same RMSE
