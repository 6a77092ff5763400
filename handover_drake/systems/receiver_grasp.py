"""How the receiver takes the object at its target (section 6).

:class:`ReceiverGraspStateMachine` (pure Python, wrapped by the LeafSystem
:class:`ReceiverGraspLogic`) is the receiver's behaviour at the target: once its hand is
within a tolerance of its target (or when told), it closes its fingers until the finger
force exceeds a threshold, and then pulls the object upward (or along any direction) for a
set distance. Where the target is comes from :mod:`handover_drake.systems.hand_targets`.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.geometry import as_vectors, rotation_angle
from handover_drake.systems.named_state import Field, StateLayout, phase_field
from handover_drake.systems.parameters import checked, finite, nonnegative, positive, store
from handover_drake.systems.pull import pull_duration, trapezoid_pull


class ReceiverPhase(IntEnum):
    """Phases of :class:`ReceiverGraspStateMachine` (values of the ``phase`` port)."""

    APPROACH = 0
    CLOSING = 1
    GRASPED = 2
    PULLING = 3
    HOLDING = 4
    MISSED = 5


#: Event names, in the order of the receiver's ``event_times`` port.
RECEIVER_EVENTS = ("close", "grasp", "pull_start", "pull_end", "missed")

#: The state of :class:`ReceiverGraspStateMachine` (the ``state`` port of
#: :class:`ReceiverGraspLogic`): the phase; since when the hand has been near its target;
#: since when the finger force has been above the threshold; the hand's position when the
#: pull began (world, m); each event's time (``t_close`` ...); how many grasps were missed.
#: Times in s; "not yet" is NaN.
RECEIVER_STATE = StateLayout("receiver grasp state", (
    phase_field("phase", ReceiverPhase, ReceiverPhase.APPROACH),
    "near_since", "force_since", Field("pull_start_position", size=3),
    *(f"t_{e}" for e in RECEIVER_EVENTS), Field("misses", initial=0.0),
))

#: The pull counts as done once the hand has moved this close to the pull distance, m.
PULL_DISTANCE_TOLERANCE = 1e-3

#: Slack on the time and distance comparisons: a condition held for its duration (or a
#: commanded pull complete) up to rounding counts as held.
_SLACK = 1e-9

_CLOSED_PHASES = (
    ReceiverPhase.CLOSING, ReceiverPhase.GRASPED, ReceiverPhase.PULLING, ReceiverPhase.HOLDING
)
_GRASPED_PHASES = (ReceiverPhase.GRASPED, ReceiverPhase.PULLING, ReceiverPhase.HOLDING)


@dataclass(frozen=True)
class ReceiverGraspParameters:
    """Parameters of :class:`ReceiverGraspStateMachine` (m, rad, s, N, m/s); the scenario's
    ``ReceiverConfig.grasp_parameters()`` makes them from a scenario.

    Approach: when the hand has been within ``position_tolerance`` and
    ``orientation_tolerance`` of its target for ``dwell_time`` — or it is told to
    ``close`` — it stops and closes. Once the finger force stays at or above
    ``grasp_force_threshold`` for ``grasp_confirm_time`` the grasp is joint. If instead the
    fingers close to ``closed_width`` or ``close_timeout`` passes, the grasp is missed.
    ``pull_delay`` after the grasp the hand pulls along ``pull_direction`` (world; any
    length, the unit vector is :attr:`pull_unit`) at ``pull_speed`` until it has moved
    ``pull_distance`` or ``pull_timeout`` passes (``None``: three times the pull's nominal
    duration, :attr:`pull_time_limit`), then holds. The pull's speed ramps up and down
    over ``pull_ramp_time`` (:func:`~handover_drake.systems.pull.trapezoid_pull`), so a
    compliant arm's force on the object still held by the giver grows smoothly. With
    ``pulls`` false it closes but never pulls. It retracts ``retract_after`` after the pull
    ended (negative: never). A missed grasp is tried again ``retry_after`` after the miss
    (negative: never), up to ``retries`` times.
    """

    position_tolerance: float
    orientation_tolerance: float
    dwell_time: float
    grasp_force_threshold: float
    grasp_confirm_time: float
    closed_width: float
    close_timeout: float
    pull_delay: float
    pull_direction: tuple[float, float, float]
    pull_speed: float
    pull_distance: float
    pull_timeout: float | None
    pulls: bool
    pull_ramp_time: float
    retract_after: float
    retry_after: float = -1.0
    retries: int = 0

    def __post_init__(self):
        what = "receiver grasp"
        for name in ("position_tolerance", "orientation_tolerance", "grasp_force_threshold",
                     "close_timeout", "pull_speed", "pull_distance"):
            store(self, name, positive(what, name, getattr(self, name)))
        for name in ("dwell_time", "grasp_confirm_time", "closed_width", "pull_delay",
                     "pull_ramp_time"):
            store(self, name, nonnegative(what, name, getattr(self, name)))
        if self.pull_timeout is not None:
            store(self, "pull_timeout", positive(what, "pull_timeout", self.pull_timeout, "s"))
        d = as_vectors(self.pull_direction, "receiver grasp pull_direction")
        if d.shape != (3,) or np.linalg.norm(d) < 1e-9:
            raise HandoverError("receiver grasp pull_direction must be a non-zero 3-vector "
                                f"(world frame); got {d.tolist()}")
        store(self, "pull_direction", tuple(float(v) for v in d))
        store(self, "pulls", bool(self.pulls))
        for name in ("retract_after", "retry_after"):  # negative: never
            store(self, name, finite(what, name, getattr(self, name), "s; negative: never"))
        r = self.retries
        if isinstance(r, bool) or not isinstance(r, numbers.Real) or int(r) != r or r < 0:
            raise HandoverError(f"receiver grasp retries must be a whole number ≥ 0; got {r}")
        store(self, "retries", int(r))

    @property
    def pull_unit(self) -> np.ndarray:
        """The pull's direction as a unit vector, world frame."""
        d = np.asarray(self.pull_direction, dtype=float)
        return d / np.linalg.norm(d)

    @property
    def pull_time_limit(self) -> float:
        """The pull's time-out, s (``pull_timeout``, or three times its nominal duration)."""
        if self.pull_timeout is not None:
            return self.pull_timeout
        return 3.0 * pull_duration(self.pull_distance, self.pull_speed, self.pull_ramp_time)


