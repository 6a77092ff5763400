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
import logging
import math
import re
import signal
import sys
import threading
from pathlib import Path

from handover_drake import __version__
from handover_drake.apps.hardware_commands import HARDWARE_COMMAND_NAMES, HARDWARE_COMMANDS
from handover_drake.errors import HandoverError

# (name, add-arguments function) pairs, filled in below; order = order in --help.
COMMANDS: list = []


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors in one line (``handover-drake CMD: error: ...``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="handover-drake",
        description="Human-like robot-to-human object handovers on Drake "
        "(stable pose DS learned by stable GMR or SEDS, mirroring, moving targets, haptic "
        "release).",
        epilog="exit status: 0 success (or, for simulate, the outcome the scenario expects); "
        "1 bad input, one line on stderr; 2 a malformed command line; 3 simulate ran but the "
        "handover did not do what the scenario expects (the verdict FAILED); 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"handover-drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    parser.command_parsers = sub.choices
    return parser


class _Interrupt:
    """SIGINT seen during a command: the exception it raised may come back wrapped (a
    solver or a Drake system rethrows it as a RuntimeError), so the flag decides."""

    seen = False
    prefix = "handover-drake"  # the running command's, for a late interruption's message

    @classmethod
    def handler(cls, signum, frame):
        cls.seen = True
        raise KeyboardInterrupt


def _one_line(text: str) -> str:
    return re.sub(r"\s*\n\s*", " ", str(text)).strip()


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status. A Ctrl-C is reported as an interruption (status
    130) also when it lands while the command is being left: one held back while files were
    renamed into place is delivered as the command returns, past its own handlers."""
    _Interrupt.prefix = "handover-drake"
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print(f"{_Interrupt.prefix}: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.defaults = {a.dest: a.default for a in parser.command_parsers[args.command]._actions}
    prefix = _Interrupt.prefix = f"handover-drake {args.command}"
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, _Interrupt.handler) if in_main_thread else None
    _Interrupt.seen = False
    # Drake's INFO lines (e.g. "Meshcat listening ...") are not the command's output (a
    # filter, since importing pydrake later resets the logger's level).
    drake_log = logging.getLogger("drake")
    drake_log.addFilter(_drop_info)
    try:
        if getattr(args, "seed", None) is not None:  # every command's --seed alike
            _check_number("--seed", args.seed, minimum=0, integer=True)
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if _Interrupt.seen:  # whatever a Ctrl-C came back wrapped in
            print(f"{prefix}: interrupted", file=sys.stderr)
            return 130
        if not isinstance(exc, HandoverError | OSError):
            raise
        # lazy import: the command's stack, loaded when it runs (fast --help)
        from handover_drake.fileio import os_error_message

        message = exc if isinstance(exc, HandoverError) else os_error_message(exc)
        print(f"{prefix}: error: {_one_line(message)}", file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        drake_log.removeFilter(_drop_info)


def _drop_info(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.WARNING


# --- checks shared by the commands --------------------------------------------------------


def _command_line(args) -> str:
    return " ".join(["handover-drake", *args.argv])


def _auto_or_float(text: str):
    """An argparse type: the word ``auto`` or a number."""
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got {text!r}") from None


def _check_number(flag: str, value, *, minimum=None, maximum=None, integer=False,
                  strict_minimum=False, unit: str = ""):
    """Range-check a numeric flag like its YAML twin (finite, within bounds)."""
    if value is None:
        return value
    what = "an integer" if integer else "a number"
    bounds = []
    if minimum is not None:
        bounds.append(f"{'>' if strict_minimum else '>='} {minimum:g}")
    if maximum is not None:
        bounds.append(f"<= {maximum:g}")
    rule = f"{flag} must be {what}" + (f" of {unit}" if unit else "")
    if bounds:
        rule += " " + " and ".join(bounds)
    if not math.isfinite(value):
        raise HandoverError(f"{rule}; got {value}")
    if minimum is not None and (value <= minimum if strict_minimum else value < minimum):
        raise HandoverError(f"{rule}; got {value:g}")
    if maximum is not None and value > maximum:
        raise HandoverError(f"{rule}; got {value:g}")
    return value


def _given(args, parser_defaults: dict, *names) -> list[str]:
    """The flags among ``names`` (dest names) set to something other than their default."""
    return ["--" + n.replace("_", "-") for n in names
            if getattr(args, n, None) != parser_defaults.get(n)]


def _refuse_together(flag: str, others: list[str], why: str) -> None:
    if others:
        raise HandoverError(f"{flag} cannot be combined with {', '.join(others)}: {why}")


def _check_path_argument(flag: str, value):
    """An empty path (``--data ""``) would read the current folder: refuse it."""
    if value is not None and not str(value).strip():
        raise HandoverError(f"{flag} is empty; give a file or folder path")
    return value


def _check_model_argument(flag: str, value):
    """A ``--model`` path: exists, is a file, and is a model (checked by loading it)."""
    if value is None:
        return None
    _check_path_argument(flag, value)
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.ds import load_model

    load_model(value)
    return value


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
    p.add_argument("--n-components", type=_components, default="auto",
                   help="moving-target: Gaussians K, or 'auto' (default: validation)")
    p.add_argument("--max-test", type=int, default=None,
                   help="moving-target: evaluate at most this many test handovers")
    p.add_argument("--split", choices=("auto", "half-space", "random"), default="auto",
                   help="table1 with --data: train on the demonstrations starting in x̂ < 0 "
                   "and test on the rest (half-space), a seeded split of all (random), or "
                   "half-space when any demonstration starts in x̂ < 0, else random (auto, "
                   "the default; the summary says which)")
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
    _check_path_argument("--data", args.data)
    _check_model_argument("--model", args.model)
    _check_number("--n-train", args.n_train, minimum=1, integer=True)
    _check_number("--train-fraction", args.train_fraction, minimum=0, maximum=1,
                  strict_minimum=True)
    if args.n_components != "auto":
        _check_number("--n-components", args.n_components, minimum=1, integer=True)
    _check_number("--max-test", args.max_test, minimum=1, integer=True)
    moving_only = _given(args, defaults, "train_fraction", "n_components", "max_test")
    if args.experiment != "moving-target":
        _refuse_together(f"--experiment {args.experiment}", moving_only,
                         "those flags set the moving-target experiment")
    if args.experiment == "simulation":
        _refuse_together("--experiment simulation",
                         _given(args, defaults, "data", "format", "n_train", "split", "seed"),
                         "the simulation cases use the scenario presets, not demonstrations")
        # lazy import: the command's stack, loaded when it runs (fast --help)
        from handover_drake.scenario.simulate import check_pose_model

        check_pose_model(args.model)
    if args.experiment == "moving-target":
        _refuse_together("--experiment moving-target",
                         _given(args, defaults, "model", "format", "n_train", "split"),
                         "it trains its own models on the STL KTH handovers given by --data")
    if args.experiment == "table1" and args.data is None:
        _refuse_together("evaluate without --data", _given(args, defaults, "format", "n_train",
                                                           "split"),
                         "they choose how --data is read and split; the synthetic "
                         "demonstrations have a fixed split")
    out = Path(args.out)
    with output_folder(out, _command_line(args)) as stage:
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
            print(f"moving-target test on {summary['info']['n_test']} handovers "
                  f"(trained on {summary['info']['n_train']}):")
            for name, row in summary["methods"].items():
                print(f"  {name:34s} M1={row['M1']:.4f} M2={row['M2']:.4f} "
                      f"M3={row['M3']:.4f} gap={row['mean_aligned_position_gap_m'] * 100:.1f} cm")
            for name, row in summary["paired_vs_stable_ds"].items():
                print(f"  stable DS closer than {name}: in "
                      f"{row['fraction_reference_gap_smaller']:.0%} of the test handovers")
        else:
            # lazy import: the command's stack, loaded when it runs (fast --help)
            from handover_drake.ds import load_model
            from handover_drake.resources import default_model_path

            path = args.model or default_model_path()
            model = load_model(path)
            train, test, source, split = experiments.evaluation_demonstrations(
                args.data, args.format, seed=args.seed, n_train=args.n_train,
                split=args.split, with_info=True)
            experiments.check_model_dimension(model, path, train)
            summary = experiments.run_evaluation(
                model, train, test, stage, source=f"{source}; model {path}",
                figure5_skipped=None if split == "half-space" else
                "the split is random: no side of x̂ = 0 was left untrained")
            print(f"Table 1 on {source} with model {path}:")
            for name, row in summary["table1"].items():
                print(f"  {name:5s} ({row['n_trajectories']:3d}) M1={row['M1']:.4f} "
                      f"M2={row['M2']:.4f} M3={row['M3']:.4f}")
            if summary["figure5"]:
                for name, row in summary["figure5"].items():
                    print(f"  x̂>0, {name:13s} M1={row['M1']:.4f} M2={row['M2']:.4f} "
                          f"M3={row['M3']:.4f}")
            else:
                print("  Figure 5 (the untrained side x̂ > 0) skipped: "
                      f"{summary['figure5_skipped']}")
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
    _check_path_argument("--data-p", args.data_p)
    _check_path_argument("--data-pm", args.data_pm)
    if args.data_p is not None:
        _refuse_together("--data-p/--data-pm", _given(args, args.defaults, "synthetic",
                                                      "repetitions", "seed"),
                         "those flags make synthetic repetitions; the recordings are used as "
                         "they are")
        if args.format is None:
            raise HandoverError("--data-p/--data-pm need --format (kth, stl, robottasks, csv)")
    else:
        _refuse_together("synthetic repetitions", _given(args, args.defaults, "format"),
                         "--format reads --data-p/--data-pm")
        _check_number("--repetitions", args.repetitions, minimum=2, integer=True)
    out = Path(args.out)
    with output_folder(out, _command_line(args)) as stage:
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

    _check_model_argument("--model", args.model)
    _check_path_argument("--kth", args.kth)
    if args.kth is not None and not Path(args.kth).is_dir():
        raise HandoverError(f"--kth {args.kth} is not a folder; give the STL KTH handovers "
                            "folder (stl_kth_handovers/ or its learning_data/), or leave "
                            "--kth out to skip that section")
    _check_number("--max-test", args.max_test, minimum=1, integer=True)
    _check_number("--moving-splits", args.moving_splits, minimum=1, integer=True)
    out = Path(args.out)
    with output_folder(out, _command_line(args)) as stage:
        summary = build_report(stage, model_path=args.model, kth_path=args.kth, seed=args.seed,
                               max_test=args.max_test, moving_splits=args.moving_splits,
                               simulation=not args.no_simulation,
                               argv=["handover-drake", *args.argv])
    for name, status in summary["sections"].items():
        print(f"  {name:28s} {status}")
    print(f"wrote {out / 'index.html'}")
    return 0


COMMANDS += [_add_evaluate, _add_validate_mirroring, _add_report]


# --- train (section 2.2) ---------------------------------------------------------------


def _components(text: str):
    """``K`` as an int, or ``"auto"``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer or 'auto'; got {text!r}") from None


def _add_train(sub):
    p = sub.add_parser(
        "train",
        help="learn a globally stable DS (eq. 11) from ξ/V pairs or demonstrations",
    )
    p.add_argument("--data", default=None,
                   help=".npz with arrays X (ξ) and Y (V), a CSV of ξ then V columns, or "
                   "demonstrations with --format")
    p.add_argument("--out", default=None, help="model file to write (.npz)")
    p.add_argument("--components", default="auto",
                   help="number of Gaussians K, or 'auto' (default: validation on held-out "
                   "demonstrations)")
    p.add_argument("--method", choices=("sdp", "seds"), default="sdp",
                   help="sdp: stable GMR (EM + SDP gains, default); seds: SEDS (all "
                   "parameters, SNOPT/IPOPT)")
    p.add_argument("--solver", default=None,
                   help="Drake solver: Clarabel (default for sdp), SCS, CSDP (small "
                   "programs only); SNOPT (default for seds), IPOPT")
    p.add_argument("--half-space", action="store_true",
                   help="train on the half-space x̂ < 0 (the model is used with mirroring)")
    p.add_argument("--format", default=None,
                   choices=("xy", "kth", "stl", "robottasks", "lasa", "csv"),
                   help="xy (default for .npz and .csv): ξ/V pairs; otherwise a "
                   "demonstration format")
    p.add_argument("--epsilon", type=_auto_or_float, default="auto",
                   help="stability margin in 1/s: AᵀP + PA ⪯ -2εP, or 'auto' (default: "
                   "validation)")
    p.add_argument("--metric", choices=("auto", "identity", "learned"), default="auto",
                   help="Lyapunov metric P: identity, learned from the data, or auto")
    p.add_argument("--gating", choices=("auto", "joint", "state", "direction"), default="auto",
                   help="responsibilities from EM on [ξ; V] (joint), on ξ (state), on ξ with "
                   "motion directions (direction), or auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default=None, help="a named recipe, e.g. 'default'")
    p.set_defaults(run=_run_train)


def _run_train(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.train import summary_file, train_model, train_preset_model

    defaults = args.defaults
    if args.preset is not None:
        _refuse_together("--preset", _given(args, defaults, "data", "format", "components",
                                            "method", "solver", "half_space", "epsilon",
                                            "metric", "gating"),
                         "a preset fixes its data and settings; drop them or drop --preset")
        if args.out is None:
            raise HandoverError("--preset needs --out MODEL (e.g. handover_drake/resources/"
                                "default_model.npz)")
        model, report, summary = train_preset_model(args.preset, args.out, seed=args.seed,
                                                    command=_command_line(args))
        rmse = "".join(f", {k.replace('_', ' ')} {report[k]:.4g}"
                       for k in ("train_rmse", "test_rmse")
                       if isinstance(report, dict) and isinstance(report.get(k), float))
        print(f"trained preset {args.preset!r}: {model.dim}-D, K = {model.n_components}, "
              f"objective {summary['objective']:.6g}{rmse}, margin "
              f"{summary['stability_margin']:.4g}, solve time "
              f"{(summary['solve_time'] or 0) * 1e3:.1f} ms")
        print(f"wrote {Path(args.out)} and {summary_file(args.out)}")
        return 0
    if args.data is None or args.out is None:
        raise HandoverError("train needs --data FILE and --out MODEL (or --preset NAME)")
    _check_path_argument("--data", args.data)
    if args.epsilon != "auto":
        _check_number("--epsilon", args.epsilon, minimum=0, strict_minimum=True)
    out = Path(args.out)
    if out.suffix.lower() not in (".npz", ".mat"):
        raise HandoverError(f"--out must name a model file (.npz, or .mat for the SEDS "
                            f"toolbox layout); got {out}")
    components = args.components
    if components != "auto":
        try:
            components = int(components)
        except ValueError:
            raise HandoverError(
                f"--components must be an integer or 'auto'; got {args.components!r}") from None
    model, summary = train_model(
        args.data, args.out, format=args.format, components=components, method=args.method,
        solver=args.solver, half_space=args.half_space, epsilon=args.epsilon,
        metric=args.metric, gating=args.gating, seed=args.seed, command=_command_line(args))
    info = model.info
    print(f"trained {model.dim}-D model, K = {model.n_components}, {info['method_name']} "
          f"({info['solver']}), {info['metric']} metric, {info['gating']} gating, "
          f"{summary['n_train']} samples")
    print(f"  objective (eq. 11) {info['objective']:.6g}, train velocity RMSE "
          f"{summary['train_rmse']:.4g}"
          + (f", test RMSE {summary['test_rmse']:.4g}" if summary.get("test_rmse") else ""))
    print(f"  stability margin (in the metric P) {model.stability_margin():.4g} (≤ -ε = "
          f"{-info['epsilon']:.3g}); solve time {info['solve_time'] * 1e3:.1f} ms "
          f"(set-up {info['setup_time'] * 1e3:.1f} ms, total {info['total_time']:.2f} s)")
    print(f"wrote {out} and {summary_file(out)}")
    return 0


def _add_convert(sub):
    p = sub.add_parser(
        "convert",
        help="convert a model between this package's .npz and the SEDS MATLAB toolbox .mat",
    )
    p.add_argument("input", metavar="IN", help="model to read (.npz or SEDS toolbox .mat)")
    p.add_argument("output", metavar="OUT", help="model to write (.npz or .mat)")
    p.add_argument("--frame", choices=("target", "world"), default="target",
                   help="a .mat with att (the target): keep the state ξ = x - att (target, "
                   "the default, as this package's models) or move the model into x "
                   "(world: predict(x) equals the toolbox's GMR(x - att))")
    p.set_defaults(run=_run_convert)


def _run_convert(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.ds import load_model
    from handover_drake.ds.model_io import check_model_file, save_any_model
    from handover_drake.ds.seds_mat import import_seds_mat
    from handover_drake.fileio import staged_files, write_json

    src, dst = Path(args.input), Path(args.output)
    for flag, path in (("IN", src), ("OUT", dst)):
        if path.suffix.lower() not in (".npz", ".mat"):
            raise HandoverError(f"{flag} {path} must be a .npz or a .mat model file")
    if dst.exists() and dst.resolve() == src.resolve():
        raise HandoverError(f"IN and OUT are the same file {src}; give another OUT")
    check_model_file(src)
    if src.suffix.lower() == ".mat":
        model = import_seds_mat(src, frame=args.frame)
    else:
        _refuse_together("an .npz IN", _given(args, args.defaults, "frame"),
                         "--frame applies to a toolbox .mat with att")
        model = load_model(src)
    summary_path = dst.with_suffix(".json")
    summary = {
        "input": str(src), "output": str(dst), "dim": model.dim,
        "n_components": model.n_components, "stability_margin": model.stability_margin(),
        "target": model.info.get("target"), "frame": args.frame,
        "dropped_components": model.info.get("dropped_components", []),
        "notes": model.info.get("notes", []), "command": _command_line(args),
    }
    with staged_files(dst, summary_path) as (model_tmp, summary_tmp):
        save_any_model(model, model_tmp, like=dst)
        write_json(summary_tmp, summary)
    for note in summary["notes"]:
        print(f"note: {note}")
    print(f"converted {src} to {dst}: {model.dim}-D, K = {model.n_components}, stability "
          f"margin {summary['stability_margin']:.4g}")
    print(f"wrote {dst} and {summary_path}")
    return 0


COMMANDS += [_add_train, _add_convert]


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
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.fileio import output_folder, write_json
    from handover_drake.scenario.config import load_scenario
    from handover_drake.scenario.preflight import preflight
    from handover_drake.scenario.simulate import check_pose_model, describe_run, simulate

    scenario = load_scenario(args.scenario)
    preflight(scenario)
    _check_number("--duration", args.duration, minimum=0, strict_minimum=True, unit="seconds")
    model = check_pose_model(_check_model_argument("--model", args.model))
    out = Path(args.out)
    with output_folder(out, _command_line(args)) as stage:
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
        names = {"log": "log.npz"}
        if args.html:
            names["replay"] = "replay.html"
        if args.plots:
            # lazy import: the command's stack, loaded when it runs (fast --help)
            from handover_drake.scenario.plots import write_plots

            names.update({k: Path(v).name for k, v in write_plots(result, stage).items()})
        summary = result.summary()
        summary["files"] = {k: str(out / v) for k, v in names.items()}
        summary["command"] = _command_line(args)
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
    _check_number("--depth", args.depth, minimum=0, integer=True)
    _check_model_argument("--model", args.model)
    listing = out.with_suffix(".json")  # beside the SVG, never a shared summary.json
    with staged_files(out, listing) as (svg_tmp, json_tmp):
        diagram = build_handover(scenario, args.model).diagram
        write_text(svg_tmp, diagram_to_svg(diagram, max_depth=args.depth,
                                           with_loggers=args.with_loggers))
        names = sorted(s.get_name() for s in all_systems(diagram))
        write_json(json_tmp, {"scenario": scenario.name, "svg": str(out), "systems": names})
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
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.sweep import run_sweep

    _check_path_argument("--out", args.out)
    _check_model_argument("--model", args.model)
    if args.dask_scheduler is not None:
        _refuse_together("--dask-scheduler", _given(args, args.defaults, "jobs"),
                         "the Dask cluster sets the parallelism")
    result = run_sweep(
        args.scenario, args.episodes, jobs=args.jobs, seed=args.seed, out=args.out,
        dask_scheduler=args.dask_scheduler, randomize=not args.no_randomize,
        episode=args.episode, model=args.model,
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
    print(f"wrote {result.csv_path} and {result.out / 'summary.json'}")
    return 0


COMMANDS.append(_add_sweep)
COMMANDS.extend(HARDWARE_COMMANDS)

# --help lists the commands in the order of the work: learn, simulate, evaluate, scale out.
_HELP_ORDER = ("train", "convert", "simulate", "diagram", "evaluate", "validate-mirroring",
               "sweep", "report", *HARDWARE_COMMAND_NAMES)
COMMANDS.sort(
    key=lambda add: _HELP_ORDER.index(add.__name__.removeprefix("_add_").replace("_", "-"))
)


if __name__ == "__main__":
    sys.exit(main())
