"""CPU budget of issue 3's goal (a): what the remap may cost against ffmpeg's transcode.

Goal (a) asks ``zbvideo correct IN -o OUT --hfov 118 --lambda 0.2 --codec libx264
--crf 20 --encoder-preset veryfast`` to take at most 1.25 × the wall time of
``ffmpeg -i IN -c:v libx264 -crf 20 -preset veryfast OUT``. Both jobs decode and
encode the same frames with the same FFmpeg libraries (PyAV's decode + encode costs
what the ffmpeg CLI costs), and on a machine whose cores the transcode already keeps
busy, wall time follows CPU time. So the correction can add at most

    budget = 0.25 × (ffmpeg's CPU seconds) - zbvideo's start-up CPU seconds

and this script measures the three terms on one clip: ffmpeg's CPU time (user +
system, ``os.wait4``), zbvideo's start-up (``zbvideo --version``: interpreter and
imports) and the remap's CPU time per frame for each kernel (one OpenCV thread,
``time.process_time``, all planes of the clip's own frames through
:class:`~zbvideo.io.frames.FrameWarper`, which is what the pipeline runs). It prints
the remap budget per frame and, per kernel, the CPU ratio it implies:

    ratio ≈ (ffmpeg CPU + start-up + frames × remap per frame) / ffmpeg CPU

Usage::

    .venv/bin/python benchmarks/remap_cost.py IN.mp4 [--frames 20] [--reps 3]

A benchmark, not a test: nothing asserts a speed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import av
import cv2

from zbvideo.io.frames import FrameWarper, frame_format
from zbvideo.maps.static import build_grid
from zbvideo.settings import correction_from_kwargs
from zbvideo.warp import Interp


def _child_cpu(cmd: list[str]) -> float:
    """User + system CPU seconds of one child process (and its threads)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if status != 0:
        raise SystemExit(f"{cmd[0]} failed (status {status}): {' '.join(cmd)}")
    return usage.ru_utime + usage.ru_stime


def _remap_ms(clip: Path, interp: Interp, n_frames: int, reps: int) -> float:
    """Median CPU milliseconds per frame of FrameWarper.warp (one OpenCV thread)."""
    with av.open(str(clip)) as c:
        st = c.streams.video[0]
        st.codec_context.thread_type = "AUTO"
        frames = [f for _, f in zip(range(n_frames), c.decode(st), strict=False)]
    f0 = frames[0]
    corr = correction_from_kwargs(hfov=118, lam=0.2, interp=interp.value)
    tf = corr.transform(f0.width, f0.height)
    warper = FrameWarper(frame_format(f0.format.name), (f0.width, f0.height),
                         (tf.width, tf.height), corr.interp, "left")
    warper.set_grids({k: build_grid(tf, lay) for k, lay in warper.layouts.items()})
    out = warper.warp(f0)
    per_frame = []
    for _ in range(reps):
        t = time.process_time()
        for f in frames:
            warper.warp(f, out)
        per_frame.append((time.process_time() - t) / len(frames) * 1e3)
    return statistics.median(per_frame)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("clip", type=Path, help="input clip (1080p H.264 for goal a)")
    ap.add_argument("--frames", type=int, default=20, help="frames remapped per repetition")
    ap.add_argument("--reps", type=int, default=3, help="repetitions (medians reported)")
    args = ap.parse_args()
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise SystemExit("ffmpeg is not on PATH")
    with av.open(str(args.clip)) as c:
        n_clip = c.streams.video[0].frames or sum(1 for _ in c.decode(video=0))
    zb = [sys.executable, "-m", "zbvideo", "--version"]
    with tempfile.TemporaryDirectory() as d:
        ff = [ffmpeg, "-v", "error", "-y", "-i", str(args.clip), "-c:v", "libx264", "-crf",
              "20", "-preset", "veryfast", str(Path(d) / "out.mp4")]
        ff_cpu = statistics.median(_child_cpu(ff) for _ in range(args.reps))
    start_cpu = statistics.median(_child_cpu(zb) for _ in range(args.reps))
    cv2.setNumThreads(1)
    budget = (0.25 * ff_cpu - start_cpu) / n_clip * 1e3
    print(f"clip: {args.clip} ({n_clip} frames)")
    print(f"ffmpeg transcode CPU: {ff_cpu:.2f} s ({ff_cpu / n_clip * 1e3:.1f} ms/frame)")
    print(f"zbvideo start-up CPU: {start_cpu:.2f} s")
    print(f"remap budget for 1.25x: {budget:.1f} ms CPU per frame")
    for interp in (Interp.NEAREST, Interp.LINEAR, Interp.CUBIC, Interp.LANCZOS):
        ms = _remap_ms(args.clip, interp, args.frames, args.reps)
        ratio = (ff_cpu + start_cpu + n_clip * ms / 1e3) / ff_cpu
        print(f"remap {interp.value:8s} {ms:6.1f} ms CPU per frame -> CPU ratio ~{ratio:.2f}")


if __name__ == "__main__":
    main()
