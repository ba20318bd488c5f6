"""The viewing transformation: identity, framings, crop/zoom, output size, anamorphic pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Crop, Framing, ViewTransform
from zbvideo.maps.static import build_grid

CONST = LambdaField.constant


def _edges(w: int, h: int, n: int = 65) -> tuple[np.ndarray, np.ndarray]:
    """Points along the picture's boundary (pixel edges), shape (4n,) each."""
    s = np.linspace(0.0, 1.0, n)
    left, right, top, bottom = -0.5, w - 0.5, -0.5, h - 0.5
    x = np.concatenate([left + (right - left) * s, np.full(n, right),
                        right - (right - left) * s, np.full(n, left)])
    y = np.concatenate([np.full(n, top), top + (bottom - top) * s,
                        np.full(n, bottom), bottom - (bottom - top) * s])
    return x, y


def _pointwise(tf: ViewTransform, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """source_coords at scattered output points (the diagonal of the separable lattice)."""
    u, v = tf.source_coords(x, y)
    return np.diagonal(u).copy(), np.diagonal(v).copy()


def test_lambda_one_corners_is_identity() -> None:
    # λ = 1 is perspective and corners framing pins ρ(R) = 1 at R: the map is x → x.
    cam = Camera.from_hfov(96, 54, 120.0)
    tf = ViewTransform(cam, CONST(1.0))
    xs, ys = np.arange(96.0), np.arange(54.0)
    u, v = tf.source_coords(xs, ys)
    np.testing.assert_allclose(u, np.broadcast_to(xs, u.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v, np.broadcast_to(ys[:, None], v.shape), rtol=0, atol=1e-12)
    g = build_grid(tf)
    assert g.valid is None
    # float32 maps hold the integers exactly (1e-12 slack only where float64 rounding left
    # ±1e-14 at the zero column/row, representable in float32).
    assert np.max(np.abs(g.map_x - xs[None, :])) <= 1e-12
    assert np.max(np.abs(g.map_y - ys[:, None])) <= 1e-12
    i, j = tf.forward(u, v)
    np.testing.assert_allclose(i, u, atol=1e-12)
    np.testing.assert_allclose(j, v, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(lam=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)),
       fov=st.one_of(st.sampled_from([1.0, 179.9]), st.floats(1.0, 179.9)),
       ox=st.floats(-0.45, 0.45), oy=st.floats(-0.45, 0.45))
def test_corners_framing(lam: float, fov: float, ox: float, oy: float) -> None:
    # Off-centre principal points included. "corners" pins ρ(R) = 1 at the FARTHEST corner
    # (R = camera.corner_radius()): that output corner shows that input corner exactly, the
    # nearer corners show points inside the picture (they are input corners only when the
    # principal point is centred, or at λ = 1), and no output pixel is empty.
    w, h = 80, 45
    cam = Camera.from_hfov(w, h, fov, principal=((w - 1) / 2 + ox * w, (h - 1) / 2 + oy * h))
    tf = ViewTransform(cam, CONST(lam))
    corners = np.array(cam.corners_xy())
    far = int(np.argmax(np.hypot(corners[:, 0], corners[:, 1])))
    cu = np.array([-0.5, w - 0.5, w - 0.5, -0.5])
    cv = np.array([-0.5, -0.5, h - 0.5, h - 0.5])
    u, v = _pointwise(tf, cu, cv)
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(v))
    assert u[far] == pytest.approx(cu[far], abs=1e-6 * w)
    assert v[far] == pytest.approx(cv[far], abs=1e-6 * h)
    centred = abs(ox) < 1e-12 and abs(oy) < 1e-12
    if centred or lam == 1.0:
        np.testing.assert_allclose(u, cu, atol=1e-6 * w)
        np.testing.assert_allclose(v, cv, atol=1e-6 * h)
    # Every output pixel (full lattice) and every boundary point shows something.
    uu, vv = tf.source_coords(np.arange(w, dtype=float), np.arange(h, dtype=float))
    assert np.all(np.isfinite(uu)) and np.all(np.isfinite(vv))
    bu, _ = _pointwise(tf, *_edges(w, h))
    assert np.all(np.isfinite(bu))
    assert build_grid(tf).valid is None


