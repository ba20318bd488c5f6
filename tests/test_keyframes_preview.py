"""Seeing a keyframe plan: ``preview``, ``correct --preview`` and ``export-map`` with
``--keyframes FILE`` show the λ field in effect at one time (issue 20).

The field is the keyframe track's own evaluation (:meth:`zbvideo.keyframes.Keyframes.field_at`,
i.e. :meth:`~zbvideo.keyframes.LambdaTrack.field_at`, which the video pipeline's grid schedule
calls per frame), taken at the shown frame's time; the picture or map is then the exact grid
of that field, so it is bit-identical to the same command with the equivalent
``--lambda-at``. A ``zbvideo correct`` run serves frames between keys from blended or
tabulated grids, within :data:`~zbvideo.maps.schedule.TOLERANCE_PX` of that exact grid
(checked at the end).
"""

from __future__ import annotations

import json
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from media import make_clip  # tests/media.py

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.projection import LambdaField
from zbvideo.keyframes import Keyframes
from zbvideo.maps.schedule import TOLERANCE_PX, GridSchedule
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction

W, H = 96, 54
HFOV = "120"

#: Two keys in time with λ per direction. Between them each direction follows the cubic
#: Hermite curve with zero end slopes, λ0 + (λ1 - λ0)(3s² - 2s³), s = t / 0.8 s, so at
#: 0.2 s (s = 1/4, weight 5/32) and 0.4 s (s = 1/2, weight 1/2) the fields are exact binary
#: fractions, written out below by hand.
TWO_KEYS = """
[[key]]
time = 0.0
lambda = 0.0

[[key]]
time = 0.8
lambda = 1.0
directions = { 0 = 1.0, 180 = 0.25 }
"""
FIELD_AT = {
    "0.2": "0:0.15625,180:0.0390625",
    "0.4": "0:0.5,180:0.125",
    "0.8": "0:1.0,180:0.25",  # the second key itself
}

ONE_KEY = """
[[key]]
frame = 3
lambda = 0.5
directions = { 90 = 0.0, 270 = 1.0 }
"""


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """10 frames at 10 fps: frame k starts at k/10 s."""
    p = tmp_path_factory.mktemp("clip") / "c.mkv"
    make_clip(p, codec="ffv1", pix_fmt="yuv444p", size=(W, H), n_frames=10, rate=10, gop=3,
              pattern="edges")
    return p


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("keys")
    (d / "two.toml").write_text(TWO_KEYS)
    (d / "one.toml").write_text(ONE_KEY)
    return {"two": d / "two.toml", "one": d / "one.toml"}


def _preview(cmd: str, clip: Path, out: Path, at: str | None, *lam: str) -> list[str]:
    """The arguments of a preview command: ``preview`` (after only) or ``correct --preview``
    (before | after, labelled with the λ)."""
    if cmd == "preview":
        return ["preview", str(clip), "-o", str(out), "--hfov", HFOV, "--json", *lam,
                *([] if at is None else ["--time", at])]
    return ["correct", str(clip), "--preview", str(out), "--hfov", HFOV, "--json", *lam,
            *([] if at is None else ["--preview-at", at])]


@pytest.mark.parametrize("cmd", ["preview", "correct"])
@pytest.mark.parametrize(("at", "frame_time"), [("0.2", "0.2"), ("0.4", "0.4"),
                                                ("0.8", "0.8"), ("0.45", "0.4")])
def test_preview_at_a_time_is_the_lambda_at_field_of_that_time(
        cmd: str, at: str, frame_time: str, clip: Path, keys: dict[str, Path],
        tmp_path: Path, run_main: object) -> None:
    """Bit-identical PNG (same code path: the exact grid of the same field). At 0.45 s the
    frame shown starts at 0.4 s, and λ is taken at the frame's time, as the pipeline does."""
    a, b = tmp_path / "keys.png", tmp_path / "field.png"
    r = run_main(*_preview(cmd, clip, a, at, "--keyframes", str(keys["two"])))  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["time"] == pytest.approx(float(frame_time))
    assert s["keyframes"]["time_s"] == pytest.approx(float(frame_time))
    assert s["keyframes"]["source"].endswith("two.toml")
    field = LambdaField.parse(FIELD_AT[frame_time])
    assert s["keyframes"]["lambda_at"] == [list(p) for p in zip(field.angles_deg, field.values,
                                                                 strict=True)]
    r = run_main(*_preview(cmd, clip, b, at, "--lambda-at", FIELD_AT[frame_time]))  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["correction"] == s["correction"]
    assert a.read_bytes() == b.read_bytes()


