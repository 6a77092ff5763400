"""The presets' simulated behaviour is that of their golden logs (tests/data/golden/).

A change of the diagram's structure must leave what the plant does unchanged: both hands'
and the object's paths, the arms' measured joint positions and the fingers within
``PATH_TOLERANCE`` (1e-9 m / rad), the wrist loads within ``LOAD_TOLERANCE`` (1e-6 N), and
every event at the same time. A deliberate change of behaviour regenerates the logs with
``tests/golden/regenerate.py`` (see its docstring).
"""

import importlib.util
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "golden_regenerate", Path(__file__).parent / "golden" / "regenerate.py"
)
golden = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(golden)


@pytest.mark.parametrize("preset", golden.PRESETS)
def test_preset_reproduces_its_golden_log(preset):
    expected = golden.load(preset)
    diffs = golden.differences(expected, golden.record(preset))
    too_far = {k: d for k, d in diffs.items() if not d <= golden.tolerance(k)}
    assert not too_far, f"{preset}: differs from its golden log (max |Δ| per signal): {too_far}"


def test_golden_comparison_sees_a_changed_event_and_a_moved_path():
    expected = golden.load("moving")
    changed = {k: v.copy() for k, v in expected.items()}
    changed["event_release"] = changed["event_release"] + 0.001
    changed["object_pose"][-1, 2] += 1e-8
    diffs = golden.differences(expected, changed)
    assert diffs["event_release"] > golden.tolerance("event_release")
    assert diffs["object_pose"] > golden.tolerance("object_pose")
    assert diffs["giver_pose"] == 0.0
