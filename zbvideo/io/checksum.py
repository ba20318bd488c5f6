"""Per-frame MD5 checksums in the line format of ``ffmpeg -f framemd5``.

``ffmpeg -i FILE -map 0:v -f framemd5 -`` decodes every video stream, encodes each
frame with the ``rawvideo`` encoder (the frame's planes packed row after row with
no padding, in the decoded pixel format: 16-bit samples little-endian for
``*le`` formats, the palette after the indices for ``pal8``) and prints the MD5
of each packet with its dts, pts and duration in the output stream's time
base. :func:`frame_checksums` does the same with PyAV, using the same
``rawvideo`` encoder for the packing, so the hashes are those of FFmpeg.

Timestamps come in two flavours (:class:`Timestamps`):

``ffmpeg`` (default)
    What plain ``ffmpeg -i FILE -map 0:v -f framemd5 -`` prints (FFmpeg 5.1,
    Debian 12): the time base is ``1/r`` with ``r`` the stream's guessed frame rate
    (``av_guess_frame_rate``), timestamps are shifted so the file starts at 0
    (``-ss``-less input offset ``-start_time``), and frames are placed by
    ffmpeg's variable-frame-rate sync (a frame that would land on an already
    used tick moves to the next one; one that lands 0.6 ticks or more in the
    past is dropped, as ffmpeg drops it). The duration is 1 tick.
``stream``
    The decoded frames' own timestamps in the stream's time base, nothing
    dropped or rounded; identical to
    ``ffmpeg -copyts -i FILE -map 0:v -enc_time_base -1 -fps_mode passthrough
    -f framemd5 -``. This is the form for checking that pts survive a job.

Only video streams are hashed (``-map 0:v``); audio, subtitle and data streams
are not listed (ffmpeg would hash audio after converting it to ``pcm_s16le``,
with timestamps that depend on the FFmpeg version's handling of encoder
priming, so there is no ``--all-streams``). The ``#software`` header line that
ffmpeg prints without ``-fflags +bitexact`` is left out (it names the library
build, not the content).

Differences from ffmpeg, by design or by version:

* a packet that fails to decode raises :class:`~zbvideo.errors.DecodeError`
  naming the frame (ffmpeg logs it and goes on); a file from which no frame
  decodes is an :class:`~zbvideo.errors.InputFileError`;
* in ``ffmpeg`` mode the start offset is the file's ``start_time`` as PyAV's
  FFmpeg computes it. FFmpeg 5.1 counts an AAC track's priming packet (a
  negative pts) in it and newer versions do not, so for a file whose audio
  starts before its video the two can differ by a tick; ``stream`` mode does
  not depend on it;
* a stream whose frame size or pixel format changes is hashed at each
  frame's own size and format (ffmpeg would scale to the first frame's).
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from enum import StrEnum
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import av

from zbvideo.errors import DecodeError, InputFileError
from zbvideo.io.output import check_input

__all__ = [
    "Checksums",
    "FrameChecksum",
    "StreamHeader",
    "Timestamps",
    "frame_checksums",
    "iter_frame_checksums",
]

#: Time base of ``AVFormatContext.start_time`` (``AV_TIME_BASE``: microseconds).
_AV_TIME_BASE = Fraction(1, 1_000_000)
#: ffmpeg's frame rate when a stream gives none.
_DEFAULT_RATE = Fraction(25)


class Timestamps(StrEnum):
    """How dts/pts/duration are expressed (see the module docstring)."""

    FFMPEG = "ffmpeg"
    STREAM = "stream"


@dataclass(frozen=True)
class StreamHeader:
    """The header lines of one output stream.

    Attributes
    ----------
    index : int
        Output stream number (0 for the first video stream ...).
    time_base : Fraction
        Time base of dts/pts/duration, seconds per tick.
    width, height : int
        Frame size in pixels.
    sar : tuple of int
        Sample aspect ratio ``(num, den)``; ``(0, 1)`` when unknown.
    pix_fmt : str
        Decoded pixel format whose packed bytes are hashed (not printed by
        ffmpeg; kept for callers).
    """

    index: int
    time_base: Fraction
    width: int
    height: int
    sar: tuple[int, int]
    pix_fmt: str

    def lines(self) -> list[str]:
        """The ``#tb``, ``#media_type``, ``#codec_id``, ``#dimensions``, ``#sar`` lines."""
        i = self.index
        return [
            f"#tb {i}: {self.time_base.numerator}/{self.time_base.denominator}",
            f"#media_type {i}: video",
            f"#codec_id {i}: rawvideo",
            f"#dimensions {i}: {self.width}x{self.height}",
            f"#sar {i}: {self.sar[0]}/{self.sar[1]}",
        ]


