"""Named training recipes; ``"default"`` reproduces the shipped default model.

Recipes: ``"default"`` (the shipped model's) and ``"synthetic"`` (the same recipe under
its own name, so that it stays reachable when the default changes) learn from synthetic
demonstrations; ``"recorded"`` learns from recorded reaches only
(:mod:`handover_drake.data.recorded`: the Vicon reaches of ``data/human_robot_animations``,
held out by clip). Each recipe's ``"source"`` says which kind it is, and
:func:`train_preset`'s report names the data sources and their sample counts.

The default model is learned from SYNTHETIC demonstrations
(:func:`handover_drake.data.synthetic.synthetic_handovers`) laid out as the
paper's data set (section 4.1): handovers toward a fixed receiver hand, those
starting in the half-space ``x̂ < 0`` of the target frame used for training, others
starting anywhere used for testing. Everything is seeded, so
``train_preset("default", seed=0)`` gives the same model arrays every time.

What is real and what is synthetic in it: the paths, wrist rotations and noise are
synthetic; the speed law is the fit to the real STL KTH giver reaches
(``data/stl_kth_handovers``, :data:`handover_drake.data.synthetic.KTH_DURATION_LAW`). The
DS's state is the gap to the other hand, which both hands close in the moving case, so a
demonstration over a gap ``d`` lasts twice as long as a real hand takes for ``d/2``
(:data:`~handover_drake.data.synthetic.KTH_MOVING_DURATION_LAW`): each hand then moves at a
real giver's speed when both move, and at about half of it toward a fixed site.
The start region covers every state the shipped scenario presets pass through (both
arms' DS states, the giver below and the receiver above its target, up to 0.9 m away),
so the GMR does not extrapolate in them (``approach.outside_domain`` of a simulation).
Every learner setting is pinned here, so the model does not depend on the learner's
defaults.

The test error is that of the pose DS with mirroring (Algorithm 1): a test state
with ``x̂ > 0`` is mirrored into the trained half-space, and the model's twist is
mirrored back (eq. 12-16).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from handover_drake.data.preprocessing import make_training_set, start_side, trim_still
from handover_drake.data.recorded import DemonstrationSet, recorded_demonstrations
from handover_drake.data.synthetic import KTH_MOVING_DURATION_LAW, synthetic_handovers
from handover_drake.ds import FitOptions, PoseDS, fit_stable_ds, rollout
from handover_drake.ds.mirroring import mirrored_field
from handover_drake.ds.pairs import velocity_rmse
from handover_drake.ds.pose_ds import DOMAIN_INFO_KEY, domain_threshold
from handover_drake.errors import DataError

#: The learner's settings every recipe pins (fit_stable_ds keyword arguments but the data).
#: The synthetic recipe: how many demonstrations of which side, and the learner's settings.
SYNTHETIC_RECIPE = {
    "source": "synthetic",
    "description": "synthetic handovers toward a fixed receiver hand, as section 4.1, "
    "at the speeds of the real KTH reaches, starting anywhere the simulated station's "
    "hands start: 80 from x̂ < 0 train, 30 from anywhere test",
    "n_train": 80,
    "n_test": 30,
    # the demonstrations (synthetic_handovers keyword arguments)
    "distance": (0.2, 1.0),
    "start_box": ((-0.55, 0.0), (-0.5, 0.5), (-0.95, -0.1)),
    "rotation_scatter": 0.12,
    "rotation_coupling": 0.3,
    "duration_law": KTH_MOVING_DURATION_LAW,
    # the learner (fit_stable_ds), every setting explicit; the covariance floor
    # reg_covar (σ ≥ 10 cm, 0.1 in e_o) blends the components smoothly, so that the
    # speed along a rollout has a single peak instead of rising again where the
    # responsibilities switch
    "n_components": 4,
    "method": "sdp",
    "solver": "Clarabel",
    # margin ε (A^k + A^kᵀ ⪯ −2ε I): every start converges at least as e^{−ε t},
    # also far from the data, where the broad components sit at the margin
    "epsilon": 0.1,
    "reg_covar": 1e-2,
    "ridge": 1e-9,
    # the paper's Lyapunov function ‖ξ‖² and the joint (ξ, V) mixture's responsibilities
    "metric": "identity",
    "gating": "joint",
    "filter_window": 5,
    "still_fraction": 0.1,
}

#: The recorded recipe: real reaches only (:mod:`handover_drake.data.recorded`).
RECORDED_RECIPE = {
    "source": "recorded",
    "description": "recorded reaches of a person presenting an object to a robot or taking "
    "one, toward a spot where the hand comes to rest (Vicon, 18 clips): a third of the clips "
    "of each kind held out for testing, the training reaches mirrored into x̂ < 0",
    "vicon": "human_robot_animations",
    "test_fraction": 1 / 3,
    # the learner, pinned as in the synthetic recipe (see its comments); K and the
    # covariance floor were chosen by validation over folds of the training clips alone
    # (tools/recorded_recipe_validation.py), the test clips unseen
    "n_components": 4,
    "method": "sdp",
    "solver": "Clarabel",
    "epsilon": 0.1,
    "reg_covar": 3e-3,
    "ridge": 1e-9,
    "metric": "identity",
    "gating": "joint",
    "filter_window": 5,
    "still_fraction": 0.1,
}

#: The recipes by name. ``"synthetic"`` is the default's recipe under its own name.
PRESETS = {
    "default": SYNTHETIC_RECIPE,
    "synthetic": SYNTHETIC_RECIPE,
    "recorded": RECORDED_RECIPE,
}

#: The demonstrator's settings a preset pins.
_DEMO_KEYS = ("distance", "start_box", "rotation_scatter", "rotation_coupling",
              "duration_law")


def preset_demonstrations(name: str = "default", seed: int = 0):
    """The (trimmed) training and test demonstrations of a preset: ``(train, test)``."""
    data = preset_data(name, seed)
    return data.train, data.test


def preset_data(name: str = "default", seed: int = 0) -> DemonstrationSet:
    """A preset's training and test demonstrations with the sources they came from."""
    cfg = _preset(name)
    if cfg["source"] == "recorded":
        return recorded_demonstrations(cfg, seed)
    kw = {k: cfg[k] for k in _DEMO_KEYS if k in cfg}
    train = synthetic_handovers(cfg["n_train"], seed=2 * seed, sides="negative", **kw)
    test = synthetic_handovers(cfg["n_test"], seed=2 * seed + 1, sides="both", **kw)
    trim = cfg["still_fraction"]
    train, test = [trim_still(d, trim) for d in train], [trim_still(d, trim) for d in test]
    source = {
        "name": "SYNTHETIC minimum-jerk handovers (handover_drake.data.synthetic)",
        "contributes": "every training pair (generated, not recorded); the speed law is the "
                       "fit to the real STL KTH giver reaches (data/stl_kth_handovers)",
        "n_demos_train": len(train), "n_demos_test": len(test),
        "n_samples_train": int(sum(d.n_samples for d in train)),
        "n_samples_test": int(sum(d.n_samples for d in test)),
    }
    return DemonstrationSet(train, test, [source])


