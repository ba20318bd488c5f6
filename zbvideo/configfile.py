"""Reading the files users write (presets, keyframes, batch jobs, lens files), with one-line
errors.

Every message names the file (and, through ``where``, the table and key at
fault) so the CLI can print it as is and exit with status 2. Config files must be
regular files of at most :data:`MAX_CONFIG_BYTES` (a FIFO, a device such as
``/dev/zero`` or a directory is refused before anything is read, so nothing hangs); a
UTF-8 byte-order mark is allowed; integers beyond :data:`MAX_CONFIG_INT` are refused at
parse time, before any conversion to float could overflow.
"""

from __future__ import annotations

import difflib
import os
import stat
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from zbvideo.errors import ConfigError

__all__ = ["MAX_CONFIG_BYTES", "MAX_CONFIG_INT", "parse_json", "parse_toml", "read_config_bytes",
           "read_config_text", "unknown_key"]

#: Largest config file read (bytes): far above any preset, keyframe, job or lens file.
MAX_CONFIG_BYTES = 16 << 20

#: Largest integer magnitude a config may hold (2**53: every such integer is exact as a
#: float; no setting needs more).
MAX_CONFIG_INT = 1 << 53


def read_config_bytes(path: str | Path, what: str, limit: int = MAX_CONFIG_BYTES) -> bytes:
    """The bytes of a config file that must be a regular file of at most ``limit`` bytes.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for messages (``"preset"``, ``"keyframe file"`` ...).
    limit : int
        Largest size accepted, in bytes.

    Raises
    ------
    ConfigError
        If the file is missing, unreadable, not a regular file or too large.
    """
    p = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer (it is refused below).
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ConfigError(f"{what} not found", filename=p) from None
    except OSError as exc:
        raise ConfigError(f"cannot read the {what} ({exc.strerror or exc})", filename=p) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise ConfigError(f"the {what} is not a regular file (a directory, FIFO or "
                          "device); give a file", filename=p)
    with os.fdopen(fd, "rb") as fh:
        if st.st_size > limit:
            raise ConfigError(f"the {what} is {st.st_size} bytes, more than a {what} "
                              f"can be ({limit} bytes); is it the right file?", filename=p)
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise ConfigError(f"cannot read the {what} ({exc.strerror or exc})",
                              filename=p) from None
    if len(data) > limit:  # grew while being read
        raise ConfigError(f"the {what} is more than {limit} bytes; is it the right file?",
                          filename=p)
    return data


def read_config_text(path: str | Path, what: str, limit: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text (a leading byte-order mark dropped) of a config file.

    See :func:`read_config_bytes` for the checks and the errors raised.
    """
    data = read_config_bytes(path, what, limit)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"the {what} is not UTF-8 text (byte {exc.start}: "
                          f"{data[exc.start:exc.start + 1]!r}); is it the right file?",
                          filename=Path(path)) from None


def _check_ints(value: Any, source: str, where: str) -> None:
    """Refuse integers whose magnitude passes :data:`MAX_CONFIG_INT` (names the key)."""
    if isinstance(value, bool):
        return
    if isinstance(value, int):
        if abs(value) > MAX_CONFIG_INT:
            raise ConfigError(f"{where or 'a value'} is an integer too large "
                              f"(more than {MAX_CONFIG_INT}); give a sensible number",
                              filename=source, key=where or None)
    elif isinstance(value, dict):
        for k, v in value.items():
            # A key with a line break or control character is quoted: messages stay one line.
            name = str(k) if str(k).isprintable() else repr(str(k))
            _check_ints(v, source, f"{where}.{name}" if where else name)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_ints(v, source, f"{where}[{i}]")


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text; ``source`` names the file in the error.

    A leading byte-order mark is dropped; integers beyond :data:`MAX_CONFIG_INT` are
    refused naming their key.
    """
    try:
        doc = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})", filename=source) from None
    _check_ints(doc, source, "")
    return doc


def _json_int(text: str) -> int:
    # Checked on the digits, before int() (which refuses > 4300 digits with ValueError).
    if len(text.lstrip("-")) > 16 or abs(int(text)) > MAX_CONFIG_INT:
        raise ValueError(f"integer {text[:20]}{'...' if len(text) > 20 else ''} is too large")
    return int(text)


def parse_json(text: str, source: str, what: str = "file") -> Any:
    """Parse JSON text, refusing integers beyond :data:`MAX_CONFIG_INT` and NaN/Infinity.

    Raises
    ------
    ConfigError
        Naming ``source`` and what is wrong.
    """
    def constant(name: str) -> float:
        raise ValueError(f"{name} is not a number JSON allows")

    import json

    try:
        return json.loads(text.removeprefix("\ufeff"), parse_int=_json_int,
                          parse_constant=constant)
    except RecursionError:
        raise ConfigError(f"the {what} is nested too deeply", filename=source) from None
    except ValueError as exc:
        raise ConfigError(f"not a valid JSON {what} ({exc})", filename=source) from None


def unknown_key(key: str, allowed: Iterable[str], where: str) -> ConfigError:
    """A ConfigError for an unknown key, suggesting the nearest allowed one."""
    allowed = list(allowed)
    near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return ConfigError(f"{where}: unknown key {key!r}{hint} (allowed: {', '.join(allowed)})",
                       key=key)
