"""The cut detector (``zbvideo.plan.cuts``, issue 20) on clips of real photographs.

Clips come from ``tests/cut_clips.py``: windows onto scikit-image's photographs, panning
slowly with fresh noise on every frame, encoded with libx264. The issue's case is a hard
cut at 3.0 s in a 1080p clip between two framings of the same scene, which changes the
64×36 grey thumbnail by only 6–7% and the grey histogram by a Bhattacharyya distance of
about 0.2 (the detector before this one needed 12%, or 0.3 with 4%, and missed it).
"""

from __future__ import annotations

import math
import os
from fractions import Fraction
from pathlib import Path

import av
import cut_clips  # tests/cut_clips.py: pytest puts tests/ on sys.path
import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.geometry.camera import CameraSpec
from zbvideo.plan import cuts, plan_clip
from zbvideo.settings import Correction

REPO = Path(__file__).resolve().parents[1]
#: The real footage of shared/ (beside the clone in CI; ZBVIDEO_FOOTAGE names another folder).
FOOTAGE = Path(os.environ.get("ZBVIDEO_FOOTAGE", REPO.parent / "shared" / "footage"))
GOPRO = FOOTAGE / "gopro-hero5-karma.mp4"


def detect(path: Path) -> tuple[list[int], list[np.ndarray]]:
    """The detector's cuts on a file, and its decoded frames (RGB)."""
    det = cuts.CutDetector()
    frames = []
    with av.open(str(path)) as c:
        for frame in c.decode(video=0):
            frames.append(frame.to_ndarray(format="rgb24"))
            det.push(cuts.thumbnail(frame))
    det.finish()
    return det.cuts, frames


def detect_arrays(frames: list[np.ndarray]) -> list[int]:
    """The detector's cuts on RGB arrays (no file)."""
    det = cuts.CutDetector()
    out = []
    for img in frames:
        out += [i for i, c in det.push(cuts.Thumb.of(img[:, :, ::-1])) if c]
    out += [i for i, c in det.finish() if c]
    assert out == det.cuts
    return out


@pytest.fixture(scope="module")
def similar_1080(tmp_path_factory: pytest.TempPathFactory) -> Path:
    clip = cut_clips.similar_cut()
    return clip.write(tmp_path_factory.mktemp("cuts") / "similar.mp4", (1920, 1080))


def test_low_contrast_cut_at_3s_in_1080p(similar_1080: Path) -> None:
    """The issue's case: the cut at 3.0 s (frame 75 at 25 fps) is found at that frame, and
    nowhere else, though the thumbnail changes by only 6–7% and the grey histogram by about
    0.2 across it."""
    found, frames = detect(similar_1080)
    assert len(frames) == 100
    mad, bhat = cut_clips.thumbnail_change(frames[74], frames[75])
    assert 0.06 <= mad <= 0.075 and 0.18 <= bhat <= 0.26, (mad, bhat)
    within = max(cut_clips.thumbnail_change(frames[k - 1], frames[k])[0]
                 for k in range(1, 100) if k != 75)
    assert within < 0.01  # the shots pan slowly: under 1% a frame
    assert found == [75]


def test_plan_switches_lambda_at_the_cut(similar_1080: Path) -> None:
    """Through ``plan_clip``: two shots, the second from frame 75, and λ is held within each
    (no ramp across the cut: it can change only between frame 74 and 75; the two framings
    of one scene may well get the same λ)."""
    res = plan_clip(similar_1080, Correction(camera=CameraSpec(hfov=120)))
    assert res.evidence.cuts == [75]
    assert [(s.first_frame, s.starts_at) for s in res.evidence.shots] == [(0, "start"),
                                                                           (75, "cut")]
    track = res.keyframes.track()
    dt = Fraction(1, 25)
    before, after = track.values_at(74 * dt), track.values_at(75 * dt)
    for k in range(74):
        assert np.array_equal(track.values_at(k * dt), before)
    for k in range(75, 100):
        assert np.array_equal(track.values_at(k * dt), after)


@pytest.mark.parametrize("make", [cut_clips.photo_cuts, cut_clips.dissolve,
                                  cut_clips.similar_dissolve, cut_clips.fast_pan,
                                  cut_clips.flash, cut_clips.shake],
                         ids=lambda f: f.__name__)
def test_cuts_and_not_cuts(make, tmp_path: Path) -> None:
    """Hard cuts between different photographs are found at their frames; dissolves (1 s
    and 0.5 s), a fast pan starting and stopping, a flash of three frames, an exposure step
    and hand-held shake give none."""
    clip = make()
    found, _ = detect(clip.write(tmp_path / "c.mp4", (480, 270)))
    assert found == clip.cuts
    assert (clip.cuts != []) == (make is cut_clips.photo_cuts)


