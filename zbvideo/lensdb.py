"""lensfun's lens database through ``lensfunpy``: look a lens up by name, list matches.

``lensfunpy`` (the optional extra ``zbvideo[lensfun]``) ships lensfun's library
and database. This module finds a lens (and optionally the camera, for its crop
factor) by maker and model, reads what the database holds for it at one focal
length, and gives the pure numbers to
:class:`~zbvideo.geometry.lens.models.lensfun.LensfunLens`, which places the lens
on a picture exactly as lensfun does. lensfunpy does not expose a lens's sensor
aspect ratio nor its real focal lengths (used by the fisheye geometry), so those
are read from the database's XML files that lensfunpy ships.

Matching. A name matches a database entry when it equals the model's name
(case and spacing ignored) or when every word of it occurs in the model's name;
a maker, when given, must equal the entry's maker. An exact name wins over
partial matches. One name with several calibrations of different crop factors
is settled by the camera's crop factor (``--lensfun-camera``).
"""

from __future__ import annotations

import functools
import itertools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.lens.models.lensfun import LensfunCalibration, LensfunLens

__all__ = ["LensMatch", "find_camera", "find_lens", "lensfun_calibration", "lensfun_entry",
           "search_lenses"]

_INSTALL = "lensfun lookups need lensfunpy: install zbvideo[lensfun] (pip install lensfunpy)"

#: lensfunpy's LensType names → the projections zbvideo's lensfun model knows.
_TYPES = {"RECTILINEAR": "rectilinear", "FISHEYE": "fisheye",
          "FISHEYE_ORTHOGRAPHIC": "orthographic", "FISHEYE_STEREOGRAPHIC": "stereographic",
          "FISHEYE_EQUISOLID": "equisolid", "FISHEYE_THOBY": "thoby"}
_DISTORTIONS = {"NONE": "none", "POLY3": "poly3", "POLY5": "poly5", "PTLENS": "ptlens"}


def _lensfunpy() -> Any:
    """The lensfunpy module, or a clear error when it is not installed."""
    try:
        import lensfunpy
    except ImportError:
        raise InvalidArgumentError(_INSTALL) from None
    return lensfunpy


@functools.lru_cache(maxsize=1)
def _database() -> Any:
    return _lensfunpy().Database()


def _norm(text: str) -> str:
    return " ".join(str(text).lower().split())


@dataclass(frozen=True)
class LensMatch:
    """One lens of the database, as ``zbvideo lenses search`` lists it.

    Attributes
    ----------
    maker, model : str
        The database's names.
    min_focal, max_focal : float
        Focal range in mm.
    crop : float
        Crop factor of the calibration camera.
    projection : str
        The lens type (``rectilinear``, ``fisheye``, ``equisolid`` ...).
    distortion : str
        The distortion model of its calibrations (``ptlens``, ``poly3``, ``poly5``,
        ``none`` without distortion data; several joined by ``/``).
    """

    maker: str
    model: str
    min_focal: float
    max_focal: float
    crop: float
    projection: str
    distortion: str

    def describe(self) -> dict[str, object]:
        """JSON-friendly row."""
        return {"maker": self.maker, "model": self.model,
                "focal_mm": [self.min_focal, self.max_focal], "crop": self.crop,
                "projection": self.projection, "distortion": self.distortion}

    def line(self) -> str:
        """One line for a terminal."""
        f = (f"{self.min_focal:g} mm" if self.min_focal == self.max_focal
             else f"{self.min_focal:g}-{self.max_focal:g} mm")
        return (f"{self.maker} | {self.model} | {f} | {self.projection}, {self.distortion} | "
                f"crop {self.crop:.3g}")


def _type_name(lens: Any) -> str:
    return _TYPES.get(str(lens.type).rsplit(".", 1)[-1], str(lens.type).rsplit(".", 1)[-1].lower())


def _match(lens: Any) -> LensMatch:
    models = sorted({_DISTORTIONS.get(str(c.model).rsplit(".", 1)[-1], "?")
                     for c in lens.calib_distortion}) or ["none"]
    return LensMatch(str(lens.maker), str(lens.model), float(lens.min_focal),
                     float(lens.max_focal), round(float(lens.crop_factor), 4),
                     _type_name(lens), "/".join(models))


def _candidates(maker: str | None, text: str) -> list[Any]:
    """Database lenses matching a maker and a name (exact names first; see module doc)."""
    want, mk = _norm(text), _norm(maker) if maker else ""
    words = want.split()
    pool = [ln for ln in _database().lenses if not mk or _norm(ln.maker) == mk]
    exact = [ln for ln in pool if _norm(ln.model) == want]
    if exact:
        return exact
    return [ln for ln in pool if words and all(w in _norm(ln.model) for w in words)]


