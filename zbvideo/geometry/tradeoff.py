"""The paper's trade-off (§5.3): ``𝓕 = μ 𝓚 + (1-μ) 𝓓`` and the λ of Equation 1 that minimises it.

𝓚 and 𝓓 are the sup norms of the closed-form K and D of Equation 1
(:mod:`~zbvideo.geometry.distortion`) over the disc of radius ``R = tan Θ``;
docs/maths.md §8 states the functional and how λ is found. Everything here is
numpy/scipy only.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.distortion import eq1_errors
from zbvideo.geometry.functionals import radial_sup
from zbvideo.geometry.projection import check_lambda

__all__ = [
    "eq1_sup",
    "lambda_for_camera",
    "lambda_from_mu",
    "tradeoff",
]

F64 = NDArray[np.float64]


def _check_mu(mu: float) -> float:
    mu = float(mu)
    if not (math.isfinite(mu) and 0.0 <= mu <= 1.0):
        raise InvalidArgumentError(f"mu {mu!r} is outside [0, 1]: give a value from 0 to 1")
    return mu


def _check_R(R: float) -> float:
    R = float(R)
    if not (math.isfinite(R) and R > 0.0):
        raise GeometryError(
            f"boundary radius {R!r} is not a positive number: the field of view must be "
            "between 0 and 180 degrees"
        )
    return R


def eq1_sup(lam: ArrayLike, R: float, n: int = 257) -> tuple[F64, F64]:
    """Sup over ``r ∈ [0, R]`` of K and D of Equation 1, for many λ at once.

    Sampled on ``n`` radii (ends included) and refined by Brent's method around
    the best sample of each λ.

    Parameters
    ----------
    lam : array_like of float
        λ values in [0, 1], any shape.
    R : float
        Boundary radius ``tan Θ``.
    n : int
        Radii sampled.

    Returns
    -------
    K_sup, D_sup : numpy.ndarray of float64
        Shape of ``lam``.
    """
    R = _check_R(R)
    lam = np.asarray(lam, np.float64)
    check_lambda(lam, math.atan(R))
    flat = lam.ravel()
    ks, ds = np.empty(flat.shape), np.empty(flat.shape)
    for i, la in enumerate(flat):
        ks[i] = radial_sup(lambda r, la=la: eq1_errors(r, la, R)[0], 0.0, R, n)[0]
        ds[i] = radial_sup(lambda r, la=la: eq1_errors(r, la, R)[1], 0.0, R, n)[0]
    return ks.reshape(lam.shape), ds.reshape(lam.shape)


def tradeoff(mu: float, k_sup: ArrayLike, d_sup: ArrayLike) -> F64:
    """The paper's trade-off functional ``𝓕 = μ 𝓚 + (1-μ) 𝓓`` (no further scaling).

    K and D are used as the paper defines them (dimensionless, R0 = 1); they are
    not rescaled to a common range, so μ = 0.5 is not "half way" between λ = 0
    and λ = 1 (K is the larger of the two for wide fields of view).
    """
    mu = _check_mu(mu)
    return mu * np.asarray(k_sup, np.float64) + (1.0 - mu) * np.asarray(d_sup, np.float64)


def lambda_from_mu(mu: float, R: float, *, xtol: float = 1e-10) -> float:
    """The λ of Equation 1 that minimises ``μ 𝓚 + (1-μ) 𝓓`` (sup norms, paper §5.3).

    The sup norms are taken over the disc of radius ``R = tan Θ`` (the paper's
    setting), which is also the sup over a picture rectangle whose farthest
    corner is at R (the rectangle contains every radius from 0 to R). 𝓚 falls
    and 𝓓 rises with λ, so the minimiser moves from λ = 0 at μ = 0 to λ = 1 at
    μ = 1 and is nondecreasing in μ (the cross difference ``𝓚 - 𝓓`` falls in λ).

    Parameters
    ----------
    mu : float
        μ in [0, 1]: 0 ignores curvature (stereographic), 1 ignores shape.
    R : float
        Boundary radius ``tan Θ`` (a picture's corner radius), Θ < 90°.
    xtol : float
        Tolerance of the bounded Brent search on λ. The trade-off is flat at its
        minimum, so λ is determined to about 1e-7 (a change of R in its last bit
        can move it by that much); F at the returned λ is within ~1e-14 of the
        minimum.

    Returns
    -------
    float
        λ in [0, 1].

    Raises
    ------
    InvalidArgumentError
        If μ is outside [0, 1].
    GeometryError
        If R is not positive and finite.
    """
    from scipy.optimize import minimize_scalar

    mu = _check_mu(mu)
    R = _check_R(R)
    if mu == 0.0:
        return 0.0
    if mu == 1.0:
        return 1.0
    grid = np.linspace(0.0, 1.0, 65)
    ks, ds = eq1_sup(grid, R, n=129)
    f = tradeoff(mu, ks, ds)
    i = int(np.argmin(f))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]

    def objective(la: float) -> float:
        k, d = eq1_sup(np.array([la]), R)
        return float(tradeoff(mu, k, d)[0])

    res = minimize_scalar(objective, bounds=(float(lo), float(hi)), method="bounded",
                          options={"xatol": xtol})
    best = float(res.x)
    # The bounded search never evaluates the bracket ends; keep an end if it is better.
    for cand in (float(lo), float(hi)):
        if objective(cand) < objective(best):
            best = cand
    return min(1.0, max(0.0, best))


def lambda_for_camera(mu: float, camera: Camera) -> float:
    """:func:`lambda_from_mu` for a picture: ``R`` is the camera's corner radius.

    This is what ``--mu`` on ``correct`` means: the λ of Equation 1 that minimises
    ``μ𝓚 + (1-μ)𝓓`` (sup norms) over this picture (corner framing, ρ(R) = 1 at
    its farthest corner).

    Parameters
    ----------
    mu : float
        μ in [0, 1].
    camera : Camera
        The input's intrinsics.

    Returns
    -------
    float
        λ in [0, 1].
    """
    return lambda_from_mu(mu, camera.corner_radius())
