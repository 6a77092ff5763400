"""Stability under stress: 10,000 random starts of the pose DS (Theorem 1) and two DS
converging on each other (Theorem 2), all rollouts integrated together (vectorised).

``W`` is computed here from its definition (eq. 7, eq. 10) in the WORLD frame, and its
time derivative ``Ẇ = p̃ᵀv + 2(Q - Q_d)ᵀQ̇`` from the world-frame twist the pose DS
returns (``Q̇ = ½ J_Q ω``, eq. 28-29), independently of the target-frame state the
model sees. Two things are checked along every rollout:

* ``Ẇ < 0`` at every visited pose that has not converged (the continuous-time
  statement of the theorems), and
* the sampled ``W`` never rises by more than the explicit integrator's second-order
  term: ``W_{k+1} - W_k ≤ Δt Ẇ_k + ½ Δt² ‖V_k‖²``. (The certificate's margin ε = 10⁻³
  lets the field be nearly tangent to W's level sets in places, so an explicit Euler
  step (20 ms here) can overshoot by that term; in continuous time W decreases strictly.)
"""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake.ds import PoseDS, load_model
from handover_drake.geometry import (
    axis_angle_to_quaternion,
    express_in_target_frame,
    integrate_pose,
    quaternion_product,
    quaternion_rate,
)
from handover_drake.resources import default_model_path

DT = 0.02  # s, the rollout step
MAX_STEPS = 3000  # 60 s: a rollout that has not converged by then fails
CONVERGED = 1e-6  # W below which a rollout has converged: ‖p̃‖ < 1.5 mm, angle < 0.12°
N_STARTS = 10_000


@pytest.fixture(scope="module")
def model():
    return load_model(default_model_path())


