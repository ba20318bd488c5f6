"""From a job's settings to the job objects: one table of job options, one conversion.

A job's settings travel as one flat mapping: the preset settings
(:data:`zbvideo.presets.SETTINGS`: camera, λ, correction and encoder keys,
typed) and the job options of :data:`OPTIONS` (the rest of ``zbvideo
correct``'s flags, in the command line's text forms). ``zbvideo correct``
builds that mapping from its flags (:mod:`zbvideo.cli.common`), a batch job
from its ``[[job]]`` table (:mod:`zbvideo.batch.jobs`); both then call
:func:`job_from_settings`, which gives the :class:`JobSpec`: the
:class:`~zbvideo.settings.Correction` and the :class:`VideoOptions`.

Where to change what: a new job option (a video flag such as ``--pix-fmt``)
is one :class:`JobOption` row in :data:`OPTIONS` and, for video, one
:class:`VideoOptions` field of the same name, both here; the command-line
flag, the batch key and its check come from the row. The code that uses the
value (:mod:`zbvideo.pipeline`, :mod:`zbvideo.io.encode`) is the other file.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zbvideo.color.options import RESAMPLE_MODES, ColorOptions
from zbvideo.errors import ConfigError, InvalidArgumentError
from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.lens import Calibration
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Crop, Framing
from zbvideo.io.decode import CHROMA_LOCATIONS
from zbvideo.presets import _choice_names, _string
from zbvideo.settings import DEFAULT_INTERP, DEFAULT_LAMBDA, Correction, parse_size
from zbvideo.warp import Interp

if TYPE_CHECKING:
    from zbvideo.keyframes import Keyframes

__all__ = ["ON_CORRUPT", "OPTIONS", "JobOption", "JobSpec", "VideoOptions",
           "color_from_settings", "correction_from_settings", "job_from_settings",
           "plan_auto_lambda"]

#: Values of ``on_corrupt`` (``--on-corrupt``).
ON_CORRUPT = ("abort", "skip")


@dataclass(frozen=True)
class VideoOptions:
    """Options of a video job other than the geometry.

    Parameters
    ----------
    codec : str, optional
        Encoder name (``libx264``, ``libx265``, ``libsvtav1``, ``libvpx-vp9``,
        ``prores_ks``, ``ffv1`` ...); default: the input's family
        (:func:`~zbvideo.io.encode.default_encoder`).
    crf : int, optional
        Quality (default per encoder, see :mod:`zbvideo.io.encode`).
    encoder_preset : str, optional
        Encoder speed preset (vp9: deadline; prores: profile).
    pix_fmt : str, optional
        Output pixel format (default: the input's, or the closest lossless one).
    null : bool
        Decode and correct, write nothing (like ``ffmpeg -f null``).
    quiet : bool
        No progress bar. Warnings (something of the input not kept) still go
        to stderr, and to the summary.
    overwrite : bool
        Replace an existing output (never the input).
    on_corrupt : {"abort", "skip"}
        Corrupt frame policy.
    chroma_location : str, optional
        Chroma siting to assume instead of the file's (``left``, ``center``,
        ``topleft`` ...).
    encoder_threads : int
        Encoder threads (0: the encoder's choice).
    queue_size : int
        Capacity of each inter-stage queue (frames).
    copy_streams : bool
        Copy the input's other streams (audio, subtitles, data).
    color : ColorOptions
        Resampling in signal or linear light, OCIO config and colour space
        (see :mod:`zbvideo.color`).
    float_maps : bool
        Remap through float32 maps, faster with OpenCV 5 but not guaranteed
        bit-identical across CPUs (see :class:`~zbvideo.io.frames.FrameWarper`).
    keyframes : Keyframes, optional
        λ over time (``--keyframes``); the grids then follow it frame by frame
        (:class:`~zbvideo.keyframes.GridSchedule`).
    """

    codec: str | None = None
    crf: int | None = None
    encoder_preset: str | None = None
    pix_fmt: str | None = None
    null: bool = False
    quiet: bool = False
    overwrite: bool = False
    on_corrupt: str = "abort"
    chroma_location: str | None = None
    encoder_threads: int = 0
    queue_size: int = 4
    copy_streams: bool = True
    color: ColorOptions = field(default_factory=ColorOptions)
    keyframes: Keyframes | None = None
    float_maps: bool = False

    def __post_init__(self) -> None:
        if self.on_corrupt not in ON_CORRUPT:
            raise InvalidArgumentError(
                f"on_corrupt {self.on_corrupt!r} is not 'abort' or 'skip'")
        if self.queue_size < 1:
            raise InvalidArgumentError(f"queue_size {self.queue_size} must be ≥ 1")
        if self.encoder_threads < 0:
            raise InvalidArgumentError(f"encoder_threads {self.encoder_threads} must be ≥ 0")


# -- the job options ------------------------------------------------------------------------------
def _opt_bool(value: object, where: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{where} must be true or false, not {value!r}")
    return value


def _opt_parsed(parse: Callable[[str], object], example: str) -> Callable[[object, str], str]:
    """A string in the command line's form, checked by the flag's own parser."""
    def check(value: object, where: str) -> str:
        text = _string(value, where)
        try:
            parse(text)
        except InvalidArgumentError as exc:
            raise ConfigError(f"{where}: {exc} (e.g. {example})") from None
        return text

    return check


@dataclass(frozen=True)
class JobOption:
    """One job option: its settings key, command-line flag and value check.

    Attributes
    ----------
    key : str
        Settings and batch job key; for ``group="video"`` also the
        :class:`VideoOptions` field it sets (for ``"color"``, the
        :class:`~zbvideo.color.options.ColorOptions` field).
    flag : str
        The command-line flag (``--pix-fmt``).
    group : {"geometry", "video", "color"}
        Where it applies (and which argument group of the CLI lists it).
    help : str
        The flag's help text.
    check : callable
        ``check(value, where) -> value``: validates a batch job value,
        raising :class:`~zbvideo.errors.ConfigError` prefixed with ``where``.
    metavar : str, optional
        The flag's value name.
    choices : tuple of str, optional
        The allowed values (the flag's choices).
    const : bool, optional
        For an on/off option, the value the flag sets (its default is the
        field's default).
    type : callable, optional
        Parses the flag's text (e.g. ``int``); default: the text as is.
    nargs : int, optional
        How many values the flag takes (default one); its value is then a list.
    """

    key: str
    flag: str
    group: str
    help: str
    check: Callable[[object, str], Any]
    metavar: str | tuple[str, ...] | None = None
    choices: tuple[str, ...] | None = None
    const: bool | None = None
    type: Callable[[str], Any] | None = None
    nargs: int | None = None


def _opt_names(what: str, example: str, focal: bool = False) -> Callable[[object, str], list[Any]]:
    """Two non-empty strings (a maker and a model), as a list; with ``focal``, optionally a
    third item, the focal length in mm (a batch job's ``focal_mm`` needs ``sensor_mm``)."""
    def check(value: object, where: str) -> list[Any]:
        ok = isinstance(value, list | tuple) and len(value) in ((2, 3) if focal else (2,))
        ok = ok and all(isinstance(v, str) and v.strip() for v in value[:2])  # type: ignore[index]
        if ok and len(value) == 3:  # type: ignore[arg-type]
            f = value[2]  # type: ignore[index]
            ok = isinstance(f, int | float) and not isinstance(f, bool) and f > 0
        if not ok:
            third = " (and optionally the focal length in mm)" if focal else ""
            raise ConfigError(f"{where} must be two strings, the {what}'s maker and model"
                              f"{third} (e.g. {example}), not {value!r}")
        return list(value)  # type: ignore[arg-type]

    return check


def _options(*rows: JobOption) -> dict[str, JobOption]:
    return {o.key: o for o in rows}


#: Every job option that is not a preset setting (``zbvideo correct``'s flags and batch
#: job keys), by key. Stills take ``size``, ``crop`` and the colour keys.
OPTIONS: dict[str, JobOption] = _options(
    JobOption("size", "--size", "geometry", "output size (default: the input's)",
              _opt_parsed(parse_size, 'size = "1920x1080"'), metavar="WxH"),
    JobOption("crop", "--crop", "geometry",
              "output only this rectangle of the corrected picture (pixels)",
              _opt_parsed(Crop.parse, 'crop = "0,0,1920,1080"'), metavar="X,Y,W,H"),
    JobOption("lensfun", "--lensfun", "geometry",
              "correct the lens as lensfun's database describes it (pip install "
              "'zbvideo[lensfun]'; 'zbvideo lenses search' lists them); the focal length "
              "from --focal-mm (a prime lens's own without it)",
              _opt_names("lens", 'lensfun = ["Canon", "Canon EF-S 10-22mm f/3.5-4.5 USM", 10]',
                         focal=True),
              metavar=("MAKER", "MODEL"), nargs=2),
    JobOption("lensfun_camera", "--lensfun-camera", "geometry",
              "the camera of --lensfun, for its crop factor (default: the sensor the lens was "
              "calibrated on)",
              _opt_names("camera", 'lensfun_camera = ["Canon", "Canon EOS 7D"]'),
              metavar=("MAKER", "MODEL"), nargs=2),
    JobOption("pix_fmt", "--pix-fmt", "video",
              "output pixel format (default: the input's, or the closest lossless)",
              _string, metavar="FMT"),
    JobOption("on_corrupt", "--on-corrupt", "video",
              "a damaged frame stops the job (abort, default) or is dropped (skip)",
              _choice_names(ON_CORRUPT), choices=ON_CORRUPT),
    JobOption("chroma_location", "--chroma-location", "video",
              "chroma siting to assume instead of the file's",
              _choice_names(CHROMA_LOCATIONS[1:]), metavar="LOC",
              choices=CHROMA_LOCATIONS[1:]),  # not "unspecified"
    JobOption("float_maps", "--float-maps", "video",
              "remap through float maps: faster, but the output may differ across CPUs; the "
              "default fixed-point maps give pinnable checksums",
              _opt_bool, const=True),
    JobOption("copy_streams", "--no-copy-streams", "video",
              "leave out audio, subtitle and data streams", _opt_bool, const=False),
    JobOption("resample_in", "--resample-in", "color",
              "interpolate the decoded code values (signal, default, fastest) or linear light "
              "through OpenColorIO, converted back to the input's encoding (linear: keeps "
              "fine bright detail, HDR highlights)",
              _choice_names(RESAMPLE_MODES), choices=RESAMPLE_MODES),
    JobOption("ocio_config", "--ocio-config", "color",
              "OpenColorIO config (file or ocio:// name; default $OCIO, else the built-in "
              "studio config)", _string, metavar="FILE"),
    JobOption("ocio_colorspace", "--ocio-colorspace", "color",
              "the input's OCIO colour space, instead of the one its colour tags name (e.g. a "
              "log camera space tagged as BT.709)", _string, metavar="NAME"),
)

#: The preset settings that are video options (the presets' ``[encoder]`` table).
_ENCODER_FIELDS = ("codec", "crf", "encoder_preset")


# -- settings → job ------------------------------------------------------------------------------
@dataclass(frozen=True)
class JobSpec:
    """What one job does: the geometry and the video options.

    Attributes
    ----------
    correction : Correction
        The geometry.
    options : VideoOptions
        Codec, quality, colour and keyframes (a still job uses ``options.color``).
    """

    correction: Correction
    options: VideoOptions

    @property
    def color(self) -> ColorOptions:
        """The colour options (stills and video)."""
        return self.options.color

    @property
    def keyframes(self) -> Keyframes | None:
        """λ over time, when the settings name a keyframe file."""
        return self.options.keyframes


def correction_from_settings(s: Mapping[str, Any]) -> Correction:
    """The :class:`Correction` of flat settings (missing ones take their defaults).

    Reads the preset settings (typed), ``size`` and ``crop`` (text forms) and
    loads the ``lens`` calibration (with ``lens_model``) when one is named.

    Raises
    ------
    InvalidArgumentError
        If the values are inconsistent (e.g. two ways of giving the focal length).
    InputFileError
        If the lens calibration cannot be read.
    """
    cam = CameraSpec(
        hfov=s.get("hfov"), vfov=s.get("vfov"), dfov=s.get("dfov"),
        # With --lensfun, focal_mm is the lens's focal length (its database entry's key).
        focal_mm=None if s.get("lensfun") else s.get("focal_mm"), sensor_mm=s.get("sensor_mm"),
        focal_px=s.get("focal_px"), focal_35mm=s.get("focal_35mm"),
        principal=s.get("principal"), pixel_aspect=s.get("pixel_aspect"),
    )
    if "lambda_at" in s:
        lam = s["lambda_at"]
    elif s.get("lambda") == "auto":
        lam = LambdaField.constant(DEFAULT_LAMBDA)  # planned later (plan_auto_lambda)
    else:
        lam = LambdaField.constant(s.get("lambda", DEFAULT_LAMBDA))
    lens = None
    if s.get("lens"):
        from zbvideo.io.calibration import load_calibration

        lens = load_calibration(s["lens"], s.get("lens_model"))
    if s.get("lensfun"):
        lens = _lensfun_lens(s)
    elif s.get("lensfun_camera"):
        raise InvalidArgumentError("--lensfun-camera gives the camera of --lensfun MAKER MODEL: "
                                   "give the lens too, or drop it")
    return Correction(
        camera=cam,
        lam=lam,
        framing=Framing(s["framing"]) if s.get("framing") else None,
        zoom=float(s.get("zoom", 1.0)),
        interp=Interp(s.get("interp", DEFAULT_INTERP.value)),
        out_size=parse_size(s["size"]) if s.get("size") else None,
        crop=Crop.parse(s["crop"]) if s.get("crop") else None,
        lens=lens,
        mu=None if s.get("lambda") == "auto" else s.get("mu"),
        profile=s.get("profile", "eq1"),
    )


def _lensfun_lens(s: Mapping[str, Any]) -> Calibration:
    """The lensfun calibration the settings name (``lensfun``, ``lensfun_camera``, ``focal_mm``).

    Raises
    ------
    InvalidArgumentError
        With another way of giving the lens or the field of view, or as
        :func:`zbvideo.lensdb.lensfun_calibration` (unknown or ambiguous names, no
        focal length for a zoom, lensfunpy missing).
    """
    if s.get("lens"):
        raise InvalidArgumentError("--lens FILE and --lensfun MAKER MODEL both give the lens: "
                                   "keep only one")
    given = [f"--{k.replace('_', '-')}" for k in ("hfov", "vfov", "dfov", "focal_px",
                                                  "focal_35mm", "sensor_mm") if s.get(k)]
    if given:
        raise InvalidArgumentError(
            f"--lensfun gives the field of view from lensfun's database and the focal length "
            f"in mm: drop {', '.join(given)} (give --focal-mm MM for a zoom lens)")
    from zbvideo.lensdb import lensfun_calibration

    maker, model, *rest = s["lensfun"]
    focal = s.get("focal_mm")
    if rest and focal is not None and float(rest[0]) != float(focal):
        raise InvalidArgumentError(f"--lensfun names the focal length {rest[0]} mm and "
                                   f"--focal-mm {focal}: give only one")
    camera = tuple(s["lensfun_camera"]) if s.get("lensfun_camera") else None
    return lensfun_calibration(maker, model, focal if focal is not None else
                               (float(rest[0]) if rest else None), camera)  # type: ignore[arg-type]


def color_from_settings(s: Mapping[str, Any]) -> ColorOptions:
    """The :class:`~zbvideo.color.options.ColorOptions` of the colour keys of ``s``."""
    return ColorOptions(**{k: s[k] for k, o in OPTIONS.items()
                           if o.group == "color" and s.get(k) is not None})


def plan_auto_lambda(correction: Correction, input: str | Path, mu: float | None = None
                     ) -> tuple[Correction, Keyframes | None]:
    """``lambda = "auto"``: plan λ for ``input`` (:func:`zbvideo.plan.plan_clip`).

    Returns
    -------
    correction : Correction
        With the planned field when λ does not change over time (one grid set).
    keyframes : Keyframes or None
        The planned keys when it does (video only).
    """
    from dataclasses import replace

    from zbvideo.plan import plan_clip
    from zbvideo.progress import warn

    res = plan_clip(input, correction, mu=mu)
    for note in res.evidence.warnings:  # e.g. a missing lens: one line each
        warn(note)
    static = res.static_field
    if static is not None:
        return replace(correction, lam=static), None
    return correction, res.keyframes


def job_from_settings(s: Mapping[str, Any], *, input: str | Path | None = None,
                      null: bool = False, quiet: bool = False,
                      overwrite: bool = False) -> JobSpec:
    """The job that merged settings describe (what ``zbvideo correct`` and batch run).

    Parameters
    ----------
    s : mapping
        Flat settings: keys of :data:`zbvideo.presets.SETTINGS` (typed) and of
        :data:`OPTIONS` (text forms); a missing key takes its default.
    input : path, optional
        The job's input: a still picture refuses keyframes (checked before
        the keyframe file is read).
    null, quiet, overwrite : bool
        The run's :class:`VideoOptions` of the same names.

    Returns
    -------
    JobSpec
        The correction and the video options; the keyframe file, when named,
        is read and validated here, before any output.

    Raises
    ------
    ConfigError, InvalidArgumentError, InputFileError
        For a bad keyframe or lens file, or inconsistent settings.
    """
    kf = None
    if s.get("lambda") == "auto" and (s.get("keyframes") or "lambda_at" in s):
        raise InvalidArgumentError('lambda = "auto" plans λ from the input: drop '
                                   f"{'lambda_at' if 'lambda_at' in s else 'keyframes'}")
    if s.get("keyframes"):
        if input is not None and Path(input).is_file():
            from zbvideo.io.probe import is_still_image

            if is_still_image(input):
                raise InvalidArgumentError(
                    "keyframes vary λ over time and apply to video, not to a still "
                    "picture; give one λ (--lambda or --lambda-at; lambda or lambda_at in a "
                    "preset or job)", filename=input)
        from zbvideo.keyframes import Keyframes

        kf = Keyframes.load(s["keyframes"])
    correction = correction_from_settings(s)
    if s.get("lambda") == "auto" and input is not None:
        correction, kf = plan_auto_lambda(correction, input, s.get("mu"))
    video = {k: s[k] for k, o in OPTIONS.items() if o.group == "video" and s.get(k) is not None}
    video.update({k: s[k] for k in _ENCODER_FIELDS if s.get(k) is not None})
    options = VideoOptions(null=null, quiet=quiet, overwrite=overwrite, keyframes=kf,
                           color=color_from_settings(s), **video)
    return JobSpec(correction, options)
