"""The rendering methods: the registry (:mod:`.registry`), shared launch helpers and one module per method.

The package is called ``renderers``, not ``methods``: ``wv.methods()`` is the public function that
lists the method names, and a subpackage of that name would shadow it (or be shadowed by it in
``import warpvol.methods.raycast as rc``).
"""

from .registry import (SHARED_OPTIONS, SWEEP_PSEUDO_KNOBS, MethodSpec, Option, get, names, register_method,
                       registered, specs, unregister_method)

__all__ = ["MethodSpec", "Option", "register_method", "unregister_method", "get", "names", "specs", "registered",
           "SHARED_OPTIONS", "SWEEP_PSEUDO_KNOBS"]
