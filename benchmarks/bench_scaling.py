"""How the stable learner's defaults scale with the data: train time and peak memory.

    .venv/bin/python benchmarks/bench_scaling.py [--quick] [--json out/bench_scaling.json]

1. The real-sized set of issue 32: the 888 STL KTH handovers of ``data/stl_kth_handovers``
   stacked as a user with one CSV per handover stacks them (71,040 pairs: ξ = p_giver -
   p_taker - offset and the file's own giver velocity columns; 60 % of them are exactly
   zero), ``fit_stable_ds(X, Y, demo_ids=...)`` and ``fit_stable_ds(X, Y)`` (demonstrations
   inferred) with the defaults: time, the chosen K, ε, metric and gating and the
   validation score with its parts [≤ 30 s on 2 cores].
2. Scaling: SYNTHETIC 6-D pose handovers (``synthetic_handovers``, the KTH speed law,
   sampled faster to make longer demonstrations) with ``demo_ids``, defaults:
   N ≈ 1k, 10k, 100k and 1M pairs of 100 demonstrations, and 10, 100 and 1,000
   demonstrations of N ≈ 100k pairs. Each run is its own process (``--one``), so its peak
   resident memory (``ru_maxrss``) is its own; "before fit" is the resident memory with
   the pairs made, before ``fit_stable_ds``. The growth exponent b of ``time ∝ N^b`` (and
   of the fit's memory) is fitted by least squares on the log-log points.

Every figure is one run on this machine; the JSON records the commit, the date, the CPU
model, the core count and the load average before and after (a loaded machine stretches
wall time, not CPU time). ``make results`` runs it with ``--quick`` and the docs'
Benchmarks page shows its table (``tools/render_results.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from handover_drake.provenance import cpu_model, git

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the stacking of the real recordings, as the tests

#: (N pairs, demonstrations) of the scaling runs: pairs at 100 demonstrations, then
#: demonstrations at 100k pairs.
PAIR_SIZES = (1_000, 10_000, 100_000, 1_000_000)
DEMO_COUNTS = (10, 100, 1_000)
QUICK_PAIR_SIZES = (1_000, 10_000, 100_000)
QUICK_DEMO_COUNTS = (10, 100)


def machine() -> dict:
    model = cpu_model()
    commit = git(REPO, "describe", "--always", "--dirty") or "unknown"
    return {"commit": commit, "date": datetime.now(UTC).isoformat(timespec="seconds"),
            "cpu_model": model, "cpu_count": os.cpu_count(),
            "load_average_start": list(os.getloadavg())}


def resident_mb() -> float:
    """The process's resident memory now (MB)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def selection_summary(model, t_wall, t_cpu) -> dict:
    sel = model.info["selection"]
    best = min(sel["scores"], key=lambda r: r["score"])
    return {"wall_s": t_wall, "cpu_s": t_cpu, "K": model.n_components,
            "epsilon": model.info["epsilon"], "metric": model.info["metric"],
            "gating": model.info["gating"], "rate": sel["rate"], "score": sel["score"],
            "dtw": best["dtw"], "final": best["final"], "speed": best["speed"],
            "n_candidates": len(sel["scores"]), "n_demonstrations": sel["n_demonstrations"],
            "train_rmse": model.info["rmse"], "margin": model.stability_margin()}


def real_set() -> list[dict]:
    """The 71k STL KTH pairs, with and without demo_ids."""
    import stacked_recordings

    from handover_drake.ds import fit_stable_ds

    X, Y, labels = stacked_recordings.stl_handovers()
    rows = []
    for name, kw in (("demo_ids given", {"demo_ids": labels}), ("demonstrations inferred", {})):
        t0, c0 = time.perf_counter(), time.process_time()
        model = fit_stable_ds(X, Y, **kw)
        row = {"case": name, "n_pairs": len(X),
               **selection_summary(model, time.perf_counter() - t0, time.process_time() - c0)}
        rows.append(row)
        print(f"{name:<24} {len(X):>7} pairs {row['wall_s']:6.1f} s ({row['cpu_s']:.1f} CPU s) "
              f"K {row['K']}, ε {row['epsilon']:.3g}/s ({row['epsilon'] / row['rate']:.2f} × "
              f"rate {row['rate']:.3g}), {row['metric']}, {row['gating']}; score "
              f"{row['score']:.4g} m (DTW {row['dtw']:.4g} + final {row['final']:.4g} + speed "
              f"{row['speed']:.4g}), {row['n_candidates']} candidates, train RMSE "
              f"{row['train_rmse']:.3f} m/s   [≤ 30 s]", flush=True)
    return rows


