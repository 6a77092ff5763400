"""Training pairs ``(ξ_n, V_n)``: their checks, subsampling, and a model's error on them.

``X`` holds the states ξ and ``Y`` the velocities V, both of shape ``(n_samples, d)``;
the attractor is ``ξ* = 0``.
"""

from __future__ import annotations

import numpy as np

from handover_drake.ds.mirroring import mirror_signs, mirrored_field, mirroring_mode
from handover_drake.errors import DataError


def check_training_data(X, Y, n_components: int | None = None):
    """Return ``X``, ``Y`` as finite float arrays of one shape ``(N, d)``; raise DataError."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 2 or Y.ndim != 2 or X.shape != Y.shape:
        raise DataError(
            f"X (states ξ) and Y (velocities V) must both have shape (N, d); got {X.shape} "
            f"and {Y.shape}. Pass one row per sample."
        )
    N, d = X.shape
    if d < 1:
        raise DataError("the state dimension d must be at least 1")
    for name, a in (("X (states)", X), ("Y (velocities)", Y)):
        bad = ~np.isfinite(a)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise DataError(
                f"{name} contains NaN or inf at sample {i}, column {j}; remove or repair "
                "those samples before training"
            )
    if n_components is not None:
        need = min_samples(n_components, d)
        if N < need:
            raise DataError(
                f"{N} samples are too few for {n_components} Gaussian components in "
                f"{d}-D (need at least {need}); give more samples or use fewer components"
            )
    return X, Y


def min_samples(n_components: int, dim: int) -> int:
    """Fewest samples accepted for K components in d dimensions: 2 K (2d + 1)."""
    return 2 * int(n_components) * (2 * int(dim) + 1)


def evenly_spaced_indices(n: int, n_max: int) -> np.ndarray:
    """At most ``n_max`` evenly spaced indices of ``range(n)`` (all if ``n ≤ n_max``), first
    and last included: a deterministic subsample that keeps the order."""
    if n <= n_max:
        return np.arange(n)
    return np.linspace(0, n - 1, int(n_max)).round().astype(int)


def seds_objective(model, X, Y) -> float:
    """``J = 1/(2N) Σ_n ‖f̂(ξ_n) - V_n‖²`` (eq. 11)."""
    r = model.predict(X) - np.asarray(Y, float)
    return float(0.5 * np.mean(np.sum(r * r, axis=1)))


def fit_report(model, X, Y) -> dict:
    """The objective (eq. 11), the velocity RMSE, the margin and the data's size of a fit."""
    J = seds_objective(model, X, Y)
    return {
        "objective": J,
        "rmse": float(np.sqrt(2.0 * J)),
        "stability_margin": model.stability_margin(),
        "n_samples": int(X.shape[0]),
        "dim": int(X.shape[1]),
    }


def mirror_into_half_space(X, Y):
    """Mirror the pairs with ``x̂ > 0`` into the training half-space ``x̂ < 0``.

    d = 6: ``ξ`` and ``V`` as a pose state and a twist (eq. 12, 14, 15, 16); d = 3:
    positions and linear velocities (eq. 12, 15); d = 2: ``x ↦ -x``
    (:func:`~handover_drake.ds.mirroring.mirror_signs`).
    """
    X, Y = check_training_data(X, Y)
    M = mirror_signs(X.shape[1])
    right = X[:, 0:1] > 0.0
    return np.where(right, X * M, X), np.where(right, Y * M, Y)


def velocity_rmse(model, X, Y, mirroring="off") -> dict:
    """Velocity RMSE ``sqrt(mean ‖f̂(ξ) - V‖²)``, overall (``rmse``) and, for a pose model,
    of ``v`` and ``ω`` apart (``rmse_linear``, ``rmse_angular``); NaN without pairs.

    ``mirroring`` is a mode of :func:`~handover_drake.ds.mirroring.mirrored_field`:
    ``"off"`` (``f̂`` itself), ``"hard"`` (Algorithm 1 for states with ``x̂ > 0``) or
    ``"smooth"`` (its blend, as :class:`~handover_drake.ds.pose_ds.PoseDS` uses it).
    """
    X, Y = check_training_data(X, Y)
    if len(X) == 0:
        return {"rmse": float("nan")}
    r = mirrored_field(model.predict, X, mirroring_mode(mirroring))[0] - Y
    out = {"rmse": float(np.sqrt(np.mean(np.sum(r**2, axis=1))))}
    if r.shape[1] == 6:
        out["rmse_linear"] = float(np.sqrt(np.mean(np.sum(r[:, :3] ** 2, axis=1))))
        out["rmse_angular"] = float(np.sqrt(np.mean(np.sum(r[:, 3:] ** 2, axis=1))))
    return out
