"""Hard cuts, found while a clip is decoded: frames are pushed one at a time.

Each frame is reduced to a 64×36 thumbnail (:func:`thumbnail`). Between consecutive
frames the detector measures two changes:

* **structure**: one minus the best normalised cross-correlation of the new thumbnail's
  centre (58×30) with the previous thumbnail, over shifts of up to ±3 thumbnail pixels
  (±4.7% of the width) (:func:`structure_change`). A pan, shake or zoom of a few percent
  per frame is matched by a shift; a change of brightness or contrast (a flash, an
  exposure step) leaves the correlation at 1. A cut between two pictures of the same
  tone, which barely changes the histogram, still changes the structure completely.
* **colour**: the Bhattacharyya distance of 8×4×4-bin HSV histograms
  (:func:`colour_change`), which is what tells two flat pictures apart.

A frame's *change* is the structure change where both thumbnails have texture (a grey
standard deviation of at least :data:`FLAT_STD`), else the colour change. A frame ``i``
starts a new shot when its change

1. is at least :data:`MIN_CHANGE`;
2. is at least :data:`RATIO` times the largest of the change just before it, the change
   just after it and the median change of the :data:`WINDOW` frames before it (plus
   :data:`FLOOR`): a dissolve, a pan or shake changes every frame alike, a cut stands out
   from both neighbours and from the recent past;
3. lasts: frame ``i - 1`` differs from each of the :data:`LOOKAHEAD` frames from ``i + 1``
   on by at least :data:`PERSIST` times the cut's change. A flash of up to
   :data:`LOOKAHEAD` frames comes back to the picture before it and is no cut.

So the decision on a frame comes :data:`LOOKAHEAD` frames after it (at the end of the
clip, with the frames there are). Costs about 0.2 ms a frame on top of the thumbnail
(0.6 ms for a 1080p frame).
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["LOOKAHEAD", "CutDetector", "Thumb", "thumbnail"]

#: Thumbnail size (width, height) in pixels.
SIZE = (64, 36)
#: Largest shift (thumbnail pixels) the structure change compensates.
SHIFT = 3
#: Least grey standard deviation (0..255) of a thumbnail with texture enough to correlate.
FLAT_STD = 2.0
#: Least change of a cut.
MIN_CHANGE = 0.15
#: How many times the change around it a cut's change must be ...
RATIO = 3.0
#: ... plus this.
FLOOR = 0.02
#: Frames before a frame whose median change is the recent past.
WINDOW = 12
#: Frames after a cut that must all differ from the frame before it.
LOOKAHEAD = 4
#: ... by at least this fraction of the cut's change.
PERSIST = 0.5


@dataclass(frozen=True)
class Thumb:
    """A frame's thumbnail, as the detector compares it.

    Attributes
    ----------
    grey : numpy.ndarray of float32, shape (36, 64)
        Grey levels, 0..255.
    hist : numpy.ndarray of float32, shape (8, 4, 4)
        HSV histogram (hue, saturation, value bins).
    textured : bool
        Whether the grey standard deviation reaches :data:`FLAT_STD`.
    """

    grey: NDArray[np.float32]
    hist: NDArray[np.float32]
    textured: bool

    @classmethod
    def of(cls, bgr: NDArray[np.uint8]) -> Thumb:
        """The thumbnail of a BGR uint8 picture, shape (H, W, 3) (reduced to :data:`SIZE`
        by area averaging if it is another size)."""
        import cv2

        if (bgr.shape[1], bgr.shape[0]) != SIZE:
            bgr = cv2.resize(bgr, SIZE, interpolation=cv2.INTER_AREA)
        grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)
        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        hist = cv2.calcHist([hsv], [0, 1, 2], None, [8, 4, 4], [0, 180, 0, 256, 0, 256])
        return cls(grey, hist, float(grey.std()) >= FLAT_STD)


def thumbnail(frame: Any) -> Thumb:
    """The thumbnail of a decoded PyAV video frame (any size and pixel format), reduced by
    swscale's area filter straight to 64×36 BGR."""
    return Thumb.of(frame.reformat(width=SIZE[0], height=SIZE[1], format="bgr24",
                                   interpolation="AREA").to_ndarray())


