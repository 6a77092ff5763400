"""The ``recorded`` training recipe: real reaches only, held out by clip, deterministic, with
its sources named; and the ``synthetic`` name of the default's recipe."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake.cli import main
from handover_drake.data.preprocessing import start_side
from handover_drake.data.presets import PRESETS, preset_data, train_preset
from handover_drake.data.recorded import (
    clip_group,
    into_training_half_space,
    presented_upright,
    split_by_clip,
)
from handover_drake.ds import load_model
from handover_drake.errors import DataError


@pytest.fixture(scope="module")
def recorded():
    return preset_data("recorded", seed=0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("recorded") / "recorded.npz"
    model, report = train_preset("recorded", out=out, seed=0)
    return model, report, out


def test_recorded_set_is_real_reaches_split_by_whole_clips(recorded):
    clips_train = [d.meta["clip"] for d in recorded.train]
    clips_test = [d.meta["clip"] for d in recorded.test]
    assert len(clips_train) + len(clips_test) == 18
    assert not set(clips_train) & set(clips_test)  # no clip on both sides
    assert len(set(clips_train)) == len(clips_train)
    for d in recorded.train + recorded.test:
        assert d.meta["format"] == "vicon" and "synthetic" not in d.meta
    # every kind of reach (folder x upright) with more than one clip is in both sets
    groups = {clip_group(d) for d in recorded.train + recorded.test}
    for g in groups:
        n = sum(clip_group(d) == g for d in recorded.train + recorded.test)
        if n > 1:
            assert any(clip_group(d) == g for d in recorded.test), g
            assert any(clip_group(d) == g for d in recorded.train), g


def test_training_reaches_start_in_the_trained_half_space(recorded):
    assert all(start_side(d) < 0 for d in recorded.train)
    mirrored = [d for d in recorded.train if d.meta["mirrored"]]
    assert mirrored and all("(mirrored)" in d.source for d in mirrored)
    # the held-out reaches are as recorded: some start on the untrained side (Figure 5)
    assert any(start_side(d) > 0 for d in recorded.test)


def test_split_is_seeded_and_stratified(recorded):
    demos = recorded.train + recorded.test
    a = split_by_clip(demos, 1 / 3, seed=0)
    b = split_by_clip(demos, 1 / 3, seed=0)
    c = split_by_clip(demos, 1 / 3, seed=1)
    names = [[d.meta["clip"] for d in part] for part in (*a, *b, *c)]
    assert names[0] == names[2] and names[1] == names[3]
    assert names[1] != names[5]  # another seed holds out other clips
    with pytest.raises(DataError, match="test_fraction must be between 0 and 1"):
        split_by_clip(demos, 1.0)


def test_mirroring_into_the_half_space_keeps_the_target(recorded):
    d = next(x for x in recorded.test if start_side(x) > 0)
    (m,) = into_training_half_space([d])
    assert start_side(m) < 0 and m.meta["mirrored"]
    for a, b in ((m.target_p, d.target_p), (m.target_Q, d.target_Q)):
        assert_same_bits(a, b, why="mirroring keeps the target arrays")
    assert presented_upright(m) == presented_upright(d)


def test_recorded_preset_report_names_its_sources(trained, recorded):
    model, report, _ = trained
    assert report["synthetic"] is False and model.info["preset"] == "recorded"
    (src,) = report["sources"]
    assert src["path"] == "data/human_robot_animations" and src["format"] == "vicon"
    assert src["contributes"]
    assert src["n_demos_train"] == report["n_demos_train"] == len(recorded.train)
    assert src["n_demos_test"] == report["n_demos_test"] == len(recorded.test)
    assert src["n_samples_train"] == sum(d.n_samples for d in recorded.train)
    # one pair per sample but the last of each reach (forward differences)
    assert src["n_pairs_train"] == src["n_samples_train"] - len(recorded.train)
    assert src["clips_test"] == [d.meta["clip"] for d in recorded.test]
    assert "recorded reaches: data/human_robot_animations" in model.info["source"]
    assert report["stability_margin"] <= -PRESETS["recorded"]["epsilon"] + 1e-9
    assert report["rollouts_converged"] == 1.0


def test_recorded_preset_is_deterministic(trained):
    model, _, _ = trained
    again, _ = train_preset("recorded", seed=0)
    # EM is deterministic; the interior-point gains agree to the solver's accuracy
    # (as for the shipped default model, tests/test_data_presets.py)
    for name in ("priors", "means", "covariances"):
        np.testing.assert_allclose(getattr(again, name), getattr(model, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    np.testing.assert_allclose(again.gains, model.gains, rtol=1e-4, atol=1e-6)


def test_synthetic_is_the_default_recipe_by_name():
    assert PRESETS["synthetic"] is PRESETS["default"]
    assert PRESETS["synthetic"]["source"] == "synthetic"
    a, b = preset_data("synthetic"), preset_data("default")
    assert [d.source for d in a.train] == [d.source for d in b.train]
    assert_same_bits(a.train[0].p, b.train[0].p, why="one seeded recipe run twice")


def test_cli_trains_and_evaluates_the_recorded_preset(trained, tmp_path, capsys):
    _, _, model_path = trained
    out = tmp_path / "m.npz"
    assert main(["train", "--preset", "recorded", "--out", str(out)]) == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["preset"] == "recorded" and summary["report"]["sources"][0]["n_pairs_train"]
    np.testing.assert_allclose(load_model(out).means, load_model(model_path).means, rtol=1e-9,
                               atol=1e-12)
    ev = tmp_path / "ev"
    assert main(["evaluate", "--model", str(out), "--preset", "recorded", "--out", str(ev)]) == 0
    s = json.loads((ev / "summary.json").read_text())
    assert s["source"].startswith("RECORDED")
    assert s["table1"]["test"]["n_trajectories"] == summary["report"]["n_demos_test"]
    assert s["figure5"] is not None
    capsys.readouterr()
    assert main(["evaluate", "--preset", "recorded", "--data", "data", "--format", "vicon",
                 "--out", str(tmp_path / "e2")]) == 1
    assert "--preset names the demonstrations of Table 1 without --data" in capsys.readouterr().err
    assert main(["evaluate", "--preset", "nope", "--out", str(tmp_path / "e3")]) == 1
    assert "unknown --preset 'nope'" in capsys.readouterr().err


def test_cli_trains_on_the_vicon_format(repo_data, tmp_path, capsys):
    out = tmp_path / "v.npz"
    settings = ["--components", "3", "--epsilon", "0.1", "--metric", "identity", "--gating",
                "joint", "--half-space"]
    assert main(["train", "--data", str(repo_data / "human_robot_animations"), "--format",
                 "vicon", "--out", str(out), *settings]) == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["format"] == "vicon" and summary["data_info"]["n_demos"] == 18
    assert load_model(out).dim == 6
