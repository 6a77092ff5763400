"""The station's models on real Drake physics: package lookup, grasp, wrist load, IK."""

from __future__ import annotations

import math

import numpy as np
import pytest
from handover_drake.models import models_dir, package_url
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from handover_drake.errors import HandoverError, ScenarioError
from handover_drake.scenario.config import Scenario
from handover_drake.scenario.frames import object_in_grasp, pose_from_config
from handover_drake.scenario.station import (
    add_control_arm,
    add_package,
    add_plant,
    set_initial_state,
)
from handover_drake.systems.hand_mount import R_NOMINAL_RECEIVER, mount_coordinates
from handover_drake.systems.ik import (
    LIMIT_DAMPING_TIME,
    RETRACT_LIMIT_MARGIN,
    WITHDRAW_CLEARANCE,
    DifferentialIK,
    DifferentialIKSolver,
    differential_ik_parameters,
    retreat_velocity_bounds,
)
from handover_drake.systems.load_estimator import AddWristLoadEstimator, AddWristWrenchSensor

G = 9.81


def test_models_resolve_through_the_package_path_offline():
    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    add_package(parser)
    assert (models_dir() / "package.xml").is_file()
    names = ["lwr4.urdf", "parallel_gripper.urdf", "floating_hand_mount.urdf",
             "cylinder_300g.sdf", "cuboid_100g.sdf", "cylinder_1kg.sdf"]
    for i, name in enumerate(names):
        p = Parser(plant, f"m{i}")
        add_package(p)
        p.AddModels(url=package_url(name))
    plant.Finalize()
    masses = {plant.GetModelInstanceName(plant.GetBodyByName("object", m).model_instance()):
              plant.GetBodyByName("object", m).default_mass()
              for m in [plant.GetModelInstanceByName(f"m{i}::{n}") for i, n in
                        ((3, "cylinder_300g"), (4, "cuboid_100g"), (5, "cylinder_1kg"))]}
    assert sorted(masses.values()) == pytest.approx([0.1, 0.3, 1.0])


def test_lwr4_kinematics_limits_and_pd():
    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    add_package(parser)
    (arm,) = parser.AddModels(url=package_url("lwr4.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm))
    plant.Finalize()
    assert plant.num_positions() == 7
    limits = np.degrees(plant.GetPositionUpperLimits())
    assert limits == pytest.approx([170, 120, 170, 120, 170, 120, 170], abs=1e-3)
    assert np.degrees(plant.GetVelocityUpperLimits()) == pytest.approx(
        [110, 110, 128, 128, 204, 184, 184], abs=1e-2)
    ctx = plant.CreateDefaultContext()
    # Straight up: the flange sits at 0.11 + 0.20 + 0.20 + 0.20 + 0.19 + 0.20 + 0.078 m.
    X = plant.GetFrameByName("tool0").CalcPoseInWorld(ctx)
    assert X.translation() == pytest.approx([0, 0, 0.31 + 0.40 + 0.39 + 0.078])
    # Joint axes z, y, z, -y, z, y, z.
    axes = [plant.GetJointByName(f"joint_a{i}").revolute_axis() for i in range(1, 8)]
    expected = [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]]
    assert np.array(axes) == pytest.approx(np.array(expected, float))
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    assert all(a.has_controller() for a in actuators)
    total_mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(arm))
    assert 10.0 < total_mass < 20.0


