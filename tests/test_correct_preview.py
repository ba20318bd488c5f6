"""``correct --preview``: one frame before | after (optional K/D heatmap), the job not run."""

from __future__ import annotations

import json
from pathlib import Path

import av
import cv2
import numpy as np
import pytest
from media import make_clip, make_hdr10_clip  # tests/media.py
from PIL import Image

from zbvideo.analysis import output_error_maps
from zbvideo.color.images import icc_description
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.distortion import eq1_errors
from zbvideo.geometry.functionals import Picture, eq1_summary
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.static import build_grid

W, H = 96, 54
GAP = 8  # grey columns between the halves
LABEL_ROWS = 22  # the labels sit in the top rows of each half; compare below them


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """10 frames at 10 fps (time base 1/10 in the muxer's units), each a different picture."""
    p = tmp_path_factory.mktemp("clip") / "c.mkv"
    make_clip(p, codec="ffv1", pix_fmt="yuv444p", size=(W, H), n_frames=10, rate=10, gop=3,
              pattern="edges")
    return p


def frames_rgb(path: Path) -> list[np.ndarray]:
    """Every frame as RGB by FFmpeg's own conversion (independent of zbvideo's display path)."""
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def nearest(img: np.ndarray, candidates: list[np.ndarray]) -> int:
    errs = [np.abs(img[LABEL_ROWS:].astype(int) - c[LABEL_ROWS:].astype(int)).mean()
            for c in candidates]
    return int(np.argmin(errs))


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def test_video_preview_at_a_time_shows_that_frame_before_and_after(
        clip: Path, tmp_path: Path, run_cli: object) -> None:
    prev = tmp_path / "p.png"
    r = run_cli("correct", clip, "--preview", prev, "--hfov", "120", "--lambda", "0",  # type: ignore[operator]
                "--preview-at", "0.35", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    # Frames start at 0, 0.1, ...: the one showing at 0.35 s is frame 3 (starts at 0.3 s).
    assert s["time"] == pytest.approx(0.3) and s["compare"] is True and s["still"] is False
    assert s["size"] == [2 * W + GAP, H] and s["correction"]["lambda"] == "0"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]  # the job itself never ran
    im = Image.open(prev)
    assert im.mode == "RGB" and icc_description(im.info["icc_profile"]) == "sRGB built-in"
    px = np.asarray(im)
    before, after = px[:, :W], px[:, W + GAP:]
    assert np.all(px[:, W:W + GAP] == 96)
    # The left half is input frame 3; the right half is frame 3 of the corrected video.
    assert nearest(before, frames_rgb(clip)) == 3
    out = tmp_path / "out.mkv"
    r = run_cli("correct", clip, "-o", out, "--hfov", "120", "--lambda", "0", "--codec", "ffv1")  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    corrected = frames_rgb(out)
    assert nearest(after, corrected) == 3
    # And exactly so: frame 3 of the lossless corrected video, shown through the same
    # display transform (`zbvideo preview --original`), is the right half below its label.
    shown = tmp_path / "shown.png"
    r = run_cli("preview", out, "-o", shown, "--original", "--frame", "3")  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    assert np.array_equal(np.asarray(Image.open(shown))[LABEL_ROWS:], after[LABEL_ROWS:])


def test_exact_times_and_the_default_middle(clip: Path, tmp_path: Path,
                                            run_main: object) -> None:
    def time_of(*flags: str) -> float:
        out = tmp_path / f"t{len(list(tmp_path.iterdir()))}.png"
        r = run_main("correct", clip, "--preview", out, "--hfov", "120", "--json", *flags)  # type: ignore[operator]
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)["time"]

    assert time_of() == pytest.approx(0.5)  # middle of the 1 s clip
    assert time_of("--preview-at", "0") == 0.0
    assert time_of("--preview-at", "3/10") == pytest.approx(0.3)  # exactly a frame's start
    assert time_of("--preview-at", "0.2999") == pytest.approx(0.2)
    assert time_of("--preview-at", "0.95") == pytest.approx(0.9)  # the last frame


@pytest.mark.parametrize("flags, needle", [
    (["--preview-at", "1"], "beyond the end of the clip"),
    (["--preview-at", "7.5"], "beyond the end of the clip"),
    (["--preview-at", "-0.1"], "is negative"),
    (["--preview-at", "soon"], "is not a number of seconds"),
    (["--preview-overlay", "X"], "invalid choice"),
])
def test_bad_preview_arguments_fail_cleanly(clip: Path, tmp_path: Path, run_main: object,
                                            flags: list[str], needle: str) -> None:
    before = snapshot(tmp_path)
    r = run_main("correct", clip, "--preview", tmp_path / "p.png", "--hfov", "120", *flags)  # type: ignore[operator]
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert snapshot(tmp_path) == before


