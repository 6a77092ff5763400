"""The pose DS: Algorithm 1 (target frame, mirroring), speed scale, rollouts, Theorem 2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tolerances import assert_same_bits, assert_within_ulp

from handover_drake import geometry as g
from handover_drake.ds import (
    GMRDynamicalSystem,
    PoseDS,
    fit_stable_ds,
    integrate_state,
    lyapunov_fixed_target,
    lyapunov_moving_targets,
    rollout,
)
from handover_drake.errors import HandoverError, ModelError

Q_ID = np.array([1.0, 0.0, 0.0, 0.0])


def random_quaternions(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def half_space_model(seed=0):
    """A nonlinear 6-D model trained on x̂ < 0 data only (curved, coupled field)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(3000, 6))
    X[:, 0] = -np.abs(X[:, 0])
    X[:, 3:] *= 0.7
    A = -np.eye(6) + 0.8 * np.roll(np.eye(6), 1, axis=1) - 0.8 * np.roll(np.eye(6), -1, axis=1)
    Y = X @ A.T * (1 + 0.5 * np.sin(2 * X[:, 1:2])) + 0.3 * X[:, :1] ** 2
    return fit_stable_ds(X, Y, n_components=4, seed=seed)


MODEL = half_space_model()


def _pose(draw_vals):
    p = np.array(draw_vals[:3])
    q = np.array(draw_vals[3:])
    return p, q / np.linalg.norm(q)


coord = st.floats(-2.0, 2.0, allow_nan=False)
quat = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(st.lists(coord, min_size=3, max_size=3), st.lists(quat, min_size=4, max_size=4))
def test_mirrored_prediction_at_a_mirrored_state_is_the_mirror_of_the_prediction(pv, qv):
    q = np.array(qv)
    # At a half turn (Δη = 0) the error quaternion's sign is a tie broken by convention
    # (geometry.canonical_hemisphere), not by the mirror: the field is not defined there.
    if np.linalg.norm(q) < 1e-3 or abs(pv[0]) < 1e-6 or abs(q[0]) < 1e-6 * np.linalg.norm(q):
        return
    p, Q = np.array(pv), q / np.linalg.norm(q)
    for mode, band in (("hard", 0.0), ("smooth", 0.05), (True, 0.05)):
        ds = PoseDS(MODEL, mirroring=mode)
        # Target at the origin with identity rotation: target frame = world frame.
        V = ds(p, Q, np.zeros(3), Q_ID)
        pm, Qm = g.mirror_pose(p, Q)
        Vm = ds(pm, Qm, np.zeros(3), Q_ID)
        np.testing.assert_allclose(Vm, g.mirror_twist(V), atol=1e-10)
        # On the trained side, outside the blending band, mirroring changes nothing.
        if p[0] < -band:
            np.testing.assert_allclose(
                V, PoseDS(MODEL, mirroring=False)(p, Q, np.zeros(3), Q_ID))


