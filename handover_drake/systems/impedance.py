"""A compliant arm: Cartesian impedance on the hand, gravity compensated by the controller.

The receiver takes the load the way a person does: its hand yields to the object instead
of holding a position stiffly, and it pulls with a force that grows over time. The
controller computes joint torques for the plant's actuation input::

    τ = Jᵀ(q) [K (x_d − x) + D (ẋ_d − ẋ) + F_ff]  +  Nᵀ(q) [K_n (q_d − q) − D_n v]  −  τ_g(q)

with x the grasp frame's pose (position; orientation error e_o of eq. 31, world frame),
ẋ = J v its twist, x_d, ẋ_d the pose and twist of the *reference* joint state
``[q_d; v_d]`` (e.g. a differential IK's output) through the same kinematics, F_ff a
feed-forward wrench (the pull), N = I − J⁺J the null-space projector (a joint-space
spring toward q_d that does not disturb the hand), τ_g(q) the generalized gravity forces
of a model of the arm *and its gripper* (``CalcGravityGeneralizedForces``), and torques
clipped to the effort limits.

What the plant needs: the arm's gravity **on** (the controller compensates it) and the
arm's actuators **without** ``drake:controller_gains`` — with gains in the model and the
desired-state input unconnected, a discrete SAP plant ignores the actuation input (the
arm falls). :func:`torque_controlled_arm_urdf` gives the shipped LWR4+ model without them.

Wrenches are ``[torque; force]`` (Drake's SpatialForce order), twists ``[v; ω]`` (the
paper's order), both in the world frame at the grasp frame's origin.
"""

from __future__ import annotations

import math
import re

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem
from scipy.linalg.lapack import dposv

from handover_drake.errors import HandoverError
from handover_drake.geometry import quaternion_error
from handover_drake.models import models_dir

_GAINS = re.compile(r"<drake:controller_gains[^>]*/>")


def torque_controlled_arm_urdf() -> str:
    """The shipped LWR4+ URDF text with its plant-internal PD gains removed (torque input)."""
    text = (models_dir() / "lwr4.urdf").read_text()
    stripped, n = _GAINS.subn("", text)
    if n == 0:
        raise HandoverError("lwr4.urdf holds no drake:controller_gains to remove")
    return stripped


def add_torque_controlled_arm(plant, X_WB: RigidTransform, name: str = "receiver"):
    """Add the LWR4+ without plant-internal PD to ``plant`` (welded at ``X_WB``)."""
    parser = Parser(plant, name)
    pm = parser.package_map()
    if not pm.Contains("handover_drake_models"):
        pm.AddPackageXml(str(models_dir() / "package.xml"))
    (arm,) = parser.AddModelsFromString(torque_controlled_arm_urdf(), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_WB)
    return arm


def control_model(X_WB: RigidTransform, flange_to_grasp: float, finger_positions=(0.09, 0.09)):
    """``(plant, grasp_frame)``: the arm at ``X_WB`` with its gripper welded to the flange
    (fingers at ``finger_positions``, m), for kinematics and gravity compensation. The
    plant is continuous and finalised; its fingers are fixed by the context."""
    plant = MultibodyPlant(0.0)
    arm = add_torque_controlled_arm(plant, X_WB, "control")
    parser = Parser(plant, "control_gripper")
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    (gripper,) = parser.AddModels(str(models_dir() / "parallel_gripper.urdf"))
    plant.WeldFrames(plant.GetFrameByName("tool0", arm), plant.GetFrameByName("palm", gripper))
    grasp = plant.AddFrame(FixedOffsetFrame(
        "hand_grasp", plant.GetFrameByName("tool0", arm), RigidTransform([0, 0, flange_to_grasp])
    ))
    plant.Finalize()
    plant.finger_positions = np.asarray(finger_positions, float)  # for the context
    plant.arm_instance, plant.gripper_instance = arm, gripper
    return plant, grasp


