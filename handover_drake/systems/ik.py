"""Differential inverse kinematics: a commanded hand twist -> integrated joint references.

Section 7: the DS twist (filtered) is mapped by first-order inverse kinematics to joint
velocities, which are integrated and handed to the arm's joint controllers as references.
Each step solves Drake's ``DoDifferentialInverseKinematics`` QP on a plant of the arm
alone (the control plant):

    min  -100 α + |P (v - N⁺ K (q_nominal - q))|²
    s.t. J v = α V,  0 ≤ α ≤ 1,  q_min ≤ q + v Δt ≤ q_max,  |v| ≤ v_max,

so the hand moves along the commanded twist (scaled down when a limit binds), the joint
position and velocity limits are never exceeded, and the null space is pulled gently
toward the initial configuration. Commanded twists are first scaled down (direction kept)
to optional hand speed limits, as for a robot working next to people.

The retreat after a handover is the robot's own motion, not a DS's, and keeps well inside
the joint limits, as a robot's software limits do: its references stay
``retract_limit_margin`` from the limits (:func:`retreat_velocity_bounds`, a velocity
damper that slows a joint to rest at that margin), so that a compliant arm's tracking
error cannot carry its real joints onto the hard limit.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import AffineSystem, Demultiplexer

from handover_drake.errors import HandoverError
from handover_drake.systems.command_limits import braking_velocity_bound
from handover_drake.systems.conversions import twist_to_spatial_velocity

STATUS_CODES = {
    DifferentialInverseKinematicsStatus.kSolutionFound: 0,
    DifferentialInverseKinematicsStatus.kNoSolutionFound: 1,
    DifferentialInverseKinematicsStatus.kStuck: 2,
}


#: How far inside the QP's limits the retreat keeps its joint references, rad, as a robot's
#: software limits keep a few degrees from its hard stops: a compliant arm's real joints
#: lag its references and overshoot where a reference stops, so a reference stopped at the
#: QP's own margin can carry the real joint onto its limit (docs: the README's haptic-phase
#: results give the margins kept).
RETRACT_LIMIT_MARGIN = math.radians(5.0)
#: The velocity damper's time constant, s: a joint at a distance d from its retreat limit
#: moves toward it at most d / this, so its reference slows over a few tenths of a second
#: (several times the compliant arm's tracking lag) and comes to rest there.
LIMIT_DAMPING_TIME = 0.4
#: The withdraw turns into the joint-space return once a joint limit has slowed the hand
#: to below this fraction of the withdraw speed, but not before the hand has withdrawn
#: ``WITHDRAW_CLEARANCE`` (m) along its start −z: open fingers then clear the objects (4.4 cm
#: radius, 0.5 cm finger pads) before the return can move them sideways.
WITHDRAW_STALL_FRACTION = 0.25
WITHDRAW_CLEARANCE = 0.06


def retreat_velocity_bounds(q, q_lower, q_upper, q0, v_max, margin: float = RETRACT_LIMIT_MARGIN,
                            damping_time: float = LIMIT_DAMPING_TIME):
    """``(v_lo, v_hi)`` (rad/s): the joint velocities a retreat allows at the reference ``q``.

    ``[q_lower, q_upper]`` are the limits the QP keeps (the joint limits tightened by its
    position margin). A joint outside the band ``margin`` inside them is kept out of it,
    the band's edge widened where needed to hold ``q0`` (the retreat's goal): at a distance
    ``d`` from that edge it moves toward it at most ``d / damping_time`` (a velocity damper:
    it comes to rest there instead of stopping against it). A joint already inside the band
    (where the approach left it) keeps only the QP's own limits, as on the approach. No
    joint moves faster than ``v_max``.
    """
    q, q0 = np.asarray(q, float), np.asarray(q0, float)
    q_lower, q_upper = np.asarray(q_lower, float), np.asarray(q_upper, float)
    lo, hi = np.minimum(q_lower + margin, q0), np.maximum(q_upper - margin, q0)
    v_max = np.asarray(v_max, float)
    v_lo = np.where(q >= lo, np.clip((lo - q) / damping_time, -v_max, 0.0), -v_max)
    v_hi = np.where(q <= hi, np.clip((hi - q) / damping_time, 0.0, v_max), v_max)
    return v_lo, v_hi


def differential_ik_parameters(
    plant,
    time_step: float,
    q_nominal,
    position_margin: float = 0.02,
    velocity_fraction: float = 0.9,
    centering_gain: float = 0.5,
) -> DifferentialInverseKinematicsParameters:
    """QP parameters from the plant's joint limits.

    Position limits are tightened by ``position_margin`` (rad), velocity limits scaled by
    ``velocity_fraction``; ``centering_gain`` (1/s) pulls the null space toward
    ``q_nominal``.
    """
    n = plant.num_positions()
    params = DifferentialInverseKinematicsParameters(n, plant.num_velocities())
    params.set_time_step(time_step)
    lower = plant.GetPositionLowerLimits() + position_margin
    upper = plant.GetPositionUpperLimits() - position_margin
    params.set_joint_position_limits((lower, upper))
    vmax = plant.GetVelocityUpperLimits() * velocity_fraction
    params.set_joint_velocity_limits((-vmax, vmax))
    params.set_nominal_joint_position(np.asarray(q_nominal, dtype=float))
    params.set_joint_centering_gain(centering_gain * np.eye(n))
    return params


class DifferentialIKSolver(LeafSystem):
    """The differential IK's Python part: a commanded twist of a frame E at the measured
    reference ``q`` -> the joint velocities held until the next step.

    Each step of ``time_step`` solves the differential-IK QP at the reference ``q`` (the
    integrator's output) and holds its joint velocities ``v``; ``v`` is also limited so
    that ``q + v Δt`` stays within the QP's joint position limits.

    With ``retract`` ≥ 0.5 the twist is ignored and the arm retreats: first it withdraws
    frame E along its own −z (the approach axis) at ``withdraw_speed`` for
    ``withdraw_time`` (the open fingers slide off the object instead of sweeping across
    it), then the velocity returns the reference to ``q0`` in joint space (velocity
    ``(q0 - q) / retract_time_constant``, clipped to the velocity limits, with at most
    ``retract_acceleration`` rad/s²). With a finite ``max_joint_acceleration`` (rad/s², every
    joint) the QP also keeps ``|v_next - v| ≤ max_joint_acceleration Δt`` (Drake's joint
    acceleration limits, from the held ``v``): a commanded twist is then followed at the
    speed those allow, in its direction, and the damped least-squares fallback moves from
    ``v`` by at most as much (without it, the QP's solutions at a straight elbow can
    alternate between two branches every step); and each joint's velocity is then also
    bounded so that, braking at that limit, it still stops within the position limits
    (:meth:`braking_bounds`). The position limits still come first.
    Throughout the retreat the joint velocities are
    bounded by :func:`retreat_velocity_bounds` (``retract_limit_margin``,
    ``limit_damping_time``): the references slow to rest ``retract_limit_margin`` from
    the joint limits. The withdraw turns into the return early once such a bound has
    slowed the hand below ``WITHDRAW_STALL_FRACTION`` of ``withdraw_speed`` (or the QP
    finds no solution) after it has withdrawn ``WITHDRAW_CLEARANCE``: the arm then
    returns in joint space instead of pressing on.

    Input ports:
        twist_command (6): V_WE = [v; ω] of frame E's origin, world frame, m/s and rad/s.
        retract (1, optional): 1 = go back to the initial configuration.
        position (n): the joint reference q being integrated, rad.

    Output ports:
        velocity (n): the held joint velocities v, rad/s (the discrete state).
        status (1): 0 solution found; 1 no solution, 2 stuck (α ≈ 0): the step then
            falls back to damped least squares (:meth:`damped_least_squares`).
    """

    def __init__(
        self,
        control_plant,
        frame_E,
        time_step: float,
        q0,
        parameters: DifferentialInverseKinematicsParameters | None = None,
        retract_time_constant: float = 0.5,
        retract_acceleration: float = 3.0,
        withdraw_speed: float = 0.15,
        withdraw_time: float = 0.8,
        retract_limit_margin: float = RETRACT_LIMIT_MARGIN,
        limit_damping_time: float = LIMIT_DAMPING_TIME,
        max_hand_speed: float = math.inf,
        max_hand_rotation_speed: float = math.inf,
        integration_step: float | None = None,
        max_joint_acceleration: float = math.inf,
    ):
        super().__init__()
        if not time_step > 0:
            raise HandoverError(f"time_step must be positive seconds; got {time_step}")
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._frame_E = frame_E
        n = control_plant.num_positions()
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise HandoverError(f"q0 must be {n} finite joint angles (rad); got {q0}")
        lo, hi = control_plant.GetPositionLowerLimits(), control_plant.GetPositionUpperLimits()
        if np.any(q0 < lo) or np.any(q0 > hi):
            raise HandoverError(f"q0 {np.degrees(q0).round(1)}° is outside the joint limits")
        self._n = n
        self._q0 = q0
        self._dt = float(time_step)
        a_max = float(max_joint_acceleration)
        if not a_max > 0:
            raise HandoverError(
                f"max_joint_acceleration must be positive rad/s² (inf: none); got {a_max}")
        if parameters is not None and math.isfinite(a_max):
            raise HandoverError(
                "pass either DifferentialInverseKinematicsParameters or max_joint_acceleration, "
                "not both: set the limits with parameters.set_joint_acceleration_limits")
        self._params = parameters or differential_ik_parameters(control_plant, time_step, q0)
        if math.isfinite(a_max):
            nv = control_plant.num_velocities()
            self._params.set_joint_acceleration_limits((np.full(nv, -a_max), np.full(nv, a_max)))
        limits = self._params.get_joint_acceleration_limits()
        #: Per-step bound of the held velocities' change, rad/s (None: no acceleration limit).
        self._dv_bounds = None if limits is None else (limits[0] * time_step,
                                                      limits[1] * time_step)
        self._vmax = self._params.get_joint_velocity_limits()[1]
        self._qlim = self._params.get_joint_position_limits()
        self._retract_tau = float(retract_time_constant)
        self._retract_dv = float(retract_acceleration) * self._dt
        self._withdraw_speed = float(withdraw_speed)
        self._withdraw_time = float(withdraw_time)
        if not (retract_limit_margin >= 0 and limit_damping_time > 0):
            raise HandoverError(
                f"retract_limit_margin must be >= 0 rad and limit_damping_time > 0 s; got "
                f"{retract_limit_margin}, {limit_damping_time}")
        self._retract_margin = float(retract_limit_margin)
        self._limit_tau = float(limit_damping_time)
        #: Step of the integrator this solver's velocities feed, s (default ``time_step``).
        self.integration_step = float(time_step if integration_step is None
                                      else integration_step)
        if not (max_hand_speed > 0 and max_hand_rotation_speed > 0):
            raise HandoverError("hand speed limits must be positive (m/s, rad/s)")
        self._max_speed = (float(max_hand_speed), float(max_hand_rotation_speed))
        self._twist = self.DeclareVectorInputPort("twist_command", 6)
        self._retract = self.DeclareVectorInputPort("retract", 1)
        self._position = self.DeclareVectorInputPort("position", n)
        # State: v of the last step; its status, the time the retreat began, the time its
        # joint-space return began (NaN before), frame E's position and z axis when the
        # retreat began (world).
        velocity = self.DeclareDiscreteState(BasicVector(np.zeros(n)))
        self.DeclareDiscreteState(BasicVector(np.concatenate([[0.0, np.nan, np.nan],
                                                              np.zeros(6)])))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareStateOutputPort("velocity", velocity)
        self.DeclareVectorOutputPort(
            "status", 1, self._calc_status, prerequisites_of_calc={self.xd_ticket()}
        )

    @property
    def q0(self) -> np.ndarray:
        return self._q0.copy()

    def limit_twist(self, V) -> np.ndarray:
        """``V`` scaled down uniformly (direction kept) to the hand speed limits."""
        V = np.asarray(V, dtype=float)
        s = 1.0
        for part, vmax in ((V[:3], self._max_speed[0]), (V[3:], self._max_speed[1])):
            n = float(np.linalg.norm(part))
            if n > vmax:
                s = min(s, vmax / n)
        return V * s

    def joint_velocities(self, q, v, V) -> tuple[np.ndarray, int]:
        """Solve the QP once: joint velocities (rad/s) for twist ``V = [v; ω]`` at ``q``
        (first scaled to the hand speed limits)."""
        V = self.limit_twist(V)
        self._plant.SetPositions(self._plant_context, q)
        self._plant.SetVelocities(self._plant_context, v)
        braking = None if self._dv_bounds is None else self.braking_bounds(q)
        if braking is not None:
            limits = self._params.get_joint_velocity_limits()
            self._params.set_joint_velocity_limits(braking)
        try:
            result = DoDifferentialInverseKinematics(
                self._plant, self._plant_context, twist_to_spatial_velocity(V).get_coeffs(),
                self._frame_E, self._params,
            )
        finally:
            if braking is not None:
                self._params.set_joint_velocity_limits(limits)
        code = STATUS_CODES.get(result.status, 1)
        if result.joint_velocities is not None and code == 0:
            return np.asarray(result.joint_velocities, dtype=float).reshape(-1), code
        v_dls = self.damped_least_squares(V)
        if braking is not None:
            v_dls = np.clip(self._limited_change(v, v_dls), *braking)
        return v_dls, code

    def _limited_change(self, v, v_target) -> np.ndarray:
        """``v_target``, or as close to it as the acceleration limit allows from ``v``."""
        v = np.asarray(v, dtype=float)
        return v + np.clip(v_target - v, *self._dv_bounds)

    def braking_bounds(self, q) -> tuple[np.ndarray, np.ndarray]:
        """With an acceleration limit: the velocity limits at ``q`` tightened so that each
        joint, braking at that limit, still stops inside the QP's position limits
        (:func:`~handover_drake.systems.command_limits.braking_velocity_bound`)."""
        a_max = self._dv_bounds[1] / self._dt
        q = np.asarray(q, dtype=float)
        hi = np.minimum(self._vmax, braking_velocity_bound(self._qlim[1] - q, a_max, self._dt))
        lo = np.maximum(-self._vmax, -braking_velocity_bound(q - self._qlim[0], a_max, self._dt))
        return lo, hi

    def damped_least_squares(self, V, damping: float = 0.05) -> np.ndarray:
        """Fallback where the QP is stuck (a singular or limit-bound direction): the damped
        least-squares velocities ``Jᵀ (J Jᵀ + λ² I)⁻¹ V`` (λ = ``damping``), scaled down
        uniformly to the velocity limits and to the position limits one step ahead.

        Uses the control plant's context as set by :meth:`joint_velocities`.
        """
        J = self._plant.CalcJacobianSpatialVelocity(
            self._plant_context, JacobianWrtVariable.kV, self._frame_E, np.zeros(3),
            self._plant.world_frame(), self._plant.world_frame(),
        )
        V_drake = np.concatenate([np.asarray(V, float)[3:], np.asarray(V, float)[:3]])
        v = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), V_drake)
        q = self._plant.GetPositions(self._plant_context)
        scale = 1.0
        for i in range(self._n):
            if abs(v[i]) > self._vmax[i]:
                scale = min(scale, self._vmax[i] / abs(v[i]))
        v *= scale
        q_next = q + v * self._dt
        blocked = (q_next < self._qlim[0]) | (q_next > self._qlim[1])
        v[blocked] = 0.0
        return v

    def retreat_bounds(self, q) -> tuple[np.ndarray, np.ndarray]:
        """This arm's :func:`retreat_velocity_bounds` at the reference ``q``."""
        return retreat_velocity_bounds(q, *self._qlim, self._q0, self._vmax,
                                       self._retract_margin, self._limit_tau)

    def withdraw_velocities(self, q, v, start) -> tuple[np.ndarray, bool]:
        """One withdraw step at the reference ``q``: the QP's joint velocities for frame E
        moving along its own −z at ``withdraw_speed``, within the retreat bounds, and
        whether the withdraw goes on (False once those bounds, or no solution, have slowed
        the hand below ``WITHDRAW_STALL_FRACTION`` of the withdraw speed, after it has
        withdrawn ``WITHDRAW_CLEARANCE`` along the −z of ``start`` = frame E's position
        and z axis when the retreat began). Without a solution the velocities are zero (with
        an acceleration limit: ``v`` slowed toward zero at that limit)."""
        self._plant.SetPositions(self._plant_context, q)
        X_WE = self._frame_E.CalcPoseInWorld(self._plant_context)
        R_WE = X_WE.rotation().matrix()
        clear = float(-(X_WE.translation() - start[:3]) @ start[3:]) >= WITHDRAW_CLEARANCE
        V = np.concatenate([-self._withdraw_speed * R_WE[:, 2], np.zeros(3)])
        limits = self._params.get_joint_velocity_limits()
        self._params.set_joint_velocity_limits(self.retreat_bounds(q))
        try:
            self._plant.SetVelocities(self._plant_context, v)
            result = DoDifferentialInverseKinematics(
                self._plant, self._plant_context, twist_to_spatial_velocity(V).get_coeffs(),
                self._frame_E, self._params,
            )
        finally:
            self._params.set_joint_velocity_limits(limits)
        if result.joint_velocities is None or STATUS_CODES.get(result.status, 1) != 0:
            if self._dv_bounds is None:
                return np.zeros(self._n), not clear
            return self._limited_change(v, np.zeros(self._n)), not clear
        v_next = np.asarray(result.joint_velocities, dtype=float).reshape(-1)
        J = self._plant.CalcJacobianTranslationalVelocity(
            self._plant_context, JacobianWrtVariable.kV, self._frame_E, np.zeros(3),
            self._plant.world_frame(), self._plant.world_frame(),
        )
        along = float(J @ v_next @ V[:3]) / self._withdraw_speed  # hand speed along −z
        return v_next, not clear or along >= WITHDRAW_STALL_FRACTION * self._withdraw_speed

    def _update(self, context, discrete_state):
        t = context.get_time()
        v = context.get_discrete_state(0).value()
        state = context.get_discrete_state(1).value().copy()
        t_retract, t_return, start = state[1], state[2], state[3:]
        q = self._position.Eval(context)
        retract = self._retract.HasValue(context) and self._retract.Eval(context)[0] >= 0.5
        code = 0
        if retract:
            if np.isnan(t_retract):
                t_retract = t
                self._plant.SetPositions(self._plant_context, q)
                X_WE = self._frame_E.CalcPoseInWorld(self._plant_context)
                start = np.concatenate([X_WE.translation(), X_WE.rotation().matrix()[:, 2]])
            if np.isnan(t_return) and t - t_retract >= self._withdraw_time:
                t_return = t
            if np.isnan(t_return):
                v_next, going_on = self.withdraw_velocities(q, v, start)
                if not going_on:
                    t_return = t
            if not np.isnan(t_return):
                v_goal = np.clip((self._q0 - q) / self._retract_tau, -self._vmax, self._vmax)
                v_next = v + np.clip(v_goal - v, -self._retract_dv, self._retract_dv)
            v_next = np.clip(v_next, *self.retreat_bounds(q))
        else:
            V = self._twist.Eval(context)
            v_next, code = self.joint_velocities(q, v, V)
        v_next = np.clip(v_next, (self._qlim[0] - q) / self._dt, (self._qlim[1] - q) / self._dt)
        discrete_state.get_mutable_vector(0).SetFromVector(v_next)
        discrete_state.get_mutable_vector(1).SetFromVector(
            np.concatenate([[float(code), t_retract, t_return], start]))

    def _calc_status(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(1).GetAtIndex(0))


class DifferentialIK(Diagram):
    """Commanded twist of a frame E -> joint velocities -> integrated joint references.

    Two systems: ``solver`` (:class:`DifferentialIKSolver`, Python) solves the QP every
    ``time_step`` at the current reference and holds the joint velocities ``v``;
    ``integrator`` (Drake's discrete ``AffineSystem``, C++) integrates them every
    ``integration_step`` (default ``time_step``):
    ``q[j+1] = q[j] + v Δt_int``, from ``q0``, and outputs ``[q; v]``: between control
    steps ``t_k`` the reference at ``t_k + j Δt_int`` is ``q_k + j Δt_int v_k``, the
    samples of the linear interpolation ``q_k + v_k (t - t_k)``. With an integration
    step of the plant's, the joint controllers see a reference that moves every plant step
    (a held velocity integrated at 1 kHz) without any Python running between control steps.

    Input ports:
        twist_command (6): V_WE = [v; ω] of frame E's origin, world frame, m/s and rad/s.
        retract (1, optional): 1 = go back to the initial configuration.

    Output ports:
        state_desired (14 = 2n): [q_ref; v_ref] for the plant's desired-state input
            (rad, rad/s).
        position_desired (n): q_ref, rad.
        status (1): the solver's (0 solution found; 1 no solution, 2 stuck).
    """

    def __init__(self, control_plant, frame_E, time_step: float, q0,
                 parameters: DifferentialInverseKinematicsParameters | None = None,
                 integration_step: float | None = None, **kwargs):
        super().__init__()
        h = float(time_step if integration_step is None else integration_step)
        kwargs["integration_step"] = h
        steps = time_step / h if h > 0 else math.nan
        if not (h > 0 and abs(steps - round(steps)) < 1e-9 and round(steps) >= 1):
            raise HandoverError(
                f"the IK's integration step {integration_step} s must divide its time step "
                f"{time_step} s a whole number of times"
            )
        builder = DiagramBuilder()
        solver = builder.AddNamedSystem("solver", DifferentialIKSolver(
            control_plant, frame_E, time_step, q0, parameters, **kwargs))
        n = control_plant.num_positions()
        eye, zero = np.eye(n), np.zeros((n, n))
        # State x = q_ref - q0 - Δt_int v (what the reference was one integration step
        # ago); output q_ref = q0 + x + Δt_int v, so that a system updating at the same
        # instant reads the reference the velocity held until then has reached.
        integrator = builder.AddNamedSystem("integrator", AffineSystem(
            eye, h * eye, np.zeros(n), np.vstack([eye, zero]), np.vstack([h * eye, eye]),
            np.concatenate([solver.q0, np.zeros(n)]), h))
        split = builder.AddNamedSystem("split", Demultiplexer([n, n]))
        builder.Connect(solver.GetOutputPort("velocity"), integrator.get_input_port())
        builder.Connect(integrator.get_output_port(), split.get_input_port())
        builder.Connect(split.get_output_port(0), solver.GetInputPort("position"))
        builder.ExportInput(solver.GetInputPort("twist_command"), "twist_command")
        builder.ExportInput(solver.GetInputPort("retract"), "retract")
        builder.ExportOutput(integrator.get_output_port(), "state_desired")
        builder.ExportOutput(split.get_output_port(0), "position_desired")
        builder.ExportOutput(solver.GetOutputPort("status"), "status")
        builder.BuildInto(self)
        self.solver = solver
        self.integration_step = h

    @property
    def q0(self) -> np.ndarray:
        return self.solver.q0


def AddDifferentialIK(
    builder,
    control_plant,
    frame_E,
    time_step: float,
    q0,
    parameters: DifferentialInverseKinematicsParameters | None = None,
    name: str = "differential_ik",
    integration_step: float | None = None,
    **kwargs,
) -> DifferentialIK:
    """Add a :class:`DifferentialIK` to ``builder`` (ports left unconnected) and return it;
    ``kwargs`` go to its constructor."""
    system = builder.AddNamedSystem(name, DifferentialIK(
        control_plant, frame_E, time_step, q0, parameters, integration_step, **kwargs))
    return system
