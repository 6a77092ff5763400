"""The paper's camera: the other hand's pose as a robot perceives it.

Section 5 has the giver confirm a joint grasp by vision and both DSs target the
other hand as it is *seen*. :class:`HandPerception` stands between the true hand
pose (from the plant) and every controller that looks at the other hand. It is a
camera with a frame rate, a latency, measurement noise and dropouts:

* a **capture** is taken every ``period`` seconds (capture ``k`` at ``t_k = kT``)
  of the true pose, with noise: position ``+ σ_p z``, orientation
  ``Q ← exp(σ_o z') ⊗ Q`` (a world-frame rotation vector), renormalised;
* it is **delivered** ``latency`` seconds later (``t_k + latency``); between
  deliveries the output holds;
* a capture is **lost** inside the dropout window
  ``[dropout_start, dropout_start + dropout_duration)`` or, independently, with
  probability ``dropout_probability``; while the newest due capture is lost the
  last delivered pose is held and ``tracking`` is 0; when tracking returns the
  output jumps to the current (delayed, noisy) measurement.

Times are counted in ticks of ``time_step`` (the system's update period), so the
realised period and latency are whole numbers of ticks (:attr:`HandPerceptionModel.period`,
:attr:`HandPerceptionModel.latency`). Randomness is a pure function of
``(seed, stream, k)`` (no hidden Python state): two cameras of one scenario take
different ``stream`` numbers, and a re-run gives the same signal bit for bit.

The pure model (:class:`HandPerceptionModel`, no Drake) does the work; the LeafSystem
keeps its state in the context.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from handover_drake.errors import ScenarioError
from handover_drake.geometry import axis_angle_to_quaternion, quaternion_product
from handover_drake.systems.faults import _NoiseStream, fault_setting

#: Noise streams of a camera (second and third entries of the generator seed are the
#: camera's ``stream`` and these).
_POSE_NOISE, _DROPOUT = 1, 2
#: Camera streams of the handover: the giver's view of the receiver's hand, the
#: receiver's view of the giver's hand.
GIVER_CAMERA, RECEIVER_CAMERA = 10, 20
#: A buffered capture: pose (7), capture time (s), lost flag (1 = the hand was not seen).
_ROW = 9


class HandPerceptionModel:
    """Pure camera model of :class:`HandPerception` (see the module docstring).

    The state is a flat float vector (:meth:`initial_state`, :meth:`step`):
    ``[buffer (n·9: pose 7, capture time, lost flag; newest first) | delivered pose
    (7) | its capture time (1) | tracking (1)]``.
    """

    def __init__(
        self,
        time_step: float,
        period: float = 0.0,
        latency: float = 0.0,
        position_sigma: float = 0.0,
        orientation_sigma: float = 0.0,
        dropout_start: float = 0.0,
        dropout_duration: float = 0.0,
        dropout_probability: float = 0.0,
        seed: int = 0,
        stream: int = 0,
    ):
        self.time_step = fault_setting("perception time_step", time_step, positive=True)
        period = fault_setting("perception period", period) or self.time_step
        self.capture_ticks = max(1, round(period / self.time_step))
        self.latency_ticks = round(fault_setting("perception latency", latency) / self.time_step)
        #: The realised capture period and latency (whole numbers of ticks), s.
        self.period = self.capture_ticks * self.time_step
        self.latency = self.latency_ticks * self.time_step
        self.position_sigma = fault_setting("perception position_sigma", position_sigma)
        self.orientation_sigma = fault_setting("perception orientation_sigma", orientation_sigma)
        self.dropout_start = float(dropout_start)
        if not math.isfinite(self.dropout_start):
            raise ScenarioError(f"perception dropout_start must be finite; got {dropout_start}")
        self.dropout_duration = fault_setting("perception dropout_duration", dropout_duration)
        p = float(dropout_probability)
        if not (math.isfinite(p) and 0.0 <= p < 1.0):
            raise ScenarioError(
                f"perception dropout_probability must lie in [0, 1); got {dropout_probability}"
            )
        self.dropout_probability = p
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ScenarioError(f"perception seed must be a non-negative integer; got {seed!r}")
        self.seed, self.stream = int(seed), int(stream)
        self._noise = _NoiseStream(self.seed, 100 * self.stream + _POSE_NOISE, 6)
        self._lost = _NoiseStream(self.seed, 100 * self.stream + _DROPOUT, 1)
        #: Captures kept: every capture not yet delivered, and the newest delivered one.
        self.buffer_size = self.latency_ticks // self.capture_ticks + 2

    # -- the pieces ---------------------------------------------------------------

    def in_dropout_window(self, t: float) -> bool:
        """Whether ``t`` lies in the dropout window (to within a millionth of a tick)."""
        start = self.dropout_start - 1e-6 * self.time_step
        return start <= t < start + self.dropout_duration

    def lost(self, k: int, t: float) -> bool:
        """Whether capture ``k`` (taken at ``t``) is lost."""
        if self.in_dropout_window(t):
            return True
        if self.dropout_probability == 0.0:
            return False
        u = 0.5 * (1.0 + math.erf(float(self._lost(k)[0]) / math.sqrt(2.0)))  # uniform
        return u < self.dropout_probability

    def measurement(self, pose, k: int) -> np.ndarray:
        """``pose`` (7) with capture ``k``'s position and orientation noise."""
        pose = np.array(pose, dtype=float)
        if self.position_sigma == 0.0 and self.orientation_sigma == 0.0:
            return pose
        z = self._noise(k)
        pose[:3] += self.position_sigma * z[:3]
        if self.orientation_sigma > 0.0:
            q = quaternion_product(axis_angle_to_quaternion(self.orientation_sigma * z[3:]),
                                   pose[3:])
            pose[3:] = q / np.linalg.norm(q)
        return pose

    # -- state --------------------------------------------------------------------

    def _split(self, x):
        n = self.buffer_size
        buf = np.asarray(x[: _ROW * n], float).reshape(n, _ROW)
        o = _ROW * n
        return buf, np.asarray(x[o : o + 7], float), float(x[o + 7]), float(x[o + 8])

    def _join(self, buf, pose, t_capture, tracking):
        return np.concatenate([buf.ravel(), pose, [t_capture, tracking]])

    def capture_index(self, t: float) -> int | None:
        """The capture number taken at ``t``, or None if ``t`` is no capture time."""
        tick = round(t / self.time_step)
        return tick // self.capture_ticks if tick % self.capture_ticks == 0 else None

    def initial_state(self, pose, t: float = 0.0) -> np.ndarray:
        """The state at ``t`` for a hand at ``pose`` that was tracked until now: the output
        is the measurement of ``pose`` (capture noise of the capture at or before ``t``)
        and the buffer holds no capture yet."""
        k = round(t / self.time_step) // self.capture_ticks
        m = self.measurement(pose, k)
        buf = np.full((self.buffer_size, _ROW), math.nan)
        return self._join(buf, m, t, 1.0)

    def step(self, x, t: float, pose) -> np.ndarray:
        """The state after the tick at time ``t`` with the true hand at ``pose`` (7).

        Idempotent within a tick: a capture already buffered is not taken again.
        """
        buf, out, t_out, tracking = self._split(x)
        k = self.capture_index(t)
        eps = 1e-6 * self.time_step
        if k is not None and not abs(buf[0, 7] - t) <= eps:
            buf = np.roll(buf, 1, axis=0)  # newest first
            lost = self.lost(k, t)
            buf[0, :7] = out if lost else self.measurement(pose, k)
            buf[0, 7:] = (t, 1.0 if lost else 0.0)
        # The newest capture due for delivery: taken at or before t - latency.
        due = np.flatnonzero(buf[:, 7] <= t - self.latency + eps)
        if due.size:
            row = int(due[0])
            if buf[row, 8] >= 0.5:
                tracking = 0.0
            elif buf[row, 7] != t_out or tracking < 0.5:
                out, t_out, tracking = buf[row, :7].copy(), float(buf[row, 7]), 1.0
        return self._join(buf, out, t_out, tracking)

    def outputs(self, x) -> tuple[np.ndarray, float, float]:
        """``(perceived pose (7), capture time of it (s), tracking 0/1)`` of a state."""
        _, pose, t_capture, tracking = self._split(x)
        return pose, t_capture, tracking


