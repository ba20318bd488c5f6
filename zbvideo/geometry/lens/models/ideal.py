"""Models without coefficients: the pinhole and the ideal fisheyes (closed-form inverses).

``rd`` as a function of the ray angle θ: ``pinhole`` ``tan θ``, ``equidistant``
``θ``, ``equisolid`` ``2 sin(θ/2)``, ``orthographic`` ``sin θ``,
``stereographic`` ``2 tan(θ/2)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.geometry.lens.base import F64, R_CAP, LensModel, register

__all__ = ["Equidistant", "Equisolid", "Orthographic", "Pinhole", "Stereographic"]


@register
class Pinhole(LensModel):
    """The distortion-free perspective camera: ``rd = tan θ``."""

    name = "pinhole"
    max_theta = math.atan(R_CAP)

    def radial(self, theta: ArrayLike) -> F64:
        return np.tan(np.asarray(theta, dtype=np.float64))

    def radial_slope(self, theta: ArrayLike) -> F64:
        r = np.tan(np.asarray(theta, dtype=np.float64))
        return 1.0 + r * r

    def _inverse_radial(self, rd: F64) -> F64:
        return np.arctan(rd)


@register
class Equidistant(LensModel):
    """The ideal equidistant fisheye: ``rd = θ``."""

    name = "equidistant"

    def radial(self, theta: ArrayLike) -> F64:
        return np.asarray(theta, dtype=np.float64).copy()

    def radial_slope(self, theta: ArrayLike) -> F64:
        return np.ones_like(np.asarray(theta, dtype=np.float64))

    def _inverse_radial(self, rd: F64) -> F64:
        return rd.copy()


@register
class Equisolid(LensModel):
    """The ideal equisolid-angle fisheye: ``rd = 2 sin(θ/2)``."""

    name = "equisolid"

    def radial(self, theta: ArrayLike) -> F64:
        return 2.0 * np.sin(np.asarray(theta, dtype=np.float64) / 2.0)

    def radial_slope(self, theta: ArrayLike) -> F64:
        return np.cos(np.asarray(theta, dtype=np.float64) / 2.0)

    def _inverse_radial(self, rd: F64) -> F64:
        return 2.0 * np.arcsin(np.minimum(rd / 2.0, 1.0))


@register
class Orthographic(LensModel):
    """The ideal orthographic fisheye: ``rd = sin θ`` (to 90°)."""

    name = "orthographic"
    max_theta = math.pi / 2

    def radial(self, theta: ArrayLike) -> F64:
        return np.sin(np.asarray(theta, dtype=np.float64))

    def radial_slope(self, theta: ArrayLike) -> F64:
        return np.cos(np.asarray(theta, dtype=np.float64))

    def _inverse_radial(self, rd: F64) -> F64:
        return np.arcsin(np.minimum(rd, 1.0))


@register
class Stereographic(LensModel):
    """The ideal stereographic fisheye: ``rd = 2 tan(θ/2)``."""

    name = "stereographic"

    def radial(self, theta: ArrayLike) -> F64:
        return 2.0 * np.tan(np.asarray(theta, dtype=np.float64) / 2.0)

    def radial_slope(self, theta: ArrayLike) -> F64:
        return 1.0 / np.cos(np.asarray(theta, dtype=np.float64) / 2.0) ** 2

    def _inverse_radial(self, rd: F64) -> F64:
        return 2.0 * np.arctan(rd / 2.0)
