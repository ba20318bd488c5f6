"""The minimax problem of Zorin & Barr §5.3, solved numerically (beyond the paper).

Problem. For a boundary radius ``R = tan Θ`` and a trade-off μ in [0, 1], find
a radial map ``ρ(r)`` on ``[0, R]`` with ``ρ(0) = 0``, ``ρ(R) = 1``,
``ρ''(0) = 0`` and ``ρ' > 0`` (monotone) that minimises::

    𝓕[ρ] = max_{0 ≤ r ≤ R} F(ρ, r),   F = μ K(ρ, r) + (1 - μ) D(ρ, r)

with the closed-form radial K and D of :mod:`~zbvideo.geometry.distortion`
(pointwise F, as the paper states it; note that this is not in general
``μ 𝓚 + (1-μ) 𝓓``, because K and D need not peak at the same radius).

Parametrisation. ``ρ(r) = r · g(s)``, ``s = (r/R)²``, so ``ρ(0) = 0`` and
``ρ''(0) = 0`` hold for every ``g`` (ρ is odd), and::

    g(s) = g_λ(s) + (1/R) Σ_{k=1..n} c_k (T_k(2s - 1) - 1)

with ``g_λ = ρ_λ/r`` of Equation 1 and ``T_k`` the Chebyshev polynomials. The
correction vanishes at ``s = 1``, so ``ρ(R) = 1`` for every coefficient vector,
and ``c = 0`` is Equation 1 itself: the family contains Equation 1, so its
optimum can only be better than Equation 1's best λ.

Solver. ``F = max`` of four smooth branches (``K = max(N/ρ'⁴, N/g⁴)``,
``D = max(a/b, b/a) - 1``), so the minimax is the smooth epigraph problem
``min t`` subject to ``t ≥ branch(r_m)`` at collocation radii ``r_m`` and
``ρ'(r_m) > 0``, solved with SLSQP from Equation 1's best λ; the result is
re-evaluated on a dense grid (with Brent refinement) and kept only where it is
better there than the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import chebyshev as cheb
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.distortion import (
    eq1_radial_parts,
    radial_curvature_error,
    radial_direct_view_error,
)
from zbvideo.geometry.functionals import radial_sup
from zbvideo.geometry.tradeoff import _check_mu, _check_R

__all__ = ["MinimaxResult", "RadialProfile", "eq1_minimax", "optimal_profile", "solve_minimax"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class RadialProfile:
    """A radial map ``ρ(r) = r·g((r/R)²)``: Equation 1 plus a Chebyshev correction.

    Parameters
    ----------
    R : float
        Boundary radius ``tan Θ``; ``ρ(R) = 1``.
    lam : float
        λ of the Equation 1 part.
    coeffs : tuple of float
        ``c_1 … c_n`` of the correction (empty: Equation 1).
    """

    R: float
    lam: float
    coeffs: tuple[float, ...] = ()
    _c: F64 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_R(self.R)
        c = np.asarray(self.coeffs, np.float64)
        full = np.concatenate([[-c.sum()], c]) / self.R  # Σ c_k (T_k - 1) / R
        object.__setattr__(self, "_c", full)

    def parts(self, r: ArrayLike) -> tuple[F64, F64, F64, F64]:
        """``g = ρ/r``, ``ρ'``, ``ρ''`` and ``(ρ/r - ρ')/r`` at radii ``r`` (cancellation-free).

        Parameters
        ----------
        r : array_like of float
            Plane radii ≥ 0.

        Returns
        -------
        g, drho, d2rho, gap_over_r : numpy.ndarray of float64
        """
        r = np.asarray(r, np.float64)
        g, d1, d2, gap = eq1_radial_parts(r, self.lam, self.R)
        if len(self._c) > 1:
            R2 = self.R * self.R
            s = r * r / R2
            u = 2.0 * s - 1.0
            c0 = cheb.chebval(u, self._c)
            cs = 2.0 * cheb.chebval(u, cheb.chebder(self._c))  # d/ds
            css = 4.0 * cheb.chebval(u, cheb.chebder(self._c, 2))
            g = g + c0
            d1 = d1 + c0 + 2.0 * s * cs
            d2 = d2 + (2.0 * r / R2) * (3.0 * cs + 2.0 * s * css)
            gap = gap - 2.0 * r * cs / R2
        return g, d1, d2, gap

    def rho(self, r: ArrayLike) -> F64:
        """ρ(r) (dimensionless, 1 at r = R)."""
        r = np.asarray(r, np.float64)
        return r * self.parts(r)[0]

    def drho(self, r: ArrayLike) -> F64:
        """ρ'(r)."""
        return self.parts(r)[1]

    def errors(self, r: ArrayLike) -> tuple[F64, F64]:
        """Closed-form K and D at radii ``r``."""
        g, d1, d2, gap = self.parts(r)
        return radial_curvature_error(r, g, d1, d2, gap), radial_direct_view_error(r, g, d1)

    def tradeoff(self, r: ArrayLike, mu: float) -> F64:
        """Pointwise ``F = μK + (1-μ)D``."""
        k, d = self.errors(r)
        return mu * k + (1.0 - mu) * d

    def sup(self, mu: float, n: int = 2049) -> tuple[float, float]:
        """``max_{[0, R]} F`` (dense samples + Brent refinement) and its radius."""
        return radial_sup(lambda r: self.tradeoff(r, mu), 0.0, self.R, n)

    def is_monotone(self, n: int = 4097) -> bool:
        """True when ρ' > 0 on ``[0, R]`` (checked on ``n`` radii)."""
        return bool(np.all(self.drho(np.linspace(0.0, self.R, n)) > 0.0))

    def inverse(self, rho: ArrayLike) -> F64:
        """``r = ρ⁻¹(ρ)`` for ρ in [0, 1] (bisection, then Newton; monotone profiles only).

        Parameters
        ----------
        rho : array_like of float
            Transformed radii in [0, 1].

        Returns
        -------
        numpy.ndarray of float64
            Plane radii in [0, R]; NaN outside [0, 1] (1 + a few ulps counts as 1).
        """
        p = np.asarray(rho, np.float64)
        lo = np.zeros(p.shape)
        hi = np.full(p.shape, self.R)
        for _ in range(30):  # brackets to ~R·1e-9, then Newton finishes
            mid = 0.5 * (lo + hi)
            above = self.rho(mid) > p
            hi = np.where(above, mid, hi)
            lo = np.where(above, lo, mid)
        r = 0.5 * (lo + hi)
        for _ in range(4):
            r = np.clip(r - (self.rho(r) - p) / self.drho(r), lo, hi)
        # ρ(R) is 1 up to rounding (it can come out one ulp above): that is still R.
        ok = np.isfinite(p) & (p >= 0.0) & (p <= 1.0 + _RHO_ROUNDING)
        return np.where(ok, r, np.nan)