class _JointSweep(LeafSystem):
    """Giver arm references: hold for 1 s, then a 0.5 Hz sinusoid on four joints."""

    def __init__(self, q0):
        super().__init__()
        self.q0 = np.asarray(q0)
        self.amp = np.radians([25, 15, 0, 20, 0, 15, 0])
        self.DeclareVectorOutputPort("x", 14, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        w = np.pi
        s, ds = (0.0, 0.0) if t < 1.0 else (np.sin(w * (t - 1.0)), w * np.cos(w * (t - 1.0)))
        output.SetFromVector(np.concatenate([self.q0 + self.amp * s, self.amp * ds]))


@pytest.fixture(scope="module")
def held_bottle():
    """The giver holds the 0.3 kg bottle still for 1 s, then sweeps its arm for 2 s."""
    s = Scenario()
    builder = DiagramBuilder()
    station = add_plant(builder, s)
    plant = station.plant
    qg, qr = np.radians(s.giver.q0_deg), np.radians(s.receiver.q0_deg)
    sweep = builder.AddSystem(_JointSweep(qg))
    builder.Connect(sweep.get_output_port(), plant.get_desired_state_input_port(station.giver_arm))
    for inst, x in (
        (station.receiver_arm, np.concatenate([qr, np.zeros(7)])),
        (station.giver_gripper, np.concatenate([station.finger_positions(True), [0, 0]])),
        (station.receiver_gripper, np.concatenate([station.finger_positions(False), [0, 0]])),
    ):
        src = builder.AddSystem(ConstantVectorSource(x))
        builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(inst))
    wrench = AddWristWrenchSensor(
        builder, plant, station.giver_weld, plant.GetBodyByName("palm", station.giver_gripper)
    )
    load = AddWristLoadEstimator(
        builder, wrench.get_output_port(), gripper_mass=station.gripper_mass,
        gravity=station.gravity, time_constant=0.01, time_step=1e-3,
    )
    sim = Simulator(builder.Build())
    root = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(root)
    set_initial_state(station, pc, qg, qr, s.giver.grip_below_centre)
    X_GO = object_in_grasp(s.giver.grip_below_centre)
    out = {"load_still": None, "slip": [], "tilt": [], "hand_travel": 0.0}
    start = station.giver_grasp.CalcPoseInWorld(pc).translation()
    for t in np.arange(0.1, 3.01, 0.1):
        sim.AdvanceTo(t)
        X_rel = station.giver_grasp.CalcPoseInWorld(pc).inverse() @ plant.EvalBodyPoseInWorld(
            pc, station.object_body)
        out["slip"].append(np.linalg.norm(X_rel.translation() - X_GO.translation()))
        angle = (X_rel.rotation() @ X_GO.rotation().inverse()).ToAngleAxis().angle()
        out["tilt"].append(np.degrees(angle))
        hand = station.giver_grasp.CalcPoseInWorld(pc).translation()
        out["hand_travel"] = max(out["hand_travel"], float(np.linalg.norm(hand - start)))
        if abs(t - 0.9) < 1e-6:
            load_ctx = load.GetMyContextFromRoot(root)
            out["load_still"] = float(load.GetOutputPort("load").Eval(load_ctx)[0])
    return out


def test_wrist_reaction_force_reads_the_object_weight_when_still(held_bottle):
    assert held_bottle["load_still"] == pytest.approx(0.3 * G, abs=0.02)


def test_grasp_holds_the_bottle_while_the_arm_moves(held_bottle):
    assert held_bottle["hand_travel"] > 0.3  # the sweep really moved the hand
    assert max(held_bottle["slip"]) < 0.005
    assert max(held_bottle["tilt"]) < 3.0


def test_unknown_object_is_a_scenario_error():
    s = Scenario()
    s.object = "teapot"
    with pytest.raises(ScenarioError, match="unknown object"):
        add_plant(DiagramBuilder(), s)


def test_mount_coordinates_round_trip():
    X = pose_from_config([0.7, 0.1, 0.9], [80.0, 75.0, -100.0])
    q = mount_coordinates(X)
    R0 = R_NOMINAL_RECEIVER
    from pydrake.math import RollPitchYaw

    R = RollPitchYaw(q[5], q[4], q[3]).ToRotationMatrix() @ R0
    assert R.matrix() == pytest.approx(X.rotation().matrix(), abs=1e-9)
    assert q[:3] == pytest.approx([0.7, 0.1, 0.9])
    # The nominal receiver orientation is far from the mount's gimbal lock.
    assert abs(mount_coordinates(RigidTransform(R0, [0, 0, 1]))[4]) < 1e-9


# --- differential IK -----------------------------------------------------------------


