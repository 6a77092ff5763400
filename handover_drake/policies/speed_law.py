"""How long a reach over a distance takes, fitted to the demonstrations: ``T = a + b · d``.

The rival policies that run on a clock (the DMP's temporal scaling, the minimum-jerk
reach's time of arrival) take their durations from the same demonstrations the pose DS
is learned from. Per demonstration, ``d`` is the straight distance from its start to its
target and ``T`` the duration of a straight minimum-jerk reach over ``d`` with the
demonstration's peak speed: a minimum-jerk profile peaks at ``15/8 · d / T``
(:data:`MINIMUM_JERK_PEAK_FACTOR`), so ``T = 15/8 · d / v_peak``. The peak speed is
read from the filtered finite-difference speed
(:func:`handover_drake.data.preprocessing.hand_speed`), which does not depend on where
the still start and end were trimmed, unlike the demonstration's duration.
``a`` and ``b`` are the least-squares line through the ``(d, T)`` pairs (the form of the
project's KTH laws, :data:`handover_drake.data.synthetic.KTH_DURATION_LAW`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handover_drake.data.preprocessing import demonstration_state, hand_speed
from handover_drake.errors import DataError

#: Peak of the minimum-jerk rate ds/dτ = 30 τ² (1 − τ)² (at τ = ½): 15/8.
MINIMUM_JERK_PEAK_FACTOR = 15.0 / 8.0


@dataclass(frozen=True)
class SpeedLaw:
    """``T = intercept + slope · d`` (s, s/m): a reach's duration over the distance ``d`` (m)."""

    intercept: float
    slope: float

    def __post_init__(self):
        if not (math.isfinite(self.intercept) and math.isfinite(self.slope)
                and self.intercept > 0.0 and self.slope >= 0.0):
            raise DataError(
                f"a speed law needs a positive intercept and a non-negative slope; got "
                f"T = {self.intercept:g} s + {self.slope:g} s/m · d. The demonstrations' "
                "durations do not grow with their distances: check their time stamps"
            )

    def duration(self, distance: float) -> float:
        """The reach duration (s) over ``distance`` (m, ≥ 0)."""
        return self.intercept + self.slope * max(float(distance), 0.0)


def reach_distance_and_duration(demo) -> tuple[float, float]:
    """``(d, T)`` of one demonstration: start-to-target distance (m) and the duration (s) of
    the straight minimum-jerk reach over it with the demonstration's peak speed."""
    d = float(np.linalg.norm(demonstration_state(demo)[0, :3]))
    peak = float(hand_speed(demo).max())
    if not (peak > 0.0 and d > 0.0):
        raise DataError(f"{demo.source}: the hand does not move toward a distant target "
                        f"(distance {d:.3g} m, peak speed {peak:.3g} m/s)")
    return d, MINIMUM_JERK_PEAK_FACTOR * d / peak


def fit_speed_law(demos) -> SpeedLaw:
    """The least-squares :class:`SpeedLaw` of the demonstrations (module docstring)."""
    demos = list(demos)
    if len(demos) < 2:
        raise DataError(f"a speed law needs at least 2 demonstrations; got {len(demos)}")
    pairs = np.array([reach_distance_and_duration(d) for d in demos])
    d, T = pairs[:, 0], pairs[:, 1]
    if np.ptp(d) <= 1e-3 * d.max():  # all at one distance: the slope is undetermined
        raise DataError(
            f"the demonstrations all start {d.mean():.3g} m from their targets; a speed "
            "law needs demonstrations over different distances"
        )
    A = np.column_stack([np.ones_like(d), d])
    (a, b), *_ = np.linalg.lstsq(A, T, rcond=None)
    return SpeedLaw(float(a), float(b))
