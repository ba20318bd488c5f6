"""The lens-model registry: one registered class reaches the CLI, presets and readers."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import ArrayLike
from PIL import Image

from zbvideo.cli.main import build_parser, main
from zbvideo.errors import ConfigError, GeometryError, InputFileError, InvalidArgumentError
from zbvideo.geometry.lens import (
    Lens,
    LensModel,
    file_model,
    model_class,
    model_names,
    register,
    unregister,
)
from zbvideo.geometry.lens.base import F64, fold_limit
from zbvideo.io.calibration import load_calibration
from zbvideo.presets import check_setting, parse_preset


class Toy(LensModel):
    """``rd = θ (1 + a θ² + b θ⁴)``: a model no part of the package names."""

    name = "toy"
    aliases = ("toy-alias",)
    file_names = (("opencv", "toy_ros"),)
    param_names = ("a", "b")
    param_counts = (2,)

    def _find_theta_limit(self) -> float:
        return fold_limit(self.radial_slope, self.max_theta)

    def radial(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        a, b = self.params
        t2 = th * th
        return th * (1.0 + t2 * (a + t2 * b))

    def radial_slope(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        a, b = self.params
        t2 = th * th
        return 1.0 + t2 * (3 * a + t2 * 5 * b)


@pytest.fixture
def toy() -> Iterator[type[Toy]]:
    register(Toy)
    try:
        yield Toy
    finally:
        unregister("toy")
    assert "toy" not in model_names()


def _calibration(path: Path, dist: str, model: str | None) -> Path:
    path.write_text(
        "image_width: 160\nimage_height: 90\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [100, 0, 79.5, 0, 100, 44.5, 0, 0, 1]\n"
        + (f"distortion_model: {model}\n" if model else "")
        + f"distortion_coefficients:\n  rows: 1\n  cols: {dist.count(',') + 1}\n  data: [{dist}]\n"
    )
    return path


def test_the_shipped_models_are_registered() -> None:
    assert set(model_names()) >= {"pinhole", "radtan", "fisheye", "equidistant", "equisolid",
                                  "orthographic", "stereographic"}
    assert model_names(parametric=True) == ("ds", "eucm", "fisheye", "ocam", "radial_poly",
                                            "radtan")
    assert file_model("opencv", "equidistant", general=True) is model_class("fisheye")
    assert file_model("gyroflow", "opencv_standard") is model_class("radtan")
    assert file_model("gyroflow", "radtan") is None  # a format's own names only
    with pytest.raises(InvalidArgumentError, match="already registered"):
        register(model_class("radtan"))


def test_toy_model_is_unknown_unless_registered(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["correct", "in.png", "--lens", "c.yml", "--lens-model", "toy"])
    with pytest.raises(ConfigError,
                       match="is not one of ds, eucm, fisheye, ocam, radial_poly, radtan"):
        check_setting("lens_model", "toy", "preset")
    with pytest.raises(InvalidArgumentError, match="not one of"):
        model_class("toy")
    with pytest.raises(InputFileError, match="'toy_ros' is not one of ds, eucm, fisheye, ocam, "
                                              "radial_poly, radtan"):
        load_calibration(_calibration(tmp_path / "c.yml", "0.01, 0", "toy_ros"))


def test_registered_toy_model_reaches_cli_presets_and_readers(tmp_path: Path,
                                                              toy: type[Toy]) -> None:
    # The CLI's choices.
    args = build_parser().parse_args(["correct", "in.png", "--lens", "c.yml",
                                      "--lens-model", "toy"])
    assert args.lens_model == "toy"
    # Preset validation, of a flat setting and of a preset's [lens] table.
    assert check_setting("lens_model", "toy", "preset") == "toy"
    preset = parse_preset('schema_version = 1\n[lens]\nfile = "c.yml"\nmodel = "toy"\n',
                          tmp_path / "p.toml")
    assert preset.settings["lens_model"] == "toy"
    # The calibration reader: by the format's name, by an alias, by the coefficient count
    # (two coefficients fit only the toy model), and as the --lens-model override.
    for name in ("toy_ros", "toy-alias", None):
        lens = load_calibration(_calibration(tmp_path / "c.yml", "0.01, -0.002", name)).lens
        assert type(lens.model) is toy and lens.coeffs == (0.01, -0.002)
    four = _calibration(tmp_path / "f.yml", "0.01, 0, 0, 0", None)
    with pytest.raises(GeometryError, match="toy model takes 2 distortion coefficients, got 4"):
        load_calibration(four, "toy")
    # The lens works as any other: round trip, validity region, a corrected picture.
    assert lens.model.theta_limit == pytest.approx(math.pi * (1 - 1e-9))
    th, c, s = lens.unproject(np.array([0.0, 159.5]), np.array([0.0, 89.5]))
    u, v = lens.project(th, c, s)
    assert np.abs(u - [0.0, 159.5]).max() < 1e-9 and np.abs(v - [0.0, 89.5]).max() < 1e-9
    folding = Lens("toy", 160, 90, 40.0, 40.0, 79.5, 44.5, (-0.3, 0.0))
    with pytest.raises(GeometryError, match=r"toy model cannot be inverted .*\(folds back\)"):
        folding.check_frame()
    img = tmp_path / "in.png"
    Image.fromarray(np.full((90, 160, 3), 120, np.uint8)).save(img)
    out = tmp_path / "out.png"
    assert main(["correct", str(img), "-o", str(out), "--lens", str(tmp_path / "c.yml"),
                 "--lens-model", "toy", "--lambda", "0.5"]) == 0
    assert Image.open(out).size == (160, 90)
