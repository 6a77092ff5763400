"""Run every benchmark in turn and print their tables (``make bench``).

    .venv/bin/python benchmarks/run_all.py            # the full set (about 5 min on 2 cores)
    .venv/bin/python benchmarks/run_all.py --quick    # smaller repeats, a 40-episode fault sweep

Each benchmark runs in its own process, one after the other, so that none of them
competes with another for the two cores; every figure a benchmark prints is a median
over repeats, with the baseline it is compared with measured in the same run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: (script, full arguments, quick arguments)
BENCHMARKS = (
    ("bench_learning.py", [], ["--quick", "--repeats", "3"]),
    ("bench_scaling.py", ["--json", "out/bench_scaling.json"], ["--quick"]),
    ("bench_moving.py", [], ["--seeds", "0"]),
    ("bench_lasa.py", [], ["--configs", "default"]),
    ("bench_simulation.py", ["--repeats", "3"], ["--repeats", "2"]),
    ("bench_sweep.py", [], ["--repeats", "1", "--throughput-episodes", "4",
                            "--fault-episodes", "40"]),
    ("bench_hardware.py", ["--repeats", "3"], ["--repeats", "1"]),
    ("bench_mcap.py", ["--repeats", "3"], ["--repeats", "1"]),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller, faster runs")
    parser.add_argument("--only", choices=[b[0].removesuffix(".py") for b in BENCHMARKS],
                        action="append", help="run just this one (repeatable)")
    args = parser.parse_args(argv)
    failed = []
    for script, full, quick in BENCHMARKS:
        name = script.removesuffix(".py")
        if args.only and name not in args.only:
            continue
        cmd = [sys.executable, str(HERE / script), *(quick if args.quick else full)]
        print(f"\n=== {name}: {' '.join(cmd[1:])}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call(cmd)
        print(f"=== {name}: exit {rc}, {time.perf_counter() - t0:.0f} s", flush=True)
        if rc:
            failed.append(name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
