"""Remap grids of per-direction λ fields that change over time, from one table.

With λ depending on the direction φ (paper §5.4) the map is no longer radial, and
an exact grid solves Equation 1 at every sample (slow: docs/bench.md). But
each sample's source still lies on its own ray through the principal point (Equation 1
keeps directions), at a distance that depends only on the sample's ρ and on the λ of
its direction:

    u = c_x + (p - c_x)·k·S(ρ, λ(φ)),   v = c_y + (q - c_y)·k·S(ρ, λ(φ)),
    ρ = k·hypot((p - c_x)/f_x, (q - c_y)/f_y),   S(ρ, λ) = r(ρ, λ)/ρ,

with ``k = zoom/R`` (the framing's), ``r`` the plane radius solving Equation 1 and
``S(0, λ) = 1/ρ'(0)``. :class:`DirectionTable` tabulates ``S`` once per job over ρ ∈
[0, 1] and the λ range of the clip, and makes each frame's grids in cache-sized row
bands: λ of each sample (exactly, from the keys' smooth steps, when every key of the
field is a local extreme or flat, as with two keys; else read from a table of the
frame's λ(φ) at the samples' fixed angles), ``S`` looked up bilinearly in (ρ, λ) with
OpenCV, and the two multiply-adds above. A field with λ(-φ) = λ(φ) and a centred
principal point computes the top rows and mirrors the rest. ρ > 1 lies beyond the
input's corner circle (``r > R``) and is never shown.

Accuracy: OpenCV's bilinear lookup places a coordinate to 1/32 of a cell, so the
table's resolution is chosen (and checked on random points against the exact
solution) so that its lookup error stays under :data:`TABLE_BUDGET_PX` of the source
position. Reading λ(φ) from its table may add at most :data:`LAMBDA_BUDGET_PX` (bounded
per frame from the table's differences; a steeper field evaluates λ at every sample).
The tests compare frames with their exact grids (≤ 0.05 px on samples both show).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.grid import PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField, inverse_theta
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.lattice import PlaneLattice, finish_grid

__all__ = ["ANGLE_SAMPLES", "LAMBDA_BUDGET_PX", "TABLE_BUDGET_PX", "DirectionTable"]

#: Largest error of the table lookup in source pixels (part of the schedule's 0.05 px).
TABLE_BUDGET_PX = 0.02
#: Largest error, in source pixels, that reading λ(φ) from its table may cause; a frame
#: whose field is too steep in φ for the table evaluates λ at every sample instead.
LAMBDA_BUDGET_PX = 0.01
#: Samples of λ(φ) over the circle (per frame; linear interpolation between them).
ANGLE_SAMPLES = 8192
_MAX_CELLS = 1 << 23  # table size cap (32 MB of float32)
_BAND_PIXELS = 1 << 17  # samples per row band of a frame's grids (float32 temporaries: 512 KB)


def _zero_slopes(field: LambdaField) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``(start, rise)`` per interval of keyed directions when λ(φ) is a smooth step in each.

    The field is a periodic PCHIP; its slope at a key is 0 wherever the neighbouring
    secants do not have the same sign (a local extreme, or a flat side). When that holds
    at every key (always with two keys), each interval is the cubic Hermite piece with
    zero end slopes, ``λ = v_i + (v_{i+1} - v_i)·(3s² - 2s³)``: linear in the values,
    so a frame needs no table over φ. None otherwise, or for more than 255 keys.
    """
    v = np.asarray(field.values, dtype=np.float64)
    if len(v) < 2 or len(v) > 255:
        return None
    nxt = np.roll(v, -1)
    d = nxt - v  # secant signs (the angle steps are positive)
    prev = np.roll(d, 1)
    if np.any((np.sign(d) == np.sign(prev)) & (d != 0) & (prev != 0)):
        return None
    return v, d


