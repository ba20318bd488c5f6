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
   pts: VFR stays VFR and a non-zero first pts stays; a start before 0, which no
   output container shows, moves every stream later by the same amount, with a
   warning: :func:`~zbvideo.io.encode.start_shift`) and muxes them with the copied
   packets.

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

import queue
import threading
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from zbvideo.errors import DecodeError, InvalidArgumentError, ZbVideoError
from zbvideo.io.decode import VideoSource, open_video
from zbvideo.io.encode import (
    EncoderSettings,
    VideoOutput,
    check_encoder,
    default_encoder,
    open_video_output,
)
from zbvideo.io.frames import FrameWarper, copy_frame_props
from zbvideo.io.output import atomic_output, check_container, check_input, check_output
from zbvideo.jobspec import VideoOptions
from zbvideo.maps.base import GridSource
from zbvideo.maps.schedule import GridSchedule
from zbvideo.progress import Progress, warn
from zbvideo.settings import Correction
from zbvideo.stages import END, POLL, StageClock, Stop, drain, get, next_frame, put
from zbvideo.warp import Warper, use_source

__all__ = ["correct_video", "correct_video_file"]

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
        ``start_shift_s`` (seconds every stream was moved later because the input
        starts before 0, else None), ``pix_fmt`` (output), ``input_pix_fmt``, ``crf``,
        ``preset``, ``width``, ``height``, ``chroma_location``, ``on_corrupt``, ``warnings``,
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
        check_container(out_path, opts.codec)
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


