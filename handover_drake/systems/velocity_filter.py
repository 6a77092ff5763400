"""First-order lag on the commanded twist (section 7: a smooth start from rest)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem

from handover_drake.errors import HandoverError


def lag_coefficient(time_step: float, time_constant: float) -> float:
    """Per-step gain ``α = 1 - exp(-Δt / τ)`` of the exact discretised first-order lag.

    ``τ = 0`` gives ``α = 1`` (no filtering).
    """
    if not (time_step > 0.0 and math.isfinite(time_step)):
        raise HandoverError(f"time_step must be a positive number of seconds; got {time_step}")
    if not (time_constant >= 0.0 and math.isfinite(time_constant)):
        raise HandoverError(
            f"time_constant must be zero or a positive number of seconds; got {time_constant}"
        )
    if time_constant == 0.0:
        return 1.0
    return 1.0 - math.exp(-time_step / time_constant)


class VelocityFilter(Diagram):
    """Discrete first-order filter of the velocity error (section 7).

    ``V_cmd[k+1] = (1 - α) V_cmd[k] + α V_d[k]`` with ``α = 1 - exp(-Δt/τ)``: the
    commanded twist approaches the DS output with time constant τ, starting from zero
    (the robot at rest), so a non-zero initial DS output ``V_d(0)`` does not become a
    velocity step. Built from Drake's discrete ``LinearSystem``
    ``((1 - α) I, α I, I, 0, Δt)`` (C++: no Python runs in the simulation loop), named
    ``lag`` inside this diagram.

    Input ports:
        twist_desired (6): V_d = [v; ω], world frame, m/s and rad/s.

    Output ports:
        twist_command (6): the filtered twist, world frame, m/s and rad/s.
    """

    def __init__(self, time_step: float, time_constant: float):
        super().__init__()
        self._alpha = lag_coefficient(time_step, time_constant)
        self.time_step = float(time_step)
        self.time_constant = float(time_constant)
        eye = np.eye(6)
        builder = DiagramBuilder()
        self._lag = builder.AddSystem(LinearSystem(
            (1.0 - self._alpha) * eye, self._alpha * eye, eye, np.zeros((6, 6)),
            self.time_step,
        ))
        self._lag.set_name("lag")
        builder.ExportInput(self._lag.get_input_port(), "twist_desired")
        builder.ExportOutput(self._lag.get_output_port(), "twist_command")
        builder.BuildInto(self)

    def set_initial_twist(self, context, V) -> None:
        """Start from the twist ``V`` instead of rest (``context``: this filter's)."""
        V = np.asarray(V, dtype=float)
        if V.shape != (6,):
            raise HandoverError(f"the initial twist must be a 6-vector; got shape {V.shape}")
        lag_context = self.GetMutableSubsystemContext(self._lag, context)
        lag_context.get_mutable_discrete_state_vector().SetFromVector(V)


def AddVelocityFilter(
    builder, time_step: float, time_constant: float, name: str = "velocity_filter"
) -> VelocityFilter:
    """Add a :class:`VelocityFilter` to ``builder`` and return it (ports left unconnected)."""
    system = builder.AddNamedSystem(name, VelocityFilter(time_step, time_constant))
    return system
