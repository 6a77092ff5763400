"""Frames of the handover scene: poses from a scenario's numbers, the paper's hand frame
in each gripper, the grasp offsets of the exchange, and the LWR4+'s reach.

Pure geometry (``pydrake.math`` only): the scenario's checks, the controllers, the
station and the figures read these, so none of them needs another's module for a frame.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

#: LWR4+ geometry (models/lwr4.urdf): the shoulder (joint a2) above the base, the gripper's
#: grasp frame beyond the flange, and the farthest a grasp frame can be from the shoulder
#: (upper arm 0.40 + forearm 0.39 + wrist 0.078 + gripper, all stretched), m.
SHOULDER_HEIGHT = 0.31
FLANGE_TO_GRASP = 0.16
ARM_REACH = 0.40 + 0.39 + 0.078 + FLANGE_TO_GRASP
#: Joint position limits of the LWR4+'s joints a1..a7 (degrees, models/lwr4.urdf).
JOINT_LIMITS_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0)
#: The KUKA LWR4+'s rated payload (kg).
MAX_PAYLOAD = 7.0

#: The hand frame H of the paper (section 3, Fig. 1) in each gripper's grasp frame G.
#: H's z is out of the palm (G's approach axis z), its y points up and x completes the
#: right-handed frame; the pose DS sees hands (and learns from demonstrations) in H.
#: The giver grips with G's x up, the receiver with G's x down, so H = G·Rz(∓90°).
GIVER_HAND_IN_GRASP = RigidTransform(RotationMatrix.MakeZRotation(-np.pi / 2))
RECEIVER_HAND_IN_GRASP = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2))


def pose_from_config(xyz, rpy_deg) -> RigidTransform:
    """Pose of a position (m) and roll-pitch-yaw angles (degrees, Drake's convention)."""
    rpy = RollPitchYaw(np.radians(np.asarray(rpy_deg, float)))
    return RigidTransform(rpy, np.asarray(xyz, float))


def object_in_grasp(grip_below_centre: float) -> RigidTransform:
    """X_GO: the object's frame in a grasp frame that holds it ``grip_below_centre`` m below
    its centre (the grasp frame's x points up, along the object's long axis, its z)."""
    return RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2), [grip_below_centre, 0.0, 0.0])


def grasp_offset(separation: float) -> RigidTransform:
    """X_GrGg: the giver's grasp frame in the receiver's grasp frame at the exchange.

    The receiver's grasp frame rotated 180° about its y axis (the hands face each other)
    and shifted by ``separation`` along its x (the giver grips the lower part, the
    receiver the upper one; the giver's grasp x points up, the receiver's down, so the
    same transform also gives the receiver's grasp frame in the giver's).
    """
    return RigidTransform(RotationMatrix.MakeYRotation(np.pi), [separation, 0.0, 0.0])


def hand_target_offset(separation: float, giver: bool) -> RigidTransform:
    """X_TD: a DS target D in the other hand's frame T, both in the paper's hand frame H.

    Section 3: the giver's target is the receiver's hand frame rotated 180° about its y
    axis, with a constant offset toward the object's free part: ``separation`` below the
    receiver's hand (the giver grips the lower part). The receiver's target in the
    giver's hand frame is the same rotation, ``separation`` above it. This is
    :func:`grasp_offset` expressed in the hand frames H.
    """
    dy = -separation if giver else separation
    return RigidTransform(RotationMatrix.MakeYRotation(np.pi), [0.0, dy, 0.0])


def giver_hand_in_object(scenario) -> RigidTransform:
    """X_OH: the giver's hand frame H in the object's frame O for the scenario's nominal
    grip (``giver.grip_below_centre`` below the object's centre)."""
    X_GO = object_in_grasp(scenario.giver.grip_below_centre)
    return X_GO.inverse() @ GIVER_HAND_IN_GRASP
