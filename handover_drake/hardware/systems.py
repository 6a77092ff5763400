"""Leaf systems between LCM messages and the giver's controllers.

What a real robot has: its joint positions and external joint torques (``lcmt_iiwa_status``),
its gripper's opening and force (``lcmt_schunk_wsg_status``), the tracked pose of the
receiver's hand (:class:`~handover_drake.hardware.lcmtypes.mocap_frame_t`) and, if it has one,
a wrist force/torque sensor's reading (``lcmt_force_torque``). These systems turn
them into the ports of the simulated station (the hand poses, the wrist load along gravity)
and turn the gripper command of :class:`~handover_drake.systems.GripperCommand` into a WSG
width.
"""

from __future__ import annotations

import math

import numpy as np
from drake import lcmt_force_torque
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.hardware.lcmtypes import mocap_frame_t
from handover_drake.models import add_package, package_url
from handover_drake.systems.named_state import Field, StateLayout
from handover_drake.systems.poses import pose_from_vector, pose_vector


def mocap_body_pose(msg, body: str):
    """``(X_MB, tracked)`` of rigid body ``body`` in a mocap frame message, or ``None``."""
    for i in range(msg.num_bodies):
        if msg.body_names[i] == body:
            q = np.asarray(msg.quaternion[i], float)
            n = float(np.linalg.norm(q))
            if not (math.isfinite(n) and n > 0.5):
                return None
            X = RigidTransform(Quaternion(q / n), np.asarray(msg.position[i], float))
            return X, bool(msg.tracking_valid[i])
    return None


def make_mocap_frame(utime: int, frame_number: int, bodies: dict) -> mocap_frame_t:
    """A mocap frame message of ``{name: (X_MB, tracked)}``."""
    msg = mocap_frame_t()
    msg.utime, msg.frame_number = int(utime), int(frame_number)
    msg.num_bodies = len(bodies)
    msg.body_names = list(bodies)
    msg.position, msg.quaternion, msg.tracking_valid = [], [], []
    for X, tracked in bodies.values():
        v = pose_vector(X)
        msg.position.append([float(a) for a in v[:3]])
        msg.quaternion.append([float(a) for a in v[3:]])
        msg.tracking_valid.append(1 if tracked else 0)
    return msg


#: The state of :class:`MocapHandPose`: the last tracked pose X_WH (7, world, m) and the
#: number of the frame it came in (NaN before one).
MOCAP_POSE_STATE = StateLayout("mocap hand pose state", (Field("pose", size=7),
                                                         "frame_number"))


