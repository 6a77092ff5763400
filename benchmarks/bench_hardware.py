"""The hardware controller's timing over full mock handovers.

    .venv/bin/python benchmarks/bench_hardware.py [--repeats N] [--skip-udpm]

1. Three processes on ``udpm://...?ttl=0`` (mock robot, mock mocap, ``handover-drake
   hardware``), as a real set-up runs: the controller's status-to-command latency (from the
   status's arrival in the controller process to its command's publication), the part of it
   spent computing (the cycle's first phase), and its update time per cycle (both phases),
   from the controller's ``summary.json``.
2. Baseline in the same run: the controller replaced by a bare LCM echo (``--echo``: decode
   each ``IIWA_STATUS``, publish an ``IIWA_COMMAND`` holding its measured position, same
   measurement points and the same wait loop), beside the same mock robot and mock mocap.
   What the echo shows is what this machine's scheduler and the Python LCM binding cost
   with nothing computed; the controller's figures above it are its own.
3. The same controller in one process with the mock robot over ``memq://`` (lockstep): the
   first phase and the whole cycle without the other processes competing for the cores.

Targets (issue 14): latency median < 1 ms and p99 < 3 ms at 200 Hz; update time per cycle
within the 5 ms command period. Each figure is the median over the repeats of the run's
median (or 99th percentile). The load average (1 min) is printed at the start and the end.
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
EXE = [sys.executable, "-m", "handover_drake.cli"]
ENV = dict(os.environ, PYTHONUNBUFFERED="1")


def _stop(*procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _mocks(url: str, tmp: str):
    robot = subprocess.Popen([*EXE, "mock-robot", "--lcm-url", url, "--out", f"{tmp}/r"],
                             env=ENV, stdout=subprocess.DEVNULL)
    mocap = subprocess.Popen([*EXE, "mock-mocap", "--lcm-url", url], env=ENV,
                             stdout=subprocess.DEVNULL)
    return robot, mocap


def udpm_run(port: int) -> dict:
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    with tempfile.TemporaryDirectory() as tmp:
        robot, mocap = _mocks(url, tmp)
        try:
            load = os.getloadavg()[0]
            subprocess.run([*EXE, "hardware", "--lcm-url", url, "--out", f"{tmp}/h",
                            "--duration", "30", "--max-status-age", "0.5"],
                           env=ENV, stdout=subprocess.DEVNULL, check=True, timeout=300)
            robot.send_signal(signal.SIGINT)
            robot.wait(60)
            hw = json.loads(Path(f"{tmp}/h/summary.json").read_text())
            outcome = json.loads(Path(f"{tmp}/r/summary.json").read_text())["outcome"]
        finally:
            _stop(robot, mocap)
    lat = hw["status_to_command_latency"]
    print(f"  udpm handover: ended {hw['ended']} at {hw['time_s']:.2f} s robot time, handed "
          f"over {outcome['success']}; {lat['n']} commands, latency median "
          f"{lat['median_ms']:.3f} ms p99 {lat['p99_ms']:.2f} ms; load {load:.1f}", flush=True)
    return {"latency": lat, "compute": hw["status_to_command_compute"], "cycle": hw["cycle_time"],
            "ended": hw["ended"], "success": outcome["success"], "time_s": hw["time_s"]}


def echo_main(url: str, duration: float, out: str) -> int:
    """The baseline: answer every status with a command at once; write the latencies."""
    from drake import lcmt_iiwa_command, lcmt_iiwa_status
    from pydrake.lcm import DrakeLcm

    from handover_drake.hardware import channels as ch
    from handover_drake.hardware.station import latency_summary

    lcm = DrakeLcm(url)
    latencies = []

    def on_status(data):
        t0 = time.perf_counter()
        status = lcmt_iiwa_status.decode(data)
        cmd = lcmt_iiwa_command()
        cmd.utime = status.utime
        cmd.num_joints = status.num_joints
        cmd.joint_position = list(status.joint_position_measured)
        cmd.num_torques, cmd.joint_torque = 0, []
        lcm.Publish(ch.IIWA_COMMAND, cmd.encode())
        latencies.append(time.perf_counter() - t0)

    lcm.Subscribe(ch.IIWA_STATUS, on_status)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        lcm.HandleSubscriptions(1)
    Path(out).write_text(json.dumps(latency_summary(latencies[200:])))
    return 0


def echo_run(port: int, duration: float = 15.0) -> dict:
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    with tempfile.TemporaryDirectory() as tmp:
        robot, mocap = _mocks(url, tmp)
        try:
            time.sleep(3.0)  # the mock robot builds its diagram and starts publishing
            load = os.getloadavg()[0]
            subprocess.run([sys.executable, __file__, "--echo", url, "--echo-duration",
                            str(duration), "--echo-out", f"{tmp}/echo.json"], env=ENV,
                           check=True, timeout=120)
            lat = json.loads(Path(f"{tmp}/echo.json").read_text())
        finally:
            _stop(robot, mocap)
    print(f"  udpm echo: {lat['n']} commands, latency median {lat['median_ms']:.3f} ms p99 "
          f"{lat['p99_ms']:.2f} ms; load {load:.1f}", flush=True)
    return {"latency": lat}


def memq_run() -> dict:
    from handover_drake.hardware.inprocess import start_in_process
    from handover_drake.hardware.station import latency_summary
    from handover_drake.scenario import load_scenario

    run = start_in_process(load_scenario("replay_human"))
    t0 = time.perf_counter()
    run.advance_to(5.0)
    wall = time.perf_counter() - t0
    return {"cycle": latency_summary(run.loop.cycle_times),
            "compute": latency_summary(run.loop.command_times),
            "success": run.outcome()["success"], "wall_s": wall}


def _med(runs, key, stat):
    return float(np.median([r[key][stat] for r in runs]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-udpm", action="store_true")
    parser.add_argument("--json", metavar="FILE", help="also write the table as JSON")
    parser.add_argument("--echo", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--echo-duration", type=float, default=15.0, help=argparse.SUPPRESS)
    parser.add_argument("--echo-out", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo:
        return echo_main(args.echo, args.echo_duration, args.echo_out)
    load_start = os.getloadavg()
    rows = []
    if not args.skip_udpm:
        runs, echoes = [], []
        for i in range(args.repeats):  # interleaved: both see the same machine
            runs.append(udpm_run(7790 + 2 * i))
            echoes.append(echo_run(7791 + 2 * i))
        ok = sum(r["success"] for r in runs)
        print(f"udpm, 3 processes, {args.repeats} handovers ({ok} handed over, judged from the "
              f"mock robot; {np.median([r['time_s'] for r in runs]):.1f} s robot time each)")
        rows += [
            ("status-to-command latency, udpm (3 processes)", _med(runs, "latency", "median_ms"),
             _med(runs, "latency", "p99_ms"), "median < 1, p99 < 3"),
            ("  of which computing (the cycle's first phase)", _med(runs, "compute", "median_ms"),
             _med(runs, "compute", "p99_ms"), ""),
            ("baseline: bare LCM echo, udpm, same mocks", _med(echoes, "latency", "median_ms"),
             _med(echoes, "latency", "p99_ms"), ""),
            ("controller update per cycle, udpm", _med(runs, "cycle", "median_ms"),
             _med(runs, "cycle", "p99_ms"), f"< {BUDGET_MS:g} (budget)"),
        ]
    runs = [memq_run() for _ in range(args.repeats)]
    rows += [
        ("first phase (status to command), memq (one process)", _med(runs, "compute", "median_ms"),
         _med(runs, "compute", "p99_ms"), ""),
        ("controller update per cycle, memq (one process)", _med(runs, "cycle", "median_ms"),
         _med(runs, "cycle", "p99_ms"), f"< {BUDGET_MS:g} (budget)"),
    ]
    print(f"memq, one process: {sum(r['success'] for r in runs)} of {len(runs)} handed over; "
          f"5 s of robot time in {np.median([r['wall_s'] for r in runs]):.1f} s wall "
          "(controller and mock robot together)")
    load_end = os.getloadavg()
    print(f"load average (1, 5, 15 min; {os.cpu_count()} cores): start "
          f"{', '.join(f'{v:.1f}' for v in load_start)}; end "
          f"{', '.join(f'{v:.1f}' for v in load_end)}")
    print()
    print(f"| {'measure':52s} | median ms | p99 ms | target ms           | median / 5 ms |")
    print(f"|{'-' * 54}|-----------|--------|---------------------|---------------|")
    for name, med, p99, target in rows:
        print(f"| {name:52s} | {med:9.3f} | {p99:6.2f} | {target:19s} | "
              f"{med / BUDGET_MS:13.3f} |")
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, {
            "repeats": args.repeats, "budget_ms": BUDGET_MS,
            "load_average_start": list(load_start), "load_average_end": list(load_end),
            "rows": [{"measure": name.strip(), "median_ms": med, "p99_ms": p99,
                      "target_ms": target} for name, med, p99, target in rows],
        })
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
