"""Option names shared by every method, their defaults and their checks.

A method declares which options it accepts (``OptionSet``); ``resolve`` rejects unknown names with a
``TypeError`` listing the valid ones and bad values with a ``ValueError`` / ``TypeError`` naming the
option, then returns every option with its effective value (recorded in ``img.info``).
"""

from __future__ import annotations

import numpy as np

from .. import _deprecate, _validate
from ..kernels import constants
from ..lighting import Phong

AUTO = "auto"  # sentinel default: resolved from the other options


def _model(value, ctx):
    return _validate.choice("model", value, ctx["models"])


def _step(value, ctx):
    vol = ctx["vol"]
    if value is None:
        return 0.5 * float(np.min(vol.spacing))
    step = _validate.real_number("step", value, low=0.0, low_open=True)
    limit = vol.diagonal / 2**22
    if step < limit:
        raise ValueError(f"step {step:g} would take more than 2^22 samples across the volume; use step >= {limit:g}")
    return step


def _interpolation(value, ctx):
    return _validate.choice("interpolation", value, constants.INTERPOLATIONS)


def _classification(value, ctx):
    return _validate.choice("classification", value, constants.CLASSIFICATIONS)


def _compositing(value, ctx):
    return _validate.choice("compositing", value, constants.COMPOSITINGS)


def _early_termination(value, ctx):
    if value is AUTO:
        return AUTO
    if value is None:
        return None
    return _validate.real_number("early_termination", value, low=0.0, high=1.0, low_open=True)


def _shading(value, ctx):
    if value is None or isinstance(value, Phong):
        return value
    raise TypeError(f"shading must be None or a warpvol.Phong(...), got {type(value).__name__}")


def _gradient(value, ctx):
    return _validate.choice("gradient", value, constants.GRADIENTS)


def _level(value, ctx):
    if value is None:
        return None
    return _validate.real_number("level", value)


def _threads(value, ctx):
    from .._parallel import default_threads

    if value is None:
        return default_threads()
    return _validate.integer("threads", value, low=1, high=1024)


def _bool(name):
    return lambda value, ctx: _validate.boolean(name, value)


def _int_range(name, low, high):
    return lambda value, ctx: _validate.integer(name, value, low=low, high=high)


def _light_direction(value, ctx):
    if value is None:
        return None
    d = _validate.vector3("light_direction", value, nonzero=True)
    return tuple(d / np.linalg.norm(d))


def _ambient(value, ctx):
    return _validate.real_number("ambient", value, low=0.0)


def _shadow_step(value, ctx):
    if value is None:
        return None
    return _validate.real_number("shadow_step", value, low=0.0, low_open=True)


def _tf_table_tolerance(value, ctx):
    if value is None:
        return None
    return _validate.real_number("tf_table_tolerance", value, low=0.0, low_open=True, high=1.0)


def _device(value, ctx):
    from .. import _device as dev

    return dev.resolve(value)


#: Largest error of a tabulated full-segment classification (alpha and premultiplied colour).
DEFAULT_TF_TABLE_TOLERANCE = 1.0e-5

#: name -> (default, checker). Methods pick the subset they support.
SHARED = {
    "model": ("emission_absorption", _model),
    "step": (None, _step),
    "interpolation": ("trilinear", _interpolation),
    "classification": ("post", _classification),
    "compositing": ("front_to_back", _compositing),
    "early_termination": (AUTO, _early_termination),
    "shading": (None, _shading),
    "gradient": ("central", _gradient),
    "level": (None, _level),
    "threads": (None, _threads),
    "device": ("cpu", _device),
    "empty_space_skipping": (True, _bool("empty_space_skipping")),
    "macrocell_size": (8, _int_range("macrocell_size", 2, 128)),
    "light_direction": (None, _light_direction),
    "ambient": (0.0, _ambient),
    "shadow_step": (None, _shadow_step),
    "preintegration_table_size": (256, _int_range("preintegration_table_size", 16, 2048)),
    "tf_table_tolerance": (DEFAULT_TF_TABLE_TOLERANCE, _tf_table_tolerance),
}

#: Deprecated option names -> their names now (accepted for one release, with a DeprecationWarning).
RENAMED = {"iso_value": "level"}

#: Early-termination threshold used when the option is left at "auto" and compositing is front to back.
DEFAULT_TERMINATION = 0.99


def resolve(method, names, given, *, vol, models):
    """Check ``given`` against the option ``names`` a method supports.

    Returns
    -------
    resolved : dict
        Every supported option with its effective value.
    explicit : set
        The names the caller passed.
    """
    given = _deprecate.rename(given, RENAMED, f"render(method={method!r})")
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise TypeError(f"method {method!r} got unknown option(s) {', '.join(map(repr, unknown))}; "
                        f"valid: {', '.join(sorted(names))}")
    ctx = {"vol": vol, "models": models}
    resolved = {}
    for name in names:
        default, check = SHARED[name]
        resolved[name] = check(given.get(name, default), ctx)
    return resolved, set(given)