def test_algorithm_1_step_by_step(rng):
    ds = PoseDS(MODEL, mirroring="hard")
    for _ in range(50):
        p_d, Q_d = rng.normal(size=3), random_quaternions(rng, 1)[0]
        p, Q = p_d + rng.normal(size=3), random_quaternions(rng, 1)[0]
        R_d = g.quaternion_to_rotation_matrix(Q_d)
        R = g.quaternion_to_rotation_matrix(Q)
        p_hat, R_hat = R_d.T @ (p - p_d), R_d.T @ R  # step 1
        mirrored = p_hat[0] > 0  # step 2
        if mirrored:
            p_hat = p_hat * np.array([-1.0, 1, 1])
            R_hat = R_hat.copy()
            R_hat[0, 1], R_hat[0, 2], R_hat[1, 0], R_hat[2, 0] = (
                -R_hat[0, 1], -R_hat[0, 2], -R_hat[1, 0], -R_hat[2, 0])
        Q_hat = g.rotation_matrix_to_quaternion(R_hat)  # step 3
        xi = np.concatenate([p_hat, g.orientation_error(Q_hat, Q_ID)])  # step 4
        V = MODEL.predict(xi[None])[0]  # step 5
        if mirrored:  # step 6
            V = V * np.array([-1.0, 1, 1, 1, -1, -1])
        v, w = ds.twist(p, Q, p_d, Q_d)
        np.testing.assert_allclose(v, R_d @ V[:3], atol=1e-10)
        np.testing.assert_allclose(w, R_d @ V[3:], atol=1e-10)
        # The control loop's path (inputs checked by the caller) gives the same twist, up to
        # the rounding of the checked path's renormalisation of the quaternions.
        v_u, w_u = ds.twist_unchecked(p, Q, p_d, Q_d)
        np.testing.assert_allclose(v_u, v, rtol=0, atol=1e-14)
        np.testing.assert_allclose(w_u, w, rtol=0, atol=1e-14)


def test_twist_is_frame_invariant_and_scales_with_speed(rng):
    ds, fast = PoseDS(MODEL), PoseDS(MODEL, speed_scale=2.5)
    p, Q = rng.normal(size=(20, 3)), random_quaternions(rng, 20)
    p_d, Q_d = rng.normal(size=3), random_quaternions(rng, 1)[0]
    V = ds(p, Q, p_d, Q_d)
    # Moving the whole world by (R, t) moves the twists by R.
    R = g.quaternion_to_rotation_matrix(random_quaternions(rng, 1)[0])
    QR = g.rotation_matrix_to_quaternion(R)
    t = rng.normal(size=3)
    V2 = ds(p @ R.T + t, g.quaternion_product(QR, Q), R @ p_d + t, g.quaternion_product(QR, Q_d))
    np.testing.assert_allclose(V2[:, :3], V[:, :3] @ R.T, atol=1e-9)
    np.testing.assert_allclose(V2[:, 3:], V[:, 3:] @ R.T, atol=1e-9)
    np.testing.assert_allclose(fast(p, Q, p_d, Q_d), 2.5 * V, atol=1e-12)
    # The batch path equals the one-pose path.
    np.testing.assert_allclose(V[3], ds(p[3], Q[3], p_d, Q_d), atol=1e-12)
    # Q and -Q are the same rotation.
    np.testing.assert_allclose(ds(p, -Q, p_d, -Q_d), V, atol=1e-12)


def test_position_only_model(rng):
    X = rng.uniform(-1, 1, size=(1000, 3))
    model = fit_stable_ds(X, -X, n_components=2)
    ds = PoseDS(model)
    v, w = ds.twist(np.array([0.3, -0.2, 0.1]), random_quaternions(rng, 1)[0], np.zeros(3), Q_ID)
    assert_same_bits(w, 0.0, why="a position-only model commands no rotation: ω is set to 0")
    np.testing.assert_allclose(v, -np.array([0.3, -0.2, 0.1]) * np.array([1, 1, 1]), atol=0.05)
    r = rollout(ds, np.array([0.5, 0.5, 0.5]), Q_ID, (np.zeros(3), Q_ID), duration=10.0)
    assert np.linalg.norm(r.p[-1]) < 1e-3


