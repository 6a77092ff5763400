"""Learning time and evaluation speed of the stable GMR DS (issue targets in brackets).

    .venv/bin/python benchmarks/bench_learning.py [--repeats 3] [--seds-repeats 1]
        [--seds-iterations 100] [--quick] [--json out/bench_learning.json]

Learning (d = 6, K ∈ {4, 8, 12}, N ∈ {2000, 10000}): the same EM mixture (scikit-learn) is
used by three learners -- plain GMR (unconstrained, the accuracy and time reference),
``sdp`` (gains by one SDP, Clarabel) and ``seds`` (all parameters, SNOPT, warm-started
from sdp). Times are medians over repeats: set-up (sufficient statistics + program) and
solve; "x GMR" columns are ratios to the unconstrained GMR of the same repeat (time:
EM + closed form; RMSE: its training velocity RMSE). seds runs on the first
``--seds-repeats`` repeats only, so its medians may cover other subsamples than sdp's.
[sdp, K = 8, N = 10000: solve < 0.1 s]

Evaluation (K = 8, d = 6): ``predict_one`` for one state [< 20 µs] and ``predict`` for a
batch of 10⁵ states [> 10⁶ states/s], against a direct evaluation with
``scipy.stats.multivariate_normal`` densities measured in the same run.

Data: the real 6-D kinesthetic demonstrations of ``data/robottasks`` (all four
tasks, target-frame pairs, positions cm -> m, 100 Hz assumed) when present, otherwise a
SYNTHETIC nonlinear 6-D field (said so in the output).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import timeit
from pathlib import Path

import numpy as np

from handover_drake import geometry as g
from handover_drake.ds import GMRDynamicalSystem
from handover_drake.ds.mixtures import complete_joint_gaussian, fit_joint_gmm, state_marginal
from handover_drake.ds.pairs import velocity_rmse
from handover_drake.ds.sdp_gains import solve_gains_sdp
from handover_drake.ds.seds import solve_seds

DATA = Path(__file__).resolve().parents[1] / "data" / "robottasks"
TASKS = ("pouring", "openbox", "bottle2shelf", "platestandingtolying")


def task_pairs(task, data=None):
    """Target-frame pairs (ξ, V̂) of one RoboTasks task, with its demonstration labels and
    the target poses (each demonstration's final pose)."""
    X, Y, ids, targets = [], [], [], []
    for i, demo in enumerate(np.load((data or DATA) / f"{task}.npy")):
        p = demo[:, :3] / 100.0
        Q = g.make_sign_continuous(g.as_unit_quaternions(demo[:, 3:]))
        V = g.moving_average(g.twists_from_poses(np.arange(len(p)) / 100.0, p, Q), 5)
        R_d = g.quaternion_to_rotation_matrix(Q[-1])
        X.append(g.target_frame_state(p[:-1], Q[:-1], p[-1], Q[-1]))
        Y.append(np.concatenate([V[:, :3] @ R_d, V[:, 3:] @ R_d], axis=1))
        ids.append(np.full(len(p) - 1, i))
        targets.append((p[-1], Q[-1]))
    return np.concatenate(X), np.concatenate(Y), np.concatenate(ids), targets


def reproduction_errors(model, X, ids, dt=0.01, n_points=200):
    """From each demonstration's first state, ``ξ̇ = f̂(ξ)`` by explicit Euler (``dt``, the
    recording's 100 Hz) for its duration: the mean position distance along the DTW
    alignment with the recording (both thinned to ``n_points``) and the final position
    error, means over the demonstrations (m)."""
    import dtw as dtw_python

    dtws, finals = [], []
    for i in np.unique(ids):
        rec = X[ids == i]
        out = np.empty_like(rec)
        out[0] = rec[0]
        for n in range(1, len(rec)):
            out[n] = out[n - 1] + dt * model.predict(out[n - 1][None])[0]
        keep = np.linspace(0, len(rec) - 1, n_points).round().astype(int)
        cost = np.linalg.norm(out[keep, None, :3] - rec[None, keep, :3], axis=2)
        r = dtw_python.dtw(cost, step_pattern="symmetric2", keep_internals=False)
        dtws.append(float(np.mean(cost[r.index1, r.index2])))
        finals.append(float(np.linalg.norm(out[-1, :3] - rec[-1, :3])))
    return float(np.mean(dtws)), float(np.mean(finals))


def bench_robottasks(data=None, n_starts=1000, seed=0):
    """Every RoboTasks task with the learner's defaults: certified in its metric (and by the
    independent eigenvalue check), 1,000 random starts (±2 m, any orientation) reach
    ‖ξ‖ ≤ 10⁻³ (rolled out with dt = 0.03 s for up to 150 s); and the reproductions of the
    demonstrations (:func:`reproduction_errors`)."""
    from handover_drake.ds import PoseDS, fit_stable_ds, rollout
    from handover_drake.ds.stability import check_certificate

    rows = []
    print(f"{'task':<22} {'K':>3} {'eps 1/s':>8} {'metric':>8} {'gating':>6} {'train s':>7} "
          f"{'CPU s':>6} {'margin':>9} {'indep.':>6} {'vel RMSE':>8} {'DTW cm':>7} "
          f"{'final cm':>8} {'converged':>10}")
    for task in TASKS:
        X, Y, ids, targets = task_pairs(task, data)
        t0, c0 = time.perf_counter(), time.process_time()
        model = fit_stable_ds(X, Y, seed=seed, demo_ids=ids)
        t_fit, c_fit = time.perf_counter() - t0, time.process_time() - c0
        cert = check_certificate(model.gains, model.metric, model.info["epsilon"],
                                 model.offsets)
        rng = np.random.default_rng(seed)
        p_d, Q_d = targets[0]
        p0 = p_d + rng.uniform(-2.0, 2.0, size=(n_starts, 3))
        Q0 = rng.normal(size=(n_starts, 4))
        Q0 /= np.linalg.norm(Q0, axis=1, keepdims=True)
        r = rollout(PoseDS(model, mirroring=False), p0, Q0, (p_d, Q_d), dt=0.03,
                    duration=150.0, tol=1e-3)
        dtw_m, final_m = reproduction_errors(model, X, ids)
        row = {"task": task, "K": model.n_components, "epsilon": model.info["epsilon"],
               "metric": model.info["metric"], "gating": model.info["gating"],
               "train_s": t_fit, "cpu_s": c_fit, "margin": model.stability_margin(),
               "independent_check": bool(cert["passed"]), "rmse": model.info["rmse"],
               "converged": int(np.sum(r.converged)), "n_starts": n_starts,
               "reproduction_dtw_m": dtw_m, "reproduction_final_m": final_m}
        rows.append(row)
        print(f"{task:<22} {row['K']:>3} {row['epsilon']:>8.3g} {row['metric']:>8} "
              f"{row['gating']:>6} {t_fit:>7.2f} {c_fit:>6.2f} {row['margin']:>9.3g} "
              f"{'yes' if cert['passed'] else 'NO':>6} {row['rmse']:>8.4f} "
              f"{100 * dtw_m:>7.2f} {100 * final_m:>8.3f} "
              f"{row['converged']:>5}/{n_starts}", flush=True)
    return rows


def robottasks_pairs():
    pairs = [task_pairs(task) for task in TASKS]
    return (np.concatenate([X for X, _, _, _ in pairs]),
            np.concatenate([Y for _, Y, _, _ in pairs]),
            "real robottasks demonstrations (4 tasks)")


def synthetic_pairs(n=40_000, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, 6))
    A = -np.eye(6) + 0.8 * (np.roll(np.eye(6), 1, 1) - np.roll(np.eye(6), -1, 1))
    Y = X @ A.T * (1 + 0.5 * np.sin(2 * X[:, 1:2])) + 0.05 * rng.normal(size=X.shape)
    return X, Y, "SYNTHETIC 6-D field"


