"""The paper's evaluation experiments (section 4.3) and a moving-target test on real people.

* :func:`table1` — roll the model out from the initial pose of every training and
  every test demonstration to its fixed target and report M1-M3 on both sets (Table 1).
* :func:`figure5` — the demonstrations that start in the untrained half-space
  ``x̂ > 0``, rolled out with mirroring off and on (Fig. 5).
* :func:`moving_target_experiment` — recorded human-human handovers (the STL KTH set:
  positions only, both hands move): the giver's position DS is rolled out from the
  recorded giver start with the recorded taker hand (time-interpolated) as its moving
  target and compared with the recorded giver path by the position-only metrics,
  against a linear DS ``V = −ξ`` and an unconstrained GMR, all trained/tested on the
  same split (by participant pair).

Every rollout is integrated with a step of at most ``max_step`` seconds and sampled at
the demonstration's own rate, for the demonstration's duration times
``duration_factor``, so DTW compares equally dense trajectories.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from handover_drake import geometry
from handover_drake.data import (
    Demonstration,
    load_demonstrations,
    load_training_set,
    prepare,
    training_pairs,
)
from handover_drake.data.presets import PRESETS, preset_demonstrations
from handover_drake.ds import PoseDS, fit_stable_ds, fit_unconstrained_gmr, rollout
from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.ds.learning import METHOD_NAMES
from handover_drake.ds.pose_ds import Rollout
from handover_drake.errors import DataError, HandoverError
from handover_drake.evaluation import figures as fg
from handover_drake.evaluation.figures import plot_simulation_cases, save_figure
from handover_drake.evaluation.metrics import (
    REST_SPEED,
    Metrics,
    Trajectory,
    compare_trajectories,
    demonstration_trajectory,
    distance_metrics,
    trajectory_in_target_frame,
)
from handover_drake.evaluation.mirroring import (
    pose_trajectory_from_demonstration,
    validate_mirroring,
)
from handover_drake.fileio import write_json
from handover_drake.geometry import IDENTITY_QUATERNION
from handover_drake.scenario import Scenario, load_scenario, preset_names
from handover_drake.scenario.approach import approach_end, hand_speeds, smoothed
from handover_drake.scenario.config import ReceiverConfig
from handover_drake.scenario.simulate import simulate

#: Largest integration step of the rollouts (s).
MAX_STEP = 0.01

#: Fixed-target rollouts (Table 1, Fig. 5) last up to this many times their demonstration.
FIXED_TARGET_DURATION_FACTOR = 2.0

#: Moving-average window of the demonstrations' finite-difference velocities (section 4.1).
FILTER_WINDOW = 5


# ---------------------------------------------------------------------------
# Rollouts from demonstrations
# ---------------------------------------------------------------------------


def _target_samples(demo):
    """Per-sample target positions (N, 3) and quaternions (N, 4) of a demonstration."""
    tp = np.broadcast_to(np.asarray(demo.target_p, float), demo.p.shape)
    tq = IDENTITY_QUATERNION if demo.target_Q is None else np.asarray(demo.target_Q, float)
    return tp, np.broadcast_to(tq, (demo.p.shape[0], 4))


def interpolated_target(t, target_p, target_Q=None) -> Callable:
    """A moving target ``τ -> (p_d, Q_d)`` from samples: positions interpolated linearly in
    time (held before the first and after the last sample); orientations taken at the
    nearest earlier sample (identity if ``target_Q`` is None)."""
    t = np.asarray(t, float)
    tp = np.asarray(target_p, float)
    tq = None if target_Q is None else np.asarray(target_Q, float)

    def target(tau):
        p = np.array([np.interp(tau, t, tp[:, j]) for j in range(3)])
        if tq is None:
            return p, IDENTITY_QUATERNION
        k = int(np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 1))
        return p, tq[k]

    return target


def _target_function(demo, moving_target: bool) -> Callable:
    tp, tq = _target_samples(demo)
    if moving_target and demo.moving_target:
        return interpolated_target(demo.t - demo.t[0], tp, tq)
    p0, q0 = tp[0].copy(), tq[0].copy()
    return lambda tau: (p0, q0)


def rollout_demonstrations(
    pose_ds, demos: Sequence, *, duration_factor: float = 1.0, max_step: float = MAX_STEP,
    moving_target: bool = True, stop_at_human_end: bool = False,
) -> list[Rollout]:
    """Roll ``pose_ds`` out from each demonstration's initial pose toward its target.

    Returns one :class:`~handover_drake.ds.Rollout` per demonstration, sampled at the
    demonstration's time stamps (relative to its start).

    A fixed target is used as it is; a per-sample target (a moving receiver hand) is
    interpolated in time (:func:`interpolated_target`), or, with ``moving_target=False``,
    frozen at its first sample. Each rollout lasts ``duration_factor`` times its
    demonstration; with ``stop_at_human_end`` it ends earlier, at the first sample as
    close to the target as the demonstration's last one (at least 1 mm), so a model
    slower than the human is compared over its whole path, not cut off mid-way.
    Demonstrations with the same sample period are rolled out as one vectorised batch.
    """
    if not demos:
        return []
    if not duration_factor > 0:
        raise HandoverError(f"duration_factor must be positive; got {duration_factor}")
    periods = [float(np.median(np.diff(d.t))) for d in demos]
    groups: dict[float, list[int]] = {}
    for i, h in enumerate(periods):
        groups.setdefault(round(h, 9), []).append(i)
    out: list[Rollout | None] = [None] * len(demos)
    for h, idx in groups.items():
        m = max(1, int(np.ceil(h / max_step - 1e-9)))
        dt = h / m
        ds = [demos[i] for i in idx]
        n_out = [max(round(duration_factor * (d.t[-1] - d.t[0]) / h) + 1, 2) for d in ds]
        fns = [_target_function(d, moving_target) for d in ds]

        def batch_target(tau, fns=fns):
            pq = [f(tau) for f in fns]
            return np.stack([a for a, _ in pq]), np.stack([b for _, b in pq])

        p0 = np.stack([d.p[0] for d in ds])
        Q0 = np.stack([
            IDENTITY_QUATERNION if d.Q is None else d.Q[0] for d in ds
        ])
        r = rollout(pose_ds, p0, Q0, batch_target, dt=dt, duration=(max(n_out) - 1) * h)
        for j, i in enumerate(idx):
            stop = (n_out[j] - 1) * m + 1
            if stop_at_human_end:
                d = ds[j]
                tp, _ = _target_samples(d)
                reach = max(float(np.linalg.norm(d.p[-1] - tp[-1])), 1e-3)
                gap = np.linalg.norm(r.p[:stop:m, j] - r.target_p[:stop:m, j], axis=1)
                hit = np.flatnonzero(gap <= reach)
                if hit.size:
                    stop = max(int(hit[0]), 1) * m + 1
            sl = slice(0, stop, m)
            out[i] = Rollout(
                t=r.t[sl], p=r.p[sl, j], Q=r.Q[sl, j], V=r.V[sl, j],
                target_p=r.target_p[sl, j], target_Q=r.target_Q[sl, j], xi=r.xi[sl, j],
            )
    return out  # type: ignore[return-value]


def rollout_trajectory(r: Rollout, position_only: bool) -> Trajectory:
    """The :class:`Trajectory` of a rollout (target-frame poses, world-frame twists)."""
    if position_only:
        return trajectory_in_target_frame(r.t, r.p, None, r.V[:, :3], r.target_p, None)
    return trajectory_in_target_frame(r.t, r.p, r.Q, r.V, r.target_p, r.target_Q)


# ---------------------------------------------------------------------------
# Table 1 and Figure 5
# ---------------------------------------------------------------------------


@dataclass
class ModelEvaluation:
    """M1-M3 of one model on one set of demonstrations, with the paths for figures."""

    metrics: Metrics
    cases: list = field(default_factory=list, repr=False)
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = self.metrics.as_dict()
        d.update(self.extra)
        return d


def evaluate_model(
    pose_ds, demos: Sequence, *, filter_window: int = FILTER_WINDOW,
    rest_speed: float = REST_SPEED, duration_factor: float = 1.0, position_only: bool | None = None,
    moving_target: bool = True, stop_at_human_end: bool = False,
) -> ModelEvaluation:
    """Roll out from every demonstration's start, DTW-align with it, and average d₁-d₃.

    ``position_only`` defaults to whether the demonstrations lack orientations; a 6-D
    model can be scored on positions only by passing True.
    """
    demos = list(demos)
    if not demos:
        raise DataError("no demonstrations to evaluate on")
    if position_only is None:
        position_only = any(d.Q is None for d in demos) or getattr(pose_ds, "position_only", False)
    rolls = rollout_demonstrations(pose_ds, demos, duration_factor=duration_factor,
                                   moving_target=moving_target,
                                   stop_at_human_end=stop_at_human_end)
    comps, cases, gaps, ends = [], [], [], []
    for d, r in zip(demos, rolls, strict=True):
        human = demonstration_trajectory(d, filter_window)
        if position_only and not human.position_only:
            human = Trajectory(human.t, human.p, None, human.V[:, :3])
        learned = rollout_trajectory(r, position_only)
        c = compare_trajectories(learned, human, rest_speed=rest_speed, label=d.source)
        comps.append(c)
        i, j = c.alignment.index1, c.alignment.index2
        gaps.append(np.linalg.norm(learned.p[i] - human.p[j], axis=1))
        ends.append(float(np.linalg.norm(r.p[-1] - d.p[-1])))
        cases.append({
            "label": d.source,
            "gap_m": float(gaps[-1].mean()),
            "M1": float(c.d1.mean()),
            "start_x_hat": float(human.p[0, 0]),
            "human": (human.p, human.Q),
            "model": (learned.p, learned.Q),
            "world": {"giver": d.p, "target": r.target_p, "model": r.p},
        })
    gap = np.concatenate(gaps)
    extra = {
        "mean_aligned_position_gap_m": float(gap.mean()),
        "mean_final_position_error_m": float(np.mean(ends)),
    }
    return ModelEvaluation(distance_metrics(comps, position_only=position_only), cases, extra)


def table1(model, demos_train: Sequence, demos_test: Sequence, *, mirroring: bool = True,
           **kw) -> dict[str, ModelEvaluation]:
    """Table 1: M1-M3 of the model rolled out from every train and test demonstration.

    Fixed targets: each rollout runs up to :data:`FIXED_TARGET_DURATION_FACTOR` times
    its demonstration's duration and stops once as close to the target as the human
    ended (``stop_at_human_end``); keyword arguments go to :func:`evaluate_model`.
    """
    kw.setdefault("duration_factor", FIXED_TARGET_DURATION_FACTOR)
    kw.setdefault("stop_at_human_end", True)
    pose_ds = PoseDS(model, mirroring=mirroring)
    out = {"train": evaluate_model(pose_ds, demos_train, **kw)}
    if demos_test:
        out["test"] = evaluate_model(pose_ds, demos_test, **kw)
    return out


def untrained_side(demos: Sequence) -> list:
    """The demonstrations that start at ``x̂ > 0`` of their target frame (Fig. 5)."""
    return [d for d in demos if pose_trajectory_from_demonstration(d).p[0, 0] > 0.0]


def figure5(model, demos: Sequence, **kw) -> dict[str, ModelEvaluation]:
    """Fig. 5: demonstrations from the untrained half-space with mirroring off and on.

    Rollout settings as in :func:`table1`.
    """
    kw.setdefault("duration_factor", FIXED_TARGET_DURATION_FACTOR)
    kw.setdefault("stop_at_human_end", True)
    unseen = untrained_side(demos)
    if not unseen:
        raise DataError(
            "no demonstration starts in the untrained half-space x̂ > 0 of its target frame; "
            "Figure 5 needs at least one"
        )
    return {
        "mirroring_off": evaluate_model(PoseDS(model, mirroring=False), unseen, **kw),
        "mirroring_on": evaluate_model(PoseDS(model, mirroring=True), unseen, **kw),
    }


def figure5_cases(result: dict[str, ModelEvaluation], max_cases: int = 4) -> list[dict]:
    """Paths of :func:`figure5` in the form :func:`figures.plot_mirroring_paths` takes."""
    off, on = result["mirroring_off"].cases, result["mirroring_on"].cases
    return [
        {"human": a["human"][0], "mirroring_on": b["model"][0], "mirroring_off": a["model"][0]}
        for a, b in list(zip(off, on, strict=True))[:max_cases]
    ]


# ---------------------------------------------------------------------------
# Moving targets on real people (STL KTH handovers)
# ---------------------------------------------------------------------------


def linear_ds(dim: int = 3):
    """The linear baseline ``V = −ξ`` as a one-component GMR dynamical system."""
    eye = np.eye(dim)
    return GMRDynamicalSystem(
        priors=[1.0], means=np.zeros((1, dim)), covariances=eye[None], gains=-eye[None],
        info={"method": "linear", "description": "V = -xi"},
    )


_PAIR = re.compile(r"P(\d+)_S\d+_handover")

#: Row name of this package's stable learner (``method="sdp"``) in the moving-target results.
STABLE_LABEL = "stable GMR (EM + SDP gains)"


def participant_pair(demo) -> str:
    """The participant-pair id ``P<n>`` of an STL KTH handover file (its source name)."""
    m = _PAIR.search(str(demo.source))
    return f"P{m.group(1)}" if m else str(demo.source)


def split_by_pair(demos: Sequence, train_fraction: float = 0.5, seed: int = 0):
    """Split handovers into train/test by participant pair (no pair in both), seeded."""
    if not 0.0 < train_fraction < 1.0:
        raise HandoverError(f"train_fraction must be in (0, 1); got {train_fraction}")
    pairs = sorted({participant_pair(d) for d in demos})
    if len(pairs) < 2:
        raise DataError("need handovers of at least 2 participant pairs to split by pair")
    rng = np.random.default_rng(seed)
    n = min(max(1, round(train_fraction * len(pairs))), len(pairs) - 1)
    train_pairs = set(rng.choice(np.array(pairs), size=n, replace=False).tolist())
    train = [d for d in demos if participant_pair(d) in train_pairs]
    test = [d for d in demos if participant_pair(d) not in train_pairs]
    return train, test, sorted(train_pairs)


def moving_target_inputs(demos, filter_window: int = FILTER_WINDOW):
    """Training pairs of moving-target demonstrations with what the validation of
    :func:`~handover_drake.ds.fit_stable_ds` needs: ``(X, Y, demo_ids, groups,
    target_velocity)``. Groups are the participant pairs (the validation holds whole pairs
    out) and ``target_velocity`` the receiver hand's velocity, filtered as the giver's
    (so that ``ξ̇ = V − u``)."""
    X, Y = training_pairs(demos, filter_window)
    ids, groups, U = [], [], []
    for i, d in enumerate(demos):
        n = d.n_samples - 1
        ids.append(np.full(n, i))
        groups.append(np.full(n, participant_pair(d), dtype=object))
        u = np.diff(d.target_positions(), axis=0) / np.diff(d.t)[:, None]
        U.append(geometry.moving_average(u, max(min(filter_window, n), 1)))
    return X, Y, np.concatenate(ids), np.concatenate(groups), np.concatenate(U)


def _with_target_offset(demo, offset):
    return Demonstration(t=demo.t, p=demo.p, Q=None, target_p=np.asarray(demo.target_p) + offset,
                         target_Q=None, source=demo.source, meta=dict(demo.meta))


@dataclass
class MovingTargetResult:
    """The moving-target comparison: metrics per method on the same test handovers."""

    methods: dict[str, ModelEvaluation]
    info: dict

    def paired(self, reference: str | None = None) -> dict:
        """Per-handover comparison of ``reference`` with every other method on the same
        test handovers: the fraction where the reference's mean aligned position gap (and
        its M1) is smaller, and the mean gap difference (other − reference, m)."""
        reference = reference or self.info.get("stable_label", STABLE_LABEL)
        ref = self.methods[reference].cases
        out = {}
        for name, ev in self.methods.items():
            if name == reference:
                continue
            g_ref = np.array([c["gap_m"] for c in ref])
            g = np.array([c["gap_m"] for c in ev.cases])
            m_ref = np.array([c["M1"] for c in ref])
            m = np.array([c["M1"] for c in ev.cases])
            out[name] = {
                "fraction_reference_gap_smaller": float(np.mean(g_ref < g)),
                "fraction_reference_M1_smaller": float(np.mean(m_ref < m)),
                "mean_gap_difference_m": float(np.mean(g - g_ref)),
            }
        return out

    def as_dict(self) -> dict:
        return {"info": self.info, "methods": {k: v.as_dict() for k, v in self.methods.items()},
                "paired_vs_stable_ds": self.paired()}

    def figure_cases(self, max_cases: int = 4) -> list[dict]:
        names = list(self.methods)
        first = self.methods[names[0]].cases
        out = []
        for k in range(min(max_cases, len(first))):
            w = first[k]["world"]
            out.append({
                "label": first[k]["label"].rsplit("/", 1)[-1],
                "taker": w["target"] - self.info["target_offset_m"],
                "giver": w["giver"],
                "target": w["target"],
                "methods": {n: self.methods[n].cases[k]["world"]["model"] for n in names},
            })
        return out


def moving_target_experiment(
    path,
    *,
    train_fraction: float = 0.5,
    n_components="auto",
    seed: int = 0,
    max_train: int | None = None,
    max_test: int | None = None,
    method: str = "sdp",
    filter_window: int = FILTER_WINDOW,
    frozen_target_row: bool = True,
) -> MovingTargetResult:
    """The giver's position DS against a moving, recorded receiver hand (STL KTH set).

    1. Load the handovers (``format="stl"``), trim the still start and the padded end.
    2. Split by participant pair (``train_fraction`` of the pairs train, seeded).
    3. The giver's target is the taker's hand plus a constant offset: the mean final
       giver-minus-taker position over the training handovers (section 3's constant
       offset; it is not learned per handover).
    4. Fit on the training handovers' pairs ``(ξ = p − p_d(t), v)``: the stable DS
       (``fit_stable_ds``), the unconstrained GMR baseline (``fit_unconstrained_gmr``)
       with the same ``n_components``, and the linear baseline ``V = −ξ``.
    5. For every test handover roll each out from the recorded giver start toward the
       recorded taker hand (interpolated in time) for the recorded duration, and score
       it against the recorded giver path with the position-only M1-M3. With
       ``frozen_target_row`` the stable DS is also scored with the target frozen at the
       taker's initial hand position, to show what following the moving hand buys.
    """
    demos = [prepare(d) for d in load_demonstrations(path, "stl")]
    train, test, train_pairs = split_by_pair(demos, train_fraction, seed)
    rng = np.random.default_rng(seed)
    if max_train is not None and len(train) > max_train:
        train = [train[i] for i in sorted(rng.choice(len(train), max_train, replace=False))]
    if max_test is not None and len(test) > max_test:
        test = [test[i] for i in sorted(rng.choice(len(test), max_test, replace=False))]
    offset = np.mean([d.p[-1] - np.asarray(d.target_p)[-1] for d in train], axis=0)
    train = [_with_target_offset(d, offset) for d in train]
    test = [_with_target_offset(d, offset) for d in test]
    X, Y, ids, groups, U = moving_target_inputs(train, filter_window)

    label = METHOD_NAMES[method] if method != "sdp" else STABLE_LABEL
    stable = fit_stable_ds(X, Y, n_components=n_components, method=method, seed=seed,
                           demo_ids=ids, groups=groups, target_velocity=U)
    models = {
        label: stable,
        "unconstrained GMR": fit_unconstrained_gmr(X, Y, stable.n_components, seed=seed),
        "linear DS (V = -xi)": linear_ds(3),
    }
    methods = {
        name: evaluate_model(PoseDS(m, mirroring=False), test, filter_window=filter_window,
                             position_only=True)
        for name, m in models.items()
    }
    if frozen_target_row:
        methods["stable DS, target frozen at start"] = evaluate_model(
            PoseDS(models[label], mirroring=False), test,
            filter_window=filter_window, position_only=True, moving_target=False)
    info = {
        "path": str(path),
        "n_handovers": len(demos),
        "n_train": len(train),
        "n_test": len(test),
        "train_pairs": train_pairs,
        "n_training_pairs": int(X.shape[0]),
        "target_offset_m": offset,
        "n_components": stable.n_components,
        "n_components_requested": n_components,
        "stable_label": label,
        "epsilon": stable.info["epsilon"],
        "metric": stable.info["metric"],
        "gating": stable.info["gating"],
        "method": method,
        "seed": seed,
        "stability_margin": {k: float(m.stability_margin()) for k, m in models.items()},
    }
    return MovingTargetResult(methods, info)


def moving_target_splits(path, seeds=(0, 1, 2), *, first: MovingTargetResult | None = None,
                         **kw) -> dict:
    """:func:`moving_target_experiment` over several participant-pair splits (one per seed).

    Returns ``{"splits": [{seed, train_pairs, n_test, gap per method, paired fractions}],
    "mean_gap_m": {method: mean over splits}, "stable_ds_best_gap": how many splits the
    stable DS had the smallest mean aligned gap}`` — one split's ranking can hinge on which
    participants are tested, so the report shows this next to the main split. ``first``
    is an already computed result for ``seeds[0]``.
    """
    splits = []
    for k, seed in enumerate(seeds):
        r = first if (k == 0 and first is not None) else moving_target_experiment(
            path, seed=int(seed), **kw)
        gaps = {k: v.extra["mean_aligned_position_gap_m"] for k, v in r.methods.items()}
        splits.append({
            "seed": int(seed),
            "train_pairs": r.info["train_pairs"],
            "n_test": r.info["n_test"],
            "gap_m": gaps,
            "M1": {k: v.metrics.M1 for k, v in r.methods.items()},
            "paired_fraction_stable_ds_closer": {
                k: v["fraction_reference_gap_smaller"] for k, v in r.paired().items()},
        })
    names = list(splits[0]["gap_m"])
    ref = r.info.get("stable_label", STABLE_LABEL)
    return {
        "splits": splits,
        "mean_gap_m": {n: float(np.mean([s["gap_m"][n] for s in splits])) for n in names},
        "stable_ds_best_gap": int(sum(
            min(s["gap_m"], key=s["gap_m"].get) == ref for s in splits)),
    }


# ---------------------------------------------------------------------------
# Runners writing figures and summary.json (used by the CLI and the report)
# ---------------------------------------------------------------------------


def _row(ev: ModelEvaluation) -> dict:
    return ev.as_dict()


def run_evaluation(model, demos_train: Sequence, demos_test: Sequence, out=None, *,
                   source: str = "", figures: bool = True,
                   figure5_skipped: str | None = None) -> dict:
    """Table 1 and Figure 5 for ``model``; with ``out``, write figures and ``summary.json``.

    Returns the summary: ``table1`` (train/test M1-M3 and path gaps), ``figure5``
    (mirroring off/on on the test demonstrations that start at ``x̂ > 0``; absent if
    there are none, or when ``figure5_skipped`` gives a reason, e.g. a random split that
    left no side untrained), and the inputs. The figure objects are returned under
    ``"_figures"`` (not written to JSON).
    """
    t1 = table1(model, demos_train, demos_test)
    summary: dict = {
        "source": source,
        "model": {"dim": int(model.dim), "n_components": int(model.n_components),
                  "stability_margin": float(model.stability_margin()),
                  "method": model.info.get("method"),
                  "method_name": model.info.get("method_name")},
        "n_train": len(demos_train),
        "n_test": len(demos_test),
        "table1": {k: _row(v) for k, v in t1.items()},
    }
    figs = {}
    unseen = untrained_side(demos_test) if figure5_skipped is None else []
    f5 = figure5(model, demos_test) if unseen else None
    if f5 is not None:
        summary["figure5"] = {k: _row(v) for k, v in f5.items()}
    else:
        summary["figure5"] = None
        summary["figure5_skipped"] = figure5_skipped or "no test demonstration starts at x̂ > 0"
    if figures:
        figs["table1"] = fg.plot_metric_bars({k: v.as_dict() for k, v in t1.items()},
                                             title="Table 1: M1-M3 on the train and test sets")
        for name, ev in t1.items():
            pairs = [(c["human"], c["model"]) for c in ev.cases[:4]]
            every = max(len(pairs[0][0][0]) // 6, 1) if pairs and pairs[0][0][1] is not None else 0
            figs[f"paths_{name}"] = fg.plot_paths_3d(
                pairs, title=f"{name} set: human (dashed) and DS (solid), target frame",
                frames_every=every)
        if f5 is not None:
            figs["figure5"] = fg.plot_mirroring_paths(
                figure5_cases(f5), title="untrained half-space x̂ > 0: mirroring on vs off")
    if out is not None:
        _write(out, summary, figs)
    summary["_figures"] = figs
    return summary


def run_moving_target(path, out=None, *, figures: bool = True, **kw) -> dict:
    """:func:`moving_target_experiment`; with ``out``, write figures and ``summary.json``."""
    res = moving_target_experiment(path, **kw)
    summary = res.as_dict()
    summary["_result"] = res
    figs = {}
    if figures:
        figs["moving_target_metrics"] = fg.plot_metric_bars(
            {k: v.as_dict() for k, v in res.methods.items()},
            title="moving receiver hand (STL KTH, test pairs): position-only M1-M3")
        figs["moving_target_paths"] = fg.plot_moving_target_cases(res.figure_cases(4))
    if out is not None:
        _write(out, {k: v for k, v in summary.items() if k != "_result"}, figs)
    summary["_figures"] = figs
    return summary


def run_mirroring_validation(from_P, from_Pm, out=None, *, source: str = "",
                             figures: bool = True) -> dict:
    """:func:`~handover_drake.evaluation.mirroring.validate_mirroring` with figure and summary."""
    res = validate_mirroring(from_P, from_Pm)
    summary = {"source": source, **res.as_dict()}
    figs = {}
    if figures:
        figs["admissible_region"] = fg.plot_admissible_region(
            res, title=f"{source}: {res.inside_fraction:.0%} of mirrored samples inside "
                       f"(within-P: {res.within_inside_fraction:.0%})")
    if out is not None:
        _write(out, summary, figs)
    summary["_figures"] = figs
    summary["_result"] = res
    return summary


def simulation_cases(max_cases: int = 8) -> list:
    """The scenarios to simulate: the simulation layer's presets, or, while it has none,
    the three target cases of Table 2 with default settings."""
    names = list(preset_names())[:max_cases]
    if names:
        return [load_scenario(n) for n in names]
    return [
        Scenario(name=f"table2-{c}", target_case=c,
                 receiver=ReceiverConfig(behaviour="arm_ds" if c == "moving" else "fixed_site"))
        for c in ("moving", "mixed", "fixed")
    ]


def run_simulation_cases(out=None, *, model=None, max_cases: int = 8,
                         figures: bool = True) -> dict:
    """Simulate the scenario presets (Table 2 cases and the Fig. 12-14 variations) with the
    pose DS ``model`` (default: the shipped one); figures side by side, three per row.

    Returns the summary: one row per case (outcome, release time, timing). The
    :class:`~handover_drake.scenario.Scenario` objects are under ``"scenarios"`` and the
    figures under ``"_figures"`` (neither is written to JSON).
    """
    scenarios = simulation_cases(max_cases)
    presets = set(preset_names())
    results, rows = [], {}
    for sc in scenarios:
        r = simulate(sc, model=model)
        results.append(r)
        summ = r.summary()
        rows[sc.name] = {"description": sc.description or "–",
                         "target case": summ.get("target_case"),
                         "receiver": summ.get("receiver"), "success": summ.get("success"),
                         "release [s]": summ["events"].get("release"),
                         "simulated [s]": r.timing.get("simulated_s"),
                         "wall [s]": r.timing.get("wall_s")}
    figs, groups = {}, {}
    for k in range(0, len(results), 3):
        group = results[k:k + 3]
        name = f"simulation_{k // 3 + 1}"
        groups[name] = [r.scenario.name for r in group]
        if figures:
            figs[name] = plot_simulation_cases(group)
    by_name = {r.scenario.name: r for r in results}
    cases = [by_name[c] for c in TABLE2_CASES if c in by_name]
    if figures and len(cases) == len(TABLE2_CASES):
        figs.update(three_case_figures(cases))
    summary = {"cases": rows, "presets": [s.name for s in scenarios if s.name in presets],
               "n_success": sum(bool(r.success) for r in results), "figure_cases": groups,
               "table2_approach": {r.scenario.name: r.summary()["approach"] for r in cases}}
    if out is not None:
        _write(out, summary, figs)
    summary["_figures"] = figs
    summary["scenarios"] = scenarios
    return summary


# ---------------------------------------------------------------------------
# The three cases of Table 2 side by side (Fig. 7-10)
# ---------------------------------------------------------------------------

#: The presets of Table 2's cases 1-3, in the paper's order.
TABLE2_CASES = ("moving", "mixed", "fixed")
_CASE_TITLES = {"moving": "Case 1: moving target", "mixed": "Case 2: mixed target",
                "fixed": "Case 3: fixed target"}
GIVER_COLOUR, RECEIVER_COLOUR = "tab:blue", "tab:green"


def _approach_slice(result) -> slice:
    return slice(0, approach_end(result.logs["t"], result.events))


def _case_title(result) -> str:
    return _CASE_TITLES.get(result.scenario.name, result.scenario.name)


def _panels(n: int, rows: int = 1, projection=None, height: float = 4.2):
    fig = Figure(figsize=(4.6 * n, height * rows))
    axes = [[fig.add_subplot(rows, n, r * n + k + 1, projection=projection) for k in range(n)]
            for r in range(rows)]
    return fig, axes


def _paths_panel(ax, result, frames: bool) -> None:
    sl = _approach_slice(result)
    logs = result.logs
    for key, colour, label in (("giver_pose", GIVER_COLOUR, "giver hand"),
                               ("receiver_pose", RECEIVER_COLOUR, "receiver hand")):
        pose = np.asarray(logs[key])[sl]
        ax.plot(*pose[:, :3].T, color=colour, lw=1.5, label=label)
        ax.scatter(*pose[0, :3], color=colour, marker="o", s=18)
        if frames:  # the hand frame (x red, y green, z blue) every 0.15 s
            step = max(1, len(pose) // 10)
            R = geometry.quaternion_to_rotation_matrix(pose[::step, 3:])
            for axis, c in zip(range(3), ("r", "g", "b"), strict=True):
                ax.quiver(*pose[::step, :3].T, *R[:, :, axis].T, length=0.04, color=c,
                          lw=0.7, normalize=True)
    if result.scenario.target_case in ("mixed", "fixed"):
        site = np.asarray(result.scenario.exchange_site.xyz, float)
        ax.scatter(*site, color="gold", edgecolor="k", s=60, label="exchange site (giver)")
    if result.exchange_pose is not None:
        ax.scatter(*result.exchange_pose[:3], color="k", marker="x", s=40, label="joint grasp")
    both = np.vstack([np.asarray(logs[k])[sl, :3] for k in ("giver_pose", "receiver_pose")])
    centre, half = both.mean(axis=0), 0.55 * np.ptp(both, axis=0).max() + 0.02
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        set_lim(c - half, c + half)  # equal scales: the bends are seen as they are
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(_case_title(result), fontsize=10)


def plot_case_paths_with_frames(results):
    """Fig. 7: 3-D paths of both hands during the approach (start to joint grasp), with the
    hand frames along them, one panel per case (world frame, m)."""
    return _paths_figure(results, frames=True)


def plot_case_paths(results):
    """Fig. 8: 3-D paths of both hands during the approach, without frames, one panel per
    case, with the exchange site of cases 2-3 and the joint-grasp position (m)."""
    return _paths_figure(results, frames=False)


def _paths_figure(results, frames: bool):
    fig, (axes,) = _panels(len(results), projection="3d", height=4.6)
    for ax, r in zip(axes, results, strict=True):
        _paths_panel(ax, r, frames=frames)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def plot_case_speeds(results):
    """Fig. 9: Euclidean norms of the linear (m/s) and angular (rad/s) velocities of both
    hands from the plant's poses (50 ms moving average), one column per case; the joint
    grasp marked."""
    fig, (top, bottom) = _panels(len(results), rows=2, height=3.2)
    for k, r in enumerate(results):
        t = np.asarray(r.logs["t"])
        for key, colour, label in (("giver_pose", GIVER_COLOUR, "giver"),
                                   ("receiver_pose", RECEIVER_COLOUR, "receiver")):
            lin, ang = hand_speeds(t, r.logs[key])
            top[k].plot(t, smoothed(lin, t), color=colour, label=label)
            bottom[k].plot(t, smoothed(ang, t), color=colour, label=label)
        for ax in (top[k], bottom[k]):
            tj = r.events.get("joint_grasp", math.nan)
            if math.isfinite(tj):
                ax.axvline(tj, color="tab:orange", ls=":", lw=1, label="joint grasp")
            ax.set_xlabel("t [s]")
        top[k].set_title(_case_title(r), fontsize=10)
        top[k].set_ylabel("‖v‖ [m/s]")
        bottom[k].set_ylabel("‖ω‖ [rad/s]")
    top[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_case_wrist_forces(results):
    """Fig. 10: the force each wrist senses along gravity (N, gripper weight subtracted,
    positive while it carries the object) during the load transfer, one panel per case,
    with the joint grasp and the giver's release marked."""
    fig, (axes,) = _panels(len(results), height=3.4)
    for ax, r in zip(axes, results, strict=True):
        t = np.asarray(r.logs["t"])
        ax.plot(t, r.logs["giver_load"], color=GIVER_COLOUR, label="giver wrist")
        ax.plot(t, r.logs["receiver_load"], color=RECEIVER_COLOUR, label="receiver wrist")
        for name, style, colour in (("joint_grasp", ":", "tab:orange"),
                                    ("release", "--", "tab:red")):
            te = r.events.get(name, math.nan)
            if math.isfinite(te):
                ax.axvline(te, color=colour, ls=style, lw=1, label=name.replace("_", " "))
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("force along gravity [N]")
        ax.set_title(_case_title(r), fontsize=10)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def three_case_figures(results) -> dict:
    """The paper's Fig. 7-10 for Table 2's three cases (``results`` in case order)."""
    return {"fig7_paths_frames": plot_case_paths_with_frames(results),
            "fig8_paths": plot_case_paths(results),
            "fig9_speeds": plot_case_speeds(results),
            "fig10_wrist_forces": plot_case_wrist_forces(results)}