@dataclass(frozen=True)
class FrameChecksum:
    """One frame's line.

    Attributes
    ----------
    stream : int
        Output stream number.
    dts, pts, duration : int
        In the stream header's time base (ticks).
    size : int
        Bytes of the packed frame.
    md5 : str
        Lower-case hex MD5 of the packed frame.
    """

    stream: int
    dts: int
    pts: int
    duration: int
    size: int
    md5: str

    def line(self) -> str:
        """The line exactly as ffmpeg's framemd5 muxer prints it."""
        return (
            f"{self.stream}, {self.dts:10d}, {self.pts:10d}, {self.duration:8d}, "
            f"{self.size:8d}, {self.md5}"
        )


@dataclass(frozen=True)
class Checksums:
    """All checksums of a file: stream headers and frame lines, in output order."""

    streams: tuple[StreamHeader, ...]
    frames: tuple[FrameChecksum, ...]

    def header_lines(self) -> list[str]:
        """The ``#`` lines, as ffmpeg prints them with ``-fflags +bitexact``."""
        out = ["#format: frame checksums", "#version: 2", "#hash: MD5"]
        for st in self.streams:
            out.extend(st.lines())
        out.append("#stream#, dts,        pts, duration,     size, hash")
        return out

    def lines(self) -> list[str]:
        """Header lines then one line per frame (no trailing newlines)."""
        return self.header_lines() + [f.line() for f in self.frames]

    def text(self) -> str:
        """The whole listing, newline-terminated, as ``ffmpeg -f framemd5 -`` writes it."""
        return "\n".join(self.lines()) + "\n"

    def md5s(self, stream: int = 0) -> list[str]:
        """The MD5 of every frame of one output stream, in order."""
        return [f.md5 for f in self.frames if f.stream == stream]


def _round_half_away(x: Fraction) -> int:
    """``av_rescale_q``'s rounding (AV_ROUND_NEAR_INF): halves away from zero."""
    n = math.floor(abs(x) + Fraction(1, 2))
    return n if x >= 0 else -n


def _llrint(x: float) -> int:
    """C ``llrint`` in the default rounding mode (halves to even)."""
    return round(x)


