"""Damage that FFmpeg only logs reaches ``--on-corrupt``.

Two kinds of damage never raise in PyAV: a Matroska demuxer that skips a broken cluster
(it logs "invalid as first byte of an EBML number" and returns the packets after it),
and an FFV1 slice whose CRC fails (logged as "slice CRC mismatch", the frame is still
returned). Both must stop the job under ``abort`` (naming the frame) and be counted under
``skip``.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import av
import numpy as np
import pytest
from conftest import ZBVIDEO
from media import make_clip

from zbvideo.io.decode import open_video

FRAMES = 25


def _run(src: Path, dst: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*ZBVIDEO, "correct", str(src), "-o", str(dst), "--hfov", "120",
                           "--quiet", *args], capture_output=True, text=True, timeout=120,
                          check=False)


def _pts(path: Path) -> list[int]:
    with av.open(str(path)) as c:
        return [f.pts for f in c.decode(c.streams.video[0])]


def _ffv1_clusters(path: Path, **options: str) -> Path:
    """25 FFV1 frames of noise in Matroska clusters of 200 ms (several clusters)."""
    rng = np.random.default_rng(1)
    with av.open(str(path), "w", options={"cluster_time_limit": "200"}) as c:
        s = c.add_stream("ffv1", rate=25, options=options)
        s.width, s.height, s.pix_fmt = 160, 120, "yuv420p"
        for i in range(FRAMES):
            f = av.VideoFrame.from_ndarray(rng.integers(0, 256, (120, 160, 3), np.uint8),
                                           format="rgb24")
            f.pts = i
            c.mux(s.encode(f))
        c.mux(s.encode(None))
    return path


@pytest.fixture
def cluster_damage(tmp_path: Path) -> Path:
    """Such a clip with the header of its middle cluster zeroed: the demuxer logs an error,
    skips that cluster's frames and returns the rest."""
    good = _ffv1_clusters(tmp_path / "good.mkv")
    data = bytearray(good.read_bytes())
    clusters = [i for i in range(len(data) - 4) if data[i:i + 4] == b"\x1f\x43\xb6\x75"]
    assert len(clusters) >= 3
    k = clusters[len(clusters) // 2]
    data[k:k + 16] = bytes(16)
    bad = tmp_path / "cluster.mkv"
    bad.write_bytes(bytes(data))
    return bad


@pytest.fixture
def crc_damage(tmp_path: Path) -> tuple[Path, int]:
    """An FFV1 clip with slice CRCs, one byte flipped inside one frame's payload; returns
    the file and the pts of the damaged frame."""
    good = _ffv1_clusters(tmp_path / "crc_good.mkv", slicecrc="1", slices="4")
    with av.open(str(good)) as c:
        vs = c.streams.video[0]
        pkts = [(p.pos, p.size, p.pts) for p in c.demux(vs) if p.size]
    pos, size, pts = pkts[len(pkts) // 2]
    data = bytearray(good.read_bytes())
    data[pos + size // 2] ^= 0x55
    bad = tmp_path / "crc.mkv"
    bad.write_bytes(bytes(data))
    return bad, pts


def test_the_damage_is_silent_in_plain_pyav(cluster_damage: Path,
                                            crc_damage: tuple[Path, int]) -> None:
    # What the demuxer and decoder return without looking at their log: fewer frames with
    # no error, and a damaged frame with no error or corrupt flag.
    assert len(_pts(cluster_damage)) < FRAMES
    with av.open(str(crc_damage[0])) as c:
        frames = list(c.decode(c.streams.video[0]))
    assert len(frames) == FRAMES and not any(f.is_corrupt for f in frames)


def test_skipped_cluster_aborts_naming_the_gap(cluster_damage: Path, tmp_path: Path) -> None:
    r = _run(cluster_damage, tmp_path / "out.mkv")
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "cluster.mkv: frame" in r.stderr
    assert "the demuxer skipped damaged data before pts" in r.stderr
    assert "invalid as first byte of an EBML number" in r.stderr
    assert "--on-corrupt skip" in r.stderr
    assert not (tmp_path / "out.mkv").exists()


def test_skipped_cluster_is_counted_under_skip(cluster_damage: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.mkv"
    r = _run(cluster_damage, out, "--on-corrupt", "skip", "--json", "--codec", "ffv1")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    kept = _pts(out)
    assert s["frames"] == len(kept) < FRAMES
    # The pts gap (constant 40 ms frames) says how many frames the demuxer skipped.
    assert s["frames_skipped"] == FRAMES - len(kept)
    assert kept == sorted(kept)


def test_slice_crc_mismatch_aborts(crc_damage: tuple[Path, int], tmp_path: Path) -> None:
    bad, pts = crc_damage
    r = _run(bad, tmp_path / "out.mkv")
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "slice CRC mismatch" in r.stderr
    assert f"packet pts {pts}" in r.stderr
    assert not (tmp_path / "out.mkv").exists()


def test_slice_crc_mismatch_drops_exactly_that_frame_under_skip(
        crc_damage: tuple[Path, int], tmp_path: Path) -> None:
    bad, pts = crc_damage
    out = tmp_path / "out.mkv"
    r = _run(bad, out, "--on-corrupt", "skip", "--json", "--codec", "ffv1")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["frames_skipped"] == 1 and s["frames"] == FRAMES - 1
    kept = _pts(out)
    assert pts not in kept and len(kept) == FRAMES - 1


def test_a_clean_file_reports_no_damage(tmp_path: Path) -> None:
    good = make_clip(tmp_path / "good.mkv", codec="ffv1", size=(64, 48), n_frames=8,
                     codec_options={"slicecrc": "1"}).path
    src = open_video(good)
    try:
        seen: list[str] = []
        frames = [x for k, x in src.packets_and_frames(set(), "abort", on_warning=seen.append)
                  if k == "frame"]
    finally:
        src.close()
    assert len(frames) == 8 and not seen


def test_a_message_logged_in_two_calls_is_never_split(crc_damage: tuple[Path, int]) -> None:
    """FFV1 logs "slice CRC mismatch X!" and "at T seconds\\n" in two calls from a
    decoding thread; under load a take() fell between them and the abort named a later
    packet instead of the cited time. Simulated here by appending the two parts around a
    take(), on the capture of a real decode (so PyAV's own line breaks are used)."""
    from zbvideo.io.decode import _LibavDamage

    with av.open(str(crc_damage[0])) as c, _LibavDamage("matroska", "ffv1") as logs:
        list(c.decode(c.streams.video[0]))
        real = [m for _, name, m in logs.logs if name == "ffv1"]
        assert real and real[-1].endswith("\n")  # PyAV keeps libav's line break
        logs.take(final=True)
        logs.logs.append((av.logging.ERROR, "ffv1", "slice CRC mismatch 1234ABCD!"))
        assert logs.take() == {}  # the line has not ended: held back
        logs.logs.append((av.logging.ERROR, "ffv1", "at 0.480000 seconds\n"))
        assert logs.take() == {"decoder": "slice CRC mismatch 1234ABCD! at 0.480000 seconds"}
        logs.logs.append((av.logging.ERROR, "ffv1", "no line break yet"))
        assert logs.take(final=True) == {"decoder": "no line break yet"}
