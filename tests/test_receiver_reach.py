"""The receiver reaches for the object it sees, and reaches again after a miss.

A receiver finger that strikes the object on the way in can knock it 1.5-3 cm deeper into
the giver's grip (seen in the fault sweep: episodes 7, 52, 95, 96 and 172 of seed 0). A
receiver aiming at the giver's hand then closed that far short of the object's centre and
missed it, or held it by its end and dropped it. Judged from the plant: contact results,
the object's pose in the receiver's grasp frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from handover_drake.scenario.builder import CONTACT_GROUPS, build_handover, split_log
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.frames import (
    GIVER_HAND_IN_GRASP,
    giver_hand_in_object,
    object_in_grasp,
)
from handover_drake.scenario.outcome import first_grasp_time
from handover_drake.scenario.station import set_initial_state
from handover_drake.systems.poses import PoseOffset, pose_from_vector, pose_vector

#: How far the object starts deeper in the giver's grip than its nominal grip, m (along
#: the giver's approach axis, toward its palm): what the strikes of the sweep did.
KNOCKED_IN = 0.02


def test_pose_offset_composes_the_pose_with_its_offset():
    X_TD = RigidTransform(RigidTransform.Identity().rotation().MakeXRotation(0.4),
                          [0.01, -0.05, 0.2])
    X_WT = RigidTransform(RigidTransform.Identity().rotation().MakeZRotation(1.1),
                          [0.5, 0.2, 0.9])
    system = PoseOffset(X_TD)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, pose_vector(X_WT))
    out = pose_from_vector(system.get_output_port().Eval(context))
    assert out.IsNearlyEqualTo(X_WT @ X_TD, 1e-12)


def test_the_seen_object_puts_the_giver_hand_where_its_grip_holds_it():
    s = load_scenario("moving")
    X_WH = RigidTransform(RigidTransform.Identity().rotation().MakeYRotation(0.3), [0.6, 0, 0.8])
    # The object where a nominal grip of the giver's hand H holds it ...
    X_WO = X_WH @ GIVER_HAND_IN_GRASP.inverse() @ object_in_grasp(s.giver.grip_below_centre)
    # ... shows the receiver that hand.
    assert (X_WO @ giver_hand_in_object(s)).IsNearlyEqualTo(X_WH, 1e-12)


def _knocked_in_run(duration: float):
    """The moving preset with the object KNOCKED_IN deeper in the giver's grip from the
    start: the logs up to ``duration`` and the receiver's grip threshold."""
    s = load_scenario("moving")
    hd = build_handover(s)
    plant = hd.station.plant
    simulator = Simulator(hd.diagram)
    root = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(root)
    set_initial_state(hd.station, pc, hd.giver.q0, hd.receiver.q0, s.giver.grip_below_centre,
                      s.object_mass)
    X_WG = hd.station.giver_grasp.CalcPoseInWorld(pc)
    X_GO = RigidTransform([0.0, 0.0, -KNOCKED_IN]) @ object_in_grasp(s.giver.grip_below_centre)
    plant.SetFreeBodyPose(pc, hd.station.object_body, X_WG @ X_GO)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    log = hd.log.FindLog(root)
    logs = split_log(log.data().T.copy(), hd.log_layout, log.sample_times().copy())
    return logs, s.receiver.grip_force_threshold


def _object_in_hand(logs, i) -> np.ndarray:
    """The object's centre in the hand frame of the receiver at log sample ``i``, m."""
    X_WH = pose_from_vector(logs["receiver_pose"][i])
    return X_WH.inverse() @ logs["object_pose"][i, :3]


def test_a_receiver_closes_on_an_object_knocked_deeper_into_the_giver_grip():
    """The receiver's fingers close on the object's free part where the object is, not where
    the giver's hand says it should be (aimed at the hand: 2 cm short, on the object's end
    or beside it)."""
    logs, threshold = _knocked_in_run(1.5)
    t = logs["t"]
    c = logs["contact_forces"]
    # the giver still holds it where it was put (the test's premise)
    assert np.all(c[5:, 0] > 5.0) and np.all(c[5:, 1] > 5.0)
    t_hold = first_grasp_time(t, {g: c[:, i] for i, g in enumerate(CONTACT_GROUPS)},
                              threshold)
    assert math.isfinite(t_hold), "the receiver's fingers never both pressed on the object"
    i = int(np.searchsorted(t, t_hold))
    p = _object_in_hand(logs, i)
    # the object's centre along the receiver's approach axis (z, out of the palm) within
    # 1.6 cm of the grasp frame's (measured: 1.27 cm; aimed at the giver's hand, 2.19 cm:
    # the giver's hand chases the receiver's until its joint-grasp cue, so half the knock
    # remains), and between the fingers (x)
    assert abs(p[2]) < 0.016, p
    assert abs(p[0]) < 0.01, p


