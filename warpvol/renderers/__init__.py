"""Registry of rendering methods: ``register`` works as a call or a decorator (pyvista-style).

A method is a callable ``fn(vol, tf, cam, **options) -> Image`` that validates its own options.
"""

from __future__ import annotations

import importlib

_REGISTRY = {}
# Built-in methods, imported on first use so that importing warpvol stays cheap
_BUILTIN = {name: f"warpvol.renderers.{name}"
            for name in ("raycast", "slicing2d", "slicing3d", "shearwarp", "splatting")}


def register(name, fn=None):
    """Register ``fn`` under ``name``; without ``fn`` return a decorator."""
    if not isinstance(name, str) or not name:
        raise TypeError("method name must be a non-empty string")

    def deco(f):
        if not callable(f):
            raise TypeError(f"method {name!r} must be callable")
        _REGISTRY[name] = f
        return f

    return deco if fn is None else deco(fn)


def names():
    """Names of all registered methods (built-ins included), sorted."""
    return sorted(set(_REGISTRY) | set(_BUILTIN))


def get(name):
    """The method registered as ``name``; ``ValueError`` listing the valid names otherwise."""
    if not isinstance(name, str):
        raise TypeError(f"method must be a string, one of {names()}, got {type(name).__name__}")
    if name not in _REGISTRY and name in _BUILTIN:
        importlib.import_module(_BUILTIN[name])
    if name not in _REGISTRY:
        raise ValueError(f"unknown method {name!r}; valid: {', '.join(names())}")
    return _REGISTRY[name]
