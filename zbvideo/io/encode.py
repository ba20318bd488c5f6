"""Encoder choice (codec per input family, quality, pixel format, HDR tags) and the output file.

Defaults (:data:`ENCODER_DEFAULTS`), chosen as the values users of each
encoder reach for when the aim is "looks like the source":

============  ===========  =====  ==============  =====================================
input codec   encoder      crf    preset          notes
============  ===========  =====  ==============  =====================================
h264          libx264      18     medium          x264's "visually lossless" point
hevc          libx265      20     medium          ≈ x264 crf 18 quality (x265 default 28)
av1           libsvtav1    28     8               SVT-AV1 preset 0–13 (8: balanced)
vp9           libvpx-vp9   31     good            constant quality (``b:v 0``), row-mt,
                                                  cpu-used 4; Google's 1080p figure
prores        prores_ks    —      (same profile)  quality by profile; no crf
ffv1          ffv1         —      —               lossless (level 3, slice CRCs)
other         libx264      18     medium          (or ffv1 for alpha / > 10-bit input)
============  ===========  =====  ==============  =====================================

``--crf`` / ``--encoder-preset`` override crf and preset (for vp9 the preset
is libvpx's ``deadline``: good, best, realtime). The output pixel format is the
input's when the encoder takes it, otherwise the closest one that loses
nothing (more bits, less subsampling); if every choice loses something, bit
depth or chroma losses are reported as warnings and losing alpha is an error.

HDR: mastering display colour volume and content light level, read from the
first decoded frame, are passed to the encoders that can write them into the
bitstream (libx265 ``master-display``/``max-cll``, libsvtav1
``mastering-display``/``content-light``), so the decoded output frames carry
them again; other encoders get a warning naming what is lost.

The output file: :func:`open_video_output` opens the container with the
video stream and the copied streams (:mod:`zbvideo.io.streams`) and returns a
:class:`VideoOutput` to encode frames into. It holds the encoders' and
muxers' quirks: FFV1 stores the pixel aspect from each frame (frames then go
through a ``setsar`` filter), the stream's own pixel aspect is set for the muxer
(:mod:`zbvideo.io.avfields`: Matroska's display size; VP9, ProRes and AV1 have no
field for it, so only the container keeps it, else a warning), the display
matrix goes on the stream, and a muxer that refuses the header while the
output holds data or attachment streams is retried once without them.
"""

from __future__ import annotations

import errno
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zbvideo.errors import EncodeError, InvalidArgumentError
from zbvideo.io.avfields import set_stream_sample_aspect
from zbvideo.io.frames import SUPPORTED_FORMATS, FrameFormat, frame_format
from zbvideo.io.hdr import HdrMetadata
from zbvideo.io.output import output_format
from zbvideo.io.streams import add_copy_streams, copy_metadata, timecode_of

if TYPE_CHECKING:
    from zbvideo.io.decode import VideoSource

__all__ = [
    "CRF_RANGES",
    "ENCODER_DEFAULTS",
    "ENCODER_MAX_SIZE",
    "ENCODER_PRESETS",
    "EncoderDefaults",
    "EncoderSettings",
    "StartShift",
    "VideoOutput",
    "check_encoder",
    "choose_pix_fmt",
    "default_encoder",
    "encode_error",
    "encoder_settings",
    "open_video_output",
    "start_shift",
]


@dataclass(frozen=True)
class EncoderDefaults:
    """Default quality of one encoder.

    Attributes
    ----------
    crf : int or None
        Constant rate factor (None: the encoder has none).
    preset : str or None
        Speed preset (None: the encoder has none).
    options : dict of str to str
        Fixed options passed to the encoder.
    """

    crf: int | None
    preset: str | None
    options: dict[str, str] = field(default_factory=dict)


#: Encoder per input codec family.
FAMILY_ENCODER: dict[str, str] = {
    "h264": "libx264",
    "hevc": "libx265",
    "av1": "libsvtav1",
    "vp9": "libvpx-vp9",
    "prores": "prores_ks",
    "ffv1": "ffv1",
}

