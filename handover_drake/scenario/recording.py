"""A simulated handover as an MCAP log: :func:`run_record` turns a
:class:`~handover_drake.scenario.simulate.HandoverResult` into the arrays of a
:class:`~handover_drake.logs.RunRecord`; :func:`write_run_mcap` writes ``run.mcap`` from it
(topics: :mod:`handover_drake.logs.mcap_writer`). The clock is the simulation's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from handover_drake.logs import RunRecord
from handover_drake.logs import write_run_mcap as write_record
from handover_drake.scenario.frames import (
    FLANGE_TO_GRASP,
    GIVER_HAND_IN_GRASP,
    RECEIVER_HAND_IN_GRASP,
)
from handover_drake.systems.poses import pose_vector
from handover_drake.systems.receiver_grasp import ReceiverPhase
from handover_drake.systems.release import ReleasePhase

#: Joint names of the arms (as in ``models/lwr4.urdf``) and of the floating hand mount.
ARM_JOINT_NAMES = tuple(f"joint_a{i}" for i in range(1, 8))
MOUNT_JOINT_NAMES = ("x", "y", "z", "rz", "ry", "rx")

RELEASE_PHASE_NAMES = {int(p): p.name.lower() for p in ReleasePhase}
RECEIVER_PHASE_NAMES = {int(p): p.name.lower() for p in ReceiverPhase}


def wrist_in_hand(hand_in_grasp: RigidTransform) -> np.ndarray:
    """The flange (wrist) frame in a hand frame H, ``[x y z qw qx qy qz]``: H is the grasp
    frame G times ``hand_in_grasp``, G is :data:`~handover_drake.scenario.station.FLANGE_TO_GRASP`
    along the flange's z."""
    X_FG = RigidTransform([0.0, 0.0, FLANGE_TO_GRASP])
    return pose_vector((X_FG @ hand_in_grasp).inverse())


def _joints(states: np.ndarray):
    n = states.shape[1] // 2
    names = ARM_JOINT_NAMES if n == len(ARM_JOINT_NAMES) else MOUNT_JOINT_NAMES
    return names, states[:, :n], states[:, n:]


def run_record(result) -> RunRecord:
    """The arrays of ``result`` (a HandoverResult) as a :class:`RunRecord`."""
    logs = result.logs
    verdict = result.summary()["verdict"]
    events = [(t, name, name.replace("_", " ")) for name, t in result.events.items()
              if math.isfinite(t)]
    t_end = float(logs["t"][-1]) if len(logs["t"]) else 0.0
    events.append((t_end, "verdict", f"{verdict['status']}: {verdict['reason']}",
                   "warning" if verdict["status"] == "failed" else "info"))
    return RunRecord(
        t=logs["t"],
        frames={"giver_hand": logs["giver_pose"], "receiver_hand": logs["receiver_pose"],
                "object": logs["object_pose"]},
        fixed_frames={"giver_wrist": ("giver_hand", wrist_in_hand(GIVER_HAND_IN_GRASP)),
                      "receiver_wrist": ("receiver_hand",
                                         wrist_in_hand(RECEIVER_HAND_IN_GRASP))},
        joints={arm: _joints(logs[f"{arm}_joints"]) for arm in ("giver", "receiver")},
        wrenches={arm: logs[f"{arm}_wrist_wrench"] for arm in ("giver", "receiver")},
        loads={arm: logs[f"{arm}_load"] for arm in ("giver", "receiver")},
        grippers={arm: (logs[f"{arm}_gripper_width"], logs[f"{arm}_fingers"])
                  for arm in ("giver", "receiver")},
        ds_twists={arm: logs[f"{arm}_twist_command"] for arm in ("giver", "receiver")},
        hand_twists={arm: logs[f"{arm}_twist"] for arm in ("giver", "receiver")},
        phases={"/giver/release_phase": (logs["release_phase"], RELEASE_PHASE_NAMES),
                "/receiver/grasp_phase": (logs["receiver_phase"], RECEIVER_PHASE_NAMES)},
        perceived_hand=(logs["perceived_receiver_pose"], logs["perceived_receiver_tracking"],
                        logs["perceived_receiver_age"]),
        events=events,
        metadata={"handover_drake": {
            "scenario": result.scenario.name, "clock": "simulation",
            "target_case": result.scenario.target_case,
            "receiver": result.scenario.receiver.behaviour, "object": result.scenario.object,
            "verdict": verdict["status"], "reason": verdict["reason"]}},
    )


def write_run_mcap(result, path) -> Path:
    """Write ``result`` (a HandoverResult) as an MCAP log to ``path``, atomically."""
    return write_record(path, run_record(result))
