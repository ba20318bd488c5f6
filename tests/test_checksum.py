"""``zbvideo checksum`` / :func:`zbvideo.io.checksum.frame_checksums` against ffmpeg's framemd5.

The reference is the ffmpeg command-line tool (an independent implementation of
the same listing): ``ffmpeg -i F -map 0:v -fflags +bitexact -f framemd5 -`` for the
default timestamps, and ``ffmpeg -copyts -i F -map 0:v -enc_time_base -1
-fps_mode passthrough ...`` for ``--timestamps stream``. Tests needing it skip
when it is absent (CI installs it).
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import av
import media  # tests/media.py: pytest puts tests/ on sys.path
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zbvideo.errors import InputFileError
from zbvideo.io.checksum import FrameChecksum, Timestamps, _FfmpegVfrSync, frame_checksums

FFMPEG = shutil.which("ffmpeg")
needs_ffmpeg = pytest.mark.skipif(FFMPEG is None, reason="the ffmpeg CLI is not installed")


def ffmpeg_framemd5(path: Path, mode: str = "ffmpeg") -> list[str]:
    """The lines of ffmpeg's own framemd5 listing of ``path``'s video streams."""
    cmd = [FFMPEG or "ffmpeg", "-nostdin", "-v", "error"]
    if mode == "stream":
        cmd.append("-copyts")
    cmd += ["-i", str(path), "-map", "0:v"]
    if mode == "stream":
        cmd += ["-enc_time_base", "-1", "-fps_mode", "passthrough"]
    cmd += ["-fflags", "+bitexact", "-f", "framemd5", "-"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return res.stdout.splitlines()


# Clips covering the brief: 8-bit yuv420p H.264 (with and without B-frames), 10-bit
# H.264 and HEVC, RGB and 10-bit GBR FFV1, odd size, gray, alpha, 4:2:2/4:4:4 high
# depth, VFR in Matroska (1/1000) and MP4, a dense VFR clip where ffmpeg drops
# frames, NTSC rate, a first pts that is not zero, and non-square pixels (#sar 4/3).
CLIPS: dict[str, dict[str, object]] = {
    "h264_yuv420p.mkv": {},
    "h264_bframes.mp4": {"n_frames": 7, "bframes": 2},
    "h264_10bit.mkv": {"pix_fmt": "yuv420p10le"},
    "ffv1_rgb.mkv": {"codec": "ffv1", "pix_fmt": "bgr0", "pattern": "color_edges"},
    "ffv1_gbrp10.mkv": {"codec": "ffv1", "pix_fmt": "gbrp10le", "pattern": "gradient"},
    "ffv1_odd.mkv": {"codec": "ffv1", "size": (65, 47), "n_frames": 3},
    "ffv1_gray.mkv": {"codec": "ffv1", "pix_fmt": "gray", "n_frames": 3},
    "ffv1_yuva420p.mkv": {"codec": "ffv1", "pix_fmt": "yuva420p", "n_frames": 3},
    "ffv1_yuv444p12.mkv": {"codec": "ffv1", "pix_fmt": "yuv444p12le", "n_frames": 3},
    "ffv1_yuv422p10.mkv": {"codec": "ffv1", "pix_fmt": "yuv422p10le", "n_frames": 3},
    "vfr.mkv": {"time_base": Fraction(1, 1000), "pts": [0, 40, 80, 200, 230, 300]},
    "vfr.mp4": {"time_base": Fraction(1, 1000), "pts": [0, 40, 80, 200, 230, 300]},
    "vfr_dense.mkv": {
        "codec": "ffv1",
        "time_base": Fraction(1, 1000),
        "pts": [0, 10, 20, 30, 40, 80, 120, 200, 205, 290],
    },
    "ntsc.mp4": {"rate": Fraction(30000, 1001), "time_base": Fraction(1, 90000), "n_frames": 5},
    "start100.mp4": {"start_pts": 100, "n_frames": 4},
    "start100.mkv": {"codec": "ffv1", "start_pts": 100, "n_frames": 4},
    "anamorphic.mkv": {"sample_aspect_ratio": Fraction(4, 3), "n_frames": 3},
}


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every clip of :data:`CLIPS`, plus the HDR10 HEVC clip with AAC."""
    d = tmp_path_factory.mktemp("checksum_clips")
    out = {name: media.make_clip(d / name, **kw).path for name, kw in CLIPS.items()}  # type: ignore[arg-type]
    out["hdr10.mp4"] = media.make_hdr10_clip(d / "hdr10.mp4").path
    return out


@needs_ffmpeg
@pytest.mark.parametrize("mode", ["ffmpeg", "stream"])
@pytest.mark.parametrize("name", [*CLIPS, "hdr10.mp4"])
def test_lines_equal_ffmpeg_framemd5(clips: dict[str, Path], name: str, mode: str) -> None:
    """Every line — header, timestamps, sizes, hashes — is ffmpeg's."""
    ours = frame_checksums(clips[name], mode).lines()
    ref = ffmpeg_framemd5(clips[name], mode)
    assert ours == ref
    assert len(ours) > 9  # header (9 lines) and at least one frame


