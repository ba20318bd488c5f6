"""Side-by-side speed and memory of ``zbvideo correct`` against the ffmpeg CLI (issue 3).

Three comparisons on the same generated clips (every figure is the median of
``--reps`` runs with its spread, min–max):

(a) 1080p H.264 end to end, ``zbvideo correct IN -o OUT --hfov 118 --lambda 0.2
    --codec libx264 --crf 20 --encoder-preset veryfast`` against
    ``ffmpeg -i IN -c:v libx264 -crf 20 -preset veryfast OUT`` (a plain transcode);
    goal: zbvideo ≤ 1.25 × ffmpeg's time.
(b) 4K ``zbvideo correct IN --null --interp linear --hfov 118 --lambda 0`` against
    ``ffmpeg -i IN -vf v360=input=flat:output=sg:...:interp=line -f null -`` with the
    same geometry (flat input of the same field of view → stereographic output
    whose corners are the input's corners: zbvideo's λ = 0 with corner framing);
    goal: zbvideo ≥ 2 × faster.
(c) Peak resident memory of the two commands of (b) (``ru_maxrss`` of each child,
    from ``os.wait4``); goal: zbvideo ≤ 600 MB.
(d) 1080p, λ = 0 with the default cubic kernel on both sides: ``--null`` against
    v360 ``interp=cubic``, and end to end with the same libx264 encode (crf 20,
    veryfast) against ffmpeg + v360 + libx264, and against the floor (ffmpeg
    transcoding zbvideo's own output).

(e) 1080p 10-bit PQ (FFV1, ffmpeg's ``testsrc2``), cubic, λ = 0.5, ``--null``:
    ``--resample-in linear`` against ``signal``; goal: linear ≤ 3 × signal (CPU, with
    the start-up and the decode both pay taken off as well).

Then (unless ``--no-profile``) the per-frame CPU profile of the remap stage
(``benchmarks/remap_profile.py``) is appended, so one command gives every figure of
``docs/video-bench.md``. Each row also gives the machine's 1-minute load average as its
runs started (the machine may be shared: read the CPU-time ratios).

Every v360 filter gives ``w``/``h`` (:func:`v360_filter`): the baseline writes a picture of
zbvideo's size (``tests/test_bench_baselines.py`` pins size, frame count and picture).

Wall time is measured around the whole child process (interpreter start and
imports included for zbvideo, as a user sees it).

Usage::

    .venv/bin/python benchmarks/video_bench.py [--reps 3] [--frames-1080 60]
        [--frames-4k 30] [--workdir DIR] [--markdown FILE] [--json FILE] [--only a|b|e]
        [--no-profile]

This is a benchmark, not a test: nothing asserts a speed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

HFOV = 118.0


@dataclass(frozen=True)
class Run:
    """One child process: wall seconds, CPU seconds (user + system), peak RSS (MB) and the
    machine's 1-minute load average when it started."""

    seconds: float
    cpu_s: float
    rss_mb: float
    load: float = float("nan")


