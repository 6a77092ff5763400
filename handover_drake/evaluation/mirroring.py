"""The mirroring hypothesis test of section 3.2.

Repeated demonstrations ``T_i`` start from a pose ``P`` and ``T_mi`` from its mirror
``P_m`` (about the target frame's yz-plane), all toward one fixed target. The test:

1. Align every trajectory by DTW (local distance ``d_n + d_o``, eq. 17-18) to a
   reference repetition from ``P``, so all have the reference's length.
2. Distance trajectories between every pair ``{T_i, T_j}``, ``i < j`` (45 for 10
   repetitions), per aligned sample: the Euclidean distance of positions and the
   cosine distance of quaternions (``1 − |Q₁ᵀQ₂|``).
3. The admissible region is the per-sample mean ± standard deviation of those
   distance trajectories.
4. Reflect each ``T_mi`` about the yz-plane (eq. 12, 14) into ``T̂_mi`` and compute the
   distance trajectories of every pair ``{T_i, T̂_mj}``; report the fraction of their
   samples inside the region.

Because the region is mean ± one standard deviation, even the within-``P`` distance
trajectories themselves are only partly inside it (about 68 % for Gaussian spread);
:class:`MirroringResult` reports that fraction too, as the calibration of the number,
and also the fraction below the upper bound (no more different than the admissible
variability: distances smaller than the region are closer than typical, not worse).

All poses are in the target frame (position relative to the target, metres).
:func:`synthetic_mirroring_demonstrations` makes SYNTHETIC repeated demonstrations that
do or do not obey mirroring, for tests and the ``validate-mirroring`` demo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations, product

import numpy as np

from handover_drake.errors import HandoverError
from handover_drake.evaluation.dtw import align_poses
from handover_drake.evaluation.metrics import quaternion_cosine_distance
from handover_drake.geometry import (
    YZ_PLANE_NORMAL,
    as_unit_quaternions,
    as_vectors,
    axis_angle_to_quaternion,
    express_in_target_frame,
    minimum_jerk,
    mirror_pose,
    quaternion_product,
)


@dataclass(frozen=True)
class PoseTrajectory:
    """Positions ``p`` (T, 3) and scalar-first quaternions ``Q`` (T, 4) or None, target frame."""

    p: np.ndarray
    Q: np.ndarray | None = None

    def __post_init__(self):
        p = as_vectors(self.p, "positions")
        if p.ndim != 2 or p.shape[0] < 2:
            raise HandoverError(f"a trajectory needs positions (T, 3) with T ≥ 2; got {p.shape}")
        object.__setattr__(self, "p", p)
        if self.Q is not None:
            Q = as_unit_quaternions(self.Q, "quaternions")
            if Q.shape != (p.shape[0], 4):
                raise HandoverError(f"quaternions must have shape ({p.shape[0]}, 4); got {Q.shape}")
            object.__setattr__(self, "Q", Q)

    def mirrored(self, normal=YZ_PLANE_NORMAL) -> PoseTrajectory:
        """The reflection ``T̂`` about the plane ⟂ ``normal`` (eq. 12 for p, eq. 14 for Q)."""
        if self.Q is None:
            p_m, _ = mirror_pose(self.p, np.tile([1.0, 0, 0, 0], (len(self.p), 1)), normal)
            return PoseTrajectory(p_m, None)
        return PoseTrajectory(*mirror_pose(self.p, self.Q, normal))


def pose_trajectory_from_demonstration(demo) -> PoseTrajectory:
    """A demonstration's giver poses expressed in its target frame (Algorithm 1, step 1).

    A missing target orientation (``target_Q is None``) is the identity.
    """
    tp = np.asarray(demo.target_p, float)
    tQ = getattr(demo, "target_Q", None)
    tQ = np.array([1.0, 0.0, 0.0, 0.0]) if tQ is None else np.asarray(tQ, float)
    Q = demo.Q if demo.Q is not None else np.tile([1.0, 0, 0, 0], (len(demo.p), 1))
    p_hat, Q_hat = express_in_target_frame(demo.p, Q, tp, tQ)
    return PoseTrajectory(p_hat, None if demo.Q is None else Q_hat)


def _as_pose_trajectory(x) -> PoseTrajectory:
    if isinstance(x, PoseTrajectory):
        return x
    if hasattr(x, "target_p"):
        return pose_trajectory_from_demonstration(x)
    if isinstance(x, tuple) and len(x) == 2:
        return PoseTrajectory(*x)
    raise HandoverError(
        f"cannot use a {type(x).__name__} as a trajectory; pass a PoseTrajectory, a "
        "Demonstration, or a (p, Q) tuple"
    )


def align_to_reference(reference: PoseTrajectory, traj: PoseTrajectory) -> PoseTrajectory:
    """Resample ``traj`` onto the samples of ``reference`` along their DTW alignment.

    Each reference sample gets the mean of the samples of ``traj`` matched to it
    (quaternions sign-aligned to the reference, averaged and renormalised), so the
    result has the reference's length.
    """
    if (reference.Q is None) != (traj.Q is None):
        raise HandoverError("mix of position-only and full-pose trajectories; use one kind")
    al = align_poses(reference.p, reference.Q, traj.p, traj.Q)
    n = len(reference.p)
    counts = np.bincount(al.index1, minlength=n).astype(float)[:, None]
    p = np.zeros((n, 3))
    np.add.at(p, al.index1, traj.p[al.index2])
    p /= counts
    if traj.Q is None:
        return PoseTrajectory(p, None)
    q = traj.Q[al.index2]
    sign = np.where(np.sum(q * reference.Q[al.index1], axis=-1) < 0.0, -1.0, 1.0)
    Q = np.zeros((n, 4))
    np.add.at(Q, al.index1, q * sign[:, None])
    Q /= np.linalg.norm(Q, axis=-1, keepdims=True)
    return PoseTrajectory(p, Q)


def distance_trajectory(a: PoseTrajectory, b: PoseTrajectory):
    """Per-sample distances of two equally long trajectories: (‖p_a − p_b‖, 1 − |Q_aᵀQ_b|).

    The orientation part is ``None`` for position-only trajectories.
    """
    dp = np.linalg.norm(a.p - b.p, axis=-1)
    do = None if a.Q is None else quaternion_cosine_distance(a.Q, b.Q)
    return dp, do


@dataclass(frozen=True)
class AdmissibleRegion:
    """Per-sample mean ± std of the within-``P`` distance trajectories (section 3.2)."""

    position_mean: np.ndarray
    position_std: np.ndarray
    orientation_mean: np.ndarray | None
    orientation_std: np.ndarray | None

    def inside(self, dp, do=None) -> np.ndarray:
        """Boolean mask of samples inside the region (both channels when orientations exist)."""
        ok = np.abs(np.asarray(dp) - self.position_mean) <= self.position_std
        if self.orientation_mean is not None and do is not None:
            ok &= np.abs(np.asarray(do) - self.orientation_mean) <= self.orientation_std
        return ok

    def below_upper(self, dp, do=None) -> np.ndarray:
        """Samples no further apart than the region's upper bound (mean + std)."""
        ok = np.asarray(dp) <= self.position_mean + self.position_std
        if self.orientation_mean is not None and do is not None:
            ok &= np.asarray(do) <= self.orientation_mean + self.orientation_std
        return ok


