"""``correct --mu`` (λ chosen from the trade-off μ) and ``--profile optimal`` (the minimax map)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from zbvideo.geometry.camera import Camera, CameraSpec
from zbvideo.geometry.distortion import map_errors
from zbvideo.geometry.functionals import Picture
from zbvideo.geometry.optimal import eq1_minimax
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.tradeoff import lambda_for_camera
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.static import build_grid, max_grid_error
from zbvideo.settings import Correction, apply_grid, optimal_profile_cached
from zbvideo.warp import Interp

#: The optimal-profile camera: 120° hfov, 4:3 (the solve takes ~15 s here; once per module).
W, H, HFOV, MU = 96, 72, 120.0, 0.5


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.fixture()
def still(tmp_path: Path, textured_bgr: np.ndarray) -> Path:
    p = tmp_path / "wide.png"
    assert cv2.imwrite(str(p), textured_bgr)
    return p


# -- --mu -------------------------------------------------------------------------------


def test_mu_chooses_lambda_for_the_camera() -> None:
    for mu in (0.0, 0.3, 0.5, 1.0):
        corr = Correction(camera=CameraSpec(hfov=110.0), mu=mu)
        tf = corr.transform(160, 90)
        cam = Camera.from_hfov(160, 90, 110.0)
        assert tf.lam.is_constant
        assert tf.lam.values[0] == lambda_for_camera(mu, cam)
        assert corr.describe(tf)["mu"] == mu
    # The end points are exact: μ = 0 ignores K (stereographic), μ = 1 ignores D (perspective).
    assert Correction(camera=CameraSpec(hfov=110.0), mu=0.0).transform(160, 90).lam.values[0] == 0
    assert Correction(camera=CameraSpec(hfov=110.0), mu=1.0).transform(160, 90).lam.values[0] == 1


def test_mu_end_points_through_the_cli(still: Path, run_cli: object) -> None:
    d = still.parent
    r1 = run_cli("correct", still, "-o", d / "mu1.png", "--hfov", "120", "--mu", "1",  # type: ignore[operator]
                 "--json")
    assert r1.returncode == 0, r1.stderr
    s1 = json.loads(r1.stdout)
    assert (s1["lambda"], s1["mu"], s1["profile"]) == ("1", 1.0, "eq1")
    # λ = 1 with corner framing is the identity map: the picture comes back unchanged.
    src = cv2.imread(str(still), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(cv2.imread(str(d / "mu1.png"), cv2.IMREAD_UNCHANGED), src)
    r0 = run_cli("correct", still, "-o", d / "mu0.png", "--hfov", "120", "--mu", "0",  # type: ignore[operator]
                 "--json")
    assert r0.returncode == 0, r0.stderr
    assert (json.loads(r0.stdout)["lambda"], json.loads(r0.stdout)["mu"]) == ("0", 0.0)
    r = run_cli("correct", still, "-o", d / "lam0.png", "--hfov", "120", "--lambda", "0")  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    assert (d / "mu0.png").read_bytes() == (d / "lam0.png").read_bytes()


def test_mu_between_gives_the_pixels_of_its_lambda(still: Path, run_main: object) -> None:
    d = still.parent
    h, w = cv2.imread(str(still)).shape[:2]
    lam = lambda_for_camera(0.5, Camera.from_hfov(w, h, 120.0))
    assert 0.0 < lam < 1.0
    r = run_main("correct", still, "-o", d / "mu.png", "--hfov", "120", "--mu", "0.5",  # type: ignore[operator]
                 "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["lambda"] == LambdaField.constant(lam).describe() and s["mu"] == 0.5
    r = run_main("correct", still, "-o", d / "lam.png", "--hfov", "120", "--lambda", repr(lam))  # type: ignore[operator]
    assert r.returncode == 0, r.stderr
    assert (d / "mu.png").read_bytes() == (d / "lam.png").read_bytes()


@pytest.mark.parametrize("flags, needle", [
    (["--mu", "0.5", "--lambda", "0.3"], "--mu chooses λ"),
    (["--mu", "0.5", "--lambda-at", "0:0,180:1"], "--mu chooses λ"),
    (["--mu", "1.5"], "outside [0, 1]"),
    (["--mu", "nan"], "outside [0, 1]"),
    (["--profile", "optimal"], "give --mu"),
])
def test_bad_mu_and_profile_flags_fail_cleanly(still: Path, run_main: object, flags: list[str],
                                               needle: str) -> None:
    d = still.parent
    before = snapshot(d)
    r = run_main("correct", still, "-o", d / "out.png", "--hfov", "120", *flags)  # type: ignore[operator]
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr
    assert snapshot(d) == before  # nothing written, the input untouched


def test_mu_with_keyframes_is_refused(tmp_path: Path, run_main: object) -> None:
    kf = tmp_path / "k.toml"
    kf.write_text("[[key]]\ntime = 0\nlambda = 0.5\n")
    r = run_main("correct", tmp_path / "clip.mp4", "-o", tmp_path / "o.mp4", "--hfov", "120",  # type: ignore[operator]
                 "--mu", "0.5", "--keyframes", kf)
    assert r.returncode == 2 and "--mu chooses λ" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.toml"]


def test_optimal_profile_with_a_lens_is_refused() -> None:
    from zbvideo.errors import InvalidArgumentError
    from zbvideo.io.calibration import load_calibration

    lens = load_calibration(Path(__file__).parent / "fixtures" / "lenses"
                            / "GoPro_HERO9_Black_Wide_16by9.json")
    with pytest.raises(InvalidArgumentError, match="--lens"):
        Correction(lens=lens, mu=0.5, profile="optimal")
    # --mu alone works with a lens: λ for the disc of the corner ray's angle.
    tf = Correction(lens=lens, mu=0.5).transform(240, 135)
    assert 0.0 < tf.lam.values[0] < 1.0


# -- --profile optimal -------------------------------------------------------------------


@pytest.fixture(scope="module")
def optimal_tf() -> ViewTransform:
    """The optimal-profile transform of the test camera (solved once; cached per (R, μ))."""
    return Correction(camera=CameraSpec(hfov=HFOV), mu=MU, profile="optimal").transform(W, H)


def _sup_f(tf: ViewTransform, mu: float) -> float:
    """Largest pointwise μK + (1-μ)D of the transform's actual map over the picture.

    ``T_plane`` is read off :meth:`ViewTransform.forward` (output pixels, which are canvas
    pixels here: no crop, output at the input's size, zoom 1), normalised so that ρ(R) = 1,
    and K, D come from finite differences of the general definitions (not the radial
    closed forms the solver used).
    """
    cam = tf.camera

    def t_map(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i, j = tf.forward(cam.cx + cam.fx * x, cam.cy + cam.fy * y)
        return (i - cam.cx) / cam.fx / tf.R, (j - cam.cy) / cam.fy / tf.R

    x, y = Picture.from_camera(cam).boundary_lattice(41)
    keep = np.hypot(x, y) > 1e-3  # the principal point: both errors are 0 there
    k, d = map_errors(t_map, x[keep], y[keep])
    return float(np.max(mu * k + (1.0 - mu) * d))


def test_optimal_profile_keeps_the_corners(optimal_tf: ViewTransform) -> None:
    tf = optimal_tf
    assert tf.profile is not None and tf.profile.coeffs  # a real correction of Equation 1
    assert tf.profile.rho(tf.R) == pytest.approx(1.0, abs=1e-14)
    # Corner framing, ρ(R) = 1: the output's corners (pixel edges) show the input's corners.
    u, v = tf.source_coords([-0.5, W - 0.5], [-0.5, H - 0.5])
    assert np.allclose(u, [[-0.5, W - 0.5]] * 2, atol=1e-9)
    assert np.allclose(v, [[-0.5, -0.5], [H - 0.5, H - 0.5]], atol=1e-9)
    grid = build_grid(tf)
    assert grid.valid is None  # no empty output pixel
    assert max_grid_error(tf, grid) <= 1e-5  # the radial table holds the profile's inverse
    # The grid is the profile's inverse: mapping its sources forward gives back each pixel.
    i, j = tf.forward(grid.map_x.astype(np.float64), grid.map_y.astype(np.float64))
    jj, ii = np.mgrid[0:H, 0:W]
    assert np.abs(i - ii).max() < 1e-3 and np.abs(j - jj).max() < 1e-3  # float32 maps


def test_optimal_profile_beats_equation_1(optimal_tf: ViewTransform) -> None:
    tf = optimal_tf
    opt = _sup_f(tf, MU)
    # The finite differences agree with the solver's closed-form sup over [0, R].
    assert opt == pytest.approx(tf.profile.sup(MU)[0], rel=1e-5)  # type: ignore[union-attr]
    cam = tf.camera
    lam_pointwise, _ = eq1_minimax(MU, tf.R)  # Equation 1's best λ for the pointwise sup F
    eq1_best = _sup_f(ViewTransform(cam, LambdaField.constant(lam_pointwise)), MU)
    eq1_mu = _sup_f(ViewTransform(cam, LambdaField.constant(lambda_for_camera(MU, cam))), MU)
    assert opt <= eq1_best <= eq1_mu
    assert opt < 0.97 * eq1_best  # docs/minimax.md: 9–40 % better at μ = 0.5


def test_optimal_profile_through_the_cli(optimal_tf: ViewTransform, tmp_path: Path,
                                         run_main: object) -> None:
    img = np.random.default_rng(7).integers(0, 256, (H, W, 3), dtype=np.uint8)
    img = cv2.GaussianBlur(img, (5, 5), 1.5)
    src = tmp_path / "in.png"
    assert cv2.imwrite(str(src), img)
    before = optimal_profile_cached.cache_info().hits
    r = run_main("correct", src, "-o", tmp_path / "out.png", "--hfov", str(HFOV),  # type: ignore[operator]
                 "--mu", str(MU), "--profile", "optimal", "--interp", "linear", "--json")
    assert r.returncode == 0, r.stderr
    assert optimal_profile_cached.cache_info().hits == before + 1  # solved once per (R, μ)
    s = json.loads(r.stdout)
    assert s["profile"]["kind"] == "optimal" and s["mu"] == MU
    assert s["profile"]["coeffs"] == list(optimal_tf.profile.coeffs)  # type: ignore[union-attr]
    out = cv2.imread(str(tmp_path / "out.png"))
    assert np.array_equal(out, apply_grid(img, build_grid(optimal_tf), Interp.LINEAR))


def test_mu_on_video_reports_the_chosen_lambda(tmp_path: Path, run_main: object) -> None:
    from media import make_clip  # tests/media.py

    clip = make_clip(tmp_path / "c.mkv", codec="ffv1", size=(64, 36), n_frames=2).path
    r = run_main("correct", clip, "-o", tmp_path / "o.mkv", "--hfov", "120", "--mu", "0.5",  # type: ignore[operator]
                 "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)["correction"]
    lam = lambda_for_camera(0.5, Camera.from_hfov(64, 36, 120.0))
    assert (s["lambda"], s["mu"], s["profile"]) == (LambdaField.constant(lam).describe(), 0.5,
                                                    "eq1")