def test_preview_of_a_frame_number_takes_that_frames_time(
        clip: Path, keys: dict[str, Path], tmp_path: Path, run_main: object) -> None:
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    r = run_main("preview", clip, "-o", a, "--hfov", HFOV, "--keyframes", keys["two"],  # type: ignore[operator]
                 "--frame", "2", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["keyframes"]["time_s"] == pytest.approx(0.2)
    r = run_main("preview", clip, "-o", b, "--hfov", HFOV, "--lambda-at", FIELD_AT["0.2"],  # type: ignore[operator]
                 "--frame", "2")
    assert r.returncode == 0, r.stderr
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("cmd", ["preview", "correct"])
def test_a_one_key_plan_needs_no_time(cmd: str, clip: Path, keys: dict[str, Path],
                                      tmp_path: Path, run_main: object) -> None:
    """A plan that never changes (one key, here a frame key) is shown at the preview's own
    default frame (the middle), without --time."""
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    r = run_main(*_preview(cmd, clip, a, None, "--keyframes", str(keys["one"])))  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["time"] == pytest.approx(0.5)
    r = run_main(*_preview(cmd, clip, b, None, "--lambda-at", "90:0,270:1"))  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("fmt", ["stmap", "ffmpeg-remap"])
@pytest.mark.parametrize("at", ["0.2", "0.4", "0.8"])
def test_export_map_at_a_time_is_the_lambda_at_map(at: str, fmt: str, clip: Path,
                                                   keys: dict[str, Path], tmp_path: Path,
                                                   run_main: object) -> None:
    def export(name: str, *flags: str) -> list[bytes]:
        r = run_main("export-map", "--like", clip, "--hfov", HFOV, "--format", fmt,  # type: ignore[operator]
                     "-o", tmp_path / name, "--json", *flags)
        assert r.returncode == 0, r.stderr
        s = json.loads(r.stdout)
        assert s["empty_pixels"] == 0
        return [Path(f).read_bytes() for f in s["files"]]

    name = "m.exr" if fmt == "stmap" else "m"
    with_keys = export("k" + name, "--keyframes", str(keys["two"]), "--time", at)
    assert with_keys == export("f" + name, "--lambda-at", FIELD_AT[at])


def test_export_map_of_a_one_key_plan_needs_no_time(keys: dict[str, Path], tmp_path: Path,
                                                    run_main: object) -> None:
    """Even with a frame key and no frame rate (--size): a plan that never changes."""
    out = []
    for name, flags in (("k.exr", ["--keyframes", str(keys["one"])]),
                        ("f.exr", ["--lambda-at", "90:0,270:1"])):
        r = run_main("export-map", "--size", f"{W}x{H}", "--hfov", HFOV, "-o",  # type: ignore[operator]
                     tmp_path / name, *flags)
        assert r.returncode == 0, r.stderr
        out.append((tmp_path / name).read_bytes())
    assert out[0] == out[1]


def _cases() -> list[tuple[str, list[str], str]]:
    p, c, e = "preview", "correct", "export-map"
    return [
        (p, ["--time", "-0.1"], "is negative"),
        (p, ["--time", "nan"], "is not a number of seconds"),
        (p, ["--time", "inf"], "is not a number of seconds"),
        (p, ["--time", "1e400"], "is too large"),
        (p, ["--time", "1"], "beyond the end of the clip"),
        (p, [], "give --time SECONDS (or --frame N)"),
        (c, ["--preview-at", "-1"], "is negative"),
        (c, ["--preview-at", "NaN"], "is not a number of seconds"),
        (c, ["--preview-at", "2.5"], "beyond the end of the clip"),
        (c, [], "give --preview-at SECONDS"),
        (e, ["--time", "-0.5"], "is negative"),
        (e, ["--time", "nan"], "is not a number of seconds"),
        (e, ["--time", "1"], "beyond the end of"),
        (e, [], "give --time SECONDS"),
    ]


@pytest.mark.parametrize(("cmd", "flags", "needle"), _cases(),
                         ids=[f"{c}-{' '.join(f) or 'no-time'}" for c, f, _ in _cases()])
def test_bad_times_are_one_clean_line(cmd: str, flags: list[str], needle: str, clip: Path,
                                      keys: dict[str, Path], tmp_path: Path,
                                      run_main: object) -> None:
    out = tmp_path / ("m.exr" if cmd == "export-map" else "p.png")
    kf = ["--keyframes", str(keys["two"])]
    if cmd == "preview":
        args = ["preview", clip, "-o", out, "--hfov", HFOV, *kf, *flags]
    elif cmd == "correct":
        args = ["correct", clip, "--preview", out, "--hfov", HFOV, *kf, *flags]
    else:
        args = ["export-map", "--like", clip, "--hfov", HFOV, "-o", out, *kf, *flags]
    r = run_main(*args)  # type: ignore[operator]
    assert r.returncode == 2, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1 and needle in errors[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_export_map_time_needs_keyframes(tmp_path: Path, run_main: object) -> None:
    r = run_main("export-map", "--size", "64x36", "--hfov", HFOV, "--lambda", "0.5",  # type: ignore[operator]
                 "--time", "1", "-o", tmp_path / "m.exr")
    assert r.returncode == 2 and "--time picks the moment of --keyframes" in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("at", [Fraction(1, 5), Fraction(2, 5), Fraction(7, 10)])
def test_the_pipelines_grids_are_within_the_tolerance_of_the_shown_one(at: Fraction) -> None:
    """What a correct run uses for the frame at T (the grid schedule: per-direction keys
    without a lens are read from the direction table) is within TOLERANCE_PX of the exact
    grid the preview and export-map show for the same field."""
    kf = Keyframes.parse(TWO_KEYS)
    corr = Correction(camera=CameraSpec(hfov=float(HFOV)))
    schedule = GridSchedule.for_correction(corr, kf.track(Fraction(10)), 160, 90)
    try:
        (grid,), _ = schedule.grids_at(at)
    finally:
        schedule.close()
    exact = build_grid(replace(corr, lam=kf.field_at(at)).transform(160, 90))
    assert schedule.mode == "table"
    d = np.hypot(grid.map_x - exact.map_x, grid.map_y - exact.map_y)
    assert float(d.max()) <= TOLERANCE_PX
