"""The giver's controller subdiagram ``giver_controller`` (the robot, sections 5-7).

It never reads the station's plant: its inputs are the station's exported ports (or a
hardware station's, which has the same) and its constants (:class:`ArmConstants`) are
numbers::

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

Inputs (declared in :attr:`GiverController.inputs`): ``hand_pose`` (7),
``receiver_hand_pose`` (7; what its camera looks at), ``wrist_wrench`` (6), ``gripper.state``
(4; the fingers' own positions and rates, with the light hold), and for the hardware mode
``joint_grasp`` (1) and ``speed_scale`` (1). Outputs: ``desired_state`` (14),
``gripper.desired_state`` (4), ``joint_grasp`` (1), ``twist_command`` (6), ``load`` (1),
``release_phase`` (1), ``load_state``, ``release_state`` (the logged state vectors),
``perceived_receiver_hand_pose`` (7), ``_tracking`` (1), ``_age`` (1, s): its camera's view,
for the logs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import PassThrough

from handover_drake.scenario.controller_parts import (
    AddArmDifferentialIK,
    AddArmGripperCommand,
    ArmConstants,
)
from handover_drake.scenario.fault_injection import GiverFaults, add_giver_faults
from handover_drake.scenario.frames import hand_target_offset, pose_from_config
from handover_drake.scenario.objects import held_mass
from handover_drake.scenario.wiring import ControllerInputs
from handover_drake.systems import (
    AddHandTarget,
    AddReleaseLogic,
    AddVelocityFilter,
    AddWristLoadEstimator,
    DSVelocitySource,
    FixedSiteTarget,
    GripperCommand,
    ReleaseLogic,
    VelocityFilter,
    WristLoadEstimator,
)
from handover_drake.systems.coordinator import AddGiverCoordinator, GiverCoordinator, ScaleProduct
from handover_drake.systems.giver_policies import AddGiverPolicy
from handover_drake.systems.ik import DifferentialIK
from handover_drake.systems.joint_grasp import (
    AddJointGraspDetection,
    ExchangeTargetLatch,
    JointGraspParameters,
)
from handover_drake.systems.perception import (
    GIVER_CAMERA,
    AddHandPerception,
    HandPerception,
    LatencySlowdown,
)
from handover_drake.systems.release import ReleaseParameters

#: The giver's approach slows to 1 / (1 + h / this) of its DS speed while its view of the
#: receiver's hand is h seconds late (:class:`LatencySlowdown`), s: a late view makes the
#: giver chase where the hand was, so it approaches slowly enough for the two hands to
#: meet without running into each other.
LATENCY_SLOWDOWN_TIME = 0.05


@dataclasses.dataclass
class GiverController:
    """The built ``giver_controller`` diagram, its declared inputs and its systems."""

    diagram: Diagram
    q0: np.ndarray  #: the arm's initial joint positions, rad
    inputs: ControllerInputs
    ds: DSVelocitySource  #: or a rival policy's PolicyVelocitySource (the same ports)
    velocity_filter: VelocityFilter
    ik: DifferentialIK
    load_estimator: WristLoadEstimator
    release: ReleaseLogic
    coordinator: GiverCoordinator
    gripper: GripperCommand
    camera: HandPerception
    latency_slowdown: LatencySlowdown
    #: The joint-grasp cue: the giver's own detection, or the hardware's input pass-through.
    joint_grasp: object
    #: Moving and mixed cases: the DS target that settles on the joint grasp; fixed: None.
    exchange_target: ExchangeTargetLatch | None
    #: Fixed case: the exchange site the giver goes to; otherwise None.
    exchange_site: FixedSiteTarget | None
    faults: GiverFaults


def MakeGiverController(scenario, pose_ds, arm: ArmConstants, *,
                        speed_scale_input: bool = False,
                        joint_grasp_input: bool = False) -> GiverController:
    """The giver's controller diagram ``giver_controller`` (ports: module docstring).

    With ``speed_scale_input`` the diagram also exports an input ``speed_scale`` (1, in
    [0, 1]) multiplied into the DS's speed scale: a hardware watchdog's way to decelerate
    and hold the giver (:mod:`handover_drake.hardware`). With ``joint_grasp_input`` the
    joint-grasp cue comes from an exported input ``joint_grasp`` (1) instead of the
    controller's own :class:`JointGraspDetection` (the hardware mode's perceived cue).
    """
    s = scenario
    builder = DiagramBuilder()
    fixed = s.target_case == "fixed"
    q0 = np.radians(s.giver.q0_deg)
    # Moving and mixed cases: the DS target is the receiver's hand composed with the grasp
    # offset; fixed case: the exchange site itself (the giver's hand pose there). The twist
    # source is the pose DS, or a rival policy of ``giver.policy`` with the same ports
    # (systems.giver_policies).
    giver_ds = AddGiverPolicy(
        builder, s.giver.policy, pose_ds, s.control_period,
        None if fixed else hand_target_offset(s.grasp_separation, True), name="giver_ds",
    )
    builder.ExportInput(giver_ds.GetInputPort("hand_pose"), "hand_pose")
    site = None
    if fixed:
        site = AddHandTarget(
            builder, FixedSiteTarget(pose_from_config(s.exchange_site.xyz,
                                                      s.exchange_site.rpy_deg)),
            "giver_exchange_site",
        )
        builder.Connect(site.GetOutputPort("pose"), giver_ds.GetInputPort("target_pose"))
    velocity_filter = AddVelocityFilter(
        builder, s.control_period, s.velocity_filter_time_constant, "giver_velocity_filter"
    )
    builder.Connect(giver_ds.GetOutputPort("twist"),
                    velocity_filter.GetInputPort("twist_desired"))
    ik = AddArmDifferentialIK(builder, s, arm.X_W_base, q0,
                              velocity_filter.GetOutputPort("twist_command"), "giver")
    load_estimator = AddWristLoadEstimator(
        builder, None, gripper_mass=arm.gripper_mass, gravity=arm.gravity,
        time_constant=s.release.load_time_constant, time_step=s.sensing_period,
        name="giver_wrist_load",
    )
    builder.ExportInput(load_estimator.GetInputPort("wrist_wrench"), "wrist_wrench")
    release = AddReleaseLogic(
        builder, load_estimator, s.sensing_period,
        ReleaseParameters(**s.release.machine_parameters()), name="release_logic",
    )
    coordinator = AddGiverCoordinator(builder, "giver_coordinator")
    for name in ("motion_scale", "retract", "grip"):
        builder.Connect(release.GetOutputPort(name), coordinator.GetInputPort(name))
    slowdown = _add_speed_scale(builder, s, coordinator, giver_ds, speed_scale_input)
    builder.Connect(coordinator.GetOutputPort("retract"), ik.GetInputPort("retract"))
    gripper = _add_giver_gripper(builder, s, arm, release)
    camera, cue_out, cue = _add_joint_grasp_cue(builder, s, arm, release, joint_grasp_input)
    builder.Connect(camera.GetOutputPort("age"), slowdown.GetInputPort("age"))
    builder.Connect(cue_out, release.GetInputPort("joint_grasp"))
    builder.Connect(cue_out, coordinator.GetInputPort("joint_grasp"))
    faults = add_giver_faults(builder, s, giver_load=load_estimator, release=release)
    latch = None
    if not fixed:
        latch = builder.AddNamedSystem("giver_exchange_target", ExchangeTargetLatch(
            hand_target_offset(s.grasp_separation, True), s.control_period,
            s.release.exchange_adaptation_time))
        builder.Connect(camera.GetOutputPort("pose"), latch.GetInputPort("other_hand_pose"))
        builder.ConnectInput("hand_pose", latch.GetInputPort("hand_pose"))
        builder.Connect(cue_out, latch.GetInputPort("joint_grasp"))
        builder.Connect(latch.GetOutputPort("target_pose"), giver_ds.GetInputPort("target_pose"))
    builder.ExportOutput(cue_out, "joint_grasp")
    for name in ("pose", "tracking", "age"):  # what the giver sees, for the logs
        builder.ExportOutput(camera.GetOutputPort(name), f"perceived_receiver_hand_{name}")
    builder.ExportOutput(velocity_filter.GetOutputPort("twist_command"), "twist_command")
    builder.ExportOutput(load_estimator.GetOutputPort("load"), "load")
    builder.ExportOutput(release.GetOutputPort("phase"), "release_phase")
    # The state vectors the logs read (copies of the discrete states, no Python).
    builder.ExportOutput(load_estimator.GetOutputPort("state"), "load_state")
    builder.ExportOutput(release.GetOutputPort("state"), "release_state")
    diagram = builder.Build()
    diagram.set_name("giver_controller")
    required = ["hand_pose", "receiver_hand_pose", "wrist_wrench"]
    required += ["gripper.state"] if diagram.HasInputPort("gripper.state") else []
    required += ["joint_grasp"] if joint_grasp_input else []
    required += ["speed_scale"] if speed_scale_input else []
    inputs = ControllerInputs(tuple(required))
    inputs.check_against(diagram)
    return GiverController(
        diagram=diagram, q0=q0, inputs=inputs, ds=giver_ds, velocity_filter=velocity_filter,
        ik=ik, load_estimator=load_estimator, release=release, coordinator=coordinator,
        gripper=gripper, camera=camera, latency_slowdown=slowdown, joint_grasp=cue,
        exchange_target=latch, exchange_site=site, faults=faults,
    )


def _add_speed_scale(builder, s, coordinator, giver_ds, speed_scale_input: bool):
    """The DS's speed scale: the coordinator's (decelerate after the release) times the
    latency slowdown (a late view of the receiver's hand), times the hardware's
    ``speed_scale`` input when exported. Returns the slowdown (its ``age`` input is the
    camera's)."""
    slowdown = builder.AddNamedSystem(
        "giver_latency_slowdown", LatencySlowdown(s.control_period, LATENCY_SLOWDOWN_TIME))
    late = builder.AddNamedSystem("giver_latency_speed", ScaleProduct())
    builder.Connect(coordinator.GetOutputPort("speed_scale"), late.GetInputPort("a"))
    builder.Connect(slowdown.GetOutputPort("scale"), late.GetInputPort("b"))
    speed = late
    if speed_scale_input:
        speed = builder.AddNamedSystem("giver_speed_scale", ScaleProduct())
        builder.Connect(late.GetOutputPort("product"), speed.GetInputPort("a"))
        builder.ExportInput(speed.GetInputPort("b"), "speed_scale")
    builder.Connect(speed.GetOutputPort("product"), giver_ds.GetInputPort("speed_scale"))
    return slowdown


def _add_giver_gripper(builder, s, arm: ArmConstants, release) -> GripperCommand:
    """The giver's gripper command, driven by the release logic (grip and light hold)."""
    gripper = AddArmGripperCommand(
        builder, arm, "giver_gripper_command", closing_speed=s.giver.finger_closing_speed,
        opening_speed=s.giver.finger_opening_speed, time_step=s.control_period,
        initially_closed=True,
        light_hold=s.release.loosen_time > 0.0 and arm.finger_stiffness > 0.0,
    )
    builder.Connect(release.GetOutputPort("grip"), gripper.GetInputPort("grip"))
    if gripper.HasInputPort("hold_force"):
        builder.Connect(release.GetOutputPort("hold_force"), gripper.GetInputPort("hold_force"))
    return gripper


def _add_joint_grasp_cue(builder, s, arm: ArmConstants, release, from_input: bool):
    """What the giver sees of the receiver: its hand through a camera (the paper's vision),
    and from that and its own wrist, its joint-grasp cue (or, ``from_input``, the cue of
    an exported input). Returns ``(camera, cue output port, cue system)``."""
    f = s.faults
    camera = AddHandPerception(builder, None, s.control_period, "giver_camera", f.perception,
                               seed=f.seed, stream=GIVER_CAMERA)
    builder.ExportInput(camera.GetInputPort("pose"), "receiver_hand_pose")
    if from_input:
        cue = builder.AddNamedSystem("giver_joint_grasp", PassThrough(1))
        builder.ExportInput(cue.get_input_port(), "joint_grasp")
        return camera, cue.get_output_port(), cue
    cue = AddJointGraspDetection(
        builder, s.sensing_period, JointGraspParameters(**s.release.joint_grasp_parameters()),
        hand_target_offset(s.grasp_separation, False),
        inertial_mass=arm.gripper_mass + held_mass(s), gravity=arm.gravity,
        name="giver_joint_grasp",
    )
    builder.ConnectInput("hand_pose", cue.GetInputPort("hand_pose"))
    builder.Connect(camera.GetOutputPort("pose"), cue.GetInputPort("other_hand_pose"))
    builder.Connect(camera.GetOutputPort("tracking"), cue.GetInputPort("tracking"))
    builder.ConnectInput("wrist_wrench", cue.GetInputPort("wrist_wrench"))
    builder.Connect(cue.GetOutputPort("settled"), release.GetInputPort("settled"))
    return camera, cue.GetOutputPort("joint_grasp"), cue
