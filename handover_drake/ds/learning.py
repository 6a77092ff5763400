"""Learning a globally stable GMR dynamical system (section 2.2, eq. 11): the learners.

Three learners, scikit-learn style (``X``, ``Y`` of shape ``(n_samples, d)``):

* :func:`fit_unconstrained_gmr` - plain GMR of an EM mixture over ``[ξ; V]``, with offsets
  ``b^k``: the accuracy reference, *not* certified stable.
* :func:`fit_stable_ds` with ``method="sdp"`` (default), **stable GMR (EM + SDP gains)** -
  keep the ξ-mixture of EM (:mod:`~handover_drake.ds.mixtures`; on ``[ξ; V]``,
  ``gating="joint"``, or on ``ξ``, ``gating="state"``), learn all gains ``A^k`` on the
  objective of eq. 11 under ``A^kᵀP + PA^k ⪯ -2εP`` as ONE convex program
  (:mod:`~handover_drake.ds.sdp_gains`), with ``P = I`` or a Lyapunov metric learned
  first (:mod:`~handover_drake.ds.lyapunov_metric`).
* :func:`fit_stable_ds` with ``method="seds"``, **SEDS** - the paper's full SEDS: priors,
  means, covariances and gains optimised together on eq. 11 with a nonlinear solver
  (:mod:`~handover_drake.ds.seds`), started from the ``sdp`` solution and never returning
  a worse objective (``P = I``).

By default K, ε (a contraction rate in 1/s), the metric and the gating are chosen by
validation on held-out demonstrations (:mod:`~handover_drake.ds.selection`). Every
returned model is verified after solving: ``b^k = 0`` and ``stability_margin() ≤ -ε`` in
its metric, checked again by an independent eigenvalue test
(:func:`~handover_drake.ds.stability.check_certificate`); a model that fails this is
never returned.
"""

from __future__ import annotations

import time

import numpy as np

from handover_drake.ds.demonstrations import (
    data_rate,
    demonstration_slices,
    inferred_demonstrations,
    is_trajectory_ordered,
)
from handover_drake.ds.gmr import GMRDynamicalSystem, regression_gains, regression_offsets
from handover_drake.ds.lyapunov_metric import METRICS, estimate_lyapunov_metric
from handover_drake.ds.mixtures import (
    BIC_COMPONENTS,
    GATINGS,
    complete_joint_gaussian,
    fit_gating,
    fit_joint_gmm,
    seed_integer,
    select_n_components,
    state_marginal,
)
from handover_drake.ds.options import FIT_OPTION_NAMES, FitOptions
from handover_drake.ds.pairs import check_training_data, evenly_spaced_indices, fit_report
from handover_drake.ds.sdp_gains import solve_gains_sdp
from handover_drake.ds.seds import solve_seds
from handover_drake.ds.selection import select_hyperparameters
from handover_drake.ds.solvers import make_solver
from handover_drake.ds.stability import check_certificate, meets_margin
from handover_drake.errors import DataError, SolverError

#: The learners' names in summaries, figures and the report.
METHOD_NAMES = {
    "sdp": "stable GMR (EM + SDP gains)",
    "seds": "SEDS",
    "gmr": "unconstrained GMR",
}

#: The hyperparameters :func:`fit_stable_ds` selects when they are ``"auto"``.
HYPERPARAMETERS = ("n_components", "epsilon", "metric", "gating")

#: ε of the fallback without demonstrations to hold out, as a fraction of the data's rate.
FALLBACK_EPSILON_FRACTION = 0.15


def components_by_bic_or_given(X, Y, n_components, seed, reg_covar):
    """K given (a positive integer) or ``"auto"`` (by BIC, :func:`select_n_components`):
    ``(K, info)`` with the BIC values in ``info["bic"]`` when searched."""
    if isinstance(n_components, str):
        if n_components != "auto":
            raise DataError(f"n_components must be an integer or 'auto'; got {n_components!r}")
        k, bics = select_n_components(X, Y, BIC_COMPONENTS, seed, reg_covar)
        return k, {"bic": {str(key): val for key, val in bics.items()}}
    if int(n_components) != n_components or n_components < 1:
        raise DataError(f"n_components must be a positive integer or 'auto'; got {n_components}")
    return int(n_components), {}


