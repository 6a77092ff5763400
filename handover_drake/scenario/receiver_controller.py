"""The receiver's controller subdiagram: an arm (``receiver_controller``) or a floating
human hand (``receiver_hand_controller``).

An arm receiver (``arm_ds`` / ``fixed_site``)::

    object_pose -> receiver_camera -> receiver_seen_giver_hand (the giver's hand as a
        nominal grip on the seen object puts it)
    hand_pose, seen giver hand (or receiver_exchange_site) -> receiver_ds
        (or, with receiver.site_reach minimum_jerk, hand_pose -> receiver_site_reach)
        -> receiver_velocity_filter -> receiver_grasp_logic.twist_approach
    hand_pose, seen giver hand -> receiver_grasp_target -> receiver_grasp_logic
    gripper.force, gripper.width -> receiver_grasp_logic -> receiver_gripper_command
    receiver_grasp_logic.twist -> receiver_diff_ik -> receiver_impedance -> feedforward_torque

A floating human hand (``replay`` / ``scripted``): the recorded (``receiver_replayed_hand``)
or scripted (``receiver_scripted_hand``) hand plus the grasp logic's pull ->
``receiver_hand_mount_reference`` -> desired_state (12), with the same grasp logic and
gripper command.

Inputs (declared in :attr:`ReceiverController.inputs`): ``hand_pose`` (7), ``object_pose``
(7), ``gripper.force`` (1), ``gripper.width`` (1), ``wrist_wrench`` (6), and for the
compliant arm ``state_estimated`` (14). Outputs: ``desired_state`` (14 arm / 12 mount),
``gripper.desired_state`` (4), ``joint_grasp`` (1), ``motion_scale`` (1), ``twist_command``
(6), ``load`` (1), ``phase`` (1), ``load_state``, ``grasp_state``, and for the arm
``feedforward_torque`` (7).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Diagram, DiagramBuilder

from handover_drake import geometry as geo
from handover_drake.data.loaders import GRASP_FRAME_KEY, RECEIVER_REPLAY_KEYS, read_hand_poses
from handover_drake.errors import ScenarioError
from handover_drake.resources import resource_path
from handover_drake.scenario.checks import ARM_RECEIVERS
from handover_drake.scenario.controller_parts import (
    LOG_PERIOD,
    AddArmDifferentialIK,
    AddArmGripperCommand,
    ArmConstants,
)
from handover_drake.scenario.fault_injection import ReceiverFaults, add_receiver_faults
from handover_drake.scenario.faults import receiver_pull_settings
from handover_drake.scenario.frames import (
    FLANGE_TO_GRASP,
    GIVER_HAND_IN_GRASP,
    RECEIVER_HAND_IN_GRASP,
    giver_hand_in_object,
    grasp_offset,
    hand_target_offset,
    pose_from_config,
)
from handover_drake.scenario.wiring import ControllerInputs
from handover_drake.systems import (
    AddDSVelocitySource,
    AddHandTarget,
    AddReceiverGraspLogic,
    AddVelocityFilter,
    AddWristLoadEstimator,
    DSVelocitySource,
    FixedSiteTarget,
    GripperCommand,
    HandMountReference,
    ReceiverGraspLogic,
    ReplayedHandTarget,
    ScriptedTarget,
    VelocityFilter,
    WristLoadEstimator,
)
from handover_drake.systems.gripper import ClosingAxisOffset
from handover_drake.systems.hand_mount import AddHandMountReference, mount_coordinates
from handover_drake.systems.ik import DifferentialIK
from handover_drake.systems.impedance import (
    AddImpedanceActuation,
    CartesianImpedanceController,
    control_model,
)
from handover_drake.systems.perception import RECEIVER_CAMERA, AddHandPerception, HandPerception
from handover_drake.systems.poses import PoseOffset, pose_from_vector, pose_vector
from handover_drake.systems.receiver_grasp import ReceiverGraspParameters
from handover_drake.systems.site_reach import AddMinimumJerkSiteReach, MinimumJerkSiteReach

#: Frame of the shipped KTH sample at which the taker's grip force passes 1 N (the
#: recorded grasp); the replay runs up to it and then holds, waiting for the robot.
KTH_GRASP_FRAME = 374


@dataclasses.dataclass
class ReceiverArm:
    """The arm receiver's own systems: its approach, IK and compliant impedance."""

    velocity_filter: VelocityFilter
    ik: DifferentialIK
    impedance: CartesianImpedanceController
    #: Cases 2-3 with ``receiver.site_reach: minimum_jerk``: the reach that replaces the DS.
    site_reach: MinimumJerkSiteReach | None