#: How far above 1 a computed ρ(R) may come out from rounding alone (a few ulps).
_RHO_ROUNDING = 8 * np.finfo(np.float64).eps


@dataclass(frozen=True)
class MinimaxResult:
    """Equation 1 at its best λ against the numerical minimax optimum, for one FOV and μ.

    Attributes
    ----------
    fov_deg : float
        Field of view ``2Θ`` (the disc of radius ``R = tan Θ``), degrees.
    mu : float
        Trade-off weight.
    eq1 : RadialProfile
        Equation 1 at the λ minimising ``max_r F``.
    eq1_F : float
        Its ``max_r F``.
    optimum : RadialProfile
        The best profile found.
    optimum_F : float
        Its ``max_r F`` on the dense check grid.
    success : bool
        Whether SLSQP reported convergence (the optimum is kept only when it
        improves on Equation 1 on the dense grid, either way).
    """

    fov_deg: float
    mu: float
    eq1: RadialProfile
    eq1_F: float
    optimum: RadialProfile
    optimum_F: float
    success: bool

    @property
    def gap(self) -> float:
        """``eq1_F - optimum_F`` (≥ 0)."""
        return self.eq1_F - self.optimum_F

    @property
    def relative_gap(self) -> float:
        """``gap / eq1_F`` (0 when both are 0)."""
        return self.gap / self.eq1_F if self.eq1_F > 0 else 0.0

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly summary."""
        return {"fov_deg": self.fov_deg, "mu": self.mu, "eq1_lambda": self.eq1.lam,
                "eq1_F": self.eq1_F, "optimum_F": self.optimum_F, "gap": self.gap,
                "relative_gap": self.relative_gap, "optimum_lambda": self.optimum.lam,
                "optimum_coeffs": list(self.optimum.coeffs), "success": self.success}


def _fov_to_R(fov_deg: float) -> float:
    if not (math.isfinite(fov_deg) and 0.0 < fov_deg < 180.0):
        raise GeometryError(f"field of view {fov_deg!r}° is outside (0°, 180°)")
    return math.tan(math.radians(fov_deg) / 2.0)


def eq1_minimax(mu: float, R: float, n: int = 1025) -> tuple[float, float]:
    """The λ of Equation 1 minimising ``max_{[0,R]} (μK + (1-μ)D)`` (pointwise F).

    Parameters
    ----------
    mu : float
        μ in [0, 1].
    R : float
        Boundary radius ``tan Θ``.
    n : int
        Radii sampled per evaluation.

    Returns
    -------
    lam, F : float
    """
    mu = _check_mu(mu)
    R = _check_R(R)

    def objective(lam: float) -> float:
        return RadialProfile(R, lam).sup(mu, n)[0]

    grid = np.linspace(0.0, 1.0, 41)
    vals = np.array([objective(float(v)) for v in grid])
    i = int(np.argmin(vals))
    lo, hi = float(grid[max(i - 1, 0)]), float(grid[min(i + 1, len(grid) - 1)])
    res = minimize_scalar(objective, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10})
    cands = [(float(res.fun), float(res.x)), (float(vals[i]), float(grid[i]))]
    f_best, lam_best = min(cands)
    return lam_best, f_best


def solve_minimax(
    fov_deg: float,
    mu: float,
    *,
    degree: int = 6,
    nodes: int = 160,
    maxiter: int = 300,
) -> MinimaxResult:
    """Solve the §5.3 minimax problem for the disc of a field of view.

    The correction's degree is raised in steps of two up to ``degree``, each
    solve starting from the best profile so far (high degrees started cold
    stall in SLSQP's line search); the best profile on the dense check grid is
    returned, Equation 1 itself if nothing beats it.

    Parameters
    ----------
    fov_deg : float
        Field of view ``2Θ`` in degrees, in (0, 180).
    mu : float
        μ in [0, 1].
    degree : int
        Largest number ``n`` of Chebyshev correction terms (0: Equation 1 only).
    nodes : int
        Collocation radii of the epigraph constraints (≥ 8).
    maxiter : int
        SLSQP iterations per degree.

    Returns
    -------
    MinimaxResult
    """
    R = _fov_to_R(fov_deg)
    mu = _check_mu(mu)
    if degree < 0 or nodes < 8:
        raise InvalidArgumentError("solve_minimax needs degree ≥ 0 and at least 8 nodes")
    lam0, f0 = eq1_minimax(mu, R)
    start = RadialProfile(R, lam0)
    best, f_best, ok = start, f0, True
    if f0 == 0.0 or degree == 0:
        return MinimaxResult(fov_deg, mu, start, f0, start, f0, ok)
    # Collocation radii: uniform plus clustering towards R, where the errors peak.
    k = np.arange(1, nodes + 1) / nodes
    r_nodes = np.unique(np.concatenate([R * k, R * np.sin(0.5 * math.pi * k)]))
    degrees = sorted({*range(2, degree + 1, 2), degree})
    for deg in degrees:
        z0 = np.concatenate([[best.lam], best.coeffs, np.zeros(deg - len(best.coeffs)),
                             [f_best / f0]])
        z, success = _epigraph(R, mu, r_nodes, z0, f0, maxiter)
        cand = RadialProfile(R, float(z[0]), tuple(float(v) for v in z[1:-1]))
        if cand.is_monotone():
            f_cand = cand.sup(mu)[0]
            if f_cand < f_best:
                best, f_best, ok = cand, f_cand, success
    return MinimaxResult(fov_deg, mu, start, f0, best, f_best, ok)


def _epigraph(
    R: float, mu: float, r_nodes: F64, z0: F64, scale: float, maxiter: int
) -> tuple[F64, bool]:
    """SLSQP on ``min t`` s.t. ``t ≥ branch_i(r_m)/scale``, ``ρ'(r_m) > 0``.

    ``z = (λ, c_1 … c_n, t)``; returns the final ``z`` and SLSQP's success flag.
    """
    n = len(z0) - 2

    def unpack(z: F64) -> RadialProfile:
        return RadialProfile(R, float(z[0]), tuple(float(v) for v in z[1:-1]))

    def cons(z: F64) -> F64:
        g, d1, d2, gap = unpack(z).parts(r_nodes)
        with np.errstate(all="ignore"):
            num = d2 * d2 + 3.0 * gap * gap
            k1, k2 = num / d1**4, num / g**4  # K = max of the two
            a, b = d1 * d1 * (1.0 + r_nodes * r_nodes), g * g
            da, db = a / b - 1.0, b / a - 1.0  # D = max of the two
            br = [mu * kk + (1.0 - mu) * dd for kk in (k1, k2) for dd in (da, db)]
            out = np.concatenate([z[-1] - np.concatenate(br) / scale,
                                  d1 * R - 1e-3])  # ρ' > 0 with a margin (ρ' ~ 1/R)
        return np.where(np.isfinite(out), out, -1e6)

    bounds = [(0.0, 1.0)] + [(None, None)] * n + [(0.0, None)]
    grad = np.zeros(len(z0))
    grad[-1] = 1.0
    res = minimize(lambda z: z[-1], z0, jac=lambda z: grad,
                   constraints=[{"type": "ineq", "fun": cons}], bounds=bounds,
                   method="SLSQP", options={"maxiter": maxiter, "ftol": 1e-12})
    return np.asarray(res.x, np.float64), bool(res.success)


def optimal_profile(R: float, mu: float, *, degree: int = 6, nodes: int = 100) -> RadialProfile:
    """The minimax-optimal radial map for a boundary radius (a picture's corner radius).

    A radial ``ρ(r)`` with ``ρ(R) = 1``, usable in place of Equation 1 (it has
    :meth:`RadialProfile.rho`, :meth:`RadialProfile.drho` and
    :meth:`RadialProfile.inverse`); Equation 1 at its best λ when nothing beats it.
    Solving takes seconds (see :func:`solve_minimax`).

    Parameters
    ----------
    R : float
        Boundary radius ``tan Θ``, Θ < 90°.
    mu : float
        μ in [0, 1].
    degree, nodes : int
        As for :func:`solve_minimax`.
    """
    R = _check_R(R)
    fov = math.degrees(2.0 * math.atan(R))
    return solve_minimax(fov, mu, degree=degree, nodes=nodes).optimum
