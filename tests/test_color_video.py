"""Colour management end to end: HDR through both resample modes, linear light, bad configs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pytest
from media import HDR10_MASTER_DISPLAY, HDR10_MAX_CLL, make_clip, make_hdr10_clip  # tests/media.py

from zbvideo.color.convert import rgb_to_planes
from zbvideo.color.resample import LinearFrameWarper, yuv_spec
from zbvideo.color.tags import ColorTags
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.io.frames import FrameWarper, default_chroma_location, frame_format, plane_view
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp, Warper

# FFmpeg enum values: primaries 9 = bt2020, trc 16 = smpte2084 (PQ), 18 = arib-std-b67 (HLG),
# colorspace 9 = bt2020nc, range 1 = tv.
HLG_TAGS = {"color_primaries": 9, "color_trc": 18, "colorspace": 9, "color_range": 1}
PQ_TAGS = {"color_primaries": 9, "color_trc": 16, "colorspace": 9, "color_range": 1}


def _with_grids(warper: Warper, tf: ViewTransform) -> Warper:
    """The warper, given the static grids of ``tf`` (a constant λ's)."""
    warper.set_grids({key: build_grid(tf, lay) for key, lay in warper.layouts.items()})
    return warper


def _sizes(tf: ViewTransform) -> tuple[tuple[int, int], tuple[int, int]]:
    return (tf.camera.width, tf.camera.height), (tf.width, tf.height)


def _zbvideo(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def _make_hlg(path: Path) -> Path:
    x265 = ":".join(["log-level=error", "pools=1", "frame-threads=1", "repeat-headers=1",
                     f"master-display={HDR10_MASTER_DISPLAY}", f"max-cll={HDR10_MAX_CLL}",
                     "colorprim=bt2020", "transfer=arib-std-b67", "colormatrix=bt2020nc",
                     "range=limited", "keyint=3", "min-keyint=3"])
    make_clip(path, codec="libx265", pix_fmt="yuv420p10le", size=(96, 54), n_frames=3,
              pattern="color_edges", codec_options={"x265-params": x265, "crf": "18"},
              color=HLG_TAGS, matrix="bt2020")
    return path


@pytest.fixture(scope="module")
def hdr_clips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("hdr")
    hdr10 = d / "hdr10.mkv"
    make_hdr10_clip(hdr10, size=(96, 54), n_frames=3, audio=False)
    return {"hdr10": hdr10, "hlg": _make_hlg(d / "hlg.mkv")}


def _first_frame(path: Path) -> tuple[av.VideoFrame, dict[str, int]]:
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        cc = s.codec_context
        tags = {"color_primaries": int(cc.color_primaries), "color_trc": int(cc.color_trc),
                "colorspace": int(cc.colorspace), "color_range": int(cc.color_range)}
        return next(c.decode(s)), tags


def _side(frame: av.VideoFrame) -> dict[str, bytes]:
    out = {}
    for name in ("MASTERING_DISPLAY_METADATA", "CONTENT_LIGHT_LEVEL"):
        sd = frame.side_data.get(getattr(av.sidedata.sidedata.Type, name))
        if sd is not None:
            out[name] = bytes(sd)
    return out


@pytest.mark.parametrize("mode", ["signal", "linear"])
@pytest.mark.parametrize("kind", ["hdr10", "hlg"])
def test_hdr_keeps_format_tags_and_side_data(hdr_clips: dict[str, Path], tmp_path: Path,
                                             kind: str, mode: str) -> None:
    src = hdr_clips[kind]
    out = tmp_path / f"out_{kind}_{mode}.mkv"
    r = _zbvideo("correct", src, "-o", out, "--hfov", "100", "--lambda", "0.3",
                 "--resample-in", mode, "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["color"]["resample_in"] == mode
    if mode == "linear":
        want = "Rec.2100-PQ - Display" if kind == "hdr10" else "Rec.2100-HLG - Display"
        assert summary["color"]["source_colorspace"] == want
        assert summary["color"]["hdr"] is True
    f_in, tags_in = _first_frame(src)
    f_out, tags_out = _first_frame(out)
    assert f_out.format.name == f_in.format.name == "yuv420p10le"
    assert tags_out == tags_in == (PQ_TAGS if kind == "hdr10" else HLG_TAGS)
    assert (f_out.color_primaries, f_out.color_trc, f_out.colorspace) == (
        f_in.color_primaries, f_in.color_trc, f_in.colorspace)
    side_in, side_out = _side(f_in), _side(f_out)
    assert set(side_in) == {"MASTERING_DISPLAY_METADATA", "CONTENT_LIGHT_LEVEL"}
    assert side_out == side_in


@pytest.mark.parametrize("tags", [PQ_TAGS, HLG_TAGS], ids=["pq", "hlg"])
def test_linear_round_trip_without_geometry_moves_no_code_by_more_than_one(
        tmp_path: Path, tags: dict[str, int]) -> None:
    # Lossless 10-bit 4:2:0 in and out (FFV1), λ = 1 with corner framing: the identity map.
    src = tmp_path / "in.mkv"
    out = tmp_path / "out.mkv"
    make_clip(src, codec="ffv1", pix_fmt="yuv420p10le", size=(64, 48), n_frames=2,
              pattern="color_edges", color=tags, matrix="bt2020")
    r = _zbvideo("correct", src, "-o", out, "--hfov", "90", "--lambda", "1",
                 "--framing", "corners", "--resample-in", "linear", "--codec", "ffv1",
                 "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["color"]["resample_in"] == "linear"
    with av.open(str(src)) as a, av.open(str(out)) as b:
        n = 0
        for fa, fb in zip(a.decode(video=0), b.decode(video=0), strict=True):
            assert fb.format.name == "yuv420p10le"
            for i in range(3):
                spec = frame_format("yuv420p10le").planes[i]
                va = plane_view(fa, spec, fa.width, fa.height).astype(np.int64)
                vb = plane_view(fb, spec, fb.width, fb.height).astype(np.int64)
                assert np.abs(va - vb).max() <= 1, f"plane {i} of frame {n}"
            n += 1
        assert n == 2


# ------------------------------------------------------------ mean luminance in linear light


def _pq_eotf(e: np.ndarray) -> np.ndarray:
    """SMPTE ST 2084: signal → cd/m²."""
    m1, m2 = 2610 / 16384, 2523 / 4096 * 128
    c1, c2, c3 = 3424 / 4096, 2413 / 4096 * 32, 2392 / 4096 * 32
    p = np.power(np.clip(e, 0, 1), 1 / m2)
    return 10000 * np.power(np.maximum(p - c1, 0) / (c2 - c3 * p), 1 / m1)


def _bt709_inverse_oetf(v: np.ndarray) -> np.ndarray:
    v = np.clip(v, 0, 1)
    return np.where(v < 0.081, v / 4.5, ((v + 0.099) / 1.099) ** (1 / 0.45))


def _grating_frame(w: int, h: int, tags: ColorTags, dark: float, bright: float) -> av.VideoFrame:
    """Grey 1-px bright lines every 3 columns and rows on a dark ground, 10-bit limited."""
    f = av.VideoFrame(w, h, "yuv420p10le")
    tags.apply_to(f)
    fmt = frame_format("yuv420p10le")
    yy, xx = np.mgrid[0:h, 0:w]
    sig = np.where((xx % 3 == 0) | (yy % 3 == 0), bright, dark)
    plane_view(f, fmt.planes[0], w, h)[...] = np.rint(64 + 876 * sig).astype(np.uint16)
    for p in fmt.planes[1:]:
        plane_view(f, p, w, h)[...] = 512
    return f


def _mean_light(frame: av.VideoFrame, eotf: object) -> float:
    fmt = frame_format(frame.format.name)
    y = plane_view(frame, fmt.planes[0], frame.width, frame.height).astype(np.float64)
    chroma = [plane_view(frame, p, frame.width, frame.height) for p in fmt.planes[1:]]
    assert all(np.abs(c.astype(np.int64) - 512).max() <= 1 for c in chroma)  # still grey
    return float(np.mean(eotf((y - 64) / 876)))  # type: ignore[operator]


@pytest.mark.parametrize(("trc", "eotf", "dark", "bright"), [
    ("smpte2084", _pq_eotf, 0.10, 0.75),       # ≈ 0.3 and 1000 cd/m²
    ("bt709", _bt709_inverse_oetf, 0.05, 0.95),
])
def test_linear_light_keeps_mean_luminance_of_a_fine_pattern(
        trc: str, eotf: object, dark: float, bright: float) -> None:
    w, h = 192, 108
    tags = ColorTags("bt2020", trc, "bt2020nc", "tv")
    frame = _grating_frame(w, h, tags, dark, bright)
    # Downscale to half size with λ = 0 (stereographic): every output sample lands at a
    # different phase of the grating; bilinear interpolation.
    cam = Camera.from_hfov(w, h, 100.0)
    tf = ViewTransform(cam, LambdaField.constant(0.0), Framing.CORNERS, (w // 2, h // 2))
    fmt = frame_format("yuv420p10le")
    sig = _with_grids(FrameWarper(fmt, *_sizes(tf), Interp.LINEAR, "left"), tf).warp(frame)
    lin = _with_grids(LinearFrameWarper(fmt, *_sizes(tf), Interp.LINEAR, "left", tags=tags),
                      tf).warp(frame)
    m0 = _mean_light(frame, eotf)
    err_signal = abs(_mean_light(sig, eotf) - m0) / m0
    err_linear = abs(_mean_light(lin, eotf) - m0) / m0
    # Signal mode averages code values: a convex transfer darkens the bright lines.
    assert _mean_light(sig, eotf) < m0
    assert err_linear < err_signal
    assert err_linear < 0.5 * err_signal


# ------------------------------------------------------------------------------ bad input


@pytest.fixture(scope="module")
def sdr_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("sdr") / "sdr.mkv"
    make_clip(p, codec="ffv1", pix_fmt="yuv420p", size=(32, 24), n_frames=2)
    return p


@pytest.mark.parametrize(("flags", "message"), [
    (["--resample-in", "linear", "--ocio-config", "{tmp}/missing.ocio"],
     "missing.ocio: no such OCIO config file"),
    (["--ocio-config", "{tmp}/missing.ocio"], "missing.ocio: no such OCIO config file"),
    (["--resample-in", "linear", "--ocio-config", "{tmp}/broken.ocio"],
     "broken.ocio: not a usable OCIO config"),
    (["--resample-in", "linear", "--ocio-colorspace", "No Such Space"],
     "colour space 'No Such Space' is not in OCIO config"),
])
def test_bad_config_or_colorspace_exit_2_nothing_written(
        sdr_clip: Path, tmp_path: Path, flags: list[str], message: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "broken.ocio").write_text("ocio_profile_version: 2\nroles: {scene_linear: x\n")
    before = sdr_clip.read_bytes()
    out = tmp_path / "out.mkv"
    args = ["correct", str(sdr_clip), "-o", str(out), "--hfov", "90",
            *[f.format(tmp=tmp_path) for f in flags]]
    if "missing.ocio" in message and "linear" in flags:
        # The installed command, once: one line on stderr, exit 2.
        r = _zbvideo(*args)
        code, err = r.returncode, r.stderr
    else:
        from zbvideo.cli.main import main

        code, err = main(args), capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.ocio"]  # no temp file left
    assert sdr_clip.read_bytes() == before


def test_keyframes_in_linear_light(tmp_path: Path) -> None:
    # λ ramps 0 → 1 over frames 0..3 (25 fps): the first and last frames equal the static
    # linear-light corrections at λ = 0 and λ = 1.
    src = tmp_path / "in.mkv"
    make_clip(src, codec="ffv1", pix_fmt="yuv420p10le", size=(48, 32), n_frames=5,
              pattern="color_edges", color=PQ_TAGS, matrix="bt2020")
    kf = tmp_path / "ramp.toml"
    kf.write_text("[[key]]\ntime = 0.0\nlambda = 0.0\n[[key]]\ntime = 0.12\nlambda = 1.0\n")
    geo = ["--hfov", "110", "--codec", "ffv1", "--resample-in", "linear", "--quiet"]
    r = _zbvideo("correct", src, "-o", tmp_path / "k.mkv", "--keyframes", kf, *geo, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["color"]["resample_in"] == "linear"
    for lam in ("0", "1"):
        r = _zbvideo("correct", src, "-o", tmp_path / f"s{lam}.mkv", "--lambda", lam, *geo)
        assert r.returncode == 0, r.stderr

    def frames(p: Path) -> list[bytes]:
        with av.open(str(p)) as c:
            return [b"".join(bytes(pl) for pl in f.planes) for f in c.decode(video=0)]

    k, s0, s1 = frames(tmp_path / "k.mkv"), frames(tmp_path / "s0.mkv"), frames(tmp_path / "s1.mkv")
    assert len(k) == 5
    assert k[0] == s0[0] and k[-1] == s1[-1] and k[1] not in (s0[1], s1[1])


def test_unspecified_tags_are_assumed_and_said_once(sdr_clip: Path, tmp_path: Path) -> None:
    out = tmp_path / "o.mkv"
    r = _zbvideo("correct", sdr_clip, "-o", out, "--hfov", "90", "--resample-in", "linear",
                 "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    # 32x24 is SD: BT.601 (smpte170m) matrix and NTSC primaries, BT.709 OETF, limited range.
    said = [w for w in s["warnings"] if "colour tags unspecified" in w]
    assert len(said) == 1 and ("colorspace=smpte170m, color_primaries=smpte170m, "
                               "color_trc=bt709, color_range=tv") in said[0]
    assert r.stderr.count("colour tags unspecified") == 1
    assert s["color"]["source_colorspace"] == "Camera Rec.709"


def test_cubic_in_linear_light_has_no_dark_halos() -> None:
    # A 1000 cd/m² box (PQ 0.75) on a 10 cd/m² ground (PQ 0.30). Cubic interpolation of
    # linear light undershoots far below the ground next to the edge (≈ -7 % of 1000 cd/m²);
    # anti-ringing clamps each sample to its 2×2 source range, so nothing is darker than
    # the ground and nothing brighter than the box.
    w, h = 96, 64
    tags = ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")
    f = av.VideoFrame(w, h, "yuv420p10le")
    tags.apply_to(f)
    fmt = frame_format("yuv420p10le")
    yy, xx = np.mgrid[0:h, 0:w]
    sig = np.where((abs(xx - 48) < 17) & (abs(yy - 32) < 13), 0.75, 0.30)
    codes = np.rint(64 + 876 * sig).astype(np.uint16)
    plane_view(f, fmt.planes[0], w, h)[...] = codes
    for p in fmt.planes[1:]:
        plane_view(f, p, w, h)[...] = 512
    cam = Camera.from_hfov(w, h, 120.0)
    tf = ViewTransform(cam, LambdaField.constant(0.0), Framing.CORNERS, (67, 45))
    out = _with_grids(LinearFrameWarper(fmt, *_sizes(tf), Interp.CUBIC, "left", tags=tags),
                      tf).warp(f)
    y = plane_view(out, fmt.planes[0], 67, 45).astype(int)
    assert y.min() >= int(codes.min()) - 1 and y.max() <= int(codes.max()) + 1
    assert (y > codes.min() + 100).any()  # the box is still there


@pytest.mark.parametrize(("pix_fmt", "tags"), [
    ("yuv420p", ColorTags("bt709", "bt709", "bt709", "tv")),
    ("yuv422p10le", ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv")),
    ("yuv444p12le", ColorTags("bt2020", "smpte2084", "bt2020nc", "pc")),
    ("yuv420p16le", ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")),
    ("yuvj420p", ColorTags("bt709", "iec61966-2-1", "smpte170m", "pc")),
    ("yuva420p10le", ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")),
    ("gray10le", ColorTags("bt709", "bt709", "bt709", "tv")),
    ("gbrp10le", ColorTags("bt2020", "smpte2084", "gbr", "pc")),
])
def test_linear_identity_round_trip_for_each_format(pix_fmt: str, tags: ColorTags) -> None:
    w, h = 40, 30
    fmt = frame_format(pix_fmt)
    loc = default_chroma_location(fmt)
    spec = yuv_spec(fmt, tags, loc)
    f = av.VideoFrame(w, h, pix_fmt)
    tags.apply_to(f)
    rng = np.random.default_rng(11)
    colour = [p for p in fmt.planes if p.kind != "alpha"]
    views = [plane_view(f, p, w, h) for p in colour]
    rgb_to_planes(rng.uniform(0.0, 1.0, (h, w, 3)).astype(np.float32), spec, out=views)
    for p in fmt.planes:
        if p.kind == "alpha":
            plane_view(f, p, w, h)[...] = rng.integers(0, 1 << fmt.bits, (h, w))
    tf = ViewTransform(Camera.from_hfov(w, h, 90.0), LambdaField.constant(1.0), Framing.CORNERS)
    out = _with_grids(LinearFrameWarper(fmt, *_sizes(tf), Interp.CUBIC, loc, tags=tags), tf).warp(f)
    assert out.format.name == pix_fmt
    for p in fmt.planes:
        a = plane_view(f, p, w, h).astype(np.int64)
        b = plane_view(out, p, w, h).astype(np.int64)
        assert np.abs(a - b).max() <= 1, f"{pix_fmt} plane {p.index} ({p.kind})"
