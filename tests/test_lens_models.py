"""The wide-angle lens models: Double Sphere, EUCM, OCamCalib (Scaramuzza), radial θ-polynomial.

Boards are rendered through each model by this module's own pixel → ray functions,
transcribed from the papers and the calibration tools' code (not zbvideo's), then
corrected with the ``zbvideo`` command or unprojected with zbvideo's lens.

* Double Sphere: Usenko, Demmel & Cremers, "The Double Sphere Camera Model", 3DV 2018
  (Eq. 40-47: projection, closed-form unprojection, validity w1/w2).
* EUCM: Khomutenko, Garcia & Martinet, RA-L 2016; unprojection and validity as Basalt's
  ``ExtendedUnifiedCamera``.
* OCamCalib: Scaramuzza's ``cam2world`` / ``world2cam`` (``ocam_functions.c``): the first
  pixel coordinate is the row, the ray's z points out of the lens.
* radial_poly: ``rd = k1 θ + k2 θ² + …`` (WoodScape's ``radial_poly``).
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.geometry.lens import Lens
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.io.calibration import load_calibration
from zbvideo.maps.static import build_grid

FIX = Path(__file__).parent / "fixtures" / "lenses"
W, H = 640, 480
Rays = Callable[[np.ndarray, np.ndarray], np.ndarray]


# -- independent pixel → ray functions (the renderers' cameras) ----------------------------------
def ds_rays(fx: float, fy: float, cx: float, cy: float, xi: float, al: float) -> Rays:
    """Double Sphere unprojection (paper Eq. 47-50); NaN outside r² ≤ 1/(2α-1)."""
    def rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        mx, my = (u - cx) / fx, (v - cy) / fy
        r2 = mx * mx + my * my
        with np.errstate(invalid="ignore"):
            mz = (1 - al * al * r2) / (al * np.sqrt(1 - (2 * al - 1) * r2) + 1 - al)
            k = (mz * xi + np.sqrt(mz * mz + (1 - xi * xi) * r2)) / (mz * mz + r2)
        d = np.stack([k * mx, k * my, k * mz - xi], -1)
        bad = r2 > (1 / (2 * al - 1) if al > 0.5 else np.inf)
        d[bad] = np.nan
        return d
    return rays


def ds_project(p: np.ndarray, fx: float, fy: float, cx: float, cy: float, xi: float,
               al: float) -> np.ndarray:
    """Double Sphere projection of 3-D points (paper Eq. 40-42)."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    d1 = np.sqrt(x * x + y * y + z * z)
    d2 = np.sqrt(x * x + y * y + (xi * d1 + z) ** 2)
    den = al * d2 + (1 - al) * (xi * d1 + z)
    return np.stack([fx * x / den + cx, fy * y / den + cy], -1)


def eucm_rays(fx: float, fy: float, cx: float, cy: float, al: float, be: float) -> Rays:
    """EUCM unprojection (Basalt's closed form)."""
    def rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        mx, my = (u - cx) / fx, (v - cy) / fy
        r2 = mx * mx + my * my
        with np.errstate(invalid="ignore"):
            mz = (1 - be * al * al * r2) / (al * np.sqrt(1 - (2 * al - 1) * be * r2) + 1 - al)
        d = np.stack([mx, my, mz], -1)
        bad = r2 >= (1 / ((2 * al - 1) * be) if al > 0.5 else np.inf)
        d[bad] = np.nan
        return d
    return rays


def eucm_project(p: np.ndarray, fx: float, fy: float, cx: float, cy: float, al: float,
                 be: float) -> np.ndarray:
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    den = al * np.sqrt(be * (x * x + y * y) + z * z) + (1 - al) * z
    return np.stack([fx * x / den + cx, fy * y / den + cy], -1)


def ocam_rays(pol: list[float], xc: float, yc: float, c: float, d: float, e: float) -> Rays:
    """OCamCalib's cam2world: (row, col) → (x, y, z) with z out of the lens; as (right, down,
    forward)."""
    def rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        row, col = v, u
        invdet = 1.0 / (c - d * e)
        xp = invdet * ((row - xc) - d * (col - yc))
        yp = invdet * (-e * (row - xc) + c * (col - yc))
        r = np.hypot(xp, yp)
        zp = np.polynomial.polynomial.polyval(r, pol)
        return np.stack([yp, xp, -zp], -1)
    return rays


