"""Reading the TOML files users write (presets, keyframes, batch jobs), with one-line errors.

Every message names the file (and, through ``where``, the table and key at
fault) so the CLI can print it as is and exit with status 2.
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from zbvideo.errors import ConfigError

__all__ = ["parse_toml", "read_config_text", "unknown_key"]


def read_config_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of a config file.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for messages (``"preset"``, ``"keyframe file"`` ...).

    Raises
    ------
    ConfigError
        If the file is missing or unreadable.
    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} not found", filename=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the {what} ({exc})", filename=p) from None


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text; ``source`` names the file in the error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})", filename=source) from None


def unknown_key(key: str, allowed: Iterable[str], where: str) -> ConfigError:
    """A ConfigError for an unknown key, suggesting the nearest allowed one."""
    allowed = list(allowed)
    near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return ConfigError(f"{where}: unknown key {key!r}{hint} (allowed: {', '.join(allowed)})",
                       key=key)
