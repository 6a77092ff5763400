"""The paper's evaluation experiments (section 4.3), a moving-target test on real people
and the simulated cases; their figures are made by :mod:`.experiment_figures`.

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
* :func:`run_simulation_cases` — every scenario preset simulated.

Every rollout is integrated with a step of at most ``max_step`` seconds and sampled at
the demonstration's own rate, for the demonstration's duration times
``duration_factor``, so DTW compares equally dense trajectories.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from handover_drake.apps.experiment_figures import (
    demonstration_label,
    evaluation_figures,
    mirroring_figures,
    moving_target_figures,
    simulation_figures,
    simulation_groups,
    table2_results,
)
from handover_drake.data import (
    demonstration_state,
    load_demonstrations,
    load_training_set,
    prepare,
)
from handover_drake.data.moving_target import moving_target_inputs, offset_targets, split_by_pair
from handover_drake.data.preprocessing import DEFAULT_FILTER_WINDOW
from handover_drake.data.presets import PRESETS, preset_demonstrations
from handover_drake.ds import PoseDS, fit_stable_ds, fit_unconstrained_gmr, rollout
from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.ds.learning import METHOD_NAMES
from handover_drake.ds.pose_ds import Rollout
from handover_drake.errors import DataError, HandoverError
from handover_drake.evaluation.figures import save_figure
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
from handover_drake.scenario import load_scenario, preset_names
from handover_drake.scenario.simulate import simulate

#: Largest integration step of the rollouts (s).
MAX_STEP = 0.01

#: Fixed-target rollouts (Table 1, Fig. 5) last up to this many times their demonstration.
FIXED_TARGET_DURATION_FACTOR = 2.0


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
    for i, period in enumerate(periods):
        groups.setdefault(round(period, 9), []).append(i)
    out: list[Rollout | None] = [None] * len(demos)
    for period, indices in groups.items():
        substeps = max(1, int(np.ceil(period / max_step - 1e-9)))  # integration steps a sample
        batch = [demos[i] for i in indices]
        n_out = [max(round(duration_factor * (d.t[-1] - d.t[0]) / period) + 1, 2) for d in batch]
        targets = [_target_function(d, moving_target) for d in batch]

        def batch_target(tau, targets=targets):
            poses = [target(tau) for target in targets]
            return np.stack([p for p, _ in poses]), np.stack([q for _, q in poses])

        p0 = np.stack([d.p[0] for d in batch])
        Q0 = np.stack([IDENTITY_QUATERNION if d.Q is None else d.Q[0] for d in batch])
        rolled = rollout(pose_ds, p0, Q0, batch_target, dt=period / substeps,
                         duration=(max(n_out) - 1) * period)
        for j, i in enumerate(indices):
            stop = (n_out[j] - 1) * substeps + 1
            if stop_at_human_end:
                demo = batch[j]
                target_p, _ = _target_samples(demo)
                reach = max(float(np.linalg.norm(demo.p[-1] - target_p[-1])), 1e-3)
                gap = np.linalg.norm(
                    rolled.p[:stop:substeps, j] - rolled.target_p[:stop:substeps, j], axis=1)
                hit = np.flatnonzero(gap <= reach)
                if hit.size:
                    stop = max(int(hit[0]), 1) * substeps + 1
            samples = slice(0, stop, substeps)  # the demonstration's time stamps
            out[i] = Rollout(
                t=rolled.t[samples], p=rolled.p[samples, j], Q=rolled.Q[samples, j],
                V=rolled.V[samples, j], target_p=rolled.target_p[samples, j],
                target_Q=rolled.target_Q[samples, j], xi=rolled.xi[samples, j],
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
    pose_ds, demos: Sequence, *, filter_window: int = DEFAULT_FILTER_WINDOW,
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
    rollouts = rollout_demonstrations(pose_ds, demos, duration_factor=duration_factor,
                                      moving_target=moving_target,
                                      stop_at_human_end=stop_at_human_end)
    comparisons, cases, gaps, ends = [], [], [], []
    for demo, rolled in zip(demos, rollouts, strict=True):
        human = demonstration_trajectory(demo, filter_window)
        if position_only and not human.position_only:
            human = Trajectory(human.t, human.p, None, human.V[:, :3])
        learned = rollout_trajectory(rolled, position_only)
        comparison = compare_trajectories(learned, human, rest_speed=rest_speed,
                                          label=demo.source)
        comparisons.append(comparison)
        i, j = comparison.alignment.index1, comparison.alignment.index2
        gaps.append(np.linalg.norm(learned.p[i] - human.p[j], axis=1))
        ends.append(float(np.linalg.norm(rolled.p[-1] - demo.p[-1])))
        cases.append({
            "label": demo.source,
            "gap_m": float(gaps[-1].mean()),
            "M1": float(comparison.d1.mean()),
            "start_x_hat": float(human.p[0, 0]),
            "human": (human.p, human.Q),
            "model": (learned.p, learned.Q),
            "world": {"giver": demo.p, "target": rolled.target_p, "model": rolled.p},
        })
    extra = {
        "mean_aligned_position_gap_m": float(np.concatenate(gaps).mean()),
        "mean_final_position_error_m": float(np.mean(ends)),
    }
    return ModelEvaluation(distance_metrics(comparisons, position_only=position_only), cases,
                           extra)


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


@dataclass
class MovingTargetResult:
    """The moving-target comparison: metrics per method on the same test handovers."""

    methods: dict[str, ModelEvaluation]
    info: dict

    def paired(self, reference: str | None = None) -> dict:
        """Per-handover comparison of ``reference`` with every other method on the same
        test handovers: the fraction where the reference's mean aligned position gap (and
        its M1) is smaller, and the mean gap difference (other − reference, m)."""
        reference = reference or self.info.get("stable_label", METHOD_NAMES["sdp"])

        def per_case(name, key):
            return np.array([case[key] for case in self.methods[name].cases])

        gap_ref, m1_ref = per_case(reference, "gap_m"), per_case(reference, "M1")
        out = {}
        for name in self.methods:
            if name == reference:
                continue
            gap, m1 = per_case(name, "gap_m"), per_case(name, "M1")
            out[name] = {"fraction_reference_gap_smaller": float(np.mean(gap_ref < gap)),
                         "fraction_reference_M1_smaller": float(np.mean(m1_ref < m1)),
                         "mean_gap_difference_m": float(np.mean(gap - gap_ref))}
        return out

    def as_dict(self) -> dict:
        return {"info": self.info, "methods": {k: v.as_dict() for k, v in self.methods.items()},
                "paired_vs_stable_ds": self.paired()}


def moving_target_experiment(
    path,
    *,
    train_fraction: float = 0.5,
    n_components="auto",
    seed: int = 0,
    max_train: int | None = None,
    max_test: int | None = None,
    method: str = "sdp",
    filter_window: int = DEFAULT_FILTER_WINDOW,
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
    train, test, offset = offset_targets(train, test)
    X, Y, ids, groups, U = moving_target_inputs(train, filter_window)

    label = METHOD_NAMES[method]
    stable = fit_stable_ds(X, Y, n_components=n_components, method=method, seed=seed,
                           demo_ids=ids, groups=groups, target_velocity=U)
    models = {
        label: stable,
        METHOD_NAMES["gmr"]: fit_unconstrained_gmr(X, Y, stable.n_components, seed=seed),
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
        result = first if (k == 0 and first is not None) else moving_target_experiment(
            path, seed=int(seed), **kw)
        methods = result.methods
        splits.append({
            "seed": int(seed),
            "train_pairs": result.info["train_pairs"],
            "n_test": result.info["n_test"],
            "gap_m": {n: m.extra["mean_aligned_position_gap_m"] for n, m in methods.items()},
            "M1": {n: m.metrics.M1 for n, m in methods.items()},
            "paired_fraction_stable_ds_closer": {
                n: v["fraction_reference_gap_smaller"] for n, v in result.paired().items()},
        })
    names = list(splits[0]["gap_m"])
    reference = result.info.get("stable_label", METHOD_NAMES["sdp"])
    return {
        "splits": splits,
        "mean_gap_m": {n: float(np.mean([s["gap_m"][n] for s in splits])) for n in names},
        "stable_ds_best_gap": int(sum(
            min(s["gap_m"], key=s["gap_m"].get) == reference for s in splits)),
    }


# ---------------------------------------------------------------------------
# Runners writing figures and summary.json (used by the CLI and the report)
# ---------------------------------------------------------------------------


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
    table1_result = table1(model, demos_train, demos_test)
    summary: dict = {
        "source": source,
        "model": {"dim": int(model.dim), "n_components": int(model.n_components),
                  "stability_margin": float(model.stability_margin()),
                  "method": model.info.get("method"),
                  "method_name": model.info.get("method_name")},
        "n_train": len(demos_train),
        "n_test": len(demos_test),
        "table1": {k: v.as_dict() for k, v in table1_result.items()},
    }
    unseen = untrained_side(demos_test) if figure5_skipped is None else []
    figure5_result = figure5(model, demos_test) if unseen else None
    if figure5_result is not None:
        summary["figure5"] = {k: v.as_dict() for k, v in figure5_result.items()}
    else:
        summary["figure5"] = None
        summary["figure5_skipped"] = figure5_skipped or "no test demonstration starts at x̂ > 0"
    figs = evaluation_figures(table1_result, figure5_result,
                              source=demonstration_label(demos_train)) if figures else {}
    if out is not None:
        _write(out, summary, figs)
    summary["_figures"] = figs
    return summary


def run_moving_target(path, out=None, *, figures: bool = True, **kw) -> dict:
    """:func:`moving_target_experiment`; with ``out``, write figures and ``summary.json``."""
    result = moving_target_experiment(path, **kw)
    summary = result.as_dict()
    figs = moving_target_figures(result) if figures else {}
    if out is not None:
        _write(out, summary, figs)
    summary["_result"] = result
    summary["_figures"] = figs
    return summary


def run_mirroring_validation(from_P, from_Pm, out=None, *, source: str = "",
                             figures: bool = True) -> dict:
    """:func:`~handover_drake.evaluation.mirroring.validate_mirroring` with figure and summary."""
    result = validate_mirroring(from_P, from_Pm)
    summary = {"source": source, **result.as_dict()}
    figs = mirroring_figures(result, source) if figures else {}
    if out is not None:
        _write(out, summary, figs)
    summary["_figures"] = figs
    summary["_result"] = result
    return summary


def run_simulation_cases(out=None, *, model=None, max_cases: int = 8,
                         figures: bool = True, on_case=None) -> dict:
    """Simulate the scenario presets (Table 2 cases and the Fig. 12-14 variations) with the
    pose DS ``model`` (default: the shipped one); figures side by side, three per row.
    ``on_case(name)`` is called after each case is simulated (a progress bar's step).

    Returns the summary: one row per case (outcome, release time, timing). The
    :class:`~handover_drake.scenario.Scenario` objects are under ``"scenarios"`` and the
    figures under ``"_figures"`` (neither is written to JSON).
    """
    scenarios = [load_scenario(name) for name in preset_names()[:max_cases]]
    results, rows = [], {}
    for scenario in scenarios:
        result = simulate(scenario, model=model)
        results.append(result)
        if on_case is not None:
            on_case(scenario.name)
        result_summary = result.summary()
        rows[scenario.name] = {"description": scenario.description or "–",
                               "target case": result_summary.get("target_case"),
                               "receiver": result_summary.get("receiver"),
                               "success": result_summary.get("success"),
                               "release [s]": result_summary["events"].get("release"),
                               "simulated [s]": result.timing.get("simulated_s"),
                               "wall [s]": result.timing.get("wall_s")}
    groups = {name: [r.scenario.name for r in group]
              for name, group in simulation_groups(results).items()}
    figs = simulation_figures(results) if figures else {}
    summary = {"cases": rows, "presets": [s.name for s in scenarios],
               "n_success": sum(bool(r.success) for r in results), "figure_cases": groups,
               "table2_approach": {r.scenario.name: r.summary()["approach"]
                                   for r in table2_results(results)}}
    if out is not None:
        _write(out, summary, figs)
    summary["_figures"] = figs
    summary["scenarios"] = scenarios
    return summary


def _write(out, summary: dict, figs: dict) -> None:
    out = Path(out)
    names = {}
    for name, fig in figs.items():
        save_figure(fig, out / f"{name}.png")
        names[name] = f"{name}.png"
    write_json(out / "summary.json", {**summary, "figures": names})


def evaluation_demonstrations(data=None, format: str | None = None, *, seed: int = 0,
                              n_train: int | None = None, preset: str = "default",
                              split: str = "auto", with_info: bool = False,
                              loader_options: dict | None = None):
    """Train/test demonstrations for :func:`run_evaluation` and a description of them.

    With ``data`` (a path) and ``format``: :func:`handover_drake.data.load_training_set`
    (preprocessed, split into the half-space ``x̂ < 0`` for training and the rest;
    ``split``: ``"auto"`` (that split if a demonstration starts in ``x̂ < 0``, else a seeded
    split of all), ``"half-space"`` or ``"random"``; the description says which).
    ``with_info`` adds a fourth item: the split made (``"half-space"`` or ``"random"``).
    ``loader_options`` go to the format's loader (e.g. the ``mcap`` format's topics).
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
        raise DataError("--data needs --format (kth, stl, robottasks, lasa, csv, vicon or "
                        "mcap)")
    choice = {"auto": "auto", "half-space": True, "random": False}
    if split not in choice:
        raise DataError(f"split must be one of {sorted(choice)}; got {split!r}")
    ts = load_training_set(data, format, seed=seed, n_train=n_train, half_space=choice[split],
                           **(loader_options or {}))
    source = f"{data} ({format}; {ts.info['split']} split)"
    if ts.info.get("split_note"):
        source += f"; {ts.info['split_note']}"
    if with_info:
        return ts.demos_train, ts.demos_test, source, ts.info["split"]
    return ts.demos_train, ts.demos_test, source


