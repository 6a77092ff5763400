"""Sphinx extension of the handover_drake docs: the diagram SVGs, and plain-text docstrings.

Diagrams:
``_generated/diagram.svg`` (depth 1: the station and the two controllers) and
``_generated/diagram_depth2.svg`` (their insides) of the ``moving`` preset, made exactly as
``handover-drake diagram --out docs/_generated/diagram.svg [--depth 2]`` makes them (the
same functions), so the pages always show the diagram of the code being documented.

Numbers in the hand-written pages: the role ``{result}`FILE:KEY.PATH|FORMAT``` shows a
value of ``docs/results/FILE.json`` (written by ``make results``) and ``{default}`FIELD|FORMAT```
the default of a scenario field (``plant.time_step``), and ``{value}`MODULE.NAME|FORMAT```
a constant of the package (``handover_drake.scenario.controller_parts.LOG_PERIOD``), so a
page quotes no number typed by hand. FORMAT is ``num`` (3 significant digits, the
default), ``pct`` (a fraction in per cent), ``cm``, ``mm`` (a length in m), ``ms`` (a time
in s), ``hz`` (a period in s as a rate) or ``int``.

Docstrings: many of the package's docstrings are plain text laid out for ``help()`` (the
LeafSystems' port lists, aligned tables, ``|x|`` for a norm), not reStructuredText. A
docstring that docutils cannot read without a complaint is shown as it is written, in a
literal block, instead of being misread (and failing the warnings-as-errors build).
"""

from __future__ import annotations

import io
import re
from pathlib import Path

from docutils import nodes
from docutils.core import publish_doctree

REPO = Path(__file__).resolve().parents[2]

#: (file name, depth) of the SVGs drawn.
DIAGRAMS = (("diagram.svg", 1), ("diagram_depth2.svg", 2))


def draw_diagrams(app) -> None:
    from handover_drake.fileio import write_text
    from handover_drake.scenario.builder import build_handover
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.graphviz import diagram_to_svg

    folder = Path(app.srcdir) / "_generated"
    diagram = build_handover(load_scenario("moving")).diagram
    for name, depth in DIAGRAMS:
        write_text(folder / name, diagram_to_svg(diagram, max_depth=depth))


#: Sphinx's own roles (``:class:`x```, ``:func:`~a.b```), which bare docutils does not know.
_SPHINX_ROLE = re.compile(r":(?:py:)?\w+:`")


def reads_as_rst(text: str, env=None) -> bool:
    """Whether docutils parses ``text`` without a warning (Sphinx roles aside)."""
    stream = io.StringIO()
    publish_doctree(_SPHINX_ROLE.sub("`", text), settings_overrides={
        "env": env, "warning_stream": stream, "report_level": 2, "halt_level": 5,
        "file_insertion_enabled": False, "raw_enabled": False})
    return not stream.getvalue()


def literal_if_not_rst(app, what, name, obj, options, lines) -> None:
    """autodoc-process-docstring: a docstring that is not clean reST becomes a literal."""
    if lines and not reads_as_rst("\n".join(lines), app.env):
        lines[:] = ["::", "", *("    " + line for line in lines), ""]


def _format(value, how: str) -> str:
    if value is None or isinstance(value, bool | str | list | dict):
        raise ValueError(f"not a number: {value!r}")
    return {
        "num": lambda v: f"{v:.3g}",
        "int": lambda v: f"{round(v):d}",
        "pct": lambda v: f"{100 * v:.0f} %" if abs(100 * v - round(100 * v)) < 0.05
        else f"{100 * v:.1f} %",
        "cm": lambda v: f"{100 * v:.1f} cm",
        "mm": lambda v: f"{1000 * v:.1f} mm",
        "ms": lambda v: f"{1000 * v:.3g} ms",
        "hz": lambda v: f"{1 / v:.3g} Hz",
    }[how](value)


def _lookup(data, path: str):
    for key in path.split("."):
        data = data[int(key)] if isinstance(data, list) else data[key]
    return data


def result_value(spec: str) -> str:
    """The text of ``{result}`FILE:PATH|FORMAT```."""
    import json

    where, _, how = spec.partition("|")
    file, _, path = where.partition(":")
    data = json.loads((REPO / "docs" / "results" / f"{file}.json").read_text())
    return _format(_lookup(data, path), how or "num")


def default_value(spec: str) -> str:
    """The text of ``{default}`FIELD|FORMAT```: a scenario field's default."""
    from handover_drake.scenario.config import Scenario

    path, _, how = spec.partition("|")
    value = Scenario()
    for key in path.split("."):
        value = getattr(value, key)
    return _format(value, how or "num")


def const_value(spec: str) -> str:
    """The text of ``{value}`MODULE.NAME|FORMAT```: a module constant of the package."""
    import importlib

    path, _, how = spec.partition("|")
    parts = path.split(".")
    for split in range(len(parts) - 1, 0, -1):  # the longest importable module prefix
        try:
            value = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for name in parts[split:]:  # then attributes: a constant, a class's default
            value = getattr(value, name)
        return _format(value, how or "num")
    raise ImportError(f"no module in {path!r}")


def _role(compute):
    def role(name, rawtext, text, lineno, inliner, options=None, content=None):
        try:
            return [nodes.Text(compute(text))], []
        except (KeyError, IndexError, ValueError, AttributeError, OSError,
                ImportError) as exc:
            message = inliner.reporter.error(f"{name} {text!r}: {type(exc).__name__}: {exc}",
                                             line=lineno)
            return [inliner.problematic(rawtext, rawtext, message)], [message]
    return role


def setup(app):
    app.add_role("result", _role(result_value))
    app.add_role("default", _role(default_value))
    app.add_role("value", _role(const_value))  # not "const": the Python domain has that
    app.connect("builder-inited", draw_diagrams)
    app.connect("autodoc-process-docstring", literal_if_not_rst)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