def random_quaternions(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def random_starts(rng, n):
    """Targets anywhere, starts up to ±2 m away in any orientation; a fifth of them
    within 3° of a half turn from the target."""
    p_d = rng.uniform(-0.5, 0.5, (n, 3))
    Q_d = random_quaternions(rng, n)
    p = p_d + rng.uniform(-2.0, 2.0, (n, 3))
    Q = random_quaternions(rng, n)
    near_half_turn = rng.random(n) < 0.2
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.pi - rng.uniform(0.0, np.radians(3.0), n)
    Q_half = quaternion_product(Q_d, axis_angle_to_quaternion(axis * angle[:, None]))
    Q = np.where(near_half_turn[:, None], Q_half, Q)
    return p, Q, p_d, Q_d, near_half_turn


def aligned(Q, Q_d):
    """``Q`` on the hemisphere of ``Q_d`` (the sign for which e_o = J_Qᵀ(Q - Q_d), eq. 33)."""
    return np.where(np.sum(Q * Q_d, axis=1, keepdims=True) < 0.0, -Q, Q)


def lyapunov_eq7(p, Q, p_d, Q_d):
    """``W = ½ p̃ᵀp̃ + (Q - Q_d)ᵀ(Q - Q_d)`` (eq. 7) and the aligned ``Q``."""
    Qa = aligned(Q, Q_d)
    return 0.5 * np.sum((p - p_d) ** 2, axis=1) + np.sum((Qa - Q_d) ** 2, axis=1), Qa


def lyapunov_rate_eq7(p, Qa, p_d, Q_d, V):
    """``Ẇ = p̃ᵀv + 2(Q - Q_d)ᵀ Q̇`` with ``Q̇ = ½ J_Q ω`` (target fixed)."""
    Qdot = quaternion_rate(Qa, V[:, 3:])
    return np.sum((p - p_d) * V[:, :3], axis=1) + 2.0 * np.sum((Qa - Q_d) * Qdot, axis=1)


def test_default_model_is_certified(model):
    assert model.dim == 6
    assert model.stability_margin() < 0.0
    assert not np.any(model.offsets)


@pytest.mark.parametrize("mirroring, n_starts", [
    (True, N_STARTS),
    (False, 1000),  # the default run; all 10,000 below with `make test-all`
    pytest.param(False, N_STARTS, marks=pytest.mark.slow),
])
def test_random_starts_converge_with_W_decreasing(model, mirroring, n_starts):
    """``n_starts`` random starts (10,000 with mirroring; without, 1,000 by default and
    10,000 in the slow run) all converge with ``Ẇ < 0``."""
    rng = np.random.default_rng(2024 + mirroring)
    pose_ds = PoseDS(model, mirroring=mirroring)
    p, Q, p_d, Q_d, near_half_turn = random_starts(rng, n_starts)
    p_hat, _ = express_in_target_frame(p, Q, p_d, Q_d)
    mirrored_side = p_hat[:, 0] > 0.0
    assert 0.4 < mirrored_side.mean() < 0.6 and near_half_turn.sum() > 0.15 * n_starts

    active = np.arange(n_starts)
    steps_to_converge = np.full(n_starts, -1)
    worst_rate = np.full(n_starts, -np.inf)  # max over the path of Ẇ / W
    worst_excess = np.full(n_starts, -np.inf)  # max of ΔW - (Δt Ẇ + ½ Δt² ‖V‖²)
    W, Qa = lyapunov_eq7(p, Q, p_d, Q_d)
    W0 = W.copy()
    for step in range(MAX_STEPS):
        V = pose_ds(p, Q, p_d[active], Q_d[active])
        W_dot = lyapunov_rate_eq7(p, Qa, p_d[active], Q_d[active], V)
        worst_rate[active] = np.maximum(worst_rate[active], W_dot / W)
        p, Q = integrate_pose(p, Q, V, DT)
        W_next, Qa = lyapunov_eq7(p, Q, p_d[active], Q_d[active])
        excess = (W_next - W) - (DT * W_dot + 0.5 * DT**2 * np.sum(V * V, axis=1))
        worst_excess[active] = np.maximum(worst_excess[active], excess)
        W = W_next
        done = W < CONVERGED
        steps_to_converge[active[done]] = step + 1
        keep = ~done
        active, p, Q, Qa, W = active[keep], p[keep], Q[keep], Qa[keep], W[keep]
        if active.size == 0:
            break
    assert active.size == 0, (
        f"{active.size} of {n_starts} rollouts had not converged after {MAX_STEPS * DT:.0f} s"
    )
    assert np.all(worst_rate < 0.0), f"Ẇ ≥ 0 somewhere: max Ẇ/W = {worst_rate.max():.3g}"
    assert np.all(worst_excess <= 1e-9 * np.maximum(W0, 1.0)), (
        f"W rose beyond the integrator's Δt² term by {worst_excess.max():.3g}"
    )
    # both sides of the yz-plane and the half turns converged (reported on failure)
    assert steps_to_converge.min() > 0


def lyapunov_eq10(p1, Q1, p2, Q2):
    """``W`` of eq. 10: ¼‖p̃₁‖² + ½‖Q₁ - Q₂‖² + ¼‖p̃₂‖² + ½‖Q₂ - Q₁‖², Q₁ aligned with Q₂."""
    Q1a = aligned(Q1, Q2)
    dp = p1 - p2
    dq = Q1a - Q2
    return 0.5 * np.sum(dp * dp, axis=1) + np.sum(dq * dq, axis=1), Q1a


def test_two_ds_of_theorem_2_converge_to_one_pose(model):
    n = 1000
    rng = np.random.default_rng(7)
    pose_ds = PoseDS(model)
    p1, Q1, p2, Q2, _ = random_starts(rng, n)
    W, Q1a = lyapunov_eq10(p1, Q1, p2, Q2)
    W0 = W.copy()
    worst_rate = -np.inf
    worst_excess = -np.inf
    for _ in range(MAX_STEPS):
        V1 = pose_ds(p1, Q1, p2, Q2)  # each system's target is the other's current pose
        V2 = pose_ds(p2, Q2, p1, Q1)
        Q2_dot = quaternion_rate(Q2, V2[:, 3:])
        Q1_dot = quaternion_rate(Q1a, V1[:, 3:])
        W_dot = np.sum((p1 - p2) * (V1[:, :3] - V2[:, :3]), axis=1) + 2.0 * np.sum(
            (Q1a - Q2) * (Q1_dot - Q2_dot), axis=1
        )
        still_moving = W > CONVERGED
        if not np.any(still_moving):
            break
        worst_rate = max(worst_rate, float(np.max(W_dot[still_moving] / W[still_moving])))
        p1, Q1 = integrate_pose(p1, Q1, V1, DT)
        p2, Q2 = integrate_pose(p2, Q2, V2, DT)
        W_next, Q1a = lyapunov_eq10(p1, Q1, p2, Q2)
        second_order = 0.5 * DT**2 * (np.sum(V1 * V1, axis=1) + np.sum(V2 * V2, axis=1))
        excess = (W_next - W) - (DT * W_dot + 2.0 * second_order)
        worst_excess = max(worst_excess, float(np.max(excess / np.maximum(W0, 1.0))))
        W = W_next
    assert np.all(W <= CONVERGED), (
        f"{np.sum(W > CONVERGED)} pairs had not met after {MAX_STEPS * DT} s"
    )
    assert worst_rate < 0.0
    assert worst_excess <= 1e-9
    # one pose: the same position and the same rotation
    np.testing.assert_allclose(p1, p2, atol=2e-3)
    assert np.all(np.abs(np.sum(Q1 * Q2, axis=1)) > 1.0 - 1e-6)