def predict_with_mirroring(model, X, mode: str = "smooth") -> np.ndarray:
    """The model's ``V̂`` with mirroring (:func:`handover_drake.ds.mirroring.mirrored_field`):
    ``hard`` is Algorithm 1 (states with ``x̂ > 0`` mirrored, eq. 12, 14, before the
    model and its output mirrored back, eq. 15, 16), ``smooth`` its continuous blend."""
    return mirrored_field(model.predict, np.asarray(X, float), mode)[0]


def rollout_check(model, demos, duration: float = 8.0, dt: float = 0.01, tol: float = 1e-3):
    """Roll the pose DS (with mirroring) out from each demonstration's start to its target.

    Returns the fraction that reached ``‖ξ‖ ≤ tol`` within ``duration`` and the largest
    final ``‖ξ‖``.
    """
    pds = PoseDS(model, mirroring=True)
    p0 = np.array([d.p[0] for d in demos])
    Q0 = np.array([d.Q[0] for d in demos])
    target = (np.array([d.target_positions()[0] for d in demos]),
              np.array([d.target_quaternions()[0] for d in demos]))
    r = rollout(pds, p0, Q0, target, dt=dt, duration=duration)
    final = np.linalg.norm(r.xi[-1], axis=-1)
    return {"rollouts_converged": float(np.mean(final <= tol)),
            "rollout_final_xi_max": float(final.max()),
            "rollout_duration": float(duration)}


