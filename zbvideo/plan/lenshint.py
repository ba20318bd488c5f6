"""Is the lens missing or wrong? Curved long edges in a plan's perspective picture.

With the right lens, the lines view of a plan (:mod:`zbvideo.plan.views`) is a perspective
picture and the scene's straight edges are straight there. Without a lens (``--hfov``
alone on fisheye footage) or with the wrong one, they are arcs that bow the same way about
the picture's centre: outwards (barrel: the lens is missing or too weak) or inwards
(pincushion: too strong). The line detector then finds them only as chains of short
segments, and nothing would be straightened.

:func:`curved_edges` counts such arcs in one picture: short LSD segments linked end to end
(small gap, small turn at each joint) into chains at least :data:`MIN_CHAIN` of the
diagonal long, turning one way throughout by at least :data:`MIN_TURN_DEG` with a sagitta
of at least :data:`MIN_SAGITTA` of the chord, all bowing the same way about the centre.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["MIN_ARCS", "MIN_CHAIN", "MIN_SAGITTA", "MIN_SEGMENT", "MIN_TURN_DEG", "curved_edges",
           "lens_hint"]

#: Shortest segment linked into chains, as a fraction of the picture's diagonal.
MIN_SEGMENT = 0.015
#: Shortest chain counted, as a fraction of the picture's diagonal.
MIN_CHAIN = 0.15
#: Least total turn of a chain (degrees).
MIN_TURN_DEG = 8.0
#: Least sagitta (largest distance from the chord) over the chord's length.
MIN_SAGITTA = 0.02
#: Least mean number of arcs per analysed frame that warns (measured: real photographs
#: taken as 110° pictures 0–3, a cup's round rim among them; a render through a GoPro
#: HERO9 Wide lens analysed with --hfov alone 8, with its lens 0).
MIN_ARCS = 5.0
#: Largest turn at one joint (degrees) and largest gap between linked ends (× diagonal).
_JOINT_DEG, _GAP = 25.0, 0.012


def _direction(seg: NDArray[np.float64]) -> float:
    return math.atan2(seg[3] - seg[1], seg[2] - seg[0])


def _turn(a: float, b: float) -> float:
    """Signed angle from direction ``a`` to ``b`` in (-π, π]."""
    d = (b - a + math.pi) % (2.0 * math.pi) - math.pi
    return d if d != -math.pi else math.pi


def _chains(seg: NDArray[np.float64], gap: float) -> list[list[NDArray[np.float64]]]:
    """Segments linked end to end (each oriented along its chain), longest seeds first."""
    n = len(seg)
    used = np.zeros(n, bool)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    # Both orientations of every segment: row j (as found) and row n + j (reversed).
    both = np.concatenate([seg, seg[:, [2, 3, 0, 1]]])
    ang = np.arctan2(both[:, 3] - both[:, 1], both[:, 2] - both[:, 0])
    joint = math.radians(_JOINT_DEG)
    chains = []
    for i in np.argsort(-length, kind="stable"):
        if used[i]:
            continue
        used[i] = True
        chain = [seg[i].copy()]
        for forward in (True, False):
            while True:
                end = chain[-1] if forward else chain[0]
                p = end[2:] if forward else end[:2]
                q = both[:, :2] if forward else both[:, 2:]
                dist = np.hypot(q[:, 0] - p[0], q[:, 1] - p[1])
                turn = np.abs((ang - _direction(end) + math.pi) % (2.0 * math.pi) - math.pi)
                ok = (dist < gap) & (turn < joint) & ~np.concatenate([used, used])
                if not ok.any():
                    break
                j = int(np.flatnonzero(ok)[np.argmin(dist[ok])])
                used[j % n] = True
                if forward:
                    chain.append(both[j].copy())
                else:
                    chain.insert(0, both[j].copy())
        if len(chain) >= 3:
            chains.append(chain)
    return chains


def _bow(chain: list[NDArray[np.float64]], centre: tuple[float, float], diag: float) -> int:
    """+1 for an arc bowing away from the centre (barrel), -1 towards it, 0 not an arc."""
    pts = np.array([c[:2] for c in chain] + [chain[-1][2:]], np.float64)
    a, b = pts[0], pts[-1]
    d = b - a
    chord = float(np.hypot(*d))
    arc = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    if arc < MIN_CHAIN * diag or chord <= 0:
        return 0
    turns = [_turn(_direction(chain[k]), _direction(chain[k + 1])) for k in range(len(chain) - 1)]
    total = sum(turns)
    small = math.radians(1.5)
    if abs(total) < math.radians(MIN_TURN_DEG):
        return 0
    if any(t * total < 0 and abs(t) > small for t in turns):
        return 0  # turns both ways: a wiggly contour, not an arc
    cross = ((pts[:, 0] - a[0]) * d[1] - (pts[:, 1] - a[1]) * d[0]) / chord
    k = int(np.argmax(np.abs(cross)))
    if abs(cross[k]) < MIN_SAGITTA * chord:
        return 0
    side_bulge = np.sign(cross[k])
    side_centre = np.sign((centre[0] - a[0]) * d[1] - (centre[1] - a[1]) * d[0])
    if side_centre == 0:
        return 0
    return 1 if side_bulge != side_centre else -1


def curved_edges(segments: NDArray[np.float64], shape: tuple[int, int],
                 valid: NDArray[np.bool_] | None, centre: tuple[float, float]) -> int:
    """Signed count of long one-way arcs in a perspective picture.

    Parameters
    ----------
    segments : numpy.ndarray of float64, shape (n, 4)
        ``x1, y1, x2, y2`` of the lines view's LSD segments (pixels), at least
        :data:`MIN_SEGMENT` of the diagonal long (:func:`zbvideo.plan.detect.line_segments`
        with that ``min_fraction``: the plan runs LSD once for lines and for this).
    shape : (int, int)
        ``(H, W)`` of the lines view.
    valid : numpy.ndarray of bool, shape (H, W), optional
        Pixels that show the scene (segments touching the rest are left out).
    centre : (float, float)
        The principal point, pixels.

    Returns
    -------
    int
        Arcs bowing outwards (barrel) minus arcs bowing inwards (pincushion).
    """
    seg = np.asarray(segments, np.float64).reshape(-1, 4)
    h, w = shape
    diag = math.hypot(w, h)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    keep = length >= MIN_SEGMENT * diag
    if valid is not None:
        for col in ((0, 1), (2, 3)):
            u = np.clip(np.rint(seg[:, col[0]]).astype(int), 0, w - 1)
            v = np.clip(np.rint(seg[:, col[1]]).astype(int), 0, h - 1)
            keep &= np.asarray(valid, bool)[v, u]
    seg = seg[keep]
    if len(seg) > 400:  # the longest: a textured picture has thousands of short segments
        seg = seg[np.argsort(-np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]))[:400]]
    return int(sum(_bow(c, centre, diag) for c in _chains(seg, _GAP * diag)))


def lens_hint(curved: list[int], straight: list[int]) -> str | None:
    """The warning for a clip's frames, or None when its edges look straight.

    Parameters
    ----------
    curved : list of int
        :func:`curved_edges` of each analysed frame.
    straight : list of int
        Long straight segments of each analysed frame.
    """
    if not curved:
        return None
    c = float(np.mean(curved))
    s = float(np.mean(straight)) if straight else 0.0
    if abs(c) < MIN_ARCS or abs(c) < 0.1 * s:
        return None
    how = ("bow outwards (barrel): the lens is missing or its correction too weak"
           if c > 0 else "bow inwards (pincushion): the lens's correction is too strong")
    return (f"long edges of the perspective picture are curved ({abs(c):.1f} arcs per "
            f"frame against {s:.1f} straight lines) and {how}; give the camera's lens with "
            "--lens FILE, --preset NAME or --lensfun MAKER MODEL")
