"""Lens models: each maps a pixel to the direction of its ray and back.

A ray is given by its angle θ from the optical axis (radians, 0 ≤ θ < π) and
its direction ``(cos ψ, sin ψ)`` in the picture plane (x right, y *down*, as
the raster; the same convention as the intermediate plane of
:mod:`~zbvideo.geometry.camera`). Pixels follow OpenCV's conventions: centres
at integer coordinates, ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` applied
to *normalised distorted* coordinates ``(xd, yd)``.

Models (``rd`` is the normalised distorted radius ``hypot(xd, yd)``), one
class each in :mod:`zbvideo.geometry.lens.models`, registered by name:

- ``pinhole``: ``tan θ`` (no coefficients);
- ``radtan``: OpenCV's standard model applied to ``x = tan θ (cos ψ, sin ψ)``:
  rational radial factor ``(1+k1r²+k2r⁴+k3r⁶)/(1+k4r²+k5r⁴+k6r⁶)`` plus
  tangential ``p1, p2``; coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6]]``;
- ``fisheye``: Kannala–Brandt, as ``cv2.fisheye``:
  ``θ (1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)``; coefficients ``k1 k2 k3 k4``;
- ``equidistant`` ``θ``, ``equisolid`` ``2 sin(θ/2)``, ``orthographic``
  ``sin θ``, ``stereographic`` ``2 tan(θ/2)`` (ideal fisheyes, no coefficients).
- ``ds``: Double Sphere, ``sin θ / (α d₂ + (1-α)(ξ + cos θ))``; coefficients ``xi alpha``;
- ``eucm``: Enhanced Unified, ``sin θ / (α √(β sin²θ + cos²θ) + (1-α) cos θ)``;
  coefficients ``alpha beta``;
- ``ocam``: Scaramuzza/OCamCalib, ``θ(r) = atan2(r, -pol(r))`` plus an affine term;
  coefficients ``c d e a0 … aN`` (``fx = fy = -a0``);
- ``radial_poly``: ``k1 θ + k2 θ² + … + kN θᴺ``; coefficients ``k1 … kN``.

``ds`` and ``eucm`` have regions of validity from their papers (reaching past 90°);
the others end at the first fold of their fitted function (see below).

Region of validity. A fitted polynomial describes the lens only where it is
increasing: past the first angle where ``d rd/dθ ≤ 0`` it *folds back* (two
rays would land on one pixel). Each model finds that angle once
(:attr:`Lens.theta_limit`, dense sampling of the derivative, then Brent's
method on it: :func:`~zbvideo.geometry.lens.base.fold_limit`) and never
extrapolates past it: :meth:`Lens.project` returns NaN for rays beyond it and
:meth:`Lens.unproject` returns NaN for pixels beyond its image radius. A
picture whose corner lies beyond the fold cannot be corrected with that
calibration: :meth:`Lens.check_frame` raises :class:`GeometryError` (we refuse
rather than silently mark part of the frame invalid, because Θ, the boundary
angle of Equation 1, is the corner's ray).

Inverses. Radial models invert ``rd(θ) = rd`` by a bracketed (safeguarded)
Newton iteration on ``[0, θ_limit]``, where the function is increasing: a
Newton step that leaves the current bracket is replaced by bisection, so it
always converges; it stops when the step is below 1e-15 rad. Over the
frames of the GoPro profiles it takes ≤ 6 steps; next to a fold (slope → 0)
up to ~15; the cap of 60 covers pure bisection (53 halvings). The
ideal fisheyes have closed forms. ``radtan`` with tangential terms is inverted
by 2-D Newton on the distortion with its analytic Jacobian, started at the
radial-only inverse; pixels where it does not converge to 1e-12 are NaN.

Calibrations are made at one resolution (:attr:`Lens.width` × :attr:`Lens.height`);
:meth:`Lens.at_size` carries them to the footage's size, including an aspect
crop (a 16:9 mode recorded on a 4:3 sensor) and a digital crop factor.

Adding a model: one :class:`LensModel` subclass decorated with :func:`register`,
in a new module of :mod:`zbvideo.geometry.lens.models` (see
:mod:`zbvideo.geometry.lens.base` for what a model provides).

This package is pure numpy/scipy geometry (no media I/O).
"""

from __future__ import annotations

from zbvideo.geometry.lens import models
from zbvideo.geometry.lens.base import (
    LensModel,
    file_model,
    file_model_names,
    model_class,
    model_names,
    register,
    unregister,
)
from zbvideo.geometry.lens.lens import Calibration, Lens

__all__ = [
    "Calibration",
    "Lens",
    "LensModel",
    "file_model",
    "file_model_names",
    "model_class",
    "model_names",
    "models",
    "register",
    "unregister",
]