def test_dense_vfr_drops_like_ffmpeg(clips: dict[str, Path]) -> None:
    """ffmpeg's VFR sync at 1/25 s drops frames that fall ≥ 0.6 tick in the past.

    pts (ms) 0,10,20,30,40,80,120,200,205,290 at 25 fps are 0,.25,.5,.75,1,2,3,5,5.125,7.25
    ticks. ffmpeg's rule (sync counter s, starts 0; delta = pts - s + 1; drop if
    delta ≤ -0.6; jump s to round(pts) if delta > 0.6; else keep s) gives
    0→0, .25→1, .5→2, .75 drop, 1 drop, 2→3, 3→4, 5→5, 5.125→6, 7.25→7: 8 frames.
    The stream mode keeps all ten with their own pts.
    """
    lines = frame_checksums(clips["vfr_dense.mkv"]).frames
    assert [f.pts for f in lines] == [0, 1, 2, 3, 4, 5, 6, 7]
    exact = frame_checksums(clips["vfr_dense.mkv"], Timestamps.STREAM).frames
    assert [f.pts for f in exact] == [0, 10, 20, 30, 40, 80, 120, 200, 205, 290]
    # Dropped frames are the 4th and 5th decoded ones: the others keep their hashes.
    keep = [0, 1, 2, 5, 6, 7, 8, 9]
    assert [f.md5 for f in lines] == [exact[k].md5 for k in keep]


def test_vfr_sync_rule_by_hand() -> None:
    """The sync rule on the brief's VFR clip (tb 1/1000, 25 fps; see test above for the rule).

    pts 0,40,80,200,230,300 ms are 0,1,2,5,5.75,7.5 ticks → 0,1,2,5,6,8 (5.75 lands
    after tick 5 was used, so it takes 6; 7.5 rounds half-even... after the 2^-17
    nudge it is 7.5000076 → 8).
    """
    sync = _FfmpegVfrSync(Fraction(1, 1000), Fraction(25), 0)
    assert [sync.place(p, 0) for p in (0, 40, 80, 200, 230, 300)] == [0, 1, 2, 5, 6, 8]
    # An input offset (file start -0.021 s → +21 ms) shifts before rounding: 4021 ms → 101.
    sync = _FfmpegVfrSync(Fraction(1, 1000), Fraction(25), 21)
    assert sync.place(4000, 0) == 101


def test_hash_is_md5_of_packed_planes(tmp_path: Path) -> None:
    """Independent of ffmpeg: FFV1 is lossless, so each frame's hash is the MD5 of the
    planes media.fill_frame wrote, packed row after row without padding (Y, then U,
    then V; 16-bit little-endian samples for 10-bit), odd size included."""
    for pix_fmt, dtype in (("yuv420p", np.uint8), ("yuv420p10le", np.uint16)):
        clip = media.make_clip(tmp_path / f"{pix_fmt}.mkv", codec="ffv1", pix_fmt=pix_fmt,
                               size=(33, 21), n_frames=3, pattern="noise")
        expected = []
        for i in range(3):
            frame = media.fill_frame(media.pattern_rgb("noise", i, 33, 21), pix_fmt)
            blob = b""
            for plane in frame.planes:
                rows = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)
                blob += rows[:, : plane.width * np.dtype(dtype).itemsize].tobytes()
            expected.append((len(blob), hashlib.md5(blob).hexdigest()))
        got = frame_checksums(clip.path).frames
        assert [(f.size, f.md5) for f in got] == expected
        # 33x21 4:2:0 → 693 + 2·(17·11) samples.
        assert got[0].size == (693 + 2 * 187) * np.dtype(dtype).itemsize


def test_line_format() -> None:
    """The framemd5 muxer's printf: "%d, %10d, %10d, %8d, %8d, %s"."""
    rec = FrameChecksum(0, 12, 345, 1, 4608, "0" * 32)
    assert rec.line() == "0,         12,        345,        1,     4608, " + "0" * 32


@needs_ffmpeg
@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gaps=st.lists(st.integers(min_value=1, max_value=120), min_size=1, max_size=8),
       start=st.integers(min_value=0, max_value=500))
def test_random_vfr_matches_ffmpeg(tmp_path: Path, gaps: list[int], start: int) -> None:
    """Arbitrary increasing pts (ms): both timestamp modes equal ffmpeg's listing."""
    pts = [start]
    for g in gaps:
        pts.append(pts[-1] + g)
    path = tmp_path / f"vfr_{start}_{'_'.join(map(str, gaps))}.mkv"
    media.make_clip(path, codec="ffv1", size=(16, 16), time_base=Fraction(1, 1000), pts=pts,
                    pattern="noise")
    for mode in ("ffmpeg", "stream"):
        assert frame_checksums(path, mode).lines() == ffmpeg_framemd5(path, mode)


