"""MCAP logs of the robot's side: what the ``hardware`` controller saw and did
(:func:`hardware_run_record`) and what the ``mock-robot`` simulated (:func:`mock_robot_record`),
on the robot's clock with the wall time alongside (the topics of
:mod:`handover_drake.logs.mcap_writer`; ``write_run_mcap`` writes either).

The controller's clock is the robot's (its status time stamps, :class:`HardwareControllerLoop`);
the mock robot's is its simulation's, which is the clock of the status it publishes. The wall
time of each log sample is interpolated between the wall-clock readings taken as the loop
ran, ``(robot time, wall time)`` pairs.
"""

from __future__ import annotations

import math

import numpy as np

from handover_drake.logs import RunRecord
from handover_drake.scenario.frames import GIVER_HAND_IN_GRASP, RECEIVER_HAND_IN_GRASP
from handover_drake.scenario.recording import ARM_JOINT_NAMES, RECEIVER_PHASE_NAMES, wrist_in_hand
from handover_drake.scenario.recording import RELEASE_PHASE_NAMES as RELEASE_NAMES


def _log(logger, context):
    log = logger.FindLog(context)
    return log.sample_times().copy(), log.data().T.copy()


def _logged(loggers: dict, context) -> tuple[np.ndarray, dict]:
    """The loggers' common sample times and each one's rows (all log at one period)."""
    logs = {name: _log(logger, context) for name, logger in loggers.items()}
    n = min(len(t) for t, _ in logs.values())
    t = next(iter(logs.values()))[0][:n]
    return t, {name: rows[:n] for name, (_, rows) in logs.items()}


def wall_times(t: np.ndarray, wall_clock) -> np.ndarray | None:
    """Wall times (s since the epoch) at robot times ``t`` from ``(robot, wall)`` pairs:
    interpolated between them, carried on at the robot clock's rate outside them."""
    pairs = np.asarray(wall_clock, float).reshape(-1, 2)
    if len(pairs) == 0:
        return None
    inside = np.interp(t, pairs[:, 0], pairs[:, 1])
    before = pairs[0, 1] + (t - pairs[0, 0])
    after = pairs[-1, 1] + (t - pairs[-1, 0])
    return np.where(t < pairs[0, 0], before, np.where(t > pairs[-1, 0], after, inside))


def hardware_run_record(loop, scenario_name: str, wall_clock=None) -> RunRecord:
    """The ``hardware`` command's run: a :class:`HardwareControllerLoop` after it ran."""
    controller = loop.controller
    t, L = _logged(controller.loggers, loop.context)
    rel = controller.release
    events = [(te, name, name.replace("_", " ")) for name, te in
              rel.events(rel.GetMyContextFromRoot(loop.context)).items() if math.isfinite(te)]
    age = L["pose_age"][:, 0]
    tracking = (age <= controller.station.watchdog.max_pose_age).astype(float)
    wall = wall_times(t, loop.wall_clock if wall_clock is None else wall_clock)
    return RunRecord(
        t=t,
        frames={"giver_hand": L["giver_pose"]},
        fixed_frames={"giver_wrist": ("giver_hand", wrist_in_hand(GIVER_HAND_IN_GRASP))},
        joints={"giver": (ARM_JOINT_NAMES, L["giver_joints"][:, :7], L["giver_joints"][:, 7:])},
        wrenches={"giver": L["giver_wrist_wrench"]},
        loads={"giver": L["giver_load"][:, 0]},
        grippers={"giver": (L["giver_gripper_width"][:, 0], None)},
        ds_twists={"giver": L["giver_twist_command"]},
        phases={"/giver/release_phase": (L["release_phase"][:, 0], RELEASE_NAMES)},
        perceived_hand=(L["receiver_pose"], tracking, age),
        events=events, wall_time=wall,
        metadata={"handover_drake": {"scenario": scenario_name, "clock": "robot",
                                     "source": "hardware"}},
    )


def mock_robot_record(mock, context, wall_clock) -> RunRecord:
    """The ``mock-robot`` command's simulation: its arm, gripper, object and person."""
    t, L = _logged(mock.loggers, context)
    g = L["giver_fingers"][:, :2]
    r = L["receiver_fingers"][:, :2]
    return RunRecord(
        t=t,
        frames={"giver_hand": L["giver_pose"], "receiver_hand": L["receiver_pose"],
                "object": L["object_pose"]},
        fixed_frames={"giver_wrist": ("giver_hand", wrist_in_hand(GIVER_HAND_IN_GRASP)),
                      "receiver_wrist": ("receiver_hand",
                                         wrist_in_hand(RECEIVER_HAND_IN_GRASP))},
        joints={"giver": (ARM_JOINT_NAMES, L["giver_q"], None)},
        grippers={"giver": (g.sum(axis=1), g), "receiver": (r.sum(axis=1), r)},
        phases={"/receiver/grasp_phase": (L["person_phase"][:, 0], RECEIVER_PHASE_NAMES)},
        wall_time=wall_times(t, wall_clock),
        metadata={"handover_drake": {"scenario": mock.scenario.name, "clock": "robot",
                                     "source": "mock-robot"}},
    )
