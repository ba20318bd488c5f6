"""Detectors run on one analysis picture (OpenCV only, nothing downloaded).

- :func:`line_segments`: long straight segments (OpenCV's line segment detector), on the
  rectilinear picture;
- :func:`faces`: frontal faces, upright or rolled by about 15° (the Haar cascades OpenCV
  ships: candidates from two, re-checked by three), and profiles, from about 3 % of the
  picture's width;
- :func:`people`: standing people (OpenCV's HOG + linear SVM people detector);
- :func:`blobs`: compact objects, round or elongated up to an aspect of
  :data:`BLOB_MAX_ASPECT`, touching ones split (maximally stable extremal regions of the
  grey picture and of its colour, tested against their moment ellipse).

The object detectors (faces, people, blobs) take the picture and an optional validity
mask and return :class:`Detection` boxes in the picture's pixels; they are meant for the
stereographic picture (λ = 0), where shapes keep their proportions up to the margins,
but work on any picture. A detection whose box is not inside the valid pixels, at least
:data:`VALID_MARGIN` pixels from any invalid one and from the frame's edge, is dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.plan.threadlocal import per_thread

__all__ = ["Detection", "blobs", "faces", "line_segments", "people"]

#: Shortest segment kept, as a fraction of the picture's diagonal.
MIN_SEGMENT = 0.08


@per_thread
def _lsd() -> Any:
    import cv2

    return cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)


def line_segments(gray: NDArray[np.uint8], min_fraction: float = MIN_SEGMENT
                  ) -> NDArray[np.float64]:
    """Long straight segments of a grey picture.

    Parameters
    ----------
    gray : numpy.ndarray of uint8, shape (H, W)
    min_fraction : float
        Shortest length kept, as a fraction of the diagonal.

    Returns
    -------
    numpy.ndarray of float64, shape (n, 4)
        ``x1, y1, x2, y2`` in pixels, longest first.
    """
    found = _lsd().detect(gray)[0]
    if found is None:
        return np.zeros((0, 4))
    seg = found.reshape(-1, 4).astype(np.float64)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    keep = length >= min_fraction * math.hypot(*gray.shape)
    seg, length = seg[keep], length[keep]
    return seg[np.argsort(-length, kind="stable")]



@dataclass(frozen=True)
class Detection:
    """One detected object: its box in the analysed picture's pixels.

    Attributes
    ----------
    kind : {"face", "person", "blob"}
        Which detector found it.
    x, y : float
        Top-left corner of the box, pixels (pixel edges: a box covering pixel columns
        ``0..9`` has ``x = 0, w = 10``).
    w, h : float
        Width and height of the box, pixels.
    score : float
        Confidence in [0, 1] (how it is made depends on the detector).
    """

    kind: str
    x: float
    y: float
    w: float
    h: float
    score: float

    @property
    def centre(self) -> tuple[float, float]:
        """Centre of the box, pixels."""
        return self.x + self.w / 2.0, self.y + self.h / 2.0

    @property
    def box(self) -> tuple[float, float, float, float]:
        """``(x, y, w, h)``."""
        return self.x, self.y, self.w, self.h


#: Least distance in pixels of a detection's box from invalid pixels and the frame's edge.
VALID_MARGIN = 3


class _Valid:
    """Whether boxes lie inside the valid pixels (an integral image of the invalid ones,
    grown by :data:`VALID_MARGIN`)."""

    def __init__(self, shape: tuple[int, ...], valid: NDArray[np.uint8] | None) -> None:
        import cv2

        h, w = shape[:2]
        bad = np.ones((h, w), np.uint8)
        m = VALID_MARGIN
        if h > 2 * m and w > 2 * m:
            bad[m:h - m, m:w - m] = 0
        if valid is not None:
            if valid.shape[:2] != (h, w):
                raise ValueError(f"valid mask of shape {valid.shape} for a picture of "
                                 f"shape {shape}")
            k = np.ones((2 * m + 1, 2 * m + 1), np.uint8)
            bad |= cv2.dilate((valid == 0).astype(np.uint8), k)
        self.sum = cv2.integral(bad)
        self.w, self.h = w, h

    def inside(self, x: float, y: float, w: float, h: float) -> bool:
        x0, y0 = max(0, math.floor(x)), max(0, math.floor(y))
        x1, y1 = min(self.w, math.ceil(x + w)), min(self.h, math.ceil(y + h))
        if x1 <= x0 or y1 <= y0 or x0 > x or y0 > y or x1 < x + w or y1 < y + h:
            return False
        s = self.sum
        return int(s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0]) == 0


def _gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    import cv2

    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def _iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def _nms(dets: list[Detection], overlap: float = 0.3) -> list[Detection]:
    """Drop detections that overlap a better kept one by more than ``overlap`` (IoU)."""
    kept: list[Detection] = []
    for d in sorted(dets, key=lambda d: (-d.score, -d.w * d.h)):
        if all(_iou(d.box, k.box) <= overlap for k in kept):
            kept.append(d)
    return kept


@per_thread
def _cascade(name: str) -> Any:
    import cv2

    c = cv2.CascadeClassifier(cv2.data.haarcascades + name)
    if c.empty():  # pragma: no cover - the wheel ships them
        raise FileNotFoundError(name)
    return c


#: Smallest face searched for, as a fraction of the picture's width.
FACE_MIN_FRACTION = 0.03
#: Width the face cascades run at: a face of :data:`FACE_MIN_FRACTION` of the width is
#: then a little more than the cascades' 24 px window (Haar boxes run ~10 % smaller
#: than a face's outline).
FACE_WIDTH = round(24 / (0.9 * FACE_MIN_FRACTION))
#: Scale step of the candidates' search.
FACE_SCALE_STEP = 1.15
#: Neighbours a frontal candidate needs from the default cascade, and from ``alt2``.
FACE_NEIGHBOURS, FACE_ALT2_NEIGHBOURS = 2, 1
#: Size a candidate's box is brought to for the re-check (pixels), and the margin around
#: it (fraction of its width).
FACE_CHECK_SIZE, FACE_CHECK_PAD = 48, 0.6
#: Raw windows (no grouping) each frontal cascade (default, alt, alt2) must put on a
#: re-checked candidate, more than these.
FACE_CHECK_VOTES = (0, 6, 0)
#: Neighbours a profile face needs (one cascade, no re-check, so more of them), and the
#: widest picture it runs on (profiles from about 5 % of the width of a 640 px picture).
PROFILE_NEIGHBOURS, PROFILE_WIDTH = 6, 480
#: Roll (degrees) of the turned proposal passes and re-checks.
FACE_ROLL = 15.0
_FRONTAL = ("haarcascade_frontalface_default.xml", "haarcascade_frontalface_alt.xml",
            "haarcascade_frontalface_alt2.xml")
#: Width the people detector runs at (pixels; smaller pictures as they are).
PEOPLE_WIDTH = 480


def _resized(gray: NDArray[np.uint8], width: int) -> tuple[NDArray[np.uint8], float]:
    """``gray`` resized to ``width`` and the factor back to its pixels."""
    import cv2

    if gray.shape[1] == width:
        return gray, 1.0
    k = width / gray.shape[1]
    h = max(1, round(gray.shape[0] * k))
    interp = cv2.INTER_AREA if k < 1 else cv2.INTER_LINEAR
    return cv2.resize(gray, (width, h), interpolation=interp), gray.shape[1] / width


def _reduced(gray: NDArray[np.uint8], width: int) -> tuple[NDArray[np.uint8], float]:
    """``gray`` reduced to ``width`` (if wider) and the factor back to its pixels."""
    return _resized(gray, width) if gray.shape[1] > width else (gray, 1.0)


def _votes(gray: NDArray[np.uint8], box: tuple[float, float, float, float],
           roll: float = 0.0) -> tuple[int, ...]:
    """Raw windows of each frontal cascade on ``box`` brought to :data:`FACE_CHECK_SIZE`
    and turned by ``roll`` degrees (counter-clockwise on screen) about its centre."""
    import cv2

    x, y, w, h = box
    k = FACE_CHECK_SIZE / w
    size = round((1 + 2 * FACE_CHECK_PAD) * FACE_CHECK_SIZE)
    m = cv2.getRotationMatrix2D((x + w / 2, y + h / 2), -roll, k)
    m[:, 2] += (size - 1) / 2 - (m[:, :2] @ np.array([x + w / 2, y + h / 2]) + m[:, 2])
    crop = cv2.warpAffine(gray, m, (size, size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
    c = (size - FACE_CHECK_SIZE) / 2
    ref = (c, c, FACE_CHECK_SIZE, FACE_CHECK_SIZE)
    lo, hi = round(0.7 * FACE_CHECK_SIZE), round(1.4 * FACE_CHECK_SIZE)
    out = []
    for name in _FRONTAL:
        rects = _cascade(name).detectMultiScale(crop, 1.05, 0, minSize=(lo, lo),
                                                maxSize=(hi, hi))
        out.append(sum(_iou(tuple(float(t) for t in r), ref) >= 0.3 for r in rects))
    return tuple(out)


def _proposals(gray: NDArray[np.uint8], width: int, roll: float
               ) -> list[tuple[float, float, float, float]]:
    """Frontal face candidates of ``gray`` resized to ``width`` and turned by ``roll``
    degrees (faces rolled by ``roll`` come upright), as upright boxes of ``gray``
    centred on the faces."""
    import cv2

    small, k = _resized(gray, width)
    h, w = small.shape
    rot = None
    if roll:
        rot = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), -roll, 1.0)
        small = cv2.warpAffine(small, rot, (w, h), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
        back = cv2.invertAffineTransform(rot)
    out = []
    proposers = ((_FRONTAL[0], FACE_NEIGHBOURS), (_FRONTAL[2], FACE_ALT2_NEIGHBOURS))
    for name, n in proposers[:1] if roll else proposers:
        for bx, by, bw, bh in _cascade(name).detectMultiScale(small, FACE_SCALE_STEP, n,
                                                              minSize=(24, 24)):
            cx, cy = bx + bw / 2, by + bh / 2
            if rot is not None:
                cx, cy = back @ np.array([cx, cy, 1.0])
            out.append(((float(cx) - float(bw) / 2) * k, (float(cy) - float(bh) / 2) * k,
                        float(bw) * k, float(bh) * k))
    return out


def faces(image: NDArray[np.uint8], valid: NDArray[np.uint8] | None = None,
          min_fraction: float = FACE_MIN_FRACTION) -> list[Detection]:
    """Faces: frontal ones (three Haar cascades), upright or rolled, and profiles.

    Frontal faces in two steps. Candidates: the picture is resized so that a face of
    ``min_fraction`` of its width fills the cascades' 24 px window (:data:`FACE_WIDTH`
    for the default 3 %: a 640 px picture is enlarged 1.39×), with no contrast
    equalisation (equalising the whole picture loses faces), and the default and
    ``alt2`` frontal cascades propose boxes with few neighbours
    (:data:`FACE_NEIGHBOURS`); faces rolled by about :data:`FACE_ROLL` degrees (upright
    faces near a stereographic picture's corners are) are proposed on the picture
    turned both ways, at half the width (from twice ``min_fraction``). Re-check: each
    candidate, with a margin, is brought to :data:`FACE_CHECK_SIZE`, upright or turned
    by ±:data:`FACE_ROLL`, and all three frontal cascades (default, alt, alt2) must put
    more raw windows on it than :data:`FACE_CHECK_VOTES` (a face is found at every
    scale and by each cascade; texture that looks like a face at one scale to one
    cascade seldom is). Profiles: the profile cascade, both ways, with
    :data:`PROFILE_NEIGHBOURS`, at most :data:`PROFILE_WIDTH` wide.

    Parameters
    ----------
    image : numpy.ndarray of uint8, shape (H, W) or (H, W, 3)
        Grey or BGR.
    valid : numpy.ndarray of uint8, shape (H, W), optional
        Nonzero where the picture shows the scene (default: everywhere).
    min_fraction : float
        Smallest face width searched for, as a fraction of the picture's width.

    Returns
    -------
    list of Detection
        ``kind = "face"``, an upright box centred on the face; ``score`` grows with the
        re-check's windows (frontal) or the neighbours (profile).
    """
    gray = _gray(image)
    ok = _Valid(gray.shape, valid)
    width = max(48, round(24 / (0.9 * min_fraction)))
    cands = [(b, 0.0) for b in _proposals(gray, width, 0.0)]
    for roll in (FACE_ROLL, -FACE_ROLL):
        cands += [(b, roll) for b in _proposals(gray, max(48, width // 2), roll)]
    found: list[Detection] = []
    kept: list[tuple[float, float, float, float]] = []
    for box, roll in sorted(cands, key=lambda c: -c[0][2]):
        if any(_iou(box, b) >= 0.5 for b in kept) or not ok.inside(*box):
            continue
        kept.append(box)
        for r in dict.fromkeys((roll, 0.0, FACE_ROLL, -FACE_ROLL)):
            votes = _votes(gray, box, r)
            if all(v > t for v, t in zip(votes, FACE_CHECK_VOTES, strict=True)):
                found.append(Detection("face", *box, min(1.0, 0.5 + sum(votes) / 120.0)))
                break
    frontal = list(found)
    prof, kp = _reduced(gray, PROFILE_WIDTH)
    w = prof.shape[1]
    for flip in (False, True):
        img = np.ascontiguousarray(prof[:, ::-1]) if flip else prof
        rects, counts = _cascade("haarcascade_profileface.xml").detectMultiScale2(
            img, 1.1, PROFILE_NEIGHBOURS, minSize=(24, 24))
        for (x, y, bw, bh), n in zip(rects, np.ravel(counts), strict=True):
            x0 = (w - x - bw) if flip else x
            d = Detection("face", float(x0) * kp, float(y) * kp, float(bw) * kp,
                          float(bh) * kp, min(1.0, 0.4 + 0.3 * min(1.0, float(n) / 20)))
            # A profile window on a frontal face found already (part of the same face).
            if not any(_overlap_small(d.box, f.box) > 0.3 for f in frontal):
                found.append(d)
    return [d for d in _nms(found) if ok.inside(*d.box)]


def _overlap_small(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Intersection of two boxes over the smaller one's area."""
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    return ix * iy / max(1e-9, min(a[2] * a[3], b[2] * b[3]))


@per_thread
def _hog() -> Any:
    import cv2

    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    return hog


def people(image: NDArray[np.uint8], valid: NDArray[np.uint8] | None = None
           ) -> list[Detection]:
    """Standing people (HOG detector at :data:`PEOPLE_WIDTH`; people from 128 px tall
    there).

    Parameters
    ----------
    image : numpy.ndarray of uint8, shape (H, W) or (H, W, 3)
        Grey or BGR.
    valid : numpy.ndarray of uint8, shape (H, W), optional
        Nonzero where the picture shows the scene.

    Returns
    -------
    list of Detection
        ``kind = "person"``; ``score = 1 - exp(-SVM margin)``.
    """
    gray = _gray(image)
    small, k = _reduced(gray, PEOPLE_WIDTH)
    if small.shape[0] < 128 or small.shape[1] < 64:
        return []
    rects, weights = _hog().detectMultiScale(small, winStride=(8, 8), padding=(8, 8),
                                             scale=1.1)
    ok = _Valid(gray.shape, valid)
    dets = [Detection("person", float(x) * k, float(y) * k, float(w) * k, float(h) * k,
                      1.0 - math.exp(-float(s)))
            for (x, y, w, h), s in zip(rects, np.ravel(weights), strict=True) if s > 0.5]
    return [d for d in _nms(dets) if ok.inside(*d.box)]


#: Largest aspect (long over short axis of its moment ellipse) of a compact object.
BLOB_MAX_ASPECT = 2.5
#: Least IoU of a region with its moment ellipse (a square scores 0.83, the bulged squares
#: of a checker wall in a stereographic picture 0.89–0.91, a disc about 0.97).
BLOB_MIN_FIT = 0.92
#: Smallest and largest object areas, as fractions of the picture's area.
BLOB_MIN_AREA, BLOB_MAX_AREA = 0.0008, 0.08


@per_thread
def _mser(area: int) -> Any:
    import cv2

    return cv2.MSER_create(delta=5, min_area=max(30, round(BLOB_MIN_AREA * area)),
                           max_area=round(BLOB_MAX_AREA * area), max_variation=0.5)


def _ellipse_fit(mask: NDArray[np.uint8]) -> tuple[float, float, float, float, float] | None:
    """Moment ellipse of a binary region: ``(cx, cy, aspect, fit, area)`` (fit: IoU of
    the region and the ellipse), None if degenerate."""
    import cv2

    m = cv2.moments(mask, binaryImage=True)
    if m["m00"] < 4:
        return None
    cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
    a, b, c = m["mu20"] / m["m00"], m["mu11"] / m["m00"], m["mu02"] / m["m00"]
    root = math.sqrt(max(0.0, ((a - c) / 2) ** 2 + b * b))
    l1, l2 = (a + c) / 2 + root, (a + c) / 2 - root
    if l2 <= 0:
        return None
    ax1, ax2 = 2 * math.sqrt(l1), 2 * math.sqrt(l2)
    angle = 0.5 * math.degrees(math.atan2(2 * b, a - c))
    ell = np.zeros_like(mask)
    s = 16  # sub-pixel precision of cv2.ellipse (4 fractional bits)
    cv2.ellipse(ell, (round(cx * s), round(cy * s)), (round(ax1 * s), round(ax2 * s)),
                angle, 0, 360, 1, -1, cv2.LINE_8, 4)
    inter = int(np.count_nonzero(ell & mask))
    union = int(np.count_nonzero(ell | mask))
    return cx, cy, ax1 / ax2, inter / max(1, union), float(m["m00"])


def _split(mask: NDArray[np.uint8]) -> list[NDArray[np.uint8]]:
    """A region cut where it narrows, such as two touching discs.

    The cores of its distance transform (deeper than half its largest depth) are the
    parts' seeds; each seed ``i`` stands for a disc of centre ``c_i`` (its deepest
    point) and radius ``r_i`` (that depth), and each pixel ``p`` of the region goes to
    the seed of least ``|p - c_i| - r_i`` (for touching discs: the line through their
    contact). One part if there is one core.
    """
    import cv2

    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    top = float(dist.max())
    if top < 3:
        return [mask]
    n, cores = cv2.connectedComponents((dist > 0.5 * top).astype(np.uint8))
    if n <= 2:
        return [mask]
    ys, xs = np.nonzero(mask)
    cost = np.empty((n - 1, xs.size))
    for i in range(1, n):
        d = np.where(cores == i, dist, 0.0)
        cy, cx = np.unravel_index(int(np.argmax(d)), d.shape)
        cost[i - 1] = np.hypot(xs - cx, ys - cy) - d[cy, cx]
    owner = np.argmin(cost, axis=0)
    parts = []
    for i in range(n - 1):
        part = np.zeros_like(mask)
        part[ys[owner == i], xs[owner == i]] = 1
        parts.append(part)
    return parts


def _fill(mask: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The region with its holes filled (a highlight inside a sphere)."""
    import cv2

    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros_like(mask)
    cv2.drawContours(out, contours, -1, 1, -1)
    return out


def _objects(mask: NDArray[np.uint8], ox: int, oy: int, min_area: float,
             split: bool = True) -> list[tuple[float, float, float, float, float]]:
    """Compact objects of one region mask (offset ``ox, oy``) as ``(x, y, w, h, fit)``
    (regions and parts of at least ``min_area`` pixels)."""
    import cv2

    fit = _ellipse_fit(mask)
    if fit is None or fit[4] < min_area:
        return []
    if fit[2] <= BLOB_MAX_ASPECT and fit[3] >= BLOB_MIN_FIT:
        x, y, w, h = cv2.boundingRect(mask)
        return [(float(x + ox), float(y + oy), float(w), float(h), fit[3])]
    if not split:
        return []
    out = []
    for part in _split(mask):
        if part is not mask:
            out.extend(_objects(part, ox, oy, min_area, split=False))
    return out


def blobs(image: NDArray[np.uint8], valid: NDArray[np.uint8] | None = None
          ) -> list[Detection]:
    """Compact objects that stand out from their surroundings, round or elongated.

    Candidates are the maximally stable extremal regions (MSER, both polarities) of the
    grey picture and of its colour saturation, of :data:`BLOB_MIN_AREA` to
    :data:`BLOB_MAX_AREA` of the picture's area. A region (holes filled) is an object
    when its moment ellipse has an aspect of at most :data:`BLOB_MAX_ASPECT` and covers
    it well (IoU ≥ :data:`BLOB_MIN_FIT`); one that is not, such as two touching
    spheres, is cut where it narrows (:func:`_split`) and each part is tested alike.
    Overlapping candidates (the same object at several levels or in both channels)
    keep the best-fitting one; one whose centre lies inside a kept larger object (a
    highlight, a pattern on it) is dropped.

    Parameters
    ----------
    image : numpy.ndarray of uint8, shape (H, W, 3) or (H, W)
        BGR or grey.
    valid : numpy.ndarray of uint8, shape (H, W), optional
        Nonzero where the picture shows the scene.

    Returns
    -------
    list of Detection
        ``kind = "blob"``, the box of the object's region; ``score`` from the ellipse
        fit (0 at :data:`BLOB_MIN_FIT`, 1 for a perfect ellipse).
    """
    import cv2

    gray = _gray(image)
    chans = [gray] if image.ndim == 2 else [gray, cv2.cvtColor(image, cv2.COLOR_BGR2HSV)[:, :, 1]]
    ok = _Valid(gray.shape, valid)
    area = int(gray.shape[0] * gray.shape[1])
    det = _mser(area)
    min_area = max(30.0, BLOB_MIN_AREA * area)
    cands: list[Detection] = []
    for ch in chans:
        regions, _ = det.detectRegions(ch)
        for pts in regions:
            x, y, w, h = cv2.boundingRect(pts)
            if not ok.inside(x, y, w, h) or max(w, h) > 4 * BLOB_MAX_ASPECT * min(w, h):
                continue
            mask = np.zeros((h + 2, w + 2), np.uint8)
            mask[pts[:, 1] - y + 1, pts[:, 0] - x + 1] = 1
            for bx, by, bw, bh, fit in _objects(_fill(mask), x - 1, y - 1, min_area):
                score = min(1.0, max(0.0, (fit - BLOB_MIN_FIT) / (1.0 - BLOB_MIN_FIT)))
                cands.append(Detection("blob", bx, by, bw, bh, score))
    kept: list[Detection] = []
    for d in sorted(cands, key=lambda d: (-d.score, -d.w * d.h)):
        if all(_iou(d.box, k.box) <= 0.5 for k in kept):
            kept.append(d)
    out: list[Detection] = []
    for d in sorted(kept, key=lambda d: -d.w * d.h):
        cx, cy = d.centre
        if not any(k.x <= cx <= k.x + k.w and k.y <= cy <= k.y + k.h for k in out):
            out.append(d)
    return [d for d in out if ok.inside(*d.box)]
