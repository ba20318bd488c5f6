"""Typed settings of a correction, independent of any file.

:class:`Correction` gathers what the user chose (how the focal length is given,
λ or the trade-off μ, the radial profile, framing, output size, crop,
interpolation). It is resolved against a picture's size with
:meth:`Correction.transform`, which gives the pure
:class:`~zbvideo.geometry.transform.ViewTransform`; grids are built from that.
Everything that needs the picture's field of view is resolved there, once:
λ chosen from μ (:func:`~zbvideo.geometry.tradeoff.lambda_for_camera`) and
the numerically optimal radial profile
(:func:`~zbvideo.geometry.optimal.optimal_profile`, cached per ``(R, μ)``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import RemapGrid
from zbvideo.geometry.lens import Calibration
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Crop, Framing, ViewTransform
from zbvideo.limits import check_job_size
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp, remap_plane

if TYPE_CHECKING:
    from zbvideo.geometry.optimal import RadialProfile

__all__ = ["DEFAULT_INTERP", "DEFAULT_LAMBDA", "MAX_ZOOM", "Correction", "Profile",
           "correct_image", "optimal_profile_cached", "parse_size"]

#: λ when none is given: the stereographic (direct-view) correction of the paper's figures.
DEFAULT_LAMBDA = 0.0
#: Interpolation when none is given.
DEFAULT_INTERP = Interp.CUBIC
#: ``zoom`` lies in ``[1/MAX_ZOOM, MAX_ZOOM]`` (beyond, the picture is a dot or one pixel).
MAX_ZOOM = 1000.0


class Profile(StrEnum):
    """The radial map of the correction.

    ``eq1``: Equation 1 of the paper (fast, closed-form inverse). ``optimal``:
    the numerically solved minimax profile for the picture's corner radius and
    μ (:func:`~zbvideo.geometry.optimal.optimal_profile`; needs μ, solving
    takes seconds to about a minute per field of view and μ).
    """

    EQ1 = "eq1"
    OPTIMAL = "optimal"


@functools.lru_cache(maxsize=32)
def optimal_profile_cached(R: float, mu: float) -> RadialProfile:
    """:func:`~zbvideo.geometry.optimal.optimal_profile`, solved once per ``(R, μ)`` per process.

    Parameters
    ----------
    R : float
        Boundary radius ``tan Θ`` (the picture's corner radius, focal units).
    mu : float
        μ in [0, 1].

    Returns
    -------
    RadialProfile
        Monotone, ``ρ(R) = 1``; Equation 1 at its best λ when nothing beats it.
    """
    from zbvideo.geometry.optimal import optimal_profile

    return optimal_profile(R, mu)


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``"WxH"`` into two positive integers."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InvalidArgumentError(f"size {text!r} is not WxH in pixels (e.g. 1920x1080)") from None
    if w < 1 or h < 1:
        raise InvalidArgumentError(f"size {text!r} must be positive")
    return w, h


@dataclass(frozen=True)
class Correction:
    """Everything that defines a correction, before a picture is seen.

    Parameters
    ----------
    camera : CameraSpec
        How the input's focal length is given.
    lam : LambdaField
        λ, constant or per direction.
    framing : Framing, optional
        How the corrected picture fills the output. Default (None): ``corners``
        without a lens, ``fill`` with one (:attr:`effective_framing`), so that no
        output pixel is empty either way.
    out_size : tuple of int, optional
        Output ``(width, height)``; default the crop's or the input's size.
    crop : Crop, optional
        Region of the corrected picture to output.
    zoom : float
        Extra magnification on top of the framing.
    interp : Interp
        Interpolation kernel.
    lens : Calibration, optional
        The input's real lens (``--lens FILE``); the focal length then comes
        from the calibration and ``camera`` must not set one.
    mu : float, optional
        The trade-off μ in [0, 1] (``--mu``): λ is then chosen, once the camera
        is known, as the minimiser of ``μ𝓚 + (1-μ)𝓓`` (sup norms) for the
        picture, and ``lam`` must stay at its default.
    profile : Profile
        ``eq1`` (default) or ``optimal`` (needs ``mu``; not with ``lens``).
    """

    camera: CameraSpec = field(default_factory=CameraSpec)
    lam: LambdaField = field(default_factory=lambda: LambdaField.constant(DEFAULT_LAMBDA))
    framing: Framing | None = None
    out_size: tuple[int, int] | None = None
    crop: Crop | None = None
    zoom: float = 1.0
    interp: Interp = DEFAULT_INTERP
    lens: Calibration | None = None
    mu: float | None = None
    profile: Profile = Profile.EQ1

    def __post_init__(self) -> None:
        zoom = self.zoom
        if not (isinstance(zoom, (int, float)) and math.isfinite(zoom)
                and 1.0 / MAX_ZOOM <= zoom <= MAX_ZOOM):
            raise InvalidArgumentError(
                f"--zoom {zoom!r} is outside [{1 / MAX_ZOOM:g}, {MAX_ZOOM:g}]: give a "
                "magnification such as 0.5 (smaller) or 2 (larger)")
        if self.lens is not None and self.camera.is_set:
            raise InvalidArgumentError(
                "--lens gives the focal length from the calibration: drop --hfov/--vfov/--dfov/"
                "--focal-mm/--focal-px"
            )
        try:
            object.__setattr__(self, "profile", Profile(self.profile))
        except ValueError:
            raise InvalidArgumentError(
                f"profile {self.profile!r} is not one of {', '.join(p.value for p in Profile)}"
            ) from None
        if self.mu is not None:
            mu = float(self.mu)
            if not (math.isfinite(mu) and 0.0 <= mu <= 1.0):
                raise InvalidArgumentError(f"--mu {self.mu!r} is outside [0, 1]: give a value "
                                           "from 0 (keep shapes) to 1 (keep lines)")
            object.__setattr__(self, "mu", mu)
            if self.lam != LambdaField.constant(DEFAULT_LAMBDA):
                raise InvalidArgumentError(
                    "--mu chooses λ: give either --mu or --lambda/--lambda-at, not both")
        if self.profile is Profile.OPTIMAL:
            if self.mu is None:
                raise InvalidArgumentError(
                    "--profile optimal is the minimax map for a trade-off: give --mu M as well")
            if self.lens is not None:
                raise InvalidArgumentError(
                    "--profile optimal is defined for perspective pictures: it cannot be "
                    "combined with --lens (use --profile eq1)")

    @property
    def effective_framing(self) -> Framing:
        """The framing used: the one given, else ``fill`` with a lens and ``corners`` without.

        With a real lens, ``corners`` pins only the farthest corner's ray: the
        corrected outline of a barrel lens bows inwards between its corners and
        leaves the output's edges empty (29 % of the pixels for a strong fisheye
        at λ = 1); ``fill`` magnifies just enough to cover them. Without a lens the
        two agree on a centred picture, and ``corners`` stays the default.
        """
        if self.framing is not None:
            return self.framing
        return Framing.CORNERS if self.lens is None else Framing.FILL

    def with_camera(self, camera: CameraSpec) -> Correction:
        """A copy with another camera spec."""
        return replace(self, camera=camera)

    def output_size(self, width: int, height: int) -> tuple[int, int]:
        """The output ``(width, height)`` for a ``width × height`` input (pixels).

        ``out_size`` when given, else the crop's size rounded, else the input's
        (as :class:`~zbvideo.geometry.transform.ViewTransform` resolves it).
        """
        if self.out_size is not None:
            return int(self.out_size[0]), int(self.out_size[1])
        if self.crop is not None:
            return max(1, round(self.crop.width)), max(1, round(self.crop.height))
        return int(width), int(height)

    def check_size(self, width: int, height: int, **memory: Any) -> None:
        """Refuse the job for a ``width × height`` input before anything is built.

        The crop must overlap the corrected picture, and the input and output
        must fit OpenCV's remap and the memory available
        (:func:`~zbvideo.limits.check_job_size`, which takes ``memory``'s keywords:
        bytes per pixel, frames held).

        Raises
        ------
        InvalidArgumentError
            Naming the size or the crop and what to do.
        """
        c = self.crop
        if c is not None and (c.x >= width or c.y >= height or c.x + c.width <= 0
                              or c.y + c.height <= 0):
            raise InvalidArgumentError(
                f"--crop {c.x:g},{c.y:g},{c.width:g},{c.height:g} lies wholly outside the "
                f"{width}x{height} corrected picture: give a rectangle that overlaps "
                f"0,0,{width},{height}")
        check_job_size((int(width), int(height)), self.output_size(width, height), **memory)

    def transform(self, width: int, height: int, pixel_aspect: float = 1.0) -> ViewTransform:
        """Resolve against a picture of ``width × height`` pixels.

        The sizes are checked first (:meth:`check_size`), before any grid.

        Raises
        ------
        GeometryError, InvalidArgumentError
            If the focal length is missing, a value is out of range, the crop
            misses the picture or the pictures are too large (see :meth:`check_size`).
        """
        self.check_size(width, height)
        if self.lens is not None:
            # The calibration knows the pixel aspect; the principal point is its own.
            lens = self.lens.lens_for(width, height)
            lam = self.lam
            if self.mu is not None:
                th = lens.corner_theta()
                if not th < math.pi / 2:
                    raise GeometryError(
                        f"the lens's picture reaches {math.degrees(2 * th):.1f}° across: only "
                        "λ = 0 is defined there, so --mu has nothing to choose; give --lambda 0")
                from zbvideo.geometry.tradeoff import lambda_from_mu

                # Equation 1 maps ray angles here: its disc is R = tan of the corner ray's angle.
                lam = LambdaField.constant(lambda_from_mu(self.mu, math.tan(th)))
            return ViewTransform(lens.camera(), lam, self.effective_framing, self.out_size,
                                 self.crop, self.zoom, lens=lens)
        cam = self.camera.resolve(width, height, pixel_aspect)
        R = cam.corner_radius()
        if self.profile is Profile.OPTIMAL:
            assert self.mu is not None
            prof = optimal_profile_cached(R, self.mu)
            return ViewTransform(cam, LambdaField.constant(prof.lam), self.effective_framing,
                                 self.out_size, self.crop, self.zoom, profile=prof)
        lam = self.lam
        if self.mu is not None:
            from zbvideo.geometry.tradeoff import lambda_for_camera

            lam = LambdaField.constant(lambda_for_camera(self.mu, cam))
        return ViewTransform(cam, lam, self.effective_framing, self.out_size, self.crop,
                             self.zoom)

    def describe(self, transform: ViewTransform | None = None) -> dict[str, Any]:
        """JSON-friendly summary of the settings.

        Parameters
        ----------
        transform : ViewTransform, optional
            The transform these settings resolved to: its λ (the one chosen from
            μ) is reported instead of the settings' own.
        """
        lam = self.lam if transform is None else transform.lam
        return {
            "lambda": lam.describe(),
            "mu": self.mu,
            "profile": str(self.profile),
            "framing": str(self.effective_framing),
            "interp": str(self.interp),
            "zoom": self.zoom,
            **({} if self.lens is None else {"lens": self.lens.lens.describe()}),
        }


def correct_image(
    image: NDArray,
    correction: Correction | None = None,
    /,
    **kwargs: Any,
) -> NDArray:
    """Correct one picture held in memory.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W) or (H, W, C)
        Pixels, uint8, uint16 or float32; C = 1, 3 or 4 (the last channel of a
        4-channel image is treated as alpha and is 0 where nothing is shown).
    correction : Correction, optional
        The settings; or give them as keyword arguments instead: ``hfov``,
        ``vfov``, ``dfov``, ``focal_px`` (numbers), ``lam`` (number or
        ``LambdaField``), ``framing``, ``interp`` (names), ``out_size``, ``crop``,
        ``lens`` (a calibration file path or a
        :class:`~zbvideo.geometry.lens.Calibration`) with ``lens_model``, ``mu``
        (λ chosen for the picture) and ``profile`` (``"eq1"`` or ``"optimal"``).

    Returns
    -------
    numpy.ndarray
        The corrected picture, same dtype and channels, shape of the output size.

    Examples
    --------
    >>> import numpy as np, zbvideo
    >>> img = np.zeros((480, 640, 3), np.uint8)
    >>> zbvideo.correct_image(img, hfov=120, lam=0.0).shape
    (480, 640, 3)
    """
    if correction is None:
        correction = correction_from_kwargs(**kwargs)
    elif kwargs:
        raise InvalidArgumentError("give either a Correction or keyword settings, not both")
    if image.ndim not in (2, 3) or image.size == 0:
        raise InvalidArgumentError(f"image of shape {image.shape} is not an H×W or H×W×C picture")
    h, w = image.shape[:2]
    grid = build_grid(correction.transform(w, h))
    return apply_grid(image, grid, correction.interp)


def apply_grid(image: NDArray, grid: RemapGrid, interp: Interp) -> NDArray:
    """Remap an interleaved picture (all channels share one full-resolution grid)."""
    return remap_plane(np.ascontiguousarray(image), grid, interp, fill=0)


def correction_from_kwargs(**kwargs: Any) -> Correction:
    """Build a :class:`Correction` from plain keyword values (see :func:`correct_image`)."""
    cam_keys = {"hfov", "vfov", "dfov", "focal_mm", "sensor_mm", "focal_px", "focal_35mm",
                "principal", "pixel_aspect"}
    cam = CameraSpec(**{k: kwargs.pop(k) for k in list(kwargs) if k in cam_keys})
    out: dict[str, Any] = {"camera": cam}
    if "lam" in kwargs:
        lam = kwargs.pop("lam")
        out["lam"] = lam if isinstance(lam, LambdaField) else LambdaField.constant(float(lam))
    if "framing" in kwargs:
        fr = kwargs.pop("framing")
        try:
            out["framing"] = Framing(fr)
        except ValueError:
            raise InvalidArgumentError(
                f"framing {fr!r} is not one of {', '.join(f.value for f in Framing)}"
            ) from None
    if "interp" in kwargs:
        out["interp"] = Interp.parse(str(kwargs.pop("interp")))
    for k in ("out_size", "crop", "zoom", "mu", "profile"):
        if k in kwargs:
            out[k] = kwargs.pop(k)
    if "lens" in kwargs:
        lens = kwargs.pop("lens")
        if lens is not None and not isinstance(lens, Calibration):
            from zbvideo.io.calibration import load_calibration

            lens = load_calibration(lens, kwargs.pop("lens_model", None))
        out["lens"] = lens
    if kwargs:
        raise InvalidArgumentError(f"unknown correction setting(s): {', '.join(sorted(kwargs))}")
    return Correction(**out)

