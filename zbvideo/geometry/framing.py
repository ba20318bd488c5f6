"""The zoom searches of the framings (how the corrected picture fills the output).

:class:`~zbvideo.geometry.transform.ViewTransform` picks the framing; the searches
live here as functions of the camera and of the transformation's forward map
``(x, y) -> ρ⃗`` (plane point in focal units, y down, to the picture vector with
``ρ(R) = 1`` at the corner), so that they can be read and tested on their own.
The zoom ``z`` scales the picture vector onto the canvas: a canvas pixel ``(p, q)``
shows ``ρ⃗ = (z/R) · ((p-cx)/fx, (q-cy)/fy)``.

* ``hfov``: the images of the two horizontal edge points through the principal
  point land on the canvas's left and right edges (:func:`hfov_zoom`).
* ``fit``: every sample of the input's boundary stays inside the canvas
  (:func:`fit_zoom`, and for many constant λ at once :func:`fit_zoom_at`).
* ``fill``: the largest zoom at which every rim pixel of the output shows the
  input, by bisection on a predicate (:func:`fill_zoom`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import GeometryError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import rho_of_r

__all__ = [
    "FIT_LAM_HI",
    "FIT_SAMPLES",
    "ForwardPlane",
    "fill_zoom",
    "fit_boundary",
    "fit_candidates",
    "fit_zoom",
    "fit_zoom_at",
    "hfov_zoom",
]

F64 = NDArray[np.float64]

#: ``(x, y[, r]) -> (ρx, ρy)``: a transformation's forward map on plane points (focal units,
#: y down), ``r = np.hypot(x, y)`` optional; float64 arrays of one shape.
ForwardPlane = Callable[..., tuple[F64, F64]]

#: Input boundary samples per side used to find the ``fit`` zoom.
FIT_SAMPLES = 4097

#: Largest λ for which :func:`fit_zoom_at` searches only the samples that can be extreme
#: (:func:`fit_candidates`); above it, every sample.
FIT_LAM_HI = 1.0 - 2.0**-10


@functools.lru_cache(maxsize=16)
def fit_boundary(cam: Camera) -> tuple[F64, F64, F64]:
    """The input's boundary samples of fit framing and their plane radii (made once per camera:
    a λ keyframe schedule makes a fit transformation at ~100 λ).

    Returns
    -------
    x, y, r : numpy.ndarray of float64, shape (4 · FIT_SAMPLES,)
        Points along the four picture edges (pixel edges, focal units, clockwise from the
        top-left corner) and ``np.hypot(x, y)``; read-only.
    """
    (left, top), (right, _), (_, bottom), _ = cam.corners_xy()
    s = np.linspace(0.0, 1.0, FIT_SAMPLES)
    bx = np.concatenate([left + (right - left) * s, np.full_like(s, right),
                         right - (right - left) * s, np.full_like(s, left)])
    by = np.concatenate([np.full_like(s, top), top + (bottom - top) * s,
                         np.full_like(s, bottom), bottom - (bottom - top) * s])
    br = np.hypot(bx, by)
    for a in (bx, by, br):
        a.setflags(write=False)
    return bx, by, br


@functools.lru_cache(maxsize=16)
def fit_candidates(cam: Camera) -> tuple[NDArray[np.intp], ...]:
    """The boundary samples of fit framing that can give its zoom at some λ in
    ``[0, FIT_LAM_HI]``.

    Returns
    -------
    tuple of numpy.ndarray of intp
        Indices into :func:`fit_boundary`'s samples, for the four extremes the zoom takes:
        largest image x (samples with x > 0), smallest x (x < 0), largest y, smallest y.

    Notes
    -----
    A sample's image ``x ρ(r; λ)/r`` is linear in λ (Equation 1 is), so a sample whose
    image lies below another's at λ = 0 and at ``FIT_LAM_HI``, by more than any rounding
    (1e-9 relative), lies below it at every λ between and is never the extreme: it is left
    out (tested against the extremes at nine λ). The extremes over the rest are the same
    floats as over all samples. (At λ = 1 the images of a whole edge coincide up to
    rounding: λ closer to 1 takes every sample.)
    """
    bx, by, br = fit_boundary(cam)
    R = cam.corner_radius()
    ends = []
    for lam in (0.0, FIT_LAM_HI):
        rho = rho_of_r(br, lam, R)
        with np.errstate(invalid="ignore", divide="ignore"):
            sc = np.where(br > 0, rho / br, 0.0)
        ends.append((bx * sc, by * sc))
    out = []
    for axis, side, sign in ((0, bx > 0, 1.0), (0, bx < 0, -1.0), (1, by > 0, 1.0),
                             (1, by < 0, -1.0)):
        idx = np.flatnonzero(side)
        f0, f1 = sign * ends[0][axis][idx], sign * ends[1][axis][idx]
        margin = 1e-9 * max(float(np.abs(f0).max()), float(np.abs(f1).max()))
        keep = np.ones(idx.size, dtype=bool)
        for s in np.linspace(0.0, 1.0, 9):
            j = int(np.argmax((1.0 - s) * f0 + s * f1))
            keep &= ~((f0 < f0[j] - margin) & (f1 < f1[j] - margin))
        out.append(idx[keep])
    return tuple(out)


def hfov_zoom(cam: Camera, forward_plane: ForwardPlane) -> float:
    """Zoom of ``hfov`` framing: the edge points through the principal point on the canvas edges.

    Parameters
    ----------
    cam : Camera
        The input's intrinsics.
    forward_plane : callable
        The transformation's forward map (:data:`ForwardPlane`).

    Returns
    -------
    float
        The zoom (> 0), before any extra magnification.
    """
    (left, _), (right, _), _, _ = cam.corners_xy()
    ex, ey = np.array([right, left]), np.zeros(2)
    px, _ = forward_plane(ex, ey)
    R = cam.corner_radius()
    # ρ⃗ = zoom·c/R must put each edge image on the canvas edge c = edge.
    return float(max(R * px[0] / right, R * px[1] / left))


def fit_zoom(cam: Camera, forward_plane: ForwardPlane) -> float:
    """Zoom of ``fit`` framing: every boundary sample's image stays inside the canvas.

    Parameters
    ----------
    cam : Camera
        The input's intrinsics.
    forward_plane : callable
        The transformation's forward map (:data:`ForwardPlane`), called with the
        samples of :func:`fit_boundary` and their radii.

    Returns
    -------
    float
        The zoom (> 0), before any extra magnification.

    Raises
    ------
    GeometryError
        If no boundary sample lies on one side of the principal point (it is on or
        beyond that edge of the picture).
    """
    (left, top), (right, _), (_, bottom), _ = cam.corners_xy()
    R = cam.corner_radius()
    bx, by, br = fit_boundary(cam)
    px, py = forward_plane(bx, by, br)
    sides = (px > 0, px < 0, py > 0, py < 0)
    if not all(side.any() for side in sides):  # the principal point on or beyond an edge
        raise GeometryError("fit framing needs the principal point inside the picture (it "
                            "is on or beyond an edge): move it (--principal) or use another "
                            "framing (corners, hfov)")
    need = [R * px[sides[0]].max() / right, R * px[sides[1]].min() / left,
            R * py[sides[2]].max() / bottom, R * py[sides[3]].min() / top]
    return float(max(need))


def fit_zoom_at(cam: Camera, lams: F64) -> F64:
    """Zoom of ``fit`` framing of Equation 1 (no lens, no profile) at many constant λ at once.

    The arithmetic of :func:`fit_zoom` with Equation 1's forward map, elementwise, on the
    samples that can be extreme (:func:`fit_candidates`: the same floats), so each value is
    bit for bit the zoom of that λ's own transformation.

    Parameters
    ----------
    cam : Camera
        The input's intrinsics.
    lams : numpy.ndarray of float64, shape (n,)
        Constant λ values, each valid for the camera.

    Returns
    -------
    numpy.ndarray of float64, shape (n,)
        The zooms, before any extra magnification.
    """
    (left, top), (right, _), (_, bottom), _ = cam.corners_xy()
    bx, by, br = fit_boundary(cam)
    R = cam.corner_radius()
    # px > 0 exactly where x > 0.
    sides = (bx > 0, bx < 0, by > 0, by < 0)
    out = np.empty(lams.shape)
    near_one = lams > FIT_LAM_HI
    for part, sets in ((~near_one, fit_candidates(cam)),
                       (near_one, tuple(np.flatnonzero(m) for m in sides))):
        if not part.any():
            continue
        lam = lams[part, None]
        need = []
        for idx, b, edge, largest in zip(sets, (bx, bx, by, by), (right, left, bottom, top),
                                          (True, False, True, False), strict=True):
            r = br[idx]
            rho = rho_of_r(r, lam, R)
            with np.errstate(invalid="ignore", divide="ignore"):
                p = b[idx] * np.where(r > 0, rho / r, 0.0)
            need.append(R * (p.max(axis=1) if largest else p.min(axis=1)) / edge)
        out[part] = np.max(need, axis=0)
    return out


def fill_zoom(shown: Callable[[float], bool]) -> float:
    """Largest zoom ``z`` with ``shown(z)``: the zoom of ``fill`` framing.

    ``shown(z)`` says whether every rim pixel of the output (at pixel edges) shows
    the input at zoom ``z``. Each rim pixel's source moves outwards along its ray as
    the zoom grows and the input rectangle is star-shaped about the principal
    point, so the predicate holds on an interval ``(0, z*]``: found by bisection
    (to 1e-10 relative). Interior pixels lie on the same rays closer in and are
    then shown too.

    Raises
    ------
    GeometryError
        If no zoom down to 1e-6 shows the input on every rim pixel.
    """
    hi = 1.0
    while shown(hi) and hi < 1e3:
        hi *= 2.0
    lo = hi / 2.0
    while not shown(lo):
        lo /= 2.0
        if lo < 1e-6:
            raise GeometryError("no zoom shows the input on every output pixel (fill)")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if shown(mid):
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-10 * hi:
            break
    return lo
