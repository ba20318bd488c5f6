"""The lens-model interface, its registry and the solvers models share.

A :class:`LensModel` maps a ray (angle θ from the optical axis, direction
``(cos ψ, sin ψ)`` in the picture plane) to *normalised distorted*
coordinates ``(xd, yd)`` (pixels = camera matrix applied to them) and back.
An instance holds one set of parameters, already validated, and the edge of
its region of validity (:attr:`~LensModel.theta_limit`, :attr:`~LensModel.rd_limit`).

Every model has a radially symmetric part ``rd(θ)`` (:meth:`~LensModel.radial`);
a model whose pixels depend on θ alone says so with :attr:`~LensModel.is_radial`
and :class:`~zbvideo.geometry.lens.Lens` then works with that profile only.
Models with terms that are not radial (tangential, affine) override the 2-D
maps :meth:`~LensModel.project` and :meth:`~LensModel.unproject`.

The registry maps names (and the aliases calibration files use) to model
classes; the CLI's choices, preset validation and the calibration readers take
their lists from it. A new model is one class decorated with :func:`register`
in a module of :mod:`zbvideo.geometry.lens.models` (every module there is
imported with the package).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from typing import ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zbvideo.errors import GeometryError, InvalidArgumentError

__all__ = [
    "MAX_ITER",
    "R_CAP",
    "LensModel",
    "file_model",
    "file_model_names",
    "fold_limit",
    "model_class",
    "model_names",
    "newton_increasing",
    "register",
    "unregister",
]

F64 = NDArray[np.float64]

#: Iteration cap of the bracketed Newton solvers (bisection alone needs ≤ 53).
MAX_ITER = 60
#: Samples of d rd/dθ used to locate a fold before refining it.
_FOLD_SAMPLES = 20001
#: Largest plane radius ``tan θ`` examined for a perspective-type model (θ ≈ 89.9°).
R_CAP = math.tan(math.radians(89.9))
#: The largest ray angle of a model that reaches behind the camera (radians).
THETA_CAP = math.pi * (1.0 - 1e-9)


class LensModel(ABC):
    """One lens model with validated parameters: rays ↔ normalised distorted coordinates.

    Subclasses set the class attributes, implement :meth:`radial` and
    :meth:`radial_slope`, and override the rest where the defaults (radial
    symmetry, Newton inverse, no fold) do not fit.

    Parameters
    ----------
    params : iterable of float
        The model's parameters in the order of :attr:`param_names` (a count
        from :attr:`param_counts`; shorter counts leave the trailing ones out).
    where : str
        Where the values come from (named in error messages).

    Raises
    ------
    GeometryError
        If the count does not fit the model, a value is not finite, or the
        model is not increasing even near the optical axis.
    """

    #: Registry key (lower case).
    name: ClassVar[str]
    #: Other names for the model (lower case), e.g. those of calibration tools.
    aliases: ClassVar[tuple[str, ...]] = ()
    #: Names particular calibration formats give it, as ``(format, name)`` pairs (formats
    #: ``"opencv"``, ``"gyroflow"``); looked up before the general names, so that ROS's
    #: ``equidistant`` in an OpenCV/ROS file means Kannala–Brandt.
    file_names: ClassVar[tuple[tuple[str, str], ...]] = ()
    #: Parameter names, in the order files and :attr:`params` give them.
    param_names: ClassVar[tuple[str, ...]] = ()
    #: Allowed parameter counts (leading parts of :attr:`param_names`).
    param_counts: ClassVar[tuple[int, ...]] = (0,)
    #: Counts :meth:`parse` accepts from a file (None: :attr:`param_counts`).
    parse_counts: ClassVar[tuple[int, ...] | None] = None
    #: What makes a non-radial instance so (for messages), e.g. ``"tangential terms"``.
    non_radial_terms: ClassVar[str] = ""
    #: The largest ray angle the model can describe at all (radians).
    max_theta: ClassVar[float] = THETA_CAP
    #: False for a model calibration files do not name (built by zbvideo itself, e.g. from
    #: lensfun's database): left out of ``model_names(parametric=True)`` (``--lens-model``).
    in_files: ClassVar[bool] = True
    #: Whether a calibration file that names no model may be taken to mean this one
    #: because of its coefficient count (False for models a count cannot tell apart).
    by_count: ClassVar[bool] = True

    params: tuple[float, ...]
    #: Edge of the region of validity: the largest ray angle (radians) described.
    theta_limit: float
    #: ``rd(theta_limit)``: the largest normalised distorted radius described.
    rd_limit: float

    def __init__(self, params: Iterable[float] = (), where: str = "lens") -> None:
        vals = tuple(float(c) for c in params)
        if len(vals) not in self.param_counts:
            want = " or ".join(str(c) for c in self.param_counts)
            raise GeometryError(f"{where}: the {self.name} model takes {want} distortion "
                                f"coefficients, got {len(vals)}")
        if not all(math.isfinite(v) for v in vals):
            raise GeometryError(f"{where}: the {self.name} model's coefficients {list(vals)} "
                                "are not all finite numbers")
        self.params = vals
        theta_lim = self._find_theta_limit()
        if not theta_lim > 1e-3:
            raise GeometryError(f"{where}: the {self.name} distortion is not increasing "
                                "even near the optical axis; the calibration is unusable")
        self.theta_limit = theta_lim
        self.rd_limit = float(self.radial(np.asarray(theta_lim)))

    @classmethod
    def parse(cls: type[_M], values: Iterable[float], where: str = "lens") -> _M:
        """The model from a calibration file's coefficients (tolerating file-only forms).

        Parameters
        ----------
        values : iterable of float
            The coefficients as the file lists them.
        where : str
            The file (named in error messages).

        Returns
        -------
        LensModel
            The validated model.
        """
        return cls(values, where)

    @classmethod
    def accepts(cls, count: int) -> bool:
        """Whether :meth:`parse` takes ``count`` coefficients."""
        counts = cls.param_counts if cls.parse_counts is None else cls.parse_counts
        return count in counts

    def _find_theta_limit(self) -> float:
        """The edge of the region of validity (default: :attr:`max_theta`)."""
        return self.max_theta

    # -- identity --------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params == self.params  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), self.params))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({list(self.params)})"

    # -- the radial profile ------------------------------------------------------------
    @property
    def is_radial(self) -> bool:
        """True when the pixel radius depends on θ alone (then only the profile is used)."""
        return True

    @property
    def odd_in_theta(self) -> bool:
        """True when ``rd(θ)`` is an odd function of θ (θ times a series in θ²).

        Then a radial composite map is smooth in ρ² and the grid builder tabulates it
        in ρ²; a model with even terms (``rd ≈ θ + k2 θ²``) is mapped per pixel instead.
        """
        return True

    @abstractmethod
    def radial(self, theta: ArrayLike) -> F64:
        """Normalised distorted radius ``rd(θ)`` of the radial part (no validity check).

        Parameters
        ----------
        theta : array_like of float
            Ray angles in radians.

        Returns
        -------
        numpy.ndarray of float64
            ``rd`` in focal lengths, same shape as ``theta``.
        """

    @abstractmethod
    def radial_slope(self, theta: ArrayLike) -> F64:
        """``d rd / dθ`` of :meth:`radial` (float64, same shape as ``theta``)."""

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
        rd = np.asarray(rd, dtype=np.float64)
        ok = np.isfinite(rd) & (rd >= 0.0) & (rd <= self.rd_limit)
        th = self._inverse_radial(np.where(ok, rd, 0.0))
        return np.where(ok, th, np.nan)

    def _inverse_radial(self, rd: F64) -> F64:
        """θ of radii within ``[0, rd_limit]`` (default: :meth:`_newton_radial`)."""
        return self._newton_radial(rd)

    def _newton_radial(self, rd: F64) -> F64:
        """Bracketed Newton for ``rd(θ) = rd`` on ``[0, theta_limit]`` (rd within range).

        See :func:`newton_increasing`.
        """
        return newton_increasing(self.radial, self.radial_slope, rd, self.theta_limit)

    # -- the 2-D maps ---------------------------------------------------------------------
    def project(self, theta: F64, cpsi: F64, spsi: F64) -> tuple[F64, F64]:
        """Ray → normalised distorted coordinates, for rays inside the region of validity.

        Parameters
        ----------
        theta : numpy.ndarray of float64
            Ray angles in ``[0, theta_limit]`` (radians).
        cpsi, spsi : numpy.ndarray of float64
            Unit direction of each ray in the picture plane (x right, y down).

        Returns
        -------
        xd, yd : numpy.ndarray of float64
            Normalised distorted coordinates (broadcast shape).
        """
        rd = self.radial(theta)
        return rd * cpsi, rd * spsi

    def unproject(self, xd: F64, yd: F64) -> tuple[F64, F64, F64]:
        """Normalised distorted coordinates → ray.

        Parameters
        ----------
        xd, yd : numpy.ndarray of float64
            Normalised distorted coordinates, same shape.

        Returns
        -------
        theta, cpsi, spsi : numpy.ndarray of float64
            Ray angle (radians) and unit direction; NaN beyond the region of
            validity. On the axis the direction is (1, 0).
        """
        rd = np.hypot(xd, yd)
        th = self.inverse_radial(rd)
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.where(rd > 0, xd / rd, 1.0)
            s = np.where(rd > 0, yd / rd, 0.0)
        return th, c, s


_M = TypeVar("_M", bound=LensModel)


def newton_increasing(fun: Callable[[F64], F64], slope: Callable[[F64], F64], target: F64,
                      hi_limit: float, start: F64 | None = None) -> F64:
    """Solve ``fun(x) = target`` for an increasing ``fun`` on ``[0, hi_limit]``.

    Bracketed (safeguarded) Newton: a step that leaves the current bracket is
    replaced by bisection, so it always converges; it stops when the step is
    below 1e-15. Started at ``x = target`` (clamped), the guess of a model
    whose slope is 1 on the axis.

    Parameters
    ----------
    fun, slope : callable
        The function and its derivative (float64 arrays in and out).
    target : numpy.ndarray of float64
        Values within ``[fun(0), fun(hi_limit)]``.
    hi_limit : float
        The end of the bracket.
    start : numpy.ndarray of float64, optional
        A better first guess than ``target`` (same shape; clamped into the bracket).

    Returns
    -------
    numpy.ndarray of float64
        ``x`` with ``fun(x) = target``, same shape as ``target``.
    """
    rd = target
    lo = np.zeros_like(rd)
    hi = np.full_like(rd, hi_limit)
    th = np.clip(rd if start is None else start, lo, hi)
    active = np.ones(rd.shape, dtype=bool)
    for _ in range(MAX_ITER):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        t = th.flat[idx]
        f = fun(t) - rd.flat[idx]
        lo_i, hi_i = lo.flat[idx], hi.flat[idx]
        lo_i = np.where(f <= 0.0, t, lo_i)
        hi_i = np.where(f >= 0.0, t, hi_i)
        d = slope(t)
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = t - f / d
        outside = ~((tn > lo_i) & (tn < hi_i))
        tn = np.where(outside, 0.5 * (lo_i + hi_i), tn)
        step = np.abs(tn - t)
        th.flat[idx] = np.where(f == 0.0, t, tn)
        lo.flat[idx], hi.flat[idx] = lo_i, hi_i
        done = (f == 0.0) | (step <= 1e-15) | (hi_i - lo_i <= 1e-15)
        active.flat[idx[done]] = False
    return th


def fold_limit(slope: Callable[[F64], F64], cap: float) -> float:
    """First angle in ``[0, cap]`` where ``d rd/dθ`` stops being positive (or ``cap``).

    A fitted polynomial describes the lens only where it is increasing; past
    its first fold two rays would land on one pixel. The derivative is sampled
    densely, then the sign change refined with Brent's method.

    Parameters
    ----------
    slope : callable
        ``d rd/dθ`` of an array of angles (float64 in, float64 out).
    cap : float
        The model's own largest angle (radians).

    Returns
    -------
    float
        The angle in radians (0.0 if the slope is not positive at the axis).
    """
    th = np.linspace(0.0, cap, _FOLD_SAMPLES)
    values = slope(th)
    bad = np.flatnonzero(~(values > 0.0))
    if bad.size == 0:
        return cap
    i = int(bad[0])
    if i == 0:
        return 0.0

    def f(t: float) -> float:
        return float(slope(np.asarray(t)))

    if f(th[i]) == 0.0:
        return float(th[i])
    from scipy.optimize import brentq  # lazy: scipy.optimize is slow to import

    root = brentq(f, th[i - 1], th[i], xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return float(root)


#: Largest image radius (focal lengths) a model with a projective denominator describes:
#: where the denominator nears 0 the radius grows without bound; no picture reaches this.
RD_CAP = 1e4


def denominator_limit(model: LensModel, denominator: Callable[[F64], F64], cap: float) -> float:
    """First angle in ``[0, cap]`` where ``rd`` stops increasing, the projection's
    ``denominator`` reaches 0, or ``rd`` reaches :data:`RD_CAP` (Double Sphere, EUCM).

    Parameters
    ----------
    model : LensModel
        Its ``radial`` and ``radial_slope`` are used.
    denominator : callable
        The projection's denominator at an array of angles (float64 in, float64 out).
    cap : float
        The model's own largest angle (radians).
    """

    def slope(theta: F64) -> F64:
        with np.errstate(invalid="ignore"):
            ok = (denominator(theta) > 0.0) & (model.radial(theta) < RD_CAP)
        return np.where(ok, model.radial_slope(theta), -1.0)

    return fold_limit(slope, cap)


# -- the registry ------------------------------------------------------------------------------
_MODELS: dict[str, type[LensModel]] = {}


def _key(name: str) -> str:
    return str(name).strip().lower()


def register(cls: type[_M]) -> type[_M]:
    """Class decorator: make a :class:`LensModel` known by its name and aliases.

    Raises
    ------
    InvalidArgumentError
        If the class is not a model or one of its names is taken.
    """
    if not (isinstance(cls, type) and issubclass(cls, LensModel)) or not getattr(cls, "name", ""):
        raise InvalidArgumentError(f"{cls!r} is not a LensModel class with a name")
    taken = {_key(n) for n in (cls.name, *cls.aliases)} & set(_names())
    if taken:
        raise InvalidArgumentError(f"lens model {cls.name!r}: the names {sorted(taken)} are "
                                   "already registered")
    _MODELS[_key(cls.name)] = cls
    return cls


def unregister(name: str) -> None:
    """Forget the model registered under ``name`` (its registry key)."""
    _MODELS.pop(_key(name), None)


def _names() -> dict[str, type[LensModel]]:
    """Every name and alias → its class."""
    out: dict[str, type[LensModel]] = {}
    for cls in _MODELS.values():
        for n in (cls.name, *cls.aliases):
            out[_key(n)] = cls
    return out


def model_class(name: str | type[LensModel]) -> type[LensModel]:
    """The model class of a name or alias (case-insensitive); a class is returned as is.

    Raises
    ------
    InvalidArgumentError
        If no model has that name.
    """
    if isinstance(name, type) and issubclass(name, LensModel):
        return name
    cls = _names().get(_key(name))
    if cls is None:
        raise InvalidArgumentError(f"lens model {name!r} is not one of "
                                   f"{', '.join(model_names())}")
    return cls


def model_names(parametric: bool = False) -> tuple[str, ...]:
    """The registry keys, sorted.

    Parameters
    ----------
    parametric : bool
        Only the models that take coefficients (those a calibration file can give).
    """
    return tuple(sorted(k for k, cls in _MODELS.items()
                        if not parametric or (max(cls.param_counts) > 0 and cls.in_files)))


def file_model(fmt: str, name: str, general: bool = False) -> type[LensModel] | None:
    """The model a calibration format's name means, or None.

    Parameters
    ----------
    fmt : str
        The format, as in :attr:`LensModel.file_names` (``"opencv"``, ``"gyroflow"``).
    name : str
        The model name the file gives (case-insensitive).
    general : bool
        Also accept the models' own names and aliases (after the format's names).
    """
    key = _key(name)
    for cls in _MODELS.values():
        if (fmt, key) in ((f, _key(n)) for f, n in cls.file_names):
            return cls
    return _names().get(key) if general else None


def file_model_names(fmt: str) -> tuple[str, ...]:
    """The names a calibration format uses for the registered models, sorted."""
    return tuple(sorted(n for cls in _MODELS.values() for f, n in cls.file_names if f == fmt))
