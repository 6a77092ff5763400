"""The giver's own joint-grasp cue (section 5): vision, optionally confirmed by the wrist.

The paper's giver "uses vision to confirm that a joint grasp happened" before its
haptic release may trigger. The giver knows where the object's free part is: at a
constant offset ``X_HR`` from its own hand (the receiver's grasp frame in the giver's
hand frame, :func:`handover_drake.scenario.builder.hand_target_offset`). The **grasp
region** is a ball of ``region_radius`` around that point, with an orientation
tolerance on the perceived hand. The state machine:

0. ``SEARCHING``: the perceived receiver hand is outside the region.
1. ``DWELLING``: it is inside; after ``dwell_time`` inside without interruption the
   hand has settled on the object.
2. ``CONFIRMING``: with the wrist-force signature on, the horizontal wrist force
   (perpendicular to gravity) at the end of the dwell is the reference; the receiver's
   fingers closing on the object push it sideways in the giver's grip, so a change of at
   least ``force_threshold`` lasting ``force_confirm_time`` confirms the joint grasp. If
   none comes within ``vision_only_after`` the vision cue alone confirms (the zero-crossing
   detector of the release still guards the opening). Without the signature the end of
   the dwell confirms at once.
3. ``JOINT_GRASP``: ``joint_grasp`` is 1 until the perceived hand has been farther than
   ``exit_radius`` from the region's centre for ``exit_time`` (back to 0).

**Settled** (the ``settled`` output, for the release): the horizontal wrist force
(low-passed, :data:`SETTLE_FILTER_TIME`) has not changed by ``force_threshold`` for
``settle_time``. A receiver finger that has just
touched the object pushes it sideways, and can lift it, before the other finger presses;
the release waits for the push to end (the second finger balances it).

Leaving the region before confirmation returns to ``SEARCHING``. While the camera has
lost the hand (``tracking`` 0) nothing changes: no sample counts toward the dwell, and a
joint grasp is not withdrawn.

Only what a robot has goes in: its own hand pose (from its joints), the perceived other
hand, the camera's tracking flag, its wrist force. :class:`JointGraspDetector` is pure
Python (tested on recorded traces); :class:`JointGraspDetection` is its LeafSystem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.geometry import rotation_angle
from handover_drake.systems.named_state import TIME_SLACK, Field, StateLayout, phase_field
from handover_drake.systems.parameters import checked, nonnegative, positive, store
from handover_drake.systems.poses import (
    checked_pose_vector,
    compose_pose,
    pose_from_vector,
    pose_vector,
)
from handover_drake.systems.velocity_filter import lag_coefficient

#: Time constant (s) of the low-pass on the horizontal wrist force that ``settled`` watches:
#: long enough to pass over the jitter of the giver's own command (which follows a noisy
#: perceived target), short enough that a finger's push of several newtons lasting a few
#: tens of milliseconds comes through.
SETTLE_FILTER_TIME = 0.02


class JointGraspPhase(IntEnum):
    """Phases of :class:`JointGraspDetector` (values of the ``phase`` port)."""

    SEARCHING = 0
    DWELLING = 1
    CONFIRMING = 2
    JOINT_GRASP = 3


#: Event names, in the order of the ``event_times`` port (NaN until they happen; the
#: first occurrence is kept).
JOINT_GRASP_EVENTS = ("entered", "settled", "signature", "joint_grasp", "withdrawn")

#: The state of :class:`JointGraspDetector` (the discrete state of
#: :class:`JointGraspDetection`; world frame, m, s, N). The phase and since when it has
#: lasted; since when the perceived hand has been beyond the exit radius; since when the
#: wrist force has differed from its reference by the threshold; that reference (the
#: horizontal force when the dwell ended); each event's time (``t_entered`` ...). For the
#: inertia-compensated force, the last two samples of the giver's hand position and their
#: times and the last wrist force. For ``settled``: the low-passed horizontal force at its
#: last change of ``force_threshold`` and the time of that change, and that force
#: low-passed with the time of its last sample. "Not yet" is NaN.
JOINT_GRASP_STATE = StateLayout("joint-grasp state", (
    phase_field("phase", JointGraspPhase, JointGraspPhase.SEARCHING),
    "since", "out_since", "signature_since", Field("reference_force", size=3),
    *(f"t_{e}" for e in JOINT_GRASP_EVENTS),
    Field("hand_position", size=3), Field("previous_hand_position", size=3),
    "hand_time", "previous_hand_time", Field("wrist_force", size=3),
    Field("settle_reference", size=3), "force_changed_at",
    Field("filtered_force", size=3), "filtered_at",
))

_WHAT = "joint-grasp"


@dataclass(frozen=True)
class JointGraspParameters:
    """Settings of :class:`JointGraspDetector` (m, rad, s, N); the scenario's
    ``ReleaseConfig.joint_grasp_parameters()`` makes them from a scenario.
    """

    #: The grasp region: a ball of this radius around the expected receiver hand ...
    region_radius: float
    #: ... and this tolerance on the perceived hand's orientation.
    orientation_tolerance: float
    #: Time inside the region before the hand counts as settled.
    dwell_time: float
    #: How far (at least ``region_radius``) and how long the hand must be away to withdraw
    #: a joint grasp.
    exit_radius: float
    exit_time: float
    #: Require the wrist-force signature of the fingers closing: a change of the
    #: horizontal force of ``force_threshold`` lasting ``force_confirm_time``.
    force_signature: bool
    force_threshold: float
    force_confirm_time: float
    #: After this long settled without a signature, confirm anyway; ``inf`` never.
    vision_only_after: float
    #: The horizontal force must not have changed by ``force_threshold`` for this long for
    #: ``settled`` (0: always settled).
    settle_time: float = 0.0

    def __post_init__(self):
        for name in ("region_radius", "orientation_tolerance", "exit_radius",
                     "force_threshold"):
            store(self, name, positive(_WHAT, name, getattr(self, name)))
        for name in ("dwell_time", "exit_time", "force_confirm_time", "settle_time"):
            store(self, name, nonnegative(_WHAT, name, getattr(self, name), "s"))
        if self.exit_radius < self.region_radius:
            raise HandoverError(
                f"joint-grasp exit_radius {self.exit_radius} m must be at least region_radius "
                f"{self.region_radius} m")
        v = float(self.vision_only_after)
        if math.isnan(v) or v < 0.0:
            raise HandoverError(f"joint-grasp vision_only_after must be ≥ 0 s (inf: never); "
                                f"got {v}")
        store(self, "vision_only_after", v)
        store(self, "force_signature", bool(self.force_signature))


class JointGraspDetector:
    """Pure state machine of the giver's joint-grasp cue (see the module docstring).

    It holds no state: :meth:`step` maps a state vector (:data:`JOINT_GRASP_STATE`) and a
    sample to the next state vector.

    Parameters:
        parameters: the :class:`JointGraspParameters`.
        X_HR: the expected receiver hand pose in the giver's hand frame (a RigidTransform).
        inertial_mass: the mass the wrist accelerates (gripper and held object), kg; its
            inertial force is removed from the wrist force (0: no compensation).
        gravity: the gravity vector (world, m/s²), to take the horizontal force.
    """

    def __init__(self, parameters: JointGraspParameters, X_HR, inertial_mass: float = 0.0,
                 gravity=(0.0, 0.0, -9.81)):
        self.parameters = checked(parameters, JointGraspParameters, "JointGraspDetector")
        self.X_HR = RigidTransform(X_HR)
        offset = pose_vector(self.X_HR)
        self._p_HR, self._q_HR = offset[:3].tolist(), offset[3:].tolist()
        self.inertial_mass = nonnegative(_WHAT, "inertial_mass", inertial_mass, "kg")
        g = np.asarray(gravity, float)
        if g.shape != (3,) or not np.linalg.norm(g) > 0.0:
            raise HandoverError("joint-grasp gravity must be a non-zero 3-vector")
        self._up = -g / np.linalg.norm(g)

    # -- state ----------------------------------------------------------------------

    @staticmethod
    def initial_state() -> np.ndarray:
        return JOINT_GRASP_STATE.initial()

    @staticmethod
    def phase_of(x) -> JointGraspPhase:
        return JOINT_GRASP_STATE.copy(x)["phase"]

    @staticmethod
    def events_of(x) -> dict[str, float]:
        s = JOINT_GRASP_STATE.copy(x)
        return {e: s[f"t_{e}"] for e in JOINT_GRASP_EVENTS}

    def settled_of(self, x, t: float) -> float:
        """1 when the horizontal wrist force has not changed by ``force_threshold`` for
        ``settle_time`` before ``t`` (or no force is known), else 0."""
        s = JOINT_GRASP_STATE.copy(x)
        settle_time = self.parameters.settle_time
        if settle_time == 0.0 or not s.is_set("force_changed_at"):
            return 1.0
        return 1.0 if t - s["force_changed_at"] >= settle_time - TIME_SLACK else 0.0

    @staticmethod
    def joint_grasp_of(x) -> float:
        return 1.0 if JointGraspDetector.phase_of(x) == JointGraspPhase.JOINT_GRASP else 0.0

    # -- geometry -------------------------------------------------------------------

    def region_centre(self, hand_pose) -> np.ndarray:
        """The expected receiver hand pose (7) for the giver's hand at ``hand_pose`` (7)."""
        return compose_pose(checked_pose_vector(hand_pose), self._p_HR, self._q_HR)

    def offsets(self, hand_pose, other_pose) -> tuple[float, float]:
        """(distance in m, angle in rad) of the perceived hand from the region's centre."""
        c = self.region_centre(hand_pose)
        other = np.asarray(other_pose, float)
        angle = rotation_angle(other[3:], c[3:])
        return float(np.linalg.norm(other[:3] - c[:3])), angle

    def horizontal(self, force) -> np.ndarray:
        f = np.asarray(force, float)
        return f - (f @ self._up) * self._up

    def _contact_force(self, s, t, hand_pose, wrist_force):
        """The horizontal wrist force without the carried mass's inertia, at the previous
        sample (the acceleration is a central difference there); None until three hand
        positions are known. Updates the position and force history in ``s``."""
        p0 = np.asarray(hand_pose[:3], float)
        p1, p2 = s["hand_position"], s["previous_hand_position"]
        t1, t2 = s["hand_time"], s["previous_hand_time"]
        f1 = s["wrist_force"]
        s["previous_hand_position"], s["previous_hand_time"] = p1, t1
        s["hand_position"], s["hand_time"] = p0, t
        s["wrist_force"] = wrist_force
        if self.inertial_mass == 0.0:
            return self.horizontal(wrist_force)
        if not (math.isfinite(t1) and math.isfinite(t2)) or t - t1 <= 0 or t1 - t2 <= 0:
            return None
        a = ((p0 - p1) / (t - t1) - (p1 - p2) / (t1 - t2)) / (0.5 * (t - t2))
        return self.horizontal(f1 - self.inertial_mass * a)

    def _track_settling(self, s, t, force) -> None:
        """Low-pass the horizontal contact force and note when it last changed by
        ``force_threshold`` (for ``settled``)."""
        if not s.is_set("filtered_force"):
            lp = np.array(force, float)
        else:
            lp = s["filtered_force"]
            a = 1.0 - math.exp(-max(t - s["filtered_at"], 0.0) / SETTLE_FILTER_TIME)
            lp = lp + a * (force - lp)
        s["filtered_force"], s["filtered_at"] = lp, t
        first = not s.is_set("settle_reference")
        if first or np.linalg.norm(lp - s["settle_reference"]) >= self.parameters.force_threshold:
            s["settle_reference"] = lp
            if not first:  # a change of the horizontal force
                s["force_changed_at"] = t

    # -- dynamics -------------------------------------------------------------------

    def step(self, x, t: float, hand_pose, other_pose, tracking: float = 1.0,
             wrist_force=None) -> np.ndarray:
        """The state after the sample at ``t`` (s): the giver's hand pose (7), the perceived
        receiver hand (7), the camera's tracking flag, the wrist force (3, world, N, or None
        when no wrist sensor is connected)."""
        s = JOINT_GRASP_STATE.copy(x)
        if tracking < 0.5:
            return s.vector
        p = self.parameters
        sensed = wrist_force is not None
        if sensed:
            wrist_force = self._contact_force(s, t, hand_pose, np.asarray(wrist_force, float))
            if wrist_force is not None:
                self._track_settling(s, t, wrist_force)
        phase = s["phase"]
        dist, angle = self.offsets(hand_pose, other_pose)
        if phase == JointGraspPhase.JOINT_GRASP:
            self._watch_exit(s, t, dist)
            return s.vector
        if not (dist <= p.region_radius and angle <= p.orientation_tolerance):
            self._go(s, t, JointGraspPhase.SEARCHING)
            return s.vector
        if phase == JointGraspPhase.SEARCHING:
            self._go(s, t, JointGraspPhase.DWELLING)
            s.set_once("t_entered", t)
            phase = JointGraspPhase.DWELLING
        if phase == JointGraspPhase.DWELLING:
            self._dwell(s, t, sensed, wrist_force)
        else:
            self._confirming(s, t, wrist_force)
        return s.vector

    @staticmethod
    def _go(s, t: float, phase: JointGraspPhase) -> None:
        s["phase"] = phase
        s["since"] = t

    def _confirm(self, s, t: float) -> None:
        self._go(s, t, JointGraspPhase.JOINT_GRASP)
        s.clear("out_since")
        s.set_once("t_joint_grasp", t)

    def _watch_exit(self, s, t: float, dist: float) -> None:
        """Joint grasp: withdrawn once the hand has been beyond the exit radius long enough."""
        p = self.parameters
        if dist <= p.exit_radius:
            s.clear("out_since")
            return
        s.set_once("out_since", t)
        if t - s["out_since"] >= p.exit_time - TIME_SLACK:
            self._go(s, t, JointGraspPhase.SEARCHING)
            s.set_once("t_withdrawn", t)

    def _dwell(self, s, t: float, sensed: bool, wrist_force) -> None:
        """Inside the region: after the dwell, confirm (vision only) or start confirming
        with the wrist force as the reference."""
        p = self.parameters
        if t - s["since"] < p.dwell_time - TIME_SLACK:
            return
        s.set_once("t_settled", t)
        use_force = p.force_signature and sensed
        if use_force and wrist_force is None:
            return  # the first samples: no acceleration yet
        if not use_force:
            self._confirm(s, t)
            return
        self._go(s, t, JointGraspPhase.CONFIRMING)
        s["reference_force"] = wrist_force
        s.clear("signature_since")

    def _confirming(self, s, t: float, wrist_force) -> None:
        """Settled: confirm on the wrist-force signature, or on vision alone after
        ``vision_only_after``."""
        p = self.parameters
        if wrist_force is not None:
            change = np.linalg.norm(wrist_force - s["reference_force"])
            if change >= p.force_threshold:
                s.set_once("signature_since", t)
                if t - s["signature_since"] >= p.force_confirm_time - TIME_SLACK:
                    s.set_once("t_signature", t)
                    self._confirm(s, t)
                    return
            else:
                s.clear("signature_since")
        if t - s["since"] >= p.vision_only_after - TIME_SLACK:
            self._confirm(s, t)

    def run(self, t, hand_pose, other_pose, tracking=None, wrist_force=None) -> np.ndarray:
        """Replay sampled inputs (arrays over time); returns the states ``(T, n)``."""
        x = self.initial_state()
        out = np.empty((len(t), len(x)))
        for i, ti in enumerate(t):
            x = self.step(
                x, float(ti), hand_pose[i], other_pose[i],
                1.0 if tracking is None else float(tracking[i]),
                None if wrist_force is None else wrist_force[i],
            )
            out[i] = x
        return out


