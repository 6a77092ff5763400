"""``handover-drake compare``: its arguments, the scenes it builds from the shipped data, and
the table, summary and figures of a small real comparison (two policies, one scene, two
sweep episodes), judged from the simulated runs it wrote."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from tolerances import assert_same_bits

from handover_drake.apps import compare
from handover_drake.apps.compare_table import FIGURE_ROWS, table_rows
from handover_drake.apps.sweep.draws import COOPERATIVE_FAULTS
from handover_drake.cli import comparison as compare_cli
from handover_drake.cli import main
from handover_drake.data.loaders import read_hand_poses
from handover_drake.data.stl_receivers import (
    DEFAULT_RECEIVERS,
    grasp_frame,
    read_handover,
    select_handovers,
)
from handover_drake.errors import DataError, HandoverError
from handover_drake.policies import POLICY_NAMES
from handover_drake.resources import resource_path
from handover_drake.scenario.receiver_controller import (
    KTH_GRASP_FRAME,
    replay_giver_path,
    replay_placement,
    replay_poses,
)

REPO = Path(__file__).resolve().parents[1]
STL = REPO / "data" / "stl_kth_handovers"

#: Positions placed by one rotation and translation keep their distances to float64
#: rounding of world coordinates of about a metre: 1e-9 m is many ULPs above that.
PLACEMENT_TOLERANCE_M = 1e-9


# --- arguments -----------------------------------------------------------------------------


def test_policies_come_in_the_catalogue_order_and_must_include_the_reference():
    assert compare.check_policies(["linear_ds", "pose_ds", "dmp"]) == (
        "pose_ds", "dmp", "linear_ds")
    for bad, message in ((["pose_ds", "spline"], "unknown giver policy 'spline'"),
                         (["pose_ds", "dmp", "dmp"], "names a policy twice"),
                         (["dmp"], "must include pose_ds")):
        with pytest.raises(HandoverError, match=message):
            compare.check_policies(bad)


def test_scenes_come_in_the_table_order_and_unknown_ones_are_refused():
    assert compare.check_scene_presets(["pose_changes", "moving"]) == ("moving",
                                                                       "pose_changes")
    with pytest.raises(HandoverError, match="unknown scene 'beach'"):
        compare.check_scene_presets(["moving", "beach"])


def test_the_help_shows_the_commands_defaults(capsys):
    assert compare_cli.EPISODES_HELP_DEFAULT == compare.DEFAULT_EPISODES
    assert compare_cli.RECEIVERS_HELP_DEFAULT == compare.DEFAULT_RECEIVERS == DEFAULT_RECEIVERS
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: all: " + " ".join(POLICY_NAMES) + ")" in text
    assert "(default: all: " + " ".join(compare.SCENE_PRESETS) + ")" in text


def test_bad_counts_fail_before_any_run(tmp_path):
    for name, kwargs in (("episodes", {"episodes": 0}), ("receivers", {"receivers": -1}),
                         ("jobs", {"jobs": 0}), ("seed", {"seed": -1})):
        with pytest.raises(HandoverError, match=f"{name} must be an integer"):
            compare.run_comparison(tmp_path, ["pose_ds"], presets=["moving"], **kwargs)
    assert list(tmp_path.iterdir()) == []


# --- the scenes from the shipped data ------------------------------------------------------


def test_the_grasp_rule_finds_the_sample_s_recorded_grasp():
    """On the KTH sample, which has grip forces, the wrists-closest rule lands on the frame
    at which the taker's grip force passes 1 N."""
    hands = read_hand_poses(resource_path("kth_sample_hands.npz"))
    assert grasp_frame(hands["taker_p"], hands["giver_p"]) == KTH_GRASP_FRAME


def test_the_receivers_are_one_handover_of_each_of_ten_pairs():
    chosen = select_handovers(STL, DEFAULT_RECEIVERS)
    pairs = [f.name.split("_")[0] for f in chosen]
    assert len(set(pairs)) == len(chosen) == DEFAULT_RECEIVERS
    assert all("_S1_" in f.name for f in chosen)
    assert select_handovers(STL, DEFAULT_RECEIVERS) == chosen  # deterministic
    with pytest.raises(DataError, match="fewer than the 10000 asked for"):
        select_handovers(STL, 10_000)


