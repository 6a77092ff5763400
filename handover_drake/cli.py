"""Command-line interface: ``handover-drake <command> ...``.

This module only parses arguments and calls library functions. Every command
prints a short human summary and writes ``summary.json`` beside its other
outputs. Errors a user can cause are reported in one line on stderr with a
non-zero exit status, never as a traceback.

Each command is a pair of functions: ``_add_<name>(subparsers)`` declares its
arguments and ``_run_<name>(args)`` runs it; ``COMMANDS`` lists the pairs.
"""

from __future__ import annotations

import argparse
import sys

from handover_drake import __version__
from handover_drake.errors import HandoverError

# (name, add-arguments function) pairs, filled in below; order = order in --help.
COMMANDS: list = []


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="handover-drake",
        description="Human-like robot-to-human object handovers on Drake "
        "(stable pose DS learned with SEDS, mirroring, moving targets, haptic release).",
    )
    parser.add_argument("--version", action="version", version=f"handover-drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except HandoverError as exc:
        print(f"handover-drake {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"handover-drake {args.command}: interrupted", file=sys.stderr)
        return 130


# --- evaluation (section 3.2, 4.2-4.3) --------------------------------------------------


def _add_evaluate(sub):
    p = sub.add_parser(
        "evaluate",
        help="M1-M3 of a model on train/test demonstrations (Table 1, Fig. 5), or the "
        "moving-target comparison on recorded handovers",
    )
    p.add_argument("--model", default=None,
                   help="model file (.npz); default: the shipped default model")
    p.add_argument("--data", default=None,
                   help="demonstrations (file or folder); default: SYNTHETIC handovers")
    p.add_argument("--format", default=None, help="kth, stl, robottasks, lasa or csv")
    p.add_argument("--experiment", choices=("table1", "moving-target", "simulation"),
                   default="table1",
                   help="table1: roll out the model from every demonstration (fixed targets); "
                   "moving-target: train the position DS and two baselines on part of the STL "
                   "KTH handovers and test them against the recorded moving taker hand; "
                   "simulation: simulate every scenario preset, figures side by side")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-train", type=int, default=None,
                   help="training demonstrations (table1; default half)")
    p.add_argument("--train-fraction", type=float, default=0.5,
                   help="moving-target: fraction of participant pairs used for training")
    p.add_argument("--n-components", type=int, default=4, help="moving-target: Gaussians")
    p.add_argument("--max-test", type=int, default=None,
                   help="moving-target: evaluate at most this many test handovers")
    p.add_argument("--out", default="out/evaluate", help="output folder")
    p.set_defaults(run=_run_evaluate)


def _run_evaluate(args):
    import matplotlib

    matplotlib.use("Agg")
    from handover_drake.evaluation import experiments as ex

    if args.experiment == "simulation":
        s = ex.run_simulation_cases(args.out, model=args.model)
        for name, row in s["cases"].items():
            print(f"  {name:22s} success={row['success']!s:5s} release at {row['release [s]']} s")
        print(f"{s['n_success']} of {len(s['cases'])} handovers succeeded")
    elif args.experiment == "moving-target":
        if args.data is None:
            raise HandoverError(
                "--experiment moving-target needs --data: the STL KTH handovers folder "
                "(stl_kth_handovers/ or its learning_data/)")
        s = ex.run_moving_target(args.data, args.out, train_fraction=args.train_fraction,
                                 n_components=args.n_components, seed=args.seed,
                                 max_test=args.max_test)
        print(f"moving-target test on {s['info']['n_test']} handovers "
              f"(trained on {s['info']['n_train']}):")
        for name, row in s["methods"].items():
            print(f"  {name:34s} M1={row['M1']:.4f} M2={row['M2']:.4f} M3={row['M3']:.4f} "
                  f"gap={row['mean_aligned_position_gap_m'] * 100:.1f} cm")
        for name, row in s["paired_vs_stable_ds"].items():
            print(f"  stable DS closer than {name}: in "
                  f"{row['fraction_reference_gap_smaller']:.0%} of the test handovers")
    else:
        from handover_drake.ds import load_model
        from handover_drake.resources import default_model_path

        path = args.model or default_model_path()
        model = load_model(path)
        train, test, source = ex.evaluation_demonstrations(
            args.data, args.format, seed=args.seed, n_train=args.n_train)
        s = ex.run_evaluation(model, train, test, args.out, source=f"{source}; model {path}")
        print(f"Table 1 on {source} with model {path}:")
        for name, row in s["table1"].items():
            print(f"  {name:5s} ({row['n_trajectories']:3d}) M1={row['M1']:.4f} "
                  f"M2={row['M2']:.4f} M3={row['M3']:.4f}")
        if s["figure5"]:
            for name, row in s["figure5"].items():
                print(f"  x̂>0, {name:13s} M1={row['M1']:.4f} M2={row['M2']:.4f} "
                      f"M3={row['M3']:.4f}")
    print(f"wrote {args.out}/summary.json")
    return 0


def _add_validate_mirroring(sub):
    p = sub.add_parser(
        "validate-mirroring",
        help="section 3.2 mirroring test: repetitions from a pose P and its mirror P_m",
    )
    p.add_argument("--data-p", default=None, help="repetitions from P (file or folder)")
    p.add_argument("--data-pm", default=None, help="repetitions from the mirrored pose P_m")
    p.add_argument("--format", default=None, help="format of --data-p/--data-pm")
    p.add_argument("--synthetic", choices=("obey", "violate"), default="obey",
                   help="without data: SYNTHETIC repetitions that obey or violate mirroring")
    p.add_argument("--repetitions", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="out/validate-mirroring", help="output folder")
    p.set_defaults(run=_run_validate_mirroring)


def _run_validate_mirroring(args):
    import matplotlib

    matplotlib.use("Agg")
    from handover_drake.evaluation import experiments as ex
    from handover_drake.evaluation.mirroring import synthetic_mirroring_demonstrations

    if (args.data_p is None) != (args.data_pm is None):
        raise HandoverError("give both --data-p and --data-pm, or neither (synthetic data)")
    if args.data_p is not None:
        if args.format is None:
            raise HandoverError("--data-p/--data-pm need --format (kth, stl, robottasks, csv)")
        from handover_drake.data import load_demonstrations

        A = load_demonstrations(args.data_p, args.format)
        B = load_demonstrations(args.data_pm, args.format)
        source = f"{args.data_p} vs {args.data_pm}"
    else:
        A, B = synthetic_mirroring_demonstrations(
            args.repetitions, obey=args.synthetic == "obey", seed=args.seed)
        source = f"SYNTHETIC ({args.synthetic}s mirroring, seed {args.seed})"
    s = ex.run_mirroring_validation(A, B, args.out, source=source)
    print(f"mirroring test, {source}: {s['inside_fraction']:.1%} of the mirrored distance "
          f"samples inside the admissible region (the repetitions from P themselves: "
          f"{s['within_inside_fraction']:.1%}; ratio {s['relative_inside_fraction']:.2f})")
    print(f"wrote {args.out}/summary.json")
    return 0


def _add_report(sub):
    p = sub.add_parser("report", help="one self-contained HTML page with every evaluation")
    p.add_argument("--out", default="out/report", help="output folder (index.html)")
    p.add_argument("--model", default=None, help="model file; default: the shipped one")
    p.add_argument("--kth", default=None,
                   help="STL KTH handovers folder for the moving-target test (skipped if absent)")
    p.add_argument("--max-test", type=int, default=None,
                   help="evaluate at most this many KTH test handovers")
    p.add_argument("--moving-splits", type=int, default=3,
                   help="participant-pair splits for the moving-target robustness table")
    p.add_argument("--no-simulation", action="store_true", help="skip the simulation sections")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_run_report)


