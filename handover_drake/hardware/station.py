"""The LCM hardware station and the giver's controller diagram on it.

:func:`add_hardware_station` adds a subdiagram ``hardware_station`` that speaks to a real (or
mock) robot over LCM and exports the port names of the simulated station
(``scenario/station.py``, after RussTedrake/manipulation's hardware station)::

    inputs   giver.position (7, rad)           -> limits -> IIWA_COMMAND (position mode)
             giver.gripper.position (4)        -> width  -> SCHUNK_WSG_COMMAND
             stop (1)                          SIGINT: decelerate, hold, keep the grip
    outputs  giver.state_estimated (14)        [q; v] from IIWA_STATUS
             giver.wrist_wrench (6)            [torque; force] on the hand, world, from the
                                               status's external joint torques via the
                                               hand Jacobian
             giver.gripper.state (2), giver.gripper.force (1)   from SCHUNK_WSG_STATUS
             giver.hand_pose (7)               forward kinematics of the measured joints
             receiver.hand_pose (7)            HANDOVER_MOCAP through the calibration
             safety.motion_scale (1), safety.keep_grip (1), safety.fault (1),
             safety.status_age (1), safety.pose_age (1), safety.counts (2)  the watchdog

Every joint command passes the station's :class:`~handover_drake.systems.command_limits.
CommandLimiter` (position, velocity, acceleration limits; its first command is the measured
position) and the :class:`~handover_drake.systems.watchdog.Watchdog` (stale hand pose or
status: decelerate and hold; ``stop``: the same for good with the gripper kept closed).

:func:`build_hardware_controller` wires the giver's controllers of the simulation (DS source,
velocity filter, differential IK, wrist load, release logic, gripper command, coordinator;
``handover_drake/systems``) to it; :class:`HardwareControllerLoop` runs it, one cycle per
robot status, publishing the command right after the status is read.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import time

import numpy as np
from drake import (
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
from pydrake.systems.primitives import Adder, LogVectorOutput, Multiplexer

from handover_drake.errors import HandoverError
from handover_drake.hardware import channels as ch
from handover_drake.hardware.lcmtypes import mocap_frame_t
from handover_drake.hardware.systems import (
    ArmFramePose,
    FingerTargetsToWsgWidth,
    JointTorqueWristWrench,
    MocapHandPose,
    PerceivedJointGrasp,
    ScaleProduct,
    WristWrenchLoad,
)
from handover_drake.scenario import station as st
from handover_drake.systems import (
    AddDSVelocitySource,
    AddReleaseLogic,
    AddVelocityFilter,
    GripperCommand,
)
from handover_drake.systems.command_limits import CommandLimiter
from handover_drake.systems.ik import AddDifferentialIK
from handover_drake.systems.watchdog import Watchdog


@dataclasses.dataclass
class HardwareConfig:
    """Settings of the hardware controller that the simulation does not have."""

    #: Command period (the robot's status period), s.
    command_period: float = 0.005
    #: The hand pose may be this old before the giver decelerates and holds, s.
    max_pose_age: float = 0.1
    #: The robot status may be this old before the commands hold, s.
    max_status_age: float = 0.05
    #: Deceleration of the DS twist to rest on a fault, and its ramp back, s.
    deceleration_time: float = 0.3
    resume_time: float = 0.5
    #: Joint acceleration limit, rad/s², and the fraction of the model's velocity limits and
    #: the margin inside its position limits (rad) that commands may use.
    max_joint_acceleration: float = 20.0
    velocity_fraction: float = 0.9
    position_margin: float = 0.02
    #: The perceived joint grasp: the giver's hand within this distance of its target (the
    #: tracked hand with the grasp offset), m, for this long, s.
    grasp_reach_distance: float = 0.03
    grasp_dwell_time: float = 0.9
    #: WSG force limit sent with every gripper command, N.
    gripper_force_limit: float = 40.0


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


def add_hardware_station(builder, lcm, scenario, calibration,
                         config: HardwareConfig | None = None, q_initial=None) -> HardwareStation:
    """Add the LCM hardware station subdiagram ``hardware_station`` to ``builder``."""
    config = config or HardwareConfig()
    s = scenario
    dt = config.command_period
    b = DiagramBuilder()
    b.AddSystem(LcmInterfaceSystem(lcm)).set_name("lcm_interface")
    X_WB = st.pose_from_config(s.giver.base_xyz, s.giver.base_rpy_deg)
    control_plant, control_grasp = st.add_control_arm(X_WB)

    status_sub = b.AddSystem(LcmSubscriberSystem.Make(ch.IIWA_STATUS, lcmt_iiwa_status, lcm,
                                                      use_cpp_serializer=True))
    status_sub.set_name("iiwa_status_subscriber")
    status = b.AddSystem(IiwaStatusReceiver(7))
    status.set_name("iiwa_status_receiver")
    b.Connect(status_sub.get_output_port(), status.get_input_port())
    state = b.AddSystem(Multiplexer([7, 7]))
    state.set_name("giver_state_estimated")
    b.Connect(status.GetOutputPort("position_measured"), state.get_input_port(0))
    b.Connect(status.GetOutputPort("velocity_estimated"), state.get_input_port(1))
    b.ExportOutput(state.get_output_port(), "giver.state_estimated")

    hand = b.AddSystem(ArmFramePose(control_plant, control_grasp, st.GIVER_HAND_IN_GRASP))
    hand.set_name("giver_hand_kinematics")
    b.Connect(status.GetOutputPort("position_measured"), hand.GetInputPort("position_measured"))
    b.ExportOutput(hand.GetOutputPort("pose"), "giver.hand_pose")
    wrench = b.AddSystem(JointTorqueWristWrench(control_plant, control_grasp))
    wrench.set_name("giver_wrist_wrench")
    b.Connect(status.GetOutputPort("position_measured"),
              wrench.GetInputPort("position_measured"))
    b.Connect(status.GetOutputPort("torque_external"), wrench.GetInputPort("torque_external"))
    b.ExportOutput(wrench.GetOutputPort("wrist_wrench"), "giver.wrist_wrench")

    mocap_sub = b.AddSystem(LcmSubscriberSystem.Make(ch.MOCAP, mocap_frame_t, lcm))
    mocap_sub.set_name("mocap_subscriber")
    receiver_hand = b.AddSystem(MocapHandPose(X_WB @ calibration.X_BM, calibration.hand_body,
                                              dt))
    receiver_hand.set_name("receiver_tracked_hand")
    b.Connect(mocap_sub.get_output_port(), receiver_hand.GetInputPort("mocap_frame"))
    b.ExportOutput(receiver_hand.GetOutputPort("pose"), "receiver.hand_pose")

    wsg_sub = b.AddSystem(LcmSubscriberSystem.Make(ch.WSG_STATUS, lcmt_schunk_wsg_status, lcm,
                                                   use_cpp_serializer=True))
    wsg_sub.set_name("wsg_status_subscriber")
    wsg = b.AddSystem(SchunkWsgStatusReceiver())
    wsg.set_name("wsg_status_receiver")
    b.Connect(wsg_sub.get_output_port(), wsg.get_input_port())
    b.ExportOutput(wsg.GetOutputPort("state"), "giver.gripper.state")
    b.ExportOutput(wsg.GetOutputPort("force"), "giver.gripper.force")

    watchdog = b.AddSystem(Watchdog(dt, config.max_pose_age, config.max_status_age,
                                    config.deceleration_time, config.resume_time, dt / 2))
    watchdog.set_name("watchdog")
    b.Connect(status.GetOutputPort("time_measured"), watchdog.GetInputPort("status_stamp"))
    b.Connect(receiver_hand.GetOutputPort("stamp"), watchdog.GetInputPort("pose_stamp"))
    b.ExportInput(watchdog.GetInputPort("stop"), "stop")
    for name in ("motion_scale", "keep_grip", "fault", "status_age", "pose_age", "counts"):
        b.ExportOutput(watchdog.GetOutputPort(name), f"safety.{name}")

    q_min, q_max, v_max, a_max = arm_limits(control_plant, config)
    limiter = b.AddSystem(CommandLimiter(q_min, q_max, v_max, a_max, dt, q_initial, dt / 2))
    limiter.set_name("command_limiter")
    b.ExportInput(limiter.GetInputPort("position_desired"), "giver.position")
    b.Connect(watchdog.GetOutputPort("hold"), limiter.GetInputPort("hold"))
    b.ExportOutput(limiter.GetOutputPort("position_command"), "giver.position_commanded")
    publisher = b.AddSystem(IiwaCommandPublisher(lcm))
    publisher.set_name("iiwa_command_publisher")
    b.Connect(limiter.GetOutputPort("position_command"), publisher.GetInputPort("position"))
    b.Connect(status.GetOutputPort("time_measured"), publisher.GetInputPort("time"))

    _, half_width, _ = st.OBJECTS[s.object]
    closed_width = 2.0 * max(half_width - st.FINGER_SQUEEZE, 0.0)
    width = b.AddSystem(FingerTargetsToWsgWidth(closed_width))
    width.set_name("wsg_width_command")
    b.ExportInput(width.GetInputPort("desired_state"), "giver.gripper.position")
    b.Connect(watchdog.GetOutputPort("keep_grip"), width.GetInputPort("keep_grip"))
    wsg_pub = b.AddSystem(WsgCommandPublisher(lcm, config.gripper_force_limit))
    wsg_pub.set_name("wsg_command_publisher")
    b.Connect(width.GetOutputPort("position"), wsg_pub.GetInputPort("position"))
    b.ExportOutput(width.GetOutputPort("position"), "giver.gripper.width_commanded")

    diagram = b.Build()
    diagram.set_name("hardware_station")
    builder.AddSystem(diagram)
    return HardwareStation(diagram, control_plant, control_grasp, limiter, watchdog, publisher,
                           wsg_pub, X_WB)


@dataclasses.dataclass
class HardwareController:
    """The controller diagram on the hardware station."""

    diagram: object
    station: HardwareStation
    scenario: object
    q_start: np.ndarray
    systems: dict
    loggers: dict


def build_hardware_controller(lcm, scenario, calibration, q_measured, model=None,
                              config: HardwareConfig | None = None) -> HardwareController:
    """The giver's controllers (those of the simulation) wired to the LCM hardware station.

    ``q_measured`` (7, rad) is the robot's first measured position: the differential IK
    starts there (and retracts there), as does the command limiter (first command = measured
    position).
    """
    from handover_drake.scenario.builder import (
        GiverCoordinator,
        hand_target_offset,
        load_pose_ds,
    )

    config = config or HardwareConfig()
    s = scenario
    q_measured = np.asarray(q_measured, float)
    builder = DiagramBuilder()
    hw = add_hardware_station(builder, lcm, s, calibration, config, q_measured)
    station = hw.diagram
    out = station.GetOutputPort

    pose_ds = load_pose_ds(model, s, s.giver.speed_scale)
    ds = AddDSVelocitySource(builder, pose_ds, hand_target_offset(s.grasp_separation, True),
                             name="giver_ds")
    # The DS is closed on the commanded hand (forward kinematics of the limited joint
    # commands), as for any position-controlled arm: the robot's tracking lag and the
    # network's jitter then stay out of the DS loop. Measured poses feed the joint grasp.
    commanded_hand = builder.AddSystem(ArmFramePose(hw.control_plant, hw.control_grasp,
                                                    st.GIVER_HAND_IN_GRASP))
    commanded_hand.set_name("giver_commanded_hand")
    builder.Connect(out("giver.position_commanded"),
                    commanded_hand.GetInputPort("position_measured"))
    builder.Connect(commanded_hand.GetOutputPort("pose"), ds.GetInputPort("hand_pose"))
    builder.Connect(out("receiver.hand_pose"), ds.GetInputPort("target_pose"))
    vfilter = AddVelocityFilter(builder, s.control_period, s.velocity_filter_time_constant,
                                "giver_velocity_filter")
    builder.Connect(ds.GetOutputPort("twist"), vfilter.GetInputPort("twist_desired"))
    lo, hi = hw.control_plant.GetPositionLowerLimits(), hw.control_plant.GetPositionUpperLimits()
    if np.any(q_measured < lo) or np.any(q_measured > hi):
        raise HandoverError(
            f"the robot's measured joints {np.degrees(q_measured).round(1).tolist()}° are "
            "outside the model's limits; jog the arm inside them before starting"
        )
    ik = AddDifferentialIK(
        builder, hw.control_plant, hw.control_grasp, s.control_period,
        np.clip(q_measured, lo + 0.021, hi - 0.021), name="giver_diff_ik",
        max_hand_speed=s.max_hand_speed, max_hand_rotation_speed=s.max_hand_rotation_speed,
    )
    builder.Connect(vfilter.GetOutputPort("twist_command"), ik.GetInputPort("twist_command"))
    builder.Connect(ik.GetOutputPort("position_desired"), station.GetInputPort("giver.position"))

    load = builder.AddSystem(WristWrenchLoad(s.sensing_period, s.release.load_time_constant))
    load.set_name("giver_wrist_load")
    builder.Connect(out("giver.wrist_wrench"), load.GetInputPort("wrist_wrench"))
    release = AddReleaseLogic(
        builder, load, s.sensing_period, name="release_logic",
        release_threshold=s.release.zero_crossing_threshold,
        debounce_time=s.release.debounce_time, transfer_timeout=s.release.timeout,
        deceleration_time=s.release.stop_time,
    )
    grasp = builder.AddSystem(PerceivedJointGrasp(
        s.control_period, config.grasp_reach_distance, config.grasp_dwell_time))
    grasp.set_name("perceived_joint_grasp")
    builder.Connect(out("giver.hand_pose"), grasp.GetInputPort("hand_pose"))
    builder.Connect(ds.GetOutputPort("target"), grasp.GetInputPort("target_pose"))
    builder.Connect(grasp.GetOutputPort("joint_grasp"), release.GetInputPort("joint_grasp"))
    gate = builder.AddSystem(GiverCoordinator())
    gate.set_name("giver_coordinator")
    for name in ("motion_scale", "retract", "grip"):
        builder.Connect(release.GetOutputPort(name), gate.GetInputPort(name))
    builder.Connect(grasp.GetOutputPort("receiver_motion_scale"),
                    gate.GetInputPort("receiver_motion_scale"))
    builder.Connect(grasp.GetOutputPort("joint_grasp"), gate.GetInputPort("joint_grasp"))
    speed = builder.AddSystem(ScaleProduct())
    speed.set_name("giver_speed_scale")
    builder.Connect(gate.GetOutputPort("speed_scale"), speed.get_input_port(0))
    builder.Connect(out("safety.motion_scale"), speed.get_input_port(1))
    builder.Connect(speed.get_output_port(), ds.GetInputPort("speed_scale"))
    builder.Connect(gate.GetOutputPort("retract"), ik.GetInputPort("retract"))

    _, half_width, _ = st.OBJECTS[s.object]
    closed = np.full(2, max(half_width - st.FINGER_SQUEEZE, 0.0))
    gripper = builder.AddSystem(GripperCommand(
        np.full(2, st.FINGER_OPEN), closed, closing_speed=0.2, opening_speed=1.0,
        time_step=s.control_period, initially_closed=True))
    gripper.set_name("giver_gripper_command")
    grip = builder.AddSystem(Adder(2, 1))
    grip.set_name("giver_grip_or_keep")
    builder.Connect(release.GetOutputPort("grip"), grip.get_input_port(0))
    builder.Connect(out("safety.keep_grip"), grip.get_input_port(1))
    builder.Connect(grip.get_output_port(), gripper.GetInputPort("grip"))
    builder.Connect(gripper.GetOutputPort("desired_state"),
                    station.GetInputPort("giver.gripper.position"))
    builder.ExportInput(station.GetInputPort("stop"), "stop")

    period = 0.01
    loggers = {
        "giver_pose": LogVectorOutput(out("giver.hand_pose"), builder, period),
        "receiver_pose": LogVectorOutput(out("receiver.hand_pose"), builder, period),
        "giver_load": LogVectorOutput(load.GetOutputPort("load"), builder, period),
        "release_phase": LogVectorOutput(release.GetOutputPort("phase"), builder, period),
        "joint_grasp": LogVectorOutput(grasp.GetOutputPort("joint_grasp"), builder, period),
        "motion_scale": LogVectorOutput(out("safety.motion_scale"), builder, period),
        "fault": LogVectorOutput(out("safety.fault"), builder, period),
        "giver_twist_command": LogVectorOutput(vfilter.GetOutputPort("twist_command"), builder,
                                               period),
    }
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name("hardware_handover")
    return HardwareController(
        diagram=diagram, station=hw, scenario=s, q_start=q_measured,
        systems={"ds": ds, "filter": vfilter, "ik": ik, "load": load, "release": release,
                 "joint_grasp": grasp, "coordinator": gate, "gripper": gripper},
        loggers=loggers,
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


class HardwareControllerLoop:
    """Runs a :class:`HardwareController`: one cycle per robot status.

    Each :meth:`step` advances the controller diagram to time ``t`` (the LCM messages that
    arrived are read, the periodic controllers and the limiter update) and publishes the
    joint and gripper commands at once. :meth:`run_realtime` waits for each status (or the
    command period, whichever comes first) on the wall clock and records the latency from
    the status's arrival to the command's publication and the time each cycle took.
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
        self.cycle_times: list[float] = []
        self.latest_status_time = None
        lcm.Subscribe(ch.IIWA_STATUS, self._on_status)
        self._last_handled = 0

    def _on_status(self, data) -> None:
        self.status_arrivals.append(time.perf_counter())
        self.latest_status_time = lcmt_iiwa_status.decode(data).utime * 1e-6

    @property
    def time(self) -> float:
        return self.context.get_time()

    def request_stop(self) -> None:
        """Stop for good: decelerate, hold, keep the gripper closed."""
        self._stop_port.FixValue(self.context, [1.0])

    def step(self, t: float) -> None:
        """One cycle for the status of robot time ``t``: the command first, then the rest.

        The station's limiter and watchdog tick half a period after the status (their
        ``offset``), the controllers on the period: so the diagram is first advanced to
        ``t + offset`` (the new status is read, the limiter steps), the commands are published
        at once, and only then is it advanced to ``t + period``, where the DS, the filter, the
        differential IK and the release logic update, before the next status arrives.
        """
        t0 = time.perf_counter()
        st_ = self.controller.station
        target = t + st_.limiter.offset
        if target > self.context.get_time():
            self.simulator.AdvanceTo(target)
        for pub in (st_.command_publisher, st_.gripper_publisher):
            pub.ForcedPublish(pub.GetMyContextFromRoot(self.context))
        t1 = time.perf_counter()
        new = self.status_arrivals[self._last_handled:]
        if new:
            self.latencies.append(t1 - new[-1])
            self._last_handled = len(self.status_arrivals)
        self.simulator.AdvanceTo(t + st_.limiter.time_step)
        self.cycle_times.append(time.perf_counter() - t0)

    def safety(self) -> dict:
        st_ = self.controller.station
        wctx = st_.watchdog.GetMyContextFromRoot(self.context)
        return {
            "fault": int(st_.watchdog.GetOutputPort("fault").Eval(wctx)[0]),
            "status_age_s": float(st_.watchdog.GetOutputPort("status_age").Eval(wctx)[0]),
            "pose_age_s": float(st_.watchdog.GetOutputPort("pose_age").Eval(wctx)[0]),
            "counts": st_.watchdog.GetOutputPort("counts").Eval(wctx).tolist(),
            "motion_scale": float(st_.watchdog.GetOutputPort("motion_scale").Eval(wctx)[0]),
        }

    def commanded_position(self) -> np.ndarray:
        lim = self.controller.station.limiter
        return lim.GetOutputPort("position_command").Eval(
            lim.GetMyContextFromRoot(self.context)).copy()

    def release_phase(self) -> int:
        rel = self.controller.systems["release"]
        return int(rel.phase(rel.GetMyContextFromRoot(self.context)))

    def run_realtime(self, duration: float | None = None, should_stop=lambda: False,
                     log=print, log_period: float = 1.0, stop_when_done: bool = True) -> str:
        """Run until ``duration`` s, ``should_stop()`` (then stop smoothly: decelerate, hold,
        gripper closed, and return once at rest), or the handover is over (released and
        retracted); returns why it ended.

        The controller's clock is the robot's: each new status advances it to the status's
        time stamp, and a cycle runs at once. Without a status for longer than the watchdog's
        ``max_status_age`` of wall time, the clock runs on the wall clock (every command
        period) so that the watchdog sees the status age grow and holds the arm. With a real
        robot both clocks run alike; a mock robot simulating slower than real time is then
        simply a slower world, not a stale one.
        """
        period = self.controller.station.limiter.time_step
        max_gap = self.controller.station.watchdog.max_status_age
        next_log, last_counts, reason = self.time + log_period, None, "duration"
        stopping_since = None
        last_status_wall = time.monotonic()
        last_stamp = None
        while True:
            deadline = time.monotonic() + period
            n0 = len(self.status_arrivals)
            while len(self.status_arrivals) == n0 and time.monotonic() < deadline:
                self.lcm.HandleSubscriptions(1)
            now = time.monotonic()
            stamp = self.latest_status_time
            if stamp is not None and stamp != last_stamp:
                last_stamp, last_status_wall = stamp, now
                self.step(max(stamp, self.time))
            elif now - last_status_wall > max_gap:
                self.step(self.time)
            else:
                continue
            t = self.time
            if t >= next_log:
                s = self.safety()
                counts = np.array(s["counts"])
                rate = (counts - last_counts) / log_period if last_counts is not None else counts
                last_counts, next_log = counts, t + log_period
                log(f"t={t:6.2f} s  {ch.IIWA_STATUS} {rate[0]:5.0f} Hz age "
                    f"{1e3 * s['status_age_s']:6.1f} ms  {ch.MOCAP} {rate[1]:5.0f} Hz age "
                    f"{1e3 * s['pose_age_s']:6.1f} ms  fault {s['fault']}  release phase "
                    f"{self.release_phase()}")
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
        from handover_drake.systems.release import ReleasePhase

        rel = self.controller.systems["release"]
        rctx = rel.GetMyContextFromRoot(self.context)
        ev = rel.events(rctx)
        if not math.isfinite(ev["retract"]):
            return False
        q = self.commanded_position()
        return self.time - ev["retract"] > 1.0 and (
            float(np.max(np.abs(q - self.controller.q_start))) < 0.05
            or (rel.phase(rctx) == ReleasePhase.TIMED_OUT and self.time - ev["retract"] > 4.0)
        )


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
