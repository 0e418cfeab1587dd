"""Local illumination parameters (Phong 1975, with Blinn's 1977 half-vector highlight)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate

__all__ = ["Phong"]


@dataclass(frozen=True)
class Phong:
    """Blinn-Phong shading of volume samples, the normal being the normalised scalar gradient.

    .. math:: L = c\\,(k_a + k_d\\,|n\\cdot l|) + k_s\\,|n\\cdot h|^{p}, \\qquad h = \\frac{l + v}{\\|l + v\\|}

    Two-sided: the gradient's sign is arbitrary in a volume, so ``|n . l|`` is used. Where the
    gradient vanishes (flat regions) the normal is undefined and the sample gets
    ``c (k_a + k_d)`` with no highlight, never NaN.

    Parameters
    ----------
    ambient, diffuse, specular : float
        Coefficients ``k_a, k_d, k_s`` >= 0.
    shininess : float
        Highlight exponent ``p`` >= 1.
    light_direction : sequence of 3 float or None
        World direction *toward* the light. ``None`` is a headlight (toward the eye).
    """

    ambient: float = 0.2
    diffuse: float = 0.7
    specular: float = 0.3
    shininess: float = 32.0
    light_direction: tuple | None = None

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular"):
            object.__setattr__(self, name, _validate.real_number(name, getattr(self, name), low=0.0))
        object.__setattr__(self, "shininess", _validate.real_number("shininess", self.shininess, low=1.0))
        if self.light_direction is not None:
            d = _validate.vector3("light_direction", self.light_direction, nonzero=True)
            object.__setattr__(self, "light_direction", tuple(d / np.linalg.norm(d)))

    def light_vector(self, camera):
        """Unit world vector toward the light for ``camera`` (headlight when unset).

        Parameters
        ----------
        camera : Camera
            The view; a headlight is ``-camera.direction``.

        Returns
        -------
        ndarray, shape (3,)
        """
        if self.light_direction is None:
            return -camera.direction
        return np.asarray(self.light_direction, dtype=np.float64)


def default_light_direction(camera):
    """Scattering's default light: from the upper left, behind the viewer, ``normalize(up - right - forward)``.

    Camera-relative, so shadows fall down and to the right of objects in every view.

    Parameters
    ----------
    camera : Camera
        The view whose ``basis`` orients the light.

    Returns
    -------
    ndarray, shape (3,)
        Unit world vector toward the light.
    """
    right, up, forward = camera.basis
    d = up - right - forward
    return d / np.linalg.norm(d)