class _Job:
    """One correction job: owns the warper, the output and the threads."""

    def __init__(self, source: VideoSource, correction: Correction, opts: VideoOptions,
                 out_path: Path | None) -> None:
        self.source = source
        self.opts = opts
        self.out_path = out_path
        # Sizes, memory and encoder settings are checked before any grid or output.
        fmt = source.fmt
        bpp = sum(np.dtype(pl.dtype).itemsize * pl.channels / (pl.sub_x * pl.sub_y)
                  for pl in fmt.planes)
        correction.check_size(source.width, source.height, filename=source.path,
                              in_bytes_per_pixel=bpp, frames_held=2 * opts.queue_size + 4,
                              grid_sets=1 if opts.keyframes is None else 3)
        self.tf = correction.transform(source.width, source.height, float(source.pixel_aspect))
        if out_path is not None:
            encoder = opts.codec or default_encoder(source.codec, fmt)
            check_encoder(encoder, fmt, (self.tf.width, self.tf.height), crf=opts.crf,
                          preset=opts.encoder_preset, pix_fmt=opts.pix_fmt)
        self.correction = correction
        self.color: dict[str, Any] = {"resample_in": "signal"}
        col = opts.color
        ctx = col.context() if col.uses_config else None
        self.schedule: GridSource | None = None  # made by _make_warper, with the warper
        self._pts0: int | None = None
        self._ctx = ctx
        self.warper: Any = None  # the Warper, made by _make_warper while the decoder starts
        self.frames = 0
        self.clocks = {"decode": StageClock(), "remap": StageClock(), "encode": StageClock()}
        self.skipped: list[tuple[int, int | None]] = []
        self.warnings: list[str] = []
        self.streams: list[dict[str, Any]] = []
        self.enc: EncoderSettings | None = None
        self.pts_synthesized = 0
        self.start_shift: Fraction | None = None  # seconds every stream was moved later
        self._next_pts = 0
        if not source.chroma_location_known and source.fmt.sub_x * source.fmt.sub_y > 1:
            self.warnings_note = (f"chroma location not known (ffprobe not found or the stream "
                                  f"does not say); assumed {source.chroma_location}")
        else:
            self.warnings_note = None
        self._bound_note = _bound_note(self.tf, opts.keyframes, source.rate)

    def _make_warper(self) -> None:
        """Make the warper and its grid source; :meth:`run` calls it once the decoder has
        started, so the first grids are built while the first frames decode.

        The source serves every grid the warper uses (the warper builds none): the λ
        keyframe track's, or the correction's own λ held for the clip (one grid set)."""
        source, correction, opts, col = self.source, self.correction, self.opts, self.opts.color
        colors = source.colors()  # the decoder's, else the container's (MOV colr ...)
        sizes = (source.width, source.height), (self.tf.width, self.tf.height)
        warper: Warper
        if col.linear:  # zbvideo.color: OCIO linear light, same format and tags out
            from zbvideo.color.resample import LinearFrameWarper
            from zbvideo.color.tags import ColorTags

            warper = LinearFrameWarper(
                source.fmt, *sizes, correction.interp, source.chroma_location,
                tags=ColorTags.of(colors["color_primaries"], colors["color_trc"],
                                  colors["colorspace"], colors["color_range"]),
                context=self._ctx, colorspace=col.ocio_colorspace)
        else:
            warper = FrameWarper(source.fmt, *sizes, correction.interp, source.chroma_location,
                                 full_range=colors["color_range"] == 2, float_maps=opts.float_maps)
        self.color = warper.describe()
        track = None if opts.keyframes is None else opts.keyframes.track(source.rate)
        self.schedule = GridSchedule.for_correction(
            correction, track, source.width, source.height, float(source.pixel_aspect),
            layouts=list(warper.layouts.values()))
        use_source(warper, self.schedule)  # grids prepared on the source's worker thread too
        self.schedule.release_grids()  # static: the warper's maps are all the job needs
        self.warper = warper
        for note in warper.assumptions:  # colour tags the stream lacks
            self._warn(note)

    # -- reporting ---------------------------------------------------------------

    def _warn(self, msg: str) -> None:
        self.warnings.append(msg)
        warn(msg)  # shown even with quiet: something of the input is not kept

    def summary(self) -> dict[str, Any]:
        s = self.source
        enc = self.enc
        grids = {} if self.schedule is None else self.schedule.describe()
        return {
            "input": str(s.path),
            "output": None if self.out_path is None else str(self.out_path),
            "null": self.out_path is None,
            "frames": self.frames,
            "frames_skipped": len(self.skipped),
            "pts_synthesized": self.pts_synthesized,
            "start_shift_s": None if self.start_shift is None else float(self.start_shift),
            "skipped": [{"frame": i, "pts": p} for i, p in self.skipped],
            "streams": self.streams,
            "grids_built": grids.get("grids_built", 0),
            **({"keyframes": grids} if self.opts.keyframes is not None else {}),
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
        stop = Stop()
        q_in: queue.Queue = queue.Queue(maxsize=self.opts.queue_size)
        q_out: queue.Queue = queue.Queue(maxsize=self.opts.queue_size)
        copy_idx = {st.index for st in s.other_streams} if (
            tmp is not None and self.opts.copy_streams) else set()
        dec = threading.Thread(target=self._decode_loop, args=(q_in, stop, copy_idx),
                               name="zbvideo-decode", daemon=True)
        enc_thread: threading.Thread | None = None
        out: VideoOutput | None = None
        progress: Progress | None = None
        clock = self.clocks["remap"]
        now = time.perf_counter
        try:
            dec.start()
            if self._bound_note:
                self._warn(self._bound_note)
            self._make_warper()  # its warnings print before the progress bar starts
            progress = Progress(s.expected_frames(), quiet=self.opts.quiet)
            t_wait = now()
            pending: list[Any] = []  # copied packets demuxed before the first frame

            def hold(pkt: Any) -> bool:
                pending.append(pkt)
                return True

            first = next_frame(q_in, stop, hold)
            clock.wait_in += now() - t_wait
            stop.raise_if_failed()
            if first is None:
                raise DecodeError("the video stream holds no decodable frame", filename=s.path)
            if self.warnings_note:
                self.warnings.append(self.warnings_note)  # summary only: common and harmless
            if first.interlaced_frame:
                self._warn(f"{s.path}: the video is interlaced; frames are corrected as whole "
                           "pictures, which mixes the two fields (deinterlace first)")
            if tmp is not None:
                o = self.opts
                out = open_video_output(
                    tmp, self.out_path, s, first, width=self.tf.width, height=self.tf.height,
                    codec=o.codec, crf=o.crf, preset=o.encoder_preset, pix_fmt=o.pix_fmt,
                    threads=o.encoder_threads, copy_streams=o.copy_streams, warn=self._warn)
                self.enc, self.streams = out.settings, out.streams
                if out.shift is not None:
                    self.start_shift = out.shift.seconds
                enc_thread = threading.Thread(
                    target=self._encode_loop, args=(q_out, stop, out),
                    name="zbvideo-encode", daemon=True)
                enc_thread.start()
                for pkt in pending:
                    if not put(q_out, ("packet", pkt), stop):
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
                    raise DecodeError(str(exc), filename=s.path, frame=self.frames,
                                      pts=frame.pts) from None
                if self.enc is not None and self.enc.pix_fmt != s.fmt.name:
                    conv = out_frame.reformat(format=self.enc.pix_fmt)
                    copy_frame_props(out_frame, conv)
                    out_frame = conv
                self.frames += 1
                progress.update()
                t_out = now()
                clock.busy += t_out - t_busy
                if enc_thread is not None and not put(q_out, ("frame", out_frame), stop):
                    break
                t_wait = now()
                clock.wait_out += t_wait - t_out
                frame = next_frame(q_in, stop, lambda pkt: enc_thread is None
                                   or put(q_out, ("packet", pkt), stop))
                clock.wait_in += now() - t_wait
            stop.raise_if_failed()
            if out is not None and enc_thread is not None:
                put(q_out, END, stop)
                while enc_thread.is_alive():
                    enc_thread.join(POLL)
                stop.raise_if_failed()
                out.finish()
                out = None
        except BaseException:
            stop.event.set()
            raise
        finally:
            stop.event.set()
            if progress is not None:
                progress.close()
            drain(q_in)
            drain(q_out)
            dec.join(5)
            if enc_thread is not None:
                enc_thread.join(5)
            if out is not None:
                out.close()  # already failing; atomic_output removes the temporary file

    def _follow_keyframes(self, frame: Any) -> None:
        """Give the warper the grids of this frame's time, ``(pts - pts0) × time_base``, when
        its grid source's differ from the last frame's."""
        assert self.schedule is not None
        if frame.pts is None or frame.time_base is None:
            t = Fraction(self.frames) / (self.source.rate or Fraction(25))
        else:
            if self._pts0 is None:
                self._pts0 = frame.pts
            t = Fraction(frame.pts - self._pts0) * Fraction(frame.time_base)
        _, prepared, changed = self.schedule.frame_at(t)
        if changed:
            self.warper.set_grids(prepared)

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

    def _decode_loop(self, q: queue.Queue, stop: Stop, copy_idx: set[int]) -> None:
        """The decode thread: demuxed packets of copied streams and decoded frames into ``q``."""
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
                if not put(q, item, stop):
                    return
                t_busy = now()
                clock.wait_out += t_busy - t_out
            clock.busy += now() - t_busy
            put(q, END, stop)
        except ZbVideoError as exc:
            stop.fail(exc)
        except Exception as exc:
            stop.fail(DecodeError(f"decoding failed: {exc}", filename=self.source.path))

    def _encode_loop(self, q: queue.Queue, stop: Stop, out: VideoOutput) -> None:
        """The encode thread: frames and copied packets from ``q`` into the output."""
        n = 0
        clock = self.clocks["encode"]
        now = time.perf_counter
        try:
            while True:
                t_wait = now()
                item = get(q, stop)
                t_busy = now()
                clock.wait_in += t_busy - t_wait
                if item is END:
                    if stop():
                        return
                    break
                kind, obj = item
                if kind == "frame":
                    out.encode(obj, n)
                    n += 1
                else:
                    out.copy(obj)
                clock.busy += now() - t_busy
            out.flush()
            clock.busy += now() - t_busy
        except ZbVideoError as exc:
            stop.fail(exc)
        except Exception as exc:
            stop.fail(out.error(exc, f"frame {n}"))


def _bound_note(tf: Any, keyframes: Any, rate: Any) -> str | None:
    """The smoothness bound's warning for the job's own λ(φ) (``--lambda-at`` or each key of
    ``--keyframes``), or None (:func:`zbvideo.maps.smoothness.bound_warning`)."""
    from zbvideo.maps.smoothness import bound_warning

    if keyframes is None:
        return bound_warning(tf, [tf.lam], "--lambda-at")
    track = keyframes.track(rate)
    return bound_warning(tf, [track.field_at(t) for t in track.times], str(keyframes.source))