def fit_unconstrained_gmr(X, Y, n_components, seed=0, reg_covar: float = 1e-6):
    """Plain GMR (eq. 4 with ``A^k = Σ_Vξ Σ_ξ⁻¹``, ``b^k = μ_V - A^k μ_ξ``) of a joint EM mixture.

    The accuracy reference: the same EM mixture as the stable learners, without any
    stability constraint. The result is *not* certified (``info["certified"] = False``).
    """
    t0 = time.perf_counter()
    X, Y = check_training_data(X, Y)
    K, info = components_by_bic_or_given(X, Y, n_components, seed, reg_covar)
    X, Y = check_training_data(X, Y, K)
    d = X.shape[1]
    gmm = fit_joint_gmm(X, Y, K, seed=seed, reg_covar=reg_covar)
    priors, mu, cov = state_marginal(gmm, d)
    mu_v = gmm.means_[:, d:]
    cross = gmm.covariances_[:, d:, :d]
    gains = regression_gains(cov, cross)
    offsets = regression_offsets(gains, mu, mu_v)
    model = GMRDynamicalSystem(
        priors, mu, cov, gains, offsets, velocity_means=mu_v, cross_covariances=cross,
        velocity_covariances=gmm.covariances_[:, d:, d:],
    )
    info.update(method="gmr", solver=None, certified=False, n_components=K,
                seed=seed_integer(seed), em_time=time.perf_counter() - t0)
    info.update(fit_report(model, X, Y))
    model.info = info
    return model


def check_settings(n_components, method, epsilon, metric, gating) -> None:
    """Raise one clear error for a hyperparameter or method that is not understood."""
    if method not in ("sdp", "seds"):
        raise SolverError(f"method must be 'sdp' or 'seds'; got {method!r}")
    if metric not in (*METRICS, "auto"):
        raise SolverError(f"metric must be one of {METRICS} or 'auto'; got {metric!r}")
    if gating not in (*GATINGS, "auto"):
        raise SolverError(f"gating must be one of {GATINGS} or 'auto'; got {gating!r}")
    if isinstance(epsilon, str):
        if epsilon != "auto":
            raise SolverError(f"epsilon must be a positive number or 'auto'; got {epsilon!r}")
    elif not (np.isfinite(epsilon) and epsilon > 0):
        raise SolverError(f"epsilon must be a positive number or 'auto'; got {epsilon}")
    if isinstance(n_components, str):
        if n_components != "auto":
            raise DataError(f"n_components must be an integer or 'auto'; got {n_components!r}")
    elif int(n_components) != n_components or n_components < 1:
        raise DataError(f"n_components must be a positive integer or 'auto'; got {n_components}")


def default_settings(settings: dict, method: str, dim: int) -> dict:
    """The settings ``"auto"`` does not search for this method and state: SEDS's gains are
    parametrised in ``P = I``; a 6-D pose state keeps the joint gating (its state-only
    clusters mix approach directions through the same positions)."""
    settings = dict(settings)
    if settings["metric"] == "auto" and method == "seds":
        settings["metric"] = "identity"
    if settings["gating"] == "auto" and dim == 6:
        settings["gating"] = "joint"
    return settings


