"""The explorer's image: an ``<img>`` that reports pointer drags and wheel notches (panel ``ReactiveHTML``).

Its parameters are synced both ways with the browser: :attr:`OrbitView.src` (the frame as a
``data:`` URL, set by the page) and, set by a few lines of JavaScript on the element,
:attr:`~OrbitView.pressed` (a pointer is down on the image), :attr:`~OrbitView.drag` (the pointer's
``[dx, dy]`` in CSS pixels since it went down) and :attr:`~OrbitView.wheel` (wheel notches so far,
positive away from the user). :mod:`warpvol.explorer.app` turns them into the orbit: half a degree
of azimuth and elevation per pixel, a zoom factor ``1.1`` per notch. Imported only with panel.
"""

from __future__ import annotations

import param
from panel.reactive import ReactiveHTML

__all__ = ["OrbitView"]


class OrbitView(ReactiveHTML):
    """An image that orbits under the pointer: drag to rotate, wheel to zoom.

    Parameters
    ----------
    src : str
        The image as a ``data:image/png;base64,...`` URL.
    **params
        Panel layout parameters (``width``, ``height``, ``css_classes``).
    """

    _debounce = 0  # panel waits 50 ms for more browser changes by default: none here (see app.prompt)

    src = param.String(default="", doc="the frame as a data: URL")
    pressed = param.Boolean(default=False, doc="a pointer is down on the image")
    drag = param.List(default=[0, 0], doc="[dx, dy] CSS pixels since the pointer went down")
    wheel = param.Integer(default=0, doc="wheel notches so far (positive: away from the user, zoom out)")

    _template = ('<img id="img" src="${src}" draggable="false" alt="the rendered frame: drag to orbit, '
                 'wheel to zoom" style="width: 100%; height: 100%; cursor: grab; touch-action: none; '
                 'user-select: none; display: block"></img>')

    _scripts = {
        "render": """
state.down = null;
img.addEventListener("pointerdown", (e) => {
  state.down = [e.clientX, e.clientY];
  try { img.setPointerCapture(e.pointerId); } catch (err) { /* a synthetic event has no pointer */ }
  data.pressed = true;
  e.preventDefault();
});
img.addEventListener("pointermove", (e) => {
  if (state.down === null) return;
  data.drag = [e.clientX - state.down[0], e.clientY - state.down[1]];
});
const up = (e) => { if (state.down === null) return; state.down = null; data.pressed = false; };
img.addEventListener("pointerup", up);
img.addEventListener("pointercancel", up);
img.addEventListener("wheel", (e) => {
  e.preventDefault();
  data.wheel = data.wheel + (e.deltaY > 0 ? 1 : -1);
}, {passive: false});
""",
    }
