"""The floating receiver hand's mount: its coordinates of a hand pose, and their references.

The mount (``models/floating_hand_mount.urdf``) has x, y, z slides then rotations about
z, y, x; a recorded or scripted human hand drives it through :class:`HandMountReference`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import LeafSystem

#: Nominal orientation of a receiver's grasp frame facing the giver (which stands at the
#: origin): approach z along -x of W, pads' x pointing down, closing axis y along -y of W.
R_NOMINAL_RECEIVER = RotationMatrix(
    np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
)


def mount_coordinates(X_WGrasp: RigidTransform) -> np.ndarray:
    """Joint positions ``[x, y, z, yaw, pitch, roll]`` of the floating mount for a grasp pose.

    The mount's joints are x, y, z slides then rotations about z, y, x, so its last link's
    orientation is ``R_WM = Rz(yaw) Ry(pitch) Rx(roll)`` (Drake's roll-pitch-yaw) with
    ``R_WM = R_WGrasp R0ᵀ``.
    """
    R_WM = X_WGrasp.rotation() @ R_NOMINAL_RECEIVER.inverse()
    rpy = RollPitchYaw(R_WM)
    return np.concatenate(
        [X_WGrasp.translation(), [rpy.yaw_angle(), rpy.pitch_angle(), rpy.roll_angle()]]
    )


class HandMountReference(LeafSystem):
    """Desired state of the floating hand mount from a hand pose and twist.

    Input ports:
        pose (7): X_WG of the receiver's grasp frame, ``[x, y, z, qw, qx, qy, qz]``, world, m.
        twist (6, optional): its rate [v; ω], world, m/s and rad/s (unconnected: 0).

    Output ports:
        state_desired (12): the mount's ``[x, y, z, yaw, pitch, roll]`` and their rates.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {"twist": "0: the reference's rate is zero"}

    def __init__(self):
        super().__init__()
        self._pose = self.DeclareVectorInputPort("pose", 7)
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self.DeclareVectorOutputPort("state_desired", 12, self._calc)

    def _calc(self, context, output):
        x = self._pose.Eval(context)
        X = RigidTransform(Quaternion(x[3:] / np.linalg.norm(x[3:])), x[:3])
        q = mount_coordinates(X)
        qd = np.zeros(6)
        if self._twist.HasValue(context):
            V = self._twist.Eval(context)
            rpy = RollPitchYaw(roll=q[5], pitch=q[4], yaw=q[3])
            rpy_dt = rpy.CalcRpyDtFromAngularVelocityInParent(V[3:])
            qd = np.concatenate([V[:3], [rpy_dt[2], rpy_dt[1], rpy_dt[0]]])
        output.SetFromVector(np.concatenate([q, qd]))


def AddHandMountReference(builder, name: str = "receiver_hand_mount_reference"):
    """Add a :class:`HandMountReference` (ports left to the caller) and return it."""
    system = builder.AddNamedSystem(name, HandMountReference())
    return system