class JointGraspDetection(LeafSystem):
    """The giver's joint-grasp cue: :class:`JointGraspDetector` (``parameters``, ``X_HR``,
    ``inertial_mass``, ``gravity``: see there) updated every ``time_step`` (s).

    Input ports:
        hand_pose (7): the giver's own hand pose X_WH (frame H, from its joints), world, m.
        other_hand_pose (7): the receiver's hand as perceived (e.g. ``HandPerception``),
            world, m.
        tracking (1, optional): the camera's tracking flag (unconnected: 1).
        wrist_wrench (6, optional): the giver's wrist wrench [torque; force], world, N·m
            and N (unconnected: no force signature; the vision cue alone confirms).

    Output ports:
        joint_grasp (1): 1 while the giver believes the receiver holds the object too.
        phase (1): 0 searching, 1 dwelling, 2 confirming, 3 joint grasp
            (:class:`JointGraspPhase`).
        region_distance (1): the perceived hand's distance from the region's centre, m.
        event_times (5): times in s of entered, settled, signature, joint_grasp, withdrawn
            (NaN until they happen).
        settled (1): 1 when the horizontal wrist force has been steady for ``settle_time``
            (see the module docstring), for the release logic.

    The discrete state is laid out as :data:`JOINT_GRASP_STATE`.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "tracking": "1: always tracking",
        "wrist_wrench": "no force signature: vision alone",
    }

    def __init__(self, time_step: float, parameters: JointGraspParameters, X_HR,
                 inertial_mass: float = 0.0, gravity=(0.0, 0.0, -9.81)):
        super().__init__()
        self.time_step = positive(_WHAT, "time_step", time_step, "s")
        self.detector = JointGraspDetector(parameters, X_HR, inertial_mass, gravity)
        self._hand = self.DeclareVectorInputPort("hand_pose", 7)
        self._other = self.DeclareVectorInputPort("other_hand_pose", 7)
        self._tracking = self.DeclareVectorInputPort("tracking", 1)
        self._wrench = self.DeclareVectorInputPort("wrist_wrench", 6)
        self.DeclareDiscreteState(BasicVector(self.detector.initial_state()))
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, 0.0, self._update)
        deps = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "joint_grasp", 1,
            lambda c, o: o.SetAtIndex(0, self.detector.joint_grasp_of(self._x(c))),
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            "phase", 1, lambda c, o: o.SetAtIndex(0, float(self.phase(c))),
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            "region_distance", 1,
            lambda c, o: o.SetAtIndex(0, self.detector.offsets(
                self._hand.Eval(c), self._other.Eval(c))[0]),
        )
        self.DeclareVectorOutputPort(
            "settled", 1,
            lambda c, o: o.SetAtIndex(0, self.detector.settled_of(self._x(c), c.get_time())),
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "event_times", len(JOINT_GRASP_EVENTS),
            lambda c, o: o.SetFromVector(
                np.array([self.events(c)[e] for e in JOINT_GRASP_EVENTS])),
            prerequisites_of_calc=deps,
        )

    @property
    def parameters(self) -> JointGraspParameters:
        return self.detector.parameters

    @staticmethod
    def _x(context):
        return context.get_discrete_state_vector().value()

    def events(self, context) -> dict[str, float]:
        return self.detector.events_of(self._x(context))

    def phase(self, context) -> JointGraspPhase:
        return self.detector.phase_of(self._x(context))

    def _update(self, context, discrete_state):
        tracking = self._tracking.Eval(context)[0] if self._tracking.HasValue(context) else 1.0
        force = self._wrench.Eval(context)[3:] if self._wrench.HasValue(context) else None
        x = self.detector.step(self._x(context), context.get_time(), self._hand.Eval(context),
                               self._other.Eval(context), float(tracking), force)
        discrete_state.get_mutable_vector().SetFromVector(x)


def AddJointGraspDetection(builder, time_step: float, parameters: JointGraspParameters, X_HR,
                           *, inertial_mass: float = 0.0, gravity=(0.0, 0.0, -9.81),
                           name: str = "giver_joint_grasp") -> JointGraspDetection:
    """Add a :class:`JointGraspDetection` (ports left to the caller) and return it."""
    return builder.AddNamedSystem(
        name, JointGraspDetection(time_step, parameters, X_HR, inertial_mass, gravity))


def latched_offset(X_WT, X_WH, X_TD) -> RigidTransform:
    """``X_L = X_WT⁻¹ X_WH X_TD⁻¹``: the offset that makes the DS target ``(X_WT X_L) X_TD``
    equal the hand's pose ``X_WH`` now (ξ = 0 at the latch)."""
    return RigidTransform(X_WT).inverse() @ RigidTransform(X_WH) @ RigidTransform(X_TD).inverse()


