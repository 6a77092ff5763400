"""`handover-drake train`: ξ/V pairs (.npz, CSV) and demonstration formats."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from tolerances import assert_within_ulp

from handover_drake.cli import main
from handover_drake.data import load_training_set
from handover_drake.data.moving_target import moving_target_inputs
from handover_drake.ds import FitOptions, fit_stable_ds, load_model, seds_objective


@pytest.fixture
def pairs(rng):
    X = rng.uniform(-1, 1, size=(1500, 3))
    A = np.array([[-1.0, 1.0, 0.0], [-1.0, -1.0, 0.2], [0.0, -0.2, -0.5]])
    return X, X @ A.T * (1 + 0.3 * np.sin(2 * X[:, :1]))


def test_train_on_npz_writes_model_and_summary(tmp_path, pairs, capsys):
    X, Y = pairs
    np.savez(tmp_path / "pairs.npz", X=X, Y=Y)
    out = tmp_path / "models" / "m.npz"
    assert main(["train", "--data", str(tmp_path / "pairs.npz"), "--out", str(out),
                 "--components", "3"]) == 0
    text = capsys.readouterr().out
    assert "K = 3" in text and "objective" in text and "margin" in text and "solve time" in text
    model = load_model(out)
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["n_components"] == 3 == model.n_components
    # the summary's margin and the loaded model's are computed apart, by LAPACK
    assert_within_ulp(summary["stability_margin"], model.stability_margin())
    assert model.stability_margin() <= -1e-3
    assert summary["objective"] == pytest.approx(model.info["objective"])
    assert summary["solver"] == "Clarabel" and summary["solve_time"] > 0
    # the file holds the model the library learns from these pairs with these settings
    ref = fit_stable_ds(X, Y, n_components=3, method="sdp", seed=0, epsilon=1e-3)
    # to the interior-point solver's accuracy (the SDP is solved twice; BLAS order differs)
    np.testing.assert_allclose(model.predict(X), ref.predict(X), rtol=1e-6, atol=1e-8)
    # and it fits them: far better than predicting no motion
    assert np.sqrt(np.mean(np.sum((model.predict(X) - Y) ** 2, axis=1))) < 0.5 * np.sqrt(
        np.mean(np.sum(Y**2, axis=1)))


def test_train_on_csv_with_header_auto_k_and_half_space(tmp_path, pairs, capsys):
    X, Y = pairs
    path = tmp_path / "pairs.csv"
    header = "x,y,z,vx,vy,vz"
    np.savetxt(path, np.c_[X, Y], delimiter=",", header=header, comments="")
    out = tmp_path / "m.npz"
    assert main(["train", "--data", str(path), "--out", str(out), "--components", "auto",
                 "--half-space", "--seed", "2"]) == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["half_space"] and summary["selection"]["searched"] == [
        "n_components", "epsilon", "metric", "gating"]
    assert load_model(out).info["half_space"] is True


def test_train_seds_method_is_never_worse_than_the_sdp_it_starts_from(tmp_path, pairs):
    X, Y = pairs[0][:600], pairs[1][:600]
    np.savez(tmp_path / "pairs.npz", X=X, Y=Y)
    objective = {}
    for method in ("sdp", "seds"):
        out = tmp_path / method / "m.npz"
        assert main(["train", "--data", str(tmp_path / "pairs.npz"), "--out", str(out),
                     "--components", "2", "--method", method]) == 0
        summary = json.loads(out.with_suffix(".json").read_text())
        assert summary["method"] == method
        model = load_model(out)
        objective[method] = seds_objective(model, X, Y)  # eq. 11, from the saved file
        assert summary["objective"] == pytest.approx(objective[method], rel=1e-9)
        assert model.stability_margin() <= -1e-3
    assert summary["solver"] == "SNOPT"
    assert objective["seds"] <= objective["sdp"] * (1 + 1e-9)
    # on these pairs SNOPT does improve on the SDP's gains (the whole point of `seds`)
    assert objective["seds"] < 0.99 * objective["sdp"]


def test_train_on_robottasks_demonstrations_reports_train_and_test_rmse(
        tmp_path, repo_data, capsys):
    out = tmp_path / "rt.npz"
    code = main(["train", "--data", str(repo_data / "robottasks" / "pouring.npy"),
                 "--format", "robottasks", "--out", str(out), "--components", "3"])
    assert code == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["dim"] == 6 and summary["n_test"] > 0
    assert np.isfinite(summary["train_rmse"]) and np.isfinite(summary["test_rmse"])
    assert "test RMSE" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--components", "many"], "--components must be an integer or 'auto'"),
        (["--solver", "Mosek"], "not enabled"),
        (["--solver", "SNOPT"], "cannot solve the sdp program"),
        (["--components", "400"], "too few"),
    ],
)
def test_train_errors_are_one_line(tmp_path, pairs, capsys, argv, message):
    X, Y = pairs
    np.savez(tmp_path / "pairs.npz", X=X, Y=Y)
    code = main(["train", "--data", str(tmp_path / "pairs.npz"), "--out",
                 str(tmp_path / "m.npz"), *argv])
    err = capsys.readouterr().err
    assert code == 1 and message in err and err.count("\n") == 1
    assert not (tmp_path / "m.npz").exists()


def test_train_input_errors(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path / "none.npz"), "--out", "m.npz"]) == 1
    assert "not found" in capsys.readouterr().err
    np.savez(tmp_path / "bad.npz", A=np.zeros(3))
    assert main(["train", "--data", str(tmp_path / "bad.npz"), "--out", "m.npz"]) == 1
    assert "must hold arrays 'X'" in capsys.readouterr().err
    (tmp_path / "d.npy").write_bytes(b"")
    assert main(["train", "--data", str(tmp_path / "d.npy"), "--out", "m.npz"]) == 1
    assert "pass --format" in capsys.readouterr().err
    (tmp_path / "odd.csv").write_text("1,2,3\n4,5,6\n")
    assert main(["train", "--data", str(tmp_path / "odd.csv"), "--out", "m.npz"]) == 1
    assert "even number of columns" in capsys.readouterr().err
    assert main(["train"]) == 1


def test_train_preset_default(tmp_path, capsys):
    out = tmp_path / "default_model.npz"
    assert main(["train", "--preset", "default", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "K = 4" in text and "test rmse" in text and "margin" in text
    model = load_model(out)
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["preset"] == "default" and model.is_stable
    assert_within_ulp(summary["stability_margin"], model.stability_margin())


def test_train_on_stl_validates_against_the_recorded_receivers_velocity(tmp_path, repo_data):
    """STL KTH handovers have a moving receiver: `train --format stl` selects ε by rolling the
    DS out against the recorded receiver hand (ξ̇ = V - u), folds holding out whole
    participant pairs, as the moving-target experiment and benchmarks/bench_moving.py do."""
    folder = tmp_path / "stl"
    folder.mkdir()
    for pair in ("P1", "P2", "P3", "P4"):
        src = repo_data / "stl_kth_handovers" / "learning_data"
        for f in sorted(src.glob(f"{pair}_S1_handover_*.csv.gz"))[:6]:
            shutil.copy(f, folder / f.name)
    out = tmp_path / "m.npz"
    settings = ["--components", "2", "--metric", "identity", "--gating", "joint"]
    assert main(["train", "--data", str(folder), "--format", "stl", "--out", str(out),
                 *settings]) == 0
    selection = json.loads(out.with_suffix(".json").read_text())["selection"]
    ts = load_training_set(folder, "stl", half_space=False)
    X, Y, ids, groups, U = moving_target_inputs(ts.demos_train, 5)
    assert_within_ulp(X, ts.X_train)
    fit = dict(n_components=2, metric="identity", gating="joint", seed=0,
               options=FitOptions(mirror_symmetric=False), demo_ids=ids, groups=groups)
    moving = fit_stable_ds(X, Y, target_velocity=U, **fit).info["selection"]
    fixed = fit_stable_ds(X, Y, **fit).info["selection"]
    scores = [r["score"] for r in selection["scores"]]
    assert scores == pytest.approx([r["score"] for r in moving["scores"]], rel=1e-9)
    assert selection["sample_time"] == pytest.approx(moving["sample_time"], rel=1e-12)
    # and a fixed-target validation would have scored other rollouts
    assert [r["score"] for r in fixed["scores"]] != pytest.approx(scores, rel=1e-3)