def test_rollout_to_a_fixed_target_decreases_W_and_converges(rng):
    ds = PoseDS(MODEL)
    p_d, Q_d = np.array([0.4, 0.1, 1.0]), random_quaternions(rng, 1)[0]
    p0, Q0 = p_d + np.array([0.8, -0.5, 0.3]), random_quaternions(rng, 1)[0]
    r = rollout(ds, p0, Q0, (p_d, Q_d), dt=0.005, duration=40.0, tol=1e-3)
    assert r.converged and r.t[-1] < 40.0
    assert r.t.shape == (len(r.p),) and r.p.shape[1:] == (3,) and r.Q.shape[1:] == (4,)
    assert r.V.shape[1:] == (6,)
    np.testing.assert_allclose(np.linalg.norm(r.Q, axis=1), 1.0, atol=1e-12)
    W = lyapunov_fixed_target(r.p, r.Q, p_d, Q_d)
    assert np.all(np.diff(W) < 0)
    # Ẇ = ξᵀ V̂(ξ) (proof of Theorem 1; r.xi is the unmirrored state, V̂ the mirrored field,
    # see ds.mirroring): compare with the finite difference of W.
    Wdot = np.einsum("ti,ti->t", r.xi, ds.field(r.xi))
    np.testing.assert_allclose(np.diff(W)[:200] / 0.005, Wdot[:200], rtol=0.02,
                               atol=1e-3 * abs(Wdot[0]))


def test_rollout_follows_a_moving_target(rng):
    ds = PoseDS(MODEL)
    Q_end = g.axis_angle_to_quaternion(np.array([0.0, 0.0, 0.8]))

    def target(t):  # moves for 3 s, then stops
        s = min(t, 3.0) / 3.0
        return np.array([0.5 * s, 0.2, 1.0]), g.quaternion_product(
            g.axis_angle_to_quaternion(np.array([0.0, 0.0, 0.8 * s])), Q_ID)

    r = rollout(ds, np.array([-0.6, 0.6, 0.8]), Q_ID, target, dt=0.01, duration=25.0)
    np.testing.assert_allclose(r.target_p[-1], [0.5, 0.2, 1.0])
    assert np.linalg.norm(r.p[-1] - [0.5, 0.2, 1.0]) < 1e-3
    assert np.linalg.norm(g.orientation_error(r.Q[-1], Q_end)) < 1e-3


def test_two_systems_with_each_other_as_target_meet_theorem_2(rng):
    """Theorem 2: V₁ = f̂(ξ₁) toward pose 2 and V₂ = f̂(ξ₂) toward pose 1; W (eq. 10) decreases."""
    ds = PoseDS(MODEL)
    p1, Q1 = np.array([-0.7, 0.3, 1.0]), random_quaternions(rng, 1)[0]
    p2, Q2 = np.array([0.4, -0.2, 1.2]), random_quaternions(rng, 1)[0]
    dt, Ws = 0.002, []
    for _ in range(4000):
        Ws.append(lyapunov_moving_targets(p1, Q1, p2, Q2))
        V1, V2 = ds(p1, Q1, p2, Q2), ds(p2, Q2, p1, Q1)
        p1, Q1 = g.integrate_pose(p1, Q1, V1, dt)
        p2, Q2 = g.integrate_pose(p2, Q2, V2, dt)
    Ws = np.array(Ws)
    assert np.all(np.diff(Ws) < 1e-12)
    assert Ws[-1] < 1e-4 * Ws[0]


def test_errors(rng):
    with pytest.raises(ModelError, match="6-D"):
        PoseDS(GMRDynamicalSystem([1.0], np.zeros((1, 2)), np.eye(2)[None], -np.eye(2)[None]))
    with pytest.raises(HandoverError, match="speed_scale"):
        PoseDS(MODEL, speed_scale=0.0)
    ds = PoseDS(MODEL)
    with pytest.raises(HandoverError, match="unit quaternion"):
        ds.twist(np.zeros(3), np.array([1.0, 1.0, 0, 0]), np.ones(3), Q_ID)
    with pytest.raises(HandoverError, match="target must be"):
        rollout(ds, np.zeros(3), Q_ID, 3.0)
    with pytest.raises(HandoverError, match="dt must be"):
        rollout(ds, np.zeros(3), Q_ID, (np.ones(3), Q_ID), dt=0.0)


