"""The bad-input catalogue: every bad input a user can give the CLI gives one clear line on
stderr, exit status 1, no traceback, and leaves no half-written output."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from handover_drake.cli import main


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Good and bad inputs, written once."""
    from handover_drake.data.preprocessing import training_pairs
    from handover_drake.data.synthetic import synthetic_handovers
    from handover_drake.ds import fit_stable_ds

    d = tmp_path_factory.mktemp("bad_inputs")
    X, Y = training_pairs(synthetic_handovers(6, seed=0))
    np.savez(d / "good.npz", X=X, Y=Y)
    fit_stable_ds(X, Y, n_components=2, seed=0).save(d / "model6.npz")
    fit_stable_ds(X[:, :2], Y[:, :2], n_components=2, seed=0).save(d / "model2.npz")
    (d / "empty.npz").write_bytes(b"")
    raw = (d / "good.npz").read_bytes()
    (d / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    raw = (d / "model6.npz").read_bytes()
    (d / "truncated_model.npz").write_bytes(raw[: len(raw) // 2])
    (d / "text.npz").write_text("hello, world\n")
    Xn = X.copy()
    Xn[3, 2] = np.nan
    np.savez(d / "nan.npz", X=Xn, Y=Y)
    Xi = X.copy()
    Xi[5, 0] = np.inf
    np.savez(d / "inf.npz", X=Xi, Y=Y)
    np.savez(d / "few.npz", X=X[:5], Y=Y[:5])
    np.savez(d / "shapes.npz", X=X, Y=Y[:, :3])
    np.savez(d / "no_keys.npz", A=X)
    t = np.linspace(0.0, 1.0, 50)
    rows = ["t,x,y,z,qw,qx,qy,qz"] + [f"{ti},{-0.5 + 0.5 * ti},0.1,0.0,2.0,0,0,0" for ti in t]
    (d / "non_unit.csv").write_text("\n".join(rows) + "\n")
    (d / "wrong_type.yaml").write_text("duration: fast\n")
    (d / "unknown_key.yaml").write_text("durration: 3.0\n")
    (d / "negative_duration.yaml").write_text("duration: -1.0\n")
    (d / "empty.yaml").write_text("")
    (d / "unknown_object.yaml").write_text("object: anvil_50kg\n")
    (d / "joint_limit.yaml").write_text("giver: {q0_deg: [0, 150, 0, 0, 0, 0, 0]}\n")
    (d / "negative_mass.yaml").write_text("object_mass: -0.3\n")
    (d / "out_of_reach.yaml").write_text(
        "target_case: fixed\nreceiver: {behaviour: fixed_site}\n"
        "exchange_site: {xyz: [0.7, 0.0, 2.5], rpy_deg: [90, 0, 90]}\n")
    (d / "a_file").write_text("x")
    return d


# (id, argv with {d} for the folder, expected part of the message, output that must not exist)
CASES = [
    ("train: missing data file", "train --data {d}/missing.npz --out {d}/o.npz",
     "training data file {d}/missing.npz not found", "o.npz"),
    ("train: empty data file", "train --data {d}/empty.npz --out {d}/o.npz",
     "empty.npz is not a readable .npz file", "o.npz"),
    ("train: truncated data file", "train --data {d}/truncated.npz --out {d}/o.npz",
     "truncated.npz is not a readable .npz file", "o.npz"),
    ("train: wrong-format data file", "train --data {d}/text.npz --out {d}/o.npz",
     "text.npz is not a readable .npz file", "o.npz"),
    ("train: npz without X and Y", "train --data {d}/no_keys.npz --out {d}/o.npz",
     "must hold arrays 'X'", "o.npz"),
    ("train: NaN in the data", "train --data {d}/nan.npz --out {d}/o.npz",
     "contains NaN or inf at sample 3, column 2", "o.npz"),
    ("train: inf in the data", "train --data {d}/inf.npz --out {d}/o.npz",
     "contains NaN or inf at sample 5, column 0", "o.npz"),
    ("train: too few samples for K", "train --data {d}/few.npz --out {d}/o.npz --components 4",
     "5 samples are too few for 4 Gaussian components", "o.npz"),
    ("train: X and Y of different widths", "train --data {d}/shapes.npz --out {d}/o.npz",
     "must both have shape (N, d)", "o.npz"),
    ("train: non-unit quaternions",
     "train --data {d}/non_unit.csv --format csv --out {d}/o.npz",
     "quaternion is not unit length", "o.npz"),
    ("train: K not a number", "train --data {d}/good.npz --out {d}/o.npz --components many",
     "--components must be an integer or 'auto'", "o.npz"),
    ("train: output is a folder", "train --data {d}/good.npz --out {d} --components 2",
     "is a folder; give a file name", None),
    ("simulate: missing model file",
     "simulate --model {d}/missing.npz --out {d}/s --no-html --no-plots",
     "model file {d}/missing.npz not found", "s"),
    ("simulate: empty model file",
     "simulate --model {d}/empty.npz --out {d}/s --no-html --no-plots",
     "empty.npz is corrupt or truncated", "s"),
    ("simulate: truncated model file",
     "simulate --model {d}/truncated_model.npz --out {d}/s --no-html --no-plots",
     "truncated_model.npz is corrupt or truncated", "s"),
    ("simulate: wrong-format model file",
     "simulate --model {d}/text.npz --out {d}/s --no-html --no-plots",
     "text.npz is corrupt or truncated", "s"),
    ("simulate: training data given as a model",
     "simulate --model {d}/good.npz --out {d}/s --no-html --no-plots",
     "is not a handover_drake model", "s"),
    ("simulate: model of the wrong dimension",
     "simulate --model {d}/model2.npz --out {d}/s --no-html --no-plots",
     "PoseDS needs a 6-D (pose) or 3-D (position) model; got dimension 2", "s"),
    ("evaluate: model of the wrong dimension", "evaluate --model {d}/model2.npz --out {d}/e",
     "got dimension 2", "e"),
    ("simulate: unknown scenario name", "simulate --scenario nosuch --out {d}/s",
     "no scenario preset named 'nosuch'", "s"),
    ("simulate: YAML field of the wrong type",
     "simulate --scenario {d}/wrong_type.yaml --out {d}/s",
     "could not convert string to float: 'fast'", "s"),
    ("simulate: unknown YAML key", "simulate --scenario {d}/unknown_key.yaml --out {d}/s",
     "The fields ['durration'] were unknown to the schema", "s"),
    ("simulate: empty scenario file", "simulate --scenario {d}/empty.yaml --out {d}/s",
     "empty.yaml is empty", "s"),
    ("simulate: negative duration",
     "simulate --scenario {d}/negative_duration.yaml --out {d}/s",
     "duration must be a positive number; got -1.0", "s"),
    ("simulate: unknown object", "simulate --scenario {d}/unknown_object.yaml --out {d}/s",
     "object 'anvil_50kg' unknown", "s"),
    ("simulate: initial configuration outside the joint limits",
     "simulate --scenario {d}/joint_limit.yaml --out {d}/s",
     "giver.q0_deg[1] = 150.0 is outside the LWR4+ joint limit ±120°", "s"),
    ("simulate: negative object mass",
     "simulate --scenario {d}/negative_mass.yaml --out {d}/s",
     "object_mass must be a mass in kg, 0 < m <= 7.0 (the LWR4+ payload), or 0 for the "
     "object model's own; got -0.3", "s"),
    ("simulate: exchange site out of the arms' reach",
     "simulate --scenario {d}/out_of_reach.yaml --out {d}/s",
     "exchange_site.xyz [0.7, 0.0, 2.5] is 1.74 m from the giver's shoulder, beyond the LWR4+ "
     "reach of 1.03 m; move the site or giver.base_xyz closer", "s"),
    ("diagram: output not an SVG", "diagram --out {d}/d.png", "--out must name an .svg file",
     "d.png"),
    ("sweep: zero episodes", "sweep --episodes 0 --out {d}/w --episode kinematic "
     "--model {d}/model6.npz", "episodes must be a positive integer; got 0", "w"),
    ("sweep: zero jobs", "sweep --episodes 1 --jobs 0 --out {d}/w --episode kinematic "
     "--model {d}/model6.npz", "jobs must be a positive integer; got 0", "w"),
    ("sweep: output is a file", "sweep --episodes 1 --out {d}/a_file --episode kinematic "
     "--model {d}/model6.npz", "is a file; give a folder", None),
    ("sweep: model of the wrong dimension", "sweep --episodes 1 --out {d}/w "
     "--episode kinematic --model {d}/model2.npz", None, "w"),
    ("sweep: missing model file", "sweep --episodes 1 --out {d}/w --model {d}/missing.npz",
     "model file {d}/missing.npz not found", "w"),
    ("sweep: unreachable Dask scheduler", "sweep --episodes 1 --out {d}/w --episode kinematic "
     "--model {d}/model6.npz --dask-scheduler tcp://127.0.0.1:9",
     "cannot connect to the Dask scheduler at 'tcp://127.0.0.1:9'", "w"),
]


@pytest.mark.parametrize("argv, message, artefact", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input_gives_one_clean_line(files, capsys, monkeypatch, argv, message, artefact):
    monkeypatch.setattr("handover_drake.scenario.sweep.DASK_CONNECT_TIMEOUT", 1.0)
    args = argv.format(d=files).split()
    rc = main(args)
    err = capsys.readouterr().err.strip()
    assert rc == 1
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"handover-drake {args[0]}: error: "), err
    if message is not None:
        assert message.format(d=files) in lines[0]
    assert "Traceback" not in err
    if artefact is not None:
        assert not (files / artefact).exists(), f"{artefact} was written"


def test_sweep_with_a_model_of_the_wrong_dimension_names_the_dimension(files, capsys):
    rc = main(f"sweep --episodes 1 --out {files}/w2 --episode kinematic "
              f"--model {files}/model2.npz".split())
    assert rc == 1 and "got dimension 2" in capsys.readouterr().err


def test_sign_flipped_quaternions_are_accepted(files, tmp_path):
    """q and -q are the same rotation: a recording that flips sign trains normally."""
    t = np.linspace(0.0, 1.0, 60)
    rows = ["t,x,y,z,qw,qx,qy,qz"]
    for i, ti in enumerate(t):
        s = -1.0 if i % 2 else 1.0
        angle = 0.5 * (1.0 - ti)
        rows.append(f"{ti},{-0.5 + 0.5 * ti},0.1,{0.05 * ti},{s * np.cos(angle / 2)},0,0,"
                    f"{s * np.sin(angle / 2)}")
    (tmp_path / "flip.csv").write_text("\n".join(rows) + "\n")
    rc = main(f"train --data {tmp_path}/flip.csv --format csv --out {tmp_path}/m.npz "
              "--components 1".split())
    assert rc == 0 and (tmp_path / "m.npz").exists()


def test_a_real_process_prints_no_traceback(files):
    """The same through a separate interpreter: stderr is the one error line."""
    proc = subprocess.run(
        [sys.executable, "-m", "handover_drake.cli", "simulate", "--scenario",
         str(files / "unknown_key.yaml"), "--out", str(files / "p")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "handover-drake simulate: error: scenario "
        f"{files / 'unknown_key.yaml'} is malformed: The fields ['durration'] were unknown "
        "to the schema. Check key names and value types against "
        "handover_drake.scenario.config.Scenario"
    ]
    assert not (files / "p").exists()


def test_resuming_a_sweep_with_other_settings_is_refused(files, capsys):
    out = files / "resume"
    base = f"sweep --episodes 1 --out {out} --episode kinematic --model {files}/model6.npz"
    assert main(base.split()) == 0
    before = (out / "episodes.csv").read_text()
    capsys.readouterr()
    assert main((base + " --seed 5").split()) == 1
    err = capsys.readouterr().err.strip()
    assert err == (f"handover-drake sweep: error: {out} holds a sweep with other settings "
                   "(seed); resume it with the same settings or use a new --out folder")
    assert (out / "episodes.csv").read_text() == before
