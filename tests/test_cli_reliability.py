"""Issue 12, command-line part: sizes, flag ranges, encoder settings, stdout, lens files.

Every refusal runs the installed command (``python -m zbvideo``) and must end with
exactly one line on stderr naming what is wrong and what to do, the documented exit
status (2: invalid arguments or files found before work; 1: failures found while
processing), no traceback, nothing under the output name, no temporary file left and
the input untouched.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import subprocess
from pathlib import Path

import av
import pytest
from conftest import ZBVIDEO
from media import make_clip, make_truncated

from zbvideo.errors import InvalidArgumentError
from zbvideo.io.encode import check_encoder
from zbvideo.io.frames import frame_format
from zbvideo.limits import REMAP_MAX_SIDE, check_job_size, job_bytes


def _run(*args: object, cwd: Path, preexec_fn=None, **kw) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*ZBVIDEO, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=120, check=False, preexec_fn=preexec_fn, **kw)


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    """A 64x48 H.264 clip of 6 frames in its own directory."""
    return make_clip(tmp_path / "in.mp4", n_frames=6).path


def _refused(r: subprocess.CompletedProcess[str], src: Path, *needles: str,
             status: int = 2) -> None:
    """One line, the status, no traceback, only the input in its directory, input untouched."""
    assert r.returncode == status, (r.returncode, r.stderr)
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("zbvideo: error: "), r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in r.stderr, r.stderr
    left = sorted(p.name for p in src.parent.iterdir() if p.name != src.name
                  and not p.name.startswith("keep."))
    assert left == [], left  # no output, no temporary file


def _correct(src: Path, *extra: object, out: str = "out.mp4",
             preexec_fn=None) -> subprocess.CompletedProcess[str]:
    before = _digest(src)
    r = _run("correct", src.name, "-o", out, "--quiet", *extra, cwd=src.parent,
             preexec_fn=preexec_fn)
    assert _digest(src) == before
    return r


# -- #8, #9: sizes OpenCV cannot remap, memory that is not there --------------------------------
@pytest.mark.parametrize(("flags", "words"), [
    (["--size", "40000x100"], ["40000x100", str(REMAP_MAX_SIDE), "--size"]),
    (["--size", "100000x100000"], ["100000x100000", str(REMAP_MAX_SIDE)]),
    (["--crop", "0,0,1e9,1e9"], ["1000000000x1000000000", "--crop"]),
])
def test_output_beyond_the_remap_limit_is_refused_up_front(clip: Path, flags: list[str],
                                                           words: list[str]) -> None:
    r = _correct(clip, "--hfov", "100", *flags)
    _refused(r, clip, *words)


def _y4m(path: Path, width: int, height: int, frame_bytes: int) -> Path:
    path.write_bytes(f"YUV4MPEG2 W{width} H{height} F25:1 Ip A1:1 C420jpeg\nFRAME\n".encode()
                     + bytes(frame_bytes))
    return path


def test_input_beyond_the_remap_limit_is_refused(tmp_path: Path) -> None:
    """A picture 40000 px wide: refused with the size and the limit (the remap is not tiled)."""
    src = _y4m(tmp_path / "wide.y4m", 40000, 16, 40000 * 16 * 3 // 2)
    r = _correct(src, "--hfov", "100", out="out.mkv")
    _refused(r, src, "wide.y4m", "40000x16", str(REMAP_MAX_SIDE))


def _limit_memory() -> None:  # in the child: 3 GiB of address space
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def test_a_job_larger_than_the_memory_is_refused_before_any_grid(tmp_path: Path) -> None:
    """A y4m declaring 16000x16000: refused at once (it used to build grids for seconds)."""
    src = _y4m(tmp_path / "big.y4m", 16000, 16000, 1000)
    r = _correct(src, "--hfov", "100", out="out.mkv", preexec_fn=_limit_memory)
    _refused(r, src, "big.y4m", "16000x16000", "memory", "--size")


def test_memory_estimate_and_check(monkeypatch: pytest.MonkeyPatch) -> None:
    assert job_bytes((100, 100), (200, 100), in_bytes_per_pixel=1.5, frames_held=2) == (
        200 * 100 * 32 + 2 * (100 * 100 * 1.5 + 200 * 100 * 1.5))
    monkeypatch.setattr("zbvideo.limits.available_memory", lambda: 10 << 20)
    check_job_size((320, 240), (320, 240))  # a few MB
    with pytest.raises(InvalidArgumentError, match="needs about"):
        check_job_size((4000, 3000), (4000, 3000))
    monkeypatch.setattr("zbvideo.limits.available_memory", lambda: None)  # unknown: no check
    check_job_size((4000, 3000), (4000, 3000))
    with pytest.raises(InvalidArgumentError, match="at most 32766"):
        check_job_size((32767, 10), (100, 100))


# -- #16, #30 and neighbours: flag ranges -----------------------------------------------------
@pytest.mark.parametrize(("flags", "words"), [
    (["--hfov", "100", "--zoom", "1e-300"], ["--zoom", "1e-300"]),
    (["--hfov", "100", "--zoom", "1e300"], ["--zoom"]),
    (["--hfov", "100", "--crop", "5000,5000,100,100"], ["--crop", "wholly outside", "64x48"]),
    (["--hfov", "100", "--crop=-500,0,100,48"], ["--crop", "wholly outside"]),
    (["--hfov", "100", "--principal", "5000,5000"], ["principal point", "outside"]),
    (["--hfov", "100", "--pixel-aspect", "1e300"], ["pixel aspect"]),
    (["--hfov", "100", "--pixel-aspect", "0"], ["pixel aspect"]),
    (["--hfov", "0"], ["field of view"]),
    (["--hfov", "180"], ["field of view"]),
    (["--focal-px", "-100"], ["focal length"]),
])
def test_out_of_range_flags_are_refused(clip: Path, flags: list[str], words: list[str]) -> None:
    _refused(_correct(clip, *flags), clip, *words)


def test_still_crop_outside_is_refused(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    src = tmp_path / "in.png"
    cv2.imwrite(str(src), np.full((48, 64, 3), 128, np.uint8))
    r = _correct(src, "--hfov", "100", "--crop", "100,100,10,10", out="out.png")
    _refused(r, src, "--crop", "wholly outside")


def test_a_crop_overlapping_the_picture_still_works(clip: Path) -> None:
    r = _correct(clip, "--hfov", "100", "--crop", "32,24,64,48", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["width"] == 64


# -- #21, #22: encoder settings checked before work ---------------------------------------------
@pytest.mark.parametrize(("flags", "words"), [
    (["--crf", "60"], ["--crf 60", "libx264", "0–51"]),
    (["--crf", "-1"], ["--crf -1", "0–51"]),
    (["--codec", "libx265", "--crf", "52"], ["libx265", "0–51"]),
    (["--codec", "ffv1", "--crf", "10"], ["--crf does not apply to ffv1"]),
    (["--encoder-preset", "bogus"], ["'bogus'", "libx264", "medium", "veryslow"]),
    (["--codec", "libsvtav1", "--encoder-preset", "medium"], ["libsvtav1", "13"]),
    (["--codec", "libvpx-vp9", "--encoder-preset", "fast"], ["deadline", "realtime"]),
    (["--codec", "ffv1", "--encoder-preset", "fast"], ["ffv1", "no presets"]),
    (["--size", "321x240"], ["width 321", "libx264", "yuv420p", "322x240", "yuv444p"]),
    (["--size", "320x241"], ["height 241", "320x242"]),
    (["--size", "20000x100"], ["libx264", "16384"]),
])
def test_encoder_settings_are_checked_up_front(clip: Path, flags: list[str],
                                               words: list[str]) -> None:
    out = "out.mkv" if "ffv1" in flags or "libvpx-vp9" in flags else "out.mp4"
    _refused(_correct(clip, "--hfov", "100", *flags, out=out), clip, *words)


def test_odd_sizes_pass_where_the_format_or_encoder_allows(clip: Path) -> None:
    r = _correct(clip, "--hfov", "100", "--size", "65x47", "--pix-fmt", "yuv444p")
    assert r.returncode == 0, r.stderr
    r = _correct(clip, "--hfov", "100", "--size", "65x47", "--codec", "ffv1", out="o.mkv")
    assert r.returncode == 0, r.stderr


def test_check_encoder_api() -> None:
    fmt = frame_format("yuv420p")
    enc = check_encoder("libsvtav1", fmt, (64, 48), crf=63)
    assert enc.crf == 63
    with pytest.raises(InvalidArgumentError, match="prores_ks"):
        check_encoder("prores_ks", frame_format("yuv422p10le"), (64, 48), crf=20)
    with pytest.raises(InvalidArgumentError, match="not a prores_ks profile"):
        check_encoder("prores_ks", frame_format("yuv422p10le"), (64, 48), preset="ultra")


# -- #20: --json with standard output closed ----------------------------------------------------
def test_json_with_stdout_closed_is_refused_before_work(clip: Path) -> None:
    before = _digest(clip)
    r = subprocess.run([*ZBVIDEO, "correct", clip.name, "-o", "out.mp4", "--hfov", "100",
                        "--json", "--quiet"], cwd=clip.parent, stdout=None,
                       stderr=subprocess.PIPE, text=True, timeout=120,
                       preexec_fn=lambda: os.close(1))
    r.stdout = ""
    _refused(r, clip, "--json", "standard output")
    assert _digest(clip) == before


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_json_to_a_full_device_keeps_the_output_and_says_so(clip: Path) -> None:
    with open("/dev/full", "w") as full:
        r = subprocess.run([*ZBVIDEO, "correct", clip.name, "-o", "out.mp4", "--hfov", "100",
                            "--json", "--quiet"], cwd=clip.parent, stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "Traceback" not in r.stderr and "outputs are complete" in r.stderr
    assert (clip.parent / "out.mp4").stat().st_size > 0


# -- #24, #33: damage at the end of a complete file; a truncated file ---------------------------
def _damage_last_packets(src: Path, dst: Path, k: int) -> Path:
    with av.open(str(src)) as inp:
        spans = [(p.pos, p.size) for p in inp.demux(inp.streams.video[0])
                 if p.size > 0 and p.pos is not None]
    data = bytearray(src.read_bytes())
    for pos, size in spans[-k:]:
        for j in range(pos + min(8, size // 2), pos + size):
            data[j] ^= 0xA5
    dst.write_bytes(bytes(data))
    return dst


@pytest.mark.parametrize("ext", [".mkv", ".mp4"])
def test_skip_on_a_complete_damaged_file_does_not_say_truncated(tmp_path: Path,
                                                                ext: str) -> None:
    """Frames the decoder returns nothing for are counted as skipped, not 'truncated'."""
    good = make_clip(tmp_path / f"good{ext}", n_frames=12, gop=4, pattern="noise").path
    bad = _damage_last_packets(good, tmp_path / f"bad{ext}", 2)
    r = _run("correct", bad.name, "-o", "out.mkv", "--codec", "ffv1", "--hfov", "100",
             "--quiet", "--json", "--on-corrupt", "skip", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["frames"] + s["frames_skipped"] == 12, s
    assert s["frames_skipped"] >= 1
    assert not any("truncated" in w for w in s["warnings"]), s["warnings"]
    assert "truncated" not in r.stderr


def test_a_truncated_input_exits_1_with_one_line(tmp_path: Path) -> None:
    """Damage found while decoding is a processing failure: status 1 (README: exit statuses)."""
    good = make_clip(tmp_path / "good.mkv", n_frames=12, gop=4, pattern="noise").path
    src = make_truncated(good, tmp_path / "cut.mkv", 0.6)
    good.rename(tmp_path / "keep.good.mkv")
    r = _correct(src, "--hfov", "100", out="out.mkv")
    _refused(r, src, "cut.mkv", "truncated", status=1)


def test_readme_states_the_exit_statuses() -> None:
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert "truncated" in readme and "exit status 1" in readme.lower()


# -- #18, #17: lens files through the config readers --------------------------------------------
HERO9 = (Path(__file__).parents[1] / "zbvideo" / "_presets" / "lenses"
         / "GoPro_HERO9_Black_Wide_16by9.json")


def _lens(tmp_path: Path, edit) -> Path:
    doc = json.loads(HERO9.read_text())
    edit(doc)
    p = tmp_path / "keep.lens.json"
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize(("edit", "words"), [
    (lambda d: d.update(compatible_settings=5), ["'compatible_settings'", "not a list"]),
    (lambda d: d["calib_dimension"].update(w=10**30), ["calib_dimension.w", "too large"]),
    (lambda d: d["calib_dimension"].update(w=1e30), ["calib_dimension.w", "at most"]),
])
def test_bad_lens_files_are_one_line(clip: Path, edit, words: list[str]) -> None:
    lens = _lens(clip.parent, edit)
    _refused(_correct(clip, "--lens", lens.name), clip, "keep.lens.json", *words)


def test_huge_json_integer_in_a_lens_file(clip: Path) -> None:
    lens = clip.parent / "keep.lens.json"
    lens.write_text(HERO9.read_text().replace('"w": 3840', '"w": ' + "9" * 5000, 1))
    _refused(_correct(clip, "--lens", lens.name), clip, "keep.lens.json",
             "'calib_dimension.w'", "too large")


def test_oversized_lens_file_is_refused_without_reading_it(clip: Path) -> None:
    lens = clip.parent / "keep.lens.json"
    with open(lens, "wb") as fh:
        fh.write(b"{")
        fh.truncate(64 << 20)  # sparse
    _refused(_correct(clip, "--lens", lens.name), clip, "keep.lens.json", "bytes")


def test_lens_file_with_a_bom_is_read(clip: Path) -> None:
    lens = clip.parent / "keep.lens.json"
    lens.write_bytes(b"\xef\xbb\xbf" + HERO9.read_bytes())
    r = _correct(clip, "--lens", lens.name, "--size", "64x36")
    assert r.returncode == 0, r.stderr


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_as_lens_file_is_refused(clip: Path) -> None:
    fifo = clip.parent / "keep.lens.json"
    os.mkfifo(fifo)
    _refused(_correct(clip, "--lens", fifo.name), clip, "keep.lens.json", "regular file")
