"""A small ray-traced wide-angle test scene: spheres in front of a textured wall.

Used by the tests and ``zbvideo demo``; numpy only, vectorised, deterministic.
The camera sits at the origin of a right-handed world (x right, y up, z
forward) looking along +z, optionally panned by a yaw angle (positive turns
right). It is a rectilinear pinhole with the conventions of
:class:`~zbvideo.geometry.camera.Camera`: pixel centres at integers, principal
point ``((W-1)/2, (H-1)/2)``, ``hfov`` edge to edge, square pixels.

Each pixel is the mean of ``ss × ss`` rays on a regular sub-pixel lattice.
Spheres are intersected analytically and drawn flat (one colour each, the
default) or with simple Lambert shading; the wall is the plane ``z = Wall.z``
with a checkerboard and/or straight grid lines, which a rectilinear picture
draws as straight lines. :meth:`Scene.render` can also return each sphere's
coverage (the fraction of a pixel's rays that hit it), so tests measure
shapes without any colour segmentation, and :meth:`Sphere.image_ellipse`
gives each sphere's exact outline in the rectilinear picture (centre, axes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError

__all__ = ["Plank", "Render", "Scene", "Sphere", "Wall", "default_scene"]

F64 = NDArray[np.float64]

#: Rays traced per chunk (bounds memory: ~100 bytes per ray per sphere).
_CHUNK_RAYS = 1 << 18


@dataclass(frozen=True)
class Sphere:
    """A sphere of the scene.

    Parameters
    ----------
    centre : tuple of float
        ``(x, y, z)`` world coordinates (x right, y up, z forward).
    radius : float
        Radius (> 0), world units.
    colour : tuple of float
        Linear RGB in [0, 1].
    """

    centre: tuple[float, float, float]
    radius: float
    colour: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise InvalidArgumentError(f"sphere radius {self.radius!r} must be positive")

    @classmethod
    def at_direction(cls, azimuth_deg: float, elevation_deg: float, distance: float,
                     radius: float, colour: tuple[float, float, float]) -> Sphere:
        """A sphere whose centre is seen at a direction from the origin.

        Parameters
        ----------
        azimuth_deg : float
            Angle right of +z, degrees.
        elevation_deg : float
            Angle above the horizontal plane, degrees.
        distance : float
            Distance of the centre from the origin.
        radius : float
            Sphere radius.
        colour : tuple of float
            RGB in [0, 1].
        """
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        c = (distance * math.sin(az) * math.cos(el), distance * math.sin(el),
             distance * math.cos(az) * math.cos(el))
        return cls(c, radius, colour)

    @property
    def angular_radius_deg(self) -> float:
        """Half the angle the sphere subtends at the origin, degrees."""
        d = math.sqrt(sum(v * v for v in self.centre))
        return math.degrees(math.asin(min(1.0, self.radius / d)))

    def image_ellipse(self, width: int, height: int, hfov_deg: float,
                      yaw_deg: float = 0.0) -> tuple[float, float, float, float, float]:
        """The exact outline of the sphere in a rectilinear picture (a conic section).

        The sphere is the cone of half-angle β about its centre's direction,
        θ off the optical axis; the plane z = 1 cuts it in an ellipse whose
        radial axis spans ``tan(θ-β) … tan(θ+β)`` and whose tangential
        semi-axis is ``sinβ / sqrt(cos²θ - sin²β)``.

        Parameters
        ----------
        width, height : int
            Picture size in pixels.
        hfov_deg : float
            Horizontal field of view, degrees.
        yaw_deg : float
            Camera pan, degrees (as in :meth:`Scene.render`).

        Returns
        -------
        tuple of float
            ``(u, v, a, b, phi)``: centre in pixels (pixel-centre convention, v
            down), semi-major and semi-minor axes in pixels, and the major axis's
            direction φ in radians (0 right, π/2 up on screen).

        Raises
        ------
        InvalidArgumentError
            If the sphere reaches 90° off the axis (its image is not bounded).
        """
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        x, y, z = self.centre
        yaw = math.radians(yaw_deg)
        xc, zc = x * math.cos(yaw) - z * math.sin(yaw), x * math.sin(yaw) + z * math.cos(yaw)
        theta = math.atan2(math.hypot(xc, y), zc)
        beta = math.radians(self.angular_radius_deg)
        if theta + beta >= math.pi / 2:
            raise InvalidArgumentError("the sphere reaches 90° off the axis: its image is "
                                       "not an ellipse")
        phi = math.atan2(y, xc)
        r_lo, r_hi = math.tan(theta - beta), math.tan(theta + beta)
        rc = (r_lo + r_hi) / 2.0
        a = f * (r_hi - r_lo) / 2.0
        b = f * math.sin(beta) / math.sqrt(math.cos(theta) ** 2 - math.sin(beta) ** 2)
        return cx + f * rc * math.cos(phi), cy - f * rc * math.sin(phi), a, b, phi

    def off_axis_deg(self, yaw_deg: float = 0.0) -> float:
        """Angle between the camera's optical axis and the direction of the centre."""
        x, y, z = self.centre
        yaw = math.radians(yaw_deg)
        ax = (math.sin(yaw), 0.0, math.cos(yaw))
        d = math.sqrt(x * x + y * y + z * z)
        return math.degrees(math.acos(max(-1.0, min(1.0, (x * ax[0] + z * ax[2]) / d))))


