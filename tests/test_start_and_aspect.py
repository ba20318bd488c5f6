"""Issue 12, cases 31 and 32: a start before 0, and the stream-level pixel aspect.

31. An input whose first video frame (or a copied stream) starts before 0: no output
    container shows anything before 0 (MP4/MOV hide it behind their edit list,
    Matroska's cluster timestamps are unsigned), so every stream is moved later by the
    same amount, with one warning line: all frames kept, every frame interval and the
    audio-to-video offset unchanged (within one tick), as ``ffmpeg -i in out`` does. An
    MP4 whose edit list trims its start (negative pts marked discard) starts at 0 and
    comes out at 0 with the same frame times.
32. A 2:1 sample aspect ratio must be visible on the output *stream* (what
    ``ffprobe -show_streams`` and PyAV's stream report), for every encoder and container,
    Matroska included (its DisplayWidth/DisplayHeight, written from the stream's field).

Clips are tiny, made with PyAV (the Matroska muxer is told not to move negative
timestamps, so the clip really starts at −0.5 s; each test checks its input first).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path
from types import SimpleNamespace

import av
import numpy as np
import pytest
from conftest import RunCli
from hypothesis import given
from hypothesis import strategies as st

from zbvideo.geometry.camera import CameraSpec
from zbvideo.io.avfields import set_stream_sample_aspect
from zbvideo.io.encode import start_shift
from zbvideo.jobspec import VideoOptions
from zbvideo.pipeline import correct_video
from zbvideo.settings import Correction

W, H = 64, 48
N = 16  # frames (the last after 0: a Matroska clip wholly before 0 reads back without pts)
MS = Fraction(1, 1000)


def _encoder(name: str) -> bool:
    try:
        av.codec.Codec(name, "w")
    except Exception:
        return False
    return True


def _negative_clip(path: Path, codec: str = "ffv1", start_ms: int = -500,
                   audio_ms: int | None = -520) -> None:
    """N frames 40 ms apart from ``start_ms`` (time base 1/1000), and a 48 kHz AAC track
    from ``audio_ms`` (None: no audio), written without the muxer's shift to 0."""
    with av.open(str(path), "w", options={"avoid_negative_ts": "disabled"}) as out:
        vs = out.add_stream(codec, rate=25)
        vs.width, vs.height, vs.pix_fmt = W, H, "yuv420p"
        vs.codec_context.time_base = MS
        vs.time_base = MS
        vs.codec_context.thread_count = 1
        a = None
        if audio_ms is not None:
            a = out.add_stream("aac", rate=48000, layout="mono")
            a.codec_context.thread_count = 1
        for i in range(N):
            img = np.full((H, W, 3), 20 * i % 256, np.uint8)
            img[:, i * 4:i * 4 + 4] = 255
            fr = av.VideoFrame.from_ndarray(img, format="rgb24").reformat(format="yuv420p")
            fr.pts, fr.time_base = start_ms + 40 * i, MS
            out.mux(vs.encode(fr))
        out.mux(vs.encode(None))
        if a is not None:
            t = np.arange(1024, dtype=np.float32) / 48000
            for k in range(N * 2):
                af = av.AudioFrame.from_ndarray((0.1 * np.sin(2 * np.pi * 440 * (t + k))
                                                 )[None, :], format="fltp", layout="mono")
                af.sample_rate, af.time_base = 48000, Fraction(1, 48000)
                af.pts = round(audio_ms * 48) + 1024 * k
                out.mux(a.encode(af))
            out.mux(a.encode(None))


def _times(path: Path) -> tuple[list[Fraction], Fraction | None, Fraction]:
    """Decoded video frame times (s), the first audio packet's time (s) and the video tick.

    The audio's packet time, not its ``start_time``: FFmpeg's demuxer reports a stream
    that starts at exactly 0 as starting after its encoder delay (AAC priming), one that
    starts elsewhere at its first packet; the packets are what is written."""
    with av.open(str(path)) as c:
        v = c.streams.video[0]
        a0 = None
        if c.streams.audio:
            audio = c.streams.audio[0]
            first = min(p.pts for p in c.demux(audio) if p.size)
            a0 = first * Fraction(audio.time_base)
    with av.open(str(path)) as c:
        v = c.streams.video[0]
        tb = Fraction(v.time_base)
        times = [f.pts * tb for f in c.decode(v)]
    return times, a0, tb


