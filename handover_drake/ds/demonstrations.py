"""Demonstrations in stacked pairs: their boundaries, their sample time and the data's rate.

The learners take pairs ``(ξ_n, V_n)`` stacked demonstration after demonstration; the
validation of :mod:`handover_drake.ds.selection` needs them split back into
demonstrations (labels per pair), and its ε candidates are fractions of the data's own
contraction rate (:func:`data_rate`).
"""

from __future__ import annotations

import numpy as np

from handover_drake.errors import DataError


def demonstration_slices(labels) -> list[slice]:
    """Consecutive index ranges of equal labels, in order: one slice per demonstration."""
    labels = np.asarray(labels)
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[starts[1:], len(labels)]
    return [slice(a, b) for a, b in zip(starts, ends, strict=True)]


#: A step counts as a jump between demonstrations when the velocity leaves more than
#: this many times the local motion unexplained (:func:`infer_demonstrations`).
JUMP_RATIO = 5.0

#: ... and when the state before it is nearer the attractor than this fraction of the
#: state after it (the previous demonstration ended, the next one starts further out).
END_TO_START_RATIO = 0.8

#: Fewest pairs of a demonstration the inference trusts: a shorter segment is a fragment.
MIN_DEMONSTRATION_PAIRS = 5

#: Shortest mean length (pairs) of the demonstrations the inference trusts.
MIN_MEAN_DEMONSTRATION_PAIRS = 20


def infer_demonstrations(X, Y=None, jump_ratio: float = JUMP_RATIO,
                         end_to_start: float = END_TO_START_RATIO) -> np.ndarray:
    """Demonstration labels (N,) of stacked pairs, from where one demonstration ends and
    the next starts.

    In the position coordinates (the first ``min(d, 3)``), the step ``Δξ_n = ξ_{n+1} - ξ_n``
    of a demonstration follows its velocity: ``Δξ_n ≈ V_n Δt``, with ``Δt`` fitted to all
    pairs that move (the median of ``Δξ_n·V_n / ‖V_n‖²``). A new demonstration starts after
    pair n where both

    * the step's unexplained part ``‖Δξ_n - V_n Δt‖`` exceeds ``jump_ratio`` times the
      local motion (the largest of the neighbouring steps and ``‖V‖Δt`` on both sides, at
      least a tenth of the 90th percentile of the steps): a jump, not motion, whatever
      the speeds (a waiting hand, a receiver that moves the frame); and
    * ``‖ξ_n‖ < end_to_start · ‖ξ_{n+1}‖``: the jump leaves the attractor (stacked
      demonstrations end near it and the next starts further out); a jump of the frame
      within one recording (a tracking glitch of the target's orientation) does not.

    Without ``Y`` the unexplained part is the whole step. Use
    :func:`demonstrations_doubt` to ask whether the result can be trusted.
    """
    X = np.asarray(X, float)
    if len(X) < 2:
        return np.zeros(len(X), int)
    m = min(X.shape[1], 3)
    P = X[:, :m]
    dP = np.diff(P, axis=0)
    step = np.linalg.norm(dP, axis=1)
    moved = np.zeros(len(X))
    if Y is not None:
        V = np.asarray(Y, float)[:, :m]
        vv = np.sum(V[:-1] * V[:-1], axis=1)
        moving = vv > 0.0
        dt = float(np.median(np.sum(dP[moving] * V[:-1][moving], axis=1) / vv[moving])) \
            if moving.any() else 0.0
        if np.isfinite(dt) and dt > 0.0:
            dP = dP - dt * V[:-1]
            moved = np.linalg.norm(V, axis=1) * dt
    unexplained = np.linalg.norm(dP, axis=1)
    before = np.r_[0.0, step[:-1]]
    after = np.r_[step[1:], 0.0]
    local = np.maximum.reduce([before, after, moved[:-1], moved[1:]])
    floor = 0.1 * float(np.percentile(step, 90))
    radius = np.linalg.norm(P, axis=1)
    cut = (unexplained > jump_ratio * np.maximum(local, max(floor, 1e-300))) & (
        radius[:-1] < end_to_start * radius[1:])
    return np.concatenate([[0], np.cumsum(cut)]).astype(int)


def inferred_demonstrations(X, Y=None) -> np.ndarray:
    """:func:`infer_demonstrations`, or DataError saying to pass ``demo_ids`` when its
    result cannot be trusted (:func:`demonstrations_doubt`): the validation must not hold
    out fragments of demonstrations."""
    labels = infer_demonstrations(X, Y)
    why = demonstrations_doubt(labels)
    if why is not None:
        raise DataError(
            f"cannot tell the demonstrations apart in these {len(labels)} stacked pairs "
            f"({why}); pass demo_ids (one label per pair: the recording it comes from), or "
            "give n_components and epsilon as numbers")
    return labels


def demonstrations_doubt(labels) -> str | None:
    """Why inferred demonstration labels cannot be trusted, or None: a segment shorter
    than :data:`MIN_DEMONSTRATION_PAIRS` pairs (a fragment), or more segments than one
    per :data:`MIN_MEAN_DEMONSTRATION_PAIRS` pairs."""
    lengths = np.array([sl.stop - sl.start for sl in demonstration_slices(labels)])
    short = int(np.sum(lengths < MIN_DEMONSTRATION_PAIRS))
    if short:
        return (f"{short} of the {len(lengths)} segments found are shorter than "
                f"{MIN_DEMONSTRATION_PAIRS} pairs")
    if len(lengths) * MIN_MEAN_DEMONSTRATION_PAIRS > lengths.sum():
        return (f"{len(lengths)} segments in {lengths.sum()} pairs are more than one per "
                f"{MIN_MEAN_DEMONSTRATION_PAIRS}")
    return None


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


#: Pairs whose speed is below this fraction of the 95th percentile of the non-zero speeds
#: count as still (a hand that waits, zero-padded recordings) for :func:`data_rate`.
STILL_SPEED_FRACTION = 0.05


def data_rate(X, Y) -> float:
    """The data's own contraction rate (1/s): the median of ``‖V‖ / ‖ξ‖`` over the pairs
    that move (speed at least :data:`STILL_SPEED_FRACTION` of the 95th percentile of the
    non-zero speeds) away from the attractor (``‖ξ‖`` above 1 % of the moving pairs'
    median). Positive whenever anything moves: still pairs, however many, do not enter.
    ``epsilon="auto"`` searches ε as fractions of it. Raises DataError when no velocity is
    above zero."""
    nx = np.linalg.norm(X, axis=1)
    nv = np.linalg.norm(Y, axis=1)
    if not np.any(nv > 0.0):
        raise DataError("every velocity is zero: there is no motion to learn from; check "
                        "the velocity columns (Y)")
    moving = nv >= STILL_SPEED_FRACTION * float(np.percentile(nv[nv > 0.0], 95))
    keep = moving & (nx > 1e-2 * np.median(nx[moving]))
    if not keep.any():  # everything that moves sits at the attractor
        keep = moving & (nx > 0.0)
    if not keep.any():
        raise DataError("every moving pair sits at the attractor ξ = 0; the states (X) must "
                        "be relative to the target")
    return float(np.median(nv[keep] / nx[keep]))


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
