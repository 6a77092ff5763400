"""Who reads whom in a built diagram: the check that no oracle reaches the giver.

A giver-side system may read only what a real robot has: its joints, its wrist force, a
perceived pose of the other hand. :func:`connections` lists every wire of a diagram,
nested subdiagrams included, as ``(source path, output port, sink path, input port)``;
:func:`cross_reads` keeps the wires from a system of one side to a system of the other.
A system's side is the first of its path's names that starts with a side's prefix (so a
controller subdiagram ``giver_controller`` makes everything inside it giver-side); the
station (plant, sensors, cameras' inputs) belongs to neither.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram


def connections(diagram: Diagram, prefix: tuple = ()) -> list[tuple]:
    """Every wire ``(source path, output port name, sink path, input port name)`` of
    ``diagram`` and of the diagrams inside it; a path is the tuple of system names from
    the top. Wires to or from a subdiagram's exported port are listed at the level they
    are made (the subdiagram's own wires appear with its inside systems)."""
    out = []
    for (sink, in_index), (source, out_index) in diagram.connection_map().items():
        out.append((
            (*prefix, source.get_name()), source.get_output_port(out_index).get_name(),
            (*prefix, sink.get_name()), sink.get_input_port(in_index).get_name(),
        ))
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            out.extend(connections(system, (*prefix, system.get_name())))
    return out


def side_of(path, prefixes=("giver", "receiver")) -> str | None:
    """The side (``giver`` or ``receiver``) of a system path, or None (station, loggers)."""
    for name in path:
        for p in prefixes:
            if name == p or name.startswith(p + "_") or name.startswith(p + "."):
                return p
    return None


def cross_reads(diagram: Diagram, reader: str = "giver", source: str = "receiver") -> list:
    """The wires along which a ``reader``-side system reads a ``source``-side output."""
    return [
        c for c in connections(diagram)
        if side_of(c[2]) == reader and side_of(c[0]) == source
    ]
