"""Fault-injection systems with a Drake context: determinism, noise σ, drift (the camera's
delay, noise and dropouts: tests/test_systems_perception.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, PassThrough
from tolerances import assert_same_bits

from handover_drake.errors import ScenarioError
from handover_drake.scenario.faults import (
    FaultConfig,
    LoadSensorFaultConfig,
    PerceptionFaultConfig,
    check_fault_config,
)
from handover_drake.systems.faults import (
    AddLoadSensorFaults,
    LoadSensorFaults,
    ReceiverEarlyPull,
    ReceiverGripFaults,
    ReceiverStartDelay,
)

T = 0.01  # sample period of the fault systems in these tests, s


def run_load(n, value=2.94, seed=0, **kwargs):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([value]))
    faults = builder.AddSystem(LoadSensorFaults(period=T, seed=seed, **kwargs))
    builder.Connect(source.get_output_port(), faults.get_input_port())
    simulator = Simulator(builder.Build())
    context = faults.GetMyContextFromRoot(simulator.get_mutable_context())
    load, bias = [], []
    for k in range(n):
        simulator.AdvanceTo(k * T + T / 2)
        load.append(faults.GetOutputPort("load").Eval(context)[0])
        bias.append(faults.GetOutputPort("bias").Eval(context)[0])
    return np.array(load), np.array(bias)


def test_load_noise_sigma_matches_configuration():
    n, sigma = 4000, 0.25
    load, bias = run_load(n, noise_sigma=sigma, seed=5)
    assert_same_bits(bias, 0.0, why="no bias is configured: it stays 0")
    noise = load - 2.94
    assert noise.std() == pytest.approx(sigma, rel=0.05)
    assert abs(noise.mean()) < 4 * sigma / np.sqrt(n)
    assert abs(np.corrcoef(noise[1:], noise[:-1])[0, 1]) < 0.05


def test_load_bias_drifts_linearly_and_random_walk_has_configured_intensity():
    load, bias = run_load(200, bias=0.1, bias_drift=0.5)
    k = np.arange(200)
    np.testing.assert_allclose(bias, 0.1 + 0.5 * k * T, atol=1e-12)
    np.testing.assert_allclose(load, 2.94 + bias, atol=1e-12)
    walk_sigma = 0.2  # N/√s
    _, walk = run_load(4000, bias_random_walk=walk_sigma, seed=9)
    increments = np.diff(walk)
    assert increments.std() == pytest.approx(walk_sigma * np.sqrt(T), rel=0.05)


def test_load_faults_are_deterministic_given_the_seed():
    kwargs = dict(noise_sigma=0.3, bias_random_walk=0.1)
    a, _ = run_load(50, seed=1, **kwargs)
    b, _ = run_load(50, seed=1, **kwargs)
    c, _ = run_load(50, seed=2, **kwargs)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert np.max(np.abs(a - c)) > 0.05


def test_add_load_sensor_faults_rewires_an_existing_connection():
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([1.0]))
    consumer = builder.AddSystem(PassThrough(1))
    builder.Connect(source.get_output_port(), consumer.get_input_port())
    AddLoadSensorFaults(
        builder, source.get_output_port(), consumer.get_input_port(),
        config=LoadSensorFaultConfig(bias=0.5), period=T,
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    out = consumer.get_output_port().Eval(consumer.GetMyContextFromRoot(context))
    assert out[0] == pytest.approx(1.5)
    assert diagram.GetSubsystemByName("load_sensor_faults") is not None


@pytest.mark.parametrize(
    "kwargs",
    [dict(noise_sigma=-0.1), dict(bias_random_walk=float("nan")), dict(period=0.0)],
)
def test_load_faults_reject_bad_settings(kwargs):
    kwargs.setdefault("period", T)
    with pytest.raises(ScenarioError, match="must be a finite"):
        LoadSensorFaults(**kwargs)


def test_fault_config_loads_from_yaml_and_is_checked():
    config = yaml_load_typed(
        schema=FaultConfig,
        data="""
