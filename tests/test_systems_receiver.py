"""The receiver: target sources (fixed, replayed, scripted) and ReceiverGraspLogic."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from interleaved import advance_interleaved
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from handover_drake.errors import DataError, HandoverError
from handover_drake.geometry import quaternion_error
from handover_drake.resources import resource_path
from handover_drake.scenario.config import ReceiverConfig
from handover_drake.systems import (
    RECEIVER_EVENTS,
    FixedSiteTarget,
    ReceiverGraspLogic,
    ReceiverGraspParameters,
    ReceiverGraspStateMachine,
    ReceiverPhase,
    ReplayedHandTarget,
    ScriptedTarget,
    figure18_pose_changes,
    pose_from_vector,
    pose_vector,
)

DT = 1e-3


def grasp(**overrides) -> ReceiverGraspParameters:
    """The scenario's grasp-logic parameters (ReceiverConfig defaults) with ``overrides``."""
    return ReceiverGraspParameters(**{**ReceiverConfig().grasp_parameters(), **overrides})


def pose_at(source, t, displacement=None):
    ctx = source.CreateDefaultContext()
    ctx.SetTime(t)
    if displacement is not None:
        source.GetInputPort("displacement").FixValue(ctx, displacement)
    return (
        source.GetOutputPort("pose").Eval(ctx).copy(),
        source.GetOutputPort("twist").Eval(ctx).copy(),
    )


def angle_between(q1, q2):
    dq = quaternion_error(q1, q2)
    return 2.0 * math.atan2(np.linalg.norm(dq[1:]), abs(dq[0]))


# -- target sources ---------------------------------------------------------


def test_fixed_site_target_and_displacement():
    X = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.6, 0.1, 1.0])
    source = FixedSiteTarget(X)
    pose, twist = pose_at(source, 3.0)
    assert pose_from_vector(pose).IsNearlyEqualTo(X, 1e-12) and np.all(twist == 0.0)
    pose, _ = pose_at(source, 3.0, displacement=[0.0, 0.0, 0.04])
    assert pose[:3] == pytest.approx(X.translation() + np.array([0.0, 0.0, 0.04]))


def test_replayed_hand_interpolates_scales_and_holds(rng):
    t = np.linspace(0.0, 2.0, 41)
    p = np.stack([0.1 * t, np.sin(t), 0.5 + 0.0 * t], axis=1)
    Q = np.stack([np.cos(0.2 * t), np.zeros_like(t), np.zeros_like(t), np.sin(0.2 * t)], axis=1)
    X_WR = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [1.0, 0.0, 0.0])
    replay = ReplayedHandTarget(t, p, Q, X_WR=X_WR, time_scale=2.0, start_time=0.5)
    # Knot k is reached at simulation time 0.5 + t_k / 2, placed in the world by X_WR.
    for k in (0, 7, 40):
        pose, _ = pose_at(replay, 0.5 + t[k] / 2.0)
        X_expected = X_WR @ pose_from_vector(np.concatenate([p[k], Q[k]]))
        assert pose_from_vector(pose).IsNearlyEqualTo(X_expected, 1e-9)
    # Before the start and after the end the hand holds still.
    before, v0 = pose_at(replay, 0.0)
    after, v1 = pose_at(replay, 10.0)
    assert before[:3] == pytest.approx(X_WR @ p[0]) and np.all(v0 == 0.0)
    assert after[:3] == pytest.approx(X_WR @ p[-1]) and np.all(v1 == 0.0)
    # The twist is time_scale times the recorded rate, rotated to the world, [v; ω].
    s, h = 0.5 + 0.61 / 2.0, 1e-5
    (x0, V), (x1, _) = pose_at(replay, s), pose_at(replay, s + h)
    assert V[:3] == pytest.approx((x1[:3] - x0[:3]) / h, rel=1e-4, abs=1e-6)
    assert V[3:] == pytest.approx([0.0, 0.0, 2.0 * 0.4], rel=1e-3)
    assert replay.duration == pytest.approx(2.0)


