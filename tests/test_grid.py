"""Remap grids: table path against the exact map, chroma siting, large and tiny frames."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from zbvideo.errors import GeometryError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.grid import PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.maps import static as S
from zbvideo.maps.static import build_grid, max_grid_error

CONST = LambdaField.constant


@pytest.mark.parametrize("fov, lam, framing", [
    (120.0, 0.0, Framing.CORNERS),
    (120.0, 0.5, Framing.CORNERS),
    (170.0, 0.0, Framing.CORNERS),
    (150.0, 0.25, Framing.FIT),
    (100.0, 1.0, Framing.HFOV),
])
def test_table_matches_exact_at_4k(fov: float, lam: float, framing: Framing) -> None:
    # The constant-λ path interpolates a 1-D table in ρ²; the exact path solves every pixel.
    # On a row subsample of a 3840 × 2160 grid they agree to ≤ 1e-3 px (measured ≈ 2e-4:
    # float32 rounding of coordinates up to 3840, ulp 2.4e-4, dominates the 1e-5 table error).
    tf = ViewTransform(Camera.from_hfov(3840, 2160, fov), CONST(lam), framing)
    g = build_grid(tf)
    assert g.shape == (2160, 3840)
    assert max_grid_error(tf, g, rows=101) <= 1e-3
    # The validity mask matches the exact map's NaNs on those rows.
    sel = np.arange(0, 2160, 101)
    u, _ = tf.source_coords(np.arange(3840.0), sel.astype(float))
    valid = np.ones((sel.size, 3840), bool) if g.valid is None else g.valid[sel]
    assert np.array_equal(np.isfinite(u), valid)


def test_table_error_small_at_small_size() -> None:
    # Without float32's large-coordinate rounding the table itself is checked: ≤ 1e-5 px plus
    # float32 half-ulp of coordinates < 256 (1.5e-5).
    tf = ViewTransform(Camera.from_hfov(256, 144, 150.0), CONST(0.3))
    assert max_grid_error(tf, build_grid(tf)) <= S.TABLE_TOLERANCE_PX + 1.6e-5


def test_per_angle_grid_is_exact() -> None:
    tf = ViewTransform(Camera.from_hfov(320, 180, 140.0), LambdaField.parse("0:0,1:1,200:0.6"))
    g = build_grid(tf)
    u, v = tf.source_coords(np.arange(320.0), np.arange(180.0))
    np.testing.assert_array_equal(g.map_x, u.astype(np.float32))
    np.testing.assert_array_equal(g.map_y, v.astype(np.float32))


@pytest.mark.parametrize("siting", ["left", "center", "topleft", "bottom"])
@pytest.mark.parametrize("lam", [CONST(0.0), LambdaField.parse("0:0,180:1")])
def test_chroma_grid_equals_luma_map_at_chroma_sites(siting: str, lam: LambdaField) -> None:
    # 4:2:0 chroma sample (i, j) sits at luma (2i + ox, 2j + oy), ox/oy from the siting
    # (left: (0, ½); center: (½, ½); topleft: (0, 0); bottom: (½, 1)). Its source is the exact
    # luma map there, (U, V), which is chroma position ((U - ox)/2, (V - oy)/2) of the input
    # chroma plane (same siting). Odd sizes: the plane is ceil(W/2) × ceil(H/2).
    w, h = 161, 91
    tf = ViewTransform(Camera.from_hfov(w, h, 130.0), lam)
    lay = PlaneLayout.chroma(2, 2, siting)
    ox, oy = {"left": (0, 0.5), "center": (0.5, 0.5), "topleft": (0, 0), "bottom": (0.5, 1)}[
        siting]
    assert (lay.offset_x, lay.offset_y) == (ox, oy)
    g = build_grid(tf, lay)
    assert g.shape == (46, 81)
    U, V = tf.source_coords(2 * np.arange(81.0) + ox, 2 * np.arange(46.0) + oy)
    ok = np.isfinite(U)
    assert ok.all() == (g.valid is None)
    err = np.hypot(g.map_x - (U - ox) / 2, g.map_y - (V - oy) / 2)
    assert np.max(err[ok]) <= 1e-4
    assert max_grid_error(tf, g, lay) <= 1e-3


def test_chroma_siting_matters() -> None:
    # Left and center siting put chroma samples ½ luma px apart horizontally: their grids
    # differ by ¼ chroma px times the local scale of the map (measured max 0.42 at 140°,
    # λ = 0, where the margins are compressed). A siting-blind grid would lose that.
    tf = ViewTransform(Camera.from_hfov(320, 180, 140.0), CONST(0.0))
    a = build_grid(tf, PlaneLayout.chroma(2, 2, "left"))
    b = build_grid(tf, PlaneLayout.chroma(2, 2, "center"))
    assert 0.05 < float(np.max(np.abs(a.map_x - b.map_x))) <= 0.5
    # 4:2:2 (horizontal only): rows co-sited with luma.
    lay = PlaneLayout.chroma(2, 1, "left")
    assert (lay.sub_x, lay.sub_y, lay.offset_x, lay.offset_y) == (2, 1, 0.0, 0.0)
    with pytest.raises(GeometryError, match="chroma location"):
        PlaneLayout.chroma(2, 2, "middle")


def test_grid_is_read_only_and_invalid_marked() -> None:
    tf = ViewTransform(Camera.from_hfov(160, 90, 150.0), CONST(0.0), Framing.FIT)
    g = build_grid(tf)
    assert g.map_x.dtype == np.float32 and g.map_y.dtype == np.float32
    assert g.valid is not None and not g.valid.all()
    with pytest.raises(ValueError):
        g.map_x[0, 0] = 1.0
    with pytest.raises(ValueError):
        g.valid[0, 0] = True
    assert np.all(g.map_x[~g.valid] == -1.0) and np.all(g.map_y[~g.valid] == -1.0)
    assert g.nbytes == 2 * 160 * 90 * 4 + 160 * 90
    assert isinstance(g, RemapGrid)


def test_one_by_one_frame() -> None:
    for lam in (CONST(0.3), LambdaField.parse("0:0,90:1")):
        for lay in (PlaneLayout(), PlaneLayout.chroma(2, 2, "left")):
            g = build_grid(ViewTransform(Camera.from_hfov(1, 1, 120.0), lam), lay)
            assert g.shape == (1, 1) and g.valid is None
            assert np.isfinite(g.map_x).all()


def test_8k_builds_in_bounded_memory() -> None:
    # 7680 × 4320: the two float32 maps hold 7680·4320·8 B = 265 MB. build_grid works in row
    # chunks of 2^18 pixels, so its temporaries beyond the result stay small. Peak traced
    # (numpy reports to tracemalloc) measured 1.25× the maps: the final in-range test allocates
    # full-size bool planes (33 MB each) next to them.
    tf = ViewTransform(Camera.from_hfov(7680, 4320, 120.0), CONST(0.0))
    tracemalloc.start()
    try:
        g = build_grid(tf)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    maps = 7680 * 4320 * 8
    assert g.shape == (4320, 7680) and g.valid is None
    assert peak <= 1.6 * maps
    sub = np.s_[::97, ::89]
    assert np.isfinite(g.map_x[sub]).all() and np.isfinite(g.map_y[sub]).all()
    assert max_grid_error(tf, g, rows=431) <= 2e-3  # float32 ulp at 7680 is 4.9e-4
    # Per-angle λ at 8K, exact path, checked on a few rows only (the full build takes ~9 s).
    tf2 = ViewTransform(Camera.from_hfov(7680, 4320, 120.0), LambdaField.parse("0:0,1:1"))
    u, v = tf2.source_coords(np.arange(7680.0), np.array([0.0, 1000.0, 2159.5, 4319.0]))
    assert np.isfinite(u).all() and np.isfinite(v).all()
    assert u.min() >= -0.5 and u.max() <= 7679.5


def test_chunking_gives_same_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    tf = ViewTransform(Camera.from_hfov(200, 120, 140.0), LambdaField.parse("0:0.2,90:0.9"))
    a = build_grid(tf)
    monkeypatch.setattr(S, "_CHUNK_PIXELS", 1000)  # 5 rows per chunk
    b = build_grid(tf)
    np.testing.assert_array_equal(a.map_x, b.map_x)
    np.testing.assert_array_equal(a.map_y, b.map_y)
    tf = ViewTransform(Camera.from_hfov(200, 120, 140.0), CONST(0.2))
    c = build_grid(tf)
    monkeypatch.setattr(S, "_CHUNK_PIXELS", 1 << 18)
    d = build_grid(tf)
    np.testing.assert_array_equal(c.map_x, d.map_x)


def test_deterministic() -> None:
    tf = ViewTransform(Camera.from_hfov(300, 200, 125.0), CONST(0.1))
    a, b = build_grid(tf), build_grid(tf)
    assert a.map_x.tobytes() == b.map_x.tobytes() and a.map_y.tobytes() == b.map_y.tobytes()
