"""The command-line entry point: version, help, one-line errors."""

from __future__ import annotations

import subprocess
import sys

from handover_drake import __version__
from handover_drake.cli import COMMANDS, build_parser


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "handover_drake.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_version():
    out = run_cli("--version")
    assert out.returncode == 0
    assert out.stdout.strip() == f"handover-drake {__version__}"


def test_help_lists_exactly_the_built_commands():
    out = run_cli("--help")
    assert out.returncode == 0
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    names = set(sub.choices)
    assert len(names) == len(COMMANDS)
    for name in names:
        assert name in out.stdout


def test_unknown_command_fails_without_traceback():
    out = run_cli("no-such-command")
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
    assert "invalid choice" in out.stderr
