"""The stable learner's selection on real-sized recordings through the Python API: it
ends, its margins mean something, and it finds (or asks for) the demonstrations."""

from __future__ import annotations

import numpy as np
import pytest
import stacked_recordings as recordings
from tolerances import assert_same_bits

from handover_drake.ds import FitOptions, fit_stable_ds
from handover_drake.ds.demonstrations import (
    data_rate,
    demonstrations_doubt,
    infer_demonstrations,
)
from handover_drake.ds.selection import (
    AUTO_EPSILON_FRACTIONS,
    MAX_EPSILON_DOUBLINGS,
    search_metric_and_epsilon,
)
from handover_drake.ds.validation import speed_profile_error
from handover_drake.errors import DataError, SolverError


@pytest.fixture(scope="module")
def stl():
    return recordings.stl_handovers()


@pytest.mark.timeout(180)
def test_mostly_still_velocities_end_with_a_meaningful_margin(stl):
    """The 888 STL KTH handovers stacked as a user would (their own velocity columns): most
    giver velocities are exactly zero (the giver waits), which made the data's rate 0,
    every ε candidate 0, and the doubling of the top ε never end."""
    X, Y, labels = stl
    assert np.mean(np.all(Y == 0.0, axis=1)) > 0.5  # the data are as described
    model = fit_stable_ds(X, Y, demo_ids=labels)
    selection = model.info["selection"]
    rate = selection["rate"]
    assert rate == data_rate(X, Y) and rate > 0.1  # 1/s: hands move at about 1 m/s
    assert min(selection["epsilons"]) >= min(AUTO_EPSILON_FRACTIONS) * rate
    assert model.info["epsilon"] >= min(AUTO_EPSILON_FRACTIONS) * rate
    assert model.stability_margin() <= -model.info["epsilon"] * (1 - 1e-9)
    assert selection["n_demonstrations"] == 888
    # the validation rewards the demonstrated speed: the model's velocities are closer to
    # the recorded ones than predicting no motion at all (a DS much faster than the giver
    # follows the path and reaches the end too, with velocities far off)
    assert model.info["rmse"] < np.sqrt(np.mean(np.sum(Y * Y, axis=1)))


def test_the_speed_error_counts_speeds_outside_the_band():
    t = np.linspace(0.0, 1.0, 101)[:, None]
    recorded = np.hstack([t, 0 * t])  # 1 m in 1 s along x
    assert speed_profile_error(1.4 * recorded, recorded) == 0.0  # within ±50 %
    # twice as fast for the first half, then still: 0.5 m too much, then 0.5 m too little,
    # each beyond the band by half the recorded 0.5 m
    fast = np.hstack([np.minimum(2 * t, 1.0), 0 * t])
    assert speed_profile_error(fast, recorded) == pytest.approx(0.5, abs=1e-12)


def test_data_rate_ignores_still_pairs_and_refuses_no_motion(stl):
    X, Y, _ = stl
    moving = np.linalg.norm(Y, axis=1) > 0
    # the still pairs do not enter: the rate of the moving pairs alone is the same
    assert data_rate(X, Y) == data_rate(X[moving], Y[moving])
    with pytest.raises(DataError, match="every velocity is zero"):
        data_rate(X, np.zeros_like(Y))


def test_the_epsilon_extension_is_bounded_by_a_count():
    """A score that always prefers the largest ε, with no cap from the rate (the zero-rate
    case: every candidate 0, the cap 0): the doubling stops after its count."""
    scored = []

    def score(gating, K, eps, metric):
        scored.append(eps)
        return -eps

    for epsilons, cap in (((0.0,), 0.0), ((1e-3, 1e-2), np.inf)):
        scored.clear()
        (_, _, eps), tried = search_metric_and_epsilon(
            score, "joint", 3, ["identity"], epsilons, (np.inf, "identity", epsilons[0]),
            extend=True, max_epsilon=cap)
        assert len(tried) <= len(epsilons) + MAX_EPSILON_DOUBLINGS
        assert eps == max(tried)  # the score's favourite, as far as the count allows
        assert len(scored) <= len(epsilons) - 1 + MAX_EPSILON_DOUBLINGS


STACKS = {
    "stl_kth_handovers": recordings.stl_handovers,
    "robottasks": recordings.robottasks,
    "kth_handover_sample": recordings.kth_clip,
    "human_robot_animations": recordings.vicon_clips,
}


