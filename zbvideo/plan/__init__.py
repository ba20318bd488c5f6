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
direction; per-direction keys where it does; time keys only at cuts (λ is held
within a shot, so it never changes faster than the cut itself and never
oscillates; at a cut it switches between two keys one frame apart).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InputFileError, InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.keyframes import Keyframes
from zbvideo.plan.evidence import Evidence, FrameEvidence, SceneObject, Segment, Shot
from zbvideo.plan.score import Problem
from zbvideo.settings import Correction

__all__ = ["PREFER", "Evidence", "PlanResult", "plan_clip", "plan_image"]

#: ``--prefer`` → μ (0 keeps shapes, 1 keeps lines).
PREFER: dict[str, float] = {"shapes": 0.25, "balanced": 0.5, "lines": 0.75}
#: Default sampling rate (frames analysed per second of video).
DEFAULT_RATE = 2.0
#: Default analysis width in pixels.
DEFAULT_WIDTH = 640
#: Object weights by detector.
_KIND_WEIGHT = {"face": 2.0, "person": 1.5, "blob": 1.0}
#: Most segments one shot's choice is scored on (the longest).
_MAX_SEGMENTS = 96
#: Most objects scored per shot (the largest).
_MAX_OBJECTS = 64
#: Cut thresholds: histogram (Bhattacharyya) distance, mean absolute thumbnail change.
_CUT_HIST, _CUT_MAD = 0.3, 0.12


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
    """

    keyframes: Keyframes
    evidence: Evidence
    fields: list[LambdaField] = field(default_factory=list)
    comments: list[str] = field(default_factory=list)
    pictures: dict[int, NDArray[np.uint8]] = field(default_factory=dict, repr=False)
    plane: Any = field(default=None, repr=False)

    def corrected(self, index: int) -> NDArray[np.uint8]:
        """The analysed picture of frame ``index`` (a key of :attr:`pictures`) corrected
        with the λ planned for it (analysis size, rectilinear input)."""
        from zbvideo.geometry.transform import ViewTransform
        from zbvideo.maps.static import build_grid
        from zbvideo.settings import apply_grid
        from zbvideo.warp import Interp

        shot = next(s for s in self.evidence.shots if s.first_frame <= index <= s.last_frame)
        tf = ViewTransform(self.plane.cam, self.fields[shot.number - 1])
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


# -- the analysis plane -----------------------------------------------------------------------
@dataclass(frozen=True)
class _Plane:
    """How analysis pixels relate to the rectilinear plane and to source pixels."""

    cam: Camera          # rectilinear camera of the analysis picture
    R: float             # its corner radius (tan Θ)
    scale: float         # source pixels per analysis pixel
    lens: Any = None     # the source lens at full size (None: perspective input)
    grid: Any = None     # analysis-size remap to the rectilinear picture (lens only)

    def to_plane(self, u: NDArray[np.float64], v: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        c = self.cam
        return (np.asarray(u) - c.cx) / c.fx, (np.asarray(v) - c.cy) / c.fy

    def to_source(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Plane points → source pixels, shape (n, 2)."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        if self.lens is None:
            c = self.cam
            return np.stack([(c.cx + c.fx * x) * self.scale + (self.scale - 1) / 2,
                             (c.cy + c.fy * y) * self.scale + (self.scale - 1) / 2], axis=-1)
        r = np.hypot(x, y)
        with np.errstate(invalid="ignore", divide="ignore"):
            cs, sn = np.where(r > 0, x / r, 1.0), np.where(r > 0, y / r, 0.0)
        u, v = self.lens.project(np.arctan(r), cs, sn)
        return np.stack([u, v], axis=-1)


def _plane(correction: Correction, width: int, height: int, aw: int, ah: int,
           pixel_aspect: float = 1.0) -> _Plane:
    """The analysis plane of a ``width × height`` source analysed at ``aw × ah``."""
    if correction.lens is None:
        cam = correction.camera.resolve(width, height, pixel_aspect).scaled(aw, ah)
        return _Plane(cam, cam.corner_radius(), width / aw)
    from zbvideo.geometry.transform import ViewTransform
    from zbvideo.maps.static import build_grid

    small = correction.lens.lens_for(aw, ah)
    theta = small.corner_theta()
    if not theta < math.radians(85.0):
        raise InvalidArgumentError(
            f"the lens's picture reaches {math.degrees(2 * theta):.0f}° across: it has no "
            "rectilinear picture to analyse and only λ = 0 is defined there; give --lambda 0")
    cam = small.camera()
    tf = ViewTransform(cam, LambdaField.constant(1.0), lens=small)
    # λ = 1 in angle form: ρ = tan θ / tan Θ, a perspective picture of focal f·R/tan Θ.
    k = cam.corner_radius() / math.tan(theta)
    rect = dataclasses.replace(cam, fx=cam.fx * k, fy=cam.fy * k)
    return _Plane(rect, math.tan(theta), width / aw, correction.lens.lens_for(width, height),
                  build_grid(tf))


def _analysis_size(width: int, height: int, target: int) -> tuple[int, int]:
    if width <= target:
        return width, height
    return target, max(2, round(height * target / width))


# -- one picture --------------------------------------------------------------------------------
def _detect(bgr: NDArray[np.uint8], plane: _Plane, index: int, time_s: float
            ) -> FrameEvidence:
    """Detections of one analysis picture (already rectilinear) as evidence."""
    import cv2

    from zbvideo.plan import detect

    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    ev = FrameEvidence(index, time_s, 0)
    for x1, y1, x2, y2 in detect.line_segments(gray):
        px, py = plane.to_plane(np.array([x1, x2]), np.array([y1, y2]))
        s = np.linspace(0.0, 1.0, 2 if plane.lens is None else 9)
        src = plane.to_source(px[0] + (px[1] - px[0]) * s, py[0] + (py[1] - py[0]) * s)
        ev.segments.append(Segment(
            points=src.round(2).tolist(), plane=[[float(px[0]), float(py[0])],
                                                 [float(px[1]), float(py[1])]],
            length_px=float(math.hypot(x2 - x1, y2 - y1) * plane.scale),
            phi_deg=[_phi(px[0], py[0]), _phi(px[1], py[1])]))
    found: list[tuple[str, float, float, float]] = []
    for x, y, w, h in detect.faces(gray):
        found.append(("face", x + w / 2, y + h / 2, max(w, h) / 2))
    for x, y, w, h in detect.people(gray):
        found.append(("person", x + w / 2, y + h / 2, max(w, h) / 2))
    for x, y, r in detect.blobs(bgr):
        if not any(math.hypot(x - a, y - b) < max(r, c) for _, a, b, c in found):
            found.append(("blob", x, y, r))
    for kind, x, y, r in found:
        px, py = plane.to_plane(np.array([x]), np.array([y]))
        src = plane.to_source(px, py)[0]
        ev.objects.append(SceneObject(kind, [round(float(src[0]), 2), round(float(src[1]), 2)],
                                      float(r * plane.scale), [float(px[0]), float(py[0])],
                                      _phi(px[0], py[0])))
    return ev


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


def _prepare(bgr: NDArray[np.uint8], plane: _Plane, aw: int, ah: int) -> NDArray[np.uint8]:
    """Reduce to the analysis size and, with a lens, remap to the rectilinear picture."""
    import cv2

    if bgr.shape[1] != aw or bgr.shape[0] != ah:
        bgr = cv2.resize(bgr, (aw, ah), interpolation=cv2.INTER_AREA)
    if plane.grid is not None:
        from zbvideo.settings import apply_grid
        from zbvideo.warp import Interp

        bgr = apply_grid(bgr, plane.grid, Interp.LINEAR)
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
    obj_w = np.array([_KIND_WEIGHT[o.kind] for o in objs], np.float64) / n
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


def _choose(frames: list[FrameEvidence], plane: _Plane, src_focal: float, mu: float,
            default: float) -> tuple[LambdaField, float, str]:
    seg_arr, seg_w, obj_arr, obj_w, segs, objs = _gather(frames)
    obj_arr[:, 2] = obj_arr[:, 2] / src_focal
    choice = Problem(plane.R, seg_arr, seg_w, obj_arr, obj_w, mu, default).solve()
    return choice.field, choice.cost, _reason(segs, objs, len(frames))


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
    aw, ah = _analysis_size(w, h, analysis_width)
    plane = _plane(correction, w, h, aw, ah)
    m = _mu(prefer, mu)
    default = _default_lambda(m, plane.R)
    pic = _prepare(_to_bgr8(image), plane, aw, ah)
    fe = _detect(pic, plane, 0, 0.0)
    fe = dataclasses.replace(fe, shot=1)
    ev = Evidence(source, w, h, [aw, ah], 1, [fe], mu=m, default_lambda=default)
    return _finish(ev, plane, [(0, 0, Fraction(0), Fraction(0))], [Fraction(0)], {0: pic})


def _finish(ev: Evidence, plane: _Plane, shots: list[tuple[int, int, Fraction, Fraction]],
            times: list[Fraction], pictures: dict[int, NDArray[np.uint8]]) -> PlanResult:
    """Choose each shot's field, merge equal neighbours, write the keys."""
    focal = plane.cam.fx * plane.scale
    fields: list[LambdaField] = []
    keys: list[dict[str, Any]] = []
    comments: list[str] = []
    for n, (first, last, t0, t1) in enumerate(shots, start=1):
        frames = [f for f in ev.frames if first <= f.index <= last]
        for i, f in enumerate(ev.frames):
            if first <= f.index <= last:
                ev.frames[i] = dataclasses.replace(f, shot=n)
        fld, cost, why = _choose(frames, plane, focal, ev.mu, ev.default_lambda)
        where = f"shot {n}, {float(t0):.2f}–{float(t1):.2f} s: {why}"
        ev.shots.append(Shot(n, first, last, float(t0), float(t1), _field_key(fld), why,
                             round(float(cost), 6)))
        if fields and fld == fields[-1]:
            fields.append(fld)
            comments[-1] = comments[-1] + f"; same λ for shot {n}"
            continue
        if fields:  # hold the previous shot's λ up to its last frame, then switch
            keys.append({"time": _floor6(times[first - 1]), "field": fields[-1]})
            comments.append(f"end of shot {n - 1}: hold its λ up to the cut")
        keys.append({"time": _ceil6(t0) if fields else Fraction(0), "field": fld})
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
    return PlanResult(kf, ev, fields, comments, pictures, plane)


