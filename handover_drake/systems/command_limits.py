"""Joint position, velocity and acceleration limits, enforced before every command to a robot.

A real arm's driver faults (or worse, obeys) when a position command jumps. Every command
the hardware controller sends passes :func:`limit_step`: from the last command ``q`` moving
at ``v``, the next command ``q + v' Δt`` uses the velocity ``v'`` closest to the one asked
for (``(q_desired - q) / Δt``) that keeps

- ``|v'| ≤ v_max`` (velocity limit),
- ``|v' - v| ≤ a_max Δt`` (acceleration limit),
- ``q_min ≤ q + v' Δt ≤ q_max`` and room to brake: ``v'`` is at most the speed from which
  a deceleration of ``a_max`` still stops before the position limit (so the position limit
  is never overrun by momentum).

Where the braking bound and the acceleration bound conflict (only possible if the arm starts
moving faster than it could brake, e.g. a measured state outside the limits), the position
limit wins. With ``hold`` the asked-for velocity is zero: the command decelerates at
``a_max`` and stays still.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError


def braking_velocity_bound(distance, a_max, dt) -> np.ndarray:
    """Largest speed ``v ≥ 0`` that, applied for one step then braked at ``a_max`` in steps of
    ``dt``, stops within ``distance`` (≥ 0, m or rad): the root of
    ``v dt + v² / (2 a_max) + v dt / 2 = distance``, a slightly conservative discrete
    stopping distance."""
    d = np.maximum(np.asarray(distance, float), 0.0)
    b = 1.5 * dt
    return a_max * (-b + np.sqrt(b * b + 2.0 * d / a_max))


def limit_step(q, v, q_desired, dt, q_min, q_max, v_max, a_max, hold=False):
    """One limited command step: ``(q_next, v_next)`` from the last command ``(q, v)``.

    All arrays are per joint (n,); units rad, rad/s, rad/s². See the module docstring.
    """
    q, v = np.asarray(q, float), np.asarray(v, float)
    v_want = np.zeros_like(q) if hold else (np.asarray(q_desired, float) - q) / dt
    lo = np.maximum(-v_max, v - a_max * dt)
    hi = np.minimum(v_max, v + a_max * dt)
    brake_hi = braking_velocity_bound(q_max - q, a_max, dt)
    brake_lo = -braking_velocity_bound(q - q_min, a_max, dt)
    hi = np.minimum(hi, brake_hi)
    lo = np.maximum(lo, brake_lo)
    # Position first: where the bounds cross, brake (toward the inside of the limits).
    crossed = lo > hi
    v_next = np.clip(v_want, lo, hi)
    v_next = np.where(crossed & (q_max - q < q - q_min), hi, v_next)
    v_next = np.where(crossed & (q_max - q >= q - q_min), lo, v_next)
    q_next = np.clip(q + v_next * dt, q_min, q_max)
    return q_next, (q_next - q) / dt


class CommandLimiter(LeafSystem):
    """Joint position commands limited in position, velocity and acceleration (200 Hz).

    The command state starts at rest at ``q_initial`` (clipped to the limits; the measured
    position, so that the first command does not jump) and every ``time_step`` moves toward
    ``position_desired`` by :func:`limit_step`.

    Input ports:
        position_desired (n): joint references, e.g. the differential IK's
            ``position_desired``, rad.
        hold (1, optional): 1 = decelerate at the acceleration limit and hold still
            (the watchdog's ``hold``); unconnected: 0.

    Output ports:
        position_command (n): the limited command, rad (for ``IIWA_COMMAND``).
        velocity_command (n): its rate, rad/s.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {"hold": "0: follow the commands"}

    def __init__(self, q_min, q_max, v_max, a_max, time_step: float = 0.005, q_initial=None,
                 offset: float = 0.0):
        super().__init__()
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        n = self.q_min.size
        for name, a in (("q_max", self.q_max), ("v_max", self.v_max), ("a_max", self.a_max)):
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise HandoverError(f"{name} must be {n} finite numbers; got {a}")
        if np.any(self.q_max <= self.q_min) or np.any(self.v_max <= 0) or np.any(self.a_max <= 0):
            raise HandoverError("joint limits need q_min < q_max and positive v_max, a_max")
        if not (math.isfinite(time_step) and time_step > 0):
            raise HandoverError(f"time_step must be positive seconds; got {time_step}")
        self.time_step = float(time_step)
        #: Time of the first update, s (the updates are at offset + k·time_step).
        self.offset = float(offset)
        self._n = n
        q0 = np.clip(np.zeros(n) if q_initial is None else np.asarray(q_initial, float),
                     self.q_min, self.q_max)
        self._desired = self.DeclareVectorInputPort("position_desired", n)
        self._hold = self.DeclareVectorInputPort("hold", 1)
        self.DeclareDiscreteState(BasicVector(np.concatenate([q0, np.zeros(n)])))
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, self.offset, self._update)
        self.DeclareVectorOutputPort("position_command", n, self._calc_q,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("velocity_command", n, self._calc_v,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().value()
        n = self._n
        hold = self._hold.HasValue(context) and self._hold.Eval(context)[0] >= 0.5
        q, v = limit_step(x[:n], x[n:], self._desired.Eval(context), self.time_step,
                          self.q_min, self.q_max, self.v_max, self.a_max, hold)
        discrete_state.get_mutable_vector().SetFromVector(np.concatenate([q, v]))

    def _calc_q(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[: self._n])

    def _calc_v(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[self._n :])

