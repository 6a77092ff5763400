"""HandPerception, the camera: frame rate, exact latency, noise σ, dropouts, seeds."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput
from tolerances import assert_same_bits

from handover_drake.errors import ScenarioError
from handover_drake.geometry import (
    axis_angle_to_quaternion,
    quaternion_inverse,
    quaternion_product,
    quaternion_to_axis_angle,
)
from handover_drake.scenario.faults import PerceptionFaultConfig
from handover_drake.systems.perception import (
    AddHandPerception,
    HandPerception,
    HandPerceptionModel,
)

DT = 0.001  # tick of the camera in these tests, s


def true_pose(t: float) -> np.ndarray:
    """A moving hand: a straight line and a rotation about a tilted axis."""
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    return np.concatenate([[0.1 * t, -0.2 * t, 0.3 + 0.05 * t], axis_angle_to_quaternion(axis * t)])


def run_model(model: HandPerceptionModel, duration: float):
    """Tick the pure model; return times, perceived poses, capture times, tracking."""
    n = round(duration / model.time_step) + 1
    x = model.initial_state(true_pose(0.0), 0.0)
    out = []
    for i in range(n):
        t = i * model.time_step
        x = model.step(x, t, true_pose(t))
        out.append(model.outputs(x))
    t = np.arange(n) * model.time_step
    pose = np.array([o[0] for o in out])
    return t, pose, np.array([o[1] for o in out]), np.array([o[2] for o in out])


def test_the_delivered_pose_is_the_capture_taken_exactly_latency_ago_at_the_frame_rate():
    model = HandPerceptionModel(DT, period=1 / 30, latency=0.05)
    assert model.capture_ticks == 33 and model.latency_ticks == 50
    # settings between ticks round to the nearest whole tick, and say what they became
    odd = HandPerceptionModel(DT, period=0.0334, latency=0.0449)
    assert (odd.capture_ticks, odd.latency_ticks) == (33, 45)
    assert odd.latency == pytest.approx(0.045) and odd.period == pytest.approx(0.033)
    t, pose, t_cap, tracking = run_model(model, 1.0)
    assert np.all(tracking == 1.0)
    late = t >= model.latency
    # The newest capture taken at or before t - latency, captures every 33 ticks.
    expected_capture = np.floor((t - model.latency) / model.period + 1e-9) * model.period
    np.testing.assert_allclose(t_cap[late], expected_capture[late], atol=1e-12)
    for i in np.flatnonzero(late)[::37]:
        np.testing.assert_allclose(pose[i], true_pose(t_cap[i]), atol=1e-12)
    # The output holds between deliveries: it changes only at capture time + latency.
    changes = np.flatnonzero(np.any(np.diff(pose, axis=0) != 0.0, axis=1)) + 1
    ticks = np.round((t[changes] - model.latency) / DT).astype(int)
    assert np.all(ticks % model.capture_ticks == 0)
    assert len(changes) == pytest.approx((1.0 - model.latency) / model.period, abs=1)
    # Before the first delivery the hand is seen where it started.
    np.testing.assert_allclose(pose[~late], np.tile(true_pose(0.0), (np.sum(~late), 1)))


def test_noise_has_the_configured_sigma_on_position_and_orientation():
    model = HandPerceptionModel(DT, period=DT, position_sigma=0.004, orientation_sigma=0.02,
                                seed=3)
    _t, pose, t_cap, _ = run_model(model, 4.0)
    truth = np.array([true_pose(tc) for tc in t_cap])
    dp = pose[:, :3] - truth[:, :3]
    np.testing.assert_allclose(dp.std(axis=0), 0.004, rtol=0.06)
    np.testing.assert_allclose(dp.mean(axis=0), 0.0, atol=0.0004)
    rot = np.array([quaternion_to_axis_angle(quaternion_product(q, quaternion_inverse(q0)))
                    for q, q0 in zip(pose[:, 3:], truth[:, 3:], strict=True)])
    np.testing.assert_allclose(rot.std(axis=0), 0.02, rtol=0.06)
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, atol=1e-12)
    # captures are independent: lag-1 correlation ≈ 0
    assert abs(np.corrcoef(dp[1:, 0], dp[:-1, 0])[0, 1]) < 0.06
    assert abs(np.corrcoef(rot[1:, 1], rot[:-1, 1])[0, 1]) < 0.06


def test_a_dropout_holds_the_last_seen_pose_then_jumps_to_the_current_one():
    model = HandPerceptionModel(DT, period=0.01, latency=0.02, dropout_start=0.3,
                                dropout_duration=0.2)
    t, pose, _t_cap, tracking = run_model(model, 1.0)
    lost = tracking == 0.0
    # Lost exactly for the deliveries of the captures inside the window.
    expected = (t >= 0.3 + 0.02 - 1e-9) & (t < 0.5 + 0.02 - 1e-9)
    assert_same_bits(lost, expected, why="boolean masks")
    held = pose[lost]
    np.testing.assert_allclose(held, np.tile(true_pose(0.29), (len(held), 1)), atol=1e-12)
    i = np.flatnonzero(lost)[-1] + 1  # the first delivery after the dropout
    np.testing.assert_allclose(pose[i], true_pose(0.5), atol=1e-12)
    assert np.linalg.norm(pose[i, :3] - pose[i - 1, :3]) > 0.04  # the jump


def test_random_dropouts_lose_the_configured_fraction_and_depend_only_on_seed_and_stream():
    def lost_fraction(seed, stream):
        m = HandPerceptionModel(DT, period=DT, dropout_probability=0.2, seed=seed, stream=stream)
        return np.array([m.lost(k, k * DT) for k in range(20000)])

    a, b, c = lost_fraction(1, 0), lost_fraction(1, 0), lost_fraction(1, 1)
    assert a.mean() == pytest.approx(0.2, abs=0.01)
    assert_same_bits(a, b, why="boolean masks")
    assert np.mean(a != c) > 0.2  # another camera loses other frames
    n1 = HandPerceptionModel(DT, position_sigma=0.01, seed=1).measurement(true_pose(0.0), 5)
    n2 = HandPerceptionModel(DT, position_sigma=0.01, seed=1, stream=1).measurement(
        true_pose(0.0), 5)
    assert not np.allclose(n1, n2)


@pytest.mark.parametrize(
    "kwargs",
    [dict(latency=-0.1), dict(position_sigma=float("nan")), dict(dropout_probability=1.0),
     dict(period=-1.0), dict(dropout_start=float("inf")), dict(seed=-1)],
)
def test_impossible_settings_are_rejected(kwargs):
    with pytest.raises(ScenarioError, match="perception"):
        HandPerceptionModel(DT, **kwargs)


class TimePose(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort(
            "pose", 7, lambda c, o: o.SetFromVector(true_pose(c.get_time()))
        )


def simulate_camera(**settings):
    builder = DiagramBuilder()
    source = builder.AddSystem(TimePose())
    config = PerceptionFaultConfig(**settings)
    camera = AddHandPerception(builder, source.get_output_port(), DT, "camera", config, seed=4)
    logs = [LogVectorOutput(camera.GetOutputPort(p), builder, 0.01) for p in ("pose", "tracking",
                                                                              "age")]
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.6)
    ctx = sim.get_context()
    return [lg.FindLog(ctx).data().T for lg in logs], logs[0].FindLog(ctx).sample_times()


def test_the_drake_system_delivers_what_the_model_says_and_repeats_bit_for_bit():
    settings = dict(period=0.02, delay=0.03, position_sigma=0.01, dropout_start=0.2,
                    dropout_duration=0.1)
    (pose, tracking, age), t = simulate_camera(**settings)
    (pose2, _, _), _ = simulate_camera(**settings)
    np.testing.assert_allclose(pose, pose2, rtol=0, atol=1e-12)
    model = HandPerceptionModel(DT, period=0.02, latency=0.03, position_sigma=0.01,
                                dropout_start=0.2, dropout_duration=0.1, seed=4)
    _tm, pm, _, trm = run_model(model, 0.6)
    # A logger at t sees the state before the update at t (Drake publishes at the end of
    # a step, discrete updates at t begin the next one): the model's output of tick t - DT.
    idx = np.maximum(np.round(t / DT).astype(int) - 1, 0)
    np.testing.assert_allclose(pose, pm[idx], atol=1e-12)
    assert_same_bits(tracking[:, 0], trm[idx], why="tracking flags are 0 or 1")
    seen = (t > 0.05) & (tracking[:, 0] == 1.0)
    assert np.all(age[seen, 0] >= 0.03 - 1e-9) and np.all(age[seen, 0] < 0.05 + 1e-9)
    assert isinstance(HandPerception(DT), HandPerception)


def test_latency_slowdown_follows_the_age_of_the_camera_pose():
    """The giver's speed scale from its camera's ``age``: 1 without latency (one tick of age
    is the sampling), 1 / (1 + h / T) with latency h, smaller while blind."""
    from pydrake.systems.primitives import ConstantVectorSource

    from handover_drake.systems.perception import LatencySlowdown

    tick, T = 0.01, 0.05
    slow = LatencySlowdown(tick, T)
    assert slow.scale(tick) == 1.0 and slow.scale(0.0) == 1.0
    assert slow.scale(0.15 + tick) == pytest.approx(0.25)
    assert slow.scale(1.0 + tick) == pytest.approx(1.0 / 21.0)
    with pytest.raises(ScenarioError, match="time_scale"):
        LatencySlowdown(tick, 0.0)
    # in a diagram behind a late camera: the camera's own age drives it (evaluated just
    # after a delivery, the age is the latency itself)
    for latency, expected in ((0.0, 1.0), (0.2, 1.0 / (1.0 + 0.19 / T))):
        builder = DiagramBuilder()
        source = builder.AddSystem(ConstantVectorSource(true_pose(0.3)))
        camera = AddHandPerception(builder, source.get_output_port(), tick, "camera",
                                   PerceptionFaultConfig(delay=latency))
        s = builder.AddSystem(LatencySlowdown(tick, T))
        builder.Connect(camera.GetOutputPort("age"), s.get_input_port())
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(0.5 + 1e-9)
        context = s.GetMyContextFromRoot(simulator.get_context())
        assert s.get_output_port().Eval(context)[0] == pytest.approx(expected)


def test_the_giver_slows_down_behind_its_own_late_camera():
    """Built from a scenario: the giver's camera age reaches its DS speed scale, the
    receiver's camera has the same latency."""
    from handover_drake.scenario.builder import build_handover
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.faults import FaultConfig

    scenario = load_scenario("moving")
    scenario.faults = FaultConfig(perception=PerceptionFaultConfig(delay=0.15))
    hd = build_handover(scenario)
    giver = hd.giver.diagram
    receiver = hd.receiver.diagram
    assert giver.GetSubsystemByName("giver_camera").model.latency == pytest.approx(0.15)
    assert receiver.GetSubsystemByName("receiver_camera").model.latency == pytest.approx(0.15)
    simulator = Simulator(hd.diagram)
    simulator.AdvanceTo(0.3)
    root = simulator.get_context()
    ds = giver.GetSubsystemByName("giver_ds")
    scale = ds.GetInputPort("speed_scale").Eval(ds.GetMyContextFromRoot(root))[0]
    assert scale == pytest.approx(0.25, abs=1e-9)
