"""The controllers on a (mock) robot over LCM: calibration, command limits, watchdog, wrist
wrench from joint torques, and end-to-end handovers judged from the mock robot's simulation."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from handover_drake.hardware.calibration import (
    CalibrationError,
    MocapCalibration,
    estimate_rigid_transform,
    load_calibration,
    save_calibration,
)
from handover_drake.hardware.systems import wrench_from_joint_torques
from handover_drake.scenario import load_scenario
from handover_drake.scenario.objects import OBJECTS
from handover_drake.scenario.station import FINGER_SQUEEZE, add_control_arm
from handover_drake.systems.command_limits import limit_step
from handover_drake.systems.watchdog import POSE_STALE, STATUS_STALE, Watchdog

# -- calibration -----------------------------------------------------------------------------


def test_kabsch_recovers_a_rigid_transform_from_noisy_point_pairs():
    rng = np.random.default_rng(0)
    X_BM = RigidTransform(RollPitchYaw(1.2, -0.4, 2.5), [0.9, -0.3, -0.6])
    p_M = rng.uniform(-1.0, 1.0, (8, 3))
    p_B = p_M @ X_BM.rotation().matrix().T + X_BM.translation() + rng.normal(0, 5e-4, (8, 3))
    X, rms = estimate_rigid_transform(p_M, p_B)
    assert np.allclose(X.GetAsMatrix4(), X_BM.GetAsMatrix4(), atol=2e-3)
    assert 1e-4 < rms < 1.5e-3
    assert np.isclose(np.linalg.det(X.rotation().matrix()), 1.0)


def test_kabsch_never_returns_a_reflection_and_rejects_degenerate_points():
    p_M = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    p_B = p_M * np.array([1.0, 1.0, -1.0])  # a mirror image: no rotation fits it exactly
    X, rms = estimate_rigid_transform(p_M, p_B)
    assert np.isclose(np.linalg.det(X.rotation().matrix()), 1.0) and rms > 0.1
    with pytest.raises(CalibrationError, match="one line"):
        estimate_rigid_transform(np.outer(np.arange(4.0), [1, 2, 3]), np.zeros((4, 3)))
    with pytest.raises(CalibrationError, match="too few"):
        estimate_rigid_transform(np.zeros((2, 3)), np.zeros((2, 3)))


def test_calibrate_command_writes_a_yaml_that_loads_back(tmp_path):
    from handover_drake.cli import main

    X_BM = RigidTransform(RollPitchYaw(np.pi / 2, 0.0, 2.6), [1.0, -0.5, -0.6])
    p_M = np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0], [0, 0, 0.5], [0.3, 0.4, 0.2]])
    p_B = p_M @ X_BM.rotation().matrix().T + X_BM.translation()
    csv = tmp_path / "pairs.csv"
    csv.write_text("mx,my,mz,bx,by,bz\n" + "\n".join(
        ",".join(f"{v:.9f}" for v in np.concatenate([a, b])) for a, b in zip(p_M, p_B,
                                                                               strict=True)))
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "--points", str(csv), "--out", str(out)]) == 0
    cal = load_calibration(out)
    assert np.allclose(cal.X_BM.GetAsMatrix4(), X_BM.GetAsMatrix4(), atol=1e-6)
    assert cal.num_points == 5 and cal.rms_residual < 1e-6
    save_calibration(MocapCalibration.from_transform(X_BM), tmp_path / "b.yaml")
    assert np.allclose(load_calibration(tmp_path / "b.yaml").X_BM.GetAsMatrix4(),
                       X_BM.GetAsMatrix4(), atol=1e-9)
    (tmp_path / "bad.yaml").write_text("mocap_in_base: {xyz: [1, 2]}\n")
    with pytest.raises(CalibrationError, match="3 finite numbers"):
        load_calibration(tmp_path / "bad.yaml")


def test_hardware_config_yaml_and_its_command_line_overrides(tmp_path):
    import argparse

    from handover_drake.apps.hardware_commands import _hardware_config
    from handover_drake.errors import HandoverError
    from handover_drake.hardware.config import load_hardware_config

    f = tmp_path / "hw.yaml"
    f.write_text("ft_channel: WRIST_FT\nmax_pose_age: 0.2\n"
                 "ft_sensor_in_flange: {xyz: [0, 0, 0.03], rpy_deg: [0, 0, 90]}\n")
    c = load_hardware_config(f)
    assert c.ft_channel == "WRIST_FT" and c.max_pose_age == 0.2
    assert np.allclose(c.X_FS.translation(), [0, 0, 0.03])
    args = argparse.Namespace(hardware_config=str(f), max_pose_age=None, max_status_age=0.3,
                              ft_channel="OTHER_FT")
    c = _hardware_config(args)
    assert (c.ft_channel, c.max_pose_age, c.max_status_age) == ("OTHER_FT", 0.2, 0.3)
    f.write_text("ft_chanel: WRIST_FT\n")
    with pytest.raises(HandoverError, match="ft_chanel"):
        load_hardware_config(f)
    f.write_text("max_ft_age: -1\n")
    with pytest.raises(HandoverError, match="max_ft_age must be a positive"):
        load_hardware_config(f)


# -- limits, watchdog, wrench ---------------------------------------------------------------


def test_limited_commands_never_exceed_position_velocity_and_acceleration_limits():
    rng = np.random.default_rng(1)
    n, dt = 7, 0.005
    q_min, q_max = -np.full(n, 2.0), np.full(n, 2.0)
    v_max, a_max = np.full(n, 1.5), np.full(n, 20.0)
    q, v = np.zeros(n), np.zeros(n)
    qs, vs = [q], [v]
    far = rng.uniform(-4.0, 4.0, n)
    for k in range(3000):
        # Targets far outside the limits held for 1.5 s, random jumps, and holds.
        if k % 300 == 0:
            far = rng.uniform(-4.0, 4.0, n)
        q_d = far if k % 600 < 300 else q + rng.normal(0, 0.5, n)
        q, v = limit_step(q, v, q_d, dt, q_min, q_max, v_max, a_max, hold=(k % 700 > 650))
        qs.append(q)
        vs.append(v)
    qs, vs = np.array(qs), np.array(vs)
    assert np.all(qs >= q_min - 1e-12) and np.all(qs <= q_max + 1e-12)
    assert np.all(np.abs(np.diff(qs, axis=0)) / dt <= v_max + 1e-9)
    assert np.all(np.abs(np.diff(vs, axis=0)) / dt <= a_max + 1e-6)
    assert np.max(np.abs(qs)) > 1.9  # the limits were reached, not merely avoided


def test_watchdog_decelerates_on_a_stale_pose_and_holds_on_a_stale_status():
    builder = DiagramBuilder()
    dog = builder.AddSystem(Watchdog(0.005, max_pose_age=0.1, max_status_age=0.05,
                                     deceleration_time=0.3, resume_time=0.5))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = dog.GetMyContextFromRoot(sim.get_mutable_context())
    scale = []
    for k in range(400):  # 2 s: pose frames stop between 0.5 and 1.1 s, status at 1.5-1.6 s
        t = k * 0.005
        dog.GetInputPort("status_stamp").FixValue(ctx, [t if not 1.5 <= t < 1.6 else 1.5])
        dog.GetInputPort("pose_stamp").FixValue(ctx, [int(t * 120) if not 0.5 <= t < 1.1
                                                      else 60])
        sim.AdvanceTo(t)
        scale.append((t, dog.GetOutputPort("motion_scale").Eval(ctx)[0],
                      dog.GetOutputPort("hold").Eval(ctx)[0],
                      dog.GetOutputPort("fault").Eval(ctx)[0],
                      dog.GetOutputPort("keep_grip").Eval(ctx)[0]))
    s = np.array(scale)
    at = {round(r[0], 3): r for r in s}
    assert at[0.5][1] == 1.0 and at[0.55][3] == 0  # fresh; 50 ms old is not stale
    assert int(at[0.62][3]) & POSE_STALE and at[0.62][2] == 0  # stale pose: no joint hold
    assert at[1.0][1] == 0.0  # decelerated to rest within 0.3 s
    assert at[1.45][1] > 0.5  # resumes once fresh poses return
    assert int(at[1.58][3]) & STATUS_STALE and at[1.58][2] == 1.0  # stale status: hold
    assert at[1.58][4] == 1.0 and at[0.62][4] == 0.0 and at[1.8][4] == 0.0  # grip kept then
    assert np.all(np.diff(s[:, 1]) <= 0.005 / 0.3 + 1e-12)  # smooth, never a step


def test_wrist_wrench_from_joint_torques_inverts_the_hand_jacobian():

    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, np.radians([43.8, 76.0, -27.4, -112.0, -133.1, 73.8, 22.1]))
    from pydrake.multibody.tree import JacobianWrtVariable

    J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, grasp, np.zeros(3),
                                          plant.world_frame(), plant.world_frame())
    W = np.array([0.1, -0.2, 0.05, 0.0, 0.0, -2.943])  # a 300 g object's weight and a twist
    assert np.allclose(wrench_from_joint_torques(J, J.T @ W), W, atol=1e-4)


def test_ft_reading_is_the_tools_wrench_on_a_turned_and_offset_sensor():
    from handover_drake.hardware.systems import ft_reading_from_wrench, wrench_on_tool_from_ft

    X_WF = RigidTransform(RollPitchYaw(0.3, -1.1, 2.0), [0.4, 0.2, 0.9])
    X_WS = X_WF @ RigidTransform(RollPitchYaw(np.pi, 0.0, np.pi / 2), [0.01, 0.0, 0.03])
    # A 1 kg tool hanging still, its centre of mass 10 cm from the flange along world x: the
    # arm holds it up with 9.81 N and the torque of that weight about the flange.
    c = np.array([0.1, 0.0, 0.0])
    f_up = np.array([0.0, 0.0, 9.81])
    W = np.concatenate([-np.cross(c, -f_up), f_up])  # torque balancing the weight's moment
    r = ft_reading_from_wrench(W, X_WS, X_WF.translation())
    R_WS = X_WS.rotation().matrix()
    assert np.allclose(R_WS @ r[3:], [0.0, 0.0, -9.81])  # the tool pulls the sensor down
    # ... and turns it about the sensor's origin as the weight at c does.
    r_S = c - (X_WS.translation() - X_WF.translation())
    assert np.allclose(R_WS @ r[:3], np.cross(r_S, [0.0, 0.0, -9.81]))
    assert np.allclose(wrench_on_tool_from_ft(r, X_WS, X_WF.translation()), W)


def test_watchdog_on_a_stale_ft_reading_decelerates_and_keeps_the_grip():
    from handover_drake.systems.watchdog import WRENCH_STALE

    builder = DiagramBuilder()
    dog = builder.AddSystem(Watchdog(0.005, max_pose_age=0.1, max_status_age=0.05,
                                     max_wrench_age=0.05))
    sim = Simulator(builder.Build())
    ctx = dog.GetMyContextFromRoot(sim.get_mutable_context())
    rows = []
    for k in range(300):  # F/T readings stop between 0.5 and 1.0 s
        t = k * 0.005
        dog.GetInputPort("status_stamp").FixValue(ctx, [t])
        dog.GetInputPort("pose_stamp").FixValue(ctx, [k])
        dog.GetInputPort("wrench_stamp").FixValue(ctx, [t if not 0.5 <= t < 1.0 else 0.5])
        sim.AdvanceTo(t)
        rows.append([t] + [dog.GetOutputPort(n).Eval(ctx)[0]
                           for n in ("motion_scale", "hold", "keep_grip", "fault")])
    at = {round(r[0], 3): r for r in rows}
    assert at[0.5][1] == 1.0 and at[0.5][3] == 0.0 and at[0.54][4] == 0  # fresh
    assert int(at[0.6][4]) == WRENCH_STALE and at[0.6][3] == 1.0 and at[0.6][2] == 0.0
    assert at[0.95][1] == 0.0  # at rest, the gripper kept closed
    assert at[1.2][3] == 0.0 and 0.0 < at[1.2][1] < 1.0  # readings back: resuming
    assert dog.GetOutputPort("counts").Eval(ctx)[2] > 150


# -- end to end over memq:// (one process, lockstep) ----------------------------------------


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("replay_human")


def _record_commands(run):
    sent = []
    pub = run.loop.controller.station.command_publisher

    def on_step(r):
        if pub.last is not None:
            sent.append((r.loop.time, np.array(pub.last.joint_position)))
    return sent, on_step


def test_memq_handover_completes_with_limited_commands_from_the_measured_start(scenario):
    from handover_drake.hardware.inprocess import start_in_process
    from handover_drake.hardware.station import arm_limits

    run = start_in_process(scenario)
    sent, on_step = _record_commands(run)
    run.advance_to(5.0, on_step)
    outcome = run.outcome()
    assert outcome["success"], outcome  # the object in the person's grip, the robot's open
    assert outcome["object_to_giver_grasp_m"] > 0.1  # the giver has withdrawn
    q = np.array([c[1] for c in sent])
    assert np.allclose(q[0], run.loop.controller.q_start, atol=1e-12)  # no jump at the start
    q_min, q_max, v_max, a_max = arm_limits(run.loop.controller.station.control_plant,
                                            _config())
    dt = 0.005
    v = np.diff(q, axis=0) / dt
    assert np.all(q >= q_min - 1e-9) and np.all(q <= q_max + 1e-9)
    assert np.max(np.abs(v) - v_max) <= 1e-6
    assert np.max(np.abs(np.diff(v, axis=0)) - a_max * dt) <= 1e-6
    rel = run.loop.controller.release
    assert rel.phase(rel.GetMyContextFromRoot(run.loop.context)) >= 3  # released


def _config():
    from handover_drake.hardware.station import HardwareConfig

    return HardwareConfig()


def _giver_speed(run) -> float:
    plant = run.mock.station.plant
    pc = plant.GetMyContextFromRoot(run.mock_simulator.get_context())
    return float(np.max(np.abs(plant.GetVelocities(pc, run.mock.station.giver_arm))))


def test_mocap_dropout_stops_the_giver_and_it_resumes_when_poses_return(scenario):
    from handover_drake.hardware.inprocess import start_in_process

    run = start_in_process(scenario, dropouts=[(0.8, 0.7)])
    run.advance_to(0.8)
    moving = _giver_speed(run)
    run.advance_to(1.45)  # 0.65 s without a pose: decelerated (0.1 s + 0.3 s) and holding
    held = _giver_speed(run)
    assert int(run.loop.safety()["fault"]) & POSE_STALE
    run.advance_to(2.1)
    resumed = _giver_speed(run)
    assert moving > 0.05 and held < 0.01 and resumed > 0.03, (moving, held, resumed)


def test_stale_status_holds_the_commands_still_and_they_resume_with_it(scenario):
    from handover_drake.hardware.inprocess import start_in_process

    run = start_in_process(scenario)
    sent, on_step = _record_commands(run)
    run.advance_to(0.8, on_step)
    run.status_enabled = False
    run.advance_to(1.3, on_step)
    assert int(run.loop.safety()["fault"]) & STATUS_STALE
    run.status_enabled = True
    run.advance_to(2.0, on_step)
    assert not int(run.loop.safety()["fault"]) & STATUS_STALE
    q = np.array([c[1] for c in sent])
    t = np.array([c[0] for c in sent])
    v = np.abs(np.diff(q, axis=0)).max(axis=1) / 0.005
    assert v[t[1:] <= 0.8].max() > 0.05  # it was moving
    assert v[(t[1:] > 1.1) & (t[1:] <= 1.3)].max() < 1e-9  # held still within 0.3 s
    assert v[t[1:] > 1.8].max() > 0.05  # and moves again once the status is back


def test_first_command_is_the_robots_measured_position_wherever_it_stands(scenario):
    """The robot starts 4° away (every joint) from the scenario's start configuration: the
    controller starts where the robot is, without a jump."""
    import dataclasses

    from pydrake.lcm import DrakeLcm

    from handover_drake.hardware.calibration import DEFAULT_CALIBRATION
    from handover_drake.hardware.inprocess import InProcessHandover
    from handover_drake.hardware.mock_mocap import MocapPlayer
    from handover_drake.hardware.mock_robot import build_mock_robot
    from handover_drake.hardware.station import (
        HardwareControllerLoop,
        build_hardware_controller,
        wait_for_status,
    )

    moved = dataclasses.replace(scenario, giver=dataclasses.replace(
        scenario.giver, q0_deg=[v + 4.0 for v in scenario.giver.q0_deg]))
    lcm = DrakeLcm("memq://")
    mock = build_mock_robot(lcm, moved, DEFAULT_CALIBRATION)
    sim = Simulator(mock.diagram)
    mock.set_initial_state(sim.get_mutable_context())
    sim.Initialize()
    status = wait_for_status(lcm, poll=lambda: sim.AdvanceTo(sim.get_context().get_time()
                                                               + 0.005))
    q_measured = np.array(status.joint_position_measured)
    controller = build_hardware_controller(lcm, scenario, DEFAULT_CALIBRATION, q_measured)
    loop = HardwareControllerLoop(lcm, controller)
    run = InProcessHandover(lcm, mock, sim, MocapPlayer(scenario, DEFAULT_CALIBRATION), loop)
    sent, on_step = _record_commands(run)
    run.advance_to(0.1, on_step)
    assert np.allclose(q_measured, np.radians(moved.giver.q0_deg), atol=np.radians(0.2))
    assert np.allclose(sent[0][1], q_measured, atol=1e-12)  # not the scenario's q0
    # The arm in the simulation did not jump: slow (the watchdog ramps the motion in) and
    # still where it stood 30 ms in.
    log = mock.loggers["giver_q"].FindLog(sim.get_context())
    q_arm, t_arm = log.data().T, log.sample_times()
    assert np.max(np.abs(np.diff(q_arm, axis=0)) / np.diff(t_arm)[:, None]) < 1.0
    assert np.max(np.abs(q_arm[np.searchsorted(t_arm, 0.03)] - q_measured)) < np.radians(1.0)


def test_stop_in_the_haptic_phase_keeps_the_gripper_closed(scenario):
    """A stop once the giver perceives the joint grasp: the person still pulls, the release
    logic would let go, but the gripper is kept closed (judged from the simulation)."""
    from handover_drake.hardware.inprocess import start_in_process

    run = start_in_process(scenario)
    grasp = run.loop.controller.joint_grasp
    gctx = grasp.GetMyContextFromRoot(run.loop.context)
    while grasp.GetOutputPort("joint_grasp").Eval(gctx)[0] < 0.5:
        assert run.loop.time < 4.0, "the giver never perceived the joint grasp"
        run.advance_to(run.loop.time + 0.05)
    run.loop.request_stop()
    station = run.loop.controller.station.diagram
    sctx = station.GetMyContextFromRoot(run.loop.context)
    widths = []
    run.advance_to(run.loop.time + 2.5, lambda r: widths.append(station.GetOutputPort(
        "giver.gripper.width_commanded").Eval(sctx)[0]))
    half_width = OBJECTS[scenario.object].half_width
    assert max(widths) <= 2 * (half_width - FINGER_SQUEEZE) + 1e-9
    outcome = run.outcome()
    assert not outcome["giver_open"] and outcome["object_to_giver_grasp_m"] < 0.07, outcome
    assert outcome["object_above_floor"]


def test_the_tracked_hand_goes_through_the_calibration_file(scenario, tmp_path):
    """Another mocap frame (as a calibration file): the mock mocap publishes in it, the
    controller reads it back through the file; the hand it perceives is the person's hand in
    the mock robot's simulation."""
    from handover_drake.hardware.inprocess import start_in_process

    X_BM = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.8, 0.4, -0.3])
    save_calibration(MocapCalibration.from_transform(X_BM), tmp_path / "cal.yaml")
    from handover_drake.hardware.mock_mocap import MOCAP_RATE

    run = start_in_process(scenario, calibration=load_calibration(tmp_path / "cal.yaml"))
    run.advance_to(0.3)
    station = run.loop.controller.station.diagram
    sctx = station.GetMyContextFromRoot(run.loop.context)
    perceived = station.GetOutputPort("receiver.hand_pose").Eval(sctx)
    tracked = station.GetSubsystemByName("receiver_tracked_hand")
    frame = tracked.GetOutputPort("stamp").Eval(tracked.GetMyContextFromRoot(run.loop.context))[0]
    i = int(np.searchsorted(run.player.t, (frame - 1) / MOCAP_RATE))  # the frame's hand, world
    assert frame > 20 and np.allclose(perceived[:3], run.player.p[i], atol=1e-9)
    assert abs(abs(float(perceived[3:] @ run.player.Q[i])) - 1.0) < 1e-9
    hand = run.mock.receiver_hand  # the person's hand in the mock's simulation
    true = hand.get_output_port().Eval(hand.GetMyContextFromRoot(run.mock_simulator.get_context()))
    assert np.linalg.norm(perceived[:3] - true[:3]) < 0.03, (perceived, true)


