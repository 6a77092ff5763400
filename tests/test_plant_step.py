"""The default plant step is 2 ms only if 2 ms reproduces the 1 ms runs (issue 15, item 6).

The criteria: every preset and a randomised fault sweep with the same outcomes at 2 ms as
at 1 ms, every event within 20 ms, the hands' and the object's paths within 5 mm. The
comparison is that of ``benchmarks/bench_rates.py step`` (which also runs a 200-episode
sweep); here a shorter sweep.
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location(
    "bench_rates", Path(__file__).resolve().parents[1] / "benchmarks" / "bench_rates.py")
rates = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rates)

SWEEP_EPISODES = 12


@pytest.mark.parametrize("joint_damping, rings", [
    ([0.0] * 7, True), (None, False)])  # None: the receiver's default
def test_at_2ms_the_receivers_wrist_is_stable_with_its_damping_in_the_plant(
        joint_damping, rings):
    # The moving preset up to the receiver's grasp at a 2 ms step. With all of the
    # impedance's damping explicit the wrist joint a7 (0.0013 kg·m²) rings at ±15 rad/s
    # once the fingers touch the object; with the wrist's share integrated by the plant
    # (receiver.joint_damping) it turns as at 1 ms (below 1.5 rad/s).
    from handover_drake.scenario.simulate import simulate

    s = rates.with_settings("moving", time_step=2e-3)
    if joint_damping is not None:
        s.receiver.joint_damping = joint_damping
    r = simulate(s, duration=1.3)
    t, v = r.logs["t"], r.logs["receiver_joints"][:, 7:]
    assert r.logs["receiver_fingers"][-1].max() < 0.06  # the fingers closed on the object
    a7 = np.abs(v[t > 0.95, 6]).max()
    assert (a7 > 5.0) if rings else (a7 < 1.5), f"a7 turned at up to {a7:.2f} rad/s"


def test_a_path_followed_later_within_the_events_tolerance_is_the_same_path():
    t = np.arange(0.0, 1.0, rates.LOG_PERIOD)
    def path(delay):  # at rest, then 0.7 m/s along x for 0.5 s, then at rest
        x = 0.7 * np.clip(t - 0.2 - delay, 0.0, 0.5)
        return np.stack([x, np.zeros_like(t), np.zeros_like(t)], axis=1)

    a, late = path(0.0), path(0.02)  # the same path 20 ms later
    assert rates.path_difference(a, late) == pytest.approx(0.014)  # at the same instants
    assert rates.path_difference(a, late, 0.02) == pytest.approx(0.0, abs=1e-12)
    assert rates.path_difference(a, late, 0.01) == pytest.approx(0.007)
    other = late + np.array([0.0, 0.006, 0.0])  # 6 mm aside: another path
    assert rates.path_difference(a, other, 0.02) == pytest.approx(0.006)


@pytest.mark.slow
@pytest.mark.timeout(5400)  # 16 handovers and 24 sweep episodes: ~15 min on a busy machine
def test_the_default_plant_step_is_2ms_only_if_2ms_reproduces_1ms(tmp_path):
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.simulate import simulate

    presets = {}
    for preset in rates.PRESETS:
        runs = [simulate(rates.with_settings(preset, time_step=dt)) for dt in (1e-3, 2e-3)]
        presets[preset] = rates.compare_runs(*runs)
        assert math.isfinite(presets[preset]["max_path_difference_m"])
    sweeps = [rates._sweep_rows(rates.with_settings("moving", time_step=dt), SWEEP_EPISODES,
                                2, 0, tmp_path / f"{dt}")[0] for dt in (1e-3, 2e-3)]
    sweep = rates.compare_sweeps(*sweeps)
    assert sweep["episodes"] == SWEEP_EPISODES
    holds = (all(rates.criteria_hold(r) for r in presets.values())
             and rates.sweep_criteria_hold(sweep))
    failing = {p: (r["outcome"], r["max_event_difference_s"],
                   r["max_path_difference_within_event_tolerance_m"])
               for p, r in presets.items() if not rates.criteria_hold(r)}
    default = load_scenario("moving").plant.time_step
    assert default in (1e-3, 2e-3)
    for preset in rates.PRESETS:  # every preset runs at the one default step
        assert load_scenario(preset).plant.time_step == default
    if default == 2e-3:
        assert holds, f"the default step is 2 ms but 2 ms differs from 1 ms: {failing}, {sweep}"
    else:
        assert not holds, (
            "2 ms now reproduces every 1 ms run within the criteria: adopt it as the default "
            "plant step (issue 15, item 6) and re-measure the docs' figures: make results")
