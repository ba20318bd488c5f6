"""``zbvideo studio INPUT``: a local page to scrub a clip and set λ, directions and keys.

Parses the flags and calls :mod:`zbvideo.studio` (the session, then the server).
"""

from __future__ import annotations

import argparse
import sys

from zbvideo.cli.common import add_color_args, add_geometry_args, settings_from_args
from zbvideo.errors import InvalidArgumentError

__all__ = ["register", "run"]

#: Flags the page sets itself, left out of the equivalent command it shows.
_PAGE_DESTS = frozenset({"lam", "lambda_at", "mu", "keyframes", "framing", "interp"})
#: The studio's own flags.
_OWN_DESTS = frozenset({"input", "save", "save_preset", "overwrite", "port", "bind", "plan",
                        "func", "command", "help", "_actions"})


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``studio`` subcommand."""
    p = sub.add_parser(
        "studio", help="a local web page to scrub a clip and choose λ, directions and keys",
        description="Serve a page on this machine (127.0.0.1) to scrub a video, drag λ, set "
                    "per-direction λ and keys over time, and save them as a keyframe file; "
                    "the frames are corrected by the same code as `zbvideo preview` and "
                    "`zbvideo correct`. Prints the page's URL (with its access token).")
    p.add_argument("input", metavar="INPUT", help="input video")
    add_geometry_args(p)
    add_color_args(p)
    p.add_argument("--save", metavar="FILE",
                   help="where the page saves the keys (a keyframe TOML file; its directory "
                        "must exist); the only file the studio writes; an existing file "
                        "needs --overwrite")
    p.add_argument("--save-preset", metavar="FILE.toml",
                   help="where the page's 'save as preset' writes the camera, lens and λ "
                        "settings (a preset TOML file for --preset FILE; its directory must "
                        "exist); an existing file needs --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="let the first save replace an existing --save or --save-preset file")
    p.add_argument("--port", type=int, default=8765,
                   help="port to listen on (default 8765; 0: any free port)")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address to listen on (default 127.0.0.1, this machine only)")
    p.add_argument("--plan", action="store_true",
                   help="plan the clip as `zbvideo plan` does (in the background) and offer its "
                        "detections as an overlay")
    p.set_defaults(func=run, _actions=tuple(p._actions))


def _flags(args: argparse.Namespace) -> list[str]:
    """The camera, lens, preset and colour flags given, as command-line words."""
    out: list[str] = []
    for a in args._actions:
        if a.dest in _PAGE_DESTS or a.dest in _OWN_DESTS or not a.option_strings:
            continue
        v = getattr(args, a.dest, None)
        if v is None:
            continue
        if a.nargs == 0:
            out.append(a.option_strings[0])
        else:
            out += [a.option_strings[0], str(v)]
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``studio``; returns the exit status (130 on Ctrl-C, via the main handler)."""
    from zbvideo.studio import make_server, open_studio, serve

    if not 0 <= args.port <= 65535:
        raise InvalidArgumentError(f"--port {args.port} is not a port number (0 to 65535)")
    if args.overwrite and args.save is None and args.save_preset is None:
        raise InvalidArgumentError("--overwrite is for --save: give --save FILE.toml too")
    session = open_studio(args.input, settings_from_args(args), save=args.save,
                          overwrite=args.overwrite, preset=args.save_preset,
                          flags=_flags(args))
    try:
        server = make_server(session, args.bind, args.port, plan=args.plan)
    except BaseException:
        session.close()
        raise
    if not server.loopback:
        sys.stderr.write(f"zbvideo: warning: the studio listens on {args.bind}, not only on "
                         "this machine: anyone who can reach it and has the URL sees the "
                         "clip and can save keys\n")
    serve(server)
    return 0