#: Defaults per encoder (see the module docstring for the reasons).
ENCODER_DEFAULTS: dict[str, EncoderDefaults] = {
    "libx264": EncoderDefaults(18, "medium"),
    "libx265": EncoderDefaults(20, "medium"),
    "libsvtav1": EncoderDefaults(28, "8"),
    "libvpx-vp9": EncoderDefaults(31, "good", {"b": "0", "row-mt": "1", "cpu-used": "4"}),
    "prores_ks": EncoderDefaults(None, None),
    "ffv1": EncoderDefaults(None, None, {"level": "3", "slicecrc": "1", "g": "1"}),
}

_PRORES_PROFILES = {"proxy", "lt", "standard", "hq", "4444", "4444xq"}

_X26X_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow",
                 "slower", "veryslow", "placebo")

#: ``--encoder-preset`` values each encoder takes (vp9: libvpx's deadline; prores: profile).
ENCODER_PRESETS: dict[str, tuple[str, ...]] = {
    "libx264": _X26X_PRESETS,
    "libx265": _X26X_PRESETS,
    "libsvtav1": tuple(str(i) for i in range(14)),
    "libvpx-vp9": ("good", "best", "realtime"),
    "prores_ks": tuple(sorted(_PRORES_PROFILES)),
    "ffv1": (),
}

#: ``--crf`` range (inclusive) of each encoder that has one.
CRF_RANGES: dict[str, tuple[int, int]] = {
    "libx264": (0, 51),
    "libx265": (0, 51),
    "libsvtav1": (0, 63),
    "libvpx-vp9": (0, 63),
    "libaom-av1": (0, 63),
}

#: Largest ``(width, height)`` each encoder opens (x264, SVT-AV1, libvpx refuse more).
ENCODER_MAX_SIZE: dict[str, tuple[int, int]] = {
    "libx264": (16384, 16384),
    "libsvtav1": (16384, 8704),
    "libvpx-vp9": (16384, 16384),
}

#: Muxers that store a stream's pixel aspect (MP4/MOV ``pasp`` from the codec parameters,
#: Matroska/WebM display size from the stream's own field).
_SAR_CONTAINERS = ("matroska", "webm", "mp4", "mov", "nut", "avi")

#: Encoders whose bitstream states the pixel aspect for the whole stream (readers take it
#: from the decoder whatever the container says).
_SAR_IN_BITSTREAM = ("libx264", "libx265")

#: Encoders that need whole chroma samples: width and height divisible by the subsampling.
_WHOLE_CHROMA = ("libx264", "libx265")


def default_encoder(input_codec: str, fmt: FrameFormat) -> str:
    """The encoder to use when none is asked for.

    Parameters
    ----------
    input_codec : str
        The input stream's codec name (``"h264"``, ``"hevc"`` ...).
    fmt : FrameFormat
        The input's pixel format.
    """
    if input_codec in FAMILY_ENCODER:
        return FAMILY_ENCODER[input_codec]
    if fmt.has_alpha or fmt.bits > 10 or fmt.is_rgb:
        return "ffv1"
    return "libx264"


def _loss(src: FrameFormat, dst: FrameFormat) -> list[str]:
    """What converting ``src`` samples to ``dst`` loses, in words (empty: nothing)."""
    out = []
    if dst.bits < src.bits:
        out.append(f"bit depth {src.bits} → {dst.bits}")
    if dst.sub_x > src.sub_x or dst.sub_y > src.sub_y or (dst.is_gray and not src.is_gray):
        out.append("chroma resolution" if not dst.is_gray else "colour (gray output)")
    if src.has_alpha and not dst.has_alpha:
        out.append("alpha")
    if src.is_rgb != dst.is_rgb and not dst.is_gray:
        out.append("RGB ↔ YUV colour conversion")
    return out