@dataclasses.dataclass
class ReceiverHand:
    """The floating human hand's own systems: its recorded or scripted pose and the mount."""

    source: object  #: a ReplayedHandTarget or ScriptedTarget (through AddHandTarget)
    mount: HandMountReference


@dataclasses.dataclass
class ReceiverController:
    """The built receiver controller diagram, its declared inputs and its systems."""

    diagram: Diagram
    q0: np.ndarray  #: the arm's initial joints (rad), or the mount's initial coordinates
    inputs: ControllerInputs
    ds: DSVelocitySource
    grasp_target: DSVelocitySource  #: its ``target``: where the fingers wait for the giver
    camera: HandPerception
    seen_giver_hand: PoseOffset
    grasp_logic: ReceiverGraspLogic
    gripper: GripperCommand
    load_estimator: WristLoadEstimator
    closing_axis_offset: ClosingAxisOffset | None
    exchange_site: FixedSiteTarget | None  #: fixed_site receivers
    arm: ReceiverArm | None  #: arm receivers
    hand: ReceiverHand | None  #: floating hands
    faults: ReceiverFaults

    @property
    def site_reach(self) -> MinimumJerkSiteReach | None:
        return None if self.arm is None else self.arm.site_reach


def MakeReceiverController(scenario, pose_ds, arm: ArmConstants) -> ReceiverController:
    """The receiver's controller of ``scenario``: an arm's (``arm_ds``, ``fixed_site``) or a
    floating human hand's (``replay``, ``scripted``); both have the same ports but the arm's
    ``state_estimated`` in and ``feedforward_torque`` out."""
    s = scenario
    is_arm = s.receiver.behaviour in ARM_RECEIVERS
    builder = DiagramBuilder()
    receiver_offset = hand_target_offset(s.grasp_separation, giver=False)
    receiver_ds = AddDSVelocitySource(builder, pose_ds, receiver_offset, name="receiver_ds")
    builder.ExportInput(receiver_ds.GetInputPort("hand_pose"), "hand_pose")
    # What the receiver's fingers wait for: the giver's hand (with the grasp offset) within
    # reach; for every behaviour, also a receiver parked at a fixed site.
    grasp_target = AddDSVelocitySource(
        builder, pose_ds, receiver_offset, name="receiver_grasp_target"
    )
    builder.ConnectInput("hand_pose", grasp_target.GetInputPort("hand_pose"))
    camera, seen_hand = _add_receiver_eyes(builder, s, grasp_target)
    site = None
    if s.receiver.behaviour == "fixed_site":
        site = AddHandTarget(builder, FixedSiteTarget(_site_hand_pose(s)),
                             "receiver_exchange_site")
        builder.Connect(site.GetOutputPort("pose"), receiver_ds.GetInputPort("target_pose"))
    else:
        builder.Connect(seen_hand.GetOutputPort("pose"), receiver_ds.GetInputPort("target_pose"))
    grasp_logic, gripper, closing = _add_grasp_and_gripper(builder, s, arm, grasp_target)
    receiver_load = AddWristLoadEstimator(
        builder, None, gripper_mass=arm.gripper_mass, gravity=arm.gravity,
        time_constant=s.release.load_time_constant, time_step=LOG_PERIOD,
        name="receiver_wrist_load",
    )
    builder.ExportInput(receiver_load.GetInputPort("wrist_wrench"), "wrist_wrench")
    if is_arm:
        arm_parts = _add_receiver_arm(builder, s, arm, receiver_ds, grasp_logic)
        hand_parts = None
        q0 = np.radians(s.receiver.q0_deg)
        approach = arm_parts.site_reach or receiver_ds
    else:
        arm_parts = None
        hand_parts = _add_human_hand(builder, s, grasp_logic)
        q0 = mount_coordinates(pose_from_vector(hand_parts.source.pose_at(0.0)))
        approach = receiver_ds
    # a start-delay fault holds whatever drives the approach (its speed_scale input)
    faults = add_receiver_faults(
        builder, s, grasp_logic=grasp_logic, receiver_gripper=gripper, receiver_ds=approach,
        receiver_ik=None if arm_parts is None else arm_parts.ik,
    )
    for name in ("joint_grasp", "motion_scale", "phase"):
        builder.ExportOutput(grasp_logic.GetOutputPort(name), name)
    builder.ExportOutput(receiver_load.GetOutputPort("load"), "load")
    builder.ExportOutput(receiver_load.GetOutputPort("state"), "load_state")
    builder.ExportOutput(grasp_logic.GetOutputPort("state"), "grasp_state")
    diagram = builder.Build()
    diagram.set_name("receiver_controller" if is_arm else "receiver_hand_controller")
    required = ("hand_pose", "object_pose", "gripper.force", "gripper.width", "wrist_wrench",
                *(("state_estimated",) if is_arm else ()))
    inputs = ControllerInputs(required)
    inputs.check_against(diagram)
    return ReceiverController(
        diagram=diagram, q0=np.asarray(q0, float), inputs=inputs, ds=receiver_ds,
        grasp_target=grasp_target, camera=camera, seen_giver_hand=seen_hand,
        grasp_logic=grasp_logic, gripper=gripper, load_estimator=receiver_load,
        closing_axis_offset=closing, exchange_site=site, arm=arm_parts, hand=hand_parts,
        faults=faults,
    )


