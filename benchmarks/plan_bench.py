"""Cost of planning λ (``zbvideo plan``) against correcting the same clip.

Writes a synthetic 1080p H.264 clip of two shots (the ceiling-and-floor layout with
spheres at the sides, panning, then a cut to a second layout), then alternately
plans it (:func:`zbvideo.plan.plan_clip`, default settings: every frame decoded for
the cut detector, two frames a second analysed at 640 px; the libraries both load are
loaded once before timing) and corrects it with the
planned λ (:func:`zbvideo.pipeline.correct_video`, default encoder settings: x264,
crf 18, preset medium), and prints the median CPU time (all threads of the process)
and wall time of each and their ratios. The issue's budget: planning costs at most
15% of correcting. Run from the repository root::

    .venv/bin/python benchmarks/plan_bench.py                  # 1920x1080, 90 frames
    .venv/bin/python benchmarks/plan_bench.py --frames 150 --repeat 3
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import av
import numpy as np

from zbvideo.geometry.camera import CameraSpec
from zbvideo.jobspec import VideoOptions
from zbvideo.plan import plan_clip
from zbvideo.settings import Correction
from zbvideo.synth import Plank, Scene, Sphere


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _clip(path: Path, width: int, height: int, frames: int, rate: int, hfov: float) -> None:
    """Two shots: a pan over a wide render of layout A (crop moving 2 px a frame), then B."""
    a = Scene((Sphere.at_direction(-48, 0, 3, 0.35, (0.9, 0.15, 0.15)),
               Sphere.at_direction(50, 2, 3, 0.35, (0.15, 0.3, 0.9))), wall=None,
              planks=(Plank(1.0, (1.2, 1.6, 2.2)), Plank(-1.0, (1.3, 1.8, 2.6))))
    b = Scene((Sphere.at_direction(0, 35, 3, 0.4, (0.9, 0.8, 0.1)),), wall=None,
              sky=(0.2, 0.25, 0.3))
    cut = frames * 2 // 3
    wide = a.render(width + 2 * cut, height, hfov, ss=1).image
    img_b = b.render(width, height, hfov, ss=1).image
    rng = np.random.default_rng(0)
    with av.open(str(path), "w") as c:
        st = c.add_stream("libx264", rate=rate)
        st.width, st.height, st.pix_fmt = width, height, "yuv420p"
        st.options = {"crf": "18", "preset": "veryfast"}
        for i in range(frames):
            img = wide[:, 2 * i: 2 * i + width] if i < cut else img_b
            noisy = np.clip(img.astype(np.int16) + rng.integers(-3, 4, img.shape), 0, 255)
            for pkt in st.encode(av.VideoFrame.from_ndarray(noisy.astype(np.uint8),
                                                            format="rgb24")):
                c.mux(pkt)
        for pkt in st.encode():
            c.mux(pkt)


def main() -> int:
    """Run the benchmark; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1920x1080", help="clip size WxH (default 1920x1080)")
    ap.add_argument("--frames", type=int, default=90, help="frames (default 90)")
    ap.add_argument("--rate", type=int, default=30, help="frame rate (default 30)")
    ap.add_argument("--hfov", type=float, default=130.0)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each (default 2)")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.lower().split("x"))
    corr = Correction(camera=CameraSpec(hfov=a.hfov))
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "clip.mp4"
        _clip(src, w, h, a.frames, a.rate, a.hfov)
        # Libraries both sides load (SciPy, OpenCV's cascades) are loaded before timing.
        plan_clip(src, corr, rate=0.5)
        plan_cpu, plan_wall, corr_cpu, corr_wall = [], [], [], []
        res = None
        for _ in range(a.repeat):
            c0, t0 = _cpu(), time.perf_counter()
            res = plan_clip(src, corr)
            plan_cpu.append(_cpu() - c0)
            plan_wall.append(time.perf_counter() - t0)
            from zbvideo.pipeline import correct_video

            c0, t0 = _cpu(), time.perf_counter()
            correct_video(src, Path(tmp) / "out.mp4", corr,
                          VideoOptions(keyframes=res.keyframes, quiet=True, overwrite=True))
            corr_cpu.append(_cpu() - c0)
            corr_wall.append(time.perf_counter() - t0)
    assert res is not None
    pc, cc = statistics.median(plan_cpu), statistics.median(corr_cpu)
    pw, cw = statistics.median(plan_wall), statistics.median(corr_wall)
    print(f"clip {w}x{h}, {a.frames} frames at {a.rate} fps, {len(res.evidence.shots)} shots, "
          f"{len(res.evidence.frames)} frames analysed; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"plan     CPU {pc:7.2f} s   wall {pw:7.2f} s")
    print(f"correct  CPU {cc:7.2f} s   wall {cw:7.2f} s")
    print(f"plan / correct: CPU {pc / cc:.1%}, wall {pw / cw:.1%} (budget 15%)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
