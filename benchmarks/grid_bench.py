"""Grid build and remap timings of the geometry core (issue 2's benchmark; not a test).

Prints, for 1920×1080 and 3840×2160 at a 120° horizontal field of view:

- the time to build the full-resolution remap grid with a constant λ (1-D table
  path) and with a per-angle λ (exact per-pixel path), plus the 4:2:0 chroma grid;
- the time to remap one frame for each interpolation, for an 8-bit luma plane and
  an interleaved 8-bit RGB frame, with float32 and fixed-point maps.

Each figure is the median of repeated runs, with the spread as half the
interquartile range and the fastest run. Run::

    .venv/bin/python benchmarks/grid_bench.py [--repeats N] [--threads N] [--sizes 1080p,4k]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import cv2
import numpy as np

from zbvideo.geometry.camera import Camera
from zbvideo.geometry.grid import PlaneLayout
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp, remap_plane, to_fixed

SIZES = {"1080p": (1920, 1080), "4k": (3840, 2160)}


def timed(fn: Callable[[], object], repeats: int,
          warmup: bool = True) -> tuple[float, float, float]:
    """Median, half-IQR and minimum of ``repeats`` runs of ``fn`` (seconds)."""
    if warmup:
        fn()
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    q25, med, q75 = np.percentile(t, [25, 50, 75])
    return float(med), float(q75 - q25) / 2.0, float(min(t))


def row(name: str, stats: tuple[float, float, float]) -> str:
    med, spread, best = stats
    return f"  {name:<52} {1e3 * med:9.2f} ms ± {1e3 * spread:7.2f}   (min {1e3 * best:8.2f})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="runs per figure (default 7)")
    ap.add_argument("--threads", type=int, help="OpenCV threads (default: OpenCV's choice)")
    ap.add_argument("--sizes", default="1080p,4k", help="comma list of 1080p, 4k")
    ap.add_argument("--hfov", type=float, default=120.0)
    args = ap.parse_args(argv)
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    print(f"grid_bench: hfov {args.hfov:g}°, {args.repeats} repeats, "
          f"{cv2.getNumThreads()} OpenCV thread(s), numpy single-threaded grid build")
    rng = np.random.default_rng(1)
    for key in args.sizes.split(","):
        w, h = SIZES[key.strip()]
        cam = Camera.from_hfov(w, h, args.hfov)
        const = ViewTransform(cam, LambdaField.constant(0.3))
        angle = ViewTransform(cam, LambdaField.parse("0:0,90:0.5,180:1"))
        print(f"\n{w}x{h}: grid build")
        chroma = PlaneLayout.chroma(2, 2, "left")
        print(row("constant λ 0.3 (1-D table), luma",
                  timed(lambda tf=const: build_grid(tf), args.repeats)))
        print(row("constant λ 0.3, 4:2:0 chroma (left siting)",
                  timed(lambda tf=const, lay=chroma: build_grid(tf, lay), args.repeats)))
        # The per-pixel path takes seconds at 4K: fewer runs, no warm-up.
        n = max(1, min(args.repeats, 3))
        print(row(f"per-angle λ 0:0,90:0.5,180:1 (exact), luma [{n} runs]",
                  timed(lambda tf=angle: build_grid(tf), n, warmup=False)))
        g = build_grid(const)
        fixed = to_fixed(g)
        fixed_nn = to_fixed(g, nearest=True)
        print(row("to_fixed (float32 → fixed-point maps)",
                  timed(lambda gr=g: to_fixed(gr), args.repeats)))
        luma = rng.integers(0, 256, (h, w), dtype=np.uint8)
        rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        print(f"{w}x{h}: remap per frame (uint8)")
        for interp in Interp:
            fx = fixed_nn if interp is Interp.NEAREST else fixed
            for label, plane in (("luma", luma), ("RGB", rgb)):
                out = np.empty(plane.shape, np.uint8)
                for prec, grid in (("float32", g), ("fixed", fx)):
                    stats = timed(lambda p=plane, gr=grid, o=out, i=interp:
                                  remap_plane(p, gr, i, out=o), args.repeats)
                    print(row(f"{interp.value:<8} {label:<5} {prec} maps", stats))
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