def _run_report(args):
    import matplotlib

    matplotlib.use("Agg")
    from handover_drake.evaluation.report import build_report

    s = build_report(args.out, model_path=args.model, kth_path=args.kth, seed=args.seed,
                     max_test=args.max_test, moving_splits=args.moving_splits,
                     simulation=not args.no_simulation,
                     argv=sys.argv)
    for name, status in s["sections"].items():
        print(f"  {name:28s} {status}")
    print(f"wrote {s['html']}")
    return 0


COMMANDS += [_add_evaluate, _add_validate_mirroring, _add_report]


# --- train (section 2.2) ---------------------------------------------------------------


def _add_train(sub):
    p = sub.add_parser(
        "train",
        help="learn a globally stable DS (SEDS, eq. 11) from ξ/V pairs or demonstrations",
    )
    p.add_argument("--data", default=None,
                   help=".npz with arrays X (ξ) and Y (V), a CSV of ξ then V columns, or "
                   "demonstrations with --format")
    p.add_argument("--out", default=None, help="model file to write (.npz)")
    p.add_argument("--components", default="4", help="number of Gaussians K, or 'auto' (BIC)")
    p.add_argument("--method", choices=("sdp", "seds"), default="sdp",
                   help="sdp: gains by one SDP (default); seds: full SEDS with SNOPT/IPOPT")
    p.add_argument("--solver", default=None,
                   help="Drake solver: Clarabel (default for sdp), SCS, CSDP (small "
                   "programs only); SNOPT (default for seds), IPOPT")
    p.add_argument("--half-space", action="store_true",
                   help="train on the half-space x̂ < 0 (the model is used with mirroring)")
    p.add_argument("--format", default=None,
                   choices=("xy", "kth", "stl", "robottasks", "lasa", "csv"),
                   help="xy (default for .npz and .csv): ξ/V pairs; otherwise a "
                   "demonstration format")
    p.add_argument("--epsilon", type=float, default=1e-3,
                   help="stability margin: (A + Aᵀ)/2 ⪯ -εI")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default=None, help="a named recipe, e.g. 'default'")
    p.set_defaults(run=_run_train)