def test_stop_mid_approach_brings_the_arm_to_rest_with_the_object_held(scenario):
    from handover_drake.hardware.inprocess import start_in_process

    run = start_in_process(scenario)
    run.advance_to(1.0)
    assert _giver_speed(run) > 0.05
    run.loop.request_stop()  # what SIGINT does
    run.advance_to(2.2)
    assert _giver_speed(run) < 0.01
    outcome = run.outcome()
    assert outcome["object_to_giver_grasp_m"] < 0.07 and not outcome["giver_open"]
    assert outcome["object_above_floor"] and not outcome["object_in_receiver_grip"]


def test_memq_handover_with_a_wrist_ft_sensor_whose_force_the_load_estimate_follows(scenario):
    """The wrist load from an F/T sensor (turned and offset on the flange) instead of the
    joint torques: the mock robot's sensor publishes on one channel, a relay passes it to the
    controller's, adding a known pull of 2 N down (world) between 0.25 and 0.45 s."""
    from drake import lcmt_force_torque

    from handover_drake.hardware.config import HardwareConfig
    from handover_drake.hardware.inprocess import start_in_process
    from handover_drake.hardware.systems import ft_message_vector
    from handover_drake.scenario.config import PoseConfig

    sensor = PoseConfig(xyz=[0.01, 0.0, 0.03], rpy_deg=[180.0, 0.0, 90.0])
    config = HardwareConfig(ft_channel="TEST_WRIST_FT", ft_sensor_in_flange=sensor)
    run = start_in_process(scenario, config=config, mock_ft_channel="TEST_WRIST_FT_RAW")
    plant = run.mock.station.plant
    flange = plant.GetFrameByName("tool0", run.mock.station.giver_arm)
    extra = 2.0

    def relay(data):
        msg = lcmt_force_torque.decode(data)
        if 0.25 <= msg.timestamp * 1e-6 < 0.45:
            pc = plant.GetMyContextFromRoot(run.mock_simulator.get_context())
            R_WS = (flange.CalcPoseInWorld(pc) @ config.X_FS).rotation().matrix()
            msg.fx, msg.fy, msg.fz = ft_message_vector(msg)[3:] + R_WS.T @ [0, 0, -extra]
        run.lcm.Publish("TEST_WRIST_FT", msg.encode())

    run.lcm.Subscribe("TEST_WRIST_FT_RAW", relay)
    station = run.loop.controller.station.diagram
    load = run.loop.controller.giver.load_estimator
    rows = []

    def on_step(r):
        sc = station.GetMyContextFromRoot(r.loop.context)
        lc = load.GetMyContextFromRoot(r.loop.context)
        rows.append((r.loop.time, load.GetOutputPort("load").Eval(lc)[0],
                     load.load_of(station.GetOutputPort(
                         "giver.wrist_wrench_from_torques").Eval(sc)) or 0.0))
    run.advance_to(5.0, on_step)
    outcome = run.outcome()
    assert outcome["success"], outcome  # judged from the mock robot's simulation
    a = np.array(rows)

    def at(t):
        return a[np.argmin(np.abs(a[:, 0] - t))]
    weight = scenario.object_mass or 0.3
    # Before the pull (the mock arm settled, barely moving yet): the object's weight, as the
    # joint torques give it.
    assert abs(at(0.24)[1] - 9.81 * weight) < 0.2 and abs(at(0.24)[1] - at(0.24)[2]) < 0.15
    rise_ft, rise_torques = at(0.43)[1] - at(0.23)[1], at(0.43)[2] - at(0.23)[2]
    assert abs(rise_ft - extra) < 0.3 and abs(rise_torques) < 0.3, (rise_ft, rise_torques)
    assert abs(at(0.6)[1] - at(0.2)[1]) < 0.3  # and back once the pull ends
    assert run.loop.safety()["counts"][2] > 900  # the readings reached the watchdog