def choose_pix_fmt(encoder_formats: list[str], src: FrameFormat) -> tuple[str, list[str]]:
    """The output pixel format for an input format and what the choice loses.

    Parameters
    ----------
    encoder_formats : list of str
        Pixel formats the encoder takes (empty: any, e.g. rawvideo).
    src : FrameFormat
        The input's format.

    Returns
    -------
    (str, list of str)
        The format, and the losses (empty when nothing is lost).
    """
    if not encoder_formats or src.name in encoder_formats:
        return src.name, []
    best: tuple[tuple, str, list[str]] | None = None
    for name in encoder_formats:
        if name not in SUPPORTED_FORMATS:
            continue
        dst = frame_format(name)
        losses = _loss(src, dst)
        # Rank: fewest losses; then no alpha/bits/chroma surplus; then same family.
        key = (
            ("alpha" in losses) * 100 + len(losses),
            (0, dst.bits - src.bits) if dst.bits >= src.bits else (1, src.bits - dst.bits),
            (src.sub_x * src.sub_y) - (dst.sub_x * dst.sub_y),
            int(dst.has_alpha != src.has_alpha),
            int(dst.is_rgb != src.is_rgb),
            int(dst.full_range != src.full_range),
            name,
        )
        if best is None or key < best[0]:
            best = (key, name, losses)
    if best is None:
        raise InvalidArgumentError(
            f"the encoder takes none of the pixel formats zbvideo handles "
            f"({', '.join(encoder_formats[:8])} ...)"
        )
    return best[1], best[2]


@dataclass(frozen=True)
class EncoderSettings:
    """Everything needed to open the video encoder.

    Attributes
    ----------
    encoder : str
        FFmpeg encoder name (``"libx264"`` ...).
    pix_fmt : str
        Output pixel format.
    options : dict of str to str
        Encoder options (crf, preset, x265-params ...).
    crf : int or None
        The quality actually used.
    preset : str or None
        The preset actually used.
    warnings : tuple of str
        Things the choice loses, to show the user.
    """

    encoder: str
    pix_fmt: str
    options: dict[str, str]
    crf: int | None
    preset: str | None
    warnings: tuple[str, ...] = ()


