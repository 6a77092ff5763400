"""Learning a globally stable GMR dynamical system (section 2.2, eq. 11).

Three learners, scikit-learn style (``X``, ``Y`` of shape ``(n_samples, d)``):

* :func:`fit_unconstrained_gmr` - plain GMR of an EM mixture over ``[ξ; V]``, with offsets
  ``b^k``: the accuracy reference, *not* certified stable.
* :func:`fit_stable_ds` with ``method="sdp"`` (default) - keep the ξ-marginal of the EM
  mixture, learn all gains ``A^k`` on the SEDS objective (eq. 11) under
  ``A^k + A^kᵀ ⪯ -2εI`` as ONE convex ``MathematicalProgram`` (a quadratic cost built
  from sufficient statistics, one positive-semidefinite constraint per component).
* :func:`fit_stable_ds` with ``method="seds"`` - the paper's full SEDS: priors, means,
  covariances and gains optimised together on eq. 11 with a nonlinear solver (SNOPT or
  IPOPT), started from the ``sdp`` solution and never returning a worse objective.

Every returned model is verified after solving: ``b^k = 0`` and
``max_k λ_max((A^k + A^kᵀ)/2) ≤ -ε`` (the model's ``stability_margin()``); a
model that fails this is never returned.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from handover_drake.ds.gmr import (
    LOG_2PI,
    LOG_WEIGHT_FLOOR,
    GMRDynamicalSystem,
    one_blas_thread,
)
from handover_drake.ds.stability import stability_margin
from handover_drake.errors import DataError, SolverError

#: Candidate numbers of components for ``n_components="auto"`` (BIC).
AUTO_COMPONENTS = (1, 2, 3, 4, 5, 6, 8)

#: Largest number of gain entries K·d² sent to CSDP (epigraph form; d = 6, K = 2 takes 5 s).
CSDP_MAX_UNKNOWNS = 40

#: Relative slack by which the solved margin may miss -ε before a re-solve.
_MARGIN_RTOL = 1e-9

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
    import pydrake.solvers as ds

    name = default if name is None else str(name)
    key = name.strip().lower()
    if key not in _SOLVER_CLASSES:
        raise SolverError(
            f"unknown solver {name!r}; choose one of "
            f"{', '.join(sorted(c[:-6] for c in _SOLVER_CLASSES.values()))}"
        )
    cls = getattr(ds, _SOLVER_CLASSES[key])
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
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits  # a dependency of scikit-learn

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


def select_n_components(X, Y, candidates=AUTO_COMPONENTS, seed=0, reg_covar=1e-6):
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
            X, Y, kw.pop("components_range", AUTO_COMPONENTS), seed, reg_covar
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


def complete_joint_gaussian(priors, means, covariances, gains, X, Y, floor: float = 1e-6):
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
    h, X, Y, epsilon=1e-3, solver=None, ridge=1e-9, solver_options=None, max_resolves=3
):
    """Gains ``A^k`` minimising eq. 11 for fixed responsibilities ``h`` (N, K).

    ONE :class:`MathematicalProgram`: a convex quadratic cost from
    :func:`sufficient_statistics` and one linear matrix inequality
    ``-(A^k + A^kᵀ) - 2ε'I ⪰ 0`` per component (ε' slightly above ε). The
    returned gains are verified to have ``max λ((A^k + A^kᵀ)/2) ≤ -ε``; a solver
    that misses it gets up to ``max_resolves`` tighter re-solves, then
    :class:`SolverError`. The program is always feasible (``A^k = -2εI``), so a failure
    is numerical. Returns ``(gains (K, d, d), report dict)``; its ``setup_time``
    includes the sufficient statistics.
    """
    from pydrake.solvers import MathematicalProgram, SolverOptions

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
        F0 = -2.0 * eps_solve * np.eye(d)
        Fs = []
        for i in range(d):
            for j in range(d):
                E = np.zeros((d, d))
                E[i, j] -= 1.0
                E[j, i] -= 1.0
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
        margin = stability_margin(gains)
        if margin <= -epsilon * (1.0 - _MARGIN_RTOL):
            break
        # Missed the certificate: tighten the constraint by (twice) the violation.
        eps_solve += 2.0 * (margin + epsilon) + 1e-9
    else:
        raise SolverError(
            f"{solver_name} did not certify the stability margin after {max_resolves} "
            f"re-solves (max λ((A+Aᵀ)/2) = {margin:.3g} > -ε = {-epsilon:.3g}); use "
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
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
    from pydrake.solvers import MathematicalProgram, SolverOptions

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
# The public learner
# ---------------------------------------------------------------------------


def fit_stable_ds(
    X,
    Y,
    n_components=4,
    method: str = "sdp",
    solver: str | None = None,
    seed=0,
    epsilon: float = 1e-3,
    **kw,
) -> GMRDynamicalSystem:
    """Learn a globally asymptotically stable GMR DS (Theorem 1) from pairs ``(ξ_n, V_n)``.

    Parameters
    ----------
    X, Y : (N, d) states ξ and velocities V (d = 2, 3, 6, ...); ξ* = 0 is the attractor.
    n_components : K, or ``"auto"`` (BIC over ``components_range``, default
        :data:`AUTO_COMPONENTS`).
    method : ``"sdp"`` (gains by one SDP on the EM ξ-marginal) or ``"seds"`` (all parameters
        by a nonlinear program, warm-started from ``sdp``).
    solver : Drake solver name. ``sdp``: ``"Clarabel"`` (default), ``"SCS"`` or, for small
        programs only (linear costs: an epigraph form), ``"CSDP"``; ``seds``:
        ``"SNOPT"`` (default) or ``"IPOPT"``; the sdp stage of ``seds`` uses ``sdp_solver``.
    seed : seed of the EM initialisation.
    epsilon : required margin: every ``(A^k + A^kᵀ)/2 ⪯ -εI`` (so ``A + Aᵀ ⪯ -2εI``).

    Keyword options: ``reg_covar`` (1e-6, covariance floor), ``ridge`` (1e-9, relative
    Tikhonov term of the sdp), ``components_range``, ``max_iterations`` (seds, 300),
    ``sdp_solver``, ``solver_options`` (dict passed to the solver).

    Returns a model with ``b^k = 0``, ``stability_margin() ≤ -ε``, and a complete joint
    Gaussian per component; ``model.info`` has the objective (eq. 11), the velocity RMSE
    ``sqrt(mean ‖f̂(ξ) - V‖²)``, the times and the solver.
    """
    t0 = time.perf_counter()
    if method not in ("sdp", "seds"):
        raise SolverError(f"method must be 'sdp' or 'seds'; got {method!r}")
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise SolverError(f"epsilon must be a positive number; got {epsilon}")
    reg_covar = float(kw.pop("reg_covar", 1e-6))
    ridge = float(kw.pop("ridge", 1e-9))
    max_iterations = int(kw.pop("max_iterations", 300))
    solver_options = kw.pop("solver_options", None)
    sdp_solver = kw.pop("sdp_solver", solver if method == "sdp" else None)
    X, Y = check_training_data(X, Y)
    K, info = _resolve_components(X, Y, n_components, seed, reg_covar, kw)
    if kw:
        raise SolverError(f"unknown option(s) {sorted(kw)} for fit_stable_ds")
    X, Y = check_training_data(X, Y, K)
    # Validate the solver names before the (slower) EM.
    make_solver(sdp_solver, "Clarabel")
    if method == "seds":
        make_solver(solver, "SNOPT")

    t_em = time.perf_counter()
    gmm = fit_joint_gmm(X, Y, K, seed=seed, reg_covar=reg_covar)
    priors, mu, cov = _marginal(gmm, X.shape[1])
    em_time = time.perf_counter() - t_em
    start = GMRDynamicalSystem(priors, mu, cov, np.zeros((K, X.shape[1], X.shape[1])))
    h = start.responsibilities(X)
    gains, sdp_report = solve_gains_sdp(
        h, X, Y, epsilon=epsilon, solver=sdp_solver, ridge=ridge,
        solver_options=solver_options if method == "sdp" else None,
    )
    sdp_model = GMRDynamicalSystem(priors, mu, cov, gains)
    info.update(
        method=method,
        n_components=K,
        epsilon=float(epsilon),
        seed=_seed_int(seed),
        certified=True,
        em_time=em_time,
        sdp=sdp_report,
    )
    if method == "sdp":
        info.update(
            solver=sdp_report["solver"],
            setup_time=sdp_report["setup_time"],
            solve_time=sdp_report["solve_time"],
        )
    else:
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
    model = complete_joint_gaussian(priors, mu, cov, gains, X, Y, floor=reg_covar)
    margin = model.stability_margin()
    if not (margin <= -epsilon * (1.0 - _MARGIN_RTOL)) or np.any(model.offsets != 0.0):
        raise SolverError(  # a safety net: both solvers' results are verified above
            f"the learned model is not certified stable (margin {margin:.3g}); not returned"
        )
    info.update(_fit_report(model, X, Y))
    info["total_time"] = time.perf_counter() - t0
    model.info = info
    return model


def mirror_into_half_space(X, Y):
    """Mirror the pairs with ``x̂ > 0`` into the training half-space ``x̂ < 0``.

    d = 6: ``ξ`` and ``V`` as a pose state and a twist (eq. 12, 14, 15, 16); d = 3:
    positions and linear velocities (eq. 12, 15); d = 2: ``x ↦ -x``.
    """
    from handover_drake import geometry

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
        from handover_drake import geometry

        P = model.predict(np.where(right[:, None], _mirror_vectors(X, geometry.mirror_state), X))
        P = np.where(right[:, None], _mirror_vectors(P, geometry.mirror_twist), P)
    else:
        P = model.predict(X)
    return float(np.sqrt(np.mean(np.sum((P - Y) ** 2, axis=1))))