def _mirror_symmetric(field: LambdaField) -> bool:
    """True when ``λ(-φ) = λ(φ)``: the keys mirrored about the horizontal axis are the keys."""
    keys = {(round(a % 360.0, 9), v) for a, v in zip(field.angles_deg, field.values, strict=True)}
    return keys == {(round(-a % 360.0, 9) % 360.0, v) for a, v in keys}


class _Plane:
    """The fixed per-sample quantities of one output plane (see the module docstring)."""

    def __init__(self, tf: ViewTransform, layout: PlaneLayout) -> None:
        cam = tf.camera
        lat = PlaneLattice(tf, layout)
        self.lattice = lat
        self.shape = lat.shape
        ex = lat.dx / cam.fx
        ey = lat.dy / cam.fy
        self.ex, self.ey = ex, ey  # normalized offsets, for λ at each sample's own angle
        self.hyp = np.hypot(ex[None, :], ey[:, None]).astype(np.float32)  # ρ/k
        self._angle_maps: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None
        self._steps: tuple[tuple[float, ...], NDArray[np.uint8], NDArray[np.float32]] | None
        self._steps = None
        # Source = base + d·m in this plane's own pixel coordinates (layout offsets out).
        self.base_x, self.base_y = lat.cx, lat.cy
        self.dx = lat.dx / layout.sub_x  # (W,) float64
        self.dy = lat.dy / layout.sub_y  # (H,)
        self.rho_idx: tuple[float, NDArray[np.float32]] | None = None  # (scale, hyp·scale)
        self.lo_x, self.hi_x, self.lo_y, self.hi_y = lat.bounds
        # Rows mirror about the principal point (a centred one, no vertical crop offset):
        # a field with λ(-φ) = λ(φ) then needs only the top half computed.
        self.mirror_y = lat.mirror_y and lat.centred_y

    def phi(self) -> NDArray[np.float64]:
        """Each sample's direction φ in [0, 2π) (radians, 0 right, π/2 up), (H, W)."""
        return np.mod(np.arctan2(-self.ey[:, None], self.ex[None, :]), 2.0 * math.pi)

    @property
    def angle_maps(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Float maps reading a table over φ at each sample's angle index (made once).

        The table has its row twice and the samples read row 0 (weight 1): with one row
        every read would take OpenCV's slow border path (docs/bench.md).
        """
        if self._angle_maps is None:
            a = (self.phi() * (ANGLE_SAMPLES / (2.0 * math.pi))).astype(np.float32)
            self._angle_maps = (a, np.zeros_like(a))
        return self._angle_maps

    def steps(self, angles_deg: tuple[float, ...]) -> tuple[NDArray[np.uint8],
                                                           NDArray[np.float32]]:
        """Per sample: the interval ``i`` of the keyed directions its angle lies in, and
        ``h = 3s² - 2s³`` of its position ``s`` in it (made once per set of directions)."""
        if self._steps is None or self._steps[0] != angles_deg:
            deg = np.degrees(self.phi())
            a = np.asarray(angles_deg)
            ext = np.concatenate([a, [a[0] + 360.0]])
            i = np.searchsorted(a, deg, side="right") - 1  # -1: before the first key
            below = i < 0
            i[below] = len(a) - 1
            lo = ext[i] - np.where(below, 360.0, 0.0)
            sfrac = (deg - lo) / (ext[i + 1] - ext[i])
            h = (sfrac * sfrac * (3.0 - 2.0 * sfrac)).astype(np.float32)
            self._steps = (angles_deg, i.astype(np.uint8), h)
        return self._steps[1], self._steps[2]


class DirectionTable:
    """Grids for any per-direction λ field of one camera, output and framing.

    Parameters
    ----------
    tf : ViewTransform
        A transformation of the job (any of its λ fields): camera, output size,
        crop and lattice are taken from it; zoom and λ come with each frame. No
        radial profile; a lens only if radial (its pixel radius a function of the ray
        angle alone: then ``S = rd(θ(ρ, λ))/ρ``, the same form).
    layouts : sequence of PlaneLayout
        The output planes (as :class:`~zbvideo.maps.schedule.GridSchedule`'s).
    lam_range : tuple of float
        ``(lo, hi)``: every λ the frames will ask for, 0 ≤ lo ≤ hi ≤ 1.

    Attributes
    ----------
    table : numpy.ndarray of float32, shape (n_lam, n_rho + 2)
        ``S`` at λ = lo … hi (rows) and ρ = 0 … 1 (columns), two more columns past
        ρ = 1 (copies of the last: masked samples may read them).
    error_px : float
        The largest lookup error found on the check points (source pixels).
    px_per_lam : float
        Source pixels a unit error of λ can move a sample by (max ``f·ρ·|∂S/∂λ|``, +10 %).
    exact_lambda_frames : int
        Frames whose field was too steep in φ for the angle table (λ per sample).
    """

    def __init__(self, tf: ViewTransform, layouts: Sequence[PlaneLayout],
                 lam_range: tuple[float, float]) -> None:
        if tf.profile is not None or (tf.lens is not None and not tf.lens.is_radial):
            raise ValueError("DirectionTable serves Equation 1 with no lens or a radial one, "
                             "without a radial profile")
        lo, hi = float(lam_range[0]), float(lam_range[1])
        if not 0.0 <= lo <= hi <= 1.0:
            raise ValueError(f"λ range {lam_range} is not within [0, 1]")
        self._tf = tf  # its lens and Θ (the same for every frame)
        self.lo, self.hi = lo, hi
        self.f_px = float(max(tf.camera.fx, tf.camera.fy))
        self.planes = tuple(_Plane(tf, lay) for lay in layouts)
        self._angles = np.arange(ANGLE_SAMPLES + 1) * (2.0 * math.pi / ANGLE_SAMPLES)
        self.n_rho = self.n_lam = 0  # the table's, set by _build
        self.table = np.zeros((0, 0), dtype=np.float32)
        self._rho_scale = self._lam_scale = 0.0
        n_rho, n_lam = 257, 9 if hi > lo else 1
        while True:
            self._build(n_rho, n_lam)
            e_rho, e_lam = self._check()
            self.error_px = e_rho + e_lam
            if self.error_px <= TABLE_BUDGET_PX or n_rho * n_lam * 4 > _MAX_CELLS:
                break
            # Refine each axis whose error is over its half of the budget, by the factor
            # the error asks for (OpenCV's 1/32-cell placing makes it ∝ the cell size).
            half = TABLE_BUDGET_PX / 2
            if e_rho > half:
                n_rho = int((n_rho - 1) * min(8.0, max(2.0, 1.2 * e_rho / half))) + 1
            if e_lam > half and n_lam > 1:
                n_lam = int((n_lam - 1) * min(8.0, max(2.0, 1.2 * e_lam / half))) + 1
        # G = max f·ρ·|∂S/∂λ|: source pixels per unit of λ error (from the table's rows).
        if self.n_lam > 1:
            rho = np.linspace(0.0, 1.0, self.n_rho)[None, :]
            ds = np.abs(np.diff(self.table[:, : self.n_rho].astype(np.float64), axis=0))
            self.px_per_lam = float((self.f_px * rho * ds).max() * self._lam_scale) * 1.1
        else:
            self.px_per_lam = 0.0  # one λ: nothing to misread
        self.exact_lambda_frames = 0

    # -- the table -------------------------------------------------------------------------
    def _exact(self, rho: NDArray[np.float64], lam: NDArray[np.float64]) -> NDArray[np.float64]:
        """``S(ρ, λ)``, the source's offset from the centre over ρ (focal units); ρ ≤ 1.

        No lens: ``r/ρ`` with ``r = tan θ`` solving Equation 1 (``1/ρ'(0)`` at ρ = 0). A
        radial lens: ``rd(θ)/ρ`` with θ solving Equation 1 in angle form and ``rd`` the
        lens's distorted radius (``rd'(0)/ρ'_θ(0)`` at ρ = 0, ``rd'(0)`` numerically).
        """
        tf = self._tf
        with np.errstate(invalid="ignore", divide="ignore"):
            if tf.lens is None:
                r = tf.plane_radius(rho, lam)
                d0 = 1.0  # r = tan θ: dr/dθ = 1 at the axis
            else:
                r = tf.lens.radial(inverse_theta(rho, lam, tf.theta_max))
                eps = 1e-7
                d0 = float(tf.lens.radial(np.array(eps))) / eps
            s0 = d0 / tf.drho_dtheta0(lam)
            return np.where(rho > 0, r / np.where(rho > 0, rho, 1.0), s0)

    def _build(self, n_rho: int, n_lam: int) -> None:
        self.n_rho, self.n_lam = n_rho, n_lam
        rho = np.linspace(0.0, 1.0, n_rho)
        lam = np.linspace(self.lo, self.hi, n_lam) if n_lam > 1 else np.array([self.lo])
        s = self._exact(rho[None, :], lam[:, None])
        t = np.empty((n_lam, n_rho + 2), dtype=np.float32)
        t[:, :n_rho] = s
        t[:, n_rho:] = t[:, n_rho - 1: n_rho]
        self.table = t
        self._rho_scale = float(n_rho - 1)  # column index per unit ρ
        self._lam_scale = (n_lam - 1) / (self.hi - self.lo) if n_lam > 1 else 0.0

    def _lookup(self, rho_idx: NDArray[np.float32], lam_idx: NDArray[np.float32]
                ) -> NDArray[np.float32]:
        return cv2.remap(self.table, rho_idx, lam_idx, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)

    def _check(self) -> tuple[float, float]:
        """Lookup error (source px) along ρ (λ on rows) and along λ (ρ on columns)."""
        rng = np.random.default_rng(12345)
        n = 1 << 14
        rho = rng.random(n)
        rows = rng.integers(0, self.n_lam, n)
        lam_rows = self.lo + rows / self._lam_scale if self.n_lam > 1 else np.full(n, self.lo)
        e_rho = self._err(rho, lam_rows, rho * self._rho_scale, rows.astype(np.float64))
        if self.n_lam == 1:
            return e_rho, 0.0
        cols = rng.integers(0, self.n_rho, n)
        lam = self.lo + rng.random(n) * (self.hi - self.lo)
        e_lam = self._err(cols / self._rho_scale, lam, cols.astype(np.float64),
                          (lam - self.lo) * self._lam_scale)
        return e_rho, e_lam

    def _err(self, rho: NDArray[np.float64], lam: NDArray[np.float64],
             ci: NDArray[np.float64], ri: NDArray[np.float64]) -> float:
        got = self._lookup(ci.astype(np.float32)[None, :], ri.astype(np.float32)[None, :])[0]
        # |Δu| ≤ f·(ρ/k)·k·|ΔS| = f·ρ·|ΔS| (the sample's offset from the centre is ≤ f·ρ/k).
        return float((self.f_px * rho * np.abs(got - self._exact(rho, lam))).max())

    # -- frames ----------------------------------------------------------------------------
    def grids(self, tf: ViewTransform) -> tuple[RemapGrid, ...]:
        """The plane grids of one frame's transformation (its zoom and λ field).

        Parameters
        ----------
        tf : ViewTransform
            Same camera, output and framing as the table's, any λ field with values
            in the table's range.

        Returns
        -------
        tuple of RemapGrid
            One per layout: float32 maps, -1 and ``valid`` False where nothing shows.
        """
        field: LambdaField = tf.lam
        k = tf.zoom / tf.R
        steps = _zero_slopes(field)
        if steps is not None:  # λ exact at every sample, from the smooth steps
            start, rise = steps
            return self._grids(tf, k, None, ((start - self.lo) * self._lam_scale,
                                             rise * self._lam_scale))
        row = np.asarray(field(self._angles), dtype=np.float64)
        # What reading λ between the table's angles can miss: linear interpolation (|Δ²|/8,
        # doubled for safety) and OpenCV's placing of a read to 1/32 of a bin (|Δ|/64).
        wrap = np.concatenate([row[-2:-1], row])  # row[0] = row[-1]: the circle closes
        interp = 2.0 * float(np.abs(np.diff(wrap, 2)).max(initial=0.0)) / 8.0
        misread = interp + float(np.abs(np.diff(row)).max(initial=0.0)) / 64.0
        per_sample = misread * self.px_per_lam > LAMBDA_BUDGET_PX
        if per_sample:
            self.exact_lambda_frames += 1
        lam_row = ((np.clip(row, self.lo, self.hi) - self.lo) * self._lam_scale)
        lam_row = np.repeat(lam_row.astype(np.float32)[None, :], 2, axis=0)
        return self._grids(tf, k, None if per_sample else lam_row, None)

    def _grids(self, tf: ViewTransform, k: float, lam_row: NDArray[np.float32] | None,
               steps: tuple[NDArray[np.float64], NDArray[np.float64]] | None
               ) -> tuple[RemapGrid, ...]:
        """The grids with λ from the φ table ``lam_row``, from the keys' smooth steps
        ``steps`` (λ index at each interval's start and its rise), or, with neither, from
        the field at every sample."""
        field = tf.lam
        scale = k * self._rho_scale
        sym = _mirror_symmetric(field)
        out = []
        for pl in self.planes:
            H, W = pl.shape
            rows = (H + 1) // 2 if sym and pl.mirror_y else H  # the rest mirrors
            if pl.rho_idx is None or pl.rho_idx[0] != scale:  # the same for a fixed zoom
                pl.rho_idx = (scale, pl.hyp * np.float32(scale))
            lam_all = None
            if steps is not None:
                idx, h = pl.steps(field.angles_deg)
                start, rise = (v.astype(np.float32) for v in steps)
            elif lam_row is None:  # too steep for the table: λ at each sample's own angle
                lam = field(pl.phi())
                lam_all = ((np.clip(lam, self.lo, self.hi) - self.lo)
                           * self._lam_scale).astype(np.float32)
            # u = base + (d·k)·S: the zoom folded into the 1-D offsets. Samples past ρ = 1
            # read S(1) or more, so their sources lie beyond the farthest corner (r > R)
            # and fail the bounds test below like every other source outside the picture.
            dxk = (pl.dx * k).astype(np.float32)[None, :]
            dyk = (pl.dy * k).astype(np.float32)[:, None]
            map_x = np.empty((H, W), np.float32)
            map_y = np.empty((H, W), np.float32)
            ok = np.empty((H, W), np.uint8)
            band = max(1, _BAND_PIXELS // max(W, 1))  # rows whose temporaries stay in cache
            for r0 in range(0, rows, band):
                r1 = min(rows, r0 + band)
                if steps is not None:
                    ib = idx[r0:r1]
                    lam_idx = np.take(rise, ib)
                    lam_idx *= h[r0:r1]
                    lam_idx += np.take(start, ib)
                elif lam_all is None:
                    assert lam_row is not None
                    lam_idx = cv2.remap(lam_row, pl.angle_maps[0][r0:r1],
                                        pl.angle_maps[1][r0:r1], cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_REPLICATE)
                else:
                    lam_idx = lam_all[r0:r1]
                m = self._lookup(pl.rho_idx[1][r0:r1], lam_idx)
                mx, my = map_x[r0:r1], map_y[r0:r1]
                np.multiply(dxk, m, out=mx)
                mx += np.float32(pl.base_x)
                np.multiply(dyk[r0:r1], m, out=my)
                my += np.float32(pl.base_y)
                cv2.inRange(mx, pl.lo_x, pl.hi_x, dst=ok[r0:r1])
                cv2.bitwise_and(ok[r0:r1], cv2.inRange(my, pl.lo_y, pl.hi_y), dst=ok[r0:r1])
            if rows < H:  # the lower rows mirror the upper ones
                pl.lattice.mirror_lower_rows(map_x, map_y, ok)
            bad = ok == 0 if cv2.countNonZero(ok) < ok.size else None
            out.append(finish_grid(map_x, map_y, bad))
        return tuple(out)
