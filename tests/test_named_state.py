"""The named-state helper the state machines keep their Drake discrete state with."""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake.errors import HandoverError
from handover_drake.systems.joint_grasp import JOINT_GRASP_STATE
from handover_drake.systems.named_state import NOT_YET, Field, StateLayout, phase_field
from handover_drake.systems.receiver_grasp import RECEIVER_STATE, ReceiverGraspLogic
from handover_drake.systems.release import RELEASE_EVENTS, RELEASE_STATE, ReleaseLogic


class Light(IntEnum):
    RED = 0
    GREEN = 2


LAYOUT = StateLayout("test state", (
    phase_field("phase", Light, Light.GREEN), "since", Field("position", size=3),
    Field("count", initial=0.0),
))


def test_fields_have_consecutive_entries_and_initial_values():
    assert LAYOUT.size == 6 and LAYOUT.names == ("phase", "since", "position", "count")
    assert [LAYOUT.index(n) for n in LAYOUT.names] == [0, 1, 2, 5]
    assert LAYOUT.slice("position") == slice(2, 5)
    x = LAYOUT.initial()
    assert x[0] == 2.0 and x[5] == 0.0 and np.all(np.isnan(x[1:5]))
    assert LAYOUT.describe() == "0 phase, 1 since, 2-4 position, 5 count"


def test_a_view_reads_and_writes_by_name_in_place():
    x = LAYOUT.initial()
    s = LAYOUT.view(x)
    assert s["phase"] is Light.GREEN
    s["phase"] = Light.RED
    assert x[0] == 0.0 and s["phase"] is Light.RED
    s["position"] = [1.0, 2.0, 3.0]
    got = s["position"]
    got[0] = 9.0  # a copy: the state is written only through the view
    assert_same_bits(x[2:5], [1.0, 2.0, 3.0], why="the view writes the values given")
    s["count"] = s["count"] + 1
    assert x[5] == 1.0
    copied = LAYOUT.copy(x)
    copied["count"] = 5.0
    assert x[5] == 1.0 and copied.vector[5] == 5.0


def test_not_yet_is_named():
    s = LAYOUT.view(LAYOUT.initial())
    assert not s.is_set("since") and not s.is_set("position") and math.isnan(NOT_YET)
    s.set_once("since", 0.5)
    s.set_once("since", 0.7)  # a first occurrence is kept
    assert s.is_set("since") and s["since"] == 0.5
    s.clear("since", "count")
    assert not s.is_set("since") and not s.is_set("count")
    s["position"] = [0.0, np.nan, 0.0]
    assert not s.is_set("position")  # set only when every entry is


def test_bad_names_values_and_vectors_are_refused_clearly():
    s = LAYOUT.view(LAYOUT.initial())
    with pytest.raises(HandoverError, match=r"no field 'phse'.*phase, since"):
        s["phse"]
    with pytest.raises(HandoverError, match=r"'phase' holds one of \[0, 2\]"):
        s["phase"] = 1
    with pytest.raises(HandoverError, match="'phase' holds one of"):
        s["phase"] = True
    s.vector[0] = 1.0  # not a member: a corrupted vector
    with pytest.raises(HandoverError, match=r"holds no phase: 1\.0"):
        s["phase"]
    with pytest.raises(HandoverError, match="6 entries"):
        LAYOUT.view(np.zeros(5))
    with pytest.raises(HandoverError, match="float vector"):
        LAYOUT.view(np.zeros(6, dtype=int))
    with pytest.raises(HandoverError, match="declared twice"):
        StateLayout("x", ("a", "a"))
    with pytest.raises(HandoverError, match="size"):
        Field("a", size=0)
    with pytest.raises(HandoverError, match="identifier"):
        Field("a b")
    with pytest.raises(HandoverError, match="one IntEnum entry"):
        Field("a", size=2, phase=Light)


def test_the_exported_state_vectors_keep_their_layout():
    """The logs read the phase from the ``state`` ports: the layouts the ports export."""
    assert RELEASE_STATE.size == 19 and ReleaseLogic.PHASE_INDEX == 0
    assert RELEASE_STATE.names[-len(RELEASE_EVENTS):] == tuple(f"t_{e}" for e in RELEASE_EVENTS)
    assert RECEIVER_STATE.size == 12 and ReceiverGraspLogic.PHASE_INDEX == 0
    assert RECEIVER_STATE.slice("pull_start_position") == slice(3, 6)
    assert JOINT_GRASP_STATE.size == 31 and JOINT_GRASP_STATE.index("phase") == 0
