"""The blended node set: grids of a global λ that changes over time, from a few λ nodes.

λ(t) the same in every direction makes every frame's map radial,
``source = c + d · M̃_λ(q)`` (:mod:`~zbvideo.maps.profiles`). :class:`NodeSet` holds the
maps of every plane at a few λ *nodes*, each with the maps' derivatives in λ, chosen so
that cubic Hermite interpolation in λ between the two nodes around a frame's λ stays
within the tolerance of the exact map at every pixel (a bound over all radii, not a
sample); a frame's map is then four multiply-adds per sample (for half of each axis
when the maps mirror about the principal point), no geometry.

* node choice: :meth:`NodeSet.setup` (the bound: :meth:`NodeSet.blend_error`);
* λ-derivative tables over q: built in the set-up from :class:`~zbvideo.maps.profiles.
  LambdaProfiles`, one gather per sample per node (:class:`~zbvideo.maps.profiles.
  NodeLattice`);
* the Hermite kernel: :func:`blend_plane` (OpenCV, in cache-sized row bands), with the
  plain numpy reference :func:`blend_plane_reference` it is tested against.
"""

from __future__ import annotations

import itertools
import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.grid import PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.lattice import PlaneLattice, sealed_grid
from zbvideo.maps.profiles import LambdaProfiles, NodeLattice, NodePlane

__all__ = ["NodeSet", "blend_plane", "blend_plane_reference", "hermite_weights"]

#: Node selection bounds the interpolation error by this fraction of the tolerance (the
#: rest is margin for the node tables' 1e-3 px and float32 rounding).
_NODE_TARGET = 0.95

#: Interpolation error allowed in a node table over q (px, values and derivative terms).
_NODE_TABLE_PX = 1e-3

#: Radii (uniform in q = (dx/fx)² + (dy/fy)²) at which interpolation errors are bounded.
_PROFILE_SAMPLES = 2049

#: Positions inside a node interval (fractions of it) at which the error is bounded.
_CHECK_AT = tuple(j / 8 for j in range(1, 8))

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

def hermite_weights(s: float, h: float) -> tuple[float, float, float, float]:
    """Cubic Hermite basis at ``s ∈ [0, 1]`` on an interval of width ``h``.

    Returns the weights of the value at the start, the value at the end, and the
    derivatives (per unit λ) at the start and the end.
    """
    s2 = s * s
    s3 = s2 * s
    h01 = -2.0 * s3 + 3.0 * s2
    return 1.0 - h01, h01, (s3 - 2.0 * s2 + s) * h, (s3 - s2) * h


@dataclass(frozen=True, eq=False)
class _NodeMaps:
    """The maps of every plane at one λ node, and their derivatives in λ.

    ``maps[j] = (gx, gy, dx, dy)``: float32 source coordinates of plane ``j``
    (NaN where the sample shows nothing at any λ of the clip) and their
    derivatives ``∂/∂λ`` in plane pixels per unit λ, each of shape
    :attr:`~zbvideo.maps.profiles.NodeLattice.quarter` (the part of the plane that is
    computed; the rest mirrors).
    """

    maps: tuple[NodePlane, ...]
    near_edge: bool  # some source lies within 2 tolerances of the picture's edge, or none


