"""The bad-input catalogue: one list of cases that the tests run and the docs show.

Each :class:`Case` is a command line a user can type (``{d}`` is the folder the inputs of
:func:`make_inputs` are in), the exit status, a fragment of the one line it must print on
stderr (or stdout, for inputs that are accepted), and the state its output must be left in.
``tests/test_bad_inputs.py`` runs every case (``how`` says whether in this process through
``main()`` or as a real subprocess, with or without write permission, a file-size limit or
a SIGINT); ``tools/render_docs.py`` writes the docs' catalogue page
(``docs/reference/bad-inputs.md``) from the same list and
``test_the_catalogue_page_is_generated_from_the_cases`` checks the page holds exactly it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Case:
    #: What the user gave (the catalogue's first column); unique.
    input: str
    #: The command after ``handover-drake``; ``{d}`` is the folder of the inputs.
    argv: str
    #: A fragment of the single line printed on stderr (status != 0) or stdout (status 0).
    message: str
    status: int = 1
    #: A path under ``{d}`` that must not exist afterwards (no output, no half of one).
    absent: str | None = None
    #: ``"main"``: ``main(argv)`` in this process; ``"subprocess"``: a real process;
    #: ``"read-only"``: a process that may not write into ``{d}/ro``; ``"file-size"``: a
    #: process whose files may not grow past FILE_SIZE_LIMIT bytes (a full disk);
    #: ``"sigint:GLOB"``: a process sent SIGINT once a file matching ``{d}/GLOB`` exists
    #: (``"sigint:"`` + a number: after that many seconds of CPU time).
    how: str = "main"

    @property
    def command(self) -> str:
        return "handover-drake " + self.argv.replace("{d}/", "")

    @property
    def shown(self) -> str:
        return self.message.replace("{d}/", "")


#: The earlier run every case may touch: it must stay exactly as it was.
PREVIOUS_RUN = "prev"
#: Bytes a file may grow to under ``how="file-size"``.
FILE_SIZE_LIMIT = 20_000

_SIM = "--no-html --no-plots"
_KIN = "--episode kinematic --model {d}/model6.npz"

CASES: list[Case] = [
    # --- training data ---------------------------------------------------------------------
    Case("missing data file", "train --data {d}/missing.npz --out {d}/o.npz",
         "training data file {d}/missing.npz not found", absent="o.npz"),
    Case("empty data file", "train --data {d}/empty.npz --out {d}/o.npz",
         "empty.npz is not a readable .npz file", absent="o.npz"),
    Case("truncated data file", "train --data {d}/truncated.npz --out {d}/o.npz",
         "truncated.npz is not a readable .npz file", absent="o.npz"),
    Case("a text file named .npz as data", "train --data {d}/text.npz --out {d}/o.npz",
         "text.npz is not a readable .npz file", absent="o.npz"),
    Case("npz without the arrays X and Y", "train --data {d}/no_keys.npz --out {d}/o.npz",
         "must hold arrays 'X' (states ξ, N×d) and 'Y' (velocities V, N×d)", absent="o.npz"),
    Case("a model given as training data", "train --data {d}/model6.npz --out {d}/o.npz",
         "model6.npz is a handover_drake model, not training data", absent="o.npz"),
    Case("NaN in ξ/V", "train --data {d}/nan.npz --out {d}/o.npz",
         "contains NaN or inf at sample 3, column 2", absent="o.npz"),
    Case("inf in ξ/V", "train --data {d}/inf.npz --out {d}/o.npz",
         "contains NaN or inf at sample 5, column 0", absent="o.npz"),
    Case("too few samples for K", "train --data {d}/few.npz --out {d}/o.npz --components 4",
         "5 samples are too few for 4 Gaussian components", absent="o.npz"),
    Case("X and Y of different widths", "train --data {d}/shapes.npz --out {d}/o.npz",
         "must both have shape (N, d)", absent="o.npz"),
    Case("`--components many`", "train --data {d}/good.npz --out {d}/o.npz --components many",
         "--components must be an integer or 'auto'; got 'many'", absent="o.npz"),
    Case("`--data \"\"` (would read the current folder)", "train --data= --out {d}/o.npz",
         "--data is empty; give a file or folder path", absent="o.npz"),
    Case("`--epsilon` beyond the data's speed scale",
         "train --data {d}/good.npz --out {d}/o.npz --epsilon 100",
         "--epsilon 100 forces convergence at 100/s or faster, but the data's rate scale",
         absent="o.npz"),
    Case("`--epsilon -1`", "train --data {d}/good.npz --out {d}/o.npz --epsilon -1",
         "--epsilon must be a number > 0; got -1", absent="o.npz"),
    Case("`--preset` with `--data`", "train --preset default --data {d}/good.npz "
         "--out {d}/o.npz", "--preset cannot be combined with --data: a preset fixes its data",
         absent="o.npz"),
    Case("model output that is a folder", "train --data {d}/good.npz --out {d}/folder.npz",
         "{d}/folder.npz is a folder; give a file name to write to"),
    Case("model output not .npz or .mat", "train --data {d}/good.npz --out {d}/model.txt",
         "--out must name a model file (.npz, or .mat for the SEDS toolbox layout)",
         absent="model.txt"),
    Case("model output in a folder without write permission",
         "train --data {d}/good.npz --out {d}/ro/o.npz",
         "cannot write {d}/ro/o.npz: Permission denied; choose a folder you can write to",
         absent="ro/o.npz", how="read-only"),
    Case("Ctrl-C during `train --method seds`",
         "train --data {d}/big.npz --method seds --components 6 --out {d}/seds.npz",
         "interrupted", status=130, absent="seds.npz", how="sigint:5"),
    # --- demonstrations --------------------------------------------------------------------
    Case("recording: empty CSV", "train --data {d}/rec_empty.csv --format csv --out {d}/o.npz",
         "rec_empty.csv: the file is empty", absent="o.npz"),
    Case("recording: wrong columns",
         "train --data {d}/rec_columns.csv --format csv --out {d}/o.npz",
         "wrong columns: missing z", absent="o.npz"),
    Case("recording: text in a number column",
         "train --data {d}/rec_text.csv --format csv --out {d}/o.npz",
         "line 4, column 'y': 'abc' is not a number", absent="o.npz"),
    Case("recording: NaN row", "train --data {d}/rec_nan.csv --format csv --out {d}/o.npz",
         "sample 5: position is NaN", absent="o.npz"),
    Case("recording: non-unit quaternion",
         "train --data {d}/non_unit.csv --format csv --out {d}/o.npz",
         "quaternion is not unit length", absent="o.npz"),
    Case("recording: duplicated time stamp",
         "train --data {d}/rec_dup_t.csv --format csv --out {d}/o.npz",
         "sample 8: duplicated time stamp", absent="o.npz"),
    Case("folder without recordings", "train --data {d}/empty_dir --format kth --out {d}/o.npz",
         "empty_dir: no handover recordings found", absent="o.npz"),
    Case("sign-flipped quaternions (q and −q)",
         "train --data {d}/flip.csv --format csv --out {d}/flip.npz --components 1",
         "trained 6-D model, K = 1", status=0),
    Case("one-sided data set with `train --half-space` (the KTH sample)",
         "train --data {d}/kth --format kth --half-space --components 2 --out {d}/kth.npz",
         "note: the only demonstration does not start in the half-space x̂ < 0: mirrored "
         "into it (eq. 12-16) to train there", status=0),
    # --- models ----------------------------------------------------------------------------
    Case("missing model file", f"simulate --model {{d}}/missing.npz --out {{d}}/s {_SIM}",
         "model file {d}/missing.npz not found", absent="s"),
    Case("a folder as the model", f"simulate --model {{d}}/empty_dir --out {{d}}/s {_SIM}",
         "{d}/empty_dir is a folder; give a model file", absent="s"),
    Case("empty model file", f"simulate --model {{d}}/empty.npz --out {{d}}/s {_SIM}",
         "empty.npz is not a handover_drake model: a model is an .npz archive (a zip file) "
         "written by `handover-drake train` or model.save(), and this file is empty",
         absent="s"),
    Case("truncated model file",
         f"simulate --model {{d}}/truncated_model.npz --out {{d}}/s {_SIM}",
         "truncated_model.npz is corrupt or truncated", absent="s"),
    Case("a text file as the model", f"simulate --model {{d}}/text.npz --out {{d}}/s {_SIM}",
         "text.npz is not a handover_drake model: a model is an .npz archive (a zip file) "
         "written by `handover-drake train` or model.save(), and this file is text",
         absent="s"),
    Case("training data as the model", f"simulate --model {{d}}/good.npz --out {{d}}/s {_SIM}",
         "good.npz is not a handover_drake model (no header)", absent="s"),
    Case("a data set (.npy) as the model", "evaluate --model {d}/demos.npy --out {d}/e",
         "demos.npy is a NumPy .npy array (a data set?), not a model", absent="e"),
    Case("a data set (.npy) as the model of a simulation",
         f"simulate --model {{d}}/demos.npy --out {{d}}/s {_SIM}",
         "demos.npy is a NumPy .npy array (a data set?), not a model", absent="s"),
    Case("a 2-D model in the simulation",
         f"simulate --model {{d}}/model2.npz --out {{d}}/s {_SIM}",
         "needs a 6-D pose model (ξ = [p̂; e_o]); {d}/model2.npz is 2-D", absent="s"),
    Case("a 3-D (position) model in the simulation",
         f"simulate --model {{d}}/model3.npz --out {{d}}/s {_SIM}",
         "{d}/model3.npz is 3-D (positions only)", absent="s"),
    Case("a model of the wrong dimension for the data",
         "evaluate --model {d}/model2.npz --out {d}/e",
         "the model {d}/model2.npz is 2-D but the demonstrations are 6-D", absent="e"),
    # --- scenarios -------------------------------------------------------------------------
    Case("unknown scenario name", "simulate --scenario nosuch --out {d}/s",
         "no scenario preset named 'nosuch'", absent="s"),
    Case("YAML indented with a tab", "simulate --scenario {d}/tab.yaml --out {d}/s",
         "scenario {d}/tab.yaml, line 2, column 1: found a tab that cannot start any token "
         "(YAML indents with spaces, never tabs)", absent="s"),
    Case("YAML syntax error", "sweep --scenario {d}/syntax.yaml --episodes 1 --out {d}/w",
         "scenario {d}/syntax.yaml, line 2, column 14: mapping values are not allowed here",
         absent="w"),
    Case("UTF-16 YAML", "simulate --scenario {d}/utf16.yaml --out {d}/s",
         "scenario {d}/utf16.yaml is not UTF-8 text (byte 0xff at offset 0; it looks like "
         "UTF-16); save it as UTF-8", absent="s"),
    Case("Latin-1 YAML", "simulate --scenario {d}/latin1.yaml --out {d}/s",
         "latin1.yaml is not UTF-8 text (byte 0xe9 at offset", absent="s"),
    Case("duplicate YAML key", "simulate --scenario {d}/duplicate.yaml --out {d}/s",
         "scenario {d}/duplicate.yaml, line 3, column 1: the key 'duration' is given twice "
         "(first on line 1); keep one", absent="s"),
    Case("YAML field of the wrong type", "simulate --scenario {d}/wrong_type.yaml --out {d}/s",
         "wrong_type.yaml, line 1: duration must be a number; got 'fast'", absent="s"),
    Case("unknown YAML key", "simulate --scenario {d}/unknown_key.yaml --out {d}/s",
         "unknown_key.yaml, line 1: unknown key 'durration'; did you mean 'duration'?",
         absent="s"),
    Case("unknown nested YAML key", "simulate --scenario {d}/unknown_nested_key.yaml --out {d}/s",
         "unknown_nested_key.yaml, line 2: unknown key 'receiver.speed_scal'; did you mean "
         "'speed_scale'?", absent="s"),
    Case("nested YAML value of the wrong type",
         "simulate --scenario {d}/wrong_nested_type.yaml --out {d}/s",
         "wrong_nested_type.yaml, line 1: receiver.speed_scale must be a number; got 'fast'",
         absent="s"),
    Case("empty scenario file", "simulate --scenario {d}/empty.yaml --out {d}/s",
         "empty.yaml is empty", absent="s"),
    Case("negative duration in YAML",
         "simulate --scenario {d}/negative_duration.yaml --out {d}/s",
         "duration must be a positive number; got -1.0", absent="s"),
    Case("`--duration -1`", f"simulate --duration -1 --out {{d}}/{PREVIOUS_RUN} {_SIM}",
         "--duration must be a number of seconds > 0; got -1"),
    Case("`--duration 0`", f"simulate --duration 0 --out {{d}}/s {_SIM}",
         "--duration must be a number of seconds > 0; got 0", absent="s"),
    Case("`--duration nan`", f"simulate --duration nan --out {{d}}/s {_SIM}",
         "--duration must be a number of seconds > 0; got nan", absent="s"),
    Case("unknown object", "simulate --scenario {d}/unknown_object.yaml --out {d}/s",
         "object 'anvil_50kg' unknown", absent="s"),
    Case("unknown giver policy", "simulate --scenario {d}/unknown_policy.yaml --out {d}/s",
         "giver.policy 'spline' unknown; use one of ('pose_ds', 'dmp', "
         "'min_jerk_predicted', 'linear_ds')", absent="s"),
    Case("negative (or > 7 kg) object mass",
         "simulate --scenario {d}/negative_mass.yaml --out {d}/s",
         "object_mass must be a mass in kg, 0 < m <= 7.0 (the LWR4+ payload), or 0 for the "
         "object model's own; got -0.3", absent="s"),
    Case("exchange site out of the arms' reach",
         "simulate --scenario {d}/out_of_reach.yaml --out {d}/s",
         "exchange_site.xyz [0.7, 0.0, 2.5] is 1.74 m from the giver's shoulder, beyond the "
         "LWR4+ reach of 1.03 m; move the site or giver.base_xyz closer", absent="s"),
    Case("exchange site below the floor", "simulate --scenario {d}/below_floor.yaml --out {d}/s",
         "exchange_site.xyz [0.7, 0.0, -0.1] is -0.10 m above the floor (z = 0); the object "
         "must clear it: put the site at z >= 0.2 m", absent="s"),
    Case("two arm bases on top of each other",
         "simulate --scenario {d}/same_base.yaml --out {d}/s",
         "are 0.00 m apart; the arms would stand in each other: place them at least 0.4 m "
         "apart", absent="s"),
    Case("initial joints outside the limits", "simulate --scenario {d}/joint_limit.yaml "
         "--out {d}/s", "giver.q0_deg[1] = 150.0 is outside the LWR4+ joint limit ±120°",
         absent="s"),
    Case("a model as the recorded receiver (`replay_file`)",
         "simulate --scenario {d}/replay_model.yaml --out {d}/s",
         "is a handover_drake model, not a recorded receiver; give an npz with arrays "
         "['t', 'taker_p', 'taker_Q', 'giver_p']", absent="s"),
    # --- outputs ---------------------------------------------------------------------------
    Case("`simulate --out` an existing file", f"simulate --out {{d}}/a_file {_SIM}",
         "--out {d}/a_file is a file; give a folder for the outputs"),
    Case("`simulate --out` below a file", f"simulate --out {{d}}/a_file/s {_SIM}",
         "cannot write into {d}/a_file: it is a file, not a folder"),
    Case("`--out` a folder of other files", f"simulate --out {{d}}/foreign {_SIM}",
         "--out {d}/foreign holds files that are not a handover-drake run (notes.txt); the "
         "run would replace the folder as a whole: give a new or empty folder"),
    Case("`simulate --out` without write permission", f"simulate --out {{d}}/ro/s {_SIM}",
         "cannot create folder {d}/ro/s: Permission denied; choose a folder you can write to",
         absent="ro/s", how="read-only"),
    Case("`report --out` without write permission", "report --out {d}/ro/r --no-simulation",
         "cannot create folder {d}/ro/r: Permission denied", absent="ro/r", how="read-only"),
    Case("`evaluate --out` without write permission", "evaluate --out {d}/ro/e",
         "cannot create folder {d}/ro/e: Permission denied", absent="ro/e", how="read-only"),
    Case("`diagram --out` without write permission", "diagram --out {d}/ro/d.svg",
         "cannot write {d}/ro/d.svg: Permission denied", absent="ro/d.svg", how="read-only"),
    Case("`sweep --out` without write permission",
         f"sweep --episodes 1 --out {{d}}/ro/w {_KIN}",
         "cannot create folder {d}/ro/w: Permission denied", absent="ro/w", how="read-only"),
    Case("a full disk while simulate writes",
         f"simulate --scenario fixed --duration 0.3 --out {{d}}/full {_SIM}",
         "cannot write {d}/full/log.npz: File too large; the file is larger than the system "
         "allows", absent="full", how="file-size"),
    Case("Ctrl-C while simulate writes over an earlier run",
         f"simulate --scenario fixed --duration 0.5 --no-html --out {{d}}/{PREVIOUS_RUN}",
         "interrupted", status=130, how=f"sigint:.{PREVIOUS_RUN}.partial-*/log.npz"),
    Case("Ctrl-C while simulate writes a new folder",
         "simulate --scenario fixed --duration 0.5 --no-html --out {d}/new",
         "interrupted", status=130, absent="new", how="sigint:.new.partial-*/log.npz"),
    Case("`diagram --out d.png`", "diagram --out {d}/d.png", "--out must name an .svg file",
         absent="d.png"),
    Case("`diagram --depth -1`", "diagram --depth -1 --out {d}/d.svg",
         "--depth must be an integer >= 0; got -1", absent="d.svg"),
    # --- flags -----------------------------------------------------------------------------
    Case("a flag of the wrong type", "simulate --duration soon",
         "argument --duration: invalid float value: 'soon' (see handover-drake simulate "
         "--help)", status=2),
    Case("`--seed -1`", "validate-mirroring --seed -1 --out {d}/v",
         "--seed must be an integer >= 0; got -1", absent="v"),
    Case("`--synthetic` with `--data-p`", "validate-mirroring --data-p {d}/flip.csv "
         "--data-pm {d}/flip.csv --format csv --synthetic violate --out {d}/v",
         "--data-p/--data-pm cannot be combined with --synthetic", absent="v"),
    Case("`--n-train` on the synthetic demonstrations", "evaluate --n-train 5 --out {d}/e",
         "evaluate without --data cannot be combined with --n-train", absent="e"),
    Case("`evaluate --split half-space` on a one-sided data set",
         "evaluate --data {d}/one_sided.npy --format robottasks --split half-space "
         "--out {d}/e", "no demonstration starts in the training half-space x̂ < 0",
         absent="e"),
    Case("a one-sided data set in `evaluate` (no untrained side)",
         "evaluate --data {d}/one_sided.npy --format robottasks --out {d}/e1",
         "Figure 5 (the untrained side x̂ > 0) skipped: the split is random", status=0),
    Case("the KTH sample in `evaluate` (one recording, no untrained side)",
         "evaluate --data {d}/kth --format kth --out {d}/e2",
         "(kth; random split); the only demonstration does not start in the half-space x̂ < 0, "
         "so there is no untrained side", status=0),
    Case("a receiver that never pulls (`unreliable_receiver`)",
         f"simulate --scenario unreliable_receiver --out {{d}}/u {_SIM}",
         "unreliable_receiver: AS EXPECTED: kept the object, as expected (the receiver never "
         "pulled)", status=0),
    Case("`report --kth` a missing folder", "report --kth {d}/typo --out {d}/r",
         "--kth {d}/typo is not a folder", absent="r"),
    # --- sweeps ----------------------------------------------------------------------------
    Case("`sweep --episodes 0`", f"sweep --episodes 0 --out {{d}}/w {_KIN}",
         "episodes must be a positive integer; got 0", absent="w"),
    Case("`sweep --jobs 0`", f"sweep --episodes 1 --jobs 0 --out {{d}}/w {_KIN}",
         "jobs must be a positive integer; got 0", absent="w"),
    Case("sweep output that is a file", f"sweep --episodes 1 --out {{d}}/a_file {_KIN}",
         "--out {d}/a_file is a file; give a folder"),
    Case("sweep with a model of the wrong dimension",
         "sweep --episodes 1 --out {d}/w --episode kinematic --model {d}/model2.npz",
         "got dimension 2", absent="w"),
    Case("sweep with a missing model", "sweep --episodes 1 --out {d}/w --model {d}/missing.npz",
         "model file {d}/missing.npz not found", absent="w"),
    Case("resuming a sweep with other settings",
         f"sweep --episodes 2 --seed 5 --out {{d}}/sweep {_KIN}",
         "{d}/sweep holds a sweep with other settings (seed); resume it with the same "
         "settings or use a new --out folder"),
    Case("resuming a sweep whose episodes.csv is binary",
         f"sweep --episodes 2 --out {{d}}/sweep_binary {_KIN}",
         "{d}/sweep_binary/episodes.csv is not a sweep's episode table (not UTF-8 text)"),
    Case("resuming a sweep whose sweep.json is corrupt",
         f"sweep --episodes 2 --out {{d}}/sweep_json {_KIN}",
         "{d}/sweep_json/sweep.json is corrupt (JSONDecodeError), so the sweep in "
         "{d}/sweep_json cannot be resumed"),
    Case("resuming a sweep with fewer episodes",
         f"sweep --episodes 1 --out {{d}}/sweep {_KIN}",
         "note: {d}/sweep/episodes.csv holds 2 episodes from an earlier run, more than the "
         "1 asked for; the summary covers all of them", status=0),
    Case("unreachable Dask scheduler",
         f"sweep --episodes 1 --out {{d}}/w {_KIN} --dask-scheduler tcp://127.0.0.1:9",
         "cannot connect to the Dask scheduler at 'tcp://127.0.0.1:9'", absent="w"),
    # --- comparisons -----------------------------------------------------------------------
    Case("`compare --policies` an unknown policy",
         "compare --policies pose_ds spline --out {d}/c", "unknown giver policy 'spline'",
         absent="c"),
    Case("`compare --policies` without pose_ds", "compare --policies dmp --out {d}/c",
         "--policies must include pose_ds", absent="c"),
    Case("`compare --scenes` an unknown scene", "compare --scenes moving beach --out {d}/c",
         "unknown scene 'beach'", absent="c"),
    Case("`compare --episodes 0`", "compare --episodes 0 --out {d}/c",
         "--episodes must be an integer >= 1; got 0", absent="c"),
    Case("`compare --seed -1`", "compare --seed -1 --out {d}/c",
         "--seed must be an integer >= 0; got -1", absent="c"),
    Case("`compare --kth` a missing folder", "compare --kth {d}/typo --out {d}/c",
         "--kth {d}/typo is not a folder", absent="c"),
    Case("`compare --kth` a folder without STL handovers",
         "compare --kth {d}/empty_dir --episodes 1 --out {d}/c",
         "has S1 handovers of 0 participant pairs, fewer than the 10 asked for", absent="c"),
    Case("compare output that is a file", "compare --out {d}/a_file",
         "--out {d}/a_file is a file; give a folder"),
]


def catalogue_table() -> str:
    """The catalogue's table (Markdown), one row per case."""
    rows = ["| input | command | exit | what the user sees (one line) |",
            "|---|---|---|---|"]
    for c in CASES:
        msg = c.shown.replace("|", "\\|")
        if c.status == 0:
            seen = f"accepted: `… {msg} …`"
        elif c.status == 130:
            seen = f"`handover-drake {c.argv.split()[0]}: {msg}`"
        else:
            seen = f"`… {msg} …`"
        if c.absent:
            seen += "; no output left"
        elif "{d}/" + PREVIOUS_RUN in c.argv:
            seen += "; the earlier run is untouched"
        cells = [c.input, f"`{c.command}`", str(c.status), seen]
        rows.append("| " + " | ".join(x.replace("|", "\\|") if i < 2 else x
                                      for i, x in enumerate(cells)) + " |")
    return "\n".join(rows) + "\n"


