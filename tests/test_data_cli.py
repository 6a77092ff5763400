"""`handover-drake train` on demonstration files: real training, and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from handover_drake.data import load_demonstrations, synthetic_handovers
from handover_drake.data.loaders import write_csv
from handover_drake.ds import load_model


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "handover_drake.cli", *args],
                          capture_output=True, text=True, timeout=300)


def test_train_from_plain_csv_demonstrations(tmp_path):
    demos = synthetic_handovers(8, seed=4)
    folder = tmp_path / "csv"
    for k, d in enumerate(demos):
        write_csv(d, folder / f"demo_{k:02d}.csv")
    back = load_demonstrations(folder, "csv")
    np.testing.assert_allclose(back[3].Q, demos[3].Q, atol=1e-9)
    out = tmp_path / "model" / "model.npz"
    res = run_cli("train", "--data", str(folder), "--format", "csv", "--out", str(out),
                  "--half-space", "--components", "2")
    assert res.returncode == 0, res.stderr
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["data_info"]["n_demos"] == 8 and summary["data_info"]["dim"] == 6
    assert summary["stability_margin"] < 0 and summary["test_rmse"] > 0
    assert load_model(out).dim == 6


@pytest.mark.parametrize(
    "damage, expected",
    [
        ("nan", "giver_RHand_pose_saved.csv: sample 40: position is NaN"),
        ("text", "giver_RHand_pose_saved.csv: line 3, column 'x': 'n/a' is not a number"),
        ("missing", "no handover recordings found"),
    ],
)
def test_bad_file_gives_one_line_error_and_nonzero_exit(tmp_path, repo_data, plain_copy, damage,
                                                        expected):
    src = repo_data / "kth_handover_sample" / "sample_2023"
    folder = tmp_path / "handover_1"
    folder.mkdir()
    if damage != "missing":
        for name in ("giver_RHand_pose_saved.csv.gz", "taker_RHand_pose_saved.csv.gz"):
            plain_copy(src / name, folder)
        giver = folder / "giver_RHand_pose_saved.csv"
        lines = giver.read_text().splitlines()
        if damage == "nan":
            lines[41] = "nan,nan,nan,nan,nan,nan,nan"
        else:
            lines[2] = "n/a," + lines[2].split(",", 1)[1]
        giver.write_text("\n".join(lines) + "\n")
    res = run_cli("train", "--data", str(folder), "--format", "kth",
                  "--out", str(tmp_path / "m.npz"))
    assert res.returncode == 1
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert expected in res.stderr
    assert not (tmp_path / "m.npz").exists()
