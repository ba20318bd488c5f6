"""Recall, precision and time of the plan's object detectors on the evaluation set.

Usage::

    python benchmarks/detect_eval.py [--count N] [--seed S]

The set (``tests/detect_evalset.py``): N stereographic pictures (λ = 0, 640×360) of
130° perspective scenes with two real faces each, 3–15 % of the width, anywhere up to
the margins; the 150° three-sphere scene (stereographic and perspective); and the
hand-marked real pictures of ``tests/fixtures/eval``. A detection matches a true box of
its kind at IoU ≥ 0.3 (one to one). ms/pic: wall clock per picture; cpu ms: CPU time
per picture, all threads (OpenCV's cascades run on every core).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import detect_evalset as E


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=60, help="synthetic face pictures")
    ap.add_argument("--seed", type=int, default=20)
    args = ap.parse_args(argv)
    sets = {
        f"faces 130° stereographic ({args.count} pictures)":
            (E.face_pictures(args.count, args.seed), ("face",)),
        "spheres 150° (stereographic, perspective)":
            ([E.sphere_scene(), E.sphere_scene(stereographic=False)], ("blob",)),
        "real, hand-marked": (E.real_pictures(), ("face", "blob", "person")),
    }
    print(f"{'set':45s} {'detector':8s} {'recall':>7s} {'precision':>9s} "
          f"{'tp':>4s} {'fp':>4s} {'fn':>4s} {'ms/pic':>7s} {'cpu ms':>7s}")
    for name, (pics, kinds) in sets.items():
        for kind in kinds:
            s = E.evaluate(pics, kind)
            print(f"{name:45s} {kind:8s} {s.recall:7.3f} {s.precision:9.3f} "
                  f"{s.tp:4d} {s.fp:4d} {s.fn:4d} {s.ms:7.1f} {s.cpu_ms:7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
