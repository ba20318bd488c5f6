"""zbvideo bench: its error figures agree with an independent evaluation of the same maps."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.optimize import brentq

from zbvideo.bench import (
    BenchSetup,
    Precision,
    Strategy,
    pattern,
    render_pattern,
    run_bench,
)
from zbvideo.cli.main import main
from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.grid import FULL, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.keyframes import LambdaTrack
from zbvideo.maps.schedule import TOLERANCE_PX, GridSchedule
from zbvideo.maps.static import build_grid
from zbvideo.maps.table import DirectionTable
from zbvideo.warp import FixedGrid, Interp

W, H = 48, 27
HFOV, LAM = 120.0, 0.5


def _lambda_at(phi: float, per_direction: bool) -> float:
    """λ of an output pixel's direction φ (radians, 0 right, π/2 up): LAM, or the table
    strategy's field, 0.4 at 0° and 0.6 at 180°: between two keys the periodic
    shape-preserving cubic has zero end slopes, λ = 0.4 + 0.2·(3s² - 2s³), s = |φ|/π."""
    if not per_direction:
        return LAM
    s = abs(phi) / math.pi
    return 0.4 + 0.2 * (3 * s * s - 2 * s**3)


def _independent_exact_map(per_direction: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Exact source of every output pixel, solved per pixel with brentq (no zbvideo code).

    Camera: fx = fy = (W/2)/tan(60°), centre ((W-1)/2, (H-1)/2); R = plane radius of the
    corner (pixel edges). Output pixel c (plane units) has ρ = |c|/R; Equation 1,
    λ r/R + (1-λ) tan(atan(r)/2)/tan(atan(R)/2) = ρ, solved for r; source = centre + c·r/|c|·f.
    λ: :func:`_lambda_at` (corner framing: ρ(R) = 1 whatever λ, so the zoom is fixed).
    """
    f = (W / 2) / math.tan(math.radians(HFOV / 2))
    cx, cy = (W - 1) / 2, (H - 1) / 2
    R = math.hypot((W / 2) / f, (H / 2) / f)
    T = math.tan(math.atan(R) / 2)
    u = np.empty((H, W))
    v = np.empty((H, W))
    for j in range(H):
        for i in range(W):
            x, y = (i - cx) / f, (j - cy) / f
            c = math.hypot(x, y)
            if c == 0.0:
                u[j, i], v[j, i] = cx, cy
                continue
            rho = c / R
            lam = _lambda_at(math.atan2(-y, x), per_direction)

            def eq(r: float, rho: float = rho, lam: float = lam) -> float:
                return lam * r / R + (1 - lam) * math.tan(math.atan(r) / 2) / T - rho

            r = brentq(eq, 0.0, 2.0 * R, xtol=1e-15, rtol=1e-15, maxiter=200)
            u[j, i] = cx + x / c * r * f
            v[j, i] = cy + y / c * r * f
    return u, v


def _sampled_positions(g: RemapGrid | FixedGrid, interp: Interp) -> tuple[np.ndarray, ...]:
    """Where cv2.remap really samples: remap float64 ramps (value = coordinate).

    Bilinear interpolation reproduces a linear ramp exactly, and nearest returns the pixel
    taken (float32 maps included: OpenCV rounds them to the nearest pixel); the ramps are
    padded by 8 px so no sample touches the replicated border. Interpolating float32 grids
    are sampled where their values say for 8/16-bit and float32 planes (checked in
    test_warp); a float64 ramp would take OpenCV's older 1/32-px path, so their values are
    used as they are.
    """
    if isinstance(g, RemapGrid) and interp is not Interp.NEAREST:
        return g.map_x.astype(np.float64), g.map_y.astype(np.float64)
    pad = 8
    yy, xx = np.mgrid[0:H + 2 * pad, 0:W + 2 * pad].astype(np.float64) - pad
    if isinstance(g, RemapGrid):
        m1, m2 = g.map_x + np.float32(pad), g.map_y + np.float32(pad)
    else:
        m1, m2 = (g.map1.astype(np.int32) + pad).astype(np.int16), g.map2
    flag = cv2.INTER_NEAREST if interp is Interp.NEAREST else cv2.INTER_LINEAR
    out = []
    for ramp in (xx, yy):
        out.append(cv2.remap(ramp, m1, m2, flag, borderMode=cv2.BORDER_REPLICATE))
    return out[0], out[1]


@pytest.fixture(scope="module")
def report():  # type: ignore[no-untyped-def]
    setup = BenchSetup.quick(size=(W, H), repeats=1, hfov=HFOV, lam=LAM)
    return run_bench(setup, keep=True)


@pytest.fixture(scope="module")
def exact() -> dict[Strategy, tuple[np.ndarray, np.ndarray]]:
    const, table = _independent_exact_map(), _independent_exact_map(per_direction=True)
    return {Strategy.EXACT: const, Strategy.BLEND: const, Strategy.TABLE: table}


