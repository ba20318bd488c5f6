"""Functionals of K and D over a picture (Zorin & Barr §5.2): sup and L1 norms.

Functionals (§5.2): the sup norm (the paper's choice: the largest local error)
and the L1 norm, which zbvideo reports as the **area average** over the
picture, ``∬_W E dx dy / area(W)``, ``W`` being the picture's rectangle on the
intermediate plane (the input picture, a uniform average over its pixels), so
that it can be compared with the sup norm and between pictures. The paper's
own setting, the disc of radius ``R = tan Θ``, is :meth:`Picture.disc`.

The local errors are :mod:`~zbvideo.geometry.distortion`; docs/maths.md §8 states
the functionals. Everything here is numpy/scipy only.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.distortion import DEFAULT_STEP, PlaneMap, eq1_errors, map_errors
from zbvideo.geometry.projection import check_lambda

__all__ = [
    "ErrorSummary",
    "Picture",
    "eq1_summary",
    "map_summary",
    "radial_sup",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Picture:
    """The domain W of the functionals on the intermediate plane.

    Either the rectangle ``[x0, x1] × [y0, y1]`` of a picture (focal-length units,
    raster y down, the principal point at the origin), or the paper's disc
    ``r ≤ radius`` (§5.3). ``R`` (the boundary radius where ρ = 1) is the
    farthest corner of the rectangle, or the disc's radius.

    Parameters
    ----------
    x0, x1, y0, y1 : float
        Rectangle edges (``x0 < x1``, ``y0 < y1``); ignored for a disc.
    disc_radius : float, optional
        Set for a disc.
    """

    x0: float = -1.0
    x1: float = 1.0
    y0: float = -1.0
    y1: float = 1.0
    disc_radius: float | None = None

    def __post_init__(self) -> None:
        if self.disc_radius is not None:
            if not (math.isfinite(self.disc_radius) and self.disc_radius > 0):
                raise GeometryError(f"disc radius {self.disc_radius!r} must be positive")
        elif not (self.x0 < self.x1 and self.y0 < self.y1) or not all(
            math.isfinite(v) for v in (self.x0, self.x1, self.y0, self.y1)
        ):
            raise GeometryError(
                f"picture rectangle [{self.x0}, {self.x1}] × [{self.y0}, {self.y1}] is empty"
            )

    @classmethod
    def from_camera(cls, camera: Camera) -> Picture:
        """The rectangle a camera's picture covers (pixel edges, its principal point)."""
        (left, top), (right, _), (_, bottom), _ = camera.corners_xy()
        return cls(left, right, top, bottom)

    @classmethod
    def from_fov(cls, kind: str, fov_deg: float, aspect: float) -> Picture:
        """A centred picture of a given field of view and aspect ratio (square pixels).

        Parameters
        ----------
        kind : {"hfov", "vfov", "dfov"}
            Which field of view is given (edge to edge, or corner to corner).
        fov_deg : float
            The field of view in degrees, in (0, 180).
        aspect : float
            Width over height (> 0).

        Raises
        ------
        GeometryError
            If the field of view or the aspect ratio is out of range.
        """
        if not (math.isfinite(fov_deg) and 0.0 < fov_deg < 180.0):
            raise GeometryError(
                f"--{kind} {fov_deg!r}° is outside (0°, 180°): a perspective picture needs a "
                "field of view between 0 and 180 degrees"
            )
        if not (math.isfinite(aspect) and aspect > 0.0):
            raise GeometryError(f"aspect ratio {aspect!r} must be a positive number")
        half = math.tan(math.radians(fov_deg) / 2.0)
        if kind == "hfov":
            hx, hy = half, half / aspect
        elif kind == "vfov":
            hx, hy = half * aspect, half
        elif kind == "dfov":
            hy = half / math.hypot(aspect, 1.0)
            hx = hy * aspect
        else:
            raise InvalidArgumentError(f"field of view kind {kind!r} is not hfov, vfov or dfov")
        return cls(-hx, hx, -hy, hy)

    @classmethod
    def disc(cls, fov_deg: float) -> Picture:
        """The paper's cone of apex angle ``fov_deg``: the disc ``r ≤ tan(fov/2)``."""
        if not (math.isfinite(fov_deg) and 0.0 < fov_deg < 180.0):
            raise GeometryError(f"field of view {fov_deg!r}° is outside (0°, 180°)")
        return cls(disc_radius=math.tan(math.radians(fov_deg) / 2.0))

    @property
    def is_disc(self) -> bool:
        """True for the paper's disc."""
        return self.disc_radius is not None

    @property
    def R(self) -> float:
        """The boundary radius ``tan Θ``: the farthest point from the principal point."""
        if self.disc_radius is not None:
            return self.disc_radius
        return max(math.hypot(x, y) for x in (self.x0, self.x1) for y in (self.y0, self.y1))

    @property
    def r_min(self) -> float:
        """The smallest radius in the picture (0 when it contains the principal point)."""
        if self.disc_radius is not None:
            return 0.0
        dx = 0.0 if self.x0 <= 0.0 <= self.x1 else min(abs(self.x0), abs(self.x1))
        dy = 0.0 if self.y0 <= 0.0 <= self.y1 else min(abs(self.y0), abs(self.y1))
        return math.hypot(dx, dy)

    def quadrature(self, n: int = 48) -> tuple[F64, F64, F64]:
        """Gauss–Legendre nodes and weights for the area average over W.

        Parameters
        ----------
        n : int
            Nodes per axis (rectangle: per side, split at the axes so that no panel
            straddles the principal point; disc: radial nodes, with ``2n`` angles).

        Returns
        -------
        x, y, w : numpy.ndarray of float64, shape (m,)
            Nodes and weights; ``sum(w) == 1``, so ``sum(w·E(x, y))`` is the mean.
        """
        t, wt = np.polynomial.legendre.leggauss(n)
        if self.disc_radius is not None:
            rad = self.disc_radius
            r = 0.5 * rad * (t + 1.0)
            wr = 0.5 * rad * wt * r  # ∫ f r dr
            ang = 2.0 * math.pi * (np.arange(2 * n) + 0.5) / (2 * n)
            rr, aa = np.meshgrid(r, ang, indexing="ij")
            w = np.repeat(wr[:, None], 2 * n, axis=1) * (2.0 * math.pi / (2 * n))
            return (rr * np.cos(aa)).ravel(), (rr * np.sin(aa)).ravel(), (w / w.sum()).ravel()

        def panels(lo: float, hi: float) -> tuple[F64, F64]:
            cuts = [lo, hi] if not (lo < 0.0 < hi) else [lo, 0.0, hi]
            nodes, weights = [], []
            for a, b in itertools.pairwise(cuts):
                nodes.append(0.5 * (b - a) * t + 0.5 * (a + b))
                weights.append(0.5 * (b - a) * wt)
            return np.concatenate(nodes), np.concatenate(weights)

        xs, wx = panels(self.x0, self.x1)
        ys, wy = panels(self.y0, self.y1)
        xx, yy = np.meshgrid(xs, ys, indexing="ij")
        w = np.outer(wx, wy)
        return xx.ravel(), yy.ravel(), (w / w.sum()).ravel()

    def lattice(self, nx: int, ny: int) -> tuple[F64, F64]:
        """A ``ny × nx`` lattice of cell centres over the picture (rows top to bottom).

        For a disc, the lattice covers the bounding square; points outside the
        disc are NaN.

        Returns
        -------
        x, y : numpy.ndarray of float64, shape (ny, nx)
        """
        if nx < 1 or ny < 1:
            raise InvalidArgumentError(f"lattice {nx}x{ny} needs at least one point per axis")
        if self.disc_radius is not None:
            rad = self.disc_radius
            x0, x1, y0, y1 = -rad, rad, -rad, rad
        else:
            x0, x1, y0, y1 = self.x0, self.x1, self.y0, self.y1
        xs = x0 + (x1 - x0) * (np.arange(nx) + 0.5) / nx
        ys = y0 + (y1 - y0) * (np.arange(ny) + 0.5) / ny
        xx, yy = np.meshgrid(xs, ys)
        if self.disc_radius is not None:
            out = np.hypot(xx, yy) > self.disc_radius
            xx = np.where(out, np.nan, xx)
            yy = np.where(out, np.nan, yy)
        return xx, yy

    def boundary_lattice(self, n: int) -> tuple[F64, F64]:
        """Points on a lattice that includes the edges and corners (for sup norms).

        Returns
        -------
        x, y : numpy.ndarray of float64, shape (m,)
        """
        s = np.linspace(0.0, 1.0, n)
        if self.disc_radius is not None:
            r = self.disc_radius * s
            a = np.linspace(0.0, 2.0 * math.pi, 4 * n, endpoint=False)
            rr, aa = np.meshgrid(r, a)
            return (rr * np.cos(aa)).ravel(), (rr * np.sin(aa)).ravel()
        xx, yy = np.meshgrid(self.x0 + (self.x1 - self.x0) * s, self.y0 + (self.y1 - self.y0) * s)
        return xx.ravel(), yy.ravel()

    def describe(self) -> dict[str, object]:
        """JSON-friendly description."""
        if self.disc_radius is not None:
            return {"shape": "disc", "R": self.R,
                    "fov_deg": math.degrees(2.0 * math.atan(self.disc_radius))}
        return {"shape": "rectangle", "R": self.R,
                "x": [self.x0, self.x1], "y": [self.y0, self.y1]}


