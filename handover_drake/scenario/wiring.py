"""Who reads whom in a diagram: explicit wiring, its audit, and the check that no oracle
reaches the giver.

Wiring. A controller declares its exported inputs (:class:`ControllerInputs`: the ones
that must be wired and the ones that may stay unwired, each with what "unwired" means);
:func:`connect_inputs` and :func:`connect_outputs` wire them to a station's ports by
name and raise :class:`~handover_drake.errors.HandoverError` naming any port that is
missing on either side, so a renamed port fails the build instead of switching a signal
off. After the build, :func:`check_inputs_wired` audits every input port of every
system: a port left unconnected must be declared optional by its system's class
(``OPTIONAL_INPUTS``, a ``{port: what unwired means}`` dict) or by its subdiagram's
declaration; Drake's own ``MultibodyPlant`` and ``SceneGraph`` inputs are the station's
business (it exports those the controllers drive).

Oracles. A giver-side system may read only what a real robot has: its joints, its wrist
force, a perceived pose of the other hand. :func:`connections` lists every wire of a
diagram, nested subdiagrams included, as ``(source path, output port, sink path, input
port)``; :func:`cross_reads` keeps the wires from a system of one side to a system of the
other. A system's side is the first of its path's names that starts with a side's prefix
(so a controller subdiagram ``giver_controller`` makes everything inside it giver-side);
the station (plant, sensors, cameras' inputs) belongs to neither.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, InputPortIndex

from handover_drake.errors import HandoverError


@dataclasses.dataclass(frozen=True)
class ControllerInputs:
    """The exported input ports of a controller or station diagram.

    ``required``: every one must be wired. ``optional``: may stay unwired; the value says
    what the diagram does then (e.g. ``"1: full speed"``).
    """

    required: tuple[str, ...]
    optional: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def check_against(self, diagram: Diagram) -> None:
        """Every exported input of ``diagram`` is declared, and every declared one exists."""
        exported = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
        declared = set(self.required) | set(self.optional)
        if exported - declared:
            raise HandoverError(
                f"{diagram.get_name()} exports input(s) {sorted(exported - declared)} that it "
                "does not declare required or optional")
        if declared - exported:
            raise HandoverError(
                f"{diagram.get_name()} declares input(s) {sorted(declared - exported)} that it "
                "does not export")


def connect_inputs(builder, sources: Mapping[str, object], diagram: Diagram,
                   inputs: ControllerInputs) -> None:
    """Wire every required input of ``diagram`` from ``sources`` (input name -> an output
    port), and the optional ones that ``sources`` names."""
    name = diagram.get_name()
    for port in inputs.required:
        if port not in sources:
            raise HandoverError(f"{name} needs its input {port!r} wired, and nothing feeds it")
    for port, source in sources.items():
        if port not in inputs.required and port not in inputs.optional:
            raise HandoverError(f"{name} has no input {port!r} to wire")
        builder.Connect(source, diagram.GetInputPort(port))


def output_port(diagram: Diagram, name: str):
    """``diagram``'s output port ``name``; a missing one is an error naming both."""
    if not diagram.HasOutputPort(name):
        raise HandoverError(f"{diagram.get_name()} has no output port {name!r}")
    return diagram.GetOutputPort(name)


def input_port(diagram: Diagram, name: str):
    """``diagram``'s input port ``name``; a missing one is an error naming both."""
    if not diagram.HasInputPort(name):
        raise HandoverError(f"{diagram.get_name()} has no input port {name!r}")
    return diagram.GetInputPort(name)


def connect_outputs(builder, diagram: Diagram, sinks: Mapping[str, object]) -> None:
    """Wire each output ``name`` of ``diagram`` to ``sinks[name]`` (an input port)."""
    for port, sink in sinks.items():
        builder.Connect(output_port(diagram, port), sink)


def unwired_inputs(diagram: Diagram, prefix: tuple = ()) -> list[tuple[tuple, str, object]]:
    """``(system path, input port name, system)`` of every input port inside ``diagram``
    (nested subdiagrams included) that is neither connected nor exported."""
    wired = {(s.get_name(), int(i)) for (s, i) in diagram.connection_map()}
    for k in range(diagram.num_input_ports()):
        wired.update((s.get_name(), int(i))
                     for s, i in diagram.GetInputPortLocators(InputPortIndex(k)))
    out = []
    for system in diagram.GetSystems():
        path = (*prefix, system.get_name())
        out += [(path, system.get_input_port(i).get_name(), system)
                for i in range(system.num_input_ports())
                if (system.get_name(), i) not in wired]
        if isinstance(system, Diagram):
            out += unwired_inputs(system, path)
    return out


def check_inputs_wired(diagram: Diagram, declared: Mapping[str, ControllerInputs]) -> None:
    """Raise :class:`HandoverError` listing every unconnected input port of ``diagram``
    that no one declared optional: a leaf system through its class's ``OPTIONAL_INPUTS``,
    a subdiagram (by name) through ``declared``."""
    bad = []
    for path, port, system in unwired_inputs(diagram):
        if isinstance(system, MultibodyPlant | SceneGraph):
            continue
        if isinstance(system, Diagram):
            allowed = declared.get(system.get_name(), ControllerInputs(())).optional
        else:
            allowed = getattr(type(system), "OPTIONAL_INPUTS", {})
        if port not in allowed:
            bad.append(f"{'/'.join(path)}.{port}")
    if bad:
        raise HandoverError(
            f"input port(s) left unconnected that their systems do not declare optional: "
            f"{', '.join(bad)}; wire them (scenario/builder.py) or declare them optional")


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