def choose_hyperparameters(X, Y, settings: dict, seed, sdp_solver, options: FitOptions,
                           demo_ids=None, groups=None, target_velocity=None,
                           sample_time=None, verbose: bool = False) -> dict:
    """K, ε, the metric and the gating: those given in ``settings``, the others by
    validation (:func:`~handover_drake.ds.selection.select_hyperparameters`) or, with
    fewer than 2 demonstrations of at least 5 pairs to hold out (or unordered pairs
    without ``demo_ids``), by the fallback: K by BIC, ε a fraction of the data's rate,
    ``P = I`` and joint gating. Without ``demo_ids``, ordered pairs are split by
    :func:`~handover_drake.ds.demonstrations.inferred_demonstrations`, which refuses
    (DataError: pass ``demo_ids``) when it cannot be sure. Returns the selection record
    (``info["selection"]``)."""
    searched = [k for k in HYPERPARAMETERS if settings[k] == "auto"]
    if not searched:
        return {"searched": [], **settings}
    ordered = True
    if demo_ids is None:
        ordered = is_trajectory_ordered(X)
        demo_ids = inferred_demonstrations(X, Y) if ordered else np.zeros(len(X), int)
    long_enough = [sl for sl in demonstration_slices(demo_ids) if sl.stop - sl.start >= 5]
    labels = demo_ids if groups is None else np.asarray(groups)
    n_groups = len({labels[sl.start] for sl in long_enough}) if ordered else 0
    if n_groups >= 2:
        selection = select_hyperparameters(
            X, Y, demo_ids=demo_ids, groups=groups, target_velocity=target_velocity,
            sample_time=sample_time, seed=seed, solver=sdp_solver, options=options,
            verbose=verbose, **settings)
        selection["searched"] = searched
        return selection
    K, bics = settings["n_components"], None
    if K == "auto":
        K, bics = select_n_components(X, Y, options.component_candidates or BIC_COMPONENTS,
                                      seed, options.reg_covar)
    epsilon = settings["epsilon"]
    selection = {
        "searched": searched, "fallback": "fewer than 2 demonstrations (of at least 5 "
        f"pairs) to hold out: K by BIC, epsilon = {FALLBACK_EPSILON_FRACTION:g} x data rate, "
        "identity metric, joint gating",
        "n_components": K,
        "epsilon": FALLBACK_EPSILON_FRACTION * data_rate(X, Y) if epsilon == "auto" else epsilon,
        "metric": "identity" if settings["metric"] == "auto" else settings["metric"],
        "gating": "joint" if settings["gating"] == "auto" else settings["gating"],
    }
    if bics is not None:
        selection["bic"] = {str(k): v for k, v in bics.items()}
    return selection


def fit_with_hyperparameters(X, Y, K: int, epsilon: float, metric: str, gating: str, method,
                             solver, sdp_solver, seed, options: FitOptions):
    """The model for given K, ε, metric and gating: EM (at most ``options.max_em_samples``
    pairs, evenly spaced), the metric program if ``metric="learned"``, the gains' SDP and,
    for ``method="seds"``, SEDS from it; completed joint Gaussians. Returns ``(model,
    info)`` (the model not yet certified)."""
    d = X.shape[1]
    t_em = time.perf_counter()
    em_idx = evenly_spaced_indices(len(X), options.max_em_samples)
    priors, mu, cov = fit_gating(X[em_idx], Y[em_idx], K, gating, seed=seed,
                                 reg_covar=options.reg_covar)
    info: dict = {"em_time": time.perf_counter() - t_em}
    P = None
    if metric == "learned":
        P, info["metric_program"] = estimate_lyapunov_metric(
            X, Y, mirror_symmetric=options.mirror_symmetric_for(d), solver=sdp_solver)
    h = GMRDynamicalSystem(priors, mu, cov, np.zeros((K, d, d))).responsibilities(X)
    gains, sdp_report = solve_gains_sdp(
        h, X, Y, epsilon=epsilon, solver=sdp_solver, ridge=options.ridge,
        solver_options=options.solver_options if method == "sdp" else None, metric=P,
    )
    info["sdp"] = sdp_report
    if method == "sdp":
        info.update(solver=sdp_report["solver"], setup_time=sdp_report["setup_time"],
                    solve_time=sdp_report["solve_time"])
    else:
        if P is not None:
            raise SolverError("method='seds' supports metric='identity' only (its gain "
                              "parametrisation is in P = I); pass metric='identity'")
        priors, mu, cov, gains, seds_report = solve_seds(
            GMRDynamicalSystem(priors, mu, cov, gains, metric=P), X, Y, epsilon=epsilon,
            solver=solver, reg_covar=options.reg_covar, max_iterations=options.max_iterations,
            solver_options=options.solver_options,
        )
        info.update(solver=seds_report["solver"],
                    setup_time=sdp_report["setup_time"] + seds_report["setup_time"],
                    solve_time=sdp_report["solve_time"] + seds_report["solve_time"],
                    seds=seds_report)
    model = complete_joint_gaussian(priors, mu, cov, gains, X, Y, floor=options.reg_covar,
                                    metric=P)
    return model, info


