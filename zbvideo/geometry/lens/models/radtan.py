"""OpenCV's standard (radial-tangential, Brown–Conrady) model, rational radial factor included.

Applied to the normalised undistorted point ``x = tan θ (cos ψ, sin ψ)``:
radial factor ``D = (1+k1r²+k2r⁴+k3r⁶)/(1+k4r²+k5r⁴+k6r⁶)`` plus tangential
``p1, p2``; coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6]]``. The radial part is
inverted by bracketed Newton up to its first fold; with tangential terms the
2-D distortion is inverted by Newton with its analytic Jacobian, started at
the radial-only inverse; pixels where it does not converge to 1e-12 are NaN.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.geometry.lens.base import F64, MAX_ITER, R_CAP, LensModel, fold_limit, register

__all__ = ["RadTan"]


@register
class RadTan(LensModel):
    """OpenCV's standard model, as ``cv2.projectPoints``.

    ROS calls it ``plumb_bob`` (5 coefficients) or ``rational_polynomial`` (8).

    Valid up to the first fold of the radial part (or ≈ 89.9°).
    """

    name = "radtan"
    aliases = ("plumb_bob", "rational_polynomial", "opencv_standard", "opencv", "standard",
               "brown", "brown-conrady")
    file_names = (("gyroflow", "opencv_standard"),)
    param_names = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
    param_counts = (4, 5, 8)
    parse_counts = (4, 5, 8, 12, 14)
    non_radial_terms = "tangential terms"
    max_theta = math.atan(R_CAP)

    @classmethod
    def parse(cls, values: Iterable[float], where: str = "lens") -> RadTan:
        """As the constructor; 12 or 14 values whose thin-prism/tilt terms are 0 are cut to 8."""
        coeffs = tuple(float(c) for c in values)
        if len(coeffs) in (12, 14) and not any(coeffs[8:]):
            coeffs = coeffs[:8]
        return cls(coeffs, where)

    @property
    def _rt(self) -> tuple[float, float, float, float, float, float, float, float]:
        """Coefficients padded to ``(k1, k2, p1, p2, k3, k4, k5, k6)``."""
        c = (*self.params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:8]
        return c  # type: ignore[return-value]

    def _find_theta_limit(self) -> float:
        return fold_limit(self.radial_slope, self.max_theta)

    @property
    def is_radial(self) -> bool:
        _, _, p1, p2, *_ = self._rt
        return p1 == 0.0 and p2 == 0.0

    # -- radial part ------------------------------------------------------------------------
    def radial(self, theta: ArrayLike) -> F64:
        r = np.tan(np.asarray(theta, dtype=np.float64))
        return r * self._factor(r * r)

    def _factor(self, r2: F64) -> F64:
        k1, k2, _, _, k3, k4, k5, k6 = self._rt
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        return num / den

    def radial_slope(self, theta: ArrayLike) -> F64:
        r = np.tan(np.asarray(theta, dtype=np.float64))
        dr = 1.0 + r * r  # dr/dθ
        return self._slope_r(r) * dr

    def _slope_r(self, r: F64) -> F64:
        """``d(r·D(r))/dr`` of the rational radial factor ``D = N/M`` (negative if M ≤ 0)."""
        k1, k2, _, _, k3, k4, k5, k6 = self._rt
        r2 = r * r
        n = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        d = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dn = r * (2 * k1 + r2 * (4 * k2 + r2 * 6 * k3))
        dd = r * (2 * k4 + r2 * (4 * k5 + r2 * 6 * k6))
        slope = (n + r * dn) / d - r * n * dd / (d * d)
        return np.where(d > 0, slope, -1.0)

    # -- with tangential terms ------------------------------------------------------------------
    def project(self, theta: F64, cpsi: F64, spsi: F64) -> tuple[F64, F64]:
        r = np.tan(theta)
        return self._distort(r * cpsi, r * spsi)

    def _distort(self, x: F64, y: F64) -> tuple[F64, F64]:
        """OpenCV's standard distortion of normalised undistorted coordinates."""
        _, _, p1, p2, *_ = self._rt
        r2 = x * x + y * y
        d = self._factor(r2)
        xy = x * y
        xd = x * d + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
        yd = y * d + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
        return xd, yd

    def _distort_jacobian(self, x: F64, y: F64) -> tuple[F64, F64, F64, F64]:
        """Partial derivatives ``(∂xd/∂x, ∂xd/∂y, ∂yd/∂x, ∂yd/∂y)`` of :meth:`_distort`."""
        k1, k2, p1, p2, k3, k4, k5, k6 = self._rt
        r2 = x * x + y * y
        n = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        m = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dn = k1 + r2 * (2 * k2 + r2 * 3 * k3)  # dN/d(r²)
        dm = k4 + r2 * (2 * k5 + r2 * 3 * k6)
        d = n / m
        dd = (dn * m - n * dm) / (m * m)  # dD/d(r²)
        a = d + 2.0 * x * x * dd + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * dd + 2.0 * p1 * x + 2.0 * p2 * y
        c = 2.0 * x * y * dd + 2.0 * p1 * x + 2.0 * p2 * y
        e = d + 2.0 * y * y * dd + 6.0 * p1 * y + 2.0 * p2 * x
        return a, b, c, e

    def unproject(self, xd: F64, yd: F64) -> tuple[F64, F64, F64]:
        if self.is_radial:
            return super().unproject(xd, yd)
        x, y = self._undistort(xd, yd)
        r = np.hypot(x, y)
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.where(r > 0, x / r, 1.0)
            s = np.where(r > 0, y / r, 0.0)
        th = np.arctan(r)
        bad = ~np.isfinite(r)
        return np.where(bad, np.nan, th), np.where(bad, np.nan, c), np.where(bad, np.nan, s)

    def _undistort(self, xd: F64, yd: F64) -> tuple[F64, F64]:
        """2-D Newton for the distortion; NaN where it fails or leaves validity."""
        r_lim = math.tan(self.theta_limit)
        rd = np.hypot(xd, yd)
        # Radial-only inverse as the start (exact when p1 = p2 = 0; the radial part and
        # its fold do not depend on p1, p2).
        th0 = self.inverse_radial(rd)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(rd > 0, np.tan(th0) / rd, 1.0)
        x = np.where(np.isfinite(scale), xd * scale, xd)
        y = np.where(np.isfinite(scale), yd * scale, yd)
        for _ in range(MAX_ITER):
            fx_, fy_ = self._distort(x, y)
            ex, ey = fx_ - xd, fy_ - yd
            a, b, c, e = self._distort_jacobian(x, y)
            det = a * e - b * c
            with np.errstate(invalid="ignore", divide="ignore"):
                dx = (e * ex - b * ey) / det
                dy = (a * ey - c * ex) / det
            x, y = x - dx, y - dy
            if np.all(~np.isfinite(dx) | (np.hypot(dx, dy) <= 1e-15 * (1.0 + np.hypot(x, y)))):
                break
        fx_, fy_ = self._distort(x, y)
        a, b, c, e = self._distort_jacobian(x, y)
        good = (np.hypot(fx_ - xd, fy_ - yd) <= 1e-12 * (1.0 + rd)) & (a * e - b * c > 0) \
            & (np.hypot(x, y) <= r_lim)
        return np.where(good, x, np.nan), np.where(good, y, np.nan)
