"""The giver's haptic release strategy (section 5) as a state machine.

Receiver-initiated: the giver holds the object until (a) its own joint-grasp cue is on
(the perceived receiver hand on the object's free part, confirmed by the wrist,
:mod:`handover_drake.systems.joint_grasp`) and then (b) its wrist load estimate along
gravity has crossed zero beyond a threshold for a debounce time: the receiver carries the
whole weight and pulls. Only then does it let go, decelerate to rest and retract. Before
a joint grasp the detector is not armed, so the approach's disturbances (arm inertia, the
receiver's fingers closing) never open the grip, nor do contact spikes shorter than the
debounce; a crossing also waits while the receiver's grasp still pushes the object
sideways (the optional ``settled`` input: one finger has touched, the other not yet).

It lets go in two steps, feeling for the load's return: for ``loosen_time`` it loosens to
a light hold whose squeeze follows the load on its wrist (``hold_force_per_load``, at
least ``min_hold_force``), as a person's grip force follows the load force. A receiver
that carries and pulls meets no resistance; if it lets go meanwhile, the object slides
down through the fingers, the load comes back and the squeeze grows until the object is
caught. A load back at ``regrip_fraction`` of the weight makes the giver grip firmly
again and wait for the next transfer; otherwise it opens fully.

Without a transfer within a time-out after the joint grasp the giver keeps the object
(phase 5), but while the joint grasp lasts a late zero crossing still releases it, so a
timed-out giver never holds on against a receiver that carries the whole weight and
pulls. Once the joint grasp is gone the time-out is final and the giver retracts with the
object (the coordinator holds the retraction back while the receiver's hand is still seen
on the object).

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
from handover_drake.systems.named_state import TIME_SLACK, Field, StateLayout, phase_field
from handover_drake.systems.parameters import checked, nonnegative, positive, store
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

#: The state of :class:`ReleaseStateMachine` (the ``state`` port of :class:`ReleaseLogic`):
#: the phase; the last sample's time; the object weight used (N; unknown until estimated)
#: and how many samples its estimate has seen; when the joint grasp armed the release; since
#: when the load has been relieved by the transfer fraction, at or below zero, at or below
#: the release threshold; the factor on the deceleration of a late release; since when the
#: load has been back while loosened; 1 while loosened to the light hold; the last valid
#: load (N); then each event's time (``t_joint_grasp`` ...). Times in s; "not yet" is NaN.
RELEASE_STATE = StateLayout("release state", (
    phase_field("phase", ReleasePhase, ReleasePhase.APPROACH),
    "last_t", "weight", Field("weight_samples", initial=0.0), "armed_at", "relieved_since",
    "zero_since", "below_since", Field("release_scale", initial=1.0),
    "returned_since", Field("loosened", initial=0.0), "last_load",
    *(f"t_{name}" for name in RELEASE_EVENTS),
))


@dataclass(frozen=True)
class ReleaseParameters:
    """Parameters of :class:`ReleaseStateMachine` (times in s, forces in N); the scenario's
    ``ReleaseConfig.machine_parameters()`` makes them from a scenario.
    """

    #: The load must fall to ``-release_threshold`` or below (zero crossed "beyond a
    #: threshold") to count toward release ...
    release_threshold: float
    #: ... and stay there this long without interruption.
    debounce_time: float
    #: The load-transfer phase begins once the load has fallen by this fraction of the
    #: object weight after the joint grasp (for ``debounce_time``; the event time is when
    #: the fall began).
    transfer_fraction: float
    #: Without release this long after the joint grasp, the giver keeps the object and
    #: retracts (phase 5); a zero crossing while the joint grasp still lasts releases it
    #: then (a late transfer).
    transfer_timeout: float
    #: After release (or time-out) ``motion_scale`` ramps linearly from 1 to 0 over this
    #: time; then retraction begins.
    deceleration_time: float
    #: During retraction ``motion_scale`` ramps back from 0 to 1 over this time.
    retract_ramp_time: float
    #: The object's weight if known (``None``: unknown; then it is estimated as the running
    #: mean of the load during the approach, with time constant ``weight_time_constant``).
    object_weight: float | None
    weight_time_constant: float
    #: The release's first step: the grip loosened to the light hold this long before it
    #: opens (0: open at once).
    loosen_time: float
    #: The light hold squeezes each finger with ``max(min_hold_force, hold_force_per_load ·
    #: load)`` N (the last valid load).
    hold_force_per_load: float
    min_hold_force: float
    #: While loosened, a load of this fraction of the weight or more for ``debounce_time``
    #: means the object came back: grip firmly again.
    regrip_fraction: float

    def __post_init__(self):
        what = "release"
        for name in ("release_threshold", "debounce_time", "deceleration_time",
                     "retract_ramp_time", "loosen_time", "hold_force_per_load",
                     "min_hold_force"):
            store(self, name, nonnegative(what, name, getattr(self, name)))
        for name in ("transfer_timeout", "weight_time_constant"):
            store(self, name, positive(what, name, getattr(self, name), "s"))
        if self.loosen_time > self.deceleration_time:
            raise HandoverError(
                f"release loosen_time {self.loosen_time} s must not exceed the deceleration "
                f"time {self.deceleration_time} s (the giver opens before it retracts)")
        regrip = nonnegative(what, "regrip_fraction", self.regrip_fraction)
        if not 0.0 < regrip <= 1.0:
            raise HandoverError(f"release regrip_fraction must lie in (0, 1]; got {regrip}")
        store(self, "regrip_fraction", regrip)
        fraction = nonnegative(what, "transfer_fraction", self.transfer_fraction)
        if not 0.0 < fraction < 1.0:
            raise HandoverError(f"release transfer_fraction must lie in (0, 1); got {fraction}")
        store(self, "transfer_fraction", fraction)
        if self.object_weight is not None:
            store(self, "object_weight", positive(what, "object_weight", self.object_weight,
                                                  "a weight in N"))


def initial_release_state(parameters: ReleaseParameters) -> np.ndarray:
    """The state vector before the first sample (:data:`RELEASE_STATE`)."""
    state = RELEASE_STATE.view(RELEASE_STATE.initial())
    if parameters.object_weight is not None:
        state["weight"] = parameters.object_weight
    return state.vector


@dataclass(frozen=True)
class ReleaseOutputs:
    """What the state machine commands at one instant."""

    grip: float  #: :data:`GRIP_FIRM`, :data:`GRIP_LIGHT` (loosened) or :data:`GRIP_OPEN`
    phase: int  #: a :class:`ReleasePhase`
    motion_scale: float  #: factor on the giver's approach twist, in [0, 1]
    retract: float  #: 1 when the giver should head back to its initial pose
    hold_force: float  #: the light hold's squeeze per finger, N


class ReleaseStateMachine:
    """Pure-Python release logic in one state; feed it samples with :meth:`step`.

    ``parameters``: a :class:`ReleaseParameters`. ``state``: a vector of
    :data:`RELEASE_STATE` to start from (copied; default: before the first sample); a
    machine owns its state (:mod:`~handover_drake.systems.named_state`).
    """

    def __init__(self, parameters: ReleaseParameters, state=None):
        self.parameters = checked(parameters, ReleaseParameters, "ReleaseStateMachine")
        self._state = RELEASE_STATE.copy(
            initial_release_state(parameters) if state is None else state)

    # -- state ----------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (:data:`RELEASE_STATE`)."""
        return self._state.copy()

    @property
    def phase(self) -> ReleasePhase:
        return self._state["phase"]

    @property
    def weight(self) -> float:
        """The object weight used (given, or estimated during the approach), N; NaN if unknown."""
        return self._state["weight"]

    @property
    def events(self) -> dict[str, float]:
        """Event times in s (``NaN`` for events that have not happened)."""
        return {name: self._state[f"t_{name}"] for name in RELEASE_EVENTS}

    # -- dynamics -------------------------------------------------------------

    def step(self, t: float, load: float, joint_grasp: float, load_valid: bool = True,
             settled: float = 1.0) -> None:
        """Advance with the sample ``(load [N], joint_grasp [0/1])`` taken at time ``t`` [s].

        A sample with ``load_valid`` false or a non-finite load is no measurement:
        it only advances the clocks (time-out, deceleration). With ``settled`` 0 (the
        receiver's grasp still changing the giver's wrist force sideways) a zero crossing
        does not release yet; it does once settled if the load is still below the threshold.
        """
        s = self._state
        ready = settled >= 0.5
        phase = s["phase"]
        valid = bool(load_valid) and math.isfinite(load)
        if valid:
            s["last_load"] = load
        grasped = joint_grasp >= 0.5
        dt = t - s["last_t"] if s.is_set("last_t") else 0.0
        s["last_t"] = t
        if phase == ReleasePhase.APPROACH:
            self._estimate_weight(dt, load, valid)
            if not grasped:
                return
            self._arm(t)
            s.set_once("t_joint_grasp", t)
            phase = ReleasePhase.JOINT_GRASP
        if phase in (ReleasePhase.JOINT_GRASP, ReleasePhase.LOAD_TRANSFER):
            self._armed(t, load, valid, grasped, ready)
            return
        if phase == ReleasePhase.TIMED_OUT and self._late_transfer(t, load, valid, grasped,
                                                                   ready):
            return
        if (phase == ReleasePhase.RELEASED and s["loosened"] >= 0.5
                and self._feel_for_return(t, load, valid, grasped)):
            return
        self._decelerate(t, phase)

    def _estimate_weight(self, dt: float, load: float, valid: bool) -> None:
        """During the approach: the weight as the running mean of the valid loads (unless
        it is given)."""
        s, p = self._state, self.parameters
        if not valid or p.object_weight is not None:
            return
        n = s["weight_samples"]
        w = s["weight"]
        if n == 0 or not s.is_set("weight"):
            w = load
        elif dt > 0.0:
            w += lag_coefficient(dt, p.weight_time_constant) * (load - w)
        s["weight"] = w
        s["weight_samples"] = n + 1

    def _arm(self, t: float) -> None:
        """Enter the joint-grasp phase at ``t``: the time-out and the load's trackers anew."""
        s = self._state
        s["phase"] = ReleasePhase.JOINT_GRASP
        s["armed_at"] = t
        s.clear("relieved_since", "zero_since", "below_since")

    def _armed(self, t: float, load: float, valid: bool, grasped: bool, ready: bool) -> None:
        """Joint grasp or load transfer: watch the load fall and cross zero; disarm when the
        receiver lets go, time out when nothing happens."""
        s, p = self._state, self.parameters
        if not grasped:  # the receiver let go before taking the load: disarm
            s["phase"] = ReleasePhase.APPROACH
            return
        if valid:
            w = s["weight"]
            relieved = load <= 0.0 or (
                math.isfinite(w) and load <= (1.0 - p.transfer_fraction) * w)
            if relieved:
                s.set_once("relieved_since", t)
            else:
                s.clear("relieved_since")
            since = s["relieved_since"]
            if (s["phase"] == ReleasePhase.JOINT_GRASP and relieved
                    and t - since >= p.debounce_time - TIME_SLACK):
                s["phase"] = ReleasePhase.LOAD_TRANSFER
                s.set_once("t_load_transfer", since)
            if self._zero_crossed(t, load) and ready:
                self._release(t)
                return
        if t - s["armed_at"] >= p.transfer_timeout - TIME_SLACK:
            s["phase"] = ReleasePhase.TIMED_OUT
            s.set_once("t_timeout", t)
            s.clear("zero_since", "below_since")

    def _late_transfer(self, t: float, load: float, valid: bool, grasped: bool,
                       ready: bool) -> bool:
        """Timed out: True (and released) when the receiver still grasps (the cue) and now
        takes the load."""
        s = self._state
        if not grasped:
            s.clear("zero_since", "below_since")
            return False
        if not (valid and self._zero_crossed(t, load) and ready):
            return False
        # The deceleration after release starts from the speed the giver has now.
        s["release_scale"] = self.outputs(t).motion_scale
        s.clear("t_retract")  # the retraction is re-timed from here
        self._release(t)
        return True

    def _decelerate(self, t: float, phase: ReleasePhase) -> None:
        """After a release or a time-out: retract once the deceleration time has passed."""
        s, p = self._state, self.parameters
        if phase == ReleasePhase.RELEASED:
            stopped = "t_release"
        elif phase == ReleasePhase.TIMED_OUT:
            stopped = "t_timeout"
        else:
            return
        if s.is_set(stopped) and t - s[stopped] >= p.deceleration_time - TIME_SLACK:
            s.set_once("t_retract", t)
            if phase == ReleasePhase.RELEASED:
                s["phase"] = ReleasePhase.RETRACT

    def _zero_crossed(self, t: float, load: float) -> bool:
        """Track the load's zero crossing; True once it has stayed at ``-release_threshold``
        or below for ``debounce_time``."""
        s, p = self._state, self.parameters
        if load <= 0.0:
            s.set_once("zero_since", t)
        else:
            s.clear("zero_since")
        if load <= -p.release_threshold:
            s.set_once("below_since", t)
            return t - s["below_since"] >= p.debounce_time - TIME_SLACK
        s.clear("below_since")
        return False

    def _release(self, t: float) -> None:
        s = self._state
        s.set_once("t_zero_crossing", s["zero_since"])
        s["phase"] = ReleasePhase.RELEASED
        s.set_once("t_release", t)
        s["loosened"] = 1.0 if self.parameters.loosen_time > 0.0 else 0.0
        s.clear("returned_since")

    def _regrip(self, t: float, grasped: bool) -> None:
        """The load came back while loosened: grip firmly, wait for a transfer again."""
        s = self._state
        s.set_once("t_regrip", t)
        s.clear("t_release", "t_zero_crossing", "t_load_transfer", "returned_since")
        s["loosened"] = 0.0
        s["release_scale"] = 1.0
        self._arm(t)
        if not grasped:
            s["phase"] = ReleasePhase.APPROACH

    def _feel_for_return(self, t: float, load: float, valid: bool, grasped: bool) -> bool:
        """While loosened: True (and grip again) once the load has come back; opens fully
        after ``loosen_time``."""
        s, p = self._state, self.parameters
        if t - s["t_release"] >= p.loosen_time - TIME_SLACK:
            s["loosened"] = 0.0
            return False
        if not valid:
            return False
        w = s["weight"]
        # (a weight estimate the receiver's early pull dragged to zero or below is none)
        if math.isfinite(w) and w > 0.0 and load >= p.regrip_fraction * w:
            s.set_once("returned_since", t)
            if t - s["returned_since"] >= p.debounce_time - TIME_SLACK:
                self._regrip(t, grasped)
                return True
        else:
            s.clear("returned_since")
        return False

    # -- outputs --------------------------------------------------------------

    def outputs(self, t: float) -> ReleaseOutputs:
        """The commands at time ``t`` [s] for the current state."""
        s = self._state
        phase = s["phase"]
        grip = GRIP_OPEN if phase in (ReleasePhase.RELEASED, ReleasePhase.RETRACT) else GRIP_FIRM
        if phase == ReleasePhase.RELEASED and s["loosened"] >= 0.5:
            grip = GRIP_LIGHT
        return ReleaseOutputs(grip=grip, phase=int(phase), motion_scale=self._motion_scale(t),
                              retract=1.0 if s.is_set("t_retract") else 0.0,
                              hold_force=self.hold_force())

    def _motion_scale(self, t: float) -> float:
        """1 until a release or time-out; then down to 0 over the deceleration time, and back
        to 1 over the retraction's ramp."""
        s, p = self._state, self.parameters
        phase = s["phase"]
        stopped = "t_timeout" if phase == ReleasePhase.TIMED_OUT else "t_release"
        if not s.is_set(stopped):
            return 1.0
        if not s.is_set("t_retract"):
            if p.deceleration_time == 0.0:
                scale = 0.0
            else:
                scale = min(1.0, max(0.0, 1.0 - (t - s[stopped]) / p.deceleration_time))
            if phase == ReleasePhase.RELEASED:  # below 1 after a late release (time-out)
                scale *= s["release_scale"]
            return scale
        if p.retract_ramp_time == 0.0:
            return 1.0
        return min(1.0, max(0.0, (t - s["t_retract"]) / p.retract_ramp_time))

    def hold_force(self) -> float:
        """The light hold's squeeze per finger for the last load measured, N."""
        s, p = self._state, self.parameters
        load = s["last_load"] if s.is_set("last_load") else 0.0
        return max(p.min_hold_force, p.hold_force_per_load * load)


