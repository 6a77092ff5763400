"""The load along gravity carried by the giver's wrist (section 5's haptic cue).

The wrist "sensor" is the plant's reaction force at the weld joint between the
arm's last link and the gripper: the force the arm applies to the gripper,
rotated to the world frame and projected on the upward vertical (against
gravity). Subtracting the gripper's own weight leaves the load of whatever the
gripper holds: ``m·g`` of the object when holding it still, ``0`` once a
receiver carries it, negative when the receiver pulls it upward.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.systems.velocity_filter import lag_coefficient

_FILTERED, _RAW, _VALID = 0, 1, 2


class WristLoadEstimator(LeafSystem):
    """Load carried by a wrist along gravity, from a weld joint's reaction force.

    ``load = s · (R_WJc f_Jc) · u - m_gripper |g|``, with ``f_Jc`` the translational
    part of the reaction force on the joint's child body at the child frame Jc
    (expressed in Jc), ``u = -g/|g|`` the upward unit vector, and ``s = +1`` if
    the gripper is the joint's child body (``-1`` if it is the parent). The result
    is low-pass filtered with a first-order lag of time constant τ.

    Sampled-port pitfall: a discrete plant's reaction-force port reads exactly
    zero before the plant has taken its first step. Such an all-zero sample is
    not a measurement: it is skipped, ``load_valid`` stays 0 and ``load`` stays
    0 until the first real sample, which initialises the filter (no ramp from
    zero, so there is never a spurious ``-m_gripper g`` reading).

    Input ports:
        reaction_forces: the plant's ``get_reaction_forces_output_port()``
            (list of F_CJc_Jc indexed by JointIndex, N and N·m).
        body_poses: the plant's ``get_body_poses_output_port()`` (list of X_WB).

    Output ports:
        load (1): filtered load along gravity, N; positive when the wrist
            supports weight.
        load_raw (1): the unfiltered load of the last sample, N.
        load_valid (1): 1 once a real sample has been read, else 0.
    """

    def __init__(
        self,
        plant,
        weld_joint,
        gripper_mass: float,
        time_constant: float = 0.01,
        time_step: float | None = None,
        gripper_body=None,
    ):
        super().__init__()
        if not (gripper_mass >= 0.0 and math.isfinite(gripper_mass)):
            raise HandoverError(
                f"gripper_mass must be a non-negative mass in kg; got {gripper_mass}"
            )
        if time_step is None:
            time_step = plant.time_step() if plant.time_step() > 0.0 else 1e-3
        self._alpha = lag_coefficient(time_step, time_constant)
        g = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
        g_norm = float(np.linalg.norm(g))
        if g_norm == 0.0:
            raise HandoverError(
                "the plant has no gravity, so there is no load along gravity; "
                "set a non-zero gravity field"
            )
        self._up = -g / g_norm
        self._gripper_weight = float(gripper_mass) * g_norm
        self._joint_index = int(weld_joint.index())
        self._child_index = int(weld_joint.child_body().index())
        self._R_CJc = weld_joint.frame_on_child().GetFixedPoseInBodyFrame().rotation().matrix()
        if gripper_body is None or gripper_body.index() == weld_joint.child_body().index():
            self._sign = 1.0
        elif gripper_body.index() == weld_joint.parent_body().index():
            self._sign = -1.0
        else:
            raise HandoverError(
                f"gripper body {gripper_body.name()!r} is neither side of joint "
                f"{weld_joint.name()!r}; pass the body welded to the arm by that joint"
            )
        self.time_step = float(time_step)
        self.time_constant = float(time_constant)
        self._reaction_forces = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()])
        )
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._state = self.DeclareDiscreteState(BasicVector(np.zeros(3)))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "load", 1, self._output(_FILTERED), prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "load_raw", 1, self._output(_RAW), prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "load_valid", 1, self._output(_VALID), prerequisites_of_calc={self.xd_ticket()}
        )

    def measure(self, context) -> float | None:
        """The unfiltered load of the inputs now, N, or ``None`` for an all-zero sample."""
        F = self._reaction_forces.Eval(context)[self._joint_index]
        f_Jc = F.translational()
        if not np.any(f_Jc) and not np.any(F.rotational()):
            return None
        R_WC = self._body_poses.Eval(context)[self._child_index].rotation().matrix()
        f_W = R_WC @ (self._R_CJc @ f_Jc)
        return self._sign * float(f_W @ self._up) - self._gripper_weight

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().value().copy()
        raw = self.measure(context)
        if raw is not None:
            if x[_VALID] < 0.5:
                x[_FILTERED] = raw
                x[_VALID] = 1.0
            else:
                x[_FILTERED] += self._alpha * (raw - x[_FILTERED])
            x[_RAW] = raw
        discrete_state.get_mutable_vector().SetFromVector(x)

    def _output(self, i):
        def calc(context, output):
            output.SetAtIndex(0, context.get_discrete_state_vector().GetAtIndex(i))

        return calc


def AddWristLoadEstimator(
    builder,
    plant,
    weld_joint,
    gripper_mass: float,
    time_constant: float = 0.01,
    time_step: float | None = None,
    gripper_body=None,
    name: str | None = None,
) -> WristLoadEstimator:
    """Add a :class:`WristLoadEstimator` and connect the plant's reaction forces and poses."""
    system = builder.AddSystem(
        WristLoadEstimator(plant, weld_joint, gripper_mass, time_constant, time_step, gripper_body)
    )
    system.set_name(name or f"{weld_joint.name()}_load")
    builder.Connect(plant.get_reaction_forces_output_port(), system.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), system.GetInputPort("body_poses"))
    return system
