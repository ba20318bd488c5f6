"""Argument groups shared by several subcommands, and their conversion to settings."""

from __future__ import annotations

import argparse
import fcntl
import io
import json
import os
import sys
from typing import Any

from zbvideo.color.options import ColorOptions
from zbvideo.errors import InvalidArgumentError, ZbVideoError
from zbvideo.geometry.lens import model_names
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing
from zbvideo.jobspec import OPTIONS, JobSpec, color_from_settings, job_from_settings
from zbvideo.settings import DEFAULT_INTERP, DEFAULT_LAMBDA
from zbvideo.warp import Interp

__all__ = ["add_color_args", "add_geometry_args", "add_job_options", "check_stdout",
           "color_options_from_args", "job_from_args", "print_json", "settings_from_args"]


def _pair(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.lower().replace(",", "x").split("x"))
    except ValueError:
        raise InvalidArgumentError(f"{what} {text!r} is not two numbers like 36x24") from None
    return a, b


def _lambda_arg(text: str) -> float | str:
    """``--lambda``: a number, or ``auto`` (planned from the input, :mod:`zbvideo.plan`)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number in [0, 1] or 'auto'"
                                         ) from None


def add_geometry_args(p: argparse.ArgumentParser, output_size: bool = True) -> None:
    """Add the camera, λ and framing flags (README: "Geometry").

    ``output_size=False`` leaves out ``--size`` (for commands where it means
    something else; they may add their own flag with ``dest="size"``).
    """
    g = p.add_argument_group("camera (one way of giving the focal length)")
    g.add_argument("--hfov", type=float, metavar="DEG", help="horizontal field of view, degrees")
    g.add_argument("--vfov", type=float, metavar="DEG", help="vertical field of view, degrees")
    g.add_argument("--dfov", type=float, metavar="DEG", help="diagonal field of view, degrees")
    g.add_argument("--focal-mm", type=float, metavar="MM", help="lens focal length in mm")
    g.add_argument("--sensor-mm", metavar="WxH", help="sensor size in mm, with --focal-mm")
    g.add_argument("--focal-px", type=float, metavar="PX", help="focal length in pixels")
    g.add_argument("--principal", metavar="X,Y",
                   help="principal point in pixels (default: the picture centre)")
    g.add_argument("--pixel-aspect", type=float, metavar="R",
                   help="pixel aspect ratio (default: the stream's, 1 for stills)")
    g.add_argument("--lens", metavar="FILE",
                   help="lens calibration (Gyroflow profile, OpenCV or ROS YAML/JSON, Kalibr "
                        "camchain: FILE#cam1 picks a camera other than cam0, OCamCalib "
                        "calib_results.txt; docs/lenses.md): the focal length and "
                        "distortion then come from it, corrected in the same pass")
    g.add_argument("--lens-model", choices=model_names(parametric=True),
                   help="distortion model of --lens, for a file that names none (refused "
                        "if the file names another)")
    t = p.add_argument_group("transformation")
    t.add_argument("--lambda", dest="lam", type=_lambda_arg, metavar="L",
                   help=f"λ in [0, 1]: 0 keeps shapes (stereographic), 1 keeps lines "
                        f"(perspective), or auto: planned from the input's lines and objects "
                        f"(zbvideo plan); default {DEFAULT_LAMBDA}")
    t.add_argument("--lambda-at", metavar="DEG:L,...",
                   help='λ per direction, e.g. "0:0.0,90:0.5,180:1.0" (0° right, 90° up)')
    t.add_argument("--mu", type=float, metavar="M",
                   help="choose λ for the picture: the one minimising μ·K + (1-μ)·D (sup "
                        "norms; 0 keeps shapes, 1 keeps lines); instead of --lambda, or with "
                        "--lambda auto as the plan's trade-off")
    t.add_argument("--profile", choices=["eq1", "optimal"],
                   help="radial map: eq1 (default, Equation 1) or optimal (the numerically "
                        "solved minimax map for the picture and --mu: at μ=0.5 its largest "
                        "μK+(1-μ)D is 40%% lower than Equation 1's best at 60°, 9%% at 120°, "
                        "2%% at 150° (docs/minimax.md); solved once per run, for the field of "
                        "view and μ)")
    t.add_argument("--keyframes", metavar="FILE",
                   help="λ over time (and direction) from a TOML keyframe file (video)")
    t.add_argument("--framing", choices=[f.value for f in Framing],
                   help="default: corners without a lens, fill with one (--lens, --lensfun), "
                        "so that no output pixel is empty; corners: corners stay (with a lens "
                        "it leaves gaps at the edges); fit: all of the input visible; hfov: "
                        "keep the horizontal field of view; fill: the widest view with no "
                        "empty pixel")
    add_job_options(t, "geometry", skip=() if output_size else ("size",))
    t.add_argument("--zoom", type=float, help="extra magnification (default 1)")
    t.add_argument("--interp", choices=[i.value for i in Interp],
                   help=f"interpolation (default {DEFAULT_INTERP.value})")
    # Defaults of the flags a preset may set are None here and filled in after the
    # preset is merged (job_from_args), so that only explicit flags override it.
    p.add_argument("--preset", metavar="NAME|FILE",
                   help="settings from a preset (zbvideo presets list); flags override it")


#: Flags a preset may also give: argparse dest → preset/job setting name.
_PRESET_FLAGS = {
    "hfov": "hfov", "vfov": "vfov", "dfov": "dfov", "focal_mm": "focal_mm",
    "sensor_mm": "sensor_mm", "focal_px": "focal_px", "principal": "principal",
    "pixel_aspect": "pixel_aspect", "lens": "lens", "lens_model": "lens_model",
    "lam": "lambda", "lambda_at": "lambda_at", "keyframes": "keyframes", "mu": "mu",
    "profile": "profile",
    "framing": "framing", "interp": "interp", "zoom": "zoom",
    "codec": "codec", "crf": "crf", "encoder_preset": "encoder_preset",
}


def _explicit_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The settings given by flags (typed; text forms parsed)."""
    out: dict[str, Any] = {}
    for dest, key in _PRESET_FLAGS.items():
        v = getattr(args, dest, None)
        if v is None:
            continue
        if dest == "principal":
            v = _pair(v, "--principal")
        elif dest == "sensor_mm":
            v = _pair(v, "--sensor-mm")
        elif dest == "lambda_at":
            v = LambdaField.parse(v)
        out[key] = v
    if out.get("lambda") == "auto" and ("lambda_at" in out or "keyframes" in out):
        raise InvalidArgumentError("--lambda auto plans λ from the input: drop "
                                   f"{'--lambda-at' if 'lambda_at' in out else '--keyframes'}")
    if "lambda" in out and "lambda_at" in out:
        raise InvalidArgumentError("--lambda and --lambda-at both set λ: give only one")
    if "keyframes" in out and ("lambda" in out or "lambda_at" in out):
        raise InvalidArgumentError("--keyframes and --lambda/--lambda-at both set λ: give only one")
    if "lens_model" in out and "lens" not in out:
        raise InvalidArgumentError("--lens-model needs --lens FILE (the calibration)")
    if "mu" in out and out.get("lambda") != "auto":  # with auto, μ is the plan's trade-off
        given = [f for f, k in (("--lambda", "lambda"), ("--lambda-at", "lambda_at"),
                                ("--keyframes", "keyframes")) if k in out]
        if given:
            raise InvalidArgumentError(f"--mu chooses λ: give either --mu or {given[0]}, not both")
    return out


