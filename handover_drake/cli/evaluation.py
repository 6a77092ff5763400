"""The evaluation commands (sections 3.2 and 4.2-4.3): ``evaluate``, ``validate-mirroring``
and ``report``."""

from __future__ import annotations

from pathlib import Path

from handover_drake.apps.log_commands import add_topic_options, topic_options
from handover_drake.cli.arguments import (
    check_model_argument,
    check_number,
    check_path_argument,
    command_line,
    components,
    given,
    refuse_together,
)
from handover_drake.errors import HandoverError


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
    p.add_argument("--format", default=None,
                   help="kth, stl, robottasks, lasa, csv, vicon or mcap")
    add_topic_options(p)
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
    p.add_argument("--n-components", type=components, default="auto",
                   help="moving-target: Gaussians K, or 'auto' (default: validation)")
    p.add_argument("--max-test", type=int, default=None,
                   help="moving-target: evaluate at most this many test handovers")
    p.add_argument("--split", choices=("auto", "half-space", "random"), default="auto",
                   help="table1 with --data: train on the demonstrations starting in x̂ < 0 "
                   "and test on the rest (half-space), a seeded split of all (random), or "
                   "half-space when any demonstration starts in x̂ < 0, else random (auto, "
                   "the default; the summary says which)")
    p.add_argument("--preset", default="default",
                   help="table1 without --data: the demonstrations of this training preset "
                   "(default: the shipped model's, synthetic; 'recorded': the held-out "
                   "Vicon clips of the recorded recipe)")
    p.add_argument("--out", default="out/evaluate", help="output folder")
    p.set_defaults(run=_run_evaluate)


def _run_evaluate(args):
    # lazy import: matplotlib is slow to import and only figures need it
    import matplotlib

    matplotlib.use("Agg")
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps import experiments
    from handover_drake.fileio import output_folder, run_files

    defaults = args.defaults
    check_path_argument("--data", args.data)
    check_model_argument("--model", args.model)
    check_number("--n-train", args.n_train, minimum=1, integer=True)
    check_number("--train-fraction", args.train_fraction, minimum=0, maximum=1,
                  strict_minimum=True)
    if args.n_components != "auto":
        check_number("--n-components", args.n_components, minimum=1, integer=True)
    check_number("--max-test", args.max_test, minimum=1, integer=True)
    moving_only = given(args, defaults, "train_fraction", "n_components", "max_test")
    if args.experiment != "moving-target":
        refuse_together(f"--experiment {args.experiment}", moving_only,
                         "those flags set the moving-target experiment")
    if args.experiment == "simulation":
        refuse_together("--experiment simulation",
                         given(args, defaults, "data", "format", "n_train", "split", "seed",
                                "topic", "receiver_topic", "target_topic"),
                         "the simulation cases use the scenario presets, not demonstrations")
        # lazy import: the command's stack, loaded when it runs (fast --help)
        from handover_drake.scenario.simulate import check_pose_model

        check_pose_model(args.model)
    if args.experiment == "moving-target":
        refuse_together("--experiment moving-target",
                         given(args, defaults, "model", "format", "n_train", "split", "topic",
                                "receiver_topic", "target_topic"),
                         "it trains its own models on the STL KTH handovers given by --data")
    if args.experiment == "table1" and args.data is None:
        refuse_together("evaluate without --data",
                         given(args, defaults, "format", "n_train", "split", "topic",
                                "receiver_topic", "target_topic"),
                         "they choose how --data is read and split; a preset's "
                         "demonstrations have a fixed split")
    experiments.check_preset_choice(args.preset, bool(given(args, defaults, "preset")),
                                    args.experiment, args.data)
    out = Path(args.out)
    with output_folder(out, command_line(args)) as stage:
        if args.experiment == "simulation":
            summary = experiments.run_simulation_cases(stage, model=args.model)
            for name, row in summary["cases"].items():
                print(f"  {name:22s} success={row['success']!s:5s} release at "
                      f"{row['release [s]']} s")
            print(f"{summary['n_success']} of {len(summary['cases'])} handovers succeeded")
        elif args.experiment == "moving-target":
            if args.data is None:
                raise HandoverError(
                    "--experiment moving-target needs --data: the STL KTH handovers folder "
                    "(stl_kth_handovers/ or its learning_data/)")
            summary = experiments.run_moving_target(
                args.data, stage, train_fraction=args.train_fraction,
                n_components=args.n_components, seed=args.seed, max_test=args.max_test)
            print("\n".join(experiments.describe_moving_target(summary)))
        else:
            # lazy import: the command's stack, loaded when it runs (fast --help)
            from handover_drake.ds import load_model
            from handover_drake.resources import default_model_path

            path = args.model or default_model_path()
            model = load_model(path)
            train, test, source, split = experiments.evaluation_demonstrations(
                args.data, args.format, seed=args.seed, n_train=args.n_train,
                preset=args.preset, split=args.split, with_info=True,
                loader_options=topic_options(args, args.format))
            experiments.check_model_dimension(model, path, train)
            summary = experiments.run_evaluation(
                model, train, test, stage, source=f"{source}; model {path}",
                figure5_skipped=None if split == "half-space" else
                "the split is random: no side of x̂ = 0 was left untrained")
            print(f"Table 1 on {source} with model {path}:")
            print("\n".join(experiments.describe_evaluation(summary)))
    print(f"wrote {out}/: {', '.join(run_files(out))}")
    return 0


