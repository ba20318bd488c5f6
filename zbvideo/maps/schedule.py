"""Grids that follow λ over time: :class:`GridSchedule`.

:class:`GridSchedule` gives the remap grids for each frame time, modelling
only what the job needs:

* λ constant over time: one grid for the whole clip;
* λ(t) the same in every direction: grids at a few λ *nodes*, each with the
  maps' derivatives in λ, chosen so that cubic Hermite interpolation in λ
  between the two nodes around a frame's λ stays within :data:`TOLERANCE_PX`
  of the exact map at every pixel (a bound over all radii, not a sample); each
  frame's map is then four multiply-adds per sample (for half of each axis
  when the maps are mirror-symmetric about the principal point), and the next
  frame's grids are computed ahead on a worker thread. Frames whose λ equals
  a key's λ get that λ's exact grid (so a key frame is bit-identical to the
  static correction); frames with the same λ as the previous frame reuse its
  grids;
* λ varying over time per direction: every frame's grids from one
  :class:`~zbvideo.maps.table.DirectionTable`.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import ConfigError
from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField, inverse_r
from zbvideo.geometry.transform import ViewTransform
from zbvideo.keyframes import LambdaTrack
from zbvideo.maps import static as _static
from zbvideo.maps.static import build_grid

if TYPE_CHECKING:
    from concurrent.futures import Future, ThreadPoolExecutor

__all__ = ["TOLERANCE_PX", "GridSchedule"]

#: Largest distance (plane pixels) allowed between a blended grid and the exact map.
TOLERANCE_PX = 0.05

#: Node selection bounds the interpolation error by this fraction of the tolerance (the
#: rest is margin for the node tables' 1e-3 px and float32 rounding).
_NODE_TARGET = 0.95

#: Interpolation error allowed in a node table over q (px, values and derivative terms).
_NODE_TABLE_PX = 1e-3

#: Radii (uniform in q = (dx/fx)² + (dy/fy)²) at which interpolation errors are bounded.
_PROFILE_SAMPLES = 2049

#: Positions inside a node interval (fractions of it) at which the error is bounded.
_CHECK_AT = tuple(j / 8 for j in range(1, 8))

#: Newton steps of :func:`_eq1_radius` from a start near the root (else the exact solver).
_RADIUS_STEPS = 5

#: Step in λ of the finite differences that give d(k²)/dλ (and, with a lens, the maps'
#: λ-derivatives; without one they are exact, :func:`_eq1_lambda_slope`).
_LAMBDA_STEP = 1e-4

#: Node intervals narrower than this that still miss the tolerance get exact grids.
_MIN_SPACING = 2.0**-10

#: Samples per row band of the per-frame interpolation.
_BLEND_BAND = 1 << 17

#: Largest ρ² that shows something (build_grid's rule: the input's corner circle).
_RHO_LIMIT = 1.0 + 1e-9

#: Largest relative error allowed in the interpolated k_λ² of a node interval (its mask
#: of samples beyond ρ = 1); intervals that miss it compute k_λ² exactly per frame.
_K2_REL = 1e-9

#: Most intervals of a node table over q (finer needs make the node's intervals exact).
_MAX_TABLE = 1 << 17

#: The node tables reach this factor past the largest q that shows something at some λ.
_Q_MARGIN = 1.1


# -- grids --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _NodeMaps:
    """The maps of every plane at one λ node, and their derivatives in λ.

    ``maps[j] = (gx, gy, dx, dy)``: float32 source coordinates of plane ``j``
    (NaN where the sample shows nothing at any λ of the clip) and their
    derivatives ``∂/∂λ`` in plane pixels per unit λ, each of shape
    ``_Lattice.quarter`` (the part of the plane that is computed; the rest mirrors).
    """

    maps: tuple[tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32],
                      NDArray[np.float32]], ...]
    near_edge: bool  # some source lies within 2 tolerances of the picture's edge, or none


def _plane_bounds(tf: ViewTransform, layout: PlaneLayout) -> tuple[float, float, float, float]:
    """Valid source range in plane coordinates (the rule of :func:`build_grid`)."""
    cam = tf.camera
    slack = 1e-4
    lox = (-0.5 - slack - layout.offset_x) / layout.sub_x
    hix = (cam.width - 0.5 + slack - layout.offset_x) / layout.sub_x
    loy = (-0.5 - slack - layout.offset_y) / layout.sub_y
    hiy = (cam.height - 0.5 + slack - layout.offset_y) / layout.sub_y
    return lox, hix, loy, hiy


def _eq1_lambda_slope(m: NDArray[np.float64], q: NDArray[np.float64], lam: float, R: float,
                      dk: float) -> NDArray[np.float64]:
    """Exact λ-derivative of a constant-λ radial profile of Equation 1 (no lens).

    Parameters
    ----------
    m : numpy.ndarray of float64, shape (n,)
        The profile ``M̃_λ(q)`` at ``q`` (NaN where nothing is defined).
    q : numpy.ndarray of float64, shape (n,)
        ``(dx/fx)² + (dy/fy)²`` of the output samples (≥ 0).
    lam : float
        λ.
    R : float
        The camera's corner radius ``tan Θ``.
    dk : float
        ``dk/dλ`` of the zoom ``k = zoom / R`` (0 when the framing does not depend on λ).

    Returns
    -------
    numpy.ndarray of float64, shape (n,)
        ``∂M̃_λ(q)/∂λ`` at fixed q (NaN where ``m`` is).

    Notes
    -----
    With ``F(r, λ) = λ r/R + (1-λ) t(r)/T`` (Equation 1, ``t = tan(θ/2) = r τ(r)``,
    ``τ = 1/(√(1+r²) + 1)``, ``T = t(R)``), the plane radius ``r`` of a sample solves
    ``F(r, λ) = k(λ) √q`` and ``M̃ = r / √q``. Differentiating at fixed q:
    ``F_r r' + F_λ = k' √q``, so ``M̃' = r'/√q = (k' - F_λ/√q) / F_r`` with
    ``F_λ = r/R - t/T = r (1/R - τ/T)``, hence ``F_λ/√q = M̃ (1/R - τ/T)``, and
    ``F_r = λ/R + (1-λ)(1 + t²) / (2 T (1 + r²))`` (:func:`~zbvideo.geometry.projection.
    drho_dr`). At q = 0 (r = 0, τ = 1/2) this is the limit, finite.
    """
    r = m * np.sqrt(q)
    tau = 1.0 / (np.sqrt(1.0 + r * r) + 1.0)
    t = r * tau
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    f_r = lam / R + (1.0 - lam) * (1.0 + t * t) / (2.0 * T * (1.0 + r * r))
    return (dk - m * (1.0 / R - tau / T)) / f_r


def _eq1_radius(rho: NDArray[np.float64], lam: NDArray[np.float64], R: float,
                start: NDArray[np.float64]) -> NDArray[np.float64]:
    """Equation 1 solved for the plane radius by Newton's method from a given start.

    Parameters
    ----------
    rho : numpy.ndarray of float64
        Transformed radii ``ρ ≥ 0``.
    lam : numpy.ndarray of float64
        λ, broadcast against ``rho``.
    R : float
        The camera's corner radius ``tan Θ``.
    start : numpy.ndarray of float64
        A guess of the radius per value (any; NaN or negative starts from 0).

    Returns
    -------
    numpy.ndarray of float64
        ``r`` with ``ρ(r) = λ r/R + (1-λ) t(r)/T = rho`` (``t = tan(θ/2)``), to float64
        resolution; where :data:`_RADIUS_STEPS` steps from the start do not settle (a poor
        start, or no root: a ray at or past 90°), the value of
        :func:`~zbvideo.geometry.projection.inverse_r` (NaN without a root).

    Notes
    -----
    ``ρ(r)`` is increasing and concave for ``r ≥ 0`` (``ρ'' = (1-λ) t''/T ≤ 0``, see
    :func:`~zbvideo.geometry.projection.d2rho_dr2`), so a Newton step from anywhere lands
    at or below the root (the tangent lies above the curve) and from below the iterates
    increase to it, quadratically: from the node interpolant (within ~1e-4 relative) a
    few steps reach the float64 floor.
    """
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    rho, lam = np.broadcast_arrays(rho, lam)
    with np.errstate(invalid="ignore"):
        r = np.where(start >= 0.0, start, 0.0)  # NaN compares false: start from 0
    step = np.zeros_like(r)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(_RADIUS_STEPS):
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


def _hermite_weights(s: float, h: float) -> tuple[float, float, float, float]:
    """Cubic Hermite basis at ``s ∈ [0, 1]`` on an interval of width ``h``.

    Returns the weights of the value at the start, the value at the end, and the
    derivatives (per unit λ) at the start and the end.
    """
    s2 = s * s
    s3 = s2 * s
    h01 = -2.0 * s3 + 3.0 * s2
    return 1.0 - h01, h01, (s3 - 2.0 * s2 + s) * h, (s3 - s2) * h


class _Lattice:
    """Per-plane positions on the q grid shared by the node maps of every λ.

    A constant-λ map is ``c + d · M̃_λ(q)`` with ``q = (dx/fx)² + (dy/fy)²`` fixed per
    sample (:math:`M̃_λ(q) = M_λ(k_λ² q)`, with ``k``, the zoom over R, that may
    change with λ under fit or hfov framing). Each sample's index and fraction on a
    uniform grid in q is computed once; a node then costs one gather of four table
    values per sample (value, slope in q, λ-derivative, its slope) and a few
    multiply-adds.

    Parameters
    ----------
    tf : ViewTransform
        Any transformation of the clip (the camera and the canvas do not change with λ).
    layout : PlaneLayout
        The plane.
    q_hi : float
        End of the q grid; samples beyond it show nothing at any λ (NaN maps).
    n : int
        Intervals of the q grid.
    """

    def __init__(self, tf: ViewTransform, layout: PlaneLayout, q_hi: float, n: int) -> None:
        W, H = layout.plane_size(tf.width, tf.height)
        xs = layout.sub_x * np.arange(W, dtype=np.float64) + layout.offset_x
        ys = layout.sub_y * np.arange(H, dtype=np.float64) + layout.offset_y
        cam = tf.camera
        p, q = tf.canvas_coords(xs, ys)
        dx, dy = p - cam.cx, q - cam.cy
        qx, qy = (dx / cam.fx) ** 2, (dy / cam.fy) ** 2
        self.layout = layout
        self.shape = (H, W)
        self._minus_one: NDArray[np.float32] | None = None
        self._nan_part: NDArray[np.float32] | None = None
        self.q_max = float(qx.max() + qy.max())
        # Samples placed symmetrically about the principal point (the default one, no crop)
        # have mirrored maps: only the first half of such an axis is computed.
        self.sym_x = W > 1 and bool(np.abs(dx + dx[::-1]).max() <= 1e-9 * cam.fx)
        self.sym_y = H > 1 and bool(np.abs(dy + dy[::-1]).max() <= 1e-9 * cam.fy)
        Wq = (W + 1) // 2 if self.sym_x else W
        Hq = (H + 1) // 2 if self.sym_y else H
        self.quarter = (Hq, Wq)
        # Plane coordinates: source = c' + a · M, per axis.
        self.ax = (dx[:Wq] / layout.sub_x).astype(np.float32)[None, :]
        self.ay = (dy[:Hq] / layout.sub_y).astype(np.float32)[:, None]
        self.cx = np.float32((cam.cx - layout.offset_x) / layout.sub_x)
        self.cy = np.float32((cam.cy - layout.offset_y) / layout.sub_y)
        self.bounds = _plane_bounds(tf, layout)
        lox, hix, loy, hiy = self.bounds
        # The valid range mirrors with the maps when it is centred on the principal point.
        self.mask_mirrors = ((self.sym_x or self.sym_y)
                             and (not self.sym_x or abs(lox + hix - 2.0 * float(self.cx)) < 1e-6)
                             and (not self.sym_y or abs(loy + hiy - 2.0 * float(self.cy)) < 1e-6))
        # q per sample, for the mask of samples beyond ρ = 1 (k² q > 1) at a frame's λ: on
        # the part of the plane where masks are computed.
        Hm, Wm = self.quarter if self.mask_mirrors else self.shape
        self.q = (qx[None, :Wm] + qy[:Hm, None]).astype(np.float32)
        # Largest q of each row and column there: rows and columns whose largest q is within
        # a frame's limit need no test.
        self.q_rows = self.q.max(axis=1)
        self.q_cols = self.q.max(axis=0)
        idx = np.empty((Hq, Wq), dtype=np.intp)
        frac = np.empty((Hq, Wq), dtype=np.float32)
        rows = max(1, _static._CHUNK_PIXELS // max(Wq, 1))
        inv = n / q_hi
        for r0 in range(0, Hq, rows):
            r1 = min(Hq, r0 + rows)
            pos = (qx[None, :Wq] + qy[r0:r1, None]) * inv
            i = np.minimum(pos.astype(np.intp), n - 1)
            frac[r0:r1] = pos - i
            i[pos > n * (1.0 + 1e-12)] = n + 1  # beyond the grid: the table's NaN row
            idx[r0:r1] = i
        self.idx, self.frac = idx, frac

    def maps(self, table: NDArray[np.float32]) -> tuple[NDArray[np.float32], ...]:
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
            computed part of the plane (see :meth:`unfold`).
        """
        H, W = self.quarter
        out = tuple(np.empty((H, W), dtype=np.float32) for _ in range(4))
        gx, gy, dx, dy = out
        rows = max(1, _static._CHUNK_PIXELS // max(W, 1))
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
        return out

    def unfold_mask(self, ok: NDArray[np.uint8], r0: int = 0, r1: int | None = None) -> None:
        """Mirror a mask computed on rows ``r0:r1`` of :attr:`quarter` (default: all of it)
        to the rest of the plane (in place)."""
        import cv2

        H, W = self.shape
        Hq, Wq = self.quarter
        r1 = Hq if r1 is None else r1
        if self.sym_x and W > Wq:
            cv2.flip(ok[r0:r1, : W - Wq], 1, dst=ok[r0:r1, Wq:])
        e = min(r1, H - Hq)  # rows below e have no mirror (the middle row of an odd height)
        if self.sym_y and e > r0:
            cv2.flip(ok[r0:e], 0, dst=ok[H - e: H - r0])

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

    def mirror_rows(self, r0: int, r1: int) -> slice | None:
        """The rows that rows ``r0:r1`` of :attr:`quarter` mirror to along y (None: none)."""
        H, Hq = self.shape[0], self.quarter[0]
        e = min(r1, H - Hq)
        return slice(H - e, H - r0) if self.sym_y and e > r0 else None

    def unfold(self, mx: NDArray[np.float32], my: NDArray[np.float32], r0: int = 0,
               r1: int | None = None) -> None:
        """Fill the mirrored parts of full-plane maps from rows ``r0:r1`` of their computed
        part (default: all of it), in place.

        A sample mirrored through the principal point along x has source
        ``x' = 2 c_x - x`` and the same y (and likewise along y).
        """
        import cv2

        W = self.shape[1]
        Hq, Wq = self.quarter
        r1 = Hq if r1 is None else r1
        if self.sym_x and W > Wq:
            r = W - Wq
            cv2.flip(mx[r0:r1, :r], 1, dst=mx[r0:r1, Wq:])
            v = mx[r0:r1, Wq:]
            cv2.addWeighted(v, -1.0, v, 0.0, 2.0 * float(self.cx), dst=v)
            cv2.flip(my[r0:r1, :r], 1, dst=my[r0:r1, Wq:])
        dst = self.mirror_rows(r0, r1)
        if dst is not None:
            e = dst.stop - dst.start + r0
            cv2.flip(mx[r0:e], 0, dst=mx[dst])
            cv2.flip(my[r0:e], 0, dst=my[dst])
            v = my[dst]
            cv2.addWeighted(v, -1.0, v, 0.0, 2.0 * float(self.cy), dst=v)


class GridSchedule:
    """The remap grids of every frame of a clip, for a λ track.

    With λ varying over time (the same in every direction), grids are made at a
    few λ *nodes* only: each node holds the maps of every plane and their
    derivatives in λ, and a frame's map is the cubic Hermite interpolant of the two
    nodes around its λ — four multiply-adds per sample, no geometry. The nodes are
    chosen so that this stays within ``tolerance_px`` of the exact map at every
    sample, by a bound over all radii (not a sample of pixels): the maps are radial,
    ``source = c + d · M̃_λ(q)``, so the distance at a sample is at most
    ``√q · max(fx, fy) · |ΔM̃(q)|``, checked on a fine grid of q and at several λ in
    each node interval. The interpolation error falls as the fourth power of the node
    spacing (a λ 0 → 1 sweep at 120° needs about four nodes with corners framing).

    Parameters
    ----------
    track : LambdaTrack or LambdaField
        λ over time (a field is held for the whole clip).
    transform_for : callable
        ``transform_for(field) -> ViewTransform``: the transformation of one
        frame for a λ field (everything else fixed).
    layouts : sequence of PlaneLayout
        The planes to build grids for (luma first, then chroma ...).
    tolerance_px : float
        Largest distance, in each plane's pixels, between an interpolated grid and
        the exact map.
    max_nodes_cached : int
        Node maps kept in memory at once (least recently used are dropped; a node
        holds four float32 arrays per plane).
    prefetch : bool
        Compute the grids of the frame expected next on a worker thread while the
        caller uses this frame's (see :meth:`_prefetch`); the grids are the same
        either way.

    Attributes
    ----------
    grids_built : int
        Plane grids computed from the geometry: exact grids (static clips, frames at
        a key's λ, per-direction keys) and node maps (a node's maps and their
        λ-derivatives count as one per plane), one per layout each time; a static
        4:2:0 clip counts 2 (luma and chroma).
    grids_blended : int
        Frames served with grids interpolated from two nodes.
    grids_tabulated : int
        Frames served from the per-direction table
        (:class:`~zbvideo.maps.table.DirectionTable`), key frames included.
    nodes : tuple of float
        The λ nodes (empty unless ``mode`` is ``"blend"``).
    mode : str
        ``"static"``, ``"blend"`` (a global λ over time), ``"table"`` (λ per direction
        over time; no lens or a radial one) or ``"exact"`` (a grid per frame: per-direction
        λ over time with a lens with tangential terms or a radial profile).
    prepare : callable or None
        ``prepare(grids) -> object``, applied to each new grid set (on the worker
        thread for frames computed ahead), e.g. the warper's conversion to
        fixed-point maps; :meth:`frame_at` returns its result. Must be pure and
        thread-safe; may be set at any time (grids made before are prepared on
        demand).

    Raises
    ------
    GeometryError, InvalidArgumentError
        If some key's λ is not valid for the camera (checked up front).
    """

    def __init__(
        self,
        track: LambdaTrack | LambdaField,
        transform_for: Callable[[LambdaField], ViewTransform],
        layouts: Sequence[PlaneLayout] = (FULL,),
        tolerance_px: float = TOLERANCE_PX,
        max_nodes_cached: int = 3,
        prefetch: bool = True,
    ) -> None:
        self.track = track if isinstance(track, LambdaTrack) else LambdaTrack.constant(track)
        self._transform_for = transform_for
        self._tfs: OrderedDict[LambdaField, ViewTransform] = OrderedDict()
        self.layouts = tuple(layouts)
        if not (tolerance_px > 0 and math.isfinite(tolerance_px)):
            raise ConfigError(f"grid tolerance {tolerance_px!r} must be a positive number of px")
        self.tolerance_px = float(tolerance_px)
        self._grids_built = 0
        self.grids_blended = 0
        self.grids_tabulated = 0  # frames served by the per-direction table (mode "table")
        self._table: Any = None  # the DirectionTable, made with the first frame that needs it
        self._max_nodes = max(2, int(max_nodes_cached))
        self._exact: OrderedDict[LambdaField, tuple[RemapGrid, ...]] = OrderedDict()
        self._node_maps: OrderedDict[int, _NodeMaps] = OrderedDict()
        self._last: tuple[LambdaField, tuple[RemapGrid, ...], Any] | None = None
        self.prepare: Callable[[tuple[RemapGrid, ...]], Any] | None = None
        self._lattices: tuple[_Lattice, ...] = ()
        self._tables: list[NDArray[np.float32]] = []
        self._exact_intervals: frozenset[int] = frozenset()
        self._key_values: frozenset[float] = frozenset()
        self._nodes: tuple[float, ...] = ()
        self._k2_nodes: tuple[float, ...] = ()
        self._k2_slopes: tuple[float, ...] = ()
        self._k2_const: float | None = None
        self._k2_exact: frozenset[int] = frozenset()
        self._setup: Future[None] | None = None
        self._k2_at: dict[float, float] = {}  # the set-up's (frames use _k2_uncached)
        self._zoom_at: dict[float, float] = {}
        self._eq1 = False  # Equation 1 without a lens (set by the set-up)
        self._tf_lock = threading.Lock()
        self.mode = "static"
        self.prefetch = bool(prefetch)
        self._prev_t: Fraction | float | None = None
        self._pending: tuple[LambdaField, Future[Any]] | None = None
        self._pool: ThreadPoolExecutor | None = None
        # Validate every key against the camera before any frame is made.
        for row in self.track.values:
            self.transform_for(self._field(row))
        self._tf0 = self.transform_for(self._field(self.track.values[0]))
        if self.track.is_static:
            self.mode = "static"
        elif self.track.is_direction_independent and self._radial():
            self.mode = "blend"
            self._key_values = frozenset(self.track.key_values)
            if self.prefetch:  # overlaps the first (key) frame's exact grids
                self._setup = self._worker().submit(self._setup_blend)
            else:
                self._setup_blend()
        elif self._radial():
            # λ per direction over time: each sample's source stays on its ray, at a distance
            # read from one table over ρ and λ (zbvideo.maps.table), for every frame
            # (no lens, or a radial one).
            self.mode = "table"
        else:
            self.mode = "exact"

    @classmethod
    def for_correction(
        cls,
        correction: Any,
        track: LambdaTrack | None,
        width: int,
        height: int,
        pixel_aspect: float = 1.0,
        layouts: Sequence[PlaneLayout] = (FULL,),
        tolerance_px: float = TOLERANCE_PX,
    ) -> GridSchedule:
        """Schedule for a :class:`~zbvideo.settings.Correction` and an input size.

        ``track`` None holds the correction's own λ field for the whole clip.
        """
        def transform_for(field: LambdaField) -> ViewTransform:
            return replace(correction, lam=field).transform(width, height, pixel_aspect)

        return cls(correction.lam if track is None else track, transform_for, layouts,
                   tolerance_px)

    @property
    def grids_built(self) -> int:
        """Plane grids computed so far (see the class's attributes); waits for the worker."""
        if self._pending is not None:
            self._pending[1].exception()  # the count includes work done ahead
        return self._grids_built

    # -- helpers ---------------------------------------------------------------------------
    def transform_for(self, field: LambdaField) -> ViewTransform:
        """The transformation at a λ field (memoized: fit framing costs a search each)."""
        with self._tf_lock:  # the worker thread uses the cache too
            tf = self._tfs.get(field)
        if tf is None:
            tf = self._transform_for(field)
            with self._tf_lock:
                self._tfs[field] = tf
                while len(self._tfs) > 512:
                    self._tfs.popitem(last=False)
        return tf

    def _radial(self) -> bool:
        """True when a constant λ gives a radial map (no lens, or a radially symmetric one)."""
        tf = self.transform_for(self._field(self.track.values[0]))
        lens = getattr(tf, "lens", None)
        if getattr(tf, "profile", None) is not None:
            return False  # a radial profile replaces λ (not expected with keyframes)
        return lens is None or bool(getattr(lens, "is_radial", False))

    def _field(self, row: NDArray[np.float64]) -> LambdaField:
        if not self.track.directions:
            return LambdaField.constant(float(row[0]))
        return LambdaField(self.track.directions, tuple(float(x) for x in row))

    def _exact_grids(self, field: LambdaField) -> tuple[RemapGrid, ...]:
        hit = self._exact.get(field)
        if hit is not None:
            self._exact.move_to_end(field)
            return hit
        tf = self.transform_for(field)
        grids = tuple(build_grid(tf, layout) for layout in self.layouts)
        self._grids_built += len(self.layouts)
        self._exact[field] = grids
        while len(self._exact) > self._max_nodes:
            self._exact.popitem(last=False)
        return grids

    # -- the 1-D profiles ------------------------------------------------------------------
    def _k2(self, lam: float) -> float:
        """``k_λ² = (zoom/R)²`` of the transformation at a constant λ (memoized)."""
        hit = self._k2_at.get(lam)
        if hit is None:
            self._fill_k2([lam])
            hit = self._k2_at[lam]
        return hit

    def _fill_k2(self, lams: Sequence[float]) -> None:
        """Memoize the zoom and ``k_λ²`` at several λ: without a lens one vectorized search of
        the framing for all (:meth:`ViewTransform.zoom_at`, bit for bit each λ's own zoom),
        else each λ's transformation."""
        todo = [float(v) for v in dict.fromkeys(lams) if float(v) not in self._k2_at]
        if not todo:
            return
        if self._eq1:
            zooms = self._tf0.zoom_at(todo).tolist()
        else:
            zooms = [self.transform_for(LambdaField.constant(v)).zoom for v in todo]
        R = self._tf0.R
        for v, z in zip(todo, zooms, strict=True):
            self._zoom_at[v] = z
            self._k2_at[v] = float((z / R) ** 2)

    def _k2_uncached(self, lam: float) -> float:
        """``k_λ²`` of one frame's λ (not memoized)."""
        z = (self._tf0.zoom_at([lam])[0] if self._eq1
             else self.transform_for(LambdaField.constant(lam)).zoom)
        return float((z / self._tf0.R) ** 2)

    def _k2_slope(self, lam: float) -> float:
        """``d(k_λ²)/dλ``: a second-order difference with step :data:`_LAMBDA_STEP`, one-sided
        at the ends of [0, 1] (memoized; exactly 0 where k² does not change)."""
        hit = self._k2_slopes_at.get(lam)
        if hit is not None:
            return hit
        e = _LAMBDA_STEP
        self._fill_k2([lam + j * e for j in (-2, -1, 0, 1, 2) if 0.0 <= lam + j * e <= 1.0])
        if lam - e < 0.0:
            d = -3.0 * self._k2(lam) + 4.0 * self._k2(lam + e) - self._k2(lam + 2 * e)
        elif lam + e > 1.0:
            d = 3.0 * self._k2(lam) - 4.0 * self._k2(lam - e) + self._k2(lam - 2 * e)
        else:
            d = self._k2(lam + e) - self._k2(lam - e)
        hit = d / (2 * e)
        self._k2_slopes_at[lam] = hit
        return hit

    def _profiles(self, lams: Sequence[float], q: NDArray[np.float64],
                  start: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Exact ``M̃_λ(q) = M_λ(k_λ² q)`` at several λ, shape ``(len(lams), q.size)`` (float64;
        NaN where the ray is at or past 90°).

        Without a lens, one vectorized solve of Equation 1 for all λ (the arithmetic of
        :func:`~zbvideo.geometry.grid.radial_function`, which a radial lens uses, one λ at
        a time); ``start``, a guess of the profiles (shape ``(len(lams), q.size)``), lets
        :func:`_eq1_radius` refine it instead.
        """
        if not self._eq1:
            return np.stack([_static.radial_function(self.transform_for(LambdaField.constant(v)))(
                self._k2(v) * q) for v in lams])
        self._fill_k2(lams)
        tf = self._tf0  # Equation 1 and its inverse depend on the camera only (and on λ)
        lam = np.asarray(lams, dtype=np.float64)[:, None]
        k = np.array([self._zoom_at[v] / tf.R for v in lams])[:, None]
        k2 = np.array([self._k2(v) for v in lams])[:, None]
        drho0 = tf._drho0(lam)
        rho = np.sqrt(k2 * q[None, :])
        if start is None:
            r = tf.plane_radius(rho, lam)
        else:
            r = _eq1_radius(rho, lam, tf.R, start * np.sqrt(q)[None, :])
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(rho > 0, k * r / rho, k / drho0)

    def _lambda_slope(self, lam: float, q: NDArray[np.float64], m: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
        """Exact ``∂M̃_λ/∂λ`` (Equation 1, no lens) from the profile ``m = M̃_λ(q)``; see
        :func:`_eq1_lambda_slope` (``dk/dλ`` from :meth:`_k2_slope`)."""
        k = math.sqrt(self._k2(lam))
        return _eq1_lambda_slope(m, q, lam, self._tf0.R, self._k2_slope(lam) / (2.0 * k))

    def _fill(self, lams: Sequence[float], n: int, mid: bool = False,
              start: Callable[[float], NDArray[np.float64]] | None = None) -> None:
        """Compute the profiles at several λ on a q grid in one batch (see :meth:`_on_grid`);
        ``start(λ)``, a close guess of a profile, is refined rather than solved afresh."""
        todo = [lam for lam in dict.fromkeys(lams) if (lam, n, False, mid) not in self._grid_cache]
        if not todo:
            return
        q = self._grid_q(n, mid)
        guess = None if start is None or not self._eq1 else np.stack([start(v) for v in todo])
        for lam, m in zip(todo, self._profiles(todo, q, guess), strict=True):
            self._grid_cache[(lam, n, False, mid)] = m

    def _grid_q(self, n: int, mid: bool) -> NDArray[np.float64]:
        """The points (or midpoints) of the uniform q grid of ``n`` intervals on ``[0, q_hi]``."""
        q = np.linspace(0.0, self._q_hi, n + 1)
        return (q[:-1] + q[1:]) / 2.0 if mid else q

    def _on_grid(self, lam: float, n: int, slope: bool = False, mid: bool = False
                 ) -> NDArray[np.float64]:
        """``M̃_λ`` (or ``∂M̃/∂λ``) at the points (or the midpoints) of the uniform q grid of
        ``n`` intervals on ``[0, q_hi]`` (memoized).

        The derivative is exact without a lens (:func:`_eq1_lambda_slope`); with a radial
        lens a second-order difference with step :data:`_LAMBDA_STEP`, one-sided at the
        ends of [0, 1].
        """
        key = (lam, n, slope, mid)
        hit = self._grid_cache.get(key)
        if hit is not None:
            return hit
        if slope and self._eq1:
            hit = self._lambda_slope(lam, self._grid_q(n, mid), self._on_grid(lam, n, False, mid))
        elif slope:
            e = _LAMBDA_STEP

            def f(x: float) -> NDArray[np.float64]:
                return self._on_grid(x, n, False, mid)

            if lam - e < 0.0:
                hit = (-3.0 * f(lam) + 4.0 * f(lam + e) - f(lam + 2 * e)) / (2 * e)
            elif lam + e > 1.0:
                hit = (3.0 * f(lam) - 4.0 * f(lam - e) + f(lam - 2 * e)) / (2 * e)
            else:
                hit = (f(lam + e) - f(lam - e)) / (2 * e)
        else:
            self._fill([lam], n, mid)
            return self._grid_cache[key]
        self._grid_cache[key] = hit
        return hit

    @property
    def nodes(self) -> tuple[float, ...]:
        """The λ nodes (empty unless ``mode`` is ``"blend"``)."""
        self._ready()
        return self._nodes

    def _ready(self) -> None:
        """Wait for the node set-up running on the worker thread (re-raising its error)."""
        if self._setup is not None:
            self._setup.result()

    def blend_error(self, a: float, b: float) -> float:
        """Bound (px) on the distance between the node interpolant on ``[a, b]`` and the
        exact map (see :meth:`_blend_error`)."""
        self._ready()
        return self._blend_error(a, b)

    def _blend_error(self, a: float, b: float) -> float:
        """Bound (px) on the distance between the node interpolant on ``[a, b]`` and the
        exact map, at seven λ inside the interval.

        The maps are radial, ``source = c + d · M̃(q)`` with ``q = (dx/fx)² + (dy/fy)²``
        fixed per output sample and ``|d| ≤ √q · max(fx, fy)``, so the error at every
        sample is at most ``√q · max(fx, fy) · |ΔM̃(q)|``, evaluated on a fine 1-D grid
        of q up to the output's corners, where the sample can show something at that λ
        (``ρ ≤ 1``; masks otherwise ignored: an upper bound). Infinite when a sample
        that shows something there has no finite map at a node.
        """
        n = _PROFILE_SAMPLES - 1
        self._fill([a, b], n)
        ma, mb = self._on_grid(a, n), self._on_grid(b, n)
        da, db = self._on_grid(a, n, True), self._on_grid(b, n, True)

        def interpolant(lam: float) -> NDArray[np.float64]:
            w0, w1, v0, v1 = _hermite_weights((lam - a) / (b - a), b - a)
            return w0 * ma + w1 * mb + v0 * da + v1 * db

        # The exact profiles at the check points, refined from the interpolant (close).
        self._fill([a + s * (b - a) for s in _CHECK_AT], n, start=interpolant)
        worst = 0.0
        for s in _CHECK_AT:
            lam = a + s * (b - a)
            me = self._on_grid(lam, n)
            shows = self._q * self._k2(lam) <= _RHO_LIMIT
            w0, w1, v0, v1 = _hermite_weights(s, b - a)
            with np.errstate(invalid="ignore"):
                d = self._weight * np.abs(w0 * ma + w1 * mb + v0 * da + v1 * db - me)
            d = d[shows]
            if d.size:
                if not np.isfinite(d).all():
                    return math.inf
                worst = max(worst, float(d.max()))
        return worst

    def _setup_blend(self) -> None:
        """Choose the λ nodes, the q grid of the node tables and the planes' lattices."""
        tf = self._tf0
        cam = tf.camera
        q_max = 0.0  # over the samples of every plane (chroma may sit past the luma rim)
        for lay in self.layouts:
            W, H = lay.plane_size(tf.width, tf.height)
            p, q = tf.canvas_coords([lay.offset_x, lay.sub_x * (W - 1) + lay.offset_x],
                                    [lay.offset_y, lay.sub_y * (H - 1) + lay.offset_y])
            q_max = max(q_max, float(np.max(((p - cam.cx) / cam.fx) ** 2)
                                     + np.max(((q - cam.cy) / cam.fy) ** 2)))
        lo, hi = self.track.value_range
        self._eq1 = tf.lens is None and tf.profile is None
        # Samples beyond ρ = 1 at every λ of the clip never show anything: the node tables
        # stop a little past the largest q that shows something at some λ (NaN beyond).
        self._fill_k2(np.linspace(lo, hi, 65).tolist())
        k2_min = min(self._k2(float(v)) for v in np.linspace(lo, hi, 65))
        q_hi = max(min(q_max, _Q_MARGIN / k2_min), 1e-300)
        self._q_hi = q_hi
        self._q = np.linspace(0.0, q_hi, _PROFILE_SAMPLES)
        f_max = max(cam.fx, cam.fy)
        self._weight = np.sqrt(self._q) * f_max
        self._grid_cache: dict[tuple[float, int, bool, bool], NDArray[np.float64]] = {}
        self._k2_slopes_at: dict[float, float] = {}
        target = _NODE_TARGET * self.tolerance_px
        base = sorted(set(self.track.key_values) | {lo, hi})
        nodes = [base[0]]
        exact: set[int] = set()
        stack = list(itertools.pairwise(base))[::-1]
        while stack:
            a, b = stack.pop()
            err = self._blend_error(a, b) if b - a > 1e-9 else 0.0
            if err <= target or b - a <= _MIN_SPACING:
                if err > target:
                    exact.add(len(nodes) - 1)  # cannot be interpolated: exact grids here
                nodes.append(b)
                continue
            # The error grows as the fourth power of the node spacing: split into as many
            # equal parts as that predicts (each is checked in turn).
            n = 2 if not math.isfinite(err) else max(2, math.ceil(1.1 * (err / target) ** 0.25))
            cuts = [a + (b - a) * j / n for j in range(n)] + [b]
            stack.extend(list(itertools.pairwise(cuts))[::-1])
        self._nodes = tuple(nodes)
        self._exact_intervals = frozenset(exact)
        self._make_k2_table()
        self._make_tables(q_hi, f_max)
        n = self._tables[0].shape[0] - 2
        self._lattices = tuple(_Lattice(tf, lay, q_hi, n) for lay in self.layouts)
        self._masks_needed = q_hi < q_max
        self._grid_cache.clear()  # the profiles served the choice; tables are kept

    def _make_k2_table(self) -> None:
        """``k_λ²`` and its λ-derivative at the nodes, for the per-frame mask beyond ρ = 1.

        Fit and hfov framing change the zoom with λ, and an exact zoom costs a search over
        the picture's boundary. Between two nodes ``k_λ²`` is instead the cubic Hermite
        interpolant of the nodes' values and λ-derivatives (:meth:`_k2_slope`, which the
        maps' derivatives use too), checked against the exact value at the interval's
        check points (whose zooms the node choice has already found): intervals
        where the relative error exceeds :data:`_K2_REL` compute it exactly per frame. A
        k² that is the same at every node (corners framing: ``1/R²`` for every λ) is used
        as it is.
        """
        vals = [self._k2(lam) for lam in self._nodes]
        slopes = [self._k2_slope(lam) for lam in self._nodes]
        self._k2_nodes = tuple(vals)
        self._k2_slopes = tuple(slopes)
        self._k2_const = vals[0] if all(v == vals[0] for v in vals) else None
        exact = set()
        if self._k2_const is None:
            for i, (a, b) in enumerate(itertools.pairwise(self._nodes)):
                for s in _CHECK_AT:
                    lam = a + s * (b - a)
                    want = self._k2(lam)
                    if abs(self._k2_blend(lam, i) - want) > _K2_REL * want:
                        exact.add(i)
                        break
        self._k2_exact = frozenset(exact)

    def _k2_blend(self, lam: float, i: int) -> float:
        """Cubic Hermite interpolant of ``k²`` in node interval ``i`` at λ."""
        a, b = self._nodes[i], self._nodes[i + 1]
        w0, w1, v0, v1 = _hermite_weights((lam - a) / (b - a), b - a)
        return (w0 * self._k2_nodes[i] + w1 * self._k2_nodes[i + 1]
                + v0 * self._k2_slopes[i] + v1 * self._k2_slopes[i + 1])

    def _k2_frame(self, lam: float, i: int) -> float:
        """``k_λ²`` of a blended frame (see :meth:`_make_k2_table`)."""
        if self._k2_const is not None:
            return self._k2_const
        if i in self._k2_exact:
            return self._k2_uncached(lam)
        return self._k2_blend(lam, i)

    def _make_tables(self, q_hi: float, f_max: float) -> None:
        """Node tables on one uniform q grid, refined (doubling) until linear interpolation
        in q is within :data:`_NODE_TABLE_PX` for the values and the derivative terms.

        A node's table is checked only up to the largest q that shows something at some
        λ of the two intervals beside it (farther out its samples are masked whenever
        it is used). Nodes whose tables cannot meet the tolerance within
        :data:`_MAX_TABLE` intervals make the intervals beside them exact.
        """
        nodes = self._nodes
        exact = set(self._exact_intervals)
        n0 = _PROFILE_SAMPLES - 1

        def between(lam: float) -> NDArray[np.float64]:
            m = self._on_grid(lam, n0)
            return (m[:-1] + m[1:]) / 2.0

        self._fill(nodes, n0, mid=True, start=between)  # the first check of every table
        need = []
        for i, lam in enumerate(nodes):
            a, b = nodes[max(i - 1, 0)], nodes[min(i + 1, len(nodes) - 1)]
            self._fill_k2(np.linspace(a, b, 9).tolist())
            q_rel = min(q_hi, _Q_MARGIN / min(self._k2(float(v)) for v in np.linspace(a, b, 9)))
            spacing = max(lam - a, b - lam)
            n = _PROFILE_SAMPLES - 1
            while n <= _MAX_TABLE and self._table_error(lam, n, q_rel, f_max,
                                                        spacing) > _NODE_TABLE_PX:
                n *= 2
            if n > _MAX_TABLE:
                exact.update(j for j in (i - 1, i) if 0 <= j < len(nodes) - 1)
                n = _PROFILE_SAMPLES - 1
            need.append(n)
        n = max(need)
        self._tables = []
        for lam in nodes:
            m, d = self._on_grid(lam, n), self._on_grid(lam, n, True)
            t = np.full((n + 2, 4), np.nan, dtype=np.float64)
            t[: n + 1, 0], t[: n + 1, 2] = m, d
            t[:n, 1], t[:n, 3] = np.diff(m), np.diff(d)
            t[n, 1] = t[n, 3] = 0.0
            self._tables.append(t.astype(np.float32))
        self._exact_intervals = frozenset(exact)

    def _table_error(self, lam: float, n: int, q_rel: float, f_max: float,
                     spacing: float) -> float:
        """Largest error (px) of linear interpolation in a node's table of ``n`` intervals,
        up to ``q = q_rel``."""
        stop = min(n, math.ceil(q_rel / self._q_hi * n))
        m, d = self._on_grid(lam, n)[: stop + 1], self._on_grid(lam, n, True)[: stop + 1]
        mm, dm = self._on_grid(lam, n, mid=True)[:stop], self._on_grid(lam, n, True, True)[:stop]
        w = np.sqrt((np.arange(stop) + 0.5) * (self._q_hi / n)) * f_max
        em = np.abs(mm - (m[:-1] + m[1:]) / 2.0) * w
        # A derivative enters the interpolant with a weight of at most 4/27 · spacing.
        ed = np.abs(dm - (d[:-1] + d[1:]) / 2.0) * (w * 4.0 / 27.0 * spacing)
        with np.errstate(invalid="ignore"):
            e = np.maximum(em, ed)
        if np.isnan(e).any():
            return math.inf  # a ray at 90° where samples show something
        return float(e.max()) if e.size else 0.0

    def _node(self, i: int) -> _NodeMaps:
        hit = self._node_maps.get(i)
        if hit is not None:
            self._node_maps.move_to_end(i)
            return hit
        margin = 2.0 * self.tolerance_px
        maps = []
        near_edge = self._masks_needed
        for lat in self._lattices:
            gx, gy, dx, dy = lat.maps(self._tables[i])
            maps.append((gx, gy, dx, dy))
            if not near_edge:
                lox, hix, loy, hiy = _plane_bounds(self._tf0, lat.layout)
                inside = ((gx >= lox + margin) & (gx <= hix - margin)
                          & (gy >= loy + margin) & (gy <= hiy - margin))
                if lat.sym_x:  # the mirrored samples too
                    mirror = 2.0 * lat.cx - gx
                    inside &= (mirror >= lox + margin) & (mirror <= hix - margin)
                if lat.sym_y:
                    mirror = 2.0 * lat.cy - gy
                    inside &= (mirror >= loy + margin) & (mirror <= hiy - margin)
                near_edge = not bool(inside.all())
        node = _NodeMaps(tuple(maps), near_edge)
        self._grids_built += len(self.layouts)
        self._node_maps[i] = node
        while len(self._node_maps) > self._max_nodes:
            self._node_maps.popitem(last=False)
        return node

    def _interval(self, lam: float) -> int:
        """Index of the node interval holding λ."""
        return int(np.clip(np.searchsorted(self._nodes, lam, side="right") - 1, 0,
                           len(self._nodes) - 2))

    def _blended(self, lam: float, i: int) -> tuple[RemapGrid, ...]:
        import cv2

        a, b = self._nodes[i], self._nodes[i + 1]
        w0, w1, v0, v1 = _hermite_weights((lam - a) / (b - a), b - a)
        na, nb = self._node(i), self._node(i + 1)
        near_edge = na.near_edge or nb.near_edge
        # Beyond ρ = 1 (the input's corner circle) nothing shows, and there the interpolant
        # is not bounded: such samples are masked by their q (the rule of build_grid).
        q_lim = _RHO_LIMIT / self._k2_frame(lam, i)
        out = []
        for lat, ma, mb in zip(self._lattices, na.maps, nb.maps, strict=True):
            mx = np.empty(lat.shape, dtype=np.float32)
            my = np.empty(lat.shape, dtype=np.float32)
            Hq, Wq = lat.quarter
            valid = None
            beyond = lat.q_max > q_lim
            masked = near_edge or beyond
            lox, hix, loy, hiy = lat.bounds
            ok = np.empty(lat.shape, dtype=np.uint8) if masked else None
            banded_mask = masked and lat.mask_mirrors
            shown = 0
            # Row bands of the computed part, each blended, masked and mirrored while it is
            # in cache (memory-bound otherwise: about ten passes over the planes).
            rows = max(8, _BLEND_BAND // max(Wq, 1))
            for r0 in range(0, Hq, rows):
                r1 = min(Hq, r0 + rows)
                sl = slice(r0, r1)
                for c, m in ((0, mx[sl, :Wq]), (1, my[sl, :Wq])):  # values, then derivatives
                    cv2.addWeighted(ma[c][sl], w0, mb[c][sl], w1, 0.0, dst=m)
                    cv2.scaleAdd(ma[c + 2][sl], v0, m, dst=m)
                    cv2.scaleAdd(mb[c + 2][sl], v1, m, dst=m)
                if not banded_mask:
                    lat.unfold(mx, my, r0, r1)
                    continue
                # With bounds symmetric about the principal point the mask mirrors too.
                assert ok is not None
                part = ok[sl, :Wq]
                cv2.inRange(mx[sl, :Wq], lox, hix, dst=part)  # NaN fails every comparison
                cv2.bitwise_and(part, cv2.inRange(my[sl, :Wq], loy, hiy), dst=part)
                if beyond:  # on the rows and columns with some q beyond the limit
                    rq = np.flatnonzero(lat.q_rows[sl] > q_lim)
                    cq = np.flatnonzero(lat.q_cols > q_lim)
                    if rq.size and cq.size:
                        box = (slice(r0 + rq[0], r0 + rq[-1] + 1), slice(cq[0], cq[-1] + 1))
                        sub = ok[box]
                        cv2.bitwise_and(sub, cv2.inRange(lat.q[box], -1.0, q_lim), dst=sub)
                n_ok = cv2.countNonZero(part)
                shown += n_ok
                if n_ok < part.size:
                    # NaN where nothing shows: mirrored NaN stays NaN (2c - NaN), then every
                    # NaN of these rows and their mirror becomes -1.
                    bad = cv2.bitwise_not(part)
                    cv2.copyTo(lat.nan_part[sl], bad, dst=mx[sl, :Wq])
                    cv2.copyTo(lat.nan_part[sl], bad, dst=my[sl, :Wq])
                cv2.bitwise_and(part, 1, dst=part)  # 0/1 bytes (a bool array), then mirrored
                lat.unfold(mx, my, r0, r1)
                if n_ok < part.size:
                    mirror = lat.mirror_rows(r0, r1)
                    for rs in (sl,) if mirror is None else (sl, mirror):
                        cv2.patchNaNs(mx[rs], -1.0)
                        cv2.patchNaNs(my[rs], -1.0)
                lat.unfold_mask(ok, r0, r1)
            if banded_mask and shown < Hq * Wq:
                assert ok is not None
                valid = ok.view(np.bool_)
                valid.setflags(write=False)
            elif masked and not banded_mask:  # the valid source range depends on the camera
                assert ok is not None
                cv2.inRange(mx, lox, hix, dst=ok)  # NaN fails every comparison
                cv2.bitwise_and(ok, cv2.inRange(my, loy, hiy), dst=ok)
                if beyond:
                    cv2.bitwise_and(ok, cv2.inRange(lat.q, -1.0, q_lim), dst=ok)
                if cv2.countNonZero(ok) < ok.size:
                    bad = cv2.bitwise_not(ok)
                    cv2.copyTo(lat.minus_one, bad, dst=mx)  # -1 where nothing shows
                    cv2.copyTo(lat.minus_one, bad, dst=my)
                    valid = cv2.bitwise_and(ok, 1).view(np.bool_)
                    valid.setflags(write=False)
            mx.setflags(write=False)
            my.setflags(write=False)
            out.append(RemapGrid(mx, my, valid))
        return tuple(out)

    # -- the per-frame call ---------------------------------------------------------------
    def grids_at(self, t: Fraction | float) -> tuple[tuple[RemapGrid, ...], bool]:
        """The grids (one per layout) of the frame at time ``t``.

        Parameters
        ----------
        t : Fraction or float
            Seconds from the clip's first frame (``(pts - pts0) × time_base``).

        Returns
        -------
        grids : tuple of RemapGrid
            One grid per layout, read-only; never modified later (safe to hand
            to other threads).
        changed : bool
            False when these are the very grids of the previous call.
        """
        grids, _, changed = self.frame_at(t)
        return grids, changed

    def frame_at(self, t: Fraction | float) -> tuple[tuple[RemapGrid, ...], Any, bool]:
        """Like :meth:`grids_at`, with the grids also passed through :attr:`prepare`.

        Returns
        -------
        grids : tuple of RemapGrid
            As :meth:`grids_at`.
        prepared : object or None
            ``prepare(grids)`` (None when :attr:`prepare` is None). For frames
            computed ahead it was made on the worker thread too (e.g. the warper's
            fixed-point maps), otherwise here.
        changed : bool
            As :meth:`grids_at`.
        """
        if self.mode == "static":
            if self._last is None:
                field = self._field(self.track.values[0])
                grids = self._exact_grids(field)
                self._last = (field, grids, self._prepared(grids, None))
                return *self._last[1:], True
            return *self._last[1:], False
        field = self.track.field_at(t)
        ahead = self._take_prefetched(field)
        if self._last is not None and self._last[0] == field:
            result = *self._last[1:], False
        else:
            grids, prep = ahead if ahead is not None else (self._compute(field), None)
            if self.mode == "table":
                self.grids_tabulated += 1
            if self._blend_served(field):
                self.grids_blended += 1
            self._last = (field, grids, self._prepared(grids, prep))
            result = *self._last[1:], True
        self._prefetch(t)
        return result

    def _prepared(self, grids: tuple[RemapGrid, ...], prep: Any) -> Any:
        """``prepare(grids)`` unless already made (by the same ``prepare``)."""
        fn = self.prepare
        if fn is None:
            return None
        if prep is not None and prep[0] is fn:
            return prep[1]
        return fn(grids)

    def _compute_ahead(self, field: LambdaField, fn: Callable[[tuple[RemapGrid, ...]], Any] | None
                       ) -> tuple[tuple[RemapGrid, ...], tuple[Any, Any] | None]:
        """Worker thread: the grids of a λ field and, with ``fn``, ``(fn, fn(grids))``."""
        grids = self._compute(field)
        return grids, (None if fn is None else (fn, fn(grids)))

    def _blend_served(self, field: LambdaField) -> bool:
        lam = field.values[0]
        if self.mode != "blend" or lam in self._key_values:
            return False
        self._ready()
        return self._interval(lam) not in self._exact_intervals

    def _table_grids(self, field: LambdaField) -> tuple[RemapGrid, ...]:
        """A frame's grids from the per-direction table (built on first use)."""
        if self._table is None:
            from zbvideo.maps.table import DirectionTable

            self._table = DirectionTable(self._tf0, self.layouts, self.track.value_range)
        return self._table.grids(self.transform_for(field))

    def _compute(self, field: LambdaField) -> tuple[RemapGrid, ...]:
        """The grids of a λ field (blended from the nodes, or read from the per-direction
        table, where the schedule allows)."""
        if self.mode == "table":  # every frame, key frames too (each within the tolerance)
            return self._table_grids(field)
        if self._blend_served(field):
            lam = field.values[0]
            return self._blended(lam, self._interval(lam))
        return self._exact_grids(field)

    # -- computing the next frame's grids ahead --------------------------------------------
    def _prefetch(self, t: Fraction | float) -> None:
        """Start computing the grids of the frame expected next (same spacing as the last
        two frames) on a worker thread, when its λ differs from this frame's.

        The work (cv2 and numpy, which release the GIL) then overlaps the warping and
        encoding of this frame. The schedule's state is touched by one thread at a time:
        :meth:`grids_at` waits for the worker before doing anything else.
        """
        prev, self._prev_t = self._prev_t, t
        if not self.prefetch or prev is None or not t > prev or self._last is None:
            return
        nxt = self.track.field_at(t + (t - prev))
        if nxt == self._last[0]:
            return
        self._pending = (nxt, self._worker().submit(self._compute_ahead, nxt, self.prepare))

    def _worker(self) -> ThreadPoolExecutor:
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="zbvideo-grids")
        return self._pool

    def _take_prefetched(self, field: LambdaField
                         ) -> tuple[tuple[RemapGrid, ...], tuple[Any, Any] | None] | None:
        """Wait for the worker; its grids (and prepared form) if they are for ``field``
        (else None)."""
        pending, self._pending = self._pending, None
        if pending is None:
            return None
        want, future = pending
        try:
            grids = future.result()
        except Exception:  # a guess that failed: the frame's own computation reports it
            return None
        return grids if want == field else None

    def close(self) -> None:
        """Stop the worker thread (also done when the schedule is garbage-collected)."""
        if self._pending is not None:
            self._pending[1].cancel()
            self._pending = None
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary (``grids_built``: see the class's attributes)."""
        return {
            "mode": self.mode,
            "grids_built": self.grids_built,
            "grids_blended": self.grids_blended,
            "lambda_nodes": len(self.nodes),
            "grids_tabulated": self.grids_tabulated,
            "interpolation": {"blend": "cubic hermite in lambda",
                              "table": "bilinear table over rho and lambda"}.get(self.mode),
            "tolerance_px": self.tolerance_px,
        }
