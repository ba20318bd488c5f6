"""A real lens at one picture size: intrinsics plus one :class:`LensModel`.

Pixels follow OpenCV's conventions: centres at integer coordinates,
``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` applied to the model's
*normalised distorted* coordinates. :class:`Lens` owns the camera matrix, the
picture size and the checks over the frame; the model (see
:mod:`zbvideo.geometry.lens.base`) owns the distortion and its region of
validity.

This module is pure numpy geometry (no media I/O).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.lens.base import F64, LensModel, model_class

__all__ = ["Calibration", "Lens"]


@dataclass(frozen=True)
class Lens:
    """Intrinsics and distortion of a real lens at one picture size.

    Parameters
    ----------
    model : LensModel or str
        The projection model: an instance (then ``coeffs`` may be left out),
        or a registered name or alias (:func:`~zbvideo.geometry.lens.model_names`)
        built with ``coeffs``. Stored as the instance.
    width, height : int
        Picture size (pixels) at which the intrinsics hold.
    fx, fy : float
        Focal lengths in pixels (OpenCV's camera matrix).
    cx, cy : float
        Principal point in pixels (pixel-centre convention).
    coeffs : tuple of float
        Distortion coefficients in the model's order (its ``param_names``,
        OpenCV's order for ``radtan`` and ``fisheye``).
    source : str
        Where the calibration came from (named in error messages).

    Raises
    ------
    GeometryError
        If a value is not finite, a focal length is not positive, the
        coefficient count does not fit the model, or the model is not
        increasing even near the axis.
    InvalidArgumentError
        If the model name is unknown, or an instance comes with other ``coeffs``.
    """

    model: LensModel
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    coeffs: tuple[float, ...] = ()
    source: str = field(default="lens", compare=False)

    def __post_init__(self) -> None:
        given: LensModel | str | type[LensModel] = self.model
        cls = type(given) if isinstance(given, LensModel) else model_class(given)
        coeffs = tuple(float(c) for c in self.coeffs)
        if isinstance(given, LensModel):
            if coeffs and coeffs != given.params:
                raise InvalidArgumentError(f"{self.source}: coefficients {list(coeffs)} given "
                                           f"with a {given!r} model holding others")
            coeffs = given.params
        object.__setattr__(self, "coeffs", coeffs)
        where = self.source
        if int(self.width) != self.width or int(self.height) != self.height \
                or self.width < 1 or self.height < 1:
            raise GeometryError(f"{where}: image size {self.width}x{self.height} is not two "
                                "positive integers")
        vals = (self.fx, self.fy, self.cx, self.cy, *self.coeffs)
        if not all(math.isfinite(v) for v in vals):
            raise GeometryError(f"{where}: the calibration holds a value that is not a finite "
                                f"number (fx, fy, cx, cy, coefficients = {list(vals)})")
        if self.fx <= 0 or self.fy <= 0:
            raise GeometryError(f"{where}: focal lengths fx={self.fx}, fy={self.fy} must be > 0")
        if not isinstance(given, LensModel):
            object.__setattr__(self, "model", cls(coeffs, where))

    # -- the model's radial profile and region of validity ----------------------------------
    @property
    def theta_limit(self) -> float:
        """Edge of the region of validity: the largest ray angle described (radians)."""
        return self.model.theta_limit

    @property
    def rd_limit(self) -> float:
        """The normalised distorted radius at :attr:`theta_limit`."""
        return self.model.rd_limit

    @property
    def is_radial(self) -> bool:
        """True when the pixel radius depends on θ alone (no tangential or affine terms)."""
        return self.model.is_radial

    def radial(self, theta: ArrayLike) -> F64:
        """Normalised distorted radius ``rd(θ)`` of the model's radial part (no fold check).

        Parameters
        ----------
        theta : array_like of float
            Ray angles in radians.

        Returns
        -------
        numpy.ndarray of float64
            ``rd``, in units of the focal length; same shape as ``theta``.
        """
        return self.model.radial(theta)

    def _radial_slope(self, theta: F64) -> F64:
        """``d rd / dθ`` of :meth:`radial` (float64, same shape)."""
        return self.model.radial_slope(theta)

    def inverse_radial(self, rd: ArrayLike) -> F64:
        """Ray angle θ of a normalised distorted radius (radial part only).

        Parameters
        ----------
        rd : array_like of float
            Normalised distorted radius (≥ 0).

        Returns
        -------
        numpy.ndarray of float64
            θ in ``[0, theta_limit]``; NaN where ``rd`` is negative, not finite
            or beyond :attr:`rd_limit` (past the fold: not extrapolated).
        """
        return self.model.inverse_radial(rd)

    # -- pixel ↔ ray -------------------------------------------------------------------
    def project(self, theta: ArrayLike, cpsi: ArrayLike, spsi: ArrayLike) -> tuple[F64, F64]:
        """Ray → pixel.

        Parameters
        ----------
        theta : array_like of float
            Ray angles from the optical axis, radians.
        cpsi, spsi : array_like of float
            Unit direction of the ray in the picture plane (x right, y down),
            broadcast against ``theta``.

        Returns
        -------
        u, v : numpy.ndarray of float64
            Pixel coordinates (pixel-centre convention), broadcast shape; NaN
            for rays past :attr:`theta_limit` (the region of validity) or
            negative/NaN angles.
        """
        th = np.asarray(theta, dtype=np.float64)
        cpsi = np.asarray(cpsi, dtype=np.float64)
        spsi = np.asarray(spsi, dtype=np.float64)
        ok = (th >= 0.0) & (th <= self.theta_limit)
        th = np.where(ok, th, 0.0)
        if self.is_radial:
            rd = np.where(ok, self.model.radial(th), np.nan)
            return self.cx + self.fx * rd * cpsi, self.cy + self.fy * rd * spsi
        xd, yd = self.model.project(th, cpsi, spsi)
        xd = np.where(ok, xd, np.nan)
        yd = np.where(ok, yd, np.nan)
        return self.cx + self.fx * xd, self.cy + self.fy * yd

    def unproject(self, u: ArrayLike, v: ArrayLike) -> tuple[F64, F64, F64]:
        """Pixel → ray.

        Parameters
        ----------
        u, v : array_like of float
            Pixel coordinates (pixel-centre convention), matching shapes.

        Returns
        -------
        theta, cpsi, spsi : numpy.ndarray of float64
            Ray angle (radians) and unit direction (x right, y down); NaN
            beyond the region of validity. On the axis the direction is (1, 0).
        """
        xd = (np.asarray(u, dtype=np.float64) - self.cx) / self.fx
        yd = (np.asarray(v, dtype=np.float64) - self.cy) / self.fy
        xd, yd = np.broadcast_arrays(xd, yd)
        return self.model.unproject(xd, yd)

    # -- the picture -----------------------------------------------------------------------
    def camera(self) -> Camera:
        """The pinhole :class:`Camera` with this lens's camera matrix and size."""
        return Camera(int(self.width), int(self.height), self.fx, self.fy, self.cx, self.cy)

    def corner_pixels(self) -> tuple[F64, F64]:
        """The picture corners (pixel edges): top-left, top-right, bottom-right, bottom-left."""
        w, h = self.width - 0.5, self.height - 0.5
        return np.array([-0.5, w, w, -0.5]), np.array([-0.5, -0.5, h, h])

    def check_frame(self) -> None:
        """Make sure the whole picture lies inside the model's region of validity.

        Raises
        ------
        GeometryError
            If a corner of the picture maps past the fold of the distortion
            polynomial (or the 2-D inverse fails there), so the model cannot
            be inverted over the frame.
        """
        u, v = self.corner_pixels()
        th, _, _ = self.unproject(u, v)
        if np.all(np.isfinite(th)):
            return
        i = int(np.flatnonzero(~np.isfinite(th))[0])
        name = ("top-left", "top-right", "bottom-right", "bottom-left")[i]
        rd = math.hypot((u[i] - self.cx) / self.fx, (v[i] - self.cy) / self.fy)
        if rd <= self.rd_limit:  # only with non-radial terms
            raise GeometryError(
                f"{self.source}: the {self.model.name} model cannot be inverted over a "
                f"{self.width}x{self.height} frame: at the {name} corner its distortion, "
                f"{self.model.non_radial_terms or 'non-radial terms'} included, has no unique "
                "inverse before the radial part folds "
                f"back at {math.degrees(self.theta_limit):.1f}°; use a calibration that covers "
                "the whole frame"
            )
        raise GeometryError(
            f"{self.source}: the {self.model.name} model cannot be inverted over a "
            f"{self.width}x{self.height} frame: its distortion stops increasing (folds back) "
            f"at {math.degrees(self.theta_limit):.1f}° from the axis (radius {self.rd_limit:.4f} "
            f"focal lengths), but the {name} corner is at radius {rd:.4f}; use a calibration "
            "that covers the whole frame"
        )

    def corner_theta(self) -> float:
        """Θ: the largest ray angle of the picture's four corners (radians).

        Raises
        ------
        GeometryError
            As :meth:`check_frame`.
        """
        self.check_frame()
        u, v = self.corner_pixels()
        th, _, _ = self.unproject(u, v)
        return float(th.max())

    def fov_deg(self) -> dict[str, float]:
        """Fields of view in degrees, measured across the optical axis.

        ``hfov`` is the sum of the ray angles of the left and right edges at
        the principal point's row, ``vfov`` of the top and bottom edges at its
        column, ``dfov`` of the top-left and bottom-right corners; sums of
        angles from the axis, so fisheyes past 180° are reported as such.

        Returns
        -------
        dict
            ``{"hfov": ..., "vfov": ..., "dfov": ...}``.
        """
        w, h = self.width - 0.5, self.height - 0.5
        th, _, _ = self.unproject(np.array([-0.5, w, self.cx, self.cx, -0.5, w]),
                                  np.array([self.cy, self.cy, -0.5, h, -0.5, h]))
        d = np.degrees(th)
        return {"hfov": float(d[0] + d[1]), "vfov": float(d[2] + d[3]),
                "dfov": float(d[4] + d[5])}

    def at_size(self, width: int, height: int, crop: float = 1.0) -> Lens:
        """The same lens for footage of ``width × height`` pixels.

        The footage is taken to show the centred region of the calibration
        frame that has the footage's aspect ratio and the largest area (so a
        16:9 mode of a 4:3 sensor keeps the full width and loses top and
        bottom), optionally reduced by a digital ``crop`` factor (Gyroflow's
        ``compatible_settings[].crop``: 0.913 shows the central 91.3 %),
        resampled to ``width × height``. Pixel-edge coordinates scale, so
        ``u' + 0.5 = (u + 0.5 - x0) · s``.

        Parameters
        ----------
        width, height : int
            Footage size in pixels.
        crop : float
            Digital crop factor in (0, 1].

        Returns
        -------
        Lens
            A lens whose intrinsics hold at ``width × height``.
        """
        if int(width) != width or int(height) != height or width < 1 or height < 1:
            raise InvalidArgumentError(f"picture size {width}x{height} must be positive integers")
        if not (math.isfinite(crop) and 0.0 < crop <= 1.0):
            raise InvalidArgumentError(f"lens crop factor {crop!r} must be in (0, 1]")
        if (width, height) == (self.width, self.height) and crop == 1.0:
            return self
        aspect, calib = width / height, self.width / self.height
        if abs(aspect / calib - 1.0) <= 2e-3:  # same shape (rounding of odd sizes)
            rw, rh = float(self.width), float(self.height)
        elif aspect > calib:
            rw, rh = float(self.width), self.width / aspect
        else:
            rw, rh = self.height * aspect, float(self.height)
        rw, rh = rw * crop, rh * crop
        x0, y0 = (self.width - rw) / 2.0, (self.height - rh) / 2.0
        sx, sy = width / rw, height / rh
        return replace(
            self,
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5 - x0) * sx - 0.5,
            cy=(self.cy + 0.5 - y0) * sy - 0.5,
        )

    def describe(self) -> dict[str, object]:
        """JSON-friendly summary."""
        return {
            "model": self.model.name,
            "size": [self.width, self.height],
            "camera_matrix": [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]],
            "coefficients": list(self.coeffs),
            "valid_to_deg": math.degrees(self.theta_limit),
            "source": self.source,
        }