def _site_hand_pose(s) -> RigidTransform:
    """The exchange site as the scenario gives it (the giver's hand pose there)."""
    return pose_from_config(s.exchange_site.xyz, s.exchange_site.rpy_deg)


def _add_receiver_eyes(builder, s, grasp_target):
    """The receiver looks at the object it is to take, through its own camera, and reaches
    for its free part: the giver's hand as a nominal grip on the seen object puts it
    (aimed at the giver's hand itself, a receiver would close short of an object that a
    finger had knocked deeper into the giver's grip). Returns ``(camera, seen hand)``."""
    f = s.faults
    camera = AddHandPerception(builder, None, s.control_period, "receiver_camera",
                               f.perception, seed=f.seed, stream=RECEIVER_CAMERA)
    builder.ExportInput(camera.GetInputPort("pose"), "object_pose")
    seen_hand = builder.AddNamedSystem("receiver_seen_giver_hand",
                                       PoseOffset(giver_hand_in_object(s)))
    builder.Connect(camera.GetOutputPort("pose"), seen_hand.GetInputPort("pose"))
    builder.Connect(seen_hand.GetOutputPort("pose"), grasp_target.GetInputPort("target_pose"))
    return camera, seen_hand


def _add_grasp_and_gripper(builder, s, arm: ArmConstants, grasp_target):
    """The grasp logic and the gripper it commands (two-speed closing toward the seen
    object when the object's width is known). Returns ``(grasp logic, gripper,
    closing-axis offset or None)``."""
    pulls, pull_speed = receiver_pull_settings(s)
    grasp_logic = AddReceiverGraspLogic(
        builder, s.control_period,
        ReceiverGraspParameters(**s.receiver.grasp_parameters(pulls=pulls,
                                                              pull_speed=pull_speed)),
        name="receiver_grasp_logic",
    )
    builder.ConnectInput("hand_pose", grasp_logic.GetInputPort("hand_pose"))
    builder.ExportInput(grasp_logic.GetInputPort("finger_force"), "gripper.force")
    builder.ExportInput(grasp_logic.GetInputPort("finger_width"), "gripper.width")
    gripper = AddArmGripperCommand(
        builder, arm, "receiver_gripper_command", closing_speed=s.receiver.finger_closing_speed,
        opening_speed=s.receiver.finger_opening_speed, time_step=s.control_period,
        initially_closed=False, free_closing_speed=s.receiver.finger_free_closing_speed,
        contact_clearance=s.receiver.finger_contact_clearance,
    )
    builder.Connect(grasp_logic.GetOutputPort("grip"), gripper.GetInputPort("grip"))
    closing = None
    if gripper.HasInputPort("object_offset"):
        # The fingers slow before the object where the receiver sees it (its camera's view of
        # the giver's hand): the object's axis is at the grasp target's origin, and the
        # closing axis (the grasp frame's y, toward the first finger) is the hand frame's x.
        closing = builder.AddNamedSystem("receiver_closing_axis_offset", ClosingAxisOffset())
        builder.ConnectInput("hand_pose", closing.GetInputPort("hand_pose"))
        builder.Connect(grasp_target.GetOutputPort("target"),
                        closing.GetInputPort("centred_pose"))
        builder.Connect(closing.GetOutputPort("offset"), gripper.GetInputPort("object_offset"))
    builder.Connect(grasp_target.GetOutputPort("target"), grasp_logic.GetInputPort("target_pose"))
    return grasp_logic, gripper, closing


