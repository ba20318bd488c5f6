"""``zbvideo export-map``: write the correction's grid for Nuke, Resolve or ffmpeg.

::

    zbvideo export-map [correct's geometry flags] (--size WxH | --like INPUT)
                       [--output-size WxH] --format stmap|ffmpeg-remap -o MAP

``--size`` is the size of the footage the map will be applied to (or take it,
with its pixel aspect ratio, from ``--like INPUT``); the map's own size is the
output size (``--output-size``, default the footage's). ``stmap`` writes one
32-bit float EXR; ``ffmpeg-remap`` writes ``MAP_x.pgm`` and ``MAP_y.pgm``.

With ``--keyframes FILE`` the map is that of the λ field in effect at
``--time T`` (seconds from the clip's first frame; needed when the keys vary),
:meth:`zbvideo.keyframes.Keyframes.field_at`, the evaluation the video pipeline
makes for the frame at T. The map is the exact grid of that field (a
``zbvideo correct`` run serves frames between keys from blended or tabulated
grids, within 0.05 px of it). Keys given by ``frame`` need ``--like VIDEO``
for the frame rate; with ``--like VIDEO`` a T at or past the clip's stated
duration is refused.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path
from typing import Any

from zbvideo.cli.common import add_geometry_args, job_from_args, print_json
from zbvideo.cli.correct import parse_time
from zbvideo.errors import InvalidArgumentError
from zbvideo.io.output import check_input, check_output
from zbvideo.jobspec import JobSpec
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
    p.add_argument("--time", metavar="SECONDS",
                   help="with --keyframes: the map of the λ in effect at this time from the "
                        "clip's first frame (e.g. 2.5 or 1001/30000); needed when the keys "
                        "vary")
    p.add_argument("-o", "--output", required=True, metavar="MAP",
                   help="output file (for ffmpeg-remap: the prefix of the two maps)")
    add_geometry_args(p, output_size=False)
    p.add_argument("--overwrite", action="store_true", help="replace existing map files")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class _Footage:
    """What the map is for: size (px), pixel aspect, the ``--like`` file, and for a video its
    frame rate (frames/s) and stated duration (s), each None when unknown."""

    width: int
    height: int
    par: float
    like: Path | None
    rate: Fraction | None = None
    duration: Fraction | None = None


def _footage(args: argparse.Namespace) -> _Footage:
    """The footage of ``--size`` or ``--like``."""
    if args.input_size:
        w, h = parse_size(args.input_size)
        return _Footage(w, h, 1.0, None)
    src = check_input(args.like)
    from zbvideo.io.probe import is_still_image

    if is_still_image(src):
        from zbvideo.io.stills import read_image

        img, _ = read_image(src)
        return _Footage(int(img.shape[1]), int(img.shape[0]), 1.0, src)
    from zbvideo.io.decode import open_video

    vs = open_video(src)
    try:
        par = Fraction(vs.pixel_aspect) if vs.pixel_aspect else Fraction(1)
        stream = vs.stream
        duration = None
        if stream.duration and vs.time_base:
            duration = Fraction(stream.duration) * Fraction(vs.time_base)
        elif vs.container.duration:  # AV_TIME_BASE units (microseconds)
            duration = Fraction(vs.container.duration, 1_000_000)
        return _Footage(int(vs.width), int(vs.height), float(par), src,
                        Fraction(vs.rate) if vs.rate else None, duration)
    finally:
        vs.close()


def _moment(args: argparse.Namespace, job: JobSpec, foot: _Footage) -> dict[str, Any] | None:
    """Check ``--time`` against ``--keyframes`` and the footage; the keyframes' summary."""
    at = parse_time(args.time, "--time") if args.time is not None else None
    kf = job.keyframes
    if kf is None:
        if at is not None:
            raise InvalidArgumentError("--time picks the moment of --keyframes FILE: give "
                                       "--keyframes, or drop --time")
        return None
    kf.check_moment(at, "--time SECONDS")
    if at is not None and foot.duration is not None and at >= foot.duration:
        raise InvalidArgumentError(
            f"--time {float(at):g} s is beyond the end of {foot.like} "
            f"({float(foot.duration):g} s); give a time from 0 up to the last frame's")
    return {"source": kf.source, "time_s": None if at is None else float(at)}


def run(args: argparse.Namespace) -> int:
    """Run ``export-map``; returns the exit status."""
    job = job_from_args(args)
    correction = job.correction
    foot = _footage(args)
    keys = _moment(args, job, foot)
    if keys is not None:
        assert job.keyframes is not None
        at = None if args.time is None else parse_time(args.time, "--time")
        field = job.keyframes.field_at(at, foot.rate, "--time SECONDS")
        correction = replace(correction, lam=field)
        keys["lambda"] = field.describe()
    w, h, par, like = foot.width, foot.height, foot.par, foot.like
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
            **({} if keys is None else {"keyframes": keys}),
        })
    return 0
