"""Deterministic generators of small test media (PyAV only).

Every generator writes the same bytes for the same arguments on the same PyAV
build: pixel content is computed with numpy from the frame index (no clocks,
no random state without a fixed seed), encoders run single-threaded.

Pictures are written plane by plane in the clip's native pixel format (no
round trip through 8-bit RGB), so 10/12-bit clips carry real 10/12-bit data and
the chroma planes hold exactly the values the pattern defines.

Functions
---------
make_clip            video (optionally + AAC audio) in any codec / pix_fmt / timing
make_hdr10_clip      10-bit HEVC tagged BT.2020/PQ with HDR10 side data + AAC
make_audio_only      an AAC-only file
make_timecode_clip   a .mov with a timecode (tmcd) track
make_klv_clip        an MPEG-TS with H.264 video and a KLV data (telemetry) stream
make_multi_video     a Matroska file with several FFV1 video streams
make_truncated       the first part of a file
make_zero_byte       an empty file
make_corrupt_middle  a copy with the bytes of one mid-file video packet scrambled
pattern_rgb          the synthetic pictures (moving edges, coloured edges ...)
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "HDR10_MASTER_DISPLAY",
    "HDR10_MAX_CLL",
    "ClipInfo",
    "fill_frame",
    "make_audio_only",
    "make_clip",
    "make_corrupt_middle",
    "make_hdr10_clip",
    "make_klv_clip",
    "make_multi_video",
    "make_timecode_clip",
    "make_truncated",
    "make_zero_byte",
    "pattern_rgb",
]

#: x265 ``master-display`` of the HDR10 clip: Display P3 primaries, D65 white, in
#: units of 0.00002 (chromaticity) and 0.0001 cd/m² (luminance): 1000 / 0.0001 cd/m².
HDR10_MASTER_DISPLAY = "G(13250,34500)B(7500,3000)R(34000,16000)WP(15635,16450)L(10000000,1)"
#: x265 ``max-cll``: MaxCLL 1000 cd/m², MaxFALL 400 cd/m².
HDR10_MAX_CLL = "1000,400"

PATTERNS = ("edges", "color_edges", "gradient", "noise", "flat")

#: Muxer options that leave out what differs between runs (Matroska's random segment
#: UID and date, the library version strings).
_BITEXACT = {"fflags": "+bitexact"}


@dataclass(frozen=True)
class ClipInfo:
    """What a generator wrote.

    Attributes
    ----------
    path : Path
        The file.
    pts : list of int
        The pts of every video frame, in ``time_base`` units, in display order.
    time_base : Fraction
        The time base the frames were given to the encoder with (the muxer may
        store another one; read the file to know).
    """

    path: Path
    pts: list[int]
    time_base: Fraction


# --------------------------------------------------------------------------------------
# Pictures
# --------------------------------------------------------------------------------------


def pattern_rgb(pattern: str, index: int, width: int, height: int) -> NDArray[np.float64]:
    """One synthetic picture.

    Parameters
    ----------
    pattern : str
        ``edges``: black/white vertical and horizontal bars with sharp edges that
        move 2 px per frame, plus a diagonal; ``color_edges``: saturated red,
        green, blue, yellow, magenta and cyan blocks on grey with sharp edges
        (for chroma-on-luma tests), shifted 2 px per frame; ``gradient``: smooth
        ramps; ``noise``: seeded uniform noise (seed = index); ``flat``: mid grey.
    index : int
        Frame index (moves the pattern).
    width, height : int
        Size in pixels.

    Returns
    -------
    numpy.ndarray, shape (height, width, 3), float64 in [0, 1]
        Linear-ish RGB code values (no transfer function is implied).
    """
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    if pattern == "edges":
        period = max(8, width // 6)
        bars_v = ((x + 2 * index) // (period // 2)) % 2
        bars_h = ((y + index) // max(4, height // 5)) % 2
        diag = (np.abs((x - 2 * index) - y * width / max(height, 1)) < 1.5).astype(np.float64)
        v = np.clip(0.7 * bars_v + 0.3 * bars_h + diag, 0, 1)
        return np.repeat(v[..., None], 3, axis=2)
    if pattern == "color_edges":
        colours = np.array(
            [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1]], np.float64
        )
        img = np.full((height, width, 3), 0.5)
        bw = max(4, width // 8)
        bh = max(4, height // 4)
        for k, col in enumerate(colours):
            x0 = (k * (width // 6) + 2 * index) % max(1, width - bw)
            y0 = ((k % 3) * (height // 3) + index) % max(1, height - bh)
            # Blocks start on even pixels so 4:2:0 chroma has sharp edges too.
            x0 -= x0 % 2
            y0 -= y0 % 2
            img[y0 : y0 + bh, x0 : x0 + bw] = col
        return img
    if pattern == "gradient":
        r = x / max(width - 1, 1)
        g = y / max(height - 1, 1)
        b = 0.5 + 0.5 * np.sin(2 * np.pi * (r + g + index / 10.0)) * 0.8
        return np.stack([r, g, b], axis=2)
    if pattern == "noise":
        rng = np.random.default_rng(index)
        return rng.random((height, width, 3))
    if pattern == "flat":
        return np.full((height, width, 3), 0.5)
    raise ValueError(f"unknown pattern {pattern!r}; one of {', '.join(PATTERNS)}")


def _rgb_to_ycbcr(rgb: NDArray[np.float64], matrix: str) -> NDArray[np.float64]:
    """Non-constant-luminance R'G'B' → Y'CbCr (Y in [0,1], Cb/Cr in [-0.5, 0.5])."""
    kr, kb = {"bt709": (0.2126, 0.0722), "bt2020": (0.2627, 0.0593), "bt601": (0.299, 0.114)}[
        matrix
    ]
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    yy = kr * r + (1 - kr - kb) * g + kb * b
    cb = (b - yy) / (2 * (1 - kb))
    cr = (r - yy) / (2 * (1 - kr))
    return np.stack([yy, cb, cr], axis=2)


def _subsample(plane: NDArray[np.float64], sx: int, sy: int) -> NDArray[np.float64]:
    """Box-average ``sx × sy`` blocks (edge blocks of odd sizes average what exists)."""
    if sx == 1 and sy == 1:
        return plane
    h, w = plane.shape
    ph, pw = -(-h // sy) * sy, -(-w // sx) * sx
    padded = np.pad(plane, ((0, ph - h), (0, pw - w)), mode="edge")
    return padded.reshape(ph // sy, sy, pw // sx, sx).mean(axis=(1, 3))


def _quant(v: NDArray[np.float64], lo: float, hi: float, bits: int) -> NDArray[np.integer]:
    """Quantise [0,1] (or [-0.5,0.5] with offset already added) to a code range."""
    scale = 1 << (bits - 8)
    code = np.rint((lo + v * (hi - lo)) * scale)
    dtype = np.uint8 if bits <= 8 else np.uint16
    return np.clip(code, 0, (1 << bits) - 1).astype(dtype)


def _write_plane(frame: av.VideoFrame, index: int, data: NDArray[np.integer]) -> None:
    """Copy a (rows, cols[, comps]) array into plane ``index`` of ``frame`` (honours line size)."""
    plane = frame.planes[index]
    flat = np.ascontiguousarray(data).reshape(data.shape[0], -1)
    row_bytes = flat.shape[1] * flat.dtype.itemsize
    buf = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)
    buf[: flat.shape[0], :row_bytes] = flat.view(np.uint8).reshape(flat.shape[0], row_bytes)


def fill_frame(
    rgb: NDArray[np.float64],
    pix_fmt: str,
    matrix: str = "bt709",
    full_range: bool = False,
    alpha: NDArray[np.float64] | None = None,
) -> av.VideoFrame:
    """A VideoFrame of ``pix_fmt`` holding ``rgb``, written plane by plane.

    Parameters
    ----------
    rgb : numpy.ndarray, shape (H, W, 3), float in [0, 1]
        R'G'B' code values.
    pix_fmt : str
        ``yuv420p``, ``yuv422p``, ``yuv444p`` (and their ``10le``/``12le``
        forms), ``yuva420p``, ``gray``, ``gray10le``, ``rgb24``, ``rgba``,
        ``gbrp``, ``gbrp10le``, ``bgr0``.
    matrix : str
        Y'CbCr matrix: ``bt709``, ``bt2020`` or ``bt601``.
    full_range : bool
        Full (JPEG) range instead of limited (16-235 / 16-240 at 8 bits).
    alpha : numpy.ndarray, shape (H, W), optional
        Alpha in [0, 1] for formats with alpha (default opaque).

    Returns
    -------
    av.VideoFrame
    """
    h, w = rgb.shape[:2]
    frame = av.VideoFrame(w, h, pix_fmt)
    fmt = frame.format
    bits = fmt.components[0].bits
    a = np.ones((h, w)) if alpha is None else alpha
    if pix_fmt.startswith(("yuv", "yuva", "gray")):
        ycc = _rgb_to_ycbcr(rgb, matrix)
        ylo, yhi = (0.0, 255.0) if full_range else (16.0, 235.0)
        clo, chi = (0.0, 255.0) if full_range else (16.0, 240.0)
        _write_plane(frame, 0, _quant(ycc[..., 0], ylo, yhi, bits))
        if pix_fmt.startswith("gray"):
            return frame
        sx = 1 << _log2_ratio(w, frame.planes[1].width)
        sy = 1 << _log2_ratio(h, frame.planes[1].height)
        for k in (1, 2):
            c = _subsample(ycc[..., k], sx, sy) + 0.5
            # Full-range chroma: 128 ± 127.5 → clip; limited: 16..240.
            _write_plane(frame, k, _quant(c, clo, chi, bits))
        if pix_fmt.startswith("yuva"):
            _write_plane(frame, 3, _quant(a, 0.0, 255.0, bits))
        return frame
    if pix_fmt.startswith("gbrp"):
        for k, ch in ((0, 1), (1, 2), (2, 0)):  # planes are G, B, R
            _write_plane(frame, k, _quant(rgb[..., ch], 0.0, 255.0, bits))
        return frame
    packed = {
        "rgb24": (0, 1, 2),
        "bgr24": (2, 1, 0),
        "rgba": (0, 1, 2, 3),
        "bgra": (2, 1, 0, 3),
        "bgr0": (2, 1, 0, 4),
        "rgb0": (0, 1, 2, 4),
    }
    if pix_fmt in packed:
        chans = np.concatenate([rgb, a[..., None], np.zeros((h, w, 1))], axis=2)
        order = packed[pix_fmt]
        _write_plane(frame, 0, _quant(chans[..., list(order)], 0.0, 255.0, 8))
        return frame
    raise ValueError(f"fill_frame does not know how to write {pix_fmt!r}")


def _log2_ratio(full: int, sub: int) -> int:
    """log2 of the subsampling factor between a full-size and a chroma-size dimension."""
    k = 0
    while -(-full // (1 << k)) != sub:
        k += 1
        if k > 3:
            raise ValueError(f"plane size {sub} is not a subsampling of {full}")
    return k


# --------------------------------------------------------------------------------------
# Clips
# --------------------------------------------------------------------------------------


def _sine_audio_frames(
    n_samples: int, rate: int = 48000, layout: str = "stereo", chunk: int = 1024
) -> list[av.AudioFrame]:
    """Deterministic fltp sine frames (440 Hz left, 660 Hz right)."""
    t = np.arange(n_samples) / rate
    data = np.stack([0.3 * np.sin(2 * np.pi * 440 * t), 0.3 * np.sin(2 * np.pi * 660 * t)])
    data = data.astype(np.float32)
    frames = []
    for start in range(0, n_samples, chunk):
        block = np.ascontiguousarray(data[:, start : start + chunk])
        fr = av.AudioFrame.from_ndarray(block, format="fltp", layout=layout)
        fr.sample_rate = rate
        fr.pts = start
        fr.time_base = Fraction(1, rate)
        frames.append(fr)
    return frames


def make_clip(
    path: str | os.PathLike[str],
    *,
    codec: str = "libx264",
    pix_fmt: str = "yuv420p",
    size: tuple[int, int] = (64, 48),
    n_frames: int = 6,
    rate: Fraction | int = 25,
    time_base: Fraction | None = None,
    pts: Sequence[int] | None = None,
    start_pts: int = 0,
    pattern: str = "edges",
    codec_options: Mapping[str, str] | None = None,
    color: Mapping[str, object] | None = None,
    matrix: str = "bt709",
    full_range: bool = False,
    audio: bool = False,
    metadata: Mapping[str, str] | None = None,
    stream_metadata: Mapping[str, str] | None = None,
    gop: int | None = None,
    bframes: int | None = None,
    sample_aspect_ratio: Fraction | None = None,
) -> ClipInfo:
    """Write a small clip.

    Parameters
    ----------
    path : path
        Output file; the container comes from its extension (.mkv, .mp4, .mov, .nut).
    codec : str
        Encoder name (``libx264``, ``libx265``, ``ffv1``, ``libvpx-vp9`` ...).
    pix_fmt : str
        Pixel format given to the encoder (see :func:`fill_frame`).
    size : (int, int)
        ``(width, height)`` in pixels.
    n_frames : int
        Number of frames (ignored when ``pts`` is given).
    rate : Fraction or int
        Nominal frame rate.
    time_base : Fraction, optional
        Time base of the frames' pts (default ``1/rate``).
    pts : sequence of int, optional
        Explicit pts of every frame in ``time_base`` units (variable frame rate).
    start_pts : int
        Added to every pts (a clip that does not start at 0).
    pattern : str
        See :func:`pattern_rgb`.
    codec_options : mapping, optional
        Extra encoder options (``crf``, ``x265-params`` ...).
    color : mapping, optional
        Colour tags set on the encoder: ``color_primaries``, ``color_trc``,
        ``colorspace``, ``color_range`` (PyAV enum values or ints).
    matrix : str
        Matrix used to compute Y'CbCr from the pattern.
    full_range : bool
        Write full-range samples.
    audio : bool
        Add a 48 kHz stereo AAC track as long as the video.
    metadata, stream_metadata : mapping, optional
        Container and video-stream metadata.
    gop, bframes : int, optional
        Keyframe interval and number of B-frames.
    sample_aspect_ratio : Fraction, optional
        Pixel aspect ratio written by the encoder (anamorphic footage), e.g. 4/3.

    Returns
    -------
    ClipInfo
    """
    path = Path(path)
    rate = Fraction(rate)
    tb = time_base if time_base is not None else 1 / rate
    frame_pts = list(pts) if pts is not None else list(range(n_frames))
    if pts is None and time_base is not None:
        step = (1 / rate) / tb
        frame_pts = [round(i * step) for i in range(n_frames)]
    frame_pts = [p + start_pts for p in frame_pts]
    w, h = size
    with av.open(str(path), "w", options=_BITEXACT) as out:
        out.metadata.update(dict(metadata or {}))
        vs = out.add_stream(codec, rate=rate, options=dict(codec_options or {}))
        vs.width, vs.height, vs.pix_fmt = w, h, pix_fmt
        cc = vs.codec_context
        cc.time_base = tb
        cc.thread_count = 1
        if gop is not None:
            cc.gop_size = gop
        if bframes is not None:
            cc.max_b_frames = bframes
        if sample_aspect_ratio is not None:
            cc.sample_aspect_ratio = Fraction(sample_aspect_ratio)
        for key, value in (color or {}).items():
            setattr(cc, key, value)
        if stream_metadata:
            vs.metadata.update(stream_metadata)
        astream = None
        if audio:
            astream = out.add_stream("aac", rate=48000, layout="stereo")
            astream.codec_context.thread_count = 1
        for i, p in enumerate(frame_pts):
            frame = fill_frame(
                pattern_rgb(pattern, i, w, h), pix_fmt, matrix=matrix, full_range=full_range
            )
            frame.pts = p
            frame.time_base = tb
            for key, value in (color or {}).items():
                setattr(frame, key, value)
            out.mux(vs.encode(frame))
        out.mux(vs.encode())
        if astream is not None:
            dur = (frame_pts[-1] - frame_pts[0] + 1) * tb if frame_pts else Fraction(0)
            for fr in _sine_audio_frames(int(dur * 48000)):
                out.mux(astream.encode(fr))
            out.mux(astream.encode())
    return ClipInfo(path, frame_pts, tb)


def make_hdr10_clip(
    path: str | os.PathLike[str],
    *,
    size: tuple[int, int] = (128, 72),
    n_frames: int = 6,
    rate: Fraction | int = 25,
    pattern: str = "color_edges",
    audio: bool = True,
) -> ClipInfo:
    """A 10-bit HEVC HDR10 clip: yuv420p10le, BT.2020 / SMPTE 2084 (PQ) / bt2020nc.

    libx265 writes the mastering-display colour volume (:data:`HDR10_MASTER_DISPLAY`)
    and content-light-level (:data:`HDR10_MAX_CLL`) SEI with every keyframe, so the
    decoded frames carry both as side data; the tags are set on the stream too.
    With ``audio`` a 48 kHz stereo AAC track is added.
    """
    x265 = ":".join(
        [
            "log-level=error",
            "pools=1",
            "frame-threads=1",
            "hdr10=1",
            "repeat-headers=1",
            f"master-display={HDR10_MASTER_DISPLAY}",
            f"max-cll={HDR10_MAX_CLL}",
            "colorprim=bt2020",
            "transfer=smpte2084",
            "colormatrix=bt2020nc",
            "range=limited",
            "keyint=3",
            "min-keyint=3",
            "chromaloc=2",
        ]
    )
    return make_clip(
        path,
        codec="libx265",
        pix_fmt="yuv420p10le",
        size=size,
        n_frames=n_frames,
        rate=rate,
        pattern=pattern,
        codec_options={"x265-params": x265, "crf": "18"},
        color={"color_primaries": 9, "color_trc": 16, "colorspace": 9, "color_range": 1},
        matrix="bt2020",
        audio=audio,
    )


def make_audio_only(path: str | os.PathLike[str], seconds: float = 0.5) -> Path:
    """An AAC-only file (no video stream)."""
    path = Path(path)
    with av.open(str(path), "w", options=_BITEXACT) as out:
        st = out.add_stream("aac", rate=48000, layout="stereo")
        for fr in _sine_audio_frames(int(seconds * 48000)):
            out.mux(st.encode(fr))
        out.mux(st.encode())
    return path


def make_timecode_clip(
    path: str | os.PathLike[str], timecode: str = "01:02:03:04", **kwargs: object
) -> ClipInfo:
    """A .mov whose muxer writes a timecode (tmcd) track from the ``timecode`` tag."""
    if Path(path).suffix.lower() != ".mov":
        raise ValueError("a timecode track needs a .mov path")
    return make_clip(path, metadata={"timecode": timecode}, **kwargs)  # type: ignore[arg-type]


def make_klv_clip(
    path: str | os.PathLike[str],
    *,
    size: tuple[int, int] = (64, 48),
    n_frames: int = 5,
    rate: int = 25,
) -> tuple[ClipInfo, list[bytes]]:
    """An MPEG-TS with H.264 video and a KLV data stream, one telemetry packet per frame.

    Returns the clip and the payloads of the data packets, in order
    (``b"TELEMETRY000"``, ``b"TELEMETRY001"`` ...).
    """
    path = Path(path)
    if path.suffix.lower() != ".ts":
        raise ValueError("a KLV data stream needs an MPEG-TS (.ts) path")
    w, h = size
    tb = Fraction(1, rate)
    payloads = [b"TELEMETRY%03d" % i for i in range(n_frames)]
    with av.open(str(path), "w", options=_BITEXACT) as out:
        vs = out.add_stream("libx264", rate=rate)
        vs.width, vs.height, vs.pix_fmt = w, h, "yuv420p"
        vs.codec_context.thread_count = 1
        ds = out.add_data_stream("klv")
        ds.time_base = Fraction(1, 1000)
        for i in range(n_frames):
            frame = fill_frame(pattern_rgb("edges", i, w, h), "yuv420p")
            frame.pts, frame.time_base = i, tb
            out.mux(vs.encode(frame))
            pkt = av.Packet(payloads[i])
            pkt.stream = ds
            pkt.pts = pkt.dts = int(i * tb * 1000)
            pkt.time_base = Fraction(1, 1000)
            out.mux(pkt)
        out.mux(vs.encode())
    return ClipInfo(path, list(range(n_frames)), tb), payloads


def make_multi_video(
    path: str | os.PathLike[str],
    sizes: Sequence[tuple[int, int]] = ((32, 16), (16, 16)),
    n_frames: int = 4,
    rate: int = 25,
) -> Path:
    """A Matroska file with one FFV1 (yuv420p, noise) video stream per size, same timing."""
    path = Path(path)
    tb = Fraction(1, rate)
    with av.open(str(path), "w", options=_BITEXACT) as out:
        streams = []
        for w, h in sizes:
            st = out.add_stream("ffv1", rate=rate)
            st.width, st.height, st.pix_fmt = w, h, "yuv420p"
            streams.append(st)
        for i in range(n_frames):
            for k, st in enumerate(streams):
                w, h = sizes[k]
                frame = fill_frame(pattern_rgb("noise", 100 * k + i, w, h), "yuv420p")
                frame.pts, frame.time_base = i, tb
                out.mux(st.encode(frame))
        for st in streams:
            out.mux(st.encode())
    return path


def make_truncated(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], fraction: float = 0.5
) -> Path:
    """Copy the first ``fraction`` of ``src``'s bytes to ``dst``."""
    data = Path(src).read_bytes()
    dst = Path(dst)
    dst.write_bytes(data[: max(1, int(len(data) * fraction))])
    return dst


