"""Scaramuzza's omnidirectional model, as OCamCalib's ``calib_results.txt``.

OCamCalib maps a pixel to a ray with the *direct* polynomial
``pol(r) = a0 + a1 r + … + aN rᴺ`` (``ocam_model.ss``, pixels): the ray of a point
at distance ``r`` from the centre, after undoing the affine term, is
``(x, y, pol(r))`` with ``z`` pointing *out of* the lens (``a0 < 0``). So the ray
angle from the optical axis is ``θ(r) = atan2(r, -pol(r))``, closed form; the
projection inverts it (bracketed Newton, to float64 accuracy; the file's own
inverse polynomial ``invpol`` is a fitted approximation of it and is not needed).

Axes: OCamCalib's first image coordinate is the *row*. A ray at angle θ,
direction ψ (x right, y down), lands at ``row = xc + ρ(c sin ψ + d cos ψ)``,
``col = yc + ρ(e sin ψ + cos ψ)`` with ``ρ = r(θ)``: ``xc yc`` are row and
column of the centre (0-based in files written by OCamCalib 3, "C convention"),
``c d e`` the affine (stretch) terms.

Here, in normalised units: ``fx = fy = -a0`` (``d rd/dθ = 1`` on the axis),
``cx = yc``, ``cy = xc``, coefficients ``c d e a0 a1 … aN``;
``xd = ρ̂ (cos ψ + e sin ψ)``, ``yd = ρ̂ (d cos ψ + c sin ψ)``, ``ρ̂ = r / (-a0)``.
Valid up to the first radius where ``θ(r)`` stops increasing (past 90° where the
lens reaches: OCamCalib describes fields of view beyond 180°).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.errors import GeometryError
from zbvideo.geometry.lens.base import F64, LensModel, fold_limit, newton_increasing, register

__all__ = ["OCam"]

#: Largest normalised radius examined for the fold (focal lengths; images end far sooner).
_RHO_CAP = 50.0
#: Most polynomial coefficients (OCamCalib fits degree 4 by default).
_MAX_POL = 13


@register
class OCam(LensModel):
    """Scaramuzza/OCamCalib: coefficients ``c d e a0 a1 … aN`` (``a0 < 0``, ``c - d e > 0``)."""

    name = "ocam"
    aliases = ("scaramuzza", "ocamcalib", "omnidirectional")
    param_names = ("c", "d", "e", *(f"a{i}" for i in range(_MAX_POL)))
    param_counts = tuple(range(4, 4 + _MAX_POL))
    by_count = False
    non_radial_terms = "affine terms"

    def __init__(self, params: Iterable[float] = (), where: str = "lens") -> None:
        vals = tuple(float(v) for v in params)
        self._rho_lim = 0.0
        if len(vals) >= 4 and all(math.isfinite(v) for v in vals):
            c, d, e, a0 = vals[:4]
            if not a0 < 0.0:
                raise GeometryError(f"{where}: the ocam model's a0 (ocam_model.ss(1)) must be "
                                    f"negative (minus the focal length in pixels), got {a0}")
            if not c - d * e > 0.0:
                raise GeometryError(f"{where}: the ocam model's affine terms c={c}, d={d}, "
                                    f"e={e} are singular or mirror the picture (c - d e <= 0)")
        super().__init__(vals, where)
        self.rd_limit = self._rho_lim
        # θ(ρ̂) sampled densely: the first guess of the projection's Newton iteration.
        self._rho_tab = np.linspace(0.0, self._rho_lim, 4097)
        self._theta_tab = self.theta_of(self._rho_tab)

    @property
    def f0(self) -> float:
        """``-a0``: the focal length in pixels (the lens's fx and fy)."""
        return -self.params[3]

    @property
    def pol(self) -> tuple[float, ...]:
        """The direct polynomial ``a0 … aN`` (pixels)."""
        return self.params[3:]

    @property
    def is_radial(self) -> bool:
        c, d, e = self.params[:3]
        return c == 1.0 and d == 0.0 and e == 0.0

    @property
    def odd_in_theta(self) -> bool:
        # θ(r) = atan2(r, -pol(r)) is odd in r when pol is even (a1, a3, ... all zero).
        return not any(self.pol[1::2])

    # -- θ of a normalised radius (closed form) ----------------------------------------------
    def _z(self, rho: F64) -> tuple[F64, F64]:
        """``-pol(r)/f0`` and its derivative in ρ̂ (normalised radius)."""
        f0 = self.f0
        r = rho * f0
        z = np.zeros_like(r)
        dz = np.zeros_like(r)
        for a in reversed(self.pol):
            dz = dz * r + z
            z = z * r + a
        return -z / f0, -dz

    def theta_of(self, rho: ArrayLike) -> F64:
        """Ray angle (radians) of a normalised radius ``ρ̂`` (no validity check)."""
        rho = np.asarray(rho, dtype=np.float64)
        z, _ = self._z(rho)
        return np.arctan2(rho, z)

    def _theta_slope(self, rho: F64) -> F64:
        """``dθ/dρ̂`` (1 on the axis)."""
        z, dz = self._z(rho)
        return (z - rho * dz) / (rho * rho + z * z)

    def _find_theta_limit(self) -> float:
        self._rho_lim = fold_limit(self._theta_slope, _RHO_CAP)
        return float(self.theta_of(np.asarray(self._rho_lim)))

    # -- the radial profile ------------------------------------------------------------------
    def radial(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        lim = self.theta_limit
        ok = (th >= 0.0) & (th <= lim)
        t = np.where(ok, th, 0.0)
        start = np.interp(t, self._theta_tab, self._rho_tab) if hasattr(self, "_rho_tab") \
            else None  # (no table while the constructor finds the limit)
        rho = newton_increasing(self.theta_of, self._theta_slope, t, self._rho_lim, start)
        return np.where(ok, rho, np.nan)

    def radial_slope(self, theta: ArrayLike) -> F64:
        rho = self.radial(theta)
        with np.errstate(invalid="ignore", divide="ignore"):
            return 1.0 / self._theta_slope(rho)

    def _inverse_radial(self, rd: F64) -> F64:
        return self.theta_of(rd)

    # -- with the affine term ------------------------------------------------------------------
    def project(self, theta: F64, cpsi: F64, spsi: F64) -> tuple[F64, F64]:
        c, d, e = self.params[:3]
        rho = self.radial(theta)
        return rho * (cpsi + e * spsi), rho * (d * cpsi + c * spsi)

    def unproject(self, xd: F64, yd: F64) -> tuple[F64, F64, F64]:
        if self.is_radial:
            return super().unproject(xd, yd)
        c, d, e = self.params[:3]
        det = c - d * e
        x = (c * xd - e * yd) / det
        y = (yd - d * xd) / det
        return super().unproject(x, y)
