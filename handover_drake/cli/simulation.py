"""The simulation commands (sections 5-7): ``simulate``, ``diagram`` and ``sweep``."""

from __future__ import annotations

import argparse
from pathlib import Path

from handover_drake.apps.log_commands import LOG_COMMANDS
from handover_drake.cli.arguments import (
    check_model_argument,
    check_number,
    check_path_argument,
    command_line,
    given,
    refuse_together,
)
from handover_drake.errors import HandoverError


def _add_simulate(sub):
    p = sub.add_parser(
        "simulate",
        help="run one handover in Drake (default: the moving-target case, default model)",
    )
    p.add_argument("--scenario", default="moving",
                   help="preset name (moving, mixed, fixed, light_cuboid, heavy_cylinder, "
                   "replay_human, pose_changes, unreliable_receiver) or a YAML file")
    p.add_argument("--model", default=None, help="pose DS model (.npz); default: the shipped one")
    p.add_argument("--out", default="out/simulate", help="folder for the outputs")
    p.add_argument("--duration", type=float, default=None, help="override the duration, s")
    p.add_argument("--html", action=argparse.BooleanOptionalAction, default=True,
                   help="write replay.html, a self-contained Meshcat replay (default: on)")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="write paths.png, velocities.png, wrist_forces.png (default: on)")
    p.set_defaults(run=_run_simulate)


