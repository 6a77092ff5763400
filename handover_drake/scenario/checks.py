"""The checks of a scenario that need no plant: names, numbers, poses the world allows.

:func:`validate` runs every one of them on a loaded :class:`~handover_drake.scenario.config
.Scenario` and raises :class:`~handover_drake.errors.ScenarioError` naming the first field
that is wrong and what to write instead. It reads numbers and model files only (no plant,
no diagram), so :func:`~handover_drake.scenario.config.load_scenario` stays cheap; the one
check that needs the arms' kinematics (whether two arm hands can meet at all) is the
pre-flight of a simulation (:mod:`handover_drake.scenario.preflight`).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from handover_drake.data.loaders import RECEIVER_REPLAY_KEYS
from handover_drake.ds.mirroring import MIRRORING_MODES
from handover_drake.errors import ScenarioError
from handover_drake.policies import POLICY_NAMES
from handover_drake.scenario.faults import check_fault_config
from handover_drake.scenario.frames import (
    ARM_REACH,
    JOINT_LIMITS_DEG,
    MAX_PAYLOAD,
    SHOULDER_HEIGHT,
    pose_from_config,
)
from handover_drake.scenario.objects import OBJECTS

TARGET_CASES = ("moving", "mixed", "fixed")
RECEIVER_BEHAVIOURS = ("arm_ds", "fixed_site", "replay", "scripted")
#: Receivers that are arms (the others are a floating human hand).
ARM_RECEIVERS = ("arm_ds", "fixed_site")
SITE_REACHES = ("ds", "minimum_jerk")
CONTACT_MODELS = ("point", "hydroelastic_with_fallback", "hydroelastic")
CONTACT_APPROXIMATIONS = ("sap", "tamsi", "similar", "lagged")

#: The exchange site (the giver's grasp frame) must be this high above the floor (z = 0),
#: m: the tallest object (0.2 m, gripped 5 cm below its centre) then clears the floor.
MIN_SITE_HEIGHT = 0.2
#: Two arm bases closer than this (m, horizontally) stand in each other: the LWR4+ base
#: is 0.16 m across (models/lwr4.urdf), so two need 0.32 m, plus room for the links.
MIN_BASE_SEPARATION = 0.4
#: The coarsest plant step that still resolves the grasp contact, s.
MAX_TIME_STEP = 5e-3


def validate(s):
    """Raise :class:`ScenarioError` if ``s`` is inconsistent or physically impossible;
    return ``s``. Every check here needs no plant (module docstring)."""
    _check_names(s)
    _check_vectors_and_joints(s)
    _check_positive_numbers(s)
    _check_non_negative_numbers(s)
    _check_periods(s)
    _check_release(s)
    _check_receiver(s)
    _check_floor_and_bases(s)
    if s.target_case in ("mixed", "fixed"):
        _check_site_reach(s)
    if s.target_case in ("moving", "mixed"):
        check_shoulders_within_reach(s)
    check_fault_config(s.faults)
    _check_replay_file(s)
    return s


def _one_of(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ScenarioError(f"{name} {value!r} unknown; use one of {tuple(allowed)}")


def _check_names(s) -> None:
    """The enumerated fields, and the target case and receiver behaviour that go together."""
    _one_of("target_case", s.target_case, TARGET_CASES)
    b = s.receiver.behaviour
    _one_of("receiver.behaviour", b, RECEIVER_BEHAVIOURS)
    if s.target_case == "moving" and b == "fixed_site":
        raise ScenarioError(
            "target_case 'moving' needs a receiver that targets the giver's hand "
            "(arm_ds, replay or scripted); a fixed_site receiver is case 'mixed' or 'fixed'"
        )
    if s.target_case in ("mixed", "fixed") and b != "fixed_site":
        raise ScenarioError(
            f"target_case {s.target_case!r} has the receiver going to the exchange site; "
            "set receiver.behaviour: fixed_site"
        )
    _one_of("receiver.site_reach", s.receiver.site_reach, SITE_REACHES)
    if s.receiver.site_reach != "ds" and b != "fixed_site":
        raise ScenarioError(
            f"receiver.site_reach {s.receiver.site_reach!r} is how a fixed_site receiver "
            f"reaches its site; receiver.behaviour {b!r} has no site to reach (use 'ds')"
        )
    _one_of("giver.policy", s.giver.policy, POLICY_NAMES)
    _one_of("mirroring", s.mirroring, MIRRORING_MODES)
    if s.object not in OBJECTS:
        raise ScenarioError(f"object {s.object!r} unknown; use one of {sorted(OBJECTS)}")
    _one_of("plant.contact_model", s.plant.contact_model, CONTACT_MODELS)
    _one_of("plant.discrete_contact_approximation", s.plant.discrete_contact_approximation,
            CONTACT_APPROXIMATIONS)


def _check_vector(value, n, name) -> None:
    if len(value) != n or not all(math.isfinite(v) for v in value):
        raise ScenarioError(f"{name} must be a list of {n} finite numbers; got {value}")


def _check_vectors_and_joints(s) -> None:
    for name, v, n in (
        ("giver.base_xyz", s.giver.base_xyz, 3),
        ("giver.base_rpy_deg", s.giver.base_rpy_deg, 3),
        ("giver.q0_deg", s.giver.q0_deg, 7),
        ("receiver.base_xyz", s.receiver.base_xyz, 3),
        ("receiver.base_rpy_deg", s.receiver.base_rpy_deg, 3),
        ("receiver.q0_deg", s.receiver.q0_deg, 7),
        ("exchange_site.xyz", s.exchange_site.xyz, 3),
        ("exchange_site.rpy_deg", s.exchange_site.rpy_deg, 3),
        ("receiver.pull_direction", s.receiver.pull_direction, 3),
    ):
        _check_vector(v, n, name)
    for who, q in (("giver", s.giver.q0_deg), ("receiver", s.receiver.q0_deg)):
        for i, (qi, limit) in enumerate(zip(q, JOINT_LIMITS_DEG, strict=True)):
            if abs(qi) > limit:
                raise ScenarioError(
                    f"{who}.q0_deg[{i}] = {qi} is outside the LWR4+ joint limit ±{limit:g}°"
                )
    d = s.receiver.joint_damping
    if not (isinstance(d, (list, tuple)) and len(d) == 7
            and all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in d)):
        raise ScenarioError(
            f"receiver.joint_damping must be 7 non-negative numbers (N·m·s/rad, one per arm "
            f"joint a1..a7); got {d!r}"
        )


def _check_positive_numbers(s) -> None:
    positive = {
        "plant.time_step": s.plant.time_step,
        "duration": s.duration,
        "giver.speed_scale": s.giver.speed_scale,
        "receiver.speed_scale": s.receiver.speed_scale,
        "receiver.replay_speed": s.receiver.replay_speed,
        "receiver.grip_force_threshold": s.receiver.grip_force_threshold,
        "receiver.reach_tolerance": s.receiver.reach_tolerance,
        "release.zero_crossing_threshold": s.release.zero_crossing_threshold,
        "receiver.orientation_tolerance": s.receiver.orientation_tolerance,
        "receiver.close_timeout": s.receiver.close_timeout,
        "receiver.finger_closing_speed": s.receiver.finger_closing_speed,
        "receiver.finger_opening_speed": s.receiver.finger_opening_speed,
        "giver.finger_closing_speed": s.giver.finger_closing_speed,
        "giver.finger_opening_speed": s.giver.finger_opening_speed,
        "release.weight_time_constant": s.release.weight_time_constant,
        "release.timeout": s.release.timeout,
        "grasp_separation": s.grasp_separation,
        "max_hand_speed": s.max_hand_speed,
        "max_hand_rotation_speed": s.max_hand_rotation_speed,
    }
    for name, v in positive.items():
        if not (math.isfinite(v) and v > 0):
            raise ScenarioError(f"{name} must be a positive number; got {v}")


def _check_non_negative_numbers(s) -> None:
    non_negative = {
        "max_joint_acceleration": s.max_joint_acceleration,
        "velocity_filter_time_constant": s.velocity_filter_time_constant,
        "release.debounce_time": s.release.debounce_time,
        "release.load_time_constant": s.release.load_time_constant,
        "release.stop_time": s.release.stop_time,
        "receiver.pull_distance": s.receiver.pull_distance,
        "receiver.pull_speed": s.receiver.pull_speed,
        "receiver.pull_delay": s.receiver.pull_delay,
        "receiver.pull_ramp_time": s.receiver.pull_ramp_time,
        "receiver.pull_timeout": s.receiver.pull_timeout,
        "receiver.site_reach_duration": s.receiver.site_reach_duration,
        "receiver.dwell_time": s.receiver.dwell_time,
        "receiver.grasp_confirm_time": s.receiver.grasp_confirm_time,
        "receiver.closed_width": s.receiver.closed_width,
        "receiver.finger_free_closing_speed": s.receiver.finger_free_closing_speed,
        "receiver.finger_contact_clearance": s.receiver.finger_contact_clearance,
        "release.retract_ramp_time": s.release.retract_ramp_time,
        "release.object_weight": s.release.object_weight,
        "release.loosen_time": s.release.loosen_time,
        "release.hold_force_per_load": s.release.hold_force_per_load,
        "release.min_hold_force": s.release.min_hold_force,
    }
    for name, v in non_negative.items():
        if not (math.isfinite(v) and v >= 0):
            raise ScenarioError(f"{name} must be zero or positive; got {v}")
    if not (math.isfinite(s.object_mass) and 0.0 <= s.object_mass <= MAX_PAYLOAD):
        raise ScenarioError(
            f"object_mass must be a mass in kg, 0 < m <= {MAX_PAYLOAD} (the LWR4+ payload), or 0 "
            f"for the object model's own; got {s.object_mass}"
        )


def _check_periods(s) -> None:
    step = s.plant.time_step
    if step > MAX_TIME_STEP:
        raise ScenarioError(
            f"plant.time_step {step} s is too coarse for the grasp contact; use at most "
            f"{MAX_TIME_STEP:g}"
        )
    for name in ("control_period", "sensing_period"):
        period = getattr(s, name)
        if not (math.isfinite(period) and period >= step):
            raise ScenarioError(f"{name} {period} s must be at least the plant time_step {step} s")
    if not (math.isfinite(s.impedance_period)
            and (s.impedance_period == 0 or s.impedance_period >= step)):
        raise ScenarioError(
            f"impedance_period {s.impedance_period} s must be 0 (the exact law at every plant "
            f"step) or at least the plant time_step {step} s"
        )


def _check_release(s) -> None:
    r = s.release
    if r.loosen_time > r.stop_time:
        raise ScenarioError(
            f"release.loosen_time {r.loosen_time} s must not exceed release.stop_time "
            f"{r.stop_time} s: the giver opens fully before it retracts")
    if not 0.0 < r.regrip_fraction <= 1.0:
        raise ScenarioError(f"release.regrip_fraction {r.regrip_fraction} must lie in (0, 1]")
    if not 0.0 < r.transfer_fraction < 1.0:
        raise ScenarioError(f"release.transfer_fraction {r.transfer_fraction} must lie in (0, 1)")
    if not 0.0 <= s.giver.grip_below_centre <= 0.07:
        raise ScenarioError(
            f"giver.grip_below_centre {s.giver.grip_below_centre} m must lie in [0, 0.07] "
            "to grip the object"
        )


def _check_receiver(s) -> None:
    r = s.receiver
    if not math.isfinite(r.retry_after):
        raise ScenarioError(f"receiver.retry_after must be finite (negative: never retry); got "
                            f"{r.retry_after}")
    if isinstance(r.retries, bool) or not isinstance(r.retries, int) or r.retries < 0:
        raise ScenarioError(f"receiver.retries must be a whole number >= 0; got {r.retries!r}")
    if float(np.linalg.norm(r.pull_direction)) < 1e-9:
        raise ScenarioError("receiver.pull_direction must be a non-zero vector (world frame)")
    if not 0.0 <= r.replay_rotation_scale <= 1.0:
        raise ScenarioError(
            f"receiver.replay_rotation_scale {r.replay_rotation_scale} must lie in [0, 1]"
        )
    if r.behaviour != "scripted":
        return
    if len(r.scripted_poses) != len(r.scripted_times) or not r.scripted_poses:
        raise ScenarioError(
            "a scripted receiver needs as many receiver.scripted_poses as "
            "receiver.scripted_times (at least one)"
        )
    if any(b <= a for a, b in zip(r.scripted_times, r.scripted_times[1:], strict=False)):
        raise ScenarioError("receiver.scripted_times must be strictly increasing")
    for i, p in enumerate(r.scripted_poses):
        _check_vector(p.xyz, 3, f"receiver.scripted_poses[{i}].xyz")
        _check_vector(p.rpy_deg, 3, f"receiver.scripted_poses[{i}].rpy_deg")


def shoulder(arm) -> np.ndarray:
    """The world position of an arm's shoulder (joint a2) from its base pose."""
    X_WB = pose_from_config(arm.base_xyz, arm.base_rpy_deg)
    return X_WB.multiply(np.array([0.0, 0.0, SHOULDER_HEIGHT]))


