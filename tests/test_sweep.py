"""The sweep engine: per-episode inputs from (seed, index), CSV rows, resume, interrupt,
summary, joblib processes and a Dask LocalCluster; one short real-simulation sweep."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from handover_drake.apps.sweep import (
    CSV_NAME,
    FAULT_KINDS,
    NO_RANDOMIZATION,
    OUTCOME_COLUMNS,
    Randomization,
    apply_inputs,
    episode_inputs,
    fault_config,
    kinematic_episode,
    read_rows,
    run_sweep,
)
from handover_drake.errors import HandoverError, ScenarioError
from handover_drake.resources import default_model_path
from handover_drake.scenario.config import Scenario

REPO = Path(__file__).resolve().parents[1]
#: Columns that depend on the machine's speed, not on the episode.
TIMING = ("wall_s",)


@pytest.fixture(scope="module")
def model_path() -> str:
    return str(default_model_path())


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario(name="moving", duration=4.0)


def kinematic_sweep(scenario, out, model_path, episodes, **kw):
    return run_sweep(scenario, episodes, out=out, episode="kinematic", model=model_path,
                     progress=False, **kw)


def without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_episode_inputs_depend_only_on_seed_and_index():
    r = Randomization()
    assert episode_inputs(r, 3, 17) == episode_inputs(r, 3, 17)
    assert episode_inputs(r, 3, 17) != episode_inputs(r, 3, 18)
    assert episode_inputs(r, 3, 17) != episode_inputs(r, 4, 17)
    inputs = [episode_inputs(r, 0, i) for i in range(400)]
    assert {i["fault"] for i in inputs} == set(FAULT_KINDS)
    assert {i["object"] for i in inputs} == set(r.objects)
    assert {(i["object"], i["object_mass_kg"]) for i in inputs} == {
        ("cylinder_300g", 0.3), ("cuboid_100g", 0.1), ("cylinder_1kg", 1.0)}
    speeds = np.array([i["receiver_speed_scale"] for i in inputs])
    assert speeds.min() >= r.receiver_speed_scale[0] and speeds.max() <= r.receiver_speed_scale[1]
    offsets = np.array([[float(x) for x in i["giver_q0_offset_deg"].split()] for i in inputs])
    assert offsets.shape == (400, 7) and np.abs(offsets).max() <= r.joint_offset_deg
    assert np.abs(offsets).max() > 0.9 * r.joint_offset_deg


def test_apply_inputs_changes_a_copy(scenario):
    inputs = episode_inputs(Randomization(faults=()), 5, 2)
    s = apply_inputs(scenario, inputs)
    assert s is not scenario and scenario.giver.speed_scale == 1.0
    assert s.giver.speed_scale == pytest.approx(inputs["giver_speed_scale"])
    assert s.receiver.speed_scale == pytest.approx(inputs["receiver_speed_scale"])
    assert s.object == inputs["object"]
    dq = np.array(s.receiver.q0_deg) - np.array(scenario.receiver.q0_deg)
    np.testing.assert_allclose(dq, [float(x) for x in inputs["receiver_q0_offset_deg"].split()])
    assert s.receiver.base_xyz[0] - scenario.receiver.base_xyz[0] == pytest.approx(
        inputs["receiver_base_dx"])


def test_a_drawn_object_is_simulated_with_its_own_mass(scenario):
    """The object_mass_kg column is the drawn model's mass, so a scenario's override goes."""
    heavy = dataclasses.replace(scenario, object_mass=0.5)
    inputs = episode_inputs(Randomization(faults=()), 5, 2)
    assert inputs["object"] and inputs["object_mass_kg"] > 0
    assert apply_inputs(heavy, inputs).object_mass == 0.0
    kept = apply_inputs(heavy, episode_inputs(NO_RANDOMIZATION, 0, 0))  # no object drawn
    assert kept.object_mass == 0.5


def test_fault_kinds_map_to_fault_configs():
    assert not fault_config("none", 0.0, 1).is_active()
    for kind in FAULT_KINDS[1:]:
        f = fault_config(kind, 0.2, 1)
        assert f.is_active(), kind
    assert fault_config("perception_delay", 0.2, 1).perception.delay == 0.2
    assert fault_config("receiver_never_pulls", 0.0, 1).receiver.never_pulls
    with pytest.raises(ScenarioError, match="unknown fault kind"):
        fault_config("gremlins", 0.0, 1)


def test_object_masses_and_sizes_come_from_the_models():
    """The catalogue read from the SDF files is what the plant simulates (one source)."""
    from pydrake.systems.framework import DiagramBuilder

    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.objects import OBJECTS
    from handover_drake.scenario.station import add_plant

    assert {n: OBJECTS[n].mass for n in OBJECTS} == {
        "cylinder_300g": 0.3, "cuboid_100g": 0.1, "cylinder_1kg": 1.0}
    for name, model in OBJECTS.items():
        s = load_scenario("moving")
        s.object = name
        station = add_plant(DiagramBuilder(), s)
        assert station.object_body.default_mass() == model.mass  # parsed from one text
        assert station.object_half_width == model.half_width


def test_sweep_writes_one_row_per_episode_and_a_consistent_summary(scenario, model_path, tmp_path):
    result = kinematic_sweep(scenario, tmp_path, model_path, 4)
    rows = read_rows(tmp_path / CSV_NAME)
    assert sorted(int(r["episode"]) for r in rows) == [0, 1, 2, 3]
    assert set(OUTCOME_COLUMNS) <= set(rows[0])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary == json.loads(json.dumps(result.summary))
    successes = [r["success"] == "true" for r in rows]
    assert summary["episodes"] == 4 and summary["complete"]
    assert summary["success_count"] == sum(successes)
    assert summary["success_rate"] == pytest.approx(sum(successes) / 4)
    assert summary["drop_count"] == 0
    release = [float(r["release_time"]) for r in rows if r["release_time"]]
    assert release, "no kinematic episode met within the scenario's duration"
    assert summary["release_time_s"]["median"] == pytest.approx(np.median(release))
    assert summary["release_time_s"]["count"] == len(release)
    for r in rows:  # the hands meet between their start positions (x 0.55 and 0.93 m)
        if r["outcome"] == "handed_over":
            assert 0.55 < float(r["exchange_x"]) < 0.98
    assert summary["episodes_per_second"] > 0
    # each row's outcome is what the episode function gives for that row's inputs
    row = min(rows, key=lambda r: int(r["episode"]))
    again = kinematic_episode(scenario, episode_inputs(Randomization(), 0, 0), model=model_path)
    assert row["outcome"] == again["outcome"]
    if math.isfinite(again["release_time"]):
        assert float(row["release_time"]) == pytest.approx(again["release_time"])
    assert (tmp_path / "sweep.json").exists()


def test_summary_rates_carry_wilson_intervals():
    """Every outcome's rate, overall and per fault, with its 95 % Wilson interval; the
    giver's and the receiver's drops are told apart and add up to all drops."""
    from handover_drake.apps.sweep import RATE_NAMES, summarize
    from handover_drake.evaluation.statistics import wilson_interval

    def row(outcome, fault, success=False, dropped=False):
        return {"outcome": outcome, "fault": fault, "success": str(success).lower(),
                "dropped": str(dropped).lower(), "release_time": ""}

    rows = ([row("handed_over", "none", success=True)] * 17
            + [row("kept", "receiver_never_pulls")] * 5
            + [row("dropped_by_receiver", "receiver_lets_go", dropped=True)] * 2
            + [row("dropped", "receiver_lets_go", dropped=True)]
            + [row("error", "none")])
    rows = [dict(r, episode=str(i)) for i, r in enumerate(rows)]  # as episodes.csv holds
    s = summarize(rows, 26, 26, 1.0)
    assert set(s["rates"]) == set(RATE_NAMES)
    expect = {"success": 17, "handed_over": 17, "kept": 5, "dropped": 3, "dropped_by_giver": 1,
              "dropped_by_receiver": 2, "released_early": 0, "incomplete": 0, "error": 1}
    for name, count in expect.items():
        r = s["rates"][name]
        assert (r["count"], r["of"]) == (count, 26), name
        assert r["rate"] == pytest.approx(count / 26)
        assert r["ci95"] == pytest.approx(list(wilson_interval(count, 26)))
        assert r["ci95"][0] <= r["rate"] <= r["ci95"][1]
    assert s["rates"]["released_early"]["ci95"][1] > 0.1  # 0 of 26 is not "never"
    lets_go = s["by_fault"]["receiver_lets_go"]["rates"]
    assert lets_go["dropped"]["count"] == 3 and lets_go["dropped"]["of"] == 3
    assert lets_go["dropped_by_giver"]["ci95"] == pytest.approx(list(wilson_interval(1, 3)))
    assert s["by_fault"]["none"]["rates"]["error"]["count"] == 1
    assert s["confidence"]["level"] == 0.95 and "Wilson" in s["confidence"]["method"]
    # where the receiver cooperates: the 18 fault-free episodes, not the others
    coop = s["cooperative"]
    assert (coop["handed_over"]["count"], coop["handed_over"]["of"]) == (17, 18)
    assert coop["error"]["count"] == 1 and coop["kept"]["count"] == 0
    assert "receiver_never_pulls" not in s["cooperative_faults"]
    json.dumps(s)  # plain JSON


def test_resume_skips_finished_episodes_and_reproduces_the_rest(scenario, model_path, tmp_path):
    first = kinematic_sweep(scenario, tmp_path / "a", model_path, 3)
    before = (tmp_path / "a" / CSV_NAME).read_text()
    resumed = kinematic_sweep(scenario, tmp_path / "a", model_path, 5)
    after = (tmp_path / "a" / CSV_NAME).read_text()
    assert after.startswith(before)  # finished rows untouched
    assert resumed.summary["episodes_this_run"] == 2 and resumed.summary["episodes"] == 5
    assert first.summary["episodes"] == 3
    fresh = kinematic_sweep(scenario, tmp_path / "b", model_path, 5)
    assert without_timing(resumed.rows) == without_timing(fresh.rows)
    # nothing left to do: no new rows
    again = kinematic_sweep(scenario, tmp_path / "a", model_path, 5)
    assert again.summary["episodes_this_run"] == 0
    assert (tmp_path / "a" / CSV_NAME).read_text() == after


def test_resume_cuts_a_torn_last_line(scenario, model_path, tmp_path):
    kinematic_sweep(scenario, tmp_path, model_path, 2)
    path = tmp_path / CSV_NAME
    text = path.read_text()
    last = text.splitlines()[-1]
    episode_cut = int(last.split(",")[0])
    path.write_text(text[: len(text) - len(last) // 2 - 1])  # a row cut mid-write
    assert len(read_rows(path)) == 1
    result = kinematic_sweep(scenario, tmp_path, model_path, 2)
    assert result.summary["episodes_this_run"] == 1
    rows = read_rows(path)
    assert sorted(int(r["episode"]) for r in rows) == [0, 1]
    assert episode_cut in {int(r["episode"]) for r in rows}
    assert path.read_text().count("\n") == 3


def test_resume_with_other_settings_is_refused(scenario, model_path, tmp_path):
    kinematic_sweep(scenario, tmp_path, model_path, 1)
    with pytest.raises(HandoverError, match=r"other settings .*seed"):
        kinematic_sweep(scenario, tmp_path, model_path, 1, seed=9)


def test_two_processes_give_the_same_rows_as_one(scenario, model_path, tmp_path):
    serial = kinematic_sweep(scenario, tmp_path / "s", model_path, 4, jobs=1)
    parallel = kinematic_sweep(scenario, tmp_path / "p", model_path, 4, jobs=2)
    assert parallel.summary["backend"] == "joblib:2"
    assert without_timing(serial.rows) == without_timing(parallel.rows)


def test_sweep_on_a_dask_local_cluster(scenario, model_path, tmp_path):
    from dask.distributed import LocalCluster

    serial = kinematic_sweep(scenario, tmp_path / "s", model_path, 3)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        result = kinematic_sweep(scenario, tmp_path / "d", model_path, 3,
                                 dask_scheduler=cluster.scheduler_address)
    assert result.summary["backend"].startswith("dask:tcp://127.0.0.1")
    assert without_timing(result.rows) == without_timing(serial.rows)


def test_unreachable_dask_scheduler_is_a_clean_error(scenario, model_path, tmp_path,
                                                     monkeypatch):
    monkeypatch.setattr("handover_drake.apps.sweep.executors.DASK_CONNECT_TIMEOUT", 1.0)
    with pytest.raises(HandoverError, match="cannot connect to the Dask scheduler"):
        kinematic_sweep(scenario, tmp_path, model_path, 1, dask_scheduler="tcp://127.0.0.1:9")


def failing_episode(scenario, inputs, model=None):
    if inputs["episode"] == 1:
        raise ScenarioError("the simulation failed at t = 1.00 s: test")
    return {"outcome": "handed_over", "success": True, "dropped": False, "release_time": 1.5}


def test_a_failing_episode_becomes_an_error_row(scenario, tmp_path):
    result = run_sweep(scenario, 3, out=tmp_path, episode=failing_episode, progress=False)
    rows = {int(r["episode"]): r for r in result.rows}
    assert rows[1]["outcome"] == "error" and "failed at t = 1.00 s" in rows[1]["error"]
    assert rows[0]["outcome"] == rows[2]["outcome"] == "handed_over"
    assert result.summary["error_count"] == 1 and result.summary["success_count"] == 2
    assert result.summary["release_time_s"]["median"] == 1.5
    assert result.summary["release_time_s"]["count"] == 2


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(episodes=0), "episodes must be a positive integer"),
        (dict(episodes=2, jobs=0), "jobs must be a positive integer"),
        (dict(episodes=2, seed=-1), "seed must be a non-negative integer"),
        (dict(episodes=2, randomize=Randomization(faults=("gremlins",))), "unknown fault kinds"),
        (dict(episodes=2, episode="quantum"), "unknown episode kind"),
    ],
)
def test_bad_sweep_arguments(scenario, tmp_path, kwargs, message):
    with pytest.raises(HandoverError, match=message):
        run_sweep(scenario, out=tmp_path, progress=False, **kwargs)


def test_interrupted_cli_sweep_keeps_finished_rows_and_resumes(model_path, tmp_path):
    from handover_drake.scenario.config import scenario_to_yaml

    out = tmp_path / "sweep"
    scenario_file = tmp_path / "short.yaml"
    scenario_file.write_text(scenario_to_yaml(Scenario(name="short", duration=3.0)))
    cmd = [sys.executable, "-m", "handover_drake.cli", "sweep", "--scenario", str(scenario_file),
           "--episodes", "40", "--out", str(out), "--episode", "kinematic",
           "--model", model_path]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            cwd=tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline:
        if len(read_rows(out / CSV_NAME)) >= 2:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert err.decode().strip().splitlines()[-1] == "handover-drake sweep: interrupted"
    kept = read_rows(out / CSV_NAME)
    assert 2 <= len(kept) < 40
    assert len({r["episode"] for r in kept}) == len(kept)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"]
    assert summary["episodes"] == len(kept)
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = read_rows(out / CSV_NAME)
    assert sorted(int(r["episode"]) for r in rows) == list(range(40))
    for r in kept:  # the rows kept across the interrupt are unchanged
        assert next(x for x in rows if x["episode"] == r["episode"]) == r
    with open(out / CSV_NAME, newline="") as f:
        assert all(len(line) == len(rows[0]) for line in csv.reader(f))


def test_short_real_simulation_sweep(tmp_path):
    """Two episodes of the Drake contact simulation, randomised, through run_sweep."""
    scenario = Scenario(name="moving", duration=4.0)
    randomize = Randomization(objects=("cylinder_300g",), faults=("none",))
    result = run_sweep(scenario, 2, out=tmp_path, randomize=randomize, progress=False)
    rows = result.rows
    assert [int(r["episode"]) for r in rows] == [0, 1]
    # no fault, a 0.3 kg cylinder, the receiver 0.5-1.2x as fast: both hand over in 4 s
    # (the two draws of seed 0 meet at 1.5 s and 2.6 s)
    for r in rows:
        assert r["outcome"] == "handed_over", r
        assert r["success"] == "true" and r["dropped"] == "false"
        assert float(r["peak_giver_load"]) > 0.5 * 0.3 * 9.81  # it carried the object
        assert float(r["joint_grasp_time"]) < float(r["release_time"]) < 4.0
        assert float(r["giver_load_at_release"]) < 0.0  # the receiver held it then
        assert r["exchange_x"] != ""
    assert rows[0]["joint_grasp_time"] != rows[1]["joint_grasp_time"]  # randomised
    assert result.summary["rates"]["handed_over"]["count"] == 2
    assert result.summary["drop_count"] == 0


def test_supported_fault_kinds_follow_the_scenario():
    from handover_drake.apps.sweep import supported_fault_kinds
    from handover_drake.scenario.config import load_scenario

    assert supported_fault_kinds(load_scenario("moving")) == FAULT_KINDS
    fixed = supported_fault_kinds(load_scenario("fixed"))
    assert "perception_delay" not in fixed and "receiver_never_pulls" in fixed
    replay = supported_fault_kinds(load_scenario("replay_human"))
    assert "receiver_late" not in replay and "perception_dropout" in replay
    inputs = [episode_inputs(Randomization(faults=fixed), 0, i) for i in range(100)]
    assert {i["fault"] for i in inputs} == set(fixed)


@pytest.mark.parametrize(
    "facts, outcome",
    [
        (dict(success=True, dropped=False, released=True, in_giver=False,
              released_early=False), "handed_over"),
        (dict(success=False, dropped=False, released=False, in_giver=True,
              released_early=False, timed_out=True), "kept"),
        (dict(success=False, dropped=False, released=False, in_giver=True,
              released_early=False, timed_out=False), "incomplete"),
        (dict(success=False, dropped=True, released=False, in_giver=False,
              released_early=False), "dropped"),
        (dict(success=False, dropped=True, released=True, in_giver=False,
              released_early=True), "dropped"),
        (dict(success=False, dropped=True, released=True, in_giver=False,
              released_early=False), "dropped_by_receiver"),
        (dict(success=False, dropped=False, released=True, in_giver=False,
              released_early=True), "released_early"),
    ],
)
def test_outcome_classification(facts, outcome):
    from handover_drake.apps.sweep import classify_outcome

    assert classify_outcome(**facts) == outcome