def make_zero_byte(path: str | os.PathLike[str]) -> Path:
    """An empty file."""
    path = Path(path)
    path.write_bytes(b"")
    return path


def make_corrupt_middle(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> Path:
    """Copy ``src`` with the payload of its middle video packet scrambled.

    The packet's bytes after its first 8 (left so the NAL/frame header stays
    recognisable) are XOR-ed with 0xA5; container structure is untouched, so the
    file demuxes normally and only that frame fails or decodes as garbage.
    """
    src, dst = Path(src), Path(dst)
    with av.open(str(src)) as inp:
        vs = inp.streams.video[0]
        spans = [
            (pkt.pos, pkt.size) for pkt in inp.demux(vs) if pkt.size > 0 and pkt.pos is not None
        ]
    if len(spans) < 3:
        raise ValueError(f"{src}: too few video packets to corrupt one in the middle")
    pos, size = spans[len(spans) // 2]
    data = bytearray(src.read_bytes())
    for k in range(pos + min(8, size // 2), pos + size):
        data[k] ^= 0xA5
    dst.write_bytes(bytes(data))
    return dst


def write_frames(path: str | os.PathLike[str], frames: Sequence[NDArray[np.uint8]], fps: int,
                 codec: str = "ffv1", options: Mapping[str, str] | None = None,
                 threads: int | None = None) -> Path:
    """Encode RGB frames (uint8, (H, W, 3), all one size) as yuv420p ``codec`` at ``fps``."""
    with av.open(str(path), "w") as c:
        st = c.add_stream(codec, rate=fps)
        st.width, st.height, st.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
        if options:
            st.options = dict(options)
        if threads is not None:
            st.thread_count = threads
        for img in frames:
            for pkt in st.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(pkt)
        for pkt in st.encode():
            c.mux(pkt)
    return Path(path)