@pytest.mark.skipif(not GOPRO.exists(), reason="shared/footage is not beside the clone")
def test_no_cut_in_real_gopro_footage() -> None:
    """A real 12 s GoPro clip (a drone flight: one shot) gives no cut."""
    found, frames = detect(GOPRO)
    assert len(frames) > 300
    assert found == []


@pytest.mark.parametrize("length", range(1, cuts.LOOKAHEAD + 1))
def test_flash_of_a_few_frames_is_no_cut(length: int) -> None:
    """A flash (brightness ×2 + 50, some of it clipped) lasting 1 to LOOKAHEAD frames comes
    back to the picture before it: no cut; a cut in the same place is found."""
    shot = cut_clips.Shot(cut_clips.photo("coffee"), 2.0, (0.5, 0.5), 0.7, (0.02, 0.0))
    frames = cut_clips.Clip([shot], fps=25).frames((320, 180))
    lit = [np.clip(f.astype(np.int16) * 2 + 50, 0, 255).astype(np.uint8)
           if 20 <= i < 20 + length else f for i, f in enumerate(frames)]
    assert detect_arrays(lit) == []
    other = cut_clips.Clip([cut_clips.Shot(cut_clips.photo("chelsea"), 2.0)],
                           fps=25).frames((320, 180))
    assert detect_arrays(frames[:20] + other[20:]) == [20]


def test_flat_pictures_cut_by_colour() -> None:
    """Between two flat (textureless) pictures the colour tells: grey to red is a cut, the
    same grey with noise is not."""
    rng = np.random.default_rng(1)
    grey = [np.clip(rng.normal(120, 1.0, (36, 64, 3)), 0, 255).astype(np.uint8)
            for _ in range(20)]
    red = [np.clip(rng.normal((200, 40, 40), 1.0, (36, 64, 3)), 0, 255).astype(np.uint8)
           for _ in range(10)]
    assert detect_arrays(grey) == []
    assert detect_arrays(grey + red) == [20]


_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry")


@settings(max_examples=12, deadline=None)
@given(st.sampled_from(_PHOTOS), st.floats(-0.25, 0.25), st.floats(-0.05, 0.05),
       st.floats(0.0, 4.0), st.integers(0, 2**16))
def test_static_or_constant_pan_has_no_cut(name: str, vx: float, vy: float, noise: float,
                                           seed: int) -> None:
    """A static shot or a constant-speed pan (up to a quarter of the window's width per
    second, any direction) of any photograph, with or without noise, gives no cut."""
    shot = cut_clips.Shot(cut_clips.photo(name), 1.6, (0.5, 0.5), 0.6, (vx, vy))
    frames = cut_clips.Clip([shot], fps=25, noise=noise, seed=seed).frames((160, 90))
    assert detect_arrays(frames) == []


@settings(max_examples=12, deadline=None)
@given(st.lists(st.sampled_from(_PHOTOS), min_size=2, max_size=2, unique=True),
       st.integers(2, 36), st.floats(-0.1, 0.1), st.integers(0, 2**16))
def test_cut_between_two_photographs_found_at_its_frame(names: list[str], at: int,
                                                        vx: float, seed: int) -> None:
    """Two panning shots of different photographs joined at frame ``at``: exactly that
    cut, found at that frame."""
    a = cut_clips.Shot(cut_clips.photo(names[0]), at / 25, (0.5, 0.5), 0.6, (vx, 0.0))
    b = cut_clips.Shot(cut_clips.photo(names[1]), (40 - at) / 25, (0.5, 0.5), 0.6,
                       (-vx, 0.0))
    clip = cut_clips.Clip([a, b], fps=25, seed=seed)
    assert clip.cuts == [at]
    assert detect_arrays(clip.frames((160, 90))) == [at]


def test_structure_change_ignores_gain_and_small_shifts() -> None:
    """The structure change of a picture and itself brighter, of other contrast, or moved
    by two thumbnail pixels is near 0; of two different photographs, near 1."""
    a = cv2.resize(cut_clips.photo("astronaut")[:288, :512], (64, 36),
                   interpolation=cv2.INTER_AREA)
    ta = cuts.Thumb.of(a)
    brighter = cuts.Thumb.of(np.clip(a.astype(np.int16) * 1.3 + 10, 0, 255).astype(np.uint8))
    moved = cuts.Thumb.of(np.roll(a, 2, axis=1))
    other = cuts.Thumb.of(cv2.resize(cut_clips.photo("coffee")[:337], (64, 36),
                                     interpolation=cv2.INTER_AREA))
    assert cuts.structure_change(ta, brighter) < 0.05
    assert cuts.structure_change(ta, moved) < 0.05
    assert cuts.structure_change(ta, other) > 0.5
    assert math.isclose(cuts.structure_change(ta, ta), 0.0, abs_tol=1e-5)
