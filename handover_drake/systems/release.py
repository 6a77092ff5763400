"""The giver's haptic release strategy (section 5) as a state machine.

Receiver-initiated: the giver holds the object until (a) its joint-grasp cue is on (the
giver's own: the perceived receiver hand on the object's free part, confirmed by the
wrist, :mod:`handover_drake.systems.joint_grasp`) and then (b) its own wrist load estimate
along gravity has crossed zero beyond a threshold, i.e. the receiver carries the
whole weight and pulls. Only then does it let go, decelerate to rest and
retract to its initial pose. It lets go in two steps, feeling for the load's return: first
it loosens to a light hold for ``loosen_time``: each finger squeezes in proportion to the
load its wrist carries (``hold_force_per_load``, at least ``min_hold_force``), as a
person's grip force follows the load force. While the receiver carries the object and
pulls, the giver's load is at or below zero and its fingers barely touch (the receiver
pulls the object out of them without a fight); if the receiver lets go meanwhile, the
object starts to slide down through the fingers, the wrist feels it, and the squeeze
grows with the load until the object is caught. Once the load is back at
``regrip_fraction`` of the weight, the giver grips firmly again and waits for the next
transfer as before the release. Otherwise it opens fully. Before a joint grasp the
detector is not armed, so disturbances of the approach (arm inertia, the receiver's
fingers closing) can never open the grip; the crossing must last a debounce time, so short contact
spikes cannot either. A crossing also waits while the receiver's grasp still pushes the
object sideways in the giver's grip (the optional ``settled`` input: one finger has
touched, the other not yet). If no transfer happens within a time-out after the joint
grasp, the giver keeps the object (phase 5). It still follows the receiver's lead
then: while the joint grasp lasts, a load that crosses zero beyond the threshold (a
receiver that takes the load late, e.g. after letting go and grasping again) releases
it as before, so a timed-out giver never holds on against a receiver that carries the
whole weight and pulls. Once the joint grasp is gone the time-out is final and the
giver retracts with the object (the coordinator holds the retraction back while the
receiver's hand is still seen on the object).

Phases (the ``phase`` output): 0 approach, 1 joint grasp, 2 load transfer,
3 released (loosened, then open; decelerating), 4 retract, 5 timed out (keeps the object,
retracts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.systems.velocity_filter import lag_coefficient


class ReleasePhase(IntEnum):
    """Phases of :class:`ReleaseStateMachine` (values of the ``phase`` port)."""

    APPROACH = 0
    JOINT_GRASP = 1
    LOAD_TRANSFER = 2
    RELEASED = 3
    RETRACT = 4
    TIMED_OUT = 5


#: Event names, in the order of the ``event_times`` port (NaN until they happen).
RELEASE_EVENTS = ("joint_grasp", "load_transfer", "zero_crossing", "release", "retract", "timeout",
                  "regrip")

#: Values of the ``grip`` output: a firm grip, the light hold of the release's first step,
#: open (:class:`~handover_drake.systems.gripper.GripperCommand` reads the bands between).
GRIP_FIRM, GRIP_LIGHT, GRIP_OPEN = 1.0, 0.5, 0.0

# Layout of the state vector: the phase, the running quantities, the events.
_STATE_FIELDS = (
    "phase", "last_t", "weight", "weight_samples", "armed_at", "relieved_since",
    "zero_since", "below_since", "release_scale", "returned_since", "loosened", "last_load",
    *(f"t_{name}" for name in RELEASE_EVENTS),
)
_IDX = {name: i for i, name in enumerate(_STATE_FIELDS)}


@dataclass(frozen=True)
class ReleaseOutputs:
    """What the state machine commands at one instant."""

    grip: float  #: :data:`GRIP_FIRM`, :data:`GRIP_LIGHT` (loosened) or :data:`GRIP_OPEN`
    phase: int  #: a :class:`ReleasePhase`
    motion_scale: float  #: factor on the giver's approach twist, in [0, 1]
    retract: float  #: 1 when the giver should head back to its initial pose
    hold_force: float  #: the light hold's squeeze per finger, N


class ReleaseStateMachine:
    """Pure-Python release logic; feed it samples with :meth:`step`.

    Parameters (times in s, forces in N):
        release_threshold: the load must fall to ``-release_threshold`` or below
            (zero crossed "beyond a threshold") to count toward release.
        debounce_time: ... and stay there this long without interruption.
        transfer_fraction: the load-transfer phase begins once the load has
            fallen by this fraction of the object weight after the joint grasp
            (for ``debounce_time``; the event time is when the fall began).
        transfer_timeout: without release this long after the joint grasp, the
            giver keeps the object and retracts (phase 5); a zero crossing while the
            joint grasp still lasts releases it then (a late transfer).
        deceleration_time: after release (or time-out) ``motion_scale`` ramps
            linearly from 1 to 0 over this time; then retraction begins.
        retract_ramp_time: during retraction ``motion_scale`` ramps back from 0
            to 1 over this time.
        object_weight: the object's weight if known (``None``: unknown); then it is estimated
            as the running mean of the load during the approach, with time
            constant ``weight_time_constant``.
        loosen_time: the release's first step: the grip loosened to the light hold this
            long before it opens (0: open at once).
        hold_force_per_load, min_hold_force: the light hold squeezes each finger with
            ``max(min_hold_force, hold_force_per_load · load)`` N (the last valid load).
        regrip_fraction: while loosened, a load of this fraction of the weight or more
            for ``debounce_time`` means the object came back: grip firmly again.

    Every parameter is required: the scenario's ``ReleaseConfig`` holds their values
    (``ReleaseConfig.machine_parameters()``). The state is a flat float vector
    (:meth:`to_vector` / :meth:`from_vector`) so that a Drake system can keep it in its
    discrete state.
    """

    def __init__(
        self,
        *,
        release_threshold: float,
        debounce_time: float,
        transfer_fraction: float,
        transfer_timeout: float,
        deceleration_time: float,
        retract_ramp_time: float,
        object_weight: float | None,
        weight_time_constant: float,
        loosen_time: float,
        hold_force_per_load: float,
        min_hold_force: float,
        regrip_fraction: float,
    ):
        for name, value in (
            ("release_threshold", release_threshold),
            ("debounce_time", debounce_time),
            ("deceleration_time", deceleration_time),
            ("retract_ramp_time", retract_ramp_time),
            ("loosen_time", loosen_time),
            ("hold_force_per_load", hold_force_per_load),
            ("min_hold_force", min_hold_force),
        ):
            if not (math.isfinite(value) and value >= 0.0):
                raise HandoverError(f"{name} must be a finite value ≥ 0; got {value}")
        if not (math.isfinite(transfer_timeout) and transfer_timeout > 0.0):
            raise HandoverError(f"transfer_timeout must be > 0 s; got {transfer_timeout}")
        if loosen_time > deceleration_time:
            raise HandoverError(
                f"loosen_time {loosen_time} s must not exceed the deceleration time "
                f"{deceleration_time} s (the giver opens before it retracts)")
        if not (0.0 < regrip_fraction <= 1.0):
            raise HandoverError(f"regrip_fraction must lie in (0, 1]; got {regrip_fraction}")
        if not (0.0 < transfer_fraction < 1.0):
            raise HandoverError(f"transfer_fraction must lie in (0, 1); got {transfer_fraction}")
        if object_weight is not None and not (math.isfinite(object_weight) and object_weight > 0):
            raise HandoverError(
                f"object_weight must be a positive weight in N; got {object_weight}"
            )
        if not (math.isfinite(weight_time_constant) and weight_time_constant > 0.0):
            raise HandoverError(
                f"weight_time_constant must be > 0 s; got {weight_time_constant}"
            )
        self.release_threshold = float(release_threshold)
        self.debounce_time = float(debounce_time)
        self.transfer_fraction = float(transfer_fraction)
        self.transfer_timeout = float(transfer_timeout)
        self.deceleration_time = float(deceleration_time)
        self.retract_ramp_time = float(retract_ramp_time)
        self.object_weight = None if object_weight is None else float(object_weight)
        self.weight_time_constant = float(weight_time_constant)
        self.loosen_time = float(loosen_time)
        self.hold_force_per_load = float(hold_force_per_load)
        self.min_hold_force = float(min_hold_force)
        self.regrip_fraction = float(regrip_fraction)
        self._x = self.initial_vector()

    # -- state ----------------------------------------------------------------

    def initial_vector(self) -> np.ndarray:
        x = np.full(len(_STATE_FIELDS), np.nan)
        x[_IDX["phase"]] = float(ReleasePhase.APPROACH)
        x[_IDX["weight_samples"]] = 0.0
        x[_IDX["release_scale"]] = 1.0
        x[_IDX["loosened"]] = 0.0
        if self.object_weight is not None:
            x[_IDX["weight"]] = self.object_weight
        return x

    def to_vector(self) -> np.ndarray:
        return self._x.copy()

    def from_vector(self, x) -> None:
        x = np.asarray(x, dtype=float)
        if x.shape != (len(_STATE_FIELDS),):
            raise HandoverError(f"release state must have {len(_STATE_FIELDS)} entries")
        self._x = x.copy()

    @property
    def phase(self) -> ReleasePhase:
        return ReleasePhase(int(self._x[_IDX["phase"]]))

    @property
    def weight(self) -> float:
        """The object weight used (given, or estimated during the approach), N; NaN if unknown."""
        return float(self._x[_IDX["weight"]])

    @property
    def events(self) -> dict[str, float]:
        """Event times in s (``NaN`` for events that have not happened)."""
        return {name: float(self._x[_IDX[f"t_{name}"]]) for name in RELEASE_EVENTS}

    # -- dynamics -------------------------------------------------------------

    def _set(self, name, value):
        self._x[_IDX[name]] = value

    def _get(self, name) -> float:
        return float(self._x[_IDX[name]])

    def _event(self, name, t):
        if math.isnan(self._get(f"t_{name}")):
            self._set(f"t_{name}", t)

    def _stop(self, phase: ReleasePhase, event: str, t: float):
        self._set("phase", float(phase))
        self._event(event, t)

    def _zero_crossed(self, t: float, load: float) -> bool:
        """Track the load's zero crossing; True once it has stayed at ``-release_threshold``
        or below for ``debounce_time``."""
        if load <= 0.0:
            if math.isnan(self._get("zero_since")):
                self._set("zero_since", t)
        else:
            self._set("zero_since", math.nan)
        if load <= -self.release_threshold:
            if math.isnan(self._get("below_since")):
                self._set("below_since", t)
            return t - self._get("below_since") >= self.debounce_time - 1e-9
        self._set("below_since", math.nan)
        return False

    def _release(self, t: float) -> None:
        self._event("zero_crossing", self._get("zero_since"))
        self._stop(ReleasePhase.RELEASED, "release", t)
        self._set("loosened", 1.0 if self.loosen_time > 0.0 else 0.0)
        self._set("returned_since", math.nan)

    def _arm(self, t: float) -> None:
        """Enter the joint-grasp phase at ``t``: the time-out and the load's trackers anew."""
        self._set("phase", float(ReleasePhase.JOINT_GRASP))
        self._set("armed_at", t)
        for name in ("relieved_since", "zero_since", "below_since"):
            self._set(name, math.nan)

    def _regrip(self, t: float, grasped: bool) -> None:
        """The load came back while loosened: grip firmly, wait for a transfer again."""
        self._event("regrip", t)
        for name in ("t_release", "t_zero_crossing", "t_load_transfer", "returned_since"):
            self._set(name, math.nan)
        self._set("loosened", 0.0)
        self._set("release_scale", 1.0)
        self._arm(t)
        if not grasped:
            self._set("phase", float(ReleasePhase.APPROACH))

    def _feel_for_return(self, t: float, load: float, valid: bool, grasped: bool) -> bool:
        """While loosened: True (and grip again) once the load has come back; opens fully
        after ``loosen_time``."""
        if t - self._get("t_release") >= self.loosen_time - 1e-9:
            self._set("loosened", 0.0)
            return False
        if not valid:
            return False
        w = self._get("weight")
        # (a weight estimate the receiver's early pull dragged to zero or below is none)
        if math.isfinite(w) and w > 0.0 and load >= self.regrip_fraction * w:
            if math.isnan(self._get("returned_since")):
                self._set("returned_since", t)
            if t - self._get("returned_since") >= self.debounce_time - 1e-9:
                self._regrip(t, grasped)
                return True
        else:
            self._set("returned_since", math.nan)
        return False

    def step(self, t: float, load: float, joint_grasp: float, load_valid: bool = True,
             settled: float = 1.0) -> None:
        """Advance with the sample ``(load [N], joint_grasp [0/1])`` taken at time ``t`` [s].

        A sample with ``load_valid`` false or a non-finite load is no measurement:
        it only advances the clocks (time-out, deceleration). With ``settled`` 0 (the
        receiver's grasp still changing the giver's wrist force sideways) a zero crossing
        does not release yet; it does once settled if the load is still below the threshold.
        """
        ready = settled >= 0.5
        phase = self.phase
        valid = bool(load_valid) and math.isfinite(load)
        if valid:
            self._set("last_load", load)
        grasped = joint_grasp >= 0.5
        last_t = self._get("last_t")
        dt = t - last_t if math.isfinite(last_t) else 0.0
        self._set("last_t", t)

        if phase == ReleasePhase.APPROACH:
            if valid and self.object_weight is None:
                n = self._get("weight_samples")
                w = self._get("weight")
                if n == 0 or math.isnan(w):
                    w = load
                else:
                    if dt > 0.0:
                        w += lag_coefficient(dt, self.weight_time_constant) * (load - w)
                self._set("weight", w)
                self._set("weight_samples", n + 1)
            if grasped:
                self._arm(t)
                self._event("joint_grasp", t)
                phase = ReleasePhase.JOINT_GRASP
            else:
                return

        if phase in (ReleasePhase.JOINT_GRASP, ReleasePhase.LOAD_TRANSFER):
            if not grasped:  # the receiver let go before taking the load: disarm
                self._set("phase", float(ReleasePhase.APPROACH))
                return
            if valid:
                w = self._get("weight")
                relieved = load <= 0.0 or (
                    math.isfinite(w) and load <= (1.0 - self.transfer_fraction) * w
                )
                if relieved:
                    if math.isnan(self._get("relieved_since")):
                        self._set("relieved_since", t)
                else:
                    self._set("relieved_since", math.nan)
                since = self._get("relieved_since")
                if (
                    phase == ReleasePhase.JOINT_GRASP
                    and relieved
                    and t - since >= self.debounce_time - 1e-9
                ):
                    phase = ReleasePhase.LOAD_TRANSFER
                    self._set("phase", float(phase))
                    self._event("load_transfer", since)
                if self._zero_crossed(t, load) and ready:
                    self._release(t)
                    return
            if t - self._get("armed_at") >= self.transfer_timeout - 1e-9:
                self._stop(ReleasePhase.TIMED_OUT, "timeout", t)
                self._set("zero_since", math.nan)
                self._set("below_since", math.nan)
            return

        if phase == ReleasePhase.TIMED_OUT:
            # A late transfer: the receiver still grasps (the cue) and now takes the load.
            if not grasped:
                self._set("zero_since", math.nan)
                self._set("below_since", math.nan)
            elif valid and self._zero_crossed(t, load) and ready:
                # The deceleration after release starts from the speed the giver has now.
                self._set("release_scale", self.outputs(t).motion_scale)
                self._set("t_retract", math.nan)  # the retraction is re-timed from here
                self._release(t)
                return

        if (phase == ReleasePhase.RELEASED and self._get("loosened") >= 0.5
                and self._feel_for_return(t, load, valid, grasped)):
            return
        stopped_at = self._get("t_release") if phase == ReleasePhase.RELEASED else math.nan
        if phase == ReleasePhase.TIMED_OUT:
            stopped_at = self._get("t_timeout")
        if math.isfinite(stopped_at) and t - stopped_at >= self.deceleration_time - 1e-9:
            self._event("retract", t)
            if phase == ReleasePhase.RELEASED:
                self._set("phase", float(ReleasePhase.RETRACT))

    def outputs(self, t: float) -> ReleaseOutputs:
        """The commands at time ``t`` [s] for the current state."""
        phase = self.phase
        stopped_at = self._get("t_timeout" if phase == ReleasePhase.TIMED_OUT else "t_release")
        retract_at = self._get("t_retract")
        if math.isnan(stopped_at):
            scale = 1.0
        elif math.isnan(retract_at):
            if self.deceleration_time == 0.0:
                scale = 0.0
            else:
                scale = min(1.0, max(0.0, 1.0 - (t - stopped_at) / self.deceleration_time))
            if phase == ReleasePhase.RELEASED:  # below 1 after a late release (time-out)
                scale *= self._get("release_scale")
        elif self.retract_ramp_time == 0.0:
            scale = 1.0
        else:
            scale = min(1.0, max(0.0, (t - retract_at) / self.retract_ramp_time))
        grip = GRIP_OPEN if phase in (ReleasePhase.RELEASED, ReleasePhase.RETRACT) else GRIP_FIRM
        if phase == ReleasePhase.RELEASED and self._get("loosened") >= 0.5:
            grip = GRIP_LIGHT
        retract = 1.0 if math.isfinite(retract_at) else 0.0
        return ReleaseOutputs(grip=grip, phase=int(phase), motion_scale=scale, retract=retract,
                              hold_force=self.hold_force())

    def hold_force(self) -> float:
        """The light hold's squeeze per finger for the last load measured, N."""
        load = self._get("last_load")
        load = load if math.isfinite(load) else 0.0
        return max(self.min_hold_force, self.hold_force_per_load * load)


