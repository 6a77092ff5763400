"""Pose 7-vectors ``[x, y, z, qw, qx, qy, qz]`` in and out of a frame, for the rival policies.

A policy that integrates a state of its own (the DMP, the minimum-jerk reach) keeps it in
a frame ``F`` given as a world pose ``X_WF``: ``X_FH = X_WF⁻¹ X_WH``. Twists of ``F``-frame
poses ``[v; ω]`` rotate to the world by ``R_WF``. Quaternions are scalar-first; a
returned quaternion has ``qw ≥ 0``.
"""

from __future__ import annotations

import numpy as np

from handover_drake import geometry as geo


def _hemisphere(q: np.ndarray) -> np.ndarray:
    return -q if q[0] < 0.0 else q


def pose_in_frame(x_WH, x_WF) -> np.ndarray:
    """``X_FH = X_WF⁻¹ X_WH`` as a 7-vector."""
    x_WH, x_WF = np.asarray(x_WH, float), np.asarray(x_WF, float)
    R_WF = geo.quaternion_to_rotation_matrix(x_WF[3:])
    q = geo.quaternion_product(geo.quaternion_inverse(x_WF[3:]), x_WH[3:])
    return np.r_[R_WF.T @ (x_WH[:3] - x_WF[:3]), _hemisphere(q)]


def pose_from_frame(x_FH, x_WF) -> np.ndarray:
    """``X_WH = X_WF X_FH`` as a 7-vector."""
    x_FH, x_WF = np.asarray(x_FH, float), np.asarray(x_WF, float)
    R_WF = geo.quaternion_to_rotation_matrix(x_WF[3:])
    q = geo.quaternion_product(x_WF[3:], x_FH[3:])
    return np.r_[x_WF[:3] + R_WF @ x_FH[:3], _hemisphere(q)]


def twist_to_world(V_F, x_WF) -> np.ndarray:
    """A twist ``[v; ω]`` expressed in ``F`` rotated to the world."""
    R_WF = geo.quaternion_to_rotation_matrix(np.asarray(x_WF, float)[3:])
    V_F = np.asarray(V_F, float)
    return np.r_[R_WF @ V_F[:3], R_WF @ V_F[3:]]


def rotation_error(q_ref, q) -> np.ndarray:
    """The world rotation vector taking the orientation ``q`` to ``q_ref``:
    ``log(Q_ref ⊗ Q⁻¹)`` (rad), the shorter way round."""
    dq = geo.quaternion_product(np.asarray(q_ref, float), geo.quaternion_inverse(q))
    return geo.quaternion_to_axis_angle(_hemisphere(dq))


def tracking_twist(reference_twist, x_ref, x_WH, gains) -> np.ndarray:
    """The twist that follows a moving reference: its rate plus a pull toward it,
    ``[v_ref + k_v (p_ref − p); ω_ref + k_ω log(Q_ref Q⁻¹)]`` (world, m/s and rad/s;
    ``gains = (k_v, k_ω)`` in 1/s)."""
    k_v, k_w = gains
    x_ref, x_WH = np.asarray(x_ref, float), np.asarray(x_WH, float)
    V = np.array(reference_twist, float)
    V[:3] += k_v * (x_ref[:3] - x_WH[:3])
    V[3:] += k_w * rotation_error(x_ref[3:], x_WH[3:])
    return V


def scaled_tracking_twist(policy, state, hand, scale: float) -> np.ndarray:
    """A reference-following policy's desired world twist: ``scale`` × (its reference's
    velocity + the pull toward the reference from ``hand``); zero for ``scale ≤ 0``.
    ``policy`` has ``reference(state) -> (pose, twist)`` and ``parameters.tracking_gains``."""
    scale = max(float(scale), 0.0)
    if scale == 0.0:
        return np.zeros(6)
    x_ref, V_ref = policy.reference(state)
    return scale * tracking_twist(V_ref, x_ref, hand, policy.parameters.tracking_gains)
