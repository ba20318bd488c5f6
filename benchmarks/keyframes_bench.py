"""Cost of λ keyframes: a keyframed job against the same job with a static λ.

Writes a synthetic clip, then corrects it through the real pipeline (decode → warp →
encode), alternately with a constant λ and with λ keyed 0 → 1 over the clip's length
(static, keyframed, static, keyframed ...: the two see the same machine load), and
prints the median wall time of each, the spread (min–max) and the ratio of the
medians, the median CPU time of the process (all threads; less sensitive to other
load on the machine) and its ratio, with the schedule's counters. The issue's budget
is a ratio of at most 1.25.
Run from the repository root::

    .venv/bin/python benchmarks/keyframes_bench.py --size 1920x1080 --frames 120
    .venv/bin/python benchmarks/keyframes_bench.py --framing fit --repeat 5
    .venv/bin/python benchmarks/keyframes_bench.py --directions   # λ per direction

With ``--directions`` λ is keyed per direction instead (0° from 0 to 1 over the clip,
180° held at 0: the issue's ``directions = { 0 = 0.0, 180 = 1.0 }`` form) and the
static job holds the midpoint field (0° at 0.5, 180° at 0), which builds its exact
per-direction grid once.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from media import make_clip

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing
from zbvideo.jobspec import VideoOptions
from zbvideo.keyframes import Keyframes
from zbvideo.pipeline import correct_video
from zbvideo.settings import Correction


def main() -> int:
    """Run the benchmark; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1280x720", help="clip size WxH (default 1280x720)")
    ap.add_argument("--frames", type=int, default=60, help="frames (default 60)")
    ap.add_argument("--rate", type=int, default=25, help="frame rate (default 25)")
    ap.add_argument("--codec", default="libx264", help="output encoder (default libx264)")
    ap.add_argument("--encoder-preset", default="veryfast", help="encoder preset")
    ap.add_argument("--framing", default="corners", choices=[f.value for f in Framing])
    ap.add_argument("--hfov", type=float, default=120.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each job (default 3)")
    ap.add_argument("--null", action="store_true", help="decode and correct, encode nothing")
    ap.add_argument("--directions", action="store_true",
                    help="key λ per direction (0°: 0 → 1, 180°: 0) instead of one global λ")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.lower().split("x"))
    end = Fraction(a.frames - 1, a.rate)
    if a.directions:
        kf = Keyframes.parse(
            "[[key]]\ntime = 0\nlambda = 0.0\ndirections = { 0 = 0.0, 180 = 0.0 }\n"
            f"[[key]]\ntime = {float(end)!r}\nlambda = 0.0\n"
            "directions = { 0 = 1.0, 180 = 0.0 }\n", "bench")
        static = LambdaField((0.0, 180.0), (0.5, 0.0))
    else:
        kf = Keyframes.parse(f"[[key]]\ntime = 0\nlambda = 0.0\n[[key]]\n"
                             f"time = {float(end)!r}\nlambda = 1.0\n", "bench")
        static = LambdaField.constant(0.5)
    corr = Correction(camera=CameraSpec(hfov=a.hfov), framing=Framing(a.framing), lam=static)
    jobs = (("static", None), ("keyframed", kf))
    times: dict[str, list[float]] = {name: [] for name, _ in jobs}
    cpus: dict[str, list[float]] = {name: [] for name, _ in jobs}
    summaries: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as d:
        clip = Path(d) / "in.mp4"
        make_clip(clip, size=(w, h), n_frames=a.frames, rate=a.rate, pattern="edges")
        for i in range(a.repeat):
            for name, keys in jobs:  # interleaved: both jobs see the same load
                opts = VideoOptions(codec=a.codec, encoder_preset=a.encoder_preset, quiet=True,
                                    overwrite=True, keyframes=keys, null=a.null)
                out = None if a.null else Path(d) / f"{name}{i}.mp4"
                r0 = resource.getrusage(resource.RUSAGE_SELF)
                t0 = time.perf_counter()
                summaries[name] = correct_video(clip, out, corr, opts)
                times[name].append(time.perf_counter() - t0)
                r1 = resource.getrusage(resource.RUSAGE_SELF)  # all threads of the process
                cpus[name].append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    cpu = {name: statistics.median(ts) for name, ts in cpus.items()}
    for name, ts in times.items():
        s = summaries[name]
        print(f"{name:9s} median {med[name]:6.2f} s ({min(ts):.2f}–{max(ts):.2f}, "
              f"n={len(ts)})  {a.frames / med[name]:6.1f} fps  cpu {cpu[name]:6.2f} s  "
              f"grids_built={s['grids_built']} "
              f"{s.get('keyframes', {})}")
    pairs = [k / s for s, k in zip(times["static"], times["keyframed"], strict=True)]
    enc = "null" if a.null else f"{a.codec} {a.encoder_preset}"
    what = "λ per direction" if a.directions else "global λ"
    print(f"{w}x{h}, {a.frames} frames, {enc}, hfov {a.hfov:g}, framing {a.framing}, {what}: "
          f"keyframed / static = {med['keyframed'] / med['static']:.3f} (medians; per pair "
          f"{min(pairs):.3f}–{max(pairs):.3f}; budget 1.25); cpu time "
          f"{cpu['keyframed'] / cpu['static']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
