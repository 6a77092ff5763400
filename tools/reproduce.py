"""Run the paper's evaluations and the benchmarks; write the JSON the docs show (make results).

    .venv/bin/python tools/reproduce.py                      # everything, pipeline variant
    .venv/bin/python tools/reproduce.py --only simulation     # one part
    .venv/bin/python tools/reproduce.py --full                # the benchmarks' full runs

Writes, under ``docs/results/`` (``--out``):

* ``evaluation.json``: Table 1 and Figure 5 of the shipped default model on its synthetic
  demonstrations, the mirroring test of section 3.2 on synthetic repetitions that obey and
  that violate mirroring, and the moving-target test on the STL KTH handovers (the main
  split and its participant-pair splits), as ``handover-drake evaluate`` and ``report``
  compute them;
* ``simulation.json``: every scenario preset simulated by ``handover-drake simulate``
  (verdict, outcome, events, exchange pose, approach figures, timing);
* ``example_summary.json``: the complete ``summary.json`` of ``handover-drake simulate``
  (the ``moving`` preset), the example the ``summary.json`` reference describes, and
  ``diagram.svg``, the README's figure (``handover-drake diagram``);
* ``comparison.json``: ``handover-drake compare``, the paper's giver policy against its
  rivals on the same scenes and a fault sweep per policy (``--comparison-episodes``
  episodes each, ``--comparison-receivers`` replayed STL KTH receivers; the file says both
  in ``settings``);
* ``benchmarks.json``: the JSON each benchmark of ``benchmarks/run_all.py`` writes with
  ``--json``, run one after the other, each in its own process.

Every file carries a ``stamp``: the commit (and whether the tree had changes), the UTC
date, the CPU model, the core count, the load average at the start and at the end, and the
Python, Drake and numpy versions. Floats are rounded to 6 significant digits, so the files
stay small and a re-run changes only what changed. ``tools/render_results.py`` turns them
into ``docs/results.md`` and ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from run_all import BENCHMARKS  # noqa: E402

from handover_drake.provenance import load_average, run_stamp  # noqa: E402

PARTS = ("evaluation", "simulation", "comparison", "benchmarks")
#: Significant digits kept of every float in the written JSON.
DIGITS = 6
#: The variant of each benchmark that ``make results`` runs (``--full``: run_all.py's full
#: arguments), with why it is shorter than the full run.
PIPELINE_VARIANT = {
    "bench_learning": (["--quick", "--repeats", "3"], "K = 8 and N = 10,000 only"),
    "bench_scaling": (["--quick"], "up to 100k pairs and 100 demonstrations"),
    "bench_moving": (["--seeds", "0"], "one participant-pair split"),
    "bench_lasa": ([], "needs the LASA data set, which is not shipped"),
    "bench_simulation": (["--repeats", "2"], "2 repeats instead of 3"),
    "bench_sweep": (["--repeats", "1", "--throughput-episodes", "4", "--fault-episodes", "40"],
                    "a 40-episode fault sweep instead of 200, one throughput run"),
    "bench_hardware": (["--repeats", "1"], "one handover per transport instead of 3"),
    "bench_mcap": (["--repeats", "1"], "one simulate and MCAP write instead of 3"),
}


#: What this pipeline writes: not changes to what it measures (a stamp's tree_had_changes).
OWN_OUTPUTS = ("docs/results", "docs/*.md", "docs/reference")


def stamp() -> dict:
    """Where and when: commit, date, machine, load, versions."""
    return run_stamp(REPO, exclude=OWN_OUTPUTS)


def _rounded(value):
    if isinstance(value, float):
        if not math.isfinite(value) or value == 0.0:
            return value if math.isfinite(value) else None
        return float(f"{value:.{DIGITS}g}")
    if isinstance(value, dict):
        return {str(k): _rounded(v) for k, v in value.items() if not str(k).startswith("_")}
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    if hasattr(value, "tolist"):
        return _rounded(value.tolist())
    if isinstance(value, str) and str(REPO) in value:  # paths relative to the repository
        return value.replace(str(REPO) + os.sep, "").replace(str(REPO), ".")
    return value


def write_result(out: Path, name: str, started: dict, body: dict) -> Path:
    """``out/name.json`` with the stamp (load average at the end added), atomically."""
    from handover_drake.fileio import write_text

    started = dict(started, load_average_end=load_average())
    path = out / f"{name}.json"
    write_text(path, json.dumps(_rounded({"stamp": started, **body}), indent=1,
                                ensure_ascii=False) + "\n")
    print(f"wrote {path.relative_to(REPO) if path.is_relative_to(REPO) else path}", flush=True)
    return path


# --- the paper's evaluations ---------------------------------------------------------------


def evaluation() -> dict:
    """Table 1, Figure 5, the mirroring test and the moving-target test."""
    from handover_drake.apps import experiments
    from handover_drake.ds import load_model
    from handover_drake.evaluation.mirroring import synthetic_mirroring_demonstrations
    from handover_drake.resources import default_model_path

    model = load_model(default_model_path())
    train, test, source = experiments.evaluation_demonstrations(seed=0)
    table1 = experiments.run_evaluation(model, train, test, source=source, figures=False)
    table1["command"] = "handover-drake evaluate"
    mirroring = {}
    for kind in ("obey", "violate"):
        A, B = synthetic_mirroring_demonstrations(10, obey=kind == "obey", seed=0)
        result = experiments.run_mirroring_validation(A, B, source=f"SYNTHETIC ({kind})",
                                                      figures=False)
        result["command"] = f"handover-drake validate-mirroring --synthetic {kind}"
        mirroring[kind] = result
    kth = REPO / "data" / "stl_kth_handovers"
    moving = experiments.run_moving_target(kth, figures=False, seed=0)
    first = moving.pop("_result")
    moving["splits"] = experiments.moving_target_splits(kth, seeds=(0, 1, 2), first=first)
    moving["command"] = ("handover-drake evaluate --experiment moving-target --data "
                         "data/stl_kth_handovers --seed S (S = 0, 1, 2)")
    return {"table1": table1, "mirroring": mirroring, "moving_target": moving,
            "recorded_reaches": recorded_reaches(model)}


def recorded_reaches(default_model) -> dict:
    """Table 1 and Figure 5 on the recorded Vicon reaches (the ``recorded`` preset's split
    by clip) for the model learned from them and for the shipped default model."""
    from handover_drake.apps import experiments
    from handover_drake.data.presets import train_preset

    train, test, source = experiments.evaluation_demonstrations(preset="recorded", seed=0)
    recorded_model, _ = train_preset("recorded", seed=0)
    rows = {}
    for name, model in (("recorded", recorded_model), ("default", default_model)):
        rows[name] = experiments.run_evaluation(model, train, test, source=source,
                                                figures=False)
    return {"command": ("handover-drake train --preset recorded --out recorded.npz; "
                        "handover-drake evaluate --preset recorded [--model recorded.npz]"),
            "source": source, "models": rows}


# --- the simulated handovers ---------------------------------------------------------------


def simulation() -> tuple[dict, dict]:
    """Every preset through ``handover-drake simulate``; (all presets, the moving one's
    complete summary.json as the command wrote it, its output folder named out/simulate)."""
    from handover_drake.cli import main as cli_main
    from handover_drake.scenario.config import preset_names

    presets, example = {}, None
    with tempfile.TemporaryDirectory(prefix="reproduce_sim_") as tmp:
        for name in preset_names():
            out = Path(tmp) / name
            argv = ["simulate", "--scenario", name, "--out", str(out), "--no-html", "--no-plots"]
            status = cli_main(argv)
            text = (out / "summary.json").read_text().replace(str(out), "out/simulate")
            summary = json.loads(text)
            if name == "moving":
                example = dict(summary)
            summary.pop("files", None)
            summary.pop("command", None)
            presets[name] = {"command": f"handover-drake simulate --scenario {name}",
                             "exit_status": status, "summary": summary}
    return {"presets": presets}, {"summary": example}


def diagram(out: Path) -> None:
    """The README's figure: ``handover-drake diagram`` of the moving preset (depth 1)."""
    from handover_drake.cli import main as cli_main
    from handover_drake.fileio import write_text

    with tempfile.TemporaryDirectory(prefix="reproduce_diagram_") as tmp:
        svg = Path(tmp) / "diagram.svg"
        if cli_main(["diagram", "--out", str(svg)]) != 0:
            raise RuntimeError("handover-drake diagram failed")
        write_text(out / "diagram.svg", svg.read_text())


