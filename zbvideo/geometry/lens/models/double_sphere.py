"""Double Sphere (Usenko, Demmel & Cremers 2018), as Kalibr's and Basalt's ``ds``.

A unit ray at angle θ from the axis is projected through two unit spheres
``ξ`` apart and then onto a plane with a pinhole shifted by ``α/(1-α)``:
``rd(θ) = sin θ / (α d₂ + (1-α)(ξ + cos θ))`` with ``d₂ = √(sin²θ + (ξ + cos θ)²)``;
pixels are ``K (xd, yd)`` with Kalibr's ``fu fv pu pv`` as ``fx fy cx cy``.
Coefficients ``xi alpha`` (``-1 < ξ``, ``0 ≤ α ≤ 1``). ``d rd/dθ = 1/(1+ξ)`` on the axis.

Region of validity (the paper's Eq. 43/45): rays with ``cos θ > -w₂``, where
``w₁ = α/(1-α)`` for ``α ≤ ½`` else ``(1-α)/α`` and
``w₂ = (w₁ + ξ)/√(2w₁ξ + ξ² + 1)``; pixels with ``r² ≤ 1/(2α-1)`` when ``α > ½``.
The unprojection is the paper's closed form.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.errors import GeometryError
from zbvideo.geometry.lens.base import F64, LensModel, denominator_limit, register

#: Largest ray angle examined (just short of 180°, so that rd stays finite).
_CAP = math.pi * (1.0 - 1e-6)

__all__ = ["DoubleSphere"]


@register
class DoubleSphere(LensModel):
    """Double Sphere: coefficients ``xi alpha`` (Kalibr ``ds``, Basalt ``ds``).

    Valid for rays with ``cos θ > -w₂`` (the paper's projection condition),
    which reaches past 90° (fields of view beyond 180°) for most real lenses.
    """

    name = "ds"
    aliases = ("double_sphere", "double-sphere", "doublesphere")
    param_names = ("xi", "alpha")
    param_counts = (2,)
    by_count = False

    def __init__(self, params: Iterable[float] = (), where: str = "lens") -> None:
        vals = tuple(float(c) for c in params)
        if len(vals) == 2 and all(math.isfinite(v) for v in vals):
            xi, alpha = vals
            if not (xi > -1.0 and 0.0 <= alpha <= 1.0):
                raise GeometryError(f"{where}: the ds model needs xi > -1 and 0 <= alpha <= 1, "
                                    f"got xi={xi}, alpha={alpha}")
        super().__init__(vals, where)

    @property
    def w2(self) -> float:
        """The paper's ``w₂``: rays with ``cos θ > -w₂`` project."""
        xi, alpha = self.params
        w1 = alpha / (1.0 - alpha) if alpha <= 0.5 else (1.0 - alpha) / alpha
        return (w1 + xi) / math.sqrt(2.0 * w1 * xi + xi * xi + 1.0)

    def _find_theta_limit(self) -> float:
        w2 = self.w2
        cap = _CAP if w2 >= 1.0 else min(_CAP, math.acos(max(-w2, -1.0)))
        # Strictly inside the boundary (there the image radius stops growing), and never
        # past a fold of rd(θ) (none for valid parameters; the check costs little).
        return denominator_limit(self, lambda th: self._den(th)[3], cap * (1.0 - 1e-9))

    def _den(self, theta: F64) -> tuple[F64, F64, F64, F64]:
        xi, alpha = self.params
        s, c = np.sin(theta), np.cos(theta)
        d2 = np.sqrt(s * s + (xi + c) ** 2)
        return s, c, d2, alpha * d2 + (1.0 - alpha) * (xi + c)

    def radial(self, theta: ArrayLike) -> F64:
        s, _, _, den = self._den(np.asarray(theta, dtype=np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            return s / den

    def radial_slope(self, theta: ArrayLike) -> F64:
        xi, alpha = self.params
        s, c, d2, den = self._den(np.asarray(theta, dtype=np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            # d(den)/dθ = -s (α ξ / d₂ + 1 - α)
            return (c * den + s * s * (alpha * xi / d2 + 1.0 - alpha)) / (den * den)

    def _inverse_radial(self, rd: F64) -> F64:
        """The paper's closed-form unprojection, reduced to the ray angle."""
        xi, alpha = self.params
        r2 = rd * rd
        with np.errstate(invalid="ignore", divide="ignore"):
            mz = (1.0 - alpha * alpha * r2) / (
                alpha * np.sqrt(np.maximum(1.0 - (2.0 * alpha - 1.0) * r2, 0.0)) + 1.0 - alpha)
            k = (mz * xi + np.sqrt(mz * mz + (1.0 - xi * xi) * r2)) / (mz * mz + r2)
        th = np.arctan2(k * rd, k * mz - xi)
        return np.clip(np.where(rd > 0, th, 0.0), 0.0, self.theta_limit)

