"""The two pictures a plan analyses, and where each of their pixels lies.

Lines and compact objects are looked for where each is undistorted:

- **lines** on the lens-corrected *perspective* picture (λ = 1), where straight lines are
  straight (without a lens: the input itself, reduced);
- **shapes** (faces, people, round objects) on the lens-corrected *stereographic* picture
  (λ = 0, conformal), where small shapes keep their proportions even at the margins,
  instead of being stretched by perspective.

Both views are the analysis size (``aw × ah``) and share the rectilinear plane of
:class:`Plane` (focal units, ``x`` right, ``y`` down), so every detection is mapped back
to the plane, and from there to source pixels, through exact maps: the perspective
camera, the stereographic formula ``w = 2g·tan(θ/2)`` and the lens's own projection.

Only pixels that show the scene count: each view carries the distance of every pixel to
the nearest pixel that shows nothing (the empty region a remap leaves, the region past
the lens's validity) or to the frame's edge; evidence closer than :data:`MARGIN` pixels is
never produced.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField

__all__ = ["MARGIN", "SOURCE_MARGIN", "Plane", "View", "Views", "make_views"]

F64 = NDArray[np.float64]

#: Distance from the empty region or the frame's edge under which nothing is evidence, in
#: analysis pixels (:data:`MARGIN`) and in source pixels from the source frame's edge
#: (:data:`SOURCE_MARGIN`: a lens's margins are compressed, so a view's pixels there may
#: be less than one source pixel).
MARGIN = 4.0
SOURCE_MARGIN = 4.0


@dataclass(frozen=True)
class Plane:
    """How the rectilinear plane relates to the analysis pictures and to source pixels.

    Attributes
    ----------
    cam : Camera
        The perspective (λ = 1) camera of the analysis-size lines view.
    R : float
        Its corner radius ``tan Θ`` (focal units).
    scale : float
        Source pixels per analysis pixel.
    lens : object or None
        The source lens at full size (None: a perspective input).
    small : object or None
        The same lens at the analysis size.
    grid : object or None
        Analysis-size remap from the reduced source to the lines view (lens only).
    size : (int, int)
        The source's ``(width, height)``, pixels.
    """

    cam: Camera
    R: float
    scale: float
    lens: Any = None
    small: Any = None
    grid: Any = None
    size: tuple[int, int] = (0, 0)

    def edge_distance(self, x: ArrayLikeF, y: ArrayLikeF) -> F64:
        """Distance (source pixels) of plane points from the source frame's edge (negative
        outside, NaN where they have no source position)."""
        p = self.to_source(x, y)
        w, h = self.size
        return np.minimum(np.minimum(p[..., 0], w - 1 - p[..., 0]),
                          np.minimum(p[..., 1], h - 1 - p[..., 1]))

    def to_source(self, x: ArrayLikeF, y: ArrayLikeF) -> F64:
        """Plane points → source pixels (full size), shape (n, 2)."""
        return self._project(x, y, self.lens, self.scale)

    def to_small_source(self, x: ArrayLikeF, y: ArrayLikeF) -> F64:
        """Plane points → pixels of the reduced source picture, shape (..., 2)."""
        return self._project(x, y, self.small, 1.0)

    def _project(self, x: ArrayLikeF, y: ArrayLikeF, lens: Any, scale: float) -> F64:
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        if lens is None:
            c = self.cam
            return np.stack([(c.cx + c.fx * x) * scale + (scale - 1) / 2,
                             (c.cy + c.fy * y) * scale + (scale - 1) / 2], axis=-1)
        r = np.hypot(x, y)
        with np.errstate(invalid="ignore", divide="ignore"):
            cs, sn = np.where(r > 0, x / r, 1.0), np.where(r > 0, y / r, 0.0)
        u, v = lens.project(np.arctan(r), cs, sn)
        return np.stack([u, v], axis=-1)


ArrayLikeF = Any  # array_like of float


@dataclass(frozen=True)
class View:
    """One analysis picture: how to make it and where its pixels lie.

    Attributes
    ----------
    name : {"lines", "shapes"}
    map_x, map_y : numpy.ndarray of float32, shape (ah, aw), or None
        Pixels of the reduced source each view pixel shows (None: the reduced source as
        it is).
    dist : numpy.ndarray of float32, shape (ah, aw)
        Distance (pixels) of each pixel to the nearest one that shows nothing, or to the
        frame's edge (pixels outside the frame count as showing nothing).
    g : float
        Stereographic scale (shapes view; 1 for the lines view).
    """

    name: str
    map_x: NDArray[np.float32] | None
    map_y: NDArray[np.float32] | None
    dist: NDArray[np.float32]
    plane: Plane
    g: float = 1.0

    @property
    def valid(self) -> NDArray[np.uint8]:
        """255 where a pixel is at least :data:`MARGIN` from the empty region and the edge."""
        return np.where(self.dist >= MARGIN, 255, 0).astype(np.uint8)

    def picture(self, small_bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """This view of the reduced source picture (empty pixels black)."""
        if self.map_x is None:
            return small_bgr
        import cv2

        return cv2.remap(small_bgr, self.map_x, self.map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def to_plane(self, u: ArrayLikeF, v: ArrayLikeF) -> tuple[F64, F64]:
        """View pixels → plane (focal units); NaN at or past 90° from the axis."""
        c = self.plane.cam
        wx = (np.asarray(u, np.float64) - c.cx) / c.fx
        wy = (np.asarray(v, np.float64) - c.cy) / c.fy
        if self.name == "lines":
            return wx, wy
        w = np.hypot(wx, wy)
        t = w / (2.0 * self.g)  # tan(θ/2)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.where(t < 1.0, 2.0 * t / (1.0 - t * t), np.nan)  # tan θ
            k = np.where(w > 0, r / w, 1.0 / self.g)
        return wx * k, wy * k

    def from_plane(self, x: ArrayLikeF, y: ArrayLikeF) -> tuple[F64, F64]:
        """Plane points → view pixels."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        c = self.plane.cam
        if self.name == "lines":
            return c.cx + c.fx * x, c.cy + c.fy * y
        r = np.hypot(x, y)
        t = r / (1.0 + np.sqrt(1.0 + r * r))  # tan(θ/2), without cancellation
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.where(r > 0, 2.0 * self.g * t / r, self.g)
        return c.cx + c.fx * x * k, c.cy + c.fy * y * k

    def plane_radius(self, u: float, v: float, radius_px: float) -> float:
        """An object's radius on the plane (focal units) from its radius in view pixels.

        The radius is turned into an angle at the object's centre (the view's own local
        scale there), then into the plane's radial extent of that angle,
        ``dr/dθ = 1 + r²``, the larger of the plane's two local scales.
        """
        x, y = self.to_plane(np.array([u]), np.array([v]))
        r = float(np.hypot(x[0], y[0]))
        f = self.plane.cam.fx
        if self.name == "lines":
            return radius_px / f
        # w = 2g·tan(θ/2): dw/dθ = g / cos²(θ/2) = g (1 + tan²(θ/2)).
        t = r / (1.0 + math.sqrt(1.0 + r * r))
        alpha = radius_px / f / (self.g * (1.0 + t * t))
        return alpha * (1.0 + r * r)

    def distance(self, u: ArrayLikeF, v: ArrayLikeF) -> F64:
        """Distance to the empty region or the edge at view pixels (nearest pixel)."""
        h, w = self.dist.shape
        ui = np.clip(np.rint(np.asarray(u, np.float64)), -1, w).astype(np.int64)
        vi = np.clip(np.rint(np.asarray(v, np.float64)), -1, h).astype(np.int64)
        inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        out = np.zeros(ui.shape)
        out[inside] = self.dist[vi[inside], ui[inside]]
        return out


