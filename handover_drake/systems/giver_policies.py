"""The giver's policies as interchangeable Drake sources of desired twists.

Every policy of :data:`handover_drake.policies.POLICY_NAMES` is a LeafSystem with the
ports of :class:`~handover_drake.systems.ds_source.DSVelocitySource` (inputs
``hand_pose``, ``target_pose``, ``speed_scale``; outputs ``twist``, ``xi``, ``target``),
so :func:`AddGiverPolicy` can put any of them where the giver's DS source is:

- ``pose_ds`` and ``linear_ds``: a :class:`DSVelocitySource` of the shipped pose DS, or
  of the stable linear DS fitted to the same demonstrations;
- ``dmp`` and ``min_jerk_predicted``: a :class:`PolicyVelocitySource` around the pure
  model of :mod:`handover_drake.policies.dmp` or :mod:`handover_drake.policies.min_jerk`,
  whose state (the DMP's phase and pose, the minimum-jerk plan and the receiver's
  velocity estimate) lives in the system's discrete state.

Like the DS source, a policy reads only the giver's own hand and the perceived other
hand (or the exchange site), never the receiver's controller.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus

from handover_drake.errors import HandoverError, ScenarioError
from handover_drake.policies import POLICY_NAMES
from handover_drake.policies.fitting import fit_rival, fitted_rival
from handover_drake.systems.ds_source import AddDSVelocitySource, TargetTwistSource


class PolicyVelocitySource(TargetTwistSource):
    """Desired twist of a hand from a stateful policy model (a DMP, a minimum-jerk reach).

    The target is ``X_WD = X_WT · X_TD``: the ``target_pose`` input composed with the
    constant ``target_offset`` (as :class:`~handover_drake.systems.ds_source.
    DSVelocitySource`). The discrete state is ``[started; the model's state]``. The first
    periodic update (at t = 0) sets the model's state from the hand and the target
    (``initial_state`` of the model): at t = 0 the camera upstream has taken its first
    picture, which an initialisation event, evaluated with everyone else's, would not
    see. Every later update (each ``period`` s) advances it with the target and the
    ``speed_scale`` input (``updated``). The twist is the model's ``twist`` of the state,
    the measured hand and ``speed_scale``; zero before the first update.

    Input ports:
        hand_pose (7): X_WH of the driven hand, ``[x, y, z, qw, qx, qy, qz]``, world, m.
        target_pose (7): X_WT of the other hand (or a target site), world frame.
        speed_scale (1, optional): factor on the twist and on the policy's clock
            (unconnected: 1), e.g. the release logic's ``motion_scale``.

    Output ports:
        twist (6): desired V = [v; ω] of the hand, world frame, m/s and rad/s.
        xi (6): ξ = [p̂; e_o] of the hand in the target frame X_WD (eq. 3), m and unitless.
        target (7): the target pose X_WD in use, world frame.
        reference (7): the policy's reference pose now (the DMP's pose, the plan's pose;
            the hand's before the first update), world frame.
    """

    def __init__(self, model, period: float, target_offset=None):
        super().__init__(target_offset)
        for method in ("initial_state", "updated", "reference", "twist"):
            if not callable(getattr(model, method, None)):
                raise HandoverError(
                    f"PolicyVelocitySource needs a policy model with a {method}() method; "
                    f"got {type(model).__name__}"
                )
        if not (math.isfinite(period) and period > 0):
            raise HandoverError(f"period must be a positive number of seconds; got {period}")
        self.model = model
        #: No pose DS: the approach summary's DS figures do not apply.
        self.pose_ds = None
        self._period = float(period)
        self.DeclareDiscreteState(BasicVector(np.zeros(1 + model.state_size)))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._advance)
        self._declare_outputs()
        self.DeclareVectorOutputPort("reference", 7, self._calc_reference)

    def started(self, context) -> bool:
        """Whether the model's state has been set (the first update has run)."""
        return context.get_discrete_state_vector().GetAtIndex(0) > 0.5

    def policy_state(self, context) -> np.ndarray:
        """A copy of the model's state in ``context`` (zeros before the first update)."""
        return context.get_discrete_state_vector().CopyToVector()[1:]

    def _advance(self, context, discrete_state):
        hand, target = self._hand(context), self.ds_target(context)
        if self.started(context):
            x = self.model.updated(self.policy_state(context), hand, target,
                                   self._scale(context), self._period)
        else:
            x = self.model.initial_state(hand, target)
        discrete_state.get_mutable_vector().SetFromVector(np.r_[1.0, x])
        return EventStatus.Succeeded()

    def _calc_twist(self, context, output):
        if not self.started(context):
            output.SetFromVector(np.zeros(6))
            return
        output.SetFromVector(self.model.twist(self.policy_state(context), self._hand(context),
                                              self._scale(context)))

    def _calc_reference(self, context, output):
        if not self.started(context):
            output.SetFromVector(self._hand(context))
            return
        output.SetFromVector(self.model.reference(self.policy_state(context))[0])


def AddPolicyVelocitySource(builder, model, period: float, target_offset=None,
                            name: str = "policy_velocity_source") -> PolicyVelocitySource:
    """Add a :class:`PolicyVelocitySource` of ``model`` (ports left to the caller)."""
    return builder.AddNamedSystem(name, PolicyVelocitySource(model, period, target_offset))


def AddGiverPolicy(builder, policy: str, pose_ds, period: float, target_offset=None,
                   name: str = "giver_ds", demonstrations=None):
    """Add the giver's twist source of ``policy`` (one of :data:`POLICY_NAMES`).

    ``pose_ds`` is the scenario's :class:`~handover_drake.ds.PoseDS` (the shipped model
    with the scenario's mirroring and giver speed scale): ``pose_ds`` drives with it, the
    rivals take its mirroring and speed scale and are fitted to ``demonstrations``
    (default: :func:`~handover_drake.policies.training_demonstrations`, those of the
    default model, fitted once per process by :func:`~handover_drake.policies.
    fitting.fitted_rival`). ``period`` is the control period of the stateful rivals, s.
    Returns the system; its ports are those of :class:`DSVelocitySource`.
    """
    if policy not in POLICY_NAMES:
        raise ScenarioError(f"giver.policy {policy!r} unknown; use one of {POLICY_NAMES}")
    if policy == "pose_ds":
        return AddDSVelocitySource(builder, pose_ds, target_offset, name=name)
    mirroring, speed_scale = pose_ds.mirroring_mode, pose_ds.speed_scale
    if demonstrations is None:
        model = fitted_rival(policy, mirroring, speed_scale)
    else:
        model = fit_rival(policy, demonstrations, mirroring, speed_scale)
    if policy == "linear_ds":
        return AddDSVelocitySource(builder, model, target_offset, name=name)
    return AddPolicyVelocitySource(builder, model, period, target_offset, name=name)
