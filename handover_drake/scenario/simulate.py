"""Run one handover: :func:`simulate` -> :class:`HandoverResult` (logs, events, outcome).

Success (section 5's strategy, checked on the real contact simulation): the object ends in
the receiver's grip, it was never dropped (at every logged instant it stayed within reach
of one of the two grasp frames), and the giver let go only after the receiver's joint
grasp and after its own wrist load had crossed zero.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from handover_drake import geometry as geo
from handover_drake.errors import ScenarioError
from handover_drake.fileio import atomic_path
from handover_drake.scenario.config import Scenario, load_scenario, validate

#: The object counts as held by a hand while its centre is within this distance of the
#: hand's grasp frame (it is gripped 5 cm from its centre), m, or while that hand's wrist
#: carries at least HELD_LOAD_FRACTION of its weight (a grip that slid along the object,
#: e.g. after a receiver let go and grasped again, still holds it).
HELD_DISTANCE = 0.09
HELD_LOAD_FRACTION = 0.5
#: Simulated time after the retreat begins (or after a time-out) before stopping early, s.
AFTER_RETREAT = 1.0
#: Chunk of simulated time between checks for an early stop, s.
CHECK_PERIOD = 0.25


@dataclasses.dataclass
class HandoverResult:
    """What one simulated handover produced.

    ``logs``: arrays sampled every 10 ms — ``t (T,)``; ``giver_pose``, ``receiver_pose``,
    ``object_pose`` ``(T, 7)`` (world, [x, y, z, qw, qx, qy, qz]); ``giver_twist``,
    ``receiver_twist`` ``(T, 6)`` (measured from the poses, world [v; ω]);
    ``giver_twist_command``, ``receiver_twist_command`` ``(T, 6)``; ``giver_load``,
    ``receiver_load`` ``(T,)`` (N along gravity, gripper weight subtracted);
    ``giver_fingers``, ``receiver_fingers`` ``(T, 2)`` (finger positions, m);
    ``release_phase``, ``receiver_phase`` ``(T,)``; ``giver_reference``,
    ``receiver_reference``, ``giver_gripper_reference``, ``receiver_gripper_reference``: the
    desired states sent to the plant's joint controllers ``[q_d; v_d]`` (the receiver's is
    its arm's, or its floating mount's ``[x, y, z, yaw, pitch, roll]`` and rates).

    ``events``: times (s, NaN if it did not happen) of ``receiver_close``,
    ``joint_grasp``, ``load_transfer``, ``zero_crossing``, ``release``, ``retract``,
    ``pull_start``, ``timeout``, ``missed``; ``exchange_pose`` (the giver's grasp pose at
    the joint grasp, 7-vector or None).
    """

    scenario: Scenario
    logs: dict
    events: dict
    exchange_pose: np.ndarray | None
    receiver_exchange_pose: np.ndarray | None
    outcome: dict
    timing: dict

    @property
    def success(self) -> bool:
        return bool(self.outcome["success"])

    def summary(self) -> dict:
        """JSON-ready summary: outcome, events, exchange pose, timing."""
        ev = {k: (None if not math.isfinite(v) else round(float(v), 4)) for k, v in
              self.events.items()}
        return {
            "scenario": self.scenario.name,
            "target_case": self.scenario.target_case,
            "receiver": self.scenario.receiver.behaviour,
            "object": self.scenario.object,
            "success": self.success,
            "outcome": self.outcome,
            "events": ev,
            "exchange_position": None if self.exchange_pose is None
            else [round(float(x), 4) for x in self.exchange_pose[:3]],
            "exchange_quaternion": None if self.exchange_pose is None
            else [round(float(x), 4) for x in self.exchange_pose[3:]],
            "timing": self.timing,
        }

    def save_log(self, path) -> Path:
        """Write the logs (and event times) to ``path`` (``.npz``) atomically."""
        path = Path(path)
        arrays = {k: np.asarray(v) for k, v in self.logs.items()}
        arrays.update({f"event_{k}": np.float64(v) for k, v in self.events.items()})
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)
        return path


def _as_scenario(scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return validate(scenario)
    if isinstance(scenario, str | Path):
        return load_scenario(scenario)
    raise ScenarioError(
        f"simulate() needs a Scenario, a preset name or a YAML path; got {type(scenario).__name__}"
    )


def simulate(scenario="moving", model=None, meshcat=None, duration=None) -> HandoverResult:
    """Simulate one handover of ``scenario`` (a Scenario, preset name or YAML path).

    ``model``: the pose DS (a path, a GMRDynamicalSystem, or None for the shipped default).
    ``meshcat``: record the run for replay when given. ``duration`` overrides the
    scenario's. The run stops early once the giver has retreated for a second (or the
    transfer timed out, or the receiver missed the object).
    """
    from pydrake.systems.analysis import Simulator

    from handover_drake.scenario.builder import build_handover
    from handover_drake.scenario.station import set_initial_state
    from handover_drake.systems.receiver import ReceiverPhase
    from handover_drake.systems.release import ReleasePhase

    s = _as_scenario(scenario)
    duration = s.duration if duration is None else float(duration)
    t_build = time.perf_counter()
    hd = build_handover(s, model, meshcat)
    station, plant = hd.station, hd.station.plant
    simulator = Simulator(hd.diagram)
    root = simulator.get_mutable_context()
    set_initial_state(
        station, plant.GetMyMutableContextFromRoot(root), hd.giver_q0, hd.receiver_q0,
        s.giver.grip_below_centre, s.object_mass,
    )
    release = hd.systems["release"]
    grasp_logic = hd.systems["grasp_logic"]
    release_ctx = release.GetMyContextFromRoot(root)
    grasp_ctx = grasp_logic.GetMyContextFromRoot(root)
    if meshcat is not None:
        _start_recording(hd.diagram)
    simulator.Initialize()
    t_start = time.perf_counter()
    t = 0.0
    while t < duration - 1e-9:
        t = min(duration, t + CHECK_PERIOD)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as exc:
            raise ScenarioError(f"the simulation failed at t = {t:.2f} s: {exc}") from None
        ev = release.events(release_ctx)
        phase = release.phase(release_ctx)
        if phase == ReleasePhase.RETRACT and t - ev["retract"] >= AFTER_RETREAT:
            break
        if phase == ReleasePhase.TIMED_OUT and t - ev["timeout"] >= AFTER_RETREAT:
            break
        rev = grasp_logic.events(grasp_ctx)
        if grasp_logic.phase(grasp_ctx) == ReceiverPhase.MISSED and t - rev["missed"] >= 1.0:
            break
    wall = time.perf_counter() - t_start
    if meshcat is not None:
        _stop_recording(hd.diagram)
    sim_time = float(root.get_time())
    logs = _collect_logs(hd, root)
    rel_ev = release.events(release_ctx)
    rec_ev = grasp_logic.events(grasp_ctx)
    events = {
        "receiver_close": rec_ev["close"],
        "joint_grasp": rel_ev["joint_grasp"],
        "receiver_grasp": rec_ev["grasp"],
        "load_transfer": rel_ev["load_transfer"],
        "zero_crossing": rel_ev["zero_crossing"],
        "release": rel_ev["release"],
        "retract": rel_ev["retract"],
        "pull_start": rec_ev["pull_start"],
        "timeout": rel_ev["timeout"],
        "missed": rec_ev["missed"],
    }
    exchange = _sample_at(logs, "giver_pose", events["joint_grasp"])
    receiver_exchange = _sample_at(logs, "receiver_pose", events["joint_grasp"])
    weight = station.object_body.get_mass(plant.GetMyContextFromRoot(root)) * float(
        np.linalg.norm(plant.gravity_field().gravity_vector())
    )
    outcome = _outcome(logs, events, grasp_logic.phase(grasp_ctx), weight)
    timing = {
        "simulated_s": round(sim_time, 4),
        "wall_s": round(wall, 3),
        "build_s": round(t_start - t_build, 3),
        "real_time_factor": round(sim_time / wall, 3) if wall > 0 else None,
        "time_step": s.plant.time_step,
    }
    return HandoverResult(s, logs, events, exchange, receiver_exchange, outcome, timing)


def _collect_logs(hd, root) -> dict:
    logs: dict = {}
    t = None
    for name, logger in hd.loggers.items():
        log = logger.FindLog(root)
        data = log.data().T.copy()
        if t is None:
            t = log.sample_times().copy()
        n = min(len(t), len(data))
        logs[name] = data[:n]
    n = min(len(v) for v in logs.values())
    logs = {k: v[:n] for k, v in logs.items()}
    logs["t"] = t[:n]
    for k in ("giver_load", "receiver_load", "release_phase", "receiver_phase"):
        logs[k] = logs[k][:, 0]
    for k in ("giver_fingers", "receiver_fingers"):
        logs[k] = logs[k][:, :2]
    for hand in ("giver", "receiver"):
        pose = logs[f"{hand}_pose"]
        if n >= 2:
            V = geo.twists_from_poses(logs["t"], pose[:, :3], pose[:, 3:])
            logs[f"{hand}_twist"] = np.vstack([V, V[-1:]])
        else:
            logs[f"{hand}_twist"] = np.zeros((n, 6))
    return logs


def _sample_at(logs, key, t_event):
    if not math.isfinite(t_event) or len(logs["t"]) == 0:
        return None
    i = int(np.clip(np.searchsorted(logs["t"], t_event), 0, len(logs["t"]) - 1))
    return logs[key][i].copy()


def _outcome(logs, events, receiver_phase, weight: float) -> dict:
    from handover_drake.systems.receiver import ReceiverPhase

    obj = logs["object_pose"][:, :3]
    d_giver = np.linalg.norm(obj - logs["giver_pose"][:, :3], axis=1)
    d_receiver = np.linalg.norm(obj - logs["receiver_pose"][:, :3], axis=1)
    carries = HELD_LOAD_FRACTION * weight
    held_by_giver = (d_giver <= HELD_DISTANCE) | (logs["giver_load"] >= carries)
    held_by_receiver = (d_receiver <= HELD_DISTANCE) | (logs["receiver_load"] >= carries)
    held = held_by_giver | held_by_receiver
    dropped = bool(len(held) and not np.all(held))
    t_drop = float(logs["t"][np.argmin(held)]) if dropped else None
    released = math.isfinite(events["release"])
    receiver_closed = receiver_phase in (
        ReceiverPhase.GRASPED, ReceiverPhase.PULLING, ReceiverPhase.HOLDING
    )
    in_receiver = bool(len(held) and held_by_receiver[-1] and receiver_closed)
    in_giver = bool(len(held) and held_by_giver[-1] and not released)
    after_grasp = released and math.isfinite(events["joint_grasp"]) and (
        events["release"] > events["joint_grasp"]
    )
    after_crossing = released and math.isfinite(events["zero_crossing"]) and (
        events["release"] >= events["zero_crossing"]
    )
    i_rel = None
    if released:
        i_rel = int(np.clip(np.searchsorted(logs["t"], events["release"]), 0, len(obj) - 1))
    success = bool(released and in_receiver and not dropped and after_grasp and after_crossing)
    return {
        "success": success,
        "released": released,
        "dropped": dropped,
        "drop_time": t_drop,
        "object_in_receiver_grip": in_receiver,
        "object_in_giver_grip": in_giver,
        "released_after_joint_grasp": bool(after_grasp),
        "released_after_zero_crossing": bool(after_crossing),
        "giver_load_at_release": (
            None if i_rel is None else round(float(logs["giver_load"][i_rel]), 4)
        ),
        "min_hand_distance_m": round(float(np.min(np.linalg.norm(
            logs["giver_pose"][:, :3] - logs["receiver_pose"][:, :3], axis=1))), 4)
        if len(obj) else None,
        "final_object_height_m": round(float(obj[-1, 2]), 4) if len(obj) else None,
    }


def _start_recording(diagram):
    for vis in _visualizers(diagram):
        vis.StartRecording()


def _stop_recording(diagram):
    for vis in _visualizers(diagram):
        vis.StopRecording()
        vis.PublishRecording()


def _visualizers(diagram):
    from pydrake.geometry import MeshcatVisualizer

    return [s for s in diagram.GetSystems() if isinstance(s, MeshcatVisualizer)]
