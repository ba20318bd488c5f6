"""How much a remap kinks: the smoothness bound that every planned λ(φ) field obeys.

A λ that varies with the direction φ (paper §5.4) bends the map between directions; varied
too fast it tears the picture (a tree trunk kinked along a seam). The bound is stated as a
property of the map itself, not of λ: the **roughness** of a map is the 99.9th percentile,
over the output samples that show the picture, of its largest second difference

    max(|Δ²ₓₓ|, |Δ²ᵧᵧ|, |Δ²ₓᵧ|)  of  map_x and map_y   (source px per output px²),

and a field is *within the bound* when its map's roughness is at most that of the smooth
two-key field :data:`REFERENCE_FIELD` (``0:0,180:1``: λ from 0 to 1 and back over a whole
turn) on the same camera, lens, framing and output size. A constant λ is always within it
(measured: a constant λ's roughness is 0–0.5 of the reference's on 120–150° pictures).

The second difference scales as 1 / size², so the ratio of two roughnesses at one size is
(very nearly) the same at every size: the planner measures it on a reduced grid
(:func:`zbvideo.maps.smoothness.field_check`).

A map **folds** where its Jacobian's determinant changes sign: two output samples then
show the same source point from opposite sides (:func:`has_fold`).

Pure numpy (no PyAV, no OpenCV).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.projection import LambdaField

__all__ = ["PERCENTILE", "REFERENCE_FIELD", "has_fold", "map_roughness"]

#: The smooth two-key field whose map's roughness bounds every plan's.
REFERENCE_FIELD = LambdaField((0.0, 180.0), (0.0, 1.0))
#: Percentile of the second differences that measures a map's roughness.
PERCENTILE = 99.9


def _interior(valid: NDArray[np.bool_] | None, shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Samples whose 3 × 3 neighbourhood is valid (shape (H-2, W-2))."""
    h, w = shape
    if valid is None:
        return np.ones((h - 2, w - 2), dtype=bool)
    v = np.asarray(valid, dtype=bool)
    out = np.ones((h - 2, w - 2), dtype=bool)
    for dy in range(3):
        for dx in range(3):
            out &= v[dy:dy + h - 2, dx:dx + w - 2]
    return out


def map_roughness(map_x: NDArray, map_y: NDArray, valid: NDArray[np.bool_] | None = None,
                  percentile: float = PERCENTILE) -> float:
    """The roughness of a remap: a high percentile of its largest second difference.

    Parameters
    ----------
    map_x, map_y : numpy.ndarray, shape (H, W)
        Source column and row of each output sample (pixels).
    valid : numpy.ndarray of bool, shape (H, W), optional
        False where the sample shows nothing (left out, with its neighbours).
    percentile : float
        Which percentile, in [0, 100].

    Returns
    -------
    float
        Source pixels per output pixel²; 0 for an affine map (and for a map too small or
        too empty to have an interior).
    """
    mx = np.asarray(map_x, np.float64)
    my = np.asarray(map_y, np.float64)
    if mx.ndim != 2 or mx.shape != my.shape:
        raise ValueError(f"map_x {mx.shape} and map_y {my.shape} must be one 2-D shape")
    if min(mx.shape) < 3:
        return 0.0
    inner = _interior(valid, mx.shape)
    if not inner.any():
        return 0.0
    worst = np.zeros(inner.shape)
    for m in (mx, my):
        c = m[1:-1, 1:-1]
        dxx = m[1:-1, 2:] - 2.0 * c + m[1:-1, :-2]
        dyy = m[2:, 1:-1] - 2.0 * c + m[:-2, 1:-1]
        dxy = (m[2:, 2:] - m[2:, :-2] - m[:-2, 2:] + m[:-2, :-2]) / 4.0
        worst = np.maximum(worst, np.maximum(np.abs(dxx), np.maximum(np.abs(dyy), np.abs(dxy))))
    return float(np.percentile(worst[inner], percentile))


def has_fold(map_x: NDArray, map_y: NDArray, valid: NDArray[np.bool_] | None = None) -> bool:
    """True when the map's Jacobian determinant is not of one sign over the valid samples.

    Parameters
    ----------
    map_x, map_y : numpy.ndarray, shape (H, W)
        Source column and row of each output sample (pixels).
    valid : numpy.ndarray of bool, shape (H, W), optional
        False where the sample shows nothing.

    Returns
    -------
    bool
        Central differences; a determinant of exactly 0 counts as a fold.
    """
    mx = np.asarray(map_x, np.float64)
    my = np.asarray(map_y, np.float64)
    if min(mx.shape) < 3:
        return False
    inner = _interior(valid, mx.shape)
    if not inner.any():
        return False
    ux = (mx[1:-1, 2:] - mx[1:-1, :-2]) / 2.0
    uy = (mx[2:, 1:-1] - mx[:-2, 1:-1]) / 2.0
    vx = (my[1:-1, 2:] - my[1:-1, :-2]) / 2.0
    vy = (my[2:, 1:-1] - my[:-2, 1:-1]) / 2.0
    det = (ux * vy - uy * vx)[inner]
    return not (bool(np.all(det > 0)) or bool(np.all(det < 0)))
