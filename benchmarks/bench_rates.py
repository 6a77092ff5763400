"""The simulation's rates measured against their limits: the wrist-sensing period and the
plant step.

``sensing`` (issue 15, item 5): every preset with the wrist load estimate, the joint-grasp
cue and the release logic at several ``sensing_period`` values at the default plant step;
the release time of each against that at 1 kHz (the sensing and the plant every 1 ms, the
limit). The chosen period is the longest that keeps every preset's release within 10 ms
of the 1 kHz one with the same outcome.

``step`` (item 6): every preset and a randomised fault sweep at a plant step of 1 ms and
of 2 ms; per preset the outcome, every event and the largest distance between the two
runs' hand and object paths; per sweep episode the outcome, the joint-grasp and release
times and the exchange position. The criteria of a 2 ms default: the same outcomes, events
within 20 ms, paths within 5 mm (of the other run's path within the events' 20 ms;
:func:`path_difference`).

``impedance``: every preset with the receiver's Cartesian impedance linearised every
``impedance_period`` s against the exact law at every plant step (period 0): outcome,
events and paths compared as for ``step``, with the same criteria.

    .venv/bin/python benchmarks/bench_rates.py sensing [--periods 0.002 0.004 0.005]
    .venv/bin/python benchmarks/bench_rates.py impedance [--periods 0.005 0.01]
    .venv/bin/python benchmarks/bench_rates.py step [--episodes 200 --jobs 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: Every shipped preset.
PRESETS = ("moving", "fixed", "mixed", "pose_changes", "replay_human", "heavy_cylinder",
           "light_cuboid", "unreliable_receiver")
#: Criteria of issue 15: release within 10 ms of 1 kHz sensing; at 2 ms events within 20 ms
#: and paths within 5 mm of the 1 ms run, outcomes equal.
SENSING_RELEASE_TOLERANCE = 0.010
STEP_EVENT_TOLERANCE = 0.020
STEP_PATH_TOLERANCE = 0.005
#: The paths compared between two runs (logged every 10 ms, world frame, m).
PATHS = ("giver_pose", "receiver_pose", "object_pose")
#: The logs' sample period (s).
LOG_PERIOD = 0.01


def path_difference(a, b, shift: float = 0.0) -> float:
    """The largest distance between two paths sampled at the same instants (n×3, every
    ``LOG_PERIOD``), each sample of ``a`` against the closest sample of ``b`` within
    ``shift`` s of it (0: the same instant). With ``shift`` the events' tolerance, a run
    that follows the same path up to that much later or earlier is not counted as another
    path: after an event 4 ms apart a 10 ms controller may act one tick later, and a hand
    moving at 0.7 m/s is then 7 mm from where the other run's is at the same instant."""
    n = min(len(a), len(b))
    a, b = np.asarray(a, float)[:n, :3], np.asarray(b, float)[:n, :3]
    best = np.full(n, np.inf)
    k = round(shift / LOG_PERIOD)
    for s in range(-k, k + 1):
        lo, hi = max(0, -s), min(n, n - s)
        if hi > lo:
            best[lo:hi] = np.minimum(best[lo:hi],
                                     np.linalg.norm(a[lo:hi] - b[lo + s:hi + s], axis=1))
    return float(np.max(best, initial=0.0))


def outcome_of(result) -> str:
    """The sweep's outcome class of one simulated handover (handed over, kept, ...)."""
    from handover_drake.apps.sweep import episode_row

    return episode_row(result)["outcome"]


def with_settings(preset: str, **settings):
    """The preset's scenario with top-level fields (and ``time_step``) replaced."""
    from handover_drake.scenario.config import load_scenario

    s = copy.deepcopy(load_scenario(preset))
    for name, value in settings.items():
        if name == "time_step":
            s.plant.time_step = value
        else:
            setattr(s, name, value)
    return s


def _finite_difference(a: float, b: float) -> float:
    """|a − b| of two event times; 0 if both are NaN (neither happened), inf if one is."""
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    return abs(a - b)


def compare_runs(a, b) -> dict:
    """Outcome, events and paths of two simulated handovers of one preset.

    Paths are compared over the samples both runs have (the logs are sampled at the same
    times, every 10 ms); a run that ends earlier is compared up to its end. Two distances
    (:func:`path_difference`): at the same instants (``max_path_difference_m``) and within
    the events' tolerance of them (``max_path_difference_within_event_tolerance_m``, the
    criterion's).
    """
    events = {name: _finite_difference(a.events[name], b.events[name]) for name in a.events}
    paths = {key: path_difference(a.logs[key], b.logs[key]) for key in PATHS}
    shifted = {key: path_difference(a.logs[key], b.logs[key], STEP_EVENT_TOLERANCE)
               for key in PATHS}
    return {"outcome": (outcome_of(a), outcome_of(b)),
            "same_outcome": outcome_of(a) == outcome_of(b),
            "max_event_difference_s": max(events.values(), default=0.0),
            "events": events, "max_path_difference_m": max(paths.values()), "paths": paths,
            "max_path_difference_within_event_tolerance_m": max(shifted.values()),
            "paths_within_event_tolerance": shifted,
            "simulated_s": (a.timing["simulated_s"], b.timing["simulated_s"])}