TABLE_START = "<!-- bad-input-table: generated by tools/render_docs.py, do not edit -->"
TABLE_END = "<!-- end of bad-input-table -->"


def catalogue_section(page_text: str) -> str | None:
    """The table between a page's markers, or None if the markers are missing."""
    if TABLE_START not in page_text or TABLE_END not in page_text:
        return None
    return page_text.split(TABLE_START, 1)[1].split(TABLE_END, 1)[0].strip("\n") + "\n"


def make_inputs(d: Path) -> None:
    """Write every input the cases name into ``d`` (good ones and bad ones)."""
    import numpy as np

    from handover_drake.cli import main
    from handover_drake.data.preprocessing import training_pairs
    from handover_drake.data.synthetic import synthetic_handovers
    from handover_drake.ds import fit_stable_ds

    X, Y = training_pairs(synthetic_handovers(6, seed=0))
    np.savez(d / "good.npz", X=X, Y=Y)
    Xb, Yb = training_pairs(synthetic_handovers(40, seed=1))
    np.savez(d / "big.npz", X=Xb, Y=Yb)
    fit_stable_ds(X, Y, n_components=2, seed=0).save(d / "model6.npz")
    fit_stable_ds(X[:, :2], Y[:, :2], n_components=2, seed=0).save(d / "model2.npz")
    fit_stable_ds(X[:, :3], Y[:, :3], n_components=2, seed=0).save(d / "model3.npz")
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
    (d / "folder.npz").mkdir()
    (d / "empty_dir").mkdir()
    (d / "a_file").write_text("x")
    (d / "foreign").mkdir()
    (d / "foreign" / "notes.txt").write_text("my notes\n")
    ro = d / "ro"
    ro.mkdir()
    ro.chmod(0o555)

    # Recordings (format csv): t, x, y, z, qw, qx, qy, qz.
    t = np.linspace(0.0, 1.0, 50)
    head = "t,x,y,z,qw,qx,qy,qz"

    def rows(q0=1.0):
        return [f"{ti:.4f},{-0.5 + 0.5 * ti:.4f},0.1,0.0,{q0},0,0,0" for ti in t]

    (d / "non_unit.csv").write_text("\n".join([head, *rows(2.0)]) + "\n")
    (d / "rec_empty.csv").write_text("")
    (d / "rec_columns.csv").write_text("t,x,y,qw,qx,qy,qz\n0,0,0,1,0,0,0\n")
    r = rows()
    r[2] = r[2].replace(",0.1,", ",abc,")
    (d / "rec_text.csv").write_text("\n".join([head, *r]) + "\n")
    r = rows()
    r[5] = "0.1020,nan,nan,nan,1,0,0,0"
    (d / "rec_nan.csv").write_text("\n".join([head, *r]) + "\n")
    r = rows()
    r[8] = r[7].split(",", 1)[0] + "," + r[8].split(",", 1)[1]
    (d / "rec_dup_t.csv").write_text("\n".join([head, *r]) + "\n")
    flip = [head]
    for i, ti in enumerate(np.linspace(0.0, 1.0, 60)):
        s, angle = (-1.0 if i % 2 else 1.0), 0.5 * (1.0 - ti)
        flip.append(f"{ti},{-0.5 + 0.5 * ti},0.1,{0.05 * ti},{s * np.cos(angle / 2)},0,0,"
                    f"{s * np.sin(angle / 2)}")
    (d / "flip.csv").write_text("\n".join(flip) + "\n")

    # A RoboTasks-format set (positions in cm, quaternion scalar-first) whose every
    # demonstration starts at x̂ > 0 of its target frame, and a .npy given as a model.
    s = np.linspace(0.0, 1.0, 200)
    profile = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    demos = []
    for k in range(6):
        start = np.array([30.0 + 2 * k, 4.0 * (k - 2.5), 3.0 * np.sin(k)])
        p = start[None, :] * (1.0 - profile[:, None]) + np.array([50.0, 0.0, 40.0])
        q = np.tile([1.0, 0.0, 0.0, 0.0], (200, 1))
        demos.append(np.hstack([p, q]))
    np.save(d / "one_sided.npy", np.array(demos))
    np.save(d / "demos.npy", np.array(demos))

    # The KTH sample (shipped excerpt) written as the recording's bone-pose CSVs.
    from handover_drake.resources import resource_path

    with np.load(resource_path("kth_sample_hands.npz")) as z:
        hands = {k: z[k] for k in z.files}
    (d / "kth").mkdir()
    for who in ("giver", "taker"):
        p, Q = hands[f"{who}_p"], hands[f"{who}_Q"]
        lines = ["x,y,z,q0,q1,q2,q3"] + [
            ",".join(f"{v:.9f}" for v in (*pi, qi[1], qi[2], qi[3], qi[0]))
            for pi, qi in zip(p, Q, strict=True)]
        (d / "kth" / f"{who}_RHand_pose_saved.csv").write_text("\n".join(lines) + "\n")

    # Scenarios.
    yamls = {
        "tab.yaml": "receiver:\n\tspeed_scale: 0.7\n",
        "syntax.yaml": "object: cylinder_300g\nduration: 3.0: 4\n",
        "duplicate.yaml": "duration: 3.0\nobject: cylinder_300g\nduration: 4.0\n",
        "wrong_type.yaml": "duration: fast\n",
        "unknown_key.yaml": "durration: 3.0\n",
        "unknown_nested_key.yaml": "target_case: moving\nreceiver: {speed_scal: 0.5}\n",
        "wrong_nested_type.yaml": "receiver: {speed_scale: fast}\n",
        "negative_duration.yaml": "duration: -1.0\n",
        "empty.yaml": "",
        "unknown_object.yaml": "object: anvil_50kg\n",
        "unknown_policy.yaml": "giver: {policy: spline}\n",
        "joint_limit.yaml": "giver: {q0_deg: [0, 150, 0, 0, 0, 0, 0]}\n",
        "negative_mass.yaml": "object_mass: -0.3\n",
        "out_of_reach.yaml": "target_case: fixed\nreceiver: {behaviour: fixed_site}\n"
                             "exchange_site: {xyz: [0.7, 0.0, 2.5], rpy_deg: [90, 0, 90]}\n",
        "below_floor.yaml": "target_case: fixed\nreceiver: {behaviour: fixed_site}\n"
                            "exchange_site: {xyz: [0.7, 0.0, -0.1], rpy_deg: [90, 0, 90]}\n",
        "same_base.yaml": "receiver: {base_xyz: [0.0, 0.0, 0.6]}\n",
        "replay_model.yaml": f"receiver: {{behaviour: replay, replay_file: '{d}/model6.npz'}}\n",
    }
    for name, text in yamls.items():
        (d / name).write_text(text)
    (d / "utf16.yaml").write_bytes("duration: 3.0\n".encode("utf-16"))
    (d / "latin1.yaml").write_bytes("description: café\n".encode("latin-1"))

    # An earlier simulation run (cases that must leave it as it was) and sweeps to resume.
    quiet = ["--no-html", "--no-plots"]
    assert main(["simulate", "--scenario", "fixed", "--duration", "0.3", *quiet,
                 "--out", str(d / PREVIOUS_RUN)]) == 3  # complete, too short to hand over
    kin = ["--episode", "kinematic", "--model", str(d / "model6.npz")]
    for name in ("sweep", "sweep_binary", "sweep_json"):
        assert main(["sweep", "--episodes", "2", "--out", str(d / name), *kin]) == 0
    (d / "sweep_binary" / "episodes.csv").write_bytes(bytes(range(256)) * 4)
    (d / "sweep_json" / "sweep.json").write_text('{"scenario": "moving", "se')
