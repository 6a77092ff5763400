"""The full handover diagram of a scenario: the station and one controller per arm.

As Drake users build theirs (RussTedrake/manipulation's ``MakeHardwareStation``):
:func:`~handover_drake.scenario.station.MakeStation` gives the station subdiagram (plant,
scene graph, arms, grippers, object, sensors) with named ports;
:func:`~handover_drake.scenario.giver_controller.MakeGiverController` and
:func:`~handover_drake.scenario.receiver_controller.MakeReceiverController` give one
controller subdiagram per arm; :func:`build_handover` runs the scenario's pre-flight, adds
the three, wires each controller's declared inputs and outputs to the station's ports by
the tables below (never to each other: the giver sees the receiver through its camera and
its wrist only), adds the loggers and audits the result: any input port left unconnected
that its system does not declare optional is an error
(:func:`~handover_drake.scenario.wiring.check_inputs_wired`). Every system is named;
``diagram --depth 1`` draws the three boxes, ``--depth 2`` their insides.
"""

from __future__ import annotations

import dataclasses

from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from handover_drake.errors import HandoverError
from handover_drake.scenario.controller_parts import LOG_PERIOD, ArmConstants, load_pose_ds
from handover_drake.scenario.giver_controller import GiverController, MakeGiverController
from handover_drake.scenario.graphviz import LOG_MULTIPLEXER_NAME, diagram_to_svg
from handover_drake.scenario.preflight import preflight
from handover_drake.scenario.receiver_controller import (
    MakeReceiverController,
    ReceiverController,
)
from handover_drake.scenario.station import AddStation, Station
from handover_drake.scenario.wiring import (
    check_inputs_wired,
    connect_inputs,
    connect_outputs,
    input_port,
    output_port,
)
from handover_drake.systems.contacts import ObjectContactForces
from handover_drake.systems.load_estimator import WristLoadEstimator
from handover_drake.systems.receiver_grasp import ReceiverGraspLogic
from handover_drake.systems.release import ReleaseLogic

#: The station output each controller input reads, per arm (the simulated station; a
#: hardware station has its own table, :mod:`handover_drake.hardware.station`).
STATION_SOURCES = {
    "giver": {
        "hand_pose": "giver.hand_pose",
        "wrist_wrench": "giver.wrist_wrench",
        "gripper.state": "giver.gripper.state",
        "receiver_hand_pose": "receiver.hand_pose",  # what the giver's camera looks at
    },
    "receiver": {
        "hand_pose": "receiver.hand_pose",
        "object_pose": "object_pose",  # what the receiver's camera looks at
        "gripper.force": "receiver.gripper.force",
        "gripper.width": "receiver.gripper.width",
        "wrist_wrench": "receiver.wrist_wrench",
        "state_estimated": "receiver.state_estimated",
    },
}
#: The station input each controller output drives, per arm (only those the controller has:
#: a floating hand has no ``feedforward_torque``).
STATION_SINKS = {
    "giver": {"desired_state": "giver.desired_state",
              "gripper.desired_state": "giver.gripper.desired_state"},
    "receiver": {"desired_state": "receiver.desired_state",
                 "gripper.desired_state": "receiver.gripper.desired_state",
                 "feedforward_torque": "receiver.feedforward_torque"},
}


@dataclasses.dataclass
class HandoverDiagram:
    """The built diagram and the systems whose outputs and states make up the result."""

    diagram: Diagram
    station: Station
    scenario: object
    giver: GiverController
    receiver: ReceiverController
    contact_forces: ObjectContactForces
    #: The one log of every signal, and its layout: the logged signals' names and sizes, in
    #: the order of the log's columns.
    log: VectorLogSink
    log_layout: tuple


def wire_controller(builder, station: Station, controller, who: str) -> None:
    """Wire ``controller``'s declared inputs from the station's outputs and its outputs to
    the station's inputs (:data:`STATION_SOURCES`, :data:`STATION_SINKS`); a port missing
    on either side is an error naming it."""
    sources = {}
    for port in controller.inputs.required:
        if port not in STATION_SOURCES[who]:
            raise HandoverError(
                f"{controller.diagram.get_name()} needs its input {port!r}, which no station "
                "port feeds (scenario/builder.py STATION_SOURCES)")
        sources[port] = output_port(station.diagram, STATION_SOURCES[who][port])
    connect_inputs(builder, sources, controller.diagram, controller.inputs)
    sinks = {port: input_port(station.diagram, name) for port, name in STATION_SINKS[who].items()
             if controller.diagram.HasOutputPort(port)}
    connect_outputs(builder, controller.diagram, sinks)