def criteria_hold(row) -> bool:
    """A preset's row of :func:`compare_runs` meets the 2 ms criteria: the same outcome,
    every event within 20 ms, the paths within 5 mm (allowing the events' 20 ms)."""
    return (row["same_outcome"] and row["max_event_difference_s"] <= STEP_EVENT_TOLERANCE
            and row["max_path_difference_within_event_tolerance_m"] <= STEP_PATH_TOLERANCE)


def sweep_criteria_hold(sweep) -> bool:
    """A :func:`compare_sweeps` result meets the 2 ms criteria: every episode with the same
    outcome, its events within 20 ms and its exchange within 5 mm."""
    return not sweep["different_outcomes"] and (
        sweep["events_beyond_tolerance"] == 0 and sweep["exchanges_beyond_tolerance"] == 0)


#: The sensing limit: wrist sensing and the plant both at 1 kHz.
LIMIT = 1e-3


def sensing(args) -> dict:
    from handover_drake.scenario.simulate import simulate

    rows = {}
    for preset in args.presets:
        limit = None
        rows[preset] = {}
        step = with_settings(preset).plant.time_step
        periods = [p for p in args.periods if p >= step - 1e-12]
        for period in [LIMIT, *sorted(set(periods) - {LIMIT})]:
            c0 = time.process_time()
            # The limit: the plant and the sensing every 1 ms; the others at the default step.
            r = simulate(with_settings(preset, sensing_period=period, time_step=LIMIT)
                         if limit is None else with_settings(preset, sensing_period=period))
            cpu = time.process_time() - c0
            if limit is None:
                limit = r
            row = {"release_s": r.events["release"], "outcome": outcome_of(r),
                   "release_difference_s": _finite_difference(r.events["release"],
                                                              limit.events["release"]),
                   "same_outcome": outcome_of(r) == outcome_of(limit), "cpu_s": cpu}
            rows[preset][period] = row
            print(f"{preset:<20} sensing {period * 1e3:5.1f} ms  release {row['release_s']:.3f} s"
                  f"  Δ {row['release_difference_s'] * 1e3:6.1f} ms  {row['outcome']:<20}"
                  f" CPU {cpu:5.1f} s", flush=True)
    ok = {p: all(rows[q][p]["same_outcome"]
                 and rows[q][p]["release_difference_s"] <= SENSING_RELEASE_TOLERANCE
                 for q in rows) for p in sorted({p for r in rows.values() for p in r})}
    print("periods keeping every release within 10 ms of 1 kHz, same outcome: "
          + ", ".join(f"{p * 1e3:g} ms" for p, good in ok.items() if good))
    return {"presets": {k: {f"{p:g}": v for p, v in r.items()} for k, r in rows.items()},
            "within_tolerance": {f"{p:g}": v for p, v in ok.items()}}


def _sweep_rows(scenario, episodes, jobs, seed, out):
    from handover_drake.apps.sweep import run_sweep

    result = run_sweep(scenario, episodes, jobs=jobs, seed=seed, out=out, progress=False)
    return {int(r["episode"]): r for r in result.rows}, result.summary