@pytest.mark.slow
@pytest.mark.parametrize("episode", [
    7, 95, 96, 172,
    pytest.param(52, marks=pytest.mark.xfail(strict=True, reason=(
        "open: with the multi-rate receiver impedance the late receiver's open finger strikes "
        "the 1 kg cylinder harder (36 N; both hands at 0.65 m/s, 15 cm apart) and knocks it "
        "3.4 cm into the giver's grip; the receiver takes it there, outside the giver's "
        "4 cm joint-grasp region, which sees the grasp only at 7.1 s: incomplete"))),
])
def test_sweep_episodes_with_a_knocked_object_hand_over(episode):
    """The cooperative failures of the seed-0 fault sweep that this caused, judged from
    the contact results (success: at the end the object touches the receiver's fingers and
    none of the giver's, never the floor)."""
    from handover_drake.apps.sweep import episode_row, episode_scenario
    from handover_drake.scenario.simulate import simulate

    s, inputs = episode_scenario("moving", episode, 0)
    result = simulate(s)
    row = episode_row(result)
    assert row["outcome"] == "handed_over", (inputs["fault"], row, result.outcome)
    assert result.outcome["success"] and result.outcome["released_after_joint_grasp"]


@pytest.mark.slow
def test_a_receiver_that_grasped_at_a_stale_view_reaches_again():
    """Episode 159's draw (seed 0) with the receiver's camera blind for 0.95 s from 1 s: it
    closes on its last view, on nothing, opens its fingers, reaches again once it sees and
    takes the object. (With the sweep's own 0.97 s the second reach stalls 4.5 cm from the
    object until the giver's time-out.)"""
    from handover_drake.apps.sweep import episode_row, episode_scenario
    from handover_drake.scenario.simulate import simulate

    s, inputs = episode_scenario("moving", 159, 0)
    assert inputs["fault"] == "perception_dropout"
    s.faults.perception.dropout_duration = 0.95
    result = simulate(s)
    row = episode_row(result)
    ev = result.events
    assert math.isfinite(ev["missed"]) and ev["receiver_grasp"] > ev["missed"]
    width = result.logs["receiver_fingers"].sum(axis=1)
    t = result.logs["t"]
    # the fingers had closed on nothing (< 5 mm apart) and opened again before the grasp
    assert width[t <= ev["missed"] + 0.01].min() < 0.005
    assert width[(t > ev["missed"]) & (t < ev["receiver_close"])].max() > 0.15
    assert row["outcome"] == "handed_over", row


def alternating_steps(velocities, threshold: float = 0.2) -> int:
    """Control steps whose change of a joint's held velocity reverses the previous step's,
    both larger than ``threshold`` (rad/s): a reference chattering between two branches."""
    dv = np.diff(np.asarray(velocities, float), axis=0)
    flips = (dv[1:] * dv[:-1] < 0) & (np.abs(dv[1:]) > threshold) & (np.abs(dv[:-1]) > threshold)
    return int(flips.any(axis=1).sum())


@pytest.mark.slow
def test_with_joint_acceleration_limits_the_second_reach_does_not_chatter_and_hands_over():
    """Episode 159 of the sweep as drawn (the receiver's camera blind for 0.97 s): its second
    reach brings the receiver's elbow nearly straight, where the QP's solutions alternate
    between two branches every step (the held velocities jump by up to 4 rad/s, one step
    forth and the next back) and the hand stalls 4.5 cm from the object until the giver
    times out. With ``max_joint_acceleration`` (20 rad/s², the hardware's) the reference
    moves smoothly and the object is handed over (judged from the contact results)."""
    from handover_drake.apps.sweep import episode_row, episode_scenario
    from handover_drake.scenario.simulate import simulate

    s, inputs = episode_scenario("moving", 159, 0)
    assert inputs["fault"] == "perception_dropout"
    s.max_joint_acceleration = 20.0
    result = simulate(s)
    v = result.logs["receiver_reference"][:, 7:]
    assert alternating_steps(v) == 0
    assert np.abs(np.diff(v, axis=0)).max() <= 20.0 * s.control_period + 1e-3
    assert episode_row(result)["outcome"] == "handed_over"
