"""Speed against error of the remap stage (``zbvideo bench``).

Every configuration is one interpolation kernel × one map precision × one grid
strategy, applied to the same correction (a 16:9 picture, 120° horizontal field
of view, λ = 0.5, corner framing):

- **strategies** — the grid sources the product uses:
  ``exact``: :func:`~zbvideo.maps.static.build_grid`, every pixel's own position
  (constant λ: the 1-D table in ρ², within 1e-5 px of the exact map), as for a static λ;
  ``blend``: the blended node set of :class:`~zbvideo.maps.schedule.GridSchedule`
  (:class:`~zbvideo.maps.blend.NodeSet`) for a global λ sweeping the two
  ``blend_keys`` (0.4 → 0.6), at λ = 0.5 between its nodes (cubic Hermite in λ);
  ``table``: the :class:`~zbvideo.maps.table.DirectionTable` of a λ per direction
  (0°: 0.4, 180°: 0.6, the schedule's mode for a λ per direction over time);
- **precisions**: float32 maps, or OpenCV's fixed-point maps (1/32 px);
- **kernels**: nearest, linear, cubic, lanczos.

Measured per configuration:

- throughput of ``cv2.remap`` on an 8-bit luma plane: output Mpx/s (median of
  repeated runs; spread = half the interquartile range), frames per second at
  1920×1080 and 3840×2160 (scaled from Mpx/s, or timed at those sizes with
  ``fps_sizes``);
- the per-frame cost of the grid (``build s``): building it (``exact``), or blending
  it from the cached node maps / reading it from the table, the one-off set-up of
  the node set or the table left out;
- geometric error of the map: the position each output pixel samples at (the
  float32 values, or the decoded fixed-point ones) against the exact float64
  map of :meth:`~zbvideo.geometry.transform.ViewTransform.source_coords` for the
  λ field the strategy serves; max and RMS distance in input pixels;
- PSNR of the output: a band-limited analytic pattern (:func:`pattern`) is
  rasterised at the input's pixel centres and remapped; the reference is the
  pattern evaluated in float64 at the exact source position of every output
  pixel (the ideal resampler). Pixels whose source lies within 4 px of the
  frame's edge are left out (kernels see replicated border pixels there).
  Rounding the output to 8 bits limits PSNR to about 59 dB.

Per 4:2:0 frame (:func:`frame_costs`, ``frame_sizes``: 1920×1080 and 3840×2160 by
default), for each kernel and map precision, on the exact static grids of the same
correction (luma and siting-aware chroma):

- ``warp``: CPU milliseconds (user + system of the process, ``time.process_time``) of
  :meth:`~zbvideo.io.frames.FrameWarper.warp` on a yuv420p frame, what the pipeline's
  remap stage runs (plane views, the three remaps, fills); median, min and max of the
  repeats;
- ``bare``: the same three ``cv2.remap`` calls on contiguous copies of the planes (the
  floor of the kernel itself: what the warper adds is the difference);
- ``copy``: copying the three planes (the memory-traffic floor of any resampler);
- the kernel's error at the ``size`` of the run (max and RMS px of the map, PSNR),
  from the ``exact`` rows, beside its cost.

The CLI (:mod:`zbvideo.cli.bench`) only parses arguments and prints.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import StrEnum
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.grid import FULL, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.blend import NodeSet
from zbvideo.maps.schedule import TOLERANCE_PX
from zbvideo.maps.static import build_grid
from zbvideo.maps.table import DirectionTable
from zbvideo.warp import FixedGrid, Interp, remap_plane, to_fixed

__all__ = [
    "BenchReport",
    "BenchResult",
    "BenchSetup",
    "FrameCost",
    "Precision",
    "Strategy",
    "bench_transform",
    "effective_map",
    "exact_map",
    "frame_costs",
    "map_error",
    "pattern",
    "plot_report",
    "psnr",
    "render_pattern",
    "require_matplotlib",
    "run_bench",
    "strategy_grid",
    "with_precision",
]

F64 = NDArray[np.float64]

#: Frame sizes the fps columns refer to.
HD = (1920, 1080)
UHD = (3840, 2160)
#: Output pixels whose source is nearer the input's edge than this are left out of PSNR.
PSNR_MARGIN_PX = 4.0


class Strategy(StrEnum):
    """How the remap grid is obtained (the grid sources of :mod:`zbvideo.maps`)."""

    EXACT = "exact"
    BLEND = "blend"
    TABLE = "table"


class Precision(StrEnum):
    """Map representation handed to ``cv2.remap``."""

    FLOAT32 = "float32"
    FIXED = "fixed"


@dataclass(frozen=True)
class BenchSetup:
    """What to benchmark.

    Parameters
    ----------
    size : tuple of int
        ``(width, height)`` of the frame the maps, errors and Mpx/s are measured on.
    hfov : float
        Horizontal field of view of the input, degrees.
    lam : float
        λ of the correction (constant).
    blend_keys : tuple of float
        The λ range of the ``blend`` node set (two keys around ``lam``) and of the
        ``table``, whose field is λ = ``blend_keys[0]`` at 0° and ``blend_keys[1]`` at 180°.
    repeats : int
        Timed runs per configuration (after one warm-up run).
    fps_sizes : bool
        Time the remap at 1920×1080 and 3840×2160 for the fps columns (otherwise
        they are scaled from the Mpx/s measured at ``size``).
    threads : int, optional
        OpenCV worker threads during the run (``cv2.setNumThreads``); None keeps
        OpenCV's default.
    interps, precisions, strategies : tuple
        The configurations to run (all by default).
    frame_sizes : tuple of (int, int)
        Sizes of the 4:2:0 frames whose CPU cost per kernel and precision is measured
        (:func:`frame_costs`); empty to skip.
    """

    size: tuple[int, int] = (1920, 1080)
    hfov: float = 120.0
    lam: float = 0.5
    blend_keys: tuple[float, float] = (0.4, 0.6)
    repeats: int = 15
    fps_sizes: bool = True
    threads: int | None = None
    interps: tuple[Interp, ...] = tuple(Interp)
    precisions: tuple[Precision, ...] = tuple(Precision)
    strategies: tuple[Strategy, ...] = tuple(Strategy)
    frame_sizes: tuple[tuple[int, int], ...] = (HD, UHD)

    def __post_init__(self) -> None:
        w, h = self.size
        if int(w) != w or int(h) != h or w < 2 or h < 2:
            raise InvalidArgumentError(f"bench size {w}x{h} must be at least 2x2 pixels")
        if not (isinstance(self.repeats, int) and self.repeats >= 1):
            raise InvalidArgumentError(f"bench repeats {self.repeats!r} must be a positive integer")
        if self.threads is not None and self.threads < 1:
            raise InvalidArgumentError(f"threads {self.threads!r} must be ≥ 1")
        a, b = self.blend_keys
        for fw, fh in self.frame_sizes:
            if int(fw) != fw or int(fh) != fh or fw < 2 or fh < 2:
                raise InvalidArgumentError(f"frame size {fw}x{fh} must be at least 2x2 pixels")
        if not (0.0 <= a < self.lam < b <= 1.0):
            raise InvalidArgumentError(
                f"blend keys {a}, {b} must bracket lambda {self.lam} inside [0, 1]"
            )

    @classmethod
    def quick(cls, **overrides: Any) -> BenchSetup:
        """A setup that runs in seconds: 960×540, 5 repeats, fps scaled from Mpx/s, no
        per-frame costs (unless ``frame_sizes`` is given)."""
        kw: dict[str, Any] = {"size": (960, 540), "repeats": 5, "fps_sizes": False,
                              "frame_sizes": ()}
        kw.update(overrides)
        return cls(**kw)

    def field(self, strategy: Strategy) -> LambdaField:
        """The λ field a strategy's grid serves: ``lam``, or the table's per-direction
        field (``blend_keys[0]`` at 0°, ``blend_keys[1]`` at 180°)."""
        if strategy is Strategy.TABLE:
            return LambdaField.from_pairs([(0.0, self.blend_keys[0]), (180.0, self.blend_keys[1])])
        return LambdaField.constant(self.lam)


@dataclass(frozen=True)
class BenchResult:
    """Figures of one configuration (see the module docstring for definitions)."""

    interp: Interp
    precision: Precision
    strategy: Strategy
    mpx_s: float
    mpx_s_spread: float
    fps_1080p: float
    fps_4k: float
    build_s: float
    max_err_px: float
    rms_err_px: float
    psnr_db: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form (infinite PSNR becomes null)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d.update(interp=str(self.interp), precision=str(self.precision),
                 strategy=str(self.strategy))
        if not math.isfinite(self.psnr_db):
            d["psnr_db"] = None
        return d


@dataclass(frozen=True)
class FrameCost:
    """CPU cost of one kernel and map precision on one 4:2:0 frame (see the module
    docstring), with the kernel's error from the run's ``exact`` rows.

    Attributes
    ----------
    width, height : int
        Frame size.
    interp : Interp
    precision : Precision
    warp_ms, warp_ms_min, warp_ms_max : float
        CPU ms of :meth:`FrameWarper.warp`: median, min and max of the repeats.
    bare_ms : float
        CPU ms of the three bare ``cv2.remap`` calls on contiguous planes (median).
    copy_ms : float
        CPU ms of copying the three planes (median): the memory floor.
    max_err_px, rms_err_px, psnr_db : float or None
        The kernel's error (``exact`` strategy, same precision) at the run's ``size``;
        None when that row was not run.
    """

    width: int
    height: int
    interp: Interp
    precision: Precision
    warp_ms: float
    warp_ms_min: float
    warp_ms_max: float
    bare_ms: float
    copy_ms: float
    max_err_px: float | None = None
    rms_err_px: float | None = None
    psnr_db: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form (infinite PSNR becomes null)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d.update(interp=str(self.interp), precision=str(self.precision))
        if self.psnr_db is not None and not math.isfinite(self.psnr_db):
            d["psnr_db"] = None
        return d


@dataclass
class BenchReport:
    """All results of one run, plus what is needed to check them.

    Attributes
    ----------
    setup : BenchSetup
        The setup that ran.
    results : list of BenchResult
        One per configuration, in interp × precision × strategy order.
    threads : int
        OpenCV threads in use during the run.
    grids, outputs : dict
        With ``keep=True``: ``(interp, precision, strategy) →`` the grid handed to
        ``cv2.remap`` (RemapGrid or FixedGrid) and the uint8 output plane, at ``setup.size``.
    """

    setup: BenchSetup
    results: list[BenchResult]
    threads: int
    grids: dict[tuple[Interp, Precision, Strategy], RemapGrid | FixedGrid] = field(
        default_factory=dict)
    outputs: dict[tuple[Interp, Precision, Strategy], NDArray[np.uint8]] = field(
        default_factory=dict)
    frame_costs: list[FrameCost] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The run as one JSON document."""
        s = self.setup
        return {
            "size": list(s.size),
            "hfov_deg": s.hfov,
            "lambda": s.lam,
            "blend_keys": list(s.blend_keys),
            "fields": {str(st): s.field(st).describe() for st in s.strategies},
            "repeats": s.repeats,
            "fps_timed_at_size": s.fps_sizes,
            "threads": self.threads,
            "results": [r.as_dict() for r in self.results],
            "frame_costs": [c.as_dict() for c in self.frame_costs],
        }

    def frame_table(self, markdown: bool = False) -> str:
        """The per-frame CPU costs (:attr:`frame_costs`) as a text or Markdown table."""
        cols = ("frame", "interp", "precision", "warp CPU ms (min-max)", "bare remap ms",
                "copy ms", "max err px", "RMS err px", "PSNR dB")
        rows = []
        for c in self.frame_costs:
            err = ("-", "-", "-") if c.max_err_px is None else (
                f"{c.max_err_px:.2e}", f"{c.rms_err_px:.2e}",
                "inf" if c.psnr_db is None or not math.isfinite(c.psnr_db)
                else f"{c.psnr_db:.2f}")
            rows.append((f"{c.width}x{c.height} 4:2:0", c.interp.value, c.precision.value,
                         f"{c.warp_ms:.2f} ({c.warp_ms_min:.2f}-{c.warp_ms_max:.2f})",
                         f"{c.bare_ms:.2f}", f"{c.copy_ms:.2f}", *err))
        if markdown:
            out = ["| " + " | ".join(cols) + " |", "|---|---|---|" + "---:|" * (len(cols) - 3)]
            out += ["| " + " | ".join(r) + " |" for r in rows]
            return "\n".join(out)
        widths = [max(len(str(x)) for x in col) for col in zip(cols, *rows, strict=True)]
        fmt = "  ".join(f"{{:<{w}}}" for w in widths)
        out = [fmt.format(*cols), "-" * (sum(widths) + 2 * (len(widths) - 1))]
        out += [fmt.format(*r) for r in rows]
        return "\n".join(out)

    def table(self) -> str:
        """The results as a fixed-width text table, one row per configuration."""
        head = (f"{'interp':<8} {'precision':<9} {'strategy':<8} {'Mpx/s':>14} "
                f"{'fps 1080p':>9} {'fps 4K':>7} {'build s':>8} {'max err px':>10} "
                f"{'RMS err px':>10} {'PSNR dB':>7}")
        lines = [head, "-" * len(head)]
        for r in self.results:
            speed = f"{r.mpx_s:.1f} ± {r.mpx_s_spread:.1f}"
            lines.append(
                f"{r.interp.value:<8} {r.precision.value:<9} {r.strategy.value:<8} {speed:>14} "
                f"{r.fps_1080p:>9.1f} {r.fps_4k:>7.1f} {r.build_s:>8.3f} {r.max_err_px:>10.2e} "
                f"{r.rms_err_px:>10.2e} {r.psnr_db:>7.2f}"
            )
        return "\n".join(lines)

    def markdown(self) -> str:
        """The results as a Markdown table."""
        lines = ["| interp | precision | strategy | Mpx/s | fps 1080p | fps 4K | build s | "
                 "max err px | RMS err px | PSNR dB |",
                 "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
        for r in self.results:
            lines.append(
                f"| {r.interp.value} | {r.precision.value} | {r.strategy.value} | "
                f"{r.mpx_s:.1f} ± {r.mpx_s_spread:.1f} | {r.fps_1080p:.1f} | {r.fps_4k:.1f} | "
                f"{r.build_s:.3f} | {r.max_err_px:.2e} | {r.rms_err_px:.2e} | {r.psnr_db:.2f} |"
            )
        return "\n".join(lines)


# -- the correction and its exact map ------------------------------------------------------

def bench_transform(size: tuple[int, int], hfov: float, lam: float) -> ViewTransform:
    """The benchmarked correction: ``size`` picture, ``hfov`` degrees, constant λ, corners."""
    cam = Camera.from_hfov(size[0], size[1], hfov)
    return ViewTransform(cam, LambdaField.constant(lam))


def exact_map(tf: ViewTransform) -> tuple[F64, F64]:
    """Exact float64 source coordinates of every output pixel, shape (H, W); NaN = nothing."""
    return tf.source_coords(np.arange(tf.width, dtype=np.float64),
                            np.arange(tf.height, dtype=np.float64))


# -- grid strategies ---------------------------------------------------------------------

def strategy_grid(tf: ViewTransform, strategy: Strategy, setup: BenchSetup
                  ) -> tuple[RemapGrid, float]:
    """The float32 grid of ``tf``'s camera and framing by one strategy, and its per-frame
    cost in seconds.

    ``exact`` builds the grid of ``tf`` (its λ: ``setup.lam``); ``blend`` sets up the
    node set of a global λ over ``setup.blend_keys`` and blends the frame at
    ``setup.lam`` (timed: the second blend, node maps cached, as for every frame
    after an interval's first); ``table`` builds the direction table over
    ``setup.blend_keys`` and reads the frame of :meth:`BenchSetup.field` (timed: the
    second read).
    """
    field = setup.field(strategy)

    def transform_for(f: LambdaField) -> ViewTransform:
        return ViewTransform(tf.camera, f, tf.framing, tf.out_size, tf.crop, tf.zoom_scale)

    if strategy is Strategy.EXACT:
        t0 = time.perf_counter()
        grid = build_grid(transform_for(field))
        return grid, time.perf_counter() - t0
    if strategy is Strategy.BLEND:
        keys = setup.blend_keys
        nodes = NodeSet(transform_for(LambdaField.constant(keys[0])), transform_for, (FULL,),
                        keys, keys, TOLERANCE_PX)
        nodes.setup()
        lam = field.values[0]
        if lam in nodes.nodes or not nodes.served(lam):
            raise InvalidArgumentError(f"lambda {lam:g} is a node of {nodes.nodes}: not blended")

        def make() -> tuple[RemapGrid, ...]:
            return nodes.blended(lam)
    else:
        table = DirectionTable(transform_for(field), (FULL,), setup.blend_keys)
        frame = transform_for(field)

        def make() -> tuple[RemapGrid, ...]:
            return table.grids(frame)
    make()  # node maps, or the table's per-plane quantities, made once
    t0 = time.perf_counter()
    (grid,) = make()
    return grid, time.perf_counter() - t0


def with_precision(grid: RemapGrid, precision: Precision,
                   interp: Interp) -> RemapGrid | FixedGrid:
    """The grid in the representation a configuration hands to ``cv2.remap``."""
    if precision is Precision.FLOAT32:
        return grid
    return to_fixed(grid, nearest=interp is Interp.NEAREST)


# -- errors -----------------------------------------------------------------------------

def effective_map(grid: RemapGrid | FixedGrid,
                  interp: Interp = Interp.LINEAR) -> tuple[F64, F64]:
    """The positions ``cv2.remap`` samples at, in input pixels (float64, shape (H, W)).

    float32 grids: their values, rounded to whole pixels for nearest-neighbour
    sampling (OpenCV rounds float positions to the nearest pixel, so both
    precisions sample the same pixels). Fixed-point grids: ``map1`` (integer
    part) plus ``map2``'s 5-bit fractions (``map2 = 32·fy + fx`` in 1/32 px);
    nearest-neighbour fixed grids hold rounded integer positions only.
    """
    if isinstance(grid, RemapGrid):
        x, y = grid.map_x.astype(np.float64), grid.map_y.astype(np.float64)
        if interp is Interp.NEAREST:
            return np.rint(x), np.rint(y)
        return x, y
    x = grid.map1[..., 0].astype(np.float64)
    y = grid.map1[..., 1].astype(np.float64)
    if grid.map2 is not None:
        tab = cv2.INTER_TAB_SIZE
        frac = grid.map2.astype(np.int64)
        x += (frac % tab) / tab
        y += (frac // tab) / tab
    return x, y


def map_error(x: F64, y: F64, u: F64, v: F64,
              valid: NDArray[np.bool_] | None = None) -> tuple[float, float]:
    """Max and RMS distance (px) between sampled positions ``(x, y)`` and exact ``(u, v)``.

    Only samples where the exact map is finite (and ``valid``, when given) count.
    """
    ok = np.isfinite(u) & np.isfinite(v)
    if valid is not None:
        ok &= valid
    if not ok.any():
        return 0.0, 0.0
    d = np.hypot(x[ok] - u[ok], y[ok] - v[ok])
    return float(d.max()), float(np.sqrt(np.mean(d * d)))


# -- PSNR -------------------------------------------------------------------------------

#: Components of :func:`pattern`: (amplitude, fx, fy cycles/px, phase rad). The highest
#: spatial frequency is |(0.19, -0.05)| = 0.196 cycles/px, below the 0.5 Nyquist limit.
_PATTERN = ((0.20, 0.031, 0.017, 0.0), (0.15, -0.073, 0.110, 1.0), (0.10, 0.190, -0.050, 2.0))


def pattern(x: F64, y: F64) -> F64:
    """A band-limited analytic test pattern, values in [0.05, 0.95].

    ``0.5 + Σ a·cos(2π(fx·x + fy·y) + φ)`` over three components (:data:`_PATTERN`),
    with ``x, y`` in input pixels (float64, any matching shapes).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    out = np.full(np.broadcast(x, y).shape, 0.5)
    for a, fx, fy, ph in _PATTERN:
        out += a * np.cos(2.0 * np.pi * (fx * x + fy * y) + ph)
    return out


def render_pattern(width: int, height: int) -> NDArray[np.uint8]:
    """:func:`pattern` at the pixel centres of a ``width × height`` plane, as uint8."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.clip(np.rint(255.0 * pattern(xx, yy)), 0, 255).astype(np.uint8)


def psnr_mask(u: F64, v: F64, width: int, height: int,
              margin: float = PSNR_MARGIN_PX) -> NDArray[np.bool_]:
    """Output pixels whose exact source lies at least ``margin`` px inside the input."""
    with np.errstate(invalid="ignore"):
        return ((u >= margin - 0.5) & (u <= width - 0.5 - margin)
                & (v >= margin - 0.5) & (v <= height - 0.5 - margin))


def psnr(out: NDArray, ref: F64, mask: NDArray[np.bool_], peak: float = 255.0) -> float:
    """``10 log10(peak² / MSE)`` of ``out`` against ``ref`` over ``mask`` (inf if equal)."""
    d = out.astype(np.float64)[mask] - ref[mask]
    mse = float(np.mean(d * d)) if d.size else 0.0
    return math.inf if mse == 0.0 else 10.0 * math.log10(peak * peak / mse)


# -- timing -----------------------------------------------------------------------------

def _time_remap(plane: NDArray[np.uint8], grid: RemapGrid | FixedGrid, interp: Interp,
                repeats: int) -> tuple[float, float, float]:
    """25th percentile, median and 75th percentile of the seconds one remap takes.

    One warm-up run comes first; ``repeats`` runs are timed.
    """
    out = np.empty(grid.shape, plane.dtype)
    remap_plane(plane, grid, interp, out=out)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        remap_plane(plane, grid, interp, out=out)
        times.append(time.perf_counter() - t0)
    q25, med, q75 = np.percentile(times, [25, 50, 75])
    return float(q25), float(med), float(q75)


def run_bench(setup: BenchSetup | None = None,
              progress: Callable[[str], None] | None = None,
              keep: bool = False) -> BenchReport:
    """Run every configuration of ``setup``.

    Parameters
    ----------
    setup : BenchSetup, optional
        What to run (default: the full setup at 1920×1080).
    progress : callable, optional
        Called with a short line before each stage (e.g. to print on stderr).
    keep : bool
        Keep the grids and output planes in the report (for checking).

    Returns
    -------
    BenchReport
    """
    setup = setup or BenchSetup()
    say = progress or (lambda _msg: None)
    old_threads = cv2.getNumThreads()
    if setup.threads is not None:
        cv2.setNumThreads(setup.threads)
    try:
        return _run(setup, say, keep)
    finally:
        cv2.setNumThreads(old_threads)


def _run(setup: BenchSetup, say: Callable[[str], None], keep: bool) -> BenchReport:
    w, h = setup.size
    tf = bench_transform(setup.size, setup.hfov, setup.lam)
    src = render_pattern(w, h)
    report = BenchReport(setup, [], cv2.getNumThreads())

    grids: dict[Strategy, tuple[RemapGrid, float]] = {}
    # The exact float64 map of each served field, its PSNR mask and reference.
    refs: dict[LambdaField, tuple[F64, F64, NDArray[np.bool_], F64]] = {}
    for strategy in setup.strategies:
        say(f"grid by strategy {strategy.value}")
        grids[strategy] = strategy_grid(tf, strategy, setup)
        field = setup.field(strategy)
        if field not in refs:
            say(f"exact float64 map at {w}x{h} for lambda {field.describe()}")
            u, v = exact_map(ViewTransform(tf.camera, field))
            with np.errstate(invalid="ignore"):
                refs[field] = (u, v, psnr_mask(u, v, w, h), 255.0 * pattern(u, v))

    # Grids at the fps sizes, when timed there.
    fps_grids: dict[tuple[tuple[int, int], Strategy], RemapGrid] = {}
    if setup.fps_sizes:
        for size in (HD, UHD):
            big = bench_transform(size, setup.hfov, setup.lam)
            for strategy in setup.strategies:
                say(f"grid by strategy {strategy.value} at {size[0]}x{size[1]}")
                fps_grids[size, strategy] = strategy_grid(big, strategy, setup)[0]
    planes = {size: render_pattern(*size) for size in (HD, UHD)} if setup.fps_sizes else {}

    for interp in setup.interps:
        for precision in setup.precisions:
            for strategy in setup.strategies:
                grid32, build_s = grids[strategy]
                u, v, mask, ref = refs[setup.field(strategy)]
                g = with_precision(grid32, precision, interp)
                say(f"{interp.value} {precision.value} {strategy.value}")
                q25, med, q75 = _time_remap(src, g, interp, setup.repeats)
                mpx = w * h / 1e6
                mpx_s = mpx / med
                # Half the interquartile range of the per-run Mpx/s (1/t is monotone).
                spread_mpx = (mpx / q25 - mpx / q75) / 2.0
                if setup.fps_sizes:
                    fps = []
                    for size in (HD, UHD):
                        gs = with_precision(fps_grids[size, strategy], precision, interp)
                        fps.append(1.0 / _time_remap(planes[size], gs, interp,
                                                     setup.repeats)[1])
                    fps_hd, fps_uhd = fps
                else:
                    fps_hd = mpx_s * 1e6 / (HD[0] * HD[1])
                    fps_uhd = mpx_s * 1e6 / (UHD[0] * UHD[1])
                x, y = effective_map(g, interp)
                max_err, rms_err = map_error(x, y, u, v, g.valid)
                out = remap_plane(src, g, interp, fill=0)
                ok = mask if g.valid is None else (mask & g.valid)
                report.results.append(BenchResult(
                    interp, precision, strategy, mpx_s, spread_mpx, fps_hd, fps_uhd,
                    build_s, max_err, rms_err, psnr(out, ref, ok)))
                if keep:
                    report.grids[interp, precision, strategy] = g
                    report.outputs[interp, precision, strategy] = out
    errors = {(r.interp, r.precision): r for r in report.results
              if r.strategy is Strategy.EXACT}
    for c in frame_costs(setup, say):
        r = errors.get((c.interp, c.precision))
        report.frame_costs.append(c if r is None else replace(
            c, max_err_px=r.max_err_px, rms_err_px=r.rms_err_px, psnr_db=r.psnr_db))
    return report


# -- per-frame costs -------------------------------------------------------------------

def _cpu_ms(fn: Callable[[], object], repeats: int) -> list[float]:
    """CPU milliseconds of each of ``repeats`` calls of ``fn`` (after one warm-up call)."""
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        out.append((time.process_time() - t0) * 1e3)
    return out


def frame_costs(setup: BenchSetup, say: Callable[[str], None] | None = None) -> list[FrameCost]:
    """CPU cost per 4:2:0 frame of each kernel and precision of ``setup`` (see the module
    docstring), at each of ``setup.frame_sizes``; errors are not filled in here."""
    say = say or (lambda _msg: None)
    costs: list[FrameCost] = []
    for w, h in setup.frame_sizes:
        say(f"4:2:0 frame costs at {w}x{h}")
        costs += _frame_costs_at(setup, int(w), int(h))
    return costs


def _frame_costs_at(setup: BenchSetup, w: int, h: int) -> list[FrameCost]:
    """:func:`frame_costs` at one size."""
    import av

    from zbvideo.io.frames import FrameWarper, PreparedGrids, frame_format, plane_view

    fmt = frame_format("yuv420p")
    tf = bench_transform((w, h), setup.hfov, setup.lam)
    layouts = FrameWarper.plane_layouts(fmt, "left")
    grids = {key: build_grid(tf, lay) for key, lay in layouts.items()}
    src = av.VideoFrame(w, h, fmt.name)
    luma = render_pattern(w, h)
    for spec in fmt.planes:
        view = plane_view(src, spec, w, h)
        view[...] = luma[::spec.sub_y, ::spec.sub_x][:view.shape[0], :view.shape[1]]
    dst = av.VideoFrame(tf.width, tf.height, fmt.name)
    planes = [np.ascontiguousarray(plane_view(src, p, w, h)) for p in fmt.planes]
    copies = [np.empty_like(p) for p in planes]

    def copy() -> None:
        for a, b in zip(planes, copies, strict=True):
            np.copyto(b, a)

    def bare(prepared: PreparedGrids) -> None:
        for plane, job in zip(planes, prepared.jobs, strict=True):
            cv2.remap(plane, job.maps.map1, job.maps.map2, job.maps.flag,
                      borderMode=cv2.BORDER_REPLICATE)

    copy_ms = float(np.median(_cpu_ms(copy, setup.repeats)))
    costs = []
    for interp in setup.interps:
        for precision in setup.precisions:
            warper = FrameWarper(fmt, (w, h), (tf.width, tf.height), interp, "left",
                                 float_maps=precision is Precision.FLOAT32)
            prepared = warper.prepare_grids(grids)
            warper.set_grids(prepared)
            ts = _cpu_ms(partial(warper.warp, src, dst), setup.repeats)
            bare_ms = float(np.median(_cpu_ms(partial(bare, prepared), setup.repeats)))
            costs.append(FrameCost(w, h, interp, precision, float(np.median(ts)),
                                   float(min(ts)), float(max(ts)), bare_ms, copy_ms))
    return costs


# -- plot -------------------------------------------------------------------------------

def require_matplotlib() -> None:
    """Raise a clear error unless matplotlib can be imported (needed for plots only)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InvalidArgumentError(
            "--plot needs matplotlib, which is not installed: pip install 'zbvideo[plot]' "
            "(or leave out --plot)"
        ) from None


def plot_report(report: BenchReport, path: str | Path) -> None:
    """Write speed against error as a PNG: RMS map error and PSNR against Mpx/s.

    Colour names the interpolation, marker the grid strategy; filled markers are
    float32 maps, hollow ones fixed-point maps.
    """
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    colours = {Interp.NEAREST: "tab:red", Interp.LINEAR: "tab:blue",
               Interp.CUBIC: "tab:green", Interp.LANCZOS: "tab:purple"}
    markers = {Strategy.EXACT: "o", Strategy.BLEND: "^", Strategy.TABLE: "s"}
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_err, ax_psnr = fig.subplots(1, 2)
    for r in report.results:
        c = colours[r.interp]
        face = c if r.precision is Precision.FLOAT32 else "none"
        kw = {"marker": markers[r.strategy], "edgecolors": c, "facecolors": face, "s": 48}
        ax_err.scatter([r.mpx_s], [max(r.rms_err_px, 1e-9)], **kw)
        if math.isfinite(r.psnr_db):
            ax_psnr.scatter([r.mpx_s], [r.psnr_db], **kw)
    ax_err.set_yscale("log")
    ax_err.set_xscale("log")
    ax_psnr.set_xscale("log")
    ax_err.set_xlabel("throughput, Mpx/s (log)")
    ax_psnr.set_xlabel("throughput, Mpx/s (log)")
    ax_err.set_ylabel("RMS geometric error of the map, px (log)")
    ax_psnr.set_ylabel("PSNR against exact-coordinate reference, dB")
    s = report.setup
    fig.suptitle(f"zbvideo bench: {s.size[0]}x{s.size[1]}, hfov {s.hfov:g}°, "
                 f"λ {s.lam:g}, {report.threads} OpenCV thread(s)")
    # Legend: colours = interpolation, markers = strategy, fill = precision.
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, marker="o", linestyle="", label=i.value)
               for i, c in colours.items()]
    handles += [Line2D([], [], color="grey", marker=m, linestyle="", label=st.value)
                for st, m in markers.items()]
    handles += [Line2D([], [], color="grey", marker="o", linestyle="", label="float32"),
                Line2D([], [], color="grey", marker="o", markerfacecolor="none",
                       linestyle="", label="fixed-point")]
    ax_psnr.legend(handles=handles, fontsize="small", loc="best")
    fig.savefig(str(path), format="png", dpi=110)

