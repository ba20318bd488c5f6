"""Distortion analysis (``zbvideo analyze``) and the numerical minimax solver."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from zbvideo.analysis import analyze, error_maps, plot_heatmaps, plot_sweep, sweep
from zbvideo.errors import ZbVideoError
from zbvideo.geometry.distortion import eq1_errors, eq1_radial_parts, map_errors
from zbvideo.geometry.functionals import Picture
from zbvideo.geometry.optimal import RadialProfile, eq1_minimax, solve_minimax
from zbvideo.geometry.projection import LambdaField, rho_of_r
from zbvideo.geometry.tradeoff import lambda_from_mu

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def zb(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run the installed command as a user would."""
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


# -- library ---------------------------------------------------------------------------


def test_analyze_endpoints_and_mu() -> None:
    pic = Picture.from_fov("hfov", 100.0, 16 / 9)
    persp = analyze(pic, 1.0)
    stereo = analyze(pic, 0.0)
    assert persp.summary.k_sup == 0.0 and persp.summary.k_l1 == 0.0
    assert stereo.summary.d_sup < 1e-14
    assert persp.summary.d_sup == pytest.approx(pic.R**2, rel=1e-12)  # D = r² at λ = 1
    chosen = analyze(pic, mu=0.5)
    assert chosen.lam.values[0] == pytest.approx(lambda_from_mu(0.5, pic.R), abs=1e-12)
    doc = chosen.as_dict()
    f = doc["F"]["sup"]
    assert f == pytest.approx(0.5 * doc["K"]["sup"] + 0.5 * doc["D"]["sup"], rel=1e-14)
    with pytest.raises(ZbVideoError, match="--mu"):
        analyze(pic, 0.3, mu=0.5)


def test_error_maps_every_pixel() -> None:
    pic = Picture.from_fov("hfov", 120.0, 4 / 3)
    _, _, k1, _ = error_maps(pic, LambdaField.constant(1.0), 48)
    _, _, _, d0 = error_maps(pic, LambdaField.constant(0.0), 48)
    assert k1.shape == (36, 48)
    assert np.max(k1) == 0.0
    assert np.max(d0) < 1e-14
    # Per-direction λ: finite differences; λ = 0 between the keys at 0° and 60° (up-right
    # on screen, raster y < 0) keeps shapes there.
    x, y, k, d = error_maps(Picture.disc(90.0), LambdaField.parse("0:0,60:0,180:1,240:1"), 33)
    phi = np.degrees(np.arctan2(-y, x))
    right = np.isfinite(x) & (np.hypot(x, y) > 0.3) & (phi > 15.0) & (phi < 45.0)
    assert right.any() and np.max(d[right]) < 1e-9
    assert np.all(np.isnan(k[~np.isfinite(x)]))


def test_per_direction_analysis_leaves_out_the_centre() -> None:
    res = analyze(Picture.from_fov("hfov", 90.0, 16 / 9), LambdaField.parse("0:0,180:1"))
    assert res.method == "finite differences"
    assert res.excluded_radius > 0.0
    s = res.summary
    assert all(math.isfinite(v) and v > 0 for v in (s.k_sup, s.k_l1, s.d_sup, s.d_l1))
    assert math.hypot(*s.k_at) >= res.excluded_radius


def test_sweep_is_figure6() -> None:
    rows = sweep(Picture.disc(90.0), steps=11)
    k = [r.summary.k_sup for r in rows]
    d = [r.summary.d_sup for r in rows]
    assert all(b < a for a, b in itertools.pairwise(k))
    assert all(b > a for a, b in itertools.pairwise(d))
    assert rows[0].lam == 0.0 and rows[-1].lam == 1.0


def test_plots_and_missing_matplotlib(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("matplotlib")
    from PIL import Image

    res = analyze(Picture.from_fov("hfov", 90.0, 16 / 9), 0.5)
    out = plot_heatmaps(tmp_path / "heat.png", res, width=24)
    assert out.read_bytes()[:8] == PNG_MAGIC
    with Image.open(out) as im:
        assert im.size[0] > im.size[1] > 100
    out2 = plot_sweep(tmp_path / "fig6.svg", Picture.disc(90.0), sweep(Picture.disc(90.0), 3),
                      mu=0.5, lam_star=0.58)
    assert b"<svg" in out2.read_bytes()[:400]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig6.svg", "heat.png"]
    # Without matplotlib: a clear error naming the extra, and nothing written.
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ZbVideoError, match=r"zbvideo\[plot\]"):
        plot_heatmaps(tmp_path / "none.png", res, width=24)
    assert not (tmp_path / "none.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig6.svg", "heat.png"]


