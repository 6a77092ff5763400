"""Twist ↔ Drake ``SpatialVelocity``: the one place where the component order changes.

The package writes a twist as ``V = [v; ω]`` (linear first, the paper's order,
eq. 2). Drake's :class:`~pydrake.multibody.math.SpatialVelocity` stores
``[ω; v]``. Every system that hands a twist to Drake (differential IK, a
floating body's velocity) or reads one back converts here, nowhere else.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.math import SpatialVelocity

from handover_drake.errors import HandoverError


def _as_twist(V) -> np.ndarray:
    a = np.asarray(V, dtype=float)
    if a.shape != (6,):
        raise HandoverError(
            f"a twist must be a 6-vector [v; ω] (m/s, rad/s); got shape {a.shape}. "
            "Pass the linear velocity first, then the angular velocity."
        )
    if not np.all(np.isfinite(a)):
        raise HandoverError(f"the twist contains a non-finite value: {a.tolist()}")
    return a


def twist_to_spatial_velocity(V) -> SpatialVelocity:
    """Drake ``SpatialVelocity(w=ω, v=v)`` of a twist ``V = [v; ω]``."""
    a = _as_twist(V)
    return SpatialVelocity(w=a[3:], v=a[:3])


def spatial_velocity_to_twist(sv: SpatialVelocity) -> np.ndarray:
    """Twist ``V = [v; ω]`` (6-vector) of a Drake ``SpatialVelocity``."""
    return np.concatenate([sv.translational(), sv.rotational()])
