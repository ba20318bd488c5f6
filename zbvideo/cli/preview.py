"""``zbvideo preview VIDEO -o OUT.png``: one corrected frame, shown through an OCIO display/view.

A thin command over :func:`zbvideo.preview.preview_frame`, the same function as
``zbvideo correct --preview`` (which always writes before | after). With
``--keyframes FILE`` the frame (``--time`` or ``--frame``; needed when the keys
vary) is corrected with the λ field in effect at its time.
"""

from __future__ import annotations

import argparse

from zbvideo.cli.common import (
    add_color_args,
    add_geometry_args,
    color_options_from_args,
    job_from_args,
    print_json,
)
from zbvideo.cli.correct import parse_time
from zbvideo.errors import InvalidArgumentError

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``preview`` subcommand."""
    p = sub.add_parser(
        "preview", help="write one corrected frame of a video as an sRGB picture",
        description="Decode one frame of a video, correct it as `zbvideo correct` would, and "
                    "write it as an 8-bit sRGB picture through an OpenColorIO display/view "
                    "transform (HDR frames are tone mapped, not shown as raw code values).")
    p.add_argument("input", metavar="INPUT", help="input video (or still picture)")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output picture (.png, .jpg, .tif, .webp)")
    at = p.add_mutually_exclusive_group()
    at.add_argument("--frame", type=int, metavar="N",
                    help="frame number (default: the frame at the middle of the clip, or the "
                         "first when its duration is unknown)")
    at.add_argument("--time", metavar="SECONDS",
                    help="the frame showing at this time from the start (the last one starting "
                         "at or before it), e.g. 2.5 or 1001/30000; with --keyframes it is "
                         "corrected with the λ in effect at that frame's time (needed when "
                         "the keys vary)")
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--original", action="store_true",
                       help="show the frame uncorrected (a 'before' picture)")
    shown.add_argument("--compare", action="store_true",
                       help="before and after side by side (as correct --preview)")
    p.add_argument("--overlay", choices=["K", "D"],
                   help="draw contour lines of the K or D error on the corrected picture, "
                        "with a legend (the picture is not darkened)")
    add_geometry_args(p)
    add_color_args(p)
    p.add_argument("--display", metavar="NAME",
                   help="OCIO display (default: the config's default, 'sRGB - Display')")
    p.add_argument("--view", metavar="NAME",
                   help="OCIO view (default: tone mapping for HDR, 'Video (colorimetric)' "
                        "for SDR)")
    p.add_argument("--quality", type=int, default=95, help="JPEG/WebP quality (default 95)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``preview``; returns the exit status."""
    from zbvideo.preview import preview_frame

    correction, color, keyframes = None, color_options_from_args(args), None
    at = parse_time(args.time, "--time") if args.time is not None else None
    if not args.original:
        job = job_from_args(args)
        correction, color, keyframes = job.correction, job.color, job.keyframes
        if keyframes is not None and args.frame is None:
            keyframes.check_moment(at, "--time SECONDS (or --frame N)")
    if args.original and args.overlay:
        raise InvalidArgumentError("--overlay shows the correction's error: drop --original")
    summary = preview_frame(
        args.input, args.output, correction, index=args.frame, at=at,
        compare=args.compare, overlay=args.overlay,
        color=color, display=args.display, view=args.view,
        overwrite=args.overwrite, quality=args.quality, keyframes=keyframes)
    if args.json:
        print_json(summary)
    return 0
