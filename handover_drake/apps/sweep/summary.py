"""A sweep's ``summary.json``: outcome counts, every outcome's rate with its 95 % Wilson
interval (overall, per fault kind and over the episodes whose receiver cooperates),
release-time statistics and the run's speed."""

from __future__ import annotations

import math

import numpy as np

from handover_drake.apps.sweep.draws import COOPERATIVE_FAULTS
from handover_drake.apps.sweep.episodes import OUTCOMES
from handover_drake.evaluation.statistics import CONFIDENCE, CONFIDENCE_METHOD, rate_with_interval

#: The rates of ``summary.json``'s ``rates``: each outcome of :data:`OUTCOMES` (``dropped``
#: is there called ``dropped_by_giver``), ``success`` (the episode's ``success`` column)
#: and ``dropped`` (the object fell, whoever held it last).
RATE_NAMES = ("success", "handed_over", "kept", "dropped", "dropped_by_giver",
              "dropped_by_receiver", "released_early", "incomplete", "error")


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _truth(value) -> bool:
    return str(value).lower() in ("true", "1")


def _outcome_counts(rows: list[dict]) -> dict[str, int]:
    """How many of ``rows`` had each of :data:`OUTCOMES` (an unknown one counts as error)."""
    counts = dict.fromkeys(OUTCOMES, 0)
    for row in rows:
        counts[row["outcome"] if row["outcome"] in OUTCOMES else "error"] += 1
    return counts


def outcome_rates(rows: list[dict]) -> dict:
    """Each of :data:`RATE_NAMES` over ``rows``: count, of, rate and its 95 % Wilson
    interval ``ci95`` (:func:`~handover_drake.evaluation.statistics.rate_with_interval`)."""
    counts = _outcome_counts(rows)
    counts["dropped_by_giver"] = counts.pop("dropped")
    counts["success"] = sum(_truth(r["success"]) for r in rows)
    counts["dropped"] = sum(_truth(r["dropped"]) for r in rows)
    return {k: rate_with_interval(counts[k], len(rows)) for k in RATE_NAMES}


def _release_statistics(rows: list[dict]) -> dict | None:
    release = np.array([_number(r["release_time"]) for r in rows])
    release = release[np.isfinite(release)]
    if not release.size:
        return None
    return {"count": int(release.size), "mean": float(release.mean()),
            "std": float(release.std()), "min": float(release.min()),
            "median": float(np.median(release)), "p95": float(np.percentile(release, 95)),
            "max": float(release.max())}


def summarize(rows: list[dict], requested: int, new_episodes: int, wall_s: float,
              **extra) -> dict:
    """The ``summary.json`` of a sweep's rows."""
    n = len(rows)
    outcomes = _outcome_counts(rows)
    rates = outcome_rates(rows)
    successes = rates["success"]["count"]
    by_fault: dict[str, dict] = {}
    for fault in dict.fromkeys(r["fault"] for r in rows):  # in order of first appearance
        fault_rates = outcome_rates([r for r in rows if r["fault"] == fault])
        by_fault[fault] = {"episodes": fault_rates["success"]["of"],
                           "success": fault_rates["success"]["count"],
                           "dropped": fault_rates["dropped"]["count"], "rates": fault_rates}
    return {
        "episodes": n,
        "episodes_requested": int(requested),
        "complete": set(range(int(requested))) <= {int(r["episode"]) for r in rows},
        "success_count": successes,
        "success_rate": successes / n if n else None,
        "drop_count": rates["dropped"]["count"],
        "giver_drop_count": outcomes["dropped"],
        "released_early_count": outcomes["released_early"],
        "error_count": outcomes["error"],
        "outcomes": outcomes,
        "rates": rates,
        "confidence": {"level": CONFIDENCE, "method": CONFIDENCE_METHOD},
        "release_time_s": _release_statistics(rows),
        "by_fault": dict(sorted(by_fault.items())),
        "cooperative_faults": list(COOPERATIVE_FAULTS),
        "cooperative": outcome_rates([r for r in rows if r["fault"] in COOPERATIVE_FAULTS]),
        "episodes_this_run": int(new_episodes),
        "wall_s_this_run": round(wall_s, 3),
        "episodes_per_second": round(new_episodes / wall_s, 4) if wall_s > 0 else None,
        **extra,
    }
