"""``zbvideo correct INPUT -o OUTPUT ...``: correct a still picture or a video."""

from __future__ import annotations

import argparse
from fractions import Fraction
from pathlib import Path

from zbvideo.cli.common import (
    add_color_args,
    add_geometry_args,
    add_job_options,
    job_from_args,
    print_json,
)
from zbvideo.errors import InvalidArgumentError
from zbvideo.io.output import check_input
from zbvideo.io.probe import is_still_image
from zbvideo.io.stills import OUTPUT_FORMATS
from zbvideo.jobspec import JobSpec
from zbvideo.numbers import bounded_seconds

__all__ = ["parse_time", "register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``correct`` subcommand."""
    p = sub.add_parser("correct", help="correct a wide-angle picture or video",
                       description="Correct the perceptual distortion of a wide-angle picture "
                                   "or video (Zorin & Barr, Equation 1).")
    p.add_argument("input", metavar="INPUT", help="still picture (JPEG, PNG, TIFF) or video")
    p.add_argument("-o", "--output", metavar="OUTPUT",
                   help="output file (required unless --null or --preview)")
    add_geometry_args(p)
    add_color_args(p)
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    pv = p.add_argument_group(
        "preview (choose λ before a long job: with --preview only the preview is written, "
        "the correction itself is not run and -o is not needed)")
    pv.add_argument("--preview", metavar="OUT.png",
                    help="write one frame before and after the correction, side by side, as "
                         "8-bit sRGB (.png, .jpg, .tif, .webp; HDR tone mapped through OCIO)")
    pv.add_argument("--preview-at", metavar="TIME",
                    help="video: the frame showing at TIME seconds (e.g. 2.5 or 1001/30000; "
                         "the last frame starting at or before it); default the middle of "
                         "the clip, or its first frame when the duration is unknown; with "
                         "--keyframes the λ in effect at that frame's time (needed when the "
                         "keys vary)")
    pv.add_argument("--preview-overlay", choices=["K", "D", "none"], default="none",
                    help="draw contour lines (and a legend) of the curvature (K) or direct-view "
                         "(D) error of the correction on the after picture, which is not "
                         "darkened (default none)")
    v = p.add_argument_group("video")
    v.add_argument("--codec", metavar="NAME",
                   help="encoder (libx264, libx265, libsvtav1, libvpx-vp9, prores_ks, ffv1 ...); "
                        "default: the input's codec family")
    v.add_argument("--crf", type=int, metavar="N", help="quality (default per encoder: x264 18, "
                   "x265 20, SVT-AV1 28, VP9 31)")
    v.add_argument("--encoder-preset", metavar="NAME",
                   help="encoder speed preset (x264/x265: ultrafast…veryslow; SVT-AV1: 0–13; "
                        "VP9: good|best|realtime; ProRes: profile)")
    v.add_argument("--null", action="store_true",
                   help="decode and correct, write nothing (for timing; -o may be omitted)")
    add_job_options(v, "video")  # --pix-fmt, --on-corrupt ... (zbvideo.jobspec.OPTIONS)
    p.set_defaults(func=run)


def parse_time(text: str, flag: str) -> Fraction:
    """Seconds as an exact Fraction (``2.5``, ``1001/30000``), 0 to ``numbers.MAX_TIME_S``.

    The text is bounded before it is built (:func:`zbvideo.numbers.bounded_seconds`), so
    ``1e100000000`` is refused at once instead of building a 10**100000000.

    Raises
    ------
    InvalidArgumentError
        Not a number (``nan``, ``inf`` and words included), negative, or too large.
    """
    return bounded_seconds(text, flag)


def _preview(args: argparse.Namespace, job: JobSpec) -> int:
    """``--preview``: one frame before/after, then stop (the job is not run); with keyframes,
    at the λ in effect at the frame's time (``--preview-at``, needed when the keys vary)."""
    from zbvideo.preview import preview_frame

    at = parse_time(args.preview_at, "--preview-at") if args.preview_at is not None else None
    if job.keyframes is not None and at is None:
        job.keyframes.check_moment(None, "--preview-at SECONDS")  # unless λ is static
    src = check_input(args.input)
    summary = preview_frame(
        src, args.preview, job.correction, at=at, compare=True,
        overlay=None if args.preview_overlay == "none" else args.preview_overlay,
        color=job.color, overwrite=args.overwrite, keyframes=job.keyframes)
    if args.json:
        print_json(summary)
    return 0


def run(args: argparse.Namespace) -> int:
    """Run ``correct``; returns the exit status."""
    job = job_from_args(args)
    if args.preview is not None:
        return _preview(args, job)
    if args.preview_at is not None or args.preview_overlay != "none":
        raise InvalidArgumentError("--preview-at and --preview-overlay need --preview OUT.png")
    src = check_input(args.input)
    if args.output is None and not (args.null and not is_still_image(src)):
        raise InvalidArgumentError("-o OUTPUT is required (or --null for video)")
    # A picture extension on the output means a still job: its reader explains a bad input.
    if is_still_image(src) or Path(args.output or "").suffix.lower() in OUTPUT_FORMATS:
        from zbvideo.stills import correct_still_file

        summary = correct_still_file(src, args.output, job.correction, overwrite=args.overwrite,
                                     color=job.color)
    else:
        from zbvideo.pipeline import correct_video_file

        summary = correct_video_file(src, args.output, job.correction, job.options)
    if args.json:
        print_json(summary)
    return 0
