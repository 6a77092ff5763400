"""The model file's layout and its writer: a compressed ``.npz`` of the model arrays plus
a JSON header (read back by :func:`handover_drake.ds.model_io.load_model`).

It sits below the model class, so :meth:`GMRDynamicalSystem.save
<handover_drake.ds.gmr.GMRDynamicalSystem.save>` writes through it without an import
cycle; it needs of the model only its arrays, ``info``, ``dim``, ``n_components``,
``stability_margin()`` and ``is_stable``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from handover_drake.fileio import atomic_path, json_default

FORMAT_NAME = "handover_drake.gmr_ds"
FORMAT_VERSION = 2

ARRAY_SHAPES = {
    "priors": ("K",),
    "means": ("K", "d"),
    "covariances": ("K", "d", "d"),
    "gains": ("K", "d", "d"),
    "offsets": ("K", "d"),
    "velocity_means": ("K", "d"),
    "cross_covariances": ("K", "d", "d"),
    "velocity_covariances": ("K", "d", "d"),
    "metric": ("d", "d"),
}


def model_header(model) -> dict:
    """The JSON header written with a model."""
    info = model.info
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "dim": model.dim,
        "n_components": model.n_components,
        "method": info.get("method"),
        "solver": info.get("solver"),
        "stability_margin": model.stability_margin(),
        "certified": bool(model.is_stable),
        "epsilon": info.get("epsilon"),
        "metric": info.get("metric", "identity"),
        "gating": info.get("gating"),
        "selection": info.get("selection"),
        "training": {
            k: info[k]
            for k in ("n_samples", "objective", "rmse", "seed", "source", "half_space")
            if k in info
        },
        "info": info,
    }


def save_model(model, path) -> Path:
    """Write ``model`` to ``path`` (``.npz``) atomically; returns the path."""
    path = Path(path)
    header = json.dumps(model_header(model), default=json_default, allow_nan=True)
    arrays = {name: getattr(model, name) for name in ARRAY_SHAPES}
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, header=np.array(header), **arrays)
    return path