class HandPerception(LeafSystem):
    """A camera watching a hand: its pose at a frame rate, late, noisy, with dropouts.

    See :mod:`handover_drake.systems.perception` for the model and
    :class:`HandPerceptionModel` for the parameters (``time_step`` is the update
    period of this system, the tick every time is counted in).

    Input ports:
        pose (7): the true hand pose ``[x, y, z, qw, qx, qy, qz]``, world frame, m
            (e.g. the plant frame's pose of a ``FramePoseSource``).

    Output ports:
        pose (7): the perceived hand pose, same layout.
        tracking (1): 1 while the newest due capture saw the hand, 0 during a dropout.
        age (1): time since the delivered pose was captured, s (at least the latency).
    """

    def __init__(self, time_step: float, **settings):
        super().__init__()
        self.model = HandPerceptionModel(time_step, **settings)
        m = self.model
        self._pose = self.DeclareVectorInputPort("pose", 7)
        x0 = m.initial_state(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        self.DeclareDiscreteState(BasicVector(x0))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(m.time_step, 0.0, self._update)
        deps = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "pose", 7, lambda c, o: o.SetFromVector(self._outputs(c)[0]),
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            "tracking", 1, lambda c, o: o.SetAtIndex(0, self._outputs(c)[2]),
            prerequisites_of_calc=deps,
        )
        self.DeclareVectorOutputPort(
            "age", 1, lambda c, o: o.SetAtIndex(0, c.get_time() - self._outputs(c)[1]),
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )

    def _outputs(self, context):
        return self.model.outputs(context.get_discrete_state_vector().value())

    def _initialize(self, context, discrete_state):
        x = self.model.initial_state(self._pose.Eval(context), context.get_time())
        discrete_state.get_mutable_vector().SetFromVector(x)

    def _update(self, context, discrete_state):
        x = self.model.step(
            context.get_discrete_state_vector().value(), context.get_time(),
            self._pose.Eval(context),
        )
        discrete_state.get_mutable_vector().SetFromVector(x)


