"""Demonstrations in stacked pairs: their boundaries, their sample time and the data's rate.

The learners take pairs ``(ξ_n, V_n)`` stacked demonstration after demonstration; the
validation of :mod:`handover_drake.ds.selection` needs them split back into
demonstrations (labels per pair), and its ε candidates are fractions of the data's own
contraction rate (:func:`data_rate`).
"""

from __future__ import annotations

import numpy as np


def demonstration_slices(labels) -> list[slice]:
    """Consecutive index ranges of equal labels, in order: one slice per demonstration."""
    labels = np.asarray(labels)
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[starts[1:], len(labels)]
    return [slice(a, b) for a, b in zip(starts, ends, strict=True)]


def infer_demonstrations(X, jump: float = 10.0) -> np.ndarray:
    """Demonstration labels (N,) of stacked pairs: a new demonstration starts where the
    state jumps by more than ``jump`` times the median step (stacked demonstrations end
    near the attractor and the next one starts far from it)."""
    X = np.asarray(X, float)
    if len(X) < 2:
        return np.zeros(len(X), int)
    step = np.linalg.norm(np.diff(X, axis=0), axis=1)
    cut = step > jump * max(np.median(step), 1e-300)
    return np.concatenate([[0], np.cumsum(cut)]).astype(int)


def is_trajectory_ordered(X, ratio: float = 0.1) -> bool:
    """Whether stacked pairs look like sampled trajectories: the median step between
    consecutive states is below ``ratio`` times the states' RMS spread (scattered
    samples step across the whole spread)."""
    X = np.asarray(X, float)
    if len(X) < 3:
        return False
    step = float(np.median(np.linalg.norm(np.diff(X, axis=0), axis=1)))
    spread = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    return step < ratio * spread


def data_rate(X, Y) -> float:
    """The data's own contraction rate (1/s): the median of ``‖V‖ / ‖ξ‖`` over the samples
    away from the attractor. ``epsilon="auto"`` searches ε as fractions of it."""
    nx = np.linalg.norm(X, axis=1)
    nv = np.linalg.norm(Y, axis=1)
    keep = nx > 1e-2 * np.median(nx)
    return float(np.median(nv[keep] / nx[keep])) if keep.any() else 1.0


def estimate_sample_time(X, Y, demo_ids, target_velocity=None) -> float:
    """The pairs' sample time (s): the median of step length over speed between
    consecutive pairs of one demonstration that move (speed relative to the target's
    velocity where it moves); 0.01 s when none do."""
    step = np.linalg.norm(np.diff(X, axis=0), axis=1)
    speed = np.linalg.norm(Y[:-1], axis=1)
    same = (demo_ids[1:] == demo_ids[:-1]) & (speed > 1e-2 * np.median(speed))
    if target_velocity is not None:
        speed = np.linalg.norm(Y[:-1] - target_velocity[:-1], axis=1)
    return float(np.median(step[same] / np.maximum(speed[same], 1e-300))) \
        if same.any() else 0.01
