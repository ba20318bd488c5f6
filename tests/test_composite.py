"""One composite grid: Equation 1 inverse → ray → real lens, in a single remap.

A checkerboard plane is rendered through a known Kannala–Brandt lens (rays of
each supersample from OpenCV's own ``cv2.fisheye.undistortPoints``, so the
picture does not depend on zbvideo's lens code), then corrected with the
``zbvideo`` command.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import GeometryError
from zbvideo.geometry.lens import Calibration, Lens
from zbvideo.geometry.projection import LambdaField, inverse_theta
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.maps.static import build_grid, max_grid_error
from zbvideo.settings import Correction
from zbvideo.warp import Interp, remap_plane

W, H = 640, 480
K = np.array([[400.0, 0.0, 319.5], [0.0, 400.0, 239.5], [0.0, 0.0, 1.0]])
D = np.array([0.05, 0.02, -0.01, 0.002])
LENS = Lens("fisheye", W, H, K[0, 0], K[1, 1], K[0, 2], K[1, 2], tuple(D))

# The board: 10 x 7 squares of 0.16 (9 x 6 inner corners) with a one-square white
# margin, on a plane 1 unit in front of the camera, turned 12° about y and 8° about x.
SQ, NX, NY = 0.16, 10, 7
ROT = cv2.Rodrigues(np.array([math.radians(8), math.radians(12), 0.0]))[0]
E1, E2, NORMAL = ROT[:, 0], ROT[:, 1], ROT[:, 2]
ORIGIN = np.array([0.0, 0.0, 1.0]) - (NX / 2 * SQ) * E1 - (NY / 2 * SQ) * E2


def board_value(d: np.ndarray) -> np.ndarray:
    """Grey level seen along rays ``d`` (..., 3): checker, white margin, grey outside."""
    t = (ORIGIN @ NORMAL) / (d @ NORMAL)
    p = t[..., None] * d - ORIGIN
    a, b = p @ E1 / SQ, p @ E2 / SQ
    checker = ((np.floor(a) + np.floor(b)) % 2 == 0)
    val = np.where(checker, 30.0, 225.0)
    inside = (a >= 0) & (a < NX) & (b >= 0) & (b < NY)
    margin = (a >= -1) & (a < NX + 1) & (b >= -1) & (b < NY + 1)
    return np.where(inside, val, np.where(margin, 225.0, 128.0))


def render(rays_of, width: int, height: int, ss: int = 3) -> np.ndarray:
    """Supersampled render: ``rays_of(u, v)`` gives unit-z rays (N, 3) for pixel positions."""
    off = (np.arange(ss) + 0.5) / ss - 0.5
    acc = np.zeros((height, width))
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float64)
    for dy in off:
        for dx in off:
            d = rays_of((uu + dx).ravel(), (vv + dy).ravel()).reshape(height, width, 3)
            acc += board_value(d)
    return np.clip(np.rint(acc / ss**2), 0, 255).astype(np.uint8)


def fisheye_rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    pts = np.stack([u, v], 1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    und = cv2.fisheye.undistortPoints(pts, K, D, criteria=crit).reshape(-1, 2)
    return np.concatenate([und, np.ones((und.shape[0], 1))], 1)


@pytest.fixture(scope="module")
def fisheye_board() -> np.ndarray:
    return render(fisheye_rays, W, H)


@pytest.fixture(scope="module")
def lens_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lens") / "calib.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write("distortion_model", "fisheye")
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", D.reshape(1, 4))
    fs.release()
    return path


def zbvideo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], capture_output=True,
                          text=True, timeout=120)


def perspective_matrix(tf: ViewTransform) -> np.ndarray:
    """The λ = 1 canvas as a pinhole camera: focal ``f · R_c / tan Θ``, same principal point."""
    s = tf.R / math.tan(tf.theta_max)
    return np.array([[K[0, 0] * s, 0, K[0, 2]], [0, K[1, 1] * s, K[1, 2]], [0, 0, 1.0]])


def line_rms(corners: np.ndarray) -> float:
    """RMS distance of the corners (rows x cols x 2) from lines fitted to each row and column."""
    res = []
    for line in [*corners, *corners.transpose(1, 0, 2)]:
        c = line - line.mean(0)
        _, _, vt = np.linalg.svd(c)
        res.append(c @ vt[1])  # distance along the normal of the best-fit line
    return float(np.sqrt(np.mean(np.concatenate(res) ** 2)))


def find_corners(img: np.ndarray) -> np.ndarray:
    ok, c = cv2.findChessboardCornersSB(img, (NX - 1, NY - 1), flags=cv2.CALIB_CB_ACCURACY)
    assert ok, "board not found"
    c = c.reshape(NY - 1, NX - 1, 2).astype(np.float64)
    if c[0, 0, 0] > c[0, -1, 0]:  # same orientation for every picture
        c = c[:, ::-1]
    if c[0, 0, 1] > c[-1, 0, 1]:
        c = c[::-1]
    return c


def test_straight_lines_after_lens_correction_lambda_1(fisheye_board: np.ndarray,
                                                       lens_file: Path, tmp_path: Path) -> None:
    src = tmp_path / "fish.png"
    out = tmp_path / "out.png"
    cv2.imwrite(str(src), fisheye_board)
    # corners framing: the λ = 1 canvas is then the pinhole camera perspective_matrix gives.
    r = zbvideo("correct", str(src), "-o", str(out), "--lens", str(lens_file), "--lambda", "1",
                "--interp", "cubic", "--framing", "corners")
    assert r.returncode == 0, r.stderr
    fixed = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    bent = line_rms(find_corners(fisheye_board))
    straight = line_rms(find_corners(fixed))
    assert bent > 1.0  # the fisheye picture bends the board's lines by pixels ...
    assert straight <= 0.1  # ... the corrected one keeps them straight

    # Agreement with OpenCV's own fisheye undistortion of the same picture, same geometry.
    tf = Correction(lens=Calibration(LENS), lam=LambdaField.constant(1.0),
                    framing=Framing.CORNERS).transform(W, H)
    ref = cv2.fisheye.undistortImage(fisheye_board, K, D, Knew=perspective_matrix(tf),
                                     new_size=(W, H))
    d = np.hypot(*(find_corners(ref) - find_corners(fixed)).reshape(-1, 2).T)
    assert d.mean() < 0.05
    assert line_rms(find_corners(ref)) <= 0.1


def test_lambda_1_grid_equals_cv2_fisheye_undistort_map() -> None:
    tf = ViewTransform(LENS.camera(), LambdaField.constant(1.0), lens=LENS)
    grid = build_grid(tf)
    mx, my = cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), perspective_matrix(tf),
                                                 (W, H), cv2.CV_32FC1)
    ok = grid.valid if grid.valid is not None else np.ones((H, W), bool)
    assert ok.mean() > 0.75  # λ = 1 with corner framing leaves the edge middles empty
    err = np.hypot(grid.map_x - mx, grid.map_y - my)[ok]
    assert err.max() < 2e-3


@pytest.mark.parametrize("lam", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("framing", list(Framing))
def test_radial_table_grid_matches_exact_map(lam: float, framing: Framing) -> None:
    tf = ViewTransform(LENS.camera(), LambdaField.constant(lam), framing, lens=LENS)
    grid = build_grid(tf)
    # float32 maps of coordinates < 1024 resolve to 6e-5 px per axis.
    assert max_grid_error(tf, grid, rows=7) < 1.5e-4


def test_per_angle_lambda_and_tangential_lens_use_exact_maps() -> None:
    rt = Lens("radtan", 320, 240, 200.0, 201.0, 160.2, 119.1, (-0.25, 0.07, 0.0012, -0.0009))
    for lens, lam in ((rt, LambdaField.constant(0.3)), (LENS, LambdaField.parse("0:0,90:1"))):
        tf = ViewTransform(lens.camera(), lam, lens=lens)
        grid = build_grid(tf)
        assert max_grid_error(tf, grid, rows=5) < 1.5e-4
        # No output pixel asks for a ray beyond Θ, the lens's farthest corner ray; with the
        # radial lens the output's farthest corner shows exactly that ray.
        u, v = tf.source_coords(np.array([-0.5, tf.width - 0.5]),
                                np.array([-0.5, tf.height - 0.5]))
        th, _, _ = lens.unproject(u[np.isfinite(u)], v[np.isfinite(v)])
        assert th.max() <= tf.theta_max + 1e-12
        if lens.is_radial:
            assert th.max() == pytest.approx(tf.theta_max, abs=1e-9)


def ground_truth(tf: ViewTransform, lam: float) -> np.ndarray:
    """The corrected picture rendered directly: output pixel → Eq. 1 inverse → ray → board."""
    cam = tf.camera
    k = tf.zoom / tf.R

    def rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        x, y = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
        r = np.hypot(x, y)
        th = inverse_theta(k * r, lam, tf.theta_max)
        s = np.tan(th) / np.where(r > 0, r, 1.0)
        return np.stack([x * s, y * s, np.ones_like(x)], 1)

    return render(rays, tf.width, tf.height)


def test_one_composite_pass_is_sharper_than_two(fisheye_board: np.ndarray) -> None:
    lam = 0.5
    tf = ViewTransform(LENS.camera(), LambdaField.constant(lam), lens=LENS)
    one = remap_plane(fisheye_board, build_grid(tf), Interp.LINEAR)
    # Two passes: OpenCV's fisheye undistortion to the λ = 1 perspective picture, then the
    # pinhole Zorin–Barr correction of that picture (same total geometry).
    kn = perspective_matrix(tf)
    persp = cv2.fisheye.undistortImage(fisheye_board, K, D, Knew=kn, new_size=(W, H))
    from zbvideo.geometry.camera import Camera

    tf2 = ViewTransform(Camera(W, H, kn[0, 0], kn[1, 1], kn[0, 2], kn[1, 2]),
                        LambdaField.constant(lam))
    assert tf2.theta_max == pytest.approx(tf.theta_max, abs=1e-12)
    two = remap_plane(persp, build_grid(tf2), Interp.LINEAR)
    truth = ground_truth(tf, lam).astype(np.float64)
    # Compare on the board (where every pixel is shown by both).
    board = cv2.erode((np.abs(truth - 128) > 1).astype(np.uint8), np.ones((9, 9))) > 0
    board &= (one > 0) & (two > 0)
    assert board.sum() > 20000

    def grad_energy(img: np.ndarray) -> float:
        g = img.astype(np.float64)
        gx, gy = cv2.Sobel(g, cv2.CV_64F, 1, 0), cv2.Sobel(g, cv2.CV_64F, 0, 1)
        return float((gx**2 + gy**2)[board].mean())

    rms_one = float(np.sqrt(((one - truth) ** 2)[board].mean()))
    rms_two = float(np.sqrt(((two - truth) ** 2)[board].mean()))
    assert grad_energy(one) >= grad_energy(two)
    assert rms_one < rms_two


def test_fisheye_past_180_degrees_takes_only_lambda_0(tmp_path: Path) -> None:
    # Equidistant 220° across the diagonal: corner θ = 110°.
    half_diag = math.hypot(200, 150)
    f = half_diag / math.radians(110)
    lens = Lens("equidistant", 400, 300, f, f, 199.5, 149.5)
    assert math.degrees(lens.corner_theta()) == pytest.approx(110.0, abs=1e-9)
    assert lens.fov_deg()["dfov"] == pytest.approx(220.0, abs=1e-9)
    assert lens.fov_deg()["hfov"] == pytest.approx(220.0 * 200 / half_diag, abs=1e-9)
    tf = ViewTransform(lens.camera(), LambdaField.constant(0.0), lens=lens)
    grid = build_grid(tf)
    assert max_grid_error(tf, grid, rows=5) < 1.5e-4
    # Corner framing: the output corner shows the input corner.
    u, v = tf.source_coords(np.array([-0.5]), np.array([-0.5]))
    assert (u[0, 0], v[0, 0]) == pytest.approx((-0.5, -0.5), abs=1e-9)
    with pytest.raises(GeometryError, match="only lambda 0"):
        ViewTransform(lens.camera(), LambdaField.constant(0.2), lens=lens)
    # The same through the command line: exit status 2, one line, nothing written.
    lens_file = tmp_path / "wide.json"
    lens_file.write_text(
        '{"camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d", '
        f'"data": [{f!r}, 0, 199.5, 0, {f!r}, 149.5, 0, 0, 1]}}, '
        '"distortion_coefficients": [0, 0, 0, 0], "distortion_model": "fisheye", '
        '"image_width": 400, "image_height": 300}'
    )
    img = tmp_path / "in.png"
    cv2.imwrite(str(img), np.full((300, 400), 100, np.uint8))
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", str(lens_file), "--lambda", "0.2")
    assert r.returncode == 2
    assert "only lambda 0" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    r = zbvideo("correct", str(img), "-o", str(out), "--lens", str(lens_file), "--lambda", "0")
    assert r.returncode == 0, r.stderr
    assert cv2.imread(str(out)).shape == (300, 400, 3)


def test_lens_and_a_focal_length_conflict(lens_file: Path, tmp_path: Path) -> None:
    img = tmp_path / "in.png"
    cv2.imwrite(str(img), np.zeros((H, W), np.uint8))
    r = zbvideo("correct", str(img), "-o", str(tmp_path / "o.png"), "--lens", str(lens_file),
                "--hfov", "120")
    assert r.returncode == 2 and "--lens" in r.stderr
    r = zbvideo("correct", str(img), "-o", str(tmp_path / "o.png"), "--lens-model", "fisheye",
                "--hfov", "120")
    assert r.returncode == 2 and "--lens-model needs --lens" in r.stderr


def test_describe_reports_the_lens_fields_of_view() -> None:
    tf = ViewTransform(LENS.camera(), LambdaField.constant(0.0), lens=LENS)
    d = tf.describe()
    assert d["hfov_deg"] == pytest.approx(LENS.fov_deg()["hfov"])
    assert d["theta_max_deg"] == pytest.approx(math.degrees(LENS.corner_theta()))
    assert d["lens"]["model"] == "fisheye"


def test_video_through_the_lens_matches_the_grid(tmp_path: Path, lens_file: Path) -> None:
    import av

    rng = np.random.default_rng(5)
    luma = [cv2.GaussianBlur(rng.integers(0, 255, (H, W), dtype=np.uint8), (5, 5), 1.5)
            for _ in range(2)]
    src = tmp_path / "in.mkv"
    with av.open(str(src), "w") as c:
        s = c.add_stream("ffv1", rate=25)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        for y in luma:
            f = av.VideoFrame(W, H, "yuv420p")
            f.planes[0].update(y.tobytes())
            f.planes[1].update(np.full((H // 2, W // 2), 128, np.uint8).tobytes())
            f.planes[2].update(np.full((H // 2, W // 2), 128, np.uint8).tobytes())
            for p in s.encode(f):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    out = tmp_path / "out.mkv"
    # corners framing, which leaves part of the edges empty (the default, fill, leaves none).
    r = zbvideo("correct", str(src), "-o", str(out), "--lens", str(lens_file), "--lambda", "0.4",
                "--interp", "nearest", "--codec", "ffv1", "--quiet", "--framing", "corners")
    assert r.returncode == 0, r.stderr
    tf = Correction(lens=Calibration(LENS), lam=LambdaField.constant(0.4),
                    framing=Framing.CORNERS).transform(W, H)
    grid = build_grid(tf)
    with av.open(str(out)) as c:
        frames = [f.to_ndarray(format="gray") if f.format.name != "yuv420p"
                  else np.frombuffer(f.planes[0], np.uint8).reshape(H, -1)[:, :W]
                  for f in c.decode(video=0)]
    assert len(frames) == 2
    for y, got in zip(luma, frames, strict=True):
        want = remap_plane(y, grid, Interp.NEAREST)
        ok = grid.valid
        assert ok is not None and 0.5 < ok.mean() < 1.0
        # Shown pixels: the composite grid (fixed-point maps may round a rare tie apart).
        assert (got == want)[ok].mean() > 0.999
        # Empty pixels: video black.
        assert np.all(got[~ok] == 16)


@pytest.mark.parametrize("lam", [0.0, 0.6, 1.0])
def test_fill_framing_leaves_no_empty_pixel(lam: float) -> None:
    lf = LambdaField.constant(lam)
    corners = build_grid(ViewTransform(LENS.camera(), lf, lens=LENS))
    assert corners.valid is not None and not corners.valid.all()  # barrel outline bows in
    tf = ViewTransform(LENS.camera(), lf, Framing.FILL, lens=LENS)
    assert 0.5 < tf.zoom < 1.0
    assert build_grid(tf).valid is None
    # ... and it is the widest such view (to the half pixel between rim edge and centre):
    # 1 % wider leaves pixels empty.
    wider = ViewTransform(LENS.camera(), lf, Framing.FILL, zoom_scale=0.99, lens=LENS)
    assert build_grid(wider).valid is not None
    # For a perspective picture, fill is the paper's corner condition.
    from zbvideo.geometry.camera import Camera

    cam = Camera.from_hfov(W, H, 110.0)
    assert ViewTransform(cam, lf, Framing.FILL).zoom == pytest.approx(1.0, abs=1e-8)


TANGENTIAL = Lens("radtan", 320, 240, 200.0, 201.0, 160.2, 119.1, (-0.25, 0.07, 0.0012, -0.0009))


@settings(max_examples=60, deadline=None)
@given(
    which=st.sampled_from(["kb", "tangential"]),
    lam=st.sampled_from([0.0, 0.35, 1.0]),
    framing=st.sampled_from(list(Framing)),
    fu=st.floats(0.02, 0.98),
    fv=st.floats(0.02, 0.98),
)
def test_forward_then_source_is_identity(which: str, lam: float, framing: Framing, fu: float,
                                         fv: float) -> None:
    lens = LENS if which == "kb" else TANGENTIAL
    tf = ViewTransform(lens.camera(), LambdaField.constant(lam), framing, lens=lens)
    u, v = fu * (lens.width - 1), fv * (lens.height - 1)
    i, j = tf.forward(np.array([u]), np.array([v]))
    su, sv = tf.source_coords(i, j)
    assert (su[0, 0], sv[0, 0]) == pytest.approx((u, v), abs=1e-7)
