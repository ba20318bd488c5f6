"""The streaming video pipeline end to end: formats, timing, streams, metadata, safety.

Clips are tiny (≤ 96×64, ≤ 12 frames) and made with PyAV in ``tmp_path``.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from zbvideo.errors import DecodeError, InvalidArgumentError, OutputFileError
from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.projection import LambdaField
from zbvideo.io.frames import frame_format, plane_view
from zbvideo.jobspec import VideoOptions
from zbvideo.pipeline import correct_video
from zbvideo.settings import Correction
from zbvideo.warp import Interp

W, H = 48, 32


def _fill_random(fr: av.VideoFrame, rng: np.random.Generator) -> None:
    fmt = frame_format(fr.format.name)
    for spec in fmt.planes:
        v = plane_view(fr, spec, fr.width, fr.height)
        v[...] = rng.integers(0, 1 << fmt.bits, size=v.shape, dtype=v.dtype)


def make_clip(path: Path, pix_fmt: str, codec: str = "ffv1", pts: list[int] | None = None,
              size: tuple[int, int] = (W, H), time_base: Fraction = Fraction(1, 1000),
              audio: bool = False, options: dict[str, str] | None = None,
              setup=None) -> None:
    """Write a clip of random frames at the given pts (in ``time_base``)."""
    pts = pts if pts is not None else [0, 40, 80, 120]
    rng = np.random.default_rng(len(pts) * 7 + len(pix_fmt))
    with av.open(str(path), "w") as c:
        s = c.add_stream(codec, rate=25)
        s.width, s.height = size
        s.pix_fmt = pix_fmt
        s.codec_context.time_base = time_base
        s.time_base = time_base
        if options:
            s.codec_context.options = options
        if setup is not None:
            setup(s)
        a = None
        if audio:
            a = c.add_stream("aac", rate=48000, layout="mono")
        for p in pts:
            fr = av.VideoFrame(size[0], size[1], pix_fmt)
            _fill_random(fr, rng)
            fr.pts = p
            fr.time_base = time_base
            c.mux(s.encode(fr))
        c.mux(s.encode(None))
        if a is not None:
            for i in range(8):
                af = av.AudioFrame.from_ndarray(
                    rng.standard_normal((1, 1024)).astype(np.float32) * 0.1, format="fltp",
                    layout="mono")
                af.sample_rate = 48000
                af.pts = i * 1024
                c.mux(a.encode(af))
            c.mux(a.encode(None))


def decoded(path: Path) -> list[tuple[int, str, int, int, list[np.ndarray]]]:
    """(pts, pix_fmt, width, height, planes) of every frame of the first video stream."""
    out = []
    with av.open(str(path)) as c:
        for fr in c.decode(video=0):
            fmt = frame_format(fr.format.name)
            planes = [plane_view(fr, s, fr.width, fr.height).copy() for s in fmt.planes]
            out.append((fr.pts, fr.format.name, fr.width, fr.height, planes))
    return out


def _corr(lam: float = 1.0, hfov: float = 100.0, interp: Interp = Interp.CUBIC) -> Correction:
    return Correction(camera=CameraSpec(hfov=hfov), lam=LambdaField.constant(lam), interp=interp)


def _zbvideo(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the installed command in a subprocess (end to end)."""
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], capture_output=True,
                          text=True, timeout=120, check=False)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the command line in this process (same ``main``, no interpreter start-up)."""
    import contextlib
    import io

    from zbvideo.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(args))
        except SystemExit as exc:  # argparse errors
            rc = int(exc.code or 0)
    return subprocess.CompletedProcess(list(args), rc, out.getvalue(), err.getvalue())


FFV1_FORMATS = ["yuv420p", "yuv422p", "yuv444p", "yuv420p10le", "yuv422p10le", "yuv444p10le",
                "yuv420p12le", "yuv422p12le", "yuv444p12le", "gray", "gray10le", "yuva420p"]
#: Formats FFV1 does not take: stored and written as rawvideo in NUT to keep them exactly.
RAW_FORMATS = ["rgb24", "gbrp", "rgba"]


@pytest.mark.parametrize("pix_fmt", FFV1_FORMATS + RAW_FORMATS)
def test_identity_round_trip_keeps_format_size_pts_and_samples(tmp_path: Path,
                                                               pix_fmt: str) -> None:
    # λ = 1 with corners framing is the identity, so lossless output must equal
    # the input sample for sample, in the input's own pixel format.
    codec, ext = ("ffv1", ".mkv") if pix_fmt in FFV1_FORMATS else ("rawvideo", ".nut")
    src, dst = tmp_path / f"in{ext}", tmp_path / f"out{ext}"
    make_clip(src, pix_fmt, codec, pts=[3, 43, 50, 130])  # irregular (VFR), first pts ≠ 0
    summary = correct_video(src, dst, _corr(1.0), VideoOptions(codec=codec, quiet=True))
    a, b = decoded(src), decoded(dst)
    assert len(a) == len(b) == 4 and summary["frames"] == 4
    assert summary["pix_fmt"] == pix_fmt and summary["codec"] == codec
    for fa, fb in zip(a, b, strict=True):
        assert fa[:4] == fb[:4]  # pts, pix_fmt, width, height
        for pa, pb in zip(fa[4], fb[4], strict=True):
            np.testing.assert_array_equal(pa, pb)


def test_ffv1_needs_lossless_repack_for_packed_rgb(tmp_path: Path) -> None:
    # FFV1 takes no rgb24; the closest format it takes (bgr0) loses nothing.
    src, dst = tmp_path / "in.nut", tmp_path / "out.mkv"
    make_clip(src, "rgb24", "rawvideo", pts=[0, 40])
    summary = correct_video(src, dst, _corr(1.0), VideoOptions(codec="ffv1", quiet=True))
    assert summary["pix_fmt"] == "bgr0" and not summary["warnings"]
    with av.open(str(src)) as c1, av.open(str(dst)) as c2:
        for f1, f2 in zip(c1.decode(video=0), c2.decode(video=0), strict=True):
            np.testing.assert_array_equal(f1.to_ndarray(), f2.reformat(format="rgb24").to_ndarray())


def test_correction_changes_pixels_and_is_deterministic(tmp_path: Path) -> None:
    src = tmp_path / "in.mkv"
    make_clip(src, "yuv420p10le", pts=[0, 40, 80])
    outs = []
    for k in range(2):
        dst = tmp_path / f"out{k}.mkv"
        correct_video(src, dst, _corr(0.0, 120.0), VideoOptions(quiet=True))
        outs.append([hashlib.md5(np.concatenate([p.ravel() for p in f[4]]).tobytes()).hexdigest()
                     for f in decoded(dst)])
    assert outs[0] == outs[1]
    ins = [hashlib.md5(np.concatenate([p.ravel() for p in f[4]]).tobytes()).hexdigest()
           for f in decoded(src)]
    assert ins != outs[0]


def _packets(path: Path, kind: str) -> list[tuple[int | None, bytes]]:
    with av.open(str(path)) as c:
        st = next(s for s in c.streams if s.type == kind)
        return [(p.pts, bytes(p)) for p in c.demux(st) if p.size]


def test_cli_h264_with_audio_end_to_end(tmp_path: Path) -> None:
    src, dst = tmp_path / "in.mp4", tmp_path / "out.mp4"
    make_clip(src, "yuv420p", "libx264", pts=[5, 6, 7, 8, 9, 10], time_base=Fraction(1, 25),
              size=(64, 48), audio=True)
    r = _zbvideo("correct", str(src), "-o", str(dst), "--hfov", "110", "--lambda", "0.2",
                 "--crf", "20", "--encoder-preset", "veryfast", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["frames"] == 6 and s["codec"] == "libx264" and s["crf"] == 20
    assert s["preset"] == "veryfast" and s["pix_fmt"] == "yuv420p" and s["grids_built"] == 2
    assert s["input"] == str(src) and s["output"] == str(dst) and s["seconds"] > 0
    assert s["fps"] > 0
    assert [x["action"] for x in s["streams"]] == ["encoded", "copied"]
    assert r.stderr == ""  # no TTY: no progress bar, no warnings
    # Every frame's pts (first one ≠ 0) and the audio packets are kept.
    assert [f[0] for f in decoded(dst)] == [f[0] for f in decoded(src)]
    assert _packets(dst, "audio") == _packets(src, "audio")
    with av.open(str(dst)) as c:
        assert c.streams.video[0].average_rate == 25


def test_hdr_hevc_keeps_tags_side_data_and_rotation(tmp_path: Path) -> None:
    src, dst = tmp_path / "hdr.mp4", tmp_path / "out.mp4"
    x265 = ("log-level=error:hdr10=1:master-display=G(13250,34500)B(7500,3000)R(34000,16000)"
            "WP(15635,16450)L(10000000,1):max-cll=1000,400")

    def setup(s) -> None:
        cc = s.codec_context
        cc.color_primaries, cc.color_trc, cc.colorspace = 9, 16, 9  # BT.2020, PQ, BT.2020nc
        s.set_display_rotation(90)

    make_clip(src, "yuv420p10le", "libx265", pts=[2, 3, 4], time_base=Fraction(1, 25),
              size=(64, 48), audio=True, options={"x265-params": x265}, setup=setup)
    summary = correct_video(src, dst, _corr(0.3, 110.0), VideoOptions(quiet=True))
    assert summary["codec"] == "libx265" and summary["pix_fmt"] == "yuv420p10le"
    T = av.sidedata.sidedata.Type
    with av.open(str(src)) as c:
        want = [(bytes(f.side_data[T.MASTERING_DISPLAY_METADATA]),
                 bytes(f.side_data[T.CONTENT_LIGHT_LEVEL])) for f in c.decode(video=0)]
    with av.open(str(dst)) as c:
        frames = list(c.decode(video=0))
    assert len(frames) == 3
    for f, (md, cll) in zip(frames, want, strict=True):
        assert f.format.name == "yuv420p10le"
        assert (f.color_primaries, f.color_trc, f.colorspace) == (9, 16, 9)
        assert bytes(f.side_data[T.MASTERING_DISPLAY_METADATA]) == md
        assert bytes(f.side_data[T.CONTENT_LIGHT_LEVEL]) == cll
        assert f.rotation == 90
    assert [f[0] for f in decoded(dst)] == [f[0] for f in decoded(src)]
    assert _packets(dst, "audio") == _packets(src, "audio")


def test_null_needs_no_output_and_writes_nothing(tmp_path: Path) -> None:
    src = tmp_path / "in.mkv"
    make_clip(src, "yuv420p", pts=[0, 40, 80])
    before = sorted(p.name for p in tmp_path.iterdir())
    r = _zbvideo("correct", str(src), "--null", "--hfov", "100", "--interp", "linear", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["frames"] == 3 and s["null"] is True and s["output"] is None
    assert s["codec"] is None and s["grids_built"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    r = _cli("correct", str(src), "--hfov", "100")
    assert r.returncode == 2 and "-o OUTPUT is required" in r.stderr


def _assert_clean_failure(r: subprocess.CompletedProcess[str], dst: Path, status: int,
                          text: str) -> None:
    assert r.returncode == status, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert text in r.stderr
    assert not dst.exists()
    assert not [p for p in dst.parent.iterdir() if ".part" in p.name]


def test_bad_inputs_fail_cleanly(tmp_path: Path) -> None:
    dst = tmp_path / "out.mkv"
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    _assert_clean_failure(_cli("correct", str(empty), "-o", str(dst), "--hfov", "90"),
                          dst, 2, "empty")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"this is not a video" * 50)
    _assert_clean_failure(_cli("correct", str(junk), "-o", str(dst), "--hfov", "90"),
                          dst, 2, "not a readable video file")
    good = tmp_path / "good.mkv"
    make_clip(good, "yuv420p", "libx264", pts=list(range(0, 480, 40)),
              options={"g": "3"})
    raw = good.read_bytes()
    trunc = tmp_path / "trunc.mkv"
    trunc.write_bytes(raw[: len(raw) // 2])
    _assert_clean_failure(_cli("correct", str(trunc), "-o", str(dst), "--hfov", "90"),
                          dst, 1, "truncated")
    corrupt = tmp_path / "corrupt.mkv"
    _damage_packet(good, corrupt, 6, "zero")  # keyframe 6 (g=3): flagged corrupt
    r = _cli("correct", str(corrupt), "-o", str(dst), "--hfov", "90")
    _assert_clean_failure(r, dst, 1, "frame ")
    assert "corrupt.mkv" in r.stderr
    # The documented alternative: drop damaged frames and go on.
    r = _cli("correct", str(corrupt), "-o", str(dst), "--hfov", "90", "--on-corrupt",
                 "skip", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["frames_skipped"] >= 1 and s["frames"] + s["frames_skipped"] == 12
    assert dst.exists()


def _damage_packet(src: Path, dst: Path, index: int, how: str) -> None:
    """Remux ``src`` with video packet ``index`` damaged: zero its last ¾ or cut it to ⅓."""
    with av.open(str(src)) as c, av.open(str(dst), "w") as o:
        s = c.streams.video[0]
        os_ = o.add_stream_from_template(s)
        for i, p in enumerate(pk for pk in c.demux(s) if pk.size):
            b = bytearray(bytes(p))
            if i == index:
                b = b[: len(b) // 3] if how == "cut" else b[: len(b) // 4] + bytes(len(b) * 3 // 4)
            q = av.Packet(bytes(b))
            q.pts, q.dts, q.time_base, q.is_keyframe = p.pts, p.dts, p.time_base, p.is_keyframe
            q.stream = os_
            o.mux(q)


def test_undecodable_packet_names_the_packet(tmp_path: Path) -> None:
    good, bad, dst = tmp_path / "good.mkv", tmp_path / "cut.mkv", tmp_path / "out.mkv"
    make_clip(good, "yuv420p", "libx264", pts=list(range(0, 480, 40)), options={"g": "3"})
    _damage_packet(good, bad, 6, "cut")
    r = _cli("correct", str(bad), "-o", str(dst), "--hfov", "90")
    _assert_clean_failure(r, dst, 1, "cannot decode (packet pts ")
    assert "cut.mkv" in r.stderr


def test_no_video_stream(tmp_path: Path) -> None:
    src, dst = tmp_path / "audio.mka", tmp_path / "out.mkv"
    with av.open(str(src), "w") as c:
        a = c.add_stream("flac", rate=8000, layout="mono")
        af = av.AudioFrame.from_ndarray(np.zeros((1, 1024), np.int16), format="s16",
                                        layout="mono")
        af.sample_rate, af.pts = 8000, 0
        c.mux(a.encode(af))
        c.mux(a.encode(None))
    _assert_clean_failure(_cli("correct", str(src), "-o", str(dst), "--hfov", "90"),
                          dst, 2, "no video stream")


def test_output_checks(tmp_path: Path) -> None:
    src = tmp_path / "in.mkv"
    make_clip(src, "yuv420p", pts=[0, 40])
    with pytest.raises(OutputFileError, match="is the input"):
        correct_video(src, src, _corr(), VideoOptions(overwrite=True, quiet=True))
    mp4 = tmp_path / "out.mp4"
    _assert_clean_failure(_cli("correct", str(src), "-o", str(mp4), "--hfov", "90",
                                   "--codec", "ffv1"), mp4, 2, "cannot hold FFV1")
    alpha = tmp_path / "alpha.mkv"
    make_clip(alpha, "yuva420p", pts=[0])
    with pytest.raises(InvalidArgumentError, match="alpha"):
        correct_video(alpha, tmp_path / "o.mkv", _corr(), VideoOptions(codec="libx264"))
    assert not (tmp_path / "o.mkv").exists()
    with pytest.raises(InvalidArgumentError, match="on_corrupt"):
        VideoOptions(on_corrupt="ignore")


def test_decode_error_mid_stream_leaves_nothing(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    # A failure in the decode thread after some frames were written surfaces as
    # DecodeError in the caller; the temporary file is gone.
    src, dst = tmp_path / "in.mkv", tmp_path / "out.mkv"
    make_clip(src, "yuv420p", pts=list(range(0, 400, 40)))
    from zbvideo.io import decode as dec

    orig = dec.VideoSource.packets_and_frames

    def failing(self, *a, **k):
        for i, item in enumerate(orig(self, *a, **k)):
            if i == 6:
                raise DecodeError(f"{self.path}: frame 6: injected failure")
            yield item

    monkeypatch.setattr(dec.VideoSource, "packets_and_frames", failing)
    with pytest.raises(DecodeError, match="injected"):
        correct_video(src, dst, _corr(0.0), VideoOptions(quiet=True, queue_size=1))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mkv"]


def test_keyboard_interrupt_leaves_nothing(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    src, dst = tmp_path / "in.mkv", tmp_path / "out.mkv"
    make_clip(src, "yuv420p", pts=list(range(0, 400, 40)))
    from zbvideo.io import frames

    calls = {"n": 0}
    orig = frames.FrameWarper.warp

    def interrupted(self, f):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return orig(self, f)

    monkeypatch.setattr(frames.FrameWarper, "warp", interrupted)
    with pytest.raises(KeyboardInterrupt):
        correct_video(src, dst, _corr(0.0), VideoOptions(quiet=True))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mkv"]


@pytest.mark.skipif(shutil.which("ffprobe") is None, reason="ffprobe is not installed")
def test_chroma_location_tag_is_kept(tmp_path: Path) -> None:
    src, dst = tmp_path / "in.mkv", tmp_path / "out.mkv"
    make_clip(src, "yuv420p", "libx264", pts=[0, 40],
              options={"chroma_sample_location": "topleft"})
    s = correct_video(src, dst, _corr(0.0), VideoOptions(quiet=True))
    assert s["chroma_location"] == "topleft" and s["chroma_location_known"]
    out = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=chroma_location",
                          "-of", "json", str(dst)], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout)["streams"][0]["chroma_location"] == "topleft"


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="the ffmpeg CLI is not installed")
def test_subtitles_timecode_metadata_and_a_stream_the_container_cannot_carry(
        tmp_path: Path) -> None:
    srt = tmp_path / "s.srt"
    srt.write_text("1\n00:00:00,000 --> 00:00:00,300\nhello\n")
    mkv, mov = tmp_path / "in.mkv", tmp_path / "in.mov"
    lavfi = ["-f", "lavfi", "-i", "testsrc2=size=64x48:rate=25"]
    subprocess.run(["ffmpeg", "-v", "error", *lavfi, "-f", "lavfi", "-i",
                    "sine=frequency=440:sample_rate=48000", "-i", str(srt), "-t", "0.4",
                    "-map", "0", "-map", "1", "-map", "2", "-c:v", "libx264", "-c:a", "aac",
                    "-c:s", "srt", "-metadata", "title=My clip", "-metadata:s:a",
                    "language=fra", str(mkv)], check=True)
    subprocess.run(["ffmpeg", "-v", "error", *lavfi, "-t", "0.4", "-c:v", "libx264",
                    "-timecode", "01:00:00:00", str(mov)], check=True)
    # Matroska → Matroska: everything copied, subtitle packets bit-identical.
    out = tmp_path / "out.mkv"
    s = correct_video(mkv, out, _corr(0.0), VideoOptions(quiet=True))
    assert [x["action"] for x in s["streams"]] == ["encoded", "copied", "copied"]
    assert _packets(out, "subtitle") == _packets(mkv, "subtitle")
    with av.open(str(out)) as c:
        assert c.metadata.get("title") == "My clip"
        assert c.streams.audio[0].metadata.get("language") == "fra"
    # → MP4: no SubRip in MP4; a warning names the stream, the rest is written.
    mp4 = tmp_path / "out.mp4"
    r = _cli("correct", str(mkv), "-o", str(mp4), "--hfov", "100", "--json")
    assert r.returncode == 0, r.stderr
    assert "stream #2 (subtitle" in r.stderr and "not copied" in r.stderr
    assert [x["action"] for x in json.loads(r.stdout)["streams"]] == ["encoded", "copied",
                                                                      "dropped"]
    # QuickTime timecode track: MOV → MOV copies the track (and the video keeps its tag).
    out_mov = tmp_path / "out.mov"
    s = correct_video(mov, out_mov, _corr(0.0), VideoOptions(quiet=True))
    assert s["streams"][1]["action"] == "copied" and s["streams"][1]["tag"] == "tmcd"
    with av.open(str(out_mov)) as c:
        assert c.streams.video[0].metadata.get("timecode") == "01:00:00:00"
        assert [st.type for st in c.streams] == ["video", "data"]
        assert c.streams.data[0].metadata.get("timecode") == "01:00:00:00"


def test_anamorphic_pixel_aspect_is_used_and_kept(tmp_path: Path) -> None:
    src, dst = tmp_path / "in.mkv", tmp_path / "out.mkv"

    def setup(s) -> None:
        s.codec_context.sample_aspect_ratio = Fraction(4, 3)

    make_clip(src, "yuv420p", "libx264", pts=[0, 40], setup=setup)
    # libx264 writes it in the VUI, so the stream reports it.
    mp4 = tmp_path / "out.mp4"
    s = correct_video(src, mp4, _corr(0.0), VideoOptions(codec="libx264", quiet=True))
    assert s["pixel_aspect"] == "4/3"
    with av.open(str(mp4)) as c:
        assert c.streams.video[0].sample_aspect_ratio == Fraction(4, 3)
    # FFV1 keeps it per frame (PyAV cannot read frame SAR: ask ffprobe).
    s = correct_video(src, dst, _corr(0.0), VideoOptions(codec="ffv1", quiet=True))
    assert s["codec"] == "ffv1" and [f[0] for f in decoded(dst)] == [0, 40]
    if shutil.which("ffprobe"):
        r = subprocess.run(["ffprobe", "-v", "error", "-show_entries",
                            "frame=sample_aspect_ratio", "-of", "csv=p=0", str(dst)],
                           capture_output=True, text=True, check=True)
        assert [v.strip(",") for v in r.stdout.split()] == ["4:3", "4:3"]


def test_full_disk_is_a_clear_error_and_leaves_nothing(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from zbvideo.io import encode

    src, dst = tmp_path / "in.mkv", tmp_path / "out.mkv"
    make_clip(src, "yuv420p", pts=list(range(0, 320, 40)))
    orig = encode._try_open

    class FullDisk:
        """Output container proxy whose writes fail with ENOSPC after a few packets."""

        def __init__(self, out):
            self._out, self._n = out, 0

        def mux(self, packets):
            self._n += 1
            if self._n > 3:
                raise OSError(errno.ENOSPC, "No space left on device")
            return self._out.mux(packets)

        def __getattr__(self, name):
            return getattr(self._out, name)

    def opening(*a, **k):
        out = orig(*a, **k)
        out.container = FullDisk(out.container)
        return out

    monkeypatch.setattr(encode, "_try_open", opening)
    from zbvideo.errors import EncodeError

    with pytest.raises(EncodeError, match="no space left"):
        correct_video(src, dst, _corr(0.0), VideoOptions(quiet=True))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mkv"]


def test_progress_bar_only_on_a_terminal() -> None:
    import io

    from zbvideo.progress import Progress

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    with Progress(10, stream=tty) as p:
        p.update(4)
    assert "/10 [" in tty.getvalue() and "frame/s" in tty.getvalue()  # a tqdm bar was drawn
    quiet = Tty()
    with Progress(10, quiet=True, stream=quiet) as p:
        p.update(4)
    assert quiet.getvalue() == "" and p.count == 4
    pipe = io.StringIO()
    with Progress(10, stream=pipe) as p:
        p.update(4)
    assert pipe.getvalue() == ""


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="the ffmpeg CLI is not installed")
def test_elementary_stream_without_timestamps_gets_them_from_the_rate(tmp_path: Path) -> None:
    raw, dst = tmp_path / "raw.h264", tmp_path / "out.mkv"
    subprocess.run(["ffmpeg", "-v", "error", "-f", "lavfi", "-i",
                    "testsrc2=size=64x48:rate=25", "-frames:v", "5", "-c:v", "libx264",
                    str(raw)], check=True)
    s = correct_video(raw, dst, _corr(0.0), VideoOptions(codec="ffv1", quiet=True))
    assert s["frames"] == 5 and s["pts_synthesized"] == 5
    with av.open(str(dst)) as c:
        times = [f.time for f in c.decode(video=0)]
    assert times == pytest.approx([0.0, 0.04, 0.08, 0.12, 0.16])  # 1/25 s apart


def test_ten_bit_stays_ten_bit_unless_asked(tmp_path: Path) -> None:
    src = tmp_path / "in10.mkv"
    make_clip(src, "yuv420p10le", "libx264", pts=[0, 40], size=(64, 48))
    s = correct_video(src, tmp_path / "a.mkv", _corr(0.0), VideoOptions(quiet=True))
    assert (s["codec"], s["pix_fmt"]) == ("libx264", "yuv420p10le")
    assert not any("bit depth" in w for w in s["warnings"])
    assert {f[1] for f in decoded(tmp_path / "a.mkv")} == {"yuv420p10le"}
    # Asked for 8 bits: done, and the loss is named.
    s = correct_video(src, tmp_path / "b.mkv", _corr(0.0),
                      VideoOptions(pix_fmt="yuv420p", quiet=True))
    assert s["pix_fmt"] == "yuv420p" and any("bit depth 10 → 8" in w for w in s["warnings"])
    assert {f[1] for f in decoded(tmp_path / "b.mkv")} == {"yuv420p"}
    with pytest.raises(InvalidArgumentError, match="does not take it"):
        correct_video(src, tmp_path / "c.mkv", _corr(0.0),
                      VideoOptions(codec="libsvtav1", pix_fmt="yuv444p", quiet=True))
    assert not (tmp_path / "c.mkv").exists()
