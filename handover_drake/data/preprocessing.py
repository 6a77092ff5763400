"""From demonstrations to DS training pairs (sections 3 and 4.1).

The pipeline, each step a function:

1. :func:`~handover_drake.data.demonstration.giver_target_pose` — the giver's target
   frame is the receiver's hand frame rotated 180° about its y-axis, plus a constant
   offset expressed in the receiver's hand frame (section 3). Loaders apply it to
   recorded receiver poses.
2. :func:`trim_still` — drop the still start and end of a recording;
   :func:`cut_at_closest` — end a full handover recording where the hands are closest;
   :func:`resample` — optional uniform resampling (linear positions, slerp orientations).
3. :func:`demonstration_state` — ``ξ = target_frame_state(p, Q, p_d, Q_d)`` (eq. 3,
   Algorithm 1 steps 1-4) per sample; ``ξ = R_dᵀ (p - p_d)`` for position-only data.
4. :func:`demonstration_twists` — ``V̂ = [R_dᵀ v; R_dᵀ ω]`` with ``(v, ω)`` from
   finite differences (section 4.1, :func:`geometry.twists_from_poses`) filtered by a
   moving average.
5. :func:`split_half_space` — demonstrations starting in ``x̂ < 0`` of the target frame
   train, the rest test (section 4.1: 25 from ``x < 0`` train, 25 from anywhere test).

:func:`training_pairs` and :func:`load_training_set` put these together; the
result feeds ``fit_stable_ds(X, Y)`` directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from handover_drake import geometry
from handover_drake.data.demonstration import MIN_SAMPLES, Demonstration
from handover_drake.data.loaders import load_demonstrations
from handover_drake.errors import DataError

#: Default moving-average window (samples) for the finite-difference twists.
DEFAULT_FILTER_WINDOW = 5


# ---------------------------------------------------------------------------
# Trimming and resampling
# ---------------------------------------------------------------------------


def hand_speed(demo: Demonstration, window: int | None = None) -> np.ndarray:
    """Filtered speed of the giver's hand per sample, ``(N,)`` (m/s).

    Central differences smoothed by a moving average of ``window`` samples
    (default: about 0.1 s, at least 5 samples).
    """
    if window is None:
        window = max(DEFAULT_FILTER_WINDOW, round(0.1 * demo.sample_rate))
    v = np.gradient(demo.p, demo.t, axis=0)
    return np.linalg.norm(geometry.moving_average(v, min(window, demo.n_samples)), axis=1)


def trim_still(demo: Demonstration, still_fraction: float = 0.1) -> Demonstration:
    """Drop the still start and end: samples before the hand's speed first exceeds
    ``still_fraction`` of its peak, and after it last does (one sample kept each side).

    Recordings padded by holding the last position (the STL KTH files) lose the pad.
    """
    if not 0.0 <= still_fraction < 1.0:
        raise DataError(f"still_fraction must be in [0, 1); got {still_fraction}")
    speed = hand_speed(demo)
    moving = np.flatnonzero(speed > still_fraction * speed.max())
    if moving.size == 0:
        raise DataError(f"{demo.source}: the hand never moves; nothing to learn from")
    start = max(int(moving[0]) - 1, 0)
    stop = min(int(moving[-1]) + 2, demo.n_samples)
    if stop - start < MIN_SAMPLES:
        raise DataError(
            f"{demo.source}: only {stop - start} samples remain after trimming the still "
            f"start and end (need {MIN_SAMPLES}); lower still_fraction or check the recording."
        )
    return demo.select(slice(start, stop))


def cut_at_closest(demo: Demonstration) -> Demonstration:
    """End the demonstration where the giver's hand is closest to its target.

    For full handover recordings (reach, transfer, retract) this keeps the reach.
    """
    d = np.linalg.norm(demo.p - demo.target_positions(), axis=1)
    stop = max(int(np.argmin(d)) + 1, MIN_SAMPLES)
    return demo.select(slice(0, min(stop, demo.n_samples)))


def resample(demo: Demonstration, rate: float) -> Demonstration:
    """Resample uniformly at ``rate`` Hz: positions linearly, orientations by slerp."""
    if not (rate > 0 and math.isfinite(rate)):
        raise DataError(f"resampling rate must be a positive number of Hz; got {rate}")
    t = np.arange(demo.t[0], demo.t[-1] + 0.5 / rate, 1.0 / rate)
    t = t[t <= demo.t[-1]]
    if t.size < MIN_SAMPLES:
        raise DataError(
            f"{demo.source}: resampling {demo.duration:.3g} s at {rate:g} Hz leaves "
            f"{t.size} samples (need {MIN_SAMPLES}); use a higher rate."
        )

    def lerp(a):
        return np.stack([np.interp(t, demo.t, a[:, j]) for j in range(a.shape[1])], axis=1)

    def slerp(q):
        rot = Rotation.from_quat(q, scalar_first=True)
        return Slerp(demo.t, rot)(t).as_quat(scalar_first=True)

    return Demonstration(
        t=t,
        p=lerp(demo.p),
        Q=None if demo.Q is None else slerp(demo.Q),
        target_p=lerp(demo.target_p) if demo.target_p.ndim == 2 else demo.target_p,
        target_Q=(
            slerp(demo.target_Q)
            if demo.target_Q is not None and demo.target_Q.ndim == 2
            else demo.target_Q
        ),
        source=demo.source,
        meta={**demo.meta, "resampled_hz": float(rate)},
    )


def prepare(
    demo: Demonstration,
    *,
    trim: bool = True,
    still_fraction: float = 0.1,
    closest: bool = False,
    resample_hz: float | None = None,
) -> Demonstration:
    """Optional cut at the closest approach, trimming of the still ends, resampling."""
    if closest:
        demo = cut_at_closest(demo)
    if trim:
        demo = trim_still(demo, still_fraction)
    if resample_hz is not None:
        demo = resample(demo, resample_hz)
    return demo


# ---------------------------------------------------------------------------
# DS state and target-frame twists (eq. 3, Algorithm 1, section 4.1)
# ---------------------------------------------------------------------------


def demonstration_state(demo: Demonstration) -> np.ndarray:
    """DS state per sample in the target frame, ``(N, d)``.

    6-D: ``ξ = target_frame_state(p, Q, p_d, Q_d)`` (eq. 3, Algorithm 1 steps 1-4).
    Position-only: ``ξ = R_dᵀ (p - p_d)``; planar: ``ξ = p - p_d``.
    """
    if demo.p.shape[1] == 2:
        return demo.p - demo.target_positions()
    if demo.Q is None:
        return np.einsum("nji,nj->ni", demo.target_rotations(), demo.p - demo.target_positions())
    return geometry.target_frame_state(
        demo.p, demo.Q, demo.target_positions(), demo.target_quaternions()
    )


def demonstration_twists(
    demo: Demonstration, filter_window: int = DEFAULT_FILTER_WINDOW
) -> np.ndarray:
    """Filtered finite-difference twists in the target frame, ``(N - 1, d)`` (section 4.1).

    ``(v, ω)`` from :func:`geometry.twists_from_poses` (world frame, forward
    differences), smoothed by :func:`geometry.moving_average`, then rotated into
    the target frame of each sample: ``V̂ = [R_dᵀ v; R_dᵀ ω]``.
    """
    window = min(int(filter_window), demo.n_samples - 1)
    if demo.Q is not None:
        V = geometry.twists_from_poses(demo.t, demo.p, demo.Q)
    else:
        V = np.diff(demo.p, axis=0) / np.diff(demo.t)[:, None]
    V = geometry.moving_average(V, max(window, 1))
    if demo.p.shape[1] == 2:
        return V
    R_dT = np.swapaxes(demo.target_rotations()[:-1], -1, -2)
    parts = [np.einsum("nij,nj->ni", R_dT, V[:, k : k + 3]) for k in range(0, V.shape[1], 3)]
    return np.concatenate(parts, axis=1)


def training_pairs(demos, filter_window: int = DEFAULT_FILTER_WINDOW):
    """Stack ``(ξ, V̂)`` pairs of all demonstrations: ``X, Y`` of shape ``(T, d)``.

    One pair per sample but the last of each demonstration (forward differences).
    """
    demos = list(demos)
    if not demos:
        raise DataError("no demonstrations to make training pairs from")
    dims = {d.dim for d in demos}
    if len(dims) > 1:
        raise DataError(f"demonstrations mix state dimensions {sorted(dims)}; use one kind")
    X = [demonstration_state(d)[:-1] for d in demos]
    Y = [demonstration_twists(d, filter_window) for d in demos]
    return np.concatenate(X), np.concatenate(Y)


def shift_targets(demos, delta) -> list[Demonstration]:
    """Move every target by the constant ``delta`` expressed in the target frame.

    ``p_d ← p_d + R_d δ``, so ``p̂ ← p̂ − δ``: the same as adding the constant offset
    ``R_y(π) δ`` in the receiver's hand frame (section 3). Orientations are unchanged.
    """
    delta = np.asarray(delta, dtype=float)
    out = []
    for d in demos:
        if delta.shape != (d.p.shape[1],) or not np.all(np.isfinite(delta)):
            raise DataError(f"target shift must be {d.p.shape[1]} finite numbers; got {delta}")
        if d.p.shape[1] == 2:
            tp = d.target_p + delta
        else:
            shift = np.einsum("nij,j->ni", d.target_rotations(), delta)
            fixed = d.target_p.ndim == 1 and (d.target_Q is None or d.target_Q.ndim == 1)
            tp = d.target_p + shift[0] if fixed else d.target_positions() + shift
        out.append(replace(d, target_p=tp))
    return out


def mean_final_offset(demos) -> np.ndarray:
    """Mean final position state ``p̂`` over ``demos``: the constant target offset (in the
    target frame) that makes the demonstrations end, on average, at ``ξ = 0``."""
    return np.mean([demonstration_state(d)[-1, : d.p.shape[1]] for d in demos], axis=0)


# ---------------------------------------------------------------------------
# Half-space split and mirroring (section 3, 4.1)
# ---------------------------------------------------------------------------


def start_side(demo: Demonstration) -> float:
    """``x̂`` of the first sample in the target frame (< 0: the training half-space)."""
    return float(demonstration_state(demo)[0, 0])


def mirror_demonstration(demo: Demonstration) -> Demonstration:
    """The demonstration reflected about the yz-plane of its target frame (eq. 12, 14).

    Positions are reflected as polar vectors, the hand frame as in Algorithm 1
    step 2; the result is expressed back in the original (world) frame, with the
    same target. Its states and twists are ``mirror_state`` / ``mirror_twist`` of
    the original's.
    """
    R_d = demo.target_rotations()
    p_t = demo.target_positions()
    if demo.p.shape[1] == 2:
        p = p_t + (demo.p - p_t) * np.array([-1.0, 1.0])
        return replace(demo, p=p, source=demo.source + " (mirrored)")
    p_hat = np.einsum("nji,nj->ni", R_d, demo.p - p_t)
    p = p_t + np.einsum("nij,nj->ni", R_d, geometry.reflect_polar(p_hat))
    Q = None
    if demo.Q is not None:
        R_hat = np.swapaxes(R_d, -1, -2) @ geometry.quaternion_to_rotation_matrix(demo.Q)
        Q = geometry.rotation_matrix_to_quaternion(R_d @ geometry.mirror_rotation(R_hat))
    return replace(demo, p=p, Q=Q, source=demo.source + " (mirrored)")


def split_half_space(demos, n_train: int | None = None, *, half_space: bool = True, seed=0):
    """Split demonstrations into training and test lists (section 4.1).

    With ``half_space`` the training demonstrations are drawn (seeded) from those
    starting at ``x̂ < 0`` of the target frame; every other demonstration tests,
    including all that start at ``x̂ ≥ 0`` (which the DS reaches by mirroring).
    Without it they are drawn from all. ``n_train`` defaults to half of all
    demonstrations (at most all candidates). A single demonstration trains, with an
    empty test list.
    """
    demos = list(demos)
    if not demos:
        raise DataError("no demonstrations to split into train and test")
    if half_space:
        candidates = [i for i, d in enumerate(demos) if start_side(d) < 0.0]
        if not candidates:
            raise DataError(
                "no demonstration starts in the training half-space x̂ < 0 of the target "
                "frame; check the target frame (receiver hand rotated 180° about y) or split "
                "without it (evaluate --split random; half_space=False in Python)"
            )
    else:
        candidates = list(range(len(demos)))
    if len(demos) == 1:  # one recording: train on it, nothing left to test
        return demos, []
    if n_train is None:
        n_train = min(len(candidates), max(1, len(demos) // 2))
    if not 1 <= n_train <= len(candidates) or n_train >= len(demos):
        raise DataError(
            f"n_train = {n_train} training demonstrations requested but {len(candidates)} "
            f"candidates of {len(demos)} are available (at least one must be left to test)."
        )
    rng = np.random.default_rng(seed)
    chosen = set(rng.choice(np.array(candidates), size=n_train, replace=False).tolist())
    train = [d for i, d in enumerate(demos) if i in chosen]
    test = [d for i, d in enumerate(demos) if i not in chosen]
    return train, test


def choose_split(demos, half_space: bool | str = True):
    """``(demos, use_half_space, note)`` for :func:`split_half_space` (see
    :func:`load_training_set` for ``"auto"`` and ``"mirror"``). ``note`` says, in one
    sentence, when the data set has no demonstration on one side of ``x̂ = 0``."""
    if half_space not in (True, False, "auto", "mirror"):
        raise DataError(f"half_space must be True, False, 'auto' or 'mirror'; got {half_space!r}")
    demos = list(demos)
    sides = np.array([start_side(d) for d in demos]) if demos else np.empty(0)
    n_in, n_out = int(np.sum(sides < 0.0)), int(np.sum(sides >= 0.0))
    if half_space is False:
        return demos, False, None
    if n_in == 0 and n_out and half_space == "auto":
        return demos, False, (
            f"{_none_of(n_out)} in the half-space x̂ < 0, so there is no untrained "
            "side: train and test are a seeded split of all")
    if n_in == 0 and n_out and half_space == "mirror":
        return [mirror_demonstration(d) for d in demos], True, (
            f"{_none_of(n_out)} in the half-space x̂ < 0: mirrored into it "
            "(eq. 12-16) to train there")
    if n_out == 0 and n_in and half_space in ("auto", "mirror") and len(demos) > 1:
        return demos, True, (
            f"all {n_in} demonstrations start in the half-space x̂ < 0: there is no untrained "
            "side to test mirroring on")
    return demos, True, None


def _none_of(n: int) -> str:
    return ("the only demonstration does not start" if n == 1
            else f"none of the {n} demonstrations starts")


@dataclass
class TrainingSet:
    """Training and test pairs ``(ξ, V̂)`` with the demonstrations they came from."""

    X_train: np.ndarray
    Y_train: np.ndarray
    X_test: np.ndarray
    Y_test: np.ndarray
    demos_train: list = field(default_factory=list)
    demos_test: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        return int(self.X_train.shape[1])


def make_training_set(
    demos_train, demos_test, *, filter_window: int = DEFAULT_FILTER_WINDOW, info=None
) -> TrainingSet:
    """Training pairs of both lists (no test pairs if ``demos_test`` is empty)."""
    X, Y = training_pairs(demos_train, filter_window)
    if demos_test:
        Xt, Yt = training_pairs(demos_test, filter_window)
    else:
        Xt, Yt = np.empty((0, X.shape[1])), np.empty((0, X.shape[1]))
    if Xt.shape[1] != X.shape[1]:
        raise DataError("training and test demonstrations have different state dimensions")
    info = dict(info or {})
    info.update(
        n_demos_train=len(demos_train),
        n_demos_test=len(demos_test),
        n_pairs_train=int(X.shape[0]),
        n_pairs_test=int(Xt.shape[0]),
        dim=int(X.shape[1]),
        filter_window=int(filter_window),
    )
    return TrainingSet(X, Y, Xt, Yt, list(demos_train), list(demos_test), info)


#: Keyword options of :func:`load_training_set` that go to the loader.
LOADER_OPTIONS = {"target_offset", "rate", "giver_bone", "taker_bone", "units", "frame",
                  "topic", "target_topic", "receiver_topic"}

#: The value of ``target_offset`` that estimates the offset from the data.
FINAL_MEAN = "final_mean"


def load_training_set(
    path,
    format: str,
    *,
    half_space: bool | str = True,
    seed: int = 0,
    n_train: int | None = None,
    filter_window: int = DEFAULT_FILTER_WINDOW,
    trim: bool = True,
    still_fraction: float = 0.1,
    closest: bool | None = None,
    resample_hz: float | None = None,
    **loader_options,
) -> TrainingSet:
    """Read demonstrations, preprocess them (section 4.1) and split them into train/test.

    ``format`` is one of :data:`handover_drake.data.loaders.FORMATS`; loader options
    (``target_offset``, ``rate``, ``giver_bone``, ``taker_bone``, ``units``, ``frame``) are
    passed on. ``target_offset="final_mean"`` (the default for the human-human handover sets
    ``stl`` and ``kth``, where the hands hold opposite ends of the baton, 0.35-0.4 m
    apart) estimates the constant offset as the mean final hand position in the
    target frame over all demonstrations after trimming (:func:`mean_final_offset`),
    so they end on average at ``ξ = 0``; it is recorded in
    ``info["target_offset_estimated"]`` (target frame, metres).
    ``closest`` (default: on for the full ``kth`` recordings) ends each demonstration
    where the hands are closest. See :func:`split_half_space` for ``half_space``,
    ``n_train`` and ``seed``; ``half_space`` may also be ``"auto"`` (the half-space split
    when a demonstration starts in ``x̂ < 0``, else a seeded split of all) or ``"mirror"``
    (the half-space split; a set with no demonstration in ``x̂ < 0`` is first mirrored into
    it, eq. 12-16). ``info["split"]`` says which split was made and ``info["split_note"]``
    why, when it is not the one asked for or leaves no untrained side.
    """
    unknown = set(loader_options) - LOADER_OPTIONS
    if unknown:
        raise DataError(
            f"unknown preprocessing option(s) {sorted(unknown)}; known: filter_window, trim, "
            f"still_fraction, closest, resample_hz, n_train, {', '.join(sorted(LOADER_OPTIONS))}"
        )
    offset = loader_options.get("target_offset", FINAL_MEAN if format in ("stl", "kth") else None)
    estimate = isinstance(offset, str)
    if estimate:
        if offset != FINAL_MEAN:
            raise DataError(f"target_offset must be 3 numbers or {FINAL_MEAN!r}; got {offset!r}")
        loader_options.pop("target_offset", None)
    demos = load_demonstrations(path, format, **loader_options)
    if closest is None:
        closest = format == "kth"
    demos = [
        prepare(d, trim=trim, still_fraction=still_fraction, closest=closest,
                resample_hz=resample_hz)
        for d in demos
    ]
    extra = {}
    if estimate:
        delta = mean_final_offset(demos)
        demos = shift_targets(demos, delta)
        extra = {"target_offset": FINAL_MEAN, "target_offset_estimated": delta.tolist()}
    demos, use_half_space, note = choose_split(demos, half_space)
    train, test = split_half_space(demos, n_train, half_space=use_half_space, seed=seed)
    info = {
        "path": str(path),
        "format": format,
        "half_space": bool(use_half_space),
        "split": "half-space" if use_half_space else "random",
        "split_note": note,
        "seed": int(seed),
        "n_demos": len(demos),
        "trim": bool(trim),
        "still_fraction": float(still_fraction),
        "closest": bool(closest),
        "resample_hz": resample_hz,
        **{k: v for k, v in loader_options.items()},
        **extra,
    }
    return make_training_set(train, test, filter_window=filter_window, info=info)
