"""The streaming video pipeline: decode → remap → encode, overlapped.

:func:`correct_video` corrects one clip. Three stages run at once, joined by
bounded queues (:attr:`VideoOptions.queue_size` items each), so memory stays
flat whatever the clip's length:

1. a *decode* thread demuxes the input, decodes the video stream (FFmpeg
   threads) and passes frames, and the packets of copied streams, on in demux
   order;
2. the calling thread remaps each frame plane by plane in its native format
   through grids built once per job (:class:`~zbvideo.io.frames.FrameWarper`;
   ``cv2.remap`` releases the GIL and uses OpenCV's threads);
3. an *encode* thread encodes the frames (input time base, every frame's own
   pts: VFR stays VFR and a non-zero first pts stays) and muxes them with
   the copied packets.

Kept from the input: colour tags (primaries, transfer, matrix, range; chroma
location when known), HDR static metadata (written by encoders that can, see
:mod:`zbvideo.io.encode`), the display matrix, pixel aspect, frame rate,
time base and pts, container and stream metadata; audio, subtitle, data and
attachment streams are copied packet for packet (see :mod:`zbvideo.io.streams`).
The output holds the video first, then the copied streams in input order (the
summary's ``streams`` maps input to output indices).

Safety: the output is written to a temporary file beside the target and
renamed only when complete (:func:`~zbvideo.io.output.atomic_output`); any
error or Ctrl-C stops all threads and leaves nothing under the target name.
Errors surface as :class:`~zbvideo.errors.DecodeError` /
:class:`~zbvideo.errors.EncodeError` naming the file and frame.

Corrupt frames (policy :attr:`VideoOptions.on_corrupt`): ``"abort"`` (the
default) stops at the first damaged frame with a DecodeError naming it;
``"skip"`` drops damaged frames, counts them in the summary
(``frames_skipped``) and goes on.

Determinism: the same input and settings give bit-identical frames (FFV1
output is bit-exact; remapping is per pixel, whatever the thread count).
"""

from __future__ import annotations

import errno
import queue
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from zbvideo.color.options import ColorOptions
from zbvideo.errors import DecodeError, EncodeError, InvalidArgumentError, ZbVideoError
from zbvideo.io.decode import VideoSource, open_video
from zbvideo.io.encode import (
    EncoderSettings,
    HdrMetadata,
    default_encoder,
    encoder_settings,
)
from zbvideo.io.frames import FrameWarper, copy_frame_props
from zbvideo.io.output import atomic_output, check_input, check_output
from zbvideo.io.streams import add_copy_streams, copy_metadata, timecode_of
from zbvideo.keyframes import Keyframes
from zbvideo.maps.schedule import GridSchedule
from zbvideo.progress import Progress, warn
from zbvideo.settings import Correction

__all__ = ["VideoOptions", "correct_video", "correct_video_file"]

_END = object()
#: Seconds between checks of the stop flag while a queue is full or empty.
_POLL = 0.1
#: Containers that take FFV1 (FFmpeg's muxers with an FFV1 tag).
_FFV1_CONTAINERS = ("matroska", "nut", "avi")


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
        (:class:`~zbvideo.maps.schedule.GridSchedule`).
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
        if self.on_corrupt not in ("abort", "skip"):
            raise InvalidArgumentError(
                f"on_corrupt {self.on_corrupt!r} is not 'abort' or 'skip'")
        if self.queue_size < 1:
            raise InvalidArgumentError(f"queue_size {self.queue_size} must be ≥ 1")
        if self.encoder_threads < 0:
            raise InvalidArgumentError(f"encoder_threads {self.encoder_threads} must be ≥ 0")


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


class _HeaderRejected(Exception):
    """The muxer refused the header; retried once without data streams."""

    def __init__(self, error: EncodeError, had_data: bool) -> None:
        super().__init__(str(error))
        self.error = error
        self.had_data = had_data


