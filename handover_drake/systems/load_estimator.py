"""The load along gravity carried by a wrist (section 5's haptic cue).

Two systems, on either side of the station's ``ARM.wrist_wrench`` port:

* :class:`WristWrenchSensor` (inside the simulated station) is the wrist's
  force/torque sensor: the plant's reaction force at the weld joint between the arm's
  last link and the gripper, i.e. the wrench the arm applies to the gripper, expressed
  in the world frame. A real robot gives the same from an F/T sensor or its joint
  torques.
* :class:`WristLoadEstimator` (in the giver's controller) projects that force on the
  upward vertical (against gravity) and subtracts the gripper's own weight, leaving the
  load of whatever the gripper holds: ``m·g`` of the object when holding it still, ``0``
  once a receiver carries it, negative when the receiver pulls it upward.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.systems.velocity_filter import lag_coefficient

_FILTERED, _RAW, _VALID = 0, 1, 2


class WristWrenchSensor(LeafSystem):
    """The wrench on the gripper at a wrist weld, world frame, from the plant's reaction forces.

    ``wrist_wrench = s · [R_WJc τ_Jc; R_WJc f_Jc]`` with ``F_Jc = [τ_Jc; f_Jc]`` the reaction
    force on the joint's child body at the child frame Jc (expressed in Jc) and ``s = +1``
    if the gripper is the joint's child body (``-1`` if it is the parent). Before the
    discrete plant's first step sampled reaction forces (Drake's default) read exactly
    zero; so then does this port (an all-zero wrench is no measurement).

    Input ports:
        reaction_forces: the plant's ``get_reaction_forces_output_port()``.
        body_poses: the plant's ``get_body_poses_output_port()``; or, with
            ``child_pose_input``, child_pose (7): the joint's child body's pose in the world
            ``[x, y, z, qw, qx, qy, qz]`` (e.g. a :class:`PlantPoses` output).

    Output ports:
        wrist_wrench (6): ``[torque; force]`` on the gripper at the wrist (Jc's origin),
            world frame, N·m and N.
    """

    def __init__(self, plant, weld_joint, gripper_body=None, child_pose_input: bool = False):
        super().__init__()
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
        self._reaction_forces = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()])
        )
        self._child_pose_input = bool(child_pose_input)
        if self._child_pose_input:
            self._body_poses = self.DeclareVectorInputPort("child_pose", 7)
        else:
            self._body_poses = self.DeclareAbstractInputPort(
                "body_poses", AbstractValue.Make([RigidTransform()])
            )
        self.DeclareVectorOutputPort("wrist_wrench", 6, self._calc)

    def _calc(self, context, output):
        F = self._reaction_forces.Eval(context)[self._joint_index]
        f_Jc, tau_Jc = F.translational(), F.rotational()
        if not np.any(f_Jc) and not np.any(tau_Jc):
            output.SetFromVector(np.zeros(6))
            return
        if self._child_pose_input:
            R_WC = RotationMatrix(Quaternion(self._body_poses.Eval(context)[3:])).matrix()
        else:
            R_WC = self._body_poses.Eval(context)[self._child_index].rotation().matrix()
        f_W = self._sign * (R_WC @ (self._R_CJc @ f_Jc))
        tau_W = self._sign * (R_WC @ (self._R_CJc @ tau_Jc))
        output.SetFromVector(np.concatenate([tau_W, f_W]))


def AddWristWrenchSensor(builder, plant, weld_joint, gripper_body=None, name=None,
                         child_pose=None):
    """Add a :class:`WristWrenchSensor` wired to the plant's reaction forces and body poses
    (or, given ``child_pose``, an output port with the weld's child body pose, to it)."""
    system = builder.AddNamedSystem(name or f"{weld_joint.name()}_wrench", WristWrenchSensor(
        plant, weld_joint, gripper_body, child_pose_input=child_pose is not None))
    builder.Connect(plant.get_reaction_forces_output_port(), system.GetInputPort("reaction_forces"))
    if child_pose is None:
        builder.Connect(plant.get_body_poses_output_port(), system.GetInputPort("body_poses"))
    else:
        builder.Connect(child_pose, system.GetInputPort("child_pose"))
    return system


class WristLoadEstimator(LeafSystem):
    """Load carried by a wrist along gravity, from the wrist's measured wrench.

    ``load = f_W · u - m_gripper |g|``, with ``f_W`` the force part of ``wrist_wrench``
    (on the gripper, world frame), ``u = -g/|g|`` the upward unit vector. The result is
    low-pass filtered with a first-order lag of time constant τ, sampled every
    ``time_step``.

    Sampled-port pitfall: a discrete plant's reaction forces read exactly zero before the
    plant has taken its first step (with sampled output ports, Drake's default and the
    scenarios'). Such an all-zero sample is not a measurement: it is
    skipped, ``load_valid`` stays 0 and ``load`` stays 0 until the first real sample,
    which initialises the filter (no ramp from zero, so there is never a spurious
    ``-m_gripper g`` reading).

    Parameters (all required): ``gripper_mass`` (kg), ``gravity`` (3, world, m/s²),
    ``time_constant`` (s), ``time_step`` (s).

    Input ports:
        wrist_wrench (6): ``[torque; force]`` on the gripper at the wrist, world, N·m, N
            (the station's ``ARM.wrist_wrench``).

    Output ports:
        load (1): filtered load along gravity, N; positive when the wrist
            supports weight.
        load_raw (1): the unfiltered load of the last sample, N.
        load_valid (1): 1 once a real sample has been read, else 0.
        state (3): ``[load, load_raw, load_valid]`` (a copy of the discrete state, no
            Python in between), for logging.
    """

    #: Where the ``state`` output holds the filtered load.
    LOAD_INDEX = _FILTERED

    def __init__(self, *, gripper_mass: float, gravity, time_constant: float,
                 time_step: float):
        super().__init__()
        if not (gripper_mass >= 0.0 and math.isfinite(gripper_mass)):
            raise HandoverError(
                f"gripper_mass must be a non-negative mass in kg; got {gripper_mass}"
            )
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise HandoverError(f"time_step must be a positive number of s; got {time_step}")
        self._alpha = lag_coefficient(time_step, time_constant)
        g = np.asarray(gravity, dtype=float).ravel()
        g_norm = float(np.linalg.norm(g)) if g.shape == (3,) else 0.0
        if not (math.isfinite(g_norm) and g_norm > 0.0):
            raise HandoverError(
                f"gravity must be a non-zero 3-vector (m/s²); got {np.asarray(gravity).tolist()}:"
                " without gravity there is no load along gravity"
            )
        self._up = -g / g_norm
        self._gripper_weight = float(gripper_mass) * g_norm
        self.time_step = float(time_step)
        self.time_constant = float(time_constant)
        self._wrench = self.DeclareVectorInputPort("wrist_wrench", 6)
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
        self.DeclareStateOutputPort("state", self._state)

    def load_of(self, wrench) -> float | None:
        """The unfiltered load of a wrist wrench (6), N, or ``None`` for an all-zero one."""
        w = np.asarray(wrench, dtype=float)
        if not np.any(w):
            return None
        return float(w[3:] @ self._up) - self._gripper_weight

    def measure(self, context) -> float | None:
        """The unfiltered load of the input now, N, or ``None`` for an all-zero sample."""
        return self.load_of(self._wrench.Eval(context))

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
    builder, wrist_wrench_port=None, *, gripper_mass: float, gravity, time_constant: float,
    time_step: float, name: str = "wrist_load",
) -> WristLoadEstimator:
    """Add a :class:`WristLoadEstimator`; connect ``wrist_wrench_port`` to it if given."""
    system = builder.AddNamedSystem(name, WristLoadEstimator(
        gripper_mass=gripper_mass, gravity=gravity, time_constant=time_constant,
        time_step=time_step))
    if wrist_wrench_port is not None:
        builder.Connect(wrist_wrench_port, system.GetInputPort("wrist_wrench"))
    return system