def blend_pose(X_a, X_b, alpha: float) -> RigidTransform:
    """The pose a fraction ``alpha`` of the way from ``X_a`` to ``X_b`` (position linear,
    orientation by slerp)."""
    qa = X_a.rotation().ToQuaternion()
    qb = X_b.rotation().ToQuaternion()
    if float(np.dot(qa.wxyz(), qb.wxyz())) < 0.0:
        qb = Quaternion(-qb.wxyz())
    q = qa.slerp(alpha, qb)
    p = (1.0 - alpha) * X_a.translation() + alpha * X_b.translation()
    return RigidTransform(Quaternion(q.wxyz() / np.linalg.norm(q.wxyz())), p)


class ExchangeTargetLatch(LeafSystem):
    """The giver's DS target during a joint grasp adapts to where the receiver holds.

    Both hands hold one rigid object during the transfer, so their relative pose is fixed
    by the grasp, not by the DS's nominal offset ``X_TD``. A DS still driving toward the
    nominal offset would chase the receiver's hand (and a compliant receiver with it) at
    a constant speed. So while the joint-grasp cue is on, the target is the perceived
    receiver hand ``X_WT`` composed with an offset ``X_L`` that moves from identity (the
    nominal target) toward :func:`latched_offset` of the hands' current relative pose
    with time constant ``adaptation_time``: the giver keeps following its DS, whose
    target settles on the grasp actually made, so its speed decays (Fig. 16) and a pull by
    the receiver is not followed. When the cue ends, ``X_L`` is reset to identity.

    Input ports:
        other_hand_pose (7): the perceived receiver hand X_WT, world.
        hand_pose (7): the giver's own hand X_WH, world.
        joint_grasp (1): the giver's joint-grasp cue.

    Output ports:
        target_pose (7): ``X_WT X_L``, for the giver's DS ``target_pose``.
    """

    def __init__(self, X_TD, time_step: float, adaptation_time: float = 0.1):
        super().__init__()
        self._X_TD = RigidTransform(X_TD)
        self._alpha = lag_coefficient(float(time_step), positive(
            "exchange target", "adaptation_time", adaptation_time, "s"))
        self._other = self.DeclareVectorInputPort("other_hand_pose", 7)
        self._hand = self.DeclareVectorInputPort("hand_pose", 7)
        self._jg = self.DeclareVectorInputPort("joint_grasp", 1)
        self.DeclareDiscreteState(BasicVector(np.r_[0.0, 0, 0, 1, 0, 0, 0]))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareVectorOutputPort("target_pose", 7, self._calc)

    def _update(self, context, discrete_state):
        if self._jg.Eval(context)[0] < 0.5:
            x = np.r_[0.0, 0, 0, 1, 0, 0, 0]
        else:
            goal = latched_offset(pose_from_vector(self._other.Eval(context)),
                                  pose_from_vector(self._hand.Eval(context)), self._X_TD)
            X_L = pose_from_vector(context.get_discrete_state_vector().value())
            x = pose_vector(blend_pose(X_L, goal, self._alpha))
        discrete_state.get_mutable_vector().SetFromVector(x)

    def _calc(self, context, output):
        X_L = pose_from_vector(context.get_discrete_state_vector().value())
        output.SetFromVector(pose_vector(pose_from_vector(self._other.Eval(context)) @ X_L))
