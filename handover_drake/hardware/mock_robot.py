"""The mock robot: a Drake simulation of the giver's arm, gripper, the object and the person,
speaking the real robot's LCM messages (like Drake's mock manipulation station).

- The arm (the package's LWR4+ model) is driven by Drake's ``SimIiwaDriver`` in position
  mode: inverse dynamics on a controller plant of the arm with the gripper as a lumped tool
  load, i.e. gravity is compensated by the driver, not switched off. The model's
  plant-internal PD gains (``drake:controller_gains``) are removed first: with them and an
  unconnected desired-state port, the discrete (SAP) plant ignores the actuation input and the
  arm falls. It reads ``IIWA_COMMAND`` (``lcmt_iiwa_command``, joint positions) and publishes
  ``IIWA_STATUS`` (``lcmt_iiwa_status``) every 5 ms with the measured joints and the external
  joint torques (the generalized contact forces on the arm, low-pass filtered by the driver:
  the gripper's own weight is part of the driver's model, the held object's is external).
- With an F/T channel (``ft_channel``), a wrist force/torque sensor at the flange (or at
  ``X_FS`` in it) publishes ``lcmt_force_torque`` every 5 ms: the plant's reaction wrench at
  the flange-gripper weld (what the arm applies to the gripper, the simulated station's own
  wrist sensor) as the reading of the tool on the sensor
  (:func:`~handover_drake.hardware.systems.ft_reading_from_wrench`).
- The gripper reads ``SCHUNK_WSG_COMMAND`` (a width) and publishes ``SCHUNK_WSG_STATUS``
  (width, speed, finger force) every 10 ms; its fingers are held by the plant's PD, whose
  effort limit (40 N) makes the force-limited grip.
- The person: a floating hand (the simulation's replayed-receiver mount) that follows the
  receiver's hand pose on the motion-capture channel (``HANDOVER_MOCAP``, through the same
  calibration the controller uses), closes once the robot's hand is within reach and then
  pulls the object up, as :class:`~handover_drake.systems.ReceiverGraspLogic` does in
  simulation. The pull is the simulated person's own: the recorded hand on the mocap channel
  stops at its grasp.

The outcome is judged from this simulation's state (:func:`handover_outcome`): where the
object is, who grips it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import (
    IiwaCommandReceiver,
    IiwaControlMode,
    IiwaDriver,
    IiwaStatusSender,
    SchunkWsgCommandReceiver,
    SchunkWsgStatusSender,
    SimIiwaDriver,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import LogVectorOutput

from handover_drake.hardware import channels as ch
from handover_drake.hardware.lcmtypes import mocap_frame_t
from handover_drake.hardware.mock_mocap import replay_hand_poses
from handover_drake.hardware.systems import (
    FingerStateToWsgState,
    MocapHandPose,
    WristWrenchToForceTorque,
    WsgWidthToFingerTargets,
)
from handover_drake.scenario.controller_parts import load_pose_ds
from handover_drake.scenario.faults import receiver_pull_settings
from handover_drake.scenario.frames import (
    GIVER_HAND_IN_GRASP,
    RECEIVER_HAND_IN_GRASP,
    hand_target_offset,
    pose_from_config,
)
from handover_drake.scenario.objects import OBJECTS
from handover_drake.scenario.station import (
    Station,
    _mount_to_palm,
    add_floating_hand_mount,
    add_grippers_object_and_floor,
    set_initial_state,
    station_of_plant,
)
from handover_drake.systems import (
    AddDSVelocitySource,
    AddFingerSensor,
    AddFramePoseSource,
    AddGripperCommand,
    AddReceiverGraspLogic,
    AddWristWrenchSensor,
)
from handover_drake.systems.hand_mount import HandMountReference, mount_coordinates
from handover_drake.systems.impedance import add_torque_controlled_arm
from handover_drake.systems.poses import pose_from_vector, pose_vector
from handover_drake.systems.receiver_grasp import ReceiverGraspParameters

#: Status and gripper-status periods of the mock robot, s (a KUKA FRI / iiwa driver runs at
#: 200 Hz; a WSG reports at tens of Hz).
STATUS_PERIOD = 0.005
WSG_STATUS_PERIOD = 0.01
#: Period of the mock wrist F/T sensor's readings, s.
FT_PERIOD = 0.005
#: Position gain of the mock driver's inverse-dynamics loop, 1/s² (a stiff position-controlled
#: arm: the held object's weight deflects the wrist by well under a degree).
DRIVER_KP = 1000.0


def driver_control_plant(X_WB: RigidTransform, M_tool: SpatialInertia) -> MultibodyPlant:
    """The driver's model: the arm alone with the gripper as one rigid tool body at the
    flange (a KUKA "tool load"), continuous, finalised."""
    plant = MultibodyPlant(0.0)
    arm = add_torque_controlled_arm(plant, X_WB, "driver")
    tool = plant.AddRigidBody("tool_load", arm, M_tool)
    plant.WeldFrames(plant.GetFrameByName("tool0", arm), tool.body_frame())
    plant.Finalize()
    return plant


class PersonHandMount(LeafSystem):
    """The person's grasp frame from the tracked hand pose: X_WG = X_WH · X_HG + pull.

    Input ports:
        hand_pose (7): X_WH of the person's hand frame H, world.
        displacement (3, optional): added to the position (the person's pull), world, m.

    Output ports:
        pose (7): X_WG of the person's grasp frame (for HandMountReference), world.
    """

    def __init__(self):
        super().__init__()
        self._X_HG = RECEIVER_HAND_IN_GRASP.inverse()
        self._hand = self.DeclareVectorInputPort("hand_pose", 7)
        self._disp = self.DeclareVectorInputPort("displacement", 3)
        self.DeclareVectorOutputPort("pose", 7, self._calc)

    def _calc(self, context, output):
        x = pose_vector(pose_from_vector(self._hand.Eval(context)) @ self._X_HG)
        if self._disp.HasValue(context):
            x[:3] += self._disp.Eval(context)
        output.SetFromVector(x)


@dataclasses.dataclass
class MockRobot:
    """The mock robot's diagram and what its outcome is judged from."""

    diagram: object
    station: Station
    scenario: object
    loggers: dict
    giver_q0: np.ndarray
    receiver_q0: np.ndarray
    driver: object  #: the robot's joint driver (the arm's command and status)
    command_receiver: object
    status_sender: object
    grasp_logic: object  #: the person's grasp logic
    person_hand: object  #: the person's hand target (from the mocap frames)
    giver_hand: object  #: the robot hand's pose (the plant's), for the outcome
    object_pose: object
    receiver_hand: object  #: the person's hand pose in the plant
    wrist_ft: object | None  #: the F/T sensor's publisher, or None without one

    def set_initial_state(self, context) -> None:
        plant = self.station.plant
        set_initial_state(
            self.station, plant.GetMyMutableContextFromRoot(context), self.giver_q0,
            self.receiver_q0, self.scenario.giver.grip_below_centre, self.scenario.object_mass,
        )


def first_person_hand_pose(scenario) -> RigidTransform:
    """X_WH of the person's hand at the recording's first played frame."""
    _, p, Q = replay_hand_poses(scenario)
    return pose_from_vector(np.concatenate([p[0], Q[0]]))


def build_mock_robot(lcm: DrakeLcm, scenario, calibration, meshcat=None,
                     ft_channel: str = "", X_FS: RigidTransform | None = None) -> MockRobot:
    """The mock robot diagram for ``scenario`` on ``lcm``; the person follows the mocap channel
    through ``calibration`` (a :class:`~handover_drake.hardware.calibration.MocapCalibration`).
    With ``ft_channel`` a wrist F/T sensor at ``X_FS`` in the flange frame (default: the
    flange) publishes on it.
    """
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm)).set_name("lcm_interface")
    station = _add_mock_plant(builder, scenario)
    driver, command_rx, status_tx = _add_arm_driver(builder, lcm, station)
    _add_gripper_messages(builder, lcm, station)
    ft = _add_wrist_ft(builder, lcm, station, ft_channel, X_FS) if ft_channel else None
    person = _add_person(builder, lcm, station, scenario, calibration)
    if meshcat is not None:
        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        params.publish_period = 1.0 / 30.0
        MeshcatVisualizer.AddToBuilder(builder, station.scene_graph, meshcat, params)
    loggers = _add_loggers(builder, station, driver, person)
    diagram = builder.Build()
    diagram.set_name("mock_robot")
    return MockRobot(
        diagram=diagram, station=station, scenario=scenario, loggers=loggers,
        driver=driver, command_receiver=command_rx, status_sender=status_tx,
        grasp_logic=person["grasp_logic"], person_hand=person["tracked_hand"],
        giver_hand=person["giver_hand"], object_pose=person["object_pose"],
        receiver_hand=person["receiver_hand"], wrist_ft=ft,
        giver_q0=np.radians(scenario.giver.q0_deg),
        receiver_q0=mount_coordinates(person["first_hand"] @ RECEIVER_HAND_IN_GRASP.inverse()),
    )