seed: 7
load_sensor: {noise_sigma: 0.2, bias_drift: 0.05}
perception: {delay: 0.1, dropout_start: 1.0, dropout_duration: 0.5}
receiver: {never_pulls: true, pull_speed_scale: 4.0}
""",
    )
    assert config.seed == 7
    assert config.load_sensor.noise_sigma == 0.2 and config.load_sensor.bias == 0.0
    assert config.perception.dropout_duration == 0.5
    assert config.receiver.never_pulls and config.receiver.pull_speed_scale == 4.0
    assert config.is_active() and not FaultConfig().is_active()
    assert check_fault_config(config) is config
    with pytest.raises(RuntimeError, match="unknown"):
        yaml_load_typed(schema=FaultConfig, data="load_sensor: {noise: 0.2}")
    bad = FaultConfig(perception=PerceptionFaultConfig(position_sigma=-0.01))
    with pytest.raises(ScenarioError, match="position_sigma"):
        check_fault_config(bad)


def test_receiver_start_delay_gates_the_speed_scale():
    system = ReceiverStartDelay(0.8)
    context = system.CreateDefaultContext()
    port = system.GetOutputPort("speed_scale")
    for t, expected in [(0.0, 0.0), (0.79, 0.0), (0.8, 1.0), (3.0, 1.0)]:
        context.SetTime(t)
        assert port.Eval(context)[0] == expected


def _grip_faults_output(system, t, grip, t_grasp):
    context = system.CreateDefaultContext()
    context.SetTime(t)
    system.GetInputPort("grip").FixValue(context, [grip])
    system.GetInputPort("event_times").FixValue(
        context, [t_grasp - 0.2, t_grasp, np.nan, np.nan, np.nan]
    )
    return system.GetOutputPort("grip").Eval(context)[0]


def test_receiver_lets_go_mid_transfer_and_grasps_again():
    system = ReceiverGripFaults(lets_go_after=0.05, regrasp_after=0.5)
    assert _grip_faults_output(system, 2.0, 1.0, np.nan) == 1.0  # no grasp yet
    assert _grip_faults_output(system, 1.04, 1.0, 1.0) == 1.0  # just grasped
    assert _grip_faults_output(system, 1.05, 1.0, 1.0) == 0.0  # lets go
    assert _grip_faults_output(system, 1.54, 1.0, 1.0) == 0.0
    assert _grip_faults_output(system, 1.55, 1.0, 1.0) == 1.0  # closes again
    assert _grip_faults_output(system, 1.6, 0.0, 1.0) == 0.0  # an open command passes
    never = ReceiverGripFaults(lets_go_after=0.05, regrasp_after=-1.0)
    assert _grip_faults_output(never, 30.0, 1.0, 1.0) == 0.0


def test_receiver_that_lets_go_holds_its_hand_still_until_it_grasps_again():
    system = ReceiverGripFaults(lets_go_after=0.05, regrasp_after=0.5)
    V = np.array([0.0, 0.0, 0.04, 0.0, 0.0, 0.1])
    for t, expected in [(1.04, V), (1.05, 0.0 * V), (1.54, 0.0 * V), (1.55, V)]:
        context = system.CreateDefaultContext()
        context.SetTime(t)
        system.GetInputPort("grip").FixValue(context, [1.0])
        system.GetInputPort("event_times").FixValue(context, [0.8, 1.0, 1.1, np.nan, np.nan])
        system.GetInputPort("twist").FixValue(context, V)
        assert_same_bits(system.GetOutputPort("twist").Eval(context), expected,
                         why="the twist passes through unchanged or is zeroed")


def test_receiver_early_pull_adds_a_pull_only_while_closing():
    system = ReceiverEarlyPull(pull_speed=0.2, pull_direction=[0.0, 0.0, 2.0])
    context = system.CreateDefaultContext()
    V = np.array([0.01, 0.02, 0.03, 0.1, 0.2, 0.3])
    system.GetInputPort("twist").FixValue(context, V)
    for phase, expected_vz in [(0, 0.03), (1, 0.23), (2, 0.03), (3, 0.03)]:
        system.GetInputPort("phase").FixValue(context, [float(phase)])
        out = system.GetOutputPort("twist").Eval(context)
        np.testing.assert_allclose(out, [0.01, 0.02, expected_vz, 0.1, 0.2, 0.3])
    with pytest.raises(ScenarioError, match="pull_direction"):
        ReceiverEarlyPull(pull_speed=0.2, pull_direction=[0.0, 0.0, 0.0])


# ---------------------------------------------------------------------------
# The fault systems in the handover diagram, and handovers under each fault
# (the real contact simulation)
# ---------------------------------------------------------------------------


def fault_run(kind: str, value: float, *, duration: float | None = None,
              timeout: float | None = None, seed: int = 1):
    """One simulated moving-target episode under one fault, on the sweep's path (its
    inputs and its row), with the result and its logs. ``duration`` cuts the episode
    short; ``timeout`` shortens the giver's wait for a transfer."""
    from handover_drake.apps.sweep import (
        NO_RANDOMIZATION,
        apply_inputs,
        episode_inputs,
        episode_row,
    )
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.simulate import simulate

    scenario = load_scenario("moving")
    if duration is not None:
        scenario.duration = duration
    if timeout is not None:
        scenario.release.timeout = timeout
    inputs = {**episode_inputs(NO_RANDOMIZATION, 0, 0), "fault": kind, "fault_value": value,
              "fault_seed": seed}
    result = simulate(apply_inputs(scenario, inputs))
    return episode_row(result), result


