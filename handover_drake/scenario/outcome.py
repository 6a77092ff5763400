"""The outcome of a handover judged from physics: contact results and wrist loads.

Nothing here reads a policy's own flags. The inputs are sampled logs of the simulated
plant: the contact force magnitudes on the object per group of bodies (the plant's
contact results, :class:`~handover_drake.systems.contacts.ObjectContactForces`), both
wrists' loads along gravity, the giver's gripper *command* (when it opened), the hands'
distance and the arms' dexterity flags.

- **success**: at the end the object touches both of the receiver's fingers and none of
  the giver's bodies, and it never touched the floor;
- **released after the joint grasp**: at the giver's opening both of the receiver's
  fingers press on the object with at least the grasp threshold;
- **released after the load transfer**: at that instant the receiver's wrist carries at
  least :data:`TRANSFERRED_FRACTION` of the weight;
- a failed run names its **reason**: ``hands_never_met`` (with the closest distance and
  whether an arm was near a singularity or a joint limit), ``receiver_never_pulled``,
  ``dropped_by_receiver``, ``dropped_by_giver`` or ``timed_out``.

The transfer figures (section 5, Fig. 10): ``transfer_time_s``, the time the giver's load
estimate takes to fall from 90 % to 10 % of the weight; ``giver_overshoot_N``, how far it
went below zero before the giver opened; ``receiver_peak_load_N``.
"""

from __future__ import annotations

import math

import numpy as np

from handover_drake.errors import HandoverError

#: Contact groups of the object (the names of the ``forces`` of ObjectContactForces).
GIVER_GROUPS = ("giver_left_finger", "giver_right_finger", "giver_palm")
RECEIVER_FINGERS = ("receiver_left_finger", "receiver_right_finger")
FLOOR = "floor"
#: A body touches the object while its contact force exceeds this, N.
TOUCH_FORCE = 0.1
#: The receiver's wrist must carry this fraction of the weight for the load to count as
#: transferred.
TRANSFERRED_FRACTION = 0.9
#: The transfer time runs between these fractions of the weight on the giver's wrist.
TRANSFER_FROM, TRANSFER_TO = 0.9, 0.1
#: "At the end": the median over this many final samples (a single bouncing sample does
#: not decide).
END_SAMPLES = 5


def opening_time(t, grip_command) -> float:
    """When the giver's gripper last let go of its firm grip for good, s (NaN if never).

    ``grip_command`` is 1 while the giver's gripper is commanded to its firm grip and 0
    once it loosens or opens. A grip that loosened and closed firmly again (the giver felt
    the load come back) did not let go: the opening is the last departure from the firm
    grip after which it never closes again.
    """
    t, g = np.asarray(t, float), np.asarray(grip_command, float).ravel()
    closed = g >= 0.5
    if not closed.any():
        return math.nan
    last_closed = int(np.flatnonzero(closed)[-1])
    return float(t[last_closed + 1]) if last_closed + 1 < len(t) else math.nan


def fully_open_time(t, finger_targets, finger_positions, t_open: float,
                    inside: float = 5e-4) -> float:
    """When the giver's grip opened fully, at or after ``t_open``, s (NaN if never): the
    first sample whose finger targets are no longer ``inside`` (m) or more inside the
    fingers (a light hold keeps them ``hold_force / k`` ≥ 1 mm inside, a firm grip far
    inside). ``finger_targets``, ``finger_positions``: ``(T, n)``, m."""
    if not math.isfinite(t_open):
        return math.nan
    t = np.asarray(t, float)
    out = np.all(np.asarray(finger_targets, float) > np.asarray(finger_positions, float)
                 - inside, axis=1)
    later = np.flatnonzero(out & (t >= t_open - 1e-9))
    return float(t[later[0]]) if later.size else math.nan


def loosened_overshoot(t, giver_load, t_open: float, t_full: float) -> float | None:
    """How far the giver's load went below zero while its grip was loosened
    (``[t_open, t_full]``), N; None without a light hold."""
    if not (math.isfinite(t_open) and math.isfinite(t_full)) or t_full <= t_open:
        return None
    t = np.asarray(t, float)
    g = np.asarray(giver_load, float).ravel()[(t >= t_open - 1e-9) & (t <= t_full + 1e-9)]
    return round(max(0.0, -float(np.min(g))), 4) if g.size else None


