"""Scenario settings: dataclasses read from YAML with ``pydrake.common.yaml.yaml_load_typed``.

A scenario says who targets what (the paper's Table 2 cases), how the receiver behaves,
which object is handed over, the speed scales, the initial arm configurations, the plant's
time step and contact model, the release thresholds and how long to simulate. Presets ship
in ``handover_drake/scenario/presets/*.yaml``; :func:`load_scenario` takes a preset name or a
file. Unknown keys and wrong types raise :class:`~handover_drake.errors.ScenarioError`.

Poses in the files are positions in metres and roll-pitch-yaw angles in degrees (Drake's
convention, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), in the world frame (z up).
"""

# No ``from __future__ import annotations`` here: Drake's YAML reader needs the dataclass
# field types as real types, not strings.
import copyreg
import dataclasses
import math
import zipfile
from importlib.resources import files
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from handover_drake.data.loaders import RECEIVER_REPLAY_KEYS
from handover_drake.ds.mirroring import MIRRORING_MODES
from handover_drake.errors import ScenarioError
from handover_drake.policies import POLICY_NAMES
from handover_drake.scenario.faults import FaultConfig, check_fault_config
from handover_drake.scenario.guard import check_hands_can_meet
from handover_drake.scenario.station import OBJECTS, pose_from_config
from handover_drake.scenario.yaml_text import check_yaml, read_yaml_text


def _plant_config(fields: dict) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(**fields)


def _reduce_plant_config(config: MultibodyPlantConfig):
    """Pickle support for Drake's MultibodyPlantConfig (scenarios go to sweep workers)."""
    return _plant_config, ({f.name: getattr(config, f.name) for f in config.__fields__},)


copyreg.pickle(MultibodyPlantConfig, _reduce_plant_config)

TARGET_CASES = ("moving", "mixed", "fixed")
RECEIVER_BEHAVIOURS = ("arm_ds", "fixed_site", "replay", "scripted")
SITE_REACHES = ("ds", "minimum_jerk")
CONTACT_MODELS = ("point", "hydroelastic_with_fallback", "hydroelastic")
CONTACT_APPROXIMATIONS = ("sap", "tamsi", "similar", "lagged")