def ocam_world2cam(d: np.ndarray, invpol: list[float], xc: float, yc: float, c: float,
                   dd: float, e: float) -> np.ndarray:
    """OCamCalib's world2cam with the file's inverse polynomial; ``d`` as (right, down, fwd)."""
    x3, y3, z3 = d[..., 1], d[..., 0], -d[..., 2]  # OCam axes: x = down, y = right, z = back
    norm = np.hypot(x3, y3)
    theta = np.arctan(z3 / norm)
    rho = np.polynomial.polynomial.polyval(theta, invpol)
    x, y = x3 / norm * rho, y3 / norm * rho
    return np.stack([x * e + y + yc, x * c + y * dd + xc], -1)  # (u = col, v = row)


def poly_rays(fx: float, fy: float, cx: float, cy: float, k: tuple[float, ...],
              theta_max: float) -> Rays:
    """rd = Σ k_i θ^i inverted by interpolation in a dense table (not zbvideo's Newton)."""
    th = np.linspace(0.0, theta_max, 2_000_001)
    rd = np.polynomial.polynomial.polyval(th, (0.0, *k))
    assert np.all(np.diff(rd) > 0)

    def rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        mx, my = (u - cx) / fx, (v - cy) / fy
        r = np.hypot(mx, my)
        t = np.interp(r, rd, th, right=np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(r > 0, np.sin(t) / r, 1.0)
        return np.stack([mx * s, my * s, np.cos(t)], -1)
    return rays


# -- boards --------------------------------------------------------------------------------------
NX, NY = 10, 7


def board_value(d: np.ndarray, rot: np.ndarray, centre: np.ndarray, sq: float) -> np.ndarray:
    """Grey level along rays ``d`` (..., 3): a checkerboard in the plane through ``centre``
    spanned by ``rot``'s first two columns, white margin, grey elsewhere (and behind)."""
    e1, e2, n = rot[:, 0], rot[:, 1], rot[:, 2]
    origin = centre - (NX / 2 * sq) * e1 - (NY / 2 * sq) * e2
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (origin @ n) / (d @ n)
        p = t[..., None] * d - origin
        a, b = p @ e1 / sq, p @ e2 / sq
        front = t > 0
        val = np.where((np.floor(a) + np.floor(b)) % 2 == 0, 30.0, 225.0)
        inside = front & (a >= 0) & (a < NX) & (b >= 0) & (b < NY)
        margin = front & (a >= -1) & (a < NX + 1) & (b >= -1) & (b < NY + 1)
    out = np.where(inside, val, np.where(margin, 225.0, 128.0))
    return np.where(np.isnan(d).any(-1), 0.0, out)


def render(rays: Rays, width: int, height: int, rot: np.ndarray, centre: np.ndarray,
           sq: float, ss: int = 3) -> np.ndarray:
    """Supersampled (ss × ss) 8-bit picture of the board."""
    off = (np.arange(ss) + 0.5) / ss - 0.5
    acc = np.zeros((height, width))
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float64)
    for dy in off:
        for dx in off:
            acc += board_value(rays(uu + dx, vv + dy), rot, centre, sq)
    return np.clip(np.rint(acc / ss**2), 0, 255).astype(np.uint8)


def facing(theta_deg: float, psi_deg: float,
           tilt: tuple[float, float] = (0.2, 0.1)) -> tuple[np.ndarray, np.ndarray]:
    """The unit ray (θ, ψ) and a board orientation whose normal is along it, tilted a little."""
    th, psi = math.radians(theta_deg), math.radians(psi_deg)
    z = np.array([0.0, 0.0, 1.0])
    ray = np.array([math.sin(th) * math.cos(psi), math.sin(th) * math.sin(psi), math.cos(th)])
    axis = np.cross(z, ray)
    rot = np.eye(3) if np.linalg.norm(axis) < 1e-12 else \
        cv2.Rodrigues(axis / np.linalg.norm(axis) * th)[0]
    return ray, rot @ cv2.Rodrigues(np.array([tilt[0], tilt[1], 0.0]))[0]


