"""The stability certificate of Theorems 1 and 2: margin, Lyapunov functions, Ẇ checks.

A learned metric ``P`` (symmetric positive definite) generalises Theorem 1's ``W``:
for a d-dimensional state ``W = ½ ξᵀ P ξ``, so along ``ξ̇ = f̂(ξ) = Σ_k h^k A^k ξ``
(``h^k ≥ 0``, ``Σ h^k = 1``, ``b^k = 0``)

    Ẇ = ξᵀ P f̂(ξ) = Σ_k h^k ξᵀ P A^k ξ = Σ_k h^k ½ ξᵀ (A^kᵀ P + P A^k) ξ ≤ λ ξᵀ P ξ = 2 λ W

with ``λ = max_k λ_max(P^-½ (A^kᵀP + PA^k)/2 P^-½)`` (the margin). ``λ ≤ -ε < 0`` gives
``W(t) ≤ W(0) e^{-2εt}``: ε is a contraction rate in 1/s. For ``P = I`` this is eq. 7's
position part and conditions (5)-(6). :func:`check_certificate` verifies it by a
second, independent eigenvalue test.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

from handover_drake.errors import ModelError
from handover_drake.geometry import as_unit_quaternions, as_vectors, quaternion_to_rotation_matrix


def symmetric_parts(gains) -> np.ndarray:
    """``(A^k + A^kᵀ)/2`` of gains (K, d, d)."""
    A = np.asarray(gains, dtype=float)
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def stability_margin(gains, metric=None) -> float:
    """``max_k λ_max(sym(P^½ A^k P^-½))`` (conditions 6 and 9 in the metric ``P``, default
    ``I``: ``max_k λ_max((A^k + A^kᵀ)/2)``); negative means stable gains."""
    return float(component_margins(gains, metric).max())


def _metric_root(metric, d):
    if metric is None:
        return np.eye(d), np.eye(d)
    P = np.asarray(metric, dtype=float)
    lam, U = np.linalg.eigh(0.5 * (P + P.T))
    if lam.min() <= 0.0:
        raise ModelError(f"the metric P must be positive definite; its smallest eigenvalue is "
                         f"{lam.min():.3g}")
    return (U * np.sqrt(lam)) @ U.T, (U / np.sqrt(lam)) @ U.T


def component_margins(gains, metric=None) -> np.ndarray:
    """``λ_max(sym(P^½ A^k P^-½))`` of every component in the metric ``P``, shape (K,)."""
    A = np.asarray(gains, dtype=float)
    R, R_inv = _metric_root(metric, A.shape[-1])
    return np.linalg.eigvalsh(symmetric_parts(R @ A @ R_inv)).max(axis=-1)


def check_certificate(gains, metric=None, epsilon: float = 0.0, offsets=None) -> dict:
    """Independent check of ``A^kᵀ P + P A^k ⪯ -2εP`` and ``P ≻ 0`` (and ``b^k = 0``).

    Unlike :func:`stability_margin` (a symmetric eigenproblem of ``P^½ A P^-½``), this
    solves the generalised symmetric eigenproblem ``(A^kᵀP + PA^k)/2 v = λ P v`` with
    ``scipy.linalg.eigh`` and checks the eigenvalues of ``P`` itself. Returns ``passed``,
    the largest generalised eigenvalue ``margin`` and the smallest eigenvalue of ``P``.
    """
    A = np.asarray(gains, dtype=float)
    d = A.shape[-1]
    P = np.eye(d) if metric is None else 0.5 * (np.asarray(metric, float) + np.asarray(metric).T)
    p_min = float(np.linalg.eigvalsh(P).min())
    if p_min <= 0.0:
        return {"passed": False, "margin": float("nan"), "metric_min_eigenvalue": p_min}
    lam = [eigh(0.5 * (Ak.T @ P + P @ Ak), P, eigvals_only=True).max() for Ak in A]
    margin = float(max(lam))
    no_offsets = offsets is None or not np.any(np.asarray(offsets) != 0.0)
    return {
        "passed": bool(margin <= -epsilon * (1.0 - 1e-7) and margin < 0.0 and no_offsets),
        "margin": margin,
        "metric_min_eigenvalue": p_min,
    }


def _hemisphere_aligned(Q, Q_d):
    """``Q`` or ``-Q``, whichever is closer to ``Q_d`` (the sign e_o of eq. 31 uses)."""
    dot = np.sum(Q * Q_d, axis=-1, keepdims=True)
    return np.where(dot < 0.0, -Q, Q)


def lyapunov_fixed_target(p, Q, p_d, Q_d, metric=None) -> np.ndarray:
    """``W = ½ p̃ᵀp̃ + (Q - Q_d)ᵀ(Q - Q_d)`` (eq. 7) of Theorem 1.

    ``Q`` is taken on the hemisphere of ``Q_d`` (``Q·Q_d ≥ 0``), the sign for which
    the orientation error of eq. 31 is ``e_o = J_Qᵀ (Q - Q_d)`` (eq. 33), so that
    ``Ẇ = ξᵀ f̂(ξ)`` holds. With a learned ``metric`` (a model's ``metric``, 6×6, or its
    3×3 position block ``P_p``) the position term is ``½ p̂ᵀ P_p p̂`` with ``p̂ = R_dᵀ p̃``
    the error in the target frame, and ``Ẇ = ξᵀ D f̂(ξ)`` (see
    :func:`handover_drake.ds.lyapunov_metric.metric_for_state`). Shape ``(...)``.
    """
    p = as_vectors(p, "position")
    p_d = as_vectors(p_d, "target position")
    Q = as_unit_quaternions(Q, "quaternion")
    Q_d = as_unit_quaternions(Q_d, "target quaternion")
    Q = _hemisphere_aligned(Q, Q_d)
    dp = p - p_d
    dq = Q - Q_d
    if metric is None:
        return 0.5 * np.sum(dp * dp, axis=-1) + np.sum(dq * dq, axis=-1)

    P = np.asarray(metric, float)[:3, :3]
    p_hat = np.einsum("...ji,...j->...i", quaternion_to_rotation_matrix(Q_d), dp)
    return 0.5 * np.einsum("...i,ij,...j->...", p_hat, P, p_hat) + np.sum(dq * dq, axis=-1)


def lyapunov_moving_targets(p1, Q1, p2, Q2) -> np.ndarray:
    """``W`` of eq. 10 for two systems whose targets are each other (Theorem 2).

    ``W = ¼ p̃₁ᵀp̃₁ + ½ (Q₁ - Q₂)ᵀ(Q₁ - Q₂) + ¼ p̃₂ᵀp̃₂ + ½ (Q₂ - Q₁)ᵀ(Q₂ - Q₁)`` with
    ``p̃₁ = p₁ - p₂ = -p̃₂``; ``Q₁`` is taken on the hemisphere of ``Q₂``.
    """
    p1, p2 = as_vectors(p1, "position 1"), as_vectors(p2, "position 2")
    Q1 = as_unit_quaternions(Q1, "quaternion 1")
    Q2 = as_unit_quaternions(Q2, "quaternion 2")
    Q1 = _hemisphere_aligned(Q1, Q2)
    p1t, p2t = p1 - p2, p2 - p1
    dq12, dq21 = Q1 - Q2, Q2 - Q1
    return (
        0.25 * np.sum(p1t * p1t, -1)
        + 0.5 * np.sum(dq12 * dq12, -1)
        + 0.25 * np.sum(p2t * p2t, -1)
        + 0.5 * np.sum(dq21 * dq21, -1)
    )


def lyapunov_derivative(model, X) -> np.ndarray:
    """``Ẇ = ξᵀ P f̂(ξ)`` along the model's solutions (proof of Theorem 1; ``P`` the model's
    metric, the identity unless learned), shape (N,)."""
    X = np.asarray(X, dtype=float)
    P = getattr(model, "metric", None)
    PX = X if P is None else X @ np.asarray(P).T
    return np.einsum("ni,ni->n", PX, model.predict(X))


def check_lyapunov_decrease(model, n_samples: int = 10_000, radius: float = 2.0, seed=0) -> dict:
    """Sample states and check ``Ẇ = ξᵀ P f̂(ξ) < 0`` and the bound ``Ẇ ≤ margin ξᵀPξ``.

    States are drawn with random directions and radii log-uniform in
    ``[10⁻³ radius, 10⁴ radius]`` (near the attractor up to very far away).
    Returns a dict with ``passed``, ``max_ratio`` (the largest ``Ẇ / ξᵀPξ``),
    ``margin`` and ``n_samples``.
    """
    if n_samples < 1:
        raise ModelError(f"n_samples must be ≥ 1; got {n_samples}")
    rng = np.random.default_rng(seed)
    d = model.dim
    u = rng.normal(size=(n_samples, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = radius * 10.0 ** rng.uniform(-3.0, 4.0, size=(n_samples, 1))
    X = u * r
    P = getattr(model, "metric", None)
    PX = X if P is None else X @ np.asarray(P).T
    ratio = lyapunov_derivative(model, X) / np.sum(X * PX, axis=1)
    margin = model.stability_margin()
    has_offsets = bool(np.any(model.offsets != 0.0))
    max_ratio = float(ratio.max())
    passed = bool(max_ratio < 0.0 and not has_offsets)
    return {
        "passed": passed,
        "max_ratio": max_ratio,
        "margin": margin,
        "bound_holds": bool(max_ratio <= margin + 1e-9 * max(1.0, abs(margin))),
        "n_samples": int(n_samples),
    }


#: Relative slack by which a solved margin may miss ``-ε`` (the solvers' rounding) and
#: still meet it: :func:`meets_margin`.
MARGIN_RTOL = 1e-9


def meets_margin(margin: float, epsilon: float) -> bool:
    """Whether a solved ``margin`` is at most ``-ε``, up to :data:`MARGIN_RTOL` of ε."""
    return bool(margin <= -epsilon * (1.0 - MARGIN_RTOL))