def perception_settings(config) -> dict:
    """:class:`HandPerceptionModel` settings of a
    :class:`~handover_drake.scenario.faults.PerceptionFaultConfig` (``delay`` is the latency;
    a zero ``period`` means every tick); ``{}`` for None."""
    if config is None:
        return {}
    return dict(
        period=config.period, latency=config.delay, position_sigma=config.position_sigma,
        orientation_sigma=config.orientation_sigma, dropout_start=config.dropout_start,
        dropout_duration=config.dropout_duration,
        dropout_probability=getattr(config, "dropout_probability", 0.0),
    )


def AddHandPerception(
    builder, pose_port, time_step: float, name: str, config=None, *, seed: int = 0,
    stream: int = 0, consumers=(),
) -> HandPerception:
    """Add a :class:`HandPerception` watching ``pose_port`` and feed its pose to ``consumers``.

    ``config`` is a :class:`~handover_drake.scenario.faults.PerceptionFaultConfig` (its
    ``delay`` is the latency; a zero ``period`` means ``time_step``) or None for a camera
    that sees the true pose every ``time_step``. Returns the system.
    """
    system = builder.AddNamedSystem(
        name, HandPerception(time_step, seed=seed, stream=stream, **perception_settings(config))
    )
    if pose_port is not None:
        builder.Connect(pose_port, system.GetInputPort("pose"))
    for port in consumers:
        builder.Connect(system.GetOutputPort("pose"), port)
    return system


class LatencySlowdown(LeafSystem):
    """A speed scale for a controller whose view of the other hand is late.

    The robot knows how old its camera's pose is (:class:`HandPerception` ``age``; one
    tick of it is every consumer's sampling). Chasing a pose ``h`` seconds old overshoots
    by about the closing speed times ``h``, so it approaches more slowly:
    ``scale = 1 / (1 + h / time_scale)`` with ``h = max(age − time_step, 0)``; 1 for a
    camera without latency.

    Input ports:
        age (1): time since the perceived pose was captured, s.

    Output ports:
        scale (1): the factor on the controller's DS twist, in (0, 1].
    """

    def __init__(self, time_step: float, time_scale: float):
        super().__init__()
        self.time_step = fault_setting("perception time_step", time_step, positive=True)
        self.time_scale = fault_setting("perception time_scale", time_scale, positive=True)
        self._age = self.DeclareVectorInputPort("age", 1)
        self.DeclareVectorOutputPort("scale", 1, self._calc)

    def scale(self, age: float) -> float:
        h = max(float(age) - self.time_step, 0.0)
        return 1.0 / (1.0 + h / self.time_scale)

    def _calc(self, context, output):
        output.SetAtIndex(0, self.scale(self._age.Eval(context)[0]))