def _add_receiver_arm(builder, s, arm: ArmConstants, receiver_ds, grasp_logic) -> ReceiverArm:
    """The arm receiver: the approach twist filtered (a smooth start from rest; once the
    fingers close it stops at once and only the pull remains, the grasp logic's
    ``twist``) into its IK, whose reference the Cartesian impedance tracks (stiff in free
    motion, soft once it holds the object, gravity compensated)."""
    q0 = np.radians(s.receiver.q0_deg)
    velocity_filter = AddVelocityFilter(
        builder, s.control_period, s.velocity_filter_time_constant, "receiver_velocity_filter"
    )
    approach = receiver_ds
    site_reach = None
    if s.receiver.behaviour == "fixed_site" and s.receiver.site_reach == "minimum_jerk":
        # Cases 2-3: the receiver reaches its site as the default model's demonstration of
        # that reach does (minimum jerk, the demonstrations' speed law), irrespective of the
        # giver (docs: design decisions, the receiver of cases 2 and 3).
        r = s.receiver
        site_reach = AddMinimumJerkSiteReach(
            builder, pose_vector(_site_hand_pose(s) @ hand_target_offset(s.grasp_separation,
                                                                         giver=False)),
            s.control_period, name="receiver_site_reach",
            duration=r.site_reach_duration if r.site_reach_duration > 0 else None,
            speed_scale=r.speed_scale,
        )
        builder.ConnectInput("hand_pose", site_reach.GetInputPort("hand_pose"))
        approach = site_reach
    builder.Connect(approach.GetOutputPort("twist"), velocity_filter.GetInputPort("twist_desired"))
    builder.Connect(velocity_filter.GetOutputPort("twist_command"),
                    grasp_logic.GetInputPort("twist_approach"))
    ik = AddArmDifferentialIK(builder, s, arm.X_W_base, q0, grasp_logic.GetOutputPort("twist"),
                              "receiver")
    impedance = _add_impedance(builder, s, arm, ik, grasp_logic)
    builder.Connect(grasp_logic.GetOutputPort("retract"), ik.GetInputPort("retract"))
    builder.ExportOutput(grasp_logic.GetOutputPort("twist"), "twist_command")
    return ReceiverArm(velocity_filter, ik, impedance, site_reach)