def test_every_configuration_reported(report) -> None:  # type: ignore[no-untyped-def]
    assert len(report.results) == 4 * 2 * 3
    names = {(r.interp, r.precision, r.strategy) for r in report.results}
    assert len(names) == 24
    for r in report.results:
        assert r.mpx_s > 0 and r.mpx_s_spread >= 0
        # fps scaled from Mpx/s in quick mode: fps = Mpx/s · 1e6 / pixels.
        assert r.fps_1080p == pytest.approx(r.mpx_s * 1e6 / (1920 * 1080))
        assert r.fps_4k == pytest.approx(r.fps_1080p / 4)
        assert r.build_s >= 0 and math.isfinite(r.psnr_db)


def test_map_errors_agree_with_independent_evaluation(report, exact) -> None:  # type: ignore[no-untyped-def]
    for r in report.results:
        u, v = exact[r.strategy]
        g = report.grids[r.interp, r.precision, r.strategy]
        x, y = _sampled_positions(g, r.interp)
        d = np.hypot(x - u, y - v)
        if g.valid is not None:
            d = d[g.valid]
        assert r.max_err_px == pytest.approx(float(d.max()), rel=1e-6, abs=1e-9), r
        assert r.rms_err_px == pytest.approx(float(np.sqrt(np.mean(d**2))), rel=1e-6,
                                             abs=1e-9), r


def test_psnr_agrees_with_independent_evaluation(report, exact) -> None:  # type: ignore[no-untyped-def]
    src = render_pattern(W, H)
    for r in report.results:
        u, v = exact[r.strategy]
        # Reference: the pattern at the exact source; only sources ≥ 4 px inside count.
        ref = 255.0 * pattern(u, v)
        inside = (u >= 3.5) & (u <= W - 4.5) & (v >= 3.5) & (v <= H - 4.5)
        g = report.grids[r.interp, r.precision, r.strategy]
        out = report.outputs[r.interp, r.precision, r.strategy]
        # The kept output is what this grid gives.
        m1, m2 = (g.map_x, g.map_y) if isinstance(g, RemapGrid) else (g.map1, g.map2)
        again = cv2.remap(src, m1, m2, r.interp.cv2_flag, borderMode=cv2.BORDER_REPLICATE)
        ok = inside if g.valid is None else inside & g.valid
        np.testing.assert_array_equal(out[ok], again[ok])
        mse = float(np.mean((out[ok].astype(np.float64) - ref[ok]) ** 2))
        assert r.psnr_db == pytest.approx(10 * math.log10(255.0**2 / mse), abs=1e-6), r


def test_error_figures_make_sense(report) -> None:  # type: ignore[no-untyped-def]
    def get(interp: Interp, prec: Precision, strat: Strategy):  # type: ignore[no-untyped-def]
        (res,) = [r for r in report.results
                  if (r.interp, r.precision, r.strategy) == (interp, prec, strat)]
        return res

    ex = get(Interp.LINEAR, Precision.FLOAT32, Strategy.EXACT)
    # float32 coordinates below 48: half-ulp 1.9e-6, plus the 1e-5 table tolerance.
    assert ex.max_err_px <= 1.2e-5
    # Fixed point: 1/32-px positions, each axis within 1/64, so ≤ √2/64 more.
    fx = get(Interp.LINEAR, Precision.FIXED, Strategy.EXACT)
    assert 1 / 256 < fx.max_err_px <= math.sqrt(2) / 64 + ex.max_err_px
    # Nearest fixed maps round to whole pixels: up to √2/2.
    nn = get(Interp.NEAREST, Precision.FIXED, Strategy.EXACT)
    assert 0.25 < nn.max_err_px <= math.sqrt(2) / 2 + 1e-6
    # The product's approximate grids are worse than the exact one, but within the
    # schedule's tolerance; better kernels give higher PSNR.
    for strat in (Strategy.BLEND, Strategy.TABLE):
        approx = get(Interp.LINEAR, Precision.FLOAT32, strat)
        assert 10 * ex.rms_err_px < approx.rms_err_px and approx.max_err_px <= TOLERANCE_PX
    p = [get(i, Precision.FLOAT32, Strategy.EXACT).psnr_db for i in Interp]
    assert p[0] < p[1] < p[2]  # nearest < linear < cubic


