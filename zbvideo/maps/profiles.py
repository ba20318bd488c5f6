"""Exact radial profiles of constant-λ maps on uniform q grids, and their λ-derivatives.

A constant-λ map with no lens or a radially symmetric one is ``c + d · M̃_λ(q)``, with
``q = (dx/fx)² + (dy/fy)²`` fixed per output sample (:class:`~zbvideo.maps.lattice.
PlaneLattice`) and ``M̃_λ(q) = M_λ(k_λ² q)`` (``k``, the zoom over R, may change with λ
under fit or hfov framing). :class:`LambdaProfiles` computes ``M̃_λ`` and ``∂M̃_λ/∂λ``
on uniform grids in q, memoized: the node set of :mod:`~zbvideo.maps.blend` chooses its
λ nodes and builds its tables from them, which :class:`NodeLattice` reads per sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.projection import LambdaField, dm_dlambda, refine_r
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.lattice import PlaneLattice
from zbvideo.maps.static import _CHUNK_PIXELS, radial_function

__all__ = ["LAMBDA_STEP", "LambdaProfiles", "NodeLattice", "NodePlane"]

#: Newton steps of :func:`~zbvideo.geometry.projection.refine_r` from a start near the root.
_RADIUS_STEPS = 5

#: Step in λ of the finite differences that give d(k²)/dλ (and, with a lens, the maps'
#: λ-derivatives; without one they are exact, :func:`~zbvideo.geometry.projection.dm_dlambda`).
LAMBDA_STEP = 1e-4


class LambdaProfiles:
    """``M̃_λ(q)``, ``k_λ²`` and their λ-derivatives for one clip's camera and framing.

    Parameters
    ----------
    tf0 : ViewTransform
        A transformation of the clip (its camera and Θ; the zoom comes per λ).
    transform_for : callable
        ``transform_for(field) -> ViewTransform`` at a λ field (memoized by the caller).
    q_hi : float
        End of the uniform q grids (:meth:`grid_q`).

    Attributes
    ----------
    eq1 : bool
        Equation 1 with no lens and no radial profile: profiles are one vectorized solve
        for many λ and their λ-derivatives exact; otherwise each λ's own
        :func:`~zbvideo.maps.static.radial_function` and central differences.
    q_hi : float
        As given.
    """

    def __init__(self, tf0: ViewTransform, transform_for: Callable[[LambdaField], ViewTransform],
                 q_hi: float = 1.0) -> None:
        self.tf0 = tf0
        self._transform_for = transform_for
        self.eq1 = tf0.lens is None and tf0.profile is None
        self.q_hi = q_hi
        self._k2_at: dict[float, float] = {}
        self._zoom_at: dict[float, float] = {}
        self._k2_slopes_at: dict[float, float] = {}
        self._grid_cache: dict[tuple[float, int, bool, bool], NDArray[np.float64]] = {}

    def clear(self) -> None:
        """Drop the memoized profiles on q grids (the k² values are kept)."""
        self._grid_cache.clear()

    def k2(self, lam: float) -> float:
        """``k_λ² = (zoom/R)²`` of the transformation at a constant λ (memoized)."""
        hit = self._k2_at.get(lam)
        if hit is None:
            self.fill_k2([lam])
            hit = self._k2_at[lam]
        return hit

    def fill_k2(self, lams: Sequence[float]) -> None:
        """Memoize the zoom and ``k_λ²`` at several λ: without a lens one vectorized search of
        the framing for all (:meth:`ViewTransform.zoom_at`, bit for bit each λ's own zoom),
        else each λ's transformation."""
        todo = [float(v) for v in dict.fromkeys(lams) if float(v) not in self._k2_at]
        if not todo:
            return
        if self.eq1:
            zooms = self.tf0.zoom_at(todo).tolist()
        else:
            zooms = [self._transform_for(LambdaField.constant(v)).zoom for v in todo]
        R = self.tf0.R
        for v, z in zip(todo, zooms, strict=True):
            self._zoom_at[v] = z
            self._k2_at[v] = float((z / R) ** 2)

    def k2_uncached(self, lam: float) -> float:
        """``k_λ²`` of one frame's λ (not memoized)."""
        z = (self.tf0.zoom_at([lam])[0] if self.eq1
             else self._transform_for(LambdaField.constant(lam)).zoom)
        return float((z / self.tf0.R) ** 2)

    def k2_slope(self, lam: float) -> float:
        """``d(k_λ²)/dλ``: a second-order difference with step :data:`LAMBDA_STEP`, one-sided
        at the ends of [0, 1] (memoized; exactly 0 where k² does not change)."""
        hit = self._k2_slopes_at.get(lam)
        if hit is not None:
            return hit
        e = LAMBDA_STEP
        self.fill_k2([lam + j * e for j in (-2, -1, 0, 1, 2) if 0.0 <= lam + j * e <= 1.0])
        if lam - e < 0.0:
            d = -3.0 * self.k2(lam) + 4.0 * self.k2(lam + e) - self.k2(lam + 2 * e)
        elif lam + e > 1.0:
            d = 3.0 * self.k2(lam) - 4.0 * self.k2(lam - e) + self.k2(lam - 2 * e)
        else:
            d = self.k2(lam + e) - self.k2(lam - e)
        hit = d / (2 * e)
        self._k2_slopes_at[lam] = hit
        return hit

    def at(self, lams: Sequence[float], q: NDArray[np.float64],
                  start: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Exact ``M̃_λ(q) = M_λ(k_λ² q)`` at several λ, shape ``(len(lams), q.size)`` (float64;
        NaN where the ray is at or past 90°).

        Without a lens, one vectorized solve of Equation 1 for all λ (the arithmetic of
        :func:`~zbvideo.maps.static.radial_function`, which a radial lens uses, one λ at
        a time); ``start``, a guess of the profiles (shape ``(len(lams), q.size)``), lets
        :func:`~zbvideo.geometry.projection.refine_r` refine it instead.
        """
        if not self.eq1:
            return np.stack([radial_function(self._transform_for(LambdaField.constant(v)))(
                self.k2(v) * q) for v in lams])
        self.fill_k2(lams)
        tf = self.tf0  # Equation 1 and its inverse depend on the camera only (and on λ)
        lam = np.asarray(lams, dtype=np.float64)[:, None]
        k = np.array([self._zoom_at[v] / tf.R for v in lams])[:, None]
        k2 = np.array([self.k2(v) for v in lams])[:, None]
        drho0 = tf._drho0(lam)
        rho = np.sqrt(k2 * q[None, :])
        if start is None:
            r = tf.plane_radius(rho, lam)
        else:
            r = refine_r(rho, lam, tf.R, start * np.sqrt(q)[None, :], _RADIUS_STEPS)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(rho > 0, k * r / rho, k / drho0)

    def lambda_slope(self, lam: float, q: NDArray[np.float64], m: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
        """Exact ``∂M̃_λ/∂λ`` (Equation 1, no lens) from the profile ``m = M̃_λ(q)``; see
        :func:`~zbvideo.geometry.projection.dm_dlambda` (``dk/dλ`` from :meth:`k2_slope`)."""
        k = math.sqrt(self.k2(lam))
        return dm_dlambda(m, q, lam, self.tf0.R, self.k2_slope(lam) / (2.0 * k))

    def fill(self, lams: Sequence[float], n: int, mid: bool = False,
              start: Callable[[float], NDArray[np.float64]] | None = None) -> None:
        """Compute the profiles at several λ on a q grid in one batch (see :meth:`on_grid`);
        ``start(λ)``, a close guess of a profile, is refined rather than solved afresh."""
        todo = [lam for lam in dict.fromkeys(lams) if (lam, n, False, mid) not in self._grid_cache]
        if not todo:
            return
        q = self.grid_q(n, mid)
        guess = None if start is None or not self.eq1 else np.stack([start(v) for v in todo])
        for lam, m in zip(todo, self.at(todo, q, guess), strict=True):
            self._grid_cache[(lam, n, False, mid)] = m

    def grid_q(self, n: int, mid: bool) -> NDArray[np.float64]:
        """The points (or midpoints) of the uniform q grid of ``n`` intervals on ``[0, q_hi]``."""
        q = np.linspace(0.0, self.q_hi, n + 1)
        return (q[:-1] + q[1:]) / 2.0 if mid else q

    def on_grid(self, lam: float, n: int, slope: bool = False, mid: bool = False
                 ) -> NDArray[np.float64]:
        """``M̃_λ`` (or ``∂M̃/∂λ``) at the points (or the midpoints) of the uniform q grid of
        ``n`` intervals on ``[0, q_hi]`` (memoized).

        The derivative is exact without a lens
        (:func:`~zbvideo.geometry.projection.dm_dlambda`); with a radial lens a
        second-order difference with step :data:`LAMBDA_STEP`, one-sided at the
        ends of [0, 1].
        """
        key = (lam, n, slope, mid)
        hit = self._grid_cache.get(key)
        if hit is not None:
            return hit
        if slope and self.eq1:
            hit = self.lambda_slope(lam, self.grid_q(n, mid), self.on_grid(lam, n, False, mid))
        elif slope:
            e = LAMBDA_STEP

            def f(x: float) -> NDArray[np.float64]:
                return self.on_grid(x, n, False, mid)

            if lam - e < 0.0:
                hit = (-3.0 * f(lam) + 4.0 * f(lam + e) - f(lam + 2 * e)) / (2 * e)
            elif lam + e > 1.0:
                hit = (3.0 * f(lam) - 4.0 * f(lam - e) + f(lam - 2 * e)) / (2 * e)
            else:
                hit = (f(lam + e) - f(lam - e)) / (2 * e)
        else:
            self.fill([lam], n, mid)
            return self._grid_cache[key]
        self._grid_cache[key] = hit
        return hit


#: A node's four maps of one plane: source x, y (plane px) and their λ-derivatives.
NodePlane = tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32],
                  NDArray[np.float32]]


class NodeLattice:
    """Per-plane positions on the q grid shared by the node maps of every λ.

    Each sample's index and fraction on a uniform grid in
    ``q = (dx/fx)² + (dy/fy)²`` is computed once; a node then costs one gather of four
    table values per sample (value, slope in q, λ-derivative, its slope) and a few
    multiply-adds.

    Parameters
    ----------
    plane : PlaneLattice
        The plane's sample lattice.
    q_hi : float
        End of the q grid; samples beyond it show nothing at any λ (NaN maps).
    n : int
        Intervals of the q grid.

    Attributes
    ----------
    plane : PlaneLattice
        The plane's sample lattice (positions, bounds, mirroring).
    shape, quarter : tuple of int
        ``(H, W)`` of the plane and of its computed part (``plane.quarter``).
    q : numpy.ndarray of float32
        q per sample where masks are computed (the quarter when the mask mirrors).
    """

    def __init__(self, plane: PlaneLattice, q_hi: float, n: int) -> None:
        cam = plane.camera
        layout = plane.layout
        dx, dy = plane.dx, plane.dy
        qx, qy = (dx / cam.fx) ** 2, (dy / cam.fy) ** 2
        self.plane = plane
        self.shape = plane.shape
        self._minus_one: NDArray[np.float32] | None = None
        self._nan_part: NDArray[np.float32] | None = None
        self.q_max = float(qx.max() + qy.max())
        # Samples placed symmetrically about the principal point (the default one, no crop)
        # have mirrored maps: only the first half of such an axis is computed.
        Hq, Wq = self.quarter = plane.quarter
        # Plane coordinates: source = c' + a · M, per axis.
        self.ax = (dx[:Wq] / layout.sub_x).astype(np.float32)[None, :]
        self.ay = (dy[:Hq] / layout.sub_y).astype(np.float32)[:, None]
        self.cx = np.float32(plane.cx)
        self.cy = np.float32(plane.cy)
        # q per sample, for the mask of samples beyond ρ = 1 (k² q > 1) at a frame's λ: on
        # the part of the plane where masks are computed.
        Hm, Wm = self.quarter if plane.mask_mirrors else self.shape
        self.q = (qx[None, :Wm] + qy[:Hm, None]).astype(np.float32)
        # Largest q of each row and column there: rows and columns whose largest q is within
        # a frame's limit need no test.
        self.q_rows = self.q.max(axis=1)
        self.q_cols = self.q.max(axis=0)
        idx = np.empty((Hq, Wq), dtype=np.intp)
        frac = np.empty((Hq, Wq), dtype=np.float32)
        rows = max(1, _CHUNK_PIXELS // max(Wq, 1))
        inv = n / q_hi
        for r0 in range(0, Hq, rows):
            r1 = min(Hq, r0 + rows)
            pos = (qx[None, :Wq] + qy[r0:r1, None]) * inv
            i = np.minimum(pos.astype(np.intp), n - 1)
            frac[r0:r1] = pos - i
            i[pos > n * (1.0 + 1e-12)] = n + 1  # beyond the grid: the table's NaN row
            idx[r0:r1] = i
        self.idx, self.frac = idx, frac

    def maps(self, table: NDArray[np.float32]) -> NodePlane:
        """The plane's maps and their λ-derivatives for a node table.

        Parameters
        ----------
        table : numpy.ndarray of float32, shape (n + 2, 4)
            Rows ``[M, ΔM, ∂M/∂λ, Δ∂M/∂λ]`` at the q grid points (Δ: to the next
            point), the last row NaN.

        Returns
        -------
        gx, gy, dx, dy : numpy.ndarray of float32, shape :attr:`quarter`
            Source coordinates in plane pixels and their derivatives per unit λ, of the
            computed part of the plane (see :meth:`PlaneLattice.unfold`).
        """
        H, W = self.quarter
        gx, gy, dx, dy = (np.empty((H, W), dtype=np.float32) for _ in range(4))
        rows = max(1, _CHUNK_PIXELS // max(W, 1))
        for r0 in range(0, H, rows):
            r1 = min(H, r0 + rows)
            g = np.take(table, self.idx[r0:r1], axis=0)  # (rows, W, 4)
            f = self.frac[r0:r1]
            m = g[..., 1] * f
            m += g[..., 0]
            md = g[..., 3] * f
            md += g[..., 2]
            ay = self.ay[r0:r1]
            np.multiply(m, self.ax, out=gx[r0:r1])
            gx[r0:r1] += self.cx
            np.multiply(m, ay, out=gy[r0:r1])
            gy[r0:r1] += self.cy
            np.multiply(md, self.ax, out=dx[r0:r1])
            np.multiply(md, ay, out=dy[r0:r1])
        return gx, gy, dx, dy

    def inside(self, maps: NodePlane, margin: float) -> bool:
        """True when every source of node maps (their mirrors included) lies at least
        ``margin`` plane px inside the valid range."""
        gx, gy = maps[0], maps[1]
        lox, hix, loy, hiy = self.plane.bounds
        inside = ((gx >= lox + margin) & (gx <= hix - margin)
                  & (gy >= loy + margin) & (gy <= hiy - margin))
        if self.plane.mirror_x:  # the mirrored samples too
            mirror = 2.0 * self.cx - gx
            inside &= (mirror >= lox + margin) & (mirror <= hix - margin)
        if self.plane.mirror_y:
            mirror = 2.0 * self.cy - gy
            inside &= (mirror >= loy + margin) & (mirror <= hiy - margin)
        return bool(inside.all())

    @property
    def minus_one(self) -> NDArray[np.float32]:
        """A plane of -1 (the map value of samples that show nothing), made once."""
        if self._minus_one is None:
            self._minus_one = np.full(self.shape, -1.0, dtype=np.float32)
        return self._minus_one

    @property
    def nan_part(self) -> NDArray[np.float32]:
        """NaN over :attr:`quarter`, made once (marks samples that show nothing there)."""
        if self._nan_part is None:
            self._nan_part = np.full(self.quarter, np.nan, dtype=np.float32)
        return self._nan_part