def _add_validate_mirroring(sub):
    p = sub.add_parser(
        "validate-mirroring",
        help="section 3.2 mirroring test: repetitions from a pose P and its mirror P_m",
    )
    p.add_argument("--data-p", default=None, help="repetitions from P (file or folder)")
    p.add_argument("--data-pm", default=None, help="repetitions from the mirrored pose P_m")
    p.add_argument("--format", default=None, help="format of --data-p/--data-pm")
    p.add_argument("--synthetic", choices=("obey", "violate"), default=None,
                   help="without data: SYNTHETIC repetitions that obey (the default) or "
                   "violate mirroring")
    p.add_argument("--repetitions", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="out/validate-mirroring", help="output folder")
    p.set_defaults(run=_run_validate_mirroring)


def _run_validate_mirroring(args):
    # lazy import: matplotlib is slow to import and only figures need it
    import matplotlib

    matplotlib.use("Agg")
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.experiments import run_mirroring_validation
    from handover_drake.evaluation.mirroring import synthetic_mirroring_demonstrations
    from handover_drake.fileio import output_folder, run_files

    if (args.data_p is None) != (args.data_pm is None):
        raise HandoverError("give both --data-p and --data-pm, or neither (synthetic data)")
    check_path_argument("--data-p", args.data_p)
    check_path_argument("--data-pm", args.data_pm)
    if args.data_p is not None:
        refuse_together("--data-p/--data-pm", given(args, args.defaults, "synthetic",
                                                      "repetitions", "seed"),
                         "those flags make synthetic repetitions; the recordings are used as "
                         "they are")
        if args.format is None:
            raise HandoverError("--data-p/--data-pm need --format (kth, stl, robottasks, csv)")
    else:
        refuse_together("synthetic repetitions", given(args, args.defaults, "format"),
                         "--format reads --data-p/--data-pm")
        check_number("--repetitions", args.repetitions, minimum=2, integer=True)
    out = Path(args.out)
    with output_folder(out, command_line(args)) as stage:
        if args.data_p is not None:
            # lazy import: the command's stack, loaded when it runs (fast --help)
            from handover_drake.data import load_demonstrations

            A = load_demonstrations(args.data_p, args.format)
            B = load_demonstrations(args.data_pm, args.format)
            source = f"{args.data_p} vs {args.data_pm}"
        else:
            kind = args.synthetic or "obey"
            A, B = synthetic_mirroring_demonstrations(
                args.repetitions, obey=kind == "obey", seed=args.seed)
            source = f"SYNTHETIC ({kind}s mirroring, seed {args.seed})"
        summary = run_mirroring_validation(A, B, stage, source=source)
    print(f"mirroring test, {source}: {summary['inside_fraction']:.1%} of the mirrored "
          f"distance samples inside the admissible region (the repetitions from P themselves: "
          f"{summary['within_inside_fraction']:.1%}; ratio "
          f"{summary['relative_inside_fraction']:.2f})")
    print(f"wrote {out}/: {', '.join(run_files(out))}")
    return 0


def _add_report(sub):
    p = sub.add_parser("report", help="one self-contained HTML page with every evaluation")
    p.add_argument("--out", default="out/report", help="output folder (index.html)")
    p.add_argument("--model", default=None, help="model file; default: the shipped one")
    p.add_argument("--kth", default=None,
                   help="STL KTH handovers folder for the moving-target test; default: the "
                   "repository's data/stl_kth_handovers")
    p.add_argument("--max-test", type=int, default=None,
                   help="evaluate at most this many KTH test handovers")
    p.add_argument("--moving-splits", type=int, default=3,
                   help="participant-pair splits for the moving-target robustness table")
    p.add_argument("--no-simulation", action="store_true", help="skip the simulation sections")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_run_report)


def _run_report(args):
    # lazy import: matplotlib is slow to import and only figures need it
    import matplotlib

    matplotlib.use("Agg")
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.report import build_report
    from handover_drake.fileio import output_folder

    check_model_argument("--model", args.model)
    check_path_argument("--kth", args.kth)
    if args.kth is not None and not Path(args.kth).is_dir():
        raise HandoverError(f"--kth {args.kth} is not a folder; give the STL KTH handovers "
                            "folder (stl_kth_handovers/ or its learning_data/), or leave "
                            "--kth out to skip that section")
    check_number("--max-test", args.max_test, minimum=1, integer=True)
    check_number("--moving-splits", args.moving_splits, minimum=1, integer=True)
    out = Path(args.out)
    with output_folder(out, command_line(args)) as stage:
        summary = build_report(stage, model_path=args.model, kth_path=args.kth, seed=args.seed,
                               max_test=args.max_test, moving_splits=args.moving_splits,
                               simulation=not args.no_simulation,
                               argv=["handover-drake", *args.argv])
    for name, status in summary["sections"].items():
        print(f"  {name:28s} {status}")
    print(f"wrote {out / 'index.html'}")
    return 0


COMMANDS = [_add_evaluate, _add_validate_mirroring, _add_report]