@dataclasses.dataclass
class PoseConfig:
    """A pose: ``xyz`` in metres, ``rpy_deg`` roll-pitch-yaw in degrees (world frame)."""

    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class GiverConfig:
    """The robot giver: an LWR4+ at ``base_xyz``/``base_rpy_deg`` starting at ``q0_deg``."""

    base_xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.6])
    base_rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: Holds the object upright low in front and to the side, hand at (0.52, 0.25,
    #: 0.68) m turned 15° about the vertical (0.75 m from the receiver's start: each hand
    #: travels about 0.37 m in the moving case).
    q0_deg: list[float] = dataclasses.field(
        default_factory=lambda: [58.32, 68.27, -12.77, -104.49, -110.36, 76.2, -2.97]
    )
    #: Scales the DS output (figures 12-14 use 1.2).
    speed_scale: float = 1.0
    #: How far below the object's centre the giver grips it, m (the receiver takes the
    #: free upper part).
    grip_below_centre: float = 0.05
    #: Finger speeds of the giver's gripper, m/s per finger (it opens fast at the release).
    finger_closing_speed: float = 0.2
    finger_opening_speed: float = 1.0
    #: The giver's twist source (``handover_drake.policies``): ``pose_ds`` (the paper's),
    #: ``dmp``, ``min_jerk_predicted`` or ``linear_ds``, the rivals fitted to the default
    #: model's demonstrations.
    policy: str = "pose_ds"


@dataclasses.dataclass
class ReceiverConfig:
    """The receiver: an arm driven by the DS (``arm_ds``), an arm that goes to the exchange
    site regardless of the giver (``fixed_site``), a floating hand replaying a recorded
    human receiver (``replay``), or an arm whose target jumps three times (``scripted``).
    """

    behaviour: str = "arm_ds"
    base_xyz: list[float] = dataclasses.field(default_factory=lambda: [1.5, 0.0, 0.6])
    base_rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 180.0])
    #: Hand raised at (0.98, -0.25, 1.00) m, turned 15° and rolled 17° away from facing
    #: the giver.
    q0_deg: list[float] = dataclasses.field(
        default_factory=lambda: [34.38, 23.18, 15.05, -113.19, 66.53, -75.51, -25.73]
    )
    speed_scale: float = 1.0
    #: ``fixed_site`` (Table 2, cases 2-3): how the receiver reaches its site: ``ds`` (the
    #: learned DS) or ``minimum_jerk`` (the default model's demonstration of that reach: a
    #: minimum-jerk reach lasting ``site_reach_duration`` s, or with 0 the demonstrations'
    #: speed law T = 1.58 s + 1.02 s/m x the distance; README, "The approach").
    site_reach: str = "ds"
    site_reach_duration: float = 0.0
    #: Fingers close once the giver's hand is this close to the receiver's target (m).
    reach_tolerance: float = 0.02
    #: Contact force on the pads that ends the closing (N).
    grip_force_threshold: float = 5.0
    #: Upward pull after the grasp (m and m/s); ``pulls: false`` never pulls. A gentle
    #: lift, as people take a load: faster pulls make the stiff arms fight (with 0.15 m/s
    #: the giver's wrist read -29 N before its fingers were open, with 0.05 m/s -5 N).
    pulls: bool = True
    pull_distance: float = 0.08
    pull_speed: float = 0.05
    #: Direction of the pull, world frame (normalised).
    pull_direction: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 1.0])
    #: The pull waits this long after the grasp (s) and ends after ``pull_timeout`` s at
    #: the latest (0: three times ``pull_distance / pull_speed``).
    pull_delay: float = 0.1
    pull_timeout: float = 0.0
    #: The receiver arm's Cartesian impedance (N/m, N·m/rad) once it holds the object, in
    #: free motion (the approach), and its damping ratio; it retracts to its start
    #: configuration ``retract_after`` s after its pull ended (negative: never).
    stiffness: float = 200.0
    rotation_stiffness: float = 20.0
    free_stiffness: float = 1000.0
    free_rotation_stiffness: float = 50.0
    damping_ratio: float = 1.0
    #: The part of that damping the plant integrates implicitly, as viscous damping of the
    #: arm's joints a1..a7 (N·m·s/rad, added to the model's 0.5); the impedance leaves it
    #: out of its explicit law, so the arm's total damping is the same. The default is the
    #: diagonal of the free-motion law's joint damping (JᵀDJ + null space) at the start
    #: configuration on the wrist joints a5-a7, whose inertias (0.02, 0.02, 0.0013 kg·m²)
    #: are too small for that damping explicit at a 2 ms step (a7 oscillated at ±15
    #: rad/s); README, "Rates".
    joint_damping: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 9.0, 9.4, 3.2])
    retract_after: float = 0.5
    #: The pull's speed ramps up (and down at its end) over this time (s): with the
    #: compliant receiver the force on the still-held object grows as stiffness x speed.
    pull_ramp_time: float = 0.3
    #: Fingers close only when also within this angle of the target orientation (rad), for
    #: ``dwell_time`` s.
    orientation_tolerance: float = 0.3
    dwell_time: float = 0.0
    #: The grasp is joint once the finger force has stayed above ``grip_force_threshold``
    #: for ``grasp_confirm_time`` s; it is missed if the fingers close to ``closed_width``
    #: (m, nothing between them) or ``close_timeout`` s pass without it.
    grasp_confirm_time: float = 0.01
    closed_width: float = 0.005
    close_timeout: float = 2.0
    #: A missed grasp is tried again ``retry_after`` s later (the fingers open again
    #: meanwhile; negative: never), up to ``retries`` times.
    retry_after: float = 1.0
    retries: int = 2
    #: Finger speeds of the receiver's gripper, m/s per finger.
    finger_closing_speed: float = 0.1
    finger_opening_speed: float = 0.1
    #: Closing fingers move at ``finger_free_closing_speed`` (m/s) while they are more than
    #: ``finger_contact_clearance`` (m) from the object's surface, then at
    #: ``finger_closing_speed``: a hand's grip closes fast and slows just before touching.
    #: From fully open the fingers then reach the object in 0.13 s instead of 0.46 s, so the
    #: moment of the grasp follows the approach, not the fingers (a receiver at half speed
    #: joins the grasp >= 30 % later, README). 0 closes at ``finger_closing_speed`` all the way.
    finger_free_closing_speed: float = 0.5
    finger_contact_clearance: float = 0.005
    #: ``replay``: recording (npz with t, taker_p, taker_Q, ...); empty = the shipped sample.
    replay_file: str = ""
    #: ``replay``: playback speed factor, and the recording's first frame played (the
    #: recording is placed so that its grasp frame lands at the exchange site).
    replay_speed: float = 1.0
    replay_start_frame: int = 0
    #: ``replay``: fraction of the recorded wrist rotation replayed (1 = all of it, 0 = the
    #: hand keeps its exchange orientation and only its path is replayed).
    replay_rotation_scale: float = 1.0
    #: ``scripted``: the receiver's successive hand poses (the paper's hand frame: z out of
    #: the palm, y up) and the times they take effect.
    scripted_poses: list[PoseConfig] = dataclasses.field(default_factory=list)
    scripted_times: list[float] = dataclasses.field(default_factory=list)

    def grasp_parameters(self, pulls: bool | None = None, pull_speed: float | None = None
                         ) -> dict:
        """Parameters of :class:`~handover_drake.systems.ReceiverGraspStateMachine`
        (``pulls`` and ``pull_speed`` replaced when given, e.g. with faults applied)."""
        return {
            "position_tolerance": self.reach_tolerance,
            "orientation_tolerance": self.orientation_tolerance,
            "dwell_time": self.dwell_time,
            "grasp_force_threshold": self.grip_force_threshold,
            "grasp_confirm_time": self.grasp_confirm_time,
            "closed_width": self.closed_width,
            "close_timeout": self.close_timeout,
            "pull_delay": self.pull_delay,
            "pull_direction": tuple(self.pull_direction),
            "pull_speed": self.pull_speed if pull_speed is None else pull_speed,
            "pull_distance": max(self.pull_distance, 1e-6),
            "pull_timeout": self.pull_timeout if self.pull_timeout > 0 else None,
            "pulls": self.pulls if pulls is None else pulls,
            "pull_ramp_time": self.pull_ramp_time,
            "retract_after": self.retract_after,
            "retry_after": self.retry_after,
            "retries": self.retries,
        }


