"""The explorer page (panel): controls, image, readouts, speed-accuracy scatter and the TF editor.

:func:`build` makes one page with its own :class:`~warpvol.explorer.controller.Controller`; the
server calls it once per browser session, so two tabs are independent. Worker threads hand frames
back through the session's document (``add_next_tick_callback``), so the widgets are only ever
changed on the event loop.

Options
-------
The controls are generated: the method select lists ``registry.names()``, the model select the
method's ``MethodSpec.models`` and the options panel one control per option of the chosen
method's spec (:func:`~warpvol.explorer.controller.option_fields`); a method without an option
has no control for it. Dragging the image orbits (half a degree of azimuth and elevation per pixel,
:mod:`~warpvol.explorer.orbitview`) and the wheel zooms (a factor 1.1 per notch); the azimuth,
elevation and zoom sliders do the same. A drag renders at the drag size (half the full size) and
the full size when it is released. A volume is loaded from a path on the server or uploaded
(``FileInput``: written to a temporary file with the upload's suffix and read by
:func:`warpvol.load`); the loader's message appears on the page.

Panel holds each change that comes from the browser for 50 ms (``Syncable._debounce``) to merge
it with the next; the page's own controls take it at once (:func:`prompt`), since a request
replaces the one still waiting anyway: that was most of the latency beyond the render.
The page imports every registered method when it is built (once per process): a method's first
import, where Warp parses its kernels, held up its first switch by 40-90 ms.
All widget changes of one frame are sent to the browser as one message (``pn.io.hold``), and the
image goes as a PNG ``data:`` URL set on one ``<img>`` attribute, not as a re-rendered HTML pane.
"""

from __future__ import annotations

import base64
import io
import os
import tempfile
import threading
import time

import numpy as np

__all__ = ["build", "png_bytes", "data_url"]

#: One colour per method in the scatter (cycled).
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
SIZES = (128, 192, 256, 384, 512)
#: File types offered by the upload (those :func:`warpvol.load` reads from one file).
UPLOAD_SUFFIXES = (".npy", ".nrrd", ".nii", ".nii.gz", ".vti", ".vtk", ".mha", ".tif", ".tiff")
NONE = "(none)"


def png_bytes(rgb):
    """PNG file bytes of a uint8 (H, W, 3) array.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
        The pixels, row 0 at the top.
    """
    from PIL import Image as PILImage

    buf = io.BytesIO()
    PILImage.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def data_url(rgb, draft=False):
    """The ``data:`` URL of a uint8 (H, W, 3) array (the page's image source).

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
        The pixels, row 0 at the top.
    draft : bool, optional
        A frame while dragging: JPEG (quality 90, about 20 times faster to encode than the PNG and
        a quarter of its size; its artefacts only while the pointer moves). Default False: a
        lossless PNG, the pixels exactly.
    """
    if not draft:
        return "data:image/png;base64," + base64.b64encode(png_bytes(rgb)).decode("ascii")
    from PIL import Image as PILImage

    buf = io.BytesIO()
    PILImage.fromarray(np.ascontiguousarray(rgb)).save(buf, format="JPEG", quality=90)
    return "data:image/jpeg;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def prompt(*widgets):
    """Process the widgets' browser changes at once, not after panel's 50 ms merge window.

    Parameters
    ----------
    *widgets : panel.reactive.Syncable
        The widgets; returned as a tuple.
    """
    for w in widgets:
        w._debounce = 0  # panel's per-class merge window (ms), read from the instance
    return widgets