def assert_giver_never_lets_go_early(row: dict) -> None:
    """Section 5's guarantee: the giver opens only after the joint grasp and the transfer."""
    assert row["outcome"] not in ("dropped", "released_early", "error"), row
    if row["released"]:
        assert row["release_time"] > row["joint_grasp_time"], row
        # the wrist force of the plant (before any sensor fault): the receiver carried the
        # whole weight and pulled when the giver let go
        assert row["giver_load_at_release"] < 0.0, row


def _path_gap(a, b, key, t_end):
    """Largest distance (m) between two runs' logged hand positions up to ``t_end``."""
    n = min(len(a.logs["t"]), len(b.logs["t"]), int(np.searchsorted(a.logs["t"], t_end)))
    return float(np.max(np.linalg.norm(a.logs[key][:n, :3] - b.logs[key][:n, :3], axis=1)))


def _jitter(run, t_end):
    """Mean size of the second difference of the giver's commanded twist before ``t_end``."""
    c = run.logs["giver_twist_command"][run.logs["t"] < t_end]
    return float(np.mean(np.linalg.norm(np.diff(c, 2, axis=0), axis=1)))


#: A hand holds the object when the object's centre is this close to its grasp frame (m).
HELD_DISTANCE = 0.09


def _receiver_holds(run) -> float:
    """When both receiver fingers first pressed on the object with the grasp threshold of
    the moving preset (the contact results), s; inf if never."""
    from handover_drake.scenario.builder import CONTACT_GROUPS
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.outcome import first_grasp_time

    c = run.logs["contact_forces"]
    threshold = load_scenario("moving").receiver.grip_force_threshold
    t_hold = first_grasp_time(run.logs["t"], {g: c[:, i] for i, g in enumerate(CONTACT_GROUPS)},
                              threshold)
    return t_hold if math.isfinite(t_hold) else math.inf


def _giver_opens(run) -> float:
    """When the giver's fingers (plant) first opened 5 mm beyond their grip, s; inf if never."""
    width = run.logs["giver_fingers"].sum(axis=1)
    opened = np.flatnonzero(width > width[5] + 0.005)
    return float(run.logs["t"][opened[0]]) if opened.size else math.inf


def _unloaded(run, t_from) -> float:
    """When the giver's wrist (plant) first carried less than 10 % of the weight after
    ``t_from``, s (the weight: its median load over the 0.2 s before); inf if never."""
    t, load = run.logs["t"], run.logs["giver_load"]
    weight = float(np.median(load[(t > t_from - 0.2) & (t <= t_from)]))
    low = np.flatnonzero((t > t_from) & (load <= 0.1 * weight))
    return float(t[low[0]]) if low.size else math.inf


def _peak_speed(run, key, t_end) -> float:
    """The hand's largest speed (plant pose, m/s) before ``t_end``."""
    t = run.logs["t"]
    v = np.linalg.norm(np.gradient(run.logs[key][:, :3], t, axis=0), axis=1)
    return float(v[t < t_end].max())


