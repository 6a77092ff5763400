"""Dynamic time warping of two pose trajectories with the paper's local distance (eq. 17-18).

The local distance between two poses ``(p₁, Q₁)`` and ``(p₂, Q₂)`` is

    d(P₁, P₂) = d_n(p₁, p₂) + d_o(Q₁, Q₂)

with ``d_n`` the normalised distance (eq. 17) and ``d_o = ‖e_o(Q₁, Q₂)‖`` (eq. 18, ``e_o``
from eq. 31). Both terms lie in ``[0, 1]``. Positions are compared as given, so pass
them in the target frame (the DS state ``p̂``) for the paper's measure; ``d_n`` is
invariant to a common rotation but not to a shift of the origin.

The cost matrix is computed here, vectorised; the alignment itself (the dynamic
programme and its back-tracking) is done by ``dtw-python`` on that matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import dtw as dtw_python
import numpy as np

from handover_drake.errors import HandoverError
from handover_drake.geometry import as_unit_quaternions, as_vectors, orientation_error


def normalized_distance(u, v) -> np.ndarray:
    """Normalised distance ``d_n(u, v) = ½ ‖u − v‖² / (‖u‖² + ‖v‖²)`` (eq. 17).

    Vectorised over leading axes (``u`` and ``v`` broadcast). ``d_n ∈ [0, 1]``:
    0 for ``u = v``, ½ when exactly one of them is zero, 1 for ``u = −v``. The
    formula is 0/0 when both vectors are zero; that case is defined as 0 (two
    equal vectors), so the result never contains NaN.
    """
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    num = 0.5 * np.sum((u - v) ** 2, axis=-1)
    den = np.sum(u**2, axis=-1) + np.sum(v**2, axis=-1)
    out = np.zeros(np.broadcast_shapes(num.shape, den.shape))
    np.divide(num, den, out=out, where=den > 0.0)
    return out


def orientation_distance(Q1, Q2) -> np.ndarray:
    """Orientation distance ``d_o(Q₁, Q₂) = ‖e_o(Q₁, Q₂)‖`` (eq. 18, ``e_o`` from eq. 31).

    Equal to ``|sin(θ/2)|`` for the angle ``θ`` between the two orientations, so
    ``d_o ∈ [0, 1]`` and ``Q`` and ``−Q`` give the same value.
    """
    return np.linalg.norm(orientation_error(Q1, Q2), axis=-1)


def pose_cost_matrix(p1, Q1, p2, Q2) -> np.ndarray:
    """Local cost matrix ``C[i, j] = d_n(p₁ᵢ, p₂ⱼ) + d_o(Q₁ᵢ, Q₂ⱼ)`` (eq. 17-18), ``(N₁, N₂)``.

    ``Q1`` and ``Q2`` may both be ``None`` for position-only data; then
    ``C[i, j] = d_n(p₁ᵢ, p₂ⱼ)``.
    """
    p1, Q1 = _check_trajectory(p1, Q1, "first trajectory")
    p2, Q2 = _check_trajectory(p2, Q2, "second trajectory")
    if (Q1 is None) != (Q2 is None):
        raise HandoverError(
            "one trajectory has orientations and the other does not; pass quaternions for "
            "both, or None for both (position-only comparison)"
        )
    cost = normalized_distance(p1[:, None, :], p2[None, :, :])
    if Q1 is not None:
        cost = cost + orientation_distance(Q1[:, None, :], Q2[None, :, :])
    return cost


@dataclass(frozen=True)
class Alignment:
    """A DTW alignment: sample ``index1[k]`` of the first trajectory matches ``index2[k]``.

    ``distance`` is the accumulated local cost along the warping path (symmetric2
    step pattern, as dtw-python defines it), ``normalized_distance`` that divided by
    ``N₁ + N₂``; ``cost`` is the mean local cost over the ``len(index1)`` matched pairs.
    """

    index1: np.ndarray
    index2: np.ndarray
    distance: float
    normalized_distance: float
    cost: float

    def __len__(self) -> int:
        return int(self.index1.size)


def align_cost_matrix(cost) -> Alignment:
    """Align two sequences given their local cost matrix ``(N₁, N₂)`` with dtw-python."""
    cost = np.asarray(cost, dtype=float)
    if cost.ndim != 2 or cost.shape[0] < 1 or cost.shape[1] < 1:
        raise HandoverError(f"a DTW cost matrix must be 2-D and non-empty; got shape {cost.shape}")
    if not np.all(np.isfinite(cost)):
        raise HandoverError("the DTW cost matrix contains NaN or inf; check the trajectories")
    result = dtw_python.dtw(cost, step_pattern="symmetric2", keep_internals=False)
    i1 = np.asarray(result.index1, dtype=int)
    i2 = np.asarray(result.index2, dtype=int)
    return Alignment(
        index1=i1,
        index2=i2,
        distance=float(result.distance),
        normalized_distance=float(result.normalizedDistance),
        cost=float(np.mean(cost[i1, i2])),
    )


def align_poses(p1, Q1, p2, Q2) -> Alignment:
    """DTW-align two pose trajectories with the local distance ``d_n + d_o`` (eq. 17-18).

    ``p`` arrays are ``(N, 3)``, ``Q`` arrays ``(N, 4)`` scalar-first, or ``None``
    for both (positions only). The two lengths may differ.
    """
    return align_cost_matrix(pose_cost_matrix(p1, Q1, p2, Q2))


def _check_trajectory(p, Q, name: str):
    p = as_vectors(p, f"{name} positions")
    if p.ndim != 2 or p.shape[0] < 1:
        raise HandoverError(f"{name} positions must have shape (N, 3) with N ≥ 1; got {p.shape}")
    if Q is None:
        return p, None
    Q = as_unit_quaternions(Q, f"{name} quaternions", tol=1e-3, normalize=True)
    if Q.shape != (p.shape[0], 4):
        raise HandoverError(
            f"{name}: quaternions must have shape ({p.shape[0]}, 4), one per position; "
            f"got {Q.shape}"
        )
    return p, Q
