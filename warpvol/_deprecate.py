"""Deprecated spellings that keep working for one release, with a ``DeprecationWarning``.

``keyword_only`` is the one helper the public functions use: it maps options passed positionally
(the old signatures) and renamed keywords (``iso_value`` -> ``level``, ``tol`` -> ``tolerance``) onto
the new keyword-only names, warns, and calls the function. The new signature is the one that
``help()`` and ``inspect.signature`` show. ``rename`` does the same for an options dict.

Warnings point at the first caller outside the package, however deep inside it the old name is met
(for an old import path, :mod:`warpvol._compat`, the line that imports it).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import sys
import warnings

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__)) + os.sep
_IMPORTLIB_DIR = os.path.dirname(os.path.abspath(importlib.__file__)) + os.sep


def _passed_over(frame):
    """Frames a warning looks past: warpvol's own and the import system's (an old import path)."""
    name = frame.f_code.co_filename
    return name.startswith("<frozen importlib") or os.path.abspath(name).startswith((_PACKAGE_DIR, _IMPORTLIB_DIR))


def _uncounted(frame):
    """The import system's bootstrap frames, which ``warnings.warn`` skips when it counts ``stacklevel``."""
    name = frame.f_code.co_filename
    return "importlib" in name and "_bootstrap" in name


def warn(message, old="spelling"):
    """Issue a ``DeprecationWarning`` attributed to the first frame outside ``warpvol`` (and outside
    the import system, for an old import path).

    Parameters
    ----------
    message : str
        What is deprecated and what to use instead.
    old : str, optional
        What kind of thing is old, for the suffix "(the old ... will be removed in the next
        release)" (default ``"spelling"``).
    """
    level, frame = 1, sys._getframe(0)
    while frame is not None and _passed_over(frame):
        frame = frame.f_back
        while frame is not None and _uncounted(frame):
            frame = frame.f_back
        level += 1
    warnings.warn(f"{message} (the old {old} will be removed in the next release)", DeprecationWarning,
                  stacklevel=level)


def rename(options, renamed, where):
    """Return a copy of the dict ``options`` with deprecated keys replaced by their new names.

    ``TypeError`` when both the old and the new name are given.

    Parameters
    ----------
    options : dict
        Keyword options as the caller passed them.
    renamed : dict
        ``{old: new}`` names; each old one found warns.
    where : str
        The function named in the warning and the error, e.g. ``"render(method='raycast')"``.
    """
    out = dict(options)
    for old, new in renamed.items():
        if old in out:
            if new in out:
                raise TypeError(f"{where} got both {new}= and its deprecated alias {old}=; pass only {new}=")
            warn(f"{where}: {old}= is deprecated, use {new}=")
            out[new] = out.pop(old)
    return out


def keyword_only(positional=(), renamed=None):
    """Decorator: the options of the wrapped function are keyword-only; old calls still work.

    Parameters
    ----------
    positional : sequence of str
        The (new) names of the options that the old signature took positionally, in order, after
        the data arguments; extra positional arguments are passed as these keywords, with a warning.
    renamed : dict, optional
        ``{old: new}`` keyword names.
    """
    positional = tuple(positional)
    renamed = dict(renamed or {})

    def deco(fn):
        params = inspect.signature(fn).parameters.values()
        n_data = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params)
        name = fn.__qualname__

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            if renamed:
                kwargs = rename(kwargs, renamed, f"{name}()")
            if len(args) > n_data:
                if len(args) > n_data + len(positional):
                    raise TypeError(f"{name}() takes {n_data} positional arguments but {len(args)} were given; "
                                    "pass the options by keyword")
                names = positional[:len(args) - n_data]
                for key, value in zip(names, args[n_data:]):
                    if key in kwargs:
                        raise TypeError(f"{name}() got multiple values for argument {key!r}")
                    kwargs[key] = value
                warn(f"{name}(): passing {', '.join(names)} positionally is deprecated; pass "
                     + ", ".join(f"{k}=..." for k in names))
                args = args[:n_data]
            return fn(*args, **kwargs)

        return wrapper

    return deco
