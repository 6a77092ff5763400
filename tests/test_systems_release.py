"""ReleaseLogic: the haptic release strategy of section 5, in pure Python and in Drake."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from interleaved import advance_interleaved
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from tolerances import assert_same_bits

from handover_drake.errors import HandoverError
from handover_drake.scenario.config import ReleaseConfig
from handover_drake.systems import (
    RELEASE_EVENTS,
    AddReleaseLogic,
    ReleaseLogic,
    ReleaseParameters,
    ReleasePhase,
    ReleaseStateMachine,
)
from handover_drake.systems.release import GRIP_FIRM, GRIP_OPEN, RELEASE_STATE

DT = 1e-3
W = 0.3 * 9.81  # the 0.3 kg bottle


def params(**overrides) -> ReleaseParameters:
    """The scenario's release parameters (ReleaseConfig defaults) with ``overrides``."""
    return ReleaseParameters(**{**ReleaseConfig().machine_parameters(), **overrides})


def machine(**overrides) -> ReleaseStateMachine:
    return ReleaseStateMachine(params(**overrides))


def run(machine, t, load, grasp):
    """Feed samples; return the outputs after each one as arrays."""
    rows = []
    for ti, li, gi in zip(t, load, grasp, strict=True):
        machine.step(ti, li, gi)
        o = machine.outputs(ti)
        rows.append((o.grip, o.phase, o.motion_scale, o.retract))
    return np.array(rows)


def handover_signal(rng, t_grasp=1.0, t_pull=1.3, pull_time=0.2, final=-0.6, noise=0.05,
                    duration=3.0):
    """Approach with noisy weight, joint grasp, then the receiver lifts: load ramps to
    ``final``."""
    t = np.arange(0.0, duration, DT)
    load = W + noise * rng.standard_normal(t.size)
    ramp = np.clip((t - t_pull) / pull_time, 0.0, 1.0)
    load += ramp * (final - W)
    grasp = (t >= t_grasp).astype(float)
    return t, load, grasp


def test_release_after_joint_grasp_and_zero_crossing(rng):
    m = machine(release_threshold=0.1, debounce_time=0.02, deceleration_time=0.3,
                            retract_ramp_time=0.5)
    t, load, grasp = handover_signal(rng)
    out = run(m, t, load, grasp)
    ev = m.events
    assert ev["joint_grasp"] == pytest.approx(1.0)
    assert ev["joint_grasp"] < ev["load_transfer"] < ev["zero_crossing"] < ev["release"]
    # Released (the grip loosened) only once the load stayed at or below -threshold for
    # the debounce time.
    i_rel = int(np.argmax(out[:, 0] < 1.0))
    assert t[i_rel] == pytest.approx(ev["release"])
    window = (t > ev["release"] - 0.02 - 1e-9) & (t <= ev["release"])
    assert np.all(load[window] <= -0.1)
    assert np.all(out[:i_rel, 0] == 1.0)  # grip closed until then
    assert load[t < ev["zero_crossing"]][-1] > 0.0  # the crossing is a real crossing
    # Phase sequence 0 -> 1 -> 2 -> 3 -> 4, never back.
    phases = out[:, 1]
    assert np.all(np.diff(phases) >= 0)
    assert set(np.unique(phases)) == {0, 1, 2, 3, 4}
    # Decelerate: motion scale ramps to 0 over 0.3 s, then retract ramps it back up.
    assert ev["retract"] == pytest.approx(ev["release"] + 0.3, abs=1.5 * DT)
    s_mid = out[np.searchsorted(t, ev["release"] + 0.15), 2]
    assert s_mid == pytest.approx(0.5, abs=0.01)
    s_stop = out[np.searchsorted(t, ev["release"] + 0.299), 2]
    assert s_stop < 0.01
    assert out[-1, 2] == 1.0 and out[-1, 3] == 1.0 and out[-1, 0] == 0.0
    assert math.isnan(ev["timeout"])