@dataclasses.dataclass
class ReleaseConfig:
    """Section 5's haptic release (the giver) and the joint-grasp check."""

    #: Release when the giver's load estimate falls below ``-zero_crossing_threshold`` (N).
    zero_crossing_threshold: float = 0.5
    #: ...for this long without interruption (s).
    debounce_time: float = 0.03
    #: The load-transfer phase begins once the load has fallen by this fraction of the
    #: object's weight after the joint grasp.
    transfer_fraction: float = 0.2
    #: Time constant of the load estimate's low-pass filter (s).
    load_time_constant: float = 0.01
    #: Give up (keep the object) this long after the joint grasp without a release (s).
    timeout: float = 3.0
    #: Deceleration time after release (s), then the retraction's speed ramp (s).
    stop_time: float = 0.3
    retract_ramp_time: float = 0.5
    #: The release lets go in two steps: a light hold for ``loosen_time`` s, then open. In
    #: the light hold each finger squeezes ``max(min_hold_force, hold_force_per_load ·
    #: load)`` N with the giver's wrist load (the grip force follows the load force: next to
    #: nothing while the receiver carries the object and pulls, growing as the object sinks
    #: back into the hand). A load back at ``regrip_fraction`` of the weight meanwhile (the
    #: receiver let go as the giver opened) grips firmly again. ``loosen_time`` 0 opens at
    #: once.
    loosen_time: float = 0.2
    hold_force_per_load: float = 2.0
    min_hold_force: float = 0.1
    regrip_fraction: float = 0.5
    #: The object's weight if known (N); 0 = estimated from the wrist load during the
    #: approach, as a running mean of time constant ``weight_time_constant`` (s).
    object_weight: float = 0.0
    weight_time_constant: float = 0.2
    #: The giver's own joint-grasp cue (vision, optionally the wrist): the perceived
    #: receiver hand within ``joint_grasp_distance`` (m) and ``joint_grasp_angle`` (rad) of
    #: where the object's free part is, for ``joint_grasp_dwell_time`` (s); then the
    #: fingers' closing signature on the wrist (horizontal force, the carried mass's
    #: inertia removed, changing by ``joint_grasp_force`` N for ``joint_grasp_force_time``
    #: s) or, without one, vision alone after ``joint_grasp_vision_after`` s more. The cue
    #: is withdrawn once the hand is ``joint_grasp_exit_distance`` m away for
    #: ``joint_grasp_exit_time`` s. During it the giver's DS target settles on the grasp
    #: made with time constant ``exchange_adaptation_time`` (s). The release also waits
    #: until the horizontal wrist force has not changed by ``joint_grasp_force`` N for
    #: ``grasp_settle_time`` s: a receiver finger that has just touched the object pushes it
    #: sideways (and can lift it) before the other finger presses.
    joint_grasp_distance: float = 0.04
    joint_grasp_angle: float = 0.35
    joint_grasp_dwell_time: float = 0.2
    joint_grasp_force: float = 1.5
    joint_grasp_force_time: float = 0.02
    joint_grasp_vision_after: float = 0.3
    joint_grasp_exit_distance: float = 0.08
    joint_grasp_exit_time: float = 0.1
    exchange_adaptation_time: float = 0.1
    grasp_settle_time: float = 0.08

    def joint_grasp_parameters(self) -> dict:
        """Parameters of :class:`~handover_drake.systems.joint_grasp.JointGraspDetector`
        (without ``X_HR`` and ``inertial_mass``)."""
        return {
            "region_radius": self.joint_grasp_distance,
            "orientation_tolerance": self.joint_grasp_angle,
            "dwell_time": self.joint_grasp_dwell_time,
            "exit_radius": self.joint_grasp_exit_distance,
            "exit_time": self.joint_grasp_exit_time,
            "force_signature": self.joint_grasp_force > 0,
            "force_threshold": max(self.joint_grasp_force, 1e-9),
            "force_confirm_time": self.joint_grasp_force_time,
            "vision_only_after": self.joint_grasp_vision_after,
            "settle_time": self.grasp_settle_time,
        }

    def machine_parameters(self) -> dict:
        """Parameters of :class:`~handover_drake.systems.ReleaseStateMachine`."""
        return {
            "release_threshold": self.zero_crossing_threshold,
            "debounce_time": self.debounce_time,
            "transfer_fraction": self.transfer_fraction,
            "transfer_timeout": self.timeout,
            "deceleration_time": self.stop_time,
            "retract_ramp_time": self.retract_ramp_time,
            "object_weight": self.object_weight if self.object_weight > 0 else None,
            "weight_time_constant": self.weight_time_constant,
            "loosen_time": self.loosen_time,
            "hold_force_per_load": self.hold_force_per_load,
            "min_hold_force": self.min_hold_force,
            "regrip_fraction": self.regrip_fraction,
        }


