"""``zbvideo analyze``: K and D of a configuration, λ from μ, sweeps and plots."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

from zbvideo.errors import InvalidArgumentError

if TYPE_CHECKING:
    from zbvideo.geometry.functionals import Picture

# The library (numpy, scipy.optimize, matplotlib) is imported inside run(): every
# zbvideo command builds this parser, and only `analyze` needs it.

__all__ = ["parse_aspect", "register", "run"]

#: Aspect ratio when neither --aspect, --size nor --disc is given.
DEFAULT_ASPECT = "16:9"


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``analyze`` subcommand."""
    p = sub.add_parser(
        "analyze", help="K and D of a configuration, λ from μ, plots",
        description="Curvature error K (straight lines) and direct-view error D (shapes) of "
                    "Equation 1 over a picture (Zorin & Barr §5.2): sup and mean over the "
                    "picture, λ chosen from a trade-off μ, heatmaps, and K, D against λ "
                    "(--sweep --plot: the paper's Figure 6 with --dfov 90 --disc).")
    fov = p.add_argument_group("field of view (one)")
    fov.add_argument("--hfov", type=float, metavar="DEG", help="horizontal field of view")
    fov.add_argument("--vfov", type=float, metavar="DEG", help="vertical field of view")
    fov.add_argument("--dfov", type=float, metavar="DEG", help="diagonal field of view")
    shape = p.add_mutually_exclusive_group()
    shape.add_argument("--aspect", metavar="W:H",
                       help=f"picture aspect ratio, e.g. 16:9 or 2.39 (default {DEFAULT_ASPECT})")
    shape.add_argument("--size", metavar="WxH", help="picture size in pixels (its aspect)")
    shape.add_argument("--disc", action="store_true",
                       help="the paper's circular picture: the field of view is its diameter")
    lam = p.add_mutually_exclusive_group()
    lam.add_argument("--lambda", dest="lam", type=float, metavar="L",
                     help="λ in [0, 1] (default 0)")
    lam.add_argument("--lambda-at", metavar="DEG:L,...",
                     help='λ per direction, e.g. "0:0.0,90:0.5,180:1.0"')
    lam.add_argument("--mu", type=float, metavar="M",
                     help="choose λ minimising μ·K + (1-μ)·D (sup norms); 0 keeps shapes, "
                          "1 keeps lines")
    p.add_argument("--sweep", action="store_true", help="K and D against λ from 0 to 1")
    p.add_argument("--steps", type=int, default=21, help="λ values of --sweep (default 21)")
    p.add_argument("--plot", metavar="OUT.png",
                   help="write heatmaps of K and D (with --sweep: K and D against λ); "
                        ".png, .pdf or .svg; needs matplotlib")
    p.add_argument("--plot-width", type=int, default=320, metavar="N",
                   help="heatmap columns (default 320)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing plot")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.set_defaults(func=run)


def parse_aspect(text: str) -> float:
    """Parse ``"W:H"``, ``"W/H"`` or a number into width over height."""
    try:
        for sep in (":", "/"):
            if sep in text:
                w, h = (float(v) for v in text.split(sep))
                break
        else:
            w, h = float(text), 1.0
    except ValueError:
        raise InvalidArgumentError(
            f"--aspect {text!r} is not W:H or a number (e.g. 16:9 or 2.39)") from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise InvalidArgumentError(f"--aspect {text!r} must be two positive numbers")
    return w / h


def picture_from_args(args: argparse.Namespace) -> Picture:
    """The :class:`Picture` the field-of-view and shape flags describe."""
    from zbvideo.geometry.functionals import Picture
    from zbvideo.settings import parse_size

    given = [(k, getattr(args, k)) for k in ("hfov", "vfov", "dfov")
             if getattr(args, k) is not None]
    if not given:
        raise InvalidArgumentError("the field of view is unknown: give --hfov, --vfov or --dfov")
    if len(given) > 1:
        raise InvalidArgumentError(
            f"{' and '.join('--' + k for k, _ in given)} both set the field of view: give one")
    kind, deg = given[0]
    if args.disc:
        return Picture.disc(deg)
    if args.size:
        w, h = parse_size(args.size)
        aspect = w / h
    else:
        aspect = parse_aspect(args.aspect or DEFAULT_ASPECT)
    return Picture.from_fov(kind, deg, aspect)


