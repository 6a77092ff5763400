"""Table 1, Figure 5 and the moving-target test (section 4.3) on the shipped model and real data."""

from __future__ import annotations

import numpy as np
import pytest

from handover_drake.apps.experiments import (
    evaluate_model,
    figure5,
    interpolated_target,
    linear_ds,
    moving_target_experiment,
    rollout_demonstrations,
    table1,
    untrained_side,
)
from handover_drake.data import Demonstration
from handover_drake.data.moving_target import participant_pair, split_by_pair
from handover_drake.data.presets import preset_demonstrations
from handover_drake.ds import PoseDS, load_model
from handover_drake.errors import DataError, HandoverError
from handover_drake.resources import default_model_path


@pytest.fixture(scope="module")
def model():
    return load_model(default_model_path())


@pytest.fixture(scope="module")
def preset():
    return preset_demonstrations("default", seed=0)


def test_interpolated_target_hand_values():
    f = interpolated_target([0.0, 1.0], [[0, 0, 0], [2, 4, 6]])
    p, q = f(0.5)
    np.testing.assert_allclose(p, [1, 2, 3])
    np.testing.assert_allclose(q, [1, 0, 0, 0])
    np.testing.assert_allclose(f(7.0)[0], [2, 4, 6])  # held after the end
    np.testing.assert_allclose(f(-1.0)[0], [0, 0, 0])


def test_linear_ds_is_minus_xi():
    m = linear_ds(3)
    X = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_allclose(m.predict(X), -X)
    assert m.stability_margin() == pytest.approx(-1.0)


def test_rollouts_are_sampled_at_the_demonstration_rate():
    # linear DS from 1 m away along x̂ < 0, 24 Hz demo of 2 s: exp(-t) decay, Euler at
    # dt = 1/24/5, sampled back at 24 Hz
    t = np.arange(49) / 24.0
    p = np.outer(1 - t / 2, [-1.0, 0, 0])
    demo = Demonstration(t=t, p=p, Q=None, target_p=np.zeros(3))
    (r,) = rollout_demonstrations(PoseDS(linear_ds(3)), [demo])
    assert r.p.shape == (49, 3)
    np.testing.assert_allclose(r.t, t, atol=1e-9)
    np.testing.assert_allclose(r.p[:, 0], -np.exp(-t), rtol=0.02)
    (short,) = rollout_demonstrations(PoseDS(linear_ds(3)), [demo], duration_factor=5.0,
                                      stop_at_human_end=True)
    assert np.linalg.norm(short.p[-1]) <= 1e-3 + 1e-9  # as close as the human got (1 mm)
    assert np.linalg.norm(short.p[-2]) > 1e-3
    assert short.t[-1] == pytest.approx(-np.log(1e-3), abs=0.05)  # exp(-t) = 1 mm


def test_table1_on_the_shipped_model(model, preset):
    train, test = preset
    t1 = table1(model, train, test)
    for name in ("train", "test"):
        m = t1[name].metrics
        assert m.n_trajectories == len(train if name == "train" else test)
        assert 0 <= m.M1 <= 1 and 0 <= m.M2 <= 2 and 0 <= m.M3 <= 1
        # the learned model reproduces the demonstrations closely (paper: M1 ≈ 0.02)
        assert m.M1 < 0.05
        assert t1[name].extra["mean_aligned_position_gap_m"] < 0.03


def test_figure5_mirroring_helps_in_the_untrained_half_space(model, preset):
    _, test = preset
    unseen = untrained_side(test)
    assert unseen and all(d.meta["mirrored"] for d in unseen)
    f5 = figure5(model, test)
    on, off = f5["mirroring_on"], f5["mirroring_off"]
    assert on.metrics.n_trajectories == off.metrics.n_trajectories == len(unseen)
    assert on.metrics.M1 < off.metrics.M1
    assert on.extra["mean_aligned_position_gap_m"] < off.extra["mean_aligned_position_gap_m"]


def test_evaluate_model_rejects_empty_input(model):
    with pytest.raises(DataError, match="no demonstrations"):
        evaluate_model(PoseDS(model), [])
    with pytest.raises(DataError, match="untrained half-space"):
        figure5(model, preset_demonstrations("default", seed=0)[0])


def test_split_by_pair_keeps_pairs_apart():
    class D:
        def __init__(self, s):
            self.source = s

    demos = [D(f"x/P{k % 5 + 1}_S1_handover_{k}.csv") for k in range(20)]
    train, test, pairs = split_by_pair(demos, 0.4, seed=1)
    assert len(pairs) == 2
    assert {participant_pair(d) for d in train} == set(pairs)
    assert not {participant_pair(d) for d in test} & set(pairs)
    with pytest.raises(HandoverError, match="train_fraction"):
        split_by_pair(demos, 1.0)


def test_moving_target_on_real_kth_handovers(repo_data):
    res = moving_target_experiment(repo_data / "stl_kth_handovers", max_train=120,
                                   max_test=25, seed=0)
    info = res.info
    assert info["n_test"] == 25 and info["n_train"] == 120
    assert not set(info["train_pairs"]) & {participant_pair(d) for d in
                                            [type("D", (), {"source": c["label"]})
                                             for c in res.methods["linear DS (V = -xi)"].cases]}
    # the giver holds the baton about 35 cm from the taker's wrist
    assert 0.25 < np.linalg.norm(info["target_offset_m"]) < 0.45
    assert info["stability_margin"]["stable GMR (EM + SDP gains)"] < 0
    for row in res.methods.values():
        m = row.metrics
        assert m.position_only and m.n_trajectories == 25
        assert 0 <= m.M1 <= 1 and 0 <= m.M2 <= 2 and 0 <= m.M3 <= 1
    stable = res.methods["stable GMR (EM + SDP gains)"].extra
    frozen = res.methods["stable DS, target frozen at start"].extra
    moving = stable["mean_aligned_position_gap_m"]
    # following the recorded (moving) taker hand matters: a frozen target ends far from
    # where the giver's hand ended (the final error: more than 2.5 times as far from it as
    # the DS that follows the hand at the givers' own speed), and its path is farther too
    assert stable["mean_final_position_error_m"] < 0.4 * frozen["mean_final_position_error_m"]
    assert moving < frozen["mean_aligned_position_gap_m"]
    assert moving < 0.15
    linear = res.methods["linear DS (V = -xi)"].extra
    assert moving < 0.8 * linear["mean_aligned_position_gap_m"]
    paired = res.paired()
    assert set(paired) == set(res.methods) - {"stable GMR (EM + SDP gains)"}
    for row in paired.values():
        assert 0.0 <= row["fraction_reference_gap_smaller"] <= 1.0
    frozen_row = paired["stable DS, target frozen at start"]
    assert frozen_row["fraction_reference_gap_smaller"] > 0.6
    assert frozen_row["mean_gap_difference_m"] > 0.0
