"""What both arms' controllers are made of: the arm's constants, the pose DS, the arm's
differential IK and the gripper command.

:class:`ArmConstants` is everything a controller knows of its arm besides the station's
ports (numbers a hardware station gives alike); :func:`load_pose_ds` the pose DS of a model;
:func:`AddArmDifferentialIK` and :func:`AddArmGripperCommand` add the two command chains that
end in a station input (``desired_state``, ``gripper.desired_state``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from handover_drake.ds import GMRDynamicalSystem, PoseDS, load_model
from handover_drake.errors import ModelError
from handover_drake.resources import default_model_path
from handover_drake.scenario.station import Station, add_control_arm
from handover_drake.systems import GripperCommand
from handover_drake.systems.ik import AddDifferentialIK

#: Sample period of the logs, s (also that of the receiver's wrist load, which is logged).
LOG_PERIOD = 0.01


@dataclasses.dataclass(frozen=True)
class ArmConstants:
    """What a controller knows of its arm and gripper besides the station's ports."""

    X_W_base: RigidTransform
    gripper_mass: float  #: kg, the part the wrist weld carries
    gravity: np.ndarray  #: world, m/s²
    finger_open: np.ndarray  #: finger targets of an open grip, m
    finger_closed: np.ndarray  #: finger targets of a force-limited grip on the object, m
    object_half_width: float = 0.0  #: the object's half width between the fingers, m
    #: The fingers' position-control stiffness, N/m (0: unknown, no light hold).
    finger_stiffness: float = 0.0

    @classmethod
    def of(cls, station: Station, who: str) -> ArmConstants:
        """The constants of ``who`` (``giver`` / ``receiver``) of a station."""
        X = station.X_W_giver_base if who == "giver" else station.X_W_receiver_base
        gripper = station.giver_gripper if who == "giver" else station.receiver_gripper
        plant = station.plant
        gains = [plant.get_joint_actuator(i).get_controller_gains().p
                 for i in plant.GetJointActuatorIndices(gripper)]
        return cls(X, station.gripper_mass, station.gravity, station.finger_positions(False),
                   station.finger_positions(True), float(station.object_half_width),
                   float(min(gains)) if gains else 0.0)


def load_pose_ds(model, scenario, speed_scale: float):
    """A PoseDS of a model path or object (default: the shipped default model)."""
    if model is None:
        path = default_model_path()
        if not Path(path).is_file():
            raise ModelError(
                f"the shipped default model {path} is missing; train one with "
                "`handover-drake train --preset default` or pass --model PATH"
            )
        model = load_model(path)
    elif not isinstance(model, GMRDynamicalSystem):
        model = load_model(model)
    return PoseDS(model, mirroring=scenario.mirroring, speed_scale=speed_scale)


def AddArmDifferentialIK(builder, scenario, X_W_base, q0, twist_port, who: str):
    """Differential IK of one arm on its own control plant: ``twist_port`` in, the arm's
    desired joint state out (exported as ``desired_state``)."""
    s = scenario
    control_plant, control_grasp = add_control_arm(X_W_base)
    ik = AddDifferentialIK(
        builder, control_plant, control_grasp, s.control_period, q0, name=f"{who}_diff_ik",
        max_hand_speed=s.max_hand_speed, max_hand_rotation_speed=s.max_hand_rotation_speed,
        integration_step=s.plant.time_step,
        max_joint_acceleration=s.max_joint_acceleration or math.inf,
    )
    builder.Connect(twist_port, ik.GetInputPort("twist_command"))
    builder.ExportOutput(ik.GetOutputPort("state_desired"), "desired_state")
    return ik


def AddArmGripperCommand(builder, arm: ArmConstants, name: str, *, closing_speed, opening_speed,
                      time_step, initially_closed, free_closing_speed: float = 0.0,
                      contact_clearance: float = 0.0, light_hold: bool = False):
    """Add a :class:`GripperCommand` for ``arm``'s fingers, exporting its ``desired_state``
    as ``gripper.desired_state`` (and, with ``light_hold``, its finger-state input as
    ``gripper.state``: the light hold squeezes from where the fingers are)."""
    # Two-speed closing (fast while clear of the object) when the object's width is known.
    two_speed = free_closing_speed > 0.0 and arm.object_half_width > 0.0
    system = builder.AddNamedSystem(name, GripperCommand(
        arm.finger_open, arm.finger_closed, closing_speed=closing_speed,
        opening_speed=opening_speed, time_step=time_step, initially_closed=initially_closed,
        free_closing_speed=free_closing_speed if two_speed else None,
        contact_positions=np.full_like(arm.finger_open, arm.object_half_width
                                       + contact_clearance) if two_speed else None,
        finger_stiffness=arm.finger_stiffness if light_hold else None))
    if light_hold:  # the fingers' own sensing: the light hold squeezes from where they are
        builder.ExportInput(system.GetInputPort("finger_state"), "gripper.state")
    builder.ExportOutput(system.GetOutputPort("desired_state"), "gripper.desired_state")
    return system
