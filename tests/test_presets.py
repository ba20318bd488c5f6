"""Presets: the shipped set, validation, the search path, and flags overriding presets."""

from __future__ import annotations

import fnmatch
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from zbvideo.errors import ConfigError
from zbvideo.io.calibration import load_calibration
from zbvideo.jobspec import correction_from_settings
from zbvideo.presets import (
    Preset,
    list_presets,
    load_preset,
    merge_settings,
    parse_preset,
    shipped_dir,
)
from zbvideo.settings import Correction

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_user_presets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Tests see only the shipped presets unless they set a user directory themselves."""
    monkeypatch.delenv("ZBVIDEO_PRESETS", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))


# -- the shipped set -------------------------------------------------------------------------
def test_shipped_presets_all_load_and_state_their_sources() -> None:
    presets = [p for p in list_presets() if p.origin == "shipped"]
    assert len(presets) >= 5
    assert "gopro-hero9-wide" in {p.name for p in presets}
    for p in presets:
        data = tomllib.loads(p.text)
        assert data["schema_version"] == 1 and p.description
        assert len(data["camera"]["source"]) > 20, p.name
        # Every field of view is given with its source: a lens file or an FOV figure.
        assert "lens" in p.settings or any(k in p.settings for k in
                                           ("hfov", "vfov", "dfov", "focal_35mm")), p.name


def _stated_fov(text: str) -> tuple[float, float, float]:
    m = re.search(r"([\d.]+)° H / ([\d.]+)° V / ([\d.]+)° D", text.replace("\\\n", ""))
    assert m, "a preset with a lens states its fields of view as 'H / V / D'"
    return float(m[1]), float(m[2]), float(m[3])


@pytest.mark.parametrize("name", ["gopro-hero9-wide", "gopro-hero8-wide", "gopro-hero10-linear",
                                  "gopro-hero5-wide-4x3", "runcam-thumbpro-wide"])
def test_stated_fields_of_view_match_the_shipped_calibrations(name: str) -> None:
    p = load_preset(name)
    cal = load_calibration(p.settings["lens"])
    w, h = cal.lens.describe()["size"]  # the calibrated frame
    tf = Correction(lens=cal).transform(w, h)
    d = tf.describe()
    hf, vf, df = _stated_fov(tomllib.loads(p.text)["camera"]["source"])
    assert d["hfov_deg"] == pytest.approx(hf, abs=0.051)
    assert d["vfov_deg"] == pytest.approx(vf, abs=0.051)
    # The stated D adds the two half-diagonals' angles; with the principal point off centre
    # the angle between the two corner rays (what describe() gives) is up to 0.1° smaller.
    assert d["dfov_deg"] == pytest.approx(df, abs=0.1)


def test_iphone_preset_is_13mm_equivalent() -> None:
    c = correction_from_settings(load_preset("iphone-ultrawide").settings)
    cam = c.transform(4032, 3024).camera
    # 13 mm on the 43.27 mm full-frame diagonal: 2·atan(21.633/13) = 117.99°.
    assert cam.dfov_deg == pytest.approx(117.99, abs=0.01)


def test_package_data_globs_cover_every_shipped_file() -> None:
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["zbvideo"]
    files = [f.relative_to(ROOT / "zbvideo").as_posix()
             for f in shipped_dir().rglob("*") if f.is_file()]
    assert files
    for f in files:
        assert any(fnmatch.fnmatch(f, g) for g in globs), f
    assert (ROOT / "presets").resolve() == shipped_dir()


# -- validation -------------------------------------------------------------------------------
GOOD = 'schema_version = 1\ndescription = "x"\n[camera]\nhfov = 120\n[correction]\nlambda = 0.2\n'


@pytest.mark.parametrize(("text", "pattern"), [
    (GOOD.replace("lambda = 0.2", "lambada = 0.2"),
     r"p.toml: \[correction\]: unknown key 'lambada'; did you mean 'lambda'\? \(allowed: "),
    (GOOD.replace("lambda = 0.2", "lambda = 1.5"),
     r"\[correction\]: 'lambda' = 1.5 is out of range: must be a number in \[0, 1\]"),
    (GOOD.replace("hfov = 120", "hfov = \"wide\""),
     r"\[camera\]: 'hfov' must be degrees in \(0, 180\), not a string \('wide'\)"),
    (GOOD.replace("hfov = 120", "hfov = 190"), r"'hfov' = 190 is out of range"),
    (GOOD + "[encoder]\ncrf = \"high\"\n", r"\[encoder\]: 'crf' must be a whole number"),
    (GOOD + "[encoder]\ncodec = 264\n", r"'codec' must be a non-empty string"),
    (GOOD.replace("lambda = 0.2", "framing = \"fitt\""), r"is not one of corners, fit, hfov.*"
                                                         r"\(did you mean 'fit'\?\)"),
    (GOOD.replace("schema_version = 1", "schema_version = 2"), r"schema_version = 2 is not "
                                                               r"supported"),
    (GOOD.replace("schema_version = 1\n", ""), r"missing schema_version"),
    (GOOD + "[cammera]\n", r"unknown key 'cammera'; did you mean 'camera'\?"),
    (GOOD.replace("hfov = 120", "hfov = 120\nvfov = 60"), r"'hfov' and 'vfov' both give the "
                                                          r"focal length"),
    (GOOD.replace("lambda = 0.2", "lambda = 0.2\nlambda_at = { 0 = 0.1 }"), r"both give λ"),
    (GOOD.replace("hfov = 120", "focal_mm = 3"), r"'focal_mm' and 'sensor_mm' go together"),
    (GOOD.replace("hfov = 120", "sensor_mm = [6, -1]\nfocal_mm = 3"), r"'sensor_mm' must be"),
    (GOOD + "[lens]\nmodel = \"fisheye\"\n", r"\[lens\] needs file ="),
    (GOOD + "[lens]\nfile = \"x.json\"\nmodl = 1\n", r"\[lens\]: unknown key 'modl'; did you "
                                                     r"mean 'model'\?"),
    (GOOD.replace("[correction]", "correction = 3\n[x]"), r"unknown key 'x'"),
    ("schema_version = 1\n[camera\n", r"p.toml: not valid TOML"),
])
def test_validation_names_file_table_key_and_what_is_allowed(text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        parse_preset(text, Path("p.toml"))


def test_mu_and_profile_from_a_preset_reach_the_correction() -> None:
    p = parse_preset(GOOD.replace("lambda = 0.2", 'mu = 0.4\nprofile = "optimal"'),
                     Path("p.toml"))
    c = correction_from_settings(p.settings)
    assert (c.mu, str(c.profile)) == (0.4, "optimal")
    with pytest.raises(ConfigError, match="'lambda' and 'mu' both give λ"):
        parse_preset(GOOD.replace("lambda = 0.2", "lambda = 0.2\nmu = 0.4"), Path("p.toml"))
    # --lambda on the command line replaces the preset's μ (one λ group).
    assert merge_settings({"lambda": 0.1}, p.settings)["lambda"] == 0.1
    assert "mu" not in merge_settings({"lambda": 0.1}, p.settings)


def test_relative_lens_and_keyframe_paths_resolve_against_the_preset(tmp_path: Path) -> None:
    text = GOOD.replace("hfov = 120\n", "").replace("lambda = 0.2", 'keyframes = "k.toml"')
    p = parse_preset(text + '[lens]\nfile = "l/x.json"\nmodel = "radtan"\n', tmp_path / "p.toml")
    assert p.settings["keyframes"] == str(tmp_path / "k.toml")
    assert p.settings["lens"] == str(tmp_path / "l" / "x.json")
    assert p.settings["lens_model"] == "radtan"


def test_flags_replace_whole_groups_of_a_preset() -> None:
    preset = {"hfov": 120.0, "lambda_at": object(), "framing": "fit", "crf": 18}
    merged = merge_settings({"vfov": 70.0, "lambda": 0.5}, preset)
    assert merged == {"vfov": 70.0, "lambda": 0.5, "framing": "fit", "crf": 18}
    assert merge_settings({"lens": "x.json"}, {"hfov": 100.0}) == {"lens": "x.json"}
    # Another codec drops the preset's encoder quality/speed; --crf alone keeps its codec.
    enc = {"codec": "libx264", "crf": 18, "encoder_preset": "slow"}
    assert merge_settings({"codec": "ffv1"}, enc) == {"codec": "ffv1"}
    assert merge_settings({"crf": 20}, enc) == {**enc, "crf": 20}


# -- search path and the command line --------------------------------------------------------
def _user_preset(d: Path, name: str, body: str) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    f = d / f"{name}.toml"
    f.write_text(body)
    return f


def test_user_presets_come_first_and_are_listed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                run_cli) -> None:
    user = tmp_path / "mine"
    _user_preset(user, "gopro-hero9-wide", GOOD.replace('"x"', '"my own hero9"'))
    _user_preset(tmp_path / "xdg" / "zbvideo" / "presets", "studio", GOOD.replace('"x"',
                                                                                  '"studio A"'))
    monkeypatch.setenv("ZBVIDEO_PRESETS", str(user))
    assert load_preset("gopro-hero9-wide").description == "my own hero9"
    assert load_preset("studio").origin == "user"
    r = run_cli("presets", "list")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert any(ln.startswith("gopro-hero9-wide") and "my own hero9" in ln and "[user:" in ln
               for ln in lines)
    assert any(ln.startswith("studio ") and "studio A" in ln for ln in lines)
    assert any(ln.startswith("gopro-hero10-linear ") for ln in lines)
    r = run_cli("presets", "show", "studio")
    assert r.returncode == 0 and r.stdout == GOOD.replace('"x"', '"studio A"')
    r = run_cli("presets", "list", "--json")
    assert {"name": "studio", "description": "studio A", "origin": "user",
            "path": str(tmp_path / "xdg" / "zbvideo" / "presets" / "studio.toml")} in \
        json.loads(r.stdout)


def _picture(path: Path) -> Path:
    rng = np.random.default_rng(3)
    Image.fromarray((rng.random((45, 80, 3)) * 255).astype(np.uint8)).save(path)
    return path


def test_unknown_preset_and_bad_preset_exit_2_and_write_nothing(tmp_path: Path, run_cli) -> None:
    src = _picture(tmp_path / "a.png")
    out = tmp_path / "b.png"
    r = run_cli("correct", src, "-o", out, "--preset", "gopro-hero9")
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    assert "unknown preset 'gopro-hero9'; did you mean 'gopro-hero9-wide'?" in r.stderr
    assert "available: gopro-hero10-linear," in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace("lambda = 0.2", "lambada = 0.2"))
    r = run_cli("correct", src, "-o", out, "--preset", bad)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert f"{bad}: [correction]: unknown key 'lambada'; did you mean 'lambda'?" in r.stderr
    r = run_cli("presets", "check", bad)
    assert r.returncode == 2 and "lambada" in r.stderr
    assert sorted(tmp_path.iterdir()) == sorted([src, bad])


def test_flags_override_the_preset_on_correct(tmp_path: Path, run_cli) -> None:
    src = _picture(tmp_path / "a.png")
    preset = tmp_path / "p.toml"
    preset.write_text(GOOD.replace("lambda = 0.2", "lambda = 0.2\nframing = \"fit\"\n"
                                                   "interp = \"linear\""))
    r = run_cli("correct", src, "-o", tmp_path / "b.png", "--preset", preset, "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert (s["lambda"], s["framing"], s["interp"]) == ("0.2", "fit", "linear")
    assert s["hfov_deg"] == pytest.approx(120.0)
    r = run_cli("correct", src, "-o", tmp_path / "c.png", "--preset", preset, "--lambda", "0.7",
                "--vfov", "80", "--interp", "cubic", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert (s["lambda"], s["framing"], s["interp"]) == ("0.7", "fit", "cubic")
    assert s["vfov_deg"] == pytest.approx(80.0)
    # The same picture and settings by flags alone give the same pixels.
    r = run_cli("correct", src, "-o", tmp_path / "d.png", "--lambda", "0.7", "--vfov", "80",
                "--framing", "fit", "--interp", "cubic")
    assert r.returncode == 0, r.stderr
    assert np.array_equal(np.asarray(Image.open(tmp_path / "c.png")),
                          np.asarray(Image.open(tmp_path / "d.png")))


def test_preset_encoder_settings_reach_the_video_job(tmp_path: Path, run_cli) -> None:
    from media import make_clip

    clip = tmp_path / "in.mp4"
    make_clip(clip, size=(64, 48), n_frames=3)
    preset = tmp_path / "p.toml"
    preset.write_text(GOOD + '[encoder]\ncodec = "libx264"\ncrf = 30\nencoder_preset = "fast"\n')
    r = run_cli("correct", clip, "-o", tmp_path / "a.mp4", "--preset", preset, "--json",
                "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert (s["codec"], s["crf"], s["preset"]) == ("libx264", 30, "fast")
    r = run_cli("correct", clip, "-o", tmp_path / "b.mp4", "--preset", preset, "--crf", "22",
                "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["crf"] == 22


def test_shipped_lens_preset_corrects_a_picture(tmp_path: Path, run_cli) -> None:
    src = _picture(tmp_path / "a.png")  # 80×45 is 16:9, the calibration's aspect
    r = run_cli("correct", src, "-o", tmp_path / "b.png", "--preset", "gopro-hero9-wide",
                "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["fov_source"] == "lens" and s["hfov_deg"] == pytest.approx(115.66, abs=0.01)
    assert s["lambda"] == "0.25"


# -- no empty output pixel ---------------------------------------------------------------------
#: Width (px) the presets are checked at; the height keeps the calibration's aspect.
_CHECK_WIDTH = 640


def _calibration_size(p: Preset) -> tuple[int, int]:
    """The preset's calibration size: its lens file's, else the ``N:M`` of its mode."""
    corr = correction_from_settings(p.settings)
    if corr.lens is not None:
        return int(corr.lens.lens.width), int(corr.lens.lens.height)
    mode = tomllib.loads(p.text)["camera"]["mode"]
    m = re.search(r"(\d+):(\d+)", mode)
    assert m, f"{p.name}: a preset without a lens states its aspect (N:M) in camera.mode"
    return int(m[1]) * 1000, int(m[2]) * 1000


_SHIPPED = sorted(p.name for p in list_presets() if p.origin == "shipped")


@pytest.mark.parametrize("name", _SHIPPED)
def test_shipped_presets_leave_no_empty_output_pixel(name: str) -> None:
    """Every shipped preset, at its own settings (λ, framing, lens) and its calibration's
    aspect, fills every output pixel: the grid's out-of-source mask is empty. (A preset
    that cannot would have to say why in a comment; none does.)"""
    from zbvideo.maps.static import build_grid

    p = load_preset(name)
    cw, ch = _calibration_size(p)
    w, h = _CHECK_WIDTH, round(_CHECK_WIDTH * ch / cw)
    grid = build_grid(correction_from_settings(p.settings).transform(w, h))
    empty = 0 if grid.valid is None else int((~grid.valid).sum())
    assert empty == 0, f"{name}: {empty} empty output pixels at {w}x{h}"
    assert np.isfinite(grid.map_x).all() and (grid.map_x >= 0).all()
