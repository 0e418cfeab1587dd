"""Argument checks shared by the scene objects and the method launchers; plain values for reports.

Every check raises ``TypeError`` (wrong kind of thing) or ``ValueError`` (right kind, wrong value)
and names the argument and what is allowed, so a script never reaches a crash inside Warp.
:func:`plain` and :func:`jsonable` turn option values and results into plain Python for
``img.info`` and the JSON files of the studies.
"""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np


def real_number(name, value, *, low=None, high=None, low_open=False, high_open=False):
    """Return ``value`` as a finite float, checking an optional interval.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The value to check; bool is rejected.
    low, high : float, optional
        Interval bounds (default ``None``: unbounded on that side).
    low_open, high_open : bool, optional
        Exclude the bound itself (default ``False``: the interval is closed).

    Returns
    -------
    float
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if low is not None and (v < low or (low_open and v == low)):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {v}")
    if high is not None and (v > high or (high_open and v == high)):
        raise ValueError(f"{name} must be {'<' if high_open else '<='} {high}, got {v}")
    return v


def integer(name, value, *, low=None, high=None):
    """Return ``value`` as an int within ``[low, high]``; floats and bools are rejected.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The value to check: a Python or numpy integer.
    low, high : int, optional
        Inclusive bounds (default ``None``: unbounded on that side).
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    v = int(value)
    if low is not None and v < low:
        raise ValueError(f"{name} must be >= {low}, got {v}")
    if high is not None and v > high:
        raise ValueError(f"{name} must be <= {high}, got {v}")
    return v


def vector3(name, value, *, positive=False, nonzero=False):
    """Return ``value`` as a float64 array of shape (3,), finite, optionally > 0 or non-zero.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        Three real numbers, ``(x, y, z)``.
    positive : bool, optional
        Require every component > 0 (default ``False``).
    nonzero : bool, optional
        Reject the zero vector (default ``False``).
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of 3 real numbers, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 components (x, y, z), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {tuple(arr)}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 in every component, got {tuple(arr)}")
    if nonzero and not np.any(arr):
        raise ValueError(f"{name} must not be the zero vector")
    return arr


def choice(name, value, allowed):
    """Return ``value`` if it is one of the strings ``allowed``, else raise listing them.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The value to check; a non-string is a ``TypeError``.
    allowed : collection of str
        The valid strings (a dict's keys count).
    """
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, one of {sorted(allowed)}, got {type(value).__name__}")
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(sorted(allowed))}")
    return value


def boolean(name, value):
    """Return ``value`` if it is a bool (numpy bools included), as a Python bool.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The value to check; ints (0 / 1 included) are a ``TypeError``.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__}")
    return bool(value)


def plain(value):
    """A plain copy of an option value for a report (``img.info["options"]``, ``compare``'s numbers).

    A dataclass instance (``Phong``) becomes a dict of its fields, a numpy scalar a Python number;
    dicts, lists and tuples are copied item by item (tuples stay tuples); anything else is returned
    as it is.

    Parameters
    ----------
    value : object
        An option value, or a dict of them.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if type(value) in (list, tuple):  # a named tuple stays as it is
        return type(value)(plain(v) for v in value)
    return value


def jsonable(value):
    """``json.dumps(..., default=jsonable)``: numpy scalars and arrays as Python numbers and lists,
    anything else JSON cannot write as its ``str``.

    Parameters
    ----------
    value : object
        What ``json`` could not encode.
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)