def gmr_from_em(gmm, d):
    priors, mu, cov = state_marginal(gmm, d)
    cross = gmm.covariances_[:, d:, :d]
    gains = np.linalg.solve(cov, np.swapaxes(cross, 1, 2)).transpose(0, 2, 1)
    offsets = gmm.means_[:, d:] - np.einsum("kij,kj->ki", gains, mu)
    return GMRDynamicalSystem(priors, mu, cov, gains, offsets)


def med(values):
    return statistics.median(values) if values else float("nan")


def bench_learning(X_all, Y_all, Ks, Ns, repeats, seds_repeats, seds_iterations):
    rows = []
    d = X_all.shape[1]
    for N in Ns:
        for K in Ks:
            rec = {m: {"setup": [], "solve": [], "total": [], "rmse": []}
                   for m in ("gmr", "sdp", "seds")}
            ratios = {"sdp": {"time": [], "rmse": []}, "seds": {"time": [], "rmse": []}}
            for rep in range(max(repeats, seds_repeats)):
                rng = np.random.default_rng(rep)
                idx = rng.choice(len(X_all), N, replace=False)
                X, Y = X_all[idx], Y_all[idx]
                t0 = time.perf_counter()
                gmm = fit_joint_gmm(X, Y, K, seed=rep)
                em = time.perf_counter() - t0
                t1 = time.perf_counter()
                gmr = gmr_from_em(gmm, d)
                gmr_time = em + time.perf_counter() - t1
                gmr_rmse = velocity_rmse(gmr, X, Y)["rmse"]
                rec["gmr"]["setup"].append(0.0)
                rec["gmr"]["solve"].append(gmr_time - em)
                rec["gmr"]["total"].append(gmr_time)
                rec["gmr"]["rmse"].append(gmr_rmse)
                priors, mu, cov = state_marginal(gmm, d)
                h = GMRDynamicalSystem(priors, mu, cov, np.zeros((K, d, d))).responsibilities(X)
                t2 = time.perf_counter()
                gains, rep_sdp = solve_gains_sdp(h, X, Y, epsilon=1e-3)
                sdp_total = em + (time.perf_counter() - t2)
                sdp = complete_joint_gaussian(priors, mu, cov, gains, X, Y)
                if rep < repeats:
                    rec["sdp"]["setup"].append(time.perf_counter() - t2 - rep_sdp["solve_time"])
                    rec["sdp"]["solve"].append(rep_sdp["solve_time"])
                    rec["sdp"]["total"].append(sdp_total)
                    rec["sdp"]["rmse"].append(velocity_rmse(sdp, X, Y)["rmse"])
                    ratios["sdp"]["time"].append(sdp_total / gmr_time)
                    ratios["sdp"]["rmse"].append(rec["sdp"]["rmse"][-1] / gmr_rmse)
                if rep < seds_repeats:
                    t3 = time.perf_counter()
                    pr, m, c, A, rep_seds = solve_seds(sdp, X, Y, epsilon=1e-3,
                                                       max_iterations=seds_iterations)
                    seds_total = sdp_total + (time.perf_counter() - t3)
                    seds = complete_joint_gaussian(pr, m, c, A, X, Y)
                    rec["seds"]["setup"].append(rep_seds["setup_time"])
                    rec["seds"]["solve"].append(rep_seds["solve_time"])
                    rec["seds"]["total"].append(seds_total)
                    rec["seds"]["rmse"].append(velocity_rmse(seds, X, Y)["rmse"])
                    ratios["seds"]["time"].append(seds_total / gmr_time)
                    ratios["seds"]["rmse"].append(rec["seds"]["rmse"][-1] / gmr_rmse)
            for method in ("gmr", "sdp", "seds"):
                r = rec[method]
                rows.append({
                    "method": method, "K": K, "N": N, "n": len(r["total"]),
                    "setup_s": med(r["setup"]), "solve_s": med(r["solve"]),
                    "total_s": med(r["total"]), "rmse": med(r["rmse"]),
                    "time_x_gmr": 1.0 if method == "gmr" else med(ratios[method]["time"]),
                    "rmse_x_gmr": 1.0 if method == "gmr" else med(ratios[method]["rmse"]),
                })
                _print_row(rows[-1])
    return rows


