"""The explorer's render controller: the page's requests rendered off the event loop, with readouts.

Nothing here imports panel: the page (:mod:`warpvol.explorer.app`) turns controls into a
:class:`Request` and shows the :class:`Frame` that comes back, so the unit tests drive the
controller without a browser.

Frames
------
:meth:`Controller.submit` hands a request to one worker thread. The worker keeps only the latest
request: a request that arrives while another waits replaces it, and one that arrives while a
render runs makes that render's frame stale, so it is dropped (a Warp launch in flight cannot be
interrupted; its result is discarded, and the newest request starts next). The page therefore
never shows a frame older than the last control change. One exception keeps a drag moving: a
draft frame (``Request.draft``, rendered while the pointer drags) superseded only by later draft
requests is still shown, as long as it is newer than the frame on the page
(:meth:`Controller.showable`); otherwise a drag whose events come faster than the renders would
show nothing until it stops.

Readouts
--------
Every frame carries its ``seconds`` and ``samples`` (``img.info``) and its RMSE against a
converged reference of the same view. The reference is ``method="raycast"`` with a quarter of
the default step (half the smallest spacing), no early termination, post-classification and
trilinear interpolation, with the scene options of the frame (model, ``level``, ``shading``,
``attenuation``, ``gamma``). It is rendered by a second, background worker at a lower resolution
(``reference_size``, default 96 pixels), and the frame's method is rendered again at that size with
its own options, so the RMSE compares two images of the same camera and size:

.. math:: \\mathrm{RMSE} = \\sqrt{\\tfrac{1}{4HW}\\sum_{p,c} (I_{p,c} - R_{p,c})^2}

over the premultiplied RGBA (:func:`warpvol.analysis.metrics.rmse`). The RMSE is ``None``
("pending") until that job is done. The background worker waits while frames are requested
(dragging), and a frame request stops a reference job in progress between two of its tiles
(:func:`warpvol._parallel.abort_when`, :meth:`Controller.score_in_background`; a ray-cast tile is a
band of about 1/8 of the image per thread), so a new frame shares the cores with a reference for
at most one tile. The stopped job is dropped: the new frame brings its own.
"""

from __future__ import annotations

import ast
import threading
import time
import traceback

import numpy as np

__all__ = ["Field", "Request", "Frame", "Controller", "option_fields", "parse_literal", "reference_options",
           "overlay", "work_map", "WORK_MAP_METHODS"]

#: Options the page never shows: machine settings, objects that need Python, debugging output.
HIDDEN_OPTIONS = ("threads", "device", "geometry", "requires_grad", "trace")

#: Methods whose ``trace=True`` adds ``img.info["samples_per_pixel"]``, the early-termination work map
#: (the page asks for it; splatting's trace lists every splat instead, too much for every frame).
WORK_MAP_METHODS = ("raycast", "slicing2d", "slicing3d")

#: Scene options the converged reference shares with the frame (the rest are quality knobs).
SCENE_OPTIONS = ("level", "shading", "attenuation", "gamma", "light_direction", "ambient", "color_space")


class Field:
    """One control of the options panel, derived from a method's :class:`~warpvol.Option`.

    Parameters
    ----------
    name : str
        The option name.
    kind : {"choice", "bool", "number", "shading", "literal"}
        ``choice``: a select of ``choices``; ``bool``: a checkbox; ``number``: a bounded number
        (``range``, ``integer``); ``shading``: a checkbox for ``None`` / ``wv.Phong()``;
        ``literal``: a text box read by :func:`parse_literal` (``None``, numbers, strings, tuples).
    default : object
        The option's default.
    choices : tuple, optional
        The allowed values (``choice``), the default first when it is not one of them.
    range : (low, high), optional
        Bounds of a ``number``.
    integer : bool
        Whether a ``number`` is an integer.
    doc : str
        The option's one-line doc (the control's tooltip).
    """

    __slots__ = ("name", "kind", "default", "choices", "range", "integer", "doc")

    def __init__(self, name, kind, default, *, choices=None, range=None, integer=False, doc=""):
        self.name, self.kind, self.default = name, kind, default
        self.choices, self.range, self.integer, self.doc = choices, range, integer, doc

    def __repr__(self):
        return f"Field({self.name!r}, {self.kind!r}, default={self.default!r})"