def _check_site_reach(s) -> None:
    """Both arms can reach the exchange site of cases 2 and 3 (giver's hand there, the
    receiver's ``grasp_separation`` above it)."""
    site = np.asarray(s.exchange_site.xyz, float)
    for who, arm, lift in (("giver", s.giver, 0.0), ("receiver", s.receiver, s.grasp_separation)):
        dist = float(np.linalg.norm(site + np.array([0.0, 0.0, lift]) - shoulder(arm)))
        if dist > ARM_REACH:
            raise ScenarioError(
                f"exchange_site.xyz {[round(float(x), 3) for x in site]} is {dist:.2f} m from "
                f"the {who}'s shoulder, beyond the LWR4+ reach of {ARM_REACH:.2f} m; move the "
                f"site or {who}.base_xyz closer"
            )


#: The hint of the errors of two arms whose hands cannot meet.
MEETING_HINT = "move receiver.base_xyz toward giver.base_xyz (the presets stand 1.5 m apart)"


def check_shoulders_within_reach(s) -> None:
    """Two arms whose hands must meet stand no farther apart than two outstretched arms
    and the grasp separation (the pre-flight's IK decides the rest)."""
    if s.receiver.behaviour not in ARM_RECEIVERS:
        return
    d = float(np.linalg.norm(shoulder(s.giver) - shoulder(s.receiver)))
    limit = 2.0 * ARM_REACH + s.grasp_separation
    if d > limit:
        raise ScenarioError(
            f"the arms' shoulders are {d:.2f} m apart, more than two outstretched LWR4+ arms "
            f"and the grasp separation ({limit:.2f} m): the hands can never meet; "
            f"{MEETING_HINT}"
        )


