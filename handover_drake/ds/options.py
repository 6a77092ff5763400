"""The learner's tuning options (:class:`FitOptions`), one typed value instead of keywords.

:func:`~handover_drake.ds.learning.fit_stable_ds` takes the hyperparameters (K, ε, the
metric, the gating) and the data's labels as its own arguments; everything else that
tunes the learners and their validation is a field here, with its default.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from handover_drake.ds.lyapunov_metric import METRICS
from handover_drake.ds.mixtures import AUTO_GATINGS
from handover_drake.errors import SolverError

#: Candidate numbers of components for ``n_components="auto"`` (validation; the range is
#: extended when the best is its largest).
AUTO_COMPONENTS = (3, 5, 8, 12)

#: The final EM of ``fit_stable_ds`` runs on at most this many pairs (evenly spaced; the
#: gains are fitted on all of them), with the same batched EM as the validation, so that
#: the validated settings apply to the mixture they were validated with.
MAX_EM_SAMPLES = 3000


@dataclass(frozen=True)
class FitOptions:
    """Options of :func:`~handover_drake.ds.learning.fit_stable_ds` (all with defaults).

    Learners:

    * ``reg_covar`` - covariance floor of EM (added to every covariance).
    * ``ridge`` - relative Tikhonov term of the gains' SDP.
    * ``sdp_solver`` - solver of the SDP stage (None: ``solver`` for ``method="sdp"``,
      Clarabel for the start of ``method="seds"``); also solves the metric program.
    * ``solver_options`` - dict passed to the solver (``{name: value}``).
    * ``max_iterations`` - major iterations of the SEDS solver.
    * ``mirror_symmetric`` - keep a learned metric commuting with the mirror map of
      Algorithm 1 (None: for a 6-D pose state, which Algorithm 1 mirrors).
    * ``max_em_samples`` - pairs the final EM sees (evenly spaced).

    Hyperparameter selection (``"auto"`` settings, :func:`~handover_drake.ds.selection.
    select_hyperparameters`):

    * ``component_candidates`` - K candidates (None: :data:`AUTO_COMPONENTS` for the
      validation, :data:`~handover_drake.ds.mixtures.BIC_COMPONENTS` for the BIC fallback).
    * ``epsilon_candidates`` - ε candidates in 1/s (None: fractions of the data's rate).
    * ``metric_candidates``, ``gating_candidates`` - what ``metric="auto"`` and
      ``gating="auto"`` choose among.
    * ``n_folds`` - folds of held-out demonstrations.
    * ``max_fit_samples`` - pairs each fold's model is fitted on (evenly spaced).
    * ``rollout_points`` - states each held-out trajectory is subsampled to.
    * ``max_held_out`` - held-out demonstrations rolled out per fold (evenly spaced).
    """

    reg_covar: float = 1e-6
    ridge: float = 1e-9
    sdp_solver: str | None = None
    solver_options: dict[str, Any] | None = None
    max_iterations: int = 300
    mirror_symmetric: bool | None = None
    max_em_samples: int = MAX_EM_SAMPLES
    component_candidates: tuple[int, ...] | None = None
    epsilon_candidates: tuple[float, ...] | None = None
    metric_candidates: tuple[str, ...] = METRICS
    gating_candidates: tuple[str, ...] = AUTO_GATINGS
    n_folds: int = 3
    max_fit_samples: int = 600
    rollout_points: int = 100
    max_held_out: int = 40

    def __post_init__(self):
        for name in ("reg_covar", "ridge"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and value >= 0.0 and value < float("inf")):
                raise SolverError(f"FitOptions.{name} must be a finite number ≥ 0; got {value!r}")
        for name, least in (("max_iterations", 1), ("max_em_samples", 1), ("n_folds", 2),
                            ("max_fit_samples", 1), ("rollout_points", 3), ("max_held_out", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise SolverError(f"FitOptions.{name} must be an integer ≥ {least}; got "
                                  f"{value!r}")

        eps = self.epsilon_candidates
        if eps is not None and not (len(eps) and all(
                isinstance(e, int | float) and 0.0 < e < float("inf") for e in eps)):
            raise SolverError(f"FitOptions.epsilon_candidates must be positive numbers (1/s); "
                              f"got {eps!r}")
        ks = self.component_candidates
        if ks is not None and not (len(ks) and all(
                isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in ks)):
            raise SolverError(f"FitOptions.component_candidates must be positive integers; "
                              f"got {ks!r}")

    def mirror_symmetric_for(self, dim: int) -> bool:
        """``mirror_symmetric``, its default resolved for a ``dim``-dimensional state."""
        return bool(dim == 6 if self.mirror_symmetric is None else self.mirror_symmetric)


#: The field names of :class:`FitOptions`.
FIT_OPTION_NAMES = tuple(f.name for f in fields(FitOptions))