@dataclass(frozen=True)
class Calibration:
    """A lens calibration as read from a file, before the footage's size is known.

    Parameters
    ----------
    lens : Lens
        The lens at the calibration's own size (``calib_dimension``).
    crops : tuple of (int, int, float)
        Digital crop factors the profile lists per recording size (Gyroflow's
        ``compatible_settings``): ``(width, height, crop)``.
    """

    lens: Lens
    crops: tuple[tuple[int, int, float], ...] = ()

    def crop_for(self, width: int, height: int) -> float:
        """The crop factor the profile gives for footage of this size.

        Only an unambiguous entry is used: if the profile lists several
        settings of this size with different crops (e.g. with and without
        stabilisation), none is applied (1.0), since the footage's size alone
        cannot tell them apart.
        """
        found = {c for w, h, c in self.crops if (w, h) == (width, height)}
        return found.pop() if len(found) == 1 else 1.0

    def lens_for(self, width: int, height: int, crop: float | None = None) -> Lens:
        """The lens for footage of ``width × height`` pixels (see :meth:`Lens.at_size`).

        Raises
        ------
        GeometryError
            If the model cannot be inverted over the footage's frame.
        """
        lens = self.lens.at_size(width, height, self.crop_for(width, height)
                                 if crop is None else crop)
        lens.check_frame()
        return lens
