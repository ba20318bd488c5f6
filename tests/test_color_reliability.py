"""Colour reliability (issue 12, "Colour" cases 34-38 and their neighbours).

Each case: the documented exit status, one stderr line naming the file or key and what
to do, no traceback, nothing under the output name, the input untouched.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import av
import numpy as np
import pytest
from conftest import ZBVIDEO
from media import make_clip  # tests/media.py

from zbvideo.color.convert import planes_to_rgb
from zbvideo.color.processors import SignalCompander, apply_rgb, color_context
from zbvideo.color.resample import LinearFrameWarper
from zbvideo.color.tags import ColorTags
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.io.frames import default_chroma_location, frame_format, plane_view
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp

PQ = ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")
PQ_AV = {"color_primaries": 9, "color_trc": 16, "colorspace": 9, "color_range": 1}


def _run(*args: str | os.PathLike[str], cwd: Path | None = None,
         env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    full = {**os.environ, **(env or {})}
    return subprocess.run([*ZBVIDEO, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=120, check=False, env=full)


def _one_line(r: subprocess.CompletedProcess[str], code: int, *parts: str) -> str:
    """The single stderr line of a refused run, checked for the exit status and ``parts``."""
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for p in parts:
        assert p in lines[0], lines[0]
    assert all(c.isprintable() for c in lines[0]), repr(lines[0])
    return lines[0]


# ---------------------------------------------------------------- #34 PQ out-of-gamut signals


def _code_grid(bits: int, full_range: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Y', Cb, Cr codes over the whole code range (nominal extremes included), as a grid."""
    top = (1 << bits) - 1
    s = 1 << (bits - 8)
    if full_range:
        ys = np.unique(np.r_[np.linspace(0, top, 14).round(), top]).astype(np.int64)
        cs = np.unique(np.r_[np.linspace(0, top, 25).round(), 128 * s]).astype(np.int64)
    else:
        ys = np.unique(np.r_[np.linspace(0, top, 14).round(), 16 * s, 235 * s]).astype(np.int64)
        cs = np.unique(np.r_[np.linspace(0, top, 25).round(), 16 * s, 128 * s,
                             240 * s]).astype(np.int64)
    y, cb, cr = np.meshgrid(ys, cs, cs, indexing="ij")
    return y.ravel(), cb.ravel(), cr.ravel()


