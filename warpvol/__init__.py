"""warpvol: direct volume visualization with every classical method as NVIDIA Warp kernels.

Importing does no work: Warp is initialised, and kernels compiled, on the first render.
"""

from .camera import Camera
from .image import Image
from .lighting import Phong
from .rendering import methods, render
from .transfer import TransferFunction
from .volume import Volume

__version__ = "0.1.0"

__all__ = ["Volume", "TransferFunction", "Camera", "Image", "Phong", "load", "render", "methods",
           "__version__"]


def __getattr__(name):
    # Lazy entry points: keep `import warpvol` light (no Warp, pyvista or file readers loaded).
    if name == "load":
        from .io import load
        return load
    if name in ("reference", "scenes", "metrics", "bench", "io"):
        import importlib
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'warpvol' has no attribute {name!r}")