def test_noisy_load_before_joint_grasp_never_opens(rng):
    m = machine()
    t = np.arange(0.0, 2.0, DT)
    load = W + 3.0 * rng.standard_normal(t.size)  # wild swings far below zero
    load[500:700] = -2.0  # even a long negative stretch: not armed
    out = run(m, t, load, np.zeros_like(t))
    assert np.all(out[:, 0] == 1.0) and np.all(out[:, 1] == 0)
    assert all(math.isnan(v) for v in m.events.values())


def test_finger_closing_spikes_do_not_release(rng):
    # -5..+10 N spikes of 2 ms right at and after the joint grasp, load still carried.
    m = machine(debounce_time=0.02)
    t = np.arange(0.0, 2.0, DT)
    load = W + 0.02 * rng.standard_normal(t.size)
    for start in (0.995, 1.2, 1.5):
        i = round(start / DT)
        load[i : i + 2] = -5.0
        load[i + 2 : i + 4] = 10.0
    out = run(m, t, load, (t >= 1.0).astype(float))
    assert np.all(out[:, 0] == 1.0)
    assert math.isnan(m.events["release"])
    assert m.phase == ReleasePhase.JOINT_GRASP


def test_short_dips_shorter_than_debounce_are_ignored():
    m = machine(debounce_time=0.02, loosen_time=0.0)  # the load comes back: no light hold
    t = np.arange(0.0, 1.0, DT)
    load = np.full(t.size, W)
    load[300:315] = -1.0  # 15 ms below the threshold, then carried again
    load[500:530] = -1.0  # 30 ms: released
    run(m, t, load, np.ones_like(t))
    assert m.events["release"] == pytest.approx(t[500] + 0.02)


def test_receiver_that_never_pulls_times_out_keeping_the_object(rng):
    m = machine(transfer_timeout=1.5, deceleration_time=0.2)
    t = np.arange(0.0, 4.0, DT)
    load = W + 0.1 * rng.standard_normal(t.size)  # the receiver closes but never lifts
    out = run(m, t, load, (t >= 1.0).astype(float))
    ev = m.events
    assert math.isnan(ev["release"])
    assert ev["timeout"] == pytest.approx(2.5, abs=DT)
    assert np.all(out[:, 0] == 1.0)  # never opened
    assert m.phase == ReleasePhase.TIMED_OUT
    assert ev["retract"] == pytest.approx(2.7, abs=1.5 * DT)
    assert out[-1, 3] == 1.0


def test_timed_out_giver_releases_when_the_receiver_takes_the_load_late():
    """A receiver that lets go, grasps again and pulls after the giver's time-out: the giver
    follows its lead (releases on the zero crossing) instead of holding on against it."""
    m = machine(transfer_timeout=1.0, deceleration_time=0.3, retract_ramp_time=0.3,
                release_threshold=0.1, debounce_time=0.02)
    t = np.arange(0.0, 3.5, DT)
    load = np.where(t < 2.5, W, -0.6)  # the late pull: the receiver carries it all
    out = run(m, t, load, (t >= 1.0).astype(float))
    ev = m.events
    assert ev["timeout"] == pytest.approx(2.0, abs=DT)
    assert ev["zero_crossing"] == pytest.approx(2.5, abs=DT)
    assert ev["release"] == pytest.approx(2.52, abs=1.5 * DT)
    i = np.searchsorted(t, ev["release"])
    assert np.all(out[:i, 0] == 1.0) and np.all(out[i + 1:, 0] < 1.0) and out[-1, 0] == 0.0
    # the retraction comes after the release's deceleration (the time-out's was cancelled),
    # and the deceleration starts from the speed the giver had then: no jump
    assert ev["retract"] == pytest.approx(ev["release"] + 0.3, abs=1.5 * DT)
    assert np.max(np.abs(np.diff(out[:, 2]))) < 2 * DT / 0.3 + 1e-9
    assert m.phase == ReleasePhase.RETRACT


