"""Fault settings of a scenario: a faulty wrist sensor, faulty perception, a faulty receiver.

A :class:`FaultConfig` is plain data, loadable from YAML with
``pydrake.common.yaml.yaml_load_typed`` like every other scenario setting::

    faults:
      seed: 7
      load_sensor: {noise_sigma: 0.2, bias_drift: 0.05}
      perception: {delay: 0.1, dropout_start: 1.0, dropout_duration: 0.5}
      receiver: {never_pulls: true}

All defaults mean "no fault", so ``FaultConfig()`` is a healthy handover.

* The wrist-sensor faults are injected by ``LoadSensorFaults`` of
  :mod:`handover_drake.systems.faults` between the giver's ``WristLoadEstimator`` and
  its ``ReleaseLogic``; the perception faults are settings of the giver's camera,
  ``HandPerception`` of :mod:`handover_drake.systems.perception`, between the receiver's
  true hand pose and the giver's ``DSVelocitySource``.
* The receiver faults: ``never_pulls`` and ``pull_speed_scale`` are parameters of
  the receiver's grasp logic (:func:`receiver_pull_settings`); ``start_delay``,
  ``lets_go_after`` and ``pulls_before_closed`` are small systems around it
  (``ReceiverStartDelay``, ``ReceiverGripFaults``, ``ReceiverEarlyPull``).

:mod:`handover_drake.scenario.fault_injection` inserts them into the giver's and the
receiver's controllers; this module is the settings alone (no system).

:func:`check_fault_config` rejects settings that cannot be simulated (negative
σ, a dropout of negative length, ...) with a :class:`ScenarioError`.
"""


import math
from dataclasses import dataclass, field, fields

from handover_drake.errors import ScenarioError


@dataclass
class LoadSensorFaultConfig:
    """Faults of the giver's wrist load signal (the haptic cue of section 5), in newtons.

    The faulty signal is ``load + n_k + b(t)``: ``n_k`` white Gaussian noise of
    standard deviation ``noise_sigma`` drawn anew every ``period`` seconds, and a
    slowly drifting bias ``b(t) = bias + bias_drift·t + σ_w·W(t)`` with ``W`` a
    standard Wiener process (a random walk of ``bias_random_walk`` N/√s).
    """

    #: σ of the white noise added to each sample, N.
    noise_sigma: float = 0.0
    #: Constant offset at t = 0, N.
    bias: float = 0.0
    #: Deterministic drift of the bias, N/s.
    bias_drift: float = 0.0
    #: Random-walk intensity of the bias, N/√s (σ of the bias after 1 s).
    bias_random_walk: float = 0.0
    #: Sample period of the noise, s; 0 means the scenario's time step.
    period: float = 0.0

    def is_active(self) -> bool:
        return any(
            getattr(self, name) != 0.0
            for name in ("noise_sigma", "bias", "bias_drift", "bias_random_walk")
        )


@dataclass
class PerceptionFaultConfig:
    """Faults of the receiver's hand pose as the giver perceives it.

    The perceived pose is the true pose ``delay`` seconds ago (a FIFO; the delay
    is rounded to a whole number of ``period`` samples), plus Gaussian noise on
    the position (``position_sigma`` m per axis) and on the orientation (a
    random rotation vector of ``orientation_sigma`` rad per axis, applied in the
    world frame, the quaternion renormalised). During the dropout window
    ``[dropout_start, dropout_start + dropout_duration)`` tracking is lost and
    the last perceived pose is held; when tracking returns the perceived pose
    jumps to the current (delayed, noisy) one.
    """

    #: Latency of the perceived pose, s.
    delay: float = 0.0
    #: σ of the position noise per axis, m.
    position_sigma: float = 0.0
    #: σ of the orientation noise per axis (rotation vector), rad.
    orientation_sigma: float = 0.0
    #: Time at which tracking is lost, s.
    dropout_start: float = 0.0
    #: How long tracking stays lost, s; 0 means no dropout.
    dropout_duration: float = 0.0
    #: Sample period of the perception, s; 0 means the scenario's time step.
    period: float = 0.0

    def is_active(self) -> bool:
        return any(
            getattr(self, name) != 0.0
            for name in ("delay", "position_sigma", "orientation_sigma", "dropout_duration")
        )


