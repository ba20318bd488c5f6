"""λ chosen from what the scene holds: ``zbvideo plan`` and ``--lambda auto``.

:func:`plan_clip` (a video or still file) and :func:`plan_image` (a picture in
memory) sample frames, bring them to the rectilinear plane (through the lens
when one is given), detect long straight segments and compact objects
(:mod:`zbvideo.plan.detect`), split the clip into shots at cuts, and choose
for each shot the λ field of least weighted error (:mod:`zbvideo.plan.score`).
The result holds the :class:`~zbvideo.keyframes.Keyframes` (what ``--keyframes``
reads; :meth:`PlanResult.toml` is its file text, each key with a comment
saying why) and the :class:`~zbvideo.plan.evidence.Evidence` (plain data,
:meth:`~zbvideo.plan.evidence.Evidence.to_json`), so a pipeline can inspect or
override it.

What the plan keeps: one constant λ when the evidence does not vary with
direction; per-direction keys where it does; time keys only at cuts (λ switches
between two keys one frame apart) and where the content changes within a shot
(λ ramps between two keys at most :data:`MAX_RATE` per second, monotonically);
elsewhere λ is held.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import deque
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InputFileError, InvalidArgumentError
from zbvideo.geometry.projection import LambdaField
from zbvideo.keyframes import Keyframes
from zbvideo.plan.evidence import Evidence, FrameEvidence, SceneObject, Segment, Shot
from zbvideo.plan.score import Problem, shrink_to_bound
from zbvideo.plan.views import MARGIN, SOURCE_MARGIN, Plane, View, Views, make_views
from zbvideo.settings import Correction

__all__ = ["PREFER", "Evidence", "PlanResult", "plan_clip", "plan_image"]

#: ``--prefer`` → μ (0 keeps shapes, 1 keeps lines).
PREFER: dict[str, float] = {"shapes": 0.25, "balanced": 0.5, "lines": 0.75}
#: Default sampling rate (frames analysed per second of video).
DEFAULT_RATE = 2.0
#: Default analysis width in pixels.
DEFAULT_WIDTH = 640
#: Smallest side of the analysis picture the detectors work on, pixels.
MIN_ANALYSIS_SIDE = 16
#: Largest analysis width, pixels.
MAX_ANALYSIS_WIDTH = 8192
#: Range of the sampling rate, frames per second.
RATE_RANGE = (1e-3, 1e3)
#: Object weights by detector.
_KIND_WEIGHT = {"face": 2.0, "person": 1.5, "blob": 1.0}
#: Most segments one shot's choice is scored on (the longest).
_MAX_SEGMENTS = 96
#: Most objects scored per shot (the largest).
_MAX_OBJECTS = 64
#: Largest roughness ratio of a chosen field at the analysis size (the descent keeps
#: :data:`zbvideo.plan.score.BOUND` on a coarser grid; the ratio grows slightly with size).
_FINAL_BOUND = 0.95
#: Largest rate of change of λ within a shot (per second).
MAX_RATE = 0.5
#: L1 distance of evidence signatures (of at most 4) that counts as a content change.
_CONTENT_CHANGE = 1.2


@dataclass
class PlanResult:
    """What a plan decided and why.

    Attributes
    ----------
    keyframes : Keyframes
        λ over time and direction (what ``--keyframes`` reads).
    evidence : Evidence
        The detections, shots and cuts (:meth:`Evidence.to_json`).
    fields : list of LambdaField
        The λ field of each shot, in order.
    comments : list of str
        One comment per key of :attr:`keyframes`.
    pictures : dict of int to numpy.ndarray
        The analysed pictures (BGR uint8, the source reduced to the analysis size) of the
        first frame of up to three shots, by frame index (for reports; not in the
        evidence).
    views : Views
        The plane and the two analysis views (internal; used by reports).
    transform : ViewTransform or None
        The correction at the analysis size (its λ replaced by each shot's field in
        :meth:`corrected`).
    """

    keyframes: Keyframes
    evidence: Evidence
    fields: list[LambdaField] = field(default_factory=list)
    comments: list[str] = field(default_factory=list)
    pictures: dict[int, NDArray[np.uint8]] = field(default_factory=dict, repr=False)
    views: Any = field(default=None, repr=False)
    transform: Any = field(default=None, repr=False)

    @property
    def plane(self) -> Any:
        """The rectilinear plane of the analysis (:class:`~zbvideo.plan.views.Plane`)."""
        return self.views.plane

    def corrected(self, index: int) -> NDArray[np.uint8]:
        """The analysed picture of frame ``index`` (a key of :attr:`pictures`) corrected
        with the λ planned for it: the correction itself (lens, framing) at the analysis
        size."""
        from zbvideo.maps.static import build_grid
        from zbvideo.settings import apply_grid
        from zbvideo.warp import Interp

        shot = next(s for s in self.evidence.shots if s.first_frame <= index <= s.last_frame)
        tf = dataclasses.replace(self.transform, lam=self.fields[shot.number - 1])
        return apply_grid(self.pictures[index], build_grid(tf), Interp.LINEAR)

    @property
    def static_field(self) -> LambdaField | None:
        """The one λ field of the whole clip, or None when λ changes over time."""
        first = self.fields[0]
        return first if all(f == first for f in self.fields) else None

    def toml(self) -> str:
        """The keyframe file text, each key with the comment that says why."""
        ev = self.evidence
        lines = [f"# zbvideo plan of {Path(ev.source).name}: {len(ev.shots)} shot(s), "
                 f"{len(ev.frames)} frame(s) analysed, mu = {ev.mu:g}, "
                 f"default lambda {ev.default_lambda:.3g}",
                 "schema_version = 1", "smoothing = 0.0", ""]
        for key, why in zip(self.keyframes.keys, self.comments, strict=True):
            lines.append(f"# {why}")
            lines.append("[[key]]")
            lines.append(f"time = {_decimal(key.time)}")
            lines.append(f"lambda = {key.lam:.4g}")
            if key.directions:
                items = ", ".join(f'"{d:g}" = {v:.4g}' for d, v in key.directions)
                lines.append(f"directions = {{ {items} }}")
            lines.append("")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """A JSON summary: the shots with their λ, and the evidence."""
        return {"shots": [dataclasses.asdict(s) for s in self.evidence.shots],
                "static": self.static_field is not None,
                "keys": len(self.keyframes.keys), "evidence": self.evidence.to_json()}


def _decimal(t: Fraction | None) -> str:
    assert t is not None
    return f"{float(t):.6f}".rstrip("0").rstrip(".") if t else "0.0"


# -- one picture --------------------------------------------------------------------------------
#: Shortest part of a segment kept once clipped to the scene pixels, and shortest line kept
#: once its collinear pieces are joined (fractions of the diagonal).
_MIN_CLIPPED = 0.06
#: Shortest piece LSD contributes to a line (fraction of the diagonal).
_MIN_PIECE = 0.03
#: Largest distance of a piece's end points from another piece's line for the two to be one
#: line (analysis pixels).
_COLLINEAR_PX = 1.5


def _follow_lines(pieces: list[tuple[float, float, float, float]], diag: float
                  ) -> list[tuple[float, float, float, float]]:
    """Collinear pieces of one straight line joined into the whole line (its extreme end
    points): a plank that LSD finds in pieces, broken where something crosses it, is scored
    along its length, where its bend is (a piece near the centre bends little).

    Two pieces are one line when their directions differ by under 1° and every end point
    of each lies within :data:`_COLLINEAR_PX` of the other's line; the gap between them
    may be anything (the line continues behind what hides it).
    """
    segs = [np.array(p, np.float64) for p in pieces]
    segs.sort(key=lambda q: -math.hypot(q[2] - q[0], q[3] - q[1]))
    lines: list[list[NDArray[np.float64]]] = []
    for q in segs:
        d = q[2:] - q[:2]
        for group in lines:
            g = group[0]
            e = g[2:] - g[:2]
            n = np.array([-e[1], e[0]]) / math.hypot(*e)
            m = np.array([-d[1], d[0]]) / math.hypot(*d)
            parallel = abs(float(np.dot(n, d)) / math.hypot(*d)) < math.sin(math.radians(1.0))
            if parallel and all(abs(float(np.dot(n, p - g[:2]))) <= _COLLINEAR_PX
                                for p in (q[:2], q[2:])) \
                    and all(abs(float(np.dot(m, p - q[:2]))) <= _COLLINEAR_PX
                            for p in (g[:2], g[2:])):
                group.append(q)
                break
        else:
            lines.append([q])
    out = []
    for group in lines:
        g = group[0]
        e = (g[2:] - g[:2]) / math.hypot(*(g[2:] - g[:2]))
        pts = np.concatenate([[q[:2], q[2:]] for q in group])
        t = (pts - g[:2]) @ e
        a, b = g[:2] + e * t.min(), g[:2] + e * t.max()
        if math.hypot(*(b - a)) >= _MIN_CLIPPED * diag:
            out.append((float(a[0]), float(a[1]), float(b[0]), float(b[1])))
    return out


def _clip_segment(view: View, x1: float, y1: float, x2: float, y2: float,
                  min_fraction: float | None = None
                  ) -> tuple[float, float, float, float] | None:
    """The longest stretch of a segment at least :data:`MARGIN` from the empty region and
    the frame's edge (None when too short): an edge between the picture and the empty
    region is not a scene line, and a line's end that touches it is cut off."""
    n = max(2, int(math.hypot(x2 - x1, y2 - y1)) + 1)
    s = np.linspace(0.0, 1.0, n)
    u, v = x1 + (x2 - x1) * s, y1 + (y2 - y1) * s
    px, py = view.to_plane(u, v)
    with np.errstate(invalid="ignore"):
        ok = (view.distance(u, v) >= MARGIN) & (view.plane.edge_distance(px, py)
                                               >= SOURCE_MARGIN)
    if not ok.any():
        return None
    # Longest run of True.
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    a, b = s[starts[k]], s[stops[k] - 1]
    seg = (x1 + (x2 - x1) * a, y1 + (y2 - y1) * a, x1 + (x2 - x1) * b, y1 + (y2 - y1) * b)
    h, w = view.dist.shape
    least = _MIN_CLIPPED if min_fraction is None else min_fraction
    if math.hypot(seg[2] - seg[0], seg[3] - seg[1]) < least * math.hypot(w, h):
        return None
    return seg


