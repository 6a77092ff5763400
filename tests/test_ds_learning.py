"""Learning stable GMR dynamical systems: sdp (one SDP) and full SEDS (eq. 11)."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake.ds import (
    FitOptions,
    check_lyapunov_decrease,
    fit_stable_ds,
    fit_unconstrained_gmr,
    seds_objective,
)
from handover_drake.ds.sdp_gains import solve_gains_sdp, sufficient_statistics
from handover_drake.ds.seds import SedsObjective, SedsParametrization
from handover_drake.ds.solvers import make_solver
from handover_drake.errors import DataError, SolverError


def linear_data(rng, A, n=3000, noise=0.01):
    d = A.shape[0]
    X = rng.uniform(-1.0, 1.0, size=(n, d))
    return X, X @ A.T + noise * rng.normal(size=(n, d))


def curved_2d_data(rng, n=1500):
    """A nonlinear stable 2-D field (a spiral with a bend), sampled on a disc."""
    X = rng.uniform(-1.0, 1.0, size=(n, 2))
    r2 = np.sum(X * X, axis=1, keepdims=True)
    rot = np.array([[-1.0, -2.0], [2.0, -1.0]])
    Y = X @ rot.T * (1.0 + 2.0 * np.sin(3 * X[:, :1])) * np.exp(-r2)
    return X, Y


def test_known_stable_linear_system_is_recovered(rng):
    d = 3
    A = np.array([[-1.0, 2.0, 0.0], [-2.0, -0.5, 0.3], [0.0, -0.3, -2.0]])
    assert np.linalg.eigvalsh(A + A.T).max() < 0
    X, Y = linear_data(rng, A)
    model = fit_stable_ds(X, Y, n_components=3, seed=1)
    for k in range(3):
        np.testing.assert_allclose(model.gains[k], A, atol=0.02)
    assert_same_bits(model.offsets, 0.0, why="the learner sets b^k = 0 by construction")
    assert model.stability_margin() <= -1e-3
    assert model.info["rmse"] < 0.02 * np.sqrt(d) * 1.5
    assert model.info["certified"] and model.info["solver"] == "Clarabel"


@pytest.mark.parametrize("d", [2, 6])
def test_unstable_field_still_gives_a_stable_model(rng, d):
    B = 0.5 * np.eye(d) + 0.1 * rng.normal(size=(d, d))  # expanding: every solution diverges
    X, Y = linear_data(rng, B, n=2000)
    eps = 1e-3
    model = fit_stable_ds(X, Y, n_components=2, epsilon=eps)
    assert model.stability_margin() <= -eps
    assert check_lyapunov_decrease(model, n_samples=5000, seed=2)["passed"]
    reference = fit_unconstrained_gmr(X, Y, 2)
    assert reference.stability_margin() > 0 and not reference.info["certified"]
    assert not check_lyapunov_decrease(reference, n_samples=5000, seed=2)["passed"]


def test_cost_from_sufficient_statistics_is_equation_11(rng):
    N, d, K = 400, 3, 4
    X, Y = rng.normal(size=(N, d)), rng.normal(size=(N, d))
    h = rng.dirichlet(np.ones(K), size=N)
    A = rng.normal(size=(K, d, d))
    G, C, c = sufficient_statistics(h, X, Y)
    a = np.concatenate([A[k] for k in range(K)], axis=1)  # row i: [A^1_i, ..., A^K_i]
    J_stats = sum(a[i] @ G @ a[i] - 2 * a[i] @ C[:, i] for i in range(d)) + c
    pred = np.einsum("nk,kij,nj->ni", h, A, X)
    np.testing.assert_allclose(J_stats / (2 * N), 0.5 * np.mean(np.sum((pred - Y) ** 2, 1)))


def test_sdp_gains_are_optimal_for_fixed_responsibilities(rng):
    """The SDP optimum beats random feasible perturbations of it (convexity: a true minimum)."""
    X, Y = curved_2d_data(rng, n=800)
    h = rng.dirichlet(np.ones(3), size=len(X))
    gains, report = solve_gains_sdp(h, X, Y, epsilon=1e-3)

    def J(A):
        pred = np.einsum("nk,kij,nj->ni", h, A, X)
        return 0.5 * np.mean(np.sum((pred - Y) ** 2, 1))

    assert np.linalg.eigvalsh(gains + np.swapaxes(gains, 1, 2)).max() <= -2e-3 * (1 - 1e-9)
    for _ in range(20):
        D = 0.05 * rng.normal(size=gains.shape)
        trial = gains + D
        lam = np.linalg.eigvalsh(0.5 * (trial + np.swapaxes(trial, 1, 2))).max(axis=1)
        trial -= np.maximum(lam + 1e-3, 0)[:, None, None] * np.eye(2)  # back to feasibility
        assert J(trial) >= J(gains) - 1e-10
    assert report["solve_time"] > 0


def test_seds_objective_is_no_worse_than_sdp(rng):
    X, Y = curved_2d_data(rng)
    sdp = fit_stable_ds(X, Y, n_components=3, method="sdp", seed=0)
    seds = fit_stable_ds(X, Y, n_components=3, method="seds", seed=0,
                         options=FitOptions(max_iterations=200))
    assert seds.info["objective"] <= sdp.info["objective"]
    assert seds.info["seds"]["start_objective"] == pytest.approx(sdp.info["objective"], rel=1e-9)
    assert seds.info["seds"]["improved"]  # the full SEDS moves the Gaussians on this field
    assert seds.info["objective"] < 0.9 * sdp.info["objective"]
    assert seds.stability_margin() <= -1e-3
    assert_same_bits(seds.offsets, 0.0, why="the learner sets b^k = 0 by construction")
    assert seds_objective(seds, X, Y) == pytest.approx(seds.info["objective"])
    ipopt = fit_stable_ds(X, Y, n_components=3, method="seds", solver="IPOPT",
                          options=FitOptions(max_iterations=100))
    assert ipopt.info["objective"] <= sdp.info["objective"]
    assert ipopt.info["solver"] == "Ipopt"


def test_seds_gradient_matches_finite_differences(rng):
    X, Y = curved_2d_data(rng, n=200)
    K, d = 2, 2
    par = SedsParametrization(K, d, 1e-3)
    start = fit_stable_ds(X, Y, n_components=K)
    theta = par.pack(start.priors, start.means, start.covariances, start.gains)
    theta = theta + 0.05 * rng.normal(size=theta.size)
    obj = SedsObjective(X, Y, par)
    _, grad = obj.value_and_gradient(theta)
    h = 1e-6
    numeric = np.array(
        [(obj.value(theta + h * e) - obj.value(theta - h * e)) / (2 * h)
         for e in np.eye(theta.size)]
    )
    np.testing.assert_allclose(grad, numeric, atol=1e-7 * max(1, np.abs(grad).max()))
    # The parametrisation builds in (A + Aᵀ)/2 ⪯ -εI for ANY θ.
    *_, gains = par.unpack(rng.normal(size=theta.size) * 3)
    assert np.linalg.eigvalsh(0.5 * (gains + np.swapaxes(gains, 1, 2))).max() <= -1e-3 + 1e-12


def test_joint_gaussian_is_completed(rng):
    X, Y = curved_2d_data(rng, n=600)
    model = fit_stable_ds(X, Y, n_components=3)
    S = model.joint_covariances()
    assert np.all(np.linalg.eigvalsh(S) > 0)
    np.testing.assert_allclose(model.cross_covariances, model.gains @ model.covariances)
    np.testing.assert_allclose(S[:, 2:, :2] @ np.linalg.inv(S[:, :2, :2]), model.gains, atol=1e-9)
    np.testing.assert_allclose(
        model.velocity_means, np.einsum("kij,kj->ki", model.gains, model.means)
    )


def test_unconstrained_gmr_with_one_component_is_least_squares(rng):
    X = rng.normal(size=(500, 3))
    Y = X @ rng.normal(size=(3, 3)) + rng.normal(size=3) + 0.1 * rng.normal(size=(500, 3))
    model = fit_unconstrained_gmr(X, Y, 1)
    coef, *_ = np.linalg.lstsq(np.c_[X, np.ones(len(X))], Y, rcond=None)
    np.testing.assert_allclose(model.gains[0], coef[:3].T, atol=1e-5)
    np.testing.assert_allclose(model.offsets[0], coef[3], atol=1e-5)


def test_auto_components_by_bic(rng):
    # Three separated clusters of states with different linear fields.
    parts = []
    for c, s in zip(([-3, 0], [3, 0], [0, 3]), (1.0, -1.0, 0.5), strict=True):
        Xc = np.asarray(c) + 0.3 * rng.normal(size=(300, 2))
        parts.append((Xc, -Xc + s * Xc[:, ::-1]))
    X = np.concatenate([p[0] for p in parts])
    Y = np.concatenate([p[1] for p in parts])
    model = fit_stable_ds(X, Y, n_components="auto",
                          options=FitOptions(component_candidates=(1, 2, 3, 4)))
    # Scattered samples, no trajectories to hold out: K falls back to the BIC.
    assert "fallback" in model.info["selection"]
    bic = model.info["selection"]["bic"]
    assert set(bic) == {"1", "2", "3", "4"}
    assert model.n_components == int(min(bic, key=bic.get))
    assert model.n_components >= 3


@pytest.mark.parametrize("name", ["SCS", "scs"])
def test_scs_is_selectable_and_still_certified(rng, name):
    X, Y = curved_2d_data(rng, n=600)
    model = fit_stable_ds(X, Y, n_components=3, solver=name)
    assert model.info["solver"] == "SCS"
    assert model.stability_margin() <= -1e-3


def test_solver_errors_are_clear(rng):
    X, Y = curved_2d_data(rng, n=300)
    X6 = rng.normal(size=(600, 6))
    with pytest.raises(SolverError, match=r"CSDP accepts only linear costs.*Clarabel"):
        fit_stable_ds(X6, -X6, n_components=4, solver="CSDP")
    with pytest.raises(SolverError, match=r"not enabled.*licence"):
        make_solver("Mosek")
    with pytest.raises(SolverError, match="unknown solver 'nope'"):
        fit_stable_ds(X, Y, solver="nope")
    with pytest.raises(SolverError, match=r"SNOPT.*sdp program"):
        fit_stable_ds(X, Y, n_components=2, solver="SNOPT")
    with pytest.raises(SolverError, match="method must be"):
        fit_stable_ds(X, Y, method="fmincon")
    with pytest.raises(SolverError, match="epsilon"):
        fit_stable_ds(X, Y, epsilon=-1)
    with pytest.raises(SolverError, match="unknown option"):
        fit_stable_ds(X, Y, n_components=2, tolerance=3)


def test_data_errors_are_clear(rng):
    X, Y = curved_2d_data(rng, n=300)
    Xn = X.copy()
    Xn[7, 1] = np.nan
    with pytest.raises(DataError, match="NaN or inf at sample 7, column 1"):
        fit_stable_ds(Xn, Y)
    with pytest.raises(DataError, match="too few for 20 Gaussian components"):
        fit_stable_ds(X[:50], Y[:50], n_components=20)
    with pytest.raises(DataError, match=r"shape \(N, d\)"):
        fit_stable_ds(X, Y[:, :1])
    with pytest.raises(DataError, match="positive integer or 'auto'"):
        fit_stable_ds(X, Y, n_components=0)
    with pytest.raises(DataError, match="'auto'"):
        fit_stable_ds(X, Y, n_components="many")


def test_a_missed_margin_is_re_solved_or_an_error(rng):
    """An inaccurate SCS solve (3 iterations) misses -ε: re-solve tighter, or SolverError."""
    d = 6
    X = rng.uniform(-1, 1, size=(2000, d))
    Y = X @ (0.5 * np.eye(d) + 0.1 * rng.normal(size=(d, d))).T  # the constraint is active
    h = rng.dirichlet(np.ones(3), size=len(X))
    sloppy = {"max_iters": 3, "eps_abs": 1e-2, "eps_rel": 1e-2}
    with pytest.raises(SolverError, match="did not certify the stability margin"):
        solve_gains_sdp(h, X, Y, solver="SCS", solver_options=sloppy, max_resolves=0)
    gains, report = solve_gains_sdp(h, X, Y, solver="SCS", solver_options=sloppy)
    assert report["resolves"] >= 1
    assert np.linalg.eigvalsh(0.5 * (gains + np.swapaxes(gains, 1, 2))).max() <= -1e-3


def test_csdp_solves_small_programs_through_an_epigraph(rng):
    X, Y = curved_2d_data(rng, n=800)
    h = rng.dirichlet(np.ones(3), size=len(X))
    A_clarabel, _ = solve_gains_sdp(h, X, Y, solver="Clarabel")
    A_csdp, report = solve_gains_sdp(h, X, Y, solver="CSDP")
    assert report["solver"] == "CSDP"

    def J(A):
        return 0.5 * np.mean(np.sum((np.einsum("nk,kij,nj->ni", h, A, X) - Y) ** 2, 1))

    assert J(A_csdp) == pytest.approx(J(A_clarabel), rel=1e-6)
    assert np.linalg.eigvalsh(0.5 * (A_csdp + np.swapaxes(A_csdp, 1, 2))).max() <= -1e-3
