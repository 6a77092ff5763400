"""The giver's joint-grasp cue replayed on traces recorded from real simulated handovers.

The traces (tests/data/trace_*.npz, made by tests/data/record_handover_traces.py) hold the
giver's and the receiver's true hand poses, the giver's wrist wrench and the contact forces
on the object, every 5 ms. The contact forces are the ground truth the detector never sees.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from handover_drake.errors import HandoverError
from handover_drake.scenario.frames import hand_target_offset
from handover_drake.systems.joint_grasp import (
    JOINT_GRASP_EVENTS,
    AddJointGraspDetection,
    JointGraspDetection,
    JointGraspDetector,
    JointGraspParameters,
    JointGraspPhase,
)
from handover_drake.systems.perception import HandPerceptionModel

DATA = Path(__file__).parent / "data"
SETTINGS = JointGraspParameters(
    region_radius=0.04, orientation_tolerance=0.35, dwell_time=0.2, exit_radius=0.08,
    exit_time=0.1, force_signature=True, force_threshold=1.0, force_confirm_time=0.02,
    vision_only_after=1.5)


def trace(name):
    with np.load(DATA / f"trace_{name}.npz") as d:
        return {k: d[k].astype(float) if d[k].dtype == np.float32 else d[k] for k in d.files}


def detector(inertial_mass=0.0, **overrides):
    """The detector with SETTINGS (``overrides`` replacing some) at the scene's offset."""
    return JointGraspDetector(dataclasses.replace(SETTINGS, **overrides),
                              hand_target_offset(0.10, giver=False), inertial_mass)


def first_finger_contact(tr, both=False):
    """Time a receiver finger (or both) first touches the object (contact results)."""
    groups = list(tr["groups"])
    cf = tr["contact_forces"]
    left = cf[:, groups.index("receiver_left_finger")] > 0
    right = cf[:, groups.index("receiver_right_finger")] > 0
    touch = (left & right) if both else (left | right)
    return float(tr["t"][np.argmax(touch)]) if touch.any() else None


def replay(det, tr, **kw):
    X = det.run(tr["t"], tr["giver_pose"], tr["receiver_pose"], **kw)
    return X, det.events_of(X[-1])


def test_the_wrist_signature_confirms_the_grasp_when_the_receivers_fingers_touch():
    tr = trace("moving")
    t_touch = first_finger_contact(tr)
    X, ev = replay(detector(), tr, wrist_force=tr["giver_wrench"][:, 3:])
    assert ev["entered"] < ev["settled"] < t_touch  # the hand settles, then the fingers close
    assert t_touch <= ev["signature"] <= t_touch + 0.03
    assert ev["joint_grasp"] == ev["signature"]
    # And it is held through the transfer: until the release the cue stays on.
    t = tr["t"]
    on = X[:, 0] == JointGraspPhase.JOINT_GRASP
    assert np.all(on[(t >= ev["joint_grasp"]) & (t <= tr["event_release_release"])])


def test_without_the_signature_vision_confirms_after_the_dwell_or_after_the_fallback():
    tr = trace("moving")
    _, ev = replay(detector(force_signature=False), tr)
    assert ev["joint_grasp"] == pytest.approx(ev["entered"] + 0.2, abs=0.006)
    # A wrist that feels nothing (the force held at its value before the contact), on the
    # receiver that stays: the vision cue alone confirms after the fallback time.
    tr = trace("unreliable_receiver")
    f = tr["giver_wrench"][:, 3:].copy()
    i = np.searchsorted(tr["t"], first_finger_contact(tr)) - 2
    f[i:] = f[i]
    _, ev = replay(detector(), tr, wrist_force=f)
    assert np.isnan(ev["signature"])
    assert ev["joint_grasp"] == pytest.approx(ev["settled"] + 1.5, abs=0.006)
    _, ev = replay(detector(vision_only_after=np.inf), tr, wrist_force=f)
    assert np.isnan(ev["joint_grasp"])


def test_hands_that_never_meet_give_no_joint_grasp():
    tr = trace("bases_far")  # receiver base at [1.85, 0.25]: the elbows straighten, no grasp
    _X, ev = replay(detector(), tr, wrist_force=tr["giver_wrench"][:, 3:])
    assert first_finger_contact(tr, both=True) is None  # an open finger brushes it, no grasp
    assert np.all(np.isnan(list(ev.values())))
    d = [detector().offsets(a, b)[0] for a, b in zip(tr["giver_pose"], tr["receiver_pose"],
                                                     strict=True)]
    assert 0.04 < min(d) < 0.2  # they came close, but not into the grasp region