def structure_change(a: Thumb, b: Thumb) -> float:
    """One minus the best normalised cross-correlation of ``b``'s centre with ``a`` over
    shifts of up to :data:`SHIFT` pixels; in [0, 1] (0: the same picture, moved, brighter
    or of other contrast; about 1: unrelated pictures)."""
    import cv2

    s = SHIFT
    r = cv2.matchTemplate(a.grey, np.ascontiguousarray(b.grey[s:-s, s:-s]),
                          cv2.TM_CCOEFF_NORMED)
    return float(min(1.0, max(0.0, 1.0 - float(r.max()))))


def colour_change(a: Thumb, b: Thumb) -> float:
    """Bhattacharyya distance of the two HSV histograms, in [0, 1]."""
    import cv2

    return float(cv2.compareHist(a.hist, b.hist, cv2.HISTCMP_BHATTACHARYYA))


def change(a: Thumb, b: Thumb) -> float:
    """The change from ``a`` to ``b``: structure where both have texture, else colour."""
    if a.textured and b.textured:
        return structure_change(a, b)
    return colour_change(a, b)


class CutDetector:
    """Streaming hard-cut detector.

    Push every frame's thumbnail in order with :meth:`push`; each call returns the
    decisions made by then, ``(index, is_cut)`` for every frame in order, each frame
    exactly once, :data:`LOOKAHEAD` frames late; :meth:`finish` returns the rest. Frame 0
    is never a cut.

    Attributes
    ----------
    cuts : list of int
        The frames decided to be cuts so far (each the first frame of a new shot).
    changes : list of float
        The change of every frame pushed from the one before (0 for frame 0).
    """

    def __init__(self) -> None:
        self.cuts: list[int] = []
        self.changes: list[float] = []
        self._thumbs: deque[Thumb] = deque(maxlen=LOOKAHEAD + 2)
        self._next = 0  # the next frame to decide

    def push(self, thumb: Thumb) -> list[tuple[int, bool]]:
        """Add the next frame; the decisions now made.

        Parameters
        ----------
        thumb : Thumb
            The frame's thumbnail (:func:`thumbnail` or :meth:`Thumb.of`).

        Returns
        -------
        list of (int, bool)
            Frame index and whether it starts a new shot, in order.
        """
        self.changes.append(change(self._thumbs[-1], thumb) if self._thumbs else 0.0)
        self._thumbs.append(thumb)
        out = []
        while self._next + LOOKAHEAD < len(self.changes):
            out.append(self._decide(self._next))
        return out

    def finish(self) -> list[tuple[int, bool]]:
        """The decisions on the frames not yet decided (the clip has ended)."""
        out = []
        while self._next < len(self.changes):
            out.append(self._decide(self._next))
        return out

    def _decide(self, i: int) -> tuple[int, bool]:
        self._next = i + 1
        is_cut = i > 0 and self._is_cut(i)
        if is_cut:
            self.cuts.append(i)
        return i, is_cut

    def _is_cut(self, i: int) -> bool:
        c = self.changes
        d = c[i]
        if d < MIN_CHANGE:
            return False
        before = c[max(1, i - WINDOW):i]
        around = [c[i - 1] if i > 1 else 0.0, c[i + 1] if i + 1 < len(c) else 0.0,
                  statistics.median(before) if before else 0.0]
        if d < RATIO * max(around) + FLOOR:
            return False
        # The thumbnails kept are those of frames len(c) - len(thumbs) .. len(c) - 1.
        first = len(c) - len(self._thumbs)
        prev = self._thumbs[i - 1 - first]
        return all(change(prev, self._thumbs[k - first]) >= PERSIST * d
                   for k in range(i + 1, min(len(c), i + 1 + LOOKAHEAD)))