def test_blend_and_table_grids_are_the_schedules(report) -> None:  # type: ignore[no-untyped-def]
    # The blend strategy is GridSchedule's node set for a 0.4 -> 0.6 sweep at λ 0.5 (between
    # its nodes, not at one), the table strategy its direction table: bit for bit.
    cam = Camera.from_hfov(W, H, HFOV)

    def tf_for(field: LambdaField) -> ViewTransform:
        return ViewTransform(cam, field)

    sweep = LambdaTrack((Fraction(0), Fraction(2)), (), np.array([[0.4], [0.6]]))
    s = GridSchedule(sweep, tf_for, prefetch=False)
    assert s.mode == "blend" and s._blend is not None and LAM not in s.nodes
    (want,) = s._blend.blended(LAM)
    g = report.grids[Interp.LINEAR, Precision.FLOAT32, Strategy.BLEND]
    np.testing.assert_array_equal(g.map_x, want.map_x)
    np.testing.assert_array_equal(g.map_y, want.map_y)
    assert not np.array_equal(g.map_x, build_grid(tf_for(LambdaField.constant(LAM))).map_x)
    field = LambdaField.from_pairs([(0.0, 0.4), (180.0, 0.6)])
    (want,) = DirectionTable(tf_for(field), (FULL,), (0.4, 0.6)).grids(tf_for(field))
    g = report.grids[Interp.LINEAR, Precision.FLOAT32, Strategy.TABLE]
    np.testing.assert_array_equal(g.map_x, want.map_x)
    np.testing.assert_array_equal(g.map_y, want.map_y)


def test_setup_validation() -> None:
    with pytest.raises(InvalidArgumentError, match="bracket"):
        BenchSetup(lam=0.5, blend_keys=(0.6, 0.7))
    with pytest.raises(InvalidArgumentError, match="repeats"):
        BenchSetup(repeats=0)
    with pytest.raises(InvalidArgumentError, match="2x2"):
        BenchSetup(size=(1, 5))


def _zbvideo(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300, check=False)


def test_cli_json_and_table(tmp_path: Path) -> None:
    p = _zbvideo("bench", "--quick", "--size", "64x36", "--repeats", "1", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["size"] == [64, 36] and len(doc["results"]) == 24
    keys = {"interp", "precision", "strategy", "mpx_s", "mpx_s_spread", "fps_1080p", "fps_4k",
            "max_err_px", "rms_err_px", "psnr_db"}
    assert all(keys <= set(r) for r in doc["results"])
    t = _zbvideo("bench", "--quick", "--size", "64x36", "--repeats", "1", cwd=tmp_path)
    assert t.returncode == 0, t.stderr
    lines = t.stdout.splitlines()
    header = next(i for i, s in enumerate(lines) if s.startswith("interp"))
    rows = lines[header + 2:header + 2 + 24]
    assert len(rows) == 24 and all(s.split()[0] in {i.value for i in Interp} for s in rows)
    assert "PSNR dB" in lines[header] and "fps 4K" in lines[header]


def test_cli_plot(tmp_path: Path) -> None:
    out = tmp_path / "bench.png"
    p = _zbvideo("bench", "--quick", "--size", "64x36", "--repeats", "1", "--plot", str(out),
                 cwd=tmp_path)
    if importlib.util.find_spec("matplotlib") is None:
        # The optional dependency is missing: one line, exit 2, nothing written.
        assert p.returncode == 2
        assert p.stderr.count("\n") == 1 and "matplotlib" in p.stderr
        assert not out.exists()
    else:
        assert p.returncode == 0, p.stderr
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        # An existing plot is not replaced without --overwrite (checked before any work).
        assert main(["bench", "--quick", "--plot", str(out)]) == 2
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*part*"))


@pytest.mark.parametrize("args, msg", [
    (["--size", "0x5"], "must be positive"),
    (["--repeats", "0"], "repeats"),
    (["--plot", "x.jpg"], "PNG"),
    (["--hfov", "180"], "180"),
])
def test_cli_bad_arguments(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                           capsys: pytest.CaptureFixture[str], args: list[str], msg: str) -> None:
    # In-process (the subprocess start costs seconds): main() maps the error to exit 2.
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "--quick", *args]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and err.startswith("zbvideo: error:")
    assert list(tmp_path.iterdir()) == []


def test_cli_bad_argument_subprocess(tmp_path: Path) -> None:
    p = _zbvideo("bench", "--quick", "--threads", "0", cwd=tmp_path)
    assert p.returncode == 2
    assert "threads" in p.stderr and "Traceback" not in p.stderr and p.stderr.count("\n") == 1


def test_fps_timed_at_1080p_and_4k() -> None:
    # The full mode times the remap on grids built at 1920×1080 and 3840×2160 (one cheap
    # configuration here) instead of scaling Mpx/s. No speed is asserted (no timed tests).
    setup = BenchSetup(size=(W, H), repeats=1, interps=(Interp.LINEAR,),
                       precisions=(Precision.FIXED,), strategies=(Strategy.EXACT,))
    (r,) = run_bench(setup).results
    assert math.isfinite(r.fps_1080p) and r.fps_1080p > 0
    assert math.isfinite(r.fps_4k) and r.fps_4k > 0
    assert r.fps_1080p != pytest.approx(r.mpx_s * 1e6 / (1920 * 1080))  # timed, not scaled