def test_a_receiver_that_holds_without_pulling_keeps_the_cue_on():
    tr = trace("unreliable_receiver")
    t_touch = first_finger_contact(tr)
    _X, ev = replay(detector(), tr, wrist_force=tr["giver_wrench"][:, 3:])
    assert t_touch <= ev["joint_grasp"] <= t_touch + 0.03
    assert np.isnan(ev["withdrawn"])


def test_the_cue_is_withdrawn_when_the_hand_leaves_and_frozen_while_tracking_is_lost():
    tr = trace("moving")
    _X, ev = replay(detector(), tr, wrist_force=tr["giver_wrench"][:, 3:])
    # After the release both retract: the perceived hand leaves the exit radius.
    assert ev["withdrawn"] > tr["event_release_release"]
    t = tr["t"]
    # Tracking lost from before the hand enters the region until after the contact: no
    # sample counts, so the dwell starts when tracking returns.
    lost = (t >= 1.3) & (t < 2.0)
    _, ev2 = replay(detector(), tr, wrist_force=tr["giver_wrench"][:, 3:],
                    tracking=(~lost).astype(float))
    assert ev2["entered"] >= 2.0
    assert ev2["settled"] == pytest.approx(ev2["entered"] + 0.2, abs=0.006)


def test_perception_latency_delays_the_cue_by_the_latency():
    tr = trace("moving")
    cam = HandPerceptionModel(0.005, period=0.005, latency=0.1)
    x = cam.initial_state(tr["receiver_pose"][0])
    seen = []
    for ti, p in zip(tr["t"], tr["receiver_pose"], strict=True):
        x = cam.step(x, float(ti), p)
        seen.append(cam.outputs(x)[0])
    det = detector(force_signature=False)
    X0 = det.run(tr["t"], tr["giver_pose"], tr["receiver_pose"])
    X1 = det.run(tr["t"], tr["giver_pose"], np.array(seen))
    e0, e1 = det.events_of(X0[-1]), det.events_of(X1[-1])
    # The giver's own hand is not delayed, so the offset is not exactly the latency.
    assert e1["joint_grasp"] > e0["joint_grasp"] + 0.02


@pytest.mark.parametrize("bad", [dict(region_radius=0.0), dict(exit_radius=0.01),
                                 dict(dwell_time=-1.0), dict(vision_only_after=float("nan")),
                                 dict(force_threshold=float("inf")), dict(inertial_mass=-1.0)])
def test_impossible_settings_are_rejected(bad):
    with pytest.raises(HandoverError, match="joint-grasp"):
        detector(**bad)


def test_the_detector_takes_its_parameters_as_a_dataclass():
    with pytest.raises(HandoverError, match="JointGraspParameters"):
        JointGraspDetector(dataclasses.asdict(SETTINGS), hand_target_offset(0.10, giver=False))


def test_the_drake_system_replays_the_trace_like_the_state_machine():
    tr = trace("unreliable_receiver")
    t = tr["t"]
    keep = (t >= 1.2) & (t <= 2.4)
    t = t[keep]

    def source(data):
        return builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            t - 1e-6, data[keep].T)))

    builder = DiagramBuilder()
    det = AddJointGraspDetection(builder, 0.005, SETTINGS, hand_target_offset(0.10, giver=False))
    for port, key in (("hand_pose", "giver_pose"), ("other_hand_pose", "receiver_pose"),
                      ("wrist_wrench", "giver_wrench")):
        builder.Connect(source(tr[key]).get_output_port(), det.GetInputPort(port))
    log = LogVectorOutput(det.GetOutputPort("joint_grasp"), builder, 0.005)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.get_mutable_context().SetTime(t[0])
    sim.AdvanceTo(t[-1])
    ctx = det.GetMyContextFromRoot(sim.get_context())
    ev = det.events(ctx)
    ref = detector().events_of(detector().run(t, tr["giver_pose"][keep],
                                              tr["receiver_pose"][keep],
                                              wrist_force=tr["giver_wrench"][keep, 3:])[-1])
    for k in ("entered", "settled", "joint_grasp"):
        assert ev[k] == pytest.approx(ref[k], abs=0.0051)
    assert log.FindLog(sim.get_context()).data()[0, -1] == 1.0


