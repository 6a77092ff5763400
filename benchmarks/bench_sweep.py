"""Sweep throughput (1 vs 2 processes) and the outcome figures of a fault sweep.

    .venv/bin/python benchmarks/bench_sweep.py                 # the full benchmark
    .venv/bin/python benchmarks/bench_sweep.py --fault-episodes 20 --repeats 1   # quicker

Prints two tables:

1. episodes per second of ``run_sweep`` with 1 and with 2 jobs (the same randomised
   episodes, fault-free, on the real contact simulation), the median over ``--repeats``
   runs, and the 2-job/1-job ratio measured in the same run (the baseline);
2. a ``--fault-episodes`` sweep (default 200) with every fault kind drawn at random:
   successes, drops (all, and by the giver), kept objects, early releases, errors,
   the release-time median, and the same split by fault kind.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from handover_drake.apps.sweep import FAULT_KINDS, Randomization, run_sweep
from handover_drake.evaluation.statistics import format_rate
from handover_drake.scenario.config import load_scenario


def throughput(scenario, episodes: int, jobs: int, seed: int, root: Path, episode: str) -> float:
    out = Path(tempfile.mkdtemp(prefix=f"bench_j{jobs}_", dir=root))
    result = run_sweep(scenario, episodes, jobs=jobs, seed=seed, out=out, episode=episode,
                       randomize=Randomization(faults=("none",)), progress=False)
    return float(result.summary["episodes_per_second"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="moving")
    parser.add_argument("--throughput-episodes", type=int, default=6,
                        help="episodes per throughput run (default 6)")
    parser.add_argument("--repeats", type=int, default=3, help="throughput runs per job count")
    parser.add_argument("--fault-episodes", type=int, default=200,
                        help="episodes of the fault sweep (0 = skip it)")
    parser.add_argument("--fault-jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episode", choices=("simulate", "kinematic"), default="simulate")
    parser.add_argument("--out", default=None, help="keep the fault sweep's folder here")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = parser.parse_args()

    scenario = load_scenario(args.scenario)
    root = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    rates: dict[int, list[float]] = {1: [], 2: []}
    ratios = []
    for r in range(args.repeats):
        for jobs in (1, 2):
            rates[jobs].append(throughput(scenario, args.throughput_episodes, jobs,
                                          args.seed + r, root, args.episode))
        ratios.append(rates[2][-1] / rates[1][-1])
    print(f"\nSweep throughput, scenario {scenario.name!r} ({args.episode}), "
          f"{args.throughput_episodes} episodes per run, {args.repeats} runs")
    print(f"{'jobs':>6} {'episodes/s (median)':>20} {'runs':>28}")
    for jobs in (1, 2):
        runs = " ".join(f"{x:.3f}" for x in rates[jobs])
        print(f"{jobs:>6} {statistics.median(rates[jobs]):>20.3f} {runs:>28}")
    print(f"{'2 / 1':>6} {statistics.median(ratios):>20.2f}   (same-run ratio, median)")

    figures = {"scenario": scenario.name, "episode": args.episode,
               "throughput_episodes": args.throughput_episodes, "repeats": args.repeats,
               "episodes_per_second": {str(j): statistics.median(rates[j]) for j in (1, 2)},
               "ratio_2_over_1": statistics.median(ratios), "fault_sweep": None}
    if args.fault_episodes >= 1:
        figures["fault_sweep"] = fault_sweep(scenario, args, root)
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, figures)
        print(f"wrote {args.json}")


def fault_sweep(scenario, args, root: Path) -> dict:
    """The ``--fault-episodes`` sweep with every fault kind drawn; prints its tables and
    returns its summary's rates, release times and per-fault rates."""
    out = Path(args.out) if args.out else root / "fault_sweep"
    result = run_sweep(scenario, args.fault_episodes, jobs=args.fault_jobs, seed=args.seed,
                       out=out, episode=args.episode,
                       randomize=Randomization(faults=FAULT_KINDS))
    s = result.summary
    print(f"\nFault sweep: {s['episodes']} episodes, {args.fault_jobs} jobs, "
          f"{s['episodes_per_second']} episodes/s ({out})")
    rel = s["release_time_s"]
    print(f"  success {s['success_count']} ({100 * (s['success_rate'] or 0):.1f}%), "
          f"dropped {s['drop_count']} (by the giver {s['giver_drop_count']}), kept "
          f"{s['outcomes']['kept']}, released early {s['released_early_count']}, "
          f"incomplete {s['outcomes']['incomplete']}, errors {s['error_count']}; release "
          f"time median {rel['median'] if rel else float('nan'):.3f} s")
    print("  rates with 95 % Wilson intervals (summary.json 'rates'):")
    for name in ("handed_over", "kept", "dropped", "dropped_by_giver", "dropped_by_receiver",
                 "released_early", "error"):
        r = s["rates"][name]
        print(f"    {name:20s} {format_rate(r['count'], r['of'])}")
    outcomes = ("handed_over", "kept", "dropped_by_giver", "dropped_by_receiver",
                "released_early", "incomplete", "error")
    print(f"{'fault':30s}" + "".join(f"{o[:16]:>28}" for o in outcomes))
    for fault, d in s["by_fault"].items():
        cells = []
        for o in outcomes:
            r = d["rates"][o]
            lo, hi = r["ci95"]
            cells.append(f"{r['count']:>4}/{r['of']:<4}[{100 * lo:5.1f},{100 * hi:5.1f}]%")
        print(f"{fault:30s}" + "".join(f"{c:>28}" for c in cells))
    return {"episodes": s["episodes"], "jobs": args.fault_jobs,
            "episodes_per_second": s["episodes_per_second"], "rates": s["rates"],
            "cooperative": s.get("cooperative"), "release_time_s": s["release_time_s"],
            "by_fault": {f: d["rates"] for f, d in s["by_fault"].items()}}


if __name__ == "__main__":
    main()