@dataclasses.dataclass
class Scenario:
    """One handover: everything :func:`handover_drake.scenario.simulate` needs."""

    name: str = "custom"
    description: str = ""
    #: Table 2: ``moving`` (both target the other's hand), ``mixed`` (giver -> receiver's
    #: hand, receiver -> exchange site), ``fixed`` (both -> exchange site).
    target_case: str = "moving"
    object: str = "cylinder_300g"
    #: The object's mass (kg), overriding its model's (0.3, 0.1 or 1.0 kg); 0 keeps the
    #: model's. The inertia scales with it.
    object_mass: float = 0.0
    giver: GiverConfig = dataclasses.field(default_factory=GiverConfig)
    receiver: ReceiverConfig = dataclasses.field(default_factory=ReceiverConfig)
    #: The final exchange site of cases 2 and 3: the giver's hand pose there, in the
    #: paper's hand frame (z out of the palm, y up; the frame of ``exchange_pose`` in a
    #: simulation's summary, so a site can be copied from a run).
    exchange_site: PoseConfig = dataclasses.field(
        default_factory=lambda: PoseConfig([0.70, 0.0, 0.80], [90.0, 0.0, 90.0])
    )
    #: How far above the giver's grasp point the receiver grips the object (m).
    grasp_separation: float = 0.10
    #: Mirroring of the half-space model (handover_drake.ds.mirroring): ``smooth`` (the
    #: field blended with its reflection across |x̂| < 5 cm), ``hard`` (Algorithm 1
    #: exactly) or ``off``.
    mirroring: str = "smooth"
    #: Time constant of the twist filter (section 7), s.
    velocity_filter_time_constant: float = 0.03
    #: Hand speed limits of both arms (m/s, rad/s): commanded twists are scaled down to them.
    #: 1 m/s: real human reaches peak at 0.38-1.01 m/s (5-95 %, the 888 STL KTH reaches).
    max_hand_speed: float = 1.0
    max_hand_rotation_speed: float = 2.0
    #: Joint acceleration limit of both arms' differential IK (rad/s², every joint; the QP
    #: keeps each held velocity within this times the control period of the last one, as
    #: a real arm's command limits do: the hardware's ``max_joint_acceleration`` is 20).
    #: 0: none, the QP's joint position and velocity limits only (README "Rates").
    max_joint_acceleration: float = 0.0
    #: The plant (Drake's own settings): time step 1 ms, point contact, SAP.
    plant: MultibodyPlantConfig = dataclasses.field(default_factory=lambda: MultibodyPlantConfig(
        time_step=1e-3, contact_model="point", discrete_contact_approximation="sap"
    ))
    #: Periods of the controllers (DS, twist filter, differential IK, receiver logic,
    #: grippers) and of the wrist sensing (load estimate, joint-grasp cue, release logic), s
    #: (README "Rates": 4 ms is the longest period keeping every preset's release within
    #: 10 ms of 1 kHz sensing).
    control_period: float = 0.01
    sensing_period: float = 0.004
    #: The receiver arm's Cartesian impedance is linearised at the measured state every
    #: ``impedance_period`` s and its affine law evaluated at every plant step in between
    #: (:mod:`handover_drake.systems.impedance`); 0 evaluates the exact law at every step.
    impedance_period: float = 0.01
    release: ReleaseConfig = dataclasses.field(default_factory=ReleaseConfig)
    #: Injected faults (wrist sensor, perception, receiver); the defaults mean none.
    faults: FaultConfig = dataclasses.field(default_factory=FaultConfig)
    duration: float = 8.0