def test_the_carried_mass_inertia_is_not_taken_for_the_fingers_closing():
    """A giver hand swinging sideways while the receiver's hand sits in the region: the
    wrist force is the carried mass times the hand's acceleration, then a 3 N squeeze."""
    t = np.arange(0.0, 2.0, 0.005)
    m = 1.0
    amp, w = 0.01, 2 * np.pi * 3.0  # 1 cm at 3 Hz: 3.6 m/s² peak
    hand = np.tile(np.r_[0.6, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0], (len(t), 1))
    hand[:, 1] += amp * np.sin(w * t)
    det = detector(inertial_mass=m)
    other = np.array([det.region_centre(h) for h in hand])
    force = np.zeros((len(t), 3))
    force[:, 1] = -m * amp * w**2 * np.sin(w * t)  # m·a
    force[:, 2] = 9.81 * m
    squeeze = t >= 1.2
    force[squeeze, 0] += 3.0
    _, ev = replay(det, {"t": t, "giver_pose": hand, "receiver_pose": other},
                   wrist_force=force)
    assert ev["signature"] == pytest.approx(1.2 + 0.02, abs=0.011)
    # Without the compensation the swing alone passes for a grasp.
    _, ev0 = replay(detector(inertial_mass=0.0), {"t": t, "giver_pose": hand,
                                                   "receiver_pose": other}, wrist_force=force)
    assert ev0["signature"] < 1.0


def test_the_latched_exchange_target_puts_the_ds_target_on_the_hand_at_the_grasp():
    from pydrake.math import RigidTransform, RollPitchYaw

    from handover_drake.systems.joint_grasp import latched_offset

    X_TD = hand_target_offset(0.10, giver=True)
    X_WT = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.7, 0.02, 0.9])
    X_WH = RigidTransform(RollPitchYaw(0.0, 0.1, -0.1), [0.68, 0.0, 0.78])
    X_L = latched_offset(X_WT, X_WH, X_TD)
    np.testing.assert_allclose((X_WT @ X_L @ X_TD).GetAsMatrix4(), X_WH.GetAsMatrix4(),
                               atol=1e-12)
    # Both hands moved together by one rigid motion: the target moves with the hand.
    M = RigidTransform(RollPitchYaw(0.05, 0.0, 0.02), [0.0, 0.0, 0.05])
    np.testing.assert_allclose((M @ X_WT @ X_L @ X_TD).GetAsMatrix4(),
                               (M @ X_WH).GetAsMatrix4(), atol=1e-12)


def test_the_exchange_target_settles_on_the_grasp_made_with_the_adaptation_time():
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.systems.primitives import ConstantVectorSource

    from handover_drake.systems.joint_grasp import ExchangeTargetLatch
    from handover_drake.systems.poses import pose_from_vector, pose_vector

    X_TD = hand_target_offset(0.10, giver=True)
    X_WT = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.7, 0.02, 0.9])
    X_WH = RigidTransform(RollPitchYaw(0.0, 0.1, -0.1), [0.68, 0.0, 0.78])

    def target_after(duration, grasp):
        builder = DiagramBuilder()
        latch = builder.AddSystem(ExchangeTargetLatch(X_TD, 0.01, adaptation_time=0.1))
        for port, value in (("other_hand_pose", pose_vector(X_WT)),
                            ("hand_pose", pose_vector(X_WH)), ("joint_grasp", [grasp])):
            src = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
            builder.Connect(src.get_output_port(), latch.GetInputPort(port))
        diagram = builder.Build()
        sim = Simulator(diagram)
        sim.AdvanceTo(duration)
        out = latch.GetOutputPort("target_pose").Eval(latch.GetMyContextFromRoot(
            sim.get_context()))
        return pose_from_vector(out) @ X_TD  # the DS target D

    nominal = X_WT @ X_TD
    np.testing.assert_allclose(target_after(1.0, 0.0).GetAsMatrix4(), nominal.GetAsMatrix4(),
                               atol=1e-12)
    np.testing.assert_allclose(target_after(1.5, 1.0).GetAsMatrix4(), X_WH.GetAsMatrix4(),
                               atol=1e-5)
    # After one time constant roughly 63 % of the way (discrete steps of 0.01 s; the
    # position of the composite also turns with the blended orientation).
    mid = target_after(0.1, 1.0).translation()
    frac = np.linalg.norm(mid - nominal.translation()) / np.linalg.norm(
        X_WH.translation() - nominal.translation())
    assert 0.45 < frac < 0.75