@dataclass(frozen=True)
class Wall:
    """The textured plane ``z = z`` behind the spheres.

    Parameters
    ----------
    z : float
        Distance of the plane along +z (> 0).
    spacing : float
        World units between grid lines and checker squares.
    line_width : float
        Width of the grid lines, world units (0: no lines).
    horizontal, vertical : bool
        Draw lines of constant y (horizontal) and of constant x (vertical).
    checker : bool
        Alternate two shades in squares of ``spacing``.
    colour, checker_colour, line_colour : tuple of float
        RGB in [0, 1].
    """

    z: float = 6.0
    spacing: float = 1.0
    line_width: float = 0.05
    horizontal: bool = True
    vertical: bool = True
    checker: bool = True
    colour: tuple[float, float, float] = (0.85, 0.85, 0.82)
    checker_colour: tuple[float, float, float] = (0.70, 0.72, 0.75)
    line_colour: tuple[float, float, float] = (0.10, 0.10, 0.12)

    def __post_init__(self) -> None:
        if not (self.z > 0 and self.spacing > 0 and self.line_width >= 0):
            raise InvalidArgumentError("wall needs z > 0, spacing > 0 and line_width >= 0")

    def shade(self, x: F64, y: F64) -> F64:
        """Colour of wall points ``(x, y)`` (any shape), shape ``x.shape + (3,)``."""
        out = np.empty((*x.shape, 3))
        out[...] = self.colour
        if self.checker:
            odd = (np.floor(x / self.spacing) + np.floor(y / self.spacing)) % 2 == 1
            out[odd] = self.checker_colour
        if self.line_width > 0:
            half = self.line_width / 2.0
            on = np.zeros(x.shape, dtype=bool)
            if self.vertical:
                on |= np.abs(x - self.spacing * np.round(x / self.spacing)) <= half
            if self.horizontal:
                on |= np.abs(y - self.spacing * np.round(y / self.spacing)) <= half
            out[on] = self.line_colour
        return out


@dataclass(frozen=True)
class Plank:
    """A horizontal plane ``y = height`` (a floor below the camera, a ceiling above it)
    with straight stripes across the view: lines of constant ``z``.

    A rectilinear picture draws each stripe as a horizontal straight line at
    ``v = cy - f · height / z`` reaching across the whole frame, the kind of long
    line that crosses the top or bottom margin of a wide shot.

    Parameters
    ----------
    height : float
        ``y`` of the plane (non-zero): negative for a floor, positive for a ceiling.
    lines : tuple of float
        ``z`` of each stripe's centre line (> 0).
    line_width : float
        Width of the stripes along z, world units (> 0).
    colour, line_colour : tuple of float
        RGB in [0, 1] of the plane and its stripes.
    """

    height: float
    lines: tuple[float, ...] = (1.5, 2.0, 3.0)
    line_width: float = 0.04
    colour: tuple[float, float, float] = (0.80, 0.78, 0.72)
    line_colour: tuple[float, float, float] = (0.08, 0.08, 0.10)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lines", tuple(float(z) for z in self.lines))
        if not (math.isfinite(self.height) and self.height != 0 and self.line_width > 0
                and all(z > 0 for z in self.lines)):
            raise InvalidArgumentError("plank needs a non-zero height, line_width > 0 and "
                                       "stripes at z > 0")

    def shade(self, z: F64) -> F64:
        """Colour of plane points at depths ``z`` (any shape), shape ``z.shape + (3,)``."""
        out = np.empty((*z.shape, 3))
        out[...] = self.colour
        half = self.line_width / 2.0
        for zl in self.lines:
            out[np.abs(z - zl) <= half] = self.line_colour
        return out


