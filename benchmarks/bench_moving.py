"""Moving receiver hands (KTH handovers, STL set): the learners against the linear DS.

Imported by ``bench_learning.py`` (``--moving``); see :func:`run_moving`.
"""

from __future__ import annotations

import time

import numpy as np


def run_moving(path, seeds=(0, 1, 2), train_fraction: float = 0.5, filter_window: int = 5,
               legacy: bool = True) -> dict:
    """For each seed: split the STL KTH handovers by participant pair, fit the stable GMR
    with its defaults (every setting by validation on the training pairs' handovers,
    split by participant pair, scored against the recorded moving receiver hand), the
    former defaults (K = 4, ε = 10⁻³) and take the linear DS ``V = -ξ``; roll each out on
    the test handovers toward the recorded taker hand and report the DTW-aligned
    position error and the final error (cm), and how far below the linear DS they are."""
    from handover_drake.apps.experiments import evaluate_model, linear_ds
    from handover_drake.data import load_demonstrations, prepare
    from handover_drake.data.moving_target import (
        moving_target_inputs,
        offset_targets,
        split_by_pair,
    )
    from handover_drake.ds import PoseDS, fit_stable_ds

    demos = [prepare(d) for d in load_demonstrations(path, "stl")]
    out = {"n_handovers": len(demos), "splits": []}
    print(f"moving targets: {len(demos)} STL KTH handovers from {path}; split by participant "
          "pair (half train), DTW-aligned position error / final error in cm on the test pairs")
    print(f"{'seed':>4} {'model':<44} {'K':>3} {'eps':>6} {'metric':>8} {'gating':>6} "
          f"{'train s':>7} {'DTW cm':>7} {'final cm':>8} {'DTW vs lin':>10} {'fin vs lin':>10}")
    for seed in seeds:
        train, test, _pairs = split_by_pair(demos, train_fraction, seed)
        train, test, _offset = offset_targets(train, test)
        X, Y, ids, groups, U = moving_target_inputs(train, filter_window)
        models = {"linear DS (V = -xi)": (linear_ds(3), 0.0)}
        t0 = time.perf_counter()
        m = fit_stable_ds(X, Y, seed=seed, demo_ids=ids, groups=groups, target_velocity=U)
        models["stable GMR (EM + SDP gains), defaults"] = (m, time.perf_counter() - t0)
        if legacy:
            t0 = time.perf_counter()
            m = fit_stable_ds(X, Y, n_components=4, epsilon=1e-3, metric="identity",
                              gating="joint", seed=seed)
            models["stable GMR, former defaults (K 4, eps 1e-3)"] = (m, time.perf_counter() - t0)
        rows = {}
        for name, (model, t_fit) in models.items():
            ev = evaluate_model(PoseDS(model, mirroring=False), test, filter_window=filter_window,
                                position_only=True)
            rows[name] = {
                "dtw_cm": 100 * ev.extra["mean_aligned_position_gap_m"],
                "final_cm": 100 * ev.extra["mean_final_position_error_m"],
                "train_s": t_fit, "K": model.n_components,
                "epsilon": model.info.get("epsilon"), "metric": model.info.get("metric", "-"),
                "gating": model.info.get("gating", "-"),
                "stability_margin": model.stability_margin(),
            }
        lin = rows["linear DS (V = -xi)"]
        for name, r in rows.items():
            r["dtw_below_linear"] = 1.0 - r["dtw_cm"] / lin["dtw_cm"]
            r["final_below_linear"] = 1.0 - r["final_cm"] / lin["final_cm"]
            eps = r["epsilon"]
            print(f"{seed:>4} {name:<44} {r['K']:>3} "
                  f"{'-' if eps is None else f'{eps:.3g}':>6} {r['metric']:>8} "
                  f"{r['gating']:>6} {r['train_s']:>7.2f} {r['dtw_cm']:>7.2f} "
                  f"{r['final_cm']:>8.2f} {100 * r['dtw_below_linear']:>9.0f}% "
                  f"{100 * r['final_below_linear']:>9.0f}%", flush=True)
        out["splits"].append({"seed": int(seed), "n_train": len(train), "n_test": len(test),
                              "rows": rows})
    names = list(out["splits"][0]["rows"])
    out["mean"] = {n: {k: float(np.mean([s["rows"][n][k] for s in out["splits"]]))
                       for k in ("dtw_cm", "final_cm", "dtw_below_linear", "final_below_linear")}
                   for n in names}
    for n, r in out["mean"].items():
        print(f"mean {n:<44} DTW {r['dtw_cm']:.2f} cm ({100 * r['dtw_below_linear']:.0f}% below "
              f"linear), final {r['final_cm']:.2f} cm ({100 * r['final_below_linear']:.0f}% below)"
              " [goal: 30% / 40% below]")
    return out


def main(argv=None) -> int:
    import argparse
    import sys
    from pathlib import Path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path,
                    default=Path(__file__).resolve().parents[1] / "data" / "stl_kth_handovers",
                    help="the STL KTH handovers folder (default: the repository's data/)")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        print(f"bench_moving: skipped - no STL KTH handovers at {args.data}; pass --data DIR")
        return 0
    res = run_moving(args.data, seeds=tuple(int(s) for s in args.seeds.split(",")))
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, res)
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
