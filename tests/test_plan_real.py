"""The plan on real footage and real photographs (issue 20).

What cameras record, not renders: the GoPro HERO5 clip of ``shared/footage`` (with its
lens preset, and with ``--hfov`` alone), and real photographs from scikit-image's data and
Debian's ``opencv-doc`` package. On each:

- no planned field's map folds, and its roughness (99.9th percentile of the second
  difference, :mod:`zbvideo.geometry.smoothness`) at the full output size stays below that
  of the two-key field ``0:0,180:1`` on the same camera;
- no evidence lies within 3 px of the frame's edge (source pixels) or of the empty region
  of the picture it was found in;
- on its own evidence, the plan never scores worse than the best constant λ.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.projection import LambdaField
from zbvideo.maps.smoothness import field_check
from zbvideo.plan import PlanResult, _gather, plan_clip, plan_image
from zbvideo.plan.score import Problem
from zbvideo.settings import Correction

REPO = Path(__file__).resolve().parents[1]
FOOTAGE = REPO.parent / "shared" / "footage" / "gopro-hero5-karma.mp4"
OPENCV_DATA = Path("/usr/share/doc/opencv-doc/examples/data")


def _preset_correction(name: str) -> Correction:
    from zbvideo.jobspec import correction_from_settings
    from zbvideo.presets import load_preset

    return correction_from_settings(load_preset(name).settings)


def _check(res: PlanResult, correction: Correction, width: int, height: int) -> None:
    ev = res.evidence
    # The bound, at the full output size, with the correction's own lens and framing.
    tf0 = dataclasses.replace(correction, mu=None,
                              lam=LambdaField.constant(1.0)).transform(width, height)
    for f in res.fields:
        ratio, fold = field_check(tf0, f, width=tf0.width)
        assert not fold, f
        assert ratio < 1.0, (f, ratio)
    # No evidence near the frame's edge or the empty region.
    views = res.views
    for fr in ev.frames:
        for sg in fr.segments:
            p = np.asarray(sg.points)
            assert np.all(p[:, 0] >= 3) and np.all(p[:, 0] <= width - 4), p
            assert np.all(p[:, 1] >= 3) and np.all(p[:, 1] <= height - 4), p
            q = np.asarray(sg.plane)
            u, v = views.lines.from_plane(q[:, 0], q[:, 1])
            assert np.all(views.lines.distance(u, v) >= 3.0)
        for o in fr.objects:
            x, y = o.centre
            assert 3 <= x <= width - 4 and 3 <= y <= height - 4
            u, v = views.shapes.from_plane(np.array([o.plane[0]]), np.array([o.plane[1]]))
            assert views.shapes.distance(u, v)[0] >= 3.0
    # Never worse than the best constant λ on its own evidence.
    focal = views.plane.cam.fx * views.plane.scale
    for shot, f in zip(ev.shots, res.fields, strict=True):
        frames = [fr for fr in ev.frames if shot.first_frame <= fr.index <= shot.last_frame]
        seg, sw, obj, ow, _, _ = _gather(frames)
        obj[:, 2] /= focal
        pr = Problem(views.plane.R, seg, sw, obj, ow, ev.mu, ev.default_lambda)
        if not pr.has_evidence:
            continue
        best = min(pr.cost(LambdaField.constant(float(v))) for v in np.linspace(0, 1, 21))
        assert pr.cost(f) <= best + 1e-9


@pytest.fixture(scope="module")
def gopro() -> Path:
    if not FOOTAGE.exists():
        pytest.skip(f"{FOOTAGE} not present (shared/footage beside the checkout)")
    return FOOTAGE


@pytest.mark.parametrize("how", ["preset", "hfov"])
def test_real_gopro_clip(gopro: Path, how: str) -> None:
    """The real HERO5 clip: the empty border is not read as lines (no segment within 3 px
    of it), and the plan keeps within the bound, through the lens and without it."""
    corr = (_preset_correction("gopro-hero5-wide-4x3") if how == "preset"
            else Correction(camera=CameraSpec(hfov=122.0)))
    res = plan_clip(gopro, corr, rate=1.0)
    assert res.evidence.frame_count == 362
    assert any(fr.segments for fr in res.evidence.frames)
    _check(res, corr, 854, 480)


def _real_pictures() -> list[tuple[str, object, float]]:
    from skimage import data

    pics: list[tuple[str, object, float]] = [
        ("skimage astronaut", data.astronaut()[:, :, ::-1], 100.0),
        ("skimage coffee", data.coffee()[:, :, ::-1], 110.0),
    ]
    for name, hfov in (("building.jpg", 120.0), ("messi5.jpg", 120.0), ("home.jpg", 110.0)):
        path = OPENCV_DATA / name
        if path.exists():
            import cv2

            pics.append((f"opencv-doc {name}", cv2.imread(str(path)), hfov))
    return pics


def test_real_pictures() -> None:
    """Real photographs (as wide pictures of 100–120°): within the bound, no evidence at
    the edges, never worse than the best constant λ."""
    pics = _real_pictures()
    for _name, img, hfov in pics:
        h, w = img.shape[:2]  # type: ignore[attr-defined]
        corr = Correction(camera=CameraSpec(hfov=hfov))
        res = plan_image(img, corr)  # type: ignore[arg-type]
        _check(res, corr, w, h)


def test_opencv_doc_pictures_are_used_in_ci() -> None:
    """CI installs Debian's opencv-doc, so the real-picture test sees its photographs."""
    import os

    if os.environ.get("CI") != "true":
        pytest.skip("only CI must have opencv-doc")
    assert (OPENCV_DATA / "building.jpg").exists()


def test_lens_hint_on_fisheye_without_its_lens() -> None:
    """A fisheye picture planned with --hfov alone warns once, naming the lens flags; with
    its lens, and on real photographs, no warning."""
    from test_plan import lens_picture

    img, corr = lens_picture()
    res = plan_image(img, Correction(camera=CameraSpec(hfov=116.0)))  # type: ignore[arg-type]
    assert len(res.evidence.warnings) == 1
    msg = res.evidence.warnings[0]
    assert "curved" in msg and "--lens" in msg and "--preset" in msg and "--lensfun" in msg
    assert plan_image(img, corr).evidence.warnings == []  # type: ignore[arg-type]
    for _name, pic, hfov in _real_pictures():
        res = plan_image(pic, Correction(camera=CameraSpec(hfov=hfov)))  # type: ignore[arg-type]
        assert res.evidence.warnings == [], _name
