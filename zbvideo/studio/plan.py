"""The plan's detections for the studio's overlay, when :mod:`zbvideo.plan` exists.

The plan (λ chosen from what the scene holds) is built separately; this module
is the one place the studio asks it for the things it detected. It calls
``zbvideo.plan.studio_detections(input, time)`` when the plan module offers it,
and otherwise answers with ``available: False`` and a message the page shows.
"""

from __future__ import annotations

import importlib
import math
from fractions import Fraction
from pathlib import Path
from typing import Any

__all__ = ["check_detections", "plan_detections"]

#: Most detections drawn, and points per detection.
MAX_ITEMS = 2000
MAX_POINTS = 4096

_KINDS = ("segment", "polyline", "box", "point")


def plan_detections(src: Path, at: Fraction) -> dict[str, Any]:
    """What the plan detected in the frame at ``at``, as the page draws it.

    Parameters
    ----------
    src : Path
        The studio's input.
    at : Fraction
        Seconds from the stream's start.

    Returns
    -------
    dict
        ``available`` (bool), ``message`` (str; why nothing is shown) and ``items``:
        a list of ``{"kind", "points", "label"}`` with ``kind`` one of
        ``segment``, ``polyline``, ``box`` (two corners), ``point`` and ``points``
        ``[[x, y], ...]`` in the input picture's pixels (origin top left).
    """
    try:
        plan = importlib.import_module("zbvideo.plan")
    except ImportError:
        return {"available": False, "items": [],
                "message": "plan not available: this zbvideo has no zbvideo.plan module"}
    fn = getattr(plan, "studio_detections", None)
    if fn is None:
        return {"available": False, "items": [],
                "message": "plan not available: zbvideo.plan offers no studio_detections()"}
    items = check_detections(fn(src, at))
    return {"available": True, "items": items,
            "message": f"{len(items)} detections at {float(at):.3f} s"}


def check_detections(items: Any) -> list[dict[str, Any]]:
    """Validate and normalise a list of detections (see :func:`plan_detections`).

    Raises
    ------
    ValueError
        When ``items`` is not a list of such objects (a plan module's bug).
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
