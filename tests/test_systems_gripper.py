"""GripperCommand and FingerSensor on a real two-finger gripper with plant-internal PD,
closing on a box with point contact, and ReceiverGraspLogic reading its force."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import PdControllerGains, PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from tolerances import assert_same_bits

from handover_drake.errors import HandoverError
from handover_drake.scenario.config import ReceiverConfig
from handover_drake.systems import (
    AddFingerSensor,
    AddGripperCommand,
    GripperCommand,
    ReceiverGraspLogic,
    ReceiverPhase,
    pose_vector,
)
from handover_drake.systems.receiver_grasp import ReceiverGraspParameters

HALF_WIDTH = 0.03  # the box is 6 cm across the closing axis
OPEN, CLOSED = 0.06, 0.0  # finger targets: distance of each pad from the mid-plane, m


def gripper_plant(builder, with_object=True):
    """A two-finger gripper (PD p = 4000 N/m, 40 N effort) above a 6 cm box on a table."""
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder
    )
    gripper = plant.AddModelInstance("gripper")
    friction = CoulombFriction(1.0, 1.0)
    palm = plant.AddRigidBody(
        "palm", gripper, SpatialInertia(0.5, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.02))
    )
    plant.WeldFrames(plant.world_frame(), palm.body_frame(), RigidTransform([0.0, 0.0, 0.2]))
    for side, axis in (("left", 1.0), ("right", -1.0)):
        finger = plant.AddRigidBody(
            f"{side}_finger", gripper,
            SpatialInertia(0.05, np.zeros(3), UnitInertia.SolidBox(0.02, 0.01, 0.06)),
        )
        joint = plant.AddJoint(PrismaticJoint(
            f"{side}_slider", palm.body_frame(), finger.body_frame(), [0.0, axis, 0.0],
            pos_lower_limit=0.0, pos_upper_limit=0.075,
        ))
        actuator = plant.AddJointActuator(f"{side}_motor", joint, effort_limit=40.0)
        actuator.set_controller_gains(PdControllerGains(p=4000.0, d=150.0))
        pad = RigidTransform([0.0, axis * 0.005, -0.06])  # the pad face at the joint position
        plant.RegisterCollisionGeometry(finger, pad, Box(0.02, 0.01, 0.06), f"{side}_pad",
                                        friction)
    if with_object:
        inertia = SpatialInertia(0.3, np.zeros(3), UnitInertia.SolidBox(0.05, 0.06, 0.1))
        obj = plant.AddRigidBody("box", plant.AddModelInstance("object"), inertia)
        plant.RegisterCollisionGeometry(obj, RigidTransform(), Box(0.05, 2 * HALF_WIDTH, 0.1),
                                        "box", friction)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, 0.05 - 0.005]),
                                        Box(0.3, 0.3, 0.01), "table", friction)
    plant.Finalize()
    if with_object:
        plant.SetDefaultFloatingBaseBodyPose(obj, RigidTransform([0.0, 0.0, 0.1 + 1e-4]))
    return plant, gripper


def build(with_object=True, closing_speed=0.2):
    builder = DiagramBuilder()
    plant, gripper = gripper_plant(builder, with_object)
    command = AddGripperCommand(builder, plant, gripper, [OPEN, OPEN], [CLOSED, CLOSED],
                                closing_speed=closing_speed, opening_speed=closing_speed,
                                time_step=1e-3, initially_closed=False)
    sensor = AddFingerSensor(builder, plant, gripper)
    logic = builder.AddSystem(ReceiverGraspLogic(1e-3, ReceiverGraspParameters(**dict(
        ReceiverConfig().grasp_parameters(), grasp_force_threshold=5.0, pulls=False,
        closed_width=0.005,
    ))))
    builder.Connect(logic.GetOutputPort("grip"), command.GetInputPort("grip"))
    builder.Connect(sensor.GetOutputPort("finger_force"), logic.GetInputPort("finger_force"))
    builder.Connect(sensor.GetOutputPort("finger_width"), logic.GetInputPort("finger_width"))
    pose = builder.AddSystem(ConstantVectorSource(pose_vector(RigidTransform())))
    builder.Connect(pose.get_output_port(), logic.GetInputPort("hand_pose"))
    builder.Connect(pose.get_output_port(), logic.GetInputPort("target_pose"))  # "at target"
    force_log = LogVectorOutput(sensor.GetOutputPort("finger_force"), builder, 1e-3)
    width_log = LogVectorOutput(sensor.GetOutputPort("finger_width"), builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_ctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_ctx, gripper, [OPEN, OPEN])
    return simulator, plant, logic, force_log, width_log


def test_fingers_close_on_the_object_until_the_force_threshold():
    simulator, _, logic, force_log, width_log = build(closing_speed=0.2)
    simulator.AdvanceTo(0.4)
    ctx = simulator.get_context()
    logic_ctx = logic.GetMyContextFromRoot(ctx)
    events = logic.events(logic_ctx)
    assert logic.phase(logic_ctx) == ReceiverPhase.GRASPED
    # The pads travel 3 cm at 0.2 m/s before touching the box: about 0.15 s.
    assert events["grasp"] - events["close"] == pytest.approx(0.15, abs=0.03)
    force = force_log.FindLog(ctx)
    width = width_log.FindLog(ctx)
    t = force.sample_times()
    assert force.data()[0, t < events["close"] + 0.1].max() < 1.0  # no contact while closing
    assert force.data()[0, -1] == pytest.approx(40.0, rel=0.1)  # the PD effort limit
    # Stopped by the box (point contact lets the pads sink in a few millimetres at 40 N).
    assert width.data()[0, -1] == pytest.approx(2 * HALF_WIDTH, abs=5e-3)
    assert width.data()[0, 0] == pytest.approx(2 * OPEN)


def test_closing_on_nothing_is_missed_by_width():
    simulator, _, logic, _, _ = build(with_object=False)
    simulator.AdvanceTo(0.6)
    logic_ctx = logic.GetMyContextFromRoot(simulator.get_context())
    assert logic.phase(logic_ctx) == ReceiverPhase.MISSED
    assert logic.GetOutputPort("joint_grasp").Eval(logic_ctx)[0] == 0.0


def test_gripper_command_ramps_at_the_finger_speed():
    speeds = {"time_step": 1e-3, "initially_closed": False}
    cmd = GripperCommand([0.07, 0.07], [0.0, 0.0], closing_speed=0.1, opening_speed=0.5,
                         **speeds)
    ctx = cmd.CreateDefaultContext()
    sim = Simulator(cmd, ctx)
    port = cmd.GetInputPort("grip")
    port.FixValue(ctx, [1.0])
    sim.AdvanceTo(0.2)
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x[:2] == pytest.approx([0.07 - 0.1 * 0.2] * 2, abs=1e-9)
    assert x[2:] == pytest.approx([-0.1, -0.1])
    sim.AdvanceTo(1.0)
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x == pytest.approx([0.0, 0.0, 0.0, 0.0], abs=1e-12)
    port.FixValue(ctx, [0.0])
    sim.AdvanceTo(1.1)
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x[:2] == pytest.approx([0.05, 0.05], abs=1e-9)
    speeds = {**speeds, "closing_speed": 0.1, "opening_speed": 0.1}
    closed = GripperCommand([0.07], [0.0], **{**speeds, "initially_closed": True})
    assert closed.GetOutputPort("desired_state").Eval(closed.CreateDefaultContext())[0] == 0.0
    with pytest.raises(HandoverError, match="equal size"):
        GripperCommand([0.07, 0.07], [0.0], **speeds)
    with pytest.raises(HandoverError, match="closing_speed"):
        GripperCommand([0.07], [0.0], **{**speeds, "closing_speed": 0.0})


def test_gripper_closes_fast_while_clear_of_the_object_then_slows():
    """Two-speed closing: 0.5 m/s down to the contact position (0.05 m), 0.1 m/s after; the
    opening is unchanged."""
    cmd = GripperCommand([0.09, 0.09], [0.01, 0.01], closing_speed=0.1, opening_speed=0.5,
                         time_step=1e-3, initially_closed=False, free_closing_speed=0.5,
                         contact_positions=[0.05, 0.05])
    ctx = cmd.CreateDefaultContext()
    sim = Simulator(cmd, ctx)
    port = cmd.GetInputPort("grip")
    port.FixValue(ctx, [1.0])
    sim.AdvanceTo(0.04)  # 0.5 m/s for 0.04 s: 2 cm, still clear
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x[:2] == pytest.approx([0.07, 0.07], abs=1e-9)
    assert x[2:] == pytest.approx([-0.5, -0.5])
    sim.AdvanceTo(0.08)  # at the contact position at 0.08 s, then 0.1 m/s
    sim.AdvanceTo(0.18)
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x[:2] == pytest.approx([0.05 - 0.1 * 0.1] * 2, abs=1e-6)
    assert x[2:] == pytest.approx([-0.1, -0.1])
    port.FixValue(ctx, [0.0])
    sim.AdvanceTo(0.20)
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x[2:] == pytest.approx([0.5, 0.5])
    with pytest.raises(HandoverError, match="contact_positions"):
        GripperCommand([0.09], [0.01], closing_speed=0.1, opening_speed=0.5, time_step=1e-3,
                       initially_closed=False, free_closing_speed=0.5,
                       contact_positions=[0.05, 0.05])


def test_closing_axis_offset_is_the_centred_pose_along_the_closing_axis():
    """The object's axis (the centred pose's origin) along the hand's closing axis, in the
    hand's own frame: a hand turned 90° about z sees a world +y offset along its x."""
    from handover_drake.systems.gripper import ClosingAxisOffset

    seen = ClosingAxisOffset()
    c = np.sqrt(0.5)
    hand = np.array([0.1, 0.2, 0.3, c, 0.0, 0.0, c])  # x of the hand = world y
    def moved(dx, dy, dz):
        return hand + np.array([dx, dy, dz, 0.0, 0.0, 0.0, 0.0])

    assert seen.offset(hand, moved(0.0, 0.01, 0.0)) == pytest.approx(0.01)
    assert seen.offset(hand, moved(0.01, 0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)
    ctx = seen.CreateDefaultContext()
    seen.GetInputPort("hand_pose").FixValue(ctx, hand)
    seen.GetInputPort("centred_pose").FixValue(ctx, moved(0.0, -0.02, 0.005))
    assert seen.GetOutputPort("offset").Eval(ctx)[0] == pytest.approx(-0.02)


def test_two_speed_closing_follows_the_seen_object():
    """An object 1 cm toward the first finger: that finger slows 1 cm further out, the
    second 1 cm further in."""
    cmd = GripperCommand([0.09, 0.09], [0.01, 0.01], closing_speed=0.1, opening_speed=0.5,
                         time_step=1e-3, initially_closed=False, free_closing_speed=0.5,
                         contact_positions=[0.05, 0.05])
    ctx = cmd.CreateDefaultContext()
    sim = Simulator(cmd, ctx)
    cmd.GetInputPort("grip").FixValue(ctx, [1.0])
    cmd.GetInputPort("object_offset").FixValue(ctx, [0.01])
    sim.AdvanceTo(0.07)
    x = cmd.GetOutputPort("desired_state").Eval(ctx)
    assert x[0] == pytest.approx(0.06 - 0.1 * 0.01, abs=1e-6)  # slowed at 0.06 (0.06 s)
    assert x[1] == pytest.approx(0.09 - 0.5 * 0.07, abs=1e-6)  # still fast
    assert x[2:] == pytest.approx([-0.1, -0.5])


def test_light_hold_squeezes_with_the_hold_force_and_grips_again():
    """The release's light hold on the real PD gripper: closed firmly (the 40 N effort
    limit), then grip 0.5 with a 5 N hold force squeezes the box with about 5 N; grip 1
    again closes firmly; 0 opens."""
    builder = DiagramBuilder()
    plant, gripper = gripper_plant(builder)
    command = AddGripperCommand(builder, plant, gripper, [OPEN, OPEN], [CLOSED, CLOSED],
                                closing_speed=0.2, opening_speed=0.5, time_step=1e-3,
                                initially_closed=True, finger_stiffness=4000.0)
    builder.Connect(plant.get_state_output_port(gripper), command.GetInputPort("finger_state"))
    hold = builder.AddSystem(ConstantVectorSource([5.0]))
    builder.Connect(hold.get_output_port(), command.GetInputPort("hold_force"))
    sensor = AddFingerSensor(builder, plant, gripper)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), gripper,
                       [HALF_WIDTH, HALF_WIDTH])
    grip = command.GetInputPort("grip")
    cmd_ctx = command.GetMyMutableContextFromRoot(ctx)
    sensor_ctx = sensor.GetMyContextFromRoot(ctx)

    def force_after(value, t):
        grip.FixValue(cmd_ctx, [value])
        simulator.AdvanceTo(t)
        return float(sensor.GetOutputPort("finger_force").Eval(sensor_ctx)[0])

    assert force_after(1.0, 0.3) == pytest.approx(40.0, rel=0.1)
    targets = command.GetOutputPort("desired_state").Eval(cmd_ctx)
    assert force_after(0.5, 0.5) == pytest.approx(5.0, rel=0.2)
    targets = command.GetOutputPort("desired_state").Eval(cmd_ctx)
    q = plant.GetPositions(plant.GetMyContextFromRoot(ctx), gripper)
    np.testing.assert_allclose(q - targets[:2], 5.0 / 4000.0, atol=3e-4)  # F / k inside
    assert_same_bits(targets[2:], 0.0, why="held at rest: the rates are set to 0")  # held at rest
    assert force_after(1.0, 0.8) == pytest.approx(40.0, rel=0.1)
    assert force_after(0.0, 1.1) < 0.1
    with pytest.raises(HandoverError, match="finger_stiffness"):
        GripperCommand([0.07], [0.0], closing_speed=0.1, opening_speed=0.1, time_step=1e-3,
                       initially_closed=True, finger_stiffness=0.0)