def encoder_settings(
    encoder: str,
    src: FrameFormat,
    *,
    crf: int | None = None,
    preset: str | None = None,
    pix_fmt: str | None = None,
    hdr: HdrMetadata | None = None,
    prores_profile: str | None = None,
    threads: int = 0,
) -> EncoderSettings:
    """Resolve the encoder's options for one job.

    Parameters
    ----------
    encoder : str
        FFmpeg encoder name.
    src : FrameFormat
        The input's pixel format.
    crf : int, optional
        Quality override.
    preset : str, optional
        Speed preset override.
    pix_fmt : str, optional
        Output pixel format asked for (else chosen by :func:`choose_pix_fmt`).
    hdr : HdrMetadata, optional
        Static HDR metadata to write.
    prores_profile : str, optional
        Input ProRes profile name (``"HQ"``, ``"4444"`` ...), kept for prores_ks.
    threads : int
        Encoder threads (0: the encoder's choice). FFV1 output is bit-exact
        whatever the thread count.

    Raises
    ------
    InvalidArgumentError
        Unknown encoder, a crf/preset the encoder lacks, a pixel format it does
        not take, or an output that would lose alpha.
    """
    import av

    try:
        codec = av.codec.Codec(encoder, "w")
    except Exception:
        raise InvalidArgumentError(
            f"encoder {encoder!r} is not available in this FFmpeg build; try libx264, libx265, "
            "libsvtav1, libvpx-vp9, prores_ks or ffv1"
        ) from None
    if codec.type != "video":
        raise InvalidArgumentError(f"{encoder!r} is not a video encoder")
    formats = [f.name for f in (codec.video_formats or [])]
    defaults = ENCODER_DEFAULTS.get(encoder, EncoderDefaults(None, None))
    warnings: list[str] = []
    if pix_fmt is not None:
        if formats and pix_fmt not in formats:
            raise InvalidArgumentError(
                f"--pix-fmt {pix_fmt}: {encoder} does not take it; it takes {', '.join(formats)}"
            )
        out_fmt = frame_format(pix_fmt)
        losses = _loss(src, out_fmt)
        if losses:
            warnings.append(f"--pix-fmt {pix_fmt} loses {', '.join(losses)} of the "
                            f"{src.name} input")
    else:
        name, losses = choose_pix_fmt(formats, src)
        if "alpha" in losses:
            raise InvalidArgumentError(
                f"{encoder} cannot keep the alpha of {src.name} input; use --codec ffv1 (.mkv) "
                "or prores_ks (.mov), or pass --pix-fmt to drop alpha on purpose"
            )
        if losses:
            warnings.append(f"{encoder} cannot take {src.name}; encoding {name}, which loses "
                            f"{', '.join(losses)} (choose another --codec to keep it)")
        pix_fmt = name
    opts = dict(defaults.options)
    if encoder == "libvpx-vp9" and "row-mt" in opts:
        opts["threads"] = str(threads) if threads else opts.get("threads", "0")
    _check_crf(encoder, crf)
    use_crf = crf if crf is not None else defaults.crf
    if use_crf is not None:
        opts["crf"] = str(use_crf)
    _check_preset(encoder, preset)
    use_preset = preset if preset is not None else defaults.preset
    if use_preset is not None:
        if encoder == "libvpx-vp9":
            opts["deadline"] = use_preset
        elif encoder == "prores_ks":
            opts["profile"] = use_preset
        else:
            opts["preset"] = use_preset
    if encoder == "prores_ks" and preset is None and prores_profile:
        prof = prores_profile.lower().replace(" ", "")
        if prof in _PRORES_PROFILES:
            opts["profile"] = prof
            use_preset = prof
    if encoder == "prores_ks" and use_preset is not None and use_preset not in _PRORES_PROFILES:
        raise InvalidArgumentError(f"--encoder-preset {use_preset!r} is not a ProRes profile "
                                   f"({', '.join(sorted(_PRORES_PROFILES))})")
    if threads and encoder in ("libx264", "libx265", "ffv1", "prores_ks"):
        opts["threads"] = str(threads)
    if encoder == "libx265":
        params = ["log-level=error"]
        if hdr is not None:
            params += hdr.x265_params()
        opts["x265-params"] = ":".join(params)
    elif encoder == "libsvtav1":
        # SVT-AV1 prints its banner straight to stderr unless told otherwise (errors only).
        os.environ.setdefault("SVT_LOG", "1")
        if hdr is not None and (hdr.has_mastering or hdr.has_cll):
            opts["svtav1-params"] = ":".join(hdr.svtav1_params())
    elif hdr is not None and (hdr.has_mastering or hdr.has_cll):
        lost = [n for n, on in (("mastering display metadata", hdr.has_mastering),
                                ("content light level", hdr.has_cll)) if on]
        warnings.append(f"{encoder} cannot write HDR {' and '.join(lost)}; the output lacks it "
                        "(use --codec libx265 or libsvtav1 to keep it)")
    return EncoderSettings(encoder, pix_fmt, opts, use_crf, use_preset, tuple(warnings))


def _check_crf(encoder: str, crf: int | None) -> None:
    """Refuse a ``--crf`` the encoder lacks or that lies outside its range."""
    if crf is None:
        return
    if isinstance(crf, bool) or not isinstance(crf, int):
        raise InvalidArgumentError(f"--crf {crf!r} is not a whole number")
    rng = CRF_RANGES.get(encoder)
    if rng is None:
        why = {"ffv1": " (lossless)", "prores_ks": " (quality by profile: --encoder-preset)"}
        takes = ", ".join(f"{e} {a}–{b}" for e, (a, b) in CRF_RANGES.items())
        raise InvalidArgumentError(f"--crf does not apply to {encoder}{why.get(encoder, '')}; "
                                   f"drop it, or choose an encoder that has one ({takes})")
    lo, hi = rng
    if not lo <= crf <= hi:
        raise InvalidArgumentError(f"--crf {crf} is outside {encoder}'s range {lo}–{hi}: give a "
                                   f"value from {lo} (best) to {hi}")


def _check_preset(encoder: str, preset: str | None) -> None:
    """Refuse an ``--encoder-preset`` the encoder does not take (the message lists its own)."""
    if preset is None or encoder not in ENCODER_PRESETS:
        return
    allowed = ENCODER_PRESETS[encoder]
    if not allowed:
        raise InvalidArgumentError(f"--encoder-preset does not apply to {encoder} (it has no "
                                   "presets): drop it")
    if preset not in allowed:
        what = {"libvpx-vp9": "deadline", "prores_ks": "profile"}.get(encoder, "preset")
        raise InvalidArgumentError(f"--encoder-preset {preset!r} is not a {encoder} {what}; "
                                   f"give one of {', '.join(allowed)}")


