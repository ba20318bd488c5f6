"""Error functions K and D (paper §5.2): closed forms against the general definitions.

Reference values are derived in the comments; the general K and D are computed
by finite differences of the plane map, the radial ones in closed form, so the
agreement checks both the derivation (errata included) and the code.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.distortion import (
    eq1_errors,
    eq1_radial_parts,
    map_errors,
    plane_map,
    radial_curvature_error,
    radial_direct_view_error,
)
from zbvideo.geometry.functionals import Picture, eq1_summary, map_summary
from zbvideo.geometry.projection import LambdaField, d2rho_dr2, drho_dr, rho_of_r
from zbvideo.geometry.tradeoff import eq1_sup, lambda_from_mu, tradeoff


def _disc_R(fov_deg: float) -> float:
    return math.tan(math.radians(fov_deg) / 2.0)


# -- closed forms against finite differences of the general definitions -----------------


@pytest.mark.parametrize("fov", [30.0, 90.0, 150.0])
@pytest.mark.parametrize("lam", [0.0, 0.25, 0.6, 1.0])
def test_radial_closed_forms_match_general_definitions(fov: float, lam: float) -> None:
    R = _disc_R(fov)
    r = R * np.array([0.01, 0.3, 0.7, 1.0, 1.2])
    ang = np.array([0.0, 0.4, 1.3, 2.9, -2.2])  # any directions: the map is radial
    x, y = r * np.cos(ang), r * np.sin(ang)
    k_fd, d_fd = map_errors(plane_map(lam, R), x, y)
    k_cf, d_cf = eq1_errors(r, lam, R)
    scale_k = max(1.0, float(np.max(k_cf)))
    np.testing.assert_allclose(k_fd, k_cf, rtol=1e-6, atol=1e-9 * scale_k)
    np.testing.assert_allclose(d_fd, d_cf, rtol=1e-6, atol=1e-9)


def test_closed_forms_from_generic_parts_match_eq1_parts() -> None:
    # radial_* with the default (ρ/r - ρ')/r equals the cancellation-free Eq. 1 parts.
    R, lam = 1.7, 0.35
    r = np.linspace(0.05, R, 9)
    g = rho_of_r(r, lam, R) / r
    d1, d2 = drho_dr(r, lam, R), d2rho_dr2(r, lam, R)
    k, d = eq1_errors(r, lam, R)
    np.testing.assert_allclose(radial_curvature_error(r, g, d1, d2), k, rtol=1e-9)
    np.testing.assert_allclose(radial_direct_view_error(r, g, d1), d, rtol=1e-12, atol=1e-15)


def test_reference_values() -> None:
    # λ = 1, ρ = r/R: ρ' = ρ/r = 1/R, ρ'' = 0, so K = 0 and
    # D = ρ'²(1+r²)² / (ρ²(1+1/r²)) - 1 = (1+r²)² r² / (r² (1+r²)) - 1 = r².
    R = 1.3
    r = np.array([0.0, 0.2, 0.9, 1.3])
    k, d = eq1_errors(r, 1.0, R)
    np.testing.assert_array_equal(k, 0.0)
    np.testing.assert_allclose(d, r * r, rtol=1e-14, atol=1e-16)
    # λ = 0, R = 1 (90° disc), at r = 1: s(r) = r/(q+1), q = sqrt(1+r²) = √2, s(1) = √2-1.
    # ρ = s/s(1) = 1; ρ' = s'(1)/s(1), s' = 1/(q(q+1)) → ρ' = 1/(√2(√2+1)(√2-1)) = 1/√2.
    # ρ'' = s''(1)/s(1), s'' = -r(2q+1)/(q³(q+1)²) → ρ'' = -(2√2+1)/(2√2(√2+1)).
    # K = (ρ''² + 3(ρ/r - ρ')²/r²) / min(ρ'², ρ²/r²)² = 4 (ρ''² + 3(1 - 1/√2)²).
    s2 = math.sqrt(2.0)
    d2 = -(2 * s2 + 1) / (2 * s2 * (s2 + 1))
    k_ref = 4.0 * (d2 * d2 + 3.0 * (1.0 - 1.0 / s2) ** 2)
    k, d = eq1_errors(1.0, 0.0, 1.0)
    assert float(k) == pytest.approx(k_ref, rel=1e-13)
    assert float(k) == pytest.approx(2.2867965644, rel=1e-9)
    assert abs(float(d)) < 1e-15  # stereographic: conformal


def test_identity_and_linear_maps() -> None:
    rng = np.random.default_rng(7)
    x, y = rng.uniform(-2, 2, 50), rng.uniform(-2, 2, 50)
    # A linear map has no second derivatives: K = 0 (fundamental theorem of affine geometry).
    a = np.array([[1.3, 0.4], [-0.2, 0.9]])
    k, _ = map_errors(lambda u, v: (a[0, 0] * u + a[0, 1] * v, a[1, 0] * u + a[1, 1] * v),
                      x, y)
    assert np.max(np.abs(k)) < 1e-12
    # The identity of the plane is perspective: on the sphere D = r² (as λ = 1 above).
    k, d = map_errors(lambda u, v: (u, v), x, y)
    assert np.max(k) < 1e-12
    np.testing.assert_allclose(d, x * x + y * y, rtol=1e-8, atol=1e-12)


def test_lambda_one_has_no_curvature_and_lambda_zero_no_shape_error() -> None:
    pic = Picture.from_fov("hfov", 120.0, 16 / 9)
    x, y = pic.lattice(41, 23)
    r = np.hypot(x, y)
    k1, d1 = eq1_errors(r, 1.0, pic.R)
    k0, d0 = eq1_errors(r, 0.0, pic.R)
    assert np.max(k1) == 0.0
    assert np.max(d0) < 1e-14
    kf, _ = map_errors(plane_map(1.0, pic.R), x, y)
    _, df = map_errors(plane_map(0.0, pic.R), x, y)
    assert np.max(kf) < 1e-12
    assert np.max(df) < 1e-9
    assert np.min(d1[r > 0.1]) > 0.0 and np.min(k0[r > 0.1]) > 0.0


def test_limits_at_the_centre_are_finite() -> None:
    for lam in (0.0, 0.5, 1.0):
        k, d = eq1_errors(np.array([0.0, 1e-300, 1e-8]), lam, 1.0)
        assert np.all(np.isfinite(k)) and np.all(np.isfinite(d))
        assert k[0] == 0.0 and d[0] == 0.0
        assert k[2] < 1e-12 and d[2] < 1e-12
    # The generic closed form without the gap term also takes r = 0.
    k = radial_curvature_error(0.0, 1.0, 1.0, 0.0)
    assert float(k) == 0.0
    # Finite differences straddling the centre (the map is smooth there for constant λ).
    k, d = map_errors(plane_map(0.3, 1.0), 0.0, 0.0)
    assert float(k) < 1e-10 and float(d) < 1e-10


def test_per_direction_lambda_sector_matches_radial_form() -> None:
    # Equal neighbouring keys make PCHIP flat between them: λ = 0 for φ in [0°, 40°].
    field = LambdaField.parse("0:0,40:0,180:1,220:1")
    R = 1.0
    phi = math.radians(20.0)
    r = np.array([0.3, 0.6, 0.95])
    # φ = 20° points up-right on screen: the raster's y is negative.
    x, y = r * math.cos(phi), -r * math.sin(phi)
    k, d = map_errors(plane_map(field, R), x, y)
    k_ref, _d_ref = eq1_errors(r, 0.0, R)
    np.testing.assert_allclose(k, k_ref, rtol=1e-6)
    assert np.max(d) < 1e-9
    # And λ = 1 for φ in [180°, 220°].
    phi = math.radians(200.0)
    k, d = map_errors(plane_map(field, R), r * math.cos(phi), -r * math.sin(phi))
    assert np.max(k) < 1e-10
    np.testing.assert_allclose(d, r * r, rtol=1e-7)


def test_per_direction_lambda_finite_differences_converge() -> None:
    # Away from keys the per-direction map is smooth: halving the step changes little.
    field = LambdaField.parse("0:0.1,90:0.6,180:0.9,270:0.4")
    t = plane_map(field, 1.5)
    phi = np.radians([30.0, 130.0, 225.0, 300.0])
    r = np.array([0.4, 0.8, 1.2, 1.5])
    x, y = r * np.cos(phi), -r * np.sin(phi)
    k1, d1 = map_errors(t, x, y, step=1e-3)
    k2, d2 = map_errors(t, x, y, step=5e-4)
    np.testing.assert_allclose(k1, k2, rtol=1e-5)
    np.testing.assert_allclose(d1, d2, rtol=1e-7)
    assert np.all(k1 > 0.0) and np.all(d1 > 0.0)


# -- properties --------------------------------------------------------------------------

lams = st.floats(0.0, 1.0)
fovs = st.floats(5.0, 170.0)
fracs = st.floats(0.0, 1.0)
angles = st.floats(-math.pi, math.pi)


@settings(max_examples=60, deadline=None)
@given(lam=lams, fov=fovs, frac=fracs)
def test_closed_forms_nonnegative(lam: float, fov: float, frac: float) -> None:
    R = _disc_R(fov)
    k, d = eq1_errors(frac * R, lam, R)
    assert np.isfinite(k) and np.isfinite(d)
    assert k >= 0.0 and d >= 0.0


@settings(max_examples=40, deadline=None)
@given(lam=lams, fov=st.floats(10.0, 150.0), frac=st.floats(0.05, 1.0), ang=angles)
def test_general_forms_nonnegative_and_symmetric(
    lam: float, fov: float, frac: float, ang: float
) -> None:
    R = _disc_R(fov)
    r = frac * R
    x, y = r * math.cos(ang), r * math.sin(ang)
    t = plane_map(lam, R)
    # Mirror images and the diagonal swap of a radial map have the same errors.
    pts_x = np.array([x, -x, x, y])
    pts_y = np.array([y, y, -y, x])
    k, d = map_errors(t, pts_x, pts_y)
    assert np.all(k >= 0.0) and np.all(d >= 0.0)
    np.testing.assert_allclose(k, k[0], rtol=1e-6, atol=1e-9 * max(1.0, float(k[0])))
    np.testing.assert_allclose(d, d[0], rtol=1e-6, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(a=st.floats(0.0, 1.0), b=st.floats(0.0, 1.0), frac=st.floats(0.1, 1.0), ang=angles)
def test_per_direction_mirror_symmetry(a: float, b: float, frac: float, ang: float) -> None:
    # λ keyed symmetrically about both axes: K, D are symmetric under x → -x and y → -y.
    field = LambdaField.from_pairs([(0, a), (90, b), (180, a), (270, b)])
    R = 1.2
    r = frac * R
    x, y = r * math.cos(ang), r * math.sin(ang)
    k, d = map_errors(plane_map(field, R), np.array([x, -x, x]), np.array([y, y, -y]))
    assert np.all(k >= 0.0) and np.all(d >= 0.0)
    np.testing.assert_allclose(k, k[0], rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(d, d[0], rtol=1e-6, atol=1e-9)


# -- functionals -------------------------------------------------------------------------


def test_quadrature_weights_and_exact_means() -> None:
    rect = Picture(-1.0, 2.0, -0.5, 0.75)
    x, y, w = rect.quadrature(8)
    assert w.sum() == pytest.approx(1.0, abs=1e-14)
    # Mean of x² + y² over [x0,x1]×[y0,y1] = (x0²+x0x1+x1²)/3 + (y0²+y0y1+y1²)/3.
    ref = (1 - 2 + 4) / 3 + (0.25 - 0.375 + 0.5625) / 3
    assert w @ (x * x + y * y) == pytest.approx(ref, rel=1e-13)
    disc = Picture.disc(90.0)
    x, y, w = disc.quadrature(8)
    assert w @ (x * x + y * y) == pytest.approx(0.5, rel=1e-13)  # ∫r² r dr / ∫r dr = R²/2


def test_summary_reference_values_lambda_one() -> None:
    # λ = 1: D = r², so D_sup = R² (the corner) and the mean over the centred rectangle
    # [-a, a] × [-b, b] is (a² + b²)/3; over the disc R²/2. K = 0 throughout.
    pic = Picture.from_fov("hfov", 90.0, 16 / 9)  # a = tan 45° = 1, b = 9/16
    s = eq1_summary(1.0, pic)
    assert s.k_sup == 0.0 and s.k_l1 == 0.0
    assert s.d_sup == pytest.approx(1.0 + (9 / 16) ** 2, rel=1e-12)
    assert s.d_l1 == pytest.approx((1.0 + (9 / 16) ** 2) / 3.0, rel=1e-12)
    disc = eq1_summary(1.0, Picture.disc(90.0))
    assert disc.d_sup == pytest.approx(1.0, rel=1e-12)
    assert disc.d_l1 == pytest.approx(0.5, rel=1e-12)


def test_rectangle_sup_equals_disc_sup_and_general_summary_agrees() -> None:
    pic = Picture.from_fov("dfov", 100.0, 4 / 3)
    disc = Picture(disc_radius=pic.R)
    for lam in (0.0, 0.4, 0.9):
        rect_s, disc_s = eq1_summary(lam, pic), eq1_summary(lam, disc)
        assert rect_s.k_sup == pytest.approx(disc_s.k_sup, rel=1e-12)
        assert rect_s.d_sup == pytest.approx(disc_s.d_sup, rel=1e-12)
        # Finite differences on a lattice: the lattice sup can only be lower.
        gen = map_summary(plane_map(lam, pic.R), pic, n=24, n_sup=65)
        assert gen.k_sup <= rect_s.k_sup * (1 + 1e-6) + 1e-12
        assert gen.k_sup == pytest.approx(rect_s.k_sup, rel=2e-3, abs=1e-9)
        assert gen.d_sup == pytest.approx(rect_s.d_sup, rel=2e-3, abs=1e-9)
        assert gen.k_l1 == pytest.approx(rect_s.k_l1, rel=1e-6, abs=1e-9)
        assert gen.d_l1 == pytest.approx(rect_s.d_l1, rel=1e-6, abs=1e-9)


def test_figure6_monotone_in_lambda() -> None:
    # Paper Figure 6 (90° field of view): K falls from its λ = 0 value to 0 at λ = 1,
    # D rises from 0 to D(λ=1) = R² = 1.
    lam = np.linspace(0.0, 1.0, 21)
    ks, ds = eq1_sup(lam, 1.0)
    assert np.all(np.diff(ks) < 0.0)
    assert np.all(np.diff(ds) > 0.0)
    assert ks[-1] == 0.0 and ds[0] < 1e-14
    assert ds[-1] == pytest.approx(1.0, rel=1e-12)
    assert ks[0] == pytest.approx(2.2867965644, rel=1e-9)  # K at the rim, derived above


# -- λ from μ ----------------------------------------------------------------------------


@pytest.mark.parametrize("R", [1.0, math.hypot(math.tan(math.radians(60)), 0.97)])
def test_lambda_from_mu_ends_monotone_and_optimal(R: float) -> None:
    assert lambda_from_mu(0.0, R) == 0.0
    assert lambda_from_mu(1.0, R) == 1.0
    mus = np.linspace(0.0, 1.0, 9)
    lams = [lambda_from_mu(float(m), R) for m in mus]
    assert all(b >= a - 1e-8 for a, b in itertools.pairwise(lams))
    assert 0.0 < lams[1] and lams[-2] < 1.0
    # The chosen λ is no worse than any λ of a fine grid.
    grid = np.linspace(0.0, 1.0, 101)
    ks, ds = eq1_sup(grid, R)
    for m, la in zip(mus[1:-1], lams[1:-1], strict=True):
        k, d = eq1_sup(np.array([la]), R)
        assert tradeoff(float(m), k, d)[0] <= np.min(tradeoff(float(m), ks, ds)) + 1e-12


@settings(max_examples=12, deadline=None)
@given(m1=st.floats(0.0, 1.0), m2=st.floats(0.0, 1.0))
def test_lambda_from_mu_is_nondecreasing(m1: float, m2: float) -> None:
    lo, hi = sorted((m1, m2))
    assert lambda_from_mu(lo, 1.0) <= lambda_from_mu(hi, 1.0) + 1e-7


def test_bad_arguments() -> None:
    with pytest.raises(InvalidArgumentError, match="mu"):
        lambda_from_mu(1.5, 1.0)
    with pytest.raises(InvalidArgumentError, match="mu"):
        lambda_from_mu(float("nan"), 1.0)
    with pytest.raises(GeometryError):
        lambda_from_mu(0.5, -1.0)
    with pytest.raises(GeometryError, match="hfov"):
        Picture.from_fov("hfov", 180.0, 1.0)
    with pytest.raises(GeometryError):
        Picture.disc(0.0)
    with pytest.raises(InvalidArgumentError):
        eq1_summary(1.2, Picture.disc(90.0))
    with pytest.raises(GeometryError):
        Picture(1.0, 0.0, 0.0, 1.0)


def test_eq1_parts_are_cancellation_free() -> None:
    # (ρ/r - ρ')/r at tiny r: the closed form r/(q(q+1)²)·(1-λ)/T against its series
    # (1-λ)/T · r/4 (q → 1); a subtraction would have lost every digit.
    R, lam = 1.0, 0.2
    T = R / (math.sqrt(2.0) + 1.0)
    r = np.array([1e-9, 1e-6])
    _, _, _, gap = eq1_radial_parts(r, lam, R)
    np.testing.assert_allclose(gap, (1 - lam) / T * r / 4.0, rtol=1e-9)


def test_lambda_for_camera_uses_the_corner_radius() -> None:
    from zbvideo.geometry.camera import Camera
    from zbvideo.geometry.tradeoff import lambda_for_camera

    # 1920×1080 at 90° horizontal: half-width tan 45° = 1, half-height 1080/1920 (pixel edges).
    cam = Camera.from_hfov(1920, 1080, 90.0)
    R = math.hypot(1.0, 1080 / 1920)
    assert cam.corner_radius() == pytest.approx(R, rel=1e-14)
    assert lambda_for_camera(0.4, cam) == pytest.approx(lambda_from_mu(0.4, R), abs=1e-6)