def _run_train(args):
    from pathlib import Path

    from handover_drake.ds.learning import fit_stable_ds, mirror_into_half_space, velocity_rmse
    from handover_drake.ds.model_io import load_training_pairs
    from handover_drake.fileio import write_json

    if args.preset is not None:
        return _run_train_preset(args)
    if args.data is None or args.out is None:
        raise HandoverError("train needs --data FILE and --out MODEL (or --preset NAME)")
    components = args.components
    if components != "auto":
        try:
            components = int(components)
        except ValueError:
            raise HandoverError(
                f"--components must be an integer or 'auto'; got {args.components!r}") from None
    data = Path(args.data)
    fmt = args.format
    if fmt is None:
        if data.suffix.lower() not in (".npz", ".csv"):
            raise HandoverError(
                f"cannot tell the format of {data}; pass --format (xy for ξ/V pairs, or kth, "
                "stl, robottasks, lasa, csv for demonstrations)")
        fmt = "xy"
    summary = {"data": str(data), "format": fmt, "half_space": bool(args.half_space)}
    if fmt == "xy":
        X, Y = load_training_pairs(data)
        if args.half_space:
            X, Y = mirror_into_half_space(X, Y)
        X_test = Y_test = None
    else:
        from handover_drake.data import load_training_set

        ts = load_training_set(data, fmt, half_space=args.half_space, seed=args.seed)
        X, Y, X_test, Y_test = ts.X_train, ts.Y_train, ts.X_test, ts.Y_test
        summary["data_info"] = ts.info
    model = fit_stable_ds(X, Y, n_components=components, method=args.method,
                          solver=args.solver, seed=args.seed, epsilon=args.epsilon)
    model.info.update(source=str(data), half_space=bool(args.half_space), format=fmt)
    info = model.info
    summary.update(
        model=str(args.out), dim=model.dim, n_components=model.n_components,
        method=info["method"], solver=info["solver"], objective=info["objective"],
        stability_margin=model.stability_margin(), epsilon=info["epsilon"],
        train_rmse=info["rmse"], solve_time=info["solve_time"],
        setup_time=info["setup_time"], total_time=info["total_time"],
        n_train=len(X),
    )
    if "bic" in info:
        summary["bic"] = info["bic"]
    if X_test is not None:
        summary["n_test"] = len(X_test)
        summary["train_rmse"] = velocity_rmse(model, X, Y)
        summary["test_rmse"] = (
            velocity_rmse(model, X_test, Y_test, mirroring=args.half_space)
            if len(X_test) else None)
    model.save(args.out)
    out = Path(args.out)
    write_json(out.parent / "summary.json", summary)
    print(f"trained {model.dim}-D model, K = {model.n_components}, method {info['method']} "
          f"({info['solver']}), {len(X)} samples")
    print(f"  objective (eq. 11) {info['objective']:.6g}, train velocity RMSE "
          f"{summary['train_rmse']:.4g}"
          + (f", test RMSE {summary['test_rmse']:.4g}" if summary.get("test_rmse") else ""))
    print(f"  stability margin max λ((A+Aᵀ)/2) = {model.stability_margin():.4g} (≤ -ε = "
          f"{-info['epsilon']:.3g}); solve time {info['solve_time'] * 1e3:.1f} ms "
          f"(set-up {info['setup_time'] * 1e3:.1f} ms, total {info['total_time']:.2f} s)")
    print(f"wrote {out} and {out.parent / 'summary.json'}")
    return 0


