"""The LASA handwriting benchmark of the stable GMR learners (issue targets in brackets).

    .venv/bin/python benchmarks/bench_lasa.py --lasa PATH [--shapes Angle,CShape,...]
        [--configs default,K4,...] [--json out/bench_lasa.json]

PATH is a folder of the LASA ``.mat`` files (``Angle.mat``, ``CShape.mat``, ...; the set is
NOT redistributed with this package: get it from its authors, e.g. the ``datasets/`` of
the ds-opt or LASA handwriting repositories). Without ``--lasa``, or when PATH holds none
of the shapes, the benchmark says so and exits 0.

Per shape (the 7 demonstrations train; positions in mm), per learner configuration:

* train s, CPU s - wall and process CPU time of ``fit_stable_ds`` (including the
  validation search of the ``auto`` settings; single-threaded, so on an idle machine the
  two agree, on a loaded one the CPU time is the figure to compare) [≤ 3 s];
* vel RMSE - ``sqrt(mean ‖f̂(ξ) - V‖²)`` on the training pairs (mm/s);
* DTW - from each demonstration's start, ``ξ̇ = f̂(ξ)`` integrated (explicit Euler, the
  demonstration's own step) for its duration T; the mean Euclidean distance along the
  DTW alignment (dtw-python, symmetric2) with the demonstration, mean over the 7 (mm)
  [≤ 2.8];
* area - swept error area: the sum over consecutive samples of the quadrilateral between
  reproduction and demonstration at the same time stamps (two triangles), mean (mm²)
  [≤ 230];
* final T / 5T - ``‖ξ‖`` of the reproductions at T and 5·T, mean (mm);
* probes - of 100 starts uniform in a box twice the data's bounding box (same centre,
  seeded), how many are NOT within 1 mm of the attractor after 5·T (T the mean
  demonstration duration) [0 of 1,100 over the 11 shapes].

Means over the shapes close each configuration's table. Configurations (``--configs``,
default all of the first five): ``default`` (no flags: K, ε, metric and gating chosen by
validation), ``identity`` (P = I, the rest by validation), ``learned-joint`` and
``learned-state`` (metric and gating fixed, K and ε by validation), ``legacy`` (the
former defaults: K = 4, ε = 10⁻³, identity metric, joint gating), and any dash-separated
combination such as ``K8-eps0.3-learned-state``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

SHAPES = ("Angle", "CShape", "GShape", "JShape", "Khamesh", "Leaf_1", "Sshape", "Trapezoid",
          "WShape", "Worm", "Multi_Models_1")

N_PROBES = 100


def shape_data(path: Path, shape: str):
    """Demonstrations of one shape in mm, and their training pairs (ξ, V) in mm, mm/s."""
    from handover_drake.data import load_demonstrations, training_pairs

    demos = load_demonstrations(path / f"{shape}.mat", "lasa", units="m")  # keep mm
    X, Y = training_pairs(demos)
    return demos, X, Y


def integrate(model, x0, dt, n_steps):
    """Explicit Euler of ``ξ̇ = f̂(ξ)`` from the rows of ``x0``: (n_steps + 1, M, d)."""
    from handover_drake.ds.gmr import one_blas_thread

    out = np.empty((n_steps + 1, *x0.shape))
    x = np.array(x0, float)
    out[0] = x
    with one_blas_thread():
        for i in range(n_steps):
            x = x + dt * model.predict(x)
            out[i + 1] = x
    return out


def dtw_mean(a, b) -> float:
    import dtw as dtw_python

    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    r = dtw_python.dtw(cost, step_pattern="symmetric2", keep_internals=False)
    return float(np.mean(cost[r.index1, r.index2]))


def swept_area(a, b) -> float:
    """Area swept between two paths sampled at the same instants (two triangles per step)."""
    def tri(p, q, r):
        return 0.5 * np.abs((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1])
                            - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))
    return float(np.sum(tri(a[:-1], a[1:], b[1:]) + tri(a[:-1], b[1:], b[:-1])))


def shape_metrics(model, demos, X, Y, seed: int = 0) -> dict:
    M = len(demos)
    dts = [float(np.median(np.diff(d.t))) for d in demos]
    dt = float(np.median(dts))
    n = [len(d.t) for d in demos]
    T = float(np.mean([d.t[-1] - d.t[0] for d in demos]))
    n5 = round(5 * T / dt)
    x0 = np.stack([d.p[0] for d in demos])
    roll = integrate(model, x0, dt, max(max(n) - 1, n5))
    finite = np.all(np.isfinite(roll), axis=(0, 2))
    dtw, area, fT, f5 = [], [], [], []
    for j, d in enumerate(demos):
        r = roll[: n[j], j]
        if not finite[j]:
            dtw.append(np.inf)
            area.append(np.inf)
            fT.append(np.inf)
            f5.append(np.inf)
            continue
        dtw.append(dtw_mean(r, d.p))
        area.append(swept_area(r, d.p))
        fT.append(float(np.linalg.norm(r[-1])))
        f5.append(float(np.linalg.norm(roll[n5, j])))
    P = np.concatenate([d.p for d in demos])
    lo, hi = P.min(axis=0), P.max(axis=0)
    c, half = 0.5 * (lo + hi), (hi - lo)  # a box twice the data's size
    rng = np.random.default_rng(seed)
    probes = c + rng.uniform(-1.0, 1.0, size=(N_PROBES, 2)) * half
    pr = integrate(model, probes, dt, n5)[-1]
    dist = np.linalg.norm(pr, axis=1)
    unconverged = int(np.sum(~(np.isfinite(dist) & (dist <= 1.0))))
    R = model.predict(X) - Y
    return {
        "vel_rmse": float(np.sqrt(np.mean(np.sum(R * R, axis=1)))),
        "dtw": float(np.mean(dtw)), "area": float(np.mean(area)),
        "final_T": float(np.mean(fT)), "final_5T": float(np.mean(f5)),
        "probes_unconverged": unconverged, "diverged": int(M - finite.sum()),
    }


def parse_config(name: str) -> dict:
    """``default``, ``legacy``, or dash-separated ``K<int>``, ``eps<float>`` (1/s),
    ``identity|learned``, ``joint|state``; unspecified settings stay ``auto``."""
    if name == "default":
        return {}
    if name == "legacy":
        return {"n_components": 4, "epsilon": 1e-3, "metric": "identity", "gating": "joint"}
    cfg: dict = {}
    for part in name.split("-"):
        if part.startswith("K") and part[1:].isdigit():
            cfg["n_components"] = int(part[1:])
        elif part.startswith("eps"):
            cfg["epsilon"] = float(part[3:])
        elif part in ("identity", "learned"):
            cfg["metric"] = part
        elif part in ("joint", "state"):
            cfg["gating"] = part
        else:
            raise SystemExit(f"unknown configuration part {part!r} in {name!r}")
    return cfg


def run(path: Path, shapes, configs, seed: int = 0) -> dict:
    from handover_drake.ds import fit_stable_ds

    results: dict = {}
    for cname in configs:
        cfg = parse_config(cname)
        rows = {}
        print(f"\n{cname}: fit_stable_ds(X, Y, {', '.join(f'{k}={v}' for k, v in cfg.items())})")
        print(f"{'shape':<15}{'K':>3} {'eps 1/s':>8} {'metric':>8} {'gating':>6} {'train s':>8}"
              f" {'CPU s':>6}"
              f" {'vel RMSE':>9} {'DTW mm':>7} {'area mm2':>9} {'fin T':>6} {'fin 5T':>7}"
              f" {'probes':>6}")
        for shape in shapes:
            demos, X, Y = shape_data(path, shape)
            t0, c0 = time.perf_counter(), time.process_time()
            model = fit_stable_ds(X, Y, seed=seed, **cfg)
            t_train, c_train = time.perf_counter() - t0, time.process_time() - c0
            m = shape_metrics(model, demos, X, Y, seed=seed)
            m.update(train_s=t_train, train_cpu_s=c_train, K=model.n_components,
                     epsilon=model.info["epsilon"],
                     metric=model.info["metric"], gating=model.info["gating"],
                     margin=model.stability_margin())
            rows[shape] = m
            print(f"{shape:<15}{m['K']:>3} {m['epsilon']:>8.3g} {m['metric']:>8} "
                  f"{m['gating']:>6} {t_train:>8.2f} {c_train:>6.2f} {m['vel_rmse']:>9.2f} "
                  f"{m['dtw']:>7.2f} "
                  f"{m['area']:>9.1f} {m['final_T']:>6.2f} {m['final_5T']:>7.3f} "
                  f"{m['probes_unconverged']:>6}", flush=True)
        keys = ("train_s", "train_cpu_s", "vel_rmse", "dtw", "area", "final_T", "final_5T")
        mean = {k: float(np.mean([r[k] for r in rows.values()])) for k in keys}
        mean["probes_unconverged"] = int(sum(r["probes_unconverged"] for r in rows.values()))
        print(f"{'mean':<15}{'':>3} {'':>8} {'':>8} {'':>6} {mean['train_s']:>8.2f} "
              f"{mean['train_cpu_s']:>6.2f} "
              f"{mean['vel_rmse']:>9.2f} {mean['dtw']:>7.2f} {mean['area']:>9.1f} "
              f"{mean['final_T']:>6.2f} {mean['final_5T']:>7.3f} "
              f"{mean['probes_unconverged']:>6} of {N_PROBES * len(rows)}")
        results[cname] = {"config": cfg, "shapes": rows, "mean": mean}
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lasa", type=Path, default=None,
                    help="folder of the LASA .mat files (not shipped with this package)")
    ap.add_argument("--shapes", default=",".join(SHAPES))
    ap.add_argument("--configs", default="default,identity,learned-joint,learned-state,legacy",
                    help="comma-separated learner configurations (see the module docstring)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    shapes = [s for s in args.shapes.split(",") if s]
    if args.lasa is None and os.environ.get("LASA_DATA"):
        args.lasa = Path(os.environ["LASA_DATA"])
    if args.lasa is None:
        print("bench_lasa: skipped - no LASA data given. The LASA handwriting set is not "
              "redistributed with this package; pass --lasa PATH (a folder of Angle.mat, "
              "CShape.mat, ...) or set LASA_DATA.")
        return 0
    present = [s for s in shapes if (args.lasa / f"{s}.mat").is_file()]
    if not present:
        print(f"bench_lasa: skipped - none of {', '.join(shapes)} (.mat) found in {args.lasa}")
        return 0
    missing = sorted(set(shapes) - set(present))
    if missing:
        print(f"bench_lasa: {', '.join(missing)} not found in {args.lasa}; running the others")
    print(f"LASA handwriting from {args.lasa}: {len(present)} shapes, 7 demonstrations each, mm")
    res = run(args.lasa, present, [c for c in args.configs.split(",") if c], seed=args.seed)
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, res)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
