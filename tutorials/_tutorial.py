"""Shared plumbing of the tutorials: command line, output folder, figure saving, image display.

Every tutorial begins with::

    from _tutorial import setup
    run = setup("07", "2-D texture slicing", default_size=256, small_size=48)

and so accepts, as a script and inside Jupyter alike (``parse_known_args`` ignores the kernel's
own arguments):

``--output DIR``  folder for the PNG figures (default ``tutorials/figures/``)
``--size N``      image size in pixels (default: the tutorial's own)
``--small``       the tutorial's small size and shortest sweeps (what ``tests/test_tutorials.py`` uses)

A notebook has no command line, so the environment gives the same choices: ``WARPVOL_TUTORIAL_OUTPUT``
(the folder), ``WARPVOL_TUTORIAL_SIZE`` and ``WARPVOL_TUTORIAL_SMALL=1``; an option on the command line
wins over its variable. Figures are written as ``DIR/NN_name.png``. Outside IPython matplotlib uses the Agg backend, so
every tutorial runs headless.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

try:  # a checkout without `pip install -e .`: use the package next to this folder
    import warpvol  # noqa: F401  (only: is it importable?)
except ImportError:  # pragma: no cover - depends on the environment
    sys.path.insert(0, str(ROOT))


def in_notebook():
    """True inside an IPython kernel (Jupyter), where figures are shown inline."""
    shell = sys.modules.get("IPython")
    if shell is None:
        return False
    ip = shell.get_ipython()
    return ip is not None and "IPKernelApp" in getattr(ip, "config", {})


import matplotlib  # noqa: E402

if not in_notebook():
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


class Run:
    """The parsed options of one tutorial run and its figure writer."""

    def __init__(self, number, args):
        self.number = number
        self.size = args.size
        self.small = args.small
        self.output = Path(args.output)
        self.output.mkdir(parents=True, exist_ok=True)
        self.saved = []
        self._t0 = time.perf_counter()

    def save(self, fig, name, dpi=100):
        """Write ``fig`` to ``OUTPUT/NN_name.png``; show it in a notebook, close it otherwise."""
        path = self.output / f"{self.number}_{name}.png"
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
        self.saved.append(path)
        print(f"[figure] {path}")
        if in_notebook():
            plt.show()
        else:
            plt.close(fig)
        return path

    def done(self):
        """Print the figures written and the wall time."""
        print(f"[done] tutorial {self.number}: {len(self.saved)} figures in {self.output} "
              f"({time.perf_counter() - self._t0:.1f} s)")


def setup(number, title=None, *, default_size=256, small_size=48):
    """Parse ``--output``, ``--size``, ``--small`` (defaults from ``WARPVOL_TUTORIAL_OUTPUT``,
    ``WARPVOL_TUTORIAL_SIZE``, ``WARPVOL_TUTORIAL_SMALL``: a notebook's way to choose); returns a :class:`Run`."""
    env_size = os.environ.get("WARPVOL_TUTORIAL_SIZE", "").strip()
    small = os.environ.get("WARPVOL_TUTORIAL_SMALL", "").strip()
    if small not in ("", "0", "1"):
        raise ValueError(f"WARPVOL_TUTORIAL_SMALL must be 0 or 1, got {small!r}")
    if env_size and (not env_size.isdigit() or int(env_size) < 1):
        raise ValueError(f"WARPVOL_TUTORIAL_SIZE must be a positive integer, got {env_size!r}")
    p = argparse.ArgumentParser(description=title)
    p.add_argument("--output", default=os.environ.get("WARPVOL_TUTORIAL_OUTPUT") or str(HERE / "figures"),
                   help="folder for the PNG figures (default: $WARPVOL_TUTORIAL_OUTPUT or tutorials/figures)")
    p.add_argument("--size", type=int, default=int(env_size) if env_size else None,
                   help=f"image size in pixels (default: $WARPVOL_TUTORIAL_SIZE or {default_size})")
    p.add_argument("--small", action="store_true", default=small == "1",
                   help=f"small and fast: size {small_size}, short sweeps (default: $WARPVOL_TUTORIAL_SMALL=1)")
    args, _ = p.parse_known_args()
    if args.size is None:
        args.size = small_size if args.small else default_size
    return Run(number, args)


def show(ax, img, title=None, background=(1.0, 1.0, 1.0)):
    """Draw a ``wv.Image`` (over ``background``, as displayed) into ``ax`` without axes."""
    ax.imshow(img.to_uint8(background=background), interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def note(ax, text, loc="lower left", color="k", size=7):
    """A small boxed annotation inside ``ax`` (numbers beside the pictures)."""
    x, ha = (0.02, "left") if "left" in loc else (0.98, "right")
    y, va = (0.02, "bottom") if "lower" in loc else (0.98, "top")
    ax.text(x, y, text, transform=ax.transAxes, ha=ha, va=va, fontsize=size, color=color,
            bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.6", alpha=0.85))
