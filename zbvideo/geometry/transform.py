"""The full viewing transformation of a picture: camera + λ field + framing.

An output pixel goes through these steps (all pixel-centre coordinates):

1. output pixel ``(i, j)`` → *canvas* pixel ``(p, q)``. The canvas is the
   whole corrected picture at the input's size; the output shows a crop
   rectangle of it (default: all of it) scaled to the output size.
2. canvas pixel → picture-plane vector ``ρ⃗ = (zoom/R) · ((p-cx)/fx, (q-cy)/fy)``,
   so that ρ = 1 at the input's farthest corner when ``zoom = 1``. The framing
   chooses ``zoom``.
3. ``r = ρ⁻¹(ρ; λ(ψ))`` (Equation 1 inverted), ψ = φ: the source lies on the
   same ray from the principal point, at plane radius ``r``.
4. back to input pixels: ``u = cx + fx · x``, ``v = cy + fy · y``.

With λ = 1, corner framing and the output at the input's size, the map is the
identity.

With a real lens (:class:`~zbvideo.geometry.lens.Lens`, field ``lens``) the
canvas keeps the lens's camera matrix, Θ is the angle of the ray that the lens
sends through the picture's farthest corner, and steps 3–4 become: ``θ =
ρ⁻¹(ρ; λ(ψ), Θ)`` in angle form (so fisheyes reaching 180° work with λ = 0),
then the lens projects the ray (θ, ψ) to the input pixel. Lens undistortion
and the Zorin–Barr transform are thus one map, applied in one resampling.

With a radial ``profile`` (:class:`~zbvideo.geometry.optimal.RadialProfile`,
e.g. the numerically optimal minimax map) in place of Equation 1, step 3 is
``r = profile.inverse(ρ)``; the profile keeps ``ρ(R) = 1`` at the same
corner, so the framings are unchanged. Perspective pictures only (no lens).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.lens import Lens
from zbvideo.geometry.projection import (
    LambdaField,
    check_lambda,
    inverse_r,
    inverse_theta,
    rho_of_r,
    rho_of_theta,
)

if TYPE_CHECKING:
    from zbvideo.geometry.optimal import RadialProfile

__all__ = ["Crop", "Framing", "ViewTransform"]

F64 = NDArray[np.float64]

#: Input boundary samples per side used to find the ``fit`` zoom.
_FIT_SAMPLES = 4097

#: Largest λ for which :meth:`ViewTransform.zoom_at` searches only the samples that can be
#: extreme (:func:`_fit_candidates`); above it, every sample.
_FIT_LAM_HI = 1.0 - 2.0**-10


class Framing(StrEnum):
    """How the corrected picture is scaled into the output frame.

    ``corners``: the paper's boundary condition, ρ(R) = 1 at the picture's
    farthest corner from the principal point; no output pixel is empty. With a
    centred principal point all four output corners are the input corners; off
    centre only the farthest one is, the nearer ones show points inside the input.
    ``fit``: the whole input stays visible (empty margins where needed).
    ``hfov``: the input's left and right edges (through the principal point)
    land on the output's edges: the horizontal field of view is kept.
    ``fill``: the widest view in which no output pixel is empty. With a real
    lens, ``corners`` pins only the farthest corner's ray and leaves parts of
    the edges empty (a barrel lens's outline, corrected, bows inwards between
    its corners); ``fill`` magnifies just enough to cover them.
    """

    CORNERS = "corners"
    FIT = "fit"
    HFOV = "hfov"
    FILL = "fill"


@dataclass(frozen=True)
class Crop:
    """A rectangle of the corrected picture, in pixel-edge coordinates of the canvas.

    Parameters
    ----------
    x, y : float
        Left and top edge (0 is the canvas's left/top edge).
    width, height : float
        Size in canvas pixels (> 0).
    """

    x: float
    y: float
    width: float
    height: float

    def __post_init__(self) -> None:
        vals = (self.x, self.y, self.width, self.height)
        if not all(math.isfinite(v) for v in vals) or self.width <= 0 or self.height <= 0:
            raise InvalidArgumentError(
                f"crop {self.x},{self.y},{self.width},{self.height} needs finite X,Y and W,H > 0"
            )

    @classmethod
    def parse(cls, text: str) -> Crop:
        """Parse ``"X,Y,W,H"`` (canvas pixels)."""
        try:
            x, y, w, h = (float(v) for v in text.split(","))
        except ValueError:
            raise InvalidArgumentError(
                f"--crop {text!r} is not X,Y,W,H in pixels (e.g. 100,50,640,480)"
            ) from None
        return cls(x, y, w, h)


@functools.lru_cache(maxsize=16)
def _fit_boundary(cam: Camera) -> tuple[F64, F64, F64]:
    """The input's boundary samples of fit framing and their plane radii (made once per camera:
    a λ keyframe schedule makes a fit transformation at ~100 λ).

    Returns
    -------
    x, y, r : numpy.ndarray of float64, shape (4 · _FIT_SAMPLES,)
        Points along the four picture edges (pixel edges, focal units, clockwise from the
        top-left corner) and ``np.hypot(x, y)``; read-only.
    """
    (left, top), (right, _), (_, bottom), _ = cam.corners_xy()
    s = np.linspace(0.0, 1.0, _FIT_SAMPLES)
    bx = np.concatenate([left + (right - left) * s, np.full_like(s, right),
                         right - (right - left) * s, np.full_like(s, left)])
    by = np.concatenate([np.full_like(s, top), top + (bottom - top) * s,
                         np.full_like(s, bottom), bottom - (bottom - top) * s])
    br = np.hypot(bx, by)
    for a in (bx, by, br):
        a.setflags(write=False)
    return bx, by, br


@functools.lru_cache(maxsize=16)
def _fit_candidates(cam: Camera) -> tuple[NDArray[np.intp], ...]:
    """The boundary samples of fit framing that can give its zoom at some λ in
    ``[0, _FIT_LAM_HI]``.

    Returns
    -------
    tuple of numpy.ndarray of intp
        Indices into :func:`_fit_boundary`'s samples, for the four extremes the zoom takes:
        largest image x (samples with x > 0), smallest x (x < 0), largest y, smallest y.

    Notes
    -----
    A sample's image ``x ρ(r; λ)/r`` is linear in λ (Equation 1 is), so a sample whose
    image lies below another's at λ = 0 and at ``_FIT_LAM_HI``, by more than any rounding
    (1e-9 relative), lies below it at every λ between and is never the extreme: it is left
    out (tested against the extremes at nine λ). The extremes over the rest are the same
    floats as over all samples. (At λ = 1 the images of a whole edge coincide up to
    rounding: λ closer to 1 takes every sample.)
    """
    bx, by, br = _fit_boundary(cam)
    R = cam.corner_radius()
    ends = []
    for lam in (0.0, _FIT_LAM_HI):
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


@dataclass(frozen=True)
class ViewTransform:
    """Zorin–Barr correction of one perspective picture.

    Parameters
    ----------
    camera : Camera
        Intrinsics of the input picture.
    lam : LambdaField
        λ, constant or per direction (paper §5.4).
    framing : Framing
        How the corrected picture fills the output.
    out_size : tuple of int, optional
        Output ``(width, height)``; defaults to the crop's size (rounded), or
        the input's size. When its aspect differs from the crop's, the crop is
        narrowed about its centre to the output's aspect (no stretching, no
        empty margin).
    crop : Crop, optional
        Region of the corrected picture to show (the paper's "zooming of parts
        of a wide-angle picture").
    zoom_scale : float
        Extra magnification on top of the framing (> 1 magnifies).
    lens : Lens, optional
        The input's real lens at the picture's size (``camera`` must then be
        ``lens.camera()``); None for an ideal perspective picture.
    profile : RadialProfile, optional
        A radial map ``ρ(r)`` used instead of Equation 1 (``lam`` is then only
        reported; it must be constant). Its ``R`` must be the camera's corner
        radius; not with ``lens``.
    """

    camera: Camera
    lam: LambdaField
    framing: Framing = Framing.CORNERS
    out_size: tuple[int, int] | None = None
    crop: Crop | None = None
    zoom_scale: float = 1.0
    lens: Lens | None = None
    profile: RadialProfile | None = None
    zoom: float = field(init=False)
    view: Crop = field(init=False)
    _theta_max: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        cam = self.camera
        if self.lens is None:
            object.__setattr__(self, "_theta_max", math.atan(self.R))
        else:
            if self.lens.camera() != cam:
                raise GeometryError(
                    f"{self.lens.source}: the lens is for a {self.lens.width}x{self.lens.height} "
                    f"picture with its own camera matrix, not the given camera: use "
                    "lens.at_size(w, h) and lens.camera()"
                )
            object.__setattr__(self, "_theta_max", self.lens.corner_theta())
        if self.profile is not None:
            if self.lens is not None:
                raise GeometryError("a radial profile replaces Equation 1 for perspective "
                                    "pictures only; it cannot be combined with a lens")
            if not self.lam.is_constant:
                raise GeometryError("a radial profile is one map for every direction: λ must "
                                    "be constant")
            if not math.isclose(self.profile.R, self.R, rel_tol=1e-12):
                raise GeometryError(f"the radial profile is for a corner radius "
                                    f"{self.profile.R:.12g}, the picture's is {self.R:.12g}")
        if not (math.isfinite(self.zoom_scale) and self.zoom_scale > 0):
            raise InvalidArgumentError(f"zoom {self.zoom_scale!r} must be a positive number")
        check_lambda(np.asarray(self.lam.values), self.theta_max)
        crop = self.crop or Crop(0.0, 0.0, float(cam.width), float(cam.height))
        if self.out_size is None:
            size = (max(1, round(crop.width)), max(1, round(crop.height)))
        else:
            size = (int(self.out_size[0]), int(self.out_size[1]))
            if size[0] < 1 or size[1] < 1 or size != tuple(self.out_size):
                raise InvalidArgumentError(
                    f"output size {self.out_size} must be two positive integers"
                )
        object.__setattr__(self, "out_size", size)
        # Narrow the crop to the output's aspect (pixel shape stays the canvas's).
        want = size[0] / size[1]
        have = crop.width / crop.height
        if want > have * (1 + 1e-9):
            h = crop.width / want
            crop = Crop(crop.x, crop.y + (crop.height - h) / 2.0, crop.width, h)
        elif want < have * (1 - 1e-9):
            w = crop.height * want
            crop = Crop(crop.x + (crop.width - w) / 2.0, crop.y, w, crop.height)
        object.__setattr__(self, "view", crop)
        object.__setattr__(self, "zoom", self._framing_zoom() / self.zoom_scale)

    # -- derived geometry --------------------------------------------------------------
    @property
    def R(self) -> float:
        """Boundary radius ``R = tan Θ`` (the input's farthest corner)."""
        return self.camera.corner_radius()

    @property
    def theta_max(self) -> float:
        """Θ in radians (with a lens: the angle of its farthest corner's ray, may be ≥ 90°)."""
        return self._theta_max

    @property
    def width(self) -> int:
        """Output width in pixels."""
        assert self.out_size is not None
        return self.out_size[0]

    @property
    def height(self) -> int:
        """Output height in pixels."""
        assert self.out_size is not None
        return self.out_size[1]

    def _forward_plane(self, x: F64, y: F64, r: F64 | None = None) -> tuple[F64, F64]:
        """Plane point ``(x, y)`` (focal units, y down) → picture vector ``ρ⃗`` (ρ(R)=1).

        ``r``, if given, is ``np.hypot(x, y)`` (made once for points used again).
        """
        if self.lens is not None:
            return self._forward_plane_lens(x, y)
        if r is None:
            r = np.hypot(x, y)
        if self.profile is not None:
            rho = self.profile.rho(r)
        else:
            # A constant λ needs no directions (the same value, bit for bit: an elementwise
            # product either way); fit framing evaluates this on 16k boundary samples.
            lam = (self.lam.values[0] if self.lam.is_constant
                   else self.lam(np.arctan2(-y, x)))
            rho = rho_of_r(r, lam, self.R)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(r > 0, rho / r, 0.0)
        return x * s, y * s

    def _forward_plane_lens(self, x: F64, y: F64) -> tuple[F64, F64]:
        """Lens case: input pixel ``(cx + fx·x, cy + fy·y)`` → its ray → ``ρ⃗``."""
        cam = self.camera
        assert self.lens is not None
        theta, c, s = self.lens.unproject(cam.cx + cam.fx * np.asarray(x),
                                          cam.cy + cam.fy * np.asarray(y))
        lam = self.lam(np.arctan2(-s, c))
        rho = rho_of_theta(theta, lam, self.theta_max)
        return rho * c, rho * s

    def _framing_zoom(self) -> float:
        cam = self.camera
        (left, top), (right, _), (_, bottom), _ = cam.corners_xy()
        R = self.R
        if self.framing is Framing.CORNERS:
            return 1.0
        if self.framing is Framing.FILL:
            return self._fill_zoom()
        if self.framing is Framing.HFOV:
            ex, ey = np.array([right, left]), np.zeros(2)
            px, _ = self._forward_plane(ex, ey)
            # ρ⃗ = zoom·c/R must put each edge image on the canvas edge c = edge.
            return float(max(R * px[0] / right, R * px[1] / left))
        # FIT: every boundary point's image must stay inside the canvas rectangle.
        bx, by, br = _fit_boundary(cam)
        px, py = self._forward_plane(bx, by, br)
        need = [R * px[px > 0].max() / right, R * px[px < 0].min() / left,
                R * py[py > 0].max() / bottom, R * py[py < 0].min() / top]
        return float(max(need))

    def _fill_zoom(self) -> float:
        """Largest zoom at which the output frame's rim (pixel edges) shows the input.

        Each rim pixel's source moves outwards along its ray as the zoom grows
        and the input rectangle is star-shaped about the principal point, so
        "all rim pixels shown" holds on an interval ``(0, z*]``: found by
        bisection (to 1e-10 relative). Interior pixels lie on the same rays
        closer in and are then shown too.
        """
        # The rim at pixel edges, so that each output pixel's footprint is covered.
        xs = np.arange(-0.5, self.width, 0.5)
        ys = np.arange(-0.5, self.height, 0.5)
        rim_y = np.array([-0.5, self.height - 0.5])
        rim_x = np.array([-0.5, self.width - 0.5])

        def shown(z: float) -> bool:
            object.__setattr__(self, "zoom", z)
            u1, _ = self.source_coords(xs, rim_y)
            u2, _ = self.source_coords(rim_x, ys)
            return bool(np.isfinite(u1).all() and np.isfinite(u2).all())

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

    # -- maps ------------------------------------------------------------------------------
    def canvas_coords(self, xs: ArrayLike, ys: ArrayLike) -> tuple[F64, F64]:
        """Output pixel coordinates → canvas pixel coordinates (separable, 1-D each)."""
        xs = np.asarray(xs, dtype=np.float64)
        ys = np.asarray(ys, dtype=np.float64)
        v = self.view
        p = v.x - 0.5 + (xs + 0.5) * (v.width / self.width)
        q = v.y - 0.5 + (ys + 0.5) * (v.height / self.height)
        return p, q

    def output_coords(self, p: ArrayLike, q: ArrayLike) -> tuple[F64, F64]:
        """Canvas pixel coordinates → output pixel coordinates (inverse of the crop)."""
        v = self.view
        i = (np.asarray(p, dtype=np.float64) + 0.5 - v.x) * (self.width / v.width) - 0.5
        j = (np.asarray(q, dtype=np.float64) + 0.5 - v.y) * (self.height / v.height) - 0.5
        return i, j

    def source_coords(self, xs: ArrayLike, ys: ArrayLike) -> tuple[F64, F64]:
        """Exact source position of every output sample of a separable lattice.

        Parameters
        ----------
        xs : array_like, shape (W,)
            Output x positions (pixels, pixel-centre convention; need not be integers).
        ys : array_like, shape (H,)
            Output y positions.

        Returns
        -------
        u, v : numpy.ndarray of float64, shape (H, W)
            Input pixel coordinates; NaN where the output sample shows nothing
            (its ray lies outside the input picture or at/behind 90°).
        """
        cam = self.camera
        p, q = self.canvas_coords(xs, ys)
        k = self.zoom / self.R
        cx_ = ((p - cam.cx) / cam.fx)[None, :]
        cy_ = ((q - cam.cy) / cam.fy)[:, None]
        rho = k * np.hypot(cx_, cy_)
        lam = self.lam(np.arctan2(-cy_, cx_))
        if self.lens is not None:
            theta = inverse_theta(rho, lam, self.theta_max)
            hyp = np.hypot(cx_, cy_)
            with np.errstate(invalid="ignore", divide="ignore"):
                c = np.where(hyp > 0, cx_ / hyp, 1.0)
                s = np.where(hyp > 0, cy_ / hyp, 0.0)
            u, v = self.lens.project(theta, c, s)
            return self._mask_outside(u, v)
        r = self.plane_radius(rho, lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.where(rho > 0, k * r / rho, k / self._drho0(lam))
        u = cam.cx + (p[None, :] - cam.cx) * m
        v = cam.cy + (q[:, None] - cam.cy) * m
        return self._mask_outside(u, v)

    def drho_dtheta0(self, lam: ArrayLike) -> F64:
        """dρ/dθ at θ = 0 of Equation 1: ``λ/tan Θ + (1-λ)/(2 tan(Θ/2))`` (λ = 0 if Θ ≥ 90°)."""
        lam = np.asarray(lam, dtype=np.float64)
        th = self.theta_max
        persp = lam / math.tan(th) if th < math.pi / 2 else np.zeros_like(lam)
        return persp + (1.0 - lam) / (2.0 * math.tan(th / 2.0))

    def plane_radius(self, rho: ArrayLike, lam: ArrayLike) -> F64:
        """The radial inverse ``r = ρ⁻¹(ρ)`` (perspective pictures, no lens).

        Parameters
        ----------
        rho : array_like of float
            Transformed radii (1 at the corner).
        lam : array_like of float
            λ per sample (ignored with a profile).

        Returns
        -------
        numpy.ndarray of float64
            Plane radii ``tan θ``; NaN where nothing is shown (with a profile: ρ > 1,
            beyond the input's corner circle).
        """
        if self.profile is not None:
            return self.profile.inverse(rho)
        return inverse_r(rho, lam, self.R)

    def _drho0(self, lam: ArrayLike) -> F64:
        """ρ'(0): of the profile, or of Equation 1, ``λ/R + (1-λ)/(2 tan(Θ/2))``."""
        if self.profile is not None:
            return np.full(np.shape(lam), float(self.profile.drho(0.0)))
        lam = np.asarray(lam, dtype=np.float64)
        half = math.tan(self.theta_max / 2.0)
        return lam / self.R + (1.0 - lam) / (2.0 * half)

    def _mask_outside(self, u: F64, v: F64) -> tuple[F64, F64]:
        cam = self.camera
        # A small slack keeps pixels whose source is the very edge of the picture.
        eps = 1e-6
        bad = ~((u >= -0.5 - eps) & (u <= cam.width - 0.5 + eps)
                & (v >= -0.5 - eps) & (v <= cam.height - 0.5 + eps))
        if np.any(bad):
            u = np.where(bad, np.nan, u)
            v = np.where(bad, np.nan, v)
        return u, v

    def forward(self, u: ArrayLike, v: ArrayLike) -> tuple[F64, F64]:
        """Input pixel → output pixel (the forward map, elementwise).

        Parameters
        ----------
        u, v : array_like of float
            Input pixel coordinates (any matching shapes).

        Returns
        -------
        i, j : numpy.ndarray of float64
            Output pixel coordinates (may fall outside the output frame).
        """
        cam = self.camera
        x = (np.asarray(u, dtype=np.float64) - cam.cx) / cam.fx
        y = (np.asarray(v, dtype=np.float64) - cam.cy) / cam.fy
        px, py = self._forward_plane(x, y)
        p = cam.cx + cam.fx * px * self.R / self.zoom
        q = cam.cy + cam.fy * py * self.R / self.zoom
        return self.output_coords(p, q)

    def zoom_at(self, lams: ArrayLike) -> F64:
        """The zoom this transformation's framing gives at each of several constant λ.

        Parameters
        ----------
        lams : array_like of float, shape (n,)
            Constant λ values, each valid for the camera.

        Returns
        -------
        numpy.ndarray of float64, shape (n,)
            ``replace(self, lam=LambdaField.constant(λ)).zoom`` for each λ, bit for bit.
            Fit framing without a lens or profile is searched for all λ at once, on the few
            boundary samples that can be extreme (:func:`_fit_candidates`): microseconds
            per λ instead of a transformation's 0.4 ms search at 720p.
        """
        lams = np.asarray(lams, dtype=np.float64).reshape(-1)
        if self.framing is Framing.CORNERS:
            return np.full(lams.shape, 1.0 / self.zoom_scale)
        if self.framing is not Framing.FIT or self.lens is not None or self.profile is not None:
            return np.array([replace(self, lam=LambdaField.constant(float(v))).zoom
                             for v in lams])
        cam = self.camera
        (left, top), (right, _), (_, bottom), _ = cam.corners_xy()
        bx, by, br = _fit_boundary(cam)
        R = self.R
        # The arithmetic of _forward_plane and _framing_zoom, elementwise, on the samples that
        # can be extreme (the same floats: see _fit_candidates); px > 0 exactly where x > 0.
        sides = (bx > 0, bx < 0, by > 0, by < 0)
        out = np.empty(lams.shape)
        near_one = lams > _FIT_LAM_HI
        for part, sets in ((~near_one, _fit_candidates(cam)),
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
            out[part] = np.max(need, axis=0) / self.zoom_scale
        return out

    def describe(self) -> dict[str, object]:
        """A JSON-friendly summary of the geometry."""
        cam = self.camera
        return {
            "input_size": [cam.width, cam.height],
            "output_size": [self.width, self.height],
            "hfov_deg": cam.hfov_deg,
            "vfov_deg": cam.vfov_deg,
            "dfov_deg": cam.dfov_deg,
            "focal_px": [cam.fx, cam.fy],
            "principal_point": [cam.cx, cam.cy],
            "lambda": self.lam.describe(),
            "profile": "eq1" if self.profile is None else {
                "kind": "optimal", "lambda": self.profile.lam,
                "coeffs": list(self.profile.coeffs)},
            "framing": str(self.framing),
            "zoom": self.zoom,
            **({} if self.lens is None else {
                # The lens's true fields of view replace the pinhole ones of its camera matrix.
                **{f"{k}_deg": v for k, v in self.lens.fov_deg().items()},
                "lens": self.lens.describe(),
                "theta_max_deg": math.degrees(self.theta_max),
            }),
        }