def _add_mock_plant(builder, s) -> Station:
    """The mock robot's plant: the torque-driven arm, the person's floating hand mount, both
    grippers, the object and the floor."""
    plant, scene_graph = AddMultibodyPlant(s.plant, builder)
    plant.set_name("plant")
    X_WG = pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    giver_arm = add_torque_controlled_arm(plant, X_WG, "giver")
    mount = add_floating_hand_mount(plant)
    grippers, welds, obj = add_grippers_object_and_floor(plant, giver_arm, mount,
                                                         _mount_to_palm(), s.object)
    plant.set_gravity_enabled(mount, False)  # the person's arm carries itself
    plant.Finalize()
    X_WR = pose_from_config(s.receiver.base_xyz, s.receiver.base_rpy_deg)
    return station_of_plant(plant, scene_graph, s, (giver_arm, mount), grippers, welds, obj,
                            False, X_WG, X_WR)


def _add_arm_driver(builder, lcm, station: Station):
    """The arm's driver over the iiwa messages, with the gripper as its tool load (at the
    closed finger positions). Returns ``(driver, command receiver, status sender)``."""
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, station.giver_gripper, station.finger_positions(True))
    flange = plant.GetFrameByName("tool0", station.giver_arm)
    M_tool = plant.CalcSpatialInertia(ctx, flange, plant.GetBodyIndices(station.giver_gripper))
    control_plant = driver_control_plant(station.X_W_giver_base, M_tool)
    driver_config = IiwaDriver(control_mode="position_only", lcm_bus="default",
                               desired_kp_gains=np.full(7, DRIVER_KP))
    driver = SimIiwaDriver.AddToBuilder(builder, plant, station.giver_arm, driver_config,
                                        control_plant)
    driver.set_name("sim_iiwa_driver")
    command_sub = builder.AddNamedSystem("iiwa_command_subscriber", LcmSubscriberSystem.Make(
        ch.IIWA_COMMAND, lcmt_iiwa_command, lcm, use_cpp_serializer=True))
    command_rx = builder.AddNamedSystem("iiwa_command_receiver", IiwaCommandReceiver(
        7, IiwaControlMode.kPositionOnly))
    builder.Connect(command_sub.get_output_port(), command_rx.GetInputPort("lcmt_iiwa_command"))
    builder.Connect(driver.GetOutputPort("position_measured"),
                    command_rx.GetInputPort("position_measured"))
    builder.Connect(command_rx.GetOutputPort("position"), driver.GetInputPort("position"))
    status_tx = builder.AddNamedSystem("iiwa_status_sender", IiwaStatusSender(7))
    for name in ("position_commanded", "position_measured", "velocity_estimated",
                 "torque_commanded", "torque_measured", "torque_external"):
        builder.Connect(driver.GetOutputPort(name), status_tx.GetInputPort(name))
    status_pub = builder.AddNamedSystem("iiwa_status_publisher", LcmPublisherSystem.Make(
        ch.IIWA_STATUS, lcmt_iiwa_status, lcm, publish_period=STATUS_PERIOD,
        use_cpp_serializer=True))
    builder.Connect(status_tx.get_output_port(), status_pub.get_input_port())
    return driver, command_rx, status_tx


