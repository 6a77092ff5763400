"""The wiring: every port wired by name or declared optional, and which giver-side system
reads a receiver-side output."""

from __future__ import annotations

import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough

from handover_drake.errors import HandoverError
from handover_drake.scenario import builder
from handover_drake.scenario.builder import build_handover
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.wiring import (
    ControllerInputs,
    connections,
    cross_reads,
    side_of,
    unwired_inputs,
)
from handover_drake.systems.ds_source import DSVelocitySource


def named(builder, name, n=1):
    s = builder.AddSystem(PassThrough(n))
    s.set_name(name)
    return s


def test_a_receiver_output_read_by_the_giver_is_found_at_any_depth():
    inner = DiagramBuilder()
    a = named(inner, "camera")
    b = named(inner, "release_logic")
    inner.Connect(a.get_output_port(), b.get_input_port())
    inner.ExportInput(a.get_input_port(), "other_hand")
    inner.ExportOutput(b.get_output_port(), "grip")
    giver = inner.Build()
    giver.set_name("giver_controller")

    top = DiagramBuilder()
    top.AddSystem(giver)
    station = named(top, "station")
    grasp = named(top, "receiver_grasp_logic")
    top.Connect(station.get_output_port(), giver.GetInputPort("other_hand"))
    top.Connect(giver.GetOutputPort("grip"), grasp.get_input_port())
    top.ExportInput(station.get_input_port(), "u")
    diagram = top.Build()
    wires = connections(diagram)
    assert (("station",), "y", ("giver_controller",), "other_hand") in wires
    assert (("giver_controller", "camera"), "y", ("giver_controller", "release_logic"),
            "u") in wires
    assert cross_reads(diagram) == []  # the giver reads the station only
    assert cross_reads(diagram, "receiver", "giver") != []  # the receiver reads the giver

    top2 = DiagramBuilder()
    g = named(top2, "giver_release_logic")
    r = named(top2, "receiver_grasp_logic")
    top2.Connect(r.get_output_port(), g.get_input_port())
    top2.ExportInput(r.get_input_port(), "u")
    assert cross_reads(top2.Build()) == [(("receiver_grasp_logic",), "y",
                                          ("giver_release_logic",), "u")]


def test_sides_by_name():
    assert side_of(("giver_controller", "ds")) == "giver"
    assert side_of(("receiver.position",)) == "receiver"
    assert side_of(("station", "plant")) is None
    assert side_of(("givers_friend",)) is None


# -- explicit wiring: a missing or renamed port fails the build -------------------------


def test_every_preset_builds_with_every_input_wired_or_declared_optional():
    """The audit runs inside build_handover; here it is run again on each preset's diagram
    and the optional ports it let through are each declared by their system."""
    for name in ("moving", "fixed", "replay_human", "pose_changes"):
        hd = build_handover(load_scenario(name))
        left = [(path, port) for path, port, system in unwired_inputs(hd.diagram)
                if not isinstance(system, MultibodyPlant | SceneGraph)]
        declared = {("station",): hd.station.inputs.optional}
        for path, port in left:
            system = hd.diagram
            for part in path:
                system = system.GetSubsystemByName(part)
            allowed = declared.get(path, getattr(type(system), "OPTIONAL_INPUTS", {}))
            assert port in allowed, (name, path, port)


def test_a_renamed_station_port_is_an_error_naming_it(monkeypatch):
    sources = {who: dict(table) for who, table in builder.STATION_SOURCES.items()}
    sources["giver"]["wrist_wrench"] = "giver.wrist_force"
    monkeypatch.setattr(builder, "STATION_SOURCES", sources)
    with pytest.raises(HandoverError, match=r"station has no output port 'giver\.wrist_force'"):
        build_handover(load_scenario("moving"))


def test_a_required_input_nothing_feeds_is_an_error_naming_it(monkeypatch):
    sources = {who: dict(table) for who, table in builder.STATION_SOURCES.items()}
    del sources["receiver"]["gripper.width"]
    monkeypatch.setattr(builder, "STATION_SOURCES", sources)
    with pytest.raises(HandoverError, match=r"receiver_controller needs its input "
                                            r"'gripper\.width'"):
        build_handover(load_scenario("moving"))


def test_an_unconnected_input_no_system_declares_optional_fails_the_build(monkeypatch):
    monkeypatch.setattr(DSVelocitySource, "OPTIONAL_INPUTS", {"retract": "0"})
    with pytest.raises(HandoverError, match=r"receiver_controller/receiver_ds\.speed_scale"):
        build_handover(load_scenario("moving"))


def test_a_controller_must_declare_what_it_exports():
    inner = DiagramBuilder()
    a = named(inner, "camera")
    inner.ExportInput(a.get_input_port(), "other_hand")
    inner.ExportOutput(a.get_output_port(), "seen")
    diagram = inner.Build()
    diagram.set_name("giver_controller")
    with pytest.raises(HandoverError, match=r"exports input\(s\) \['other_hand'\]"):
        ControllerInputs(()).check_against(diagram)
    with pytest.raises(HandoverError, match=r"declares input\(s\) \['speed'\]"):
        ControllerInputs(("other_hand",), {"speed": "1"}).check_against(diagram)
    ControllerInputs(("other_hand",)).check_against(diagram)
