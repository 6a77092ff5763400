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
    "mixed": {"hands": ("giver", "receiver"),
              "min_exchange_to_site": 0.05, "bend_exceeds": "fixed"},
    "fixed": {"hands": ("giver", "receiver")},
    "light_cuboid": {"hands": ("giver", "receiver")},
    "heavy_cylinder": {"hands": ("giver", "receiver")},
    "unreliable_receiver": {"hands": ("giver", "receiver")},
    "replay_human": {"hands": ("giver",)},
    # Fig. 18: the receiver's hand jumps three times; the giver follows each of its four
    # poses, and re-accelerates once more after the last (README, 'The approach').
    "pose_changes": {"hands": ("giver",), "max_peaks": 5},
}
#: The essential ones run by default (the three cases of Table 2), the rest are slow.
DEFAULT_RUN = ("moving", "mixed", "fixed")
#: A receiver at half speed joins the grasp (closes on the object) this much later.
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
        assert h["n_peaks"] <= lim["max_peaks"], (name, hand, h)
        assert h["final_monotone_fraction"] >= lim["min_final_monotone_fraction"], (name, hand, h)
        assert h["peak_over_rollout"] <= lim["max_peak_over_rollout"], (name, hand, h)
        assert h["time_at_cap"] <= lim["max_time_at_cap"], (name, hand, h)
        assert h["outside_domain"] <= lim["max_outside_domain"], (name, hand, h)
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


@pytest.mark.xfail(strict=True, reason="measured 3.7 cm: the receiver is 93 % of the way to its "
                   "site when the giver reaches it (README, 'The approach')")
def test_case_2_exchange_lies_away_from_the_receivers_site():
    """Fig. 8: in case 2 the giver catches the receiver on its way to its site."""
    a = _run("mixed").summary()["approach"]
    assert a["exchange_to_site"] >= THRESHOLDS["mixed"]["min_exchange_to_site"]


@pytest.mark.slow
def test_a_receiver_at_half_speed_joins_the_grasp_later():
    full, half = _run("moving"), _run("moving", 0.5)
    ratio = half.events["receiver_close"] / full.events["receiver_close"]
    assert ratio >= MIN_HALF_SPEED_DELAY
    assert half.events["joint_grasp"] > full.events["joint_grasp"]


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
    from handover_drake.apps.experiments import TABLE2_CASES, three_case_figures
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
