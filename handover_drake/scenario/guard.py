"""Guards for impossible meetings: dexterity along a run, and bases too far apart.

- :func:`dexterity` measures, along an arm's logged joint positions, Yoshikawa's
  manipulability ``w(q) = √det(J Jᵀ)`` of its grasp frame (J the 6×7 spatial-velocity
  Jacobian) and the distance of every joint from its limit; :func:`dexterity_warnings`
  turns them into the summary's warnings (``near_singularity`` when ``w`` fell below
  :data:`MANIPULABILITY_THRESHOLD`, ``at_joint_limit`` when a joint came within
  :data:`JOINT_LIMIT_MARGIN` of its limit).
- :func:`check_hands_can_meet` is a scenario validation for two arms that must meet
  (moving and mixed cases): it solves one inverse-kinematics problem for both arms at
  once, the two grasp frames in the exchange relation of the DS targets
  (:func:`~handover_drake.scenario.builder.grasp_offset`), with both elbows bent by at
  least :data:`ELBOW_MARGIN` (a straight elbow is the LWR4+'s reach singularity). If no
  such pair of configurations exists the bases are too far apart (or too close) for the
  hands ever to meet, and it says so before simulating.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JacobianWrtVariable
from pydrake.solvers import Solve

from handover_drake.errors import ScenarioError
from handover_drake.scenario.builder import grasp_offset
from handover_drake.scenario.station import pose_from_config
from handover_drake.systems.impedance import add_torque_controlled_arm

#: Below this manipulability (√det(JJᵀ) of the 6×7 Jacobian) the arm counts as near a
#: singularity. In the moving preset the arms stay at or above 0.048 (the receiver's start
#: configuration); with the receiver's base at [1.85, 0.25] m both elbows straighten
#: (q4 → 0) and w falls to 0.
MANIPULABILITY_THRESHOLD = 0.02
#: A joint this close to its limit (rad) counts as at the limit. In the presets every joint
#: stays at least 3.4° from its limit while the arms retract (their retreat keeps a band
#: inside the limits, systems/ik.py); the closest is the giver's wrist (a5) on its approach
#: in replay_human and pose_changes, 1.1° (the IK's 1.15° margin).
JOINT_LIMIT_MARGIN = math.radians(0.5)
#: The smallest elbow bend (|q4|) accepted for a meeting configuration, rad.
ELBOW_MARGIN = math.radians(20.0)
#: Tolerances of the meeting pose in the IK check (m, rad).
MEET_POSITION_TOLERANCE = 0.01
MEET_ANGLE_TOLERANCE = math.radians(10.0)
#: Shoulders closer than this always admit a meeting with bent elbows (the IK finds one
#: facing each other up to 2.06 m apart, with the receiver 0.25 m to the side at 1.87 m),
#: so the IK is skipped, m.
SURELY_MEET_DISTANCE = 1.6
#: LWR4+ geometry: the shoulder height above the base and the straight-arm reach of the
#: grasp frame from it, m (upper arm 0.40 + forearm 0.39 + wrist 0.078 + gripper 0.16).
SHOULDER_HEIGHT = 0.31
ARM_REACH = 0.40 + 0.39 + 0.078 + 0.16
FLANGE_TO_GRASP = 0.16


def manipulability(J) -> np.ndarray:
    """Yoshikawa's ``w = √det(J Jᵀ)`` of Jacobians ``J`` (…, 6, n)."""
    J = np.asarray(J, float)
    return np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, -1, -2)), 0.0))


def dexterity(control_plant, frame, q) -> tuple[np.ndarray, np.ndarray]:
    """``(w (T,), margin (T, n))``: manipulability of ``frame`` and each joint's distance
    from its nearer limit (rad) at the joint positions ``q`` (T, n) of ``control_plant``
    (an arm alone, e.g. :func:`handover_drake.scenario.station.add_control_arm`)."""
    q = np.atleast_2d(np.asarray(q, float))
    ctx = control_plant.CreateDefaultContext()
    lo, hi = control_plant.GetPositionLowerLimits(), control_plant.GetPositionUpperLimits()
    w = np.empty(len(q))
    for i, qi in enumerate(q):
        control_plant.SetPositions(ctx, qi)
        J = control_plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, frame, np.zeros(3), control_plant.world_frame(),
            control_plant.world_frame())
        w[i] = manipulability(J)
    return w, np.minimum(q - lo, hi - q)


def dexterity_warnings(t, w, margin, threshold: float = MANIPULABILITY_THRESHOLD,
                       limit_margin: float = JOINT_LIMIT_MARGIN) -> dict:
    """The summary's dexterity report of one arm from :func:`dexterity`'s arrays."""
    t = np.asarray(t, float)
    i = int(np.argmin(w))
    j_time, j_joint = np.unravel_index(int(np.argmin(margin)), margin.shape)
    near = bool(w[i] < threshold)
    at_limit = bool(margin[j_time, j_joint] < limit_margin)
    return {
        "min_manipulability": round(float(w[i]), 5),
        "min_manipulability_time_s": round(float(t[i]), 4),
        "near_singularity": near,
        "at_joint_limit": at_limit,
        "closest_joint_to_limit": int(j_joint) + 1,  # a1 … a7
        "closest_limit_margin_deg": round(math.degrees(float(margin[j_time, j_joint])), 2),
    }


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
    if s.receiver.behaviour not in ("arm_ds", "fixed_site"):
        return
    X_WG = pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    X_WR = pose_from_config(s.receiver.base_xyz, s.receiver.base_rpy_deg)
    up = np.array([0.0, 0.0, SHOULDER_HEIGHT])
    d = float(np.linalg.norm(X_WG.multiply(up) - X_WR.multiply(up)))
    limit = 2.0 * ARM_REACH + s.grasp_separation
    hint = ("move receiver.base_xyz toward giver.base_xyz (the presets stand 1.5 m apart)")
    if d > limit:
        raise ScenarioError(
            f"the arms' shoulders are {d:.2f} m apart, more than two outstretched LWR4+ arms "
            f"and the grasp separation ({limit:.2f} m): the hands can never meet; {hint}"
        )
    if d <= SURELY_MEET_DISTANCE:
        return
    X_GgGr = grasp_offset(s.grasp_separation)
    found = meeting_configuration(X_WG, X_WR, X_GgGr, np.radians(s.giver.q0_deg),
                                  np.radians(s.receiver.q0_deg))
    if found is None:
        raise ScenarioError(
            f"the arms' bases are {d:.2f} m apart (shoulders) and no pair of arm "
            f"configurations puts the hands in the exchange pose with both elbows bent by "
            f"at least {math.degrees(ELBOW_MARGIN):.0f}° (a straight elbow is singular): the "
            f"hands would not meet; {hint}"
        )