class NodeSet:
    """The blended node set of a global λ over time: node choice, tables and node maps.

    Parameters
    ----------
    tf0 : ViewTransform
        A transformation of the clip at a constant λ (no radial profile; no lens or a
        radially symmetric one).
    transform_for : callable
        ``transform_for(field) -> ViewTransform`` at a λ field (memoized by the caller).
    layouts : sequence of PlaneLayout
        The planes, in the order of the returned grids.
    value_range : tuple of float
        ``(lo, hi)``: every λ the frames ask for.
    key_values : sequence of float
        λ of the keys (always nodes).
    tolerance_px : float
        Largest distance, in each plane's pixels, between a blended grid and the exact map.
    max_nodes_cached : int
        Node maps kept in memory at once (a node holds four float32 arrays per plane).

    Attributes
    ----------
    nodes : tuple of float
        The λ nodes, increasing (set by :meth:`setup`).
    exact_intervals : frozenset of int
        Node intervals that cannot be interpolated within the tolerance (exact grids).
    maps_built : int
        Node maps computed so far, one per plane per node.
    profiles : LambdaProfiles
        The exact profiles and λ-derivatives the node choice and tables use.
    lattices : tuple of NodeLattice
        One per layout (set by :meth:`setup`).
    k2_const : float or None
        ``k_λ²`` when it is the same at every node (else None).
    """

    def __init__(self, tf0: ViewTransform, transform_for: Callable[[LambdaField], ViewTransform],
                 layouts: Sequence[PlaneLayout], value_range: tuple[float, float],
                 key_values: Sequence[float], tolerance_px: float,
                 max_nodes_cached: int = 3) -> None:
        self.tf0 = tf0
        self.layouts = tuple(layouts)
        self.value_range = value_range
        self.key_values = tuple(key_values)
        self.tolerance_px = tolerance_px
        self.profiles = LambdaProfiles(tf0, transform_for)
        self.nodes: tuple[float, ...] = ()
        self.exact_intervals: frozenset[int] = frozenset()
        self.lattices: tuple[NodeLattice, ...] = ()
        self.maps_built = 0
        self.k2_const: float | None = None
        self._max_nodes = max(2, int(max_nodes_cached))
        self._node_maps: OrderedDict[int, _NodeMaps] = OrderedDict()
        self._tables: list[NDArray[np.float32]] = []
        self._k2_nodes: tuple[float, ...] = ()
        self._k2_slopes: tuple[float, ...] = ()
        self._k2_exact: frozenset[int] = frozenset()
        self._masks_needed = False
        self._q = np.zeros(0)  # the q samples of the error bound (set by setup)
        self._weight = np.zeros(0)  # √q · max(fx, fy) at those samples

    def served(self, lam: float) -> bool:
        """True when a frame at λ is blended (its node interval can be interpolated)."""
        return self.interval(lam) not in self.exact_intervals

    def setup(self) -> None:
        """Choose the λ nodes, the q grid of the node tables and the planes' lattices."""
        tf = self.tf0
        cam = tf.camera
        planes = tuple(PlaneLattice(tf, lay) for lay in self.layouts)
        q_max = 0.0  # over the samples of every plane (chroma may sit past the luma rim)
        for pl in planes:
            q_max = max(q_max, float(np.max((pl.dx / cam.fx) ** 2)
                                     + np.max((pl.dy / cam.fy) ** 2)))
        lo, hi = self.value_range
        # Samples beyond ρ = 1 at every λ of the clip never show anything: the node tables
        # stop a little past the largest q that shows something at some λ (NaN beyond).
        self.profiles.fill_k2(np.linspace(lo, hi, 65).tolist())
        k2_min = min(self.profiles.k2(float(v)) for v in np.linspace(lo, hi, 65))
        q_hi = max(min(q_max, _Q_MARGIN / k2_min), 1e-300)
        self.profiles.q_hi = q_hi
        self._q = np.linspace(0.0, q_hi, _PROFILE_SAMPLES)
        f_max = max(cam.fx, cam.fy)
        self._weight = np.sqrt(self._q) * f_max
        target = _NODE_TARGET * self.tolerance_px
        base = sorted(set(self.key_values) | {lo, hi})
        nodes = [base[0]]
        exact: set[int] = set()
        stack = list(itertools.pairwise(base))[::-1]
        while stack:
            a, b = stack.pop()
            err = self.blend_error(a, b) if b - a > 1e-9 else 0.0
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
        self.nodes = tuple(nodes)
        self.exact_intervals = frozenset(exact)
        self._make_k2_table()
        self._make_tables(q_hi, f_max)
        n = self._tables[0].shape[0] - 2
        self.lattices = tuple(NodeLattice(pl, q_hi, n) for pl in planes)
        self._masks_needed = q_hi < q_max
        self.profiles.clear()  # the profiles served the choice; tables are kept

    def blend_error(self, a: float, b: float) -> float:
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
        self.profiles.fill([a, b], n)
        ma, mb = self.profiles.on_grid(a, n), self.profiles.on_grid(b, n)
        da, db = self.profiles.on_grid(a, n, True), self.profiles.on_grid(b, n, True)

        def interpolant(lam: float) -> NDArray[np.float64]:
            w0, w1, v0, v1 = hermite_weights((lam - a) / (b - a), b - a)
            return w0 * ma + w1 * mb + v0 * da + v1 * db

        # The exact profiles at the check points, refined from the interpolant (close).
        self.profiles.fill([a + s * (b - a) for s in _CHECK_AT], n, start=interpolant)
        worst = 0.0
        for s in _CHECK_AT:
            lam = a + s * (b - a)
            me = self.profiles.on_grid(lam, n)
            shows = self._q * self.profiles.k2(lam) <= _RHO_LIMIT
            w0, w1, v0, v1 = hermite_weights(s, b - a)
            with np.errstate(invalid="ignore"):
                d = self._weight * np.abs(w0 * ma + w1 * mb + v0 * da + v1 * db - me)
            d = d[shows]
            if d.size:
                if not np.isfinite(d).all():
                    return math.inf
                worst = max(worst, float(d.max()))
        return worst

    def _make_k2_table(self) -> None:
        """``k_λ²`` and its λ-derivative at the nodes, for the per-frame mask beyond ρ = 1.

        Fit and hfov framing change the zoom with λ, and an exact zoom costs a search over
        the picture's boundary. Between two nodes ``k_λ²`` is instead the cubic Hermite
        interpolant of the nodes' values and λ-derivatives
        (:meth:`~zbvideo.maps.profiles.LambdaProfiles.k2_slope`, which the maps'
        derivatives use too), checked against the exact value at the interval's
        check points (whose zooms the node choice has already found): intervals
        where the relative error exceeds :data:`_K2_REL` compute it exactly per frame. A
        k² that is the same at every node (corners framing: ``1/R²`` for every λ) is used
        as it is.
        """
        vals = [self.profiles.k2(lam) for lam in self.nodes]
        slopes = [self.profiles.k2_slope(lam) for lam in self.nodes]
        self._k2_nodes = tuple(vals)
        self._k2_slopes = tuple(slopes)
        self.k2_const = vals[0] if all(v == vals[0] for v in vals) else None
        exact = set()
        if self.k2_const is None:
            for i, (a, b) in enumerate(itertools.pairwise(self.nodes)):
                for s in _CHECK_AT:
                    lam = a + s * (b - a)
                    want = self.profiles.k2(lam)
                    if abs(self.k2_blend(lam, i) - want) > _K2_REL * want:
                        exact.add(i)
                        break
        self._k2_exact = frozenset(exact)

    def k2_blend(self, lam: float, i: int) -> float:
        """Cubic Hermite interpolant of ``k²`` in node interval ``i`` at λ."""
        a, b = self.nodes[i], self.nodes[i + 1]
        w0, w1, v0, v1 = hermite_weights((lam - a) / (b - a), b - a)
        return (w0 * self._k2_nodes[i] + w1 * self._k2_nodes[i + 1]
                + v0 * self._k2_slopes[i] + v1 * self._k2_slopes[i + 1])

    def k2_frame(self, lam: float, i: int) -> float:
        """``k_λ²`` of a blended frame (see :meth:`_make_k2_table`)."""
        if self.k2_const is not None:
            return self.k2_const
        if i in self._k2_exact:
            return self.profiles.k2_uncached(lam)
        return self.k2_blend(lam, i)

    def _make_tables(self, q_hi: float, f_max: float) -> None:
        """Node tables on one uniform q grid, refined (doubling) until linear interpolation
        in q is within :data:`_NODE_TABLE_PX` for the values and the derivative terms.

        A node's table is checked only up to the largest q that shows something at some
        λ of the two intervals beside it (farther out its samples are masked whenever
        it is used). Nodes whose tables cannot meet the tolerance within
        :data:`_MAX_TABLE` intervals make the intervals beside them exact.
        """
        nodes = self.nodes
        exact = set(self.exact_intervals)
        n0 = _PROFILE_SAMPLES - 1

        def between(lam: float) -> NDArray[np.float64]:
            m = self.profiles.on_grid(lam, n0)
            return (m[:-1] + m[1:]) / 2.0

        # The first check of every table.
        self.profiles.fill(nodes, n0, mid=True, start=between)
        need = []
        for i, lam in enumerate(nodes):
            a, b = nodes[max(i - 1, 0)], nodes[min(i + 1, len(nodes) - 1)]
            self.profiles.fill_k2(np.linspace(a, b, 9).tolist())
            k2_min = min(self.profiles.k2(float(v)) for v in np.linspace(a, b, 9))
            q_rel = min(q_hi, _Q_MARGIN / k2_min)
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
            m, d = self.profiles.on_grid(lam, n), self.profiles.on_grid(lam, n, True)
            t = np.full((n + 2, 4), np.nan, dtype=np.float64)
            t[: n + 1, 0], t[: n + 1, 2] = m, d
            t[:n, 1], t[:n, 3] = np.diff(m), np.diff(d)
            t[n, 1] = t[n, 3] = 0.0
            self._tables.append(t.astype(np.float32))
        self.exact_intervals = frozenset(exact)

    def _table_error(self, lam: float, n: int, q_rel: float, f_max: float,
                     spacing: float) -> float:
        """Largest error (px) of linear interpolation in a node's table of ``n`` intervals,
        up to ``q = q_rel``."""
        stop = min(n, math.ceil(q_rel / self.profiles.q_hi * n))
        pr = self.profiles
        m, d = pr.on_grid(lam, n)[: stop + 1], pr.on_grid(lam, n, True)[: stop + 1]
        mm, dm = pr.on_grid(lam, n, mid=True)[:stop], pr.on_grid(lam, n, True, True)[:stop]
        w = np.sqrt((np.arange(stop) + 0.5) * (self.profiles.q_hi / n)) * f_max
        em = np.abs(mm - (m[:-1] + m[1:]) / 2.0) * w
        # A derivative enters the interpolant with a weight of at most 4/27 · spacing.
        ed = np.abs(dm - (d[:-1] + d[1:]) / 2.0) * (w * 4.0 / 27.0 * spacing)
        with np.errstate(invalid="ignore"):
            e = np.maximum(em, ed)
        if np.isnan(e).any():
            return math.inf  # a ray at 90° where samples show something
        return float(e.max()) if e.size else 0.0

    def node(self, i: int) -> _NodeMaps:
        """The maps of every plane at node ``i`` (memoized, least recently used dropped)."""
        hit = self._node_maps.get(i)
        if hit is not None:
            self._node_maps.move_to_end(i)
            return hit
        margin = 2.0 * self.tolerance_px
        maps = []
        near_edge = self._masks_needed
        for lat in self.lattices:
            gx, gy, dx, dy = lat.maps(self._tables[i])
            maps.append((gx, gy, dx, dy))
            if not near_edge:
                near_edge = not lat.inside(maps[-1], margin)
        node = _NodeMaps(tuple(maps), near_edge)
        self.maps_built += len(self.layouts)
        self._node_maps[i] = node
        while len(self._node_maps) > self._max_nodes:
            self._node_maps.popitem(last=False)
        return node

    def interval(self, lam: float) -> int:
        """Index of the node interval holding λ."""
        return int(np.clip(np.searchsorted(self.nodes, lam, side="right") - 1, 0,
                           len(self.nodes) - 2))

    def blended(self, lam: float) -> tuple[RemapGrid, ...]:
        """The grids of every plane at a λ of the node range, blended by :func:`blend_plane`
        from the two nodes around it (exact grids are the caller's: see :meth:`served`)."""
        i = self.interval(lam)
        a, b = self.nodes[i], self.nodes[i + 1]
        weights = hermite_weights((lam - a) / (b - a), b - a)
        na, nb = self.node(i), self.node(i + 1)
        near_edge = na.near_edge or nb.near_edge
        # Beyond ρ = 1 (the input's corner circle) nothing shows, and there the interpolant
        # is not bounded: such samples are masked by their q (the rule of build_grid).
        q_lim = _RHO_LIMIT / self.k2_frame(lam, i)
        return tuple(blend_plane(lat, ma, mb, weights, near_edge, q_lim)
                     for lat, ma, mb in zip(self.lattices, na.maps, nb.maps, strict=True))