def _check_floor_and_bases(s) -> None:
    """Poses the world allows: exchange site and scripted hand poses above the floor,
    bases above it and at least :data:`MIN_BASE_SEPARATION` apart."""
    sites = [("exchange_site.xyz", s.exchange_site.xyz)] if s.target_case != "moving" else []
    if s.receiver.behaviour == "scripted":
        sites += [(f"receiver.scripted_poses[{i}].xyz", p.xyz)
                  for i, p in enumerate(s.receiver.scripted_poses)]
    for name, xyz in sites:
        if xyz[2] < MIN_SITE_HEIGHT:
            raise ScenarioError(
                f"{name} {list(xyz)} is {xyz[2]:.2f} m above the floor (z = 0); the object "
                f"must clear it: put the site at z >= {MIN_SITE_HEIGHT} m"
            )
    for who in ("giver", "receiver"):
        z = getattr(s, who).base_xyz[2]
        if z < 0.0:
            raise ScenarioError(f"{who}.base_xyz {getattr(s, who).base_xyz} is below the "
                                "floor (z < 0); give z >= 0")
    gap = float(np.linalg.norm(np.subtract(s.giver.base_xyz, s.receiver.base_xyz)[:2]))
    if gap < MIN_BASE_SEPARATION:
        raise ScenarioError(
            f"the arm bases at giver.base_xyz {s.giver.base_xyz} and receiver.base_xyz "
            f"{s.receiver.base_xyz} are {gap:.2f} m apart; the arms would stand in each "
            f"other: place them at least {MIN_BASE_SEPARATION} m apart"
        )


