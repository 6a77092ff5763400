"""End a run once its outcome is physically settled: a Simulator monitor.

Judged from the plant alone — its state and the contact forces on the object (the
contact results that :mod:`handover_drake.scenario.outcome` also judges on), never a
policy's flags. A run is *settled* when, for :attr:`SettledMonitor.hold_time` without a
break, either

- **held**: the object touches both of the receiver's fingers and nothing else (no giver
  body, not the floor), both arms are back at their start configurations and nothing in
  the plant moves; or
- **dropped**: the object lies on the floor (or the table) and no gripper touches it (it
  may still roll, the arms may still move: once it touched the floor the outcome is a
  drop, and a giver that opens later finds no receiver finger on it).

Once held this way nothing changes any more (both arms rest where they started, the
object rests in the receiver's fingers), and once on the floor the outcome is a drop
whatever follows; so ending there gives the outcome of running to the end (shown on
fault-sweep episodes by ``benchmarks/bench_settle.py``). A giver that keeps the
object is not ended here: its outcome (*kept*) also depends on its time-out.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import EventStatus

from handover_drake.scenario.outcome import TOUCH_FORCE

#: The groups of :data:`handover_drake.scenario.builder.CONTACT_GROUPS` the checks read.
_RECEIVER_FINGERS = ("receiver_left_finger", "receiver_right_finger")
_OTHERS = ("giver_left_finger", "giver_right_finger", "giver_palm", "receiver_palm")


class SettledMonitor:
    """A ``Simulator.set_monitor`` callback ending the run once it is settled (module
    docstring). Checked every ``check_period`` s of simulated time (the contact forces'
    sampling); ``position_tolerance`` (rad or m, per coordinate) of the arms from their
    start configurations, ``speed_tolerance`` (rad/s or m/s) of every plant velocity.

    ``reason`` is ``"held"`` or ``"dropped"`` once it ended the run (else None) and
    ``settled_at`` the simulated time the condition began to hold.
    """

    def __init__(self, hd, root_context, hold_time: float = 0.3, check_period: float = 0.01,
                 position_tolerance: float = 0.05, speed_tolerance: float = 0.01):
        station = hd.station
        self._plant = station.plant
        self._plant_context = self._plant.GetMyContextFromRoot(root_context)
        contacts = hd.diagram.GetSubsystemByName("object_contact_forces")
        self._contacts = contacts
        self._contacts_context = contacts.GetMyContextFromRoot(root_context)
        names = list(contacts.names)
        self._fingers = [names.index(n) for n in _RECEIVER_FINGERS]
        self._others = [names.index(n) for n in _OTHERS]
        self._floor = names.index("floor")
        self._arms = (station.giver_arm, station.receiver_arm)
        self._start = [self._plant.GetPositions(self._plant_context, arm).copy()
                       for arm in self._arms]
        self.hold_time, self.check_period = float(hold_time), float(check_period)
        self.position_tolerance, self.speed_tolerance = position_tolerance, speed_tolerance
        self._next = 0.0
        self._since: float | None = None
        self._kind: str | None = None
        self.reason: str | None = None
        self.settled_at = math.nan

    def state(self) -> str | None:
        """``"held"``, ``"dropped"`` or None: which settled condition holds now."""
        f = self._contacts_context.get_discrete_state_vector().value()
        plant, pc, tol = self._plant, self._plant_context, self.speed_tolerance
        touched = max(f[i] for i in (*self._fingers, *self._others)) > TOUCH_FORCE
        if f[self._floor] > TOUCH_FORCE:
            return None if touched else "dropped"
        if np.abs(plant.GetVelocities(pc)).max() > tol:
            return None
        held = (min(f[i] for i in self._fingers) > TOUCH_FORCE
                and max(f[i] for i in self._others) <= TOUCH_FORCE)
        if held and all(
            np.abs(plant.GetPositions(pc, arm) - q0).max() <= self.position_tolerance
            for arm, q0 in zip(self._arms, self._start, strict=True)
        ):
            return "held"
        return None

    def __call__(self, root_context):
        t = root_context.get_time()
        if t < self._next - 1e-9:
            return EventStatus.DidNothing()
        self._next = t + self.check_period
        kind = self.state()
        if kind is None or kind != self._kind:
            self._kind, self._since = kind, (t if kind is not None else None)
            return EventStatus.DidNothing()
        if t - self._since >= self.hold_time - 1e-9:
            self.reason, self.settled_at = kind, self._since
            return EventStatus.ReachedTermination(self._contacts, f"settled: {kind}")
        return EventStatus.DidNothing()