def test_timed_out_giver_keeps_the_object_once_the_joint_grasp_is_gone():
    m = machine(transfer_timeout=1.0, release_threshold=0.1, debounce_time=0.02)
    t = np.arange(0.0, 3.5, DT)
    load = np.where(t < 2.5, W, -0.6)  # pushed up after the receiver's hand left
    out = run(m, t, load, ((t >= 1.0) & (t < 2.2)).astype(float))
    assert np.all(out[:, 0] == 1.0)
    assert m.phase == ReleasePhase.TIMED_OUT and math.isnan(m.events["release"])


def test_never_opens_while_a_meaningful_load_remains():
    # The receiver takes 70 % of the weight and stays there: no release (time-out).
    m = machine(transfer_timeout=1.0)
    t = np.arange(0.0, 3.0, DT)
    load = np.where(t < 1.2, W, 0.3 * W)
    out = run(m, t, load, (t >= 1.0).astype(float))
    assert np.all(out[:, 0] == 1.0)
    assert not math.isnan(m.events["load_transfer"])
    assert math.isnan(m.events["release"]) and not math.isnan(m.events["timeout"])


def test_lost_joint_grasp_disarms():
    m = machine(transfer_timeout=0.5)
    t = np.arange(0.0, 2.0, DT)
    grasp = ((t >= 0.5) & (t < 0.8)).astype(float)  # the receiver lets go again
    load = np.where(t < 0.9, W, -1.0)  # ... and then something pushes the object up
    out = run(m, t, load, grasp)
    assert np.all(out[:, 0] == 1.0)
    assert m.phase == ReleasePhase.APPROACH
    assert math.isnan(m.events["timeout"])  # the time-out does not run unarmed


def test_weight_is_estimated_during_the_approach(rng):
    m = machine(transfer_fraction=0.2)
    t = np.arange(0.0, 1.5, DT)
    load = W + 0.05 * rng.standard_normal(t.size)
    load[t >= 1.2] = 0.75 * W  # 25 % taken: the transfer phase begins
    run(m, t, load, (t >= 1.0).astype(float))
    assert m.weight == pytest.approx(W, abs=0.03)
    assert m.events["load_transfer"] == pytest.approx(1.2, abs=DT)
    given = machine(object_weight=5.0)
    run(given, t, load, (t >= 1.0).astype(float))
    assert given.weight == 5.0
    assert given.events["load_transfer"] == pytest.approx(1.0)  # 0.75 W < 0.8 * 5 N


def test_invalid_samples_are_skipped():
    m = machine()
    m.step(0.0, 0.0, 0.0, load_valid=False)  # the sampled port's zero before the first step
    m.step(0.001, W, 0.0)
    m.step(0.002, float("nan"), 0.0)
    assert m.weight == pytest.approx(W)


def test_state_vector_round_trip(rng):
    m = machine()
    t, load, grasp = handover_signal(rng, duration=1.45)
    run(m, t, load, grasp)
    x = m.state
    other = ReleaseStateMachine(m.parameters, x)
    assert other.phase == m.phase and other.events == pytest.approx(m.events, nan_ok=True)
    assert_same_bits(other.state, x, why="the machine starts from a copy of the vector")
    other.step(t[-1] + DT, -3.0, 1.0)  # the machine keeps a copy: the vector is unchanged
    assert x[RELEASE_STATE.index("last_t")] == t[-1] and other.state[
        RELEASE_STATE.index("last_t")] == t[-1] + DT
    with pytest.raises(HandoverError, match="19 entries"):
        ReleaseStateMachine(m.parameters, np.zeros(3))
    with pytest.raises(HandoverError, match="ReleaseParameters"):
        ReleaseStateMachine(dataclasses.asdict(m.parameters))


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"release_threshold": -0.1}, "release_threshold"),
        ({"debounce_time": float("nan")}, "debounce_time"),
        ({"transfer_fraction": 1.0}, "transfer_fraction"),
        ({"transfer_timeout": 0.0}, "transfer_timeout"),
        ({"object_weight": -1.0}, "object_weight"),
        ({"weight_time_constant": 0.0}, "weight_time_constant"),
    ],
)
def test_bad_parameters_are_rejected(kwargs, word):
    with pytest.raises(HandoverError, match=word):
        params(**kwargs)
    with pytest.raises(HandoverError, match="ReleaseParameters"):
        ReleaseLogic(DT, dataclasses.asdict(params()))