def _check_replay_file(s) -> None:
    """A ``replay`` receiver's file exists and is a recording (an ``.npz`` with
    :data:`~handover_drake.data.loaders.RECEIVER_REPLAY_KEYS`), not a model or another
    archive."""
    path = s.receiver.replay_file
    if s.receiver.behaviour != "replay" or not path:
        return
    if not Path(path).is_file():
        raise ScenarioError(f"receiver.replay_file {path!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(getattr(z, "files", ()))
            is_archive = hasattr(z, "files")
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        is_archive, names = False, set()
    wanted = list(RECEIVER_REPLAY_KEYS)
    if not is_archive:
        raise ScenarioError(
            f"receiver.replay_file {path!r} is not an .npz recording; give an npz with arrays "
            f"{wanted} (handover_drake.data.loaders writes one)"
        )
    if "header" in names and "priors" in names:
        raise ScenarioError(
            f"receiver.replay_file {path!r} is a handover_drake model, not a recorded "
            f"receiver; give an npz with arrays {wanted}"
        )
    missing = [k for k in wanted if k not in names]
    if missing:
        raise ScenarioError(
            f"receiver.replay_file {path!r} lacks the array(s) {missing} of a recorded "
            f"receiver (it has {sorted(names)}); give an npz with {wanted}"
        )
