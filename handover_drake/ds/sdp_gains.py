"""``method="sdp"``: the gains ``A^k`` of a fixed ξ-mixture by one semidefinite program.

The cost is eq. 11 for fixed responsibilities, a convex quadratic built from sufficient
statistics (its size does not depend on the number of pairs); the constraint is one
linear matrix inequality ``A^kᵀP + PA^k ⪯ -2εP`` per component, ``P`` a fixed Lyapunov
metric (default ``I``).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.solvers import MathematicalProgram, SolverOptions

from handover_drake.ds.gmr import one_blas_thread
from handover_drake.ds.solvers import check_solver_accepts, make_solver
from handover_drake.ds.stability import meets_margin, stability_margin
from handover_drake.errors import SolverError

#: Largest number of gain entries K·d² sent to CSDP: it takes linear costs only, and the
#: epigraph form of eq. 11 it then needs (one LMI of size K·d + 1 per output row) grows
#: too slow to solve beyond a few small components.
CSDP_MAX_UNKNOWNS = 40


#: Pairs per block of the sufficient statistics: ``Z`` (block × K·d) is built one block at a
#: time, so memory stays bounded for any number of pairs.
STATISTICS_BLOCK = 1 << 17


def sufficient_statistics(h, X, Y, block: int = STATISTICS_BLOCK):
    """``G = ZᵀZ``, ``C = ZᵀY``, ``c = Σ‖V‖²`` with ``z_n = kron(h_n, ξ_n)``.

    With ``a_i`` the i-th rows of all gains side by side, ``f̂_i(ξ_n) = z_nᵀ a_i``
    and eq. 11 is ``J = 1/(2N) Σ_i (a_iᵀ G a_i - 2 a_iᵀ C_i + c_i)``: the program's
    size does not depend on N. ``Z`` is summed over blocks of ``block`` pairs.
    """
    N, d = X.shape
    K = h.shape[1]
    G, C = np.zeros((K * d, K * d)), np.zeros((K * d, Y.shape[1]))
    for a in range(0, N, block):
        Z = (h[a : a + block, :, None] * X[a : a + block, None, :]).reshape(-1, K * d)
        if N <= block:  # one block: the products themselves
            G, C = Z.T @ Z, Z.T @ Y
        else:
            G += Z.T @ Z
            C += Z.T @ Y[a : a + block]
    return G, C, float(np.sum(Y * Y))


def sdp_solver_options(solver_obj, solver_options=None) -> SolverOptions:
    """The options of the gains program: SCS gets tight tolerances and room to reach them
    (its defaults stop far from the optimum); then the caller's ``solver_options``."""
    options = SolverOptions()
    sid = solver_obj.solver_id()
    if sid.name() == "SCS":
        options.SetOption(sid, "eps_abs", 1e-7)
        options.SetOption(sid, "eps_rel", 1e-7)
        options.SetOption(sid, "max_iters", 200_000)
    for key, value in (solver_options or {}).items():
        options.SetOption(sid, key, value)
    return options


def gains_program(H, B, c0, n_components: int, P, epsilon: float, linear_cost_only: bool):
    """The gains program: ``½ Σ_i a_iᵀ H a_i - a_iᵀ B_i + c0`` under one LMI
    ``-(A^kᵀP + PA^k) - 2εP ⪰ 0`` per component. Returns ``(prog, a)`` with
    ``a[i, k d + j] = A^k[i, j]``."""
    K, d = int(n_components), P.shape[0]
    prog = MathematicalProgram()
    a = prog.NewContinuousVariables(d, K * d, "a")
    if linear_cost_only:
        add_epigraph_cost(prog, a, H, B, c0)
    else:
        prog.AddQuadraticCost(np.kron(np.eye(d), H), -B.T.reshape(-1), c0, a.reshape(-1), True)
    # -(A^kᵀP + PA^k) - 2εP = F0 + Σ_ij A_ij F_ij with F_ij = -(e_j P_iᵀ + P_i e_jᵀ).
    F0 = -2.0 * epsilon * P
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
    return prog, a


def solve_gains_sdp(
    h, X, Y, epsilon=1e-3, solver=None, ridge=1e-9, solver_options=None, max_resolves=3,
    metric=None,
):
    """Gains ``A^k`` minimising eq. 11 for fixed responsibilities ``h`` (N, K).

    ONE :class:`MathematicalProgram` (:func:`gains_program`): a convex quadratic cost from
    :func:`sufficient_statistics` and one linear matrix inequality
    ``-(A^kᵀP + PA^k) - 2ε'P ⪰ 0`` per component (ε' slightly above ε; ``P`` the fixed
    Lyapunov ``metric``, default ``I``: ``-(A^k + A^kᵀ) - 2ε'I ⪰ 0``). The returned gains
    are verified to have a margin (:func:`~handover_drake.ds.stability.stability_margin`
    in ``P``) of at most ``-ε``; a solver that misses it gets up to ``max_resolves``
    tighter re-solves, then :class:`SolverError`. The program is always feasible
    (``A^k = -2εI`` for every ``P``), so a failure is numerical. Returns ``(gains (K, d, d),
    report dict)``; its ``setup_time`` includes the sufficient statistics.
    """
    t0 = time.perf_counter()
    if not (np.isfinite(epsilon) and epsilon > 0.0):
        raise SolverError(f"the margin epsilon must be a positive number (1/s); got {epsilon}")
    N, d = X.shape
    K = h.shape[1]
    with one_blas_thread():  # small products: BLAS threads only cost time here
        G, C, c = sufficient_statistics(h, X, Y)
    scale = max(np.trace(G) / (K * d), 1e-300)
    H = G / N + (ridge * scale / N) * np.eye(K * d)
    solver_obj = make_solver(solver, "Clarabel")
    solver_name = solver_obj.solver_id().name()
    options = sdp_solver_options(solver_obj, solver_options)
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
        prog, a = gains_program(H, C / N, c / (2 * N), K, P, eps_solve, linear_cost_only)
        if attempt == 0:
            check_solver_accepts(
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
        if meets_margin(margin, epsilon):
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


def add_epigraph_cost(prog, a, H, B, c0):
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
