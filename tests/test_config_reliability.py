"""Config files that are not what they claim: FIFOs, devices, huge files, BOMs, huge numbers.

Every case must end with one line naming the file (and key) at fault, exit status 2,
within seconds (nothing hangs or reads without bound), and nothing written.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
from conftest import ZBVIDEO
from media import make_clip

from zbvideo.configfile import (
    MAX_CONFIG_BYTES,
    MAX_CONFIG_INT,
    parse_json,
    parse_toml,
    read_config_text,
)
from zbvideo.errors import ConfigError
from zbvideo.keyframes import Keyframes

KEYS = "[[key]]\ntime = 0\nlambda = 0.2\n[[key]]\ntime = 1\nlambda = 0.8\n"


@pytest.fixture(autouse=True)
def _no_user_presets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ZBVIDEO_PRESETS", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))


def _run(*args: object, cwd: Path, env: dict[str, str] | None = None
         ) -> subprocess.CompletedProcess[str]:
    # A hang would show as TimeoutExpired: these must fail within seconds.
    return subprocess.run([*ZBVIDEO, *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=60, check=False,
                          env={**os.environ, **(env or {})})


def _one_line(r: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in r.stderr, r.stderr


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    return make_clip(tmp_path / "in.mkv", codec="ffv1", size=(32, 24), n_frames=2).path


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_as_keyframes_is_refused_without_hanging(tmp_path: Path, clip: Path) -> None:
    fifo = tmp_path / "keys.toml"
    os.mkfifo(fifo)
    r = _run("correct", clip, "-o", "out.mkv", "--hfov", "120", "--keyframes", fifo,
             cwd=tmp_path)
    _one_line(r, "keys.toml", "not a regular file")
    assert not (tmp_path / "out.mkv").exists()


def test_dev_zero_as_keyframes_is_refused(tmp_path: Path, clip: Path) -> None:
    r = _run("correct", clip, "-o", "out.mkv", "--hfov", "120", "--keyframes", "/dev/zero",
             cwd=tmp_path)
    _one_line(r, "/dev/zero", "not a regular file")


def test_directory_as_keyframes_is_refused(tmp_path: Path, clip: Path) -> None:
    r = _run("correct", clip, "-o", "out.mkv", "--hfov", "120", "--keyframes", tmp_path,
             cwd=tmp_path)
    _one_line(r, "not a regular file")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_as_job_file_is_refused(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "jobs.toml")
    _one_line(_run("batch", "jobs.toml", cwd=tmp_path), "jobs.toml", "not a regular file")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_among_user_presets_does_not_hang(tmp_path: Path, clip: Path) -> None:
    presets = tmp_path / "presets"
    presets.mkdir()
    os.mkfifo(presets / "stuck.toml")
    env = {"ZBVIDEO_PRESETS": str(presets)}
    r = _run("correct", clip, "-o", "out.mkv", "--preset", "stuck", cwd=tmp_path, env=env)
    _one_line(r, "stuck.toml", "not a regular file")
    # Listing validates every preset file it finds: the same line, not a hang.
    _one_line(_run("presets", "list", cwd=tmp_path, env=env), "stuck.toml",
              "not a regular file")


def test_oversized_config_is_refused_before_reading(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(MAX_CONFIG_BYTES + 1)  # sparse: nothing to read
    with pytest.raises(ConfigError, match=r"big.toml: the keyframe file is \d+ bytes, more"):
        read_config_text(big, "keyframe file")


def test_binary_config_names_the_file_not_a_codec(tmp_path: Path) -> None:
    p = tmp_path / "k.toml"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    with pytest.raises(ConfigError, match=r"k.toml: the keyframe file is not UTF-8 text"):
        read_config_text(p, "keyframe file")


def test_utf8_bom_is_accepted_in_keyframes_presets_and_jobs(tmp_path: Path, clip: Path) -> None:
    bom = "\ufeff"
    keys = tmp_path / "keys.toml"
    keys.write_text(bom + KEYS, encoding="utf-8")
    assert Keyframes.load(keys).keys[1].lam == 0.8
    preset = tmp_path / "p.toml"
    preset.write_text(bom + "schema_version = 1\n[camera]\nhfov = 120\n", encoding="utf-8")
    r = _run("correct", clip, "-o", "a.mkv", "--preset", preset, "--keyframes", keys,
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (tmp_path / "jobs.toml").write_text(
        bom + 'output_dir = "out"\n[[job]]\ninput = "in.mkv"\nhfov = 120\n', encoding="utf-8")
    r = _run("batch", "jobs.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(("text", "key"), [
    (f"[[key]]\ntime = 0\nlambda = {10**400}\n", "key[0].lambda"),
    (f"smoothing = {10**309}\n" + KEYS, "smoothing"),
    (f"[[key]]\nframe = {2**80}\nlambda = 0.5\n", "key[0].frame"),
])
def test_integers_too_large_for_a_float_name_their_key(text: str, key: str) -> None:
    with pytest.raises(ConfigError, match=f"k.toml: {re.escape(key)} is an integer too large"):
        Keyframes.parse(text, "k.toml")


def test_huge_preset_number_is_one_line(tmp_path: Path, clip: Path) -> None:
    preset = tmp_path / "p.toml"
    preset.write_text(f"schema_version = 1\n[camera]\nhfov = {10**400}\n")
    r = _run("correct", clip, "-o", "a.mkv", "--preset", preset, cwd=tmp_path)
    _one_line(r, "p.toml", "camera.hfov", "too large")


def test_smoothing_out_of_range_names_file_and_key() -> None:
    with pytest.raises(ConfigError, match=r"k.toml: smoothing = 1e\+308 must be a number of "
                                          "seconds from 0 to 86400"):
        Keyframes.parse("smoothing = 1e308\n" + KEYS, "k.toml")


def test_json_integer_limits() -> None:
    assert parse_json('{"a": 12}', "x.json") == {"a": 12}
    assert parse_json(f'{{"a": {MAX_CONFIG_INT}}}', "x.json") == {"a": MAX_CONFIG_INT}
    for bad in ("9" * 5000, str(MAX_CONFIG_INT + 1), "NaN", "Infinity"):
        with pytest.raises(ConfigError, match=r"x.json: not a valid JSON lens file"):
            parse_json(f'{{"a": {bad}}}', "x.json", "lens file")
    with pytest.raises(ConfigError, match="nested too deeply"):
        parse_json("[" * 100000 + "]" * 100000, "x.json")


def test_toml_ints_within_the_limit_are_kept() -> None:
    doc = parse_toml(f"a = {MAX_CONFIG_INT}\nb = [-{MAX_CONFIG_INT}]\nc = true\n", "x.toml")
    assert doc == {"a": MAX_CONFIG_INT, "b": [-MAX_CONFIG_INT], "c": True}


def test_a_key_with_a_line_break_is_quoted_in_the_message() -> None:
    """Found by tests/test_fuzz.py: a key "\\n" split the message over two lines."""
    from zbvideo.configfile import parse_toml
    from zbvideo.errors import ConfigError

    with pytest.raises(ConfigError) as info:
        parse_toml('[camera]\n"\\n" = 9007199254740993\n', "p.toml")
    assert "\n" not in str(info.value) and "camera.'\\n'" in str(info.value)
