"""DSVelocitySource: the learned pose DS as a Drake system (Algorithm 1 at run time)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from handover_drake.ds import PoseDS, fit_stable_ds
from handover_drake.errors import HandoverError
from handover_drake.geometry import integrate_pose, target_frame_state
from handover_drake.systems import AddDSVelocitySource, DSVelocitySource, pose_vector

#: Section 3's offset: the receiver's hand frame rotated 180° about its y axis, shifted
#: toward the object's free part.
X_TD = RigidTransform(RotationMatrix.MakeYRotation(np.pi), [0.0, 0.0, 0.05])


@pytest.fixture(scope="module")
def model():
    """A stable 6-D DS learned (SDP) from synthetic pairs of a known linear pose DS whose
    gain differs per axis and couples position and orientation slightly."""
    rng = np.random.default_rng(7)
    X = rng.uniform(-0.6, 0.6, size=(600, 6))
    X[:, 0] = -np.abs(X[:, 0])  # the training half-space x̂ < 0
    X[:, 3:] *= 0.5
    A = -np.diag([2.0, 1.5, 1.0, 3.0, 2.5, 2.0])
    A[0, 4] = 0.3
    Y = X @ A.T + 0.01 * rng.standard_normal(X.shape)
    return fit_stable_ds(X, Y, n_components=2, seed=0)


def random_pose(rng, scale=0.4):
    return RigidTransform(RollPitchYaw(rng.uniform(-1.0, 1.0, 3)), rng.normal(scale=scale, size=3))


def evaluate(system, hand, target, speed_scale=None, retract=None):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("hand_pose").FixValue(ctx, pose_vector(hand))
    system.GetInputPort("target_pose").FixValue(ctx, pose_vector(target))
    if speed_scale is not None:
        system.GetInputPort("speed_scale").FixValue(ctx, [speed_scale])
    if retract is not None:
        system.GetInputPort("retract").FixValue(ctx, [retract])
    return {
        name: system.GetOutputPort(name).Eval(ctx).copy() for name in ("twist", "xi", "target")
    }


@pytest.mark.parametrize("mirroring", [True, False])
def test_twist_equals_the_pose_ds(model, mirroring, rng):
    pose_ds = PoseDS(model, mirroring=mirroring, speed_scale=1.2)
    system = DSVelocitySource(pose_ds, X_TD)
    n_far = 0
    for _ in range(30):
        hand, other = random_pose(rng), random_pose(rng)
        out = evaluate(system, hand, other)
        X_WD = other @ X_TD
        p_d, Q_d = X_WD.translation(), pose_vector(X_WD)[3:]
        p, Q = hand.translation(), pose_vector(hand)[3:]
        v, w = pose_ds.twist(p, Q, p_d, Q_d)
        assert out["twist"] == pytest.approx(np.concatenate([v, w]), abs=1e-12)
        assert out["xi"] == pytest.approx(target_frame_state(p, Q, p_d, Q_d), abs=1e-12)
        assert RigidTransform(out["target"][:3]).translation() == pytest.approx(p_d)
        n_far += bool(out["xi"][0] > 0.0)
    assert 5 < n_far < 25  # both sides of the target's yz-plane were visited


def test_mirroring_changes_the_twist_on_the_far_side(model):
    on = DSVelocitySource(PoseDS(model, mirroring=True))
    off = DSVelocitySource(PoseDS(model, mirroring=False))
    target = RigidTransform()
    near = RigidTransform(RollPitchYaw(0.2, -0.1, 0.3), [-0.3, 0.1, 0.2])  # x̂ < 0
    far = RigidTransform(RollPitchYaw(0.2, -0.1, 0.3), [0.3, 0.1, 0.2])  # x̂ > 0
    same = evaluate(on, near, target)["twist"], evaluate(off, near, target)["twist"]
    assert same[0] == pytest.approx(same[1])
    differ = evaluate(on, far, target)["twist"], evaluate(off, far, target)["twist"]
    assert not np.allclose(*differ)


def test_speed_scale_port_and_retract(model, rng):
    pose_ds = PoseDS(model)
    home = RigidTransform(RollPitchYaw(0.0, 0.5, 0.0), [0.4, 0.0, 0.8])
    system = DSVelocitySource(pose_ds, X_TD, retract_pose=home)
    hand, other = random_pose(rng), random_pose(rng)
    base = evaluate(system, hand, other)["twist"]  # unconnected speed_scale and retract
    assert np.linalg.norm(base) > 1e-3
    assert evaluate(system, hand, other, speed_scale=0.25)["twist"] == pytest.approx(0.25 * base)
    assert evaluate(system, hand, other, speed_scale=0.0)["twist"] == pytest.approx(np.zeros(6))
    back = evaluate(system, hand, other, retract=1.0)
    assert back["target"] == pytest.approx(pose_vector(home))
    p, Q = hand.translation(), pose_vector(hand)[3:]
    v, w = pose_ds.twist(p, Q, home.translation(), pose_vector(home)[3:])
    assert back["twist"] == pytest.approx(np.concatenate([v, w]), abs=1e-12)
    assert evaluate(system, hand, other, retract=0.0)["twist"] == pytest.approx(base)
    plain = DSVelocitySource(pose_ds)
    assert not plain.HasInputPort("retract")


def test_closed_loop_reaches_the_offset_target(model):
    """Integrating the world-frame twist drives the hand onto X_WT · X_TD (frames right)."""
    system = DSVelocitySource(PoseDS(model), X_TD)
    other = RigidTransform(RollPitchYaw(0.3, 0.2, -0.4), [0.5, 0.2, 1.0])
    hand = RigidTransform(RollPitchYaw(-0.2, 2.5, 0.5), [0.0, -0.2, 0.8])
    p, Q = hand.translation(), pose_vector(hand)[3:]
    ctx = system.CreateDefaultContext()
    system.GetInputPort("target_pose").FixValue(ctx, pose_vector(other))
    for _ in range(800):
        system.GetInputPort("hand_pose").FixValue(ctx, np.concatenate([p, Q]))
        p, Q = integrate_pose(p, Q, system.GetOutputPort("twist").Eval(ctx), 0.01)
    X_WD = other @ X_TD
    assert np.linalg.norm(p - X_WD.translation()) < 1e-3
    assert abs(abs(Q @ pose_vector(X_WD)[3:]) - 1.0) < 1e-6


def test_ports_helper_and_errors(model):
    builder = DiagramBuilder()
    hand = builder.AddSystem(ConstantVectorSource(pose_vector(RigidTransform([0.1, 0, 0]))))
    other = builder.AddSystem(ConstantVectorSource(pose_vector(RigidTransform())))
    system = AddDSVelocitySource(
        builder, PoseDS(model), X_TD, hand.get_output_port(), other.get_output_port(),
        name="giver_ds",
    )
    assert system.get_name() == "giver_ds"
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    assert inputs == ["hand_pose", "target_pose", "speed_scale"]
    outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert outputs == ["twist", "xi", "target"]
    assert [system.GetOutputPort(n).size() for n in outputs] == [6, 6, 7]
    builder.Build()
    with pytest.raises(HandoverError, match="PoseDS"):
        DSVelocitySource(model)  # a bare model has no twist_unchecked(p, Q, p_d, Q_d)
    bad = DSVelocitySource(PoseDS(model))
    ctx = bad.CreateDefaultContext()
    bad.GetInputPort("hand_pose").FixValue(ctx, [0, 0, 0, 2.0, 0, 0, 0])
    bad.GetInputPort("target_pose").FixValue(ctx, pose_vector(RigidTransform()))
    with pytest.raises(HandoverError, match="norm"):
        bad.GetOutputPort("twist").Eval(ctx)