def _add_gripper_messages(builder, lcm, station: Station) -> None:
    """The robot's gripper over the WSG messages: commands to finger targets, finger states
    and forces to the status."""
    plant, gripper = station.plant, station.giver_gripper
    closed = station.finger_positions(True)
    wsg_sub = builder.AddNamedSystem("wsg_command_subscriber", LcmSubscriberSystem.Make(
        ch.WSG_COMMAND, lcmt_schunk_wsg_command, lcm, use_cpp_serializer=True))
    wsg_rx = builder.AddNamedSystem("wsg_command_receiver", SchunkWsgCommandReceiver(
        float(np.sum(closed)), 40.0))
    builder.Connect(wsg_sub.get_output_port(), wsg_rx.GetInputPort("command_message"))
    fingers_ref = builder.AddNamedSystem("wsg_finger_targets", WsgWidthToFingerTargets())
    builder.Connect(wsg_rx.GetOutputPort("position"), fingers_ref.GetInputPort("position"))
    builder.Connect(fingers_ref.GetOutputPort("desired_state"),
                    plant.get_desired_state_input_port(gripper))
    giver_fingers = AddFingerSensor(builder, plant, gripper, "giver_finger_sensor")
    wsg_state = builder.AddNamedSystem("wsg_state", FingerStateToWsgState())
    builder.Connect(plant.get_state_output_port(gripper), wsg_state.GetInputPort("state"))
    wsg_tx = builder.AddNamedSystem("wsg_status_sender", SchunkWsgStatusSender())
    builder.Connect(wsg_state.get_output_port(), wsg_tx.get_input_port(0))
    builder.Connect(giver_fingers.GetOutputPort("finger_force"), wsg_tx.get_input_port(1))
    wsg_pub = builder.AddNamedSystem("wsg_status_publisher", LcmPublisherSystem.Make(
        ch.WSG_STATUS, lcmt_schunk_wsg_status, lcm, publish_period=WSG_STATUS_PERIOD,
        use_cpp_serializer=True))
    builder.Connect(wsg_tx.get_output_port(), wsg_pub.get_input_port())


