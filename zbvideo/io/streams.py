"""Stream copy: audio, subtitle, data (telemetry, timecode) and attachment streams.

Every stream of the input other than the corrected video is copied packet for
packet (no re-encoding) when the output container accepts its codec; a stream
it cannot carry is left out with a warning naming it (index, type, codec, tag,
handler name) and what would keep it. Container and stream metadata (each
stream's ``handler_name`` included) and dispositions are copied too.

Data tracks in MP4 and MOV: FFmpeg's muxer writes a sample description only for
the data tracks it knows (:data:`MUXER_DATA_TAGS`): GoPro's GPMF telemetry
(``gpmd``) in both, QuickTime timecode (``tmcd``) in MOV. Any other data track
would come out unreadable (MOV: a track with an empty sample description, as
``ffmpeg -c copy`` writes it) or is refused (MP4), so it is left out up front,
with a warning, instead of making the muxer drop every data stream. A ``tmcd``
track is copied as a track into MOV (its handler name kept; its frame rate set
with :func:`~zbvideo.io.avfields.set_stream_frame_rate`) unless its timecode is
drop-frame (the muxer would write the copy without that flag); otherwise, and in
other containers, its start timecode travels as the video stream's ``timecode``
tag.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Any

from zbvideo.errors import EncodeError
from zbvideo.io.avfields import set_stream_frame_rate, stream_codec_tag, stream_frame_rate

__all__ = ["MUXER_DATA_TAGS", "CopiedStream", "add_copy_streams", "copy_metadata",
           "describe_stream", "timecode_of"]

#: Data-track tags (fourcc) each MP4-family muxer of FFmpeg writes a sample description
#: for. MOV also takes ``tmcd``; the MP4 tag list has no entry for it (the muxer then
#: writes a new timecode track from the video stream's ``timecode`` tag).
MUXER_DATA_TAGS: dict[str, frozenset[str]] = {
    "mov": frozenset({"gpmd", "tmcd"}),
    **{name: frozenset({"gpmd"}) for name in ("mp4", "3gp", "3g2", "ipod", "ismv", "psp",
                                              "f4v")},
}

#: Metadata keys not copied: they describe the writer or the old file's layout.
SKIP_METADATA = frozenset({"encoder", "duration", "number_of_frames", "number_of_bytes",
                           "_statistics_tags", "_statistics_writing_app",
                           "_statistics_writing_date_utc", "bps"})


@dataclass(frozen=True)
class CopiedStream:
    """Outcome for one input stream.

    Attributes
    ----------
    index : int
        Input stream index.
    type : str
        ``"audio"``, ``"subtitle"``, ``"data"``, ``"attachment"`` ...
    codec : str
        Codec name (or ``"none"``).
    output_index : int or None
        Index in the output, None when the stream was left out.
    reason : str or None
        Why it was left out.
    action : str or None
        ``"timecode"`` when a timecode track became the video's tag; None otherwise
        (copied or dropped, by ``output_index``).
    tag : str or None
        The codec tag (fourcc) of a data or attachment stream, when known.
    handler : str or None
        The stream's handler name (``handler_name`` metadata, trimmed).
    """

    index: int
    type: str
    codec: str
    output_index: int | None
    reason: str | None = None
    action: str | None = None
    tag: str | None = None
    handler: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form (``action``: copied, dropped or timecode)."""
        action = self.action or ("copied" if self.output_index is not None else "dropped")
        d: dict[str, Any] = {"input_index": self.index, "type": self.type, "codec": self.codec,
                             "action": action}
        if self.tag:
            d["tag"] = self.tag
        if self.handler:
            d["handler_name"] = self.handler
        if self.output_index is not None:
            d["output_index"] = self.output_index
        if self.reason:
            d["reason"] = self.reason
        return d

    def label(self) -> str:
        """``#3 (data, bin_data, tag gpmd, "GoPro MET")``: the stream, for messages."""
        parts = [self.type, self.codec]
        if self.tag:
            parts.append(f"tag {self.tag}")
        if self.handler:
            parts.append(f'"{self.handler}"')
        return f"#{self.index} ({', '.join(parts)})"

    def warning(self) -> str:
        """The one-line warning for a stream left out."""
        return f"stream {self.label()} is not copied: {self.reason}"