def check_fault_episode(kind, row, result, base_row, base):
    """The outcome and what the fault did, read from the simulated state (plant poses,
    wrist forces, finger references) and compared with the fault-free run ``base``."""
    assert row["outcome"] == FAULTS[kind][2], row
    assert_giver_never_lets_go_early(row)
    logs, t = result.logs, result.logs["t"]
    if kind == "none":
        assert row["success"] and row["release_time"] - row["joint_grasp_time"] > 0.1
    elif kind == "load_noise":  # the noisy load changed when the release came
        assert (row["release_time"], row["giver_load_at_release"]) != (
            base_row["release_time"], base_row["giver_load_at_release"])
        assert _path_gap(result, base, "giver_pose", row["joint_grasp_time"]) < 1e-9
    elif kind == "load_bias_drift":  # a rising bias: the sensed load reaches -0.5 N later
        assert row["release_time"] >= base_row["release_time"] + 0.01
        assert row["giver_load_at_release"] < base_row["giver_load_at_release"]
    elif kind == "perception_delay":  # a late view: the giver approaches slowly, meets later
        assert row["joint_grasp_time"] >= base_row["joint_grasp_time"] + 0.01
        assert _path_gap(result, base, "giver_pose", row["joint_grasp_time"]) > 0.005
        hold, base_hold = _receiver_holds(result), _receiver_holds(base)
        assert _peak_speed(result, "giver_pose", hold) < 0.5 * _peak_speed(base, "giver_pose",
                                                                           base_hold)
        # ... so no hand overshoots into the other: the receiver's palm never hits the
        # object and the giver's wrist feels no impact before the receiver holds it (chasing
        # the late pose at full speed: palm 50 N, wrist 20-40 N)
        before = t < hold
        assert logs["contact_forces"][before, 5].max() < 1.0
        assert np.abs(logs["giver_load"][before]).max() < 2.0 * np.abs(
            base.logs["giver_load"][base.logs["t"] < base_hold]).max()
    elif kind == "perception_noise":  # a jittering target makes the giver's command jitter
        # (far beyond what the fault system's sampling alone does: 10x here, 1x without noise)
        t_end = min(row["joint_grasp_time"], base_row["joint_grasp_time"]) - 0.05
        assert _jitter(result, t_end) > 3.0 * _jitter(base, t_end)
    elif kind == "perception_dropout":  # blind from 1 s to 2 s, while the receiver grasps
        # The hands meet before the camera goes blind; the receiver's fingers hold the object
        # during the dropout, but the giver cannot confirm the joint grasp without seeing the
        # hand: its fingers stay closed until tracking returns.
        assert _receiver_holds(result) < 2.0
        assert _giver_opens(result) >= 2.0 > _giver_opens(base)
        assert row["joint_grasp_time"] >= 2.0
    elif kind == "receiver_never_pulls":  # the giver keeps the object, fingers closed
        assert row["timed_out"] and not row["released"] and row["joint_grasp_time"] > 0
        d = np.linalg.norm(logs["object_pose"][:, :3] - logs["giver_pose"][:, :3], axis=1)
        assert d.max() < HELD_DISTANCE
        assert logs["giver_fingers"][-1] == pytest.approx([0.044, 0.044], abs=0.004)
    elif kind == "receiver_pulls_before_closed":  # the load leaves sooner ...
        # (the receiver's fingers close in 0.13 s, so pulling before they have closed gains
        # little: unloaded at 1.39 s against 1.42 s without the fault)
        assert (_unloaded(result, row["joint_grasp_time"])
                < _unloaded(base, base_row["joint_grasp_time"]) - 0.015)
        # ... lifted by the closing fingers; the giver opens only once both press on it
        assert _giver_opens(result) > _receiver_holds(result)
    elif kind == "receiver_lets_go":  # opens 50 ms after its grasp, closes 0.5 s later
        grasp = result.events["receiver_grasp"]
        width = logs["receiver_fingers"].sum(axis=1)  # the plant's finger opening, m
        at_grasp = width[np.searchsorted(t, grasp)]
        apart = width[(t > grasp + 0.05) & (t < grasp + 0.55)]
        assert apart.max() > at_grasp + 0.01  # the fingers really opened
        assert row["release_time"] > grasp + 0.05 + 0.5  # the giver waited for the regrasp
        # The open hand does not go on pulling (it rises 4.7 mm as its spring relaxes;
        # pulling on while open: 13 mm) and so closes on the object again; then it pulls
        # again (the object rises).
        z = logs["receiver_pose"][:, 2]
        open_ = (t > grasp + 0.05) & (t < grasp + 0.55)
        assert z[open_].max() - z[np.searchsorted(t, grasp + 0.05)] < 0.008
        oz = logs["object_pose"][:, 2]
        assert oz[-1] - oz[np.searchsorted(t, grasp + 0.55)] > 0.01
    elif kind == "receiver_jerks_away":  # pulled six times as fast: a hard yank
        # (the giver's wrist is pulled up to 2.6 times as far below zero by the time it has
        # released, -1.32 N against -0.51 N: the release waits for a settled grasp)
        assert row["giver_load_at_release"] < 2.0 * base_row["giver_load_at_release"]
        assert _giver_opens(result) < _giver_opens(base)  # ... and the load passed sooner
    elif kind == "receiver_late":  # the receiver's hand stays put for 1.5 s
        still = t < 1.45
        moved = np.linalg.norm(logs["receiver_pose"][still, :3] - logs["receiver_pose"][0, :3],
                               axis=1)
        assert moved.max() < 0.002
        assert _path_gap(result, base, "receiver_pose", 1.45) > 0.05  # it had moved by then
        assert row["joint_grasp_time"] >= base_row["joint_grasp_time"] + 0.3
    else:  # a new fault kind needs its own check here
        raise AssertionError(f"no check for fault kind {kind!r}")


