"""One controller subdiagram per arm, wired to the station's ports (:func:`MakeStation`).

The controllers never read the station's plant: their inputs are the station's exported
ports (or a hardware station's, which has the same) and their constants (arm base pose,
gripper mass, gravity, finger positions) are numbers. Each controller is a ``Diagram``:

``giver_controller`` (the robot, sections 5-7)::

    hand_pose, receiver_hand_pose (or giver_exchange_site) -> giver_ds
        -> giver_velocity_filter -> giver_diff_ik -> desired_state
    wrist_wrench -> giver_wrist_load -> release_logic -> giver_gripper_command
        -> gripper.desired_state (gripper.state: the light hold of the release's first step)
    receiver_hand_pose -> giver_camera -> giver_joint_grasp (+ hand_pose, wrist_wrench)
        -> release_logic, giver_coordinator, giver_exchange_target -> giver_ds.target_pose
    release_logic -> giver_coordinator -> giver_ds.speed_scale (decelerate after release),
        giver_diff_ik.retract
    giver_camera.age -> giver_latency_slowdown -> giver_latency_speed (x the
        coordinator's speed_scale) -> giver_ds.speed_scale (slower when the view is late)

    inputs: hand_pose (7), receiver_hand_pose (7; not in the fixed case; the camera's
        subject), wrist_wrench (6), gripper.state (4; the fingers' own positions and rates),
        and with ``joint_grasp_input`` (hardware) joint_grasp (1), with
        ``speed_scale_input`` speed_scale (1)
    outputs: desired_state (14), gripper.desired_state (4), joint_grasp (1),
        twist_command (6), load (1), release_phase (1), load_state, release_state

``receiver_controller`` (an arm receiver, ``arm_ds`` / ``fixed_site``)::

    object_pose -> receiver_camera -> receiver_seen_giver_hand (the giver's hand as a
        nominal grip on the seen object puts it)
    hand_pose, seen giver hand (or receiver_exchange_site) -> receiver_ds
        (or, with receiver.site_reach minimum_jerk, hand_pose -> receiver_site_reach)
        -> receiver_velocity_filter -> receiver_grasp_logic.twist_approach
    hand_pose, seen giver hand -> receiver_grasp_target -> receiver_grasp_logic
    gripper.force, gripper.width -> receiver_grasp_logic -> receiver_gripper_command
    receiver_grasp_logic.twist -> receiver_diff_ik -> desired_state

``receiver_hand_controller`` (a floating human hand, ``replay`` / ``scripted``): the recorded
(``receiver_replayed_hand``) or scripted (``receiver_scripted_hand``) hand plus the grasp
logic's pull -> ``receiver_hand_mount_reference`` -> desired_state (12), with the same
grasp logic and gripper command.

    receiver inputs: hand_pose (7), object_pose (7), gripper.force (1),
        gripper.width (1), wrist_wrench (6)
    receiver outputs: desired_state (14 arm / 12 mount), gripper.desired_state (4),
        joint_grasp (1), motion_scale (1), twist_command (6), load (1), phase (1)

Faults of ``scenario.faults`` are spliced into the controllers
(:func:`~handover_drake.scenario.faults.add_giver_faults`,
:func:`~handover_drake.scenario.faults.add_receiver_faults`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough

from handover_drake import geometry as geo
from handover_drake.data.loaders import RECEIVER_REPLAY_KEYS, read_hand_poses
from handover_drake.ds import GMRDynamicalSystem, PoseDS, load_model
from handover_drake.errors import ModelError, ScenarioError
from handover_drake.resources import default_model_path, resource_path
from handover_drake.scenario import station as st
from handover_drake.scenario.faults import (
    add_giver_faults,
    add_receiver_faults,
    receiver_pull_settings,
)
from handover_drake.systems import (
    AddDSVelocitySource,
    AddHandTarget,
    AddReceiverGraspLogic,
    AddReleaseLogic,
    AddVelocityFilter,
    AddWristLoadEstimator,
    FixedSiteTarget,
    GripperCommand,
    ReplayedHandTarget,
    ScriptedTarget,
)
from handover_drake.systems.coordinator import AddGiverCoordinator, ScaleProduct
from handover_drake.systems.giver_policies import AddGiverPolicy
from handover_drake.systems.gripper import ClosingAxisOffset
from handover_drake.systems.hand_mount import AddHandMountReference, mount_coordinates
from handover_drake.systems.ik import AddDifferentialIK
from handover_drake.systems.impedance import (
    AddImpedanceActuation,
    CartesianImpedanceController,
    control_model,
)
from handover_drake.systems.joint_grasp import AddJointGraspDetection, ExchangeTargetLatch
from handover_drake.systems.perception import (
    GIVER_CAMERA,
    RECEIVER_CAMERA,
    AddHandPerception,
    LatencySlowdown,
)
from handover_drake.systems.poses import PoseOffset, pose_from_vector, pose_vector
from handover_drake.systems.site_reach import AddMinimumJerkSiteReach

#: Sample period of the logs, s (also that of the receiver's wrist load, which is logged).
LOG_PERIOD = 0.01
#: Frame of the shipped KTH sample at which the taker's grip force passes 1 N (the
#: recorded grasp); the replay runs up to it and then holds, waiting for the robot.
KTH_GRASP_FRAME = 374


@dataclasses.dataclass
class Controller:
    """A built controller subdiagram, its systems by name and its arm's initial joints."""

    diagram: object
    systems: dict
    q0: np.ndarray