def fit_stable_ds(
    X,
    Y,
    n_components="auto",
    method: str = "sdp",
    solver: str | None = None,
    seed=0,
    epsilon="auto",
    *,
    metric: str = "auto",
    gating: str = "auto",
    demo_ids=None,
    groups=None,
    target_velocity=None,
    sample_time=None,
    options: FitOptions | None = None,
    verbose: bool = False,
    **misplaced,
) -> GMRDynamicalSystem:
    """Learn a globally asymptotically stable GMR DS (Theorem 1) from pairs ``(ξ_n, V_n)``.

    Parameters
    ----------
    X, Y : (N, d) states ξ and velocities V (d = 2, 3, 6, ...); ξ* = 0 is the attractor.
    n_components : K, or ``"auto"`` (default): chosen with ε, the metric and the gating by
        validation on held-out demonstrations
        (:func:`~handover_drake.ds.selection.select_hyperparameters`).
    method : ``"sdp"``, stable GMR (EM + SDP gains): the gains by one SDP on the EM
        ξ-mixture; or ``"seds"``, SEDS: all parameters by a nonlinear program, warm-started
        from ``sdp``.
    solver : Drake solver name. ``sdp``: ``"Clarabel"`` (default), ``"SCS"`` or, for small
        programs only (linear costs: an epigraph form), ``"CSDP"``; ``seds``:
        ``"SNOPT"`` (default) or ``"IPOPT"``; the sdp stage of ``seds`` uses
        ``options.sdp_solver``.
    seed : seed of the EM initialisation (everything else is deterministic).
    epsilon : required margin, a contraction rate in 1/s: every ``A^kᵀP + PA^k ⪯ -2εP``;
        ``"auto"`` (default) picks it by validation among fractions of the data's rate
        (:func:`~handover_drake.ds.demonstrations.data_rate`).
    metric : ``"identity"`` (``P = I``: Theorem 1's W), ``"learned"``
        (:func:`~handover_drake.ds.lyapunov_metric.estimate_lyapunov_metric`, then the
        gains with P fixed) or ``"auto"`` (default: the one that validates better).
    gating : ``"joint"`` (responsibilities from EM on ``[ξ; V]``), ``"state"`` (EM on ``ξ``
        alone), ``"direction"`` (EM on ξ with the motion's direction) or ``"auto"``
        (default: validation between joint and state; joint for a 6-D pose state, whose
        state-only clusters mix approach directions through the same positions).
    demo_ids, groups : labels per pair of the demonstrations and of the groups the
        validation holds out whole (e.g. participant pairs; default: each demonstration).
    target_velocity : (N, d) the target's velocity per pair, for a moving target: the
        validation rolls out ``ξ̇ = f̂(ξ) - u``.
    sample_time : the pairs' sample time in s (default: estimated from the data).
    options : :class:`~handover_drake.ds.options.FitOptions`: the covariance floor, the
        SDP's ridge, solver options, and the validation's candidates and sizes.
    verbose : show the validation's progress (a tqdm bar on stderr, with the candidate
        being scored).

    Without ``demo_ids`` the demonstrations are inferred from the stacked pairs
    (:func:`~handover_drake.ds.demonstrations.infer_demonstrations`); when the result
    cannot be trusted (fragments, too many segments) ``"auto"`` is refused with a
    DataError that says to pass ``demo_ids``. If the pairs form fewer than 2
    demonstrations of at least 5 pairs, or (without ``demo_ids``) are not ordered as
    trajectories (:func:`~handover_drake.ds.demonstrations.is_trajectory_ordered`) -
    nothing to hold out - ``"auto"`` falls back to K by BIC, ``ε = 0.15 · data_rate``,
    ``P = I`` and joint gating, and says so in ``info["selection"]``.

    Returns a model with ``b^k = 0``, ``stability_margin() ≤ -ε`` in its metric (checked
    again by :func:`~handover_drake.ds.stability.check_certificate`), and a complete
    joint Gaussian per component; ``model.info`` has the objective (eq. 11), the velocity
    RMSE ``sqrt(mean ‖f̂(ξ) - V‖²)``, the times, the solver and the selection with its
    validation scores.
    """
    t0 = time.perf_counter()
    if misplaced:
        _refuse_misplaced_options(misplaced)
    options = options or FitOptions()
    check_settings(n_components, method, epsilon, metric, gating)
    sdp_solver = options.sdp_solver if options.sdp_solver is not None else (
        solver if method == "sdp" else None)
    X, Y = check_training_data(X, Y)
    d = X.shape[1]
    # Validate the solver names before the (slower) EM.
    make_solver(sdp_solver, "Clarabel")
    if method == "seds":
        make_solver(solver, "SNOPT")
    if not isinstance(n_components, str):
        check_training_data(X, Y, int(n_components))
    settings = {"n_components": n_components if isinstance(n_components, str)
                else int(n_components),
                "epsilon": epsilon if isinstance(epsilon, str) else float(epsilon),
                "metric": metric, "gating": gating}
    selection = choose_hyperparameters(
        X, Y, default_settings(settings, method, d), seed, sdp_solver, options,
        demo_ids=demo_ids, groups=groups, target_velocity=target_velocity,
        sample_time=sample_time, verbose=verbose)
    K, epsilon = int(selection["n_components"]), float(selection["epsilon"])
    metric, gating = selection["metric"], selection["gating"]
    check_settings(K, method, epsilon, metric, gating)  # what was chosen, too
    X, Y = check_training_data(X, Y, K)
    model, fit_info = fit_with_hyperparameters(X, Y, K, epsilon, metric, gating, method,
                                               solver, sdp_solver, seed, options)
    margin = model.stability_margin()
    cert = check_certificate(model.gains, model.metric, epsilon, model.offsets)
    if not meets_margin(margin, epsilon) or not cert["passed"]:
        raise SolverError(  # a safety net: both solvers' results are verified above
            f"the learned model is not certified stable (margin {margin:.3g}, independent "
            f"check {cert['margin']:.3g}); not returned"
        )
    info = {"method": method, "method_name": METHOD_NAMES[method], "n_components": K,
            "epsilon": epsilon, "metric": metric, "gating": gating,
            "seed": seed_integer(seed), "certified": True, **fit_info,
            "selection": selection, "certificate": cert}
    info.update(fit_report(model, X, Y))
    info["total_time"] = time.perf_counter() - t0
    model.info = info
    return model


def _refuse_misplaced_options(misplaced: dict):
    """One clear error for keywords that are not arguments of :func:`fit_stable_ds`."""
    names = sorted(misplaced)
    options = [n for n in names if n in FIT_OPTION_NAMES]
    if options:
        given = ", ".join(f"{n}={misplaced[n]!r}" for n in options)
        raise SolverError(f"{', '.join(options)} is an option: pass "
                          f"options=FitOptions({given}) to fit_stable_ds")
    raise SolverError(f"unknown option(s) {names} for fit_stable_ds; its options are the "
                      "fields of FitOptions")
