"""The ray caster's pre-integration table: its node scalars, its Warp-built entries and their cache.

Nodes (:func:`preint_nodes`): a uniform grid of ``size`` nodes over the table's domain plus every TF
control scalar inside it, and each TF piece narrower than ``PIECE_PARTS`` uniform cells cut into
``PIECE_PARTS`` equal parts (``reference.preintegration.table_nodes``, rounded to float32). A table
over uniform nodes only has TF kinks (and narrow spikes) inside its cells, where the bilinear lookup
cuts their corners; that error does not shrink with the step (it is a property of the table), so
it was a floor under the image error. With the control scalars as nodes the table is smooth inside
every cell. At most ``MAX_EXTRA_NODES`` nodes are added: a TF
with more pieces keeps only its control scalars, one with more than that many control scalars the
uniform grid alone. Memory ``16 n^2`` bytes for ``n <= size + MAX_EXTRA_NODES`` nodes.
"""

from __future__ import annotations

import numpy as np

from .. import _device, _parallel

classification = _device.lazy_module(__package__.rpartition(".")[0] + ".kernels.classification")  # where a table is built


def preint_nodes(tf, lo, hi, size):
    """Increasing float32 node scalars: ``size`` uniform over ``[lo, hi]`` plus the TF's kinks.

    Parameters
    ----------
    tf : TransferFunction
        The transfer function (its control scalars strictly inside ``(lo, hi)`` become nodes).
    lo, hi : float
        The table's domain, ``lo < hi``.
    size : int
        Uniform nodes, >= 2.

    Returns
    -------
    ndarray, float32
        The nodes, first ``lo`` and last ``hi``, strictly increasing.
    """
    # The reference's float64 nodes (one definition for both; imported here, off the render path's
    # start-up), rounded to the kernels' float32
    from ..reference.preintegration import table_nodes

    return np.unique(table_nodes(tf, (lo, hi), size).astype(np.float32))


def preint_params(wp, vol, tf, step, size, device, threads):
    """``PreintParams`` for segments of length ``step`` (table built by a Warp kernel, cached).

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    vol : Volume
        The volume. Its scalar range and the TF's set the table's domain
        (``reference.preintegration.preintegration_domain``).
    tf : TransferFunction
        The transfer function.
    step : float
        The segment length in world units.
    size : int
        Uniform nodes per axis; the table has ``n >= size`` nodes (:func:`preint_nodes`).
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    threads : int
        CPU threads launching the building kernel.

    Returns
    -------
    PreintParams
    """
    from ..reference.preintegration import preintegration_domain  # the reference's table domain
    from .scene_params import _PREINT_CACHE, _cache_get, tf_params

    lo, hi = preintegration_domain(vol, tf)

    def build():
        nodes = preint_nodes(tf, lo, hi, size)
        n = len(nodes)
        buckets = size - 1
        starts = (lo + (hi - lo) * (np.arange(buckets) / buckets)).astype(np.float32)
        first = np.clip(np.searchsorted(nodes, starts, side="right") - 1, 0, n - 2).astype(np.int32)
        table = wp.zeros((n, n), dtype=wp.vec4, device=device)
        nodes_wp = wp.array(nodes, dtype=float, device=device)
        tfp = tf_params(wp, tf, device)
        _parallel.launch_tiles(
            wp, classification.preintegration_kernel, (n, n),
            lambda off: [tfp, nodes_wp, float(step), off, table],
            device=device, threads=threads, tile=max(1, n // (4 * max(threads, 1))))
        inv_width = (1.0 / np.diff(nodes.astype(np.float64))).astype(np.float32)
        return {"table": table, "nodes": nodes_wp, "first": wp.array(first, dtype=int, device=device),
                "inv_width": wp.array(np.append(inv_width, 0.0).astype(np.float32), dtype=float, device=device),
                "buckets": buckets, "size": n}

    arrays = _cache_get(_PREINT_CACHE, (tf.key, float(step), lo, hi, size, device), build)
    p = classification.PreintParams()
    p.table = arrays["table"]
    p.nodes = arrays["nodes"]
    p.inv_width = arrays["inv_width"]
    p.bucket_first = arrays["first"]
    p.lo = lo
    p.hi = hi
    p.inv_bucket_width = arrays["buckets"] / (hi - lo)
    p.buckets = arrays["buckets"]
    p.size = arrays["size"]
    p.step = float(step)
    return p


def dummy_preint_params(wp, device):
    """A 2 x 2 zero ``PreintParams`` for kernels launched without pre-integration.

    Parameters
    ----------
    wp : module
        The ``warp`` module (imported by the caller).
    device : str
        The Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
    """
    p = classification.PreintParams()
    p.table = wp.zeros((2, 2), dtype=wp.vec4, device=device)
    p.nodes = wp.array(np.array([0.0, 1.0], np.float32), dtype=float, device=device)
    p.inv_width = wp.array(np.array([1.0, 0.0], np.float32), dtype=float, device=device)
    p.bucket_first = wp.zeros(1, dtype=int, device=device)
    p.lo = 0.0
    p.hi = 1.0
    p.inv_bucket_width = 1.0
    p.buckets = 1
    p.size = 2
    p.step = 1.0
    return p