#: Per fault kind: the magnitude (the sweep's largest, or beyond it where a smaller one
#: changes nothing observable), the simulated seconds a short episode needs to decide
#: its outcome, and that outcome. The giver's time-out is 1 s in the short episodes (3 s in
#: the presets); the receiver that lets go and grasps again 0.55 s later takes the load
#: just after it, and the timed-out giver still follows its lead (a late transfer).
FAULTS = {
    "none": (0.0, 2.5, "handed_over"),
    "load_noise": (0.3, 2.5, "handed_over"),
    "load_bias_drift": (1.0, 2.5, "handed_over"),  # N/s: +2 N, 2/3 of the weight, by 2 s
    "perception_delay": (0.2, 3.0, "handed_over"),
    "perception_noise": (0.01, 2.7, "handed_over"),
    "perception_dropout": (1.0, 2.9, "handed_over"),
    "receiver_never_pulls": (0.0, 3.1, "kept"),
    "receiver_pulls_before_closed": (0.0, 2.5, "handed_over"),
    "receiver_lets_go": (0.05, 3.0, "handed_over"),
    "receiver_jerks_away": (6.0, 2.5, "handed_over"),
    "receiver_late": (1.5, 3.2, "handed_over"),
}
SHORT_TIMEOUT = 1.0


def test_every_fault_kind_of_the_sweep_has_a_case():
    from handover_drake.apps.sweep import FAULT_KINDS

    assert tuple(FAULTS) == FAULT_KINDS


@pytest.fixture(scope="module")
def short_baseline():
    value, duration, _ = FAULTS["none"]
    return fault_run("none", value, duration=duration, timeout=SHORT_TIMEOUT)


@pytest.fixture(scope="module")
def full_baseline():
    return fault_run("none", 0.0)


@pytest.mark.parametrize("kind", list(FAULTS))
def test_each_fault_kind_in_a_short_episode(kind, short_baseline):
    """Every fault kind, simulated up to the moment its outcome is decided."""
    value, duration, _ = FAULTS[kind]
    if kind == "none":  # the baseline itself
        row, result = short_baseline
    else:
        row, result = fault_run(kind, value, duration=duration, timeout=SHORT_TIMEOUT)
    check_fault_episode(kind, row, result, *short_baseline)


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(FAULTS))
def test_every_fault_the_giver_never_drops_the_object(kind, full_baseline):
    """The same checks on the whole episode (to the end of the retreat or the time-out),
    and where the object rests at the end."""
    value, _, outcome = FAULTS[kind]
    row, result = full_baseline if kind == "none" else fault_run(kind, value)
    check_fault_episode(kind, row, result, *full_baseline)
    if outcome == "handed_over":
        assert result.outcome["object_in_receiver_grip"] and math.isfinite(
            result.events["retract"])
    else:
        assert result.outcome["object_in_giver_grip"] and math.isfinite(
            result.events["timeout"])


def test_noisy_drifting_wrist_sensor_still_hands_over_after_the_transfer(short_baseline):
    """Noise and a drifting bias on the giver's wrist load together (σ 0.3 N, +1 N/s)."""
    from handover_drake.apps.sweep import episode_row
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.simulate import simulate

    scenario = load_scenario("moving")
    scenario.duration, scenario.release.timeout = FAULTS["none"][1], SHORT_TIMEOUT
    scenario.faults = FaultConfig(
        seed=1, load_sensor=LoadSensorFaultConfig(noise_sigma=0.3, bias_drift=1.0))
    row = episode_row(simulate(scenario))
    base_row = short_baseline[0]
    assert row["outcome"] == "handed_over", row
    assert_giver_never_lets_go_early(row)
    # the drift is there: the release waited for the biased reading to fall further
    assert row["release_time"] >= base_row["release_time"] + 0.01
    assert row["giver_load_at_release"] < base_row["giver_load_at_release"]