def _detect(small: NDArray[np.uint8], views: Views, index: int, time_s: float,
            people: bool = True) -> FrameEvidence:
    """Detections of one reduced source picture as evidence: lines on its perspective view,
    objects on its stereographic view, nothing near the empty region or the frame's edge
    (``people=False`` leaves out the face and people detectors, the costliest)."""
    import cv2

    from zbvideo.plan import detect, lenshint

    plane = views.plane
    lv, sv = views.lines, views.shapes
    pic = lv.picture(small)
    gray = cv2.cvtColor(pic, cv2.COLOR_BGR2GRAY)
    segments: list[Segment] = []
    objects: list[SceneObject] = []
    straight = 0
    # One LSD run for both: the lens hint's short segments, and the pieces of lines.
    raw = detect.line_segments(gray, min_fraction=lenshint.MIN_SEGMENT)
    long_enough = np.hypot(raw[:, 2] - raw[:, 0], raw[:, 3] - raw[:, 1]) \
        >= _MIN_PIECE * math.hypot(*gray.shape)
    pieces = [c for r in raw[long_enough]
              if (c := _clip_segment(lv, *(float(v) for v in r), _MIN_PIECE)) is not None]
    for merged in _follow_lines(pieces, math.hypot(*gray.shape)):
        clipped = _clip_segment(lv, *merged)
        if clipped is None:
            continue
        x1, y1, x2, y2 = clipped
        straight += 1
        px, py = lv.to_plane(np.array([x1, x2]), np.array([y1, y2]))
        s = np.linspace(0.0, 1.0, 2 if plane.lens is None else 9)
        src = plane.to_source(px[0] + (px[1] - px[0]) * s, py[0] + (py[1] - py[0]) * s)
        segments.append(Segment(
            points=src.round(2).tolist(), plane=[[float(px[0]), float(py[0])],
                                                 [float(px[1]), float(py[1])]],
            length_px=float(math.hypot(x2 - x1, y2 - y1) * plane.scale),
            phi_deg=[_phi(px[0], py[0]), _phi(px[1], py[1])]))
    curved = lenshint.curved_edges(raw, gray.shape, lv.dist >= MARGIN,
                                   (plane.cam.cx, plane.cam.cy))
    shapes = sv.picture(small)
    sgray = cv2.cvtColor(shapes, cv2.COLOR_BGR2GRAY)
    valid = sv.valid
    found = detect.faces(sgray, valid) + detect.people(sgray, valid) if people else []
    for b in detect.blobs(shapes, valid):  # a blob on a face or person is that one
        if not any(math.dist(b.centre, d.centre) < max(b.w, b.h, d.w, d.h) / 2 for d in found):
            found.append(b)
    for d in found:
        x, y, w, h = d.box
        cx, cy = d.centre
        box_u = np.array([x, x + w, x, x + w, cx])
        box_v = np.array([y, y, y + h, y + h, cy])
        if np.any(sv.distance(box_u, box_v) < MARGIN):
            continue  # touches the empty region or the frame's edge
        bx, by = sv.to_plane(box_u, box_v)
        with np.errstate(invalid="ignore"):
            if not np.all(plane.edge_distance(bx, by) >= SOURCE_MARGIN):
                continue
        px, py = bx[-1:], by[-1:]
        rad = sv.plane_radius(cx, cy, max(w, h) / 2)
        src = plane.to_source(px, py)[0]
        objects.append(SceneObject(d.kind, [round(float(src[0]), 2), round(float(src[1]), 2)],
                                   float(rad * plane.cam.fx * plane.scale),
                                   [float(px[0]), float(py[0])], _phi(px[0], py[0]),
                                   round(float(d.score), 4)))
    return FrameEvidence(index, time_s, 0, segments, objects, curved, straight)


