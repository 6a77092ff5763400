"""The receiver's ramped pull: continuous speed, exact distance, the time it takes."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake.errors import HandoverError
from handover_drake.systems.pull import pull_duration, trapezoid_pull


@pytest.mark.parametrize("distance, speed, ramp", [(0.08, 0.05, 0.3), (0.01, 0.05, 0.3),
                                                   (0.08, 0.05, 0.0)])
def test_the_pull_integrates_its_speed_and_stops_exactly_at_the_distance(distance, speed, ramp):
    T = pull_duration(distance, speed, ramp)
    t = np.linspace(-0.1, T + 0.2, 40001)
    s, v = trapezoid_pull(t, distance, speed, ramp)
    np.testing.assert_allclose(np.cumsum(v) * (t[1] - t[0]), s, atol=2e-5)
    assert s[-1] == pytest.approx(distance, abs=1e-12)
    assert v.max() <= speed + 1e-12
    assert np.all(v[t < 0] == 0.0) and np.all(v[t > T + 1e-9] == 0.0)
    if ramp > 0:  # no step in speed: the acceleration is bounded by max_speed / ramp
        assert np.max(np.abs(np.diff(v))) <= speed / ramp * (t[1] - t[0]) * 1.01
        if distance >= speed * ramp:
            assert v.max() == pytest.approx(speed)
            assert T == pytest.approx(distance / speed + ramp)


def test_bad_pull_settings_are_rejected():
    with pytest.raises(HandoverError, match="max_speed"):
        trapezoid_pull(0.1, 0.08, -1.0, 0.2)
