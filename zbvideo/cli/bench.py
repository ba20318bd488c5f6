"""``zbvideo bench``: speed against error of the remap stage, in one run."""

from __future__ import annotations

import argparse
import sys

from zbvideo.cli.common import print_json
from zbvideo.errors import InvalidArgumentError
from zbvideo.io.output import atomic_output, check_output
from zbvideo.settings import parse_size

__all__ = ["parse_frame_sizes", "register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``bench`` subcommand."""
    p = sub.add_parser(
        "bench",
        help="throughput against map error and PSNR for each interpolation, precision, grid",
        description=(
            "Benchmark the remap stage: for each interpolation (nearest, linear, cubic, "
            "lanczos) x map precision (float32, fixed-point) x grid strategy (the grid sources "
            "of a job: exact static grid; blended lambda nodes of a 0.4 -> 0.6 sweep at "
            "lambda 0.5; direction table of lambda 0.4 at 0 deg, 0.6 at 180 deg), print "
            "throughput (Mpx/s, fps at 1080p and 4K), the per-frame cost of the grid "
            "and error (max and RMS geometric error of the map against the exact float64 "
            "map; PSNR against a reference sampled exactly at the exact source positions); "
            "then, per kernel and map precision, the CPU ms one 4:2:0 frame costs through "
            "the pipeline's warper at 1080p and 4K, beside the floors it is compared with "
            "(the bare cv2.remap calls on the same planes, a copy of the planes) and the "
            "kernel's error."
        ),
    )
    p.add_argument("--quick", action="store_true",
                   help="960x540, 5 repeats, fps scaled from Mpx/s")
    p.add_argument("--size", metavar="WxH",
                   help="frame size for maps, errors and Mpx/s (default 1920x1080; quick "
                        "960x540)")
    p.add_argument("--repeats", type=int, metavar="N",
                   help="timed runs per configuration (default 15; quick 5)")
    p.add_argument("--threads", type=int, metavar="N",
                   help="OpenCV threads (default: OpenCV's own choice)")
    p.add_argument("--hfov", type=float, default=120.0, metavar="DEG",
                   help="horizontal field of view of the benchmarked correction (default 120)")
    p.add_argument("--plot", metavar="OUT.png",
                   help="also write speed against error as a PNG (needs matplotlib)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --plot file")
    p.add_argument("--json", action="store_true",
                   help="print one JSON document instead of the table")
    p.add_argument("--markdown", action="store_true",
                   help="print the table as Markdown (for a README)")
    p.add_argument("--frame-sizes", metavar="LIST",
                   help="comma-separated 4:2:0 frame sizes of the per-frame CPU costs: WxH, "
                        "1080p or 4k, or 'none' (default 1080p,4k; quick none)")
    p.add_argument("--no-color", dest="color", action="store_false",
                   help="skip the per-frame cost of --resample-in linear against signal "
                        "(10-bit HDR10 4:2:0 frame, cubic)")
    p.set_defaults(func=run)


def parse_frame_sizes(text: str) -> tuple[tuple[int, int], ...]:
    """``--frame-sizes``: ``1080p``, ``4k`` or ``WxH`` items, comma-separated; ``none``."""
    if text.strip().lower() == "none":
        return ()
    named = {"1080p": (1920, 1080), "4k": (3840, 2160)}
    sizes = []
    for item in text.split(","):
        item = item.strip().lower()
        if not item:
            raise InvalidArgumentError(f"--frame-sizes {text!r}: empty item; give e.g. 1080p,4k")
        sizes.append(named[item] if item in named else parse_size(item))
    return tuple(sizes)


def run(args: argparse.Namespace) -> int:
    """Run ``bench``; returns the exit status."""
    from zbvideo.bench import BenchSetup, Strategy, plot_report, require_matplotlib, run_bench

    target = None
    if args.plot is not None:
        require_matplotlib()  # before minutes of work, not after
        if not args.plot.lower().endswith(".png"):
            raise InvalidArgumentError(f"--plot {args.plot}: the plot is a PNG; name it *.png")
        target = check_output(args.plot, [], overwrite=args.overwrite)
    kw: dict[str, object] = {"hfov": args.hfov}
    if args.size is not None:
        kw["size"] = parse_size(args.size)
    if args.repeats is not None:
        kw["repeats"] = args.repeats
    if args.threads is not None:
        kw["threads"] = args.threads
    if args.frame_sizes is not None:
        kw["frame_sizes"] = parse_frame_sizes(args.frame_sizes)
    setup = BenchSetup.quick(**kw) if args.quick else BenchSetup(**kw)  # type: ignore[arg-type]
    report = run_bench(setup)
    modes = None
    if args.color:  # zbvideo.color: per-frame cost of linear-light resampling
        from zbvideo.color.bench import bench_resample_modes

        modes = bench_resample_modes(size=report.setup.size, runs=3 if args.quick else 7)
    if target is not None:
        with atomic_output(target) as tmp:
            plot_report(report, tmp)
    if args.json:
        doc = report.to_json()
        if target is not None:
            doc["plot"] = str(target)
        if modes is not None:
            doc["resample_modes"] = modes
        print_json(doc)
    else:
        s = report.setup
        sys.stdout.write(
            f"zbvideo bench: {s.size[0]}x{s.size[1]} uint8 luma, hfov {s.hfov:g}°, "
            f"lambda {s.lam:g} (blend: nodes over {s.blend_keys[0]:g}-{s.blend_keys[1]:g}; "
            f"table: {s.field(Strategy.TABLE).describe()}), {s.repeats} repeats, "
            f"{report.threads} OpenCV "
            f"thread(s); fps {'timed at' if s.fps_sizes else 'scaled to'} 1920x1080 / "
            "3840x2160\n")
        sys.stdout.write((report.markdown() if args.markdown else report.table()) + "\n")
        if report.frame_costs:
            sys.stdout.write(
                "\nCPU ms per 4:2:0 frame (user+sys, median of the repeats, min-max): the "
                "warper (FrameWarper.warp), the bare cv2.remap calls on the same planes, a "
                "copy of the planes; error of the kernel at the size above (exact grid)\n")
            sys.stdout.write(report.frame_table(markdown=args.markdown) + "\n")
        if modes is not None:
            steps = ", ".join(f"{k} {v:g}" for k, v in modes["steps_ms"].items())
            sys.stdout.write(
                f"--resample-in at {modes['width']}x{modes['height']} {modes['pix_fmt']} PQ, "
                f"{modes['interp']}: signal {modes['signal_ms']:g} ms/frame, linear "
                f"{modes['linear_ms']:g} ms/frame ({modes['slowdown']:g}x; {steps} ms); CPU "
                f"ms/frame: signal {modes['cpu_ms']['signal']:g}, linear "
                f"{modes['cpu_ms']['linear']:g} ({modes['slowdown_cpu']:g}x, transfer "
                f"{modes['transfer']}), linear through OCIO alone "
                f"{modes['cpu_ms']['linear_ocio']:g} ({modes['slowdown_cpu_ocio']:g}x)\n")
        if target is not None:
            sys.stdout.write(f"plot: {target}\n")
    return 0
