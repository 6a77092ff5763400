"""SEDS toolbox .mat files as users have them (written here with scipy.io.savemat in the
toolbox's layout): components of zero prior, ``att`` (the target, as ds-opt saves it),
models wrapped in a struct, and `--model`/`convert` reading and writing them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.io import loadmat, savemat
from scipy.stats import multivariate_normal

from handover_drake.cli import main
from handover_drake.ds import import_seds_mat, load_model
from handover_drake.resources import default_model_path


def toolbox_gmr(priors, Mu, Sigma, x):
    """The toolbox's GMR.m: E[V | ξ] = Σ_k h_k(ξ) (μ_V^k + Σ_Vξ^k (Σ_ξ^k)⁻¹ (ξ - μ_ξ^k))."""
    d = Mu.shape[0] // 2
    w = np.array([priors[k] * multivariate_normal(Mu[:d, k], Sigma[:d, :d, k]).pdf(x)
                  for k in range(priors.size)]).T
    h = w / w.sum(axis=1, keepdims=True)
    out = np.zeros((len(x), d))
    for k in range(priors.size):
        gain = Sigma[d:, :d, k] @ np.linalg.inv(Sigma[:d, :d, k])
        out += h[:, [k]] * (Mu[d:, k] + (x - Mu[:d, k]) @ gain.T)
    return out


def toolbox_model(rng, K=4, d=3):
    """A stable SEDS-like mixture over [ξ; V] (V = A ξ per component, A + Aᵀ ≺ 0)."""
    priors = rng.dirichlet(np.ones(K))
    Mu = np.zeros((2 * d, K))
    Sigma = np.zeros((2 * d, 2 * d, K))
    for k in range(K):
        M = rng.normal(size=(d, d))
        A = -(M @ M.T + 0.5 * np.eye(d)) + (M - M.T) * 0.3
        L = rng.normal(size=(d, d)) * 0.1
        S = L @ L.T + 0.02 * np.eye(d)
        mu = rng.normal(size=d) * 0.2
        Mu[:, k] = np.r_[mu, A @ mu]
        Sigma[:, :, k] = np.block([[S, S @ A.T], [A @ S, A @ S @ A.T + 1e-3 * np.eye(d)]])
    return priors, Mu, Sigma


@pytest.fixture
def states(rng):
    return rng.normal(size=(50, 3)) * 0.3


def test_components_of_zero_prior_are_dropped_with_a_note(tmp_path, rng, states):
    priors, Mu, Sigma = toolbox_model(rng, K=5)
    priors[1], priors[3] = 0.0, 6e-21  # what SEDS solves leave behind
    priors /= priors.sum()
    savemat(tmp_path / "zero.mat", {"Priors": priors[None, :], "Mu": Mu, "Sigma": Sigma})
    model = import_seds_mat(tmp_path / "zero.mat")
    assert model.n_components == 3 and model.info["dropped_components"] == [1, 3]
    assert model.info["notes"][0].startswith("dropped 2 of 5 components of zero prior")
    np.testing.assert_allclose(model.predict(states), toolbox_gmr(priors, Mu, Sigma, states),
                               rtol=1e-9, atol=1e-12)


def test_att_is_the_target(tmp_path, rng, states):
    priors, Mu, Sigma = toolbox_model(rng)
    att = np.array([0.4, -0.2, 0.9])
    # ds-opt's layout: Priors as a column, att beside the mixture; ds_seds(x) = GMR(x - att).
    savemat(tmp_path / "att.mat", {"Priors": priors[:, None], "Mu": Mu, "Sigma": Sigma,
                                   "att": att[:, None]})
    x = states + att
    want = toolbox_gmr(priors, Mu, Sigma, x - att)
    target = import_seds_mat(tmp_path / "att.mat")
    assert target.info["target"] == pytest.approx(att.tolist())
    np.testing.assert_allclose(target.predict(x - att), want, rtol=1e-9, atol=1e-12)
    world = import_seds_mat(tmp_path / "att.mat", frame="world")
    np.testing.assert_allclose(world.predict(x), want, rtol=1e-9, atol=1e-12)
    assert np.abs(world.predict(att[None, :])).max() < 1e-12  # the attractor is att
    assert np.abs(target.predict(att[None, :])).max() > 1e-3  # unshifted, it is not


def test_a_struct_wrapped_model_reads_as_the_plain_one(tmp_path, rng, states):
    priors, Mu, Sigma = toolbox_model(rng)
    savemat(tmp_path / "plain.mat", {"Priors": priors[None, :], "Mu": Mu, "Sigma": Sigma})
    savemat(tmp_path / "struct.mat",
            {"structGMM": {"Priors": priors[None, :], "Mu": Mu, "Sigma": Sigma}})
    plain, wrapped = (import_seds_mat(tmp_path / f) for f in ("plain.mat", "struct.mat"))
    assert wrapped.info["struct"] == "structGMM"
    np.testing.assert_allclose(wrapped.predict(states), plain.predict(states), rtol=1e-12)


