"""The learner settings of the ``recorded`` recipe, chosen on its training clips alone.

The recorded recipe (``handover_drake/data/presets.py``) pins K and the covariance floor.
This script is how they were chosen: the recipe's training reaches (the held-out test
clips are never read) are split into folds of whole clips; each candidate is fitted on
the other folds and scored on the held-out fold by Table 1's rollouts (M1 + M2 + M3,
each the mean over all DTW-aligned samples); the score is the mean over the folds. Every
other setting is the recipe's.

    .venv/bin/python tools/recorded_recipe_validation.py

prints one line per candidate, best last.
"""

from __future__ import annotations

import itertools

import numpy as np

from handover_drake.apps.experiments import table1
from handover_drake.data.preprocessing import make_training_set
from handover_drake.data.presets import _LEARNER_KEYS, PRESETS, preset_data
from handover_drake.ds import fit_stable_ds

COMPONENTS = (3, 4, 6, 8)
COVARIANCE_FLOORS = (1e-3, 3e-3, 1e-2)
N_FOLDS = 3


def folds(demos, n_folds: int = N_FOLDS):
    """Whole clips in ``n_folds`` groups, in the recipe's order (deterministic)."""
    return [demos[k::n_folds] for k in range(n_folds)]


def score(cfg: dict, train, held_out) -> float:
    ts = make_training_set(train, held_out, filter_window=cfg["filter_window"])
    model = fit_stable_ds(ts.X_train, ts.Y_train, seed=0, **{k: cfg[k] for k in _LEARNER_KEYS})
    m = table1(model, held_out, [])["train"].as_dict()  # the held-out fold, rolled out
    return m["M1"] + m["M2"] + m["M3"]


def main() -> None:
    base = PRESETS["recorded"]
    train = preset_data("recorded").train
    parts = folds(train)
    results = []
    for k, floor in itertools.product(COMPONENTS, COVARIANCE_FLOORS):
        cfg = {**base, "n_components": k, "reg_covar": floor}
        scores = [score(cfg, [d for j, p in enumerate(parts) if j != i for d in p], parts[i])
                  for i in range(len(parts))]
        results.append((float(np.mean(scores)), k, floor, scores))
    for mean, k, floor, scores in sorted(results, reverse=True):
        print(f"K = {k:2d}, covariance floor {floor:g}: M1+M2+M3 = {mean:.4f} "
              f"(folds {', '.join(f'{s:.4f}' for s in scores)})")


if __name__ == "__main__":
    main()
