"""The hardware controller's timing over full mock handovers.

    .venv/bin/python benchmarks/bench_hardware.py [--repeats N] [--skip-udpm]

1. Three processes on ``udpm://...?ttl=0`` (mock robot, mock mocap, ``handover-drake
   hardware``), as a real set-up runs: the controller's status-to-command latency (from the
   status's arrival in the controller process to its command's publication) and its update
   time per cycle, from the controller's ``summary.json``.
2. The same controller in one process with the mock robot over ``memq://`` (lockstep): the
   controller's update time per cycle without the other processes competing for the cores.

Targets (issue 14): latency median < 1 ms and p99 < 3 ms at 200 Hz; update time per cycle
within the 5 ms command period. Each figure is the median over the repeats of the run's
median (or 99th percentile).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET_MS = 5.0


def udpm_run(port: int) -> dict:
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    exe = [sys.executable, "-m", "handover_drake.cli"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with tempfile.TemporaryDirectory() as tmp:
        robot = subprocess.Popen([*exe, "mock-robot", "--lcm-url", url, "--out", f"{tmp}/r"],
                                 env=env, stdout=subprocess.DEVNULL)
        mocap = subprocess.Popen([*exe, "mock-mocap", "--lcm-url", url], env=env,
                                 stdout=subprocess.DEVNULL)
        try:
            subprocess.run([*exe, "hardware", "--lcm-url", url, "--out", f"{tmp}/h",
                            "--duration", "30", "--max-status-age", "0.5"],
                           env=env, stdout=subprocess.DEVNULL, check=True, timeout=300)
            robot.send_signal(signal.SIGINT)
            robot.wait(60)
            hw = json.loads(Path(f"{tmp}/h/summary.json").read_text())
            outcome = json.loads(Path(f"{tmp}/r/summary.json").read_text())["outcome"]
        finally:
            for p in (robot, mocap):
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
                    p.wait(30)
    print(f"  udpm run: ended {hw['ended']} at {hw['time_s']:.2f} s robot time, events "
          f"{ {k: v for k, v in hw['events'].items() if v is not None} }, handed over "
          f"{outcome['success']}; status and mocap samples {hw['safety']['counts']}, fault "
          f"{hw['safety']['fault']}", flush=True)
    return {"latency": hw["status_to_command_latency"], "cycle": hw["cycle_time"],
            "ended": hw["ended"], "success": outcome["success"], "time_s": hw["time_s"]}


def memq_run() -> dict:
    from handover_drake.hardware.inprocess import start_in_process
    from handover_drake.hardware.station import latency_summary
    from handover_drake.scenario import load_scenario

    run = start_in_process(load_scenario("replay_human"))
    t0 = time.perf_counter()
    run.advance_to(5.0)
    wall = time.perf_counter() - t0
    return {"cycle": latency_summary(run.loop.cycle_times), "success": run.outcome()["success"],
            "wall_s": wall}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-udpm", action="store_true")
    args = parser.parse_args(argv)
    rows = []
    if not args.skip_udpm:
        runs = [udpm_run(7790 + i) for i in range(args.repeats)]
        lat_med = np.median([r["latency"]["median_ms"] for r in runs])
        lat_p99 = np.median([r["latency"]["p99_ms"] for r in runs])
        cyc_med = np.median([r["cycle"]["median_ms"] for r in runs])
        cyc_p99 = np.median([r["cycle"]["p99_ms"] for r in runs])
        ok = sum(r["success"] for r in runs)
        print(f"udpm, 3 processes, {args.repeats} handovers ({ok} handed over, judged from the "
              f"mock robot; {np.median([r['time_s'] for r in runs]):.1f} s robot time each)")
        rows.append(("status-to-command latency, udpm", lat_med, lat_p99, "median < 1, p99 < 3"))
        rows.append(("controller update per cycle, udpm", cyc_med, cyc_p99,
                     f"< {BUDGET_MS:g} (budget)"))
    runs = [memq_run() for _ in range(args.repeats)]
    rows.append(("controller update per cycle, memq (one process)",
                 np.median([r["cycle"]["median_ms"] for r in runs]),
                 np.median([r["cycle"]["p99_ms"] for r in runs]), f"< {BUDGET_MS:g} (budget)"))
    print(f"memq, one process: {sum(r['success'] for r in runs)} of {len(runs)} handed over; "
          f"5 s of robot time in {np.median([r['wall_s'] for r in runs]):.1f} s wall "
          "(controller and mock robot together)")
    print(f"load average during the run (1 min, {os.cpu_count()} cores): "
          f"{os.getloadavg()[0]:.1f}")
    print()
    print(f"| {'measure':50s} | median ms | p99 ms | target ms | median / budget |")
    print(f"|{'-' * 52}|-----------|--------|-----------|-----------------|")
    for name, med, p99, target in rows:
        print(f"| {name:50s} | {med:9.3f} | {p99:6.2f} | {target:9s} | {med / BUDGET_MS:15.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