class _Stop:
    """Shared stop flag and first error of the worker threads."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.error: BaseException | None = None
        self.lock = threading.Lock()

    def fail(self, exc: BaseException) -> None:
        with self.lock:
            if self.error is None:
                self.error = exc
        self.event.set()

    def __call__(self) -> bool:
        return self.event.is_set()


class _StageClock:
    """Wall seconds one stage spends working and waiting on its queues.

    The stage that limits the job's speed is the one that waits least: the
    others wait for it (``wait_input_s``: for work from upstream;
    ``wait_output_s``: for room downstream).
    """

    __slots__ = ("busy", "wait_in", "wait_out")

    def __init__(self) -> None:
        self.busy = 0.0
        self.wait_in = 0.0
        self.wait_out = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"busy_s": round(self.busy, 3), "wait_input_s": round(self.wait_in, 3),
                "wait_output_s": round(self.wait_out, 3)}


def _put(q: queue.Queue, item: Any, stop: _Stop) -> bool:
    """Put unless stopping; False when stopped."""
    while not stop():
        try:
            q.put(item, timeout=_POLL)
            return True
        except queue.Full:
            continue
    return False


def _get(q: queue.Queue, stop: _Stop) -> Any:
    """Get, or ``_END`` when stopping."""
    while True:
        try:
            return q.get(timeout=_POLL)
        except queue.Empty:
            if stop():
                return _END


def _next_frame(q: queue.Queue, stop: _Stop, on_packet: Callable[[Any], bool]) -> Any:
    """The next decoded frame from the decode queue, or None at the end or on stop.

    Packets of copied streams met on the way go to ``on_packet``, which returns
    False to stop.
    """
    while True:
        item = _get(q, stop)
        if item is _END:
            return None
        kind, obj = item
        if kind == "frame":
            return obj
        if not on_packet(obj):
            return None


def _drain(q: queue.Queue) -> None:
    while True:
        try:
            q.get_nowait()
        except queue.Empty:
            return


def _side_bytes(frame: Any, name: str) -> bytes | None:
    import av

    key = getattr(av.sidedata.sidedata.Type, name)
    sd = frame.side_data.get(key)
    return None if sd is None else bytes(sd)


def correct_video_file(src: Path, dst: str | None, correction: Correction,
                       options: VideoOptions) -> dict[str, Any]:
    """Correct a video file (what ``zbvideo correct`` calls); see :func:`correct_video`."""
    return correct_video(src, dst, correction, options)


def correct_video(src: str | Path, dst: str | Path | None, correction: Correction,
                  options: VideoOptions | None = None) -> dict[str, Any]:
    """Correct one clip.

    Parameters
    ----------
    src : path
        Input video.
    dst : path or None
        Output file (its extension picks the container). Ignored (may be None
        or ``"-"``) with ``options.null``.
    correction : Correction
        The geometry.
    options : VideoOptions, optional
        Codec, quality and job options.

    Returns
    -------
    dict
        JSON-friendly summary: ``input``, ``output`` (None with null),
        ``frames`` (frames corrected), ``frames_skipped``, ``seconds`` (wall),
        ``fps``, ``streams`` (one entry per input stream: encoded, copied or
        dropped), ``grids_built``, ``codec`` (encoder, None with null),
        ``pix_fmt`` (output), ``input_pix_fmt``, ``crf``, ``preset``, ``width``,
        ``height``, ``chroma_location``, ``on_corrupt``, ``warnings``,
        ``correction``, ``stages`` (wall seconds each thread spent working and
        waiting: ``decode``, ``remap`` and, unless null, ``encode``, each with
        ``busy_s``, ``wait_input_s``, ``wait_output_s``; the stage that waits
        least limits the speed).

    Raises
    ------
    InputFileError, OutputFileError, InvalidArgumentError
        Bad input, output or options (before any work).
    DecodeError, EncodeError
        While processing; nothing is left under the output name.
    """
    opts = options or VideoOptions()
    t0 = time.perf_counter()
    src_path = check_input(src)
    out_path: Path | None = None
    if not opts.null:
        if dst is None or str(dst) in ("", "-"):
            raise InvalidArgumentError("an output file is needed (-o OUTPUT), or pass --null")
        out_path = check_output(dst, [src_path], overwrite=opts.overwrite)
        _check_container(out_path, opts.codec)
    source = open_video(src_path, opts.chroma_location)
    job: _Job | None = None
    try:
        job = _Job(source, correction, opts, out_path)
        if out_path is None:
            job.run(None)
        else:
            with atomic_output(out_path, replace=opts.overwrite) as tmp:
                job.run(tmp)
        seconds = time.perf_counter() - t0
        summary = job.summary()
    finally:
        source.close()
        if job is not None and job.schedule is not None:
            job.schedule.close()  # stop the keyframe worker thread, also after an error
    summary.update(seconds=round(seconds, 4),
                   fps=round(job.frames / seconds, 3) if seconds > 0 else None)
    return summary


def _check_container(out: Path, codec: str | None) -> None:
    """Fail early for an encoder the output container cannot hold (e.g. ffv1 in .mp4)."""
    import av

    try:
        fmt = av.format.ContainerFormat(_format_name(out), "w")
    except (ValueError, KeyError, av.error.FFmpegError):
        raise InvalidArgumentError(
            f"{out}: no container format for the extension {out.suffix!r}; "
            "use .mkv, .mp4, .mov, .webm ...") from None
    if codec == "ffv1" and not any(n in fmt.name for n in _FFV1_CONTAINERS):
        raise InvalidArgumentError(
            f"{out}: the {fmt.name} container cannot hold FFV1; write .mkv instead")


def _format_name(out: Path) -> str:
    """FFmpeg muxer for a file name (by extension)."""
    import av

    ext = out.suffix.lower().lstrip(".")
    for name in ("matroska", "mp4", "mov", "webm", "nut", "avi", "mpegts", "ivf"):
        try:
            f = av.format.ContainerFormat(name, "w")
        except (ValueError, av.error.FFmpegError):  # pragma: no cover
            continue
        if ext in f.extensions:
            return name
    return ext


class _Job:
    """One correction job: owns the warper, the output and the threads."""

    def __init__(self, source: VideoSource, correction: Correction, opts: VideoOptions,
                 out_path: Path | None) -> None:
        self.source = source
        self.opts = opts
        self.out_path = out_path
        self.tf = correction.transform(source.width, source.height, float(source.pixel_aspect))
        self.correction = correction
        self.color: dict[str, Any] = {"resample_in": "signal"}
        col = opts.color
        ctx = col.context() if (col.linear or col.ocio_config or col.ocio_colorspace) else None
        self.schedule: GridSchedule | None = None
        self._pts0: int | None = None
        self._ctx = ctx
        self.warper: Any = None  # made by _make_warper, while the decoder starts
        self.frames = 0
        self.clocks = {"decode": _StageClock(), "remap": _StageClock(), "encode": _StageClock()}
        self.skipped: list[tuple[int, int | None]] = []
        self.warnings: list[str] = []
        self.streams: list[dict[str, Any]] = []
        self.enc: EncoderSettings | None = None
        self._tag_frames_sar = False
        self.pts_synthesized = 0
        self._next_pts = 0
        if not source.chroma_location_known and source.fmt.sub_x * source.fmt.sub_y > 1:
            self.warnings_note = (f"chroma location not known (ffprobe not found or the stream "
                                  f"does not say); assumed {source.chroma_location}")
        else:
            self.warnings_note = None

    def _make_warper(self) -> None:
        """Build the grids and the warper; :meth:`run` calls it once the decoder has started,
        so the grid build overlaps the first frames' decoding."""
        source, correction, opts, col = self.source, self.correction, self.opts, self.opts.color
        cc = source.stream.codec_context
        # λ keyframes: a GridSchedule gives each frame's grids (else one grid set per job).
        grids = None
        if opts.keyframes is not None:
            if col.linear:  # linear light resamples every plane at full resolution
                from zbvideo.color.resample import LinearFrameWarper

                layouts = dict(LinearFrameWarper.layouts)
            else:
                layouts = FrameWarper.plane_layouts(source.fmt, source.chroma_location)
            self.schedule = GridSchedule.for_correction(
                correction, opts.keyframes.track(source.rate), source.width, source.height,
                float(source.pixel_aspect), layouts=list(layouts.values()))
            grids = dict(zip(layouts, self.schedule.grids_at(Fraction(0))[0], strict=True))
        if col.linear:  # zbvideo.color: OCIO linear light, same format and tags out
            from zbvideo.color.resample import LinearFrameWarper
            from zbvideo.color.tags import ColorTags

            self.warper = LinearFrameWarper(
                source.fmt, self.tf, correction.interp, source.chroma_location,
                tags=ColorTags.from_av(cc), context=self._ctx, colorspace=col.ocio_colorspace,
                grids=grids)
            self.color = self.warper.describe()
        else:
            self.warper = FrameWarper(source.fmt, self.tf, correction.interp,
                                      source.chroma_location,
                                      full_range=int(cc.color_range) == 2, grids=grids,
                                      float_maps=opts.float_maps)
            if self.schedule is not None:  # fixed-point maps made on the worker thread too
                warper, keys = self.warper, tuple(self.warper.layouts)
                self.schedule.prepare = lambda gs: warper.prepare_grids(
                    dict(zip(keys, gs, strict=True)))
        for note in getattr(self.warper, "assumptions", ()):  # colour tags the stream lacks
            self._warn(note)

    # -- reporting ---------------------------------------------------------------

    def _warn(self, msg: str) -> None:
        self.warnings.append(msg)
        warn(msg)  # shown even with quiet: something of the input is not kept

    def summary(self) -> dict[str, Any]:
        s = self.source
        enc = self.enc
        return {
            "input": str(s.path),
            "output": None if self.out_path is None else str(self.out_path),
            "null": self.out_path is None,
            "frames": self.frames,
            "frames_skipped": len(self.skipped),
            "pts_synthesized": self.pts_synthesized,
            "skipped": [{"frame": i, "pts": p} for i, p in self.skipped],
            "streams": self.streams,
            "grids_built": (self.warper.grids_built if self.schedule is None
                            else self.schedule.grids_built),
            **({} if self.schedule is None else {"keyframes": self.schedule.describe()}),
            "codec": None if enc is None else enc.encoder,
            "crf": None if enc is None else enc.crf,
            "preset": None if enc is None else enc.preset,
            "pix_fmt": s.fmt.name if enc is None else enc.pix_fmt,
            "input_pix_fmt": s.fmt.name,
            "input_codec": s.codec,
            "width": self.tf.width,
            "height": self.tf.height,
            "pixel_aspect": str(s.pixel_aspect),
            "time_base": str(s.time_base),
            "chroma_location": s.chroma_location,
            "chroma_location_known": s.chroma_location_known,
            "on_corrupt": self.opts.on_corrupt,
            "warnings": list(self.warnings),
            "correction": self.correction.describe(self.tf),
            "color": self.color,
            "stages": {k: c.as_dict() for k, c in self.clocks.items()
                       if k != "encode" or self.out_path is not None},
        }

    # -- running -----------------------------------------------------------------

    def run(self, tmp: Path | None) -> None:
        s = self.source
        stop = _Stop()
        q_in: queue.Queue = queue.Queue(maxsize=self.opts.queue_size)
        q_out: queue.Queue = queue.Queue(maxsize=self.opts.queue_size)
        copy_idx = {st.index for st in s.other_streams} if (
            tmp is not None and self.opts.copy_streams) else set()
        dec = threading.Thread(target=self._decode_loop, args=(q_in, stop, copy_idx),
                               name="zbvideo-decode", daemon=True)
        enc_thread: threading.Thread | None = None
        out: Any = None
        progress: Progress | None = None
        clock = self.clocks["remap"]
        now = time.perf_counter
        try:
            dec.start()
            self._make_warper()  # its warnings print before the progress bar starts
            progress = Progress(s.expected_frames(), quiet=self.opts.quiet)
            t_wait = now()
            pending: list[Any] = []  # copied packets demuxed before the first frame

            def hold(pkt: Any) -> bool:
                pending.append(pkt)
                return True

            first = _next_frame(q_in, stop, hold)
            clock.wait_in += now() - t_wait
            self._raise_if_failed(stop)
            if first is None:
                raise DecodeError(f"{s.path}: the video stream holds no decodable frame")
            if self.warnings_note:
                self.warnings.append(self.warnings_note)  # summary only: common and harmless
            if first.interlaced_frame:
                self._warn(f"{s.path}: the video is interlaced; frames are corrected as whole "
                           "pictures, which mixes the two fields (deinterlace first)")
            if tmp is not None:
                out, vstream, cmap = self._open_output(tmp, first)
                enc_thread = threading.Thread(
                    target=self._encode_loop, args=(q_out, stop, out, vstream, cmap),
                    name="zbvideo-encode", daemon=True)
                enc_thread.start()
                for pkt in pending:
                    if not _put(q_out, ("packet", pkt), stop):
                        break
            else:
                self.streams = [{"input_index": s.stream.index, "type": "video",
                                 "codec": s.codec, "action": "corrected (null)"}]
            frame = first
            scratch: Any = None  # the one output frame --null reuses
            while frame is not None and not stop():
                t_busy = now()
                self._fix_pts(frame)  # first, so keyframes see the synthesized pts too
                if self.schedule is not None:
                    self._follow_keyframes(frame)
                try:
                    if enc_thread is None and isinstance(self.warper, FrameWarper):
                        scratch = out_frame = self.warper.warp(frame, scratch)  # null: reuse
                    else:
                        out_frame = self.warper.warp(frame)
                except InvalidArgumentError as exc:  # size or format changed mid-stream
                    raise DecodeError(f"{s.path}: frame {self.frames} (pts {frame.pts}): "
                                      f"{exc}") from None
                if self.enc is not None and self.enc.pix_fmt != s.fmt.name:
                    conv = out_frame.reformat(format=self.enc.pix_fmt)
                    copy_frame_props(out_frame, conv)
                    out_frame = conv
                self.frames += 1
                progress.update()
                t_out = now()
                clock.busy += t_out - t_busy
                if enc_thread is not None and not _put(q_out, ("frame", out_frame), stop):
                    break
                t_wait = now()
                clock.wait_out += t_wait - t_out
                frame = _next_frame(q_in, stop, lambda pkt: enc_thread is None
                                    or _put(q_out, ("packet", pkt), stop))
                clock.wait_in += now() - t_wait
            self._raise_if_failed(stop)
            if enc_thread is not None:
                _put(q_out, _END, stop)
                while enc_thread.is_alive():
                    enc_thread.join(_POLL)
                self._raise_if_failed(stop)
                try:
                    out.close()
                except Exception as exc:
                    raise self._encode_error(exc, "finishing the file") from None
                out = None
        except BaseException:
            stop.event.set()
            raise
        finally:
            stop.event.set()
            if progress is not None:
                progress.close()
            _drain(q_in)
            _drain(q_out)
            dec.join(5)
            if enc_thread is not None:
                enc_thread.join(5)
            if out is not None:
                try:
                    out.close()
                except Exception:
                    pass  # already failing; atomic_output removes the temporary file

    def _follow_keyframes(self, frame: Any) -> None:
        """Give the warper the grids of this frame's time, ``(pts - pts0) × time_base``."""
        assert self.schedule is not None
        if frame.pts is None or frame.time_base is None:
            t = Fraction(self.frames) / (self.source.rate or Fraction(25))
        else:
            if self._pts0 is None:
                self._pts0 = frame.pts
            t = Fraction(frame.pts - self._pts0) * Fraction(frame.time_base)
        grids, prepared, changed = self.schedule.frame_at(t)
        if changed:
            self.warper.set_grids(prepared if prepared is not None
                                  else dict(zip(self.warper.layouts, grids, strict=True)))

    def _fix_pts(self, frame: Any) -> None:
        """Give frames without a pts (raw elementary streams) one, from the frame rate."""
        if frame.pts is None:
            pts = frame.best_effort_timestamp
            if pts is None:
                pts = self._next_pts
            frame.pts = pts
            if not self.pts_synthesized:
                self._warn(f"{self.source.path}: the video has no timestamps; frame times are "
                           f"derived from its frame rate {self.source.rate or 25}")
            self.pts_synthesized += 1
        rate = self.source.rate or Fraction(25)
        step = frame.duration or max(1, round(1 / (rate * self.source.time_base)))
        self._next_pts = frame.pts + step

    def _raise_if_failed(self, stop: _Stop) -> None:
        if stop.error is not None:
            raise stop.error

    def _decode_loop(self, q: queue.Queue, stop: _Stop, copy_idx: set[int]) -> None:
        clock = self.clocks["decode"]
        now = time.perf_counter
        try:
            t_busy = now()
            for item in self.source.packets_and_frames(
                    copy_idx, self.opts.on_corrupt, stop,
                    on_skip=lambda i, p: self.skipped.append((i, p)),
                    on_warning=self._warn):
                t_out = now()
                clock.busy += t_out - t_busy
                if not _put(q, item, stop):
                    return
                t_busy = now()
                clock.wait_out += t_busy - t_out
            clock.busy += now() - t_busy
            _put(q, _END, stop)
        except ZbVideoError as exc:
            stop.fail(exc)
        except Exception as exc:
            stop.fail(DecodeError(f"{self.source.path}: decoding failed: {exc}"))

    def _encode_error(self, exc: BaseException, where: str) -> EncodeError:
        target = self.out_path
        if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
            return EncodeError(f"{target}: no space left on the device while {where}; "
                               "nothing was written under the output name")
        return EncodeError(f"{target}: encoding failed while {where}: {exc}; "
                           "nothing was written under the output name")

    def _encode_loop(self, q: queue.Queue, stop: _Stop, out: Any, vstream: Any,
                     cmap: dict[int, Any]) -> None:
        n = 0
        sar = _SarTagger(self.source.pixel_aspect) if self._tag_frames_sar else None
        clock = self.clocks["encode"]
        now = time.perf_counter
        try:
            while True:
                t_wait = now()
                item = _get(q, stop)
                t_busy = now()
                clock.wait_in += t_busy - t_wait
                if item is _END:
                    if stop():
                        return
                    break
                kind, obj = item
                if kind == "frame":
                    where = f"encoding frame {n} (pts {obj.pts})"
                    try:
                        if sar is not None:
                            obj = sar(obj)
                        out.mux(vstream.encode(obj))
                    except Exception as exc:
                        raise self._encode_error(exc, where) from None
                    n += 1
                else:
                    ost = cmap.get(obj.stream.index)
                    if ost is None:
                        continue
                    obj.stream = ost
                    try:
                        out.mux(obj)
                    except Exception as exc:
                        raise self._encode_error(
                            exc, f"copying a packet of stream #{ost.index}") from None
                clock.busy += now() - t_busy
            try:
                out.mux(vstream.encode(None))
            except Exception as exc:
                raise self._encode_error(exc, "flushing the encoder") from None
            clock.busy += now() - t_busy
        except ZbVideoError as exc:
            stop.fail(exc)
        except Exception as exc:
            stop.fail(self._encode_error(exc, f"frame {n}"))

    def _open_output(self, tmp: Path, first: Any) -> tuple[Any, Any, dict[int, Any]]:
        """Open the output container and add the video and copied streams."""

        s = self.source
        o = self.opts
        hdr = HdrMetadata.from_side_data(_side_bytes(first, "MASTERING_DISPLAY_METADATA"),
                                         _side_bytes(first, "CONTENT_LIGHT_LEVEL"))
        encoder = o.codec or default_encoder(s.codec, s.fmt)
        enc = encoder_settings(
            encoder, s.fmt, crf=o.crf, preset=o.encoder_preset, pix_fmt=o.pix_fmt,
            hdr=hdr if (hdr.has_mastering or hdr.has_cll) else None,
            prores_profile=s.profile if s.codec == "prores" else None,
            threads=o.encoder_threads)
        self.enc = enc
        for w in enc.warnings:
            self._warn(w)
        try:
            return self._try_open(tmp, first, enc, encoder, skip_data=False)
        except _HeaderRejected as rej:
            if not rej.had_data:
                raise rej.error from None
        return self._try_open(tmp, first, enc, encoder, skip_data=True)

    def _try_open(self, tmp: Path, first: Any, enc: EncoderSettings, encoder: str,
                  skip_data: bool) -> tuple[Any, Any, dict[int, Any]]:
        """Open the output with every copyable stream (or without data streams)."""
        import av

        s = self.source
        o = self.opts
        try:
            out = av.open(str(tmp), "w", format=_format_name(self.out_path or tmp))
        except av.error.FFmpegError as exc:
            raise EncodeError(f"{self.out_path}: cannot create the output ({exc})") from None
        try:
            copy_metadata(dict(s.container.metadata), out)
            rate = s.rate or Fraction(25)
            try:
                vs = out.add_stream(encoder, rate=rate)
            except ValueError as exc:
                raise InvalidArgumentError(
                    f"{self.out_path}: the {out.format.name} container cannot hold {encoder} "
                    f"({exc}); choose another --codec or output extension") from None
            cc = vs.codec_context
            # PyAV defaults encoders to slice threads; FFmpeg's (and x264's) own default is
            # frame + slice, which for libx264 means frame threads: faster and as ffmpeg does.
            cc.thread_type = "AUTO"
            cc.width = self.tf.width
            cc.height = self.tf.height
            cc.pix_fmt = enc.pix_fmt
            cc.time_base = s.time_base
            vs.time_base = s.time_base
            cc.framerate = rate
            warnings: list[str] = []
            cc.sample_aspect_ratio = s.pixel_aspect
            # FFV1 stores the pixel aspect from each frame, which PyAV cannot set
            # directly: frames then go through a setsar filter. VP9 has no field for it.
            self._tag_frames_sar = encoder == "ffv1" and s.pixel_aspect != 1
            if encoder == "libvpx-vp9" and s.pixel_aspect != 1:
                warnings.append(f"libvpx-vp9 cannot store the pixel aspect {s.pixel_aspect}; "
                                "the output shows square pixels (use another --codec)")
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
            cmap: dict[int, Any] = {}
            self.streams = []
            copies = list(s.other_streams) if o.copy_streams else []
            for st in copies:
                tc = timecode_of(st)
                if tc is not None and "timecode" not in {k.lower() for k in vs.metadata}:
                    vs.metadata["timecode"] = tc
            added, report = add_copy_streams(out, copies, skip_data=skip_data)
            cmap.update(added)
            by_index = {r.index: r for r in report}
            for st in s.container.streams:
                if st.index == s.stream.index:
                    self.streams.append({"input_index": st.index, "type": "video",
                                         "codec": s.codec, "action": "encoded",
                                         "encoder": encoder, "output_index": vs.index})
                elif st.index in by_index:
                    r = by_index[st.index]
                    self.streams.append(r.as_dict())
                    if r.output_index is None and r.action is None:
                        warnings.append(f"stream #{r.index} ({r.type}, {r.codec}) is not "
                                        f"copied: {r.reason}")
            try:
                out.start_encoding()
            except Exception as exc:
                err = self._encode_error(exc, "opening the encoder and writing the header")
                had_data = any(str(st.type) in ("data", "attachment") for st in out.streams)
                raise _HeaderRejected(err, had_data and not skip_data) from None
            for w in warnings:
                self._warn(w)
            return out, vs, cmap
        except BaseException:
            out.close()
            raise
