"""The plan's object detectors (issue 20) on the evaluation set of ``detect_evalset``.

Faces: real faces pasted as billboards into a 130° perspective picture, 3–15 % of the
width, anywhere up to the margins, analysed on its stereographic picture (λ = 0).
Objects: the 150° scene with three spheres (two touching, one at the margin). Matching:
IoU ≥ 0.3, one to one. And nothing is detected where the valid mask says the picture
shows no scene.
"""

from __future__ import annotations

import cv2
import detect_evalset as E  # tests/detect_evalset.py: pytest puts tests/ on sys.path
import numpy as np
import pytest

from zbvideo.plan import detect
from zbvideo.plan.detect import Detection

#: The fixed evaluation set the targets are asserted on (seed and size as the benchmark's
#: first pictures).
FACE_PICTURES, FACE_SEED = 30, 20


@pytest.fixture(scope="module")
def face_set() -> list[tuple[E.EvalPicture, list[Detection]]]:
    return [(p, detect.faces(p.image, p.valid))
            for p in E.face_pictures(FACE_PICTURES, FACE_SEED)]


def test_face_recall_and_precision(face_set: list[tuple[E.EvalPicture, list[Detection]]]
                                   ) -> None:
    """Recall ≥ 90 % and precision ≥ 90 % on faces of 3–15 % of the width anywhere in a
    130° picture's stereographic view (the old detector found a third of them); and
    faces under 5 % of the width (under 32 px of 640) are found too: 80 % of them."""
    tp = fp = fn = small = small_tp = 0
    for p, found in face_set:
        a, b, c = E.match([d.box for d in found], p.truth["face"], p.ignore)
        tp, fp, fn = tp + a, fp + b, fn + c
        little = [t for t in p.truth["face"] if t[2] < 0.05 * p.image.shape[1]]
        small += len(little)
        small_tp += E.match([d.box for d in found], little)[0]
    assert tp + fn >= 55  # two faces in nearly every picture
    assert tp >= 0.9 * (tp + fn), (tp, fp, fn)
    assert tp >= 0.9 * (tp + fp), (tp, fp, fn)
    assert small >= 15
    assert small_tp >= 0.8 * small, (small_tp, small)


@pytest.mark.parametrize("stereographic", [True, False])
def test_three_spheres_all_found(stereographic: bool) -> None:
    """The 150° scene without lines: the two touching spheres (one region of one colour)
    are split, and the one at the margin (2× elongated in the perspective picture) is
    kept; nothing else is found."""
    p = E.sphere_scene(stereographic=stereographic)
    found = detect.blobs(p.image, p.valid)
    tp, fp, fn = E.match([d.box for d in found], p.truth["blob"])
    assert (tp, fp, fn) == (3, 0, 0), [d.box for d in found]
    for d in found:
        best = max(E.iou(d.box, t) for t in p.truth["blob"])
        assert best >= 0.8  # the boxes are tight, not just overlapping


def test_real_pictures() -> None:
    """The hand-marked real pictures: the astronaut's face; the lid, ball and coin on the
    desk; nothing in the sky and on the building of home.jpg."""
    pics = {p.name: p for p in E.real_pictures()}
    astro = pics["astronaut"]
    assert E.match([d.box for d in detect.faces(astro.image)], astro.truth["face"]) == (1, 0, 0)
    stuff = pics["stuff.jpg"]
    tp, fp, fn = E.match([d.box for d in detect.blobs(stuff.image)], stuff.truth["blob"],
                         stuff.ignore)
    assert (tp, fp, fn) == (3, 0, 0)
    home = pics["home.jpg"]
    assert detect.blobs(home.image) == []
    assert detect.faces(home.image) == []


def test_no_objects_in_textures() -> None:
    """No compact object on a checker wall with grid lines, in its perspective and its
    stereographic picture (whose bulged squares are rounder than a square), nor on the
    photographs' textures behind the faces (wood, sky, fur) with their pasted faces
    masked out as invalid."""
    assert detect.blobs(E.room()) == []
    assert detect.blobs(E.to_stereographic(E.room(), 130.0)) == []
    for p in E.face_pictures(8, FACE_SEED):
        valid = np.full(p.image.shape[:2], 255, np.uint8)
        for x, y, w, h in p.truth["face"]:
            valid[max(0, int(y) - 2):int(y + h) + 3, max(0, int(x) - 2):int(x + w) + 3] = 0
        assert detect.blobs(p.image, valid) == [], p.name


def test_detection_fields() -> None:
    """Every detector returns Detection boxes with scores in [0, 1]."""
    p = E.sphere_scene()
    astro = {q.name: q for q in E.real_pictures()}["astronaut"]
    dets = detect.blobs(p.image) + detect.faces(astro.image) + detect.people(astro.image)
    assert dets and all(isinstance(d, Detection) for d in dets)
    for d in dets:
        assert 0.0 <= d.score <= 1.0 and d.w > 0 and d.h > 0
        assert d.centre == pytest.approx((d.x + d.w / 2, d.y + d.h / 2))


def _circle_valid(shape: tuple[int, int], radius: float) -> np.ndarray:
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    return (np.hypot(xx - (w - 1) / 2, yy - (h - 1) / 2) <= radius).astype(np.uint8) * 255


def test_nothing_from_the_invalid_region() -> None:
    """With a round validity mask (a fisheye's picture circle) and the outside black, no
    detection's box reaches within 3 px of the invalid pixels: not the disc's rim (a
    large round edge), not the objects cut by it; objects well inside are still found."""
    p = E.sphere_scene()
    h, w = p.image.shape[:2]
    # The circle cuts the margin sphere (x 547..630) in two and keeps the touching pair.
    valid = _circle_valid((h, w), 300.0)
    img = p.image.copy()
    img[valid == 0] = 0
    found = detect.blobs(img, valid)
    bad = cv2.dilate((valid == 0).astype(np.uint8), np.ones((7, 7), np.uint8))
    for d in found:
        x0, y0 = int(np.floor(d.x)), int(np.floor(d.y))
        x1, y1 = int(np.ceil(d.x + d.w)), int(np.ceil(d.y + d.h))
        assert not bad[y0:y1, x0:x1].any(), d
        assert x0 >= 3 and y0 >= 3 and x1 <= w - 3 and y1 <= h - 3
    tp, _, _ = E.match([d.box for d in found], p.truth["blob"][:2])
    assert tp == 2
    # A face in an invalid part of the picture is not reported; with the invalid part
    # elsewhere it is.
    astro = {q.name: q for q in E.real_pictures()}["astronaut"]
    x, y, bw, bh = astro.truth["face"][0]
    valid = np.full(astro.image.shape[:2], 255, np.uint8)
    valid[int(y + bh / 2):int(y + bh) + 1, int(x):int(x + bw) + 1] = 0  # its lower half
    assert E.match([d.box for d in detect.faces(astro.image, valid)], astro.truth["face"]
                   ) == (0, 0, 1)
    valid = np.full(astro.image.shape[:2], 255, np.uint8)
    valid[400:, :200] = 0
    assert E.match([d.box for d in detect.faces(astro.image, valid)], astro.truth["face"]
                   ) == (1, 0, 0)
    with pytest.raises(ValueError, match="valid mask"):
        detect.blobs(astro.image, valid[:10])