def _add_wrist_ft(builder, lcm, station: Station, channel: str, X_FS):
    """A wrist F/T sensor at ``X_FS`` in the flange frame publishing on ``channel``; returns
    its reading system."""
    plant = station.plant
    sensor = AddWristWrenchSensor(builder, plant, station.giver_weld,
                                  plant.GetBodyByName("palm", station.giver_gripper),
                                  name="giver_wrist_sensor")
    flange = plant.GetFrameByName("tool0", station.giver_arm)
    ft = builder.AddNamedSystem("wrist_ft_sensor", WristWrenchToForceTorque(plant, flange, X_FS))
    builder.Connect(sensor.get_output_port(), ft.GetInputPort("wrist_wrench"))
    builder.Connect(plant.get_body_poses_output_port(), ft.GetInputPort("body_poses"))
    ft_pub = builder.AddNamedSystem("wrist_ft_publisher", LcmPublisherSystem.Make(
        channel, lcmt_force_torque, lcm, publish_period=FT_PERIOD))
    builder.Connect(ft.get_output_port(), ft_pub.get_input_port())
    return ft


def _add_person(builder, lcm, station: Station, s, calibration) -> dict:
    """The person: the hand from the mocap channel on the floating mount, and the grasp
    logic, gripper and pull as in simulation. Returns its systems by role, and the hand's
    first pose (``first_hand``)."""
    plant = station.plant
    X_WM = station.X_W_giver_base @ calibration.X_BM
    first_hand = first_person_hand_pose(s)
    mocap_sub = builder.AddNamedSystem("mocap_subscriber", LcmSubscriberSystem.Make(
        ch.MOCAP, mocap_frame_t, lcm))
    tracked_hand = builder.AddNamedSystem("person_tracked_hand", MocapHandPose(
        X_WM, calibration.hand_body, s.plant.time_step, first_hand))
    builder.Connect(mocap_sub.get_output_port(), tracked_hand.GetInputPort("mocap_frame"))
    hand_mount = builder.AddNamedSystem("person_hand_mount", PersonHandMount())
    builder.Connect(tracked_hand.GetOutputPort("pose"), hand_mount.GetInputPort("hand_pose"))
    mount_ref = builder.AddNamedSystem("person_mount_reference", HandMountReference())
    builder.Connect(hand_mount.GetOutputPort("pose"), mount_ref.GetInputPort("pose"))
    builder.Connect(mount_ref.GetOutputPort("state_desired"),
                    plant.get_desired_state_input_port(station.receiver_arm))
    giver_hand = AddFramePoseSource(builder, plant, station.giver_grasp, "giver_hand_pose",
                                    GIVER_HAND_IN_GRASP)
    receiver_hand = AddFramePoseSource(builder, plant, station.receiver_grasp,
                                       "receiver_hand_pose", RECEIVER_HAND_IN_GRASP)
    object_pose = AddFramePoseSource(builder, plant, station.object_body.body_frame(),
                                     "object_pose")
    pose_ds = load_pose_ds(None, s, s.receiver.speed_scale)
    grasp_target = AddDSVelocitySource(
        builder, pose_ds, hand_target_offset(s.grasp_separation, giver=False),
        name="person_grasp_target",
    )
    builder.Connect(receiver_hand.get_output_port(), grasp_target.GetInputPort("hand_pose"))
    builder.Connect(giver_hand.get_output_port(), grasp_target.GetInputPort("target_pose"))
    pulls, pull_speed = receiver_pull_settings(s)
    grasp_logic = AddReceiverGraspLogic(
        builder, s.control_period,
        ReceiverGraspParameters(**s.receiver.grasp_parameters(pulls, pull_speed)),
        name="person_grasp_logic",
    )
    builder.Connect(receiver_hand.get_output_port(), grasp_logic.GetInputPort("hand_pose"))
    builder.Connect(grasp_target.GetOutputPort("target"), grasp_logic.GetInputPort("target_pose"))
    person_fingers = AddFingerSensor(builder, plant, station.receiver_gripper,
                                     "person_finger_sensor")
    builder.Connect(person_fingers.GetOutputPort("finger_force"),
                    grasp_logic.GetInputPort("finger_force"))
    builder.Connect(person_fingers.GetOutputPort("finger_width"),
                    grasp_logic.GetInputPort("finger_width"))
    person_gripper = AddGripperCommand(
        builder, plant, station.receiver_gripper, station.finger_positions(False),
        station.finger_positions(True), name="person_gripper_command",
        closing_speed=s.receiver.finger_closing_speed,
        opening_speed=s.receiver.finger_opening_speed, initially_closed=False,
        time_step=s.control_period,
    )
    builder.Connect(grasp_logic.GetOutputPort("grip"), person_gripper.GetInputPort("grip"))
    builder.Connect(grasp_logic.GetOutputPort("pull_offset"),
                    hand_mount.GetInputPort("displacement"))
    return {"tracked_hand": tracked_hand, "giver_hand": giver_hand,
            "receiver_hand": receiver_hand, "object_pose": object_pose,
            "grasp_logic": grasp_logic, "first_hand": first_hand}


