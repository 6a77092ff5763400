"""The policy comparison's figures and statistics, on synthetic cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handover_drake import geometry as geo
from handover_drake.errors import HandoverError
from handover_drake.evaluation.comparison import (
    METRICS,
    approach_samples,
    compare_policies,
    dimensionless_jerk,
    integrated_squared_jerk,
    mcnemar_exact,
    path_dtw_cm,
    run_metrics,
    wilcoxon_signed_rank,
)
from handover_drake.scenario.approach import approach_end

DELTA = np.array([0.3, -0.2, 0.25])  # a reach, m (0.44 m)


def minimum_jerk_reach(T: float, dt: float = 0.01, still: float = 0.0):
    """A straight minimum-jerk reach over DELTA lasting T, sampled every dt, with ``still``
    seconds at rest after it."""
    t = np.arange(0.0, T + still + 0.5 * dt, dt)
    return t, geo.minimum_jerk(t / T)[:, None] * DELTA


def test_the_squared_jerk_of_a_minimum_jerk_reach_is_720_d2_over_t5():
    """∫ j² dt = 720 ‖Δ‖² / T⁵ for a minimum-jerk reach: the quintic fit differentiates the
    quintic exactly and Simpson's rule integrates the quartic j² to 1e-6 (relative) at
    10 ms."""
    for T in (1.0, 1.6):
        t, p = minimum_jerk_reach(T)
        expected = 720.0 * float(DELTA @ DELTA) / T**5
        assert integrated_squared_jerk(t, p) == pytest.approx(expected, rel=1e-6)
        L = float(np.linalg.norm(DELTA))
        assert dimensionless_jerk(integrated_squared_jerk(t, p), T, L) == pytest.approx(
            720.0, rel=1e-6)


def test_a_faster_and_a_wavier_reach_have_more_jerk():
    t, p = minimum_jerk_reach(1.5)
    slow = integrated_squared_jerk(t, p)
    t2, p2 = minimum_jerk_reach(0.75)
    assert integrated_squared_jerk(t2, p2) == pytest.approx(32.0 * slow, rel=1e-5)  # T⁻⁵
    wavy = p + 0.005 * np.sin(2 * np.pi * 3.0 * t)[:, None] * np.array([0.0, 0.0, 1.0])
    assert integrated_squared_jerk(t, wavy) > 10.0 * slow


def test_the_jerk_needs_a_uniform_log():
    t, p = minimum_jerk_reach(1.0)
    t[5] += 0.003
    with pytest.raises(HandoverError, match="uniformly sampled"):
        integrated_squared_jerk(t, p)
    assert math.isnan(integrated_squared_jerk(t[:5] * 0 + np.arange(5) * 0.01, p[:5]))


def sideways(distance: float) -> np.ndarray:
    """A shift of ``distance`` (m) perpendicular to DELTA."""
    side = np.cross(DELTA, [0.0, 0.0, 1.0])
    return distance * side / np.linalg.norm(side)


def test_the_dtw_distance_of_a_path_shifted_sideways_is_the_shift():
    """A straight path and its copy 3 cm to the side: every pair of samples is at least
    3 cm apart and the matched ones exactly that, so the mean distance is 3 cm (to 1e-9 cm);
    anchored at either end it is the same path (0). Sampled at another rate, the matched
    samples also lie up to half a sample's travel along the path from each other (under
    0.05 cm more here)."""
    _, p = minimum_jerk_reach(1.2)
    side = sideways(0.03)
    _, q = minimum_jerk_reach(1.2, dt=0.012)
    assert path_dtw_cm(p, q + side, anchor="none") == pytest.approx(3.0, abs=0.05)
    # the same samples shifted: exactly the shift
    assert path_dtw_cm(p, p + side, anchor="none") == pytest.approx(3.0, abs=1e-9)
    assert path_dtw_cm(p, p + side, anchor="end") == pytest.approx(0.0, abs=1e-9)
    assert path_dtw_cm(p, p + side, anchor="start") == pytest.approx(0.0, abs=1e-9)
    # a human path that is only the reach's second half, 3 cm to the side: anchored at its
    # end it is that half itself, anchored at its start that half moved to start at p[0]
    half = p[len(p) // 2:]
    assert path_dtw_cm(p, half + side, anchor="end") == pytest.approx(
        path_dtw_cm(p, half, anchor="none"), abs=1e-9)
    assert path_dtw_cm(p, half + side, anchor="start") == pytest.approx(
        path_dtw_cm(p, half - half[0], anchor="none"), abs=1e-9)
    assert abs(path_dtw_cm(p, half, "end") - path_dtw_cm(p, half, "start")) > 1.0
    with pytest.raises(HandoverError, match="anchor"):
        path_dtw_cm(p, q, anchor="middle")
    with pytest.raises(HandoverError, match="human path"):
        path_dtw_cm(p, q[:, :2])


def test_the_approach_cut_is_the_approach_summarys():
    t = np.arange(0.0, 3.0, 0.01)
    for jg in (None, math.nan, 0.0, 1.234, 1.23, 2.995, 5.0):
        assert approach_samples(t, jg) == approach_end(t, {"joint_grasp": jg})


def test_run_metrics_read_the_summary_and_the_log():
    t, p = minimum_jerk_reach(1.0, still=1.0)
    pose = np.hstack([p, np.tile([1.0, 0, 0, 0], (len(t), 1))])
    summary = {"success": True, "events": {"joint_grasp": 1.0},
               "outcome": {"failure_reason": None, "transfer_time_s": 0.25,
                           "giver_overshoot_N": 0.6},
               "approach": {"giver": {"path_length": 0.44, "peak_speed": 0.8, "n_peaks": 1}}}
    m = run_metrics(summary, t, pose, human_giver_path=p[:101] + sideways(0.02),
                    anchor="none")
    assert set(METRICS) <= set(m)
    assert (m["time_to_joint_grasp"], m["path_length"], m["peak_speed"], m["n_peaks"],
            m["transfer_time"], m["overshoot"]) == (1.0, 0.44, 0.8, 1.0, 0.25, 0.6)
    # the approach only (t ≤ 1 s: the reach itself); the still second after it is left out
    assert m["integrated_squared_jerk"] == pytest.approx(720.0 * DELTA @ DELTA, rel=1e-6)
    assert m["dtw_to_human_cm"] == pytest.approx(2.0, rel=1e-9)  # the shift, as above
    failed = run_metrics({"success": False, "events": {"joint_grasp": None},
                          "outcome": {"failure_reason": "hands_never_met"}}, t, pose)
    assert math.isnan(failed["time_to_joint_grasp"]) and math.isnan(failed["dtw_to_human_cm"])
    assert failed["failure_reason"] == "hands_never_met"


def test_the_exact_mcnemar_test_of_paired_outcomes():
    # 10 scenes where only a succeeds, none where only b does: p = 2 · 2^-10
    a = [True] * 15 + [False] * 5
    b = [True] * 5 + [False] * 15
    r = mcnemar_exact(a, b)
    assert (r["a_only"], r["b_only"], r["n_pairs"]) == (10, 0, 20)
    assert r["p_value"] == pytest.approx(2.0 / 2**10, rel=1e-12)
    # 3 against 3 discordant pairs: p = 1; no discordant pair at all: p = 1
    assert mcnemar_exact([1, 1, 1, 0, 0, 0], [0, 0, 0, 1, 1, 1])["p_value"] == pytest.approx(1.0)
    assert mcnemar_exact([1, 0], [1, 0])["p_value"] == 1.0
    with pytest.raises(HandoverError, match="equal-length"):
        mcnemar_exact([1, 0], [1])


def test_the_wilcoxon_signed_rank_test_of_paired_figures():
    """Ten pairs all higher in x by distinct amounts: the exact two-sided p is 2 / 2^10;
    pairs with a NaN are left out."""
    y = np.arange(10.0)
    x = y + np.arange(1.0, 11.0) / 10.0
    r = wilcoxon_signed_rank(np.r_[x, np.nan, 1.0], np.r_[y, 3.0, np.nan])
    assert r["n_pairs"] == 10
    assert r["p_value"] == pytest.approx(2.0 / 2**10, rel=1e-9)
    assert r["median_difference"] == pytest.approx(0.55)
    same = wilcoxon_signed_rank([1.0, 2.0], [1.0, 2.0])
    assert same["p_value"] is None and same["median_difference"] == 0.0


def _runs(successes, times, scene_prefix="s"):
    return [{"scene": f"{scene_prefix}{i}", "success": bool(s),
             "failure_reason": None if s else "hands_never_met",
             "time_to_joint_grasp": t, **{m: math.nan for m in METRICS
                                         if m != "time_to_joint_grasp"}}
            for i, (s, t) in enumerate(zip(successes, times, strict=True))]


def test_compare_policies_on_a_synthetic_case_with_a_known_answer():
    """Twelve scenes: the reference hands over in all of them, the rival in 9 (the 3 others:
    its hands never met), and is 0.5 s slower in each of those 9. Rates 12/12 and 9/12
    with their Wilson intervals, McNemar p = 2 · 2^-3 = 0.25, Wilcoxon on the 9 paired
    times p = 2 / 2^9 (all of one sign) once the rival's times differ by distinct amounts."""
    ref_times = np.linspace(1.0, 2.1, 12)
    rival_times = ref_times + 0.5 + 0.01 * np.arange(12)
    rival_ok = [True] * 9 + [False] * 3
    rival_times[9:] = math.nan
    table = compare_policies({"pose_ds": _runs([True] * 12, ref_times),
                              "dmp": _runs(rival_ok, rival_times)})
    ref, rival = table["pose_ds"], table["dmp"]
    assert ref["handover_rate"]["rate"] == 1.0 and "against_pose_ds" not in ref
    assert rival["handover_rate"]["count"] == 9 and rival["handover_rate"]["of"] == 12
    low, high = rival["handover_rate"]["ci95"]
    assert low < 0.75 < high and high < 1.0  # Wilson: not the degenerate Wald interval
    assert rival["failure_reasons"] == {"hands_never_met": 3}
    assert rival["figures"]["time_to_joint_grasp"]["n"] == 9
    assert rival["figures"]["time_to_joint_grasp"]["median"] == pytest.approx(
        np.median(rival_times[:9]))
    paired = rival["against_pose_ds"]
    assert paired["scenes"] == 12
    assert paired["outcome"]["p_value"] == pytest.approx(0.25)
    assert paired["time_to_joint_grasp"]["n_pairs"] == 9
    assert paired["time_to_joint_grasp"]["p_value"] == pytest.approx(2.0 / 2**9, rel=1e-9)
    assert paired["path_length"]["n_pairs"] == 0 and paired["path_length"]["p_value"] is None


def test_compare_policies_pairs_by_scene_and_refuses_what_it_cannot_pair():
    ref = _runs([True, False, True], [1.0, math.nan, 2.0])
    rival = _runs([False, True], [math.nan, 1.5])[::-1]  # other order, one scene fewer
    paired = compare_policies({"pose_ds": ref, "dmp": rival})["dmp"]["against_pose_ds"]
    assert paired["scenes"] == 2
    # s0: only the reference handed over; s1: only the rival
    assert (paired["outcome"]["a_only"], paired["outcome"]["b_only"]) == (1, 1)
    with pytest.raises(HandoverError, match="reference policy 'pose_ds' has no runs"):
        compare_policies({"dmp": rival})
    with pytest.raises(HandoverError, match="appears twice"):
        compare_policies({"pose_ds": ref + ref[:1], "dmp": rival})
    with pytest.raises(HandoverError, match="'scene' key"):
        compare_policies({"pose_ds": [{"success": True}], "dmp": rival})
