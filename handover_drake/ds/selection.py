"""Hyperparameters of the stable learner (K, ε, the metric, the gating) by validation on
held-out demonstrations: :func:`select_hyperparameters`."""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm import tqdm

from handover_drake.ds.demonstrations import (
    data_rate,
    demonstration_slices,
    estimate_sample_time,
    inferred_demonstrations,
)
from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.ds.lyapunov_metric import estimate_lyapunov_metric
from handover_drake.ds.mixtures import fit_gating
from handover_drake.ds.options import AUTO_COMPONENTS, FitOptions
from handover_drake.ds.pairs import check_training_data, min_samples
from handover_drake.ds.sdp_gains import solve_gains_sdp
from handover_drake.ds.validation import HeldOutFolds
from handover_drake.errors import DataError, SolverError

#: Largest K the extension of the ``auto`` range goes to.
MAX_AUTO_COMPONENTS = 40

#: ``epsilon="auto"`` candidates as fractions of the data's own rate ‖V‖/‖ξ‖ (1/s). The
#: smallest guarantees a contraction about thirty times slower than the demonstrations'
#: own: slower margins guarantee next to nothing, and far from the data, where no
#: demonstration shapes the gains, the DS converges at about its margin.
AUTO_EPSILON_FRACTIONS = (0.03, 0.1, 0.3, 0.6)

#: The extension of the ε range stops at this multiple of the data's rate ...
MAX_EPSILON_RATE = 4.0

#: ... or after this many doublings (from the largest fraction, 0.6, three reach 4.8).
MAX_EPSILON_DOUBLINGS = 3

#: Most extensions of the K range (×1.5 each; from 12 they reach 40 in three).
MAX_COMPONENT_EXTENSIONS = 3

#: What the validation score measures (stored with the selection).
CRITERION = ("mean over held-out demonstrations of the DTW distance of the rollout to the "
             "recording, plus its final error, plus its speed profile's error "
             "(integral of |rollout speed - recorded speed| dt); state units")


class CandidateScorer:
    """Validation scores of candidate settings on :class:`HeldOutFolds`, each fold's EM
    mixtures and learned metrics computed once; ``rows`` lists every score. With a
    ``progress`` bar (tqdm), each candidate is shown while it is scored."""

    def __init__(self, X, Y, folds: HeldOutFolds, seed, reg_covar, mirror_symmetric, solver,
                 progress=None):
        self.X, self.Y, self.folds = X, Y, folds
        self.seed, self.reg_covar = seed, reg_covar
        self.mirror_symmetric, self.solver = mirror_symmetric, solver
        self.progress = progress
        self.mixtures: dict = {}
        self.metrics: dict = {}
        self.rows: list[dict] = []

    def mixture(self, fold, idx, gating, K):
        key = (fold, gating, K)
        if key not in self.mixtures:
            self.mixtures[key] = fit_gating(self.X[idx], self.Y[idx], K, gating, seed=self.seed,
                                            reg_covar=self.reg_covar)
        return self.mixtures[key]

    def metric(self, fold, idx, metric):
        if metric == "identity":
            return None
        if fold not in self.metrics:
            self.metrics[fold] = estimate_lyapunov_metric(
                self.X[idx], self.Y[idx], mirror_symmetric=self.mirror_symmetric,
                solver=self.solver)[0]
        return self.metrics[fold]

    def __call__(self, gating, K, eps, metric) -> float:
        """The mean validation score of one candidate (lower is better)."""
        X, Y, d = self.X, self.Y, self.X.shape[1]

        def make(fold, idx):
            pri, mu, cov = self.mixture(fold, idx, gating, K)
            h = GMRDynamicalSystem(pri, mu, cov, np.zeros((K, d, d))).responsibilities(X[idx])
            P = self.metric(fold, idx, metric)
            gains, _ = solve_gains_sdp(h, X[idx], Y[idx], epsilon=eps, metric=P,
                                       solver=self.solver)
            return GMRDynamicalSystem(pri, mu, cov, gains, metric=P)

        if self.progress is not None:
            if self.progress.n >= self.progress.total:  # an extension of the ranges
                self.progress.total = self.progress.n + 1
            self.progress.set_postfix_str(f"{gating} gating, K={K}, ε={eps:.3g}/s, {metric} "
                                          "metric", refresh=True)
        r = self.folds.score(make)
        self.rows.append({"gating": gating, "n_components": int(K), "epsilon": float(eps),
                          "metric": metric, **r})
        if self.progress is not None:
            self.progress.update(1)
        return self.rows[-1]["score"]


