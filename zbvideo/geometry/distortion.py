"""The local error functions K and D of Zorin & Barr §5.2: general maps and radial forms.

Notation (paper §5.2; docs/maths.md §6–§7 derive it, §9 lists the errata).
``T_plane`` maps a point ``(x, y)`` of the intermediate plane (focal-length units,
``r = hypot(x, y) = tan θ``) to a point ``(η, ξ)`` of the picture plane, normalised
so that the picture's radius is ``R0 = 1`` (``ρ(R) = 1`` for the radial maps of Equation 1).

Curvature error (zero-curvature condition), on ``T_plane``::

    K = R0² (η_xx² + η_yy² + 2η_xy² + ξ_xx² + ξ_yy² + 2ξ_xy²) / σ_min⁴

where σ_min is the smaller singular value of the Jacobian of ``T_plane``
(``σ_min² = ((A+C) - sqrt((A-C)² + 4B²))/2`` with ``A = η_x² + ξ_x²``,
``B = η_x η_y + ξ_x ξ_y``, ``C = η_y² + ξ_y²``). K is dimensionless and does
not change when the plane or the picture is scaled.

Direct-view error, on ``T_sphere`` in the local coordinates ``u = L dθ``,
``v = L sin θ dζ`` (``L = 1``)::

    D = σ_max² / σ_min² - 1  ≥ 0

of the Jacobian ``J_sphere = J_plane · M`` with, for ``x = tan θ cos ζ``,
``y = tan θ sin ζ``, ``M = [sec²θ (cos ζ, sin ζ)ᵀ, sec θ (-sin ζ, cos ζ)ᵀ]``
(the scan prints the fraction upside down, which would make D ≤ 0: erratum).

Radial maps ``ρ = ρ(r), ψ = φ`` have singular values ``ρ'`` (radial) and
``g = ρ/r`` (tangential) on the plane, and ``ρ' (1+r²)`` and ``g sqrt(1+r²)``
on the sphere, so::

    D = max(ρ'²(1+r²)², ρ²(1+1/r²)) / min(ρ'²(1+r²)², ρ²(1+1/r²)) - 1
    K = (ρ''² + (3/r²) (ρ/r - ρ')²) / min(ρ'², ρ²/r²)²

Errata in the K of the scanned paper, re-derived here from the general form:
the numerator has ``ρ''²`` (the scan's ``ρ'²`` would give a linear map K ≠ 0)
and the denominator is ``σ_min⁴``, the *square* of ``min(ρ'², ρ²/r²)``. The
derivation: write ``T_i = g(r) x_i``; then
``∂_j∂_k T_i = h (x_k δ_ij + x_j δ_ik + x_i δ_jk) + (h'/r) x_i x_j x_k`` with
``h = g'/r``. The sum of squares over ``i, j, k`` is rotation invariant;
at ``(r, 0)`` it is ``(3hr + h'r²)² + 3(hr)²``, and ``3hr + h'r² = 2g' + r g''
= ρ''`` while ``hr = g' = (ρ' - ρ/r)/r``.

Both errors vanish at ``r = 0`` for odd maps (``ρ''(0) = 0``); the closed forms
here take ``g = ρ/r`` and ``(ρ/r - ρ')/r`` from the caller so that they stay
finite and accurate there.

The functionals over a picture are in :mod:`~zbvideo.geometry.functionals`, the
choice of λ from μ in :mod:`~zbvideo.geometry.tradeoff`. Everything here is numpy/scipy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zbvideo.geometry.projection import LambdaField, check_lambda, d2rho_dr2, drho_dr

__all__ = [
    "DEFAULT_STEP",
    "PlaneMap",
    "curvature_error",
    "direct_view_error",
    "eq1_errors",
    "eq1_radial_parts",
    "map_errors",
    "plane_map",
    "radial_curvature_error",
    "radial_direct_view_error",
]

F64 = NDArray[np.float64]

#: A map of the plane ``(x, y) -> (η, ξ)``, vectorised over numpy arrays of one shape.
PlaneMap = Callable[[F64, F64], tuple[F64, F64]]

#: Relative finite-difference step: ``h = DEFAULT_STEP · (1 + r)``. The stencils are
#: fourth order, so truncation (~h⁴) and round-off (~ε/h² ≈ 2e-10) balance near here.
DEFAULT_STEP = 1e-3

# Five-point central stencils (offsets -2..2): first and second derivatives, O(h⁴).
_D1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0
_D2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0
_OFFSETS = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])


# -- general maps: finite differences ----------------------------------------------------


def _jets(t_map: PlaneMap, x: F64, y: F64, step: float) -> tuple[F64, F64, F64]:
    """First and second derivatives of a plane map by fourth-order central differences.

    Returns
    -------
    jac : ndarray, shape (..., 2, 2)
        ``[[η_x, η_y], [ξ_x, ξ_y]]``.
    hess : ndarray, shape (..., 2, 3)
        ``[[η_xx, η_yy, η_xy], [ξ_xx, ξ_yy, ξ_xy]]``.
    h : ndarray, shape (...)
        The step used at each point.
    """
    h = step * (1.0 + np.hypot(x, y))
    # Four lines through each point: x, y and the two diagonals (for the mixed term,
    # f_xy = (f_(1,1) - f_(1,-1)) / 4 from the second derivatives along the diagonals).
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
    off = _OFFSETS[:, None]  # (5, 1) against (4,) directions
    xs = x[..., None, None] + h[..., None, None] * (off * dirs[:, 0])
    ys = y[..., None, None] + h[..., None, None] * (off * dirs[:, 1])
    xs = np.moveaxis(np.moveaxis(xs, -1, 0), -1, 0)  # (5, 4, ...)
    ys = np.moveaxis(np.moveaxis(ys, -1, 0), -1, 0)
    eta, xi = t_map(np.ascontiguousarray(xs), np.ascontiguousarray(ys))
    out = np.stack([np.asarray(eta, np.float64), np.asarray(xi, np.float64)])  # (2, 5, 4, ...)
    d1 = np.tensordot(_D1, out, axes=([0], [1])) / h  # (2, 4, ...)
    d2 = np.tensordot(_D2, out, axes=([0], [1])) / (h * h)
    jac = np.stack([d1[:, 0], d1[:, 1]], axis=1)  # (2, 2, ...)
    hess = np.stack([d2[:, 0], d2[:, 1], (d2[:, 2] - d2[:, 3]) / 4.0], axis=1)  # (2, 3, ...)
    return np.moveaxis(jac, (0, 1), (-2, -1)), np.moveaxis(hess, (0, 1), (-2, -1)), h


def _singular_squares(j: F64) -> tuple[F64, F64, F64]:
    """``σ_max², σ_min²`` and ``σ_max² - σ_min²`` of 2×2 matrices ``(..., 2, 2)``.

    ``σ_min² = det² / σ_max²`` avoids the cancellation of ``(A+C) - sqrt(...)``.
    """
    a = j[..., 0, 0] ** 2 + j[..., 1, 0] ** 2
    b = j[..., 0, 0] * j[..., 0, 1] + j[..., 1, 0] * j[..., 1, 1]
    c = j[..., 0, 1] ** 2 + j[..., 1, 1] ** 2
    spread = np.hypot(a - c, 2.0 * b)
    smax2 = 0.5 * ((a + c) + spread)
    det = j[..., 0, 0] * j[..., 1, 1] - j[..., 0, 1] * j[..., 1, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        smin2 = det * det / smax2
    return smax2, smin2, spread


def _k_from_jets(jac: F64, hess: F64, r0: float) -> F64:
    num = np.sum(hess[..., :2] ** 2, axis=(-2, -1)) + 2.0 * np.sum(hess[..., 2] ** 2, axis=-1)
    _, smin2, _ = _singular_squares(jac)
    with np.errstate(divide="ignore", invalid="ignore"):
        return r0 * r0 * num / (smin2 * smin2)


def _d_from_jets(jac: F64, x: F64, y: F64) -> F64:
    r2 = x * x + y * y
    sec = np.sqrt(1.0 + r2)
    zeta = np.arctan2(y, x)
    cz, sz = np.cos(zeta), np.sin(zeta)
    # Columns of M = ∂(x, y)/∂(u, v): sec²θ (cos ζ, sin ζ) and sec θ (-sin ζ, cos ζ).
    m = np.empty((*x.shape, 2, 2))
    m[..., 0, 0] = sec * sec * cz
    m[..., 1, 0] = sec * sec * sz
    m[..., 0, 1] = -sec * sz
    m[..., 1, 1] = sec * cz
    js = jac @ m
    _, smin2, spread = _singular_squares(js)
    with np.errstate(divide="ignore", invalid="ignore"):
        return spread / smin2  # = σ_max²/σ_min² - 1, without cancellation


def _as_points(x: ArrayLike, y: ArrayLike) -> tuple[F64, F64]:
    xa, ya = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
    return np.array(xa), np.array(ya)


def map_errors(
    t_map: PlaneMap,
    x: ArrayLike,
    y: ArrayLike,
    *,
    r0: float = 1.0,
    step: float = DEFAULT_STEP,
) -> tuple[F64, F64]:
    """K and D of any plane map, by finite differences of the general definitions.

    Parameters
    ----------
    t_map : callable
        ``T_plane``: ``(x, y) -> (η, ξ)``, float64 arrays of any (matching) shape.
        It is evaluated at points up to ``2h`` from each ``(x, y)``.
    x, y : array_like of float
        Plane points (focal-length units, ``r = tan θ < ∞``), broadcast together.
    r0 : float
        ``R0``, the characteristic size of the picture in units of ``η, ξ``
        (1 for maps normalised to ``ρ(R) = 1``).
    step : float
        Relative step ``h = step · (1 + r)`` of the fourth-order stencils.

    Returns
    -------
    K, D : numpy.ndarray of float64
        Curvature and direct-view errors (dimensionless, ≥ 0), shape of the
        broadcast points. Accuracy ≈ 1e-9 relative for smooth maps; where the
        map is only C¹ (a per-angle λ crosses a key direction within ``2h``)
        K is not defined and the finite difference gives a bounded value.
    """
    xa, ya = _as_points(x, y)
    jac, hess, _ = _jets(t_map, xa, ya, step)
    return _k_from_jets(jac, hess, r0), _d_from_jets(jac, xa, ya)


def curvature_error(
    t_map: PlaneMap, x: ArrayLike, y: ArrayLike, *, r0: float = 1.0, step: float = DEFAULT_STEP
) -> F64:
    """Curvature error K of a plane map (see :func:`map_errors`)."""
    return map_errors(t_map, x, y, r0=r0, step=step)[0]


def direct_view_error(
    t_map: PlaneMap, x: ArrayLike, y: ArrayLike, *, step: float = DEFAULT_STEP
) -> F64:
    """Direct-view error D of a plane map (see :func:`map_errors`)."""
    return map_errors(t_map, x, y, step=step)[1]


def plane_map(lam: LambdaField | float, R: float) -> PlaneMap:
    """``T_plane`` of Equation 1 with a (per-direction) λ, normalised to ``ρ(R) = 1``.

    Parameters
    ----------
    lam : LambdaField or float
        λ; a field is evaluated at the direction ``φ = atan2(-y, x)`` (the raster's
        y points down, φ = 90° is up on screen, as in :mod:`~zbvideo.geometry.transform`).
    R : float
        Boundary radius ``tan Θ`` (> 0).

    Returns
    -------
    callable
        ``(x, y) -> (η, ξ)`` on float64 arrays, ``(η, ξ) = ρ(r)/r · (x, y)``.
    """
    field = lam if isinstance(lam, LambdaField) else LambdaField.constant(float(lam))
    check_lambda(np.asarray(field.values), math.atan(R))

    def t_map(x: F64, y: F64) -> tuple[F64, F64]:
        r = np.hypot(x, y)
        la = field(np.arctan2(-y, x))
        g = la / R + (1.0 - la) * _stereo_g(r) / _stereo_t(R)
        return x * g, y * g

    return t_map


# -- radial maps: closed forms -------------------------------------------------------


def radial_curvature_error(
    r: ArrayLike,
    g: ArrayLike,
    drho: ArrayLike,
    d2rho: ArrayLike,
    gap_over_r: ArrayLike | None = None,
) -> F64:
    """Closed-form K of a radial map ``ρ(r)``, ``ψ = φ`` (``R0 = 1``).

    ``K = (ρ''² + 3 ((ρ/r - ρ')/r)²) / min(ρ'², (ρ/r)²)²`` (docs/maths.md §9: the
    scanned paper prints ``ρ'²`` for ``ρ''²`` and omits the square of the minimum).

    Parameters
    ----------
    r : array_like of float
        Plane radius ≥ 0.
    g : array_like of float
        ``ρ/r`` (its limit ``ρ'(0)`` at r = 0).
    drho, d2rho : array_like of float
        ``ρ'(r)`` and ``ρ''(r)``.
    gap_over_r : array_like of float, optional
        ``(ρ/r - ρ')/r``; give it where it has a cancellation-free form (it tends
        to ``-ρ''(0)/2`` at r = 0). Computed from ``g`` and ``drho`` if omitted
        (then 0 is used at r = 0, exact for odd maps).

    Returns
    -------
    numpy.ndarray of float64
        K ≥ 0, broadcast shape.
    """
    r = np.asarray(r, np.float64)
    g = np.asarray(g, np.float64)
    drho = np.asarray(drho, np.float64)
    d2rho = np.asarray(d2rho, np.float64)
    if gap_over_r is None:
        with np.errstate(divide="ignore", invalid="ignore"):
            gap_over_r = np.where(r > 0.0, (g - drho) / r, 0.0)
    gap = np.asarray(gap_over_r, np.float64)
    smin2 = np.minimum(drho * drho, g * g)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (d2rho * d2rho + 3.0 * gap * gap) / (smin2 * smin2)


def radial_direct_view_error(r: ArrayLike, g: ArrayLike, drho: ArrayLike) -> F64:
    """Closed-form D of a radial map: ``max(a, b)/min(a, b) - 1``.

    ``a = ρ'²(1+r²)²`` and ``b = ρ²(1 + 1/r²) = g²(1+r²)`` are the squared singular
    values of ``T_sphere`` (radial and tangential); both are divided by ``1+r²``.

    Parameters
    ----------
    r : array_like of float
        Plane radius ≥ 0.
    g : array_like of float
        ``ρ/r`` (``ρ'(0)`` at r = 0).
    drho : array_like of float
        ``ρ'(r)``.

    Returns
    -------
    numpy.ndarray of float64
        D ≥ 0, broadcast shape.
    """
    r = np.asarray(r, np.float64)
    a = np.asarray(drho, np.float64) ** 2 * (1.0 + r * r)
    b = np.asarray(g, np.float64) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(a - b) / np.minimum(a, b)


def _stereo_t(r: ArrayLike) -> F64:
    """``tan(θ/2) = r / (sqrt(1+r²) + 1)``."""
    r = np.asarray(r, np.float64)
    return r / (np.sqrt(1.0 + r * r) + 1.0)


def _stereo_g(r: ArrayLike) -> F64:
    """``tan(θ/2) / r = 1 / (sqrt(1+r²) + 1)``, finite at r = 0."""
    r = np.asarray(r, np.float64)
    return 1.0 / (np.sqrt(1.0 + r * r) + 1.0)


def eq1_radial_parts(r: ArrayLike, lam: ArrayLike, R: float) -> tuple[F64, F64, F64, F64]:
    """``g = ρ/r``, ``ρ'``, ``ρ''`` and ``(ρ/r - ρ')/r`` of Equation 1, cancellation-free.

    The perspective term cancels exactly in ``ρ/r - ρ'``; the stereographic one
    gives ``s/r - s' = r² / (q (q+1)²)`` with ``q = sqrt(1+r²)``.

    Parameters
    ----------
    r : array_like of float
        Plane radius ≥ 0.
    lam : array_like of float
        λ in [0, 1].
    R : float
        Boundary radius ``tan Θ``.

    Returns
    -------
    g, drho, d2rho, gap_over_r : numpy.ndarray of float64
        Broadcast shape.
    """
    r = np.asarray(r, np.float64)
    lam = np.asarray(lam, np.float64)
    big_t = float(_stereo_t(R))
    q = np.sqrt(1.0 + r * r)
    g = lam / R + (1.0 - lam) * _stereo_g(r) / big_t
    gap_over_r = (1.0 - lam) / big_t * r / (q * (q + 1.0) ** 2)
    return g, drho_dr(r, lam, R), d2rho_dr2(r, lam, R), gap_over_r


def eq1_errors(r: ArrayLike, lam: ArrayLike, R: float) -> tuple[F64, F64]:
    """Closed-form K and D of Equation 1 at plane radii ``r``.

    Parameters
    ----------
    r : array_like of float
        Plane radius ≥ 0 (``tan θ``).
    lam : array_like of float
        λ in [0, 1], broadcast against ``r``.
    R : float
        Boundary radius ``tan Θ`` (ρ(R) = 1, R0 = 1).

    Returns
    -------
    K, D : numpy.ndarray of float64
        Broadcast shape; both 0 at r = 0.

    Examples
    --------
    λ = 1 is perspective, ρ = r/R: ``D = (1+r²) - 1 = r²`` and K = 0.

    >>> k, d = eq1_errors(0.5, 1.0, 1.0)
    >>> float(k), round(float(d), 12)
    (0.0, 0.25)
    """
    g, d1, d2, gap = eq1_radial_parts(r, lam, R)
    return radial_curvature_error(r, g, d1, d2, gap), radial_direct_view_error(r, g, d1)
