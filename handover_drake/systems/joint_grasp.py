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
from enum import IntEnum
from typing import ClassVar

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import HandoverError
from handover_drake.geometry import rotation_angle
from handover_drake.systems.poses import (
    checked_pose_vector,
    compose_pose,
    pose_from_vector,
    pose_vector,
)
from handover_drake.systems.velocity_filter import lag_coefficient

#: Time constant (s) of the low-pass on the horizontal wrist force that ``settled`` watches:
#: a finger's push (a step of several N lasting tens of ms) passes, the hand's own jitter
#: (a noisy perceived target makes the giver's command jitter) does not.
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

_FIELDS = ("phase", "since", "out_since", "sig_since", "ref_x", "ref_y", "ref_z",
           *(f"t_{e}" for e in JOINT_GRASP_EVENTS),
           # the last two samples of the hand position and the last wrist force, for the
           # inertia-compensated force: p1 (newest), p2, their times, f1
           "p1_x", "p1_y", "p1_z", "p2_x", "p2_y", "p2_z", "t1", "t2", "f1_x", "f1_y", "f1_z",
           # the horizontal force at its last change of ``force_threshold`` and that time
           "set_x", "set_y", "set_z", "t_set",
           # that force low-passed (the hand's own jitter filtered out) and its last time
           "lp_x", "lp_y", "lp_z", "t_lp")
_I = {name: i for i, name in enumerate(_FIELDS)}


def _positive(name, value, allow_zero=True):
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (not allow_zero and value == 0.0):
        kind = "non-negative" if allow_zero else "positive"
        raise HandoverError(f"joint-grasp {name} must be a finite {kind} number; got {value}")
    return value