def check_encoder(encoder: str, src: FrameFormat, size: tuple[int, int], *,
                  crf: int | None = None, preset: str | None = None,
                  pix_fmt: str | None = None) -> EncoderSettings:
    """Check before any work that the encoder will open: settings, pixel format and size.

    Parameters
    ----------
    encoder : str
        FFmpeg encoder name.
    src : FrameFormat
        The input's pixel format.
    size : (int, int)
        The output's ``(width, height)``, pixels.
    crf, preset, pix_fmt
        As for :func:`encoder_settings`.

    Returns
    -------
    EncoderSettings
        The settings as :func:`encoder_settings` resolves them (without HDR metadata).

    Raises
    ------
    InvalidArgumentError
        An unknown encoder, a crf outside its range (or for an encoder without
        one), a preset it lacks, a pixel format it does not take, a size beyond
        its limit, or an odd size its chroma subsampling cannot hold.
    """
    enc = encoder_settings(encoder, src, crf=crf, preset=preset, pix_fmt=pix_fmt)
    w, h = size
    cap = ENCODER_MAX_SIZE.get(encoder)
    if cap is not None and (w > cap[0] or h > cap[1]):
        raise InvalidArgumentError(
            f"{encoder} encodes pictures of at most {cap[0]}x{cap[1]} px, not {w}x{h}; give a "
            "smaller --size or --crop, or another --codec (libx265, ffv1)")
    if encoder in _WHOLE_CHROMA and enc.pix_fmt in SUPPORTED_FORMATS:
        fmt = frame_format(enc.pix_fmt)
        for name, n, sub in (("width", w, fmt.sub_x), ("height", h, fmt.sub_y)):
            if n % sub:
                even = n + sub - n % sub
                raise InvalidArgumentError(
                    f"the output {name} {n} is not a multiple of {sub}, which {encoder} needs "
                    f"for {enc.pix_fmt}: give an even --size (e.g. "
                    f"{even if name == 'width' else w}x{even if name == 'height' else h}) or a "
                    "4:4:4 --pix-fmt (e.g. yuv444p)")
    return enc


# -- the output file ---------------------------------------------------------------------------
def encode_error(target: Path | None, exc: BaseException, where: str) -> EncodeError:
    """The EncodeError for a failure ``while {where}`` writing ``target`` (a full disk said so)."""
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        return EncodeError(f"no space left on the device while {where}; "
                           "nothing was written under the output name", filename=target)
    return EncodeError(f"encoding failed while {where}: {exc}; "
                       "nothing was written under the output name", filename=target)


def _side_bytes(frame: Any, name: str) -> bytes | None:
    """A frame's side data of one type (``"DISPLAYMATRIX"`` ...) as bytes, or None."""
    import av

    key = getattr(av.sidedata.sidedata.Type, name)
    sd = frame.side_data.get(key)
    return None if sd is None else bytes(sd)


class _SarTagger:
    """Sets the sample aspect ratio of frames (a one-filter ``setsar`` graph, built lazily)."""

    def __init__(self, sar: Fraction) -> None:
        self.sar = sar
        self.graph: Any = None

    def __call__(self, frame: Any) -> Any:
        import av.filter

        if self.graph is None:
            g = av.filter.Graph()
            src = g.add_buffer(width=frame.width, height=frame.height, format=frame.format,
                               time_base=frame.time_base or Fraction(1, 1000))
            ss = g.add("setsar", f"{self.sar.numerator}/{self.sar.denominator}")
            sink = g.add("buffersink")
            src.link_to(ss)
            ss.link_to(sink)
            g.configure()
            self.graph = g
        self.graph.push(frame)
        return self.graph.pull()


@dataclass(frozen=True)
class StartShift:
    """How far every stream's timestamps are moved so that none starts before 0.

    Attributes
    ----------
    seconds : Fraction
        The shift, seconds (> 0): minus the earliest start of the streams written.
    video : int
        The shift in the video's time base (ticks added to each frame's pts).
    copied : dict of int to int
        Input stream index → the shift in that stream's time base (added to each
        copied packet's pts and dts).
    """

    seconds: Fraction
    video: int
    copied: dict[int, int]


