"""Enhanced Unified Camera Model (Khomutenko, Garcia & Martinet 2016), Kalibr's ``eucm``.

A unit ray at angle θ from the axis: ``rd(θ) = sin θ / (α √(β sin²θ + cos²θ) + (1-α) cos θ)``;
pixels ``K (xd, yd)``. Coefficients ``alpha beta`` (``0 ≤ α ≤ 1``, ``β > 0``);
``d rd/dθ = 1`` on the axis. ``β = 1`` is the unified model (Mei/Geyer) with
``ξ = α/(1-α)`` and focal lengths scaled by ``1-α``.

Region of validity (as Basalt's implementation): rays with ``z > -w ρ``,
``ρ = √(β(x²+y²) + z²)``, ``w = α/(1-α)`` for ``α ≤ ½`` else ``(1-α)/α``:
θ below ``90° + atan(w √β / √(1-w²))`` (all θ for ``w ≥ 1``); pixels with
``r² < 1/(β(2α-1))`` when ``α > ½``. The unprojection is closed form.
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

__all__ = ["EnhancedUnified"]


@register
class EnhancedUnified(LensModel):
    """EUCM: coefficients ``alpha beta`` (Kalibr ``eucm``, Basalt ``eucm``)."""

    name = "eucm"
    aliases = ("enhanced_unified", "extended_unified", "enhanced-unified")
    param_names = ("alpha", "beta")
    param_counts = (2,)
    by_count = False

    def __init__(self, params: Iterable[float] = (), where: str = "lens") -> None:
        vals = tuple(float(c) for c in params)
        if len(vals) == 2 and all(math.isfinite(v) for v in vals):
            alpha, beta = vals
            if not (0.0 <= alpha <= 1.0 and beta > 0.0):
                raise GeometryError(f"{where}: the eucm model needs 0 <= alpha <= 1 and "
                                    f"beta > 0, got alpha={alpha}, beta={beta}")
        super().__init__(vals, where)

    def _find_theta_limit(self) -> float:
        alpha, beta = self.params
        w = alpha / (1.0 - alpha) if alpha <= 0.5 else (1.0 - alpha) / alpha
        cap = _CAP
        if w < 1.0:
            cap = min(cap, math.pi / 2 + math.atan(w * math.sqrt(beta) / math.sqrt(1.0 - w * w)))
        return denominator_limit(self, lambda th: self._den(th)[3], cap * (1.0 - 1e-9))

    def _den(self, theta: F64) -> tuple[F64, F64, F64, F64]:
        alpha, beta = self.params
        s, c = np.sin(theta), np.cos(theta)
        rho = np.sqrt(beta * s * s + c * c)
        return s, c, rho, alpha * rho + (1.0 - alpha) * c

    def radial(self, theta: ArrayLike) -> F64:
        s, _, _, den = self._den(np.asarray(theta, dtype=np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            return s / den

    def radial_slope(self, theta: ArrayLike) -> F64:
        alpha, beta = self.params
        s, c, rho, den = self._den(np.asarray(theta, dtype=np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            # d(den)/dθ = α (β - 1) s c / ρ - (1 - α) s
            dden = alpha * (beta - 1.0) * s * c / rho - (1.0 - alpha) * s
            return (c * den - s * dden) / (den * den)

    def _inverse_radial(self, rd: F64) -> F64:
        """Closed-form unprojection (as Basalt), reduced to the ray angle."""
        alpha, beta = self.params
        r2 = rd * rd
        with np.errstate(invalid="ignore", divide="ignore"):
            mz = (1.0 - alpha * alpha * beta * r2) / (
                alpha * np.sqrt(np.maximum(1.0 - (2.0 * alpha - 1.0) * beta * r2, 0.0))
                + 1.0 - alpha)
        th = np.arctan2(rd, mz)
        return np.clip(np.where(rd > 0, th, 0.0), 0.0, self.theta_limit)