def train_preset(name: str = "default", out=None, seed: int = 0):
    """Train a preset; return ``(model, report)`` and write the model to ``out`` if given.

    ``report`` holds K, the stability margin, train and test velocity RMSE (the test
    with mirroring), the fit time, the numbers of demonstrations and pairs and a
    rollout check. ``train_preset("default", out=default_model_path())`` rebuilds the
    shipped model.
    """
    cfg = _preset(name)
    synthetic = cfg["source"] == "synthetic"
    t0 = time.perf_counter()
    data = preset_data(name, seed)
    train, test = data.train, data.test
    ts = make_training_set(train, test, filter_window=cfg["filter_window"],
                           info={"preset": name, "synthetic": synthetic, "seed": int(seed)})
    t_fit = time.perf_counter()
    model = fit_stable_ds(ts.X_train, ts.Y_train, n_components=cfg["n_components"],
                          method=cfg["method"], solver=cfg["solver"], seed=seed,
                          epsilon=cfg["epsilon"], metric=cfg["metric"], gating=cfg["gating"],
                          options=FitOptions(reg_covar=cfg["reg_covar"], ridge=cfg["ridge"]))
    fit_time = time.perf_counter() - t_fit
    # The model's domain: the 1st percentile of the training states' GMM log-density.
    model.info[DOMAIN_INFO_KEY] = domain_threshold(model, ts.X_train)
    tr = velocity_rmse(model, ts.X_train, ts.Y_train, mirroring="smooth")
    te = velocity_rmse(model, ts.X_test, ts.Y_test, mirroring="smooth")
    report = {
        "preset": name,
        "description": cfg["description"],
        "synthetic": synthetic,
        "sources": _with_pairs(data.sources, ts.info),
        "seed": int(seed),
        "dim": ts.dim,
        "n_components": model.n_components,
        "method": cfg["method"],
        "stability_margin": float(model.stability_margin()),
        **{f"train_{k}": v for k, v in tr.items()},
        **{f"test_{k}": v for k, v in te.items()},
        **{k: ts.info[k] for k in ("n_demos_train", "n_demos_test", "n_pairs_train",
                                   "n_pairs_test", "filter_window")},
        "test_demos_x_positive": int(sum(start_side(d) > 0.0 for d in test)),
        "fit_time": fit_time,
        "domain_log_density_p1": model.info[DOMAIN_INFO_KEY],
    }
    report.update(rollout_check(model, test))
    report["total_time"] = time.perf_counter() - t0
    what = ("synthetic_handovers (speed law fitted to the real STL KTH reaches)" if synthetic
            else "recorded reaches: " + ", ".join(src["path"] for src in data.sources))
    model.info.update(source=f"train_preset({name!r}, seed={seed}) on {what}",
                      half_space="x̂ < 0 of the target frame", preset=name,
                      train_rmse=tr["rmse"], test_rmse=te["rmse"])
    if out is not None:
        model.save(Path(out))
        report["model_path"] = str(out)
    return model, report


def _with_pairs(sources: list, info: dict) -> list:
    """The sources with the training pairs they gave (one source: all of them)."""
    if len(sources) != 1:
        raise DataError("a recipe with several sources must count its pairs per source")
    return [{**sources[0], "n_pairs_train": info["n_pairs_train"],
             "n_pairs_test": info["n_pairs_test"]}]


def _preset(name: str) -> dict:
    if name not in PRESETS:
        raise DataError(f"unknown preset {name!r}; available: {', '.join(PRESETS)}")
    return PRESETS[name]
