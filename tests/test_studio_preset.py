"""``zbvideo studio --save-preset``: the page's settings as a preset file.

The preset must read back with ``zbvideo presets show FILE`` and give the same
correction with ``--preset FILE`` as the flags it stands for (``preview``: the same
PNG bytes as the studio's frame; ``correct``: the same decoded frames); keys that vary
over time or direction are refused (a preset holds one λ); the path follows
``--save``'s rules (regular files only, an existing file needs ``--overwrite``,
written atomically).
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator
from pathlib import Path

import av
import numpy as np
import pytest
from media import make_clip
from studio_support import running_studio
from test_studio import refusals, request

from zbvideo.errors import InvalidArgumentError
from zbvideo.presets import load_preset_file
from zbvideo.studio import open_studio
from zbvideo.studio.preset import constant_lambda, preset_toml
from zbvideo.studio.server import StudioServer
from zbvideo.studio.session import Key

HFOV = "120"
JSON = {"Content-Type": "application/json"}


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("studio_preset") / "clip.mp4"
    make_clip(p, size=(160, 120), n_frames=12, rate=24, gop=6)
    return p


@pytest.fixture()
def studio(clip: Path, tmp_path: Path) -> Iterator[tuple[StudioServer, io.StringIO, Path]]:
    preset = tmp_path / "mine.toml"
    with running_studio(clip, HFOV, preset=preset) as (server, log):
        yield server, log, preset


def post(server: StudioServer, body: dict) -> tuple[int, dict]:
    status, data = request(server, "POST", "/api/preset", body=json.dumps(body).encode(),
                           headers=JSON)
    return status, json.loads(data)


def frames_of(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


# -- the λ a preset can hold ----------------------------------------------------------------
def test_constant_keys_become_one_lambda_or_one_field() -> None:
    assert constant_lambda([Key(0.0, 0.3), Key(1.0, 0.3)]) == {"lambda": 0.3}
    # One direction: λ is 0.8 everywhere (the track's field of one point is constant).
    assert constant_lambda([Key(0.0, 0.3, ((90.0, 0.8),)), Key(1.0, 0.3, ((90.0, 0.8),))]) \
        == {"lambda": 0.8}
    # A key lacking a direction uses its global λ there (the keyframe format's rule).
    fld = constant_lambda([Key(0.0, 0.8, ((0.0, 0.2),)), Key(1.0, 0.8, ((90.0, 0.8), (0.0, 0.2)))])
    assert fld["lambda_at"].describe() == "0:0.2,90:0.8"


@pytest.mark.parametrize("keys", [
    [Key(0.0, 0.3), Key(1.0, 0.4)],
    [Key(0.0, 0.3, ((90.0, 0.8),)), Key(1.0, 0.3, ((90.0, 0.7),))],
    [Key(0.0, 0.3, ((90.0, 0.8),)), Key(1.0, 0.3)],
])
def test_keys_that_vary_are_refused(keys: list[Key]) -> None:
    with pytest.raises(InvalidArgumentError, match=r"vary over time.*a preset holds one λ"):
        constant_lambda(keys)


def test_preset_text_loads_back(tmp_path: Path) -> None:
    lens = tmp_path / "lens.json"
    text = preset_toml({"principal": (80.0, 60.5), "pixel_aspect": 1.0, "lens": str(lens),
                        "lens_model": "fisheye", "lambda": 0.25, "framing": "fit",
                        "interp": "lanczos", "zoom": 1.1, "codec": "libx264", "crf": 20},
                       'a "quoted" clip\x7f\n', ["ocio_config"])
    (tmp_path / "p.toml").write_text(text, encoding="utf-8")
    p = load_preset_file(tmp_path / "p.toml")
    assert p.description == 'a "quoted" clip\x7f'
    assert p.settings == {"principal": (80.0, 60.5), "pixel_aspect": 1.0, "lens": str(lens),
                          "lens_model": "fisheye", "lambda": 0.25, "framing": "fit",
                          "interp": "lanczos", "zoom": 1.1, "codec": "libx264", "crf": 20}
    assert "# not kept (a preset holds no such setting): ocio_config" in text
    text = preset_toml({"focal_mm": 3.0, "sensor_mm": (6.0, 4.5), "lambda_at":
                        constant_lambda([Key(0, 0.5, ((0.0, 0.1), (22.5, 0.7)))])["lambda_at"]},
                       "x")
    (tmp_path / "q.toml").write_text(text, encoding="utf-8")
    p = load_preset_file(tmp_path / "q.toml")
    assert p.settings["sensor_mm"] == (6.0, 4.5)
    assert p.settings["lambda_at"].describe() == "0:0.1,22.5:0.7"


# -- the page's preset ----------------------------------------------------------------------
def test_saved_preset_gives_the_same_correction(studio, clip: Path, tmp_path: Path,
                                                run_cli) -> None:
    server, log, preset = studio
    status, got = post(server, {"lambda": 0.35, "framing": "fit", "interp": "linear"})
    assert status == 200, got
    assert got["saved"] == str(preset) and got["lambda"] == "lambda 0.35"
    assert preset.read_text(encoding="utf-8") == got["text"]
    r = run_cli("presets", "show", preset)
    assert r.returncode == 0, r.stderr
    assert "lambda = 0.35" in r.stdout and "hfov = 120.0" in r.stdout
    # preview --preset FILE: byte for byte the studio's frame of those settings.
    status, png = request(server, "GET", "/api/frame?t=6/24&lambda=0.35&framing=fit"
                                         "&interp=linear&size=160x120")
    assert status == 200
    out = tmp_path / "preview.png"
    r = run_cli("preview", clip, "-o", out, "--preset", preset, "--time", "6/24",
                "--size", "160x120")
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == png
    # correct --preset FILE: the frames of the same flags.
    a, b = tmp_path / "a.mkv", tmp_path / "b.mkv"
    r = run_cli("correct", clip, "-o", a, "--preset", preset, "--codec", "ffv1", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("correct", clip, "-o", b, "--hfov", HFOV, "--lambda", "0.35", "--framing",
                "fit", "--interp", "linear", "--codec", "ffv1", "--quiet")
    assert r.returncode == 0, r.stderr
    fa, fb = frames_of(a), frames_of(b)
    assert len(fa) == len(fb) == 12
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb, strict=True))
    assert refusals(log) == []
    assert f"saved the preset (lambda 0.35) to {preset}" in log.getvalue()


def test_constant_keys_with_a_direction_save_as_lambda_at(studio, clip: Path,
                                                          tmp_path: Path, run_cli) -> None:
    server, _, preset = studio
    keys = [{"time": 0.1, "lambda": 0.5, "directions": [[90, 0.8], [270, 0.1]]},
            {"time": 0.4, "lambda": 0.5, "directions": [[90, 0.8], [270, 0.1]]}]
    status, got = post(server, {"keys": keys, "smoothing": 0.2, "framing": "corners"})
    assert status == 200, got
    p = load_preset_file(preset)
    assert p.settings["lambda_at"].describe() == "90:0.8,270:0.1"
    assert "lambda" not in p.settings and "keyframes" not in p.settings
    status, png = request(server, "GET", "/api/frame?t=3/24&lambda_at=90:0.8,270:0.1"
                                         "&framing=corners&size=160x120")
    out = tmp_path / "preview.png"
    r = run_cli("preview", clip, "-o", out, "--preset", preset, "--time", "3/24",
                "--size", "160x120")
    assert r.returncode == 0, r.stderr
    assert status == 200 and out.read_bytes() == png


def test_mu_is_kept_as_mu(studio) -> None:
    server, _, preset = studio
    status, got = post(server, {"mu": 0.4})
    assert status == 200, got
    assert load_preset_file(preset).settings["mu"] == 0.4


def test_varying_keys_are_a_400_and_nothing_is_written(studio) -> None:
    server, log, preset = studio
    keys = [{"time": 0.1, "lambda": 0.2}, {"time": 0.4, "lambda": 0.9}]
    status, got = post(server, {"keys": keys})
    assert status == 400
    assert "vary over time" in got["error"] and "\n" not in got["error"]
    assert not preset.exists()
    lines = refusals(log)
    assert len(lines) == 1 and "/api/preset" in lines[0] and "Traceback" not in log.getvalue()


def test_bad_fields_are_400(studio) -> None:
    server, _, preset = studio
    for body in ({"path": "/etc/passwd"}, {"lambda": 2}, {"lambda": [0.3]},
                 {"framing": "sideways"}, {"keys": "x"}):
        status, got = post(server, body)
        assert status == 400, body
        assert "\n" not in got["error"]
    assert not preset.exists()


def test_a_preset_needs_the_studios_origin_and_token_header(studio) -> None:
    server, _, preset = studio
    body = json.dumps({"lambda": 0.3}).encode()
    assert request(server, "POST", "/api/preset", body=body, token=False, headers={
        **JSON, "Cookie": f"zbvideo_studio_{server.port}={server.token}"})[0] == 403
    assert request(server, "POST", "/api/preset", body=body, headers={
        **JSON, "Origin": "http://127.0.0.1:1"})[0] == 403
    assert not preset.exists()


def test_without_save_preset_the_page_is_told_how(clip: Path, tmp_path: Path) -> None:
    with running_studio(clip, HFOV) as (server, _):
        status, got = post(server, {"lambda": 0.3})
        assert status == 400 and "--save-preset" in got["error"]
        status, body = request(server, "GET", "/api/info")
        assert json.loads(body)["preset"] is None


def test_path_rules_are_those_of_save(clip: Path, tmp_path: Path) -> None:
    existing = tmp_path / "old.toml"
    existing.write_text("# someone's\n")
    with pytest.raises(InvalidArgumentError, match="--save-preset: the file already exists"):
        open_studio(clip, {"hfov": 120.0}, preset=existing)
    link = tmp_path / "link.toml"
    link.symlink_to(existing)
    with pytest.raises(InvalidArgumentError, match="--save-preset names a symbolic link"):
        open_studio(clip, {"hfov": 120.0}, preset=link, overwrite=True)
    with pytest.raises(InvalidArgumentError, match="--save-preset names a directory"):
        open_studio(clip, {"hfov": 120.0}, preset=tmp_path)
    with pytest.raises(InvalidArgumentError, match=r"ends in \.toml"):
        open_studio(clip, {"hfov": 120.0}, preset=tmp_path / "p.txt")
    with pytest.raises(InvalidArgumentError, match="same file"):
        open_studio(clip, {"hfov": 120.0}, save=tmp_path / "k.toml", preset=tmp_path / "k.toml")
    # With --overwrite the existing file is replaced (atomically: a new inode).
    ino = existing.stat().st_ino
    with running_studio(clip, HFOV, preset=existing, overwrite=True) as (server, _):
        assert post(server, {"lambda": 0.3})[0] == 200
    assert existing.stat().st_ino != ino and "lambda = 0.3" in existing.read_text()


def test_a_file_that_appears_after_the_start_is_kept(studio) -> None:
    server, _, preset = studio
    preset.write_text("# appeared\n")
    status, got = post(server, {"lambda": 0.3})
    assert status == 400 and "already exists" in got["error"]
    assert preset.read_text() == "# appeared\n"
    preset.unlink()
    assert post(server, {"lambda": 0.3})[0] == 200
    assert post(server, {"lambda": 0.6})[0] == 200  # its own file: replaced
    assert "lambda = 0.6" in preset.read_text()
    os.chmod(preset, 0o644)


def test_cli_checks_save_preset_before_serving(run_main, clip: Path, tmp_path: Path) -> None:
    (tmp_path / "old.toml").write_text("x")
    for path, words in ((tmp_path / "old.toml", "already exists"),
                        (tmp_path / "no" / "p.toml", "does not exist"),
                        (tmp_path / "p.json", "ends in .toml")):
        r = run_main("studio", clip, "--hfov", HFOV, "--port", "0", "--save-preset", path)
        assert r.returncode == 2 and words in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "open http" not in r.stdout
