"""Wilson score intervals of episode rates, against published values and the closed form."""

from __future__ import annotations

import math

import pytest

from handover_drake.evaluation.statistics import format_rate, rate_with_interval, wilson_interval

Z = 1.959963984540054  # the 97.5 % quantile of the standard normal


@pytest.mark.parametrize(
    "count, n, low, high",
    [  # Newcombe, Statistics in Medicine 17:857-872 (1998), Table I, method 3 (Wilson score)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0000, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_matches_newcombes_table(count, n, low, high):
    lo, hi = wilson_interval(count, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


def _wilson_formula(k, n, z=Z):
    """Wilson (1927): (p + z²/2n ± z √(p(1-p)/n + z²/4n²)) / (1 + z²/n)."""
    p = k / n
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


@pytest.mark.parametrize("count, n", [(3, 7), (173, 200), (9, 200), (1, 1), (50, 100)])
def test_wilson_interval_is_the_closed_form(count, n):
    assert wilson_interval(count, n) == pytest.approx(_wilson_formula(count, n), abs=1e-12)


@pytest.mark.parametrize("n", [1, 5, 20, 200, 2000])
def test_none_and_all_of_n_keep_a_width_and_stay_in_the_unit_interval(n):
    lo, hi = wilson_interval(0, n)  # 0 of n: [0, z²/(n + z²)], not the Wald interval's [0, 0]
    assert lo == pytest.approx(0.0, abs=1e-15) and hi == pytest.approx(Z * Z / (n + Z * Z))
    lo, hi = wilson_interval(n, n)  # n of n: the mirror image
    assert lo == pytest.approx(n / (n + Z * Z)) and hi == pytest.approx(1.0, abs=1e-15)
    assert 0.0 < Z * Z / (n + Z * Z) < 1.0


def test_interval_is_symmetric_in_success_and_failure_and_narrows_with_n():
    for k, n in [(2, 9), (30, 41), (0, 12)]:
        lo, hi = wilson_interval(k, n)
        lo2, hi2 = wilson_interval(n - k, n)
        assert lo == pytest.approx(1 - hi2) and hi == pytest.approx(1 - lo2)
        assert lo <= k / n <= hi
    widths = [float.__sub__(*reversed(wilson_interval(n // 10, n))) for n in (10, 100, 1000)]
    assert widths[0] > widths[1] > widths[2] > 0


def test_no_episodes_and_bad_counts():
    assert wilson_interval(0, 0) is None
    assert rate_with_interval(0, 0) == {"count": 0, "of": 0, "rate": None, "ci95": None}
    for k, n in [(5, 4), (-1, 3), (0, -2)]:
        with pytest.raises(ValueError, match="0 <= count <= n"):
            wilson_interval(k, n)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, confidence=95)


def test_rate_record_and_text():
    r = rate_with_interval(173, 200)
    assert r["count"] == 173 and r["of"] == 200 and r["rate"] == pytest.approx(0.865)
    assert r["ci95"] == pytest.approx(list(_wilson_formula(173, 200)))
    assert format_rate(173, 200) == "173 of 200 (86.5 %, 95 % CI 81.1–90.6 %)"
    assert format_rate(0, 200) == "0 of 200 (0.0 %, 95 % CI 0.0–1.9 %)"