def test_the_scenes_replay_each_recorded_receiver_and_its_giver(tmp_path):
    scenes = compare.comparison_scenes(receivers=DEFAULT_RECEIVERS, receivers_dir=tmp_path)
    ids = [s.id for s in scenes]
    assert len(ids) == len(set(ids)) == len(compare.SCENE_PRESETS) + DEFAULT_RECEIVERS
    assert ids[:4] == ["moving", "mixed", "fixed", compare.SAMPLE_SCENE]
    assert ids[-1] == "pose_changes"
    stl_scenes = [s for s in scenes if s.replay_file]
    assert len(stl_scenes) == DEFAULT_RECEIVERS
    for scene in stl_scenes:
        scenario = compare.scene_scenario(scene, "dmp")
        assert scenario.giver.policy == "dmp"
        assert scenario.receiver.behaviour == "replay"
        source = STL / "learning_data" / str(np.load(scene.replay_file)["source"])
        recorded = read_handover(source)
        k = grasp_frame(recorded["taker_p"], recorded["giver_p"])
        placement = replay_placement(scenario)
        t, taker, _ = replay_poses(scenario.receiver.replay_file, *placement, 0, 0.0)
        t_giver, giver = replay_giver_path(scenario.receiver.replay_file, *placement, 0)
        # the replay runs from the start of the reach to the grasp, its hand ending at the
        # exchange, and the recorded giver is placed by the same rigid motion
        assert t[-1] == recorded["t"][k]  # the resampling's last time is its stop, as it is
        np.testing.assert_allclose(taker[-1], placement[0].translation(),
                                   atol=PLACEMENT_TOLERANCE_M)
        assert_same_bits(t_giver, t, why="both replays resample the same file's times by the "
                         "same elementwise arithmetic")
        gap_recorded = np.linalg.norm(recorded["taker_p"][k] - recorded["giver_p"][k])
        assert np.linalg.norm(taker[-1] - giver[-1]) == pytest.approx(
            gap_recorded, abs=PLACEMENT_TOLERANCE_M)


def test_a_missing_kth_folder_is_one_clear_error(tmp_path):
    with pytest.raises(HandoverError, match=r"not at .*typo; give --kth FOLDER"):
        compare.comparison_scenes(["replay_human"], 2, tmp_path / "typo", tmp_path)


# --- a run that fails is reported with its reason ------------------------------------------


def test_a_scene_not_handed_over_is_a_failed_run_with_the_plant_s_reason():
    """Stopped before the hands meet, the run has no joint grasp and no hand-over; the
    summary and the table list the scene with the verdict's reason."""
    scene = compare.Scene("moving", "moving")
    run = compare.run_scene(scene, "pose_ds", duration=0.3)
    assert run["success"] is False
    assert run["verdict"]["status"] == "failed" and run["verdict"]["reason"]
    assert math.isnan(run["time_to_joint_grasp"]) and run["events"]["release"] is None
    assert run["trace"]["t"][-1] == pytest.approx(0.3, abs=0.02)
    summary = compare.json_ready(compare.build_summary(
        [scene], ["pose_ds"], [run], {}, {"policies": ["pose_ds"]}))
    failures = summary["policies"]["pose_ds"]["failures"]
    assert failures == [{"scene": "moving", "reason": run["verdict"]["reason"]}]
    rows = {row[0]: row[1:] for row in table_rows(summary)}
    assert rows["scenes handed over"][0].startswith("0 of 1")
    assert rows["not handed over (scene: why)"] == [f"moving: {run['verdict']['reason']}"]


# --- a small real comparison ---------------------------------------------------------------


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """``compare`` with pose_ds and dmp on ``moving`` and two sweep episodes each."""
    folder = tmp_path_factory.mktemp("compare")
    out, json_path = folder / "out", folder / "compact.json"
    status = main(["compare", "--policies", "dmp", "pose_ds", "--scenes", "moving",
                   "--receivers", "0", "--episodes", "2", "--jobs", "1", "--out", str(out),
                   "--json", str(json_path)])
    assert status == 0
    return out, json.loads((out / "summary.json").read_text()), json_path


def _episodes(out: Path, policy: str) -> list[dict]:
    with open(out / compare.SWEEPS_FOLDER / policy / "episodes.csv", newline="") as f:
        return sorted(csv.DictReader(f), key=lambda r: int(r["episode"]))


def test_each_run_s_figures_are_those_of_its_simulation(small_run):
    _, summary, _ = small_run
    runs = summary["scenes"]["moving"]["runs"]
    assert list(runs) == ["pose_ds", "dmp"]
    for run in runs.values():
        assert run["success"] == (run["verdict"]["status"] == "success")
        events = run["events"]
        assert run["time_to_joint_grasp"] == events["joint_grasp"]
        if run["success"]:
            assert events["release"] is not None and events["release"] > events["joint_grasp"]
            assert run["handed_over_at"] == events["release"]
            assert run["transfer_time"] > 0
        # the giver reaches across the table in a few tenths of a metre, at a hand's speed
        assert 0.05 < run["path_length"] < 2.0
        assert 0.05 < run["peak_speed"] < 3.0
        assert run["n_peaks"] >= 1 and run["integrated_squared_jerk"] > 0
        assert run["dtw_to_human_cm"] is None  # the moving scene has no recorded giver
    # two different policies drive the giver along two different paths
    assert runs["dmp"]["path_length"] != runs["pose_ds"]["path_length"]