def search_gating_and_components(score, gatings, components, epsilon, metric, extend: bool,
                                 fits):
    """Step 1: every gating × K at one ε and metric; while the best K is the largest
    candidate (and ``extend``), K grows by ×1.5 as long as ``fits(K)``, at most
    :data:`MAX_COMPONENT_EXTENSIONS` times up to :data:`MAX_AUTO_COMPONENTS`. Returns
    ``(score, gating, K)``."""
    best = (np.inf, None, None)
    for g in gatings:
        ks = list(components)
        for i in range(len(components) + MAX_COMPONENT_EXTENSIONS):
            if i == len(ks):
                break
            sc = score(g, ks[i], epsilon, metric)
            if sc < best[0]:
                best = (sc, g, ks[i])
            if i == len(ks) - 1 and extend and best[2] == ks[-1] and best[1] == g:
                nxt = int(np.ceil(ks[-1] * 1.5))
                if fits(nxt) and nxt <= MAX_AUTO_COMPONENTS:
                    ks.append(nxt)
    if best[1] is None:
        raise SolverError("every candidate's validation rollouts diverged; give n_components "
                          "and epsilon as numbers")
    return best


def search_metric_and_epsilon(score, gating, K, metrics, epsilons, start, extend: bool,
                              max_epsilon: float):
    """Step 2: every metric × ε at the chosen gating and K (``start`` = ``(score, metric,
    ε)`` already scored); while the best ε is the largest (and ``extend``), it doubles as
    long as that validates better, up to ``max_epsilon`` and at most
    :data:`MAX_EPSILON_DOUBLINGS` times. Returns ``((score, metric, ε), the ε candidates
    scored)``."""
    _, met0, eps_mid = best = start
    eps_list = list(epsilons)
    for m in metrics:
        for e in eps_list:
            if m == met0 and e == eps_mid:
                continue
            sc = score(gating, K, e, m)
            if sc < best[0]:
                best = (sc, m, e)
    top = max(eps_list)
    for _ in range(MAX_EPSILON_DOUBLINGS):
        if not (extend and best[2] == top and top * 2.0 <= max_epsilon):
            break
        top *= 2.0
        eps_list.append(top)
        sc = score(gating, K, top, best[1])
        if sc < best[0]:
            best = (sc, best[1], top)
    return best, eps_list