def _run_ik(V, duration, q0_deg=(0, 40, 0, -80, 0, 50, 0), dt=0.01, velocities=None,
            **kwargs):
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    q0 = np.radians(q0_deg)
    builder = DiagramBuilder()
    ik = builder.AddSystem(DifferentialIK(plant, grasp, dt, q0, **kwargs))
    src = builder.AddSystem(ConstantVectorSource(np.asarray(V, float)))
    builder.Connect(src.get_output_port(), ik.GetInputPort("twist_command"))
    sim = Simulator(builder.Build())
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q0)
    start = grasp.CalcPoseInWorld(ctx)
    qs = []
    ik_ctx = ik.GetMyContextFromRoot(sim.get_mutable_context())
    # Sampled between the IK's steps: its reference is held over each integration step.
    for t in np.arange(dt, duration + 1e-9, dt) + 0.5 * dt:
        sim.AdvanceTo(t)
        qs.append(ik.GetOutputPort("position_desired").Eval(ik_ctx).copy())
        if velocities is not None:  # the held velocities of the step
            velocities.append(ik.GetOutputPort("state_desired").Eval(ik_ctx)[7:].copy())
    plant.SetPositions(ctx, qs[-1])
    return plant, start, grasp.CalcPoseInWorld(ctx), np.array(qs), ik, ik_ctx


def test_differential_ik_integrates_the_commanded_twist():
    V = [0.05, -0.03, 0.04, 0.0, 0.0, 0.2]
    _, start, end, _, ik, ctx = _run_ik(V, 1.0)
    assert end.translation() - start.translation() == pytest.approx([0.05, -0.03, 0.04],
                                                                    abs=2e-3)
    turn = (end.rotation() @ start.rotation().inverse()).ToAngleAxis()
    assert turn.angle() == pytest.approx(0.2, abs=0.01)
    assert turn.axis() == pytest.approx([0, 0, 1], abs=0.02)
    assert ik.GetOutputPort("status").Eval(ctx)[0] == 0


def test_differential_ik_honours_position_and_velocity_limits():
    # Far beyond the arm's reach and fast: the references must saturate, never exceed.
    plant, _, end, qs, _, _ = _run_ik([1.5, 0.0, 0.0, 0.0, 2.0, 0.0], 2.0)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    assert np.all(qs >= lo - 1e-9) and np.all(qs <= hi + 1e-9)
    speeds = np.abs(np.diff(qs, axis=0)) / 0.01
    assert np.all(speeds <= plant.GetVelocityUpperLimits() + 1e-6)
    assert np.linalg.norm(end.translation()) < 0.6 + 1.2  # it stopped at the reach limit


def test_differential_ik_acceleration_limit_bounds_every_change_of_the_held_velocity():
    """From rest, a fast twist: with ``max_joint_acceleration`` every joint's held velocity
    changes by at most a·Δt per control step (0.2 rad/s at 20 rad/s² and 10 ms) and the
    hand still moves along the commanded direction; without it the first step jumps."""
    V = [0.4, 0.0, -0.2, 0.0, 0.0, 0.0]
    jumps = {}
    for a in (math.inf, 20.0):
        kwargs = {} if math.isinf(a) else {"max_joint_acceleration": a}
        v = []  # sampled after the steps at 0 and 10 ms from rest, then after every step
        _, start, end, _, _, _ = _run_ik(V, 0.6, velocities=v, **kwargs)
        jumps[a] = max(np.abs(v[0]).max() / 2, np.abs(np.diff(np.array(v), axis=0)).max())
        moved = end.translation() - start.translation()
        assert moved / np.linalg.norm(moved) == pytest.approx(
            np.array(V[:3]) / np.linalg.norm(V[:3]), abs=0.02)
    assert jumps[20.0] <= 20.0 * 0.01 + 1e-4
    assert jumps[math.inf] > 2 * 20.0 * 0.01


def test_with_an_acceleration_limit_the_joints_brake_before_their_position_limits():
    """Far beyond the arm's reach and fast: the references run into joint limits. With
    ``max_joint_acceleration`` they slow down early enough (:meth:`braking_bounds`) to
    stop there within the acceleration limit, never jumping to a stop."""
    a, dt = 20.0, 0.01
    v = []
    plant, _, _, qs, _, _ = _run_ik([1.5, 0.0, 0.0, 0.0, 2.0, 0.0], 2.0, velocities=v,
                                    max_joint_acceleration=a)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    assert np.all(qs >= lo - 1e-9) and np.all(qs <= hi + 1e-9)
    at_limit = (qs <= lo + 0.03) | (qs >= hi - 0.03)  # the QP keeps a 0.02 rad margin
    assert at_limit[-1].any()  # it did run into a limit
    assert np.abs(np.diff(np.array(v), axis=0)).max() <= a * dt + 1e-4


