"""The zbvideo exception tree.

Every error zbvideo raises on purpose derives from :class:`ZbVideoError`. Like
PyAV, each concrete class also inherits the builtin exception that matches it
(``ValueError``, ``FileNotFoundError`` ...), so callers that already catch the
builtin keep working. Messages name the file, frame or key at fault and say
what to do; the file and frame are also attributes (``filename``, ``frame``,
``pts``; ``key`` for a config key), and the text is built from them. The CLI
prints the text as one line and exits with :attr:`ZbVideoError.exit_code`.
"""

from __future__ import annotations

import os
from typing import Any


class ZbVideoError(Exception):
    """Root of all zbvideo errors.

    The text is built from the reason and where it happened:
    ``"{filename}: frame {frame} (pts {pts}): {message}"``, each part only
    when known, so a program can read the file and frame at fault from the
    attributes (like PyAV's ``FFmpegError.filename``) instead of the text.

    Parameters
    ----------
    message : str
        The reason and what to do, without the file or frame.
    filename : str or os.PathLike, optional
        The file at fault.
    frame : int, optional
        0-based index of the video frame at fault.
    pts : int, optional
        That frame's presentation timestamp (stream time base).
    key : str, optional
        The setting or config key at fault (the message names it in context).

    Attributes
    ----------
    message, filename, frame, pts, key
        As given; ``filename`` as a str.
    exit_code : int
        Exit status the command line uses for this error (2: invalid argument
        or file; 1: failure while processing).
    """

    exit_code: int = 1

    def __init__(self, message: str = "", *, filename: str | os.PathLike[str] | None = None,
                 frame: int | None = None, pts: int | None = None,
                 key: str | None = None) -> None:
        self.message = message
        self.frame = frame
        self.pts = pts
        self.key = key
        place = [] if filename is None else [os.fspath(filename)]
        if frame is not None:
            place.append(f"frame {frame}" + ("" if pts is None else f" (pts {pts})"))
        super().__init__(": ".join([*place, message]))
        self.filename = None if filename is None else os.fspath(filename)

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""

    def __reduce__(self) -> tuple[Any, ...]:  # keyword attributes survive pickling
        return (_rebuild, (type(self), self.message, self.filename, self.frame, self.pts,
                           self.key))


def _rebuild(cls: type[ZbVideoError], message: str, filename: str | None, frame: int | None,
             pts: int | None, key: str | None) -> ZbVideoError:
    return cls(message, filename=filename, frame=frame, pts=pts, key=key)


class InvalidArgumentError(ZbVideoError, ValueError):
    """A parameter is out of range or inconsistent (exit status 2)."""

    exit_code = 2


class GeometryError(InvalidArgumentError):
    """A camera, lens or transformation cannot be built from the given values."""


class InputFileError(ZbVideoError, OSError):
    """An input file is missing, unreadable or not of a supported kind (exit 2)."""

    exit_code = 2


class OutputFileError(ZbVideoError, OSError):
    """The output path is not acceptable (exists, equals the input ...; exit 2)."""

    exit_code = 2


class DecodeError(ZbVideoError, RuntimeError):
    """Media could not be decoded while processing (exit status 1)."""


class EncodeError(ZbVideoError, RuntimeError):
    """Media could not be encoded or written while processing (exit status 1)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, unwound like Ctrl-C so temporary outputs are removed (exit status 143)."""


class ConfigError(InvalidArgumentError):
    """A preset, keyframe or job file is invalid (exit status 2)."""
