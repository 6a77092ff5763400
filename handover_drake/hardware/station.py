"""The LCM hardware station and the giver's controller diagram on it.

:func:`add_hardware_station` adds a subdiagram ``hardware_station`` that speaks to a real (or
mock) robot over LCM and exports the port names of the simulated station
(``scenario/station.py``, after RussTedrake/manipulation's hardware station)::

    inputs   giver.desired_state (14)          q part -> limits -> IIWA_COMMAND (position)
             giver.gripper.desired_state (4)   -> width  -> SCHUNK_WSG_COMMAND
             stop (1)                          SIGINT: decelerate, hold, keep the grip
    outputs  giver.state_estimated (14)        [q; v] from IIWA_STATUS
             giver.wrist_wrench (6)            [torque; force] on the gripper at the flange,
                                               world: from the wrist F/T sensor's
                                               lcmt_force_torque if ``ft_channel`` is set,
                                               else from the status's external joint
                                               torques via the flange Jacobian (+ tool weight)
             giver.wrist_wrench_from_torques (6)   the latter, always (for comparison)
             giver.gripper.state (4), .width (1), .force (1)   from SCHUNK_WSG_STATUS
             giver.hand_pose (7)               forward kinematics of the measured joints
             giver.hand_pose_commanded (7)     ... of the limited commands
             giver.position_commanded (7)      the limited joint command, rad
             receiver.hand_pose (7)            HANDOVER_MOCAP through the calibration
             safety.motion_scale (1), safety.keep_grip (1), safety.fault (1),
             safety.status_age (1), safety.pose_age (1), safety.counts (2; 3 with F/T),
             safety.wrench_age (1, with F/T)   the watchdog

Every joint command passes the station's :class:`~handover_drake.systems.command_limits.
CommandLimiter` (position, velocity, acceleration limits; its first command is the measured
position) and the :class:`~handover_drake.systems.watchdog.Watchdog` (stale hand pose or
status: decelerate and hold; ``stop``: the same for good with the gripper kept closed).

:func:`build_hardware_controller` connects the simulation's giver controller subdiagram
(:func:`~handover_drake.scenario.giver_controller.MakeGiverController`) to it by port name;
:class:`HardwareControllerLoop` runs it, one cycle per robot status, publishing the command
right after the status is read.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import signal
import struct
import time

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import IiwaStatusReceiver, SchunkWsgStatusReceiver
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, Multiplexer

from handover_drake.errors import HandoverError
from handover_drake.hardware import channels as ch
from handover_drake.hardware.config import HardwareConfig
from handover_drake.hardware.lcmtypes import mocap_frame_t
from handover_drake.hardware.systems import (
    ArmFramePose,
    FingerTargetsToWsgWidth,
    ForceTorqueWristWrench,
    JointTorqueWristWrench,
    MocapHandPose,
    PerceivedJointGrasp,
    WsgStateToFingerState,
    gripper_tool_load,
)
from handover_drake.scenario.controller_parts import ArmConstants, load_pose_ds
from handover_drake.scenario.frames import GIVER_HAND_IN_GRASP, hand_target_offset, pose_from_config
from handover_drake.scenario.giver_controller import GiverController, MakeGiverController
from handover_drake.scenario.objects import OBJECTS
from handover_drake.scenario.station import FINGER_OPEN, FINGER_SQUEEZE, add_control_arm
from handover_drake.scenario.wiring import connect_inputs, connect_outputs
from handover_drake.systems.command_limits import CommandLimiter
from handover_drake.systems.coordinator import ScaleProduct
from handover_drake.systems.release import ReleasePhase
from handover_drake.systems.watchdog import Watchdog


def arm_limits(control_plant, config: HardwareConfig):
    """``(q_min, q_max, v_max, a_max)`` of the commands, from the arm model and ``config``."""
    q_min = control_plant.GetPositionLowerLimits() + config.position_margin
    q_max = control_plant.GetPositionUpperLimits() - config.position_margin
    v_max = control_plant.GetVelocityUpperLimits() * config.velocity_fraction
    a_max = np.full(q_min.size, config.max_joint_acceleration)
    return q_min, q_max, v_max, a_max


class IiwaCommandPublisher(LeafSystem):
    """Publishes ``lcmt_iiwa_command`` (position mode) on a forced publish.

    Input ports:
        position (7): joint position command, rad.
        time (1): time stamp to echo (the status's ``utime``, s).
    """

    def __init__(self, lcm, channel: str = ch.IIWA_COMMAND, n: int = 7):
        super().__init__()
        self._lcm, self._channel, self._n = lcm, channel, n
        self._q = self.DeclareVectorInputPort("position", n)
        self._t = self.DeclareVectorInputPort("time", 1)
        self.DeclareForcedPublishEvent(self._publish)
        self.sent = 0
        self.last = None

    def message(self, context) -> lcmt_iiwa_command:
        msg = lcmt_iiwa_command()
        msg.utime = round(float(self._t.Eval(context)[0]) * 1e6)
        msg.num_joints = self._n
        msg.joint_position = [float(v) for v in self._q.Eval(context)]
        msg.num_torques = 0
        msg.joint_torque = []
        return msg

    def _publish(self, context):
        msg = self.message(context)
        self._lcm.Publish(self._channel, msg.encode())
        self.sent += 1
        self.last = msg


class WsgCommandPublisher(LeafSystem):
    """Publishes ``lcmt_schunk_wsg_command`` on a forced publish.

    Input ports:
        position (1): target width, m.
    """

    def __init__(self, lcm, force_limit: float, channel: str = ch.WSG_COMMAND):
        super().__init__()
        self._lcm, self._channel, self._force = lcm, channel, float(force_limit)
        self._w = self.DeclareVectorInputPort("position", 1)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context):
        msg = lcmt_schunk_wsg_command()
        msg.utime = round(context.get_time() * 1e6)
        msg.target_position_mm = 1000.0 * float(self._w.Eval(context)[0])
        msg.force = self._force
        self._lcm.Publish(self._channel, msg.encode())


@dataclasses.dataclass
class HardwareStation:
    """The station subdiagram and the systems the loop needs."""

    diagram: object
    control_plant: object
    control_grasp: object
    limiter: CommandLimiter
    watchdog: Watchdog
    command_publisher: IiwaCommandPublisher
    gripper_publisher: WsgCommandPublisher
    X_W_giver_base: RigidTransform
    config: HardwareConfig

    def channels(self) -> list[str]:
        """The channels the station reads."""
        return [ch.IIWA_STATUS, ch.MOCAP, ch.WSG_STATUS] + (
            [self.config.ft_channel] if self.config.ft_channel else [])


def add_hardware_station(builder, lcm, scenario, calibration,
                         config: HardwareConfig | None = None, q_initial=None) -> HardwareStation:
    """Add the LCM hardware station subdiagram ``hardware_station`` to ``builder``."""
    config = config or HardwareConfig()
    s = scenario
    dt = config.command_period
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm)).set_name("lcm_interface")
    X_WB = pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    control_plant, control_grasp = add_control_arm(X_WB)

    status_sub = b.AddNamedSystem("iiwa_status_subscriber", LcmSubscriberSystem.Make(
        ch.IIWA_STATUS, lcmt_iiwa_status, lcm, use_cpp_serializer=True))
    status = b.AddNamedSystem("iiwa_status_receiver", IiwaStatusReceiver(7))
    b.Connect(status_sub.get_output_port(), status.get_input_port())
    state = b.AddNamedSystem("giver_state_estimated", Multiplexer([7, 7]))
    b.Connect(status.GetOutputPort("position_measured"), state.get_input_port(0))
    b.Connect(status.GetOutputPort("velocity_estimated"), state.get_input_port(1))
    b.ExportOutput(state.get_output_port(), "giver.state_estimated")

    hand = b.AddNamedSystem("giver_hand_kinematics", ArmFramePose(
        control_plant, control_grasp, GIVER_HAND_IN_GRASP))
    b.Connect(status.GetOutputPort("position_measured"), hand.GetInputPort("position_measured"))
    b.ExportOutput(hand.GetOutputPort("pose"), "giver.hand_pose")
    tool_mass, tool_com = gripper_tool_load()
    wrench = b.AddNamedSystem("giver_wrist_wrench", JointTorqueWristWrench(
        control_plant, control_plant.GetFrameByName("tool0"), tool_mass, tool_com))
    b.Connect(status.GetOutputPort("position_measured"),
              wrench.GetInputPort("position_measured"))
    b.Connect(status.GetOutputPort("torque_external"), wrench.GetInputPort("torque_external"))
    b.ExportOutput(wrench.GetOutputPort("wrist_wrench"), "giver.wrist_wrench_from_torques")
    ft = None
    if config.ft_channel:
        ft_sub = b.AddNamedSystem("wrist_ft_subscriber", LcmSubscriberSystem.Make(
            config.ft_channel, lcmt_force_torque, lcm))
        ft = b.AddNamedSystem("giver_wrist_ft", ForceTorqueWristWrench(
            control_plant, control_plant.GetFrameByName("tool0"), config.X_FS))
        b.Connect(ft_sub.get_output_port(), ft.GetInputPort("ft"))
        b.Connect(status.GetOutputPort("position_measured"),
                  ft.GetInputPort("position_measured"))
        b.ExportOutput(ft.GetOutputPort("wrist_wrench"), "giver.wrist_wrench")
    else:
        b.ExportOutput(wrench.GetOutputPort("wrist_wrench"), "giver.wrist_wrench")

    mocap_sub = b.AddNamedSystem("mocap_subscriber", LcmSubscriberSystem.Make(
        ch.MOCAP, mocap_frame_t, lcm))
    receiver_hand = b.AddNamedSystem("receiver_tracked_hand", MocapHandPose(
        X_WB @ calibration.X_BM, calibration.hand_body, dt))
    b.Connect(mocap_sub.get_output_port(), receiver_hand.GetInputPort("mocap_frame"))
    b.ExportOutput(receiver_hand.GetOutputPort("pose"), "receiver.hand_pose")

    wsg_sub = b.AddNamedSystem("wsg_status_subscriber", LcmSubscriberSystem.Make(
        ch.WSG_STATUS, lcmt_schunk_wsg_status, lcm, use_cpp_serializer=True))
    wsg = b.AddNamedSystem("wsg_status_receiver", SchunkWsgStatusReceiver())
    b.Connect(wsg_sub.get_output_port(), wsg.get_input_port())
    fingers = b.AddNamedSystem("wsg_finger_state", WsgStateToFingerState())
    b.Connect(wsg.GetOutputPort("state"), fingers.GetInputPort("wsg_state"))
    b.ExportOutput(fingers.GetOutputPort("state"), "giver.gripper.state")
    b.ExportOutput(fingers.GetOutputPort("width"), "giver.gripper.width")
    b.ExportOutput(wsg.GetOutputPort("force"), "giver.gripper.force")

    watchdog = b.AddNamedSystem("watchdog", Watchdog(
        dt, config.max_pose_age, config.max_status_age, config.deceleration_time,
        config.resume_time, dt / 2, config.max_ft_age if ft is not None else None))
    b.Connect(status.GetOutputPort("time_measured"), watchdog.GetInputPort("status_stamp"))
    b.Connect(receiver_hand.GetOutputPort("stamp"), watchdog.GetInputPort("pose_stamp"))
    safety = ["motion_scale", "keep_grip", "fault", "status_age", "pose_age", "counts"]
    if ft is not None:
        b.Connect(ft.GetOutputPort("stamp"), watchdog.GetInputPort("wrench_stamp"))
        safety.append("wrench_age")
    b.ExportInput(watchdog.GetInputPort("stop"), "stop")
    for name in safety:
        b.ExportOutput(watchdog.GetOutputPort(name), f"safety.{name}")

    q_min, q_max, v_max, a_max = arm_limits(control_plant, config)
    limiter = b.AddNamedSystem("command_limiter", CommandLimiter(
        q_min, q_max, v_max, a_max, dt, q_initial, dt / 2))
    desired = b.AddNamedSystem("giver_desired_position", Demultiplexer([7, 7]))
    b.ExportInput(desired.get_input_port(), "giver.desired_state")
    b.Connect(desired.get_output_port(0), limiter.GetInputPort("position_desired"))
    b.Connect(watchdog.GetOutputPort("hold"), limiter.GetInputPort("hold"))
    b.ExportOutput(limiter.GetOutputPort("position_command"), "giver.position_commanded")
    commanded_hand = b.AddNamedSystem("giver_commanded_hand_kinematics", ArmFramePose(
        control_plant, control_grasp, GIVER_HAND_IN_GRASP))
    b.Connect(limiter.GetOutputPort("position_command"),
              commanded_hand.GetInputPort("position_measured"))
    b.ExportOutput(commanded_hand.GetOutputPort("pose"), "giver.hand_pose_commanded")
    publisher = b.AddNamedSystem("iiwa_command_publisher", IiwaCommandPublisher(lcm))
    b.Connect(limiter.GetOutputPort("position_command"), publisher.GetInputPort("position"))
    b.Connect(status.GetOutputPort("time_measured"), publisher.GetInputPort("time"))

    half_width = OBJECTS[s.object].half_width
    closed_width = 2.0 * max(half_width - FINGER_SQUEEZE, 0.0)
    width = b.AddNamedSystem("wsg_width_command", FingerTargetsToWsgWidth(closed_width))
    b.ExportInput(width.GetInputPort("desired_state"), "giver.gripper.desired_state")
    b.Connect(watchdog.GetOutputPort("keep_grip"), width.GetInputPort("keep_grip"))
    wsg_pub = b.AddNamedSystem("wsg_command_publisher", WsgCommandPublisher(
        lcm, config.gripper_force_limit))
    b.Connect(width.GetOutputPort("position"), wsg_pub.GetInputPort("position"))
    b.ExportOutput(width.GetOutputPort("position"), "giver.gripper.width_commanded")

    diagram = b.Build()
    diagram.set_name("hardware_station")
    builder.AddSystem(diagram)
    return HardwareStation(diagram, control_plant, control_grasp, limiter, watchdog, publisher,
                           wsg_pub, X_WB, config)


@dataclasses.dataclass
class HardwareController:
    """The controller diagram on the hardware station."""

    diagram: object
    station: HardwareStation
    scenario: object
    q_start: np.ndarray
    #: The simulation's giver controller (its ``diagram`` is a subsystem of ``diagram``).
    giver: GiverController
    #: The perceived joint grasp that replaces the giver's own detection on the robot.
    joint_grasp: PerceivedJointGrasp
    loggers: dict

    @property
    def release(self):
        """The giver's release logic."""
        return self.giver.release


def build_hardware_controller(lcm, scenario, calibration, q_measured, model=None,
                              config: HardwareConfig | None = None) -> HardwareController:
    """The giver's controller subdiagram of the simulation
    (:func:`~handover_drake.scenario.giver_controller.MakeGiverController`) on the LCM hardware
    station, connected by the same port names, plus what a real giver needs besides:

    - its DS closed on ``giver.hand_pose_commanded`` (forward kinematics of the limited
      commands) rather than the measured hand, so network jitter and the arm's tracking lag
      stay out of the DS loop;
    - ``joint_grasp`` and ``receiver_motion_scale`` from :class:`PerceivedJointGrasp` (the
      tracked hand held at the object), the latter times the watchdog's ``motion_scale``.

    ``q_measured`` (7, rad) is the robot's first measured position: the controller's initial
    (and retract) configuration, and the command limiter's start (first command = measured
    position).
    """
    config = config or HardwareConfig()
    if scenario.target_case == "fixed":
        raise HandoverError(
            "the hardware controller tracks the receiver's hand; use target_case moving or "
            "mixed (the fixed case needs no motion capture)"
        )
    q_measured = np.asarray(q_measured, float)
    builder = DiagramBuilder()
    hw = add_hardware_station(builder, lcm, scenario, calibration, config, q_measured)
    lo, hi = hw.control_plant.GetPositionLowerLimits(), hw.control_plant.GetPositionUpperLimits()
    if np.any(q_measured < lo) or np.any(q_measured > hi):
        raise HandoverError(
            f"the robot's measured joints {np.degrees(q_measured).round(1).tolist()}° are "
            "outside the model's limits; jog the arm inside them before starting"
        )
    q0 = np.clip(q_measured, lo + 0.021, hi - 0.021)
    # The controller has no plant of its own: the robot it commands steps at the command
    # period, and the limiter samples the differential IK's reference only then, so the IK
    # integrates its velocities at that period (not the simulated plant's 1 ms: five
    # simulator steps per command for a reference nobody reads in between). Likewise the
    # wrist data change once per status: the load estimate and the release logic (the
    # scenario's sensing period) run at the command period.
    controller_plant = copy.copy(scenario.plant)
    controller_plant.time_step = config.command_period
    s = dataclasses.replace(
        scenario, plant=controller_plant, sensing_period=config.command_period,
        giver=dataclasses.replace(scenario.giver, q0_deg=[float(v) for v in np.degrees(q0)]))
    station = hw.diagram
    out = station.GetOutputPort
    half_width = OBJECTS[s.object].half_width
    closed = np.full(2, max(half_width - FINGER_SQUEEZE, 0.0))
    tool_mass, _ = gripper_tool_load()
    arm = ArmConstants(hw.X_W_giver_base, tool_mass, np.array([0.0, 0.0, -9.81]),
                       np.full(2, FINGER_OPEN), closed)
    ctrl = MakeGiverController(s, load_pose_ds(model, s, s.giver.speed_scale), arm,
                               speed_scale_input=True, joint_grasp_input=True)
    giver = builder.AddSystem(ctrl.diagram)
    hand_sources = {"hand_pose": out("giver.hand_pose_commanded"),
                    "receiver_hand_pose": out("receiver.hand_pose"),
                    "wrist_wrench": out("giver.wrist_wrench")}
    grasp = builder.AddNamedSystem("perceived_joint_grasp", PerceivedJointGrasp(
        s.control_period, hand_target_offset(s.grasp_separation, True), config.grasp_reach_distance,
        config.grasp_dwell_time))
    builder.Connect(out("giver.hand_pose"), grasp.GetInputPort("hand_pose"))
    builder.Connect(out("receiver.hand_pose"), grasp.GetInputPort("receiver_hand_pose"))
    scale = builder.AddNamedSystem("receiver_motion_scale_and_watchdog", ScaleProduct())
    builder.Connect(grasp.GetOutputPort("receiver_motion_scale"), scale.GetInputPort("a"))
    builder.Connect(out("safety.motion_scale"), scale.GetInputPort("b"))
    connect_inputs(builder, {**hand_sources, "joint_grasp": grasp.GetOutputPort("joint_grasp"),
                             "speed_scale": scale.GetOutputPort("product")}, giver, ctrl.inputs)
    connect_outputs(builder, giver, {
        "desired_state": station.GetInputPort("giver.desired_state"),
        "gripper.desired_state": station.GetInputPort("giver.gripper.desired_state")})
    builder.ExportInput(station.GetInputPort("stop"), "stop")

    period = 0.01
    loggers = {
        "giver_pose": LogVectorOutput(out("giver.hand_pose"), builder, period),
        "receiver_pose": LogVectorOutput(out("receiver.hand_pose"), builder, period),
        "giver_load": LogVectorOutput(giver.GetOutputPort("load"), builder, period),
        "release_phase": LogVectorOutput(giver.GetOutputPort("release_phase"), builder, period),
        "joint_grasp": LogVectorOutput(grasp.GetOutputPort("joint_grasp"), builder, period),
        "motion_scale": LogVectorOutput(out("safety.motion_scale"), builder, period),
        "fault": LogVectorOutput(out("safety.fault"), builder, period),
        "giver_twist_command": LogVectorOutput(giver.GetOutputPort("twist_command"), builder,
                                               period),
        # the rest of what the run's MCAP log holds
        "giver_joints": LogVectorOutput(out("giver.state_estimated"), builder, period),
        "giver_wrist_wrench": LogVectorOutput(out("giver.wrist_wrench"), builder, period),
        "giver_gripper_width": LogVectorOutput(out("giver.gripper.width"), builder, period),
        "pose_age": LogVectorOutput(out("safety.pose_age"), builder, period),
    }
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name("hardware_handover")
    return HardwareController(
        diagram=diagram, station=hw, scenario=s, q_start=q_measured, giver=ctrl,
        joint_grasp=grasp, loggers=loggers,
    )


def wait_for_status(lcm: DrakeLcm, timeout: float = 5.0, poll=None) -> lcmt_iiwa_status:
    """Block until an ``lcmt_iiwa_status`` arrives (``poll()`` is called between waits, e.g.
    to advance a mock robot in the same process); raise after ``timeout`` s."""
    got = []
    lcm.Subscribe(ch.IIWA_STATUS, lambda data: got.append(lcmt_iiwa_status.decode(data)))
    deadline = time.monotonic() + timeout
    while not got:
        if poll is not None:
            poll()
        lcm.HandleSubscriptions(10)
        if time.monotonic() > deadline:
            raise HandoverError(
                f"no robot status on {ch.IIWA_STATUS} within {timeout:g} s; is the robot "
                "driver (or `handover-drake mock-robot`) running on the same --lcm-url?"
            )
    return got[-1]


#: How far past an event time a cycle advances the controller diagram, s: Drake's
#: ``Simulator.AdvanceTo(T)`` applies the discrete updates due at ``T`` only at the start of
#: the *next* call, so each phase of a cycle ends just after its update time to have them done.
EVENT_SLACK = 1e-6
#: How far the waiting loop advances the diagram to read messages other than the status
#: (far less than a period: no periodic event falls in it), s.
ABSORB_STEP = 1e-8


def status_utime(data: bytes) -> int:
    """The ``utime`` of an encoded ``lcmt_iiwa_status`` (its first field, after the 8-byte
    type fingerprint), without decoding the rest."""
    return struct.unpack_from(">q", data, 8)[0]


class MessageMonitor:
    """Counts the messages on some channels and when the last one arrived (wall clock), for
    the log's message rates and ages."""

    def __init__(self, lcm, channels):
        self.channels = list(channels)
        self.counts = dict.fromkeys(self.channels, 0)
        self.last_arrival = dict.fromkeys(self.channels, None)
        self._since = (time.perf_counter(), dict(self.counts))
        for name in self.channels:
            if name != ch.IIWA_STATUS:  # the loop's own status callback reports those
                lcm.Subscribe(name, lambda data, name=name: self.arrived(name))

    def arrived(self, channel: str, at: float | None = None) -> None:
        self.counts[channel] += 1
        self.last_arrival[channel] = time.perf_counter() if at is None else at

    def report(self) -> dict:
        """``{channel: (rate Hz since the last report, age s of the last message or inf)}``."""
        now = time.perf_counter()
        t0, counts0 = self._since
        span = max(now - t0, 1e-9)
        out = {c: ((self.counts[c] - counts0[c]) / span,
                   math.inf if self.last_arrival[c] is None else now - self.last_arrival[c])
               for c in self.channels}
        self._since = (now, dict(self.counts))
        return out

    @staticmethod
    def format(report: dict) -> str:
        return "  ".join(f"{c} {rate:4.0f} Hz age {1e3 * age:6.1f} ms"
                         for c, (rate, age) in report.items())


class HardwareControllerLoop:
    """Runs a :class:`HardwareController`: one cycle per robot status.

    Each :meth:`step` advances the controller diagram for the status of robot time ``t`` in
    two phases, so that only what the command depends on lies between the status's arrival and
    the command's publication:

    1. to just after ``t + offset`` (half a period): the new status is read, the watchdog and
       the command limiter tick (the limiter steps toward the differential IK's latest
       desired position), and the joint command is published at once, then the gripper's;
    2. to just after ``t + period``: the DS, the velocity filter, the differential IK, the
       wrist load, the release logic and the perceived joint grasp update with this status,
       so the desired position for the next status is ready before it arrives.

    :meth:`run_realtime` waits for each status (or the command period, whichever comes first)
    on the wall clock and records the latency from the status's arrival to the command's
    publication and the time each cycle (both phases) took.
    """

    def __init__(self, lcm, controller: HardwareController):
        self.lcm = lcm
        self.controller = controller
        self.simulator = Simulator(controller.diagram)
        self.context = self.simulator.get_mutable_context()
        self._stop_port = controller.diagram.GetInputPort("stop")
        self._stop_port.FixValue(self.context, [0.0])
        self.simulator.Initialize()
        self.status_arrivals: list[float] = []
        self.latencies: list[float] = []
        #: Wall time of each whole cycle and of its first phase (status to command), s.
        self.cycle_times: list[float] = []
        self.command_times: list[float] = []
        self.latest_status_time = None
        #: ``(robot time s, wall time s since the epoch)`` at the start of each cycle.
        self.wall_clock: list[tuple[float, float]] = []
        #: Robot time of the last cycle, s (None before the first).
        self.last_cycle = None
        self.monitor = MessageMonitor(lcm, controller.station.channels())
        lcm.Subscribe(ch.IIWA_STATUS, self._on_status)
        self._last_handled = 0
        st_ = controller.station
        self._command = (st_.command_publisher,
                         st_.command_publisher.GetMyContextFromRoot(self.context))
        self._gripper = (st_.gripper_publisher,
                         st_.gripper_publisher.GetMyContextFromRoot(self.context))

    def _on_status(self, data) -> None:
        now = time.perf_counter()
        self.status_arrivals.append(now)
        self.latest_status_time = status_utime(data) * 1e-6
        self.monitor.arrived(ch.IIWA_STATUS, now)

    @property
    def time(self) -> float:
        return self.context.get_time()

    def request_stop(self) -> None:
        """Stop for good: decelerate, hold, keep the gripper closed."""
        self._stop_port.FixValue(self.context, [1.0])

    def step(self, t: float) -> None:
        """One cycle for the status of robot time ``t`` (the two phases of the class
        docstring): the commands first, then the controllers for the next status."""
        t0 = time.perf_counter()
        self.wall_clock.append((t, time.time()))
        lim = self.controller.station.limiter
        target = t + lim.offset + EVENT_SLACK
        if target > self.context.get_time():
            self.simulator.AdvanceTo(target)
        pub, ctx = self._command
        pub.ForcedPublish(ctx)
        t1 = time.perf_counter()
        new = self.status_arrivals[self._last_handled:]
        if new:
            self.latencies.append(t1 - new[-1])
            self._last_handled = len(self.status_arrivals)
        self.command_times.append(t1 - t0)
        pub, ctx = self._gripper  # the gripper's own driver runs far slower than 200 Hz
        pub.ForcedPublish(ctx)
        self.simulator.AdvanceTo(max(t + lim.time_step + EVENT_SLACK, self.context.get_time()))
        self.last_cycle = t
        self.cycle_times.append(time.perf_counter() - t0)

    def safety(self) -> dict:
        st_ = self.controller.station
        wctx = st_.watchdog.GetMyContextFromRoot(self.context)
        dog = st_.watchdog
        out = {
            "fault": int(dog.GetOutputPort("fault").Eval(wctx)[0]),
            "status_age_s": float(dog.GetOutputPort("status_age").Eval(wctx)[0]),
            "pose_age_s": float(dog.GetOutputPort("pose_age").Eval(wctx)[0]),
            "counts": dog.GetOutputPort("counts").Eval(wctx).tolist(),
            "motion_scale": float(dog.GetOutputPort("motion_scale").Eval(wctx)[0]),
        }
        if dog.HasOutputPort("wrench_age"):
            out["wrench_age_s"] = float(dog.GetOutputPort("wrench_age").Eval(wctx)[0])
        return out

    def commanded_position(self) -> np.ndarray:
        lim = self.controller.station.limiter
        return lim.GetOutputPort("position_command").Eval(
            lim.GetMyContextFromRoot(self.context)).copy()

    def release_phase(self) -> int:
        rel = self.controller.release
        return int(rel.phase(rel.GetMyContextFromRoot(self.context)))

    def release_status(self) -> str:
        """The release logic's phase by name and whether it released after the load
        transfer, in words (:func:`describe_release`)."""
        rel = self.controller.release
        rctx = rel.GetMyContextFromRoot(self.context)
        return describe_release(rel.phase(rctx), rel.events(rctx))

    def run_realtime(self, duration: float | None = None, should_stop=lambda: False,
                     log=print, log_period: float = 1.0, stop_when_done: bool = True) -> str:
        """Run until ``duration`` s, ``should_stop()`` (then stop smoothly: decelerate, hold,
        gripper closed, and return once at rest), or the handover is over (released and
        retracted); returns why it ended.

        The controller's clock is the robot's: each new status advances it by the status's
        time stamp's advance (the first status maps to the next cycle: a real robot's stamps
        may count from any epoch), and a cycle runs at once. Without a status for longer than
        the watchdog's ``max_status_age`` of wall time, the clock runs on the wall clock (every
        command period) so that the watchdog sees the status age grow and holds the arm. With
        a real robot both clocks run alike; a mock robot simulating slower than real time is
        then simply a slower world, not a stale one.
        """
        period = self.controller.station.limiter.time_step
        max_gap = self.controller.station.watchdog.max_status_age
        next_log, reason = self.time + log_period, "duration"
        stopping_since = None
        last_status_wall = time.monotonic()
        last_stamp = clock_offset = None
        while True:
            # A status that arrived while the last cycle ran (the diagram's LCM interface
            # handles messages too) is served at once; otherwise wait for one. Other messages
            # (mocap, gripper, F/T) that arrive meanwhile are read into the diagram at once,
            # so that the next cycle's first phase has only the status left to read.
            deadline = time.monotonic() + period
            while self.latest_status_time == last_stamp and time.monotonic() < deadline:
                if self.lcm.HandleSubscriptions(1) and self.latest_status_time == last_stamp:
                    self.simulator.AdvanceTo(self.time + ABSORB_STEP)
            now = time.monotonic()
            stamp = self.latest_status_time
            next_cycle = (self.time if self.last_cycle is None else self.last_cycle) + period
            if stamp is not None and stamp != last_stamp:
                if clock_offset is None:
                    clock_offset = stamp - next_cycle
                last_stamp, last_status_wall = stamp, now
                self.step(max(stamp - clock_offset, next_cycle))
            elif now - last_status_wall > max_gap:
                self.step(next_cycle)
            else:
                continue
            t = self.time
            if t >= next_log:
                next_log = t + log_period
                log(f"t={t:6.2f} s  {MessageMonitor.format(self.monitor.report())}  fault "
                    f"{self.safety()['fault']}  release phase {self.release_status()}")
            if stopping_since is None and should_stop():
                self.request_stop()
                stopping_since, reason = t, "stopped"
                log(f"t={t:6.2f} s  stop requested: decelerating, gripper kept closed")
            if stopping_since is not None:
                lim = self.controller.station.limiter
                v = lim.GetOutputPort("velocity_command").Eval(lim.GetMyContextFromRoot(
                    self.context))
                if float(np.max(np.abs(v))) < 1e-4 and t - stopping_since > 0.05:
                    return reason
                if t - stopping_since > 5.0:
                    return reason
                continue
            if duration is not None and t >= duration:
                return "duration"
            if stop_when_done and self.handover_done():
                return "done"

    def handover_done(self) -> bool:
        """Released (or timed out) and the retreat has ended near the start position."""
        rel = self.controller.release
        rctx = rel.GetMyContextFromRoot(self.context)
        ev = rel.events(rctx)
        if not math.isfinite(ev["retract"]):
            return False
        q = self.commanded_position()
        return self.time - ev["retract"] > 1.0 and (
            float(np.max(np.abs(q - self.controller.q_start))) < 0.05
            or (rel.phase(rctx) == ReleasePhase.TIMED_OUT and self.time - ev["retract"] > 4.0)
        )


def released_after_load_transfer(events: dict) -> bool:
    """The release logic let go (``release``) at or after its load-transfer event."""
    release, transfer = events.get("release", math.nan), events.get("load_transfer", math.nan)
    return math.isfinite(release) and math.isfinite(transfer) and transfer <= release


def describe_release(phase, events: dict) -> str:
    """The release phase by name and what it did, for the console: e.g. ``retract
    (released after the load transfer)``, ``load transfer (not released yet)``, ``timed
    out (not released: kept the object)``."""
    name = ReleasePhase(int(phase)).name.lower().replace("_", " ")
    if math.isfinite(events.get("release", math.nan)):
        how = ("released after the load transfer" if released_after_load_transfer(events)
               else "released without a load transfer")
    elif int(phase) == ReleasePhase.TIMED_OUT:
        how = "not released: kept the object"
    else:
        how = "not released yet"
    return f"{name} ({how})"


def latency_summary(values) -> dict:
    """Median and 99th percentile (ms) of a list of durations in s."""
    a = 1e3 * np.asarray(values, float)
    if a.size == 0:
        return {"n": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    return {"n": int(a.size), "median_ms": float(np.median(a)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max())}


class SigintStop:
    """Context manager: SIGINT sets ``requested`` instead of raising (a second one raises)."""

    def __init__(self):
        self.requested = False

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self):
        self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._old)
        return False