def option_fields(method):
    """The controls of ``method``'s options, read from its :class:`~warpvol.MethodSpec`.

    Parameters
    ----------
    method : str
        A registered method name (``warpvol.renderers.registry.names()``).

    Returns
    -------
    list of Field
        One per option of the spec, in the spec's order, without :data:`HIDDEN_OPTIONS`.

    Raises
    ------
    ValueError
        ``method`` is not registered (the registry's message lists the valid names).
    """
    from ..renderers import registry

    spec = registry.get(method)
    fields = []
    for name, opt in spec.options.items():
        if name in HIDDEN_OPTIONS:
            continue
        d = opt.default
        if name == "shading":
            fields.append(Field(name, "shading", d, doc=opt.doc))
        elif opt.choices is not None:
            choices = tuple(opt.choices) if d in opt.choices else (d,) + tuple(opt.choices)
            fields.append(Field(name, "choice", d, choices=choices, doc=opt.doc))
        elif isinstance(d, bool):
            fields.append(Field(name, "bool", d, doc=opt.doc))
        elif opt.range is not None and isinstance(d, (int, float)):
            fields.append(Field(name, "number", d, range=opt.range, integer=isinstance(d, int), doc=opt.doc))
        else:
            fields.append(Field(name, "literal", d, doc=opt.doc))
    return fields


def parse_literal(name, text):
    """A literal text box's value: ``None`` (empty or ``None``), a Python literal, else the string.

    Parameters
    ----------
    name : str
        The option name, for the error message.
    text : str
        What the user typed: ``0.5``, ``None``, ``auto``, ``[((0, 0, 0), (1, 0, 0))]`` ...

    Returns
    -------
    object
        The value passed to ``wv.render`` (which validates it).
    """
    if not isinstance(text, str):
        raise TypeError(f"{name} must be typed as text, got {type(text).__name__}")
    text = text.strip()
    if text in ("", "None", "none"):
        return None
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        if text.replace("_", "").isalnum():
            return text  # a bare word: a mode name such as auto
        raise ValueError(f"{name}: cannot read {text!r}; type None, a number, a word or a Python literal") from None


class Request:
    """What one frame shows: the view, the method and its options, the transfer function.

    Parameters
    ----------
    method : str
        The method name.
    tf : TransferFunction
        The transfer function.
    model : str, optional
        The optical model (default the method's first).
    options : dict, optional
        Further method options, as ``wv.render`` takes them (default none).
    azimuth, elevation, zoom : float
        The orbit (``Camera.orbit``): degrees, degrees, > 0.
    size : int
        Image width and height in pixels.
    draft : bool
        A frame while dragging: no reference job (the page renders it at the drag size).
    """

    def __init__(self, method, tf, *, model=None, options=None, azimuth=30.0, elevation=20.0, zoom=1.0,
                 size=256, draft=False):
        self.method, self.tf, self.model = method, tf, model
        self.options = dict(options or {})
        self.azimuth, self.elevation, self.zoom = float(azimuth), float(elevation), float(zoom)
        self.size, self.draft = int(size), bool(draft)

    def view(self):
        """``(azimuth, elevation, zoom)``."""
        return (self.azimuth, self.elevation, self.zoom)


class Frame:
    """A rendered frame, or the error that stopped it.

    Parameters
    ----------
    ticket : int
        The request's number (:meth:`Controller.submit`).
    request : Request
        What was asked.
    image : Image, optional
        The render (``None`` after an error).
    error : str, optional
        ``"TypeName: message"`` of the exception that stopped the render.
    """

    def __init__(self, ticket, request, image=None, error=None):
        self.ticket, self.request, self.image, self.error = ticket, request, image, error
        self.rmse = None  # filled by the reference worker; None: pending
        self.done = time.perf_counter()

    @property
    def seconds(self):
        """The render's own ``img.info['seconds']`` (None after an error)."""
        return None if self.image is None else self.image.info.get("seconds")

    @property
    def samples(self):
        """``img.info['samples']`` (None where the method does not count them)."""
        return None if self.image is None else self.image.info.get("samples")

    def rgb(self, background=(0.0, 0.0, 0.0)):
        """The image over ``background`` as uint8, shape (H, W, 3).

        Parameters
        ----------
        background : sequence of 3 float, optional
            RGB in [0, 1] behind the image (default black).
        """
        return self.image.to_uint8(background=background)[..., :3]

    def readouts(self):
        """The page's numbers: method, model, seconds, samples, rmse (None: pending), error."""
        return {"method": self.request.method, "model": self.image.info.get("model") if self.image else None,
                "seconds": self.seconds, "samples": self.samples, "rmse": self.rmse,
                "size": self.request.size, "draft": self.request.draft, "error": self.error}


