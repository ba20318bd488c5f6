"""The default framing: ``fill`` with a real lens (no empty output pixel), ``corners`` without.

With a lens, ``corners`` pins only the farthest corner's ray; a barrel lens's corrected
outline bows inwards between the corners and leaves the output's edges empty. The
default is therefore ``fill`` whenever a lens is given, for every lens model zbvideo
ships (Kannala–Brandt in the shipped GoPro/RunCam profiles, radial-tangential, the
lensfun model), at every λ; without a lens nothing changes (``corners``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.lens import Calibration, Lens
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing
from zbvideo.io.calibration import load_calibration
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction

LENS_DIR = Path(__file__).resolve().parent.parent / "zbvideo" / "_presets" / "lenses"
PROFILES = sorted(LENS_DIR.glob("*.json"))

#: Radial-tangential lenses (made-up values of a strong barrel wide-angle lens, with and
#: without tangential terms; tests/test_composite.py uses the first).
RADTAN = Calibration(Lens("radtan", 320, 240, 200.0, 201.0, 160.2, 119.1,
                          (-0.25, 0.07, 0.0012, -0.0009), source="radtan"))
RADIAL = Calibration(Lens("radtan", 320, 240, 240.0, 240.0, 159.5, 119.5,
                          (-0.3, 0.09, 0.0, 0.0, -0.012), source="radtan radial"))


def _empty_fraction(corr: Correction, width: int, height: int) -> float:
    grid = build_grid(corr.transform(width, height))
    return 0.0 if grid.valid is None else float(1.0 - grid.valid.mean())


def _lenses() -> list[tuple[str, Calibration, tuple[int, int]]]:
    out = [(p.stem, load_calibration(p), (320, 180) if "16by9" in p.name else (320, 240))
           for p in PROFILES]
    out.append(("radtan", RADTAN, (320, 240)))
    out.append(("radtan radial", RADIAL, (320, 240)))
    try:
        from zbvideo.lensdb import lensfun_calibration

        out.append(("lensfun ptlens", lensfun_calibration(
            "Canon", "Canon EF-S 10-22mm f/3.5-4.5 USM", 10.0), (300, 200)))
        out.append(("lensfun equisolid poly3", lensfun_calibration(
            "Olympus", "Olympus M.Zuiko Digital ED 8mm f/1.8 Fisheye Pro"), (320, 240)))
    except ImportError:  # pragma: no cover - lensfunpy is in the test extra
        pass
    return out


LENSES = _lenses()


@pytest.mark.parametrize("lam", [0.0, 0.5, 1.0])
@pytest.mark.parametrize(("name", "cal", "size"), LENSES, ids=[n for n, _, _ in LENSES])
def test_default_with_a_lens_has_no_empty_pixel(name: str, cal: Calibration,
                                               size: tuple[int, int], lam: float) -> None:
    corr = Correction(lens=cal, lam=LambdaField.constant(lam))
    assert corr.effective_framing is Framing.FILL
    assert cal.lens_for(*size).corner_theta() < np.pi / 2  # every λ is defined
    assert _empty_fraction(corr, *size) == 0.0


def test_corners_with_a_lens_leaves_the_edges_empty() -> None:
    """Why the default changed: a Kannala–Brandt profile at λ = 1 under ``corners``."""
    cal = load_calibration(LENS_DIR / "GoPro_HERO9_Black_Wide_16by9.json")
    corr = Correction(lens=cal, lam=LambdaField.constant(1.0), framing=Framing.CORNERS)
    assert _empty_fraction(corr, 320, 180) > 0.2
    assert _empty_fraction(Correction(lens=cal, lam=LambdaField.constant(1.0)), 320, 180) == 0.0


def test_without_a_lens_the_default_is_unchanged() -> None:
    cam = CameraSpec(hfov=120.0)
    for lam in (0.0, 0.5, 1.0):
        default = Correction(camera=cam, lam=LambdaField.constant(lam))
        assert default.effective_framing is Framing.CORNERS
        corners = Correction(camera=cam, lam=LambdaField.constant(lam), framing=Framing.CORNERS)
        assert default.transform(320, 180) == corners.transform(320, 180)
        assert default.describe()["framing"] == "corners"


def test_an_explicit_framing_wins_with_a_lens() -> None:
    corr = Correction(lens=RADTAN, framing=Framing.CORNERS)
    assert corr.effective_framing is Framing.CORNERS
    assert corr.transform(320, 240).framing is Framing.CORNERS
    assert corr.describe()["framing"] == "corners"
    assert Correction(lens=RADTAN).describe()["framing"] == "fill"


def test_help_states_the_default(run_main) -> None:  # type: ignore[no-untyped-def]
    res = run_main("correct", "-h")
    text = " ".join(res.stdout.split())
    assert "default: corners without a lens, fill with one" in text
