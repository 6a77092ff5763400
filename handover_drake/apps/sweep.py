"""Monte-Carlo sweeps of handovers: randomised episodes in parallel, resumable, on one
machine (joblib processes) or on a Dask cluster.

:func:`run_sweep` runs ``episodes`` variations of one scenario. Episode ``i``'s inputs
(initial arm configurations and base positions, speed scales, the object and so its
mass, a fault) are drawn from ``numpy.random.default_rng([seed, i])``, so they depend only
on ``(seed, i)``: a resumed or re-run sweep reproduces them exactly, whatever the order
or the process the episodes ran in.

Output folder ``out``:

* ``episodes.csv`` — one row per finished episode (its inputs, the outcome, the release
  time, the exchange pose, the peak wrist loads), appended and flushed as each episode
  finishes, so an interrupted sweep keeps every finished row. Running again with the
  same ``out`` resumes: finished episode indices are skipped.
* ``sweep.json`` — the settings (scenario, seed, randomisation); a resume must match them.
* ``summary.json`` — success rate, drop count, outcome counts, every outcome's rate with
  its 95 % Wilson confidence interval (``rates``, overall, per fault kind and over the
  episodes whose receiver cooperates, ``cooperative``: :data:`COOPERATIVE_FAULTS`),
  release-time statistics, episodes per second; written atomically at the end (and
  when interrupted).

An episode function maps ``(scenario, inputs) -> dict`` of :data:`OUTCOME_COLUMNS`;
:func:`simulate_episode` (the real contact simulation) is the default and
:func:`kinematic_episode` a fast physics-free one (both hands as pure DS, Theorem 2).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import functools
import io
import json
import logging
import math
import os
import time
import traceback
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Iterator
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from handover_drake.ds import PoseDS, load_model
from handover_drake.errors import HandoverError, ScenarioError
from handover_drake.evaluation.statistics import CONFIDENCE, CONFIDENCE_METHOD, rate_with_interval
from handover_drake.fileio import write_json
from handover_drake.geometry import (
    axis_angle_to_quaternion,
    integrate_pose,
    quaternion_product,
    rotation_angle,
)
from handover_drake.resources import default_model_path
from handover_drake.scenario.config import Scenario, load_scenario, scenario_to_yaml
from handover_drake.scenario.faults import FaultConfig
from handover_drake.scenario.recording import write_run_mcap
from handover_drake.scenario.simulate import check_pose_model, simulate

#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = 10.0

CSV_NAME = "episodes.csv"
#: Subfolder of the episodes' MCAP logs (``sweep --record``).
RECORDINGS_NAME = "recordings"
SETTINGS_NAME = "sweep.json"
SUMMARY_NAME = "summary.json"

#: Outcomes an episode can have (the ``outcome`` column).
#: ``handed_over``: the receiver holds the object, the giver let go after the transfer;
#: ``kept``: the giver still holds the object after its time-out (the receiver grasped
#: but never took the load; the giver stopped and retracted); ``dropped``: the object
#: fell from the giver (it let go before the transfer, or the object was knocked or
#: slipped out of its grip);
#: ``dropped_by_receiver``: the giver let go after the load had passed to the receiver,
#: and the object then fell from the receiver; ``released_early``: the giver opened
#: before the transfer but the object did not fall (must never happen either);
#: ``incomplete``: none of these by the end of the simulated time (typically the giver
#: still holds the object and the receiver never closed on it); ``error``: the
#: episode raised (the ``error`` column says what).
OUTCOMES = ("handed_over", "kept", "dropped", "dropped_by_receiver", "released_early",
            "incomplete", "error")

#: What an episode function returns (missing keys are written as empty cells).
OUTCOME_COLUMNS = (
    "outcome",
    "success",
    "dropped",
    "released",
    "timed_out",
    "joint_grasp_time",
    "release_time",
    "exchange_x",
    "exchange_y",
    "exchange_z",
    "exchange_qw",
    "exchange_qx",
    "exchange_qy",
    "exchange_qz",
    "peak_giver_load",
    "peak_receiver_load",
    "giver_load_at_release",
    "final_receiver_load",
    "final_object_height",
    "simulated_s",
    "wall_s",
    "error",
)

#: The faults a randomised episode can get (the ``fault`` column).
FAULT_KINDS = (
    "none",
    "load_noise",
    "load_bias_drift",
    "perception_delay",
    "perception_noise",
    "perception_dropout",
    "receiver_never_pulls",
    "receiver_pulls_before_closed",
    "receiver_lets_go",
    "receiver_jerks_away",
    "receiver_late",
)


#: The fault kinds under which the receiver cooperates: it closes on the object, holds it
#: and pulls (late, hard or seen badly, but as section 5's receiver does). The goal of the
#: fault sweep: every such episode handed over. Under the others the receiver never takes
#: the load or misbehaves in its grip; there only the giver's guarantees are asked for
#: (it never drops the object, never opens before the receiver holds it).
UNCOOPERATIVE_FAULTS = ("receiver_never_pulls", "receiver_pulls_before_closed", "receiver_lets_go")
COOPERATIVE_FAULTS = tuple(k for k in FAULT_KINDS if k not in UNCOOPERATIVE_FAULTS)


@dataclasses.dataclass
class Randomization:
    """How episodes vary. Ranges are ``[low, high]`` (uniform); offsets are ``±`` bounds.

    ``faults`` lists the fault kinds drawn from (uniformly, one per episode; include
    ``"none"`` for fault-free episodes); an empty list means no faults. Kinds the
    scenario cannot realise (:func:`supported_fault_kinds`) are left out.
    """

    #: Each joint of each arm's initial configuration, ± degrees.
    joint_offset_deg: float = 3.0
    #: The receiver's base position in x and y, ± metres.
    receiver_base_offset: float = 0.05
    giver_speed_scale: tuple[float, float] = (0.8, 1.2)
    receiver_speed_scale: tuple[float, float] = (0.5, 1.2)
    #: Objects drawn from (uniformly): their masses are 0.1, 0.3 and 1 kg.
    objects: tuple[str, ...] = ("cylinder_300g", "cuboid_100g", "cylinder_1kg")
    faults: tuple[str, ...] = FAULT_KINDS


#: No randomisation: every episode is the scenario itself.
NO_RANDOMIZATION = Randomization(
    joint_offset_deg=0.0, receiver_base_offset=0.0, giver_speed_scale=(1.0, 1.0),
    receiver_speed_scale=(1.0, 1.0), objects=(), faults=(),
)


def object_mass(name: str) -> float:
    """Mass (kg) of a shipped object model, read from its SDF."""
    path = Path(str(files("handover_drake.models").joinpath(f"{name}.sdf")))
    if not path.is_file():
        raise ScenarioError(f"object {name!r} has no model file {path.name}")
    masses = [float(m.text) for m in ET.parse(path).iter("mass")]
    return float(sum(masses))


def supported_fault_kinds(scenario) -> tuple[str, ...]:
    """The fault kinds that can be injected into ``scenario`` (see ``add_faults``)."""
    if not hasattr(scenario, "faults"):
        return ("none",)
    kinds = list(FAULT_KINDS)
    if scenario.target_case == "fixed":  # the giver does not watch the receiver's hand
        kinds = [k for k in kinds if not k.startswith("perception_")]
    if scenario.receiver.behaviour in ("replay", "scripted"):  # no receiver arm to delay
        kinds = [k for k in kinds if k not in ("receiver_late", "receiver_pulls_before_closed")]
    return tuple(kinds)


def _check_randomization(r: Randomization) -> Randomization:
    if not isinstance(r, Randomization):
        raise ScenarioError(f"randomize must be a Randomization; got {type(r).__name__}")
    for name in ("giver_speed_scale", "receiver_speed_scale"):
        lo, hi = getattr(r, name)
        if not (0.0 < lo <= hi and math.isfinite(hi)):
            raise ScenarioError(f"randomize.{name} must be 0 < low ≤ high; got {(lo, hi)}")
    for name in ("joint_offset_deg", "receiver_base_offset"):
        v = getattr(r, name)
        if not (math.isfinite(v) and v >= 0.0):
            raise ScenarioError(f"randomize.{name} must be ≥ 0; got {v}")
    unknown = sorted(set(r.faults) - set(FAULT_KINDS))
    if unknown:
        raise ScenarioError(f"unknown fault kinds {unknown}; use some of {list(FAULT_KINDS)}")
    return r


def episode_inputs(randomize: Randomization, seed: int, index: int) -> dict:
    """The inputs of episode ``index``: a function of ``(seed, index)`` only.

    Keys (all always present, so every row has the same columns): ``episode``,
    ``seed``, ``giver_q0_offset_deg`` and ``receiver_q0_offset_deg`` (7 numbers each,
    space separated), ``receiver_base_dx``, ``receiver_base_dy`` (m),
    ``giver_speed_scale``, ``receiver_speed_scale``, ``object`` (empty = the
    scenario's) and its ``object_mass_kg`` (its model's mass; empty with the scenario's
    object), ``fault``, ``fault_value`` (the fault's magnitude, see :func:`fault_config`),
    ``fault_seed``.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    r = randomize
    jg = rng.uniform(-1.0, 1.0, 7) * r.joint_offset_deg
    jr = rng.uniform(-1.0, 1.0, 7) * r.joint_offset_deg
    base = rng.uniform(-1.0, 1.0, 2) * r.receiver_base_offset
    gs = rng.uniform(*r.giver_speed_scale)
    rs = rng.uniform(*r.receiver_speed_scale)
    obj = str(r.objects[rng.integers(len(r.objects))]) if r.objects else ""
    fault = str(r.faults[rng.integers(len(r.faults))]) if r.faults else "none"
    u = rng.random()  # magnitude in [0, 1) of the drawn fault
    fault_seed = int(rng.integers(2**31 - 1))
    return {
        "episode": int(index),
        "seed": int(seed),
        "giver_q0_offset_deg": " ".join(f"{x:.4f}" for x in jg),
        "receiver_q0_offset_deg": " ".join(f"{x:.4f}" for x in jr),
        "receiver_base_dx": round(float(base[0]), 5),
        "receiver_base_dy": round(float(base[1]), 5),
        "giver_speed_scale": round(float(gs), 5),
        "receiver_speed_scale": round(float(rs), 5),
        "object": obj,
        "object_mass_kg": object_mass(obj) if obj else "",
        "fault": fault,
        "fault_value": round(_fault_value(fault, u), 5),
        "fault_seed": fault_seed,
    }


def _fault_value(kind: str, u: float) -> float:
    """A fault magnitude from ``u ∈ [0, 1)``; its unit depends on the kind."""
    return {
        "none": 0.0,
        "load_noise": 0.05 + 0.25 * u,  # σ, N
        "load_bias_drift": 0.05 + 0.15 * u,  # N/s
        "perception_delay": 0.05 + 0.25 * u,  # s
        "perception_noise": 0.002 + 0.008 * u,  # position σ, m (orientation σ = 2 rad/m · it)
        "perception_dropout": 0.3 + 0.7 * u,  # dropout length, s (from t = 1 s)
        "receiver_never_pulls": 0.0,
        "receiver_pulls_before_closed": 0.0,
        "receiver_lets_go": 0.02 + 0.1 * u,  # s after its grasp
        "receiver_jerks_away": 4.0 + 4.0 * u,  # pull speed factor
        "receiver_late": 0.5 + 1.5 * u,  # s
    }[kind]


def fault_config(kind: str, value: float, seed: int):
    """The :class:`~handover_drake.scenario.faults.FaultConfig` of a fault kind and magnitude."""
    if kind not in _FAULT_SETTINGS:
        raise ScenarioError(f"unknown fault kind {kind!r}; use one of {list(FAULT_KINDS)}")
    f = FaultConfig(seed=int(seed))
    for path, setting in _FAULT_SETTINGS[kind](value).items():
        part, name = path.split(".")
        setattr(getattr(f, part), name, setting)
    return f


#: What each fault kind sets in a FaultConfig, as a function of its magnitude.
_FAULT_SETTINGS = {
    "none": lambda v: {},
    "load_noise": lambda v: {"load_sensor.noise_sigma": v},
    "load_bias_drift": lambda v: {"load_sensor.bias_drift": v},
    "perception_delay": lambda v: {"perception.delay": v},
    "perception_noise": lambda v: {"perception.position_sigma": v,
                                   "perception.orientation_sigma": 2.0 * v},
    "perception_dropout": lambda v: {"perception.dropout_start": 1.0,
                                     "perception.dropout_duration": v},
    "receiver_never_pulls": lambda v: {"receiver.never_pulls": True},
    "receiver_pulls_before_closed": lambda v: {"receiver.pulls_before_closed": True},
    "receiver_lets_go": lambda v: {"receiver.lets_go_after": v},
    "receiver_jerks_away": lambda v: {"receiver.pull_speed_scale": v},
    "receiver_late": lambda v: {"receiver.start_delay": v},
}


def apply_inputs(scenario, inputs: dict):
    """A copy of ``scenario`` with an episode's inputs applied."""
    s = copy.deepcopy(scenario)
    for who in ("giver", "receiver"):
        offsets = [float(x) for x in str(inputs[f"{who}_q0_offset_deg"]).split()]
        arm = getattr(s, who)
        arm.q0_deg = [q + d for q, d in zip(arm.q0_deg, offsets, strict=True)]
        arm.speed_scale = float(inputs[f"{who}_speed_scale"]) * arm.speed_scale
    s.receiver.base_xyz = [
        s.receiver.base_xyz[0] + float(inputs["receiver_base_dx"]),
        s.receiver.base_xyz[1] + float(inputs["receiver_base_dy"]),
        s.receiver.base_xyz[2],
    ]
    if inputs["object"]:
        s.object = str(inputs["object"])
        s.object_mass = 0.0  # the drawn model's own mass, as the object_mass_kg column says
    if inputs["fault"] != "none":
        if not hasattr(s, "faults"):
            raise ScenarioError(
                f"scenario {s.name!r} has no fault settings, so fault {inputs['fault']!r} "
                "cannot be injected; sweep without faults"
            )
        s.faults = fault_config(inputs["fault"], float(inputs["fault_value"]),
                                int(inputs["fault_seed"]))
    return s


def episode_scenario(scenario, index: int, seed: int = 0,
                     randomize: Randomization | None = None):
    """Episode ``index`` of a sweep of ``scenario`` (a Scenario or preset name) with
    ``seed``, rebuilt alone: ``(its scenario, its inputs)``, exactly as :func:`run_sweep`
    draws and applies them (the default :class:`Randomization` unless given, the fault
    kinds the scenario supports). ``simulate(scenario)`` then runs that episode."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    r = _check_randomization(Randomization() if randomize is None else randomize)
    supported = supported_fault_kinds(scenario)
    r = dataclasses.replace(r, faults=tuple(f for f in r.faults if f in supported))
    inputs = episode_inputs(r, seed, index)
    return apply_inputs(scenario, inputs), inputs


# ---------------------------------------------------------------------------
# Episode functions
# ---------------------------------------------------------------------------


def classify_outcome(success, dropped, released, in_giver, released_early,
                     timed_out=True) -> str:
    """One of :data:`OUTCOMES` from an episode's facts."""
    if dropped:
        return "dropped_by_receiver" if released and not released_early else "dropped"
    if released_early:
        return "released_early"
    if success:
        return "handed_over"
    if in_giver and not released and timed_out:
        return "kept"
    return "incomplete"


def recording_path(folder, index: int) -> Path:
    """The MCAP log of episode ``index`` in a sweep's ``recordings/`` folder."""
    return Path(folder) / f"episode_{int(index):05d}.mcap"


def simulate_episode(scenario, inputs: dict, model=None, record_dir=None) -> dict:
    """One episode on the real contact simulation (:func:`handover_drake.scenario.simulate`),
    ended once its outcome is physically settled (``stop_when_settled``: the object lying
    free on the floor, or held by the receiver's fingers only with both arms at rest at
    their start; ``benchmarks/bench_settle.py`` shows the same outcomes as running on).
    With ``record_dir`` its MCAP log is written there (:func:`recording_path`) before its
    row is returned, so every episode with a row has its recording."""
    s = apply_inputs(scenario, inputs)
    drake_log = logging.getLogger("drake")  # keep per-plant warnings off the progress bar
    level = drake_log.level
    drake_log.setLevel(logging.ERROR)
    try:
        result = simulate(s, model=model, stop_when_settled=True)
    finally:
        drake_log.setLevel(level)
    if record_dir is not None:
        write_run_mcap(result, recording_path(record_dir, inputs["episode"]))
    return episode_row(result)


def episode_row(result) -> dict:
    """The :data:`OUTCOME_COLUMNS` of one simulated handover (a ``HandoverResult``)."""
    o, ev, logs = result.outcome, result.events, result.logs
    released = bool(o["released"])
    # From the contact results: at the giver's opening both receiver fingers pressed on the
    # object with the grasp threshold, or the release came before the receiver held it.
    early = released and not o["released_after_joint_grasp"]
    timed_out = math.isfinite(ev.get("timeout", math.nan))
    row = {
        "outcome": classify_outcome(o["success"], o["dropped"], released,
                                    o["object_in_giver_grip"], early, timed_out),
        "success": bool(o["success"]),
        "dropped": bool(o["dropped"]),
        "released": released,
        "timed_out": timed_out,
        "joint_grasp_time": ev["joint_grasp"],
        "release_time": ev["release"],
        "peak_giver_load": float(np.max(np.abs(logs["giver_load"]))) if len(logs["t"]) else None,
        "peak_receiver_load": float(np.max(np.abs(logs["receiver_load"])))
        if len(logs["t"]) else None,
        "giver_load_at_release": o.get("giver_load_at_release"),
        "final_receiver_load": float(logs["receiver_load"][-1]) if len(logs["t"]) else None,
        "final_object_height": o.get("final_object_height_m"),
        "simulated_s": result.timing["simulated_s"],
        "wall_s": result.timing["wall_s"],
    }
    row.update(_pose_columns(result.exchange_pose))
    return row


#: :func:`kinematic_episode`: the hands have met when this close (m, rad).
MEET_DISTANCE, MEET_ANGLE = 0.01, 0.05

#: Nominal start poses of the two hands for :func:`kinematic_episode` (world, m / quaternion).
#: (The receiver's hand is turned 40° about the vertical from the giver's: with targets
#: that are each other's poses, Theorem 2, the two hands meet in one pose.)
KINEMATIC_GIVER_START = (np.array([0.55, 0.05, 0.66]), np.array([0.7071068, 0.0, 0.7071068, 0.0]))
KINEMATIC_RECEIVER_START = (
    np.array([0.93, -0.05, 1.15]),
    np.array([0.6644630, -0.2418448, 0.6644630, 0.2418448]),
)


def kinematic_episode(scenario, inputs: dict, model=None) -> dict:
    """A physics-free episode: both hands are pure pose DS targeting each other (Theorem 2).

    The hands start at :data:`KINEMATIC_GIVER_START` / :data:`KINEMATIC_RECEIVER_START`,
    the receiver's shifted by the episode's base offset and both turned by its first
    joint offset about the vertical; they move with the episode's speed scales for the
    scenario's duration (10 ms steps). ``handed_over`` when they meet (position within
    :data:`MEET_DISTANCE`, orientation within :data:`MEET_ANGLE`); ``release_time`` is
    that moment and the exchange pose the giver's pose then. No forces (the load columns
    stay empty); faults are not simulated here.
    """
    t0 = time.perf_counter()
    s = apply_inputs(scenario, {**inputs, "fault": "none"})
    if model is None:
        model = load_model(default_model_path())
    elif isinstance(model, str | os.PathLike):
        model = load_model(model)
    ds = PoseDS(model, mirroring=s.mirroring)
    jg = np.radians([float(x) for x in str(inputs["giver_q0_offset_deg"]).split()])
    jr = np.radians([float(x) for x in str(inputs["receiver_q0_offset_deg"]).split()])
    p1 = KINEMATIC_GIVER_START[0].copy()
    Q1 = quaternion_product(axis_angle_to_quaternion([0, 0, jg[0]]), KINEMATIC_GIVER_START[1])
    p2 = KINEMATIC_RECEIVER_START[0] + [inputs["receiver_base_dx"], inputs["receiver_base_dy"], 0]
    Q2 = quaternion_product(axis_angle_to_quaternion([0, 0, jr[0]]), KINEMATIC_RECEIVER_START[1])
    Q1, Q2 = Q1 / np.linalg.norm(Q1), Q2 / np.linalg.norm(Q2)
    dt = 0.01
    met = math.nan
    steps = round(s.duration / dt)
    for k in range(steps + 1):
        angle = rotation_angle(Q1, Q2)
        if np.linalg.norm(p1 - p2) < MEET_DISTANCE and angle < MEET_ANGLE:
            met = k * dt
            break
        V1 = ds(p1, Q1, p2, Q2) * s.giver.speed_scale
        V2 = ds(p2, Q2, p1, Q1) * s.receiver.speed_scale
        p1, Q1 = integrate_pose(p1, Q1, V1, dt)
        p2, Q2 = integrate_pose(p2, Q2, V2, dt)
    success = math.isfinite(met)
    row = {
        "outcome": "handed_over" if success else "incomplete",
        "success": success,
        "dropped": False,
        "released": success,
        "timed_out": False,
        "joint_grasp_time": met,
        "release_time": met,
        "simulated_s": round(met if success else s.duration, 4),
        "wall_s": round(time.perf_counter() - t0, 4),
    }
    row.update(_pose_columns(np.concatenate([p1, Q1]) if success else None))
    return row


def _pose_columns(pose) -> dict:
    names = ("exchange_x", "exchange_y", "exchange_z", "exchange_qw", "exchange_qx",
             "exchange_qy", "exchange_qz")
    if pose is None:
        return dict.fromkeys(names)
    return {n: round(float(v), 5) for n, v in zip(names, pose, strict=True)}


EPISODE_FUNCTIONS: dict[str, Callable] = {
    "simulate": simulate_episode,
    "kinematic": kinematic_episode,
}


def _run_one(episode_fn, scenario, inputs, model):
    """Run one episode; any exception becomes an ``error`` row (the sweep goes on)."""
    t0 = time.perf_counter()
    try:
        row = dict(episode_fn(scenario, inputs, model=model))
    except HandoverError as exc:
        row = {"outcome": "error", "error": str(exc)}
    except Exception as exc:  # a bug: keep the row, say where it happened
        tb = traceback.extract_tb(exc.__traceback__)[-1]
        row = {"outcome": "error",
               "error": f"{type(exc).__name__}: {exc} ({Path(tb.filename).name}:{tb.lineno})"}
    row.setdefault("wall_s", round(time.perf_counter() - t0, 4))
    return {**inputs, **{c: row.get(c) for c in OUTCOME_COLUMNS}}


# ---------------------------------------------------------------------------
# Execution backends: in process, joblib processes, Dask
# ---------------------------------------------------------------------------


def _run_serial(tasks) -> Iterator[dict]:
    for task in tasks:
        yield _run_one(*task)


def _run_joblib(tasks, jobs: int) -> Iterator[dict]:
    parallel = Parallel(n_jobs=jobs, return_as="generator_unordered", backend="loky")
    yield from parallel(delayed(_run_one)(*task) for task in tasks)


def _connect_dask(address: str):
    """A ``dask.distributed.Client`` of the scheduler at ``address``; a clean error if none."""
    # lazy import: dask.distributed takes ~1.5 s to import and only a scheduler address needs it
    from dask.distributed import Client

    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise HandoverError(
            f"cannot connect to the Dask scheduler at {address!r}: {exc}. Start one "
            "(`dask scheduler` and `dask worker ADDRESS`) or check the address"
        ) from None


def _run_dask(tasks, client) -> Iterator[dict]:
    # lazy import: dask.distributed takes ~1.5 s to import and only a scheduler address needs it
    from dask.distributed import as_completed

    try:
        futures = [client.submit(_run_one, *task, pure=False) for task in tasks]
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()


# ---------------------------------------------------------------------------
# The CSV: appended row by row, resumable
# ---------------------------------------------------------------------------


def read_rows(path) -> list[dict]:
    """The complete rows of an episodes CSV (a truncated last line is ignored)."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise HandoverError(
            f"{path} is not a sweep's episode table (not UTF-8 text); move it away to start "
            "the sweep over, or use a new --out folder"
        ) from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    try:
        rows = list(csv.DictReader(io.StringIO(text)))
    except csv.Error as exc:
        raise HandoverError(
            f"{path} is not a sweep's episode table ({exc}); move it away to start the sweep "
            "over, or use a new --out folder"
        ) from None
    if rows and "episode" not in rows[0]:
        raise HandoverError(
            f"{path} has no 'episode' column, so it is not a sweep's episode table; move it "
            "away to start the sweep over, or use a new --out folder"
        )
    return [r for r in rows if str(r.get("episode") or "").isdigit()]


def _open_csv(path: Path, columns: list[str]):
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


def _cell(v) -> Any:
    if v is None:
        return ""
    if isinstance(v, float | np.floating):
        return "" if not math.isfinite(v) else repr(round(float(v), 6))
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    return v


# ---------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` produced: the output folder, every row, the summary."""

    out: Path
    rows: list[dict]
    summary: dict

    @property
    def csv_path(self) -> Path:
        return self.out / CSV_NAME


def _number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _truth(v) -> bool:
    return str(v).lower() in ("true", "1")


#: The rates of ``summary.json``'s ``rates``: each outcome of :data:`OUTCOMES` (``dropped``
#: is there called ``dropped_by_giver``), ``success`` (the episode's ``success`` column)
#: and ``dropped`` (the object fell, whoever held it last).
RATE_NAMES = ("success", "handed_over", "kept", "dropped", "dropped_by_giver",
              "dropped_by_receiver", "released_early", "incomplete", "error")


def _outcome(row) -> str:
    return row["outcome"] if row["outcome"] in OUTCOMES else "error"


def outcome_rates(rows: list[dict]) -> dict:
    """Each of :data:`RATE_NAMES` over ``rows``: count, of, rate and its 95 % Wilson
    interval ``ci95`` (:func:`~handover_drake.evaluation.statistics.rate_with_interval`)."""
    n = len(rows)
    counts = {k: 0 for k in OUTCOMES}
    for r in rows:
        counts[_outcome(r)] += 1
    counts["dropped_by_giver"] = counts.pop("dropped")
    counts["success"] = sum(_truth(r["success"]) for r in rows)
    counts["dropped"] = sum(_truth(r["dropped"]) for r in rows)
    return {k: rate_with_interval(counts[k], n) for k in RATE_NAMES}


def summarize(rows: list[dict], requested: int, new_episodes: int, wall_s: float,
              **extra) -> dict:
    """The ``summary.json`` of a sweep's rows."""
    n = len(rows)
    outcomes = {k: 0 for k in OUTCOMES}
    for r in rows:
        outcomes[_outcome(r)] += 1
    release = np.array([_number(r["release_time"]) for r in rows])
    release = release[np.isfinite(release)]
    stats = None
    if release.size:
        stats = {
            "count": int(release.size),
            "mean": float(release.mean()),
            "std": float(release.std()),
            "min": float(release.min()),
            "median": float(np.median(release)),
            "p95": float(np.percentile(release, 95)),
            "max": float(release.max()),
        }
    successes = sum(_truth(r["success"]) for r in rows)
    drops = sum(_truth(r["dropped"]) for r in rows)
    by_fault: dict[str, dict] = {}
    for r in rows:
        d = by_fault.setdefault(r["fault"], {"episodes": 0, "success": 0, "dropped": 0})
        d["episodes"] += 1
        d["success"] += int(_truth(r["success"]))
        d["dropped"] += int(_truth(r["dropped"]))
    for fault, d in by_fault.items():
        d["rates"] = outcome_rates([r for r in rows if r["fault"] == fault])
    return {
        "episodes": n,
        "episodes_requested": int(requested),
        "complete": set(range(int(requested))) <= {int(r["episode"]) for r in rows},
        "success_count": int(successes),
        "success_rate": successes / n if n else None,
        "drop_count": int(drops),
        "giver_drop_count": outcomes["dropped"],
        "released_early_count": outcomes["released_early"],
        "error_count": outcomes["error"],
        "outcomes": outcomes,
        "rates": outcome_rates(rows),
        "confidence": {"level": CONFIDENCE, "method": CONFIDENCE_METHOD},
        "release_time_s": stats,
        "by_fault": dict(sorted(by_fault.items())),
        "cooperative_faults": list(COOPERATIVE_FAULTS),
        "cooperative": outcome_rates([r for r in rows if r["fault"] in COOPERATIVE_FAULTS]),
        "episodes_this_run": int(new_episodes),
        "wall_s_this_run": round(wall_s, 3),
        "episodes_per_second": round(new_episodes / wall_s, 4) if wall_s > 0 else None,
        **extra,
    }


def _recordings(out: Path, rows: list[dict], record: bool) -> dict:
    """The summary's ``recordings``: the folder and the finished episodes without a log."""
    folder = out / RECORDINGS_NAME
    if not record and not folder.is_dir():
        return {}
    missing = [int(r["episode"]) for r in rows
               if not recording_path(folder, int(r["episode"])).is_file()]
    return {"recordings": {"folder": RECORDINGS_NAME, "count": len(rows) - len(missing),
                           "episodes_without_recording": missing}}


def _settings(scenario, seed, randomize, episode_name, model) -> dict:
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


def run_sweep(
    scenario,
    episodes: int,
    jobs: int = 1,
    seed: int = 0,
    out=None,
    dask_scheduler: str | None = None,
    randomize: Randomization | bool | None = True,
    episode: str | Callable = "simulate",
    model=None,
    progress: bool = True,
    record: bool = False,
) -> SweepResult:
    """Run ``episodes`` randomised episodes of ``scenario``; see the module docstring.

    ``scenario``: a Scenario, preset name or YAML path. ``jobs``: parallel processes
    (joblib/loky; 1 runs in this process). ``dask_scheduler``: address of an existing
    Dask scheduler to run the episodes on instead. ``randomize``: a
    :class:`Randomization`, ``True`` for the default one, ``False``/``None`` for none.
    ``episode``: ``"simulate"``, ``"kinematic"`` or a picklable function
    ``(scenario, inputs, model=None) -> dict``. ``model``: path of the pose DS (None =
    the shipped default). ``record``: write each new episode's MCAP log to
    ``out/recordings/episode_NNNNN.mcap`` (simulated episodes only; episodes finished
    before, when resuming, keep what they have: the summary lists those without a log).
    Returns a :class:`SweepResult`.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise HandoverError(f"episodes must be a positive integer; got {episodes!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise HandoverError(f"jobs must be a positive integer; got {jobs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise HandoverError(f"seed must be a non-negative integer; got {seed!r}")
    if out is None:
        raise HandoverError("a sweep needs an output folder (out=...)")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if randomize is True:
        randomize = Randomization()
    elif randomize in (False, None):
        randomize = NO_RANDOMIZATION
    randomize = _check_randomization(randomize)
    supported = supported_fault_kinds(scenario)
    if any(f not in supported for f in randomize.faults):
        randomize = dataclasses.replace(
            randomize, faults=tuple(f for f in randomize.faults if f in supported)
        )
    if isinstance(episode, str):
        if episode not in EPISODE_FUNCTIONS:
            raise HandoverError(
                f"unknown episode kind {episode!r}; use one of {sorted(EPISODE_FUNCTIONS)}"
            )
        episode_name, episode_fn = episode, EPISODE_FUNCTIONS[episode]
    else:
        episode_name = f"{episode.__module__}.{episode.__qualname__}"
        episode_fn = episode
    if record and episode_name != "simulate":
        raise HandoverError("--record writes the simulation's logs; it needs --episode "
                            f"simulate, not {episode_name}")
    if model is not None and not isinstance(model, str | os.PathLike):
        raise HandoverError("model must be a path to a saved pose DS (.npz) for a sweep")
    model = None if model is None else str(model)
    if episode_name in EPISODE_FUNCTIONS:  # fail now, not once per episode
        PoseDS(load_model(model or default_model_path()))
        if episode_name == "simulate":
            check_pose_model(model)

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise HandoverError(f"--out {out} is a file; give a folder")
    settings = _settings(scenario, seed, randomize, episode_name, model)
    settings_path = out / SETTINGS_NAME
    if settings_path.exists():
        try:
            previous = json.loads(settings_path.read_bytes().decode("utf-8"))
        except (OSError, ValueError) as exc:
            raise HandoverError(
                f"{settings_path} is corrupt ({type(exc).__name__}), so the sweep in {out} "
                "cannot be resumed; delete it to start the sweep over, or use a new --out "
                "folder"
            ) from None
        if not isinstance(previous, dict):
            raise HandoverError(
                f"{settings_path} does not hold a sweep's settings; delete it to start the "
                "sweep over, or use a new --out folder"
            )
        if previous != settings:
            changed = sorted(k for k in settings if (previous or {}).get(k) != settings[k])
            raise HandoverError(
                f"{out} holds a sweep with other settings ({', '.join(changed)}); resume it "
                "with the same settings or use a new --out folder"
            )

    columns = list(episode_inputs(randomize, seed, 0)) + list(OUTCOME_COLUMNS)
    csv_path = out / CSV_NAME
    done = {int(r["episode"]) for r in read_rows(csv_path) if r.get("episode", "").isdigit()}
    todo = [i for i in range(int(episodes)) if i not in done]
    if record:
        episode_fn = functools.partial(simulate_episode, record_dir=str(out / RECORDINGS_NAME))
    tasks = [(episode_fn, scenario, episode_inputs(randomize, seed, i), model) for i in todo]
    client = _connect_dask(dask_scheduler) if dask_scheduler and tasks else None
    if not settings_path.exists():
        write_json(settings_path, settings)
    f = _open_csv(csv_path, columns)
    if client is not None:
        results: Iterable[dict] = _run_dask(tasks, client)
        backend = f"dask:{dask_scheduler}"
    elif jobs > 1 and len(tasks) > 1:
        results = _run_joblib(tasks, int(jobs))
        backend = f"joblib:{jobs}"
    else:
        results = _run_serial(tasks)
        backend = "serial"

    writer = csv.writer(f)
    n_new = 0
    t0 = time.perf_counter()
    interrupted = False
    try:
        with tqdm(total=len(tasks), desc=f"sweep {settings['scenario']}", unit="episode",
                  disable=not progress or not tasks) as bar:
            for row in results:
                writer.writerow([_cell(row.get(c)) for c in columns])
                f.flush()
                n_new += 1
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        f.close()
        if hasattr(results, "close"):
            results.close()
        wall = time.perf_counter() - t0
        # The summary describes every row of the CSV beside it, also when a resume asked
        # for fewer episodes than an earlier run wrote.
        rows = sorted(read_rows(csv_path), key=lambda r: int(r["episode"]))
        summary = summarize(rows, episodes, n_new, wall, scenario=settings["scenario"],
                            seed=int(seed), backend=backend, jobs=int(jobs),
                            episode_function=episode_name, interrupted=interrupted,
                            episodes_csv=CSV_NAME, **_recordings(out, rows, record))
        write_json(out / SUMMARY_NAME, summary)
    return SweepResult(out=out, rows=rows, summary=summary)