def corners(img: np.ndarray) -> np.ndarray:
    ok, c = cv2.findChessboardCornersSB(img, (NX - 1, NY - 1), flags=cv2.CALIB_CB_ACCURACY)
    assert ok, "board not found"
    c = c.reshape(NY - 1, NX - 1, 2).astype(np.float64)
    if c[0, 0, 0] > c[0, -1, 0]:
        c = c[:, ::-1]
    if c[0, 0, 1] > c[-1, 0, 1]:
        c = c[::-1]
    return c


def line_rms(pts: np.ndarray) -> float:
    """RMS distance of grid points (rows x cols x 2) from lines fitted to each row and column."""
    res = []
    for line in [*pts, *pts.transpose(1, 0, 2)]:
        c = line - line.mean(0)
        res.append(c @ np.linalg.svd(c)[2][1])
    return float(np.sqrt(np.mean(np.concatenate(res) ** 2)))


def zbvideo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], capture_output=True,
                          text=True, timeout=180)


# -- calibration files of the models (each format's own layout) ----------------------------------
def kalibr_file(path: Path, model: str, intrinsics: list[float], size: tuple[int, int],
                dist_model: str = "none", dist: tuple[float, ...] = ()) -> Path:
    path.write_text(
        "cam0:\n  cam_overlaps: []\n"
        f"  camera_model: {model}\n  distortion_coeffs: {list(dist)}\n"
        f"  distortion_model: {dist_model}\n  intrinsics: {intrinsics}\n"
        f"  resolution: [{size[0]}, {size[1]}]\n  rostopic: /cam0/image_raw\n")
    return path


def ocam_file(path: Path, pol: list[float], xc: float, yc: float, cde: tuple[float, ...],
              size: tuple[int, int]) -> Path:
    path.write_text(
        "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). "
        f"These are used by cam2world\n\n{len(pol)} {' '.join(map(repr, pol))}\n\n"
        "#polynomial coefficients for the inverse mapping function (ocam_model.invpol in "
        "MATLAB). These are used by world2cam\n\n1 1.0\n\n"
        f'#center: "row" and "column", starting from 0 (C convention)\n\n{xc!r} {yc!r}\n\n'
        f'#affine parameters "c", "d", "e"\n\n{" ".join(map(repr, cde))}\n\n'
        f'#image size: "height" and "width"\n\n{size[1]} {size[0]}\n')
    return path


def opencv_file(path: Path, model: str, k: np.ndarray, dist: tuple[float, ...],
                size: tuple[int, int]) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", size[0])
    fs.write("image_height", size[1])
    fs.write("distortion_model", model)
    fs.write("camera_matrix", k)
    fs.write("distortion_coefficients", np.array(dist).reshape(1, -1))
    fs.release()
    return path


# Narrower versions of each model (frame corners < 90°) for λ = 1, and wide ones (> 180°).
DS_P = (-0.18, 0.59)
EUCM_P = (0.63, 1.05)
POLY_K = (1.0, -0.0941, 0.1421, -0.0212)  # WoodScape-like, normalised by k1
OCAM_POL = [-180.0, 0.0, 1.6e-3, -1.5e-6, 3.0e-9]
OCAM_CDE = (1.0004, 0.0012, -0.0009)


def narrow_case(name: str, tmp: Path) -> tuple[Path, Rays]:
    """A calibration file at 640×480 whose corners are at about 60-70° and its renderer."""
    cx, cy = 322.3, 237.6
    if name == "ds":
        f = 330.0
        return (kalibr_file(tmp / "ds.yaml", "ds", [*DS_P, f, f * 1.002, cx, cy], (W, H)),
                ds_rays(f, f * 1.002, cx, cy, *DS_P))
    if name == "eucm":
        f = 300.0
        return (kalibr_file(tmp / "eucm.yaml", "eucm", [*EUCM_P, f, f, cx, cy], (W, H)),
                eucm_rays(f, f, cx, cy, *EUCM_P))
    if name == "radial_poly":
        f = 290.0
        k = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        return (opencv_file(tmp / "poly.yml", "radial_poly", k, POLY_K, (W, H)),
                poly_rays(f, f, cx, cy, POLY_K, 2.5))
    pol = [-330.0, 0.0, 5.0e-4, -2.0e-7, 2.0e-10]
    return (ocam_file(tmp / "calib_results.txt", pol, cy, cx, OCAM_CDE, (W, H)),
            ocam_rays(pol, cy, cx, *OCAM_CDE))


