"""What every key of ``handover-drake simulate``'s ``summary.json`` means.

``SUMMARY_KEYS`` maps a dotted key pattern (``*`` stands for one key: a hand, an arm or an
event) to its description; ``tools/docs_reference.py`` renders the table of the docs'
``summary.json`` reference from it, and ``tests/test_docs.py`` fails when a fresh run
writes a key that no pattern describes, or when a pattern describes no key of the example
run. Units: times in s from the start of the run, positions and distances in m (world
frame), speeds in m/s and rad/s, forces and loads in N.
"""

from __future__ import annotations

from fnmatch import fnmatchcase

from handover_drake.scenario import approach as ap
from handover_drake.scenario.outcome import TRANSFERRED_FRACTION

_HAND = "per hand (`giver`, `receiver`), from the plant's poses from t = 0 to the joint grasp: "
_ARM = "per arm (`giver`, `receiver`) over the run: "

SUMMARY_KEYS: dict[str, str] = {
    "scenario": "the scenario's name (the preset's, or the YAML file's stem)",
    "target_case": "Table 2's case: `moving`, `mixed` or `fixed`",
    "receiver": "the receiver's behaviour (`receiver.behaviour` of the scenario)",
    "object": "the object handed over",
    "giver_policy": "the giver's policy (`giver.policy` of the scenario): `pose_ds` (the "
    "paper's), `dmp`, `min_jerk_predicted` or `linear_ds`",
    "success": "the handover succeeded, judged from the plant's contacts: at the end the "
    "object touches both of the receiver's fingers and none of the giver's bodies, and it "
    "never touched the floor (the same as `outcome.success`)",
    "command": "the command line that wrote this file",
    "files": "the files the command wrote (log, plots, replay), by kind",
    "files.*": "the path of one written file",
    # --- outcome: judged from the plant ---
    "outcome.success": "as `success`",
    "outcome.failure_reason": "why a failed run failed: `hands_never_met`, "
    "`receiver_never_pulled`, `dropped_by_receiver`, `dropped_by_giver` or `timed_out`; "
    "`null` on success",
    "outcome.released": "the giver's gripper left its firm grip (from the plant's finger "
    "states and the gripper command)",
    "outcome.release_time_s": "when the giver's fingers physically left their firm grip, "
    "read from the plant: the last time its gripper left the firm grip, loosening to the "
    "light hold, never to grip firmly again; later than `events.release`, when the release "
    "logic decided to loosen (the fingers' travel in between); `null` when never released",
    "outcome.touched_floor": "the object touched the floor at some instant",
    "outcome.floor_time_s": "when it first touched the floor",
    "outcome.object_in_receiver_fingers": "at the end, both receiver fingers press on the "
    "object",
    "outcome.object_in_giver_hand": "at the end, a giver finger or palm touches the object",
    "outcome.released_after_joint_grasp": "at `outcome.release_time_s` both receiver fingers "
    "pressed on the object with at least the grasp threshold",
    "outcome.released_after_load_transfer": "at `outcome.release_time_s` the receiver's "
    f"wrist carried at least {TRANSFERRED_FRACTION:.0%} of the object's weight",
    "outcome.receiver_finger_force_at_release_N": "the weaker receiver finger's contact "
    "force on the object at `outcome.release_time_s`",
    "outcome.receiver_load_at_release_N": "the receiver's wrist load along gravity at "
    "`outcome.release_time_s`",
    "outcome.transfer_time_s": "how long the giver's wrist load took to fall from 90 % to "
    "10 % of the weight (section 5, Fig. 10)",
    "outcome.giver_overshoot_N": "how far the giver's load estimate went below zero before "
    "it opened (the receiver pulling against its grip)",
    "outcome.giver_overshoot_fraction": "`giver_overshoot_N` as a fraction of the weight",
    "outcome.receiver_peak_load_N": "the largest load the receiver's wrist carried after "
    "its grasp",
    "outcome.giver_overshoot_while_loosened_N": "the giver's overshoot between its loosening "
    "and the fingers' full opening",
    "outcome.dropped": "as `touched_floor`: the object fell",
    "outcome.drop_time": "as `floor_time_s`",
    "outcome.object_in_receiver_grip": "as `object_in_receiver_fingers`",
    "outcome.object_in_giver_grip": "as `object_in_giver_hand`",
    "outcome.released_after_zero_crossing": "the giver opened at or after its wrist load's "
    "zero crossing (`events.zero_crossing`)",
    "outcome.giver_load_at_release": "the giver's wrist load along gravity at "
    "`outcome.release_time_s` (N)",
    "outcome.min_hand_distance_m": "the smallest distance between the two hands over the run",
    "outcome.final_object_height_m": "the object's height at the end of the run",
    "outcome.dexterity": _ARM + "how close it came to a singularity and to a joint limit",
    "outcome.dexterity.*.min_manipulability": _ARM + "the least manipulability "
    "√det(J Jᵀ) of the hand's Jacobian",
    "outcome.dexterity.*.min_manipulability_time_s": _ARM + "when it was least",
    "outcome.dexterity.*.near_singularity": _ARM + "the manipulability fell below the "
    "singularity warning threshold",
    "outcome.dexterity.*.at_joint_limit": _ARM + "a joint came within the warning margin of "
    "its limit",
    "outcome.dexterity.*.closest_joint_to_limit": _ARM + "the joint (1 = a1 … 7 = a7) that "
    "came closest to its limit",
    "outcome.dexterity.*.closest_limit_margin_deg": _ARM + "how close it came, degrees",
    "outcome.warnings": "the dexterity warnings in words (also printed by `simulate`)",
    # --- events: the controllers' own decisions ---
    "events": "when each event of the controllers happened (s; `null`: it did not)",
    "events.receiver_close": "the receiver started closing its fingers",
    "events.receiver_grasp": "the receiver's grasp logic confirmed its grasp (finger force "
    "above the threshold for the confirmation time)",
    "events.joint_grasp": "the giver's joint-grasp cue came on (its release armed)",
    "events.load_transfer": "the giver's load estimate had fallen by the transfer fraction "
    "of the weight (the load-transfer phase began)",
    "events.zero_crossing": "the giver's load estimate crossed zero (the start of the "
    "crossing that released)",
    "events.release": "the giver's release logic decided to let go: it starts loosening its "
    "grip to the light hold (the plant's fingers follow: `outcome.release_time_s`)",
    "events.retract": "the giver started its retreat",
    "events.pull_start": "the receiver started pulling",
    "events.timeout": "the giver gave up waiting for the transfer and keeps the object",
    "events.regrip": "the load came back while the giver was loosened and it gripped firmly "
    "again (the other events then describe the release that followed)",
    "events.missed": "the receiver closed its fingers on nothing",
    "exchange_position": "the giver's hand at the joint grasp, world frame (m); `null` "
    "without a joint grasp",
    "exchange_quaternion": "its orientation, scalar-first `[w, x, y, z]`, the paper's hand "
    "frame (z out of the palm, y up)",
    # --- timing ---
    "timing.simulated_s": "simulated time",
    "timing.wall_s": "wall-clock time of the simulation (on the machine that ran it)",
    "timing.build_s": "wall-clock time to build the diagram",
    "timing.real_time_factor": "simulated time over wall time",
    "timing.time_step": "the plant's time step (s)",
    "timing.settled": "why an episode ended early once its outcome was physically settled "
    "(sweeps only); `null` otherwise",
    # --- verdict ---
    "verdict.status": "`success`, `expected` (a receiver that never pulls: the giver kept "
    "the object, as it should) or `failed`; `failed` makes `simulate` exit with status 3",
    "verdict.expected": "what a correct giver does in this scenario: `handed_over` or `kept`",
    "verdict.reason": "the first line `simulate` prints, in words",
    # --- approach: from the plant's poses ---
    "approach.end_time": "the end of the approach: the first logged instant at or after the "
    "joint grasp (the whole run without one)",
    "approach.*.duration": _HAND + "the approach's duration",
    "approach.*.path_length": _HAND + "the length of the hand's path",
    "approach.*.peak_speed": _HAND + f"the peak linear speed after a "
    f"{ap.SMOOTHING_TIME * 1e3:g} ms moving average",
    "approach.*.peak_time": _HAND + "when it peaked",
    "approach.*.peak_angular_speed": _HAND + "the peak angular speed (rad/s)",
    "approach.*.n_peaks": _HAND + f"speed maxima standing out by {ap.PEAK_PROMINENCE:.0%} of "
    "the peak (1 = one bell)",
    "approach.*.n_motions": _HAND + f"those of them reaching {ap.MOTION_SPEED:g} m/s (a "
    "scripted receiver's pose changes)",
    "approach.*.final_monotone_fraction": _HAND + f"over the last {ap.FINAL_PART:.0%} of the "
    f"path, the fraction of steps whose speed rises by at most {ap.MONOTONE_TOLERANCE:.0%} "
    "of the peak (1 = slows down all the way)",
    "approach.*.time_at_cap": _HAND + f"the fraction of the approach at {ap.CAP_FRACTION:.0%} "
    "or more of the hand speed limit",
    "approach.*.path_bend": _HAND + "the largest distance of the path from the chord "
    "between its start and end",
    "approach.*.outside_domain": "per DS-driven hand: the fraction of the approach whose DS "
    "state has a GMM log-density below the 1st percentile of the training states' (outside "
    "what the model was trained on)",
    "approach.*.rollout_peak_speed": "per DS-driven hand: the peak speed of the same DS "
    "rolled out alone from the same start toward its target at t = 0",
    "approach.*.peak_over_rollout": "per DS-driven hand: `peak_speed` over "
    "`rollout_peak_speed`",
    "approach.outside_domain": "the larger of the two hands' `outside_domain` (`null` "
    "without a DS-driven hand)",
    "approach.path_ratio": "the giver's path length over the receiver's",
    "approach.exchange_to_site": "cases 2-3: how far the receiver's hand at the joint grasp "
    "was from its predetermined pose at the site",
}


def describe(key: str) -> str | None:
    """The description of a dotted key (its most specific pattern: the fewest ``*``)."""
    matches = [p for p in SUMMARY_KEYS if fnmatchcase(key, p)
               and p.count(".") == key.count(".")]
    if not matches:
        return None
    return SUMMARY_KEYS[min(matches, key=lambda p: p.count("*"))]


def undescribed(keys) -> list[str]:
    """The keys among ``keys`` that no pattern describes."""
    return [k for k in keys if describe(k) is None]


def unused_patterns(keys) -> list[str]:
    """The patterns that describe none of ``keys`` (a description left behind by a key
    that is gone), except those of keys only some runs write."""
    sometimes = {"files", "files.*", "approach.exchange_to_site", "outcome.dexterity",
                 "events"}
    return [p for p in SUMMARY_KEYS if p not in sometimes
            and not any(fnmatchcase(k, p) and p.count(".") == k.count(".") for k in keys)]
