"""Grids that follow λ over time: :class:`GridSchedule`, the :class:`~zbvideo.maps.base.GridSource`
of a correction job.

:class:`GridSchedule` gives the remap grids for each frame time, modelling only what
the job needs, and picks the mode once:

* ``static`` — λ constant over time: one grid for the whole clip
  (:func:`~zbvideo.maps.static.build_grid`);
* ``blend`` — λ(t) the same in every direction: the blended node set of
  :mod:`~zbvideo.maps.blend` (cubic Hermite interpolation in λ between a few nodes,
  within :data:`TOLERANCE_PX` of the exact map at every pixel). Frames whose λ equals
  a key's λ get that λ's exact grid (so a key frame is bit-identical to the static
  correction);
* ``table`` — λ varying over time per direction (no lens, or a radial one): every
  frame's grids from one :class:`~zbvideo.maps.table.DirectionTable`;
* ``exact`` — anything else: an exact grid per frame.

Frames with the same λ as the previous frame reuse its grids, and the next frame's
grids are computed ahead on a worker thread. How λ moves over time (the keys and
their interpolation) is :class:`~zbvideo.keyframes.LambdaTrack`'s.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import replace
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import ConfigError
from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.keyframes import LambdaTrack
from zbvideo.maps.blend import NodeSet
from zbvideo.maps.static import build_grid

if TYPE_CHECKING:
    from concurrent.futures import Future, ThreadPoolExecutor

    from zbvideo.maps.table import DirectionTable

__all__ = ["TOLERANCE_PX", "GridSchedule"]

#: Largest distance (plane pixels) allowed between a blended grid and the exact map.
TOLERANCE_PX = 0.05


class _Transforms:
    """The transformations at λ fields, memoized (fit framing costs a search each) and
    shared by the caller's and the worker's threads."""

    def __init__(self, make: Callable[[LambdaField], ViewTransform]) -> None:
        self._make = make
        self._tfs: OrderedDict[LambdaField, ViewTransform] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, field: LambdaField) -> ViewTransform:
        with self._lock:
            tf = self._tfs.get(field)
        if tf is None:
            tf = self._make(field)
            with self._lock:
                self._tfs[field] = tf
                while len(self._tfs) > 512:
                    self._tfs.popitem(last=False)
        return tf


class _Worker:
    """The schedule's worker thread (made on first use) and the guess it is computing.

    It runs the node set-up and the grids of the frame expected next; the schedule's
    state is touched by one thread at a time (:meth:`take` waits for the guess).
    """

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None
        self._pending: tuple[LambdaField, Future[Any]] | None = None

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        """Run ``fn(*args)`` on the worker thread."""
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="zbvideo-grids")
        return self._pool.submit(fn, *args)

    def guess(self, field: LambdaField, fn: Callable[..., Any], *args: Any) -> None:
        """Compute ``fn(*args)``, the grids of ``field``, ahead."""
        self._pending = (field, self.submit(fn, *args))

    def wait(self) -> None:
        """Wait for the guess being computed, if any (its errors are left to :meth:`take`)."""
        if self._pending is not None:
            self._pending[1].exception()

    def take(self, field: LambdaField) -> Any:
        """Wait for the guess; its result if it was for ``field`` (else None)."""
        pending, self._pending = self._pending, None
        if pending is None:
            return None
        want, future = pending
        try:
            result = future.result()
        except Exception:  # a guess that failed: the frame's own computation reports it
            return None
        return result if want == field else None

    def close(self) -> None:
        """Drop the guess and stop the thread."""
        if self._pending is not None:
            self._pending[1].cancel()
            self._pending = None
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None



class GridSchedule:
    """The remap grids of every frame of a clip, for a λ track.

    Picks the mode (see the module docstring), caches exact grids and the last frame's,
    counts what it builds and serves, and computes the next frame's grids ahead on a
    worker thread; the blended grids come from a :class:`~zbvideo.maps.blend.NodeSet`.
    Implements :class:`~zbvideo.maps.base.GridSource`.

    Slightly over 300 lines because its public surface (the GridSource methods, the
    counts, ``describe``) and the per-mode dispatch belong together; the work of each
    mode lives in its own module (static, blend, table).

    Parameters
    ----------
    track : LambdaTrack or LambdaField
        λ over time (a field is held for the whole clip).
    transform_for : callable
        ``transform_for(field) -> ViewTransform``: the transformation of one
        frame for a λ field (everything else fixed).
    layouts : sequence of PlaneLayout
        The planes to build grids for (luma first, then chroma ...); kept as the
        tuple attribute ``layouts``.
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
        self._transforms = _Transforms(transform_for)
        self.layouts = tuple(layouts)
        if not (tolerance_px > 0 and math.isfinite(tolerance_px)):
            raise ConfigError(f"grid tolerance {tolerance_px!r} must be a positive number of px")
        self.tolerance_px = float(tolerance_px)
        self._grids_built = 0  # exact grids; node maps are counted by the node set
        self.grids_blended = 0
        self.grids_tabulated = 0  # frames served by the per-direction table (mode "table")
        self._table: DirectionTable | None = None  # made with the first frame that needs it
        self._max_nodes = max(2, int(max_nodes_cached))
        self._exact: OrderedDict[LambdaField, tuple[RemapGrid, ...]] = OrderedDict()
        self._last: tuple[LambdaField, tuple[RemapGrid, ...] | None, Any] | None = None
        self.prepare: Callable[[tuple[RemapGrid, ...]], Any] | None = None
        self._blend: NodeSet | None = None  # the node set (mode "blend")
        self._key_values: frozenset[float] = frozenset()
        self._setup: Future[None] | None = None
        self.mode = "static"
        self.prefetch = bool(prefetch)
        self._prev_t: Fraction | float | None = None
        self._worker = _Worker()
        # Validate every key against the camera before any frame is made.
        for row in self.track.values:
            self.transform_for(self._field(row))
        self._tf0 = self.transform_for(self._field(self.track.values[0]))
        if self.track.is_static:
            self.mode = "static"
        elif self.track.is_direction_independent and self._radial():
            self.mode = "blend"
            self._key_values = frozenset(self.track.key_values)
            self._blend = NodeSet(self._tf0, self.transform_for, self.layouts,
                                  self.track.value_range, self.track.key_values,
                                  self.tolerance_px, self._max_nodes)
            if self.prefetch:  # overlaps the first (key) frame's exact grids
                self._setup = self._worker.submit(self._blend.setup)
            else:
                self._blend.setup()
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
        self._worker.wait()  # the count includes work done ahead
        nodes = 0 if self._blend is None else self._blend.maps_built
        return self._grids_built + nodes

    # -- helpers ---------------------------------------------------------------------------
    def transform_for(self, field: LambdaField) -> ViewTransform:
        """The transformation at a λ field (memoized: fit framing costs a search each)."""
        return self._transforms(field)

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

    @property
    def nodes(self) -> tuple[float, ...]:
        """The λ nodes (empty unless ``mode`` is ``"blend"``)."""
        self._ready()
        return () if self._blend is None else self._blend.nodes

    def _ready(self) -> None:
        """Wait for the node set-up running on the worker thread (re-raising its error)."""
        if self._setup is not None:
            self._setup.result()

    def blend_error(self, a: float, b: float) -> float:
        """Bound (px) on the distance between the node interpolant on ``[a, b]`` and the
        exact map (see :meth:`~zbvideo.maps.blend.NodeSet.blend_error`); mode ``"blend"``."""
        self._ready()
        if self._blend is None:
            raise ConfigError(f"no λ nodes in mode {self.mode!r}")
        return self._blend.blend_error(a, b)

    # -- the per-frame call ---------------------------------------------------------------
    def grids_at(self, t: Fraction | float) -> tuple[tuple[RemapGrid, ...] | None, bool]:
        """The grids (one per layout) of the frame at time ``t``.

        Parameters
        ----------
        t : Fraction or float
            Seconds from the clip's first frame (``(pts - pts0) × time_base``).

        Returns
        -------
        grids : tuple of RemapGrid or None
            One grid per layout, read-only; never modified later (safe to hand
            to other threads). None after :meth:`release_grids`.
        changed : bool
            False when these are the very grids of the previous call.
        """
        grids, _, changed = self.frame_at(t)
        return grids, changed

    def release_grids(self) -> bool:
        """Let go of a static schedule's float grids once :attr:`prepare` has made their
        form, for a caller that uses only that form (the pipeline's warper): the float32
        maps (8 bytes a pixel, 66 MB at 4K) are then freed when nothing else holds them.

        Afterwards :meth:`frame_at` (and :meth:`grids_at`) return None for the grids.
        Only a static schedule (one grid set for the whole clip) releases anything.

        Returns
        -------
        bool
            Whether the grids were released.
        """
        if self.mode != "static" or self._last is None or self._last[2] is None:
            return False
        self._exact.clear()
        self._last = (self._last[0], None, self._last[2])
        return True

    def frame_at(self, t: Fraction | float) -> tuple[tuple[RemapGrid, ...] | None, Any, bool]:
        """Like :meth:`grids_at`, with the grids also passed through :attr:`prepare`.

        Returns
        -------
        grids : tuple of RemapGrid or None
            As :meth:`grids_at` (None after :meth:`release_grids`).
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
        ahead = self._worker.take(field)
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
        if self._blend is None or lam in self._key_values:
            return False
        self._ready()
        return self._blend.served(lam)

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
        if self._blend is not None and self._blend_served(field):
            return self._blend.blended(field.values[0])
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
        self._worker.guess(nxt, self._compute_ahead, nxt, self.prepare)

    def close(self) -> None:
        """Stop the worker thread."""
        self._worker.close()

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary: ``mode``, the counts (see the class's attributes), the
        λ nodes, the interpolation and the tolerance."""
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