@pytest.mark.parametrize("name", list(STACKS))
def test_demonstrations_of_stacked_real_recordings_are_found(name, stl):
    X, Y, labels = stl if name == "stl_kth_handovers" else STACKS[name]()
    truth = np.flatnonzero(np.diff(labels))
    for with_velocities in (True, False):
        found = infer_demonstrations(X, Y if with_velocities else None)
        assert_same_bits(np.flatnonzero(np.diff(found)), truth, why="integer indices of the cuts")
        assert demonstrations_doubt(found) is None


def test_auto_selection_refuses_fragments_and_says_to_pass_demo_ids(stl):
    """Pairs whose demonstrations cannot be told apart (here: the handovers cut into
    pieces of 4 pairs, each piece moved to its own place): no validation on fragments."""
    X, Y, labels = (a[: 80 * 40] for a in stl)
    pieces = np.arange(len(X)) // 4
    Xf = X + 0.5 * (pieces % 7)[:, None]  # every piece jumps away from the previous one
    assert demonstrations_doubt(infer_demonstrations(Xf, Y)) is not None
    with pytest.raises(DataError, match="pass demo_ids"):
        fit_stable_ds(Xf, Y)
    with pytest.raises(DataError, match="pass demo_ids"):
        fit_stable_ds(Xf, Y, n_components=3)  # ε is still searched
    model = fit_stable_ds(Xf, Y, n_components=3, demo_ids=labels[: len(X)])
    assert model.info["selection"]["n_demonstrations"] == 40


def test_fit_options_are_checked_and_misplaced_keywords_explained():
    with pytest.raises(SolverError, match="n_folds must be an integer ≥ 2"):
        FitOptions(n_folds=1)
    with pytest.raises(SolverError, match="epsilon_candidates must be positive"):
        FitOptions(epsilon_candidates=(0.0, 1.0))
    with pytest.raises(SolverError, match="component_candidates must be positive"):
        FitOptions(component_candidates=(0, 3))
    X = np.random.default_rng(0).normal(size=(200, 2))
    with pytest.raises(SolverError, match=r"options=FitOptions\(reg_covar=0.01\)"):
        fit_stable_ds(X, -X, n_components=2, reg_covar=0.01)


def test_verbose_shows_the_candidate_being_scored(stl, capsys):
    X, Y, labels = (a[: 80 * 30] for a in stl)
    settings = dict(n_components=3, metric="identity", gating="joint", demo_ids=labels)
    fit_stable_ds(X, Y, **settings)
    assert capsys.readouterr().err == ""  # quiet by default
    fit_stable_ds(X, Y, verbose=True, **settings)
    err = capsys.readouterr().err
    assert "validating" in err and "joint gating, K=3, ε=" in err and "identity metric" in err


def test_train_shows_a_progress_bar_on_a_terminal(tmp_path, repo_data, capsys, monkeypatch):
    import shutil
    import sys

    from handover_drake.cli import main

    folder = tmp_path / "stl"
    folder.mkdir()
    src = repo_data / "stl_kth_handovers" / "learning_data"
    for pair in ("P1", "P2", "P3"):
        for f in sorted(src.glob(f"{pair}_S1_handover_*.csv.gz"))[:4]:
            shutil.copy(f, folder / f.name)
    args = ["train", "--data", str(folder), "--format", "stl", "--out", str(tmp_path / "m.npz"),
            "--components", "2", "--metric", "identity", "--gating", "joint"]
    assert main(args) == 0
    assert "validating" not in capsys.readouterr().err  # not a terminal: no bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(args) == 0
    assert "validating" in capsys.readouterr().err


def test_a_diverging_validation_rollout_scores_inf():
    """Explicit Euler with a step far beyond a stiff model's range overflows: the
    candidate scores inf (it loses), the selection does not fail."""
    from handover_drake.ds.gmr import GMRDynamicalSystem
    from handover_drake.ds.validation import rollout_score

    stiff = GMRDynamicalSystem([1.0], np.zeros((1, 2)), np.eye(2)[None], -1e3 * np.eye(2)[None])
    path = np.linspace([1.0, 1.0], [0.0, 0.0], 400)
    with np.errstate(over="ignore", invalid="ignore"):
        assert rollout_score(stiff, [path], dt=1.0)["score"] == np.inf
    assert np.isfinite(rollout_score(stiff, [path], dt=1e-4)["score"])
