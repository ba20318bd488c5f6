"""Static remap grids: the per-pixel source coordinates of one transformation, built once.

One :class:`~zbvideo.geometry.grid.RemapGrid` per plane, its samples placed by the
shared :class:`~zbvideo.maps.lattice.PlaneLattice`.

For a constant λ the transformation is radial: the source of an output sample
is ``c + (p - c) · M(ρ²)``. ``M`` is solved exactly (Newton, see
:mod:`~zbvideo.geometry.projection`) on a 1-D table in ρ², refined until
linear interpolation in the table is within :data:`TABLE_TOLERANCE_PX` of the
exact map everywhere on the frame; then each pixel costs a few multiply-adds.
A per-direction λ is solved exactly per pixel. A radial profile in place of
Equation 1 (:attr:`ViewTransform.profile`, the optimal minimax map) takes the
same table path with its own inverse.

With a radially symmetric real lens whose ``rd(θ)`` is odd in θ (Kannala–Brandt
fisheye, radial-only radtan, the ideal fisheyes, double sphere, EUCM) the
composite map (Equation 1 inverse, then the lens) is still radial,
``M(ρ²) = k · rd(θ(ρ)) / ρ``, smooth in ρ², and takes the same table path; with
tangential or affine terms, or even terms in θ (``radial_poly``, most OCamCalib
polynomials, lensfun's ptlens: :attr:`LensModel.odd_in_theta` is False), the
Equation 1 inverse θ(ρ²) is tabulated the same way and the lens's projection is
applied per pixel.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.geometry.projection import inverse_theta
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.lattice import PlaneLattice, finish_grid, source_bounds

__all__ = ["TABLE_TOLERANCE_PX", "build_grid", "max_grid_error", "radial_function"]

#: Largest difference, in input pixels, allowed between the table-interpolated
#: radial map and the exact float64 map (well below float32 resolution at 4K).
TABLE_TOLERANCE_PX = 1e-5

#: Pixels per chunk when building a grid (keeps temporaries in cache and memory flat).
_CHUNK_PIXELS = 1 << 16  # 64k: float64 temporaries of 512 KB stay in L2 (docs/bench.md)


def radial_function(tf: ViewTransform) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """The exact radial map ``M(s)`` of a constant-λ transformation with a radial lens or none.

    The source of an output sample is ``c + (p - c) · M(s)`` with ``s = ρ²`` (see the
    module docstring). Solved per value (Newton, float64, about 1e-15 relative).

    Parameters
    ----------
    tf : ViewTransform
        A transformation with a constant λ and no lens or a radially symmetric one.

    Returns
    -------
    callable
        ``M(s)`` for an array of ``s = ρ² ≥ 0`` (float64, any shape); NaN where the
        ray is at or past 90° (or beyond the lens's reach).
    """
    lam = tf.lam.values[0]
    k = tf.zoom / tf.R
    lens = tf.lens
    if lens is None:
        drho0 = float(tf._drho0(lam))

        def M(s: NDArray[np.float64]) -> NDArray[np.float64]:
            rho = np.sqrt(s)
            r = tf.plane_radius(rho, lam)  # Equation 1's inverse, or the radial profile's
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.where(rho > 0, k * r / rho, k / drho0)
    else:
        # M(0) = k · (d rd/dθ)(0) / (dρ/dθ)(0); the slope is 1 for most models (then k is
        # used as is), 1/(1+ξ) for the double sphere.
        drho0 = float(tf.drho_dtheta0(lam))
        slope0 = float(lens._radial_slope(np.zeros(())))
        k0 = k if slope0 == 1.0 else k * slope0
        th_max = tf.theta_max

        def M(s: NDArray[np.float64]) -> NDArray[np.float64]:
            rho = np.sqrt(s)
            theta = inverse_theta(rho, lam, th_max)
            ok = theta <= lens.theta_limit
            rd = np.where(ok, lens.radial(np.where(ok, theta, 0.0)), np.nan)
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.where(rho > 0, k * rd / rho, k0 / drho0)

    return M


def _radial_table(tf: ViewTransform, s_max: float, scale_px: float) -> tuple[NDArray, float]:
    """Table of ``M(s)`` on ``s = ρ² ∈ [0, s_max]``, uniformly spaced.

    Refined (doubling) until linear interpolation of M times the largest
    offset ``scale_px`` is within :data:`TABLE_TOLERANCE_PX` at every midpoint.
    Entries beyond the visible range are NaN.
    """
    M = radial_function(tf)
    n = 1024
    while True:
        s = np.linspace(0.0, s_max, n + 1)
        table = M(s)
        mids = M((s[:-1] + s[1:]) / 2.0)
        interp = (table[:-1] + table[1:]) / 2.0
        err = np.abs(mids - interp)
        finite = np.isfinite(err)
        worst = float(err[finite].max()) if finite.any() else 0.0
        if worst * scale_px <= TABLE_TOLERANCE_PX or n >= 1 << 23:
            return table, s_max / n
        n *= 2


def _theta_table(tf: ViewTransform, s_max: float, scale_px: float) -> tuple[NDArray, float]:
    """Table of ``T(s) = θ(ρ)/ρ`` on ``s = ρ² ∈ [0, s_max]`` (Equation 1 inverse, angle form).

    ``θ/ρ`` is smooth in ``s`` (θ itself goes like √s at 0); refined (doubling) until
    linear interpolation of θ, times ``scale_px`` (pixels per radian), is within
    :data:`TABLE_TOLERANCE_PX` at every midpoint.
    """
    lam = tf.lam.values[0]
    th_max = tf.theta_max
    t0 = 1.0 / float(tf.drho_dtheta0(lam))

    def T(s: NDArray[np.float64]) -> NDArray[np.float64]:
        rho = np.sqrt(s)
        theta = inverse_theta(rho, lam, th_max)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(rho > 0, theta / rho, t0)

    n = 1024
    while True:
        s = np.linspace(0.0, s_max, n + 1)
        table = T(s)
        mid = (s[:-1] + s[1:]) / 2.0
        err = np.abs(T(mid) - (table[:-1] + table[1:]) / 2.0) * np.sqrt(mid)
        finite = np.isfinite(err)
        worst = float(err[finite].max()) if finite.any() else 0.0
        if worst * scale_px <= TABLE_TOLERANCE_PX or n >= 1 << 23:
            return table, s_max / n
        n *= 2


def _lookup(table: NDArray[np.float64], step: float, s: NDArray[np.float64]) -> NDArray:
    """Linear interpolation in a uniform table (NaN beyond its end)."""
    pos = s * (1.0 / step)
    idx = np.minimum(pos.astype(np.intp), table.size - 2)
    frac = pos - idx
    lo = table[idx]
    out = lo + frac * (table[idx + 1] - lo)
    out[pos > table.size - 1] = np.nan
    return out


def build_grid(tf: ViewTransform, layout: PlaneLayout = FULL) -> RemapGrid:
    """Build the remap grid of one output plane.

    Parameters
    ----------
    tf : ViewTransform
        The transformation (output size, framing, λ field).
    layout : PlaneLayout
        The plane's subsampling and siting; the input plane has the same layout.

    Returns
    -------
    RemapGrid
        float32 maps of shape ``layout.plane_size(tf.width, tf.height)`` (as H, W).
    """
    lat = PlaneLattice(tf, layout)
    H, W = lat.shape
    xs, ys = lat.xs, lat.ys
    map_x = np.empty((H, W), dtype=np.float32)
    map_y = np.empty((H, W), dtype=np.float32)
    rows = max(1, _CHUNK_PIXELS // max(W, 1))
    cam = tf.camera
    # Sources that show something (luma px; NaN fails every comparison).
    x_lo, x_hi, y_lo, y_hi = source_bounds(cam)

    if tf.lam.is_constant and (tf.lens is None or (tf.lens.is_radial
                                                   and tf.lens.model.odd_in_theta)):
        k = tf.zoom / tf.R
        dx, dy = lat.dx, lat.dy
        sx = (k * dx / cam.fx) ** 2
        sy = (k * dy / cam.fy) ** 2
        # ρ > 1 is beyond the input's corner circle (r > R): never visible, so the table
        # stops there (NaN beyond, masked below). Tabulating the output's full ρ range made
        # "fit" framings of wide pictures refine the table towards 90°, up to its 8M cap.
        s_max = min(float(sx.max() + sy.max()), 1.0 + 1e-9)
        scale_px = float(max(np.abs(dx).max(), np.abs(dy).max(), 1.0))
        table, step = _radial_table(tf, max(s_max, 1e-300), scale_px)
        for r0 in range(0, H, rows):
            r1 = min(H, r0 + rows)
            s = sx[None, :] + sy[r0:r1, None]
            m = _lookup(table, step, s)
            map_x[r0:r1] = cam.cx + dx[None, :] * m
            map_y[r0:r1] = cam.cy + dy[r0:r1, None] * m
        # NaN (beyond the table: rays at or past 90°) fails every comparison.
        bad = ~((map_x >= x_lo) & (map_x <= x_hi) & (map_y >= y_lo) & (map_y <= y_hi))
    elif tf.lam.is_constant and tf.lens is not None:
        # Lens with tangential or affine terms, or whose rd(θ) has even terms (not smooth
        # in ρ²): Equation 1 is still radial, so θ(ρ²) comes from a 1-D table; the lens's
        # forward projection is applied per pixel.
        lens = tf.lens
        k = tf.zoom / tf.R
        ex = lat.dx / cam.fx
        ey = lat.dy / cam.fy
        sx, sy = (k * ex) ** 2, (k * ey) ** 2
        s_max = min(float(sx.max() + sy.max()), 1.0 + 1e-9)  # ρ ≤ 1: θ ≤ Θ, as above
        th = np.linspace(0.0, min(tf.theta_max, lens.theta_limit), 4097)
        scale_px = 2.0 * max(cam.fx, cam.fy) * float(np.abs(lens._radial_slope(th)).max())
        table, step = _theta_table(tf, max(s_max, 1e-300), scale_px)
        bad = np.zeros((H, W), dtype=bool)
        for r0 in range(0, H, rows):
            r1 = min(H, r0 + rows)
            s = sx[None, :] + sy[r0:r1, None]
            theta = np.sqrt(s) * _lookup(table, step, s)
            hyp = np.hypot(ex[None, :], ey[r0:r1, None])
            with np.errstate(invalid="ignore", divide="ignore"):
                c = np.where(hyp > 0, ex[None, :] / hyp, 1.0)
                sn = np.where(hyp > 0, ey[r0:r1, None] / hyp, 0.0)
            u, v = lens.project(theta, c, sn)
            map_x[r0:r1] = u
            map_y[r0:r1] = v
            bad[r0:r1] = ~((u >= x_lo) & (u <= x_hi) & (v >= y_lo) & (v <= y_hi))
    else:
        bad = np.zeros((H, W), dtype=bool)
        for r0 in range(0, H, rows):
            r1 = min(H, r0 + rows)
            u, v = tf.source_coords(xs, ys[r0:r1])
            map_x[r0:r1] = u
            map_y[r0:r1] = v
            bad[r0:r1] = np.isnan(u)

    # The maps address the input plane of the same layout.
    return finish_grid(map_x, map_y, bad, layout)


def max_grid_error(tf: ViewTransform, grid: RemapGrid, layout: PlaneLayout = FULL,
                   rows: int | None = None) -> float:
    """Largest distance (plane pixels) between a grid and the exact float64 map.

    Parameters
    ----------
    tf, grid, layout
        The transformation, a grid built from it, and the plane's layout.
    rows : int, optional
        Check only every ``rows``-th row (all rows when None).

    Returns
    -------
    float
        Max over valid samples of ``hypot(Δx, Δy)`` in the plane's pixels.
    """
    lat = PlaneLattice(tf, layout)
    sel = np.arange(0, lat.shape[0], rows or 1)
    u, v = tf.source_coords(lat.xs, lat.ys[sel])
    u = (u - layout.offset_x) / layout.sub_x
    v = (v - layout.offset_y) / layout.sub_y
    ok = np.isfinite(u)
    if grid.valid is not None:
        ok &= grid.valid[sel]
    d = np.hypot(grid.map_x[sel].astype(np.float64) - u, grid.map_y[sel].astype(np.float64) - v)
    return float(d[ok].max()) if ok.any() else 0.0
