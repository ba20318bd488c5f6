"""Argument groups shared by several subcommands, and their conversion to settings."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Crop, Framing
from zbvideo.io.probe import is_still_image
from zbvideo.settings import DEFAULT_INTERP, DEFAULT_LAMBDA, Correction, parse_size
from zbvideo.warp import Interp

__all__ = ["add_color_args", "add_geometry_args", "color_options_from_args",
           "correction_from_args", "print_json", "settings_from_args"]


def _pair(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.lower().replace(",", "x").split("x"))
    except ValueError:
        raise InvalidArgumentError(f"{what} {text!r} is not two numbers like 36x24") from None
    return a, b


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
                   help="lens calibration (Gyroflow profile, OpenCV YAML/JSON): the focal "
                        "length and distortion then come from it, corrected in the same pass")
    g.add_argument("--lens-model", choices=["fisheye", "radtan"],
                   help="distortion model of --lens, overriding the file's")
    t = p.add_argument_group("transformation")
    t.add_argument("--lambda", dest="lam", type=float, metavar="L",
                   help=f"λ in [0, 1]: 0 keeps shapes (stereographic), 1 keeps lines "
                        f"(perspective); default {DEFAULT_LAMBDA}")
    t.add_argument("--lambda-at", metavar="DEG:L,...",
                   help='λ per direction, e.g. "0:0.0,90:0.5,180:1.0" (0° right, 90° up)')
    t.add_argument("--mu", type=float, metavar="M",
                   help="choose λ for the picture: the one minimising μ·K + (1-μ)·D (sup "
                        "norms; 0 keeps shapes, 1 keeps lines); instead of --lambda")
    t.add_argument("--profile", choices=["eq1", "optimal"],
                   help="radial map: eq1 (default, Equation 1) or optimal (the numerically "
                        "solved minimax map for the picture and --mu: at μ=0.5 its largest "
                        "μK+(1-μ)D is 40%% lower than Equation 1's best at 60°, 9%% at 120°, "
                        "2%% at 150° (docs/minimax.md); solved once per run, for the field of "
                        "view and μ)")
    t.add_argument("--keyframes", metavar="FILE",
                   help="λ over time (and direction) from a TOML keyframe file (video)")
    t.add_argument("--framing", choices=[f.value for f in Framing],
                   help="corners (default): corners stay, no empty pixel; fit: all of the "
                        "input visible; hfov: keep the horizontal field of view; fill: the "
                        "widest view with no empty pixel (for --lens, where corners leaves "
                        "gaps at the edges)")
    if output_size:
        t.add_argument("--size", metavar="WxH", help="output size (default: the input's)")
    t.add_argument("--crop", metavar="X,Y,W,H",
                   help="output only this rectangle of the corrected picture (pixels)")
    t.add_argument("--zoom", type=float, help="extra magnification (default 1)")
    t.add_argument("--interp", choices=[i.value for i in Interp],
                   help=f"interpolation (default {DEFAULT_INTERP.value})")
    # Defaults of the flags a preset may set are None here and filled in after the
    # preset is merged (correction_from_args), so that only explicit flags override it.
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
#: Settings that are not geometry: written back onto ``args`` for the video options.
_ENCODER_SETTINGS = ("codec", "crf", "encoder_preset")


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
    if "lambda" in out and "lambda_at" in out:
        raise InvalidArgumentError("--lambda and --lambda-at both set λ: give only one")
    if "keyframes" in out and ("lambda" in out or "lambda_at" in out):
        raise InvalidArgumentError("--keyframes and --lambda/--lambda-at both set λ: give only one")
    if "lens_model" in out and "lens" not in out:
        raise InvalidArgumentError("--lens-model needs --lens FILE (the calibration)")
    return out


def settings_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Merge the flags over ``--preset`` (if any): the typed settings of the job.

    Raises
    ------
    ConfigError
        If the preset is unknown or invalid (the message lists the available ones).
    """
    explicit = _explicit_settings(args)
    name = getattr(args, "preset", None)
    if not name:
        return explicit
    from zbvideo.presets import load_preset, merge_settings

    return merge_settings(explicit, load_preset(name).settings)


def correction_from_args(args: argparse.Namespace) -> Correction:
    """Build the :class:`Correction` the flags (over ``--preset``) describe.

    Side effects on ``args``, for the subcommand's other options: encoder
    settings a preset gives fill ``args.codec``/``crf``/``encoder_preset``
    where no flag set them; ``args.keyframes`` becomes the keyframe file in
    effect (flag or preset) and ``args.keyframes_data`` the parsed
    :class:`~zbvideo.keyframes.Keyframes` (validated here, before any output).
    """
    from zbvideo.presets import correction_from_settings

    s = settings_from_args(args)
    for key in _ENCODER_SETTINGS:
        if key in s and getattr(args, key, None) is None:
            setattr(args, key, s[key])
    if getattr(args, "mu", None) is not None:
        given = [f for f, d in (("--lambda", "lam"), ("--lambda-at", "lambda_at"),
                                ("--keyframes", "keyframes")) if getattr(args, d, None) is not None]
        if given:
            raise InvalidArgumentError(f"--mu chooses λ: give either --mu or {given[0]}, not both")
        # --mu overrides a preset's λ like any explicit λ flag.
        s = {k: v for k, v in s.items() if k not in ("lambda", "lambda_at", "keyframes")}
    args.keyframes = s.get("keyframes")
    args.keyframes_data = None
    if args.keyframes:
        from zbvideo.keyframes import Keyframes

        inp = getattr(args, "input", None)
        if inp and Path(inp).is_file() and is_still_image(inp):
            raise InvalidArgumentError(
                f"{inp}: keyframes vary λ over time and apply to video; for a still picture "
                "give --lambda or --lambda-at")
        args.keyframes_data = Keyframes.load(args.keyframes)
    lens = None
    if s.get("lens"):
        from zbvideo.io.calibration import load_calibration

        lens = load_calibration(s["lens"], s.get("lens_model"))
    size = getattr(args, "size", None)
    crop = getattr(args, "crop", None)
    corr = correction_from_settings(s, out_size=parse_size(size) if size else None,
                                    crop=Crop.parse(crop) if crop else None)
    return replace(corr, lens=lens) if lens is not None else corr


def add_color_args(p: argparse.ArgumentParser) -> None:
    """Add the colour flags: ``--resample-in``, ``--ocio-config``, ``--ocio-colorspace``."""
    c = p.add_argument_group("colour")
    c.add_argument("--resample-in", choices=["signal", "linear"], default="signal",
                   help="interpolate the decoded code values (signal, default, fastest) or "
                        "linear light through OpenColorIO, converted back to the input's "
                        "encoding (linear: keeps fine bright detail, HDR highlights)")
    c.add_argument("--ocio-config", metavar="FILE",
                   help="OpenColorIO config (file or ocio:// name; default $OCIO, else the "
                        "built-in studio config)")
    c.add_argument("--ocio-colorspace", metavar="NAME",
                   help="the input's OCIO colour space, instead of the one its colour tags "
                        "name (e.g. a log camera space tagged as BT.709)")


def color_options_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~zbvideo.color.options.ColorOptions` the colour flags give."""
    from zbvideo.color.options import ColorOptions

    return ColorOptions(resample_in=getattr(args, "resample_in", "signal"),
                        ocio_config=getattr(args, "ocio_config", None),
                        ocio_colorspace=getattr(args, "ocio_colorspace", None))


def print_json(obj: Any) -> None:
    """Print one JSON document on stdout."""
    sys.stdout.write(json.dumps(obj, indent=None, sort_keys=True, default=str) + "\n")
