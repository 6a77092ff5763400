"""``min_jerk_predicted``: a minimum-jerk reach to an exchange site predicted from the
receiver's hand motion, re-planned when the prediction moves (Flash and Hogan 1985;
prediction as in Widmann 2016, Prada and Remazeilles 2012).

- **Prediction.** The perceived DS target (the receiver's hand composed with the target
  offset) is differentiated every control step, clipped to a human hand's top speed and
  low-pass filtered (:class:`MinimumJerkParameters`): the receiver's velocity ``u`` as
  the giver sees it, from the perceived poses alone. The site is the target's
  constant-velocity extrapolation to the reach's time of arrival, ``p_T + u h``, with
  the horizon ``h`` (at most :attr:`~MinimumJerkParameters.max_horizon`) and the arrival
  solved together by fixed-point iteration; the site's orientation is the target's now.
- **Time of arrival.** A reach from ``p₀`` arrives ``T(|site − p₀|) / speed_scale``
  after it starts, ``T`` the demonstrations' speed law
  (:mod:`handover_drake.policies.speed_law`); a re-plan keeps the reach's start and
  recomputes its arrival for the new site (never sooner than
  :attr:`~MinimumJerkParameters.min_remaining` from now).
- **Plan.** Position: the quintic from the reference's current position, velocity and
  acceleration to the site at rest (zero velocity and acceleration): the minimum-jerk
  trajectory with those boundary values. Orientation: the same quintic on the rotation
  vector ``r`` of ``Q = Q₀ ⊗ exp(r)`` (``Q₀`` the reach's start orientation), so a
  re-plan continues ``r``, ``ṙ`` and ``r̈``; the angular velocity is ``R(Q) J_r(r) ṙ``
  with ``J_r`` the right Jacobian of SO(3).
- **Re-plan** when the predicted site moves more than ``replan_distance`` or turns more
  than ``replan_angle`` from the planned one. A plan that has arrived and is re-planned
  starts a new reach from where it is.
- **Output.** The twist is the reference's velocity plus a pull toward it
  (:data:`TRACKING_GAINS`), times the ``speed_scale`` input, which also sets the plan
  clock's rate (0 holds).

The state is a flat vector (:attr:`MinimumJerkPolicy.state_size`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handover_drake import geometry as geo
from handover_drake.errors import HandoverError
from handover_drake.policies.poses import rotation_error, scaled_tracking_twist
from handover_drake.policies.speed_law import SpeedLaw, fit_speed_law

#: Pull toward the plan's reference, 1/s (linear, angular): those of the minimum-jerk site
#: reach of cases 2-3.
TRACKING_GAINS = (5.0, 5.0)


@dataclass(frozen=True)
class MinimumJerkParameters:
    """How the exchange site is predicted and the reach re-planned."""

    #: Time constant of the low-pass on the perceived target's finite-difference velocity, s.
    velocity_time_constant: float = 0.1
    #: The finite differences are clipped to this speed before the low-pass, m/s: the top
    #: of real human reach speeds (the 95th percentile of the STL KTH reaches, as the
    #: station's hand speed limit), so a perceived pose that jumps (a camera regaining the
    #: hand) is not extrapolated as a hand flying away.
    max_target_speed: float = 1.0
    #: Longest extrapolation of the receiver's motion, s.
    max_horizon: float = 1.5
    #: Re-plan when the predicted site moves farther than this (m) or turns more (rad).
    replan_distance: float = 0.005
    replan_angle: float = math.radians(2.0)
    #: A re-plan arrives no sooner than this after it is made, s.
    min_remaining: float = 0.2
    #: Fixed-point iterations between the horizon and the arrival time.
    prediction_iterations: int = 3
    tracking_gains: tuple[float, float] = TRACKING_GAINS

    def __post_init__(self):
        for name in ("velocity_time_constant", "max_target_speed", "max_horizon",
                     "replan_distance",
                     "replan_angle", "min_remaining"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise HandoverError(f"min_jerk_predicted {name} must be a positive number; "
                                    f"got {value}")
        if int(self.prediction_iterations) != self.prediction_iterations or \
                self.prediction_iterations < 1:
            raise HandoverError("min_jerk_predicted prediction_iterations must be a positive "
                                f"integer; got {self.prediction_iterations}")


# -- the quintic --------------------------------------------------------------------------


def quintic_coefficients(x0, v0, a0, xf, duration: float) -> np.ndarray:
    """Coefficients ``c (6, n)`` of ``x(s) = Σ c_k s^k`` on ``s ∈ [0, D]`` from ``(x0, v0,
    a0)`` to ``xf`` at rest: the minimum-jerk trajectory with these boundary values (from
    rest, ``x0 + (xf − x0)(10τ³ − 15τ⁴ + 6τ⁵)``, τ = s/D)."""
    x0, v0, a0, xf = (np.asarray(v, float) for v in (x0, v0, a0, xf))
    D = float(duration)
    if not (math.isfinite(D) and D > 0.0):
        raise HandoverError(f"a quintic needs a positive duration; got {duration}")
    dx = xf - x0
    c3 = (20.0 * dx - 12.0 * v0 * D - 3.0 * a0 * D**2) / (2.0 * D**3)
    c4 = (-30.0 * dx + 16.0 * v0 * D + 3.0 * a0 * D**2) / (2.0 * D**4)
    c5 = (12.0 * dx - 6.0 * v0 * D - a0 * D**2) / (2.0 * D**5)
    return np.stack([x0, v0, 0.5 * a0, c3, c4, c5])


def quintic_values(c, s: float, duration: float):
    """``(x, ẋ, ẍ)`` of the quintic ``c`` at ``s``, held at its end value after ``duration``
    (and at its start before 0)."""
    c = np.asarray(c, float)
    s = min(max(float(s), 0.0), float(duration))
    powers = s ** np.arange(6)
    x = powers @ c
    v = (np.arange(1, 6) * powers[:5]) @ c[1:]
    a = (np.array([2.0, 6.0, 12.0, 20.0]) * powers[:4]) @ c[2:]
    if s >= duration:
        v, a = np.zeros_like(v), np.zeros_like(a)
    return x, v, a


def right_jacobian(r) -> np.ndarray:
    """The right Jacobian of SO(3) at the rotation vector ``r``: ``ω_body = J_r(r) ṙ`` for
    ``R(t) = R₀ exp([r(t)]×)``."""
    r = np.asarray(r, float)
    theta = float(np.linalg.norm(r))
    K = geo.skew(r)
    if theta < 1e-6:  # the series' first terms
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    return (np.eye(3) - (1.0 - math.cos(theta)) / theta**2 * K
            + (theta - math.sin(theta)) / theta**3 * K @ K)


# -- the prediction -----------------------------------------------------------------------


def predicted_site(target_position, velocity, arrival, now: float, max_horizon: float,
                   iterations: int):
    """``(site position, arrival time)``: the target extrapolated at constant velocity to
    the time of arrival, ``arrival(site) → t_arrival``, solved by fixed-point iteration
    from the horizon 0 (the site's first guess is the target now)."""
    p, u = np.asarray(target_position, float), np.asarray(velocity, float)
    site = p.copy()
    t_arrival = arrival(site)
    for _ in range(int(iterations)):
        horizon = min(max(t_arrival - now, 0.0), max_horizon)
        site = p + horizon * u
        t_arrival = arrival(site)
    return site, t_arrival


# State layout: clock (1) | reach start time (1) | plan start time (1) | arrival (1) |
# reach start position (3) | reach start orientation Q₀ (4) | position quintic (18) |
# rotation-vector quintic (18) | planned site pose (7) | last perceived target position (3)
# | its filtered velocity (3). Times are on the plan's clock, s.
_CLOCK, _REACH_TIME, _PLAN_TIME, _ARRIVAL = 0, 1, 2, 3
_START_P, _START_Q = slice(4, 7), slice(7, 11)
_P_COEFF, _R_COEFF = slice(11, 29), slice(29, 47)
_SITE, _LAST_TARGET, _VELOCITY = slice(47, 54), slice(54, 57), slice(57, 60)


class MinimumJerkPolicy:
    """A minimum-jerk reach to a predicted exchange site (module docstring).

    The pure model of :class:`~handover_drake.systems.giver_policies.PolicyVelocitySource`:
    :meth:`initial_state`, :meth:`updated`, :meth:`reference` and :meth:`twist` on a flat
    state vector; poses are world 7-vectors ``[x, y, z, qw, qx, qy, qz]``.
    """

    state_size = 60

    def __init__(self, law: SpeedLaw, parameters: MinimumJerkParameters | None = None,
                 speed_scale: float = 1.0):
        self.parameters = MinimumJerkParameters() if parameters is None else parameters
        if not (np.isfinite(speed_scale) and speed_scale > 0.0):
            raise HandoverError(f"speed_scale must be a positive number; got {speed_scale}")
        self.speed_scale = float(speed_scale)
        self.law = law

    def reach_duration(self, distance: float) -> float:
        """How long a reach over ``distance`` (m) lasts at this policy's speed scale, s."""
        return self.law.duration(distance) / self.speed_scale

    def initial_state(self, hand, target) -> np.ndarray:
        """The first plan: from ``hand`` at rest to ``target`` (the receiver not yet seen to
        move), arriving as the speed law says."""
        hand, target = np.asarray(hand, float), np.asarray(target, float)
        state = np.zeros(self.state_size)
        state[_START_P], state[_START_Q] = hand[:3], hand[3:]
        state[_LAST_TARGET] = target[:3]
        zero = np.zeros(3)
        return self._planned(state, 0.0, hand[:3], zero, zero, zero, zero, zero, target,
                             self.reach_duration(float(np.linalg.norm(target[:3] - hand[:3]))))

    def _planned(self, state, now, p, v, a, r, r_dot, r_ddot, site, arrival):
        """``state`` with a plan from ``now`` (position ``p, v, a``; rotation vector about
        the reach's start ``r, ṙ, r̈``) to ``site`` (7) arriving at ``arrival``."""
        out = np.array(state, float)
        duration = max(arrival - now, self.parameters.min_remaining)
        q0 = out[_START_Q]
        r_f = geo.quaternion_to_axis_angle(geo.quaternion_product(geo.quaternion_inverse(q0),
                                                                  site[3:]))
        out[_PLAN_TIME], out[_ARRIVAL] = now, now + duration
        out[_P_COEFF] = quintic_coefficients(p, v, a, site[:3], duration).ravel()
        out[_R_COEFF] = quintic_coefficients(r, r_dot, r_ddot, r_f, duration).ravel()
        out[_SITE] = site
        return out

    def _plan_values(self, state):
        """``(p, v, a, r, ṙ, r̈)`` of the plan at the state's clock."""
        s = state[_CLOCK] - state[_PLAN_TIME]
        D = state[_ARRIVAL] - state[_PLAN_TIME]
        p = quintic_values(state[_P_COEFF].reshape(6, 3), s, D)
        r = quintic_values(state[_R_COEFF].reshape(6, 3), s, D)
        return (*p, *r)

    def updated(self, state, hand, target, scale: float, dt: float) -> np.ndarray:
        """The state ``dt`` s later: the target's velocity estimate, the clock advanced by
        ``scale · dt``, and a re-plan if the predicted site moved. ``hand`` is not read:
        the plan continues from its own reference."""
        del hand
        prm = self.parameters
        out = np.array(state, float)
        target = np.asarray(target, float)
        # the perceived target's velocity: finite difference, first-order low-pass
        alpha = 1.0 - math.exp(-float(dt) / prm.velocity_time_constant)
        raw = (target[:3] - out[_LAST_TARGET]) / float(dt)
        speed = float(np.linalg.norm(raw))
        if speed > prm.max_target_speed:
            raw *= prm.max_target_speed / speed
        out[_VELOCITY] += alpha * (raw - out[_VELOCITY])
        out[_LAST_TARGET] = target[:3]
        scale = max(float(scale), 0.0)
        if scale == 0.0:
            return out
        out[_CLOCK] += scale * float(dt)
        now = float(out[_CLOCK])
        arrived = now >= out[_ARRIVAL]
        start = now if arrived else out[_REACH_TIME]
        start_p = self._plan_values(out)[0] if arrived else out[_START_P]

        def arrival(site_p):
            return start + self.reach_duration(float(np.linalg.norm(site_p - start_p)))

        site_p, t_arrival = predicted_site(target[:3], out[_VELOCITY], arrival, now,
                                           prm.max_horizon, prm.prediction_iterations)
        site = np.r_[site_p, target[3:]]
        moved = float(np.linalg.norm(site_p - out[_SITE][:3]))
        turned = float(np.linalg.norm(rotation_error(site[3:], out[_SITE][3:])))
        if moved <= prm.replan_distance and turned <= prm.replan_angle:
            return out
        p, v, a, r, r_dot, r_ddot = self._plan_values(out)
        if arrived:  # a new reach from where the plan is, at rest
            x_ref = self._reference_pose(out, p, r)
            out[_REACH_TIME], out[_START_P], out[_START_Q] = now, x_ref[:3], x_ref[3:]
            r = r_dot = r_ddot = np.zeros(3)
        return self._planned(out, now, p, v, a, r, r_dot, r_ddot, site, t_arrival)

    def _reference_pose(self, state, p, r):
        q = geo.quaternion_product(state[_START_Q], geo.axis_angle_to_quaternion(r))
        return np.r_[p, -q if q[0] < 0.0 else q]

    def reference(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The plan's pose now (world 7-vector) and its twist at the nominal clock rate."""
        state = np.asarray(state, float)
        p, v, _, r, r_dot, _ = self._plan_values(state)
        x_ref = self._reference_pose(state, p, r)
        R = geo.quaternion_to_rotation_matrix(x_ref[3:])
        return x_ref, np.r_[v, R @ (right_jacobian(r) @ r_dot)]

    def twist(self, state, hand, scale: float) -> np.ndarray:
        """The desired world twist (:func:`~handover_drake.policies.poses
        .scaled_tracking_twist`)."""
        return scaled_tracking_twist(self, state, hand, scale)

    def site(self, state) -> np.ndarray:
        """The planned (predicted) exchange site, world 7-vector."""
        return np.asarray(state, float)[_SITE].copy()

    def arrival(self, state) -> float:
        """The plan's time of arrival on its clock, s."""
        return float(np.asarray(state, float)[_ARRIVAL])


def fit_minimum_jerk_policy(demos, parameters: MinimumJerkParameters | None = None,
                            speed_scale: float = 1.0) -> MinimumJerkPolicy:
    """The minimum-jerk policy of the training demonstrations: their speed law."""
    return MinimumJerkPolicy(fit_speed_law(demos), parameters, speed_scale)
