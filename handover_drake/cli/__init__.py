"""Command-line interface: ``handover-drake <command> ...``.

This package only parses arguments and calls library functions. Every command
prints a short human summary and writes ``summary.json`` beside its other
outputs. Errors a user can cause are reported in one line on stderr with a
non-zero exit status, never as a traceback.

Each command is a pair of functions: ``_add_<name>(subparsers)`` declares its
arguments and ``_run_<name>(args)`` runs it; the command modules (``learning``,
``simulation``, ``evaluation``, ``comparison``, and
:mod:`handover_drake.apps.hardware_commands`) list theirs in ``COMMANDS``, and ``--help``
lists them in the order of the work.
"""

from __future__ import annotations

import argparse
import logging
import re
import signal
import sys
import threading

from handover_drake import __version__
from handover_drake.apps.hardware_commands import HARDWARE_COMMAND_NAMES, HARDWARE_COMMANDS
from handover_drake.cli import comparison, evaluation, learning, simulation
from handover_drake.cli.arguments import check_number
from handover_drake.cli.simulation import EXIT_NOT_AS_EXPECTED
from handover_drake.errors import HandoverError

# --help lists the commands in the order of the work: learn, simulate, evaluate, scale out.
_HELP_ORDER = ("train", "convert", "simulate", "diagram", "view-mcap", "evaluate",
               "validate-mirroring", "sweep", "compare", "report", *HARDWARE_COMMAND_NAMES)
#: The commands' add-arguments functions, in the order of --help.
COMMANDS: list = sorted(
    [*learning.COMMANDS, *simulation.COMMANDS, *evaluation.COMMANDS, *comparison.COMMANDS,
     *HARDWARE_COMMANDS],
    key=lambda add: _HELP_ORDER.index(add.__name__.removeprefix("_add_").replace("_", "-")))


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors in one line (``handover-drake CMD: error: ...``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="handover-drake",
        description="Human-like robot-to-human object handovers on Drake "
        "(stable pose DS learned by stable GMR or SEDS, mirroring, moving targets, haptic "
        "release).",
        epilog="exit status: 0 success (or, for simulate, the outcome the scenario expects); "
        "1 bad input, one line on stderr; 2 a malformed command line; 3 simulate ran but the "
        "handover did not do what the scenario expects (the verdict FAILED); 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"handover-drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    parser.command_parsers = sub.choices
    return parser


class _Interrupt:
    """SIGINT seen during a command: the exception it raised may come back wrapped (a
    solver or a Drake system rethrows it as a RuntimeError), so the flag decides."""

    seen = False
    prefix = "handover-drake"  # the running command's, for a late interruption's message

    @classmethod
    def handler(cls, signum, frame):
        cls.seen = True
        raise KeyboardInterrupt


def _one_line(text: str) -> str:
    return re.sub(r"\s*\n\s*", " ", str(text)).strip()


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status. A Ctrl-C is reported as an interruption (status
    130) also when it lands while the command is being left: one held back while files were
    renamed into place is delivered as the command returns, past its own handlers."""
    _Interrupt.prefix = "handover-drake"
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print(f"{_Interrupt.prefix}: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.defaults = {a.dest: a.default for a in parser.command_parsers[args.command]._actions}
    prefix = _Interrupt.prefix = f"handover-drake {args.command}"
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, _Interrupt.handler) if in_main_thread else None
    _Interrupt.seen = False
    # Drake's INFO lines (e.g. "Meshcat listening ...") are not the command's output (a
    # filter, since importing pydrake later resets the logger's level).
    drake_log = logging.getLogger("drake")
    drake_log.addFilter(_drop_info)
    try:
        if getattr(args, "seed", None) is not None:  # every command's --seed alike
            check_number("--seed", args.seed, minimum=0, integer=True)
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if _Interrupt.seen:  # whatever a Ctrl-C came back wrapped in
            print(f"{prefix}: interrupted", file=sys.stderr)
            return 130
        if not isinstance(exc, HandoverError | OSError):
            raise
        # lazy import: the command's stack, loaded when it runs (fast --help)
        from handover_drake.fileio import os_error_message

        message = exc if isinstance(exc, HandoverError) else os_error_message(exc)
        print(f"{prefix}: error: {_one_line(message)}", file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        drake_log.removeFilter(_drop_info)


def _drop_info(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.WARNING