def test_cli_markdown(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--quick", "--size", "64x36", "--repeats", "1", "--markdown",
                 "--no-color"]) == 0
    rows = [s for s in capsys.readouterr().out.splitlines() if s.startswith("| ")]
    assert rows[0].startswith("| interp | precision | strategy | Mpx/s")
    assert len(rows) == 1 + 24 and all(s.count("|") == 11 for s in rows)


# -- per-frame CPU costs (structure only: no timing is asserted) ----------------------------

FRAME_COST_KEYS = {"width", "height", "interp", "precision", "warp_ms", "warp_ms_min",
                   "warp_ms_max", "bare_ms", "copy_ms", "max_err_px", "rms_err_px", "psnr_db"}


def test_frame_costs_cover_every_kernel_precision_and_size() -> None:
    sizes = ((64, 36), (96, 54))
    setup = BenchSetup.quick(size=(W, H), repeats=2, hfov=HFOV, lam=LAM, frame_sizes=sizes,
                             strategies=(Strategy.EXACT, Strategy.TABLE))
    report = run_bench(setup)
    costs = report.frame_costs
    assert [(c.width, c.height, c.interp, c.precision) for c in costs] == [
        (w, h, i, p) for w, h in sizes for i in Interp for p in Precision]
    exact_rows = {(r.interp, r.precision): r for r in report.results
                  if r.strategy is Strategy.EXACT}
    for c in costs:
        assert 0.0 <= c.warp_ms_min <= c.warp_ms <= c.warp_ms_max
        assert all(math.isfinite(v) and v >= 0.0 for v in (c.bare_ms, c.copy_ms))
        r = exact_rows[c.interp, c.precision]  # the error beside the cost: the exact grid's
        assert (c.max_err_px, c.rms_err_px, c.psnr_db) == (r.max_err_px, r.rms_err_px,
                                                           r.psnr_db)
    # One copy floor per size, shared by its rows.
    assert len({(c.width, c.copy_ms) for c in costs}) == len(sizes)
    doc = report.to_json()
    assert len(doc["frame_costs"]) == len(costs)
    assert all(set(d) == FRAME_COST_KEYS for d in doc["frame_costs"])
    assert {d["interp"] for d in doc["frame_costs"]} == {i.value for i in Interp}
    text = report.frame_table().splitlines()
    assert text[0].split()[:3] == ["frame", "interp", "precision"] and "PSNR dB" in text[0]
    assert len(text) == 2 + len(costs) and text[2].startswith("64x36 4:2:0")
    md = report.frame_table(markdown=True).splitlines()
    assert len(md) == 2 + len(costs) and md[2].startswith("| 64x36 4:2:0 |")


def test_frame_costs_without_errors_and_skipped() -> None:
    # Kernels whose exact row did not run get no error; no sizes: no costs.
    setup = BenchSetup.quick(size=(W, H), repeats=1, interps=(Interp.LINEAR,),
                             precisions=(Precision.FIXED,), strategies=(Strategy.TABLE,),
                             frame_sizes=((32, 18),))
    (c,) = run_bench(setup).frame_costs
    assert c.max_err_px is None and c.psnr_db is None
    assert c.as_dict()["psnr_db"] is None
    assert "-" in run_bench(setup).frame_table().splitlines()[2].split()
    none = BenchSetup.quick(size=(W, H), repeats=1, interps=(Interp.LINEAR,),
                            precisions=(Precision.FIXED,), strategies=(Strategy.EXACT,),
                            frame_sizes=())
    assert run_bench(none).frame_costs == []
    with pytest.raises(InvalidArgumentError, match="frame size 1x5"):
        BenchSetup(frame_sizes=((1, 5),))


def test_cli_frame_sizes(tmp_path: Path) -> None:
    p = _zbvideo("bench", "--quick", "--size", "64x36", "--repeats", "1", "--no-color",
                 "--frame-sizes", "64x36,48x28", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    costs = json.loads(p.stdout)["frame_costs"]
    assert [(c["width"], c["height"]) for c in costs] == [(64, 36)] * 8 + [(48, 28)] * 8
    t = _zbvideo("bench", "--quick", "--size", "64x36", "--repeats", "1", "--no-color",
                 "--frame-sizes", "none", cwd=tmp_path)
    assert t.returncode == 0, t.stderr
    assert "CPU ms per 4:2:0 frame" not in t.stdout
    bad = _zbvideo("bench", "--quick", "--frame-sizes", "1080p,,4k", cwd=tmp_path)
    assert bad.returncode == 2 and "--frame-sizes" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
