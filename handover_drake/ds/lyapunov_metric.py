"""A learned Lyapunov metric ``P`` (``metric="learned"``): ``W = ½ ξᵀ P ξ`` decreasing
along the demonstrations, found before the gains are fitted with ``P`` fixed."""

from __future__ import annotations

import time

import numpy as np
from pydrake.solvers import MathematicalProgram

from handover_drake.ds.pairs import check_training_data, evenly_spaced_indices
from handover_drake.ds.solvers import make_solver
from handover_drake.errors import SolverError

#: Lyapunov metrics (``metric``): ``P = I`` (Theorem 1's W) or learned from the data.
METRICS = ("identity", "learned")

#: Largest condition number of a learned metric P.
MAX_METRIC_CONDITION = 100.0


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
    idx = idx[evenly_spaced_indices(idx.size, max_samples)]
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
