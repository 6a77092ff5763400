"""Settings of the hardware controller that the simulation does not have, read from YAML.

``handover-drake hardware --hardware-config FILE`` (and ``mock-robot``, for the F/T sensor)
reads a :class:`HardwareConfig` with ``pydrake.common.yaml.yaml_load_typed``; every key is
optional, unknown keys and wrong types are errors::

    # handover-drake hardware settings (all optional)
    max_pose_age: 0.1            # s
    max_status_age: 0.05         # s
    ft_channel: WRIST_FT         # lcmt_force_torque: the wrist load from an F/T sensor
    ft_sensor_in_flange: {xyz: [0, 0, 0.02], rpy_deg: [0, 0, 0]}
    max_ft_age: 0.05             # s
"""

# No ``from __future__ import annotations``: Drake's YAML reader needs real field types.
import dataclasses
import math
from pathlib import Path

from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform

from handover_drake.errors import HandoverError
from handover_drake.scenario.config import PoseConfig
from handover_drake.scenario.frames import pose_from_config


@dataclasses.dataclass
class HardwareConfig:
    """Settings of the hardware controller that the simulation does not have."""

    #: Command period (the robot's status period), s.
    command_period: float = 0.005
    #: The hand pose may be this old before the giver decelerates and holds, s.
    max_pose_age: float = 0.1
    #: The robot status may be this old before the commands hold, s.
    max_status_age: float = 0.05
    #: Deceleration of the DS twist to rest on a fault, and its ramp back, s.
    deceleration_time: float = 0.3
    resume_time: float = 0.5
    #: Joint acceleration limit, rad/s², and the fraction of the model's velocity limits and
    #: the margin inside its position limits (rad) that commands may use.
    max_joint_acceleration: float = 20.0
    velocity_fraction: float = 0.9
    position_margin: float = 0.02
    #: The perceived joint grasp: the giver's hand within this distance of its target (the
    #: tracked hand with the grasp offset), m, for this long, s.
    grasp_reach_distance: float = 0.03
    grasp_dwell_time: float = 0.9
    #: WSG force limit sent with every gripper command, N.
    gripper_force_limit: float = 40.0
    #: A wrist force/torque sensor's ``lcmt_force_torque`` channel; empty: none, the wrist
    #: load comes from the status's external joint torques.
    ft_channel: str = ""
    #: The sensor frame S in the flange frame F (``tool0``): m and roll-pitch-yaw degrees.
    ft_sensor_in_flange: PoseConfig = dataclasses.field(default_factory=PoseConfig)
    #: The F/T reading may be this old (s, by its ``timestamp``) before the giver
    #: decelerates, holds and keeps its grip (a load it cannot measure must not open it).
    max_ft_age: float = 0.05

    @property
    def X_FS(self) -> RigidTransform:
        """The F/T sensor frame in the flange frame."""
        return pose_from_config(self.ft_sensor_in_flange.xyz, self.ft_sensor_in_flange.rpy_deg)

    def check(self, where: str = "hardware config") -> "HardwareConfig":
        """Raise :class:`HandoverError` naming the first bad setting; return ``self``."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (math.isfinite(v) and v > 0):
                raise HandoverError(f"{where}: {f.name} must be a positive number; got {v}")
        if self.velocity_fraction > 1.0:
            raise HandoverError(f"{where}: velocity_fraction must be at most 1; got "
                                f"{self.velocity_fraction}")
        for name in ("xyz", "rpy_deg"):
            v = getattr(self.ft_sensor_in_flange, name)
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise HandoverError(f"{where}: ft_sensor_in_flange.{name} must be 3 finite "
                                    f"numbers; got {v}")
        if self.ft_channel != self.ft_channel.strip():
            raise HandoverError(f"{where}: ft_channel {self.ft_channel!r} has surrounding "
                                "spaces")
        return self


def load_hardware_config(path) -> HardwareConfig:
    """Read a :class:`HardwareConfig` YAML file (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise HandoverError(f"hardware config {path} not found")
    text = path.read_text()
    if not text.strip():
        return HardwareConfig()
    try:
        config = yaml_load_typed(schema=HardwareConfig, data=text)
    except (RuntimeError, TypeError, ValueError) as exc:
        msg = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise HandoverError(f"hardware config {path} is malformed: {msg}; the keys are "
                            f"those of HardwareConfig "
                            f"({', '.join(f.name for f in dataclasses.fields(HardwareConfig))})"
                            ) from None
    return config.check(f"hardware config {path}")
