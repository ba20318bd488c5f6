"""What the plan found in the pictures: plain, JSON-serialisable records.

Positions are given twice: in *source pixels* (the input picture at its full
size, pixel centres at integers, for drawing over the picture) and on the
*plane* (the rectilinear picture plane in focal-length units, ``x`` right,
``y`` down, as :class:`~zbvideo.geometry.transform.ViewTransform` uses), where
the geometry scores them. Directions φ are degrees, 0° right, 90° up on screen.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["Evidence", "FrameEvidence", "SceneObject", "Segment", "Shot"]


@dataclass(frozen=True)
class Segment:
    """A long straight segment of the rectilinear picture.

    Attributes
    ----------
    points : list of [float, float]
        Points along it in source pixels (two for a perspective input; with a
        lens, several, since the segment is curved in the lens's picture).
    plane : list of [float, float]
        Its two end points on the rectilinear plane (focal units).
    length_px : float
        Length in source pixels along the rectilinear picture.
    phi_deg : list of float
        Directions of its end points, degrees.
    """

    points: list[list[float]]
    plane: list[list[float]]
    length_px: float
    phi_deg: list[float]


@dataclass(frozen=True)
class SceneObject:
    """A compact object that should keep its shape.

    Attributes
    ----------
    kind : {"face", "person", "blob"}
        Which detector found it.
    centre : [float, float]
        Centre in source pixels.
    radius : float
        Radius in source pixels (half the larger side of its box).
    plane : [float, float]
        Centre on the rectilinear plane (focal units).
    phi_deg : float
        Direction of its centre, degrees.
    score : float
        The detector's confidence in [0, 1] (1 when not known); it weighs the object in
        the choice of λ.
    """

    kind: str
    centre: list[float]
    radius: float
    plane: list[float]
    phi_deg: float
    score: float = 1.0


@dataclass(frozen=True)
class FrameEvidence:
    """The detections of one sampled frame.

    Attributes
    ----------
    index : int
        Frame index in decode order (0 for a still).
    time_s : float
        Seconds from the first frame.
    shot : int
        1-based shot number.
    segments : list of Segment
    objects : list of SceneObject
    curved_edges : int
        Long smooth edges of the perspective picture that are arcs bent one way about its
        centre (what a missing or wrong lens leaves; see :mod:`zbvideo.plan.lenshint`).
    straight_edges : int
        Long straight segments found in the same picture.
    """

    index: int
    time_s: float
    shot: int
    segments: list[Segment] = field(default_factory=list)
    objects: list[SceneObject] = field(default_factory=list)
    curved_edges: int = 0
    straight_edges: int = 0


@dataclass(frozen=True)
class Shot:
    """One shot (frames between two cuts), or a part of one where its content changes,
    and the λ chosen for it.

    Attributes
    ----------
    number : int
        1-based, counting shots and their parts.
    first_frame, last_frame : int
        Frame indices (inclusive).
    start_s, end_s : float
        Times of its first and last frames, seconds.
    lam : dict of str to float
        λ by direction (``{"0": 0.0, "90": 1.0}``), or ``{"all": λ}`` for a constant.
    reason : str
        What the evidence was (the comment written beside its key).
    cost : float
        The plan's weighted error of the chosen λ (0: nothing to correct).
    starts_at : {"start", "cut", "content"}
        What begins it: the clip's start, a cut, or a change of content within a shot
        (then λ ramps from the previous part's field, at most 0.5 per second).
    """

    number: int
    first_frame: int
    last_frame: int
    start_s: float
    end_s: float
    lam: dict[str, float]
    reason: str
    cost: float
    starts_at: str = "start"


@dataclass
class Evidence:
    """Everything one plan saw and decided; :meth:`to_json` gives a plain dict.

    Attributes
    ----------
    source : str
        The input file (or ``"<array>"``).
    width, height : int
        Source picture size, pixels.
    analysis_size : [int, int]
        Size the frames were analysed at.
    frame_count : int
        Frames decoded (1 for a still).
    frames : list of FrameEvidence
        One per sampled frame.
    shots : list of Shot
    cuts : list of int
        Frame indices that start a new shot.
    mu : float
        The trade-off used (0 keeps shapes, 1 keeps lines).
    default_lambda : float
        λ of directions without evidence.
    warnings : list of str
        What the plan could not trust (e.g. a missing lens), one line each.
    """

    source: str
    width: int
    height: int
    analysis_size: list[int]
    frame_count: int
    frames: list[FrameEvidence] = field(default_factory=list)
    shots: list[Shot] = field(default_factory=list)
    cuts: list[int] = field(default_factory=list)
    mu: float = 0.5
    default_lambda: float = 0.0
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict of plain lists, numbers and strings.

        Keys: ``source``, ``width``, ``height``, ``analysis_size``, ``frame_count``,
        ``mu``, ``default_lambda``, ``cuts`` (frame indices), ``shots`` (each as
        :class:`Shot`'s fields) and ``frames``: per sampled frame ``index``,
        ``time_s``, ``shot``, ``segments`` (``points`` in source pixels,
        ``plane``, ``length_px``, ``phi_deg``) and ``objects`` (``kind``,
        ``centre`` and ``radius`` in source pixels, ``plane``, ``phi_deg``).
        Non-finite numbers never occur.
        """
        out = asdict(self)
        _check_finite(out)
        return out


def _check_finite(obj: Any) -> None:
    if isinstance(obj, float):
        assert math.isfinite(obj), "evidence holds a non-finite number"
    elif isinstance(obj, dict):
        for v in obj.values():
            _check_finite(v)
    elif isinstance(obj, list | tuple):
        for v in obj:
            _check_finite(v)