def start_shift(source: VideoSource, first_pts: int | None,
                copied: list[Any]) -> StartShift | None:
    """The shift that starts the output at 0 when the input starts before 0, else None.

    No output container zbvideo writes shows a picture before time 0: MP4 and MOV keep
    negative timestamps but their edit list hides every frame before 0, and Matroska's
    cluster timestamps are unsigned (FFmpeg's muxer moves every stream on by itself).
    So, as ``ffmpeg`` does, every stream is moved by the same amount: all frames are
    kept and the streams stay in sync.

    Parameters
    ----------
    source : VideoSource
        The input.
    first_pts : int or None
        The first decoded video frame's pts, in the video's time base.
    copied : list of av.stream.Stream
        The input streams copied into the output (their ``start_time`` counts).
    """
    starts: list[Fraction] = []
    if first_pts is not None:
        starts.append(first_pts * source.time_base)
    for st in copied:
        if st.start_time is not None and st.time_base:
            starts.append(st.start_time * Fraction(st.time_base))
    if not starts or min(starts) >= 0:
        return None
    shift = -min(starts)
    return StartShift(shift, round(shift / source.time_base),
                      {st.index: round(shift / Fraction(st.time_base)) for st in copied
                       if st.time_base})


def _negative_start_reason(muxer: str) -> str:
    """Why an output of ``muxer`` starts at 0 s (said when an input starts before 0 s)."""
    if "matroska" in muxer or "webm" in muxer:
        return ("Matroska cluster times are unsigned, and FFmpeg's Matroska muxer moves "
                "times below 0 s up to 0 s itself")
    if any(n in muxer for n in ("mp4", "mov")):
        return f"in a {muxer} output the edit list would hide every frame before 0 s"
    return f"the {muxer} output is written from 0 s"


class VideoOutput:
    """An open output file: the container, its video stream and the copied streams.

    Made by :func:`open_video_output`. Every method raises
    :class:`~zbvideo.errors.EncodeError` naming the output and what failed.

    Attributes
    ----------
    container : av.container.OutputContainer
        The open container (written to the temporary file).
    stream : av.video.stream.VideoStream
        The encoded video stream.
    copy_map : dict of int to av.stream.Stream
        Input stream index → output stream of each copied stream.
    settings : EncoderSettings
        The encoder's resolved settings.
    streams : list of dict
        One summary entry per input stream: encoded, copied or dropped.
    target : Path or None
        The output's final name (for messages).
    shift : StartShift or None
        How far every stream is moved later because the input starts before 0
        (:func:`start_shift`); None when nothing is moved.
    """

    def __init__(self, container: Any, stream: Any, copy_map: dict[int, Any],
                 settings: EncoderSettings, streams: list[dict[str, Any]],
                 tag_sar: Fraction | None, target: Path | None,
                 shift: StartShift | None = None) -> None:
        self.container = container
        self.stream = stream
        self.copy_map = copy_map
        self.settings = settings
        self.streams = streams
        self.target = target
        self.shift = shift
        self._sar = _SarTagger(tag_sar) if tag_sar is not None else None

    def error(self, exc: BaseException, where: str) -> EncodeError:
        """The EncodeError for ``exc`` raised while ``where``."""
        return encode_error(self.target, exc, where)

    def encode(self, frame: Any, index: int) -> None:
        """Encode and mux frame ``index`` (0-based) of the output."""
        where = f"encoding frame {index} (pts {frame.pts})"
        try:
            if self.shift is not None and frame.pts is not None:
                frame.pts += self.shift.video
            if self._sar is not None:
                frame = self._sar(frame)
            self.container.mux(self.stream.encode(frame))
        except Exception as exc:
            raise self.error(exc, where) from None

    def copy(self, packet: Any) -> None:
        """Mux a packet of a copied stream (packets of streams not copied are dropped)."""
        ost = self.copy_map.get(packet.stream.index)
        if ost is None:
            return
        ticks = 0 if self.shift is None else self.shift.copied.get(packet.stream.index, 0)
        packet.stream = ost
        if ticks:
            if packet.pts is not None:
                packet.pts += ticks
            if packet.dts is not None:
                packet.dts += ticks
        try:
            self.container.mux(packet)
        except Exception as exc:
            raise self.error(exc, f"copying a packet of stream #{ost.index}") from None

    def flush(self) -> None:
        """Drain the encoder's delayed frames into the file."""
        try:
            self.container.mux(self.stream.encode(None))
        except Exception as exc:
            raise self.error(exc, "flushing the encoder") from None

    def finish(self) -> None:
        """Close the container, writing the trailer."""
        try:
            self.container.close()
        except Exception as exc:
            raise self.error(exc, "finishing the file") from None

    def close(self) -> None:
        """Close the container after an error (its own errors are ignored)."""
        try:
            self.container.close()
        except Exception:
            pass  # already failing; the caller removes the temporary file


