"""The smoothness bound on a correction's map, measured on a reduced grid.

:func:`field_check` (and :class:`Bound`, which measures the reference once for many
fields) gives the roughness of a transformation's map
(:func:`zbvideo.geometry.smoothness.map_roughness`) over that of the same transformation
with the reference field ``0:0,180:1``, and whether the map folds; a field is within the
bound when the ratio is at most 1. Both maps are built at a reduced output size (second
differences scale as 1 / size², so the ratio hardly depends on it; measured on 120°–140°
pictures: at 320 px it is 0.95–1.03 of the full-size ratio, at 240 px 0.94–1.06; the
planner keeps it at most :data:`zbvideo.plan.score.BOUND` = 0.95 at 320 px, and the tests
check the full-size maps).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.smoothness import REFERENCE_FIELD, has_fold, map_roughness
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.static import build_grid

__all__ = ["CHECK_WIDTH", "Bound", "bound_warning", "field_check"]

#: Output width the bound is measured at (pixels).
CHECK_WIDTH = 320


def _reduced(tf: ViewTransform, field: LambdaField, width: int) -> ViewTransform:
    w = min(width, tf.width)
    h = max(3, round(tf.height * w / tf.width))
    return dataclasses.replace(tf, lam=field, out_size=(max(3, w), h))


def _roughness(tf: ViewTransform) -> tuple[float, bool]:
    g = build_grid(tf)
    return map_roughness(g.map_x, g.map_y, g.valid), has_fold(g.map_x, g.map_y, g.valid)


class Bound:
    """The smoothness bound of one correction, its reference measured once.

    Parameters
    ----------
    tf : ViewTransform
        Camera, lens, framing and output shape of the correction (its λ is not used).
    width : int
        Output width the maps are built at (pixels).
    """

    def __init__(self, tf: ViewTransform, width: int = CHECK_WIDTH) -> None:
        self.tf = tf
        self.width = width
        self.reference, _ = _roughness(_reduced(tf, REFERENCE_FIELD, width))
        self._seen: dict[tuple[tuple[float, ...], tuple[float, ...]], tuple[float, bool]] = {}

    def check(self, field: LambdaField) -> tuple[float, bool]:
        """``(ratio, fold)`` of ``field``: its map's roughness over the reference's, and
        whether it folds (remembered: a field asked again costs nothing)."""
        key = (tuple(field.angles_deg), tuple(field.values))
        if key not in self._seen:
            self._seen[key] = self._check(field)
        return self._seen[key]

    def _check(self, field: LambdaField) -> tuple[float, bool]:
        rough, fold = _roughness(_reduced(self.tf, field, self.width))
        ref = self.reference
        if not ref > 0.0 or not math.isfinite(ref):
            return (0.0 if rough <= 1e-12 else math.inf), fold
        return rough / ref, fold

    def __call__(self, field: LambdaField) -> float:
        """The ratio alone, ``inf`` for a map that folds."""
        ratio, fold = self.check(field)
        return math.inf if fold else ratio


def field_check(tf: ViewTransform, field: LambdaField | None = None,
                width: int = CHECK_WIDTH) -> tuple[float, bool]:
    """The roughness of ``tf``'s map with ``field`` over that with the reference field,
    and whether the field's map folds.

    Parameters
    ----------
    tf : ViewTransform
        Camera, lens, framing and output shape of the correction.
    field : LambdaField, optional
        The field to measure (default ``tf.lam``).
    width : int
        Output width the maps are built at (pixels).

    Returns
    -------
    ratio : float
        ≥ 0; at most 1 within the bound (0 when the reference map is affine too).
    fold : bool
        True when the map's Jacobian changes sign somewhere it shows the picture.
    """
    return Bound(tf, width).check(tf.lam if field is None else field)


def bound_warning(tf: ViewTransform, fields: Iterable[LambdaField], what: str,
                  width: int = 640) -> str | None:
    """A one-line warning when a user's λ(φ) exceeds the smoothness bound, else None.

    Parameters
    ----------
    tf : ViewTransform
        The correction (camera, lens, framing, output shape).
    fields : iterable of LambdaField
        The fields the job uses (``--lambda-at``, or each keyframe's); constant ones are
        within the bound and not measured.
    what : str
        What gave them, for the message (``"--lambda-at"``, ``"keys.toml"``).
    width : int
        Output width the maps are measured at (pixels; at most the output's).
    """
    varying = [f for f in fields if not f.is_constant]
    if not varying:
        return None
    bound = Bound(tf, min(width, tf.width))
    checks = [bound.check(f) for f in varying]  # a key repeated is measured once
    worst = max(ratio for ratio, _ in checks)
    if any(fold for _, fold in checks):
        return (f"{what}: λ(φ) changes so fast between directions that the map folds "
                "(two parts of the output show the same place): space the keys wider or make "
                "their values closer")
    if worst <= 1.0:
        return None
    return (f"{what}: λ(φ) kinks the map {worst:.1f}× as much as the smooth two-key field "
            "0:0,180:1 (99.9th-percentile second difference); lines crossing the directions "
            "where λ changes fast may tear: space the keys wider or make their values closer")