def test_replayed_real_kth_taker_hand():
    path = resource_path("kth_sample_hands.npz")
    replay = ReplayedHandTarget.from_npz(path, hand="taker", smoothing_window=5)
    with np.load(path) as data:
        t, p = data["t"], data["taker_p"]
    assert replay.duration == pytest.approx(t[-1] - t[0])
    # Smoothed, the replay stays within millimetres of the recorded hand.
    poses = np.array([pose_at(replay, s)[0] for s in t[::40]])
    assert np.max(np.linalg.norm(poses[:, :3] - p[::40], axis=1)) < 5e-3
    speeds = [np.linalg.norm(pose_at(replay, s)[1][:3]) for s in np.arange(0.0, 6.6, 0.05)]
    assert 0.1 < max(speeds) < 3.0  # a human hand's speeds, m/s
    with pytest.raises(DataError, match="lacks"):
        ReplayedHandTarget.from_npz(path, hand="robot")
    with pytest.raises(DataError, match="not found"):
        ReplayedHandTarget.from_npz(path.with_name("missing.npz"))


def test_replayed_hand_rejects_bad_recordings():
    t = np.array([0.0, 0.1, 0.1])
    p = np.zeros((3, 3))
    Q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    with pytest.raises(HandoverError, match="strictly increasing"):
        ReplayedHandTarget(t, p, Q)
    with pytest.raises(HandoverError, match="unit quaternion"):
        ReplayedHandTarget([0.0, 0.1, 0.2], p, 2.0 * Q)
    with pytest.raises(DataError, match="one length"):
        ReplayedHandTarget([0.0, 0.1, 0.2], p[:2], Q)
    with pytest.raises(HandoverError, match="time_scale"):
        ReplayedHandTarget([0.0, 0.1, 0.2], p, Q, time_scale=0.0)


def test_scripted_target_changes_pose_three_times():
    X0 = RigidTransform(RollPitchYaw(0.0, np.pi, 0.0), [0.7, 0.0, 1.0])
    changes = figure18_pose_changes(X0, times=(1.0, 2.0, 3.0))
    assert [c[0] for c in changes] == [0.0, 1.0, 2.0, 3.0]
    source = ScriptedTarget(changes, transition_time=0.3)
    for (_, X_prev), (t_change, X) in itertools.pairwise(changes):
        prev, new = pose_vector(X_prev), pose_vector(X)
        held, v_held = pose_at(source, t_change - 0.01)
        assert pose_from_vector(held).IsNearlyEqualTo(X_prev, 1e-9)
        assert v_held == pytest.approx(np.zeros(6), abs=1e-12)
        reached, _ = pose_at(source, t_change + 0.31)
        assert pose_from_vector(reached).IsNearlyEqualTo(X, 1e-9)
        mid, v_mid = pose_at(source, t_change + 0.15)
        assert mid[:3] == pytest.approx(0.5 * (prev[:3] + new[:3]))
        assert v_mid[:3] == pytest.approx((new[:3] - prev[:3]) / 0.3)
        assert angle_between(prev[3:], new[3:]) == pytest.approx(math.radians(20.0))
    step = ScriptedTarget(changes, transition_time=0.0)
    assert pose_from_vector(pose_at(step, 2.0)[0]).IsNearlyEqualTo(changes[2][1], 1e-12)
    assert pose_from_vector(pose_at(step, 1.999)[0]).IsNearlyEqualTo(changes[1][1], 1e-12)
    with pytest.raises(HandoverError, match="apart"):
        ScriptedTarget(changes, transition_time=1.5)
    with pytest.raises(HandoverError, match="at least one"):
        ScriptedTarget([])
    with pytest.raises(HandoverError, match="three"):
        figure18_pose_changes(X0, times=(1.0, 2.0))


# -- grasp logic ------------------------------------------------------------

TARGET = RigidTransform(RollPitchYaw(0.0, 0.0, 0.5), [0.6, 0.0, 1.0])
APPROACH_TWIST = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])


class Receiver:
    """ReceiverGraspLogic alone in a Simulator, its inputs set by hand."""

    def __init__(self, **kwargs):
        self.logic = ReceiverGraspLogic(DT, grasp(**kwargs))
        self.ctx = self.logic.CreateDefaultContext()
        self.sim = Simulator(self.logic, self.ctx)
        self.set(hand=RigidTransform([0.3, 0.0, 1.0]), force=0.0)
        self.logic.GetInputPort("target_pose").FixValue(self.ctx, pose_vector(TARGET))
        self.logic.GetInputPort("twist_approach").FixValue(self.ctx, APPROACH_TWIST)

    def set(self, hand=None, force=None, width=None, close=None):
        port = self.logic.GetInputPort
        if hand is not None:
            port("hand_pose").FixValue(self.ctx, pose_vector(hand))
        if force is not None:
            port("finger_force").FixValue(self.ctx, [force])
        if width is not None:
            port("finger_width").FixValue(self.ctx, [width])
        if close is not None:
            port("close").FixValue(self.ctx, [close])

    def advance(self, dt):
        self.sim.AdvanceTo(self.ctx.get_time() + dt)

    def out(self, name):
        v = self.logic.GetOutputPort(name).Eval(self.ctx)
        return float(v[0]) if v.size == 1 else v.copy()

    @property
    def phase(self):
        return self.logic.phase(self.ctx)