def _print_header():
    print(f"{'method':6s} {'K':>3s} {'N':>6s} {'n':>2s} {'set-up ms':>10s} {'solve ms':>10s} "
          f"{'total s':>8s} {'x GMR':>7s} {'RMSE':>8s} {'RMSE x GMR':>10s}")


def _print_row(r):
    print(f"{r['method']:6s} {r['K']:3d} {r['N']:6d} {r['n']:2d} {r['setup_s'] * 1e3:10.1f} "
          f"{r['solve_s'] * 1e3:10.1f} {r['total_s']:8.2f} {r['time_x_gmr']:7.2f} "
          f"{r['rmse']:8.4f} {r['rmse_x_gmr']:10.3f}", flush=True)


def naive_predict(model, X):
    from scipy.stats import multivariate_normal

    dens = np.stack([model.priors[k] * multivariate_normal(model.means[k], model.covariances[k])
                     .pdf(X) for k in range(model.n_components)], axis=-1).reshape(len(X), -1)
    h = dens / dens.sum(axis=1, keepdims=True)
    return np.einsum("nk,kij,nj->ni", h, model.gains, X)


def log_space_reference(model, X):
    from scipy.special import logsumexp
    from scipy.stats import multivariate_normal

    lp = np.stack([np.log(model.priors[k]) + multivariate_normal(
        model.means[k], model.covariances[k]).logpdf(X) for k in range(model.n_components)], 1)
    h = np.exp(lp - logsumexp(lp, axis=1, keepdims=True))
    return np.einsum("nk,kij,nj->ni", h, model.gains, X)


