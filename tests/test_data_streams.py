"""Camera data tracks on real GoPro footage: GPMF telemetry, timecode, handler names.

The clip (``shared/footage/gopro-hero5-karma.mp4``, MIT/Apache-2.0, see the README
beside it) holds H.264, AAC and three GoPro data tracks: ``tmcd`` (timecode), ``gpmd``
(GPMF telemetry, read by Gyroflow and telemetry tools) and ``fdsc``. A short cut cannot
stand in for it: no muxer FFmpeg has writes its ``fdsc`` track back, so the file is
read where CI puts it, ``shared/`` beside the clone (also two levels up, for a git
worktree under ``wt/``); the tests skip when it is absent.

Checked against the input: every data packet's bytes, pts, dts and duration (PyAV),
and independently with ffprobe (tags, handler names, each packet's MD5 and time).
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
import pytest

from zbvideo.io.avfields import set_stream_frame_rate, stream_codec_tag, stream_frame_rate

REPO = Path(__file__).resolve().parents[1]
CLIP_NAME = "gopro-hero5-karma.mp4"
CLIP = next((d / "shared" / "footage" / CLIP_NAME for d in (REPO.parent, REPO.parents[1])
             if (d / "shared" / "footage" / CLIP_NAME).is_file()), None)
FFPROBE = shutil.which("ffprobe")

pytestmark = [
    pytest.mark.skipif(CLIP is None, reason=f"{CLIP_NAME} not in ../shared/footage/"),
    pytest.mark.skipif(FFPROBE is None, reason="ffprobe is not installed"),
]

#: Cheap settings: the data tracks do not depend on the picture.
FAST = ("--hfov", "118", "--size", "428x240", "--crf", "40", "--encoder-preset", "ultrafast")

Packet = tuple[bytes, int | None, int | None, int, Fraction]


def _correct(out: Path) -> tuple[dict[str, Any], str]:
    """Correct the clip into ``out``: the JSON summary and stderr."""
    assert CLIP is not None
    res = subprocess.run([sys.executable, "-m", "zbvideo", "correct", str(CLIP), "-o",
                          str(out), *FAST, "--json", "--quiet"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout), res.stderr


def _probe(path: Path) -> list[dict[str, Any]]:
    """ffprobe's streams of ``path``."""
    res = subprocess.run([FFPROBE or "ffprobe", "-v", "error", "-of", "json", "-show_streams",
                          str(path)], capture_output=True, text=True, check=True)
    return json.loads(res.stdout)["streams"]


def _by_tag(path: Path) -> dict[str, dict[str, Any]]:
    """ffprobe's stream entry of each codec tag (``gpmd``, ``tmcd``, ``avc1`` ...)."""
    return {s["codec_tag_string"]: s for s in _probe(path)}


def _packets(path: Path, index: int) -> list[Packet]:
    """Every packet of stream ``index``: payload, pts, dts, duration, time base (PyAV)."""
    with av.open(str(path)) as c:
        st = c.streams[index]
        return [(bytes(p), p.pts, p.dts, p.duration, st.time_base)
                for p in c.demux(st) if p.size > 0]


def _probe_packets(path: Path, index: int) -> list[tuple[str, float]]:
    """ffprobe's MD5 and pts (seconds) of every packet of stream ``index``."""
    res = subprocess.run([FFPROBE or "ffprobe", "-v", "error", "-select_streams", str(index),
                          "-show_packets", "-show_data_hash", "MD5", "-show_entries",
                          "packet=pts_time,data_hash", "-of", "json", str(path)],
                         capture_output=True, text=True, check=True)
    return [(p["data_hash"], float(p["pts_time"])) for p in json.loads(res.stdout)["packets"]]


