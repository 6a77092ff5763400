"""The `evaluate`, `validate-mirroring` and `report` commands end to end."""

from __future__ import annotations

import json
import re

import pytest

from handover_drake.apps.report import PAPER_TABLE1, build_report
from handover_drake.cli import main


def test_evaluate_table1_writes_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "ev"
    assert main(["evaluate", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["source"].startswith("SYNTHETIC")
    from handover_drake.data.presets import PRESETS

    for name, n in (("train", PRESETS["default"]["n_train"]),
                    ("test", PRESETS["default"]["n_test"])):
        row = s["table1"][name]
        assert row["n_trajectories"] == n
        assert 0 <= row["M1"] < 0.05 and 0 <= row["M3"] <= 1
    assert s["figure5"]["mirroring_on"]["M1"] < s["figure5"]["mirroring_off"]["M1"]
    for f in s["figures"].values():
        assert (out / f).stat().st_size > 5000
    assert "Table 1" in capsys.readouterr().out


def test_validate_mirroring_synthetic_obey_and_violate(tmp_path):
    res = {}
    for mode in ("obey", "violate"):
        out = tmp_path / mode
        assert main(["validate-mirroring", "--synthetic", mode, "--out", str(out)]) == 0
        res[mode] = json.loads((out / "summary.json").read_text())
        assert (out / "admissible_region.png").is_file()
    assert res["obey"]["relative_inside_fraction"] > 0.8
    assert res["violate"]["relative_inside_fraction"] < 0.4


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--data", "somewhere"], "--format"),
        (["evaluate", "--experiment", "moving-target"], "--data"),
        (["evaluate", "--model", "/no/such/model.npz"], "model"),
        (["validate-mirroring", "--data-p", "x"], "--data-pm"),
        (["report", "--model", "/no/such/model.npz"], "not found"),
    ],
)
def test_user_errors_are_one_line(argv, message, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_evaluate_moving_target_on_real_data(tmp_path, repo_data):
    out = tmp_path / "mt"
    assert main(["evaluate", "--experiment", "moving-target", "--data",
                 str(repo_data / "stl_kth_handovers"), "--max-test", "10",
                 "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["methods"]) >= {"stable GMR (EM + SDP gains)", "unconstrained GMR",
                                 "linear DS (V = -xi)"}
    assert s["info"]["n_test"] == 10


def test_report_is_one_self_contained_page(tmp_path, repo_data):
    s = build_report(tmp_path / "r", kth_path=repo_data / "stl_kth_handovers", max_test=10,
                     max_train=150, moving_splits=2, simulation=False,
                     argv=["handover-drake", "report"])
    page = (tmp_path / "r" / "index.html").read_text()
    assert s["sections"]["table1"].startswith("ok")
    assert s["sections"]["mirroring"].startswith("ok")
    assert s["sections"]["moving_target"].startswith("ok")
    assert s["sections"]["simulation"].startswith("skipped")
    assert "Skipped: --no-simulation" in page
    # figures embedded, nothing linked
    assert len(re.findall(r'src="data:image/png;base64,', page)) >= 7
    assert not re.search(r'src="(?!data:)', page)
    # Table 1 shows this run's metrics (and the paper's beside them, labelled)
    measured = s["table1"]["table1"]
    for name in ("train", "test"):
        for m in ("M1", "M2", "M3"):
            assert f"<td>{measured[name][m]:.4f}</td>" in page, (name, m)
            assert measured[name][m] != PAPER_TABLE1[name][m]
        assert 0 < measured[name]["M1"] < 0.05
    assert "paper, test" in page
    assert "handover-drake validate-mirroring --synthetic violate" in page
    assert "dtw-python" in page and "drake" in s["versions"]
    splits = s["moving_target"]["splits"]["splits"]
    assert [sp["seed"] for sp in splits] == [0, 1]
    assert splits[0]["train_pairs"] != splits[1]["train_pairs"]
    assert "Robustness over 2 participant-pair splits" in page
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["html"].endswith(
        "index.html")


def test_report_defaults_to_the_shipped_kth_handovers(repo_data):
    from handover_drake.apps.report import find_kth_data

    assert find_kth_data() == repo_data / "stl_kth_handovers"
    assert len(list((find_kth_data() / "learning_data").glob("*.csv.gz"))) == 888


def test_report_says_why_the_real_data_section_is_skipped(tmp_path):
    s = build_report(tmp_path / "r", kth_path=tmp_path / "missing", simulation=False)
    assert "does not exist" in s["sections"]["moving_target"]
    assert "does not exist" in (tmp_path / "r" / "index.html").read_text()


@pytest.mark.slow
def test_report_with_the_simulated_cases_and_diagram(tmp_path):
    s = build_report(tmp_path / "r", kth_path=tmp_path / "missing", simulation=True,
                     max_simulation_cases=2)
    assert s["sections"]["simulation"].startswith("ok"), s["sections"]["simulation"]
    cases = s["simulation"]["cases"]
    from handover_drake.scenario import preset_names

    assert list(cases) == list(preset_names())[:2] == ["fixed", "heavy_cylinder"]
    page = (tmp_path / "r" / "index.html").read_text()
    for name, row in cases.items():  # both hand over (the plant's state says so) ...
        assert row["success"] is True, (name, row)
        assert 1.0 < row["release [s]"] < row["simulated [s]"]
        assert f"<td>{row['release [s]']:.4f}</td>" in page  # ... and the page shows it
    assert s["simulation"]["n_success"] == 2
    assert "<svg" in page and "Diagram SVG skipped" not in page  # make install has Graphviz
    assert "paths, hand speeds and wrist loads side by side" in page


def _write_csv_set(folder, trajectories, rate=60.0):
    import numpy as np

    folder.mkdir()
    for k, tr in enumerate(trajectories):
        n = len(tr.p)
        t = np.arange(n) / rate
        target = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (n, 1))
        rows = np.column_stack([t, tr.p, tr.Q, target])
        header = "t,x,y,z,qw,qx,qy,qz,target_x,target_y,target_z,target_qw,target_qx," \
                 "target_qy,target_qz"
        np.savetxt(folder / f"rep_{k}.csv", rows, delimiter=",", header=header, comments="")


def test_validate_mirroring_reads_recorded_repetitions(tmp_path):
    from handover_drake.evaluation.mirroring import synthetic_mirroring_demonstrations

    A, B = synthetic_mirroring_demonstrations(6, obey=False, seed=2)
    _write_csv_set(tmp_path / "P", A)
    _write_csv_set(tmp_path / "Pm", B)
    out = tmp_path / "o"
    assert main(["validate-mirroring", "--data-p", str(tmp_path / "P"), "--data-pm",
                 str(tmp_path / "Pm"), "--format", "csv", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["n_within_pairs"] == 15 and s["n_mirrored_pairs"] == 36
    assert s["relative_inside_fraction"] < 0.5