@dataclass(frozen=True)
class MirroringResult:
    """The outcome of the section 3.2 test.

    ``within_*`` are the distance trajectories among repetitions from ``P``
    (n_pairs, T); ``mirrored_*`` those between ``T_i`` and the reflected ``T̂_mj``.
    """

    region: AdmissibleRegion
    within_position: np.ndarray
    within_orientation: np.ndarray | None
    mirrored_position: np.ndarray
    mirrored_orientation: np.ndarray | None
    reference_index: int

    def _frac(self, fn, dp, do) -> float:
        return float(np.mean(fn(dp, do)))

    @property
    def inside_fraction(self) -> float:
        """Fraction of the mirrored distance samples inside the region (all channels)."""
        return self._frac(self.region.inside, self.mirrored_position, self.mirrored_orientation)

    @property
    def inside_fraction_position(self) -> float:
        return self._frac(self.region.inside, self.mirrored_position, None)

    @property
    def inside_fraction_orientation(self) -> float | None:
        if self.mirrored_orientation is None:
            return None
        r = self.region
        return float(np.mean(np.abs(self.mirrored_orientation - r.orientation_mean)
                             <= r.orientation_std))

    @property
    def below_upper_fraction(self) -> float:
        """Fraction of mirrored distance samples at or below mean + std (all channels)."""
        return self._frac(self.region.below_upper, self.mirrored_position,
                          self.mirrored_orientation)

    @property
    def within_inside_fraction(self) -> float:
        """The same inside-fraction for the within-``P`` distance trajectories (calibration)."""
        return self._frac(self.region.inside, self.within_position, self.within_orientation)

    @property
    def within_below_upper_fraction(self) -> float:
        return self._frac(self.region.below_upper, self.within_position, self.within_orientation)

    @property
    def relative_inside_fraction(self) -> float:
        """``inside_fraction / within_inside_fraction``: about 1 when mirroring holds."""
        w = self.within_inside_fraction
        return float(self.inside_fraction / w) if w > 0 else 0.0

    def as_dict(self) -> dict:
        return {
            "inside_fraction": self.inside_fraction,
            "relative_inside_fraction": self.relative_inside_fraction,
            "inside_fraction_position": self.inside_fraction_position,
            "inside_fraction_orientation": self.inside_fraction_orientation,
            "below_upper_fraction": self.below_upper_fraction,
            "within_inside_fraction": self.within_inside_fraction,
            "within_below_upper_fraction": self.within_below_upper_fraction,
            "n_within_pairs": int(self.within_position.shape[0]),
            "n_mirrored_pairs": int(self.mirrored_position.shape[0]),
            "n_samples": int(self.within_position.shape[1]),
            "reference_index": self.reference_index,
            "position_only": self.within_orientation is None,
        }