def _check_vector(value, n, name):
    if len(value) != n or not all(math.isfinite(v) for v in value):
        raise ScenarioError(f"{name} must be a list of {n} finite numbers; got {value}")


#: LWR4+ geometry (models/lwr4.urdf): the shoulder (joint a2) above the base, and the
#: farthest a grasp frame can be from it (upper arm 0.40 + forearm 0.39 + wrist 0.078 +
#: gripper 0.16 m, all stretched).
SHOULDER_HEIGHT = 0.31
ARM_REACH = 0.40 + 0.39 + 0.078 + 0.16
#: The KUKA LWR4+'s rated payload (kg).
MAX_PAYLOAD = 7.0


def _check_reach(s: Scenario) -> None:
    """Both arms can reach the exchange site of cases 2 and 3 (giver's hand there, the
    receiver's ``grasp_separation`` above it)."""
    site = np.asarray(s.exchange_site.xyz, float)
    for who, arm, lift in (("giver", s.giver, 0.0), ("receiver", s.receiver, s.grasp_separation)):
        X_WB = pose_from_config(arm.base_xyz, arm.base_rpy_deg)
        shoulder = X_WB.multiply(np.array([0.0, 0.0, SHOULDER_HEIGHT]))
        dist = float(np.linalg.norm(site + np.array([0.0, 0.0, lift]) - shoulder))
        if dist > ARM_REACH:
            raise ScenarioError(
                f"exchange_site.xyz {[round(float(x), 3) for x in site]} is {dist:.2f} m from "
                f"the {who}'s shoulder, beyond the LWR4+ reach of {ARM_REACH:.2f} m; move the "
                f"site or {who}.base_xyz closer"
            )