class JointGraspDetector:
    """Pure state machine of the giver's joint-grasp cue (see the module docstring).

    Parameters (m, rad, s, N):
        X_HR: the expected receiver hand pose in the giver's hand frame (a RigidTransform).
        region_radius, orientation_tolerance: the grasp region.
        exit_radius, exit_time: how far and how long the hand must be away to withdraw
            a joint grasp (``exit_radius`` ≥ ``region_radius``).
        dwell_time: time inside the region before the hand counts as settled.
        force_signature: require the wrist-force signature of the fingers closing.
        force_threshold, force_confirm_time: its size and duration.
        vision_only_after: after this long settled without a signature, confirm anyway;
            ``inf`` never.
        inertial_mass: the mass the wrist accelerates (gripper and held object), kg; its
            inertial force is removed from the wrist force (0: no compensation).
        gravity: the gravity vector (world), to take the horizontal force.
        settle_time: the horizontal force must not have changed by ``force_threshold`` for
            this long for ``settled`` (0: always settled).
    """

    def __init__(
        self,
        X_HR,
        region_radius: float,
        orientation_tolerance: float,
        dwell_time: float,
        exit_radius: float,
        exit_time: float,
        force_signature: bool,
        force_threshold: float,
        force_confirm_time: float,
        vision_only_after: float,
        inertial_mass: float = 0.0,
        gravity=(0.0, 0.0, -9.81),
        settle_time: float = 0.0,
    ):
        self.X_HR = RigidTransform(X_HR)
        offset = pose_vector(self.X_HR)
        self._p_HR, self._q_HR = offset[:3].tolist(), offset[3:].tolist()
        self.region_radius = _positive("region_radius", region_radius, allow_zero=False)
        self.orientation_tolerance = _positive("orientation_tolerance", orientation_tolerance,
                                               allow_zero=False)
        self.dwell_time = _positive("dwell_time", dwell_time)
        self.exit_radius = _positive("exit_radius", exit_radius, allow_zero=False)
        if self.exit_radius < self.region_radius:
            raise HandoverError(
                f"joint-grasp exit_radius {exit_radius} m must be at least region_radius "
                f"{region_radius} m"
            )
        self.exit_time = _positive("exit_time", exit_time)
        self.force_signature = bool(force_signature)
        self.force_threshold = _positive("force_threshold", force_threshold, allow_zero=False)
        self.force_confirm_time = _positive("force_confirm_time", force_confirm_time)
        v = float(vision_only_after)
        if math.isnan(v) or v < 0.0:
            raise HandoverError(f"joint-grasp vision_only_after must be ≥ 0 s; got {v}")
        self.vision_only_after = v
        self.inertial_mass = _positive("inertial_mass", inertial_mass)
        self.settle_time = _positive("settle_time", settle_time)
        g = np.asarray(gravity, float)
        if g.shape != (3,) or not np.linalg.norm(g) > 0.0:
            raise HandoverError("joint-grasp gravity must be a non-zero 3-vector")
        self._up = -g / np.linalg.norm(g)

    # -- state ----------------------------------------------------------------------

    def initial_state(self) -> np.ndarray:
        x = np.full(len(_FIELDS), np.nan)
        x[_I["phase"]] = float(JointGraspPhase.SEARCHING)
        return x

    @staticmethod
    def phase_of(x) -> JointGraspPhase:
        return JointGraspPhase(int(x[_I["phase"]]))

    @staticmethod
    def events_of(x) -> dict[str, float]:
        return {e: float(x[_I[f"t_{e}"]]) for e in JOINT_GRASP_EVENTS}

    def settled_of(self, x, t: float) -> float:
        """1 when the horizontal wrist force has not changed by ``force_threshold`` for
        ``settle_time`` before ``t`` (or no force is known), else 0."""
        t_set = x[_I["t_set"]]
        if self.settle_time == 0.0 or math.isnan(t_set):
            return 1.0
        return 1.0 if t - t_set >= self.settle_time - 1e-9 else 0.0

    @staticmethod
    def joint_grasp_of(x) -> float:
        return 1.0 if int(x[_I["phase"]]) == JointGraspPhase.JOINT_GRASP else 0.0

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

    def _contact_force(self, x, t, hand_pose, wrist_force):
        """The horizontal wrist force without the carried mass's inertia, at the previous
        sample (the acceleration is a central difference there); None until three hand
        positions are known. Updates the position and force history in ``x``."""
        p0 = np.asarray(hand_pose[:3], float)
        p1, p2 = x[_I["p1_x"]:_I["p1_z"] + 1].copy(), x[_I["p2_x"]:_I["p2_z"] + 1].copy()
        t1, t2 = x[_I["t1"]], x[_I["t2"]]
        f1 = x[_I["f1_x"]:_I["f1_z"] + 1].copy()
        x[_I["p2_x"]:_I["p2_z"] + 1], x[_I["t2"]] = p1, t1
        x[_I["p1_x"]:_I["p1_z"] + 1], x[_I["t1"]] = p0, t
        x[_I["f1_x"]:_I["f1_z"] + 1] = wrist_force
        if self.inertial_mass == 0.0:
            return self.horizontal(wrist_force)
        if not (math.isfinite(t1) and math.isfinite(t2)) or t - t1 <= 0 or t1 - t2 <= 0:
            return None
        a = ((p0 - p1) / (t - t1) - (p1 - p2) / (t1 - t2)) / (0.5 * (t - t2))
        return self.horizontal(f1 - self.inertial_mass * a)

    # -- dynamics -------------------------------------------------------------------

    def step(self, x, t: float, hand_pose, other_pose, tracking: float = 1.0,
             wrist_force=None) -> np.ndarray:
        """The state after the sample at ``t`` (s): the giver's hand pose (7), the perceived
        receiver hand (7), the camera's tracking flag, the wrist force (3, world, N, or None
        when no wrist sensor is connected)."""
        x = np.array(x, float)
        if tracking < 0.5:
            return x
        eps = 1e-9
        sensed = wrist_force is not None
        if sensed:
            wrist_force = self._contact_force(x, t, hand_pose, np.asarray(wrist_force, float))
            if wrist_force is not None:
                lp = x[_I["lp_x"]:_I["lp_z"] + 1]
                if np.isnan(lp).any():
                    lp = np.array(wrist_force, float)
                else:
                    a = 1.0 - math.exp(-max(t - x[_I["t_lp"]], 0.0) / SETTLE_FILTER_TIME)
                    lp = lp + a * (wrist_force - lp)
                x[_I["lp_x"]:_I["lp_z"] + 1], x[_I["t_lp"]] = lp, t
                ref = x[_I["set_x"]:_I["set_z"] + 1]
                first = bool(np.isnan(ref).any())
                if first or np.linalg.norm(lp - ref) >= self.force_threshold:
                    x[_I["set_x"]:_I["set_z"] + 1] = lp
                    if not first:  # a change of the horizontal force
                        x[_I["t_set"]] = t
        phase = self.phase_of(x)
        dist, angle = self.offsets(hand_pose, other_pose)
        inside = dist <= self.region_radius and angle <= self.orientation_tolerance

        def event(name):
            if math.isnan(x[_I[f"t_{name}"]]):
                x[_I[f"t_{name}"]] = t

        def go(p, since=True):
            x[_I["phase"]] = float(p)
            if since:
                x[_I["since"]] = t

        if phase == JointGraspPhase.JOINT_GRASP:
            if dist > self.exit_radius:
                if math.isnan(x[_I["out_since"]]):
                    x[_I["out_since"]] = t
                if t - x[_I["out_since"]] >= self.exit_time - eps:
                    go(JointGraspPhase.SEARCHING)
                    event("withdrawn")
            else:
                x[_I["out_since"]] = np.nan
            return x
        if not inside:
            go(JointGraspPhase.SEARCHING)
            return x
        if phase == JointGraspPhase.SEARCHING:
            go(JointGraspPhase.DWELLING)
            event("entered")
            phase = JointGraspPhase.DWELLING
        if phase == JointGraspPhase.DWELLING:
            if t - x[_I["since"]] < self.dwell_time - eps:
                return x
            event("settled")
            use_force = self.force_signature and sensed
            if use_force and wrist_force is None:
                return x  # the first samples: no acceleration yet
            if not use_force:
                go(JointGraspPhase.JOINT_GRASP)
                x[_I["out_since"]] = np.nan
                event("joint_grasp")
                return x
            go(JointGraspPhase.CONFIRMING)
            x[_I["ref_x"] : _I["ref_z"] + 1] = wrist_force
            x[_I["sig_since"]] = np.nan
            return x
        # CONFIRMING
        if wrist_force is not None:
            change = np.linalg.norm(wrist_force - x[_I["ref_x"] : _I["ref_z"] + 1])
            if change >= self.force_threshold:
                if math.isnan(x[_I["sig_since"]]):
                    x[_I["sig_since"]] = t
                if t - x[_I["sig_since"]] >= self.force_confirm_time - eps:
                    event("signature")
                    go(JointGraspPhase.JOINT_GRASP)
                    x[_I["out_since"]] = np.nan
                    event("joint_grasp")
                    return x
            else:
                x[_I["sig_since"]] = np.nan
        if t - x[_I["since"]] >= self.vision_only_after - eps:
            go(JointGraspPhase.JOINT_GRASP)
            x[_I["out_since"]] = np.nan
            event("joint_grasp")
        return x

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
    """The giver's joint-grasp cue: :class:`JointGraspDetector` updated every ``time_step``.

    Input ports:
        hand_pose (7): the giver's own hand pose X_WH (frame H, from its joints), world, m.
        other_hand_pose (7): the receiver's hand as perceived (e.g. ``HandPerception``).
        tracking (1, optional): the camera's tracking flag (unconnected: 1).
        wrist_wrench (6, optional): the giver's wrist wrench [torque; force], world, N·m
            and N (unconnected: no force signature; the vision cue alone confirms).

    Output ports:
        joint_grasp (1): 1 while the giver believes the receiver holds the object too.
        phase (1): 0 searching, 1 dwelling, 2 confirming, 3 joint grasp.
        region_distance (1): the perceived hand's distance from the region's centre, m.
        event_times (5): times in s of entered, settled, signature, joint_grasp, withdrawn.
        settled (1): 1 when the horizontal wrist force has been steady for ``settle_time``
            (see the module docstring), for the release logic.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "tracking": "1: always tracking",
        "wrist_wrench": "no force signature: vision alone",
    }

    def __init__(self, time_step: float, **parameters):
        super().__init__()
        self.time_step = _positive("time_step", time_step, allow_zero=False)
        self.detector = JointGraspDetector(**parameters)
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
            "phase", 1, lambda c, o: o.SetAtIndex(0, float(self._x(c)[_I["phase"]])),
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
                np.array(list(self.detector.events_of(self._x(c)).values()))),
            prerequisites_of_calc=deps,
        )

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


def AddJointGraspDetection(builder, time_step: float, name: str = "giver_joint_grasp",
                           **parameters) -> JointGraspDetection:
    """Add a :class:`JointGraspDetection` (ports left to the caller) and return it."""
    return builder.AddNamedSystem(name, JointGraspDetection(time_step, **parameters))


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
        self._alpha = lag_coefficient(float(time_step), _positive(
            "adaptation_time", adaptation_time, allow_zero=False))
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
