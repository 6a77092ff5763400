"""``linear_ds``: the best single stable linear DS, the mixture's ablation.

One gain matrix ``A`` with ``V̂ = A ξ`` (eq. 4 with K = 1: the responsibility is 1
everywhere) and ``A + Aᵀ ⪯ −2ε I``, fitted on the same training pairs as the default
model by the same learner (:func:`handover_drake.ds.fit_stable_ds`: the gains SDP of
eq. 11 under the LMI) with every setting of the default preset but K. So it is the
least-squares best linear field under the same certificate, and the comparison isolates
what the mixture adds. It runs through :class:`~handover_drake.ds.PoseDS` exactly as the
default model does: the state ``ξ = [p̂; e_o]`` in the target frame, mirroring about
the target's yz-plane, the twist rotated to the world and scaled.

Why not the validated choice of ε: the validation's score (the DTW distance of held-out
rollouts to the demonstrations, plus the final error) ignores speed, so it favours the
fastest contraction searched, a field faster than the demonstrations that drives the
hand toward its speed limit. The default preset pins ε for the same reason.
"""

from __future__ import annotations

from dataclasses import dataclass

from handover_drake.data.preprocessing import training_pairs
from handover_drake.data.presets import PRESETS
from handover_drake.ds import FitOptions, PoseDS, fit_stable_ds
from handover_drake.ds.pose_ds import DOMAIN_INFO_KEY, domain_threshold

_DEFAULT = PRESETS["default"]


@dataclass(frozen=True)
class LinearDSParameters:
    """The learner's settings: those of the default preset (:data:`PRESETS`), K = 1."""

    epsilon: float = _DEFAULT["epsilon"]  #: margin, 1/s (A + Aᵀ ⪯ −2ε I)
    metric: str = _DEFAULT["metric"]  #: Lyapunov metric: ``identity`` or ``learned``
    reg_covar: float = _DEFAULT["reg_covar"]  #: covariance floor of the Gaussian
    ridge: float = _DEFAULT["ridge"]  #: relative Tikhonov term of the gains SDP
    solver: str = _DEFAULT["solver"]  #: the SDP's solver
    filter_window: int = _DEFAULT["filter_window"]  #: twist moving average, samples
    seed: int = 0


def fit_linear_ds(demos, parameters: LinearDSParameters | None = None):
    """The stable linear DS (a K = 1 :class:`~handover_drake.ds.GMRDynamicalSystem`) of
    the demonstrations, with its domain threshold recorded as the default model's is."""
    p = LinearDSParameters() if parameters is None else parameters
    X, Y = training_pairs(demos, p.filter_window)
    model = fit_stable_ds(X, Y, n_components=1, method="sdp", solver=p.solver, seed=p.seed,
                          epsilon=p.epsilon, metric=p.metric, gating="joint",
                          options=FitOptions(reg_covar=p.reg_covar, ridge=p.ridge))
    model.info[DOMAIN_INFO_KEY] = domain_threshold(model, X)
    model.info["policy"] = "linear_ds"
    return model


def linear_pose_ds(demos, mirroring="smooth", speed_scale: float = 1.0,
                   parameters: LinearDSParameters | None = None) -> PoseDS:
    """:func:`fit_linear_ds` wrapped as the default model is: a :class:`PoseDS` with the
    scenario's mirroring and speed scale."""
    return PoseDS(fit_linear_ds(demos, parameters), mirroring=mirroring,
                  speed_scale=speed_scale)
