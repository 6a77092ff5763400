"""The figures that compare giver policies on the same scenes, and their paired tests.

Per run (:func:`run_metrics`), from a simulation's summary (``summary.json``: ``success``,
``outcome``, ``events`` and the ``approach`` block of ``scenario/approach.py``) and its
logged giver poses, over the approach (from t = 0 to the joint grasp, the rule of
:func:`approach_samples`):

- ``time_to_joint_grasp`` (s): ``events["joint_grasp"]``;
- ``path_length`` (m), ``peak_speed`` (m/s), ``n_peaks``: the approach block's giver figures;
- ``integrated_squared_jerk`` (m²/s⁵): ``∫ ‖d³p/dt³‖² dt`` (:func:`integrated_squared_jerk`)
  and ``dimensionless_jerk``: that times ``D⁵ / L²`` (duration ``D``, path length ``L``;
  720 for a straight minimum-jerk reach, Hogan and Sternad 2009);
- ``dtw_to_human_cm``: the mean distance (cm) along the DTW alignment of the giver's path
  with the recorded human giver's of the same handover (:func:`path_dtw_cm`), when given;
- ``transfer_time`` (s), ``overshoot`` (N): the outcome's ``transfer_time_s`` and
  ``giver_overshoot_N``.

Per policy (:func:`compare_policies`): the hand-over rate with its 95 % Wilson interval, the
failure reasons counted, each figure's median over the runs where it exists, and, against a
reference policy on the scenes both ran, the exact McNemar test of the paired outcomes
(:func:`mcnemar_exact`) and the Wilcoxon signed-rank test of each paired figure
(:func:`wilcoxon_signed_rank`).
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
from scipy.integrate import simpson
from scipy.signal import savgol_filter
from scipy.spatial.distance import cdist
from scipy.stats import binomtest, wilcoxon

from handover_drake.errors import HandoverError
from handover_drake.evaluation.dtw import align_cost_matrix
from handover_drake.evaluation.statistics import rate_with_interval

#: The per-run figures, in table order (names of :func:`run_metrics`' keys).
METRICS = ("time_to_joint_grasp", "path_length", "peak_speed", "n_peaks",
           "integrated_squared_jerk", "dimensionless_jerk", "dtw_to_human_cm",
           "transfer_time", "overshoot")

#: The jerk's Savitzky-Golay derivative: a quintic fitted over this window (s), so a
#: minimum-jerk (quintic) segment is differentiated exactly.
JERK_WINDOW = 0.11
JERK_POLYORDER = 5


def approach_samples(t, joint_grasp_time) -> int:
    """How many logged samples the approach has: up to and including the first sample at
    or after the joint grasp (all of them without one); the rule of
    :func:`handover_drake.scenario.approach.approach_end`."""
    t = np.asarray(t, float)
    if joint_grasp_time is None or not math.isfinite(joint_grasp_time):
        return len(t)
    return int(min(len(t), np.searchsorted(t, joint_grasp_time - 1e-9) + 1))


def integrated_squared_jerk(t, p) -> float:
    """``∫ ‖d³p/dt³‖² dt`` (m²/s⁵) of a path ``p (T, 3)`` sampled uniformly at ``t``.

    The jerk is the third derivative of a local quintic fit (Savitzky-Golay,
    :data:`JERK_WINDOW`), integrated by Simpson's rule. NaN for a path shorter than the
    window.
    """
    t, p = np.asarray(t, float), np.asarray(p, float)
    if len(t) != len(p) or p.ndim != 2:
        raise HandoverError(f"a path needs one time per sample; got {len(t)} times and "
                            f"positions of shape {p.shape}")
    if len(t) < 2:
        return math.nan
    dt = np.diff(t)
    step = float(np.median(dt))
    if not (step > 0 and np.allclose(dt, step, rtol=1e-6, atol=1e-9)):
        raise HandoverError("the jerk needs uniformly sampled positions (a simulation log)")
    window = max(JERK_POLYORDER + 2, round(JERK_WINDOW / step) | 1)  # odd, > polyorder
    if len(t) < window:
        return math.nan
    jerk = savgol_filter(p, window, JERK_POLYORDER, deriv=3, delta=step, axis=0,
                         mode="interp")
    return float(simpson(np.sum(jerk**2, axis=1), x=t))


def dimensionless_jerk(squared_jerk: float, duration: float, path: float) -> float:
    """``∫ ‖j‖² dt · D⁵ / L²`` (unitless): the jerk of a reach independent of its size and
    duration (720 for a straight minimum-jerk reach). NaN without motion."""
    if not (duration > 0 and path > 0) or not math.isfinite(squared_jerk):
        return math.nan
    return float(squared_jerk * duration**5 / path**2)


def path_dtw_cm(p, p_human, anchor: str = "end") -> float:
    """Mean distance (cm) along the DTW alignment of two paths ``(N, 3)`` and ``(M, 3)`` (m).

    ``anchor``: ``"end"`` shifts the human path so that it ends where ``p`` ends (the
    exchange), ``"start"`` so that it starts where ``p`` starts, ``"none"`` compares them
    where they are. The local cost is the Euclidean distance; the alignment is
    :func:`~handover_drake.evaluation.dtw.align_cost_matrix` (dtw-python, symmetric2).
    """
    p, q = np.asarray(p, float), np.asarray(p_human, float)
    for name, a in (("giver path", p), ("human path", q)):
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 1 or not np.all(np.isfinite(a)):
            raise HandoverError(f"the {name} must be finite positions of shape (N, 3); "
                                f"got shape {a.shape}")
    if anchor == "end":
        q = q + (p[-1] - q[-1])
    elif anchor == "start":
        q = q + (p[0] - q[0])
    elif anchor != "none":
        raise HandoverError(f"anchor must be 'end', 'start' or 'none'; got {anchor!r}")
    return 100.0 * align_cost_matrix(cdist(p, q)).cost


def run_metrics(summary: dict, t, giver_pose, human_giver_path=None,
                anchor: str = "end") -> dict:
    """The comparison figures of one run (module docstring) from its ``summary`` and its
    logged giver poses ``(T, 7)`` at ``t``; ``human_giver_path`` ``(M, 3)``, the recorded
    human giver's approach, in the world frame of the run."""
    events = summary.get("events") or {}
    outcome = summary.get("outcome") or {}
    giver = (summary.get("approach") or {}).get("giver") or {}
    jg = events.get("joint_grasp")
    t, pose = np.asarray(t, float), np.asarray(giver_pose, float)
    n = approach_samples(t, jg)
    p = pose[:n, :3]
    jerk = integrated_squared_jerk(t[:n], p) if n else math.nan
    path = giver.get("path_length", math.nan)
    duration = float(t[n - 1] - t[0]) if n else math.nan
    dtw = math.nan
    if human_giver_path is not None and n:
        dtw = path_dtw_cm(p, human_giver_path, anchor)
    return {
        "success": bool(summary.get("success", False)),
        "failure_reason": outcome.get("failure_reason"),
        "time_to_joint_grasp": _number(jg),
        "path_length": _number(path),
        "peak_speed": _number(giver.get("peak_speed")),
        "n_peaks": _number(giver.get("n_peaks")),
        "integrated_squared_jerk": jerk,
        "dimensionless_jerk": dimensionless_jerk(jerk, duration, _number(path)),
        "dtw_to_human_cm": dtw,
        "transfer_time": _number(outcome.get("transfer_time_s")),
        "overshoot": _number(outcome.get("giver_overshoot_N")),
    }


