"""The receiver's side: where its hand goes, and how it takes the object.

Target sources give the receiver hand's goal (or, for a pose-driven floating
hand, its pose) as a 7-vector ``[x, y, z, qw, qx, qy, qz]`` in the world frame:

* :class:`FixedSiteTarget` — an exchange site fixed in advance (Table 2, cases 2-3);
* :class:`ReplayedHandTarget` — a recorded human hand trajectory, optionally time
  scaled (section 7's experiments);
* :class:`ScriptedTarget` — a hand that changes its pose at given times (figure 18).

:class:`ReceiverGraspStateMachine` (pure Python, wrapped by the LeafSystem
:class:`ReceiverGraspLogic`) is the receiver's behaviour at the target (section 6):
once its hand is within a tolerance of its target (or when told), it closes its
fingers until the finger force exceeds a threshold, and then pulls the object
upward (or along any direction) for a set distance.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import ClassVar

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.trajectories import PiecewisePose

from handover_drake.data.loaders import read_hand_poses
from handover_drake.errors import DataError, HandoverError
from handover_drake.geometry import (
    as_pose_sequence,
    as_vectors,
    make_sign_continuous,
    moving_average,
    rotation_angle,
)
from handover_drake.systems.conversions import spatial_velocity_to_twist
from handover_drake.systems.poses import pose_from_vector, pose_vector
from handover_drake.systems.pull import pull_duration, trapezoid_pull

# ---------------------------------------------------------------------------
# Target sources
# ---------------------------------------------------------------------------


class _HandTargetSource(LeafSystem):
    """Common ports of the target sources.

    Input ports:
        displacement (3, optional): added to the position, world frame, m
            (unconnected: 0), e.g. :class:`ReceiverGraspLogic` ``pull_offset`` to
            make a pose-driven hand pull the object away.

    Output ports:
        pose (7): X_WT, world frame, ``[x, y, z, qw, qx, qy, qz]``, m.
        twist (6): its rate V = [v; ω], world frame, m/s and rad/s (the
            displacement's rate is not included).
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {"displacement": "0: the target pose itself"}

    def __init__(self):
        super().__init__()
        self._displacement = self.DeclareVectorInputPort("displacement", 3)
        self.DeclareVectorOutputPort(
            "pose",
            7,
            self._calc_pose,
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "twist", 6, self._calc_twist, prerequisites_of_calc={self.time_ticket()}
        )

    def pose_at(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def twist_at(self, t: float) -> np.ndarray:
        return np.zeros(6)

    def _calc_pose(self, context, output):
        x = np.array(self.pose_at(context.get_time()))
        if self._displacement.HasValue(context):
            x[:3] += self._displacement.Eval(context)
        output.SetFromVector(x)

    def _calc_twist(self, context, output):
        output.SetFromVector(self.twist_at(context.get_time()))


class FixedSiteTarget(_HandTargetSource):
    """A fixed exchange site X_WS (cases 2 and 3 of Table 2).

    Output ports: pose (7) = X_WS (plus the optional displacement), twist (6) = 0.
    """

    def __init__(self, X_WS):
        super().__init__()
        self._pose = pose_vector(RigidTransform(X_WS))

    def pose_at(self, t: float) -> np.ndarray:
        return self._pose


class ReplayedHandTarget(_HandTargetSource):
    """A recorded hand trajectory played back in the world frame.

    The recorded poses ``(p, Q)`` at times ``t`` (recording frame R, scalar-first
    quaternions) are placed in the world by ``X_WR`` and interpolated linearly in
    position and by slerp in orientation (``PiecewisePose.MakeLinear``). At
    simulation time ``s`` the recording is at ``t[0] + time_scale · (s - start_time)``,
    held at its first pose before and at its last pose after. An optional
    centred moving average of ``smoothing_window`` samples removes tracking noise
    first (section 4.1).

    Output ports: pose (7), twist (6) (``time_scale`` times the recorded rate).
    """

    def __init__(
        self,
        t,
        p,
        Q,
        X_WR=None,
        time_scale: float = 1.0,
        start_time: float = 0.0,
        smoothing_window: int = 1,
    ):
        super().__init__()
        t, p, Q = as_pose_sequence(t, p, Q, "a recorded hand", error=DataError)
        if not (math.isfinite(time_scale) and time_scale > 0.0):
            raise HandoverError(f"time_scale must be a positive factor; got {time_scale}")
        Q = make_sign_continuous(Q)
        if smoothing_window > 1:
            p = moving_average(p, smoothing_window)
            Q = moving_average(Q, smoothing_window)
            Q /= np.linalg.norm(Q, axis=1, keepdims=True)
        X_WR = RigidTransform() if X_WR is None else RigidTransform(X_WR)
        poses = [
            X_WR @ pose_from_vector(np.concatenate([pi, qi])) for pi, qi in zip(p, Q, strict=True)
        ]
        self._trajectory = PiecewisePose.MakeLinear(list(t - t[0]), poses)
        self.duration = float(t[-1] - t[0])
        self.time_scale = float(time_scale)
        self.start_time = float(start_time)
        self._first = pose_vector(poses[0])
        self._last = pose_vector(poses[-1])

    @classmethod
    def from_npz(cls, path, hand: str = "taker", **kwargs) -> ReplayedHandTarget:
        """Replay ``{hand}_p`` / ``{hand}_Q`` against ``t`` of an ``.npz`` file (e.g. the
        shipped ``kth_sample_hands.npz``, whose hands are ``giver`` and ``taker``)."""
        keys = ("t", f"{hand}_p", f"{hand}_Q")
        arrays = read_hand_poses(path, keys)
        t, p, Q = (arrays[k] for k in keys)
        return cls(t, p, Q, **kwargs)

    def _recording_time(self, s: float) -> float | None:
        tau = self.time_scale * (s - self.start_time)
        if tau <= 0.0 or tau >= self.duration:
            return None
        return tau

    def pose_at(self, s: float) -> np.ndarray:
        tau = self.time_scale * (s - self.start_time)
        if tau <= 0.0:
            return self._first
        if tau >= self.duration:
            return self._last
        return pose_vector(self._trajectory.GetPose(tau))

    def twist_at(self, s: float) -> np.ndarray:
        tau = self._recording_time(s)
        if tau is None:
            return np.zeros(6)
        V_drake = SpatialVelocity(np.asarray(self._trajectory.GetVelocity(tau)).ravel())
        return self.time_scale * spatial_velocity_to_twist(V_drake)


class ScriptedTarget(_HandTargetSource):
    """A hand that changes its pose at given times (figure 18: three changes mid-approach).

    ``changes`` is a list of ``(time_s, X_W)`` in increasing time; the first pose
    holds until the second change begins. Each change moves from the previous
    pose to the new one over ``transition_time`` seconds (linear position,
    slerp orientation; ``0`` gives a step).

    Output ports: pose (7), twist (6).
    """

    def __init__(self, changes, transition_time: float = 0.3):
        super().__init__()
        changes = list(changes)
        if len(changes) < 1:
            raise HandoverError("a scripted target needs at least one (time, pose) entry")
        if not (math.isfinite(transition_time) and transition_time >= 0.0):
            raise HandoverError(f"transition_time must be ≥ 0 s; got {transition_time}")
        times = np.array([float(c[0]) for c in changes])
        if np.any(np.diff(times) < transition_time) or np.any(np.diff(times) <= 0.0):
            raise HandoverError(
                f"scripted pose changes at {times.tolist()} s must be increasing and at least "
                f"transition_time = {transition_time} s apart"
            )
        self.times = times
        self.poses = [RigidTransform(c[1]) for c in changes]
        self.transition_time = float(transition_time)
        self._trajectory = None
        if transition_time > 0.0 and len(changes) > 1:
            knot_t = [times[0] - 1.0, times[1]]
            knots = [self.poses[0], self.poses[0]]
            for i in range(1, len(changes)):
                knot_t += [times[i] + transition_time]
                knots += [self.poses[i]]
                if i + 1 < len(changes):
                    knot_t += [times[i + 1]]
                    knots += [self.poses[i]]
            keep = np.concatenate([[True], np.diff(knot_t) > 0.0])
            self._trajectory = PiecewisePose.MakeLinear(
                [k for k, m in zip(knot_t, keep, strict=True) if m],
                [k for k, m in zip(knots, keep, strict=True) if m],
            )
        self._vectors = [pose_vector(X) for X in self.poses]

    def _inside(self, t: float) -> bool:
        return (
            self._trajectory is not None
            and self._trajectory.start_time() < t < self._trajectory.end_time()
        )

    def pose_at(self, t: float) -> np.ndarray:
        if self._inside(t):
            return pose_vector(self._trajectory.GetPose(t))
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        return self._vectors[max(i, 0)]

    def twist_at(self, t: float) -> np.ndarray:
        if not self._inside(t):
            return np.zeros(6)
        V_drake = SpatialVelocity(np.asarray(self._trajectory.GetVelocity(t)).ravel())
        return spatial_velocity_to_twist(V_drake)


def figure18_pose_changes(
    X_W0, times=(1.0, 2.0, 3.0), shift: float = 0.1, turn_deg: float = 20.0
) -> list:
    """The three-pose-changes script of figure 18 around a start pose ``X_W0``.

    After starting at ``X_W0`` the hand moves, at each of the three ``times``, by
    ``shift`` metres (sideways, up, then back toward the giver) and turns by
    ``turn_deg`` about a different axis of its own frame. Returns the
    ``(time, pose)`` list for :class:`ScriptedTarget` (starting at time 0).
    """
    X_W0 = RigidTransform(X_W0)
    if len(times) != 3:
        raise HandoverError(f"figure 18 has three pose changes; got times {list(times)}")
    a = math.radians(turn_deg)
    steps = [
        (np.array([0.0, shift, 0.0]), RotationMatrix.MakeZRotation(a)),
        (np.array([0.0, 0.0, shift]), RotationMatrix.MakeXRotation(-a)),
        (np.array([-shift, -shift, -0.5 * shift]), RotationMatrix.MakeYRotation(a)),
    ]
    changes = [(0.0, X_W0)]
    X = X_W0
    for t, (dp, R) in zip(times, steps, strict=True):
        X = RigidTransform(X.rotation() @ R, X.translation() + dp)
        changes.append((float(t), X))
    return changes


def AddHandTarget(builder, source, name: str) -> _HandTargetSource:
    """Add a target source (fixed, replayed or scripted) and return it."""
    system = builder.AddSystem(source)
    system.set_name(name)
    return system


# ---------------------------------------------------------------------------
# Grasp logic
# ---------------------------------------------------------------------------
# ---------------------------------------------------------------------------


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

_R_FIELDS = (
    "phase", "near_since", "force_since", "start_x", "start_y", "start_z",
    *(f"t_{e}" for e in RECEIVER_EVENTS), "misses",
)
_R = {name: i for i, name in enumerate(_R_FIELDS)}

#: The pull counts as done once the hand has moved this close to the pull distance, m.
PULL_DISTANCE_TOLERANCE = 1e-3

_CLOSED_PHASES = (
    ReceiverPhase.CLOSING, ReceiverPhase.GRASPED, ReceiverPhase.PULLING, ReceiverPhase.HOLDING
)
_GRASPED_PHASES = (ReceiverPhase.GRASPED, ReceiverPhase.PULLING, ReceiverPhase.HOLDING)


def _value(x):
    """``x``, or what it returns when it is a zero-argument callable (a lazy input)."""
    return x() if callable(x) else x


class ReceiverGraspStateMachine:
    """Pure-Python grasp logic of the receiver (section 6); feed it samples with :meth:`step`.

    Approach: when the hand has been within ``position_tolerance`` (m) and
    ``orientation_tolerance`` (rad) of its target for ``dwell_time`` (s) — or it is told to
    ``close`` — it stops and closes. Once the finger force stays at or above
    ``grasp_force_threshold`` (N) for ``grasp_confirm_time`` (s) the grasp is joint. If
    instead the fingers close to ``closed_width`` (m) or ``close_timeout`` (s) passes, the
    grasp is missed. ``pull_delay`` (s) after the grasp the hand pulls along
    ``pull_direction`` (world) at ``pull_speed`` (m/s) until it has moved ``pull_distance``
    (m) or ``pull_timeout`` (s; ``None``: three times the pull's nominal duration) passes,
    then holds. The pull's speed ramps up and down over ``pull_ramp_time`` (s;
    :func:`~handover_drake.systems.pull.trapezoid_pull`), so a compliant arm's force on
    the object still held by the giver grows smoothly. With ``pulls`` false it closes but
    never pulls. A missed grasp is tried again, as a person whose fingers closed on nothing
    reaches again: ``retry_after`` (s) after the miss (its fingers open again meanwhile) it
    is back in the approach, up to ``retries`` times (``retry_after < 0``: never); the
    ``missed`` event is the last miss, and :attr:`gave_up` says that no retry is left.

    The state is a flat float vector (:meth:`to_vector` / :meth:`from_vector`) so that a
    Drake system can keep it in its discrete state.
    """

    def __init__(
        self, *, position_tolerance: float, orientation_tolerance: float, dwell_time: float,
        grasp_force_threshold: float, grasp_confirm_time: float, closed_width: float,
        close_timeout: float, pull_delay: float, pull_direction, pull_speed: float,
        pull_distance: float, pull_timeout: float | None, pulls: bool,
        pull_ramp_time: float, retract_after: float, retry_after: float = -1.0,
        retries: int = 0,
    ):
        positive = {
            "position_tolerance": position_tolerance,
            "orientation_tolerance": orientation_tolerance,
            "grasp_force_threshold": grasp_force_threshold,
            "close_timeout": close_timeout,
            "pull_speed": pull_speed,
            "pull_distance": pull_distance,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise HandoverError(f"{name} must be a positive number; got {value}")
        for name, value in (
            ("dwell_time", dwell_time),
            ("grasp_confirm_time", grasp_confirm_time),
            ("closed_width", closed_width),
            ("pull_delay", pull_delay),
            ("pull_ramp_time", pull_ramp_time),
        ):
            if not (math.isfinite(value) and value >= 0.0):
                raise HandoverError(f"{name} must be ≥ 0; got {value}")
        if pull_timeout is not None and not (math.isfinite(pull_timeout) and pull_timeout > 0):
            raise HandoverError(f"pull_timeout must be a positive number of s; got {pull_timeout}")
        d = as_vectors(pull_direction, "pull_direction")
        if np.linalg.norm(d) < 1e-9:
            raise HandoverError("pull_direction must be a non-zero vector (world frame)")
        self.position_tolerance = float(position_tolerance)
        self.orientation_tolerance = float(orientation_tolerance)
        self.dwell_time = float(dwell_time)
        self.grasp_force_threshold = float(grasp_force_threshold)
        self.grasp_confirm_time = float(grasp_confirm_time)
        self.closed_width = float(closed_width)
        self.close_timeout = float(close_timeout)
        self.pull_delay = float(pull_delay)
        self.pull_direction = d / np.linalg.norm(d)
        self.pull_speed = float(pull_speed)
        self.pull_distance = float(pull_distance)
        self.pull_ramp_time = float(pull_ramp_time)
        if not math.isfinite(retract_after):
            raise HandoverError(f"retract_after must be finite (negative: never); got "
                                f"{retract_after}")
        self.retract_after = float(retract_after)
        self.pull_timeout = (
            3.0 * pull_duration(pull_distance, pull_speed, self.pull_ramp_time)
            if pull_timeout is None else float(pull_timeout)
        )
        self.pulls = bool(pulls)
        if not math.isfinite(retry_after):
            raise HandoverError(f"retry_after must be finite (negative: never); got "
                                f"{retry_after}")
        if isinstance(retries, bool) or int(retries) != retries or retries < 0:
            raise HandoverError(f"retries must be a whole number ≥ 0; got {retries}")
        self.retry_after = float(retry_after)
        self.retries = int(retries)
        self._x = self.initial_vector()

    # -- state ----------------------------------------------------------------

    @staticmethod
    def initial_vector() -> np.ndarray:
        x0 = np.full(len(_R_FIELDS), np.nan)
        x0[_R["phase"]] = float(ReceiverPhase.APPROACH)
        x0[_R["misses"]] = 0.0
        return x0

    def to_vector(self) -> np.ndarray:
        return self._x.copy()

    def from_vector(self, x) -> None:
        x = np.asarray(x, dtype=float)
        if x.shape != (len(_R_FIELDS),):
            raise HandoverError(f"receiver grasp state must have {len(_R_FIELDS)} entries")
        self._x = x.copy()

    @property
    def phase(self) -> ReceiverPhase:
        return ReceiverPhase(int(self._x[_R["phase"]]))

    @property
    def events(self) -> dict[str, float]:
        """Event times (s); NaN for events that did not happen."""
        return {e: float(self._x[_R[f"t_{e}"]]) for e in RECEIVER_EVENTS}

    def is_near(self, hand, target) -> bool:
        """Whether the hand pose is within the tolerances of the target pose (7-vectors)."""
        hand, target = np.asarray(hand, float), np.asarray(target, float)
        if np.linalg.norm(hand[:3] - target[:3]) > self.position_tolerance:
            return False
        return rotation_angle(hand[3:], target[3:]) <= self.orientation_tolerance

    # -- dynamics -------------------------------------------------------------

    def step(self, t: float, *, hand_pose, target_pose, finger_force, finger_width=None,
             close=False) -> None:
        """Advance with the sample taken at time ``t`` (s).

        ``hand_pose``, ``target_pose`` (7-vectors, world), ``finger_force`` (N),
        ``finger_width`` (m, ``None``: no width check) and ``close`` (bool) may each be a
        value or a zero-argument callable returning it; a callable is only called in the
        phases that need its value.
        """
        x = self._x
        phase = self.phase
        eps = 1e-9
        if phase == ReceiverPhase.APPROACH:
            told = bool(_value(close))
            near = self.is_near(_value(hand_pose), _value(target_pose))
            if near:
                if math.isnan(x[_R["near_since"]]):
                    x[_R["near_since"]] = t
            else:
                x[_R["near_since"]] = np.nan
            if told or (near and t - x[_R["near_since"]] >= self.dwell_time - eps):
                phase = ReceiverPhase.CLOSING
                x[_R["t_close"]] = t
        elif phase == ReceiverPhase.CLOSING:
            force = float(_value(finger_force))
            if force >= self.grasp_force_threshold:
                if math.isnan(x[_R["force_since"]]):
                    x[_R["force_since"]] = t
                if t - x[_R["force_since"]] >= self.grasp_confirm_time - eps:
                    phase = ReceiverPhase.GRASPED
                    x[_R["t_grasp"]] = t
            else:
                x[_R["force_since"]] = np.nan
                width = _value(finger_width)
                width_closed = width is not None and width <= self.closed_width
                if width_closed or t - x[_R["t_close"]] >= self.close_timeout - eps:
                    phase = ReceiverPhase.MISSED
                    x[_R["t_missed"]] = t
                    x[_R["misses"]] += 1.0
        elif phase == ReceiverPhase.MISSED:
            if not self.gave_up and t - x[_R["t_missed"]] >= self.retry_after - eps:
                phase = ReceiverPhase.APPROACH  # reach again
                x[_R["near_since"]] = np.nan
                x[_R["force_since"]] = np.nan
        elif phase == ReceiverPhase.GRASPED:
            if self.pulls and t - x[_R["t_grasp"]] >= self.pull_delay - eps:
                phase = ReceiverPhase.PULLING
                x[_R["t_pull_start"]] = t
                x[_R["start_x"] : _R["start_z"] + 1] = np.asarray(_value(hand_pose))[:3]
        elif phase == ReceiverPhase.PULLING:
            hand = np.asarray(_value(hand_pose))[:3]
            moved = float((hand - x[_R["start_x"] : _R["start_z"] + 1]) @ self.pull_direction)
            # Done when the hand has moved the distance, or (a compliant hand that sags under
            # the load it now carries) when the commanded pull is complete.
            reached = moved >= self.pull_distance - PULL_DISTANCE_TOLERANCE or (
                self.pulled(t) >= self.pull_distance - 1e-9)
            if reached or t - x[_R["t_pull_start"]] >= self.pull_timeout - eps:
                phase = ReceiverPhase.HOLDING
                x[_R["t_pull_end"]] = t
        x[_R["phase"]] = float(phase)

    @property
    def misses(self) -> int:
        """How many grasps were missed so far."""
        return int(self._x[_R["misses"]])

    @property
    def gave_up(self) -> bool:
        """Missed, with no retry left (or none allowed)."""
        return self.phase == ReceiverPhase.MISSED and (
            self.retry_after < 0.0 or self.misses > self.retries)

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
        end = self._x[_R["t_pull_end"]]
        if self.retract_after < 0 or math.isnan(end) or self.phase != ReceiverPhase.HOLDING:
            return 0.0
        return 1.0 if t - end >= self.retract_after - 1e-9 else 0.0

    def pull_twist(self, t: float) -> np.ndarray:
        """The pull's twist [v; ω] at time ``t``, world, m/s (zero unless pulling)."""
        V = np.zeros(6)
        if self.phase == ReceiverPhase.PULLING:
            speed = trapezoid_pull(t - self._x[_R["t_pull_start"]], self.pull_distance,
                                   self.pull_speed, self.pull_ramp_time)[1]
            V[:3] = float(speed) * self.pull_direction
        return V

    def pulled(self, t: float) -> float:
        """Commanded pull distance at time ``t``, m."""
        x = self._x
        start = x[_R["t_pull_start"]]
        if math.isnan(start):
            return 0.0
        end = x[_R["t_pull_end"]]
        t_stop = t if math.isnan(end) else min(t, end)
        return float(trapezoid_pull(t_stop - start, self.pull_distance, self.pull_speed,
                                    self.pull_ramp_time)[0])


class ReceiverGraspLogic(LeafSystem):
    """Drake wrapper of :class:`ReceiverGraspStateMachine`, updated every ``time_step``.

    The receiver closes its fingers at the target and then pulls the object away; the
    parameters (all required) are those of :class:`ReceiverGraspStateMachine`.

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
        phase (1): 0 approach, 1 closing, 2 grasped, 3 pulling, 4 holding, 5 missed.
        motion_scale (1): 1 during the approach, 0 after it.
        pull_twist (6): the pull's twist [v; ω], world, m/s (zero unless pulling).
        pull_offset (3): the commanded pull displacement so far, world, m (for a
            pose-driven hand: feed it to its target's ``displacement`` input).
        twist (6): ``motion_scale · twist_approach + pull_twist``, world.
        event_times (5): times in s of close, grasp, pull_start, pull_end,
            missed (NaN until they happen).
        retract (1): 1 once the pull ended ``retract_after`` s ago (for the arm's IK).
        state (12): the state machine's state vector (a copy of the discrete state;
            entry :attr:`PHASE_INDEX` is the phase), for logging.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "finger_width": "no width check",
        "close": "0: close at the target only",
        "twist_approach": "0: a pose-driven hand approaches on its own",
    }

    #: Where the ``state`` output holds the phase.
    PHASE_INDEX = _R["phase"]

    def __init__(self, time_step: float, **parameters):
        super().__init__()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise HandoverError(f"time_step must be a positive number; got {time_step}")
        self.time_step = float(time_step)
        self._machine = ReceiverGraspStateMachine(**parameters)
        self._hand_pose = self.DeclareVectorInputPort("hand_pose", 7)
        self._target_pose = self.DeclareVectorInputPort("target_pose", 7)
        self._finger_force = self.DeclareVectorInputPort("finger_force", 1)
        self._finger_width = self.DeclareVectorInputPort("finger_width", 1)
        self._close = self.DeclareVectorInputPort("close", 1)
        self._twist_approach = self.DeclareVectorInputPort("twist_approach", 6)
        state = self.DeclareDiscreteState(BasicVector(self._machine.initial_vector()))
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
    def machine(self) -> ReceiverGraspStateMachine:
        """The state machine (its parameters; its state is that of the last context read)."""
        return self._machine

    @property
    def pull_direction(self) -> np.ndarray:
        return self._machine.pull_direction

    def machine_at(self, context) -> ReceiverGraspStateMachine:
        """The state machine in the state of ``context``."""
        self._machine.from_vector(context.get_discrete_state_vector().value())
        return self._machine

    # -- queries --------------------------------------------------------------

    def phase(self, context) -> ReceiverPhase:
        return self.machine_at(context).phase

    def events(self, context) -> dict[str, float]:
        """Event times (s) recorded in ``context``; NaN for events that did not happen."""
        return self.machine_at(context).events

    def is_near(self, hand, target) -> bool:
        return self._machine.is_near(hand, target)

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
        discrete_state.get_mutable_vector().SetFromVector(machine.to_vector())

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


def AddReceiverGraspLogic(builder, time_step: float, name: str = "receiver_grasp_logic",
                          **parameters):
    """Add a :class:`ReceiverGraspLogic` and return it (ports left to the caller)."""
    system = builder.AddSystem(ReceiverGraspLogic(time_step, **parameters))
    system.set_name(name)
    return system
