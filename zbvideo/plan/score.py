"""Scoring a λ field against what a picture holds, and choosing the best one.

The cost of a field λ(φ) (a :class:`~zbvideo.geometry.projection.LambdaField`)
is measured with the correction's own map, Equation 1 with the per-direction
λ, ``T(x, y) = ρ(r; λ(φ)) (x, y)/r`` (:func:`~zbvideo.geometry.distortion.plane_map`):

- a straight segment of the rectilinear plane is mapped point by point (each
  point with the λ of its own direction, so a segment that crosses directions
  of different λ gets the S-shaped kink the correction really gives it) and
  its error is the largest distance of the mapped points from the chord of the
  mapped end points, over the same distance at λ = 0 (the stereographic map,
  which bends lines most): 0 straight, 1 as bent as λ = 0;
- a compact object's error is its direct-view stretch at its centre, the
  aspect ``sqrt(1 + D)`` of a small circle there (D from the full map's
  Jacobian, which includes the shear a varying λ adds), as ``(aspect - 1)``
  over the same at λ = 1 (perspective): 0 undistorted, 1 as stretched as
  perspective leaves it.

The plan minimises ``μ · (mean line error) + (1 - μ) · (mean object error)``
(means weighted by segment length and object kind), plus a small pull towards
the default λ where nothing holds λ. λ is keyed every 30°; the keys are chosen
by coordinate descent from the best constant λ, then keys that the others
reproduce are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.projection import LambdaField, drho_dr, rho_of_r

__all__ = ["BOUND", "KEY_STEP_DEG", "Choice", "Problem", "shrink_to_bound"]

F64 = NDArray[np.float64]

#: Spacing of the candidate key directions, degrees.
KEY_STEP_DEG = 15.0
#: Points sampled along each segment.
_POINTS = 24
#: Weight of the pull towards the default λ (per key, squared difference).
_PULL = 0.01
#: Weight of the sum of squared differences between neighbouring keys.
_WIGGLE = 0.005
#: A per-direction field must beat the best constant one by this fraction to be kept.
_PER_DIRECTION_GAIN = 0.1
#: Largest roughness ratio a chosen field may have (its map's roughness over that of the
#: two-key field ``0:0,180:1``, :mod:`zbvideo.maps.smoothness`), measured on a reduced grid;
#: below 1 so the bound also holds at full size.
BOUND = 0.95
#: Bound checks of the smooth family's cheapest fields (cheapest first).
_FAMILY_CHECKS = 20
#: Bound checks per key and pass of the bounded descent.
_CHECKS = 2
#: Harmonics of λ(φ) kept when a descended field is smoothed (0 is the mean).
_HARMONICS = 2


@dataclass(frozen=True)
class Choice:
    """The λ chosen for one set of evidence.

    Attributes
    ----------
    field : LambdaField
        The chosen field (constant when the evidence does not vary with direction).
    cost : float
        Its cost (see the module docstring).
    constant_cost : float
        The cost of the best constant λ.
    constant : float
        That best constant λ.
    """

    field: LambdaField
    cost: float
    constant_cost: float
    constant: float


def _deviation(q: F64) -> F64:
    """Largest distance from the chord of polylines ``q`` (shape (..., n, m, 2)); (..., n)."""
    a, b = q[..., :1, :], q[..., -1:, :]
    d = b - a
    n = np.hypot(d[..., 0], d[..., 1])
    cross = (q[..., 0] - a[..., 0]) * d[..., 1] - (q[..., 1] - a[..., 1]) * d[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        dev = np.abs(cross).max(axis=-1) / n[..., 0]
    return np.nan_to_num(dev)


def _pchip(field: LambdaField) -> tuple[F64, F64] | None:
    """Knots of the field's periodic PCHIP (three turns, degrees), None if constant."""
    if field.is_constant:
        return None
    a = np.asarray(field.angles_deg)
    v = np.asarray(field.values)
    return np.concatenate([a - 360.0, a, a + 360.0]), np.concatenate([v, v, v])


