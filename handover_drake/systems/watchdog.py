"""The hardware controller's watchdog: stale data or a stop request decelerate the giver.

Two data streams keep the giver moving: the robot's status (its joints, its wrist load) and
the perceived pose of the receiver's hand (motion capture). Each stream's age is the time
since its last *new* sample (a new status time stamp, a new tracked mocap frame). Then:

- hand pose older than ``max_pose_age`` (default 100 ms): ``motion_scale`` ramps to 0 over
  ``deceleration_time`` (the DS twist, hence the hand, decelerates smoothly to rest and
  holds); once fresh poses return it ramps back to 1 over ``resume_time``;
- robot status older than ``max_status_age``: the same, ``hold`` = 1: the joint
  commands decelerate at the acceleration limit and hold (see
  :class:`~handover_drake.systems.command_limits.CommandLimiter`), and ``keep_grip`` = 1
  while it lasts (the wrist load comes with the status: unmeasured, it must not open the
  gripper);
- ``stop`` = 1 (SIGINT, or a lost status treated as final by the caller): as a stale status,
  for good, and ``keep_grip`` = 1: the gripper is kept closed whatever the release logic
  says (nothing is dropped while stopping);
- with a wrist F/T sensor (``max_wrench_age`` given), its reading older than
  ``max_wrench_age``: as a stale pose, and ``keep_grip`` = 1 while it lasts (a load the giver
  cannot measure must not make it let go).

A stream that has never delivered a sample counts as infinitely old.
"""

from __future__ import annotations

import math
from typing import ClassVar

from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.systems.named_state import Field, StateLayout

#: ``fault`` output bits.
POSE_STALE, STATUS_STALE, STOPPED, WRENCH_STALE = 1, 2, 4, 8

#: The watchdog's state: per stream (status, pose, wrench) the last stamp seen (NaN before
#: one), the time it changed (-inf before: a stream that never delivered is infinitely
#: old) and how many new samples came; the motion scale; 1 once stopped.
WATCHDOG_STATE = StateLayout("watchdog state", (
    "last_status", Field("status_at", initial=-math.inf),
    "last_pose", Field("pose_at", initial=-math.inf),
    Field("motion_scale", initial=0.0), Field("stopped", initial=0.0),
    Field("status_count", initial=0.0), Field("pose_count", initial=0.0),
    "last_wrench", Field("wrench_at", initial=-math.inf), Field("wrench_count", initial=0.0),
))