def test_the_sweeps_are_paired_episode_by_episode(small_run):
    out, summary, _ = small_run
    ours, theirs = _episodes(out, "dmp"), _episodes(out, "pose_ds")
    assert len(ours) == len(theirs) == 2
    header = list(ours[0])
    inputs = header[:header.index("outcome")]  # the drawn inputs precede the outcome
    assert {"episode", "giver_speed_scale", "object", "fault", "fault_seed"} <= set(inputs)
    for a, b in zip(ours, theirs, strict=True):
        assert {k: a[k] for k in inputs} == {k: b[k] for k in inputs}
    for policy, rows in (("dmp", ours), ("pose_ds", theirs)):
        sweep = summary["policies"][policy]["sweep"]
        cooperative = [r for r in rows if r["fault"] in COOPERATIVE_FAULTS]
        assert sweep["handover_rate"]["of"] == len(cooperative)
        assert sweep["handover_rate"]["count"] == sum(r["success"] == "true"
                                                      for r in cooperative)
    paired = summary["policies"]["dmp"]["sweep"]["against_pose_ds"]
    assert paired["episodes"] == 2
    times = [float(r["joint_grasp_time"]) - float(s["joint_grasp_time"])
             for r, s in zip(ours, theirs, strict=True)
             if r["joint_grasp_time"] not in ("", "nan") and s["joint_grasp_time"] not in
             ("", "nan")]
    assert paired["time_to_joint_grasp"]["n_pairs"] == len(times)
    if times:  # the median of the paired differences, as the episodes' table has them
        assert paired["time_to_joint_grasp"]["median_difference"] == pytest.approx(
            float(np.median(times)), abs=1e-9)


def test_the_table_shows_the_summary_s_figures(small_run):
    out, summary, _ = small_run
    table = (out / "table.md").read_text()
    rows = {row[0]: row[1:] for row in table_rows(summary)}
    assert [c.strip() for c in table.splitlines()[4].strip("|").split("|")] == [
        "figure", "pose_ds", "dmp"]
    for label, key, decimals in FIGURE_ROWS:
        for cell, policy in zip(rows[label], ("pose_ds", "dmp"), strict=True):
            value = summary["scenes"]["moving"]["runs"][policy][key]
            if value is None:
                assert cell == "–"
            else:  # one scene: the median is that run's figure
                assert cell.startswith(f"{value:.{decimals}f}"), (label, cell, value)
            assert f"| {label} |" in table
    assert rows["handed over vs pose_ds, paired scenes (McNemar)"][0] == "reference"
    assert (out / "table.csv").read_text().splitlines()[0] == "figure,pose_ds,dmp"


def test_the_figures_and_the_compact_json_are_written(small_run):
    out, summary, json_path = small_run
    for name in ("paths", "speeds"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "<svg" in (out / f"{name}.svg").read_text()[:2000]
    assert summary["files"]["paths"] == "paths.png"
    compact = json.loads(json_path.read_text())
    assert "files" not in compact and "events" not in compact["scenes"]["moving"]["runs"][
        "dmp"]
    assert compact["settings"]["sweep"]["episodes"] == 2
    for key in ("commit", "date_utc", "cpu_model", "load_average_start", "load_average_end"):
        assert compact["stamp"][key] not in (None, "")
    assert compact["policies"]["dmp"]["scenes"]["figures"]["path_length"]["median"] == \
        pytest.approx(summary["scenes"]["moving"]["runs"]["dmp"]["path_length"], rel=1e-5)


# --- the docs' section ---------------------------------------------------------------------


def test_the_results_page_says_what_its_json_says(small_run, tmp_path):
    """The Results section renders whatever comparison.json holds: its counts and cells."""
    sys.path.insert(0, str(REPO / "tools"))
    import render_results

    _, _, json_path = small_run
    data = json.loads(json_path.read_text())
    data["command"] = "handover-drake compare --episodes 2"
    text = render_results.comparison_section(data)
    assert "on the same 1 scenes (`moving`" in text
    assert "a fault sweep of 2 episodes of `moving`" in text
    assert "| figure | pose_ds | dmp |" in text
    data["settings"]["sweep"]["episodes"] = 7
    assert "a fault sweep of 7 episodes" in render_results.comparison_section(data)
