"""Benchmark: one composite lens + Zorin–Barr remap against two passes (undistort, then correct).

Run: ``.venv/bin/python benchmarks/composite_bench.py [--size 1920x1080] [--repeat 20]``.

Both paths use the same total geometry (the GoPro HERO9 Wide profile of
tests/fixtures/lenses, λ = 0.5, corner framing) and the same kernel
(bilinear, OpenCV fixed-point maps, as the video pipeline applies them). The
two-pass path first undistorts to the λ = 1 perspective picture with
``cv2.fisheye`` maps, then applies the pinhole correction of that picture.
Prints grid build times, per-frame remap times and the sharpness (mean squared
Sobel gradient) of both results on a synthetic test pattern.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.io.calibration import load_calibration
from zbvideo.maps.static import build_grid
from zbvideo.settings import parse_size
from zbvideo.warp import Interp, remap_plane, to_fixed

PROFILE = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "lenses" / \
    "GoPro_HERO9_Black_Wide_16by9.json"


def best_of(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--lambda", dest="lam", type=float, default=0.5)
    a = ap.parse_args()
    w, h = parse_size(a.size)
    lens = load_calibration(PROFILE).lens_for(w, h)
    lam = LambdaField.constant(a.lam)

    t0 = time.perf_counter()
    tf = ViewTransform(lens.camera(), lam, lens=lens)
    one_grid = to_fixed(build_grid(tf))
    t_one_build = time.perf_counter() - t0

    t0 = time.perf_counter()
    s = tf.R / math.tan(tf.theta_max)
    k = np.array([[lens.fx, 0, lens.cx], [0, lens.fy, lens.cy], [0, 0, 1.0]])
    kn = np.array([[lens.fx * s, 0, lens.cx], [0, lens.fy * s, lens.cy], [0, 0, 1.0]])
    m1, m2 = cv2.fisheye.initUndistortRectifyMap(k, np.array(lens.coeffs), np.eye(3), kn,
                                                 (w, h), cv2.CV_16SC2)
    tf2 = ViewTransform(Camera(w, h, kn[0, 0], kn[1, 1], kn[0, 2], kn[1, 2]), lam)
    two_grid = to_fixed(build_grid(tf2))
    t_two_build = time.perf_counter() - t0

    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    frame = (127 + 100 * np.sin(xx * 0.7) * np.sin(yy * 0.45)).astype(np.uint8)
    frame = cv2.merge([frame, frame[::-1].copy(), frame[:, ::-1].copy()])

    def one() -> np.ndarray:
        return remap_plane(frame, one_grid, Interp.LINEAR)

    def two() -> np.ndarray:
        # As cv2.fisheye.undistortImage: empty pixels black (BORDER_CONSTANT).
        persp = cv2.remap(frame, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        return remap_plane(persp, two_grid, Interp.LINEAR)

    t_one = best_of(one, a.repeat)
    t_two = best_of(two, a.repeat)
    r1, r2 = one(), two()
    ok = (r1.max(axis=2) > 0) & (r2.max(axis=2) > 0)

    def sharp(img: np.ndarray) -> float:
        g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float64)
        gx, gy = cv2.Sobel(g, cv2.CV_64F, 1, 0), cv2.Sobel(g, cv2.CV_64F, 0, 1)
        return float((gx**2 + gy**2)[ok].mean())

    print(f"{w}x{h} RGB, lambda {a.lam}, {cv2.getNumThreads()} OpenCV threads")
    print(f"grid build: composite {t_one_build * 1e3:7.1f} ms   "
          f"two-pass {t_two_build * 1e3:7.1f} ms")
    print(f"per frame:  composite {t_one * 1e3:7.2f} ms   two-pass {t_two * 1e3:7.2f} ms   "
          f"(x{t_two / t_one:.2f})")
    print(f"sharpness (mean |grad|^2): composite {sharp(r1):.0f}   two-pass {sharp(r2):.0f}")


if __name__ == "__main__":
    main()