class _HeaderRejected(Exception):
    """The muxer refused the header; retried once without data streams."""

    def __init__(self, error: EncodeError, had_data: bool) -> None:
        super().__init__(str(error))
        self.error = error
        self.had_data = had_data


def open_video_output(tmp: Path, target: Path | None, source: VideoSource, first: Any, *,
                      width: int, height: int, codec: str | None = None,
                      crf: int | None = None, preset: str | None = None,
                      pix_fmt: str | None = None, threads: int = 0,
                      copy_streams: bool = True,
                      warn: Callable[[str], None] = lambda msg: None) -> VideoOutput:
    """Open the output of a correction: the video stream, then the copied streams.

    Parameters
    ----------
    tmp : Path
        The file to write (the temporary file beside the target).
    target : Path or None
        The output's final name: its extension picks the container; messages name it.
    source : VideoSource
        The input: time base, frame rate, pixel aspect, metadata and the
        streams to copy come from it.
    first : av.VideoFrame
        The first decoded frame: its colour tags, HDR metadata and display
        matrix are kept.
    width, height : int
        The corrected frames' size, pixels.
    codec, crf, preset, pix_fmt, threads
        Encoder choices (:func:`encoder_settings`); ``codec`` defaults to the
        input's family (:func:`default_encoder`).
    copy_streams : bool
        Copy the input's audio, subtitle and data streams.
    warn : callable
        Called with each thing of the input the output cannot keep.

    Raises
    ------
    InvalidArgumentError
        An encoder the container cannot hold, or bad encoder settings.
    EncodeError
        The file cannot be created or its header written.
    """
    s = source
    hdr = HdrMetadata.from_side_data(_side_bytes(first, "MASTERING_DISPLAY_METADATA"),
                                     _side_bytes(first, "CONTENT_LIGHT_LEVEL"))
    encoder = codec or default_encoder(s.codec, s.fmt)
    enc = encoder_settings(
        encoder, s.fmt, crf=crf, preset=preset, pix_fmt=pix_fmt,
        hdr=hdr if (hdr.has_mastering or hdr.has_cll) else None,
        prores_profile=s.profile if s.codec == "prores" else None, threads=threads)
    for w in enc.warnings:
        warn(w)
    args = (tmp, target, s, first, enc, width, height, copy_streams, warn)
    try:
        return _try_open(*args, skip_data=False)
    except _HeaderRejected as rej:
        if not rej.had_data:
            raise rej.error from None
    return _try_open(*args, skip_data=True)