def overlay(info):
    """The teaching overlay of a frame from its ``img.info``: a line of text and an optional picture.

    Parameters
    ----------
    info : dict
        The render's ``img.info``.

    Returns
    -------
    text : str
        The slice stack in use (``slicing2d``: the stack switches where the view direction crosses 45°
        between two axes), the principal axis (``shearwarp``, ``splatting``), the slice count, or ``""``.
    picture : ndarray, shape (h, w, 3), uint8, or None
        Shear-warp's intermediate image (``info["intermediate"]``, over black), splatting's
        pre-integrated footprint table (``info["footprint_table"]``, scaled to its maximum), or the
        work map of a render with ``trace=True`` (``info["samples_per_pixel"]``, :func:`work_map`).
    """
    parts = []
    if "stack" in info:
        parts.append(f"slice stack in use: {info['stack']} (it switches at 45 degrees between two axes)")
    if "principal_axis_name" in info:
        parts.append(f"principal axis: {info['principal_axis_name']}")
    if "slices" in info:
        parts.append(f"{info['slices']} slices")
    picture = None
    inter = info.get("intermediate")
    if isinstance(inter, np.ndarray) and inter.ndim == 3:
        parts.append(f"shear-warp intermediate image {inter.shape[1]}x{inter.shape[0]} (below), warped to the view")
        picture = (np.clip(np.nan_to_num(inter[..., :3]), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    table = info.get("footprint_table")
    if isinstance(table, np.ndarray) and table.ndim == 2:
        parts.append("splat footprint table (below): the kernel integrated along the ray")
        t = np.nan_to_num(table.astype(np.float64))
        t = t / t.max() if t.max() > 0 else t
        picture = np.repeat((t * 255.0 + 0.5).astype(np.uint8)[..., None], 3, axis=2)
    counts = info.get("samples_per_pixel")
    if picture is None and isinstance(counts, np.ndarray) and counts.ndim == 2:
        bound = info.get("early_termination_alpha_bound")
        stop = "off" if bound is None else f"at alpha >= {1.0 - bound:.3g}"
        parts.append(f"work map (below): samples per pixel, 0 (black) to {int(counts.max())} (yellow); "
                     f"early termination {stop}")
        picture = work_map(counts)
    return "; ".join(parts), picture


def work_map(counts):
    """The per-pixel work map: sample counts over the ``inferno`` colormap, 0 black, the maximum yellow.

    Parameters
    ----------
    counts : ndarray, shape (H, W), int
        Samples per pixel (``img.info["samples_per_pixel"]``).

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
    """
    import matplotlib

    c = np.asarray(counts, dtype=np.float64)
    top = float(c.max()) if c.size else 0.0
    t = c / top if top > 0 else np.zeros_like(c)
    cmap = matplotlib.colormaps["inferno"]
    lut = (np.asarray(cmap(np.arange(cmap.N) / (cmap.N - 1.0)))[:, :3] * 255.0 + 0.5).astype(np.uint8)
    # the colormap's own bin of t (matplotlib: floor(t N), clipped), through a table: fast per frame
    return lut[np.minimum((t * cmap.N).astype(np.int64), cmap.N - 1)]


def default_step(vol):
    """Half the smallest voxel spacing: the ray caster's default step.

    Parameters
    ----------
    vol : Volume
        The volume.
    """
    return 0.5 * float(np.min(vol.spacing))


def reference_options(vol, model, options):
    """The converged reference's options for a frame rendered with ``model`` and ``options``.

    Parameters
    ----------
    vol : Volume
        The volume (its spacing sets the step).
    model : str
        The frame's optical model.
    options : dict
        The frame's options; only :data:`SCENE_OPTIONS` carry over.

    Returns
    -------
    dict
        ``raycast`` options: a quarter of the default step, no early termination, the scene options.
    """
    opts = {"model": model, "step": default_step(vol) / 4.0, "early_termination": None}
    opts.update({k: v for k, v in options.items() if k in SCENE_OPTIONS and v is not None})
    return opts


class _Slot:
    """A one-place mailbox: ``put`` replaces what waits, ``take`` blocks until something is there."""

    def __init__(self):
        self._cond = threading.Condition()
        self._item = None
        self.closed = False

    def put(self, item):
        with self._cond:
            self._item = item
            self._cond.notify_all()

    def take(self, ready=lambda: True):
        with self._cond:
            while not self.closed and (self._item is None or not ready()):
                self._cond.wait(0.05)
            item, self._item = self._item, None
            return None if self.closed else item

    def close(self):
        with self._cond:
            self.closed = True
            self._cond.notify_all()


class Controller:
    """Renders the page's requests on a worker thread; scores full-size frames in the background.

    Parameters
    ----------
    vol : Volume
        The volume shown.
    view_up : sequence of 3 float, optional
        The camera's up vector (default the orbit's own).
    on_frame : callable, optional
        ``on_frame(frame)`` for each frame that is still current when it is done (an error too).
    on_rmse : callable, optional
        ``on_rmse(frame)`` when a frame's RMSE is known.
    reference_size : int, optional
        Width and height of the reference and the re-render it is compared with (default 96).
    threads : int, optional
        CPU threads of each render (default every core).

    Notes
    -----
    Call :meth:`close` to stop the workers (the page does when its session ends).
    """

    def __init__(self, vol, *, view_up=None, on_frame=None, on_rmse=None, reference_size=96, threads=None):
        self.vol, self.view_up = vol, view_up
        self.on_frame, self.on_rmse = on_frame, on_rmse
        self.reference_size, self.threads = int(reference_size), threads
        self.history = []  # (method, seconds, rmse) of scored full-size frames, for the scatter
        self._ticket = 0
        self._shown = 0  # the newest ticket handed to on_frame
        self._latest_draft = False  # whether the newest request is a draft (a drag in progress)
        self._lock = threading.Lock()
        self._busy = False  # a frame is waiting or rendering: the reference worker waits
        self._frames, self._refs = _Slot(), _Slot()
        self._ref_cache = {}
        self._workers = [threading.Thread(target=self._frame_loop, daemon=True, name="warpvol-explore-frames"),
                         threading.Thread(target=self._ref_loop, daemon=True, name="warpvol-explore-reference")]
        for w in self._workers:
            w.start()

    # --- synchronous parts (also the unit tests' entry points) -----------------------------------------
    def camera(self, request, size=None):
        """The request's orbit camera at ``size`` pixels.

        Parameters
        ----------
        request : Request
            The view (azimuth, elevation, zoom).
        size : int, optional
            Width and height (default the request's).
        """
        from ..scene.camera import Camera

        kw = {} if self.view_up is None else {"view_up": self.view_up}
        n = request.size if size is None else int(size)
        return Camera.orbit(self.vol, azimuth=request.azimuth, elevation=request.elevation, zoom=request.zoom,
                            width=n, height=n, **kw)

    def options(self, request):
        """The ``wv.render`` keywords of ``request``: model, options, threads, and a level for isosurface.

        Parameters
        ----------
        request : Request
            The request; a method with a ``level`` option rendering ``model="isosurface"`` without one
            gets the middle of the data range.
        """
        opts = dict(request.options)
        if request.model is not None:
            opts["model"] = request.model
        from ..renderers import registry

        if (opts.get("model") == "isosurface" and opts.get("level") is None
                and "level" in registry.get(request.method).options):
            lo, hi = self.vol.scalar_range
            opts["level"] = 0.5 * (lo + hi)
        if self.threads is not None:
            opts["threads"] = self.threads
        return opts

    def render(self, request, ticket=0):
        """Render ``request`` now, on this thread.

        Parameters
        ----------
        request : Request
            What to render.
        ticket : int, optional
            The number the frame carries (default 0).

        Returns
        -------
        Frame
            With the image, or with ``error`` set (``ValueError`` / ``TypeError`` from validation,
            or any failure inside the render) and no image.
        """
        from ..rendering import render

        try:
            img = render(self.vol, request.tf, self.camera(request), method=request.method, **self.options(request))
            return Frame(ticket, request, image=img)
        except Exception as exc:  # noqa: BLE001 - shown on the page, the server keeps running
            return Frame(ticket, request, error=f"{type(exc).__name__}: {exc}")

    def score(self, frame, give_up=None):
        """The RMSE of ``frame``'s method against the converged reference, both at ``reference_size``.

        Parameters
        ----------
        frame : Frame
            A frame with an image.
        give_up : callable, optional
            Called between the reference render and the re-render of the frame's method; when it
            returns True the job stops there (the background worker's pause; default never).

        Returns
        -------
        float or None
            The RMSE over the premultiplied RGBA (also stored in ``frame.rmse``); None when given up.
        """
        from ..analysis.metrics import rmse
        from ..rendering import render

        req = frame.request
        cam = self.camera(req, self.reference_size)
        opts = self.options(req)
        model = frame.image.info.get("model", opts.get("model"))
        ref_opts = reference_options(self.vol, model, opts)
        if self.threads is not None:
            ref_opts["threads"] = self.threads
        key = (id(self.vol), req.tf.key, req.view(), self.reference_size, repr(sorted(ref_opts.items())))
        ref = self._ref_cache.get(key)
        if ref is None:
            ref = render(self.vol, req.tf, cam, method="raycast", **ref_opts)
            self._ref_cache.clear()  # one view at a time: the cache holds the latest reference
            self._ref_cache[key] = ref
        if give_up is not None and give_up():
            return None
        small = render(self.vol, req.tf, cam, method=req.method, **opts)
        frame.rmse = rmse(small, ref)
        return frame.rmse

    # --- asynchronous parts -------------------------------------------------------------------------------
    def submit(self, request):
        """Queue ``request`` for the frame worker, replacing any request still waiting.

        Parameters
        ----------
        request : Request
            What to render.

        Returns
        -------
        int
            The request's ticket; frames of older tickets are dropped.
        """
        with self._lock:
            self._ticket += 1
            ticket = self._ticket
            self._busy = True
            self._latest_draft = request.draft
        self._frames.put((ticket, request))
        return ticket

    def showable(self, frame):
        """Whether ``frame`` may still go on the page.

        Parameters
        ----------
        frame : Frame
            A finished frame.

        Returns
        -------
        bool
            True for the newest request's frame, and for a draft frame no older than the last one
            handed to ``on_frame`` while the newest request is a draft too (a drag in progress keeps
            moving; the page asks again when its event loop gets to the frame).
        """
        if frame.ticket == self._ticket:
            return True
        return frame.request.draft and self._latest_draft and frame.ticket >= self._shown

    @property
    def latest(self):
        """The ticket of the newest request."""
        return self._ticket

    def set_volume(self, vol):
        """Show ``vol`` from now on (frames of the old volume still in flight are dropped).

        Parameters
        ----------
        vol : Volume
            The new volume.
        """
        with self._lock:
            self._ticket += 1
            self._latest_draft = False  # a draft of the old volume is not shown
            self.vol = vol
            self._ref_cache.clear()
            self.history.clear()

    def close(self):
        """Stop both workers (a render in flight finishes first)."""
        self._frames.close()
        self._refs.close()

    def _frame_loop(self):
        while True:
            item = self._frames.take()
            if item is None:
                return
            ticket, request = item
            frame = self.render(request, ticket)
            with self._lock:
                current = ticket == self._ticket
                if current:
                    self._busy = False
                show = self.showable(frame)
                if show:
                    self._shown = ticket
            if not show:
                continue  # stale: a newer request is waiting (or rendering next)
            self._call(self.on_frame, frame)
            if not current:
                continue  # a draft shown during a drag: no reference job
            if frame.image is not None and not request.draft:
                self._refs.put(frame)

    def _ref_loop(self):
        while True:
            frame = self._refs.take(ready=lambda: not self._busy)
            if frame is None:
                return
            if frame.ticket != self._ticket:
                continue  # superseded before it started
            try:
                if self.score_in_background(frame) is None:
                    continue  # a newer request came while the reference rendered
            except Exception as exc:  # noqa: BLE001 - a reference that fails leaves the RMSE unknown
                frame.error = f"reference failed: {type(exc).__name__}: {exc}"
                continue
            self.history.append((frame.request.method, frame.seconds, frame.rmse))
            if frame.ticket == self._ticket:
                self._call(self.on_rmse, frame)

    def score_in_background(self, frame):
        """:meth:`score` as the background worker runs it: it gives way to the page's frames.

        A frame requested while the reference or the re-render runs stops them between two tiles
        (:func:`warpvol._parallel.abort_when`), so the new frame never shares the cores with a
        reference; between the two renders the worker waits while frames are requested.

        Parameters
        ----------
        frame : Frame
            A frame with an image.

        Returns
        -------
        float or None
            The RMSE, or None when a frame request stopped the job (it is dropped: the newer
            frame brings its own job).
        """
        from .. import _parallel

        try:
            with _parallel.abort_when(lambda: self._busy):
                return self.score(frame, give_up=lambda: self._pause(frame))
        except _parallel.Superseded:
            return None

    def _pause(self, frame):
        """The reference worker's pause: wait while frames are requested; True if ``frame`` is superseded."""
        while self._busy and not self._refs.closed:
            time.sleep(0.01)
        return frame.ticket != self._ticket or self._refs.closed

    @staticmethod
    def _call(callback, frame):
        if callback is None:
            return
        try:
            callback(frame)
        except Exception:  # noqa: BLE001 - a failing page callback must not kill the worker
            traceback.print_exc()