def describe_stream(stream: Any) -> tuple[str, str]:
    """``(type, codec name)`` of a PyAV stream (``"none"`` for a data track of no codec)."""
    codec = "none"
    cc = getattr(stream, "codec_context", None)
    if cc is not None:
        codec = cc.name
    elif str(stream.type) == "data":
        codec = getattr(stream, "name", None) or "none"  # DataStream: the codec id's name
    else:
        try:
            import av

            codec = av.codec.Codec(stream.codec.name).name if getattr(stream, "codec", None) \
                else "none"
        except Exception:
            codec = "none"
    return str(stream.type), codec


def copy_metadata(src: dict[str, str], dst: Any) -> None:
    """Copy metadata entries (but not writer-specific ones) onto ``dst.metadata``."""
    for k, v in src.items():
        if k.lower() in SKIP_METADATA or k.upper().startswith("DURATION"):
            continue
        dst.metadata[k] = v


def timecode_of(stream: Any) -> str | None:
    """The start timecode a QuickTime ``tmcd`` data stream carries, else None."""
    if str(stream.type) != "data":
        return None
    md = {k.lower(): v for k, v in stream.metadata.items()}
    if "timecode" in md:
        return md["timecode"]
    return None


def handler_of(stream: Any) -> str | None:
    """A stream's handler name (``handler_name`` metadata, trimmed), else None."""
    md = {k.lower(): v for k, v in stream.metadata.items()}
    name = md.get("handler_name", "").strip()
    return name or None


#: Data codecs another container keeps, for the warning (MPEG-TS: KLV telemetry).
_OTHER_HOMES = {"klv": ".ts"}


def _keep_hint(tag: str | None, codec: str, fmt: str) -> str:
    """What output keeps a data track of this tag and codec (for the warning)."""
    keeps = [f".{name}" for name in ("mov", "mp4")
             if name != fmt and tag in MUXER_DATA_TAGS[name]]
    if codec in _OTHER_HOMES and _OTHER_HOMES[codec] != f".{fmt}":
        keeps.append(_OTHER_HOMES[codec])
    if keeps:
        return f"write {' or '.join(keeps)} to keep it"
    return "FFmpeg writes it into neither MP4 nor MOV (the input still holds it)"


def _rejected_up_front(fmt: str, kind: str, tag: str | None, codec: str) -> str | None:
    """Why an MP4-family muxer cannot write this data track, else None."""
    kept = MUXER_DATA_TAGS.get(fmt)
    if kind != "data" or kept is None or tag in kept:
        return None
    what = f"'{tag}' data" if tag else "data without a codec tag"
    if fmt == "mov":
        return (f"FFmpeg's mov muxer writes no sample description for {what} (the track "
                f"would be unreadable); {_keep_hint(tag, codec, fmt)}")
    return f"FFmpeg's {fmt} muxer has no tag for {what}; {_keep_hint(tag, codec, fmt)}"


def _drop_frame(timecode: str) -> bool:
    """Whether a timecode string is drop-frame (``01:00:00;00``, ``01:00:00.00``)."""
    return ";" in timecode or "." in timecode


def _copy_timecode_track(out: Any, s: Any, video_rate: Fraction | None) -> bool:
    """Whether a ``tmcd`` track is copied as a track (MOV, non-drop-frame, rate known).

    FFmpeg's MOV muxer writes a copied track's sample description with no timecode
    flags, so a drop-frame timecode would read back as another time (``01:00:00;00`` at
    29.97 fps as ``00:59:56:12``, as ``ffmpeg -c copy`` writes it); such a timecode goes
    the tag's way, where the muxer sets the flag from the string.
    """
    tc = timecode_of(s)
    if (out.format.name != "mov" or stream_codec_tag(s) != "tmcd" or tc is None
            or _drop_frame(tc)):
        return False
    if (stream_frame_rate(s) or video_rate) is None:
        return False
    # The rate is written through ctypes: confirm the layout on a stream of this output.
    return any(stream_frame_rate(o) is not None for o in out.streams if o.type == "video")