def check_model_dimension(model, path, demos) -> None:
    """Refuse to evaluate the model at ``path`` on demonstrations of another state size."""
    if demos:
        dim = demonstration_state(demos[0]).shape[1]
        if dim != model.dim:
            raise HandoverError(
                f"the model {path} is {model.dim}-D but the demonstrations are {dim}-D; give a "
                f"model trained on data of this kind (handover-drake train --data ... "
                f"--format ...)")


def describe_evaluation(summary: dict) -> list[str]:
    """Table 1 and Figure 5 of :func:`run_evaluation`'s summary, a line per row."""
    lines = [f"  {name:5s} ({row['n_trajectories']:3d}) M1={row['M1']:.4f} "
             f"M2={row['M2']:.4f} M3={row['M3']:.4f}" for name, row in summary["table1"].items()]
    if not summary["figure5"]:
        return [*lines, "  Figure 5 (the untrained side x̂ > 0) skipped: "
                        f"{summary['figure5_skipped']}"]
    return lines + [f"  x̂>0, {name:13s} M1={row['M1']:.4f} M2={row['M2']:.4f} "
                    f"M3={row['M3']:.4f}" for name, row in summary["figure5"].items()]


def describe_moving_target(summary: dict) -> list[str]:
    """:func:`run_moving_target`'s summary: each method's metrics and the paired comparison."""
    info = summary["info"]
    lines = [f"moving-target test on {info['n_test']} handovers (trained on {info['n_train']}):"]
    lines += [f"  {name:34s} M1={row['M1']:.4f} M2={row['M2']:.4f} M3={row['M3']:.4f} "
              f"gap={row['mean_aligned_position_gap_m'] * 100:.1f} cm"
              for name, row in summary["methods"].items()]
    return lines + [f"  stable DS closer than {name}: in "
                    f"{row['fraction_reference_gap_smaller']:.0%} of the test handovers"
                    for name, row in summary["paired_vs_stable_ds"].items()]


def check_preset_choice(preset: str, given: bool, experiment: str, data) -> None:
    """``evaluate --preset``: a known training preset, given only for Table 1 without data."""
    if given and (experiment != "table1" or data is not None):
        raise HandoverError("--preset names the demonstrations of Table 1 without --data; "
                            "drop --preset, or drop --data and --experiment")
    if preset not in PRESETS:
        raise HandoverError(f"unknown --preset {preset!r}; available: {', '.join(PRESETS)}")
