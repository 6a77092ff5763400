"""The diagram drawing: log sinks hidden unless asked for, ``--depth`` as Drake draws it."""

from __future__ import annotations

import json
import re

import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Gain, LogVectorOutput

from handover_drake.cli import main
from handover_drake.scenario import graphviz as gv
from handover_drake.scenario.builder import build_handover
from handover_drake.scenario.config import load_scenario

_BOX = re.compile(r"^\s*s\d+\s*\[", re.M)


def _boxes(dot: str) -> int:
    return len(_BOX.findall(dot))


@pytest.fixture(scope="module")
def handover_diagram():
    return build_handover(load_scenario("moving")).diagram


def test_log_sinks_and_their_arrows_are_hidden_by_default(handover_diagram):
    systems = handover_diagram.GetSystems()
    # The log sink and the Multiplexer gathering the logged signals into it.
    sinks = [s for s in systems if type(s).__name__ == "VectorLogSink"
             or s.get_name() == gv.LOG_MULTIPLEXER_NAME]
    assert len(sinks) >= 2
    full = handover_diagram.GetGraphvizString(max_depth=1)
    dot = gv.diagram_dot(handover_diagram)
    assert _boxes(full) == len(systems)
    assert _boxes(dot) == len(systems) - len(sinks)
    assert "VectorLogSink" not in dot
    hidden = gv.log_sink_nodes(full)
    assert len(hidden) == len(sinks)
    for node in hidden:  # no arrow left pointing at a hidden box
        assert not re.search(rf"->\s*{node}\b", dot)
        assert not re.search(rf"^\s*{node}\b", dot, re.M)
    for s in systems:
        if s not in sinks:
            assert f"name={s.get_name()}" in dot
    kept_edges = [line for line in full.splitlines() if "->" in line
                  and not any(re.search(rf"\b{n}\b", line) for n in hidden)]
    assert sum("->" in line for line in dot.splitlines()) == len(kept_edges)
    assert gv.diagram_dot(handover_diagram, with_loggers=True) == full


def test_the_svg_is_smaller_without_the_loggers(handover_diagram):
    svg = gv.diagram_to_svg(handover_diagram)
    svg_all = gv.diagram_to_svg(handover_diagram, with_loggers=True)
    assert "VectorLogSink" not in svg and "VectorLogSink" in svg_all
    assert "giver_controller" in svg and "name=station" in svg
    deep = gv.diagram_to_svg(handover_diagram, max_depth=2)
    assert "release_logic" in deep and "giver_ds" in deep and "VectorLogSink" not in deep
    assert svg.count("<g id=\"node") < svg_all.count("<g id=\"node")


def _nested_diagram():
    """A diagram holding a subdiagram (a gain and a logger inside) and a logger outside."""
    inner = DiagramBuilder()
    gain = inner.AddSystem(Gain(2.0, 1))
    gain.set_name("inner_gain")
    LogVectorOutput(gain.get_output_port(), inner).set_name("inner_logger")
    inner.ExportInput(gain.get_input_port(), "u")
    inner.ExportOutput(gain.get_output_port(), "y")
    sub = inner.Build()
    sub.set_name("controller")
    outer = DiagramBuilder()
    src = outer.AddSystem(ConstantVectorSource([1.0]))
    src.set_name("source")
    outer.AddSystem(sub)
    outer.Connect(src.get_output_port(), sub.get_input_port(0))
    LogVectorOutput(sub.get_output_port(0), outer).set_name("outer_logger")
    diagram = outer.Build()
    diagram.set_name("nested")
    return diagram


def test_depth_expands_subdiagrams_and_the_loggers_stay_hidden_inside_them():
    d = _nested_diagram()
    shallow, deep = gv.diagram_dot(d, max_depth=1), gv.diagram_dot(d, max_depth=2)
    assert "name=controller" in shallow and "inner_gain" not in shallow
    assert "inner_gain" in deep
    for dot in (shallow, deep):
        assert "VectorLogSink" not in dot and "logger" not in dot
    assert "inner_logger" in gv.diagram_dot(d, max_depth=2, with_loggers=True)
    assert "outer_logger" in gv.diagram_dot(d, max_depth=1, with_loggers=True)
    assert "<svg" in gv.dot_to_svg(deep)  # still valid Graphviz


def test_cli_diagram_with_and_without_loggers(tmp_path, capsys):
    plain, full = tmp_path / "d.svg", tmp_path / "full.svg"
    assert main(["diagram", "--out", str(plain)]) == 0
    assert main(["diagram", "--with-loggers", "--out", str(full)]) == 0
    capsys.readouterr()
    assert "VectorLogSink" not in plain.read_text()
    assert "VectorLogSink" in full.read_text()
    names = json.loads(plain.with_suffix(".json").read_text())["systems"]
    assert "release_logic" in names