@needs_ffmpeg
def test_cli_output_equals_ffmpeg(clips: dict[str, Path], tmp_path: Path) -> None:
    """The installed command prints ffmpeg's listing byte for byte, and -o writes it."""
    src = clips["hdr10.mp4"]
    res = subprocess.run([sys.executable, "-m", "zbvideo", "checksum", str(src)],
                         capture_output=True, text=True, check=True)
    assert res.stdout.splitlines() == ffmpeg_framemd5(src)
    out = tmp_path / "sums.framemd5"
    subprocess.run([sys.executable, "-m", "zbvideo", "checksum", str(src), "--timestamps",
                    "stream", "-o", str(out)], check=True)
    assert out.read_text().splitlines() == ffmpeg_framemd5(src, "stream")
    # Without --overwrite an existing listing is kept and the command fails cleanly.
    res = subprocess.run([sys.executable, "-m", "zbvideo", "checksum", str(src), "-o", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "already exists" in res.stderr
    assert out.read_text().splitlines() == ffmpeg_framemd5(src, "stream")


def _run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", "checksum", *args],
                          capture_output=True, text=True)


def test_bad_inputs_one_line_exit_2(tmp_path: Path, clips: dict[str, Path]) -> None:
    """Missing, empty, audio-only and truncated-to-nothing files: one line, exit 2."""
    audio = media.make_audio_only(tmp_path / "audio.m4a")
    empty = media.make_zero_byte(tmp_path / "empty.mp4")
    trunc = media.make_truncated(clips["h264_yuv420p.mkv"], tmp_path / "trunc.mkv", 0.3)
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(b"not a video at all" * 10)
    cases = {
        tmp_path / "missing.mp4": "no such file",
        empty: "empty",
        audio: "no video stream",
        trunc: "truncated",
        garbage: "not a media file",
    }
    for path, words in cases.items():
        with pytest.raises(InputFileError, match=words) as info:
            frame_checksums(path)
        assert path.name in str(info.value)
    # The command (each run costs an interpreter start, so three of the five).
    for path in (empty, audio, trunc):
        res = _run_cli(str(path))
        assert res.returncode == 2, (path, res.stderr)
        assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
        assert path.name in res.stderr and cases[path] in res.stderr
        assert res.stdout == ""


@needs_ffmpeg
def test_two_video_streams_interleaved_like_ffmpeg(tmp_path: Path) -> None:
    """Two video streams: two header blocks, frames interleaved by time as ffmpeg's muxer
    does (ties: lower stream first), each hashed at its own size."""
    path = media.make_multi_video(tmp_path / "two.mkv", sizes=((32, 16), (16, 16)))
    for mode in ("ffmpeg", "stream"):
        sums = frame_checksums(path, mode)
        assert sums.lines() == ffmpeg_framemd5(path, mode)
        assert [s.width for s in sums.streams] == [32, 16]
        assert [f.stream for f in sums.frames] == [0, 1] * 4


def test_sar_header(clips: dict[str, Path]) -> None:
    """The ``#sar`` line is the decoder's sample aspect ratio (H.264 VUI 4:3)."""
    assert "#sar 0: 4/3" in frame_checksums(clips["anamorphic.mkv"]).lines()


def test_frames_of_a_stream_in_order(clips: dict[str, Path]) -> None:
    """md5s() lists one hash per decoded frame, in presentation order."""
    sums = frame_checksums(clips["h264_bframes.mp4"], "stream")
    with av.open(str(clips["h264_bframes.mp4"])) as c:
        pts = [f.pts for f in c.decode(video=0)]
    assert [f.pts for f in sums.frames] == pts == sorted(pts)
    assert len(sums.md5s(0)) == 7
    assert sums.streams[0].pix_fmt == "yuv420p"


def test_media_generators_are_deterministic(tmp_path: Path) -> None:
    """tests/media.py writes the same bytes for the same arguments (pinned tests rely on it)."""
    def make(d: Path) -> list[bytes]:
        d.mkdir()
        paths = [
            media.make_clip(d / "a.mkv", pattern="color_edges", audio=True, n_frames=3).path,
            # ≥ 3 frames: x265 leaves its B-frame delay uninitialized when a stream ends
            # sooner, and from the 5th encoder of a process the DTS are heap garbage that
            # the MP4 muxer refuses (x265 issue #781, fixed upstream in PR #936).
            media.make_hdr10_clip(d / "h.mp4", n_frames=4, size=(64, 36)).path,
            media.make_klv_clip(d / "k.ts", n_frames=2)[0].path,
        ]
        return [p.read_bytes() for p in paths]

    assert make(tmp_path / "one") == make(tmp_path / "two")