def search_lenses(text: str) -> list[LensMatch]:
    """Every lens whose maker and model hold all the words of ``text`` (case ignored).

    Parameters
    ----------
    text : str
        Words to look for, e.g. ``"10-22"`` or ``"samyang fish"``.

    Returns
    -------
    list of LensMatch
        Sorted by maker and model.

    Raises
    ------
    InvalidArgumentError
        If lensfunpy is not installed.
    """
    words = _norm(text).split()
    out = [_match(ln) for ln in _database().lenses
           if all(w in _norm(f"{ln.maker} {ln.model}") for w in words)]
    return sorted(out, key=lambda m: (m.maker.lower(), m.model.lower(), m.crop))


def find_camera(maker: str, model: str) -> Any:
    """The database camera of a maker and model (``lensfunpy.Camera``).

    The model may leave out the maker's name (``"EOS 7D"`` for ``"Canon EOS 7D"``).

    Raises
    ------
    InvalidArgumentError
        If no camera or several match (the message says what to give).
    """
    mk, want = _norm(maker), _norm(model)
    pool = [c for c in _database().cameras if _norm(c.maker) == mk or not mk]
    found = [c for c in pool if _norm(c.model) in (want, f"{mk} {want}")]
    if not found:
        words = want.split()
        found = [c for c in pool if all(w in _norm(c.model) for w in words)]
    if not found:
        raise InvalidArgumentError(
            f"--lensfun-camera {maker!r} {model!r}: no such camera in lensfun's database; give "
            "the maker and model as the camera's EXIF Make/Model names them, or leave "
            "--lensfun-camera out (the lens's calibration crop factor is then used)")
    crops = {round(float(c.crop_factor), 3) for c in found}
    if len(crops) > 1:
        names = ", ".join(f"{c.model} (crop {c.crop_factor:.3g})" for c in found[:6])
        raise InvalidArgumentError(
            f"--lensfun-camera {maker!r} {model!r} matches several cameras of different crop "
            f"factors ({names}): give the full model name")
    return found[0]


def find_lens(maker: str | None, model: str, camera_crop: float | None = None) -> Any:
    """The database lens of a maker and model name (``lensfunpy.Lens``).

    Parameters
    ----------
    maker : str or None
        The lens maker (``"Canon"``); empty or None: any.
    model : str
        The model, whole or words of it (``"EF-S 10-22mm"``).
    camera_crop : float, optional
        The camera's crop factor: picks among calibrations of one name made on
        sensors of different sizes (the nearest crop factor).

    Raises
    ------
    InvalidArgumentError
        If no lens matches, or several (the message lists them and what to do).
    """
    found = _candidates(maker, model)
    what = f"--lensfun {maker or ''!r} {model!r}"
    if not found:
        raise InvalidArgumentError(
            f"{what}: no lens in lensfun's database matches; list candidates with "
            f"'zbvideo lenses search WORDS' and give the maker and model as listed")
    names = sorted({(ln.maker, ln.model) for ln in found})
    if len(names) > 1:
        shown = "; ".join(f"{a} {b!r}" for a, b in names[:6])
        more = f" and {len(names) - 6} more" if len(names) > 6 else ""
        raise InvalidArgumentError(
            f"{what} matches {len(names)} lenses ({shown}{more}): give the full model name "
            "('zbvideo lenses search WORDS' lists them)")
    if len({round(float(ln.crop_factor), 3) for ln in found}) > 1:
        if camera_crop is None:
            crops = ", ".join(f"{ln.crop_factor:.3g}" for ln in found)
            raise InvalidArgumentError(
                f"{what}: lensfun holds calibrations of this lens on sensors of crop factors "
                f"{crops}: give the camera with --lensfun-camera MAKER MODEL")
        found.sort(key=lambda ln: abs(math.log(float(ln.crop_factor) / camera_crop)))
    return found[0]


# -- what lensfunpy does not expose: the XML files it ships -----------------------------------
@dataclass(frozen=True)
class _Extra:
    aspect: float
    real_focal: tuple[tuple[float, float], ...]


def _aspect(text: str | None) -> float:
    if not text:
        return 1.5
    try:
        if ":" in text:
            a, b = (float(v) for v in text.split(":"))
            return max(a, b) / min(a, b)
        return float(text)
    except (ValueError, ZeroDivisionError):
        return 1.5


@functools.lru_cache(maxsize=1)
def _extras() -> dict[tuple[str, str, float], _Extra]:
    """(maker, model, crop) → aspect ratio and real focal lengths, from lensfunpy's XML."""
    db_dir = Path(_lensfunpy().__file__).parent / "db_files"
    out: dict[tuple[str, str, float], _Extra] = {}
    for path in sorted(db_dir.glob("*.xml")):
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError:
            continue
        for el in root.iter("lens"):
            maker = next((m.text for m in el.findall("maker") if "lang" not in m.attrib), "")
            model = next((m.text for m in el.findall("model") if "lang" not in m.attrib), "")
            try:
                crop = float(el.findtext("cropfactor") or "nan")
            except ValueError:
                continue
            real = tuple(sorted((float(r.get("focal", "nan")), float(r.get("real-focal", "nan")))
                                for r in el.iter("real-focal-length")))
            out[(_norm(maker or ""), _norm(model or ""), round(crop, 3))] = _Extra(
                _aspect(el.findtext("aspect-ratio")), real)
    return out


