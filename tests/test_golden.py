"""The presets' simulated behaviour is that of their golden logs (tests/data/golden/).

A change of the diagram's structure must leave what the plant does unchanged: both hands'
and the object's paths, the arms' measured joint positions and the fingers within a
micrometre (or microradian), the wrist loads within a millinewton, every event within one
plant step and the outcome the same (the tolerances and why: ``tests/golden/regenerate.py``).
The logs are made on one machine and compared on others, so the comparison allows rounding,
never another behaviour. A deliberate change of behaviour regenerates the logs with
``tests/golden/regenerate.py`` (see its docstring).
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location(
    "golden_regenerate", Path(__file__).parent / "golden" / "regenerate.py"
)
golden = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(golden)


@pytest.mark.parametrize("preset", golden.PRESETS)
def test_preset_reproduces_its_golden_log(preset):
    expected = golden.load(preset)
    too_far = golden.beyond_tolerance(expected, golden.record(preset))
    assert not too_far, (f"{preset}: differs from its golden log ({golden.provenance(expected)}); "
                         f"max |Δ| per signal beyond its tolerance: {too_far}")


def test_golden_logs_say_where_they_were_made():
    for preset in golden.PRESETS:
        expected = golden.load(preset)
        assert "commit" in golden.provenance(expected) and "None" not in golden.provenance(
            expected).split(" on ")[0], preset
        assert float(expected["time_step"]) > 0.0


def test_golden_comparison_sees_a_changed_event_a_moved_path_and_another_outcome():
    expected = golden.load("moving")
    step = float(expected["time_step"])
    changed = {k: v.copy() for k, v in expected.items()}
    changed["event_release"] = changed["event_release"] + 2 * step
    changed["object_pose"][-1, 2] += 1e-5
    changed["outcome_success"] = np.array(not bool(expected["outcome_success"]))
    assert set(golden.beyond_tolerance(expected, changed)) == {
        "event_release", "object_pose", "outcome_success"}
    rounding = {k: v.copy() for k, v in expected.items()}
    rounding["giver_pose"] = rounding["giver_pose"] * (1.0 + 1e-12)  # rounding, not behaviour
    rounding["event_release"] = rounding["event_release"] + 0.5 * step
    assert golden.beyond_tolerance(expected, rounding) == {}


def test_golden_comparison_fails_on_a_5_mm_move_of_the_exchange_site():
    """A real change of behaviour: the fixed case's exchange site 5 mm further along x."""
    expected = golden.load("fixed")
    moved = golden.record("fixed", golden.moved_exchange_site("fixed", 0.005))
    too_far = golden.beyond_tolerance(expected, moved)
    assert "giver_pose" in too_far and too_far["giver_pose"] > 1e-3, too_far