# --- the giver policies compared ----------------------------------------------------------


#: The comparison's figures the Results page shows, copied under these names.
COMPARISON_FIGURES = {"paths.png": "comparison_paths.png", "speeds.png": "comparison_speeds.png"}


#: The widest a figure copied for the web page is, in pixels (the command's own are print
#: resolution).
WEB_WIDTH = 1400


def _web_png(source: Path, target: Path) -> None:
    """``source`` scaled down to :data:`WEB_WIDTH` pixels wide, as a palette PNG."""
    from PIL import Image

    from handover_drake.fileio import atomic_path

    with Image.open(source) as image:
        if image.width > WEB_WIDTH:
            height = round(image.height * WEB_WIDTH / image.width)
            image = image.convert("RGB").resize((WEB_WIDTH, height), Image.LANCZOS)
        # a palette of 128 colours keeps line plots sharp at a quarter of the bytes
        with atomic_path(target, suffix=".png") as tmp:
            image.convert("RGB").quantize(colors=128).save(tmp, format="png", optimize=True)


def comparison(out: Path, episodes: int, receivers: int, jobs: int) -> dict:
    """``handover-drake compare`` with every policy and scene: the compact results (the
    stamp is the pipeline's) and its two figures copied to ``out``."""
    from handover_drake.apps import compare

    with tempfile.TemporaryDirectory(prefix="reproduce_compare_") as tmp:
        t0 = time.perf_counter()
        summary = compare.run_comparison(tmp, episodes=episodes, receivers=receivers,
                                         jobs=jobs)
        wall = time.perf_counter() - t0
        for name, copy in COMPARISON_FIGURES.items():
            _web_png(Path(tmp) / name, out / copy)
    body = compare.results_json(summary)
    body.pop("stamp")
    body["command"] = (f"handover-drake compare --episodes {episodes} --receivers "
                       f"{receivers} --jobs {jobs}")
    body["wall_s"] = wall
    body["figures"] = list(COMPARISON_FIGURES.values())
    return body


