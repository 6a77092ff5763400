"""The comparison command: ``compare`` (the paper's giver policy against its rivals on the same
scenes, with a fault sweep per policy; :mod:`handover_drake.apps.compare`)."""

from __future__ import annotations

from pathlib import Path

from handover_drake.cli.arguments import check_number, check_path_argument, command_line
from handover_drake.errors import HandoverError

#: Shown by --help without importing the application (its constants are the truth;
#: tests/test_compare.py holds the two together).
EPISODES_HELP_DEFAULT = 200
RECEIVERS_HELP_DEFAULT = 10


def _add_compare(sub):
    p = sub.add_parser(
        "compare",
        help="the paper's giver policy against its rivals on the same scenes (the three "
        "target cases, replayed KTH receivers, pose changes) and a fault sweep per policy",
    )
    p.add_argument("--out", default="out/compare",
                   help="output folder (summary.json, table.md/.csv, paths.png, speeds.png)")
    p.add_argument("--episodes", type=int, default=None,
                   help="fault-sweep episodes per policy, the same draws for each (default "
                   f"{EPISODES_HELP_DEFAULT})")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--policies", nargs="+", default=None, metavar="POLICY",
                   help="the policies compared (default: all: pose_ds dmp min_jerk_predicted "
                   "linear_ds); pose_ds, the reference of the paired tests, must be one")
    p.add_argument("--receivers", type=int, default=None,
                   help="STL KTH receivers replayed besides the shipped sample, one per "
                   f"participant pair (default {RECEIVERS_HELP_DEFAULT}; 0: the sample only)")
    p.add_argument("--scenes", nargs="+", default=None, metavar="SCENE",
                   help="the scene presets run (default: all: moving mixed fixed replay_human "
                   "pose_changes)")
    p.add_argument("--duration", type=float, default=None,
                   help="override every scene's simulated time (and the sweep episodes', "
                   "unless --sweep-duration), s")
    p.add_argument("--sweep-duration", type=float, default=None,
                   help="override the sweep episodes' simulated time, s")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the fault sweep's draws (default 0)")
    p.add_argument("--sweep-scenario", default="moving",
                   help="preset name or YAML file of the fault sweep (default moving)")
    p.add_argument("--kth", default=None,
                   help="STL KTH handovers folder of the replayed receivers; default: the "
                   "repository's data/stl_kth_handovers")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="also write the compact, stamped results the docs render (e.g. "
                   "docs/results/comparison.json)")
    p.set_defaults(run=_run_compare)


def _check_json_argument(value):
    if value is None:
        return None
    check_path_argument("--json", value)
    path = Path(value)
    if path.suffix.lower() != ".json":
        raise HandoverError(f"--json must name a .json file; got {value}")
    if path.is_dir():
        raise HandoverError(f"--json {value} is a folder; give a file name")
    if path.parent.exists() and not path.parent.is_dir():
        raise HandoverError(f"--json {value}: {path.parent} is a file, not a folder")
    return path


def _run_compare(args):
    # lazy import: matplotlib is slow to import and only figures need it
    import matplotlib

    matplotlib.use("Agg")
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.apps import compare
    from handover_drake.fileio import check_output_folder, output_folder, write_json
    from handover_drake.policies import POLICY_NAMES
    from handover_drake.scenario.config import load_scenario

    policies = compare.check_policies(args.policies or POLICY_NAMES)
    presets = compare.check_scene_presets(args.scenes or compare.SCENE_PRESETS)
    episodes = compare.DEFAULT_EPISODES if args.episodes is None else args.episodes
    receivers = compare.DEFAULT_RECEIVERS if args.receivers is None else args.receivers
    check_number("--episodes", episodes, minimum=1, integer=True)
    check_number("--jobs", args.jobs, minimum=1, integer=True)
    check_number("--receivers", receivers, minimum=0, integer=True)
    check_number("--seed", args.seed, minimum=0, integer=True)
    for flag in ("duration", "sweep_duration"):
        check_number("--" + flag.replace("_", "-"), getattr(args, flag), minimum=0,
                     strict_minimum=True, unit="seconds")
    check_path_argument("--kth", args.kth)
    if args.kth is not None and not Path(args.kth).is_dir():
        raise HandoverError(f"--kth {args.kth} is not a folder; give the STL KTH handovers "
                            "folder (stl_kth_handovers/ or its learning_data/)")
    json_path = _check_json_argument(args.json)
    load_scenario(args.sweep_scenario)  # an unknown preset or a bad file fails before any run
    out = Path(args.out)
    check_output_folder(out)
    with output_folder(out, command_line(args)) as stage:
        summary = compare.run_comparison(
            stage, policies, episodes=episodes, jobs=args.jobs, receivers=receivers,
            presets=presets, duration=args.duration, seed=args.seed, stl=args.kth,
            sweep_scenario=args.sweep_scenario, sweep_duration=args.sweep_duration)
    print("\n".join(_describe(summary)))
    written = [out / name for name in summary["files"].values()]
    if json_path is not None:
        write_json(json_path, compare.results_json(summary))
        written.append(json_path)
    print(f"wrote {out / 'summary.json'}, " + ", ".join(str(p) for p in written))
    return 0


def _describe(summary: dict) -> list[str]:
    """The comparison in a few lines: per policy its hand-overs and failures, the time."""
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.evaluation.statistics import format_rate

    lines = [f"compared {len(summary['settings']['policies'])} giver policies on "
             f"{len(summary['settings']['scenes'])} scenes and "
             f"{summary['settings']['sweep']['episodes']} sweep episodes each"]
    for policy, entry in summary["policies"].items():
        rate = entry["scenes"]["handover_rate"]
        text = f"  {policy:19s} scenes {format_rate(rate['count'], rate['of'])}"
        sweep = entry.get("sweep")
        if sweep:
            coop = sweep["handover_rate"]
            text += f"; sweep (receiver cooperating) {format_rate(coop['count'], coop['of'])}"
        lines.append(text)
        lines += [f"    not handed over in {f['scene']}: {f['reason']}"
                  for f in entry["failures"]]
    t = summary["timing"]
    lines.append(f"  {t['runs']} scene runs and {t['sweep_episodes']} sweep episodes in "
                 f"{t['wall_s']} s")
    return lines


COMMANDS = [_add_compare]
