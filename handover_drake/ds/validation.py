"""Validation on held-out demonstrations: folds, rollouts and their score against the
recording (the criterion of :func:`~handover_drake.ds.selection.select_hyperparameters`)."""

from __future__ import annotations

from itertools import pairwise

import dtw as dtw_python
import numpy as np

from handover_drake.ds.demonstrations import data_rate, demonstration_slices
from handover_drake.ds.gmr import one_blas_thread
from handover_drake.ds.pairs import evenly_spaced_indices

#: The band around the recorded speed, as a fraction of it, inside which the rollout's
#: speed is not penalised (:func:`speed_profile_error`).
SPEED_TOLERANCE = 0.5


def dtw_mean_distance(a, b, n_max: int = 80) -> float:
    """Mean Euclidean distance along the DTW alignment of two paths (each thinned to
    at most ``n_max`` points)."""
    a = a[np.linspace(0, len(a) - 1, min(len(a), n_max)).round().astype(int)]
    b = b[np.linspace(0, len(b) - 1, min(len(b), n_max)).round().astype(int)]
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    r = dtw_python.dtw(cost, step_pattern="symmetric2", keep_internals=False)
    return float(np.mean(cost[r.index1, r.index2]))


def rollout_score(model, trajectories, dt: float, disturbances=None, max_step=None) -> dict:
    """Validation score of ``model`` on held-out trajectories of states (list of (n_i, d)).

    ``ξ̇ = f̂(ξ) - u(t)`` is integrated by explicit Euler from each trajectory's first state
    for its own duration (``u`` the recorded target velocity in the target frame, per
    sample, for a moving receiver; zero for a fixed target), sampled at the recording's
    instants. The score, in state units, is the mean over the trajectories of

    * ``dtw`` - the DTW distance (:func:`dtw_mean_distance`) to the recorded states: the
      path, whatever its timing;
    * ``final`` - the final error ``‖ξ(T) - ξ_rec(T)‖`` (the tracking error for a moving
      target);
    * ``speed`` - the speed profile's error (:func:`speed_profile_error`): how far the
      rollout's speed leaves a band around the recorded speed, integrated over time. The
      demonstrated speed, which neither the path nor the end can see: a DS much faster
      than the demonstrations follows their path and reaches their end too.
    """
    n = [len(tr) for tr in trajectories]
    M, d, L = len(trajectories), trajectories[0].shape[1], max(n)
    sub = 1 if max_step is None else max(1, int(np.ceil(dt / max_step - 1e-9)))
    h = dt / sub
    x = np.stack([tr[0] for tr in trajectories])
    U = np.zeros((L, M, d))
    if disturbances is not None:
        for j, u in enumerate(disturbances):
            U[: len(u), j] = u
    out = np.empty((L, M, d))
    out[0] = x
    diverged = {"score": float("inf"), "dtw": float("inf"), "final": float("inf"),
                "speed": float("inf")}
    with one_blas_thread():
        for i in range(1, L):
            for _ in range(sub):
                x = x + h * (model.predict(x) - U[i - 1])
                if not np.all(np.isfinite(x)):  # explicit Euler left the model's range
                    return diverged
            out[i] = x
    dtws = [dtw_mean_distance(out[: n[j], j], trajectories[j]) for j in range(M)]
    finals = [float(np.linalg.norm(out[n[j] - 1, j] - trajectories[j][-1])) for j in range(M)]
    speeds = [speed_profile_error(out[: n[j], j], trajectories[j]) for j in range(M)]
    parts = {"dtw": float(np.mean(dtws)), "final": float(np.mean(finals)),
             "speed": float(np.mean(speeds))}
    return {"score": parts["dtw"] + parts["final"] + parts["speed"], **parts}


def speed_profile_error(a, b, tolerance: float = SPEED_TOLERANCE) -> float:
    """``∫ max(0, |s_a - s_b| - tolerance · s_b) dt`` of a path ``a`` against a recording
    ``b`` sampled at the same instants (``s`` the speeds): the sum over the steps of the
    part of the step-length difference outside ``±tolerance`` of the recorded step, in the
    paths' units. The band asks for the demonstrated speed without asking for its timing
    to the sample (demonstrations of one motion differ in speed)."""
    sa = np.linalg.norm(np.diff(a, axis=0), axis=1)
    sb = np.linalg.norm(np.diff(b, axis=0), axis=1)
    return float(np.sum(np.maximum(0.0, np.abs(sa - sb) - tolerance * sb)))


