"""Equation 1 (forward, inverse, derivatives) and the per-angle λ field.

Reference values are derived in the comments from the closed forms of
docs/maths.md §2: ``ρ(θ) = λ tanθ/tanΘ + (1-λ) tan(θ/2)/tan(Θ/2)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry import projection as P
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import (
    LambdaField,
    check_lambda,
    d2rho_dr2,
    drho_dr,
    inverse_r,
    inverse_t,
    inverse_theta,
    rho_of_r,
    rho_of_theta,
)

#: λ values that stress the solver: the ends exactly, tiny and nearly-one values.
HARD_LAMBDAS = (0.0, 1e-300, 1e-12, 1e-6, 0.1, 0.5, 0.9, 1.0 - 1e-12, 1.0)
#: Horizontal fields of view (16:9 picture): 1° to 179.9° (corner Θ up to 89.956°).
HARD_FOVS = (1.0, 30.0, 90.0, 120.0, 150.0, 170.0, 179.0, 179.9)


def _corner(fov: float) -> tuple[float, float]:
    """(R, Θ) of a 1920×1080 picture of horizontal field of view ``fov`` degrees."""
    R = Camera.from_hfov(1920, 1080, fov).corner_radius()
    return R, math.atan(R)


# -- Equation 1 at known points ----------------------------------------------------------

def test_lambda_one_is_perspective() -> None:
    # λ = 1: ρ = tanθ/tanΘ = r/R exactly (plain perspective rescaled to ρ(R) = 1).
    R = math.tan(math.radians(60.0))
    r = np.linspace(0.0, 1.1 * R, 101)
    np.testing.assert_allclose(rho_of_r(r, 1.0, R), r / R, rtol=1e-15, atol=0)
    np.testing.assert_allclose(rho_of_theta(np.arctan(r), 1.0, math.atan(R)), r / R,
                               rtol=1e-14, atol=1e-300)


def test_lambda_zero_is_stereographic() -> None:
    # λ = 0: ρ = tan(θ/2)/tan(Θ/2).
    Th = math.radians(70.0)
    th = np.linspace(0.0, math.radians(89.0), 91)
    expected = np.tan(th / 2) / math.tan(Th / 2)
    np.testing.assert_allclose(rho_of_theta(th, 0.0, Th), expected, rtol=1e-15)
    np.testing.assert_allclose(rho_of_r(np.tan(th), 0.0, math.tan(Th)), expected, rtol=1e-14)


def test_reference_values() -> None:
    # Θ = 45° (R = 1), λ = 0, θ = 30°: ρ = tan 15°/tan 22.5° = (2-√3)/(√2-1) = 0.646862...
    assert rho_of_theta(math.radians(30), 0.0, math.radians(45)) == pytest.approx(
        (2 - math.sqrt(3)) / (math.sqrt(2) - 1), rel=1e-15)
    # Θ = 60° (R = √3), λ = 1/2, θ = 30° (r = 1/√3):
    # ρ = ½ (1/√3)/√3 + ½ tan15°/tan30° = 1/6 + ½ (2-√3)√3 = 1/6 + √3 - 3/2.
    want = 1 / 6 + math.sqrt(3) - 1.5
    assert rho_of_theta(math.radians(30), 0.5, math.radians(60)) == pytest.approx(want, rel=1e-14)
    assert rho_of_r(1 / math.sqrt(3), 0.5, math.sqrt(3)) == pytest.approx(want, rel=1e-14)
    assert inverse_theta(want, 0.5, math.radians(60)) == pytest.approx(math.radians(30), rel=1e-14)


@pytest.mark.parametrize("fov", HARD_FOVS)
@pytest.mark.parametrize("lam", HARD_LAMBDAS)
def test_boundary_conditions(fov: float, lam: float) -> None:
    # ρ(0) = 0 and ρ(R) = 1 (the paper's boundary condition), in both forms.
    R, Th = _corner(fov)
    assert rho_of_r(0.0, lam, R) == 0.0
    assert rho_of_theta(0.0, lam, Th) == 0.0
    assert rho_of_r(R, lam, R) == pytest.approx(1.0, rel=1e-14)
    assert rho_of_theta(Th, lam, Th) == pytest.approx(1.0, rel=1e-14)
    assert inverse_r(1.0, lam, R) == pytest.approx(R, rel=1e-12)
    assert inverse_r(0.0, lam, R) == 0.0


def test_derivative_at_zero_closed_form() -> None:
    # d tan(θ/2)/dr at r = 0 is ½ (tan(θ/2) = r/(√(1+r²)+1) ≈ r/2), so
    # ρ'(0) = λ/R + (1-λ)/(2 tan(Θ/2)).
    for fov in HARD_FOVS:
        R, Th = _corner(fov)
        for lam in HARD_LAMBDAS:
            want = lam / R + (1 - lam) / (2 * math.tan(Th / 2))
            assert drho_dr(0.0, lam, R) == pytest.approx(want, rel=1e-15)
    # ρ''(0) = 0 (the paper's condition; Equation 1 is odd in r).
    assert d2rho_dr2(0.0, 0.3, 1.5) == 0.0


@pytest.mark.parametrize("lam", [0.0, 0.37, 1.0])
def test_derivatives_match_finite_differences(lam: float) -> None:
    R = math.tan(math.radians(65.0))
    r = np.linspace(0.05, 1.05 * R, 57)
    h = 1e-5
    fd1 = (rho_of_r(r + h, lam, R) - rho_of_r(r - h, lam, R)) / (2 * h)
    np.testing.assert_allclose(drho_dr(r, lam, R), fd1, rtol=1e-8, atol=1e-10)
    fd2 = (drho_dr(r + h, lam, R) - drho_dr(r - h, lam, R)) / (2 * h)
    np.testing.assert_allclose(d2rho_dr2(r, lam, R), fd2, rtol=1e-6, atol=1e-9)
    # Only the stereographic term curves, and it is concave: ρ'' ≤ 0.
    assert np.all(d2rho_dr2(r, lam, R) <= 0.0)


def test_broadcasting_and_shapes() -> None:
    r = np.linspace(0, 2, 12).reshape(3, 4)
    lam = np.array([0.0, 0.25, 0.5, 1.0])
    rho = rho_of_r(r, lam, 2.0)
    assert rho.shape == (3, 4) and rho.dtype == np.float64
    back = inverse_r(rho, lam, 2.0)
    np.testing.assert_allclose(back, r, rtol=1e-13, atol=1e-300)
    assert inverse_t(np.float64(0.5), 0.5, 1.0).shape == ()


def test_nan_and_negative_rho_give_nan() -> None:
    out = inverse_t(np.array([np.nan, -0.1, 0.2]), 0.5, 1.0)
    assert np.isnan(out[0]) and np.isnan(out[1]) and np.isfinite(out[2])
    assert np.isnan(inverse_r(np.nan, 0.0, 1.0))


def test_inverse_r_nan_past_ninety_degrees() -> None:
    # λ = 0 at a 120° picture: ρ large enough asks for a ray at ≥ 90° (t ≥ 1), not on the plane.
    R = math.tan(math.radians(60.0))
    T = math.tan(math.radians(30.0))
    t = inverse_t(1.0 / T * 1.01, 0.0, math.atan(R))  # ρ = t/T with t = 1.01
    assert t == pytest.approx(1.01, rel=1e-15)
    assert np.isnan(inverse_r(1.01 / T, 0.0, R))


# -- inverse accuracy ------------------------------------------------------------------

@pytest.mark.parametrize("fov", HARD_FOVS)
def test_inverse_accuracy_grid(fov: float) -> None:
    # Every λ in a dense set (ends, tiny, near 1) × radii from 0 to 1.05 × the corner.
    R, Th = _corner(fov)
    lams = np.r_[HARD_LAMBDAS, np.logspace(-15, -1, 8), np.linspace(0, 1, 21)]
    r = np.r_[0.0, 1e-300, 1e-12, np.linspace(0.0, 1.05 * R, 2001)[1:]]
    L, RR = np.meshgrid(lams, r)
    # exact t = tan(θ/2) from r, cancellation-free.
    t_true = RR / (np.sqrt(RR * RR + 1.0) + 1.0)
    rho = rho_of_r(RR, L, R)
    t = inverse_t(rho, L, Th)
    rel = np.abs(t - t_true) / np.where(t_true > 0, t_true, 1.0)
    assert rel.max() <= 1e-13  # the issue asks 1e-12; ρ's own rounding costs ~1e-14 at 179.9°
    # θ = 2 atan t: relative accuracy carries over.
    th = inverse_theta(rho, L, Th)
    rel_th = np.abs(th - np.arctan(RR)) / np.where(RR > 0, np.arctan(RR), 1.0)
    assert rel_th.max() <= 1e-13
    # r = 2t/(1-t²) amplifies t's rounding by (1+t²)/(1-t²) ~ r near 90°; still ≤ 1e-12.
    back = inverse_r(rho, L, R)
    rel_r = np.abs(back - RR) / np.where(RR > 0, RR, 1.0)
    assert rel_r.max() <= 1e-12


def test_newton_iterations_are_few(monkeypatch: pytest.MonkeyPatch) -> None:
    # The solver's iteration cap is a module constant read on every call, so capping it
    # shows how many Newton steps reach full accuracy (the code is not slowed for this).
    lams = np.r_[HARD_LAMBDAS, np.logspace(-15, -1, 15), np.linspace(0, 1, 41)]

    def worst(fovs: tuple[float, ...], cap: int) -> float:
        monkeypatch.setattr(P, "_MAX_NEWTON", cap)
        out = 0.0
        for fov in fovs:
            R, Th = _corner(fov)
            L, RR = np.meshgrid(lams, np.linspace(0.0, 1.05 * R, 4001))
            t_true = RR / (np.sqrt(RR * RR + 1.0) + 1.0)
            t = inverse_t(rho_of_r(RR, L, R), L, Th)
            out = max(out, float(np.max(np.abs(t - t_true) / np.where(RR > 0, t_true, 1.0))))
        return out

    # Measured: 6 steps up to 120°, 8 up to 170°, 14 at 179.9° (the start value is the
    # quadratic root near the pole at θ = 90°, where Newton steps only double 1 - t).
    assert worst((1.0, 60.0, 90.0, 120.0), 6) <= 1e-13
    assert worst((150.0, 170.0), 8) <= 1e-13
    assert worst((179.0, 179.9), 16) <= 1e-13
    # ...and fewer steps are not enough: the counts above are tight, not padding.
    assert worst((120.0,), 3) > 1e-13


# -- property tests --------------------------------------------------------------------

fovs = st.floats(1.0, 179.9)
lams_st = st.one_of(st.sampled_from(HARD_LAMBDAS), st.floats(0.0, 1.0))
# Radii as fractions of R. Subnormal floats (below 2.2e-308) are left out: there ρ ≈ r/(2T)
# underflows to 0, so no float arithmetic keeps ρ strictly increasing, and no picture has
# such radii (hypothesis found ρ(5e-324) == ρ(0)).
fractions = st.floats(0.0, 1.05, allow_subnormal=False)


@settings(max_examples=300, deadline=None)
@given(fov=fovs, lam=lams_st, frac=fractions)
def test_roundtrip_theta_rho_theta(fov: float, lam: float, frac: float) -> None:
    R, Th = _corner(fov)
    th = math.atan(frac * R)  # radius from 0 to 1.05 × corner
    rho = rho_of_theta(th, lam, Th)
    assert np.isfinite(rho) and rho >= 0
    assert inverse_theta(rho, lam, Th) == pytest.approx(th, rel=1e-13, abs=1e-300)


@settings(max_examples=300, deadline=None)
@given(fov=fovs, lam=lams_st, rho=st.floats(0.0, 1.02))
def test_roundtrip_rho_theta_rho(fov: float, lam: float, rho: float) -> None:
    R, Th = _corner(fov)
    th = inverse_theta(rho, lam, Th)
    assert 0.0 <= th < math.pi / 2
    # ρ(θ) is steep near 90° (ρ' ~ λ/(R cos²θ)), so compare with ρ's own condition:
    # relative error ≤ (few ulp of θ) × θ ρ'(θ)/ρ.
    back = rho_of_theta(th, lam, Th)
    dr = float(drho_dr(math.tan(th), lam, R)) / math.cos(th) ** 2
    cond = 1.0 + (th * dr / rho if rho > 0 else 0.0)
    assert back == pytest.approx(rho, rel=4e-16 * cond + 1e-14, abs=1e-300)


@settings(max_examples=200, deadline=None)
@given(fov=fovs, lam=lams_st, a=fractions, b=fractions)
def test_rho_monotone_in_r(fov: float, lam: float, a: float, b: float) -> None:
    R, _ = _corner(fov)
    lo, hi = sorted((a * R, b * R))
    if hi > lo * (1 + 1e-12):
        assert rho_of_r(lo, lam, R) < rho_of_r(hi, lam, R)
        assert drho_dr(lo, lam, R) > 0


@pytest.mark.parametrize("fov", HARD_FOVS)
@pytest.mark.parametrize("lam", [0.0, 1e-12, 0.5, 1.0])
def test_monotone_dense(fov: float, lam: float) -> None:
    R, _ = _corner(fov)
    r = np.linspace(0.0, 1.05 * R, 100001)
    rho = rho_of_r(r, lam, R)
    assert np.all(np.diff(rho) > 0)
    back = inverse_r(np.linspace(0.0, float(rho[-1]), 100001), lam, R)
    assert np.all(np.diff(back) > 0)


# -- check_lambda ----------------------------------------------------------------------

@pytest.mark.parametrize("bad", [-1e-9, 1.0 + 1e-9, float("nan"), float("inf")])
def test_check_lambda_rejects(bad: float) -> None:
    with pytest.raises(InvalidArgumentError, match=r"outside \[0, 1\]"):
        check_lambda(bad, 1.0)


def test_check_lambda_wide_angle() -> None:
    check_lambda(0.0, math.radians(95))  # stereographic is defined past 90°
    with pytest.raises(GeometryError, match="only lambda 0"):
        check_lambda(0.1, math.radians(95))
    with pytest.raises(GeometryError):
        check_lambda(0.0, math.pi)


# -- λ field ---------------------------------------------------------------------------

def _keys() -> st.SearchStrategy[list[tuple[float, float]]]:
    return st.lists(
        st.tuples(st.integers(0, 359), st.floats(0.0, 1.0)), min_size=1, max_size=7,
        unique_by=lambda kv: kv[0],
    )


@settings(max_examples=150, deadline=None)
@given(keys=_keys(), phi=st.floats(-20.0, 20.0))
def test_field_range_and_period(keys: list[tuple[float, float]], phi: float) -> None:
    f = LambdaField.from_pairs([(float(a), v) for a, v in keys])
    vals = [v for _, v in keys]
    lam = float(f(phi))
    assert min(vals) <= lam <= max(vals)
    assert 0.0 <= lam <= 1.0
    # Periodic: φ and φ + 2π (and - 2π) give the same λ.
    assert float(f(phi + 2 * math.pi)) == pytest.approx(lam, abs=1e-12)
    assert float(f(phi - 2 * math.pi)) == pytest.approx(lam, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(keys=_keys())
def test_field_no_overshoot_between_keys(keys: list[tuple[float, float]]) -> None:
    f = LambdaField.from_pairs([(float(a), v) for a, v in keys])
    a = [*f.angles_deg, f.angles_deg[0] + 360.0]
    v = [*f.values, f.values[0]]
    for i in range(len(a) - 1):
        # PCHIP is monotone on each interval between keys: λ stays between its two keys.
        deg = np.linspace(a[i], a[i + 1], 97)
        lam = f(np.radians(deg))
        assert lam.min() >= min(v[i], v[i + 1]) - 1e-12
        assert lam.max() <= max(v[i], v[i + 1]) + 1e-12
        d = np.diff(lam)
        assert np.all(d >= -1e-12) or np.all(d <= 1e-12)
        # Keys are interpolated exactly.
        assert float(f(math.radians(a[i]))) == pytest.approx(v[i], abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(keys=_keys(), at=st.floats(0.0, 360.0))
def test_field_is_c1(keys: list[tuple[float, float]], at: float) -> None:
    # One-sided slopes agree (C¹), at the seam φ = 0 and anywhere else. With keys ≥ 1° apart
    # PCHIP's |λ''| ≲ 6/(1°)² ≈ 2e4 per rad², so the slopes differ by ≲ 2e4·h.
    f = LambdaField.from_pairs([(float(a), v) for a, v in keys])
    h = 1e-7
    for phi in (0.0, math.radians(at)):
        left = (float(f(phi)) - float(f(phi - h))) / h
        right = (float(f(phi + h)) - float(f(phi))) / h
        assert abs(left - right) <= 5e-3 + 1e-6 * max(abs(left), abs(right))


def test_field_jump_between_neighbouring_keys() -> None:
    # 0 at 0°, 1 at 1°: a step over one degree, monotone up there, monotone down the long way.
    f = LambdaField.parse("0:0,1:1")
    up = f(np.radians(np.linspace(0.0, 1.0, 1001)))
    assert up[0] == 0.0 and up[-1] == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(up) >= 0)
    down = f(np.radians(np.linspace(1.0, 360.0, 3591)))
    assert np.all(np.diff(down) <= 1e-15)
    assert down.min() >= 0.0 and down.max() <= 1.0


def test_field_fig7c_and_parse() -> None:
    # The paper's Fig. 7c: λ from 0 to 1 across the image.
    f = LambdaField.parse("0:0.0,90:0.5,180:1.0")
    got = f(np.radians([0.0, 90.0, 180.0, 360.0, -180.0]))
    np.testing.assert_allclose(got, [0.0, 0.5, 1.0, 0.0, 1.0], atol=1e-12)
    assert f.describe() == "0:0,90:0.5,180:1"
    assert not f.is_constant and f.max == 1.0
    c = LambdaField.constant(0.25)
    assert c.is_constant and np.all(c(np.linspace(-7, 7, 9)) == 0.25)
    # Angles are taken modulo 360 and sorted.
    g = LambdaField.parse("370:0.2, -90:0.7")
    assert g.angles_deg == (10.0, 270.0) and g.values == (0.2, 0.7)


@pytest.mark.parametrize("text, msg", [
    ("0:0,180", "not DEG:LAMBDA"),
    ("a:0.5", "not DEG:LAMBDA"),
    ("0:1.5", r"outside \[0, 1\]"),
    ("0:0,360:1", "repeat an angle"),
    ("nan:0.5", "not a finite angle"),
])
def test_field_parse_errors(text: str, msg: str) -> None:
    with pytest.raises(InvalidArgumentError, match=msg):
        LambdaField.parse(text)


def test_rho_of_r_strictly_increasing_at_the_smallest_normal_radii() -> None:
    # The domain edge of the property test above, kept as an explicit case.
    tiny, R = np.finfo(np.float64).tiny, 0.5108320120794216
    for lam in (0.0, 0.5, 1.0):
        assert 0.0 < rho_of_r(tiny, lam, R) < rho_of_r(2 * tiny, lam, R)