def _slopes(x: F64, y: F64) -> F64:
    """PCHIP slopes at interior knots (SciPy's weighted harmonic mean; ends unused).

    ``y`` may hold several curves along its leading axes (knots along the last).
    """
    h = np.diff(x)
    delta = np.diff(y, axis=-1) / h
    d = np.zeros_like(y)
    h0, h1, d0, d1 = h[:-1], h[1:], delta[..., :-1], delta[..., 1:]
    w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
    same = (d0 * d1) > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        d[..., 1:-1] = np.where(same, (w1 + w2) / (w1 / d0 + w2 / d1), 0.0)
    return d


def _field_values(field: LambdaField, deg: F64, derivative: bool = False
                  ) -> tuple[F64, F64]:
    """λ(φ) at ``deg`` (degrees in [0, 360)) and, if asked, dλ/dφ per radian.

    The interpolant of :meth:`LambdaField.__call__` (PCHIP on the keys over three
    turns), evaluated here in numpy for many points at once.
    """
    knots = _pchip(field)
    if knots is None:
        return np.full(deg.shape, field.values[0]), np.zeros(deg.shape)
    x, y = knots
    d = _slopes(x, y)
    i = np.clip(np.searchsorted(x, deg, side="right") - 1, 0, x.size - 2)
    h = x[i + 1] - x[i]
    s = (deg - x[i]) / h
    y0, y1, m0, m1 = y[i], y[i + 1], d[i] * h, d[i + 1] * h
    s2, s3 = s * s, s * s * s
    lam = ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0
           + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1)
    lam = np.clip(lam, min(field.values), max(field.values))
    if not derivative:
        return lam, np.zeros(deg.shape)
    dl = ((6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * m0
          + (-6 * s2 + 6 * s) * y1 + (3 * s2 - 2 * s) * m1) / h
    return lam, dl * (180.0 / math.pi)


class _Basis:
    """The PCHIP of fixed key directions at fixed points: only the key values vary.

    With the knots fixed, each point's segment and Hermite weights are fixed too;
    a field's λ there is four gathers and products from its values and slopes.
    """

    def __init__(self, angles: F64, deg: F64) -> None:
        a = np.asarray(angles, np.float64)
        self.n = a.size
        self.x = np.concatenate([a - 360.0, a, a + 360.0])
        i = np.clip(np.searchsorted(self.x, deg, side="right") - 1, 0, self.x.size - 2)
        h = self.x[i + 1] - self.x[i]
        s = (deg - self.x[i]) / h
        s2, s3 = s * s, s * s * s
        self.i, self.h = i, h
        self.w = (2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * h, -2 * s3 + 3 * s2, (s3 - s2) * h)
        k = 180.0 / math.pi / h
        self.dw = ((6 * s2 - 6 * s) * k, (3 * s2 - 4 * s + 1) * h * k, (-6 * s2 + 6 * s) * k,
                   (3 * s2 - 2 * s) * h * k)

    def values(self, vals: F64) -> tuple[F64, F64]:
        """λ and dλ/dφ (per radian) at the points for key values ``vals``.

        ``vals`` has shape (n,) or (m, n) (m fields at once); the results have the
        points' shape, after ``m`` when given.
        """
        v = np.atleast_2d(vals)
        y = np.concatenate([v, v, v], axis=-1)
        d = _slopes(self.x, y)
        i = self.i.reshape(-1)
        y0, y1, d0, d1 = y[:, i], y[:, i + 1], d[:, i], d[:, i + 1]
        w = [a.reshape(-1) for a in self.w]
        dw = [a.reshape(-1) for a in self.dw]
        lam = np.clip(w[0] * y0 + w[1] * d0 + w[2] * y1 + w[3] * d1,
                      v.min(axis=1, keepdims=True), v.max(axis=1, keepdims=True))
        dlam = dw[0] * y0 + dw[1] * d0 + dw[2] * y1 + dw[3] * d1
        shape = (v.shape[0], *self.i.shape) if np.ndim(vals) == 2 else self.i.shape
        return lam.reshape(shape), dlam.reshape(shape)


def shrink_to_bound(field: LambdaField, ratio: Any, limit: float, steps: int = 6,
                    centre: float | None = None) -> LambdaField:
    """``field`` shrunk towards ``centre`` (default its mean) until ``ratio(field) <= limit``.

    Parameters
    ----------
    field : LambdaField
    ratio : callable
        ``LambdaField -> float``, the roughness ratio (e.g. a finer
        :class:`zbvideo.maps.smoothness.Bound` than the descent's).
    limit : float
        Largest ratio accepted.
    steps : int
        Bisection steps on the shrink factor (the result is within the limit, shrunk by at
        most ``2**-steps`` more than needed; the constant ``centre`` when even that fails).
    centre : float, optional
        The λ the field is shrunk towards, in [0, 1].
    """
    if field.is_constant or ratio(field) <= limit:
        return field
    v = np.asarray(field.values, np.float64)
    mean = float(np.mean(v)) if centre is None else float(centre)

    def at(a: float) -> LambdaField:
        w = np.round(mean + a * (v - mean), 4)
        return LambdaField(field.angles_deg, tuple(float(x) for x in w))
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = (lo + hi) / 2
        if ratio(at(mid)) <= limit:
            lo = mid
        else:
            hi = mid
    return at(lo) if lo > 0 else LambdaField.constant(round(mean, 4))


class Problem:
    """The evidence of one shot, ready to score fields.

    Parameters
    ----------
    R : float
        Corner radius ``tan Θ`` of the rectilinear picture (focal units).
    segments : numpy.ndarray, shape (n, 2, 2)
        Segment end points on the plane (focal units, y down).
    segment_weights : numpy.ndarray, shape (n,)
        Weights (e.g. lengths).
    objects : numpy.ndarray, shape (k, 3)
        Object centres on the plane and radii (focal units); each is scored at its
        centre and four points half its radius away (its worst aspect).
    object_weights : numpy.ndarray, shape (k,)
    mu : float
        Trade-off in [0, 1]: 1 keeps lines only, 0 shapes only.
    default_lambda : float
        λ pulled towards where nothing decides.
    roughness : callable, optional
        ``LambdaField -> float``: the roughness ratio of a field's map
        (:class:`zbvideo.maps.smoothness.Bound`; ``inf`` for a map that folds). Given, a
        per-direction field is kept only at a ratio of at most :data:`BOUND`; not given,
        fields are not bounded (for scoring alone).
    """

    def __init__(self, R: float, segments: F64, segment_weights: F64, objects: F64,
                 object_weights: F64, mu: float, default_lambda: float,
                 roughness: Any = None) -> None:
        self.roughness = roughness
        self.R = float(R)
        self.mu = float(mu)
        self.default = float(default_lambda)
        s = np.linspace(0.0, 1.0, _POINTS)[None, :, None]
        seg = np.asarray(segments, np.float64).reshape(-1, 2, 2)
        obj = np.asarray(objects, np.float64).reshape(-1, 3)
        self._set(seg[:, :1, :] * (1.0 - s) + seg[:, 1:, :] * s, obj)
        # Normalisers: lines at λ = 0, objects at λ = 1; items no λ changes are left out.
        dev0 = self.line_deviation(LambdaField.constant(0.0))
        asp1 = self.object_aspect(LambdaField.constant(1.0)) - 1.0
        keep_s, keep_o = dev0 > 1e-4, asp1 > 1e-3
        self._set(self._pts[keep_s], self._objs[keep_o])
        self._dev0 = dev0[keep_s]
        self._asp1 = asp1[keep_o]
        self._ws = np.asarray(segment_weights, np.float64).reshape(-1)[keep_s]
        self._wo = np.asarray(object_weights, np.float64).reshape(-1)[keep_o]
        grid = np.arange(0.0, 360.0, KEY_STEP_DEG)
        self._basis = (_Basis(grid, self._deg) if self._pts.shape[0] else None,
                       _Basis(grid, self._odeg) if self._objs.shape[0] else None)

    def _set(self, pts: F64, objs: F64) -> None:
        """Precompute what no λ changes: radii, directions, the two radial maps' parts."""
        self._objs = objs
        ring = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]])
        obj = (objs[:, None, :2] + ring[None] * objs[:, None, 2:3]).reshape(-1, 2)
        self._pts, self._obj = pts, obj
        R = self.R
        r = np.hypot(pts[..., 0], pts[..., 1])
        self._deg = np.mod(np.degrees(np.arctan2(-pts[..., 1], pts[..., 0])), 360.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            # ρ/r of the stereographic part (λ = 0) and of perspective (λ = 1).
            st = np.where(r > 0, rho_of_r(r, 0.0, R) / r, drho_dr(0.0, 0.0, R))
        self._g0, self._g1 = st, 1.0 / R
        ro = np.hypot(obj[:, 0], obj[:, 1])
        self._ro = ro
        self._odeg = np.mod(np.degrees(np.arctan2(-obj[:, 1], obj[:, 0])), 360.0)

    # -- measures ----------------------------------------------------------------------------
    @property
    def has_evidence(self) -> bool:
        """True when some segment or object depends on λ."""
        return bool(self._pts.shape[0] or self._objs.shape[0])

    def line_deviation(self, field: LambdaField) -> F64:
        """Each segment's largest deviation from its mapped chord (ρ units, 1 = corner).

        Every point is mapped with the λ of its own direction:
        ``T(x, y) = ρ(r; λ(φ))/r · (x, y)``.
        """
        if self._pts.shape[0] == 0:
            return np.zeros(0)
        return self._line_dev(_field_values(field, self._deg)[0])

    def _line_dev(self, lam: F64) -> F64:
        g = lam * self._g1 + (1.0 - lam) * self._g0
        return _deviation(self._pts * g[..., None])

    def object_aspect(self, field: LambdaField) -> F64:
        """Each object's aspect ``sqrt(1 + D)`` at its centre under the full map.

        D is the direct-view error of the map on the viewing sphere. In polar
        coordinates ``T = ρ(r, φ) e_r`` with ``ρ(r, φ) = ρ(r; λ(φ))``; a unit step
        along the sphere's meridian (dθ) and along its parallel (``sin θ dφ``)
        give the Jacobian ``[[ρ_r (1 + r²), ρ_φ / sin θ], [0, ρ / sin θ]]``, with
        ``ρ_φ = λ'(φ) (ρ_persp - ρ_stereo)`` (the shear a varying λ adds).
        """
        if self._objs.shape[0] == 0:
            return np.zeros(0)
        return self._aspect(*_field_values(field, self._odeg, derivative=True))

    def _aspect(self, lam: F64, dlam: F64) -> F64:
        r, R = self._ro, self.R
        rho = rho_of_r(r, lam, R)
        a = drho_dr(r, lam, R) * (1.0 + r * r)
        sin_t = r / np.sqrt(1.0 + r * r)
        # At the centre (and within a subnormal of it, where ρ / sin θ underflows) the map
        # is conformal: c = a and no shear.
        centre = r <= 1e-150
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            b = np.where(centre, 0.0, dlam * (r / R - rho_of_r(r, 0.0, R)) / sin_t)
            c = np.where(centre, a, rho / sin_t)
        # Singular values of [[a, b], [0, c]]: s² = (t ± disc) / 2 with t = a² + b² + c² and
        # disc² = t² - 4a²c² = ((a - c)² + b²)((a + c)² + b²) (no cancellation); then
        # s_min² = a²c² / s_max² and D = (s_max² - s_min²) / s_min² = disc / s_min².
        t = a * a + b * b + c * c
        disc = np.sqrt(((a - c) ** 2 + b * b) * ((a + c) ** 2 + b * b))
        smax2 = (t + disc) / 2.0
        with np.errstate(invalid="ignore", divide="ignore"):
            smin2 = (a * c) ** 2 / smax2
            d = np.where(smin2 > 0, disc / smin2, np.inf)
        asp = np.sqrt(1.0 + np.maximum(d, 0.0))
        return asp.reshape(*asp.shape[:-1], -1, 5).max(axis=-1)

    def errors(self, field: LambdaField) -> tuple[float, float]:
        """Weighted mean line error and object error (each 0 when there is none)."""
        lp = _field_values(field, self._deg)[0] if self._pts.shape[0] else None
        lo = (_field_values(field, self._odeg, derivative=True) if self._objs.shape[0]
              else None)
        return self._errors(lp, lo)

    def _errors(self, lp: F64 | None, lo: tuple[F64, F64] | None) -> tuple[float, float]:
        le = oe = 0.0
        if lp is not None:
            le = (self._line_dev(lp) / self._dev0) @ self._ws / self._ws.sum()
        if lo is not None:
            rel = np.maximum(self._aspect(*lo) - 1.0, 0.0) / self._asp1
            oe = rel @ self._wo / self._wo.sum()
        return le, oe

    def cost(self, field: LambdaField) -> float:
        """μ · line error + (1 - μ) · object error, a pull towards the default λ and a
        small cost of zig-zag keys."""
        return float(self._total(self.errors(field), np.asarray(field.values))[0])

    def _grid_cost(self, vals: F64) -> Any:
        """:meth:`cost` of fields keyed at the grid directions with ``vals`` (fast path).

        ``vals`` of shape (n,) gives a float, (m, n) an array of m costs.
        """
        b = self._basis
        lp = b[0].values(vals)[0] if b[0] is not None else None
        lo = b[1].values(vals) if b[1] is not None else None
        out = self._total(self._errors(lp, lo), np.atleast_2d(vals))
        return float(out[0]) if np.ndim(vals) == 1 else out

    def _total(self, errors: tuple[Any, Any], v: F64) -> Any:
        le, oe = errors
        v = np.atleast_2d(v)
        pull = _PULL * np.mean((v - self.default) ** 2, axis=-1)
        # Keys that zig-zag cost a little: of two fields as good, the smoother is chosen.
        wiggle = _WIGGLE * np.sum(np.diff(np.concatenate([v, v[:, :1]], axis=-1),
                                          axis=-1) ** 2, axis=-1)
        return self.mu * np.asarray(le) + (1.0 - self.mu) * np.asarray(oe) + pull + wiggle

    # -- choice ------------------------------------------------------------------------------
    def solve(self) -> Choice:
        """The field of least cost (constant where a per-direction one gains little)."""
        if not self.has_evidence:
            f = LambdaField.constant(self.default)
            c = self.cost(f)
            return Choice(f, c, c, self.default)
        grid = np.round(np.linspace(0.0, 1.0, 21), 2)
        costs = [self.cost(LambdaField.constant(float(v))) for v in grid]
        best_c = float(grid[int(np.argmin(costs))])
        const_cost = float(min(costs))
        angles = tuple(np.arange(0.0, 360.0, KEY_STEP_DEG))
        best_vals, cur = np.full(len(angles), best_c), const_cost
        for start in (self._evidence_start(np.asarray(angles), best_c),
                      np.full(len(angles), best_c)):
            if cur < const_cost * (1.0 - _PER_DIRECTION_GAIN):
                break  # the evidence's own start found a clear gain: no second start
            vals, c = self._descend(angles, start)
            if c < cur:
                best_vals, cur = vals, c
        vals = best_vals
        if cur > const_cost * (1.0 - _PER_DIRECTION_GAIN) or np.ptp(vals) < 0.1:
            f = LambdaField.constant(best_c)
            return Choice(f, const_cost, const_cost, best_c)
        if self.roughness is not None and self._ratio(angles, vals) > BOUND:
            vals, cur = self._bounded(angles, vals, best_c)
            if cur > const_cost * (1.0 - _PER_DIRECTION_GAIN) or np.ptp(vals) < 0.1:
                f = LambdaField.constant(best_c)
                return Choice(f, const_cost, const_cost, best_c)
        field, cost = self._prune(angles, vals, cur)
        if self.roughness is not None and self.roughness(field) > BOUND:
            field, cost = LambdaField(angles, tuple(float(v) for v in vals)), cur
        return Choice(field, cost, const_cost, best_c)

    def _bounded(self, angles: tuple[float, ...], vals: F64, centre: float
                 ) -> tuple[F64, float]:
        """The best field within the smoothness bound near ``vals``.

        Two candidates: the descended keys and their smoothed version (harmonics up to
        :data:`_HARMONICS` of λ(φ)); each is shrunk towards the constant ``centre``
        (``centre + α (vals - centre)``, the largest α in [0, 1] within :data:`BOUND`,
        by bisection), then the shrunk field's keys are descended again in small steps
        that keep it within the bound. The cheaper of the two is returned.
        """
        assert self.roughness is not None
        spec = np.fft.rfft(vals)
        spec[_HARMONICS + 1:] = 0.0
        smooth = np.clip(np.fft.irfft(spec, n=len(vals)), 0.0, 1.0)
        best: tuple[F64, float] | None = None
        for cand in (smooth, vals):
            shrunk = self._shrink(angles, np.round(cand, 4), centre)
            c = self._grid_cost(shrunk)
            if best is None or c < best[1]:
                best = (shrunk, c)
        assert best is not None
        family = self._family_start(angles)
        if family is not None and family[1] < best[1]:
            best = family
        return self._bounded_descent(angles, *best)

    def _family_start(self, angles: tuple[float, ...]) -> tuple[F64, float] | None:
        """The cheapest field within the bound of the smooth family
        ``c + a₁ cos(φ - p₁) + a₂ cos 2(φ - p₂)`` (clipped to [0, 1]) on a grid of its
        parameters: all scored in batches, then checked against the bound cheapest first
        (at most :data:`_FAMILY_CHECKS` checks). The roughness grows with the amplitudes,
        so a member whose amplitudes both reach those of one that failed with the same
        phases is skipped unchecked."""
        phi = np.radians(np.asarray(angles))
        grid = [(c, a1, p1, a2, p2)
                for c in np.linspace(0.0, 1.0, 11)
                for a1 in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
                for p1 in (np.arange(0.0, 360.0, 45.0) if a1 else (0.0,))
                for a2 in (0.0, 0.1, 0.2, 0.3)
                for p2 in (np.arange(0.0, 180.0, 45.0) if a2 else (0.0,))
                if a1 or a2]
        par = np.array(grid, np.float64)
        c, a1, p1, a2, p2 = (par[:, k:k + 1] for k in range(5))
        v = c + a1 * np.cos(phi - np.radians(p1)) + a2 * np.cos(2.0 * (phi - np.radians(p2)))
        v = np.round(np.clip(v, 0.0, 1.0), 4)
        keep = np.ptp(v, axis=1) >= 0.1
        v, par = v[keep], par[keep]
        if not len(v):
            return None
        costs = np.concatenate([np.atleast_1d(self._grid_cost(v[i:i + 512]))
                                for i in range(0, len(v), 512)])
        failed: list[tuple[float, float, float, float]] = []
        checks = 0
        for j in np.argsort(costs, kind="stable"):
            _, a1j, p1j, a2j, p2j = par[j]
            if any(p1j == f[1] and p2j == f[3] and a1j >= f[0] and a2j >= f[2]
                   for f in failed):
                continue
            if checks >= _FAMILY_CHECKS:
                break
            checks += 1
            if self._ratio(angles, v[j]) <= BOUND:
                return v[j], float(costs[j])
            failed.append((a1j, p1j, a2j, p2j))
        return None

    def _ratio(self, angles: tuple[float, ...], vals: F64) -> float:
        assert self.roughness is not None
        return float(self.roughness(LambdaField(angles, tuple(float(v) for v in vals))))

    def _shrink(self, angles: tuple[float, ...], vals: F64, centre: float) -> F64:
        """``vals`` shrunk towards ``centre`` within :data:`BOUND` (:func:`shrink_to_bound`)."""
        if np.ptp(vals) < 1e-6:
            return vals
        f = shrink_to_bound(LambdaField(angles, tuple(float(v) for v in vals)),
                            self.roughness, BOUND, steps=5, centre=centre)
        return np.full(len(angles), f.values[0]) if f.is_constant else np.asarray(f.values)

    def _bounded_descent(self, angles: tuple[float, ...], vals: F64, cost: float
                         ) -> tuple[F64, float]:
        """Coordinate descent that stays within the bound: every key's trial steps are
        scored in one batch, and the best few that lower the cost are checked against the
        bound (at most :data:`_CHECKS` per key and pass) until one passes."""
        n = len(angles)
        for steps in (np.array([-0.2, 0.2, -0.1, 0.1]), np.array([-0.05, 0.05])):
            for _ in range(2):
                changed = False
                for k in range(n):
                    trials = []
                    for width in (1, 3):
                        idx = [(k + j - width // 2) % n for j in range(width)]
                        for v in steps:
                            w = vals.copy()
                            w[idx] = np.round(np.clip(vals[idx] + v, 0.0, 1.0), 4)
                            if not np.array_equal(w, vals):
                                trials.append(w)
                    if not trials:
                        continue
                    costs = self._grid_cost(np.array(trials))
                    for j in np.argsort(costs)[:_CHECKS]:
                        if costs[j] >= cost - 1e-6:
                            break
                        if self._ratio(angles, trials[j]) <= BOUND:
                            vals, cost, changed = trials[j], float(costs[j]), True
                            break
                if not changed:
                    break
        return vals, cost

    def _evidence_start(self, angles: F64, fallback: float) -> F64:
        """A first guess per key: 0 where objects sit, 1 where only lines pass."""
        def near(deg: F64, a: float, width: float) -> bool:
            return bool(np.any(np.abs((deg - a + 180.0) % 360.0 - 180.0) < width))

        out = np.full(angles.shape, fallback)
        for i, a in enumerate(angles):
            if self._objs.shape[0] and near(self._odeg, a, 20.0):
                out[i] = 0.0
            elif self._pts.shape[0] and near(self._deg.ravel(), a, 15.0):
                out[i] = 1.0
        return out

    def _descend(self, angles: tuple[float, ...], vals: F64) -> tuple[F64, float]:
        """Coordinate descent over one key and two neighbouring keys at a time (every
        candidate of a key scored in one batch)."""
        n = len(angles)
        vals = vals.copy()
        cur = self._grid_cost(vals)
        for steps in (np.array([0.0, 0.25, 0.5, 0.75, 1.0]), np.array([-0.1, 0.1]),
                      np.array([-0.05, 0.05])):
            relative = steps[0] < 0
            for _ in range(3):
                changed = False
                for k in range(n):
                    trials = []
                    for width in (1, 2):
                        idx = [(k + j) % n for j in range(width)]
                        for v in steps:
                            w = vals.copy()
                            w[idx] = np.round(np.clip(vals[idx] + v, 0, 1), 6) if relative \
                                else v
                            if not np.array_equal(w, vals):
                                trials.append(w)
                    if not trials:
                        continue
                    costs = self._grid_cost(np.array(trials))
                    j = int(np.argmin(costs))
                    if costs[j] < cur - 1e-9:
                        cur, vals, changed = float(costs[j]), trials[j], True
                if not changed:
                    break
        return vals, cur

    def _prune(self, angles: tuple[float, ...], vals: F64, cost: float
               ) -> tuple[LambdaField, float]:
        """Drop keys the remaining ones reproduce (cost up by at most 1%)."""
        keys = dict(zip(angles, (float(v) for v in vals), strict=True))
        changed = True
        while changed and len(keys) > 2:
            changed = False
            for a in list(keys):
                rest = {k: v for k, v in keys.items() if k != a}
                f = LambdaField(tuple(rest), tuple(rest.values()))
                if abs(float(_field_values(f, np.array([a]))[0][0]) - keys[a]) > 0.02:
                    continue
                c = self.cost(f)
                if c <= cost * 1.01 + 1e-9:
                    keys, cost, changed = rest, min(cost, c), True
                    break
        return LambdaField(tuple(keys), tuple(keys.values())), cost