def select_hyperparameters(
    X, Y, *, demo_ids=None, groups=None, target_velocity=None, sample_time=None,
    n_components="auto", epsilon="auto", metric="auto", gating="auto", seed=0, solver=None,
    options: FitOptions | None = None, verbose: bool = False,
) -> dict:
    """K, ε, the metric and the gating of :func:`~handover_drake.ds.learning.fit_stable_ds`
    by validation on held-out demonstrations; a setting given (not ``"auto"``) is not
    searched.

    The pairs are split into demonstrations (``demo_ids``; if None, inferred by
    :func:`~handover_drake.ds.demonstrations.inferred_demonstrations`, which refuses when
    it cannot be sure) and those into ``options.n_folds`` folds by ``groups`` (e.g. the
    participant pair or recording session; default: each demonstration its own group),
    never by sample. For every fold a model is fitted on the other folds (at most
    ``options.max_fit_samples`` pairs, evenly spaced) and rolled out from the starts of at
    most ``options.max_held_out`` of its held-out demonstrations (evenly spaced, chosen
    once; with ``target_velocity`` against the recorded moving target), so that the cost
    of a candidate does not grow with the data. The search is coordinate-wise,
    deterministic (seeded EM) and bounded in count:

    1. gating × K at the second smallest ε with the learned metric (if searched); when the
       best K is the largest candidate the range is extended (×1.5 steps) until it is not,
       or the samples run out (:func:`search_gating_and_components`);
    2. metric × ε (``ε = data_rate(X, Y) ×`` :data:`AUTO_EPSILON_FRACTIONS`, a contraction
       rate in 1/s relative to the data's own speeds and distances) at that gating and K;
       when the best ε is the largest it is doubled while that validates better (up to
       :data:`MAX_EPSILON_RATE` times the rate, at most :data:`MAX_EPSILON_DOUBLINGS`
       times; :func:`search_metric_and_epsilon`).

    The score of a candidate (lower is better, state units) is the mean over the folds and
    their held-out demonstrations of ``dtw + final + speed``
    (:func:`~handover_drake.ds.validation.rollout_score`): the rollout's DTW distance to
    the recording (the path), its final error (the end) and its speed profile's error,
    ``∫ max(0, |‖ξ̇‖ - ‖ξ̇_rec‖| - ½‖ξ̇_rec‖) dt`` (the demonstrated speed, within a band
    of ±50 %; :func:`~handover_drake.ds.validation.speed_profile_error`). With ``verbose``
    a progress bar (tqdm, on stderr) shows the candidate being scored.

    Returns ``{"n_components", "epsilon", "metric", "gating", "scores": [...], "rate", ...}``.
    """
    t0 = time.perf_counter()
    options = options or FitOptions()
    X, Y = check_training_data(X, Y)
    N, d = X.shape
    demo_ids, groups, target_velocity = _selection_labels(X, Y, demo_ids, groups,
                                                          target_velocity)
    if sample_time is None:
        sample_time = estimate_sample_time(X, Y, demo_ids, target_velocity)
    n_groups = len(set(groups.tolist()))
    rate = data_rate(X, Y)
    epsilons = options.epsilon_candidates
    if epsilons is None:
        epsilons = tuple(rate * f for f in AUTO_EPSILON_FRACTIONS)
    if n_groups < 2:
        raise DataError(
            f"validation needs demonstrations of at least 2 groups; these {N} pairs form "
            f"{n_groups} (pass demo_ids/groups, or give n_components and epsilon as numbers)"
        )
    folds = HeldOutFolds(X, Y, demo_ids, groups, target_velocity, float(sample_time),
                         options.n_folds, options.max_fit_samples, options.rollout_points,
                         options.max_held_out)
    n_train_min = min(len(f["train"]) for f in folds.folds)
    candidates = options.component_candidates or AUTO_COMPONENTS
    usable = [int(k) for k in candidates if min_samples(k, 2 * d) <= n_train_min]
    if n_components != "auto":
        usable = [int(n_components)]
    if not usable:
        raise DataError(f"too few samples per fold ({n_train_min}) for any candidate K in "
                        f"{tuple(candidates)}; give more samples or an integer K")
    gatings = [gating] if gating != "auto" else list(options.gating_candidates)
    eps_list = [float(epsilon)] if epsilon != "auto" else [float(e) for e in epsilons]
    if not all(np.isfinite(e) and e > 0.0 for e in eps_list):
        raise SolverError(f"every epsilon candidate must be a positive number (1/s); got "
                          f"{eps_list}")
    metrics = [metric] if metric != "auto" else list(options.metric_candidates)
    eps_mid = eps_list[min(1, len(eps_list) - 1)]
    met0 = "learned" if "learned" in metrics else metrics[0]
    n_candidates = len(gatings) * len(usable) + len(metrics) * len(eps_list) - 1
    with tqdm(total=n_candidates, desc="validating", unit="candidate", file=sys.stderr,
              disable=not verbose, leave=False) as progress:
        score = CandidateScorer(X, Y, folds, seed, options.reg_covar,
                                options.mirror_symmetric_for(d), solver, progress)
        best_score, gating, K = search_gating_and_components(
            score, gatings, usable, eps_mid, met0, extend=n_components == "auto",
            fits=lambda k: min_samples(k, 2 * d) <= n_train_min)
        (best_score, metric, eps), eps_list = search_metric_and_epsilon(
            score, gating, K, metrics, eps_list, (best_score, met0, eps_mid),
            extend=epsilon == "auto", max_epsilon=MAX_EPSILON_RATE * rate)
    return {
        "n_components": int(K), "epsilon": float(eps), "metric": metric, "gating": gating,
        "score": float(best_score), "rate": rate, "sample_time": float(sample_time),
        "n_folds": len(folds.folds), "n_groups": int(n_groups),
        "n_demonstrations": len(demonstration_slices(demo_ids)),
        "components_range": [int(k) for k in usable], "epsilons": [float(e) for e in eps_list],
        "scores": score.rows, "time": time.perf_counter() - t0, "criterion": CRITERION,
    }


def _selection_labels(X, Y, demo_ids, groups, target_velocity):
    """``demo_ids`` (inferred when None), ``groups`` (default: the demonstrations) and
    ``target_velocity`` as checked arrays, one row per pair; raise DataError."""
    N = len(X)
    if demo_ids is None:
        demo_ids = inferred_demonstrations(X, Y)
    demo_ids = np.asarray(demo_ids)
    groups = demo_ids if groups is None else np.asarray(groups)
    if demo_ids.shape != (N,) or groups.shape != (N,):
        raise DataError(f"demo_ids and groups must have one label per pair ({N}); got "
                        f"{demo_ids.shape} and {groups.shape}")
    if target_velocity is not None:
        target_velocity = np.asarray(target_velocity, float)
        if target_velocity.shape != X.shape or not np.all(np.isfinite(target_velocity)):
            raise DataError(f"target_velocity must be finite with shape {X.shape}")
    return demo_ids, groups, target_velocity
