"""Fault injection between a signal and its consumer: a faulty wrist sensor, a misbehaving
receiver (a faulty camera is :mod:`handover_drake.systems.perception`'s HandPerception).

Each system sits on a wire of the handover diagram and passes the signal on
with a fault added:

* :class:`LoadSensorFaults` on the giver's wrist load (``WristLoadEstimator`` →
  ``ReleaseLogic``): white noise and a slowly drifting bias;
* receiver misbehaviours around its grasp logic: :class:`ReceiverStartDelay`
  (arrives late), :class:`ReceiverGripFaults` (lets go again mid-transfer),
  :class:`ReceiverEarlyPull` (pulls before its fingers are closed). A receiver
  that never pulls, or jerks the object away fast, needs no extra system: its
  grasp logic's ``pulls`` and ``pull_speed`` say so.

Randomness is deterministic given the seed and does not live in hidden Python
state: sample ``k`` of a noise stream is a pure function of ``(seed, stream,
k)`` (drawn in blocks from ``numpy.random.default_rng([seed, stream, block])``)
and every value that persists between samples (the bias) is discrete state of
the context. Re-running a simulation from the same context, or in another
process, gives the same signal bit for bit.

The settings come from :mod:`handover_drake.scenario.faults`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import ScenarioError

#: Samples drawn per block of a noise stream.
_BLOCK = 4096

# Noise streams (the second entry of the generator seed).
_LOAD_NOISE, _BIAS_WALK = 1, 2


class _NoiseStream:
    """Standard-normal samples ``z_k`` of shape ``(width,)``, a function of (seed, stream, k)."""

    def __init__(self, seed: int, stream: int, width: int):
        self.seed = int(seed)
        self.stream = int(stream)
        self.width = int(width)
        self._block_index = -1
        self._block = np.empty((0, width))

    def __call__(self, k: int) -> np.ndarray:
        block, offset = divmod(int(k), _BLOCK)
        if block != self._block_index:
            rng = np.random.default_rng([self.seed, self.stream, block])
            self._block = rng.standard_normal((_BLOCK, self.width))
            self._block_index = block
        return self._block[offset]


def fault_setting(name: str, value: float, positive: bool = False) -> float:
    """``value`` as a float, finite and ≥ 0 (> 0 with ``positive``); else a
    :class:`~handover_drake.errors.ScenarioError` naming the setting ``name``."""
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
        kind = "positive" if positive else "non-negative"
        raise ScenarioError(f"{name} must be a finite {kind} number; got {value}")
    return value


def _sample_index(t: float, period: float) -> int:
    return round(t / period)


class LoadSensorFaults(LeafSystem):
    """A wrist load signal with white noise and a slowly drifting bias added.

    ``load_out(t) = load_in(t) + σ_n z_k + b_k`` for ``t ∈ [kT, (k+1)T)``, with
    ``z_k`` standard normal, ``b_0 = bias`` and
    ``b_k = b_{k-1} + bias_drift·T + bias_random_walk·√T·w_k`` (``w_k`` standard
    normal, independent of ``z``). ``T`` is the sample period.

    Input ports:
        load (1): the true load along gravity, N (e.g. ``WristLoadEstimator.load``).

    Output ports:
        load (1): the faulty load, N (to ``ReleaseLogic.load``).
        bias (1): the current bias ``b_k``, N.
        fault (1): the total added ``σ_n z_k + b_k``, N.
    """

    def __init__(
        self,
        period: float,
        noise_sigma: float = 0.0,
        bias: float = 0.0,
        bias_drift: float = 0.0,
        bias_random_walk: float = 0.0,
        seed: int = 0,
    ):
        super().__init__()
        self.period = fault_setting("load sensor period", period, positive=True)
        self.noise_sigma = fault_setting("load sensor noise_sigma", noise_sigma)
        self.bias_random_walk = fault_setting("load sensor bias_random_walk", bias_random_walk)
        self.bias = float(bias)
        self.bias_drift = float(bias_drift)
        if not (math.isfinite(self.bias) and math.isfinite(self.bias_drift)):
            raise ScenarioError("load sensor bias and bias_drift must be finite numbers")
        self.seed = int(seed)
        self._noise = _NoiseStream(seed, _LOAD_NOISE, 1)
        self._walk = _NoiseStream(seed, _BIAS_WALK, 1)
        self._load = self.DeclareVectorInputPort("load", 1)
        # state: [noise σ z_k, bias b_k]
        initial = np.array([self.noise_sigma * self._noise(0)[0], self.bias])
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.period, self._update)
        self.DeclareVectorOutputPort(
            "load", 1, self._calc_load,
            prerequisites_of_calc={self.xd_ticket(), self._load.ticket()},
        )
        self.DeclareVectorOutputPort(
            "bias", 1, lambda c, out: out.SetAtIndex(0, c.get_discrete_state_vector()[1]),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "fault", 1,
            lambda c, out: out.SetAtIndex(0, float(np.sum(c.get_discrete_state_vector().value()))),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _update(self, context, discrete_state):
        k = _sample_index(context.get_time(), self.period)
        x = context.get_discrete_state_vector().value()
        noise = self.noise_sigma * self._noise(k)[0]
        bias = (
            x[1]
            + self.bias_drift * self.period
            + self.bias_random_walk * math.sqrt(self.period) * self._walk(k)[0]
        )
        discrete_state.get_mutable_vector().SetFromVector([noise, bias])

    def _calc_load(self, context, output):
        x = context.get_discrete_state_vector().value()
        output.SetAtIndex(0, float(self._load.Eval(context)[0] + x[0] + x[1]))


class ReceiverStartDelay(LeafSystem):
    """A receiver that arrives late: its DS speed scale is 0 until ``delay``, then 1.

    Output ports:
        speed_scale (1): 0 for ``t < delay``, 1 afterwards (to the receiver's
            ``DSVelocitySource.speed_scale``).
    """

    def __init__(self, delay: float):
        super().__init__()
        self.delay = fault_setting("receiver start_delay", delay)
        self.DeclareVectorOutputPort(
            "speed_scale", 1,
            lambda c, o: o.SetAtIndex(0, 0.0 if c.get_time() < self.delay else 1.0),
            prerequisites_of_calc={self.time_ticket()},
        )


class ReceiverGripFaults(LeafSystem):
    """A receiver that lets go again mid-transfer: its grip command forced open for a while,
    and its hand still meanwhile; then it closes its fingers and pulls again.

    ``grip_out = 0`` for ``t ∈ [t_g + lets_go_after, t_g + lets_go_after + regrasp_after)``
    (for ever after ``t_g + lets_go_after`` if ``regrasp_after < 0``), with ``t_g`` the
    time of the receiver's grasp; otherwise ``grip_out = grip_in``. In that window the
    hand's twist is zero (an open hand does not go on pulling: it stays at the object and
    so closes on it again), otherwise ``twist_out = twist_in``; the rest of the pull
    follows the regrasp. The receiver's own logic does not know: it still reports its
    joint grasp, so only the giver's wrist load tells the giver that the load came back.

    Input ports:
        grip (1): the receiver's grasp logic ``grip`` (1 close, 0 open).
        event_times (5): its ``event_times`` (close, grasp, pull_start, pull_end, missed; s).
        twist (6, optional): the hand's twist command [v; ω], world, m/s, rad/s.

    Output ports:
        grip (1): the command for the receiver's gripper.
        twist (6): the twist command passed on (zero while letting go).
    """

    #: Inputs that may stay unconnected, and what the system does then.
    OPTIONAL_INPUTS: ClassVar[dict[str, str]] = {
        "twist": "no twist passed on (a floating hand's twist is its own)",
    }

    def __init__(self, lets_go_after: float, regrasp_after: float = 0.5):
        super().__init__()
        self.lets_go_after = fault_setting("receiver lets_go_after", lets_go_after)
        self.regrasp_after = float(regrasp_after)
        if not math.isfinite(self.regrasp_after):
            raise ScenarioError(f"receiver regrasp_after must be finite; got {regrasp_after}")
        self._grip = self.DeclareVectorInputPort("grip", 1)
        self._events = self.DeclareVectorInputPort("event_times", 5)
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self.DeclareVectorOutputPort("grip", 1, self._calc_grip)
        self.DeclareVectorOutputPort("twist", 6, self._calc_twist)

    def letting_go(self, t: float, t_grasp: float) -> bool:
        """Whether the fingers are forced open at time ``t`` for a grasp at ``t_grasp``."""
        if not math.isfinite(t_grasp):
            return False
        start = t_grasp + self.lets_go_after
        if t < start:
            return False
        return self.regrasp_after < 0.0 or t < start + self.regrasp_after

    def _calc_grip(self, context, output):
        t_grasp = float(self._events.Eval(context)[1])
        grip = float(self._grip.Eval(context)[0])
        output.SetAtIndex(0, 0.0 if self.letting_go(context.get_time(), t_grasp) else grip)

    def _calc_twist(self, context, output):
        t_grasp = float(self._events.Eval(context)[1])
        if not self._twist.HasValue(context) or self.letting_go(context.get_time(), t_grasp):
            output.SetFromVector(np.zeros(6))
        else:
            output.SetFromVector(self._twist.Eval(context))


class ReceiverEarlyPull(LeafSystem):
    """A receiver that pulls before its fingers are closed.

    While the receiver's grasp logic is closing its fingers (phase 1) a pull twist of
    ``pull_speed`` along ``pull_direction`` is added to its twist command; in every
    other phase the command passes unchanged (so the normal pull follows the grasp).

    Input ports:
        twist (6): the receiver's twist command [v; ω], world, m/s, rad/s.
        phase (1): the receiver's grasp-logic phase (1 = closing).

    Output ports:
        twist (6): the command with the early pull added (to the receiver's IK).
    """

    CLOSING = 1

    def __init__(self, pull_speed: float, pull_direction=(0.0, 0.0, 1.0)):
        super().__init__()
        self.pull_speed = fault_setting("receiver pull_speed", pull_speed, positive=True)
        d = np.asarray(pull_direction, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ScenarioError(f"pull_direction must be a non-zero 3-vector; got {d}")
        self.pull_direction = d / np.linalg.norm(d)
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self.DeclareVectorOutputPort("twist", 6, self._calc_twist)

    def _calc_twist(self, context, output):
        V = np.array(self._twist.Eval(context), dtype=float)
        if round(float(self._phase.Eval(context)[0])) == self.CLOSING:
            V[:3] += self.pull_speed * self.pull_direction
        output.SetFromVector(V)


def _insert(builder, system, signal, consumer):
    """Connect ``signal → system`` and, if given, ``system → consumer`` (rewiring it)."""
    builder.Connect(signal, system.get_input_port(0))
    if consumer is not None:
        if builder.IsConnectedOrExported(consumer):
            builder.Disconnect(signal, consumer)
        builder.Connect(system.get_output_port(0), consumer)
    return system


def _add_configured(builder, cls, config, period, seed, name, port, consumer):
    """Add ``cls`` built from the fields of its ``config`` dataclass on ``port → consumer``;
    the config's ``period`` (if non-zero) overrides ``period``."""
    fields = {k: v for k, v in dataclasses.asdict(config).items() if k != "period"}
    system = builder.AddNamedSystem(
        name, cls(period=config.period or period, seed=seed, **fields)
    )
    return _insert(builder, system, port, consumer)


def AddLoadSensorFaults(
    builder, load_port, consumer=None, *, config, period: float, seed: int = 0,
    name: str = "load_sensor_faults",
) -> LoadSensorFaults:
    """Add a :class:`LoadSensorFaults` on the wire ``load_port → consumer``.

    ``config`` is a :class:`~handover_drake.scenario.faults.LoadSensorFaultConfig`;
    its ``period`` (if non-zero) overrides ``period``. If ``consumer`` is already
    connected to ``load_port`` the connection is replaced by one through the
    fault system. Returns the system.
    """
    return _add_configured(builder, LoadSensorFaults, config, period, seed, name, load_port,
                           consumer)