def build_handover(scenario, model=None, meshcat=None) -> HandoverDiagram:
    """Build the diagram of ``scenario`` with the pose DS ``model`` (path, model or None),
    after its pre-flight (:func:`~handover_drake.scenario.preflight.preflight`)."""
    preflight(scenario)
    builder = DiagramBuilder()
    station = AddStation(builder, scenario)
    giver_pose_ds = load_pose_ds(model, scenario, scenario.giver.speed_scale)
    receiver_pose_ds = load_pose_ds(giver_pose_ds.model, scenario, scenario.receiver.speed_scale)
    giver = MakeGiverController(scenario, giver_pose_ds, ArmConstants.of(station, "giver"))
    receiver = MakeReceiverController(scenario, receiver_pose_ds,
                                      ArmConstants.of(station, "receiver"))
    builder.AddSystem(giver.diagram)
    builder.AddSystem(receiver.diagram)
    # No wire from the receiver's controller reaches the giver's: the giver sees the
    # receiver only through the station's hand pose (its camera) and its own wrist.
    wire_controller(builder, station, giver, "giver")
    wire_controller(builder, station, receiver, "receiver")
    if meshcat is not None:
        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        params.publish_period = 1.0 / 30.0
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, station.diagram.GetOutputPort("query_object"), meshcat, params
        )
        visualizer.set_name("meshcat_visualizer")
    contacts = _add_contact_forces(builder, station)
    log, layout = _add_log(builder, station, giver, receiver, contacts)
    diagram = builder.Build()
    diagram.set_name(f"handover_{scenario.name}")
    check_inputs_wired(diagram, {"station": station.inputs, "giver_controller": giver.inputs,
                                 receiver.diagram.get_name(): receiver.inputs})
    return HandoverDiagram(
        diagram=diagram, station=station, scenario=scenario, giver=giver, receiver=receiver,
        contact_forces=contacts, log=log, log_layout=layout,
    )


def _add_log(builder, station: Station, giver: GiverController,
             receiver: ReceiverController, contacts):
    """One log of every signal: the station's poses and states, the controllers' commands
    and state vectors (the load estimates and phases are read from those:
    :data:`LOG_STATE_FIELDS`), gathered by a Multiplexer (C++) into one log sink. Returns
    ``(log sink, layout)``."""
    station_out, giver_out = station.diagram.GetOutputPort, giver.diagram.GetOutputPort
    receiver_out = receiver.diagram.GetOutputPort
    logged = {
        "giver_pose": station_out("giver.hand_pose"),
        "receiver_pose": station_out("receiver.hand_pose"),
        "object_pose": station_out("object_pose"),
        "giver_twist_command": giver_out("twist_command"),
        "receiver_twist_command": receiver_out("twist_command"),
        "giver_load_state": giver_out("load_state"),
        "receiver_load_state": receiver_out("load_state"),
        "giver_fingers": station_out("giver.gripper.state"),
        "receiver_fingers": station_out("receiver.gripper.state"),
        "release_state": giver_out("release_state"),
        "receiver_grasp_state": receiver_out("grasp_state"),
        # The joint-level commands (desired states of the arms and grippers).
        "giver_reference": giver_out("desired_state"),
        "receiver_reference": receiver_out("desired_state"),
        "giver_gripper_reference": giver_out("gripper.desired_state"),
        "receiver_gripper_reference": receiver_out("gripper.desired_state"),
        # The measured joint states of the arms (the receiver's: its arm's or its mount's).
        "giver_joints": station_out("giver.state_estimated"),
        "receiver_joints": station_out("receiver.state_estimated"),
        "giver_joint_grasp": giver_out("joint_grasp"),
        "contact_forces": contacts.GetOutputPort("forces"),
        # What the run's MCAP log adds: the wrist wrenches, the gripper openings and the
        # receiver's hand as the giver's camera delivers it (late, noisy, held in dropouts).
        "giver_wrist_wrench": station_out("giver.wrist_wrench"),
        "receiver_wrist_wrench": station_out("receiver.wrist_wrench"),
        "giver_gripper_width": station_out("giver.gripper.width"),
        "receiver_gripper_width": station_out("receiver.gripper.width"),
        "perceived_receiver_pose": giver_out("perceived_receiver_hand_pose"),
        "perceived_receiver_tracking": giver_out("perceived_receiver_hand_tracking"),
        "perceived_receiver_age": giver_out("perceived_receiver_hand_age"),
    }
    layout = tuple((name, port.size()) for name, port in logged.items())
    mux = builder.AddNamedSystem(LOG_MULTIPLEXER_NAME, Multiplexer([n for _, n in layout]))
    for i, port in enumerate(logged.values()):
        builder.Connect(port, mux.get_input_port(i))
    log = LogVectorOutput(mux.get_output_port(), builder, LOG_PERIOD)
    log.set_name("log_signals")
    return log, layout


