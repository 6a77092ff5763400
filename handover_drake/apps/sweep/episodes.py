"""One episode of a sweep: its outcome from the facts of a run, and the episode
functions ``(scenario, inputs, model=None) -> dict`` of :data:`OUTCOME_COLUMNS`:
:func:`simulate_episode` (the real contact simulation) and :func:`kinematic_episode` (a
fast physics-free one: both hands as pure DS, Theorem 2)."""

from __future__ import annotations

import logging
import math
import os
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

from handover_drake import geometry
from handover_drake.apps.sweep.draws import apply_inputs
from handover_drake.apps.sweep.store import RECORDINGS_NAME
from handover_drake.ds import PoseDS, load_model
from handover_drake.errors import HandoverError
from handover_drake.resources import default_model_path
from handover_drake.scenario.recording import write_run_mcap
from handover_drake.scenario.simulate import simulate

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

#: The giver's pose at the exchange (world, m / quaternion w x y z).
EXCHANGE_POSE_COLUMNS = ("exchange_x", "exchange_y", "exchange_z", "exchange_qw",
                         "exchange_qx", "exchange_qy", "exchange_qz")

#: What an episode function returns (missing keys are written as empty cells).
OUTCOME_COLUMNS = (
    "outcome", "success", "dropped", "released", "timed_out", "joint_grasp_time",
    "release_time", *EXCHANGE_POSE_COLUMNS, "peak_giver_load", "peak_receiver_load",
    "giver_load_at_release", "final_receiver_load", "final_object_height", "simulated_s",
    "wall_s", "error",
)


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


def recordings_summary(out: Path, rows: list[dict], record: bool) -> dict:
    """The summary's ``recordings``: the folder and the finished episodes without a log
    (``{}`` when nothing was ever recorded)."""
    folder = Path(out) / RECORDINGS_NAME
    if not record and not folder.is_dir():
        return {}
    missing = [int(r["episode"]) for r in rows
               if not recording_path(folder, int(r["episode"])).is_file()]
    return {"recordings": {"folder": RECORDINGS_NAME, "count": len(rows) - len(missing),
                           "episodes_without_recording": missing}}


def simulate_episode(scenario, inputs: dict, model=None, record_dir=None) -> dict:
    """One episode on the real contact simulation (:func:`handover_drake.scenario.simulate`),
    ended once its outcome is physically settled (``stop_when_settled``: the object lying
    free on the floor, or held by the receiver's fingers only with both arms at rest at
    their start; ``benchmarks/bench_settle.py`` shows the same outcomes as running on).
    With ``record_dir`` its MCAP log is written there (:func:`recording_path`) before its
    row is returned, so every episode with a row has its recording."""
    varied = apply_inputs(scenario, inputs)
    drake_log = logging.getLogger("drake")  # keep per-plant warnings off the progress bar
    level = drake_log.level
    drake_log.setLevel(logging.ERROR)
    try:
        result = simulate(varied, model=model, stop_when_settled=True)
    finally:
        drake_log.setLevel(level)
    if record_dir is not None:
        write_run_mcap(result, recording_path(record_dir, inputs["episode"]))
    return episode_row(result)


def episode_row(result) -> dict:
    """The :data:`OUTCOME_COLUMNS` of one simulated handover (a ``HandoverResult``)."""
    outcome, events, logs = result.outcome, result.events, result.logs
    released = bool(outcome["released"])
    # From the contact results: at the giver's opening both receiver fingers pressed on the
    # object with the grasp threshold, or the release came before the receiver held it.
    early = released and not outcome["released_after_joint_grasp"]
    timed_out = math.isfinite(events.get("timeout", math.nan))
    logged = len(logs["t"]) > 0
    row = {
        "outcome": classify_outcome(outcome["success"], outcome["dropped"], released,
                                    outcome["object_in_giver_grip"], early, timed_out),
        "success": bool(outcome["success"]),
        "dropped": bool(outcome["dropped"]),
        "released": released,
        "timed_out": timed_out,
        "joint_grasp_time": events["joint_grasp"],
        "release_time": events["release"],
        "peak_giver_load": float(np.max(np.abs(logs["giver_load"]))) if logged else None,
        "peak_receiver_load": float(np.max(np.abs(logs["receiver_load"]))) if logged else None,
        "giver_load_at_release": outcome.get("giver_load_at_release"),
        "final_receiver_load": float(logs["receiver_load"][-1]) if logged else None,
        "final_object_height": outcome.get("final_object_height_m"),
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
    varied = apply_inputs(scenario, {**inputs, "fault": "none"})
    if model is None:
        model = load_model(default_model_path())
    elif isinstance(model, str | os.PathLike):
        model = load_model(model)
    ds = PoseDS(model, mirroring=varied.mirroring)
    turn = {who: np.radians(float(str(inputs[f"{who}_q0_offset_deg"]).split()[0]))
            for who in ("giver", "receiver")}  # about the vertical: the first joint's offset
    p1 = KINEMATIC_GIVER_START[0].copy()
    Q1 = geometry.quaternion_product(geometry.axis_angle_to_quaternion([0, 0, turn["giver"]]),
                                     KINEMATIC_GIVER_START[1])
    p2 = KINEMATIC_RECEIVER_START[0] + [inputs["receiver_base_dx"], inputs["receiver_base_dy"], 0]
    Q2 = geometry.quaternion_product(
        geometry.axis_angle_to_quaternion([0, 0, turn["receiver"]]), KINEMATIC_RECEIVER_START[1])
    Q1, Q2 = Q1 / np.linalg.norm(Q1), Q2 / np.linalg.norm(Q2)
    dt = 0.01
    met = math.nan
    steps = round(varied.duration / dt)
    for k in range(steps + 1):
        angle = geometry.rotation_angle(Q1, Q2)
        if np.linalg.norm(p1 - p2) < MEET_DISTANCE and angle < MEET_ANGLE:
            met = k * dt
            break
        V1 = ds(p1, Q1, p2, Q2) * varied.giver.speed_scale
        V2 = ds(p2, Q2, p1, Q1) * varied.receiver.speed_scale
        p1, Q1 = geometry.integrate_pose(p1, Q1, V1, dt)
        p2, Q2 = geometry.integrate_pose(p2, Q2, V2, dt)
    success = math.isfinite(met)
    row = {
        "outcome": "handed_over" if success else "incomplete",
        "success": success,
        "dropped": False,
        "released": success,
        "timed_out": False,
        "joint_grasp_time": met,
        "release_time": met,
        "simulated_s": round(met if success else varied.duration, 4),
        "wall_s": round(time.perf_counter() - t0, 4),
    }
    row.update(_pose_columns(np.concatenate([p1, Q1]) if success else None))
    return row


def _pose_columns(pose) -> dict:
    if pose is None:
        return dict.fromkeys(EXCHANGE_POSE_COLUMNS)
    return {n: round(float(v), 5) for n, v in zip(EXCHANGE_POSE_COLUMNS, pose, strict=True)}


EPISODE_FUNCTIONS: dict[str, Callable] = {
    "simulate": simulate_episode,
    "kinematic": kinematic_episode,
}


def run_episode(episode_fn, scenario, inputs, model) -> dict:
    """Run one episode: its inputs and :data:`OUTCOME_COLUMNS`; any exception becomes an
    ``error`` row (the sweep goes on)."""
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