def test_preview_flags_need_preview(clip: Path, tmp_path: Path, run_main: object) -> None:
    r = run_main("correct", clip, "-o", tmp_path / "o.mkv", "--hfov", "120",  # type: ignore[operator]
                 "--preview-overlay", "K")
    assert r.returncode == 2 and "need --preview" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_still_preview_with_k_overlay(tmp_path: Path, textured_bgr: np.ndarray,
                                      run_cli: object) -> None:
    src = tmp_path / "wide.png"
    assert cv2.imwrite(str(src), textured_bgr)
    h, w = textured_bgr.shape[:2]
    out, prev, heat = tmp_path / "out.png", tmp_path / "p.png", tmp_path / "k.png"
    assert run_cli("correct", src, "-o", out, "--hfov", "120", "--mu", "0.5").returncode == 0  # type: ignore[operator]
    r = run_cli("correct", src, "--preview", prev, "--hfov", "120", "--mu", "0.5", "--json")  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["still"] is True and s["size"] == [2 * w + GAP, h] and s["correction"]["mu"] == 0.5
    px = cv2.imread(str(prev))
    # 8-bit pictures are display-referred: both halves are the pixels themselves (below
    # the captions: at 160 px the after caption wraps onto a second line).
    rows = 2 * LABEL_ROWS
    assert np.array_equal(px[LABEL_ROWS:, :w], textured_bgr[LABEL_ROWS:])
    assert np.array_equal(px[rows:, w + GAP:], cv2.imread(str(out))[rows:])
    r = run_cli("correct", src, "--preview", heat, "--hfov", "120", "--lambda", "0.5",  # type: ignore[operator]
                "--preview-overlay", "K", "--json")
    assert r.returncode == 0, r.stderr
    ov = json.loads(r.stdout)["overlay"]
    # The largest K over the output pixels is the sup of K over the picture (closed form,
    # radii 0..R, Brent-refined), up to how densely the pixels sample the radii.
    cam = Camera.from_hfov(w, h, 120.0)
    k_sup = eq1_summary(0.5, Picture.from_camera(cam)).k_sup
    assert ov["function"] == "K"
    assert 0.97 * k_sup <= ov["max"] <= k_sup * (1 + 1e-6)
    assert ov["scale_max"] == ov["max"]
    a = cv2.imread(str(heat))[rows:, w + GAP:]
    assert not np.array_equal(a, px[rows:, w + GAP:])  # the contour lines are drawn


def test_hdr_preview_is_tone_mapped(tmp_path: Path, run_main: object) -> None:
    clip = make_hdr10_clip(tmp_path / "hdr.mkv", size=(W, H), n_frames=3, audio=False).path
    r = run_main("correct", clip, "--preview", tmp_path / "p.png", "--hfov", "100",  # type: ignore[operator]
                 "--preview-overlay", "D", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["hdr"] is True and s["view"] == "ACES 2.0 - SDR 100 nits (Rec.709)"
    assert s["overlay"]["max"] == pytest.approx(0.0, abs=1e-9)  # λ = 0 (default): D = 0
    px = np.asarray(Image.open(tmp_path / "p.png"))
    assert px.std() > 20  # a picture, not a flat field


def test_output_error_maps_vanish_where_the_paper_says() -> None:
    cam = Camera.from_hfov(64, 48, 110.0)
    for lam, which in ((1.0, 0), (0.0, 1)):
        tf = ViewTransform(cam, LambdaField.constant(lam))
        k, d = output_error_maps(tf, build_grid(tf))
        assert k.shape == (48, 64) and np.all(np.isfinite(k))
        assert np.abs((k, d)[which]).max() < 1e-9  # λ = 1: K = 0; λ = 0: D = 0
        assert (k, d)[1 - which].max() > 0.1
    # Every 4th pixel: the closed form at the plane radius of each sample's source.
    tf = ViewTransform(cam, LambdaField.constant(0.4))
    g = build_grid(tf)
    k, d = output_error_maps(tf, g, step=4)
    assert k.shape == (12, 16)
    mx, my = g.map_x[::4, ::4].astype(np.float64), g.map_y[::4, ::4].astype(np.float64)
    r = np.hypot((mx - cam.cx) / cam.fx, (my - cam.cy) / cam.fy)
    kk, dd = eq1_errors(r, 0.4, cam.corner_radius())
    assert np.allclose(k, kk, rtol=1e-12) and np.allclose(d, dd, rtol=1e-12)
    # Per-direction λ (finite differences): the centre disc is left out, the rest is finite.
    tf = ViewTransform(cam, LambdaField.parse("0:0.2,90:0.6"))
    g = build_grid(tf)
    k, d = output_error_maps(tf, g, step=2, exclude_radius=0.1)
    r = np.hypot((g.map_x[::2, ::2] - cam.cx) / cam.fx, (g.map_y[::2, ::2] - cam.cy) / cam.fy)
    assert np.all(np.isnan(k[r < 0.1])) and np.all(np.isfinite(k[r >= 0.1]))
    assert np.all(d[r >= 0.1] >= 0) and d[r >= 0.1].max() > 0.01