def test_release_logic_in_a_diagram(rng):
    t, load, grasp = handover_signal(rng)
    builder = DiagramBuilder()
    load_src = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, load[None, :]))
    )
    grasp_src = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t, grasp[None, :]))
    )
    logic = AddReleaseLogic(builder, None, DT, params(debounce_time=0.02, deceleration_time=0.3))
    assert logic.get_name() == "release_logic"
    builder.Connect(load_src.get_output_port(), logic.GetInputPort("load"))
    builder.Connect(grasp_src.get_output_port(), logic.GetInputPort("joint_grasp"))
    logs = {
        name: LogVectorOutput(logic.GetOutputPort(name), builder, publish_period=DT)
        for name in ("grip", "phase", "motion_scale", "retract", "event_times")
    }
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(2.9)
    ctx = logic.GetMyContextFromRoot(simulator.get_context())
    ev = logic.events(ctx)
    reference = machine(debounce_time=0.02, deceleration_time=0.3)
    run(reference, t[t < 2.9], load[t < 2.9], grasp[t < 2.9])
    for name in RELEASE_EVENTS:  # the Drake system is the state machine, sample for sample
        assert ev[name] == pytest.approx(reference.events[name], abs=1e-9, nan_ok=True)
    grip = logs["grip"].FindLog(simulator.get_context())
    assert grip.data()[0, grip.sample_times() < ev["release"]].min() == 1.0
    assert grip.data()[0, -1] == 0.0
    phase = logs["phase"].FindLog(simulator.get_context()).data()[0]
    assert phase[-1] == ReleasePhase.RETRACT
    events = logs["event_times"].FindLog(simulator.get_context()).data()[:, -1]
    assert events[RELEASE_EVENTS.index("release")] == pytest.approx(ev["release"])
    assert logic.phase(ctx) == ReleasePhase.RETRACT


def test_release_logic_ports_and_load_valid():
    logic = ReleaseLogic(DT, params())
    assert [logic.get_input_port(i).get_name() for i in range(logic.num_input_ports())] == [
        "load", "joint_grasp", "load_valid", "settled",
    ]
    names = [logic.get_output_port(i).get_name() for i in range(logic.num_output_ports())]
    assert names == ["grip", "phase", "motion_scale", "retract", "hold_force", "event_times",
                     "state"]
    for i in range(logic.num_output_ports()):
        assert not logic.HasDirectFeedthrough(0, i) and not logic.HasDirectFeedthrough(1, i)
    ctx = logic.CreateDefaultContext()
    logic.GetInputPort("load").FixValue(ctx, [-3.0])
    logic.GetInputPort("joint_grasp").FixValue(ctx, [1.0])
    logic.GetInputPort("load_valid").FixValue(ctx, [0.0])  # no measurement yet
    sim = Simulator(logic, ctx)
    sim.AdvanceTo(0.2)
    assert logic.GetOutputPort("grip").Eval(ctx)[0] == 1.0  # invalid loads cannot release
    logic.GetInputPort("load_valid").FixValue(ctx, [1.0])
    sim.AdvanceTo(0.3)
    assert logic.GetOutputPort("grip").Eval(ctx)[0] == 0.5  # the light hold ...
    sim.AdvanceTo(0.5)
    assert logic.GetOutputPort("grip").Eval(ctx)[0] == 0.0  # ... then open
    assert logic.GetOutputPort("phase").Eval(ctx)[0] == ReleasePhase.RELEASED


