"""Reference fits of the learners on the shipped data sets, with every hyperparameter given.

    .venv/bin/python tests/learner_reference.py --record   # rewrite the reference JSON

``tests/test_ds_split.py`` compares the package's fits with ``REFERENCE``. The cases call
only the public contract (``fit_stable_ds(X, Y, n_components, method, solver, seed,
epsilon, metric=, gating=)`` and ``fit_unconstrained_gmr``), so the same script runs on
any version of the learner; with K, ε, the metric and the gating given, no hyperparameter
selection enters. ``REFERENCE`` was written once by this script on the learner as one
module (``handover_drake/ds/learning.py`` before it was split by job, commit 14e4ac2).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
REFERENCE = ROOT / "tests" / "data" / "learner_reference.json"

#: name -> (data set, learner, settings)
CASES = {
    "stl_learned_state": ("stl", "sdp", dict(n_components=3, epsilon=0.5, metric="learned",
                                             gating="state")),
    "stl_identity_joint": ("stl", "sdp", dict(n_components=5, epsilon=1.0, metric="identity",
                                              gating="joint")),
    "robottasks_openbox_learned": ("openbox", "sdp", dict(n_components=4, epsilon=0.3,
                                                          metric="learned", gating="joint")),
    "kth_sample_direction": ("kth", "sdp", dict(n_components=2, epsilon=0.2,
                                                metric="identity", gating="direction")),
    "robottasks_pouring_seds": ("pouring", "seds", dict(n_components=2, epsilon=0.2,
                                                        metric="identity", gating="joint")),
    "stl_unconstrained_gmr": ("stl", "gmr", dict(n_components=4)),
}

#: The model's arrays, in two parts: those of EM and the metric program (plain numpy and
#: a linear program, reproducible to rounding on any BLAS), and those that come out of the
#: gains' interior-point or nonlinear solve (see ``tests/test_ds_split.py``).
MIXTURE_PARAMETERS = ("priors", "means", "covariances", "metric")
SOLVED_PARAMETERS = ("gains", "offsets", "velocity_means", "cross_covariances",
                     "velocity_covariances")


def pairs(data_set: str):
    """The training pairs ``(X, Y)`` of a shipped data set, through the package's loaders."""
    from handover_drake.data import load_demonstrations, training_pairs

    if data_set == "stl":
        demos = load_demonstrations(DATA / "stl_kth_handovers", "stl")
    elif data_set == "kth":
        demos = load_demonstrations(DATA / "kth_handover_sample", "kth")
    else:
        demos = load_demonstrations(DATA / "robottasks" / f"{data_set}.npy", "robottasks")
    return training_pairs(demos)


def fit_case(name: str):
    """The model of one case, and the states its predictions are compared at."""
    from handover_drake.ds import fit_stable_ds, fit_unconstrained_gmr

    data_set, learner, settings = CASES[name]
    X, Y = pairs(data_set)
    if learner == "gmr":
        model = fit_unconstrained_gmr(X, Y, settings["n_components"], seed=0)
    else:
        model = fit_stable_ds(X, Y, method=learner, seed=0, **settings)
    probes = X[np.linspace(0, len(X) - 1, 7).round().astype(int)]
    return model, probes


def blas_kernels() -> list[str]:
    """The BLAS libraries loaded (numpy's and scipy's), with the kernel each one runs."""
    import scipy.linalg  # noqa: F401  (loads scipy's BLAS too)
    from threadpoolctl import threadpool_info

    return sorted({f"{i['internal_api']} {i['version']} {i.get('architecture')}"
                   for i in threadpool_info() if i["user_api"] == "blas"})


def record() -> None:
    import json

    out = {"blas": blas_kernels()}
    for name in CASES:
        model, probes = fit_case(name)
        entry = {p: np.asarray(getattr(model, p)).tolist()
                 for p in (*MIXTURE_PARAMETERS, *SOLVED_PARAMETERS)}
        entry["probes"] = probes.tolist()
        entry["predictions"] = model.predict(probes).tolist()
        entry["objective"] = model.info["objective"]
        if "seds" in model.info:
            entry["start_objective"] = model.info["seds"]["start_objective"]
        out[name] = entry
        print(f"{name}: K = {model.n_components}, margin {model.stability_margin():.6g}")
    REFERENCE.write_text(json.dumps(out, indent=None, separators=(",", ":")) + "\n")
    print(f"wrote {REFERENCE}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit(__doc__)
    record()