def _number(x) -> float:
    return math.nan if x is None else float(x)


# -- paired tests --------------------------------------------------------------------------


def mcnemar_exact(a, b) -> dict:
    """The exact McNemar test of paired binary outcomes ``a``, ``b`` (one pair per scene).

    ``a_only`` scenes succeeded with ``a`` alone, ``b_only`` with ``b`` alone; under the null
    hypothesis of equal rates each discordant pair is a fair coin, so ``p_value`` is the
    two-sided binomial test of ``a_only`` of ``a_only + b_only`` at ½ (1 without
    discordant pairs).
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape or a.ndim != 1:
        raise HandoverError(f"paired outcomes need two equal-length lists; got {a.shape} "
                            f"and {b.shape}")
    a_only, b_only = int(np.sum(a & ~b)), int(np.sum(~a & b))
    n = a_only + b_only
    p = 1.0 if n == 0 else float(binomtest(a_only, n, 0.5).pvalue)
    return {"n_pairs": int(a.size), "a_only": a_only, "b_only": b_only, "p_value": p}


def wilcoxon_signed_rank(x, y) -> dict:
    """The Wilcoxon signed-rank test of paired figures ``x``, ``y`` (scipy, two-sided).

    Pairs where either is NaN are left out (a run without a joint grasp has no time to
    it); ``n_pairs`` is how many remain, ``median_difference`` the median of ``x − y``.
    ``p_value`` is None with no non-zero difference (nothing to test), else scipy's
    (exact for small samples without ties).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise HandoverError(f"paired figures need two equal-length lists; got {x.shape} and "
                            f"{y.shape}")
    keep = np.isfinite(x) & np.isfinite(y)
    d = x[keep] - y[keep]
    out = {"n_pairs": int(keep.sum()),
           "median_difference": float(np.median(d)) if d.size else None,
           "statistic": None, "p_value": None}
    if np.any(d != 0.0):
        result = wilcoxon(d, zero_method="wilcox", alternative="two-sided")
        out.update(statistic=float(result.statistic), p_value=float(result.pvalue))
    return out