def test_the_grasp_is_unsettled_while_one_receiver_finger_pushes_the_object():
    """``settled``: a sideways push of the wrist (one finger touching) holds it at 0 for
    ``settle_time`` after the last change; the second finger balancing the push is a change
    too. On a recorded handover the first finger's touch unsettles it within 10 ms."""
    det = detector(settle_time=0.08, force_threshold=1.5)
    t = np.arange(0.0, 1.5, 0.005)
    n = t.size
    pose = np.tile(np.r_[0.5, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0], (n, 1))
    force = np.tile([0.5, 0.2, -3.0], (n, 1))  # vertical: the weight, ignored
    push = (t >= 1.0) & (t < 1.05)
    force[push, 0] += 3.0  # one finger pushes for 50 ms, then the other balances it
    force[:, 2] += np.where(t >= 1.0, 4.0, 0.0)  # and the receiver lifts: not sideways
    X = det.run(t, pose, pose, wrist_force=force)
    settled = np.array([det.settled_of(x, ti) for x, ti in zip(X, t, strict=True)])
    assert np.all(settled[t < 1.0] == 1.0)
    # the push is seen within 20 ms (the low-pass) and holds it for 80 ms ...
    assert np.all(settled[(t >= 1.02) & (t < 1.09)] == 0.0)
    # ... and the balancing finger is a change too: still unsettled 80 ms after the push
    assert settled[np.searchsorted(t, 1.15)] == 0.0
    assert np.all(settled[t >= 1.25] == 1.0)
    assert detector().settled_of(X[-1], 1.06) == 1.0  # settle_time 0: always settled
    tr = trace("moving")
    t_touch = first_finger_contact(tr)
    det = detector(settle_time=0.08, force_threshold=1.5)
    X = det.run(tr["t"], tr["giver_pose"], tr["receiver_pose"],
                wrist_force=tr["giver_wrench"][:, 3:])
    i = np.searchsorted(tr["t"], t_touch + 0.01)
    assert det.settled_of(X[i], tr["t"][i]) == 0.0


def test_two_contexts_of_one_detection_advance_apart():
    """Each context holds its own state: advanced in turn, the receiver hand held at the
    object's free part gives the joint grasp, the one beside it never does."""
    from pydrake.math import RigidTransform

    from handover_drake.systems.poses import pose_vector

    X_HR = hand_target_offset(0.10, giver=False)
    system = JointGraspDetection(0.005, dataclasses.replace(SETTINGS, force_signature=False),
                                 X_HR)
    hand = RigidTransform([0.6, 0.0, 0.8])
    held, beside = system.CreateDefaultContext(), system.CreateDefaultContext()
    sims = []
    for ctx, other in ((held, hand @ X_HR), (beside, RigidTransform([0.6, 0.3, 0.8]))):
        system.GetInputPort("hand_pose").FixValue(ctx, pose_vector(hand))
        system.GetInputPort("other_hand_pose").FixValue(ctx, pose_vector(other))
        sims.append(Simulator(system, ctx))
    for k in range(1, 41):  # interleaved: each context's updates between the other's
        for sim in sims:
            sim.AdvanceTo(k * 0.01)
    assert system.phase(held) == JointGraspPhase.JOINT_GRASP
    assert system.phase(beside) == JointGraspPhase.SEARCHING
    assert system.GetOutputPort("joint_grasp").Eval(held)[0] == 1.0
    assert system.GetOutputPort("joint_grasp").Eval(beside)[0] == 0.0
    ev = system.events(held)
    # event times are sample times: within rounding of the periodic event times
    assert ev["joint_grasp"] == pytest.approx(ev["entered"] + 0.2, abs=1e-9)
    assert np.all(np.isnan(system.GetOutputPort("event_times").Eval(beside)))
    assert system.GetOutputPort("event_times").Eval(held)[
        JOINT_GRASP_EVENTS.index("joint_grasp")] == ev["joint_grasp"]  # the same bits
    assert system.GetOutputPort("region_distance").Eval(held)[0] == pytest.approx(0.0, abs=1e-9)
