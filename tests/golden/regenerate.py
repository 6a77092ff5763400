"""Golden logs of the scenario presets: record them, and compare a new run against them.

The golden logs pin the simulated behaviour of the handover diagram: what the plant did
(both hands' and the object's paths, the arms' measured joint positions, the finger
positions, both wrists' load estimates) every 10 ms, and the event times. A restructuring
of the diagram must reproduce them (``tests/test_golden.py``); a deliberate change of
behaviour regenerates them, from the repository root::

    .venv/bin/python tests/golden/regenerate.py            # every preset of PRESETS
    .venv/bin/python tests/golden/regenerate.py moving     # one preset

and says so in its commit. Each preset is stored as ``tests/data/golden/NAME.npz``
(float64, compressed).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

#: Presets with a golden log; the first ones run in the default test suite.
PRESETS = ("moving", "replay_human", "fixed", "mixed")
FOLDER = Path(__file__).resolve().parents[1] / "data" / "golden"
#: Logged signals kept (plant-derived, plus the load estimates the release acts on).
SIGNALS = (
    "t", "giver_pose", "receiver_pose", "object_pose", "giver_fingers", "receiver_fingers",
    "giver_load", "receiver_load",
)
#: Tolerances of the comparison: positions and joint angles (m, rad), loads (N), event
#: times (s).
PATH_TOLERANCE = 1e-9
LOAD_TOLERANCE = 1e-6
EVENT_TOLERANCE = 1e-12


def record(preset: str) -> dict[str, np.ndarray]:
    """Simulate ``preset`` and return its golden arrays."""
    from handover_drake.scenario.simulate import simulate

    result = simulate(preset)
    logs = result.logs
    out = {k: np.asarray(logs[k], float) for k in SIGNALS}
    # Measured joint positions (the receiver's arm: 7, a floating mount: 6 coordinates).
    out["giver_q"] = np.asarray(logs["giver_joints"], float)[:, :7]
    nq = 7 if result.scenario.receiver.behaviour in ("arm_ds", "fixed_site") else 6
    out["receiver_q"] = np.asarray(logs["receiver_joints"], float)[:, :nq]
    for name, value in result.events.items():
        out[f"event_{name}"] = np.float64(value)
    return out


def path(preset: str) -> Path:
    return FOLDER / f"{preset}.npz"


def load(preset: str) -> dict[str, np.ndarray]:
    with np.load(path(preset)) as data:
        return {k: np.array(data[k]) for k in data.files}


def differences(golden: dict, new: dict) -> dict[str, float]:
    """Largest absolute difference per array (inf when shapes differ or NaN-ness differs)."""
    out = {}
    for key in sorted(set(golden) | set(new)):
        if key not in golden or key not in new:
            out[key] = math.inf
            continue
        a, b = np.asarray(golden[key], float), np.asarray(new[key], float)
        if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
            out[key] = math.inf
            continue
        both = ~np.isnan(a)
        out[key] = float(np.max(np.abs(a[both] - b[both]), initial=0.0))
    return out


def tolerance(key: str) -> float:
    if key.startswith("event_") or key == "t":
        return EVENT_TOLERANCE
    if key.endswith("_load"):
        return LOAD_TOLERANCE
    return PATH_TOLERANCE


def main(argv: list[str]) -> int:
    from handover_drake.fileio import atomic_path

    FOLDER.mkdir(parents=True, exist_ok=True)
    for preset in argv or PRESETS:
        arrays = record(preset)
        with atomic_path(path(preset), suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)
        print(f"{path(preset)}: {len(arrays['t'])} samples, {path(preset).stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
