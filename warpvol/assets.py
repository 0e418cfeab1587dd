"""The small volumes bundled in ``assets/`` (sources, licences and sha256 in ``assets/README.md``).

The asset directory is ``$WARPVOL_ASSETS`` when that environment variable is set, else the
``assets/`` folder next to the ``warpvol`` package (the same rule the transfer-function presets use).

>>> from warpvol import assets
>>> assets.names()  # doctest: +SKIP
['ct_head_headsq.nrrd', 'micro_arabidopsis_embryo.tif', 'mra_carotid.vti', ...]
>>> vol = assets.load_asset("ct_head_headsq")  # the extension may be left out
"""

from __future__ import annotations

from pathlib import Path

from .transfer import _assets_dir

__all__ = ["DEFAULT", "directory", "names", "path", "load_asset"]

#: The volume used when none is named (e.g. by the command-line interface).
DEFAULT = "ct_head_headsq.nrrd"

# data files that only accompany a header, and documentation: not loadable on their own
_SKIP_SUFFIXES = {".raw", ".zraw", ".md", ".json", ".txt"}


def directory():
    """The asset directory as a ``pathlib.Path`` (it may not exist)."""
    return _assets_dir()


def names():
    """Sorted file names of the bundled volumes that :func:`warpvol.load` can read."""
    from .io import LOAD_EXTENSIONS, _split_ext

    root = directory()
    if not root.is_dir():
        return []
    out = []
    for p in root.iterdir():
        if p.is_file() and p.suffix.lower() not in _SKIP_SUFFIXES and _split_ext(p)[1] in LOAD_EXTENSIONS:
            out.append(p.name)
    return sorted(out)


def path(name=DEFAULT):
    """The ``Path`` of the bundled volume ``name`` (a file name from :func:`names`, or its stem).

    Raises
    ------
    ValueError
        ``name`` is not a bundled volume; the message lists the available names.
    """
    from .io import _split_ext

    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    available = names()
    if name in available:
        return directory() / name
    by_stem = [n for n in available if _split_ext(Path(n))[0] == name]
    if len(by_stem) == 1:
        return directory() / by_stem[0]
    raise ValueError(f"unknown asset {name!r} in {directory()}; available: {', '.join(available) or '(none)'}")


def load_asset(name=DEFAULT, **load_kw):
    """Load the bundled volume ``name`` (default :data:`DEFAULT`) as a :class:`~warpvol.Volume`.

    ``load_kw`` (``scalars``, ``spacing``, ``origin``, ``name``) go to :func:`warpvol.io.load`.
    """
    from .io import load

    return load(path(name), **load_kw)
