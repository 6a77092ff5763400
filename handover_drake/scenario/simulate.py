"""Run one handover: :func:`simulate` -> :class:`HandoverResult` (logs, events, outcome).

The outcome is judged from physics (:mod:`handover_drake.scenario.outcome`): success = at
the end the object touches both of the receiver's fingers and none of the giver's bodies,
and it never touched the floor (contact results); the release checks look at the instant
the giver's gripper was commanded open; a failed run names its reason; the transfer
figures and the arms' dexterity warnings go with it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import MeshcatVisualizer
from pydrake.systems.analysis import Simulator

from handover_drake import geometry as geo
from handover_drake.ds import load_model
from handover_drake.errors import ModelError, ScenarioError
from handover_drake.fileio import atomic_path
from handover_drake.scenario import outcome as oc
from handover_drake.scenario.approach import approach_summary, rounded
from handover_drake.scenario.builder import CONTACT_GROUPS, build_handover, split_log
from handover_drake.scenario.checks import validate
from handover_drake.scenario.config import Scenario, load_scenario
from handover_drake.scenario.dexterity import dexterity, dexterity_warnings
from handover_drake.scenario.settle import SettledMonitor
from handover_drake.scenario.station import add_control_arm, set_initial_state
from handover_drake.systems.release import ReleasePhase

#: Simulated time after the retreat begins (or after a time-out) before stopping early, s:
#: long enough for the arms to be back at their start configurations.
AFTER_RETREAT = 2.5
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
    #: The approach figures (handover_drake.scenario.approach), from the plant's poses.
    approach: dict = dataclasses.field(default_factory=dict)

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
            "giver_policy": self.scenario.giver.policy,
            "object": self.scenario.object,
            "success": self.success,
            "outcome": self.outcome,
            "events": ev,
            "exchange_position": None if self.exchange_pose is None
            else [round(float(x), 4) for x in self.exchange_pose[:3]],
            "exchange_quaternion": None if self.exchange_pose is None
            else [round(float(x), 4) for x in self.exchange_pose[3:]],
            "timing": self.timing,
            "verdict": verdict(self.scenario, self.outcome, self.events),
            "approach": self.approach,
        }

    def save_log(self, path) -> Path:
        """Write the logs (and event times) to ``path`` (``.npz``) atomically."""
        path = Path(path)
        arrays = {k: np.asarray(v) for k, v in self.logs.items()}
        arrays.update({f"event_{k}": np.float64(v) for k, v in self.events.items()})
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)
        return path


def expected_outcome(s: Scenario) -> str:
    """What a correct giver does in ``s``: ``"handed_over"``, or ``"kept"`` when the
    receiver never takes the load (``receiver.pulls: false`` or the ``never_pulls`` fault),
    so the giver must keep the object and retract with it after its time-out."""
    if not s.receiver.pulls or s.faults.receiver.never_pulls:
        return "kept"
    return "handed_over"


def verdict(s: Scenario, outcome: dict, events: dict) -> dict:
    """What happened, in words: ``status`` (``success``, ``expected`` or ``failed``), the
    ``expected`` outcome of the scenario and a one-line ``reason``."""

    def t(name):
        v = events.get(name)
        return v if v is not None and math.isfinite(v) else None

    expected = expected_outcome(s)
    o = outcome
    if o["dropped"]:
        who = "after the giver released it" if o["released"] else "from the giver's grip"
        reason = f"the object fell at t = {o['drop_time']:.2f} s, {who}"
    elif o["released"] and not o["released_after_joint_grasp"]:
        reason = "the giver let go before the receiver's joint grasp"
    elif o["released"] and not o["released_after_zero_crossing"]:
        reason = "the giver let go before its wrist load crossed zero"
    elif o["released"] and not o["object_in_receiver_grip"]:
        reason = "the giver let go but the object did not end in the receiver's grip"
    elif o["success"]:
        reason = f"handed over: the giver released at t = {t('release'):.2f} s"
    elif t("missed") is not None:
        reason = f"the receiver closed its fingers beside the object (t = {t('missed'):.2f} s)"
    elif t("joint_grasp") is None:
        gap = o.get("min_hand_distance_m")
        reason = ("no joint grasp: the hands came no closer than "
                  f"{gap:.3f} m" if gap is not None else "no joint grasp")
        if t("receiver_close") is None:
            reason += " and the receiver never closed its fingers"
    elif t("timeout") is not None:
        reason = (f"the receiver never took the load: the giver timed out at "
                  f"t = {t('timeout'):.2f} s and kept the object")
    else:
        reason = "no release before the end of the run (give a longer duration)"
    if o["success"]:
        status = "success"
    elif (expected == "kept" and o["object_in_giver_grip"] and not o["released"]
          and not o["dropped"]):
        status, reason = "expected", "kept the object, as expected (the receiver never pulled)"
    else:
        status = "failed"
    return {"status": status, "expected": expected, "reason": reason}


def _when(t) -> str:
    """An event time for the console: seconds, or "never" for one that did not happen."""
    return "never" if t is None else f"{t} s"


def describe_run(scenario, summary: dict) -> list[str]:
    """A run in a few lines for the console (``handover-drake simulate``): the verdict, the
    events, where the exchange was, every warning of ``summary`` and the timing."""
    ev, o, v = summary["events"], summary["outcome"], summary["verdict"]
    word = {"success": "SUCCESS", "expected": "AS EXPECTED", "failed": "FAILED"}[v["status"]]
    released = ""
    if o["released"]:
        released = (" (after the load transfer)" if o["released_after_load_transfer"]
                    else " (before the receiver carried the load)")
    where = (f"exchange at {summary['exchange_position']} m" if summary["exchange_position"]
             else f"no exchange (closest hand distance {o['min_hand_distance_m']} m)")
    lines = [
        f"{scenario.name}: {word}: {v['reason']} ({scenario.target_case} target, "
        f"{scenario.receiver.behaviour} receiver, {scenario.object})",
        f"  joint grasp {_when(ev['joint_grasp'])}, load zero crossing "
        f"{_when(ev['zero_crossing'])}, release {_when(ev['release'])}{released}, "
        f"retreat {_when(ev['retract'])}",
        f"  {where}; dropped {o['dropped']}, in receiver's grip "
        f"{o['object_in_receiver_grip']}, in giver's grip {o['object_in_giver_grip']}",
    ]
    lines += [f"  warning: {warning}" for warning in o.get("warnings", [])]
    outside = (summary.get("approach") or {}).get("outside_domain")
    if outside:
        lines.append(f"  warning: {100 * outside:.0f} % of a hand's approach lay outside the "
                     "states the model was trained on (approach.outside_domain in summary.json)")
    t = summary["timing"]
    lines.append(f"  {t['simulated_s']} s simulated in {t['wall_s']} s (real-time factor "
                 f"{t['real_time_factor']})")
    return lines


def check_duration(duration) -> float:
    """``duration`` as a float, or :class:`ScenarioError` unless it is positive and finite."""
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise ScenarioError(f"duration must be a positive number of seconds; got {duration!r}") \
            from None
    if not (math.isfinite(d) and d > 0):
        raise ScenarioError(f"duration must be a positive number of seconds; got {d}")
    return d


def check_pose_model(model):
    """The pose DS model the simulation needs: a 6-D (pose) model; a path is loaded.

    Raises :class:`~handover_drake.errors.ModelError` for a model of another dimension, so
    a run never starts with a DS that cannot drive a hand's position and orientation.
    """
    if model is None:
        return None
    m = load_model(model) if isinstance(model, str | Path) else model
    if getattr(m, "dim", 6) != 6:
        where = f"{model} is" if isinstance(model, str | Path) else "the model is"
        raise ModelError(
            f"the simulation drives the hands' position and orientation and needs a 6-D pose "
            f"model (ξ = [p̂; e_o]); {where} {m.dim}-D"
            + (" (positions only)" if m.dim == 3 else "")
            + ": train one on 6-D demonstrations (e.g. --format robottasks or csv with "
            "quaternions)")
    return m


def _as_scenario(scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return validate(scenario)
    if isinstance(scenario, str | Path):
        return load_scenario(scenario)
    raise ScenarioError(
        f"simulate() needs a Scenario, a preset name or a YAML path; got {type(scenario).__name__}"
    )


def simulate(scenario="moving", model=None, meshcat=None, duration=None,
             stop_when_settled: bool = False) -> HandoverResult:
    """Simulate one handover of ``scenario`` (a Scenario, preset name or YAML path).

    ``model``: the pose DS (a path, a GMRDynamicalSystem, or None for the shipped default).
    ``meshcat``: record the run for replay when given. ``duration`` overrides the
    scenario's. The run stops early once the giver has retreated for a second (or the
    transfer timed out, or the receiver missed the object). ``stop_when_settled`` also
    ends it once its outcome is physically settled (:mod:`handover_drake.scenario.settle`:
    the object held by the receiver's fingers only with both arms at rest at their start,
    or lying on the floor; ``timing["settled"]`` says which).
    """
    s = _as_scenario(scenario)
    duration = s.duration if duration is None else check_duration(duration)
    model = check_pose_model(model)
    t_build = time.perf_counter()
    hd = build_handover(s, model, meshcat)
    station, plant = hd.station, hd.station.plant
    simulator = Simulator(hd.diagram)
    root = simulator.get_mutable_context()
    set_initial_state(
        station, plant.GetMyMutableContextFromRoot(root), hd.giver.q0, hd.receiver.q0,
        s.giver.grip_below_centre, s.object_mass,
    )
    release = hd.giver.release
    grasp_logic = hd.receiver.grasp_logic
    release_ctx = release.GetMyContextFromRoot(root)
    grasp_ctx = grasp_logic.GetMyContextFromRoot(root)
    if meshcat is not None:
        _start_recording(hd.diagram)
    simulator.Initialize()
    monitor = None
    if stop_when_settled:
        monitor = SettledMonitor(hd, root)
        simulator.set_monitor(monitor)
    t_start = time.perf_counter()
    t = 0.0
    while t < duration - 1e-9:
        t = min(duration, t + CHECK_PERIOD)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as exc:
            raise ScenarioError(f"the simulation failed at t = {t:.2f} s: {exc}") from None
        if monitor is not None and monitor.reason is not None:
            break
        ev = release.events(release_ctx)
        phase = release.phase(release_ctx)
        rev = grasp_logic.events(grasp_ctx)
        # An arm receiver retracts too, ``retract_after`` s after its pull ended.
        receiver_done = not station.receiver_is_arm or s.receiver.retract_after < 0 or (
            math.isfinite(rev["pull_end"])
            and t - rev["pull_end"] >= s.receiver.retract_after + AFTER_RETREAT
        )
        if (phase == ReleasePhase.RETRACT and t - ev["retract"] >= AFTER_RETREAT
                and receiver_done):
            break
        if phase == ReleasePhase.TIMED_OUT and t - ev["timeout"] >= AFTER_RETREAT:
            break
        rev = grasp_logic.events(grasp_ctx)
        if grasp_logic.machine_at(grasp_ctx).gave_up and t - rev["missed"] >= 1.0:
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
        "regrip": rel_ev["regrip"],
        "missed": rec_ev["missed"],
    }
    exchange = _sample_at(logs, "giver_pose", events["joint_grasp"])
    receiver_exchange = _sample_at(logs, "receiver_pose", events["joint_grasp"])
    weight = station.object_body.get_mass(plant.GetMyContextFromRoot(root)) * float(
        np.linalg.norm(plant.gravity_field().gravity_vector())
    )
    outcome = _outcome(logs, events, weight, s, hd)
    timing = {
        "simulated_s": round(sim_time, 4),
        "wall_s": round(wall, 3),
        "build_s": round(t_start - t_build, 3),
        "real_time_factor": round(sim_time / wall, 3) if wall > 0 else None,
        "time_step": s.plant.time_step,
        "settled": None if monitor is None else monitor.reason,
    }
    # a receiver reaching its site on the demonstration's profile has no DS figures
    receiver_ds = None if hd.receiver.site_reach is not None else hd.receiver.ds.pose_ds
    approach = approach_summary(s, logs, events, hd.giver.ds.pose_ds, receiver_ds)
    return HandoverResult(s, logs, events, exchange, receiver_exchange, outcome, timing,
                          rounded(approach))


def _collect_logs(hd, root) -> dict:
    log = hd.log.FindLog(root)
    logs = split_log(log.data().T.copy(), hd.log_layout, log.sample_times().copy())
    n = len(logs["t"])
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


def _outcome(logs, events, weight: float, s, hd) -> dict:
    """The outcome from physics (:mod:`handover_drake.scenario.outcome`): contact results,
    wrist loads, the giver's gripper command; the transfer figures; dexterity warnings."""
    t = logs["t"]
    contacts = {g: logs["contact_forces"][:, i] for i, g in enumerate(CONTACT_GROUPS)}
    # The giver's gripper command: open when its finger targets move outward.
    q_ref = logs["giver_gripper_reference"][:, 0]
    grip = (q_ref <= q_ref[0] + 1e-4).astype(float) if len(t) else np.zeros(0)
    t_open = oc.opening_time(t, grip)
    d_hands = np.linalg.norm(logs["giver_pose"][:, :3] - logs["receiver_pose"][:, :3], axis=1)
    arms = {"giver": (hd.station.X_W_giver_base, logs["giver_joints"][:, :7])}
    if hd.station.receiver_is_arm:
        arms["receiver"] = (hd.station.X_W_receiver_base, logs["receiver_joints"][:, :7])
    flags = {}
    for who, (X, q) in arms.items():
        plant, frame = add_control_arm(X)
        w, margin = dexterity(plant, frame, q[::5])
        flags[who] = dexterity_warnings(t[::5], w, margin)
    grasp_threshold = s.receiver.grip_force_threshold
    out = oc.judge(t, contacts, logs["giver_load"], logs["receiver_load"], weight, t_open,
                   grasp_threshold, float(d_hands.min()) if len(t) else None, flags)
    t_grasp = oc.first_grasp_time(t, contacts, grasp_threshold)
    out.update(oc.transfer_figures(t, logs["giver_load"], logs["receiver_load"], weight,
                                   t_grasp if math.isfinite(t_grasp) else 0.0, t_open))
    n = logs["giver_fingers"].shape[1] if len(t) else 0
    t_full = oc.fully_open_time(t, logs["giver_gripper_reference"][:, :n],
                                logs["giver_fingers"][:, :n], t_open) if n else math.nan
    out["giver_overshoot_while_loosened_N"] = oc.loosened_overshoot(
        t, logs["giver_load"], t_open, t_full)
    obj = logs["object_pose"][:, :3]
    out.update({
        "dropped": out["touched_floor"],
        "drop_time": out["floor_time_s"],
        "object_in_receiver_grip": out["object_in_receiver_fingers"],
        "object_in_giver_grip": out["object_in_giver_hand"],
        "released_after_zero_crossing": bool(
            math.isfinite(t_open) and math.isfinite(events["zero_crossing"])
            and t_open >= events["zero_crossing"] - 1e-9),
        "giver_load_at_release": None if not math.isfinite(t_open) else round(float(
            logs["giver_load"][min(int(np.searchsorted(t, t_open)), len(t) - 1)]), 4),
        "min_hand_distance_m": round(float(d_hands.min()), 4) if len(t) else None,
        "final_object_height_m": round(float(obj[-1, 2]), 4) if len(obj) else None,
        "dexterity": flags,
        "warnings": [f"{who} arm near a singularity (manipulability "
                     f"{f['min_manipulability']})" for who, f in flags.items()
                     if f["near_singularity"]]
        + [f"{who} arm joint a{f['closest_joint_to_limit']} at its limit"
           for who, f in flags.items() if f["at_joint_limit"]],
    })
    return out


def _start_recording(diagram):
    for vis in _visualizers(diagram):
        vis.StartRecording()


def _stop_recording(diagram):
    for vis in _visualizers(diagram):
        vis.StopRecording()
        vis.PublishRecording()


def _visualizers(diagram):
    return [s for s in diagram.GetSystems() if isinstance(s, MeshcatVisualizer)]