def test_the_damped_least_squares_fallback_keeps_the_acceleration_limit():
    """The arm stretched straight up cannot move its hand further up: the QP is stuck and
    the step falls back to damped least squares; with the limit that fallback moves the held
    velocity by at most a·Δt (here from 0.5 rad/s on a2 toward the fallback's ~0)."""
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    q = np.zeros(7)
    v = np.array([0, 0.5, 0, 0, 0, 0, 0])
    up = np.array([0, 0, 0.3, 0, 0, 0])
    changes = {}
    for a in (math.inf, 20.0):
        solver = DifferentialIKSolver(plant, grasp, 0.01, q, max_joint_acceleration=a)
        v_next, code = solver.joint_velocities(q, v, up)
        assert code != 0  # no QP solution: the fallback
        changes[a] = np.abs(v_next - v).max()
    assert changes[20.0] <= 20.0 * 0.01 + 1e-12
    assert changes[math.inf] > 2 * 20.0 * 0.01


def test_differential_ik_acceleration_limit_needs_a_positive_value_and_no_parameters():
    plant, grasp = add_control_arm(RigidTransform())
    q0 = np.radians([0, 40, 0, -80, 0, 50, 0])
    for bad in (0.0, -5.0, math.nan):
        with pytest.raises(HandoverError, match="max_joint_acceleration must be positive"):
            DifferentialIKSolver(plant, grasp, 0.01, q0, max_joint_acceleration=bad)
    params = differential_ik_parameters(plant, 0.01, q0)
    with pytest.raises(HandoverError, match="set_joint_acceleration_limits"):
        DifferentialIKSolver(plant, grasp, 0.01, q0, params, max_joint_acceleration=20.0)


def test_differential_ik_rejects_bad_initial_configurations():
    plant, grasp = add_control_arm(RigidTransform())
    with pytest.raises(HandoverError, match="joint limits"):
        DifferentialIK(plant, grasp, 0.01, np.radians([0, 130, 0, 0, 0, 0, 0]))
    with pytest.raises(HandoverError, match="7 finite"):
        DifferentialIK(plant, grasp, 0.01, [0.0] * 6)


def test_differential_ik_retreat_returns_to_the_initial_configuration():
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    q0 = np.radians([0, 40, 0, -80, 0, 50, 0])
    builder = DiagramBuilder()
    ik = builder.AddSystem(DifferentialIK(plant, grasp, 0.01, q0, withdraw_time=0.3))
    twist = builder.AddSystem(ConstantVectorSource(np.array([0.1, 0.1, 0, 0, 0, 0])))
    builder.Connect(twist.get_output_port(), ik.GetInputPort("twist_command"))

    class _Retract(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort(
                "r", 1, lambda c, o: o.SetAtIndex(0, 1.0 if c.get_time() > 1.0 else 0.0))

    r = builder.AddSystem(_Retract())
    builder.Connect(r.get_output_port(), ik.GetInputPort("retract"))
    sim = Simulator(builder.Build())
    ctx = ik.GetMyContextFromRoot(sim.get_mutable_context())
    sim.AdvanceTo(1.0)
    moved = ik.GetOutputPort("position_desired").Eval(ctx).copy()
    assert np.linalg.norm(moved - q0) > 0.05
    sim.AdvanceTo(5.0)
    assert ik.GetOutputPort("position_desired").Eval(ctx) == pytest.approx(q0, abs=1e-3)


def test_retreat_velocity_bounds_damp_joints_toward_a_band_inside_the_limits():
    lo, hi, vmax = np.full(3, -2.0), np.full(3, 2.0), np.full(3, 1.0)
    q0 = np.array([0.0, 0.0, -1.97])
    q = np.array([-1.5, -1.95, -1.5])
    v_lo, v_hi = retreat_velocity_bounds(q, lo, hi, q0, vmax, margin=0.1, damping_time=0.5)
    # Outside the band: toward its edge (-1.9) at most distance / damping time.
    assert v_lo[0] == pytest.approx((-1.9 + 1.5) / 0.5)
    # Inside the band already (the approach left it there): only the QP's own limits bind.
    assert v_lo[1] == -vmax[1]
    # The retreat's goal lies inside the band: the band opens to let it get there.
    assert v_lo[2] == pytest.approx((-1.97 + 1.5) / 0.5)
    v_lo, _ = retreat_velocity_bounds(q, lo, hi, q0, vmax, margin=0.1, damping_time=0.25)
    assert v_lo[2] == -vmax[2]  # -1.88 rad/s: the speed limit binds
    assert np.all(v_hi == vmax)  # far from the upper limits: only the speed limit
    # At the band's edge a joint may only move away from its limit.
    v_lo, v_hi = retreat_velocity_bounds([-1.9], [-2.0], [2.0], [0.0], [1.0], margin=0.1)
    assert v_lo[0] == 0.0 and v_hi[0] == 1.0


def _retreat(q0, **kwargs):
    """Run a retreat from ``q0`` at once (withdraw for up to 3 s, then return): the logged
    reference ``(t, q, v)`` and the hand's withdraw distance along its start −z, m."""
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    builder = DiagramBuilder()
    ik = builder.AddSystem(DifferentialIK(plant, grasp, 0.01, q0, withdraw_time=3.0, **kwargs))
    for port, value in (("twist_command", np.zeros(6)), ("retract", np.ones(1))):
        src = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), ik.GetInputPort(port))
    log = LogVectorOutput(ik.GetOutputPort("state_desired"), builder, 0.01)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(5.0)
    data = log.FindLog(sim.get_context())
    t, x = data.sample_times(), data.data().T
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q0)
    X0 = grasp.CalcPoseInWorld(ctx)
    back = []
    for q in x[:, :7]:
        plant.SetPositions(ctx, q)
        back.append(-(grasp.CalcPoseInWorld(ctx).translation() - X0.translation())
                    @ X0.rotation().matrix()[:, 2])
    return plant, t, x[:, :7], x[:, 7:], np.array(back)


