"""The certificate of Theorems 1-2: margin, W of eq. 7 and eq. 10, Ẇ = ξᵀ f̂(ξ) < 0."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake import geometry as g
from handover_drake.ds import (
    GMRDynamicalSystem,
    check_lyapunov_decrease,
    lyapunov_derivative,
    lyapunov_fixed_target,
    lyapunov_moving_targets,
    stability_margin,
)
from handover_drake.ds.stability import component_margins


def unit(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_margin_is_the_largest_eigenvalue_of_the_symmetric_parts(rng):
    A = rng.normal(size=(5, 4, 4))
    expected = max(np.linalg.eigvalsh((a + a.T) / 2).max() for a in A)
    assert stability_margin(A) == pytest.approx(expected)
    assert component_margins(A).max() == pytest.approx(expected)
    # A skew part does not change it.
    S = rng.normal(size=(5, 4, 4))
    assert stability_margin(A + S - np.swapaxes(S, 1, 2)) == pytest.approx(expected)


def test_W_eq7_is_positive_definite_and_sign_invariant(rng):
    p, Q = rng.normal(size=(500, 3)), unit(rng, 500)
    p_d, Q_d = rng.normal(size=3), unit(rng, 1)[0]
    W = lyapunov_fixed_target(p, Q, p_d, Q_d)
    assert np.all(W > 0)
    np.testing.assert_allclose(lyapunov_fixed_target(p, -Q, p_d, Q_d), W)
    assert lyapunov_fixed_target(p_d, Q_d, p_d, Q_d) == 0.0
    assert lyapunov_fixed_target(p_d, -Q_d, p_d, Q_d) == 0.0
    # The potential dominates e_oᵀe_o (proof of Theorem 1).
    e_o = g.orientation_error(Q, Q_d)
    assert np.all(W - 0.5 * np.sum((p - p_d) ** 2, 1) >= np.sum(e_o * e_o, 1) - 1e-12)


def test_W_eq10_is_symmetric_and_zero_only_when_the_poses_meet(rng):
    p1, Q1, p2, Q2 = rng.normal(size=(50, 3)), unit(rng, 50), rng.normal(size=(50, 3)), unit(
        rng, 50)
    W = lyapunov_moving_targets(p1, Q1, p2, Q2)
    np.testing.assert_allclose(W, lyapunov_moving_targets(p2, Q2, p1, Q1))
    # ¼ + ¼ of ‖p̃‖² and ½ + ½ of ‖ΔQ‖²: the same value as eq. 7 for the pair.
    np.testing.assert_allclose(W, lyapunov_fixed_target(p1, Q1, p2, Q2))
    assert np.all(W > 0)
    assert lyapunov_moving_targets(p1[0], Q1[0], p1[0], -Q1[0]) == 0.0


def test_W_derivative_equals_xi_dot_f_for_the_pose_kinematics(rng):
    """Ẇ = p̃ᵀ v + (Q - Q_d)ᵀ J_Q ω = ξᵀ V (eq. 29, 33) for ANY twist, ξ in one frame."""
    p, Q = rng.normal(size=(200, 3)), unit(rng, 200)
    p_d, Q_d = np.zeros(3), np.array([1.0, 0, 0, 0])
    V = rng.normal(size=(200, 6))
    dt = 1e-6
    p2, Q2 = g.integrate_pose(p, Q, V, dt)
    dW = (lyapunov_fixed_target(p2, Q2, p_d, Q_d) - lyapunov_fixed_target(p, Q, p_d, Q_d)) / dt
    xi = g.pose_error(p, Q, p_d, Q_d)
    np.testing.assert_allclose(dW, np.sum(xi * V, axis=1), rtol=1e-4, atol=1e-5)


def test_sampled_Wdot_check(rng):
    d, K = 6, 3
    cov = np.stack([np.eye(d)] * K)
    S = rng.normal(size=(K, d, d))
    stable = S - np.swapaxes(S, 1, 2) - 0.2 * np.eye(d)
    model = GMRDynamicalSystem(np.ones(K) / K, rng.normal(size=(K, d)), cov, stable)
    report = check_lyapunov_decrease(model, n_samples=20_000, seed=1)
    assert report["passed"] and report["bound_holds"]
    assert report["max_ratio"] <= -0.2 + 1e-9
    X = rng.normal(size=(100, d))
    np.testing.assert_allclose(lyapunov_derivative(model, X),
                               np.sum(X * model.predict(X), axis=1))
    # One component with an unstable direction, placed where it dominates: detected.
    bad = stable.copy()
    bad[0] += 0.5 * np.eye(d)
    model_bad = GMRDynamicalSystem(np.ones(K) / K, np.zeros((K, d)), cov * [[[5.0]], [[1]], [[1]]],
                                   bad)
    assert model_bad.stability_margin() > 0
    assert not check_lyapunov_decrease(model_bad, n_samples=20_000, seed=1)["passed"]
    # Offsets violate condition (5) even with negative definite gains.
    with_b = GMRDynamicalSystem(np.ones(K) / K, model.means, cov, stable, np.ones((K, d)))
    assert not check_lyapunov_decrease(with_b, seed=1)["passed"]