def _run_train_preset(args):
    from pathlib import Path

    from handover_drake.data.presets import train_preset
    from handover_drake.fileio import write_json

    if args.out is None:
        raise HandoverError("--preset needs --out MODEL (e.g. handover_drake/resources/"
                            "default_model.npz)")
    model, report = train_preset(args.preset, out=args.out, seed=args.seed)
    out = Path(args.out)
    if not out.exists():
        model.save(out)
    summary = {
        "preset": args.preset, "model": str(out), "dim": model.dim,
        "n_components": model.n_components, "method": model.info.get("method"),
        "solver": model.info.get("solver"), "objective": model.info.get("objective"),
        "stability_margin": model.stability_margin(),
        "solve_time": model.info.get("solve_time"), "report": report,
    }
    write_json(out.parent / "summary.json", summary)
    rmse = "".join(f", {k.replace('_', ' ')} {report[k]:.4g}" for k in ("train_rmse", "test_rmse")
                   if isinstance(report, dict) and isinstance(report.get(k), float))
    print(f"trained preset {args.preset!r}: {model.dim}-D, K = {model.n_components}, "
          f"objective {summary['objective']:.6g}{rmse}, margin "
          f"{summary['stability_margin']:.4g}, solve time "
          f"{(summary['solve_time'] or 0) * 1e3:.1f} ms")
    print(f"wrote {out} and {out.parent / 'summary.json'}")
    return 0


COMMANDS.append(_add_train)


# --- simulate and diagram (sections 5-7) -----------------------------------------------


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
    from pathlib import Path

    from handover_drake.fileio import write_json
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.simulate import simulate

    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    if args.html:
        from handover_drake.scenario.replay import simulate_with_replay

        result, html = simulate_with_replay(scenario, out / "replay.html", model=args.model,
                                            duration=args.duration)
    else:
        result, html = simulate(scenario, model=args.model, duration=args.duration), None
    result.save_log(out / "log.npz")
    files = {"log": str(out / "log.npz")}
    if html is not None:
        files["replay"] = str(html)
    if args.plots:
        from handover_drake.scenario.plots import write_plots

        files.update({k: str(v) for k, v in write_plots(result, out).items()})
    summary = result.summary()
    summary["files"] = files
    write_json(out / "summary.json", summary)
    ev, o = summary["events"], summary["outcome"]
    print(f"{scenario.name}: {'SUCCESS' if result.success else 'FAILED'} "
          f"({scenario.target_case} target, {scenario.receiver.behaviour} receiver, "
          f"{scenario.object})")
    print(f"  joint grasp {ev['joint_grasp']} s, load zero crossing {ev['zero_crossing']} s, "
          f"release {ev['release']} s, retreat {ev['retract']} s")
    print(f"  exchange at {summary['exchange_position']} m; dropped {o['dropped']}, "
          f"in receiver's grip {o['object_in_receiver_grip']}")
    t = summary["timing"]
    print(f"  {t['simulated_s']} s simulated in {t['wall_s']} s (real-time factor "
          f"{t['real_time_factor']})")
    print(f"wrote {out / 'summary.json'}, " + ", ".join(files.values()))
    return 0


