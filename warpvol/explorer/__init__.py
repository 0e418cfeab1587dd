"""``warpvol explore``: a live teaching page that contrasts the methods, with time and error on every frame.

The page (panel, one session per browser tab) renders the volume with any registered method as
the controls move: orbit by dragging the image and zoom with the wheel, or with the sliders
(reduced size while dragging, full size on release),
method, model and the chosen method's own options (read from its ``MethodSpec``), a transfer
function editor over the histogram, and on every frame its seconds, samples and RMSE against a
converged reference computed in the background (:mod:`warpvol.explorer.controller`).

Modules: :mod:`~warpvol.explorer.controller` (requests, frames, reference; no panel),
:mod:`~warpvol.explorer.tfedit` (the TF editor's model; no panel), :mod:`~warpvol.explorer.app`
(the page), :mod:`~warpvol.explorer.orbitview` (the image that reports drags and the wheel),
:mod:`~warpvol.explorer.server` (the command's server) and :mod:`~warpvol.explorer.timing` (latency
and drag frame rate without a browser).
"""

from __future__ import annotations

__all__ = ["explore"]


def explore(vol, tf=None, **kwargs):
    """The explorer page for ``vol``, to show in a Jupyter cell (or ``.servable()`` / ``pn.serve``).

    Parameters
    ----------
    vol : Volume
        The volume shown.
    tf : TransferFunction, optional
        The starting transfer function (default the ``grayscale`` preset over the data range); its
        opacity points become the editor's points.
    **kwargs
        Passed to :func:`warpvol.explorer.app.build` (``view_up``, ``size``, ``method``).

    Returns
    -------
    panel.viewable.Viewable
        The page; as the last expression of a cell it displays there (run ``pn.extension()`` first).
    """
    from .app import build

    return build(vol, tf=tf, **kwargs)