def synthetic_pairs(n_pairs: int, n_demos: int, seed: int = 0):
    """About ``n_pairs`` pairs of ``n_demos`` synthetic pose handovers, their labels."""
    from handover_drake.data import training_pairs
    from handover_drake.data.synthetic import synthetic_handovers

    mean_duration = 1.79  # s, of the default demonstrator's reaches
    rate = max(n_pairs / (n_demos * mean_duration), 5.0)
    # The demonstrator's noise per sample, scaled so that the finite-difference velocities
    # are as noisy at this rate as at its own 100 Hz (per-sample noise at a higher rate
    # would make the velocities mostly noise).
    scale = min(1.0, 100.0 / rate)
    demos = synthetic_handovers(n_demos, seed=seed, rate=rate, noise_position=5e-4 * scale,
                                noise_angle=np.deg2rad(0.1) * scale)
    parts = [training_pairs([d]) for d in demos]
    X = np.concatenate([p[0] for p in parts])
    Y = np.concatenate([p[1] for p in parts])
    labels = np.concatenate([np.full(len(p[0]), i) for i, p in enumerate(parts)])
    return X, Y, labels


def run_one(n_pairs: int, n_demos: int) -> dict:
    """One scaling run in this process (``--one``): the fit's time and memory."""
    from handover_drake.ds import fit_stable_ds

    X, Y, labels = synthetic_pairs(n_pairs, n_demos)
    before = resident_mb()
    t0, c0 = time.perf_counter(), time.process_time()
    model = fit_stable_ds(X, Y, demo_ids=labels)
    row = selection_summary(model, time.perf_counter() - t0, time.process_time() - c0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KB on Linux
    row.update(n_pairs=len(X), n_demos=n_demos, rss_before_fit_mb=before, peak_rss_mb=peak,
               selection_s=model.info["selection"]["time"])
    return row


def growth_exponent(x, y) -> float:
    """b of ``y ∝ x^b``, least squares on ``log y`` against ``log x``."""
    x, y = np.log(np.asarray(x, float)), np.log(np.maximum(np.asarray(y, float), 1e-9))
    return float(np.polyfit(x, y, 1)[0]) if len(x) > 1 else float("nan")


def scaling(pair_sizes, demo_counts) -> dict:
    configs = [(n, 100) for n in pair_sizes] + [(100_000, m) for m in demo_counts if m != 100]
    rows = []
    print(f"\n{'pairs':>9} {'demos':>6} {'wall s':>7} {'CPU s':>7} {'select s':>8} "
          f"{'before MB':>9} {'peak MB':>8} {'K':>3} {'eps 1/s':>8} {'score':>8}")
    for n, m in configs:
        out = subprocess.run([sys.executable, __file__, "--one", str(n), str(m)],
                             capture_output=True, text=True)
        if out.returncode:
            print(f"{n:>9} {m:>6} failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        row = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(f"{row['n_pairs']:>9} {m:>6} {row['wall_s']:7.2f} {row['cpu_s']:7.2f} "
              f"{row['selection_s']:8.2f} {row['rss_before_fit_mb']:9.0f} "
              f"{row['peak_rss_mb']:8.0f} {row['K']:>3} {row['epsilon']:8.3g} "
              f"{row['score']:8.4f}", flush=True)
    by_pairs = [r for r in rows if r["n_demos"] == 100]
    by_demos = [r for r in rows if abs(r["n_pairs"] - 100_000) < 20_000]
    exponents = {
        "cpu_vs_pairs": growth_exponent([r["n_pairs"] for r in by_pairs],
                                        [r["cpu_s"] for r in by_pairs]),
        "memory_vs_pairs": growth_exponent(
            [r["n_pairs"] for r in by_pairs],
            [r["peak_rss_mb"] - r["rss_before_fit_mb"] for r in by_pairs]),
        "cpu_vs_demos": growth_exponent([r["n_demos"] for r in by_demos],
                                        [r["cpu_s"] for r in by_demos]),
    }
    print(f"growth exponents (time ∝ N^b): CPU time vs pairs b = "
          f"{exponents['cpu_vs_pairs']:.2f}, fit's memory vs pairs b = "
          f"{exponents['memory_vs_pairs']:.2f}, CPU time vs demonstrations b = "
          f"{exponents['cpu_vs_demos']:.2f}")
    return {"runs": rows, "exponents": exponents}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="up to 100k pairs and 100 demos")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--one", nargs=2, type=int, metavar=("PAIRS", "DEMOS"),
                    help=argparse.SUPPRESS)  # one scaling run, in its own process
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(*args.one)))
        return 0
    result = {"machine": machine()}
    print(f"{result['machine']}\n\nreal-sized set: 888 STL KTH handovers stacked as a user "
          "would (their own velocity columns), fit_stable_ds defaults")
    result["real"] = real_set()
    result["scaling"] = scaling(QUICK_PAIR_SIZES if args.quick else PAIR_SIZES,
                                QUICK_DEMO_COUNTS if args.quick else DEMO_COUNTS)
    result["machine"]["load_average_end"] = list(os.getloadavg())
    print(f"load average at the end: {result['machine']['load_average_end']}")
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