def test_integrate_state_of_a_2d_model(rng):
    X = rng.uniform(-1, 1, size=(1500, 2))
    Y = X @ np.array([[-1.0, -2.0], [2.0, -1.0]]).T
    model = fit_stable_ds(X, Y, n_components=2)
    t, traj = integrate_state(model, np.array([0.8, -0.4]), dt=0.01, duration=20, tol=1e-4)
    assert traj.shape == (len(t), 2) and np.linalg.norm(traj[-1]) <= 1e-4
    assert np.all(np.diff(np.sum(traj**2, axis=1)) < 0)
    t, batch = integrate_state(model, rng.uniform(-5, 5, size=(50, 2)), duration=30)
    assert batch.shape == (len(t), 50, 2) and np.abs(batch[-1]).max() < 1e-6
    with pytest.raises(ModelError, match="2 entries"):
        integrate_state(model, np.zeros(3))


POSITION_MODEL = fit_stable_ds(
    np.random.default_rng(3).uniform(-1, 1, size=(1000, 3)) * np.array([0.5, 1.0, 1.0])
    - np.array([0.5, 0.0, 0.0]),
    -np.random.default_rng(3).uniform(-1, 1, size=(1000, 3)), n_components=3, seed=0)


@pytest.mark.parametrize("mirroring", ["smooth", "hard", "off"])
@pytest.mark.parametrize("model", [MODEL, POSITION_MODEL], ids=["pose", "position"])
def test_one_pose_closed_form_path_equals_the_batch_path(model, mirroring, rng):
    """twist_one (floats, the simulation's path) and the vectorised twist agree to 1e-12 on
    random poses, many of them in the mirroring band |x̂| < δ and on both sides of it."""
    ds = PoseDS(model, mirroring=mirroring, speed_scale=1.7)
    n = 400
    p_d, Q_d = rng.normal(size=(n, 3)), random_quaternions(rng, n)
    Q = random_quaternions(rng, n)
    p_hat = rng.normal(scale=0.3, size=(n, 3))
    p_hat[: n // 2, 0] = rng.uniform(-0.08, 0.08, size=n // 2)  # in and around the band
    p = p_d + np.einsum("nij,nj->ni", g.quaternion_to_rotation_matrix(Q_d), p_hat)
    v, w = ds.twist(p, Q, p_d, Q_d)
    weights = ds.mirror_weight(p, Q, p_d, Q_d)
    if mirroring == "smooth":
        assert np.sum((weights > 0) & (weights < 1)) > 50  # the blend itself is exercised
    if mirroring != "off":
        assert np.sum(weights == 1.0) > 50 and np.sum(weights == 0.0) > 50
    for i in range(n):
        V = ds.twist_one(p[i], Q[i], p_d[i], Q_d[i])
        assert V.shape == (6,)
        np.testing.assert_allclose(V[:3], v[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(V[3:], w[i], rtol=0, atol=1e-12)
        if model.dim == 3:
            assert np.all(V[3:] == 0.0)
    # The one-pose state is the batch path's state.
    from handover_drake.ds.pose_ds import target_frame_state_one

    xi = ds.raw_state(p, Q, p_d, Q_d)
    for i in range(0, n, 7):
        _, xi_one = target_frame_state_one(p[i], Q[i], p_d[i], Q_d[i], model.dim == 3)
        np.testing.assert_allclose(xi_one, xi[i], rtol=0, atol=1e-12)


def test_one_pose_state_at_a_half_turn_takes_the_batch_paths_sign():
    from handover_drake.ds.pose_ds import target_frame_state_one

    for eps in ([0.0, 0.6, -0.8], [-0.6, 0.0, 0.8], [0.0, 0.0, -1.0]):
        Q = np.array([0.0, *eps])
        _, xi = target_frame_state_one(np.zeros(3), Q, np.zeros(3), Q_ID)
        assert_within_ulp(xi, g.target_frame_state(np.zeros((1, 3)), Q[None],
                                                               np.zeros(3), Q_ID)[0])
        assert next(c for c in xi[3:] if c != 0.0) > 0.0