def test_fault_systems_are_wired_between_the_signals_and_their_consumers():
    from pydrake.systems.analysis import Simulator

    from handover_drake.scenario.builder import all_systems, build_handover
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.faults import FaultConfig, ReceiverFaultConfig

    scenario = load_scenario("moving")
    scenario.faults = FaultConfig(
        seed=4,
        load_sensor=LoadSensorFaultConfig(noise_sigma=0.5, bias=1.0),
        perception=PerceptionFaultConfig(position_sigma=0.02),
        receiver=ReceiverFaultConfig(lets_go_after=0.05, pulls_before_closed=True,
                                     start_delay=0.5),
    )
    hd = build_handover(scenario)
    names = {s.get_name() for s in all_systems(hd.diagram)}
    assert {"load_sensor_faults", "giver_camera", "receiver_camera", "receiver_grip_faults",
            "receiver_early_pull", "receiver_start_delay"} <= names
    simulator = Simulator(hd.diagram)
    root = simulator.get_mutable_context()
    simulator.AdvanceTo(0.05)
    giver = hd.giver.diagram
    sys_ = {n: giver.GetSubsystemByName(n) for n in (
        "giver_wrist_load", "load_sensor_faults", "release_logic", "giver_camera",
        "giver_joint_grasp")}
    sys_["station"] = hd.station.diagram
    ctx = {n: s.GetMyContextFromRoot(root) for n, s in sys_.items()}
    true_load = sys_["giver_wrist_load"].GetOutputPort("load").Eval(ctx["giver_wrist_load"])[0]
    seen_load = sys_["release_logic"].GetInputPort("load").Eval(ctx["release_logic"])[0]
    added = sys_["load_sensor_faults"].GetOutputPort("fault").Eval(ctx["load_sensor_faults"])[0]
    assert seen_load == pytest.approx(true_load + added) and abs(added) > 1e-3
    true_pose = sys_["station"].GetOutputPort("receiver.hand_pose").Eval(ctx["station"])
    seen_pose = sys_["giver_joint_grasp"].GetInputPort("other_hand_pose").Eval(
        ctx["giver_joint_grasp"])
    assert 1e-4 < np.linalg.norm(seen_pose[:3] - true_pose[:3]) < 0.1
    # Perception faults reach the receiver too: its camera sees the object noisily.
    receiver = hd.receiver.diagram
    cam = receiver.GetSubsystemByName("receiver_camera")
    station = hd.station.diagram
    seen = cam.GetOutputPort("pose").Eval(cam.GetMyContextFromRoot(root))
    true = station.GetOutputPort("object_pose").Eval(ctx["station"])
    assert 1e-4 < np.linalg.norm(seen[:3] - true[:3]) < 0.1


def test_faults_in_scenario_yaml_are_checked():
    from handover_drake.scenario.builder import build_handover
    from handover_drake.scenario.config import scenario_from_yaml

    s = scenario_from_yaml("faults: {seed: 2, receiver: {never_pulls: true}}")
    assert s.faults.receiver.never_pulls and s.faults.seed == 2
    with pytest.raises(ScenarioError, match="unknown key 'faults"):
        scenario_from_yaml("faults: {receiver: {never_pull: true}}")
    with pytest.raises(ScenarioError, match="noise_sigma must be at least 0"):
        scenario_from_yaml("faults: {load_sensor: {noise_sigma: -0.1}}")
    fixed = scenario_from_yaml(
        "target_case: fixed\nreceiver: {behaviour: fixed_site}\n"
        "faults: {perception: {delay: 0.1}}"
    )
    # In the fixed case too the giver's joint-grasp cue and the receiver see through the
    # faulty cameras.
    hd = build_handover(fixed)
    cam = hd.giver.diagram.GetSubsystemByName("giver_camera")
    assert cam.model.latency == pytest.approx(0.1)




# ---------------------------------------------------------------------------
# A small fault sweep (every fault kind drawn at random) against the sweep's goals
# ---------------------------------------------------------------------------

#: Episodes of the small sweep (seed 0, the default randomisation, 2 processes).
SMALL_SWEEP_EPISODES = 20