@dataclass(frozen=True)
class Views:
    """The plane and its two analysis views."""

    plane: Plane
    lines: View
    shapes: View


def _distance(shows: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Distance of each pixel to the nearest one that shows nothing or to the frame's edge."""
    import cv2

    padded = np.zeros((shows.shape[0] + 2, shows.shape[1] + 2), np.uint8)
    padded[1:-1, 1:-1] = shows
    d = cv2.distanceTransform(padded, cv2.DIST_L2, 5)
    return np.ascontiguousarray(d[1:-1, 1:-1])


def _inside(mx: F64, my: F64, aw: int, ah: int) -> NDArray[np.bool_]:
    with np.errstate(invalid="ignore"):
        return (mx >= -0.5) & (mx <= aw - 0.5) & (my >= -0.5) & (my <= ah - 0.5)


def _plane(correction: Any, width: int, height: int, aw: int, ah: int,
           pixel_aspect: float = 1.0) -> Plane:
    """The analysis plane of a ``width × height`` source analysed at ``aw × ah``."""
    if correction.lens is None:
        cam = correction.camera.resolve(width, height, pixel_aspect).scaled(aw, ah)
        return Plane(cam, cam.corner_radius(), width / aw, size=(width, height))
    from zbvideo.geometry.transform import ViewTransform
    from zbvideo.maps.static import build_grid

    small = correction.lens.lens_for(aw, ah)
    theta = small.corner_theta()
    if not theta < math.radians(85.0):
        raise InvalidArgumentError(
            f"the lens's picture reaches {math.degrees(2 * theta):.0f}° across: it has no "
            "rectilinear picture to analyse and only λ = 0 is defined there; give --lambda 0")
    cam = small.camera()
    tf = ViewTransform(cam, LambdaField.constant(1.0), lens=small)
    # λ = 1 in angle form: ρ = tan θ / tan Θ, a perspective picture of focal f·R/tan Θ.
    k = cam.corner_radius() / math.tan(theta)
    rect = dataclasses.replace(cam, fx=cam.fx * k, fy=cam.fy * k)
    return Plane(rect, math.tan(theta), width / aw, correction.lens.lens_for(width, height),
                 small, build_grid(tf), (width, height))


def make_views(correction: Any, width: int, height: int, aw: int, ah: int,
               pixel_aspect: float = 1.0) -> Views:
    """The plane and both views of a ``width × height`` source analysed at ``aw × ah``.

    Parameters
    ----------
    correction : Correction
        Camera or lens of the source (its λ is not used).
    width, height : int
        Source size, pixels.
    aw, ah : int
        Analysis size, pixels.
    pixel_aspect : float
        The source's pixel aspect (without a lens).

    Raises
    ------
    InvalidArgumentError
        A lens whose picture reaches 170° or more across (no perspective picture).
    """
    plane = _plane(correction, width, height, aw, ah, pixel_aspect)
    # Lines view: the reduced source (no lens) or its lens-corrected perspective picture.
    if plane.grid is None:
        lines = View("lines", None, None, _distance(np.ones((ah, aw), bool)), plane)
    else:
        g = plane.grid
        mx, my = np.array(g.map_x, np.float32), np.array(g.map_y, np.float32)
        shows = np.ones((ah, aw), bool) if g.valid is None else np.array(g.valid, bool)
        shows &= _inside(mx, my, aw, ah)
        mx[~shows], my[~shows] = -10.0, -10.0
        lines = View("lines", mx, my, _distance(shows), plane)
    # Shapes view: stereographic, the corner ray at the corner (g = R / (2 tan(Θ/2))).
    theta = math.atan(plane.R)
    gs = plane.R / (2.0 * math.tan(theta / 2.0))
    shapes0 = View("shapes", None, None, lines.dist, plane, gs)
    uu, vv = np.meshgrid(np.arange(aw, dtype=np.float64), np.arange(ah, dtype=np.float64))
    x, y = shapes0.to_plane(uu, vv)
    src = plane.to_small_source(x, y)
    sx, sy = src[..., 0], src[..., 1]
    shows = np.isfinite(sx) & np.isfinite(sy) & _inside(sx, sy, aw, ah)
    if plane.grid is not None:
        # Past the lens's validity region, or where the lines view shows nothing.
        lx, ly = lines.from_plane(x, y)
        shows &= lines.distance(lx, ly) > 0.0
    sx = np.where(shows, sx, -10.0).astype(np.float32)
    sy = np.where(shows, sy, -10.0).astype(np.float32)
    shapes = View("shapes", sx, sy, _distance(shows), plane, gs)
    return Views(plane, lines, shapes)