MODELS = ("ds", "eucm", "ocam", "radial_poly")


@pytest.mark.parametrize("name", MODELS)
def test_board_rows_and_columns_are_straight_at_lambda_1(name: str, tmp_path: Path) -> None:
    calib, rays = narrow_case(name, tmp_path)
    lens = load_calibration(calib).lens
    assert lens.model.name == name
    assert 55 < math.degrees(lens.corner_theta()) < 89
    rot = cv2.Rodrigues(np.array([math.radians(8), math.radians(12), 0.0]))[0]
    img = render(rays, W, H, rot, np.array([0.0, 0.0, 1.0]), 0.16)
    src, out = tmp_path / "in.png", tmp_path / "out.png"
    cv2.imwrite(str(src), img)
    r = zbvideo("correct", str(src), "-o", str(out), "--lens", str(calib), "--lambda", "1",
                "--framing", "corners", "--interp", "cubic")
    assert r.returncode == 0, r.stderr
    fixed = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert line_rms(corners(img)) > 1.0  # the lens bends the board's lines by pixels ...
    assert line_rms(corners(fixed)) <= 0.1  # ... the correction makes them straight


def wide_case(name: str) -> tuple[Lens, Rays, int, int]:
    """A > 180° lens (its region of validity past 90°) on a 1024×512 picture and its renderer."""
    w, h = 1024, 512
    cx, cy = 511.5, 255.5
    if name == "ds":
        f = 160.0
        return Lens("ds", w, h, f, f, cx, cy, DS_P), ds_rays(f, f, cx, cy, *DS_P), w, h
    if name == "eucm":
        f = 150.0
        return (Lens("eucm", w, h, f, f, cx, cy, EUCM_P), eucm_rays(f, f, cx, cy, *EUCM_P), w,
                h)
    if name == "radial_poly":
        f = 200.0
        return (Lens("radial_poly", w, h, f, f, cx, cy, POLY_K),
                poly_rays(f, f, cx, cy, POLY_K, 2.5), w, h)
    lens = Lens("ocam", w, h, -OCAM_POL[0], -OCAM_POL[0], cx, cy, (*OCAM_CDE, *OCAM_POL))
    return lens, ocam_rays(OCAM_POL, cy, cx, *OCAM_CDE), w, h


@pytest.mark.parametrize("name", MODELS)
def test_board_seen_past_90_degrees_unprojects_to_straight_lines(name: str) -> None:
    # A perspective picture cannot show rays past 90°, so the > 180° part is checked on the
    # rays: a board centred 100° off the axis (behind the image plane) is rendered through
    # the wide lens, its corners found in the fisheye picture, unprojected with zbvideo's
    # lens and seen by a pinhole camera looking at the board: rows and columns straight.
    lens, rays, w, h = wide_case(name)
    assert math.degrees(lens.theta_limit) > 110
    ray, rot = facing(100.0, 0.0)
    img = render(rays, w, h, rot, ray, 0.05)
    c = corners(img)
    th, cp, sp = lens.unproject(c[..., 0], c[..., 1])
    assert np.degrees(th).max() > 105 and np.degrees(th).min() < 95
    d = np.stack([np.sin(th) * cp, np.sin(th) * sp, np.cos(th)], -1) @ rot
    # The pinhole's focal length: the fisheye's own pixels per radian at 100°.
    f = lens.fx * float(lens.model.radial_slope(np.array(math.radians(100.0))))
    flat = f * d[..., :2] / d[..., 2:]
    assert line_rms(c) > 0.5
    assert line_rms(flat) <= 0.1