def _value(x):
    """``x``, or what it returns when it is a zero-argument callable (a lazy input)."""
    return x() if callable(x) else x


class ReceiverGraspStateMachine:
    """Pure-Python grasp logic of the receiver (section 6) in one state; feed it samples
    with :meth:`step`.

    ``parameters``: a :class:`ReceiverGraspParameters` (what it does, and when).
    ``state``: a vector of :data:`RECEIVER_STATE` to start from (copied; default: before
    the first sample); a machine owns its state (:mod:`~handover_drake.systems.named_state`).
    A missed grasp is tried again, as a person whose fingers closed on nothing reaches
    again: the ``missed`` event is the last miss, and :attr:`gave_up` says that no retry is
    left.
    """

    def __init__(self, parameters: ReceiverGraspParameters, state=None):
        self.parameters = checked(parameters, ReceiverGraspParameters,
                                  "ReceiverGraspStateMachine")
        self.pull_direction = parameters.pull_unit
        self._state = RECEIVER_STATE.copy(RECEIVER_STATE.initial() if state is None else state)

    # -- state ----------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (:data:`RECEIVER_STATE`)."""
        return self._state.copy()

    @property
    def phase(self) -> ReceiverPhase:
        return self._state["phase"]

    @property
    def events(self) -> dict[str, float]:
        """Event times (s); NaN for events that did not happen."""
        return {e: self._state[f"t_{e}"] for e in RECEIVER_EVENTS}

    @property
    def misses(self) -> int:
        """How many grasps were missed so far."""
        return int(self._state["misses"])

    @property
    def gave_up(self) -> bool:
        """Missed, with no retry left (or none allowed)."""
        p = self.parameters
        return self.phase == ReceiverPhase.MISSED and (
            p.retry_after < 0.0 or self.misses > p.retries)

    def is_near(self, hand, target) -> bool:
        """Whether the hand pose is within the tolerances of the target pose (7-vectors)."""
        return poses_near(self.parameters, hand, target)

    # -- dynamics -------------------------------------------------------------

    def step(self, t: float, *, hand_pose, target_pose, finger_force, finger_width=None,
             close=False) -> None:
        """Advance with the sample taken at time ``t`` (s).

        ``hand_pose``, ``target_pose`` (7-vectors, world), ``finger_force`` (N),
        ``finger_width`` (m, ``None``: no width check) and ``close`` (bool) may each be a
        value or a zero-argument callable returning it; a callable is only called in the
        phases that need its value.
        """
        phase = self._state["phase"]
        if phase == ReceiverPhase.APPROACH:
            self._approach(t, hand_pose, target_pose, close)
        elif phase == ReceiverPhase.CLOSING:
            self._closing(t, finger_force, finger_width)
        elif phase == ReceiverPhase.MISSED:
            self._missed(t)
        elif phase == ReceiverPhase.GRASPED:
            self._grasped(t, hand_pose)
        elif phase == ReceiverPhase.PULLING:
            self._pulling(t, hand_pose)

    def _approach(self, t, hand_pose, target_pose, close) -> None:
        s, p = self._state, self.parameters
        told = bool(_value(close))
        near = self.is_near(_value(hand_pose), _value(target_pose))
        if near:
            s.set_once("near_since", t)
        else:
            s.clear("near_since")
        if told or (near and t - s["near_since"] >= p.dwell_time - _SLACK):
            s["phase"] = ReceiverPhase.CLOSING
            s["t_close"] = t

    def _closing(self, t, finger_force, finger_width) -> None:
        s, p = self._state, self.parameters
        if float(_value(finger_force)) >= p.grasp_force_threshold:
            s.set_once("force_since", t)
            if t - s["force_since"] >= p.grasp_confirm_time - _SLACK:
                s["phase"] = ReceiverPhase.GRASPED
                s["t_grasp"] = t
            return
        s.clear("force_since")
        width = _value(finger_width)
        width_closed = width is not None and width <= p.closed_width
        if width_closed or t - s["t_close"] >= p.close_timeout - _SLACK:
            s["phase"] = ReceiverPhase.MISSED
            s["t_missed"] = t
            s["misses"] = s["misses"] + 1.0

    def _missed(self, t) -> None:
        s = self._state
        if not self.gave_up and t - s["t_missed"] >= self.parameters.retry_after - _SLACK:
            s["phase"] = ReceiverPhase.APPROACH  # reach again
            s.clear("near_since", "force_since")

    def _grasped(self, t, hand_pose) -> None:
        s, p = self._state, self.parameters
        if p.pulls and t - s["t_grasp"] >= p.pull_delay - _SLACK:
            s["phase"] = ReceiverPhase.PULLING
            s["t_pull_start"] = t
            s["pull_start_position"] = np.asarray(_value(hand_pose))[:3]

    def _pulling(self, t, hand_pose) -> None:
        s, p = self._state, self.parameters
        hand = np.asarray(_value(hand_pose))[:3]
        moved = float((hand - s["pull_start_position"]) @ self.pull_direction)
        # Done when the hand has moved the distance, or (a compliant hand that sags under
        # the load it now carries) when the commanded pull is complete.
        reached = moved >= p.pull_distance - PULL_DISTANCE_TOLERANCE or (
            self.pulled(t) >= p.pull_distance - _SLACK)
        if reached or t - s["t_pull_start"] >= p.pull_time_limit - _SLACK:
            s["phase"] = ReceiverPhase.HOLDING
            s["t_pull_end"] = t

    # -- outputs --------------------------------------------------------------

    @property
    def grip(self) -> float:
        """1 close the fingers, 0 open them."""
        return 1.0 if self.phase in _CLOSED_PHASES else 0.0

    @property
    def joint_grasp(self) -> float:
        """1 while the fingers hold the object (grasped, pulling, holding)."""
        return 1.0 if self.phase in _GRASPED_PHASES else 0.0

    @property
    def motion_scale(self) -> float:
        """1 during the approach, 0 after it."""
        return 1.0 if self.phase == ReceiverPhase.APPROACH else 0.0

    def retract(self, t: float) -> float:
        """1 once the pull has ended ``retract_after`` s ago (the receiver takes the object
        back to its start configuration), else 0."""
        s, after = self._state, self.parameters.retract_after
        if after < 0 or not s.is_set("t_pull_end") or self.phase != ReceiverPhase.HOLDING:
            return 0.0
        return 1.0 if t - s["t_pull_end"] >= after - _SLACK else 0.0

    def pull_twist(self, t: float) -> np.ndarray:
        """The pull's twist [v; ω] at time ``t``, world, m/s (zero unless pulling)."""
        s, p = self._state, self.parameters
        V = np.zeros(6)
        if self.phase == ReceiverPhase.PULLING:
            speed = trapezoid_pull(t - s["t_pull_start"], p.pull_distance, p.pull_speed,
                                   p.pull_ramp_time)[1]
            V[:3] = float(speed) * self.pull_direction
        return V

    def pulled(self, t: float) -> float:
        """Commanded pull distance at time ``t``, m."""
        s, p = self._state, self.parameters
        if not s.is_set("t_pull_start"):
            return 0.0
        t_stop = min(t, s["t_pull_end"]) if s.is_set("t_pull_end") else t
        return float(trapezoid_pull(t_stop - s["t_pull_start"], p.pull_distance, p.pull_speed,
                                    p.pull_ramp_time)[0])