#: The exchange site (the giver's grasp frame) must be this high above the floor (z = 0),
#: m: the tallest object (0.2 m, gripped 5 cm below its centre) then clears the floor.
MIN_SITE_HEIGHT = 0.2
#: Two arm bases closer than this (m, horizontally) stand in each other: the LWR4+ base
#: is 0.16 m across (models/lwr4.urdf), so two need 0.32 m, plus room for the links.
MIN_BASE_SEPARATION = 0.4


def _check_floor_and_bases(s: Scenario) -> None:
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


#: Arrays a recorded receiver (``receiver.replay_file``) must hold.
REPLAY_ARRAYS = RECEIVER_REPLAY_KEYS


def _check_replay_file(s: Scenario) -> None:
    """A ``replay`` receiver's file exists and is a recording (an ``.npz`` with
    :data:`REPLAY_ARRAYS`), not a model or another archive."""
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
    if not is_archive:
        raise ScenarioError(
            f"receiver.replay_file {path!r} is not an .npz recording; give an npz with arrays "
            f"{list(REPLAY_ARRAYS)} (handover_drake.data.loaders writes one)"
        )
    if "header" in names and "priors" in names:
        raise ScenarioError(
            f"receiver.replay_file {path!r} is a handover_drake model, not a recorded "
            f"receiver; give an npz with arrays {list(REPLAY_ARRAYS)}"
        )
    missing = [k for k in REPLAY_ARRAYS if k not in names]
    if missing:
        raise ScenarioError(
            f"receiver.replay_file {path!r} lacks the array(s) {missing} of a recorded "
            f"receiver (it has {sorted(names)}); give an npz with {list(REPLAY_ARRAYS)}"
        )