def _run_simulate(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.fileio import output_folder, write_json
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.preflight import preflight
    from handover_drake.scenario.simulate import check_pose_model, describe_run, simulate

    scenario = load_scenario(args.scenario)
    preflight(scenario)
    check_number("--duration", args.duration, minimum=0, strict_minimum=True, unit="seconds")
    model = check_pose_model(check_model_argument("--model", args.model))
    out = Path(args.out)
    with output_folder(out, command_line(args)) as stage:
        if args.html:
            # lazy import: the command's stack, loaded when it runs (fast --help)
            from handover_drake.scenario.replay import simulate_with_replay

            print("recording the replay through a local Meshcat server (it stops when the "
                  "command ends; replay.html plays without it)")
            result, _ = simulate_with_replay(scenario, stage / "replay.html", model=model,
                                             duration=args.duration)
        else:
            result = simulate(scenario, model=model, duration=args.duration)
        result.save_log(stage / "log.npz")
        # lazy import: the command's stack, loaded when it runs (fast --help)
        from handover_drake.scenario.recording import write_run_mcap

        write_run_mcap(result, stage / "run.mcap")
        names = {"log": "log.npz", "mcap": "run.mcap"}
        if args.html:
            names["replay"] = "replay.html"
        if args.plots:
            # lazy import: the command's stack, loaded when it runs (fast --help)
            from handover_drake.scenario.plots import write_plots

            names.update({k: Path(v).name for k, v in write_plots(result, stage).items()})
        summary = result.summary()
        summary["files"] = {k: str(out / v) for k, v in names.items()}
        summary["command"] = command_line(args)
        write_json(stage / "summary.json", summary)
    print("\n".join(describe_run(scenario, summary)))
    print(f"wrote {out / 'summary.json'}, " + ", ".join(summary["files"].values()))
    return EXIT_NOT_AS_EXPECTED if summary["verdict"]["status"] == "failed" else 0


#: Exit status of ``simulate`` when the handover did not do what the scenario expects (the
#: verdict FAILED); 0 is success or the expected outcome, 1 bad input, 2 a malformed command
#: line, 130 an interruption.
EXIT_NOT_AS_EXPECTED = 3


def _add_diagram(sub):
    p = sub.add_parser("diagram", help="draw the scenario's Drake diagram as SVG (Graphviz)")
    p.add_argument("--scenario", default="moving", help="preset name or YAML file")
    p.add_argument("--model", default=None, help="pose DS model (.npz); default: the shipped one")
    p.add_argument("--out", default="diagram.svg", help="SVG file to write")
    p.add_argument("--depth", type=int, default=1, help="levels of subsystems to expand")
    p.add_argument("--with-loggers", action="store_true",
                   help="also draw the log sinks (hidden by default: they record signals and "
                   "take no part in the handover)")
    p.set_defaults(run=_run_diagram)


def _run_diagram(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.fileio import staged_files, write_json, write_text
    from handover_drake.scenario.builder import all_systems, build_handover
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.graphviz import diagram_to_svg

    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    if out.suffix.lower() != ".svg":
        raise HandoverError(f"--out must name an .svg file; got {out}")
    check_number("--depth", args.depth, minimum=0, integer=True)
    check_model_argument("--model", args.model)
    listing = out.with_suffix(".json")  # beside the SVG, never a shared summary.json
    with staged_files(out, listing) as (svg_tmp, json_tmp):
        diagram = build_handover(scenario, args.model).diagram
        write_text(svg_tmp, diagram_to_svg(diagram, max_depth=args.depth,
                                           with_loggers=args.with_loggers))
        names = sorted(s.get_name() for s in all_systems(diagram))
        write_json(json_tmp, {"scenario": scenario.name, "svg": str(out), "systems": names})
    print(f"diagram of {scenario.name}: {len(names)} systems; wrote {out} and {listing}")
    return 0




# --- sweep (Monte-Carlo robustness runs) ------------------------------------------------


def _add_sweep(sub):
    p = sub.add_parser(
        "sweep",
        help="run many randomised (and fault-injected) handovers in parallel; resumable",
    )
    p.add_argument("--scenario", default="moving", help="preset name or YAML file")
    p.add_argument("--episodes", type=int, required=True, help="number of episodes")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the per-episode randomisation (default 0)")
    p.add_argument("--out", required=True,
                   help="output folder (episodes.csv, summary.json); re-run to resume")
    p.add_argument("--dask-scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--model", default=None, help="pose DS model (.npz); default: the shipped one")
    p.add_argument("--episode", choices=("simulate", "kinematic"), default="simulate",
                   help="simulate: the Drake contact simulation (default); kinematic: both "
                   "hands as pure DS, no physics (fast)")
    p.add_argument("--no-randomize", action="store_true",
                   help="run the scenario as it is in every episode")
    p.add_argument("--record", action="store_true",
                   help="write each episode's MCAP log to DIR/recordings/episode_NNNNN.mcap")
    p.set_defaults(run=_run_sweep)


def _run_sweep(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.sweep import run_sweep

    check_path_argument("--out", args.out)
    check_model_argument("--model", args.model)
    if args.dask_scheduler is not None:
        refuse_together("--dask-scheduler", given(args, args.defaults, "jobs"),
                         "the Dask cluster sets the parallelism")
    result = run_sweep(
        args.scenario, args.episodes, jobs=args.jobs, seed=args.seed, out=args.out,
        dask_scheduler=args.dask_scheduler, randomize=not args.no_randomize,
        episode=args.episode, model=args.model, record=args.record,
    )
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.sweep.executors import describe_backend
    from handover_drake.evaluation.statistics import format_rate

    summary = result.summary
    print(f"sweep {summary['scenario']}: {summary['episodes']} episodes "
          f"({summary['episodes_this_run']} run now {describe_backend(summary['backend'])}, "
          f"{summary['episodes_per_second']} episodes/s)")
    labels = {"success": "success", "dropped": "dropped", "dropped_by_giver": "dropped by the "
              "giver", "kept": "kept by the giver", "released_early": "released early",
              "error": "errors"}
    for key, label in labels.items():
        rate = summary["rates"][key]
        print(f"  {label:18s} {format_rate(rate['count'], rate['of'])}")
    if summary["release_time_s"]:
        release = summary["release_time_s"]
        print(f"  release time median {release['median']:.3f} s (min {release['min']:.3f}, "
              f"max {release['max']:.3f})")
    if summary["episodes"] > args.episodes:
        print(f"  note: {result.csv_path} holds {summary['episodes']} episodes from an earlier "
              f"run, more than the {args.episodes} asked for; the summary covers all of them")
    if "recordings" in summary:
        recordings = summary["recordings"]
        print(f"  {recordings['count']} episode logs in {result.out / recordings['folder']}"
              + (f"; {len(recordings['episodes_without_recording'])} finished episodes have "
                 "none (run before --record)" if recordings["episodes_without_recording"]
                 else ""))
    print(f"wrote {result.csv_path} and {result.out / 'summary.json'}")
    return 0


COMMANDS = [_add_simulate, _add_diagram, _add_sweep, *LOG_COMMANDS]