@dataclass(frozen=True)
class ErrorSummary:
    """Sup and L1 (area-average) norms of K and D over a picture.

    Attributes
    ----------
    k_sup, k_l1, d_sup, d_l1 : float
        The functionals (dimensionless).
    k_at, d_at : tuple of float
        A plane point ``(x, y)`` where the sup is reached (for radial maps, a
        point at the maximising radius on the ray to the farthest corner).
    """

    k_sup: float
    k_l1: float
    d_sup: float
    d_l1: float
    k_at: tuple[float, float]
    d_at: tuple[float, float]

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{"K": {"sup", "l1"}, "D": {"sup", "l1"}}``."""
        return {"K": {"sup": self.k_sup, "l1": self.k_l1},
                "D": {"sup": self.d_sup, "l1": self.d_l1}}


def radial_sup(
    f: Callable[[F64], F64], r_lo: float, r_hi: float, n: int = 257
) -> tuple[float, float]:
    """Largest value of a radial function on ``[r_lo, r_hi]`` and where it is.

    Samples ``n`` points (ends included), then refines with a bounded Brent
    search between the neighbours of the best sample.

    Parameters
    ----------
    f : callable
        Vectorised ``r -> E(r)`` (float64 arrays).
    r_lo, r_hi : float
        The interval (``0 ≤ r_lo ≤ r_hi``).
    n : int
        Samples (≥ 3).

    Returns
    -------
    value, r : float
        ``max E`` and its radius.
    """
    from scipy.optimize import minimize_scalar  # lazy: scipy.optimize is slow to import

    r = np.linspace(r_lo, r_hi, max(n, 3))
    v = np.asarray(f(r), np.float64)
    if not np.all(np.isfinite(v)):
        raise GeometryError("the error function is not finite on the picture")
    i = int(np.argmax(v))
    best, at = float(v[i]), float(r[i])
    if 0 < i < len(r) - 1:
        res = minimize_scalar(lambda s: -float(np.asarray(f(np.array([s])))[0]),
                              bounds=(float(r[i - 1]), float(r[i + 1])), method="bounded",
                              options={"xatol": 1e-12 * max(1.0, r_hi)})
        if -res.fun > best:
            best, at = float(-res.fun), float(res.x)
    return best, at


def _point_at_radius(picture: Picture, r: float) -> tuple[float, float]:
    if picture.disc_radius is not None:
        return (r, 0.0)
    corners = [(x, y) for x in (picture.x0, picture.x1) for y in (picture.y0, picture.y1)]
    cx, cy = max(corners, key=lambda c: math.hypot(*c))
    s = r / math.hypot(cx, cy)
    return (cx * s, cy * s)


def eq1_summary(lam: float, picture: Picture, n: int = 48) -> ErrorSummary:
    """Closed-form K and D functionals of Equation 1 with a constant λ over a picture.

    The sup is over the radii the picture contains, ``[r_min, R]``; a rectangle
    around the principal point contains every radius up to its corner, so its
    sup equals the sup over the disc of radius R (the paper's setting).

    Parameters
    ----------
    lam : float
        λ in [0, 1].
    picture : Picture
        The domain; ``ρ(R) = 1`` at ``picture.R``.
    n : int
        Gauss–Legendre nodes per axis panel for the L1 mean.

    Returns
    -------
    ErrorSummary
    """
    R = picture.R
    check_lambda(np.asarray([lam]), math.atan(R))
    k_sup, k_r = radial_sup(lambda r: eq1_errors(r, lam, R)[0], picture.r_min, R)
    d_sup, d_r = radial_sup(lambda r: eq1_errors(r, lam, R)[1], picture.r_min, R)
    x, y, w = picture.quadrature(n)
    k, d = eq1_errors(np.hypot(x, y), lam, R)
    return ErrorSummary(k_sup, float(w @ k), d_sup, float(w @ d),
                        _point_at_radius(picture, k_r), _point_at_radius(picture, d_r))


def map_summary(
    t_map: PlaneMap, picture: Picture, n: int = 48, n_sup: int = 129,
    step: float = DEFAULT_STEP, exclude_radius: float = 0.0,
) -> ErrorSummary:
    """K and D functionals of any plane map over a picture (finite differences).

    The sup is the largest value on an ``n_sup × n_sup`` lattice that includes the
    edges and corners (a disc: ``n_sup`` radii × ``4 n_sup`` angles); the L1 mean
    uses Gauss–Legendre nodes (:meth:`Picture.quadrature`).

    Parameters
    ----------
    t_map : callable
        ``T_plane`` normalised to ``R0 = 1``.
    picture : Picture
        The domain.
    n, n_sup : int
        Quadrature nodes per panel and sup-lattice points per side.
    step : float
        Relative finite-difference step.
    exclude_radius : float
        Leave out the disc ``r < exclude_radius`` around the principal point.
        A per-direction λ makes ``T_plane`` non-differentiable there (near the
        centre it is ``g(0, φ)·(x, y)``, homogeneous of degree 1, so K grows like
        ``1/r²`` and both its sup and its mean are infinite). With an exclusion
        the mean is taken over the rest of the picture, by the midpoint rule on
        a ``4n × 4n`` lattice.

    Returns
    -------
    ErrorSummary
    """
    if exclude_radius > 0.0:
        x, y = picture.lattice(4 * n, 4 * n)
        keep = np.isfinite(x) & (np.hypot(x, y) >= exclude_radius)
        x, y = x[keep], y[keep]
        w = np.full(x.shape, 1.0 / max(1, x.size))
    else:
        x, y, w = picture.quadrature(n)
    k, d = map_errors(t_map, x, y, step=step)
    bx, by = picture.boundary_lattice(n_sup)
    keep = np.hypot(bx, by) >= exclude_radius
    bx, by = bx[keep], by[keep]
    kb, db = map_errors(t_map, bx, by, step=step)
    if not (np.all(np.isfinite(kb)) and np.all(np.isfinite(db))):
        raise GeometryError("the error function is not finite on the picture")
    ik, idd = int(np.argmax(kb)), int(np.argmax(db))
    return ErrorSummary(float(kb[ik]), float(w @ k), float(db[idd]), float(w @ d),
                        (float(bx[ik]), float(by[ik])), (float(bx[idd]), float(by[idd])))
