"""Every public function of warpvol has a numpydoc ``Parameters`` section naming each parameter (issue 14).

Public: a module-level function, or a method of a public class, defined in a module of warpvol, whose
name has no leading underscore; a class's ``__init__`` is documented in the class docstring. Warp's
``@wp.func`` / ``@wp.kernel`` objects count too (their Python function, ``.func``, holds the signature
and docstring). Parameters other than ``self`` / ``cls``; ``*args`` / ``**options`` may be listed with
or without their stars. The docstring is parsed roughly (numpydoc is not a dependency): the lines after
a ``Parameters`` header underlined with dashes, up to the next underlined header; an unindented line
``a, b : type`` names ``a`` and ``b``.
"""

import importlib
import inspect
import pkgutil
import re

import pytest
import warp as wp

import warpvol
from warpvol import _compat

# Modules not covered yet, each with why. Only ever remove rows (test_allow_list_is_current names the
# rows that are no longer needed). A row follows its module when it moves (warpvol._compat.MOVED).
NOT_YET = {
    # Documenting it takes the module over tests/test_layout.py's MAX_LINES (800): split it along its
    # concepts first (scenes, charts, studies); the docstrings are in commit 68433dc (git show 68433dc)
    "warpvol.stability": "over MAX_LINES once documented; split first (issue 14)",
}

_HEADER = re.compile(r"^-{3,}\s*$")
_ENTRY = re.compile(r"^(\*{0,2}\w+(\s*,\s*\*{0,2}\w+)*)\s*(:.*)?$")


def modules():
    """Every module of warpvol (imported), by dotted name."""
    out = {"warpvol": warpvol}
    for info in pkgutil.walk_packages(warpvol.__path__, "warpvol."):
        out[info.name] = importlib.import_module(info.name)
    return out


def not_yet():
    """The dotted names ``NOT_YET`` stands for now: a moved module by its new name."""
    return {_compat.MOVED.get(name, name) for name in NOT_YET}


def _python_function(obj):
    """The Python function behind a public function object, or None (Warp's Function / Kernel: ``.func``)."""
    if isinstance(obj, (wp.Function, wp.Kernel)):
        return obj.func
    if isinstance(obj, (staticmethod, classmethod)):
        return obj.__func__
    if inspect.isfunction(obj):
        return obj
    return None


def public_functions(module):
    """``(qualified name, function, docstring, parameter names)`` of every public function and method
    defined in ``module`` that has at least one parameter besides ``self`` / ``cls``."""
    out = []

    def add(name, func, doc, skip_first):
        params = list(inspect.signature(func).parameters.values())
        if skip_first and params:
            params = params[1:]
        names = [p.name for p in params]
        if names:
            out.append((name, func, doc, names))

    for name, obj in vars(module).items():
        if name.startswith("_"):
            continue
        func = _python_function(obj)
        if func is not None and func.__module__ == module.__name__:
            add(name, func, inspect.getdoc(func), skip_first=False)
        elif inspect.isclass(obj) and obj.__module__ == module.__name__:
            for attr, member in vars(obj).items():
                if attr.startswith("_") and attr != "__init__":
                    continue
                func = _python_function(member)
                if func is None or getattr(func, "__module__", None) not in (module.__name__, None):
                    continue
                if attr == "__init__":  # numpydoc: the constructor's parameters go in the class docstring
                    doc = inspect.getdoc(obj) if obj.__doc__ else ""
                else:
                    doc = inspect.getdoc(func)
                add(f"{name}.{attr}", func, doc, skip_first=not isinstance(member, staticmethod))
    return out


def documented_parameters(doc):
    """The names a numpydoc ``Parameters`` section of ``doc`` lists (stars stripped), or None if none."""
    lines = (doc or "").splitlines()
    for i in range(len(lines) - 1):
        if lines[i].strip() == "Parameters" and _HEADER.match(lines[i + 1].strip()):
            break
    else:
        return None
    section = lines[i + 2:]
    names = set()
    for j, line in enumerate(section):
        if j + 1 < len(section) and line.strip() and _HEADER.match(section[j + 1].strip()):
            break  # the next section
        if not line or line[0].isspace():
            continue  # a description
        match = _ENTRY.match(line.strip())
        if match:
            names.update(n.strip().lstrip("*") for n in match.group(1).split(","))
    return names


def coverage(module):
    """``(functions, functions whose Parameters section names every parameter)`` of ``module``."""
    funcs = public_functions(module)
    ok = [f for f in funcs if (documented_parameters(f[2]) or set()) >= set(f[3])]
    return len(funcs), len(ok)


def test_parser():
    doc = """Summary.

    Parameters
    ----------
    vol : Volume
        The volume; a line
        ``like : this`` does not count.
    a, b : float, optional
    **options
        Passed on.

    Returns
    -------
    c : int
    """
    assert documented_parameters(inspect.cleandoc(doc)) == {"vol", "a", "b", "options"}
    assert documented_parameters("No section.\n\nReturns\n-------\nx : int") is None


@pytest.mark.parametrize("name", sorted(set(modules()) - not_yet()))
def test_parameters_documented(name):
    module = modules()[name]
    missing = []
    for qualname, _func, doc, params in public_functions(module):
        documented = documented_parameters(doc)
        if documented is None:
            missing.append(f"{qualname}: no Parameters section")
        elif set(params) - documented:
            missing.append(f"{qualname}: {', '.join(p for p in params if p not in documented)} not documented")
    assert not missing, f"{name}:\n  " + "\n  ".join(missing)


def test_allow_list_is_current():
    mods = modules()
    gone = [name for name in not_yet() if name not in mods]
    assert not gone, f"NOT_YET names modules that no longer exist: {gone}"
    done = [name for name in not_yet() if coverage(mods[name])[0] == coverage(mods[name])[1]]
    assert not done, f"fully documented, remove from NOT_YET: {done}"