class _FfmpegVfrSync:
    """ffmpeg 5.1's output timestamps for ``-f framemd5`` (VSYNC_VFR, ``do_video_out``).

    Parameters
    ----------
    in_tb : Fraction
        The input stream's time base.
    rate : Fraction
        The guessed frame rate; the output time base is ``1/rate``.
    offset : int
        Input offset in ``in_tb`` ticks (``-start_time`` of the file), added to
        every input timestamp as ffmpeg adds it to the demuxed packets.
    """

    def __init__(self, in_tb: Fraction, rate: Fraction, offset: int) -> None:
        self.in_tb = in_tb
        self.out_tb = 1 / rate
        self.offset = offset
        self.sync_opts = 0
        # ffmpeg computes the float pts with extra precision bits, then nudges it
        # off exact midpoints by 2^-17 ("reduce the chance of rounding differences").
        self.extra_bits = min(max(29 - (self.out_tb.denominator.bit_length() - 1), 0), 16)

    def place(self, pts: int, duration: int) -> int | None:
        """The output pts of a frame, or None if ffmpeg drops it."""
        p = pts + self.offset
        fine_tb = Fraction(self.out_tb.numerator, self.out_tb.denominator << self.extra_bits)
        float_pts = _round_half_away(p * self.in_tb / fine_tb) / float(1 << self.extra_bits)
        if float_pts != 0:
            float_pts += math.copysign(1.0 / (1 << 17), float_pts)
        dur = 1.0
        frame_dur = _llrint(float(duration * self.in_tb / self.out_tb)) if duration > 0 else 0
        if frame_dur > 0:
            dur = float(frame_dur)
        sync_ipts = float_pts
        delta0 = sync_ipts - self.sync_opts
        delta = delta0 + dur
        if delta0 < 0 < delta:
            sync_ipts = float(self.sync_opts)
        if delta <= -0.6:
            return None
        if delta > 0.6:
            self.sync_opts = _llrint(sync_ipts)
        out = self.sync_opts
        self.sync_opts += 1
        return out


def _open(path: Path) -> av.container.InputContainer:
    import av  # PyAV is imported when a file is read, not when the CLI starts

    try:
        # Tags that are not UTF-8 (damage, or an old muxer) are read with U+FFFD, not
        # a UnicodeDecodeError.
        return av.open(str(path), "r", metadata_errors="replace")
    except av.error.InvalidDataError:
        raise InputFileError(
            "not a media file FFmpeg can read (invalid data; is it truncated?)"
        , filename=path) from None
    except av.error.FFmpegError as exc:
        raise InputFileError(f"cannot be opened as media: {exc}", filename=path) from None


def _sar(cc: av.VideoCodecContext) -> tuple[int, int]:
    sar = cc.sample_aspect_ratio
    if not sar:
        return (0, 1)
    return (sar.numerator, sar.denominator)


def iter_frame_checksums(
    path: str | os.PathLike[str], timestamps: Timestamps | str = Timestamps.FFMPEG
) -> Iterator[StreamHeader | FrameChecksum]:
    """Decode ``path`` and yield stream headers and frame checksums as they come.

    A :class:`StreamHeader` is yielded for a stream before its first frame (its
    size, pixel format and aspect ratio are those of the first decoded frame,
    as for ffmpeg). Memory stays flat: one frame is held at a time. Records come
    in decode order; with several video streams :func:`frame_checksums` puts
    them in ffmpeg's (interleaved by time) order.

    Parameters
    ----------
    path : path
        A media file with at least one video stream.
    timestamps : Timestamps or str
        ``"ffmpeg"`` or ``"stream"`` (see the module docstring).

    Raises
    ------
    InputFileError
        Missing, empty or unreadable file, or no video stream (exit status 2).
    DecodeError
        A packet fails to decode (names the stream and the frame number).
    """
    import av

    mode = Timestamps(timestamps)
    src = check_input(path)
    with _open(src) as container:
        vstreams = list(container.streams.video)
        if not vstreams:
            raise InputFileError("has no video stream to checksum", filename=src)
        out_index = {st.index: k for k, st in enumerate(vstreams)}
        file_start = container.start_time  # AV_TIME_BASE units, or None
        state: dict[int, tuple[StreamHeader, av.VideoCodecContext, _FfmpegVfrSync | None]] = {}
        counts = dict.fromkeys(out_index, 0)
        for st in vstreams:
            st.thread_type = "AUTO"
        try:
            for packet in container.demux(vstreams):
                for frame in packet.decode():
                    yield from _frame_records(
                        frame, packet.stream, out_index, state, counts, mode, file_start
                    )
                    counts[packet.stream.index] += 1
        except av.error.FFmpegError as exc:
            st_index = packet.stream.index if "packet" in locals() else 0
            raise DecodeError(
                f"decoding video stream #{st_index} failed after frame "
                f"{counts.get(st_index, 0)}: {exc}"
            , filename=src) from None
        if not any(counts.values()):
            raise InputFileError(
                "no video frame could be decoded (the file is truncated or corrupt)"
            , filename=src)


