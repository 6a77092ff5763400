"""WristLoadEstimator on a real MultibodyPlant: a flange on an actuated vertical slider
carrying a gripper (welded through rotated joint frames) that carries a payload."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from handover_drake.errors import HandoverError
from handover_drake.systems import (
    AddWristLoadEstimator,
    AddWristWrenchSensor,
    WristLoadEstimator,
    WristWrenchSensor,
)

G = 9.81
FLANGE_MASS, GRIPPER_MASS, PAYLOAD_MASS = 1.5, 0.8, 0.3


def _body(plant, name, mass, instance):
    inertia = SpatialInertia(mass, np.zeros(3), UnitInertia.SolidSphere(0.05))
    return plant.AddRigidBody(name, instance, inertia)


def build(gripper_is_child=True, acceleration=0.0, tau=0.01):
    """Flange on a vertical slider whose motor force gives it the acceleration
    ``acceleration`` (0: holds still against gravity), gripper welded to it through
    rotated joint frames, payload welded to the gripper."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -G])
    arm = plant.AddModelInstance("arm")
    tool = plant.AddModelInstance("tool")
    flange = _body(plant, "flange", FLANGE_MASS, arm)
    gripper = _body(plant, "gripper", GRIPPER_MASS, tool)
    payload = _body(plant, "payload", PAYLOAD_MASS, tool)
    slider = plant.AddJoint(
        PrismaticJoint("slider", plant.world_frame(), flange.body_frame(), [0.0, 0.0, 1.0])
    )
    plant.AddJointActuator("slider_motor", slider)
    # Joint frames rotated against both bodies: the force must be rotated to the world.
    X_FlangeF = RigidTransform(RollPitchYaw(0.4, -0.7, 1.1), [0.0, 0.0, 0.1])
    X_GripperM = RigidTransform(RollPitchYaw(-0.3, 0.9, 0.2), [0.0, 0.02, -0.05])
    F = plant.AddFrame(FixedOffsetFrame("flange_tool", flange.body_frame(), X_FlangeF))
    M = plant.AddFrame(FixedOffsetFrame("gripper_mount", gripper.body_frame(), X_GripperM))
    weld = plant.WeldFrames(F, M) if gripper_is_child else plant.WeldFrames(M, F)
    plant.WeldFrames(gripper.body_frame(), payload.body_frame(), RigidTransform([0.05, 0.0, 0.0]))
    plant.Finalize()
    sensor = AddWristWrenchSensor(builder, plant, weld, gripper)
    estimator = AddWristLoadEstimator(
        builder, sensor.get_output_port(), gripper_mass=GRIPPER_MASS, gravity=[0.0, 0.0, -G],
        time_constant=tau, time_step=1e-3,
    )
    total_mass = FLANGE_MASS + GRIPPER_MASS + PAYLOAD_MASS
    motor = builder.AddSystem(ConstantVectorSource([total_mass * (G + acceleration)]))
    builder.Connect(motor.get_output_port(), plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    return diagram, plant, estimator, weld, gripper


def outputs(estimator, context):
    c = estimator.GetMyContextFromRoot(context)
    return tuple(
        float(estimator.GetOutputPort(n).Eval(c)[0]) for n in ("load", "load_raw", "load_valid")
    )


@pytest.mark.parametrize("gripper_is_child", [True, False])
def test_reads_payload_weight_when_still(gripper_is_child):
    diagram, plant, estimator, weld, gripper = build(gripper_is_child)
    assert (weld.child_body().index() == gripper.index()) == gripper_is_child
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.3)
    z = plant.GetPositions(plant.GetMyContextFromRoot(simulator.get_context()))[0]
    assert abs(z) < 1e-6  # motor force = total weight: the flange holds still
    load, raw, valid = outputs(estimator, simulator.get_context())
    assert valid == 1.0
    assert raw == pytest.approx(PAYLOAD_MASS * G, abs=0.002)
    assert load == pytest.approx(PAYLOAD_MASS * G, abs=0.002)


