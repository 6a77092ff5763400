"""Moving-target demonstrations (the STL KTH handovers: both hands move): participant
pairs and the split by pair, the giver's target as the taker's hand plus a constant
offset, and the training pairs with what the moving-target validation needs."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from handover_drake import geometry
from handover_drake.data.demonstration import Demonstration
from handover_drake.data.preprocessing import DEFAULT_FILTER_WINDOW, training_pairs
from handover_drake.errors import DataError, HandoverError

_PAIR = re.compile(r"P(\d+)_S\d+_handover")


def participant_pair(demo) -> str:
    """The participant-pair id ``P<n>`` of an STL KTH handover file (its source name)."""
    match = _PAIR.search(str(demo.source))
    return f"P{match.group(1)}" if match else str(demo.source)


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


def offset_targets(train: Sequence, test: Sequence):
    """``(train, test, offset)`` with every target the taker's hand plus ``offset``, the
    mean final giver-minus-taker position over the training handovers (section 3's
    constant offset, not learned per handover); positions only."""
    offset = np.mean([d.p[-1] - np.asarray(d.target_p)[-1] for d in train], axis=0)

    def shifted(demo):
        return Demonstration(t=demo.t, p=demo.p, Q=None,
                             target_p=np.asarray(demo.target_p) + offset, target_Q=None,
                             source=demo.source, meta=dict(demo.meta))

    return [shifted(d) for d in train], [shifted(d) for d in test], offset


def moving_target_inputs(demos, filter_window: int = DEFAULT_FILTER_WINDOW):
    """Training pairs of moving-target demonstrations with what the validation of
    :func:`~handover_drake.ds.fit_stable_ds` needs: ``(X, Y, demo_ids, groups,
    target_velocity)``. Groups are the participant pairs (the validation holds whole pairs
    out) and ``target_velocity`` the receiver hand's velocity, filtered as the giver's
    (so that ``ξ̇ = V − u``)."""
    X, Y = training_pairs(demos, filter_window)
    ids, groups, U = [], [], []
    for i, demo in enumerate(demos):
        n = demo.n_samples - 1
        ids.append(np.full(n, i))
        groups.append(np.full(n, participant_pair(demo), dtype=object))
        u = np.diff(demo.target_positions(), axis=0) / np.diff(demo.t)[:, None]
        U.append(geometry.moving_average(u, max(min(filter_window, n), 1)))
    return X, Y, np.concatenate(ids), np.concatenate(groups), np.concatenate(U)