# -- command line ------------------------------------------------------------------------


def test_cli_json_with_mu(tmp_path: Path) -> None:
    p = zb("analyze", "--hfov", "90", "--aspect", "16:9", "--mu", "0.5", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    # A 90° × (16:9) picture: half-width tan 45° = 1, half-height 9/16, R = hypot of both.
    R = math.hypot(1.0, 9 / 16)
    assert doc["picture"]["R"] == pytest.approx(R, rel=1e-14)
    assert doc["mu"] == 0.5
    assert doc["lambda"] == pytest.approx(lambda_from_mu(0.5, R), abs=1e-6)
    for key in ("K", "D"):
        assert set(doc[key]) >= {"sup", "l1"}
        assert doc[key]["sup"] >= doc[key]["l1"] > 0.0
    assert list(tmp_path.iterdir()) == []


def test_cli_size_lambda_and_sweep_plot(tmp_path: Path) -> None:
    p = zb("analyze", "--hfov", "90", "--size", "1920x1080", "--lambda", "1", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["lambda"] == 1.0 and doc["mu"] is None
    assert doc["K"]["sup"] == 0.0
    assert doc["D"]["sup"] == pytest.approx(1.0 + (1080 / 1920) ** 2, rel=1e-12)
    plot = tmp_path / "fig6.png"
    p = zb("analyze", "--dfov", "90", "--disc", "--sweep", "--steps", "6", "--mu", "0.5",
           "--plot", str(plot), "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert [r["lambda"] for r in doc["sweep"]] == pytest.approx([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    assert doc["sweep"][-1]["D"]["sup"] == pytest.approx(1.0, rel=1e-12)  # R² with R = 1
    assert 0.0 < doc["lambda"] < 1.0
    assert plot.read_bytes()[:8] == PNG_MAGIC


def test_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from zbvideo.cli.main import main

    existing = tmp_path / "old.png"
    existing.write_bytes(b"keep")
    cases = [
        (["--hfov", "0"], "outside"),
        (["--hfov", "180"], "outside"),
        (["--hfov", "90", "--lambda", "1.5"], "lambda"),
        (["--hfov", "90", "--mu", "-0.1"], "mu"),
        (["--lambda", "0.5"], "field of view"),
        (["--hfov", "90", "--dfov", "100"], "both"),
        (["--hfov", "90", "--lambda", "0.5", "--mu", "0.5"], "not allowed"),
        (["--hfov", "90", "--aspect", "wide"], "aspect"),
        (["--hfov", "90", "--plot", str(existing)], "already exists"),
        (["--hfov", "90", "--plot", str(tmp_path / "x.jpg")], "extension"),
        (["--hfov", "90", "--sweep", "--lambda-at", "0:0,180:1"], "lambda-at"),
    ]
    for args, needle in cases:
        try:
            code = main(["analyze", *args])
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2, (args, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], (args, err)
    assert existing.read_bytes() == b"keep"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["old.png"]
    # The installed command: one line, status 2, no traceback.
    p = zb("analyze", "--hfov", "200", "--mu", "0.5", "--plot", str(tmp_path / "y.png"))
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["old.png"]


# -- minimax solver ----------------------------------------------------------------------


def test_profile_without_correction_is_equation1() -> None:
    R, lam = 1.4, 0.37
    prof = RadialProfile(R, lam)
    r = np.linspace(0.0, R, 17)
    np.testing.assert_allclose(prof.rho(r), rho_of_r(r, lam, R), rtol=1e-15, atol=1e-16)
    for a, b in zip(prof.parts(r), eq1_radial_parts(r, lam, R), strict=True):
        np.testing.assert_array_equal(a, b)
    k, d = prof.errors(r)
    k2, d2 = eq1_errors(r, lam, R)
    np.testing.assert_array_equal(k, k2)
    np.testing.assert_array_equal(d, d2)


def test_profile_derivatives_and_inverse() -> None:
    R = 1.2
    prof = RadialProfile(R, 0.5, (0.03, -0.01, 0.004))
    r = np.linspace(0.1, R - 0.1, 9)
    g, d1, d2, gap = prof.parts(r)
    h = 1e-5
    # Central differences of ρ(r) itself check the analytic ρ', ρ'' of the correction.
    np.testing.assert_allclose(d1, (prof.rho(r + h) - prof.rho(r - h)) / (2 * h), rtol=1e-8)
    np.testing.assert_allclose(
        d2, (prof.rho(r + h) - 2 * prof.rho(r) + prof.rho(r - h)) / h**2, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(gap, (g - d1) / r, rtol=1e-9, atol=1e-13)
    assert prof.rho(np.array([0.0]))[0] == 0.0
    assert prof.rho(np.array([R]))[0] == pytest.approx(1.0, abs=1e-15)
    rho = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(prof.rho(prof.inverse(rho)), rho, atol=1e-13)
    assert np.isnan(prof.inverse(np.array([1.5]))[0])


def test_minimax_beats_equation1_and_meets_the_boundary_conditions() -> None:
    res = solve_minimax(90.0, 0.5, degree=2, nodes=40)
    opt = res.optimum
    R = opt.R
    assert R == pytest.approx(1.0)
    # Equation 1 is in the family, so the optimum can only be as good or better.
    assert res.optimum_F <= res.eq1_F
    assert res.gap >= 0.0 and res.relative_gap > 0.05  # it is clearly better at 90°
    _g0, _, d2_0, _ = opt.parts(np.array([0.0]))
    assert opt.rho(np.array([0.0]))[0] == 0.0  # ρ(0) = 0
    assert opt.rho(np.array([R]))[0] == pytest.approx(1.0, abs=1e-14)  # ρ(R) = 1
    assert d2_0[0] == 0.0  # ρ''(0) = 0
    assert opt.is_monotone()
    # Independent check of the optimum's F: general K, D by finite differences of its map.
    r = np.linspace(0.0, R, 401)
    ang = 0.7

    def t_map(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rr = np.hypot(x, y)
        s = opt.parts(rr)[0]
        return x * s, y * s

    k, d = map_errors(t_map, r * math.cos(ang), r * math.sin(ang))
    f = 0.5 * k + 0.5 * d
    assert np.max(f) == pytest.approx(res.optimum_F, rel=2e-3)
    assert np.max(f) <= res.optimum_F * (1 + 1e-6)
    # And Equation 1's F at its best λ is no better than any λ on a grid.
    lam, f1 = eq1_minimax(0.5, 1.0)
    assert lam == pytest.approx(res.eq1.lam) and f1 == pytest.approx(res.eq1_F)
    for la in np.linspace(0.0, 1.0, 11):
        assert RadialProfile(1.0, float(la)).sup(0.5, 513)[0] >= f1 - 1e-12


def test_minimax_extremes() -> None:
    # μ = 0: the stereographic map has F = 0, nothing to improve.
    res = solve_minimax(120.0, 0.0, degree=2, nodes=20)
    assert res.eq1.lam == 0.0 and res.eq1_F < 1e-14 and res.optimum_F == res.eq1_F
    with pytest.raises(ZbVideoError):
        solve_minimax(180.0, 0.5)
    with pytest.raises(ZbVideoError):
        solve_minimax(90.0, 2.0)


@settings(max_examples=30, deadline=None)
@given(lam=st.floats(0.0, 1.0), c1=st.floats(-0.05, 0.05), c2=st.floats(-0.02, 0.02),
       R=st.floats(0.2, 3.5), frac=st.floats(0.0, 1.0))
def test_profile_inverse_round_trip(lam: float, c1: float, c2: float, R: float,
                                    frac: float) -> None:
    prof = RadialProfile(R, lam, (c1 * R, c2 * R))
    assume(prof.is_monotone(513))  # only monotone profiles have an inverse
    r = np.array([frac * R])
    back = prof.inverse(prof.rho(r))
    assert abs(back[0] - r[0]) <= 1e-12 * R


def test_optimal_profile_for_a_picture() -> None:
    from zbvideo.geometry.optimal import optimal_profile

    R = math.hypot(1.0, 9 / 16)  # 90° × 16:9 corner radius
    prof = optimal_profile(R, 0.5, degree=2, nodes=30)
    assert prof.R == R
    assert prof.rho(np.array([R]))[0] == pytest.approx(1.0, abs=1e-14)
    _, f_eq1 = eq1_minimax(0.5, R)
    assert prof.sup(0.5)[0] < f_eq1


def test_profile_inverse_at_the_boundary_radius() -> None:
    # Hypothesis found ρ(R) computed one ulp above 1 (λ = 0, R = 2.3125): still r = R.
    prof = RadialProfile(2.3125, 0.0, (0.0, 0.0))
    rho = prof.rho(np.array([2.3125]))
    assert rho[0] > 1.0
    assert prof.inverse(rho)[0] == pytest.approx(2.3125, rel=1e-12)
    assert np.isnan(prof.inverse(np.array([1.0 + 1e-9]))[0])
