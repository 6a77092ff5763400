"""``dmp``: a Cartesian DMP whose goal follows the receiver's current hand (Prada et al. 2014).

The DMP is ``movement_primitives.dmp.CartesianDMP`` (Ude et al. 2014: position as a
point-attractor DMP, orientation as a quaternion DMP; the forcing terms are learned by
``imitate``). What this module adds is where it runs and from what:

- **Demonstration.** One training demonstration, by default the representative one
  (:func:`representative_demonstration`: its start is the nearest to the median start
  of all, in the target frame): a DMP imitates one trajectory, and the medoid start is
  the one whose forcing term suits most starts. Its motion (:func:`moving_part`, without
  the still start and end) is expressed in its
  (fixed) target frame, so the DMP's goal is the identity pose and its forcing term
  lifts and bows the path in the target's axes, as the demonstrations do. A second DMP
  imitates the demonstration's mirror image (:func:`~handover_drake.data.preprocessing.
  mirror_demonstration`), for starts on the other side of the target's yz-plane (the
  mirroring of Algorithm 1, decided once, at the start).
- **Frame.** At the start the DMP's frame ``F`` is latched to the DS target then
  (the perceived receiver hand composed with the target offset); its state ``y`` (a
  pose in ``F``) starts at the hand's pose in ``F`` at rest.
- **Goal.** Every control step the goal is the DS target now, expressed in ``F``: the
  goal follows the receiver's current hand.
- **Time.** The DMP's clock runs at ``rate = speed_scale · T(d_demo) / T(d)``, with
  ``T`` the demonstrations' speed law (:mod:`handover_drake.policies.speed_law`), ``d``
  the start-to-target distance and ``d_demo`` the demonstration's: a DMP's temporal
  scaling τ, set so that a reach takes as long as the demonstrations' law says. The
  ``speed_scale`` input multiplies the clock's rate and the output twist (0 holds).
- **Output.** The DMP's pose and velocity are a reference; the twist is its velocity
  (``rate · ẏ``, rotated to the world) plus a pull toward it (:data:`TRACKING_GAINS`),
  as :class:`~handover_drake.systems.site_reach.MinimumJerkSiteReach` follows its
  reference.

The state is a flat vector (:attr:`CartesianDMPPolicy.state_size`); the DMP object holds
only the learned parameters and is never changed after fitting: each step runs on a
shallow copy whose time, start, goal and state are set from the state vector.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from movement_primitives.dmp import CartesianDMP

from handover_drake.data.demonstration import MIN_SAMPLES
from handover_drake.data.preprocessing import (
    demonstration_state,
    hand_speed,
    mirror_demonstration,
)
from handover_drake.ds.mirroring import mirroring_mode
from handover_drake.errors import DataError, HandoverError
from handover_drake.geometry import express_in_target_frame, make_sign_continuous
from handover_drake.policies.poses import (
    pose_from_frame,
    pose_in_frame,
    scaled_tracking_twist,
    twist_to_world,
)
from handover_drake.policies.speed_law import SpeedLaw, fit_speed_law

#: Pull toward the DMP's reference, 1/s (linear, angular): those of the minimum-jerk
#: site reach of cases 2-3.
TRACKING_GAINS = (5.0, 5.0)


@dataclass(frozen=True)
class DMPParameters:
    """How the Cartesian DMP is learned and run."""

    #: Radial basis functions per dimension of the forcing terms (the library's default).
    n_weights_per_dim: int = 10
    #: Index of the training demonstration to imitate; None: the representative one.
    demonstration: int | None = None
    #: Spring and damper of the transformation system (critically damped: β = α/4).
    alpha_y: float = 25.0
    beta_y: float = 6.25
    #: The library's internal Euler/RK4 step, s of DMP time.
    integration_step: float = 0.001
    #: Ridge term of the forcing-term regression.
    regularization: float = 0.0
    #: Pastor et al. (2009)'s term ``−β (g − y₀) z`` in the transformation system (the
    #: library's ``smooth_scaling``): a start or goal other than the demonstration's does
    #: not jolt the DMP at its start.
    smooth_scaling: bool = True
    tracking_gains: tuple[float, float] = TRACKING_GAINS


def representative_demonstration(demos) -> int:
    """Index of the demonstration whose start state ξ₀ (target frame) is nearest the
    element-wise median of all starts."""
    demos = list(demos)
    if not demos:
        raise DataError("no demonstrations to choose the DMP's demonstration from")
    starts = np.array([demonstration_state(d)[0] for d in demos])
    return int(np.argmin(np.linalg.norm(starts - np.median(starts, axis=0), axis=1)))


def moving_part(demo, still_fraction: float = 0.1):
    """The demonstration's longest stretch of samples whose filtered speed exceeds
    ``still_fraction`` of its peak (:func:`~handover_drake.data.preprocessing.hand_speed`):
    the reach without the still start and end, which a DMP would replay as a wait. The
    longest stretch, not the first and last samples above the threshold, because the
    speed's one-sided differences at the ends of a noisy recording can exceed it."""
    speed = hand_speed(demo)
    above = np.r_[False, speed > still_fraction * speed.max(), False]
    edges = np.flatnonzero(np.diff(above.astype(int)))
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    start, stop = max(int(starts[k]) - 1, 0), min(int(stops[k]) + 1, demo.n_samples)
    if stop - start < MIN_SAMPLES:
        raise DataError(f"{demo.source}: its motion spans only {stop - start} samples; a DMP "
                        f"needs at least {MIN_SAMPLES}")
    return demo.select(slice(start, stop))


