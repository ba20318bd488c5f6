"""Detectors run on one analysis picture (OpenCV only; rectilinear picture, reduced size).

Each returns plain arrays in the analysis picture's pixels:

- :func:`line_segments`: long straight segments (OpenCV's line segment detector);
- :func:`faces`: frontal and profile faces (the Haar cascades OpenCV ships);
- :func:`people`: standing people (OpenCV's HOG + linear SVM people detector);
- :func:`blobs`: compact round regions that stand out from their surroundings
  (:class:`cv2.SimpleBlobDetector` on the grey picture and on its colour saturation).

None of them downloads anything; the cascades come with the ``opencv`` wheel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.plan.threadlocal import per_thread

__all__ = ["blobs", "faces", "line_segments", "people"]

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


@per_thread
def _cascade(name: str) -> Any:
    import cv2

    c = cv2.CascadeClassifier(cv2.data.haarcascades + name)
    if c.empty():  # pragma: no cover - the wheel ships them
        raise FileNotFoundError(name)
    return c


def _nms(boxes: list[tuple[float, float, float, float]], overlap: float = 0.3
         ) -> list[tuple[float, float, float, float]]:
    """Drop boxes that overlap a larger kept one by more than ``overlap`` (IoU)."""
    kept: list[tuple[float, float, float, float]] = []
    for b in sorted(boxes, key=lambda b: -b[2] * b[3]):
        x, y, w, h = b
        ok = True
        for k in kept:
            ix = max(0.0, min(x + w, k[0] + k[2]) - max(x, k[0]))
            iy = max(0.0, min(y + h, k[1] + k[3]) - max(y, k[1]))
            inter = ix * iy
            if inter / (w * h + k[2] * k[3] - inter) > overlap:
                ok = False
                break
        if ok:
            kept.append(b)
    return kept


#: Widths the face and people detectors run at (pixels; smaller pictures as they are).
FACE_WIDTH = 320
PROFILE_WIDTH = 240
PEOPLE_WIDTH = 480


def _reduced(gray: NDArray[np.uint8], width: int) -> tuple[NDArray[np.uint8], float]:
    """``gray`` reduced to ``width`` (if wider) and the factor back to its pixels."""
    import cv2

    if gray.shape[1] <= width:
        return gray, 1.0
    h = max(1, round(gray.shape[0] * width / gray.shape[1]))
    return cv2.resize(gray, (width, h), interpolation=cv2.INTER_AREA), gray.shape[1] / width


def faces(gray: NDArray[np.uint8]) -> list[tuple[float, float, float, float]]:
    """Faces, frontal and in profile (both ways), as ``(x, y, w, h)`` boxes in pixels.

    The frontal cascade runs at :data:`FACE_WIDTH`, the profile one, both ways, at
    :data:`PROFILE_WIDTH`; in practice faces are found from about a tenth of the picture's
    width (a 35 px face in a 320 px picture).
    """

    boxes: list[tuple[float, float, float, float]] = []
    for name, width in (("haarcascade_frontalface_default.xml", FACE_WIDTH),
                        ("haarcascade_profileface.xml", PROFILE_WIDTH)):
        small, k = _reduced(gray, width)
        # No whole-picture equalisation: a large flat region (sky, a wall) stretches the
        # histogram and loses faces the raw cascade finds.
        eq = small
        w = small.shape[1]
        c = _cascade(name)
        for flip in (False, True) if "profile" in name else (False,):
            img = eq[:, ::-1].copy() if flip else eq
            # The frontal cascade on finer scale steps: it finds the most faces.
            sf = 1.2 if "profile" in name else 1.1
            for (x, y, bw, bh) in c.detectMultiScale(img, sf, 4, minSize=(20, 20)):
                x0 = (w - x - bw) if flip else x
                boxes.append((float(x0) * k, float(y) * k, float(bw) * k, float(bh) * k))
    return _nms(boxes)


@per_thread
def _hog() -> Any:
    import cv2

    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    return hog


def people(gray: NDArray[np.uint8]) -> list[tuple[float, float, float, float]]:
    """Standing people (HOG detector at :data:`PEOPLE_WIDTH`), as ``(x, y, w, h)`` boxes
    in pixels (people from 128 px tall there)."""
    small, k = _reduced(gray, PEOPLE_WIDTH)
    if small.shape[0] < 128 or small.shape[1] < 64:
        return []
    rects, weights = _hog().detectMultiScale(small, winStride=(8, 8), padding=(8, 8),
                                             scale=1.1)
    boxes = [(float(x) * k, float(y) * k, float(w) * k, float(h) * k)
             for (x, y, w, h), s in zip(rects, np.ravel(weights), strict=True) if s > 0.5]
    return _nms(boxes)


@per_thread
def _blob_detector(area: int) -> Any:
    import cv2

    p = cv2.SimpleBlobDetector_Params()
    p.filterByColor = False
    p.filterByArea = True
    p.minArea = max(30.0, 0.0008 * area)
    p.maxArea = 0.08 * area
    p.filterByCircularity = True
    p.minCircularity = 0.6
    p.filterByConvexity = True
    p.minConvexity = 0.9
    p.filterByInertia = True
    p.minInertiaRatio = 0.3  # a sphere near a wide picture's margin is an elongated ellipse
    p.minThreshold, p.maxThreshold, p.thresholdStep = 20, 240, 20
    p.minRepeatability = 3
    return cv2.SimpleBlobDetector_create(p)


def blobs(bgr: NDArray[np.uint8]) -> list[tuple[float, float, float]]:
    """Compact round regions, as ``(x, y, radius)`` in pixels (grey and saturation).

    Parameters
    ----------
    bgr : numpy.ndarray of uint8, shape (H, W, 3) or (H, W)
    """
    import cv2

    chans = [bgr] if bgr.ndim == 2 else [cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY),
                                          cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[:, :, 1]]
    det = _blob_detector(int(bgr.shape[0] * bgr.shape[1]))
    found: list[tuple[float, float, float]] = []
    for ch in chans:
        for kp in det.detect(ch):
            x, y, r = float(kp.pt[0]), float(kp.pt[1]), float(kp.size) / 2.0
            if all(math.hypot(x - a, y - b) > 0.5 * max(r, c) for a, b, c in found):
                found.append((x, y, r))
    return found
