"""Scenario settings: dataclasses read from YAML with ``pydrake.common.yaml.yaml_load_typed``.

A scenario says who targets what (the paper's Table 2 cases), how the receiver behaves,
which object is handed over, the speed scales, the initial arm configurations, the plant's
time step and contact model, the release thresholds and how long to simulate. Presets ship
in ``handover_drake/scenario/presets/*.yaml``; :func:`load_scenario` takes a preset name or a
file. Unknown keys and wrong types raise :class:`~handover_drake.errors.ScenarioError`, and so
do values the checks of :mod:`handover_drake.scenario.checks` reject. Loading builds nothing:
no plant, no system (the checks that need one are the pre-flight of a simulation).

Poses in the files are positions in metres and roll-pitch-yaw angles in degrees (Drake's
convention, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), in the world frame (z up).
"""

# No ``from __future__ import annotations`` here: Drake's YAML reader needs the dataclass
# field types as real types, not strings.
import copyreg
import dataclasses
from importlib.resources import files
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from handover_drake.errors import ScenarioError
from handover_drake.scenario.checks import validate
from handover_drake.scenario.faults import FaultConfig
from handover_drake.scenario.yaml_text import check_schema, check_yaml, read_yaml_text


def _plant_config(fields: dict) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(**fields)


def _reduce_plant_config(config: MultibodyPlantConfig):
    """Pickle support for Drake's MultibodyPlantConfig (scenarios go to sweep workers)."""
    return _plant_config, ({f.name: getattr(config, f.name) for f in config.__fields__},)


copyreg.pickle(MultibodyPlantConfig, _reduce_plant_config)

@dataclasses.dataclass
class PoseConfig:
    """A pose: ``xyz`` in metres, ``rpy_deg`` roll-pitch-yaw in degrees (Drake's convention)."""

    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class GiverConfig:
    """The robot giver: an LWR4+ at ``base_xyz``/``base_rpy_deg`` starting at ``q0_deg``."""

    #: Where the arm's base stands and how it is turned (world frame; m, degrees).
    base_xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.6])
    base_rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: Holds the object upright low in front and to the side, the hand turned about the
    #: vertical, so that in the moving case both hands travel about as far.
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

    #: ``arm_ds``, ``fixed_site``, ``replay`` or ``scripted`` (the class docstring above).
    behaviour: str = "arm_ds"
    #: Where the arm's base stands and how it is turned (world frame; m, degrees).
    base_xyz: list[float] = dataclasses.field(default_factory=lambda: [1.5, 0.0, 0.6])
    base_rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 180.0])
    #: The hand raised, turned and rolled away from facing the giver (so the DS has an
    #: orientation to correct as well as a distance).
    q0_deg: list[float] = dataclasses.field(
        default_factory=lambda: [34.38, 23.18, 15.05, -113.19, 66.53, -75.51, -25.73]
    )
    #: Scales the receiver's DS output (figures 12-14 use 0.7 and 0.5).
    speed_scale: float = 1.0
    #: ``fixed_site`` (Table 2, cases 2-3): how the receiver reaches its site: ``ds`` (the
    #: learned DS) or ``minimum_jerk`` (the default model's demonstration of that reach: a
    #: minimum-jerk reach lasting ``site_reach_duration`` s, or with 0 the duration the
    #: demonstrations' speed law gives for the distance, ``systems.site_reach``).
    site_reach: str = "ds"
    site_reach_duration: float = 0.0
    #: Fingers close once the giver's hand is this close to the receiver's target (m).
    reach_tolerance: float = 0.02
    #: Contact force on the pads that ends the closing (N).
    grip_force_threshold: float = 5.0
    #: Upward pull after the grasp (m and m/s); ``pulls: false`` never pulls. A gentle
    #: lift, as people take a load: a fast pull makes the two arms fight over the object
    #: before the giver's fingers are open.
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
    #: configuration on the wrist joints a5-a7, whose small inertias make that damping
    #: unstable when applied explicitly once per plant step.
    joint_damping: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 9.0, 9.4, 3.2])
    #: The receiver retracts to its start configuration this long after its pull ended (s;
    #: negative: never).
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
    #: ``finger_closing_speed``: a hand's grip closes fast and slows just before touching,
    #: so the moment of the grasp follows the approach, not the fingers. 0 closes at
    #: ``finger_closing_speed`` all the way.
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
        """The keyword arguments of :class:`~handover_drake.systems.receiver_grasp
        .ReceiverGraspParameters` for this receiver (``pulls`` and ``pull_speed`` replaced
        when given, e.g. with faults applied); the settings stay free of systems."""
        return dict(
            position_tolerance=self.reach_tolerance,
            orientation_tolerance=self.orientation_tolerance,
            dwell_time=self.dwell_time,
            grasp_force_threshold=self.grip_force_threshold,
            grasp_confirm_time=self.grasp_confirm_time,
            closed_width=self.closed_width,
            close_timeout=self.close_timeout,
            pull_delay=self.pull_delay,
            pull_direction=tuple(self.pull_direction),
            pull_speed=self.pull_speed if pull_speed is None else pull_speed,
            pull_distance=max(self.pull_distance, 1e-6),
            pull_timeout=self.pull_timeout if self.pull_timeout > 0 else None,
            pulls=self.pulls if pulls is None else pulls,
            pull_ramp_time=self.pull_ramp_time,
            retract_after=self.retract_after,
            retry_after=self.retry_after,
            retries=self.retries,
        )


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
        """The keyword arguments of :class:`~handover_drake.systems.joint_grasp
        .JointGraspParameters` of the giver's joint-grasp cue (its hand offset and carried
        mass come from the scene)."""
        return dict(
            region_radius=self.joint_grasp_distance,
            orientation_tolerance=self.joint_grasp_angle,
            dwell_time=self.joint_grasp_dwell_time,
            exit_radius=self.joint_grasp_exit_distance,
            exit_time=self.joint_grasp_exit_time,
            force_signature=self.joint_grasp_force > 0,
            force_threshold=max(self.joint_grasp_force, 1e-9),
            force_confirm_time=self.joint_grasp_force_time,
            vision_only_after=self.joint_grasp_vision_after,
            settle_time=self.grasp_settle_time,
        )

    def machine_parameters(self) -> dict:
        """The keyword arguments of :class:`~handover_drake.systems.release
        .ReleaseParameters` of the giver's release."""
        return dict(
            release_threshold=self.zero_crossing_threshold,
            debounce_time=self.debounce_time,
            transfer_fraction=self.transfer_fraction,
            transfer_timeout=self.timeout,
            deceleration_time=self.stop_time,
            retract_ramp_time=self.retract_ramp_time,
            object_weight=self.object_weight if self.object_weight > 0 else None,
            weight_time_constant=self.weight_time_constant,
            loosen_time=self.loosen_time,
            hold_force_per_load=self.hold_force_per_load,
            min_hold_force=self.min_hold_force,
            regrip_fraction=self.regrip_fraction,
        )