def test_no_release_while_the_receivers_grasp_is_unsettled():
    """A zero crossing while one receiver finger still pushes the object sideways (settled
    0) waits; once settled, a load still below the threshold releases at once."""
    m = machine(release_threshold=0.1, debounce_time=0.02)
    t = np.arange(0.0, 2.0, DT)
    load = np.where(t < 1.2, W, -0.6)
    settled = np.where((t >= 1.15) & (t < 1.3), 0.0, 1.0)
    for ti, li, si in zip(t, load, settled, strict=True):
        m.step(ti, li, 1.0 if ti >= 1.0 else 0.0, True, si)
    assert m.events["zero_crossing"] == pytest.approx(1.2, abs=DT)
    assert m.events["release"] == pytest.approx(1.3, abs=1.5 * DT)


def test_the_release_loosens_to_a_light_hold_then_opens(rng):
    """The release's two steps: the light hold for ``loosen_time``, then open."""
    m = machine(release_threshold=0.1, debounce_time=0.02, loosen_time=0.1,
                hold_force_per_load=2.0, min_hold_force=0.1, object_weight=W)
    t, load, grasp = handover_signal(rng)
    out = run(m, t, load, grasp)
    ev = m.events
    i_rel = int(np.searchsorted(t, ev["release"]))
    assert np.all(out[:i_rel, 0] == 1.0)
    light = (t >= ev["release"] - 1e-9) & (t < ev["release"] + 0.1 - 1e-9)
    assert np.all(out[light, 0] == 0.5)
    assert np.all(out[t >= ev["release"] + 0.1, 0] == 0.0)
    # the squeeze follows the load: the least while the receiver carries it and pulls ...
    assert m.outputs(t[-1]).hold_force == pytest.approx(0.1)
    # ... and twice the load per finger while the wrist carries some
    m.step(t[-1] + DT, 0.4 * W, 1.0)
    assert m.outputs(t[-1] + DT).hold_force == pytest.approx(0.8 * W)
    assert math.isnan(ev["regrip"])
    # loosen_time 0 opens at once, as a one-step release
    m0 = machine(release_threshold=0.1, debounce_time=0.02, loosen_time=0.0)
    out0 = run(m0, t, load, grasp)
    assert set(np.unique(out0[:, 0])) == {0.0, 1.0}


def test_a_load_back_while_loosened_grips_firmly_again():
    """The receiver lets go as the giver loosens: the object sinks back into the light hold,
    the wrist load returns, the giver grips again and releases on the next transfer."""
    m = machine(release_threshold=0.1, debounce_time=0.02, loosen_time=0.1,
                object_weight=W, deceleration_time=0.3)
    t = np.arange(0.0, 3.0, DT)
    load = np.where(t < 1.2, W, -0.5)  # the receiver takes it all ...
    load[(t >= 1.26) & (t < 2.0)] = W  # ... and lets go: the weight is back on the giver
    out = run(m, t, load, (t >= 1.0).astype(float))
    ev = m.events
    assert ev["regrip"] == pytest.approx(1.28, abs=1.5 * DT)  # load back for the debounce
    i = int(np.searchsorted(t, ev["regrip"]))
    assert out[i, 0] == 1.0 and out[i, 1] == ReleasePhase.JOINT_GRASP
    assert np.all(out[(t > ev["regrip"]) & (t < 2.0), 0] == 1.0)  # held firmly meanwhile
    assert np.all(out[(t > ev["regrip"]) & (t < 2.0), 2] == 1.0)  # and moving on
    # the events describe the release that happened: the second one
    assert ev["release"] == pytest.approx(2.02, abs=1.5 * DT)
    assert ev["zero_crossing"] == pytest.approx(2.0, abs=1.5 * DT)
    assert out[-1, 0] == 0.0