def bench_evaluation(X, Y, repeats=5):
    gmm = fit_joint_gmm(X[:10_000], Y[:10_000], 8, seed=0)
    priors, mu, cov = state_marginal(gmm, 6)
    h = GMRDynamicalSystem(priors, mu, cov, np.zeros((8, 6, 6))).responsibilities(X[:10_000])
    gains, _ = solve_gains_sdp(h, X[:10_000], Y[:10_000])
    model = complete_joint_gaussian(priors, mu, cov, gains, X[:10_000], Y[:10_000])
    x = np.ascontiguousarray(X[123])
    n = 20_000
    one = [t / n for t in timeit.repeat(lambda: model.predict_one(x), number=n, repeat=repeats)]
    naive_one = [t / 200 for t in timeit.repeat(lambda: naive_predict(model, x[None]),
                                                number=200, repeat=repeats)]
    rng = np.random.default_rng(0)
    B = X[rng.choice(len(X), 100_000, replace=True)] + 0.01 * rng.normal(size=(100_000, 6))
    batch = timeit.repeat(lambda: model.predict(B), number=1, repeat=repeats)
    with np.errstate(all="ignore"):
        naive_batch = timeit.repeat(lambda: naive_predict(model, B), number=1, repeat=repeats)
    with np.errstate(all="ignore"):
        naive = naive_predict(model, B[:10_000])
    n_nan = int((~np.all(np.isfinite(naive), axis=1)).sum())
    err = np.abs(model.predict(B[:10_000]) - log_space_reference(model, B[:10_000])).max()
    res = {
        "predict_one_us": med(one) * 1e6,
        "naive_one_us": med(naive_one) * 1e6,
        "batch_states_per_s": 1e5 / med(batch),
        "naive_batch_states_per_s": 1e5 / med(naive_batch),
        "max_abs_difference_to_log_space_reference": float(err),
        "naive_nan_states_of_10000": n_nan,
    }
    print(f"{'evaluation (K=8, d=6)':28s} {'median':>14s} {'naive scipy':>14s} {'speed-up':>9s}")
    print(f"{'one state (predict_one)':28s} {res['predict_one_us']:11.2f} µs "
          f"{res['naive_one_us']:11.2f} µs {res['naive_one_us'] / res['predict_one_us']:9.1f}"
          f"   [target < 20 µs]")
    print(f"{'batch of 1e5 (predict)':28s} {res['batch_states_per_s'] / 1e6:9.2f} M/s "
          f"{res['naive_batch_states_per_s'] / 1e6:9.2f} M/s "
          f"{res['batch_states_per_s'] / res['naive_batch_states_per_s']:9.1f}"
          f"   [target > 1 M states/s]")
    print(f"(max |difference| to a scipy logpdf + logsumexp reference: {err:.2g}; the naive "
          f"densities give NaN for {n_nan} of 10000 states, where all of them underflow)")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seds-repeats", type=int, default=1)
    ap.add_argument("--seds-iterations", type=int, default=100)
    ap.add_argument("--quick", action="store_true", help="K = 8 and N = 10000 only")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--no-robottasks", action="store_true",
                    help="skip the RoboTasks certification and 1,000-start check")
    args = ap.parse_args(argv)
    X, Y, source = robottasks_pairs() if DATA.is_dir() else synthetic_pairs()
    print(f"data: {source}, {len(X)} pairs; EM by scikit-learn, sdp by Clarabel, seds by "
          f"SNOPT ({args.seds_iterations} major iterations max)")
    Ks, Ns = ((8,), (10_000,)) if args.quick else ((4, 8, 12), (2_000, 10_000))
    _print_header()
    rows = bench_learning(X, Y, Ks, Ns, args.repeats, args.seds_repeats, args.seds_iterations)
    target = [r for r in rows if r["method"] == "sdp" and r["K"] == 8 and r["N"] == 10_000]
    if target:
        print(f"sdp K=8 N=10000 solve {target[0]['solve_s'] * 1e3:.1f} ms [target < 100 ms]")
    print()
    ev = bench_evaluation(X, Y)
    tasks = None
    if DATA.is_dir() and not args.no_robottasks:
        print(f"\nRoboTasks 6-D with the learner's defaults (fit_stable_ds(X, Y, demo_ids=...)), "
              f"data {DATA} [every task certified, 1000/1000 converged]")
        tasks = bench_robottasks()
    if args.json:
        from handover_drake.fileio import write_json

        write_json(args.json, {"data": source, "learning": rows, "evaluation": ev,
                               "robottasks": tasks})
    return 0


if __name__ == "__main__":
    sys.exit(main())
