"""A general radial polynomial in the ray angle, with odd and even terms.

``rd(θ) = k1 θ + k2 θ² + k3 θ³ + … + kN θᴺ`` (N ≤ 9), as automotive fisheye
data sets publish it (WoodScape's ``radial_poly``: ``ρ = k1θ + k2θ² + k3θ³ + k4θ⁴``
in pixels, which is this model with ``fx = 1`` or, normalised, with
``fx = k1`` and coefficients divided by ``k1``). ``k1 > 0`` is the slope on the
axis. Valid up to the first fold (``d rd/dθ ≤ 0``), inverted by bracketed Newton.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.errors import GeometryError
from zbvideo.geometry.lens.base import F64, LensModel, fold_limit, register

__all__ = ["RadialPolynomial"]

#: Largest ray angle examined (just short of 180°: the model is a function of θ alone).
_CAP = math.pi * (1.0 - 1e-6)


@register
class RadialPolynomial(LensModel):
    """``rd = k1 θ + k2 θ² + … + kN θᴺ``: coefficients ``k1 … kN`` (1 to 9 of them)."""

    name = "radial_poly"
    aliases = ("radial-poly", "theta_poly", "theta-poly", "polynomial")
    param_names = tuple(f"k{i}" for i in range(1, 10))
    param_counts = tuple(range(1, 10))
    by_count = False
    max_theta = _CAP

    def __init__(self, params: Iterable[float] = (), where: str = "lens") -> None:
        vals = tuple(float(c) for c in params)
        if vals and math.isfinite(vals[0]) and not vals[0] > 0.0:
            raise GeometryError(f"{where}: the radial_poly model's k1 (the slope on the axis) "
                                f"must be > 0, got {vals[0]}")
        super().__init__(vals, where)

    @property
    def odd_in_theta(self) -> bool:
        return not any(self.params[1::2])  # k2, k4, ... all zero

    def _find_theta_limit(self) -> float:
        return fold_limit(self.radial_slope, self.max_theta)

    def radial(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        acc = np.zeros_like(th)
        for k in reversed(self.params):
            acc = (acc + k) * th
        return acc

    def radial_slope(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        acc = np.zeros_like(th)
        for i in range(len(self.params), 0, -1):
            acc = acc * th + i * self.params[i - 1]
        return acc

    def _inverse_radial(self, rd: F64) -> F64:
        # Newton from θ = rd / k1 (the equidistant guess at this slope).
        return self._newton_radial(rd)
