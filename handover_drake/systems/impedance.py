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

**Damping the plant integrates** (``plant_damping``): the law's joint damping
``JᵀDJ + N̄ᵀD_n`` applied explicitly, once per plant step, limits the step on a joint of
small inertia (the wrist's last); a discrete plant integrates its joints' viscous damping
implicitly, without that limit. With ``plant_damping`` the arm's joints carry that much
more damping in the plant (:func:`add_torque_controlled_arm`) and the controller adds
``plant_damping · v`` back to its output, so that the total law is unchanged (up to the
effort limits, which clip the controller's part only).

**Multi-rate evaluation** (``update_period`` > 0), as torque-controlled arms run their
Cartesian impedance: a discrete update every ``update_period`` s linearises the law at the
measured state ``q̄`` and the reference ``q̄_d`` of that instant — the grasp frame's pose
and Jacobian ``J̄`` at ``q̄``, the reference's pose and Jacobian ``J̄_d`` at ``q̄_d``, the
null-space projector ``N̄``, the gravity forces ``τ_g(q̄)`` and their derivative ``G`` —
and stores the affine law (:meth:`CartesianImpedanceController.linearised_law`); at every
plant step the output evaluates only (:meth:`CartesianImpedanceController.linear_torques`)::

    e = e(q̄, q̄_d) + A (q − q̄) + B (q_d − q̄_d)          (the pose error to first order)
    τ = J̄ᵀ [K e + D (J̄_d v_d − J̄ v) + F_ff] + N̄ᵀ [K_n (q_d − q) − D_n v] − τ_g(q̄) − G (q − q̄)

with ``A = −[J̄_v; (η̄ I − ε̂̄) J̄_ω]``, ``B = [J̄_d,v; (η̄ I + ε̂̄) J̄_d,ω]`` for the error
quaternion ``ΔQ̄ = (η̄, ε̄)`` at the linearisation point (the world-frame rotations
``δθ = J_ω δq`` enter ``ΔQ = δQ ΔQ̄ δQ_d⁻¹``). Its error is second order in how far the
arm moved since the update. ``update_period = 0`` evaluates the exact law at every step.

**No Python at the plant's rate** (:func:`AddImpedanceActuation`): between two updates
``τ = clip(b + M z)`` with ``z = [q; v; q_d; v_d]`` and ``(M, b)`` fixed, so the
controller's ``affine_law`` output (``M`` column-major, then ``b``, with the gains of the
``holding`` input blended in) is recomputed only when the law or ``holding`` changes, and
Drake's C++ systems (``Multiplexer``, ``LinearTransformDensity``, ``Saturation``) evaluate
the product and the effort limits at every plant step. The controller's own ``actuation``
output computes the same torques in Python (and takes the feed-forward wrench, which the
C++ path does not).

Wrenches are ``[torque; force]`` (Drake's SpatialForce order), twists ``[v; ω]`` (the
paper's order), both in the world frame at the grasp frame's origin.
"""

from __future__ import annotations

import math
import re
from typing import ClassVar

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import (
    Demultiplexer,
    LinearTransformDensity,
    Multiplexer,
    Saturation,
)
from scipy.linalg.lapack import dposv

from handover_drake.errors import HandoverError
from handover_drake.geometry import quaternion_error, skew
from handover_drake.models import add_package, models_dir

_GAINS = re.compile(r"<drake:controller_gains[^>]*/>")


def torque_controlled_arm_urdf() -> str:
    """The shipped LWR4+ URDF text with its plant-internal PD gains removed (torque input)."""
    text = (models_dir() / "lwr4.urdf").read_text()
    stripped, n = _GAINS.subn("", text)
    if n == 0:
        raise HandoverError("lwr4.urdf holds no drake:controller_gains to remove")
    return stripped


def joint_dampings(name: str, values, n: int) -> np.ndarray:
    """``values`` as ``n`` non-negative joint dampings (N·m·s/rad), or a HandoverError."""
    d = np.asarray(values, float)
    if d.shape != (n,) or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise HandoverError(f"{name} must be {n} non-negative values (N·m·s/rad); got {values}")
    return d


def add_torque_controlled_arm(plant, X_WB: RigidTransform, name: str = "receiver",
                              joint_damping=None):
    """Add the LWR4+ without plant-internal PD to ``plant`` (welded at ``X_WB``), its
    revolute joints' viscous damping raised by ``joint_damping`` (n, N·m·s/rad) above the
    model's own."""
    parser = Parser(plant, name)
    add_package(parser)
    (arm,) = parser.AddModelsFromString(torque_controlled_arm_urdf(), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_WB)
    if joint_damping is not None:
        joints = [plant.get_joint(j) for j in plant.GetJointIndices(arm)
                  if plant.get_joint(j).num_velocities() == 1]
        d = joint_dampings("joint_damping", joint_damping, len(joints))
        for joint, value in zip(joints, d, strict=True):
            joint.set_default_damping(joint.default_damping() + float(value))
    return arm


def control_model(X_WB: RigidTransform, flange_to_grasp: float, finger_positions=(0.09, 0.09)):
    """``(plant, grasp_frame)``: the arm at ``X_WB`` with its gripper welded to the flange
    (fingers at ``finger_positions``, m), for kinematics and gravity compensation. The
    plant is continuous and finalised; its fingers are fixed by the context."""
    plant = MultibodyPlant(0.0)
    arm = add_torque_controlled_arm(plant, X_WB, "control")
    parser = Parser(plant, "control_gripper")
    add_package(parser)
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
        update_period (s): 0 evaluates the exact law whenever the actuation is read; > 0
            linearises it every ``update_period`` s (also at initialisation) and evaluates
            the stored affine law in between (module docstring).
        plant_damping (n, N·m·s/rad, optional): the joint damping the plant adds to the
            arm's joints (``joint_damping`` of :func:`add_torque_controlled_arm`), added
            back here (module docstring; default none).

    State (``update_period`` > 0): the affine law, one discrete vector
    (:meth:`linearised_law`), computed at initialisation and every ``update_period``.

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
        affine_law (4n² + n, only with ``update_period`` > 0): the stored law ``(M, b)``
            of ``τ = b + M [q; v; q_d; v_d]`` (``M`` column-major, then ``b``; N·m per rad
            and per rad/s, N·m), the ``holding`` gains blended in
            (:func:`AddImpedanceActuation`).
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "wrench_feedforward": "0: no feedforward wrench",
        "holding": "1: the compliant gains",
    }

    def __init__(self, control_plant, grasp_frame, stiffness, damping_ratio: float = 1.0,
                 hand_mass: float = 3.0, hand_inertia: float = 0.05,
                 nullspace_stiffness=None, nullspace_damping=None, free_stiffness=None,
                 update_period: float = 0.0, plant_damping=None):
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
        self.plant_damping = (np.zeros(n) if plant_damping is None
                              else joint_dampings("plant_damping", plant_damping, n))
        # A second context for the reference state's kinematics (see _kinematics).
        self._ctx_desired = self._ctx.Clone()
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._desired = self.DeclareVectorInputPort("state_desired", 2 * n)
        self._wrench = self.DeclareVectorInputPort("wrench_feedforward", 6)
        self._holding = self.DeclareVectorInputPort("holding", 1)
        if not (math.isfinite(update_period) and update_period >= 0):
            raise HandoverError(f"update_period must be ≥ 0 s; got {update_period}")
        self.update_period = float(update_period)
        # The packed affine law in z = [q; v; q_d; v_d] (see linearised_law): τ = b + M z
        # with the compliant gains (b_c, M_c) and with the free-motion gains (b_f, M_f), J̄ᵀ
        # (n×6, for the feed-forward wrench) and the pose error e = c + A q + B q_d.
        sizes = [n, 4 * n * n, n, 4 * n * n, 6 * n, 6, 6 * n, 6 * n]
        self._law_slices = np.cumsum([0, *sizes])
        self._law_shapes = [(n,), (n, 4 * n), (n,), (n, 4 * n), (n, 6), (6,), (6, n), (6, n)]
        if self.update_period > 0:
            self._ctx_gravity = self._ctx.Clone()  # the gravity's difference quotients
            self._law = self.DeclareDiscreteState(int(self._law_slices[-1]))
            self.DeclarePeriodicDiscreteUpdateEvent(self.update_period, 0.0, self._update_law)
            self.DeclareInitializationDiscreteUpdateEvent(self._update_law)
            self.DeclareVectorOutputPort("actuation", n, self._calc_actuation_linear)
            self.DeclareVectorOutputPort("hand_pose_error", 6, self._calc_error_linear)
            # The stored law with the gains of the ``holding`` input blended in, for
            # evaluation by C++ systems (AddImpedanceActuation): computed when the law or
            # ``holding`` changes, not at every plant step.
            self.DeclareVectorOutputPort(
                "affine_law", 4 * n * n + n, self._calc_affine_law,
                prerequisites_of_calc={self.xd_ticket(), self._holding.ticket()})
        else:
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

    @staticmethod
    def _pseudo_inverse(J) -> np.ndarray:
        """``J⁺ = Jᵀ (J Jᵀ)⁻¹`` by a Cholesky solve; the SVD pseudo-inverse where ``J Jᵀ`` is
        not positive definite (a singular arm), as in :meth:`nullspace_torque`."""
        _, x, info = dposv(J @ J.T, J.copy())
        return np.linalg.pinv(J) if info != 0 else x.T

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
        tau += self.plant_damping * x[n:]
        return np.minimum(np.maximum(tau, -self.effort_limits), self.effort_limits)

    def gravity_linearisation(self, q, step: float = 1e-6):
        """``(τ_g(q), ∂τ_g/∂q)`` of the arm (and gripper) model at arm positions ``q``:
        ``CalcGravityGeneralizedForces`` and its forward difference quotients (``step``
        rad; the error is of order ``step`` times the second derivative)."""
        p, ctx, cols = self._plant, self._ctx_gravity, self._cols
        q = np.asarray(q, float)
        p.SetPositions(ctx, self._arm, q)
        g0 = p.CalcGravityGeneralizedForces(ctx)[cols]
        G = np.empty((self._n, self._n))
        for j in range(self._n):
            qj = q.copy()
            qj[j] += step
            p.SetPositions(ctx, self._arm, qj)
            G[:, j] = (p.CalcGravityGeneralizedForces(ctx)[cols] - g0) / step
        return g0, G

    def linearised_law(self, state, desired) -> np.ndarray:
        """The affine law linearised at the measured ``state`` ``[q̄; v̄]`` and the reference
        ``desired`` ``[q̄_d; v̄_d]`` (module docstring), packed in one vector.

        With ``z = [q; v; q_d; v_d]`` the torque is ``τ = b + M z`` for given gains,
        ``M = J̄ᵀ (K [A 0 B 0] + D [0 −J̄ 0 J̄_d]) + N̄ᵀ [−K_n −D_n K_n 0] − [G 0 0 0]`` and
        ``b = J̄ᵀ K c − g`` (``c = e(q̄, q̄_d) − A q̄ − B q̄_d``, ``g = τ_g(q̄) − G q̄``);
        ``τ`` is linear in the gains, so the blend between the compliant and the
        free-motion gains is the blend of their two torques.
        """
        n = self._n
        x = np.asarray(state, float)
        x_d = np.asarray(desired, float)
        q, q_d = x[:n], x_d[:n]
        X_d, J_d, _ = self._kinematics(self._ctx_desired, x_d)
        X, J, _ = self._kinematics(self._ctx, x)
        dQ = quaternion_error(self._quaternion(X), self._quaternion(X_d))
        eta, E = dQ[0], skew(dQ[1:])
        e0 = np.concatenate([X_d.translation() - X.translation(), -2.0 * dQ[1:]])
        A = -np.vstack([J[:3], (eta * np.eye(3) - E) @ J[3:]])
        B = np.vstack([J_d[:3], (eta * np.eye(3) + E) @ J_d[3:]])
        c = e0 - A @ q - B @ q_d
        g0, G = self.gravity_linearisation(q)
        g = g0 - G @ q
        JT = J.T
        if self._has_nullspace:
            Nt = np.eye(n) - self._pseudo_inverse(J) @ J
            N_K, N_D = Nt * self.Kn, Nt * self.Dn  # N̄ᵀ diag(K_n), N̄ᵀ diag(D_n)
        else:
            N_K = N_D = np.zeros((n, n))
        parts = []
        for K, D in ((self.K, self.D), (self.K_free, self.D_free)):
            M = np.empty((n, 4 * n))
            M[:, :n] = JT @ (K[:, None] * A) - N_K - G
            M[:, n:2 * n] = -JT @ (D[:, None] * J) - N_D + np.diag(self.plant_damping)
            M[:, 2 * n:3 * n] = JT @ (K[:, None] * B) + N_K
            M[:, 3 * n:] = JT @ (D[:, None] * J_d)
            parts += [JT @ (K * c) - g, M]
        return np.concatenate([p.ravel() for p in (*parts, J.T, c, A, B)])

    def _unpack(self, law):
        s = self._law_slices
        return [law[s[i]:s[i + 1]].reshape(shape) for i, shape in enumerate(self._law_shapes)]

    def linear_torques(self, law, state, desired, wrench=None, free: float = 0.0) -> np.ndarray:
        """The joint torques of the stored affine ``law`` (:meth:`linearised_law`) at
        measured ``state`` and reference ``desired``; ``free`` as in :meth:`torques`."""
        n, s = self._n, self._law_slices
        M, b = self.blended_law(law, free)
        tau = b + M @ np.concatenate([state, desired])
        if wrench is not None:
            JT = law[s[4]:s[5]].reshape(n, 6)
            tau += JT @ np.concatenate([wrench[3:], wrench[:3]])
        return np.minimum(np.maximum(tau, -self.effort_limits), self.effort_limits)

    def linear_pose_error(self, law, q, q_d) -> np.ndarray:
        """``e = c + A q + B q_d``: the hand's pose error ``[p_d − p; −e_o]`` (as
        :meth:`pose_error`) to first order about the ``law``'s point, at arm positions
        ``q`` and reference positions ``q_d``."""
        *_, c, A, B = self._unpack(law)
        return c + A @ q + B @ q_d

    def blended_law(self, law, free: float = 0.0):
        """``(M, b)``: the stored affine ``law``'s torque ``τ = b + M z`` (before the effort
        limits, no feed-forward wrench) with the gains blended by ``free`` in [0, 1] from
        the compliant (0) to the free-motion ones (1), as in :meth:`torques`."""
        b_c, M_c, b_f, M_f = self._unpack(law)[:4]
        u = min(max(float(free), 0.0), 1.0)
        if u <= 0.0:
            return M_c, b_c
        if u >= 1.0:
            return M_f, b_f
        return M_c + u * (M_f - M_c), b_c + u * (b_f - b_c)

    def _free_motion(self, context) -> float:
        """The free-motion gains' share, ``1 - holding`` (``holding`` unconnected: 1)."""
        holding = self._holding.Eval(context)[0] if self._holding.HasValue(context) else 1.0
        return 1.0 - holding

    def _calc_affine_law(self, context, output):
        M, b = self.blended_law(context.get_discrete_state_vector().value(),
                                self._free_motion(context))
        output.SetFromVector(np.concatenate([M.ravel(order="F"), b]))

    def _update_law(self, context, discrete_state):
        discrete_state.set_value(self.linearised_law(self._state.Eval(context),
                                                     self._desired.Eval(context)))

    def _calc_actuation_linear(self, context, output):
        w = self._wrench.Eval(context) if self._wrench.HasValue(context) else None
        output.SetFromVector(self.linear_torques(
            context.get_discrete_state_vector().value(), self._state.Eval(context),
            self._desired.Eval(context), w, self._free_motion(context)))

    def _calc_error_linear(self, context, output):
        n = self._n
        output.SetFromVector(self.linear_pose_error(
            context.get_discrete_state_vector().value(), self._state.Eval(context)[:n],
            self._desired.Eval(context)[:n]))

    def _calc_actuation(self, context, output):
        w = self._wrench.Eval(context) if self._wrench.HasValue(context) else None
        free = self._free_motion(context)
        output.SetFromVector(self.torques(self._state.Eval(context), self._desired.Eval(context),
                                          w, free))

    def _calc_error(self, context, output):
        X_d, _, _ = self._kinematics(self._ctx_desired, self._desired.Eval(context))
        X, _, _ = self._kinematics(self._ctx, self._state.Eval(context))
        output.SetFromVector(self.pose_error(X, X_d))


def AddImpedanceActuation(builder, controller: CartesianImpedanceController, name: str):
    """The multi-rate ``controller``'s torques at every plant step by Drake's C++ systems.

    Between two linearisations the torque is ``clip(b + M [q; v; q_d; v_d])`` with ``(M,
    b)`` fixed (the ``affine_law`` output, recomputed only when the law or ``holding``
    changes): a ``Multiplexer`` stacks the measured and reference states, a
    ``LinearTransformDensity`` (``w_out = A w_in + b`` with ``A`` an input) applies the
    law and a ``Saturation`` clips to the effort limits, so the plant's actuation input is
    evaluated without a Python call. The same numbers as the controller's ``actuation``
    output (to rounding) for a feed-forward wrench left unconnected (the C++ path takes
    none). Returns ``(states, torques)``: the multiplexer, whose inputs 0 and 1 the caller
    connects to the sources of the controller's ``state`` and ``state_desired``, and the
    saturation, whose output is the actuation.
    """
    if controller.update_period <= 0:
        raise HandoverError(f"{name}: the C++ evaluation needs a multi-rate law "
                            "(update_period > 0); the exact law is the controller's own "
                            "actuation output")
    n = controller.effort_limits.size  # the arm's joints
    states = builder.AddNamedSystem(f"{name}_states", Multiplexer([2 * n, 2 * n]))
    law = builder.AddNamedSystem(f"{name}_law_split", Demultiplexer([4 * n * n, n]))
    affine = builder.AddNamedSystem(f"{name}_affine", LinearTransformDensity(
        RandomDistribution.kGaussian, 4 * n, n))  # the distribution is unused here
    limits = builder.AddNamedSystem(f"{name}_limits", Saturation(
        -controller.effort_limits, controller.effort_limits))
    builder.Connect(controller.GetOutputPort("affine_law"), law.get_input_port())
    builder.Connect(law.get_output_port(0), affine.get_input_port_A())
    builder.Connect(law.get_output_port(1), affine.get_input_port_b())
    builder.Connect(states.get_output_port(), affine.get_input_port_w_in())
    builder.Connect(affine.get_output_port_w_out(), limits.get_input_port())
    return states, limits
