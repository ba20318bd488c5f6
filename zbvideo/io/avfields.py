"""``AVStream`` fields PyAV 18 does not expose: sample aspect ratio, frame rate, codec tag.

Muxers read the pixel aspect from two places: MP4/MOV's ``pasp`` atom comes from the
codec parameters (PyAV's ``codec_context.sample_aspect_ratio``), but Matroska's and
WebM's DisplayWidth/DisplayHeight come only from ``AVStream.sample_aspect_ratio``, which
PyAV reads (``VideoStream.sample_aspect_ratio`` guesses it) but never writes. Codecs
whose bitstream carries the ratio (H.264, HEVC) hide the gap, since readers take it from
the decoder; FFV1 (per frame only), ProRes and VP9 in Matroska came out with none.

:func:`set_stream_sample_aspect` writes the field through :mod:`ctypes`, the way the
``ffmpeg`` command sets it before the header is written. The memory layout is checked
before anything is written: the PyAV object must hold its container and codec context
where the layout says, and the ``AVStream`` must show the stream's index, time base,
frame rate and an unset ratio. On any mismatch (another PyAV or FFmpeg layout, another
Python) nothing is written and the function returns False.

Data streams (telemetry, timecode) have no codec context in PyAV, so two more fields are
out of its reach: the codec tag (``AVCodecParameters.codec_tag``, the track's fourcc such
as ``gpmd``, ``tmcd``), read by :func:`stream_codec_tag` to know which tracks a muxer can
write, and the frame rate (``AVStream.avg_frame_rate``), which FFmpeg's MOV muxer needs
on a copied ``tmcd`` track (its sample description holds the timecode's frame duration):
:func:`stream_frame_rate` reads it and :func:`set_stream_frame_rate` writes it, the way
``ffmpeg`` copies it in a stream copy. The same checks come first.
"""

from __future__ import annotations

import ctypes
import sys
from fractions import Fraction
from typing import Any

__all__ = ["set_stream_frame_rate", "set_stream_sample_aspect", "stream_codec_tag",
           "stream_frame_rate"]

#: Byte offsets in PyAV's ``Stream`` object (Cython: object header, vtable pointer, then
#: ``ptr``, ``container``, ``metadata``, ``codec_context``) on 64-bit CPython.
_PY_PTR, _PY_CONTAINER, _PY_CODEC_CONTEXT = 24, 32, 48
#: Byte offsets in FFmpeg's ``AVStream`` (libavformat 59-62, 64-bit): ``index``,
#: ``time_base``, ``sample_aspect_ratio``, ``avg_frame_rate``.
_AV_INDEX, _AV_TIME_BASE, _AV_SAR, _AV_AVG_RATE = 8, 32, 72, 88
#: ``AVStream.codecpar`` and, in ``AVCodecParameters``, ``codec_type`` and ``codec_tag``.
_AV_CODECPAR, _PAR_TYPE, _PAR_TAG = 16, 0, 8
#: ``AVMediaType`` of each PyAV stream type.
_MEDIA_TYPES = {"video": 0, "audio": 1, "data": 2, "subtitle": 3, "attachment": 4}


def _pointer(address: int) -> int:
    return ctypes.c_void_p.from_address(address).value or 0


def _rational(address: int) -> tuple[int, int]:
    return (ctypes.c_int.from_address(address).value,
            ctypes.c_int.from_address(address + 4).value)


def _same(pair: tuple[int, int], value: Fraction | None) -> bool:
    if value is None:
        return pair[0] == 0
    return pair[1] != 0 and Fraction(*pair) == value