def _add_diagram(sub):
    p = sub.add_parser("diagram", help="draw the scenario's Drake diagram as SVG (Graphviz)")
    p.add_argument("--scenario", default="moving", help="preset name or YAML file")
    p.add_argument("--model", default=None, help="pose DS model (.npz); default: the shipped one")
    p.add_argument("--out", default="diagram.svg", help="SVG file to write")
    p.add_argument("--depth", type=int, default=1, help="levels of subsystems to expand")
    p.set_defaults(run=_run_diagram)


def _run_diagram(args):
    from pathlib import Path

    from handover_drake.fileio import write_json, write_text
    from handover_drake.scenario.builder import all_systems, build_handover, diagram_to_svg
    from handover_drake.scenario.config import load_scenario

    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    if out.suffix.lower() != ".svg":
        raise HandoverError(f"--out must name an .svg file; got {out}")
    diagram = build_handover(scenario, args.model).diagram
    write_text(out, diagram_to_svg(diagram, max_depth=args.depth))
    names = sorted(s.get_name() for s in all_systems(diagram))
    listing = out.with_suffix(".json")  # beside the SVG, never a shared summary.json
    write_json(listing, {"scenario": scenario.name, "svg": str(out), "systems": names})
    print(f"diagram of {scenario.name}: {len(names)} systems; wrote {out} and {listing}")
    return 0


COMMANDS += [_add_simulate, _add_diagram]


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
    p.set_defaults(run=_run_sweep)


def _run_sweep(args):
    from handover_drake.scenario.sweep import run_sweep

    result = run_sweep(
        args.scenario, args.episodes, jobs=args.jobs, seed=args.seed, out=args.out,
        dask_scheduler=args.dask_scheduler, randomize=not args.no_randomize,
        episode=args.episode, model=args.model,
    )
    s = result.summary
    rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f}%"
    print(f"sweep {s['scenario']}: {s['episodes']} episodes ({s['episodes_this_run']} run now, "
          f"{s['episodes_per_second']} episodes/s on {s['backend']})")
    print(f"  success {s['success_count']} ({rate}), dropped {s['drop_count']} (by the giver "
          f"{s['giver_drop_count']}), kept by the giver {s['outcomes']['kept']}, released early "
          f"{s['released_early_count']}, errors {s['error_count']}")
    if s["release_time_s"]:
        r = s["release_time_s"]
        print(f"  release time median {r['median']:.3f} s (min {r['min']:.3f}, "
              f"max {r['max']:.3f})")
    print(f"wrote {result.csv_path} and {result.out / 'summary.json'}")
    return 0


COMMANDS.append(_add_sweep)

from handover_drake.hardware.commands import HARDWARE_COMMAND_NAMES, HARDWARE_COMMANDS  # noqa: E402

COMMANDS.extend(HARDWARE_COMMANDS)

# --help lists the commands in the order of the work: learn, simulate, evaluate, scale out.
_HELP_ORDER = ("train", "simulate", "diagram", "evaluate", "validate-mirroring", "sweep", "report",
               *HARDWARE_COMMAND_NAMES)
COMMANDS.sort(
    key=lambda add: _HELP_ORDER.index(add.__name__.removeprefix("_add_").replace("_", "-"))
)


if __name__ == "__main__":
    sys.exit(main())