def poses_near(parameters: ReceiverGraspParameters, hand, target) -> bool:
    """Whether the hand pose is within the grasp's tolerances of the target pose
    (7-vectors, world)."""
    hand, target = np.asarray(hand, float), np.asarray(target, float)
    if np.linalg.norm(hand[:3] - target[:3]) > parameters.position_tolerance:
        return False
    return rotation_angle(hand[3:], target[3:]) <= parameters.orientation_tolerance


class ReceiverGraspLogic(LeafSystem):
    """Drake wrapper of :class:`ReceiverGraspStateMachine`, updated every ``time_step`` (s)
    with ``parameters`` (a :class:`ReceiverGraspParameters`): the receiver closes its
    fingers at the target and then pulls the object away.

    Input ports:
        hand_pose (7): X_WH of the receiver's hand (grasp frame), world, m.
        target_pose (7): where the receiver is heading (e.g. its
            DSVelocitySource's ``target``), world, m.
        finger_force (1): squeeze force of the fingers on the object, N.
        finger_width (1, optional): finger opening, m (unconnected: no width check).
        close (1, optional): 1 = close now, whatever the distance.
        twist_approach (6, optional): the approach twist [v; ω], world, m/s, rad/s.

    Output ports:
        grip (1): 1 close the fingers, 0 open.
        joint_grasp (1): 1 while the fingers hold the object (grasped, pulling,
            holding), for the giver's ReleaseLogic.
        phase (1): 0 approach, 1 closing, 2 grasped, 3 pulling, 4 holding, 5 missed
            (:class:`ReceiverPhase`).
        motion_scale (1): 1 during the approach, 0 after it.
        pull_twist (6): the pull's twist [v; ω], world, m/s (zero unless pulling).
        pull_offset (3): the commanded pull displacement so far, world, m (for a
            pose-driven hand: feed it to its target's ``displacement`` input).
        twist (6): ``motion_scale · twist_approach + pull_twist``, world.
        event_times (5): times in s of close, grasp, pull_start, pull_end,
            missed (NaN until they happen).
        retract (1): 1 once the pull ended ``retract_after`` s ago (for the arm's IK).
        state (12): the discrete state, laid out as :data:`RECEIVER_STATE` (a copy; entry
            :attr:`PHASE_INDEX` is the phase), for logging.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "finger_width": "no width check",
        "close": "0: close at the target only",
        "twist_approach": "0: a pose-driven hand approaches on its own",
    }

    #: Where the ``state`` output holds the phase.
    PHASE_INDEX = RECEIVER_STATE.index("phase")

    def __init__(self, time_step: float, parameters: ReceiverGraspParameters):
        super().__init__()
        self.time_step = positive("ReceiverGraspLogic", "time_step", time_step, "s")
        self.parameters = checked(parameters, ReceiverGraspParameters, "ReceiverGraspLogic")
        self._hand_pose = self.DeclareVectorInputPort("hand_pose", 7)
        self._target_pose = self.DeclareVectorInputPort("target_pose", 7)
        self._finger_force = self.DeclareVectorInputPort("finger_force", 1)
        self._finger_width = self.DeclareVectorInputPort("finger_width", 1)
        self._close = self.DeclareVectorInputPort("close", 1)
        self._twist_approach = self.DeclareVectorInputPort("twist_approach", 6)
        state = self.DeclareDiscreteState(BasicVector(RECEIVER_STATE.initial()))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        deps = {self.time_ticket(), self.xd_ticket()}
        # The phase and what follows from it alone change only at an update: computed once
        # per update, however often they are read (the impedance reads joint_grasp each step).
        for name in ("grip", "joint_grasp", "phase", "motion_scale"):
            self.DeclareVectorOutputPort(
                name, 1, self._scalar_output(name), prerequisites_of_calc={self.xd_ticket()}
            )
        self.DeclareVectorOutputPort(
            "pull_twist", 6, self._calc_pull_twist, prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort(
            "pull_offset", 3, self._calc_pull_offset, prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort(
            "twist",
            6,
            self._calc_twist,
            prerequisites_of_calc={
                self.time_ticket(), self.xd_ticket(), self._twist_approach.ticket()
            },
        )
        self.DeclareVectorOutputPort(
            "event_times", len(RECEIVER_EVENTS), self._calc_events, prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort(
            "retract", 1,
            lambda c, o: o.SetAtIndex(0, self.machine_at(c).retract(c.get_time())),
            prerequisites_of_calc=deps,
        )
        self.DeclareStateOutputPort("state", state)

    @property
    def pull_direction(self) -> np.ndarray:
        """The pull's unit direction, world frame."""
        return self.parameters.pull_unit

    def machine_at(self, context) -> ReceiverGraspStateMachine:
        """A state machine in the state of ``context`` (its own copy: stepping it leaves the
        context unchanged)."""
        return ReceiverGraspStateMachine(self.parameters,
                                         context.get_discrete_state_vector().value())

    # -- queries --------------------------------------------------------------

    def phase(self, context) -> ReceiverPhase:
        return self.machine_at(context).phase

    def events(self, context) -> dict[str, float]:
        """Event times (s) recorded in ``context``; NaN for events that did not happen."""
        return self.machine_at(context).events

    def is_near(self, hand, target) -> bool:
        return poses_near(self.parameters, hand, target)

    # -- dynamics -------------------------------------------------------------

    def _update(self, context, discrete_state):
        machine = self.machine_at(context)
        width = self._finger_width

        def finger_width():
            return width.Eval(context)[0] if width.HasValue(context) else None

        machine.step(
            context.get_time(),
            hand_pose=lambda: self._hand_pose.Eval(context),
            target_pose=lambda: self._target_pose.Eval(context),
            finger_force=lambda: self._finger_force.Eval(context)[0],
            finger_width=finger_width,
            close=lambda: self._close.HasValue(context) and self._close.Eval(context)[0] >= 0.5,
        )
        discrete_state.get_mutable_vector().SetFromVector(machine.state)

    # -- outputs --------------------------------------------------------------

    def _scalar_output(self, name):
        def calc(context, output):
            machine = self.machine_at(context)
            value = float(machine.phase) if name == "phase" else getattr(machine, name)
            output.SetAtIndex(0, value)

        return calc

    def pull_twist(self, context) -> np.ndarray:
        return self.machine_at(context).pull_twist(context.get_time())

    def _calc_pull_twist(self, context, output):
        output.SetFromVector(self.pull_twist(context))

    def _calc_pull_offset(self, context, output):
        machine = self.machine_at(context)
        output.SetFromVector(machine.pulled(context.get_time()) * machine.pull_direction)

    def _calc_twist(self, context, output):
        machine = self.machine_at(context)
        V = machine.pull_twist(context.get_time())
        if machine.motion_scale > 0.0 and self._twist_approach.HasValue(context):
            V = V + self._twist_approach.Eval(context)
        output.SetFromVector(V)

    def _calc_events(self, context, output):
        events = self.machine_at(context).events
        output.SetFromVector(np.array([events[e] for e in RECEIVER_EVENTS]))


def AddReceiverGraspLogic(builder, time_step: float, parameters: ReceiverGraspParameters,
                          name: str = "receiver_grasp_logic") -> ReceiverGraspLogic:
    """Add a :class:`ReceiverGraspLogic` and return it (ports left to the caller)."""
    system = builder.AddNamedSystem(name, ReceiverGraspLogic(time_step, parameters))
    return system