def test_differential_ik_retreat_comes_to_rest_clear_of_the_joint_limits():
    # The giver's joints when its retreat begins in the moving preset: its withdraw bends
    # the elbow (a4, -98°) toward its -120° limit.
    q0 = np.radians([29.7, 55.5, -30.8, -98.1, -152.8, 51.5, 1.7])
    plant, t, q, v, back = _retreat(q0)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    qp_margin = 0.02  # the QP's own (differential_ik_parameters)
    margin = np.minimum(q - lo, hi - q)
    assert margin.min() >= qp_margin + RETRACT_LIMIT_MARGIN - 1e-9
    # The velocity damper: a4 approaches its retreat limit at most distance / damping time.
    band = lo[3] + qp_margin + RETRACT_LIMIT_MARGIN
    # (the velocity logged at a step was chosen at the reference one step before)
    assert np.all(-v[1:, 3] <= (q[:-1, 3] - band) / LIMIT_DAMPING_TIME + 1e-9)
    # The hand withdrew far enough for open fingers to clear a 4.4 cm-radius object, the
    # withdraw turned into the joint-space return long before its 3 s (once the limit had
    # slowed it), and the reference is back at the start.
    assert back.max() > 0.06
    assert t[np.argmax(back)] < 1.5
    assert q[-1] == pytest.approx(q0, abs=1e-3)
    # Without the band (margin 0, an abrupt damper) the same withdraw runs a4 up to the QP's
    # 1.15° margin: the configuration does test the limit.
    plant, _, q, _, back = _retreat(q0, retract_limit_margin=0.0, limit_damping_time=1e-3)
    assert np.degrees(np.minimum(q - lo, hi - q).min()) < 1.2
    assert back.max() > 0.12


