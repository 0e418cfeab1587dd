"""The bundled volumes, in two places (the first that holds a name wins):

1. the example directory: ``$WARPVOL_ASSETS`` when that environment variable is set, else the
   ``assets/`` folder of a source checkout, next to the ``warpvol`` package (sources, licences and
   sha256 in ``assets/README.md``). An installed wheel has no such folder: set ``WARPVOL_ASSETS`` to
   a copy of it to use the example volumes there;
2. ``warpvol/data/``, package data that every install has: :data:`DEFAULT`, the CT head the command
   line and ``compare`` use (credit and licence in ``warpvol/data/README.md`` and ``LICENSE``).

>>> from warpvol import assets
>>> assets.names()  # doctest: +SKIP
['ct_head_headsq.nrrd', 'micro_arabidopsis_embryo.tif', 'mra_carotid.vti', ...]
>>> vol = assets.load_asset("ct_head_headsq")  # the extension may be left out
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DEFAULT", "directory", "package_directory", "directories", "names", "path", "load_asset"]

#: The volume used when none is named (e.g. by the command-line interface); ships in ``warpvol/data``.
DEFAULT = "ct_head_headsq.nrrd"

# data files that only accompany a header, and documentation: not loadable on their own
_SKIP_SUFFIXES = {".raw", ".zraw", ".md", ".json", ".txt"}


def directory():
    """The example directory as a ``pathlib.Path``: ``$WARPVOL_ASSETS`` if set, else the checkout's
    ``assets/`` (it may not exist, e.g. after a plain ``pip install``)."""
    env = os.environ.get("WARPVOL_ASSETS")
    return Path(env) if env else Path(__file__).resolve().parent.parent / "assets"


def package_directory():
    """``warpvol/data``: the volumes installed with the package (:data:`DEFAULT`)."""
    return Path(__file__).resolve().parent / "data"


def directories():
    """The directories searched for a name, in order: :func:`directory`, :func:`package_directory`."""
    return [directory(), package_directory()]


def _found():
    """``{file name: Path}`` of every loadable volume, the first directory holding a name winning."""
    from .io import LOAD_EXTENSIONS, split_ext

    out = {}
    for root in directories():
        if not root.is_dir():
            continue
        for p in sorted(root.iterdir()):
            if (p.is_file() and p.suffix.lower() not in _SKIP_SUFFIXES
                    and split_ext(p)[1] in LOAD_EXTENSIONS and p.name not in out):
                out[p.name] = p
    return out


def _searched():
    """The directories looked in, for error messages."""
    where = []
    for root, what in zip(directories(), ("$WARPVOL_ASSETS" if os.environ.get("WARPVOL_ASSETS")
                                          else "the checkout's assets/", "package data")):
        where.append(f"{root} ({what}{'' if root.is_dir() else ', does not exist'})")
    return "; ".join(where)


def names():
    """Sorted file names of the bundled volumes that :func:`warpvol.load` can read (both places)."""
    return sorted(_found())


def path(name=DEFAULT):
    """The ``Path`` of the bundled volume ``name`` (a file name from :func:`names`, or its stem).

    Parameters
    ----------
    name : str, optional
        A file name such as ``"ct_head_headsq.nrrd"`` or its stem (default :data:`DEFAULT`); a stem
        that several files share is an error.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        ``name`` is not a bundled volume; the message names every directory searched and lists the
        available names.
    """
    from .io import split_ext

    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    found = _found()
    if name in found:
        return found[name]
    by_stem = [n for n in found if split_ext(Path(n))[0] == name]
    if len(by_stem) == 1:
        return found[by_stem[0]]
    raise ValueError(f"unknown asset {name!r}; looked in {_searched()}; "
                     f"available: {', '.join(sorted(found)) or '(none)'}")


def load_asset(name=DEFAULT, **load_kw):
    """Load the bundled volume ``name`` (default :data:`DEFAULT`) as a :class:`~warpvol.Volume`.

    Parameters
    ----------
    name : str, optional
        The bundled volume, as for :func:`path` (default :data:`DEFAULT`).
    **load_kw
        ``scalars``, ``spacing``, ``origin``: passed to :func:`warpvol.io.load`. (Its ``name``
        cannot be passed through: ``name`` here is the asset; the volume is labelled with its file name
        without the extension.)

    Returns
    -------
    Volume
    """
    from .io import load

    return load(path(name), **load_kw)