def _phi(x: float, y: float) -> float:
    return round(math.degrees(math.atan2(-float(y), float(x))) % 360.0, 3)


def _to_bgr8(image: NDArray) -> NDArray[np.uint8]:
    import cv2

    img = image
    if img.dtype != np.uint8:
        top = 65535.0 if img.dtype == np.uint16 else 1.0
        img = np.clip(img.astype(np.float64) * (255.0 / top), 0, 255).round().astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = img[:, :, :3]
    return np.ascontiguousarray(img)


def _analysis_size(width: int, height: int, target: int,
                   source: str | None = None) -> tuple[int, int]:
    """The analysis picture's size; refused (one line) where the detectors cannot work."""
    if not (isinstance(target, (int, np.integer)) and not isinstance(target, bool)
            and MIN_ANALYSIS_SIDE <= target <= MAX_ANALYSIS_WIDTH):
        raise InvalidArgumentError(f"--analysis-width {target!r} is outside "
                                   f"{MIN_ANALYSIS_SIDE} to {MAX_ANALYSIS_WIDTH} px: give a "
                                   f"width such as {DEFAULT_WIDTH}")
    size = (width, height) if width <= target else (target,
                                                    max(2, round(height * target / width)))
    if min(size) < MIN_ANALYSIS_SIDE:
        at = "" if size == (width, height) else f", analysed at {size[0]}x{size[1]} px"
        raise InvalidArgumentError(f"the picture is {width}x{height} px{at}: under "
                                   f"{MIN_ANALYSIS_SIDE} px a side, too small to find lines "
                                   "or objects in; give --lambda instead of planning (or a "
                                   "larger --analysis-width)",
                                   filename=None if source in (None, "<array>") else source)
    return size