def test_a_stalled_withdraw_goes_on_until_the_hand_has_withdrawn_6_cm():
    """The withdraw's clearance rule alone (``withdraw_velocities``): with the elbow (a4)
    on its retreat band the QP cannot move the hand along its -z; the withdraw still goes
    on while the hand is less than ``WITHDRAW_CLEARANCE`` back from where the retreat began
    (open fingers clear the object first), and turns into the return once it is farther."""
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    q0 = np.radians([29.7, 55.5, -30.8, -98.1, -152.8, 51.5, 1.7])
    solver = DifferentialIKSolver(plant, grasp, 0.01, q0)
    ctx = plant.CreateDefaultContext()

    def step(a4, withdrawn):
        q = q0.copy()
        q[3] = a4
        plant.SetPositions(ctx, q)
        X = grasp.CalcPoseInWorld(ctx)
        z = X.rotation().matrix()[:, 2]
        start = np.concatenate([X.translation() + withdrawn * z, z])  # began `withdrawn` ago
        return solver.withdraw_velocities(q, np.zeros(7), start)

    band = plant.GetPositionLowerLimits()[3] + 0.02 + RETRACT_LIMIT_MARGIN
    for withdrawn in (0.0, WITHDRAW_CLEARANCE - 0.002):
        v, goes_on = step(band, withdrawn)
        assert np.abs(v).max() < 1e-6 and goes_on  # stalled, but not yet clear
    v, goes_on = step(band, WITHDRAW_CLEARANCE + 0.002)
    assert not goes_on  # stalled and clear: the return begins
    v, goes_on = step(q0[3], WITHDRAW_CLEARANCE + 0.01)  # free to withdraw: it goes on
    assert goes_on and np.abs(v).max() > 0.1


def test_a_stalled_withdraw_slows_at_the_acceleration_limit_instead_of_stopping_dead():
    """The stalled withdraw above from a held 0.5 rad/s on a2: without a limit it returns
    zero velocities (a 0.5 rad/s jump in one step); with ``max_joint_acceleration`` it
    changes by at most a·Δt (0.2 rad/s at 20 rad/s²)."""
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    q = np.radians([29.7, 55.5, -30.8, -98.1, -152.8, 51.5, 1.7])
    q[3] = plant.GetPositionLowerLimits()[3] + 0.02 + RETRACT_LIMIT_MARGIN
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    X = grasp.CalcPoseInWorld(ctx)
    z = X.rotation().matrix()[:, 2]
    start = np.concatenate([X.translation(), z])
    v = np.array([0, 0.5, 0, 0, 0, 0, 0])
    change = {}
    for a in (math.inf, 20.0):
        solver = DifferentialIKSolver(plant, grasp, 0.01, q, max_joint_acceleration=a)
        v_next, goes_on = solver.withdraw_velocities(q, v, start)
        assert goes_on  # not yet clear
        change[a] = np.abs(v_next - v).max()
    assert change[math.inf] == pytest.approx(0.5)
    assert change[20.0] <= 20.0 * 0.01 + 1e-4


def test_differential_ik_reference_moves_every_integration_step_along_the_held_velocity():
    # Control every 10 ms, reference integrated every 1 ms. What a system sampling at 1 kHz
    # reads (a logger, as the plant: the values before that instant's updates) is the
    # linear interpolation q_k + v_k (t - t_k) of the references q_k at the control steps
    # t_k, q_{k+1} = q_k + v_k Δt, v_k the velocity held from t_k on.
    plant, grasp = add_control_arm(RigidTransform([0, 0, 0.6]))
    q0 = np.radians([0, 40, 0, -80, 0, 50, 0])
    builder = DiagramBuilder()
    ik = builder.AddSystem(DifferentialIK(plant, grasp, 0.01, q0, integration_step=1e-3))
    src = builder.AddSystem(ConstantVectorSource(np.array([0.05, -0.03, 0.04, 0, 0, 0.2])))
    builder.Connect(src.get_output_port(), ik.GetInputPort("twist_command"))
    log = LogVectorOutput(ik.GetOutputPort("state_desired"), builder, 1e-3)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.2)
    x = log.FindLog(sim.get_context()).data().T  # rows at t = 0, 1, ..., 200 ms
    q, v = x[:, :7], x[:, 7:]
    assert np.allclose(q[0], q0) and np.linalg.norm(v[1]) > 0.01
    for i in range(1, 200):
        k = 10 * ((i - 1) // 10)  # the control step whose velocity is held at sample i
        assert np.allclose(v[i], v[k + 1], atol=1e-15)
        assert q[i] == pytest.approx(q[k] + (i - k) * 1e-3 * v[k + 1], abs=1e-12)
    with pytest.raises(HandoverError, match="whole number"):
        DifferentialIK(plant, grasp, 0.01, q0, integration_step=3e-3)
