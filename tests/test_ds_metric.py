"""The learned Lyapunov metric, the gating options and the validation search of the
hyper-parameters (fit_stable_ds defaults)."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import assert_same_bits, assert_within_ulp

from handover_drake.ds import FitOptions, fit_stable_ds, load_model
from handover_drake.ds.demonstrations import infer_demonstrations
from handover_drake.ds.lyapunov_metric import estimate_lyapunov_metric
from handover_drake.ds.model_io import save_model
from handover_drake.ds.sdp_gains import solve_gains_sdp
from handover_drake.ds.stability import check_certificate, check_lyapunov_decrease
from handover_drake.errors import ModelError


def loop_demos(n_demos=6, n=160, seed=0):
    """Planar demonstrations that first move AWAY from the attractor (‖ξ‖ grows), then
    come back: no P = I certificate can follow them, a learned P can."""
    rng = np.random.default_rng(seed)
    trajs = []
    for _ in range(n_demos):
        s = np.linspace(0.0, 1.0, n)
        r = (1.0 - s) * (1.0 + 1.5 * np.sin(np.pi * s)) * (1 + 0.05 * rng.normal())
        a = 0.3 + 1.2 * s + 0.05 * rng.normal()
        X = np.c_[0.3 * r * np.cos(a), 2.0 * r * np.sin(a)]
        trajs.append(X)
    dt = 0.02
    Xs = [t[:-1] for t in trajs]
    Ys = [np.diff(t, axis=0) / dt for t in trajs]
    return np.concatenate(Xs), np.concatenate(Ys), trajs, dt


def test_learned_metric_certifies_in_P_and_independent_check_agrees():
    X, Y, _, _ = loop_demos()
    model = fit_stable_ds(X, Y, n_components=4, epsilon=0.05, metric="learned", gating="state")
    P = model.metric
    assert not np.allclose(P, np.eye(2))  # the data need an anisotropic metric
    margin = model.stability_margin()
    assert margin <= -0.05 * (1 - 1e-9)
    cert = check_certificate(model.gains, P, 0.05, model.offsets)
    assert cert["passed"] and cert["margin"] == pytest.approx(margin, rel=1e-6)
    # Ẇ = ξᵀ P f̂(ξ) < 0 on samples from near to very far, bounded by margin ξᵀPξ
    chk = check_lyapunov_decrease(model, n_samples=4000, radius=2.0)
    assert chk["passed"] and chk["bound_holds"]
    # In the identity metric these gains are NOT all contracting: P is doing the work.
    assert check_certificate(model.gains, None, 0.05)["margin"] > margin


def test_certificate_check_fails_for_broken_gains():
    X, Y, _, _ = loop_demos()
    P, _ = estimate_lyapunov_metric(X, Y)
    A = -np.eye(2)[None] * 0.1
    assert check_certificate(A, P, 0.05)["passed"]
    bad = A + np.array([[[0.0, 5.0], [0.0, 0.0]]])  # strongly non-normal: grows W somewhere
    assert not check_certificate(bad, P, 0.0)["passed"]
    assert not check_certificate(A, P, 0.0, offsets=np.ones((1, 2)))["passed"]
    assert not check_certificate(A, -P)["passed"]


def test_gains_sdp_in_a_fixed_metric_meets_the_lmi():
    X, Y, _, _ = loop_demos()
    P, rep = estimate_lyapunov_metric(X, Y, max_condition=50.0)
    lam = np.linalg.eigvalsh(P)
    assert lam.max() / lam.min() <= 50.0 * (1 + 1e-6)
    assert rep["fraction_decreasing"] > rep["fraction_decreasing_identity"]
    # A field contracting in P = diag(1, 100) but not in I: A = P^-½ S P^½.
    P = np.diag([1.0, 100.0])
    S = np.array([[-1.0, 3.0], [-3.0, -1.0]])
    A = np.diag([1.0, 0.1]) @ S @ np.diag([1.0, 10.0])
    assert np.linalg.eigvalsh(A + A.T).max() > 0
    rng = np.random.default_rng(0)
    Xr = rng.normal(size=(400, 2))
    h = np.ones((400, 1))
    gains, _ = solve_gains_sdp(h, Xr, Xr @ A.T, epsilon=0.5, metric=P)
    np.testing.assert_allclose(gains[0], A, atol=1e-4)  # reachable in the metric P
    lmi = gains[0].T @ P + P @ gains[0] + 1.0 * P
    assert np.linalg.eigvalsh(lmi).max() <= 1e-7
    gains_I, _ = solve_gains_sdp(h, Xr, Xr @ A.T, epsilon=0.5)
    assert np.abs(gains_I[0] - A).max() > 1.0  # not in P = I


def test_mirror_symmetric_metric_commutes_with_the_mirror():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 6))
    A = -np.eye(6) + 0.8 * np.diag(np.ones(5), 1)
    Y = X @ A.T
    P, _ = estimate_lyapunov_metric(X, Y, mirror_symmetric=True)
    M = np.diag([-1.0, 1, 1, 1, -1, -1])  # mirror of the pose state (eq. 12, 14)
    np.testing.assert_allclose(M @ P @ M, P, atol=1e-9)
    np.testing.assert_allclose(P[3:, 3:], np.eye(3))  # orientation block: identity


def test_defaults_choose_by_validation_deterministically_and_save_the_choice(tmp_path):
    X, Y, _, _ = loop_demos()
    assert_same_bits(np.unique(infer_demonstrations(X)), np.arange(6), why="integer labels")
    m1 = fit_stable_ds(X, Y, options=FitOptions(component_candidates=(2, 4)))
    m2 = fit_stable_ds(X, Y, options=FitOptions(component_candidates=(2, 4)))
    sel = m1.info["selection"]
    assert sel["searched"] == ["n_components", "epsilon", "metric", "gating"]
    assert sel["n_folds"] == 3 and sel["n_demonstrations"] == 6
    best = min(sel["scores"], key=lambda r: r["score"])
    assert (best["n_components"], best["epsilon"], best["metric"], best["gating"]) == (
        m1.n_components, m1.info["epsilon"], m1.info["metric"], m1.info["gating"])
    assert m1.info["metric"] == "learned"  # P = I cannot follow these demonstrations
    np.testing.assert_allclose(m1.gains, m2.gains, rtol=1e-9, atol=1e-12)
    path = save_model(m1, tmp_path / "m.npz")
    back = load_model(path)
    assert_same_bits(back.metric, m1.metric,
                     why="the metric written to the model file and read back")
    assert back.info["selection"]["n_components"] == m1.n_components
    assert_within_ulp(back.stability_margin(), m1.stability_margin())  # recomputed by LAPACK


def test_best_k_at_the_top_extends_the_range():
    X, Y, _, _ = loop_demos(n=200)
    m = fit_stable_ds(X, Y, epsilon=0.05, metric="learned", gating="state",
                      options=FitOptions(component_candidates=(1,)))
    ks = sorted({r["n_components"] for r in m.info["selection"]["scores"]})
    assert ks[0] == 1 and len(ks) >= 2  # K = 1 loses to the extension, which is tried


def test_moving_target_validation_uses_the_recorded_target_velocity():
    X, Y, _, dt = loop_demos()
    # the same states, but recorded while the target moved with u: V = ξ̇ + u
    u = np.array([0.4, -0.2])
    U = np.tile(u, (len(X), 1))
    ids = infer_demonstrations(X)
    m = fit_stable_ds(X, Y + U, demo_ids=ids, target_velocity=U, sample_time=dt,
                      options=FitOptions(component_candidates=(2, 4)))
    assert m.info["selection"]["sample_time"] == dt
    with pytest.raises(Exception, match="target_velocity"):
        fit_stable_ds(X, Y, demo_ids=ids, target_velocity=U[:10])


def test_metric_file_checks(tmp_path):
    X, Y, _, _ = loop_demos()
    m = fit_stable_ds(X, Y, n_components=3, epsilon=0.05, metric="learned", gating="joint")
    path = save_model(m, tmp_path / "m.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["metric"] = -arrays["metric"]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ModelError, match="positive definite"):
        load_model(tmp_path / "bad.npz")


def test_pose_lyapunov_derivative_in_the_learned_metric_matches_the_derivation():
    """Ẇ of W = ½ p̂ᵀP_p p̂ + (Q - Q_d)ᵀ(Q - Q_d) along the pose DS is ξᵀ D V (D =
    blockdiag(P_p, I)), by a finite difference of the simulated pose."""
    from handover_drake import geometry as g
    from handover_drake.ds import PoseDS, rollout
    from handover_drake.ds.stability import lyapunov_fixed_target

    rng = np.random.default_rng(3)
    X = rng.normal(size=(600, 6)) * np.r_[0.3, 0.3, 0.3, 0.2, 0.2, 0.2]
    A = -np.eye(6) + 0.6 * np.diag(np.ones(5), 1)
    model = fit_stable_ds(X, X @ A.T, n_components=2, epsilon=0.05, metric="learned",
                          gating="joint")
    D = model.metric
    assert not np.allclose(D[:3, :3], np.eye(3)) and np.allclose(D[3:, 3:], np.eye(3))
    p_d = np.array([0.4, -0.1, 0.9])
    Q_d = g.axis_angle_to_quaternion(np.array([0.3, -0.5, 0.2]))
    p0 = p_d + rng.normal(size=(20, 3)) * 0.3
    Q0 = g.quaternion_product(g.axis_angle_to_quaternion(rng.normal(size=(20, 3)) * 0.6), Q_d)
    ds = PoseDS(model, mirroring=False)
    dt = 1e-6
    r = rollout(ds, p0, Q0, (p_d, Q_d), dt=dt, duration=dt)
    W = lyapunov_fixed_target(r.p, r.Q, p_d, Q_d, metric=D)
    xi = r.xi[0]
    V_hat = model.predict(xi)
    predicted = np.einsum("ni,ij,nj->n", xi, D, V_hat)
    np.testing.assert_allclose((W[1] - W[0]) / dt, predicted, rtol=1e-3, atol=1e-6)
    assert np.all(predicted < 0)