def _sample(t, values, t_event):
    i = int(np.clip(np.searchsorted(t, t_event - 1e-9), 0, len(t) - 1))
    return values[i]


def _crossing_down(t, y, level, start: int) -> float:
    """The first time at or after sample ``start`` where ``y`` falls to ``level`` or below,
    interpolated linearly between samples; NaN if never."""
    below = np.flatnonzero(y[start:] <= level)
    if not below.size:
        return math.nan
    i = start + int(below[0])
    if i == 0 or y[i - 1] <= level:
        return float(t[i])
    a = (y[i - 1] - level) / (y[i - 1] - y[i])
    return float(t[i - 1] + a * (t[i] - t[i - 1]))


def _last_above(t, y, level, before: int) -> float:
    """The last time before sample ``before`` where ``y`` was still at ``level`` or above,
    interpolated to the crossing; NaN if never."""
    above = np.flatnonzero(y[:before] >= level)
    if not above.size:
        return math.nan
    i = int(above[-1])
    if i + 1 >= len(y):
        return float(t[i])
    a = (y[i] - level) / (y[i] - y[i + 1]) if y[i] != y[i + 1] else 0.0
    return float(t[i] + a * (t[i + 1] - t[i]))


def transfer_figures(t, giver_load, receiver_load, weight: float, t_start: float = 0.0,
                     t_open: float = math.nan) -> dict:
    """Section 5's load transfer measured on the wrist loads (N along gravity, ≥ 0 carrying).

    ``transfer_time_s``: the final fall of the giver's load before it opened (``t_open``):
    from the last time it was at 90 % of ``weight`` to the last time it fell through 10 %
    before the opening, interpolated between samples; None if the giver never opened or
    its load was not below 10 % then. ``giver_overshoot_N``: ``max(0, -min giver_load)``
    over ``[t_start, t_open]`` (to the end if the giver never opened; ``t_start`` e.g. the
    receiver's grasp). ``receiver_peak_load_N``: the largest receiver load after
    ``t_start``.
    """
    if not (math.isfinite(weight) and weight > 0.0):
        raise HandoverError(f"the object weight must be positive; got {weight}")
    t = np.asarray(t, float)
    g = np.asarray(giver_load, float).ravel()
    r = np.asarray(receiver_load, float).ravel()
    if not (t.shape == g.shape == r.shape) or t.size == 0:
        raise HandoverError("t, giver_load and receiver_load must be non-empty and of one length")
    i0 = int(np.searchsorted(t, t_start - 1e-9))
    end = len(t) if not math.isfinite(t_open) else int(np.searchsorted(t, t_open + 1e-9))
    end = max(end, i0 + 1)
    transfer = None
    low = TRANSFER_TO * weight
    if math.isfinite(t_open) and g[end - 1] <= low:
        above = np.flatnonzero(g[i0:end] > low)
        i10 = i0 + (int(above[-1]) + 1 if above.size else 0)  # first sample of the final dip
        t10 = _crossing_down(t, g, low, i10)
        t90 = _last_above(t, g, TRANSFER_FROM * weight, max(i10, 1))
        if math.isfinite(t10) and math.isfinite(t90):
            transfer = round(max(t10 - t90, 0.0), 4)
    window = g[i0:end]
    overshoot = max(0.0, -float(np.min(window))) if window.size else 0.0
    peak = float(np.max(r[i0:])) if r[i0:].size else 0.0
    return {
        "transfer_time_s": transfer,
        "giver_overshoot_N": round(overshoot, 4),
        "giver_overshoot_fraction": round(overshoot / weight, 4),
        "receiver_peak_load_N": round(peak, 4),
    }


