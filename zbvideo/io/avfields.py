"""An ``AVStream`` field PyAV 18 does not expose: the stream's sample aspect ratio.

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
"""

from __future__ import annotations

import ctypes
import sys
from fractions import Fraction
from typing import Any

__all__ = ["set_stream_sample_aspect"]

#: Byte offsets in PyAV's ``Stream`` object (Cython: object header, vtable pointer, then
#: ``ptr``, ``container``, ``metadata``, ``codec_context``) on 64-bit CPython.
_PY_PTR, _PY_CONTAINER, _PY_CODEC_CONTEXT = 24, 32, 48
#: Byte offsets in FFmpeg's ``AVStream`` (libavformat 59-62, 64-bit): ``index``,
#: ``time_base``, ``sample_aspect_ratio``, ``avg_frame_rate``.
_AV_INDEX, _AV_TIME_BASE, _AV_SAR, _AV_AVG_RATE = 8, 32, 72, 88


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