def add_copy_streams(out: Any, streams: list[Any], skip_data: bool = False,
                     video_rate: Fraction | None = None,
                     ) -> tuple[dict[int, Any], list[CopiedStream]]:
    """Add a copy of each stream to an output container.

    Timecode (``tmcd``) data streams are copied as a track into MOV (its handler
    name kept). Elsewhere they are not copied as packets: their start timecode
    travels as the video stream's ``timecode`` tag, from which the MP4 muxer
    writes a new timecode track (and Matroska keeps the tag). Data tracks an
    MP4-family muxer cannot write (:data:`MUXER_DATA_TAGS`) are left out with
    their reason.

    Parameters
    ----------
    out : av.container.OutputContainer
        The output (before its header is written).
    streams : list of av.stream.Stream
        Input streams to copy.
    skip_data : bool
        Leave out data and attachment streams (used when the container
        rejected them as a whole at header time).
    video_rate : Fraction, optional
        The video's frame rate: a copied ``tmcd`` track's rate when its own is unset.

    Returns
    -------
    (dict, list of CopiedStream)
        Map input index → output stream for the streams added, and the outcome
        of every stream (with the reason of those left out).

    Raises
    ------
    EncodeError
        A copied timecode track's frame rate could not be set (the layout check
        failed on it after passing on the output's video stream).
    """
    mapping: dict[int, Any] = {}
    report: list[CopiedStream] = []
    fmt = out.format.name
    for s in streams:
        kind, codec = describe_stream(s)
        tag = stream_codec_tag(s) if kind in ("data", "attachment") else None
        entry = CopiedStream(s.index, kind, codec, None, tag=tag, handler=handler_of(s))
        tc = timecode_of(s)
        as_track = tc is not None and not skip_data and _copy_timecode_track(out, s, video_rate)
        if tc is not None and not as_track:
            note = ""
            if fmt == "mov" and _drop_frame(tc):
                note = (" (a copied track would lose its drop-frame flag; the muxer writes a "
                        "new timecode track from the tag, named after the video track)")
            elif fmt in MUXER_DATA_TAGS and fmt != "mov":
                note = (" (the muxer writes a new timecode track from it, named after the "
                        "video track; write .mov to copy the track itself)")
            report.append(replace(entry, action="timecode", reason=(
                f"timecode {tc} kept as the video stream's timecode tag{note}")))
            continue
        if skip_data and kind in ("data", "attachment"):
            hint = f"; {_keep_hint(tag, codec, fmt)}" if kind == "data" else ""
            report.append(replace(entry, reason=(
                f"the {fmt} container rejected it when the file header was written{hint}")))
            continue
        why_not = _rejected_up_front(fmt, kind, tag, codec)
        if why_not is not None:
            report.append(replace(entry, reason=why_not))
            continue
        try:
            o = out.add_stream_from_template(s)
        except Exception as exc:  # ValueError: format does not support the codec, ...
            why = str(exc) or type(exc).__name__
            report.append(replace(entry, reason=f"the {fmt} container cannot carry it ({why})"))
            continue
        if as_track:
            rate = stream_frame_rate(s) or video_rate
            if rate is None or not set_stream_frame_rate(o, rate):
                raise EncodeError(f"cannot set the frame rate of the copied timecode track "
                                  f"(stream #{s.index})")
        try:
            copy_metadata(dict(s.metadata), o)
            o.disposition = s.disposition
        except (AttributeError, TypeError, ValueError):  # pragma: no cover
            pass  # metadata and disposition are best effort; the packets are what matter
        mapping[s.index] = o
        report.append(replace(entry, output_index=o.index))
    return mapping, report
