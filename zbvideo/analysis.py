"""Distortion analysis of a correction: K and D over a picture, λ sweeps, plots.

This is the library behind ``zbvideo analyze``. It evaluates the paper's error
functions (§5.2, :mod:`zbvideo.geometry.distortion`) for Equation 1 on a
picture of a given field of view and aspect ratio, before any footage is
touched, so a user can see the trade-off between straight lines (K) and
undistorted shapes (D) and pick λ, or let μ pick it.

* Constant λ: exact closed forms (radial), sup over every radius the picture
  contains, L1 as the area average over the picture (Gauss–Legendre).
* Per-direction λ (``--lambda-at``): finite differences of the general
  definitions on the plane map.
* :func:`sweep`: K and D against λ (the paper's Figure 6 for a 90° disc).

Plots use matplotlib, an optional dependency (``pip install 'zbvideo[plot]'``)
imported only when a plot is asked for; figures are drawn without pyplot, so
no display is needed.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError, OutputFileError, ZbVideoError
from zbvideo.geometry.distortion import eq1_errors, map_errors, plane_map
from zbvideo.geometry.functionals import ErrorSummary, Picture, eq1_summary, map_summary
from zbvideo.geometry.grid import RemapGrid
from zbvideo.geometry.projection import LambdaField, check_lambda
from zbvideo.geometry.tradeoff import lambda_from_mu
from zbvideo.geometry.transform import ViewTransform
from zbvideo.io.output import atomic_output, check_output

__all__ = [
    "CENTRE_EXCLUSION",
    "PLOT_FORMATS",
    "Analysis",
    "SweepRow",
    "analyze",
    "error_maps",
    "output_error_maps",
    "plot_heatmaps",
    "plot_sweep",
    "sweep",
]

F64 = NDArray[np.float64]

#: File extensions a plot can be written as.
PLOT_FORMATS = (".png", ".pdf", ".svg")

#: With a per-direction λ, K is infinite at the principal point (see
#: :func:`~zbvideo.geometry.functionals.map_summary`); the functionals leave out
#: the disc of this fraction of R around it.
CENTRE_EXCLUSION = 0.05


@dataclass(frozen=True)
class Analysis:
    """K and D of one configuration over one picture.

    Attributes
    ----------
    picture : Picture
        The domain (rectangle of the picture on the intermediate plane, or disc).
    lam : LambdaField
        λ, constant or per direction.
    mu : float or None
        μ when λ was chosen from it.
    summary : ErrorSummary
        Sup and area-average of K and D.
    method : str
        ``"closed form"`` (constant λ) or ``"finite differences"`` (per-direction λ).
    excluded_radius : float
        Radius of the disc around the principal point left out of the
        functionals (0 for constant λ; :data:`CENTRE_EXCLUSION` · R otherwise).
    """

    picture: Picture
    lam: LambdaField
    mu: float | None
    summary: ErrorSummary
    method: str
    excluded_radius: float = 0.0

    def tradeoff(self) -> dict[str, float] | None:
        """``μ𝓚 + (1-μ)𝓓`` for the sup and the L1 norms, when μ is set."""
        if self.mu is None:
            return None
        s, m = self.summary, self.mu
        return {"sup": m * s.k_sup + (1 - m) * s.d_sup, "l1": m * s.k_l1 + (1 - m) * s.d_l1}

    def as_dict(self) -> dict[str, Any]:
        """The JSON document of ``zbvideo analyze --json``."""
        lam: float | str = self.lam.values[0] if self.lam.is_constant else self.lam.describe()
        out: dict[str, Any] = {"lambda": lam, "mu": self.mu, **self.summary.as_dict()}
        out["K"]["sup_at_xy"] = list(self.summary.k_at)
        out["D"]["sup_at_xy"] = list(self.summary.d_at)
        f = self.tradeoff()
        if f is not None:
            out["F"] = f
        out["picture"] = self.picture.describe()
        out["method"] = self.method
        out["excluded_radius"] = self.excluded_radius
        out["norms"] = {"sup": "largest value over the picture",
                        "l1": "area average over the picture on the intermediate plane"}
        return out


@dataclass(frozen=True)
class SweepRow:
    """One λ of a sweep."""

    lam: float
    summary: ErrorSummary

    def as_dict(self) -> dict[str, Any]:
        """``{"lambda", "K": {"sup", "l1"}, "D": {"sup", "l1"}}``."""
        return {"lambda": self.lam, **self.summary.as_dict()}


def analyze(
    picture: Picture,
    lam: float | LambdaField | None = None,
    mu: float | None = None,
) -> Analysis:
    """K and D of Equation 1 over a picture, with λ given or chosen from μ.

    Parameters
    ----------
    picture : Picture
        The domain; ρ(R) = 1 at its farthest corner ``picture.R``.
    lam : float or LambdaField, optional
        λ; default 0 (stereographic) unless μ is given.
    mu : float, optional
        Choose λ as :func:`~zbvideo.geometry.tradeoff.lambda_from_mu` (sup norms).

    Returns
    -------
    Analysis

    Raises
    ------
    InvalidArgumentError
        If both λ and μ are given, or a value is out of range.
    """
    if lam is not None and mu is not None:
        raise InvalidArgumentError("--mu chooses λ: give either --mu or --lambda/--lambda-at")
    if mu is not None:
        field = LambdaField.constant(lambda_from_mu(mu, picture.R))
    elif isinstance(lam, LambdaField):
        field = lam
    else:
        field = LambdaField.constant(0.0 if lam is None else float(lam))
    check_lambda(np.asarray(field.values), math.atan(picture.R))
    if field.is_constant:
        return Analysis(picture, field, mu, eq1_summary(field.values[0], picture), "closed form")
    excl = CENTRE_EXCLUSION * picture.R
    summary = map_summary(plane_map(field, picture.R), picture, exclude_radius=excl)
    return Analysis(picture, field, mu, summary, "finite differences", excl)


def sweep(picture: Picture, steps: int = 21) -> list[SweepRow]:
    """K and D functionals of Equation 1 for λ evenly spaced over [0, 1].

    Parameters
    ----------
    picture : Picture
        The domain.
    steps : int
        Number of λ values (≥ 2), ends included.

    Returns
    -------
    list of SweepRow
    """
    if steps < 2:
        raise InvalidArgumentError(f"--steps {steps} must be at least 2")
    return [SweepRow(float(la), eq1_summary(float(la), picture))
            for la in np.linspace(0.0, 1.0, steps)]


def error_maps(picture: Picture, lam: LambdaField, width: int = 320) -> tuple[F64, F64, F64, F64]:
    """K and D on a lattice of cell centres over the picture (for heatmaps).

    Parameters
    ----------
    picture : Picture
        The domain (rows run top to bottom of the picture).
    lam : LambdaField
        λ.
    width : int
        Lattice columns; rows follow the picture's aspect.

    Returns
    -------
    x, y, K, D : numpy.ndarray of float64, shape (rows, width)
        Plane coordinates and errors (NaN outside a disc).

    Notes
    -----
    With a per-direction λ, K near the principal point grows like ``1/r²``;
    the lattice avoids r = 0 only by its cell-centre offset.
    """
    if width < 2:
        raise InvalidArgumentError(f"heatmap width {width} must be at least 2")
    if picture.disc_radius is not None:
        rows = width
    else:
        rows = max(2, round(width * (picture.y1 - picture.y0) / (picture.x1 - picture.x0)))
    x, y = picture.lattice(width, rows)
    R = picture.R
    inside = np.isfinite(x)
    k = np.full(x.shape, np.nan)
    d = np.full(x.shape, np.nan)
    if lam.is_constant:
        kk, dd = eq1_errors(np.hypot(x[inside], y[inside]), lam.values[0], R)
    else:
        kk, dd = map_errors(plane_map(lam, R), x[inside], y[inside])
    k[inside], d[inside] = kk, dd
    return x, y, k, d


def output_error_maps(tf: ViewTransform, grid: RemapGrid, step: int = 1,
                      exclude_radius: float = 0.0) -> tuple[F64, F64]:
    """K and D of a transformation at the output pixels of its grid (for overlays).

    Each output sample's source is taken to the intermediate plane (with a
    lens: its ray, ``tan θ`` along its direction) and the errors of the map
    there are evaluated: closed forms for a constant λ or a radial profile,
    finite differences of the general definitions for a per-direction λ.

    Parameters
    ----------
    tf : ViewTransform
        The transformation the grid was built from (its λ, profile, lens).
    grid : RemapGrid
        Its full-resolution grid, shape (H, W).
    step : int
        Evaluate every ``step``-th row and column.
    exclude_radius : float
        Leave out (NaN) sources within this plane radius of the principal point
        (a per-direction λ makes K infinite there; see :data:`CENTRE_EXCLUSION`).

    Returns
    -------
    K, D : numpy.ndarray of float64, shape (ceil(H/step), ceil(W/step))
        Dimensionless errors; NaN where the output shows nothing or is excluded.

    Raises
    ------
    InvalidArgumentError
        If the picture reaches 180° or more (K and D are defined on the plane).
    """
    if step < 1:
        raise InvalidArgumentError(f"error map step {step} must be at least 1")
    if not tf.theta_max < math.pi / 2:
        raise InvalidArgumentError("K and D are defined for pictures under 180° across; "
                                   "this one reaches further")
    u = grid.map_x[::step, ::step].astype(np.float64)
    v = grid.map_y[::step, ::step].astype(np.float64)
    ok = np.ones(u.shape, bool) if grid.valid is None else grid.valid[::step, ::step].copy()
    cam = tf.camera
    if tf.lens is not None:
        theta, c, sn = tf.lens.unproject(u, v)
        ok &= np.isfinite(theta) & (theta < math.pi / 2)
        r = np.tan(np.where(ok, theta, 0.0))
        x, y = r * c, r * sn
    else:
        x, y = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
    R = math.tan(tf.theta_max)
    if exclude_radius > 0.0:
        ok &= np.hypot(x, y) >= exclude_radius
    k = np.full(u.shape, np.nan)
    d = np.full(u.shape, np.nan)
    xs, ys = x[ok], y[ok]
    if tf.profile is not None:
        kk, dd = tf.profile.errors(np.hypot(xs, ys))
    elif tf.lam.is_constant:
        kk, dd = eq1_errors(np.hypot(xs, ys), tf.lam.values[0], R)
    else:
        kk, dd = map_errors(plane_map(tf.lam, R), xs, ys)
    k[ok], d[ok] = kk, dd
    return k, d


# -- plots ---------------------------------------------------------------------------


def _figure(width_in: float, height_in: float) -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ZbVideoError(
            "--plot needs matplotlib, which is not installed: pip install 'zbvideo[plot]'"
        ) from None
    return Figure(figsize=(width_in, height_in), layout="constrained")


def check_plot_path(path: str | os.PathLike[str], overwrite: bool = False,
                    inputs: Sequence[Path] = ()) -> Path:
    """Validate a plot's output path (format and the usual output rules) before any work.

    Parameters
    ----------
    path : path
        The plot to write.
    overwrite : bool
        Allow replacing an existing file that is not an input.
    inputs : sequence of Path
        Inputs of the job: the plot may never be one of them (even with ``overwrite``).

    Raises
    ------
    OutputFileError
        If the extension is not a plot format, or :func:`check_output` refuses the path.
    """
    out = Path(path)
    if out.suffix.lower() not in PLOT_FORMATS:
        raise OutputFileError(
            f"{out}: a plot is written as {', '.join(PLOT_FORMATS)}; give one of these extensions"
        )
    return check_output(out, list(inputs), overwrite)


def _save(fig: Any, path: str | os.PathLike[str], overwrite: bool) -> Path:
    out = check_plot_path(path, overwrite)
    with atomic_output(out) as tmp:
        fig.savefig(tmp, dpi=120, format=out.suffix.lower().lstrip("."))
    return out


def _title(picture: Picture) -> str:
    info = picture.describe()
    if picture.is_disc:
        return f"disc, field of view {info['fov_deg']:.1f}°"
    hx = math.degrees(2 * math.atan(max(abs(picture.x0), abs(picture.x1))))
    vy = math.degrees(2 * math.atan(max(abs(picture.y0), abs(picture.y1))))
    return f"{hx:.1f}° × {vy:.1f}° picture"


def plot_heatmaps(
    path: str | os.PathLike[str], analysis: Analysis, width: int = 320, overwrite: bool = False
) -> Path:
    """Write heatmaps of K and D over the input picture.

    Parameters
    ----------
    path : path
        Output image (``.png``, ``.pdf`` or ``.svg``).
    analysis : Analysis
        The configuration (its picture and λ).
    width : int
        Lattice columns.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        The file written.
    """
    check_plot_path(path, overwrite)
    pic = analysis.picture
    x, y, k, d = error_maps(pic, analysis.lam, width)
    fig = _figure(11.0, 4.2 if not pic.is_disc else 5.0)
    ext = [float(np.nanmin(x)), float(np.nanmax(x)), float(np.nanmax(y)), float(np.nanmin(y))]
    s = analysis.summary
    lam_txt = analysis.lam.describe()
    for i, (name, val, sup, l1) in enumerate(
        [("K (curvature)", k, s.k_sup, s.k_l1), ("D (direct view)", d, s.d_sup, s.d_l1)]
    ):
        ax = fig.add_subplot(1, 2, i + 1)
        shown = val
        if analysis.excluded_radius > 0.0:
            shown = np.where(np.hypot(x, y) < analysis.excluded_radius, np.nan, val)
        # Colour scale up to the sup (the largest value of the functionals).
        im = ax.imshow(shown, extent=ext, origin="upper", cmap="magma", interpolation="nearest",
                       vmin=0.0, vmax=max(sup, 1e-12))
        ax.set_title(f"{name}: sup {sup:.4g}, mean {l1:.4g}")
        ax.set_xlabel("x = (u - cx)/f")
        ax.set_ylabel("y = (v - cy)/f (down)")
        ax.set_aspect("equal")
        fig.colorbar(im, ax=ax, shrink=0.85)
    mu_txt = f", μ = {analysis.mu:g}" if analysis.mu is not None else ""
    fig.suptitle(f"Equation 1, λ = {lam_txt}{mu_txt}; {_title(pic)}")
    return _save(fig, path, overwrite)


def plot_sweep(
    path: str | os.PathLike[str],
    picture: Picture,
    rows: list[SweepRow],
    mu: float | None = None,
    lam_star: float | None = None,
    overwrite: bool = False,
) -> Path:
    """Write K and D against λ (the paper's Figure 6 for a 90° disc).

    Solid lines are the sup norms (the paper's), dashed lines the area averages;
    with μ, the trade-off ``μ𝓚 + (1-μ)𝓓`` (sup) and its minimiser ``lam_star``.

    Returns
    -------
    Path
        The file written.
    """
    check_plot_path(path, overwrite)
    lam = np.array([r.lam for r in rows])
    ks = np.array([r.summary.k_sup for r in rows])
    ds = np.array([r.summary.d_sup for r in rows])
    fig = _figure(6.4, 4.6)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(lam, ks, "-", color="tab:blue", label="K (sup)")
    ax.plot(lam, ds, "-", color="tab:red", label="D (sup)")
    ax.plot(lam, [r.summary.k_l1 for r in rows], "--", color="tab:blue", label="K (mean)")
    ax.plot(lam, [r.summary.d_l1 for r in rows], "--", color="tab:red", label="D (mean)")
    if mu is not None:
        ax.plot(lam, mu * ks + (1 - mu) * ds, "-", color="black", lw=1.0,
                label=f"μK + (1-μ)D (sup), μ = {mu:g}")
        if lam_star is not None:
            ax.axvline(lam_star, color="gray", lw=0.8, ls=":")
            ax.annotate(f"λ = {lam_star:.3f}", (lam_star, 0.02), xycoords=("data", "axes fraction"),
                        ha="left", va="bottom", fontsize=9, xytext=(3, 0),
                        textcoords="offset points")
    ax.set_xlabel("λ")
    ax.set_ylabel("error functional")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center")
    ax.set_title(f"K and D of Equation 1 against λ; {_title(picture)}")
    return _save(fig, path, overwrite)
