"""Mirroring (ds/mirroring.py): Algorithm 1 (hard) and its continuous blend (smooth) keep
Theorem 1; smooth is continuous across the plane, hard flips the field there."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake import geometry as g
from handover_drake.ds import PoseDS, load_model, rollout
from handover_drake.ds.mirroring import (
    DEFAULT_BAND,
    blend_weight,
    mirror_signs,
    mirrored_field,
    mirroring_mode,
)
from handover_drake.ds.stability import lyapunov_fixed_target
from handover_drake.errors import HandoverError
from handover_drake.resources import default_model_path

MODEL = load_model(default_model_path())
Q_ID = np.array([1.0, 0.0, 0.0, 0.0])


def random_states(rng, n):
    """States ξ = [p̂; e_o] of random poses about an identity target: positions up to
    1 m (a third of them within 2δ of the plane), any orientation."""
    p = rng.uniform(-1.0, 1.0, size=(n, 3))
    p[: n // 3, 0] = rng.uniform(-2 * DEFAULT_BAND, 2 * DEFAULT_BAND, n // 3)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return g.pose_error(p, q, np.zeros(3), Q_ID)


def test_reflection_is_orthogonal_involutive_and_is_the_mirrored_pose_state(rng):
    M = np.diag(mirror_signs(6))
    assert_same_bits(M @ M, np.eye(6), why="products and sums of 0 and ±1 are exact")
    assert_same_bits(M, M.T, why="a diagonal matrix is its transpose")
    p, Q = rng.normal(size=(50, 3)), rng.normal(size=(50, 4))
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    xi = g.pose_error(p, Q, np.zeros(3), Q_ID)
    pm, Qm = g.mirror_pose(p, Q)
    np.testing.assert_allclose(g.pose_error(pm, Qm, np.zeros(3), Q_ID), xi @ M, atol=1e-12)
    # W (eq. 7) is invariant under the reflection (step 1 of the docstring's argument).
    np.testing.assert_allclose(lyapunov_fixed_target(pm, Qm, np.zeros(3), Q_ID),
                               lyapunov_fixed_target(p, Q, np.zeros(3), Q_ID), atol=1e-12)


def test_blend_weight_is_smooth_symmetric_and_saturates():
    x = np.linspace(-0.2, 0.2, 4001)
    w = blend_weight(x, 0.05)
    assert w[x <= -0.05].max() == 0.0 and w[x >= 0.05].min() == 1.0
    np.testing.assert_allclose(blend_weight(-x, 0.05), 1.0 - w, atol=1e-15)
    assert blend_weight(0.0, 0.05) == pytest.approx(0.5)
    assert np.all(np.diff(w) >= 0)
    # C¹: the slope is continuous and at most 3 / (2δ)
    slope = np.diff(w) / np.diff(x)
    assert slope.max() <= 1.5 / 0.05 + 1e-6 and abs(slope[0]) < 1e-9 and abs(slope[-1]) < 1e-9
    with pytest.raises(HandoverError, match="band"):
        blend_weight(0.0, 0.0)
    with pytest.raises(HandoverError, match="mirroring must be"):
        mirroring_mode("soft")


@pytest.mark.parametrize("mode", ["smooth", "hard"])
def test_W_decreases_on_10k_random_starts(rng, mode):
    """Ẇ = ξᵀ V̂(ξ) < 0 (proof of Theorem 1) with the mirrored field, on 10⁴ states."""
    xi = random_states(rng, 10_000)
    xi = xi[np.linalg.norm(xi, axis=1) > 1e-9]
    V, w = mirrored_field(MODEL.predict, xi, mode)
    Wdot = np.einsum("ni,ni->n", xi, V)
    assert np.all(Wdot < 0)
    if mode == "smooth":
        assert np.mean((w > 0) & (w < 1)) > 0.2  # many of them inside the blending band


def test_smooth_rollouts_decrease_W_and_converge(rng):
    ds = PoseDS(MODEL, mirroring="smooth")
    n = 200
    p0 = rng.uniform(-0.8, 0.8, size=(n, 3))
    p0[: n // 2, 0] = rng.uniform(-0.03, 0.03, n // 2)  # starting on the plane
    Q0 = rng.normal(size=(n, 4))
    Q0 /= np.linalg.norm(Q0, axis=1, keepdims=True)
    Q0 *= np.sign(Q0[:, :1])
    Q0 = g.quaternion_product(g.axis_angle_to_quaternion(
        0.25 * g.quaternion_to_axis_angle(Q0)), Q_ID)  # within 45° of the target
    dt = 0.01
    r = rollout(ds, p0, Q0, (np.zeros(3), Q_ID), dt=dt, duration=20.0)
    W = lyapunov_fixed_target(r.p, r.Q, np.zeros(3), Q_ID)
    # explicit Euler + exponential map: W may rise by at most the second-order term
    V2 = np.sum(r.V[:-1] ** 2, axis=-1)
    assert np.all(np.diff(W, axis=0) <= dt * dt * V2 + 1e-12)
    assert np.all(np.diff(W, axis=0) < 0)
    # Convergence to 10⁻⁴ W₀ within the 20 s: for starts in front of the target (ẑ < 0,
    # where the demonstrations are, turned by up to 45°); elsewhere only the certificate's
    # margin bounds the rate from below (‖ξ‖ falls at least as e^(−0.1 t)).
    front = p0[:, 2] < -0.1
    assert front.sum() > 50
    assert np.all(W[-1, front] < 1e-4 * W[0, front])


def _twist_along_crossing(mode, xi0, n=801):
    """V̂ along a straight path crossing the plane x̂ = 0 from -4 cm to +4 cm."""
    path = np.repeat(xi0[None], n, axis=0)
    path[:, 0] = np.linspace(-0.04, 0.04, n)  # 0.1 mm steps
    V, _ = mirrored_field(MODEL.predict, path, mode)
    return path, V


def test_smooth_twist_changes_boundedly_per_millimetre_across_the_plane(rng):
    """Along any path crossing the plane the commanded twist changes by a bounded amount
    per mm with smooth mirroring (no sign flip); Algorithm 1 jumps there."""
    worst_smooth, worst_hard = 0.0, 0.0
    for _ in range(200):
        xi0 = np.concatenate([[0.0], rng.uniform(-0.5, 0.1, 2) * [1, 1],
                              rng.uniform(-0.3, 0.3, 3)])
        xi0[2] = -abs(xi0[2]) - 0.05
        path, V = _twist_along_crossing("smooth", xi0)
        step = np.linalg.norm(np.diff(V, axis=0), axis=1) / 0.1  # per mm
        worst_smooth = max(worst_smooth, step.max())
        _, Vh = _twist_along_crossing("hard", xi0)
        worst_hard = max(worst_hard, (np.linalg.norm(np.diff(Vh, axis=0), axis=1) / 0.1).max())
        # no sign flip of v̂ₓ across the plane: on the plane it is the average of the
        # field and its reflection, and it varies continuously through it
        i0 = len(path) // 2
        assert abs(V[i0 + 1, 0] - V[i0 - 1, 0]) < 0.01
    # 3/(2δ) · ‖f̂ − M f̂ M‖ plus f̂'s own variation: a few 10⁻² (m/s or rad/s) per mm
    assert worst_smooth < 0.05
    assert worst_hard > 5 * worst_smooth  # Algorithm 1 jumps by ‖f̂ − M f̂ M‖ in one step


def test_smooth_field_is_mirror_symmetric_and_equals_hard_outside_the_band(rng):
    xi = random_states(rng, 2000)
    M = mirror_signs(6)
    V, _ = mirrored_field(MODEL.predict, xi, "smooth")
    Vm, _ = mirrored_field(MODEL.predict, xi * M, "smooth")
    np.testing.assert_allclose(Vm, V * M, atol=1e-12)
    out = np.abs(xi[:, 0]) >= DEFAULT_BAND
    Vh, _ = mirrored_field(MODEL.predict, xi[out], "hard")
    np.testing.assert_allclose(V[out], Vh, atol=1e-15)
    # PoseDS's single-state path (the control loop) agrees with the batch path
    ds = PoseDS(MODEL, mirroring="smooth")
    for x in xi[:50]:
        np.testing.assert_allclose(ds.field(x), ds.field(x[None])[0], atol=1e-12)


def test_scenario_mirroring_field():
    from handover_drake.errors import ScenarioError
    from handover_drake.scenario.config import scenario_from_yaml

    assert scenario_from_yaml("target_case: moving").mirroring == "smooth"
    assert scenario_from_yaml("mirroring: hard").mirroring == "hard"
    with pytest.raises(ScenarioError, match="mirroring 'soft' unknown"):
        scenario_from_yaml("mirroring: soft")


def test_mirror_signs_are_the_reflections_of_eq_12_to_16():
    """``M`` of the mirroring is the yz-plane reflection of geometry (Householder, eq. 12-16),
    applied to states and twists as sign patterns: the same numbers either way."""
    rng = np.random.default_rng(3)
    xi = rng.normal(size=(50, 6))
    assert_same_bits(xi * mirror_signs(6), g.mirror_state(xi),
                     why="a sign flip (multiplication by ±1) is exact")
    assert_same_bits(xi * mirror_signs(6), g.mirror_twist(xi),
                     why="a sign flip (multiplication by ±1) is exact")
    assert_same_bits(xi[:, :3] * mirror_signs(3), g.reflect_polar(xi[:, :3]),
                     why="a sign flip (multiplication by ±1) is exact")
    assert_same_bits(xi[:, :2] * mirror_signs(2), -xi[:, :2] * [1, -1],
                     why="a sign flip (multiplication by ±1) is exact")
