"""``zbvideo plan INPUT -o KEYS.toml``: choose λ(φ, t) from what the footage holds."""

from __future__ import annotations

import argparse

from zbvideo.cli.common import add_geometry_args, print_json, settings_from_args
from zbvideo.errors import InvalidArgumentError
from zbvideo.jobspec import correction_from_settings
from zbvideo.presets import LAMBDA_KEYS

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``plan`` subcommand."""
    p = sub.add_parser("plan", help="choose λ from the scene: write a keyframe file",
                       description="Detect long straight lines and compact objects (faces, "
                                   "people, round blobs) in a clip or a still, choose λ per "
                                   "direction and per shot, and write a keyframe file that "
                                   "--keyframes reads. Only the camera (or --lens) flags and "
                                   "--preset's camera matter here; --mu (or --prefer) sets the "
                                   "trade-off.")
    p.add_argument("input", metavar="INPUT", help="video or still picture")
    p.add_argument("-o", "--output", metavar="KEYS.toml", required=True,
                   help="keyframe file to write")
    add_geometry_args(p)
    p.add_argument("--prefer", choices=["shapes", "lines", "balanced"], default="balanced",
                   help="what matters more where both are seen (default balanced); --mu "
                        "gives the trade-off as a number instead")
    p.add_argument("--rate", type=float, default=2.0, metavar="N",
                   help="frames analysed per second of video (default 2; every cut's first "
                        "frame too)")
    p.add_argument("--analysis-width", type=int, default=640, metavar="PX",
                   help="width the frames are analysed at (default 640)")
    p.add_argument("--report", metavar="REPORT.png",
                   help="also write a picture: λ(φ, t) and sample frames with detections")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument("--json", action="store_true", help="print the plan and evidence as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``plan``; returns the exit status."""
    for flag, dest in (("--lambda", "lam"), ("--lambda-at", "lambda_at"),
                       ("--keyframes", "keyframes")):
        if getattr(args, dest, None) is not None:
            raise InvalidArgumentError(f"plan chooses λ: drop {flag}")
    settings = settings_from_args(args)
    mu = settings.get("mu")
    for key in LAMBDA_KEYS:  # a preset's λ is what the plan replaces
        settings.pop(key, None)
    correction = correction_from_settings(settings)
    from zbvideo.plan.output import run_plan

    summary = run_plan(args.input, args.output, correction, prefer=args.prefer, mu=mu,
                       rate=args.rate, analysis_width=args.analysis_width,
                       report=args.report, overwrite=args.overwrite)
    if args.json:
        print_json(summary)
    return 0
