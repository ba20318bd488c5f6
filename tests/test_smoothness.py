"""The smoothness bound (issue 20): map roughness, folds, and the warning for a user's λ(φ).

Reference values: an affine map has zero second differences; ``x²`` has a second
difference of exactly 2 everywhere; a map that mirrors half the picture folds.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.smoothness import REFERENCE_FIELD, has_fold, map_roughness
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.smoothness import Bound, bound_warning, field_check

ZBVIDEO = [sys.executable, "-m", "zbvideo"]


def test_roughness_reference_values() -> None:
    y, x = np.mgrid[0:20, 0:30].astype(np.float64)
    assert map_roughness(2 * x + 3 * y + 1, -x + 0.5 * y) == 0.0
    assert map_roughness(x * x, y) == 2.0  # Δ²ₓₓ of x² is 2
    assert map_roughness(x, y * y / 4) == 0.5
    assert map_roughness(x * y, y) == 1.0  # the mixed difference of xy is 1


def test_roughness_ignores_invalid_samples() -> None:
    y, x = np.mgrid[0:20, 0:30].astype(np.float64)
    mx = x.copy()
    mx[:, 20:] = -1.0  # the kink where the picture ends is not the map's
    valid = np.ones(mx.shape, bool)
    valid[:, 20:] = False
    assert map_roughness(mx, y, valid) == 0.0
    assert map_roughness(mx, y) > 0.0


def test_fold() -> None:
    y, x = np.mgrid[0:20, 0:30].astype(np.float64)
    assert not has_fold(x, y)
    assert has_fold(np.abs(x - 15.0), y)  # mirrored about column 15


def test_constant_lambda_within_the_bound_and_two_key_at_it() -> None:
    for fov in (100.0, 120.0, 150.0):
        tf = ViewTransform(Camera.from_hfov(640, 360, fov), LambdaField.constant(1.0))
        b = Bound(tf)
        for lam in (0.0, 0.25, 0.5, 1.0):
            assert b(LambdaField.constant(lam)) < 1.0
        assert abs(b(REFERENCE_FIELD) - 1.0) < 1e-12
        assert b(LambdaField.parse("0:0,30:1")) > 2.0  # a seam 30° wide: far rougher


@settings(max_examples=20, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_narrower_amplitude_is_smoother(a: float, b: float) -> None:
    """Shrinking a field's variation about its mean never makes its map rougher."""
    tf = ViewTransform(Camera.from_hfov(320, 180, 130.0), LambdaField.constant(1.0))
    lo, hi = sorted((a, b))
    wide = LambdaField((0.0, 90.0, 180.0, 270.0), (0.0, 1.0, 0.0, 1.0))
    mid = 0.5
    narrow = LambdaField((0.0, 90.0, 180.0, 270.0),
                         (mid - hi / 2, mid + hi / 2, mid - hi / 2, mid + hi / 2))
    narrower = LambdaField((0.0, 90.0, 180.0, 270.0),
                           (mid - lo / 2, mid + lo / 2, mid - lo / 2, mid + lo / 2))
    r_wide, r_n, r_nn = (field_check(tf, f)[0] for f in (wide, narrow, narrower))
    assert r_nn <= r_n * (1 + 1e-9) + 1e-12 <= r_wide * (1 + 1e-9) + 1e-12


def test_bound_warning_names_the_source() -> None:
    tf = ViewTransform(Camera.from_hfov(640, 360, 120.0), LambdaField.constant(1.0))
    assert bound_warning(tf, [LambdaField.constant(0.3)], "x") is None
    assert bound_warning(tf, [REFERENCE_FIELD], "x") is None
    msg = bound_warning(tf, [LambdaField.parse("0:0,30:1")], "keys.toml")
    assert msg is not None and msg.startswith("keys.toml: ") and "\n" not in msg


def test_correct_warns_on_a_tearing_lambda_at(tmp_path) -> None:
    import cv2

    img = np.full((180, 320, 3), 128, np.uint8)
    cv2.line(img, (0, 90), (319, 90), (0, 0, 0), 3)
    src = tmp_path / "in.png"
    cv2.imwrite(str(src), img)
    bad = subprocess.run([*ZBVIDEO, "correct", str(src), "-o", str(tmp_path / "a.png"),
                          "--hfov", "120", "--lambda-at", "0:0,30:1"],
                         capture_output=True, text=True)
    assert bad.returncode == 0 and (tmp_path / "a.png").exists()
    assert "kinks the map" in bad.stderr and "--lambda-at" in bad.stderr
    good = subprocess.run([*ZBVIDEO, "correct", str(src), "-o", str(tmp_path / "b.png"),
                           "--hfov", "120", "--lambda-at", "0:0,180:1"],
                          capture_output=True, text=True)
    assert good.returncode == 0 and "kinks" not in good.stderr