# -- the comparison table ------------------------------------------------------------------


def policy_summary(runs: list[dict]) -> dict:
    """One policy's runs (:func:`run_metrics` dicts): its hand-over rate with the 95 %
    Wilson interval, the failure reasons counted, and per figure the median and the number
    of runs that have it."""
    successes = sum(bool(r["success"]) for r in runs)
    reasons = Counter(r.get("failure_reason") or "unknown"
                      for r in runs if not r["success"])
    figures = {}
    for name in METRICS:
        values = np.array([r.get(name, math.nan) for r in runs], float)
        values = values[np.isfinite(values)]
        figures[name] = {"median": float(np.median(values)) if values.size else None,
                         "n": int(values.size)}
    return {"runs": len(runs), "handover_rate": rate_with_interval(successes, len(runs)),
            "failure_reasons": dict(sorted(reasons.items())), "figures": figures}


def paired_tests(runs: list[dict], reference: list[dict]) -> dict:
    """The paired tests of ``runs`` against ``reference`` on the scenes both have (every run
    dict carries a ``scene`` key): McNemar of the outcomes, Wilcoxon of each figure."""
    ours = _by_scene(runs)
    theirs = _by_scene(reference)
    scenes = [s for s in ours if s in theirs]
    a = [ours[s] for s in scenes]
    b = [theirs[s] for s in scenes]
    out = {"scenes": len(scenes),
           "outcome": mcnemar_exact([r["success"] for r in a], [r["success"] for r in b])}
    for name in METRICS:
        out[name] = wilcoxon_signed_rank([r.get(name, math.nan) for r in a],
                                         [r.get(name, math.nan) for r in b])
    return out


def _by_scene(runs: list[dict]) -> dict:
    out = {}
    for r in runs:
        if "scene" not in r:
            raise HandoverError("each run of a paired comparison needs a 'scene' key")
        if r["scene"] in out:
            raise HandoverError(f"scene {r['scene']!r} appears twice for one policy")
        out[r["scene"]] = r
    return out


def compare_policies(runs_by_policy: dict, reference: str = "pose_ds") -> dict:
    """The comparison of several policies on the same scenes: per policy its
    :func:`policy_summary` and, for every policy but ``reference``, its
    :func:`paired_tests` against the reference."""
    if reference not in runs_by_policy:
        raise HandoverError(f"the reference policy {reference!r} has no runs; policies: "
                            f"{sorted(runs_by_policy)}")
    out = {}
    for policy, runs in runs_by_policy.items():
        entry = policy_summary(list(runs))
        if policy != reference:
            entry["against_" + reference] = paired_tests(list(runs),
                                                         list(runs_by_policy[reference]))
        out[policy] = entry
    return out