def _ffprobe_frames(path: Path) -> list[float] | None:
    """The video frame times ffprobe shows (what a player presents), or None without it."""
    exe = shutil.which("ffprobe")
    if exe is None:
        return None
    r = subprocess.run([exe, "-v", "error", "-select_streams", "v:0", "-show_entries",
                        "frame=pts_time", "-of", "csv=p=0", str(path)],
                       capture_output=True, text=True, check=True)
    return [float(x.strip(",")) for x in r.stdout.split() if x.strip(",")]


def _warnings(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("zbvideo: warning:")]


# -- case 31: a start before 0 -------------------------------------------------------


@pytest.mark.parametrize(("ext", "codec"), [("mkv", "ffv1"), ("mp4", "libx264"),
                                            ("mov", "libx264")])
def test_a_negative_start_moves_every_stream_with_one_warning(
        tmp_path: Path, run_cli: RunCli, ext: str, codec: str) -> None:
    src, dst = tmp_path / "neg.mkv", tmp_path / f"out.{ext}"
    _negative_clip(src)
    v_in, a_in, _ = _times(src)
    # The input really starts before 0: video at -0.5 s, audio earlier (AAC priming).
    assert v_in[0] == Fraction(-1, 2) and len(v_in) == N
    assert a_in is not None and a_in < v_in[0]
    r = run_cli("correct", src, "-o", dst, "--hfov", "100", "--codec", codec, "--json",
                "--quiet")
    assert r.returncode == 0, r.stderr
    warned = [w for w in _warnings(r.stderr) if "starts at" in w]
    assert len(warned) == 1, r.stderr
    shift = -a_in  # the earliest stream: everything moves so that it starts at 0
    assert f"starts at {float(a_in):.3f} s" in warned[0]
    assert f"moved {float(shift):.3f} s later" in warned[0]
    summary = json.loads(r.stdout)
    assert summary["frames"] == N and summary["start_shift_s"] == pytest.approx(float(shift))
    v_out, a_out, tick = _times(dst)
    # Every frame kept, each moved by the same shift (within one output tick).
    assert len(v_out) == N
    for t_in, t_out in zip(v_in, v_out, strict=True):
        assert abs(t_out - (t_in + shift)) <= tick, (t_in, t_out)
    # The audio keeps its offset to the video (one tick of either stream at most).
    assert a_out is not None
    assert abs((a_out - v_out[0]) - (a_in - v_in[0])) <= tick + Fraction(1, 1000)
    shown = _ffprobe_frames(dst)
    if shown is not None:  # what a player presents: all frames, none hidden before 0
        assert len(shown) == N and shown[0] == pytest.approx(float(v_out[0]), abs=1e-3)


def test_a_negative_start_without_copied_streams_starts_the_video_at_0(
        tmp_path: Path) -> None:
    src, dst = tmp_path / "neg.mkv", tmp_path / "out.mkv"
    _negative_clip(src, audio_ms=None)
    v_in, _, _ = _times(src)
    assert v_in[0] == Fraction(-1, 2)
    s = correct_video(src, dst, Correction(CameraSpec(hfov=100.0)),
                      VideoOptions(quiet=True))
    assert s["start_shift_s"] == 0.5
    assert sum("starts at -0.500 s" in w for w in s["warnings"]) == 1
    v_out, _, _ = _times(dst)
    assert v_out == [t + Fraction(1, 2) for t in v_in]  # 1/1000 time base: exact


