"""The learned pose DS as a Drake source of desired twists (Algorithm 1 at run time)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.geometry import target_frame_state
from handover_drake.systems.poses import checked_pose_vector, compose_pose, pose_vector


class TargetTwistSource(LeafSystem):
    """What every giver twist source shares: the driven hand's pose, the target pose and a
    speed scale in; the target ``X_WD = X_WT · X_TD`` (the ``target_pose`` input composed
    with the constant ``target_offset`` ``X_TD``), the hand's ``xi`` in that frame and the
    target out. A subclass declares its ``twist`` computation (``_calc_twist``) and its
    extra ports, then calls :meth:`_declare_outputs`.

    Input ports:
        hand_pose (7): X_WH of the driven hand, ``[x, y, z, qw, qx, qy, qz]``, world, m.
        target_pose (7): X_WT of the other hand (or a target site), world frame.
        speed_scale (1, optional): factor on the twist (unconnected: 1).

    Output ports:
        twist (6): desired V = [v; ω] of the hand, world frame, m/s and rad/s.
        xi (6): ξ = [p̂; e_o] of the hand in the target frame X_WD (eq. 3), m and unitless.
        target (7): the target pose X_WD in use, world frame.
    """

    def __init__(self, target_offset=None):
        super().__init__()
        self._X_TD = RigidTransform() if target_offset is None else RigidTransform(target_offset)
        offset = pose_vector(self._X_TD)
        self._p_TD, self._q_TD = offset[:3].tolist(), offset[3:].tolist()
        self._hand_pose = self.DeclareVectorInputPort("hand_pose", 7)
        self._target_pose = self.DeclareVectorInputPort("target_pose", 7)
        self._speed_scale = self.DeclareVectorInputPort("speed_scale", 1)

    def _declare_outputs(self) -> None:
        self.DeclareVectorOutputPort("twist", 6, self._calc_twist)
        self.DeclareVectorOutputPort("xi", 6, self._calc_xi)
        self.DeclareVectorOutputPort("target", 7, self._calc_target)

    @property
    def target_offset(self) -> RigidTransform:
        return self._X_TD

    def ds_target(self, context) -> np.ndarray:
        """The target pose X_WD in use now, as a 7-vector."""
        return compose_pose(checked_pose_vector(self._target_pose.Eval(context)), self._p_TD,
                            self._q_TD)

    def _hand(self, context) -> np.ndarray:
        return checked_pose_vector(self._hand_pose.Eval(context))

    def _scale(self, context) -> float:
        if self._speed_scale.HasValue(context):
            return float(self._speed_scale.Eval(context)[0])
        return 1.0

    def _calc_twist(self, context, output):
        raise NotImplementedError

    def _calc_xi(self, context, output):
        hand = self._hand(context)
        target = self.ds_target(context)
        output.SetFromVector(target_frame_state(hand[:3], hand[3:], target[:3], target[3:]))

    def _calc_target(self, context, output):
        output.SetFromVector(self.ds_target(context))


class DSVelocitySource(TargetTwistSource):
    """Desired twist of a hand from a :class:`~handover_drake.ds.PoseDS`.

    The DS target is ``X_WD = X_WT · X_TD``: the other hand's pose ``X_WT`` (the
    ``target_pose`` input) composed with the constant ``target_offset`` ``X_TD``
    (section 3: the receiver's hand frame rotated 180° about its y axis and
    shifted toward the object's free part). The twist is
    ``speed_scale · pose_ds.twist_one(p, Q, p_d, Q_d)`` (``pose_ds`` applies its own
    speed scale and the mirroring, if on).

    With ``retract_pose`` given, an extra input ``retract`` switches the target
    to that fixed world pose (no offset) while it is 1: the giver heading back
    to its initial pose after the handover.

    Input ports:
        hand_pose (7): X_WH of the driven hand, ``[x, y, z, qw, qx, qy, qz]``,
            world frame, m.
        target_pose (7): X_WT of the other hand (or a target site), world frame.
        speed_scale (1, optional): factor on the twist (unconnected: 1), e.g. the
            release logic's ``motion_scale``.
        retract (1, optional, only with ``retract_pose``): 1 = go to
            ``retract_pose`` (unconnected: 0).

    Output ports:
        twist (6): desired V = [v; ω] of the hand, world frame, m/s and rad/s.
        xi (6): the DS state ξ = [p̂; e_o] of the hand in the DS target frame
            (eq. 3, Algorithm 1 steps 1-4, before any mirroring), m and unitless.
        target (7): the DS target pose X_WD in use, world frame.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "speed_scale": "1: the DS's own speed",
        "retract": "0: approach the target",
    }

    def __init__(self, pose_ds, target_offset=None, retract_pose=None):
        super().__init__(target_offset)
        if not callable(getattr(pose_ds, "twist_one", None)):
            raise HandoverError(
                "DSVelocitySource needs a PoseDS (an object with a twist_one(p, Q, p_d, "
                f"Q_d) method); got {type(pose_ds).__name__}"
            )
        self.pose_ds = pose_ds
        self._retract_pose = None
        self._retract = None
        if retract_pose is not None:
            self._retract_pose = pose_vector(RigidTransform(retract_pose))
            self._retract = self.DeclareVectorInputPort("retract", 1)
        self._declare_outputs()

    def ds_target(self, context) -> np.ndarray:
        """The DS target pose X_WD in use now, as a 7-vector."""
        if (
            self._retract is not None
            and self._retract.HasValue(context)
            and self._retract.Eval(context)[0] >= 0.5
        ):
            return self._retract_pose
        return super().ds_target(context)

    def _calc_twist(self, context, output):
        hand = self._hand(context)
        target = self.ds_target(context)
        scale = self._scale(context)
        if scale == 0.0:
            output.SetFromVector(np.zeros(6))
            return
        # Both poses are checked already (the hand here, the target by ds_target).
        V = self.pose_ds.twist_one(hand[:3], hand[3:], target[:3], target[3:])
        output.SetFromVector(V if scale == 1.0 else scale * V)


def AddDSVelocitySource(
    builder,
    pose_ds,
    target_offset=None,
    hand_pose_port=None,
    target_pose_port=None,
    retract_pose=None,
    name: str = "ds_velocity_source",
) -> DSVelocitySource:
    """Add a :class:`DSVelocitySource`; connect the hand and target pose ports if given."""
    system = builder.AddNamedSystem(name, DSVelocitySource(pose_ds, target_offset, retract_pose))
    if hand_pose_port is not None:
        builder.Connect(hand_pose_port, system.GetInputPort("hand_pose"))
    if target_pose_port is not None:
        builder.Connect(target_pose_port, system.GetInputPort("target_pose"))
    return system