def _write(out, summary: dict, figs: dict) -> None:
    out = Path(out)
    names = {}
    for name, fig in figs.items():
        save_figure(fig, out / f"{name}.png")
        names[name] = f"{name}.png"
    write_json(out / "summary.json", {**summary, "figures": names})


def evaluation_demonstrations(data=None, format: str | None = None, *, seed: int = 0,
                              n_train: int | None = None, preset: str = "default",
                              split: str = "auto", with_info: bool = False):
    """Train/test demonstrations for :func:`run_evaluation` and a description of them.

    With ``data`` (a path) and ``format``: :func:`handover_drake.data.load_training_set`
    (preprocessed, split into the half-space ``x̂ < 0`` for training and the rest;
    ``split``: ``"auto"`` (that split if a demonstration starts in ``x̂ < 0``, else a seeded
    split of all), ``"half-space"`` or ``"random"``; the description says which).
    ``with_info`` adds a fourth item: the split made (``"half-space"`` or ``"random"``).
    Without: the train/test demonstrations of the training ``preset``
    (:func:`handover_drake.data.presets.preset_demonstrations`): by default the SYNTHETIC
    ones the shipped default model was trained on (from ``x̂ < 0`` and from anywhere, as
    section 4.1); ``preset="recorded"``: the recorded Vicon reaches, the test set being
    the held-out clips.
    """
    if data is None:
        train, test = preset_demonstrations(preset, seed=seed)
        kind = "RECORDED" if PRESETS[preset]["source"] == "recorded" else "SYNTHETIC"
        source = f"{kind}: preset_demonstrations({preset!r}, seed={seed})"
        return (train, test, source, "half-space") if with_info else (train, test, source)
    if format is None:
        raise DataError("--data needs --format (kth, stl, robottasks, lasa, csv or vicon)")
    choice = {"auto": "auto", "half-space": True, "random": False}
    if split not in choice:
        raise DataError(f"split must be one of {sorted(choice)}; got {split!r}")
    ts = load_training_set(data, format, seed=seed, n_train=n_train, half_space=choice[split])
    source = f"{data} ({format}; {ts.info['split']} split)"
    if ts.info.get("split_note"):
        source += f"; {ts.info['split_note']}"
    if with_info:
        return ts.demos_train, ts.demos_test, source, ts.info["split"]
    return ts.demos_train, ts.demos_test, source
