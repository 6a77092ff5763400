"""A sweep's files: ``episodes.csv`` appended row by row (a torn last line cut off on
resume) and read back, and ``sweep.json``, the settings a resume must match."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from handover_drake.errors import HandoverError
from handover_drake.scenario.config import scenario_to_yaml

CSV_NAME = "episodes.csv"
#: Subfolder of the episodes' MCAP logs (``sweep --record``).
RECORDINGS_NAME = "recordings"
SETTINGS_NAME = "sweep.json"
SUMMARY_NAME = "summary.json"

_START_OVER = "to start the sweep over, or use a new --out folder"


def read_rows(path) -> list[dict]:
    """The complete rows of an episodes CSV (a truncated last line is ignored)."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise HandoverError(
            f"{path} is not a sweep's episode table (not UTF-8 text); move it away {_START_OVER}"
        ) from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    try:
        rows = list(csv.DictReader(io.StringIO(text)))
    except csv.Error as exc:
        raise HandoverError(
            f"{path} is not a sweep's episode table ({exc}); move it away {_START_OVER}"
        ) from None
    if rows and "episode" not in rows[0]:
        raise HandoverError(
            f"{path} has no 'episode' column, so it is not a sweep's episode table; move it "
            f"away {_START_OVER}"
        )
    return [r for r in rows if str(r.get("episode") or "").isdigit()]


def open_csv(path: Path, columns: list[str]):
    """Open the CSV for appending (header checked or written; a torn last line cut off)."""
    if path.exists() and path.stat().st_size > 0:
        with open(path, "rb+") as f:
            data = f.read()
            if not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)
        with open(path, newline="") as f:
            header = next(csv.reader(f), None)
        if header is not None and header != columns:
            raise HandoverError(
                f"{path} holds episodes with other columns; use a new --out folder"
            )
        f = open(path, "a", newline="")
        if header is None:
            csv.writer(f).writerow(columns)
        return f
    f = open(path, "w", newline="")
    csv.writer(f).writerow(columns)
    f.flush()
    return f


def csv_cell(value) -> Any:
    """A row's value as the CSV writes it (empty for None and non-finite numbers)."""
    if value is None:
        return ""
    if isinstance(value, float | np.floating):
        return "" if not math.isfinite(value) else repr(round(float(value), 6))
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    return value


def sweep_settings(scenario, seed, randomize, episode_name, model) -> dict:
    """What ``sweep.json`` holds: what a resumed sweep must run with."""
    try:
        scenario_text = scenario_to_yaml(scenario)
    except Exception:  # a scenario that cannot be dumped: compare by repr
        scenario_text = repr(scenario)
    return {
        "scenario": getattr(scenario, "name", str(scenario)),
        "scenario_yaml": scenario_text,
        "seed": int(seed),
        "randomize": json.loads(json.dumps(dataclasses.asdict(randomize))),
        "episode_function": episode_name,
        "model": model or "default",
    }


def check_resume(out: Path, settings: dict) -> None:
    """Refuse to resume the sweep in ``out`` if its ``sweep.json`` is unreadable or holds
    other settings (nothing to check in a new folder)."""
    settings_path = out / SETTINGS_NAME
    if not settings_path.exists():
        return
    try:
        previous = json.loads(settings_path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as exc:
        raise HandoverError(
            f"{settings_path} is corrupt ({type(exc).__name__}), so the sweep in {out} "
            f"cannot be resumed; delete it {_START_OVER}"
        ) from None
    if not isinstance(previous, dict):
        raise HandoverError(
            f"{settings_path} does not hold a sweep's settings; delete it {_START_OVER}"
        )
    if previous != settings:
        changed = sorted(k for k in settings if (previous or {}).get(k) != settings[k])
        raise HandoverError(
            f"{out} holds a sweep with other settings ({', '.join(changed)}); resume it "
            "with the same settings or use a new --out folder"
        )
