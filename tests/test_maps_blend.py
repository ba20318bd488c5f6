"""The blended node set's OpenCV Hermite kernel against its plain numpy reference."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.keyframes import Keyframes
from zbvideo.maps.base import GridSource
from zbvideo.maps.blend import blend_plane, blend_plane_reference, hermite_weights
from zbvideo.maps.schedule import GridSchedule
from zbvideo.settings import Correction

RAMP = """
[[key]]
time = 0
lambda = 0.0
[[key]]
time = 2
lambda = 1.0
"""


def _agree(got: RemapGrid, want: RemapGrid, bounds: tuple[float, ...]) -> None:
    """Maps equal to float32 rounding where both show; masks equal except for sources
    within rounding of the valid range's edge."""
    assert got.shape == want.shape
    ok_g = np.ones(got.shape, bool) if got.valid is None else got.valid
    ok_w = np.ones(want.shape, bool) if want.valid is None else want.valid
    both = ok_g & ok_w
    for a, b in ((got.map_x, want.map_x), (got.map_y, want.map_y)):
        a64, b64 = a[both].astype(np.float64), b[both].astype(np.float64)
        ulp = np.spacing(np.maximum(np.abs(a[both]), np.abs(b[both])).astype(np.float32))
        assert np.all(np.abs(a64 - b64) <= 4.0 * ulp.astype(np.float64) + 1e-6)
        assert np.all(a[~ok_g] == -1.0)
    lox, hix, loy, hiy = bounds
    differ = ok_g != ok_w
    if differ.any():
        x = np.where(ok_g, got.map_x, want.map_x)[differ].astype(np.float64)
        y = np.where(ok_g, got.map_y, want.map_y)[differ].astype(np.float64)
        edge = np.minimum.reduce([np.abs(x - lox), np.abs(x - hix), np.abs(y - loy),
                                  np.abs(y - hiy)])
        assert edge.max() <= 1e-3


@pytest.mark.parametrize(("framing", "hfov", "principal", "size"), [
    (Framing.CORNERS, 120.0, None, (320, 180)),
    (Framing.FIT, 150.0, None, (321, 181)),
    (Framing.CORNERS, 120.0, (150.3, 80.7), (320, 180)),
    (Framing.HFOV, 150.0, None, (161, 91)),
])
def test_cv2_kernel_matches_the_numpy_reference(
        framing: Framing, hfov: float, principal: tuple[float, float] | None,
        size: tuple[int, int]) -> None:
    corr = Correction(camera=CameraSpec(hfov=hfov, principal=principal), framing=framing)
    layouts = (FULL, PlaneLayout.chroma(2, 2, "left"), PlaneLayout.chroma(2, 2, "bottom"))

    def tf_for(field: LambdaField) -> ViewTransform:
        return replace(corr, lam=field).transform(*size)

    s = GridSchedule(Keyframes.parse(RAMP, "k.toml").track(), tf_for, layouts, prefetch=False)
    assert isinstance(s, GridSource) and s.layouts == layouts and s.describe()["mode"] == "blend"
    nodes = s._blend
    assert nodes is not None and len(nodes.nodes) >= 2
    checked = 0
    for i, (a, b) in enumerate(itertools.pairwise(nodes.nodes)):
        na, nb = nodes.node(i), nodes.node(i + 1)
        for frac in (0.0, 0.3, 0.77):
            lam = a + frac * (b - a)
            weights = hermite_weights(frac, b - a)
            near = na.near_edge or nb.near_edge
            q_lim = 1.0 / nodes.k2_frame(lam, i)
            for lat, ma, mb in zip(nodes.lattices, na.maps, nb.maps, strict=True):
                got = blend_plane(lat, ma, mb, weights, near, q_lim)
                want = blend_plane_reference(lat, ma, mb, weights, near, q_lim)
                _agree(got, want, lat.plane.bounds)
                checked += 1
            # The schedule serves the kernel's grids.
            if nodes.served(lam):
                for g, lat, ma, mb in zip(nodes.blended(lam), nodes.lattices, na.maps,
                                          nb.maps, strict=True):
                    want = blend_plane_reference(lat, ma, mb, weights, near,
                                                 (1.0 + 1e-9) / nodes.k2_frame(lam, i))
                    _agree(g, want, lat.plane.bounds)
    assert checked >= 2 * 3 * len(layouts)


def test_hermite_weights_reproduce_a_cubic() -> None:
    # Values and slopes of p(λ) = λ³ - 2λ at the ends of [a, b] give p inside exactly.
    a, b = 0.2, 0.7

    def p(x: float) -> float:
        return x**3 - 2.0 * x

    def dp(x: float) -> float:
        return 3.0 * x * x - 2.0

    for s in np.linspace(0.0, 1.0, 11):
        w0, w1, v0, v1 = hermite_weights(float(s), b - a)
        got = w0 * p(a) + w1 * p(b) + v0 * dp(a) + v1 * dp(b)
        assert got == pytest.approx(p(a + s * (b - a)), abs=1e-14)
