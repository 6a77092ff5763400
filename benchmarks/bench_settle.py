"""Sweep episodes ended once physically settled, against the same episodes run to their end.

Every randomised episode of the fault sweep (every fault kind, as ``handover-drake sweep``
draws them) is simulated twice in this process, in a shuffled order: as the sweep runs
it without the settled monitor (``simulate``'s policy-timed early stop only) and with
:class:`handover_drake.scenario.settle.SettledMonitor`. Printed per episode: the fault,
both outcomes, both simulated durations and which settled condition ended it; then the
episodes per CPU second of each (build, simulation and outcome included) and whether
every outcome is the same.

    .venv/bin/python benchmarks/bench_settle.py [--episodes 24] [--seed 0] [--json FILE]
    .venv/bin/python benchmarks/bench_settle.py --indices 41 95 146   # chosen episodes
"""

from __future__ import annotations

import argparse
import logging
import random
import sys
import time


def run(scenario, inputs, settle: bool):
    from handover_drake.apps.sweep import apply_inputs, episode_row
    from handover_drake.scenario.simulate import simulate

    c0 = time.process_time()
    result = simulate(apply_inputs(scenario, inputs), stop_when_settled=settle)
    cpu = time.process_time() - c0
    row = episode_row(result)
    return {"outcome": row["outcome"], "simulated_s": result.timing["simulated_s"],
            "settled": result.timing.get("settled"), "cpu_s": cpu,
            "release_time": row["release_time"], "fault": inputs.get("fault")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=24)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenario", default="moving")
    parser.add_argument("--first", type=int, default=0, help="index of the first episode")
    parser.add_argument("--indices", type=int, nargs="*",
                        help="these episodes instead (e.g. the drops of a sweep)")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args(argv)

    from handover_drake.apps.sweep import Randomization, episode_inputs
    from handover_drake.ds.gmr import one_blas_thread
    from handover_drake.scenario.config import load_scenario

    logging.getLogger("drake").setLevel(logging.ERROR)
    scenario = load_scenario(args.scenario)
    randomize = Randomization()
    rng = random.Random(args.seed)
    rows = []
    with one_blas_thread():
        indices = args.indices or range(args.first, args.first + args.episodes)
        for i in indices:
            inputs = episode_inputs(randomize, args.seed, i)
            order = [False, True]
            rng.shuffle(order)
            pair = {settle: run(scenario, inputs, settle) for settle in order}
            a, b = pair[False], pair[True]
            rows.append({"episode": i, "fault": a["fault"], "to_end": a, "settled": b,
                         "same_outcome": a["outcome"] == b["outcome"]})
            print(f"episode {i:3d} {a['fault']:<28} {a['outcome']:<20} / {b['outcome']:<20}"
                  f" {a['simulated_s']:5.2f} s / {b['simulated_s']:5.2f} s "
                  f"({b['settled'] or 'not settled'})", flush=True)
    cpu_a = sum(r["to_end"]["cpu_s"] for r in rows)
    cpu_b = sum(r["settled"]["cpu_s"] for r in rows)
    same = all(r["same_outcome"] for r in rows)
    print(f"{len(rows)} episodes: {len(rows) / cpu_a:.3f} episodes per CPU second without the "
          f"monitor, {len(rows) / cpu_b:.3f} with it (ratio {cpu_a / cpu_b:.2f}); simulated "
          f"{sum(r['to_end']['simulated_s'] for r in rows):.1f} s / "
          f"{sum(r['settled']['simulated_s'] for r in rows):.1f} s; "
          f"{'every outcome the same' if same else 'OUTCOMES DIFFER'}")
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, {"episodes": rows, "same_outcomes": same,
                               "episodes_per_cpu_s": {"to_end": len(rows) / cpu_a,
                                                      "settled": len(rows) / cpu_b}})
        print(f"wrote {args.json}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
