"""``zbvideo export-map``: write the correction's grid for Nuke, Resolve or ffmpeg.

::

    zbvideo export-map [correct's geometry flags] (--size WxH | --like INPUT)
                       [--output-size WxH] --format stmap|ffmpeg-remap -o MAP

``--size`` is the size of the footage the map will be applied to (or take it,
with its pixel aspect ratio, from ``--like INPUT``); the map's own size is the
output size (``--output-size``, default the footage's). ``stmap`` writes one
32-bit float EXR; ``ffmpeg-remap`` writes ``MAP_x.pgm`` and ``MAP_y.pgm``.
"""

from __future__ import annotations

import argparse
from fractions import Fraction
from pathlib import Path

from zbvideo.cli.common import add_geometry_args, correction_from_args, print_json
from zbvideo.errors import InvalidArgumentError
from zbvideo.io.output import check_input, check_output
from zbvideo.maps.static import build_grid
from zbvideo.settings import parse_size

__all__ = ["register", "run"]

FORMATS = ("stmap", "ffmpeg-remap")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``export-map`` subcommand."""
    p = sub.add_parser(
        "export-map", help="export the correction as an STMap (EXR) or ffmpeg remap maps",
        description="Write the correction's remap grid for other tools: a Nuke-convention "
                    "STMap (32-bit float EXR; red = (x+0.5)/W, green = 1-(y+0.5)/H of the "
                    "source pixel, origin bottom left; alpha 0 where nothing shows) or the "
                    "two 16-bit PGM maps of ffmpeg's remap filter (nearest pixel).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--size", dest="input_size", metavar="WxH",
                     help="size of the footage the map is for")
    src.add_argument("--like", metavar="INPUT",
                     help="take the footage size (and pixel aspect) from this picture or video")
    p.add_argument("--output-size", dest="size", metavar="WxH",
                   help="size of the corrected output, i.e. of the map (default: the footage's)")
    p.add_argument("--format", choices=FORMATS, default="stmap",
                   help="stmap (default): one EXR; ffmpeg-remap: MAP_x.pgm and MAP_y.pgm")
    p.add_argument("-o", "--output", required=True, metavar="MAP",
                   help="output file (for ffmpeg-remap: the prefix of the two maps)")
    add_geometry_args(p, output_size=False)
    p.add_argument("--overwrite", action="store_true", help="replace existing map files")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


def _footage(args: argparse.Namespace) -> tuple[int, int, float, Path | None]:
    """Footage width, height, pixel aspect ratio, and the --like file if any."""
    if args.input_size:
        w, h = parse_size(args.input_size)
        return w, h, 1.0, None
    src = check_input(args.like)
    from zbvideo.io.probe import is_still_image

    if is_still_image(src):
        from zbvideo.io.stills import read_image

        img, _ = read_image(src)
        return int(img.shape[1]), int(img.shape[0]), 1.0, src
    from zbvideo.io.decode import open_video

    vs = open_video(src)
    try:
        par = Fraction(vs.pixel_aspect) if vs.pixel_aspect else Fraction(1)
        return int(vs.width), int(vs.height), float(par), src
    finally:
        vs.close()


def run(args: argparse.Namespace) -> int:
    """Run ``export-map``; returns the exit status."""
    correction = correction_from_args(args)
    if getattr(args, "keyframes", None):
        raise InvalidArgumentError(
            f"--keyframes {args.keyframes}: export-map writes one map, but keyframes vary λ over "
            "time; give --lambda or --lambda-at"
        )
    w, h, par, like = _footage(args)
    inputs = [like] if like is not None else []
    if args.lens:
        inputs.append(Path(args.lens))
    if args.format == "stmap":
        if Path(args.output).suffix.lower() != ".exr":
            raise InvalidArgumentError(f"{args.output}: an STMap is an OpenEXR file: name it "
                                       "*.exr")
        targets = [check_output(args.output, inputs, args.overwrite)]
    else:
        from zbvideo.io.maps import ffmpeg_remap_paths

        targets = [check_output(t, inputs, args.overwrite) for t in ffmpeg_remap_paths(args.output)]
    tf = correction.transform(w, h, par)
    grid = build_grid(tf)
    if args.format == "stmap":
        from zbvideo.io.maps import write_stmap

        written = [write_stmap(targets[0], grid, (w, h))]
    else:
        from zbvideo.io.maps import write_ffmpeg_remap

        written = list(write_ffmpeg_remap(args.output, grid, (w, h)))
    if args.json:
        print_json({
            "format": args.format,
            "files": [str(t) for t in written],
            "source_size": [w, h],
            "map_size": [tf.width, tf.height],
            "empty_pixels": 0 if grid.valid is None else int((~grid.valid).sum()),
            "geometry": tf.describe(),
        })
    return 0
