"""The paper's accuracy metrics M1, M2, M3 (section 4.2, eq. 19-20).

A learned motion (generalised positions ``P₁ = (p₁, Q₁)`` and velocities
``V₁ = [v₁; ω₁]``) is compared with a demonstration (``P₂``, ``V₂``) after both are
aligned by DTW (:mod:`handover_drake.evaluation.dtw`). Per aligned sample:

    d₁(P₁, P₂) = ½ (d_n(p₁, p₂) + d_c(Q₁, Q₂))
    d₂(V₁, V₂) = ½ (d_c(v₁, v₂) + d_c(ω₁, ω₂))
    d₃(V₁, V₂) = ½ (d_n(v₁, v₂) + d_n(ω₁, ω₂))

and ``M_j`` is the mean of ``d_j`` over all aligned samples of all trajectories,
``M_j = (1/T) Σ_n Σ_t d_j`` with ``T = Σ_n T_n`` the total number of aligned pairs.

Conventions (the paper leaves them open; these are the package's definitions):

* ``d_c(u, v) = 1 − uᵀv / (‖u‖ ‖v‖)`` is used exactly as written, so for
  velocities ``d_c ∈ [0, 2]`` (2 for opposite directions) and ``M₂ ∈ [0, 2]``;
  the paper's remark that ``d_c ∈ [0, 1]`` holds only for directions within 90°.
  ``M₁`` and ``M₃`` are in ``[0, 1]``.
* For quaternions ``Q`` and ``−Q`` are the same rotation, so the cosine distance of
  orientations is taken on the hemisphere: ``d_c(Q₁, Q₂) = 1 − |Q₁ᵀQ₂| ∈ [0, 1]``.
* **Rest samples.** A velocity whose norm is at most ``rest_speed`` (default
  :data:`REST_SPEED`, in m/s for ``v`` and rad/s for ``ω``) counts as zero. Then
  ``d_c(0, 0) = 0`` (both at rest agree), ``d_c(0, u) = 1`` for ``u ≠ 0`` (no
  direction to agree with: the value of two orthogonal directions, also the mean of
  ``d_c`` over uniformly random directions), and ``d_n(0, 0) = 0``, ``d_n(0, u) = ½``.
  No metric is ever NaN.
* **Position-only variants** (data without orientation, ``Q = None``):
  ``d₁ = d_n(p₁, p₂)``, ``d₂ = d_c(v₁, v₂)``, ``d₃ = d_n(v₁, v₂)``; they keep the
  ranges of the full metrics.
* Positions are compared in the target frame (``p̂ = R_dᵀ(p − p_d)``, the DS
  state); velocities in the world frame. ``d_n`` and ``d_c`` are invariant to a
  common rotation, so for a fixed target the choice of frame for velocities and
  quaternions does not matter.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from handover_drake.errors import HandoverError
from handover_drake.evaluation.dtw import Alignment, align_poses, normalized_distance
from handover_drake.geometry import (
    as_unit_quaternions,
    as_vectors,
    express_in_target_frame,
    moving_average,
    twists_from_poses,
)

#: Speeds at or below this (m/s for v, rad/s for ω) count as rest in d_c and d_n.
REST_SPEED = 1e-3


# ---------------------------------------------------------------------------
# Distances (section 4.2)
# ---------------------------------------------------------------------------


def cosine_distance(u, v, rest: float = 0.0) -> np.ndarray:
    """Cosine distance ``d_c(u, v) = 1 − uᵀv / (‖u‖ ‖v‖)`` (section 4.2), in ``[0, 2]``.

    Vectors with norm ``≤ rest`` count as zero: ``d_c(0, 0) = 0``, ``d_c(0, u) = 1``.
    Vectorised over leading axes; never NaN.
    """
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    nu = np.linalg.norm(u, axis=-1)
    nv = np.linalg.norm(v, axis=-1)
    zu = nu <= rest
    zv = nv <= rest
    both = ~zu & ~zv
    cos = np.zeros(np.broadcast_shapes(nu.shape, nv.shape))
    np.divide(np.sum(u * v, axis=-1), nu * nv, out=cos, where=both)
    d = 1.0 - np.clip(cos, -1.0, 1.0)
    return np.where(both, d, np.where(zu & zv, 0.0, 1.0))


def quaternion_cosine_distance(Q1, Q2) -> np.ndarray:
    """Cosine distance of unit quaternions on the hemisphere, ``1 − |Q₁ᵀQ₂| ∈ [0, 1]``.

    ``Q`` and ``−Q`` are the same rotation and give the same distance.
    """
    dot = np.abs(np.sum(np.asarray(Q1, float) * np.asarray(Q2, float), axis=-1))
    return 1.0 - np.clip(dot, 0.0, 1.0)


def _rest_to_zero(x, rest: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.where(np.linalg.norm(x, axis=-1, keepdims=True) <= rest, 0.0, x)


def pose_distance(p1, Q1, p2, Q2) -> np.ndarray:
    """``d₁(P₁, P₂) = ½ (d_n(p₁, p₂) + d_c(Q₁, Q₂))`` (section 4.2).

    Position-only variant (``Q`` is None): ``d_n(p₁, p₂)``.
    """
    dn = normalized_distance(p1, p2)
    if Q1 is None or Q2 is None:
        return dn
    return 0.5 * (dn + quaternion_cosine_distance(Q1, Q2))


def velocity_direction_distance(V1, V2, rest_speed: float = REST_SPEED) -> np.ndarray:
    """``d₂(V₁, V₂) = ½ (d_c(v₁, v₂) + d_c(ω₁, ω₂))`` (section 4.2), in ``[0, 2]``.

    ``V`` rows are ``[v; ω]`` (6 columns) or ``v`` alone (3 columns: the
    position-only variant ``d_c(v₁, v₂)``).
    """
    V1, V2 = _check_pair(V1, V2)
    dv = cosine_distance(V1[..., :3], V2[..., :3], rest=rest_speed)
    if V1.shape[-1] == 3:
        return dv
    return 0.5 * (dv + cosine_distance(V1[..., 3:], V2[..., 3:], rest=rest_speed))


def velocity_distance(V1, V2, rest_speed: float = REST_SPEED) -> np.ndarray:
    """``d₃(V₁, V₂) = ½ (d_n(v₁, v₂) + d_n(ω₁, ω₂))`` (section 4.2), in ``[0, 1]``.

    Velocities with norm ``≤ rest_speed`` count as zero. 3 columns: ``d_n(v₁, v₂)``.
    """
    V1, V2 = _check_pair(V1, V2)
    V1 = np.concatenate([_rest_to_zero(V1[..., :3], rest_speed),
                         _rest_to_zero(V1[..., 3:], rest_speed)], axis=-1)
    V2 = np.concatenate([_rest_to_zero(V2[..., :3], rest_speed),
                         _rest_to_zero(V2[..., 3:], rest_speed)], axis=-1)
    dv = normalized_distance(V1[..., :3], V2[..., :3])
    if V1.shape[-1] == 3:
        return dv
    return 0.5 * (dv + normalized_distance(V1[..., 3:], V2[..., 3:]))


def _check_pair(V1, V2):
    V1 = np.asarray(V1, dtype=float)
    V2 = np.asarray(V2, dtype=float)
    if V1.shape[-1] not in (3, 6) or V1.shape[-1] != V2.shape[-1]:
        raise HandoverError(
            f"velocities must both have 6 columns [v; ω] or both 3 (v only); got "
            f"{V1.shape} and {V2.shape}"
        )
    return V1, V2


# ---------------------------------------------------------------------------
# Trajectories and their comparison (eq. 19-20)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """Generalised positions and velocities of one motion, one row per sample.

    ``p`` (T, 3): positions in the target frame (relative to the target at that
    sample); ``Q`` (T, 4) scalar-first orientations in the target frame, or
    ``None`` for position-only data; ``V`` (T, 6) twists ``[v; ω]`` (or (T, 3)
    linear velocities when position-only) in the world frame; ``t`` (T,) seconds.
    """

    t: np.ndarray
    p: np.ndarray
    Q: np.ndarray | None
    V: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.t, float)
        p = as_vectors(self.p, "trajectory positions")
        V = np.asarray(self.V, float)
        if p.ndim != 2 or p.shape[0] < 1 or t.shape != (p.shape[0],):
            raise HandoverError(
                f"a trajectory needs t (T,) and p (T, 3) with T ≥ 1; got {t.shape}, {p.shape}"
            )
        ok = (6,) if self.Q is not None else (3, 6)
        if V.ndim != 2 or V.shape[0] != p.shape[0] or V.shape[1] not in ok:
            raise HandoverError(
                f"trajectory velocities must have shape ({p.shape[0]}, {' or '.join(map(str, ok))})"
                f"; got {V.shape}"
            )
        V = as_vectors(V, "trajectory velocities", dim=V.shape[1])
        if self.Q is None:
            V = V[:, :3]
            Q = None
        else:
            Q = as_unit_quaternions(self.Q, "trajectory quaternions")
            if Q.shape != (p.shape[0], 4):
                raise HandoverError(
                    f"trajectory quaternions must be ({p.shape[0]}, 4); got {Q.shape}"
                )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "V", V)

    @property
    def position_only(self) -> bool:
        return self.Q is None

    def __len__(self) -> int:
        return int(self.p.shape[0])


def trajectory_in_target_frame(t, p, Q, V, target_p, target_Q=None) -> Trajectory:
    """Build a :class:`Trajectory` from world-frame poses and a fixed or per-sample target.

    ``target_p`` is (3,) or (T, 3); ``target_Q`` (4,) or (T, 4), or ``None`` (identity
    target orientation, e.g. for position-only data). ``V`` stays in the world frame.
    """
    p = as_vectors(p, "positions")
    tp = np.broadcast_to(as_vectors(target_p, "target positions"), p.shape)
    if target_Q is None:
        p_hat = p - tp
        Q_hat = None if Q is None else np.asarray(Q, float)
    else:
        tq = np.broadcast_to(as_unit_quaternions(target_Q, "target quaternions"), (p.shape[0], 4))
        Q_in = np.tile([1.0, 0.0, 0.0, 0.0], (p.shape[0], 1)) if Q is None else Q
        p_hat, Q_hat = express_in_target_frame(p, Q_in, tp, tq)
        if Q is None:
            Q_hat = None
    return Trajectory(t=t, p=p_hat, Q=Q_hat, V=V)


def demonstration_trajectory(demo, filter_window: int = 1) -> Trajectory:
    """The :class:`Trajectory` of a recorded demonstration (section 4.1 velocities).

    Twists are forward differences (:func:`geometry.twists_from_poses`), smoothed with a
    centred moving average of ``filter_window`` samples; the last pose, which has no
    forward difference, is dropped. Works for position-only demonstrations (``Q = None``).
    """
    t = np.asarray(demo.t, float)
    p = np.asarray(demo.p, float)
    if t.size < 2:
        name = getattr(demo, "source", "?")
        raise HandoverError(f"demonstration {name!r} has fewer than 2 samples; drop it")
    if demo.Q is None:
        V = np.diff(p, axis=0) / np.diff(t)[:, None]
    else:
        V = twists_from_poses(t, p, demo.Q)
    V = moving_average(V, filter_window)
    tQ = getattr(demo, "target_Q", None)
    tQ = None if tQ is None else np.asarray(tQ, float)
    tp = np.asarray(demo.target_p, float)
    if tp.ndim == 2:
        tp = tp[:-1]
    if tQ is not None and tQ.ndim == 2:
        tQ = tQ[:-1]
    Q = None if demo.Q is None else np.asarray(demo.Q, float)[:-1]
    return trajectory_in_target_frame(t[:-1], p[:-1], Q, V, tp, tQ)


@dataclass(frozen=True)
class TrajectoryComparison:
    """One learned motion against one demonstration: the DTW alignment and d₁, d₂, d₃ per pair."""

    alignment: Alignment
    d1: np.ndarray
    d2: np.ndarray
    d3: np.ndarray
    label: str = ""

    @property
    def n_samples(self) -> int:
        return int(self.d1.size)


def compare_trajectories(
    learned: Trajectory, demo: Trajectory, rest_speed: float = REST_SPEED, label: str = ""
) -> TrajectoryComparison:
    """DTW-align ``learned`` with ``demo`` (local distance d_n + d_o) and evaluate d₁, d₂, d₃.

    Both must be full-pose or both position-only.
    """
    if learned.position_only != demo.position_only:
        raise HandoverError(
            "cannot compare a full-pose trajectory with a position-only one; drop the "
            "orientation of the first (Q=None) to use the position-only metrics"
        )
    al = align_poses(learned.p, learned.Q, demo.p, demo.Q)
    i, j = al.index1, al.index2
    Q1 = None if learned.Q is None else learned.Q[i]
    Q2 = None if demo.Q is None else demo.Q[j]
    return TrajectoryComparison(
        alignment=al,
        d1=pose_distance(learned.p[i], Q1, demo.p[j], Q2),
        d2=velocity_direction_distance(learned.V[i], demo.V[j], rest_speed),
        d3=velocity_distance(learned.V[i], demo.V[j], rest_speed),
        label=label,
    )


@dataclass(frozen=True)
class Metrics:
    """``M₁, M₂, M₃`` (eq. 19-20) over ``n_trajectories`` comparisons and ``n_samples`` pairs."""

    M1: float
    M2: float
    M3: float
    n_trajectories: int
    n_samples: int
    position_only: bool

    def as_dict(self) -> dict:
        return {
            "M1": self.M1,
            "M2": self.M2,
            "M3": self.M3,
            "n_trajectories": self.n_trajectories,
            "n_samples": self.n_samples,
            "position_only": self.position_only,
        }


def distance_metrics(comparisons: Iterable[TrajectoryComparison], position_only: bool | None = None
                     ) -> Metrics:
    """``M_j = (1/T) Σ_n Σ_t d_j`` over all aligned samples of all comparisons (eq. 19-20)."""
    comps = list(comparisons)
    if not comps:
        raise HandoverError("no trajectories to evaluate; give at least one demonstration")
    d1 = np.concatenate([c.d1 for c in comps])
    d2 = np.concatenate([c.d2 for c in comps])
    d3 = np.concatenate([c.d3 for c in comps])
    return Metrics(
        M1=float(d1.mean()),
        M2=float(d2.mean()),
        M3=float(d3.mean()),
        n_trajectories=len(comps),
        n_samples=int(d1.size),
        position_only=bool(position_only) if position_only is not None else False,
    )


def evaluate_pairs(pairs, rest_speed: float = REST_SPEED) -> Metrics:
    """M₁-M₃ of ``(learned, demo)`` :class:`Trajectory` pairs (eq. 19-20)."""
    comps = []
    po = None
    for k, (a, b) in enumerate(pairs):
        comps.append(compare_trajectories(a, b, rest_speed=rest_speed, label=str(k)))
        po = a.position_only
    return distance_metrics(comps, position_only=po)