WIDE_FRAMES = {  # 640x480 pictures spanning 190-230° across the diagonal
    "ds": Lens("ds", W, H, 185.0, 185.0, 319.5, 239.5, DS_P),
    "eucm": Lens("eucm", W, H, 215.0, 215.0, 319.5, 239.5, EUCM_P),
    "ocam": Lens("ocam", W, H, 180.0, 180.0, 319.5, 239.5, (*OCAM_CDE, *OCAM_POL)),
    "radial_poly": Lens("radial_poly", W, H, 200.0, 200.0, 319.5, 239.5, POLY_K),
}


@pytest.mark.parametrize("name", MODELS)
def test_wide_lens_corrects_at_lambda_0(name: str) -> None:
    lens = WIDE_FRAMES[name]
    w, h = lens.width, lens.height
    tf = ViewTransform(lens.camera(), LambdaField.constant(0.0), lens=lens)
    assert math.degrees(2 * tf.theta_max) > 190  # the picture spans more than 190°
    assert lens.fov_deg()["dfov"] > 190
    grid = build_grid(tf)
    ok = grid.valid if grid.valid is not None else np.ones(grid.map_x.shape, bool)
    assert ok.mean() > 0.6
    # Every shown sample is the lens's projection of that output pixel's ray.
    u, v = tf.source_coords(np.arange(0, w, 7.0), np.arange(0, h, 7.0))
    gx, gy = grid.map_x[::7, ::7], grid.map_y[::7, ::7]
    fin = np.isfinite(u) & ok[::7, ::7]
    assert np.abs(gx - u)[fin].max() < 1e-3 and np.abs(gy - v)[fin].max() < 1e-3


# -- round trips over the region of validity -------------------------------------------------------
def _model_lens(name: str, p: tuple[float, float], f: float) -> Lens:
    a, b = p
    if name == "ds":
        return Lens("ds", 800, 600, f, f * 1.01, 401.0, 297.0, (a * 1.6 - 0.8, b))
    if name == "eucm":
        return Lens("eucm", 800, 600, f, f * 1.01, 401.0, 297.0, (b, 0.3 + 2 * a))
    if name == "radial_poly":
        return Lens("radial_poly", 800, 600, f, f, 401.0, 297.0,
                    (1.0, 0.2 * a - 0.1, 0.1 * b - 0.05, -0.01 * a))
    return Lens("ocam", 800, 600, f, f, 401.0, 297.0,
                (1.0 + 0.01 * a, 0.01 * b - 0.005, 0.004 * a - 0.002, -f, 0.0,
                 (1.0 + 2 * b) / f, -0.5 * a / f**2, 0.1 * b / f**3))


@pytest.mark.parametrize("name", MODELS)
@settings(max_examples=60, deadline=None)
@given(p=st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99)),
       f=st.floats(100.0, 800.0), frac=st.floats(0.0, 0.999), psi=st.floats(-3.2, 3.2))
def test_project_unproject_round_trip(name: str, p: tuple[float, float], f: float,
                                      frac: float, psi: float) -> None:
    lens = _model_lens(name, p, f)
    # Rays up to 99.9 % of the validity limit, and image radii up to 20 focal lengths.
    top = lens.theta_limit
    rd_cap = 20.0
    if lens.rd_limit > rd_cap:
        top = float(lens.inverse_radial(np.array(rd_cap)))
    th = np.array([frac * top])
    u, v = lens.project(th, np.array([math.cos(psi)]), np.array([math.sin(psi)]))
    assert np.isfinite(u).all() and np.isfinite(v).all()
    th2, c2, s2 = lens.unproject(u, v)
    u2, v2 = lens.project(th2, c2, s2)
    assert float(np.hypot(u2 - u, v2 - v).max()) <= 1e-6
    assert abs(float(th2[0]) - float(th[0])) <= 1e-6 / (lens.fx * 1e-3 + 1.0)


