"""The outcome judged from contact results, on recorded simulations and on constructed logs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from handover_drake.errors import HandoverError
from handover_drake.scenario.outcome import (
    FLOOR,
    GIVER_GROUPS,
    RECEIVER_FINGERS,
    first_grasp_time,
    judge,
    opening_time,
    transfer_figures,
)

DATA = Path(__file__).parent / "data"
GRASP = 5.0


def trace(name):
    with np.load(DATA / f"trace_{name}.npz") as d:
        tr = {k: d[k].astype(float) if d[k].dtype == np.float32 else d[k] for k in d.files}
    tr["contacts"] = {g: tr["contact_forces"][:, i] for i, g in enumerate(tr["groups"])}
    return tr


def judge_trace(tr):
    t_open = opening_time(tr["t"], tr["giver_grip"])
    d = np.linalg.norm(tr["giver_pose"][:, :3] - tr["receiver_pose"][:, :3], axis=1)
    return judge(tr["t"], tr["contacts"], tr["giver_load"], tr["receiver_load"],
                 float(tr["object_weight"]), t_open, GRASP, float(d.min()),
                 {"giver": {"near_singularity": False}}), t_open


def test_a_recorded_handover_succeeds_by_contacts_and_its_transfer_was_a_step():
    tr = trace("moving")
    out, t_open = judge_trace(tr)
    assert t_open == pytest.approx(float(tr["event_release_release"]), abs=0.006)
    assert out["success"] and out["failure_reason"] is None
    assert out["released_after_joint_grasp"] and out["released_after_load_transfer"]
    assert out["receiver_finger_force_at_release_N"] > GRASP
    assert not out["touched_floor"] and out["object_in_receiver_fingers"]
    assert not out["object_in_giver_hand"]
    w = float(tr["object_weight"])
    fig = transfer_figures(tr["t"], tr["giver_load"], tr["receiver_load"], w,
                           first_grasp_time(tr["t"], tr["contacts"], GRASP), t_open)
    # Both arms stiff and position controlled: the load goes in a few samples and the
    # giver's estimate overshoots far below zero (the behaviour the compliant receiver fixes).
    assert fig["transfer_time_s"] < 0.05
    assert fig["giver_overshoot_N"] > 0.3 * w
    assert fig["receiver_peak_load_N"] > w


def test_a_receiver_that_never_pulls_leaves_the_object_with_the_giver():
    out, t_open = judge_trace(trace("unreliable_receiver"))
    assert math.isnan(t_open)
    assert not out["success"] and out["failure_reason"] == "receiver_never_pulled"
    assert out["object_in_giver_hand"] and out["object_in_receiver_fingers"]
    assert not out["touched_floor"]


def test_hands_that_never_meet_are_named_with_their_closest_distance():
    out, _ = judge_trace(trace("bases_far"))
    assert out["failure_reason"] == "hands_never_met"
    assert 0.1 < out["closest_hand_distance_m"] < 0.3
    assert out["arm_flags"] == {"giver": {"near_singularity": False}}


def logs(t_open=None, receiver_from=None, receiver_until=None, floor_from=None,
         giver_until=None, receiver_load_from=None, floor_until=99.0, n=200, dt=0.01):
    """Constructed logs: who touches the object when (forces in N), loads along gravity."""
    t = np.arange(n) * dt
    giver_until = t_open if giver_until is None else giver_until
    c = {k: np.zeros(n) for k in (*GIVER_GROUPS, *RECEIVER_FINGERS, FLOOR, "receiver_palm")}

    def on(a, b):
        return (t >= a) & (t < b)

    for k in GIVER_GROUPS[:2]:
        c[k][on(0, giver_until if giver_until is not None else 99)] = 30.0
    if receiver_from is not None:
        for k in RECEIVER_FINGERS:
            c[k][on(receiver_from, receiver_until if receiver_until is not None else 99)] = 30.0
    if floor_from is not None:
        c[FLOOR][(t >= floor_from) & (t < floor_until)] = 3.0
    rload = np.zeros(n)
    if receiver_load_from is not None:
        rload[t >= receiver_load_from] = 2.9
    grip = np.where(t < (t_open if t_open is not None else 99), 1.0, 0.0)
    return t, c, np.zeros(n), rload, opening_time(t, grip)


@pytest.mark.parametrize("case, reason", [
    (dict(t_open=1.0, floor_from=1.3), "dropped_by_giver"),  # opened, nobody held it
    (dict(giver_until=0.8, floor_from=1.1), "dropped_by_giver"),  # slipped from its grip
    (dict(t_open=1.0, receiver_from=0.5, receiver_until=1.4, receiver_load_from=0.9,
          floor_from=1.6), "dropped_by_receiver"),
    (dict(receiver_from=0.5, receiver_load_from=0.9), "timed_out"),  # never opened
    (dict(receiver_from=0.5), "receiver_never_pulled"),
    (dict(), "hands_never_met"),
    (dict(t_open=1.0, receiver_from=0.5, receiver_load_from=0.9), None),
    # Ends in the receiver's fingers, but it touched the floor after the opening on the way.
    (dict(t_open=1.0, receiver_from=0.5, receiver_load_from=0.9, floor_from=1.2,
          floor_until=1.3), "dropped_by_receiver"),
])
def test_each_failure_has_its_reason(case, reason):
    t, c, g, r, t_open = logs(**case)
    out = judge(t, c, g, r, 2.943, t_open, GRASP)
    assert out["failure_reason"] == reason
    assert out["success"] == (reason is None)


def test_release_checks_look_at_the_instant_of_the_opening():
    # Opened while the receiver's fingers touched but before its wrist carried the load.
    t, c, g, r, t_open = logs(t_open=1.0, receiver_from=0.5, receiver_load_from=1.2)
    out = judge(t, c, g, r, 2.943, t_open, GRASP)
    assert out["released_after_joint_grasp"] and not out["released_after_load_transfer"]
    for k in RECEIVER_FINGERS:
        c[k][t < 1.05] = 2.0  # pressing, but below the grasp threshold
    out = judge(t, c, g, r, 2.943, t_open, GRASP)
    assert not out["released_after_joint_grasp"]


def test_the_opening_is_the_last_departure_from_the_firm_grip():
    """A grip that loosened and closed firmly again did not let go (the giver felt the load
    come back); the opening is the departure after which it never closes again."""
    t = np.arange(0.0, 3.0, 0.01)
    grip = np.ones_like(t)
    assert math.isnan(opening_time(t, grip))  # held throughout
    grip[(t >= 1.2) & (t < 1.3)] = 0.0  # loosened, then gripped again
    assert math.isnan(opening_time(t, grip))
    grip[t >= 2.0] = 0.0
    assert opening_time(t, grip) == pytest.approx(2.0)
    assert math.isnan(opening_time(t, np.zeros_like(t)))  # never held


def test_transfer_time_and_overshoot_of_a_linear_ramp():
    t = np.arange(0, 1.0, 0.001)
    w = 2.0
    g = np.clip(w - (t - 0.2) * (1.2 * w / 0.5), -0.2 * w, w)  # W -> -0.2 W over 0.5 s
    fig = transfer_figures(t, g, w - g, w, t_start=0.1, t_open=0.9)
    assert fig["transfer_time_s"] == pytest.approx(0.8 / 1.2 * 0.5, abs=2e-3)
    assert fig["giver_overshoot_N"] == pytest.approx(0.2 * w, abs=1e-6)
    assert fig["receiver_peak_load_N"] == pytest.approx(1.2 * w, abs=1e-6)
    fig = transfer_figures(t, g, w - g, w, t_start=0.1, t_open=0.5)
    assert fig["giver_overshoot_N"] == pytest.approx(max(0.0, -g[t <= 0.5].min()), abs=1e-6)
    assert transfer_figures(t, np.full_like(t, w), 0 * t, w)["transfer_time_s"] is None
    # A dip that recovers (e.g. the fingers closing) is no transfer; only the final fall
    # before the opening counts, and none without an opening.
    dip = g.copy()
    dip[(t > 0.05) & (t < 0.08)] = 0.0
    assert transfer_figures(t, dip, w - dip, w, t_start=0.0, t_open=0.9)[
        "transfer_time_s"] == pytest.approx(0.8 / 1.2 * 0.5, abs=2e-3)
    assert transfer_figures(t, g, w - g, w, t_start=0.1)["transfer_time_s"] is None


def test_bad_logs_are_rejected():
    t, c, g, r, t_open = logs()
    del c[FLOOR]
    with pytest.raises(HandoverError, match="floor"):
        judge(t, c, g, r, 2.9, t_open, GRASP)
    with pytest.raises(HandoverError, match="weight"):
        transfer_figures(t, g, r, 0.0)