def validate_mirroring(
    from_P: Sequence, from_Pm: Sequence, *, reference_index: int = 0, normal=YZ_PLANE_NORMAL
) -> MirroringResult:
    """Test the mirroring hypothesis (section 3.2) on repetitions from ``P`` and from ``P_m``.

    ``from_P`` and ``from_Pm`` are sequences of :class:`PoseTrajectory`, ``(p, Q)`` tuples
    or Demonstrations, poses in (or with) the fixed target frame. At least 3 repetitions
    from ``P`` (so the region has a spread) and 1 from ``P_m`` are needed.
    """
    A = [_as_pose_trajectory(x) for x in from_P]
    B = [_as_pose_trajectory(x).mirrored(normal) for x in from_Pm]
    if len(A) < 3:
        raise HandoverError(
            f"the mirroring test needs at least 3 repetitions from P to define the admissible "
            f"region; got {len(A)}"
        )
    if not B:
        raise HandoverError("the mirroring test needs at least 1 repetition from P_m; got 0")
    if not 0 <= reference_index < len(A):
        raise HandoverError(f"reference_index {reference_index} is not in 0..{len(A) - 1}")
    if len({x.Q is None for x in A + B}) > 1:
        raise HandoverError("mix of position-only and full-pose trajectories; use one kind")
    ref = A[reference_index]
    A_al = [align_to_reference(ref, a) for a in A]
    B_al = [align_to_reference(ref, b) for b in B]

    def stack(pairs):
        dists = [distance_trajectory(x, y) for x, y in pairs]
        dp = np.stack([d[0] for d in dists])
        do = None if dists[0][1] is None else np.stack([d[1] for d in dists])
        return dp, do

    wp, wo = stack(combinations(A_al, 2))
    mp, mo = stack(product(A_al, B_al))
    region = AdmissibleRegion(
        position_mean=wp.mean(axis=0),
        position_std=wp.std(axis=0),
        orientation_mean=None if wo is None else wo.mean(axis=0),
        orientation_std=None if wo is None else wo.std(axis=0),
    )
    return MirroringResult(region, wp, wo, mp, mo, reference_index)


