"""Per-frame CPU profile of the remap stage (issue 13): where a frame's time goes.

For one generated H.264 clip per size (1080p and 4K, yuv420p, the clip of
``benchmarks/video_bench.py``), the correction ``--hfov 120 --lambda 0.5`` (corner
framing) and each kernel and map form (fixed-point ``CV_16SC2`` or float32), this
times, in CPU seconds of this process (``time.process_time``, one OpenCV thread, so
CPU time is what a frame costs whatever the machine's load), the median over the
clip's frames of each step :class:`~zbvideo.io.frames.FrameWarper` takes:

- ``decode``: PyAV decoding one frame (for scale; shared by every tool);
- ``new frame``: allocating the output ``av.VideoFrame`` (the encode hand-off: one per
  frame when encoding, reused with ``--null``);
- ``plane views``: numpy views of the three input and three output planes;
- ``remap``: ``cv2.remap`` of the three planes through the warper's maps, straight
  from the views (line strides kept);
- ``fill``: giving the samples that show nothing their fill value (masked copy);
- ``warp``: the whole :meth:`FrameWarper.warp` (all of the above but decode);
- floors: the same three ``cv2.remap`` calls on contiguous copies of the planes
  (``bare remap``), ``frame.to_ndarray()`` (what a copying hand-off would cost) and a
  plain copy of the frame's planes (the memory-copy floor).

Usage::

    .venv/bin/python benchmarks/remap_profile.py [--frames 12] [--sizes 1080,4k]
        [--markdown FILE]

A benchmark, not a test: nothing asserts a speed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import av
import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from video_bench import make_clip

from zbvideo.io.frames import FrameWarper, frame_format, plane_view
from zbvideo.maps.static import build_grid
from zbvideo.settings import correction_from_kwargs
from zbvideo.warp import Interp, fill_invalid

SIZES = {"1080": (1920, 1080), "4k": (3840, 2160)}
STEPS = ("decode", "new frame", "plane views", "remap", "fill", "warp", "bare remap",
         "to_ndarray", "copy floor")


def _cpu_ms(fn: Callable[[], object], reps: int = 1) -> float:
    """CPU milliseconds of one call of ``fn`` (mean of ``reps`` calls)."""
    t0 = time.process_time()
    for _ in range(reps):
        fn()
    return (time.process_time() - t0) * 1e3 / reps


def profile(path: Path, width: int, height: int, interp: Interp, float_maps: bool,
            n_frames: int) -> dict[str, float]:
    """Median CPU ms per frame of each step (see the module docstring)."""
    corr = correction_from_kwargs(hfov=120.0, lam=0.5, interp=interp.value)
    fmt = frame_format("yuv420p")
    tf = corr.transform(width, height)
    layouts = FrameWarper.plane_layouts(fmt, "left")
    grids = {key: build_grid(tf, layout) for key, layout in layouts.items()}
    warper = FrameWarper(fmt, (width, height), (tf.width, tf.height), interp, "left",
                         grids=grids, float_maps=float_maps)
    jobs = warper._jobs
    assert jobs is not None
    times: dict[str, list[float]] = {k: [] for k in STEPS}
    with av.open(str(path)) as cont:
        stream = cont.streams.video[0]
        stream.thread_type = "NONE"  # decode on this thread, so its CPU time is ours
        frames = cont.decode(stream)
        for _ in range(n_frames):
            t0 = time.process_time()
            try:
                src = next(frames)
            except StopIteration:
                break
            times["decode"].append((time.process_time() - t0) * 1e3)
            dst = av.VideoFrame(tf.width, tf.height, fmt.name)
            times["new frame"].append(_cpu_ms(
                lambda: av.VideoFrame(tf.width, tf.height, fmt.name), 5))

            def views() -> list[tuple[np.ndarray, np.ndarray]]:
                return [(plane_view(src, j.spec, width, height),  # noqa: B023
                         plane_view(dst, j.spec, tf.width, tf.height)) for j in jobs]  # noqa: B023

            pv = views()
            times["plane views"].append(_cpu_ms(views, 20))

            def remap() -> None:
                for (a, b), j in zip(pv, jobs, strict=True):  # noqa: B023
                    cv2.remap(a, j.maps.map1, j.maps.map2, j.maps.flag, dst=b,
                              borderMode=cv2.BORDER_REPLICATE)

            times["remap"].append(_cpu_ms(remap))

            def fill() -> None:
                for (_, b), j in zip(pv, jobs, strict=True):  # noqa: B023
                    if j.fill is not None:
                        fill_invalid(b, j.maps, j.fill)

            times["fill"].append(_cpu_ms(fill))
            times["warp"].append(_cpu_ms(lambda: warper.warp(src, dst)))  # noqa: B023
            dense = [np.ascontiguousarray(a) for a, _ in pv]

            def bare() -> None:
                for a, j in zip(dense, jobs, strict=True):  # noqa: B023
                    cv2.remap(a, j.maps.map1, j.maps.map2, j.maps.flag,
                              borderMode=cv2.BORDER_REPLICATE)

            times["bare remap"].append(_cpu_ms(bare))
            times["to_ndarray"].append(_cpu_ms(lambda: src.to_ndarray()))  # noqa: B023
            outs = [np.empty_like(a) for a in dense]

            def copy() -> None:
                for a, o in zip(pv, outs, strict=True):  # noqa: B023
                    np.copyto(o, a[0])

            times["copy floor"].append(_cpu_ms(copy))
    res = {k: statistics.median(v) for k, v in times.items() if v}
    res["invalid px"] = float(sum(0 if j.maps.invalid is None else int(j.maps.invalid.sum())
                                  for j in jobs))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--sizes", default="1080,4k")
    ap.add_argument("--interps", default="linear,cubic")
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sizes.split(","):
            w, h = SIZES[name]
            clip = Path(tmp) / f"{name}.mp4"
            make_clip(clip, w, h, args.frames)
            for interp in (Interp.parse(i) for i in args.interps.split(",")):
                for fm in (False, True):
                    r = profile(clip, w, h, interp, fm, args.frames)
                    rows.append((name, interp.value, "float32" if fm else "fixed", r))
                    print(name, interp.value, "float32" if fm else "fixed",
                          " ".join(f"{k}={v:.2f}" for k, v in r.items()), flush=True)
    head = ("| size | kernel | maps | " + " | ".join(STEPS) + " | invalid samples |\n"
            "|---|---|---|" + "---:|" * (len(STEPS) + 1))
    lines = [head]
    for name, interp, maps, r in rows:
        cells = " | ".join(f"{r[k]:.2f}" for k in STEPS)
        lines.append(f"| {name} | {interp} | {maps} | {cells} | {int(r['invalid px'])} |")
    load = open("/proc/loadavg").read().split()[:3] if os.path.exists("/proc/loadavg") else []
    text = "\n".join(lines) + (f"\n\nCPU ms per frame, median of {args.frames} frames, one "
                               f"OpenCV thread; load average {' '.join(load)}.\n")
    print(text)
    if args.markdown:
        args.markdown.write_text(text)


if __name__ == "__main__":
    main()