def _add_impedance(builder, s, arm: ArmConstants, ik, grasp_logic):
    """The compliant arm's Cartesian impedance around the IK's reference; its torques are
    the exported ``feedforward_torque`` (the affine law between linearisations evaluated by
    C++ systems at every plant step, :func:`AddImpedanceActuation`, or with
    ``impedance_period`` 0 the exact law)."""
    r = s.receiver
    model, frame = control_model(arm.X_W_base, FLANGE_TO_GRASP, arm.finger_open)
    impedance = builder.AddNamedSystem("receiver_impedance", CartesianImpedanceController(
        model, frame, [r.stiffness] * 3 + [r.rotation_stiffness] * 3,
        damping_ratio=r.damping_ratio,
        nullspace_stiffness=np.full(7, 5.0), nullspace_damping=np.full(7, 1.0),
        free_stiffness=[r.free_stiffness] * 3 + [r.free_rotation_stiffness] * 3,
        update_period=s.impedance_period, plant_damping=r.joint_damping,
    ))
    builder.ExportInput(impedance.GetInputPort("state"), "state_estimated")
    builder.Connect(ik.GetOutputPort("state_desired"), impedance.GetInputPort("state_desired"))
    builder.Connect(grasp_logic.GetOutputPort("joint_grasp"), impedance.GetInputPort("holding"))
    if s.impedance_period > 0:
        states, torques = AddImpedanceActuation(builder, impedance, "receiver_impedance")
        builder.ConnectInput("state_estimated", states.get_input_port(0))
        builder.Connect(ik.GetOutputPort("state_desired"), states.get_input_port(1))
        builder.ExportOutput(torques.get_output_port(), "feedforward_torque")
    else:
        builder.ExportOutput(impedance.GetOutputPort("actuation"), "feedforward_torque")
    return impedance


def _add_human_hand(builder, s, grasp_logic) -> ReceiverHand:
    """The recorded (``replay``) or scripted (``scripted``) receiver's hand: its grasp
    frame's pose and twist, displaced by the grasp logic's pull, into the hand mount's
    reference (a pose-driven hand: the mount carries the grasp frame)."""
    if s.receiver.behaviour == "replay":
        t, p, Q = replay_poses(
            s.receiver.replay_file, *replay_placement(s), s.receiver.replay_start_frame,
            s.receiver.replay_rotation_scale,
        )
        hand = ReplayedHandTarget(t, p, Q, time_scale=s.receiver.replay_speed,
                                  smoothing_window=9)
        source = AddHandTarget(builder, hand, "receiver_replayed_hand")
    else:
        to_grasp = RECEIVER_HAND_IN_GRASP.inverse()
        changes = [
            (float(ti), pose_from_config(pc.xyz, pc.rpy_deg) @ to_grasp)
            for ti, pc in zip(s.receiver.scripted_times, s.receiver.scripted_poses, strict=True)
        ]
        if not changes:
            raise ScenarioError("a scripted receiver needs receiver.scripted_poses and _times")
        source = AddHandTarget(builder, ScriptedTarget(changes, 0.4), "receiver_scripted_hand")
    builder.Connect(grasp_logic.GetOutputPort("pull_offset"), source.GetInputPort("displacement"))
    mount = AddHandMountReference(builder, "receiver_hand_mount_reference")
    builder.Connect(source.GetOutputPort("pose"), mount.GetInputPort("pose"))
    builder.Connect(source.GetOutputPort("twist"), mount.GetInputPort("twist"))
    builder.ExportOutput(mount.GetOutputPort("state_desired"), "desired_state")
    builder.ExportOutput(source.GetOutputPort("twist"), "twist_command")
    return ReceiverHand(source, mount)


def replay_placement(s) -> tuple[RigidTransform, np.ndarray]:
    """Where a scenario places a replayed recording (:func:`replay_poses`): the receiver's
    grasp frame at the exchange (the exchange site composed with the grasp offset), world,
    and the direction from the giver's base to the receiver's (m, world)."""
    X_W_exchange = (
        _site_hand_pose(s) @ GIVER_HAND_IN_GRASP.inverse() @ grasp_offset(s.grasp_separation)
    )
    X_W_giver_base = pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    X_W_receiver_base = pose_from_config(s.receiver.base_xyz, s.receiver.base_rpy_deg)
    return X_W_exchange, X_W_receiver_base.translation() - X_W_giver_base.translation()


