"""The stability certificate of Theorems 1 and 2: margin, Lyapunov functions, Ẇ checks."""

from __future__ import annotations

import numpy as np

from handover_drake.errors import ModelError
from handover_drake.geometry import as_unit_quaternions, as_vectors


def symmetric_parts(gains) -> np.ndarray:
    """``(A^k + A^kᵀ)/2`` of gains (K, d, d)."""
    A = np.asarray(gains, dtype=float)
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def stability_margin(gains) -> float:
    """``max_k λ_max((A^k + A^kᵀ)/2)`` (conditions 6 and 9); negative means stable gains."""
    return float(np.linalg.eigvalsh(symmetric_parts(gains)).max())


def component_margins(gains) -> np.ndarray:
    """``λ_max((A^k + A^kᵀ)/2)`` of every component, shape (K,)."""
    return np.linalg.eigvalsh(symmetric_parts(gains)).max(axis=-1)


def _hemisphere_aligned(Q, Q_d):
    """``Q`` or ``-Q``, whichever is closer to ``Q_d`` (the sign e_o of eq. 31 uses)."""
    dot = np.sum(Q * Q_d, axis=-1, keepdims=True)
    return np.where(dot < 0.0, -Q, Q)


def lyapunov_fixed_target(p, Q, p_d, Q_d) -> np.ndarray:
    """``W = ½ p̃ᵀp̃ + (Q - Q_d)ᵀ(Q - Q_d)`` (eq. 7) of Theorem 1.

    ``Q`` is taken on the hemisphere of ``Q_d`` (``Q·Q_d ≥ 0``), the sign for which
    the orientation error of eq. 31 is ``e_o = J_Qᵀ (Q - Q_d)`` (eq. 33), so that
    ``Ẇ = ξᵀ f̂(ξ)`` holds. Shape ``(...)``.
    """
    p = as_vectors(p, "position")
    p_d = as_vectors(p_d, "target position")
    Q = as_unit_quaternions(Q, "quaternion", tol=1e-6)
    Q_d = as_unit_quaternions(Q_d, "target quaternion", tol=1e-6)
    Q = _hemisphere_aligned(Q, Q_d)
    dp = p - p_d
    dq = Q - Q_d
    return 0.5 * np.sum(dp * dp, axis=-1) + np.sum(dq * dq, axis=-1)


def lyapunov_moving_targets(p1, Q1, p2, Q2) -> np.ndarray:
    """``W`` of eq. 10 for two systems whose targets are each other (Theorem 2).

    ``W = ¼ p̃₁ᵀp̃₁ + ½ (Q₁ - Q₂)ᵀ(Q₁ - Q₂) + ¼ p̃₂ᵀp̃₂ + ½ (Q₂ - Q₁)ᵀ(Q₂ - Q₁)`` with
    ``p̃₁ = p₁ - p₂ = -p̃₂``; ``Q₁`` is taken on the hemisphere of ``Q₂``.
    """
    p1, p2 = as_vectors(p1, "position 1"), as_vectors(p2, "position 2")
    Q1 = as_unit_quaternions(Q1, "quaternion 1", tol=1e-6)
    Q2 = as_unit_quaternions(Q2, "quaternion 2", tol=1e-6)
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
    """``Ẇ = ξᵀ f̂(ξ)`` along the model's solutions (proof of Theorem 1), shape (N,)."""
    X = np.asarray(X, dtype=float)
    return np.einsum("ni,ni->n", X, model.predict(X))


def check_lyapunov_decrease(model, n_samples: int = 10_000, radius: float = 2.0, seed=0) -> dict:
    """Sample states and check ``Ẇ = ξᵀ f̂(ξ) < 0`` and the bound ``Ẇ ≤ margin ‖ξ‖²``.

    States are drawn with random directions and radii log-uniform in
    ``[10⁻³ radius, 10⁴ radius]`` (near the attractor up to very far away).
    Returns a dict with ``passed``, ``max_ratio`` (the largest ``Ẇ / ‖ξ‖²``),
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
    ratio = lyapunov_derivative(model, X) / np.sum(X * X, axis=1)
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
