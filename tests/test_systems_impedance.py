"""The compliant arm: Cartesian impedance with gravity compensation on a real discrete plant."""

from __future__ import annotations

import itertools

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
from tolerances import assert_same_bits

from handover_drake.errors import HandoverError
from handover_drake.systems.impedance import (
    AddImpedanceActuation,
    CartesianImpedanceController,
    add_torque_controlled_arm,
    control_model,
    torque_controlled_arm_urdf,
)

X_WB = RigidTransform([1.5, 0.0, 0.6])
Q0 = np.radians([10.35, 3.95, 5.59, -110.15, 55.50, -38.58, -31.93])  # the receiver's start
STIFFNESS = [300.0, 300.0, 300.0, 20.0, 20.0, 20.0]
FLANGE_TO_GRASP = 0.16


def run(duration=1.5, **kwargs):
    """The arm's grasp point, plant, plant context and arm after ``duration`` s."""
    sim, plant, arm, _ = simulator(**kwargs)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    sim.AdvanceTo(duration)
    grasp_plant = plant.GetFrameByName("tool0", arm)
    X_WF = grasp_plant.CalcPoseInWorld(ctx)
    return X_WF.multiply(np.array([0.0, 0.0, FLANGE_TO_GRASP])), plant, ctx, arm


def simulator(external_force=None, feedforward=None, q_desired=Q0, free=None,
              update_period=0.0, time_step=1e-3, plant_damping=None):
    """The arm (gravity on, no plant PD) with its gripper, under the controller; with
    ``plant_damping`` that much of the damping in the plant's joints (added back by the
    controller)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=time_step), builder)
    arm = add_torque_controlled_arm(plant, X_WB, joint_damping=plant_damping)
    parser = Parser(plant, "gripper")
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    (gripper,) = parser.AddModels(str(models_dir() / "parallel_gripper.urdf"))
    plant.WeldFrames(plant.GetFrameByName("tool0", arm), plant.GetFrameByName("palm", gripper))
    plant.Finalize()
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    ctrl = builder.AddSystem(CartesianImpedanceController(
        cplant, grasp, STIFFNESS, damping_ratio=1.0,
        nullspace_stiffness=np.full(7, 5.0), nullspace_damping=np.full(7, 1.0),
        free_stiffness=[1000.0] * 3 + [50.0] * 3, update_period=update_period,
        plant_damping=plant_damping))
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
    return sim, plant, arm, ctrl


def reference_point(q):
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    c = cplant.CreateDefaultContext()
    cplant.SetPositions(c, cplant.arm_instance, q)
    return grasp.CalcPoseInWorld(c).translation()


@pytest.mark.parametrize("update_period", [0.0, 0.01])
def test_gravity_is_compensated_by_the_controller_and_the_hand_holds_its_pose(update_period):
    p, plant, ctx, arm = run(update_period=update_period)
    assert np.linalg.norm(p - reference_point(Q0)) < 1e-3
    assert np.abs(plant.GetVelocities(ctx, arm)).max() < 1e-3
    assert np.linalg.norm(plant.gravity_field().gravity_vector()) > 9.0  # gravity on


@pytest.mark.parametrize("update_period", [0.0, 0.01])
def test_the_hand_yields_to_a_force_by_the_cartesian_stiffness(update_period):
    f = np.array([0.0, 4.0, 9.0])  # N at the grasp point
    p, *_ = run(external_force=f, duration=2.0, update_period=update_period)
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


WRIST_DAMPING = [0.0, 0.0, 0.0, 0.0, 9.0, 9.4, 3.2]  # the receiver's default


def _wrist_step_response(time_step, plant_damping, duration=0.6, update_period=0.0):
    """Joint positions and velocities of the arm in free motion (the stiff gains) after a
    reference step of 0.2 rad on the wrist joints a5..a7, every 10 ms."""
    q_d = Q0 + np.array([0, 0, 0, 0, 0.2, 0.2, 0.2])
    sim, plant, arm, _ = simulator(q_desired=q_d, free=0.0, time_step=time_step,
                                   plant_damping=plant_damping, update_period=update_period)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    samples = []
    for t in np.arange(0.01, duration + 1e-9, 0.01):
        sim.AdvanceTo(t)
        samples.append(plant.GetPositionsAndVelocities(ctx, arm))
    return np.array(samples)


@pytest.mark.parametrize("update_period", [0.0, 0.01])
def test_damping_moved_into_the_plant_leaves_the_law_unchanged(update_period):
    # At a small step, where explicit and implicit damping agree, the arm moves as under
    # the plain law: the controller adds back what the plant's joints take.
    plain = _wrist_step_response(2.5e-4, None, 0.3, update_period)
    split = _wrist_step_response(2.5e-4, WRIST_DAMPING, 0.3, update_period)
    assert np.abs(plain[-1, :7] - Q0).max() > 0.05  # the arm did move
    np.testing.assert_allclose(split[:, :7], plain[:, :7], atol=2e-3)


def test_the_plant_damping_is_checked():
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    with pytest.raises(HandoverError, match="plant_damping"):
        CartesianImpedanceController(cplant, grasp, STIFFNESS, plant_damping=[1.0] * 6)
    with pytest.raises(HandoverError, match="joint_damping"):
        simulator(plant_damping=[-1.0] * 7)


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


def _controller(update_period=0.01):
    cplant, grasp = control_model(X_WB, FLANGE_TO_GRASP)
    return CartesianImpedanceController(
        cplant, grasp, STIFFNESS, damping_ratio=1.0, nullspace_stiffness=np.full(7, 5.0),
        nullspace_damping=np.full(7, 1.0), free_stiffness=[1000.0] * 3 + [50.0] * 3,
        update_period=update_period)


def _second_order(errors, steps):
    """The error falls as the step squared: each halving of the step quarters it."""
    ratios = [a / b for a, b in itertools.pairwise(errors)]
    assert all(3.5 < r < 4.5 for r in ratios), (errors, steps, ratios)


def test_the_linearised_law_is_exact_at_its_point_and_second_order_around_it():
    ctrl = _controller()
    rng = np.random.default_rng(3)
    steps = [1e-2, 5e-3, 2.5e-3]
    # At the linearisation point: the exact law, for any velocities and gains.
    x_bar = np.concatenate([Q0, 0.3 * rng.normal(size=7)])
    xd_bar = np.concatenate([Q0 + 0.05 * rng.normal(size=7), 0.3 * rng.normal(size=7)])
    law = ctrl.linearised_law(x_bar, xd_bar)
    for free in (0.0, 0.4, 1.0):
        np.testing.assert_allclose(ctrl.linear_torques(law, x_bar, xd_bar, free=free),
                                   ctrl.torques(x_bar, xd_bar, free=free), atol=1e-9)
    # The reference moves away from its point (the measured arm at its own, moving): the
    # pose error's and the reference twist's first order are the law's.
    xd_bar[7:] = 0.0
    law = ctrl.linearised_law(x_bar, xd_bar)
    d = rng.normal(size=7)
    errors = []
    for h in steps:
        xd = xd_bar.copy()
        xd[:7] += h * d
        errors.append(np.abs(ctrl.linear_torques(law, x_bar, xd) - ctrl.torques(x_bar, xd)).max())
    _second_order(errors, steps)
    # The arm moves away from its point (at rest, on its reference): the pose error, the
    # Jacobian, the null-space projector and the gravity forces to first order.
    x_bar = np.concatenate([Q0, np.zeros(7)])
    law = ctrl.linearised_law(x_bar, x_bar)
    errors, changes = [], []
    for h in steps:
        x = x_bar.copy()
        x[:7] += h * d
        exact = ctrl.torques(x, x_bar, free=1.0)
        errors.append(np.abs(ctrl.linear_torques(law, x, x_bar, free=1.0) - exact).max())
        changes.append(np.abs(exact - ctrl.torques(x_bar, x_bar, free=1.0)).max())
    _second_order(errors, steps)
    assert errors[0] < 0.01 * changes[0]  # 0.01 rad away: 1 % of the torque's change


def test_the_linearised_pose_error_is_second_order_around_its_point():
    """Hand and reference apart (position and orientation), both moving away."""
    ctrl = _controller()
    rng = np.random.default_rng(5)
    plant, grasp = ctrl._plant, ctrl._frame
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, plant.gripper_instance, plant.finger_positions)

    def exact(q, q_d):
        poses = []
        for qq in (q, q_d):
            plant.SetPositions(ctx, plant.arm_instance, qq)
            poses.append(grasp.CalcPoseInWorld(ctx))
        return ctrl.pose_error(*poses)

    q_bar, qd_bar = Q0, Q0 + 0.2 * rng.normal(size=7)
    law = ctrl.linearised_law(np.concatenate([q_bar, np.zeros(7)]),
                              np.concatenate([qd_bar, np.zeros(7)]))
    e_bar = exact(q_bar, qd_bar)
    assert np.linalg.norm(e_bar[3:]) > 0.1  # an orientation error of several degrees
    np.testing.assert_allclose(ctrl.linear_pose_error(law, q_bar, qd_bar), e_bar, atol=1e-12)
    steps = [1e-2, 5e-3, 2.5e-3]
    for moving in ("arm", "reference"):
        d = rng.normal(size=7)
        errors = []
        for h in steps:
            q, q_d = (q_bar + h * d, qd_bar) if moving == "arm" else (q_bar, qd_bar + h * d)
            errors.append(np.abs(ctrl.linear_pose_error(law, q, q_d) - exact(q, q_d)).max())
        _second_order(errors, steps)


def test_the_linearised_gravity_forces_are_the_models():
    ctrl = _controller()
    q = Q0 + 0.1
    g, G = ctrl.gravity_linearisation(q)
    plant = ctrl._plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, plant.gripper_instance, plant.finger_positions)
    cols = ctrl._cols

    def gravity(qq):
        plant.SetPositions(ctx, plant.arm_instance, qq)
        return plant.CalcGravityGeneralizedForces(ctx)[cols]

    np.testing.assert_allclose(g, gravity(q), atol=1e-12)
    h = 1e-5
    central = np.column_stack([(gravity(q + h * e) - gravity(q - h * e)) / (2 * h)
                               for e in np.eye(7)])
    np.testing.assert_allclose(G, central, atol=1e-4)
    assert np.abs(G).max() > 1.0  # gravity's torques do change with the arm's pose


def test_the_stored_law_is_updated_every_period_in_a_simulation():
    """The stored law is the linearisation at the arm's state of the last update instant
    (Drake's discrete plant has taken its step of that instant first), held in between."""
    q_desired = Q0 + 0.05
    desired = np.concatenate([q_desired, np.zeros(7)])
    sim, plant, arm, ctrl = simulator(q_desired=q_desired, update_period=0.01)
    root = sim.get_mutable_context()
    ctx, cctx = plant.GetMyContextFromRoot(root), ctrl.GetMyContextFromRoot(root)

    def law():
        return cctx.get_discrete_state_vector().value().copy()

    sim.AdvanceTo(0.0205)
    x_update = plant.GetPositionsAndVelocities(ctx, arm)
    np.testing.assert_allclose(law(), ctrl.linearised_law(x_update, desired), atol=1e-9)
    held = law()
    sim.AdvanceTo(0.0295)
    x_later = plant.GetPositionsAndVelocities(ctx, arm)
    assert np.abs(x_later - x_update).max() > 1e-4  # the arm moves toward its reference
    assert_same_bits(law(), held,
                     why="the law held in the discrete state between updates is a copy")
    sim.AdvanceTo(0.0305)
    x_update = plant.GetPositionsAndVelocities(ctx, arm)
    assert np.abs(law() - held).max() > 1e-6
    np.testing.assert_allclose(law(), ctrl.linearised_law(x_update, desired), atol=1e-9)


def test_the_update_period_is_checked():
    with pytest.raises(HandoverError, match="update_period"):
        _controller(update_period=-0.01)


def test_the_cpp_evaluation_of_the_affine_law_is_the_controllers_actuation():
    """AddImpedanceActuation's C++ systems give the leaf's own ``actuation`` output (the
    stored law, gains blended by ``holding``, effort limits) on random states."""
    ctrl = _controller()
    builder = DiagramBuilder()
    builder.AddSystem(ctrl)
    states, torques = AddImpedanceActuation(builder, ctrl, "impedance")
    builder.ExportInput(ctrl.GetInputPort("state"), "state")
    builder.ConnectInput("state", states.get_input_port(0))
    builder.ExportInput(ctrl.GetInputPort("state_desired"), "state_desired")
    builder.ConnectInput("state_desired", states.get_input_port(1))
    builder.ExportInput(ctrl.GetInputPort("holding"), "holding")
    builder.ExportOutput(torques.get_output_port(), "cpp")
    builder.ExportOutput(ctrl.GetOutputPort("actuation"), "python")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    cctx = ctrl.GetMyMutableContextFromRoot(context)
    rng = np.random.default_rng(11)
    clipped = 0
    for trial in range(40):
        x_bar = np.concatenate([Q0 + 0.2 * rng.normal(size=7), rng.normal(size=7)])
        xd_bar = np.concatenate([Q0 + 0.2 * rng.normal(size=7), rng.normal(size=7)])
        cctx.get_mutable_discrete_state_vector().SetFromVector(
            ctrl.linearised_law(x_bar, xd_bar))
        # Away from the point; every fifth trial far enough to reach the effort limits.
        scale = 3.0 if trial % 5 == 0 else 0.05
        x = x_bar + scale * rng.normal(size=14)
        x_d = xd_bar + scale * rng.normal(size=14)
        diagram.get_input_port(0).FixValue(context, x)
        diagram.get_input_port(1).FixValue(context, x_d)
        diagram.get_input_port(2).FixValue(context, [rng.choice([0.0, 0.3, 1.0])])
        python = diagram.get_output_port(1).Eval(context)
        cpp = diagram.get_output_port(0).Eval(context)
        np.testing.assert_allclose(cpp, python, rtol=1e-12, atol=1e-9)
        clipped += int(np.any(np.abs(python) >= ctrl.effort_limits))
    assert clipped >= 4  # the limits were reached, and clipped alike


def test_the_cpp_evaluation_needs_a_multi_rate_law():
    with pytest.raises(HandoverError, match="multi-rate law"):
        AddImpedanceActuation(DiagramBuilder(), _controller(update_period=0.0), "impedance")
