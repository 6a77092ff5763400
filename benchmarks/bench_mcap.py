"""What writing ``run.mcap`` costs a ``simulate`` run: the MCAP write time against the
simulation's wall time, median of a few runs (target: at most 10 %).

Each repeat simulates the scenario (as ``handover-drake simulate --no-html`` does: the
simulation, then ``log.npz``) and writes its MCAP log with
:func:`handover_drake.scenario.recording.write_run_mcap`; the write is timed three times on
the same result and its median taken. Printed: per repeat the simulation's wall time, the
``log.npz`` and MCAP write times, the file size and message count; then the medians and the
MCAP write as a fraction of the simulation. ``--json FILE`` writes the figures with the
commit, date, CPU model, core count and load average (1, 5, 15 min at the start and the end).

    .venv/bin/python benchmarks/bench_mcap.py [--repeats 3] [--scenario moving] [--json FILE]
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from handover_drake.provenance import cpu_model, git

TARGET_FRACTION = 0.10


def one_run(scenario: str, folder: Path) -> dict:
    from handover_drake.logs import topics
    from handover_drake.scenario.recording import write_run_mcap
    from handover_drake.scenario.simulate import simulate

    t0 = time.perf_counter()
    result = simulate(scenario)
    simulate_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    result.save_log(folder / "log.npz")
    npz_s = time.perf_counter() - t0
    writes = []
    for _ in range(3):
        t0 = time.perf_counter()
        write_run_mcap(result, folder / "run.mcap")
        writes.append(time.perf_counter() - t0)
    info = topics(folder / "run.mcap")
    return {"simulate_wall_s": simulate_s, "simulated_s": result.timing["simulated_s"],
            "npz_write_s": npz_s, "mcap_write_s": statistics.median(writes),
            "mcap_bytes": (folder / "run.mcap").stat().st_size,
            "messages": sum(i.count for i in info.values()), "topics": len(info)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default="moving")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)
    load_start = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            row = one_run(args.scenario, Path(tmp))
            rows.append(row)
            print(f"run {k + 1}: simulate {row['simulate_wall_s']:.2f} s wall for "
                  f"{row['simulated_s']} s simulated; log.npz {1e3 * row['npz_write_s']:.0f} ms; "
                  f"run.mcap {1e3 * row['mcap_write_s']:.0f} ms ({row['mcap_bytes'] / 1e6:.2f} "
                  f"MB, {row['messages']} messages on {row['topics']} topics)", flush=True)
    load_end = os.getloadavg()
    sim = statistics.median(r["simulate_wall_s"] for r in rows)
    mcap = statistics.median(r["mcap_write_s"] for r in rows)
    fraction = mcap / sim
    print(f"median: simulate {sim:.2f} s, MCAP write {1e3 * mcap:.0f} ms = {100 * fraction:.1f} % "
          f"of the simulation (target at most {100 * TARGET_FRACTION:.0f} %)")
    print(f"load average (1, 5, 15 min; {os.cpu_count()} cores): start "
          f"{', '.join(f'{v:.2f}' for v in load_start)}, end "
          f"{', '.join(f'{v:.2f}' for v in load_end)}")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "benchmark": "bench_mcap",
            "commit": git(Path(__file__).parent, "rev-parse", "--short", "HEAD") or "unknown",
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "cpu_model": cpu_model(), "cores": os.cpu_count(),
            "load_average_start": load_start, "load_average_end": load_end,
            "scenario": args.scenario, "repeats": rows, "median_simulate_wall_s": sim,
            "median_mcap_write_s": mcap, "mcap_fraction_of_simulate": fraction,
            "target_fraction": TARGET_FRACTION}, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0 if fraction <= TARGET_FRACTION else 1


if __name__ == "__main__":
    sys.exit(main())