def demonstration_in_target_frame(demo) -> tuple[np.ndarray, np.ndarray]:
    """``(t − t₀, Y (N, 7))``: a fixed-target demonstration's hand poses in its target frame."""
    if demo.moving_target or demo.Q is None:
        raise DataError(f"{demo.source}: a Cartesian DMP imitates a 6-D demonstration toward "
                        "a fixed target; this one has a moving target or no orientations")
    p_hat, q_hat = express_in_target_frame(demo.p, demo.Q, demo.target_positions(),
                                           demo.target_quaternions())
    return demo.t - demo.t[0], np.hstack([p_hat, make_sign_continuous(q_hat)])


def imitated_dmp(t, Y, parameters: DMPParameters) -> CartesianDMP:
    """A ``CartesianDMP`` imitating the poses ``Y (N, 7)`` sampled at ``t`` (from 0)."""
    p = parameters
    dmp = CartesianDMP(execution_time=float(t[-1]), dt=float(np.median(np.diff(t))),
                       smooth_scaling=p.smooth_scaling,
                       n_weights_per_dim=p.n_weights_per_dim, int_dt=p.integration_step,
                       alpha_y=p.alpha_y, beta_y=p.beta_y)
    dmp.imitate(t, Y, regularization_coefficient=p.regularization)
    return dmp


# State layout: frame X_WF (7) | mirrored (1) | rate (1) | DMP time (1) | start y₀ (7) |
# y (7) | ẏ (6).
_FRAME, _MIRRORED, _RATE, _TIME = slice(0, 7), 7, 8, 9
_START, _Y, _YD = slice(10, 17), slice(17, 24), slice(24, 30)
_Y_QUATERNION = slice(20, 24)


