"""The default preset reproduces the shipped model; the shipped resources are valid."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake.data import demonstration_state, load_demonstrations
from handover_drake.data.loaders import HAND_POSE_KEYS, read_hand_poses
from handover_drake.data.presets import (
    PRESETS,
    predict_with_mirroring,
    preset_demonstrations,
    train_preset,
)
from handover_drake.ds import PoseDS, load_model, rollout
from handover_drake.ds.pairs import velocity_rmse
from handover_drake.errors import DataError
from handover_drake.geometry import mirror_state, mirror_twist, target_frame_state
from handover_drake.resources import default_model_path, resource_path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("preset") / "model.npz"
    model, report = train_preset("default", out=out, seed=0)
    return model, report, out


def test_default_preset_report(trained):
    model, report, out = trained
    cfg = PRESETS["default"]
    assert report["n_demos_train"] == cfg["n_train"] and report["n_demos_test"] == cfg["n_test"]
    assert report["synthetic"] is True and report["dim"] == 6
    assert report["n_components"] == model.n_components == cfg["n_components"]
    # every learner setting is pinned by the preset, none left to the learner's defaults
    for key in ("n_components", "method", "solver", "epsilon", "reg_covar", "ridge"):
        assert key in cfg
    assert report["stability_margin"] <= -cfg["epsilon"] + 1e-9
    assert model.info["domain_log_density_p1"] == report["domain_log_density_p1"]
    assert report["stability_margin"] < 0
    assert 0 < report["train_rmse"] < 0.5 and 0 < report["test_rmse"] < 0.5
    assert report["test_demos_x_positive"] > 5  # the test set covers the mirrored side
    assert report["rollouts_converged"] == 1.0
    assert out.stat().st_size < 1_000_000


def test_shipped_model_is_the_default_preset(trained):
    model, _, out = trained
    shipped = load_model(default_model_path())
    assert default_model_path().stat().st_size < 1_000_000
    # The EM fit is deterministic; the interior-point SDP solve agrees to its own
    # accuracy only (BLAS summation order differs between machines and thread counts:
    # measured relative differences of the gains ~3e-6), so the gains get that slack.
    for name in ("priors", "means", "covariances"):
        np.testing.assert_allclose(getattr(shipped, name), getattr(model, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    np.testing.assert_allclose(shipped.gains, model.gains, rtol=1e-4, atol=1e-6)
    again = load_model(out)
    assert_same_bits(again.gains, model.gains,
                     why="the gains written to the model file and read back")


def test_default_model_rollouts_converge_and_follow_the_demonstrations():
    model = load_model(default_model_path())
    _, test = preset_demonstrations("default", seed=0)
    p0 = np.array([d.p[0] for d in test])
    Q0 = np.array([d.Q[0] for d in test])
    r = rollout(PoseDS(model, mirroring=True), p0, Q0, (test[0].target_p, test[0].target_Q),
                dt=0.01, duration=10.0)
    assert np.linalg.norm(r.xi[-1], axis=-1).max() < 1e-3
    gaps = []
    for k, d in enumerate(test):
        # mean distance from the DS path to the demonstrated path (the covariance floor
        # of 1e-2 trades some of the fit for one smooth speed peak: 2-3 cm on average)
        gap = np.linalg.norm(r.p[:, k][:, None, :] - d.p[None, :, :], axis=2).min(axis=1)
        gaps.append(gap.mean())
        assert gap.mean() < 0.06, d.source
    assert np.mean(gaps) < 0.03


def _orientation_gap(r, k, d):
    """Mean |e_o| between the DS's and the demonstration's wrist at the nearest path point."""
    xs = target_frame_state(r.p[:, k], r.Q[:, k], d.target_p, d.target_Q)
    xd = demonstration_state(d)
    nearest = np.linalg.norm(xs[:, None, :3] - xd[None, :, :3], axis=2).argmin(axis=1)
    return np.linalg.norm(xs[:, 3:] - xd[nearest, 3:], axis=1).mean()


def test_mirroring_reproduces_the_unseen_half_space():
    """Fig. 5: from x̂ > 0 the model follows the demonstrations better with mirroring."""
    model = load_model(default_model_path())
    _, test = preset_demonstrations("default", seed=0)
    other_side = [d for d in test if d.meta["mirrored"]]
    p0 = np.array([d.p[0] for d in other_side])
    Q0 = np.array([d.Q[0] for d in other_side])
    target = (other_side[0].target_p, other_side[0].target_Q)
    gaps = {}
    for mirroring in (True, False):
        r = rollout(PoseDS(model, mirroring=mirroring), p0, Q0, target, dt=0.01, duration=5.0)
        gaps[mirroring] = np.mean([_orientation_gap(r, k, d) for k, d in enumerate(other_side)])
    # The default demonstrations turn the wrist by 0.3 x the side-dependent roll of
    # synthetic_handovers' default (rotation_coupling), so the sides differ less.
    assert gaps[True] < 0.75 * gaps[False]


def test_mirrored_prediction_is_algorithm_1(trained):
    model = trained[0]
    X = np.array([[0.2, -0.1, -0.3, 0.05, 0.1, -0.2], [-0.2, -0.1, -0.3, 0.05, -0.1, 0.2]])
    V = predict_with_mirroring(model, X, "hard")
    # the smooth blend equals Algorithm 1 outside its band (|x̂| ≥ 5 cm)
    np.testing.assert_allclose(predict_with_mirroring(model, X), V, atol=1e-15)
    np.testing.assert_allclose(V[0], mirror_twist(model.predict(mirror_state(X[:1])))[0])
    np.testing.assert_allclose(V[1], model.predict(X[1:])[0])
    # The RMSE is against the velocities given: a known error e gives sqrt(mean ‖e‖²),
    # and its linear and angular parts apart.
    e = np.array([[0.03, 0.0, -0.04, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.1, 0.2, -0.2]])
    err = velocity_rmse(model, X, V + e, mirroring="smooth")
    assert err["rmse"] == pytest.approx(np.sqrt((0.05**2 + 0.3**2) / 2), rel=1e-9)
    assert err["rmse_linear"] == pytest.approx(0.05 / np.sqrt(2), rel=1e-9)
    assert err["rmse_angular"] == pytest.approx(0.3 / np.sqrt(2), rel=1e-9)
    # Without mirroring the x̂ > 0 state is scored on the model's own, unmirrored output.
    raw = velocity_rmse(model, X, V, mirroring=False)
    gap = np.linalg.norm(model.predict(X[:1])[0] - V[0])
    assert gap > 0.01 and raw["rmse"] == pytest.approx(gap / np.sqrt(2), rel=1e-9)
    with pytest.raises(DataError, match="unknown preset"):
        train_preset("nope")


def test_kth_sample_hands_resource_matches_the_recording(repo_data):
    hands = read_hand_poses(resource_path("kth_sample_hands.npz"))
    assert set(hands) == set(HAND_POSE_KEYS)
    assert hands["t"].shape == (801,) and hands["giver_Q"].shape == (801, 4)
    np.testing.assert_allclose(np.diff(hands["t"]), 1 / 120, rtol=1e-9)
    (demo,) = load_demonstrations(repo_data / "kth_handover_sample" / "sample_2023", "kth")
    np.testing.assert_allclose(hands["giver_p"], demo.p)
    np.testing.assert_allclose(hands["giver_Q"], demo.Q)  # scalar-first, continuous
    np.testing.assert_allclose(hands["taker_p"], demo.meta["receiver_p"])
    d = np.linalg.norm(hands["giver_p"] - hands["taker_p"], axis=1)
    assert int(np.argmin(d)) == 421 and d.min() == pytest.approx(0.41, abs=0.005)
    readme = resource_path("README.md").read_text()
    assert "MIT" in readme and "Khanna" in readme and "KTH-RPL/handovers_dataset" in readme
