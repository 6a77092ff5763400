"""Fault systems spliced into the controllers (the settings: :mod:`handover_drake.scenario.faults`).

:func:`add_giver_faults` and :func:`add_receiver_faults` insert the systems of
:mod:`handover_drake.systems.faults` into a controller under construction, each on the wire
it falsifies, and return them in typed records (fields ``None`` where the fault is off).
"""

from __future__ import annotations

import dataclasses

from handover_drake.errors import ScenarioError
from handover_drake.scenario.faults import check_fault_config, receiver_pull_settings
from handover_drake.systems.faults import (
    AddLoadSensorFaults,
    LoadSensorFaults,
    ReceiverEarlyPull,
    ReceiverGripFaults,
    ReceiverStartDelay,
)


@dataclasses.dataclass
class GiverFaults:
    """The giver's fault systems (``None``: that fault is off)."""

    load_sensor: LoadSensorFaults | None = None


@dataclasses.dataclass
class ReceiverFaults:
    """The receiver's fault systems (``None``: that fault is off)."""

    start_delay: ReceiverStartDelay | None = None
    lets_go: ReceiverGripFaults | None = None
    early_pull: ReceiverEarlyPull | None = None


def add_giver_faults(builder, scenario, *, giver_load, release) -> GiverFaults:
    """Insert the giver-side fault systems of ``scenario.faults`` into the giver's controller.

    Call once its connections are made. ``load_sensor`` faults replace the wire
    ``giver_wrist_load.load -> release_logic.load``. ``perception`` faults are the settings
    of both controllers' cameras (``HandPerception``), not systems of their own. A fault
    that cannot be realised in this scenario raises :class:`ScenarioError`.
    """
    f = check_fault_config(scenario.faults)
    if not f.load_sensor.is_active():
        return GiverFaults()
    return GiverFaults(load_sensor=AddLoadSensorFaults(
        builder, giver_load.GetOutputPort("load"), release.GetInputPort("load"),
        config=f.load_sensor, period=scenario.sensing_period, seed=f.seed,
    ))


def add_receiver_faults(
    builder, scenario, *, grasp_logic, receiver_gripper, receiver_ds, receiver_ik=None
) -> ReceiverFaults:
    """Insert the receiver-side fault systems of ``scenario.faults`` into its controller.

    Call once its connections are made: each fault system replaces the wire it sits on
    (``builder.Disconnect`` then two ``Connect``). ``receiver_ik`` is the arm receiver's
    ``receiver_diff_ik`` (None for a floating hand). ``never_pulls`` and
    ``pull_speed_scale`` are not handled here: they are parameters of the receiver's grasp
    logic (see :func:`receiver_pull_settings`). A fault that cannot be realised in this
    scenario raises :class:`ScenarioError` rather than being ignored.
    """
    f = check_fault_config(scenario.faults)
    added = ReceiverFaults()
    r = f.receiver
    if r.start_delay > 0.0:
        if receiver_ik is None:
            raise ScenarioError(
                f"faults.receiver.start_delay needs an arm receiver; receiver.behaviour "
                f"{scenario.receiver.behaviour!r} follows a recording or a script"
            )
        system = builder.AddNamedSystem("receiver_start_delay", ReceiverStartDelay(r.start_delay))
        builder.Connect(system.get_output_port(), receiver_ds.GetInputPort("speed_scale"))
        added.start_delay = system
    if r.lets_go_after >= 0.0:
        system = builder.AddNamedSystem(
            "receiver_grip_faults", ReceiverGripFaults(r.lets_go_after, r.regrasp_after)
        )
        grip, consumer = grasp_logic.GetOutputPort("grip"), receiver_gripper.GetInputPort("grip")
        builder.Disconnect(grip, consumer)
        builder.Connect(grip, system.GetInputPort("grip"))
        builder.Connect(
            grasp_logic.GetOutputPort("event_times"), system.GetInputPort("event_times")
        )
        builder.Connect(system.GetOutputPort("grip"), consumer)
        added.lets_go = system
    if r.pulls_before_closed:
        if receiver_ik is None:
            raise ScenarioError(
                "faults.receiver.pulls_before_closed needs an arm receiver; receiver.behaviour "
                f"{scenario.receiver.behaviour!r} follows a recording or a script"
            )
        system = builder.AddNamedSystem(
            "receiver_early_pull",
            ReceiverEarlyPull(receiver_pull_settings(scenario)[1], grasp_logic.pull_direction),
        )
        twist, consumer = grasp_logic.GetOutputPort("twist"), receiver_ik.GetInputPort(
            "twist_command")
        builder.Disconnect(twist, consumer)
        builder.Connect(twist, system.GetInputPort("twist"))
        builder.Connect(grasp_logic.GetOutputPort("phase"), system.GetInputPort("phase"))
        builder.Connect(system.GetOutputPort("twist"), consumer)
        added.early_pull = system
    if added.lets_go is not None and receiver_ik is not None:
        # The hand that let go stays still until it grasps again (then pulls on).
        lets_go = added.lets_go
        source = (added.early_pull.GetOutputPort("twist")
                  if added.early_pull is not None else grasp_logic.GetOutputPort("twist"))
        consumer = receiver_ik.GetInputPort("twist_command")
        builder.Disconnect(source, consumer)
        builder.Connect(source, lets_go.GetInputPort("twist"))
        builder.Connect(lets_go.GetOutputPort("twist"), consumer)
    return added
