"""Confidence intervals for rates counted over episodes (sweeps, fault tests).

A sweep counts how often an outcome happened in ``n`` independent episodes; the
rate ``k / n`` alone hides how little 0 of 20 says compared with 0 of 2,000. Each rate
is reported with its Wilson score interval (E. B. Wilson, "Probable inference, the law
of succession, and statistical inference", J. Am. Stat. Assoc. 22:209–212, 1927),
which, unlike the normal-approximation ("Wald") interval, stays inside [0, 1] and does
not collapse to a point at 0 of n or n of n (R. G. Newcombe, "Two-sided confidence
intervals for the single proportion: comparison of seven methods", Statistics in
Medicine 17:857–872, 1998, method 3). The interval is SciPy's
``binomtest(k, n).proportion_ci(method="wilson")``.
"""

from __future__ import annotations

from scipy.stats import binomtest

#: Confidence level of every interval in a sweep summary.
CONFIDENCE = 0.95

#: How the intervals are computed, as written into summaries.
CONFIDENCE_METHOD = "Wilson score interval (scipy.stats.binomtest(k, n).proportion_ci)"


def wilson_interval(count: int, n: int, confidence: float = CONFIDENCE):
    """The Wilson score interval ``(low, high)`` of the rate ``count / n``.

    ``None`` for ``n == 0`` (no episodes: no rate). Raises ``ValueError`` for a count
    outside ``0..n`` or a confidence outside (0, 1).
    """
    count, n = int(count), int(n)
    if n < 0 or not 0 <= count <= max(n, 0):
        raise ValueError(f"a rate needs 0 <= count <= n; got count {count} of n {n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1); got {confidence}")
    if n == 0:
        return None
    ci = binomtest(count, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def rate_with_interval(count: int, n: int) -> dict:
    """``{"count", "of", "rate", "ci95"}``: the rate ``count / n`` and its 95 % Wilson
    interval ``[low, high]`` (``rate`` and ``ci95`` are ``None`` when ``n == 0``)."""
    ci = wilson_interval(count, n)
    return {"count": int(count), "of": int(n), "rate": count / n if n else None,
            "ci95": None if ci is None else [ci[0], ci[1]]}


def format_rate(count: int, n: int) -> str:
    """``"173 of 200 (86.5 %, 95 % CI 81.1–90.5 %)"`` for tables and printed summaries."""
    if n == 0:
        return "0 of 0"
    low, high = wilson_interval(count, n)
    return (f"{count} of {n} ({100 * count / n:.1f} %, 95 % CI "
            f"{100 * low:.1f}–{100 * high:.1f} %)")