def _option_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The job options (:data:`~zbvideo.jobspec.OPTIONS`) the flags give, in text forms."""
    return {k: v for k in OPTIONS if (v := getattr(args, k, None)) is not None}


def settings_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Merge the flags over ``--preset`` (if any): the flat settings of the job.

    Raises
    ------
    ConfigError
        If the preset is unknown or invalid (the message lists the available ones).
    InvalidArgumentError
        If two flags give the same thing (e.g. ``--lambda`` and ``--mu``).
    """
    explicit = _explicit_settings(args)
    name = getattr(args, "preset", None)
    if name:
        from zbvideo.presets import load_preset, merge_settings

        explicit = merge_settings(explicit, load_preset(name).settings)
    return {**explicit, **_option_settings(args)}


def job_from_args(args: argparse.Namespace) -> JobSpec:
    """The job the flags (over ``--preset``) describe (:func:`~zbvideo.jobspec.job_from_settings`).

    The keyframe file in effect (flag or preset) is read and validated here,
    before any output; an ``args.input`` that is a still picture refuses it.
    """
    return job_from_settings(settings_from_args(args), input=getattr(args, "input", None),
                             null=bool(getattr(args, "null", False)),
                             quiet=bool(getattr(args, "quiet", False)),
                             overwrite=bool(getattr(args, "overwrite", False)))


def add_job_options(group: Any, kind: str, skip: tuple[str, ...] = ()) -> None:
    """Add the flags of the job options of one kind (``"geometry"``, ``"video"``, ``"color"``).

    Their defaults are None: a flag not given leaves the setting out, so its
    default comes from :class:`~zbvideo.jobspec.VideoOptions` (or the colour options).
    """
    for o in OPTIONS.values():
        if o.group != kind or o.key in skip:
            continue
        if o.const is not None:
            group.add_argument(o.flag, dest=o.key, action="store_const", const=o.const,
                               default=None, help=o.help)
        else:
            group.add_argument(o.flag, dest=o.key, metavar=o.metavar, choices=o.choices,
                               type=o.type, default=None, help=o.help, nargs=o.nargs)


def add_color_args(p: argparse.ArgumentParser) -> None:
    """Add the colour flags: ``--resample-in``, ``--ocio-config``, ``--ocio-colorspace``."""
    add_job_options(p.add_argument_group("colour"), "color")


def color_options_from_args(args: argparse.Namespace) -> ColorOptions:
    """The :class:`~zbvideo.color.options.ColorOptions` the colour flags give."""
    return color_from_settings(_option_settings(args))


def check_stdout() -> None:
    """Refuse ``--json`` before any work when standard output cannot be written.

    Raises
    ------
    InvalidArgumentError
        Standard output is closed (``>&-``) or open for reading only.
    """
    ok = sys.stdout is not None
    if ok:
        try:
            fd = sys.stdout.fileno()
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            fd = None  # a stream in memory (a caller's, or a test's capture): writable
        if fd is not None:
            try:
                ok = (fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_ACCMODE) != os.O_RDONLY
            except OSError:  # the descriptor is closed
                ok = False
    if not ok:
        raise InvalidArgumentError("--json prints the summary on standard output, which is "
                                   "closed or read-only: redirect it to a file (> summary.json) "
                                   "or drop --json")


def print_json(obj: Any) -> None:
    """Print one JSON document on stdout.

    Raises
    ------
    ZbVideoError
        Standard output failed after the work was done (exit status 1; the
        outputs written stay). A closed pipe (``BrokenPipeError``) passes through.
    """
    text = json.dumps(obj, indent=None, sort_keys=True, default=str) + "\n"
    try:
        if sys.stdout is None:
            raise OSError("standard output is closed")
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except (OSError, ValueError) as exc:
        raise ZbVideoError(f"the JSON summary could not be written to standard output ({exc}); "
                           "the outputs are complete") from None
