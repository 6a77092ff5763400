"""6-D pose DS learned from the real kinesthetic demonstrations in data/robottasks.

9 demonstrations × 1000 samples × (px, py, pz, qw, qx, qy, qz) per task, positions in cm
(converted to m here); the sampling rate is not stated by the source, 100 Hz is assumed
(it scales the velocities only). The target of each demonstration is its final pose.
Training pairs follow the contract: ξ = target_frame_state(p, Q, p_d, Q_d) and
V̂ = [R_dᵀ v; R_dᵀ ω] from twists_from_poses + moving_average.
"""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake import geometry as g
from handover_drake.data import load_demonstrations, training_pairs
from handover_drake.ds import (
    FitOptions,
    PoseDS,
    check_lyapunov_decrease,
    fit_stable_ds,
    lyapunov_fixed_target,
    rollout,
)
from handover_drake.ds.pairs import mirror_into_half_space

TASKS = ("pouring", "openbox", "bottle2shelf", "platestandingtolying")
ASSUMED_RATE_HZ = 100.0


def robottask_pairs(path):
    """The package's training pairs (ξ, V̂) of a RoboTasks file, and each demonstration's
    target pose: its loader (cm -> m, scalar-first quaternions) and section 4.1's pairs."""
    demos = load_demonstrations(path, "robottasks")
    X, Y = training_pairs(demos, filter_window=5)
    return X, Y, [(d.target_p, d.target_Q) for d in demos]


def contract_pairs(path, window=5):
    """The same pairs written out from the contract, from the raw array (a reference)."""
    demos = np.load(path)
    X, Y = [], []
    for demo in demos:
        p = demo[:, :3] / 100.0  # cm -> m
        Q = g.make_sign_continuous(g.as_unit_quaternions(demo[:, 3:]))
        t = np.arange(len(p)) / ASSUMED_RATE_HZ
        V = g.moving_average(g.twists_from_poses(t, p, Q), window)
        p_d, Q_d = p[-1], Q[-1]
        R_d = g.quaternion_to_rotation_matrix(Q_d)
        X.append(g.target_frame_state(p[:-1], Q[:-1], p_d, Q_d))
        Y.append(np.concatenate([V[:, :3] @ R_d, V[:, 3:] @ R_d], axis=1))
    return np.concatenate(X), np.concatenate(Y)


def half_space_reference(X, Y):
    """Samples with x̂ > 0 mirrored into x̂ < 0 (eq. 12, 14 for ξ; eq. 15, 16 for V̂)."""
    right = X[:, 0] > 0
    return (np.where(right[:, None], g.mirror_state(X), X),
            np.where(right[:, None], g.mirror_twist(Y), Y))


