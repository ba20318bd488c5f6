"""Entry point of the ``zbvideo`` command.

Each subcommand lives in its own module of :mod:`zbvideo.cli` and exposes
``register(subparsers)`` (adds its parser, sets ``func``) and a ``run(args)``
returning the exit status. ``main`` turns zbvideo errors into one line on
stderr and their exit status (2 for invalid arguments or files), and Ctrl-C
into status 130, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import pkgutil
import signal
import sys
import threading
from collections.abc import Sequence

import zbvideo
from zbvideo.errors import Terminated, ZbVideoError

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def _get_values(self, action: argparse.Action, arg_strings: list[str]) -> object:
        # Python 3.11's argparse turns "--flag=--" into an empty list for a one-value flag
        # (then a traceback further on); it is a missing value.
        if action.nargs is None and action.option_strings and arg_strings == ["--"]:
            self.error(f"argument {'/'.join(action.option_strings)}: expected a value, "
                       "not '--'")
        return super()._get_values(action, arg_strings)

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"zbvideo: error: {message} (see zbvideo {self.prog.split()[-1]} -h)\n"
                         if " " in self.prog else f"zbvideo: error: {message} (see zbvideo -h)\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every subcommand module found in :mod:`zbvideo.cli`."""
    parser = _Parser(prog="zbvideo", description=(
        "Correct perceptual distortion in wide-angle pictures and footage "
        "(Zorin & Barr, SIGGRAPH 1995)."))
    parser.add_argument("--version", action="version", version=f"zbvideo {zbvideo.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    import zbvideo.cli as pkg

    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if info.name in ("main", "common") or info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"zbvideo.cli.{info.name}")
        register = getattr(mod, "register", None)
        if register is not None:
            register(sub)
    return parser


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def _names_printable() -> None:
    """Let standard output print file names that are not UTF-8 as the bytes they are.

    Such a name reaches Python with lone surrogates (``surrogateescape``); a UTF-8
    locale's strict standard output would raise on it (``UnicodeEncodeError``).
    """
    for stream in (sys.stdout, sys.stderr):
        if getattr(stream, "errors", None) == "strict" and hasattr(stream, "reconfigure"):
            with contextlib.suppress(ValueError, AttributeError, OSError):
                stream.reconfigure(errors="surrogateescape" if stream is sys.stdout
                                   else "backslashreplace")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    _names_printable()
    parser = build_parser()
    args = parser.parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    else:  # pragma: no cover - signals can only be set from the main thread
        previous = None
    try:
        if getattr(args, "json", False):
            from zbvideo.cli.common import check_stdout

            check_stdout()  # before any work: a summary that cannot be printed is refused
        return int(args.func(args) or 0)
    except ZbVideoError as exc:
        sys.stderr.write(f"zbvideo: error: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt as exc:
        # A batch says what it finished; a single job never leaves a partial output.
        msg = getattr(exc, "message", None) or ("interrupted; nothing was written under the "
                                                "output name")
        sys.stderr.write(f"zbvideo: {msg}\n")
        return 143 if isinstance(exc, Terminated) or getattr(exc, "terminated", False) else 130
    except BrokenPipeError:
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