def test_convert_both_ways_and_a_mat_model_in_a_command(tmp_path, capsys):
    mat, back = tmp_path / "default.mat", tmp_path / "back.npz"
    assert main(["convert", str(default_model_path()), str(mat)]) == 0
    content = loadmat(mat)
    assert content["Priors"].shape == (1, 4) and content["Mu"].shape == (12, 4)
    assert content["Sigma"].shape == (12, 12, 4)
    assert main(["convert", str(mat), str(back)]) == 0
    assert json.loads(back.with_suffix(".json").read_text())["n_components"] == 4
    original, again = load_model(default_model_path()), load_model(back)
    X = np.random.default_rng(3).normal(size=(40, 6)) * 0.2
    np.testing.assert_allclose(again.predict(X), original.predict(X), rtol=1e-10, atol=1e-13)
    capsys.readouterr()
    out = tmp_path / "sweep"
    assert main(["sweep", "--episodes", "1", "--episode", "kinematic", "--model", str(mat),
                 "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["success_count"] == 1


def test_train_writes_the_toolbox_layout_for_a_mat_out(tmp_path, rng):
    priors, Mu, Sigma = toolbox_model(rng, K=2)
    X = rng.normal(size=(400, 3)) * 0.3
    np.savez(tmp_path / "pairs.npz", X=X, Y=toolbox_gmr(priors, Mu, Sigma, X))
    out = tmp_path / "m.mat"
    assert main(["train", "--data", str(tmp_path / "pairs.npz"), "--components", "2",
                 "--out", str(out)]) == 0
    model = import_seds_mat(out)
    assert model.dim == 3 and model.n_components == 2 and model.stability_margin() < 0
    assert json.loads(out.with_suffix(".json").read_text())["model"] == str(out)


def test_convert_a_zero_prior_file_notes_it(tmp_path, rng, capsys):
    priors, Mu, Sigma = toolbox_model(rng, K=3)
    priors[2] = 0.0
    priors /= priors.sum()
    savemat(tmp_path / "z.mat", {"Priors": priors[None, :], "Mu": Mu, "Sigma": Sigma,
                                 "att": np.zeros((3, 1))})
    assert main(["convert", str(tmp_path / "z.mat"), str(tmp_path / "z.npz")]) == 0
    out = capsys.readouterr().out
    assert "note: dropped 1 of 3 components of zero prior" in out
    summary = json.loads((tmp_path / "z.json").read_text())
    assert summary["dropped_components"] == [2] and summary["target"] == [0.0, 0.0, 0.0]
    assert load_model(tmp_path / "z.npz").n_components == 2


def test_an_lpv_ds_file_of_ds_opt_reads_as_its_lpv_ds(tmp_path, rng):
    """ds-opt's LPV-DS layout: ds_gmm (a struct over x), A_k, b_k = -A_k att, att; its DS is
    f(x) = Σ γ_k(x) (A_k x + b_k) (lpv_ds.m). Priors need not sum to 1 there."""
    d, K = 3, 3
    att = np.array([0.5, -0.1, 0.8])
    Mu = att[:, None] + rng.normal(size=(d, K)) * 0.3
    Sigma = np.stack([0.05 * np.eye(d) + 0.01 * np.diag(rng.random(d)) for _ in range(K)], -1)
    A = np.stack([-(np.eye(d) * (1 + k)) for k in range(K)], -1)
    b = -np.einsum("ijk,j->ik", A, att)
    priors = np.array([0.1, 0.15, 0.08])  # as ds-opt saves them: unnormalised
    savemat(tmp_path / "lpv.mat", {"ds_gmm": {"Mu": Mu, "Sigma": Sigma, "Priors": priors},
                                   "A_k": A, "b_k": b, "att": att[:, None]})
    x = att + rng.normal(size=(40, d)) * 0.4
    w = np.array([priors[k] * multivariate_normal(Mu[:, k], Sigma[:, :, k]).pdf(x)
                  for k in range(K)]).T
    h = w / w.sum(axis=1, keepdims=True)
    want = sum(h[:, [k]] * (x @ A[:, :, k].T + b[:, k]) for k in range(K))
    model = import_seds_mat(tmp_path / "lpv.mat")
    assert model.info["target"] == pytest.approx(att.tolist())
    assert not np.any(model.offsets)  # in ξ = x - att the attractor is the origin
    np.testing.assert_allclose(model.predict(x - att), want, rtol=1e-10, atol=1e-12)
    world = import_seds_mat(tmp_path / "lpv.mat", frame="world")
    np.testing.assert_allclose(world.predict(x), want, rtol=1e-10, atol=1e-12)