@dataclass
class ReceiverFaultConfig:
    """Misbehaviours of the receiver, realised by the receiver's grasp logic.

    Whatever the receiver does, the giver must never open its grip before the
    full load is with the receiver; if the receiver never takes the load the
    giver keeps the object, stops and retracts after its time-out.
    """

    #: Closes its fingers on the object but never pulls it away (never takes the load).
    never_pulls: bool = False
    #: Starts pulling as soon as its fingers start closing, before they are closed.
    pulls_before_closed: bool = False
    #: Opens its fingers again this many seconds after its grasp (mid-transfer, before or
    #: while it pulls); negative means never.
    lets_go_after: float = -1.0
    #: After letting go, closes its fingers and pulls again this many seconds later;
    #: negative means it never grasps again (the giver must keep the object).
    regrasp_after: float = 0.5
    #: Multiplies the receiver's pull speed: e.g. 5 = it jerks the object away fast.
    pull_speed_scale: float = 1.0
    #: The receiver starts moving toward the exchange this many seconds late.
    start_delay: float = 0.0

    def is_active(self) -> bool:
        return (
            self.never_pulls
            or self.pulls_before_closed
            or self.lets_go_after >= 0.0
            or self.pull_speed_scale != 1.0
            or self.start_delay != 0.0
        )


@dataclass
class FaultConfig:
    """All fault settings of a scenario; the defaults are a fault-free handover."""

    #: Seed of every random fault (sensor noise, bias random walk, perception noise).
    seed: int = 0
    load_sensor: LoadSensorFaultConfig = field(default_factory=LoadSensorFaultConfig)
    perception: PerceptionFaultConfig = field(default_factory=PerceptionFaultConfig)
    receiver: ReceiverFaultConfig = field(default_factory=ReceiverFaultConfig)

    def is_active(self) -> bool:
        """Whether any fault is switched on."""
        return (
            self.load_sensor.is_active()
            or self.perception.is_active()
            or self.receiver.is_active()
        )


def _check_number(owner: str, name: str, value, minimum: float | None = 0.0) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"faults.{owner}.{name} must be a finite number; got {value!r}")
    if minimum is not None and value < minimum:
        raise ScenarioError(
            f"faults.{owner}.{name} must be at least {minimum}; got {value} (set it to "
            f"{minimum} or more)"
        )


def check_fault_config(config: FaultConfig) -> FaultConfig:
    """Return ``config`` if it can be simulated; raise :class:`ScenarioError` otherwise."""
    if not isinstance(config, FaultConfig):
        raise ScenarioError(f"faults must be a FaultConfig; got {type(config).__name__}")
    if isinstance(config.seed, bool) or not isinstance(config.seed, int) or config.seed < 0:
        raise ScenarioError(f"faults.seed must be a non-negative integer; got {config.seed!r}")
    for f in fields(LoadSensorFaultConfig):
        minimum = 0.0 if f.name in ("noise_sigma", "bias_random_walk", "period") else None
        _check_number("load_sensor", f.name, getattr(config.load_sensor, f.name), minimum)
    for f in fields(PerceptionFaultConfig):
        _check_number("perception", f.name, getattr(config.perception, f.name), 0.0)
    r = config.receiver
    for name in ("lets_go_after", "regrasp_after"):
        _check_number("receiver", name, getattr(r, name), None)
    _check_number("receiver", "start_delay", r.start_delay, 0.0)
    _check_number("receiver", "pull_speed_scale", r.pull_speed_scale, 0.0)
    if r.pull_speed_scale == 0.0:
        raise ScenarioError(
            "faults.receiver.pull_speed_scale must be positive; use never_pulls: true for "
            "a receiver that does not pull"
        )
    return config


def receiver_pull_settings(scenario) -> tuple[bool, float]:
    """``(pulls, pull_speed)`` of the receiver's grasp logic with the receiver faults applied.

    ``never_pulls`` switches the pull off; ``pull_speed_scale`` multiplies the speed.
    """
    r = scenario.receiver
    f = getattr(scenario, "faults", None) or FaultConfig()
    pulls = r.pulls and r.pull_distance > 0 and r.pull_speed > 0 and not f.receiver.never_pulls
    return pulls, max(r.pull_speed, 1e-6) * f.receiver.pull_speed_scale