def compare_sweeps(rows_a: dict, rows_b: dict) -> dict:
    """Per-episode comparison of two sweeps of the same episodes (rows by episode index)."""
    def number(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    different, events, exchange = [], [], []
    for i in sorted(rows_a):
        a, b = rows_a[i], rows_b.get(i, {})
        if a.get("outcome") != b.get("outcome"):
            different.append((i, a.get("fault"), a.get("outcome"), b.get("outcome")))
        events.append(max(_finite_difference(number(a.get(k)), number(b.get(k)))
                          for k in ("joint_grasp_time", "release_time")))
        pa = np.array([number(a.get(f"exchange_{c}")) for c in "xyz"])
        pb = np.array([number(b.get(f"exchange_{c}")) for c in "xyz"])
        exchange.append(0.0 if np.all(np.isnan(pa)) and np.all(np.isnan(pb))
                        else float(np.linalg.norm(pa - pb)))
    ev = np.asarray(events)
    ex = np.asarray(exchange)
    return {"episodes": len(rows_a), "different_outcomes": different,
            "max_event_difference_s": float(np.max(ev, initial=0.0)),
            "events_beyond_tolerance": int(np.sum(~(ev <= STEP_EVENT_TOLERANCE))),
            "median_event_difference_s": float(np.median(ev[np.isfinite(ev)]))
            if np.any(np.isfinite(ev)) else math.nan,
            "max_exchange_difference_m": float(np.nanmax(ex)) if np.any(~np.isnan(ex))
            else math.nan,
            "exchanges_beyond_tolerance": int(np.sum(~(ex[~np.isnan(ex)]
                                                       <= STEP_PATH_TOLERANCE)))}


def step(args) -> dict:
    from handover_drake.scenario.simulate import simulate

    presets = {}
    for preset in args.presets:
        runs, cpu = [], []
        for dt in (1e-3, 2e-3):
            c0 = time.process_time()
            runs.append(simulate(with_settings(preset, time_step=dt)))
            cpu.append(time.process_time() - c0)
        row = compare_runs(*runs)
        row["cpu_s"] = cpu
        presets[preset] = row
        print(f"{preset:<20} outcome {row['outcome'][0]} / {row['outcome'][1]}; events Δ ≤ "
              f"{row['max_event_difference_s'] * 1e3:.1f} ms; paths Δ ≤ "
              f"{row['max_path_difference_m'] * 1e3:.2f} mm at the same instant, "
              f"{row['max_path_difference_within_event_tolerance_m'] * 1e3:.2f} mm within 20 ms;"
              f" CPU {cpu[0]:.1f} / {cpu[1]:.1f} s", flush=True)
    sweep = None
    if args.episodes > 0:
        root = Path(args.out or tempfile.mkdtemp(prefix="bench_rates_"))
        rows, summaries = [], []
        for dt in (1e-3, 2e-3):
            s = with_settings(args.scenario, time_step=dt)
            t0 = time.perf_counter()
            r, summary = _sweep_rows(s, args.episodes, args.jobs, args.seed,
                                     root / f"step_{dt * 1e3:g}ms")
            rows.append(r)
            summaries.append({"wall_s": time.perf_counter() - t0,
                              "episodes_per_second": summary["episodes_per_second"],
                              "outcome_counts": summary.get("outcomes")})
            print(f"sweep {args.scenario} at {dt * 1e3:g} ms: {summary['episodes_per_second']}"
                  f" episodes/s, {summary.get('outcomes')}", flush=True)
        sweep = compare_sweeps(*rows)
        sweep["runs"] = summaries
        print(f"sweep: {len(sweep['different_outcomes'])} of {sweep['episodes']} episodes with "
              f"another outcome {sweep['different_outcomes']}; events Δ ≤ "
              f"{sweep['max_event_difference_s'] * 1e3:.1f} ms (median "
              f"{sweep['median_event_difference_s'] * 1e3:.1f} ms, "
              f"{sweep['events_beyond_tolerance']} beyond 20 ms); exchange Δ ≤ "
              f"{sweep['max_exchange_difference_m'] * 1e3:.2f} mm "
              f"({sweep['exchanges_beyond_tolerance']} beyond 5 mm)")
    holds = all(criteria_hold(r) for r in presets.values())
    if sweep is not None:
        holds = holds and sweep_criteria_hold(sweep)
    print(f"2 ms criteria {'hold' if holds else 'do NOT hold'}")
    return {"presets": presets, "sweep": sweep, "criteria_hold": holds}


def impedance(args) -> dict:
    from handover_drake.scenario.simulate import simulate

    presets = {}
    for preset in args.presets:
        c0 = time.process_time()
        exact = simulate(with_settings(preset, impedance_period=0.0))
        cpu = {"0": time.process_time() - c0}
        presets[preset] = {}
        for period in args.periods:
            c0 = time.process_time()
            run = simulate(with_settings(preset, impedance_period=period))
            cpu[f"{period:g}"] = time.process_time() - c0
            row = compare_runs(exact, run)
            row["cpu_s"] = cpu[f"{period:g}"]
            row["cpu_exact_s"] = cpu["0"]
            presets[preset][f"{period:g}"] = row
            print(f"{preset:<20} impedance every {period * 1e3:g} ms: outcome {row['outcome'][0]}"
                  f" / {row['outcome'][1]}; events Δ ≤ {row['max_event_difference_s'] * 1e3:.1f}"
                  f" ms; paths Δ ≤ {row['max_path_difference_m'] * 1e3:.2f} mm; CPU "
                  f"{cpu['0']:.1f} / {row['cpu_s']:.1f} s", flush=True)
    holds = {f"{p:g}": all(criteria_hold(r[f"{p:g}"]) for r in presets.values())
             for p in args.periods}
    print("periods meeting the criteria on every preset: "
          + (", ".join(f"{float(p) * 1e3:g} ms" for p, ok in holds.items() if ok) or "none"))
    return {"presets": presets, "criteria_hold": holds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("sensing", help="release time against the wrist-sensing period")
    p.add_argument("--periods", type=float, nargs="+", default=[0.002, 0.005, 0.01, 0.02])
    p = sub.add_parser("impedance", help="the linearised impedance against the exact law")
    p.add_argument("--periods", type=float, nargs="+", default=[0.005, 0.01])
    p = sub.add_parser("step", help="every preset and a fault sweep at 1 ms and 2 ms")
    p.add_argument("--episodes", type=int, default=200, help="sweep episodes (0: none)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="moving", help="the sweep's scenario")
    p.add_argument("--out", help="folder of the sweeps (default: a temporary one)")
    for p in sub.choices.values():
        p.add_argument("--presets", nargs="*", default=list(PRESETS))
        p.add_argument("--json", metavar="FILE")
    args = parser.parse_args(argv)

    from handover_drake.ds.gmr import one_blas_thread

    with one_blas_thread():
        figures = {"sensing": sensing, "impedance": impedance, "step": step}[args.what](args)
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, figures)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
