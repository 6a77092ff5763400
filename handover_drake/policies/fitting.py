"""Fitting a rival giver policy by name, and the memoised fit a diagram builder uses."""

from __future__ import annotations

import functools

from handover_drake.ds import PoseDS
from handover_drake.errors import HandoverError
from handover_drake.policies.catalogue import training_demonstrations
from handover_drake.policies.dmp import CartesianDMPPolicy, fit_dmp_policy
from handover_drake.policies.linear_ds import linear_pose_ds
from handover_drake.policies.min_jerk import MinimumJerkPolicy, fit_minimum_jerk_policy

#: The rivals' fitting functions: ``(demonstrations, mirroring, speed_scale) -> model``.
_FITS = {
    "linear_ds": linear_pose_ds,
    "dmp": lambda demos, mirroring, scale: fit_dmp_policy(demos, mirroring=mirroring,
                                                          speed_scale=scale),
    "min_jerk_predicted": lambda demos, mirroring, scale: fit_minimum_jerk_policy(
        demos, speed_scale=scale),
}


def fit_rival(policy: str, demos, mirroring="smooth", speed_scale: float = 1.0):
    """A rival policy fitted to ``demos``: a :class:`~handover_drake.ds.PoseDS` for
    ``linear_ds``, the pure model of :mod:`~handover_drake.policies.dmp` or
    :mod:`~handover_drake.policies.min_jerk` otherwise (with their default parameters)."""
    if policy not in _FITS:
        raise HandoverError(f"{policy!r} is not a rival policy; use one of {tuple(_FITS)}")
    return _FITS[policy](list(demos), mirroring, float(speed_scale))


@functools.lru_cache(maxsize=8)
def _fitted_at_unit_speed(policy: str, preset: str, seed: int):
    return fit_rival(policy, training_demonstrations(preset, seed))


def fitted_rival(policy: str, mirroring="smooth", speed_scale: float = 1.0,
                 preset: str = "default", seed: int = 0):
    """:func:`fit_rival` on :func:`training_demonstrations`, the fit memoised: it is
    deterministic and never changed after fitting, so one fit per policy serves every
    diagram built in the process (a sweep builds one per episode, each with its own speed
    scale); the mirroring and the speed scale are set on a light copy."""
    return with_settings(_fitted_at_unit_speed(policy, preset, seed), mirroring, speed_scale)


def with_settings(model, mirroring="smooth", speed_scale: float = 1.0):
    """A fitted rival with another mirroring and speed scale, sharing its fitted parts."""
    if isinstance(model, PoseDS):
        return PoseDS(model.model, mirroring=mirroring, speed_scale=speed_scale,
                      mirroring_band=model.mirroring_band)
    if isinstance(model, CartesianDMPPolicy):
        return model.with_settings(mirroring, speed_scale)
    if isinstance(model, MinimumJerkPolicy):
        return MinimumJerkPolicy(model.law, model.parameters, speed_scale)
    raise HandoverError(f"{type(model).__name__} is not a fitted rival policy")