# -- between processes over udpm (ttl=0, loopback) ------------------------------------------


def _multicast_works(url) -> str | None:
    from pydrake.lcm import DrakeLcm

    try:
        a, b = DrakeLcm(url), DrakeLcm(url)
    except RuntimeError as exc:
        return f"cannot open {url}: {str(exc).splitlines()[0]}"
    got = []
    b.Subscribe("HANDOVER_SELFTEST", got.append)
    for _ in range(50):
        a.Publish("HANDOVER_SELFTEST", b"x")
        b.HandleSubscriptions(20)
        if got:
            return None
    return f"no multicast delivery on {url} (no multicast route on this host?)"


class _Processes:
    """The three processes on one udpm bus; every one is interrupted (by its pid) at the end."""

    def __init__(self, url, tmp_path):
        self.url, self.tmp = url, tmp_path
        self.exe = [sys.executable, "-m", "handover_drake.cli"]
        self.env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs = []

    def start(self, *args, out=None):
        p = subprocess.Popen(self.exe + [*args, "--lcm-url", self.url] + (
            ["--out", str(self.tmp / out)] if out else []), env=self.env, text=True,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.procs.append(p)
        return p

    def summary(self, out):
        return json.loads((self.tmp / out / "summary.json").read_text())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        return False


def _udpm_or_skip(port):
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    reason = _multicast_works(url)
    if reason:
        print(f"skipped: {reason}")
        pytest.skip(reason)
    return url


def _controller_time(line) -> float | None:
    m = re.match(r"t=\s*([0-9.]+) s", line)
    return float(m.group(1)) if m else None


def test_udpm_three_processes_complete_a_handover(tmp_path):
    """... with the wrist load from the mock robot's F/T sensor (``--ft-channel`` on both)."""
    url = _udpm_or_skip(7693)
    ft = ["--ft-channel", "HANDOVER_WRIST_FT"]
    with _Processes(url, tmp_path) as ps:
        robot = ps.start("mock-robot", *ft, out="robot")
        ps.start("mock-mocap")
        hw = ps.start("hardware", *ft, "--max-status-age", "0.5", "--status-timeout", "60",
                      "--duration", "30", out="hw")
        log = hw.communicate(timeout=240)[0]
        assert hw.returncode == 0, log
        summary = ps.summary("hw")
        assert summary["ended"] == "done", log  # released and retracted
        # Commands answered statuses (a controller starved of the cores by a loaded machine
        # serves only the latest of the statuses that queued meanwhile: a few dozen then).
        n = summary["status_to_command_latency"]["n"]
        assert n > 10 and summary["commands_sent"] >= n, (summary["messages"], log)
        assert summary["wrist_load_source"] == "HANDOVER_WRIST_FT"
        assert min(summary["messages"].values()) > 100, summary["messages"]
        # Every channel's rate and age in the log, once a second.
        lines = [ln for ln in log.splitlines() if _controller_time(ln) is not None
                 and "release phase" in ln]
        assert len(lines) >= 3, log
        for channel in ("IIWA_STATUS", "HANDOVER_MOCAP", "SCHUNK_WSG_STATUS",
                        "HANDOVER_WRIST_FT"):
            m = re.search(rf"{channel}\s+([0-9.]+) Hz age\s+([0-9.]+) ms", lines[-1])
            assert m and float(m.group(1)) > 10 and float(m.group(2)) < 500, (channel, lines[-1])
        # The release phase by its name, and whether it let go after the load transfer.
        phases = "approach|joint grasp|load transfer|released|retract|timed out"
        assert all(re.search(rf"release phase ({phases}) \((not released yet|released "
                             r"after the load transfer)\)", ln) for ln in lines), lines
        ended = next(ln for ln in log.splitlines() if ln.startswith("ended: done"))
        assert "release phase retract (released after the load transfer)" in ended, ended
        assert summary["released_after_load_transfer"] is True
        assert summary["release_phase_name"] == "retract"
        robot.send_signal(signal.SIGINT)
        assert robot.wait(60) == 0
        outcome = ps.summary("robot")["outcome"]
    # Judged from the mock robot's simulation.
    assert outcome["success"], outcome


def test_udpm_sigint_mid_approach_stops_the_giver_holding_the_object(tmp_path):
    url = _udpm_or_skip(7694)
    with _Processes(url, tmp_path) as ps:
        robot = ps.start("mock-robot", out="robot")
        ps.start("mock-mocap")
        hw = ps.start("hardware", "--max-status-age", "0.5", "--status-timeout", "60",
                      "--log-period", "0.25", out="hw")
        deadline = time.monotonic() + 180
        for line in hw.stdout:  # the controller logs every 0.25 s of (robot) time
            t = _controller_time(line)
            if t is not None and t >= 0.5:  # the motion ramped in: mid-approach
                break
            assert time.monotonic() < deadline, "the controller never ran"
        hw.send_signal(signal.SIGINT)
        rest = hw.communicate(timeout=60)[0]
        assert hw.returncode == 0, rest
        assert "stop requested" in rest
        summary = ps.summary("hw")
        assert summary["ended"] == "stopped" and summary["release_phase"] == 0
        assert "release phase approach (not released yet)" in rest, rest
        # The processes talked (under load the controller coalesces statuses, so few cycles).
        assert summary["commands_sent"] > 20 and min(summary["safety"]["counts"]) > 20
        time.sleep(1.0)
        robot.send_signal(signal.SIGINT)
        assert robot.wait(60) == 0
        outcome = ps.summary("robot")["outcome"]
    # Judged from the mock robot's simulation: the giver had approached the person's hand
    # and, stopped, still holds the object.
    d = outcome["hand_distance_m"]
    assert d["end"] < d["start"] - 0.05, d
    assert not outcome["giver_open"] and outcome["object_to_giver_grasp_m"] < 0.07
    assert not outcome["object_in_receiver_grip"]


@pytest.mark.slow
def test_hardware_mode_hand_path_matches_the_plain_simulation(scenario):
    """The giver's hand path over LCM (mock robot, limits, watchdog, perceived joint grasp)
    against the plain simulation of the same scenario, as geometric paths (the hardware run
    starts 0.5 s slower: the watchdog ramps the motion in): measured 2.7 cm at most, 0.9 cm
    median, up to the hand's arrival."""
    from handover_drake.hardware.inprocess import start_in_process
    from handover_drake.scenario.simulate import simulate

    r = simulate(scenario, duration=3.0)
    sim_path = r.logs["giver_pose"][r.logs["t"] <= r.events["joint_grasp"], :3]
    run = start_in_process(scenario)
    run.advance_to(3.0)
    p_hw = run.mock.loggers["giver_pose"].FindLog(run.mock_simulator.get_context()).data().T[
        :, :3]
    assert np.allclose(p_hw[0], sim_path[0], atol=1e-6)
    arrived = np.linalg.norm(p_hw - sim_path[-1], axis=1) < 0.01
    assert arrived.any(), "the hardware-mode hand never reached the simulation's exchange"
    k = int(np.argmax(arrived))
    gap = np.min(np.linalg.norm(p_hw[:k, None, :] - sim_path[None], axis=2), axis=1)
    assert gap.max() < 0.04 and np.median(gap) < 0.015, (gap.max(), np.median(gap))


def test_live_giver_follows_the_hand_set_by_the_meshcat_sliders(scenario):
    from pydrake.geometry import StartMeshcat

    from handover_drake.hardware.live import start_live

    meshcat = StartMeshcat()
    run = start_live(scenario, meshcat)
    player = run.player
    ds = run.loop.controller.giver.ds

    def target():  # the giver's DS target: the slider hand with the grasp offset
        return ds.GetOutputPort("target").Eval(ds.GetMyContextFromRoot(run.loop.context))[:3]

    def giver():
        return run.mock.giver_hand.get_output_port().Eval(
            run.mock.giver_hand.GetMyContextFromRoot(run.mock_simulator.get_context())
        )[:3]

    from handover_drake.hardware.mock_mocap import replay_hand_poses
    from handover_drake.systems.poses import pose_from_vector

    _, p, Q = replay_hand_poses(scenario)  # around the recorded hand's exchange pose
    rpy = np.degrees(RollPitchYaw(pose_from_vector(np.r_[p[-1], Q[-1]]).rotation()).vector())
    a = p[-1] + np.array([0.0, 0.12, 0.0])  # the user drags the hand to one side
    player.set_hand(a, rpy)
    run.advance_to(0.2)
    assert np.allclose(player.hand_in_world().translation(), a, atol=3e-3)
    t_a, d0 = target(), np.linalg.norm(giver() - target())
    run.advance_to(2.0)  # includes the watchdog's 0.5 s ramp at the start
    d1 = np.linalg.norm(giver() - t_a)
    b = p[-1] + np.array([0.0, -0.12, 0.05])  # ... and then to the other
    player.set_hand(b, rpy)
    run.advance_to(2.2)
    t_b = target()
    assert np.linalg.norm(t_b - t_a) > 0.2  # the giver's target moved with the sliders
    d2 = np.linalg.norm(giver() - t_b)
    run.advance_to(3.6)
    d3 = np.linalg.norm(giver() - t_b)
    assert d1 < 0.5 * d0 and d3 < 0.5 * d2, (d0, d1, d2, d3)
