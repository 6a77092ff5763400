"""Where the receiver's hand goes: sources of its target pose.

Each source gives the receiver hand's goal (or, for a pose-driven floating hand, its pose)
as a 7-vector ``[x, y, z, qw, qx, qy, qz]`` in the world frame, and its rate:

* :class:`FixedSiteTarget` — an exchange site fixed in advance (Table 2, cases 2-3);
* :class:`ReplayedHandTarget` — a recorded human hand trajectory, optionally time
  scaled (section 7's experiments);
* :class:`ScriptedTarget` — a hand that changes its pose at given times (figure 18;
  :func:`figure18_pose_changes` makes the paper's script).

The sources are functions of time alone (no state); what the receiver does at its target
is :mod:`handover_drake.systems.receiver_grasp`.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem
from pydrake.trajectories import PiecewisePose

from handover_drake.data.loaders import read_hand_poses
from handover_drake.errors import DataError, HandoverError
from handover_drake.geometry import as_pose_sequence, make_sign_continuous, moving_average
from handover_drake.systems.conversions import spatial_velocity_to_twist
from handover_drake.systems.poses import pose_from_vector, pose_vector


class HandTargetSource(LeafSystem):
    """Base of the target sources: a pose as a function of time (:meth:`pose_at`,
    :meth:`twist_at`), plus an optional displacement.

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
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "displacement": "0: the target pose itself",
    }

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


class FixedSiteTarget(HandTargetSource):
    """A fixed exchange site X_WS (cases 2 and 3 of Table 2).

    Input ports:
        displacement (3, optional): added to the position, world frame, m.

    Output ports:
        pose (7): X_WS plus the displacement, world frame, m.
        twist (6): 0.
    """

    def __init__(self, X_WS):
        super().__init__()
        self._pose = pose_vector(RigidTransform(X_WS))

    def pose_at(self, t: float) -> np.ndarray:
        return self._pose


class ReplayedHandTarget(HandTargetSource):
    """A recorded hand trajectory played back in the world frame.

    The recorded poses ``(p, Q)`` at times ``t`` (recording frame R, scalar-first
    quaternions) are placed in the world by ``X_WR`` and interpolated linearly in
    position and by slerp in orientation (``PiecewisePose.MakeLinear``). At
    simulation time ``s`` the recording is at ``t[0] + time_scale · (s - start_time)``,
    held at its first pose before and at its last pose after. An optional
    centred moving average of ``smoothing_window`` samples removes tracking noise
    first (section 4.1).

    Input ports:
        displacement (3, optional): added to the position, world frame, m.

    Output ports:
        pose (7): the replayed hand pose plus the displacement, world frame, m.
        twist (6): its rate [v; ω] (``time_scale`` times the recorded rate), world frame,
            m/s and rad/s.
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


class ScriptedTarget(HandTargetSource):
    """A hand that changes its pose at given times (figure 18: three changes mid-approach).

    ``changes`` is a list of ``(time_s, X_W)`` in increasing time; the first pose
    holds until the second change begins. Each change moves from the previous
    pose to the new one over ``transition_time`` seconds (linear position,
    slerp orientation; ``0`` gives a step).

    Input ports:
        displacement (3, optional): added to the position, world frame, m.

    Output ports:
        pose (7): the scripted pose plus the displacement, world frame, m.
        twist (6): its rate [v; ω] during a change (else 0), world frame, m/s and rad/s.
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


def AddHandTarget(builder, source, name: str) -> HandTargetSource:
    """Add a target source (fixed, replayed or scripted) and return it."""
    system = builder.AddNamedSystem(name, source)
    return system
