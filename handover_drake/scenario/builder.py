"""The full handover diagram of a scenario: the station and one controller per arm.

As Drake users build theirs (RussTedrake/manipulation's ``MakeHardwareStation``):
:func:`~handover_drake.scenario.station.MakeStation` gives the station subdiagram (plant,
scene graph, arms, grippers, object, sensors) with named ports;
:func:`~handover_drake.scenario.controllers.MakeGiverController` and
:func:`~handover_drake.scenario.controllers.MakeReceiverController` give one controller
subdiagram per arm; :func:`build_handover` adds the three, connects the controllers to
the station's ports (never to each other: the giver sees the receiver through its camera
and its wrist only), and adds the loggers. Every system is named; ``diagram --depth 1``
draws the three boxes, ``--depth 2`` their insides.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from handover_drake.scenario import station as st
from handover_drake.scenario.controllers import (  # noqa: F401  (re-exported)
    KTH_GRASP_FRAME,
    LOG_PERIOD,
    ArmConstants,
    MakeGiverController,
    MakeReceiverController,
    grasp_offset,
    hand_target_offset,
    load_pose_ds,
    replay_poses,
)
from handover_drake.scenario.graphviz import LOG_MULTIPLEXER_NAME
from handover_drake.scenario.graphviz import diagram_to_svg as render_diagram
from handover_drake.systems.contacts import ObjectContactForces
from handover_drake.systems.coordinator import GiverCoordinator
from handover_drake.systems.load_estimator import WristLoadEstimator
from handover_drake.systems.receiver import ReceiverGraspLogic
from handover_drake.systems.release import ReleaseLogic


@dataclasses.dataclass
class HandoverDiagram:
    """The built diagram and the systems whose outputs and states make up the result.

    ``systems`` holds the controllers' systems by role (``release``, ``grasp_logic``,
    ``giver_ds``, ...), plus ``station``, ``giver_controller`` and ``receiver_controller``
    (the subdiagrams).
    """

    diagram: object
    station: st.Station
    scenario: object
    giver_q0: np.ndarray
    receiver_q0: np.ndarray
    systems: dict
    loggers: dict
    #: The logged signals' names and sizes, in the order of the log's columns.
    log_layout: tuple = ()


#: Wires between the station and the controllers: (station port, controller port).
GIVER_WIRES = (
    ("giver.hand_pose", "hand_pose"),
    ("giver.wrist_wrench", "wrist_wrench"),
    ("giver.gripper.state", "gripper.state"),
    ("receiver.hand_pose", "receiver_hand_pose"),
)
RECEIVER_WIRES = (
    ("receiver.hand_pose", "hand_pose"),
    ("object_pose", "object_pose"),  # the receiver's eyes on the object
    ("receiver.gripper.force", "gripper.force"),
    ("receiver.gripper.width", "gripper.width"),
    ("receiver.wrist_wrench", "wrist_wrench"),
)


def _connect(builder, source, source_port: str, sink, sink_port: str) -> None:
    if sink.HasInputPort(sink_port):
        builder.Connect(source.GetOutputPort(source_port), sink.GetInputPort(sink_port))


def build_handover(scenario, model=None, meshcat=None) -> HandoverDiagram:
    """Build the diagram of ``scenario`` with the pose DS ``model`` (path, model or None)."""
    s = scenario
    builder = DiagramBuilder()
    station = st.AddStation(builder, s)
    giver_pose_ds = load_pose_ds(model, s, s.giver.speed_scale)
    receiver_pose_ds = load_pose_ds(giver_pose_ds.model, s, s.receiver.speed_scale)
    giver = MakeGiverController(s, giver_pose_ds, ArmConstants.of(station, "giver"))
    receiver = MakeReceiverController(s, receiver_pose_ds, ArmConstants.of(station, "receiver"))
    sd, gd, rd = station.diagram, builder.AddSystem(giver.diagram), builder.AddSystem(
        receiver.diagram)

    for who, controller, wires in (("giver", gd, GIVER_WIRES), ("receiver", rd, RECEIVER_WIRES)):
        for station_port, controller_port in wires:
            _connect(builder, sd, station_port, controller, controller_port)
        for port in ("desired_state", "gripper.desired_state"):
            builder.Connect(controller.GetOutputPort(port), sd.GetInputPort(f"{who}.{port}"))
    # No wire from the receiver's controller reaches the giver's: the giver sees the
    # receiver only through the station's hand pose (its camera) and its own wrist.
    if rd.HasInputPort("state_estimated"):  # the compliant arm receiver's torques
        builder.Connect(sd.GetOutputPort("receiver.state_estimated"),
                        rd.GetInputPort("state_estimated"))
        builder.Connect(rd.GetOutputPort("feedforward_torque"),
                        sd.GetInputPort("receiver.feedforward_torque"))

    if meshcat is not None:
        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        params.publish_period = 1.0 / 30.0
        vis = MeshcatVisualizer.AddToBuilder(
            builder, sd.GetOutputPort("query_object"), meshcat, params
        )
        vis.set_name("meshcat_visualizer")

    contacts = _add_contact_forces(builder, station, sd)
    # The pose system's outputs, the plant's states and the controllers' state vectors
    # (the load estimates and the phases are read from those: :data:`LOG_STATE_FIELDS`).
    logged = {
        "giver_pose": sd.GetOutputPort("giver.hand_pose"),
        "receiver_pose": sd.GetOutputPort("receiver.hand_pose"),
        "object_pose": sd.GetOutputPort("object_pose"),
        "giver_twist_command": gd.GetOutputPort("twist_command"),
        "receiver_twist_command": rd.GetOutputPort("twist_command"),
        "giver_load_state": gd.GetOutputPort("load_state"),
        "receiver_load_state": rd.GetOutputPort("load_state"),
        "giver_fingers": sd.GetOutputPort("giver.gripper.state"),
        "receiver_fingers": sd.GetOutputPort("receiver.gripper.state"),
        "release_state": gd.GetOutputPort("release_state"),
        "receiver_grasp_state": rd.GetOutputPort("grasp_state"),
        # The joint-level commands (desired states of the arms and grippers).
        "giver_reference": gd.GetOutputPort("desired_state"),
        "receiver_reference": rd.GetOutputPort("desired_state"),
        "giver_gripper_reference": gd.GetOutputPort("gripper.desired_state"),
        "receiver_gripper_reference": rd.GetOutputPort("gripper.desired_state"),
        # The measured joint states of the arms (the receiver's: its arm's or its mount's).
        "giver_joints": sd.GetOutputPort("giver.state_estimated"),
        "receiver_joints": sd.GetOutputPort("receiver.state_estimated"),
        "giver_joint_grasp": gd.GetOutputPort("joint_grasp"),
        "contact_forces": contacts.GetOutputPort("forces"),
        # What the run's MCAP log adds: the wrist wrenches, the gripper openings and the
        # receiver's hand as the giver's camera delivers it (late, noisy, held in dropouts).
        "giver_wrist_wrench": sd.GetOutputPort("giver.wrist_wrench"),
        "receiver_wrist_wrench": sd.GetOutputPort("receiver.wrist_wrench"),
        "giver_gripper_width": sd.GetOutputPort("giver.gripper.width"),
        "receiver_gripper_width": sd.GetOutputPort("receiver.gripper.width"),
        "perceived_receiver_pose": gd.GetOutputPort("perceived_receiver_hand_pose"),
        "perceived_receiver_tracking": gd.GetOutputPort("perceived_receiver_hand_tracking"),
        "perceived_receiver_age": gd.GetOutputPort("perceived_receiver_hand_age"),
    }
    # One log of every signal: a Multiplexer (C++) into one log sink.
    layout = tuple((name, port.size()) for name, port in logged.items())
    mux = builder.AddNamedSystem(LOG_MULTIPLEXER, Multiplexer([n for _, n in layout]))
    for i, port in enumerate(logged.values()):
        builder.Connect(port, mux.get_input_port(i))
    logger = LogVectorOutput(mux.get_output_port(), builder, LOG_PERIOD)
    logger.set_name("log_signals")
    loggers = {"signals": logger}
    systems = {**giver.systems, **receiver.systems,
               "station": sd, "giver_controller": gd, "receiver_controller": rd}
    diagram = builder.Build()
    diagram.set_name(f"handover_{s.name}")
    return HandoverDiagram(
        diagram=diagram, station=station, scenario=s, giver_q0=giver.q0,
        receiver_q0=receiver.q0, systems=systems, loggers=loggers, log_layout=layout,
    )


#: Name of the Multiplexer that gathers the logged signals (hidden in the drawings with
#: the log sink, :mod:`handover_drake.scenario.graphviz`).
LOG_MULTIPLEXER = LOG_MULTIPLEXER_NAME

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


def _add_contact_forces(builder, station, sd):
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
    builder.Connect(sd.GetOutputPort("contact_results"), system.GetInputPort("contact_results"))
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
    """SVG text of the scenario's diagram (Graphviz ``dot`` through pydot)."""
    return diagram_to_svg(build_handover(scenario, model).diagram, max_depth)


def diagram_to_svg(diagram, max_depth: int = 1) -> str:
    """SVG text of a built Drake ``diagram``, log sinks included (Graphviz ``dot`` through
    pydot; :func:`handover_drake.scenario.graphviz.diagram_to_svg` hides them)."""
    return render_diagram(diagram, max_depth=max_depth, with_loggers=True)


__all__ = [
    "GiverCoordinator", "HandoverDiagram", "all_systems", "build_handover", "diagram_svg",
    "diagram_to_svg", "grasp_offset", "hand_target_offset", "load_pose_ds", "replay_poses",
]