# ---------------------------------------------------------------------------
# SYNTHETIC repeated demonstrations (for tests and the CLI demo)
# ---------------------------------------------------------------------------


def _repetition(rng, p0, rv0, bow, bump, duration, rate, start_error, noise):
    """One noisy repetition from (p0, rotation vector rv0) to the target at the origin."""
    T = max(round(duration * rng.uniform(0.85, 1.15) * rate), 10)
    s = np.linspace(0.0, 1.0, T) ** rng.uniform(0.85, 1.15)  # timing variability
    sig = minimum_jerk(s)[:, None]
    arc = np.sin(np.pi * sig)
    p_start = p0 + rng.normal(0.0, start_error, 3)
    p = (1.0 - sig) * p_start + arc * bow + rng.normal(0.0, noise, (T, 3))
    rv_start = rv0 + rng.normal(0.0, 0.05, 3)
    # orientation: from the start rotation to identity, with a mid-motion wrist turn
    q = quaternion_product(axis_angle_to_quaternion(arc * bump),
                           axis_angle_to_quaternion((1.0 - sig) * rv_start))
    return PoseTrajectory(p, q)


def synthetic_mirroring_demonstrations(
    n_repetitions: int = 10,
    *,
    obey: bool = True,
    seed: int = 0,
    start=(-0.30, 0.12, -0.35),
    start_rotation=(0.35, -0.5, 0.4),
    bow=(-0.08, 0.05, 0.07),
    wrist_turn=(0.0, 0.25, 0.35),
    duration: float = 1.5,
    rate: float = 60.0,
    start_error: float = 0.02,
    noise: float = 0.002,
):
    """SYNTHETIC repetitions from a pose ``P`` and from its mirror ``P_m`` (section 3.2 set-up).

    Positions in metres in the target frame; the target is the origin with identity
    orientation. Each repetition has a random start error (``start_error`` m, about 0.05
    rad), random duration and timing, and ``noise`` m of measurement noise. With
    ``obey=True`` the nominal motion from ``P_m`` is the exact reflection of the one from
    ``P`` (path bow reflected by eq. 12, wrist turn by eq. 14). With ``obey=False`` it
    starts from ``P_m`` but is not a reflection: its path bows and its wrist turns the
    same way as from ``P``, so its reflection differs from the motions from ``P`` mid-way.

    Returns ``(from_P, from_Pm)``, two lists of :class:`PoseTrajectory`.
    """
    if n_repetitions < 3:
        raise HandoverError(f"n_repetitions must be at least 3; got {n_repetitions}")
    rng = np.random.default_rng(seed)
    p0 = np.asarray(start, float)
    if p0[0] >= 0:
        raise HandoverError("the start P must lie in the trained half-space x < 0")
    rv0 = np.asarray(start_rotation, float)
    bow = np.asarray(bow, float)
    bump = np.asarray(wrist_turn, float)
    H = np.diag([-1.0, 1.0, 1.0])
    pseudo = np.diag([1.0, -1.0, -1.0])  # det(H) H, eq. 14
    p0_m, rv0_m = H @ p0, pseudo @ rv0
    bow_m, bump_m = (H @ bow, pseudo @ bump) if obey else (bow, bump)
    from_P = [
        _repetition(rng, p0, rv0, bow, bump, duration, rate, start_error, noise)
        for _ in range(n_repetitions)
    ]
    from_Pm = [
        _repetition(rng, p0_m, rv0_m, bow_m, bump_m, duration, rate, start_error, noise)
        for _ in range(n_repetitions)
    ]
    return from_P, from_Pm
