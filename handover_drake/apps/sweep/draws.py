"""What varies between a sweep's episodes: the randomisation, the fault kinds and what
each sets, episode ``i``'s inputs drawn from ``numpy.random.default_rng([seed, i])`` (a
function of ``(seed, i)`` only) and a copy of the scenario with them applied."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from handover_drake.errors import ScenarioError
from handover_drake.scenario.config import Scenario, load_scenario
from handover_drake.scenario.faults import FaultConfig
from handover_drake.scenario.objects import OBJECT_NAMES, OBJECTS

#: Every fault kind, in the order an episode draws from: ``(low, span, settings)``. Its
#: magnitude is ``low + span · u`` for a uniform ``u ∈ [0, 1)`` (the unit depends on the
#: kind, see the comments), and ``settings(magnitude)`` what it sets in a FaultConfig.
_FAULTS = {
    "none": (0.0, 0.0, lambda v: {}),
    "load_noise": (0.05, 0.25, lambda v: {"load_sensor.noise_sigma": v}),  # σ, N
    "load_bias_drift": (0.05, 0.15, lambda v: {"load_sensor.bias_drift": v}),  # N/s
    "perception_delay": (0.05, 0.25, lambda v: {"perception.delay": v}),  # s
    # position σ, m (orientation σ = 2 rad/m · it)
    "perception_noise": (0.002, 0.008, lambda v: {"perception.position_sigma": v,
                                                  "perception.orientation_sigma": 2.0 * v}),
    # dropout length, s (from t = 1 s)
    "perception_dropout": (0.3, 0.7, lambda v: {"perception.dropout_start": 1.0,
                                                "perception.dropout_duration": v}),
    "receiver_never_pulls": (0.0, 0.0, lambda v: {"receiver.never_pulls": True}),
    "receiver_pulls_before_closed": (0.0, 0.0, lambda v: {"receiver.pulls_before_closed": True}),
    "receiver_lets_go": (0.02, 0.1, lambda v: {"receiver.lets_go_after": v}),  # s after its grasp
    # pull speed factor
    "receiver_jerks_away": (4.0, 4.0, lambda v: {"receiver.pull_speed_scale": v}),
    "receiver_late": (0.5, 1.5, lambda v: {"receiver.start_delay": v}),  # s
}

#: The faults a randomised episode can get (the ``fault`` column).
FAULT_KINDS = tuple(_FAULTS)

#: The fault kinds under which the receiver cooperates: it closes on the object, holds it
#: and pulls (late, hard or seen badly, but as section 5's receiver does). The goal of the
#: fault sweep: every such episode handed over. Under the others the receiver never takes
#: the load or misbehaves in its grip; there only the giver's guarantees are asked for
#: (it never drops the object, never opens before the receiver holds it).
UNCOOPERATIVE_FAULTS = ("receiver_never_pulls", "receiver_pulls_before_closed", "receiver_lets_go")
COOPERATIVE_FAULTS = tuple(k for k in FAULT_KINDS if k not in UNCOOPERATIVE_FAULTS)


@dataclasses.dataclass
class Randomization:
    """How episodes vary. Ranges are ``[low, high]`` (uniform); offsets are ``±`` bounds.

    ``faults`` lists the fault kinds drawn from (uniformly, one per episode; include
    ``"none"`` for fault-free episodes); an empty list means no faults. Kinds the
    scenario cannot realise (:func:`supported_fault_kinds`) are left out.
    """

    #: Each joint of each arm's initial configuration, ± degrees.
    joint_offset_deg: float = 3.0
    #: The receiver's base position in x and y, ± metres.
    receiver_base_offset: float = 0.05
    giver_speed_scale: tuple[float, float] = (0.8, 1.2)
    receiver_speed_scale: tuple[float, float] = (0.5, 1.2)
    #: Objects drawn from (uniformly), each with its model's mass
    #: (:data:`~handover_drake.scenario.objects.OBJECTS`).
    objects: tuple[str, ...] = OBJECT_NAMES
    faults: tuple[str, ...] = FAULT_KINDS


#: No randomisation: every episode is the scenario itself.
NO_RANDOMIZATION = Randomization(
    joint_offset_deg=0.0, receiver_base_offset=0.0, giver_speed_scale=(1.0, 1.0),
    receiver_speed_scale=(1.0, 1.0), objects=(), faults=(),
)


def supported_fault_kinds(scenario) -> tuple[str, ...]:
    """The fault kinds that can be injected into ``scenario`` (see ``add_faults``)."""
    if not hasattr(scenario, "faults"):
        return ("none",)
    kinds = list(FAULT_KINDS)
    if scenario.target_case == "fixed":  # the giver does not watch the receiver's hand
        kinds = [k for k in kinds if not k.startswith("perception_")]
    if scenario.receiver.behaviour in ("replay", "scripted"):  # no receiver arm to delay
        kinds = [k for k in kinds if k not in ("receiver_late", "receiver_pulls_before_closed")]
    return tuple(kinds)


def check_randomization(randomize: Randomization) -> Randomization:
    """``randomize`` if its ranges and fault kinds are valid, else a ScenarioError."""
    if not isinstance(randomize, Randomization):
        raise ScenarioError(f"randomize must be a Randomization; got {type(randomize).__name__}")
    for name in ("giver_speed_scale", "receiver_speed_scale"):
        low, high = getattr(randomize, name)
        if not (0.0 < low <= high and math.isfinite(high)):
            raise ScenarioError(f"randomize.{name} must be 0 < low ≤ high; got {(low, high)}")
    for name in ("joint_offset_deg", "receiver_base_offset"):
        bound = getattr(randomize, name)
        if not (math.isfinite(bound) and bound >= 0.0):
            raise ScenarioError(f"randomize.{name} must be ≥ 0; got {bound}")
    unknown = sorted(set(randomize.faults) - set(FAULT_KINDS))
    if unknown:
        raise ScenarioError(f"unknown fault kinds {unknown}; use some of {list(FAULT_KINDS)}")
    return randomize


def supported_randomization(randomize: Randomization, scenario) -> Randomization:
    """``randomize`` without the fault kinds ``scenario`` cannot realise."""
    supported = supported_fault_kinds(scenario)
    if all(f in supported for f in randomize.faults):
        return randomize
    return dataclasses.replace(randomize,
                               faults=tuple(f for f in randomize.faults if f in supported))


def episode_inputs(randomize: Randomization, seed: int, index: int) -> dict:
    """The inputs of episode ``index``: a function of ``(seed, index)`` only.

    Keys (all always present, so every row has the same columns): ``episode``,
    ``seed``, ``giver_q0_offset_deg`` and ``receiver_q0_offset_deg`` (7 numbers each,
    space separated), ``receiver_base_dx``, ``receiver_base_dy`` (m),
    ``giver_speed_scale``, ``receiver_speed_scale``, ``object`` (empty = the
    scenario's) and its ``object_mass_kg`` (its model's mass; empty with the scenario's
    object), ``fault``, ``fault_value`` (the fault's magnitude, see :func:`fault_config`),
    ``fault_seed``.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    giver_offsets = rng.uniform(-1.0, 1.0, 7) * randomize.joint_offset_deg
    receiver_offsets = rng.uniform(-1.0, 1.0, 7) * randomize.joint_offset_deg
    base_offset = rng.uniform(-1.0, 1.0, 2) * randomize.receiver_base_offset
    giver_speed = rng.uniform(*randomize.giver_speed_scale)
    receiver_speed = rng.uniform(*randomize.receiver_speed_scale)
    objects, faults = randomize.objects, randomize.faults
    object_name = str(objects[rng.integers(len(objects))]) if objects else ""
    fault = str(faults[rng.integers(len(faults))]) if faults else "none"
    low, span, _ = _FAULTS[fault]
    fault_value = low + span * rng.random()  # the drawn fault's magnitude
    fault_seed = int(rng.integers(2**31 - 1))
    return {
        "episode": int(index),
        "seed": int(seed),
        "giver_q0_offset_deg": " ".join(f"{x:.4f}" for x in giver_offsets),
        "receiver_q0_offset_deg": " ".join(f"{x:.4f}" for x in receiver_offsets),
        "receiver_base_dx": round(float(base_offset[0]), 5),
        "receiver_base_dy": round(float(base_offset[1]), 5),
        "giver_speed_scale": round(float(giver_speed), 5),
        "receiver_speed_scale": round(float(receiver_speed), 5),
        "object": object_name,
        "object_mass_kg": OBJECTS[object_name].mass if object_name else "",
        "fault": fault,
        "fault_value": round(fault_value, 5),
        "fault_seed": fault_seed,
    }


def fault_config(kind: str, value: float, seed: int):
    """The :class:`~handover_drake.scenario.faults.FaultConfig` of a fault kind and magnitude."""
    if kind not in _FAULTS:
        raise ScenarioError(f"unknown fault kind {kind!r}; use one of {list(FAULT_KINDS)}")
    config = FaultConfig(seed=int(seed))
    for path, setting in _FAULTS[kind][2](value).items():
        part, name = path.split(".")
        setattr(getattr(config, part), name, setting)
    return config


def apply_inputs(scenario, inputs: dict):
    """A copy of ``scenario`` with an episode's inputs applied."""
    varied = copy.deepcopy(scenario)
    for who in ("giver", "receiver"):
        offsets = [float(x) for x in str(inputs[f"{who}_q0_offset_deg"]).split()]
        arm = getattr(varied, who)
        arm.q0_deg = [q + d for q, d in zip(arm.q0_deg, offsets, strict=True)]
        arm.speed_scale = float(inputs[f"{who}_speed_scale"]) * arm.speed_scale
    base = varied.receiver.base_xyz
    varied.receiver.base_xyz = [base[0] + float(inputs["receiver_base_dx"]),
                                base[1] + float(inputs["receiver_base_dy"]), base[2]]
    if inputs["object"]:
        varied.object = str(inputs["object"])
        varied.object_mass = 0.0  # the drawn model's own mass, as the object_mass_kg column says
    if inputs["fault"] != "none":
        if not hasattr(varied, "faults"):
            raise ScenarioError(
                f"scenario {varied.name!r} has no fault settings, so fault {inputs['fault']!r} "
                "cannot be injected; sweep without faults"
            )
        varied.faults = fault_config(inputs["fault"], float(inputs["fault_value"]),
                                     int(inputs["fault_seed"]))
    return varied


def episode_scenario(scenario, index: int, seed: int = 0,
                     randomize: Randomization | None = None):
    """Episode ``index`` of a sweep of ``scenario`` (a Scenario or preset name) with
    ``seed``, rebuilt alone: ``(its scenario, its inputs)``, exactly as
    :func:`~handover_drake.apps.sweep.run_sweep` draws and applies them (the default
    :class:`Randomization` unless given, the fault kinds the scenario supports).
    ``simulate(scenario)`` then runs that episode."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    randomize = check_randomization(Randomization() if randomize is None else randomize)
    inputs = episode_inputs(supported_randomization(randomize, scenario), seed, index)
    return apply_inputs(scenario, inputs), inputs
