"""Learning a globally stable GMR dynamical system (section 2.2, eq. 11).

Three learners, scikit-learn style (``X``, ``Y`` of shape ``(n_samples, d)``):

* :func:`fit_unconstrained_gmr` - plain GMR of an EM mixture over ``[ξ; V]``, with offsets
  ``b^k``: the accuracy reference, *not* certified stable.
* :func:`fit_stable_ds` with ``method="sdp"`` (default), **stable GMR (EM + SDP gains)** -
  keep the ξ-mixture of EM (on ``[ξ; V]``, ``gating="joint"``, or on ``ξ``,
  ``gating="state"``), learn all gains ``A^k`` on the objective of eq. 11 under
  ``A^kᵀP + PA^k ⪯ -2εP`` as ONE convex ``MathematicalProgram`` (a quadratic cost built
  from sufficient statistics, one positive-semidefinite constraint per component), with
  ``P = I`` or a Lyapunov metric learned first (:func:`estimate_lyapunov_metric`).
* :func:`fit_stable_ds` with ``method="seds"``, **SEDS** - the paper's full SEDS: priors,
  means, covariances and gains optimised together on eq. 11 with a nonlinear solver
  (SNOPT or IPOPT), started from the ``sdp`` solution and never returning a worse
  objective (``P = I``).

By default K, ε (a contraction rate in 1/s), the metric and the gating are chosen by
validation on held-out demonstrations (:func:`select_hyperparameters`). Every returned
model is verified after solving: ``b^k = 0`` and ``stability_margin() ≤ -ε`` in its
metric, checked again by an independent eigenvalue test
(:func:`~handover_drake.ds.stability.check_certificate`); a model that fails this is
never returned.
"""

from __future__ import annotations

import time
import warnings
from itertools import pairwise

import dtw as dtw_python
import numpy as np
import pydrake.solvers
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.solvers import MathematicalProgram, SolverOptions
from threadpoolctl import threadpool_limits

from handover_drake import geometry
from handover_drake.ds.gmr import (
    LOG_2PI,
    LOG_WEIGHT_FLOOR,
    GMRDynamicalSystem,
    one_blas_thread,
)
from handover_drake.ds.stability import check_certificate, stability_margin
from handover_drake.errors import DataError, SolverError

#: Candidate numbers of components for ``n_components="auto"`` (validation; the range is
#: extended when the best is its largest).
AUTO_COMPONENTS = (3, 5, 8, 12)

#: Candidate numbers of components of :func:`select_n_components` (BIC).
BIC_COMPONENTS = (1, 2, 3, 4, 5, 6, 8)

#: Largest K the extension of the ``auto`` range goes to.
MAX_AUTO_COMPONENTS = 40

#: ``epsilon="auto"`` candidates as fractions of the data's own rate ‖V‖/‖ξ‖ (1/s).
AUTO_EPSILON_FRACTIONS = (0.01, 0.03, 0.1, 0.3, 0.6)

#: The extension of the ε range stops at this multiple of the data's rate.
MAX_EPSILON_RATE = 4.0

#: Responsibility models (``gating``) and Lyapunov metrics (``metric``).
GATINGS = ("joint", "state", "direction")

#: The gatings ``gating="auto"`` chooses among.
AUTO_GATINGS = ("joint", "state")
METRICS = ("identity", "learned")

#: The final EM of ``fit_stable_ds`` runs on at most this many pairs (evenly spaced; the
#: gains are fitted on all of them), with the same batched EM as the validation, so that
#: the validated settings apply to the mixture they were validated with.
MAX_EM_SAMPLES = 3000

#: Largest condition number of a learned metric P.
MAX_METRIC_CONDITION = 100.0

#: Largest number of gain entries K·d² sent to CSDP (epigraph form; d = 6, K = 2 takes 5 s).
CSDP_MAX_UNKNOWNS = 40

#: Relative slack by which the solved margin may miss -ε before a re-solve.
_MARGIN_RTOL = 1e-9

#: The learners' honest names (README, summaries, figures, report).
METHOD_NAMES = {
    "sdp": "stable GMR (EM + SDP gains)",
    "seds": "SEDS",
    "gmr": "unconstrained GMR",
}

_SOLVER_CLASSES = {
    "clarabel": "ClarabelSolver",
    "scs": "ScsSolver",
    "csdp": "CsdpSolver",
    "mosek": "MosekSolver",
    "gurobi": "GurobiSolver",
    "snopt": "SnoptSolver",
    "ipopt": "IpoptSolver",
    "nlopt": "NloptSolver",
    "osqp": "OsqpSolver",
    "clp": "ClpSolver",
}


# ---------------------------------------------------------------------------
# Input checks and solvers
# ---------------------------------------------------------------------------


