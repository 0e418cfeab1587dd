"""The scene a method renders: data and parameters only (numpy; no Warp, no rendering).

- :mod:`~warpvol.scene.volume`: ``Volume``, a scalar field on a regular grid;
- :mod:`~warpvol.scene.transfer`: ``TransferFunction`` (and its bundled presets, ``presets/``);
- :mod:`~warpvol.scene.camera`: ``Camera``;
- :mod:`~warpvol.scene.lighting`: ``Phong`` shading parameters;
- :mod:`~warpvol.scene.image`: ``Image``, what a render returns;
- :mod:`~warpvol.scene.color`: the colour conventions (display colours, linear light, ``color_space``).
"""

from .camera import Camera
from .image import Image
from .lighting import Phong
from .transfer import TransferFunction
from .volume import Volume

__all__ = ["Volume", "TransferFunction", "Camera", "Image", "Phong"]