def test_a_short_spike_while_loosened_does_not_grip_again():
    m = machine(release_threshold=0.1, debounce_time=0.02, loosen_time=0.1, object_weight=W)
    t = np.arange(0.0, 2.0, DT)
    load = np.where(t < 1.2, W, -0.5)
    load[(t >= 1.25) & (t < 1.26)] = 2 * W  # 10 ms: a contact spike, no load back
    out = run(m, t, load, (t >= 1.0).astype(float))
    assert math.isnan(m.events["regrip"])
    assert out[-1, 0] == 0.0 and m.phase == ReleasePhase.RETRACT


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"loosen_time": 0.5, "deceleration_time": 0.3}, "loosen_time"),
        ({"loosen_time": -0.1}, "loosen_time"),
        ({"regrip_fraction": 0.0}, "regrip_fraction"),
        ({"regrip_fraction": 1.5}, "regrip_fraction"),
        ({"hold_force_per_load": float("nan")}, "hold_force_per_load"),
        ({"min_hold_force": -1.0}, "min_hold_force"),
    ],
)
def test_bad_loosen_parameters_are_rejected(kwargs, word):
    with pytest.raises(HandoverError, match=word):
        machine(**kwargs)


def test_no_regrip_against_a_weight_estimate_dragged_below_zero():
    """A receiver that pulled while the giver could not see it (the weight estimate of the
    approach went negative): its still-negative load while loosened is no load back."""
    m = machine(release_threshold=0.1, debounce_time=0.02, loosen_time=0.1)
    t = np.arange(0.0, 2.0, DT)
    load = np.where(t < 0.5, W, -4.0)  # pulled from 0.5 s, before any joint grasp
    load[t >= 1.26] = -1.0  # less pull while loosened, still below zero
    run(m, t, load, (t >= 1.2).astype(float))
    assert m.weight < 0.0
    assert math.isnan(m.events["regrip"])
    assert m.phase == ReleasePhase.RETRACT


def test_two_contexts_of_one_release_logic_advance_apart():
    """Each context holds its own state: advanced in turn, one reaches the joint grasp and
    releases, the other never sees a grasp; a machine read from one context stays that
    context's after the other is read."""
    logic = ReleaseLogic(DT, params(release_threshold=0.1, debounce_time=0.02, loosen_time=0.0))
    grasped, alone = logic.CreateDefaultContext(), logic.CreateDefaultContext()
    for ctx, cue in ((grasped, 1.0), (alone, 0.0)):
        logic.GetInputPort("load").FixValue(ctx, [-1.0])  # the receiver carries and pulls
        logic.GetInputPort("joint_grasp").FixValue(ctx, [cue])
    advance_interleaved(logic, (grasped, alone))
    held, other = logic.machine_at(grasped), logic.machine_at(alone)
    assert held.phase == ReleasePhase.RELEASED and other.phase == ReleasePhase.APPROACH
    assert logic.phase(grasped) == ReleasePhase.RELEASED
    assert logic.phase(alone) == ReleasePhase.APPROACH
    ev = logic.events(grasped)
    # event times are sample times: compared within rounding of the periodic event times
    assert ev["joint_grasp"] == pytest.approx(0.0, abs=1e-9)
    assert ev["release"] == pytest.approx(0.02, abs=1e-9)
    assert all(math.isnan(v) for v in logic.events(alone).values())
    assert logic.GetOutputPort("grip").Eval(grasped)[0] == GRIP_OPEN
    assert logic.GetOutputPort("grip").Eval(alone)[0] == GRIP_FIRM
    assert np.all(np.isnan(logic.GetOutputPort("event_times").Eval(alone)))
    released = logic.GetOutputPort("event_times").Eval(grasped)[RELEASE_EVENTS.index("release")]
    assert released == pytest.approx(0.02, abs=1e-9)
    state = logic.GetOutputPort("state").Eval(grasped)
    assert state[ReleaseLogic.PHASE_INDEX] == ReleasePhase.RELEASED
