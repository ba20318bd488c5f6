"""DirectionTable: grids of per-direction λ fields from one S(ρ, λ) table, against exact grids."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import FULL, PlaneLayout
from zbvideo.geometry.projection import LambdaField, inverse_r, inverse_theta
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.maps.static import build_grid
from zbvideo.maps.table import TABLE_BUDGET_PX, DirectionTable
from zbvideo.settings import Correction

TOL_PX = 0.05  # the keyframe schedule's documented tolerance (keyframes.TOLERANCE_PX)
CHROMA = PlaneLayout.chroma(2, 2, "left")


def _tf(field: LambdaField, w: int, h: int, hfov: float, framing: Framing,
        principal: tuple[float, float] | None = None, par: float = 1.0) -> ViewTransform:
    return Correction(camera=CameraSpec(hfov=hfov, principal=principal), lam=field,
                      framing=framing).transform(w, h, par)


def _unmasked_source(tf: ViewTransform, layout: PlaneLayout) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """Exact source (luma px) of every sample, not masked, and its ρ: Equation 1 solved per
    sample with ``inverse_r`` (u = c + (p - c)·k·r/ρ; the source keeps the sample's ray)."""
    cam = tf.camera
    W, H = layout.plane_size(tf.width, tf.height)
    p, q = tf.canvas_coords(layout.sub_x * np.arange(W) + layout.offset_x,
                            layout.sub_y * np.arange(H) + layout.offset_y)
    ex, ey = ((p - cam.cx) / cam.fx)[None, :], ((q - cam.cy) / cam.fy)[:, None]
    k = tf.zoom / tf.R
    hyp = np.hypot(ex, ey)
    rho = k * hyp
    lam = tf.lam(np.arctan2(-ey, ex))
    if tf.lens is not None:  # the lens's own projection of the ray at θ(ρ, λ)
        theta = inverse_theta(np.minimum(rho, 1.0), lam, tf.theta_max)
        c = np.where(hyp > 0, ex / np.where(hyp > 0, hyp, 1), 1.0)
        sn = np.where(hyp > 0, ey / np.where(hyp > 0, hyp, 1), 0.0)
        u, v = tf.lens.project(theta, c, sn)
        return u, v, rho
    r = inverse_r(np.minimum(rho, 1.0), lam, tf.R)
    d0 = lam / tf.R + (1 - lam) / (2 * math.tan(tf.theta_max / 2))
    m = np.where(rho > 0, k * r / np.where(rho > 0, rho, 1), k / d0)
    return cam.cx + (p[None, :] - cam.cx) * m, cam.cy + (q[:, None] - cam.cy) * m, rho


def _check(table: DirectionTable, tf: ViewTransform, layouts: tuple[PlaneLayout, ...]) -> float:
    """Largest distance of the table's grids from the exact ones (samples both show); masks
    may differ only where the exact source is within the tolerance of the picture's edge
    (a source that close may land on either side)."""
    worst = 0.0
    cam = tf.camera
    for g, lay in zip(table.grids(tf), layouts, strict=True):
        e = build_grid(tf, lay)
        va = np.ones(g.shape, bool) if g.valid is None else g.valid
        vb = np.ones(e.shape, bool) if e.valid is None else e.valid
        both = va & vb
        if both.any():
            worst = max(worst, float(np.abs(g.map_x - e.map_x)[both].max()),
                        float(np.abs(g.map_y - e.map_y)[both].max()))
        differ = va != vb
        if differ.any():
            u, v, rho = _unmasked_source(tf, lay)
            edge = np.minimum.reduce([np.abs(u + 0.5), np.abs(u - cam.width + 0.5),
                                      np.abs(v + 0.5), np.abs(v - cam.height + 0.5)])
            near = (edge <= TOL_PX) | (np.abs(rho - 1.0) < 1e-6)
            assert near[differ].all(), f"{int((differ & ~near).sum())} masks differ inside"
        # Masked samples hold -1 (RemapGrid's convention).
        assert (g.map_x[~va] == -1).all() and (g.map_y[~va] == -1).all()
    return worst


@pytest.mark.parametrize("framing", [Framing.CORNERS, Framing.FIT, Framing.HFOV])
@pytest.mark.parametrize("hfov", [60.0, 120.0, 160.0])
def test_frames_within_tolerance_of_their_exact_grids(framing: Framing, hfov: float) -> None:
    w, h = 160, 90
    layouts = (FULL, CHROMA)
    tab = DirectionTable(_tf(LambdaField((0.0, 180.0), (0.0, 1.0)), w, h, hfov, framing),
                         layouts, (0.0, 1.0))
    assert tab.error_px <= TABLE_BUDGET_PX
    for angles, values in [((0.0, 180.0), (0.0, 1.0)), ((0.0, 180.0), (1.0, 0.0)),
                           ((30.0, 100.0, 250.0), (0.2, 0.9, 0.0)), ((0.0,), (0.4,))]:
        tf = _tf(LambdaField(angles, values), w, h, hfov, framing)
        assert _check(tab, tf, layouts) <= TOL_PX


def test_off_centre_principal_point_pixel_aspect_and_a_narrow_lambda_range() -> None:
    # λ only in [0.3, 0.6]: the table spans that range (a single row for a point range).
    w, h = 121, 67
    layouts = (FULL, PlaneLayout.chroma(2, 1, "center"))
    mk = lambda vals: _tf(LambdaField((10.0, 190.0), vals), w, h, 110.0,  # noqa: E731
                          Framing.FIT, principal=(70.0, 30.0), par=1.2)
    tab = DirectionTable(mk((0.3, 0.6)), layouts, (0.3, 0.6))
    for vals in [(0.3, 0.6), (0.6, 0.3), (0.45, 0.45)]:
        assert _check(tab, mk(vals), layouts) <= TOL_PX
    one = DirectionTable(mk((0.5, 0.5)), layouts, (0.5, 0.5))
    assert one.table.shape[0] == 1 and _check(one, mk((0.5, 0.5)), layouts) <= TOL_PX


@settings(max_examples=15, deadline=None)
@given(hfov=st.floats(30.0, 170.0), n=st.integers(1, 4), seed=st.integers(0, 2**16),
       framing=st.sampled_from([Framing.CORNERS, Framing.FIT]))
def test_any_field_within_tolerance(hfov: float, n: int, seed: int, framing: Framing) -> None:
    rng = np.random.default_rng(seed)
    angles = tuple(float(a) for a in np.sort(rng.choice(360, n, replace=False)))
    values = tuple(float(v) for v in rng.random(n))
    w, h = 48, 30
    tab = DirectionTable(_tf(LambdaField(angles, values), w, h, hfov, framing), (FULL,),
                         (min(values), max(values)))
    assert tab.error_px <= TABLE_BUDGET_PX
    assert _check(tab, _tf(LambdaField(angles, values), w, h, hfov, framing), (FULL,)) <= TOL_PX


def test_smooth_steps_are_recognised_and_exact() -> None:
    # PCHIP's slope at a key is 0 where the neighbouring secants differ in sign: always
    # with two keys, and for alternating values; then λ(φ) = v_i + (v_{i+1}-v_i)(3s²-2s³).
    from zbvideo.maps.table import _zero_slopes

    assert _zero_slopes(LambdaField((0.0, 180.0), (0.2, 0.9))) is not None
    assert _zero_slopes(LambdaField((0.0, 90.0, 180.0, 270.0), (0.0, 1.0, 0.3, 0.8))) is not None
    assert _zero_slopes(LambdaField((0.0, 120.0, 240.0), (0.0, 0.5, 1.0))) is None
    f = LambdaField((20.0, 100.0, 200.0, 300.0), (0.1, 0.9, 0.0, 0.4))
    start, rise = _zero_slopes(f)
    deg = np.linspace(0.0, 359.99, 5001)
    a = np.array(f.angles_deg)
    i = (np.searchsorted(a, deg, side="right") - 1) % 4
    lo = np.where(deg < a[0], a[-1] - 360.0, a[i])
    width = np.diff(np.append(a, a[0] + 360.0))[i]
    sf = (deg - lo) / width
    lam = start[i] + rise[i] * sf * sf * (3 - 2 * sf)
    np.testing.assert_allclose(lam, f(np.radians(deg)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("size", [(160, 90), (97, 61)])
def test_fields_symmetric_about_the_horizontal_axis_mirror_rows(size: tuple[int, int]
                                                                ) -> None:
    # λ(-φ) = λ(φ) with a centred principal point: the bottom rows are the top rows
    # mirrored (same x, y' = 2 c_y - y), computed once; the grids of computing them all.
    from zbvideo.maps.table import _mirror_symmetric

    w, h = size
    field = LambdaField((0.0, 180.0), (0.0, 1.0))
    assert _mirror_symmetric(field)
    assert _mirror_symmetric(LambdaField((40.0, 180.0, 320.0), (0.3, 1.0, 0.3)))
    assert not _mirror_symmetric(LambdaField((40.0, 180.0, 320.0), (0.3, 1.0, 0.4)))
    layouts = (FULL, CHROMA)
    tf = _tf(field, w, h, 130.0, Framing.FIT)
    tab = DirectionTable(tf, layouts, (0.0, 1.0))
    assert tab.planes[0].mirror_y  # (4:2:0 chroma rows of an odd height are not symmetric)
    mirrored = tab.grids(tf)
    for pl in tab.planes:
        pl.mirror_y = False
    direct = tab.grids(tf)
    for a, b in zip(mirrored, direct, strict=True):
        # Equal to float32 rounding (the lattice mirrors to 1e-9, 2c - y rounds once more).
        np.testing.assert_allclose(a.map_x, b.map_x, rtol=0, atol=1e-4)
        np.testing.assert_allclose(a.map_y, b.map_y, rtol=0, atol=1e-4)
        assert (a.valid is None) == (b.valid is None)
        if a.valid is not None:
            np.testing.assert_array_equal(a.valid, b.valid)
    assert _check(tab, tf, layouts) <= TOL_PX
    # An off-centre principal point does not mirror.
    off = _tf(field, w, h, 130.0, Framing.FIT, principal=(w / 2, h / 3))
    assert not DirectionTable(off, layouts, (0.0, 1.0)).planes[0].mirror_y


@pytest.mark.parametrize("framing", [Framing.CORNERS, Framing.FIT])
def test_a_radial_lens_within_tolerance(framing: Framing) -> None:
    # The shipped GoPro HERO9 profile (Kannala-Brandt, radial): S = rd(θ(ρ, λ))/ρ.
    from dataclasses import replace

    from zbvideo.io.calibration import load_calibration
    from zbvideo.presets import shipped_dir

    lens = load_calibration(shipped_dir() / "lenses" / "GoPro_HERO9_Black_Wide_16by9.json")
    corr = Correction(lens=lens, framing=framing)
    layouts = (FULL, CHROMA)
    mk = lambda vals: replace(corr, lam=LambdaField((0.0, 180.0), vals)).transform(160, 90)  # noqa: E731
    tab = DirectionTable(mk((0.0, 1.0)), layouts, (0.0, 1.0))
    assert tab.error_px <= TABLE_BUDGET_PX
    for vals in [(0.0, 1.0), (0.5, 0.2), (1.0, 0.0)]:
        assert _check(tab, mk(vals), layouts) <= TOL_PX


def test_refuses_what_it_cannot_serve() -> None:
    from zbvideo.geometry.lens import Calibration, Lens, LensModel

    tf = _tf(LambdaField((0.0, 180.0), (0.0, 1.0)), 32, 18, 100.0, Framing.CORNERS)
    with pytest.raises(ValueError, match="within"):
        DirectionTable(tf, (FULL,), (0.5, 0.2))
    tangential = Lens(LensModel.RADTAN, 64, 36, 40.0, 40.0, 31.5, 17.5,
                      (-0.1, 0.01, 0.002, -0.001))
    tf = Correction(lens=Calibration(tangential),
                    lam=LambdaField((0.0, 180.0), (0.0, 1.0))).transform(64, 36)
    with pytest.raises(ValueError, match="radial"):
        DirectionTable(tf, (FULL,), (0.0, 1.0))


def test_directional_keyframed_clip_through_the_cli(tmp_path, run_cli) -> None:
    """λ per direction keyed over a clip: every frame comes from the table
    (``grids_tabulated``, no exact grid built), the first and last frames are the static
    ``--lambda-at`` corrections of the two keys up to the table's tolerance (FFV1 output
    compared sample by sample: a shift ≤ 0.05 px moves a sample by a fraction of the
    local contrast), and λ changes the frames between."""
    import json

    import av
    from media import make_clip

    clip = tmp_path / "in.mkv"
    make_clip(clip, codec="ffv1", size=(96, 64), n_frames=30, rate=25)
    kf = tmp_path / "dir.toml"
    kf.write_text("[[key]]\ntime = 0\nlambda = 0\ndirections = { 0 = 0.0, 180 = 0.0 }\n"
                  "[[key]]\ntime = 1.16\nlambda = 0\ndirections = { 0 = 1.0, 180 = 0.2 }\n")
    geo = ["--hfov", "120", "--codec", "ffv1", "--framing", "fit", "--quiet"]
    r = run_cli("correct", clip, "-o", tmp_path / "k.mkv", "--keyframes", kf, *geo, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    summary = out["keyframes"]
    assert summary["mode"] == "table" and summary["grids_tabulated"] == 30
    assert out["grids_built"] == 0
    for name, at in (("a", "0:0,180:0"), ("b", "0:1,180:0.2")):
        r = run_cli("correct", clip, "-o", tmp_path / f"{name}.mkv", "--lambda-at", at, *geo)
        assert r.returncode == 0, r.stderr

    def luma(path):
        with av.open(str(path)) as c:
            return [f.to_ndarray(format="gray").astype(int) for f in c.decode(video=0)]

    k, a, b = luma(tmp_path / "k.mkv"), luma(tmp_path / "a.mkv"), luma(tmp_path / "b.mkv")
    # A source moved by δ px changes an interpolated sample by at most about δ times the
    # range of its 3×3 neighbourhood; δ ≤ 0.05 px (tolerance) + 1/32 px (fixed-point
    # placing), so 0.1 × range, plus 1 code of rounding.
    import cv2

    for got, want in ((k[0], a[0]), (k[-1], b[-1])):
        w8, ker = want.astype(np.uint8), np.ones((3, 3), np.uint8)
        local = cv2.dilate(w8, ker).astype(int) - cv2.erode(w8, ker).astype(int)
        assert (np.abs(got - want) <= 0.1 * local + 1).all()
    assert np.abs(k[15] - a[15]).max() > 8 and np.abs(k[15] - b[15]).max() > 8


def test_a_field_too_steep_for_the_angle_table_reads_lambda_per_sample(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # λ from 0 to 1 within 1° of direction (three keys, so not smooth steps): reading
    # λ(φ) between the table's 8192 angles misplaces sources by 0.2 px here (about 1 px
    # at 4K); the frame evaluates λ at every sample's own angle instead (counted), and
    # stays within the tolerance. A smooth field keeps the table.
    import zbvideo.maps.table as dt

    w, h = 640, 360
    steep = LambdaField((30.0, 30.5, 31.0), (0.0, 0.5, 1.0))
    smooth = LambdaField((0.0, 120.0, 240.0), (0.0, 0.5, 1.0))
    tab = DirectionTable(_tf(smooth, w, h, 150.0, Framing.FIT), (FULL,), (0.0, 1.0))
    assert _check(tab, _tf(smooth, w, h, 150.0, Framing.FIT), (FULL,)) <= TOL_PX
    assert tab.exact_lambda_frames == 0
    assert _check(tab, _tf(steep, w, h, 150.0, Framing.FIT), (FULL,)) <= TOL_PX
    assert tab.exact_lambda_frames == 1
    monkeypatch.setattr(dt, "LAMBDA_BUDGET_PX", math.inf)  # the guard off: out of tolerance
    g = tab.grids(_tf(steep, w, h, 150.0, Framing.FIT))[0]
    e = build_grid(_tf(steep, w, h, 150.0, Framing.FIT))
    both = np.ones(g.shape, bool)
    for v in (g.valid, e.valid):
        both &= True if v is None else v
    assert float(np.abs(g.map_x - e.map_x)[both].max()) > TOL_PX
