"""Dexterity along a run: how close each arm came to a singularity or a joint limit.

:func:`dexterity` measures, along an arm's logged joint positions, Yoshikawa's
manipulability ``w(q) = √det(J Jᵀ)`` of its grasp frame (J the 6×7 spatial-velocity
Jacobian) and the distance of every joint from its limit; :func:`dexterity_warnings` turns
them into the summary's warnings (``near_singularity`` when ``w`` fell below
:data:`MANIPULABILITY_THRESHOLD`, ``at_joint_limit`` when a joint came within
:data:`JOINT_LIMIT_MARGIN` of its limit).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

#: Below this manipulability (√det(JJᵀ) of the 6×7 Jacobian) the arm counts as near a
#: singularity: the LWR4+'s stretched elbow (q4 → 0) drives w to 0, and the presets' arms
#: stay well above this (the measured minima are in the docs' results).
MANIPULABILITY_THRESHOLD = 0.02
#: A joint this close to its limit (rad) counts as at the limit: inside the differential
#: IK's own margin from the limits (systems/ik.py), so only a joint the IK could not keep
#: away from its limit is reported.
JOINT_LIMIT_MARGIN = math.radians(0.5)


def manipulability(J) -> np.ndarray:
    """Yoshikawa's ``w = √det(J Jᵀ)`` of Jacobians ``J`` (…, 6, n)."""
    J = np.asarray(J, float)
    return np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, -1, -2)), 0.0))


def dexterity(control_plant, frame, q) -> tuple[np.ndarray, np.ndarray]:
    """``(w (T,), margin (T, n))``: manipulability of ``frame`` and each joint's distance
    from its nearer limit (rad) at the joint positions ``q`` (T, n) of ``control_plant``
    (an arm alone, e.g. :func:`handover_drake.scenario.station.add_control_arm`)."""
    q = np.atleast_2d(np.asarray(q, float))
    ctx = control_plant.CreateDefaultContext()
    lo, hi = control_plant.GetPositionLowerLimits(), control_plant.GetPositionUpperLimits()
    w = np.empty(len(q))
    for i, qi in enumerate(q):
        control_plant.SetPositions(ctx, qi)
        J = control_plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, frame, np.zeros(3), control_plant.world_frame(),
            control_plant.world_frame())
        w[i] = manipulability(J)
    return w, np.minimum(q - lo, hi - q)


def dexterity_warnings(t, w, margin, threshold: float = MANIPULABILITY_THRESHOLD,
                       limit_margin: float = JOINT_LIMIT_MARGIN) -> dict:
    """The summary's dexterity report of one arm from :func:`dexterity`'s arrays."""
    t = np.asarray(t, float)
    i = int(np.argmin(w))
    j_time, j_joint = np.unravel_index(int(np.argmin(margin)), margin.shape)
    near = bool(w[i] < threshold)
    at_limit = bool(margin[j_time, j_joint] < limit_margin)
    return {
        "min_manipulability": round(float(w[i]), 5),
        "min_manipulability_time_s": round(float(t[i]), 4),
        "near_singularity": near,
        "at_joint_limit": at_limit,
        "closest_joint_to_limit": int(j_joint) + 1,  # a1 … a7
        "closest_limit_margin_deg": round(math.degrees(float(margin[j_time, j_joint])), 2),
    }