def test_an_mp4_edit_list_start_stays_at_0_with_the_same_frame_times(
        tmp_path: Path, run_cli: RunCli) -> None:
    """MP4 trims a start before 0 with its edit list: the frames before 0 are marked
    discard and not shown. Such a file starts at 0 and so does its output, frame for
    frame, with no warning (nothing is moved)."""
    src, dst = tmp_path / "trimmed.mp4", tmp_path / "out.mp4"
    with av.open(str(src), "w") as out:
        vs = out.add_stream("libx264", rate=25)
        vs.width, vs.height, vs.pix_fmt = W, H, "yuv420p"
        vs.codec_context.time_base = MS
        vs.codec_context.thread_count = 1
        for i in range(N):
            fr = av.VideoFrame.from_ndarray(np.full((H, W, 3), 15 * i, np.uint8),
                                            format="rgb24").reformat(format="yuv420p")
            fr.pts, fr.time_base = -200 + 40 * i, MS
            out.mux(vs.encode(fr))
        out.mux(vs.encode(None))
    with av.open(str(src)) as c:  # the negative packets are there, marked discard
        pk = [p for p in c.demux(c.streams.video[0]) if p.size]
        assert sum(p.is_discard for p in pk) == 5 and min(p.pts for p in pk) < 0
    v_in, _, _ = _times(src)
    assert v_in[0] == 0 and len(v_in) == N - 5
    r = run_cli("correct", src, "-o", dst, "--hfov", "100", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert not [w for w in _warnings(r.stderr) if "starts at" in w], r.stderr
    assert json.loads(r.stdout)["start_shift_s"] is None
    v_out, _, tick = _times(dst)
    assert len(v_out) == len(v_in)
    assert all(abs(a - b) <= tick for a, b in zip(v_in, v_out, strict=True))


def _fake(index: int, tb: Fraction, start: int | None) -> SimpleNamespace:
    return SimpleNamespace(index=index, time_base=tb, start_time=start)


@given(
    tb_num=st.integers(1, 1001), tb_den=st.sampled_from([25, 1000, 12800, 44100, 48000, 90000]),
    first=st.integers(-10**6, 10**6),
    others=st.lists(st.tuples(st.sampled_from([1000, 44100, 48000, 90000]),
                              st.one_of(st.none(), st.integers(-10**6, 10**6))), max_size=3),
)
def test_start_shift_makes_the_earliest_start_0_within_one_tick(
        tb_num: int, tb_den: int, first: int, others: list[tuple[int, int | None]]) -> None:
    tb = Fraction(tb_num, tb_den)
    source = SimpleNamespace(time_base=tb)
    copied = [_fake(i + 1, Fraction(1, d), s) for i, (d, s) in enumerate(others)]
    starts = [first * tb] + [s.start_time * s.time_base for s in copied
                             if s.start_time is not None]
    shift = start_shift(source, first, copied)  # type: ignore[arg-type]
    if min(starts) >= 0:
        assert shift is None
        return
    assert shift is not None and shift.seconds == -min(starts)
    # Every stream moves by the same time, each rounded to its own tick.
    assert abs(shift.video * tb - shift.seconds) <= tb / 2
    for s in copied:
        assert abs(shift.copied[s.index] * s.time_base - shift.seconds) <= s.time_base / 2
    moved = [first * tb + shift.video * tb] + [
        (s.start_time + shift.copied[s.index]) * s.time_base for s in copied
        if s.start_time is not None]
    assert min(moved) >= -max([tb] + [s.time_base for s in copied])  # ≥ 0 within a tick


# -- case 32: the stream-level pixel aspect ----------------------------------------------

SAR = Fraction(2, 1)

#: (encoder, extension) pairs zbvideo writes; those whose encoder is missing are skipped.
OUTPUTS = [("ffv1", "mkv"), ("libx264", "mp4"), ("libx264", "mkv"), ("libx264", "mov"),
           ("libx265", "mp4"), ("libx265", "mkv"), ("prores_ks", "mov"),
           ("prores_ks", "mkv"), ("libvpx-vp9", "webm"), ("libvpx-vp9", "mkv"),
           ("libsvtav1", "mkv"), ("libsvtav1", "mp4")]


def _anamorphic_clip(path: Path, codec: str) -> Path:
    """3 frames with a 2:1 ratio on the encoder, the frames (a ``setsar`` filter) and the
    stream, as ``ffmpeg -vf setsar=2/1`` writes them."""
    import av.filter

    with av.open(str(path), "w") as out:
        vs = out.add_stream(codec, rate=25)
        vs.width, vs.height, vs.pix_fmt = W, H, "yuv420p"
        vs.codec_context.thread_count = 1
        vs.codec_context.sample_aspect_ratio = SAR
        assert set_stream_sample_aspect(vs, SAR)
        g = av.filter.Graph()
        buf = g.add_buffer(width=W, height=H, format="yuv420p", time_base=Fraction(1, 25))
        ss, sink = g.add("setsar", "2/1"), g.add("buffersink")
        buf.link_to(ss)
        ss.link_to(sink)
        g.configure()
        for i in range(3):
            fr = av.VideoFrame.from_ndarray(np.full((H, W, 3), 60 * i, np.uint8),
                                            format="rgb24").reformat(format="yuv420p")
            fr.pts, fr.time_base = i, Fraction(1, 25)
            g.push(fr)
            out.mux(vs.encode(g.pull()))
        out.mux(vs.encode(None))
    return path


@pytest.fixture(scope="module")
def anamorphic(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """2:1 inputs: FFV1 in Matroska and H.264 in MP4."""
    d = tmp_path_factory.mktemp("sar")
    return {"mkv": _anamorphic_clip(d / "in.mkv", "ffv1"),
            "mp4": _anamorphic_clip(d / "in.mp4", "libx264")}


def _stream_sar(path: Path) -> tuple[Fraction | None, str | None]:
    """The video stream's ratio as PyAV and as ``ffprobe -show_streams`` report it."""
    with av.open(str(path)) as c:
        pyav = c.streams.video[0].sample_aspect_ratio
    exe = shutil.which("ffprobe")
    probe = None
    if exe is not None:
        probe = subprocess.run([exe, "-v", "error", "-select_streams", "v:0", "-show_entries",
                                "stream=sample_aspect_ratio", "-of", "csv=p=0", str(path)],
                               capture_output=True, text=True, check=True).stdout.strip()
    return pyav, probe


@pytest.mark.parametrize("src_kind", ["mkv", "mp4"])
@pytest.mark.parametrize(("encoder", "ext"), OUTPUTS)
def test_the_pixel_aspect_is_on_the_output_stream(
        tmp_path: Path, anamorphic: dict[str, Path], src_kind: str, encoder: str,
        ext: str) -> None:
    if not _encoder(encoder):
        pytest.skip(f"{encoder} is not in this FFmpeg build")
    src = anamorphic[src_kind]
    assert _stream_sar(src)[0] == SAR
    dst = tmp_path / f"out.{ext}"
    s = correct_video(src, dst, Correction(CameraSpec(hfov=100.0)),
                      VideoOptions(codec=encoder, quiet=True))
    assert s["pixel_aspect"] == "2"
    assert not [w for w in s["warnings"] if "pixel aspect" in w], s["warnings"]
    pyav, probe = _stream_sar(dst)
    assert pyav == SAR
    if probe is not None:
        assert probe == "2:1"


def test_a_container_without_the_field_says_so(tmp_path: Path,
                                               anamorphic: dict[str, Path]) -> None:
    """VP9 has no pixel-aspect field and IVF none either: one warning, square pixels."""
    if not _encoder("libvpx-vp9"):
        pytest.skip("libvpx-vp9 is not in this FFmpeg build")
    s = correct_video(anamorphic["mkv"], tmp_path / "out.ivf",
                      Correction(CameraSpec(hfov=100.0)),
                      VideoOptions(codec="libvpx-vp9", quiet=True))
    said = [w for w in s["warnings"] if "pixel aspect" in w]
    assert len(said) == 1 and "ivf output holds none" in said[0]


def test_the_stream_field_is_left_alone_unless_its_layout_is_confirmed(
        anamorphic: dict[str, Path]) -> None:
    """An input stream already has a ratio: the guard refuses and writes nothing."""
    with av.open(str(anamorphic["mkv"])) as c:
        v = c.streams.video[0]
        before = v.sample_aspect_ratio
        assert before == SAR
        assert set_stream_sample_aspect(v, Fraction(3, 1)) is False
        assert v.sample_aspect_ratio == before