def subsample_trajectory(states, target_velocity, dt: float, max_points: int):
    """Every s-th state of a trajectory (and its last), so that at most about
    ``max_points`` remain, with the target velocity averaged over each kept step (its
    integral is kept) and the step ``s·dt``: ``(states, target_velocity, dt)``."""
    s = max(1, int(np.ceil(len(states) / max_points)))
    if s == 1:
        return states, target_velocity, dt
    idx = np.arange(0, len(states), s)
    if idx[-1] != len(states) - 1:
        idx = np.r_[idx, len(states) - 1]
    u = target_velocity
    mean_u = None if u is None else np.stack([u[a:b].mean(axis=0) for a, b in pairwise(idx)])
    return states[idx], mean_u, dt * s


class HeldOutFolds:
    """Folds of held-out demonstrations for
    :func:`~handover_drake.ds.selection.select_hyperparameters`.

    The demonstrations (``demo_ids``) are dealt into ``n_folds`` folds by ``groups``
    (whole groups per fold). Each fold keeps the indices of the training pairs of the other
    folds (at most ``max_fit_samples``, evenly spaced) and its held-out trajectories
    (those of at least 3 states, each subsampled to about ``n_points`` states, at most
    ``max_demos`` of them evenly spaced), with the receiver's velocity where it moves.
    """

    def __init__(self, X, Y, demo_ids, groups, target_velocity, dt, n_folds, max_fit_samples,
                 n_points, max_demos=40):
        self.X, self.Y = X, Y
        segs = demonstration_slices(demo_ids)
        group_of = [groups[sl.start] for sl in segs]
        names = sorted(set(group_of), key=str)
        F = min(int(n_folds), len(names))
        fold_of_group = {g: i % F for i, g in enumerate(names)}
        self.folds = []
        self.rate = data_rate(X, Y)
        for f in range(F):
            train_mask = np.ones(len(X), bool)
            trajs, dists, dts = [], [], []
            for sl, g in zip(segs, group_of, strict=True):
                if fold_of_group[g] != f:
                    continue
                train_mask[sl] = False
                if sl.stop - sl.start < 3:
                    continue
                u = None if target_velocity is None else target_velocity[sl]
                tr, uu, dtt = subsample_trajectory(X[sl], u, dt, n_points)
                trajs.append(tr)
                dists.append(uu)
                dts.append(dtt)
            idx = np.flatnonzero(train_mask)
            idx = idx[evenly_spaced_indices(idx.size, max_fit_samples)]
            if not trajs or idx.size == 0:
                continue
            keep = evenly_spaced_indices(len(trajs), max_demos)
            self.folds.append({
                "train": idx, "trajectories": [trajs[j] for j in keep],
                "dt": [dts[j] for j in keep],
                "disturbances": None if target_velocity is None else [dists[j] for j in keep],
            })
        self.max_step = 0.1 / max(self.rate, 1e-9)

    def score(self, make_model) -> dict:
        """Mean validation score over the folds of the model ``make_model(fold_index, idx)``
        (``idx`` the fold's training pairs), the held-out trajectories of one step rolled
        out together; also the means of its parts (``dtw``, ``final``, ``speed``)."""
        scores, parts_mean = [], {"dtw": [], "final": [], "speed": []}
        for i, fold in enumerate(self.folds):
            model = make_model(i, fold["train"])
            parts = []
            for dtt in sorted(set(fold["dt"])):
                sel = [j for j, v in enumerate(fold["dt"]) if v == dtt]
                trajs = [fold["trajectories"][j] for j in sel]
                dist = (None if fold["disturbances"] is None
                        else [fold["disturbances"][j] for j in sel])
                r = rollout_score(model, trajs, dtt, dist, self.max_step)
                parts.append((r, len(sel)))
            n = sum(b for _, b in parts)
            scores.append(sum(r["score"] * b for r, b in parts) / n)
            for key, values in parts_mean.items():
                values.append(sum(r[key] * b for r, b in parts) / n)
        return {"score": float(np.mean(scores)), "folds": [float(v) for v in scores],
                **{key: float(np.mean(v)) for key, v in parts_mean.items()}}