def set_stream_sample_aspect(stream: Any, sar: Fraction) -> bool:
    """Set an output video stream's ``AVStream.sample_aspect_ratio`` before its header.

    Parameters
    ----------
    stream : av.video.stream.VideoStream
        A stream of an output container, before ``start_encoding``; its ``time_base``
        and rate already set.
    sar : Fraction
        The sample (pixel) aspect ratio, width/height of one pixel, > 0.

    Returns
    -------
    bool
        True when written; False when the layout could not be confirmed (nothing
        written).
    """
    if (sys.implementation.name != "cpython" or ctypes.sizeof(ctypes.c_void_p) != 8
            or sar <= 0 or sar.numerator > 2**31 - 1 or sar.denominator > 2**31 - 1):
        return False
    base = id(stream)
    if (_pointer(base + _PY_CONTAINER) != id(stream.container)
            or _pointer(base + _PY_CODEC_CONTEXT) != id(stream.codec_context)):
        return False
    av_stream = _pointer(base + _PY_PTR)
    if not av_stream:
        return False
    if (ctypes.c_int.from_address(av_stream + _AV_INDEX).value != stream.index
            or not _same(_rational(av_stream + _AV_TIME_BASE), stream.time_base)
            or not _same(_rational(av_stream + _AV_AVG_RATE), stream.average_rate)
            or _rational(av_stream + _AV_SAR)[0] != 0):
        return False
    ctypes.c_int.from_address(av_stream + _AV_SAR).value = sar.numerator
    ctypes.c_int.from_address(av_stream + _AV_SAR + 4).value = sar.denominator
    return True


def _checked_av_stream(stream: Any) -> int:
    """The ``AVStream`` address of a PyAV stream once the layout is confirmed, else 0.

    Confirmed: 64-bit CPython; the PyAV object holds its container and codec context (or
    None) where the layout says; the ``AVStream`` shows the stream's index and time base
    and its codec parameters the stream's media type.
    """
    if sys.implementation.name != "cpython" or ctypes.sizeof(ctypes.c_void_p) != 8:
        return 0
    media = _MEDIA_TYPES.get(str(getattr(stream, "type", "")))
    if media is None:
        return 0
    base = id(stream)
    if (_pointer(base + _PY_CONTAINER) != id(stream.container)
            or _pointer(base + _PY_CODEC_CONTEXT) != id(stream.codec_context)):
        return 0
    av_stream = _pointer(base + _PY_PTR)
    if not av_stream:
        return 0
    if (ctypes.c_int.from_address(av_stream + _AV_INDEX).value != stream.index
            or not _same(_rational(av_stream + _AV_TIME_BASE), stream.time_base)):
        return 0
    par = _pointer(av_stream + _AV_CODECPAR)
    if not par or ctypes.c_int.from_address(par + _PAR_TYPE).value != media:
        return 0
    return av_stream


def stream_codec_tag(stream: Any) -> str | None:
    """The codec tag (fourcc) of a stream's codec parameters, such as ``"gpmd"``.

    Parameters
    ----------
    stream : av.stream.Stream
        Any stream of an open container (data streams included).

    Returns
    -------
    str or None
        The four characters (Latin-1); None when the tag is 0, is not printable or the
        layout could not be confirmed.
    """
    av_stream = _checked_av_stream(stream)
    if not av_stream:
        return None
    par = _pointer(av_stream + _AV_CODECPAR)
    raw = ctypes.c_uint32.from_address(par + _PAR_TAG).value.to_bytes(4, "little")
    if not all(32 <= b < 127 for b in raw):
        return None
    return raw.decode("latin-1")


def stream_frame_rate(stream: Any) -> Fraction | None:
    """A stream's ``AVStream.avg_frame_rate`` (data streams included), None when unset."""
    av_stream = _checked_av_stream(stream)
    if not av_stream:
        return None
    num, den = _rational(av_stream + _AV_AVG_RATE)
    return Fraction(num, den) if num > 0 and den > 0 else None


def set_stream_frame_rate(stream: Any, rate: Fraction) -> bool:
    """Set an output stream's ``AVStream.avg_frame_rate`` before its header is written.

    Parameters
    ----------
    stream : av.stream.Stream
        A stream of an output container (a copied data stream), before
        ``start_encoding``, whose frame rate is still unset.
    rate : Fraction
        Frames per second, > 0.

    Returns
    -------
    bool
        True when written; False when the layout could not be confirmed or a rate is
        already set (nothing written).
    """
    if rate <= 0 or rate.numerator > 2**31 - 1 or rate.denominator > 2**31 - 1:
        return False
    av_stream = _checked_av_stream(stream)
    if not av_stream or _rational(av_stream + _AV_AVG_RATE)[0] != 0:
        return False
    ctypes.c_int.from_address(av_stream + _AV_AVG_RATE).value = rate.numerator
    ctypes.c_int.from_address(av_stream + _AV_AVG_RATE + 4).value = rate.denominator
    return True
