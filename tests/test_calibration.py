"""Calibration files: Gyroflow profiles and OpenCV FileStorage, recognised by content."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from zbvideo.errors import GeometryError, InputFileError
from zbvideo.geometry.lens.models.kannala_brandt import KannalaBrandt
from zbvideo.geometry.lens.models.radtan import RadTan
from zbvideo.geometry.projection import LambdaField
from zbvideo.io.calibration import load_calibration
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction

FIX = Path(__file__).parent / "fixtures" / "lenses"
HERO9 = FIX / "GoPro_HERO9_Black_Wide_16by9.json"
HERO9_YML = FIX / "hero9_wide_opencv.yml"
DJI = FIX / "DJI_FPV___4k_16by9_3840x2160-0.00fps.json"


def hero9_numbers() -> tuple[np.ndarray, np.ndarray]:
    p = json.loads(HERO9.read_text())["fisheye_params"]
    return np.array(p["camera_matrix"]), np.array(p["distortion_coeffs"])


def test_gyroflow_profile_is_read() -> None:
    cal = load_calibration(HERO9)
    k, d = hero9_numbers()
    lens = cal.lens
    assert type(lens.model) is KannalaBrandt
    assert (lens.width, lens.height) == (3840, 2160)
    assert (lens.fx, lens.fy, lens.cx, lens.cy) == (k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    assert lens.coeffs == tuple(d)
    # compatible_settings: several crops per size (EIS on/off) stay unapplied.
    assert cal.crop_for(1920, 1080) == 1.0
    assert len(cal.crops) > 10


def grids_equal(a: Path, b: Path, size: tuple[int, int] = (960, 540), lam: float = 0.3) -> None:
    lf = LambdaField.constant(lam)
    ga = build_grid(Correction(lens=load_calibration(a), lam=lf).transform(*size))
    gb = build_grid(Correction(lens=load_calibration(b), lam=lf).transform(*size))
    assert np.array_equal(ga.map_x, gb.map_x)
    assert np.array_equal(ga.map_y, gb.map_y)
    assert (ga.valid is None) == (gb.valid is None)
    if ga.valid is not None:
        assert np.array_equal(ga.valid, gb.valid)


def test_gyroflow_and_opencv_yaml_of_one_calibration_give_the_same_grid() -> None:
    assert load_calibration(HERO9_YML).lens == load_calibration(HERO9).lens
    grids_equal(HERO9, HERO9_YML)


@pytest.mark.parametrize("suffix", [".yml", ".json", ".xml"])
def test_opencv_files_written_by_cv2_filestorage(tmp_path: Path, suffix: str) -> None:
    k, d = hero9_numbers()
    path = tmp_path / f"calib{suffix}"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 3840)
    fs.write("image_height", 2160)
    fs.write("camera_matrix", k)
    fs.write("distortion_coefficients", d.reshape(4, 1))
    fs.write("distortion_model", "fisheye")
    fs.release()
    assert load_calibration(path).lens == load_calibration(HERO9).lens
    grids_equal(HERO9, path)


def test_recognised_by_content_not_extension(tmp_path: Path) -> None:
    a = tmp_path / "profile.yaml"
    shutil.copy(HERO9, a)  # a Gyroflow JSON profile under a YAML name
    b = tmp_path / "calib.json"
    shutil.copy(HERO9_YML, b)  # an OpenCV YAML file under a JSON name
    assert load_calibration(a).lens == load_calibration(b).lens


def test_ros_style_yaml_and_model_override(tmp_path: Path) -> None:
    path = tmp_path / "camera.yaml"
    path.write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: test\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [300, 0, 319.5, 0, 301, 239.5, 0, 0, 1]\n"
        "distortion_model: equidistant\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 4\n  data: [0.01, -0.02, 0.003, 0]\n"
    )
    lens = load_calibration(path).lens
    assert type(lens.model) is KannalaBrandt and lens.coeffs == (0.01, -0.02, 0.003, 0.0)
    # The file names its model: --lens-model may not contradict it (issue 14: it used to
    # apply radtan silently), and may repeat it.
    with pytest.raises(InputFileError, match="names the fisheye model, but --lens-model asks "
                                             "for radtan"):
        load_calibration(path, "radtan")
    assert type(load_calibration(path, "fisheye").lens.model) is KannalaBrandt
    assert type(load_calibration(_no_model(path), "radtan").lens.model) is RadTan
    plumb = tmp_path / "plumb.yaml"
    plumb.write_text(path.read_text().replace("equidistant", "plumb_bob")
                     .replace("cols: 4\n  data: [0.01, -0.02, 0.003, 0]",
                              "cols: 5\n  data: [-0.2, 0.05, 0.001, 0.001, 0]"))
    assert type(load_calibration(plumb).lens.model) is RadTan


def _no_model(path: Path) -> Path:
    """A copy of a calibration without its ``distortion_model`` line."""
    out = path.with_name("no_model_" + path.name)
    out.write_text("".join(line for line in path.read_text().splitlines(keepends=True)
                           if not line.startswith("distortion_model")))
    return out


def test_four_coefficients_without_a_model_are_ambiguous(tmp_path: Path) -> None:
    path = tmp_path / "c.yml"
    path.write_text(HERO9_YML.read_text().replace("distortion_model: fisheye\n", ""))
    with pytest.raises(InputFileError, match="could be fisheye"):
        load_calibration(path)
    assert load_calibration(path, "fisheye").lens == load_calibration(HERO9).lens


BAD_YAML = HERO9_YML.read_text()


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("no_matrix", "%YAML:1.0\n---\nimage_width: 64\nimage_height: 48\n"
                      "distortion_coefficients: [0, 0, 0, 0]\n", "no 'camera_matrix'"),
        ("no_size", BAD_YAML.replace("image_width: 3840\n", ""), "no 'image_width'"),
        ("no_dist", BAD_YAML.split("distortion_coefficients")[0], "distortion_coefficients"),
        ("matrix_2x3", BAD_YAML.replace("rows: 3\n   cols: 3\n   dt: d\n   data: [ 1796.3208206894308, 0.0, 1919.372365976781, 0.0, 1797.22277342282, 1063.171593155705, 0.0, 0.0, 1.0 ]",  # noqa: E501
                                        "rows: 2\n   cols: 3\n   dt: d\n   data: [ 1796.3, 0.0, 1919.3, 0.0, 1797.2, 1063.1 ]"),  # noqa: E501
         "must be 3x3"),
        ("three_coeffs", BAD_YAML.replace("cols: 4", "cols: 3").replace(
            ", 0.029944425249175583 ]", " ]"), "takes 4"),
        ("nan", BAD_YAML.replace("1796.3208206894308", ".nan"), "NaN"),
        ("skew", BAD_YAML.replace("1796.3208206894308, 0.0,", "1796.3208206894308, 3.0,"),
         "skew"),
        ("bad_model", BAD_YAML.replace("model: fisheye", "model: division"), "division"),
        ("text", "hello, this is not a calibration\n", "not"),
        ("json_other", '{"a": 1}', "not a lens calibration"),
        ("json_broken", '{"camera_matrix": [1, 2', "not valid JSON"),
    ],
)
def test_bad_opencv_files(tmp_path: Path, name: str, text: str, message: str) -> None:
    path = tmp_path / f"{name}.yml"
    path.write_text(text)
    with pytest.raises((InputFileError, GeometryError), match=message):
        load_calibration(path)


def gyro_variant(tmp_path: Path, edit) -> Path:
    doc = json.loads(HERO9.read_text())
    edit(doc)
    path = tmp_path / "profile.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("calib_dimension"), "calib_dimension"),
        (lambda d: d["fisheye_params"].pop("camera_matrix"), "camera_matrix"),
        (lambda d: d["fisheye_params"].update(distortion_coeffs=[0.1, 0.2]), "takes 4"),
        (lambda d: d["fisheye_params"].update(camera_matrix=[[1, 0, 2], [0, 1, 2]]), "3x3"),
        (lambda d: d["fisheye_params"]["distortion_coeffs"].__setitem__(1, None), "NaN"),
        (lambda d: d.update(distortion_model_id=4), "not supported"),
        (lambda d: d.update(input_horizontal_stretch=1.33), "anamorphic"),
        (lambda d: d["calib_dimension"].update(w=-5), "positive"),
    ],
)
def test_bad_gyroflow_profiles(tmp_path: Path, edit, message: str) -> None:
    with pytest.raises((InputFileError, GeometryError), match=message):
        load_calibration(gyro_variant(tmp_path, edit))


def test_gyroflow_nan_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_text(HERO9.read_text().replace("0.034213889574164644", "NaN"))
    with pytest.raises(GeometryError, match="NaN"):
        load_calibration(path)


def test_fold_inside_frame_is_refused_at_the_footage_size() -> None:
    cal = load_calibration(DJI)  # reads fine: the fold matters only over a frame
    with pytest.raises(GeometryError, match="cannot be inverted over a 1920x1080 frame"):
        Correction(lens=cal).transform(1920, 1080)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: shutil.copy(DJI, d / "lens.json"), "cannot be inverted"),
        (lambda d: (d / "lens.json").write_text('{"calib_dimension": {"w": 64, "h": 48}}'),
         "fisheye_params"),
        (lambda d: (d / "lens.json").write_text(BAD_YAML.replace("1796.3208206894308", ".nan")),
         "NaN"),
        (lambda d: (d / "lens.json").write_text(""), "empty"),
        (lambda d: None, "no such file"),
    ],
)
def test_cli_bad_calibration_exit_2(tmp_path: Path, make, message: str) -> None:
    make(tmp_path)
    img = tmp_path / "in.png"
    cv2.imwrite(str(img), np.full((108, 192, 3), 90, np.uint8))
    before = img.read_bytes()
    out = tmp_path / "out.png"
    r = subprocess.run([sys.executable, "-m", "zbvideo", "correct", str(img), "-o", str(out),
                        "--lens", str(tmp_path / "lens.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("zbvideo: error:"), r.stderr
    assert message in lines[0] and "lens.json" in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()
    assert img.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        {"in.png", *(["lens.json"] if (tmp_path / "lens.json").exists() else [])})
