"""What ``handover-drake train`` does: learn a globally stable DS (eq. 11) from ξ/V pairs,
from demonstrations or by a named preset, and write the model with its summary beside
it (``MODEL.json``, written together with the model or not at all)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from handover_drake.data import load_training_set
from handover_drake.data.moving_target import moving_target_inputs
from handover_drake.data.preprocessing import DEFAULT_FILTER_WINDOW
from handover_drake.data.presets import train_preset
from handover_drake.ds.learning import fit_stable_ds
from handover_drake.ds.model_io import load_training_pairs, save_any_model
from handover_drake.ds.options import FitOptions
from handover_drake.ds.pairs import mirror_into_half_space, velocity_rmse
from handover_drake.errors import HandoverError
from handover_drake.fileio import staged_files, write_json


def summary_file(model_path) -> Path:
    """The summary of the model at ``model_path``: beside it, under its name (``.json``)."""
    return Path(model_path).with_suffix(".json")


def train_model(data, out, *, format=None, components="auto", method="sdp", solver=None,
                half_space=False, epsilon="auto", metric="auto", gating="auto", seed=0,
                command: str = "", loader_options: dict | None = None):
    """Fit :func:`~handover_drake.ds.fit_stable_ds` on ``data`` and write it to ``out``
    (``.npz``, or ``.mat`` in the SEDS toolbox layout): ``(model, summary)``.

    ``format``: ``"xy"`` (ξ/V pairs, the default for ``.npz`` and ``.csv``) or a
    demonstration format (:func:`~handover_drake.data.load_training_set`; a note on its
    split is printed). ``half_space``: train in ``x̂ < 0`` (a model used with
    mirroring). STL handovers whose receivers all move are validated by rollouts against
    the recorded receiver hand. ``loader_options`` go to the format's loader (e.g. the
    ``mcap`` format's topics). The other arguments go to ``fit_stable_ds``; ``command`` is
    recorded in the summary.
    """
    data, model_path = Path(data), Path(out)
    fmt = format
    if fmt is None:
        if data.suffix.lower() not in (".npz", ".csv"):
            raise HandoverError(
                f"cannot tell the format of {data}; pass --format (xy for ξ/V pairs, or kth, "
                "stl, robottasks, lasa, csv, vicon, mcap for demonstrations)")
        fmt = "xy"
    loader_options = dict(loader_options or {})
    summary = {"data": str(data), "format": fmt, "half_space": bool(half_space),
               **loader_options}
    fit_kw = {}
    if fmt == "xy":
        X, Y = load_training_pairs(data)
        if half_space:
            X, Y = mirror_into_half_space(X, Y)
        X_test = Y_test = None
    else:
        # --half-space: train in x̂ < 0; a set with no demonstration there is mirrored into it.
        training_set = load_training_set(data, fmt, half_space="mirror" if half_space else False,
                                         seed=seed, **loader_options)
        X, Y = training_set.X_train, training_set.Y_train
        X_test, Y_test = training_set.X_test, training_set.Y_test
        summary["data_info"] = training_set.info
        demos = training_set.demos_train
        moving = [d for d in demos if np.ndim(d.target_p) == 2]
        if fmt == "stl" and len(moving) == len(demos):
            # Moving receivers: the validation rolls the DS out against the recorded
            # receiver hand (ξ̇ = V - u), its folds holding out whole participant pairs,
            # as the moving-target experiment does.
            X_moving, _, ids, groups, U = moving_target_inputs(demos, DEFAULT_FILTER_WINDOW)
            if np.array_equal(X_moving, X):  # the same pairs, in the same order
                fit_kw = {"demo_ids": ids, "groups": groups, "target_velocity": U}
                summary["validation"] = "rollouts against the recorded receiver's velocity"
        if training_set.info.get("split_note"):
            print(f"note: {training_set.info['split_note']}")
    if epsilon != "auto":
        check_epsilon(epsilon, X, Y)
    summary_path = summary_file(model_path)
    with staged_files(model_path, summary_path) as (model_tmp, summary_tmp):
        model = fit_stable_ds(X, Y, n_components=components, method=method,
                              solver=solver, seed=seed, epsilon=epsilon,
                              metric=metric, gating=gating,
                              options=FitOptions(mirror_symmetric=bool(half_space)
                                                 or X.shape[1] == 6),
                              verbose=sys.stderr.isatty(), **fit_kw)
        model.info.update(source=str(data), half_space=bool(half_space), format=fmt)
        info = model.info
        summary.update(
            model=str(out), dim=model.dim, n_components=model.n_components,
            method=info["method"], method_name=info["method_name"], solver=info["solver"],
            objective=info["objective"], stability_margin=model.stability_margin(),
            epsilon=info["epsilon"], metric=info["metric"], gating=info["gating"],
            selection=info["selection"],
            train_rmse=info["rmse"], solve_time=info["solve_time"],
            setup_time=info["setup_time"], total_time=info["total_time"],
            n_train=len(X), command=command,
        )
        if "bic" in info:
            summary["bic"] = info["bic"]
        if X_test is not None:
            summary["n_test"] = len(X_test)
            summary["train_rmse"] = velocity_rmse(model, X, Y)["rmse"]
            summary["test_rmse"] = (
                velocity_rmse(model, X_test, Y_test,
                              mirroring="hard" if half_space else "off")["rmse"]
                if len(X_test) else None)
        save_any_model(model, model_tmp, like=model_path)
        write_json(summary_tmp, summary)
    return model, summary


def train_preset_model(preset: str, out, *, seed: int = 0, command: str = ""):
    """Train the named preset (:func:`~handover_drake.data.presets.train_preset`) and write
    it to ``out`` with its summary: ``(model, report, summary)``."""
    out = Path(out)
    summary_path = summary_file(out)
    with staged_files(out, summary_path) as (model_tmp, summary_tmp):
        model, report = train_preset(preset, out=None, seed=seed)
        model.save(model_tmp)
        summary = {
            "preset": preset, "model": str(out), "dim": model.dim,
            "n_components": model.n_components, "method": model.info.get("method"),
            "solver": model.info.get("solver"), "objective": model.info.get("objective"),
            "stability_margin": model.stability_margin(),
            "solve_time": model.info.get("solve_time"), "report": report,
            "command": command,
        }
        write_json(summary_tmp, summary)
    return model, report, summary


def check_epsilon(epsilon: float, X, Y) -> None:
    """Refuse a stability margin ε (1/s) faster than the data ever converge.

    ``(A + Aᵀ)/2 ⪯ -εI`` forces every state to shrink at a rate of at least ε; the data's
    own rate scale is ``|V| / |ξ|``. If ε exceeds its 95th percentile the learned DS must
    move faster than (almost) every demonstration and cannot fit them.
    """
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    nx = np.linalg.norm(X, axis=1)
    ok = nx > 1e-6 * max(1.0, float(nx.max(initial=0.0)))
    if not ok.any():
        return
    rate = float(np.percentile(np.linalg.norm(Y[ok], axis=1) / nx[ok], 95))
    if epsilon > rate:
        raise HandoverError(
            f"--epsilon {epsilon:g} forces convergence at {epsilon:g}/s or faster, but the "
            f"data's rate scale |V|/|ξ| is at most {rate:.3g}/s (95th percentile); the "
            f"model could not fit them. Use an --epsilon well below {rate:.3g}, or 'auto' "
            f"(the default)")