class ReleaseLogic(LeafSystem):
    """Drake wrapper of :class:`ReleaseStateMachine`, updated every ``time_step`` (s) with
    ``parameters`` (a :class:`ReleaseParameters`).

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
            4 retract, 5 timed out keeping the object (:class:`ReleasePhase`).
        motion_scale (1): factor on the giver's approach twist; 1, ramping to 0
            after release or time-out, back to 1 once retracting.
        retract (1): 1 when the giver should go back to its initial pose.
        event_times (7): times in s of joint_grasp, load_transfer, zero_crossing,
            release, retract, timeout, regrip (NaN until they happen).
        state (19): the discrete state, laid out as :data:`RELEASE_STATE` (a copy, no
            Python in between; entry :attr:`PHASE_INDEX` is the phase), for logging.

    All outputs depend only on the state and the time (no direct feedthrough).
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "load_valid": "1: every load is a measurement",
        "settled": "1: the grasp never pushes the object",
    }

    #: Where the ``state`` output holds the phase.
    PHASE_INDEX = RELEASE_STATE.index("phase")

    def __init__(self, time_step: float, parameters: ReleaseParameters):
        super().__init__()
        self.time_step = positive("ReleaseLogic", "time_step", time_step, "s")
        self.parameters = checked(parameters, ReleaseParameters, "ReleaseLogic")
        self._load = self.DeclareVectorInputPort("load", 1)
        self._joint_grasp = self.DeclareVectorInputPort("joint_grasp", 1)
        self._load_valid = self.DeclareVectorInputPort("load_valid", 1)
        self._settled = self.DeclareVectorInputPort("settled", 1)
        state = self.DeclareDiscreteState(BasicVector(initial_release_state(parameters)))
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

    def machine_at(self, context) -> ReleaseStateMachine:
        """A state machine in the state of ``context`` (its own copy: stepping it leaves the
        context unchanged)."""
        return ReleaseStateMachine(self.parameters, context.get_discrete_state_vector().value())

    def events(self, context) -> dict[str, float]:
        """Event times (s) recorded in ``context``; NaN for events that did not happen."""
        return self.machine_at(context).events

    def phase(self, context) -> ReleasePhase:
        return self.machine_at(context).phase

    def _update(self, context, discrete_state):
        machine = self.machine_at(context)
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
        discrete_state.get_mutable_vector().SetFromVector(machine.state)

    def _output(self, name):
        def calc(context, output):
            out = self.machine_at(context).outputs(context.get_time())
            output.SetAtIndex(0, float(getattr(out, name)))

        return calc

    def _calc_events(self, context, output):
        events = self.machine_at(context).events
        output.SetFromVector(np.array([events[name] for name in RELEASE_EVENTS]))


def AddReleaseLogic(builder, load_estimator, time_step: float, parameters: ReleaseParameters,
                    name: str = "release_logic") -> ReleaseLogic:
    """Add a :class:`ReleaseLogic`; if ``load_estimator`` is not None, wire its ``load``
    and ``load_valid`` outputs in. ``joint_grasp`` is left for the caller to connect."""
    system = builder.AddNamedSystem(name, ReleaseLogic(time_step, parameters))
    if load_estimator is not None:
        builder.Connect(load_estimator.GetOutputPort("load"), system.GetInputPort("load"))
        builder.Connect(
            load_estimator.GetOutputPort("load_valid"), system.GetInputPort("load_valid")
        )
    return system
