"""lensfun: the model's maths, lookups by name, and agreement with lensfun's own correction.

The reference is lensfun itself (``lensfunpy``, its library 0.3 and database, in the
test extra): ``Modifier.apply_geometry_distortion`` with scale 1 and a rectilinear
target, evaluated one point at a time (its per-row SSE path uses 12-bit reciprocal
square roots and accumulates float32 steps along a row, ~0.2 px at 6000 px; the
one-point path is lensfun's plain float32 arithmetic).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import GeometryError
from zbvideo.geometry.lens.models.lensfun import (
    DISTORTIONS,
    PROJECTIONS,
    LensfunCalibration,
    LensfunLens,
    LensfunModel,
)
from zbvideo.geometry.projection import LambdaField
from zbvideo.jobspec import OPTIONS, job_from_settings
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction

lensfunpy = pytest.importorskip("lensfunpy")

from zbvideo import lensdb  # noqa: E402  (needs lensfunpy)

EF_S_10_22 = ("Canon", "Canon EF-S 10-22mm f/3.5-4.5 USM")


# -- the model ------------------------------------------------------------------------------
def _model(proj: str, dist: str, terms: tuple[float, float, float], focal: float = 1.4
           ) -> LensfunModel:
    return LensfunModel((PROJECTIONS.index(proj), focal, DISTORTIONS.index(dist), *terms))


MODELS = [(p, d, t) for p in PROJECTIONS for d, t in (
    ("none", (0.0, 0.0, 0.0)), ("poly3", (-0.03, 0.0, 0.0)), ("poly5", (-0.02, 0.004, 0.0)),
    ("ptlens", (0.02, -0.07, 0.05)))]


def test_ptlens_reference_value() -> None:
    """rd = ru (a ru³ + b ru² + c ru + d), ru = F tan θ, in focal units of F·d (d = 1-a-b-c)."""
    a, b, c, f, th = 0.02, -0.07, 0.05, 1.5, 0.5
    d = 1.0 - a - b - c
    ru = f * math.tan(th)
    want = ru * (a * ru ** 3 + b * ru ** 2 + c * ru + d) / (f * d)
    m = _model("rectilinear", "ptlens", (a, b, c), f)
    assert float(m.radial(th)) == pytest.approx(want, rel=1e-14)
    assert m.axis_slope == pytest.approx(d)
    assert not m.odd_in_theta  # the ru² and ru⁴ terms
    assert _model("rectilinear", "ptlens", (0.0, -0.07, 0.0)).odd_in_theta


def test_thoby_and_orthographic_limits() -> None:
    """Thoby's ``1.47 sin(0.713 θ)`` stops increasing at 90°/0.713; orthographic at 90°."""
    assert _model("thoby", "none", (0, 0, 0)).theta_limit == pytest.approx(math.pi / 2 / 0.713)
    assert _model("orthographic", "none", (0, 0, 0)).theta_limit == pytest.approx(math.pi / 2)
    th = np.array([0.3, 1.0])
    assert np.allclose(_model("thoby", "none", (0, 0, 0)).radial(th),
                       1.47 * np.sin(0.713 * th) / (1.47 * 0.713))


@pytest.mark.parametrize(("proj", "dist", "terms"), MODELS)
def test_model_slope_and_round_trip(proj: str, dist: str, terms: tuple[float, float, float]
                                    ) -> None:
    m = _model(proj, dist, terms)
    assert float(m.radial_slope(0.0)) == pytest.approx(1.0, abs=1e-12)  # unit slope on axis
    th = np.linspace(1e-3, m.theta_limit * 0.999, 400)
    h = 1e-6
    fd = (m.radial(th + h) - m.radial(th - h)) / (2 * h)
    assert np.allclose(fd, m.radial_slope(th), rtol=1e-6, atol=1e-7)
    back = m.inverse_radial(m.radial(th))
    assert np.abs(back - th).max() <= 1e-9
    assert np.isnan(m.inverse_radial(np.array([m.rd_limit * 1.01]))).all()  # not extrapolated


@settings(max_examples=60, deadline=None)
@given(a=st.floats(-0.05, 0.05), b=st.floats(-0.1, 0.1), c=st.floats(-0.1, 0.1),
       f=st.floats(0.5, 3.0))
