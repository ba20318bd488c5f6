"""The studio's settings as a preset file (``zbvideo presets``' TOML format).

:func:`constant_lambda` reduces the page's λ (keys, μ, directions or one λ) to what
a preset can hold, one λ, one ``lambda_at`` field or one μ, and refuses keys that
vary over time; :func:`preset_toml` writes the camera, lens, correction and encoder
settings in the tables :mod:`zbvideo.presets` reads (:data:`~zbvideo.presets.SECTIONS`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.projection import LambdaField

__all__ = ["CAMERA_KEYS", "CORRECTION_KEYS", "ENCODER_KEYS", "constant_lambda", "preset_toml"]

#: Settings written to each table (in this order); ``lens``/``lens_model`` go to ``[lens]``.
CAMERA_KEYS = ("hfov", "vfov", "dfov", "focal_mm", "sensor_mm", "focal_px", "focal_35mm",
               "principal", "pixel_aspect")
CORRECTION_KEYS = ("lambda", "lambda_at", "mu", "profile", "framing", "interp", "zoom")
ENCODER_KEYS = ("codec", "crf", "encoder_preset")


def constant_lambda(keys: Sequence[Any]) -> dict[str, Any]:
    """The one λ setting that keys constant over time amount to.

    Parameters
    ----------
    keys : sequence of zbvideo.studio.session.Key
        The page's keys (at least one).

    Returns
    -------
    dict
        ``{"lambda": λ}`` when no key gives a direction (or all directions have one
        λ), else ``{"lambda_at": LambdaField}`` (each key's λ at every direction any key
        gives; a key lacking a direction uses its global λ there, as the keyframe format
        says).

    Raises
    ------
    InvalidArgumentError
        The keys give different λ at some direction (one line: a preset holds one λ).
    """
    union = sorted({d for k in keys for d, _ in k.directions})
    rows = []
    for k in keys:
        given = dict(k.directions)
        rows.append(tuple(given.get(d, k.lam) for d in union) if union else (k.lam,))
    first = rows[0]
    for k, row in zip(keys, rows, strict=True):
        if any(abs(a - b) > 1e-9 for a, b in zip(row, first, strict=True)):
            where = "" if not union else " at some direction"
            raise InvalidArgumentError(
                f"the keys vary over time (λ{where} differs at {k.time:g} s from the first "
                "key): a preset holds one λ, one λ per direction or one μ; make the keys "
                "equal, or delete them, or save the keys as a keyframe file instead")
    if not union or len(set(first)) == 1:
        return {"lambda": float(first[0])}
    return {"lambda_at": LambdaField.from_pairs(list(zip(union, first, strict=True)))}


def _toml_str(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's; DEL escaped too)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise InvalidArgumentError(f"{ascii(text)[:80]}: a name with bytes that are not UTF-8 "
                                   "cannot go in a preset") from None
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(value: Any) -> str:
    if isinstance(value, LambdaField):
        inner = ", ".join(f"{_toml_str(_angle(a))} = {float(v)!r}"
                          for a, v in zip(value.angles_deg, value.values, strict=True))
        return f"{{ {inner} }}"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InvalidArgumentError(f"{value!r} cannot go in a preset")
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return _toml_str(str(value))


def _angle(deg: float) -> str:
    return f"{deg:g}" if float(f"{deg:g}") == deg else repr(float(deg))


def preset_toml(settings: Mapping[str, Any], description: str,
                left_out: Sequence[str] = ()) -> str:
    """A preset file (TOML) holding ``settings``.

    Parameters
    ----------
    settings : mapping
        Flat settings (keys of :data:`zbvideo.presets.SETTINGS`; others are left out):
        the camera keys go to ``[camera]``, ``lens`` (made absolute) and ``lens_model``
        to ``[lens]``, λ/μ, framing, interpolation, profile and zoom to
        ``[correction]``, the encoder's to ``[encoder]``.
    description : str
        The preset's one-line description.
    left_out : sequence of str
        Flags the preset cannot hold (named in a comment).

    Returns
    -------
    str
        The file's text (``schema_version = 1``).
    """
    lines = ["# preset written by zbvideo studio", "schema_version = 1",
             f"description = {_toml_str(description)}"]
    if left_out:
        lines.append(f"# not kept (a preset holds no such setting): {', '.join(left_out)}")
    tables: list[tuple[str, list[tuple[str, Any]]]] = [
        ("camera", [(k, settings[k]) for k in CAMERA_KEYS if k in settings]),
        ("lens", ([("file", str(Path(settings["lens"]).expanduser().resolve()))]
                  if "lens" in settings else [])
         + ([("model", settings["lens_model"])] if "lens_model" in settings else [])),
        ("correction", [(k, settings[k]) for k in CORRECTION_KEYS if k in settings]),
        ("encoder", [(k, settings[k]) for k in ENCODER_KEYS if k in settings]),
    ]
    for name, items in tables:
        if items:
            lines += ["", f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in items]
    return "\n".join(lines) + "\n"