def _frame_records(
    frame: av.VideoFrame,
    stream: av.video.stream.VideoStream,
    out_index: dict[int, int],
    state: dict[int, tuple[StreamHeader, av.VideoCodecContext, _FfmpegVfrSync | None]],
    counts: dict[int, int],
    mode: Timestamps,
    file_start: int | None,
) -> Iterator[StreamHeader | FrameChecksum]:
    """Header (first frame only) and checksum record of one decoded frame."""
    import av

    k = out_index[stream.index]
    in_tb = stream.time_base or Fraction(1, 1)
    rate = stream.guessed_rate or _DEFAULT_RATE
    entry = state.get(stream.index)
    if entry is None or (entry[1].width, entry[1].height, entry[1].pix_fmt) != (
        frame.width, frame.height, frame.format.name,
    ):
        enc = av.CodecContext.create("rawvideo", "w")
        enc.width, enc.height, enc.pix_fmt = frame.width, frame.height, frame.format.name
        enc.time_base = in_tb
        enc.open()
        if entry is None:
            if mode is Timestamps.STREAM:
                tb, sync = in_tb, None
            else:
                offset = 0
                if file_start is not None:
                    offset = _round_half_away(-file_start * _AV_TIME_BASE / in_tb)
                tb, sync = 1 / rate, _FfmpegVfrSync(in_tb, rate, offset)
            header = StreamHeader(k, tb, frame.width, frame.height, _sar(stream.codec_context),
                                  frame.format.name)
            yield header
        else:
            header, sync = entry[0], entry[2]
        state[stream.index] = (header, enc, sync)
    header, enc, sync = state[stream.index]
    pts = frame.pts
    if pts is None:
        pts = frame.dts if frame.dts is not None else counts[stream.index]
    frame.pts = None  # the rawvideo encoder only packs; keep it from rescaling
    data = b"".join(bytes(p) for p in enc.encode(frame))
    if sync is None:
        out_pts = pts
        # ffmpeg's muxer fills a missing duration with one frame at the stream's rate.
        duration = _round_half_away(1 / (rate * in_tb))
    else:
        placed = sync.place(pts, frame.duration or 0)
        if placed is None:
            return
        out_pts, duration = placed, 1
    yield FrameChecksum(k, out_pts, out_pts, duration, len(data), hashlib.md5(data).hexdigest())


def frame_checksums(
    path: str | os.PathLike[str], timestamps: Timestamps | str = Timestamps.FFMPEG
) -> Checksums:
    """The framemd5 listing of every video frame of a file.

    Parameters
    ----------
    path : path
        A media file with at least one video stream.
    timestamps : Timestamps or str
        ``"ffmpeg"`` (default: as plain ``ffmpeg -i FILE -map 0:v -f framemd5 -``)
        or ``"stream"`` (the frames' own pts in the stream's time base).

    Returns
    -------
    Checksums
        ``.lines()`` gives the text lines, ``.md5s()`` the hashes.

    Raises
    ------
    InputFileError, DecodeError
        See :func:`iter_frame_checksums`.
    """
    streams: list[StreamHeader] = []
    frames: list[FrameChecksum] = []
    for rec in iter_frame_checksums(path, timestamps):
        (streams if isinstance(rec, StreamHeader) else frames).append(rec)  # type: ignore[arg-type]
    streams.sort(key=lambda s: s.index)
    if len(streams) > 1:
        # ffmpeg's muxer interleaves the streams by dts (as times; ties: lower stream first).
        tbs = {s.index: s.time_base for s in streams}
        frames.sort(key=lambda f: (f.dts * tbs[f.stream], f.stream))
    return Checksums(tuple(streams), tuple(frames))