# -- the per-frame Hermite kernel ----------------------------------------------------------
def blend_plane(lat: NodeLattice, ma: NodePlane, mb: NodePlane,
                weights: tuple[float, float, float, float], near_edge: bool,
                q_lim: float) -> RemapGrid:
    """One plane's grid at a λ between two nodes: the cubic Hermite interpolant (OpenCV).

    Parameters
    ----------
    lat : NodeLattice
        The plane's lattice.
    ma, mb : tuple of numpy.ndarray of float32
        The plane's node maps ``(gx, gy, dx, dy)`` at the interval's start and end, shape
        ``lat.quarter``.
    weights : tuple of float
        :func:`hermite_weights` of the frame's λ in the interval.
    near_edge : bool
        Some node source lies near the picture's edge: mask by the valid source range.
    q_lim : float
        Samples with ``q > q_lim`` lie beyond ρ = 1 at the frame's λ and are masked.

    Returns
    -------
    RemapGrid
        float32 maps of shape ``lat.shape``: ``w0·a + w1·b + v0·a' + v1·b'``, mirrored
        where the plane mirrors, -1 and ``valid`` False where nothing shows. Matches
        :func:`blend_plane_reference` to float32 rounding.

    Notes
    -----
    Row bands of the computed part are blended, masked and mirrored while they are in
    cache (memory-bound otherwise: about ten passes over the planes).
    """
    import cv2

    w0, w1, v0, v1 = weights
    plane = lat.plane
    mx = np.empty(lat.shape, dtype=np.float32)
    my = np.empty(lat.shape, dtype=np.float32)
    Hq, Wq = lat.quarter
    valid = None
    beyond = lat.q_max > q_lim
    masked = near_edge or beyond
    lox, hix, loy, hiy = plane.bounds
    ok = np.empty(lat.shape, dtype=np.uint8) if masked else None
    banded_mask = masked and plane.mask_mirrors
    shown = 0
    rows = max(8, _BLEND_BAND // max(Wq, 1))
    for r0 in range(0, Hq, rows):
        r1 = min(Hq, r0 + rows)
        sl = slice(r0, r1)
        for c, m in ((0, mx[sl, :Wq]), (1, my[sl, :Wq])):  # values, then derivatives
            cv2.addWeighted(ma[c][sl], w0, mb[c][sl], w1, 0.0, dst=m)
            cv2.scaleAdd(ma[c + 2][sl], v0, m, dst=m)
            cv2.scaleAdd(mb[c + 2][sl], v1, m, dst=m)
        if not banded_mask:
            plane.unfold(mx, my, r0, r1)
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
        plane.unfold(mx, my, r0, r1)
        if n_ok < part.size:
            mirror = plane.mirror_rows(r0, r1)
            for rs in (sl,) if mirror is None else (sl, mirror):
                cv2.patchNaNs(mx[rs], -1.0)
                cv2.patchNaNs(my[rs], -1.0)
        plane.unfold_mask(ok, r0, r1)
    if banded_mask and shown < Hq * Wq:
        assert ok is not None
        valid = ok.view(np.bool_)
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
    return sealed_grid(mx, my, valid)


def blend_plane_reference(lat: NodeLattice, ma: NodePlane, mb: NodePlane,
                          weights: tuple[float, float, float, float], near_edge: bool,
                          q_lim: float) -> RemapGrid:
    """Plain numpy form of :func:`blend_plane` (same parameters and result), for tests.

    The whole computed part at once: ``w0·a + w1·b + v0·a' + v1·b'`` in float32, mirrored
    through the principal point (``x' = 2 c_x - x`` along a mirrored x, likewise y), then
    masked where the source lies outside :attr:`PlaneLattice.bounds` (when ``near_edge``)
    or the sample's q exceeds ``q_lim``.
    """
    plane = lat.plane
    H, W = lat.shape
    Hq, Wq = lat.quarter
    f32 = np.float32
    w0, w1, v0, v1 = (f32(w) for w in weights)
    part = []
    for c in (0, 1):
        part.append(w0 * ma[c] + w1 * mb[c] + v0 * ma[c + 2] + v1 * mb[c + 2])
    mx = np.empty((H, W), dtype=np.float32)
    my = np.empty((H, W), dtype=np.float32)
    mx[:Hq, :Wq], my[:Hq, :Wq] = part
    cx, cy = f32(plane.cx), f32(plane.cy)
    if Wq < W:  # column W-1-i mirrors column i
        mx[:Hq, Wq:] = f32(2.0) * cx - mx[:Hq, : W - Wq][:, ::-1]
        my[:Hq, Wq:] = my[:Hq, : W - Wq][:, ::-1]
    if Hq < H:  # row H-1-j mirrors row j
        mx[Hq:] = mx[: H - Hq][::-1]
        my[Hq:] = f32(2.0) * cy - my[: H - Hq][::-1]
    lox, hix, loy, hiy = plane.bounds
    with np.errstate(invalid="ignore"):
        shows = np.isfinite(mx) & np.isfinite(my)
        if near_edge or lat.q_max > q_lim:
            shows &= (mx >= f32(lox)) & (mx <= f32(hix)) & (my >= f32(loy)) & (my <= f32(hiy))
    if lat.q_max > q_lim:
        q = np.empty((H, W), dtype=np.float32)
        Hm, Wm = lat.q.shape
        q[:Hm, :Wm] = lat.q
        if Wm < W:
            q[:Hm, Wm:] = q[:Hm, : W - Wm][:, ::-1]
        if Hm < H:
            q[Hm:] = q[: H - Hm][::-1]
        shows &= q <= f32(q_lim)
    valid = None
    if not shows.all():
        mx[~shows] = -1.0
        my[~shows] = -1.0
        valid = shows
    return sealed_grid(mx, my, valid)