def _floor6(t: Fraction) -> Fraction:
    return Fraction(math.floor(t * 10**6), 10**6)


def _ceil6(t: Fraction) -> Fraction:
    return Fraction(math.ceil(t * 10**6), 10**6)


def plan_clip(path: str | Path, correction: Correction | None = None, *,
              prefer: str = "balanced", mu: float | None = None,
              rate: float = DEFAULT_RATE, analysis_width: int = DEFAULT_WIDTH) -> PlanResult:
    """Plan λ over time and direction for a video (or a still picture) file.

    Every frame is decoded once (for the cut detector, on a small grey
    thumbnail); ``rate`` frames per second, and the first frame of each shot,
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
        Frames analysed per second (> 0).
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
    if not (math.isfinite(rate) and rate > 0):
        raise InvalidArgumentError(f"sampling rate {rate!r} must be a positive number of "
                                   "frames per second")
    if is_still_image(src):
        from zbvideo.io.stills import read_image

        img, _ = read_image(src)
        return plan_image(img, correction, prefer=prefer, mu=mu,
                          analysis_width=analysis_width, source=str(src))
    import cv2

    from zbvideo.io.decode import open_video

    correction = correction or Correction()
    m = _mu(prefer, mu)
    vs = open_video(src)
    try:
        w, h = vs.width, vs.height
        aw, ah = _analysis_size(w, h, analysis_width)
        plane = _plane(correction, w, h, aw, ah, float(vs.pixel_aspect))
        default = _default_lambda(m, plane.R)
        ev = Evidence(str(src), w, h, [aw, ah], 0, mu=m, default_lambda=default)
        times: list[Fraction] = []
        cuts: list[int] = []
        pictures: dict[int, NDArray[np.uint8]] = {}
        prev: tuple[Any, Any] | None = None
        next_t = Fraction(0)
        step = Fraction(1) / Fraction(rate).limit_denominator(1000)
        tb = vs.time_base
        pts0: int | None = None
        for kind, frame in vs.packets_and_frames(set()):
            if kind != "frame":
                continue
            i = len(times)
            pts = frame.pts if frame.pts is not None else i
            pts0 = pts if pts0 is None else pts0
            t = (pts - pts0) * tb if frame.pts is not None else Fraction(i) / (vs.rate or 25)
            times.append(t)
            thumb = frame.reformat(width=64, height=36, format="gray",
                                   interpolation="FAST_BILINEAR").to_ndarray()
            hist = cv2.calcHist([thumb], [0], None, [32], [0, 256])
            cv2.normalize(hist, hist)
            cut = False
            if prev is not None:
                d_hist = cv2.compareHist(prev[1], hist, cv2.HISTCMP_BHATTACHARYYA)
                mad = float(np.mean(np.abs(thumb.astype(np.int16) - prev[0]))) / 255.0
                cut = d_hist > _CUT_HIST or mad > _CUT_MAD
            prev = (thumb.astype(np.int16), hist)
            if cut:
                cuts.append(i)
            if cut or t >= next_t:
                bgr = frame.reformat(width=aw, height=ah, format="bgr24",
                                     interpolation="AREA").to_ndarray()
                pic = _prepare(bgr, plane, aw, ah)
                ev.frames.append(_detect(pic, plane, i, float(t)))
                if (cut or i == 0) and len(pictures) < 3:  # a shot's first frame, for reports
                    pictures[i] = pic
                next_t = t + step
    finally:
        vs.close()
    if not times:
        raise InputFileError("holds no video frame to analyse: the plan needs at least one "
                             "decodable frame", filename=src)
    ev.frame_count = len(times)
    ev.cuts = cuts
    bounds = [0, *cuts, len(times)]
    shots = [(a, b - 1, times[a], times[b - 1]) for a, b in itertools.pairwise(bounds)]
    return _finish(ev, plane, shots, times, pictures)