class CartesianDMPPolicy:
    """A fitted DMP policy: the learned DMPs and how to run them (module docstring).

    The pure model of :class:`~handover_drake.systems.giver_policies.PolicyVelocitySource`:
    :meth:`initial_state`, :meth:`updated`, :meth:`reference` and :meth:`twist` on a flat
    state vector; poses are world 7-vectors ``[x, y, z, qw, qx, qy, qz]``.
    """

    state_size = 30

    def __init__(self, demo, law: SpeedLaw, parameters: DMPParameters | None = None,
                 mirroring="smooth", speed_scale: float = 1.0):
        self.parameters = DMPParameters() if parameters is None else parameters
        self.speed_scale, self.mirroring = _run_settings(mirroring, speed_scale)
        self.law = law
        self.source = demo.source
        demo = moving_part(demo)
        t, Y = demonstration_in_target_frame(demo)
        self.demonstration = (t, Y)
        self.demo_distance = float(np.linalg.norm(Y[0, :3]))
        self._dmps = (imitated_dmp(t, Y, self.parameters),
                      imitated_dmp(*demonstration_in_target_frame(mirror_demonstration(demo)),
                                   self.parameters))

    def with_settings(self, mirroring="smooth", speed_scale: float = 1.0):
        """This policy with another mirroring and speed scale (the same learned DMPs)."""
        out = copy.copy(self)
        out.speed_scale, out.mirroring = _run_settings(mirroring, speed_scale)
        return out

    @property
    def execution_time(self) -> float:
        """The DMP's own duration (its demonstration's), s of DMP time."""
        return float(self._dmps[0].execution_time_)

    def initial_state(self, hand, target) -> np.ndarray:
        """The state at the start: frame latched to ``target``, the DMP at ``hand``, at rest."""
        hand, target = np.asarray(hand, float), np.asarray(target, float)
        y0 = pose_in_frame(hand, target)
        mirrored = self.mirroring and y0[0] > 0.0
        d = float(np.linalg.norm(y0[:3]))
        rate = self.speed_scale * self.law.duration(self.demo_distance) / self.law.duration(d)
        return np.r_[target, float(mirrored), rate, 0.0, y0, y0, np.zeros(6)]

    def updated(self, state, hand, target, scale: float, dt: float) -> np.ndarray:
        """The state ``dt`` s later with the goal at ``target`` (world) and the clock's rate
        times ``scale`` (≥ 0). ``hand`` is not read: the DMP runs on its own state."""
        del hand
        state = np.asarray(state, float)
        dt_dmp = float(state[_RATE]) * max(float(scale), 0.0) * float(dt)
        if dt_dmp <= 0.0:
            return state.copy()
        dmp = copy.copy(self._dmps[int(state[_MIRRORED] > 0.5)])
        goal = pose_in_frame(target, state[_FRAME])
        y = state[_Y]
        if goal[3:] @ y[3:] < 0.0:  # the same quaternion hemisphere as the state
            goal[3:] = -goal[3:]
        # The copy's own arrays: the step writes into current_y / current_yd.
        dmp.current_y, dmp.current_yd = np.empty(7), np.empty(6)
        dmp.configure(t=float(state[_TIME]), start_y=state[_START].copy(), goal_y=goal)
        dmp.dt_ = dt_dmp
        y_next, yd_next = dmp.step(y.copy(), state[_YD].copy())
        out = state.copy()
        out[_TIME] = state[_TIME] + dt_dmp
        out[_Y] = y_next
        out[_Y_QUATERNION] /= np.linalg.norm(y_next[3:])  # the quaternion stays unit length
        out[_YD] = yd_next
        return out

    def reference(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The DMP's pose (world 7-vector) and its velocity at the clock's nominal rate
        (world twist ``rate · ẏ``)."""
        state = np.asarray(state, float)
        frame = state[_FRAME]
        return (pose_from_frame(state[_Y], frame),
                twist_to_world(state[_RATE] * state[_YD], frame))

    def twist(self, state, hand, scale: float) -> np.ndarray:
        """The desired world twist (:func:`~handover_drake.policies.poses
        .scaled_tracking_twist`)."""
        return scaled_tracking_twist(self, state, hand, scale)

    def mirrored(self, state) -> bool:
        """Whether the run imitates the mirrored demonstration."""
        return bool(np.asarray(state)[_MIRRORED] > 0.5)


def _run_settings(mirroring, speed_scale) -> tuple[float, bool]:
    if not (np.isfinite(speed_scale) and speed_scale > 0.0):
        raise HandoverError(f"speed_scale must be a positive number; got {speed_scale}")
    return float(speed_scale), mirroring_mode(mirroring) != "off"


def fit_dmp_policy(demos, parameters: DMPParameters | None = None, mirroring="smooth",
                   speed_scale: float = 1.0) -> CartesianDMPPolicy:
    """The DMP policy of the training demonstrations: the chosen (or representative) one
    imitated, the speed law fitted to all of them."""
    demos = list(demos)
    p = DMPParameters() if parameters is None else parameters
    index = representative_demonstration(demos) if p.demonstration is None else p.demonstration
    if not 0 <= index < len(demos):
        raise DataError(f"DMP demonstration index {index} is outside the {len(demos)} "
                        "training demonstrations")
    return CartesianDMPPolicy(demos[index], fit_speed_law(demos), p, mirroring, speed_scale)