def _same_packets(src: Path, i: int, dst: Path, j: int) -> int:
    """Assert stream ``i`` of ``src`` and ``j`` of ``dst`` hold the same packets; their count."""
    a, b = _packets(src, i), _packets(dst, j)
    assert [p[0] for p in b] == [p[0] for p in a]  # bytes, packet for packet
    assert [p[1] * p[4] for p in b] == [p[1] * p[4] for p in a]  # pts, seconds (exact)
    assert [p[2] * p[4] for p in b] == [p[2] * p[4] for p in a]  # dts
    assert [p[3] * p[4] for p in b] == [p[3] * p[4] for p in a]  # duration
    pa, pb = _probe_packets(src, i), _probe_packets(dst, j)
    assert pb == pa and len(pa) == len(a)
    return len(a)


@pytest.fixture(scope="module")
def source() -> dict[str, dict[str, Any]]:
    """The clip's streams by tag; checks it is the clip the tests expect."""
    assert CLIP is not None
    streams = _by_tag(CLIP)
    assert sorted(streams) == ["avc1", "fdsc", "gpmd", "mp4a", "tmcd"]
    assert [s["index"] for s in _probe(CLIP)] == [0, 1, 2, 3, 4]
    return streams


@pytest.fixture(scope="module")
def mp4(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    out = tmp_path_factory.mktemp("gopro") / "out.mp4"
    return (out, *_correct(out))


@pytest.fixture(scope="module")
def mov(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    out = tmp_path_factory.mktemp("gopro") / "out.mov"
    return (out, *_correct(out))


def test_gpmf_telemetry_is_copied_into_mp4(source: dict[str, dict[str, Any]],
                                           mp4: tuple[Path, dict[str, Any], str]) -> None:
    """The ``gpmd`` track: same tag, handler name and every packet (bytes and times)."""
    out, summary, _ = mp4
    after = _by_tag(out)
    gpmd = after["gpmd"]
    assert gpmd["codec_type"] == "data" and gpmd["codec_name"] == "bin_data"
    assert gpmd["tags"]["handler_name"] == source["gpmd"]["tags"]["handler_name"]
    assert gpmd["tags"]["handler_name"].strip() == "GoPro MET"
    assert _same_packets(CLIP, source["gpmd"]["index"], out, gpmd["index"]) == 13
    entry = next(s for s in summary["streams"] if s["input_index"] == source["gpmd"]["index"])
    assert entry["action"] == "copied" and entry["tag"] == "gpmd"
    assert entry["output_index"] == gpmd["index"]


def test_mp4_keeps_handler_names_and_the_timecode(source: dict[str, dict[str, Any]],
                                                  mp4: tuple[Path, dict[str, Any], str]
                                                  ) -> None:
    """Video and audio keep their handler names; the timecode survives as the video's tag
    and a timecode track the MP4 muxer writes (FFmpeg's MP4 tag list has no tmcd entry to
    copy the track itself, so that track's handler name is the video's)."""
    out, summary, _ = mp4
    after = _by_tag(out)
    for tag in ("avc1", "mp4a"):
        assert after[tag]["tags"]["handler_name"] == source[tag]["tags"]["handler_name"]
    assert after["avc1"]["tags"]["timecode"] == "19:26:48:04"
    assert after["tmcd"]["tags"]["timecode"] == "19:26:48:04"
    entry = next(s for s in summary["streams"] if s["input_index"] == source["tmcd"]["index"])
    assert entry["action"] == "timecode" and ".mov" in entry["reason"]


def test_mov_copies_gpmf_and_timecode_tracks(source: dict[str, dict[str, Any]],
                                             mov: tuple[Path, dict[str, Any], str]) -> None:
    """MOV: ``gpmd`` and ``tmcd`` copied as tracks, packet for packet, handler names kept."""
    out, summary, _ = mov
    after = _by_tag(out)
    assert sorted(after) == ["avc1", "gpmd", "mp4a", "tmcd"]
    for tag in ("avc1", "mp4a", "gpmd", "tmcd"):
        assert after[tag]["tags"]["handler_name"] == source[tag]["tags"]["handler_name"], tag
    assert after["tmcd"]["tags"]["handler_name"].strip() == "GoPro TCD"
    assert after["tmcd"]["tags"]["timecode"] == "19:26:48:04"
    assert after["avc1"]["tags"]["timecode"] == "19:26:48:04"  # the video → tmcd reference
    assert after["tmcd"]["avg_frame_rate"] == source["tmcd"]["avg_frame_rate"]
    assert _same_packets(CLIP, source["gpmd"]["index"], out, after["gpmd"]["index"]) == 13
    assert _same_packets(CLIP, source["tmcd"]["index"], out, after["tmcd"]["index"]) == 1
    actions = {s["input_index"]: s["action"] for s in summary["streams"]}
    assert actions == {0: "encoded", 1: "copied", 2: "copied", 3: "copied", 4: "dropped"}


@pytest.mark.parametrize("container", ["mp4", "mov"])
def test_a_data_track_the_muxer_cannot_write_is_named_in_one_warning(
        container: str, source: dict[str, dict[str, Any]], request: pytest.FixtureRequest
        ) -> None:
    """``fdsc``: FFmpeg writes no sample description for it (MOV) or has no tag (MP4). It
    is left out alone (the other data tracks stay) with one warning naming it."""
    out, summary, stderr = request.getfixturevalue(container)
    index = source["fdsc"]["index"]
    said = [w for w in summary["warnings"] if f"stream #{index} " in w]
    assert len(said) == 1, summary["warnings"]
    assert "\n" not in said[0] and "fdsc" in said[0] and "GoPro SOS" in said[0]
    assert "not copied" in said[0] and container in said[0]
    assert said[0] in stderr
    assert "fdsc" not in _by_tag(out)
    entry = next(s for s in summary["streams"] if s["input_index"] == index)
    assert entry["action"] == "dropped" and entry["tag"] == "fdsc"
    # No other stream of the clip is warned about.
    assert len(summary["warnings"]) == 1, summary["warnings"]


def test_matroska_names_the_container_that_keeps_gpmf(tmp_path: Path,
                                                      source: dict[str, dict[str, Any]]
                                                      ) -> None:
    """Matroska takes no GoPro data track: the warning for ``gpmd`` says to write MOV or
    MP4; the timecode stays the video's tag; video and audio are written."""
    out = tmp_path / "out.mkv"
    summary, _ = _correct(out)
    index = source["gpmd"]["index"]
    said = [w for w in summary["warnings"] if f"stream #{index} " in w]
    assert len(said) == 1 and "gpmd" in said[0] and "write .mov or .mp4" in said[0]
    assert [s["codec_type"] for s in _probe(out)] == ["video", "audio"]
    tags = {k.lower(): v for k, v in _probe(out)[0]["tags"].items()}
    assert tags["timecode"] == "19:26:48:04"


def test_avfields_reads_tags_and_rates_of_data_streams() -> None:
    """The codec tags and frame rates PyAV hides for data streams, read from the clip."""
    assert CLIP is not None
    with av.open(str(CLIP)) as c:
        assert [stream_codec_tag(s) for s in c.streams] == ["avc1", "mp4a", "tmcd", "gpmd",
                                                            "fdsc"]
        assert stream_frame_rate(c.streams[2]) == Fraction(30000, 1001)
        assert stream_frame_rate(c.streams[3]) is None
        assert stream_frame_rate(c.streams[0]) == c.streams[0].average_rate


def test_set_stream_frame_rate_writes_only_an_unset_rate(tmp_path: Path) -> None:
    """A copied data stream gets the rate; a stream with a rate already is left alone."""
    assert CLIP is not None
    with av.open(str(CLIP)) as src, av.open(str(tmp_path / "x.mov"), "w") as out:
        vs = out.add_stream("libx264", rate=25)
        tc = out.add_stream_from_template(src.streams[2])
        assert stream_frame_rate(tc) is None
        assert set_stream_frame_rate(tc, Fraction(30000, 1001))
        assert stream_frame_rate(tc) == Fraction(30000, 1001)
        assert set_stream_frame_rate(tc, Fraction(25)) is False
        assert set_stream_frame_rate(vs, Fraction(50)) is False
        assert stream_frame_rate(vs) == Fraction(25)
        assert set_stream_frame_rate(tc, Fraction(-1)) is False