def _try_open(tmp: Path, target: Path | None, s: VideoSource, first: Any, enc: EncoderSettings,
              width: int, height: int, copy_streams: bool, warn: Callable[[str], None],
              skip_data: bool) -> VideoOutput:
    """Open the output with every copyable stream (or without data streams)."""
    import av

    encoder = enc.encoder
    try:
        out = av.open(str(tmp), "w", format=output_format(target or tmp))
    except av.error.FFmpegError as exc:
        raise EncodeError(f"cannot create the output ({exc})", filename=target) from None
    try:
        copy_metadata(dict(s.container.metadata), out)
        rate = s.rate or Fraction(25)
        try:
            vs = out.add_stream(encoder, rate=rate)
        except ValueError as exc:
            raise InvalidArgumentError(
                f"the {out.format.name} container cannot hold {encoder} "
                f"({exc}); choose another --codec or output extension", filename=target) from None
        cc = vs.codec_context
        # PyAV defaults encoders to slice threads; FFmpeg's (and x264's) own default is
        # frame + slice, which for libx264 means frame threads: faster and as ffmpeg does.
        cc.thread_type = "AUTO"
        cc.width = width
        cc.height = height
        cc.pix_fmt = enc.pix_fmt
        cc.time_base = s.time_base
        vs.time_base = s.time_base
        cc.framerate = rate
        warnings: list[str] = []
        cc.sample_aspect_ratio = s.pixel_aspect
        # FFV1 stores the pixel aspect from each frame, which PyAV cannot set
        # directly: frames then go through a setsar filter. The container's own field
        # (Matroska's display size: from the stream, not the codec) is set as ffmpeg does.
        tag_sar = s.pixel_aspect if encoder == "ffv1" and s.pixel_aspect != 1 else None
        if s.pixel_aspect != 1:
            kept = set_stream_sample_aspect(vs, s.pixel_aspect)
            fmt_name = out.format.name
            in_container = fmt_name in ("mp4", "mov") or (kept and fmt_name in _SAR_CONTAINERS)
            if not in_container and encoder == "ffv1":
                warnings.append(f"the {fmt_name} output's track does not get the pixel aspect "
                                f"{s.pixel_aspect}, only its frames do (players reading the "
                                "track show square pixels)")
            elif not in_container and encoder not in _SAR_IN_BITSTREAM:
                warnings.append(f"{encoder} cannot store the pixel aspect {s.pixel_aspect} "
                                f"and the {fmt_name} output holds none; the output shows "
                                "square pixels (use .mkv, .mp4 or .mov, or another --codec)")
        cc.color_primaries = first.color_primaries
        cc.color_trc = first.color_trc
        cc.colorspace = first.colorspace
        cc.color_range = first.color_range
        eopts = dict(enc.options)
        if s.chroma_location_known:
            eopts["chroma_sample_location"] = s.chroma_location
        cc.options = eopts
        dm = _side_bytes(first, "DISPLAYMATRIX")
        if dm is not None and len(dm) >= 36:
            vs.set_display_matrix(list(struct.unpack("<9i", dm[:36])))
        copy_metadata(dict(s.stream.metadata), vs)
        streams: list[dict[str, Any]] = []
        copies = list(s.other_streams) if copy_streams else []
        for st in copies:
            tc = timecode_of(st)
            if tc is not None and "timecode" not in {k.lower() for k in vs.metadata}:
                vs.metadata["timecode"] = tc
        cmap, report = add_copy_streams(out, copies, skip_data=skip_data, video_rate=s.rate)
        shift = start_shift(s, first.pts, [st for st in copies if st.index in cmap])
        if shift is not None:
            warnings.append(
                f"{s.path}: the input starts at {float(-shift.seconds):.3f} s; "
                f"{_negative_start_reason(out.format.name)}, so every stream is moved "
                f"{float(shift.seconds):.3f} s later (all frames kept, streams in sync, as "
                "ffmpeg does)")
        by_index = {r.index: r for r in report}
        for st in s.container.streams:
            if st.index == s.stream.index:
                streams.append({"input_index": st.index, "type": "video", "codec": s.codec,
                                "action": "encoded", "encoder": encoder,
                                "output_index": vs.index})
            elif st.index in by_index:
                r = by_index[st.index]
                streams.append(r.as_dict())
                if r.output_index is None and r.action is None:
                    warnings.append(r.warning())
        try:
            out.start_encoding()
        except Exception as exc:
            err = encode_error(target, exc, "opening the encoder and writing the header")
            had_data = any(str(st.type) in ("data", "attachment") for st in out.streams)
            raise _HeaderRejected(err, had_data and not skip_data) from None
        for w in warnings:
            warn(w)
        return VideoOutput(out, vs, dict(cmap), enc, streams, tag_sar, target, shift)
    except BaseException:
        out.close()
        raise