def test_ptlens_inverse_is_exact_within_the_fold(a: float, b: float, c: float, f: float) -> None:
    m = _model("rectilinear", "ptlens", (a, b, c), f)
    # To the fold or 80° (rectilinear lenses reach ~65° at their corners; towards 90° the
    # radius grows as tan⁴θ).
    th = np.linspace(0.0, min(m.theta_limit * 0.99, math.radians(80)), 200)
    assert np.abs(m.inverse_radial(m.radial(th)) - th).max() <= 1e-9


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(GeometryError, match="projection code"):
        LensfunModel((7, 1.0, 0, 0, 0, 0))
    with pytest.raises(GeometryError, match="focal length"):
        LensfunModel((0, -1.0, 0, 0, 0, 0))
    with pytest.raises(GeometryError, match="shrink the picture's centre"):
        LensfunModel((0, 1.0, 1, 1.0, 0, 0))  # poly3 k1 = 1: D'(0) = 0
    with pytest.raises(GeometryError, match="panoramic"):
        LensfunLens("panoramic", "none", (0, 0, 0), 10.0, 1.0)


# -- agreement with lensfun -------------------------------------------------------------------
def _lensfun_point(lens: object, crop: float, size: tuple[int, int], focal: float,
                   qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """lensfun's source pixel of each output point (rectilinear target, scale 1)."""
    mod = lensfunpy.Modifier(lens, crop, *size)
    mod.initialize(focal, 8.0, 1000.0, 1.0, lensfunpy.LensType.RECTILINEAR,
                   flags=lensfunpy.ModifyFlags.DISTORTION | lensfunpy.ModifyFlags.GEOMETRY)
    return np.array([mod.apply_geometry_distortion(float(x), float(y), 1, 1)[0, 0]
                     for x, y in zip(qx.ravel(), qy.ravel(), strict=True)],
                    dtype=np.float64).reshape(*qx.shape, 2)


#: (maker, model, focal mm, picture size, camera crop factor or None for the lens's own).
GRID_CASES = [
    (*EF_S_10_22, 10.0, (1500, 1000), None),  # ptlens at a calibrated focal length
    (*EF_S_10_22, 13.0, (1000, 1500), None),  # interpolated between 12 and 14 mm, portrait
    (*EF_S_10_22, 10.0, (1280, 720), 2.0),    # a smaller sensor than the calibration's
    ("Canon", "Canon PowerShot G12 & compatibles (Standard)", 6.1, (1200, 900), None),  # poly5
    ("Olympus", "Olympus M.Zuiko Digital ED 8mm f/1.8 Fisheye Pro", 8.0, (1200, 900),
     3.0),  # equisolid fisheye, poly3, 4:3 calibration sensor
    ("Samyang", "Samyang 8mm f/2.8 UMC Fish-eye", 8.0, (1500, 1000), 2.5),  # stereographic,
    # ptlens, a real focal length in the database
    ("Nikon", "Nikon AI-S Fisheye-Nikkor 6mm f/2.8", 6.0, (1500, 1000), 4.0),  # equidistant
]


@pytest.mark.parametrize(("maker", "model", "focal", "size", "crop"), GRID_CASES)
def test_grid_at_lambda_1_is_lensfuns_correction(maker: str, model: str, focal: float,
                                                 size: tuple[int, int], crop: float | None
                                                 ) -> None:
    """The whole grid at λ = 1 (pure undistortion) against lensfun, ≤ 0.05 px.

    At λ = 1 the canvas is a pinhole camera: output pixel ``p`` shows
    ``ρ = z |p - c| / (f R)`` (``z`` the framing's zoom, ``R`` the pinhole corner radius
    of the lens's camera matrix) and looks along ``tan θ = ρ tan Θ`` (``Θ`` the corner
    ray's angle), which lensfun's rectilinear output (scale 1, focal ``f / s`` pixels,
    ``s`` the model's axis slope) puts at ``q = c + (p - c) · z tan Θ / (R s)``.
    """
    entry = lensdb.lensfun_entry(maker, model, focal)
    if crop is not None:
        entry = dataclasses.replace(entry, camera_crop=crop)
    tf = Correction(lens=LensfunCalibration.of(entry), lam=LambdaField.constant(1.0)
                    ).transform(*size)
    grid = build_grid(tf)
    assert grid.valid is None or grid.valid.all()  # the default framing (fill): nothing empty
    lens = tf.lens
    assert lens is not None
    w, h = size
    px, py = np.meshgrid(np.linspace(0, w - 1, 13).round().astype(int),
                         np.linspace(0, h - 1, 11).round().astype(int))
    scale = tf.zoom * math.tan(tf.theta_max) / (tf.R * lens.model.axis_slope)
    qx = lens.cx + (px - lens.cx) * scale
    qy = lens.cy + (py - lens.cy) * scale
    ref = _lensfun_point(lensdb.find_lens(maker, model), entry.camera_crop, size, focal, qx, qy)
    d = np.hypot(grid.map_x[py, px] - ref[..., 0], grid.map_y[py, px] - ref[..., 1])
    assert np.isfinite(d).all()
    assert d.max() <= 0.05


def test_camera_lookup_sets_the_crop() -> None:
    """--lensfun-camera: the camera's crop factor from the database; the lens on that sensor."""
    entry = lensdb.lensfun_entry(*EF_S_10_22, 10.0, camera=("Canon", "EOS 7D"))
    cam = lensdb.find_camera("Canon", "Canon EOS 7D")
    assert entry.camera_crop == pytest.approx(float(cam.crop_factor))
    assert entry.lens_crop == pytest.approx(1.613, abs=1e-3)
    size = (1500, 1000)
    lens = entry.lens_at(*size)
    qx, qy = np.meshgrid(np.linspace(0, 1499, 9), np.linspace(0, 999, 7))
    ref = _lensfun_point(lensdb.find_lens(*EF_S_10_22), entry.camera_crop, size, 10.0, qx, qy)
    x = (qx - lens.cx) / lens.fx * lens.model.axis_slope
    y = (qy - lens.cy) / lens.fy * lens.model.axis_slope
    r = np.hypot(x, y)
    u, v = lens.project(np.arctan(r), np.where(r > 0, x / np.where(r > 0, r, 1), 1.0),
                        np.where(r > 0, y / np.where(r > 0, r, 1), 0.0))
    assert np.hypot(u - ref[..., 0], v - ref[..., 1]).max() <= 0.05


def test_every_database_lens_matches_lensfun() -> None:
    """Every rectilinear and fisheye lens with distortion data, at its shortest focal
    length, on its calibration sensor (3:2, 900×600): the lens placed on the picture
    maps lensfun's rectilinear output points (rays to 75°) where lensfun does."""
    size, n_lenses, worst = (900, 600), 0, 0.0
    qx, qy = np.meshgrid(np.linspace(0, 899, 5), np.linspace(0, 599, 4))
    for ln in lensdb._database().lenses:
        if not ln.calib_distortion or lensdb._type_name(ln) not in PROJECTIONS:
            continue
        focal = float(ln.calib_distortion[0].focal)
        try:
            entry = lensdb.lensfun_entry(ln.maker, ln.model, focal)
        except Exception:  # ambiguous names (one lens, several sensors): pick it directly
            continue
        if not math.isclose(entry.lens_crop, float(ln.crop_factor), rel_tol=1e-6):
            continue
        lens = entry.lens_at(*size)
        a = lens.model.axis_slope
        x = (qx - lens.cx) / lens.fx * a
        y = (qy - lens.cy) / lens.fy * a
        r = np.hypot(x, y)
        th = np.arctan(r)
        ok = th < math.radians(75)
        u, v = lens.project(th, np.where(r > 0, x / np.where(r > 0, r, 1), 1.0),
                            np.where(r > 0, y / np.where(r > 0, r, 1), 0.0))
        ok &= np.isfinite(u)  # within the fold of the fitted polynomial
        ref = _lensfun_point(ln, float(ln.crop_factor), size, focal, qx, qy)
        d = np.hypot(u - ref[..., 0], v - ref[..., 1])[ok]
        if d.size:
            n_lenses += 1
            worst = max(worst, float(d.max()))
    assert n_lenses > 1000
    assert worst <= 0.05


# -- lookups and their errors -------------------------------------------------------------------
def test_search_lists_maker_model_focal_range_model_and_crop(run_cli) -> None:  # type: ignore[no-untyped-def]
    r = run_cli("lenses", "search", "10-22")
    assert r.returncode == 0, r.stderr
    assert "Canon | Canon EF-S 10-22mm f/3.5-4.5 USM | 10-22 mm | rectilinear, ptlens | crop 1.61" \
        in r.stdout.splitlines()
    r = run_cli("lenses", "search", "zzz-no-such-lens")
    assert r.returncode == 1 and "no lens" in r.stderr
    found = lensdb.search_lenses("samyang fish")
    assert {m.projection for m in found} >= {"stereographic"}
    assert all("samyang" in f"{m.maker} {m.model}".lower() for m in found)


def test_correct_a_picture_by_lens_name(run_cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import cv2

    src = tmp_path / "in.png"
    img = ((np.indices((200, 300)).sum(0) // 10) % 2 * 200 + 20).astype(np.uint8)
    assert cv2.imwrite(str(src), img)
    out = tmp_path / "out.png"
    r = run_cli("correct", src, "-o", out, "--lensfun", "Canon", "EF-S 10-22mm",
                "--focal-mm", "10", "--lambda", "1", "--json")
    assert r.returncode == 0, r.stderr
    assert '"framing": "fill"' in r.stdout and '"model": "lensfun"' in r.stdout
    assert cv2.imread(str(out), cv2.IMREAD_GRAYSCALE).shape == (200, 300)


@pytest.mark.parametrize(("args", "message"), [
    (["--lensfun", "Foo", "No Such Lens"], "no lens in lensfun's database matches"),
    (["--lensfun", "Canon", "EF-S"], "matches 20 lenses"),
    (["--lensfun", "Canon", "EF-S 10-22mm"], "is a zoom (10-22 mm) and the focal length is "
                                              "unknown: give the focal length"),
    (["--lensfun", "Canon", "EF-S 10-22mm", "--focal-mm", "30"], "outside the focal range"),
    (["--lensfun", "Nikon", "Fisheye-Nikkor 10.5mm"], "give the camera with --lensfun-camera"),
    (["--lensfun", "Canon", "EF-S 10-22mm", "--focal-mm", "10", "--lensfun-camera", "Canon",
      "No Such Body"], "no such camera"),
    (["--lensfun", "Canon", "EF-S 10-22mm", "--focal-mm", "10", "--hfov", "90"], "drop --hfov"),
    (["--lensfun", "Generic", "Panoramic 10-100mm", "--focal-mm", "10"], "panoramic lens"),
    (["--lensfun-camera", "Canon", "Canon EOS 7D", "--hfov", "90"], "give the lens too"),
])
def test_lookup_errors_are_one_line_exit_2(run_main, picture_file: Path, tmp_path: Path,  # type: ignore[no-untyped-def]
                                           args: list[str], message: str) -> None:
    out = tmp_path / "out.png"
    r = run_main("correct", picture_file, "-o", out, *args)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_missing_lensfunpy_says_what_to_install(run_main, picture_file: Path,  # type: ignore[no-untyped-def]
                                                 tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "lensfunpy", None)  # import fails
    lensdb._database.cache_clear()
    try:
        r = run_main("correct", picture_file, "-o", tmp_path / "o.png", "--lensfun", "Canon",
                     "EF-S 10-22mm", "--focal-mm", "10")
        assert r.returncode == 2
        assert "install zbvideo[lensfun]" in r.stderr
        r = run_main("lenses", "search", "10-22")
        assert r.returncode == 2 and "install zbvideo[lensfun]" in r.stderr
    finally:
        lensdb._database.cache_clear()


def test_batch_key_and_focal_length() -> None:
    check = OPTIONS["lensfun"].check
    assert check([*EF_S_10_22, 12], "job") == [*EF_S_10_22, 12]
    with pytest.raises(Exception, match="two strings"):
        check(["Canon"], "job")
    with pytest.raises(Exception, match="two strings"):
        check([*EF_S_10_22, -3], "job")
    job = job_from_settings({"lensfun": [*EF_S_10_22, 12]})
    assert job.correction.lens is not None
    assert job.correction.lens.lens.source == "lensfun: Canon Canon EF-S 10-22mm f/3.5-4.5 USM"
    same = job_from_settings({"lensfun": list(EF_S_10_22), "focal_mm": 12.0})
    assert same.correction.lens == job.correction.lens
    with pytest.raises(Exception, match="give only one"):
        job_from_settings({"lensfun": [*EF_S_10_22, 12], "focal_mm": 14.0})


def test_batch_job_by_lens_name(run_main, picture_file: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A batch job names the lens; a bad one is refused at plan time (exit 2, no output)."""
    jobs = tmp_path / "jobs.toml"
    jobs.write_text(f'output_dir = "out"\n[[job]]\ninput = "{picture_file}"\n'
                    'lensfun = ["Canon", "Canon EF-S 10-22mm f/3.5-4.5 USM"]\n')
    r = run_main("batch", jobs)
    assert r.returncode == 2 and "#1: 'lensfun'" in r.stderr and "lensfun = [MAKER, MODEL, MM]" \
        in r.stderr
    assert not (tmp_path / "out" / picture_file.name).exists()
    jobs.write_text(jobs.read_text().replace('USM"]', 'USM", 10]'))
    r = run_main("batch", jobs)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / picture_file.name).is_file()
