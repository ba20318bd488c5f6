"""Equation 1 of Zorin & Barr (1995), its inverse and the per-angle λ field.

docs/maths.md §1–§5 derives what follows. On the intermediate plane a point at
angle θ from the optical axis sits at radius ``r = tan θ``; the picture's
boundary radius is ``R = tan Θ``; the transformed radius ``ρ`` is normalised so
that ``ρ(R) = 1``. Equation 1, written in angles so that it stays accurate for
every θ < 90°::

    ρ(θ) = λ · tan θ / tan Θ + (1 - λ) · tan(θ/2) / tan(Θ/2)

λ = 1 is plain perspective, λ = 0 the stereographic projection. The inverse
substitutes ``t = tan(θ/2)``::

    h(t) = a · t / (1 - t²) + b · t = ρ,   a = 2λ / tan Θ,   b = (1-λ) / tan(Θ/2)

``h`` is increasing and convex on [0, 1), so Newton's method started from an
upper bound of the root converges monotonically from above (no overshoot) and
quadratically; the upper bound is the smaller of the two single-term inverses
(``a·t/(1-t²) = ρ`` solved as a quadratic, ``b·t = ρ``). Every function here is
vectorised over numpy arrays and uses float64.

When Θ ≥ 90° (fisheye inputs whose field of view reaches 180°) ``tan Θ`` does
not exist and only λ = 0 is defined; :func:`check_lambda` enforces that.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError

if TYPE_CHECKING:
    from scipy.interpolate import PchipInterpolator

__all__ = [
    "LambdaField",
    "check_lambda",
    "d2rho_dr2",
    "dm_dlambda",
    "drho_dr",
    "inverse_r",
    "inverse_t",
    "inverse_theta",
    "refine_r",
    "rho_of_r",
    "rho_of_theta",
]

F64 = NDArray[np.float64]

#: Newton iterations are capped here. tests/test_projection.py measures what is used for full
#: accuracy on radii up to 1.05 × the corner: ≤ 6 up to a 120° field of view, ≤ 8 to 170°,
#: ≤ 16 at 179.9° (there the start value sits near the pole at 90°, where steps only double 1 - t).
_MAX_NEWTON = 40


def check_lambda(lam: ArrayLike, theta_max: float) -> None:
    """Validate λ values against the boundary angle.

    Parameters
    ----------
    lam : array_like of float
        λ values; each must lie in [0, 1].
    theta_max : float
        Θ in radians, in (0, π). For Θ ≥ π/2 only λ = 0 is defined.

    Raises
    ------
    InvalidArgumentError
        If a λ lies outside [0, 1] or is not finite.
    GeometryError
        If Θ is out of range, or λ > 0 where Θ ≥ 90°.
    """
    arr = np.asarray(lam, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr > 1.0):
        bad = arr[~(np.isfinite(arr) & (arr >= 0.0) & (arr <= 1.0))].ravel()[0]
        raise InvalidArgumentError(f"lambda {bad!r} is outside [0, 1]: give a value from 0 to 1")
    if not (0.0 < theta_max < math.pi) or not math.isfinite(theta_max):
        raise GeometryError(
            f"boundary angle {math.degrees(theta_max)!r}° is outside (0°, 180°)"
        )
    if theta_max >= math.pi / 2 and np.any(arr > 0.0):
        raise GeometryError(
            f"the picture reaches {math.degrees(2 * theta_max):.1f}° across, beyond what a "
            "perspective projection can show: only lambda 0 (stereographic) is defined there"
        )


def _coefficients(lam: F64 | float, theta_max: float) -> tuple[F64, F64]:
    """Return ``(a, b)`` of the cubic for λ and Θ (``a`` is 0 when λ = 0)."""
    lam = np.asarray(lam, dtype=np.float64)
    half = math.tan(theta_max / 2.0)
    if theta_max < math.pi / 2:
        a = 2.0 * lam / math.tan(theta_max)
    else:  # only λ = 0 reaches here (check_lambda)
        a = np.zeros_like(lam)
    b = (1.0 - lam) / half
    return a, b


def rho_of_theta(theta: ArrayLike, lam: ArrayLike, theta_max: float) -> F64:
    """Equation 1 in angle form: transformed radius of a ray at angle θ.

    Parameters
    ----------
    theta : array_like of float
        Angle θ from the optical axis, radians, in [0, π/2) (or [0, π) when λ = 0).
    lam : array_like of float
        λ in [0, 1], broadcast against ``theta``.
    theta_max : float
        Θ in radians: the angle of the boundary radius where ρ = 1.

    Returns
    -------
    numpy.ndarray of float64
        ρ(θ), dimensionless (1 at θ = Θ), shape of the broadcast inputs.
    """
    theta = np.asarray(theta, dtype=np.float64)
    lam = np.asarray(lam, dtype=np.float64)
    a, b = _coefficients(lam, theta_max)
    t = np.tan(theta / 2.0)
    # a·t/(1-t²) = λ tanθ / tanΘ, written with t so that both terms share one tan.
    persp = np.where(a == 0.0, 0.0, a * t / ((1.0 - t) * (1.0 + t)))
    return persp + b * t


def rho_of_r(r: ArrayLike, lam: ArrayLike, R: float) -> F64:
    """Equation 1 on the intermediate plane: ρ(r) with ``r = tan θ``, ``R = tan Θ``.

    Parameters
    ----------
    r : array_like of float
        Radius on the intermediate plane (≥ 0, units of focal length).
    lam : array_like of float
        λ in [0, 1].
    R : float
        Boundary radius (> 0) where ρ = 1.

    Returns
    -------
    numpy.ndarray of float64
        ρ(r), dimensionless.
    """
    r = np.asarray(r, dtype=np.float64)
    lam = np.asarray(lam, dtype=np.float64)
    # tan(θ/2) = r / (sqrt(r²+1) + 1): no cancellation near r = 0 (docs/maths.md §2).
    t = r / (np.sqrt(r * r + 1.0) + 1.0)
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    return lam * r / R + (1.0 - lam) * t / T


def drho_dr(r: ArrayLike, lam: ArrayLike, R: float) -> F64:
    """First derivative ρ'(r) of Equation 1.

    ``ρ' = λ/R + (1-λ)/tan(Θ/2) · (1 + t²) / (2 (1 + r²))`` with ``t = tan(θ/2)``,
    from ``dθ/dr = 1/(1+r²)`` and ``d tan(θ/2)/dθ = (1+t²)/2``.

    Parameters
    ----------
    r : array_like of float
        Radius (≥ 0).
    lam : array_like of float
        λ in [0, 1].
    R : float
        Boundary radius (> 0).

    Returns
    -------
    numpy.ndarray of float64
        dρ/dr, per unit of r.
    """
    r = np.asarray(r, dtype=np.float64)
    lam = np.asarray(lam, dtype=np.float64)
    t = r / (np.sqrt(r * r + 1.0) + 1.0)
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    return lam / R + (1.0 - lam) / T * (1.0 + t * t) / (2.0 * (1.0 + r * r))


def d2rho_dr2(r: ArrayLike, lam: ArrayLike, R: float) -> F64:
    """Second derivative ρ''(r) of Equation 1 (only the stereographic term curves).

    With ``s(r) = tan(θ/2) = r/(sqrt(1+r²)+1)``, ``s' = 1/(sqrt(1+r²)(sqrt(1+r²)+1))``
    and ``s'' = -r (2 sqrt(1+r²) + 1) / ((1+r²)^{3/2} (sqrt(1+r²)+1)²)``.

    Parameters
    ----------
    r : array_like of float
        Radius (≥ 0).
    lam : array_like of float
        λ in [0, 1].
    R : float
        Boundary radius (> 0).

    Returns
    -------
    numpy.ndarray of float64
        d²ρ/dr², per unit of r².
    """
    r = np.asarray(r, dtype=np.float64)
    lam = np.asarray(lam, dtype=np.float64)
    q = np.sqrt(1.0 + r * r)
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    s2 = -r * (2.0 * q + 1.0) / (q**3 * (q + 1.0) ** 2)
    return (1.0 - lam) / T * s2


def inverse_t(rho: ArrayLike, lam: ArrayLike, theta_max: float) -> F64:
    """Solve Equation 1 for ``t = tan(θ/2)``.

    Parameters
    ----------
    rho : array_like of float
        Transformed radius ρ ≥ 0.
    lam : array_like of float
        λ in [0, 1], broadcast against ``rho``.
    theta_max : float
        Θ in radians.

    Returns
    -------
    numpy.ndarray of float64
        ``t`` in [0, 1) for λ > 0. For λ = 0 the exact ``t = ρ tan(Θ/2)`` is
        returned, which is ≥ 1 when the ray lies at or beyond 90° (not visible
        in a perspective picture; callers decide). NaN where ρ is NaN or < 0.

    Notes
    -----
    Newton on the increasing convex ``h(t) = a t/(1-t²) + b t``, started at an
    upper bound of the root, decreases monotonically to it; iteration stops
    when a step no longer shrinks ``t``, which happens at the float64
    resolution of the root (relative error ≲ 1e-15).
    """
    rho = np.asarray(rho, dtype=np.float64)
    lam = np.asarray(lam, dtype=np.float64)
    rho, lam = np.broadcast_arrays(rho, lam)
    a, b = _coefficients(lam, theta_max)
    out = np.full(rho.shape, np.nan)
    ok = np.isfinite(rho) & (rho >= 0.0)
    zero_a = ok & (a == 0.0)
    out[zero_a] = rho[zero_a] / b[zero_a]
    work = ok & (a > 0.0)
    if not np.any(work):
        return out
    p, aa, bb = rho[work], a[work], b[work]
    # Root of a·t/(1-t²) = ρ  ⇔  ρ t² + a t - ρ = 0, stable form of the positive root.
    t_quad = 2.0 * p / (aa + np.sqrt(aa * aa + 4.0 * p * p))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lin = np.where(bb > 0.0, p / bb, np.inf)
    t = np.minimum(t_quad, t_lin)
    active = np.ones(t.shape, dtype=bool)
    for _ in range(_MAX_NEWTON):
        ta = t[active]
        pa, a_, b_ = p[active], aa[active], bb[active]
        om = (1.0 - ta) * (1.0 + ta)
        # om = 0 only when the start rounds to t = 1 (ρ far beyond the corner): NaN step, stop.
        with np.errstate(divide="ignore", invalid="ignore"):
            h = a_ * ta / om + b_ * ta - pa
            dh = a_ * (1.0 + ta * ta) / (om * om) + b_
            tn = ta - h / dh
        # From above the iterates decrease; a step that does not shrink t is at
        # the float64 floor of the root.
        moved = tn < ta
        ta = np.where(moved, tn, ta)
        t[active] = ta
        idx = np.flatnonzero(active)
        active[idx[~moved]] = False
        if not np.any(active):
            break
    out[work] = t
    return out


def inverse_theta(rho: ArrayLike, lam: ArrayLike, theta_max: float) -> F64:
    """Solve Equation 1 for θ (radians), ``θ = 2 atan t``.

    Parameters
    ----------
    rho, lam, theta_max
        As for :func:`inverse_t`.

    Returns
    -------
    numpy.ndarray of float64
        θ in radians (≥ π/2 only for λ = 0 rays beyond the perspective half-space).
    """
    return 2.0 * np.arctan(inverse_t(rho, lam, theta_max))


def inverse_r(rho: ArrayLike, lam: ArrayLike, R: float) -> F64:
    """Solve Equation 1 for the plane radius ``r = tan θ``.

    Parameters
    ----------
    rho : array_like of float
        Transformed radius ρ ≥ 0.
    lam : array_like of float
        λ in [0, 1].
    R : float
        Boundary radius ``tan Θ`` (> 0).

    Returns
    -------
    numpy.ndarray of float64
        ``r = 2t/((1-t)(1+t))``; NaN where the ray is at or beyond 90°.
    """
    t = inverse_t(rho, lam, math.atan(R))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 2.0 * t / ((1.0 - t) * (1.0 + t))
    return np.where(t < 1.0, r, np.nan)


def refine_r(rho: ArrayLike, lam: ArrayLike, R: float, start: ArrayLike,
             steps: int = 5) -> F64:
    """Solve Equation 1 for the plane radius by Newton's method from a given start.

    Parameters
    ----------
    rho : array_like of float
        Transformed radii ``ρ ≥ 0``.
    lam : array_like of float
        λ in [0, 1], broadcast against ``rho``.
    R : float
        Boundary radius ``tan Θ`` (> 0).
    start : array_like of float
        A guess of the radius per value (any; NaN or negative starts from 0), shape of
        the broadcast ``rho`` and ``lam``.
    steps : int
        Newton steps taken from the start.

    Returns
    -------
    numpy.ndarray of float64
        ``r`` with ``ρ(r) = λ r/R + (1-λ) t(r)/T = rho`` (``t = tan(θ/2)``,
        ``T = tan(Θ/2)``), to float64 resolution; where ``steps`` steps from the start do
        not settle (a poor start, or no root: a ray at or past 90°), the value of
        :func:`inverse_r` (NaN without a root).

    Notes
    -----
    ``ρ(r)`` is increasing and concave for ``r ≥ 0`` (``ρ'' = (1-λ) t''/T ≤ 0``, see
    :func:`d2rho_dr2`), so a Newton step from anywhere lands at or below the root (the
    tangent lies above the curve) and from below the iterates increase to it,
    quadratically: from a start within ~1e-4 relative a few steps reach the float64
    floor. The step is :func:`rho_of_r` over :func:`drho_dr`, written out to share
    ``√(1 + r²)``.
    """
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    rho, lam = np.broadcast_arrays(np.asarray(rho, dtype=np.float64),
                                   np.asarray(lam, dtype=np.float64))
    start = np.asarray(start, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        r = np.where(start >= 0.0, start, 0.0)  # NaN compares false: start from 0
    step = np.zeros_like(r)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(steps):
            s = np.sqrt(1.0 + r * r)
            t = r / (s + 1.0)
            f = lam * r / R + (1.0 - lam) * t / T - rho
            fp = lam / R + (1.0 - lam) * (1.0 + t * t) / (2.0 * T * s * s)
            step = f / fp
            r = np.maximum(r - step, 0.0)
        # Quadratic convergence: after a step of δ the error is ~δ²/r, at the float64 floor
        # once δ ≤ 1e-12 r.
        settled = np.abs(step) <= 1e-12 * r
    settled |= (rho == 0.0) & (r == 0.0)
    if not settled.all():
        miss = ~settled
        r[miss] = inverse_r(rho[miss], lam[miss], R)
    return r


def dm_dlambda(m: ArrayLike, q: ArrayLike, lam: float, R: float, dk: float) -> F64:
    """Exact λ-derivative of a constant-λ radial profile of Equation 1 (no lens).

    The plane radius of an output sample solves ``ρ(r, λ) = k(λ) √q``, with ``q`` the
    sample's squared normalised offset ``(dx/fx)² + (dy/fy)²`` and ``k`` the framing's
    zoom over R; its profile is ``M̃ = r / √q``.

    Parameters
    ----------
    m : array_like of float
        The profile ``M̃_λ(q)`` at ``q`` (NaN where nothing is defined).
    q : array_like of float
        ``(dx/fx)² + (dy/fy)²`` of the output samples (≥ 0), shape of ``m``.
    lam : float
        λ in [0, 1].
    R : float
        Boundary radius ``tan Θ`` (> 0).
    dk : float
        ``dk/dλ`` of the zoom ``k = zoom / R`` (0 when the framing does not depend on λ).

    Returns
    -------
    numpy.ndarray of float64
        ``∂M̃_λ(q)/∂λ`` at fixed q (NaN where ``m`` is).

    Notes
    -----
    With ``F(r, λ) = λ r/R + (1-λ) t(r)/T`` (``t = tan(θ/2) = r τ(r)``,
    ``τ = 1/(√(1+r²) + 1)``, ``T = t(R)``), differentiating ``F(r, λ) = k √q`` at fixed
    q gives ``F_r r' + F_λ = k' √q``, so ``M̃' = r'/√q = (k' - F_λ/√q) / F_r`` with
    ``F_λ = r/R - t/T = r (1/R - τ/T)``, hence ``F_λ/√q = M̃ (1/R - τ/T)``, and ``F_r``
    is :func:`drho_dr` (written with ``t²``). At q = 0 (r = 0, τ = 1/2) this is the
    limit, finite.
    """
    m = np.asarray(m, dtype=np.float64)
    r = m * np.sqrt(np.asarray(q, dtype=np.float64))
    tau = 1.0 / (np.sqrt(1.0 + r * r) + 1.0)
    t = r * tau
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    f_r = lam / R + (1.0 - lam) * (1.0 + t * t) / (2.0 * T * (1.0 + r * r))
    return (dk - m * (1.0 / R - tau / T)) / f_r


@dataclass(frozen=True)
class LambdaField:
    """λ as a function of the picture direction φ (paper §5.4).

    λ is keyed at a few directions and interpolated periodically around the
    circle with a shape-preserving cubic (PCHIP on the keys repeated over three
    turns), so it is C¹, never overshoots the keyed values and therefore never
    leaves [0, 1]. One key (or all keys equal) gives a constant field.

    Parameters
    ----------
    angles_deg : tuple of float
        Key directions in degrees, 0° pointing right and 90° up on screen.
        Taken modulo 360; must be distinct.
    values : tuple of float
        λ at each key, in [0, 1].
    """

    angles_deg: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.angles_deg) != len(self.values) or not self.values:
            raise InvalidArgumentError("lambda field needs one value per direction, at least one")
        for a, v in zip(self.angles_deg, self.values, strict=True):
            if not math.isfinite(a):
                raise InvalidArgumentError(f"lambda direction {a!r}° is not a finite angle")
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise InvalidArgumentError(
                    f"lambda {v!r} at {a}° is outside [0, 1]: give a value from 0 to 1"
                )
        wrapped = [a % 360.0 for a in self.angles_deg]
        if len(set(wrapped)) != len(wrapped):
            raise InvalidArgumentError(
                f"lambda directions {list(self.angles_deg)} repeat an angle (modulo 360°)"
            )
        order = np.argsort(wrapped)
        object.__setattr__(self, "angles_deg", tuple(float(wrapped[i]) for i in order))
        object.__setattr__(self, "values", tuple(float(self.values[i]) for i in order))

    @classmethod
    def constant(cls, lam: float) -> LambdaField:
        """A field with the same λ in every direction.

        Raises
        ------
        InvalidArgumentError
            If ``lam`` is not a number in [0, 1].
        """
        lam = float(lam)
        if not (math.isfinite(lam) and 0.0 <= lam <= 1.0):
            raise InvalidArgumentError(
                f"lambda {lam!r} is outside [0, 1]: give a value from 0 to 1")
        return cls((0.0,), (lam,))

    @classmethod
    def from_pairs(cls, pairs: Iterable[tuple[float, float]]) -> LambdaField:
        """Build from ``(degrees, λ)`` pairs."""
        items = list(pairs)
        return cls(tuple(p[0] for p in items), tuple(p[1] for p in items))

    @classmethod
    def parse(cls, text: str) -> LambdaField:
        """Parse the CLI form ``"DEG:L,DEG:L,..."`` (e.g. ``"0:0.0,90:0.5,180:1.0"``).

        Raises
        ------
        InvalidArgumentError
            If an item is not ``number:number`` or a value is out of range.
        """
        pairs: list[tuple[float, float]] = []
        for item in text.split(","):
            item = item.strip()
            parts = item.split(":")
            try:
                if len(parts) != 2:
                    raise ValueError
                pairs.append((float(parts[0]), float(parts[1])))
            except ValueError:
                raise InvalidArgumentError(
                    f"--lambda-at item {item!r} is not DEG:LAMBDA (e.g. \"0:0.0,180:1.0\")"
                ) from None
        return cls.from_pairs(pairs)

    @property
    def is_constant(self) -> bool:
        """True when λ is the same in every direction."""
        return max(self.values) == min(self.values)

    @property
    def max(self) -> float:
        """Largest λ of the field."""
        return max(self.values)

    def _interpolator(self) -> PchipInterpolator:
        # Imported here: scipy.interpolate would slow down the start-up of every command.
        from scipy.interpolate import PchipInterpolator

        a = np.asarray(self.angles_deg)
        v = np.asarray(self.values)
        ext_a = np.concatenate([a - 360.0, a, a + 360.0])
        ext_v = np.concatenate([v, v, v])
        return PchipInterpolator(ext_a, ext_v, extrapolate=True)

    def __call__(self, phi: ArrayLike) -> F64:
        """λ at directions φ.

        Parameters
        ----------
        phi : array_like of float
            Directions in radians (0 right, π/2 up), any range.

        Returns
        -------
        numpy.ndarray of float64
            λ(φ) in [0, 1], same shape as ``phi``.
        """
        phi = np.asarray(phi, dtype=np.float64)
        if self.is_constant:
            return np.full(phi.shape, self.values[0])
        deg = np.mod(np.degrees(phi), 360.0)
        # Keys differing by subnormal amounts overflow inside scipy's slope mean (harmless: the
        # slope becomes 0); keep that warning out of callers' output.
        with np.errstate(over="ignore", divide="ignore"):
            lam = self._interpolator()(deg)
        # PCHIP stays within neighbouring keys; the clip only removes round-off.
        return np.clip(lam, min(self.values), max(self.values))

    def describe(self) -> str:
        """Short human-readable form (``0.2`` or ``0°:0,180°:1``)."""
        if self.is_constant:
            return f"{self.values[0]:g}"
        return ",".join(f"{a:g}:{v:g}" for a, v in zip(self.angles_deg, self.values, strict=True))