@dataclasses.dataclass(frozen=True)
class ArmConstants:
    """What a controller knows of its arm and gripper besides the station's ports."""

    X_W_base: RigidTransform
    gripper_mass: float  #: kg, the part the wrist weld carries
    gravity: np.ndarray  #: world, m/s²
    finger_open: np.ndarray  #: finger targets of an open grip, m
    finger_closed: np.ndarray  #: finger targets of a force-limited grip on the object, m
    object_half_width: float = 0.0  #: the object's half width between the fingers, m
    #: The fingers' position-control stiffness, N/m (0: unknown, no light hold).
    finger_stiffness: float = 0.0

    @classmethod
    def of(cls, station: st.Station, who: str) -> ArmConstants:
        """The constants of ``who`` (``giver`` / ``receiver``) of a station."""
        X = station.X_W_giver_base if who == "giver" else station.X_W_receiver_base
        gripper = station.giver_gripper if who == "giver" else station.receiver_gripper
        plant = station.plant
        gains = [plant.get_joint_actuator(i).get_controller_gains().p
                 for i in plant.GetJointActuatorIndices(gripper)]
        return cls(X, station.gripper_mass, station.gravity, station.finger_positions(False),
                   station.finger_positions(True), float(station.object_half_width),
                   float(min(gains)) if gains else 0.0)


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
    :func:`grasp_offset` expressed in the hand frames H of ``station``.
    """
    dy = -separation if giver else separation
    return RigidTransform(RotationMatrix.MakeYRotation(np.pi), [0.0, dy, 0.0])


def giver_hand_in_object(scenario) -> RigidTransform:
    """X_OH: the giver's hand frame H in the object's frame O for the scenario's nominal
    grip (``giver.grip_below_centre`` below the object's centre)."""
    X_GO = st.object_in_grasp(scenario.giver.grip_below_centre)
    return X_GO.inverse() @ st.GIVER_HAND_IN_GRASP


def load_pose_ds(model, scenario, speed_scale: float):
    """A PoseDS of a model path or object (default: the shipped default model)."""
    if model is None:
        path = default_model_path()
        if not Path(path).is_file():
            raise ModelError(
                f"the shipped default model {path} is missing; train one with "
                "`handover-drake train --preset default` or pass --model PATH"
            )
        model = load_model(path)
    elif not isinstance(model, GMRDynamicalSystem):
        model = load_model(model)
    return PoseDS(model, mirroring=scenario.mirroring, speed_scale=speed_scale)


def replay_poses(
    path: str | Path | None,
    X_W_exchange: RigidTransform,
    giver_direction,
    start_frame: int = 0,
    rotation_scale: float = 1.0,
):
    """The recorded taker's right hand placed in the world: ``(t, p (N, 3), Q (N, 4))``.

    The recording is cut to ``[start_frame, KTH_GRASP_FRAME]`` (its grasp) and placed by a yaw
    rotation (its giver-to-taker direction along ``giver_direction``'s horizontal part) and
    a translation (its grasp position at ``X_W_exchange``). The hand's orientation is the
    exchange orientation of ``X_W_exchange`` composed with the recorded rotation relative
    to the grasp frame (scaled by ``rotation_scale`` in angle), so the person's wrist turns
    are replayed on a robot-hand convention.
    """
    path = resource_path("kth_sample_hands.npz") if not path else Path(path)
    if not Path(path).is_file():
        raise ScenarioError(
            f"the recorded receiver {path} is missing; give receiver.replay_file "
            "(an npz with t, taker_p, taker_Q, giver_p)"
        )
    t, p, Q, pg = read_hand_poses(path, RECEIVER_REPLAY_KEYS).values()
    k = min(KTH_GRASP_FRAME, t.size - 1)
    if not 0 <= start_frame < k - 1:
        raise ScenarioError(
            f"receiver.replay_start_frame {start_frame} must lie in [0, {k - 2}] (the recorded "
            f"grasp is frame {k})"
        )
    sl = slice(start_frame, k + 1)
    t, p, Q, pg = t[sl], p[sl], Q[sl], pg[sl]
    Q = geo.make_sign_continuous(geo.as_unit_quaternions(Q, "taker_Q"))
    d_rec = p[0] - pg[0]
    d_world = np.asarray(giver_direction, float)
    yaw = np.arctan2(d_world[1], d_world[0]) - np.arctan2(d_rec[1], d_rec[0])
    R_yaw = RotationMatrix.MakeZRotation(yaw).matrix()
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


#: The giver's approach slows to 1 / (1 + h / this) of its DS speed while its view of the
#: receiver's hand is h seconds late (:class:`LatencySlowdown`), s. With 0.05 s a 0.15 s
#: latency quarters the giver's speed: the two hands then meet without the overshoot into
#: each other that chasing a late pose at full speed gives (up to 50 N on the object), and
#: the receiver's own late view of a slow giver is nearly right.
LATENCY_SLOWDOWN_TIME = 0.05


def _add_arm_ik(builder, s, X_W_base, q0, twist_port, who):
    """Differential IK of one arm on its own control plant: ``twist_port`` in, the arm's
    desired joint state out (exported as ``desired_state``)."""
    control_plant, control_grasp = st.add_control_arm(X_W_base)
    ik = AddDifferentialIK(
        builder, control_plant, control_grasp, s.control_period, q0, name=f"{who}_diff_ik",
        max_hand_speed=s.max_hand_speed, max_hand_rotation_speed=s.max_hand_rotation_speed,
        integration_step=s.plant.time_step,
        max_joint_acceleration=s.max_joint_acceleration or math.inf,
    )
    builder.Connect(twist_port, ik.GetInputPort("twist_command"))
    builder.ExportOutput(ik.GetOutputPort("state_desired"), "desired_state")
    return ik


def _add_gripper_command(builder, arm: ArmConstants, name, *, closing_speed, opening_speed,
                         time_step, initially_closed, free_closing_speed: float = 0.0,
                         contact_clearance: float = 0.0, light_hold: bool = False):
    # Two-speed closing (fast while clear of the object) when the object's width is known.
    two_speed = free_closing_speed > 0.0 and arm.object_half_width > 0.0
    system = builder.AddSystem(GripperCommand(
        arm.finger_open, arm.finger_closed, closing_speed=closing_speed,
        opening_speed=opening_speed, time_step=time_step, initially_closed=initially_closed,
        free_closing_speed=free_closing_speed if two_speed else None,
        contact_positions=np.full_like(arm.finger_open, arm.object_half_width
                                       + contact_clearance) if two_speed else None,
        finger_stiffness=arm.finger_stiffness if light_hold else None,
    ))
    system.set_name(name)
    if light_hold:  # the fingers' own sensing: the light hold squeezes from where they are
        builder.ExportInput(system.GetInputPort("finger_state"), "gripper.state")
    builder.ExportOutput(system.GetOutputPort("desired_state"), "gripper.desired_state")
    return system


def MakeGiverController(scenario, pose_ds, arm: ArmConstants, *,
                       speed_scale_input: bool = False,
                       joint_grasp_input: bool = False) -> Controller:
    """The giver's controller diagram ``giver_controller`` (ports: module docstring).

    With ``speed_scale_input`` the diagram also exports an input ``speed_scale`` (1, in
    [0, 1]) multiplied into the DS's speed scale: a hardware watchdog's way to decelerate
    and hold the giver (:mod:`handover_drake.hardware`). With ``joint_grasp_input`` the
    joint-grasp cue comes from an exported input ``joint_grasp`` (1) instead of the
    controller's own :class:`JointGraspDetection` (the hardware mode's perceived cue).
    """
    s = scenario
    dt, ts = s.control_period, s.sensing_period
    builder = DiagramBuilder()
    fixed = s.target_case == "fixed"
    q0 = np.radians(s.giver.q0_deg)
    # Moving and mixed cases: the DS target is the receiver's hand composed with the grasp
    # offset; fixed case: the exchange site itself (the giver's hand pose there).
    # The giver's twist source: the pose DS, or a rival policy of ``giver.policy`` with the
    # same ports (systems.giver_policies).
    giver_ds = AddGiverPolicy(
        builder, s.giver.policy, pose_ds, dt,
        None if fixed else hand_target_offset(s.grasp_separation, True), name="giver_ds",
    )
    builder.ExportInput(giver_ds.GetInputPort("hand_pose"), "hand_pose")
    systems: dict = {}
    if fixed:
        site = AddHandTarget(
            builder, FixedSiteTarget(st.pose_from_config(s.exchange_site.xyz,
                                                         s.exchange_site.rpy_deg)),
            "giver_exchange_site",
        )
        builder.Connect(site.GetOutputPort("pose"), giver_ds.GetInputPort("target_pose"))
        systems["giver_exchange_site"] = site
    giver_filter = AddVelocityFilter(
        builder, dt, s.velocity_filter_time_constant, "giver_velocity_filter"
    )
    builder.Connect(giver_ds.GetOutputPort("twist"), giver_filter.GetInputPort("twist_desired"))
    giver_ik = _add_arm_ik(builder, s, arm.X_W_base, q0,
                           giver_filter.GetOutputPort("twist_command"), "giver")
    giver_load = AddWristLoadEstimator(
        builder, None, gripper_mass=arm.gripper_mass, gravity=arm.gravity,
        time_constant=s.release.load_time_constant, time_step=ts, name="giver_wrist_load",
    )
    builder.ExportInput(giver_load.GetInputPort("wrist_wrench"), "wrist_wrench")
    release = AddReleaseLogic(
        builder, giver_load, ts, name="release_logic", **s.release.machine_parameters()
    )
    gate = AddGiverCoordinator(builder, "giver_coordinator")
    for name in ("motion_scale", "retract", "grip"):
        builder.Connect(release.GetOutputPort(name), gate.GetInputPort(name))
    # The giver approaches more slowly when its view of the receiver's hand is late.
    slowdown = builder.AddNamedSystem(
        "giver_latency_slowdown", LatencySlowdown(dt, LATENCY_SLOWDOWN_TIME))
    late = builder.AddNamedSystem("giver_latency_speed", ScaleProduct())
    builder.Connect(gate.GetOutputPort("speed_scale"), late.GetInputPort("a"))
    builder.Connect(slowdown.GetOutputPort("scale"), late.GetInputPort("b"))
    systems["giver_latency_slowdown"] = slowdown
    if speed_scale_input:
        product = builder.AddNamedSystem("giver_speed_scale", ScaleProduct())
        builder.Connect(late.GetOutputPort("product"), product.GetInputPort("a"))
        builder.ExportInput(product.GetInputPort("b"), "speed_scale")
        builder.Connect(product.GetOutputPort("product"), giver_ds.GetInputPort("speed_scale"))
    else:
        builder.Connect(late.GetOutputPort("product"), giver_ds.GetInputPort("speed_scale"))
    builder.Connect(gate.GetOutputPort("retract"), giver_ik.GetInputPort("retract"))
    giver_gripper = _add_gripper_command(
        builder, arm, "giver_gripper_command", closing_speed=s.giver.finger_closing_speed,
        opening_speed=s.giver.finger_opening_speed, time_step=dt, initially_closed=True,
        light_hold=s.release.loosen_time > 0.0 and arm.finger_stiffness > 0.0,
    )
    builder.Connect(release.GetOutputPort("grip"), giver_gripper.GetInputPort("grip"))
    if giver_gripper.HasInputPort("hold_force"):
        builder.Connect(release.GetOutputPort("hold_force"),
                        giver_gripper.GetInputPort("hold_force"))
    # What the giver sees of the receiver: its hand through a camera (the paper's vision),
    # and from that and its own wrist, its joint-grasp cue.
    f = s.faults
    camera = AddHandPerception(builder, None, dt, "giver_camera", f.perception, seed=f.seed,
                               stream=GIVER_CAMERA)
    builder.ExportInput(camera.GetInputPort("pose"), "receiver_hand_pose")
    builder.Connect(camera.GetOutputPort("age"), slowdown.GetInputPort("age"))
    if joint_grasp_input:
        cue = builder.AddNamedSystem("giver_joint_grasp", PassThrough(1))
        builder.ExportInput(cue.get_input_port(), "joint_grasp")
        cue_out = cue.get_output_port()
    else:
        cue = AddJointGraspDetection(
            builder, ts, "giver_joint_grasp", X_HR=hand_target_offset(s.grasp_separation, False),
            inertial_mass=arm.gripper_mass + st.held_mass(s), gravity=arm.gravity,
            **s.release.joint_grasp_parameters(),
        )
        builder.ConnectInput("hand_pose", cue.GetInputPort("hand_pose"))
        builder.Connect(camera.GetOutputPort("pose"), cue.GetInputPort("other_hand_pose"))
        builder.Connect(camera.GetOutputPort("tracking"), cue.GetInputPort("tracking"))
        builder.ConnectInput("wrist_wrench", cue.GetInputPort("wrist_wrench"))
        builder.Connect(cue.GetOutputPort("settled"), release.GetInputPort("settled"))
        cue_out = cue.GetOutputPort("joint_grasp")
    builder.Connect(cue_out, release.GetInputPort("joint_grasp"))
    builder.Connect(cue_out, gate.GetInputPort("joint_grasp"))
    faults = add_giver_faults(builder, s, giver_load=giver_load, release=release,
                              giver_ds=giver_ds)
    if not fixed:
        latch = builder.AddNamedSystem("giver_exchange_target", ExchangeTargetLatch(
            hand_target_offset(s.grasp_separation, True), dt,
            s.release.exchange_adaptation_time))
        builder.Connect(camera.GetOutputPort("pose"), latch.GetInputPort("other_hand_pose"))
        builder.ConnectInput("hand_pose", latch.GetInputPort("hand_pose"))
        builder.Connect(cue_out, latch.GetInputPort("joint_grasp"))
        builder.Connect(latch.GetOutputPort("target_pose"), giver_ds.GetInputPort("target_pose"))
        systems["giver_exchange_target"] = latch
    builder.ExportOutput(cue_out, "joint_grasp")
    builder.ExportOutput(giver_filter.GetOutputPort("twist_command"), "twist_command")
    builder.ExportOutput(giver_load.GetOutputPort("load"), "load")
    builder.ExportOutput(release.GetOutputPort("phase"), "release_phase")
    # The state vectors the logs read (copies of the discrete states, no Python).
    builder.ExportOutput(giver_load.GetOutputPort("state"), "load_state")
    builder.ExportOutput(release.GetOutputPort("state"), "release_state")
    diagram = builder.Build()
    diagram.set_name("giver_controller")
    systems.update(faults)
    systems.update(
        giver_ds=giver_ds, giver_filter=giver_filter, giver_ik=giver_ik, giver_load=giver_load,
        release=release, giver_coordinator=gate, giver_gripper=giver_gripper,
        giver_camera=camera, giver_joint_grasp=cue,
    )
    return Controller(diagram, systems, q0)


def MakeReceiverController(scenario, pose_ds, arm: ArmConstants) -> Controller:
    """The receiver's controller of ``scenario``: :func:`MakeArmReceiverController` for an
    arm (``arm_ds``, ``fixed_site``), :func:`MakeHandReceiverController` for a floating
    human hand (``replay``, ``scripted``); both have the same ports."""
    if scenario.receiver.behaviour in ("arm_ds", "fixed_site"):
        return MakeArmReceiverController(scenario, pose_ds, arm)
    return MakeHandReceiverController(scenario, pose_ds, arm)


def MakeArmReceiverController(scenario, pose_ds, arm: ArmConstants) -> Controller:
    """An arm receiver's controller diagram ``receiver_controller`` (ports: module
    docstring): the DS, its filter and the grasp logic's twist drive the arm's IK."""
    return _make_receiver_controller(scenario, pose_ds, arm, is_arm=True)


def MakeHandReceiverController(scenario, pose_ds, arm: ArmConstants) -> Controller:
    """A floating human hand's controller diagram ``receiver_hand_controller`` (ports:
    module docstring): a recorded or scripted hand plus the grasp logic's pull drive the
    hand mount; the grasp logic and gripper command are an arm receiver's."""
    return _make_receiver_controller(scenario, pose_ds, arm, is_arm=False)


def _make_receiver_controller(scenario, pose_ds, arm: ArmConstants, is_arm: bool):
    s = scenario
    if is_arm != (s.receiver.behaviour in ("arm_ds", "fixed_site")):
        raise ScenarioError(
            f"receiver.behaviour {s.receiver.behaviour!r} needs the "
            f"{'hand' if is_arm else 'arm'} receiver's controller"
        )
    dt = s.control_period
    builder = DiagramBuilder()
    receiver_offset = hand_target_offset(s.grasp_separation, giver=False)
    X_W_site_hand = st.pose_from_config(s.exchange_site.xyz, s.exchange_site.rpy_deg)
    systems: dict = {}
    receiver_ds = AddDSVelocitySource(builder, pose_ds, receiver_offset, name="receiver_ds")
    builder.ExportInput(receiver_ds.GetInputPort("hand_pose"), "hand_pose")
    # What the receiver's fingers wait for: the giver's hand (with the grasp offset) within
    # reach; for every behaviour, also a receiver parked at a fixed site.
    grasp_target = AddDSVelocitySource(
        builder, pose_ds, receiver_offset, name="receiver_grasp_target"
    )
    builder.ConnectInput("hand_pose", grasp_target.GetInputPort("hand_pose"))
    # The receiver looks at the object it is to take, through its own camera, and reaches
    # for its free part: the giver's hand as a nominal grip on the seen object puts it. (Aimed
    # at the giver's hand itself, a receiver closed 1.5-3 cm short of an object that a
    # finger had knocked deeper into the giver's grip, and missed or dropped it.)
    f = s.faults
    camera = AddHandPerception(builder, None, dt, "receiver_camera", f.perception, seed=f.seed,
                               stream=RECEIVER_CAMERA)
    builder.ExportInput(camera.GetInputPort("pose"), "object_pose")
    seen_hand = builder.AddNamedSystem("receiver_seen_giver_hand",
                                       PoseOffset(giver_hand_in_object(s)))
    builder.Connect(camera.GetOutputPort("pose"), seen_hand.GetInputPort("pose"))
    builder.Connect(seen_hand.GetOutputPort("pose"), grasp_target.GetInputPort("target_pose"))
    systems.update(receiver_camera=camera, receiver_seen_giver_hand=seen_hand)
    if s.receiver.behaviour == "fixed_site":
        rsite = AddHandTarget(builder, FixedSiteTarget(X_W_site_hand), "receiver_exchange_site")
        builder.Connect(rsite.GetOutputPort("pose"), receiver_ds.GetInputPort("target_pose"))
        systems["receiver_exchange_site"] = rsite
    else:
        builder.Connect(seen_hand.GetOutputPort("pose"), receiver_ds.GetInputPort("target_pose"))
    pulls, pull_speed = receiver_pull_settings(s)
    grasp_logic = AddReceiverGraspLogic(
        builder, dt, name="receiver_grasp_logic",
        **s.receiver.grasp_parameters(pulls=pulls, pull_speed=pull_speed),
    )
    builder.ConnectInput("hand_pose", grasp_logic.GetInputPort("hand_pose"))
    builder.ExportInput(grasp_logic.GetInputPort("finger_force"), "gripper.force")
    builder.ExportInput(grasp_logic.GetInputPort("finger_width"), "gripper.width")
    receiver_gripper = _add_gripper_command(
        builder, arm, "receiver_gripper_command", closing_speed=s.receiver.finger_closing_speed,
        opening_speed=s.receiver.finger_opening_speed, time_step=dt, initially_closed=False,
        free_closing_speed=s.receiver.finger_free_closing_speed,
        contact_clearance=s.receiver.finger_contact_clearance,
    )
    builder.Connect(grasp_logic.GetOutputPort("grip"), receiver_gripper.GetInputPort("grip"))
    if receiver_gripper.HasInputPort("object_offset"):
        # The fingers slow before the object where the receiver sees it (its camera's view of
        # the giver's hand): the object's axis is at the grasp target's origin, and the
        # closing axis (the grasp frame's y, toward the first finger) is the hand frame's x.
        seen = builder.AddNamedSystem("receiver_closing_axis_offset", ClosingAxisOffset())
        builder.ConnectInput("hand_pose", seen.GetInputPort("hand_pose"))
        builder.Connect(grasp_target.GetOutputPort("target"), seen.GetInputPort("centred_pose"))
        builder.Connect(seen.GetOutputPort("offset"),
                        receiver_gripper.GetInputPort("object_offset"))
        systems["receiver_closing_axis_offset"] = seen
    builder.Connect(grasp_target.GetOutputPort("target"), grasp_logic.GetInputPort("target_pose"))
    receiver_load = AddWristLoadEstimator(
        builder, None, gripper_mass=arm.gripper_mass, gravity=arm.gravity,
        time_constant=s.release.load_time_constant, time_step=LOG_PERIOD,
        name="receiver_wrist_load",
    )
    builder.ExportInput(receiver_load.GetInputPort("wrist_wrench"), "wrist_wrench")
    receiver_ik = None
    if is_arm:
        q0 = np.radians(s.receiver.q0_deg)
        # The approach twist is filtered (a smooth start from rest); once the receiver closes
        # its fingers it stops at once and only its pull remains (grasp logic ``twist``).
        receiver_filter = AddVelocityFilter(
            builder, dt, s.velocity_filter_time_constant, "receiver_velocity_filter"
        )
        approach_source = receiver_ds
        if s.receiver.behaviour == "fixed_site" and s.receiver.site_reach == "minimum_jerk":
            # Cases 2-3: the receiver reaches its site as the default model's demonstration
            # of that reach does (minimum jerk, the demonstrations' speed law), irrespective
            # of the giver; README, "The approach".
            r = s.receiver
            approach_source = AddMinimumJerkSiteReach(
                builder, pose_vector(X_W_site_hand @ receiver_offset), dt,
                name="receiver_site_reach",
                duration=r.site_reach_duration if r.site_reach_duration > 0 else None,
                speed_scale=r.speed_scale,
            )
            builder.ConnectInput("hand_pose", approach_source.GetInputPort("hand_pose"))
            systems["receiver_site_reach"] = approach_source
        builder.Connect(
            approach_source.GetOutputPort("twist"), receiver_filter.GetInputPort("twist_desired")
        )
        builder.Connect(
            receiver_filter.GetOutputPort("twist_command"),
            grasp_logic.GetInputPort("twist_approach"),
        )
        receiver_ik = _add_arm_ik(builder, s, arm.X_W_base, q0,
                                  grasp_logic.GetOutputPort("twist"), "receiver")
        # The compliant arm: Cartesian impedance around the IK's reference, stiff in free
        # motion, soft once it holds the object, gravity compensated here.
        r = s.receiver
        model, frame = control_model(arm.X_W_base, st.FLANGE_TO_GRASP, arm.finger_open)
        impedance = builder.AddNamedSystem("receiver_impedance", CartesianImpedanceController(
            model, frame, [r.stiffness] * 3 + [r.rotation_stiffness] * 3,
            damping_ratio=r.damping_ratio,
            nullspace_stiffness=np.full(7, 5.0), nullspace_damping=np.full(7, 1.0),
            free_stiffness=[r.free_stiffness] * 3 + [r.free_rotation_stiffness] * 3,
            update_period=s.impedance_period, plant_damping=r.joint_damping,
        ))
        builder.ExportInput(impedance.GetInputPort("state"), "state_estimated")
        builder.Connect(receiver_ik.GetOutputPort("state_desired"),
                        impedance.GetInputPort("state_desired"))
        builder.Connect(grasp_logic.GetOutputPort("joint_grasp"),
                        impedance.GetInputPort("holding"))
        if s.impedance_period > 0:
            # The affine law between linearisations evaluated by C++ systems at every
            # plant step (systems.impedance.AddImpedanceActuation).
            states, torques = AddImpedanceActuation(builder, impedance, "receiver_impedance")
            builder.ConnectInput("state_estimated", states.get_input_port(0))
            builder.Connect(receiver_ik.GetOutputPort("state_desired"),
                            states.get_input_port(1))
            builder.ExportOutput(torques.get_output_port(), "feedforward_torque")
        else:
            builder.ExportOutput(impedance.GetOutputPort("actuation"), "feedforward_torque")
        builder.Connect(grasp_logic.GetOutputPort("retract"), receiver_ik.GetInputPort("retract"))
        systems.update(receiver_filter=receiver_filter, receiver_ik=receiver_ik,
                       receiver_impedance=impedance)
        builder.ExportOutput(grasp_logic.GetOutputPort("twist"), "twist_command")
    else:
        source = _add_human_hand(builder, s, arm)
        builder.Connect(
            grasp_logic.GetOutputPort("pull_offset"), source.GetInputPort("displacement")
        )
        mount = AddHandMountReference(builder, "receiver_hand_mount_reference")
        builder.Connect(source.GetOutputPort("pose"), mount.GetInputPort("pose"))
        builder.Connect(source.GetOutputPort("twist"), mount.GetInputPort("twist"))
        builder.ExportOutput(mount.GetOutputPort("state_desired"), "desired_state")
        builder.ExportOutput(source.GetOutputPort("twist"), "twist_command")
        systems.update(receiver_hand_source=source, receiver_mount=mount)
        q0 = mount_coordinates(pose_from_vector(source.pose_at(0.0)))
    # a start-delay fault holds whatever drives the approach (its speed_scale input)
    faults = add_receiver_faults(
        builder, s, grasp_logic=grasp_logic, receiver_gripper=receiver_gripper,
        receiver_ds=systems.get("receiver_site_reach", receiver_ds), receiver_ik=receiver_ik,
    )
    for name in ("joint_grasp", "motion_scale", "phase"):
        builder.ExportOutput(grasp_logic.GetOutputPort(name), name)
    builder.ExportOutput(receiver_load.GetOutputPort("load"), "load")
    builder.ExportOutput(receiver_load.GetOutputPort("state"), "load_state")
    builder.ExportOutput(grasp_logic.GetOutputPort("state"), "grasp_state")
    diagram = builder.Build()
    diagram.set_name("receiver_controller" if is_arm else "receiver_hand_controller")
    systems.update(faults)
    systems.update(
        receiver_ds=receiver_ds, receiver_grasp_target=grasp_target, grasp_logic=grasp_logic,
        receiver_gripper=receiver_gripper, receiver_load=receiver_load,
    )
    return Controller(diagram, systems, np.asarray(q0, float))


def _add_human_hand(builder, s, arm: ArmConstants):
    """The recorded (``replay``) or scripted (``scripted``) receiver's hand: its grasp frame's
    pose and twist (a pose-driven hand: the mount carries the grasp frame)."""
    X_W_site_hand = st.pose_from_config(s.exchange_site.xyz, s.exchange_site.rpy_deg)
    if s.receiver.behaviour == "replay":
        X_W_exchange = (  # the receiver's grasp frame at the exchange
            X_W_site_hand @ st.GIVER_HAND_IN_GRASP.inverse() @ grasp_offset(s.grasp_separation)
        )
        X_W_giver_base = st.pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
        t, p, Q = replay_poses(
            s.receiver.replay_file, X_W_exchange,
            arm.X_W_base.translation() - X_W_giver_base.translation(),
            s.receiver.replay_start_frame, s.receiver.replay_rotation_scale,
        )
        hand = ReplayedHandTarget(t, p, Q, time_scale=s.receiver.replay_speed,
                                  smoothing_window=9)
        return AddHandTarget(builder, hand, "receiver_replayed_hand")
    to_grasp = st.RECEIVER_HAND_IN_GRASP.inverse()
    changes = [
        (float(ti), st.pose_from_config(pc.xyz, pc.rpy_deg) @ to_grasp)
        for ti, pc in zip(s.receiver.scripted_times, s.receiver.scripted_poses, strict=True)
    ]
    if not changes:
        raise ScenarioError("a scripted receiver needs receiver.scripted_poses and _times")
    return AddHandTarget(builder, ScriptedTarget(changes, 0.4), "receiver_scripted_hand")
