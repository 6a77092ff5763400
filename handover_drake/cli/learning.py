"""The learning commands (section 2.2): ``train`` and ``convert``."""

from __future__ import annotations

from pathlib import Path

from handover_drake.apps.log_commands import add_topic_options, topic_options
from handover_drake.cli.arguments import (
    auto_or_float,
    check_number,
    check_path_argument,
    command_line,
    given,
    refuse_together,
)
from handover_drake.errors import HandoverError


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
                   choices=("xy", "kth", "stl", "robottasks", "lasa", "csv", "vicon", "mcap"),
                   help="xy (default for .npz and .csv): ξ/V pairs; otherwise a "
                   "demonstration format")
    p.add_argument("--epsilon", type=auto_or_float, default="auto",
                   help="stability margin in 1/s: AᵀP + PA ⪯ -2εP, or 'auto' (default: "
                   "validation)")
    p.add_argument("--metric", choices=("auto", "identity", "learned"), default="auto",
                   help="Lyapunov metric P: identity, learned from the data, or auto")
    p.add_argument("--gating", choices=("auto", "joint", "state", "direction"), default="auto",
                   help="responsibilities from EM on [ξ; V] (joint), on ξ (state), on ξ with "
                   "motion directions (direction), or auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default=None, help="a named recipe, e.g. 'default'")
    add_topic_options(p)
    p.set_defaults(run=_run_train)


def _run_train(args):
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps.train import summary_file, train_model, train_preset_model

    defaults = args.defaults
    if args.preset is not None:
        refuse_together("--preset", given(args, defaults, "data", "format", "components",
                                            "method", "solver", "half_space", "epsilon",
                                            "metric", "gating", "topic", "receiver_topic",
                                            "target_topic"),
                         "a preset fixes its data and settings; drop them or drop --preset")
        if args.out is None:
            raise HandoverError("--preset needs --out MODEL (e.g. handover_drake/resources/"
                                "default_model.npz)")
        model, report, summary = train_preset_model(args.preset, args.out, seed=args.seed,
                                                    command=command_line(args))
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
    check_path_argument("--data", args.data)
    if args.epsilon != "auto":
        check_number("--epsilon", args.epsilon, minimum=0, strict_minimum=True)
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
        metric=args.metric, gating=args.gating, seed=args.seed, command=command_line(args),
        loader_options=topic_options(args, args.format or "xy"))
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
        refuse_together("an .npz IN", given(args, args.defaults, "frame"),
                         "--frame applies to a toolbox .mat with att")
        model = load_model(src)
    summary_path = dst.with_suffix(".json")
    summary = {
        "input": str(src), "output": str(dst), "dim": model.dim,
        "n_components": model.n_components, "stability_margin": model.stability_margin(),
        "target": model.info.get("target"), "frame": args.frame,
        "dropped_components": model.info.get("dropped_components", []),
        "notes": model.info.get("notes", []), "command": command_line(args),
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


COMMANDS = [_add_train, _add_convert]