def _add_loggers(builder, station: Station, driver, person: dict) -> dict:
    """The mock robot's logs, every 10 ms: the hands, the object, the arm, the fingers and
    the person's grasp phase."""
    plant, period = station.plant, 0.01
    loggers = {
        "giver_pose": LogVectorOutput(person["giver_hand"].get_output_port(), builder, period),
        "receiver_pose": LogVectorOutput(person["receiver_hand"].get_output_port(), builder,
                                         period),
        "object_pose": LogVectorOutput(person["object_pose"].get_output_port(), builder,
                                       period),
        "giver_q": LogVectorOutput(driver.GetOutputPort("position_measured"), builder, period),
        "giver_fingers": LogVectorOutput(plant.get_state_output_port(station.giver_gripper),
                                         builder, period),
        "receiver_fingers": LogVectorOutput(
            plant.get_state_output_port(station.receiver_gripper), builder, period),
        "person_phase": LogVectorOutput(person["grasp_logic"].GetOutputPort("phase"), builder,
                                        period),
    }
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    return loggers


def handover_outcome(mock: MockRobot, context) -> dict:
    """What happened, from the simulated state: is the object in the person's closed grip,
    off the robot's, and above the floor?"""
    plant = mock.station.plant
    pc = plant.GetMyContextFromRoot(context)
    X_WO = plant.EvalBodyPoseInWorld(pc, mock.station.object_body)
    X_WRg = mock.station.receiver_grasp.CalcPoseInWorld(pc)
    X_WGg = mock.station.giver_grasp.CalcPoseInWorld(pc)
    w = mock.station.object_half_width
    q_r = plant.GetPositions(pc, mock.station.receiver_gripper)
    q_g = plant.GetPositions(pc, mock.station.giver_gripper)
    d_receiver = float(np.linalg.norm(X_WO.translation() - X_WRg.translation()))
    d_giver = float(np.linalg.norm(X_WO.translation() - X_WGg.translation()))
    half_length = OBJECTS[mock.station.object_name].half_length
    in_receiver = d_receiver < half_length + 0.02 and bool(np.all(q_r <= w + 1e-3))
    giver_open = bool(np.all(q_g > w + 5e-3))
    above_floor = float(X_WO.translation()[2]) > 0.2
    return {
        "object_in_receiver_grip": bool(in_receiver),
        "giver_open": giver_open,
        "object_above_floor": above_floor,
        "success": bool(in_receiver and giver_open and above_floor),
        "object_to_receiver_grasp_m": d_receiver,
        "object_to_giver_grasp_m": d_giver,
        "object_height_m": float(X_WO.translation()[2]),
        "receiver_fingers_m": q_r.tolist(),
        "giver_fingers_m": q_g.tolist(),
    }


def hand_distance(mock: MockRobot, context) -> float:
    """Distance between the robot's grasp frame and the person's, m (simulated state)."""
    plant = mock.station.plant
    pc = plant.GetMyContextFromRoot(context)
    a = mock.station.giver_grasp.CalcPoseInWorld(pc).translation()
    b = mock.station.receiver_grasp.CalcPoseInWorld(pc).translation()
    return float(np.linalg.norm(a - b))
