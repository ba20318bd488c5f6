"""The zbvideo exception tree.

Every error zbvideo raises on purpose derives from :class:`ZbVideoError`. Like
PyAV, each concrete class also inherits the builtin exception that matches it
(``ValueError``, ``FileNotFoundError`` ...), so callers that already catch the
builtin keep working. Messages name the file, frame or key at fault and say
what to do; the CLI prints them as one line and exits with
:attr:`ZbVideoError.exit_code`.
"""

from __future__ import annotations


class ZbVideoError(Exception):
    """Root of all zbvideo errors.

    Attributes
    ----------
    exit_code : int
        Exit status the command line uses for this error (2: invalid argument
        or file; 1: failure while processing).
    """

    exit_code: int = 1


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