@dataclass(frozen=True)
class Render:
    """A rendered picture.

    Attributes
    ----------
    image : numpy.ndarray, shape (H, W, 3)
        RGB (not BGR), uint8 or uint16.
    coverage : numpy.ndarray of float32, shape (N, H, W), or None
        Fraction of each pixel's rays whose first hit is sphere ``n``.
    """

    image: NDArray
    coverage: NDArray[np.float32] | None


@dataclass(frozen=True)
class Scene:
    """Spheres in front of a wall, and the colour of rays that hit nothing.

    Parameters
    ----------
    spheres : sequence of Sphere
        Drawn in front of the wall (nearest hit wins).
    wall : Wall or None
        The background plane; None for none.
    sky : tuple of float
        RGB of rays that hit nothing.
    shaded : bool
        Lambert-shade the spheres (light from the upper left, behind the
        camera) instead of flat colours.
    planks : sequence of Plank
        Floors and ceilings with straight stripes (nearest hit wins, as for spheres).
    """

    spheres: tuple[Sphere, ...] = ()
    wall: Wall | None = field(default_factory=Wall)
    sky: tuple[float, float, float] = (0.55, 0.70, 0.90)
    shaded: bool = False
    planks: tuple[Plank, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "spheres", tuple(self.spheres))
        object.__setattr__(self, "planks", tuple(self.planks))

    def render(
        self,
        width: int,
        height: int,
        hfov_deg: float,
        *,
        yaw_deg: float = 0.0,
        ss: int = 2,
        dtype: type = np.uint8,
        coverage: bool = False,
    ) -> Render:
        """Ray-trace a rectilinear picture.

        Parameters
        ----------
        width, height : int
            Picture size in pixels.
        hfov_deg : float
            Horizontal field of view, degrees, in (0, 180).
        yaw_deg : float
            Pan of the camera about the vertical axis, degrees (positive right).
        ss : int
            Supersampling: ``ss × ss`` rays per pixel (1 = one ray at the centre).
        dtype : numpy dtype
            ``np.uint8`` or ``np.uint16``.
        coverage : bool
            Also return per-sphere coverage.

        Returns
        -------
        Render
            The RGB picture and, if asked, the coverage maps.
        """
        if width < 1 or height < 1 or int(width) != width or int(height) != height:
            raise InvalidArgumentError(f"render size {width}x{height} must be positive integers")
        if not (0.0 < hfov_deg < 180.0):
            raise InvalidArgumentError(f"hfov {hfov_deg!r} must lie in (0, 180) degrees")
        if ss < 1:
            raise InvalidArgumentError(f"supersampling {ss!r} must be at least 1")
        dt = np.dtype(dtype)
        if dt not in (np.uint8, np.uint16):
            raise InvalidArgumentError(f"render dtype {dt} is not uint8 or uint16")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        n_sph = len(self.spheres)
        acc = np.zeros((height, width, 3))
        cov = np.zeros((n_sph, height, width), dtype=np.float32) if coverage else None
        yaw = math.radians(yaw_deg)
        cos_y, sin_y = math.cos(yaw), math.sin(yaw)
        rows = max(1, _CHUNK_RAYS // (width * ss * ss))
        for r0 in range(0, height, rows):
            r1 = min(height, r0 + rows)
            # Sub-pixel sample positions of rows r0..r1: shape (h, ss, W, ss).
            v = (np.arange(r0, r1)[:, None] + offs[None, :])[:, :, None, None]
            u = (np.arange(width)[:, None] + offs[None, :])[None, None, :, :]
            xc = np.broadcast_to((u - cx) / f, (r1 - r0, ss, width, ss))
            yc = np.broadcast_to(-(v - cy) / f, (r1 - r0, ss, width, ss))
            # Camera ray (xc, yc, 1) turned by the yaw about the world y axis.
            dx = xc * cos_y + sin_y
            dz = -xc * sin_y + cos_y
            dy = yc
            colour, hit_id = self._trace(dx, dy, dz)
            acc[r0:r1] = colour.mean(axis=(1, 3))
            if cov is not None:
                for n in range(n_sph):
                    cov[n, r0:r1] = (hit_id == n).mean(axis=(1, 3))
        top = float(np.iinfo(dt).max)
        img = np.clip(np.rint(acc * top), 0, top).astype(dt)
        return Render(img, cov)

    def _trace(self, dx: F64, dy: F64, dz: F64) -> tuple[F64, NDArray[np.int16]]:
        """Colour and first-hit sphere index (-1 none) of rays from the origin."""
        norm = np.sqrt(dx * dx + dy * dy + dz * dz)
        dx, dy, dz = dx / norm, dy / norm, dz / norm
        best = np.full(dx.shape, np.inf)
        hit = np.full(dx.shape, -1, dtype=np.int16)
        for n, s in enumerate(self.spheres):
            cx, cy, cz = s.centre
            # |t d - c|² = r² with |d| = 1: t² - 2 t (d·c) + |c|² - r² = 0.
            b = dx * cx + dy * cy + dz * cz
            disc = b * b - (cx * cx + cy * cy + cz * cz - s.radius * s.radius)
            ok = disc >= 0
            t = np.where(ok, b - np.sqrt(np.where(ok, disc, 0.0)), np.inf)
            near = ok & (t > 0) & (t < best)
            best = np.where(near, t, best)
            hit[near] = n
        out = np.empty((*dx.shape, 3))
        out[...] = self.sky
        tw = np.full(dx.shape, np.inf)
        if self.wall is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                tw = np.where(dz > 1e-12, self.wall.z / dz, np.inf)
        # Planks: the nearest plane hit in front of the wall and of every sphere.
        plank_t = np.full(dx.shape, np.inf)
        plank_id = np.full(dx.shape, -1, dtype=np.int16)
        for n, pl in enumerate(self.planks):
            with np.errstate(divide="ignore", invalid="ignore"):
                tp = np.where(dy * pl.height > 1e-12, pl.height / dy, np.inf)
            near = (tp < plank_t) & (tp < tw) & (tp < best)
            plank_t = np.where(near, tp, plank_t)
            plank_id[near] = n
        if self.planks:
            hit[plank_id >= 0] = -1  # the plank hides the sphere behind it
        if self.wall is not None:
            on = np.isfinite(tw) & (hit < 0) & (plank_id < 0)
            if np.any(on):
                out[on] = self.wall.shade(dx[on] * tw[on], dy[on] * tw[on])
        for n, pl in enumerate(self.planks):
            m = plank_id == n
            if np.any(m):
                out[m] = pl.shade(dz[m] * plank_t[m])
        for n, s in enumerate(self.spheres):
            m = hit == n
            if not np.any(m):
                continue
            col = np.asarray(s.colour)
            if self.shaded:
                t = best[m]
                nx = (dx[m] * t - s.centre[0]) / s.radius
                ny = (dy[m] * t - s.centre[1]) / s.radius
                nz = (dz[m] * t - s.centre[2]) / s.radius
                lx, ly, lz = -0.45, 0.6, -0.66  # unit vector towards the light
                lam = np.clip(nx * lx + ny * ly + nz * lz, 0.0, 1.0)
                out[m] = col * (0.35 + 0.65 * lam)[:, None]
            else:
                out[m] = col
        return out, hit


#: Distinct flat colours of the default spheres (RGB).
_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.90, 0.15, 0.15),
    (0.15, 0.65, 0.20),
    (0.15, 0.30, 0.90),
    (0.95, 0.75, 0.10),
    (0.75, 0.20, 0.80),
    (0.10, 0.75, 0.80),
    (0.95, 0.50, 0.10),
    (0.45, 0.30, 0.15),
    (0.20, 0.20, 0.20),
)