def validate(s: Scenario) -> Scenario:
    """Raise :class:`ScenarioError` if ``s`` is inconsistent or physically impossible."""
    if s.target_case not in TARGET_CASES:
        raise ScenarioError(f"target_case {s.target_case!r} unknown; use one of {TARGET_CASES}")
    b = s.receiver.behaviour
    if b not in RECEIVER_BEHAVIOURS:
        raise ScenarioError(
            f"receiver.behaviour {b!r} unknown; use one of {RECEIVER_BEHAVIOURS}"
        )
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
    d = s.receiver.joint_damping
    if not (isinstance(d, (list, tuple)) and len(d) == 7
            and all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in d)):
        raise ScenarioError(
            f"receiver.joint_damping must be 7 non-negative numbers (N·m·s/rad, one per arm "
            f"joint a1..a7); got {d!r}"
        )
    if s.receiver.site_reach not in SITE_REACHES:
        raise ScenarioError(
            f"receiver.site_reach {s.receiver.site_reach!r} unknown; use one of {SITE_REACHES}"
        )
    if s.receiver.site_reach != "ds" and b != "fixed_site":
        raise ScenarioError(
            f"receiver.site_reach {s.receiver.site_reach!r} is how a fixed_site receiver "
            f"reaches its site; receiver.behaviour {b!r} has no site to reach (use 'ds')"
        )

    if s.giver.policy not in POLICY_NAMES:
        raise ScenarioError(f"giver.policy {s.giver.policy!r} unknown; use one of {POLICY_NAMES}")
    if s.mirroring not in MIRRORING_MODES:
        raise ScenarioError(f"mirroring {s.mirroring!r} unknown; use one of {MIRRORING_MODES}")
    if s.object not in OBJECTS:
        raise ScenarioError(f"object {s.object!r} unknown; use one of {sorted(OBJECTS)}")
    if s.plant.contact_model not in CONTACT_MODELS:
        raise ScenarioError(
            f"plant.contact_model {s.plant.contact_model!r} unknown; use one of {CONTACT_MODELS}"
        )
    if s.plant.discrete_contact_approximation not in CONTACT_APPROXIMATIONS:
        raise ScenarioError(
            "plant.discrete_contact_approximation "
            f"{s.plant.discrete_contact_approximation!r} unknown; "
            f"use one of {CONTACT_APPROXIMATIONS}"
        )
    for name, v, n in (
        ("giver.base_xyz", s.giver.base_xyz, 3),
        ("giver.base_rpy_deg", s.giver.base_rpy_deg, 3),
        ("giver.q0_deg", s.giver.q0_deg, 7),
        ("receiver.base_xyz", s.receiver.base_xyz, 3),
        ("receiver.base_rpy_deg", s.receiver.base_rpy_deg, 3),
        ("receiver.q0_deg", s.receiver.q0_deg, 7),
        ("exchange_site.xyz", s.exchange_site.xyz, 3),
        ("exchange_site.rpy_deg", s.exchange_site.rpy_deg, 3),
    ):
        _check_vector(v, n, name)
    limits = (170, 120, 170, 120, 170, 120, 170)
    for who, q in (("giver", s.giver.q0_deg), ("receiver", s.receiver.q0_deg)):
        for i, (qi, lim) in enumerate(zip(q, limits, strict=True)):
            if abs(qi) > lim:
                raise ScenarioError(
                    f"{who}.q0_deg[{i}] = {qi} is outside the LWR4+ joint limit ±{lim}°"
                )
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
    for name, v in (("receiver.finger_free_closing_speed", s.receiver.finger_free_closing_speed),
                    ("receiver.finger_contact_clearance", s.receiver.finger_contact_clearance)):
        if not (math.isfinite(v) and v >= 0):
            raise ScenarioError(f"{name} must be a number >= 0; got {v}")
    if not math.isfinite(s.receiver.retry_after):
        raise ScenarioError(f"receiver.retry_after must be finite (negative: never retry); got "
                            f"{s.receiver.retry_after}")
    if (isinstance(s.receiver.retries, bool) or not isinstance(s.receiver.retries, int)
            or s.receiver.retries < 0):
        raise ScenarioError(f"receiver.retries must be a whole number >= 0; got "
                            f"{s.receiver.retries!r}")
    if s.plant.time_step > 5e-3:
        raise ScenarioError(
            f"plant.time_step {s.plant.time_step} s is too coarse for the grasp contact; use "
            "at most 5e-3"
        )
    for name in ("control_period", "sensing_period"):
        period = getattr(s, name)
        if not (math.isfinite(period) and period >= s.plant.time_step):
            raise ScenarioError(
                f"{name} {period} s must be at least the plant time_step {s.plant.time_step} s"
            )
    if not (math.isfinite(s.impedance_period)
            and (s.impedance_period == 0 or s.impedance_period >= s.plant.time_step)):
        raise ScenarioError(
            f"impedance_period {s.impedance_period} s must be 0 (the exact law at every plant "
            f"step) or at least the plant time_step {s.plant.time_step} s"
        )
    nonneg = {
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
        "release.retract_ramp_time": s.release.retract_ramp_time,
        "release.object_weight": s.release.object_weight,
        "release.loosen_time": s.release.loosen_time,
        "release.hold_force_per_load": s.release.hold_force_per_load,
        "release.min_hold_force": s.release.min_hold_force,
    }
    for name, v in nonneg.items():
        if not (math.isfinite(v) and v >= 0):
            raise ScenarioError(f"{name} must be zero or positive; got {v}")
    if not 0.0 <= s.giver.grip_below_centre <= 0.07:
        raise ScenarioError(
            f"giver.grip_below_centre {s.giver.grip_below_centre} m must lie in [0, 0.07] "
            "to grip the object"
        )
    if s.release.loosen_time > s.release.stop_time:
        raise ScenarioError(
            f"release.loosen_time {s.release.loosen_time} s must not exceed release.stop_time "
            f"{s.release.stop_time} s: the giver opens fully before it retracts")
    if not 0.0 < s.release.regrip_fraction <= 1.0:
        raise ScenarioError(
            f"release.regrip_fraction {s.release.regrip_fraction} must lie in (0, 1]")
    if not 0.0 < s.release.transfer_fraction < 1.0:
        raise ScenarioError(
            f"release.transfer_fraction {s.release.transfer_fraction} must lie in (0, 1)"
        )
    _check_vector(s.receiver.pull_direction, 3, "receiver.pull_direction")
    if float(np.linalg.norm(s.receiver.pull_direction)) < 1e-9:
        raise ScenarioError("receiver.pull_direction must be a non-zero vector (world frame)")
    if b == "scripted":
        if len(s.receiver.scripted_poses) != len(s.receiver.scripted_times) or not (
            s.receiver.scripted_poses
        ):
            raise ScenarioError(
                "a scripted receiver needs as many receiver.scripted_poses as "
                "receiver.scripted_times (at least one)"
            )
        if any(b2 <= a for a, b2 in zip(s.receiver.scripted_times, s.receiver.scripted_times[1:],
                                         strict=False)):
            raise ScenarioError("receiver.scripted_times must be strictly increasing")
        for i, p in enumerate(s.receiver.scripted_poses):
            _check_vector(p.xyz, 3, f"receiver.scripted_poses[{i}].xyz")
            _check_vector(p.rpy_deg, 3, f"receiver.scripted_poses[{i}].rpy_deg")
    if not (math.isfinite(s.object_mass) and 0.0 <= s.object_mass <= MAX_PAYLOAD):
        raise ScenarioError(
            f"object_mass must be a mass in kg, 0 < m <= {MAX_PAYLOAD} (the LWR4+ payload), or 0 "
            f"for the object model's own; got {s.object_mass}"
        )
    _check_floor_and_bases(s)
    if s.target_case in ("mixed", "fixed"):
        _check_reach(s)
    if s.target_case in ("moving", "mixed"):
        check_hands_can_meet(s)
    check_fault_config(s.faults)
    if not 0.0 <= s.receiver.replay_rotation_scale <= 1.0:
        raise ScenarioError(
            f"receiver.replay_rotation_scale {s.receiver.replay_rotation_scale} must lie in [0, 1]"
        )
    _check_replay_file(s)
    return s


