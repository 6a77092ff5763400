"""The compliant arm: Cartesian impedance with gravity compensation on a real discrete plant."""

from __future__ import annotations

import numpy as np
import pytest
from handover_drake.models import models_dir
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from handover_drake.errors import HandoverError
from handover_drake.systems.impedance import (
    CartesianImpedanceController,
    add_torque_controlled_arm,
    control_model,
    torque_controlled_arm_urdf,
)

X_WB = RigidTransform([1.5, 0.0, 0.6])
Q0 = np.radians([10.35, 3.95, 5.59, -110.15, 55.50, -38.58, -31.93])  # the receiver's start
STIFFNESS = [300.0, 300.0, 300.0, 20.0, 20.0, 20.0]
FLANGE_TO_GRASP = 0.16


def run(duration=1.5, external_force=None, feedforward=None, q_desired=Q0, free=None):
    """The arm (gravity on, no plant PD) with its gripper, under the controller."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    arm = add_torque_controlled_arm(plant, X_WB)
    parser = Parser(plant, "gripper")
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    (gripper,) = parser.AddModels(str(models_dir() / "parallel_gripper.urdf"))
    plant.WeldFrames(plant.GetFrameByName("tool0", arm), plant.GetFrameByName("palm", gripper))
    plant.Finalize()
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    ctrl = builder.AddSystem(CartesianImpedanceController(
        cplant, grasp, STIFFNESS, damping_ratio=1.0,
        nullspace_stiffness=np.full(7, 5.0), nullspace_damping=np.full(7, 1.0),
        free_stiffness=[1000.0] * 3 + [50.0] * 3))
    builder.Connect(plant.get_state_output_port(arm), ctrl.GetInputPort("state"))
    desired = builder.AddSystem(ConstantVectorSource(np.concatenate([q_desired, np.zeros(7)])))
    builder.Connect(desired.get_output_port(), ctrl.GetInputPort("state_desired"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port(arm))
    fingers = builder.AddSystem(ConstantVectorSource(np.array([0.09, 0.09, 0.0, 0.0])))
    builder.Connect(fingers.get_output_port(), plant.get_desired_state_input_port(gripper))
    if feedforward is not None:
        ff = builder.AddSystem(ConstantVectorSource(np.asarray(feedforward, float)))
        builder.Connect(ff.get_output_port(), ctrl.GetInputPort("wrench_feedforward"))
    if free is not None:
        u = builder.AddSystem(ConstantVectorSource(np.array([free])))
        builder.Connect(u.get_output_port(), ctrl.GetInputPort("holding"))
    palm = plant.GetBodyByName("palm", gripper)
    if external_force is not None:
        f = ExternallyAppliedSpatialForce()
        f.body_index = palm.index()
        f.p_BoBq_B = np.array([0.0, 0.0, FLANGE_TO_GRASP])  # at the grasp point
        f.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(external_force, float))
        src = builder.AddSystem(ConstantValueSource(AbstractValue.Make([f])))
        builder.Connect(src.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetPositions(ctx, arm, Q0)
    plant.SetPositions(ctx, gripper, [0.09, 0.09])
    sim.AdvanceTo(duration)
    grasp_plant = plant.GetFrameByName("tool0", arm)
    X_WF = grasp_plant.CalcPoseInWorld(ctx)
    return X_WF.multiply(np.array([0.0, 0.0, FLANGE_TO_GRASP])), plant, ctx, arm


def reference_point(q):
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    c = cplant.CreateDefaultContext()
    cplant.SetPositions(c, cplant.arm_instance, q)
    return grasp.CalcPoseInWorld(c).translation()


def test_gravity_is_compensated_by_the_controller_and_the_hand_holds_its_pose():
    p, plant, ctx, arm = run()
    assert np.linalg.norm(p - reference_point(Q0)) < 1e-3
    assert np.abs(plant.GetVelocities(ctx, arm)).max() < 1e-3
    assert np.linalg.norm(plant.gravity_field().gravity_vector()) > 9.0  # gravity on


def test_the_hand_yields_to_a_force_by_the_cartesian_stiffness():
    f = np.array([0.0, 4.0, 9.0])  # N at the grasp point
    p, *_ = run(external_force=f, duration=2.0)
    d = p - reference_point(Q0)
    np.testing.assert_allclose(d, f / np.array(STIFFNESS[:3]), atol=0.1 * np.linalg.norm(f) / 300)


def test_in_free_motion_the_hand_is_stiffer():
    f = np.array([0.0, 0.0, 9.0])
    p, *_ = run(external_force=f, duration=2.0, free=0.0)  # holding = 0
    d = p - reference_point(Q0)
    assert d[2] == pytest.approx(9.0 / 1000.0, rel=0.15)


def test_a_feedforward_wrench_pushes_the_hand_as_an_external_force_would():
    p, *_ = run(feedforward=[0, 0, 0, 0, 0, 6.0], duration=2.0)
    d = p - reference_point(Q0)
    assert d[2] == pytest.approx(6.0 / 300.0, rel=0.1)
    assert np.linalg.norm(d[:2]) < 2e-3


def test_the_arm_model_without_plant_gains_and_the_checks():
    text = torque_controlled_arm_urdf()
    assert "<drake:controller_gains" not in text and text.count("<actuator") == 7
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    with pytest.raises(HandoverError, match="stiffness"):
        CartesianImpedanceController(cplant, grasp, [1.0, 2.0])


def test_nullspace_torque_is_the_pseudo_inverse_projection_also_at_a_singular_jacobian():
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    ctrl = CartesianImpedanceController(cplant, grasp, STIFFNESS,
                                        nullspace_stiffness=np.full(7, 5.0))
    rng = np.random.default_rng(1)
    for _ in range(50):
        J, y = rng.normal(size=(6, 7)), rng.normal(size=7)
        want = (np.eye(7) - np.linalg.pinv(J) @ J).T @ y
        np.testing.assert_allclose(ctrl.nullspace_torque(J, y), want, atol=1e-10)
    J = rng.normal(size=(6, 7))
    J[5] = J[4]  # rank 5: J Jᵀ is singular
    y = rng.normal(size=7)
    want = (np.eye(7) - np.linalg.pinv(J) @ J).T @ y
    np.testing.assert_allclose(ctrl.nullspace_torque(J, y), want, atol=1e-10)