def check_training_data(X, Y, n_components: int | None = None):
    """Return ``X``, ``Y`` as finite float arrays of one shape ``(N, d)``; raise DataError."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 2 or Y.ndim != 2 or X.shape != Y.shape:
        raise DataError(
            f"X (states ξ) and Y (velocities V) must both have shape (N, d); got {X.shape} "
            f"and {Y.shape}. Pass one row per sample."
        )
    N, d = X.shape
    if d < 1:
        raise DataError("the state dimension d must be at least 1")
    for name, a in (("X (states)", X), ("Y (velocities)", Y)):
        bad = ~np.isfinite(a)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise DataError(
                f"{name} contains NaN or inf at sample {i}, column {j}; remove or repair "
                "those samples before training"
            )
    if n_components is not None:
        need = min_samples(n_components, d)
        if N < need:
            raise DataError(
                f"{N} samples are too few for {n_components} Gaussian components in "
                f"{d}-D (need at least {need}); give more samples or use fewer components"
            )
    return X, Y


def min_samples(n_components: int, dim: int) -> int:
    """Fewest samples accepted for K components in d dimensions: 2 K (2d + 1)."""
    return 2 * int(n_components) * (2 * int(dim) + 1)


def make_solver(name: str | None, default: str = "Clarabel"):
    """A Drake solver by name (``"Clarabel"``, ``"SCS"``, ``"CSDP"``, ``"SNOPT"``, ...).

    Raises :class:`SolverError` for an unknown name or a solver that is not
    available or not enabled here (e.g. Mosek without a licence).
    """
    name = default if name is None else str(name)
    key = name.strip().lower()
    if key not in _SOLVER_CLASSES:
        raise SolverError(
            f"unknown solver {name!r}; choose one of "
            f"{', '.join(sorted(c[:-6] for c in _SOLVER_CLASSES.values()))}"
        )
    cls = getattr(pydrake.solvers, _SOLVER_CLASSES[key])
    solver = cls()
    if not solver.available():
        raise SolverError(
            f"solver {name} is not compiled into this Drake build; use Clarabel or SCS "
            "(sdp) or SNOPT or IPOPT (seds)"
        )
    if not solver.enabled():
        raise SolverError(
            f"solver {name} is compiled in but not enabled here (it needs a licence, e.g. "
            "MOSEKLM_LICENSE_FILE for Mosek); use Clarabel or SCS (sdp) or SNOPT or IPOPT (seds)"
        )
    return solver


def _check_solver_fits(solver, prog, method: str, suggestion: str):
    if not solver.AreProgramAttributesSatisfied(prog):
        why = solver.ExplainUnsatisfiedProgramAttributes(prog).strip().replace("\n", " ")
        raise SolverError(
            f"solver {solver.solver_id().name()} cannot solve the {method} program ({why}); "
            f"use {suggestion}"
        )


# ---------------------------------------------------------------------------
# EM initialisation (scikit-learn)
# ---------------------------------------------------------------------------


def fit_joint_gmm(X, Y, n_components: int, seed=0, reg_covar: float = 1e-6, max_iter=200):
    """EM on the joint data ``[ξ; V]`` (full covariances, floor ``reg_covar``).

    Returns the fitted :class:`sklearn.mixture.GaussianMixture`.
    """
    # lazy import: scikit-learn takes ~1.5 s to import and only fitting needs it
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    Z = np.concatenate([X, Y], axis=1)
    gmm = GaussianMixture(
        n_components=int(n_components),
        covariance_type="full",
        reg_covar=reg_covar,
        max_iter=max_iter,
        n_init=1,
        init_params="kmeans",
        random_state=np.random.RandomState(_seed_int(seed)),
    )
    try:
        # One BLAS thread: on a small busy machine threaded BLAS makes EM ~10x slower.
        with warnings.catch_warnings(), threadpool_limits(limits=1):
            warnings.simplefilter("ignore", ConvergenceWarning)
            gmm.fit(Z)
    except ValueError as exc:
        raise DataError(
            f"EM for {n_components} components failed ({exc}); use fewer components, more "
            "samples, or raise reg_covar"
        ) from None
    return gmm


def _seed_int(seed) -> int:
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**31 - 1))
    return int(seed) % (2**32)


def select_n_components(X, Y, candidates=BIC_COMPONENTS, seed=0, reg_covar=1e-6):
    """Pick K by the BIC of the joint EM mixture over ``candidates``; returns (K, {K: BIC})."""
    X, Y = check_training_data(X, Y)
    N, d = X.shape
    usable = [int(k) for k in candidates if min_samples(k, d) <= N]
    if not usable:
        raise DataError(
            f"{N} samples are too few for any of the candidate K {tuple(candidates)} in {d}-D; "
            "give more samples"
        )
    Z = np.concatenate([X, Y], axis=1)
    bics = {}
    for k in usable:
        bics[k] = float(fit_joint_gmm(X, Y, k, seed=seed, reg_covar=reg_covar).bic(Z))
    return min(bics, key=bics.get), bics


def _marginal(gmm, d):
    priors = np.asarray(gmm.weights_, float)
    priors = priors / priors.sum()
    return priors, gmm.means_[:, :d].copy(), gmm.covariances_[:, :d, :d].copy()


def _resolve_components(X, Y, n_components, seed, reg_covar, kw):
    info = {}
    if isinstance(n_components, str):
        if n_components != "auto":
            raise DataError(f"n_components must be an integer or 'auto'; got {n_components!r}")
        k, bics = select_n_components(
            X, Y, kw.pop("components_range", BIC_COMPONENTS), seed, reg_covar
        )
        info["bic"] = {str(key): val for key, val in bics.items()}
        return k, info
    if int(n_components) != n_components or n_components < 1:
        raise DataError(f"n_components must be a positive integer or 'auto'; got {n_components}")
    return int(n_components), info


def fit_unconstrained_gmr(X, Y, n_components, seed=0, reg_covar: float = 1e-6):
    """Plain GMR (eq. 4 with ``A^k = Σ_Vξ Σ_ξ⁻¹``, ``b^k = μ_V - A^k μ_ξ``) of a joint EM mixture.

    The accuracy reference: the same EM mixture as the stable learners, without any
    stability constraint. The result is *not* certified (``info["certified"] = False``).
    """
    t0 = time.perf_counter()
    X, Y = check_training_data(X, Y)
    K, info = _resolve_components(X, Y, n_components, seed, reg_covar, {})
    X, Y = check_training_data(X, Y, K)
    d = X.shape[1]
    gmm = fit_joint_gmm(X, Y, K, seed=seed, reg_covar=reg_covar)
    priors, mu, cov = _marginal(gmm, d)
    mu_v = gmm.means_[:, d:]
    cross = gmm.covariances_[:, d:, :d]
    gains = np.linalg.solve(cov, np.swapaxes(cross, 1, 2)).transpose(0, 2, 1)
    offsets = mu_v - np.einsum("kij,kj->ki", gains, mu)
    model = GMRDynamicalSystem(
        priors,
        mu,
        cov,
        gains,
        offsets,
        velocity_means=mu_v,
        cross_covariances=cross,
        velocity_covariances=gmm.covariances_[:, d:, d:],
    )
    info.update(
        method="gmr",
        solver=None,
        certified=False,
        n_components=K,
        seed=_seed_int(seed),
        em_time=time.perf_counter() - t0,
    )
    info.update(_fit_report(model, X, Y))
    model.info = info
    return model


# ---------------------------------------------------------------------------
# Objective (eq. 11) and completion of the joint Gaussian
# ---------------------------------------------------------------------------


def seds_objective(model, X, Y) -> float:
    """``J = 1/(2N) Σ_n ‖f̂(ξ_n) - V_n‖²`` (eq. 11)."""
    r = model.predict(X) - np.asarray(Y, float)
    return float(0.5 * np.mean(np.sum(r * r, axis=1)))


def _fit_report(model, X, Y) -> dict:
    J = seds_objective(model, X, Y)
    return {
        "objective": J,
        "rmse": float(np.sqrt(2.0 * J)),
        "stability_margin": model.stability_margin(),
        "n_samples": int(X.shape[0]),
        "dim": int(X.shape[1]),
    }


def complete_joint_gaussian(priors, means, covariances, gains, X, Y, floor: float = 1e-6,
                            metric=None):
    """A stable model whose joint Gaussians ``[ξ; V]`` are a valid SEDS mixture.

    ``μ_V^k = A^k μ_ξ^k`` (so ``b^k = 0``), ``Σ_Vξ^k = A^k Σ_ξ^k`` and
    ``Σ_V^k = A^k Σ_ξ^k A^kᵀ + R^k`` with ``R^k`` the responsibility-weighted
    covariance of the residuals plus ``floor I`` (positive definite, so every joint
    covariance is positive definite and GMR gives back exactly ``A^k`` and ``b^k = 0``).
    """
    d = means.shape[1]
    tmp = GMRDynamicalSystem(priors, means, covariances, gains)
    h = tmp.responsibilities(X)
    r = tmp.predict(X) - Y
    w = h.sum(axis=0) + 1e-300
    R = np.einsum("nk,ni,nj->kij", h, r, r) / w[:, None, None]
    R = 0.5 * (R + np.swapaxes(R, 1, 2)) + floor * np.eye(d)
    AS = gains @ covariances
    return GMRDynamicalSystem(
        priors,
        means,
        covariances,
        gains,
        velocity_means=np.einsum("kij,kj->ki", gains, means),
        cross_covariances=AS,
        velocity_covariances=AS @ np.swapaxes(gains, 1, 2) + R,
        metric=metric,
    )


# ---------------------------------------------------------------------------
# method="sdp": the gains by one SDP
# ---------------------------------------------------------------------------


def sufficient_statistics(h, X, Y):
    """``G = ZᵀZ``, ``C = ZᵀY``, ``c = Σ‖V‖²`` with ``z_n = kron(h_n, ξ_n)``.

    With ``a_i`` the i-th rows of all gains side by side, ``f̂_i(ξ_n) = z_nᵀ a_i``
    and eq. 11 is ``J = 1/(2N) Σ_i (a_iᵀ G a_i - 2 a_iᵀ C_i + c_i)``: the program's
    size does not depend on N.
    """
    N, d = X.shape
    K = h.shape[1]
    Z = (h[:, :, None] * X[:, None, :]).reshape(N, K * d)
    return Z.T @ Z, Z.T @ Y, float(np.sum(Y * Y))


def solve_gains_sdp(
    h, X, Y, epsilon=1e-3, solver=None, ridge=1e-9, solver_options=None, max_resolves=3,
    metric=None,
):
    """Gains ``A^k`` minimising eq. 11 for fixed responsibilities ``h`` (N, K).

    ONE :class:`MathematicalProgram`: a convex quadratic cost from
    :func:`sufficient_statistics` and one linear matrix inequality
    ``-(A^kᵀP + PA^k) - 2ε'P ⪰ 0`` per component (ε' slightly above ε; ``P`` the fixed
    Lyapunov ``metric``, default ``I``: ``-(A^k + A^kᵀ) - 2ε'I ⪰ 0``). The returned gains
    are verified to have a margin (:func:`~handover_drake.ds.stability.stability_margin`
    in ``P``) of at most ``-ε``; a solver
    that misses it gets up to ``max_resolves`` tighter re-solves, then
    :class:`SolverError`. The program is always feasible (``A^k = -2εI``), so a failure
    is numerical (``A^k = -2εI`` is feasible for every ``P``). Returns ``(gains (K, d, d),
    report dict)``; its ``setup_time`` includes the sufficient statistics.
    """
    t0 = time.perf_counter()
    N, d = X.shape
    K = h.shape[1]
    with one_blas_thread():  # small products: BLAS threads only cost time here
        G, C, c = sufficient_statistics(h, X, Y)
    scale = max(np.trace(G) / (K * d), 1e-300)
    H = G / N + (ridge * scale / N) * np.eye(K * d)
    solver_obj = make_solver(solver, "Clarabel")
    solver_name = solver_obj.solver_id().name()
    options = SolverOptions()
    if solver_name == "SCS":
        options.SetOption(solver_obj.solver_id(), "eps_abs", 1e-7)
        options.SetOption(solver_obj.solver_id(), "eps_rel", 1e-7)
        options.SetOption(solver_obj.solver_id(), "max_iters", 200_000)
    for key, value in (solver_options or {}).items():
        options.SetOption(solver_obj.solver_id(), key, value)

    # CSDP takes linear costs only: then eq. 11 goes into an epigraph (one LMI per row),
    # which CSDP solves slowly: only small programs are sent to it.
    linear_cost_only = solver_name == "CSDP"
    if linear_cost_only and K * d * d > CSDP_MAX_UNKNOWNS:
        raise SolverError(
            f"CSDP accepts only linear costs; the epigraph form of eq. 11 it needs is too slow "
            f"for K·d² = {K * d * d} unknown gain entries (at most {CSDP_MAX_UNKNOWNS}, e.g. "
            "d = 2 with K ≤ 10); use solver='Clarabel' (default) or 'SCS'"
        )
    P = np.eye(d) if metric is None else 0.5 * (np.asarray(metric, float) + np.asarray(metric).T)
    eps_solve = epsilon * (1.0 + 1e-4) + 1e-12
    statistics_time = time.perf_counter() - t0
    setup_time, solve_time = statistics_time, 0.0
    for attempt in range(max_resolves + 1):
        t_setup = time.perf_counter()
        prog = MathematicalProgram()
        a = prog.NewContinuousVariables(d, K * d, "a")  # a[i, k d + j] = A^k[i, j]
        if linear_cost_only:
            _add_epigraph_cost(prog, a, H, C / N, c / (2 * N))
        else:
            prog.AddQuadraticCost(
                np.kron(np.eye(d), H), -(C.T / N).reshape(-1), c / (2 * N), a.reshape(-1), True
            )
        # -(A^kᵀP + PA^k) - 2ε'P = F0 + Σ_ij A_ij F_ij with F_ij = -(e_j P_iᵀ + P_i e_jᵀ).
        F0 = -2.0 * eps_solve * P
        Fs = []
        for i in range(d):
            for j in range(d):
                E = np.zeros((d, d))
                E[j, :] -= P[i]
                E[:, j] -= P[i]
                Fs.append(E)
        for k in range(K):
            A_k = a[:, k * d : (k + 1) * d].reshape(-1)
            prog.AddLinearMatrixInequalityConstraint([F0, *Fs], A_k)
        if attempt == 0:
            _check_solver_fits(
                solver_obj, prog, "sdp", "Clarabel (default), SCS or CSDP for method='sdp'"
            )
        t_solve = time.perf_counter()
        setup_time += t_solve - t_setup
        result = solver_obj.Solve(prog, None, options)
        solve_time += time.perf_counter() - t_solve
        if not result.is_success():
            raise SolverError(
                f"{solver_name} failed on the sdp program ({result.get_solution_result()}); "
                "check the data for duplicated or degenerate samples, or try another solver "
                "(solver='SCS' or 'Clarabel')"
            )
        av = result.GetSolution(a)
        gains = np.stack([av[:, k * d : (k + 1) * d] for k in range(K)])
        if not np.all(np.isfinite(gains)):
            raise SolverError(f"{solver_name} returned non-finite gains; try another solver")
        margin = stability_margin(gains, P)
        if margin <= -epsilon * (1.0 - _MARGIN_RTOL):
            break
        # Missed the certificate: tighten the constraint by (twice) the violation.
        eps_solve += 2.0 * (margin + epsilon) + 1e-9
    else:
        raise SolverError(
            f"{solver_name} did not certify the stability margin after {max_resolves} "
            f"re-solves (margin {margin:.3g} > -ε = {-epsilon:.3g}); use "
            "solver='Clarabel', or a larger epsilon"
        )
    report = {
        "solver": solver_name,
        "solver_status": str(result.get_solution_result()),
        "setup_time": setup_time,
        "solve_time": solve_time,
        "resolves": attempt,
        "statistics_time": statistics_time,
    }
    return gains, report


def _add_epigraph_cost(prog, a, H, B, c0):
    """eq. 11 as a linear cost for solvers without quadratic costs (CSDP).

    Per output row i, ``½ a_iᵀ H a_i - a_iᵀ B_i = ½ ‖Lᵀ a_i - r_i‖² - ½ ‖r_i‖²`` with
    ``H = L Lᵀ`` and ``r_i = L⁻¹ B_i``; minimise ``½ Σ t_i`` subject to the Schur-complement
    LMI ``[[t_i, zᵀ], [z, I]] ⪰ 0``, ``z = Lᵀ a_i - r_i`` (i.e. ``t_i ≥ ‖z‖²``).
    """
    d, n = a.shape
    L = np.linalg.cholesky(H)
    M = L.T
    R = np.linalg.solve(L, B)  # column i is r_i
    t = prog.NewContinuousVariables(d, "t")
    for i in range(d):
        F0 = np.zeros((n + 1, n + 1))
        F0[0, 1:] = F0[1:, 0] = -R[:, i]
        F0[1:, 1:] = np.eye(n)
        Ft = np.zeros((n + 1, n + 1))
        Ft[0, 0] = 1.0
        Fa = []
        for m in range(n):
            F = np.zeros((n + 1, n + 1))
            F[0, 1:] = F[1:, 0] = M[:, m]
            Fa.append(F)
        prog.AddLinearMatrixInequalityConstraint([F0, Ft, *Fa], np.concatenate([[t[i]], a[i]]))
    prog.AddLinearCost(0.5 * np.ones(d), c0 - 0.5 * float(np.sum(R * R)), t)


# ---------------------------------------------------------------------------
# method="seds": all parameters by a nonlinear program
# ---------------------------------------------------------------------------


class SedsParametrization:
    """The SEDS unknowns as one vector θ, every constraint built in (section 2.2).

    Per component: prior logits ``w`` (``π = softmax(w)``: ``0 < π ≤ 1``, ``Σπ = 1``),
    means ``μ_ξ``, the lower-triangular Cholesky factor ``L`` of ``Σ_ξ = L Lᵀ`` (diagonal
    bounded below: ``Σ_ξ ≻ 0``), and the gains ``A = S - Sᵀ - P Pᵀ - εI`` with ``S``
    strictly upper and ``P`` lower triangular, so ``(A + Aᵀ)/2 = -P Pᵀ - εI ⪯ -εI``
    (condition 6); ``b = 0`` (condition 5) by construction.
    """

    def __init__(self, n_components: int, dim: int, epsilon: float):
        self.K, self.d, self.eps = int(n_components), int(dim), float(epsilon)
        d = self.d
        self.tril = np.tril_indices(d)
        self.triu1 = np.triu_indices(d, 1)
        self.n_tril = len(self.tril[0])
        self.n_triu = len(self.triu1[0])
        self.sizes = [1, d, self.n_tril, self.n_triu, self.n_tril]
        self.per = sum(self.sizes)
        self.size = self.K * self.per
        self.diag_positions = np.array(
            [i for i, (r, c) in enumerate(zip(*self.tril, strict=True)) if r == c]
        )

    def _split(self, theta):
        t = np.asarray(theta, float).reshape(self.K, self.per)
        out, s = [], 0
        for n in self.sizes:
            out.append(t[:, s : s + n])
            s += n
        return out

    def unpack(self, theta):
        """``(priors, means, L, S, P, gains)`` from θ."""
        K, d = self.K, self.d
        w, mu, lc, sc, pc = self._split(theta)
        w = w[:, 0]
        priors = np.exp(w - w.max())
        priors /= priors.sum()
        L = np.zeros((K, d, d))
        L[:, self.tril[0], self.tril[1]] = lc
        S = np.zeros((K, d, d))
        S[:, self.triu1[0], self.triu1[1]] = sc
        P = np.zeros((K, d, d))
        P[:, self.tril[0], self.tril[1]] = pc
        gains = S - np.swapaxes(S, 1, 2) - P @ np.swapaxes(P, 1, 2) - self.eps * np.eye(d)
        return priors, mu.copy(), L, S, P, gains

    def pack(self, priors, means, covariances, gains, jitter=1e-12):
        """θ of a model; gains must satisfy ``(A + Aᵀ)/2 ⪯ -εI``."""
        K, d = self.K, self.d
        L = np.linalg.cholesky(covariances)
        skew = 0.5 * (gains - np.swapaxes(gains, 1, 2))
        neg_sym = -0.5 * (gains + np.swapaxes(gains, 1, 2)) - self.eps * np.eye(d)
        P = np.empty((K, d, d))
        for k in range(K):
            lam, U = np.linalg.eigh(neg_sym[k])
            P[k] = np.linalg.cholesky(
                (U * np.maximum(lam, 0.0)) @ U.T + jitter * max(1.0, np.abs(lam).max()) * np.eye(d)
            )
        blocks = [
            np.log(np.asarray(priors, float))[:, None],
            np.asarray(means, float),
            L[:, self.tril[0], self.tril[1]],
            skew[:, self.triu1[0], self.triu1[1]],
            P[:, self.tril[0], self.tril[1]],
        ]
        return np.concatenate(blocks, axis=1).reshape(-1)

    def diagonal_indices(self) -> np.ndarray:
        """Indices in θ of the diagonal entries of every ``L``."""
        off = 1 + self.d
        return np.concatenate([k * self.per + off + self.diag_positions for k in range(self.K)])


class SedsObjective:
    """eq. 11 as a function of θ (:class:`SedsParametrization`), with its exact gradient."""

    def __init__(self, X, Y, param: SedsParametrization):
        self.X = np.asarray(X, float)
        self.Y = np.asarray(Y, float)
        self.param = param

    def value(self, theta) -> float:
        return self.value_and_gradient(theta, gradient=False)[0]

    def value_and_gradient(self, theta, gradient=True):
        X, Y, par = self.X, self.Y, self.param
        N, d = X.shape
        K = par.K
        priors, mu, L, _, P, A = par.unpack(theta)
        diag = np.diagonal(L, axis1=1, axis2=2)
        if np.any(diag <= 0.0):
            return np.inf, np.zeros(par.size)
        eye = np.eye(d)
        Linv = np.stack([np.linalg.solve(L[k], eye) for k in range(K)])
        logdet = 2.0 * np.log(diag).sum(axis=1)
        # Component-major layout (K, N, d): batched matrix products instead of einsum.
        delta = X[None, :, :] - mu[:, None, :]
        y = delta @ np.swapaxes(Linv, 1, 2)
        logits = (np.log(priors) - 0.5 * (d * LOG_2PI + logdet))[:, None] - 0.5 * np.sum(
            y * y, axis=2
        )
        logits = np.maximum(logits - logits.max(axis=0, keepdims=True), LOG_WEIGHT_FLOOR)
        h = np.exp(logits)
        h /= h.sum(axis=0, keepdims=True)  # (K, N)
        AX = X[None, :, :] @ np.swapaxes(A, 1, 2)  # (K, N, d): A^k ξ_n
        r = np.sum(h[:, :, None] * AX, axis=0) - Y
        J = 0.5 * np.sum(r * r) / N
        if not gradient:
            return J, None
        G_A = np.swapaxes(h[:, :, None] * r[None], 1, 2) @ X / N
        g = np.sum(AX * r[None], axis=2) / N  # dJ/dh
        u = h * (g - np.sum(h * g, axis=0, keepdims=True))  # dJ/d logits, (K, N)
        Sinv = np.swapaxes(Linv, 1, 2) @ Linv  # Σ⁻¹ = L⁻ᵀ L⁻¹
        U = u.sum(axis=1)
        ud = u[:, :, None] * delta
        g_mu = np.einsum("kij,kj->ki", Sinv, ud.sum(axis=1))
        M2 = np.swapaxes(ud, 1, 2) @ delta
        G_S = 0.5 * (Sinv @ M2 @ Sinv) - 0.5 * U[:, None, None] * Sinv
        g_L = 2.0 * G_S @ L
        g_skew = G_A - np.swapaxes(G_A, 1, 2)
        g_P = -(G_A + np.swapaxes(G_A, 1, 2)) @ P
        grad = np.concatenate(
            [
                U[:, None],
                g_mu,
                g_L[:, par.tril[0], par.tril[1]],
                g_skew[:, par.triu1[0], par.triu1[1]],
                g_P[:, par.tril[0], par.tril[1]],
            ],
            axis=1,
        ).reshape(-1)
        return J, grad


def solve_seds(
    start: GMRDynamicalSystem,
    X,
    Y,
    epsilon=1e-3,
    solver=None,
    reg_covar=1e-6,
    max_iterations=300,
    solver_options=None,
):
    """Full SEDS (eq. 11 under all its constraints) from ``start`` with SNOPT or IPOPT.

    Returns ``(priors, means, covariances, gains, report)`` - the start's parameters when the
    solver does not improve on them (never a worse objective than the start).
    """
    t0 = time.perf_counter()
    solver_obj = make_solver(solver, "SNOPT")
    name = solver_obj.solver_id().name()
    K, d = start.n_components, start.dim
    eps_param = epsilon * (1.0 + 1e-6)
    param = SedsParametrization(K, d, eps_param)
    objective = SedsObjective(X, Y, param)
    theta0 = param.pack(start.priors, start.means, start.covariances, start.gains)
    J_start = seds_objective(start, X, Y)

    def cost(theta):
        if theta.dtype == object:
            val = ExtractValue(theta).reshape(-1)
            D = ExtractGradient(theta)
            J, g = objective.value_and_gradient(val)
            return AutoDiffXd(J, g @ D)
        return objective.value(theta)

    prog = MathematicalProgram()
    theta = prog.NewContinuousVariables(param.size, "theta")
    prog.AddCost(cost, theta)
    diag = param.diagonal_indices()
    floor = np.sqrt(reg_covar)
    prog.AddBoundingBoxConstraint(floor, np.inf, theta[diag])
    prog.SetInitialGuess(theta, theta0)
    _check_solver_fits(solver_obj, prog, "seds", "SNOPT (default) or IPOPT for method='seds'")
    options = SolverOptions()
    sid = solver_obj.solver_id()
    if name == "SNOPT":
        options.SetOption(sid, "Major iterations limit", int(max_iterations))
        options.SetOption(sid, "Major optimality tolerance", 1e-6)
    elif name == "Ipopt":
        options.SetOption(sid, "max_iter", int(max_iterations))
        options.SetOption(sid, "hessian_approximation", "limited-memory")
        options.SetOption(sid, "print_level", 0)
        options.SetOption(sid, "tol", 1e-8)
    for key, value in (solver_options or {}).items():
        options.SetOption(sid, key, value)
    t_solve = time.perf_counter()
    with one_blas_thread():  # the objective's small batched products
        result = solver_obj.Solve(prog, theta0, options)
    solve_time = time.perf_counter() - t_solve
    status = str(result.get_solution_result())
    theta_opt = result.GetSolution(theta)
    report = {
        "solver": name,
        "solver_status": status,
        "setup_time": t_solve - t0,
        "solve_time": solve_time,
        "start_objective": J_start,
    }
    accepted = False
    if np.all(np.isfinite(theta_opt)):
        priors, mu, L, _, _, gains = param.unpack(theta_opt)
        cov = L @ np.swapaxes(L, 1, 2)
        try:
            cand = GMRDynamicalSystem(priors, mu, cov, gains)
            J_new = seds_objective(cand, X, Y)
            accepted = (
                bool(np.isfinite(J_new))
                and J_new < J_start
                and cand.stability_margin() <= -epsilon * (1.0 - _MARGIN_RTOL)
            )
        except Exception:  # a degenerate iterate: keep the start
            accepted = False
    report["improved"] = accepted
    if accepted:
        return priors, mu, cov, gains, report
    return start.priors, start.means, start.covariances, start.gains, report


# ---------------------------------------------------------------------------
# Responsibilities from the state only (gating="state")
# ---------------------------------------------------------------------------


def fit_state_gmm(X, n_components: int, seed=0, reg_covar: float = 1e-6, max_iter=200):
    """EM on the states ``ξ`` alone (full covariances): the gating of ``gating="state"``.

    The clusters then follow the positions of the demonstrations, not the joint
    ``[ξ; V]`` density. Returns the fitted :class:`sklearn.mixture.GaussianMixture`.
    """
    # lazy import: scikit-learn takes ~1.5 s to import and only fitting needs it
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    gmm = GaussianMixture(
        n_components=int(n_components), covariance_type="full", reg_covar=reg_covar,
        max_iter=max_iter, n_init=1, init_params="kmeans",
        random_state=np.random.RandomState(_seed_int(seed)),
    )
    try:
        with warnings.catch_warnings(), threadpool_limits(limits=1):
            warnings.simplefilter("ignore", ConvergenceWarning)
            gmm.fit(np.asarray(X, float))
    except ValueError as exc:
        raise DataError(
            f"EM for {n_components} components failed ({exc}); use fewer components, more "
            "samples, or raise reg_covar"
        ) from None
    return gmm


def gaussian_mixture_em(Z, n_components: int, seed=0, reg_covar: float = 1e-6,
                        max_iter: int = 100, tol: float = 1e-4, n_lloyd: int = 10):
    """EM for a full-covariance Gaussian mixture on ``Z`` (N, D), batched over components.

    Initialisation: k-means++ seeding (seeded) and ``n_lloyd`` Lloyd iterations; then EM
    until the mean log-likelihood improves by less than ``tol``. Covariances get
    ``reg_covar I`` added (as scikit-learn's ``reg_covar``). Deterministic for a seed; a
    numpy implementation whose every step is one batched operation over the K components
    (scikit-learn loops over them, which dominates at the sizes used here). Returns
    ``(weights (K,), means (K, D), covariances (K, D, D))``.
    """
    Z = np.asarray(Z, float)
    N, D = Z.shape
    K = int(n_components)
    if N < K:
        raise DataError(f"{N} samples are too few for {K} Gaussian components")
    rng = np.random.default_rng(_seed_int(seed))
    centers = np.empty((K, D))
    centers[0] = Z[rng.integers(N)]
    d2 = np.sum((Z - centers[0]) ** 2, axis=1)
    for k in range(1, K):
        tot = d2.sum()
        i = rng.choice(N, p=d2 / tot) if tot > 0 else rng.integers(N)
        centers[k] = Z[i]
        d2 = np.minimum(d2, np.sum((Z - centers[k]) ** 2, axis=1))
    zz = np.sum(Z * Z, axis=1)
    for _ in range(n_lloyd):
        dist = zz[:, None] - 2.0 * Z @ centers.T + np.sum(centers * centers, axis=1)[None]
        lab = np.argmin(dist, axis=1)
        for k in range(K):
            sel = lab == k
            if sel.any():
                centers[k] = Z[sel].mean(axis=0)
    resp = np.zeros((N, K))
    resp[np.arange(N), lab] = 1.0
    eye = np.eye(D)
    prev = -np.inf
    with one_blas_thread():
        for _ in range(max_iter):
            nk = resp.sum(axis=0) + 10.0 * np.finfo(float).eps
            weights = nk / N
            means = (resp.T @ Z) / nk[:, None]
            diff = Z[None, :, :] - means[:, None, :]  # (K, N, D)
            wd = diff * resp.T[:, :, None]
            cov = np.swapaxes(wd, 1, 2) @ diff / nk[:, None, None] + reg_covar * eye
            L = np.linalg.cholesky(cov)
            y = np.linalg.solve(L, np.swapaxes(diff, 1, 2))  # (K, D, N)
            logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
            logp = (np.log(weights) - 0.5 * (D * LOG_2PI + logdet))[:, None] - 0.5 * np.sum(
                y * y, axis=1)
            mx = logp.max(axis=0)
            lse = mx + np.log(np.exp(logp - mx).sum(axis=0))
            resp = np.exp(logp - lse).T
            ll = float(lse.mean())
            if ll - prev < tol:
                break
            prev = ll
        nk = resp.sum(axis=0) + 10.0 * np.finfo(float).eps
        means = (resp.T @ Z) / nk[:, None]
        diff = Z[None, :, :] - means[:, None, :]
        cov = np.swapaxes(diff * resp.T[:, :, None], 1, 2) @ diff / nk[:, None, None] \
            + reg_covar * eye
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    return nk / nk.sum(), means, cov


#: Weight of the direction features of ``gating="state"`` relative to the states' spread.
DIRECTION_WEIGHT = 1.0


def direction_features(X, Y, weight: float = DIRECTION_WEIGHT):
    """``[ξ, w · s · V/‖V‖]`` with ``s`` the states' RMS spread: positions and the direction
    of motion, so that one cluster does not mix opposite directions through the same place."""
    nv = np.linalg.norm(Y, axis=1, keepdims=True)
    spread = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    U = np.where(nv > 1e-12 * max(float(nv.max()), 1e-300), Y / np.maximum(nv, 1e-300), 0.0)
    return np.concatenate([X, weight * spread * U], axis=1)


def fit_gating(X, Y, n_components: int, gating: str = "joint", seed=0, reg_covar=1e-6):
    """The ξ-mixture ``(priors, means, covariances)`` whose responsibilities ``h^k(ξ)`` weight
    the gains: the ξ-marginal of EM on ``[ξ; V]`` (``"joint"``) or EM on ``ξ`` (``"state"``)."""
    d = X.shape[1]
    if gating == "joint":
        Z = np.concatenate([X, Y], axis=1)
    elif gating == "state":
        Z = X
    elif gating == "direction":
        Z = direction_features(X, Y)
    else:
        raise SolverError(f"gating must be one of {GATINGS}; got {gating!r}")
    try:
        w, mu, cov = gaussian_mixture_em(Z, n_components, seed=seed, reg_covar=reg_covar)
    except np.linalg.LinAlgError:
        raise DataError(
            f"EM for {n_components} components failed (a singular covariance); use fewer "
            "components, more samples, or raise reg_covar") from None
    return w, mu[:, :d].copy(), cov[:, :d, :d].copy()
    raise SolverError(f"gating must be one of {GATINGS}; got {gating!r}")


# ---------------------------------------------------------------------------
# A learned Lyapunov metric P (metric="learned")
# ---------------------------------------------------------------------------


def estimate_lyapunov_metric(
    X, Y, max_condition: float = MAX_METRIC_CONDITION, max_samples: int = 1500,
    mirror_symmetric: bool = False, solver=None, hinge_margin: float = 0.1,
):
    """A metric ``P`` in which the demonstrations decrease ``W = ½ ξᵀ P ξ`` (as LPV-DS does).

    One convex :class:`MathematicalProgram` on the position block ``P_p`` (the first
    ``min(d, 3)`` coordinates; for a pose state ``ξ = [p̂; e_o]`` the orientation block is
    the identity, see :func:`metric_for_state`):

        minimise Σ_n s_n   subject to  s_n ≥ 0,  s_n ≥ ξ̄_nᵀ P_p v̄_n + τ,
                                       tr P_p = m,  P_p ⪰ (m/κ) I

    with ``ξ̄_n = p̂_n/‖p̂_n‖`` and ``v̄_n = v_n/‖v_n‖`` (directions of the positions and of
    the linear velocities; samples at rest or at the attractor are left out), ``m`` the
    size of the block, ``κ`` = ``max_condition`` and ``τ`` = ``hinge_margin``: a hinge
    loss on every sample whose demonstrated velocity does not decrease ``W`` by at
    least ``τ`` (``P_p = I`` gives ``-1`` on a straight approach). With
    ``mirror_symmetric`` the x-row of ``P_p`` is held diagonal (``P_xy = P_xz = 0``), so
    that ``P`` commutes with the mirror map of Algorithm 1 and mirroring keeps the
    certificate (``M P M = P``). Returns ``(P (d, d), report)``.
    """
    X, Y = check_training_data(X, Y)
    d = X.shape[1]
    m = min(d, 3)
    xp, vp = X[:, :m], Y[:, :m]
    nx, nv = np.linalg.norm(xp, axis=1), np.linalg.norm(vp, axis=1)
    keep = (nx > 1e-2 * np.median(nx)) & (nv > 1e-2 * np.median(nv))
    idx = np.flatnonzero(keep)
    if idx.size > max_samples:  # evenly spaced: deterministic
        idx = idx[np.linspace(0, idx.size - 1, max_samples).round().astype(int)]
    xb = xp[idx] / nx[idx, None]
    vb = vp[idx] / nv[idx, None]
    t0 = time.perf_counter()
    prog = MathematicalProgram()
    Pp = prog.NewSymmetricContinuousVariables(m, "P")
    n = len(idx)
    s_var = prog.NewContinuousVariables(n, "s")
    prog.AddBoundingBoxConstraint(0.0, np.inf, s_var)
    # s_n - Σ_ij P_ij x_i v_j ≥ 1 as one linear constraint block.
    pairs = [(i, j) for i in range(m) for j in range(i, m)]
    coeff = np.stack(
        [xb[:, i] * vb[:, j] + (xb[:, j] * vb[:, i] if i != j else 0.0) for i, j in pairs], 1
    )
    p_vars = np.array([Pp[i, j] for i, j in pairs])
    prog.AddLinearConstraint(
        np.hstack([np.eye(n), -coeff]), np.full(n, float(hinge_margin)), np.full(n, np.inf),
        np.concatenate([s_var, p_vars]),
    )
    prog.AddLinearEqualityConstraint(np.ones((1, m)), [float(m)], np.diag(Pp))
    floor = m / float(max_condition)
    prog.AddPositiveSemidefiniteConstraint(
        np.array([[Pp[i, j] - (floor if i == j else 0.0) for j in range(m)] for i in range(m)]))
    if mirror_symmetric and m >= 2:
        for j in range(1, m):
            prog.AddBoundingBoxConstraint(0.0, 0.0, Pp[0, j])
    prog.AddLinearCost(np.ones(n) / max(n, 1), 0.0, s_var)
    solver_obj = make_solver(solver, "Clarabel")
    result = solver_obj.Solve(prog, None, None)
    if not result.is_success():
        raise SolverError(
            f"{solver_obj.solver_id().name()} failed on the metric program "
            f"({result.get_solution_result()}); use metric='identity'"
        )
    Pv = result.GetSolution(Pp)
    Pv = 0.5 * (Pv + Pv.T)
    lam = np.linalg.eigvalsh(Pv)
    if lam.min() <= 0.0 or not np.all(np.isfinite(Pv)):
        raise SolverError("the metric program returned a P that is not positive definite")
    P = metric_for_state(Pv, d)
    viol = xb @ Pv * vb
    report = {
        "solve_time": time.perf_counter() - t0,
        "n_samples": int(n),
        "max_condition": float(max_condition),
        "hinge_loss": float(result.get_optimal_cost()),
        "hinge_margin": float(hinge_margin),
        "fraction_decreasing": float(np.mean(viol.sum(axis=1) < 0.0)),
        "fraction_decreasing_identity": float(np.mean(np.sum(xb * vb, axis=1) < 0.0)),
        "mirror_symmetric": bool(mirror_symmetric),
    }
    return P, report


def metric_for_state(P_position, d: int) -> np.ndarray:
    """The full ``D = blockdiag(P_p, I)`` for a d-dimensional state (positions first).

    For the pose state ``ξ = [p̂; e_o]`` (eq. 3, ``e_o = J_Qᵀ(Q - Q_d)`` of eq. 31/33 with Q on
    the hemisphere of ``Q_d``) take ``W = ½ p̃ᵀ P_p p̃ + (Q - Q_d)ᵀ(Q - Q_d)`` (eq. 7 with
    the position part in ``P_p``). With ``Q̇ = ½ J_Q ω``:

        d/dt (Q - Q_d)ᵀ(Q - Q_d) = 2 (Q - Q_d)ᵀ Q̇ = (J_Qᵀ(Q - Q_d))ᵀ ω = e_oᵀ ω,

    so ``Ẇ = p̃ᵀ P_p v + e_oᵀ ω = ξᵀ D V`` with ``D = blockdiag(P_p, I)``. A cross term
    between position and orientation or a non-scalar orientation block has no quadratic
    form in Q whose derivative is linear in ``e_o``, so the orientation block stays ``I``.
    Along ``V = Σ_k h^k A^k ξ`` with ``A^kᵀD + DA^k ⪯ -2εD``: ``Ẇ ≤ -ε ξᵀDξ``; and since
    ``‖e_o‖² = 1 - q_w² ≥ 1 - q_w`` for ``q_w ≥ 0`` while ``(Q - Q_d)ᵀ(Q - Q_d) = 2(1 - q_w)``,
    ``ξᵀDξ ≥ W/2``: ``Ẇ ≤ -(ε/2) W``, W → 0 exponentially (Theorem 1 in the metric D).
    For a position-only state (d ≤ 3) ``D = P_p`` and ``Ẇ ≤ -2εW``.
    """
    P_position = np.asarray(P_position, float)
    m = P_position.shape[0]
    D = np.eye(d)
    D[:m, :m] = P_position
    return D


# ---------------------------------------------------------------------------
# Hyper-parameters by validation on held-out demonstrations
# ---------------------------------------------------------------------------


def infer_demonstrations(X, jump: float = 10.0) -> np.ndarray:
    """Demonstration labels (N,) of stacked pairs: a new demonstration starts where the
    state jumps by more than ``jump`` times the median step (stacked demonstrations end
    near the attractor and the next one starts far from it)."""
    X = np.asarray(X, float)
    if len(X) < 2:
        return np.zeros(len(X), int)
    step = np.linalg.norm(np.diff(X, axis=0), axis=1)
    cut = step > jump * max(np.median(step), 1e-300)
    return np.concatenate([[0], np.cumsum(cut)]).astype(int)


def is_trajectory_ordered(X, ratio: float = 0.1) -> bool:
    """Whether stacked pairs look like sampled trajectories: the median step between
    consecutive states is below ``ratio`` times the states' RMS spread (scattered
    samples step across the whole spread)."""
    X = np.asarray(X, float)
    if len(X) < 3:
        return False
    step = float(np.median(np.linalg.norm(np.diff(X, axis=0), axis=1)))
    spread = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    return step < ratio * spread


def data_rate(X, Y) -> float:
    """The data's own contraction rate (1/s): the median of ``‖V‖ / ‖ξ‖`` over the samples
    away from the attractor. ``epsilon="auto"`` searches ε as fractions of it."""
    nx = np.linalg.norm(X, axis=1)
    nv = np.linalg.norm(Y, axis=1)
    keep = nx > 1e-2 * np.median(nx)
    return float(np.median(nv[keep] / nx[keep])) if keep.any() else 1.0


def _segments(labels):
    """Consecutive index ranges of equal labels, in order: list of slices."""
    labels = np.asarray(labels)
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[starts[1:], len(labels)]
    return [slice(a, b) for a, b in zip(starts, ends, strict=True)]


def _dtw_mean(a, b, n_max: int = 80) -> float:
    """Mean Euclidean distance along the DTW alignment of two paths (each thinned to
    at most ``n_max`` points)."""
    a = a[np.linspace(0, len(a) - 1, min(len(a), n_max)).round().astype(int)]
    b = b[np.linspace(0, len(b) - 1, min(len(b), n_max)).round().astype(int)]
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    r = dtw_python.dtw(cost, step_pattern="symmetric2", keep_internals=False)
    return float(np.mean(cost[r.index1, r.index2]))


def rollout_score(model, trajectories, dt: float, disturbances=None, max_step=None) -> dict:
    """Validation score of ``model`` on held-out trajectories of states (list of (n_i, d)).

    ``ξ̇ = f̂(ξ) - u(t)`` is integrated by explicit Euler from each trajectory's first state
    for its own duration (``u`` the recorded target velocity in the target frame, per
    sample, for a moving receiver; zero for a fixed target); the score is the mean of the
    DTW distance (:func:`_dtw_mean`) to the recorded states plus the final error
    ``‖ξ(T) - ξ_rec(T)‖`` (the tracking error for a moving target).
    """
    n = [len(tr) for tr in trajectories]
    M, d, L = len(trajectories), trajectories[0].shape[1], max(n)
    sub = 1 if max_step is None else max(1, int(np.ceil(dt / max_step - 1e-9)))
    h = dt / sub
    x = np.stack([tr[0] for tr in trajectories])
    U = np.zeros((L, M, d))
    if disturbances is not None:
        for j, u in enumerate(disturbances):
            U[: len(u), j] = u
    out = np.empty((L, M, d))
    out[0] = x
    with one_blas_thread():
        for i in range(1, L):
            for _ in range(sub):
                x = x + h * (model.predict(x) - U[i - 1])
            out[i] = x
    if not np.all(np.isfinite(out)):
        return {"score": float("inf"), "dtw": float("inf"), "final": float("inf")}
    dtws = [_dtw_mean(out[: n[j], j], trajectories[j]) for j in range(M)]
    finals = [float(np.linalg.norm(out[n[j] - 1, j] - trajectories[j][-1])) for j in range(M)]
    return {"score": float(np.mean(dtws) + np.mean(finals)), "dtw": float(np.mean(dtws)),
            "final": float(np.mean(finals))}


def _evenly(n: int, n_max: int) -> np.ndarray:
    """At most ``n_max`` evenly spaced indices of ``range(n)`` (all if ``n ≤ n_max``)."""
    if n <= n_max:
        return np.arange(n)
    return np.linspace(0, n - 1, int(n_max)).round().astype(int)


def _thin(traj, u, dt, n_max):
    s = max(1, int(np.ceil(len(traj) / n_max)))
    if s == 1:
        return traj, u, dt
    idx = np.arange(0, len(traj), s)
    if idx[-1] != len(traj) - 1:
        idx = np.r_[idx, len(traj) - 1]
    # the mean target velocity over each thinned step (the integral of u is kept)
    uu = None if u is None else np.stack([u[a:b].mean(axis=0) for a, b in pairwise(idx)])
    return traj[idx], uu, dt * s


class _Validation:
    """Folds of held-out demonstrations for :func:`select_hyperparameters`."""

    def __init__(self, X, Y, demo_ids, groups, target_velocity, dt, n_folds, max_fit_samples,
                 n_points, max_demos=40):
        self.X, self.Y = X, Y
        segs = _segments(demo_ids)
        group_of = [groups[sl.start] for sl in segs]
        names = sorted(set(group_of), key=str)
        F = min(int(n_folds), len(names))
        fold_of_group = {g: i % F for i, g in enumerate(names)}
        self.folds = []
        self.rate = data_rate(X, Y)
        for f in range(F):
            train_mask = np.ones(len(X), bool)
            trajs, dists = [], []
            dts = []
            for sl, g in zip(segs, group_of, strict=True):
                if fold_of_group[g] != f:
                    continue
                train_mask[sl] = False
                if sl.stop - sl.start < 3:
                    continue
                u = None if target_velocity is None else target_velocity[sl]
                tr, uu, dtt = _thin(X[sl], u, dt, n_points)
                trajs.append(tr)
                dists.append(uu)
                dts.append(dtt)
            idx = np.flatnonzero(train_mask)
            if idx.size > max_fit_samples:
                idx = idx[np.linspace(0, idx.size - 1, max_fit_samples).round().astype(int)]
            if not trajs or idx.size == 0:
                continue
            if len(trajs) > max_demos:  # evenly spaced held-out demonstrations
                keep = _evenly(len(trajs), max_demos)
                trajs = [trajs[j] for j in keep]
                dists = [dists[j] for j in keep]
                dts = [dts[j] for j in keep]
            # one step for all held-out trajectories of this fold: the median thinned step
            self.folds.append({
                "train": idx, "trajectories": trajs, "dt": dts,
                "disturbances": None if target_velocity is None else dists,
            })
        self.max_step = 0.1 / max(self.rate, 1e-9)

    def score(self, make_model) -> dict:
        """Mean validation score over the folds of the model ``make_model(fold_index, idx)``."""
        scores = []
        for i, fold in enumerate(self.folds):
            model = make_model(i, fold["train"])
            parts = []
            for dtt in sorted(set(fold["dt"])):
                sel = [j for j, v in enumerate(fold["dt"]) if v == dtt]
                trajs = [fold["trajectories"][j] for j in sel]
                dist = (None if fold["disturbances"] is None
                        else [fold["disturbances"][j] for j in sel])
                r = rollout_score(model, trajs, dtt, dist, self.max_step)
                parts.append((r["score"], len(sel)))
            scores.append(sum(a * b for a, b in parts) / sum(b for _, b in parts))
        return {"score": float(np.mean(scores)), "folds": [float(v) for v in scores]}


def select_hyperparameters(
    X, Y, *, demo_ids=None, groups=None, target_velocity=None, sample_time=None,
    components_range=AUTO_COMPONENTS, epsilons=None, metrics=METRICS,
    gatings=AUTO_GATINGS, seed=0, reg_covar=1e-6, n_folds=3, max_fit_samples=600,
    n_points=100, mirror_symmetric=False, solver=None,
    fixed: dict | None = None,
) -> dict:
    """K, ε, the metric and the gating of :func:`fit_stable_ds` by validation on held-out
    demonstrations.

    The pairs are split into demonstrations (``demo_ids``; inferred by
    :func:`infer_demonstrations` if None) and those into ``n_folds`` folds by ``groups``
    (e.g. the participant pair or recording session; default: each demonstration its
    own group), never by sample. For every fold a model is fitted on the other folds
    (at most ``max_fit_samples`` pairs, evenly spaced) and rolled out from the held-out
    demonstrations' starts (:func:`rollout_score`: DTW to the recording plus the final
    error; with ``target_velocity`` against the recorded moving target). The search is
    coordinate-wise and deterministic (seeded EM):

    1. gating × K at the second smallest ε with the learned metric (if searched); when the
       best K is the largest
       candidate the range is extended (×1.5 steps) until it is not, or the samples run
       out;
    2. metric × ε (``ε = data_rate(X, Y) ×`` :data:`AUTO_EPSILON_FRACTIONS`, a contraction
       rate in 1/s relative to the data's own speeds and distances) at that gating and K;
       when the best ε is the largest it is doubled while that validates better (up to
       :data:`MAX_EPSILON_RATE` times the rate).

    ``fixed`` holds the settings not to search (e.g. ``{"n_components": 6}``). Returns
    ``{"n_components", "epsilon", "metric", "gating", "scores": [...], "rate", ...}``.
    """
    t0 = time.perf_counter()
    fixed = dict(fixed or {})
    X, Y = check_training_data(X, Y)
    N, d = X.shape
    if demo_ids is None:
        demo_ids = infer_demonstrations(X)
    demo_ids = np.asarray(demo_ids)
    groups = demo_ids if groups is None else np.asarray(groups)
    if demo_ids.shape != (N,) or groups.shape != (N,):
        raise DataError(f"demo_ids and groups must have one label per pair ({N}); got "
                        f"{demo_ids.shape} and {groups.shape}")
    if target_velocity is not None:
        target_velocity = np.asarray(target_velocity, float)
        if target_velocity.shape != X.shape or not np.all(np.isfinite(target_velocity)):
            raise DataError(f"target_velocity must be finite with shape {X.shape}")
    if sample_time is None:
        step = np.linalg.norm(np.diff(X, axis=0), axis=1)
        speed = np.linalg.norm(Y[:-1], axis=1)
        same = (demo_ids[1:] == demo_ids[:-1]) & (speed > 1e-2 * np.median(speed))
        if target_velocity is not None:
            speed = np.linalg.norm(Y[:-1] - target_velocity[:-1], axis=1)
        sample_time = float(np.median(step[same] / np.maximum(speed[same], 1e-300))) \
            if same.any() else 0.01
    n_groups = len(set(groups.tolist()))
    rate = data_rate(X, Y)
    if epsilons is None:
        epsilons = tuple(rate * f for f in AUTO_EPSILON_FRACTIONS)
    if n_groups < 2:
        raise DataError(
            f"validation needs demonstrations of at least 2 groups; these {N} pairs form "
            f"{n_groups} (pass demo_ids/groups, or give n_components and epsilon as numbers)"
        )
    val = _Validation(X, Y, demo_ids, groups, target_velocity, float(sample_time), n_folds,
                      max_fit_samples, n_points)
    scores = []
    mixtures: dict = {}

    def mixture(fold, idx, gating, K):
        key = (fold, gating, K)
        if key not in mixtures:
            mixtures[key] = fit_gating(X[idx], Y[idx], K, gating, seed=seed, reg_covar=reg_covar)
        return mixtures[key]

    metric_cache: dict = {}

    def metric_of(fold, idx, metric):
        if metric == "identity":
            return None
        if fold not in metric_cache:
            metric_cache[fold] = estimate_lyapunov_metric(
                X[idx], Y[idx], mirror_symmetric=mirror_symmetric, solver=solver)[0]
        return metric_cache[fold]

    def evaluate(gating, K, eps, metric):
        def make(fold, idx):
            pri, mu, cov = mixture(fold, idx, gating, K)
            h = GMRDynamicalSystem(pri, mu, cov, np.zeros((K, d, d))).responsibilities(X[idx])
            P = metric_of(fold, idx, metric)
            gains, _ = solve_gains_sdp(h, X[idx], Y[idx], epsilon=eps, metric=P, solver=solver)
            return GMRDynamicalSystem(pri, mu, cov, gains, metric=P)

        r = val.score(make)
        row = {"gating": gating, "n_components": int(K), "epsilon": float(eps),
               "metric": metric, **r}
        scores.append(row)
        return row["score"]

    n_train_min = min(len(f["train"]) for f in val.folds)
    usable = [int(k) for k in components_range if min_samples(k, 2 * d) <= n_train_min]
    if "n_components" in fixed:
        usable = [int(fixed["n_components"])]
    if not usable:
        raise DataError(f"too few samples per fold ({n_train_min}) for any candidate K in "
                        f"{tuple(components_range)}; give more samples or an integer K")
    gat = [fixed["gating"]] if "gating" in fixed else list(gatings)
    eps_list = [float(fixed["epsilon"])] if "epsilon" in fixed else list(epsilons)
    met = [fixed["metric"]] if "metric" in fixed else list(metrics)
    eps_mid = eps_list[min(1, len(eps_list) - 1)]
    met0 = "learned" if "learned" in met else met[0]
    # 1. gating x K
    best = (np.inf, None, None)
    for g in gat:
        ks = list(usable)
        i = 0
        while i < len(ks):
            sc = evaluate(g, ks[i], eps_mid, met0)
            if sc < best[0]:
                best = (sc, g, ks[i])
            if i == len(ks) - 1 and "n_components" not in fixed and best[2] == ks[-1] \
                    and best[1] == g:
                nxt = int(np.ceil(ks[-1] * 1.5))
                if min_samples(nxt, 2 * d) <= n_train_min and nxt <= MAX_AUTO_COMPONENTS:
                    ks.append(nxt)
            i += 1
    _, gating, K = best
    # 2. metric x epsilon
    best2 = (best[0], met0, eps_mid)
    for m in met:
        for e in eps_list:
            if m == met0 and e == eps_mid:
                continue
            sc = evaluate(gating, K, e, m)
            if sc < best2[0]:
                best2 = (sc, m, e)
    # the best ε at the top of its range: extend it (doubling) while that validates better
    top = max(eps_list)
    while "epsilon" not in fixed and best2[2] == top and top * 2.0 <= MAX_EPSILON_RATE * rate:
        top *= 2.0
        eps_list.append(top)
        sc = evaluate(gating, K, top, best2[1])
        if sc < best2[0]:
            best2 = (sc, best2[1], top)
    _, metric, eps = best2
    return {
        "n_components": int(K), "epsilon": float(eps), "metric": metric, "gating": gating,
        "score": float(best2[0]), "rate": rate, "sample_time": float(sample_time),
        "n_folds": len(val.folds), "n_groups": int(n_groups),
        "n_demonstrations": len(_segments(demo_ids)),
        "components_range": [int(k) for k in usable], "epsilons": [float(e) for e in eps_list],
        "scores": scores, "time": time.perf_counter() - t0,
        "criterion": "mean over held-out demonstrations of the DTW distance of the rollout "
        "to the recording plus its final error (state units)",
    }


# ---------------------------------------------------------------------------
# The public learner
# ---------------------------------------------------------------------------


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
    **kw,
) -> GMRDynamicalSystem:
    """Learn a globally asymptotically stable GMR DS (Theorem 1) from pairs ``(ξ_n, V_n)``.

    Parameters
    ----------
    X, Y : (N, d) states ξ and velocities V (d = 2, 3, 6, ...); ξ* = 0 is the attractor.
    n_components : K, or ``"auto"`` (default): chosen with ε, the metric and the gating by
        validation on held-out demonstrations (:func:`select_hyperparameters`).
    method : ``"sdp"``, stable GMR (EM + SDP gains): the gains by one SDP on the EM
        ξ-mixture; or ``"seds"``, SEDS: all parameters by a nonlinear program, warm-started
        from ``sdp``.
    solver : Drake solver name. ``sdp``: ``"Clarabel"`` (default), ``"SCS"`` or, for small
        programs only (linear costs: an epigraph form), ``"CSDP"``; ``seds``:
        ``"SNOPT"`` (default) or ``"IPOPT"``; the sdp stage of ``seds`` uses ``sdp_solver``.
    seed : seed of the EM initialisation (everything else is deterministic).
    epsilon : required margin, a contraction rate in 1/s: every ``A^kᵀP + PA^k ⪯ -2εP``;
        ``"auto"`` (default) picks it by validation among fractions of the data's rate
        :func:`data_rate`.
    metric : ``"identity"`` (``P = I``: Theorem 1's W), ``"learned"``
        (:func:`estimate_lyapunov_metric`, then the gains with P fixed) or ``"auto"``
        (default: the one that validates better).
    gating : ``"joint"`` (responsibilities from EM on ``[ξ; V]``), ``"state"`` (EM on ``ξ``
        alone), ``"direction"`` (EM on ξ with the motion's direction) or ``"auto"``
        (default: validation between joint and state; joint for a 6-D pose state, where
        state gating doubled M1 of Table 1 on the default preset's data).

    Keyword options: ``reg_covar`` (1e-6, covariance floor), ``ridge`` (1e-9, relative
    Tikhonov term of the sdp), ``components_range``, ``max_iterations`` (seds, 300),
    ``sdp_solver``, ``solver_options`` (dict passed to the solver); for the validation
    (:func:`select_hyperparameters`): ``demo_ids``, ``groups``, ``target_velocity``,
    ``sample_time``, ``n_folds``, ``epsilons``, ``max_fit_samples``; ``max_em_samples``
    (:data:`MAX_EM_SAMPLES`, pairs the final EM sees); ``mirror_symmetric`` (default True for a
    6-D pose state, which Algorithm 1 mirrors) keeps a learned P commuting with the
    mirror map. If the pairs form fewer than 2 demonstrations of at least 5 pairs, or
    (without ``demo_ids``) are not ordered as trajectories (:func:`is_trajectory_ordered`)
    - nothing to hold out -
    ``"auto"`` falls back to K by BIC, ``ε = 0.15 · data_rate``, ``P = I`` and joint
    gating, and says so in ``info["selection"]``.

    Returns a model with ``b^k = 0``, ``stability_margin() ≤ -ε`` in its metric (checked
    again by :func:`~handover_drake.ds.stability.check_certificate`), and a complete
    joint Gaussian per component; ``model.info`` has the objective (eq. 11), the velocity
    RMSE ``sqrt(mean ‖f̂(ξ) - V‖²)``, the times, the solver and the selection with its
    validation scores.
    """
    t0 = time.perf_counter()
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
    reg_covar = float(kw.pop("reg_covar", 1e-6))
    ridge = float(kw.pop("ridge", 1e-9))
    max_iterations = int(kw.pop("max_iterations", 300))
    solver_options = kw.pop("solver_options", None)
    sdp_solver = kw.pop("sdp_solver", solver if method == "sdp" else None)
    X, Y = check_training_data(X, Y)
    d = X.shape[1]
    mirror_symmetric = bool(kw.pop("mirror_symmetric", d == 6))
    max_em_samples = int(kw.pop("max_em_samples", MAX_EM_SAMPLES))
    sel_kw = {k: kw.pop(k) for k in ("demo_ids", "groups", "target_velocity", "sample_time",
                                     "n_folds", "epsilons", "components_range",
                                     "max_fit_samples") if k in kw}
    if kw:
        raise SolverError(f"unknown option(s) {sorted(kw)} for fit_stable_ds")
    # Validate the solver names before the (slower) EM.
    make_solver(sdp_solver, "Clarabel")
    if method == "seds":
        make_solver(solver, "SNOPT")
    if not isinstance(n_components, str):
        check_training_data(X, Y, int(n_components))

    fixed = {}
    if not isinstance(n_components, str):
        fixed["n_components"] = int(n_components)
    if not isinstance(epsilon, str):
        fixed["epsilon"] = float(epsilon)
    if metric != "auto":
        fixed["metric"] = metric
    elif method == "seds":  # its gain parametrisation is in P = I
        fixed["metric"] = "identity"
    if gating != "auto":
        fixed["gating"] = gating
    elif d == 6:  # pose states: state gating measured worse on Table 1 (M1 +70 %)
        fixed["gating"] = "joint"
    info: dict = {}
    if len(fixed) == 4:
        selection = {"searched": [], **fixed}
    else:
        demo_ids = sel_kw.get("demo_ids")
        ordered = True
        if demo_ids is None:
            demo_ids = infer_demonstrations(X)
            ordered = is_trajectory_ordered(X)
        groups = sel_kw.get("groups")
        long_enough = [sl for sl in _segments(demo_ids) if sl.stop - sl.start >= 5]
        labels = demo_ids if groups is None else np.asarray(groups)
        n_groups = len({labels[sl.start] for sl in long_enough}) if ordered else 0
        searched = [k for k in ("n_components", "epsilon", "metric", "gating") if k not in fixed]
        if n_groups >= 2:
            selection = select_hyperparameters(
                X, Y, demo_ids=demo_ids, groups=groups, target_velocity=sel_kw.get(
                    "target_velocity"), sample_time=sel_kw.get("sample_time"),
                components_range=sel_kw.get("components_range", AUTO_COMPONENTS),
                epsilons=sel_kw.get("epsilons"), seed=seed, reg_covar=reg_covar,
                n_folds=sel_kw.get("n_folds", 3),
                max_fit_samples=sel_kw.get("max_fit_samples", 600),
                mirror_symmetric=mirror_symmetric, solver=sdp_solver, fixed=fixed)
            selection["searched"] = searched
        else:
            k_bic, bics = (fixed["n_components"], None) if "n_components" in fixed else \
                select_n_components(X, Y, sel_kw.get("components_range", BIC_COMPONENTS),
                                    seed, reg_covar)
            selection = {
                "searched": searched, "fallback": "fewer than 2 demonstrations (of at least 5 "
                "pairs) to hold out: "
                "K by BIC, epsilon = 0.15 x data rate, identity metric, joint gating",
                "n_components": k_bic, "epsilon": fixed.get("epsilon", 0.15 * data_rate(X, Y)),
                "metric": fixed.get("metric", "identity"), "gating": fixed.get("gating", "joint"),
            }
            if bics is not None:
                selection["bic"] = {str(k): v for k, v in bics.items()}
    K = int(selection["n_components"])
    epsilon = float(selection["epsilon"])
    metric, gating = selection["metric"], selection["gating"]
    X, Y = check_training_data(X, Y, K)

    t_em = time.perf_counter()
    em_idx = _evenly(len(X), max_em_samples)
    priors, mu, cov = fit_gating(X[em_idx], Y[em_idx], K, gating, seed=seed, reg_covar=reg_covar)
    em_time = time.perf_counter() - t_em
    P, metric_report = None, None
    if metric == "learned":
        P, metric_report = estimate_lyapunov_metric(X, Y, mirror_symmetric=mirror_symmetric,
                                                    solver=sdp_solver)
    start = GMRDynamicalSystem(priors, mu, cov, np.zeros((K, d, d)))
    h = start.responsibilities(X)
    gains, sdp_report = solve_gains_sdp(
        h, X, Y, epsilon=epsilon, solver=sdp_solver, ridge=ridge,
        solver_options=solver_options if method == "sdp" else None, metric=P,
    )
    sdp_model = GMRDynamicalSystem(priors, mu, cov, gains, metric=P)
    info.update(
        method=method,
        method_name=METHOD_NAMES[method],
        n_components=K,
        epsilon=epsilon,
        metric=metric,
        gating=gating,
        seed=_seed_int(seed),
        certified=True,
        em_time=em_time,
        sdp=sdp_report,
        selection=selection,
    )
    if metric_report is not None:
        info["metric_program"] = metric_report
    if method == "sdp":
        info.update(
            solver=sdp_report["solver"],
            setup_time=sdp_report["setup_time"],
            solve_time=sdp_report["solve_time"],
        )
    else:
        if P is not None:
            raise SolverError("method='seds' supports metric='identity' only (its gain "
                              "parametrisation is in P = I); pass metric='identity'")
        priors, mu, cov, gains, seds_report = solve_seds(
            sdp_model, X, Y, epsilon=epsilon, solver=solver, reg_covar=reg_covar,
            max_iterations=max_iterations, solver_options=solver_options,
        )
        info.update(
            solver=seds_report["solver"],
            setup_time=sdp_report["setup_time"] + seds_report["setup_time"],
            solve_time=sdp_report["solve_time"] + seds_report["solve_time"],
            seds=seds_report,
        )
    model = complete_joint_gaussian(priors, mu, cov, gains, X, Y, floor=reg_covar, metric=P)
    margin = model.stability_margin()
    cert = check_certificate(model.gains, model.metric, epsilon, model.offsets)
    if not (margin <= -epsilon * (1.0 - _MARGIN_RTOL)) or not cert["passed"]:
        raise SolverError(  # a safety net: both solvers' results are verified above
            f"the learned model is not certified stable (margin {margin:.3g}, independent "
            f"check {cert['margin']:.3g}); not returned"
        )
    info["certificate"] = cert
    info.update(_fit_report(model, X, Y))
    info["total_time"] = time.perf_counter() - t0
    model.info = info
    return model


def mirror_into_half_space(X, Y):
    """Mirror the pairs with ``x̂ > 0`` into the training half-space ``x̂ < 0``.

    d = 6: ``ξ`` and ``V`` as a pose state and a twist (eq. 12, 14, 15, 16); d = 3:
    positions and linear velocities (eq. 12, 15); d = 2: ``x ↦ -x``.
    """
    X, Y = check_training_data(X, Y)
    right = X[:, 0] > 0.0
    return (
        np.where(right[:, None], _mirror_vectors(X, geometry.mirror_state), X),
        np.where(right[:, None], _mirror_vectors(Y, geometry.mirror_twist), Y),
    )


def _mirror_vectors(A, mirror6):
    d = A.shape[1]
    if d == 6:
        return mirror6(A)
    if d in (2, 3):
        return A * np.r_[-1.0, np.ones(d - 1)]
    raise DataError(f"mirroring needs 2-, 3- or 6-D data; got d = {d}")


def velocity_rmse(model, X, Y, mirroring: bool = False) -> float:
    """``sqrt(mean ‖f̂(ξ) - V‖²)``; with ``mirroring``, Algorithm 1 for states with ``x̂ > 0``."""
    X, Y = check_training_data(X, Y)
    if len(X) == 0:
        return float("nan")
    if mirroring:
        right = X[:, 0] > 0.0

        P = model.predict(np.where(right[:, None], _mirror_vectors(X, geometry.mirror_state), X))
        P = np.where(right[:, None], _mirror_vectors(P, geometry.mirror_twist), P)
    else:
        P = model.predict(X)
    return float(np.sqrt(np.mean(np.sum((P - Y) ** 2, axis=1))))