def preset_names() -> list[str]:
    """Names of the shipped presets (``handover_drake/scenario/presets/*.yaml``)."""
    folder = files("handover_drake.scenario.presets")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def preset_path(name: str) -> Path:
    """Path of a shipped preset."""
    path = Path(str(files("handover_drake.scenario.presets").joinpath(f"{name}.yaml")))
    if not path.is_file():
        raise ScenarioError(
            f"no scenario preset named {name!r}; choose one of {preset_names()} or give a "
            "YAML file path"
        )
    return path


def load_scenario(name_or_file: str | Path = "moving") -> Scenario:
    """The :class:`Scenario` of a preset name (``moving``) or a YAML file path."""
    path = Path(name_or_file)
    if not (path.suffix in (".yaml", ".yml") or path.is_file()):
        path = preset_path(str(name_or_file))
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")

    scenario = scenario_from_yaml(read_yaml_text(path), source=str(path))
    if scenario.name == "custom" and path.parent != preset_path("moving").parent:
        scenario.name = path.stem
    return scenario


#: Fields that moved into the embedded ``MultibodyPlantConfig`` (old spelling -> new).
MOVED_FIELDS = {
    "time_step": "plant: {time_step: ...}",
    "contact_model": "plant: {contact_model: ...}",
    "discrete_contact_approximation": "plant: {discrete_contact_approximation: ...}",
}


def _reject_moved_fields(text: str, source: str) -> None:
    try:
        data = yaml_load(data=text)
    except RuntimeError:
        return  # yaml_load_typed reports the malformed file
    if not isinstance(data, dict):
        return
    moved = [k for k in MOVED_FIELDS if k in data]
    if moved:
        raise ScenarioError(
            f"scenario {source}: {', '.join(moved)} moved into the plant's settings (Drake's "
            "MultibodyPlantConfig); write "
            + "; ".join(MOVED_FIELDS[k] for k in moved)
        )


def scenario_from_yaml(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate a scenario from YAML text (unknown keys are errors)."""
    if not text.strip():
        raise ScenarioError(f"scenario {source} is empty")
    check_yaml(text, source)
    _reject_moved_fields(text, source)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, AssertionError, TypeError, ValueError) as exc:
        msg = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise ScenarioError(
            f"scenario {source} is malformed: {msg}. Check key names and value types against "
            "handover_drake.scenario.config.Scenario"
        ) from None
    return validate(scenario)


def scenario_to_yaml(s: Scenario) -> str:
    """YAML text of a scenario (round-trips through :func:`scenario_from_yaml`)."""
    return yaml_dump_typed(s)