class Watchdog(LeafSystem):
    """Ages of the robot status and of the hand pose; deceleration and hold on faults.

    Input ports:
        status_stamp (1): time stamp of the latest robot status (e.g. IiwaStatusReceiver
            ``time_measured``, s); a change = a new status.
        pose_stamp (1): frame number (or time stamp) of the latest *tracked* hand pose; a
            change = a new pose.
        stop (1, optional): 1 = stop for good (SIGINT); unconnected: 0.
        wrench_stamp (1, only with ``max_wrench_age``): time stamp of the latest F/T reading.

    Output ports:
        motion_scale (1): in [0, 1], factor on the giver's DS twist.
        hold (1): 1 = hold the joint commands (stale status or stop).
        keep_grip (1): 1 = keep the gripper closed (stop, a stale status or F/T reading).
        status_age (1), pose_age (1): s since the last new sample (inf before the first).
        wrench_age (1, only with ``max_wrench_age``): the same for the F/T readings.
        fault (1): bits 1 pose stale, 2 status stale, 4 stopped, 8 F/T reading stale.
        counts (2, or 3 with ``max_wrench_age``): new status, pose (and F/T) samples seen so
            far (for the message rates).
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {"stop": "0: never stop"}

    def __init__(self, time_step: float = 0.005, max_pose_age: float = 0.1,
                 max_status_age: float = 0.05, deceleration_time: float = 0.3,
                 resume_time: float = 0.5, offset: float = 0.0,
                 max_wrench_age: float | None = None):
        super().__init__()
        for name, v in (("time_step", time_step), ("max_pose_age", max_pose_age),
                        ("max_status_age", max_status_age),
                        ("deceleration_time", deceleration_time), ("resume_time", resume_time)):
            if not (math.isfinite(v) and v > 0):
                raise HandoverError(f"watchdog {name} must be a positive number of s; got {v}")
        self.time_step = float(time_step)
        self.max_pose_age = float(max_pose_age)
        self.max_status_age = float(max_status_age)
        self.deceleration_time = float(deceleration_time)
        self.resume_time = float(resume_time)
        if max_wrench_age is not None and not (math.isfinite(max_wrench_age)
                                               and max_wrench_age > 0):
            raise HandoverError("watchdog max_wrench_age must be a positive number of s; got "
                                f"{max_wrench_age}")
        #: Limit on the F/T reading's age, s (None: no F/T stream watched).
        self.max_wrench_age = None if max_wrench_age is None else float(max_wrench_age)
        #: Time of the first update, s (the updates are at offset + k·time_step).
        self.offset = float(offset)
        self._status = self.DeclareVectorInputPort("status_stamp", 1)
        self._pose = self.DeclareVectorInputPort("pose_stamp", 1)
        self._stop = self.DeclareVectorInputPort("stop", 1)
        self._wrench = (None if self.max_wrench_age is None
                        else self.DeclareVectorInputPort("wrench_stamp", 1))
        self.DeclareDiscreteState(BasicVector(WATCHDOG_STATE.initial()))
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, self.offset, self._update)
        deps = {self.xd_ticket(), self.time_ticket()}
        for name, calc in (("motion_scale", self._calc_scale), ("hold", self._calc_hold),
                           ("keep_grip", self._calc_keep), ("status_age", self._calc_sage),
                           ("pose_age", self._calc_page), ("fault", self._calc_fault)):
            self.DeclareVectorOutputPort(name, 1, calc, prerequisites_of_calc=deps)
        if self._wrench is not None:
            self.DeclareVectorOutputPort("wrench_age", 1, self._calc_wage,
                                         prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("counts", 2 if self._wrench is None else 3,
                                     self._calc_counts, prerequisites_of_calc={self.xd_ticket()})

    # -- pure parts -------------------------------------------------------------

    def ages(self, x, t: float) -> tuple[float, float]:
        """(status age, pose age) in s at time ``t`` for the state ``x``."""
        s = WATCHDOG_STATE.copy(x)
        return t - s["status_at"], t - s["pose_at"]

    def fault_bits(self, x, t: float) -> int:
        s = WATCHDOG_STATE.copy(x)
        bits = 0
        if t - s["pose_at"] > self.max_pose_age:
            bits |= POSE_STALE
        if t - s["status_at"] > self.max_status_age:
            bits |= STATUS_STALE
        if s["stopped"] >= 0.5:
            bits |= STOPPED
        if self.max_wrench_age is not None and t - s["wrench_at"] > self.max_wrench_age:
            bits |= WRENCH_STALE
        return bits

    @staticmethod
    def _note(s, stream: str, stamp: float, t: float) -> None:
        """A stamp of ``stream`` that differs from its last one is a new sample at ``t``."""
        if math.isfinite(stamp) and stamp != s[f"last_{stream}"]:
            s[f"last_{stream}"], s[f"{stream}_at"] = stamp, t
            s[f"{stream}_count"] = s[f"{stream}_count"] + 1

    def _update(self, context, discrete_state):
        t = context.get_time()
        s = WATCHDOG_STATE.copy(context.get_discrete_state_vector().value())
        self._note(s, "status", float(self._status.Eval(context)[0]), t)
        self._note(s, "pose", float(self._pose.Eval(context)[0]), t)
        if self._wrench is not None:
            self._note(s, "wrench", float(self._wrench.Eval(context)[0]), t)
        if self._stop.HasValue(context) and self._stop.Eval(context)[0] >= 0.5:
            s["stopped"] = 1.0
        scale = s["motion_scale"]
        if self.fault_bits(s.vector, t):
            s["motion_scale"] = max(0.0, scale - self.time_step / self.deceleration_time)
        else:
            s["motion_scale"] = min(1.0, scale + self.time_step / self.resume_time)
        discrete_state.get_mutable_vector().SetFromVector(s.vector)

    def _state(self, context):
        return WATCHDOG_STATE.copy(context.get_discrete_state_vector().value())

    def _x(self, context):
        return context.get_discrete_state_vector().value()

    def _calc_scale(self, context, output):
        output.SetAtIndex(0, self._state(context)["motion_scale"])

    def _calc_hold(self, context, output):
        bits = self.fault_bits(self._x(context), context.get_time())
        output.SetAtIndex(0, 1.0 if bits & (STATUS_STALE | STOPPED) else 0.0)

    def _calc_keep(self, context, output):
        bits = self.fault_bits(self._x(context), context.get_time())
        output.SetAtIndex(0, 1.0 if bits & (STOPPED | STATUS_STALE | WRENCH_STALE) else 0.0)

    def _calc_sage(self, context, output):
        output.SetAtIndex(0, self.ages(self._x(context), context.get_time())[0])

    def _calc_page(self, context, output):
        output.SetAtIndex(0, self.ages(self._x(context), context.get_time())[1])

    def _calc_fault(self, context, output):
        output.SetAtIndex(0, float(self.fault_bits(self._x(context), context.get_time())))

    def _calc_wage(self, context, output):
        output.SetAtIndex(0, context.get_time() - self._state(context)["wrench_at"])

    def _calc_counts(self, context, output):
        s = self._state(context)
        output.SetFromVector([s["status_count"], s["pose_count"]] + (
            [] if self._wrench is None else [s["wrench_count"]]))

