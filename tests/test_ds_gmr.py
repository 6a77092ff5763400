"""The GMR dynamical system of eq. 4: responsibilities, prediction paths, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from tolerances import assert_same_bits

from handover_drake.ds import GMRDynamicalSystem
from handover_drake.errors import HandoverError, ModelError


def random_model(rng, K=4, d=6, stable=True, offsets=False):
    M = rng.normal(size=(K, d, d))
    cov = M @ np.swapaxes(M, 1, 2) / d + 0.1 * np.eye(d)
    A = rng.normal(size=(K, d, d))
    if stable:
        A = A - np.swapaxes(A, 1, 2) - 0.5 * np.eye(d)  # (A + Aᵀ)/2 = -0.5 I
    priors = rng.uniform(0.5, 1.5, K)
    b = rng.normal(size=(K, d)) if offsets else None
    return GMRDynamicalSystem(priors / priors.sum(), rng.normal(size=(K, d)), cov, A, b)


def naive_responsibilities(model, X):
    dens = np.stack(
        [
            model.priors[k] * multivariate_normal(model.means[k], model.covariances[k]).pdf(X)
            for k in range(model.n_components)
        ],
        axis=-1,
    ).reshape(len(X), -1)
    return dens / dens.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("d", [2, 3, 6])
def test_responsibilities_match_the_gaussian_formula(rng, d):
    model = random_model(rng, K=3, d=d)
    X = rng.normal(size=(50, d))
    np.testing.assert_allclose(model.responsibilities(X), naive_responsibilities(model, X),
                               rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("radius", [100.0, 1e4])
def test_responsibilities_far_from_every_gaussian_are_finite_and_correct(rng, radius):
    model = random_model(rng, K=5, d=6)
    u = rng.normal(size=(200, 6))
    X = radius * u / np.linalg.norm(u, axis=1, keepdims=True)
    h = model.responsibilities(X)
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h.sum(axis=1), 1.0, rtol=1e-12)
    # Naive densities underflow to 0/0 at both radii (every state here) ...
    with np.errstate(all="ignore"):
        assert np.isnan(naive_responsibilities(model, X)).all()
    # ... while the log-space responsibilities are the softmax of the log-densities.
    logp = np.stack(
        [np.log(model.priors[k]) + multivariate_normal(model.means[k], model.covariances[k])
         .logpdf(X) for k in range(5)], axis=1)
    np.testing.assert_allclose(h, np.exp(logp - logsumexp(logp, axis=1, keepdims=True)),
                               rtol=1e-9, atol=1e-12)
    assert_same_bits(h.argmax(axis=1), logp.argmax(axis=1), why="integer labels")
    V = model.predict(X)
    assert np.all(np.isfinite(V))
    # Far away f̂ is the weighted linear field: Ẇ = ξᵀ f̂(ξ) < 0 still.
    assert np.all(np.einsum("ni,ni->n", X, V) < 0)


@pytest.mark.parametrize("d", [2, 3, 6])
def test_predict_is_equation_4(rng, d):
    model = random_model(rng, K=4, d=d, stable=False, offsets=True)
    X = rng.normal(size=(40, d))
    h = naive_responsibilities(model, X)
    expected = np.einsum("nk,kij,nj->ni", h, model.gains, X) + h @ model.offsets
    np.testing.assert_allclose(model.predict(X), expected, rtol=1e-9, atol=1e-12)


_model_for_one = random_model(np.random.default_rng(3), K=8, d=6, offsets=True)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, 6, elements=st.floats(-1e4, 1e4, allow_nan=False)))
def test_fast_single_state_path_equals_batch_path(x):
    one = _model_for_one.predict_one(x)
    batch = _model_for_one.predict(x[None])[0]
    np.testing.assert_allclose(one, batch, rtol=1e-9, atol=1e-9 * (1 + np.abs(x).max()))


def test_stable_model_has_the_attractor_at_zero(rng):
    model = random_model(rng)
    assert_same_bits(model.predict(np.zeros((1, 6))), 0.0,
                     why="b^k = 0, so f(0) = Σ h^k A^k 0 is exactly 0")
    assert model.is_stable
    assert model.stability_margin() == pytest.approx(-0.5)
    assert not random_model(rng, offsets=True).is_stable


def test_joint_gaussian_gives_back_the_gains(rng):
    model = random_model(rng, K=3, d=3)
    S = model.joint_covariances()
    assert S.shape == (3, 6, 6)
    assert np.all(np.linalg.eigvalsh(S) > 0)
    A = S[:, 3:, :3] @ np.linalg.inv(S[:, :3, :3])
    np.testing.assert_allclose(A, model.gains, atol=1e-10)
    mu = model.joint_means()
    np.testing.assert_allclose(mu[:, 3:] - np.einsum("kij,kj->ki", A, mu[:, :3]), 0, atol=1e-10)


def test_bad_inputs_raise_clear_errors(rng):
    model = random_model(rng, K=2, d=6)
    with pytest.raises(ModelError, match=r"shape \(N, 6\)"):
        model.predict(np.zeros((3, 3)))
    with pytest.raises(ModelError, match="NaN"):
        model.predict(np.full((1, 6), np.nan))
    with pytest.raises(ModelError, match="priors"):
        GMRDynamicalSystem([0.7, 0.7], model.means, model.covariances, model.gains)
    bad_cov = model.covariances.copy()
    bad_cov[0] = -np.eye(6)
    with pytest.raises(ModelError, match="positive definite"):
        GMRDynamicalSystem(model.priors, model.means, bad_cov, model.gains)
    with pytest.raises(ModelError, match="gains"):
        GMRDynamicalSystem(model.priors, model.means, model.covariances, np.zeros((2, 3, 3)))
    assert issubclass(ModelError, HandoverError)
