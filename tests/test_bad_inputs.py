"""The bad-input catalogue (tests/bad_input_cases.py), one test per case: every input a
user can get wrong gives one clear line on stderr with the stated exit status and no
traceback, leaves no output (and no temporary) behind and never touches an earlier run.

The cases that need it run as real processes: without write permission (as root, with the
capabilities that bypass file permissions dropped), with a file-size limit (what a full
disk does to a write), and interrupted by SIGINT in the middle of their work.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import resource
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bad_input_cases import (
    CASES,
    FILE_SIZE_LIMIT,
    PREVIOUS_RUN,
    catalogue_section,
    catalogue_table,
    make_inputs,
)

from handover_drake.cli import main

REPO = Path(__file__).resolve().parents[1]

#: Linux capabilities that let root ignore file permissions (capability.h).
_CAP_DAC_OVERRIDE, _CAP_DAC_READ_SEARCH = 1, 2
_PR_CAPBSET_DROP = 24


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_inputs")
    make_inputs(d)
    yield d
    (d / "ro").chmod(0o755)  # so that the folder can be cleaned up


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _temporaries(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob(".*")
                  if ".partial-" in p.name or ".tmp." in p.name or ".old-" in p.name)


def _drop_file_permission_override():
    """In the child, before exec: root loses the right to ignore file permissions."""
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (_CAP_DAC_OVERRIDE, _CAP_DAC_READ_SEARCH):
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT, FILE_SIZE_LIMIT))


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_process(argv: list[str], how: str, d: Path, timeout: float = 300.0):
    """Run ``handover-drake argv`` as a real process the way ``how`` says; return
    ``(status, stdout, stderr)``."""
    cmd = [sys.executable, "-m", "handover_drake.cli", *argv]
    preexec = None
    if how == "read-only" and os.geteuid() == 0:
        preexec = _drop_file_permission_override
    elif how == "file-size":
        preexec = _limit_file_size
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=preexec)
    if how.startswith("sigint:"):
        when = how.split(":", 1)[1]
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < timeout:
            if (when.replace(".", "", 1).isdigit() and _cpu_seconds(proc.pid) >= float(when)) or (
                    not when.replace(".", "", 1).isdigit() and any(d.glob(when))):
                proc.send_signal(signal.SIGINT)
                break
            time.sleep(0.01)
        else:
            out, err = proc.communicate(timeout=timeout)
            pytest.fail(f"the command ended before it could be interrupted: {err[-2000:]}")
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


@pytest.mark.parametrize("case", CASES, ids=[c.input for c in CASES])
def test_bad_input(case, inputs, capsys, monkeypatch):
    d = inputs
    before = _snapshot(d / PREVIOUS_RUN)
    argv = shlex.split(case.argv.format(d=d))
    if case.how == "main":
        monkeypatch.setattr("handover_drake.apps.sweep.executors.DASK_CONNECT_TIMEOUT", 1.0)
        try:
            status = main(argv)
        except SystemExit as exc:  # argparse's usage errors
            status = exc.code
        out, err = capsys.readouterr()
    else:
        status, out, err = run_process(argv, case.how, d)
    message = case.message.format(d=d)
    assert "Traceback" not in err, err
    assert status == case.status, (out, err)
    lines = err.strip().splitlines()
    if case.status == 0:
        assert message in out, out
    elif case.status == 130:
        assert lines == [f"handover-drake {argv[0]}: interrupted"], err
    else:
        assert len(lines) == 1, err
        assert lines[0].startswith(f"handover-drake {argv[0]}: error: "), err
        assert message in lines[0], lines[0]
    if case.absent is not None:
        assert not (d / case.absent).exists(), f"{case.absent} was left behind"
    assert _snapshot(d / PREVIOUS_RUN) == before, "the earlier run was changed"
    assert _temporaries(d) == [], "temporary files were left behind"


def test_the_catalogue_page_is_generated_from_the_cases():
    """The docs' bad-input catalogue shows exactly the cases above (regenerate: make docs)."""
    page = REPO / "docs" / "reference" / "bad-inputs.md"
    section = catalogue_section(page.read_text())
    assert section is not None, f"{page} lacks the bad-input table markers"
    assert section == catalogue_table(), f"{page}'s table is stale: run make docs"


def test_cases_are_unique_and_run_every_command():
    names = [c.input for c in CASES]
    assert len(set(names)) == len(names)
    commands = {c.argv.split()[0] for c in CASES}
    assert commands >= {"train", "simulate", "diagram", "evaluate", "validate-mirroring",
                        "sweep", "report"}


def test_a_resumed_sweep_summarises_every_row_of_its_table(inputs, capsys):
    """Asked for fewer episodes than an earlier run wrote, the summary still counts every
    row of episodes.csv beside it (one run's record, not a mix)."""
    out = inputs / "sweep_fewer"
    kin = ["--episode", "kinematic", "--model", str(inputs / "model6.npz")]
    assert main(["sweep", "--episodes", "3", "--out", str(out), *kin]) == 0
    assert main(["sweep", "--episodes", "1", "--out", str(out), *kin]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = (out / "episodes.csv").read_text().strip().splitlines()[1:]
    assert summary["episodes"] == len(rows) == 3
    assert summary["episodes_requested"] == 1 and summary["complete"]
    capsys.readouterr()


def test_a_ctrl_c_landing_as_the_command_is_left_is_an_interruption(monkeypatch, capsys):
    """A SIGINT held back while files were renamed into place is delivered as the command
    returns, past its own handlers (here: as the command's log filter is removed)."""
    import logging

    def interrupted(self, f):
        raise KeyboardInterrupt

    monkeypatch.setattr(logging.Logger, "removeFilter", interrupted)
    try:
        status = main(["simulate", "--duration", "-1"])
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped main (the process would die of SIGINT, status -2)")
    assert status == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "handover-drake simulate: interrupted")


def test_an_interrupted_simulation_keeps_the_earlier_run_whole(inputs):
    """SIGINT once the new log is written: the folder still holds the earlier run, all of
    it, with its own log (not the new one) beside its own summary."""
    d = inputs
    before = _snapshot(d / PREVIOUS_RUN)
    summary = json.loads((d / PREVIOUS_RUN / "summary.json").read_text())
    status, _, err = run_process(
        ["simulate", "--scenario", "moving", "--duration", "0.5", "--no-html",
         "--out", str(d / PREVIOUS_RUN)], f"sigint:.{PREVIOUS_RUN}.partial-*/log.npz", d)
    assert status == 130 and err.strip() == "handover-drake simulate: interrupted", (
        status, err[-3000:])
    assert _snapshot(d / PREVIOUS_RUN) == before
    assert summary["scenario"] == "fixed"
    assert _temporaries(d) == []
