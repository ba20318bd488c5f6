"""Calibration formats: Kalibr camchains, OCamCalib files, the new models in OpenCV/ROS files.

Each unsupported or contradictory case is run through the installed ``zbvideo`` command:
exit status 2, one line naming the file, the model and what to do, nothing written.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from zbvideo.errors import GeometryError, InputFileError
from zbvideo.io.calibration import load_calibration

FIX = Path(__file__).parent / "fixtures" / "lenses"

# cam0: EuRoC-like pinhole-radtan values; cam1: the double-sphere camera of a Kalibr
# camchain example quoted in public documentation of Kalibr's result conventions
# (1440x1080 fisheye; numbers only, used to exercise the reader).
TWO_CAMERAS = """\
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28, 0.07, 0.0002, 1.8e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.11]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: ds
  distortion_coeffs: []
  distortion_model: none
  intrinsics: [-0.19963086018860057, 0.5924590037637837, 317.552559595926, 316.1745713358917,
    724.8551471226007, 546.5708052642561]
  resolution: [1440, 1080]
  rostopic: /cam1/image_raw
"""


def zbvideo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def chain(tmp_path: Path) -> Path:
    path = tmp_path / "camchain.yaml"
    path.write_text(TWO_CAMERAS)
    return path


def test_kalibr_camchain_cameras(chain: Path) -> None:
    cam0 = load_calibration(chain).lens
    assert cam0.model.name == "radtan" and cam0.coeffs == (-0.28, 0.07, 0.0002, 1.8e-05)
    assert (cam0.width, cam0.height, cam0.fx, cam0.cy) == (752, 480, 458.654, 248.375)
    cam1 = load_calibration(f"{chain}#cam1").lens
    assert cam1.model.name == "ds"
    assert cam1.coeffs == (-0.19963086018860057, 0.5924590037637837)
    assert (cam1.fx, cam1.fy, cam1.cx, cam1.cy) == (317.552559595926, 316.1745713358917,
                                                    724.8551471226007, 546.5708052642561)
    assert cam1.fov_deg()["hfov"] > 180
    with pytest.raises(InputFileError, match=r"no camera 'cam4' \(it has cam0, cam1\)"):
        load_calibration(f"{chain}#cam4")
    # The file behind the suffix (what a batch job's cache key digests).
    from zbvideo.io.calibration import calibration_file
    assert calibration_file(f"{chain}#cam1") == str(chain)
    assert calibration_file("no/such#file") == "no/such#file"


def test_kalibr_calibration_scales_to_the_footage(chain: Path) -> None:
    lens = load_calibration(chain).lens
    half = load_calibration(chain).lens_for(376, 240)
    # The same pixel edge (scaled by 1/2) sees the same ray.
    u, v = np.array([10.0, 370.0, 740.0]), np.array([20.0, 240.0, 470.0])
    th, c, _ = lens.unproject(u, v)
    th2, c2, _ = half.unproject((u + 0.5) / 2 - 0.5, (v + 0.5) / 2 - 0.5)
    assert np.abs(th - th2).max() < 1e-12 and np.abs(c - c2).max() < 1e-12
    # The double-sphere camera of Kalibr's documentation has its frame's corners outside
    # its image circle (past the model's region of validity): refused, as for any lens
    # whose model does not cover the whole frame (Θ is the corner's ray).
    with pytest.raises(GeometryError, match=r"ds model cannot be inverted over a 1440x1080"):
        load_calibration(f"{chain}#cam1").lens_for(1440, 1080)


def test_kalibr_omni_none_is_the_unified_model(tmp_path: Path) -> None:
    xi, fx, fy, cx, cy = 0.9, 500.0, 498.0, 330.0, 242.0
    path = tmp_path / "omni.yaml"
    path.write_text(f"cam0:\n  camera_model: omni\n  distortion_model: none\n"
                    f"  distortion_coeffs: []\n  intrinsics: [{xi}, {fx}, {fy}, {cx}, {cy}]\n"
                    "  resolution: [640, 480]\n")
    lens = load_calibration(path).lens
    assert lens.model.name == "eucm"
    rng = np.random.default_rng(1)
    p = rng.normal(size=(1000, 3))
    p[:, 2] = np.abs(p[:, 2]) + 0.1
    d = np.linalg.norm(p, axis=1)
    ref_u = fx * p[:, 0] / (p[:, 2] + xi * d) + cx  # Mei's unified projection
    ref_v = fy * p[:, 1] / (p[:, 2] + xi * d) + cy
    n = np.hypot(p[:, 0], p[:, 1])
    u, v = lens.project(np.arctan2(n, p[:, 2]), p[:, 0] / n, p[:, 1] / n)
    assert np.abs(u - ref_u).max() < 1e-9 and np.abs(v - ref_v).max() < 1e-9


def test_new_models_in_opencv_filestorage(tmp_path: Path) -> None:
    k = np.array([[300.0, 0, 320.0], [0, 300.0, 240.0], [0, 0, 1.0]])
    for name, dist in (("ds", (-0.2, 0.6)), ("eucm", (0.6, 1.1)),
                       ("radial_poly", (1.0, -0.05, 0.02)), ("double_sphere", (0.1, 0.5))):
        path = tmp_path / f"{name}.yml"
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", 640)
        fs.write("image_height", 480)
        fs.write("distortion_model", name)
        fs.write("camera_matrix", k)
        fs.write("distortion_coefficients", np.array(dist).reshape(1, -1))
        fs.release()
        lens = load_calibration(path).lens
        assert lens.coeffs == dist and lens.fx == 300.0
    # ocam: fx = fy must be -a0 (the model's own focal length).
    path = tmp_path / "ocam.json"
    path.write_text('{"camera_matrix": [[180, 0, 319.5], [0, 180, 239.5], [0, 0, 1]], '
                    '"distortion_model": "ocam", "distortion_coefficients": '
                    '[1, 0, 0, -180, 0, 0.0016, -1.5e-6, 3e-9], '
                    '"image_width": 640, "image_height": 480}')
    assert load_calibration(path).lens.model.name == "ocam"
    path.write_text(path.read_text().replace("[[180, 0", "[[190, 0"))
    with pytest.raises(GeometryError, match=r"fx = fy = -a0 = 180\.0"):
        load_calibration(path)


def test_model_named_by_the_file_and_lens_model(tmp_path: Path, chain: Path) -> None:
    # The same model (or an alias of it) is accepted; a file naming none takes the flag.
    assert load_calibration(f"{chain}#cam1", "ds").lens.model.name == "ds"
    path = tmp_path / "none.yml"
    path.write_text("image_width: 640\nimage_height: 480\n"
                    "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [300, 0, 320, 0, 300, 240, "
                    "0, 0, 1]\ndistortion_coefficients:\n  rows: 1\n  cols: 3\n"
                    "  data: [1.0, -0.05, 0.01]\n")
    with pytest.raises(InputFileError, match="3 distortion coefficients fit none"):
        load_calibration(path)
    assert load_calibration(path, "radial_poly").lens.coeffs == (1.0, -0.05, 0.01)


def _one_line_exit_2(r: subprocess.CompletedProcess[str], *words: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in r.stderr
    return lines[0]


def _picture(tmp_path: Path, w: int = 160, h: int = 120) -> Path:
    img = tmp_path / "in.png"
    cv2.imwrite(str(img), np.full((h, w, 3), 100, np.uint8))
    return img


@pytest.mark.parametrize(("cam", "dist", "intr", "shown"), [
    ("omni", "radtan", "[0.9, 500, 500, 320, 240]", "omni-radtan"),
    ("pinhole", "fov", "[500, 500, 320, 240]", "pinhole-fov"),
    ("ds", "radtan", "[-0.2, 0.6, 300, 300, 320, 240]", "ds-radtan"),
])
def test_unsupported_kalibr_models_exit_2(tmp_path: Path, cam: str, dist: str, intr: str,
                                          shown: str) -> None:
    path = tmp_path / "chain.yaml"
    path.write_text(f"cam0:\n  camera_model: {cam}\n  distortion_model: {dist}\n"
                    f"  distortion_coeffs: [0.01, 0.0, 0.0, 0.0]\n  intrinsics: {intr}\n"
                    "  resolution: [640, 480]\n")
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(_picture(tmp_path)), "-o", str(out), "--lens", str(path))
    line = _one_line_exit_2(r, str(path), shown, "ds-none", "eucm-none", "pinhole-radtan",
                            "recalibrate")
    assert "not supported" in line
    assert not out.exists()


def test_unsupported_ros_model_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "camera_info.yaml"
    path.write_text((FIX / "ros_camera_info.yaml").read_text()
                    .replace("plumb_bob", "unified_fov"))
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(_picture(tmp_path)), "-o", str(out), "--lens", str(path))
    _one_line_exit_2(r, str(path), "'unified_fov'", "ds, eucm, fisheye, ocam, radial_poly, "
                     "radtan", "convert")
    assert not out.exists()


@pytest.mark.parametrize("case", ["kalibr", "ocam", "opencv", "ros"])
def test_contradicting_lens_model_exit_2(tmp_path: Path, chain: Path, case: str) -> None:
    if case == "kalibr":
        path, flag, named = f"{chain}#cam1", "fisheye", "ds"
    elif case == "ocam":
        path, flag, named = str(FIX / "ocamcalib_calib_results.txt"), "radtan", "ocam"
    elif case == "ros":
        path, flag, named = str(FIX / "ros_camera_info.yaml"), "fisheye", "radtan"
    else:
        p = tmp_path / "ds.yml"
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", 640)
        fs.write("image_height", 480)
        fs.write("distortion_model", "ds")
        fs.write("camera_matrix", np.array([[300.0, 0, 320], [0, 300, 240], [0, 0, 1]]))
        fs.write("distortion_coefficients", np.array([[-0.2, 0.6]]))
        fs.release()
        path, flag, named = str(p), "eucm", "ds"
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(_picture(tmp_path)), "-o", str(out), "--lens", path,
                "--lens-model", flag)
    _one_line_exit_2(r, path.split("#")[0], f"names the {named} model",
                     f"--lens-model asks for {flag}", "drop --lens-model")
    assert not out.exists()


def test_camera_suffix_and_bad_ocam_files_exit_2(tmp_path: Path, chain: Path) -> None:
    img = _picture(tmp_path)
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", f"{chain}#cam7")
    _one_line_exit_2(r, str(chain), "cam7", "cam0, cam1")
    ros = FIX / "ros_camera_info.yaml"
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", f"{ros}#cam1")
    _one_line_exit_2(r, str(ros), "not one", "drop the suffix")
    bad = tmp_path / "calib_results.txt"
    bad.write_text((FIX / "ocamcalib_calib_results.txt").read_text()
                   .replace("5 -1.890172e+02", "6 -1.890172e+02"))
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", str(bad))
    _one_line_exit_2(r, str(bad), "OCamCalib direct polynomial", "does not match")
    bad.write_text("\n".join((FIX / "ocamcalib_calib_results.txt").read_text()
                             .splitlines()[:8]))
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", str(bad))
    _one_line_exit_2(r, str(bad), "OCamCalib file without its centre")
    assert not out.exists()


def test_kalibr_pinhole_without_distortion_and_scientific_numbers(tmp_path: Path) -> None:
    # YAML 1.1 reads "1e-5" (no dot) as a string; Kalibr writes such numbers.
    path = tmp_path / "pin.yaml"
    path.write_text("cam0:\n  camera_model: pinhole\n  distortion_model: none\n"
                    "  distortion_coeffs: []\n  intrinsics: [400, 400, 320, 2.4e2]\n"
                    "  resolution: [640, 480]\n")
    lens = load_calibration(path).lens
    assert lens.model.name == "pinhole" and lens.cy == 240.0
    assert math.degrees(lens.corner_theta()) == pytest.approx(
        math.degrees(math.atan(math.hypot(320.5, 240.5) / 400)), abs=1e-9)


def test_gyroflow_profile_names_its_model(tmp_path: Path) -> None:
    hero9 = FIX / "GoPro_HERO9_Black_Wide_16by9.json"
    assert load_calibration(hero9, "fisheye").lens == load_calibration(hero9).lens
    with pytest.raises(InputFileError, match="names the fisheye model, but --lens-model asks "
                                             "for radtan"):
        load_calibration(hero9, "radtan")


def test_yaml_aliases_are_refused(tmp_path: Path) -> None:
    # Nested aliases could expand a small file into a huge matrix: not accepted.
    path = tmp_path / "bomb.yaml"
    levels = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, "
               f"*a{i - 1}, *a{i - 1}, *a{i - 1}]" for i in range(1, 9)]
    path.write_text("\n".join(levels) + "\nimage_width: 640\nimage_height: 480\n"
                    "camera_matrix: *a8\ndistortion_coefficients: [0, 0, 0, 0, 0]\n")
    with pytest.raises(InputFileError, match=r"bomb\.yaml: YAML aliases \(\*name\) are not "
                                             r"accepted in a lens file \(line 2\)"):
        load_calibration(path)
