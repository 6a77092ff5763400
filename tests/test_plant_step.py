"""The default plant step is 2 ms only if 2 ms reproduces the 1 ms runs (issue 15, item 6).

The criteria: every preset and a randomised fault sweep with the same outcomes at 2 ms as
at 1 ms, every event within 20 ms, the hands' and the object's paths within 5 mm. The
comparison is that of ``benchmarks/bench_rates.py step`` (which also runs the 200-episode
sweep of the README's figures); here a shorter sweep.
"""

import importlib.util
import math
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "bench_rates", Path(__file__).resolve().parents[1] / "benchmarks" / "bench_rates.py")
rates = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rates)

SWEEP_EPISODES = 12


def _criteria_hold(row) -> bool:
    return (row["same_outcome"] and row["max_event_difference_s"] <= rates.STEP_EVENT_TOLERANCE
            and row["max_path_difference_m"] <= rates.STEP_PATH_TOLERANCE)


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
    holds = all(_criteria_hold(r) for r in presets.values()) and not (
        sweep["different_outcomes"] or sweep["events_beyond_tolerance"]
        or sweep["exchanges_beyond_tolerance"])
    failing = {p: (r["outcome"], r["max_event_difference_s"], r["max_path_difference_m"])
               for p, r in presets.items() if not _criteria_hold(r)}
    default = load_scenario("moving").plant.time_step
    assert default in (1e-3, 2e-3)
    for preset in rates.PRESETS:  # every preset runs at the one default step
        assert load_scenario(preset).plant.time_step == default
    if default == 2e-3:
        assert holds, f"the default step is 2 ms but 2 ms differs from 1 ms: {failing}, {sweep}"
    else:
        assert not holds, (
            "2 ms now reproduces every 1 ms run within the criteria: adopt it as the default "
            "plant step (issue 15, item 6) and update the README's figures")
