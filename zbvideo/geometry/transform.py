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

import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.framing import fill_zoom, fit_zoom, fit_zoom_at, hfov_zoom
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

    def narrowed_to(self, aspect: float) -> Crop:
        """This rectangle narrowed about its centre to ``width / height = aspect`` (> 0).

        Returns ``self`` when the aspect already matches (to 1e-9 relative).
        """
        have = self.width / self.height
        if aspect > have * (1 + 1e-9):
            h = self.width / aspect
            return Crop(self.x, self.y + (self.height - h) / 2.0, self.width, h)
        if aspect < have * (1 - 1e-9):
            w = self.height * aspect
            return Crop(self.x + (self.width - w) / 2.0, self.y, w, self.height)
        return self


@dataclass(frozen=True)
class ViewTransform:
    """Zorin–Barr correction of one perspective picture.

    The class is somewhat over 300 lines because it is the one place where an
    output pixel's source is derived (validation, the three parametrisations of
    step 3 — Equation 1, lens, profile — and the maps both ways share its fields);
    splitting the maps apart would scatter that one derivation. The framings'
    zoom searches are functions in :mod:`~zbvideo.geometry.framing`.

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
        object.__setattr__(self, "view", crop.narrowed_to(size[0] / size[1]))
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
        """The zoom of this framing (the searches are :mod:`~zbvideo.geometry.framing`)."""
        if self.framing is Framing.CORNERS:
            return 1.0
        if self.framing is Framing.FILL:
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

            try:
                return fill_zoom(shown)
            except GeometryError as exc:
                src = None if self.lens is None else self.lens.source
                given = (f"the lens (focal length, distortion) of {src}" if src
                         and src != "lens" else "the camera and lens values")
                raise GeometryError(f"{exc.message}: with {given}, some output pixels show "
                                    "no input pixel at any zoom; check them, or give "
                                    "--framing corners or fit",
                                    filename=src if src and src != "lens" else None) from None
        if self.framing is Framing.HFOV:
            return hfov_zoom(self.camera, self._forward_plane)
        return fit_zoom(self.camera, self._forward_plane)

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
            Fit framing without a lens or profile is searched for all λ at once
            (:func:`~zbvideo.geometry.framing.fit_zoom_at`), on the few boundary samples
            that can be extreme, instead of one transformation's search per λ.
        """
        lams = np.asarray(lams, dtype=np.float64).reshape(-1)
        if self.framing is Framing.CORNERS:
            return np.full(lams.shape, 1.0 / self.zoom_scale)
        if self.framing is not Framing.FIT or self.lens is not None or self.profile is not None:
            return np.array([replace(self, lam=LambdaField.constant(float(v))).zoom
                             for v in lams])
        return fit_zoom_at(self.camera, lams) / self.zoom_scale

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

