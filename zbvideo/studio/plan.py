"""The plan's detections for the studio's overlay (``zbvideo studio --plan``).

:class:`PlanOverlay` runs :func:`zbvideo.plan.plan_clip` once per studio session,
on the session's input with the session's camera or lens, in a background thread,
and keeps the result (or the failure, as a message). For a time it answers the
detections of the analysed frame nearest that time in the same shot (a shot, or a
part of one where its content changes, as the plan splits the clip), as the page
draws them.

Coordinates: the plan's evidence gives points in *source pixels* with pixel
centres at integers (the lens's own picture when a lens is given; the plan maps
its rectilinear analysis back through the lens). The page draws in the input
picture's pixels with the origin at the top-left *corner* of the picture (pixel
``i`` covers ``[i, i + 1)``), so every point is shifted by half a pixel:
``page = evidence + 0.5``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

from zbvideo.errors import ZbVideoError

__all__ = ["MAX_ITEMS", "MAX_POINTS", "PlanOverlay", "check_detections", "frame_items",
           "nearest_frame", "plan_detections", "plan_timeline"]

#: Most detections drawn, and points per detection.
MAX_ITEMS = 2000
MAX_POINTS = 4096
#: Seconds a request waits for a plan still running before answering ``pending``.
WAIT_S = 30.0

_KINDS = ("segment", "polyline", "box", "point")


def nearest_frame(evidence: Any, at: float) -> Any | None:
    """The analysed frame nearest ``at`` within the shot that holds ``at``.

    Parameters
    ----------
    evidence : zbvideo.plan.evidence.Evidence
        A plan's evidence.
    at : float
        Seconds from the first frame.

    Returns
    -------
    FrameEvidence or None
        None when the plan analysed no frame of that shot. The shot is the last one
        starting at or before ``at`` (the first shot for an earlier time); ties go to
        the earlier frame.
    """
    shots = evidence.shots
    if not shots:
        return None
    shot = shots[0]
    for s in shots:
        if s.start_s <= at + 1e-9:
            shot = s
    frames = [f for f in evidence.frames if f.shot == shot.number]
    if not frames:
        return None
    return min(frames, key=lambda f: (abs(f.time_s - at), f.time_s))


def frame_items(frame: Any, width: int, height: int) -> list[dict[str, Any]]:
    """The detections of one analysed frame as page items (see :func:`plan_detections`).

    Parameters
    ----------
    frame : zbvideo.plan.evidence.FrameEvidence
        One analysed frame.
    width, height : int
        The input picture's size, pixels.

    Returns
    -------
    list of dict
        Objects first, each a ``box`` from ``centre - radius`` to ``centre + radius``
        clipped to the picture (``[0, width] × [0, height]``), or a ``point`` at its
        centre when its radius is under a pixel, labelled ``"KIND φ°"``; then segments,
        longest first, as ``segment`` (two points) or ``polyline`` (a lens input's
        curved segment), labelled with nothing. All points are the evidence's plus half
        a pixel; at most :data:`MAX_ITEMS`.
    """
    out: list[dict[str, Any]] = []
    for o in frame.objects:
        cx, cy = o.centre[0] + 0.5, o.centre[1] + 0.5
        label = f"{o.kind} {o.phi_deg:.0f}°"
        if o.radius < 1.0:
            out.append({"kind": "point", "points": [[cx, cy]], "label": label})
            continue
        r = o.radius
        out.append({"kind": "box", "label": label, "points": [
            [min(max(cx - r, 0.0), width), min(max(cy - r, 0.0), height)],
            [min(max(cx + r, 0.0), width), min(max(cy + r, 0.0), height)]]})
    for sg in sorted(frame.segments, key=lambda s: -s.length_px):
        pts = [[x + 0.5, y + 0.5] for x, y in sg.points[:MAX_POINTS]]
        out.append({"kind": "segment" if len(pts) == 2 else "polyline", "points": pts,
                    "label": ""})
    return out[:MAX_ITEMS]


def _lam_text(lam: dict[str, float]) -> str:
    if "all" in lam:
        return f"λ {lam['all']:.2f}"
    return "λ " + ", ".join(f"{float(v):.2f} at {float(d):g}°" for d, v in lam.items())


class PlanOverlay:
    """One plan of a studio session's clip, run once, kept, and asked by time.

    Parameters
    ----------
    src : Path
        The input.
    correction : zbvideo.settings.Correction or callable returning one
        The session's camera or lens (its λ settings are not used); a callable is
        called in the plan's thread.
    mu : float, optional
        The plan's shapes ↔ lines trade-off (the command line's ``--mu``).
    note : callable, optional
        Called with one line when the plan finishes or fails (the server's log).
    planner : callable, optional
        Stands in for :func:`zbvideo.plan.plan_clip` (same arguments).

    Notes
    -----
    Thread-safe: :meth:`start` starts the plan at most once, whichever thread asks
    first; every request then reads the same kept result.
    """

    def __init__(self, src: Path, correction: Any, *, mu: float | None = None,
                 note: Callable[[str], None] | None = None,
                 planner: Callable[..., Any] | None = None) -> None:
        self.src = Path(src)
        self._correction = correction
        self._mu = mu
        self._note = note
        self._planner = planner
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = 0.0
        self.result: Any = None
        #: Why the plan failed (one line), or None.
        self.error: str | None = None

    def start(self) -> None:
        """Start the plan in a background thread (once; later calls do nothing)."""
        with self._lock:
            if self._thread is not None:
                return
            self._started = time.monotonic()
            self._thread = threading.Thread(target=self._run, name="zbvideo-studio-plan",
                                            daemon=True)
            self._thread.start()

    def wait(self, timeout: float | None = None) -> bool:
        """Start the plan if needed and wait for it; True once it has finished."""
        self.start()
        return self._done.wait(timeout)

    def _run(self) -> None:
        try:
            planner = self._planner
            if planner is None:
                from zbvideo.plan import plan_clip as planner
            corr = self._correction() if callable(self._correction) else self._correction
            kw = {} if self._mu is None else {"mu": self._mu}
            self.result = planner(self.src, corr, **kw)
            ev = self.result.evidence
            line = (f"plan: {len(ev.frames)} frames analysed, {len(ev.shots)} shot(s), "
                    f"{time.monotonic() - self._started:.1f} s")
        except ZbVideoError as exc:
            self.error = f"the plan failed: {exc}".splitlines()[0]
            line = self.error
        except Exception as exc:  # a plan's bug becomes a message, never a dead server
            self.error = f"the plan failed ({type(exc).__name__}: {exc})".splitlines()[0]
            line = self.error
        try:
            if self._note is not None:
                self._note(line)
        finally:
            self._done.set()

    def timeline(self, rate: Fraction | None, wait: float | None = WAIT_S) -> dict[str, Any]:
        """The plan's keys, shots and cuts (:func:`plan_timeline`), once it has run.

        Returns
        -------
        dict
            ``available``, ``message`` and, when available, :func:`plan_timeline`'s
            fields; while the plan still runs ``pending: True``.
        """
        if not self.wait(wait):
            return {"available": False, "pending": True,
                    "message": f"the plan is still running "
                               f"({time.monotonic() - self._started:.0f} s so far)"}
        if self.error is not None:
            return {"available": False, "message": self.error}
        out = plan_timeline(self.result, rate)
        n = len(out["shots"])
        out.update(available=True, message=f"the plan: {len(out['keys'])} keys, {n} shot"
                   f"{'' if n == 1 else 's'}, {len(out['cuts'])} cut"
                   f"{'' if len(out['cuts']) == 1 else 's'}")
        return out

    def detections(self, at: Fraction, wait: float | None = WAIT_S) -> dict[str, Any]:
        """What the plan detected in the analysed frame nearest ``at`` in its shot.

        Parameters
        ----------
        at : Fraction
            Seconds from the first frame.
        wait : float or None
            Seconds to wait for a plan still running (None: until it ends).

        Returns
        -------
        dict
            As :func:`plan_detections`; while the plan is still running, also
            ``pending: True`` (ask again).
        """
        if not self.wait(wait):
            return {"available": False, "items": [], "pending": True,
                    "message": f"the plan is still running "
                               f"({time.monotonic() - self._started:.0f} s so far)"}
        if self.error is not None:
            return {"available": False, "items": [], "message": self.error}
        ev = self.result.evidence
        frame = nearest_frame(ev, float(at))
        if frame is None:
            return {"available": True, "items": [],
                    "message": f"the plan analysed no frame near {float(at):.3f} s"}
        items = check_detections(frame_items(frame, ev.width, ev.height))
        shot = next(s for s in ev.shots if s.number == frame.shot)
        return {"available": True, "items": items,
                "message": f"frame {frame.index} ({frame.time_s:.3f} s, shot {shot.number}): "
                           f"{len(frame.segments)} segments, {len(frame.objects)} objects; "
                           f"the plan's {_lam_text(shot.lam)}"}


def plan_timeline(result: Any, rate: Fraction | None) -> dict[str, Any]:
    """The plan's keys, shots and cuts, as the page's timeline draws them.

    Parameters
    ----------
    result : zbvideo.plan.PlanResult
        A finished plan.
    rate : Fraction, optional
        The clip's frame rate (a key given as a frame becomes a time).

    Returns
    -------
    dict
        ``keys``: the plan's :class:`~zbvideo.keyframes.Keyframes` as the page's keys
        (``{"time", "lambda", "directions": [[deg, λ], ...]}``), ``smoothing``;
        ``shots``: ``{"number", "start", "end", "starts_at", "label"}`` per shot (its
        first and last frames' times, seconds; ``starts_at`` is ``start``, ``cut`` or
        ``content``); ``cuts``: the times of the shots a cut starts.
    """
    from zbvideo.studio.session import keys_from_keyframes

    ev = result.evidence
    keys = keys_from_keyframes(result.keyframes, rate)
    shots = [{"number": s.number, "start": float(s.start_s), "end": float(s.end_s),
              "starts_at": s.starts_at, "label": f"shot {s.number} ({_lam_text(s.lam)})"}
             for s in ev.shots]
    return {"keys": [{"time": k.time, "lambda": k.lam,
                      "directions": [list(d) for d in k.directions]} for k in keys],
            "smoothing": float(result.keyframes.smoothing), "shots": shots,
            "cuts": [sh["start"] for sh in shots if sh["starts_at"] == "cut"]}


def plan_detections(src: Path, at: Fraction, correction: Any = None) -> dict[str, Any]:
    """Plan ``src`` (uncached) and answer its detections at ``at``, as the page draws them.

    Parameters
    ----------
    src : Path
        The input.
    at : Fraction
        Seconds from the first frame.
    correction : zbvideo.settings.Correction, optional
        Camera or lens of the input.

    Returns
    -------
    dict
        ``available`` (bool), ``message`` (str; what is shown, or why nothing is) and
        ``items``: a list of ``{"kind", "points", "label"}`` with ``kind`` one of
        ``segment``, ``polyline``, ``box`` (two corners), ``point`` and ``points``
        ``[[x, y], ...]`` in the input picture's pixels, origin at its top-left corner
        (see :func:`frame_items`). A plan that fails gives ``available: False`` and
        its one-line error as the message.
    """
    return PlanOverlay(src, correction).detections(at, wait=None)


def check_detections(items: Any) -> list[dict[str, Any]]:
    """Validate and normalise a list of detections (see :func:`plan_detections`).

    Raises
    ------
    ValueError
        When ``items`` is not a list of such objects.
    """
    if not isinstance(items, list | tuple) or len(items) > MAX_ITEMS:
        raise ValueError(f"the plan's detections must be a list of at most {MAX_ITEMS}")
    out = []
    for it in items:
        if not isinstance(it, dict) or it.get("kind") not in _KINDS:
            raise ValueError(f"a detection must be an object with kind in {_KINDS}")
        pts = it.get("points")
        if not isinstance(pts, list | tuple) or not 0 < len(pts) <= MAX_POINTS:
            raise ValueError("a detection needs a list of [x, y] points")
        norm = []
        for p in pts:
            x, y = (float(v) for v in p)
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError("a detection's point is not finite")
            norm.append([x, y])
        out.append({"kind": it["kind"], "points": norm, "label": str(it.get("label", ""))})
    return out
