"""Lens models: reference values, agreement with OpenCV, inverses, folds, scaling."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.lens import Calibration, Lens, model_class
from zbvideo.geometry.lens.models.kannala_brandt import KannalaBrandt
from zbvideo.geometry.lens.models.radtan import RadTan

FIX = Path(__file__).parent / "fixtures" / "lenses"


def gyro(name: str) -> Lens:
    d = json.loads((FIX / name).read_text())
    p = d["fisheye_params"]
    k = p["camera_matrix"]
    return Lens("fisheye", d["calib_dimension"]["w"], d["calib_dimension"]["h"], k[0][0],
                k[1][1], k[0][2], k[1][2], p["distortion_coeffs"], source=name)


HERO9 = "GoPro_HERO9_Black_Wide_16by9.json"
HERO5 = "GoPro_HERO5_Black_Wide_NO-EIS_4by3.json"
DJI = "DJI_FPV___4k_16by9_3840x2160-0.00fps.json"

#: A radial-tangential lens (values like a phone ultra-wide's; corner ray at 60°).
RADTAN = Lens("radtan", 1280, 960, 700.0, 702.0, 641.3, 478.9,
              (-0.25, 0.07, 0.0012, -0.0009, -0.008))
#: OpenCV's rational model with tangential terms (forward projection checks only).
RATIONAL = Lens("radtan", 1280, 960, 700.0, 702.0, 641.3, 478.9,
                (0.1, 0.01, 0.0012, -0.0009, 0.0, 0.35, 0.05, 0.0))


def test_gopro_fields_of_view_match_the_published_ones() -> None:
    # Reference: shared/reference/README.md (computed from the calibrations) and
    # GoPro's published HERO5 Wide 4:3 numbers 122.6° H / 94.4° V / 149.2° D.
    want = {HERO5: (122.5, 94.4, 149.4), HERO9: (115.7, 67.7, 130.1),
            "GoPro_HERO10_Black_Linear_16by9.json": None}
    for name, ref in want.items():
        if ref is None or not (FIX / name).exists():
            continue
        fov = gyro(name).fov_deg()
        assert fov["hfov"] == pytest.approx(ref[0], abs=0.06)
        assert fov["vfov"] == pytest.approx(ref[1], abs=0.06)
        assert fov["dfov"] == pytest.approx(ref[2], abs=0.06)


def test_ideal_fisheye_reference_values() -> None:
    # At θ = 90°: equidistant π/2, equisolid 2 sin 45° = √2, orthographic 1, stereographic 2.
    ref = {"equidistant": math.pi / 2, "equisolid": math.sqrt(2), "orthographic": 1.0,
           "stereographic": 2.0}
    for name, rd in ref.items():
        lens = Lens(name, 100, 100, 30.0, 30.0, 49.5, 49.5)
        assert float(lens.radial(math.pi / 2)) == pytest.approx(rd, rel=1e-15)
        assert float(lens.inverse_radial(rd)) == pytest.approx(math.pi / 2, rel=1e-12)
    assert float(Lens("pinhole", 10, 10, 5, 5, 4.5, 4.5).radial(math.pi / 4)) == \
        pytest.approx(1.0, rel=1e-15)


def test_kannala_brandt_matches_cv2_fisheye() -> None:
    lens = gyro(HERO9)
    rng = np.random.default_rng(1)
    th = rng.uniform(0, math.radians(80), 500)
    psi = rng.uniform(-math.pi, math.pi, 500)
    c, s = np.cos(psi), np.sin(psi)
    u, v = lens.project(th, c, s)
    pts = np.stack([np.tan(th) * c, np.tan(th) * s, np.ones_like(th)], 1).reshape(-1, 1, 3)
    k = np.array([[lens.fx, 0, lens.cx], [0, lens.fy, lens.cy], [0, 0, 1]])
    ref, _ = cv2.fisheye.projectPoints(pts, np.zeros(3), np.zeros(3), k, np.array(lens.coeffs))
    assert np.abs(ref[:, 0, 0] - u).max() < 1e-9
    assert np.abs(ref[:, 0, 1] - v).max() < 1e-9


@pytest.mark.parametrize("lens", [RADTAN, RATIONAL], ids=["radtan5", "rational8"])
def test_radtan_matches_cv2_project_points(lens: Lens) -> None:
    rng = np.random.default_rng(2)
    th = rng.uniform(0, math.radians(50), 500)
    psi = rng.uniform(-math.pi, math.pi, 500)
    c, s = np.cos(psi), np.sin(psi)
    u, v = lens.project(th, c, s)
    pts = np.stack([np.tan(th) * c, np.tan(th) * s, np.ones_like(th)], 1).reshape(-1, 1, 3)
    k = np.array([[lens.fx, 0, lens.cx], [0, lens.fy, lens.cy], [0, 0, 1]])
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), k, np.array(lens.coeffs))
    assert np.abs(ref[:, 0, 0] - u).max() < 1e-9
    assert np.abs(ref[:, 0, 1] - v).max() < 1e-9


LENSES = {
    "hero9": gyro(HERO9).at_size(960, 540),
    "hero5": gyro(HERO5).at_size(800, 600),
    "radtan": RADTAN,
    "radial-radtan": Lens("radtan", 640, 480, 420.0, 420.0, 319.5, 239.5, (-0.2, 0.04, 0, 0, 0)),
    "rational-radial": Lens("radtan", 1280, 960, 700.0, 702.0, 641.3, 478.9,
                            (0.1, 0.01, 0.0, 0.0, 0.0, 0.35, 0.05, 0.0)),
    "equidistant": Lens("equidistant", 640, 480, 180.0, 180.0, 319.5, 239.5),
    "equisolid": Lens("equisolid", 640, 480, 220.0, 220.0, 320.1, 239.0),
    "orthographic": Lens("orthographic", 640, 480, 420.0, 420.0, 319.5, 239.5),
    "stereographic": Lens("stereographic", 640, 480, 150.0, 150.0, 319.5, 239.5),
}


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(sorted(LENSES)), fu=st.floats(0, 1), fv=st.floats(0, 1))
def test_pixel_ray_pixel_round_trip(name: str, fu: float, fv: float) -> None:
    lens = LENSES[name]
    u = -0.5 + fu * lens.width
    v = -0.5 + fv * lens.height
    th, c, s = lens.unproject(np.array([u]), np.array([v]))
    assert np.isfinite(th).all()
    assert c[0] ** 2 + s[0] ** 2 == pytest.approx(1.0, abs=1e-12)
    pu, pv = lens.project(th, c, s)
    assert math.hypot(pu[0] - u, pv[0] - v) < 1e-8


def test_kannala_brandt_inverse_is_accurate_to_float64() -> None:
    lens = gyro(HERO9)
    th = np.linspace(0.0, math.radians(85), 2001)
    back = lens.inverse_radial(lens.radial(th))
    assert np.abs(back - th).max() < 1e-14


def test_dji_fpv_profile_folds_back_inside_the_frame() -> None:
    lens = gyro(DJI)
    k1, k2, k3, k4 = lens.coeffs
    t = lens.theta_limit
    # θ_d'(θ) = 1 + 3k1θ² + 5k2θ⁴ + 7k3θ⁶ + 9k4θ⁸ vanishes at the limit (68.1°) ...
    slope = 1 + 3 * k1 * t**2 + 5 * k2 * t**4 + 7 * k3 * t**6 + 9 * k4 * t**8
    assert abs(slope) < 1e-12
    assert math.degrees(t) == pytest.approx(68.1, abs=0.05)
    # ... and is positive before it.
    tt = np.linspace(0, t * 0.999, 1000)
    assert (1 + 3 * k1 * tt**2 + 5 * k2 * tt**4 + 7 * k3 * tt**6 + 9 * k4 * tt**8 > 0).all()
    # Not extrapolated: rays past the fold and pixels past its radius are NaN.
    u, _ = lens.project(np.array([t * 0.99, t * 1.01]), np.ones(2), np.zeros(2))
    assert np.isfinite(u[0]) and np.isnan(u[1])
    assert np.isnan(lens.inverse_radial(lens.rd_limit * 1.001))
    with pytest.raises(GeometryError, match="folds back"):
        lens.check_frame()
    with pytest.raises(GeometryError, match="cannot be inverted"):
        Calibration(lens).lens_for(1920, 1080)
    # The central 80 % of the frame lies inside the valid region.
    Calibration(lens).lens_for(1920, 1080, crop=0.8).check_frame()


def test_scaling_to_another_resolution_keeps_rays() -> None:
    lens = gyro(HERO9)
    half = lens.at_size(1920, 1080)
    assert half.fx == pytest.approx(lens.fx / 2)
    assert half.cx == pytest.approx((lens.cx + 0.5) / 2 - 0.5)
    # Pixel edges scale: footage pixel u ↔ calibration pixel (u + 0.5)·2 - 0.5.
    u = np.array([-0.5, 100.25, 1919.5])
    v = np.array([-0.5, 700.0, 1079.5])
    a = half.unproject(u, v)
    b = lens.unproject((u + 0.5) * 2 - 0.5, (v + 0.5) * 2 - 0.5)
    for x, y in zip(a, b, strict=True):
        assert np.allclose(x, y, atol=1e-12)
    assert half.fov_deg() == pytest.approx(lens.fov_deg(), abs=1e-9)


def test_aspect_crop_of_a_4_by_3_calibration() -> None:
    lens = gyro(HERO5)  # 4000x3000
    wide = lens.at_size(1920, 1080)  # 16:9 mode: full width, central 4000x2250 rows
    assert wide.fx == pytest.approx(lens.fx * 1920 / 4000)
    # Top edge of the footage is calibration row 375 - 0.5 (= (3000 - 2250)/2 pixel edge).
    a = wide.unproject(np.array([wide.cx]), np.array([-0.5]))
    b = lens.unproject(np.array([lens.cx]), np.array([374.5]))
    assert a[0][0] == pytest.approx(b[0][0], abs=1e-12)
    assert wide.fov_deg()["hfov"] == pytest.approx(lens.fov_deg()["hfov"], abs=1e-9)
    assert wide.fov_deg()["vfov"] < lens.fov_deg()["vfov"] - 20
    # A narrower picture keeps the full height instead.
    tall = lens.at_size(900, 900)
    assert tall.fov_deg()["vfov"] == pytest.approx(lens.fov_deg()["vfov"], abs=1e-9)
    # A digital crop factor narrows the view.
    assert lens.at_size(4000, 3000, crop=0.913).fov_deg()["hfov"] < lens.fov_deg()["hfov"] - 5


def test_crop_factor_from_profile_is_used_only_when_unambiguous() -> None:
    cal = Calibration(gyro(HERO9), ((1920, 1080, 1.0), (1920, 1080, 0.928), (2704, 1520, 0.745)))
    assert cal.crop_for(1920, 1080) == 1.0
    assert cal.crop_for(2704, 1520) == 0.745
    assert cal.crop_for(1280, 720) == 1.0


def test_radtan_with_tangential_terms_is_not_radial_but_inverts() -> None:
    assert not RADTAN.is_radial
    assert LENSES["radial-radtan"].is_radial
    g = np.meshgrid(np.linspace(-0.5, 1279.5, 41), np.linspace(-0.5, 959.5, 31))
    th, c, s = RADTAN.unproject(*g)
    u, v = RADTAN.project(th, c, s)
    assert np.nanmax(np.hypot(u - g[0], v - g[1])) < 1e-8
    assert np.isfinite(th).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"coeffs": (0.1, float("nan"), 0.0, 0.0)}, "finite"),
        ({"coeffs": (0.1, 0.2)}, "takes 4"),
        ({"fx": 0.0}, "must be > 0"),
        ({"coeffs": (-1e7, 0.0, 0.0, 0.0)}, "not increasing"),
        ({"width": 0}, "image size"),
    ],
)
def test_bad_lens_values(kwargs: dict, match: str) -> None:
    base = {"model": "fisheye", "width": 640, "height": 480, "fx": 300.0, "fy": 300.0,
            "cx": 319.5, "cy": 239.5, "coeffs": (0.0, 0.0, 0.0, 0.0)}
    base.update(kwargs)
    with pytest.raises(GeometryError, match=match):
        Lens(**base)


def test_fold_inside_the_frame_is_refused() -> None:
    # θ_d = θ(1 - 0.3θ²) has θ_d' = 1 - 0.9θ² = 0 at θ = 1/√0.9 = 1.0541 rad (60.4°), radius 0.703.
    lens = Lens("fisheye", 640, 480, 250.0, 250.0, 319.5, 239.5, (-0.3, 0.0, 0.0, 0.0))
    assert lens.theta_limit == pytest.approx(1 / math.sqrt(0.9), rel=1e-12)
    assert lens.rd_limit == pytest.approx(2 / 3 / math.sqrt(0.9), rel=1e-12)
    with pytest.raises(GeometryError, match=r"folds back\) at 60.4°"):
        lens.check_frame()  # the corner is at radius 400/250 = 1.6


def test_model_names() -> None:
    assert model_class("KB") is KannalaBrandt
    assert model_class("plumb_bob") is RadTan
    with pytest.raises(InvalidArgumentError, match="not one of"):
        model_class("fish")


@pytest.mark.parametrize("name", sorted(LENSES))
def test_nd_arrays_and_nan(name: str) -> None:
    lens = LENSES[name]
    u = np.array([[lens.cx, np.nan], [10.0, lens.width - 1.0]])
    v = np.array([[lens.cy, 5.0], [np.nan, lens.height - 1.0]])
    th, c, s = lens.unproject(u, v)
    assert th.shape == c.shape == s.shape == (2, 2)
    assert th[0, 0] == 0.0 and (c[0, 0], s[0, 0]) == (1.0, 0.0)  # the axis
    assert np.isnan(th[0, 1]) and np.isnan(th[1, 0]) and np.isfinite(th[1, 1])
    pu, _ = lens.project(np.array([[0.0, np.nan, -0.1]]), np.ones((1, 3)), np.zeros((1, 3)))
    assert pu.shape == (1, 3)
    assert pu[0, 0] == pytest.approx(lens.cx) and np.isnan(pu[0, 1:]).all()


def test_newton_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    import zbvideo.geometry.lens.base as lens_mod

    # Over the frame (to 5 % past its corner) the GoPro profile needs ≤ 6 Newton steps,
    # the DJI FPV profile (whose slope vanishes at its fold) ≤ 15 up to the fold.
    for name, cap in ((HERO9, 6), (DJI, 15)):
        lens = gyro(name)
        top = min(1.05 * math.hypot(lens.width / 2 / lens.fx, lens.height / 2 / lens.fy),
                  lens.rd_limit)
        rd = np.linspace(0.0, top, 20001)
        monkeypatch.setattr(lens_mod, "MAX_ITER", cap)
        assert np.abs(lens.radial(lens.inverse_radial(rd)) - rd).max() < 1e-15
