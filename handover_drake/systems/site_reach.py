"""A receiver that reaches a predetermined site as its demonstrations do (Table 2, cases 2-3).

The paper simulates the receiver with the learned DS on the assumption that the DS
replicates the human demonstrations "with sufficient accuracy" (section 6).
:class:`MinimumJerkSiteReach` drives the receiver's hand along the demonstration itself:
a minimum-jerk reach from the hand's pose at t = 0 to the site, straight in position and
about one fixed axis in orientation, lasting

    T = a + b · d   (s, s/m; d the distance from the start to the site, m),

by default the speed law of the default model's demonstrations
(:data:`handover_drake.data.synthetic.KTH_MOVING_DURATION_LAW`, fitted to the real STL KTH
reaches), irrespective of the giver's motion (the paper's case 2 assumption).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from handover_drake import geometry as geo
from handover_drake.data.synthetic import KTH_MOVING_DURATION_LAW
from handover_drake.errors import HandoverError
from handover_drake.systems.poses import checked_pose_vector

#: Feedback gains of the reference tracking, 1/s (linear, angular).
TRACKING_GAINS = (5.0, 5.0)


def reach_duration(distance: float, law=KTH_MOVING_DURATION_LAW) -> float:
    """T = a + b · d (s) of a reach over ``distance`` (m) with ``law`` = (a, b)."""
    a, b = law
    return float(a + b * distance)


class MinimumJerkSiteReach(LeafSystem):
    """Desired twist of a hand reaching the fixed pose ``X_WD`` on a minimum-jerk profile.

    At initialisation the hand's pose (``hand_pose``) is latched as the start X_W0; the
    duration is ``duration`` (s) if given, else :func:`reach_duration` of the start-site
    distance. The reach's clock advances every ``period`` s by ``period · speed_scale``
    (so a scale of 0.5 takes twice as long and a scale of 0 holds the reference). The
    twist is the reference's rate plus a proportional pull toward the reference pose:

        v = ṡ Δp + k_v (p_ref − p),   ω = ṡ R_0 r + k_ω log(R_ref R⁻¹)

    with Δp = p_D − p_0, r = log(R_0ᵀ R_D) (the rotation vector from the start to the
    site, start frame) and s(t / T) the minimum-jerk phase
    (:func:`handover_drake.geometry.minimum_jerk`).

    Input ports:
        hand_pose (7): X_WH of the driven hand, world frame, ``[x, y, z, qw, qx, qy, qz]``, m.
        speed_scale (1, optional): rate of the reach's clock (unconnected: 1), e.g. a
            start-delay fault's 0 then 1.

    Output ports:
        twist (6): desired V = [v; ω] of the hand, world frame, m/s and rad/s.
        reference (7): the reference pose X_W,ref now, world frame.
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {"speed_scale": "1: the reach's own clock"}

    def __init__(self, X_WD, period: float, duration: float | None = None,
                 speed_scale: float = 1.0, law=KTH_MOVING_DURATION_LAW,
                 gains=TRACKING_GAINS):
        super().__init__()
        self._site = checked_pose_vector(X_WD)
        if not (math.isfinite(period) and period > 0):
            raise HandoverError(f"period must be a positive number of seconds; got {period}")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise HandoverError(f"duration must be a positive number of seconds; got {duration}")
        if not (math.isfinite(speed_scale) and speed_scale > 0):
            raise HandoverError(f"speed_scale must be a positive number; got {speed_scale}")
        self._period = float(period)
        self._duration = duration
        self._scale = float(speed_scale)
        self._law = tuple(float(x) for x in law)
        self._gains = tuple(float(k) for k in gains)
        self._hand_pose = self.DeclareVectorInputPort("hand_pose", 7)
        self._speed_scale = self.DeclareVectorInputPort("speed_scale", 1)
        # state: start pose (7), elapsed reach time (1), duration T (1)
        self._state = self.DeclareDiscreteState(BasicVector(np.r_[self._site, 0.0, 1.0]))
        self.DeclareInitializationDiscreteUpdateEvent(self._latch_start)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._advance)
        self.DeclareVectorOutputPort("twist", 6, self._calc_twist)
        self.DeclareVectorOutputPort("reference", 7, self._calc_reference)

    def _latch_start(self, context, discrete_state):
        x0 = checked_pose_vector(self._hand_pose.Eval(context))
        d = float(np.linalg.norm(self._site[:3] - x0[:3]))
        T = self._duration if self._duration is not None else reach_duration(d, self._law)
        discrete_state.get_mutable_vector().SetFromVector(np.r_[x0, 0.0, T / self._scale])
        return EventStatus.Succeeded()

    def _clock_rate(self, context) -> float:
        """The reach clock's rate: the ``speed_scale`` input, ≥ 0 (unconnected: 1)."""
        if self._speed_scale.HasValue(context):
            return max(0.0, float(self._speed_scale.Eval(context)[0]))
        return 1.0

    def _advance(self, context, discrete_state):
        x = context.get_discrete_state_vector().CopyToVector()
        x[7] = min(x[7] + self._clock_rate(context) * self._period, x[8])
        discrete_state.get_mutable_vector().SetFromVector(x)
        return EventStatus.Succeeded()

    def duration(self, context) -> float:
        """The reach's duration T (s), set at initialisation."""
        return float(context.get_discrete_state_vector().GetAtIndex(8))

    def _reference(self, context):
        x = context.get_discrete_state_vector().CopyToVector()
        p0, Q0, elapsed, T = x[:3], x[3:7], x[7], x[8]
        s, ds = geo.minimum_jerk(elapsed / T), geo.minimum_jerk_rate(elapsed / T)
        r = geo.quaternion_to_axis_angle(
            geo.quaternion_product(geo.quaternion_inverse(Q0), self._site[3:]))
        p_ref = p0 + s * (self._site[:3] - p0)
        Q_ref = geo.quaternion_product(Q0, geo.axis_angle_to_quaternion(s * r))
        s_dot = self._clock_rate(context) * float(ds) / T if elapsed < T else 0.0
        v_ref = s_dot * (self._site[:3] - p0)
        w_ref = s_dot * (geo.quaternion_to_rotation_matrix(Q0) @ r)
        return p_ref, Q_ref, v_ref, w_ref

    def _calc_reference(self, context, output):
        p_ref, Q_ref, _, _ = self._reference(context)
        output.SetFromVector(np.r_[p_ref, Q_ref])

    def _calc_twist(self, context, output):
        hand = checked_pose_vector(self._hand_pose.Eval(context))
        p_ref, Q_ref, v_ref, w_ref = self._reference(context)
        kv, kw = self._gains
        v = v_ref + kv * (p_ref - hand[:3])
        e = geo.quaternion_to_axis_angle(
            geo.quaternion_product(Q_ref, geo.quaternion_inverse(hand[3:])))
        output.SetFromVector(np.r_[v, w_ref + kw * e])


def AddMinimumJerkSiteReach(builder, X_WD, period: float, name: str = "site_reach",
                            **kwargs) -> MinimumJerkSiteReach:
    """Add a :class:`MinimumJerkSiteReach` toward ``X_WD`` and return it."""
    system = builder.AddNamedSystem(name, MinimumJerkSiteReach(X_WD, period, **kwargs))
    return system