def _reduce(bgr: NDArray[np.uint8], aw: int, ah: int) -> NDArray[np.uint8]:
    """The source picture at the analysis size (both views are made from it)."""
    import cv2

    if bgr.shape[1] != aw or bgr.shape[0] != ah:
        bgr = cv2.resize(bgr, (aw, ah), interpolation=cv2.INTER_AREA)
    return bgr


# -- choosing λ ---------------------------------------------------------------------------------
def _mu(prefer: str, mu: float | None) -> float:
    if mu is not None:
        if not (math.isfinite(mu) and 0.0 <= mu <= 1.0):
            raise InvalidArgumentError(f"--mu {mu!r} is outside [0, 1]: give a value from 0 "
                                       "(keep shapes) to 1 (keep lines)")
        return float(mu)
    if prefer not in PREFER:
        raise InvalidArgumentError(f"--prefer {prefer!r} is not one of {', '.join(PREFER)}")
    return PREFER[prefer]


def _span(degs: list[float]) -> str:
    """``80–110°`` for the shortest arc holding every direction (``all directions``)."""
    if not degs:
        return ""
    a = np.sort(np.mod(np.asarray(degs), 360.0))
    gaps = np.diff(np.concatenate([a, a[:1] + 360.0]))
    i = int(np.argmax(gaps))
    if gaps[i] < 30.0:
        return "all directions"
    lo, hi = a[(i + 1) % a.size], a[i]
    if abs(hi - lo) < 1.0:
        return f"{lo:.0f}°"
    return f"{lo:.0f}–{hi:.0f}°"  # counter-clockwise from lo to hi (may pass 0°)


