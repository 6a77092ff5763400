"""The approach as the paper shows it (issue: human-like speed, the three cases' differences).

Every figure is computed by handover_drake.scenario.approach from the simulated logs: the
hands' poses read from the MultibodyPlant, from the start to the joint grasp. The thresholds
are in THRESHOLDS below, one row per preset.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from handover_drake.scenario import load_scenario
from handover_drake.scenario.approach import (
    approach_end,
    count_motions,
    count_peaks,
    final_monotone_fraction,
    hand_approach,
    path_bend,
    path_length,
)
from handover_drake.scenario.simulate import simulate

#: Every DS-driven hand of every preset (the paper's Fig. 9 / Fig. 16 speed profiles).
PER_HAND = {
    "max_peaks": 1,  # one bell
    "min_final_monotone_fraction": 0.95,  # slows down over the last 30 % of its path
    "max_peak_over_rollout": 1.2,  # no faster than the same DS rolled out alone
    "max_time_at_cap": 0.10,  # not flattened by the hand speed limit
    "max_outside_domain": 0.0,  # no state outside the model's domain (GMM 1st pct.)
}

#: Per preset: the hands checked against PER_HAND (a replayed or scripted receiver is a
#: recording or a script, not the policy) with any overrides, and the scene's own checks.
THRESHOLDS = {
    "moving": {"hands": ("giver", "receiver"),
               "min_path_length": 0.30, "path_ratio": (0.5, 2.0)},
    # cases 2-3: the receiver reaches its site on the demonstration's minimum-jerk profile
    # (receiver.site_reach), so only the giver has DS figures (rollout, domain)
    "mixed": {"hands": ("giver", "receiver"), "ds_hands": ("giver",),
              "min_exchange_to_site": 0.05, "bend_exceeds": "fixed"},
    "fixed": {"hands": ("giver", "receiver"), "ds_hands": ("giver",)},
    "light_cuboid": {"hands": ("giver", "receiver")},
    "heavy_cylinder": {"hands": ("giver", "receiver")},
    "unreliable_receiver": {"hands": ("giver", "receiver")},
    "replay_human": {"hands": ("giver",)},
    # Fig. 18: the receiver's hand changes its pose three times, and each change restarts
    # the giver's reach: one speed peak per segment between the changes, the changes
    # counted from the plant's poses of the receiver's hand (its own speed peaks above
    # 0.1 m/s): giver n_peaks <= 1 + receiver n_motions.
    "pose_changes": {"hands": ("giver",), "peaks_per_segment_of": "receiver"},
}
#: The essential ones run by default (the three cases of Table 2), the rest are slow.
DEFAULT_RUN = ("moving", "mixed", "fixed")
#: A receiver at half speed joins the grasp (both fingers press the object) this much later.
MIN_HALF_SPEED_DELAY = 1.3


@functools.cache
def _run(name: str, receiver_speed: float = 1.0):
    s = load_scenario(name)
    s.receiver.speed_scale = receiver_speed
    return simulate(s, duration=min(s.duration, 6.0))


def check_preset(name: str):
    row = THRESHOLDS[name]
    r = _run(name)
    a = r.summary()["approach"]
    assert math.isfinite(r.events["joint_grasp"]), f"{name}: no joint grasp"
    assert a["end_time"] == pytest.approx(r.events["joint_grasp"], abs=0.011)
    for hand in row["hands"]:
        h = a[hand]
        lim = {**PER_HAND, **{k: v for k, v in row.items() if k in PER_HAND}}
        if "peaks_per_segment_of" in row:
            lim["max_peaks"] = 1 + a[row["peaks_per_segment_of"]]["n_motions"]
        assert h["n_peaks"] <= lim["max_peaks"], (name, hand, h)
        assert h["final_monotone_fraction"] >= lim["min_final_monotone_fraction"], (name, hand, h)
        assert h["time_at_cap"] <= lim["max_time_at_cap"], (name, hand, h)
        if hand in row.get("ds_hands", row["hands"]):
            assert h["peak_over_rollout"] <= lim["max_peak_over_rollout"], (name, hand, h)
            assert h["outside_domain"] <= lim["max_outside_domain"], (name, hand, h)
        else:
            assert "outside_domain" not in h, (name, hand, h)  # not DS-driven
    if "min_path_length" in row:
        for hand in ("giver", "receiver"):
            assert a[hand]["path_length"] >= row["min_path_length"], (name, hand, a[hand])
    if "path_ratio" in row:
        lo, hi = row["path_ratio"]
        assert lo <= a["path_ratio"] <= hi, a
    if "bend_exceeds" in row:  # Fig. 7-8: the giver's path bends more in case 2 than 3
        other = _run(row["bend_exceeds"]).summary()["approach"]
        assert a["giver"]["path_bend"] > other["giver"]["path_bend"], (a, other)
    assert a["outside_domain"] == 0.0
    return r, a


@pytest.mark.parametrize("name", [
    n if n in DEFAULT_RUN else pytest.param(n, marks=pytest.mark.slow) for n in THRESHOLDS
])
def test_preset_approach(name):
    r, _ = check_preset(name)
    assert r.success or name == "unreliable_receiver"


def test_case_2_exchange_lies_away_from_the_receivers_site():
    """Fig. 8: in case 2 the giver catches the receiver on its way to its site."""
    a = _run("mixed").summary()["approach"]
    assert a["exchange_to_site"] >= THRESHOLDS["mixed"]["min_exchange_to_site"]


def _grasp_time(r) -> float:
    """When both receiver fingers first pressed the object with the grasp threshold (the
    plant's contact results)."""
    from handover_drake.scenario.builder import CONTACT_GROUPS
    from handover_drake.scenario.outcome import first_grasp_time

    contacts = {g: r.logs["contact_forces"][:, i] for i, g in enumerate(CONTACT_GROUPS)}
    return first_grasp_time(r.logs["t"], contacts, r.scenario.receiver.grip_force_threshold)


@pytest.mark.slow
def test_a_receiver_at_half_speed_joins_the_grasp_later():
    """Issue 17 item 4: the receiver's speed shows in when the grasp happens (from the
    contact results: both receiver fingers pressing the object)."""
    full, half = _run("moving"), _run("moving", 0.5)
    t_full, t_half = _grasp_time(full), _grasp_time(half)
    assert math.isfinite(t_full) and math.isfinite(t_half)
    assert t_half / t_full >= MIN_HALF_SPEED_DELAY, (t_full, t_half)
    assert half.success and full.success


# -- the measures themselves, on known signals ---------------------------------------


def test_path_length_and_bend_of_an_arc():
    theta = np.linspace(0.0, np.pi, 2001)
    r = 0.2
    p = np.stack([r * np.cos(theta), r * np.sin(theta), np.zeros_like(theta)], axis=1)
    assert path_length(p) == pytest.approx(np.pi * r, rel=1e-5)
    assert path_bend(p) == pytest.approx(r, rel=1e-6)
    assert path_bend(np.linspace([0, 0, 0], [1, 0, 0], 50)) == pytest.approx(0.0, abs=1e-12)


def test_peaks_and_final_monotone_fraction():
    t = np.linspace(0.0, 1.0, 101)
    bell = np.sin(np.pi * t) ** 2
    assert count_peaks(bell) == 1
    twin = bell + 0.5 * np.exp(-((t - 0.85) / 0.03) ** 2)
    assert count_peaks(twin) == 2
    # motions: peaks that reach 0.1 m/s (a 0.06 m/s settle of a floating hand is none)
    settle = 0.06 * np.exp(-((t - 0.05) / 0.02) ** 2)
    moves = settle + 0.4 * np.exp(-((t - 0.4) / 0.05) ** 2) + 0.2 * np.exp(-((t - 0.7) / 0.05) ** 2)
    assert count_peaks(moves) == 3 and count_motions(moves) == 2
    p = np.cumsum(bell)[:, None] * np.array([[1e-3, 0.0, 0.0]])
    assert final_monotone_fraction(p, bell) == 1.0
    assert final_monotone_fraction(p, twin) < 0.9


def test_hand_approach_from_a_minimum_jerk_pose_log():
    """A hand moving 0.4 m with a minimum-jerk profile in 1 s: one peak of 1.875 × 0.4 m/s
    at 0.5 s, monotone at the end, at a 0.5 m/s cap for the samples above 0.485 m/s."""
    t = np.arange(0.0, 1.3, 0.01)
    tau = np.clip(t, 0, 1)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    pose = np.zeros((len(t), 7))
    pose[:, 0] = 0.4 * s
    pose[:, 3] = 1.0
    h = hand_approach(t, pose, max_speed=0.5)
    assert h["path_length"] == pytest.approx(0.4, rel=1e-6)
    assert h["peak_speed"] == pytest.approx(0.75, rel=0.01)
    assert h["peak_time"] == pytest.approx(0.5, abs=0.02)
    assert h["n_peaks"] == 1 and h["final_monotone_fraction"] == 1.0
    assert 0.2 < h["time_at_cap"] < 0.5
    assert h["path_bend"] == pytest.approx(0.0, abs=1e-12)
    assert approach_end(t, {"joint_grasp": 0.5}) == 51
    assert approach_end(t, {"joint_grasp": float("nan")}) == len(t)


def test_three_case_figures(tmp_path):
    """Fig. 7-10: one figure per kind with Table 2's three cases as panels, with units."""
    from handover_drake.apps.experiment_figures import TABLE2_CASES, three_case_figures
    from handover_drake.evaluation.figures import save_figure

    figs = three_case_figures([_run(name) for name in TABLE2_CASES])
    assert set(figs) == {"fig7_paths_frames", "fig8_paths", "fig9_speeds",
                         "fig10_wrist_forces"}
    for name, fig in figs.items():
        axes = fig.get_axes()
        assert len(axes) == (6 if name == "fig9_speeds" else 3)
        assert [ax.get_title() for ax in axes[:3]] == [
            "Case 1: moving target", "Case 2: mixed target", "Case 3: fixed target"]
        for ax in axes:
            assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel()  # units
        save_figure(fig, tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    # Fig. 7 draws the hand frames, Fig. 8 does not
    assert len(figs["fig7_paths_frames"].get_axes()[0].collections) > len(
        figs["fig8_paths"].get_axes()[0].collections)


def test_minimum_jerk_site_reach_follows_the_demonstration_law():
    """The receiver's reach of cases 2-3: T = 1.58 s + 1.02 s/m x the distance, the
    reference halfway at T/2 moving at 1.875 x distance / T, a start delay holds it."""
    from pydrake.systems.analysis import Simulator

    from handover_drake.systems.site_reach import MinimumJerkSiteReach

    start = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    site = np.array([0.4, 0.0, 0.0, np.cos(0.25), 0.0, 0.0, np.sin(0.25)])  # 0.5 rad about z
    for scale, clock in ((1.0, 1.0), (1.0, 0.0), (0.5, 1.0)):
        system = MinimumJerkSiteReach(site, period=0.01, speed_scale=scale)
        context = system.CreateDefaultContext()
        system.GetInputPort("hand_pose").FixValue(context, start)
        system.GetInputPort("speed_scale").FixValue(context, [clock])
        sim = Simulator(system, context)
        sim.Initialize()
        T = system.duration(context)
        assert T == pytest.approx((1.58 + 1.02 * 0.4) / scale)
        sim.AdvanceTo(T / 2)
        ref = system.GetOutputPort("reference").Eval(context)
        V = system.GetOutputPort("twist").Eval(context)
        if clock == 0.0:  # held at the start
            np.testing.assert_allclose(ref, start, atol=1e-12)
            np.testing.assert_allclose(V, 0.0, atol=1e-12)
            continue
        assert ref[0] == pytest.approx(0.2, abs=4e-3)  # the clock ticks every 10 ms
        # feed-forward 1.875 d / T plus the pull of 5/s toward the reference
        assert V[0] == pytest.approx(1.875 * 0.4 / T + 5.0 * ref[0], rel=0.02)
        assert V[5] == pytest.approx(1.875 * 0.5 / T + 5.0 * 0.25, rel=0.02)