def _fmt(frame, overhead_ms=None):
    r = frame.readouts()
    rmse = "pending" if r["rmse"] is None else f"{r['rmse']:.4f}"
    if r["draft"]:
        rmse = "(dragging)"
    samples = "n/a" if r["samples"] is None else f"{int(r['samples']):,}"
    over = "" if overhead_ms is None else f" &middot; overhead <span class='wv-overhead'>{overhead_ms:.0f}</span> ms"
    az, el, zoom = frame.request.view()
    return (f"<div class='wv-ro' data-ticket='{frame.ticket}'><b class='wv-ro-method'>{r['method']}</b> / "
            f"{r['model']} &middot; {r['size']}&times;{r['size']} &middot; "
            f"<span class='wv-view'>az {az:.1f} el {el:.1f} zoom {zoom:.2f}</span> &middot; "
            f"<span class='wv-seconds'>{r['seconds']:.3f}</span> s &middot; "
            f"<span class='wv-samples'>{samples}</span> samples &middot; RMSE <span class='wv-rmse'>{rmse}</span>"
            f"{over}</div>")


def build(vol, tf=None, *, view_up=None, size=256, method="raycast", preset="grayscale"):
    """One explorer page for ``vol`` with its own controller (one per browser session).

    Parameters
    ----------
    vol : Volume
        The volume shown first (the page can load another).
    tf : TransferFunction, optional
        The starting TF; its opacity points seed the editor (default: ``preset``).
    view_up : sequence of 3 float, optional
        The camera's up vector (default the orbit's own).
    size : int, optional
        Full image size in pixels (default 256); drags render at half of it.
    method : str, optional
        The method shown first (default ``"raycast"``).
    preset : str, optional
        The editor's starting preset (default ``"grayscale"``).

    Returns
    -------
    panel.layout.Row
        The page.
    """
    import panel as pn
    from bokeh.models import ColumnDataSource, PointDrawTool
    from bokeh.plotting import figure

    from ..io import load
    from ..renderers import registry
    from .controller import WORK_MAP_METHODS, Controller, Request, option_fields, overlay, parse_literal
    from .orbitview import OrbitView
    from .tfedit import COLORMAPS, TFEditor, histogram

    from ..scene.transfer import TransferFunction

    names = registry.names()
    if method not in names:
        raise ValueError(f"unknown method {method!r}; valid: {', '.join(names)}")
    for name in names:
        # import every method's module now (once per process, about 1 s): a method's first import
        # (Warp parses its kernels) cost its first switch 40-90 ms before the request went out
        registry.get(name)
    doc = pn.state.curdoc
    editor = TFEditor(vol, preset)
    if tf is not None:
        editor.set_points(tf.points[:, 0], tf.points[:, 4])
    submitted = {}  # ticket -> submit time (for the overhead readout)
    state = {"frame": None, "frame2": None, "quiet": False, "drag0": None, "wheel": 0, "ov": None,
             "render_error": False}
    opt_fields = []  # (Field, widget) of the chosen method

    def on_loop(fn):
        # worker thread -> the session's event loop (widgets change under the document lock)
        if doc is not None and doc.session_context is not None:
            doc.add_next_tick_callback(fn)
        else:
            fn()

    # --- widgets ------------------------------------------------------------------------------------------
    w_path = pn.widgets.TextInput(name="Volume file (a path on the server)", placeholder="/path/to/volume.nrrd",
                                  css_classes=["wv-path"], width=260)
    w_load = pn.widgets.Button(name="Load", button_type="primary", css_classes=["wv-load"], width=80)
    w_upload = pn.widgets.FileInput(accept=",".join(UPLOAD_SUFFIXES), css_classes=["wv-upload"], width=340)
    w_msg = pn.pane.HTML("", css_classes=["wv-message"], width=340)
    w_method = pn.widgets.Select(name="Method", options=names, value=method, css_classes=["wv-method"], width=160)
    w_model = pn.widgets.Select(name="Model", options=list(registry.get(method).models), width=160,
                                css_classes=["wv-opt-model"])
    w_opts = pn.Column(width=340)
    w_az = pn.widgets.FloatSlider(name="Azimuth", start=-180, end=180, step=1, value=30, width=320)
    w_el = pn.widgets.FloatSlider(name="Elevation", start=-89, end=89, step=1, value=20, width=320)
    w_zoom = pn.widgets.FloatSlider(name="Zoom", start=0.5, end=4.0, step=0.05, value=1.0, width=320)
    size = int(size)
    w_size = pn.widgets.Select(name="Size", options=sorted(set(SIZES) | {size}), value=size, width=90,
                               css_classes=["wv-size"])
    w_compare = pn.widgets.Select(name="Side by side with", options=[NONE] + names, value=NONE,
                                  css_classes=["wv-compare"], width=160)
    w_preset = pn.widgets.Select(name="Preset", options=TransferFunction.presets(), value=preset, width=150)
    w_cmap = pn.widgets.Select(name="Colormap", options=["(preset's)"] + list(COLORMAPS), width=150)
    w_remove = pn.widgets.Button(name="Remove selected point", width=180)
    w_workmap = pn.widgets.Checkbox(name="work map: samples per pixel (raycast, slicing2d, slicing3d)", value=True,
                                    css_classes=["wv-workmap"], width=340)
    display = w_size.value
    w_image = OrbitView(width=display, height=display, css_classes=["wv-image"])
    w_image2 = pn.pane.PNG(None, width=display // 2, height=display // 2, visible=False, css_classes=["wv-image2"])
    w_diff = pn.pane.PNG(None, width=display // 2, height=display // 2, visible=False, css_classes=["wv-diff"])
    w_ro = pn.pane.HTML("rendering ...", css_classes=["wv-readouts"], width=display + 40)
    w_ro2 = pn.pane.HTML("", width=display + 40, visible=False)
    w_ov = pn.pane.HTML("", css_classes=["wv-overlay"], width=display + 40)
    w_ov_img = pn.pane.PNG(None, width=160, visible=False, css_classes=["wv-overlay-image"])

    # --- speed against accuracy scatter ----------------------------------------------------------------
    scatter_src = ColumnDataSource({"seconds": [], "rmse": [], "method": [], "color": []})
    sc = figure(width=340, height=220, x_axis_type="log", y_axis_type="log", title="speed against accuracy",
                x_axis_label="seconds", y_axis_label="RMSE", toolbar_location=None)
    sc.scatter("seconds", "rmse", color="color", legend_field="method", source=scatter_src, size=7)
    sc.legend.label_text_font_size = "8pt"

    # --- TF editor --------------------------------------------------------------------------------------
    edges, counts = histogram(vol)
    hist_src = ColumnDataSource({})
    pts_src = ColumnDataSource({})
    line_src = ColumnDataSource({})
    tfp = figure(width=360, height=240, title="transfer function: drag, click to add, select + Backspace",
                 x_axis_label="scalar", y_axis_label="opacity", y_range=(-0.02, 1.05), toolbar_location="above",
                 tools="tap", css_classes=["wv-tf"])
    tfp.quad(left="l", right="r", top="t", bottom=0, source=hist_src, color="#cccccc", line_color=None)
    tfp.line("s", "a", source=line_src, color="black")
    glyph = tfp.scatter("s", "a", source=pts_src, size=11, fill_color="c", line_color="black")
    draw = PointDrawTool(renderers=[glyph], add=True, drag=True)
    tfp.add_tools(draw)
    tfp.toolbar.active_tap = draw
    w_tf = pn.pane.Bokeh(tfp)

    def refresh_editor():
        e, c = histogram(ctrl.vol)
        h = np.log1p(c) / max(np.log1p(c).max(), 1e-12)
        hist_src.data = {"l": e[:-1], "r": e[1:], "t": h}
        s = [p[0] for p in editor.points]
        a = [p[1] for p in editor.points]
        rgb = editor.colors(np.array(s))
        cols = ["#%02x%02x%02x" % tuple(int(round(255 * v)) for v in row) for row in rgb]
        pts_src.data = {"s": s, "a": a, "c": cols}
        line_src.data = {"s": s, "a": a}

    # --- requests -----------------------------------------------------------------------------------------
    def read_options():
        if state.get("pending_options"):  # a method change's controls are not built yet: their defaults
            return default_options(w_method.value)
        opts = {}
        for field, widget in opt_fields:
            v = widget.value
            if field.kind == "shading":
                if v:
                    from ..scene.lighting import Phong

                    opts["shading"] = Phong()
                continue
            if field.kind == "literal":
                v = parse_literal(field.name, v)
            elif field.kind == "choice":
                v = field.choices[[str(c) for c in field.choices].index(v)]
            if v != field.default:
                opts[field.name] = v
        return opts

    def default_options(method):
        # What read_options gives for a method's fresh controls (every value its default)
        if any(f.kind == "shading" and f.default is not None for f in option_fields(method)):
            from ..scene.lighting import Phong

            return {"shading": Phong()}
        return {}

    def request(draft=False, method_name=None):
        try:
            opts = read_options()
        except (ValueError, TypeError) as exc:
            show_error(str(exc))
            return None
        full = w_size.value
        n = max(32, full // 2) if draft else full
        kw = dict(model=w_model.value, azimuth=w_az.value, elevation=w_el.value, zoom=w_zoom.value, size=n,
                  draft=draft)
        tf = editor.transfer_function()
        work = {"trace": True} if w_workmap.value else {}
        t = ctrl.submit(Request(w_method.value, tf, options=dict(opts, **work) if w_method.value in WORK_MAP_METHODS
                                else opts, **kw))
        submitted[t] = time.perf_counter()
        if w_compare.value != NONE:
            other = w_compare.value
            spec = registry.get(other)
            mine = {k: v for k, v in opts.items() if k in spec.options}
            if other in WORK_MAP_METHODS:
                mine.update(work)
            model = w_model.value if w_model.value in spec.models else spec.models[0]
            ctrl2.submit(Request(other, tf, options=mine, **dict(kw, model=model)))
        return t

    def show_error(text):
        import html

        state["render_error"] = False
        w_msg.object = f"<div class='wv-error' style='color:#b00020'>{html.escape(text)}</div>"

    def sync_models():
        models = list(registry.get(w_method.value).models)
        if w_model.value not in models:  # quietly: the caller requests the frame
            quietly(lambda: w_model.param.update(options=models, value=models[0]))
        else:
            w_model.options = models

    def rebuild_options(*_):
        state["pending_options"] = False
        sync_models()
        items, fields = [], []
        for f in option_fields(w_method.value):
            if f.kind == "shading":
                wdg = pn.widgets.Checkbox(name="shading (Blinn-Phong)", value=f.default is not None)
            elif f.kind == "choice":
                wdg = pn.widgets.Select(name=f.name, options=[str(c) for c in f.choices], value=str(f.default))
            elif f.kind == "bool":
                wdg = pn.widgets.Checkbox(name=f.name, value=bool(f.default))
            elif f.kind == "number" and not f.integer:
                lo, hi = f.range
                wdg = pn.widgets.FloatSlider(name=f.name, start=lo, end=hi, step=(hi - lo) / 100, value=f.default)
            elif f.kind == "number":
                wdg = pn.widgets.IntInput(name=f.name, start=f.range[0], end=f.range[1], value=f.default)
            else:
                wdg = pn.widgets.TextInput(name=f.name, value=repr(f.default) if not isinstance(f.default, str)
                                           else f.default)
            wdg.description = f.doc
            prompt(wdg)
            wdg.width = 300
            wdg.css_classes = [f"wv-opt-{f.name}"]
            param = "value_throttled" if isinstance(wdg, pn.widgets.FloatSlider) else "value"
            wdg.param.watch(lambda e: request(), param)
            items.append(wdg)
            fields.append((f, wdg))
        w_opts.objects = items
        opt_fields[:] = fields

    # --- frames back from the workers ----------------------------------------------------------------
    def on_frame(frame):
        # Worker thread: encode the image, hand it to the event loop, and only once it is on its way
        # build the overlay (a second, later message): the image does not wait for the teaching extras
        url = None if frame.image is None else data_url(frame.rgb(), draft=frame.request.draft)
        sent = threading.Event()

        def show():
            try:
                if not ctrl.showable(frame) or (state["frame"] is not None and frame.ticket < state["frame"].ticket):
                    return  # stale by the time the loop got to it
                with pn.io.hold(doc):  # one message for all the changes of this frame
                    if frame.error is not None:
                        show_error(frame.error)
                        state["render_error"] = True
                        return
                    if state["render_error"]:  # a good frame clears a render's error, not a load's message
                        w_msg.object = ""
                        state["render_error"] = False
                    state["frame"] = frame
                    w_image.src = url
                    over = (time.perf_counter() - submitted.pop(frame.ticket, time.perf_counter())
                            - (frame.seconds or 0.0)) * 1e3
                    for t in [t for t in submitted if t < frame.ticket]:
                        del submitted[t]  # requests dropped unseen
                    frame.overhead_ms = over
                    w_ro.object = _fmt(frame, over)
                    update_diff()
            finally:
                sent.set()
                if state.get("pending_options") is True:  # a method change's controls, once, after its image
                    state["pending_options"] = "scheduled"
                    on_loop(rebuild_options)

        on_loop(show)
        if frame.image is None or frame.request.draft:
            return  # a drag keeps the last overlay: the next frame starts sooner
        sent.wait(5.0)
        text, picture = overlay(frame.image.info)
        ov_png = None if picture is None else png_bytes(picture)

        def show_overlay():
            if state["frame"] is not frame:
                return
            with pn.io.hold(doc):
                ov = f"<div class='wv-ov' style='color:#555'>{text}</div>" if text else ""
                if ov != w_ov.object:
                    w_ov.object = ov
                if ov_png is not None and ov_png != state["ov"]:
                    w_ov_img.object = state["ov"] = ov_png
                    w_ov_img.width = min(display_size(), max(160, picture.shape[1]))
                if w_ov_img.visible != (picture is not None):
                    w_ov_img.visible = picture is not None

        on_loop(show_overlay)

    def display_size():
        return w_size.value

    def on_rmse(frame):
        def show():
            if state["frame"] is frame:
                w_ro.object = _fmt(frame, getattr(frame, "overhead_ms", None))
            method_names = list(registry.names())
            m = frame.request.method
            color = PALETTE[method_names.index(m) % len(PALETTE)] if m in method_names else "#000000"
            if frame.rmse and frame.rmse > 0 and frame.seconds:
                scatter_src.stream({"seconds": [frame.seconds], "rmse": [frame.rmse], "method": [m],
                                    "color": [color]})

        on_loop(show)

    def on_frame2(frame):
        def show():
            if frame.ticket != ctrl2.latest:
                return
            if frame.error is not None:
                w_ro2.object = f"<div class='wv-error' style='color:#b00020'>{frame.error}</div>"
                state["frame2"] = None
                return
            state["frame2"] = frame
            w_image2.object = png_bytes(frame.rgb())
            w_ro2.object = _fmt(frame)
            update_diff()

        on_loop(show)

    def update_diff():
        a, b = state["frame"], state["frame2"]
        if w_compare.value == NONE or a is None or b is None or a.image is None or b.image is None:
            return
        if a.request.view() != b.request.view() or a.image.shape != b.image.shape:
            return
        d = np.abs(a.image.rgba.astype(np.float64) - b.image.rgba.astype(np.float64))[..., :3]
        scale = 1.0 / max(float(d.max()), 1e-6)
        w_diff.object = png_bytes(np.clip(255 * d * scale, 0, 255).astype(np.uint8))
        w_diff.alt_text = f"|difference| x {scale:.3g}"

    ctrl = Controller(vol, view_up=view_up, on_frame=on_frame, on_rmse=on_rmse)
    ctrl2 = Controller(vol, view_up=view_up, on_frame=on_frame2)

    # --- events -------------------------------------------------------------------------------------------
    def on_points(attr, old, new):
        try:
            editor.set_points(new.get("s", []), new.get("a", []))
        except ValueError as exc:
            show_error(str(exc))
            return
        refresh_editor_later()
        request()

    def refresh_editor_later():
        # changing the source inside its own change callback confuses the draw tool: next tick
        if doc is not None and doc.session_context is not None:
            doc.add_next_tick_callback(refresh_line)
        else:
            refresh_line()

    def refresh_line():
        line_src.data = {"s": [p[0] for p in editor.points], "a": [p[1] for p in editor.points]}

    pts_src.on_change("data", on_points)

    def on_remove(_):
        sel = set(pts_src.selected.indices)
        if not sel:
            show_error("select a point first (click it), then remove it")
            return
        s = [x for i, x in enumerate(pts_src.data["s"]) if i not in sel]
        a = [x for i, x in enumerate(pts_src.data["a"]) if i not in sel]
        pts_src.selected.indices = []
        try:
            editor.set_points(s, a)
        except ValueError as exc:
            show_error(str(exc))
            return
        refresh_editor()
        request()

    def on_preset(e):
        editor.set_preset(e.new)
        w_cmap.value = "(preset's)"
        refresh_editor()
        request()

    def on_cmap(e):
        if e.new == "(preset's)":
            editor.source = f"preset:{w_preset.value}"
        else:
            editor.set_colormap(e.new)
        refresh_editor()
        request()

    def on_load(_):
        path = (w_path.value or "").strip()
        if not path:
            show_error("type the path of a volume file on the server")
            return
        try:
            new = load(path)
        except Exception as exc:  # noqa: BLE001 - the loader's message goes on the page
            show_error(f"could not load {path}: {type(exc).__name__}: {exc}")
            return
        use_volume(new, path)

    def on_upload(_):
        name, data = w_upload.filename, w_upload.value
        if not name or data is None:
            return
        base = path = os.path.basename(name.replace("\\", "/")) or "upload"
        try:
            with tempfile.TemporaryDirectory(prefix="warpvol-upload-") as tmp:
                path = os.path.join(tmp, base)  # the upload's own name: the loader reads its suffix
                with open(path, "wb") as fh:
                    fh.write(data)
                new = load(path)  # read into memory (warpvol.io maps no file), so the file may go
        except Exception as exc:  # noqa: BLE001 - the loader's message goes on the page
            text = str(exc).replace(path, base)  # the temporary file's path means nothing to the user
            show_error(f"could not load the upload {base}: {type(exc).__name__}: {text}")
            return
        use_volume(new, f"the upload {base}")

    def use_volume(new, where):
        nonlocal editor
        ctrl.set_volume(new)
        ctrl2.set_volume(new)
        ctrl.view_up = ctrl2.view_up = None
        editor = TFEditor(new, w_preset.value)
        w_msg.object = f"<div class='wv-ok'>loaded {where}: {new.shape[::-1]} voxels</div>"
        scatter_src.data = {"seconds": [], "rmse": [], "method": [], "color": []}
        refresh_editor()
        request()

    def on_compare(e):
        on = e.new != NONE
        w_image2.visible = w_diff.visible = w_ro2.visible = on
        state["frame2"] = None
        if on:
            request()

    def on_size(e):
        w_image.param.update(width=e.new, height=e.new)
        w_image2.width = w_image2.height = w_diff.width = w_diff.height = e.new // 2
        request()

    def on_method(_):
        # The frame first, with the method's default options; its controls are built once the image
        # is on its way (show's finally): building them first held the image up by ~0.12 s
        sync_models()
        state["pending_options"] = True
        if request() is None:
            rebuild_options()

    def on_press(e):
        if e.new:
            state["drag0"], state["moved"] = (w_az.value, w_el.value), False
        elif state["drag0"] is not None:
            state["drag0"] = None
            if state["moved"]:
                request()  # full size on release (a click without a drag changes nothing)

    def on_drag(e):
        if state["drag0"] is None:
            return
        az0, el0 = state["drag0"]
        state["moved"] = True
        dx, dy = (float(v) for v in e.new[:2])
        # half a degree per pixel: drag right turns the volume right, drag down tilts it toward the viewer
        az = (az0 - 0.5 * dx + 180.0) % 360.0 - 180.0
        el = min(max(el0 + 0.5 * dy, w_el.start), w_el.end)
        quietly(lambda: (w_az.param.update(value=round(az, 1)), w_el.param.update(value=round(el, 1))))
        request(draft=True)

    def on_wheel(e):
        notches, state["wheel"] = e.new - state["wheel"], e.new
        zoom = min(max(w_zoom.value * 1.1 ** (-notches), w_zoom.start), w_zoom.end)
        quietly(lambda: w_zoom.param.update(value=round(zoom, 3)))
        request()

    def quietly(fn):
        state["quiet"] = True
        try:
            fn()
        finally:
            state["quiet"] = False

    def on_slider(draft):
        def watcher(e):
            if not state["quiet"]:
                request(draft=draft)
        return watcher

    prompt(w_method, w_model, w_az, w_el, w_zoom, w_size, w_compare, w_preset, w_cmap, w_workmap, w_load, w_remove,
           w_upload)
    w_method.param.watch(on_method, "value")
    w_model.param.watch(lambda e: None if state["quiet"] else request(), "value")
    for w in (w_az, w_el, w_zoom):
        w.param.watch(on_slider(True), "value")
        w.param.watch(on_slider(False), "value_throttled")
    w_image.param.watch(on_press, "pressed")
    w_image.param.watch(on_drag, "drag")
    w_image.param.watch(on_wheel, "wheel")
    w_upload.param.watch(on_upload, "value")
    w_workmap.param.watch(lambda e: request(), "value")
    w_size.param.watch(on_size, "value")
    w_compare.param.watch(on_compare, "value")
    w_preset.param.watch(on_preset, "value")
    w_cmap.param.watch(on_cmap, "value")
    w_remove.on_click(on_remove)
    w_load.on_click(on_load)

    rebuild_options()
    refresh_editor()
    if doc is not None and doc.session_context is not None:
        pn.state.on_session_destroyed(lambda ctx: (ctrl.close(), ctrl2.close()))
        # the first frame once the browser shows the page: a frame handed over while the session is
        # still being set up could miss it (seen: a page that never got its first image)
        pn.state.onload(request)
    else:
        request()

    controls = pn.Column(pn.pane.Markdown("### warpvol explore"), pn.Row(w_path, w_load),
                         pn.pane.Markdown("or upload a volume file:", margin=(0, 10)), w_upload, w_msg,
                         pn.Row(w_method, w_model), pn.Row(w_compare, w_size), w_az, w_el, w_zoom, w_workmap,
                         pn.pane.Markdown("**options of the method**"), w_opts, width=360)
    view = pn.Column(w_image, w_ro, w_ov, w_ov_img, pn.Row(w_image2, w_diff), w_ro2)
    side = pn.Column(w_tf, pn.Row(w_preset, w_cmap), w_remove, pn.pane.Bokeh(sc))
    page = pn.Row(controls, view, side)
    page.controllers = (ctrl, ctrl2)  # for tests and notebooks: page.controllers[0].history
    page.widgets = {"upload": w_upload, "path": w_path, "load": w_load, "message": w_msg, "image": w_image,
                    "readouts": w_ro, "overlay": w_ov, "overlay_image": w_ov_img, "method": w_method,
                    "azimuth": w_az, "elevation": w_el, "zoom": w_zoom}
    return page