def judge(t, contacts: dict, giver_load, receiver_load, weight: float, t_open: float,
          grasp_threshold: float, closest_hand_distance: float | None = None,
          arm_flags: dict | None = None) -> dict:
    """The outcome of one run (see the module docstring).

    ``contacts`` maps the group names (:data:`GIVER_GROUPS`, :data:`RECEIVER_FINGERS`,
    :data:`FLOOR`, others ignored) to ``(T,)`` contact force magnitudes on the object, N.
    ``t_open``: :func:`opening_time` of the giver's gripper command. ``arm_flags``: e.g.
    ``{"giver": {"near_singularity": bool, "at_joint_limit": bool}, "receiver": {...}}``
    from :mod:`handover_drake.scenario.dexterity`, reported with ``hands_never_met``.
    """
    t = np.asarray(t, float)
    missing = [k for k in (*GIVER_GROUPS, *RECEIVER_FINGERS, FLOOR) if k not in contacts]
    if missing:
        raise HandoverError(f"contact forces of {missing} are missing from the logs")
    c = {k: np.asarray(v, float).ravel() for k, v in contacts.items()}
    if any(v.shape != t.shape for v in c.values()) or t.size == 0:
        raise HandoverError("every contact force log must have one sample per time stamp")
    receiver_press = np.minimum(c[RECEIVER_FINGERS[0]], c[RECEIVER_FINGERS[1]])
    giver_touch = np.max([c[k] for k in GIVER_GROUPS], axis=0)
    floor = c[FLOOR] > TOUCH_FORCE
    end = slice(max(len(t) - END_SAMPLES, 0), len(t))
    in_receiver = bool(np.median(receiver_press[end]) > TOUCH_FORCE)
    in_giver = bool(np.median(giver_touch[end]) > TOUCH_FORCE)
    touched_floor = bool(floor.any())
    rload = np.asarray(receiver_load, float).ravel()
    released = math.isfinite(t_open)
    after_grasp = after_transfer = False
    press_at_open = rload_at_open = None
    if released:
        press_at_open = float(_sample(t, receiver_press, t_open))
        rload_at_open = float(_sample(t, rload, t_open))
        after_grasp = press_at_open >= grasp_threshold
        after_transfer = rload_at_open >= TRANSFERRED_FRACTION * weight
    success = in_receiver and not in_giver and not touched_floor
    holding = receiver_press >= grasp_threshold
    grasped = bool(holding.any())
    # Carried the load while holding it (the approach's inertia alone can read a weight).
    carried = bool(np.any(holding & (rload >= TRANSFERRED_FRACTION * weight)))
    reason = None
    if not success:
        if touched_floor:
            reason = "dropped_by_receiver" if released and after_grasp else "dropped_by_giver"
        elif not grasped:  # an open finger brushing the object is no meeting
            reason = "hands_never_met"
        elif grasped and not carried:
            reason = "receiver_never_pulled"
        else:
            reason = "timed_out"
    out = {
        "success": bool(success),
        "failure_reason": reason,
        "released": released,
        "release_time_s": round(t_open, 4) if released else None,
        "touched_floor": touched_floor,
        "floor_time_s": round(float(t[np.argmax(floor)]), 4) if touched_floor else None,
        "object_in_receiver_fingers": in_receiver,
        "object_in_giver_hand": in_giver,
        "released_after_joint_grasp": bool(after_grasp),
        "released_after_load_transfer": bool(after_transfer),
        "receiver_finger_force_at_release_N": None if press_at_open is None
        else round(press_at_open, 3),
        "receiver_load_at_release_N": None if rload_at_open is None else round(rload_at_open, 4),
    }
    if reason == "hands_never_met":
        out["closest_hand_distance_m"] = (
            None if closest_hand_distance is None else round(float(closest_hand_distance), 4)
        )
        out["arm_flags"] = arm_flags or {}
    return out


def first_grasp_time(t, contacts: dict, grasp_threshold: float) -> float:
    """When both receiver fingers first pressed with the grasp threshold, s (NaN if never)."""
    press = np.minimum(np.asarray(contacts[RECEIVER_FINGERS[0]], float).ravel(),
                       np.asarray(contacts[RECEIVER_FINGERS[1]], float).ravel())
    on = np.flatnonzero(press >= grasp_threshold)
    return float(np.asarray(t, float)[on[0]]) if on.size else math.nan