def _table(rows: list[tuple[str, float, float]]) -> str:
    lines = [f"{'':4}{'sup':>12}{'mean':>12}"]
    lines += [f"{name:4}{a:12.6g}{b:12.6g}" for name, a, b in rows]
    return "\n".join(lines)


def _describe_picture(pic: Picture) -> str:
    if pic.is_disc:
        return f"disc of field of view {math.degrees(2 * math.atan(pic.R)):.2f}° (R = {pic.R:.6g})"
    hx = math.degrees(2 * math.atan(pic.x1))
    vy = math.degrees(2 * math.atan(pic.y1))
    return (f"picture {hx:.2f}° × {vy:.2f}° (diagonal {math.degrees(2 * math.atan(pic.R)):.2f}°,"
            f" R = {pic.R:.6g})")


def run(args: argparse.Namespace) -> int:
    """Run ``analyze``; returns the exit status."""
    from zbvideo.analysis import analyze, check_plot_path, plot_heatmaps, plot_sweep, sweep
    from zbvideo.cli.common import print_json
    from zbvideo.geometry.projection import LambdaField
    from zbvideo.geometry.tradeoff import lambda_from_mu

    picture = picture_from_args(args)
    lam: float | LambdaField | None = args.lam
    if args.lambda_at is not None:
        lam = LambdaField.parse(args.lambda_at)
    if args.plot:
        check_plot_path(args.plot, args.overwrite)  # refuse before any work
    if args.sweep:
        if args.lambda_at is not None:
            raise InvalidArgumentError("--sweep varies a constant λ: drop --lambda-at")
        rows = sweep(picture, args.steps)
        lam_star = lambda_from_mu(args.mu, picture.R) if args.mu is not None else args.lam
        if args.plot:
            plot_sweep(args.plot, picture, rows, args.mu, lam_star, args.overwrite)
        if args.json:
            print_json({"picture": picture.describe(), "mu": args.mu, "lambda": lam_star,
                        "sweep": [r.as_dict() for r in rows]})
        else:
            print(_describe_picture(picture))
            print(f"{'lambda':>8}{'K sup':>12}{'K mean':>12}{'D sup':>12}{'D mean':>12}")
            for r in rows:
                s = r.summary
                print(f"{r.lam:8.3f}{s.k_sup:12.6g}{s.k_l1:12.6g}{s.d_sup:12.6g}{s.d_l1:12.6g}")
            if lam_star is not None and args.mu is not None:
                print(f"mu {args.mu:g}: lambda {lam_star:.6f}")
            if args.plot:
                print(f"wrote {args.plot}", file=sys.stderr)
        return 0
    result = analyze(picture, lam, args.mu)
    if args.plot:
        plot_heatmaps(args.plot, result, args.plot_width, args.overwrite)
    if args.json:
        print_json(result.as_dict())
        return 0
    print(_describe_picture(picture))
    how = f" (from mu {args.mu:g})" if args.mu is not None else ""
    print(f"lambda {result.lam.describe()}{how}; {result.method}")
    if result.excluded_radius > 0.0:
        print(f"(K is infinite at the centre with a per-direction lambda: the disc "
              f"r < {result.excluded_radius:.4g} is left out)")
    s = result.summary
    rows = [("K", s.k_sup, s.k_l1), ("D", s.d_sup, s.d_l1)]
    f = result.tradeoff()
    if f is not None:
        rows.append(("F", f["sup"], f["l1"]))
    print(_table(rows))
    if args.plot:
        print(f"wrote {args.plot}", file=sys.stderr)
    return 0