#: Signals of the logs read from a logged state vector: ``name: (state, index)``.
LOG_STATE_FIELDS = {
    "giver_load": ("giver_load_state", WristLoadEstimator.LOAD_INDEX),
    "receiver_load": ("receiver_load_state", WristLoadEstimator.LOAD_INDEX),
    "release_phase": ("release_state", ReleaseLogic.PHASE_INDEX),
    "receiver_phase": ("receiver_grasp_state", ReceiverGraspLogic.PHASE_INDEX),
}


def split_log(data, layout, t) -> dict:
    """The logged signals by name from the log's rows ``data`` (T, Σ sizes) and its
    ``layout``: every logged port's columns, and the :data:`LOG_STATE_FIELDS` (1-D)
    instead of the state vectors they are read from."""
    logs, start = {}, 0
    for name, size in layout:
        logs[name] = data[:, start:start + size]
        start += size
    for name, (state, index) in LOG_STATE_FIELDS.items():
        logs[name] = logs.pop(state)[:, index]
    logs["t"] = t
    return logs


#: Groups of bodies whose contact forces on the object are logged (the outcome's evidence);
#: ``floor`` is the whole environment: the floor and, where the scene has them, the table
#: and the pedestals (a dropped object that lands on the table has been dropped too).
CONTACT_GROUPS = ("giver_left_finger", "giver_right_finger", "giver_palm",
                  "receiver_left_finger", "receiver_right_finger", "receiver_palm", "floor")


def _add_contact_forces(builder, station: Station):
    plant = station.plant
    groups = {}
    for who, gripper in (("giver", station.giver_gripper), ("receiver", station.receiver_gripper)):
        for body in ("left_finger", "right_finger", "palm"):
            groups[f"{who}_{body}"] = [plant.GetBodyByName(body, gripper)]
    groups["floor"] = [plant.world_body()] + [
        plant.get_body(index)
        for name in ("table", "giver::pedestal", "receiver::pedestal")
        if plant.HasModelInstanceNamed(name)
        for index in plant.GetBodyIndices(plant.GetModelInstanceByName(name))]
    assert tuple(groups) == CONTACT_GROUPS
    system = builder.AddNamedSystem(
        "object_contact_forces", ObjectContactForces(plant, station.object_body, groups,
                                                     LOG_PERIOD))
    builder.Connect(station.diagram.GetOutputPort("contact_results"),
                    system.GetInputPort("contact_results"))
    return system


def all_systems(diagram) -> list:
    """Every system of ``diagram``, subdiagrams and their insides included (depth first)."""
    out = []
    for system in diagram.GetSystems():
        out.append(system)
        if isinstance(system, Diagram):
            out.extend(all_systems(system))
    return out


def diagram_svg(scenario, model=None, max_depth: int = 1) -> str:
    """SVG text of the scenario's diagram, log sinks included (Graphviz ``dot`` through
    pydot; :func:`handover_drake.scenario.graphviz.diagram_to_svg` draws them on request)."""
    return diagram_to_svg(build_handover(scenario, model).diagram, max_depth=max_depth,
                          with_loggers=True)


__all__ = ["HandoverDiagram", "all_systems", "build_handover", "diagram_svg"]
