"""The command-line entry point: version, help, one-line errors."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from handover_drake import __version__
from handover_drake.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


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


def _readme_commands() -> list[str]:
    """The commands of the README's command table, in its order."""
    names = re.findall(r"^\| `handover-drake ([a-z-]+)", README.read_text(), flags=re.M)
    return list(dict.fromkeys(names))


def _help_commands(text: str) -> list[str]:
    """The command names `--help` lists under COMMAND, in its order."""
    block = text.split("COMMAND\n", 2)[-1].split("\noptions:")[0]
    return re.findall(r"^    ([a-z][a-z-]*)", block, flags=re.M)


def test_help_lists_exactly_the_documented_commands(capsys):
    documented = _readme_commands()
    assert len(documented) >= 7 and "train" in documented and "report" in documented
    out = run_cli("--help")
    assert out.returncode == 0
    assert _help_commands(out.stdout) == documented
    for name in documented:  # each one parses its own --help
        with pytest.raises(SystemExit) as done:
            main([name, "--help"])
        assert done.value.code == 0
        assert f"usage: handover-drake {name}" in capsys.readouterr().out


def test_unknown_command_fails_without_traceback():
    out = run_cli("no-such-command")
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
    assert "invalid choice" in out.stderr