def _gather(frames: list[FrameEvidence]) -> tuple[Any, ...]:
    """One shot's evidence as arrays: segments, weights, objects, weights, and the items."""
    all_segs = [s for f in frames for s in f.segments]
    all_objs = [o for f in frames for o in f.objects]
    objs = sorted(all_objs, key=lambda o: -o.radius)[:_MAX_OBJECTS]
    n = max(1, len(frames))
    # A long shot: its longest segments speak for it (weights are normalised per kind).
    segs = sorted(all_segs, key=lambda s: -s.length_px)[:_MAX_SEGMENTS]
    seg_arr = np.array([s.plane for s in segs], np.float64).reshape(-1, 2, 2)
    seg_w = np.array([s.length_px for s in segs], np.float64) / n
    obj_arr = np.array([[*o.plane, 0.0] for o in objs], np.float64).reshape(-1, 3)
    # Radii on the plane: the source radius over the source focal length.
    for i, o in enumerate(objs):
        obj_arr[i, 2] = o.radius
    # Weighed by the detector's confidence: a doubtful detection counts for little.
    obj_w = np.array([_KIND_WEIGHT[o.kind] * o.score for o in objs], np.float64) / n
    return seg_arr, seg_w, obj_arr, obj_w, all_segs, all_objs


def _reason(segs: list[Segment], objs: list[SceneObject], frames: int) -> str:
    parts = []
    if segs:
        per = len(segs) / max(1, frames)
        parts.append(f"{per:.3g} long line(s) per frame at "
                     f"{_span([p for s in segs for p in s.phi_deg])}")
    kinds: dict[str, list[float]] = {}
    for o in objs:
        kinds.setdefault(o.kind, []).append(o.phi_deg)
    names = {"face": "face(s)", "person": "person(s)", "blob": "round object(s)"}
    for k, phis in kinds.items():
        where = (" and ".join(f"{p:.0f}°" for p in sorted(phis)) if len(phis) <= 3
                 else _span(phis))
        parts.append(f"{len(phis) / max(1, frames):.3g} {names[k]} per frame at {where}")
    return ", ".join(parts) if parts else "no long lines or compact objects"


def _choose(frames: list[FrameEvidence], plane: Plane, src_focal: float, mu: float,
            default: float, check: Any = None) -> tuple[LambdaField, float, str]:
    seg_arr, seg_w, obj_arr, obj_w, segs, objs = _gather(frames)
    obj_arr[:, 2] = obj_arr[:, 2] / src_focal
    choice = Problem(plane.R, seg_arr, seg_w, obj_arr, obj_w, mu, default,
                     roughness=check).solve()
    return choice.field, choice.cost, _reason(segs, objs, len(frames))


def _max_change(a: LambdaField, b: LambdaField) -> float:
    """Largest difference of two fields over the directions (every degree)."""
    phi = np.radians(np.arange(0.0, 360.0, 1.0))
    return float(np.max(np.abs(a(phi) - b(phi))))


def _field_key(f: LambdaField) -> dict[str, float]:
    if f.is_constant:
        return {"all": float(f.values[0])}
    return {f"{a:g}": float(v) for a, v in zip(f.angles_deg, f.values, strict=True)}


# -- the driver ----------------------------------------------------------------------------------
def _default_lambda(mu: float, R: float) -> float:
    from zbvideo.geometry.tradeoff import lambda_from_mu

    return float(round(lambda_from_mu(mu, R), 3))


