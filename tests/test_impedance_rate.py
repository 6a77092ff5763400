"""The receiver's multi-rate Cartesian impedance reproduces the exact law on every preset.

The default scenario linearises the impedance every ``impedance_period`` (10 ms) and
evaluates the stored affine law at every 1 ms plant step
(:mod:`handover_drake.systems.impedance`); ``impedance_period: 0`` evaluates the exact law
at every step. Criteria: the same outcome, every event within 20 ms, both hands' and the
object's paths within 5 mm. The comparison is that of ``benchmarks/bench_rates.py
impedance``.
"""

import importlib.util
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "bench_rates", Path(__file__).resolve().parents[1] / "benchmarks" / "bench_rates.py")
rates = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rates)


@pytest.mark.slow
@pytest.mark.timeout(3600)  # two handovers per preset
@pytest.mark.parametrize("preset", rates.PRESETS)
def test_the_linearised_impedance_reproduces_the_exact_law(preset):
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.simulate import simulate

    default = load_scenario(preset)
    assert default.impedance_period > 0  # the default is the multi-rate law
    if default.receiver.behaviour not in ("arm_ds", "fixed_site"):
        pytest.skip(f"{preset}: a pose-driven receiver hand, no impedance")
    exact = simulate(rates.with_settings(preset, impedance_period=0.0))
    linear = simulate(default)
    row = rates.compare_runs(exact, linear)
    assert row["same_outcome"], row["outcome"]
    assert row["max_event_difference_s"] <= rates.STEP_EVENT_TOLERANCE, row["events"]
    assert row["max_path_difference_m"] <= rates.STEP_PATH_TOLERANCE, row["paths"]