def test_grasp_then_pull_up():
    r = Receiver(grasp_force_threshold=5.0, grasp_confirm_time=0.01, pull_delay=0.1,
                 pull_speed=0.1, pull_distance=0.05, pull_ramp_time=0.0)
    r.advance(0.2)
    assert r.phase == ReceiverPhase.APPROACH
    assert r.out("motion_scale") == 1.0 and r.out("grip") == 0.0
    assert r.out("twist") == pytest.approx(APPROACH_TWIST)
    # Within 2 cm and 0.3 rad of the target: close and stop.
    offset = np.array([0.01, 0.0, 0.01])
    near = RigidTransform(RollPitchYaw(0.0, 0.1, 0.45), TARGET.translation() + offset)
    r.set(hand=near)
    r.advance(0.01)
    assert r.phase == ReceiverPhase.CLOSING
    assert r.out("grip") == 1.0 and r.out("motion_scale") == 0.0
    assert r.out("twist") == pytest.approx(np.zeros(6)) and r.out("joint_grasp") == 0.0
    # A 3 ms force spike is not a grasp; a sustained squeeze is.
    r.set(force=20.0)
    r.advance(0.003)
    r.set(force=1.0)
    r.advance(0.05)
    assert r.phase == ReceiverPhase.CLOSING
    r.set(force=12.0)
    r.advance(0.05)
    assert r.phase == ReceiverPhase.GRASPED and r.out("joint_grasp") == 1.0
    t_grasp = r.logic.events(r.ctx)["grasp"]
    r.advance(0.1)
    assert r.phase == ReceiverPhase.PULLING
    assert r.out("pull_twist") == pytest.approx([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    assert r.out("twist") == pytest.approx([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    t_pull = r.logic.events(r.ctx)["pull_start"]
    assert t_pull == pytest.approx(t_grasp + 0.1, abs=1.5 * DT)
    r.advance(0.2)
    assert r.out("pull_offset") == pytest.approx(
        [0.0, 0.0, 0.1 * (r.ctx.get_time() - t_pull)], abs=2e-4
    )
    # The hand rose 5 cm: the pull is done, the receiver holds with joint grasp.
    r.set(hand=RigidTransform(near.rotation(), near.translation() + np.array([0.0, 0.0, 0.05])))
    r.advance(0.01)
    assert r.phase == ReceiverPhase.HOLDING
    assert r.out("pull_twist") == pytest.approx(np.zeros(6)) and r.out("joint_grasp") == 1.0
    # The commanded offset stops growing at the end of the pull.
    t_end = r.logic.events(r.ctx)["pull_end"]
    frozen = r.out("pull_offset")
    assert frozen == pytest.approx([0.0, 0.0, 0.1 * (t_end - t_pull)], abs=1e-9)
    r.advance(0.2)
    assert r.out("pull_offset") == pytest.approx(frozen)
    events = r.out("event_times")
    assert np.all(np.diff(events[:4]) > 0) and math.isnan(events[RECEIVER_EVENTS.index("missed")])


def test_far_or_misoriented_hand_does_not_close():
    r = Receiver()
    turned = RigidTransform(RollPitchYaw(0.0, 0.0, 0.5 + 0.5), TARGET.translation())
    r.set(hand=turned)  # right place, 0.5 rad off
    r.advance(0.2)
    r.set(hand=RigidTransform(TARGET.rotation(), TARGET.translation() + np.array([0.03, 0.0, 0.0])))
    r.advance(0.2)
    assert r.phase == ReceiverPhase.APPROACH and r.out("grip") == 0.0


def test_receiver_that_never_pulls_keeps_holding():
    r = Receiver(pulls=False)
    r.set(close=1.0)  # told to close, wherever it is
    r.advance(0.01)
    assert r.phase == ReceiverPhase.CLOSING
    r.set(force=30.0)
    r.advance(3.0)
    assert r.phase == ReceiverPhase.GRASPED and r.out("joint_grasp") == 1.0
    assert r.out("pull_twist") == pytest.approx(np.zeros(6))
    assert math.isnan(r.logic.events(r.ctx)["pull_start"])


def test_closing_on_nothing_is_a_missed_grasp():
    r = Receiver(closed_width=0.005)
    r.set(close=1.0, width=0.05)
    r.advance(0.1)
    r.set(width=0.002)  # fingers met: no object between them
    r.advance(0.01)
    assert r.phase == ReceiverPhase.MISSED
    assert r.out("grip") == 0.0 and r.out("joint_grasp") == 0.0
    timeout = Receiver(close_timeout=0.5)  # no width sensing: the close times out
    timeout.set(close=1.0)
    timeout.advance(0.6)
    assert timeout.phase == ReceiverPhase.MISSED


def test_a_missed_grasp_is_tried_again_after_the_fingers_reopened():
    """Closed on nothing: the fingers open, ``retry_after`` later the receiver approaches
    again (and moves: its twist is the approach's again), closes when near, and grasps;
    after ``retries`` misses it gives up and stays open."""
    r = Receiver(closed_width=0.005, retry_after=0.5, retries=1)
    r.set(close=1.0, width=0.05)
    r.advance(0.05)
    r.set(close=0.0, width=0.002)  # fingers met: nothing between them
    r.advance(0.02)
    assert r.phase == ReceiverPhase.MISSED and r.out("grip") == 0.0
    assert r.out("twist") == pytest.approx(np.zeros(6))  # it stays while its fingers open
    r.set(width=0.18)
    r.advance(0.4)
    assert r.phase == ReceiverPhase.MISSED
    r.advance(0.12)
    assert r.phase == ReceiverPhase.APPROACH and r.out("grip") == 0.0
    assert r.out("twist") == pytest.approx(APPROACH_TWIST)
    r.set(hand=TARGET)  # at its target: closes again ...
    r.advance(0.02)
    assert r.phase == ReceiverPhase.CLOSING
    r.set(width=0.002)  # ... on nothing again: no retry left
    r.advance(0.02)
    assert r.phase == ReceiverPhase.MISSED and r.logic.machine_at(r.ctx).gave_up
    r.set(width=0.18)
    r.advance(2.0)
    assert r.phase == ReceiverPhase.MISSED and r.logic.machine_at(r.ctx).misses == 2
    retried = Receiver(closed_width=0.005, retry_after=0.5, retries=1)
    retried.set(close=1.0, width=0.002)
    retried.advance(0.05)
    retried.set(close=0.0, width=0.18)
    retried.advance(0.55)
    retried.set(hand=TARGET, width=0.05)
    retried.advance(0.02)
    retried.set(force=10.0)
    retried.advance(0.05)
    assert retried.phase in (ReceiverPhase.GRASPED, ReceiverPhase.PULLING)
    assert retried.out("joint_grasp") == 1.0
    never = Receiver(closed_width=0.005, retry_after=-1.0)
    never.set(close=1.0, width=0.002)
    never.advance(0.05)
    never.set(close=0.0)
    never.advance(3.0)
    assert never.phase == ReceiverPhase.MISSED and never.logic.machine_at(never.ctx).gave_up
    with pytest.raises(HandoverError, match="retries"):
        Receiver(retries=-1)


def test_pull_stops_at_the_time_out_when_held_back():
    r = Receiver(pull_speed=0.1, pull_distance=0.05, pull_timeout=0.4, pull_delay=0.0)
    r.set(close=1.0, force=10.0)
    r.advance(0.1)
    assert r.phase == ReceiverPhase.PULLING
    r.advance(0.45)  # the hand never moves (the giver holds on)
    assert r.phase == ReceiverPhase.HOLDING
    assert r.out("joint_grasp") == 1.0


def test_grasp_logic_ports_and_errors():
    logic = ReceiverGraspLogic(DT, grasp())
    inputs = [logic.get_input_port(i).get_name() for i in range(logic.num_input_ports())]
    assert inputs == ["hand_pose", "target_pose", "finger_force", "finger_width", "close",
                      "twist_approach"]
    outputs = {
        logic.get_output_port(i).get_name(): logic.get_output_port(i).size()
        for i in range(logic.num_output_ports())
    }
    assert outputs == {"grip": 1, "joint_grasp": 1, "phase": 1, "motion_scale": 1,
                       "pull_twist": 6, "pull_offset": 3, "twist": 6, "event_times": 5,
                       "retract": 1, "state": 12}
    for bad, word in (({"pull_direction": (0.0, 0.0, 0.0)}, "pull_direction"),
                      ({"pull_direction": (0.0, 1.0)}, "pull_direction"),
                      ({"grasp_force_threshold": 0.0}, "grasp_force_threshold"),
                      ({"pull_delay": -1.0}, "pull_delay"),
                      ({"pull_timeout": 0.0}, "pull_timeout"),
                      ({"retract_after": float("nan")}, "retract_after"),
                      ({"retries": 1.5}, "retries")):
        with pytest.raises(HandoverError, match=word):
            grasp(**bad)
    with pytest.raises(HandoverError, match="ReceiverGraspParameters"):
        ReceiverGraspLogic(DT, dataclasses.asdict(grasp()))
    with pytest.raises(HandoverError, match="time_step"):
        ReceiverGraspLogic(0.0, grasp())


# -- the grasp state machine without Drake ---------------------------------------------


def test_state_machine_closes_grasps_pulls_and_holds_without_drake():
    m = ReceiverGraspStateMachine(grasp(pull_speed=0.1, pull_distance=0.05,
                                          pull_ramp_time=0.0))
    target = pose_vector(TARGET)
    far = pose_vector(RigidTransform(TARGET.rotation(), [0.3, 0.0, 1.0]))

    def untouched():
        raise AssertionError("an input the phase does not need was read")

    m.step(0.0, hand_pose=far, target_pose=target, finger_force=untouched)
    assert m.phase == ReceiverPhase.APPROACH and m.motion_scale == 1.0 and m.grip == 0.0
    m.step(0.001, hand_pose=target, target_pose=target, finger_force=untouched)
    assert m.phase == ReceiverPhase.CLOSING and m.events["close"] == 0.001 and m.grip == 1.0
    for t in np.arange(0.002, 0.03, 0.001):  # the squeeze held for 10 ms
        m.step(t, hand_pose=untouched, target_pose=untouched, finger_force=8.0)
        if m.phase == ReceiverPhase.GRASPED:
            break
    assert m.phase == ReceiverPhase.GRASPED and m.joint_grasp == 1.0
    assert m.events["grasp"] == pytest.approx(0.002 + ReceiverConfig().grasp_confirm_time)
    t_grasp = m.events["grasp"]
    m.step(t_grasp + 0.05, hand_pose=untouched, target_pose=untouched, finger_force=8.0)
    assert m.phase == ReceiverPhase.GRASPED  # the pull waits pull_delay (0.1 s)
    m.step(t_grasp + 0.1, hand_pose=target, target_pose=untouched, finger_force=8.0)
    assert m.phase == ReceiverPhase.PULLING
    assert m.pull_twist(t_grasp + 0.3) == pytest.approx([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    assert m.pulled(t_grasp + 0.3) == pytest.approx(0.02)
    lifted = target.copy()
    lifted[2] += 0.05
    m.step(t_grasp + 0.6, hand_pose=lifted, target_pose=untouched, finger_force=8.0)
    assert m.phase == ReceiverPhase.HOLDING and m.joint_grasp == 1.0
    assert m.pulled(t_grasp + 5.0) == pytest.approx(0.05)  # frozen at the pull's end
    other = ReceiverGraspStateMachine(grasp(), m.state)
    assert other.phase == m.phase and other.events == pytest.approx(m.events, nan_ok=True)
    with pytest.raises(HandoverError, match="12 entries"):
        ReceiverGraspStateMachine(grasp(), m.state[:3])


def test_state_machine_misses_when_the_fingers_close_on_nothing():
    m = ReceiverGraspStateMachine(grasp())
    far = pose_vector(RigidTransform([0.3, 0.0, 1.0]))
    m.step(0.0, hand_pose=far, target_pose=pose_vector(TARGET), finger_force=0.0, close=True)
    m.step(0.01, hand_pose=None, target_pose=None, finger_force=0.0, finger_width=0.05)
    assert m.phase == ReceiverPhase.CLOSING
    m.step(0.02, hand_pose=None, target_pose=None, finger_force=0.0, finger_width=0.001)
    assert m.phase == ReceiverPhase.MISSED and m.grip == 0.0 and m.events["missed"] == 0.02


def test_drake_grasp_logic_is_the_state_machine_sample_for_sample():
    r = Receiver(pull_speed=0.1, pull_distance=0.05)
    m = ReceiverGraspStateMachine(grasp(pull_speed=0.1, pull_distance=0.05,
                                          pull_ramp_time=0.0))
    near = RigidTransform(TARGET.rotation(), TARGET.translation() + np.array([0.005, 0, 0]))
    # (end time, hand, finger force): far, then near (closing), then squeezing.
    script = [(0.05, RigidTransform([0.3, 0.0, 1.0]), 0.0), (0.15, near, 0.0), (0.45, near, 9.0)]
    k = 0
    for end, hand, force in script:
        r.set(hand=hand, force=force)
        r.advance(end - r.ctx.get_time())
        while k * DT < end - 1e-9:  # the samples the Drake system took with these inputs
            m.step(k * DT, hand_pose=pose_vector(hand), target_pose=pose_vector(TARGET),
                   finger_force=force)
            k += 1
    assert r.phase == m.phase == ReceiverPhase.PULLING
    assert r.logic.events(r.ctx) == pytest.approx(m.events, nan_ok=True, abs=1e-12)


def test_a_compliant_hand_that_sags_ends_its_pull_with_the_command_and_then_retracts():
    m = ReceiverGraspStateMachine(grasp(pull_speed=0.1, pull_distance=0.05,
                                          pull_ramp_time=0.1, retract_after=0.5))
    hand = np.r_[0.9, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    m.step(0.0, hand_pose=hand, target_pose=hand, finger_force=0.0, close=True)
    t = 0.01
    while t < 0.5:  # grasp confirmed, then the pull starts after its delay
        m.step(t, hand_pose=hand, target_pose=hand, finger_force=20.0)
        t += 0.01
    assert m.phase == ReceiverPhase.PULLING
    while m.phase == ReceiverPhase.PULLING and t < 3.0:  # the hand does not rise at all
        m.step(t, hand_pose=hand, target_pose=hand, finger_force=20.0)
        t += 0.01
    t_end = m.events["pull_end"]
    assert m.phase == ReceiverPhase.HOLDING and t_end - m.events["pull_start"] == pytest.approx(
        0.05 / 0.1 + 0.1, abs=0.011)  # the commanded pull's duration, not its time-out
    assert m.retract(t_end + 0.49) == 0.0 and m.retract(t_end + 0.5) == 1.0


def test_two_contexts_of_one_grasp_logic_advance_apart():
    """Each context holds its own state: advanced in turn, the receiver at its target closes,
    grasps and pulls, the far one keeps approaching; a machine read from one context stays
    that context's after the other is read."""
    logic = ReceiverGraspLogic(DT, grasp(pull_delay=0.0, pull_ramp_time=0.0, pull_speed=0.1,
                                         pull_distance=0.05))
    at_target, far = logic.CreateDefaultContext(), logic.CreateDefaultContext()
    for ctx, hand in ((at_target, TARGET), (far, RigidTransform([0.3, 0.0, 1.0]))):
        logic.GetInputPort("hand_pose").FixValue(ctx, pose_vector(hand))
        logic.GetInputPort("target_pose").FixValue(ctx, pose_vector(TARGET))
        logic.GetInputPort("finger_force").FixValue(ctx, [10.0])
        logic.GetInputPort("twist_approach").FixValue(ctx, APPROACH_TWIST)
    advance_interleaved(logic, (at_target, far))
    pulling, approaching = logic.machine_at(at_target), logic.machine_at(far)
    assert pulling.phase == ReceiverPhase.PULLING and approaching.phase == ReceiverPhase.APPROACH
    assert logic.phase(at_target) == ReceiverPhase.PULLING
    assert logic.phase(far) == ReceiverPhase.APPROACH
    ev = logic.events(at_target)
    assert ev["close"] < ev["grasp"] <= ev["pull_start"] and math.isnan(ev["pull_end"])
    assert all(math.isnan(v) for v in logic.events(far).values())
    out = logic.GetOutputPort
    assert out("joint_grasp").Eval(at_target)[0] == 1.0 and out("joint_grasp").Eval(far)[0] == 0.0
    assert out("twist").Eval(at_target) == pytest.approx([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    assert out("twist").Eval(far) == pytest.approx(APPROACH_TWIST)
    assert out("state").Eval(far)[ReceiverGraspLogic.PHASE_INDEX] == ReceiverPhase.APPROACH
