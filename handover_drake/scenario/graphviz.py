"""The handover diagram as Graphviz text and SVG, with or without its log sinks.

Drake draws a diagram with ``Diagram.GetGraphvizString(max_depth)``: subdiagrams deeper
than ``max_depth`` are drawn as one box. A handover diagram also holds one
log sink (``VectorLogSink``) and the Multiplexer gathering the logged signals into it,
which say nothing about how the handover works; :func:`diagram_dot` leaves them, and
the arrows into them, out unless ``with_loggers`` is set. Nothing else is changed: the
boxes, ports and arrows are Drake's own.
"""

from __future__ import annotations

import re

import pydot

from handover_drake.errors import ScenarioError

#: The class name Drake prints in bold at the top of a log sink's box.
LOG_SINK_CLASS = "VectorLogSink"
#: The name of the Multiplexer gathering the logged signals into one log sink (the
#: scenario builder names it so; hidden with the sink).
LOG_MULTIPLEXER_NAME = "log_multiplexer"

_NODE_START = re.compile(r"^\s*(s\d+)\s*\[")
_EDGE = re.compile(r"^\s*(s\d+)\S*\s*->\s*(s\d+)")


def log_sink_nodes(dot: str) -> set[str]:
    """Graphviz node ids (``s<number>``) of the log sinks in Drake's ``dot`` text (and of
    the Multiplexer named :data:`LOG_MULTIPLEXER_NAME` that feeds one)."""
    ids, current, block = set(), None, []
    for line in dot.splitlines():
        m = _NODE_START.match(line)
        if current is None and m:
            current, block = m.group(1), []
        if current is not None:
            block.append(line)
            if line.rstrip().endswith("];"):
                text = "\n".join(block)
                if f"<B>{LOG_SINK_CLASS}</B>" in text or (
                        "<B>Multiplexer</B>" in text and f"name={LOG_MULTIPLEXER_NAME}" in text):
                    ids.add(current)
                current = None
    return ids


def hide_log_sinks(dot: str) -> str:
    """``dot`` without the log sinks' boxes and the arrows that end (or start) at them."""
    hidden = log_sink_nodes(dot)
    if not hidden:
        return dot
    out, skipping = [], False
    for line in dot.splitlines():
        if not skipping:
            m = _NODE_START.match(line)
            if m and m.group(1) in hidden:
                skipping = not line.rstrip().endswith("];")
                continue
            e = _EDGE.match(line)
            if e and (e.group(1) in hidden or e.group(2) in hidden):
                continue
            out.append(line)
        elif line.rstrip().endswith("];"):
            skipping = False
    return "\n".join(out) + "\n"


def diagram_dot(diagram, max_depth: int = 1, with_loggers: bool = False) -> str:
    """Drake's Graphviz text of ``diagram`` to ``max_depth`` levels of subdiagrams, its
    log sinks hidden unless ``with_loggers``."""
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    return dot if with_loggers else hide_log_sinks(dot)


def dot_to_svg(dot: str) -> str:
    """SVG text of Graphviz ``dot`` text (pydot and Graphviz's ``dot`` program)."""
    graphs = pydot.graph_from_dot_data(dot)
    if not graphs:
        raise ScenarioError("Drake produced an unreadable Graphviz description of the diagram")
    try:
        svg = graphs[0].create_svg()
    except (FileNotFoundError, OSError) as exc:
        raise ScenarioError(
            f"Graphviz 'dot' is needed to render the diagram ({exc}); install it with "
            "`apt-get install graphviz` (make install does this)"
        ) from None
    return svg.decode() if isinstance(svg, bytes) else svg


def diagram_to_svg(diagram, max_depth: int = 1, with_loggers: bool = False) -> str:
    """SVG text of a built Drake ``diagram`` (see :func:`diagram_dot`)."""
    return dot_to_svg(diagram_dot(diagram, max_depth, with_loggers))
