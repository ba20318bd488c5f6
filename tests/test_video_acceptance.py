"""Acceptance tests of issue 3: a corrected clip keeps everything but the geometry.

Each test runs the installed command (``python -m zbvideo correct ...``) on clips
made by :mod:`media`, then inspects the result with independent readers: ffprobe
(for tags and frame side data, skipped only when the ffprobe/ffmpeg CLI is
absent; CI installs it) and PyAV (packets, pts).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import media  # tests/media.py: pytest puts tests/ on sys.path
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from zbvideo.io.checksum import frame_checksums
from zbvideo.settings import correction_from_kwargs

FFPROBE = shutil.which("ffprobe")
FFMPEG = shutil.which("ffmpeg")
needs_ffprobe = pytest.mark.skipif(FFPROBE is None, reason="the ffprobe CLI is not installed")
needs_ffmpeg = pytest.mark.skipif(FFMPEG is None, reason="the ffmpeg CLI is not installed")


def zbvideo(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run the installed command; fails the test with its stderr if it fails."""
    res = subprocess.run([sys.executable, "-m", "zbvideo", *map(str, args)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return res


def ffprobe(path: Path, *entries: str) -> dict[str, Any]:
    """ffprobe's JSON for ``path`` (``-show_streams -show_frames`` etc.)."""
    res = subprocess.run([FFPROBE or "ffprobe", "-v", "error", "-of", "json", *entries, str(path)],
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout)


def packets(path: Path, kind: str) -> list[tuple[bytes, int | None, int | None, int, Fraction]]:
    """Every packet of the first stream of ``kind``: payload, pts, dts, duration, time base."""
    with av.open(str(path)) as c:
        st = getattr(c.streams, kind)[0]
        return [(bytes(p), p.pts, p.dts, p.duration, st.time_base)
                for p in c.demux(st) if p.size > 0]


def frame_times(path: Path) -> list[Fraction]:
    """Presentation time (pts × time base, exact) of every decoded video frame."""
    with av.open(str(path)) as c:
        st = c.streams.video[0]
        return [f.pts * st.time_base for f in c.decode(st)]


# --------------------------------------------------------------------------------------
# HDR10: tags, side data, audio, pts
# --------------------------------------------------------------------------------------

TAG_KEYS = ("pix_fmt", "color_range", "color_space", "color_transfer", "color_primaries",
            "chroma_location")
MDCV_KEYS = ("red_x", "red_y", "green_x", "green_y", "blue_x", "blue_y", "white_point_x",
             "white_point_y", "min_luminance", "max_luminance")


@pytest.fixture(scope="module")
def hdr10(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    """The HDR10 clip and its correction with the issue's command line."""
    d = tmp_path_factory.mktemp("hdr10")
    src = media.make_hdr10_clip(d / "in.mp4", size=(128, 72), n_frames=6).path
    out = d / "out.mp4"
    res = zbvideo("correct", src, "-o", out, "--hfov", "118", "--lambda", "0.2", "--json")
    return src, out, json.loads(res.stdout)


def _side_data(frame: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {sd["side_data_type"]: sd for sd in frame.get("side_data_list", [])}


@needs_ffprobe
def test_hdr10_input_really_is_hdr10(hdr10: tuple[Path, Path, dict[str, Any]]) -> None:
    """The generator's clip carries what the test claims (else the test proves nothing)."""
    src, _, _ = hdr10
    info = ffprobe(src, "-show_streams", "-show_frames")
    video = next(s for s in info["streams"] if s["codec_type"] == "video")
    assert (video["codec_name"], video["pix_fmt"]) == ("hevc", "yuv420p10le")
    assert (video["color_primaries"], video["color_transfer"], video["color_space"]) == (
        "bt2020", "smpte2084", "bt2020nc")
    assert [s["codec_name"] for s in info["streams"] if s["codec_type"] == "audio"] == ["aac"]
    frames = [f for f in info["frames"] if f["media_type"] == "video"]
    assert len(frames) == 6
    for f in frames:
        sd = _side_data(f)
        # master-display G(13250,34500)B(7500,3000)R(34000,16000)WP(15635,16450)L(10000000,1)
        # in units of 1/50000 (chromaticity) and 1/10000 cd/m² (luminance).
        mdcv = sd["Mastering display metadata"]
        assert (mdcv["red_x"], mdcv["green_y"], mdcv["max_luminance"]) == (
            "34000/50000", "34500/50000", "10000000/10000")
        assert (sd["Content light level metadata"]["max_content"],
                sd["Content light level metadata"]["max_average"]) == (1000, 400)


@needs_ffprobe
def test_hdr10_output_keeps_format_tags_and_side_data(
        hdr10: tuple[Path, Path, dict[str, Any]]) -> None:
    """yuv420p10le, same colour tags and chroma siting; every frame keeps both side data."""
    src, out, _ = hdr10
    ins, outs = (ffprobe(p, "-show_streams", "-show_frames") for p in (src, out))
    vin = next(s for s in ins["streams"] if s["codec_type"] == "video")
    vout = next(s for s in outs["streams"] if s["codec_type"] == "video")
    assert vout["codec_name"] == "hevc"
    assert {k: vout.get(k) for k in TAG_KEYS} == {k: vin.get(k) for k in TAG_KEYS}
    assert vout["pix_fmt"] == "yuv420p10le"
    fin = [f for f in ins["frames"] if f["media_type"] == "video"]
    fout = [f for f in outs["frames"] if f["media_type"] == "video"]
    assert len(fout) == len(fin) == 6
    ref = _side_data(fin[0])
    for f in fout:
        assert {k: f.get(k) for k in TAG_KEYS} == {k: fin[0].get(k) for k in TAG_KEYS}
        sd = _side_data(f)
        assert "Mastering display metadata" in sd and "Content light level metadata" in sd
        assert ({k: sd["Mastering display metadata"][k] for k in MDCV_KEYS}
                == {k: ref["Mastering display metadata"][k] for k in MDCV_KEYS})
        assert sd["Content light level metadata"] == ref["Content light level metadata"]


def test_hdr10_audio_packets_bit_identical(hdr10: tuple[Path, Path, dict[str, Any]]) -> None:
    """The AAC track is copied packet for packet: same bytes, same timing."""
    src, out, summary = hdr10
    a_in, a_out = packets(src, "audio"), packets(out, "audio")
    assert len(a_in) > 5
    assert [p[0] for p in a_out] == [p[0] for p in a_in]
    # Timing compared as exact times (the muxer may choose another time base).
    assert ([(p[1] * p[4], p[3] * p[4]) for p in a_out]
            == [(p[1] * p[4], p[3] * p[4]) for p in a_in])
    assert {s["type"]: s["action"] for s in summary["streams"]} == {
        "video": "encoded", "audio": "copied"}


def test_hdr10_frame_count_pts_and_geometry(hdr10: tuple[Path, Path, dict[str, Any]]) -> None:
    """Same number of frames at the same times; the pictures did change (it is a correction)."""
    src, out, summary = hdr10
    assert frame_times(out) == frame_times(src)
    assert summary["frames"] == 6
    sin, sout = frame_checksums(src, "stream"), frame_checksums(out, "stream")
    assert len(sout.frames) == len(sin.frames) == 6
    assert (sout.streams[0].width, sout.streams[0].height) == (128, 72)
    assert sout.streams[0].pix_fmt == "yuv420p10le"
    assert not set(sout.md5s()) & set(sin.md5s())


@needs_ffmpeg
def test_checksum_of_corrected_output_equals_ffmpeg(
        hdr10: tuple[Path, Path, dict[str, Any]]) -> None:
    """``zbvideo checksum`` on a corrected file prints ffmpeg's framemd5 listing."""
    _, out, _ = hdr10
    res = subprocess.run([FFMPEG or "ffmpeg", "-nostdin", "-v", "error", "-i", str(out),
                          "-map", "0:v", "-fflags", "+bitexact", "-f", "framemd5", "-"],
                         capture_output=True, text=True, check=True)
    ours = zbvideo("checksum", out)
    assert ours.stdout.splitlines() == res.stdout.splitlines()
    assert len(res.stdout.splitlines()) == 9 + 6


def test_vfr_and_late_start_keep_every_pts(tmp_path: Path) -> None:
    """Variable frame rate stays variable and a first pts ≠ 0 stays (to FFV1, lossless)."""
    pts = [100, 140, 180, 300, 330, 400]  # ms: gaps of 40, 40, 120, 30, 70
    src = media.make_clip(tmp_path / "vfr.mkv", codec="ffv1", time_base=Fraction(1, 1000),
                          pts=pts, size=(64, 48)).path
    out = tmp_path / "vfr_out.mkv"
    zbvideo("correct", src, "-o", out, "--hfov", "110", "--quiet")
    assert frame_times(out) == [Fraction(p, 1000) for p in pts]


# --------------------------------------------------------------------------------------
# Chroma stays on luma
# --------------------------------------------------------------------------------------

W, H = 192, 108
#: Largest interpolation error of a sample, code values: OpenCV's fixed-point maps place
#: it to ±1/64 px per axis, so at an edge of contrast C (≤ 224 at 8 bits) the value may be
#: off by C·(1/64 + 1/64) + 0.5 (rounding) = 7.5.
INTERP_BOUND = 7.5
GEOMETRY = ("--hfov", "118", "--lambda", "0.2", "--interp", "linear", "--codec", "ffv1")


def _planes(path: Path) -> list[list[np.ndarray]]:
    """All planes of all frames of an 8-bit clip, as float arrays without padding."""
    with av.open(str(path)) as c:
        return [[np.frombuffer(p, np.uint8).reshape(p.height, p.line_size)[:, : p.width]
                 .astype(np.float64) for p in f.planes] for f in c.decode(video=0)]


def _expected_plane(tf: Any, plane: np.ndarray, sub: tuple[int, int],
                    offset: tuple[float, float]) -> np.ndarray:
    """Oracle for one plane: the input plane sampled (bilinear, edge-replicated) where the
    *luma-position* of each output sample comes from.

    A sample (i, j) of a plane with subsampling ``sub`` and siting ``offset`` sits at
    luma position (sub_x·i + ox, sub_y·j + oy). Its source is T⁻¹ of that luma position
    (the exact float64 map of the geometry), which in the input plane's own indices
    is ((u - ox)/sub_x, (v - oy)/sub_y).
    """
    (sx, sy), (ox, oy) = sub, offset
    h, w = plane.shape
    u, v = tf.source_coords(np.arange(w) * sx + ox, np.arange(h) * sy + oy)
    return map_coordinates(plane, [(v - oy) / sy, (u - ox) / sx], order=1, mode="nearest")


def _chroma_errors(src: Path, out: Path, sub: tuple[int, int], siting: tuple[float, float]
                   ) -> tuple[float, float]:
    """Largest |output - oracle| over the chroma planes and over luma, in code values."""
    tf = correction_from_kwargs(hfov=118, lam=0.2).transform(W, H)
    e_c, e_y = 0.0, 0.0
    for fi, fo in zip(_planes(src), _planes(out), strict=True):
        e_y = max(e_y, float(np.abs(_expected_plane(tf, fi[0], (1, 1), (0, 0)) - fo[0]).max()))
        for k in (1, 2):
            exp = _expected_plane(tf, fi[k], sub, siting)
            e_c = max(e_c, float(np.abs(exp - fo[k]).max()))
    return e_c, e_y


@pytest.mark.parametrize("pix_fmt, sub", [("yuv420p", (2, 2)), ("yuv422p", (2, 1))])
def test_chroma_stays_on_luma(tmp_path: Path, pix_fmt: str, sub: tuple[int, int]) -> None:
    """Sharp saturated colour blocks (edges on even pixels, chroma box-averaged, so the
    input is centre-sited and its chroma edges lie exactly on the luma edges).

    Corrected with the siting declared (``--chroma-location center``), every chroma sample
    is within interpolation error (:data:`INTERP_BOUND`) of the oracle (bilinear on the
    exact map), and no worse than luma. Measured: chroma ≤ 2.3, luma ≤ 1.9 codes. As a
    control, the same clip corrected assuming MPEG-2 "left" siting — chroma misplaced by
    half a luma pixel, the error a siting-unaware grid makes — is outside that bound
    (measured 16 codes at 4:2:0, 27 at 4:2:2), so the test can see a fringe.
    """
    src = media.make_clip(tmp_path / f"in_{pix_fmt}.mkv", codec="ffv1", pix_fmt=pix_fmt,
                          size=(W, H), n_frames=2, pattern="color_edges").path
    centre = (0.5, 0.5 if sub[1] == 2 else 0.0)
    good = tmp_path / "good.mkv"
    zbvideo("correct", src, "-o", good, *GEOMETRY, "--chroma-location", "center", "--quiet")
    e_c, e_y = _chroma_errors(src, good, sub, centre)
    assert e_y <= INTERP_BOUND
    assert e_c <= INTERP_BOUND and e_c <= e_y + 1.0  # chroma no worse than luma
    bad = tmp_path / "misplaced.mkv"
    zbvideo("correct", src, "-o", bad, *GEOMETRY, "--chroma-location", "left", "--quiet")
    e_bad, _ = _chroma_errors(src, bad, sub, centre)
    assert e_bad > INTERP_BOUND and e_bad > 3 * e_c


def test_chroma_siting_read_from_the_stream(tmp_path: Path) -> None:
    """Lossless H.264 whose VUI says chroma_loc = centre: the pipeline reads the siting
    from the file (no flag) and chroma stays on luma as above."""
    src = media.make_clip(tmp_path / "center.mkv", codec="libx264", size=(W, H), n_frames=2,
                          pattern="color_edges",
                          codec_options={"qp": "0", "x264-params": "chromaloc=1"}).path
    out = tmp_path / "out.mkv"
    res = zbvideo("correct", src, "-o", out, *GEOMETRY, "--quiet", "--json")
    assert json.loads(res.stdout)["chroma_location"] == "center"
    e_c, e_y = _chroma_errors(src, out, (2, 2), (0.5, 0.5))
    assert e_y <= INTERP_BOUND and e_c <= INTERP_BOUND and e_c <= e_y + 1.0


# --------------------------------------------------------------------------------------
# Timecode / data streams
# --------------------------------------------------------------------------------------


def test_klv_telemetry_copied_packet_for_packet(tmp_path: Path) -> None:
    """A KLV data stream (drone telemetry) in MPEG-TS is copied: same payloads, same times."""
    clip, payloads = media.make_klv_clip(tmp_path / "drone.ts", n_frames=5)
    out = tmp_path / "out.ts"
    zbvideo("correct", clip.path, "-o", out, "--hfov", "100", "--quiet")
    d_in, d_out = packets(clip.path, "data"), packets(out, "data")
    assert [p[0] for p in d_in] == payloads
    assert [p[0] for p in d_out] == payloads
    assert [p[1] * p[4] for p in d_out] == [p[1] * p[4] for p in d_in]
    assert frame_times(out) == frame_times(clip.path)


def test_data_stream_matroska_cannot_carry_is_warned(tmp_path: Path) -> None:
    """Matroska takes no KLV stream: the job succeeds and a warning names stream #1."""
    clip, _ = media.make_klv_clip(tmp_path / "drone.ts", n_frames=3)
    out = tmp_path / "out.mkv"
    res = zbvideo("correct", clip.path, "-o", out, "--hfov", "100", "--json")
    summary = json.loads(res.stdout)
    assert any("#1" in w and "data" in w for w in summary["warnings"]), summary["warnings"]
    assert "warning" in res.stderr and "#1" in res.stderr
    assert any("write .ts to keep it" in w for w in summary["warnings"]), summary["warnings"]
    with av.open(str(out)) as c:
        assert [s.type for s in c.streams] == ["video"]


def test_klv_into_mp4_is_left_out_alone_with_a_warning(tmp_path: Path) -> None:
    """FFmpeg's MP4 muxer has no tag for KLV: it is left out up front (one warning naming
    the stream, its tag and MPEG-TS) and the video is written."""
    clip, _ = media.make_klv_clip(tmp_path / "drone.ts", n_frames=3)
    out = tmp_path / "out.mp4"
    summary = json.loads(zbvideo("correct", clip.path, "-o", out, "--hfov", "100",
                                 "--json").stdout)
    said = [w for w in summary["warnings"] if "stream #1 " in w]
    assert len(said) == 1 and "klv" in said[0] and "write .ts" in said[0], summary["warnings"]
    with av.open(str(out)) as c:
        assert [s.type for s in c.streams] == ["video"]


@needs_ffprobe
def test_timecode_track_kept_in_mov(tmp_path: Path) -> None:
    """A .mov timecode (tmcd) track survives: the output has a data stream with the same
    timecode, and the video stream keeps its ``timecode`` tag."""
    src = media.make_timecode_clip(tmp_path / "tc.mov", timecode="01:02:03:04").path
    before = ffprobe(src, "-show_streams")["streams"]
    assert [s.get("codec_tag_string") for s in before] == ["avc1", "tmcd"]
    out = tmp_path / "out.mov"
    zbvideo("correct", src, "-o", out, "--hfov", "100", "--quiet")
    after = ffprobe(out, "-show_streams")["streams"]
    tmcd = [s for s in after if s.get("codec_tag_string") == "tmcd"]
    assert len(tmcd) == 1 and tmcd[0]["tags"]["timecode"] == "01:02:03:04"
    assert after[0]["codec_type"] == "video" and after[0]["tags"]["timecode"] == "01:02:03:04"


@needs_ffprobe
def test_drop_frame_timecode_keeps_its_time_in_mov(tmp_path: Path) -> None:
    """A drop-frame timecode (29.97 fps) reads back the same: FFmpeg's MOV muxer would
    write a copied tmcd track without the drop-frame flag (01:00:00;00 → 00:59:56:12),
    so that timecode goes through the video's tag, which the muxer writes with it."""
    src = media.make_timecode_clip(tmp_path / "df.mov", timecode="01:00:00;00",
                                   rate=Fraction(30000, 1001)).path
    out = tmp_path / "out.mov"
    summary = json.loads(zbvideo("correct", src, "-o", out, "--hfov", "100", "--json").stdout)
    entry = next(s for s in summary["streams"] if s["input_index"] == 1)
    assert entry["action"] == "timecode" and "drop-frame" in entry["reason"]
    after = ffprobe(out, "-show_streams")["streams"]
    assert [s["tags"]["timecode"] for s in after] == ["01:00:00;00", "01:00:00;00"]
    assert after[1]["codec_tag_string"] == "tmcd"


@needs_ffprobe
def test_timecode_into_matroska_becomes_the_video_tag(tmp_path: Path) -> None:
    """Matroska has no tmcd track: the timecode is kept as the video stream's TIMECODE tag
    and the summary says so for the data stream (input #1)."""
    src = media.make_timecode_clip(tmp_path / "tc.mov", timecode="01:02:03:04").path
    out = tmp_path / "out.mkv"
    summary = json.loads(zbvideo("correct", src, "-o", out, "--hfov", "100", "--json").stdout)
    entry = next(s for s in summary["streams"] if s["input_index"] == 1)
    assert entry["type"] == "data" and "01:02:03:04" in entry["reason"]
    streams = ffprobe(out, "-show_streams")["streams"]
    assert [s["codec_type"] for s in streams] == ["video"]
    tags = {k.lower(): v for k, v in streams[0]["tags"].items()}
    assert tags["timecode"] == "01:02:03:04"