def plan_image(image: NDArray, correction: Correction | None = None, *,
               prefer: str = "balanced", mu: float | None = None,
               analysis_width: int = DEFAULT_WIDTH, source: str = "<array>") -> PlanResult:
    """Plan λ for one picture held in memory.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W) or (H, W, C)
        Pixels in OpenCV order (grey, BGR, BGRA), uint8, uint16 or float in [0, 1].
    correction : Correction
        Camera (or lens) of the picture; its λ settings are not used.
    prefer : {"shapes", "balanced", "lines"}
        The trade-off, unless ``mu`` is given.
    mu : float, optional
        μ in [0, 1] (0 keeps shapes, 1 keeps lines).
    analysis_width : int
        Pictures wider than this are reduced to it for the analysis.
    source : str
        Name for messages and the evidence.

    Returns
    -------
    PlanResult
        One key (time 0).
    """
    correction = correction or Correction()
    h, w = image.shape[:2]
    aw, ah = _analysis_size(w, h, analysis_width, source)
    views = make_views(correction, w, h, aw, ah)
    m = _mu(prefer, mu)
    default = _default_lambda(m, views.plane.R)
    pic = _reduce(_to_bgr8(image), aw, ah)
    fe = _detect(pic, views, 0, 0.0)
    fe = dataclasses.replace(fe, shot=1)
    ev = Evidence(source, w, h, [aw, ah], 1, [fe], mu=m, default_lambda=default)
    return _finish(ev, views, _analysis_transform(correction, w, h, aw, ah),
                   [(0, 0, Fraction(0), Fraction(0))], [Fraction(0)], {0: pic})


def _content_parts(frames: list[FrameEvidence]) -> list[list[FrameEvidence]]:
    """Split one shot's analysed frames where what they hold changes (no cut needed).

    Each frame's signature is where its evidence lies: the share of its line points and
    of its objects in each of 12 direction bins. The shot is split in two at the frame
    that best separates the mean signatures of the two sides, if they differ by more
    than :data:`_CONTENT_CHANGE` (L1, of at most 4), each side holding at least two
    analysed frames; then each side likewise.
    """
    if len(frames) < 4:
        return [frames]
    sig = np.array([_signature(f) for f in frames])
    best, at = 0.0, 0
    for k in range(2, len(frames) - 1):
        d = float(np.abs(sig[:k].mean(axis=0) - sig[k:].mean(axis=0)).sum())
        if d > best:
            best, at = d, k
    if best <= _CONTENT_CHANGE:
        return [frames]
    return _content_parts(frames[:at]) + _content_parts(frames[at:])


