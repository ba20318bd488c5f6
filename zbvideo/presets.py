"""Presets: named, validated settings of a correction (TOML), and how they merge.

A preset is a TOML file with a ``schema_version`` and up to four tables::

    schema_version = 1
    description = "GoPro HERO10 Black, Linear digital lens, 16:9"

    [camera]                 # one way of giving the focal length, plus notes
    model = "GoPro HERO10 Black"
    hfov = 92.7              # or vfov, dfov, focal_mm + sensor_mm, focal_px, focal_35mm
    source = "where the figure comes from"
    # principal = [x, y]; pixel_aspect = 1.0

    [correction]
    lambda = 0.3             # or lambda_at = { 0 = 0.0, 180 = 1.0 }, keyframes = "k.toml",
                             # or mu = 0.5 (λ chosen for the camera); profile = "eq1"|"optimal"
    framing = "corners"      # corners | fit | hfov
    interp = "cubic"         # nearest | linear | cubic | lanczos
    zoom = 1.0

    [encoder]
    codec = "libx264"
    crf = 18
    encoder_preset = "medium"

    [lens]                   # optional: the real lens (then no hfov etc. in [camera])
    file = "lenses/profile.json"   # Gyroflow profile or OpenCV calibration, relative path
    model = "fisheye"              # optional override: a lens model (fisheye, radtan, ...)

Shipped presets live in the package (``zbvideo/_presets``, also reachable as
the top-level ``presets/`` of the source tree). User presets are read from the
directories in ``$ZBVIDEO_PRESETS`` (``os.pathsep``-separated), then
``$XDG_CONFIG_HOME/zbvideo/presets`` (default ``~/.config/zbvideo/presets``);
a user preset shadows a shipped one of the same name.

Settings travel as a flat mapping with the keys of :data:`SETTINGS` (the same
names as batch job keys). :func:`merge_settings` lays explicit settings over a
preset's: giving any way of the focal length replaces the preset's focal
length as a whole, and likewise any of ``lambda``/``lambda_at``/``keyframes``
replaces the preset's λ, and an explicit ``codec`` the preset's ``crf`` and
``encoder_preset`` (they belong to the preset's encoder).
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zbvideo.configfile import parse_toml, read_config_text, unknown_key
from zbvideo.errors import ConfigError, ZbVideoError
from zbvideo.geometry.lens import model_names
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing
from zbvideo.warp import Interp

__all__ = [
    "ENCODER_KEYS",
    "FOCAL_KEYS",
    "LAMBDA_KEYS",
    "SCHEMA_VERSION",
    "SECTIONS",
    "SETTINGS",
    "Preset",
    "check_setting",
    "check_settings",
    "find_preset",
    "list_presets",
    "load_preset",
    "load_preset_file",
    "merge_settings",
    "parse_preset",
    "preset_dirs",
    "shipped_dir",
]

#: The preset format this version reads and writes.
SCHEMA_VERSION = 1

#: Ways of giving the focal length (one replaces all of them when merging).
FOCAL_KEYS = ("hfov", "vfov", "dfov", "focal_mm", "sensor_mm", "focal_px", "focal_35mm",
              "lens", "lens_model")
#: Ways of giving λ.
LAMBDA_KEYS = ("lambda", "lambda_at", "keyframes", "mu")
#: Encoder settings (an explicit codec replaces all of a preset's).
ENCODER_KEYS = ("codec", "crf", "encoder_preset")


# -- value checkers: each returns the typed value or raises ConfigError ------------------------
def _type_name(value: object) -> str:
    for t, n in ((bool, "a boolean"), (int, "an integer"), (float, "a number"),
                 (str, "a string"), (list, "an array"), (dict, "a table")):
        if isinstance(value, t):
            return f"{n} ({value!r})" if t not in (list, dict) else n
    return type(value).__name__


def _number(lo: float | None = None, hi: float | None = None, lo_open: bool = True,
            hi_open: bool = True, what: str = "a number") -> Callable[[object, str], float]:
    def check(value: object, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be {what}, not {_type_name(value)}")
        v = float(value)
        bad = not math.isfinite(v)
        if lo is not None:
            bad |= v <= lo if lo_open else v < lo
        if hi is not None:
            bad |= v >= hi if hi_open else v > hi
        if bad:
            raise ConfigError(f"{where} = {value!r} is out of range: must be {what}")
        return v
    return check


def _pair(what: str, positive: bool) -> Callable[[object, str], tuple[float, float]]:
    def check(value: object, where: str) -> tuple[float, float]:
        ok = isinstance(value, list) and len(value) == 2 and all(
            not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
            and (v > 0 or not positive) for v in value)
        if not ok:
            raise ConfigError(f"{where} must be {what}, not {value!r}")
        assert isinstance(value, list)
        return float(value[0]), float(value[1])
    return check


def _string(value: object, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{where} must be a non-empty string, not {_type_name(value)}")
    return value


def _choice(enum: Any) -> Callable[[object, str], str]:
    names = [m.value for m in enum]

    def check(value: object, where: str) -> str:
        if value not in names:
            near = difflib.get_close_matches(str(value), names, n=1, cutoff=0.5)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ConfigError(f"{where} = {value!r} is not one of {', '.join(names)}{hint}")
        return str(value)
    return check


def _choice_names(names: tuple[str, ...]) -> Callable[[object, str], str]:
    def check(value: object, where: str) -> str:
        if value not in names:
            raise ConfigError(f"{where} = {value!r} is not one of {', '.join(names)}")
        return str(value)
    return check


def _lens_model(value: object, where: str) -> str:
    """A registered lens model with coefficients (asked at check time: the registry may grow)."""
    return _choice_names(model_names(parametric=True))(value, where)


def _lambda(value: object, where: str) -> float:
    return _number(0.0, 1.0, False, False, "a number in [0, 1]")(value, where)


def _lambda_or_auto(value: object, where: str) -> float | str:
    """``lambda``: a number in [0, 1] or ``"auto"`` (planned from the input)."""
    if isinstance(value, str) and value.strip().lower() == "auto":
        return "auto"
    return _number(0.0, 1.0, False, False, 'a number in [0, 1] or "auto"')(value, where)


def _lambda_at(value: object, where: str) -> LambdaField:
    if isinstance(value, str):
        try:
            return LambdaField.parse(value)
        except ZbVideoError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    if not isinstance(value, dict) or not value:
        raise ConfigError(f"{where} must be a table of angle = λ, e.g. "
                          "{ 0 = 0.0, 180 = 1.0 }, or a string \"0:0.0,180:1.0\"")
    pairs = []
    for name, v in value.items():
        try:
            deg = float(name)
        except ValueError:
            raise ConfigError(f"{where}: {name!r} is not an angle in degrees") from None
        pairs.append((deg, _lambda(v, f"{where}.{name}")))
    try:
        return LambdaField.from_pairs(pairs)
    except ZbVideoError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _crf(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 63:
        raise ConfigError(f"{where} must be a whole number from 0 to 63, not {value!r}")
    return int(value)


_FOV = _number(0.0, 180.0, what="degrees in (0, 180)")
_POS = _number(0.0, None, what="a positive number")

#: Every setting a preset or job may give: flat key → checker returning the typed value.
SETTINGS: dict[str, Callable[[object, str], Any]] = {
    "hfov": _FOV,
    "vfov": _FOV,
    "dfov": _FOV,
    "focal_mm": _POS,
    "sensor_mm": _pair("[width, height] in mm, both > 0", positive=True),
    "focal_px": _POS,
    "focal_35mm": _POS,
    "principal": _pair("[x, y] in pixels", positive=False),
    "pixel_aspect": _POS,
    "lens": _string,
    "lens_model": _lens_model,
    "lambda": _lambda_or_auto,
    "lambda_at": _lambda_at,
    "keyframes": _string,
    "mu": _number(0.0, 1.0, False, False, "a number in [0, 1] (the K/D trade-off)"),
    "profile": _choice_names(("eq1", "optimal")),
    "framing": _choice(Framing),
    "interp": _choice(Interp),
    "zoom": _POS,
    "codec": _string,
    "crf": _crf,
    "encoder_preset": _string,
}

#: Preset tables and the keys each holds (notes are free text, not settings).
SECTIONS: dict[str, tuple[str, ...]] = {
    "camera": ("model", "mode", "source", "notes", "hfov", "vfov", "dfov", "focal_mm",
               "sensor_mm", "focal_px", "focal_35mm", "principal", "pixel_aspect"),
    "correction": ("lambda", "lambda_at", "keyframes", "mu", "profile", "framing", "interp",
                   "zoom", "notes"),
    "encoder": ("codec", "crf", "encoder_preset", "notes"),
}
_NOTE_KEYS = ("model", "mode", "source", "notes")
_LENS_KEYS = ("file", "model", "notes")
_TOP = ("schema_version", "description", "camera", "correction", "encoder", "lens")


def check_setting(key: str, value: object, where: str) -> Any:
    """Validate one flat setting; ``where`` prefixes the message (file and table)."""
    if key not in SETTINGS:
        raise unknown_key(key, SETTINGS, where)
    return SETTINGS[key](value, f"{where}: {key!r}")


def check_settings(data: Mapping[str, object], where: str) -> dict[str, Any]:
    """Validate a flat mapping of settings (all keys must be known).

    Raises
    ------
    ConfigError
        On an unknown key (with a suggestion), a wrong type or a value out of
        range, or two ways of giving the focal length or λ.
    """
    out = {k: check_setting(k, v, where) for k, v in data.items()}
    _check_exclusive(out, where)
    return out


def _check_exclusive(s: Mapping[str, Any], where: str) -> None:
    focal = [k for k in FOCAL_KEYS if k in s and k not in ("sensor_mm", "lens_model")]
    if len(focal) > 1:
        raise ConfigError(f"{where}: {' and '.join(map(repr, focal))} both give the focal "
                          "length: keep only one")
    if ("focal_mm" in s) != ("sensor_mm" in s):
        raise ConfigError(f"{where}: 'focal_mm' and 'sensor_mm' go together (the lens "
                          "focal length and the sensor size)")
    if "lens_model" in s and "lens" not in s:
        raise ConfigError(f"{where}: 'lens_model' needs a lens calibration file ('lens')")
    # lambda = "auto" takes mu as the plan's trade-off.
    lam = [k for k in LAMBDA_KEYS if k in s and not (k == "mu" and s.get("lambda") == "auto")]
    if len(lam) > 1:
        raise ConfigError(f"{where}: {' and '.join(map(repr, lam))} both give λ: keep only one")


# -- presets ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Preset:
    """A validated preset.

    Attributes
    ----------
    name : str
        The file's stem (what ``--preset NAME`` takes).
    path : Path
        The TOML file.
    origin : str
        ``"shipped"`` or ``"user"`` (or ``"file"`` when loaded by path).
    description : str
        One line for ``presets list``.
    settings : dict
        Typed flat settings (keys of :data:`SETTINGS`); a ``keyframes`` path is
        resolved against the preset's directory.
    text : str
        The file's text, as ``presets show`` prints it.
    """

    name: str
    path: Path
    origin: str
    description: str
    settings: Mapping[str, Any]
    text: str


def parse_preset(text: str, path: Path, origin: str = "file") -> Preset:
    """Validate preset TOML text.

    Raises
    ------
    ConfigError
        Naming the file, the table and key, and what is allowed.
    """
    src = str(path)
    data = parse_toml(text, src)
    for k in data:
        if k not in _TOP:
            raise unknown_key(k, _TOP, src)
    if "schema_version" not in data:
        raise ConfigError(f"missing schema_version (add schema_version = "
                          f"{SCHEMA_VERSION} at the top)", filename=src)
    ver = data["schema_version"]
    if isinstance(ver, bool) or ver != SCHEMA_VERSION:
        raise ConfigError(f"schema_version = {ver!r} is not supported (this version "
                          f"reads schema_version = {SCHEMA_VERSION})", filename=src)
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"'description' must be a string, not {_type_name(desc)}", filename=src)
    settings: dict[str, Any] = {}
    lens = data.get("lens")
    if lens is not None:
        if isinstance(lens, str):
            lens = {"file": lens}
        if not isinstance(lens, dict):
            raise ConfigError(f"'lens' must be a table ([lens] with file = ...) or a "
                              f"calibration file name, not {_type_name(lens)}", filename=src)
        for k, v in lens.items():
            if k not in _LENS_KEYS:
                raise unknown_key(k, _LENS_KEYS, f"{src}: [lens]")
            if k == "notes":
                _string(v, f"{src}: [lens]: 'notes'")
        if "file" not in lens:
            raise ConfigError("[lens] needs file = \"calibration.json\" (a Gyroflow "
                              "profile or OpenCV calibration, relative to the preset)",
                              filename=src)
        lf = Path(os.path.expanduser(check_setting("lens", lens["file"], f"{src}: [lens]")))
        settings["lens"] = str(lf if lf.is_absolute() else path.parent / lf)
        if "model" in lens:
            settings["lens_model"] = check_setting("lens_model", lens["model"], f"{src}: [lens]")
    for section, keys in SECTIONS.items():
        table = data.get(section, {})
        where = f"{src}: [{section}]"
        if not isinstance(table, dict):
            raise ConfigError(f"{where} must be a table, not {_type_name(table)}")
        for k, v in table.items():
            if k not in keys:
                raise unknown_key(k, keys, where)
            if k in _NOTE_KEYS:
                _string(v, f"{where}: {k!r}")
                continue
            settings[k] = check_setting(k, v, where)
    _check_exclusive(settings, src)
    if "keyframes" in settings:
        kf = Path(os.path.expanduser(settings["keyframes"]))
        settings["keyframes"] = str(kf if kf.is_absolute() else path.parent / kf)
    return Preset(path.stem, path, origin, desc.strip(), settings, text)


def load_preset_file(path: str | Path, origin: str = "file") -> Preset:
    """Read and validate a preset file."""
    p = Path(path)
    return parse_preset(read_config_text(p, "preset file"), p, origin)


def shipped_dir() -> Path:
    """Directory of the presets shipped inside the package."""
    return Path(__file__).resolve().parent / "_presets"


def preset_dirs() -> list[tuple[Path, str]]:
    """Search path: user directories first (``$ZBVIDEO_PRESETS``, XDG config), then shipped."""
    dirs: list[tuple[Path, str]] = []
    env = os.environ.get("ZBVIDEO_PRESETS")
    if env:
        dirs += [(Path(os.path.expanduser(d)), "user") for d in env.split(os.pathsep) if d]
    xdg = os.environ.get("XDG_CONFIG_HOME") or str(Path(os.path.expanduser("~/.config")))
    dirs.append((Path(xdg) / "zbvideo" / "presets", "user"))
    dirs.append((shipped_dir(), "shipped"))
    return dirs


def _candidates() -> dict[str, tuple[Path, str]]:
    """Every preset name → its file (first in the search path wins)."""
    found: dict[str, tuple[Path, str]] = {}
    for d, origin in preset_dirs():
        if not d.is_dir():
            continue
        for f in sorted(d.glob("*.toml")):
            found.setdefault(f.stem, (f, origin))
    return found


def list_presets() -> list[Preset]:
    """All presets on the search path, sorted by name (invalid files raise ConfigError)."""
    return [load_preset_file(p, o) for _, (p, o) in sorted(_candidates().items())]


def find_preset(name: str) -> Path:
    """The file of a preset name, or of a path given directly.

    Raises
    ------
    ConfigError
        Listing the available presets when the name is unknown.
    """
    p = Path(os.path.expanduser(name))
    if p.suffix == ".toml" or os.sep in name or (os.altsep and os.altsep in name):
        if not p.is_file():
            raise ConfigError("preset file not found", filename=p)
        return p
    found = _candidates()
    if name in found:
        return found[name][0]
    near = difflib.get_close_matches(name, list(found), n=1, cutoff=0.5)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    names = ", ".join(sorted(found)) or "none"
    raise ConfigError(f"unknown preset {name!r}{hint} (available: {names}; or give a "
                      "preset file path)")


def load_preset(name: str) -> Preset:
    """Load a preset by name (search path) or by file path."""
    path = find_preset(name)
    origin = dict(_candidates().values()).get(path, "file")
    return load_preset_file(path, origin)


# -- merging --------------------------------------------------------------------------------------
def merge_settings(explicit: Mapping[str, Any], preset: Mapping[str, Any] | None
                   ) -> dict[str, Any]:
    """Lay explicit settings over a preset's (see the module docstring for the groups)."""
    out = dict(preset or {})
    if any(k in explicit for k in FOCAL_KEYS):
        for k in FOCAL_KEYS:
            out.pop(k, None)
    if any(k in explicit for k in LAMBDA_KEYS):
        for k in LAMBDA_KEYS:
            out.pop(k, None)
    if "codec" in explicit:  # another encoder: the preset's quality and speed do not apply
        for k in ENCODER_KEYS:
            out.pop(k, None)
    out.update(explicit)
    return out