class ReleaseLogic(LeafSystem):
    #: Where the ``state`` output holds the phase.
    PHASE_INDEX = _IDX["phase"]

    """Drake wrapper of :class:`ReleaseStateMachine`, updated every ``time_step``
    (``parameters``: those of the state machine, all required).

    Input ports:
        load (1): the giver's wrist load along gravity, N (positive = supporting),
            e.g. :class:`~handover_drake.systems.WristLoadEstimator` ``load``.
        joint_grasp (1): the giver's joint-grasp cue: 1 while it sees (and feels) the
            receiver's hand holding the object's free part, else 0.
        load_valid (1, optional): 0 while the load is no measurement yet (the
            estimator's ``load_valid``); unconnected means always valid.
        settled (1, optional): 0 while the receiver's grasp still changes the wrist force
            sideways (``JointGraspDetection.settled``); no release then. Unconnected: 1.

    Output ports:
        grip (1): :data:`GRIP_FIRM` (1) keep the giver's grip closed, :data:`GRIP_LIGHT`
            (0.5) loosen it to the light hold, :data:`GRIP_OPEN` (0) open it.
        hold_force (1): the light hold's squeeze per finger, N.
        phase (1): 0 approach, 1 joint grasp, 2 load transfer, 3 released,
            4 retract, 5 timed out keeping the object.
        motion_scale (1): factor on the giver's approach twist; 1, ramping to 0
            after release or time-out, back to 1 once retracting.
        retract (1): 1 when the giver should go back to its initial pose.
        event_times (6): times in s of joint_grasp, load_transfer,
            zero_crossing, release, retract, timeout (NaN until they happen).
        state (19): the state machine's state vector (a copy of the discrete state, no
            Python in between; entry :attr:`PHASE_INDEX` is the phase), for logging.

    All outputs depend only on the state and the time (no direct feedthrough).
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "load_valid": "1: every load is a measurement",
        "settled": "1: the grasp never pushes the object",
    }

    #: Where the ``state`` output holds the phase.
    PHASE_INDEX = _IDX["phase"]

    def __init__(self, time_step: float, **parameters):
        super().__init__()
        if not (time_step > 0.0 and math.isfinite(time_step)):
            raise HandoverError(f"time_step must be a positive number of seconds; got {time_step}")
        self.time_step = float(time_step)
        self._machine = ReleaseStateMachine(**parameters)
        self._load = self.DeclareVectorInputPort("load", 1)
        self._joint_grasp = self.DeclareVectorInputPort("joint_grasp", 1)
        self._load_valid = self.DeclareVectorInputPort("load_valid", 1)
        self._settled = self.DeclareVectorInputPort("settled", 1)
        state = self.DeclareDiscreteState(BasicVector(self._machine.initial_vector()))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        deps = {self.time_ticket(), self.xd_ticket()}
        # grip, phase and retract follow from the state alone: computed once per update;
        # motion_scale ramps with time.
        for name in ("grip", "phase", "motion_scale", "retract", "hold_force"):
            self.DeclareVectorOutputPort(
                name, 1, self._output(name),
                prerequisites_of_calc=deps if name == "motion_scale" else {self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "event_times", len(RELEASE_EVENTS), self._calc_events, prerequisites_of_calc=deps
        )
        self.DeclareStateOutputPort("state", state)

    def _machine_at(self, context) -> ReleaseStateMachine:
        self._machine.from_vector(context.get_discrete_state_vector().value())
        return self._machine

    def events(self, context) -> dict[str, float]:
        """Event times (s) recorded in ``context``; NaN for events that did not happen."""
        return self._machine_at(context).events

    def phase(self, context) -> ReleasePhase:
        return self._machine_at(context).phase

    def _update(self, context, discrete_state):
        machine = self._machine_at(context)
        valid = True
        if self._load_valid.HasValue(context):
            valid = self._load_valid.Eval(context)[0] >= 0.5
        settled = self._settled.Eval(context)[0] if self._settled.HasValue(context) else 1.0
        machine.step(
            context.get_time(),
            float(self._load.Eval(context)[0]),
            float(self._joint_grasp.Eval(context)[0]),
            valid,
            float(settled),
        )
        discrete_state.get_mutable_vector().SetFromVector(machine.to_vector())

    def _output(self, name):
        def calc(context, output):
            out = self._machine_at(context).outputs(context.get_time())
            output.SetAtIndex(0, float(getattr(out, name)))

        return calc

    def _calc_events(self, context, output):
        events = self._machine_at(context).events
        output.SetFromVector(np.array([events[name] for name in RELEASE_EVENTS]))


def AddReleaseLogic(
    builder,
    load_estimator,
    time_step: float,
    name: str = "release_logic",
    **parameters,
) -> ReleaseLogic:
    """Add a :class:`ReleaseLogic`; if ``load_estimator`` is not None, wire its ``load``
    and ``load_valid`` outputs in. ``joint_grasp`` is left for the caller to connect."""
    system = builder.AddSystem(ReleaseLogic(time_step, **parameters))
    system.set_name(name)
    if load_estimator is not None:
        builder.Connect(load_estimator.GetOutputPort("load"), system.GetInputPort("load"))
        builder.Connect(
            load_estimator.GetOutputPort("load_valid"), system.GetInputPort("load_valid")
        )
    return system
