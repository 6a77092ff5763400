"""Command-line interface: ``handover-drake <command> ...``.

This module only parses arguments and calls library functions. Every command
prints a short human summary and writes ``summary.json`` beside its other
outputs. Errors a user can cause are reported in one line on stderr with a
non-zero exit status, never as a traceback.

Each command is a pair of functions: ``_add_<name>(subparsers)`` declares its
arguments and ``_run_<name>(args)`` runs it; ``COMMANDS`` lists the pairs.
"""

from __future__ import annotations

import argparse
import sys

from handover_drake import __version__
from handover_drake.errors import HandoverError

# (name, add-arguments function) pairs, filled in below; order = order in --help.
COMMANDS: list = []


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="handover-drake",
        description="Human-like robot-to-human object handovers on Drake "
        "(stable pose DS learned with SEDS, mirroring, moving targets, haptic release).",
    )
    parser.add_argument("--version", action="version", version=f"handover-drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except HandoverError as exc:
        print(f"handover-drake {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"handover-drake {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