def test_ignores_the_zero_sample_before_the_first_step():
    diagram, plant, estimator, *_ = build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    ctx = simulator.get_context()
    # The plant's sampled reaction forces are all zero now; a naive estimate reads -m_g g.
    forces = plant.get_reaction_forces_output_port().Eval(plant.GetMyContextFromRoot(ctx))
    assert all(not np.any(f.get_coeffs()) for f in forces)
    assert estimator.measure(estimator.GetMyContextFromRoot(ctx)) is None
    assert outputs(estimator, ctx) == (0.0, 0.0, 0.0)
    # From the first real sample on, the filter starts at the measured load: no ramp
    # from zero, never the tared -m_g g.
    seen = []
    for k in range(1, 30):
        simulator.AdvanceTo(k * 1e-3)
        seen.append(outputs(estimator, ctx))
    loads = np.array([s[0] for s in seen if s[2] == 1.0])
    assert loads.size >= 25
    assert np.all(np.abs(loads - PAYLOAD_MASS * G) < 0.01)


def test_accelerating_upward_reads_the_inertial_load():
    a = 2.0
    diagram, plant, estimator, *_ = build(acceleration=a)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.1)
    z = plant.GetPositions(plant.GetMyContextFromRoot(simulator.get_context()))[0]
    assert z == pytest.approx(0.5 * a * 0.1**2, rel=0.05)  # the slider really accelerates
    load, raw, _ = outputs(estimator, simulator.get_context())
    # Only the gripper's static weight is tared: its inertia m_g·a loads the wrist too
    # (the swing during fast arm motion that the release logic must tolerate).
    expected = PAYLOAD_MASS * (G + a) + GRIPPER_MASS * a
    assert raw == pytest.approx(expected, abs=0.01)
    assert load == pytest.approx(expected, abs=0.01)


def _fixed_input_estimator(tau):
    """The estimator alone, its wrist wrench fixed by hand (world frame)."""
    estimator = WristLoadEstimator(gripper_mass=GRIPPER_MASS, gravity=[0.0, 0.0, -G],
                                   time_constant=tau, time_step=1e-3)
    context = estimator.CreateDefaultContext()

    def set_force(f_world_z):
        estimator.GetInputPort("wrist_wrench").FixValue(
            context, [0.1, -0.2, 0.05, 0.3, -0.4, f_world_z]
        )

    return estimator, context, set_force


def test_filter_time_constant_on_a_load_step():
    tau, dt = 0.02, 1e-3
    estimator, context, set_force = _fixed_input_estimator(tau)
    simulator = Simulator(estimator, context)
    set_force((GRIPPER_MASS + PAYLOAD_MASS) * G)
    simulator.AdvanceTo(dt)  # one update, at t = 0
    assert estimator.GetOutputPort("load").Eval(context)[0] == pytest.approx(PAYLOAD_MASS * G)
    set_force(GRIPPER_MASS * G)  # the receiver takes the whole payload at once
    n = round(tau / dt)
    simulator.AdvanceTo(dt + n * dt)  # n updates with the new force
    assert estimator.GetOutputPort("load_raw").Eval(context)[0] == pytest.approx(0.0, abs=1e-9)
    # After one time constant, 1/e of the step remains.
    load = estimator.GetOutputPort("load").Eval(context)[0]
    assert load == pytest.approx(PAYLOAD_MASS * G * np.exp(-1.0), rel=1e-6)


def test_rejects_bad_settings():
    _, plant, _, weld, _ = build()
    good = {"gripper_mass": 0.5, "gravity": [0.0, 0.0, -G], "time_constant": 0.01,
            "time_step": 1e-3}
    with pytest.raises(HandoverError, match="gripper_mass"):
        WristLoadEstimator(**{**good, "gripper_mass": -1.0})
    with pytest.raises(HandoverError, match="time_constant"):
        WristLoadEstimator(**{**good, "time_constant": -0.1})
    with pytest.raises(HandoverError, match="gravity"):
        WristLoadEstimator(**{**good, "gravity": [0.0, 0.0, 0.0]})
    with pytest.raises(HandoverError, match="neither side"):
        WristWrenchSensor(plant, weld, gripper_body=plant.world_body())