@pytest.mark.parametrize("fov", [60.0, 120.0, 170.0])
@pytest.mark.parametrize("lam", [0.0, 0.5])
def test_fit_keeps_whole_input_visible(fov: float, lam: float) -> None:
    # Forward-map the input boundary: every point lands inside the output frame and the
    # binding edge touches the frame (the scale is as large as it can be).
    w, h = 160, 90
    cam = Camera.from_hfov(w, h, fov)
    tf = ViewTransform(cam, CONST(lam), Framing.FIT)
    x, y = _edges(w, h, 513)
    i, j = tf.forward(x, y)
    tol = 1e-6
    assert i.min() >= -0.5 - tol and i.max() <= w - 0.5 + tol
    assert j.min() >= -0.5 - tol and j.max() <= h - 0.5 + tol
    slack = min(i.min() + 0.5, w - 0.5 - i.max(), j.min() + 0.5, h - 0.5 - j.max())
    assert slack == pytest.approx(0.0, abs=1e-3)
    # Fit shrinks the picture (ρ(R) < 1 in the output), so the output corners show nothing.
    assert tf.zoom > 1.0 or lam == 1.0
    g = build_grid(tf)
    assert g.valid is not None and not g.valid[0, 0] and g.valid[h // 2, w // 2]


@pytest.mark.parametrize("principal", [None, (70.0, 40.0)])
@pytest.mark.parametrize("lam", [0.0, 0.3, 1.0])
def test_hfov_keeps_horizontal_field(lam: float, principal: tuple[float, float] | None) -> None:
    # The input's left and right edges on the principal point's row land on the output's
    # edges. Off-centre, the zoom is the larger of the two edges' needs: one edge lands on
    # its output edge, the other inside (λ < 1 enlarges the nearer edge more, so it binds).
    w, h = 160, 90
    cam = Camera.from_hfov(w, h, 120.0, principal=principal)
    tf = ViewTransform(cam, CONST(lam), Framing.HFOV)
    i, j = tf.forward(np.array([-0.5, w - 0.5]), np.array([cam.cy, cam.cy]))
    np.testing.assert_allclose(j, [cam.cy, cam.cy], atol=1e-9)
    if principal is None or lam == 1.0:
        np.testing.assert_allclose(i, [-0.5, w - 0.5], atol=1e-9)
        pinned = 1
    else:
        # cx = 70 is nearer the left edge: the left edge is pinned, the right one inside.
        assert i[0] == pytest.approx(-0.5, abs=1e-9)
        assert -0.5 < i[1] < w - 0.5 - 1.0
        pinned = 0
    # And the source of that output edge pixel is the input edge.
    edge = np.array([[-0.5, w - 0.5][pinned]])
    u, _ = _pointwise(tf, edge, np.array([cam.cy]))
    assert u[0] == pytest.approx(edge[0], abs=1e-6)


def test_crop_equals_region_of_full_map() -> None:
    # Output pixel (i, j) of a crop at (x0, y0) of the same scale is canvas pixel
    # (x0 + i, y0 + j) of the uncropped output, so the grids agree to float32 rounding.
    cam = Camera.from_hfov(160, 90, 130.0)
    for lam in (CONST(0.2), LambdaField.parse("0:0,120:1,240:0.5")):
        full = ViewTransform(cam, lam)
        crop = ViewTransform(cam, lam, crop=Crop(37, 11, 64, 48))
        assert crop.out_size == (64, 48)
        gf, gc = build_grid(full), build_grid(crop)
        np.testing.assert_allclose(gc.map_x, gf.map_x[11:59, 37:101], rtol=0, atol=2e-5)
        np.testing.assert_allclose(gc.map_y, gf.map_y[11:59, 37:101], rtol=0, atol=2e-5)


def test_crop_scaled_up_samples_between_pixels() -> None:
    # A crop shown at twice its size: output pixel i is canvas x0 - 0.5 + (i + 0.5)/2.
    cam = Camera.from_hfov(160, 90, 120.0)
    full = ViewTransform(cam, CONST(0.0))
    tf = ViewTransform(cam, CONST(0.0), crop=Crop(40, 20, 32, 18), out_size=(64, 36))
    i, j = np.arange(64.0), np.arange(36.0)
    u, v = tf.source_coords(i, j)
    uf, vf = full.source_coords(40 - 0.5 + (i + 0.5) / 2, 20 - 0.5 + (j + 0.5) / 2)
    np.testing.assert_allclose(u, uf, rtol=0, atol=1e-10)
    np.testing.assert_allclose(v, vf, rtol=0, atol=1e-10)


def test_zoom_scale_is_a_centre_crop() -> None:
    # zoom_scale 2 about the centred principal point = the central half crop at full size.
    cam = Camera.from_hfov(160, 90, 120.0)
    z = ViewTransform(cam, CONST(0.4), zoom_scale=2.0)
    c = ViewTransform(cam, CONST(0.4), crop=Crop(40, 22.5, 80, 45), out_size=(160, 90))
    xs, ys = np.arange(160.0), np.arange(90.0)
    for a, b in zip(z.source_coords(xs, ys), c.source_coords(xs, ys), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_output_size_differs_from_input() -> None:
    cam = Camera.from_hfov(160, 90, 120.0)
    full = ViewTransform(cam, CONST(0.0))
    # Same aspect, half size: output pixel i is canvas (i + 0.5) · 2 - 0.5.
    half = ViewTransform(cam, CONST(0.0), out_size=(80, 45))
    i, j = np.arange(80.0), np.arange(45.0)
    for a, b in zip(half.source_coords(i, j), full.source_coords(2 * i + 0.5, 2 * j + 0.5),
                    strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    assert build_grid(half).shape == (45, 80)
    # Another aspect: the view narrows about the centre (no stretching, no empty margin).
    sq = ViewTransform(cam, CONST(0.0), out_size=(90, 90))
    assert (sq.view.x, sq.view.y, sq.view.width, sq.view.height) == (35.0, 0.0, 90.0, 90.0)
    for a, b in zip(sq.source_coords(np.arange(90.0), np.arange(90.0)),
                    full.source_coords(35 + np.arange(90.0), np.arange(90.0)), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    assert build_grid(sq).valid is None


@settings(max_examples=60, deadline=None)
@given(lam=st.floats(0.0, 1.0), fov=st.floats(5.0, 175.0),
       x=st.floats(0.0, 159.0), y=st.floats(0.0, 89.0))
def test_forward_inverts_source_coords(lam: float, fov: float, x: float, y: float) -> None:
    cam = Camera.from_hfov(160, 90, fov)
    tf = ViewTransform(cam, CONST(lam))
    u, v = tf.source_coords(np.array([x]), np.array([y]))
    i, j = tf.forward(u, v)
    assert float(i[0, 0]) == pytest.approx(x, abs=1e-8)
    assert float(j[0, 0]) == pytest.approx(y, abs=1e-8)


def test_forward_inverts_source_coords_per_angle() -> None:
    cam = Camera.from_hfov(160, 90, 140.0)
    tf = ViewTransform(cam, LambdaField.parse("0:0,1:1,180:0.3"))
    xs, ys = np.linspace(0, 159, 41), np.linspace(0, 89, 23)
    u, v = tf.source_coords(xs, ys)
    i, j = tf.forward(u, v)
    np.testing.assert_allclose(i, np.broadcast_to(xs, i.shape), atol=1e-8)
    np.testing.assert_allclose(j, np.broadcast_to(ys[:, None], j.shape), atol=1e-8)


def test_anamorphic_equals_square_picture() -> None:
    # 144 × 108 stored at pixel aspect 4/3 is the 192 × 108 square picture squeezed by 3/4:
    # stored x ↔ square x by (x - 71.5)·4/3 = (x' - 95.5). The corrected map must commute.
    ana = ViewTransform(Camera.from_hfov(144, 108, 120.0, pixel_aspect=4 / 3), CONST(0.0))
    sq = ViewTransform(Camera.from_hfov(192, 108, 120.0), CONST(0.0))
    xs_sq = np.linspace(0, 191, 37)
    ys = np.arange(0.0, 108.0, 7.0)
    u_sq, v_sq = sq.source_coords(xs_sq, ys)
    u_a, v_a = ana.source_coords(71.5 + (xs_sq - 95.5) * 0.75, ys)
    np.testing.assert_allclose(u_a, 71.5 + (u_sq - 95.5) * 0.75, atol=1e-9)
    np.testing.assert_allclose(v_a, v_sq, atol=1e-9)
    # A circle on the sensor (square units) about the centre maps to a circle: same radius
    # in every direction, because λ is constant and the map is radial in square units.
    ang = np.linspace(0, 2 * np.pi, 73)
    rad = 40.0  # square (vertical-pixel) units
    u = 71.5 + rad * np.cos(ang) * 0.75
    v = 53.5 + rad * np.sin(ang)
    i, j = ana.forward(u, v)
    r_out = np.hypot((i - 71.5) * 4 / 3, j - 53.5)
    assert np.ptp(r_out) <= 1e-9 * rad
    assert r_out[0] > rad  # λ = 0 enlarges the centre against the corners


def test_per_angle_jump_is_finite_and_monotone_along_rays() -> None:
    # λ jumps 0 → 1 between the keys 0° and 1°: along every ray from the principal point the
    # source radius grows with the output radius, and nothing is NaN.
    cam = Camera.from_hfov(160, 90, 150.0)
    tf = ViewTransform(cam, LambdaField.parse("0:0,1:1"))
    t = np.linspace(0.0, 1.0, 301)
    for deg in (0.0, 0.25, 0.5, 0.75, 1.0, 2.0, 90.0, 180.0, 300.0, 359.5):
        phi = math.radians(deg)
        # Ray to the output boundary in direction φ (φ up on screen: y decreases).
        reach = min(80.0 / max(abs(math.cos(phi)), 1e-12), 45.0 / max(abs(math.sin(phi)), 1e-12))
        x = cam.cx + t * reach * math.cos(phi)
        y = cam.cy - t * reach * math.sin(phi)
        u, v = _pointwise(tf, x, y)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(v))
        r_src = np.hypot(u - cam.cx, v - cam.cy)
        assert np.all(np.diff(r_src) > 0)
        # The source stays on the same ray (ψ = φ).
        ang = np.arctan2(-(v[1:] - cam.cy), u[1:] - cam.cx)
        np.testing.assert_allclose(np.cos(ang - phi), 1.0, atol=1e-12)
    g = build_grid(tf)
    assert g.valid is None and np.all(np.isfinite(g.map_x)) and np.all(np.isfinite(g.map_y))


def test_one_pixel_frame() -> None:
    cam = Camera.from_hfov(1, 1, 90.0)
    for lam in (CONST(0.0), CONST(1.0), LambdaField.parse("0:0,90:1")):
        for framing in Framing:
            tf = ViewTransform(cam, lam, framing)
            g = build_grid(tf)
            assert g.shape == (1, 1) and g.valid is None
            assert float(g.map_x[0, 0]) == 0.0 and float(g.map_y[0, 0]) == 0.0


def test_bad_transform_values() -> None:
    cam = Camera.from_hfov(64, 48, 120.0)
    with pytest.raises(InvalidArgumentError, match="zoom"):
        ViewTransform(cam, CONST(0.0), zoom_scale=0.0)
    with pytest.raises(InvalidArgumentError, match="output size"):
        ViewTransform(cam, CONST(0.0), out_size=(0, 10))
    with pytest.raises(InvalidArgumentError, match="crop"):
        Crop(0, 0, -1, 10)
    with pytest.raises(InvalidArgumentError, match="X,Y,W,H"):
        Crop.parse("1,2,3")
    assert Crop.parse("1,2,3.5,4") == Crop(1, 2, 3.5, 4)
    with pytest.raises(InvalidArgumentError, match=r"outside \[0, 1\]"):
        ViewTransform(cam, CONST(1.5))
