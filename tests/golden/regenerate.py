"""Golden logs of the scenario presets: record them, and compare a new run against them.

The golden logs pin the simulated behaviour of the handover diagram: what the plant did
(both hands' and the object's paths, the arms' measured joint positions, the finger
positions, both wrists' load estimates) every 10 ms, the event times and the outcome. A
restructuring of the diagram must reproduce them (``tests/test_golden.py``) within
tolerances that mean something physically (:func:`tolerance`), not to the bit: the
files are made on one machine and compared on others, whose BLAS kernels, compilers and
summation orders move the paths by rounding. A deliberate change of behaviour regenerates
them, from the repository root::

    .venv/bin/python tests/golden/regenerate.py            # every preset of PRESETS
    .venv/bin/python tests/golden/regenerate.py moving     # one preset

and says so in its commit. Each preset is stored as ``tests/data/golden/NAME.npz``
(float64, compressed) with ``made_on``: the commit, date, CPU, BLAS kernel and library
versions of the run that wrote it.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import platform
import sys
from pathlib import Path

import numpy as np

from handover_drake.provenance import cpu_model
from handover_drake.provenance import git as run_git

#: Presets with a golden log; the first ones run in the default test suite.
PRESETS = ("moving", "replay_human", "fixed", "mixed")
FOLDER = Path(__file__).resolve().parents[1] / "data" / "golden"
#: Logged signals kept (plant-derived, plus the load estimates the release acts on).
SIGNALS = (
    "t", "giver_pose", "receiver_pose", "object_pose", "giver_fingers", "receiver_fingers",
    "giver_load", "receiver_load",
)
#: Positions and joint angles (m, rad): a micrometre is a thousand times below the
#: smallest length the handover logic acts on (millimetres of finger travel, centimetres
#: of reach tolerance) and far above what rounding moves them by when the same diagram
#: runs with another BLAS kernel or compiler.
PATH_TOLERANCE = 1e-6
#: Load estimates (N): a millinewton is two orders below the release logic's thresholds
#: (tenths of a newton) and far above rounding.
LOAD_TOLERANCE = 1e-3
#: Event times: within one plant step. An event is a threshold crossing seen at a discrete
#: update, so a perturbation can move it to the neighbouring step; two steps is another
#: behaviour. The step is stored with each log (``time_step``).
EVENT_STEPS = 1.0
#: Outcome fields compared exactly (they are words and flags, not arithmetic).
OUTCOME_KEYS = ("outcome_success", "outcome_failure_reason")
#: Keys that describe the file rather than the run.
META_KEYS = ("made_on", "time_step")


def record(preset: str, scenario=None) -> dict[str, np.ndarray]:
    """Simulate ``preset`` (or ``scenario``, a Scenario object, when given) and return its
    golden arrays."""
    from handover_drake.scenario.simulate import simulate

    result = simulate(preset if scenario is None else scenario)
    logs = result.logs
    out = {k: np.asarray(logs[k], float) for k in SIGNALS}
    # Measured joint positions (the receiver's arm: 7, a floating mount: 6 coordinates).
    out["giver_q"] = np.asarray(logs["giver_joints"], float)[:, :7]
    nq = 7 if result.scenario.receiver.behaviour in ("arm_ds", "fixed_site") else 6
    out["receiver_q"] = np.asarray(logs["receiver_joints"], float)[:, :nq]
    for name, value in result.events.items():
        out[f"event_{name}"] = np.float64(value)
    out["outcome_success"] = np.array(bool(result.outcome["success"]))
    out["outcome_failure_reason"] = np.array(str(result.outcome.get("failure_reason") or ""))
    out["time_step"] = np.float64(result.scenario.plant.time_step)
    return out


def made_on() -> dict:
    """Where and from what a golden log is made: commit, date, machine, BLAS, versions."""
    import pydrake
    from threadpoolctl import threadpool_info

    root = Path(__file__).resolve().parents[2]

    blas = [{k: lib.get(k) for k in ("internal_api", "version", "architecture")}
            for lib in threadpool_info() if lib.get("user_api") == "blas"]
    return {
        "commit": run_git(root, "rev-parse", "HEAD"),
        # the simulated behaviour comes from the package and the models alone
        "uncommitted_changes": bool(run_git(root, "status", "--porcelain", "--untracked-files=no",
                                            "--", "handover_drake", "models")),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cpu": cpu_model(), "machine": platform.machine(), "python": platform.python_version(),
        "numpy": np.__version__, "drake": getattr(pydrake, "__version__", None), "blas": blas,
    }


def path(preset: str) -> Path:
    return FOLDER / f"{preset}.npz"


def load(preset: str) -> dict[str, np.ndarray]:
    with np.load(path(preset)) as data:
        return {k: np.array(data[k]) for k in data.files}


def provenance(golden: dict) -> str:
    """One line saying where a loaded golden log was made."""
    info = json.loads(str(golden["made_on"])) if "made_on" in golden else {}
    return (f"made at commit {info.get('commit')} on {info.get('cpu')} "
            f"({info.get('date')}, BLAS {info.get('blas')})")


def differences(golden: dict, new: dict) -> dict[str, float]:
    """Per compared key: the largest absolute difference of a signal (inf when shapes or
    NaN-ness differ), or 0/inf for an outcome field (equal or not)."""
    out = {}
    for key in sorted((set(golden) | set(new)) - set(META_KEYS)):
        if key not in golden or key not in new:
            out[key] = math.inf
            continue
        if key in OUTCOME_KEYS:
            out[key] = 0.0 if golden[key].tolist() == new[key].tolist() else math.inf
            continue
        a, b = np.asarray(golden[key], float), np.asarray(new[key], float)
        if a.shape != b.shape or np.any(np.isnan(a) != np.isnan(b)):
            out[key] = math.inf
            continue
        both = ~np.isnan(a)
        out[key] = float(np.max(np.abs(a[both] - b[both]), initial=0.0))
    return out


def tolerance(key: str, golden: dict) -> float:
    """The largest difference of ``key`` that is still the same behaviour (module constants)."""
    if key in OUTCOME_KEYS:
        return 0.0
    if key.startswith("event_"):
        return EVENT_STEPS * float(golden["time_step"]) * (1.0 + 1e-9)
    if key == "t":  # the log's sample times: same samples, to rounding of their sum
        return 1e-9
    if key.endswith("_load"):
        return LOAD_TOLERANCE
    return PATH_TOLERANCE


def beyond_tolerance(golden: dict, new: dict) -> dict[str, float]:
    """The keys of ``new`` that differ from ``golden`` by more than their tolerance."""
    diffs = differences(golden, new)
    return {k: d for k, d in diffs.items() if not d <= tolerance(k, golden)}


def moved_exchange_site(preset: str, dx: float):
    """``preset``'s scenario with the exchange site moved by ``dx`` m along x (a
    deliberate change of behaviour the comparison must see)."""
    from handover_drake.scenario.config import load_scenario

    s = load_scenario(preset)
    site = dataclasses.replace(s.exchange_site, xyz=[s.exchange_site.xyz[0] + dx,
                                                     *s.exchange_site.xyz[1:]])
    return dataclasses.replace(s, exchange_site=site)


def main(argv: list[str]) -> int:
    from handover_drake.fileio import atomic_path

    FOLDER.mkdir(parents=True, exist_ok=True)
    stamp = json.dumps(made_on())
    for preset in argv or PRESETS:
        arrays = record(preset)
        arrays["made_on"] = np.array(stamp)
        with atomic_path(path(preset), suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)
        print(f"{path(preset)}: {len(arrays['t'])} samples, {path(preset).stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
