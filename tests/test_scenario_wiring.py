"""The wiring check: which giver-side system reads a receiver-side output."""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough

from handover_drake.scenario.wiring import connections, cross_reads, side_of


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