# --- the benchmarks ------------------------------------------------------------------------


def benchmarks(full: bool) -> dict:
    """Each benchmark of run_all.py with ``--json``, one after the other."""
    results = {}
    for script, full_args, _quick in BENCHMARKS:
        name = script.removesuffix(".py")
        args, why = (full_args, "full run") if full else PIPELINE_VARIANT[name]
        args = [a for a in args if a != "--json"]
        if "--json" in full_args and full:  # drop run_all's own output file argument
            i = full_args.index("--json")
            args = full_args[:i] + full_args[i + 2:]
        entry = {"arguments": args, "variant": why}
        if name == "bench_lasa" and not (os.environ.get("LASA_DATA")):
            entry.update(status="skipped", note="the LASA handwriting data set is not "
                         "redistributable, so not shipped; set LASA_DATA=PATH to include it")
            results[name] = entry
            print(f"=== {name}: skipped (no LASA_DATA)", flush=True)
            continue
        with tempfile.TemporaryDirectory(prefix=f"reproduce_{name}_") as tmp:
            json_path = Path(tmp) / "result.json"
            cmd = [sys.executable, str(REPO / "benchmarks" / script), *args, "--json",
                   str(json_path)]
            print(f"=== {name}: {' '.join(cmd[1:-2])}", flush=True)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
            entry["wall_s"] = time.perf_counter() - t0
            entry["exit_status"] = proc.returncode
            if proc.returncode == 0 and json_path.is_file():
                entry["status"] = "ok"
                entry["result"] = json.loads(json_path.read_text())
            else:
                entry["status"] = "failed"
                entry["stderr_tail"] = proc.stderr.strip().splitlines()[-5:]
            print(f"=== {name}: {entry['status']}, {entry['wall_s']:.0f} s", flush=True)
        results[name] = entry
    return {"full": full, "benchmarks": results}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=PARTS, action="append",
                        help="run just this part (repeatable)")
    parser.add_argument("--full", action="store_true",
                        help="the benchmarks' full runs (longer: 200-episode fault sweep)")
    parser.add_argument("--comparison-episodes", type=int, default=None,
                        help="fault-sweep episodes per policy of the comparison (default: "
                        "the command's, the full run)")
    parser.add_argument("--comparison-receivers", type=int, default=None,
                        help="replayed STL KTH receivers of the comparison (default: the "
                        "command's)")
    parser.add_argument("--comparison-jobs", type=int, default=2,
                        help="parallel processes of the comparison (default 2)")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "results")
    args = parser.parse_args(argv)
    # lazy import: matplotlib is slow to import and only the figures of the runners need it
    import matplotlib

    matplotlib.use("Agg")
    parts = args.only or PARTS
    if "evaluation" in parts:
        started = stamp()
        write_result(args.out, "evaluation", started, evaluation())
    if "simulation" in parts:
        started = stamp()
        presets, example = simulation()
        write_result(args.out, "simulation", started, presets)
        write_result(args.out, "example_summary", started, example)
        diagram(args.out)
    if "comparison" in parts:
        from handover_drake.apps.compare import DEFAULT_EPISODES, DEFAULT_RECEIVERS

        started = stamp()
        episodes = (DEFAULT_EPISODES if args.comparison_episodes is None
                    else args.comparison_episodes)
        receivers = (DEFAULT_RECEIVERS if args.comparison_receivers is None
                     else args.comparison_receivers)
        write_result(args.out, "comparison", started,
                     comparison(args.out, episodes, receivers, args.comparison_jobs))
    if "benchmarks" in parts:
        started = stamp()
        write_result(args.out, "benchmarks", started, benchmarks(args.full))
    return 0


if __name__ == "__main__":
    sys.exit(main())