def _real_focal(table: tuple[tuple[float, float], ...], focal: float) -> float | None:
    """The real focal length at ``focal`` (linear between the database's points)."""
    if not table:
        return None
    for f, r in table:
        if f == focal:
            return r
    if focal <= table[0][0]:
        return table[0][1] * focal / table[0][0]
    if focal >= table[-1][0]:
        return table[-1][1] * focal / table[-1][0]
    for (f0, r0), (f1, r1) in itertools.pairwise(table):
        if f0 <= focal <= f1:
            return r0 + (r1 - r0) * (focal - f0) / (f1 - f0)
    return None


def lensfun_entry(maker: str | None, model: str, focal_mm: float | None = None,
                  camera: tuple[str, str] | None = None) -> LensfunLens:
    """What lensfun's database says about a lens at one focal length.

    Parameters
    ----------
    maker, model : str
        The lens (see :func:`find_lens`).
    focal_mm : float, optional
        The focal length the picture was taken at; a prime lens's own when left out.
    camera : (str, str), optional
        The camera's maker and model, for its crop factor (default: the crop
        factor of the lens's calibration camera).

    Returns
    -------
    LensfunLens
        Projection, distortion terms interpolated at the focal length as lensfun
        interpolates them, crop factors, aspect ratio and the focal length lensfun's
        geometry uses.

    Raises
    ------
    InvalidArgumentError
        Unknown or ambiguous lens or camera, missing or out-of-range focal length,
        a lens type zbvideo does not correct (panoramic, equirectangular), or
        lensfunpy missing.
    """
    cam_crop = None
    if camera is not None:
        cam_crop = float(find_camera(*camera).crop_factor)
    lens = find_lens(maker, model, cam_crop)
    name = f"lensfun: {lens.maker} {lens.model}"
    lo, hi = float(lens.min_focal), float(lens.max_focal)
    if focal_mm is None:
        if not (lo > 0 and math.isclose(lo, hi)):
            raise InvalidArgumentError(
                f"{name} is a zoom ({lo:g}-{hi:g} mm) and the focal length is unknown: give "
                "the focal length the picture was taken at with --focal-mm MM (in a batch job: "
                "lensfun = [MAKER, MODEL, MM])")
        focal_mm = lo
    focal = float(focal_mm)
    if not (math.isfinite(focal) and focal > 0):
        raise InvalidArgumentError(f"--focal-mm {focal_mm!r} must be a positive number of mm")
    if lo > 0 and hi > 0 and not (lo * (1 - 1e-3) <= focal <= hi * (1 + 1e-3)):
        raise InvalidArgumentError(
            f"--focal-mm {focal:g} is outside the focal range of {name} ({lo:g}-{hi:g} mm): "
            "give the focal length the picture was taken at")
    proj = _type_name(lens)
    if proj not in _TYPES.values():
        raise InvalidArgumentError(
            f"{name} is a {proj} lens: zbvideo corrects rectilinear and fisheye lenses "
            f"({', '.join(_TYPES.values())}) only")
    calib = lens.interpolate_distortion(focal)
    if calib is None:
        dist, terms = "none", (0.0, 0.0, 0.0)
    else:
        dist = _DISTORTIONS.get(str(calib.model).rsplit(".", 1)[-1], "none")
        terms = tuple(float(t) for t in calib.terms)
    extra = _extras().get((_norm(lens.maker), _norm(lens.model), round(float(lens.crop_factor), 3)),
                          _Extra(1.5, ()))
    # lensfun's geometry focal length: the real one over its "Hugin correction" where the
    # database gives one, else the nominal one (the correction cancels).
    real = _real_focal(extra.real_focal, focal)
    geo_focal = focal
    if real is not None:
        hugin = {"poly3": 1.0 - terms[0], "ptlens": 1.0 - sum(terms[:3])}.get(dist, 1.0)
        geo_focal = real / hugin
    return LensfunLens(proj, dist, (*terms, 0.0, 0.0, 0.0)[:3], geo_focal,
                       float(lens.crop_factor), extra.aspect,
                       cam_crop if cam_crop is not None else 0.0,
                       (float(lens.center_x), float(lens.center_y)), name)


def lensfun_calibration(maker: str | None, model: str, focal_mm: float | None = None,
                        camera: tuple[str, str] | None = None) -> LensfunCalibration:
    """The :class:`~zbvideo.geometry.lens.models.lensfun.LensfunCalibration` of a lens
    (arguments as :func:`lensfun_entry`)."""
    return LensfunCalibration.of(lensfun_entry(maker, model, focal_mm, camera))

