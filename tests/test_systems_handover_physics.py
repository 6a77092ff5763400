"""The haptic release with real contact: a giver gripper holds a box, a receiver gripper
closes on its upper part and lifts; the giver's wrist load (WristLoadEstimator) crosses
zero and ReleaseLogic opens the giver's fingers. Built from the systems alone, on a small
plant of two grippers on vertical sliders (no arms)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.geometry import Box, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PdControllerGains,
    PrismaticJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, MatrixGain

from handover_drake.scenario.config import ReceiverConfig, ReleaseConfig
from handover_drake.systems import (
    AddFingerSensor,
    AddFramePoseSource,
    AddGripperCommand,
    AddReleaseLogic,
    AddWristLoadEstimator,
    AddWristWrenchSensor,
    ReceiverGraspLogic,
    ReceiverPhase,
    ReleasePhase,
)
from handover_drake.systems.receiver_grasp import ReceiverGraspParameters
from handover_drake.systems.release import ReleaseParameters

G = 9.81
BOX_MASS, HALF_WIDTH = 0.3, 0.03
WRIST_MASS, PALM_MASS, FINGER_MASS = 1.0, 0.3, 0.05
GIVER_Z, RECEIVER_Z, BOX_Z = 0.25, 0.35, 0.3


def _inertia(mass, size):
    return SpatialInertia(mass, np.zeros(3), UnitInertia.SolidBox(*size))


def _add_gripper(plant, name, z, friction):
    """A wrist on a vertical PD slider, a palm welded to it (the wrist 'sensor'), two PD
    fingers sliding along ±y whose pad faces sit at y = ±q."""
    arm = plant.AddModelInstance(f"{name}_arm")
    gripper = plant.AddModelInstance(f"{name}_gripper")
    wrist = plant.AddRigidBody(f"{name}_wrist", arm, _inertia(WRIST_MASS, (0.05, 0.05, 0.05)))
    base = plant.AddFrame(
        FixedOffsetFrame(f"{name}_base", plant.world_frame(), RigidTransform([0.0, 0.0, z]))
    )
    slider = plant.AddJoint(
        PrismaticJoint(f"{name}_lift", base, wrist.body_frame(), [0.0, 0.0, 1.0])
    )
    plant.AddJointActuator(f"{name}_lift_motor", slider).set_controller_gains(
        PdControllerGains(p=2e4, d=600.0)
    )
    palm = plant.AddRigidBody(f"{name}_palm", gripper, _inertia(PALM_MASS, (0.1, 0.1, 0.02)))
    weld = plant.WeldFrames(wrist.body_frame(), palm.body_frame())
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = plant.AddRigidBody(
            f"{name}_{side}", gripper, _inertia(FINGER_MASS, (0.02, 0.01, 0.04))
        )
        joint = plant.AddJoint(PrismaticJoint(
            f"{name}_{side}_slider", palm.body_frame(), finger.body_frame(), [0.0, sign, 0.0],
            pos_lower_limit=0.0, pos_upper_limit=0.08,
        ))
        motor = plant.AddJointActuator(f"{name}_{side}_motor", joint, effort_limit=40.0)
        motor.set_controller_gains(PdControllerGains(p=4000.0, d=100.0))
        for k, dz in enumerate((-0.015, -0.005, 0.005, 0.015)):  # a column of pad spheres
            plant.RegisterCollisionGeometry(
                finger, RigidTransform([0.0, sign * 0.004, dz]), Sphere(0.004),
                f"{name}_{side}_pad{k}", friction,
            )
    return arm, gripper, palm, weld


def build(pulls=True, transfer_timeout=1.0):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder
    )
    friction = CoulombFriction(1.0, 1.0)
    g_arm, g_grip, g_palm, g_weld = _add_gripper(plant, "giver", GIVER_Z, friction)
    r_arm, r_grip, r_palm, _ = _add_gripper(plant, "receiver", RECEIVER_Z, friction)
    box = plant.AddRigidBody(
        "box", plant.AddModelInstance("object"), _inertia(BOX_MASS, (0.05, 0.06, 0.2))
    )
    plant.RegisterCollisionGeometry(box, RigidTransform(), Box(0.05, 2 * HALF_WIDTH, 0.2),
                                    "box", friction)
    plant.Finalize()
    plant.SetDefaultFloatingBaseBodyPose(box, RigidTransform([0.0, 0.0, BOX_Z]))
    gripper_mass = PALM_MASS + 2 * FINGER_MASS

    # Giver: holds still, grip closed until the release logic opens it.
    hold = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(g_arm))
    wrench = AddWristWrenchSensor(builder, plant, g_weld, g_palm)
    load = AddWristLoadEstimator(builder, wrench.get_output_port(), gripper_mass=gripper_mass,
                                 gravity=plant.gravity_field().gravity_vector(),
                                 time_constant=0.005, time_step=1e-3)
    release = AddReleaseLogic(builder, load, 1e-3, ReleaseParameters(**dict(
        ReleaseConfig().machine_parameters(), release_threshold=0.1,
        debounce_time=0.01, transfer_timeout=transfer_timeout, deceleration_time=0.2,
    )))
    giver_cmd = AddGripperCommand(builder, plant, g_grip, [0.06, 0.06], [0.0, 0.0],
                                  closing_speed=0.2, opening_speed=0.2, time_step=1e-3,
                                  initially_closed=True, finger_stiffness=4000.0)
    builder.Connect(release.GetOutputPort("grip"), giver_cmd.GetInputPort("grip"))
    # the release's light hold squeezes from where the giver's fingers are, with the load
    builder.Connect(plant.get_state_output_port(g_grip), giver_cmd.GetInputPort("finger_state"))
    builder.Connect(release.GetOutputPort("hold_force"), giver_cmd.GetInputPort("hold_force"))

    # Receiver: at its target from the start; closes after a dwell, then lifts 3 cm.
    logic = builder.AddSystem(ReceiverGraspLogic(1e-3, ReceiverGraspParameters(**dict(
        ReceiverConfig().grasp_parameters(), dwell_time=0.2, grasp_force_threshold=5.0,
        pull_delay=0.05, pull_speed=0.1, pull_distance=0.03, pulls=pulls,
    ))))
    hand = AddFramePoseSource(builder, plant, r_palm.body_frame())
    builder.Connect(hand.get_output_port(), logic.GetInputPort("hand_pose"))
    builder.Connect(hand.get_output_port(), logic.GetInputPort("target_pose"))
    fingers = AddFingerSensor(builder, plant, r_grip)
    builder.Connect(fingers.GetOutputPort("finger_force"), logic.GetInputPort("finger_force"))
    builder.Connect(fingers.GetOutputPort("finger_width"), logic.GetInputPort("finger_width"))
    receiver_cmd = AddGripperCommand(builder, plant, r_grip, [0.06, 0.06], [0.0, 0.0],
                                     closing_speed=0.2, opening_speed=0.2, time_step=1e-3,
                                     initially_closed=False)
    builder.Connect(logic.GetOutputPort("grip"), receiver_cmd.GetInputPort("grip"))
    builder.Connect(logic.GetOutputPort("joint_grasp"), release.GetInputPort("joint_grasp"))
    # The pull moves the receiver's slider: desired state [z, ż] from the pull offset.
    lift = builder.AddSystem(MatrixGain(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])))
    builder.Connect(logic.GetOutputPort("pull_offset"), lift.get_input_port())
    builder.Connect(lift.get_output_port(), plant.get_desired_state_input_port(r_arm))

    logs = {
        "load": LogVectorOutput(load.GetOutputPort("load"), builder, 1e-3),
        "box": LogVectorOutput(plant.get_state_output_port(box.model_instance()), builder, 1e-3),
        "giver_fingers": LogVectorOutput(plant.get_state_output_port(g_grip), builder, 1e-3),
    }
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(ctx, g_grip, [HALF_WIDTH - 2e-4] * 2)  # the giver already holds it
    plant.SetPositions(ctx, r_grip, [0.06, 0.06])
    return simulator, release, logic, logs


def _log(logs, name, simulator):
    data = logs[name].FindLog(simulator.get_context())
    return data.sample_times(), data.data()


def test_receiver_lifts_and_the_giver_lets_go_after_the_zero_crossing():
    simulator, release, logic, logs = build(pulls=True)
    simulator.AdvanceTo(1.2)
    root = simulator.get_context()
    rel = release.events(release.GetMyContextFromRoot(root))
    rec = logic.events(logic.GetMyContextFromRoot(root))
    t, load = _log(logs, "load", simulator)
    load = load[0]
    # Before the receiver closes, the giver's wrist carries the box: m·g.
    still = (t > 0.1) & (t < rec["close"])
    assert np.abs(load[still] - BOX_MASS * G).max() < 0.05
    # The sequence of section 5: grasp, joint grasp, lift, zero crossing, release.
    assert rec["close"] == pytest.approx(0.2, abs=2e-3)
    assert rec["close"] < rec["grasp"] <= rel["joint_grasp"] + 1e-3
    assert rel["joint_grasp"] < rec["pull_start"] < rel["zero_crossing"] < rel["release"]
    assert release.phase(release.GetMyContextFromRoot(root)) == ReleasePhase.RETRACT
    # Never opened while it carried a meaningful part of the load.
    t_open = rel["release"]
    assert load[(t > t_open - 0.01) & (t <= t_open)].max() <= -0.1 + 1e-9
    # The box went with the receiver: lifted by its 3 cm pull, never dropped.
    _, box = _log(logs, "box", simulator)
    z = box[6]
    assert z.min() > BOX_Z - 0.004
    assert z[-1] == pytest.approx(BOX_Z + 0.03, abs=0.006)
    _, giver = _log(logs, "giver_fingers", simulator)
    assert giver[:2, -1].min() > 0.05  # the giver's fingers opened
    assert logic.phase(logic.GetMyContextFromRoot(root)) == ReceiverPhase.HOLDING


def test_receiver_that_never_pulls_leaves_the_box_with_the_giver():
    simulator, release, logic, logs = build(pulls=False, transfer_timeout=0.5)
    simulator.AdvanceTo(1.0)
    root = simulator.get_context()
    rel = release.events(release.GetMyContextFromRoot(root))
    assert math.isnan(rel["release"])
    assert rel["timeout"] == pytest.approx(rel["joint_grasp"] + 0.5, abs=2e-3)
    assert release.phase(release.GetMyContextFromRoot(root)) == ReleasePhase.TIMED_OUT
    assert logic.phase(logic.GetMyContextFromRoot(root)) == ReceiverPhase.GRASPED
    _, giver = _log(logs, "giver_fingers", simulator)
    assert giver[:2].max() < HALF_WIDTH  # the giver's fingers never opened
    _, box = _log(logs, "box", simulator)
    assert np.abs(box[6] - BOX_Z).max() < 0.004