@pytest.fixture(scope="module")
def small_fault_sweep(tmp_path_factory):
    from handover_drake.apps.sweep import run_sweep

    out = tmp_path_factory.mktemp("fault_sweep")
    return run_sweep("moving", SMALL_SWEEP_EPISODES, jobs=2, seed=0, out=out, progress=False)


@pytest.mark.slow
def test_small_fault_sweep_the_giver_never_drops_the_object(small_fault_sweep):
    """Judged from the contact results: the object never falls from the giver's grip, and
    every episode ran (no errors)."""
    s = small_fault_sweep.summary
    assert s["episodes"] == SMALL_SWEEP_EPISODES and s["complete"]
    assert s["giver_drop_count"] == 0 and s["error_count"] == 0
    kept = s["by_fault"].get("receiver_never_pulls", {"rates": {"kept": {"count": 0, "of": 0}}})
    assert kept["rates"]["kept"]["count"] == kept["rates"]["kept"]["of"]  # the giver kept it


@pytest.mark.slow
def test_small_fault_sweep_meets_the_release_and_handover_goals(small_fault_sweep):
    """No release before the receiver holds the object (contact results), and every
    episode whose receiver cooperates handed over."""
    s = small_fault_sweep.summary
    assert s["released_early_count"] == 0
    coop = s["cooperative"]["handed_over"]
    assert coop["count"] == coop["of"] > 0


def test_a_receiver_letting_go_as_the_giver_loosens_is_caught_by_the_light_hold():
    """Fault-sweep episode 41 (seed 0, the 0.1 kg cuboid; one of the two the one-step
    release dropped): the receiver lets go 98 ms after its grasp, as the giver's load is
    crossing zero. The giver loosens to its light
    hold, whose squeeze follows its wrist load; the object, no longer held by the receiver,
    slides a few millimetres down through the giver's fingers, the wrist load returns, the
    squeeze grows, the giver grips firmly again and hands the object over once the receiver
    has grasped again. Judged from the plant: the object never touches the floor and slips
    less than 1 cm, the giver's fingers pressed only lightly while loosened, and at the end
    only the receiver's fingers hold it."""
    from handover_drake.apps.sweep import episode_row, episode_scenario
    from handover_drake.scenario.builder import CONTACT_GROUPS
    from handover_drake.scenario.simulate import simulate

    s, inputs = episode_scenario("moving", 41, 0)
    assert inputs["fault"] == "receiver_lets_go" and inputs["object"] == "cuboid_100g"
    result = simulate(s)
    L, ev = result.logs, result.events
    t = L["t"]
    c = {g: L["contact_forces"][:, i] for i, g in enumerate(CONTACT_GROUPS)}
    assert c["floor"].max() < 0.1  # never dropped
    giver = np.minimum(c["giver_left_finger"], c["giver_right_finger"])
    receiver = np.minimum(c["receiver_left_finger"], c["receiver_right_finger"])
    # the giver's finger targets left the firm grip, then came back to it: a regrip
    q_ref = L["giver_gripper_reference"][:, 0]
    firm = q_ref <= q_ref[0] + 1e-4
    first = t[np.argmax(~firm)]
    assert first < ev["regrip"] < ev["release"]
    assert firm[(t > ev["regrip"] + 0.3) & (t < ev["release"])].all()
    # while loosened the giver's fingers pressed lightly, the receiver's not at all by the
    # end of it: the object was in the giver's light hold alone, and stayed there
    during = (t > first + 0.02) & (t <= ev["regrip"])
    assert giver[during].max() < 5.0
    assert receiver[(t > ev["regrip"] - 0.02) & (t <= ev["regrip"])].max() < 1.0
    # caught: the object slid a few millimetres down through the light hold, then stopped
    rel = L["object_pose"][:, :3] - L["giver_pose"][:, :3]
    caught = (t >= first - 0.01) & (t <= ev["regrip"] + 0.2)
    slip = np.linalg.norm(rel[caught] - rel[caught][0], axis=1)
    assert 0.001 < slip.max() < 0.01
    assert slip[-1] - slip[np.searchsorted(t[caught], ev["regrip"] + 0.05)] < 0.001
    # gripped firmly again until the final release
    assert giver[(t > ev["regrip"] + 0.2) & (t < ev["release"])].min() > 20.0
    row = episode_row(result)
    assert row["outcome"] == "handed_over", row
    assert result.outcome["released_after_joint_grasp"]