# -- reference values ------------------------------------------------------------------------------
def test_double_sphere_and_eucm_match_the_papers_3d_formulas() -> None:
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(4000, 3))
    pts[:, 2] = np.abs(pts[:, 2]) * 0.8 - 0.3  # also rays behind the image plane
    th = np.arctan2(np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2])
    n = np.hypot(pts[:, 0], pts[:, 1])
    c, s = pts[:, 0] / n, pts[:, 1] / n
    k = (250.0, 252.0, 330.2, 241.7)
    ds = Lens("ds", 640, 480, *k, DS_P)
    ok = th < ds.theta_limit
    assert ok.mean() > 0.9
    u, v = ds.project(th, c, s)
    ref = ds_project(pts, *k, *DS_P)
    assert np.abs(np.stack([u, v], -1) - ref)[ok].max() < 1e-9
    assert np.isnan(u[~ok]).all()  # past the validity region: no pixel
    eu = Lens("eucm", 640, 480, *k, EUCM_P)
    ok = th < eu.theta_limit
    u, v = eu.project(th, c, s)
    assert np.abs(np.stack([u, v], -1) - eucm_project(pts, *k, *EUCM_P))[ok].max() < 1e-9
    assert np.isnan(u[~ok]).all()


def test_special_cases_reduce_to_known_projections() -> None:
    th = np.linspace(0.0, 1.4, 50)
    from zbvideo.geometry.lens import model_class
    ds, eucm, poly = model_class("ds"), model_class("eucm"), model_class("radial_poly")
    # DS with ξ = 0, α = ½ is stereographic; α = 0, ξ = 0 the pinhole.
    assert np.allclose(ds((0.0, 0.5)).radial(th), 2 * np.tan(th / 2), rtol=1e-14, atol=0)
    assert np.allclose(ds((0.0, 0.0)).radial(th), np.tan(th), rtol=1e-14, atol=0)
    # EUCM with β = 1 is the unified model: ξ = α/(1-α), focal length scaled by 1-α; and
    # DS with α = 0 is the unified model too (slope 1/(1+ξ) on the axis).
    a = 0.6
    xi = a / (1 - a)
    ucm = np.sin(th) / (xi + np.cos(th))
    assert np.allclose(eucm((a, 1.0)).radial(th), ucm / (1 - a), rtol=1e-13)
    assert np.allclose(ds((xi, 0.0)).radial(th), ucm, rtol=1e-13)
    assert float(ds((xi, 0.0)).radial_slope(np.array(0.0))) == pytest.approx(1 / (1 + xi))
    # The θ-polynomial with odd terms only is Kannala–Brandt.
    kb = model_class("fisheye")((0.05, -0.01, 0.002, -0.0003))
    p = poly((1.0, 0.0, 0.05, 0.0, -0.01, 0.0, 0.002, 0.0, -0.0003))
    assert np.allclose(p.radial(th), kb.radial(th), rtol=1e-14)
    assert p.theta_limit == pytest.approx(kb.theta_limit, rel=1e-9)


def test_validity_limits_are_the_papers() -> None:
    from zbvideo.geometry.lens import model_class
    xi, al = DS_P
    w1 = (1 - al) / al
    w2 = (w1 + xi) / math.sqrt(2 * w1 * xi + xi * xi + 1)
    ds = model_class("ds")(DS_P)
    assert ds.theta_limit == pytest.approx(math.acos(-w2), rel=1e-8)
    assert ds.rd_limit <= 1 / math.sqrt(2 * al - 1) + 1e-9
    al, be = EUCM_P
    w = (1 - al) / al
    eu = model_class("eucm")(EUCM_P)
    assert eu.theta_limit == pytest.approx(math.pi / 2 + math.atan(w * math.sqrt(be)
                                                                   / math.sqrt(1 - w * w)),
                                           rel=1e-8)
    assert eu.rd_limit == pytest.approx(1 / math.sqrt((2 * al - 1) * be), rel=1e-6)
    # Past the limit the formulas still give radii inside the picture (they fold back: a
    # picture built from them would wrap); the lens gives no pixel there instead.
    lens = Lens("ds", 640, 480, 200.0, 200.0, 319.5, 239.5, DS_P)
    beyond = np.linspace(ds.theta_limit + 0.01, 3.1, 20)
    folded = ds.radial(beyond)
    assert np.all(np.isfinite(folded)) and np.all(np.diff(folded) < 0)
    assert np.all(folded <= 1 / math.sqrt(2 * DS_P[1] - 1))
    u, _ = lens.project(beyond, np.ones(20), np.zeros(20))
    assert np.isnan(u).all()
    # Pixels past the image radius of the limit have no ray.
    th, _, _ = lens.unproject(np.array([319.5 + 200.0 * ds.rd_limit * 1.001]), np.array([239.5]))
    assert np.isnan(th).all()


