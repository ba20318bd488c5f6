"""lensfun's lens description: a projection type and a radial distortion polynomial.

lensfun (the photo-lens database used by darktable, RawTherapee, Hugin) describes
a lens by its projection type and one radial polynomial fitted in *lensfun's
normalised coordinates*, where the unit is half the shorter side of the
calibration camera's sensor. With ``F`` the lens's focal length in those units,
a ray at angle θ lands at the undistorted radius ``ru = F · g(θ)``, then at the
distorted radius ``rd = D(ru)``:

- projections ``g``: ``rectilinear`` ``tan θ``, ``fisheye`` (equidistant) ``θ``,
  ``orthographic`` ``sin θ``, ``stereographic`` ``2 tan(θ/2)``, ``equisolid``
  ``2 sin(θ/2)``, ``thoby`` ``1.47 sin(0.713 θ)``;
- distortions ``D``: ``none`` ``ru``; ``poly3`` ``ru (1 - k1 + k1 ru²)``; ``poly5``
  ``ru (1 + k1 ru² + k2 ru⁴)``; ``ptlens`` ``ru (a ru³ + b ru² + c ru + 1 - a - b - c)``.

:class:`LensfunModel` is that radial profile in focal units, ``rd / (F · s)``
as a function of θ with ``s = D'(0) g'(0)`` (slope 1 on the axis, as every model), so
a :class:`~zbvideo.geometry.lens.Lens` with ``fx = fy = F · s`` units applies it
like any other model. :class:`LensfunLens` holds the numbers a database entry
gives (projection, distortion terms at the focal length, crop factors, aspect
ratio, centre offset, focal length in mm) and places the model on a picture
exactly as lensfun's ``lfModifier`` (0.3) does:
its unit is half the shorter distance between outer pixel centres, its centre the
picture's centre plus the lens's offset, with the crop-factor correction between
the calibration sensor and the picture's.

Pure numpy geometry; the database lookup itself lives in :mod:`zbvideo.lensdb`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.errors import GeometryError
from zbvideo.geometry.lens.base import (
    F64,
    MAX_ITER,
    R_CAP,
    LensModel,
    fold_limit,
    register,
)
from zbvideo.geometry.lens.lens import Calibration, Lens

__all__ = ["DISTORTIONS", "PROJECTIONS", "THOBY_K1", "THOBY_K2", "LensfunCalibration",
           "LensfunLens", "LensfunModel"]

#: lensfun's projection types, by the code :class:`LensfunModel` takes as its first parameter.
PROJECTIONS: tuple[str, ...] = ("rectilinear", "fisheye", "orthographic", "stereographic",
                                "equisolid", "thoby")
#: lensfun's distortion models (its ``lfDistortionModel`` order), by code.
DISTORTIONS: tuple[str, ...] = ("none", "poly3", "poly5", "ptlens")
#: The constants of lensfun's Thoby fisheye, ``r = K1 · F · sin(K2 · θ)``.
THOBY_K1 = 1.47
THOBY_K2 = 0.713

#: The largest ray angle of each projection (radians): where ``g`` stops increasing, and
#: 171° for the fisheyes (342° across, past any lens lensfun describes; nearer 180° the
#: stereographic radius and a fifth-order polynomial of it leave float64's useful range).
_FISHEYE_CAP = 0.95 * math.pi
_PROJ_CAP = (math.atan(R_CAP), _FISHEYE_CAP, math.pi / 2, _FISHEYE_CAP, _FISHEYE_CAP,
             math.pi / 2 / THOBY_K2)
#: lensfun's 35 mm half-diagonal (mm), the reference of its crop factors.
_HALF_DIAG_35 = math.hypot(36.0, 24.0) / 2.0


def _g(code: int, th: F64) -> tuple[F64, F64]:
    """The projection ``g(θ)`` of a lensfun type code and ``dg/dθ``."""
    if code == 0:
        t = np.tan(th)
        return t, 1.0 + t * t
    if code == 1:
        return th.copy(), np.ones_like(th)
    if code == 2:
        return np.sin(th), np.cos(th)
    if code == 3:
        return 2.0 * np.tan(th / 2.0), 1.0 / np.cos(th / 2.0) ** 2
    if code == 4:
        return 2.0 * np.sin(th / 2.0), np.cos(th / 2.0)
    return THOBY_K1 * np.sin(THOBY_K2 * th), THOBY_K1 * THOBY_K2 * np.cos(THOBY_K2 * th)


def _g_inverse(code: int, x: F64) -> F64:
    """θ of ``g(θ) = x`` for a lensfun type code (``x ≥ 0`` within the type's range)."""
    if code == 0:
        return np.arctan(x)
    if code == 1:
        return x.copy()
    if code == 2:
        return np.arcsin(np.minimum(x, 1.0))
    if code == 3:
        return 2.0 * np.arctan(x / 2.0)
    if code == 4:
        return 2.0 * np.arcsin(np.minimum(x / 2.0, 1.0))
    return np.arcsin(np.minimum(x / THOBY_K1, 1.0)) / THOBY_K2


@register
class LensfunModel(LensModel):
    """A lensfun lens: projection ``g`` and radial polynomial ``D`` in lensfun's units.

    ``rd(θ) = D(F · g(θ)) / (F · s)`` in focal lengths with ``s = D'(0) g'(0)``
    (:attr:`axis_slope`): like every model, slope 1 on the axis, so the lens's focal
    length in pixels is ``F · s`` lensfun units.

    Parameters (in :attr:`param_names` order): ``projection`` (a code: index into
    :data:`PROJECTIONS`), ``focal`` (``F``, the focal length in lensfun's
    normalised units, > 0), ``distortion`` (a code: index into
    :data:`DISTORTIONS`) and its three terms ``t1 t2 t3`` (``poly3``: k1, 0, 0;
    ``poly5``: k1, k2, 0; ``ptlens``: a, b, c; unused terms 0).

    Valid up to the first fold of ``D ∘ g`` (or the projection's own limit).
    """

    name = "lensfun"
    in_files = False
    param_names = ("projection", "focal", "distortion", "t1", "t2", "t3")
    param_counts = (6,)

    def __init__(self, params: ArrayLike = (), where: str = "lens") -> None:
        vals = tuple(float(v) for v in np.asarray(params, dtype=np.float64).ravel())
        if len(vals) == 6:
            proj, focal, dist = vals[0], vals[1], vals[2]
            if proj not in range(len(PROJECTIONS)):
                raise GeometryError(f"{where}: lensfun projection code {proj!r} is not one of "
                                    f"0..{len(PROJECTIONS) - 1} ({', '.join(PROJECTIONS)})")
            if dist not in range(len(DISTORTIONS)):
                raise GeometryError(f"{where}: lensfun distortion code {dist!r} is not one of "
                                    f"0..{len(DISTORTIONS) - 1} ({', '.join(DISTORTIONS)})")
            if not (math.isfinite(focal) and focal > 0.0):
                raise GeometryError(f"{where}: lensfun focal length {focal!r} (normalised "
                                    "units) must be a positive number")
            self.params = vals
            if not self.axis_slope > 0.0:
                raise GeometryError(f"{where}: the lensfun {DISTORTIONS[int(dist)]} terms "
                                    f"{list(vals[3:])} shrink the picture's centre to nothing "
                                    "or mirror it; the calibration is unusable")
        super().__init__(vals, where)

    @property
    def odd_in_theta(self) -> bool:
        """True when ``rd(θ)`` is odd in θ (no ``ptlens`` terms ``a``, ``c``): the grid
        builder may then tabulate the whole map in ρ² (:mod:`zbvideo.maps.static`)."""
        return not (int(self.params[2]) == 3 and (self.params[3] != 0.0 or self.params[5] != 0.0))

    @property
    def projection(self) -> str:
        """The projection type's name (:data:`PROJECTIONS`)."""
        return PROJECTIONS[int(self.params[0])]

    @property
    def distortion(self) -> str:
        """The distortion model's name (:data:`DISTORTIONS`)."""
        return DISTORTIONS[int(self.params[2])]

    def _find_theta_limit(self) -> float:
        return fold_limit(self.radial_slope, _PROJ_CAP[int(self.params[0])])

    def _poly(self, ru: F64) -> tuple[F64, F64]:
        """``D(ru)`` and ``dD/dru`` (lensfun's normalised units)."""
        d, t1, t2, t3 = int(self.params[2]), *self.params[3:]
        if d == 0:
            return ru.copy(), np.ones_like(ru)
        r2 = ru * ru
        if d == 1:
            return ru * (1.0 - t1 + t1 * r2), 1.0 - t1 + 3.0 * t1 * r2
        if d == 2:
            return ru * (1.0 + r2 * (t1 + r2 * t2)), 1.0 + r2 * (3.0 * t1 + 5.0 * t2 * r2)
        e = 1.0 - t1 - t2 - t3
        return (ru * (e + ru * (t3 + ru * (t2 + ru * t1))),
                e + ru * (2.0 * t3 + ru * (3.0 * t2 + ru * 4.0 * t1)))

    @property
    def axis_slope(self) -> float:
        """``D'(0) · g'(0)``: how lensfun's description scales the picture's centre
        (``D'(0)``: ``1 - k1`` for poly3, ``1 - a - b - c`` for ptlens, 1 otherwise;
        ``g'(0)``: 1, or ``1.47 · 0.713`` for Thoby's fisheye)."""
        zero = np.zeros(1)
        return float(self._poly(zero)[1][0] * _g(int(self.params[0]), zero)[1][0])

    def _inverse_radial(self, rd: F64) -> F64:
        """θ of radii within ``[0, rd_limit]``: bracketed Newton on the polynomial
        ``D(ru) = rd · F · s`` (well scaled where ``rd(θ)`` is steep), then ``g⁻¹``."""
        focal = self.params[1]
        target = rd * (focal * self.axis_slope)
        lo = np.zeros_like(target)
        hi = np.full_like(target, focal * float(_g(int(self.params[0]),
                                                   np.asarray(self.theta_limit))[0]))
        ru = np.clip(target / self.axis_slope * _g(int(self.params[0]), np.zeros(1))[1][0],
                     lo, hi)
        for _ in range(MAX_ITER):
            d, dd = self._poly(ru)
            f = d - target
            lo = np.where(f <= 0.0, ru, lo)
            hi = np.where(f >= 0.0, ru, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                nxt = ru - f / dd
            nxt = np.where((nxt > lo) & (nxt < hi), nxt, 0.5 * (lo + hi))
            nxt = np.where(f == 0.0, ru, nxt)
            done = np.abs(nxt - ru) <= 1e-15 * (1.0 + ru)
            ru = nxt
            if done.all():
                break
        return np.clip(_g_inverse(int(self.params[0]), ru / focal), 0.0, self.theta_limit)

    def radial(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        focal = self.params[1]
        g, _ = _g(int(self.params[0]), th)
        return self._poly(focal * g)[0] / (focal * self.axis_slope)

    def radial_slope(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        g, dg = _g(int(self.params[0]), th)
        return self._poly(self.params[1] * g)[1] * dg / self.axis_slope


@dataclass(frozen=True)
class LensfunLens:
    """A lensfun database entry at one focal length: the numbers that place it on a picture.

    Parameters
    ----------
    projection : str
        One of :data:`PROJECTIONS` (the lens's ``type``).
    distortion : str
        One of :data:`DISTORTIONS`.
    terms : tuple of float
        The distortion's terms at the focal length (lensfun's interpolation), padded to 3.
    focal_mm : float
        The focal length lensfun's geometry uses (mm): the real focal length where
        the database gives one, else the nominal one (with lensfun's Hugin correction
        undone as lensfun does), > 0.
    lens_crop : float
        Crop factor of the calibration camera (``cropfactor`` of the lens entry).
    lens_aspect : float
        Aspect ratio (long/short) of the calibration sensor (``aspect-ratio``; lensfun's
        default 1.5).
    camera_crop : float
        Crop factor of the camera that took the picture (default: the calibration's).
    center : tuple of float
        The lens's centre offset in lensfun's normalised units (``center x= y=``).
    source : str
        What the entry is (named in messages), e.g. ``"lensfun: Canon EF-S 10-22mm"``.
    """

    projection: str
    distortion: str
    terms: tuple[float, float, float]
    focal_mm: float
    lens_crop: float
    lens_aspect: float = 1.5
    camera_crop: float = 0.0
    center: tuple[float, float] = (0.0, 0.0)
    source: str = "lensfun"

    def __post_init__(self) -> None:
        where = self.source
        if self.projection not in PROJECTIONS:
            raise GeometryError(f"{where}: lens type {self.projection!r} is not one zbvideo "
                                f"corrects ({', '.join(PROJECTIONS)})")
        if self.distortion not in DISTORTIONS:
            raise GeometryError(f"{where}: distortion model {self.distortion!r} is not one of "
                                f"{', '.join(DISTORTIONS)}")
        terms = (*tuple(float(t) for t in self.terms), 0.0, 0.0, 0.0)
        object.__setattr__(self, "terms", terms[:3])
        if not self.camera_crop:
            object.__setattr__(self, "camera_crop", float(self.lens_crop))
        for name in ("focal_mm", "lens_crop", "lens_aspect", "camera_crop"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise GeometryError(f"{where}: {name} = {v!r} must be a positive number")

    @property
    def normalised_mm(self) -> float:
        """Millimetres per lensfun normalised unit: half the calibration sensor's short side."""
        return _HALF_DIAG_35 / math.sqrt(self.lens_aspect ** 2 + 1.0) / self.lens_crop

    def model(self) -> LensfunModel:
        """The :class:`LensfunModel` of this entry."""
        return LensfunModel((PROJECTIONS.index(self.projection), self.focal_mm / self.normalised_mm,
                             DISTORTIONS.index(self.distortion), *self.terms), self.source)

    def lens_at(self, width: int, height: int) -> Lens:
        """The lens on a ``width × height`` picture, placed as lensfun's modifier places it.

        lensfun measures the picture between its outer pixel centres, ``W' = W - 1``,
        ``H' = H - 1``, and maps pixel ``u`` to normalised ``u · s - Cx`` with
        ``s = 2c/size``, ``Cx = (W'/size + cx) · c``, ``size = min(W', H')`` and the
        crop correction ``c = k_lens/k_camera · sqrt(a_lens² + 1) / sqrt(a² + 1)``
        (``a = max(W', H')/size``): so the principal point is ``W'/2 + cx · size/2``
        and one normalised unit is ``size/(2c)`` pixels.

        Parameters
        ----------
        width, height : int
            The picture's size in pixels (≥ 2).

        Returns
        -------
        Lens
            Square pixels, ``fx = fy = F · s · size/(2c)`` (``s``: :attr:`LensfunModel.axis_slope`).
        """
        # lensfun measures the picture between its first and last pixel centres.
        w, h = float(max(int(width), 2) - 1), float(max(int(height), 2) - 1)
        size = min(w, h)
        aspect = max(w, h) / size
        corr = (1.0 / math.sqrt(aspect * aspect + 1.0) * self.lens_crop / self.camera_crop
                * math.sqrt(self.lens_aspect ** 2 + 1.0))
        unit = size * 0.5 / corr
        model = self.model()
        f = model.params[1] * model.axis_slope * unit
        cx = (w / size + self.center[0]) * size * 0.5
        cy = (h / size + self.center[1]) * size * 0.5
        return Lens(model, int(width), int(height), f, f, cx, cy, source=self.source)


@dataclass(frozen=True)
class LensfunCalibration(Calibration):
    """A :class:`~zbvideo.geometry.lens.Calibration` from a lensfun entry.

    The lens is placed on each footage size by lensfun's own rule
    (:meth:`LensfunLens.lens_at`), not by scaling one calibration size, so any
    size and aspect ratio is served. ``lens`` is the entry on a 3:2 picture of
    3000 × 2000 pixels (for summaries).
    """

    entry: LensfunLens | None = None

    @classmethod
    def of(cls, entry: LensfunLens) -> LensfunCalibration:
        """The calibration of a database entry."""
        return cls(entry.lens_at(3000, 2000), (), entry)

    def lens_for(self, width: int, height: int, crop: float | None = None) -> Lens:
        """The lens on ``width × height`` footage (``crop``: a digital crop factor in (0, 1]).

        Raises
        ------
        GeometryError
            If the picture's corners lie past the fold of the distortion polynomial.
        """
        assert self.entry is not None
        lens = self.entry.lens_at(width, height)
        if crop is not None and crop != 1.0:
            lens = lens.at_size(width, height, crop)
        lens.check_frame()
        return lens