def run_child(cmd: list[str]) -> Run:
    """Run ``cmd`` to completion; its wall time and peak RSS.

    The RSS is GNU time's ``%M`` (the child's ``ru_maxrss``, KiB). The command is
    started *by* ``/usr/bin/time``, a small process: Linux carries a process's peak
    RSS across ``fork`` + ``exec``, so a child forked straight from this Python process
    would report at least this process's own size.
    """
    gnu_time = shutil.which("time") or "/usr/bin/time"
    load = os.getloadavg()[0]
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        t0 = time.perf_counter()
        proc = subprocess.run([gnu_time, "-f", "%M %U %S", "-o", rss.name, *cmd],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            err = proc.stderr.decode(errors="replace").strip()
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {err}")
        kib, user, system = Path(rss.name).read_text().split()[-3:]
    return Run(seconds, float(user) + float(system), int(kib) / 1024.0, load)


def make_clip(path: Path, width: int, height: int, n_frames: int, rate: int = 25) -> None:
    """A deterministic H.264 clip (yuv420p, crf 18, x264 medium) with texture to encode:
    moving bars and a diagonal over a gradient, plus a fixed noise texture."""
    rng = np.random.default_rng(0)
    noise = rng.integers(-12, 13, size=(height, width), dtype=np.int16)
    xs = np.arange(width, dtype=np.int32)
    ys = np.arange(height, dtype=np.int32)
    grad = (40 + (xs[None, :] * 120) // width + (ys[:, None] * 40) // height).astype(np.int16)
    with av.open(str(path), "w") as out:
        st = out.add_stream("libx264", rate=rate, options={"crf": "18", "preset": "medium"})
        st.width, st.height, st.pix_fmt = width, height, "yuv420p"
        st.codec_context.time_base = Fraction(1, rate)
        cw, ch = width // 2, height // 2
        for i in range(n_frames):
            bars = ((xs + 8 * i) // (width // 24)) % 2 * 70
            diag = (np.abs((xs[None, :] - 6 * i) - ys[:, None] * width // height) < 3) * 60
            y = np.clip(grad + bars[None, :] + diag + noise, 16, 235).astype(np.uint8)
            u = np.full((ch, cw), 128, np.uint8) + ((xs[None, :cw] + i) % 64).astype(np.uint8)
            v = np.full((ch, cw), 100, np.uint8) + ((ys[:ch, None] + i) % 48).astype(np.uint8)
            frame = av.VideoFrame(width, height, "yuv420p")
            for k, plane in enumerate((y, u, v)):
                buf = np.frombuffer(frame.planes[k], np.uint8)
                buf = buf.reshape(frame.planes[k].height, frame.planes[k].line_size)
                buf[:, : plane.shape[1]] = plane
            frame.pts = i
            out.mux(st.encode(frame))
        out.mux(st.encode())


def make_pq_clip(path: Path, width: int, height: int, n_frames: int, rate: int = 25) -> None:
    """A 10-bit PQ clip for (e): ffmpeg's ``testsrc2`` in yuv420p10le, FFV1 (cheap to
    decode, so the remap dominates), tagged BT.2020 / SMPTE 2084 / bt2020nc, limited."""
    subprocess.run(["ffmpeg", "-nostdin", "-v", "error", "-y", "-f", "lavfi", "-i",
                    f"testsrc2=size={width}x{height}:rate={rate}", "-frames:v", str(n_frames),
                    "-pix_fmt", "yuv420p10le", "-c:v", "ffv1", "-color_primaries", "bt2020",
                    "-color_trc", "smpte2084", "-colorspace", "bt2020nc", "-color_range", "tv",
                    str(path)], check=True)


def v360_fovs(width: int, height: int, hfov: float) -> dict[str, float]:
    """v360 options doing zbvideo's λ = 0 corner-framed correction of a flat picture.

    Input: ``ih_fov`` = hfov, ``iv_fov`` from the aspect ratio (square pixels,
    principal point at the centre). Output ``sg`` maps a pixel at normalised
    position (x, y) ∈ [-1, 1]² to the ray at angle θ = 2·atan(hypot(x·tan(h_fov/4),
    y·tan(v_fov/4))); the corner ray must be the input's corner ray Θ, with
    tan Θ = tan(hfov/2)·hypot(W, H)/W, and the output is radial (tan(h/4):tan(v/4) =
    W:H), so tan(h_fov/4) = tan(Θ/2)·W/hypot(W, H) and likewise for v_fov.
    """
    half = math.radians(hfov) / 2
    iv = 2 * math.degrees(math.atan(math.tan(half) * height / width))
    diag = math.hypot(width, height)
    theta_c = math.atan(math.tan(half) * diag / width)
    h = 4 * math.degrees(math.atan(math.tan(theta_c / 2) * width / diag))
    v = 4 * math.degrees(math.atan(math.tan(theta_c / 2) * height / diag))
    return {"ih_fov": hfov, "iv_fov": iv, "h_fov": h, "v_fov": v}


def v360_filter(width: int, height: int, hfov: float, interp: str) -> str:
    """The v360 filter doing the work of ``zbvideo correct --hfov HFOV --lambda 0`` (corner
    framing) on a ``width`` × ``height`` picture, with v360's kernel ``interp`` (``line``
    for zbvideo's linear, ``cubic`` for its cubic).

    ``w``/``h`` are given: without them v360 sizes an ``sg`` output by its own rule
    (3840×2160 in → 3840×4320 out, twice zbvideo's pixels), which is not the same work.
    ``tests/test_bench_baselines.py`` checks the frame size, frame count and picture.
    """
    fov = v360_fovs(width, height, hfov)
    return ("v360=input=flat:output=sg:" + ":".join(f"{k}={val:.6f}" for k, val in fov.items())
            + f":w={width}:h={height}:interp={interp}")


def summarise(runs: list[Run]) -> dict[str, float]:
    """Median, min and max of wall time, CPU time and RSS."""
    t = [r.seconds for r in runs]
    c = [r.cpu_s for r in runs]
    m = [r.rss_mb for r in runs]
    ld = [r.load for r in runs]
    return {"median_s": statistics.median(t), "min_s": min(t), "max_s": max(t),
            "median_cpu_s": statistics.median(c), "min_cpu_s": min(c), "max_cpu_s": max(c),
            "median_rss_mb": statistics.median(m), "max_rss_mb": max(m), "n": len(runs),
            "median_load": statistics.median(ld), "min_load": min(ld), "max_load": max(ld)}


def bench(args: argparse.Namespace) -> dict[str, object]:
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise SystemExit("video_bench: the ffmpeg CLI is needed for the side-by-side runs")
    zb = [sys.executable, "-m", "zbvideo"]
    work = Path(args.workdir or tempfile.mkdtemp(prefix="zbvideo_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    hd = work / f"in_1080p_{args.frames_1080}f.mp4"
    uhd = work / f"in_4k_{args.frames_4k}f.mp4"
    parts = set(args.only or "abe")
    pq = work / f"in_1080p_pq10_{args.frames_1080}f.mkv"
    if "e" in parts and not pq.exists():
        make_pq_clip(pq, 1920, 1080, args.frames_1080)
    # Clips are made in a child process so this one stays small.
    for part, path, (w, h, n) in (("a", hd, (1920, 1080, args.frames_1080)),
                                  ("b", uhd, (3840, 2160, args.frames_4k))):
        if part in parts and not path.exists():
            subprocess.run([sys.executable, __file__, "--make-clip", str(path), str(w), str(h),
                            str(n)], check=True)
    v360 = v360_filter(3840, 2160, HFOV, "line")
    v360_hd = v360_filter(1920, 1080, HFOV, "cubic")
    x264 = ["-c:v", "libx264", "-crf", "20", "-preset", "veryfast"]
    cmds = {
        "startup_zbvideo": [*zb, "--version"],
        "a_zbvideo": [*zb, "correct", str(hd), "-o", str(work / "out_zb.mp4"), "--overwrite",
                      "--hfov", str(HFOV), "--lambda", "0.2", "--codec", "libx264", "--crf",
                      "20", "--encoder-preset", "veryfast", "--quiet"],
        # Not a goal of the issue: the same job with the cheaper kernel, to show the
        # remap's share of (a) (the default interpolation is cubic).
        "a_zbvideo_linear": [*zb, "correct", str(hd), "-o", str(work / "out_zb_lin.mp4"),
                             "--overwrite", "--hfov", str(HFOV), "--lambda", "0.2", "--codec",
                             "libx264", "--crf", "20", "--encoder-preset", "veryfast",
                             "--interp", "linear", "--quiet"],
        "a_ffmpeg": [ffmpeg, "-nostdin", "-v", "error", "-y", "-i", str(hd), "-c:v", "libx264",
                     "-crf", "20", "-preset", "veryfast", str(work / "out_ff.mp4")],
        # Not a goal either: the decode + encode of the *corrected* picture alone, no
        # remap (a transcode of zbvideo's own output). Warped content costs x264 more
        # than the input does, so this is the floor any remapping tool starts from.
        "a_floor": [ffmpeg, "-nostdin", "-v", "error", "-y", "-i", str(work / "out_zb.mp4"),
                    "-c:v", "libx264", "-crf", "20", "-preset", "veryfast",
                    str(work / "out_floor.mp4")],
        "b_zbvideo": [*zb, "correct", str(uhd), "--null", "--interp", "linear", "--hfov",
                      str(HFOV), "--lambda", "0", "--quiet"],
        "b_ffmpeg": [ffmpeg, "-nostdin", "-v", "error", "-i", str(uhd), "-vf", v360, "-f",
                     "null", "-"],
        # The decode both sides of (b) pay: ffmpeg decoding the 4K clip, nothing else.
        "b_decode": [ffmpeg, "-nostdin", "-v", "error", "-i", str(uhd), "-f", "null", "-"],
        # (d) 1080p, the same correction (λ = 0, cubic, corner framing) on both sides.
        "d_zbvideo_null": [*zb, "correct", str(hd), "--null", "--hfov", str(HFOV), "--lambda",
                           "0", "--quiet"],
        "d_ffmpeg_null": [ffmpeg, "-nostdin", "-v", "error", "-i", str(hd), "-vf", v360_hd,
                          "-f", "null", "-"],
        "d_zbvideo_x264": [*zb, "correct", str(hd), "-o", str(work / "out_zb_l0.mp4"),
                           "--overwrite", "--hfov", str(HFOV), "--lambda", "0", "--codec",
                           "libx264", "--crf", "20", "--encoder-preset", "veryfast", "--quiet"],
        "d_ffmpeg_x264": [ffmpeg, "-nostdin", "-v", "error", "-y", "-i", str(hd), "-vf",
                          v360_hd, *x264, str(work / "out_ff_v360.mp4")],
        # The floor of (d): ffmpeg transcoding zbvideo's own output, no remap.
        "d_floor": [ffmpeg, "-nostdin", "-v", "error", "-y", "-i", str(work / "out_zb_l0.mp4"),
                    *x264, str(work / "out_floor_l0.mp4")],
        # (e) 1080p 10-bit PQ, cubic, λ = 0.5: linear-light resampling against signal mode.
        "e_signal": [*zb, "correct", str(pq), "--null", "--hfov", str(HFOV), "--lambda", "0.5",
                     "--quiet"],
        "e_linear": [*zb, "correct", str(pq), "--null", "--hfov", str(HFOV), "--lambda", "0.5",
                     "--resample-in", "linear", "--quiet"],
        "e_decode": [ffmpeg, "-nostdin", "-v", "error", "-i", str(pq), "-f", "null", "-"],
    }
    cmds = {k: v for k, v in cmds.items() if k.startswith("startup") or k[0] in parts
            or (k[0] == "d" and "a" in parts)}
    runs: dict[str, list[Run]] = {k: [] for k in cmds}
    for _ in range(args.reps):  # interleaved, so drifting machine load hits both alike
        for name, cmd in cmds.items():
            runs[name].append(run_child(cmd))
            last = runs[name][-1]
            print(f"{name}: {last.seconds:.2f} s wall, {last.cpu_s:.2f} s CPU, "
                  f"{last.rss_mb:.0f} MB", file=sys.stderr)
    res = {k: summarise(v) for k, v in runs.items()}
    return {
        "results": res,
        "ratio_a_zbvideo_over_ffmpeg": _ratio(res, "a_zbvideo", "a_ffmpeg"),
        "ratio_a_linear_over_ffmpeg": _ratio(res, "a_zbvideo_linear", "a_ffmpeg"),
        "ratio_a_floor_over_ffmpeg": _ratio(res, "a_floor", "a_ffmpeg"),
        "speedup_b_ffmpeg_over_zbvideo": _ratio(res, "b_ffmpeg", "b_zbvideo"),
        "speedup_d_null_ffmpeg_over_zbvideo": _ratio(res, "d_ffmpeg_null", "d_zbvideo_null"),
        "ratio_d_x264_zbvideo_over_ffmpeg_v360": _ratio(res, "d_zbvideo_x264", "d_ffmpeg_x264"),
        "ratio_d_x264_zbvideo_over_floor": _ratio(res, "d_zbvideo_x264", "d_floor"),
        "ratio_e_linear_over_signal": _ratio(res, "e_linear", "e_signal"),
        "ratio_e_linear_over_signal_less_decode": _ratio_less(res, "e_linear", "e_signal",
                                                              ["startup_zbvideo", "e_decode"]),
        "output_sizes": {k: _frame_size(work / f) for k, f in (
            ("d_zbvideo_x264", "out_zb_l0.mp4"), ("d_ffmpeg_x264", "out_ff_v360.mp4"))
            if (work / f).exists()},
        "frames": {"1080p": args.frames_1080, "4k": args.frames_4k},
        "v360": v360,
        "v360_hd": v360_hd,
        "commands": {k: " ".join(Path(c).name if i == 0 else c for i, c in enumerate(v))
                     for k, v in cmds.items()},
        "machine": machine(),
        "reps": args.reps,
    }


def _frame_size(path: Path) -> list[int]:
    """``[width, height, frames]`` of a written clip (to check both sides made the same)."""
    with av.open(str(path)) as c:
        st = c.streams.video[0]
        n = sum(1 for _ in c.decode(st))
        return [st.codec_context.width, st.codec_context.height, n]


def _ratio(res: dict[str, dict[str, float]], num: str, den: str) -> list[float] | None:
    """Median ratio of wall times and its range over all pairings of runs, and the
    median CPU-time ratio; None when a side was not run."""
    if num not in res or den not in res:
        return None
    n, d = res[num], res[den]
    return [n["median_s"] / d["median_s"], n["min_s"] / d["max_s"], n["max_s"] / d["min_s"],
            n["median_cpu_s"] / d["median_cpu_s"]]


def _ratio_less(res: dict[str, dict[str, float]], num: str, den: str,
                less: list[str]) -> list[float] | None:
    """Median CPU-time ratio of two runs after taking off what both pay (start-up, decode):
    ``[ratio, the CPU seconds taken off]``; None when a run is missing."""
    if any(k not in res for k in (num, den, *less)):
        return None
    off = sum(res[k]["median_cpu_s"] for k in less)
    return [(res[num]["median_cpu_s"] - off) / (res[den]["median_cpu_s"] - off), off]


def machine() -> dict[str, object]:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    ff = subprocess.run(["ffmpeg", "-version"], capture_output=True, text=True).stdout
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "pyav": av.__version__, "pyav_ffmpeg": av.ffmpeg_version_info,
            "ffmpeg_cli": ff.splitlines()[0] if ff else "?",
            "load_average_at_end": os.getloadavg()}


def markdown(r: dict[str, object]) -> str:
    res = r["results"]  # type: ignore[index]
    m = r["machine"]  # type: ignore[index]

    def row(label: str, key: str) -> str | None:
        if key not in res:  # type: ignore[operator]
            return None
        s = res[key]  # type: ignore[index]
        return (f"| {label} | {s['median_s']:.2f} s ({s['min_s']:.2f}–{s['max_s']:.2f}) | "
                f"{s['median_cpu_s']:.2f} s ({s['min_cpu_s']:.2f}–{s['max_cpu_s']:.2f}) | "
                f"{s['median_rss_mb']:.0f} MB (max {s['max_rss_mb']:.0f}) | "
                f"{s['median_load']:.1f} ({s['min_load']:.1f}–{s['max_load']:.1f}) |")

    ra = r["ratio_a_zbvideo_over_ffmpeg"]
    rb = r["speedup_b_ffmpeg_over_zbvideo"]
    fr = r["frames"]  # type: ignore[index]
    rows = [
        "| run | wall time, median (min–max) | CPU time (user+sys) | peak RSS | load avg (1 min) |",
        "|---|---|---|---|---|",
        row("zbvideo --version (interpreter start and imports only)", "startup_zbvideo"),
        row(f"(a) zbvideo correct 1080p, {fr['1080p']} frames, libx264 crf 20 veryfast",
            "a_zbvideo"),
        row("(a, for reference) the same with --interp linear", "a_zbvideo_linear"),
        row("(a) ffmpeg -c:v libx264 -crf 20 -preset veryfast (transcode only)", "a_ffmpeg"),
        row("(a, floor) ffmpeg transcode of zbvideo's output: the corrected picture's "
            "decode + encode, no remap", "a_floor"),
        row(f"(b) zbvideo correct 4K --null --interp linear, {fr['4k']} frames", "b_zbvideo"),
        row("(b) ffmpeg -vf v360=flat→sg interp=line -f null", "b_ffmpeg"),
        row("(b, shared) ffmpeg decode only, -f null", "b_decode"),
        row(f"(d) zbvideo correct 1080p --null, λ = 0, cubic, {fr['1080p']} frames",
            "d_zbvideo_null"),
        row("(d) ffmpeg -vf v360=flat→sg interp=cubic (same size) -f null", "d_ffmpeg_null"),
        row("(d) zbvideo correct 1080p λ = 0 cubic, libx264 crf 20 veryfast", "d_zbvideo_x264"),
        row("(d) ffmpeg -vf v360 cubic + the same libx264 encode", "d_ffmpeg_x264"),
        row("(d, floor) ffmpeg transcode of zbvideo's λ = 0 output", "d_floor"),
        row(f"(e) zbvideo correct 1080p 10-bit PQ FFV1 --null, λ = 0.5, cubic, "
            f"{fr['1080p']} frames (signal)", "e_signal"),
        row("(e) the same with --resample-in linear", "e_linear"),
        row("(e, shared) ffmpeg decode only of the PQ clip, -f null", "e_decode"),
    ]
    lines = [x for x in rows if x is not None] + [""]
    if ra is not None:
        a, a_lo, a_hi, cpu_a = ra  # type: ignore[misc]
        lines.append(f"- (a) zbvideo / ffmpeg time: **{a:.2f}×** (range {a_lo:.2f}–{a_hi:.2f}; "
                     f"CPU time {cpu_a:.2f}×); goal ≤ 1.25×.")
        for key, label in (("ratio_a_linear_over_ffmpeg", "with --interp linear"),
                           ("ratio_a_floor_over_ffmpeg", "floor (no remap at all)")):
            if r.get(key) is not None:
                x, lo, hi, cpu = r[key]  # type: ignore[misc, index]
                lines.append(f"  - {label}: {x:.2f}× (range {lo:.2f}–{hi:.2f}; CPU {cpu:.2f}×)")
    if rb is not None:
        b, b_lo, b_hi, cpu_b = rb  # type: ignore[misc]
        bz = res["b_zbvideo"]  # type: ignore[index]
        lines += [
            f"- (b) v360 / zbvideo time: **{b:.2f}×** faster (range {b_lo:.2f}–{b_hi:.2f}; "
            f"CPU time {cpu_b:.2f}×); goal ≥ 2×.",
            f"- (c) zbvideo peak RSS in (b): **{bz['max_rss_mb']:.0f} MB** (largest of "
            f"{bz['n']} runs); goal ≤ 600 MB.",
        ]
    for key, label in (
            ("speedup_d_null_ffmpeg_over_zbvideo", "(d) v360 cubic / zbvideo time, --null: "
             "{x:.2f}× faster (range {lo:.2f}–{hi:.2f}; CPU {cpu:.2f}×)"),
            ("ratio_d_x264_zbvideo_over_ffmpeg_v360", "(d) zbvideo / (ffmpeg + v360 + x264) "
             "time: {x:.2f}× (range {lo:.2f}–{hi:.2f}; CPU {cpu:.2f}×)"),
            ("ratio_d_x264_zbvideo_over_floor", "(d) zbvideo / floor time: {x:.2f}× (range "
             "{lo:.2f}–{hi:.2f}; CPU {cpu:.2f}×)")):
        if r.get(key) is not None:
            x, lo, hi, cpu = r[key]  # type: ignore[misc, index]
            lines.append("- " + label.format(x=x, lo=lo, hi=hi, cpu=cpu))
    if r.get("ratio_e_linear_over_signal") is not None:
        x, lo, hi, cpu = r["ratio_e_linear_over_signal"]  # type: ignore[misc, index]
        lines.append(f"- (e) linear / signal time: {x:.2f}× (range {lo:.2f}–{hi:.2f}; CPU "
                     f"{cpu:.2f}×)")
        less = r.get("ratio_e_linear_over_signal_less_decode")
        if less is not None:
            lines.append(f"  - CPU, start-up and decode ({less[1]:.2f} s) taken off both: "
                         f"{less[0]:.2f}×; goal ≤ 3×")
    if r.get("output_sizes"):
        lines.append("- output checked (width, height, frames): " + ", ".join(
            f"{k} {v}" for k, v in r["output_sizes"].items()))  # type: ignore[union-attr]
    lines += [
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores (shared with other jobs; load average at "
        f"the end {', '.join(f'{x:.1f}' for x in m['load_average_at_end'])}), Python "
        f"{m['python']}, PyAV {m['pyav']} (FFmpeg {m['pyav_ffmpeg']}), CLI {m['ffmpeg_cli']}.",
        f"{r['reps']} interleaved repetitions of each command; times are whole-process wall "
        "and CPU times (zbvideo's include interpreter start and imports); the load column "
        "is the machine's 1-minute load average as each run started.",
        "",
        f"v360 filters: `{r['v360']}` (b), `{r['v360_hd']}` (d)",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--frames-1080", type=int, default=60)
    p.add_argument("--frames-4k", type=int, default=30)
    p.add_argument("--workdir", help="keep the generated clips here (reused when present)")
    p.add_argument("--markdown", help="write the results table to this file")
    p.add_argument("--json", help="write all results as JSON to this file")
    p.add_argument("--only", choices=["a", "b", "e"],
                   help="run only comparison (a) (with (d)), (b) or (e)")
    p.add_argument("--no-profile", dest="profile", action="store_false",
                   help="skip the per-frame CPU profile (benchmarks/remap_profile.py)")
    p.add_argument("--make-clip", nargs=4, metavar=("PATH", "W", "H", "N"),
                   help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.make_clip:
        path, w, h, n = args.make_clip
        make_clip(Path(path), int(w), int(h), int(n))
        return
    r = bench(args)
    md = markdown(r)
    if args.profile:  # the remap stage per frame, in a child process (its own CPU clock)
        with tempfile.TemporaryDirectory() as tmp:
            prof = Path(tmp) / "profile.md"
            subprocess.run([sys.executable, str(Path(__file__).with_name("remap_profile.py")),
                            "--markdown", str(prof)], check=True, stdout=subprocess.DEVNULL)
            md += ("\n### Per-frame CPU profile of the remap stage "
                   "(`benchmarks/remap_profile.py`)\n\n" + prof.read_text())
    sys.stdout.write(md)
    if args.markdown:
        Path(args.markdown).write_text(md)
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2, default=str))


if __name__ == "__main__":
    main()
