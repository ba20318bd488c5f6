"""``zbvideo lenses search TEXT``: lenses of lensfun's database (needs ``zbvideo[lensfun]``)."""

from __future__ import annotations

import argparse
import sys

from zbvideo.cli.common import print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``lenses`` subcommand."""
    p = sub.add_parser(
        "lenses", help="search lensfun's lens database (for --lensfun)",
        description="Lenses of lensfun's database (shipped with lensfunpy: pip install "
                    "'zbvideo[lensfun]'), for --lensfun MAKER MODEL.")
    ps = p.add_subparsers(dest="lenses_command", metavar="ACTION", parser_class=type(p))
    ps.required = True
    sp = ps.add_parser("search", help="the lenses whose maker and model hold every word: "
                                      "maker | model | focal range | type, distortion | crop")
    sp.add_argument("text", metavar="TEXT", nargs="+", help="words, e.g. 10-22 or samyang fish")
    sp.add_argument("--json", action="store_true", help="print one JSON document instead")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``lenses``; returns the exit status (1 when nothing matches)."""
    from zbvideo.lensdb import search_lenses

    found = search_lenses(" ".join(args.text))
    if args.json:
        print_json([m.describe() for m in found])
    else:
        for m in found:
            sys.stdout.write(m.line() + "\n")
        if not found:
            sys.stderr.write(f"zbvideo: no lens of lensfun's database matches "
                             f"{' '.join(args.text)!r}; try fewer or shorter words\n")
    return 0 if found else 1