def _grid_frame(pix_fmt: str, tags: ColorTags, width: int = 128) -> av.VideoFrame:
    """A 4:4:4 frame holding every combination of :func:`_code_grid` (padded with the first)."""
    fmt = frame_format(pix_fmt)
    codes = _code_grid(fmt.bits, tags.range == "pc")
    n = codes[0].size
    h = -(-n // width)
    f = av.VideoFrame(width, h, pix_fmt)
    tags.apply_to(f)
    for p, c in zip(fmt.planes, codes, strict=True):
        full = np.full(width * h, c[0], dtype=p.dtype)
        full[:n] = c
        plane_view(f, p, width, h)[...] = full.reshape(h, width)
    return f


def _identity_warper(fmt_name: str, w: int, h: int, tags: ColorTags,
                     colorspace: str | None = None) -> LinearFrameWarper:
    """A linear-light warper with λ = 1 and corner framing: a map that moves nothing, run
    through the warper's conversions (its maps are remapped, not detected as identity)."""
    fmt = frame_format(fmt_name)
    tf = ViewTransform(Camera.from_hfov(w, h, 90.0), LambdaField.constant(1.0), Framing.CORNERS)
    warper = LinearFrameWarper(fmt, (w, h), (tf.width, tf.height), Interp.LINEAR,
                               default_chroma_location(fmt), tags=tags, colorspace=colorspace)
    warper.set_grids({k: build_grid(tf, lay) for k, lay in warper.layouts.items()})
    return warper


def _max_moves(a: av.VideoFrame, b: av.VideoFrame) -> list[int]:
    fmt = frame_format(a.format.name)
    return [int(np.abs(plane_view(a, p, a.width, a.height).astype(np.int64)
                       - plane_view(b, p, b.width, b.height).astype(np.int64)).max())
            for p in fmt.planes]


@pytest.mark.parametrize(("pix_fmt", "rng", "colorspace"), [
    ("yuv444p10le", "tv", None),
    ("yuv444p12le", "tv", None),
    ("yuv444p16le", "tv", None),
    ("yuv444p10le", "pc", None),
    ("yuv444p10le", "tv", "Rec.2100-PQ - Display"),  # named: resampled in CIE XYZ
])
def test_pq_identity_round_trips_every_code_value(pix_fmt: str, rng: str,
                                                  colorspace: str | None) -> None:
    tags = ColorTags("bt2020", "smpte2084", "bt2020nc", rng)
    f = _grid_frame(pix_fmt, tags)
    fmt = frame_format(pix_fmt)
    warper = _identity_warper(pix_fmt, f.width, f.height, tags, colorspace)
    rgb = planes_to_rgb([plane_view(f, p, f.width, f.height) for p in fmt.planes], warper.spec)
    assert rgb.max() > 1.9 and rgb.min() < -0.9  # far past OCIO's PQ range (±1.547)
    assert warper.compander is not None
    out = warper.warp(f)
    assert max(_max_moves(f, out)) <= 1


def test_pq_round_trip_failed_without_the_compander() -> None:
    # The same frame through the same linear path, compander taken out: OCIO's half-float
    # PQ range saturates (65504) and codes come back far off (the defect of case 34).
    f = _grid_frame("yuv444p10le", PQ)
    warper = _identity_warper("yuv444p10le", f.width, f.height, PQ)
    warper.compander = None
    assert max(_max_moves(f, warper.warp(f))) > 30


def test_pq_420_identity_round_trips_legal_codes() -> None:
    # Random legal 10-bit codes (Y' 64..940, Cb/Cr 64..960, extremes included) in 4:2:0.
    w, h = 64, 48
    rng = np.random.default_rng(34)
    f = av.VideoFrame(w, h, "yuv420p10le")
    PQ.apply_to(f)
    fmt = frame_format("yuv420p10le")
    for p in fmt.planes:
        view = plane_view(f, p, w, h)
        lo, hi = (64, 940) if p.kind == "luma" else (64, 960)
        vals = rng.choice(np.array([lo, hi]), view.shape) if p.index else rng.integers(
            lo, hi + 1, view.shape)
        vals.ravel()[::3] = rng.integers(lo, hi + 1, vals.size)[::3]
        view[...] = vals
    out = _identity_warper("yuv420p10le", w, h, PQ).warp(f)
    assert max(_max_moves(f, out)) <= 1


def test_compander_keeps_nominal_signals_and_inverts() -> None:
    ctx = color_context()
    src = ctx.source_for(PQ)
    comp = ctx.compander(src, ctx.working_for(src, "bt2020"))
    assert comp is not None and comp.knees == (-1.0, 1.0)
    x = np.linspace(-SignalCompander.SPAN, SignalCompander.SPAN, 9001,
                    dtype=np.float32)[:, None].repeat(3, 1).copy()
    y = x.copy()
    comp.compress(y)
    nominal = np.abs(x) <= 1.0
    assert np.array_equal(y[nominal], x[nominal])  # nominal signals untouched, bit for bit
    assert np.all(np.diff(y[:, 0]) > 0)  # increasing
    assert np.abs(y).max() < 1.547  # inside OCIO's PQ LUT range
    comp.expand(y)
    assert np.abs(y - x).max() < 1e-5
    for exact in (False, True):  # through OCIO and back: well under a 16-bit code (1.8e-5)
        work = ctx.working_for(src, "bt2020")
        comp = ctx.compander(src, work, exact)
        assert comp is not None
        y = x.copy()
        comp.compress(y)
        apply_rgb(ctx.processor(src, work, exact), y)
        apply_rgb(ctx.processor(work, src, exact), y)
        comp.expand(y)
        assert np.abs(y - x).max() < 1e-5


@pytest.mark.parametrize("tags", [
    ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv"),
    ColorTags("bt709", "bt709", "bt709", "tv"),
    ColorTags("bt709", "iec61966-2-1", "bt709", "pc"),
], ids=["hlg", "bt709", "srgb"])
def test_curves_that_round_trip_get_no_compander(tags: ColorTags) -> None:
    ctx = color_context()
    src = ctx.source_for(tags)
    assert ctx.compander(src, ctx.working_for(src, tags.primaries)) is None


def _write_ffv1(path: Path, frame: av.VideoFrame, tags: dict[str, int]) -> None:
    with av.open(str(path), "w", format="matroska") as c:
        s = c.add_stream("ffv1", rate=25)
        s.width, s.height, s.pix_fmt = frame.width, frame.height, frame.format.name
        for k, v in tags.items():
            setattr(s.codec_context, k, v)
        for i in range(2):
            frame.pts = i
            for pk in s.encode(frame):
                c.mux(pk)
        for pk in s.encode():
            c.mux(pk)


def test_cli_linear_identity_keeps_out_of_gamut_pq_codes(tmp_path: Path) -> None:
    f = _grid_frame("yuv444p10le", PQ)
    src, out = tmp_path / "in.mkv", tmp_path / "out.mkv"
    _write_ffv1(src, f, PQ_AV)
    r = _run("correct", src, "-o", out, "--hfov", "90", "--lambda", "1", "--framing",
             "corners", "--resample-in", "linear", "--codec", "ffv1", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    color = json.loads(r.stdout)["color"]
    assert color["resample_in"] == "linear"
    assert color["source_colorspace"] == "Rec.2100-PQ - Display"
    with av.open(str(src)) as a, av.open(str(out)) as b:
        n = 0
        for fa, fb in zip(a.decode(video=0), b.decode(video=0), strict=True):
            assert max(_max_moves(fa, fb)) <= 1
            n += 1
    assert n == 2


# ---------------------------------------------------------------- config files and $OCIO


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("src") / "in.mkv"
    make_clip(p, codec="ffv1", pix_fmt="yuv420p", size=(32, 24), n_frames=2)
    return p


@pytest.fixture(scope="module")
def still(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import cv2

    p = tmp_path_factory.mktemp("still") / "in.png"
    cv2.imwrite(str(p), np.full((24, 32, 3), 128, np.uint8))
    return p


def _garbage(d: Path) -> Path:
    """A binary file whose bytes make OCIO's parser quote a non-UTF-8 byte (0x89)."""
    p = d / "binary.ocio"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"ocio_profile_version: 2\nroles:\n  x: \"\\\x89\"\n")
    return p


def _valid_config(d: Path) -> Path:
    """The built-in studio config written out as a file."""
    p = d / "studio.ocio"
    p.write_text(color_context().config.serialize())
    return p


@pytest.mark.parametrize("kind", ["video", "still"])
def test_missing_ocio_env_is_refused_in_signal_mode(clip: Path, still: Path, tmp_path: Path,
                                                    kind: str) -> None:
    src = clip if kind == "video" else still
    before = src.read_bytes()
    out = tmp_path / ("out.mkv" if kind == "video" else "out.png")
    missing = tmp_path / "nope.ocio"
    r = _run("correct", src, "-o", out, "--hfov", "90", env={"OCIO": str(missing)})
    _one_line(r, 2, str(missing), "$OCIO", "no such OCIO config file", "unset it")
    assert list(tmp_path.iterdir()) == []  # nothing under the output name, no temp file
    assert src.read_bytes() == before


def test_valid_ocio_env_in_signal_mode_still_works(clip: Path, tmp_path: Path) -> None:
    cfg = _valid_config(tmp_path)
    out = tmp_path / "out.mkv"
    r = _run("correct", clip, "-o", out, "--hfov", "90", "--quiet", env={"OCIO": str(cfg)})
    assert r.returncode == 0, r.stderr
    assert out.is_file()


@pytest.mark.parametrize("via", ["flag", "env"])
def test_binary_config_is_one_clear_line(clip: Path, tmp_path: Path, via: str) -> None:
    cfg = _garbage(tmp_path)
    out = tmp_path / "out.mkv"
    args: list[str | os.PathLike[str]] = ["correct", clip, "-o", out, "--hfov", "90",
                                          "--resample-in", "linear"]
    if via == "flag":
        r = _run(*args, "--ocio-config", cfg)
    else:
        r = _run(*args, env={"OCIO": str(cfg)})
    line = _one_line(r, 2, str(cfg), "not an OCIO config",
                     "--ocio-config" if via == "flag" else "$OCIO")
    assert "utf-8" not in line and "codec can't decode" not in line
    assert not out.exists()


def test_unprintable_parser_message_stays_one_printable_line(clip: Path, tmp_path: Path) -> None:
    # Valid UTF-8 text (so not refused as binary) with a control character in a bad
    # escape: OCIO's message quotes it; the line shows it escaped.
    cfg = tmp_path / "ctl.ocio"
    cfg.write_bytes(b"ocio_profile_version: 2\nroles:\n  x: \"\\\x01\"\n")
    r = _run("correct", clip, "-o", tmp_path / "o.mkv", "--hfov", "90", "--ocio-config", cfg)
    _one_line(r, 2, str(cfg), "not a usable OCIO config")


@pytest.mark.parametrize(("flag", "what"), [("--ocio-config", "OCIO config file"),
                                            ("--ocio-colorspace", "colour-space name")])
def test_empty_colour_flag_is_refused(clip: Path, tmp_path: Path, flag: str, what: str) -> None:
    out = tmp_path / "o.mkv"
    r = _run("correct", clip, "-o", out, "--hfov", "90", f"{flag}=")
    _one_line(r, 2, flag, "is empty", what)
    assert not out.exists()


def test_unknown_colorspace_lists_close_names(clip: Path, tmp_path: Path) -> None:
    r = _run("correct", clip, "-o", tmp_path / "o.mkv", "--hfov", "90", "--ocio-colorspace",
             "Linear Rec709")
    _one_line(r, 2, "colour space 'Linear Rec709'", "close names", "'Linear Rec.709 (sRGB)'")


# ---------------------------------------------------------------- #36 batch, at plan time


def _batch_dir(tmp_path: Path, clip: Path, job2: str) -> Path:
    (tmp_path / "in.mkv").write_bytes(clip.read_bytes())
    jobs = tmp_path / "jobs.toml"
    jobs.write_text('output_dir = "out"\n[[job]]\ninput = "in.mkv"\nhfov = 90\n'
                    f'[[job]]\ninput = "in.mkv"\noutput = "b.mkv"\nhfov = 90\n{job2}\n')
    return jobs


def test_batch_unknown_colorspace_fails_at_plan_time(clip: Path, tmp_path: Path) -> None:
    jobs = _batch_dir(tmp_path, clip, 'ocio_colorspace = "Linear Rec709"')
    r = _run("batch", jobs, cwd=tmp_path)
    _one_line(r, 2, "jobs.toml: [[job]] #2", "'ocio_colorspace'", "'Linear Rec709'",
              "close names", "'Linear Rec.709 (sRGB)'")
    assert not (tmp_path / "out").exists()  # planning failed: no input was processed


@pytest.mark.parametrize("config", ["binary", "missing-env"])
def test_batch_bad_config_fails_at_plan_time(clip: Path, tmp_path: Path, config: str) -> None:
    if config == "binary":
        cfg = _garbage(tmp_path)
        jobs = _batch_dir(tmp_path, clip, f'ocio_config = "{cfg.name}"')
        r = _run("batch", jobs, cwd=tmp_path)
        _one_line(r, 2, "jobs.toml: [[job]] #2", str(cfg), "not an OCIO config", "ocio_config")
    else:
        jobs = _batch_dir(tmp_path, clip, "")
        r = _run("batch", jobs, cwd=tmp_path, env={"OCIO": str(tmp_path / "nope.ocio")})
        _one_line(r, 2, "jobs.toml: [[job]] #1", "nope.ocio", "$OCIO", "no such OCIO config")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- #38 ProRes tags in colr only


def _prores_colr_only(path: Path, tags: dict[str, int]) -> Path:
    """A ProRes MOV whose ``colr`` atom carries ``tags`` while every frame header says
    unspecified (2) for primaries, transfer and matrix."""
    w, h = 64, 48
    with av.open(str(path), "w", format="mov") as c:
        s = c.add_stream("prores_ks", rate=25)
        s.width, s.height, s.pix_fmt = w, h, "yuv422p10le"
        for k, v in tags.items():
            setattr(s.codec_context, k, v)
        for i in range(3):
            f = av.VideoFrame(w, h, "yuv422p10le")
            for j, p in enumerate(frame_format("yuv422p10le").planes):
                plane_view(f, p, w, h)[...] = 300 + 100 * j + 10 * i
            f.pts = i
            for pk in s.encode(f):
                c.mux(pk)
        for pk in s.encode():
            c.mux(pk)
    data = bytearray(path.read_bytes())
    at = data.find(b"icpf")
    n = 0
    while at >= 0:  # frame header: primaries, transfer, matrix 18-20 bytes after 'icpf'
        data[at + 18:at + 21] = b"\x02\x02\x02"
        n += 1
        at = data.find(b"icpf", at + 4)
    assert n == 3 and data.count(b"colr") == 1
    path.write_bytes(bytes(data))
    return path


def _tags_of(path: Path) -> tuple[dict[str, int], dict[str, int]]:
    """(the stream's codec-parameter tags, the first decoded frame's)."""
    keys = ("color_primaries", "color_trc", "colorspace", "color_range")
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        stream = {k: int(getattr(s.codec_context, k)) for k in keys}
        f = next(c.decode(s))
        return stream, {k: int(getattr(f, k)) for k in keys}


@pytest.mark.parametrize("mode", ["signal", "linear"])
def test_prores_tags_only_in_colr_are_kept(tmp_path: Path, mode: str) -> None:
    src = _prores_colr_only(tmp_path / "in.mov", PQ_AV)
    stream_in, frame_in = _tags_of(src)
    assert stream_in == PQ_AV  # colr says BT.2020 / PQ / BT.2020nc ...
    assert (frame_in["color_primaries"], frame_in["color_trc"], frame_in["colorspace"]) == (
        2, 2, 2)  # ... the frame headers say nothing
    out = tmp_path / "out.mov"
    r = _run("correct", src, "-o", out, "--hfov", "90", "--lambda", "0.5",
             "--resample-in", mode, "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert not [w for w in summary["warnings"] if "colour tags unspecified" in w]
    if mode == "linear":
        assert summary["color"]["source_colorspace"] == "Rec.2100-PQ - Display"
        assert summary["color"]["hdr"] is True
    stream_out, frame_out = _tags_of(out)
    assert stream_out == frame_out == PQ_AV


def test_prores_preview_uses_colr_tags(tmp_path: Path) -> None:
    src = _prores_colr_only(tmp_path / "in.mov", PQ_AV)
    r = _run("preview", src, "-o", tmp_path / "p.png", "--hfov", "90", "--lambda", "0.5",
             "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["hdr"] is True


def test_named_colour_space_resampled_in_its_own_primaries() -> None:
    # A named PQ space was resampled in CIE XYZ, whose float32 matrix cancels on
    # out-of-gamut signals (14 codes); OCIO reduces PQ → its own display-linear space to
    # curves, so that space is used, as for tagged streams. HLG's OOTF mixes channels: XYZ.
    ctx = color_context()
    assert ctx.working_for(ctx.colorspace("Rec.2100-PQ - Display")) == (
        "zbvideo: Linear bt2020 - Display-referred")
    assert ctx.working_for(ctx.colorspace("Camera Rec.709")) == "Linear Rec.709 (sRGB)"
    assert ctx.working_for(ctx.colorspace("Rec.2100-HLG - Display")) == (
        "CIE XYZ-D65 - Display-referred")
