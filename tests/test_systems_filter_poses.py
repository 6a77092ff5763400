"""VelocityFilter (section 7's smooth start), the twist reorder, and pose vectors."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from tolerances import assert_within_ulp

from handover_drake.errors import HandoverError
from handover_drake.geometry import rotation_matrix_to_quaternion
from handover_drake.systems import (
    AddFramePoseSource,
    AddVelocityFilter,
    VelocityFilter,
    checked_pose_vector,
    lag_coefficient,
    pose_from_vector,
    pose_vector,
    spatial_velocity_to_twist,
    twist_to_spatial_velocity,
)

V_D = np.array([0.3, -0.2, 0.1, 0.5, 0.0, -1.0])


def step_response(time_step, tau, duration):
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(V_D))
    filt = AddVelocityFilter(builder, time_step, tau)
    builder.Connect(src.get_output_port(), filt.GetInputPort("twist_desired"))
    log = LogVectorOutput(filt.GetOutputPort("twist_command"), builder, publish_period=time_step)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data().T


def test_step_response_has_the_time_constant():
    dt, tau = 1e-3, 0.05
    t, V = step_response(dt, tau, 0.5)
    assert np.allclose(V[0], 0.0)  # starts from rest although V_d(0) != 0
    # V(t) = V_d (1 - exp(-t / tau)) at the sample instants.
    expected = V_D[None, :] * (1.0 - np.exp(-t / tau))[:, None]
    assert np.allclose(V, expected, atol=1e-12)
    i = np.searchsorted(t, tau)
    assert V[i] == pytest.approx((1.0 - np.exp(-1.0)) * V_D, rel=1e-9)
    assert np.all(np.abs(np.diff(V, axis=0)) <= np.abs(V_D) * dt / tau + 1e-12)  # no jump
    assert V[-1] == pytest.approx(V_D, rel=1e-4)


def test_zero_time_constant_passes_through_with_one_step_delay():
    _, V = step_response(1e-3, 0.0, 0.01)
    assert np.allclose(V[0], 0.0) and np.allclose(V[1:], V_D)


def test_filter_ports_and_errors():
    filt = VelocityFilter(1e-3, 0.1)
    assert filt.get_input_port(0).get_name() == "twist_desired"
    assert filt.get_output_port(0).get_name() == "twist_command"
    assert filt.get_output_port(0).size() == 6
    assert not filt.HasDirectFeedthrough(0, 0)
    ctx = filt.CreateDefaultContext()
    filt.set_initial_twist(ctx, V_D)
    assert np.allclose(filt.get_output_port(0).Eval(ctx), V_D)
    with pytest.raises(HandoverError, match="6-vector"):
        filt.set_initial_twist(ctx, np.zeros(3))
    with pytest.raises(HandoverError, match="time_step"):
        VelocityFilter(0.0, 0.1)
    with pytest.raises(HandoverError, match="time_constant"):
        VelocityFilter(1e-3, -1.0)
    assert lag_coefficient(1e-3, 0.0) == 1.0


def test_twist_spatial_velocity_reorder():
    sv = twist_to_spatial_velocity(V_D)
    assert np.allclose(sv.translational(), V_D[:3])
    assert np.allclose(sv.rotational(), V_D[3:])
    assert np.allclose(sv.get_coeffs(), np.concatenate([V_D[3:], V_D[:3]]))  # Drake: [ω; v]
    assert np.allclose(spatial_velocity_to_twist(sv), V_D)
    back = spatial_velocity_to_twist(SpatialVelocity(w=[1.0, 2.0, 3.0], v=[4.0, 5.0, 6.0]))
    assert np.allclose(back, [4, 5, 6, 1, 2, 3])
    with pytest.raises(HandoverError, match="6-vector"):
        twist_to_spatial_velocity(np.zeros(5))
    with pytest.raises(HandoverError, match="non-finite"):
        twist_to_spatial_velocity([0, 0, np.nan, 0, 0, 0])


def test_pose_vector_round_trip(rng):
    for _ in range(20):
        X = RigidTransform(RollPitchYaw(rng.uniform(-3, 3, 3)), rng.normal(size=3))
        x = pose_vector(X)
        assert x.shape == (7,) and x[3] >= 0.0
        assert np.allclose(x[3:], rotation_matrix_to_quaternion(X.rotation().matrix()))
        assert pose_from_vector(x).IsNearlyEqualTo(X, 1e-12)
        assert pose_from_vector(np.concatenate([x[:3], -x[3:]])).IsNearlyEqualTo(X, 1e-12)


def test_pose_from_vector_rejects_bad_vectors():
    with pytest.raises(HandoverError, match="7 entries"):
        pose_from_vector(np.zeros(6))
    with pytest.raises(HandoverError, match="norm"):
        pose_from_vector([0, 0, 0, 0.5, 0, 0, 0])
    with pytest.raises(HandoverError, match="non-finite"):
        pose_from_vector([0, 0, np.inf, 1, 0, 0, 0])
    x = checked_pose_vector([1, 2, 3, 0.0, 0.0, 1.0005, 0.0])  # renormalised within tolerance
    assert x == pytest.approx([1, 2, 3, 0, 0, 1, 0], abs=1e-15)
    with pytest.raises(HandoverError, match="non-finite"):
        checked_pose_vector([np.nan, 0, 0, 1, 0, 0, 0])
    X = pose_from_vector([0, 0, 0, 1.0005, 0, 0, 0])
    assert X.rotation().IsExactlyIdentity() or X.rotation().IsNearlyIdentity(1e-12)


def test_frame_pose_source_on_a_plant():
    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1))
    body = plant.AddRigidBody("hand", inertia)
    X_BF = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.0, 0.0, 0.13])
    frame = plant.AddFrame(FixedOffsetFrame("grasp", body.body_frame(), X_BF))
    plant.Finalize()
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    source = AddFramePoseSource(builder, plant, frame)
    assert source.get_name() == "grasp_pose"
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    X_WB = RigidTransform(RollPitchYaw(-0.5, 0.4, 2.0), [0.3, -0.2, 1.1])
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(ctx), body, X_WB)
    x = source.GetOutputPort("pose").Eval(source.GetMyContextFromRoot(ctx))
    assert pose_from_vector(x).IsNearlyEqualTo(X_WB @ X_BF, 1e-12)


def test_plant_poses_match_frame_pose_sources_with_one_kinematics_pass_per_state(monkeypatch):
    from handover_drake.systems.poses import AddPlantPoses, PlantPoses, PlantPoseVector

    calls = []
    calc = PlantPoseVector._calc_poses

    def counted(self, context, output):
        calls.append(context.get_time())
        calc(self, context, output)

    monkeypatch.setattr(PlantPoseVector, "_calc_poses", counted)

    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1))
    hand, other = plant.AddRigidBody("hand", inertia), plant.AddRigidBody("other", inertia)
    X_BF = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.0, 0.0, 0.13])
    frame = plant.AddFrame(FixedOffsetFrame("grasp", hand.body_frame(), X_BF))
    plant.Finalize()
    X_FP = RigidTransform(RollPitchYaw(0.0, np.pi, 0.0), [0.01, 0.0, 0.0])
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    frames = {"hand": (frame, X_FP), "other": (other.body_frame(), None)}
    poses = builder.AddSystem(PlantPoses(plant, frames))
    builder.Connect(plant.get_state_output_port(), poses.get_input_port(0))
    sources = {"hand": AddFramePoseSource(builder, plant, frame, "hand_src", X_FP),
               "other": AddFramePoseSource(builder, plant, other.body_frame(), "other_src")}
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc, poses_ctx = plant.GetMyMutableContextFromRoot(ctx), poses.GetMyContextFromRoot(ctx)
    rng = np.random.default_rng(3)
    for trial in range(5):
        for body in (hand, other):
            rpy, p = rng.uniform(-3, 3, 3), rng.uniform(-1, 1, 3)
            plant.SetFreeBodyPose(pc, body, RigidTransform(RollPitchYaw(rpy), p))
        for name, source in sources.items():
            expected = source.get_output_port().Eval(source.GetMyContextFromRoot(ctx))
            # two code paths composing the same transforms: a few ULP of a unit pose
            assert_within_ulp(poses.GetOutputPort(name).Eval(poses_ctx), expected, scale=4.0)
        assert len(calls) == trial + 1  # both ports read, one pass for this state
        ctx.SetTime(ctx.get_time() + 0.01)  # a later instant, the same plant state
        for name in sources:
            poses.GetOutputPort(name).Eval(poses_ctx)
        assert len(calls) == trial + 1  # no new pass: the poses depend on the state only
    with pytest.raises(HandoverError, match="at least one frame"):
        AddPlantPoses(DiagramBuilder(), plant, {})


def test_compose_pose_is_the_rigid_transform_product():
    from pydrake.math import RigidTransform, RollPitchYaw

    from handover_drake.systems.poses import compose_pose, pose_vector

    rng = np.random.default_rng(5)
    for _ in range(200):
        X_WT = RigidTransform(RollPitchYaw(*rng.uniform(-3, 3, 3)), rng.normal(size=3))
        X_TD = RigidTransform(RollPitchYaw(*rng.uniform(-3, 3, 3)), rng.normal(size=3))
        offset = pose_vector(X_TD)
        got = compose_pose(pose_vector(X_WT), offset[:3], offset[3:])
        want = pose_vector(X_WT @ X_TD)
        assert got[3] >= 0.0
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