def _recorded_hands(path, start_frame: int) -> dict:
    """The replay file's arrays ``t``, ``taker_p``, ``taker_Q``, ``giver_p`` cut to
    ``[start_frame, grasp]``: its ``grasp_frame`` if it has one, else
    :data:`KTH_GRASP_FRAME` (the shipped sample's), at most its last frame."""
    path = resource_path("kth_sample_hands.npz") if not path else Path(path)
    if not Path(path).is_file():
        raise ScenarioError(
            f"the recorded receiver {path} is missing; give receiver.replay_file "
            "(an npz with t, taker_p, taker_Q, giver_p)"
        )
    arrays = read_hand_poses(path, RECEIVER_REPLAY_KEYS, optional=(GRASP_FRAME_KEY,))
    grasp = arrays.pop(GRASP_FRAME_KEY, np.array(KTH_GRASP_FRAME)).ravel()
    if grasp.size != 1 or not float(grasp[0]).is_integer() or grasp[0] < 0:
        raise ScenarioError(f"{path}: {GRASP_FRAME_KEY} must be one frame number; got "
                            f"{grasp.tolist()}")
    k = min(int(grasp[0]), arrays["t"].size - 1)
    if not 0 <= start_frame < k - 1:
        raise ScenarioError(
            f"receiver.replay_start_frame {start_frame} must lie in [0, {k - 2}] (the recorded "
            f"grasp is frame {k})"
        )
    return {name: a[start_frame:k + 1] for name, a in arrays.items()}


def _placement_yaw(taker_p, giver_p, giver_direction) -> np.ndarray:
    """The rotation about the vertical (3×3) that turns the recording's giver-to-taker
    direction at its first frame onto ``giver_direction``'s horizontal part."""
    d_rec = taker_p[0] - giver_p[0]
    d_world = np.asarray(giver_direction, float)
    yaw = np.arctan2(d_world[1], d_world[0]) - np.arctan2(d_rec[1], d_rec[0])
    return RotationMatrix.MakeZRotation(yaw).matrix()


def replay_poses(
    path: str | Path | None,
    X_W_exchange: RigidTransform,
    giver_direction,
    start_frame: int = 0,
    rotation_scale: float = 1.0,
):
    """The recorded taker's right hand placed in the world: ``(t, p (N, 3), Q (N, 4))``.

    The recording is cut to ``[start_frame, grasp]`` (its ``grasp_frame``, or
    :data:`KTH_GRASP_FRAME`) and placed by a yaw rotation (its giver-to-taker direction
    along ``giver_direction``'s horizontal part) and a translation (its grasp position at
    ``X_W_exchange``). The hand's orientation is the exchange orientation of
    ``X_W_exchange`` composed with the recorded rotation relative to the grasp frame
    (scaled by ``rotation_scale`` in angle), so the person's wrist turns are replayed on a
    robot-hand convention.
    """
    hands = _recorded_hands(path, start_frame)
    t, p, Q, pg = (hands[k] for k in RECEIVER_REPLAY_KEYS)
    Q = geo.make_sign_continuous(geo.as_unit_quaternions(Q, "taker_Q"))
    R_yaw = _placement_yaw(p, pg, giver_direction)
    p_w = (p - p[-1]) @ R_yaw.T + X_W_exchange.translation()
    R_rec = geo.quaternion_to_rotation_matrix(Q)
    R_rel = np.einsum("ji,njk->nik", R_rec[-1], R_rec)  # R_rec(t_ex)ᵀ R_rec(t)
    if rotation_scale != 1.0:
        rotvec = geo.quaternion_to_axis_angle(geo.rotation_matrix_to_quaternion(R_rel))
        R_rel = geo.quaternion_to_rotation_matrix(
            geo.axis_angle_to_quaternion(rotation_scale * rotvec)
        )
    R_w = np.einsum("ij,njk->nik", X_W_exchange.rotation().matrix(), R_rel)
    return t - t[0], p_w, geo.rotation_matrix_to_quaternion(R_w)


def replay_giver_path(
    path: str | Path | None,
    X_W_exchange: RigidTransform,
    giver_direction,
    start_frame: int = 0,
):
    """The recorded giver's right hand of the same recording, placed in the world as
    :func:`replay_poses` places the taker's (the same cut, yaw and translation):
    ``(t, p (N, 3))``, m. The person who handed the object over in the recording, to be
    compared with the robot giver's path."""
    hands = _recorded_hands(path, start_frame)
    t, p, pg = hands["t"], hands["taker_p"], hands["giver_p"]
    R_yaw = _placement_yaw(p, pg, giver_direction)
    return t - t[0], (pg - p[-1]) @ R_yaw.T + X_W_exchange.translation()
