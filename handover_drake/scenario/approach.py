"""The approach as the paper shows it, measured from a simulated handover's logs.

Pure functions of the logged PLANT poses (``logs["giver_pose"]``, ``logs["receiver_pose"]``:
the hands' frames read from the MultibodyPlant every 10 ms), never of the policy's own
state. The approach of a hand is the part of its motion from the start (t = 0) up to the
joint grasp (the first logged instant at or after ``events["joint_grasp"]``; the whole log
if there was none), so what happens after the grasp (the receiver's pull, the giver's halt
or retreat) does not enter.

Per hand (:func:`hand_approach`):

- ``path_length`` (m): the length of the hand's path;
- ``peak_speed`` (m/s) and ``peak_time`` (s) of the linear speed after a 50 ms centred
  moving average (:data:`SMOOTHING_WINDOW`);
- ``n_peaks``: local maxima of that speed with a prominence of at least
  :data:`PEAK_PROMINENCE` of the peak (1 = a single bell); ``n_motions``: those of them
  reaching :data:`MOTION_SPEED` (a scripted receiver's pose changes);
- ``final_monotone_fraction``: over the last 30 % of the path (by arc length), the fraction
  of sample-to-sample steps whose speed does not rise by more than
  :data:`MONOTONE_TOLERANCE` of the peak (1 = the hand slows down all the way);
- ``time_at_cap``: the fraction of the approach's samples with the smoothed linear speed
  at or above :data:`CAP_FRACTION` of the hand speed limit (or the angular speed at that
  fraction of its limit);
- ``path_bend`` (m): the largest distance of the path from the chord between its start
  and its end.

Per DS-driven hand, :func:`ds_approach` adds the DS rolled out alone from the hand's start
toward its target at the start (the kinematic rollout of :func:`handover_drake.ds.rollout`,
no filter, no IK, no speed limit): ``rollout_peak_speed`` and ``peak_over_rollout`` (the
hand's peak / the rollout's), and the domain check ``outside_domain``: the fraction of the
approach's samples whose DS state ξ (computed from the plant poses and the scenario's
targets) has a GMM log-density below the 1st percentile of the training states'
(:func:`handover_drake.ds.pose_ds.outside_domain`).
"""

from __future__ import annotations

import math

import numpy as np

from handover_drake import geometry as geo
from handover_drake.ds import rollout
from handover_drake.ds.pose_ds import outside_domain
from handover_drake.scenario.frames import hand_target_offset, pose_from_config
from handover_drake.systems.poses import pose_from_vector, pose_vector

#: The centred moving average applied to speeds, s (5 samples at the 10 ms log rate).
SMOOTHING_TIME = 0.05
#: A local maximum counts as a peak if it stands out by this fraction of the peak speed.
PEAK_PROMINENCE = 0.1
#: The final part of the path over which the speed should fall, as a fraction of the path.
FINAL_PART = 0.3
#: A step of the smoothed speed counts as not rising if it rises by at most this fraction
#: of the peak speed per log sample: above the hands' jitter while the fingers close,
#: below the rise of a DS whose speed picks up again.
MONOTONE_TOLERANCE = 0.01
#: A hand sits at a speed cap while its smoothed speed is at least this fraction of it.
CAP_FRACTION = 0.97


def approach_end(t, events) -> int:
    """Number of logged samples of the approach: up to and including the joint grasp."""
    t = np.asarray(t, float)
    tj = events.get("joint_grasp", math.nan) if events else math.nan
    if tj is None or not math.isfinite(tj):
        return len(t)
    return int(min(len(t), np.searchsorted(t, tj - 1e-9) + 1))


def hand_speeds(t, pose) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular speed (m/s, rad/s) per sample of a pose log ``(T, 7)``, by forward
    differences (the last sample repeats the one before)."""
    t = np.asarray(t, float)
    pose = np.asarray(pose, float)
    if len(t) < 2:
        return np.zeros(len(t)), np.zeros(len(t))
    V = geo.twists_from_poses(t, pose[:, :3], pose[:, 3:])
    V = np.vstack([V, V[-1:]])
    return np.linalg.norm(V[:, :3], axis=1), np.linalg.norm(V[:, 3:], axis=1)


def smoothed(x, t) -> np.ndarray:
    """The 50 ms centred moving average of a signal sampled at the times ``t``."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return x.copy()
    dt = float(np.median(np.diff(t)))
    window = max(1, round(SMOOTHING_TIME / dt))
    return geo.moving_average(x, window)


def count_peaks(speed, prominence: float = PEAK_PROMINENCE) -> int:
    """Local maxima of ``speed`` that stand out by ``prominence`` × its maximum."""
    # lazy import: scipy.signal is slow to import and only this check needs it
    from scipy.signal import find_peaks

    speed = np.asarray(speed, float)
    if len(speed) < 3 or speed.max() <= 0:
        return 0
    # Pad with zeros so that a maximum at either end (a hand already moving, or still
    # speeding up at the grasp) counts as a peak too.
    padded = np.concatenate([[0.0], speed, [0.0]])
    peaks, _ = find_peaks(padded, prominence=prominence * speed.max())
    return len(peaks)


