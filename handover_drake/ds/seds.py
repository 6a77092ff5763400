"""``method="seds"``: every parameter of the mixture by a nonlinear program (section 2.2).

The paper's full SEDS: priors, means, covariances and gains optimised together on eq. 11
with SNOPT or IPOPT, every constraint built into the parametrisation
(:class:`SedsParametrization`), the exact gradient by hand (:class:`SedsObjective`),
started from a stable model and never returning a worse objective (``P = I``).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.solvers import MathematicalProgram, SolverOptions

from handover_drake.ds.gmr import (
    LOG_2PI,
    GMRDynamicalSystem,
    one_blas_thread,
    shifted_log_weights,
)
from handover_drake.ds.pairs import seds_objective
from handover_drake.ds.solvers import check_solver_accepts, make_solver
from handover_drake.ds.stability import meets_margin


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
        h = np.exp(shifted_log_weights(logits, axis=0))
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
    check_solver_accepts(solver_obj, prog, "seds", "SNOPT (default) or IPOPT for method='seds'")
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
                and meets_margin(cand.stability_margin(), epsilon)
            )
        except Exception:  # a degenerate iterate: keep the start
            accepted = False
    report["improved"] = accepted
    if accepted:
        return priors, mu, cov, gains, report
    return start.priors, start.means, start.covariances, start.gains, report
