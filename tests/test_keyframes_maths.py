"""The mathematics behind the keyframe grids: exact λ-derivatives of the radial profiles."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import FULL
from zbvideo.geometry.projection import LambdaField, dm_dlambda, inverse_r, refine_r, rho_of_r
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.keyframes import Keyframes
from zbvideo.maps.schedule import GridSchedule
from zbvideo.maps.static import radial_function
from zbvideo.settings import Correction

SIZE = (1280, 720)
RAMP = "[[key]]\ntime = 0.0\nlambda = 0.0\n[[key]]\ntime = 1.96\nlambda = 1.0\n"


def _profile(lam: float, k: float, R: float, q: np.ndarray) -> np.ndarray:
    """M̃ = r/√q with r solving Equation 1, ρ(r) = k √q (k fixed), from the geometry's solver;
    at q = 0 the limit k/ρ'(0)."""
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    root = np.sqrt(q)
    r = inverse_r(k * root, lam, R)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(root > 0, r / root, k / (lam / R + (1.0 - lam) / (2.0 * T)))


@pytest.mark.parametrize("lam", [0.0, 0.05, 0.37, 0.8, 1.0])
@pytest.mark.parametrize("dk", [0.0, 0.21, -0.4])
def test_eq1_lambda_slope_matches_a_finite_difference(lam: float, dk: float) -> None:
    # k(λ) = k0 + dk·(λ - λ0), the profile differentiated by a fourth-order central difference
    # (one-sided second-order differences at the ends of [0, 1], looser there).
    R = math.tan(math.radians(60.0)) * math.hypot(1.0, 9.0 / 16.0)
    k0 = 1.0 / R * 1.07
    q = np.linspace(0.0, 0.95 / k0**2, 801)  # ρ ≤ ~0.97: every ray shows, at every λ
    m = _profile(lam, k0, R, q)
    got = dm_dlambda(m, q, lam, R, dk)

    def f(x: float) -> np.ndarray:
        return _profile(x, k0 + dk * (x - lam), R, q)

    e = 1e-3
    if 2 * e <= lam <= 1.0 - 2 * e:
        want = (-f(lam + 2 * e) + 8 * f(lam + e) - 8 * f(lam - e) + f(lam - 2 * e)) / (12 * e)
        tol = 1e-8
    else:
        e = 1e-5
        sgn = 1.0 if lam < 0.5 else -1.0
        want = sgn * (-3.0 * f(lam) + 4.0 * f(lam + sgn * e) - f(lam + 2 * sgn * e)) / (2 * e)
        tol = 1e-6
    assert np.all(np.isfinite(got))
    assert np.max(np.abs(got - want)) <= tol * max(1.0, float(np.max(np.abs(want))))
    # q = 0 is the limit: M̃(0) = k/ρ'(0), whose derivative is known in closed form.
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    d0 = lam / R + (1.0 - lam) / (2.0 * T)
    assert got[0] == pytest.approx(dk / d0 - k0 * (1.0 / R - 1.0 / (2.0 * T)) / d0**2, rel=1e-12)


@pytest.mark.parametrize(("framing", "hfov"), [(Framing.CORNERS, 120.0), (Framing.FIT, 120.0),
                                              (Framing.FIT, 150.0), (Framing.HFOV, 150.0)])
def test_node_slopes_match_differences_of_exact_profiles(framing: Framing, hfov: float) -> None:
    # The schedule's exact ∂M̃/∂λ (zoom changing with λ under fit and hfov framing) against
    # central differences of the geometry's exact profiles, where rays show (ρ ≤ 1).
    corr = Correction(camera=CameraSpec(hfov=hfov), framing=framing)

    def tf_for(field: LambdaField) -> ViewTransform:
        return replace(corr, lam=field).transform(*SIZE)

    s = GridSchedule(Keyframes.parse(RAMP, "k.toml").track(), tf_for, (FULL,), prefetch=False)
    assert s._blend is not None
    profiles = s._blend.profiles
    assert profiles.eq1
    n = 2048
    q = profiles.grid_q(n, False)
    e = 1e-4
    for lam in (0.1, 0.3, 0.55, 0.9):
        got = profiles.on_grid(lam, n, True)

        def exact(x: float, q: np.ndarray = q) -> np.ndarray:
            tf = tf_for(LambdaField.constant(x))
            return radial_function(tf)((tf.zoom / tf.R) ** 2 * q)

        want = (exact(lam + e) - exact(lam - e)) / (2 * e)
        tf = tf_for(LambdaField.constant(lam))
        shows = q * (tf.zoom / tf.R) ** 2 <= 1.0
        scale = float(np.max(np.abs(want[shows])))
        assert np.max(np.abs(got[shows] - want[shows])) <= 1e-6 * max(scale, 1.0)


