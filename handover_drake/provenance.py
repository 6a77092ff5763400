"""Where a measurement was made: the machine's CPU model, its load and the source's git commit.

The benchmarks, the results pipeline (``tools/reproduce.py``) and the golden logs stamp
what they write with these, so that a number can be traced to the machine and the code.
"""

from __future__ import annotations

import os
import platform
import subprocess
import time
from importlib.metadata import version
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


def run_stamp(folder, exclude=()) -> dict:
    """Where and when a measurement starts: the commit of the checkout at ``folder`` (and
    whether its tracked files had changes, leaving out the pathspecs ``exclude``), the UTC
    date, the CPU model, the cores, the load average now, and the Python, Drake and numpy
    versions. The caller adds ``load_average_end`` when it is done."""
    status = git(folder, "status", "--porcelain", "--untracked-files=no", "--", ".",
                 *(f":(exclude){path}" for path in exclude))
    return {
        "commit": git(folder, "rev-parse", "--short=10", "HEAD") or "unknown",
        "tree_had_changes": bool(status),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "load_average_start": load_average(),
        "python": platform.python_version(),
        "drake": version("drake"),
        "numpy": version("numpy"),
    }


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages, to two decimals."""
    return [round(x, 2) for x in os.getloadavg()]
