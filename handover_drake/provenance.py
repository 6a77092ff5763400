"""Where a measurement was made: the machine's CPU model and the source's git commit.

The benchmarks, the results pipeline (``tools/reproduce.py``) and the golden logs stamp
what they write with these, so that a number can be traced to the machine and the code.
"""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), or what :mod:`platform` knows of it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def git(folder, *args) -> str | None:
    """The output of ``git args`` run in ``folder``, or ``None`` outside a checkout."""
    try:
        run = subprocess.run(["git", *args], cwd=folder, capture_output=True, text=True)
    except OSError:
        return None
    return run.stdout.strip() if run.returncode == 0 else None
