"""The pre-flight of a simulation: the checks of a scenario that need the arms' kinematics.

:func:`preflight` runs before a diagram is built (:func:`~handover_drake.scenario.builder
.build_handover` calls it). Today it has one check, :func:`check_hands_can_meet`: for two
arms whose hands must meet (moving and mixed cases, an arm receiver) standing farther apart
than :data:`SURELY_MEET_DISTANCE`, it solves one inverse-kinematics problem for both arms at
once, the two grasp frames in the exchange relation of the DS targets
(:func:`~handover_drake.scenario.frames.grasp_offset`), with both elbows bent by at least
:data:`ELBOW_MARGIN` (a straight elbow is the LWR4+'s reach singularity). If no such pair
of configurations exists the bases are too far apart (or too close) for the hands ever to
meet, and it says so before simulating. The plant-free part of that check (shoulders
beyond two arms' reach) is :func:`~handover_drake.scenario.checks.check_shoulders_within_reach`.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.solvers import Solve

from handover_drake.errors import ScenarioError
from handover_drake.scenario.checks import (
    ARM_RECEIVERS,
    MEETING_HINT,
    check_shoulders_within_reach,
    shoulder,
)
from handover_drake.scenario.frames import FLANGE_TO_GRASP, grasp_offset, pose_from_config
from handover_drake.systems.impedance import add_torque_controlled_arm

#: The smallest elbow bend (|q4|) accepted for a meeting configuration, rad.
ELBOW_MARGIN = math.radians(20.0)
#: Tolerances of the meeting pose in the IK check (m, rad).
MEET_POSITION_TOLERANCE = 0.01
MEET_ANGLE_TOLERANCE = math.radians(10.0)
#: Shoulders at most this far apart always admit a meeting with bent elbows (the arms can
#: face each other with both elbows bent well beyond it), so the IK is skipped, m.
SURELY_MEET_DISTANCE = 1.6


def preflight(scenario) -> None:
    """Raise :class:`ScenarioError` if ``scenario`` cannot be simulated for a reason that
    only the arms' kinematics show (module docstring)."""
    if scenario.target_case in ("moving", "mixed"):
        check_hands_can_meet(scenario)


def _two_arm_plant(X_WG: RigidTransform, X_WR: RigidTransform):
    plant = MultibodyPlant(0.0)
    frames = []
    for name, X in (("giver", X_WG), ("receiver", X_WR)):
        arm = add_torque_controlled_arm(plant, X, name)
        frames.append(plant.AddFrame(FixedOffsetFrame(
            f"{name}_grasp", plant.GetFrameByName("tool0", arm),
            RigidTransform([0.0, 0.0, FLANGE_TO_GRASP]))))
    plant.Finalize()
    return plant, frames


def meeting_configuration(X_WG: RigidTransform, X_WR: RigidTransform, X_GgGr: RigidTransform,
                          q0_giver, q0_receiver, elbow_margin: float = ELBOW_MARGIN):
    """Joint positions ``(q_giver, q_receiver)`` at which the receiver's grasp frame is at
    ``X_GgGr`` in the giver's (within the meeting tolerances), joints within their limits
    and both elbows bent by at least ``elbow_margin`` on the side of their start
    configurations; None if the solver finds none (from the start configurations and two
    perturbed guesses)."""
    plant, (Gg, Gr) = _two_arm_plant(X_WG, X_WR)
    q0 = np.concatenate([q0_giver, q0_receiver])
    rng = np.random.default_rng(0)
    for attempt in range(3):
        ik = InverseKinematics(plant, with_joint_limits=True)
        p = X_GgGr.translation()
        tol = np.full(3, MEET_POSITION_TOLERANCE)
        ik.AddPositionConstraint(Gr, np.zeros(3), Gg, p - tol, p + tol)
        ik.AddOrientationConstraint(Gg, X_GgGr.rotation(), Gr, RotationMatrix(),
                                    MEET_ANGLE_TOLERANCE)
        q = ik.q()
        for k, start in ((3, q0_giver[3]), (10, q0_receiver[3])):
            if start < 0:
                ik.prog().AddBoundingBoxConstraint(-math.radians(120), -elbow_margin, q[k])
            else:
                ik.prog().AddBoundingBoxConstraint(elbow_margin, math.radians(120), q[k])
        guess = q0 if attempt == 0 else q0 + rng.normal(0.0, 0.3, q0.shape)
        ik.prog().AddQuadraticErrorCost(np.eye(len(q0)) * 1e-3, q0, q)
        result = Solve(ik.prog(), guess)
        if result.is_success():
            sol = result.GetSolution(q)
            return sol[:7], sol[7:]
    return None


def check_hands_can_meet(scenario) -> None:
    """Raise :class:`ScenarioError` if two arms whose hands must meet never can.

    Only for an arm receiver (``arm_ds`` or ``fixed_site``); a recorded or scripted hand
    goes where it is told. Shoulders farther apart than two straight arms plus the grasp
    separation are rejected at once; otherwise one IK problem decides
    (:func:`meeting_configuration`).
    """
    s = scenario
    if s.receiver.behaviour not in ARM_RECEIVERS:
        return
    check_shoulders_within_reach(s)
    d = float(np.linalg.norm(shoulder(s.giver) - shoulder(s.receiver)))
    if d <= SURELY_MEET_DISTANCE:
        return
    X_WG = pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    X_WR = pose_from_config(s.receiver.base_xyz, s.receiver.base_rpy_deg)
    X_GgGr = grasp_offset(s.grasp_separation)
    found = meeting_configuration(X_WG, X_WR, X_GgGr, np.radians(s.giver.q0_deg),
                                  np.radians(s.receiver.q0_deg))
    if found is None:
        raise ScenarioError(
            f"the arms' bases are {d:.2f} m apart (shoulders) and no pair of arm "
            f"configurations puts the hands in the exchange pose with both elbows bent by "
            f"at least {math.degrees(ELBOW_MARGIN):.0f}° (a straight elbow is singular): the "
            f"hands would not meet; {MEETING_HINT}"
        )