def test_pixels_past_the_validity_region_are_filled_not_wrapped() -> None:
    # λ = 0 zoomed out: the output shows rays up to far past the lens's limit (125.6°).
    lens = Lens("ds", 400, 300, 110.0, 110.0, 199.5, 149.5, DS_P)
    tf = ViewTransform(lens.camera(), LambdaField.constant(0.0), lens=lens, zoom_scale=0.5)
    grid = build_grid(tf)
    assert grid.valid is not None
    xs, ys = np.arange(400.0), np.arange(300.0)
    u, _ = tf.source_coords(xs, ys)
    # Each output pixel's ray angle (Equation 1's inverse).
    from zbvideo.geometry.projection import inverse_theta
    p, q = tf.canvas_coords(xs, ys)
    cam = tf.camera
    rho = tf.zoom / tf.R * np.hypot(((p - cam.cx) / cam.fx)[None, :],
                                    ((q - cam.cy) / cam.fy)[:, None])
    theta = inverse_theta(rho, np.zeros(()), tf.theta_max)
    past = theta > lens.theta_limit
    assert past.sum() > 1000
    assert not grid.valid[past].any()  # filled ...
    assert np.isnan(u[past]).all()  # ... because the exact map has no source there
    # Elsewhere the grid shows exactly the pixels whose ray the lens sees inside the frame.
    assert (grid.valid == np.isfinite(u)).mean() > 0.995
    assert grid.valid.mean() > 0.1


# -- the real public calibrations (tests/fixtures/lenses/README.md) -------------------------------
def test_real_kalibr_camchain_reads_and_straightens(tmp_path: Path) -> None:
    # Kalibr's own sample output, ethz-asl/kalibr working_directory/camchain-camera.yaml
    # (BSD-3-Clause): a 640x480 pinhole-equidistant camera.
    path = FIX / "kalibr_camchain_pinhole_equi.yaml"
    lens = load_calibration(path).lens
    assert lens.model.name == "fisheye" and (lens.width, lens.height) == (640, 480)
    assert (lens.fx, lens.fy, lens.cx, lens.cy) == (277.95596230891084, 278.4167467580337,
                                                    315.5269754313737, 244.46893770533453)
    k = np.array([[lens.fx, 0, lens.cx], [0, lens.fy, lens.cy], [0, 0, 1.0]])
    dist = np.array(lens.coeffs)

    def rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:  # OpenCV's own fisheye model
        pts = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        und = cv2.fisheye.undistortPoints(pts, k, dist, criteria=crit).reshape(-1, 2)
        return np.concatenate([und, np.ones((und.shape[0], 1))], 1).reshape(*u.shape, 3)

    rot = cv2.Rodrigues(np.array([math.radians(8), math.radians(12), 0.0]))[0]
    img = render(rays, 640, 480, rot, np.array([0.0, 0.0, 1.0]), 0.16)
    src, out = tmp_path / "in.png", tmp_path / "out.png"
    cv2.imwrite(str(src), img)
    r = zbvideo("correct", str(src), "-o", str(out), "--lens", str(path), "--lambda", "1",
                "--framing", "corners", "--interp", "cubic")
    assert r.returncode == 0, r.stderr
    assert line_rms(corners(img)) > 1.0
    assert line_rms(corners(cv2.imread(str(out), cv2.IMREAD_GRAYSCALE))) <= 0.1