@dataclasses.dataclass
class Scenario:
    """One handover: everything :func:`handover_drake.scenario.simulate` needs."""

    #: The scenario's name in summaries and figures (a YAML file's stem when left out).
    name: str = "custom"
    #: One line saying what the scenario shows (the report's tables show it).
    description: str = ""
    #: Table 2: ``moving`` (both target the other's hand), ``mixed`` (giver -> receiver's
    #: hand, receiver -> exchange site), ``fixed`` (both -> exchange site).
    target_case: str = "moving"

    #: The object handed over: ``cylinder_300g``, ``cuboid_100g`` or ``cylinder_1kg``.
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
    #: Hand speed limits of both arms (m/s, rad/s): commanded twists are scaled down to them
    #: (the linear limit at the fast end of the recorded human reaches' peak speeds).
    max_hand_speed: float = 1.0
    max_hand_rotation_speed: float = 2.0
    #: Joint acceleration limit of both arms' differential IK (rad/s², every joint; the QP
    #: keeps each held velocity within this times the control period of the last one, as
    #: a real arm's command limits do: the hardware's ``max_joint_acceleration`` is 20).
    #: 0: none, the QP's joint position and velocity limits only.
    max_joint_acceleration: float = 0.0
    #: The plant (Drake's own settings): time step 1 ms, point contact, SAP.
    plant: MultibodyPlantConfig = dataclasses.field(default_factory=lambda: MultibodyPlantConfig(
        time_step=1e-3, contact_model="point", discrete_contact_approximation="sap"
    ))
    #: Periods of the controllers (DS, twist filter, differential IK, receiver logic,
    #: grippers) and of the wrist sensing (load estimate, joint-grasp cue, release logic), s
    #: (the sensing is faster: the release acts on the wrist load within milliseconds; the
    #: docs' design decisions say how the rates were chosen).
    control_period: float = 0.01
    sensing_period: float = 0.004
    #: The receiver arm's Cartesian impedance is linearised at the measured state every
    #: ``impedance_period`` s and its affine law evaluated at every plant step in between
    #: (:mod:`handover_drake.systems.impedance`); 0 evaluates the exact law at every step.
    impedance_period: float = 0.01
    release: ReleaseConfig = dataclasses.field(default_factory=ReleaseConfig)
    #: Injected faults (wrist sensor, perception, receiver); the defaults mean none.
    faults: FaultConfig = dataclasses.field(default_factory=FaultConfig)
    #: Simulated time (s); the run ends earlier once the giver has retreated.
    duration: float = 8.0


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
    check_schema(text, Scenario, source)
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
