"""The receiver's pull as a velocity ramp (section 5: the receiver leads the load transfer).

A compliant receiver (:mod:`handover_drake.systems.impedance`) whose hand reference rises
while the giver still holds the object feels the rise as a force ``K_z Δz``: the speed of
the reference sets how fast the load passes to the receiver (``dF/dt = K_z v``), and a
ramped speed makes that rate grow smoothly from zero instead of in a step. Once the giver
lets go the hand catches up with its reference and stops where the pull ends.

:func:`trapezoid_pull` is the profile: the speed ramps up over ``ramp_time`` to
``max_speed``, cruises and ramps down over ``ramp_time`` to stop exactly at ``distance``
(a triangle if the distance is too short to reach the cruise speed).
"""

from __future__ import annotations

import math

import numpy as np

from handover_drake.errors import HandoverError


def trapezoid_pull(t, distance: float, max_speed: float, ramp_time: float):
    """``(s, ṡ)``: distance pulled (m) and its rate (m/s) ``t`` seconds after the pull began.

    ``t`` may be an array; before 0 both are 0, after the end ``s = distance``, ``ṡ = 0``.
    """
    for name, value in (("distance", distance), ("max_speed", max_speed),
                        ("ramp_time", ramp_time)):
        if not (math.isfinite(value) and value >= 0.0):
            raise HandoverError(f"pull {name} must be a finite number ≥ 0; got {value}")
    t = np.asarray(t, float)
    if distance == 0.0 or max_speed == 0.0:
        return np.zeros_like(t), np.zeros_like(t)
    if ramp_time == 0.0:
        T = distance / max_speed
        tc = np.clip(t, 0.0, T)
        v = np.where((t >= 0.0) & (t < T), max_speed, 0.0)
        return max_speed * tc, v
    a = max_speed / ramp_time
    t_ramp = ramp_time
    v_peak = max_speed
    if a * ramp_time**2 > distance:  # too short to cruise: a triangle
        t_ramp = math.sqrt(distance / a)
        v_peak = a * t_ramp
    d_ramp = 0.5 * v_peak * t_ramp
    t_cruise = (distance - 2.0 * d_ramp) / v_peak
    t1, t2 = t_ramp, t_ramp + t_cruise
    t_end = t2 + t_ramp
    tc = np.clip(t, 0.0, t_end)
    s = np.where(
        tc < t1, 0.5 * a * tc**2,
        np.where(tc < t2, d_ramp + v_peak * (tc - t1),
                 distance - 0.5 * a * (t_end - tc) ** 2),
    )
    v = np.where(
        t < 0.0, 0.0,
        np.where(tc < t1, a * tc, np.where(tc < t2, v_peak, a * (t_end - tc))),
    )
    v = np.where(t >= t_end, 0.0, v)
    return s, v


def pull_duration(distance: float, max_speed: float, ramp_time: float) -> float:
    """How long :func:`trapezoid_pull` takes to cover ``distance``, s."""
    if distance == 0.0 or max_speed == 0.0:
        return 0.0
    a = max_speed / ramp_time if ramp_time > 0 else math.inf
    if ramp_time == 0.0:
        return distance / max_speed
    if a * ramp_time**2 > distance:
        return 2.0 * math.sqrt(distance / a)
    return distance / max_speed + ramp_time
