"""What `simulate` says happened: an expected outcome is not a failure, a failure names its
reason, and the Meshcat server is mentioned only when a replay is recorded."""

from __future__ import annotations

import json
import subprocess
import sys

from handover_drake.cli import EXIT_NOT_AS_EXPECTED, main
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.simulate import describe_run


def test_a_receiver_that_never_pulls_is_kept_as_expected(tmp_path, capsys):
    out = tmp_path / "u"
    assert main(["simulate", "--scenario", "unreliable_receiver", "--no-html", "--no-plots",
                 "--out", str(out)]) == 0
    std = capsys.readouterr()
    first = std.out.splitlines()[0]
    assert first.startswith("unreliable_receiver: AS EXPECTED: kept the object, as expected")
    assert "FAILED" not in std.out and std.err == ""
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"] == {"status": "expected", "expected": "kept",
                            "reason": "kept the object, as expected (the receiver never pulled)"}
    # ...and it is what the plant shows: the giver holds the object, nothing fell.
    assert s["outcome"]["object_in_giver_grip"] and not s["outcome"]["released"]
    assert not s["outcome"]["dropped"] and not s["success"]


def test_a_failed_run_names_its_reason_exits_3_and_no_server_is_announced(tmp_path, capsys):
    out = tmp_path / "short"
    assert main(["simulate", "--scenario", "fixed", "--duration", "0.3", "--no-html",
                 "--no-plots", "--out", str(out)]) == EXIT_NOT_AS_EXPECTED == 3
    std = capsys.readouterr()
    s = json.loads((out / "summary.json").read_text())
    gap = s["outcome"]["min_hand_distance_m"]
    assert gap > 0.1 and s["events"]["joint_grasp"] is None
    reason = f"no joint grasp: the hands came no closer than {gap:.3f} m"
    assert s["verdict"]["status"] == "failed" and s["verdict"]["reason"].startswith(reason)
    assert std.out.startswith(f"fixed: FAILED: {reason}")
    assert "Meshcat" not in std.out + std.err
    # events that did not happen read "never", not "None s"
    assert "joint grasp never, load zero crossing never, release never, retreat never" \
        in std.out and "None" not in std.out


def test_the_console_shows_every_warning_of_the_summary(tmp_path, capsys):
    out = tmp_path / "short"
    main(["simulate", "--scenario", "fixed", "--duration", "0.3", "--no-html", "--no-plots",
          "--out", str(out)])
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    summary["outcome"]["warnings"] = ["giver arm near a singularity", "receiver arm at a limit"]
    summary["approach"]["outside_domain"] = 1.0
    lines = describe_run(load_scenario("fixed"), summary)
    assert "  warning: giver arm near a singularity" in lines
    assert "  warning: receiver arm at a limit" in lines
    assert any(line.startswith("  warning: 100 % of a hand's approach lay outside")
               for line in lines)


def test_the_replay_server_is_said_as_what_it_is(tmp_path):
    """A real process (Drake's log lines go to the process's stderr, not to pytest's)."""
    out = tmp_path / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "handover_drake.cli", "simulate", "--scenario", "fixed",
         "--duration", "0.2", "--no-plots", "--out", str(out)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 3, proc.stderr  # 0.2 s is too short to hand over
    assert proc.stdout.splitlines()[0] == (
        "recording the replay through a local Meshcat server (it stops when the command "
        "ends; replay.html plays without it)")
    assert proc.stderr == ""
    assert "listening" not in proc.stdout and "http://" not in proc.stdout
    assert (out / "replay.html").stat().st_size > 100_000


def test_each_training_run_keeps_its_own_summary(tmp_path, capsys):
    """Two models trained into one folder: each summary sits beside its model, under its
    name, and neither overwrites the other."""
    import numpy as np

    from handover_drake.data.preprocessing import training_pairs
    from handover_drake.data.synthetic import synthetic_handovers

    X, Y = training_pairs(synthetic_handovers(4, seed=0))
    np.savez(tmp_path / "pairs.npz", X=X, Y=Y)
    for name, k in (("a", "1"), ("b", "2")):
        assert main(["train", "--data", str(tmp_path / "pairs.npz"), "--components", k,
                     "--out", str(tmp_path / f"{name}.npz")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "a.json", "a.npz", "b.json", "b.npz", "pairs.npz"]
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    assert (a["n_components"], a["model"]) == (1, str(tmp_path / "a.npz"))
    assert (b["n_components"], b["model"]) == (2, str(tmp_path / "b.npz"))
    capsys.readouterr()