class MocapHandPose(LeafSystem):
    """A tracked body's pose from mocap frames, in the world frame: X_WH = X_WM · X_MH.

    ``X_WM`` is the calibration (the giver's base in the world times X_BM). The last
    tracked pose is held while the body is occluded or no frame arrives (the watchdog decides
    whether it is too old); before the first tracked frame the output is ``initial_pose``.

    Input ports:
        mocap_frame: the latest :class:`mocap_frame_t` (an LcmSubscriberSystem's output).

    Output ports:
        pose (7): X_WH, ``[x, y, z, qw, qx, qy, qz]``, world, m.
        stamp (1): frame number of the last tracked frame of the body (NaN before one).
    """

    def __init__(self, X_WM: RigidTransform, body: str, time_step: float,
                 initial_pose: RigidTransform | None = None):
        super().__init__()
        self._X_WM = RigidTransform(X_WM)
        self._body = str(body)
        self._frame = self.DeclareAbstractInputPort("mocap_frame", AbstractValue.Make(
            mocap_frame_t()))
        x0 = MOCAP_POSE_STATE.view(MOCAP_POSE_STATE.initial())
        x0["pose"] = pose_vector(initial_pose or RigidTransform())
        self.DeclareDiscreteState(BasicVector(x0.vector))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareVectorOutputPort("pose", 7, self._calc_pose,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("stamp", 1, self._calc_stamp,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        msg = self._frame.Eval(context)
        found = mocap_body_pose(msg, self._body) if msg.num_bodies else None
        if found is None or not found[1]:
            return
        s = MOCAP_POSE_STATE.copy(context.get_discrete_state_vector().value())
        s["pose"], s["frame_number"] = pose_vector(self._X_WM @ found[0]), msg.frame_number
        discrete_state.get_mutable_vector().SetFromVector(s.vector)

    @staticmethod
    def _state(context):
        return MOCAP_POSE_STATE.copy(context.get_discrete_state_vector().value())

    def _calc_pose(self, context, output):
        output.SetFromVector(self._state(context)["pose"])

    def _calc_stamp(self, context, output):
        output.SetAtIndex(0, self._state(context)["frame_number"])


class ArmFramePose(LeafSystem):
    """Forward kinematics of a control plant at the measured joints: a frame's world pose.

    Input ports:
        position_measured (n): joint positions, rad.

    Output ports:
        pose (7): X_WP of the frame P = ``frame`` · ``X_FP``, world, m.
    """

    def __init__(self, control_plant, frame, X_FP: RigidTransform | None = None):
        super().__init__()
        self._plant = control_plant
        self._context = control_plant.CreateDefaultContext()
        self._frame = frame
        self._X_FP = RigidTransform() if X_FP is None else RigidTransform(X_FP)
        self._q = self.DeclareVectorInputPort("position_measured", control_plant.num_positions())
        self.DeclareVectorOutputPort("pose", 7, self._calc)

    def _calc(self, context, output):
        self._plant.SetPositions(self._context, self._q.Eval(context))
        output.SetFromVector(pose_vector(self._frame.CalcPoseInWorld(self._context) @ self._X_FP))


def wrench_from_joint_torques(J_W, tau_ext, damping: float = 1e-3) -> np.ndarray:
    """The wrench W = [torque; force] on the hand (world frame, at the frame of ``J_W``) that
    explains external joint torques: τ_ext = Jᵀ W, solved as W = (J Jᵀ + λ² I)⁻¹ J τ_ext.

    ``J_W`` is the 6×n spatial-velocity Jacobian [ω; v] of the hand frame, world frame.
    """
    J = np.asarray(J_W, float)
    return np.linalg.solve(J @ J.T + damping**2 * np.eye(6), J @ np.asarray(tau_ext, float))


def gripper_tool_load() -> tuple[float, np.ndarray]:
    """The gripper model's mass (kg) and centre of mass in the flange frame (m): the tool
    load a KUKA controller is configured with (then its external torques exclude it)."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    add_package(parser)
    (gripper,) = parser.AddModels(url=package_url("parallel_gripper.urdf"))
    palm = plant.GetFrameByName("palm", gripper)
    plant.WeldFrames(plant.world_frame(), palm)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    M = plant.CalcSpatialInertia(ctx, palm, plant.GetBodyIndices(gripper))
    return float(M.get_mass()), np.asarray(M.get_com(), float)


class JointTorqueWristWrench(LeafSystem):
    """The wrench the arm applies to the gripper at the flange, from the external joint
    torques (the station's ``giver.wrist_wrench``; no F/T sensor needed).

    The paper's robot used KUKA's own external-force estimate; here it is the status's
    ``joint_torque_external`` (τ_ext: the torque the arm's model does not explain, with the
    gripper configured as its tool load). The environment's wrench on the hand,
    W_ext = [τ; f] (world, at the flange), follows through the flange Jacobian
    (:func:`wrench_from_joint_torques`); statically the arm then applies
    ``-W_ext`` plus the tool's weight: force ``-f + m_tool |g| u``, torque
    ``-τ + p_com × (m_tool |g| u)`` (u up), as the simulated station's weld reaction gives.

    Input ports:
        position_measured (n): rad.
        torque_external (n): external joint torques, N·m (the torque the environment
            applies to the joints).

    Output ports:
        wrist_wrench (6): [torque; force] on the gripper at the flange, world, N·m and N.
    """

    def __init__(self, control_plant, flange, tool_mass: float = 0.0, tool_com=(0, 0, 0),
                 gravity=(0.0, 0.0, -9.81)):
        super().__init__()
        self._plant = control_plant
        self._context = control_plant.CreateDefaultContext()
        self._frame = flange
        self._weight = -float(tool_mass) * np.asarray(gravity, float)  # up, N
        self._com = np.asarray(tool_com, float)
        n = control_plant.num_positions()
        self._q = self.DeclareVectorInputPort("position_measured", n)
        self._tau = self.DeclareVectorInputPort("torque_external", n)
        self.DeclareVectorOutputPort("wrist_wrench", 6, self._calc)

    def external_wrench(self, q, tau_ext) -> np.ndarray:
        """W_ext = [τ; f], the environment's wrench on the hand at the flange, world."""
        self._plant.SetPositions(self._context, np.asarray(q, float))
        J = self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._frame, np.zeros(3),
            self._plant.world_frame(), self._plant.world_frame(),
        )
        return wrench_from_joint_torques(J, tau_ext)

    def _calc(self, context, output):
        q = self._q.Eval(context)
        W = -self.external_wrench(q, self._tau.Eval(context))
        R = self._frame.CalcPoseInWorld(self._context).rotation().matrix()
        W[:3] += np.cross(R @ self._com, self._weight)
        W[3:] += self._weight
        output.SetFromVector(W)


def wrench_on_tool_from_ft(reading_S, X_WS: RigidTransform, p_WF) -> np.ndarray:
    """The wrench the arm applies to the tool, W = [τ; f] (world, about the flange origin F at
    ``p_WF``), from an F/T reading ``[τ_S; f_S]``: the wrench the tool applies to the sensor,
    about the sensor's origin, in the sensor frame S (N·m and N, not tared: the tool's own
    weight is in it).

    ``f = -R_WS f_S``, ``τ = -R_WS τ_S + (p_WS - p_WF) × f``.
    """
    r = np.asarray(reading_S, float)
    R = X_WS.rotation().matrix()
    f = -R @ r[3:]
    tau = -R @ r[:3] + np.cross(X_WS.translation() - np.asarray(p_WF, float), f)
    return np.concatenate([tau, f])


def ft_reading_from_wrench(W, X_WS: RigidTransform, p_WF) -> np.ndarray:
    """The F/T reading ``[τ_S; f_S]`` (see :func:`wrench_on_tool_from_ft`, its inverse) of a
    sensor at X_WS through which the arm applies the wrench W = [τ; f] (world, about the
    flange origin ``p_WF``) to the tool."""
    W = np.asarray(W, float)
    R_T = X_WS.rotation().matrix().T
    f = W[3:]
    tau_S = W[:3] - np.cross(X_WS.translation() - np.asarray(p_WF, float), f)
    return np.concatenate([-R_T @ tau_S, -R_T @ f])


def ft_message_vector(msg) -> np.ndarray:
    """``[τ; f]`` of an ``lcmt_force_torque``."""
    return np.array([msg.tx, msg.ty, msg.tz, msg.fx, msg.fy, msg.fz], float)


class ForceTorqueWristWrench(LeafSystem):
    """The wrench the arm applies to the gripper at the flange, from a wrist F/T sensor (the
    station's ``giver.wrist_wrench`` when an F/T channel is configured).

    The sensor frame S sits at ``X_FS`` in the flange frame F; the reading is the wrench the
    tool applies to the sensor (:func:`wrench_on_tool_from_ft`), so no tool load needs
    configuring: the gripper's weight is measured with everything it holds. An all-zero
    reading (no message yet) gives an all-zero wrench, which the load estimator skips.

    Input ports:
        position_measured (n): rad (for the flange's pose).
        ft: ``lcmt_force_torque`` (abstract): forces N, torques N·m, in S; ``timestamp`` µs.

    Output ports:
        wrist_wrench (6): [torque; force] on the gripper at the flange, world, N·m and N.
        stamp (1): the reading's ``timestamp``, s (NaN before the first message): a change
            is a new reading, for the watchdog.
    """

    def __init__(self, control_plant, flange, X_FS: RigidTransform | None = None):
        super().__init__()
        self._plant = control_plant
        self._context = control_plant.CreateDefaultContext()
        self._frame = flange
        self._X_FS = RigidTransform() if X_FS is None else RigidTransform(X_FS)
        self._q = self.DeclareVectorInputPort("position_measured", control_plant.num_positions())
        self._ft = self.DeclareAbstractInputPort("ft", AbstractValue.Make(lcmt_force_torque()))
        self.DeclareVectorOutputPort("wrist_wrench", 6, self._calc)
        self.DeclareVectorOutputPort("stamp", 1, self._calc_stamp)

    def _calc(self, context, output):
        reading = ft_message_vector(self._ft.Eval(context))
        if not np.any(reading):
            output.SetFromVector(np.zeros(6))
            return
        self._plant.SetPositions(self._context, self._q.Eval(context))
        X_WF = self._frame.CalcPoseInWorld(self._context)
        output.SetFromVector(wrench_on_tool_from_ft(reading, X_WF @ self._X_FS,
                                                    X_WF.translation()))

    def _calc_stamp(self, context, output):
        msg = self._ft.Eval(context)
        output.SetAtIndex(0, msg.timestamp * 1e-6 if msg.timestamp else np.nan)


class WristWrenchToForceTorque(LeafSystem):
    """Mock F/T sensor: the simulated wrist wrench as an ``lcmt_force_torque`` reading.

    Input ports:
        wrist_wrench (6): [torque; force] the arm applies to the gripper at the flange, world
            (a :class:`~handover_drake.systems.WristWrenchSensor` on the flange weld).
        body_poses: the plant's ``get_body_poses_output_port()``.

    Output ports:
        ft: ``lcmt_force_torque`` (abstract) of a sensor at ``X_FS`` in the flange frame
            (:func:`ft_reading_from_wrench`), ``timestamp`` the simulation time in µs.
    """

    def __init__(self, plant, flange, X_FS: RigidTransform | None = None):
        super().__init__()
        self._body_index = int(flange.body().index())
        self._X_BF = flange.GetFixedPoseInBodyFrame()
        self._X_FS = RigidTransform() if X_FS is None else RigidTransform(X_FS)
        self._W = self.DeclareVectorInputPort("wrist_wrench", 6)
        self._poses = self.DeclareAbstractInputPort("body_poses",
                                                    AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("ft", lambda: AbstractValue.Make(lcmt_force_torque()),
                                       self._calc)

    def _calc(self, context, output):
        X_WF = self._poses.Eval(context)[self._body_index] @ self._X_BF
        W = self._W.Eval(context)
        r = (ft_reading_from_wrench(W, X_WF @ self._X_FS, X_WF.translation()) if np.any(W)
             else np.zeros(6))
        msg = lcmt_force_torque()
        msg.timestamp = round(context.get_time() * 1e6)
        msg.tx, msg.ty, msg.tz, msg.fx, msg.fy, msg.fz = (float(v) for v in r)
        output.set_value(msg)


#: The state of :class:`PerceivedJointGrasp`: since when the giver's hand has been within
#: reach of its target (s; NaN while not), 1 while the grasp counts as joint, the distance
#: at the last update (m; inf before one).
PERCEIVED_GRASP_STATE = StateLayout("perceived joint-grasp state", (
    "near_since", Field("joint_grasp", initial=0.0), Field("distance", initial=math.inf),
))


class PerceivedJointGrasp(LeafSystem):
    """The joint grasp as the giver perceives it: the receiver's hand held at the object.

    In simulation the receiver's own grasp logic says when its fingers hold the object; a
    real giver only sees the receiver's tracked hand (the paper confirms the joint grasp
    visually). The giver keeps converging on the receiver's hand; once its hand has stayed
    within ``reach_distance`` of its DS target (the tracked hand composed with the grasp
    offset: the receiver's hand is at the object's free part) for ``dwell_time`` — the time
    a person takes to close their fingers — the grasp counts as joint: ``joint_grasp`` 1 and
    the giver halts (``receiver_motion_scale`` 0) to let the receiver lead the transfer, as in
    simulation. Parting by more than ``release_distance`` disarms it. The release itself still
    needs the wrist load's zero crossing (:class:`~handover_drake.systems.ReleaseLogic`), so a
    hand that only hovers there never makes the giver let go.

    Input ports:
        hand_pose (7): the giver's (measured) hand, world.
        receiver_hand_pose (7): the tracked receiver's hand, world; composed with
            ``target_offset`` (X_TD of the giver's DS) it gives the target.

    Output ports:
        joint_grasp (1): 1 while the grasp counts as joint, else 0 (the giver controller's
            ``joint_grasp``).
        receiver_motion_scale (1): 0 while it does (the giver halts), else 1.
        distance (1): |p_hand - p_target| at the last update, m.

    The discrete state is laid out as :data:`PERCEIVED_GRASP_STATE`.
    """

    def __init__(self, time_step: float, target_offset: RigidTransform,
                 reach_distance: float = 0.03, dwell_time: float = 0.6,
                 release_distance: float = 0.1):
        super().__init__()
        for name, v in (("time_step", time_step), ("reach_distance", reach_distance),
                        ("release_distance", release_distance)):
            if not (math.isfinite(v) and v > 0):
                raise HandoverError(f"{name} must be positive; got {v}")
        if not (math.isfinite(dwell_time) and dwell_time >= 0):
            raise HandoverError(f"dwell_time must be ≥ 0 s; got {dwell_time}")
        self.time_step = float(time_step)
        self.reach_distance = float(reach_distance)
        self.dwell_time = float(dwell_time)
        self.release_distance = max(float(release_distance), self.reach_distance)
        self._X_TD = RigidTransform(target_offset)
        self._hand = self.DeclareVectorInputPort("hand_pose", 7)
        self._target = self.DeclareVectorInputPort("receiver_hand_pose", 7)
        self.DeclareDiscreteState(BasicVector(PERCEIVED_GRASP_STATE.initial()))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        deps = {self.xd_ticket()}
        self.DeclareVectorOutputPort("joint_grasp", 1, self._calc_grasp,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("receiver_motion_scale", 1, self._calc_scale,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("distance", 1, self._calc_distance,
                                     prerequisites_of_calc=deps)

    @staticmethod
    def _state(context):
        return PERCEIVED_GRASP_STATE.copy(context.get_discrete_state_vector().value())

    def _update(self, context, discrete_state):
        t = context.get_time()
        s = self._state(context)
        p_target = (pose_from_vector(self._target.Eval(context)) @ self._X_TD).translation()
        d = float(np.linalg.norm(self._hand.Eval(context)[:3] - p_target))
        s["distance"] = d
        if d > self.release_distance or (s["joint_grasp"] < 0.5 and d > self.reach_distance):
            s.clear("near_since")
            s["joint_grasp"] = 0.0
        else:
            s.set_once("near_since", t)
        if s.is_set("near_since") and t - s["near_since"] >= self.dwell_time - 1e-9:
            s["joint_grasp"] = 1.0
        discrete_state.get_mutable_vector().SetFromVector(s.vector)

    def _calc_grasp(self, context, output):
        output.SetAtIndex(0, self._state(context)["joint_grasp"])

    def _calc_scale(self, context, output):
        output.SetAtIndex(0, 0.0 if self._state(context)["joint_grasp"] >= 0.5 else 1.0)

    def _calc_distance(self, context, output):
        output.SetAtIndex(0, self._state(context)["distance"])


class FingerTargetsToWsgWidth(LeafSystem):
    """A two-finger command ``[q1, q2, v1, v2]`` (finger distances from the grasp frame's
    mid-plane, m) as a WSG width command ``q1 + q2`` (m); ``keep_grip`` = 1 holds the width
    at the closed value and never lets it grow again (the stop behaviour).

    Input ports:
        desired_state (4): :class:`~handover_drake.systems.GripperCommand` ``desired_state``.
        keep_grip (1, optional): the watchdog's ``keep_grip``.

    Output ports:
        position (1): WSG target width, m (for SchunkWsgCommandSender ``position``).
    """

    def __init__(self, closed_width: float):
        super().__init__()
        self._closed = float(closed_width)
        self._desired = self.DeclareVectorInputPort("desired_state", 4)
        self._keep = self.DeclareVectorInputPort("keep_grip", 1)
        self.DeclareVectorOutputPort("position", 1, self._calc)

    def _calc(self, context, output):
        width = float(np.sum(self._desired.Eval(context)[:2]))
        if self._keep.HasValue(context) and self._keep.Eval(context)[0] >= 0.5:
            width = min(width, self._closed)
        output.SetAtIndex(0, width)


class WsgWidthToFingerTargets(LeafSystem):
    """Mock gripper: a commanded WSG width (m) as targets of the plant's finger PD.

    Input ports:
        position (1): target width, m (SchunkWsgCommandReceiver ``position``).

    Output ports:
        desired_state (4): ``[w/2, w/2, 0, 0]`` for the gripper's desired-state input.
    """

    def __init__(self):
        super().__init__()
        self._w = self.DeclareVectorInputPort("position", 1)
        self.DeclareVectorOutputPort("desired_state", 4, self._calc)

    def _calc(self, context, output):
        h = 0.5 * float(self._w.Eval(context)[0])
        output.SetFromVector([h, h, 0.0, 0.0])


class FingerStateToWsgState(LeafSystem):
    """Mock gripper: the plant's finger state ``[q1, q2, v1, v2]`` as WSG ``[width, speed]``.

    Input ports:
        state (4): the gripper instance's state, m and m/s.

    Output ports:
        wsg_state (2): width (m) and its rate (m/s), for SchunkWsgStatusSender.
    """

    def __init__(self):
        super().__init__()
        self._x = self.DeclareVectorInputPort("state", 4)
        self.DeclareVectorOutputPort("wsg_state", 2, self._calc)

    def _calc(self, context, output):
        x = self._x.Eval(context)
        output.SetFromVector([x[0] + x[1], x[2] + x[3]])


class WsgStateToFingerState(LeafSystem):
    """A WSG ``[width, speed]`` as the station's two-finger state ``[q1, q2, v1, v2]`` (each
    finger half the opening) and the width.

    Input ports: wsg_state (2), m and m/s.
    Output ports: state (4), m and m/s; width (1), m.
    """

    def __init__(self):
        super().__init__()
        self._x = self.DeclareVectorInputPort("wsg_state", 2)
        self.DeclareVectorOutputPort("state", 4, self._calc_state)
        self.DeclareVectorOutputPort("width", 1, self._calc_width)

    def _calc_state(self, context, output):
        w, v = self._x.Eval(context)
        output.SetFromVector([w / 2, w / 2, v / 2, v / 2])

    def _calc_width(self, context, output):
        output.SetAtIndex(0, float(self._x.Eval(context)[0]))