#: A hand's speed peak counts as a deliberate motion (e.g. a pose change of Fig. 18's
#: receiver) if it reaches this speed, m/s (a floating hand settling at the start: 0.06).
MOTION_SPEED = 0.1


def count_motions(speed, min_speed: float = MOTION_SPEED,
                  prominence: float = PEAK_PROMINENCE) -> int:
    """Deliberate motions in a smoothed speed signal: its peaks (as :func:`count_peaks`)
    that reach ``min_speed``. With a receiver that changes its pose k times before the
    grasp, the giver following it may show up to one speed peak per segment between the
    changes: ``count_peaks(giver) <= 1 + count_motions(receiver)``."""
    # lazy import: scipy.signal is slow to import and only this check needs it
    from scipy.signal import find_peaks

    speed = np.asarray(speed, float)
    if len(speed) < 3 or speed.max() <= 0:
        return 0
    padded = np.concatenate([[0.0], speed, [0.0]])
    peaks, _ = find_peaks(padded, prominence=prominence * speed.max(), height=min_speed)
    return len(peaks)


def path_length(p) -> float:
    """Length of a sampled path ``(T, 3)``, m."""
    p = np.asarray(p, float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def path_bend(p) -> float:
    """Largest distance of a path ``(T, 3)`` from the chord between its ends, m."""
    p = np.asarray(p, float)
    if len(p) < 3:
        return 0.0
    chord = p[-1] - p[0]
    L = np.linalg.norm(chord)
    rel = p - p[0]
    if L < 1e-9:
        return float(np.max(np.linalg.norm(rel, axis=1)))
    u = chord / L
    along = np.clip(rel @ u, 0.0, L)
    return float(np.max(np.linalg.norm(rel - along[:, None] * u, axis=1)))


def final_monotone_fraction(p, speed, final_part: float = FINAL_PART,
                            tolerance: float = MONOTONE_TOLERANCE) -> float:
    """Fraction of the steps over the last ``final_part`` of the path (by arc length)
    where ``speed`` rises by at most ``tolerance`` × its maximum."""
    p = np.asarray(p, float)
    speed = np.asarray(speed, float)
    if len(p) < 3:
        return 1.0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if s[-1] <= 0:
        return 1.0
    start = int(np.searchsorted(s, (1.0 - final_part) * s[-1]))
    start = min(start, len(p) - 2)
    steps = np.diff(speed[start:])
    return float(np.mean(steps <= tolerance * speed.max())) if len(steps) else 1.0


def hand_approach(t, pose, max_speed: float = math.inf,
                  max_rotation_speed: float = math.inf) -> dict:
    """The approach figures of one hand (module docstring) from its pose log up to the
    joint grasp (``t (T,)``, ``pose (T, 7)``, already cut)."""
    t = np.asarray(t, float)
    pose = np.asarray(pose, float)
    lin, ang = hand_speeds(t, pose)
    v = smoothed(lin, t)
    w = smoothed(ang, t)
    i_peak = int(np.argmax(v)) if len(v) else 0
    at_cap = np.zeros(len(v), bool)
    if math.isfinite(max_speed):
        at_cap |= v >= CAP_FRACTION * max_speed
    if math.isfinite(max_rotation_speed):
        at_cap |= w >= CAP_FRACTION * max_rotation_speed
    p = pose[:, :3]
    return {
        "duration": float(t[-1] - t[0]) if len(t) else 0.0,
        "path_length": path_length(p),
        "peak_speed": float(v[i_peak]) if len(v) else 0.0,
        "peak_time": float(t[i_peak]) if len(t) else 0.0,
        "peak_angular_speed": float(w.max()) if len(w) else 0.0,
        "n_peaks": count_peaks(v),
        "n_motions": count_motions(v),
        "final_monotone_fraction": final_monotone_fraction(p, v),
        "time_at_cap": float(np.mean(at_cap)) if len(v) else 0.0,
        "path_bend": path_bend(p),
    }


def ds_states(pose_ds, pose, target) -> np.ndarray:
    """The DS state ξ (before mirroring) of hand poses ``(T, 7)`` toward targets ``(T, 7)``."""
    pose = np.asarray(pose, float)
    target = np.asarray(target, float)
    return pose_ds.raw_state(pose[:, :3], pose[:, 3:], target[:, :3], target[:, 3:])


def rollout_peak_speed(pose_ds, pose0, target0, duration: float = 8.0,
                       dt: float = 0.01) -> float:
    """Peak linear speed (m/s, after the same 50 ms moving average) of the DS rolled out
    alone from the pose ``pose0`` (7) toward the fixed target ``target0`` (7)."""
    pose0 = np.asarray(pose0, float)
    target0 = np.asarray(target0, float)
    r = rollout(pose_ds, pose0[:3], pose0[3:], (target0[:3], target0[3:]), dt=dt,
                duration=duration)
    v = smoothed(np.linalg.norm(r.V[:, :3], axis=1), r.t)
    return float(v.max()) if len(v) else 0.0


def ds_approach(pose_ds, t, pose, target, threshold: float | None = None) -> dict:
    """Figures of a DS-driven hand: the rollout-alone peak and the domain check.

    ``pose`` and ``target`` ``(T, 7)``: the hand's logged poses and its DS target at the
    same instants (the approach only). ``threshold``: the domain's log-density threshold
    (default: the model's, :func:`handover_drake.ds.pose_ds.domain_threshold`).
    """
    xi = ds_states(pose_ds, pose, target)
    outside = outside_domain(pose_ds, xi, threshold)
    lin, _ = hand_speeds(t, pose)
    peak = float(smoothed(lin, t).max()) if len(lin) else 0.0
    ref = rollout_peak_speed(pose_ds, pose[0], target[0])
    return {
        "outside_domain": float(np.mean(outside)) if len(outside) else 0.0,
        "rollout_peak_speed": ref,
        "peak_over_rollout": peak / ref if ref > 0 else math.inf,
    }


def ds_targets(scenario, logs, n: int | None = None) -> dict:
    """Each DS-driven hand's DS target per logged sample, ``{"giver": (T, 7), ...}``.

    The giver targets the receiver's logged hand composed with the grasp offset (cases 1
    and 2) or the exchange site (case 3); an arm receiver targets the giver's logged hand
    (case 1) or the site (cases 2 and 3), composed with its offset. A floating (replayed
    or scripted) receiver has no DS and no entry.
    """
    s = scenario
    n = len(logs["t"]) if n is None else n
    site = pose_from_config(s.exchange_site.xyz, s.exchange_site.rpy_deg)
    out = {}
    giver_off = hand_target_offset(s.grasp_separation, giver=True)
    receiver_off = hand_target_offset(s.grasp_separation, giver=False)
    if s.target_case == "fixed":
        out["giver"] = np.tile(pose_vector(site), (n, 1))
    else:
        out["giver"] = np.array([pose_vector(pose_from_vector(x) @ giver_off)
                                 for x in logs["receiver_pose"][:n]])
    if s.receiver.behaviour == "fixed_site":
        out["receiver"] = np.tile(pose_vector(site @ receiver_off), (n, 1))
    elif s.receiver.behaviour == "arm_ds":
        out["receiver"] = np.array([pose_vector(pose_from_vector(x) @ receiver_off)
                                    for x in logs["giver_pose"][:n]])
    return out


def approach_summary(scenario, logs, events, pose_ds=None, receiver_pose_ds=None) -> dict:
    """The ``approach`` block of a simulation's summary (module docstring).

    ``pose_ds`` / ``receiver_pose_ds``: the giver's and the receiver's PoseDS (with their
    speed scales); without them only the pose-based figures are computed.
    """
    s = scenario
    t = np.asarray(logs["t"], float)
    n = approach_end(t, events)
    out: dict = {"end_time": float(t[n - 1]) if n else 0.0}
    arm_receiver = s.receiver.behaviour in ("arm_ds", "fixed_site")
    for hand in ("giver", "receiver"):
        capped = hand == "giver" or arm_receiver
        out[hand] = hand_approach(
            t[:n], logs[f"{hand}_pose"][:n],
            s.max_hand_speed if capped else math.inf,
            s.max_hand_rotation_speed if capped else math.inf,
        )
    targets = ds_targets(s, logs, n) if n else {}
    outside = []
    for hand, pds in (("giver", pose_ds), ("receiver", receiver_pose_ds)):
        if pds is not None and hand in targets and n >= 2:
            out[hand].update(ds_approach(pds, t[:n], logs[f"{hand}_pose"][:n], targets[hand]))
            outside.append(out[hand]["outside_domain"])
    out["outside_domain"] = max(outside) if outside else None
    g, r = out["giver"]["path_length"], out["receiver"]["path_length"]
    out["path_ratio"] = g / r if r > 0 else None
    if s.target_case in ("mixed", "fixed") and n:
        # The receiver's predetermined hand pose: the site composed with its DS offset.
        target_r = ds_targets(s, logs, 1).get("receiver")
        if target_r is not None:
            out["exchange_to_site"] = float(np.linalg.norm(
                logs["receiver_pose"][n - 1, :3] - target_r[0, :3]))
    return out


def rounded(d, digits: int = 4):
    """``d`` with every float rounded (for JSON)."""
    if isinstance(d, dict):
        return {k: rounded(v, digits) for k, v in d.items()}
    if isinstance(d, float):
        return round(d, digits) if math.isfinite(d) else None
    return d