def default_scene(
    *,
    directions: Sequence[tuple[float, float]] | None = None,
    distance: float = 3.0,
    radius: float = 0.3,
    wall: Wall | None = None,
    shaded: bool = False,
) -> Scene:
    """Spheres spread over a 16:9 picture of 120° horizontal field of view.

    Parameters
    ----------
    directions : sequence of (azimuth, elevation) in degrees, optional
        Where the sphere centres are seen; default one on the axis, two on the
        horizontal near the left/right margins, four towards the corners and
        two near the top/bottom margins (asymmetric, so flips show). All stay
        inside a 16:9 frame at 120° hfov.
    distance : float
        Distance of every sphere centre from the camera.
    radius : float
        Sphere radius (0.3 at distance 3: about 5.7° angular radius).
    wall : Wall, optional
        Background plane (default :class:`Wall` with checker and lines).
    shaded : bool
        Lambert shading instead of flat colours.

    Returns
    -------
    Scene
    """
    if directions is None:
        directions = ((0.0, 0.0), (-43.0, 2.0), (41.0, -3.0), (-35.0, 19.0), (36.0, 17.0),
                      (-34.0, -18.0), (33.0, -19.0), (4.0, 22.0), (-5.0, -21.0))
    spheres = tuple(
        Sphere.at_direction(az, el, distance, radius, _COLOURS[i % len(_COLOURS)])
        for i, (az, el) in enumerate(directions)
    )
    return Scene(spheres, Wall() if wall is None else wall, shaded=shaded)