class CartesianImpedanceController(LeafSystem):
    """Joint torques of a Cartesian impedance on the grasp frame (see the module docstring).

    Parameters:
        control_plant, grasp_frame: :func:`control_model` (arm + gripper, gravity on).
        stiffness (6): K on ``[position (3, N/m); orientation (3, N·m/rad)]``.
        damping_ratio: D = 2 ζ √(K m) per axis with the effective ``hand_mass`` (kg) and
            ``hand_inertia`` (kg·m²).
        nullspace_stiffness (n, N·m/rad), nullspace_damping (n, N·m·s/rad).
        free_stiffness (6, optional): K while ``holding`` is 0 (default: ``stiffness``).

    Input ports:
        state (2n): the arm's measured ``[q; v]`` (rad, rad/s).
        state_desired (2n): the reference ``[q_d; v_d]``.
        wrench_feedforward (6, optional): F_ff ``[torque; force]``, world, at the grasp
            frame, N·m and N (unconnected: 0).
        holding (1, optional): 1 once the hand holds the object: the compliant
            ``stiffness``; 0 while it moves freely (the approach): ``free_stiffness`` (a
            stiffer hand tracks its reference closely, as a person's reaching arm does)
            (unconnected: 1).

    Output ports:
        actuation (n): joint torques for the plant's actuation input, N·m.
        hand_pose_error (6): ``[x_d − x; e_o]`` of the hand, m and unitless.
    """

    def __init__(self, control_plant, grasp_frame, stiffness, damping_ratio: float = 1.0,
                 hand_mass: float = 3.0, hand_inertia: float = 0.05,
                 nullspace_stiffness=None, nullspace_damping=None, free_stiffness=None):
        super().__init__()
        self._plant = control_plant
        self._arm = control_plant.arm_instance
        self._ctx = control_plant.CreateDefaultContext()
        control_plant.SetPositions(self._ctx, control_plant.gripper_instance,
                                   control_plant.finger_positions)
        self._frame = grasp_frame
        n = control_plant.num_positions(self._arm)
        self._n = n
        K = np.asarray(stiffness, float)
        if K.shape != (6,) or not np.all(np.isfinite(K)) or np.any(K < 0):
            raise HandoverError(f"stiffness must be 6 non-negative gains; got {stiffness}")
        if not (math.isfinite(damping_ratio) and damping_ratio >= 0):
            raise HandoverError(f"damping_ratio must be ≥ 0; got {damping_ratio}")
        m = np.array([hand_mass] * 3 + [hand_inertia] * 3, float)
        self.K = K
        self.D = 2.0 * damping_ratio * np.sqrt(K * m)
        Kf = K if free_stiffness is None else np.asarray(free_stiffness, float)
        if Kf.shape != (6,) or not np.all(np.isfinite(Kf)) or np.any(Kf < 0):
            raise HandoverError(f"free_stiffness must be 6 non-negative gains; got {Kf}")
        self.K_free = Kf
        self.D_free = 2.0 * damping_ratio * np.sqrt(Kf * m)
        self.Kn = np.zeros(n) if nullspace_stiffness is None else np.asarray(
            nullspace_stiffness, float)
        self.Dn = np.zeros(n) if nullspace_damping is None else np.asarray(
            nullspace_damping, float)
        joints = [control_plant.get_joint(j) for j in control_plant.GetJointIndices(self._arm)
                  if control_plant.get_joint(j).num_velocities() == 1]
        self.effort_limits = np.array([
            control_plant.get_joint_actuator(a).effort_limit()
            for a in control_plant.GetJointActuatorIndices(self._arm)
        ]) if control_plant.num_actuators() else np.full(n, np.inf)
        self._velocity_start = joints[0].velocity_start() if joints else 0
        self._cols = slice(self._velocity_start, self._velocity_start + n)
        # [v; ω] rows (Drake's are [ω; v]) and the arm's columns of the Jacobian.
        self._rows_v_w = np.ix_([3, 4, 5, 0, 1, 2], np.arange(self._cols.start, self._cols.stop))
        self._origin, self._world = np.zeros(3), control_plant.world_frame()
        self._has_nullspace = bool(np.any(self.Kn) or np.any(self.Dn))
        # A second context for the reference state's kinematics (see _kinematics).
        self._ctx_desired = self._ctx.Clone()
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._desired = self.DeclareVectorInputPort("state_desired", 2 * n)
        self._wrench = self.DeclareVectorInputPort("wrench_feedforward", 6)
        self._holding = self.DeclareVectorInputPort("holding", 1)
        self.DeclareVectorOutputPort("actuation", n, self._calc_actuation)
        self.DeclareVectorOutputPort("hand_pose_error", 6, self._calc_error)

    def _kinematics(self, context, x):
        """(X_WG, J (6×n, rows [v; ω]), twist [v; ω]) of the grasp frame at the arm state
        ``x = [q; v]``, evaluated in ``context`` (one per kind of state, so that a state
        that did not change since the last call reuses the plant's cached kinematics)."""
        p = self._plant
        p.SetPositionsAndVelocities(context, self._arm, x)
        X = self._frame.CalcPoseInWorld(context)
        Jw = p.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, self._frame,
                                           self._origin, self._world, self._world)
        J = Jw[self._rows_v_w]
        return X, J, J @ x[self._n:]

    @staticmethod
    def _quaternion(X) -> np.ndarray:
        return X.rotation().ToQuaternion().wxyz()

    def pose_error(self, X, X_d) -> np.ndarray:
        """``[p_d − p; −e_o]``: the restoring direction of the hand toward X_d (world)."""
        # ΔQ = Q ⊗ Q_d⁻¹ (eq. 27, Δη ≥ 0): the world-frame rotation from R_d to R, its
        # vector part ≈ ½ θ·axis; the restoring rotation is its opposite.
        e = quaternion_error(self._quaternion(X), self._quaternion(X_d))
        return np.concatenate([X_d.translation() - X.translation(), -2.0 * e[1:]])

    def nullspace_torque(self, J, y) -> np.ndarray:
        """``Nᵀ y`` with ``N = I − J⁺J``: ``y − J⁺J y`` (``J⁺J`` is symmetric).

        With ``J`` of full row rank ``J⁺J y = Jᵀ (J Jᵀ)⁻¹ J y`` (one 6×6 Cholesky solve,
        LAPACK ``dposv``); where ``J Jᵀ`` is not positive definite (a singular arm) the
        pseudo-inverse (SVD) is used.
        """
        _, x, info = dposv(J @ J.T, J @ y)
        if info != 0:
            return y - np.linalg.pinv(J) @ (J @ y)
        return y - J.T @ x

    def torques(self, state, desired, wrench=None, free: float = 0.0) -> np.ndarray:
        """The joint torques for measured ``state`` and reference ``desired`` (2n each);
        ``free`` in [0, 1] blends from the compliant gains (0) to the free-motion ones (1)."""
        n = self._n
        x = np.asarray(state, float)
        x_d = np.asarray(desired, float)
        X_d, _J_d, V_d = self._kinematics(self._ctx_desired, x_d)
        X, J, V = self._kinematics(self._ctx, x)
        u = min(max(float(free), 0.0), 1.0)
        K = self.K + u * (self.K_free - self.K)
        D = self.D + u * (self.D_free - self.D)
        F = K * self.pose_error(X, X_d) + D * (V_d - V)  # [f; τ]
        if wrench is not None:
            F = F + np.concatenate([wrench[3:], wrench[:3]])
        tau = J.T @ F
        if self._has_nullspace:
            tau += self.nullspace_torque(J, self.Kn * (x_d[:n] - x[:n]) - self.Dn * x[n:])
        tau -= self._plant.CalcGravityGeneralizedForces(self._ctx)[self._cols]
        return np.minimum(np.maximum(tau, -self.effort_limits), self.effort_limits)

    def _calc_actuation(self, context, output):
        w = self._wrench.Eval(context) if self._wrench.HasValue(context) else None
        holding = self._holding.Eval(context)[0] if self._holding.HasValue(context) else 1.0
        free = 1.0 - holding
        output.SetFromVector(self.torques(self._state.Eval(context), self._desired.Eval(context),
                                          w, free))

    def _calc_error(self, context, output):
        X_d, _, _ = self._kinematics(self._ctx_desired, self._desired.Eval(context))
        X, _, _ = self._kinematics(self._ctx, self._state.Eval(context))
        output.SetFromVector(self.pose_error(X, X_d))