@pytest.mark.parametrize("framing", [Framing.FIT, Framing.HFOV, Framing.CORNERS])
def test_constant_lambda_forward_map_is_the_per_direction_formula_bit_for_bit(
        framing: Framing) -> None:
    # ViewTransform skips the directions (arctan2) when λ is constant: the zoom of fit and hfov
    # framing and the forward map must be what λ(φ) evaluated per sample gives, exactly.
    corr = Correction(camera=CameraSpec(hfov=130.0), framing=framing)
    for lam in (0.0, 0.35, 1.0):
        tf = replace(corr, lam=LambdaField.constant(lam)).transform(*SIZE)
        cam = tf.camera
        u, v = np.meshgrid(np.linspace(-0.5, cam.width - 0.5, 97),
                           np.linspace(-0.5, cam.height - 0.5, 55))
        x, y = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
        r = np.hypot(x, y)
        rho = rho_of_r(r, tf.lam(np.arctan2(-y, x)), tf.R)
        with np.errstate(invalid="ignore", divide="ignore"):
            sc = np.where(r > 0, rho / r, 0.0)
        px, py = tf._forward_plane(x, y)
        assert np.array_equal(px, x * sc) and np.array_equal(py, y * sc)


@pytest.mark.parametrize("principal", [None, (600.0, 300.0)])
def test_fit_zoom_from_the_cached_boundary_is_the_direct_search(
        principal: tuple[float, float] | None) -> None:
    # Fit framing reads its boundary samples (and their radii) from a per-camera cache: the
    # zoom must be what sampling the boundary afresh and mapping it gives, bit for bit.
    from zbvideo.geometry.framing import FIT_SAMPLES

    corr = Correction(camera=CameraSpec(hfov=140.0, principal=principal), framing=Framing.FIT)
    for lam in (0.0, 0.2, 0.9):
        tf = replace(corr, lam=LambdaField.constant(lam)).transform(*SIZE)
        (left, top), (right, _), (_, bottom), _ = tf.camera.corners_xy()
        s = np.linspace(0.0, 1.0, FIT_SAMPLES)
        bx = np.concatenate([left + (right - left) * s, np.full_like(s, right),
                             right - (right - left) * s, np.full_like(s, left)])
        by = np.concatenate([np.full_like(s, top), top + (bottom - top) * s,
                             np.full_like(s, bottom), bottom - (bottom - top) * s])
        r = np.hypot(bx, by)
        rho = rho_of_r(r, np.full(r.shape, lam), tf.R)
        px, py = bx * (rho / r), by * (rho / r)
        R = tf.R
        want = max(R * px[px > 0].max() / right, R * px[px < 0].min() / left,
                   R * py[py > 0].max() / bottom, R * py[py < 0].min() / top)
        assert tf.zoom == float(want)


@pytest.mark.parametrize(("framing", "hfov", "principal", "zoom"),
                         [(Framing.FIT, 120.0, None, 1.0),
                          (Framing.FIT, 150.0, (600.0, 300.0), 1.3),
                          (Framing.FIT, 90.0, (100.0, 650.0), 1.0),
                          (Framing.FIT, 170.0, None, 1.0),
                          (Framing.CORNERS, 120.0, None, 0.8),
                          (Framing.HFOV, 150.0, None, 1.0)])
def test_zoom_at_is_each_lambdas_own_zoom_bit_for_bit(
        framing: Framing, hfov: float, principal: tuple[float, float] | None, zoom: float) -> None:
    # The keyframe set-up takes the zoom at ~80 λ from one vectorized boundary search (fit
    # framing, over the few boundary samples that can be extreme below λ = 1 - 2⁻¹⁰, every
    # sample above): each must be the very zoom of that λ's own transformation.
    corr = Correction(camera=CameraSpec(hfov=hfov, principal=principal), framing=framing,
                      zoom=zoom)
    tf = replace(corr, lam=LambdaField.constant(0.5)).transform(*SIZE)
    lams = np.concatenate([np.linspace(0.0, 1.0, 67), [1e-4, 0.999_9, 0.123_456_789],
                           1.0 - 2.0 ** -np.arange(8.0, 13.0)])
    got = tf.zoom_at(lams)
    want = [replace(corr, lam=LambdaField.constant(float(v))).transform(*SIZE).zoom for v in lams]
    assert got.tolist() == want


@pytest.mark.parametrize("lam", [0.0, 0.3, 0.999, 1.0])
def test_newton_radius_from_a_start_is_the_exact_inverse(lam: float) -> None:
    # The set-up refines the node interpolant into the exact profile at its check points:
    # Newton on the concave ρ(r), from close starts (1e-4 relative), from 0, from far above
    # the root and from NaN, must give Equation 1's inverse (the geometry's solver) to
    # float64 resolution, and NaN where no ray exists (λ = 0 at or past 90°).
    R = math.tan(math.radians(65.0))
    T = R / (math.sqrt(R * R + 1.0) + 1.0)
    # ρ up to 1.4 (beyond the corner circle, where the node tables end); near 90° (λ = 0,
    # ρ → 1/T) r is ill-conditioned for either solver (r = 2t/(1-t²) with t → 1).
    rho = np.linspace(0.0, 1.4, 1501)
    want = inverse_r(rho, lam, R)
    wobble = 1e-4 * np.sin(np.arange(rho.size))
    for start in (want * (1.0 + wobble), np.zeros_like(rho), 50.0 * want + 3.0,
                  np.full_like(rho, np.nan)):
        got = refine_r(rho, np.full_like(rho, lam), R, start)
        assert np.all(np.isfinite(got))
        assert np.max(np.abs(got - want) / np.maximum(want, 1e-300)) <= 4e-15
        assert got[0] == 0.0
    if lam == 0.0:
        beyond = np.array([1.0 / T, 1.5 / T])
        got = refine_r(beyond, np.zeros(2), R, np.ones(2))
        assert np.all(np.isnan(got))