def random_starts(rng, p_d, Q_d, n=1000, n_near_180=50):
    """Positions within ±2 m of the target; orientations uniform, plus some 179.9-180° away."""
    p0 = p_d + rng.uniform(-2.0, 2.0, size=(n, 3))
    Q0 = rng.normal(size=(n, 4))
    Q0 /= np.linalg.norm(Q0, axis=1, keepdims=True)
    axes = rng.normal(size=(n_near_180, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.pi - rng.uniform(0.0, 2e-3, size=(n_near_180, 1))
    Q0[:n_near_180] = g.quaternion_product(g.axis_angle_to_quaternion(axes * angles), Q_d)
    return p0, Q0


def check_rollouts_converge(ds, p_d, Q_d, rng, dt, duration, strict_w=False, chunk=1000):
    """1000 rollouts from :func:`random_starts` all reach ‖ξ‖ ≤ 1e-3 and W (eq. 7) falls.

    Rolled out ``chunk`` starts at a time (a small chunk bounds the memory of long runs).
    Returns the initial positions.
    """
    p0, Q0 = random_starts(rng, p_d, Q_d)
    for s in range(0, len(p0), chunk):
        r = rollout(ds, p0[s : s + chunk], Q0[s : s + chunk], (p_d, Q_d), dt=dt,
                    duration=duration, tol=1e-3)
        assert r.converged.shape == (len(p0[s : s + chunk]),)
        assert r.converged.all(), f"{(~r.converged).sum()} rollouts did not converge"
        W = lyapunov_fixed_target(r.p, r.Q, p_d, Q_d, metric=ds.model.metric)
        assert np.all(W[-1] < 1e-5 * W[0])
        if strict_w:
            # Ẇ = ξᵀ P V̂(ξ) < 0 at every visited state (r.xi is the state before mirroring,
            # V̂ the field with the DS's mirroring, P the model's Lyapunov metric)
            xi = r.xi.reshape(-1, 6)
            xi = xi[np.linalg.norm(xi, axis=1) > 0]
            assert np.all(np.einsum("ni,ni->n", xi @ ds.model.metric, ds.field(xi)) < 0)
            # and the discrete W (explicit Euler + exponential map) rises at most by the
            # second-order term of a step: ΔW - dt ξᵀDV ≤ dt² λ_max(D) ‖V‖² with dt ξᵀDV < 0.
            V2 = np.sum(r.V[:-1] ** 2, axis=-1)
            lam = max(1.0, float(np.linalg.eigvalsh(ds.model.metric).max()))
            assert np.all(np.diff(W, axis=0) <= lam * dt * dt * V2 + 1e-15)
        del r
    return p0


@pytest.fixture(scope="module")
def pouring(repo_data):
    X, Y, targets = robottask_pairs(repo_data / "robottasks" / "pouring.npy")
    return X, Y, targets


def test_package_pairs_and_mirroring_follow_the_contract(repo_data, pouring):
    X, Y, targets = pouring
    Xc, Yc = contract_pairs(repo_data / "robottasks" / "pouring.npy")
    np.testing.assert_allclose(X, Xc, atol=1e-12)
    np.testing.assert_allclose(Y, Yc, atol=1e-9)
    raw = np.load(repo_data / "robottasks" / "pouring.npy")
    np.testing.assert_allclose(targets[3][0], raw[3, -1, :3] / 100.0)
    Xh, Yh = mirror_into_half_space(X, Y)
    Xr, Yr = half_space_reference(X, Y)
    assert 0.1 < np.mean(X[:, 0] > 0) < 0.9  # both sides occur, so mirroring matters
    np.testing.assert_allclose(Xh, Xr, atol=1e-15)
    np.testing.assert_allclose(Yh, Yr, atol=1e-15)


def test_pouring_model_is_stable_and_all_1000_rollouts_converge(pouring):
    X, Y, targets = pouring
    assert X.shape == (9 * 999, 6)
    model = fit_stable_ds(X, Y, n_components=6, seed=0)
    assert model.stability_margin() <= -1e-3
    assert check_lyapunov_decrease(model, seed=1)["passed"]
    p_d, Q_d = targets[0]
    ds = PoseDS(model, mirroring=False)
    check_rollouts_converge(ds, p_d, Q_d, np.random.default_rng(0), dt=0.03, duration=150.0)
    # The learned field is a real fit: far better than no motion, close to plain GMR.
    assert model.info["rmse"] < 0.6 * np.sqrt(np.mean(np.sum(Y * Y, axis=1)))


def test_mirrored_half_space_model_converges_from_both_sides(pouring):
    X, Y, targets = pouring
    Xh, Yh = mirror_into_half_space(X, Y)
    assert np.all(Xh[:, 0] <= 0)
    model = fit_stable_ds(Xh, Yh, n_components=4, seed=0)
    assert model.stability_margin() <= -1e-3
    p_d, Q_d = targets[3]
    ds = PoseDS(model, mirroring=True)
    p0 = check_rollouts_converge(ds, p_d, Q_d, np.random.default_rng(1), dt=0.03,
                                 duration=150.0)
    R_d = g.quaternion_to_rotation_matrix(Q_d)
    x_hat0 = (p0 - p_d) @ R_d[:, 0]
    assert (x_hat0 > 0).sum() > 300 and (x_hat0 < 0).sum() > 300  # both sides were tested


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("method", ["sdp", "seds"])
def test_every_task_full_and_mirrored_converge_with_small_steps(repo_data, task, method):
    X, Y, targets = robottask_pairs(repo_data / "robottasks" / f"{task}.npy")
    rng = np.random.default_rng(5)
    sub = rng.choice(len(X), 3000, replace=False) if method == "seds" else slice(None)
    options = FitOptions(max_iterations=100)  # SEDS's iterations (sdp has none)
    full = fit_stable_ds(X[sub], Y[sub], n_components=6, method=method, options=options)
    Xh, Yh = mirror_into_half_space(X, Y)
    half = fit_stable_ds(Xh[sub], Yh[sub], n_components=4, method=method, options=options)
    p_d, Q_d = targets[0]
    for model, mirroring in ((full, False), (half, True)):
        assert model.stability_margin() <= -1e-3
        rho = np.abs(np.linalg.eigvals(model.gains)).max()
        check_rollouts_converge(PoseDS(model, mirroring=mirroring), p_d, Q_d, rng,
                                dt=min(0.01, 0.2 / rho), duration=200.0, strict_w=True,
                                chunk=100)