def test_real_ocamcalib_file_matches_its_own_inverse_polynomial(tmp_path: Path) -> None:
    # An OCamCalib 3 calib_results.txt published in ches00/360-SL-Metasurface (640x400
    # fisheye reaching past 180°); the file's world2cam (its inverse polynomial, a fit)
    # agrees with zbvideo's exact inverse of the direct polynomial to its fit accuracy.
    path = FIX / "ocamcalib_calib_results.txt"
    lens = load_calibration(path).lens
    assert lens.model.name == "ocam" and (lens.width, lens.height) == (640, 400)
    assert (lens.cx, lens.cy) == (320.450876, 199.772421)  # column, row
    assert lens.fov_deg()["hfov"] > 190
    invpol = [266.128731, 140.429458, -8.116038, 24.186340, 7.952007, -2.508722, 8.587325,
              6.530621, -2.919406, -3.251640, -0.658070]
    rng = np.random.default_rng(5)
    u = rng.uniform(-0.5, 639.5, 5000)
    v = rng.uniform(-0.5, 399.5, 5000)
    th, c, s = lens.unproject(u, v)
    d = np.stack([np.sin(th) * c, np.sin(th) * s, np.cos(th)], -1)
    uv = ocam_world2cam(d, invpol, 199.772421, 320.450876, 1.000124, -0.000228, -0.000155)
    assert np.hypot(uv[:, 0] - u, uv[:, 1] - v).max() < 0.01
    # cam2world (the file's direct polynomial, transcribed) gives the same rays to 1e-12.
    ref = ocam_rays([-1.890172e+02, 0.0, 2.564080e-03, -5.912461e-06, 2.369445e-08],
                    199.772421, 320.450876, 1.000124, -0.000228, -0.000155)(u, v)
    ref /= np.linalg.norm(ref, axis=-1, keepdims=True)
    assert np.abs(ref - d).max() < 1e-12
    # Applied to a picture of its size: λ = 0 (the picture spans more than 180°).
    img = tmp_path / "in.png"
    cv2.imwrite(str(img), np.full((400, 640, 3), 90, np.uint8))
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", str(path), "--lambda", "0")
    assert r.returncode == 0, r.stderr
    assert cv2.imread(str(out)).shape == (400, 640, 3)


def test_real_ros_camera_info_matches_opencv(tmp_path: Path) -> None:
    # ros-perception/image_common camera_info_manager/test/test_calibration.yaml (BSD-3).
    path = FIX / "ros_camera_info.yaml"
    lens = load_calibration(path).lens
    assert lens.model.name == "radtan" and lens.coeffs == (-1.04482, 1.59252, -0.0196308,
                                                           0.0287906, 0.0)
    k = np.array([[1168.68, 0, 295.015], [0, 1169.01, 252.247], [0, 0, 1.0]])
    rng = np.random.default_rng(2)
    pts = np.stack([rng.uniform(0, 639, 500), rng.uniform(0, 479, 500)], 1)
    th, c, s = lens.unproject(pts[:, 0], pts[:, 1])
    proj, _ = cv2.projectPoints(np.stack([np.tan(th) * c, np.tan(th) * s, np.ones(500)], 1),
                                np.zeros(3), np.zeros(3), k, np.array(lens.coeffs))
    assert np.abs(proj.reshape(-1, 2) - pts).max() < 1e-6
    img = tmp_path / "in.png"
    cv2.imwrite(str(img), np.full((480, 640, 3), 90, np.uint8))
    r = zbvideo("correct", str(img), "-o", str(tmp_path / "o.png"), "--lens", str(path),
                "--lambda", "1")
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("name", MODELS)
def test_grid_matches_the_exact_map(name: str) -> None:
    # The radial table path (rd odd in θ: ds, eucm) and the per-pixel one (even terms in θ:
    # radial_poly, this ocam polynomial; affine terms) both agree with the exact map.
    from zbvideo.maps.static import max_grid_error
    lens = Lens(name, W, H, *{"ds": (330.0, 330.0), "eucm": (300.0, 300.0),
                              "radial_poly": (290.0, 290.0), "ocam": (330.0, 330.0)}[name],
                322.3, 237.6,
                {"ds": DS_P, "eucm": EUCM_P, "radial_poly": POLY_K,
                 "ocam": (*OCAM_CDE, -330.0, 0.0, 5.0e-4, -2.0e-7, 2.0e-10)}[name])
    assert lens.model.odd_in_theta == (name in ("ds", "eucm"))
    tf = ViewTransform(lens.camera(), LambdaField.constant(0.5), lens=lens)
    assert max_grid_error(tf, build_grid(tf), rows=7) < 1.5e-4
