"""What the commands tell a newcomer: the hardware controller's release phase by name, where
a sweep ran, every file evaluate wrote, the report's progress, demonstrations labelled by
their source."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from handover_drake.apps import experiments
from handover_drake.apps.experiment_figures import demonstration_label
from handover_drake.cli import main
from handover_drake.data import load_demonstrations
from handover_drake.data.presets import preset_demonstrations
from handover_drake.hardware.station import describe_release
from handover_drake.resources import default_model_path
from handover_drake.systems.release import RELEASE_EVENTS, ReleasePhase

NAN = math.nan


def events(**times):
    return {name: times.get(name, NAN) for name in RELEASE_EVENTS}


# --- hardware: the release phase by name ---------------------------------------------------


@pytest.mark.parametrize("phase, times, text", [
    (ReleasePhase.APPROACH, {}, "approach (not released yet)"),
    (ReleasePhase.LOAD_TRANSFER, {"joint_grasp": 1.0, "load_transfer": 1.2},
     "load transfer (not released yet)"),
    (ReleasePhase.RETRACT, {"joint_grasp": 1.0, "load_transfer": 1.2, "release": 1.5,
                            "retract": 1.8}, "retract (released after the load transfer)"),
    (ReleasePhase.RELEASED, {"joint_grasp": 1.0, "release": 1.5},
     "released (released without a load transfer)"),
    (ReleasePhase.TIMED_OUT, {"joint_grasp": 1.0, "timeout": 4.0},
     "timed out (not released: kept the object)"),
])
def test_the_release_phase_is_named_with_what_it_did(phase, times, text):
    assert describe_release(phase, events(**times)) == text


def test_a_release_before_the_load_transfer_is_not_after_it():
    # A late transfer after a regrip sets a new load_transfer after the release it follows.
    ev = events(joint_grasp=1.0, release=1.5, load_transfer=1.7)
    assert describe_release(ReleasePhase.RELEASED, ev).endswith(
        "(released without a load transfer)")


# --- sweep: where the episodes ran ---------------------------------------------------------


def sweep_line(capsys, tmp_path, *extra) -> str:
    model = str(default_model_path())
    assert main(["sweep", "--episode", "kinematic", "--model", model, "--out",
                 str(tmp_path), *extra]) == 0
    return capsys.readouterr().out.splitlines()[0]


def test_a_serial_sweep_says_it_ran_in_this_process(capsys, tmp_path):
    line = sweep_line(capsys, tmp_path / "s", "--episodes", "1")
    assert "run now in this process" in line and "serial" not in line


def test_a_parallel_sweep_says_how_many_local_processes(capsys, tmp_path):
    line = sweep_line(capsys, tmp_path / "p", "--episodes", "2", "--jobs", "2")
    assert "run now on 2 local processes" in line


def test_a_dask_sweep_names_the_cluster(capsys, tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        line = sweep_line(capsys, tmp_path / "d", "--episodes", "1", "--dask-scheduler",
                          cluster.scheduler_address)
        assert f"run now on the Dask cluster at {cluster.scheduler_address}" in line


# --- evaluate: every file it wrote ---------------------------------------------------------


def test_evaluate_lists_every_file_it_wrote(capsys, tmp_path, repo_data):
    out = tmp_path / "e"
    assert main(["evaluate", "--data", str(repo_data / "robottasks" / "pouring.npy"),
                 "--format", "robottasks", "--out", str(out)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    m = re.fullmatch(r"wrote (.+)/: (.+)", last)
    assert m and Path(m.group(1)) == out, last
    listed = m.group(2).split(", ")
    on_disk = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert sorted(listed) == on_disk and len(listed) > 1 and "summary.json" in listed


# --- evaluate: demonstrations labelled by their source -------------------------------------


def test_demonstrations_are_labelled_by_their_source(repo_data):
    train, _ = preset_demonstrations("default", seed=0)
    robot = load_demonstrations(repo_data / "robottasks" / "pouring.npy", "robottasks")
    person = load_demonstrations(repo_data / "kth_handover_sample", "kth")
    assert demonstration_label(train[:3]) == "synthetic demonstration"
    assert demonstration_label(robot) == "robot demonstration (kinesthetic)"
    assert demonstration_label(person) == "recorded person"
    assert demonstration_label([train[0], robot[0]]) == "demonstration"


def legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]


def test_evaluate_figures_name_robot_demonstrations_as_such(repo_data):
    from handover_drake.ds import load_model

    robot = load_demonstrations(repo_data / "robottasks" / "pouring.npy", "robottasks")
    summary = experiments.run_evaluation(load_model(default_model_path()), robot[:2],
                                         robot[2:4])
    texts = legend_texts(summary["_figures"]["paths_train"])
    assert "robot demonstration (kinesthetic)" in texts, texts
    assert not any("human" in t for t in texts), texts
    title = summary["_figures"]["paths_train"].axes[0].get_title()
    assert "robot demonstration" in title and "human" not in title


# --- report: a progress bar per section ----------------------------------------------------


def test_the_simulation_section_steps_its_bar_once_per_case(capsys):
    from handover_drake.apps.report import _section_simulation, section_progress

    bar = section_progress("simulation", 2)
    _, summary = _section_simulation(None, 2, [], progress=bar.update)
    bar.close()
    captured = capsys.readouterr()
    assert bar.n == 2 and len(summary["cases"]) == 2
    assert "report: simulation" in captured.err and "2/2" in captured.err
    assert "report:" not in captured.out
    assert np.all([row["success"] for row in summary["cases"].values()])
