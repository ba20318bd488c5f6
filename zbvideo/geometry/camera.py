"""Pinhole camera intrinsics: focal length, principal point, pixel aspect.

Pixel centres sit at integer coordinates (OpenCV's convention); a picture of
``W × H`` pixels covers ``[-0.5, W-0.5] × [-0.5, H-0.5]`` and its default
principal point is ``((W-1)/2, (H-1)/2)``. A pixel ``(u, v)`` lies on the
intermediate plane at ``x = (u - cx)/fx, y = (v - cy)/fy`` (units of focal
length, y pointing down as in the raster). Fields of view are measured edge to
edge: ``hfov = 2 atan((W/2)/fx)``.

Non-square pixels (anamorphic footage) have ``fy/fx = pixel_aspect`` (the
stream's sample aspect ratio: width of a pixel over its height).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from zbvideo.errors import GeometryError, InvalidArgumentError

__all__ = ["FULL_FRAME_DIAGONAL_MM", "Camera", "CameraSpec"]

#: Diagonal of the 36 × 24 mm frame, the reference of "35 mm equivalent" focal lengths.
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)


def _check_size(width: int, height: int) -> None:
    if int(width) != width or int(height) != height or width < 1 or height < 1:
        raise InvalidArgumentError(f"picture size {width}x{height} must be positive integers")


def _check_fov(name: str, deg: float) -> float:
    if not (math.isfinite(deg) and 0.0 < deg < 180.0):
        raise GeometryError(
            f"{name} {deg!r}° is outside (0°, 180°): a perspective picture needs a field of "
            "view between 0 and 180 degrees"
        )
    return math.radians(deg)


#: The pixel aspect ratio lies in ``[1/MAX_PIXEL_ASPECT, MAX_PIXEL_ASPECT]``.
MAX_PIXEL_ASPECT = 100.0


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidArgumentError(f"{name} {value!r} must be a positive number")


@dataclass(frozen=True)
class Camera:
    """Intrinsics of a perspective picture.

    Parameters
    ----------
    width, height : int
        Picture size in pixels.
    fx, fy : float
        Focal length in horizontal and vertical pixel units (``fy/fx`` is the
        pixel aspect ratio).
    cx, cy : float
        Principal point in pixels (pixel-centre convention).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        _check_size(self.width, self.height)
        _check_positive("focal length fx (pixels)", self.fx)
        _check_positive("focal length fy (pixels)", self.fy)
        if not (math.isfinite(self.cx) and math.isfinite(self.cy)):
            raise InvalidArgumentError(f"principal point ({self.cx}, {self.cy}) is not finite")

    # -- constructors ----------------------------------------------------------------
    @staticmethod
    def _build(
        width: int,
        height: int,
        fy: float,
        pixel_aspect: float,
        principal: tuple[float, float] | None,
    ) -> Camera:
        _check_size(width, height)
        _check_positive("pixel aspect ratio", pixel_aspect)
        if not 1.0 / MAX_PIXEL_ASPECT <= pixel_aspect <= MAX_PIXEL_ASPECT:
            raise InvalidArgumentError(
                f"pixel aspect ratio {pixel_aspect!r} is outside [{1 / MAX_PIXEL_ASPECT:g}, "
                f"{MAX_PIXEL_ASPECT:g}]: give the width/height of one pixel (e.g. 2 for 2:1 "
                "anamorphic, 1 for square pixels)")
        if principal is not None:
            px, py = principal
            if not (-0.5 <= px <= width - 0.5 and -0.5 <= py <= height - 0.5):
                raise InvalidArgumentError(
                    f"principal point ({px:g}, {py:g}) lies outside the {width}x{height} "
                    f"picture: give X,Y within 0..{width - 1},0..{height - 1} (pixel centres)")
        cx, cy = principal if principal is not None else ((width - 1) / 2.0, (height - 1) / 2.0)
        return Camera(int(width), int(height), fy / pixel_aspect, fy, float(cx), float(cy))

    @classmethod
    def from_hfov(
        cls,
        width: int,
        height: int,
        hfov_deg: float,
        pixel_aspect: float = 1.0,
        principal: tuple[float, float] | None = None,
    ) -> Camera:
        """Camera whose horizontal field of view (edge to edge) is ``hfov_deg`` degrees."""
        half = _check_fov("horizontal field of view", hfov_deg) / 2.0
        fx = (width / 2.0) / math.tan(half)
        return cls._build(width, height, fx * pixel_aspect, pixel_aspect, principal)

    @classmethod
    def from_vfov(
        cls,
        width: int,
        height: int,
        vfov_deg: float,
        pixel_aspect: float = 1.0,
        principal: tuple[float, float] | None = None,
    ) -> Camera:
        """Camera whose vertical field of view is ``vfov_deg`` degrees."""
        half = _check_fov("vertical field of view", vfov_deg) / 2.0
        fy = (height / 2.0) / math.tan(half)
        return cls._build(width, height, fy, pixel_aspect, principal)

    @classmethod
    def from_dfov(
        cls,
        width: int,
        height: int,
        dfov_deg: float,
        pixel_aspect: float = 1.0,
        principal: tuple[float, float] | None = None,
    ) -> Camera:
        """Camera whose diagonal field of view (corner to corner) is ``dfov_deg`` degrees."""
        half = _check_fov("diagonal field of view", dfov_deg) / 2.0
        # Half-diagonal in vertical-pixel units (square units of the pixel height).
        half_diag = math.hypot(width * pixel_aspect / 2.0, height / 2.0)
        fy = half_diag / math.tan(half)
        return cls._build(width, height, fy, pixel_aspect, principal)

    @classmethod
    def from_focal_mm(
        cls,
        width: int,
        height: int,
        focal_mm: float,
        sensor_mm: tuple[float, float],
        pixel_aspect: float = 1.0,
        principal: tuple[float, float] | None = None,
    ) -> Camera:
        """Camera from a lens focal length and the sensor's active area (mm).

        The picture is taken to be the largest centred crop of the sensor with
        the picture's display aspect (``width · pixel_aspect : height``), as when
        a 3:2 sensor records 16:9 video over its full width. So a 36 × 24 mm
        sensor at 18 mm gives a 90° horizontal field of view both for a
        3600 × 2400 photo and for 1920 × 1080 video.

        Parameters
        ----------
        width, height : int
            Picture size in pixels.
        focal_mm : float
            Lens focal length, mm.
        sensor_mm : tuple of float
            Active sensor area ``(width, height)``, mm.
        pixel_aspect : float
            Pixel aspect ratio of the picture (anamorphic footage: > 1).
        principal : tuple of float, optional
            Principal point in pixels.
        """
        _check_positive("focal length (mm)", focal_mm)
        sw, sh = sensor_mm
        _check_positive("sensor width (mm)", sw)
        _check_positive("sensor height (mm)", sh)
        _check_size(width, height)
        _check_positive("pixel aspect ratio", pixel_aspect)
        # Millimetres per unit of pixel height: the crop fills the sensor's width or height.
        mm_per_unit = min(sw / (width * pixel_aspect), sh / height)
        return cls._build(width, height, focal_mm / mm_per_unit, pixel_aspect, principal)

    @classmethod
    def from_focal_35mm(
        cls,
        width: int,
        height: int,
        focal_35mm: float,
        pixel_aspect: float = 1.0,
        principal: tuple[float, float] | None = None,
    ) -> Camera:
        """Camera from a 35 mm-equivalent focal length (EXIF ``FocalLengthIn35mmFilm``).

        The equivalence is by the diagonal (CIPA DC-008): the picture's diagonal
        field of view equals that of ``focal_35mm`` on a 36 × 24 mm frame.
        """
        _check_positive("35 mm-equivalent focal length", focal_35mm)
        dfov = math.degrees(2.0 * math.atan(FULL_FRAME_DIAGONAL_MM / 2.0 / focal_35mm))
        return cls.from_dfov(width, height, dfov, pixel_aspect, principal)

    @classmethod
    def from_focal_px(
        cls,
        width: int,
        height: int,
        focal_px: float,
        pixel_aspect: float = 1.0,
        principal: tuple[float, float] | None = None,
    ) -> Camera:
        """Camera from a focal length in horizontal pixel units (OpenCV's ``fx``)."""
        _check_positive("focal length (pixels)", focal_px)
        return cls._build(width, height, focal_px * pixel_aspect, pixel_aspect, principal)

    # -- derived quantities ----------------------------------------------------------
    @property
    def pixel_aspect(self) -> float:
        """Pixel aspect ratio (width of a pixel over its height), ``fy/fx``."""
        return self.fy / self.fx

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees (edge to edge, through the centre row)."""
        return math.degrees(2.0 * math.atan(self.width / 2.0 / self.fx))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees."""
        return math.degrees(2.0 * math.atan(self.height / 2.0 / self.fy))

    @property
    def dfov_deg(self) -> float:
        """Diagonal field of view in degrees."""
        return math.degrees(2.0 * math.atan(math.hypot(self.width / 2.0 / self.fx,
                                                       self.height / 2.0 / self.fy)))

    def corners_xy(self) -> list[tuple[float, float]]:
        """The four picture corners (pixel edges) on the intermediate plane.

        Returns
        -------
        list of (float, float)
            ``(x, y)`` in focal-length units, in the order top-left, top-right,
            bottom-right, bottom-left.
        """
        left, right = (-0.5 - self.cx) / self.fx, (self.width - 0.5 - self.cx) / self.fx
        top, bottom = (-0.5 - self.cy) / self.fy, (self.height - 0.5 - self.cy) / self.fy
        return [(left, top), (right, top), (right, bottom), (left, bottom)]

    def corner_radius(self) -> float:
        """``R``: the largest plane radius of the picture's corners (``tan Θ``)."""
        return max(math.hypot(x, y) for x, y in self.corners_xy())

    def scaled(self, width: int, height: int) -> Camera:
        """The same camera for the picture resampled to ``width × height``.

        The field of view and the relative principal point are kept (pixel-edge
        coordinates scale, so centres map ``u' + 0.5 = (u + 0.5) · W'/W``).
        """
        _check_size(width, height)
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )


@dataclass(frozen=True)
class CameraSpec:
    """How the focal length is given, before the picture's size is known.

    Exactly one way of giving the focal length is used: a field of view
    (``hfov``/``vfov``/``dfov``, degrees), ``focal_mm`` with ``sensor_mm``,
    ``focal_px``, or ``focal_35mm`` (e.g. from EXIF).

    Parameters
    ----------
    hfov, vfov, dfov : float, optional
        Field of view in degrees, edge to edge.
    focal_mm : float, optional
        Lens focal length in millimetres; needs ``sensor_mm``.
    sensor_mm : tuple of float, optional
        Sensor active area ``(width, height)`` in millimetres.
    focal_px : float, optional
        Focal length in horizontal pixels.
    focal_35mm : float, optional
        35 mm-equivalent focal length (diagonal equivalence).
    principal : tuple of float, optional
        Principal point in pixels; default the picture centre.
    pixel_aspect : float, optional
        Pixel aspect ratio; default the stream's own (1 for stills).
    """

    hfov: float | None = None
    vfov: float | None = None
    dfov: float | None = None
    focal_mm: float | None = None
    sensor_mm: tuple[float, float] | None = None
    focal_px: float | None = None
    focal_35mm: float | None = None
    principal: tuple[float, float] | None = None
    pixel_aspect: float | None = None

    def __post_init__(self) -> None:
        given = [n for n in ("hfov", "vfov", "dfov", "focal_mm", "focal_px", "focal_35mm")
                 if getattr(self, n) is not None]
        if len(given) > 1:
            flags = " and ".join("--" + n.replace("_", "-") for n in given)
            raise InvalidArgumentError(f"{flags} both set the focal length: give only one")
        if self.focal_mm is not None and self.sensor_mm is None:
            raise InvalidArgumentError("--focal-mm needs --sensor-mm WxH (the sensor size in mm)")
        if self.sensor_mm is not None and self.focal_mm is None:
            raise InvalidArgumentError("--sensor-mm needs --focal-mm (the lens focal length)")

    @property
    def is_set(self) -> bool:
        """True when a focal length is given one way or another."""
        return any(getattr(self, n) is not None
                   for n in ("hfov", "vfov", "dfov", "focal_mm", "focal_px", "focal_35mm"))

    def resolve(self, width: int, height: int, pixel_aspect: float = 1.0) -> Camera:
        """The camera for a picture of ``width × height`` pixels.

        Parameters
        ----------
        width, height : int
            Picture size in pixels.
        pixel_aspect : float
            The picture's own pixel aspect ratio, used unless the spec sets one.

        Raises
        ------
        GeometryError
            If no focal length is given, or a value is out of range.
        """
        par = self.pixel_aspect if self.pixel_aspect is not None else pixel_aspect
        pp = self.principal
        if self.hfov is not None:
            return Camera.from_hfov(width, height, self.hfov, par, pp)
        if self.vfov is not None:
            return Camera.from_vfov(width, height, self.vfov, par, pp)
        if self.dfov is not None:
            return Camera.from_dfov(width, height, self.dfov, par, pp)
        if self.focal_mm is not None:
            assert self.sensor_mm is not None
            return Camera.from_focal_mm(width, height, self.focal_mm, self.sensor_mm, par, pp)
        if self.focal_px is not None:
            return Camera.from_focal_px(width, height, self.focal_px, par, pp)
        if self.focal_35mm is not None:
            return Camera.from_focal_35mm(width, height, self.focal_35mm, par, pp)
        raise GeometryError(
            "the field of view is unknown: give --hfov DEG (or --vfov, --dfov, --focal-px, "
            "or --focal-mm with --sensor-mm)"
        )
