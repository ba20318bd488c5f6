"""Opening a video, describing its stream, and decoding it with clear errors.

:func:`open_video` opens a container with PyAV and picks its video stream;
:class:`VideoSource` carries what the pipeline needs (size, pixel format,
sample aspect ratio, time base, rate, colour tags, chroma location) and
:meth:`VideoSource.packets_and_frames` yields, in demux order, decoded video
frames and the packets of the other streams (for stream copy).

Chroma location is not exposed by PyAV 18's frames or streams; it is read with
``ffprobe`` (stream metadata only, JSON, one call per file) when that program
is on ``PATH``, else the docs/conventions.md §3 default is assumed (``left`` for 4:2:0
video, ``center`` for JPEG-range ``yuvj`` formats). ``VideoOptions.chroma_location``
overrides both.

Colour tags: the stream's tags as the container states them (a MOV ``colr`` atom,
Matroska's Colour element, or what FFmpeg probed from the bitstream) are read at
open (:attr:`VideoSource.stream_colors`). A decoded frame that says nothing for a
tag gets the stream's value: the ProRes decoder sets every frame's tags from its
frame header, which encoders often leave unspecified while ``colr`` says
BT.2020/PQ, so those tags would otherwise be lost.

Corrupt frames: a packet the decoder rejects, a frame it flags corrupt, or a
frame whose pts does not come after the previous frame's (decoders can
return frames out of order after damage) is damage. By default (policy
``"abort"``) the job stops with a :class:`~zbvideo.errors.DecodeError` naming
the file, the frame index and its pts; with policy ``"skip"`` such frames are
dropped and counted, and the other frames keep their pts. A video that ends
before the length its file states (truncated) is an error under ``"abort"``
and a warning under ``"skip"``.

Damage that FFmpeg only logs is damage too: while decoding, libav's error-level
messages are captured (none reach the terminal). The demuxer skipping damaged data
(a broken Matroska cluster: the packets after it simply follow) stops the job under
``"abort"``; under ``"skip"`` the frames its pts gap says were lost are counted. A
decoder's report (an FFV1 slice CRC mismatch: the frame is still returned) stops the
job, or drops the frame whose time the message cites; a report that names no frame is
left to the decoder's concealment and said in one warning.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from zbvideo.errors import DecodeError, InputFileError
from zbvideo.io.frames import FrameFormat, default_chroma_location, frame_format

__all__ = ["VideoSource", "open_video", "probe_chroma_location", "said_colors"]

#: Chroma location names FFmpeg uses, by AVChromaLocation value.
CHROMA_LOCATIONS = ("unspecified", "left", "center", "topleft", "top", "bottomleft", "bottom")


def probe_chroma_location(path: Path, stream_index: int) -> str | None:
    """The chroma location of one stream as ffprobe reports it, or None.

    None when ffprobe is not installed, fails, or the stream says
    ``unspecified``.
    """
    exe = shutil.which("ffprobe")
    if exe is None:
        return None
    try:
        res = subprocess.run(
            [exe, "-v", "error", "-select_streams", str(stream_index), "-show_entries",
             "stream=chroma_location", "-of", "json", str(path)],
            capture_output=True, timeout=30, check=False, text=True)
        data = json.loads(res.stdout or "{}")
        loc = data.get("streams", [{}])[0].get("chroma_location")
    except (OSError, subprocess.SubprocessError, ValueError, IndexError):
        return None
    return loc if loc in CHROMA_LOCATIONS[1:] else None


#: libav's AV_LOG_QUIET: below every level, so nothing is shown.
_AV_LOG_QUIET = -8


class _LibavDamage:
    """Error-level messages that FFmpeg's demuxer and decoder log while a file is read.

    Some damage is only ever logged: a Matroska demuxer that skips a broken cluster ("0x00
    at pos N invalid as first byte of an EBML number") then returns the packets after it,
    an FFV1 decoder whose slice CRC fails ("slice CRC mismatch") still returns the frame.
    While active, libav's log level is ERROR and every message is captured (so none
    reaches the terminal); :meth:`take` returns what the demuxer (``format_name``) and
    decoder (``codec_name``) reported since the last call. Frame-threaded decoders log a
    frame's damage before they hand the frame back, so a decoder message marks the next
    frame returned.
    """

    def __init__(self, format_name: str, codec_name: str) -> None:
        import av.logging

        self._av = av.logging
        self._sources = {format_name: "demuxer", codec_name: "decoder"}
        self._seen = 0
        self._partial: dict[str, list[str]] = {}  # per source: parts of unended messages

    def __enter__(self) -> _LibavDamage:
        self._level = self._av.get_level()
        self._av.set_level(self._av.ERROR)
        self._capture = self._av.Capture(local=False)
        self.logs = self._capture.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._capture.__exit__(None, None, None)
        # Not back to None: PyAV sets its threshold to None before it swaps the callback, so
        # a frame-threaded decoder logging meanwhile compares ``level <= None`` and prints
        # a TypeError traceback. AV_LOG_QUIET (-8) drops every message just the same.
        self._av.set_level(_AV_LOG_QUIET if self._level is None else self._level)

    def take(self, final: bool = False) -> dict[str, str]:
        """The new messages since the last call, joined per source: ``"demuxer"`` and
        ``"decoder"`` (a key is present only when that source said something).

        libav ends a message with a line break, and some messages come in several log
        calls (FFV1: ``"slice CRC mismatch X!"``, then ``"at T seconds\n"``), which a
        decoding thread may log on either side of a call here. A message whose line has
        not ended yet is kept for the next call, so its parts are never split; with
        ``final`` (the last call, after the decoder's flush) everything is returned.
        """
        new = self.logs[self._seen:]
        self._seen += len(new)
        for level, name, msg in new:
            source = self._sources.get(name)
            if source is not None and level <= self._av.ERROR:
                self._partial.setdefault(source, []).append(msg)
        said: dict[str, str] = {}
        for source, parts in list(self._partial.items()):
            ended = [i for i, part in enumerate(parts) if part.endswith("\n")]
            done = len(parts) if final else (ended[-1] + 1 if ended else 0)
            if done:
                said[source] = " ".join(" ".join(part.split()) for part in parts[:done])
                self._partial[source] = parts[done:]
        return said


_AT_SECONDS = re.compile(r"\bat (\d+(?:\.\d+)?) seconds\b")


class _DamageTracker:
    """One decoding pass's account of damage, and the ``--on-corrupt`` policy applied to it.

    :meth:`VideoSource.packets_and_frames` tells it each video packet demuxed
    (:meth:`demuxed`), decodes through it (:meth:`decode`), hands it what libav logged
    (:meth:`decoder_said`, :meth:`demuxer_skipped`), asks it about each decoded frame
    (:meth:`accept`), and at the end lets it count what never came (:meth:`finish`) and
    say what was concealed or cut short (:meth:`report`). Under ``"abort"`` any damage
    raises a :class:`~zbvideo.errors.DecodeError`; under ``"skip"`` a damaged frame is
    counted (``on_skip``) and dropped.

    Attributes
    ----------
    n : int
        Frames so far: passed on, or counted as skipped (the index of the next frame).
    last_pts, last_dur : int or None, int
        The pts and duration of the last frame passed on (video time base).
    """

    def __init__(self, source: VideoSource, on_corrupt: str,
                 on_skip: Callable[[int, int | None], None] | None) -> None:
        self.source = source
        self.on_corrupt = on_corrupt
        self.on_skip = on_skip
        self.n = 0
        self.last_pts: int | None = None
        self.last_dur = 0
        self.last_packet: int | None = None  # pts of the last video packet demuxed
        self.packet_dur = 0
        self.pending: dict[int | None, str] = {}  # pts the decoder logged damage for -> msg
        self.concealed: list[tuple[int | None, str]] = []  # damage logged, no frame named
        self.dropped: set[int] = set()  # pts of frames already counted as skipped
        self.sent: list[int] = []  # pts of the video packets demuxed (not marked discard)
        self.returned: set[int] = set()  # pts of the frames the decoder returned
        self.demuxer_lost = 0  # frames counted as skipped where the demuxer skipped data
        self.discarded = 0  # video packets the container marks discard (edit lists)

    def failed(self, reason: str) -> DecodeError:
        """The DecodeError for ``reason`` at the current frame (after the last good pts)."""
        after = "" if self.last_pts is None else (
            f"after pts {self.last_pts} ({self.source._seconds(self.last_pts)} s): ")
        return DecodeError(after + reason, filename=self.source.path, frame=self.n)

    def skip(self, pts: int | None, damage: str) -> None:
        """Frame ``n`` is damaged: abort, or count it as skipped and go on."""
        if self.on_corrupt != "skip":
            raise self.failed(damage)
        if pts is not None:
            self.dropped.add(pts)
        if self.on_skip is not None:
            self.on_skip(self.n, pts)
        self.n += 1

    def demuxed(self, packet: Any) -> None:
        """Note a video packet before it is decoded (its pts, duration, discard flag)."""
        if packet.pts is not None and packet.size:
            self.last_packet = packet.pts
            self.packet_dur = packet.duration or self.packet_dur
            if packet.is_discard:  # before an edit list's start: not shown
                self.discarded += 1
            else:
                self.sent.append(packet.pts)

    def accept(self, frame: Any) -> bool:
        """Whether a decoded frame is passed on (damaged ones are skipped or abort)."""
        if frame.pts is not None:
            self.returned.add(frame.pts)
        damage = None
        if frame.pts in self.pending:
            damage = self.pending.pop(frame.pts)
        elif frame.pts is not None and self.last_pts is not None and frame.pts <= self.last_pts:
            # After damage the decoder can hand back frames out of order; the
            # encoder and muxer need increasing pts, so such a frame is damage too.
            damage = (f"the decoder returned pts {frame.pts}, not after the previous "
                      "frame's; the file is damaged (pass --on-corrupt skip to drop such "
                      "frames)")
        elif frame.is_corrupt:
            damage = (f"the decoder flagged the frame as corrupt (pts {frame.pts}); the file "
                      "is damaged (pass --on-corrupt skip to drop damaged frames)")
        if damage is not None:
            self.skip(frame.pts, damage)
            return False
        self.n += 1
        self.last_pts = frame.pts
        self.last_dur = frame.duration or 0
        self.source.fill_colors(frame)
        return True

    def demuxer_skipped(self, packet: Any, said: str) -> None:
        """The demuxer skipped damaged data before this packet: abort, or count the
        frames its gap in pts says were lost (at least one) and go on."""
        at = "" if packet.pts is None else f" before pts {packet.pts}"
        damage = (f"the demuxer skipped damaged data{at} ({said}); frames are missing "
                  "(pass --on-corrupt skip to keep the rest)")
        gap = 1
        if self.last_packet is not None and packet.pts is not None and self.packet_dur > 0:
            gap = max(1, round((packet.pts - self.last_packet) / self.packet_dur) - 1)
        self.demuxer_lost += gap
        for _ in range(gap):
            self.skip(None, damage)

    def decoder_said(self, said: dict[str, str], packet: Any) -> None:
        """Damage the decoder logged while decoding about ``packet`` (frame-threaded
        decoders log late: the packet is approximate). Under "abort" it stops the job.
        Under "skip" a message that cites its frame's time (FFV1: "slice CRC mismatch
        ... at 0.48 seconds") drops that frame; others leave the frames as the
        decoder concealed them, and are reported once at the end."""
        msg = said.get("decoder")
        if not msg:
            return
        src = self.source
        pts = None if packet is None else packet.pts
        cited = _AT_SECONDS.search(msg)
        if cited is not None and src.time_base:
            pts = round(Fraction(cited.group(1)) / src.time_base
                        + (src.stream.start_time or 0))
        at = "" if pts is None else f" (packet pts {pts}, {src._seconds(pts)} s)"
        damage = (f"cannot decode{at}: {msg}; the file is damaged (pass --on-corrupt skip "
                  "to drop damaged frames)")
        if self.on_corrupt != "skip":
            raise self.failed(damage)
        if cited is not None:
            if pts not in self.dropped:
                self.pending[pts] = damage
        else:
            self.concealed.append((pts, msg))

    def decode(self, packet: Any, logs: _LibavDamage) -> list[Any]:
        """The frames the decoder returns for ``packet`` (None: flush); a packet it rejects
        is damage (what libav logged about it is in the error, so ``logs`` is emptied)."""
        import av

        try:
            return self.source.stream.decode(packet)
        except av.error.EOFError:
            return []
        except av.error.FFmpegError as exc:
            logs.take(final=True)  # the error says it
            at = "" if packet is None or packet.pts is None else (
                f" (packet pts {packet.pts}, {self.source._seconds(packet.pts)} s)")
            self.skip(None if packet is None else packet.pts,
                      f"cannot decode{at}: {exc.strerror or exc}; the file is damaged (pass "
                      "--on-corrupt skip to drop damaged frames)")
            return []

    def finish(self) -> None:
        """After the last frame: frames whose damage was logged but which never came, and
        packets the decoder returned no picture for, are damage."""
        for pts, msg in self.pending.items():  # logged, but the frame never came
            self.skip(pts, msg)
        # Packets the decoder returned no picture for: damage inside a complete file
        # (the demuxer read on to its end), not a truncated one.
        # Frame-threaded decoders may name a later packet for a failed frame: count
        # no more than the frames missing against the packets.
        missing = len(self.sent) - (self.n - self.demuxer_lost)
        lost = [q for q in self.sent
                if q not in self.returned and q not in self.dropped][:max(0, missing)]
        if lost:
            damage = (f"the decoder returned no picture for {len(lost)} of the "
                      f"{len(self.sent)} video packets (the first at pts {lost[0]}, "
                      f"{self.source._seconds(lost[0])} s); the file is damaged there (pass "
                      "--on-corrupt skip to keep what decodes)")
            for q in lost:
                self.skip(q, damage)
            self.last_dur = self.packet_dur
            self.last_pts = max(q for q in (self.last_pts, *lost) if q is not None)

    def report(self, on_warning: Callable[[str], None] | None) -> None:
        """Say what the decoder concealed (one warning), and raise or warn when the video
        ends before the length the file states."""
        src = self.source
        if self.concealed and on_warning is not None:
            pts, msg = self.concealed[0]
            near = "" if pts is None else f" near pts {pts} ({src._seconds(pts)} s)"
            more = (f" and {len(self.concealed) - 1} more time(s)"
                    if len(self.concealed) > 1 else "")
            on_warning(f"{src.path}: the decoder reported damage{near} ({msg}){more}; "
                       "frames there were kept as the decoder concealed them")
        short = src._truncation(self.n + self.discarded, self.last_pts, self.last_dur)
        if short is not None:
            if self.on_corrupt == "skip":
                if on_warning is not None:
                    on_warning(f"{src.path}: {short}")
            else:
                raise DecodeError(f"{short} (pass --on-corrupt skip to keep what decodes)",
                                  filename=src.path)

#: PyAV colour-tag attributes and the values that say nothing: unspecified (2) and
#: reserved (0) primaries and transfer, unspecified matrix, unspecified range (0).
_COLORS_UNSAID: dict[str, tuple[int, ...]] = {
    "color_primaries": (0, 2), "color_trc": (0, 2), "colorspace": (2,), "color_range": (0,)}


def said_colors(obj: Any) -> dict[str, int]:
    """The colour tags a PyAV frame, codec context or stream states.

    Returns
    -------
    dict
        PyAV attribute → FFmpeg enum value (``{"color_primaries": 9, ...}``), only
        for tags that are specified.
    """
    obj = getattr(obj, "codec_context", obj)
    out = {}
    for attr, unsaid in _COLORS_UNSAID.items():
        value = getattr(obj, attr, None)
        if value is not None and int(value) not in unsaid:
            out[attr] = int(value)
    return out


@dataclass
class VideoSource:
    """An open input and its video stream.

    Attributes
    ----------
    path : Path
        The file.
    container : av.container.InputContainer
        The open PyAV container (close with :meth:`close`).
    stream : av.video.stream.VideoStream
        The video stream corrected.
    fmt : FrameFormat
        Its pixel format.
    width, height : int
        Coded picture size.
    pixel_aspect : Fraction
        Sample aspect ratio (1 when unset).
    time_base : Fraction
        The stream's time base.
    rate : Fraction or None
        Average frame rate.
    codec : str
        Codec name (``"h264"`` ...).
    profile : str or None
        Codec profile name.
    frames : int
        Frame count from the container (0 when unknown).
    chroma_location : str
        The siting used for subsampled chroma.
    chroma_location_known : bool
        Whether the file stated it (else the default was assumed).
    other_streams : list
        Audio, subtitle, data and attachment streams (copy candidates).
    stream_colors : dict
        The colour tags the stream states at open (see :func:`said_colors`); decoded
        frames that leave a tag unspecified get these.
    """

    path: Path
    container: Any
    stream: Any
    fmt: FrameFormat
    width: int
    height: int
    pixel_aspect: Fraction
    time_base: Fraction
    rate: Fraction | None
    codec: str
    profile: str | None
    frames: int
    chroma_location: str
    chroma_location_known: bool
    other_streams: list[Any] = field(default_factory=list)
    stream_colors: dict[str, int] = field(default_factory=dict)

    def colors(self) -> dict[str, int]:
        """The stream's colour tags: the codec context's where it states them (after
        decoding began, the decoder's), else :attr:`stream_colors`; PyAV attribute →
        FFmpeg enum value, unspecified ones as 2 (range 0)."""
        out = {a: (0 if a == "color_range" else 2) for a in _COLORS_UNSAID}
        return {**out, **self.stream_colors, **said_colors(self.stream.codec_context)}

    def fill_colors(self, frame: Any) -> None:
        """Give a decoded frame the stream's tags it leaves unspecified."""
        for attr, value in self.stream_colors.items():
            if int(getattr(frame, attr)) in _COLORS_UNSAID[attr]:
                setattr(frame, attr, value)

    def close(self) -> None:
        """Close the container."""
        self.container.close()

    def packets_and_frames(
        self,
        copy_indices: set[int],
        on_corrupt: str = "abort",
        stop: Callable[[], bool] = lambda: False,
        on_skip: Callable[[int, int | None], None] | None = None,
        on_warning: Callable[[str], None] | None = None,
    ) -> Iterator[tuple[str, Any]]:
        """Demux and decode, yielding ``("frame", VideoFrame)`` and ``("packet", Packet)``.

        Parameters
        ----------
        copy_indices : set of int
            Input stream indices whose packets are yielded for stream copy.
        on_corrupt : {"abort", "skip"}
            Policy for damaged frames (see the module docstring).
        stop : callable
            Polled between packets; demuxing ends when it returns True.
        on_skip : callable, optional
            Called with ``(frame_index, pts)`` for each frame skipped.
        on_warning : callable, optional
            With policy ``"skip"``, called with a message when the video ends
            before the length the file states, or when the decoder reported damage it
            concealed (with ``"abort"`` both are a DecodeError).

        Raises
        ------
        DecodeError
            Naming the file, the frame index and the last good pts.
        """
        import av

        vidx = self.stream.index
        streams = [self.stream] + [s for s in self.other_streams if s.index in copy_indices]
        track = _DamageTracker(self, on_corrupt, on_skip)
        fmt_name = getattr(self.container.format, "name", "") or ""
        prev: Any = None  # the last video packet sent to the decoder
        try:
            with _LibavDamage(fmt_name, self.stream.codec_context.name) as logs:
                for packet in self.container.demux(streams):
                    if stop():
                        return
                    said = logs.take()
                    # Logged since the last decode call returned: about the packet sent then.
                    track.decoder_said(said, prev)
                    if packet.stream.index != vidx:
                        if packet.size and packet.dts is not None:
                            yield "packet", packet
                        continue
                    if said.get("demuxer") and packet.size:
                        track.demuxer_skipped(packet, said["demuxer"])
                    track.demuxed(packet)
                    frames = track.decode(packet, logs)
                    track.decoder_said(logs.take(), packet)
                    prev = packet
                    yield from (("frame", f) for f in frames if track.accept(f))
                if stop():
                    return
                # PyAV's demux ends with a flush packet; this is a safety net.
                track.decoder_said(logs.take(), prev)
                frames = track.decode(None, logs)
                track.decoder_said(logs.take(final=True), prev)
                yield from (("frame", f) for f in frames if track.accept(f))
                track.finish()
            track.report(on_warning)
        except DecodeError:
            raise
        except av.error.FFmpegError as exc:
            raise track.failed(f"cannot read the file ({exc}); it may be truncated or "
                               "damaged") from None

    def expected_frames(self) -> int | None:
        """Frame count the file states, or estimated from its duration and rate (None: unknown)."""
        if self.frames > 0:
            return self.frames
        st = self.stream
        if not self.rate:
            return None
        if st.duration:
            secs = st.duration * self.time_base
        elif self.container.duration:
            secs = Fraction(self.container.duration, 1_000_000)
        else:
            return None
        return max(1, round(secs * self.rate))

    def _truncation(self, n: int, last_pts: int | None, last_dur: int) -> str | None:
        """A message when ``n`` frames ending at ``last_pts`` fall short of the stated length.

        The stated length is the stream's frame count, else its duration (the
        stream's own, or Matroska's DURATION tag, or the container's when the
        video is the only stream). Slack: two frame intervals or 0.1 s.
        """
        st = self.stream
        if self.frames > 0:
            if n < self.frames:
                return (f"the video stream ends after {n} of the {self.frames} "
                        "frames the file states; the file is truncated")
            return None
        if last_pts is None:
            return None
        start = Fraction(st.start_time or 0) * self.time_base
        end = (last_pts + last_dur) * self.time_base
        stated: Fraction | None = None
        if st.duration:
            stated = start + st.duration * self.time_base
        else:
            tag = next((v for k, v in st.metadata.items() if k.upper() == "DURATION"), None)
            if tag:
                try:
                    hh, mm, ss = tag.split(":")
                    stated = Fraction(int(hh) * 3600 + int(mm) * 60) + Fraction(ss)
                except ValueError:
                    stated = None
            elif len(self.container.streams) == 1 and self.container.duration:
                stated = Fraction(self.container.duration, 1_000_000)
        if stated is None:
            return None
        slack = max(Fraction(2) / self.rate if self.rate else Fraction(0), Fraction(1, 10))
        if end + slack < stated:
            return (f"the video stream ends at {float(end):.3f} s, before the "
                    f"{float(stated):.3f} s the file states; the file is truncated")
        return None

    def _seconds(self, pts: int) -> str:
        return f"{float((pts - (self.stream.start_time or 0)) * self.time_base):.3f}"


def open_video(path: Path, chroma_location: str | None = None) -> VideoSource:
    """Open a file and describe its first video stream.

    Parameters
    ----------
    path : Path
        The input (already checked to exist and be non-empty).
    chroma_location : str, optional
        Chroma siting to use instead of the file's.

    Raises
    ------
    InputFileError
        Not a media file, truncated beyond use, no video stream, or a pixel
        format zbvideo does not handle.
    """
    import av

    try:
        # Tags that are not UTF-8 (damage, or an old muxer) are read with U+FFFD, not
        # a UnicodeDecodeError.
        container = av.open(str(path), "r", metadata_errors="replace")
    except av.error.FFmpegError as exc:
        raise InputFileError(f"not a readable video file ({exc.strerror or exc}); "
                             "it may be truncated or of an unsupported kind",
                             filename=path) from None
    try:
        videos = [s for s in container.streams.video
                  if not (s.disposition & av.stream.Disposition.attached_pic)]
        if not videos:
            what = "no streams at all" if not len(container.streams) else "no video stream"
            raise InputFileError(f"the file has {what} (if it should, it may be "
                                 "truncated or damaged)", filename=path)
        stream = videos[0]
        cc = stream.codec_context
        if cc is None or stream.codec_context.format is None or cc.width <= 0:
            raise InputFileError(f"video stream #{stream.index} cannot be decoded "
                                 f"(codec {getattr(cc, 'name', '?')}; the file may be truncated)",
                                 filename=path)
        cc.thread_type = "AUTO"
        try:
            fmt = frame_format(cc.format.name)
        except Exception as exc:
            raise InputFileError(f"{exc}", filename=path) from None
        sar = stream.sample_aspect_ratio or cc.sample_aspect_ratio
        par = Fraction(sar) if sar else Fraction(1)
        if par <= 0:
            par = Fraction(1)
        if chroma_location is not None:
            loc, known = chroma_location, True
        else:
            probed = probe_chroma_location(path, stream.index) if fmt.sub_x * fmt.sub_y > 1 \
                else None
            loc, known = (probed, True) if probed else (default_chroma_location(fmt), False)
        profile = None
        try:
            profile = cc.profile
        except Exception:  # pragma: no cover - profile lookups can fail on odd streams
            profile = None
        others = [s for s in container.streams if s.index != stream.index]
        return VideoSource(
            path=path, container=container, stream=stream, fmt=fmt, width=cc.width,
            height=cc.height, pixel_aspect=par, time_base=Fraction(stream.time_base),
            rate=stream.average_rate or stream.guessed_rate, codec=cc.codec.canonical_name,
            profile=profile,
            frames=int(stream.frames or 0), chroma_location=loc, chroma_location_known=known,
            other_streams=others, stream_colors=said_colors(cc))
    except BaseException:
        container.close()
        raise