def _signature(f: FrameEvidence) -> NDArray[np.float64]:
    lines = np.zeros(12)
    objs = np.zeros(12)
    for sg in f.segments:
        for p in sg.phi_deg:
            lines[int(p // 30) % 12] += sg.length_px
    for o in f.objects:
        objs[int(o.phi_deg // 30) % 12] += 1.0
    return np.concatenate([lines / max(lines.sum(), 1e-12), objs / max(objs.sum(), 1e-12)])


def _analysis_transform(correction: Correction, w: int, h: int, aw: int, ah: int,
                        pixel_aspect: float = 1.0) -> Any:
    """The correction of the ``w × h`` source reduced to ``aw × ah`` (its framing, lens and
    output aspect; no crop): the bound is measured and reports are drawn on it, with λ
    replaced by each candidate field."""
    c = dataclasses.replace(correction, mu=None, lam=LambdaField.constant(1.0), crop=None,
                            out_size=None)
    ow, oh = correction.output_size(w, h)
    tf = c.transform(aw, ah, pixel_aspect)
    return dataclasses.replace(tf, out_size=(aw, max(2, round(oh * aw / ow))))


def _finish(ev: Evidence, views: Views, transform: Any,
            shots: list[tuple[int, int, Fraction, Fraction]],
            times: list[Fraction], pictures: dict[int, NDArray[np.uint8]]) -> PlanResult:
    """Choose each shot's (or content part's) field, merge equal neighbours, write keys.

    At a cut: the old field held to the last frame before it, the new one from the cut's
    frame. At a content change inside a shot: a ramp between two keys, long enough that
    λ changes by at most :data:`MAX_RATE` per second (the monotone cubic between two keys
    with flat ends peaks at 1.5 times its mean slope).
    """
    from zbvideo.maps.smoothness import Bound

    plane = views.plane
    focal = plane.cam.fx * plane.scale
    check = Bound(transform)
    fine = Bound(transform, transform.width)  # the final check, at the analysis size

    fields: list[LambdaField] = []
    keys: list[dict[str, Any]] = []
    comments: list[str] = []
    number = 0
    for n, (first, last, _t0, _t1) in enumerate(shots, start=1):
        shot_frames = [f for f in ev.frames if first <= f.index <= last]
        parts = _content_parts(shot_frames) if shot_frames else [[]]
        for j, frames in enumerate(parts):
            number += 1
            p_first = first if j == 0 else frames[0].index
            p_last = last if j == len(parts) - 1 else parts[j + 1][0].index - 1
            p_t0, p_t1 = times[p_first], times[p_last]
            for i, f in enumerate(ev.frames):
                if p_first <= f.index <= p_last:
                    ev.frames[i] = dataclasses.replace(f, shot=number)
            fld, cost, why = _choose(frames, plane, focal, ev.mu, ev.default_lambda, check)
            fld = shrink_to_bound(fld, fine, _FINAL_BOUND)
            label = f"shot {n}" if len(parts) == 1 else f"shot {n} part {j + 1}"
            where = f"{label}, {float(p_t0):.2f}–{float(p_t1):.2f} s: {why}"
            ev.shots.append(Shot(number, p_first, p_last, float(p_t0), float(p_t1),
                                 _field_key(fld), why, round(float(cost), 6),
                                 "start" if number == 1 else ("cut" if j == 0 else "content")))
            if fields and fld == fields[-1]:
                fields.append(fld)
                comments[-1] = comments[-1] + f"; same λ for {label}"
                continue
            if fields and j == 0:  # a cut: hold the old λ up to its last frame, then switch
                hold = max(_floor6(times[p_first - 1]), keys[-1]["time"] + Fraction(1, 10**6))
                keys.append({"time": hold, "field": fields[-1]})
                comments.append(f"end of shot {n - 1}: hold its λ up to the cut")
                keys.append({"time": _ceil6(p_t0), "field": fld})
            elif fields:  # a content change: ramp at MAX_RATE around the change
                change = _max_change(fields[-1], fld)
                half = Fraction(1.5 * change / MAX_RATE / 2).limit_denominator(10**6)
                mid = (times[parts[j - 1][-1].index] + p_t0) / 2
                lo = max(_ceil6(mid - half), keys[-1]["time"] + Fraction(1, 10**6))
                keys.append({"time": lo, "field": fields[-1]})
                comments.append(f"{label}: content changes, λ ramps from here")
                keys.append({"time": _ceil6(lo + 2 * half), "field": fld})
            else:
                keys.append({"time": Fraction(0), "field": fld})
            comments.append(where)
            fields.append(fld)
    union = sorted({a for k in keys for a in (() if k["field"].is_constant
                                               else k["field"].angles_deg)})
    from zbvideo.keyframes import Key

    out = []
    for k in keys:
        f: LambdaField = k["field"]
        lam = float(np.mean(f.values)) if not f.is_constant else float(f.values[0])
        dirs = tuple((a, round(float(f(math.radians(a))), 4)) for a in union)
        out.append(Key(k["time"], None, round(lam, 4), dirs if not f.is_constant or union
                       else ()))
    kf = Keyframes(tuple(out), 0.0, ev.source)
    kf._check_directions()
    ev.warnings.extend(_lens_warning(ev))
    return PlanResult(kf, ev, fields, comments, pictures, views, transform)


def _floor6(t: Fraction) -> Fraction:
    return Fraction(math.floor(t * 10**6), 10**6)


def _ceil6(t: Fraction) -> Fraction:
    return Fraction(math.ceil(t * 10**6), 10**6)


def plan_clip(path: str | Path, correction: Correction | None = None, *,
              prefer: str = "balanced", mu: float | None = None,
              rate: float = DEFAULT_RATE, analysis_width: int = DEFAULT_WIDTH) -> PlanResult:
    """Plan λ over time and direction for a video (or a still picture) file.

    Every frame is decoded once (for the cut detector, :mod:`zbvideo.plan.cuts`, on a
    64×36 thumbnail); ``rate`` frames per second, and the first frame of each shot,
    are analysed at ``analysis_width``.

    Parameters
    ----------
    path : path
        The input.
    correction : Correction, optional
        Camera (or lens) of the input; its λ settings are not used.
    prefer, mu :
        The trade-off (see :func:`plan_image`).
    rate : float
        Frames analysed per second (:data:`RATE_RANGE`: 0.001 to 1000).
    analysis_width : int
        Analysis width in pixels.

    Returns
    -------
    PlanResult
        The keyframes (time keys only at cuts) and the evidence.

    Raises
    ------
    InputFileError
        The file cannot be read, or holds no frame to analyse.
    InvalidArgumentError
        Bad ``prefer``/``mu``/``rate``, or the camera is not given.
    """
    from zbvideo.io.output import check_input
    from zbvideo.io.probe import is_still_image

    src = check_input(path)
    if not (math.isfinite(rate) and RATE_RANGE[0] <= rate <= RATE_RANGE[1]):
        raise InvalidArgumentError(f"--rate {rate!r} is outside {RATE_RANGE[0]:g} to "
                                   f"{RATE_RANGE[1]:g} frames analysed per second: give e.g. "
                                   f"{DEFAULT_RATE:g}")
    if is_still_image(src):
        from zbvideo.io.stills import read_image

        img, _ = read_image(src)
        return plan_image(img, correction, prefer=prefer, mu=mu,
                          analysis_width=analysis_width, source=str(src))
    from zbvideo.io.decode import open_video
    from zbvideo.plan import cuts as cut_detector

    correction = correction or Correction()
    m = _mu(prefer, mu)
    vs = open_video(src)
    try:
        w, h = vs.width, vs.height
        aw, ah = _analysis_size(w, h, analysis_width, str(src))
        views = make_views(correction, w, h, aw, ah, float(vs.pixel_aspect))
        default = _default_lambda(m, views.plane.R)
        ev = Evidence(str(src), w, h, [aw, ah], 0, mu=m, default_lambda=default)
        times: list[Fraction] = []
        cuts: list[int] = []
        pictures: dict[int, NDArray[np.uint8]] = {}
        step = Fraction(1) / Fraction(rate).limit_denominator(1000)
        tb = vs.time_base
        pts0: int | None = None
        state = {"next_t": Fraction(0)}

        def analyse(i: int, t: Fraction, bgr: NDArray[np.uint8], cut: bool) -> None:
            pic = _reduce(bgr, aw, ah)
            # Faces and people move slowly: their detectors (most of an analysed frame's
            # time) on every other analysed frame and on a shot's first.
            hog = cut or len(ev.frames) % 2 == 0
            ev.frames.append(_detect(pic, views, i, float(t), people=hog))
            if (cut or i == 0) and len(pictures) < 3:  # a shot's first frame, for reports
                pictures[i] = pic
            state["next_t"] = t + step

        def small(frame: Any) -> NDArray[np.uint8]:
            return frame.reformat(width=aw, height=ah, format="bgr24",
                                  interpolation="AREA").to_ndarray()

        # Cuts (zbvideo.plan.cuts): the detector decides on each frame a few frames after
        # it, so the frames wait here, in order, until it has.
        detector = cut_detector.CutDetector()
        waiting: deque[tuple[int, Fraction, Any]] = deque()

        def decided(decisions: list[tuple[int, bool]]) -> None:
            for _, is_cut in decisions:
                pi, pt, pframe = waiting.popleft()
                if is_cut:
                    cuts.append(pi)
                if is_cut or pt >= state["next_t"]:
                    analyse(pi, pt, small(pframe), is_cut)

        for kind, frame in vs.packets_and_frames(set()):
            if kind != "frame":
                continue
            i = len(times)
            pts = frame.pts if frame.pts is not None else i
            pts0 = pts if pts0 is None else pts0
            t = (pts - pts0) * tb if frame.pts is not None else Fraction(i) / (vs.rate or 25)
            times.append(t)
            waiting.append((i, t, frame))
            decided(detector.push(cut_detector.thumbnail(frame)))
        decided(detector.finish())
    finally:
        vs.close()
    if not times:
        raise InputFileError("holds no video frame to analyse: the plan needs at least one "
                             "decodable frame", filename=src)
    ev.frame_count = len(times)
    ev.cuts = cuts
    bounds = [0, *cuts, len(times)]
    shots = [(a, b - 1, times[a], times[b - 1]) for a, b in itertools.pairwise(bounds)]
    return _finish(ev, views, _analysis_transform(correction, w, h, aw, ah,
                                                  float(vs.pixel_aspect)),
                   shots, times, pictures)


def _lens_warning(ev: Evidence) -> list[str]:
    """One warning when the perspective pictures' long edges are curved one way."""
    from zbvideo.plan.lenshint import lens_hint

    msg = lens_hint([f.curved_edges for f in ev.frames], [f.straight_edges for f in ev.frames])
    return [] if msg is None else [f"{ev.source}: {msg}"]
